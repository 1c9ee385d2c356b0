//! `hyperpatrol report DIR`: metrics and pictures from a flight's log directory.
//!
//! # The log directory
//!
//! The daemon (`hyperpatrol run MISSION --log-dir DIR`) writes, and this module reads:
//!
//! | file | constant / function | content |
//! |---|---|---|
//! | `DIR/mission.toml` | [`MISSION_FILE`] | a copy of the mission flown |
//! | `DIR/vehicle-<sysid>.csv` | [`vehicle_log_file`] | per-vehicle flight log ([`crate::record`]) |
//! | `DIR/traffic.tlog` | [`TLOG_FILE`] | all MAVLink traffic (optional for the report) |
//! | `DIR/truth.csv` | [`TRUTH_FILE`] | simulator ground truth (`hyperpatrol-sim --record`, optional) |
//!
//! When two vehicles of a mission share a system id (on different links) their logs are named
//! `vehicle-<sysid>-<i>.csv` instead, `i` the 0-based position in the mission's vehicle list.
//! The report writes its pictures into the same directory (`paths-3d`, `paths-xy`, `paths-xz`,
//! `tracking-error`, each `.svg` and `.png`), and with `--html` the flight as one page
//! (`report.html`, see `html`).
//!
//! # Clocks
//!
//! Flight-log rows are put on each vehicle's **boot clock** (`time_boot_ms`), which always
//! advances (the trajectory time `t` stands still outside the patrol). For fleet metrics the
//! vehicles must share a clock: when `traffic.tlog` holds position/attitude messages of every
//! vehicle, each boot clock is mapped to the tlog's wall clock (offset = the smallest
//! `recorded_at − time_boot_ms` seen); otherwise the boot clocks are taken as one clock, which is
//! exact in the simulator (every simulated vehicle boots at simulation time 0, and the truth
//! file's `t` is that same clock). The report says which clock it used.
//!
//! # Metrics
//!
//! * **Tracking error** (patrol rows only): RMS, max and mean of the flight log's `err` column;
//!   when `truth.csv` is present, also of `|truth(t) − setpoint(t)|` with truth converted from
//!   NED-from-the-vehicle's-home to mission ENU with the mission's `vehicle.home`. The report
//!   prefers truth when it has it and names the source.
//! * **Durations**: time per state (each row's interval to the next row is charged to its state),
//!   patrol time, and total logged time.
//! * **Stations visited**: distinct `station` values recorded while patrolling, out of
//!   `contour.steps`.
//! * **Separation**: every vehicle's position track (truth when present, else the flight log's
//!   measured position) is linearly interpolated on one common time grid (default 0.05 s;
//!   gaps over 1 s are not bridged) and the smallest pairwise distance is reported with its time
//!   and pair, against `safety.min_separation`.
//! * **Coverage of the surveillance band.** The band is cut into cells: for every station `s`
//!   of the contour, a `G × G` grid over the plane of its frame `(E1[s], E2[s])`. A point `p` is
//!   assigned to the station whose position `P[s]` is nearest (Euclidean), and its offset is
//!   projected and divided by the scale: `a = (p − P[s])·E1[s] / S`, `b = (p − P[s])·E2[s] / S`
//!   (map units: `a` carries the map's `q`, `b` its `x`, as in the embedding). The grid spans
//!   the bounding box in `(a, b)` of every planned patrol setpoint of the fleet, so the plan
//!   reaches every edge. Coverage = cells holding at least one flown patrol position / all
//!   `steps · G²` cells, per vehicle and for the fleet (union). The same number for the
//!   setpoints (the "planned" coverage) is the best the flown coverage can be. Points outside the
//!   extent are counted, not binned. Between stations the trajectory is in no station's plane:
//!   the contour's bend shows there as an inward `a` offset of about `R·(1 − cos(Δθ/2))/S`
//!   (R the radius, Δθ the angle between stations), small for the usual station spacing.
//! * **Geofence**: setpoints (and, separately, flown positions) outside the mission's fence
//!   (`max_radius` round the axis, `min_alt..max_alt`).

mod html;
mod metrics;
mod plots;
mod price;
pub use price::{keepout_price, KeepoutPrice};
mod sources;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Serialize;
use thiserror::Error;

use crate::contour::Station;
use crate::mission::Mission;
use crate::record::{read_flight_log_tolerant, FlightRow, RecordError};

pub use metrics::{
    boot_s, coverage, error_stats, is_patrol, min_separation, state_durations, station_changes,
    stations_visited, total_duration, tracking_stats, truth_tracking_stats, Band, BandError,
    BandPoint, CellSet, Coverage, ErrorStats, Fence, Interpolator, Separation, Track,
};
pub use plots::{write_plots, PlotData, VehicleSeries, PLOT_NAMES};
pub use sources::{
    parse_truth, read_clock_pairs, read_truth, truth_to_mission, ClockFit, ClockPairs, TruthTracks,
    TRUTH_COLUMNS,
};

mod compute;
mod load;
mod text;

pub use compute::{analyze, plot_data};
pub use load::load_logs;

/// An owned [`Track`].
pub type TrackBuf = Vec<(f64, Vector3<f64>)>;

/// The mission copy in a log directory.
pub const MISSION_FILE: &str = "mission.toml";
/// All MAVLink traffic of the flight.
pub const TLOG_FILE: &str = "traffic.tlog";
/// Simulator ground truth, when the flight was simulated.
pub const TRUTH_FILE: &str = "truth.csv";
/// Written by the daemon once everything else is flushed at a clean stop (signal, duration,
/// fleet done): a log directory without it was cut short (the daemon killed, crashed, or the
/// machine lost power).
pub const END_FILE: &str = "run-end.txt";

/// The flight logs' file names are the recorder's (`record::vehicle_log_file`).
pub use crate::record::vehicle_log_file;

/// Errors of the report. Bad logs are errors naming the file (and line), never panics.
#[derive(Debug, Error)]
pub enum ReportError {
    /// A file the report needs is not there.
    #[error("{what} not found: {}", path.display())]
    Missing {
        /// What the file is ("log directory", "mission", "flight log").
        what: &'static str,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// Reading a file failed.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A flight log or tlog could not be read (names the file and line or byte).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A row of a CSV (truth) is malformed.
    #[error("{}:{line}: {reason}", path.display())]
    BadRow {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A log holds no data rows.
    #[error("{}: no data rows", path.display())]
    EmptyLog {
        /// The file.
        path: PathBuf,
    },
    /// The mission copy is invalid.
    #[error("{}: invalid mission:\n{reason}", path.display())]
    Mission {
        /// The file.
        path: PathBuf,
        /// Every problem, one per line.
        reason: String,
    },
    /// Report options out of range.
    #[error("bad report option: {0}")]
    Options(String),
    /// A picture could not be drawn or written.
    #[error("cannot draw {}: {reason}", path.display())]
    Plot {
        /// The picture file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// What the report needs of the mission (kept apart from the mission schema so that the math
/// can be run on hand-made data).
#[derive(Debug, Clone)]
pub struct MissionInfo {
    /// Mission name.
    pub name: String,
    /// `safety.min_separation`, m.
    pub min_separation: f64,
    /// The geofence.
    pub fence: Fence,
    /// `contour.steps`.
    pub steps: usize,
    /// Waypoints of one bounce cycle (or lap).
    pub cycle_len: usize,
    /// `map.scale`, S.
    pub scale: f64,
    /// The contour's stations.
    pub stations: Vec<Station>,
    /// The fleet in mission order.
    pub vehicles: Vec<MissionVehicle>,
    /// `[[keepout]]` volumes.
    pub keepouts: Vec<crate::keepout::Keepout>,
    /// What they cost in planned coverage (`None` without keep-outs; `Err`: why it could
    /// not be computed).
    pub keepout_price: Option<Result<KeepoutPrice, String>>,
}

impl MissionInfo {
    /// What the report needs of a validated mission.
    pub fn from_mission(m: &Mission) -> Result<Self, String> {
        let stations = m.stations().map_err(|e| e.to_string())?;
        Ok(Self {
            name: m.name.clone(),
            min_separation: m.safety.min_separation,
            fence: Fence {
                max_radius: m.safety.max_radius,
                min_alt: m.safety.min_alt,
                max_alt: m.safety.max_alt,
            },
            steps: m.steps,
            cycle_len: m.cycle_len(),
            scale: m.map.scale,
            stations,
            vehicles: m
                .vehicles
                .iter()
                .map(|v| MissionVehicle {
                    id: v.id.0,
                    home: v.home,
                })
                .collect(),
            keepouts: m.keepouts.clone(),
            keepout_price: keepout_price(m, ReportOptions::default().grid).transpose(),
        })
    }

    /// Parses and validates mission TOML (every problem, one per line, on failure).
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let m = Mission::from_toml_str(text).map_err(|e| e.to_string())?;
        Self::from_mission(&m)
    }
}

/// One vehicle as the mission lists it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionVehicle {
    /// MAVLink system id.
    pub id: u8,
    /// Home (local NED origin) in mission ENU; `None` with a global origin.
    pub home: Option<Vector3<f64>>,
}

/// Tunables of the analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// Cells per side of each station's coverage grid (G).
    pub grid: usize,
    /// Step of the common time grid for separation, s.
    pub dt: f64,
    /// Samples further apart than this are not interpolated across, s.
    pub max_gap: f64,
    /// Write the pictures.
    pub plots: bool,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            grid: 8,
            dt: 0.05,
            max_gap: 1.0,
            plots: true,
        }
    }
}

/// Which clock the fleet metrics use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Every vehicle's `time_boot_ms` taken as one clock (exact in the simulator).
    Boot,
    /// Boot clocks aligned by the tlog's wall clock: vehicle seconds from the earliest boot
    /// ([`FleetReport::wall`] tells them as a time of day).
    Wall,
}

/// Where a tracking error or a position comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Simulator ground truth.
    Truth,
    /// The flight log (the daemon's view of the vehicle's telemetry).
    FlightLog,
}

impl Source {
    fn label(self) -> &'static str {
        match self {
            Source::Truth => "ground truth",
            Source::FlightLog => "flight log",
        }
    }
}

/// Metrics of one vehicle.
#[derive(Debug, Clone, Serialize)]
pub struct VehicleReport {
    /// System id.
    pub id: u8,
    /// The flight log read.
    pub log: PathBuf,
    /// Data rows.
    pub rows: usize,
    /// The source of `tracking` and of the positions used for separation and coverage.
    pub source: Source,
    /// Tracking error from the preferred source (patrol rows).
    pub tracking: Option<ErrorStats>,
    /// From the flight log's `err` column.
    pub tracking_log: Option<ErrorStats>,
    /// From ground truth vs setpoint, when truth is present.
    pub tracking_truth: Option<ErrorStats>,
    /// Seconds in the patrol state.
    pub patrol_s: f64,
    /// Seconds from the first row to the last.
    pub total_s: f64,
    /// Seconds per state.
    pub states: BTreeMap<String, f64>,
    /// Distinct stations visited while patrolling.
    pub stations_visited: usize,
    /// Bounce cycles flown: the patrol's station changes (one per waypoint passed) over the
    /// waypoints of a cycle.
    pub cycles_flown: f64,
    /// Stations of the contour.
    pub steps: usize,
    /// Coverage of the band by the flown patrol positions.
    pub coverage: Option<Coverage>,
    /// Coverage by the patrol setpoints.
    pub planned_coverage: Option<Coverage>,
    /// Setpoints outside the geofence.
    pub setpoints_outside_fence: usize,
    /// Flown positions outside the geofence.
    pub positions_outside_fence: usize,
    /// Setpoints within a keep-out's margin.
    pub keepout_setpoints: usize,
    /// Flown positions within a keep-out's margin.
    pub keepout_positions: usize,
    /// The flown position nearest to a keep-out: its name and the distance to its volume (m).
    pub keepout_closest: Option<(String, f64)>,
}

/// Fleet-wide metrics.
#[derive(Debug, Clone, Serialize)]
pub struct FleetReport {
    /// The clock of `separation.t`.
    pub clock: Clock,
    /// With [`Clock::Wall`]: the fleet clock against the wall clock (`wall.wall(t)` is Unix
    /// time of fleet time `t`).
    pub wall: Option<ClockFit>,
    /// The first position sample of any vehicle on that clock (mission time 0 of the text).
    pub start: Option<f64>,
    /// Closest approach of two vehicles (system ids), if two vehicles overlap in time.
    pub separation: Option<Separation<u8>>,
    /// `safety.min_separation`.
    pub required_separation: f64,
    /// Whether the closest approach respects it.
    pub separation_ok: Option<bool>,
    /// Union coverage of the fleet's flown patrol positions.
    pub coverage: Option<Coverage>,
    /// Union coverage of the fleet's patrol setpoints.
    pub planned_coverage: Option<Coverage>,
    /// Coverage grid: cells per side, and the extent along E1 (`a`) and E2 (`b`), map units.
    pub grid: usize,
    pub extent_a: Option<(f64, f64)>,
    pub extent_b: Option<(f64, f64)>,
    /// Setpoints outside the geofence, all vehicles.
    pub setpoints_outside_fence: usize,
    /// What the keep-outs cost in planned coverage.
    pub keepout_price: Option<KeepoutPrice>,
}

/// Everything `report` computes.
#[derive(Debug, Clone, Serialize)]
pub struct FlightReport {
    /// The log directory.
    pub dir: PathBuf,
    /// Mission name.
    pub mission: String,
    pub vehicles: Vec<VehicleReport>,
    pub fleet: FleetReport,
    /// Pictures written.
    pub plots: Vec<PathBuf>,
    /// Things the reader should know (missing logs, ignored truth, a corrupt tlog tail).
    pub notes: Vec<String>,
}

/// One vehicle's logs, loaded.
#[derive(Debug, Clone)]
pub struct VehicleLog {
    /// The mission's entry.
    pub vehicle: MissionVehicle,
    /// Where the log was read from.
    pub path: PathBuf,
    pub rows: Vec<FlightRow>,
    /// Ground truth in mission ENU on the boot clock, when available.
    pub truth: Option<TrackBuf>,
    /// The boot clock against the tlog's wall clock, when the tlog times every vehicle.
    pub clock: Option<ClockFit>,
}

/// A log directory's files.
#[derive(Debug, Clone)]
pub struct LogDir {
    dir: PathBuf,
}

impl LogDir {
    /// Opens a log directory (it must exist and hold the mission copy).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, ReportError> {
        let dir = dir.as_ref().to_path_buf();
        if !dir.is_dir() {
            return Err(ReportError::Missing {
                what: "log directory",
                path: dir,
            });
        }
        let me = Self { dir };
        if !me.mission().is_file() {
            return Err(ReportError::Missing {
                what: "mission copy",
                path: me.mission(),
            });
        }
        Ok(me)
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `mission.toml`.
    pub fn mission(&self) -> PathBuf {
        self.dir.join(MISSION_FILE)
    }

    /// `traffic.tlog`.
    pub fn tlog(&self) -> PathBuf {
        self.dir.join(TLOG_FILE)
    }

    /// `truth.csv`.
    pub fn truth(&self) -> PathBuf {
        self.dir.join(TRUTH_FILE)
    }

    /// Flight log of vehicle `index` of a fleet with these ids.
    pub fn vehicle_log(&self, ids: &[u8], index: usize) -> PathBuf {
        self.dir.join(vehicle_log_file(ids, index))
    }
}

/// Loads the mission copy of a log directory.
pub fn load_mission(path: &Path) -> Result<MissionInfo, ReportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    MissionInfo::from_toml(&text).map_err(|reason| ReportError::Mission {
        path: path.to_path_buf(),
        reason,
    })
}

/// Analyses a log directory with the default options (pictures included).
pub fn analyze_dir(dir: impl AsRef<Path>) -> Result<FlightReport, ReportError> {
    analyze_dir_with(dir, &ReportOptions::default())
}

/// Analyses a log directory: reads the mission copy, every vehicle's flight log, the truth and
/// the tlog when present; computes the metrics; writes the pictures if asked.
pub fn analyze_dir_with(
    dir: impl AsRef<Path>,
    opts: &ReportOptions,
) -> Result<FlightReport, ReportError> {
    let ld = LogDir::open(dir)?;
    let mission = load_mission(&ld.mission())?;
    let mut notes = Vec::new();
    let logs = load_logs(&ld, &mission, &mut notes)?;
    let mut report = analyze(&mission, &logs, opts, &mut notes)?;
    report.dir = ld.dir().to_path_buf();
    if opts.plots {
        report.plots = write_plots(ld.dir(), &plot_data(&mission, &logs, &report))?;
    }
    report.notes = notes;
    Ok(report)
}

/// Arguments of `hyperpatrol report`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// Log directory written by `hyperpatrol run --log-dir`.
    pub dir: PathBuf,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Do not write the pictures.
    #[arg(long)]
    pub no_plots: bool,
    /// Coverage cells per side of each station's grid.
    #[arg(long, default_value_t = 8)]
    pub grid: usize,
    /// Also write DIR/report.html: the flight's picture as one self-contained page (top and
    /// side view, tracking error over time; hover shows time, state, station and error).
    #[arg(long)]
    pub html: bool,
}

/// Runs `hyperpatrol report`: analyses the directory and prints the report to stdout.
pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let opts = ReportOptions {
        grid: args.grid,
        plots: !args.no_plots,
        ..ReportOptions::default()
    };
    let report = analyze_dir_with(&args.dir, &opts)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.to_text());
    }
    if args.html {
        let page = html::write(&args.dir)?;
        // On stderr with --json, so that stdout stays one JSON document.
        if args.json {
            eprintln!("html: {}", page.display());
        } else {
            println!("html: {}", page.display());
        }
    }
    Ok(())
}
