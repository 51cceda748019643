//! Goals and references chosen at run time (docs/routing.md, "Goals at run
//! time"): a controller switched between goals mid-run arrives at each
//! within the bound it proved, safe and certified at every step, and a
//! reference that runs through obstacles or beyond the walls is tracked
//! only as far as safety allows, where classic MPC with the same horizon
//! is pulled into the walls (so the check can fail).
//!
//! The fixtures are in `tests/goals/`, each with its committed certificate.

mod common;

use common::root;
use mpcbf_runtime::{Controller, Goal, GoalError, Model, ReferenceError, Settings, workspace_len};
use mpcbf_sim::closed_loop::{Kind, Options, run, scenarios};

fn fixture(name: &str) -> mpcbf_codegen::Compiled {
    let spec = root().join(format!("tests/goals/{name}.mpcbf"));
    mpcbf_codegen::compile_committed(&spec).unwrap()
}

/// Every leg of a goal tour: the state enters the goal's island and
/// reaches the goal itself (within the goal tolerance) within the bound the
/// controller proved at the switch (the route follower's `arrival`, counted
/// from the leg's first step), before the next switch, and every step is
/// safe and certified.
#[test]
fn a_tour_of_goals_arrives_at_each_within_its_bound() {
    for (name, scenario) in [
        ("double_integrator_goals", "tour"),
        ("maze_goals", "there_and_back"),
    ] {
        let c = fixture(name);
        let start = scenarios(&c.problem)
            .into_iter()
            .find(|s| s.label == scenario)
            .unwrap();
        let (report, trace) = run(&c, Kind::Mpcbf, &start, &Options::default());
        assert_eq!(report.violations, 0, "{name}: unsafe states");
        assert!(
            trace.statuses.iter().all(|s| s.is_certified()),
            "{name}: uncertified steps {:?}",
            report.statuses
        );
        assert_eq!(
            report.goals.len(),
            start.steering.goals.len(),
            "{name}: one leg per switch"
        );
        for (i, leg) in report.goals.iter().enumerate() {
            let end = report
                .goals
                .get(i + 1)
                .map_or(start.steps, |next| next.from);
            let entered = leg
                .island_reached_at
                .unwrap_or_else(|| panic!("{name}: leg to {} never entered its island", leg.goal));
            let bound = leg
                .bound
                .unwrap_or_else(|| panic!("{name}: leg to {} started without a bound", leg.goal));
            assert!(
                entered - leg.from <= bound,
                "{name}: {} entered after {} steps, bound {bound}",
                leg.goal,
                entered - leg.from
            );
            let reached = leg
                .reached_at
                .unwrap_or_else(|| panic!("{name}: {} not reached", leg.goal));
            assert!(
                reached <= end,
                "{name}: {} reached after the next switch",
                leg.goal
            );
            // The bound ends in the goal's ball, inside the lab's default
            // `goal_tol` (the spec's default tolerance): the goal itself
            // is reached within it, not only its island.
            assert_eq!(Options::default().goal_tol, c.lowered.goal_tolerance);
            assert!(
                reached - leg.from <= bound,
                "{name}: {} reached after {} steps, bound {bound}",
                leg.goal,
                reached - leg.from
            );
        }
    }
}

/// Each goal gets its own routes over the same verified edges: every
/// island's route ends at that goal's island, and the goal's island is its
/// own next.
#[test]
fn every_goal_has_its_own_routes_over_the_same_edges() {
    let c = fixture("double_integrator_goals");
    let g = &c.graph;
    assert_eq!(g.goal_count(), 4, "goals = all: four fixed points");
    assert_eq!(c.problem.mpc.goals, ["east", "west", "north", "south"]);
    for i in 0..g.goal_count() {
        let gg = g.goal_graph(i).unwrap();
        let name = &c.problem.mpc.goals[i];
        assert_eq!(c.lowered.fixed_point(gg.goal), name, "goal {i}'s island");
        assert_eq!(gg.edges, g.edges, "the edges do not depend on the goal");
        assert_eq!(gg.next[gg.goal], gg.goal);
        for j in 0..gg.next.len() {
            assert_eq!(
                gg.route(j).last(),
                Some(&gg.goal),
                "goal {name}: route from {j}"
            );
        }
        let bounded = gg.arrival.iter().filter(|a| a.bound.is_some()).count();
        assert_eq!(
            bounded,
            gg.next.len(),
            "goal {name}: every island has a bound"
        );
    }
}

/// `set_goal` refuses a goal the model does not have and changes nothing;
/// `set_reference` refuses wrong lengths and non-finite entries and keeps
/// what it tracked.
#[test]
fn bad_goals_and_references_are_refused() {
    let c = fixture("double_integrator_goals");
    let model = c.model();
    let d = model.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut ctl = Controller::new(model, &mut buf, Settings::default()).unwrap();
    assert_eq!(ctl.set_goal(Goal(4)), Err(GoalError::Unknown));
    assert_eq!(ctl.goal(), Goal(0));
    assert_eq!(ctl.set_goal(Goal(2)), Ok(()));
    assert_eq!(ctl.goal(), Goal(2));
    let (xs, us) = (
        vec![0.0; (d.horizon + 1) * d.nx],
        vec![0.0; d.horizon * d.nu],
    );
    assert_eq!(
        ctl.set_reference(&xs[1..], &us),
        Err(ReferenceError::WrongLength)
    );
    let mut bad = xs.clone();
    bad[3] = f64::NAN;
    assert_eq!(ctl.set_reference(&bad, &us), Err(ReferenceError::NotFinite));
    assert!(ctl.reference().is_none());
    assert_eq!(ctl.set_reference(&xs, &us), Ok(()));
    assert_eq!(
        ctl.reference().map(|(x, u)| (x.len(), u.len())),
        Some((xs.len(), us.len()))
    );
    ctl.clear_reference();
    assert!(ctl.reference().is_none());
}

/// A reference beyond the walls: MPCBF keeps every state safe and every
/// step certified while it follows the reference as far as the walls let
/// it (nearer the reference than the goal-tracking run); classic MPC with
/// the same horizon, on the same reference, leaves the safe set.
#[test]
fn a_reference_beyond_the_walls_is_tracked_only_as_far_as_safety_allows() {
    let c = fixture("double_integrator_goals");
    let start = scenarios(&c.problem)
        .into_iter()
        .find(|s| s.label == "beyond_the_walls")
        .unwrap();
    let opts = Options::default();
    let (mpcbf, trace) = run(&c, Kind::Mpcbf, &start, &opts);
    assert_eq!(mpcbf.violations, 0, "MPCBF left the safe set");
    assert!(
        trace.statuses.iter().all(|s| s.is_certified()),
        "{:?}",
        mpcbf.statuses
    );
    let (classic, _) = run(&c, Kind::Classic, &start, &opts);
    assert!(
        classic.violations > 0,
        "classic MPC stayed safe: the check cannot fail"
    );
    // The same start tracking the goal instead, measured against the same
    // reference: following the reference brings the state nearer to it.
    let mut still = start.clone();
    still.steering.reference = None;
    let (_, still_trace) = run(&c, Kind::Mpcbf, &still, &opts);
    let r = start.steering.reference.clone().unwrap();
    let (mut xs, mut us) = (
        vec![0.0; (c.problem.mpc.horizon + 1) * 4],
        vec![0.0; c.problem.mpc.horizon * 2],
    );
    let mut away = 0.0;
    for (k, x) in still_trace.states.iter().take(start.steps).enumerate() {
        mpcbf_sim::steering::reference_at(&c.problem, &r, x, &[0.0, 0.0], k, &mut xs, &mut us);
        away += x
            .iter()
            .zip(&xs)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
    }
    let away = away / start.steps as f64;
    let error = mpcbf.reference_error.unwrap();
    assert!(
        error < 0.9 * away,
        "reference error {error} against {away} without it"
    );
}

/// linear2d's reference circles through both obstacles: MPCBF stays safe
/// and certified at every step. (Classic MPC stays safe here too: linear2d
/// is stable and has no momentum, so a horizon of 10 always finds room;
/// the walls of the double integrator above are where it fails.)
#[test]
fn a_reference_through_linear2ds_obstacles_stays_safe() {
    let c = fixture("linear2d_circle");
    let start = scenarios(&c.problem)
        .into_iter()
        .find(|s| s.label == "circle")
        .unwrap();
    let (report, trace) = run(&c, Kind::Mpcbf, &start, &Options::default());
    assert_eq!(report.violations, 0);
    assert!(
        trace.statuses.iter().all(|s| s.is_certified()),
        "{:?}",
        report.statuses
    );
    // The reference enters the obstacles: the check is not vacuous.
    let r = start.steering.reference.clone().unwrap();
    let n = c.problem.mpc.horizon;
    let (mut xs, mut us) = (vec![0.0; (n + 1) * 2], vec![0.0; n]);
    let inside = (0..start.steps).any(|k| {
        mpcbf_sim::steering::reference_at(&c.problem, &r, &[0.0, 0.0], &[0.0], k, &mut xs, &mut us);
        c.problem.safe_margin(&xs[..2]) < 0.0
    });
    assert!(inside, "the reference never leaves the safe set");
}
