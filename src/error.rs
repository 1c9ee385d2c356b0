//! Errors shared by the subcommands, in a module of their own so that `cli` (which maps them
//! to exit codes) and the subcommands (which raise them) do not import each other.

/// The user gave something we cannot use (a bad argument, a bad mission): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InvalidInput(pub String);

/// A mission file read with its plan key, for the command line: an unusable key is bad input
/// (exit 2), an unreadable file a runtime error.
pub fn mission_file(
    r: Result<crate::mission::key::KeyedMission, crate::mission::key::MissionFileError>,
) -> anyhow::Result<crate::mission::key::KeyedMission> {
    use crate::mission::key::MissionFileError;
    r.map_err(|e| match e {
        MissionFileError::Key { .. } => InvalidInput(e.to_string()).into(),
        MissionFileError::Read { .. } => anyhow::Error::new(e),
    })
}
