//! `hyperpatrol run MISSION`: the daemon's async entry point, and the glue between the
//! planner, the fleet supervisor, the link hub and the recorder.
//!
//! [`run`] validates nothing itself (the caller hands it a [`LoadedMission`], which only
//! exists for a mission that passed `check`), opens the log directory, the links and the
//! recorder, prints one readiness line per bound endpoint and then `ready`, and drives
//! [`crate::daemon::run_fleet`] until a signal, `--duration`, or (with `exit_when_done`)
//! the end of every vehicle's patrol.
//!
//! The glue lives here because it is the one place that knows both sides:
//! [`crate::plan::Plan`] as a [`Trajectory`], [`PlanReplanner`] over
//! [`crate::plan::plan_vehicle`], and [`LogSink`] writing the fleet's rows through
//! [`crate::record::FlightLogWriter`] in the layout [`crate::report`] reads.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{oneshot, watch};

use crate::contour::Station;
use crate::daemon::{
    self, DaemonComponent, DaemonError, Fleet, FleetSink, Replanner, Settings, DAEMON_COMPONENT,
};
use crate::link::{self, Endpoint, EndpointSpec, Hub, HubConfig, LinkError};
use crate::mission::{self, Mission, MissionErrors, Validated};
use crate::plan::{self, Plan, PlanInputs};
use crate::record::{FlightLogWriter, FlightRow, FlushPolicy, RecordError, TlogRecorder};
use crate::report::{vehicle_log_file, END_FILE, MISSION_FILE, TLOG_FILE};
use crate::vehicle::{
    frames::GeoPoint, EndAction, Origin, SafetyLimits, SharedTrajectory, State, SystemId, TrackRow,
    TrajSample, Trajectory, VehicleConfig, VehicleEvent, VehicleMachine,
};

/// How long the tracking error may exceed its bound before the vehicle holds (vehicle s).
/// Not a mission field: long enough to ride out a gust, short enough to stop a runaway.
pub const TRACKING_GRACE_S: f64 = 2.0;

/// Flight logs are flushed to the OS at least this often (and at shutdown): with [`ROW_BATCH`]
/// this bounds what a `kill -9` loses to under 0.5 s of rows.
const LOG_FLUSH: Duration = Duration::from_millis(200);

// ---------------------------------------------------------------------------------------------
// Glue: the plan as the vehicle machine's trajectory.

impl Trajectory for Plan {
    fn sample(&self, t: f64) -> TrajSample {
        let s = Plan::sample(self, t);
        TrajSample {
            pos: s.pos,
            vel: s.vel,
            acc: s.acc,
            yaw: s.yaw,
        }
    }

    fn duration(&self) -> f64 {
        Plan::duration(self)
    }
}

/// The plans the recorder looks stations up in, by vehicle (updated on re-plans).
type PlanTable = Arc<Mutex<BTreeMap<SystemId, Arc<Plan>>>>;

/// Re-plans a vehicle with new HP_SCALE / HP_SPEED / HP_YAW_MODE through
/// [`plan::plan_vehicle`], from the mission it was first planned from.
#[derive(Debug)]
pub struct PlanReplanner {
    mission: Mission,
    stations: Vec<Station>,
    plans: PlanTable,
}

impl PlanReplanner {
    fn new(mission: &Mission, plans: PlanTable) -> Result<Self, RunError> {
        let stations = mission
            .stations()
            .map_err(|e| RunError::Plan(e.to_string()))?;
        Ok(Self {
            mission: mission.clone(),
            stations,
            plans,
        })
    }
}

fn yaw_for(settings: &Settings, mission: mission::YawMode) -> mission::YawMode {
    match settings.yaw_mode {
        daemon::YawMode::FaceAxis => mission::YawMode::FaceAxis,
        daemon::YawMode::AlongTrack => mission::YawMode::AlongTrack,
        daemon::YawMode::Fixed => match mission {
            mission::YawMode::Fixed(y) => mission::YawMode::Fixed(y),
            _ => mission::YawMode::Fixed(0.0),
        },
    }
}

impl Replanner for PlanReplanner {
    fn replan(&self, sysid: SystemId, settings: &Settings) -> Result<SharedTrajectory, String> {
        let i = self
            .mission
            .vehicles
            .iter()
            .position(|v| v.id.0 == sysid.0)
            .ok_or_else(|| format!("no vehicle {} in the mission", sysid.0))?;
        let mut inp = PlanInputs::for_vehicle(&self.mission, &self.stations, i);
        inp.scale = settings.scale;
        inp.timing.limits.cruise_speed = settings.speed.min(inp.timing.limits.max_speed);
        inp.yaw = yaw_for(settings, self.mission.stream.yaw);
        let p = Arc::new(plan::plan_vehicle(&inp).map_err(|e| e.to_string())?);
        if let Ok(mut t) = self.plans.lock() {
            t.insert(sysid, p.clone());
        }
        Ok(p)
    }
}

// ---------------------------------------------------------------------------------------------
// Progress and outcome.

/// One vehicle as the run sees it (for progress lines and results).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleStatus {
    /// System id.
    pub sysid: u8,
    /// Current state.
    pub state: State,
    /// Trajectory time of the last setpoint, s.
    pub plan_time: f64,
    /// Duration of the plan, s.
    pub duration: f64,
    /// Latest tracking error, m.
    pub tracking_error: Option<f64>,
}

impl VehicleStatus {
    /// Patrol progress, 0..=1.
    pub fn progress(&self) -> f64 {
        if self.duration > 0.0 {
            (self.plan_time / self.duration).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// The whole fleet's status, published on every row and event.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FleetStatus {
    /// By vehicle, in mission order.
    pub vehicles: Vec<VehicleStatus>,
    /// Set once every vehicle has reached a terminal state (Done or Failed).
    pub finished: Option<Finish>,
}

/// How the fleet ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    /// Every vehicle confirmed its end action.
    Done,
    /// At least one vehicle failed (arming, takeoff, end action).
    Failed,
    /// None failed, but at least one left the daemon's control (a pilot or a failsafe changed
    /// its mode) and nobody started it again.
    Abandoned,
}

/// Why the run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT / SIGTERM.
    Signal,
    /// `--duration` elapsed.
    Duration,
    /// Every vehicle finished (with `exit_when_done`).
    Finished(Finish),
    /// The caller's stop future resolved.
    Requested,
}

/// What [`run`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    /// Why it stopped.
    pub reason: StopReason,
    /// The last status before the daemon released the vehicles.
    pub status: FleetStatus,
    /// Counts of the run loop.
    pub summary: daemon::RunSummary,
    /// Frames written to the tlog (0 without a log dir).
    pub tlog_frames: u64,
}

// ---------------------------------------------------------------------------------------------
// The recorder sink.

/// What the flight-log thread is asked to do.
enum LogMsg {
    Rows(Vec<(SystemId, FlightRow)>),
    Flush(std::sync::mpsc::Sender<Result<(), String>>),
}

/// Rows are handed to the flight-log thread in batches at least this far apart (and at
/// shutdown): one channel send and one thread wake-up per batch, not per setpoint.
const ROW_BATCH: Duration = Duration::from_millis(50);

/// Progress (trajectory time, tracking error) is published at most this often; state
/// changes at once. Every publish clones the fleet's status and wakes its watchers.
const STATUS_EVERY: Duration = Duration::from_millis(100);

/// The per-vehicle CSV writers on a thread of their own: file writes can block for a long
/// time when the disk is busy, and the fleet loop must never miss a setpoint for that.
struct LogThread {
    tx: std::sync::mpsc::Sender<LogMsg>,
    failed: Arc<Mutex<Option<String>>>,
}

impl LogThread {
    fn start(mut writers: BTreeMap<SystemId, FlightLogWriter>) -> Result<Self, RunError> {
        let (tx, rx) = std::sync::mpsc::channel::<LogMsg>();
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
            })
            .map_err(|e| RunError::LogDir {
                path: PathBuf::from("."),
                reason: format!("cannot start the flight-log thread: {e}"),
            })?;
        Ok(Self { tx, failed })
    }

    fn error(&self) -> Option<String> {
        self.failed.lock().ok().and_then(|g| g.clone())
    }
}

/// Writes the fleet's rows as per-vehicle flight logs and publishes the fleet's status.
/// Rows are batched ([`ROW_BATCH`]) and progress is published at most every
/// [`STATUS_EVERY`]; [`FleetSink::flush`] (shutdown, SIGTERM) hands on everything pending.
struct LogSink {
    logs: Option<LogThread>,
    plans: PlanTable,
    index: BTreeMap<SystemId, usize>,
    status: FleetStatus,
    tx: watch::Sender<FleetStatus>,
    /// Rows not yet handed to the flight-log thread.
    pending: Vec<(SystemId, FlightRow)>,
    last_batch: Instant,
    /// The tlog recorder, to hear of its failure.
    tlog: Option<crate::record::TlogSink>,
    /// A recording failure was reported (it is reported once).
    alerted: bool,
    /// The status changed since it was last published; `urgent`: a state changed.
    dirty: bool,
    urgent: bool,
    last_publish: Instant,
}

/// States the daemon leaves only on an operator's command: with `exit_when_done`, a fleet whose
/// every vehicle is in one of them has nothing more to do.
fn is_terminal(s: State) -> bool {
    matches!(
        s,
        State::Done | State::Failed | State::PilotOverride | State::Interrupted
    )
}

impl LogSink {
    fn new(
        logs: Option<LogThread>,
        plans: PlanTable,
        index: BTreeMap<SystemId, usize>,
        status: FleetStatus,
        tx: watch::Sender<FleetStatus>,
    ) -> Self {
        let now = Instant::now();
        Self {
            logs,
            plans,
            index,
            status,
            tx,
            pending: Vec::new(),
            last_batch: now,
            tlog: None,
            alerted: false,
            dirty: false,
            urgent: false,
            last_publish: now,
        }
    }

    /// Hands the pending rows to the flight-log thread. A failed write (disk full, directory
    /// gone) is not an error of the flight: [`FleetSink::alert`] reports it and the patrol
    /// flies on.
    fn send_rows(&mut self) -> Result<(), DaemonError> {
        let Some(logs) = &self.logs else {
            return Ok(());
        };
        self.last_batch = Instant::now();
        if self.pending.is_empty() {
            return Ok(());
        }
        let rows = std::mem::take(&mut self.pending);
        logs.tx
            .send(LogMsg::Rows(rows))
            .map_err(|_| DaemonError::Record("the flight-log thread stopped".into()))
    }

    fn vehicle(&mut self, id: SystemId) -> Option<&mut VehicleStatus> {
        let i = *self.index.get(&id)?;
        self.status.vehicles.get_mut(i)
    }

    fn publish(&mut self) {
        let states = || self.status.vehicles.iter().map(|v| v.state);
        self.status.finished = if !states().all(is_terminal) {
            None
        } else if states().any(|s| s == State::Failed) {
            Some(Finish::Failed)
        } else if states().any(|s| s != State::Done) {
            Some(Finish::Abandoned)
        } else {
            Some(Finish::Done)
        };
        self.tx.send_replace(self.status.clone());
        self.dirty = false;
        self.urgent = false;
        self.last_publish = Instant::now();
    }
}

impl FleetSink for LogSink {
    fn row(&mut self, vehicle: SystemId, row: &TrackRow) -> Result<(), DaemonError> {
        if self.logs.is_some() {
            // Only the flight log needs the station (the plan is sampled again for it).
            let station = if row.state == State::Patrol {
                self.plans
                    .lock()
                    .ok()
                    .and_then(|t| t.get(&vehicle).map(|p| p.sample(row.plan_time).station))
            } else {
                None
            };
            let nan3 = nalgebra::Vector3::from_element(f64::NAN);
            let fr = FlightRow {
                t: row.plan_time,
                time_boot_ms: (row.vehicle_time * 1000.0)
                    .round()
                    .clamp(0.0, u32::MAX as f64) as u32,
                state: row.state.to_string(),
                sp_pos: row.setpoint.pos,
                sp_vel: row.setpoint.vel,
                sp_acc: row.setpoint.acc,
                sp_yaw: row.setpoint.yaw,
                pos: row.position.unwrap_or(nan3),
                vel: nan3,
                err: row.tracking_error.unwrap_or(f64::NAN),
                station,
            };
            self.pending.push((vehicle, fr));
        }
        if let Some(v) = self.vehicle(vehicle) {
            let changed = v.state != row.state;
            v.state = row.state;
            v.plan_time = row.plan_time;
            v.tracking_error = row.tracking_error;
            self.urgent |= changed;
            self.dirty = true;
        }
        Ok(())
    }

    fn batch_done(&mut self) -> Result<(), DaemonError> {
        if self.logs.is_some() && self.last_batch.elapsed() >= ROW_BATCH {
            self.send_rows()?;
        }
        if self.dirty && (self.urgent || self.last_publish.elapsed() >= STATUS_EVERY) {
            self.publish();
        }
        Ok(())
    }

    fn event(&mut self, vehicle: SystemId, event: &VehicleEvent) -> Result<(), DaemonError> {
        match event {
            VehicleEvent::Transition {
                from, to, reason, ..
            } => {
                tracing::info!(vehicle = vehicle.0, %from, %to, %reason, "transition");
                if let Some(v) = self.vehicle(vehicle) {
                    v.state = *to;
                }
                self.publish();
            }
            VehicleEvent::Notice { text, .. } => {
                tracing::info!(vehicle = vehicle.0, %text, "notice");
            }
            VehicleEvent::AutopilotText { text, .. } => {
                tracing::info!(vehicle = vehicle.0, %text, "autopilot");
            }
        }
        Ok(())
    }

    fn alert(&mut self) -> Option<String> {
        if self.alerted {
            return None;
        }
        let flight = self.logs.as_ref().and_then(LogThread::error);
        let tlog = self.tlog.as_ref().and_then(crate::record::TlogSink::failed);
        let e = flight.or(tlog)?;
        self.alerted = true;
        tracing::error!(error = %e, "logging failed; the flight goes on unrecorded");
        Some(format!("hyperpatrol: logging failed: {e}"))
    }

    fn flush(&mut self) -> Result<(), DaemonError> {
        if self.dirty {
            self.publish();
        }
        self.send_rows()?;
        let Some(logs) = &self.logs else {
            return Ok(());
        };
        let (tx, rx) = std::sync::mpsc::channel();
        if logs.tx.send(LogMsg::Flush(tx)).is_err() {
            return Err(DaemonError::Record("the flight-log thread stopped".into()));
        }
        // Only at shutdown: waiting here delays nothing that matters.
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(DaemonError::Record(e)),
            Err(_) => return Err(DaemonError::Record("the flight-log thread stopped".into())),
        }
        match logs.error() {
            Some(e) => Err(DaemonError::Record(e)),
            None => Ok(()),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The run.

/// A mission that passed `check`, with the text it came from (copied into the log dir).
#[derive(Debug, Clone)]
pub struct LoadedMission {
    /// The TOML text.
    pub text: String,
    /// The validated mission and its plans.
    pub validated: Validated,
}

impl LoadedMission {
    /// Validates mission text (`check` semantics).
    pub fn from_toml(text: &str) -> Result<Self, MissionErrors> {
        let validated = mission::validate(text)?;
        Ok(Self {
            text: text.to_string(),
            validated,
        })
    }
}

/// Role of an opened endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Towards the vehicles.
    Vehicle,
    /// Towards a ground station.
    Gcs,
}

/// One opened endpoint, as announced on stdout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BoundEndpoint {
    /// Vehicle or GCS side.
    pub role: Role,
    /// Hub link index.
    pub link: u16,
    /// Kind (`udpin`, `udpout`, `tcpin`, `tcpout`, `serial`).
    pub kind: &'static str,
    /// Bound local address (the OS-chosen port for port 0), when the endpoint binds.
    pub local: Option<SocketAddr>,
    /// The endpoint as given.
    pub spec: String,
}

impl std::fmt::Display for BoundEndpoint {
    /// `link 0 udpin 127.0.0.1:41234`, `gcs 1 udpin 127.0.0.1:41235`,
    /// `link 2 tcpout 127.0.0.1:5760` (no local address: the target is shown).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let role = match self.role {
            Role::Vehicle => "link",
            Role::Gcs => "gcs",
        };
        match self.local {
            Some(a) if self.kind != "udpout" => write!(f, "{role} {} {} {a}", self.link, self.kind),
            _ => {
                let target = self.spec.split_once(':').map_or("", |(_, t)| t);
                write!(f, "{role} {} {} {target}", self.link, self.kind)
            }
        }
    }
}

/// Options of [`run`] (the CLI flags, plus hooks for in-process callers).
#[derive(Debug, Default)]
pub struct RunOptions {
    /// Extra vehicle endpoints shared by all vehicles (`--link`).
    pub links: Vec<String>,
    /// GCS endpoints (`--gcs`).
    pub gcs: Vec<String>,
    /// Flight-log directory (`--log-dir`).
    pub log_dir: Option<PathBuf>,
    /// The daemon's system id (`--sysid`; default 199).
    pub sysid: Option<u8>,
    /// Start as soon as the vehicles are Ready (`--autostart`).
    pub autostart: bool,
    /// Stop once every vehicle is Done, Failed, or out of the daemon's hands (`--exit-when-done`).
    pub exit_when_done: bool,
    /// Stop after this long (`--duration`).
    pub duration: Option<Duration>,
    /// Print the readiness lines on stdout (the CLI does; in-process callers may not).
    pub announce: bool,
    /// Told the opened endpoints once the hub is up.
    pub on_ready: Option<oneshot::Sender<Vec<BoundEndpoint>>>,
    /// Receives the fleet's status on every row and event.
    pub status: Option<watch::Sender<FleetStatus>>,
    /// Also stop when this resolves (in-process callers); SIGINT/SIGTERM always stop.
    pub stop: Option<oneshot::Receiver<()>>,
}

/// Errors of [`run`].
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// An endpoint did not parse, or no vehicle endpoint was given (bad input: exit 2).
    #[error("{0}")]
    BadInput(String),
    /// Opening a link failed.
    #[error("link: {0}")]
    Link(#[from] LinkError),
    /// The log directory could not be written.
    #[error("log directory {path}: {reason}")]
    LogDir {
        /// The path.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Recording failed.
    #[error("recording: {0}")]
    Record(#[from] RecordError),
    /// The mission could not be re-planned.
    #[error("planning: {0}")]
    Plan(String),
    /// The daemon loop stopped with an error.
    #[error("daemon: {0}")]
    Daemon(#[from] DaemonError),
}

fn endpoint_kind(e: &Endpoint) -> &'static str {
    match e {
        Endpoint::UdpIn(_) => "udpin",
        Endpoint::UdpOut(_) => "udpout",
        Endpoint::TcpIn(_) => "tcpin",
        Endpoint::TcpOut(_) => "tcpout",
        Endpoint::Serial { .. } => "serial",
    }
}

fn parse(spec: &str, what: &str) -> Result<EndpointSpec, RunError> {
    link::parse_endpoint(spec).map_err(|e| RunError::BadInput(format!("{what}: {e}")))
}

/// The initial HP_* settings from the mission.
pub fn settings_of(m: &Mission) -> Settings {
    Settings {
        scale: m.map.scale,
        speed: m.timing.limits.cruise_speed,
        rate_hz: m.stream.rate_hz,
        yaw_mode: match m.stream.yaw {
            mission::YawMode::FaceAxis => daemon::YawMode::FaceAxis,
            mission::YawMode::AlongTrack => daemon::YawMode::AlongTrack,
            mission::YawMode::Fixed(_) => daemon::YawMode::Fixed,
        },
    }
}

/// The vehicle machine's configuration for vehicle `i` of the mission.
pub fn vehicle_config(m: &Mission, i: usize) -> Option<VehicleConfig> {
    let v = m.vehicles.get(i)?;
    let s = &m.safety;
    let origin = match m.origin {
        mission::Origin::Local => Origin::Local,
        mission::Origin::Global {
            lat_deg,
            lon_deg,
            alt_m,
        } => Origin::Global(GeoPoint {
            lat_deg,
            lon_deg,
            alt_m,
        }),
    };
    Some(VehicleConfig {
        sysid: SystemId(v.id.0),
        home_enu: v.home.unwrap_or_else(nalgebra::Vector3::zeros),
        origin,
        safety: SafetyLimits {
            max_radius: s.max_radius,
            min_alt: s.min_alt,
            max_alt: s.max_alt,
            max_tracking_error: s.max_tracking_error,
            tracking_grace: TRACKING_GRACE_S,
            link_timeout: s.link_timeout,
            end_action: match s.end_action {
                mission::EndAction::Hold => EndAction::Hold,
                mission::EndAction::Land => EndAction::Land,
                mission::EndAction::Rtl => EndAction::Rtl,
            },
            takeoff_alt: s.takeoff.then_some(s.takeoff_alt),
        },
        rate_hz: m.stream.rate_hz,
        cruise_speed: m.timing.limits.cruise_speed,
        max_speed: m.timing.limits.max_speed,
        max_acc: m.timing.limits.max_accel,
    })
}

fn log_dir_err(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::LogDir {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Runs the daemon on a validated mission until a signal, `duration`, or (with
/// `exit_when_done`) every vehicle's end. Links, recorder and logs are closed and flushed
/// before it returns.
pub async fn run(mission: &LoadedMission, opts: RunOptions) -> Result<RunOutcome, RunError> {
    let m = &mission.validated.mission;
    // Endpoints: each vehicle's own link (once), the shared --link ones, then the GCS ones.
    let mut vehicle_specs: Vec<String> = Vec::new();
    for (i, v) in m.vehicles.iter().enumerate() {
        if let Some(l) = &v.link {
            parse(l, &format!("vehicle[{i}].link"))?;
            if !vehicle_specs.contains(l) {
                vehicle_specs.push(l.clone());
            }
        }
    }
    for l in &opts.links {
        parse(l, "--link")?;
        if !vehicle_specs.contains(l) {
            vehicle_specs.push(l.clone());
        }
    }
    if vehicle_specs.is_empty() {
        return Err(RunError::BadInput(
            "no vehicle link: give the mission's vehicles a `link` or pass --link SPEC".into(),
        ));
    }
    let mut endpoints = Vec::new();
    let mut roles = Vec::new();
    for l in &vehicle_specs {
        endpoints.push(parse(l, "link")?);
        roles.push(Role::Vehicle);
    }
    for g in &opts.gcs {
        endpoints.push(parse(g, "--gcs")?);
        roles.push(Role::Gcs);
    }

    // Log directory: the mission copy, the tlog, one flight log per vehicle.
    let ids: Vec<u8> = m.vehicles.iter().map(|v| v.id.0).collect();
    let mut writers = BTreeMap::new();
    let mut recorder = None;
    if let Some(dir) = &opts.log_dir {
        std::fs::create_dir_all(dir).map_err(|e| log_dir_err(dir, e))?;
        let mpath = dir.join(MISSION_FILE);
        std::fs::write(&mpath, &mission.text).map_err(|e| log_dir_err(&mpath, e))?;
        recorder = Some(TlogRecorder::create(dir.join(TLOG_FILE))?);
        for (i, v) in m.vehicles.iter().enumerate() {
            let path = dir.join(vehicle_log_file(&ids, i));
            let f = std::fs::File::create(&path).map_err(|e| log_dir_err(&path, e))?;
            let w = FlightLogWriter::with_policy(f, &path, FlushPolicy::Every(LOG_FLUSH))?;
            writers.insert(SystemId(v.id.0), w);
        }
    }

    // Plans and machines.
    let plans: PlanTable = Arc::new(Mutex::new(BTreeMap::new()));
    let mut machines = Vec::new();
    let mut index = BTreeMap::new();
    let mut status = FleetStatus::default();
    for (i, p) in mission.validated.plans.iter().enumerate() {
        let Some(cfg) = vehicle_config(m, i) else {
            continue;
        };
        let p = Arc::new(p.clone());
        if let Ok(mut t) = plans.lock() {
            t.insert(cfg.sysid, p.clone());
        }
        index.insert(cfg.sysid, status.vehicles.len());
        status.vehicles.push(VehicleStatus {
            sysid: cfg.sysid.0,
            state: State::Discovering,
            plan_time: 0.0,
            duration: p.duration(),
            tracking_error: None,
        });
        machines.push(VehicleMachine::new(cfg, p));
    }
    let sysid = SystemId(opts.sysid.unwrap_or(daemon::DEFAULT_DAEMON_SYSID.0));
    let component = DaemonComponent::new(sysid, DAEMON_COMPONENT, settings_of(m));
    let replanner = PlanReplanner::new(m, plans.clone())?;
    let fleet = Fleet::new(
        component,
        machines,
        Some(Box::new(replanner)),
        opts.autostart,
    )?;

    // Links.
    let mut hub_cfg = HubConfig::new(sysid);
    hub_cfg.component = DAEMON_COMPONENT;
    hub_cfg.tlog = recorder.as_ref().map(TlogRecorder::sink);
    let (hub, rx) = Hub::open(hub_cfg, &endpoints).await?;
    let bound: Vec<BoundEndpoint> = hub
        .links()
        .into_iter()
        .zip(&roles)
        .map(|(l, role)| BoundEndpoint {
            role: *role,
            link: l.id.0,
            kind: endpoint_kind(&l.spec.endpoint),
            local: l.local_addr,
            spec: l.spec.to_string(),
        })
        .collect();
    if opts.announce {
        let mut out = String::new();
        for b in &bound {
            out.push_str(&format!("{b}\n"));
        }
        out.push_str("ready\n");
        let mut stdout = std::io::stdout().lock();
        // A closed stdout must not stop the daemon.
        let _ = stdout
            .write_all(out.as_bytes())
            .and_then(|()| stdout.flush());
    }
    if let Some(tx) = opts.on_ready {
        let _ = tx.send(bound);
    }

    // Run until a signal, the duration, the caller's stop, or the fleet's end.
    let (tx, mut status_rx) = watch::channel(status.clone());
    let logs = if writers.is_empty() {
        None
    } else {
        Some(LogThread::start(writers)?)
    };
    let mut sink = LogSink::new(logs, plans, index, status, tx);
    sink.tlog = recorder.as_ref().map(TlogRecorder::sink);
    let extern_status = opts.status;
    let mut forward_rx = status_rx.clone();
    let forward = extern_status.map(|out| {
        tokio::spawn(async move {
            while forward_rx.changed().await.is_ok() {
                let s = forward_rx.borrow_and_update().clone();
                out.send_replace(s);
            }
        })
    });
    let reason = Arc::new(Mutex::new(StopReason::Signal));
    let reason_w = reason.clone();
    let exit_when_done = opts.exit_when_done;
    let duration = opts.duration;
    let stop = opts.stop;
    let shutdown = async move {
        let finished = async {
            loop {
                if let Some(f) = status_rx.borrow_and_update().finished {
                    if exit_when_done {
                        return f;
                    }
                }
                if status_rx.changed().await.is_err() {
                    std::future::pending::<()>().await;
                }
            }
        };
        let timer = async {
            match duration {
                Some(d) => tokio::time::sleep(d).await,
                None => std::future::pending().await,
            }
        };
        let requested = async {
            match stop {
                Some(rx) => {
                    if rx.await.is_err() {
                        std::future::pending::<()>().await;
                    }
                }
                None => std::future::pending().await,
            }
        };
        let r = tokio::select! {
            _ = daemon::shutdown_signal() => StopReason::Signal,
            f = finished => StopReason::Finished(f),
            _ = timer => StopReason::Duration,
            _ = requested => StopReason::Requested,
        };
        if let Ok(mut g) = reason_w.lock() {
            *g = r;
        }
    };
    // The status as it was when the stop came (the release marks everyone Done).
    // The hub stays here, to be shut down cleanly after the loop.
    let io = daemon::HubIo::new(hub.handle(), rx);
    let snapshot = Arc::new(Mutex::new(None::<FleetStatus>));
    let snap_w = snapshot.clone();
    let mut snap_rx = sink.tx.subscribe();
    let shutdown = async move {
        shutdown.await;
        if let Ok(mut g) = snap_w.lock() {
            *g = Some(snap_rx.borrow_and_update().clone());
        }
    };
    let result = daemon::run_fleet(fleet, io, sink, shutdown).await;
    hub.shutdown().await;
    let tlog_frames = match recorder {
        Some(r) => r.finish().await?.frames,
        None => 0,
    };
    if let Some(f) = forward {
        f.abort();
    }
    let summary = result?;
    let reason = reason.lock().map_or(StopReason::Signal, |g| *g);
    if let Some(dir) = &opts.log_dir {
        // Last, after every log is flushed: its presence says the logs are complete.
        let path = dir.join(END_FILE);
        let text = format!(
            "stopped {reason:?} at {} us\n",
            crate::record::unix_micros_now()
        );
        std::fs::write(&path, text).map_err(|e| log_dir_err(&path, e))?;
    }
    let status = snapshot
        .lock()
        .ok()
        .and_then(|g| g.clone())
        .unwrap_or_default();
    tracing::info!(
        ?reason,
        received = summary.received,
        sent = summary.sent,
        rows = summary.rows,
        tlog_frames,
        "daemon stopped"
    );
    Ok(RunOutcome {
        reason,
        status,
        summary,
        tlog_frames,
    })
}

// ---------------------------------------------------------------------------------------------
// CLI.

/// `hyperpatrol run --help`.
pub const RUN_LONG_ABOUT: &str = "\
Run the daemon: fly MISSION through MAVLink links.

Opens every vehicle `link` of the mission plus each --link (vehicles are found by system id on
whichever link their heartbeat arrives) and each --gcs endpoint; traffic is forwarded between all
of them by the MAVLink routing rules, so a GCS script sees the vehicles and the daemon (system
199, component 191). Endpoints: udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT,
tcpout:HOST:PORT, serial:PATH:BAUD; port 0 lets the OS choose. Once open, one line per endpoint
and then `ready` are printed on stdout:
  link 0 udpin 127.0.0.1:41234
  gcs 1 udpin 127.0.0.1:41235
  ready

Without --autostart the patrol starts on MAV_CMD_MISSION_START (param1 = vehicle, 0 = all).
SIGINT/SIGTERM: each flying vehicle is asked to hold, logs are flushed, exit 0. An invalid
mission is refused before any link opens, with `check`'s messages (exit 2). See docs/daemon.md.";

/// `hyperpatrol run` arguments (the help text is [`RUN_LONG_ABOUT`]).
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Extra vehicle endpoint shared by all vehicles (repeatable).
    #[arg(long = "link", value_name = "SPEC")]
    pub links: Vec<String>,
    /// Ground-station endpoint (repeatable), e.g. udpin:0.0.0.0:14550.
    #[arg(long = "gcs", value_name = "SPEC")]
    pub gcs: Vec<String>,
    /// Write mission.toml, vehicle-<sysid>.csv and traffic.tlog here (see `report`).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// The daemon's own MAVLink system id (a single-vehicle companion may use its vehicle's).
    #[arg(long, default_value_t = daemon::DEFAULT_DAEMON_SYSID.0,
          value_parser = clap::value_parser!(u8).range(1..=255))]
    pub sysid: u8,
    /// Start the patrol as soon as the vehicles are ready (no MISSION_START needed).
    #[arg(long)]
    pub autostart: bool,
    /// Exit once no vehicle has anything left to do: 0 when all confirmed their end action, 1
    /// if one failed or was taken over (pilot or failsafe mode change) and not started again.
    #[arg(long)]
    pub exit_when_done: bool,
    /// Stop after this many seconds (wall clock).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
}

/// Reads and validates a mission file; an invalid one is a [`MissionErrors`] in the chain
/// (exit 2, `check`'s messages).
pub fn load(path: &Path) -> anyhow::Result<LoadedMission> {
    use anyhow::Context as _;
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read mission {}", path.display()))?;
    let m = LoadedMission::from_toml(&text)
        .with_context(|| format!("invalid mission {}", path.display()))?;
    for w in &m.validated.warnings {
        tracing::warn!("{w}");
    }
    Ok(m)
}

/// Maps a run error to the CLI's: bad input exits 2.
pub fn cli_error(e: RunError) -> anyhow::Error {
    match e {
        RunError::BadInput(s) => crate::cli::InvalidInput(s).into(),
        other => other.into(),
    }
}

/// The tokio runtime of `run` and `demo`: one thread.
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    // One thread for the fleet loop and every link: a frame goes from the machine to its
    // socket without a hand-off between threads (the flight logs, the tlog and serial ports
    // have threads of their own).
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start the async runtime: {e}"))
}

/// The `run` subcommand.
pub fn cli_run(a: &RunArgs) -> anyhow::Result<()> {
    let mission = load(&a.mission)?;
    let duration = match a.duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(Duration::from_secs_f64(d)),
        Some(d) => {
            return Err(
                crate::cli::InvalidInput(format!("--duration must be > 0 s, got {d}")).into(),
            )
        }
        None => None,
    };
    let opts = RunOptions {
        links: a.links.clone(),
        gcs: a.gcs.clone(),
        log_dir: a.log_dir.clone(),
        sysid: Some(a.sysid),
        autostart: a.autostart,
        exit_when_done: a.exit_when_done,
        duration,
        announce: true,
        ..RunOptions::default()
    };
    let outcome = runtime()?
        .block_on(run(&mission, opts))
        .map_err(cli_error)?;
    if let StopReason::Finished(Finish::Failed | Finish::Abandoned) = outcome.reason {
        let not_done: Vec<String> = outcome
            .status
            .vehicles
            .iter()
            .filter(|v| v.state != State::Done)
            .map(|v| format!("{} ({})", v.sysid, v.state))
            .collect();
        anyhow::bail!(
            "vehicle(s) did not finish their patrol: {}",
            not_done.join(", ")
        );
    }
    Ok(())
}

#[cfg(test)]
mod log_sink_tests {
    use super::*;
    use crate::record::read_flight_log;
    use crate::vehicle::TrajSample;
    use nalgebra::Vector3;

    fn row(i: usize, state: State) -> TrackRow {
        TrackRow {
            vehicle_time: 10.0 + i as f64 * 0.02,
            plan_time: i as f64 * 0.02,
            state,
            setpoint: TrajSample::hold(Vector3::new(i as f64, 2.0, 15.0), 0.0),
            position: None,
            tracking_error: None,
        }
    }

    /// `--exit-when-done` ends on the fleet status: only when no vehicle has anything left to
    /// do, and then Done only if every vehicle confirmed its end action.
    #[test]
    fn the_fleet_finishes_when_no_vehicle_is_left_in_our_hands() {
        let vehicle = |sysid| VehicleStatus {
            sysid,
            state: State::Patrol,
            plan_time: 0.0,
            duration: 100.0,
            tracking_error: None,
        };
        let status = FleetStatus {
            vehicles: vec![vehicle(1), vehicle(2)],
            finished: None,
        };
        let (tx, rx) = watch::channel(status.clone());
        let plans: PlanTable = Arc::new(Mutex::new(BTreeMap::new()));
        let index = BTreeMap::from([(SystemId(1), 0), (SystemId(2), 1)]);
        let mut sink = LogSink::new(None, plans, index, status, tx);
        let mut after = |a: State, b: State| {
            assert!(sink.row(SystemId(1), &row(0, a)).is_ok());
            assert!(sink.row(SystemId(2), &row(0, b)).is_ok());
            assert!(sink.batch_done().is_ok());
            rx.borrow().finished
        };
        assert_eq!(after(State::Done, State::Patrol), None);
        assert_eq!(after(State::Done, State::LinkLost), None);
        assert_eq!(
            after(State::Done, State::PilotOverride),
            Some(Finish::Abandoned)
        );
        assert_eq!(
            after(State::Interrupted, State::Failed),
            Some(Finish::Failed)
        );
        // A vehicle started again after an override is back in our hands.
        assert_eq!(after(State::Done, State::Transit), None);
        assert_eq!(after(State::Done, State::Done), Some(Finish::Done));
    }

    /// Rows are handed on in batches, but a flush (what the run does on SIGINT/SIGTERM and
    /// every other stop) writes every row recorded, up to the last one; and the status is
    /// published at once on a state change, and with the final progress at the flush.
    #[test]
    fn batched_rows_are_all_on_disk_after_the_flush() {
        let dir = std::env::temp_dir().join(format!("hp-logsink-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(std::fs::create_dir_all(&dir).is_ok());
        let path = dir.join("vehicle-1.csv");
        let f = std::fs::File::create(&path).unwrap_or_else(|e| panic!("{e}"));
        let w = FlightLogWriter::with_policy(f, &path, FlushPolicy::Every(LOG_FLUSH))
            .unwrap_or_else(|e| panic!("{e}"));
        let id = SystemId(1);
        let logs = LogThread::start(BTreeMap::from([(id, w)])).unwrap_or_else(|e| panic!("{e}"));
        let status = FleetStatus {
            vehicles: vec![VehicleStatus {
                sysid: 1,
                state: State::Transit,
                plan_time: 0.0,
                duration: 100.0,
                tracking_error: None,
            }],
            finished: None,
        };
        let (tx, mut rx) = watch::channel(status.clone());
        let plans: PlanTable = Arc::new(Mutex::new(BTreeMap::new()));
        let mut sink = LogSink::new(Some(logs), plans, BTreeMap::from([(id, 0)]), status, tx);
        let n = 1234;
        for i in 0..n {
            let state = if i < 10 {
                State::Transit
            } else {
                State::Patrol
            };
            assert!(sink.row(id, &row(i, state)).is_ok());
            assert!(sink.batch_done().is_ok());
            if i == 10 {
                // The state change is published with the batch that carried it.
                assert!(rx.has_changed().unwrap_or(false));
                assert_eq!(rx.borrow_and_update().vehicles[0].state, State::Patrol);
            }
        }
        assert!(sink.flush().is_ok());
        let back = read_flight_log(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.len(), n);
        assert_eq!(back[n - 1].sp_pos.x, (n - 1) as f64);
        assert!(back.iter().enumerate().all(|(i, r)| r.sp_pos.x == i as f64));
        let last = rx.borrow_and_update().vehicles[0].plan_time;
        assert_eq!(last, (n - 1) as f64 * 0.02);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
