//! The generated module's constants, one block per kind of data: the
//! dimensions, the discretized model, the input bounds and rows, the cost,
//! each terminal set, the tube and the island graph. Each constant carries
//! a doc comment that says what it is and where it came from.

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use super::{Lits, array, lit};
use crate::display::{num, vec};
use crate::lower::Lowered;
use crate::route::arrival_bounds::Tables;
use crate::route::graph::Graph;

/// The dimensions, the model's matrices, the input bounds and rows, and the
/// cost.
pub(super) fn model_data(l: &Lowered) -> TokenStream {
    let d = l.dims;
    let (n, m) = (d.nx, d.nu);
    let rt = quote!(::mpcbf_runtime);
    let disc = &l.discretization;
    let Lits {
        n: n_l,
        m: m_l,
        nn,
        nm,
        mm,
        h: h_l,
        n_safe: ns_l,
        n_rows: nr_l,
        n_sets: nsets_l,
        rows: rows_l,
        ..
    } = Lits::of(l);
    let a_d = array(&l.a_d);
    let b_d = array(&l.b_d);
    let c_d = array(&l.c_d);
    let lo = array(&l.u_lower);
    let hi = array(&l.u_upper);
    let rows = array(&l.input_rows);
    let rhs = array(&l.input_rows_rhs);
    let c = &l.cost;
    let (q, r, s, pt) = (array(&c.q), array(&c.r), array(&c.s), array(&c.p));
    let goal = array(&c.goal);
    let goal_u = array(&c.goal_input);
    let nonlinear = l.map.is_some();
    let rate = l.dims.rate;
    let affine_part = if nonlinear {
        "; for these polynomial dynamics, the map's part of degree ≤ 1 about the origin (`step` is the whole map)"
    } else {
        ""
    };
    let doc_a =
        format!(" Discretized state matrix `A_d` ({disc}), {n}×{n} row-major{affine_part}.");
    let doc_b =
        format!(" Discretized input matrix `B_d` ({disc}), {n}×{m} row-major{affine_part}.");
    let doc_c = format!(" Discretized affine term `c_d` ({disc}){affine_part}.");
    quote! {
        /// Dimensions: states, inputs, horizon, safe-set constraints, input rows, terminal sets.
        pub const DIMS: #rt::Dims = #rt::Dims { nx: #n_l, nu: #m_l, horizon: #h_l, n_safe: #ns_l, n_rows: #nr_l, n_sets: #nsets_l, nonlinear: #nonlinear, rate: #rate };
        /// Floats of workspace a controller needs (see [`Storage`]).
        pub const WORKSPACE_LEN: usize = #rt::workspace_len(DIMS);

        #[doc = #doc_a]
        pub const A_D: [f64; #nn] = #a_d;
        #[doc = #doc_b]
        pub const B_D: [f64; #nm] = #b_d;
        #[doc = #doc_c]
        pub const C_D: [f64; #n_l] = #c_d;
        /// Lower input bounds.
        pub const U_LOWER: [f64; #m_l] = #lo;
        /// Upper input bounds.
        pub const U_UPPER: [f64; #m_l] = #hi;
        /// Polytopic input rows `G u ≤ w`: `G`, row-major.
        pub const INPUT_ROWS: [f64; #rows_l] = #rows;
        /// Right-hand sides `w` of the polytopic input rows.
        pub const INPUT_ROWS_RHS: [f64; #nr_l] = #rhs;
        /// Stage weight `Q` on `x − goal`, row-major.
        pub const Q: [f64; #nn] = #q;
        /// Stage weight `R` on `u − u_goal`, row-major.
        pub const R: [f64; #mm] = #r;
        /// Stage weight `S` on `Δu`, row-major.
        pub const S: [f64; #mm] = #s;
        /// Terminal weight `P` on `x_N − goal`, row-major.
        pub const P_TERMINAL: [f64; #nn] = #pt;
        /// The goal state.
        pub const GOAL: [f64; #n_l] = #goal;
        /// The goal's equilibrium input.
        pub const GOAL_INPUT: [f64; #m_l] = #goal_u;
    }
}

/// Each terminal set's constants, and the arms of `Model::terminal` that
/// serve them.
pub(super) fn sets(l: &Lowered) -> (TokenStream, Vec<TokenStream>) {
    let d = l.dims;
    let (n, m) = (d.nx, d.nu);
    let rt = quote!(::mpcbf_runtime);
    let states = l.states.join(", ");
    let inputs = l.inputs.join(", ");
    let Lits {
        n: n_l,
        m: m_l,
        nn,
        mn,
        ..
    } = Lits::of(l);
    // Terminal sets.
    let mut set_consts = Vec::new();
    let mut set_arms = Vec::new();
    for (j, set) in l.sets.iter().enumerate() {
        let c = format_ident!("SET_{}_CENTER", j);
        let u = format_ident!("SET_{}_INPUT", j);
        let pp = format_ident!("SET_{}_P", j);
        let k = format_ident!("SET_{}_K", j);
        let (cv, uv, pv, kv) = (
            array(&set.center),
            array(&set.input),
            array(&set.p),
            array(&set.k),
        );
        let doc_c = format!(
            " Center `x̄` of terminal set {j}, fixed point `{}` ({states}).",
            set.fixed_point
        );
        let doc_u = format!(
            " Equilibrium input `ū` of fixed point `{}` ({inputs}).",
            set.fixed_point
        );
        let doc_p = format!(
            " `P = X⁻¹` of set {j} (`{}`), row-major: `h(x) = 1 − (x − x̄)ᵀ P (x − x̄)`; volume {}, semi-axes {}.",
            set.fixed_point,
            num(set.facts.volume),
            vec(&set.facts.semi_axes)
        );
        let doc_k = format!(
            " Local law `u = ū + K (x − x̄)` of set {j} (`{}`), {m}×{n} row-major. {}.",
            set.fixed_point,
            match &set.facts.contraction {
                Some(r) => format!("Contraction: {}", r.describe()),
                None => "No contraction claim".to_string(),
            }
        );
        set_consts.push(quote! {
            #[doc = #doc_c]
            pub const #c: [f64; #n_l] = #cv;
            #[doc = #doc_u]
            pub const #u: [f64; #m_l] = #uv;
            #[doc = #doc_p]
            pub const #pp: [f64; #nn] = #pv;
            #[doc = #doc_k]
            pub const #k: [f64; #mn] = #kv;
        });
        let j_l = Literal::usize_unsuffixed(j);
        set_arms
            .push(quote!(#j_l => #rt::TerminalSet { center: &#c, input: &#u, p: &#pp, k: &#k },));
    }

    (quote!(#(#set_consts)*), set_arms)
}

/// The `TerminalSet` served for an index out of range.
pub(super) fn no_set(l: &Lowered) -> TokenStream {
    let rt = quote!(::mpcbf_runtime);
    let Lits {
        n: n_l,
        m: m_l,
        nn,
        mn,
        ..
    } = Lits::of(l);
    quote! {
        /// What [`Model::terminal`](::mpcbf_runtime::Model::terminal) answers
        /// for a set index out of range: all NaN, which every check rejects,
        /// so no index can borrow another set's data.
        const NO_SET: #rt::TerminalSet<'static> = #rt::TerminalSet {
            center: &[f64::NAN; #n_l],
            input: &[f64::NAN; #m_l],
            p: &[f64::NAN; #nn],
            k: &[f64::NAN; #mn],
        };
    }
}

/// The island graph's constants and the `Model::routes` method
/// ([`crate::route::graph`]).
pub(super) fn route_items(l: &Lowered, g: &Graph, rt: &TokenStream) -> (TokenStream, TokenStream) {
    let us = Literal::usize_unsuffixed;
    let name = |j: usize| l.fixed_point(j);
    let next = indices(&g.next, mpcbf_runtime::NO_ROUTE, &quote!(#rt::NO_ROUTE));
    let edges: Vec<TokenStream> = g
        .edges
        .iter()
        .map(|e| {
            let (f, t) = (us(e.from), us(e.to));
            let c = lit(e.cost);
            quote!((#f, #t, #c))
        })
        .collect();
    let (n_sets, n_edges, goal) = (us(g.next.len()), us(g.edges.len()), us(g.goal));
    let (targets, start) = g.adjacency();
    let (n_start, n_targets) = (us(start.len()), us(targets.len()));
    let targets: Vec<Literal> = targets.into_iter().map(us).collect();
    let start: Vec<Literal> = start.into_iter().map(us).collect();
    let doc_goal = format!(" The goal's island: set {} (`{}`).", g.goal, name(g.goal));
    // One route per line, so a reviewer reads the graph's effect as a list.
    let mut doc_next = vec![
        " Per set, the next island on its cheapest route to the goal's (`NO_ROUTE`: none); the stage costs track that island's center while a plan ends in the set.".to_string(),
        String::new(),
        " Routes:".to_string(),
    ];
    doc_next.extend((0..g.next.len()).filter(|&j| j != g.goal).map(|j| {
        if g.next[j] == mpcbf_runtime::NO_ROUTE {
            format!(" - `{}`: no route", name(j))
        } else {
            let r: Vec<&str> = g.route(j).into_iter().map(name).collect();
            format!(" - `{}`", r.join(" → "))
        }
    }));
    if g.next.len() <= 1 {
        doc_next.push(" - none needed".to_string());
    }
    let consts = quote! {
        #[doc = #doc_goal]
        pub const GOAL_ISLAND: usize = #goal;
        #(#[doc = #doc_next])*
        pub const ROUTE_NEXT: [usize; #n_sets] = [#(#next),*];
        /// The island graph's edges `(from, to, cost)`: a plan from the
        /// source's center or exit point into the target set verified on
        /// this model at build time, with its eq. 9 cost (docs/routing.md).
        /// A `static`, not a `const`: with many islands it is large, and
        /// nothing on the step path reads it.
        pub static ISLAND_EDGES: [(usize, usize, f64); #n_edges] = [#(#edges),*];
        /// Per set, the sets whose ellipsoids meet it, in index order: the
        /// safety filter tries its plan's island and these first.
        pub static ISLAND_NEIGHBORS: [usize; #n_targets] = [#(#targets),*];
        /// Where each set's neighbours start in [`ISLAND_NEIGHBORS`].
        pub const NEIGHBOR_START: [usize; #n_start] = [#(#start),*];
    };
    let (arrival_consts, arrival) = arrival_items(l, g, rt, &TokenStream::new());
    let consts = quote! { #consts #arrival_consts };
    let method = quote! {
        /// The routes of the island graph ([`ROUTE_NEXT`], [`GOAL_ISLAND`])
        /// and the route follower's tables.
        fn routes(&self) -> Option<#rt::Routes<'_>> {
            Some(#rt::Routes {
                goal: GOAL_ISLAND,
                next: &ROUTE_NEXT,
                neighbors: &ISLAND_NEIGHBORS,
                neighbor_start: &NEIGHBOR_START,
                arrival: #arrival,
            })
        }
    };
    (consts, method)
}

/// The route follower's constants ([`crate::route::arrival_bounds::Tables`]) and the
/// expression of `Routes::arrival`: `None` when no island has a bound.
///
/// `path` prefixes the constants in the expression (`goal_1::` for a
/// further goal's, [`super::goals`]).
pub(super) fn arrival_items(
    l: &Lowered,
    g: &Graph,
    rt: &TokenStream,
    path: &TokenStream,
) -> (TokenStream, TokenStream) {
    let Some(t) = Tables::of(l, g) else {
        return (TokenStream::new(), quote!(None));
    };
    let us = Literal::usize_unsuffixed;
    let s = us(t.bound.len());
    let bound = indices(&t.bound, mpcbf_runtime::NO_BOUND, &quote!(#rt::NO_BOUND));
    let next = indices(&t.next, mpcbf_runtime::NO_ROUTE, &quote!(#rt::NO_ROUTE));
    let steer: Vec<Literal> = t.steer.iter().map(|&v| us(v)).collect();
    let launch = array(&t.launch);
    let inputs = array(&t.inputs);
    let states = array(&t.states);
    let hops: Vec<Literal> = t.hops.iter().map(|&v| us(v)).collect();
    let radius = array(&t.radius);
    let point_inputs = array(&t.point_inputs);
    let refs = array(&t.refs);
    let ref_start: Vec<Literal> = t.ref_start.iter().map(|&v| us(v)).collect();
    let (n_refs, n_starts) = (us(t.refs.len()), us(t.ref_start.len()));
    let (n_in, n_st, n_pi) = (
        us(t.inputs.len()),
        us(t.states.len()),
        us(t.point_inputs.len()),
    );
    let mut doc_bound = vec![
        " Per set, `R`: the steps of its route's proof (`NO_BOUND`: none; docs/routing.md, \"Arrival\"). From a state in several sets the route follower starts with the largest of their `R`, so the bound for every state of a set, listed here, is the largest `R` of the sets it meets. On the nominal model the follower reaches the goal (within the goal tolerance; the goal's island when its law has no count into that ball):".to_string(),
        String::new(),
    ];
    doc_bound.extend(
        g.arrival_lines(l)
            .into_iter()
            .map(|line| format!(" - {line}")),
    );
    let consts = quote! {
        #(#[doc = #doc_bound])*
        pub const ARRIVAL_BOUND: [usize; #s] = [#(#bound),*];
        /// Per set, the island its launch plan leads to: the next on the
        /// follower's route, which has the fewest proven steps (it may
        /// differ from [`ROUTE_NEXT`], the cheapest; `NO_ROUTE`: none).
        pub const ARRIVAL_NEXT: [usize; #s] = [#(#next),*];
        /// Per set, the steering steps from `V ≤ 1` into the launch set: the
        /// local law's, or the approach's when the launch point is not the
        /// center (docs/routing.md, "What is checked at build time"); the
        /// goal's island's, into the goal's ball.
        pub const STEER_STEPS: [usize; #s] = [#(#steer),*];
        /// Per set, `ε`: the launch set `V(x − e) ≤ ε` around the launch
        /// point `e` of the edge to the next island, proven at build time
        /// for every state in it (0: none); the goal's island's is the
        /// goal's ball `V ≤ ε` about its center, inside the goal tolerance.
        pub const LAUNCH_LEVEL: [f64; #s] = #launch;
        /// Per set, the launch plan's inputs (N × m): the edge's verified
        /// plan from its launch point.
        pub static LAUNCH_INPUTS: [f64; #n_in] = #inputs;
        /// Per set, the launch plan's states (N + 1 of n); the first is the
        /// launch point `e`: the set's center, or a point on the way to its
        /// exit toward the next island.
        pub static LAUNCH_STATES: [f64; #n_st] = #states;
        /// Per set, the hops of the approach from the center to the launch
        /// point (0: the launch point is the center).
        pub const LAUNCH_HOPS: [usize; #s] = [#(#hops),*];
        /// Per set, the approach's radius about the center in the set's `P`
        /// norm: a hop is taken once the state is within half a reference's
        /// radius of it.
        pub const LAUNCH_RADIUS: [f64; #s] = #radius;
        /// Per set, the launch point's equilibrium input (m per set).
        pub const LAUNCH_POINT_INPUTS: [f64; #n_pi] = #point_inputs;
        /// The approaches' references, per set its `LAUNCH_HOPS` rows, the
        /// last its launch point: per row a state (n), its equilibrium input
        /// (m) and its radius in the set's `P` norm (1). Points of the
        /// segment from the center for linear dynamics, equilibria solved
        /// on the curved manifold for polynomial ones.
        pub static LAUNCH_REFS: [f64; #n_refs] = #refs;
        /// Per set and one more, its first row of [`LAUNCH_REFS`].
        pub const LAUNCH_REF_START: [usize; #n_starts] = [#(#ref_start),*];
    };
    let expr = quote! {
        Some(#rt::Arrival {
            bound: &#path ARRIVAL_BOUND,
            next: &#path ARRIVAL_NEXT,
            steer: &#path STEER_STEPS,
            launch: &#path LAUNCH_LEVEL,
            inputs: &#path LAUNCH_INPUTS,
            states: &#path LAUNCH_STATES,
            hops: &#path LAUNCH_HOPS,
            radius: &#path LAUNCH_RADIUS,
            point_inputs: &#path LAUNCH_POINT_INPUTS,
            refs: &#path LAUNCH_REFS,
            ref_start: &#path LAUNCH_REF_START,
        })
    };
    (consts, expr)
}

/// The tube's constants and the `Model::tube` method, for a spec with a
/// disturbance; nothing otherwise (the trait's default says there is none).
pub(super) fn tube_items(
    l: &Lowered,
    rt: &TokenStream,
    n_l: &Literal,
) -> (TokenStream, TokenStream) {
    let Some(t) = &l.tube else {
        return (TokenStream::new(), TokenStream::new());
    };
    let d = l.dims;
    let us = Literal::usize_unsuffixed;
    let (n, m, h) = (d.nx, d.nu, d.horizon);
    let (w, gain, state, safe, inputs, rows) = (
        array(&t.half_width),
        array(&t.gain),
        array(&t.state),
        array(&t.safe),
        array(&t.inputs),
        array(&t.rows),
    );
    let (mn, hs, hsafe, hm, hr) = (
        us(m * n),
        us((h + 1) * n),
        us((h + 1) * d.n_safe),
        us(h * m),
        us(h * d.n_rows),
    );
    let doc_w = match &t.sampling {
        None => format!(
            " Half-widths of the declared disturbance `|w_i| ≤ m_i` per state ({}): the certificate and every tightening below are for this box.",
            l.states.join(", ")
        ),
        Some(_) => format!(
            " Half-widths `|w_i| ≤ m_i` per state ({}): the declared disturbance (if any) plus [`SAMPLING_GAP`], so the certificate and every tightening below cover the sampled continuous-time plant (`plant = continuous`).",
            l.states.join(", ")
        ),
    };
    let sampling = t.sampling.as_ref().map(|(gap, segment)| {
        let (gap, segment) = (array(gap), array(segment));
        quote! {
            /// The proven bound, per state, on how far the continuous-time
            /// plant's next sample can be from the model's (input held over
            /// the sample): part of [`DISTURBANCE`].
            pub const SAMPLING_GAP: [f64; #n_l] = #gap;
            /// The proven bound, per state, on how far the path between two
            /// samples can be from the segment to the model's next state: every
            /// stage from 1 on of [`TUBE_STATE`] includes it.
            pub const SAMPLING_SEGMENT: [f64; #n_l] = #segment;
        }
    });
    let doc_gain = format!(
        " Tube gain `K_t`, {m}×{n} row-major: the robust shifted plan corrects its inputs by `K_t` times the drift of its states."
    );
    let doc_state =
        format!(" Half-widths `ē_k` of the error box of stage k = 0 … {h}, {n} per stage.");
    let doc_safe = format!(
        " `κ_k = ½ ē_kᵀ|H|ē_k` of every safe-set constraint at stage k = 0 … {h}: stage k checks `g(x) − Σ ē_k|∇g(x)| − κ_k ≥ 0`."
    );
    let doc_inputs = format!(
        " Tightening `T_k` of every input bound at stage k = 0 … {}: `lo + T_k ≤ u_k ≤ hi − T_k`.",
        h - 1
    );
    let doc_rows = format!(
        " Tightening `T_k` of every polytopic input row at stage k = 0 … {}.",
        h - 1
    );
    let consts = quote! {
        #[doc = #doc_w]
        pub const DISTURBANCE: [f64; #n_l] = #w;
        #[doc = #doc_gain]
        pub const TUBE_GAIN: [f64; #mn] = #gain;
        #[doc = #doc_state]
        pub const TUBE_STATE: [f64; #hs] = #state;
        #[doc = #doc_safe]
        pub const TUBE_SAFE: [f64; #hsafe] = #safe;
        #[doc = #doc_inputs]
        pub const TUBE_INPUTS: [f64; #hm] = #inputs;
        #[doc = #doc_rows]
        pub const TUBE_ROWS: [f64; #hr] = #rows;
        #sampling
    };
    let method = quote! {
        /// The tube of the declared disturbance ([`DISTURBANCE`]): plans
        /// are tightened so that safety holds for every disturbance in it.
        fn tube(&self) -> Option<#rt::Tube<'_>> {
            Some(#rt::Tube { gain: &TUBE_GAIN, state: &TUBE_STATE, safe: &TUBE_SAFE, inputs: &TUBE_INPUTS, rows: &TUBE_ROWS })
        }
    };
    (consts, method)
}

/// `usize` literals, with `none` spelled as the runtime's constant.
pub(super) fn indices(v: &[usize], none: usize, none_name: &TokenStream) -> Vec<TokenStream> {
    v.iter()
        .map(|&k| {
            if k == none {
                none_name.clone()
            } else {
                let k = Literal::usize_unsuffixed(k);
                quote!(#k)
            }
        })
        .collect()
}
