//! The lab's runs go to every core, and the reports are the same as on one
//! thread: every field but the measured times.

mod common;
use common::load;
use mpcbf_sim::{Kind, Options, compare, montecarlo, roa};

/// `f` on a pool of `threads` threads.
fn on<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn reports_do_not_depend_on_the_number_of_threads() {
    let compiled = load("linear2d");
    let (p, _cert) = (&compiled.problem, &compiled.certificate);
    let opts = Options {
        disturbance: 1e-3,
        ..Options::default()
    };
    let none = &|_: usize, _: usize| {};
    let roa = |t| on(t, || roa::map(&compiled, 5, 30, &opts, none));
    let (a, b) = (roa(1), roa(4));
    let cells = |r: &roa::RoaReport| -> Vec<Vec<&str>> {
        r.controllers.iter().map(|c| c.cells.clone()).collect()
    };
    assert_eq!(cells(&a), cells(&b));
    assert!(
        a.controllers.iter().any(|c| c.reached + c.safe > 0),
        "the map ran"
    );

    let mc = |t| on(t, || montecarlo::run_many(&compiled, 8, 3, 30, &opts, none));
    let (a, b) = (mc(1), mc(4));
    let tally = |m: &montecarlo::MonteCarlo| {
        (
            m.runs,
            m.violations,
            m.violations_under_certified_inputs,
            m.runs_with_a_verified_plan,
            m.recursively_feasible_runs,
            m.goal_reached_runs,
            m.times.len(),
        )
    };
    assert_eq!(tally(&a), tally(&b));
    assert_eq!(a.runs, 8);

    let starts = mpcbf_sim::scenarios(p);
    let cmp = |t| {
        on(t, || {
            let (c, traces) = compare::compare(&compiled, &starts, &Kind::ALL, &opts, none);
            let states: Vec<Vec<Vec<f64>>> = traces.into_iter().map(|t| t.states).collect();
            let costs: Vec<(String, String, u64)> = c
                .runs
                .iter()
                .map(|r| (r.start.clone(), r.controller.clone(), r.cost.to_bits()))
                .collect();
            (costs, states)
        })
    };
    assert_eq!(cmp(1), cmp(4), "same runs, same order, same bits");
}
