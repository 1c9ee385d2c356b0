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
    /// A state name that cannot go into a CSV field unquoted.
    #[error("state `{0}` cannot be written to the flight log (no commas, quotes or newlines)")]
    BadField(String),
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

/// Synchronous `.tlog` writer over any `Write` (a file, a `Vec<u8>` in tests).
#[derive(Debug)]
pub struct TlogWriter<W: Write> {
    out: BufWriter<W>,
    last_us: u64,
    frames: u64,
    skipped: u64,
    bytes: u64,
}

impl TlogWriter<File> {
    /// Creates (truncates) a tlog file.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let f = File::create(path).map_err(io_err("create", path))?;
        Ok(Self::new(f))
    }
}

impl<W: Write> TlogWriter<W> {
    /// Wraps a writer.
    pub fn new(w: W) -> Self {
        Self {
            out: BufWriter::new(w),
            last_us: 0,
            frames: 0,
            skipped: 0,
            bytes: 0,
        }
    }

    /// Appends one packet in its [`tlog_form`]; the timestamp is raised to the previous one if
    /// it went back. Returns the timestamp written, or `None` if the frame was left out (not
    /// one complete, valid frame of a known message: see the module docs).
    pub fn write(&mut self, timestamp_us: u64, raw: &[u8]) -> io::Result<Option<u64>> {
        let Some(bytes) = tlog_form(raw) else {
            self.skipped += 1;
            return Ok(None);
        };
        let ts = timestamp_us.max(self.last_us);
        self.out.write_all(&ts.to_be_bytes())?;
        self.out.write_all(&bytes)?;
        self.last_us = ts;
        self.frames += 1;
        self.bytes += 8 + bytes.len() as u64;
        Ok(Some(ts))
    }

    /// Bytes written so far (timestamps and frames).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Frames left out so far (not valid frames of known messages).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Pushes buffered bytes to the underlying writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Packets written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Flushes and returns the underlying writer.
    pub fn into_inner(self) -> io::Result<W> {
        self.out.into_inner().map_err(|e| e.into_error())
    }
}

/// Shortest frame pymavlink reads correctly after a MAVLink 2 frame (it asks for a MAVLink 2
/// header and CRC, 12 bytes, before looking at the next frame's length).
const MIN_TLOG_FRAME: usize = 12;

/// The bytes a frame is recorded as in a tlog, or `None` if it must be left out: `raw` must be
/// exactly one frame (length from its header), MAVLink 2 incompatibility flags only "signed",
/// a message id the dialect knows, a good CRC and a payload that parses. Short MAVLink 1 frames
/// come back re-encoded as MAVLink 2 (see the module docs); everything else unchanged.
pub fn tlog_form(raw: &[u8]) -> Option<Cow<'_, [u8]>> {
    let (&stx, rest) = raw.split_first()?;
    let &len = rest.first()?;
    let payload_len = usize::from(len);
    let (version, header, msg_id, total) = match stx {
        0xFE => {
            let id = u32::from(*raw.get(5)?);
            (MavlinkVersion::V1, 6, id, 6 + payload_len + 2)
        }
        0xFD => {
            let flags = *raw.get(2)?;
            if flags & !1 != 0 {
                return None;
            }
            let id = u32::from_le_bytes([*raw.get(7)?, *raw.get(8)?, *raw.get(9)?, 0]);
            let sig = if flags & 1 != 0 { 13 } else { 0 };
            (MavlinkVersion::V2, 10, id, 10 + payload_len + 2 + sig)
        }
        _ => return None,
    };
    if raw.len() != total || !is_known(msg_id) {
        return None;
    }
    let body = header + payload_len;
    let extra = MavMessage::extra_crc(msg_id);
    let crc = u16::from_le_bytes([raw[body], raw[body + 1]]);
    if calculate_crc(&raw[1..body], extra) != crc {
        return None;
    }
    MavMessage::parse(version, msg_id, &raw[header..body]).ok()?;
    if total >= MIN_TLOG_FRAME {
        return Some(Cow::Borrowed(raw));
    }
    // MAVLink 1 (a MAVLink 2 frame is never this short): same sender, sequence and payload.
    let mut v2 = Vec::with_capacity(10 + payload_len + 2);
    v2.extend_from_slice(&[0xFD, len, 0, 0, raw[2], raw[3], raw[4], raw[5], 0, 0]);
    v2.extend_from_slice(&raw[header..body]);
    let crc = calculate_crc(&v2[1..], extra);
    v2.extend_from_slice(&crc.to_le_bytes());
    Some(Cow::Owned(v2))
}

/// One packet read back from a tlog.
#[derive(Debug, Clone)]
pub struct TlogEntry {
    /// Microseconds since the Unix epoch.
    pub timestamp_us: u64,
    /// The frame (raw bytes, header, parsed message if known).
    pub frame: Frame,
}

/// Streaming `.tlog` reader; yields entries until the end or the first corrupt entry.
#[derive(Debug)]
pub struct TlogReader<R: Read> {
    input: BufReader<R>,
    path: PathBuf,
    offset: u64,
    decoder: FrameDecoder,
    failed: bool,
}

impl TlogReader<File> {
    /// Opens a tlog file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let f = File::open(path).map_err(io_err("open", path))?;
        Ok(Self::new(f, path))
    }
}

impl<R: Read> TlogReader<R> {
    /// Reads from any reader; `name` is used in error messages.
    pub fn new(r: R, name: impl AsRef<Path>) -> Self {
        Self {
            input: BufReader::new(r),
            path: name.as_ref().to_path_buf(),
            offset: 0,
            decoder: FrameDecoder::new(),
            failed: false,
        }
    }

    fn corrupt(&mut self, offset: u64, reason: impl Into<String>) -> RecordError {
        self.failed = true;
        RecordError::CorruptTlog {
            path: self.path.clone(),
            offset,
            reason: reason.into(),
        }
    }

    fn read_entry(&mut self) -> Result<Option<TlogEntry>, RecordError> {
        let start = self.offset;
        let mut ts = [0u8; 8];
        // Distinguish a clean end (no bytes) from a cut timestamp.
        let mut got = 0;
        while got < 8 {
            let n = self
                .input
                .read(&mut ts[got..])
                .map_err(io_err("read", &self.path))?;
            if n == 0 {
                if got == 0 {
                    return Ok(None);
                }
                return Err(self.corrupt(start, "file ends inside a timestamp"));
            }
            got += n;
        }
        let mut head = [0u8; 3];
        if self.input.read_exact(&mut head).is_err() {
            return Err(self.corrupt(start, "file ends before the frame header"));
        }
        let len = match head[0] {
            0xFE => 6 + usize::from(head[1]) + 2,
            0xFD => 10 + usize::from(head[1]) + 2 + if head[2] & 1 != 0 { 13 } else { 0 },
            b => return Err(self.corrupt(start, format!("byte 0x{b:02X} is not a MAVLink marker"))),
        };
        let mut raw = vec![0u8; len];
        raw[..3].copy_from_slice(&head);
        if self.input.read_exact(&mut raw[3..]).is_err() {
            return Err(self.corrupt(start, "file ends inside a frame"));
        }
        self.offset += 8 + len as u64;
        let mut frames = Vec::with_capacity(1);
        self.decoder.decode_datagram(&raw, &mut frames);
        match frames.pop() {
            Some(frame) if frames.is_empty() && frame.raw.len() == len => Ok(Some(TlogEntry {
                timestamp_us: u64::from_be_bytes(ts),
                frame,
            })),
            _ => Err(self.corrupt(start, "not a valid MAVLink frame (CRC or header)")),
        }
    }
}

impl<R: Read> Iterator for TlogReader<R> {
    type Item = Result<TlogEntry, RecordError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        self.read_entry().transpose()
    }
}

/// Reads a whole tlog file.
pub fn read_tlog(path: impl AsRef<Path>) -> Result<Vec<TlogEntry>, RecordError> {
    TlogReader::open(path)?.collect()
}

enum TlogMsg {
    Frame(u64, RawFrame),
    Close,
}

/// Cloneable handle that queues frames for a [`TlogRecorder`]; never blocks. If the queue is
/// full (the disk cannot keep up) the frame is dropped and counted.
#[derive(Clone)]
pub struct TlogSink {
    tx: mpsc::Sender<TlogMsg>,
    dropped: Arc<AtomicU64>,
    failed: Arc<std::sync::Mutex<Option<String>>>,
}

impl std::fmt::Debug for TlogSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlogSink")
            .field("dropped", &self.dropped())
            .finish()
    }
}

impl TlogSink {
    /// Records a frame, timestamped now.
    pub fn record(&self, raw: &RawFrame) {
        self.record_at(unix_micros_now(), raw);
    }

    /// Records a frame with a given timestamp (µs since the Unix epoch).
    pub fn record_at(&self, timestamp_us: u64, raw: &RawFrame) {
        if self
            .tx
            .try_send(TlogMsg::Frame(timestamp_us, raw.clone()))
            .is_err()
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Frames dropped so far (queue full, or recorder finished).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Why the recorder stopped writing (disk full, file gone), once it has; it records
    /// nothing more after that, so the file ends at the last good entry.
    pub fn failed(&self) -> Option<String> {
        self.failed.lock().ok().and_then(|g| g.clone())
    }
}

/// What a finished recorder wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TlogSummary {
    /// Packets written.
    pub frames: u64,
    /// Packets dropped because the queue was full.
    pub dropped: u64,
    /// Frames left out because a tlog reader could not frame them ([`tlog_form`]).
    pub skipped: u64,
}

/// Background `.tlog` recorder: a thread owning the file, fed through [`TlogSink`]s.
#[derive(Debug)]
pub struct TlogRecorder {
    sink: TlogSink,
    done: oneshot::Receiver<Result<(u64, u64), RecordError>>,
}

/// Queue length of the recorder (frames): over a second of a 250-vehicle fleet at 50 Hz.
const TLOG_QUEUE: usize = 65_536;

/// How often the recorder thread drains its queue to the file.
const TLOG_POLL: Duration = Duration::from_millis(20);

/// Largest tlog the daemon writes ([`TlogRecorder::create`]): about 7 days of one vehicle at
/// the ~6.8 kB per flight second measured (BENCHMARKS.md "Robustness"), so that a patrol left
/// running cannot fill the disk with traffic alone.
pub const TLOG_MAX_BYTES: u64 = 4 << 30;

impl TlogRecorder {
    /// Creates the file and starts the writer thread; recording stops at [`TLOG_MAX_BYTES`].
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        Self::create_capped(path, TLOG_MAX_BYTES)
    }

    /// Like [`create`](Self::create) with a size cap of `max_bytes`: the entry that would
    /// pass it and everything after are dropped, and [`TlogSink::failed`] says so.
    pub fn create_capped(path: impl AsRef<Path>, max_bytes: u64) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        let mut writer = TlogWriter::create(&path)?;
        let (tx, mut rx) = mpsc::channel::<TlogMsg>(TLOG_QUEUE);
        let (done_tx, done) = oneshot::channel();
        let thread_path = path.clone();
        let failed = Arc::new(std::sync::Mutex::new(None::<String>));
        let failed_w = failed.clone();
        std::thread::Builder::new()
            .name("tlog".into())
            .spawn(move || {
                let result: Result<(u64, u64), RecordError> = (|| {
                    let werr = |source| RecordError::Io {
                        action: "write",
                        path: thread_path.clone(),
                        source,
                    };
                    // Polled, not woken per frame: a sender never pays for waking this
                    // thread, and the file gets one write per poll instead of one per frame.
                    let mut closing = false;
                    let mut capped = false;
                    while !closing {
                        let mut wrote = false;
                        loop {
                            match rx.try_recv() {
                                Ok(TlogMsg::Frame(..)) if capped => {}
                                Ok(TlogMsg::Frame(ts, raw)) => {
                                    // + 4: a short MAVLink 1 frame grows into MAVLink 2.
                                    if writer.bytes() + 8 + raw.len() as u64 + 4 > max_bytes {
                                        capped = true;
                                        if let Ok(mut g) = failed_w.lock() {
                                            *g = Some(format!(
                                                "{} reached its size cap of {max_bytes} bytes: \
                                                 traffic no longer recorded",
                                                thread_path.display()
                                            ));
                                        }
                                        continue;
                                    }
                                    wrote |= writer.write(ts, &raw).map_err(werr)?.is_some();
                                }
                                Ok(TlogMsg::Close) | Err(TryRecvError::Disconnected) => {
                                    closing = true;
                                    break;
                                }
                                Err(TryRecvError::Empty) => break,
                            }
                        }
                        if wrote {
                            writer.flush().map_err(werr)?;
                        }
                        if !closing {
                            std::thread::sleep(TLOG_POLL);
                        }
                    }
                    writer.flush().map_err(werr)?;
                    Ok((writer.frames(), writer.skipped()))
                })();
                if let Err(e) = &result {
                    if let Ok(mut g) = failed_w.lock() {
                        *g = Some(e.to_string());
                    }
                }
                let _ = done_tx.send(result);
            })
            .map_err(io_err("start a recorder for", &path))?;
        Ok(Self {
            sink: TlogSink {
                tx,
                dropped: Arc::new(AtomicU64::new(0)),
                failed,
            },
            done,
        })
    }

    /// A sink to give to the hub (and anything else that should be recorded).
    pub fn sink(&self) -> TlogSink {
        self.sink.clone()
    }

    /// Writes everything queued so far, flushes, closes the file. Frames recorded after this
    /// are dropped (and counted by their sinks).
    pub async fn finish(self) -> Result<TlogSummary, RecordError> {
        // A full queue must not lose the Close: wait for room.
        let _ = self.sink.tx.send(TlogMsg::Close).await;
        let (frames, skipped) = self.done.await.map_err(|_| RecordError::RecorderGone)??;
        Ok(TlogSummary {
            frames,
            dropped: self.sink.dropped(),
            skipped,
        })
    }
}

/// Column names of the per-vehicle flight log, in order.
pub const FLIGHT_LOG_COLUMNS: [&str; 21] = [
    "t",
    "time_boot_ms",
    "state",
    "sp_x",
    "sp_y",
    "sp_z",
    "sp_vx",
    "sp_vy",
    "sp_vz",
    "sp_ax",
    "sp_ay",
    "sp_az",
    "sp_yaw",
    "pos_x",
    "pos_y",
    "pos_z",
    "vel_x",
    "vel_y",
    "vel_z",
    "err",
    "station",
];

/// One flight-log row. Everything in the **mission frame** (ENU metres, m/s, m/s², yaw in ENU
/// radians). Unknown values are NaN (written as empty fields, which pandas reads as NaN).
#[derive(Debug, Clone, PartialEq)]
pub struct FlightRow {
    /// Trajectory time, seconds (the vehicle's clock).
    pub t: f64,
    /// The vehicle's `time_boot_ms` the row belongs to.
    pub time_boot_ms: u32,
    /// State-machine state name (no commas, quotes or newlines).
    pub state: String,
    /// Setpoint position.
    pub sp_pos: Vector3<f64>,
    /// Setpoint velocity.
    pub sp_vel: Vector3<f64>,
    /// Setpoint acceleration.
    pub sp_acc: Vector3<f64>,
    /// Setpoint yaw (ENU radians).
    pub sp_yaw: f64,
    /// Measured position.
    pub pos: Vector3<f64>,
    /// Measured velocity.
    pub vel: Vector3<f64>,
    /// Tracking error, metres (|pos − sp_pos| unless the vehicle task defines otherwise).
    pub err: f64,
    /// Station index of the current waypoint, if patrolling.
    pub station: Option<usize>,
}

impl Default for FlightRow {
    fn default() -> Self {
        let nan3 = Vector3::from_element(f64::NAN);
        Self {
            t: 0.0,
            time_boot_ms: 0,
            state: String::new(),
            sp_pos: nan3,
            sp_vel: nan3,
            sp_acc: nan3,
            sp_yaw: f64::NAN,
            pos: nan3,
            vel: nan3,
            err: f64::NAN,
            station: None,
        }
    }
}

/// When a [`FlightLogWriter`] flushes to the OS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlushPolicy {
    /// After every `write_row` / `write_rows` call (default: a kill loses nothing written).
    EveryRow,
    /// When this long has passed since the last flush (cheaper for big fleets).
    Every(Duration),
}

/// Per-vehicle CSV flight-log writer. Flushes per its [`FlushPolicy`] and on drop.
#[derive(Debug)]
pub struct FlightLogWriter<W: Write = File> {
    out: BufWriter<W>,
    path: PathBuf,
    policy: FlushPolicy,
    last_flush: Instant,
    rows: u64,
    /// The line being formatted, reused so a row costs no allocation.
    line: String,
}

impl FlightLogWriter<File> {
    /// Creates (truncates) a CSV file and writes the header; flushes every row.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let f = File::create(path).map_err(io_err("create", path))?;
        Self::with_policy(f, path, FlushPolicy::EveryRow)
    }
}

fn push_f64(line: &mut String, v: f64) {
    use std::fmt::Write as _;
    line.push(',');
    if !v.is_nan() {
        let _ = write!(line, "{v}");
    }
}

impl<W: Write> FlightLogWriter<W> {
    /// Wraps any writer (`name` appears in errors) and writes the header.
    pub fn with_policy(
        w: W,
        name: impl AsRef<Path>,
        policy: FlushPolicy,
    ) -> Result<Self, RecordError> {
        let mut me = Self {
            out: BufWriter::new(w),
            path: name.as_ref().to_path_buf(),
            policy,
            last_flush: Instant::now(),
            rows: 0,
            line: String::with_capacity(256),
        };
        let header = FLIGHT_LOG_COLUMNS.join(",");
        writeln!(me.out, "{header}").map_err(io_err("write", &me.path))?;
        me.out.flush().map_err(io_err("write", &me.path))?;
        Ok(me)
    }

    fn format(row: &FlightRow, line: &mut String) -> Result<(), RecordError> {
        use std::fmt::Write as _;
        if row.state.contains([',', '"', '\n', '\r']) {
            return Err(RecordError::BadField(row.state.clone()));
        }
        line.clear();
        if !row.t.is_nan() {
            let _ = write!(line, "{}", row.t);
        }
        let _ = write!(line, ",{},{}", row.time_boot_ms, row.state);
        for v in [row.sp_pos, row.sp_vel, row.sp_acc] {
            for c in v.iter() {
                push_f64(line, *c);
            }
        }
        push_f64(line, row.sp_yaw);
        for v in [row.pos, row.vel] {
            for c in v.iter() {
                push_f64(line, *c);
            }
        }
        push_f64(line, row.err);
        line.push(',');
        if let Some(s) = row.station {
            let _ = write!(line, "{s}");
        }
        line.push('\n');
        Ok(())
    }

    /// Appends one row (then flushes per the policy).
    pub fn write_row(&mut self, row: &FlightRow) -> Result<(), RecordError> {
        self.write_rows(std::slice::from_ref(row))
    }

    /// Appends rows as one batch (then flushes per the policy).
    pub fn write_rows(&mut self, rows: &[FlightRow]) -> Result<(), RecordError> {
        for row in rows {
            Self::format(row, &mut self.line)?;
            self.out
                .write_all(self.line.as_bytes())
                .map_err(io_err("write", &self.path))?;
            self.rows += 1;
        }
        let due = match self.policy {
            FlushPolicy::EveryRow => true,
            FlushPolicy::Every(d) => self.last_flush.elapsed() >= d,
        };
        if due {
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes buffered rows to the OS.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.last_flush = Instant::now();
        self.out.flush().map_err(io_err("write", &self.path))
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes and returns the underlying writer.
    pub fn into_inner(self) -> Result<W, RecordError> {
        let path = self.path.clone();
        self.out
            .into_inner()
            .map_err(|e| io_err("write", &path)(e.into_error()))
    }
}

/// Reads a flight-log CSV written by [`FlightLogWriter`].
pub fn read_flight_log(path: impl AsRef<Path>) -> Result<Vec<FlightRow>, RecordError> {
    let path = path.as_ref();
    let f = File::open(path).map_err(io_err("open", path))?;
    parse_flight_log(BufReader::new(f), path)
}

/// A flight log read back, tolerating what a killed daemon leaves: a last row cut short.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightLogRead {
    /// The complete rows.
    pub rows: Vec<FlightRow>,
    /// The file ended inside a row (no newline after it): that row was left out. A daemon
    /// stopped cleanly always ends the file with a newline.
    pub torn_tail: bool,
}

/// Reads a flight log that may have been cut off mid-row (the daemon killed, the disk full):
/// every complete row, and whether a partial last row was left out. Any other problem is an
/// error, as in [`read_flight_log`].
pub fn read_flight_log_tolerant(path: impl AsRef<Path>) -> Result<FlightLogRead, RecordError> {
    let path = path.as_ref();
    let mut bytes = std::fs::read(path).map_err(io_err("read", path))?;
    let torn_tail = !bytes.is_empty() && !bytes.ends_with(b"\n");
    if torn_tail {
        let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        bytes.truncate(keep);
        if keep == 0 {
            // Not even the header is complete.
            return Err(RecordError::Csv {
                path: path.to_path_buf(),
                line: 1,
                reason: "the file ends inside the header".into(),
            });
        }
    }
    let rows = parse_flight_log(&bytes[..], path)?;
    Ok(FlightLogRead { rows, torn_tail })
}

/// Parses flight-log CSV text from any buffered reader (`name` appears in errors).
pub fn parse_flight_log(
    r: impl BufRead,
    name: impl AsRef<Path>,
) -> Result<Vec<FlightRow>, RecordError> {
    let path = name.as_ref();
    let csv_err = |line: usize, reason: String| RecordError::Csv {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut rows = Vec::new();
    let mut header_seen = false;
    for (i, line) in r.lines().enumerate() {
        let n = i + 1;
        let line = line.map_err(io_err("read", path))?;
        let line = line.trim_end_matches('\r');
        if !header_seen {
            let want = FLIGHT_LOG_COLUMNS.join(",");
            if line != want {
                return Err(csv_err(n, format!("header must be `{want}`")));
            }
            header_seen = true;
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != FLIGHT_LOG_COLUMNS.len() {
            return Err(csv_err(
                n,
                format!(
                    "{} fields, expected {}",
                    fields.len(),
                    FLIGHT_LOG_COLUMNS.len()
                ),
            ));
        }
        let num = |k: usize| -> Result<f64, RecordError> {
            let s = fields[k].trim();
            if s.is_empty() {
                return Ok(f64::NAN);
            }
            s.parse::<f64>().map_err(|_| {
                csv_err(
                    n,
                    format!("column {}: `{s}` is not a number", FLIGHT_LOG_COLUMNS[k]),
                )
            })
        };
        let v3 = |k: usize| -> Result<Vector3<f64>, RecordError> {
            Ok(Vector3::new(num(k)?, num(k + 1)?, num(k + 2)?))
        };
        let time_boot_ms = fields[1].trim().parse::<u32>().map_err(|_| {
            csv_err(
                n,
                format!("column time_boot_ms: `{}` is not a u32", fields[1]),
            )
        })?;
        let station = match fields[20].trim() {
            "" => None,
            s => Some(
                s.parse::<usize>()
                    .map_err(|_| csv_err(n, format!("column station: `{s}` is not an index")))?,
            ),
        };
        rows.push(FlightRow {
            t: num(0)?,
            time_boot_ms,
            state: fields[2].to_string(),
            sp_pos: v3(3)?,
            sp_vel: v3(6)?,
            sp_acc: v3(9)?,
            sp_yaw: num(12)?,
            pos: v3(13)?,
            vel: v3(16)?,
            err: num(19)?,
            station,
        });
    }
    if !header_seen {
        return Err(csv_err(1, "empty file (no header)".into()));
    }
    Ok(rows)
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
            state: "Patrol".into(),
            sp_pos: Vector3::new(f, -f, 30.0 + 0.1 * f),
            sp_vel: Vector3::new(1.0, 2.0, 3.0),
            sp_acc: Vector3::new(0.1, 1e-9, -0.3),
            sp_yaw: std::f64::consts::PI / 3.0,
            pos: Vector3::new(f + 0.01, -f, 30.0),
            vel: Vector3::new(1.0, 2.0, f64::NAN),
            err: 0.123_456_789,
            station: i.is_multiple_of(2).then_some(i),
        }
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
        assert!(text.starts_with("t,time_boot_ms,state,sp_x,sp_y,sp_z,sp_vx,sp_vy,sp_vz,sp_ax,sp_ay,sp_az,sp_yaw,pos_x,pos_y,pos_z,vel_x,vel_y,vel_z,err,station\n"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn flight_log_errors_name_the_line() {
        let header = FLIGHT_LOG_COLUMNS.join(",");
        let text = format!("{header}\n0,1,S,,,,,,,,,,,,,,,,,,\n0,x,S,,,,,,,,,,,,,,,,,,\n");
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
        let mut w =
            FlightLogWriter::with_policy(Vec::new(), "mem", FlushPolicy::EveryRow).expect("header");
        let bad = FlightRow {
            state: "a,b".into(),
            ..FlightRow::default()
        };
        assert!(matches!(w.write_row(&bad), Err(RecordError::BadField(_))));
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
        bytes.truncate(bytes.len() - 7); // killed while the last row was being written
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
