//! The soak (docs/runtime.md, "Soak"): every committed spec's generated
//! controller runs a long closed loop on its own model, with a random
//! disturbance within the spec's box at every step (none for a spec that
//! declares none) and random restarts (a reset and a random safe state
//! every 20 to 200 steps, the control mode mixed with the safety filter).
//! Every step must:
//!
//! - make no heap allocation (a counting allocator, on this thread only);
//! - stay within the worst case `mpcbf-gen budget` prints: subproblems and
//!   interior-point iterations;
//! - return a status the histogram accounts for, every step counted once;
//! - after a certified step, leave the state safe: Theorem 2 for the
//!   disturbances the certificate covers (every draw here is one).
//!
//! No step may panic: the test fails if one does. The default is 400 steps
//! per spec, run in CI; `MPCBF_SOAK_STEPS=1000000` is the full soak (a
//! release build is advised: `cargo test --release -p mpcbf-tests --test
//! soak`).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};

use mpcbf_runtime::{Model, Settings, budget_sparse};
use mpcbf_sim::trajectory::status_name;
use mpcbf_tests::{generated, root};
use rand::Rng;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

// Counts only while the soak's thread has COUNTING set: the test harness
// allocates on its own threads meanwhile.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.try_with(Cell::get).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Steps per spec: `MPCBF_SOAK_STEPS`, else 400.
fn steps() -> usize {
    std::env::var("MPCBF_SOAK_STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(400)
}

/// What a soak saw.
#[derive(Debug, Default)]
struct Tally {
    statuses: BTreeMap<&'static str, usize>,
    restarts: usize,
    certified_unsafe: usize,
    most_iterations: usize,
}

/// A random state in the safe set: uniform in the box around it
/// (`sampling::safe_box`), or within 20 % of the scenario's start for a
/// safe set that bounds no box, until every row holds.
fn safe_state(p: &mpcbf_dsl::Problem, rng: &mut impl Rng) -> Vec<f64> {
    let bounds = mpcbf_codegen::certify::interval::safe_box(&p.safe_set, p.n());
    let x0 = &p.scenarios[0].x0;
    for _ in 0..10_000 {
        let x: Vec<f64> = match &bounds {
            Some(b) => b
                .iter()
                .map(|(lo, hi)| rng.random_range(*lo..=*hi))
                .collect(),
            None => x0
                .iter()
                .map(|v| v + 0.2 * (1.0 + v.abs()) * rng.random_range(-1.0..=1.0))
                .collect(),
        };
        if p.safe_set.iter().all(|c| c.g.eval(&x) > 0.0) {
            return x;
        }
    }
    x0.clone()
}

/// The soak of one generated controller `m` for `specs/{name}.mpcbf`.
fn soak<M: Model>(name: &str, m: M, seed: u64) -> Tally {
    let spec = root().join(format!("specs/{name}.mpcbf"));
    let p = mpcbf_codegen::load(&spec).unwrap();
    let d = m.dims();
    let settings = Settings::default();
    let budget = budget_sparse(d, &settings, mpcbf_codegen::lower::nonzeros(&p));
    let box_ = p
        .disturbance
        .as_ref()
        .map(|w| (w.lower.clone(), w.upper.clone()));
    let u_ref: Vec<f64> = p
        .scenarios
        .iter()
        .find_map(|s| s.reference_input.clone())
        .unwrap_or_else(|| p.mpc.goal_input.clone());
    let mut rng = mpcbf_sim::region::rng(seed);
    // On the heap: the largest storage (the quadrotor's) would not fit a
    // test thread's stack as a `Storage` value.
    let mut storage = vec![0.0; mpcbf_runtime::workspace_len(d)];
    let mut c = mpcbf_runtime::Controller::new(m, &mut storage, settings).unwrap();
    let (mut x, mut u, mut next) = (p.scenarios[0].x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut g = vec![0.0; d.n_safe];
    let mut tally = Tally::default();
    let mut until_restart = rng.random_range(20..=200);
    let total = steps();
    for k in 0..total {
        if until_restart == 0 {
            c.reset();
            x = safe_state(&p, &mut rng);
            tally.restarts += 1;
            until_restart = rng.random_range(20..=200);
        }
        until_restart -= 1;
        let filter = k % 3 == 2;
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        COUNTING.with(|on| on.set(true));
        let status = if filter {
            c.filter(&x, &u_ref, &mut u)
        } else {
            c.step(&x, &mut u)
        };
        COUNTING.with(|on| on.set(false));
        assert_eq!(
            ALLOCATIONS.load(Ordering::SeqCst),
            before,
            "{name} step {k}: the step allocated"
        );
        let w = c.last_work();
        assert!(
            w.subproblems <= budget.max_subproblems && w.iterations <= budget.max_iterations,
            "{name} step {k} ({status:?}): {w:?} beyond the budget {budget:?}"
        );
        tally.most_iterations = tally.most_iterations.max(w.iterations);
        *tally.statuses.entry(status_name(&status)).or_default() += 1;
        assert!(
            u.iter().all(|v| v.is_finite()),
            "{name} step {k}: u = {u:?}"
        );
        c.model().step(&x, &u, &mut next);
        if let Some((lo, hi)) = &box_ {
            for ((v, l), h) in next.iter_mut().zip(lo).zip(hi) {
                *v += rng.random_range(*l..=*h);
            }
        }
        std::mem::swap(&mut x, &mut next);
        c.model().safe_values(&x, &mut g);
        // A certified input comes with Theorem 2's guarantee.
        if status.is_certified() && g.iter().any(|v| *v < 0.0) {
            tally.certified_unsafe += 1;
        }
    }
    assert_eq!(
        tally.statuses.values().sum::<usize>(),
        total,
        "{name}: steps unaccounted for"
    );
    tally
}

macro_rules! soak_all {
    ($($module:ident :: $ty:ident),* $(,)?) => {{
        let mut out = Vec::new();
        let mut seed = 0x50a6_0000_u64;
        $(
            seed += 1;
            out.push((stringify!($module), soak(stringify!($module), generated::$module::$ty, seed)));
        )*
        out
    }};
}

#[test]
fn every_generated_controller_survives_the_soak() {
    // The allocator counts on this thread while COUNTING is set, or the
    // zero-allocation check below would prove nothing.
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|on| on.set(true));
    drop(std::hint::black_box(vec![0u8; 64]));
    COUNTING.with(|on| on.set(false));
    assert_eq!(
        ALLOCATIONS.load(Ordering::SeqCst),
        before + 1,
        "the allocator does not count"
    );
    let results = soak_all!(
        double_integrator::DoubleIntegrator,
        double_integrator_auto::DoubleIntegratorAuto,
        double_integrator_robust::DoubleIntegratorRobust,
        linear2d::Linear2d,
        linear2d_robust::Linear2dRobust,
        maze::Maze,
        quadrotor::Quadrotor,
        rigid_body::RigidBody,
        superellipse::Superellipse,
        van_der_pol::VanDerPol,
        van_der_pol_continuous::VanDerPolContinuous,
        van_der_pol_robust::VanDerPolRobust,
    );
    for (name, t) in &results {
        eprintln!(
            "{name}: {} restarts, at most {} iterations, {:?}",
            t.restarts, t.most_iterations, t.statuses
        );
        assert_eq!(
            t.certified_unsafe, 0,
            "{name}: a certified step left the safe set"
        );
        assert!(
            t.restarts >= steps() / 200,
            "{name}: {} restarts",
            t.restarts
        );
    }
    assert_eq!(results.len(), 12);
}
