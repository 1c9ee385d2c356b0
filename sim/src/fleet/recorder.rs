//! The ground-truth recorder (`--record`): rows written off the simulation thread.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use super::{FleetError, Vehicle};

/// Writes `t,sysid,n,e,d,vn,ve,vd,roll,pitch,yaw,mode,armed,landed` rows at a fixed simulated
/// rate. Positions are NED metres from each vehicle's own home (what its LOCAL_POSITION_NED
/// reports); angles are radians in the Rz*Ry*Rx convention.
///
/// Rows are formatted on the simulation thread and written by a thread of their own: a file
/// write can block for a long time when the disk is busy, and the physics must not stall for
/// it (at 10x a 100 ms stall is a second of flight on stale setpoints).
pub struct Recorder {
    path: PathBuf,
    tx: std::sync::mpsc::Sender<RecMsg>,
    failed: std::sync::Arc<std::sync::Mutex<Option<io::Error>>>,
    batch: String,
    period_us: u64,
    next_us: u64,
}

enum RecMsg {
    Rows(String),
    Flush(std::sync::mpsc::Sender<io::Result<()>>),
}

pub const TRUTH_HEADER: &str = "t,sysid,n,e,d,vn,ve,vd,roll,pitch,yaw,mode,armed,landed";

impl Recorder {
    pub fn create(path: &Path, rate_hz: f64) -> Result<Recorder, FleetError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(FleetError::BadRecordRate(rate_hz));
        }
        let err = |source| FleetError::Record {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(err)?;
        let mut out = BufWriter::new(file);
        writeln!(out, "{TRUTH_HEADER}").map_err(err)?;
        let (tx, rx) = std::sync::mpsc::channel::<RecMsg>();
        let failed = std::sync::Arc::new(std::sync::Mutex::new(None::<io::Error>));
        let failed_w = failed.clone();
        std::thread::Builder::new()
            .name("truth".into())
            .spawn(move || {
                while let Ok(m) = rx.recv() {
                    match m {
                        RecMsg::Rows(rows) => {
                            if let Err(e) = out.write_all(rows.as_bytes()) {
                                if let Ok(mut g) = failed_w.lock() {
                                    g.get_or_insert(e);
                                }
                            }
                        }
                        RecMsg::Flush(reply) => {
                            let _ = reply.send(out.flush());
                        }
                    }
                }
                let _ = out.flush();
            })
            .map_err(err)?;
        Ok(Recorder {
            path: path.to_path_buf(),
            tx,
            failed,
            batch: String::new(),
            period_us: (1e6 / rate_hz).round().max(1.0) as u64,
            next_us: 0,
        })
    }

    fn error(&self, source: io::Error) -> FleetError {
        FleetError::Record {
            path: self.path.clone(),
            source,
        }
    }

    fn check(&self) -> Result<(), FleetError> {
        let taken = self.failed.lock().ok().and_then(|mut g| g.take());
        match taken {
            Some(e) => Err(self.error(e)),
            None => Ok(()),
        }
    }

    fn send(&mut self, m: RecMsg) -> Result<(), FleetError> {
        self.tx
            .send(m)
            .map_err(|_| self.error(io::Error::other("the truth writer thread stopped")))
    }

    pub(super) fn maybe_write<V: Vehicle>(
        &mut self,
        now_us: u64,
        vehicles: &[V],
    ) -> Result<(), FleetError> {
        if now_us < self.next_us {
            return Ok(());
        }
        self.check()?;
        while self.next_us <= now_us {
            self.next_us += self.period_us;
        }
        self.batch.clear();
        for v in vehicles {
            Self::write_row(&mut self.batch, now_us, v);
        }
        let rows = std::mem::take(&mut self.batch);
        self.send(RecMsg::Rows(rows))
    }

    fn write_row<V: Vehicle>(out: &mut String, now_us: u64, v: &V) {
        use std::fmt::Write as _;
        let s = v.truth();
        let (roll, pitch, yaw) = s.att.euler_angles();
        let _ = writeln!(
            out,
            "{}.{:06},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{},{},{}",
            now_us / 1_000_000,
            now_us % 1_000_000,
            v.sysid(),
            s.pos.x,
            s.pos.y,
            s.pos.z,
            s.vel.x,
            s.vel.y,
            s.vel.z,
            roll,
            pitch,
            yaw,
            v.mode_name(),
            u8::from(v.armed()),
            u8::from(s.landed)
        );
    }

    /// Writes everything recorded so far to the file (waits for the writer thread).
    pub fn flush(&mut self) -> Result<(), FleetError> {
        let (tx, rx) = std::sync::mpsc::channel();
        self.send(RecMsg::Flush(tx))?;
        match rx.recv() {
            Ok(r) => r.map_err(|e| self.error(e))?,
            Err(_) => return Err(self.error(io::Error::other("the truth writer thread stopped"))),
        }
        self.check()
    }
}
