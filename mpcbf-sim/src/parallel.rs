//! Independent closed loops on every core. Each run owns its controller,
//! its workspace and its generator (seeded from the options, not from the
//! order of the runs), so runs share nothing; results are collected in the
//! order of the inputs, so the output is the same as on one thread, apart
//! from the measured times.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

/// What a long job reports after each finished item: (done, total), from
/// whichever thread finished it.
pub type Progress<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// `f` over `items` on rayon's pool, results in the order of `items`.
pub fn map<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
    progress: Progress<'_>,
) -> Vec<R> {
    let done = AtomicUsize::new(0);
    let total = items.len();
    items
        .par_iter()
        .map(|item| {
            let r = f(item);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            r
        })
        .collect()
}
