//! Shared helpers for the cross-crate tests in `tests/tests/`.

use std::path::{Path, PathBuf};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

/// Every spec in `specs/`, sorted by name.
pub fn specs() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("specs"))
        .expect("specs/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "mpcbf"))
        .collect();
    v.sort();
    v
}

/// A path relative to the workspace root, with forward slashes, for
/// messages that must not depend on where the checkout lives.
pub fn relative(p: &Path) -> String {
    p.strip_prefix(root())
        .unwrap_or(p)
        .to_string_lossy()
        .replace('\\', "/")
}

/// Every spec's generated controller, compiled with warnings and missing
/// docs as errors, exactly as a downstream crate would include it.
#[deny(warnings, missing_docs)]
pub mod generated {
    /// `specs/double_integrator.mpcbf`.
    pub mod double_integrator {
        mpcbf_runtime::include_controller!("double_integrator");
    }
    /// `specs/double_integrator_auto.mpcbf` (33 automatic islands).
    pub mod double_integrator_auto {
        mpcbf_runtime::include_controller!("double_integrator_auto");
    }
    /// `specs/double_integrator_robust.mpcbf`.
    pub mod double_integrator_robust {
        mpcbf_runtime::include_controller!("double_integrator_robust");
    }
    /// `specs/linear2d.mpcbf`.
    pub mod linear2d {
        mpcbf_runtime::include_controller!("linear2d");
    }
    /// `specs/linear2d_robust.mpcbf`.
    pub mod linear2d_robust {
        mpcbf_runtime::include_controller!("linear2d_robust");
    }
    /// `specs/rigid_body.mpcbf` (polynomial dynamics).
    pub mod rigid_body {
        mpcbf_runtime::include_controller!("rigid_body");
    }
    /// `specs/maze.mpcbf` (automatic fixed points, 54 islands).
    pub mod maze {
        mpcbf_runtime::include_controller!("maze");
    }
    /// `specs/quadrotor.mpcbf`.
    pub mod quadrotor {
        mpcbf_runtime::include_controller!("quadrotor");
    }
    /// `specs/superellipse.mpcbf`.
    pub mod superellipse {
        mpcbf_runtime::include_controller!("superellipse");
    }
    /// `specs/van_der_pol.mpcbf` (polynomial dynamics and laws).
    pub mod van_der_pol {
        mpcbf_runtime::include_controller!("van_der_pol");
    }
    /// `specs/van_der_pol_continuous.mpcbf` (polynomial dynamics certified
    /// for the sampled continuous-time plant).
    pub mod van_der_pol_continuous {
        mpcbf_runtime::include_controller!("van_der_pol_continuous");
    }
    /// `tests/goals/double_integrator_goals.mpcbf`: four goals, switched at
    /// run time.
    pub mod double_integrator_goals {
        mpcbf_runtime::include_controller!("double_integrator_goals");
    }
    /// `specs/van_der_pol_robust.mpcbf` (polynomial dynamics with a
    /// disturbance, planned with its tube).
    pub mod van_der_pol_robust {
        mpcbf_runtime::include_controller!("van_der_pol_robust");
    }
}

/// The scaling benchmark's controllers (`tests/scaling/`, written by the
/// `scaling_specs` example): chains of `k` double integrators with horizon
/// `N`, module `chain{k}_n{N}`. Only with the `scaling` feature, so the
/// test suite does not compile fifteen more controllers.
#[cfg(feature = "scaling")]
#[deny(warnings, missing_docs)]
pub mod scaling {
    macro_rules! chains {
        ($($name:ident),* $(,)?) => {
            $(
                #[doc = concat!("`tests/scaling/", stringify!($name), ".mpcbf`.")]
                pub mod $name {
                    include!(concat!(env!("OUT_DIR"), "/", stringify!($name), ".rs"));
                }
            )*
        };
    }
    chains!(
        chain1_n10, chain1_n20, chain1_n40, chain2_n10, chain2_n20, chain2_n40, chain4_n10,
        chain4_n20, chain4_n40, chain6_n10, chain6_n20, chain6_n40, chain8_n10, chain8_n20,
        chain8_n40,
    );
}

/// Step times of a generated controller along a closed loop, for the
/// runtime's tail and scaling figures (docs/runtime.md).
pub mod timing {
    use std::hint::black_box;
    use std::time::Instant;

    use mpcbf_runtime::{Controller, Model, Settings, Status, workspace_len};

    /// What one closed loop's steps cost.
    #[derive(Debug, Clone)]
    pub struct LoopTimes {
        /// Steps in the loop.
        pub steps: usize,
        /// Each step's time in seconds: the median over the replays, so
        /// that a step's figure is its own cost and not the machine's
        /// hiccups.
        pub per_step: Vec<f64>,
        /// The largest single measurement over all replays, noise included.
        pub raw_max: f64,
        /// Subproblems each step solved.
        pub subproblems: Vec<usize>,
        /// Interior-point iterations each step took.
        pub iterations: Vec<usize>,
        /// Each step's status, from the first replay.
        pub statuses: Vec<Status>,
    }

    /// The `q`-quantile of `v` (nearest rank; `v` need not be sorted).
    pub fn quantile(v: &[f64], q: f64) -> f64 {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        if s.is_empty() {
            return f64::NAN;
        }
        let rank = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
        s[rank - 1]
    }

    /// Step times, for their quantiles.
    pub struct Times<'a>(pub &'a [f64]);

    impl Times<'_> {
        /// The median step.
        pub fn median(&self) -> f64 {
            quantile(self.0, 0.5)
        }
        /// The 99th-percentile step.
        pub fn p99(&self) -> f64 {
            quantile(self.0, 0.99)
        }
        /// The slowest step.
        pub fn max(&self) -> f64 {
            self.0.iter().copied().fold(0.0, f64::max)
        }
    }

    impl LoopTimes {
        /// Every step but the first: a controller's first step solves cold
        /// (no plan to shift), which a firmware budget meets once, at start.
        pub fn warm(&self) -> Times<'_> {
            Times(self.per_step.get(1..).unwrap_or(&[]))
        }
        /// The median step.
        pub fn median(&self) -> f64 {
            quantile(&self.per_step, 0.5)
        }
        /// The 99th-percentile step.
        pub fn p99(&self) -> f64 {
            quantile(&self.per_step, 0.99)
        }
        /// The slowest step.
        pub fn max(&self) -> f64 {
            self.per_step.iter().copied().fold(0.0, f64::max)
        }
        /// Interior-point iterations per subproblem, over the loop.
        pub fn iterations_per_subproblem(&self) -> f64 {
            let s: usize = self.subproblems.iter().sum();
            self.iterations.iter().sum::<usize>() as f64 / s.max(1) as f64
        }
        /// Subproblems per step, over the loop.
        pub fn subproblems_per_step(&self) -> f64 {
            self.subproblems.iter().sum::<usize>() as f64 / self.steps.max(1) as f64
        }
    }

    /// Runs `steps` closed-loop steps of `m` from `x0` on its own model,
    /// `replays` times from a reset controller, timing every step.
    /// Replays are identical (the controller is deterministic), which the
    /// function checks.
    pub fn closed_loop<M: Model + Clone>(
        m: M,
        x0: &[f64],
        steps: usize,
        replays: usize,
    ) -> LoopTimes {
        let d = m.dims();
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c =
            Controller::new(m.clone(), &mut buf, Settings::default()).expect("the workspace fits");
        let mut times = vec![Vec::with_capacity(replays); steps];
        let (mut subproblems, mut iterations, mut statuses) = (vec![], vec![], vec![]);
        let mut raw_max = 0.0f64;
        let (mut u, mut next) = (vec![0.0; d.nu], vec![0.0; d.nx]);
        for r in 0..replays.max(1) {
            c.reset();
            let mut x = x0.to_vec();
            for (k, t) in times.iter_mut().enumerate() {
                let start = Instant::now();
                let status = c.step(black_box(&x), &mut u);
                let dt = start.elapsed().as_secs_f64();
                t.push(dt);
                raw_max = raw_max.max(dt);
                let work = c.last_work();
                if r == 0 {
                    statuses.push(status);
                    subproblems.push(work.subproblems);
                    iterations.push(work.iterations);
                } else {
                    assert_eq!(statuses[k], status, "replays are deterministic");
                }
                m.step(&x, &u, &mut next);
                std::mem::swap(&mut x, &mut next);
            }
        }
        let per_step = times.iter().map(|t| quantile(t, 0.5)).collect();
        LoopTimes {
            steps,
            per_step,
            raw_max,
            subproblems,
            iterations,
            statuses,
        }
    }
}

/// A model with the solver's generic products: every method is the inner
/// model's, but `Kernels` is [`mpcbf_runtime::ipm::Generic`], so a
/// controller over it runs the reference solver where one over the inner
/// model runs the generated kernels (`tests/tests/solver.rs`, the
/// `generic` benchmarks).
#[derive(Debug, Clone, Copy)]
pub struct Reference<M>(pub M);

impl<M: mpcbf_runtime::Model> mpcbf_runtime::Model for Reference<M> {
    type Kernels = mpcbf_runtime::ipm::Generic;
    #[inline(always)]
    fn dims(&self) -> mpcbf_runtime::Dims {
        self.0.dims()
    }
    fn a(&self) -> &[f64] {
        self.0.a()
    }
    fn b(&self) -> &[f64] {
        self.0.b()
    }
    fn c(&self) -> &[f64] {
        self.0.c()
    }
    #[inline(always)]
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        self.0.step(x, u, out)
    }
    #[inline(always)]
    fn jacobian(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) {
        self.0.jacobian(x, u, a, b)
    }
    #[inline(always)]
    fn local_law(&self, j: usize, x: &[f64], u: &mut [f64]) {
        self.0.local_law(j, x, u)
    }
    fn u_lower(&self) -> &[f64] {
        self.0.u_lower()
    }
    fn u_upper(&self) -> &[f64] {
        self.0.u_upper()
    }
    fn rows(&self) -> &[f64] {
        self.0.rows()
    }
    fn rows_rhs(&self) -> &[f64] {
        self.0.rows_rhs()
    }
    #[inline(always)]
    fn safe_kind(&self, i: usize) -> mpcbf_runtime::SafeKind {
        self.0.safe_kind(i)
    }
    #[inline(always)]
    fn safe_values(&self, x: &[f64], g: &mut [f64]) {
        self.0.safe_values(x, g)
    }
    #[inline(always)]
    fn safe_gradient(&self, i: usize, x: &[f64], grad: &mut [f64]) {
        self.0.safe_gradient(i, x, grad)
    }
    #[inline(always)]
    fn safe_hessian(&self, i: usize, x: &[f64], hess: &mut [f64]) {
        self.0.safe_hessian(i, x, hess)
    }
    #[inline(always)]
    fn safe_hessian_constant(&self, i: usize) -> bool {
        self.0.safe_hessian_constant(i)
    }
    #[inline(always)]
    fn terminal(&self, j: usize) -> mpcbf_runtime::TerminalSet<'_> {
        self.0.terminal(j)
    }
    #[inline(always)]
    fn h(&self, j: usize, x: &[f64]) -> f64 {
        self.0.h(j, x)
    }
    #[inline(always)]
    fn h_gradient(&self, j: usize, x: &[f64], out: &mut [f64]) {
        self.0.h_gradient(j, x, out)
    }
    fn cost(&self) -> mpcbf_runtime::Cost<'_> {
        self.0.cost()
    }
    fn tube(&self) -> Option<mpcbf_runtime::Tube<'_>> {
        self.0.tube()
    }
    fn routes(&self) -> Option<mpcbf_runtime::Routes<'_>> {
        self.0.routes()
    }
}
