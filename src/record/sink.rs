//! The per-vehicle flight logs of a run, written on a thread of their own: file writes can
//! block for a long time when the disk is busy, and the fleet loop must never miss a setpoint
//! for that. Rows are handed over in batches ([`ROW_BATCH`]): one channel send and one thread
//! wake-up per batch, not per setpoint.

use std::collections::BTreeMap;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::{FlightLogWriter, FlightRow, RecordError};
use crate::vehicle::{SystemId, TrackRow};

/// Rows are handed to the flight-log thread in batches at least this far apart (and at
/// every [`FlightLogs::flush`]).
pub const ROW_BATCH: Duration = Duration::from_millis(50);

/// What the flight-log thread could not do.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FlightLogError {
    /// A write or flush failed (the first failure; later rows are still attempted).
    #[error("{0}")]
    Write(String),
    /// The thread is gone (it panicked or its channel closed).
    #[error("the flight-log thread stopped")]
    Stopped,
}

/// What the flight-log thread is asked to do.
enum LogMsg {
    Rows(Vec<(SystemId, FlightRow)>),
    Flush(mpsc::Sender<Result<(), String>>),
}

impl FlightRow {
    /// The flight-log row of one setpoint of the vehicle machine; `station` is the plan's
    /// station at the row's trajectory time (only while patrolling).
    pub fn from_track(row: &TrackRow, station: Option<usize>) -> Self {
        let nan3 = nalgebra::Vector3::from_element(f64::NAN);
        Self {
            t: row.plan_time,
            time_boot_ms: (row.vehicle_time * 1000.0)
                .round()
                .clamp(0.0, u32::MAX as f64) as u32,
            state: row.state,
            sp_pos: row.setpoint.pos,
            sp_vel: row.setpoint.vel,
            sp_acc: row.setpoint.acc,
            sp_yaw: row.setpoint.yaw,
            pos: row.position.unwrap_or(nan3),
            vel: row.velocity.unwrap_or(nan3),
            err: row.tracking_error.unwrap_or(f64::NAN),
            station,
            ff_drag: row.feedforward.drag,
            ff_lag: row.feedforward.lag,
            ff_advance: row.feedforward.advance,
            ff_acc: row.feedforward.acc,
            ff_vel: row.feedforward.vel,
        }
    }
}

/// The flight-log writers of a fleet, behind their thread, with the batch not yet handed over.
pub struct FlightLogs {
    tx: mpsc::Sender<LogMsg>,
    failed: Arc<Mutex<Option<String>>>,
    pending: Vec<(SystemId, FlightRow)>,
    last_batch: Instant,
}

impl std::fmt::Debug for FlightLogs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FlightLogs")
            .field("pending", &self.pending.len())
            .finish_non_exhaustive()
    }
}

impl FlightLogs {
    /// Starts the thread that owns `writers` (one per vehicle).
    pub fn start(mut writers: BTreeMap<SystemId, FlightLogWriter>) -> std::io::Result<Self> {
        let (tx, rx) = mpsc::channel::<LogMsg>();
        let failed = Arc::new(Mutex::new(None::<String>));
        let failed_w = failed.clone();
        let fail = move |e: RecordError| {
            if let Ok(mut g) = failed_w.lock() {
                g.get_or_insert_with(|| e.to_string());
            }
        };
        std::thread::Builder::new()
            .name("flight-logs".into())
            .spawn(move || {
                while let Ok(m) = rx.recv() {
                    match m {
                        LogMsg::Rows(rows) => {
                            for (id, row) in &rows {
                                if let Some(w) = writers.get_mut(id) {
                                    if let Err(e) = w.write_row(row) {
                                        // Written no further: rows after a gap (the disk
                                        // freed again) would make a log no reader trusts.
                                        writers.remove(id);
                                        fail(e);
                                    }
                                }
                            }
                        }
                        LogMsg::Flush(reply) => {
                            let r = writers
                                .values_mut()
                                .try_for_each(FlightLogWriter::flush)
                                .map_err(|e| e.to_string());
                            let _ = reply.send(r);
                        }
                    }
                }
            })?;
        Ok(Self {
            tx,
            failed,
            pending: Vec::new(),
            last_batch: Instant::now(),
        })
    }

    /// The writer thread's failure, if it had one (disk full, directory gone).
    pub fn error(&self) -> Option<FlightLogError> {
        self.failed
            .lock()
            .ok()
            .and_then(|g| g.clone())
            .map(FlightLogError::Write)
    }

    /// Queues one row of `vehicle`'s log.
    pub fn push(&mut self, vehicle: SystemId, row: FlightRow) {
        self.pending.push((vehicle, row));
    }

    /// Hands the queued rows to the thread if the last batch is [`ROW_BATCH`] old.
    pub fn send_if_due(&mut self) -> Result<(), FlightLogError> {
        if self.last_batch.elapsed() >= ROW_BATCH {
            self.send()?;
        }
        Ok(())
    }

    /// Hands the queued rows to the thread. A failed write is not an error of the flight:
    /// [`FlightLogs::error`] tells it, the run's sink reports it once, the patrol flies on.
    pub fn send(&mut self) -> Result<(), FlightLogError> {
        self.last_batch = Instant::now();
        if self.pending.is_empty() {
            return Ok(());
        }
        let rows = std::mem::take(&mut self.pending);
        self.tx
            .send(LogMsg::Rows(rows))
            .map_err(|_| FlightLogError::Stopped)
    }

    /// Writes every queued row and flushes every file, waiting for the thread (shutdown only:
    /// waiting here delays nothing that matters).
    pub fn flush(&mut self) -> Result<(), FlightLogError> {
        self.send()?;
        let (tx, rx) = mpsc::channel();
        self.tx
            .send(LogMsg::Flush(tx))
            .map_err(|_| FlightLogError::Stopped)?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(FlightLogError::Write(e)),
            Err(_) => return Err(FlightLogError::Stopped),
        }
        match self.error() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
