//! What the run tells its callers while it flies (the fleet's status on a watch channel) and
//! when it stops (the outcome).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use crate::daemon;
use crate::vehicle::{State, SystemId, TrackRow};

/// Progress (trajectory time, tracking error) is published at most this often; state
/// changes at once. Every publish clones the fleet's status and wakes its watchers.
const STATUS_EVERY: Duration = Duration::from_millis(100);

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
    /// The contour station (0-based) of the current waypoint, while patrolling.
    pub station: Option<usize>,
    /// Stations on the contour.
    pub stations: usize,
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

/// What [`super::run`] returns.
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

/// States the daemon leaves only on an operator's command: with `exit_when_done`, a fleet whose
/// every vehicle is in one of them has nothing more to do.
fn is_terminal(s: State) -> bool {
    matches!(
        s,
        State::Done | State::Failed | State::PilotOverride | State::Interrupted
    )
}

impl FleetStatus {
    /// The fleet's end, once no vehicle is left in the daemon's hands.
    fn finish(&self) -> Option<Finish> {
        let states = || self.vehicles.iter().map(|v| v.state);
        if !states().all(is_terminal) {
            None
        } else if states().any(|s| s == State::Failed) {
            Some(Finish::Failed)
        } else if states().any(|s| s != State::Done) {
            Some(Finish::Abandoned)
        } else {
            Some(Finish::Done)
        }
    }
}

/// The fleet's status as the rows and events update it, published on a watch channel: at
/// once on a state change, otherwise at most every [`STATUS_EVERY`].
#[derive(Debug)]
pub(crate) struct StatusBoard {
    status: FleetStatus,
    index: BTreeMap<SystemId, usize>,
    tx: watch::Sender<FleetStatus>,
    /// The status changed since it was last published; `urgent`: a state changed.
    dirty: bool,
    urgent: bool,
    last_publish: Instant,
}

impl StatusBoard {
    /// A board for `status`, whose vehicle `id` is at `index[id]`.
    pub(crate) fn new(
        status: FleetStatus,
        index: BTreeMap<SystemId, usize>,
        tx: watch::Sender<FleetStatus>,
    ) -> Self {
        Self {
            status,
            index,
            tx,
            dirty: false,
            urgent: false,
            last_publish: Instant::now(),
        }
    }

    /// The status as the rows and events have made it (published or not).
    pub(crate) fn current(&self) -> &FleetStatus {
        &self.status
    }

    /// A new receiver of the published status.
    pub(crate) fn subscribe(&self) -> watch::Receiver<FleetStatus> {
        self.tx.subscribe()
    }

    fn vehicle(&mut self, id: SystemId) -> Option<&mut VehicleStatus> {
        let i = *self.index.get(&id)?;
        self.status.vehicles.get_mut(i)
    }

    /// A setpoint row of `id` (published later, see [`Self::publish_if_due`]).
    pub(crate) fn row(&mut self, id: SystemId, row: &TrackRow, station: Option<usize>) {
        if let Some(v) = self.vehicle(id) {
            let changed = v.state != row.state;
            v.state = row.state;
            v.plan_time = row.plan_time;
            v.tracking_error = row.tracking_error;
            v.station = station;
            self.urgent |= changed;
            self.dirty = true;
        }
    }

    /// A transition of `id`: published at once.
    pub(crate) fn transition(&mut self, id: SystemId, to: State) {
        if let Some(v) = self.vehicle(id) {
            v.state = to;
        }
        self.publish();
    }

    /// Publishes a state change now, progress once [`STATUS_EVERY`] has passed.
    pub(crate) fn publish_if_due(&mut self) {
        if self.dirty && (self.urgent || self.last_publish.elapsed() >= STATUS_EVERY) {
            self.publish();
        }
    }

    /// Publishes whatever has not been published yet.
    pub(crate) fn publish_pending(&mut self) {
        if self.dirty {
            self.publish();
        }
    }

    fn publish(&mut self) {
        self.status.finished = self.status.finish();
        self.tx.send_replace(self.status.clone());
        self.dirty = false;
        self.urgent = false;
        self.last_publish = Instant::now();
    }
}
