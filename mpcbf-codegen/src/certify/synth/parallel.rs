//! Independent syntheses on every core, in a deterministic order.
//!
//! Each fixed point's set is synthesized on its own (the programs share
//! nothing), so they run on scoped threads that take the next point from a
//! shared counter, and the results come back in point order: the same
//! certificate whatever the number of threads or the order they finish in.
//! std's scoped threads rather than rayon keep the compiler's dependency
//! tree, which firmware build scripts carry, free of a thread pool
//! (tests/dependencies.rs).

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The environment variable that sets the number of threads (default: the
/// machine's available parallelism; 1 runs everything on the caller's).
pub const THREADS_VAR: &str = "MPCBF_SYNTH_THREADS";

/// The threads synthesis uses when asked for `requested` (0: the
/// environment's [`THREADS_VAR`], else every core).
pub fn threads(requested: usize) -> usize {
    if requested > 0 {
        return requested;
    }
    std::env::var(THREADS_VAR)
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&t| t > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// `[f(0), …, f(n − 1)]`, computed on up to [`threads`]`(requested)` threads.
pub fn map<T: Send>(requested: usize, n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let workers = threads(requested).min(n);
    if workers <= 1 {
        return (0..n).map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<(usize, T)>> = Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let j = next.fetch_add(1, Ordering::Relaxed);
                    if j >= n {
                        break;
                    }
                    let out = f(j);
                    // A poisoned lock means another worker panicked; the
                    // scope re-raises that panic when it joins.
                    if let Ok(mut d) = done.lock() {
                        d.push((j, out));
                    }
                }
            });
        }
    });
    let mut out = done.into_inner().unwrap_or_else(|e| e.into_inner());
    out.sort_by_key(|(j, _)| *j);
    out.into_iter().map(|(_, t)| t).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn results_come_back_in_order() {
        let v = super::map(4, 100, |j| {
            // Uneven work, so threads finish out of order.
            std::thread::sleep(std::time::Duration::from_micros(
                ((j * 37) % 11) as u64 * 50,
            ));
            j * j
        });
        assert_eq!(v, (0..100).map(|j| j * j).collect::<Vec<_>>());
    }
}
