//! Automatic fixed points: `auto = spacing(s)` or `auto = count(n)` in
//! `fixed_points` places points on a grid over the equilibrium manifold
//! `{x̄ : x̄ = A_d x̄ + B_d ū + c_d for some ū}` inside the safe set
//! (docs/routing.md).
//!
//! For polynomial dynamics the manifold is curved: `auto_poly` picks its
//! free states at a base equilibrium and solves each grid point by Newton.
//! For matrix dynamics it is affine. Its state directions are
//! parametrized by `r` of the states (the *free* states, chosen by pivoting
//! in state order, so `px, py` for a point mass), each bounded by the safe
//! set's constraints on it alone: a one-variable linear constraint
//! (`-wall <= px <= wall`) or an axis-aligned ellipsoid (`px^2 + py^2 <= 4`)
//! (`bounds::placement_box`).
//! The grid is centered in each range, with at least half a spacing from
//! its ends; every grid point is completed to a state on the manifold, and
//! kept when it lies strictly inside the safe set, has an admissible
//! equilibrium input and is not within half a spacing of a named point.
//! The order (row-major over the free states) and the names (`auto_i_j`,
//! the grid indices) are deterministic.

use nalgebra::{DMatrix, DVector};

use crate::ast::{Assign, ExprKind, ValueKind};
use crate::bounds::placement_box;
use crate::diag::{Code, Diagnostic};
use crate::expr::Scope;
use crate::problem::{FixedPoint, SafeConstraint};

use super::checked::Checked;
use super::equilibria::{boundary_tolerance, equilibrium, margin, pivots};
use super::sets::Bounds;
use super::{Ctx, Names};

/// The most grid points an `auto` entry may place before filtering: each
/// kept one costs a synthesis at build time.
pub const MAX_AUTO_POINTS: usize = 1000;

/// The most free states (dimensions of the grid).
pub const MAX_AUTO_DIMENSIONS: usize = 3;

/// How the grid's spacing is given.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Form {
    /// `spacing(s)`.
    Spacing(f64),
    /// `count(n)`: about `n` grid points before filtering.
    Count(f64),
}

/// The points of an `auto` entry, after the named points `named`. It reads
/// every checked section a fixed point depends on, hence the arguments.
#[allow(clippy::too_many_arguments)]
pub(crate) fn auto_points(
    cx: &mut Ctx<'_>,
    names: &Names,
    e: &Assign,
    scope: &Scope,
    d: &Checked,
    safe: &[SafeConstraint],
    bounds: &Bounds,
    named: &[FixedPoint],
) -> Option<Vec<FixedPoint>> {
    let planned = form(scope, e).and_then(|form| {
        let grid = grid(names, e, d, bounds, named)?;
        let (axes, spacing) = axes(names, e, &grid, safe, form)?;
        Ok((grid, axes, spacing))
    });
    match planned {
        Ok((grid, axes, spacing)) => Some(place(
            cx, names, e, d, safe, bounds, named, &grid, &axes, spacing,
        )),
        Err(diag) => {
            cx.error(diag);
            None
        }
    }
}

/// A located E0606 at the entry's value.
fn auto_error(e: &Assign, msg: String, label: &str, hint: &str) -> Diagnostic {
    Diagnostic::new(Code::AutoPoints, msg, e.value.span, label.to_string()).hint(hint.to_string())
}

/// The equilibrium manifold the grid lies on.
fn grid<'d>(
    names: &Names,
    e: &Assign,
    d: &'d Checked,
    bounds: &Bounds,
    named: &[FixedPoint],
) -> Result<Grid<'d>, Diagnostic> {
    let fail = |msg: String, label: &str, hint: &str| auto_error(e, msg, label, hint);
    let unsolvable = || {
        fail(
            "the equilibrium manifold could not be computed".into(),
            "numerically singular",
            "name the fixed points instead",
        )
    };
    // Matrix dynamics: an affine manifold. Polynomial dynamics: a curved one,
    // solved point by point from a base equilibrium (`auto_poly`).
    Ok(match &d.polynomial {
        None => match Manifold::of(d, names.states.len()) {
            Some(m) => Grid::Affine(m),
            None => {
                return Err(unsolvable());
            }
        },
        Some(poly) => {
            let base = match named.first() {
                Some(p) => Some((p.state.clone(), p.input.clone())),
                None => {
                    let zero = vec![0.0; names.states.len()];
                    let span = e.value.span;
                    equilibrium(
                        d,
                        bounds,
                        names,
                        &zero,
                        span,
                        "the origin",
                        Code::AutoPoints,
                    )
                    .ok()
                    .map(|(u, _, _)| (zero, u))
                }
            };
            let Some((x0, u0)) = base else {
                return Err(fail(
                    "`auto` fixed points of polynomial dynamics need an equilibrium to start from"
                        .into(),
                    "no named fixed point, and the origin is not an equilibrium",
                    "name one fixed point; the grid is solved outward from the first named one",
                ));
            };
            let Some(free) = super::auto_poly::free_states(&poly.discrete, &x0, &u0) else {
                return Err(unsolvable());
            };
            Grid::Curved {
                map: &poly.discrete,
                free,
                x0,
                u0,
            }
        }
    })
}

/// The grid's axes over the free states, from the safe set's bounds on
/// them, and its spacing.
fn axes(
    names: &Names,
    e: &Assign,
    grid: &Grid<'_>,
    safe: &[SafeConstraint],
    form: Form,
) -> Result<(Vec<Vec<f64>>, f64), Diagnostic> {
    let fail = |msg: String, label: &str, hint: &str| auto_error(e, msg, label, hint);
    let free = grid.free();
    let r = free.len();
    if r == 0 {
        return Err(fail(
            "the model has a single equilibrium state, so there is nothing to place".into(),
            "no free states",
            "name the one fixed point instead",
        ));
    }
    if r > MAX_AUTO_DIMENSIONS {
        return Err(fail(
            format!(
                "the equilibrium manifold has {r} dimensions; `auto` grids at most {MAX_AUTO_DIMENSIONS}"
            ),
            "too many free states",
            "name the fixed points instead",
        ));
    }
    let bounds = placement_box(safe, names.states.len());
    let mut ranges = Vec::new();
    for &i in free {
        match bounds.get(i) {
            Some(&(lo, hi)) if lo.is_finite() && hi.is_finite() && lo < hi => ranges.push((lo, hi)),
            _ => {
                let x = &names.states[i];
                return Err(fail(
                    format!("`auto` fixed points need bounds on `{x}` in the safe set"),
                    &format!(
                        "`{x}` is free on the equilibrium manifold, and no constraint bounds it alone"
                    ),
                    &format!(
                        "the grid's range of `{x}` comes from a range such as `-2 <= {x} <= 2` or \
                         a disc, ball or axis-aligned ellipse containing the state \
                         (`{x}^2 + ... <= 4`); a halfspace over several states or an ellipse with \
                         cross terms does not count. Add one to `safe_set`, or name the fixed points"
                    ),
                ));
            }
        }
    }
    let spacing = match form {
        Form::Spacing(s) => s,
        Form::Count(c) => {
            let volume: f64 = ranges.iter().map(|(lo, hi)| hi - lo).product();
            libm::pow(volume / c, 1.0 / r as f64)
        }
    };
    // A curved manifold's grid passes through its base equilibrium, from
    // which it is solved: the base's neighbours are then a spacing away on
    // it, not up to one and a half where a named point would have pushed a
    // centered grid's point out.
    let axes: Vec<Vec<f64>> = ranges
        .iter()
        .zip(free)
        .map(|(&(lo, hi), &i)| match grid {
            Grid::Curved { x0, .. } => anchored(lo, hi, spacing, x0[i]),
            Grid::Affine(_) => axis(lo, hi, spacing),
        })
        .collect();
    let total: usize = axes.iter().map(Vec::len).product();
    if total > MAX_AUTO_POINTS {
        return Err(fail(
            format!("`auto` would place {total} grid points; at most {MAX_AUTO_POINTS}"),
            "spacing too small",
            "each point costs a synthesis at build time; use a larger spacing or a smaller count",
        ));
    }
    Ok((axes, spacing))
}

/// The grid's points that are fixed points: off the named ones, strictly
/// safe, with an admissible equilibrium input. Points of a curved manifold
/// that Newton cannot solve are recorded as skipped, with why.
#[allow(clippy::too_many_arguments)]
fn place(
    cx: &mut Ctx<'_>,
    names: &Names,
    e: &Assign,
    d: &Checked,
    safe: &[SafeConstraint],
    bounds: &Bounds,
    named: &[FixedPoint],
    grid: &Grid<'_>,
    axes: &[Vec<f64>],
    spacing: f64,
) -> Vec<FixedPoint> {
    let free = grid.free();
    let r = free.len();
    let total: usize = axes.iter().map(Vec::len).product();
    let mut out = Vec::new();
    // Polynomial dynamics: each grid point's equilibrium, for continuation.
    let mut solved: Vec<Option<(Vec<f64>, Vec<f64>)>> = vec![None; total];
    for flat in 0..total {
        // Row-major over the free states: the last one varies fastest.
        let mut idx = vec![0; r];
        let mut rest = flat;
        for (k, a) in axes.iter().enumerate().rev() {
            idx[k] = rest % a.len();
            rest /= a.len();
        }
        let theta: Vec<f64> = idx.iter().zip(axes).map(|(&i, a)| a[i]).collect();
        let name = format!(
            "auto_{}",
            idx.iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join("_")
        );
        let x = match grid {
            Grid::Affine(manifold) => manifold.point(&theta),
            Grid::Curved { map, free, x0, u0 } => {
                // Start from the nearest solved neighbour: one step back
                // along the last axis, else along an earlier one, else the
                // base equilibrium.
                let mut stride = 1;
                let mut start = None;
                for k in (0..r).rev() {
                    if start.is_none() && idx[k] > 0 {
                        start = solved[flat - stride].as_ref();
                    }
                    stride *= axes[k].len();
                }
                let (xs, us) = start.map_or((x0, u0), |(x, u)| (x, u));
                match super::auto_poly::solve(map, free, &theta, xs, us) {
                    Ok(p) => {
                        solved[flat] = Some(p.clone());
                        p.0
                    }
                    Err(why) => {
                        cx.skipped.push((name, why.describe().to_string()));
                        continue;
                    }
                }
            }
        };
        let near_named = named.iter().any(|p| {
            free.iter()
                .zip(&theta)
                .all(|(&i, t)| (p.state[i] - t).abs() < 0.5 * spacing)
        });
        if near_named {
            continue;
        }
        let (m, worst) = margin(safe, &x);
        if let Some(c) = safe.get(worst)
            && m <= boundary_tolerance(&c.g, &x)
        {
            continue;
        }
        // A point whose equilibrium input is not admissible is off the
        // usable manifold, not an error: it is left out.
        let Ok((input, residual, active_bounds)) =
            equilibrium(d, bounds, names, &x, e.value.span, &name, Code::AutoPoints)
        else {
            if matches!(grid, Grid::Curved { .. }) {
                cx.skipped
                    .push((name, "no admissible equilibrium input".to_string()));
            }
            continue;
        };
        out.push(FixedPoint {
            name,
            state: x,
            input,
            residual,
            active_bounds,
            safe_margin: m,
            auto: true,
        });
    }
    out
}

/// The grid form of the entry's value.
fn form(scope: &Scope, e: &Assign) -> Result<Form, Diagnostic> {
    let bad = |label: &str| {
        Diagnostic::new(
            Code::AutoPoints,
            "`auto` takes `spacing(s)` or `count(n)`",
            e.value.span,
            label.to_string(),
        )
        .hint("e.g. `auto = spacing(0.6)` for a grid 0.6 apart, or `auto = count(30)` for about 30 grid points")
    };
    let ValueKind::Expr(expr) = &e.value.kind else {
        return Err(bad("not a call"));
    };
    let ExprKind::Call(f, args) = &expr.kind else {
        return Err(bad("not a call"));
    };
    let [arg] = args.as_slice() else {
        return Err(bad("takes one argument"));
    };
    let v = scope.number(arg)?;
    match f.name.as_str() {
        "spacing" if v.is_finite() && v > 0.0 => Ok(Form::Spacing(v)),
        "count" if v.is_finite() && v >= 1.0 && v.fract() == 0.0 => Ok(Form::Count(v)),
        "spacing" => Err(bad("the spacing must be positive")),
        "count" => Err(bad("the count must be a whole number of at least 1")),
        _ => Err(bad("unknown form")),
    }
}

/// Grid values in `[lo, hi]` `spacing` apart, centered, at least half a
/// spacing from both ends (one, the middle, when the range is shorter).
fn axis(lo: f64, hi: f64, spacing: f64) -> Vec<f64> {
    let len = hi - lo;
    let k = ((len / spacing).floor() as usize).max(1);
    let first = lo + 0.5 * (len - (k - 1) as f64 * spacing);
    (0..k).map(|i| first + i as f64 * spacing).collect()
}

/// The points `a + k·spacing` at least half a spacing inside `(lo, hi)`,
/// `k` whole; [`axis`] when there are none.
fn anchored(lo: f64, hi: f64, spacing: f64, a: f64) -> Vec<f64> {
    let first = ((lo + 0.5 * spacing - a) / spacing).ceil();
    let last = ((hi - 0.5 * spacing - a) / spacing).floor();
    // NaN-safe: anything but a sane count falls back.
    let sane = first <= last && last - first < 1e6;
    if !sane {
        return axis(lo, hi, spacing);
    }
    (first as i64..=last as i64)
        .map(|k| a + k as f64 * spacing)
        .collect()
}

/// Where the grid's points come from.
enum Grid<'a> {
    /// Matrix dynamics: each point completed on the affine manifold.
    Affine(Manifold),
    /// Polynomial dynamics: each point solved by Newton from a base
    /// equilibrium `(x0, u0)` or a solved neighbour (`auto_poly`).
    Curved {
        map: &'a crate::problem::ControlAffine,
        free: Vec<usize>,
        x0: Vec<f64>,
        u0: Vec<f64>,
    },
}

impl Grid<'_> {
    /// The free states, in increasing order.
    fn free(&self) -> &[usize] {
        match self {
            Grid::Affine(m) => &m.free,
            Grid::Curved { free, .. } => free,
        }
    }
}

/// The affine equilibrium manifold's state part, `x = x_p + N α`.
struct Manifold {
    /// A particular equilibrium state.
    x_p: DVector<f64>,
    /// The state part of a basis of `ker [A_d − I, B_d]`.
    basis: DMatrix<f64>,
    /// The free states, in increasing order.
    free: Vec<usize>,
}

impl Manifold {
    fn of(d: &Checked, n: usize) -> Option<Manifold> {
        let a = &d.discrete.a;
        let b = &d.discrete.b;
        let m = b.ncols();
        let mut big = DMatrix::zeros(n, n + m);
        big.view_mut((0, 0), (n, n))
            .copy_from(&(a - DMatrix::identity(n, n)));
        big.view_mut((0, n), (n, m)).copy_from(b);
        let rhs = -DVector::from_column_slice(&d.discrete.c);
        let svd = big.clone().try_svd(true, true, f64::EPSILON, 10_000)?;
        let scale = svd.singular_values.max().max(f64::MIN_POSITIVE);
        let tol = scale * 1e-10;
        let z = svd.solve(&rhs, tol).ok()?;
        // The kernel from the normal matrix's eigenvectors with (near) zero
        // eigenvalues.
        let gram = big.transpose() * &big;
        let eig = nalgebra::SymmetricEigen::try_new(gram, f64::EPSILON, 10_000)?;
        let kernel: Vec<usize> = (0..n + m)
            .filter(|&k| eig.eigenvalues[k].abs() <= tol * scale)
            .collect();
        let mut basis = DMatrix::zeros(n, kernel.len());
        for (col, &k) in kernel.iter().enumerate() {
            for i in 0..n {
                basis[(i, col)] = eig.eigenvectors[(i, k)];
            }
        }
        let free = pivots(&basis);
        Some(Manifold {
            x_p: z.rows(0, n).into_owned(),
            basis,
            free,
        })
    }

    /// The state on the manifold whose free states are `theta`, with the
    /// free states exactly `theta` and entries at rounding level set to 0.
    fn point(&self, theta: &[f64]) -> Vec<f64> {
        let r = self.free.len();
        let mut sub = DMatrix::zeros(r, self.basis.ncols());
        let mut rhs = DVector::zeros(r);
        for (row, &i) in self.free.iter().enumerate() {
            sub.row_mut(row).copy_from(&self.basis.row(i));
            rhs[row] = theta[row] - self.x_p[i];
        }
        // Capped: nalgebra's uncapped `svd` may never end on extreme input.
        let alpha = sub
            .try_svd(true, true, f64::EPSILON, 10_000)
            .and_then(|svd| svd.solve(&rhs, 1e-12).ok())
            .unwrap_or_else(|| DVector::zeros(self.basis.ncols()));
        let x = &self.x_p + &self.basis * alpha;
        let scale = theta.iter().fold(1.0f64, |a, t| a.max(t.abs()));
        let mut out: Vec<f64> = x
            .iter()
            .map(|v| if v.abs() <= 1e-12 * scale { 0.0 } else { *v })
            .collect();
        for (row, &i) in self.free.iter().enumerate() {
            out[i] = theta[row];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_are_centered_and_keep_half_a_spacing_from_the_ends() {
        let a = axis(-2.0, 2.0, 0.8);
        assert_eq!(a.len(), 5);
        // Sums of a few binary-inexact decimals: 1e-12 absolute.
        for (v, want) in a.iter().zip([-1.6, -0.8, 0.0, 0.8, 1.6]) {
            assert!((v - want).abs() <= 1e-12, "{a:?}");
        }
        let b = axis(0.0, 1.0, 0.3);
        assert_eq!(b.len(), 3);
        assert!(
            (b[0] - 0.2).abs() <= 1e-12 && (b[2] - 0.8).abs() <= 1e-12,
            "{b:?}"
        );
        assert_eq!(axis(0.0, 1.0, 5.0), vec![0.5]);
    }
}
