//! Jacobi methods for the symmetric eigenproblem and the singular value
//! decomposition, on small dense matrices.
//!
//! Why Jacobi: Clarabel's PSD cones ask for eigenvalues and SVDs of
//! matrices of order 4 to 24, hundreds of thousands of times per
//! synthesis. At that size the cyclic Jacobi methods cost no more than
//! tridiagonal or bidiagonal QR, they are at least as accurate (the
//! one-sided SVD to high relative accuracy), and they are a few plain
//! loops. Plain loops in one fixed order are the point: every operation is
//! an IEEE-754 `+ − × ÷ √`, nothing is fused or reordered, and no kernel is
//! chosen by the CPU at run time, so a synthesis gives the same bits on
//! every x86_64 machine.

/// A column-major dense matrix owned by the routines below.
#[derive(Clone, Debug)]
pub(crate) struct Dense {
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    data: Vec<f64>,
}

impl Dense {
    /// The `rows × cols` matrix with entries `f(i, j)`.
    pub(crate) fn from_fn(rows: usize, cols: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for j in 0..cols {
            for i in 0..rows {
                data.push(f(i, j));
            }
        }
        Self { rows, cols, data }
    }

    fn identity(n: usize) -> Self {
        Self::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 })
    }

    fn col(&self, j: usize) -> &[f64] {
        &self.data[j * self.rows..(j + 1) * self.rows]
    }

    fn col_mut(&mut self, j: usize) -> &mut [f64] {
        &mut self.data[j * self.rows..(j + 1) * self.rows]
    }

    /// Replaces columns `p < q` by `(c·x − s·y, s·x + c·y)`.
    fn rotate_cols(&mut self, p: usize, q: usize, c: f64, s: f64) {
        let (head, tail) = self.data.split_at_mut(q * self.rows);
        let x = &mut head[p * self.rows..(p + 1) * self.rows];
        let y = &mut tail[..self.rows];
        for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
            let (a, b) = (*xi, *yi);
            *xi = c * a - s * b;
            *yi = s * a + c * b;
        }
    }
}

impl core::ops::Index<(usize, usize)> for Dense {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        &self.data[i + j * self.rows]
    }
}

impl core::ops::IndexMut<(usize, usize)> for Dense {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        &mut self.data[i + j * self.rows]
    }
}

/// Sweeps after which a method that has not converged gives up. Both
/// converge quadratically; a few sweeps suffice for these sizes.
const MAX_SWEEPS: usize = 64;

/// `Σ xᵢ yᵢ`, in ascending `i`.
fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).fold(0.0, |s, (a, b)| s + a * b)
}

/// `‖x‖₂`, scaled by the largest entry so that it neither overflows nor
/// underflows.
fn norm(x: &[f64]) -> f64 {
    let big = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if big == 0.0 {
        return 0.0;
    }
    let s = x.iter().fold(0.0, |s, v| {
        let r = v / big;
        s + r * r
    });
    big * s.sqrt()
}

/// The indices `0..n` ordered by `key`, ties in index order.
fn order(n: usize, key: impl Fn(usize) -> f64, descending: bool) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&i, &j| {
        let o = key(i).total_cmp(&key(j));
        if descending { o.reverse() } else { o }
    });
    idx
}

/// The eigenvalues of the symmetric matrix `a` (both triangles filled) in
/// ascending order, and with `vectors` its orthonormal eigenvectors as the
/// columns of the second result, by the cyclic Jacobi method with
/// Rutishauser's thresholds (Wilkinson and Reinsch, Handbook for Automatic
/// Computation II, contribution II/1). `None` if an entry is not finite or
/// the sweeps do not converge.
pub(crate) fn symmetric_eigen(mut a: Dense, vectors: bool) -> Option<(Vec<f64>, Option<Dense>)> {
    let n = a.rows;
    if a.data.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut v = vectors.then(|| Dense::identity(n));
    let mut converged = n < 2;
    for sweep in 0..MAX_SWEEPS {
        if converged {
            break;
        }
        let mut off = 0.0;
        for q in 1..n {
            for p in 0..q {
                off += a[(p, q)].abs();
            }
        }
        if off == 0.0 {
            converged = true;
            break;
        }
        // Early sweeps rotate only the large entries; later ones zero an
        // entry outright once it no longer changes either diagonal.
        let threshold = if sweep < 3 {
            0.2 * off / (n * n) as f64
        } else {
            0.0
        };
        for p in 0..n - 1 {
            for q in p + 1..n {
                let apq = a[(p, q)];
                let g = 100.0 * apq.abs();
                let (app, aqq) = (a[(p, p)], a[(q, q)]);
                if sweep > 3 && app.abs() + g == app.abs() && aqq.abs() + g == aqq.abs() {
                    a[(p, q)] = 0.0;
                    a[(q, p)] = 0.0;
                } else if apq.abs() > threshold {
                    rotate_symmetric(&mut a, v.as_mut(), p, q);
                }
            }
        }
    }
    if !converged {
        return None;
    }
    let idx = order(n, |i| a[(i, i)], false);
    let values = idx.iter().map(|&i| a[(i, i)]).collect();
    let vecs = v.map(|v| Dense::from_fn(n, n, |i, j| v[(i, idx[j])]));
    Some((values, vecs))
}

/// One Jacobi rotation that zeroes `a[p, q]` (and `a[q, p]`), applied to
/// both sides of `a` and to the columns of `v`.
fn rotate_symmetric(a: &mut Dense, v: Option<&mut Dense>, p: usize, q: usize) {
    let n = a.rows;
    let apq = a[(p, q)];
    let g = 100.0 * apq.abs();
    let h = a[(q, q)] - a[(p, p)];
    let t = if h.abs() + g == h.abs() {
        apq / h
    } else {
        let theta = 0.5 * h / apq;
        let t = 1.0 / (theta.abs() + (1.0 + theta * theta).sqrt());
        if theta < 0.0 { -t } else { t }
    };
    let c = 1.0 / (1.0 + t * t).sqrt();
    let s = t * c;
    let tau = s / (1.0 + c);
    a[(p, p)] -= t * apq;
    a[(q, q)] += t * apq;
    a[(p, q)] = 0.0;
    a[(q, p)] = 0.0;
    for r in 0..n {
        if r == p || r == q {
            continue;
        }
        let (g, h) = (a[(r, p)], a[(r, q)]);
        let (np, nq) = (g - s * (h + g * tau), h + s * (g - h * tau));
        a[(r, p)] = np;
        a[(p, r)] = np;
        a[(r, q)] = nq;
        a[(q, r)] = nq;
    }
    if let Some(v) = v {
        for r in 0..n {
            let (g, h) = (v[(r, p)], v[(r, q)]);
            v[(r, p)] = g - s * (h + g * tau);
            v[(r, q)] = h + s * (g - h * tau);
        }
    }
}

/// A singular value decomposition `A = U Σ Vᵀ`.
pub(crate) struct Svd {
    /// The singular values, descending.
    pub(crate) s: Vec<f64>,
    /// `U`: m × m when full, else m × min(m, n).
    pub(crate) u: Dense,
    /// `V`: n × n when full, else n × min(m, n).
    pub(crate) v: Dense,
}

/// The SVD of an m × n matrix by the one-sided Jacobi method (Hestenes),
/// on `A` when it is tall and on `Aᵀ` when it is wide. With `full` the
/// singular vectors are completed to orthonormal bases of ℝᵐ and ℝⁿ.
/// `None` if an entry is not finite or the sweeps do not converge.
pub(crate) fn svd(a: &Dense, full: bool) -> Option<Svd> {
    let (m, n) = (a.rows, a.cols);
    if a.data.iter().any(|v| !v.is_finite()) {
        return None;
    }
    if m >= n {
        let (s, u, v) = tall_svd(a.clone())?;
        let u = if full { complete(u, m) } else { u };
        Some(Svd { s, u, v })
    } else {
        // Aᵀ = U' Σ V'ᵀ gives A = V' Σ U'ᵀ.
        let at = Dense::from_fn(n, m, |i, j| a[(j, i)]);
        let (s, u_t, v_t) = tall_svd(at)?;
        let v = if full { complete(u_t, n) } else { u_t };
        Some(Svd { s, u: v_t, v })
    }
}

/// The thin SVD of a tall m × n matrix: σ descending, `U` (m × n) with
/// orthonormal columns, `V` (n × n) orthogonal.
fn tall_svd(mut w: Dense) -> Option<(Vec<f64>, Dense, Dense)> {
    let (m, n) = (w.rows, w.cols);
    let mut v = Dense::identity(n);
    // Columns whose cosine is below m·ε are orthogonal to working
    // precision: the dot product itself is only that accurate.
    let tol = m as f64 * f64::EPSILON;
    let mut converged = n < 2;
    for _ in 0..MAX_SWEEPS {
        if converged {
            break;
        }
        converged = true;
        for p in 0..n - 1 {
            for q in p + 1..n {
                let (x, y) = (w.col(p), w.col(q));
                let gamma = dot(x, y);
                let (nx, ny) = (norm(x), norm(y));
                if gamma == 0.0 || gamma.abs() <= tol * nx * ny {
                    continue;
                }
                converged = false;
                // The rotation that makes the two columns orthogonal.
                let zeta = (ny - nx) * (ny + nx) / (2.0 * gamma);
                let t = if zeta.abs() > 1e150 {
                    0.5 / zeta
                } else {
                    let t = 1.0 / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                    if zeta < 0.0 { -t } else { t }
                };
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                w.rotate_cols(p, q, c, s);
                v.rotate_cols(p, q, c, s);
            }
        }
    }
    if !converged {
        return None;
    }
    let norms: Vec<f64> = (0..n).map(|j| norm(w.col(j))).collect();
    let idx = order(n, |j| norms[j], true);
    let s: Vec<f64> = idx.iter().map(|&j| norms[j]).collect();
    let v = Dense::from_fn(n, n, |i, j| v[(i, idx[j])]);
    let mut u = Dense::from_fn(m, n, |i, j| {
        let (col, sj) = (idx[j], s[j]);
        if sj > 0.0 { w[(i, col)] / sj } else { 0.0 }
    });
    // A zero singular value leaves its left vector free: any unit vector
    // orthogonal to the others.
    let known: Vec<bool> = s.iter().map(|&sj| sj > 0.0).collect();
    fill_orthonormal(&mut u, &known);
    Some((s, u, v))
}

/// `q` (m × k, orthonormal columns) extended to an m × m orthogonal
/// matrix.
fn complete(q: Dense, m: usize) -> Dense {
    let k = q.cols;
    let mut full = Dense::from_fn(m, m, |i, j| if j < k { q[(i, j)] } else { 0.0 });
    let known: Vec<bool> = (0..m).map(|j| j < k).collect();
    fill_orthonormal(&mut full, &known);
    full
}

/// Fills the columns of `q` not marked `known` with unit vectors
/// orthogonal to every other column: each time the coordinate vector that
/// keeps the most of its length after two rounds of Gram–Schmidt against
/// the columns so far (the first such, on ties).
fn fill_orthonormal(q: &mut Dense, known: &[bool]) {
    let m = q.rows;
    let mut done: Vec<usize> = (0..q.cols).filter(|&j| known[j]).collect();
    for j in (0..q.cols).filter(|&j| !known[j]) {
        let mut best: Option<(f64, Vec<f64>)> = None;
        for e in 0..m {
            let mut x: Vec<f64> = (0..m).map(|i| if i == e { 1.0 } else { 0.0 }).collect();
            for _ in 0..2 {
                for &d in &done {
                    let c = dot(q.col(d), &x);
                    for (xi, qi) in x.iter_mut().zip(q.col(d)) {
                        *xi -= c * qi;
                    }
                }
            }
            let len = norm(&x);
            if best.as_ref().is_none_or(|(b, _)| len > *b) {
                best = Some((len, x));
            }
        }
        if let Some((len, x)) = best {
            for (qi, xi) in q.col_mut(j).iter_mut().zip(&x) {
                *qi = xi / len;
            }
        }
        done.push(j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn product(a: &Dense, b: &Dense) -> Dense {
        Dense::from_fn(a.rows, b.cols, |i, j| {
            (0..a.cols).fold(0.0, |s, l| s + a[(i, l)] * b[(l, j)])
        })
    }

    fn orthonormality_error(q: &Dense) -> f64 {
        let mut worst = 0.0f64;
        for i in 0..q.cols {
            for j in 0..q.cols {
                let want = if i == j { 1.0 } else { 0.0 };
                worst = worst.max((dot(q.col(i), q.col(j)) - want).abs());
            }
        }
        worst
    }

    /// A deterministic pseudo-random matrix with entries in [-1, 1].
    fn sample(rows: usize, cols: usize, seed: u64) -> Dense {
        Dense::from_fn(rows, cols, |i, j| {
            let mut h = seed ^ ((i * 7919 + j * 104729) as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            h ^= h >> 31;
            h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
            h ^= h >> 29;
            (h >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
    }

    #[test]
    fn eigenpairs_reconstruct_and_are_orthonormal() {
        // Tolerance: 1e-13 relative to ‖A‖ for orders up to 24.
        for (n, seed) in [(1, 1), (2, 2), (5, 3), (10, 4), (24, 5)] {
            let r = sample(n, n, seed);
            let a = Dense::from_fn(n, n, |i, j| r[(i, j)] + r[(j, i)]);
            let (w, v) = symmetric_eigen(a.clone(), true).unwrap();
            let v = v.unwrap();
            assert!(w.windows(2).all(|p| p[0] <= p[1]), "{w:?}");
            assert!(orthonormality_error(&v) <= 1e-13);
            let av = product(&a, &v);
            for j in 0..n {
                for i in 0..n {
                    let err = (av[(i, j)] - w[j] * v[(i, j)]).abs();
                    assert!(err <= 1e-13 * n as f64, "n = {n}: {err:e}");
                }
            }
        }
    }

    #[test]
    fn singular_triples_reconstruct_for_every_shape() {
        for (m, n, full) in [
            (6, 6, false),
            (9, 4, true),
            (4, 9, true),
            (7, 3, false),
            (3, 7, false),
        ] {
            let a = sample(m, n, (m * 31 + n) as u64);
            let f = svd(&a, full).unwrap();
            assert!(f.s.windows(2).all(|p| p[0] >= p[1]));
            assert!(orthonormality_error(&f.u) <= 1e-13);
            assert!(orthonormality_error(&f.v) <= 1e-13);
            let k = m.min(n);
            for i in 0..m {
                for j in 0..n {
                    let sum = (0..k).fold(0.0, |s, l| s + f.u[(i, l)] * f.s[l] * f.v[(j, l)]);
                    assert!((sum - a[(i, j)]).abs() <= 1e-13, "{m}×{n} ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn rank_deficient_input_still_gets_orthonormal_vectors() {
        // Rank one, and the zero matrix: the free left vectors are filled.
        let a = Dense::from_fn(5, 5, |i, j| (i + 1) as f64 * (j as f64 - 2.0));
        let f = svd(&a, false).unwrap();
        assert!(f.s[1..].iter().all(|&s| s <= 1e-13 * f.s[0]));
        assert!(orthonormality_error(&f.u) <= 1e-13);
        let z = svd(&Dense::from_fn(4, 4, |_, _| 0.0), true).unwrap();
        assert!(z.s.iter().all(|&s| s == 0.0));
        assert!(orthonormality_error(&z.u) <= 1e-15);
        assert!(symmetric_eigen(Dense::from_fn(3, 3, |_, _| f64::NAN), false).is_none());
    }
}
