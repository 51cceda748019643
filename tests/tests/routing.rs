//! Routing over the island graph (docs/routing.md): the graph's edges are
//! plans the runtime verifies, the generated constants are the graph the
//! compiler built, routing takes the double integrator around its obstacle
//! to the goal, and it changes no spec's safety and no cost by more than
//! 2 % unless it is what reaches the goal (10 % with automatic islands, and
//! wherever both arrive).

use mpcbf_codegen::route::graph::{EdgeKind, exit_point};
use mpcbf_runtime::{Controller, Model, NO_ROUTE, Settings, workspace_len};
use mpcbf_sim::{Kind, Options, RunReport, run, scenarios};
use mpcbf_tests::{generated, root, specs};

fn load(name: &str) -> mpcbf_codegen::Compiled {
    mpcbf_codegen::compile_committed(&root().join(format!("specs/{name}.mpcbf"))).unwrap()
}

/// Every edge of the double integrator's graph is a plan the generated
/// controller verifies from the point the edge names, with the same cost to
/// the bit (the same operations on the same constants); and the emitted
/// constants are that graph.
#[test]
fn edges_are_verified_plans_and_the_constants_are_the_graph() {
    use generated::double_integrator as di;
    let compiled = load("double_integrator");
    let (p, l, g) = (&compiled.problem, &compiled.lowered, &compiled.graph);
    assert_eq!(di::GOAL_ISLAND, g.goal);
    assert_eq!(di::ROUTE_NEXT.to_vec(), g.next);
    let emitted: Vec<(usize, usize, u64)> = di::ISLAND_EDGES
        .iter()
        .map(|&(f, t, c)| (f, t, c.to_bits()))
        .collect();
    let built: Vec<(usize, usize, u64)> = g
        .edges
        .iter()
        .map(|e| (e.from, e.to, e.cost.to_bits()))
        .collect();
    assert_eq!(emitted, built);
    let m = di::DoubleIntegrator;
    let mut buf = vec![0.0; workspace_len(m.dims())];
    let mut c = Controller::new(m, &mut buf, Settings::default()).unwrap();
    assert!(!g.edges.is_empty());
    for e in &g.edges {
        let from = match e.kind {
            EdgeKind::Center => l.sets[e.from].center.clone(),
            EdgeKind::Exit => exit_point(l, e.from, e.to),
        };
        let cost = c.route_probe(&from, e.to);
        assert_eq!(cost.map(f64::to_bits), Some(e.cost.to_bits()), "{e:?}");
    }
    // The obstacle separates west from east: no plan of 8 steps from one
    // side reaches the other, so the route goes around.
    let (west, east) = (0, 3);
    assert_eq!(g.goal, east);
    assert!(!g.edges.iter().any(|e| e.from == west && e.to == east));
    assert_eq!(g.route(west).len(), 3, "{:?}", g.route(west));
    assert!(g.next.iter().all(|&n| n != NO_ROUTE));
    // From the scenario's start behind the obstacle, the first plan ends in
    // west; the next step's costs track the next island on west's route,
    // and the plan says so.
    let x = p.scenarios[0].x0.clone();
    let mut u = [0.0; 2];
    c.reset();
    c.step(&x, &mut u);
    assert_eq!(c.plan().map(|p| p.set), Some(west));
    c.step(&x, &mut u);
    assert_eq!(c.waypoint(), Some(g.next[west]));
    assert_eq!(c.plan().and_then(|p| p.waypoint), Some(g.next[west]));
}

/// The acceptance: MPCBF goes around the obstacle to the goal with
/// no violation and every step certified; without routing it stops at the
/// obstacle, as it did before routes existed.
#[test]
fn the_double_integrator_goes_around_the_obstacle() {
    let compiled = load("double_integrator");
    let start = scenarios(&compiled.problem).remove(0);
    let (on, _) = run(&compiled, Kind::Mpcbf, &start, &Options::default());
    assert_eq!(on.violations, 0);
    assert_eq!(on.infeasible_steps, 0);
    assert!(on.goal_reached_at.is_some(), "{on:?}");
    assert_eq!(on.islands.first().map(String::as_str), Some("west"));
    assert_eq!(on.islands.last().map(String::as_str), Some("east"));
    assert_eq!(on.islands.len(), 3, "{:?}", on.islands);
    let off_opts = Options {
        route: false,
        ..Options::default()
    };
    let (off, _) = run(&compiled, Kind::Mpcbf, &start, &off_opts);
    assert_eq!(off.violations, 0);
    assert!(off.goal_reached_at.is_none());
    assert!(off.waypoints.is_empty());
    // Measured: 1112 against 6117; the route is what helps.
    assert!(on.cost < 0.5 * off.cost, "{} vs {}", on.cost, off.cost);
}

/// On every spec's scenarios, routing keeps every run safe and certified
/// as it was, and changes its cost by less than 2 % on the specs with
/// hand-placed islands unless it is what reaches the goal. Runs are cut to 150 steps to keep the test short
/// (`MPCBF_ROUTING_STEPS` sets another cap; 0 runs the scenarios' own).
/// Every spec's scenarios, cut to `MPCBF_ROUTING_STEPS` steps (150 by
/// default; 0 runs the scenarios' own), run with the default options and
/// with `off`; `check` sees the case's name, the problem and both reports.
/// The number of scenarios.
fn on_and_off(
    off: Options,
    mut check: impl FnMut(&str, &mpcbf_dsl::Problem, &RunReport, &RunReport),
) -> usize {
    let cap: usize = std::env::var("MPCBF_ROUTING_STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(150);
    let mut compared = 0;
    // The committed specs, and a point mass with drag whose automatic
    // islands made routing cost 28 % more before plans were ranked by
    // progress (tests/routing/).
    let mut all = specs();
    all.push(root().join("tests/routing/point_mass_drag.mpcbf"));
    for spec in all {
        let compiled = mpcbf_codegen::compile_committed(&spec).unwrap();
        let p = &compiled.problem;
        for mut start in scenarios(p) {
            if cap > 0 {
                start.steps = start.steps.min(cap);
            }
            let (on, _) = run(&compiled, Kind::Mpcbf, &start, &Options::default());
            let (off, _) = run(&compiled, Kind::Mpcbf, &start, &off);
            check(&format!("{} {}", p.name, start.label), p, &on, &off);
            compared += 1;
        }
    }
    compared
}

#[test]
fn routing_changes_no_safety_and_no_cost_but_where_it_helps() {
    let off = Options {
        route: false,
        ..Options::default()
    };
    let compared = on_and_off(off, |case, p, on, off| {
        assert!(on.violations <= off.violations, "{case}: violations");
        assert!(
            on.infeasible_steps <= off.infeasible_steps,
            "{case}: infeasible steps"
        );
        // Helping is reaching the goal where the plain controller does
        // not, or reaching it sooner, or a lower cost; a run that never
        // tracked a waypoint must cost the same within 2 % either way
        // (only the sets a step tries differ). Both costs are sums of
        // hundreds of positive terms of the same scale.
        let sooner = match (on.goal_reached_at, off.goal_reached_at) {
            (Some(a), Some(b)) => a < b,
            (Some(_), None) => true,
            _ => false,
        };
        // Specs with automatic islands are where routes are meant to
        // matter; there the plain controller can hop between the many
        // islands too, and routing, whose stage costs track each
        // waypoint's rest state, may cost more. Measured on
        // double_integrator_auto: 1176 against 1099 (+7 %), on the point
        // mass with drag 1513 against 1506 and 1650 against 1649, both
        // arriving. The bound there is 10 % and arriving whenever the
        // plain controller does.
        let auto = p.fixed_points.iter().any(|f| f.auto);
        if auto && off.goal_reached_at.is_some() {
            assert!(
                on.goal_reached_at.is_some(),
                "{case}: routing lost the goal"
            );
        }
        // Wherever both arrive, within 10 % whichever is sooner
        // (van_der_pol_continuous `from_left`, where routing used to rest
        // at the origin island, now costs 4658 against 4708).
        if on.goal_reached_at.is_some() && off.goal_reached_at.is_some() {
            assert!(
                on.cost <= 1.10 * off.cost,
                "{case}: cost {} with routes, {} without, both arriving",
                on.cost,
                off.cost
            );
        }
        let bound = if auto { 0.10 } else { 0.02 } * off.cost;
        let msg = format!("{case}: cost {} with routes, {} without", on.cost, off.cost);
        if on.waypoints.is_empty() {
            assert!((on.cost - off.cost).abs() <= bound, "{msg}");
        } else if !sooner {
            assert!(on.cost <= off.cost + bound, "{msg}");
        }
    });
    assert!(compared >= 15, "{compared} scenarios");
}

/// A routed controller ranks plans by progress first, so plans that cost
/// the same to within the solver's accuracy go toward the goal, not by
/// rounding. From
/// linear2d's `start_a` the plans ending in `lower` and in `origin` are the
/// same plan (it ends where the two sets overlap): their costs agree far
/// inside the duality-gap tolerance, and which one the strict comparison
/// picked depended on the solver's last digits (a change of the step rule
/// flipped it, and the next six steps with it). The tie goes to `origin`,
/// one hop from the goal's island against two, whatever the tolerance.
#[test]
fn equal_costs_go_to_the_island_nearer_the_goal() {
    use generated::linear2d as l2;
    let m = l2::Linear2d;
    let (lower, origin) = (0, 1);
    assert_eq!(l2::ROUTE_NEXT[lower], origin);
    assert_eq!(l2::ROUTE_NEXT[origin], l2::GOAL_ISLAND);
    let x0 = [-0.2, -0.5];
    for gap_tol in [1e-7, 1e-8, 1e-9] {
        let mut settings = Settings::default();
        settings.solver.gap_tol = gap_tol;
        let mut buf = vec![0.0; workspace_len(m.dims())];
        let mut c = Controller::new(m, &mut buf, settings).unwrap();
        let mut cost = |j| {
            c.reset();
            c.solve_subproblem(&x0, j).unwrap()
        };
        let (a, b) = (cost(lower), cost(origin));
        // A tie by the rule's own measure (the solver's gap tolerance).
        assert!(
            (a - b).abs() <= gap_tol * (1.0 + b.abs()),
            "{gap_tol}: {a} vs {b}"
        );
        c.reset();
        let mut u = [0.0];
        match c.step(&x0, &mut u) {
            mpcbf_runtime::Status::Optimal { set, .. } => {
                assert_eq!(set, origin, "gap_tol {gap_tol}")
            }
            other => panic!("gap_tol {gap_tol}: {other:?}"),
        }
    }
}

/// The route follower (docs/routing.md, "Arrival") on every spec's
/// scenarios, against the routed controller without it: no run loses
/// safety, certification or its goal, and costs stay within 5 % unless
/// the follower is what reaches the goal, or reaches it sooner. Runs are
/// cut like the test above (`MPCBF_ROUTING_STEPS`).
#[test]
fn the_follower_keeps_safety_goals_and_costs() {
    let off = Options {
        follow: false,
        ..Options::default()
    };
    let compared = on_and_off(off, |case, _, on, off| {
        eprintln!(
            "{case}: cost {:.1} with the follower ({} of its steps, goal {:?}), {:.1} without (goal {:?})",
            on.cost, on.statuses.follower, on.goal_reached_at, off.cost, off.goal_reached_at
        );
        assert_eq!(on.violations, 0, "{case}: violations");
        assert!(
            on.infeasible_steps <= off.infeasible_steps,
            "{case}: infeasible steps"
        );
        if off.goal_reached_at.is_some() {
            assert!(
                on.goal_reached_at.is_some(),
                "{case}: the follower lost the goal"
            );
        }
        let sooner = match (on.goal_reached_at, off.goal_reached_at) {
            (Some(a), Some(b)) => a < b,
            (Some(_), None) => true,
            _ => false,
        };
        if !sooner {
            assert!(
                on.cost <= 1.05 * off.cost,
                "{case}: cost {} with the follower, {} without",
                on.cost,
                off.cost
            );
        }
    });
    assert!(compared >= 15, "{compared} scenarios");
}

/// The safety filter with routes tries its plan's island and the islands
/// next to it first (docs/routing.md, "The filter"). On every committed
/// filter scenario it keeps its outcome against the filter that tries
/// every set: no violation, as many certified and infeasible steps, the
/// goal reached as often, and its deviation from the reference within 1 %.
#[test]
fn the_filter_keeps_its_outcomes_with_neighbourhoods() {
    let mut compared = 0;
    // The committed specs, and a point mass with drag whose automatic
    // islands made routing cost 28 % more before plans were ranked by
    // progress (tests/routing/).
    let mut all = specs();
    all.push(root().join("tests/routing/point_mass_drag.mpcbf"));
    for spec in all {
        let compiled = mpcbf_codegen::compile_committed(&spec).unwrap();
        let p = &compiled.problem;
        for start in scenarios(p)
            .into_iter()
            .filter(|s| s.mode == mpcbf_dsl::problem::Mode::Filter)
        {
            let (on, trace_on) = run(&compiled, Kind::Mpcbf, &start, &Options::default());
            let off_opts = Options {
                route: false,
                ..Options::default()
            };
            let (off, trace_off) = run(&compiled, Kind::Mpcbf, &start, &off_opts);
            let case = format!("{} {}", p.name, start.label);
            let work = |t: &mpcbf_sim::Trace| t.work.iter().map(|w| w.subproblems).sum::<usize>();
            eprintln!(
                "{case}: deviation {:.3} with neighbourhoods ({} subproblems), {:.3} over every set ({})",
                on.cost,
                work(&trace_on),
                off.cost,
                work(&trace_off)
            );
            assert_eq!(on.violations, 0, "{case}");
            assert_eq!(on.violations, off.violations, "{case}");
            assert_eq!(on.infeasible_steps, off.infeasible_steps, "{case}");
            assert_eq!(
                on.statuses.not_certified, off.statuses.not_certified,
                "{case}"
            );
            assert_eq!(
                on.goal_reached_at.is_some(),
                off.goal_reached_at.is_some(),
                "{case}"
            );
            assert!(
                (on.cost - off.cost).abs() <= 0.01 * off.cost,
                "{case}: {} against {}",
                on.cost,
                off.cost
            );
            compared += 1;
        }
    }
    assert!(compared >= 3, "{compared} filter scenarios");
}

/// The region-of-attraction map does not lose a start to the follower:
/// on every spec with arrival bounds, the routed controller with the
/// follower reaches the goal from at least as many safe grid starts as
/// without it, in the same number of steps. A `g × g` grid over the map's
/// plane (`MPCBF_ROA_GRID`, default 5; `mpcbf-gen roa` draws 21) and
/// `MPCBF_ROA_STEPS` steps per run (default 150, the map's);
/// `MPCBF_ROA_SPECS=quadrotor,maze` runs only those.
#[test]
fn the_follower_keeps_the_region_of_attraction() {
    let only = std::env::var("MPCBF_ROA_SPECS").ok();
    let g = std::env::var("MPCBF_ROA_GRID")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let steps = std::env::var("MPCBF_ROA_STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(150);
    let mut bounded = 0;
    for spec in specs() {
        let name = spec.file_stem().unwrap().to_string_lossy().to_string();
        if only
            .as_ref()
            .is_some_and(|o| !o.split(',').any(|s| s == name))
        {
            continue;
        }
        let c = mpcbf_codegen::compile_committed(&spec).unwrap();
        let has_bounds = c
            .graph
            .arrival
            .iter()
            .enumerate()
            .any(|(j, a)| j != c.graph.goal && a.bound.is_some());
        if !has_bounds {
            continue;
        }
        bounded += 1;
        let bounds = mpcbf_sim::region::bounds(&c.problem, &c.certificate);
        let points = mpcbf_sim::region::grid(&c.problem, &bounds, g);
        let reached = |follow: bool| {
            let opts = Options {
                follow,
                ..Options::default()
            };
            points
                .iter()
                .filter(|(_, safe)| *safe)
                .filter(|(x, _)| {
                    let start = mpcbf_sim::Start {
                        label: "grid".into(),
                        x0: x.clone(),
                        mode: mpcbf_dsl::problem::Mode::Controller,
                        u_ref: None,
                        steps,
                        steering: Default::default(),
                    };
                    let (r, _) = run(&c, Kind::Mpcbf, &start, &opts);
                    r.violations == 0 && r.goal_reached_at.is_some()
                })
                .count()
        };
        let (on, off) = (reached(true), reached(false));
        eprintln!(
            "{}: {on} starts of {} reach the goal with the follower, {off} without",
            c.problem.name,
            points.len()
        );
        assert!(on >= off, "{}: {on} against {off}", c.problem.name);
    }
    if only.is_none() {
        assert!(bounded >= 4, "{bounded} specs with bounds");
    }
}

/// The filter's floor (docs/routing.md, "The filter") keeps every filter
/// scenario's outcome against the filter without it: the same statuses
/// step by step in kind (certified or not), no violation, and a total
/// deviation `Σ ‖u − u_ref‖²` within 0.1 % (the floor stops at a plan
/// within twice the duality-gap tolerance of the relaxation, so only the
/// solver's accuracy may differ); and it is what makes many islands cheap:
/// double_integrator_auto solves at most half the subproblems.
#[test]
fn the_filter_floor_keeps_outcomes_and_saves_solves() {
    let mut compared = 0;
    // The committed specs, and a point mass with drag whose automatic
    // islands made routing cost 28 % more before plans were ranked by
    // progress (tests/routing/).
    let mut all = specs();
    all.push(root().join("tests/routing/point_mass_drag.mpcbf"));
    for spec in all {
        let c = mpcbf_codegen::compile_committed(&spec).unwrap();
        let p = &c.problem;
        // Polynomial models have no floor: both runs would be one.
        if c.model().dims().nonlinear {
            continue;
        }
        for sc in p.scenarios.iter().filter(|s| s.reference_input.is_some()) {
            let model = c.model();
            let d = model.dims();
            let u_ref = sc.reference_input.clone().unwrap();
            let run = |floor: bool| {
                let mut buf = vec![0.0; workspace_len(d)];
                let mut ctl =
                    Controller::new(model.clone(), &mut buf, Settings::default()).unwrap();
                ctl.disable_filter_floor(!floor);
                let (mut x, mut u, mut next) = (sc.x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
                let (mut dev, mut solves, mut certified, mut unsafe_states) =
                    (0.0, 0, Vec::new(), 0);
                for _ in 0..sc.steps {
                    let st = ctl.filter(&x, &u_ref, &mut u);
                    certified.push(st.is_certified());
                    solves += ctl.last_work().subproblems;
                    dev += u
                        .iter()
                        .zip(&u_ref)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>();
                    model.step(&x, &u, &mut next);
                    std::mem::swap(&mut x, &mut next);
                    let mut g = vec![0.0; d.n_safe];
                    model.safe_values(&x, &mut g);
                    unsafe_states += usize::from(g.iter().any(|v| *v < 0.0));
                }
                (dev, solves, certified, unsafe_states)
            };
            let (on, off) = (run(true), run(false));
            let case = format!("{} {}", p.name, sc.name);
            eprintln!(
                "{case}: deviation {:.3} with the floor ({} subproblems), {:.3} without ({})",
                on.0, on.1, off.0, off.1
            );
            assert_eq!(on.3, 0, "{case}: unsafe states");
            assert_eq!(on.2, off.2, "{case}: statuses");
            assert!((on.0 - off.0).abs() <= 1e-3 * off.0, "{case}: deviation");
            if p.name == "double_integrator_auto" {
                assert!(2 * on.1 <= off.1, "{case}: {} against {}", on.1, off.1);
            }
            compared += 1;
        }
    }
    assert!(compared >= 3, "{compared} filter scenarios");
}
