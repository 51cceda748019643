//! A pure-Rust provider of the eleven BLAS and LAPACK routines Clarabel's
//! dense linear algebra calls (its PSD cones and dense factorizations),
//! exported with the Fortran ABI that the `blas-sys` and `lapack-sys`
//! declarations expect (`dgemm_`, …), so that the build-time SDP solver
//! links without a system BLAS.
//!
//! | routine | what | how |
//! |---|---|---|
//! | `dgemm` | `C ← α op(A) op(B) + β C` | reference loops |
//! | `dgemv` | `y ← α op(A) x + β y` | reference loops |
//! | `dsymv` | `y ← α A x + β y`, `A` symmetric | reference loops |
//! | `dsyrk` | `C ← α A Aᵀ + β C` on a triangle | reference loops |
//! | `dsyr2k` | `C ← α (A Bᵀ + B Aᵀ) + β C` on a triangle | reference loops |
//! | `dpotrf` | Cholesky in place | LAPACK's unblocked `dpotf2`, written out |
//! | `dpotrs` | solve with the Cholesky factor | two triangular solves |
//! | `dgesv` | solve by LU with partial pivoting | LAPACK's unblocked `dgetf2`, written out |
//! | `dsyevr` | symmetric eigenpairs, all or a range | cyclic Jacobi |
//! | `dgesdd`, `dgesvd` | SVD | one-sided Jacobi |
//!
//! Every argument combination LAPACK defines is accepted (workspace
//! queries with `lwork = -1`, `uplo`, `trans`, `jobz`, `range`, leading
//! dimensions, negative increments) and bad arguments come back as
//! `info = −i`, as LAPACK's do; the BLAS routines, which have no `info`,
//! leave their outputs untouched instead of stopping the program. Only
//! double precision is provided: mpcbf runs Clarabel in `f64`.
//!
//! Every routine is plain scalar Rust in one fixed order of operations,
//! with no kernel chosen by the CPU at run time (faer, which this crate was
//! first built on, dispatches AVX2, FMA or AVX-512 kernels by CPU). So the
//! SDP solver's iterates, and with them the committed certificates, are
//! the same bits on every x86_64 machine; docs/certificate.md states the
//! guarantee.
//!
//! With the `unexported` feature the routines are ordinary Rust
//! functions, for builds that link OpenBLAS instead.

#![deny(unsafe_op_in_unsafe_fn)]

mod blas;
mod factor;
mod fortran;
mod jacobi;
mod spectral;

pub use blas::{dgemm_, dgemv_, dsymv_, dsyr2k_, dsyrk_};
pub use factor::{dgesv_, dpotrf_, dpotrs_};
pub use spectral::{dgesdd_, dgesvd_, dsyevr_};
