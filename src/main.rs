fn main() -> std::process::ExitCode {
    // SAFETY: the first statement of main: no other thread exists yet.
    unsafe { roundview::pin_thread_count() };
    roundview::cli::main()
}
