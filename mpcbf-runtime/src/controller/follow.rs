//! The route follower (docs/routing.md, "Arrival"): it keeps a budget of
//! steps within which the state reaches the goal, proven at build
//! time ([`crate::model::Arrival`]), and a witness that the budget still
//! holds. It starts when the state is in an island with a bound, with that
//! bound as its budget. A step's plan from the solver is applied only if it
//! leaves a witness for one step less; otherwise the follower applies the
//! step the proof is made of:
//!
//! - **Transit** (a committed plan enters `C_m` at stage `r`, with
//!   `r` plus `C_m`'s anchor bound within the budget): the plan shifted
//!   (Theorem 1's construction);
//! - **Anchor** (the state is in `C_j`, `s` consecutive steering steps
//!   after it was anywhere in `C_j`): inside the launch set
//!   `{V_j(x − e_j) ≤ ε_j}` the launch plan corrected by `K_j` (proven to
//!   verify into `C_k`, `k` the next island), else a steering step, which
//!   reaches the launch set within `S_j` consecutive steps: `C_j`'s local
//!   law when the launch point `e_j` is the center, else that law about a
//!   reference that hops from `x̄_j` to `e_j` (the approach, whose hop is
//!   part of the anchor): along the segment for a linear model, along
//!   equilibria tabulated at build time on a curved manifold.
//!
//! The goal's island is the last leg: its law steers into the goal's ball
//! `{V_g ≤ ε_g}` (the spec's goal tolerance in `P_g`) within `S_g`
//! consecutive steps, an anchor without a next island, and the follower
//! rests once the state is in the ball.
//!
//! A plan whose next state is in an island with a bound counts as a fresh
//! anchor there, and is applied while the budget affords that: every bound
//! includes a grace of some horizons per island for the solver's own plans.
//!
//! Every input it applies is a plan that passed [`Step::verify`] on the
//! exact model, so safety is as without it; the follower only decides which
//! verified plan goes first. It runs in controller mode with routes on and
//! a model that serves [`crate::model::Arrival`] of the right lengths.
use super::verify::INHERITED;
use super::{Mode, Status, Step};
use crate::model::{Arrival, Model, NO_BOUND};

/// A predicted state enters a set when `h ≥` this, not merely `≥ 0`: the
/// entry is then still an entry when the plant's arithmetic differs from
/// the plan's in the last bits (generated against interpreted models).
pub const ENTRY_MARGIN: f64 = 1e-9;

/// The most hops an approach may have ([`Arrival::hops`]): the follower's
/// scan of an approach's references is bounded by it, so a step's work is.
pub const MAX_HOPS: usize = 256;

/// What the follower applied instead of the solver's plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Follow {
    /// The committed plan, shifted with its set's law appended: the
    /// solver's plan would have entered its island too late.
    Shifted,
    /// The launch plan of the island's edge, from inside its launch set.
    Launch,
    /// The island's local law, which contracts toward the launch set, or
    /// (on an approach) that law about the approach's current reference.
    Steer,
}

/// Why the budget holds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) enum Witness {
    /// None known: the follower waits for a plan into an island with a
    /// bound, or for the state to be in one.
    #[default]
    None,
    /// The state is in `C_set`, `s` consecutive steering steps after it
    /// was anywhere in it; `steering`: the stage costs track `C_set`'s
    /// launch point; `hop`: the approach's reference (`0`: the center).
    Anchor {
        set: usize,
        s: usize,
        steering: bool,
        hop: usize,
    },
    /// The plan enters `C_set` (`h ≥ ENTRY_MARGIN`) at stage `entry`.
    Transit { set: usize, entry: usize },
}

/// A launch point and its equilibrium input, from the follower's tables.
#[derive(Debug, Clone, Copy)]
pub(super) struct Point<'a> {
    pub(super) state: &'a [f64],
    pub(super) input: &'a [f64],
}

/// The follower's memory between steps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct FollowState {
    /// Steps within which the goal is reached (its ball, or its island when
    /// it has no leg into one), from this step on.
    pub(super) budget: usize,
    pub(super) witness: Witness,
}

impl<'w, M: Model> Step<'w, '_, M> {
    /// The follower's tables when this step follows them.
    #[inline(always)]
    pub(super) fn arrival(&self, mode: Mode) -> Option<Arrival<'w>> {
        if mode != Mode::Control || !self.st.lab.switches().route || !self.st.lab.switches().follow
        {
            return None;
        }
        // Arrival bounds are for fixed-point goals, not for a reference.
        if self.st.reference {
            return None;
        }
        let r = self.routes()?;
        let a = r.arrival?;
        let d = self.model.dims();
        let s = d.n_sets;
        let fits = a.bound.len() == s
            && a.next.len() == s
            && a.steer.len() == s
            && a.launch.len() == s
            && a.inputs.len() == s * d.horizon * d.nu
            && a.states.len() == s * (d.horizon + 1) * d.nx
            && a.hops.len() == s
            && a.hops.iter().all(|&h| h <= MAX_HOPS)
            && a.radius.len() == s
            && a.point_inputs.len() == s * d.nu
            && a.ref_start.len() == s + 1
            && r.next.len() == s
            && r.goal < s;
        fits.then_some(a)
    }

    /// Whether the state has arrived: it is in the goal's ball
    /// `{V_g ≤ ε_g}` when the goal's island has a leg into it (a bound
    /// `G + S_g > 0`, its `steer` and `launch`), else in the goal's island.
    /// Then there is nothing left to prove.
    #[inline(always)]
    fn arrived(&self, a: &Arrival<'_>, goal: usize, x: &[f64]) -> bool {
        if self.goal_leg(a, goal) {
            let eps = a.launch.get(goal).copied().unwrap_or(0.0);
            self.level_of(goal, x) <= eps
        } else {
            self.model.h(goal, x) >= 0.0
        }
    }

    /// Whether the goal's island `goal` launches into the goal's ball
    /// (`mpcbf_codegen::route::arrival_bounds::goal_arrival`): its bound is
    /// then `G + S_g`, not 0, with a level above 0.
    #[inline(always)]
    fn goal_leg(&self, a: &Arrival<'_>, goal: usize) -> bool {
        a.bound.get(goal).is_some_and(|&b| b != NO_BOUND && b > 0)
            && a.launch.get(goal).is_some_and(|&e| e > 0.0)
    }

    /// `V_j(x) = 1 − h_j(x)`.
    #[inline(always)]
    fn level_of(&self, j: usize, x: &[f64]) -> f64 {
        1.0 - self.model.h(j, x)
    }

    /// Brings the witness up to the measured state before the step plans:
    /// a transit that is due anchors in its set, an anchor the state left
    /// or whose steering count ran out (model error, a disturbance) is
    /// dropped, and without a witness the state anchors in the island with
    /// the least bound that contains it. In the goal's
    /// island there is nothing left to prove.
    #[inline(always)]
    pub(super) fn follow_begin(&mut self, x: &[f64], mode: Mode) {
        let Some(a) = self.arrival(mode) else {
            self.st.follow = FollowState::default();
            return;
        };
        let goal = self.routes().map_or(0, |r| r.goal);
        let mut f = self.st.follow;
        f.witness = match f.witness {
            Witness::Transit { set, entry: 0 } if self.model.h(set, x) >= 0.0 => Witness::Anchor {
                set,
                s: 0,
                steering: false,
                hop: 0,
            },
            Witness::Transit { entry: 0, .. } => Witness::None,
            Witness::Anchor { set, .. } if !(self.model.h(set, x) >= 0.0) => Witness::None,
            // After `S_j` consecutive steering steps the nominal state is in
            // the launch set, and a steering step launches from there. One
            // more means the count ran out without the entry its bound
            // assumed (a disturbance, model error): from then on the bound,
            // `N + R_k`, no longer falls with the budget, and holding the
            // witness would only run the budget out and refuse every plan.
            Witness::Anchor { set, s, .. }
                if s > a.steer.get(set).copied().unwrap_or(0)
                    || self.anchor_bound(&a, set, s).is_none_or(|b| b > f.budget) =>
            {
                Witness::None
            }
            w => w,
        };
        if self.arrived(&a, goal, x) {
            self.st.follow = FollowState::default();
            return;
        }
        if f.witness == Witness::None {
            // Anchored in the island with the least bound, with the largest
            // bound of the islands the state is in as the budget: the most
            // room for the solver's plans into any of them. The printed
            // bound of an island covers the islands it meets for this.
            let (mut least, mut most) = (NO_BOUND, 0);
            for j in 0..self.model.dims().n_sets {
                let b = a.bound.get(j).copied().unwrap_or(NO_BOUND);
                if b == NO_BOUND || !(self.model.h(j, x) >= 0.0) {
                    continue;
                }
                most = most.max(b);
                if b < least {
                    least = b;
                    f.witness = Witness::Anchor {
                        set: j,
                        s: 0,
                        steering: false,
                        hop: 0,
                    };
                }
            }
            f.budget = most;
        }
        self.st.follow = f;
    }

    /// The island the stage costs track instead of the route's next one:
    /// an anchor's own, once the follower had to steer, until the state is
    /// inside the launch set; with the point they track, when it is not
    /// the island's center: its launch point and that point's input.
    #[inline(always)]
    pub(super) fn follow_waypoint(&self, x: &[f64]) -> Option<(usize, Option<Point<'w>>)> {
        let Witness::Anchor {
            set,
            steering: true,
            ..
        } = self.st.follow.witness
        else {
            return None;
        };
        let r = self.routes()?;
        let a = r.arrival?;
        // In the goal's island the stage costs track the goal already.
        if set == r.goal {
            return None;
        }
        let eps = a.launch.get(set).copied().unwrap_or(0.0);
        (self.launch_level(&a, set, x) > eps).then(|| (set, self.launch_point(&a, set)))
    }

    /// Island `j`'s launch point and its input, when it has an approach
    /// (`H_j > 0`); `None` when the launch point is the center.
    #[inline(always)]
    fn launch_point(&self, a: &Arrival<'w>, j: usize) -> Option<Point<'w>> {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        if a.hops.get(j).copied().unwrap_or(0) == 0 {
            return None;
        }
        let start = j * (n + 1) * nx;
        Some(Point {
            state: a.states.get(start..start + nx)?,
            input: a.point_inputs.get(j * nu..(j + 1) * nu)?,
        })
    }

    /// Island `j`'s tabulated references, `H_j` rows of `(state, input,
    /// radius)`, where the tables list them (equilibria solved on a curved
    /// manifold at build time); `None` for a set whose references are the
    /// segment's points, all with the set's radius.
    #[inline(always)]
    fn refs_of(&self, a: &Arrival<'w>, j: usize) -> Option<&'w [f64]> {
        let d = self.model.dims();
        let width = d.nx + d.nu + 1;
        let (start, end) = (*a.ref_start.get(j)?, *a.ref_start.get(j + 1)?);
        let rows = end.checked_sub(start)?;
        if rows == 0 || a.hops.get(j) != Some(&rows) {
            return None;
        }
        a.refs
            .get(start.checked_mul(width)?..end.checked_mul(width)?)
    }

    /// Row `i` (`1 ≤ i ≤ H_j`) of a set's tabulated references: the
    /// reference and its radius.
    #[inline(always)]
    fn ref_row(&self, refs: &'w [f64], i: usize) -> Option<(Point<'w>, f64)> {
        let d = self.model.dims();
        let (nx, nu) = (d.nx, d.nu);
        let width = nx + nu + 1;
        let r = refs.get(i.checked_sub(1)?.checked_mul(width)?..i.checked_mul(width)?)?;
        let point = Point {
            state: r.get(..nx)?,
            input: r.get(nx..nx + nu)?,
        };
        Some((point, *r.get(nx + nu)?))
    }

    /// `V_j(x − e_j)`, the level the launch set bounds: `1 − h_j(x)` when
    /// the launch point is the center, else `P_j`'s form about `e_j`.
    #[inline(always)]
    fn launch_level(&self, a: &Arrival<'w>, j: usize, x: &[f64]) -> f64 {
        match self.launch_point(a, j) {
            None => self.level_of(j, x),
            Some(e) => self.form(j, x, e.state),
        }
    }

    /// `(x − r)ᵀ P_j (x − r)`, computed without storing `x − r`; NaN when
    /// the tables are short.
    #[inline(always)]
    fn form(&self, j: usize, x: &[f64], r: &[f64]) -> f64 {
        let set = self.model.terminal(j);
        let nx = self.model.dims().nx;
        let off = |i: usize| -> f64 {
            match (x.get(i), r.get(i)) {
                (Some(x), Some(r)) => x - r,
                _ => f64::NAN,
            }
        };
        let mut v = 0.0;
        for a in 0..nx {
            let da = off(a);
            let mut row = 0.0;
            for b in 0..nx {
                row += set.p.get(a * nx + b).copied().unwrap_or(f64::NAN) * off(b);
            }
            v += da * row;
        }
        v
    }

    /// The approach's hop for this steering step of an anchor in `C_j`
    /// after `s` steps at hop `hop`: at the anchor's first step the last
    /// reference `r_c` within its radius `ρ_c` of the state (any law about
    /// it keeps the state in `C_j`), else `hop`; then on while the state is
    /// within `ρ_i / 2` of reference `i`, the next being within `ρ_{i+1}`
    /// of any such state. `0` (the center, radius `r_j`) without an
    /// approach: `C_j`'s own law.
    #[inline(always)]
    fn hop(&self, a: &Arrival<'w>, j: usize, s: usize, hop: usize, x: &[f64]) -> usize {
        let Some(refs) = self.refs_of(a, j) else {
            return 0;
        };
        let h = a.hops.get(j).copied().unwrap_or(0);
        // `arrival` refused tables with more than `MAX_HOPS`; the loops are
        // bounded by the constant all the same.
        let h = h.min(MAX_HOPS);
        let mut i = hop.min(h);
        if s == 0 {
            i = 0;
            for c in (1..=h).rev() {
                if self.within(j, refs, c, x, 1.0) {
                    i = c;
                    break;
                }
            }
        }
        for _ in 0..h {
            if i >= h {
                break;
            }
            let near = if i == 0 {
                let rho = a.radius.get(j).copied().unwrap_or(0.0);
                self.form(j, x, self.model.terminal(j).center) <= 0.25 * rho * rho
            } else {
                self.within(j, refs, i, x, 0.25)
            };
            if !near {
                break;
            }
            i += 1;
        }
        i
    }

    /// Whether `x` is within `√share · ρ_i` of reference `i ≥ 1` of `refs`.
    #[inline(always)]
    fn within(&self, j: usize, refs: &'w [f64], i: usize, x: &[f64], share: f64) -> bool {
        match self.ref_row(refs, i) {
            Some((r, rho)) => self.form(j, x, r.state) <= share * rho * rho,
            None => false,
        }
    }

    /// The stage at which a verified plan's states (`best_x`) first enter
    /// `C_m`, and the bound that leaves from the next step on:
    /// `(entry − 1)` plus the bound of an anchor in `C_m` (`R_m` without
    /// its grace, which the budget may or may not still afford).
    #[inline(always)]
    fn transit_bound(&self, a: &Arrival<'_>, m: usize) -> Option<(usize, usize)> {
        let d = self.model.dims();
        let (nx, n) = (d.nx, d.horizon);
        // The goal's island without a leg into its ball: entering is arriving.
        let rest = match self.anchor_bound(a, m, 0) {
            Some(r) => r,
            None if m == self.routes()?.goal => 0,
            None => return None,
        };
        let entry = (1..=n).find(|&i| {
            let xi = self.ws.best_x.get(i * nx..(i + 1) * nx).unwrap_or(&[]);
            self.model.h(m, xi) >= ENTRY_MARGIN
        })?;
        Some((entry, (entry - 1).checked_add(rest)?))
    }

    /// `R` of an anchor in `C_j` after `s` law steps: `(S_j − s)⁺ + N + R_k`;
    /// in the goal's island with a leg into the goal's ball, `(S_g − s)⁺`.
    #[inline(always)]
    fn anchor_bound(&self, a: &Arrival<'_>, j: usize, s: usize) -> Option<usize> {
        if self.routes().is_some_and(|r| r.goal == j) {
            return self
                .goal_leg(a, j)
                .then(|| a.steer.get(j).map(|t| t.saturating_sub(s)))
                .flatten();
        }
        let k = *a.next.get(j)?;
        let rest = *a.bound.get(k)?;
        if rest == NO_BOUND || a.bound.get(j).copied() == Some(NO_BOUND) {
            return None;
        }
        let steer = a.steer.get(j)?.saturating_sub(s);
        steer
            .checked_add(self.model.dims().horizon)?
            .checked_add(rest)
    }

    /// Whether the solver's verified plan (ending in `C_m`, held in
    /// `best`/`best_x`) keeps the budget; updates the witness when it does.
    /// `false` only when the follower has a step of its own to take.
    #[inline(always)]
    pub(super) fn follow_accepts(&mut self, mode: Mode, m: usize) -> bool {
        let Some(a) = self.arrival(mode) else {
            return true;
        };
        let f = self.st.follow;
        let transit = self.transit_bound(&a, m);
        // Not yet bound (the state in no island with a bound, nor the
        // goal's: `follow_begin`): the follower starts in transit on this
        // plan, with the bound `C_m` prints (the largest `R` of `C_m` and
        // the islands that meet it, grace included) on top of the steps to
        // its entry: the room a start inside `C_m` has, for the solver's
        // next plans, which keep entering at stage N and may end in a
        // neighbour. Plans into no island with a bound leave it unbound.
        if f.witness == Witness::None {
            let own = a.bound.get(m).copied().unwrap_or(NO_BOUND);
            let mut most = if own == NO_BOUND { 0 } else { own };
            if let Some(r) = self.routes()
                && let Some(near) = super::select::neighbors(r, m)
            {
                for &i in near {
                    let b = a.bound.get(i).copied().unwrap_or(NO_BOUND);
                    if b != NO_BOUND {
                        most = most.max(b);
                    }
                }
            }
            if let Some((entry, _)) = transit
                && let Some(budget) = (entry - 1).checked_add(most)
            {
                self.st.follow = FollowState {
                    budget,
                    witness: Witness::Transit {
                        set: m,
                        entry: entry - 1,
                    },
                };
            }
            return true;
        }
        let next_budget = f.budget.saturating_sub(1);
        if let Some((entry, bound)) = transit
            && bound <= next_budget
        {
            self.st.follow = FollowState {
                budget: next_budget,
                witness: Witness::Transit {
                    set: m,
                    entry: entry - 1,
                },
            };
            return true;
        }
        // The next state in an island (the anchor's own, or any other with
        // a bound): a fresh anchor there, while the budget affords starting
        // its contraction over (the bound's grace). The least such bound.
        let nx = self.model.dims().nx;
        let next = self.ws.best_x.get(nx..2 * nx).unwrap_or(&[]);
        let mut fresh: Option<(usize, usize)> = None;
        for i in 0..self.model.dims().n_sets {
            if let Some(b) = self.anchor_bound(&a, i, 0)
                && b <= next_budget
                && fresh.is_none_or(|(_, best)| b < best)
                && self.model.h(i, next) >= 0.0
            {
                fresh = Some((i, b));
            }
        }
        if let Some((set, _)) = fresh {
            // Steering continues only in the island it began in.
            let steering =
                matches!(f.witness, Witness::Anchor { set: s, steering: true, .. } if s == set);
            self.st.follow = FollowState {
                budget: next_budget,
                witness: Witness::Anchor {
                    set,
                    s: 0,
                    steering,
                    hop: 0,
                },
            };
            return true;
        }
        false
    }

    /// The follower's own step (the solver's plan was refused, or there was
    /// none): the witness's construction, verified like every plan.
    /// `None` when it has none, or its plan does not verify (model error),
    /// and the ladder of `fallback` takes over.
    #[inline(always)]
    pub(super) fn follow_step(
        &mut self,
        x: &[f64],
        mode: Mode,
        u_out: &mut [f64],
    ) -> Option<Status> {
        let a = self.arrival(mode)?;
        let f = self.st.follow;
        let next_budget = f.budget.saturating_sub(1);
        let status = match f.witness {
            Witness::None => return None,
            Witness::Transit { set, entry } => {
                if !(self.st.has_plan && self.st.plan_set == set && entry >= 1) {
                    self.st.follow = FollowState::default();
                    return None;
                }
                // `warm` holds the shifted plan (`warm_start`).
                self.ws.u.copy_from_slice(self.ws.warm);
                if !self.verify(x, set, INHERITED) {
                    self.st.follow = FollowState::default();
                    return None;
                }
                self.st.since_solve += 1;
                self.st.follow.witness = Witness::Transit {
                    set,
                    entry: entry - 1,
                };
                Status::Follower {
                    set,
                    action: Follow::Shifted,
                    robust: self.st.robust,
                }
            }
            Witness::Anchor { set, s, hop, .. } => {
                let k = a.next.get(set).copied()?;
                // The goal's island has no next island: its law steers into
                // the goal's ball, and `follow_begin` stops there.
                let into_ball = self.routes().is_some_and(|r| r.goal == set);
                if k >= self.model.dims().n_sets && !into_ball {
                    self.st.follow = FollowState::default();
                    return None;
                }
                let eps = a.launch.get(set).copied().unwrap_or(0.0);
                if !into_ball
                    && self.launch_level(&a, set, x) <= eps
                    && self.launch_plan(&a, set, x)
                    && self.verify(x, k, INHERITED)
                {
                    self.st.follow.witness = Witness::Transit {
                        set: k,
                        entry: self.model.dims().horizon - 1,
                    };
                    self.st.since_solve = 0;
                    Status::Follower {
                        set: k,
                        action: Follow::Launch,
                        robust: self.st.robust,
                    }
                } else {
                    let hop = self.hop(&a, set, s, hop, x);
                    let reference = match self.refs_of(&a, set) {
                        Some(t) => self.ref_row(t, hop),
                        None => None,
                    };
                    match reference {
                        Some((r, _)) => self.reference_plan(set, r, x),
                        None => self.law_plan(set, x),
                    }
                    if !self.verify(x, set, INHERITED) {
                        self.st.follow = FollowState::default();
                        return None;
                    }
                    self.st.follow.witness = Witness::Anchor {
                        set,
                        s: s + 1,
                        steering: true,
                        hop,
                    };
                    self.st.since_solve = 0;
                    Status::Follower {
                        set,
                        action: Follow::Steer,
                        robust: self.st.robust,
                    }
                }
            }
        };
        self.st.follow.budget = next_budget;
        // The verified inputs are in `u`, their rollout in `cand_x`.
        self.ws.plan.copy_from_slice(self.ws.u);
        self.ws.plan_x.copy_from_slice(self.ws.cand_x);
        self.st.has_plan = true;
        if let Status::Follower { set, .. } = status {
            self.st.plan_set = set;
        }
        // The stored duals belong to another plan.
        self.st.has_duals = false;
        Some(self.apply(u_out, status))
    }

    /// `u` ← island `j`'s launch plan from `x`, corrected by `K_j`:
    /// `u_t = ū_t + K_j (x_t − x̄_t)`, rolled out on the model in `cand_x`.
    /// `false` when the plan's tables do not fit.
    #[inline(always)]
    fn launch_plan(&mut self, a: &Arrival<'_>, j: usize, x: &[f64]) -> bool {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let (Some(inputs), Some(states)) = (
            a.inputs.get(j * n * nu..(j + 1) * n * nu),
            a.states.get(j * (n + 1) * nx..(j + 1) * (n + 1) * nx),
        ) else {
            return false;
        };
        let set = self.model.terminal(j);
        self.ws.cand_x[..nx].copy_from_slice(&x[..nx]);
        for t in 0..n {
            let (head, tail) = self.ws.cand_x.split_at_mut((t + 1) * nx);
            let xt = &head[t * nx..];
            let ut = &mut self.ws.u[t * nu..(t + 1) * nu];
            for (i, u) in ut.iter_mut().enumerate() {
                let row = set.k.get(i * nx..(i + 1) * nx).unwrap_or(&[]);
                let plan_x = states.get(t * nx..(t + 1) * nx).unwrap_or(&[]);
                let mut v = inputs.get(t * nu + i).copied().unwrap_or(f64::NAN);
                for ((k, x), p) in row.iter().zip(xt).zip(plan_x) {
                    v += k * (x - p);
                }
                *u = v;
            }
            self.model.step(xt, ut, &mut tail[..nx]);
        }
        true
    }

    /// `u` ← the local law of `C_j` about the reference `(r, ū)`, rolled
    /// out from `x` for N steps: `u = ū + K_j (x − r)`.
    #[inline(always)]
    fn reference_plan(&mut self, j: usize, r: Point<'w>, x: &[f64]) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let set = self.model.terminal(j);
        self.ws.cand_x[..nx].copy_from_slice(&x[..nx]);
        for t in 0..n {
            let (head, tail) = self.ws.cand_x.split_at_mut((t + 1) * nx);
            let xt = &head[t * nx..];
            let ut = &mut self.ws.u[t * nu..(t + 1) * nu];
            for (q, u) in ut.iter_mut().enumerate() {
                let mut v = r.input.get(q).copied().unwrap_or(f64::NAN);
                let row = set.k.get(q * nx..(q + 1) * nx).unwrap_or(&[]);
                for ((k, x), p) in row.iter().zip(xt).zip(r.state) {
                    v += k * (x - p);
                }
                *u = v;
            }
            self.model.step(xt, ut, &mut tail[..nx]);
        }
    }

    /// `u` ← the local law of `C_j` rolled out from `x` for N steps.
    #[inline(always)]
    fn law_plan(&mut self, j: usize, x: &[f64]) {
        let d = self.model.dims();
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        self.ws.cand_x[..nx].copy_from_slice(&x[..nx]);
        for t in 0..n {
            let (head, tail) = self.ws.cand_x.split_at_mut((t + 1) * nx);
            let xt = &head[t * nx..];
            let ut = &mut self.ws.u[t * nu..(t + 1) * nu];
            self.model.local_law(j, xt, ut);
            self.model.step(xt, ut, &mut tail[..nx]);
        }
    }
}
