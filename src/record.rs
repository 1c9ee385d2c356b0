//! Flight recording: the `.tlog` of all MAVLink traffic and per-vehicle CSV flight logs.
//!
//! **`.tlog`** (the format MAVProxy/QGroundControl write and pymavlink's
//! `mavutil.mavlink_connection("x.tlog")` reads): for every packet, an 8-byte **big-endian**
//! u64 of microseconds since the Unix epoch, then the raw MAVLink frame bytes, nothing else.
//! The hub records every frame received on any link (once, as received) and every frame the
//! daemon itself sends (once, before per-link signing; forwarded frames are the received ones).
//! Timestamps are made non-decreasing (a wall clock stepping back is clamped), which readers
//! that seek by time rely on.
//!
//! **Only frames a reader can frame go in** ([`tlog_form`]): the router forwards frames of
//! unknown message ids and whatever else passes its framer, but pymavlink reads a tlog as
//! "8 bytes of time, then parse one frame", and a frame it cannot decode is a `BAD_DATA`
//! record (after which it guesses the next timestamp). So an entry is written only if it is one
//! complete frame of a message id the dialect knows, with a good CRC and a payload that parses;
//! everything else is left out and counted ([`TlogWriter::skipped`]). A MAVLink 1 frame shorter
//! than 12 bytes is written as the same message in MAVLink 2 (header fields and payload kept):
//! pymavlink asks for 12 bytes after every MAVLink 2 frame before it looks at the next header,
//! and would read a short MAVLink 1 frame together with the next entry's timestamp.
//!
//! **Flush policy** (so that a SIGTERM loses nothing): writers buffer in a `BufWriter` and
//! flush after each batch — the tlog recorder after every drain of its queue (one frame when
//! traffic is light, many when heavy), the flight log after every row by default
//! ([`FlushPolicy::EveryRow`]) or at a set interval — and flush on `finish`/drop. The daemon's
//! SIGTERM handler should shut the hub down and then call [`TlogRecorder::finish`] and drop its
//! [`FlightLogWriter`]s; what had been handed to them is then on disk.

use std::borrow::Cow;
use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use nalgebra::Vector3;
use thiserror::Error;
use tokio::sync::mpsc::error::TryRecvError;
use tokio::sync::{mpsc, oneshot};

use mavlink::{calculate_crc, MavlinkVersion, Message};

use crate::mavio::{is_known, Frame, FrameDecoder, MavMessage, RawFrame};

mod sink;
pub use sink::{FlightLogError, FlightLogs, ROW_BATCH};
mod flight;
mod tlog;

pub use flight::*;
pub use tlog::*;

/// File name of vehicle `index`'s flight log, given the system ids of the whole mission in
/// order: `vehicle-<sysid>.csv`, or `vehicle-<sysid>-<index>.csv` when the id is shared by
/// another vehicle (on another link).
pub fn vehicle_log_file(ids: &[u8], index: usize) -> String {
    let Some(&id) = ids.get(index) else {
        return format!("vehicle-unknown-{index}.csv");
    };
    if ids.iter().filter(|&&x| x == id).count() > 1 {
        format!("vehicle-{id}-{index}.csv")
    } else {
        format!("vehicle-{id}.csv")
    }
}

/// Errors of recording and reading logs.
#[derive(Debug, Error)]
pub enum RecordError {
    /// Creating, writing or reading a file failed.
    #[error("cannot {action} {}: {source}", path.display())]
    Io {
        /// What was being done ("create", "write", "read").
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// A tlog entry is cut short or is not a valid MAVLink frame.
    #[error("{}: tlog entry at byte {offset}: {reason}", path.display())]
    CorruptTlog {
        /// The file.
        path: PathBuf,
        /// Byte offset of the entry's timestamp.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A flight-log CSV line could not be read.
    #[error("{}:{line}: {reason}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The recorder thread stopped before finishing (it panicked or was never started).
    #[error("the tlog recorder stopped unexpectedly")]
    RecorderGone,
}

fn io_err<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(io::Error) -> RecordError + 'a {
    move |source| RecordError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// Microseconds since the Unix epoch, now (0 if the clock is before 1970).
pub fn unix_micros_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    use mavlink::Message;

    fn row(i: usize) -> FlightRow {
        let f = i as f64;
        FlightRow {
            t: 0.05 * f,
            time_boot_ms: 1000 + 50 * i as u32,
            state: crate::vehicle::State::Patrol,
            sp_pos: Vector3::new(f, -f, 30.0 + 0.1 * f),
            sp_vel: Vector3::new(1.0, 2.0, 3.0),
            sp_acc: Vector3::new(0.1, 1e-9, -0.3),
            sp_yaw: std::f64::consts::PI / 3.0,
            pos: Vector3::new(f + 0.01, -f, 30.0),
            vel: Vector3::new(1.0, 2.0, f64::NAN),
            err: 0.123_456_789,
            station: i.is_multiple_of(2).then_some(i),
            ff_drag: 0.01 * f,
            ff_lag: if i == 3 { f64::NAN } else { 0.2 },
            ff_advance: 0.1,
            ff_acc: Vector3::new(f, -0.5, 1e-7),
            ff_vel: Vector3::new(-0.25, f, f64::NAN),
        }
    }

    #[test]
    fn every_state_is_read_back_as_written() {
        use crate::vehicle::State;
        let all = State::ALL;
        for s in &all {
            assert_eq!(parse_state(&s.to_string()), Some(*s));
        }
        // A new state must join `State::ALL` (this match stops compiling without it).
        let variants = |s: &State| match s {
            State::Discovering
            | State::Preflight
            | State::Arming
            | State::TakingOff
            | State::Ready
            | State::PreStream
            | State::ModeSwitch
            | State::Transit
            | State::Patrol
            | State::Paused(_)
            | State::PilotOverride
            | State::LinkLost
            | State::Interrupted
            | State::Ending(_)
            | State::Done
            | State::Failed => std::mem::discriminant(s),
        };
        let kinds: std::collections::HashSet<_> = all.iter().map(variants).collect();
        assert_eq!(kinds.len(), 16);
        assert_eq!(all.len(), 16 - 2 + 5 + 3);
    }

    fn same(a: &FlightRow, b: &FlightRow) -> bool {
        let eq = |x: f64, y: f64| x == y || (x.is_nan() && y.is_nan());
        let eq3 =
            |x: &Vector3<f64>, y: &Vector3<f64>| x.iter().zip(y.iter()).all(|(p, q)| eq(*p, *q));
        eq(a.t, b.t)
            && a.time_boot_ms == b.time_boot_ms
            && a.state == b.state
            && eq3(&a.sp_pos, &b.sp_pos)
            && eq3(&a.sp_vel, &b.sp_vel)
            && eq3(&a.sp_acc, &b.sp_acc)
            && eq(a.sp_yaw, b.sp_yaw)
            && eq3(&a.pos, &b.pos)
            && eq3(&a.vel, &b.vel)
            && eq(a.err, b.err)
            && a.station == b.station
            && eq(a.ff_drag, b.ff_drag)
            && eq(a.ff_lag, b.ff_lag)
            && eq(a.ff_advance, b.ff_advance)
            && eq3(&a.ff_acc, &b.ff_acc)
            && eq3(&a.ff_vel, &b.ff_vel)
    }

    #[test]
    fn flight_log_round_trip_exact() {
        let dir = std::env::temp_dir().join(format!("hp-flightlog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("v1.csv");
        let rows: Vec<FlightRow> = (0..50).map(row).collect();
        {
            let mut w = FlightLogWriter::create(&path).expect("create");
            w.write_row(&rows[0]).expect("row");
            // Every row is on disk as soon as write_row returns (EveryRow policy).
            let text = std::fs::read_to_string(&path).expect("read");
            assert_eq!(text.lines().count(), 2);
            w.write_rows(&rows[1..]).expect("rows");
            w.write_row(&FlightRow::default()).expect("default row");
            assert_eq!(w.rows(), 51);
        }
        let back = read_flight_log(&path).expect("read back");
        assert_eq!(back.len(), 51);
        for (a, b) in rows.iter().zip(&back) {
            assert!(same(a, b), "{a:?} != {b:?}");
        }
        assert!(same(&back[50], &FlightRow::default()));
        let text = std::fs::read_to_string(&path).expect("read");
        assert!(text.starts_with("t,time_boot_ms,state,sp_x,sp_y,sp_z,sp_vx,sp_vy,sp_vz,sp_ax,sp_ay,sp_az,sp_yaw,pos_x,pos_y,pos_z,vel_x,vel_y,vel_z,err,station,ff_c,ff_tau,ff_adv,ff_ax,ff_ay,ff_az,ff_vx,ff_vy,ff_vz\n"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn flight_log_errors_name_the_line() {
        let header = FLIGHT_LOG_COLUMNS.join(",");
        let empty = ",".repeat(FLIGHT_LOG_COLUMNS.len() - 3);
        let text = format!("{header}\n0,1,Patrol{empty}\n0,x,Patrol{empty}\n");
        match parse_flight_log(text.as_bytes(), "mem.csv") {
            Err(RecordError::Csv { line, reason, .. }) => {
                assert_eq!(line, 3);
                assert!(reason.contains("time_boot_ms"));
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            parse_flight_log("a,b\n".as_bytes(), "m"),
            Err(RecordError::Csv { line: 1, .. })
        ));
        let short = format!("{header}\n1,2,3\n");
        assert!(matches!(
            parse_flight_log(short.as_bytes(), "m"),
            Err(RecordError::Csv { line: 2, .. })
        ));
        let unknown = format!("{header}\n1,2,Hovering{empty}\n");
        assert!(matches!(
            parse_flight_log(unknown.as_bytes(), "m"),
            Err(RecordError::Csv { line: 2, reason, .. }) if reason.contains("Hovering")
        ));
    }

    #[test]
    fn a_log_from_before_the_feedforward_columns_still_reads() {
        let header = FLIGHT_LOG_COLUMNS[..21].join(",");
        let text = format!("{header}\n1.5,1500,Patrol,1,2,3,,,,,,,,1,2,3.5,,,,0.5,4\n");
        let rows = parse_flight_log(text.as_bytes(), "old.csv").expect("old log");
        assert_eq!(rows.len(), 1);
        assert_eq!((rows[0].err, rows[0].station), (0.5, Some(4)));
        assert!(rows[0].ff_drag.is_nan() && rows[0].ff_acc.x.is_nan());
        // But not a row of the other width.
        let mixed = format!("{header}\n1.5,1500,Patrol{}\n", ",".repeat(24));
        assert!(parse_flight_log(mixed.as_bytes(), "mixed.csv").is_err());
    }

    #[test]
    fn a_log_from_before_the_velocity_columns_still_reads() {
        let header = FLIGHT_LOG_COLUMNS[..27].join(",");
        let text =
            format!("{header}\n1.5,1500,Patrol,1,2,3,,,,,,,,1,2,3.5,,,,0.5,4,1,0.1,0.1,0.5,0,0\n");
        let rows = parse_flight_log(text.as_bytes(), "old.csv").expect("old log");
        assert_eq!((rows[0].ff_drag, rows[0].ff_acc.x), (1.0, 0.5));
        assert!(rows[0].ff_vel.iter().all(|c| c.is_nan()));
    }

    #[test]
    fn tolerant_reader_leaves_out_a_torn_last_row_only() {
        let dir = std::env::temp_dir().join(format!("hp-flightlog-torn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("v1.csv");
        let mut w =
            FlightLogWriter::with_policy(Vec::new(), "mem", FlushPolicy::EveryRow).expect("header");
        w.write_rows(&[row(1), row(2)]).expect("rows");
        let mut bytes = w.into_inner().expect("bytes");
        std::fs::write(&path, &bytes).expect("write");
        let clean = read_flight_log_tolerant(&path).expect("clean");
        assert_eq!((clean.rows.len(), clean.torn_tail), (2, false));
        bytes.truncate(bytes.len() - 20); // killed while the last row was being written
        std::fs::write(&path, &bytes).expect("write");
        assert!(
            read_flight_log(&path).is_err(),
            "the strict reader refuses it"
        );
        let torn = read_flight_log_tolerant(&path).expect("torn");
        assert_eq!((torn.rows.len(), torn.torn_tail), (1, true));
        assert!(same(&torn.rows[0], &row(1)));
        std::fs::write(&path, b"t,time_boot").expect("write");
        assert!(read_flight_log_tolerant(&path).is_err());
        // A bad row that is not the last is still an error.
        let header = FLIGHT_LOG_COLUMNS.join(",");
        std::fs::write(&path, format!("{header}\n1,2\n0,1,S")).expect("write");
        assert!(read_flight_log_tolerant(&path).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn interval_policy_buffers() {
        let mut w = FlightLogWriter::with_policy(
            Vec::new(),
            "mem",
            FlushPolicy::Every(Duration::from_secs(3600)),
        )
        .expect("header");
        w.write_row(&row(1)).expect("row");
        let inner = w.into_inner().expect("flush on into_inner");
        let text = String::from_utf8(inner).expect("utf8");
        assert_eq!(text.lines().count(), 2);
    }

    #[test]
    fn tlog_rejects_corrupt_entries() {
        let mut w = TlogWriter::new(Vec::new());
        let hb = crate::mavio::encode_v2(
            crate::mavio::FrameHeader {
                system: crate::mavio::SystemId(1),
                component: crate::mavio::ComponentId(1),
                sequence: 0,
            },
            &crate::mavio::MavMessage::default_message_from_id(0).expect("heartbeat"),
        );
        w.write(10, &hb).expect("write");
        w.write(5, &hb).expect("write");
        let mut bytes = w.into_inner().expect("bytes");
        let ok: Vec<_> = TlogReader::new(&bytes[..], "mem")
            .collect::<Result<_, _>>()
            .expect("valid");
        assert_eq!(ok.len(), 2);
        assert_eq!(ok[1].timestamp_us, 10, "clamped to stay monotonic");
        let cut = bytes.len() - 3;
        bytes.truncate(cut);
        let res: Result<Vec<_>, _> = TlogReader::new(&bytes[..], "mem").collect();
        assert!(matches!(res, Err(RecordError::CorruptTlog { offset, .. }) if offset > 0));
        let last = bytes.len() - 1;
        bytes[last] ^= 0x55;
        bytes.extend_from_slice(&[0xAA; 16]);
        let res: Result<Vec<_>, _> = TlogReader::new(&bytes[..], "mem").collect();
        assert!(res.is_err());
    }
}
