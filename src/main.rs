fn main() -> std::process::ExitCode {
    roundview::cli::main()
}
