//! Process-wide policy for a binary that runs the predictor: its worker threads and their
//! pinning, and how soon the pages the allocator frees go back to the kernel. The library
//! applies none of it by itself: `roundview`'s `main` (and the benchmarks) call these at
//! their start, together with installing mimalloc as the global allocator, which
//! [`keep_freed_pages`] and [`return_freed_pages_soon`] configure.

/// mimalloc's `purge_delay` option (the index of `mi_option_purge_delay` in mimalloc 3's
/// `mimalloc.h`; libmimalloc-sys names no constant for it).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Keeps the pages the allocator frees instead of handing them back to the kernel (after
/// mimalloc's default delay of a second): the predictor allocates and frees tensors of
/// several megabytes every step, and fresh pages cost page faults and zeroing every time
/// (10-25 % of a training step). Process wide; the resident memory stays at its peak
/// instead.
pub fn keep_freed_pages() {
    set_purge_delay(-1);
}

/// How soon, in ms, [`return_freed_pages_soon`] hands freed pages back to the kernel.
pub const STREAMING_PURGE_DELAY_MS: i64 = 10;

/// Hands the pages the allocator frees back to the kernel after
/// [`STREAMING_PURGE_DELAY_MS`] instead of mimalloc's default second: for the commands that
/// stream a recording window by window (replay, triage), whose promise is memory bounded by
/// the window. Their windows free tens of megabytes at a time, from several threads, and at
/// a second's delay the resident memory carried the last windows' pages as well (replay of
/// a 15-minute recording: about 245 MB resident for an 85 MB heap, against about 190 MB so,
/// at the same speed). Process wide.
///
/// A purge scheduled before this call keeps mimalloc's default delay, and mimalloc 3 keeps
/// one expiry per arena: the purges scheduled after it wait for it too (`arena.c`,
/// `mi_arena_schedule_purge` sets the expiry only where none is set). So the pending purges
/// are done at once here, and every later one gets the short delay. Without that, what the
/// first second of windows freed stayed resident until the second was over: replay's peak
/// was at its start (about 210 MB against 160 MB for the rest of a 15-minute recording).
pub fn return_freed_pages_soon() {
    set_purge_delay(STREAMING_PURGE_DELAY_MS);
    // SAFETY: mi_collect only frees and purges what the allocator holds unused; forced, it
    // also purges the ranges whose delay has not expired.
    unsafe { libmimalloc_sys::mi_collect(true) };
}

fn set_purge_delay(ms: i64) {
    // SAFETY: mi_option_set only stores an integer option of the allocator, read when it
    // next purges; -1 (never) and a delay in ms are documented values. It is not
    // synchronised: the commands call this at their start, before they start threads that
    // allocate.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, ms as std::ffi::c_long) };
}

/// Fixes the worker counts candle reads and pins rayon's workers. Unless
/// `RAYON_NUM_THREADS` is set, candle asks the operating system for the processor count at
/// each matrix product (reading /proc and sysfs: a few percent of a training step); this sets
/// the variable once to the count candle would find (the physical cores), which rayon's
/// global pool then uses as well (instead of every logical processor). Unless
/// `CANDLE_NUM_THREADS` is set, it also sets that to 1: candle then runs its large
/// element-wise operations on the calling thread instead of in its own pool of spinning
/// workers, which competed for the cores with rayon's workers (the fused recurrences and
/// gemm): 20 to 30 % of a training step on two cores.
///
/// When the pool has one worker per processor the process may run on (the whole machine,
/// or the whole set `taskset` or a cgroup allows), worker k is pinned to the k-th of them:
/// the fused recurrences hand every step's rows to the same workers, and a worker that the
/// kernel moved to the other core found its rows' gates and states in the wrong cache (10 to
/// 25 % of a training step on two cores). A pool of fewer workers, as when several
/// processes share the machine (`RAYON_NUM_THREADS=1` each), is not pinned, and
/// `ROUNDVIEW_PIN_THREADS=0` turns pinning off.
///
/// # Safety
/// Changes the process environment: call it before any other thread exists (at the start
/// of `main`), as `std::env::set_var` requires.
pub unsafe fn pin_thread_count() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        let threads = candle_core::utils::get_num_threads();
        // SAFETY: the caller guarantees that no other thread runs yet.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", threads.to_string()) };
    }
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: as above.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    let threads = candle_core::utils::get_num_threads();
    let cpus = affinity::allowed_cpus();
    let wanted = std::env::var("ROUNDVIEW_PIN_THREADS").map_or(true, |v| v != "0");
    if wanted && threads > 1 && threads == cpus.len() {
        // If the global pool already exists (a library user built it), it stays as it is.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .start_handler(move |k| affinity::pin_current_thread(cpus[k % cpus.len()]))
            .build_global();
    }
}

/// Processor affinity of threads (Linux; elsewhere nothing is pinned).
mod affinity {
    /// The processors this process may run on, in order.
    #[cfg(target_os = "linux")]
    pub fn allowed_cpus() -> Vec<usize> {
        // SAFETY: sched_getaffinity writes at most the size passed into the zeroed set.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
                return Vec::new();
            }
            (0..libc::CPU_SETSIZE as usize)
                .filter(|&cpu| libc::CPU_ISSET(cpu, &set))
                .collect()
        }
    }

    /// Pins the calling thread to processor `cpu` (if that fails, it stays unpinned).
    #[cfg(target_os = "linux")]
    pub fn pin_current_thread(cpu: usize) {
        // SAFETY: a zeroed set with one processor in it, of the size passed; pid 0 is the
        // calling thread.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        }
    }

    #[cfg(not(target_os = "linux"))]
    pub fn allowed_cpus() -> Vec<usize> {
        Vec::new()
    }

    #[cfg(not(target_os = "linux"))]
    pub fn pin_current_thread(_cpu: usize) {}
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::affinity;

    #[test]
    fn a_pinned_thread_runs_on_the_one_processor_it_was_given() {
        let cpus = affinity::allowed_cpus();
        assert!(!cpus.is_empty());
        assert!(cpus.windows(2).all(|w| w[0] < w[1]));
        let last = *cpus.last().unwrap();
        // In a thread of its own, so that the test's thread keeps its affinity.
        let seen = std::thread::spawn(move || {
            affinity::pin_current_thread(last);
            affinity::allowed_cpus()
        })
        .join()
        .unwrap();
        assert_eq!(seen, vec![last]);
    }
}
