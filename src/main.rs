//! The roundview command line. The binary owns the process-wide policy the library never
//! applies by itself: the global allocator, the predictor's worker threads and their
//! pinning, and (in `train` and `convert`) keeping freed pages (see `roundview::process`).

mod cli;

/// mimalloc keeps freed memory for reuse: the predictor allocates and frees tensors of a few
/// megabytes at every step, which glibc's malloc returns to the kernel and page-faults back.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    // SAFETY: the first statement of main: no other thread exists yet.
    unsafe { roundview::process::pin_thread_count() };
    cli::main()
}
