//! Errors shared by the subcommands, in a module of their own so that `cli` (which maps them
//! to exit codes) and the subcommands (which raise them) do not import each other.

/// The user gave something we cannot use (a bad argument, a bad mission): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InvalidInput(pub String);
