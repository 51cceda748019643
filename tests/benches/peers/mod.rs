//! The classic box QP of a spec, and three solvers of it side by side:
//! mpcbf's own controller in its `classic` mode, OSQP and TinyMPC (its Rust
//! port, `tinympc-rs`). Shared by the runtime bench (`classic` group) and
//! by `tests/tests/peers.rs`, which checks that the three agree, so the
//! bench times three solvers of one problem.
//!
//! The QP, in TinyMPC's form (its ADMM caches one infinite-horizon LQR
//! policy, which fixes the terminal cost):
//!
//! ```text
//! minimize  Σ_{k<N} ½(x_k − g)ᵀQ̂(x_k − g) + ½(u_k − ū)ᵀR(u_k − ū) + ½(x_N − g)ᵀP̂(x_N − g)
//! s.t.      x_{k+1} = A_d x_k + B_d u_k,  x_0 given,  lo ≤ u_k ≤ hi,
//! ```
//!
//! with the spec's `A_d`, `B_d`, goal `g`, goal input `ū`, input bounds and
//! weights `Q`, `R`; `Q̂ = Q + ρI`, since the port adds its penalty `ρ` to
//! the state weight whether or not a state is constrained; and `P̂` the
//! cost-to-go of TinyMPC's cached policy, `LQR_ITERS` Riccati iterations on
//! `(Q + ρI, R + ρI)`. No rate term (TinyMPC has none), no safe set, no
//! terminal set and no verification: the problem classic MPC solves, which
//! is easier than eq. 9.

#![allow(dead_code)]

use mpcbf_runtime::{
    Controller, Cost, Dims, Model, SafeKind, Settings, Status, Switches, TerminalSet, workspace_len,
};
use nalgebra034::SMatrix;

/// TinyMPC's penalty `ρ` on every spec. At `ρ = 1` it converges along
/// every checked loop; the quadrotor also needs the input scaling
/// ([`BoxQp::scale`]).
pub const TINY_RHO: f64 = 1.0;

/// Riccati iterations of TinyMPC's cached policy (`FixedPolicy::new`).
pub const LQR_ITERS: usize = 1000;

/// One spec's classic box QP, row-major, in the `½` convention above.
#[derive(Debug, Clone)]
pub struct BoxQp {
    pub nx: usize,
    pub nu: usize,
    pub horizon: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    /// `Q̂ = Q + ρI`.
    pub q: Vec<f64>,
    pub r: Vec<f64>,
    /// `P̂`, TinyMPC's terminal cost.
    pub p: Vec<f64>,
    pub goal: Vec<f64>,
    pub goal_input: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// TinyMPC's penalty `ρ`.
    pub rho: f64,
    /// The input scaling `D` TinyMPC works in, `ũ = D⁻¹u`: half the box's
    /// width per input. Its ADMM has one `ρ` for every input, and the
    /// quadrotor's boxes span 6.9 N and 0.02 N·m: unscaled, it stalls with a
    /// primal residual of 0.2 after 500 iterations. The scaling changes its
    /// problem's terminal cost (the policy sees `ρ` on `ũ`), so `P̂` comes
    /// from the scaled policy and all three solvers share it.
    pub scale: Vec<f64>,
}

impl BoxQp {
    /// The QP of a (linear) generated model, with TinyMPC's penalty `rho`.
    pub fn of<M: Model, const NX: usize, const NU: usize>(m: &M, rho: f64) -> BoxQp {
        let d = m.dims();
        assert!(d.nx == NX && d.nu == NU && !d.nonlinear);
        assert!(m.c().iter().all(|&c| c == 0.0), "the QP has no affine term");
        let (a, b) = (m.a(), m.b());
        let c = m.cost();
        for i in 0..NX {
            let next = (0..NX).map(|j| a[i * NX + j] * c.goal[j]).sum::<f64>()
                + (0..NU)
                    .map(|j| b[i * NU + j] * c.goal_input[j])
                    .sum::<f64>();
            assert!(
                (next - c.goal[i]).abs() <= 1e-12 * (1.0 + c.goal[i].abs()),
                "the goal is an equilibrium of the model"
            );
        }
        let c = m.cost();
        let mut q = c.q.to_vec();
        for i in 0..NX {
            q[i * NX + i] += rho;
        }
        let qp = BoxQp {
            nx: NX,
            nu: NU,
            horizon: d.horizon,
            a: m.a().to_vec(),
            b: m.b().to_vec(),
            q,
            r: c.r.to_vec(),
            p: Vec::new(),
            goal: c.goal.to_vec(),
            goal_input: c.goal_input.to_vec(),
            lower: m.u_lower().to_vec(),
            upper: m.u_upper().to_vec(),
            rho,
            scale: (0..NU)
                .map(|i| 0.5 * (m.u_upper()[i] - m.u_lower()[i]))
                .collect(),
        };
        let p = qp.policy::<NX, NU>().1;
        BoxQp {
            p: p.transpose().iter().copied().collect(),
            ..qp
        }
    }

    fn a_mat<const NX: usize>(&self) -> SMatrix<f64, NX, NX> {
        SMatrix::from_row_slice(&self.a)
    }

    fn b_mat<const NX: usize, const NU: usize>(&self) -> SMatrix<f64, NX, NU> {
        SMatrix::from_row_slice(&self.b)
    }

    /// What TinyMPC is given, in its scaled inputs `ũ = D⁻¹u`: `A`, `B D`,
    /// the spec's `Q` (without `ρ`) and `D R D`.
    fn scaled<const NX: usize, const NU: usize>(
        &self,
    ) -> (
        SMatrix<f64, NX, NX>,
        SMatrix<f64, NX, NU>,
        SMatrix<f64, NX, NX>,
        SMatrix<f64, NU, NU>,
    ) {
        let d = SMatrix::<f64, NU, NU>::from_diagonal(&nalgebra034::SVector::from_column_slice(
            &self.scale,
        ));
        let mut q = SMatrix::<f64, NX, NX>::from_row_slice(&self.q);
        for i in 0..NX {
            q[(i, i)] -= self.rho;
        }
        let r = SMatrix::<f64, NU, NU>::from_row_slice(&self.r);
        (self.a_mat::<NX>(), self.b_mat::<NX, NU>() * d, q, d * r * d)
    }

    /// TinyMPC's policy: its gain and its cost-to-go `P̂`, by the iteration
    /// of `FixedPolicy::new`, written out here because the port keeps them
    /// private.
    fn policy<const NX: usize, const NU: usize>(
        &self,
    ) -> (SMatrix<f64, NU, NX>, SMatrix<f64, NX, NX>) {
        let (a, b, q, r) = self.scaled::<NX, NU>();
        let q_aug = q.symmetric_part() + SMatrix::<f64, NX, NX>::from_diagonal_element(self.rho);
        let r_aug = r.symmetric_part() + SMatrix::<f64, NU, NU>::from_diagonal_element(self.rho);
        let mut k = SMatrix::<f64, NU, NX>::zeros();
        let mut p = q_aug;
        for _ in 0..LQR_ITERS {
            k = (r_aug + b.transpose() * p * b)
                .try_inverse()
                .expect("R + BᵀPB is invertible")
                * (b.transpose() * p * a);
            p = a.transpose() * p * a - a.transpose() * p * b * k + q_aug;
        }
        (k, p)
    }

    /// The QP's objective (the `½` convention) of the input sequence `u`
    /// from `x0`, and whether every input is inside its bounds with `slack`.
    pub fn objective(&self, x0: &[f64], u: &[f64], slack: f64) -> (f64, bool) {
        let (nx, nu) = (self.nx, self.nu);
        let quad = |w: &[f64], v: &[f64], c: &[f64]| {
            let n = v.len();
            let mut acc = 0.0;
            for i in 0..n {
                for j in 0..n {
                    acc += (v[i] - c[i]) * w[i * n + j] * (v[j] - c[j]);
                }
            }
            0.5 * acc
        };
        let mut x = x0.to_vec();
        let mut total = 0.0;
        let mut inside = true;
        for k in 0..self.horizon {
            let uk = &u[k * nu..(k + 1) * nu];
            total += quad(&self.q, &x, &self.goal) + quad(&self.r, uk, &self.goal_input);
            for ((u, lo), hi) in uk.iter().zip(&self.lower).zip(&self.upper) {
                inside &= *u >= lo - slack && *u <= hi + slack;
            }
            x = (0..nx)
                .map(|i| {
                    (0..nx).map(|j| self.a[i * nx + j] * x[j]).sum::<f64>()
                        + (0..nu).map(|j| self.b[i * nu + j] * uk[j]).sum::<f64>()
                })
                .collect();
        }
        (total + quad(&self.p, &x, &self.goal), inside)
    }
}

/// The QP as an mpcbf model: the spec's dynamics and bounds, the QP's
/// weights, no rate term and no safe set, so the classic controller
/// (`Switches::terminal_sets` off) solves exactly the QP. Its weights are in
/// mpcbf's convention, `(x − g)ᵀQ(x − g)`: twice the QP's, the same
/// minimizer.
pub struct QpModel<M> {
    inner: M,
    qp: BoxQp,
    zeros: Vec<f64>,
}

impl<M: Model> QpModel<M> {
    pub fn new(inner: M, qp: BoxQp) -> Self {
        let zeros = vec![0.0; qp.nu * qp.nu];
        QpModel { inner, qp, zeros }
    }
}

impl<M: Model> Model for QpModel<M> {
    // Its dynamics are the model's, its state has no rate part: other
    // shapes than the model's kernels were written for.
    type Kernels = mpcbf_runtime::ipm::Generic;
    #[inline(always)]
    fn dims(&self) -> Dims {
        Dims {
            n_safe: 0,
            n_rows: 0,
            rate: false,
            ..self.inner.dims()
        }
    }
    fn a(&self) -> &[f64] {
        self.inner.a()
    }
    fn b(&self) -> &[f64] {
        self.inner.b()
    }
    fn c(&self) -> &[f64] {
        self.inner.c()
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        self.inner.step(x, u, out)
    }
    fn u_lower(&self) -> &[f64] {
        self.inner.u_lower()
    }
    fn u_upper(&self) -> &[f64] {
        self.inner.u_upper()
    }
    fn rows(&self) -> &[f64] {
        &[]
    }
    fn rows_rhs(&self) -> &[f64] {
        &[]
    }
    fn safe_kind(&self, _i: usize) -> SafeKind {
        SafeKind::Concave
    }
    fn safe_values(&self, _x: &[f64], _g: &mut [f64]) {}
    fn safe_gradient(&self, _i: usize, _x: &[f64], _grad: &mut [f64]) {}
    fn safe_hessian(&self, _i: usize, _x: &[f64], _hess: &mut [f64]) {}
    fn terminal(&self, j: usize) -> TerminalSet<'_> {
        self.inner.terminal(j)
    }
    fn cost(&self) -> Cost<'_> {
        Cost {
            q: &self.qp.q,
            r: &self.qp.r,
            s: &self.zeros,
            p: &self.qp.p,
            goal: &self.qp.goal,
            goal_input: &self.qp.goal_input,
        }
    }
}

/// mpcbf's classic controller, as the lab's switches: no terminal set, no
/// routing.
pub fn classic_switches() -> Switches {
    Switches {
        terminal_sets: false,
        route: false,
        ..Switches::FIRMWARE
    }
}

/// mpcbf's classic controller on the QP, with its own workspace.
pub struct Mpcbf<M: Model> {
    buf: Vec<f64>,
    model: Option<QpModel<M>>,
}

impl<M: Model> Mpcbf<M> {
    pub fn new(model: QpModel<M>) -> Self {
        Mpcbf {
            buf: vec![0.0; workspace_len(model.dims())],
            model: Some(model),
        }
    }

    /// The controller (built once; it borrows the workspace).
    pub fn controller(&mut self) -> Controller<'_, QpModel<M>> {
        let model = self.model.take().expect("one controller per workspace");
        let mut c =
            Controller::new(model, &mut self.buf, Settings::default()).expect("the workspace fits");
        c.set_switches(classic_switches());
        c
    }
}

/// A classic step of mpcbf: the first input, the plan's inputs and the
/// status.
pub fn mpcbf_plan<M: Model>(c: &mut Controller<'_, QpModel<M>>, x: &[f64]) -> (Status, Vec<f64>) {
    let mut u = vec![0.0; c.model().dims().nu];
    let st = c.step(x, &mut u);
    let plan = c.plan().map(|p| p.inputs.to_vec()).unwrap_or_default();
    (st, plan)
}

/// OSQP's settings in the bench and the test: its defaults (ADMM, `ρ`
/// adapted, `ε_abs = ε_rel = 10⁻³`, warm starts) with a tighter `10⁻⁵`, so
/// its inputs agree with an interior point's to what a controller applies,
/// and without printing.
pub fn osqp_settings() -> osqp::Settings {
    osqp::Settings::default()
        .verbose(false)
        .eps_abs(1e-5)
        .eps_rel(1e-5)
        .warm_start(true)
        .polish(true)
}

/// OSQP on the QP's sparse form: variables `(x_0 … x_N, u_0 … u_{N−1})`,
/// the dynamics and `x_0` as equality rows, the bounds as box rows. A step
/// changes only the bounds of the `x_0` rows.
pub struct Osqp {
    problem: osqp::Problem,
    lower: Vec<f64>,
    upper: Vec<f64>,
    nx: usize,
    nu: usize,
    horizon: usize,
}

impl Osqp {
    pub fn new(qp: &BoxQp) -> Osqp {
        let (nx, nu, n) = (qp.nx, qp.nu, qp.horizon);
        let nz = nx * (n + 1) + nu * n;
        let ux = nx * (n + 1);
        // P: blockdiag(Q̂ × N, P̂, R × N), upper triangle; q = −P z_goal.
        let mut pm = vec![0.0; nz * nz];
        let mut target = vec![0.0; nz];
        for k in 0..=n {
            let w = if k < n { &qp.q } else { &qp.p };
            for i in 0..nx {
                target[k * nx + i] = qp.goal[i];
                for j in 0..nx {
                    pm[(k * nx + i) * nz + k * nx + j] = w[i * nx + j];
                }
            }
        }
        for k in 0..n {
            for i in 0..nu {
                target[ux + k * nu + i] = qp.goal_input[i];
                for j in 0..nu {
                    pm[(ux + k * nu + i) * nz + ux + k * nu + j] = qp.r[i * nu + j];
                }
            }
        }
        let lin: Vec<f64> = (0..nz)
            .map(|i| -(0..nz).map(|j| pm[i * nz + j] * target[j]).sum::<f64>())
            .collect();
        // A: x_0 rows, dynamics rows (x_{k+1} − A x_k − B u_k = 0), bounds.
        let rows = nx * (n + 1) + nu * n;
        let mut am = vec![0.0; rows * nz];
        let (mut lo, mut hi) = (vec![0.0; rows], vec![0.0; rows]);
        for i in 0..nx {
            am[i * nz + i] = 1.0;
        }
        for k in 0..n {
            for i in 0..nx {
                let row = (k + 1) * nx + i;
                am[row * nz + (k + 1) * nx + i] = 1.0;
                for j in 0..nx {
                    am[row * nz + k * nx + j] -= qp.a[i * nx + j];
                }
                for j in 0..nu {
                    am[row * nz + ux + k * nu + j] -= qp.b[i * nu + j];
                }
            }
        }
        for k in 0..n {
            for i in 0..nu {
                let row = nx * (n + 1) + k * nu + i;
                am[row * nz + ux + k * nu + i] = 1.0;
                lo[row] = qp.lower[i];
                hi[row] = qp.upper[i];
            }
        }
        let p = osqp::CscMatrix::from_row_iter(nz, nz, pm).into_upper_tri();
        let a = osqp::CscMatrix::from_row_iter(rows, nz, am);
        let problem = osqp::Problem::new(p, &lin, a, &lo, &hi, &osqp_settings())
            .expect("OSQP accepts the QP");
        Osqp {
            problem,
            lower: lo,
            upper: hi,
            nx,
            nu,
            horizon: n,
        }
    }

    /// Solves from `x0`; the inputs and OSQP's iterations, or `None`
    /// unless it reports solved.
    pub fn solve(&mut self, x0: &[f64]) -> Option<(Vec<f64>, u32)> {
        self.lower[..self.nx].copy_from_slice(x0);
        self.upper[..self.nx].copy_from_slice(x0);
        self.problem.update_bounds(&self.lower, &self.upper);
        let ux = self.nx * (self.horizon + 1);
        match self.problem.solve() {
            st @ osqp::Status::Solved(_) => {
                let x = st.x()?;
                Some((x[ux..ux + self.nu * self.horizon].to_vec(), st.iter()))
            }
            _ => None,
        }
    }
}

/// TinyMPC's settings in the bench and the test: its port's defaults but
/// for the tolerances, `10⁻⁴` on the primal and dual residuals instead of
/// `10⁻²` (at `10⁻²` its inputs are off by a percent of the box), and up to
/// 500 iterations, checked every 5.
pub const TINY_TOL: f64 = 1e-4;
pub const TINY_MAX_ITER: usize = 500;

/// TinyMPC on the QP: `HX = N + 1` predicted states, `HU = N` inputs.
///
/// It is given the QP in deviations from the goal, `x − g` and `u − ū`
/// (the goal is an equilibrium, so the dynamics keep their form), and no
/// references: tinympc-rs 0.2.0 builds its tracking offset as
/// `A x_ref − x_ref⁺ − B u_ref`, with the sign of the `B u_ref` term
/// flipped, so with a goal input its plans are off by a constant (1.14 on
/// linear2d's first input, where the optimum is 0.50).
pub struct Tiny<const NX: usize, const NU: usize, const HX: usize, const HU: usize> {
    solver: tinympc_rs::Solver<f64, tinympc_rs::policy::FixedPolicy<f64, NX, NU>, NX, NU, HX, HU>,
    u_con:
        [tinympc_rs::Constraint<f64, tinympc_rs::time::Fixed<tinympc_rs::Box<f64, NU>>, NU, HU>; 1],
    goal: nalgebra034::SVector<f64, NX>,
    goal_input: nalgebra034::SVector<f64, NU>,
    /// `D`.
    scale: nalgebra034::SVector<f64, NU>,
}

impl<const NX: usize, const NU: usize, const HX: usize, const HU: usize> Tiny<NX, NU, HX, HU> {
    pub fn new(qp: &BoxQp) -> Self {
        assert!(HX == qp.horizon + 1 && HU == qp.horizon);
        let (a, b, q, r) = qp.scaled::<NX, NU>();
        let policy = tinympc_rs::policy::FixedPolicy::new(
            qp.rho,
            LQR_ITERS,
            &a,
            &b,
            &q,
            &r,
            &SMatrix::<f64, NX, NU>::zeros(),
        )
        .expect("TinyMPC's policy exists");
        let mut solver = tinympc_rs::Solver::new(a, b, policy);
        solver.config.prim_tol = TINY_TOL;
        solver.config.dual_tol = TINY_TOL;
        solver.config.max_iter = TINY_MAX_ITER;
        let bounds = tinympc_rs::Box {
            lower: nalgebra034::SVector::from_fn(|i, _| {
                (qp.lower[i] - qp.goal_input[i]) / qp.scale[i]
            }),
            upper: nalgebra034::SVector::from_fn(|i, _| {
                (qp.upper[i] - qp.goal_input[i]) / qp.scale[i]
            }),
        };
        use tinympc_rs::{ProjectMultiExt, ProjectSingleExt};
        let u_con = [bounds.time_fixed().constraint_owned()];
        Tiny {
            scale: nalgebra034::SVector::from_column_slice(&qp.scale),
            solver,
            u_con,
            goal: nalgebra034::SVector::from_column_slice(&qp.goal),
            goal_input: nalgebra034::SVector::from_column_slice(&qp.goal_input),
        }
    }

    /// TinyMPC's solve from `x0`, in its deviations from the goal.
    fn run(&mut self, x0: &[f64]) -> tinympc_rs::Solution<'_, f64, NX, NU, HX, HU> {
        let x = nalgebra034::SVector::<f64, NX>::from_column_slice(x0) - self.goal;
        self.solver
            .initial_condition(x)
            .u_constraints(self.u_con.as_mut())
            .solve()
    }

    /// Solves from `x0`: the inputs, whether TinyMPC converged, and its
    /// iterations.
    pub fn solve(&mut self, x0: &[f64]) -> (Vec<f64>, bool, usize) {
        let (scale, goal_input) = (self.scale, self.goal_input);
        let sol = self.run(x0);
        let converged = sol.reason == tinympc_rs::TerminationReason::Converged;
        let u = sol.u_prediction_full();
        let u = u
            .iter()
            .enumerate()
            .map(|(i, v)| v * scale[i % NU] + goal_input[i % NU]);
        (u.collect(), converged, sol.iterations)
    }

    /// The first input only, as a controller applies it.
    #[inline(always)]
    pub fn first(&mut self, x0: &[f64]) -> nalgebra034::SVector<f64, NU> {
        let (scale, goal_input) = (self.scale, self.goal_input);
        self.run(x0).u_now().component_mul(&scale) + goal_input
    }
}

/// The states of mpcbf's classic closed loop on the QP from `x0`, to replay
/// in the bench and to check along.
pub fn trajectory<M: Model>(
    c: &mut Controller<'_, QpModel<M>>,
    x0: &[f64],
    steps: usize,
) -> Vec<Vec<f64>> {
    let d = c.model().dims();
    let (mut x, mut u, mut next) = (x0.to_vec(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut out = Vec::new();
    for _ in 0..steps {
        out.push(x.clone());
        c.step(&x, &mut u);
        c.model().step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    c.reset();
    out
}
