//! The tables of the tube of matrix dynamics, every one rounded outward:
//! upper bounds of `ē_k`, `T_k` and `|Φ^k|` for the exact
//! `Φ = A + B K_t` of the stored f64 numbers, not for the f64 products
//! that approximate them.
//!
//! `Φ^k` is carried as a midpoint and a radius: the f64 power `P_k` and an
//! entrywise bound `R_k ≥ |Φ^k − P_k|`. A product `fl(XY)` with inner
//! dimension `p` differs from `XY` by at most `γ_p |X||Y|` in every entry,
//! whatever the order of summation and with or without fused multiply-adds
//! (Higham, *Accuracy and Stability of Numerical Algorithms*, §3.5), so
//!
//! ```text
//! R_Φ     = γ_{n_u+1} (|A| + |B||K_t|)          ≥ |Φ − fl(A + B K_t)|
//! R_{k+1} = γ_n |Φ̃||P_k| + R_Φ |P_k| + (|Φ̃| + R_Φ) R_k
//! |Φ^k|   ≤ |P_k| + R_k
//! ```
//!
//! Every bound is itself a sum of nonnegative products computed in f64;
//! [`crate::certify::rigor::outward`] turns such a computed value into an upper
//! bound of the exact one. The nonlinear tube (`nonlinear_tube.rs`) bounds
//! the Jacobian instead and rounds every operation up; both feed
//! `crate::certify::tube::Tube`.

use nalgebra::DMatrix;

use crate::certify::rigor::{gamma, outward, up0};

/// The tables of [`tables`].
#[derive(Debug, Clone, PartialEq)]
pub struct Tables {
    /// `ē_k`, `k = 0 … N`: upper bounds of `Σ_{j<k} |Φ^j| m`.
    pub state: Vec<Vec<f64>>,
    /// `T_k` per input, `k = 0 … N − 1`: upper bounds of
    /// `Σ_{j<k} |K_t Φ^j| m`.
    pub inputs: Vec<Vec<f64>>,
    /// `T_k` per input row `a`, upper bounds of `Σ_{j<k} |aᵀ K_t Φ^j| m`.
    pub rows: Vec<Vec<f64>>,
    /// `fl(Φ^{N−1})`, the f64 power.
    pub power: DMatrix<f64>,
    /// `ρ ≥ |Φ^{N−1} diag(m) − fl(P_{N−1} diag(m))| 1`: the half-widths
    /// of a box that, added to the set the f64 generators
    /// `fl(P_{N−1} diag(m))` span, covers the exact `Φ^{N−1} W`.
    pub terminal_slack: Vec<f64>,
}

/// An upper bound of `|X||Y|` (inner dimension `p`), entry by entry. An
/// entry that came out 0 although two nonzero factors met underflowed, and
/// is bounded by the least normal float instead.
fn abs_product_up(x: &DMatrix<f64>, y: &DMatrix<f64>) -> DMatrix<f64> {
    let product = x.abs() * y.abs();
    DMatrix::from_fn(x.nrows(), y.ncols(), |i, j| {
        let v = product[(i, j)];
        let met = (0..x.ncols()).any(|l| x[(i, l)] != 0.0 && y[(l, j)] != 0.0);
        if v == 0.0 && met {
            f64::MIN_POSITIVE
        } else {
            outward(v, x.ncols())
        }
    })
}

/// An upper bound of `|XY|` for the exact product of two f64 matrices:
/// `|fl(XY)| + γ_p |X||Y|`.
pub fn product_bound(x: &DMatrix<f64>, y: &DMatrix<f64>) -> DMatrix<f64> {
    let rounding = scale_up(&abs_product_up(x, y), gamma(x.ncols() as u64));
    sum_up(&(x * y).abs(), &rounding)
}

/// `a + b`, entrywise, rounded up (both nonnegative).
fn sum_up(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    a.zip_map(b, |a, b| up0(a + b))
}

/// `c · a`, entrywise, rounded up (`c ≥ 0`, `a ≥ 0`); a product that
/// underflows is bounded by the least normal float.
fn scale_up(a: &DMatrix<f64>, c: f64) -> DMatrix<f64> {
    a.map(|v| {
        let p = v * c;
        if p == 0.0 && v != 0.0 && c != 0.0 {
            f64::MIN_POSITIVE
        } else {
            up0(p)
        }
    })
}

/// An upper bound of `|X Φ^k|` for an exact `X`, given `fl(X)` (`x`) with
/// entrywise error at most `x_err`, and `Φ^k` as `(P_k, R_k)` with
/// `U_k ≥ |Φ^k|`: `|fl(x P_k)| + γ_n |x||P_k| + |x| R_k + x_err U_k`.
fn times_power_up(
    x: &DMatrix<f64>,
    x_err: &DMatrix<f64>,
    p: &DMatrix<f64>,
    r: &DMatrix<f64>,
    u: &DMatrix<f64>,
) -> DMatrix<f64> {
    let n = p.nrows();
    let product = (x * p).abs();
    let rounding = scale_up(&abs_product_up(x, p), gamma(n as u64));
    let spread = abs_product_up(x, r);
    let carried = abs_product_up(x_err, u);
    sum_up(&sum_up(&product, &rounding), &sum_up(&spread, &carried))
}

/// The tables of the tube with gain `K_t` (`gain`) for `x⁺ = A x + B u`
/// under `|w| ≤ m`, over `horizon` stages, for the input rows `rows`
/// (one row of `a` per row, m columns).
pub fn tables(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    gain: &DMatrix<f64>,
    m: &[f64],
    rows: &DMatrix<f64>,
    horizon: usize,
) -> Tables {
    let (n, nu) = (a.nrows(), b.ncols());
    let mv = DMatrix::from_column_slice(n, 1, m);
    let phi = a + b * gain;
    let phi_err = scale_up(
        &sum_up(&a.abs(), &abs_product_up(b, gain)),
        gamma(nu as u64 + 1),
    );
    let phi_abs = phi.abs();
    // The rows' `aᵀK_t`, with their own rounding.
    let row_gain = rows * gain;
    let row_gain_err = scale_up(&abs_product_up(rows, gain), gamma(nu as u64));
    let no_error = DMatrix::zeros(nu, n);
    let mut p = DMatrix::identity(n, n);
    let mut r = DMatrix::zeros(n, n);
    let mut state = vec![vec![0.0; n]];
    let mut inputs = vec![vec![0.0; nu]];
    let mut row_t = vec![vec![0.0; rows.nrows()]];
    for k in 0..horizon {
        let bound = sum_up(&p.abs(), &r);
        let step = abs_product_up(&bound, &mv);
        state.push(add_up(&state[k], &step));
        // Inputs are tightened at stages 0 … N − 1 only, and Φ^{N−1} is the
        // last power needed.
        if k + 1 == horizon {
            break;
        }
        let kp = times_power_up(gain, &no_error, &p, &r, &bound);
        inputs.push(add_up(&inputs[k], &abs_product_up(&kp, &mv)));
        let rp = times_power_up(&row_gain, &row_gain_err, &p, &r, &bound);
        row_t.push(add_up(&row_t[k], &abs_product_up(&rp, &mv)));
        let next = &phi * &p;
        let rounding = scale_up(&abs_product_up(&phi_abs, &p.abs()), gamma(n as u64));
        let from_phi = abs_product_up(&phi_err, &p);
        let carried = abs_product_up(&sum_up(&phi_abs, &phi_err), &r);
        r = sum_up(&sum_up(&rounding, &from_phi), &carried);
        p = next;
    }
    // |Φ^{N−1} diag(m) − fl(P diag(m))| 1 ≤ (R + u|P|) m: each generator
    // entry is one rounded product.
    let per_entry = sum_up(
        &r,
        &scale_up(&p.abs(), crate::certify::rigor::UNIT_ROUNDOFF),
    );
    let slack = abs_product_up(&per_entry, &mv);
    Tables {
        state,
        inputs,
        rows: row_t,
        power: p,
        terminal_slack: slack.iter().copied().collect(),
    }
}

/// `prev + step`, entrywise, rounded up.
fn add_up(prev: &[f64], step: &DMatrix<f64>) -> Vec<f64> {
    prev.iter()
        .zip(step.iter())
        .map(|(e, d)| up0(e + d))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_rational::BigRational;
    use num_traits::{Signed, Zero};
    use rand::{Rng, SeedableRng};

    type Exact = Vec<Vec<BigRational>>;

    fn exact(m: &DMatrix<f64>) -> Exact {
        (0..m.nrows())
            .map(|i| {
                (0..m.ncols())
                    .map(|j| BigRational::from_float(m[(i, j)]).unwrap())
                    .collect()
            })
            .collect()
    }

    fn mul(x: &Exact, y: &Exact) -> Exact {
        (0..x.len())
            .map(|i| {
                (0..y[0].len())
                    .map(|j| {
                        (0..y.len()).fold(BigRational::zero(), |acc, l| acc + &x[i][l] * &y[l][j])
                    })
                    .collect()
            })
            .collect()
    }

    fn add(x: &Exact, y: &Exact) -> Exact {
        x.iter()
            .zip(y)
            .map(|(a, b)| a.iter().zip(b).map(|(a, b)| a + b).collect())
            .collect()
    }

    /// `Σ_{j<k} |X Φ^j| m` for every `k ≤ horizon`, in exact arithmetic.
    fn exact_sums(x: &Exact, phi: &Exact, m: &[f64], horizon: usize) -> Vec<Vec<BigRational>> {
        let n = phi.len();
        let m: Vec<BigRational> = m
            .iter()
            .map(|v| BigRational::from_float(*v).unwrap())
            .collect();
        let mut power: Exact = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| BigRational::from_float(if i == j { 1.0 } else { 0.0 }).unwrap())
                    .collect()
            })
            .collect();
        let mut sums = vec![vec![BigRational::zero(); x.len()]];
        for k in 0..horizon {
            let xp = mul(x, &power);
            let next = sums[k]
                .iter()
                .zip(&xp)
                .map(|(s, row)| {
                    row.iter()
                        .zip(&m)
                        .fold(s.clone(), |acc, (v, m)| acc + v.abs() * m)
                })
                .collect();
            sums.push(next);
            power = mul(phi, &power);
        }
        sums
    }

    /// The tables as the tube computed them before they were rounded
    /// outward: f64 sums of f64 powers.
    fn plain_state(phi: &DMatrix<f64>, m: &[f64], horizon: usize) -> Vec<Vec<f64>> {
        let mv = DMatrix::from_column_slice(m.len(), 1, m);
        let mut power = DMatrix::identity(phi.nrows(), phi.nrows());
        let mut state = vec![vec![0.0; m.len()]];
        for k in 0..horizon {
            let step = power.abs() * &mv;
            state.push(
                state[k]
                    .iter()
                    .zip(step.iter())
                    .map(|(e, d)| e + d)
                    .collect(),
            );
            power = phi * &power;
        }
        state
    }

    fn below(computed: f64, exact: &BigRational) -> bool {
        &BigRational::from_float(computed).unwrap() < exact
    }

    /// On random plants (entries drawn so that products round), every
    /// table bounds the exact sums of the stored numbers from above, while
    /// the plain f64 tables fall below them somewhere: they were not bounds.
    #[test]
    fn every_table_bounds_the_exact_sums_and_the_plain_f64_ones_do_not() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(52);
        let (n, nu, horizon) = (3, 2, 12);
        let mut plain_below = 0;
        for _ in 0..40 {
            let mut draw =
                |r, c, s: f64| DMatrix::from_fn(r, c, |_, _| s * rng.random_range(-1.0..1.0));
            let a = draw(n, n, 0.7);
            let b = draw(n, nu, 0.3);
            let gain = draw(nu, n, 0.5);
            let rows = draw(1, nu, 1.0);
            let m: Vec<f64> = (0..n).map(|_| rng.random_range(0.001..0.1)).collect();
            let t = tables(&a, &b, &gain, &m, &rows, horizon);
            // Φ = A + B K_t exactly, from the stored numbers.
            let phi = add(&exact(&a), &mul(&exact(&b), &exact(&gain)));
            let identity: Exact = exact(&DMatrix::identity(n, n));
            let state = exact_sums(&identity, &phi, &m, horizon);
            let inputs = exact_sums(&exact(&gain), &phi, &m, horizon - 1);
            let row_gain = mul(&exact(&rows), &exact(&gain));
            let row_sums = exact_sums(&row_gain, &phi, &m, horizon - 1);
            for (k, (table, exact)) in t.state.iter().zip(&state).enumerate() {
                for (l, (v, e)) in table.iter().zip(exact).enumerate() {
                    assert!(!below(*v, e), "ē_{k}[{l}]");
                }
            }
            for k in 0..horizon {
                for (i, (v, e)) in t.inputs[k].iter().zip(&inputs[k]).enumerate() {
                    assert!(!below(*v, e), "T_{k}[{i}]");
                }
                assert!(!below(t.rows[k][0], &row_sums[k][0]), "row T_{k}");
            }
            let plain = plain_state(&(&a + &b * &gain), &m, horizon);
            plain_below += (0..=horizon)
                .flat_map(|k| (0..n).map(move |l| (k, l)))
                .filter(|&(k, l)| below(plain[k][l], &state[k][l]))
                .count();
        }
        assert!(
            plain_below > 0,
            "the plain tables never fell below: the test shows nothing"
        );
        eprintln!("plain f64 tables below the exact sums: {plain_below} entries");
    }

    /// The slack box covers the distance from the f64 generators
    /// `fl(P_{N−1} diag(m))` to the exact `Φ^{N−1} diag(m)`, row by row.
    #[test]
    fn the_terminal_slack_covers_the_generators_rounding() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (n, nu, horizon) = (3, 1, 9);
        for _ in 0..20 {
            let mut draw =
                |r, c, s: f64| DMatrix::from_fn(r, c, |_, _| s * rng.random_range(-1.0..1.0));
            let (a, b, gain) = (draw(n, n, 0.8), draw(n, nu, 0.4), draw(nu, n, 0.6));
            let m = [0.05, 0.02, 0.07];
            let t = tables(&a, &b, &gain, &m, &DMatrix::zeros(0, nu), horizon);
            let phi = add(&exact(&a), &mul(&exact(&b), &exact(&gain)));
            let mut power = exact(&DMatrix::identity(n, n));
            for _ in 0..horizon - 1 {
                power = mul(&phi, &power);
            }
            let generators =
                &t.power * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&m));
            for i in 0..n {
                let gap = (0..n).fold(BigRational::zero(), |acc, j| {
                    let true_g = &power[i][j] * BigRational::from_float(m[j]).unwrap();
                    acc + (true_g - BigRational::from_float(generators[(i, j)]).unwrap()).abs()
                });
                assert!(!below(t.terminal_slack[i], &gap), "row {i}");
            }
        }
    }
}
