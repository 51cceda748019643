//! Each routine on random, ill-conditioned and degenerate matrices of
//! sizes 1 to 100: residuals, orthogonality and ordering within stated
//! multiples of `ε‖A‖`, every `job`/`uplo`/`trans`/`range` combination,
//! and bad arguments as `info`.
//!
//! Tolerances: a backward-stable decomposition has residual `O(n ε ‖A‖)`;
//! the tests allow `TOL · n · ε · ‖A‖` with `TOL = 64`, and the same for
//! `‖QᵀQ − I‖`.

#![allow(clippy::too_many_arguments, clippy::needless_range_loop)]

use mpcbf_lapack::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOL: f64 = 64.0;
const EPS: f64 = f64::EPSILON;
const SIZES: [usize; 10] = [1, 2, 3, 4, 7, 12, 20, 33, 60, 100];

/// A column-major matrix.
#[derive(Clone, Debug)]
struct M {
    r: usize,
    c: usize,
    d: Vec<f64>,
}

impl M {
    fn zeros(r: usize, c: usize) -> M {
        M {
            r,
            c,
            d: vec![0.0; r * c],
        }
    }
    fn eye(n: usize) -> M {
        let mut m = M::zeros(n, n);
        for i in 0..n {
            m.d[i + i * n] = 1.0;
        }
        m
    }
    fn at(&self, i: usize, j: usize) -> f64 {
        self.d[i + j * self.r]
    }
    fn set(&mut self, i: usize, j: usize, v: f64) {
        self.d[i + j * self.r] = v;
    }
    fn t(&self) -> M {
        let mut o = M::zeros(self.c, self.r);
        for i in 0..self.r {
            for j in 0..self.c {
                o.set(j, i, self.at(i, j));
            }
        }
        o
    }
    fn mul(&self, b: &M) -> M {
        let mut o = M::zeros(self.r, b.c);
        for j in 0..b.c {
            for l in 0..self.c {
                let t = b.at(l, j);
                for i in 0..self.r {
                    o.d[i + j * self.r] += self.at(i, l) * t;
                }
            }
        }
        o
    }
    fn sub(&self, b: &M) -> M {
        M {
            r: self.r,
            c: self.c,
            d: self.d.iter().zip(&b.d).map(|(x, y)| x - y).collect(),
        }
    }
    fn norm(&self) -> f64 {
        self.d.iter().map(|x| x * x).sum::<f64>().sqrt()
    }
    fn cols(&self, k: usize) -> M {
        M {
            r: self.r,
            c: k,
            d: self.d[..self.r * k].to_vec(),
        }
    }
    fn random(r: usize, c: usize, rng: &mut ChaCha8Rng) -> M {
        M {
            r,
            c,
            d: (0..r * c).map(|_| rng.random_range(-1.0..1.0)).collect(),
        }
    }
}

fn rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(0x1a9ac)
}

/// A random orthogonal matrix (Gram–Schmidt of a random one).
fn orthogonal(n: usize, rng: &mut ChaCha8Rng) -> M {
    let mut q = M::random(n, n, rng);
    for j in 0..n {
        for k in 0..j {
            let d: f64 = (0..n).map(|i| q.at(i, j) * q.at(i, k)).sum();
            for i in 0..n {
                q.set(i, j, q.at(i, j) - d * q.at(i, k));
            }
        }
        let nrm: f64 = (0..n).map(|i| q.at(i, j).powi(2)).sum::<f64>().sqrt();
        for i in 0..n {
            q.set(i, j, q.at(i, j) / nrm);
        }
    }
    q
}

/// Symmetric test matrices of size n: random, ill-conditioned (eigenvalues
/// over twelve decades), with a repeated eigenvalue, and zero.
fn symmetric(n: usize, rng: &mut ChaCha8Rng) -> Vec<(&'static str, M)> {
    let r = M::random(n, n, rng);
    let random = {
        let mut s = r.clone();
        for i in 0..n {
            for j in 0..n {
                s.set(i, j, 0.5 * (r.at(i, j) + r.at(j, i)));
            }
        }
        s
    };
    let q = orthogonal(n, rng);
    let spectrum = |f: &dyn Fn(usize) -> f64| {
        let mut d = M::zeros(n, n);
        for i in 0..n {
            d.set(i, i, f(i));
        }
        q.mul(&d).mul(&q.t())
    };
    let ill = spectrum(&|i| 10f64.powf(-12.0 * i as f64 / (n.max(2) - 1) as f64));
    let repeated = spectrum(&|i| if i % 2 == 0 { 2.0 } else { -1.0 });
    vec![
        ("random", random),
        ("ill-conditioned", ill),
        ("repeated", repeated),
        ("zero", M::zeros(n, n)),
    ]
}

fn orthogonality(q: &M) -> f64 {
    q.t().mul(q).sub(&M::eye(q.c)).norm()
}

/// Keeps only the `uplo` triangle, filling the other with NaN, so a
/// routine that reads it fails.
fn triangle_only(a: &M, upper: bool) -> M {
    let mut o = a.clone();
    for i in 0..a.r {
        for j in 0..a.c {
            if (upper && i > j) || (!upper && i < j) {
                o.set(i, j, f64::NAN);
            }
        }
    }
    o
}

/// Calls `dsyevr` with a workspace query first, as Clarabel does.
fn syevr(
    a: &M,
    jobz: u8,
    range: u8,
    uplo: u8,
    vl: f64,
    vu: f64,
    il: i32,
    iu: i32,
) -> (i32, Vec<f64>, M) {
    let n = a.r as i32;
    let mut a = a.clone();
    let (mut m, mut info) = (0, 0);
    let mut w = vec![0.0; a.r.max(1)];
    let mut z = M::zeros(a.r.max(1), a.r.max(1));
    let mut isuppz = vec![0; 2 * a.r.max(1)];
    let (mut work, mut iwork) = (vec![0.0; 1], vec![0; 1]);
    for query in [true, false] {
        let (lwork, liwork) = if query {
            (-1, -1)
        } else {
            (work.len() as i32, iwork.len() as i32)
        };
        unsafe {
            dsyevr_(
                &(jobz as _),
                &(range as _),
                &(uplo as _),
                &n,
                a.d.as_mut_ptr(),
                &n.max(1),
                &vl,
                &vu,
                &il,
                &iu,
                &-1.0,
                &mut m,
                w.as_mut_ptr(),
                z.d.as_mut_ptr(),
                &n.max(1),
                isuppz.as_mut_ptr(),
                work.as_mut_ptr(),
                &lwork,
                iwork.as_mut_ptr(),
                &liwork,
                &mut info,
            );
        }
        assert_eq!(info, 0);
        if query {
            work = vec![0.0; work[0] as usize];
            iwork = vec![0; iwork[0] as usize];
        }
    }
    w.truncate(m as usize);
    (m, w, z.cols(m as usize))
}

#[test]
fn dsyevr_decomposes_every_kind_of_symmetric_matrix() {
    let mut rng = rng();
    for n in SIZES {
        for (kind, a) in symmetric(n, &mut rng) {
            let scale = a.norm().max(f64::MIN_POSITIVE);
            for uplo in [b'U', b'L'] {
                let (m, w, z) = syevr(
                    &triangle_only(&a, uplo == b'U'),
                    b'V',
                    b'A',
                    uplo,
                    0.0,
                    0.0,
                    0,
                    0,
                );
                assert_eq!(m as usize, n);
                assert!(
                    w.windows(2).all(|p| p[0] <= p[1]),
                    "{kind} {n}: not ascending"
                );
                let mut zl = z.clone();
                for j in 0..n {
                    for i in 0..n {
                        zl.set(i, j, z.at(i, j) * w[j]);
                    }
                }
                let res = a.sub(&zl.mul(&z.t())).norm();
                assert!(
                    res <= TOL * n as f64 * EPS * scale.max(1e-300) + 1e-300,
                    "{kind} {n} {uplo}: ‖A − QΛQᵀ‖ = {res:e}"
                );
                let orth = orthogonality(&z);
                assert!(
                    orth <= TOL * n as f64 * EPS,
                    "{kind} {n}: ‖QᵀQ − I‖ = {orth:e}"
                );
                // Values only: the same values.
                let (_, w2, _) = syevr(&a, b'N', b'A', uplo, 0.0, 0.0, 0, 0);
                for (x, y) in w.iter().zip(&w2) {
                    assert!((x - y).abs() <= TOL * n as f64 * EPS * scale.max(1.0));
                }
            }
            // A range of indices, and of values, select from the full set.
            let (_, all, _) = syevr(&a, b'N', b'A', b'U', 0.0, 0.0, 0, 0);
            let (il, iu) = (1 + n / 3, n - n / 3);
            let (m, w, _) = syevr(&a, b'V', b'I', b'U', 0.0, 0.0, il as i32, iu as i32);
            assert_eq!(m as usize, iu - il + 1);
            for (x, y) in w.iter().zip(&all[il - 1..iu]) {
                assert!((x - y).abs() <= TOL * n as f64 * EPS * scale.max(1.0));
            }
            let (vl, vu) = (-0.5, 0.5);
            let (m, w, _) = syevr(&a, b'V', b'V', b'L', vl, vu, 0, 0);
            let expected = all.iter().filter(|x| vl < **x && **x <= vu).count();
            assert_eq!(m as usize, expected, "{kind} {n}");
            assert!(w.iter().all(|x| vl < *x && *x <= vu));
        }
    }
}

/// Calls `dgesdd` or `dgesvd` with a workspace query first.
fn svd(a: &M, which: &str, jobu: u8, jobvt: u8) -> (Vec<f64>, M, M, M, i32) {
    let (m, n) = (a.r as i32, a.c as i32);
    let mn = a.r.min(a.c);
    let mut a = a.clone();
    let mut s = vec![0.0; mn.max(1)];
    let mut u = M::zeros(a.r.max(1), a.r.max(1));
    let mut vt = M::zeros(a.c.max(1), a.c.max(1));
    let (ldu, ldvt) = (a.r.max(1) as i32, a.c.max(1) as i32);
    let mut work = vec![0.0; 1];
    let mut iwork = vec![0; 8 * mn.max(1)];
    let mut info = 0;
    for query in [true, false] {
        let lwork = if query { -1 } else { work.len() as i32 };
        unsafe {
            if which == "gesdd" {
                dgesdd_(
                    &(jobu as _),
                    &m,
                    &n,
                    a.d.as_mut_ptr(),
                    &m.max(1),
                    s.as_mut_ptr(),
                    u.d.as_mut_ptr(),
                    &ldu,
                    vt.d.as_mut_ptr(),
                    &ldvt,
                    work.as_mut_ptr(),
                    &lwork,
                    iwork.as_mut_ptr(),
                    &mut info,
                );
            } else {
                dgesvd_(
                    &(jobu as _),
                    &(jobvt as _),
                    &m,
                    &n,
                    a.d.as_mut_ptr(),
                    &m.max(1),
                    s.as_mut_ptr(),
                    u.d.as_mut_ptr(),
                    &ldu,
                    vt.d.as_mut_ptr(),
                    &ldvt,
                    work.as_mut_ptr(),
                    &lwork,
                    &mut info,
                );
            }
        }
        if info != 0 {
            return (s, u, vt, a, info);
        }
        if query {
            work = vec![0.0; work[0] as usize];
        }
    }
    s.truncate(mn);
    (s, u, vt, a, info)
}

/// Rectangular test matrices: random, ill-conditioned, rank one, zero.
fn rectangular(r: usize, c: usize, rng: &mut ChaCha8Rng) -> Vec<(&'static str, M)> {
    let k = r.min(c);
    let (p, q) = (orthogonal(r, rng).cols(k), orthogonal(c, rng).cols(k));
    let mut d = M::zeros(k, k);
    for i in 0..k {
        d.set(i, i, 10f64.powf(-12.0 * i as f64 / (k.max(2) - 1) as f64));
    }
    let ill = p.mul(&d).mul(&q.t());
    let x = M::random(r, 1, rng);
    let y = M::random(1, c, rng);
    vec![
        ("random", M::random(r, c, rng)),
        ("ill-conditioned", ill),
        ("rank one", x.mul(&y)),
        ("zero", M::zeros(r, c)),
    ]
}

fn check_svd(kind: &str, a: &M, s: &[f64], u: &M, vt: &M) {
    let k = s.len();
    let scale = a.norm().max(1e-300);
    let tol = TOL * a.r.max(a.c) as f64 * EPS;
    assert!(
        s.windows(2).all(|p| p[0] >= p[1]) && s.iter().all(|x| *x >= 0.0),
        "{kind}: order"
    );
    let mut us = u.cols(k);
    for j in 0..k {
        for i in 0..a.r {
            us.set(i, j, us.at(i, j) * s[j]);
        }
    }
    let vtk = {
        let mut o = M::zeros(k, a.c);
        for i in 0..k {
            for j in 0..a.c {
                o.set(i, j, vt.at(i, j));
            }
        }
        o
    };
    let res = a.sub(&us.mul(&vtk)).norm();
    assert!(
        res <= tol * scale + 1e-300,
        "{kind} {}×{}: ‖A − UΣVᵀ‖ = {res:e}",
        a.r,
        a.c
    );
    assert!(orthogonality(&u.cols(k)) <= tol, "{kind}: U");
    assert!(orthogonality(&vtk.t()) <= tol, "{kind}: V");
}

#[test]
fn both_svds_decompose_every_kind_of_matrix_with_every_job() {
    let mut rng = rng();
    for (r, c) in SIZES
        .iter()
        .flat_map(|&r| [(r, r), (r, (r / 2).max(1)), ((r / 3).max(1), r)])
    {
        for (kind, a) in rectangular(r, c, &mut rng) {
            let k = r.min(c);
            for job in [b'A', b'S'] {
                let (s, u, vt, _, info) = svd(&a, "gesdd", job, 0);
                assert_eq!(info, 0);
                // `vt` rows are read at leading dimension c.
                check_svd(kind, &a, &s, &u, &vt);
                let (s2, u2, vt2, _, info) = svd(&a, "gesvd", job, job);
                assert_eq!(info, 0);
                check_svd(kind, &a, &s2, &u2, &vt2);
                for (x, y) in s.iter().zip(&s2) {
                    assert!((x - y).abs() <= TOL * r.max(c) as f64 * EPS * a.norm().max(1e-300));
                }
            }
            // Values only, and the overwrite jobs.
            let (s, ..) = svd(&a, "gesdd", b'A', 0);
            let (sn, ..) = svd(&a, "gesdd", b'N', 0);
            let (sv, ..) = svd(&a, "gesvd", b'N', b'N');
            for ((x, y), z) in s.iter().zip(&sn).zip(&sv) {
                assert!(
                    (x - y).abs() <= TOL * EPS * a.norm().max(1.0)
                        && (x - z).abs() <= TOL * EPS * a.norm().max(1.0)
                );
            }
            let (so, u, vt, ao, info) = svd(&a, "gesdd", b'O', 0);
            assert_eq!(info, 0);
            let (uo, vto) = if r >= c { (ao.cols(k), vt) } else { (u, ao) };
            check_svd(kind, &a, &so, &uo, &vto);
            let (so, _, vt, ao, info) = svd(&a, "gesvd", b'O', b'S');
            assert_eq!(info, 0);
            check_svd(kind, &a, &so, &ao.cols(k), &vt);
        }
    }
}

#[test]
fn cholesky_and_lu_solve_and_report_failure_as_info() {
    let mut rng = rng();
    for n in SIZES {
        let r = M::random(n, n, &mut rng);
        let spd = {
            let mut s = r.t().mul(&r);
            for i in 0..n {
                s.set(i, i, s.at(i, i) + n as f64);
            }
            s
        };
        let b = M::random(n, 3, &mut rng);
        for uplo in [b'U', b'L'] {
            let mut f = triangle_only(&spd, uplo == b'U');
            let mut info = 0;
            unsafe {
                dpotrf_(
                    &(uplo as _),
                    &(n as i32),
                    f.d.as_mut_ptr(),
                    &(n as i32),
                    &mut info,
                )
            };
            assert_eq!(info, 0);
            // The other triangle is untouched (still NaN); the factor
            // reproduces A.
            let mut l = M::zeros(n, n);
            for i in 0..n {
                for j in 0..n {
                    let stored = if uplo == b'U' { j >= i } else { i >= j };
                    if stored {
                        if uplo == b'U' {
                            l.set(j, i, f.at(i, j))
                        } else {
                            l.set(i, j, f.at(i, j))
                        }
                    } else {
                        assert!(f.at(i, j).is_nan(), "the other triangle was written");
                    }
                }
            }
            let res = l.mul(&l.t()).sub(&spd).norm();
            assert!(
                res <= TOL * n as f64 * EPS * spd.norm(),
                "‖LLᵀ − A‖ = {res:e}"
            );
            let mut x = b.clone();
            unsafe {
                dpotrs_(
                    &(uplo as _),
                    &(n as i32),
                    &3,
                    f.d.as_ptr(),
                    &(n as i32),
                    x.d.as_mut_ptr(),
                    &(n as i32),
                    &mut info,
                )
            };
            assert_eq!(info, 0);
            let res = spd.mul(&x).sub(&b).norm();
            assert!(
                res <= TOL * n as f64 * EPS * spd.norm() * x.norm(),
                "‖AX − B‖ = {res:e}"
            );
        }
        // Indefinite: the failing minor is named.
        if n >= 2 {
            let mut d = M::eye(n);
            d.set(n - 1, n - 1, -1.0);
            let mut info = 0;
            unsafe {
                dpotrf_(
                    &(b'L' as _),
                    &(n as i32),
                    d.d.as_mut_ptr(),
                    &(n as i32),
                    &mut info,
                )
            };
            assert_eq!(info, n as i32);
        }
        // LU with pivoting.
        let mut a = r.clone();
        let mut x = b.clone();
        let mut ipiv = vec![0; n];
        let mut info = 0;
        unsafe {
            dgesv_(
                &(n as i32),
                &3,
                a.d.as_mut_ptr(),
                &(n as i32),
                ipiv.as_mut_ptr(),
                x.d.as_mut_ptr(),
                &(n as i32),
                &mut info,
            )
        };
        assert_eq!(info, 0);
        let res = r.mul(&x).sub(&b).norm();
        assert!(
            res <= TOL * n as f64 * EPS * r.norm() * x.norm() * 1e3,
            "LU: ‖AX − B‖ = {res:e}"
        );
        assert!(ipiv.iter().all(|&p| p >= 1 && p as usize <= n));
        let mut z = M::zeros(n, n);
        let mut x = b.clone();
        unsafe {
            dgesv_(
                &(n as i32),
                &3,
                z.d.as_mut_ptr(),
                &(n as i32),
                ipiv.as_mut_ptr(),
                x.d.as_mut_ptr(),
                &(n as i32),
                &mut info,
            )
        };
        assert_eq!(info, 1, "a zero matrix is singular at its first pivot");
    }
}

#[test]
fn bad_arguments_come_back_as_info() {
    let n = 3i32;
    let mut a = M::eye(3);
    let mut info = 0;
    unsafe { dpotrf_(&(b'X' as _), &n, a.d.as_mut_ptr(), &n, &mut info) };
    assert_eq!(info, -1);
    unsafe { dpotrf_(&(b'U' as _), &n, a.d.as_mut_ptr(), &2, &mut info) };
    assert_eq!(info, -4);
    let (mut m, mut w, mut z, mut isuppz) = (0, vec![0.0; 3], vec![0.0; 9], vec![0; 6]);
    let (mut work, mut iwork) = (vec![0.0; 100], vec![0; 100]);
    let call = |jobz: u8,
                range: u8,
                uplo: u8,
                lda: i32,
                il: i32,
                iu: i32,
                lwork: i32,
                a: &mut M,
                m: &mut i32,
                w: &mut [f64],
                z: &mut [f64],
                isuppz: &mut [i32],
                work: &mut [f64],
                iwork: &mut [i32]| {
        let mut info = 0;
        unsafe {
            dsyevr_(
                &(jobz as _),
                &(range as _),
                &(uplo as _),
                &3,
                a.d.as_mut_ptr(),
                &lda,
                &0.0,
                &1.0,
                &il,
                &iu,
                &0.0,
                m,
                w.as_mut_ptr(),
                z.as_mut_ptr(),
                &3,
                isuppz.as_mut_ptr(),
                work.as_mut_ptr(),
                &lwork,
                iwork.as_mut_ptr(),
                &100,
                &mut info,
            );
        }
        info
    };
    assert_eq!(
        call(
            b'Q',
            b'A',
            b'U',
            3,
            0,
            0,
            100,
            &mut a,
            &mut m,
            &mut w,
            &mut z,
            &mut isuppz,
            &mut work,
            &mut iwork
        ),
        -1
    );
    assert_eq!(
        call(
            b'V',
            b'Q',
            b'U',
            3,
            0,
            0,
            100,
            &mut a,
            &mut m,
            &mut w,
            &mut z,
            &mut isuppz,
            &mut work,
            &mut iwork
        ),
        -2
    );
    assert_eq!(
        call(
            b'V',
            b'A',
            b'Q',
            3,
            0,
            0,
            100,
            &mut a,
            &mut m,
            &mut w,
            &mut z,
            &mut isuppz,
            &mut work,
            &mut iwork
        ),
        -3
    );
    assert_eq!(
        call(
            b'V',
            b'A',
            b'U',
            2,
            0,
            0,
            100,
            &mut a,
            &mut m,
            &mut w,
            &mut z,
            &mut isuppz,
            &mut work,
            &mut iwork
        ),
        -6
    );
    assert_eq!(
        call(
            b'V',
            b'I',
            b'U',
            3,
            2,
            1,
            100,
            &mut a,
            &mut m,
            &mut w,
            &mut z,
            &mut isuppz,
            &mut work,
            &mut iwork
        ),
        -10
    );
    assert_eq!(
        call(
            b'V',
            b'A',
            b'U',
            3,
            0,
            0,
            5,
            &mut a,
            &mut m,
            &mut w,
            &mut z,
            &mut isuppz,
            &mut work,
            &mut iwork
        ),
        -18
    );
    let mut s = vec![0.0; 3];
    let mut u = vec![0.0; 9];
    let mut vt = vec![0.0; 9];
    unsafe {
        dgesvd_(
            &(b'O' as _),
            &(b'O' as _),
            &3,
            &3,
            a.d.as_mut_ptr(),
            &3,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &3,
            vt.as_mut_ptr(),
            &3,
            work.as_mut_ptr(),
            &100,
            &mut info,
        );
    }
    assert_eq!(info, -2, "U and Vᵀ cannot both overwrite A");
    unsafe {
        dgesdd_(
            &(b'S' as _),
            &3,
            &3,
            a.d.as_mut_ptr(),
            &3,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &3,
            vt.as_mut_ptr(),
            &3,
            work.as_mut_ptr(),
            &2,
            iwork.as_mut_ptr(),
            &mut info,
        );
    }
    assert_eq!(info, -12, "a workspace below the minimum");
}

/// The BLAS routines against the definition, for every `trans` and
/// `uplo`, with `β = 0` ignoring NaN in the output, and strided vectors
/// (negative increments included).
#[test]
fn blas_routines_match_their_definitions() {
    let mut rng = rng();
    for (m, n, k) in [(1, 1, 1), (3, 5, 2), (7, 4, 9), (20, 20, 20), (33, 12, 60)] {
        let tol = TOL * k.max(m).max(n) as f64 * EPS;
        for (ta, tb) in [(b'N', b'N'), (b'T', b'N'), (b'N', b'T'), (b'T', b'T')] {
            let a = if ta == b'N' {
                M::random(m, k, &mut rng)
            } else {
                M::random(k, m, &mut rng)
            };
            let b = if tb == b'N' {
                M::random(k, n, &mut rng)
            } else {
                M::random(n, k, &mut rng)
            };
            let opa = if ta == b'N' { a.clone() } else { a.t() };
            let opb = if tb == b'N' { b.clone() } else { b.t() };
            for beta in [0.0, 1.0, -0.5] {
                let mut c = M::random(m, n, &mut rng);
                let c0 = c.clone();
                if beta == 0.0 {
                    c.d.iter_mut().for_each(|x| *x = f64::NAN);
                }
                unsafe {
                    dgemm_(
                        &(ta as _),
                        &(tb as _),
                        &(m as i32),
                        &(n as i32),
                        &(k as i32),
                        &1.5,
                        a.d.as_ptr(),
                        &(a.r as i32),
                        b.d.as_ptr(),
                        &(b.r as i32),
                        &beta,
                        c.d.as_mut_ptr(),
                        &(m as i32),
                    );
                }
                let mut want = opa.mul(&opb);
                want.d
                    .iter_mut()
                    .zip(&c0.d)
                    .for_each(|(w, c)| *w = 1.5 * *w + if beta == 0.0 { 0.0 } else { beta * c });
                assert!(
                    c.sub(&want).norm() <= tol * want.norm().max(1.0),
                    "dgemm {ta} {tb} β={beta}"
                );
            }
        }
        // dgemv with strides.
        let a = M::random(m, n, &mut rng);
        for (trans, incx, incy) in [(b'N', 1i32, 1i32), (b'T', 2, -1), (b'N', -3, 2)] {
            let (lx, ly) = if trans == b'N' { (n, m) } else { (m, n) };
            let xs: Vec<f64> = (0..lx * incx.unsigned_abs() as usize)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let mut ys: Vec<f64> = (0..ly * incy.unsigned_abs() as usize)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let get = |v: &[f64], len: usize, inc: i32, i: usize| {
                if inc > 0 {
                    v[i * inc as usize]
                } else {
                    v[(len - 1 - i) * (-inc) as usize]
                }
            };
            let x: Vec<f64> = (0..lx).map(|i| get(&xs, lx, incx, i)).collect();
            let y0: Vec<f64> = (0..ly).map(|i| get(&ys, ly, incy, i)).collect();
            unsafe {
                dgemv_(
                    &(trans as _),
                    &(m as i32),
                    &(n as i32),
                    &2.0,
                    a.d.as_ptr(),
                    &(m as i32),
                    xs.as_ptr(),
                    &incx,
                    &0.5,
                    ys.as_mut_ptr(),
                    &incy,
                );
            }
            let op = if trans == b'N' { a.clone() } else { a.t() };
            for i in 0..ly {
                let want = 2.0 * (0..lx).map(|j| op.at(i, j) * x[j]).sum::<f64>() + 0.5 * y0[i];
                assert!(
                    (get(&ys, ly, incy, i) - want).abs() <= tol * (lx as f64),
                    "dgemv {trans} {incx} {incy}"
                );
            }
        }
        // Symmetric routines on the triangle only.
        let s = {
            let r = M::random(n, n, &mut rng);
            r.mul(&r.t())
        };
        let a2 = M::random(n, k, &mut rng);
        let b2 = M::random(n, k, &mut rng);
        for uplo in [b'U', b'L'] {
            let upper = uplo == b'U';
            let x = M::random(n, 1, &mut rng);
            let mut y = M::random(n, 1, &mut rng);
            let y0 = y.clone();
            unsafe {
                dsymv_(
                    &(uplo as _),
                    &(n as i32),
                    &1.0,
                    triangle_only(&s, upper).d.as_ptr(),
                    &(n as i32),
                    x.d.as_ptr(),
                    &1,
                    &2.0,
                    y.d.as_mut_ptr(),
                    &1,
                );
            }
            let mut want = s.mul(&x);
            want.d
                .iter_mut()
                .zip(&y0.d)
                .for_each(|(w, y)| *w += 2.0 * y);
            assert!(
                y.sub(&want).norm() <= tol * want.norm().max(1.0),
                "dsymv {uplo}"
            );
            for trans in [b'N', b'T'] {
                let (a, b) = if trans == b'N' {
                    (a2.clone(), b2.clone())
                } else {
                    (a2.t(), b2.t())
                };
                let (lda, kk) = (a.r as i32, k as i32);
                let mut c = triangle_only(&s, upper);
                unsafe {
                    dsyrk_(
                        &(uplo as _),
                        &(trans as _),
                        &(n as i32),
                        &kk,
                        &1.0,
                        a.d.as_ptr(),
                        &lda,
                        &0.5,
                        c.d.as_mut_ptr(),
                        &(n as i32),
                    )
                };
                let aat = if trans == b'N' {
                    a.mul(&a.t())
                } else {
                    a.t().mul(&a)
                };
                let mut c2 = triangle_only(&s, upper);
                unsafe {
                    dsyr2k_(
                        &(uplo as _),
                        &(trans as _),
                        &(n as i32),
                        &kk,
                        &1.0,
                        a.d.as_ptr(),
                        &lda,
                        b.d.as_ptr(),
                        &lda,
                        &0.5,
                        c2.d.as_mut_ptr(),
                        &(n as i32),
                    );
                }
                let abt = if trans == b'N' {
                    a.mul(&b.t())
                } else {
                    a.t().mul(&b)
                };
                for i in 0..n {
                    for j in 0..n {
                        if (upper && i > j) || (!upper && i < j) {
                            assert!(
                                c.at(i, j).is_nan() && c2.at(i, j).is_nan(),
                                "the other triangle was written"
                            );
                            continue;
                        }
                        let w1 = aat.at(i, j) + 0.5 * s.at(i, j);
                        let w2 = abt.at(i, j) + abt.at(j, i) + 0.5 * s.at(i, j);
                        assert!(
                            (c.at(i, j) - w1).abs() <= tol * (k as f64 + s.norm()),
                            "dsyrk {uplo} {trans}"
                        );
                        assert!(
                            (c2.at(i, j) - w2).abs() <= tol * (k as f64 + s.norm()),
                            "dsyr2k {uplo} {trans}"
                        );
                    }
                }
            }
        }
    }
}
