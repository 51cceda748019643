//! The region simulations sample and plots show: a box around the safe
//! set's interesting part, a grid of starts for the region-of-attraction
//! map, and random safe starts for Monte Carlo runs.

use mpcbf_dsl::Problem;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mpcbf_codegen::{Certificate, Verified};

/// Per-state intervals `[lo, hi]`.
pub type Bounds = Vec<(f64, f64)>;

/// A box holding the invariant sets (their bounding boxes), the fixed
/// points, the scenario starts, and the safe set's extent along each axis
/// through the goal (found by scanning, since safe sets are arbitrary
/// polynomials), padded by 5 %.
pub fn bounds(problem: &Problem, cert: &Verified<Certificate>) -> Bounds {
    let n = problem.n();
    let mut b: Bounds = vec![(f64::INFINITY, f64::NEG_INFINITY); n];
    let cover = |b: &mut Bounds, i: usize, v: f64| {
        b[i].0 = b[i].0.min(v);
        b[i].1 = b[i].1.max(v);
    };
    for set in &cert.get().sets {
        for i in 0..n {
            let r = set.x[(i, i)].max(0.0).sqrt();
            cover(&mut b, i, set.center[i] - r);
            cover(&mut b, i, set.center[i] + r);
        }
    }
    for p in problem
        .fixed_points
        .iter()
        .map(|f| &f.state)
        .chain(problem.scenarios.iter().map(|s| &s.x0))
    {
        for (i, v) in p.iter().enumerate().take(n) {
            cover(&mut b, i, *v);
        }
    }
    // The farthest safe point along each axis through the goal, within ten
    // times the box found so far.
    let goal = &problem.mpc.goal;
    let reach = 10.0 * (1.0 + b.iter().map(|(l, h)| (h - l).abs()).fold(0.0f64, f64::max));
    let samples = 4000;
    for i in 0..n {
        let mut x = goal.clone();
        for s in 0..=samples {
            let t = -reach + 2.0 * reach * s as f64 / samples as f64;
            x[i] = goal[i] + t;
            if problem.safe_margin(&x) >= 0.0 {
                cover(&mut b, i, x[i]);
            }
        }
    }
    b.into_iter()
        .map(|(l, h)| {
            let pad = 0.05 * (h - l).max(0.2);
            (l - pad, h + pad)
        })
        .collect()
}

/// The generator every random draw of the lab uses: ChaCha8 seeded from
/// `seed`. Its output is specified by the algorithm and promised stable by
/// `rand_chacha` across versions and platforms, so a run is reproducible
/// from its seed anywhere (`rand`'s `StdRng` makes no such promise).
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// `count` starts drawn uniformly from the box and kept only if they are
/// safe with a margin (rejection sampling); gives up after 1000 draws per
/// start.
pub fn random_safe_starts(problem: &Problem, b: &Bounds, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = rng(seed);
    let mut out = Vec::with_capacity(count);
    let mut draws = 0usize;
    while out.len() < count && draws < 1000 * count.max(1) {
        draws += 1;
        let x: Vec<f64> = b
            .iter()
            .map(|(l, h)| l + (h - l) * rng.random::<f64>())
            .collect();
        if problem.safe_margin(&x) > 1e-9 {
            out.push(x);
        }
    }
    out
}

/// A `g × g` grid over the first two states (the others at the goal); each
/// point with whether it is safe.
pub fn grid(problem: &Problem, b: &Bounds, g: usize) -> Vec<(Vec<f64>, bool)> {
    let mut out = Vec::with_capacity(g * g);
    let at = |(l, h): (f64, f64), i: usize| {
        if g <= 1 {
            0.5 * (l + h)
        } else {
            l + (h - l) * i as f64 / (g - 1) as f64
        }
    };
    for iy in 0..g {
        for ix in 0..g {
            let mut x = problem.mpc.goal.clone();
            x[0] = at(b[0], ix);
            if x.len() > 1 {
                x[1] = at(b[1], iy);
            }
            let safe = problem.safe_margin(&x) > 1e-9;
            out.push((x, safe));
        }
    }
    out
}
