//! The human-readable summaries of a spec (`mpcbf-gen check`) and of its
//! certificate (`mpcbf-gen synth`), written once for every front door: the
//! CLI prints them, the Python package returns them (`Spec.summary`).
//! Machine-readable output is JSON and lives with the types it serializes.

use std::fmt::Write;

use mpcbf_codegen::Compiled;
use mpcbf_dsl::display::{num, vec};
use mpcbf_dsl::problem::{Mode, Side};
use mpcbf_dsl::{Problem, Sampling};
use nalgebra::DMatrix;

/// Describes a weight matrix: `10·I`, `diag(1, 2)` or its rows.
pub fn weight(w: &DMatrix<f64>) -> String {
    let n = w.nrows();
    let diagonal = (0..n).all(|i| (0..n).all(|j| i == j || w[(i, j)] == 0.0));
    if diagonal {
        let d: Vec<f64> = (0..n).map(|i| w[(i, i)]).collect();
        if d.iter().all(|x| *x == d[0]) {
            return if d[0] == 0.0 {
                "0".into()
            } else {
                format!("{}·I", num(d[0]))
            };
        }
        return format!("diag{}", vec(&d));
    }
    matrix(w)
}

/// Formats a matrix as `[[a, b], [c, d]]`.
pub fn matrix(m: &DMatrix<f64>) -> String {
    let rows: Vec<String> = m
        .row_iter()
        .map(|r| {
            format!(
                "[{}]",
                r.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
            )
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// What the model leaves out of the sampled continuous plant
/// (`mpcbf_codegen::sampling_gap`), for a continuous-time spec, and whether the
/// certificate covers it (`plant = continuous`).
fn sampling_summary(s: &mut String, p: &Problem) {
    use mpcbf_codegen::{NoGap, sampling_gap as gap};
    use mpcbf_dsl::problem::{Method, Plant};
    let covered = p.discretization.plant == Plant::Continuous;
    match gap(p, mpcbf_codegen::default_cuts(p.n())) {
        Ok(g) => {
            let boxed: Vec<String> = g
                .states
                .iter()
                .map(|(l, h)| format!("[{}, {}]", num(*l), num(*h)))
                .collect();
            let _ = writeln!(
                s,
                "  sampling      the plant ẋ = f(x) + g(x)·u with u held over each dt differs from the map by at most"
            );
            let _ = writeln!(
                s,
                "                {} per step (per state), and moves at most {} between samples,",
                vec(&g.model_gap()),
                vec(&g.between)
            );
            let _ = writeln!(
                s,
                "                for x in {} and u in the input box (proven, interval arithmetic);",
                boxed.join(" × ")
            );
            if g.method == Method::Zoh {
                let _ = writeln!(
                    s,
                    "                the zero-order hold is the flow itself (0 but for the rounding of exp(A·dt));"
                );
            }
            if covered {
                let _ = writeln!(
                    s,
                    "                plant = continuous: the certificate covers this plant, at the samples and between them"
                );
                let _ = writeln!(
                    s,
                    "                (the gap joins the disturbance box; plans keep {} from the safe set's edge for the path between samples)",
                    vec(&g.segment())
                );
            } else if g.method == Method::Zoh {
                let _ = writeln!(
                    s,
                    "                the certificate covers the samples; add `plant = continuous` to cover the path between them"
                );
            } else {
                let _ = writeln!(
                    s,
                    "                the certificate covers the map, not this gap; add `plant = continuous` to the discretization to cover the plant"
                );
            }
        }
        Err(NoGap::Unbounded) => {
            let _ = writeln!(
                s,
                "  sampling      no bound on the gap to the continuous plant: the safe set gives no box around it"
            );
        }
        Err(NoGap::NoEnclosure) => {
            let _ = writeln!(
                s,
                "  sampling      no bound on the gap to the continuous plant: no enclosure of one sample's flow was found"
            );
        }
        Err(NoGap::DiscreteTime) => {}
    }
}

/// The summary `mpcbf-gen check` prints for a valid spec.
pub fn problem_summary(p: &Problem, path: &str) -> String {
    summary(p, path)
}

/// The sections of the summary a failed precheck (E1005, or a tube that
/// cannot be built) depends on, printed before its diagnostics: the
/// header, the dynamics (and a polynomial map), the sampling bound, the
/// disturbance and its tube, and the horizon. `mpcbf-gen check` prints every section once the spec
/// passes.
pub fn precheck_context(p: &Problem, path: &str) -> String {
    let text = summary(p, path);
    let keep = ["dynamics", "map", "sampling", "disturbance", "mpc"];
    let mut out = String::from("the lines of the model this error depends on:\n");
    let mut kept = false;
    for (i, line) in text.lines().enumerate() {
        // A section starts with its label after two spaces; its other lines
        // are indented further. The header (line 0) is kept.
        let label = line
            .strip_prefix("  ")
            .filter(|rest| !rest.starts_with(' '))
            .map(|rest| rest.split_whitespace().next().unwrap_or(""));
        if let Some(label) = label {
            kept = keep.contains(&label);
        }
        // The closing `ok: … is valid` would contradict the error.
        if i > 0 && !line.starts_with(' ') {
            kept = false;
        }
        if i == 0 || kept {
            out.push_str(line);
            out.push('\n');
        }
    }
    out.push('\n');
    out
}

/// `k` and the word, plural unless `k` is 1.
fn plural(k: usize, w: &str) -> String {
    format!("{k} {w}{}", if k == 1 { "" } else { "s" })
}

fn summary(p: &Problem, path: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} ({}), {} ({})",
        p.name,
        plural(p.n(), "state"),
        p.states.join(", "),
        plural(p.m(), "input"),
        p.inputs.join(", ")
    );
    dynamics_summary(&mut s, p);
    constraints_summary(&mut s, p);
    disturbance_summary(&mut s, p);
    fixed_points_summary(&mut s, p);
    mpc_summary(&mut s, p);
    let _ = writeln!(s, "ok: {path} is valid");
    s
}

/// The summary's dynamics: the hash, the discretization and the map the
/// certificate covers.
fn dynamics_summary(s: &mut String, p: &Problem) {
    let _ = writeln!(s, "  spec sha256   {}", p.spec_sha256);
    let disc = p.discretization_text();
    let _ = match p.sampling() {
        Sampling::Continuous { .. } => writeln!(s, "  dynamics      continuous time, {disc}"),
        Sampling::Discrete { .. } => writeln!(s, "  dynamics      {disc}"),
    };
    if let Some(poly) = &p.polynomial {
        // The discrete-time map is what is certified: print it exactly,
        // with shortest round-trip coefficients.
        let _ = writeln!(
            s,
            "  map           x⁺ = f_d(x) + g_d(x)·u, polynomial of degree {} (the model the certificate covers)",
            poly.discrete.degree()
        );
        for (i, name) in p.states.iter().enumerate() {
            let mut text = poly.discrete.drift[i].display(&p.states).to_string();
            for (j, u) in p.inputs.iter().enumerate() {
                let g = &poly.discrete.input[i][j];
                if !g.is_zero() {
                    text.push_str(&format!(" + ({})·{u}", g.display(&p.states)));
                }
            }
            let _ = writeln!(s, "    {name}⁺ = {text}");
        }
        sampling_summary(s, p);
    } else {
        let _ = writeln!(s, "  A_d           {}", matrix(&p.discrete.a));
        let _ = writeln!(s, "  B_d           {}", matrix(&p.discrete.b));
        if p.discrete.c.iter().any(|c| *c != 0.0) {
            let _ = writeln!(s, "  c_d           {}", vec(&p.discrete.c));
        }
        // Only asked for: the exact hold's samples need no bound.
        if p.discretization.plant == mpcbf_dsl::problem::Plant::Continuous {
            sampling_summary(s, p);
        }
    }
}

/// The summary's safe set and input constraints.
fn constraints_summary(s: &mut String, p: &Problem) {
    let _ = writeln!(
        s,
        "  safe set      {}",
        plural(p.safe_set.len(), "constraint")
    );
    for c in &p.safe_set {
        let _ = writeln!(
            s,
            "    line {:<4}   {}   [{}, degree {}]",
            c.line,
            c.source,
            kind_name(c.kind),
            c.degree
        );
    }
    let _ = writeln!(s, "  inputs");
    for b in &p.input_bounds {
        let _ = writeln!(s, "    {} <= {} <= {}", num(b.lower), b.input, num(b.upper));
    }
    for r in &p.input_rows {
        let _ = writeln!(s, "    {}", r.source);
    }
}

/// The summary's disturbance and its tube, for a spec with one or sampled
/// from a continuous plant.
fn disturbance_summary(s: &mut String, p: &Problem) {
    let continuous = p.discretization.plant == mpcbf_dsl::problem::Plant::Continuous;
    if p.disturbance.is_some() || continuous {
        let _ = writeln!(
            s,
            "  disturbance   x⁺ = f_d(x, u) + w, plans tightened by its tube"
        );
        match &p.disturbance {
            Some(w) => {
                for (i, state) in p.states.iter().enumerate() {
                    if w.lower[i] != 0.0 || w.upper[i] != 0.0 {
                        let _ = writeln!(
                            s,
                            "    {} <= w_{state} <= {}",
                            num(w.lower[i]),
                            num(w.upper[i])
                        );
                    }
                }
            }
            None => {
                let _ = writeln!(s, "    none declared: the sampling gap alone");
            }
        }
        match mpcbf_codegen::Tube::of(p) {
            Ok(Some(t)) => {
                if continuous {
                    let _ = writeln!(
                        s,
                        "    with gap    |w| ≤ {} per state (declared plus the sampling gap)",
                        vec(&t.half_width)
                    );
                }
                let _ = writeln!(s, "    tube gain   K_t = {}", matrix(&t.gain));
                let _ = writeln!(
                    s,
                    "    error box   ē_N = {} at the horizon's end",
                    vec(&t.state[t.horizon()])
                );
            }
            Ok(None) => {}
            Err(e) => {
                let _ = writeln!(s, "    tube        {e}");
            }
        }
    }
}

/// The summary's fixed points and the automatic ones left out.
fn fixed_points_summary(s: &mut String, p: &Problem) {
    let _ = writeln!(s, "  fixed points  {}", p.fixed_points.len());
    let width = p
        .fixed_points
        .iter()
        .map(|f| f.name.len())
        .max()
        .unwrap_or(0);
    for f in &p.fixed_points {
        let active: Vec<String> = f
            .active_bounds
            .iter()
            .map(|a| {
                let side = if a.side == Side::Lower {
                    "lower"
                } else {
                    "upper"
                };
                format!("{} on its {side} bound", p.inputs[a.input])
            })
            .collect();
        let _ = writeln!(
            s,
            "    {:<width$}   x̄ = {}   ū = {}   safe margin {}{}",
            f.name,
            vec(&f.state),
            vec(&f.input),
            num(f.safe_margin),
            if active.is_empty() {
                String::new()
            } else {
                format!("   ({})", active.join(", "))
            }
        );
    }
    for (name, why) in &p.auto_skipped {
        let _ = writeln!(s, "    {name} left out: {why}");
    }
}

/// The summary's MPC problem and scenarios.
fn mpc_summary(s: &mut String, p: &Problem) {
    let goal = match &p.mpc.goal_fixed_point {
        Some(name) => format!("{name} {}", vec(&p.mpc.goal)),
        None => vec(&p.mpc.goal),
    };
    let modes: Vec<&str> = p
        .mpc
        .modes
        .iter()
        .map(|m| match m {
            Mode::Controller => "controller (eq. 9)",
            Mode::Filter => "safety filter (eq. 10)",
        })
        .collect();
    let _ = writeln!(
        s,
        "  mpc           horizon N = {}, goal {goal}, u_goal = {}",
        p.mpc.horizon,
        vec(&p.mpc.goal_input)
    );
    let w = &p.mpc.weights;
    let _ = writeln!(
        s,
        "    weights     Q = {}, R = {}, S (Δu) = {}, P (terminal) = {}",
        weight(&w.state),
        weight(&w.input),
        weight(&w.rate),
        weight(&w.terminal)
    );
    let _ = writeln!(s, "    modes       {}", modes.join(", "));
    if !p.scenarios.is_empty() {
        let _ = writeln!(s, "  scenarios     {}", p.scenarios.len());
        for sc in &p.scenarios {
            let mode = match (&sc.mode, &sc.reference_input) {
                (Mode::Filter, Some(u)) => format!("filter, u_ref = {}", vec(u)),
                _ => "controller".into(),
            };
            let _ = writeln!(
                s,
                "    {}   x0 = {}, {} steps, {mode}",
                sc.name,
                vec(&sc.x0),
                sc.steps
            );
        }
    }
}

/// A set's contraction claim as verified, and the arrival bound it implies
/// (docs/certificate.md, "Contraction").
fn contraction(facts: &mpcbf_codegen::SetFacts, format: u32) -> String {
    let Some(r) = &facts.contraction else {
        return if format < mpcbf_codegen::CERTIFICATE_FORMAT {
            "none claimed (an older certificate: `mpcbf-gen synth SPEC --write` adds it)"
        } else {
            "none proven (no rate below 1 verified for the law)"
        }
        .to_string();
    };
    r.describe()
}

/// The summary `mpcbf-gen synth` prints.
pub fn certificate_summary(c: &Compiled) -> String {
    let (p, verified, reports) = (&c.problem, &c.certificate, &c.reports);
    let cert = verified.get();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} verified invariant {} ({})",
        p.name,
        cert.sets.len(),
        if cert.sets.len() == 1 { "set" } else { "sets" },
        covers(p, cert.invariance)
    );
    for (j, (set, facts)) in cert.sets.iter().zip(verified.facts()).enumerate() {
        let r = reports.get(j);
        let m = &facts.margins;
        let _ = writeln!(s, "  {}", set.fixed_point);
        let _ = writeln!(
            s,
            "    center      x̄ = {}   ū = {}",
            vec(&set.center),
            vec(&set.input)
        );
        let _ = writeln!(s, "    semi-axes   {}", vec(&facts.semi_axes));
        let how = match r {
            Some(r) => format!(
                "baseline {}, {} SDPs, shrink {}",
                num(r.baseline_log_det),
                r.sdps,
                num(r.shrink)
            ),
            None => "from the certificate file".to_string(),
        };
        let _ = writeln!(s, "    log det X   {}   ({how})", num(facts.log_det));
        let _ = writeln!(s, "    K           {}", matrix(&set.k));
        let _ = writeln!(
            s,
            "    margins     invariance {}, inputs {}, safe set {}",
            num(m.invariance),
            vec(&m.inputs),
            vec(&m.safe_set)
        );
        let _ = writeln!(
            s,
            "    contraction {}",
            contraction(facts, cert.format_version)
        );
        if let Some(rb) = &m.robust {
            let _ = writeln!(
                s,
                "    robust      backup {}, terminal {}, inflation {}, terminal inputs {}",
                num(rb.backup),
                num(rb.terminal),
                num(rb.inflation),
                vec(&rb.terminal_inputs)
            );
        }
        if let Some(r) = r {
            let _ = writeln!(s, "    time        {:.1} ms", r.elapsed.as_secs_f64() * 1e3);
        }
    }
    for d in &cert.dropped {
        let _ = writeln!(
            s,
            "  {} dropped (auto fixed point, no certified set): {}",
            d.fixed_point, d.reason
        );
    }
    s.push_str(&graph_summary(&c.lowered, &c.graph));
    let b = StepBudget::of(p, cert.sets.len(), DEFAULT_FLOPS_PER_SECOND);
    let _ = writeln!(
        s,
        "step budget: at most {} flops, {} at {} Gflop/s sustained; {} (`mpcbf-gen budget` details it)",
        b.max_flops,
        seconds(b.max_seconds),
        num(b.flops_per_second / 1e9),
        b.verdict()
    );
    s
}

/// What a certificate's sets are invariant for: the exact model, the model
/// under the declared disturbance, and with `plant = continuous` the
/// sampled continuous-time plant (the sampling gap joins the disturbance).
fn covers(p: &Problem, invariance: mpcbf_codegen::Invariance) -> String {
    use mpcbf_codegen::Invariance;
    use mpcbf_dsl::problem::Plant;
    if invariance == Invariance::Continuous {
        return invariance.describe().to_string();
    }
    let continuous = p.discretization.plant == Plant::Continuous;
    match (p.disturbance.is_some(), continuous) {
        (false, false) => "discrete-time invariance of the exact model".to_string(),
        (true, false) => {
            "robust discrete-time invariance: the model plus every disturbance in the declared box"
                .to_string()
        }
        (false, true) => "robust invariance of the sampled continuous plant: the model plus its proven sampling gap".to_string(),
        (true, true) => "robust invariance of the sampled continuous plant: the model plus the declared disturbance and the proven sampling gap".to_string(),
    }
}

/// The rate a step's worst case is timed at unless one is given: 1 Gflop/s
/// sustained, a fast microcontroller's double-precision rate or a slow
/// desktop core's.
pub const DEFAULT_FLOPS_PER_SECOND: f64 = 1e9;

/// A step's worst-case work at the default settings, timed at a rate and
/// held against the spec's sample time (`mpcbf-gen budget`, and the last
/// line of `synth`'s summary).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepBudget {
    /// The worst case's floating-point operations
    /// (`mpcbf_runtime::budget_sparse`).
    pub max_flops: u64,
    /// The rate it is timed at.
    pub flops_per_second: f64,
    /// `max_flops / flops_per_second`.
    pub max_seconds: f64,
    /// The spec's sample time, if it has one.
    pub dt: Option<f64>,
}

impl StepBudget {
    /// The budget of a controller of `p` with `sets` sets.
    pub fn of(p: &Problem, sets: usize, flops_per_second: f64) -> StepBudget {
        let d = mpcbf_codegen::runtime_dims(p, sets);
        let b = mpcbf_runtime::budget_sparse(
            d,
            &mpcbf_runtime::Settings::default(),
            mpcbf_codegen::nonzeros(p),
        );
        let max_flops = b.max_flops();
        StepBudget {
            max_flops,
            flops_per_second,
            max_seconds: max_flops as f64 / flops_per_second,
            dt: p.sampling().seconds(),
        }
    }

    /// The worst case as a fraction of the period, if the spec has a `dt`.
    pub fn period_fraction(&self) -> Option<f64> {
        self.dt
            .filter(|dt| *dt > 0.0)
            .map(|dt| self.max_seconds / dt)
    }

    /// Whether the worst case fits the period, if the spec has a `dt`.
    pub fn fits_period(&self) -> Option<bool> {
        self.period_fraction().map(|f| f <= 1.0)
    }

    /// The comparison in words.
    pub fn verdict(&self) -> String {
        match (self.dt, self.period_fraction()) {
            (Some(dt), Some(f)) if f <= 1.0 => {
                format!("fits dt = {} s ({:.1} % of the period)", num(dt), 100.0 * f)
            }
            (Some(dt), Some(f)) => format!(
                "does NOT fit dt = {} s: {:.2}× the period; a faster target, fewer sets, \
                 a shorter horizon or a lower iteration cap (max_iter) shortens it",
                num(dt),
                f
            ),
            _ => "the spec has no dt to compare it with".to_string(),
        }
    }
}

/// A duration for people: ms from a millisecond up, else µs, else s.
pub fn seconds(s: f64) -> String {
    if s >= 1.0 {
        format!("{} s", num(s))
    } else if s >= 1e-3 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{:.1} µs", s * 1e6)
    }
}

/// The island graph's edges and routes (docs/routing.md), and a warning
/// for every island without a route.
fn graph_summary(l: &mpcbf_codegen::Lowered, g: &mpcbf_codegen::Graph) -> String {
    let mut s = String::new();
    let name = |j: usize| l.fixed_point(j);
    let _ = writeln!(
        s,
        "island graph: {} edges, goal island {}",
        g.edges.len(),
        name(g.goal)
    );
    for e in &g.edges {
        let kind = match (e.kind, e.launch) {
            (mpcbf_codegen::EdgeKind::Center, Some(eps)) => {
                format!("from the center; launch set V ≤ {}", num(eps))
            }
            (mpcbf_codegen::EdgeKind::Center, None) => "from the center".to_string(),
            (mpcbf_codegen::EdgeKind::Exit, _) => "from the exit point".to_string(),
        };
        let _ = writeln!(
            s,
            "  {} → {}   cost {}   ({kind})",
            name(e.from),
            name(e.to),
            num(e.cost)
        );
    }
    for j in (0..g.next.len()).filter(|&j| j != g.goal && g.next[j] != mpcbf_runtime::NO_ROUTE) {
        let route: Vec<&str> = g.route(j).into_iter().map(name).collect();
        let _ = writeln!(s, "  route {}", route.join(" → "));
    }
    if g.next.len() > 1 {
        let _ = writeln!(
            s,
            "arrival (route follower, nominal model; docs/routing.md \"Arrival\"):"
        );
        for line in g.arrival_lines(l) {
            let _ = writeln!(s, "  {line}");
        }
    }
    // Each further goal (`mpc.goals`): the same edges, its own routes and
    // bounds.
    for (goal, gg) in &g.goals {
        let _ = writeln!(s, "goal {goal} (`set_goal`): goal island {}", name(gg.goal));
        for j in
            (0..gg.next.len()).filter(|&j| j != gg.goal && gg.next[j] != mpcbf_runtime::NO_ROUTE)
        {
            let route: Vec<&str> = gg.route(j).into_iter().map(name).collect();
            let _ = writeln!(s, "  route {}", route.join(" → "));
        }
        for line in gg.arrival_lines(l) {
            let _ = writeln!(s, "  {line}");
        }
    }
    for w in g.warnings(l) {
        let _ = writeln!(s, "warning: {w}");
    }
    for (goal, gg) in &g.goals {
        if l.fixed_point(gg.goal) != goal.as_str() {
            let _ = writeln!(
                s,
                "warning: the goal `{goal}` has no certified set; set_goal sends the controller to the island nearest the spec's goal, `{}`",
                name(gg.goal)
            );
        }
    }
    s
}

fn kind_name(k: mpcbf_dsl::problem::ConstraintKind) -> &'static str {
    match k {
        mpcbf_dsl::problem::ConstraintKind::Halfspace => "halfspace",
        mpcbf_dsl::problem::ConstraintKind::Quadratic => "quadratic",
        mpcbf_dsl::problem::ConstraintKind::Polynomial => "polynomial",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_compact() {
        assert_eq!(num(0.01), "0.01");
        assert_eq!(num(-1.0), "-1");
        assert_eq!(num(0.9851365265088895), "0.985137");
        assert_eq!(num(2.47e-5), "2.470e-5");
        assert_eq!(num(100.0), "100");
    }
}
