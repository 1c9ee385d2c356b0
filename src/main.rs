fn main() -> std::process::ExitCode {
    hyperpatrol::cli::main()
}
