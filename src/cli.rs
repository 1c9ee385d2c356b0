//! Command-line interface: clap definitions and dispatch.

/// Entry point of the `hyperpatrol` binary.
pub fn main() -> std::process::ExitCode {
    std::process::ExitCode::SUCCESS
}
