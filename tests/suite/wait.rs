//! Waiting on conditions, not on the clock: a test polls until what it needs holds, within a
//! deadline far above what any machine needs, and timing bounds carry a stated margin.

use std::time::{Duration, Instant};

/// The longest a test waits for a condition that should hold within a second or two: far
/// above what a loaded 2-core machine needs, only there so that a broken run fails instead of
/// hanging the suite.
pub const PATIENCE: Duration = Duration::from_secs(120);

/// What a loaded 2-core machine (both cores busy with other work) may add to a deadline the
/// orchestrator keeps: its own 5 ms supervision slice, and the time the kernel takes to run it
/// and the process it watches. With it, `tests/under-load` passed five runs in a row
/// (docs/fresh-machine.md).
pub const LOADED_MARGIN: Duration = Duration::from_secs(2);

/// How often a condition is checked.
const POLL: Duration = Duration::from_millis(20);

/// Polls `check` until it gives a value, and returns it; fails naming `what` after
/// [`PATIENCE`].
pub fn until<T>(what: &str, mut check: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(value) = check() {
            return value;
        }
        assert!(
            start.elapsed() < PATIENCE,
            "{what}: not within {PATIENCE:?}"
        );
        std::thread::sleep(POLL);
    }
}

/// [`until`] for a condition without a value.
pub fn until_true(what: &str, mut check: impl FnMut() -> bool) {
    until(what, || check().then_some(()))
}

/// Asserts that `seconds`, the time something took that a deadline of `deadline` decides,
/// lies between `deadline - early` and `deadline` plus [`LOADED_MARGIN`].
pub fn assert_near_deadline(what: &str, seconds: f64, deadline: Duration, early: Duration) {
    let low = deadline.saturating_sub(early).as_secs_f64();
    let high = (deadline + LOADED_MARGIN).as_secs_f64();
    eprintln!("{what}: {seconds} s, with a deadline of {deadline:?}");
    assert!(
        (low..=high).contains(&seconds),
        "{what}: {seconds} s, outside {low}..={high} s (the deadline {deadline:?} less {early:?}, \
         up to the deadline and a loaded machine's margin)"
    );
}
