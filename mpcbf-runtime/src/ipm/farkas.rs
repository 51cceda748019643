//! A certificate that a subproblem has no feasible point, checked from the
//! duals of an iterate (a Farkas certificate for convex constraints).
//!
//! Every row `c_i(U)` of a problem here is convex in the inputs `U` (the
//! states are affine in `U`, and each row is convex in `(x, u)`), so for
//! duals `z ≥ 0` and any `U'` in the input box,
//!
//! ```text
//! zᵀc(U') ≥ zᵀc(U) + ρᵀ(U' − U),   ρ = ∇_U (zᵀc)(U),
//! ```
//!
//! and a feasible `U'` has `zᵀc(U') ≤ 0`. Hence if the right-hand side's
//! minimum over the box,
//!
//! ```text
//! L = zᵀc(U) + Σ_j min(ρ_j (lo_j − U_j), ρ_j (hi_j − U_j)),
//! ```
//!
//! is positive, no input sequence in the box satisfies every constraint.
//!
//! An ellipsoid's row `q(x) = ‖x − x̄‖²_P − ℓ` (the terminal set) is far
//! from its tangent once the duals push hard on it, so it gets a bound of
//! its own: with `d = x − x̄` at the iterate, every `x'` in the ellipsoid has
//! `2dᵀP(x' − x̄) ≤ 2√ℓ ‖d‖_P` (Cauchy–Schwarz in the `P` metric), so the
//! term `z_q · 2(dᵀP(x' − x̄) − √ℓ ‖d‖_P)`, which has the tangent's gradient,
//! is at most zero at every feasible point. It exceeds the tangent's term
//! by `z_q (‖d‖_P − √ℓ)²`, with `‖d‖²_P = q(x) + ℓ`, and that is all `L`
//! gains. (It is the tangent taken where the ray from `x̄` to `x` meets the
//! ellipsoid's boundary: the support function of the ellipsoid along the
//! dual's direction.)
//!
//! On an infeasible problem the interior point's duals grow along such a
//! direction, and `L` turns positive many iterations before they grow by
//! the million that the explosion test waits for (over every spec's
//! scenarios, 33,667 → 29,162 iterations, commit 164567a).

use super::pattern;
use super::residuals::add_constraint_gradients;
use super::riccati::{Gradients, backward};
use super::work_areas::View;
use super::{Dynamics, Shape, Stages};
use crate::dense::sqrt;

/// How far above rounding `L` must be: a fraction of the magnitudes it
/// sums, far above the `O(p · ε)` relative error of the sums.
const MARGIN: f64 = 1e-9;

/// Whether the duals `z` of the iterate `u` prove that no input sequence
/// within `lo ≤ U ≤ hi` satisfies the constraints (the bound `L` above is
/// positive). Uses `gx`, `gu`, `kk`, `v1` and `v2` as scratch, which the
/// next direction overwrites; needs the constraint values and Jacobian
/// rows of the iterate, as the iteration loop leaves them.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn certifies_infeasible<P: Stages, const V: bool>(
    dy: &Dynamics<'_>,
    prob: &P,
    s: Shape,
    w: &mut View<'_>,
    u: &[f64],
    lo: &[f64],
    hi: &[f64],
    written: bool,
) -> bool {
    // The box's term is at most zero (U itself is in the box) and the
    // ellipsoids' gain is small next to it until the duals have grown, so a
    // dot product decides most iterates before the gradient is formed.
    // The gain is a sum of nonnegative terms: its magnitude is itself.
    let gain = ellipsoid_gain(prob, s, w.z, w.c);
    let (mut bound, mut scale) = (gain, gain);
    for (z, c) in w.z.iter().zip(w.c.iter()) {
        bound += z * c;
        scale += (z * c).abs();
    }
    if !(bound > MARGIN * scale) {
        return false;
    }
    w.gx.fill(0.0);
    w.gu.fill(0.0);
    add_constraint_gradients(s, w.jac, w.one, |k| prob.count(k), w.z, w.gx, w.gu);
    if !backward::<P::Kernels, V>(
        dy,
        s,
        Gradients::of_constraints(w, pattern::whole::<V>(s)),
        written,
    ) {
        return false;
    }
    for (((rho, u), lo), hi) in w.kk.iter().zip(u).zip(lo).zip(hi) {
        // A zero gradient adds nothing, whatever the bounds (0 · ∞ is NaN).
        if *rho == 0.0 {
            continue;
        }
        let least = (rho * (lo - u)).min(rho * (hi - u));
        bound += least;
        scale += least.abs();
    }
    // NaN anywhere fails the comparison: no certificate.
    bound > MARGIN * scale
}

/// `Σ z_q (‖d‖_P − √ℓ)²` over the ellipsoids' rows
/// ([`Stages::ellipsoid_level`]).
#[inline(always)]
fn ellipsoid_gain<P: Stages>(prob: &P, s: Shape, z: &[f64], c: &[f64]) -> f64 {
    let (mut gain, mut off) = (0.0, 0);
    for k in 0..=s.n {
        let m = prob.count(k);
        let (Some(zk), Some(ck)) = (z.get(off..off + m), c.get(off..off + m)) else {
            break;
        };
        off += m;
        for (i, (z, c)) in zk.iter().zip(ck).enumerate() {
            if let Some(level) = prob.ellipsoid_level(k, i) {
                let gap = sqrt((c + level).max(0.0)) - sqrt(level.max(0.0));
                gain += z * gap * gap;
            }
        }
    }
    gain
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec;

    use super::super::residuals::{eval_all, rollout};
    use super::super::work_areas::{SolveSizes, View};
    use super::super::{
        Dynamics, Generic, Outcome, Problem, Settings, Shape, StageCost, Stages, Termination, Work,
        solve, work_len,
    };
    use super::certifies_infeasible;

    /// `x⁺ = x + u` over `n` stages from `x_0 = 0`, `|u| ≤ 1`, cost
    /// `½u² + ½x²` per stage, the bound `x_k ≤ cap` at stages 1 … N and the
    /// terminal interval `4 (x_N − center)² ≤ 1`, named an ellipsoid's row
    /// when `ellipsoid` is set. `x_N` reaches `[−n, min(n, cap)]`, so the
    /// problem is feasible exactly when `center ≤ min(n, cap) + 1/2` (for
    /// `center ≥ 0`).
    struct Reach {
        n: usize,
        cap: f64,
        center: f64,
        ellipsoid: bool,
    }

    impl Reach {
        /// The farthest center a plan can end around.
        fn reach(&self) -> f64 {
            (self.n as f64).min(self.cap) + 0.5
        }
    }

    const ZERO: [f64; 1] = [0.0];
    const ONE: [f64; 1] = [1.0];

    impl Stages for Reach {
        type Kernels = Generic;
        fn shape(&self) -> Shape {
            Shape {
                nx: 1,
                nu: 1,
                n: self.n,
                p: self.n + 1,
                na: 1,
            }
        }
        fn cost(&self, _: usize) -> StageCost<'_> {
            StageCost {
                q: &ONE,
                m: &ZERO,
                r: &ONE,
                qv: &ZERO,
                rv: &ZERO,
                constant: 0.0,
            }
        }
        fn count(&self, k: usize) -> usize {
            match k {
                0 => 0,
                k if k == self.n => 2,
                _ => 1,
            }
        }
        fn eval(&mut self, k: usize, x: &[f64], _: &[f64], c: &mut [f64], j: &mut [f64], _: bool) {
            if c.is_empty() {
                return;
            }
            j.fill(0.0);
            c[0] = x[0] - self.cap;
            j[0] = 1.0;
            if k == self.n {
                let d = x[0] - self.center;
                c[1] = 4.0 * d * d - 1.0;
                j[2] = 8.0 * d;
            }
        }
        fn ellipsoid_level(&self, k: usize, i: usize) -> Option<f64> {
            (self.ellipsoid && k == self.n && i == 1).then_some(1.0)
        }
        fn add_hessian(&mut self, k: usize, _: &[f64], w: &[f64], hxx: &mut [f64]) {
            if k == self.n {
                hxx[0] += w[1] * 8.0;
            }
        }
    }

    /// Whether duals `z` at inputs `u` certify `r` infeasible.
    fn certifies(r: &mut Reach, u: &[f64], z: &[f64]) -> bool {
        let s = r.shape();
        let mut buf = vec![0.0; View::len(SolveSizes::of(s, s.p))];
        let (mut v, _) = View::carve(&mut buf, SolveSizes::of(s, s.p)).unwrap();
        let dy = Dynamics {
            a: &[1.0],
            b: &[1.0],
            c: &[0.0],
            varying: false,
        };
        rollout::<false>(&dy, s, &[0.0], u, v.xs);
        assert!(eval_all(r, s, v.xs, u, v.c, v.jac, v.one, true));
        v.z.copy_from_slice(z);
        let (lo, hi) = (vec![-1.0; s.n], vec![1.0; s.n]);
        certifies_infeasible::<Reach, false>(&dy, r, s, &mut v, u, &lo, &hi, false)
    }

    /// A reproducible stream in [0, 1).
    fn stream(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn no_duals_certify_a_feasible_problem() {
        // The certificate is a proof: for a feasible problem no duals at
        // any inputs may give one. Random inputs in the box and random
        // duals over twelve orders of magnitude, on problems feasible by a
        // margin down to 10⁻⁹ (the edge itself: `center = reach`).
        let mut next = stream(17);
        for (n, cap) in [(4, 100.0), (4, 2.5), (9, 1.0)] {
            for inside in [1.0, 0.1, 1e-3, 1e-9, 0.0] {
                let mut r = Reach {
                    n,
                    cap,
                    center: 0.0,
                    ellipsoid: true,
                };
                r.center = r.reach() - inside;
                for _ in 0..2000 {
                    let u: vec::Vec<f64> = (0..n).map(|_| 2.0 * next() - 1.0).collect();
                    let z: vec::Vec<f64> = (0..=n)
                        .map(|_| 10f64.powf(12.0 * next() - 6.0) * f64::from(next() < 0.8))
                        .collect();
                    assert!(
                        !certifies(&mut r, &u, &z),
                        "n {n}, cap {cap}, {inside} inside: u {u:?}, z {z:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_natural_duals_certify_an_unreachable_interval() {
        // Beyond reach by 0.1 (x_N = 4 at most, d = −0.6), with the inputs
        // at their upper bound and all the weight on the terminal row: the
        // box's term is zero (U is at the best corner), so the bound is
        // 4d² − 1 + (2|d| − 1)² = 0.48. With the state
        // bound as the obstacle (`cap` below `n`) the bound's and the
        // terminal row's duals together certify it, and neither alone does.
        let mut free = Reach {
            n: 4,
            cap: 100.0,
            center: 4.6,
            ellipsoid: true,
        };
        let terminal = [0.0, 0.0, 0.0, 0.0, 1.0];
        assert!(certifies(&mut free, &[1.0; 4], &terminal));
        // At u = (1, 1, 1, ½), x_N = 3.5 and d = −1.1: the tangent's bound is
        // 4d² − 1 − 8|d|·½ = −0.56, no proof; the ellipsoid's adds
        // (2|d| − 1)² = 1.44 and proves it.
        let inner = [1.0, 1.0, 1.0, 0.5];
        assert!(certifies(&mut free, &inner, &terminal));
        free.ellipsoid = false;
        assert!(!certifies(&mut free, &inner, &terminal));
        // cap 2.5: x_N ≤ 2.5 and x_N ≥ center − ½ = 2.6 conflict. At
        // u = (1, 1, 0.5, 0) (x_N = 2.5), z on the stage-N bound and the
        // terminal row balance their gradients in x_N (d = −0.6):
        // z_b = −8d·z_t = 4.8·z_t, and the bound is 4·0.36 − 1 + 0.2² = 0.48.
        let mut capped = Reach {
            n: 4,
            cap: 2.5,
            center: 3.1,
            ellipsoid: true,
        };
        let u = [1.0, 1.0, 0.5, 0.0];
        assert!(certifies(&mut capped, &u, &[0.0, 0.0, 0.0, 4.8, 1.0]));
        assert!(!certifies(&mut capped, &u, &[0.0, 0.0, 0.0, 4.8, 0.0]));
        assert!(!certifies(&mut capped, &u, &[0.0, 0.0, 0.0, 0.0, 1.0]));
    }

    /// Solves `r`; the outcome and the largest dual (bounds' included) at the
    /// end.
    fn solve_reach(r: &mut Reach) -> (Outcome, f64) {
        let s = r.shape();
        let mut buf = vec![0.0; work_len(s)];
        let mut work = Work::new(&mut buf, s).unwrap();
        let mut u = vec![0.0; s.n];
        let (lo, hi) = (vec![-1.0; s.n], vec![1.0; s.n]);
        let problem = Problem {
            dynamics: Dynamics {
                a: &[1.0],
                b: &[1.0],
                c: &[0.0],
                varying: false,
            },
            stages: r,
            x0: &[0.0],
            lo: &lo,
            hi: &hi,
        };
        let out = solve(problem, &mut work, &mut u, &Settings::default(), None);
        let d = work.duals();
        let zmax = d.z.iter().chain(d.zb).fold(0.0f64, |m, z| m.max(*z));
        (out, zmax)
    }

    /// Terminal intervals beyond reach by `gap`, and within it by `gap`.
    const GAPS: [f64; 6] = [0.002, 0.01, 0.05, 0.2, 1.0, 5.0];

    #[test]
    fn a_feasible_problem_is_never_certified_infeasible() {
        // Centers inside what the inputs and the state bound can reach, down to
        // 0.002 from its edge: the certificate is a proof, so it must never
        // stop one of these, and the solve converges.
        for (n, cap) in [(5, 100.0), (5, 3.0), (12, 2.5)] {
            for ellipsoid in [false, true] {
                for gap in GAPS {
                    let mut r = Reach {
                        n,
                        cap,
                        center: 0.0,
                        ellipsoid,
                    };
                    r.center = r.reach() - gap;
                    let (out, _) = solve_reach(&mut r);
                    assert!(
                        out.termination == Termination::Converged,
                        "n {n}, cap {cap}, center {} (gap {gap} inside): {out:?}",
                        r.center
                    );
                }
            }
        }
    }

    #[test]
    fn infeasibility_is_certified_long_before_the_duals_explode() {
        // Beyond reach by `gap`: the solve stops as infeasible. From 0.05 beyond
        // it stops with every dual below 10⁶, the explosion test's threshold
        // (10⁶ times the cost's scale, 1 here without linear cost terms), so the
        // certificate stopped it; closer to the edge the duals of this small
        // problem explode about as soon (8–9 iterations).
        // With `cap` below `n` the state bound, which the controller's
        // reachability test ignores, is what makes the set unreachable. The
        // ellipsoid's own bound certifies no later than its tangent alone.
        let mut faster = 0;
        for (n, cap) in [(5, 100.0), (5, 3.0), (12, 2.5)] {
            for gap in GAPS {
                let mut its = [0; 2];
                for (slot, ellipsoid) in [false, true].into_iter().enumerate() {
                    let mut r = Reach {
                        n,
                        cap,
                        center: 0.0,
                        ellipsoid,
                    };
                    r.center = r.reach() + gap;
                    let (out, zmax) = solve_reach(&mut r);
                    assert!(
                        out.termination.no_feasible_point(),
                        "n {n}, cap {cap}, gap {gap}, ellipsoid {ellipsoid}: {out:?}"
                    );
                    // The certificate, not the duals' divergence, stopped it.
                    assert!(
                        gap < 0.05
                            || (zmax < 1e6 && out.termination == Termination::ProvedInfeasible),
                        "n {n}, cap {cap}, gap {gap}: stopped with a dual of {zmax:e} ({out:?})"
                    );
                    its[slot] = out.iterations;
                }
                assert!(its[1] <= its[0], "n {n}, cap {cap}, gap {gap}: {its:?}");
                faster += usize::from(its[1] < its[0]);
            }
        }
        assert!(faster > 0, "the ellipsoid's bound never certified sooner");
    }
}
