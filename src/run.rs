//! `hyperpatrol run MISSION`: the daemon's async entry point, and the glue between the
//! planner, the fleet supervisor, the link hub and the recorder.
//!
//! [`run`] validates nothing itself (the caller hands it a [`LoadedMission`], which only
//! exists for a mission that passed `check`): it opens the endpoints, the log directory, the
//! fleet and the hub, prints one readiness line per bound endpoint and then `ready`, and
//! drives [`crate::daemon::run_fleet`] until a signal, `--duration`, or (with
//! `exit_when_done`) the end of every vehicle's patrol. The pieces: `web` (the live view's
//! start), `config` (mission →
//! vehicle configuration and HP_* settings), `replan` (the plan as a trajectory, and the
//! re-planner), `endpoints`, `logdir`, `sink` (the fleet loop's rows and events into the
//! flight logs and the status), `status` and `stop`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{oneshot, watch};

use crate::daemon::{self, DaemonComponent, DaemonError, Fleet, Known, Settings, DAEMON_COMPONENT};
use crate::link::{Hub, HubConfig, LinkError};
use crate::mission::MissionErrors;
use crate::preflight::{self, Validated};
use crate::record::RecordError;
use crate::vehicle::{SharedTrajectory, State, SystemId, VehicleConfig, VehicleMachine};

mod config;
mod cycling;
mod endpoints;
mod logdir;
mod replan;
mod sink;
mod status;
mod stop;
mod web;

pub use config::TRACKING_GRACE_S;
pub use endpoints::{BoundEndpoint, Role};
pub use replan::PlanReplanner;
pub use status::{Finish, FleetStatus, RunOutcome, StopReason, VehicleStatus};

use replan::PlanTable;
use sink::RunSink;
use status::StatusBoard;

/// A mission that passed `check`, with the text it came from (copied into the log dir).
#[derive(Debug, Clone)]
pub struct LoadedMission {
    /// The TOML text.
    pub text: String,
    /// The validated mission and its plans.
    pub validated: Validated,
}

impl LoadedMission {
    /// Validates mission text (`check` semantics). An endless patrol is planned
    /// [`RUN_AHEAD_CYCLES`] cycles ahead; the planner thread plans the rest in flight.
    pub fn from_toml(text: &str) -> Result<Self, MissionErrors> {
        let m = crate::mission::parse(text)?;
        if m.key_file.is_some() {
            return Err(MissionErrors {
                issues: vec![crate::mission::MissionIssue {
                    path: "map.key_file".into(),
                    message: crate::mission::key::PlanKeyError::Unresolved.to_string(),
                }],
            });
        }
        Self::from_mission(text, m)
    }

    /// A parsed mission (with its plan key, if any) and the text it came from.
    pub fn from_mission(text: &str, m: crate::mission::Mission) -> Result<Self, MissionErrors> {
        let ahead = (m.map.cycles == crate::mission::Cycles::Endless).then_some(RUN_AHEAD_CYCLES);
        let validated = preflight::validate_mission_cycles(m, ahead)?;
        Ok(Self {
            text: text.to_string(),
            validated,
        })
    }
}

/// Cycles of an endless patrol planned before it starts: the first, and one ahead of it.
pub const RUN_AHEAD_CYCLES: usize = 2;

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
    /// MAVLink 2 signing passphrase file (`--signing-key`): every link signs and requires
    /// signatures (see `link::signing`).
    pub signing_key: Option<PathBuf>,
    /// Fly only these vehicles of the mission (`--vehicle`; empty: all). The others are
    /// still planned and known as neighbours; only the flown vehicles' links are opened.
    pub vehicles: Vec<u8>,
    /// Turn the separation guard off (`--no-separation-guard`: it still warns).
    pub no_separation_guard: bool,
    /// Start with HP_FF = 0: no adaptive feed-forward (`--no-feedforward`).
    pub no_feedforward: bool,
    /// Serve the live web view (`--web ADDR:PORT`, `--web-token-file`).
    pub web: Option<crate::web::WebOptions>,
    /// Told the web view's address (and the URL with a made-up token) once it listens.
    pub on_web: Option<oneshot::Sender<String>>,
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
    /// The live web view could not be served.
    #[error(transparent)]
    Web(#[from] crate::web::WebError),
    /// The daemon loop stopped with an error.
    #[error("daemon: {0}")]
    Daemon(#[from] DaemonError),
}

/// The fleet of a mission: one vehicle machine per planned vehicle, the daemon component, the
/// re-planner; with the plans the recorder looks stations up in and the initial status.
/// The fleet's parts that [`run`] drives, from [`fleet`].
type FleetParts = (
    Fleet,
    PlanTable,
    StatusBoard,
    watch::Receiver<FleetStatus>,
    Option<CyclePlanning>,
);

/// The planner threads of an endless patrol; stopped when dropped.
struct CyclePlanning(Arc<cycling::Endless>);

impl Drop for CyclePlanning {
    fn drop(&mut self) {
        if let Some(why) = self.0.stop() {
            tracing::info!("endless patrol: planning stopped: {why}");
        }
    }
}

fn fleet(
    mission: &LoadedMission,
    sysid: SystemId,
    opts: &RunOptions,
) -> Result<FleetParts, RunError> {
    let m = &mission.validated.mission;
    let plans: PlanTable = Arc::new(Mutex::new(BTreeMap::new()));
    // An endless patrol flies views of plans the planner thread extends.
    let endless = match (&mission.validated.cycles, m.map.cycles) {
        (Some(c), crate::mission::Cycles::Endless) => Some((
            cycling::FleetCycles::new(&c.planner, m.map.max_duration),
            c.planner.clone(),
        )),
        _ => None,
    };
    let warp = mission.validated.warp.clone().map(Arc::new);
    let keepouts: Arc<[crate::keepout::Keepout]> = Arc::from(m.keepouts.clone());
    let mut machines = Vec::new();
    let mut index = BTreeMap::new();
    let mut status = FleetStatus::default();
    let mut known = Vec::new();
    for (i, p) in mission.validated.plans.iter().enumerate() {
        let Some(mut cfg) = VehicleConfig::from_mission(m, i) else {
            continue;
        };
        cfg.guard.enabled = !opts.no_separation_guard;
        let p = Arc::new(p.clone());
        let plan: SharedTrajectory = match &endless {
            Some((f, _)) => Arc::new(f.plan_of(i)),
            None => p.clone(),
        };
        known.push((
            cfg.sysid,
            Known {
                priority: cfg.guard.priority,
                plan: plan.clone(),
            },
        ));
        if !opts.vehicles.is_empty() && !opts.vehicles.contains(&cfg.sysid.0) {
            continue; // flown by another companion: a neighbour
        }
        if let Ok(mut t) = plans.lock() {
            t.insert(cfg.sysid, p.clone());
        }
        index.insert(cfg.sysid, status.vehicles.len());
        status.vehicles.push(VehicleStatus {
            sysid: cfg.sysid.0,
            state: State::Discovering,
            plan_time: 0.0,
            duration: plan.duration(),
            tracking_error: None,
            station: None,
            stations: m.steps,
        });
        let mut vm = VehicleMachine::new(cfg, plan);
        vm.set_warp(warp.clone());
        vm.set_keepouts(keepouts.clone());
        machines.push(vm);
    }
    let planning = match endless {
        Some((f, planner)) => {
            let ids = m.vehicles.iter().map(|v| SystemId(v.id.0)).collect();
            let e = cycling::Endless::start(f, planner, plans.clone(), ids)
                .map_err(|e| RunError::Plan(format!("cannot start the cycle planner: {e}")))?;
            Some(CyclePlanning(e))
        }
        None => None,
    };
    let mut settings = Settings::from(m);
    settings.feedforward = !opts.no_feedforward;
    let component = DaemonComponent::new(sysid, DAEMON_COMPONENT, settings).with_origin(m.origin);
    let mut replanner = PlanReplanner::new(m, plans.clone())?;
    if let Some(CyclePlanning(e)) = &planning {
        replanner = replanner.with_endless(e.clone());
    }
    let mut fleet = Fleet::new(
        component,
        machines,
        Some(Box::new(replanner)),
        opts.autostart,
    )?;
    for (id, k) in known {
        fleet.know_vehicle(id, k);
    }
    for k in &m.keepouts {
        tracing::info!(
            name = %k.name,
            margin_m = k.margin,
            "mission keep-out in force: {}",
            k.shape.describe()
        );
    }
    fleet.set_mission_keepouts(m.keepouts.clone());
    let (tx, rx) = watch::channel(status.clone());
    Ok((
        fleet,
        plans,
        StatusBoard::new(status, index, tx),
        rx,
        planning,
    ))
}

/// Runs the daemon on a validated mission until a signal, `duration`, or (with
/// `exit_when_done`) every vehicle's end. Links, recorder and logs are closed and flushed
/// before it returns.
pub async fn run(mission: &LoadedMission, opts: RunOptions) -> Result<RunOutcome, RunError> {
    let m = &mission.validated.mission;
    selected(m, &opts.vehicles)?;
    let (mut specs, roles): (Vec<_>, Vec<_>) =
        endpoints::endpoints(m, &opts.vehicles, &opts.links, &opts.gcs)?
            .into_iter()
            .unzip();
    endpoints::sign(&mut specs, opts.signing_key.as_deref())?;
    let recording = match &opts.log_dir {
        Some(dir) => Some(logdir::open(dir, mission)?),
        None => None,
    };
    // One vehicle's companion sits inside its vehicle's system (component 191), so that
    // companions sharing a network never collide.
    let single = match opts.vehicles[..] {
        [id] => Some(id),
        _ => None,
    };
    let sysid = SystemId(
        opts.sysid
            .or(single)
            .unwrap_or(daemon::DEFAULT_DAEMON_SYSID.0),
    );
    let (fleet, plans, board, status_rx, _planning) = fleet(mission, sysid, &opts)?;

    let mut hub_cfg = HubConfig::new(sysid);
    hub_cfg.component = DAEMON_COMPONENT;
    hub_cfg.tlog = recording.as_ref().map(|r| r.tlog.sink());
    hub_cfg.watched = fleet.states().into_iter().map(|(id, _)| id).collect();
    let (hub, rx) = Hub::open(hub_cfg, &specs).await?;
    let bound = endpoints::bound(&hub, &roles);
    let web = match &opts.web {
        Some(w) => {
            // Each link by its readiness line (`link 0 udpin 127.0.0.1:14550`): no key path.
            let links = hub
                .links()
                .into_iter()
                .zip(&bound)
                .map(|(l, b)| (b.to_string(), l.stats))
                .collect();
            Some(web::serve(
                w,
                m,
                &plans,
                sysid,
                &board,
                links,
                hub.handle(),
            )?)
        }
        None => None,
    };
    if let Some((server, _, url)) = &web {
        tracing::info!(addr = %server.addr(), "live web view");
        if opts.announce {
            web::announce(url);
        }
    }
    if opts.announce {
        endpoints::announce(&bound);
    }
    if let Some(tx) = opts.on_ready {
        let _ = tx.send(bound);
    }

    let (tlog, logs) = match recording {
        Some(r) => (Some(r.tlog), Some(r.logs)),
        None => (None, None),
    };
    let forward = opts
        .status
        .map(|out| tokio::spawn(forward_status(board.subscribe(), out)));
    let reason = Arc::new(Mutex::new(StopReason::Signal));
    let snapshot = Arc::new(Mutex::new(None::<FleetStatus>));
    let when = stop::StopWhen {
        exit_when_done: opts.exit_when_done,
        duration: opts.duration,
        requested: opts.stop,
    };
    let shutdown = stop::stop_future(when, status_rx, reason.clone(), snapshot.clone());
    let mut sink = RunSink::new(logs, plans, board);
    sink.tlog = tlog.as_ref().map(|r| r.sink());
    let io = daemon::HubIo::new(hub.handle(), rx);
    let result = match web {
        Some((server, link, url)) => {
            if let Some(tx) = opts.on_web {
                let _ = tx.send(url);
            }
            sink.web = Some(sink::WebFeed::new(link.frames));
            let io = crate::web::CommandIo::new(io, link.commands, sysid);
            let result = daemon::run_fleet(fleet, io, sink, shutdown).await;
            drop(server);
            result
        }
        None => daemon::run_fleet(fleet, io, sink, shutdown).await,
    };
    hub.shutdown().await;
    let tlog_frames = match tlog {
        Some(r) => r.finish().await?.frames,
        None => 0,
    };
    if let Some(f) = forward {
        f.abort();
    }
    let outcome = finish(result?, &reason, &snapshot, tlog_frames)?;
    if let Some(dir) = &opts.log_dir {
        logdir::mark_complete(dir, &outcome.reason)?;
    }
    Ok(outcome)
}

/// Checks that every `--vehicle` is one of the mission's.
fn selected(m: &crate::mission::Mission, wanted: &[u8]) -> Result<(), RunError> {
    let ids: Vec<u8> = m.vehicles.iter().map(|v| v.id.0).collect();
    match wanted.iter().find(|w| !ids.contains(w)) {
        Some(w) => Err(RunError::BadInput(format!(
            "--vehicle {w}: the mission has no vehicle {w} (its vehicles: {})",
            ids.iter().map(u8::to_string).collect::<Vec<_>>().join(", ")
        ))),
        None => Ok(()),
    }
}

/// Copies every published status to the caller's channel.
async fn forward_status(mut rx: watch::Receiver<FleetStatus>, out: watch::Sender<FleetStatus>) {
    while rx.changed().await.is_ok() {
        let s = rx.borrow_and_update().clone();
        out.send_replace(s);
    }
}

/// The outcome of a run whose loop ended cleanly.
fn finish(
    summary: daemon::RunSummary,
    reason: &Mutex<StopReason>,
    snapshot: &Mutex<Option<FleetStatus>>,
    tlog_frames: u64,
) -> Result<RunOutcome, RunError> {
    let reason = reason.lock().map_or(StopReason::Signal, |g| *g);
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

/// Reads and validates a mission file; an invalid one is a [`MissionErrors`] in the chain
/// (exit 2, `check`'s messages).
pub fn load(path: &Path, plan_key: Option<&Path>) -> anyhow::Result<LoadedMission> {
    use anyhow::Context as _;
    let (text, m) = crate::error::mission_file(crate::mission::key::read_keyed(path, plan_key))?;
    let m = m
        .and_then(|m| LoadedMission::from_mission(&text, m))
        .with_context(|| format!("invalid mission {}", path.display()))?;
    for w in &m.validated.warnings {
        tracing::warn!("{w}");
    }
    Ok(m)
}

/// Maps a run error to the CLI's: bad input exits 2.
pub fn cli_error(e: RunError) -> anyhow::Error {
    match e {
        RunError::BadInput(s) => crate::error::InvalidInput(s).into(),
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
