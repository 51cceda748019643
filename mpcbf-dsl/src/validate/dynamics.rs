//! Dynamics and discretization: the matrices with their dimensions, and the
//! discrete-time model every later stage uses.

use crate::ast::{Item, TimeKind};
use crate::diag::{Code, Diagnostic};
use crate::linalg;
use crate::problem::{Affine, Discretization, Dynamics, Method, Time};

use super::blocks::{Entries, Sections};
use super::checked::Checked;
use super::discretization::{self, Kind};
use super::values;
use super::{Ctx, Names};

pub(crate) fn check(cx: &mut Ctx<'_>, names: &Names, s: &Sections<'_>) -> Option<Checked> {
    let (n, m) = (names.states.len(), names.inputs.len());
    let (time, block) = match s.dynamics? {
        Item::Dynamics { time, block } => (*time, block),
        Item::PolyDynamics {
            keyword,
            time,
            derivatives,
            ..
        } => return super::polynomial_dynamics::check(cx, names, s, *keyword, *time, derivatives),
        _ => return None,
    };
    let scope = names.constant_scope();
    let e = Entries::new(cx, block, "dynamics", &["A", "B", "c"]);
    let a_hint = format!(
        "A is n×n with n = {n} ({}): one row per state, each with one entry per state",
        names.states.join(", ")
    );
    let b_hint = format!(
        "B is n×m with n = {n} ({}) and m = {m} ({}): one row per state, each with one entry per input",
        names.states.join(", "),
        names.inputs.join(", ")
    );
    let a = e
        .require(cx, "A", "A = [[…], […]]")
        .and_then(|v| values::matrix(cx, &scope, &v.value, n, n, "A", &a_hint));
    let b = e
        .require(cx, "B", "B = [[…], […]]")
        .and_then(|v| values::matrix(cx, &scope, &v.value, n, m, "B", &b_hint));
    let c = match e.get("c") {
        Some(v) => values::vector(cx, &scope, &v.value, n, "c", &names.states),
        None => Some(vec![0.0; n]),
    };
    let model = Affine {
        a: a?,
        b: b?,
        c: c?,
    };
    let time = match time {
        TimeKind::Continuous => Time::Continuous,
        TimeKind::Discrete => Time::Discrete,
    };

    let (discretization, discrete) = discretize(cx, names, s, time, &model)?;
    Some(Checked {
        dynamics: Dynamics { time, model },
        discretization,
        discrete,
        polynomial: None,
    })
}

fn discretize(
    cx: &mut Ctx<'_>,
    names: &Names,
    s: &Sections<'_>,
    time: Time,
    model: &Affine,
) -> Option<(Discretization, Affine)> {
    let kw = match s.dynamics {
        Some(Item::Dynamics { block, .. }) => block.keyword,
        _ => s.end,
    };
    let section = match discretization::read(cx, names, s, Kind::Matrix, time, kw) {
        Ok(section) => section,
        Err(as_is) => return as_is.map(|d| (d, model.clone())),
    };
    let (method, dt, dt_span) = (section.method, section.dt, section.dt_span);
    let discrete = match method {
        Method::None => model.clone(),
        Method::Euler => linalg::euler(model, dt?),
        Method::Zoh => match linalg::zoh(model, dt?) {
            Some(d) => d,
            None => {
                cx.error(
                    Diagnostic::new(
                        Code::Discretization,
                        "the zero-order-hold discretization overflows",
                        section.keyword,
                        "with this dt",
                    )
                    .hint("‖A‖·dt is far too large; reduce dt or check the units of A"),
                );
                return None;
            }
        },
    };
    if let (Some(dt), Some(span)) = (dt, dt_span)
        && method != Method::None
        && let Some(why) = lost_to_rounding(model, &discrete)
    {
        cx.error(
            Diagnostic::new(
                Code::BadTimeStep,
                format!("dt = {dt:e} s is so small that {why}"),
                span,
                "too small",
            )
            .hint(format!(
                "over one step the dynamics move the state by about dt·max|A| = {:.1e}, below double \
                 precision; dt is the control period in seconds, e.g. `dt = 0.01`",
                dt * model.a.amax()
            )),
        );
        return None;
    }
    if let (Some(dt), Some(span)) = (dt, dt_span)
        && method != Method::None
        && let Some(rho) = linalg::spectral_radius(&model.a)
        && dt * rho > MAX_DT_RATE
    {
        cx.error(
            Diagnostic::new(
                Code::BadTimeStep,
                format!(
                    "dt = {dt} s is too large for these dynamics: their fastest mode has |λ| = {rho:.3} 1/s, so dt·|λ| = {:.1}",
                    dt * rho
                ),
                span,
                "too large",
            )
            .hint(format!(
                "a sample must be shorter than the fastest mode's time scale, dt·max|λ(A)| ≤ {MAX_DT_RATE} \
                 (here dt ≤ {:.3} s); dt is the control period in seconds, not milliseconds",
                MAX_DT_RATE / rho
            )),
        );
        return None;
    }
    let plant = section.plant(cx, time)?;
    Some((Discretization { method, dt, plant }, discrete))
}

/// The largest `dt · max|λ(A)|` accepted. Over one sample the fastest mode
/// of the continuous dynamics then changes by at most `e^10`: beyond it an
/// unstable mode grows by more than 20,000× per step (synthesis cannot
/// stabilize what the bounded input cannot reach), and a stable one has
/// died out, so the controller samples dynamics it can no longer see.
pub const MAX_DT_RATE: f64 = 10.0;

/// Whether the discretized model lost the continuous one to rounding: a
/// state's own rate (`A_ii ≠ 0`) left no trace on the diagonal of `A_d`
/// (`1 + dt·A_ii` rounded back to exactly 1), or the inputs do nothing
/// (`B_d` is exactly zero although `B` is not).
fn lost_to_rounding(model: &Affine, discrete: &Affine) -> Option<String> {
    let n = model.a.nrows();
    if let Some(i) = (0..n).find(|&i| model.a[(i, i)] != 0.0 && discrete.a[(i, i)] == 1.0) {
        return Some(format!(
            "the discretized model loses the dynamics to rounding: A_d[{i}][{i}] is exactly 1 although A[{i}][{i}] = {}",
            model.a[(i, i)]
        ));
    }
    if discrete.b.iter().all(|v| *v == 0.0) && model.b.iter().any(|v| *v != 0.0) {
        return Some("the inputs have no effect: B_d is zero to double precision".to_string());
    }
    None
}
