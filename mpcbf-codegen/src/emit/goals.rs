//! The goals a controller may be sent to at run time (`mpc.goals`,
//! docs/routing.md, "Goals at run time"): one `Goal` constant per goal
//! fixed point, their names, and per further goal a module of its routes
//! and arrival tables beside the spec's goal's. Nothing for a spec with
//! one goal, whose generated code stays as it was.

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use super::array;
use super::consts::{arrival_items, indices};
use crate::lower::Lowered;
use crate::route::graph::Graph;

/// The goals' constants and the `Model::goals` and `Model::goal` methods.
pub(super) fn goal_items(l: &Lowered, g: &Graph, rt: &TokenStream) -> (TokenStream, TokenStream) {
    if g.goals.is_empty() {
        return (TokenStream::new(), TokenStream::new());
    }
    let us = Literal::usize_unsuffixed;
    let count = us(g.goal_count());
    let names: Vec<String> = (0..g.goal_count())
        .map(|i| match i {
            0 => l.fixed_point(g.goal).to_string(),
            i => g.goals[i - 1].0.clone(),
        })
        .collect();
    let handles = names.iter().enumerate().map(|(i, name)| {
        let id = format_ident!("{}", handle_name(name));
        let doc = match i {
            0 => format!(" Goal `{name}`, the spec's `goal`: the one the controller starts with."),
            _ => format!(" Goal `{name}`: `Controller::set_goal({})` sends the controller there.", id),
        };
        let i = us(i);
        quote! {
            #[doc = #doc]
            pub const #id: #rt::Goal = #rt::Goal(#i);
        }
    });
    let modules = g.goals.iter().enumerate().map(|(i, (name, graph))| module(l, graph, rt, i + 1, name));
    let arms = g.goals.iter().enumerate().map(|(i, (_, graph))| {
        let m = format_ident!("goal_{}", i + 1);
        let path = quote!(#m::);
        let (_, arrival) = arrival_items(l, graph, rt, &path);
        let i = us(i + 1);
        quote! {
            #i => Some(#rt::GoalData {
                state: &#m::GOAL_STATE,
                input: &#m::GOAL_STATE_INPUT,
                routes: Some(#rt::Routes {
                    goal: #m::GOAL_ISLAND,
                    next: &#m::ROUTE_NEXT,
                    neighbors: &ISLAND_NEIGHBORS,
                    neighbor_start: &NEIGHBOR_START,
                    arrival: #arrival,
                }),
            }),
        }
    });
    let consts = quote! {
        #(#handles)*
        /// The goals' fixed points, by handle (`Goal(i)` is `GOAL_NAMES[i]`).
        pub const GOAL_NAMES: [&str; #count] = [#(#names),*];
        #(#modules)*
    };
    let methods = quote! {
        /// The goals the controller may be sent to ([`GOAL_NAMES`]).
        fn goals(&self) -> usize {
            #count
        }
        /// Goal `g`'s target and routes: the spec's goal, or a further
        /// goal's module.
        fn goal(&self, g: usize) -> Option<#rt::GoalData<'_>> {
            match g {
                0 => Some(#rt::GoalData { state: &GOAL, input: &GOAL_INPUT, routes: self.routes() }),
                #(#arms)*
                _ => None,
            }
        }
    };
    (consts, methods)
}

/// Goal `i`'s module: its state, the routes toward its island and the
/// route follower's tables for them.
fn module(l: &Lowered, g: &Graph, rt: &TokenStream, i: usize, name: &str) -> TokenStream {
    let us = Literal::usize_unsuffixed;
    let m = format_ident!("goal_{i}");
    let set = &l.sets[g.goal];
    let (n, nu) = (us(set.center.len()), us(set.input.len()));
    let (state, input) = (array(&set.center), array(&set.input));
    let next = indices(&g.next, mpcbf_runtime::NO_ROUTE, &quote!(#rt::NO_ROUTE));
    let n_sets = us(g.next.len());
    let island = us(g.goal);
    let (arrival_consts, _) = arrival_items(l, g, rt, &TokenStream::new());
    let doc = format!(" The routes and arrival bounds toward goal `{name}` (`Goal({i})`).");
    let doc_island = format!(" The goal's island: set {} (`{}`).", g.goal, l.fixed_point(g.goal));
    let routes: Vec<String> = (0..g.next.len())
        .filter(|&j| j != g.goal)
        .map(|j| match g.next[j] {
            mpcbf_runtime::NO_ROUTE => format!(" - `{}`: no route", l.fixed_point(j)),
            _ => {
                let r: Vec<&str> = g.route(j).into_iter().map(|k| l.fixed_point(k)).collect();
                format!(" - `{}`", r.join(" → "))
            }
        })
        .collect();
    quote! {
        #[doc = #doc]
        pub mod #m {
            /// The goal state: its island's center.
            pub const GOAL_STATE: [f64; #n] = #state;
            /// Its equilibrium input.
            pub const GOAL_STATE_INPUT: [f64; #nu] = #input;
            #[doc = #doc_island]
            pub const GOAL_ISLAND: usize = #island;
            /// Per set, the next island on its cheapest route to this goal's
            /// island (`NO_ROUTE`: none).
            ///
            /// Routes:
            #(#[doc = #routes])*
            pub const ROUTE_NEXT: [usize; #n_sets] = [#(#next),*];
            #arrival_consts
        }
    }
}

/// The handle constant's name of goal fixed point `name`: `GOAL_` and the
/// name in capitals, with `_POINT` after a name whose constant the module
/// already has (`GOAL_ISLAND`, `GOAL_INPUT`, `GOAL_NAMES`, `GOAL_STATE`).
pub fn handle_name(name: &str) -> String {
    let up = name.to_ascii_uppercase();
    match up.as_str() {
        "ISLAND" | "INPUT" | "NAMES" | "STATE" => format!("GOAL_{up}_POINT"),
        _ => format!("GOAL_{up}"),
    }
}
