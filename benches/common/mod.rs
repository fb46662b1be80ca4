//! What the benches share: the best of several timed runs (this machine is noisy, so each
//! figure is the fastest of its runs).

use std::time::Instant;

/// The shortest of `runs` timed calls of `f`, in s, and the last call's value.
pub fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..runs {
        let started = Instant::now();
        let value = f();
        best = best.min(started.elapsed().as_secs_f64());
        out = Some(value);
    }
    (best, out.expect("at least one run"))
}
