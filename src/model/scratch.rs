//! Reusable f32 buffers for the fused recurrences. A training step allocates the same
//! large buffers every time (the forward trace, every step's gate gradients, the projected
//! input of each chunk: megabytes each); taking them from here skips the allocator and the
//! zero-filling that `vec![0.0; n]` does for buffers that are written in full before they
//! are read.

use std::sync::Mutex;

/// How many buffers a pool keeps; more are freed.
const MAX_KEPT: usize = 64;

/// Buffers kept for reuse, at most [`MAX_KEPT`].
struct Pool(Mutex<Vec<Vec<f32>>>);

/// The process's pool.
static POOL: Pool = Pool(Mutex::new(Vec::new()));

impl Pool {
    fn take(&self, len: usize) -> Vec<f32> {
        let reused = {
            let mut pool = self
                .0
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            // The smallest buffer that is large enough; if none is, a new one.
            let fit = pool
                .iter()
                .enumerate()
                .filter(|(_, b)| b.capacity() >= len)
                .min_by_key(|(_, b)| b.capacity())
                .map(|(k, _)| k);
            fit.map(|k| pool.swap_remove(k))
        };
        let mut buffer = reused.unwrap_or_default();
        if buffer.len() >= len {
            buffer.truncate(len);
        } else {
            buffer.resize(len, 0.0);
        }
        buffer
    }

    fn give(&self, buffer: Vec<f32>) {
        if buffer.capacity() == 0 {
            return;
        }
        let mut pool = self
            .0
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if pool.len() < MAX_KEPT {
            pool.push(buffer);
        }
    }
}

/// A buffer of `len` values whose contents are unspecified (values left by an earlier use,
/// or zeros): the caller writes every element before it reads it.
pub(crate) fn take(len: usize) -> Vec<f32> {
    POOL.take(len)
}

/// Hands `buffer` back for reuse.
pub(crate) fn give(buffer: Vec<f32>) {
    POOL.give(buffer)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_has_the_length_asked_for_and_the_best_fitting_one_is_reused() {
        let pool = Pool(Mutex::new(Vec::new()));
        let (mut small, large) = (pool.take(1000), pool.take(4000));
        assert_eq!((small.len(), large.len()), (1000, 4000));
        small.fill(7.0);
        let (small_at, large_at) = (small.as_ptr(), large.as_ptr());
        pool.give(large);
        pool.give(small);
        let again = pool.take(600);
        assert_eq!((again.len(), again.as_ptr()), (600, small_at));
        let grown = pool.take(3000);
        assert_eq!((grown.len(), grown.as_ptr()), (3000, large_at));
        let fresh = pool.take(10);
        assert_ne!(fresh.as_ptr(), small_at);
        for _ in 0..2 * MAX_KEPT {
            pool.give(vec![0.0; 4]);
        }
        assert_eq!(pool.0.lock().unwrap().len(), MAX_KEPT);
    }
}
