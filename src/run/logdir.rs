//! The log directory of a run: the mission copy, the tlog, one flight log per vehicle, in the
//! layout `report` reads.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use crate::record::{FlightLogWriter, FlightLogs, FlushPolicy, TlogRecorder};
use crate::report::{vehicle_log_file, MISSION_FILE, TLOG_FILE};
use crate::vehicle::SystemId;

use super::{LoadedMission, RunError};

/// Flight logs are flushed to the OS at least this often (and at shutdown).
/// With the 50 ms row batch this bounds what a `kill -9` loses to under 0.5 s of rows.
const LOG_FLUSH: Duration = Duration::from_millis(200);

fn log_dir_err(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::LogDir {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// What a run records into its log directory.
pub(crate) struct Recording {
    /// The tlog of every frame through the hub.
    pub tlog: TlogRecorder,
    /// The per-vehicle flight logs.
    pub logs: FlightLogs,
}

/// Creates `dir` with the mission copy, the tlog and the flight logs.
pub(crate) fn open(dir: &Path, mission: &LoadedMission) -> Result<Recording, RunError> {
    let m = &mission.validated.mission;
    std::fs::create_dir_all(dir).map_err(|e| log_dir_err(dir, e))?;
    let mpath = dir.join(MISSION_FILE);
    std::fs::write(&mpath, &mission.text).map_err(|e| log_dir_err(&mpath, e))?;
    let tlog = TlogRecorder::create(dir.join(TLOG_FILE))?;
    let ids: Vec<u8> = m.vehicles.iter().map(|v| v.id.0).collect();
    let mut writers = BTreeMap::new();
    for (i, v) in m.vehicles.iter().enumerate() {
        let path = dir.join(vehicle_log_file(&ids, i));
        let f = std::fs::File::create(&path).map_err(|e| log_dir_err(&path, e))?;
        let w = FlightLogWriter::with_policy(f, &path, FlushPolicy::Every(LOG_FLUSH))?;
        writers.insert(SystemId(v.id.0), w);
    }
    let logs = FlightLogs::start(writers)
        .map_err(|e| log_dir_err(dir, format!("cannot start the flight-log thread: {e}")))?;
    Ok(Recording { tlog, logs })
}

/// Writes the end marker, last, after every log is flushed: its presence says the logs are
/// complete (`report` says a flight without it was cut short).
pub(crate) fn mark_complete(dir: &Path, reason: &super::StopReason) -> Result<(), RunError> {
    let path = dir.join(crate::report::END_FILE);
    let text = format!(
        "stopped {reason:?} at {} us\n",
        crate::record::unix_micros_now()
    );
    std::fs::write(&path, text).map_err(|e| RunError::LogDir {
        path: path.clone(),
        reason: e.to_string(),
    })
}
