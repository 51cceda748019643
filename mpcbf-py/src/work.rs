//! Long jobs (synthesis, Monte Carlo, the region of attraction, compare)
//! off the interpreter's lock, with progress and Ctrl-C.
//!
//! The job runs on a thread of its own while the calling thread waits
//! without the GIL, so other Python threads run meanwhile. Every 50 ms the
//! waiting thread takes the GIL back for a moment: it checks for signals
//! (Ctrl-C raises `KeyboardInterrupt` at once) and, when the job's
//! `(done, total)` moved, calls the progress callback, always from the
//! calling thread, so a callback never runs concurrently with Python code
//! of its own thread. After an interrupt the job's threads finish the item
//! they are on in the background and their result is dropped: the
//! compiler's passes have no cancellation points, and stopping a thread
//! from outside is not sound.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use pyo3::prelude::*;

/// `(done, total)` of a job, written by its threads.
#[derive(Debug, Default)]
pub struct Progress {
    done: AtomicUsize,
    total: AtomicUsize,
}

impl Progress {
    /// Records that `done` of `total` items are finished.
    pub fn update(&self, done: usize, total: usize) {
        self.total.store(total, Ordering::Relaxed);
        self.done.fetch_max(done, Ordering::Relaxed);
    }

    fn read(&self) -> (usize, usize) {
        (
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        )
    }
}

/// How often the waiting thread checks for signals and progress.
const POLL: Duration = Duration::from_millis(50);

/// Runs `job` on its own thread without the GIL; `progress`, when given,
/// is called as `progress(done, total)` whenever the job advanced, and
/// once more at the end.
pub fn run<T: Send + 'static>(
    py: Python<'_>,
    progress: Option<&Bound<'_, PyAny>>,
    job: impl FnOnce(Arc<Progress>) -> T + Send + 'static,
) -> PyResult<T> {
    let state = Arc::new(Progress::default());
    let (tx, mut rx) = mpsc::channel();
    let shared = Arc::clone(&state);
    std::thread::Builder::new()
        .name("mpcbf-job".into())
        .spawn(move || {
            let out = job(shared);
            // The receiver is gone after an interrupt; the result is dropped.
            let _ = tx.send(out);
        })
        .map_err(|e| crate::errors::internal(format!("cannot start a thread: {e}")))?;
    let callback = progress.map(|p| p.clone().unbind());
    let mut shown = (usize::MAX, usize::MAX);
    loop {
        // The receiver moves into the wait and back: it is `Send`, not
        // `Sync`, and the wait runs without the GIL.
        let (got, back) = py.detach(move || (rx.recv_timeout(POLL), rx));
        rx = back;
        let now = state.read();
        if let Some(cb) = &callback
            && now != shown
            && now.1 > 0
        {
            shown = now;
            cb.call1(py, now)?;
        }
        match got {
            Ok(out) => return Ok(out),
            Err(mpsc::RecvTimeoutError::Timeout) => py.check_signals()?,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(crate::errors::internal(
                    "the job's thread panicked; this is a bug in mpcbf, please report it",
                ));
            }
        }
    }
}
