//! The per-vehicle CSV flight log

use super::*;
use crate::vehicle::State;

/// Column names of the per-vehicle flight log, in order.
pub const FLIGHT_LOG_COLUMNS: [&str; 30] = [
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
    "ff_c",
    "ff_tau",
    "ff_adv",
    "ff_ax",
    "ff_ay",
    "ff_az",
    "ff_vx",
    "ff_vy",
    "ff_vz",
];

/// Logs written before the feed-forward's columns have only the first 21, and before its
/// velocity columns the first 27; they are still read.
const LEGACY_COLUMNS: [usize; 2] = [21, 27];

/// One flight-log row. Everything in the **mission frame** (ENU metres, m/s, m/s², yaw in ENU
/// radians). Unknown values are NaN (written as empty fields, which pandas reads as NaN).
#[derive(Debug, Clone, PartialEq)]
pub struct FlightRow {
    /// Trajectory time, seconds (the vehicle's clock).
    pub t: f64,
    /// The vehicle's `time_boot_ms` the row belongs to.
    pub time_boot_ms: u32,
    /// The vehicle machine's state (written as its `Display` name: `Patrol`, `Paused(geofence)`).
    pub state: State,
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
    /// The adaptive feed-forward's learnt drag (1/s); the setpoint columns are the plan's.
    pub ff_drag: f64,
    /// Its learnt lag (s).
    pub ff_lag: f64,
    /// How far ahead of the plan the sent setpoint was sampled (s).
    pub ff_advance: f64,
    /// The acceleration sent minus the plan's (`sp_a*`).
    pub ff_acc: Vector3<f64>,
    /// The velocity sent minus the plan's (`sp_v*`): the time advance and the drift.
    pub ff_vel: Vector3<f64>,
}

impl Default for FlightRow {
    fn default() -> Self {
        let nan3 = Vector3::from_element(f64::NAN);
        Self {
            t: 0.0,
            time_boot_ms: 0,
            state: State::Discovering,
            sp_pos: nan3,
            sp_vel: nan3,
            sp_acc: nan3,
            sp_yaw: f64::NAN,
            pos: nan3,
            vel: nan3,
            err: f64::NAN,
            station: None,
            ff_drag: f64::NAN,
            ff_lag: f64::NAN,
            ff_advance: f64::NAN,
            ff_acc: nan3,
            ff_vel: nan3,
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

pub(super) fn push_f64(line: &mut String, v: f64) {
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
        for v in [row.ff_drag, row.ff_lag, row.ff_advance] {
            push_f64(line, v);
        }
        for c in row.ff_acc.iter().chain(row.ff_vel.iter()) {
            push_f64(line, *c);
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
    let names = StateNames::new();
    let mut rows = Vec::new();
    let mut header_seen = false;
    // Columns in this file: all, or the first LEGACY_COLUMNS of a log written before the
    // feed-forward's columns (those then read as NaN).
    let mut columns = FLIGHT_LOG_COLUMNS.len();
    for (i, line) in r.lines().enumerate() {
        let n = i + 1;
        let line = line.map_err(io_err("read", path))?;
        let line = line.trim_end_matches('\r');
        if !header_seen {
            let want = FLIGHT_LOG_COLUMNS.join(",");
            if let Some(&k) = LEGACY_COLUMNS
                .iter()
                .find(|&&k| line == FLIGHT_LOG_COLUMNS[..k].join(","))
            {
                columns = k;
            } else if line != want {
                return Err(csv_err(n, format!("header must be `{want}`")));
            }
            header_seen = true;
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != columns {
            return Err(csv_err(
                n,
                format!("{} fields, expected {}", fields.len(), columns),
            ));
        }
        let num = |k: usize| -> Result<f64, RecordError> {
            let Some(s) = fields.get(k).map(|s| s.trim()) else {
                return Ok(f64::NAN); // a column the file predates
            };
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
        let state = names.parse(fields[2]).ok_or_else(|| {
            csv_err(
                n,
                format!(
                    "column state: `{}` is not a state of the vehicle machine",
                    fields[2]
                ),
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
            state,
            sp_pos: v3(3)?,
            sp_vel: v3(6)?,
            sp_acc: v3(9)?,
            sp_yaw: num(12)?,
            pos: v3(13)?,
            vel: v3(16)?,
            err: num(19)?,
            station,
            ff_drag: num(21)?,
            ff_lag: num(22)?,
            ff_advance: num(23)?,
            ff_acc: v3(24)?,
            ff_vel: v3(27)?,
        });
    }
    if !header_seen {
        return Err(csv_err(1, "empty file (no header)".into()));
    }
    Ok(rows)
}

/// The state a log names (`Patrol`, `Paused(geofence)`, `Ending(rtl)`): the inverse of
/// `State`'s `Display`, which writes the column.
pub fn parse_state(name: &str) -> Option<State> {
    State::ALL.into_iter().find(|s| s.to_string() == name)
}

/// The state names, made once per log read.
struct StateNames(Vec<(String, State)>);

impl StateNames {
    fn new() -> Self {
        StateNames(State::ALL.into_iter().map(|s| (s.to_string(), s)).collect())
    }

    fn parse(&self, name: &str) -> Option<State> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, s)| *s)
    }
}
