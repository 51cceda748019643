//! The stage costs of a subproblem ([`super::Costs`]): the objective of
//! eq. 9 about the goal, a route's island or a reference, and eq. 10's.

use super::{Costs, xi_len};
use crate::dense::{dot, matvec};
use crate::model::Model;

/// Which objective a step's stage costs encode.
#[derive(Debug, Clone, Copy)]
pub enum Objective<'a> {
    /// The MPCBF controller's cost (eq. 9): `(x − goal)ᵀQ(x − goal)` at the
    /// middle stages and `P` at the last, `(u − u_goal)ᵀR(u − u_goal)`, and
    /// the rate term, at stage 0 only when the previous input is known.
    Track {
        /// Whether the previous input is known.
        previous_input: bool,
        /// The state tracked: the model's goal, or the next island's
        /// center on a route (`Model::routes`).
        goal: &'a [f64],
        /// Its equilibrium input.
        goal_input: &'a [f64],
        /// A reference trajectory that replaces `goal` and `goal_input`
        /// stage by stage: `x_ref` ((N + 1) × n) and `u_ref` (N × m).
        reference: Option<(&'a [f64], &'a [f64])>,
    },
    /// The safety filter's (eq. 10): `‖u_0 − u_ref‖² + ε‖U − U_warm‖²`.
    Filter {
        /// The reference input (none: only the regularization).
        u_ref: Option<&'a [f64]>,
        /// `U_warm`.
        warm: &'a [f64],
        /// `ε`.
        regularization: f64,
    },
}

impl Costs<'_> {
    /// The tracking terms of [`Objective::Track`]: `Q̃`'s state blocks of
    /// the middle and last stages, every stage's linear terms about the
    /// goal or the reference, and their constant, which it returns.
    #[inline(always)]
    fn track<M: Model>(
        &mut self,
        model: &M,
        goal: &[f64],
        goal_input: &[f64],
        reference: Option<(&[f64], &[f64])>,
        scratch: &mut [f64],
    ) -> f64 {
        let d = model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nxi = xi_len(d);
        let q2 = nxi * nxi;
        let cost = model.cost();
        // (x_k − t_k)ᵀW(x_k − t_k): Q at the middle stages, P at N,
        // about the goal or the reference's stage k. Stage 0's state
        // is fixed, so it has no state term.
        let mut constant = 0.0;
        for (t, w) in [(1, cost.q), (2, cost.p)] {
            // Row by row through iterators rather than indexed:
            // from nx = 4 on the optimizer cannot prove
            // `t·ξ² + i·ξ + j` in bounds, and the step path must hold
            // no panic (tests/panic-check).
            // The rows are taken one at a time, not zipped (see
            // `ipm::riccati`'s forward pass): a zip of row chunks is
            // not always inlined, and keeps a division's panic.
            if let Some(q) = self.q.get_mut(t * q2..(t + 1) * q2) {
                let (mut q_rows, mut w_rows) = (q.chunks_exact_mut(nxi), w.chunks_exact(nx));
                for _ in 0..nx {
                    let (Some(q), Some(w)) = (q_rows.next(), w_rows.next()) else {
                        break;
                    };
                    for (q, w) in q.iter_mut().zip(w) {
                        *q = 2.0 * w;
                    }
                }
            }
        }
        for k in 1..=n {
            let w = if k < n { cost.q } else { cost.p };
            let target = match reference {
                Some((xs, _)) => xs.get(k * nx..(k + 1) * nx).unwrap_or(&[]),
                None => goal,
            };
            // Without a reference the middle stages share one term,
            // computed at stage 1 and counted N − 1 times.
            let shared = reference.is_none() && k > 1 && k < n;
            if shared {
                let (head, tail) = self.qv.split_at_mut((2 * nxi).min(self.qv.len()));
                let dst = tail
                    .get_mut((k - 2) * nxi..(k - 1) * nxi)
                    .unwrap_or(&mut []);
                for (o, v) in dst.iter_mut().zip(head.iter().skip(nxi)) {
                    *o = *v;
                }
                continue;
            }
            matvec(w, nx, nx, target, scratch);
            if let Some(qv) = self.qv.get_mut(k * nxi..(k + 1) * nxi) {
                for (qv, s) in qv.iter_mut().zip(scratch.iter()).take(nx) {
                    *qv = -2.0 * s;
                }
            }
            let times = if reference.is_none() && k < n {
                (n - 1) as f64
            } else {
                1.0
            };
            constant += times * dot(target, scratch);
        }
        // (u_k − u_t,k)ᵀR(u_k − u_t,k) at every input stage.
        match reference {
            None => {
                for i in 0..nu {
                    let mut v = 0.0;
                    for j in 0..nu {
                        v += cost.r[i * nu + j] * goal_input[j];
                    }
                    for k in 0..n {
                        self.rv[k * nu + i] = -2.0 * v;
                    }
                    constant += n as f64 * goal_input[i] * v;
                }
            }
            Some((_, us)) => {
                for k in 0..n {
                    let ut = us.get(k * nu..(k + 1) * nu).unwrap_or(&[]);
                    let rv = self.rv.get_mut(k * nu..(k + 1) * nu).unwrap_or(&mut []);
                    for (i, (rv, ui)) in rv.iter_mut().zip(ut).enumerate() {
                        let row = cost.r.get(i * nu..(i + 1) * nu).unwrap_or(&[]);
                        let v = dot(row, ut);
                        *rv = -2.0 * v;
                        constant += ui * v;
                    }
                }
            }
        }
        constant
    }

    /// Writes the stage costs of `objective` for `model` (in `ξ = (x,
    /// u_{k−1})`, see the module docs) and their constant; `scratch` is
    /// `nx` long.
    #[inline(always)]
    pub fn fill<M: Model>(&mut self, model: &M, objective: Objective<'_>, scratch: &mut [f64]) {
        let d = model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let nxi = xi_len(d);
        let (q2, m1, r1) = (nxi * nxi, nxi * nu, nu * nu);
        self.q.fill(0.0);
        self.m.fill(0.0);
        self.r.fill(0.0);
        self.qv.fill(0.0);
        self.rv.fill(0.0);
        // A tiny ridge keeps R̃ positive definite when R = S = 0.
        let ridge = 1e-9;
        match objective {
            Objective::Track {
                previous_input,
                goal,
                goal_input,
                reference,
            } => {
                let cost = model.cost();
                let prev = if previous_input { 1.0 } else { 0.0 };
                // The rate term (u_k − u_{k−1})ᵀS(u_k − u_{k−1}) in ξ = (x, u_{k−1}):
                // 2S on the u_{k−1} block, −2S coupling it to u_k, 2S on u_k.
                // Stage 0 has it only when the previous input is known. A
                // model without a rate term (`Dims::rate` off, S = 0, which
                // `Controller::new` checks) has no u_{k−1} block at all.
                for (t, w) in [(0, prev), (1, 1.0)] {
                    for i in 0..nu {
                        for j in 0..nu {
                            let s2 = 2.0 * cost.s[i * nu + j] * w;
                            if d.rate {
                                self.q[t * q2 + (nx + i) * nxi + nx + j] = s2;
                                self.m[t * m1 + (nx + i) * nu + j] = -s2;
                            }
                            self.r[t * r1 + i * nu + j] = 2.0 * cost.r[i * nu + j] + s2;
                        }
                        self.r[t * r1 + i * nu + i] += ridge;
                    }
                }
                self.constant = self.track(model, goal, goal_input, reference, scratch);
            }
            Objective::Filter {
                u_ref,
                warm,
                regularization,
            } => {
                // ‖u_0 − u_ref‖² + ε‖U − U_warm‖².
                let eps = regularization;
                let mut constant = 0.0;
                for i in 0..nu {
                    self.r[i * nu + i] = 2.0 + 2.0 * eps + ridge;
                    self.r[r1 + i * nu + i] = 2.0 * eps + ridge;
                }
                for k in 0..n * nu {
                    self.rv[k] = -2.0 * eps * warm[k];
                    constant += eps * warm[k] * warm[k];
                }
                if let Some(r) = u_ref {
                    for i in 0..nu {
                        self.rv[i] -= 2.0 * r[i];
                        constant += r[i] * r[i];
                    }
                }
                self.constant = constant;
            }
        }
    }
}
