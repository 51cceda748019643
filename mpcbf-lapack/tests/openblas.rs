//! With `compare-openblas`, mpcbf-lapack's routines (unexported, so as
//! Rust functions) and OpenBLAS's (by their Fortran symbols) on the same
//! inputs: the same eigenvalues, singular values, factors and products,
//! within `64 · n · ε · ‖A‖`. Eigen- and singular vectors are compared
//! through the residuals the other test checks, since their signs are
//! free.

#![cfg(feature = "compare-openblas")]
#![allow(clippy::too_many_arguments)]

extern crate openblas_src;

use core::ffi::{c_char, c_int};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod openblas {
    use super::*;
    unsafe extern "C" {
        pub fn dgemm_(
            ta: *const c_char,
            tb: *const c_char,
            m: *const c_int,
            n: *const c_int,
            k: *const c_int,
            alpha: *const f64,
            a: *const f64,
            lda: *const c_int,
            b: *const f64,
            ldb: *const c_int,
            beta: *const f64,
            c: *mut f64,
            ldc: *const c_int,
        );
        pub fn dpotrf_(
            uplo: *const c_char,
            n: *const c_int,
            a: *mut f64,
            lda: *const c_int,
            info: *mut c_int,
        );
        pub fn dsyevr_(
            jobz: *const c_char,
            range: *const c_char,
            uplo: *const c_char,
            n: *const c_int,
            a: *mut f64,
            lda: *const c_int,
            vl: *const f64,
            vu: *const f64,
            il: *const c_int,
            iu: *const c_int,
            abstol: *const f64,
            m: *mut c_int,
            w: *mut f64,
            z: *mut f64,
            ldz: *const c_int,
            isuppz: *mut c_int,
            work: *mut f64,
            lwork: *const c_int,
            iwork: *mut c_int,
            liwork: *const c_int,
            info: *mut c_int,
        );
        pub fn dgesdd_(
            jobz: *const c_char,
            m: *const c_int,
            n: *const c_int,
            a: *mut f64,
            lda: *const c_int,
            s: *mut f64,
            u: *mut f64,
            ldu: *const c_int,
            vt: *mut f64,
            ldvt: *const c_int,
            work: *mut f64,
            lwork: *const c_int,
            iwork: *mut c_int,
            info: *mut c_int,
        );
    }
}

const TOL: f64 = 64.0;

fn random(n: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn close(a: &[f64], b: &[f64], n: usize, scale: f64, what: &str) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    assert!(
        norm(&d) <= TOL * n as f64 * f64::EPSILON * scale.max(1.0),
        "{what}: {:e}",
        norm(&d)
    );
}

#[test]
fn every_routine_agrees_with_openblas() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x0b1a5);
    for n in [1usize, 2, 5, 17, 40, 100] {
        let ni = n as c_int;
        let a = random(n * n, &mut rng);
        let b = random(n * n, &mut rng);
        // dgemm, transposed on one side.
        let (mut c1, mut c2) = (random(n * n, &mut rng), vec![0.0; n * n]);
        c2.copy_from_slice(&c1);
        unsafe {
            mpcbf_lapack::dgemm_(
                &(b'T' as _),
                &(b'N' as _),
                &ni,
                &ni,
                &ni,
                &0.7,
                a.as_ptr(),
                &ni,
                b.as_ptr(),
                &ni,
                &0.3,
                c1.as_mut_ptr(),
                &ni,
            );
            openblas::dgemm_(
                &(b'T' as _),
                &(b'N' as _),
                &ni,
                &ni,
                &ni,
                &0.7,
                a.as_ptr(),
                &ni,
                b.as_ptr(),
                &ni,
                &0.3,
                c2.as_mut_ptr(),
                &ni,
            );
        }
        close(&c1, &c2, n, norm(&c2), "dgemm");
        // A symmetric positive definite matrix: Cholesky factors agree.
        let mut spd = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                spd[i + j * n] = (0..n).map(|l| a[l + i * n] * a[l + j * n]).sum::<f64>()
                    + if i == j { n as f64 } else { 0.0 };
            }
        }
        let (mut f1, mut f2) = (spd.clone(), spd.clone());
        let (mut i1, mut i2) = (0, 0);
        unsafe {
            mpcbf_lapack::dpotrf_(&(b'U' as _), &ni, f1.as_mut_ptr(), &ni, &mut i1);
            openblas::dpotrf_(&(b'U' as _), &ni, f2.as_mut_ptr(), &ni, &mut i2);
        }
        assert_eq!((i1, i2), (0, 0));
        close(&f1, &f2, n, norm(&spd), "dpotrf");
        // Eigenvalues of the symmetric part of `a`.
        let mut sym = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                sym[i + j * n] = 0.5 * (a[i + j * n] + a[j + i * n]);
            }
        }
        let eig = |ours: bool| {
            let mut m = sym.clone();
            let (mut cnt, mut info) = (0, 0);
            let mut w = vec![0.0; n];
            let mut z = vec![0.0; n * n];
            let mut isuppz = vec![0; 2 * n];
            let mut work = vec![0.0; 26 * n + 100];
            let mut iwork = vec![0; 10 * n + 100];
            let (lw, liw) = (work.len() as c_int, iwork.len() as c_int);
            let f = if ours {
                mpcbf_lapack::dsyevr_
            } else {
                openblas::dsyevr_
            };
            unsafe {
                f(
                    &(b'V' as _),
                    &(b'A' as _),
                    &(b'L' as _),
                    &ni,
                    m.as_mut_ptr(),
                    &ni,
                    &0.0,
                    &0.0,
                    &0,
                    &0,
                    &-1.0,
                    &mut cnt,
                    w.as_mut_ptr(),
                    z.as_mut_ptr(),
                    &ni,
                    isuppz.as_mut_ptr(),
                    work.as_mut_ptr(),
                    &lw,
                    iwork.as_mut_ptr(),
                    &liw,
                    &mut info,
                );
            }
            assert_eq!((info, cnt as usize), (0, n));
            w
        };
        close(&eig(true), &eig(false), n, norm(&sym), "dsyevr eigenvalues");
        // Singular values of `a`.
        let sv = |ours: bool| {
            let mut m = a.clone();
            let mut s = vec![0.0; n];
            let (mut u, mut vt) = (vec![0.0; n * n], vec![0.0; n * n]);
            let mut work = vec![0.0; 4 * n * n + 7 * n + 100];
            let mut iwork = vec![0; 8 * n];
            let mut info = 0;
            let lw = work.len() as c_int;
            let f = if ours {
                mpcbf_lapack::dgesdd_
            } else {
                openblas::dgesdd_
            };
            unsafe {
                f(
                    &(b'S' as _),
                    &ni,
                    &ni,
                    m.as_mut_ptr(),
                    &ni,
                    s.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &ni,
                    vt.as_mut_ptr(),
                    &ni,
                    work.as_mut_ptr(),
                    &lw,
                    iwork.as_mut_ptr(),
                    &mut info,
                );
            }
            assert_eq!(info, 0);
            s
        };
        close(&sv(true), &sv(false), n, norm(&a), "dgesdd singular values");
    }
}
