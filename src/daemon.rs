//! The fleet supervisor and the daemon's own MAVLink component.
//!
//! [`Fleet`] is sans-IO: it owns one [`VehicleMachine`] per mission vehicle and the
//! [`DaemonComponent`], takes incoming messages and ticks, and produces [`FleetOutput`]s.
//! [`run_fleet`] is the async loop around it.
//!
//! Concurrency: one task ticks every machine. The machines are cheap and purely
//! computational (a setpoint costs a few microseconds), so one task keeps a 250-vehicle
//! fleet at 50 Hz well inside a core, makes fleet-wide commands atomic (one COMMAND_ACK that
//! reflects every vehicle's answer, no cross-task round trips), and keeps the run
//! deterministic. The I/O (link hub, recorder) lives in other tasks behind [`FleetIo`] and
//! [`FleetSink`].

pub mod component;
pub mod fence;
pub mod hub;
mod live;
pub use live::{replan_each, ReplanError, Replanner};
pub mod neighbours;
pub mod params;
mod start;
mod view;
pub use view::{FleetView, NeighbourView};

pub use component::{
    ComponentAction, DaemonComponent, FleetAction, Vehicles, DAEMON_COMPONENT, DEFAULT_DAEMON_SYSID,
};
pub use hub::HubIo;
pub use neighbours::{Known, LookCounts, Neighbours};
pub use params::{Param, ParamError, Settings, YawMode};

use crate::keepout::Keepout;
use crate::vehicle::{
    CommandError, ComponentId, MavMessage, Output, Severity, State, SystemId, TrackRow,
    VehicleCommand, VehicleEvent, VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Errors of the daemon run loop.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// A link failed in a way the loop cannot ride out.
    #[error("link: {0}")]
    Link(String),
    /// The recorder failed.
    #[error("recording: {0}")]
    Record(String),
    /// Bad configuration (no vehicles, duplicate sysids, ...).
    #[error("configuration: {0}")]
    Config(String),
}

/// What the fleet asks its driver to do.
#[derive(Debug, Clone, PartialEq)]
pub enum FleetOutput {
    /// Send from the daemon's component; routed by the message's target fields, broadcast
    /// when it has none.
    Send(MavMessage),
    /// A vehicle event (already turned into a STATUSTEXT when it deserves one).
    Event(SystemId, VehicleEvent),
    /// A flight-log row.
    Row(SystemId, TrackRow),
}

/// One message received on a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Incoming {
    /// Sender system.
    pub sysid: SystemId,
    /// Sender component.
    pub compid: ComponentId,
    /// The message.
    pub msg: MavMessage,
}

/// The fleet: the machines plus the daemon component.
pub struct Fleet {
    component: DaemonComponent,
    vehicles: BTreeMap<SystemId, VehicleMachine>,
    /// Shared with the thread a fleet re-plan runs on (`live.rs`).
    replanner: Option<Arc<dyn Replanner>>,
    /// The fleet re-plan under way and the one asked for since (`live.rs`).
    replans: live::Replans,
    autostart: bool,
    /// The autostart has been carried out (or refused for good): it happens once.
    autostarted: bool,
    /// What the autostart waited for when last logged (logged again when it changes).
    autostart_waiting: String,
    last_heartbeat: Option<Duration>,
    outputs: Vec<FleetOutput>,
    /// Each vehicle's next wake-up (wall), by sysid: the key of its entry in `due`.
    wake_at: Vec<Duration>,
    /// The vehicles ordered by next wake-up, so a wake-up finds the due ones without
    /// visiting the others (at 250 vehicles × 50 Hz a scan per setpoint dominated the loop).
    due: BTreeSet<(Duration, SystemId)>,
    /// Vehicle ticks made by [`Self::tick_due`] so far.
    served: u64,
    /// Every system's position reports, for the separation guard.
    neighbours: Neighbours,
    /// The live keep-outs last uploaded over the fence protocol (`live.rs`).
    live_keepouts: Vec<Keepout>,
    /// The mission's own keep-outs (always in force beside the live ones).
    mission_keepouts: Vec<Keepout>,
    /// The `id` of the last long STATUSTEXT sent in chunks.
    text_id: u16,
}

impl std::fmt::Debug for Fleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fleet")
            .field("component", &self.component)
            .field("vehicles", &self.vehicles.keys().collect::<Vec<_>>())
            .field("autostart", &self.autostart)
            .finish()
    }
}

fn severity(s: Severity) -> mav::MavSeverity {
    match s {
        Severity::Error => mav::MavSeverity::MAV_SEVERITY_ERROR,
        Severity::Warning => mav::MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Info => mav::MavSeverity::MAV_SEVERITY_INFO,
    }
}

/// A STATUSTEXT, cut to the 50 bytes the message carries (at a char boundary).
pub fn statustext(sev: mav::MavSeverity, text: &str) -> MavMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(mav::STATUSTEXT_DATA {
        severity: sev,
        text: text[..end].into(),
        ..Default::default()
    })
}

impl Fleet {
    /// A fleet of `vehicles` under the daemon `component`. Fails on duplicate sysids.
    pub fn new(
        component: DaemonComponent,
        vehicles: Vec<VehicleMachine>,
        replanner: Option<Box<dyn Replanner>>,
        autostart: bool,
    ) -> Result<Self, DaemonError> {
        let mut map = BTreeMap::new();
        for v in vehicles {
            let id = v.sysid();
            if map.insert(id, v).is_some() {
                return Err(DaemonError::Config(format!(
                    "duplicate vehicle sysid {}",
                    id.0
                )));
            }
        }
        if map.is_empty() {
            return Err(DaemonError::Config("no vehicles".into()));
        }
        if map.len() > 1 && map.contains_key(&component.sysid()) {
            return Err(DaemonError::Config(
                "the daemon may share a vehicle's sysid only for a single-vehicle mission".into(),
            ));
        }
        // One plan clock for the fleet: fresh starts wait at their first point for the others.
        let synchronized = map.len() > 1;
        for v in map.values_mut() {
            v.set_synchronized_start(synchronized);
            v.set_start_tow(component.settings().start_tow);
            v.set_feedforward(component.settings().feedforward);
        }
        let mut component = component;
        component.set_shares_vehicle_sysid(map.contains_key(&component.sysid()));
        let mut neighbours = Neighbours::default();
        neighbours.flown_here(map.keys().copied().collect());
        // Every vehicle is due at once: the first tick learns their real wake-ups.
        let due = map.keys().map(|id| (Duration::ZERO, *id)).collect();
        Ok(Self {
            component,
            vehicles: map,
            replanner: replanner.map(Arc::from),
            replans: live::Replans::default(),
            autostart,
            autostarted: false,
            autostart_waiting: String::new(),
            last_heartbeat: None,
            outputs: Vec::new(),
            wake_at: vec![Duration::ZERO; usize::from(u8::MAX) + 1],
            due,
            served: 0,
            neighbours,
            live_keepouts: Vec::new(),
            mission_keepouts: Vec::new(),
            text_id: 0,
        })
    }

    /// Tells the fleet what the mission says of vehicle `id` (flown here or by another
    /// companion): its guard priority and plan.
    pub fn know_vehicle(&mut self, id: SystemId, known: Known) {
        self.neighbours.know(id, known);
    }

    /// The neighbour tracks.
    pub fn neighbours(&self) -> &Neighbours {
        &self.neighbours
    }

    /// The live keep-outs last uploaded over the fence protocol.
    pub fn live_keepouts(&self) -> &[Keepout] {
        &self.live_keepouts
    }

    /// The daemon component.
    pub fn component(&self) -> &DaemonComponent {
        &self.component
    }

    /// A vehicle's machine.
    pub fn vehicle(&self, id: SystemId) -> Option<&VehicleMachine> {
        self.vehicles.get(&id)
    }

    /// All vehicles' states.
    pub fn states(&self) -> Vec<(SystemId, State)> {
        self.vehicles.iter().map(|(k, v)| (*k, v.state())).collect()
    }

    /// Takes the outputs produced so far.
    pub fn drain_outputs(&mut self) -> std::vec::Drain<'_, FleetOutput> {
        self.outputs.drain(..)
    }

    /// Earliest wall time at which [`Self::tick_due`] has work (the heartbeat, or the first
    /// vehicle's next setpoint or timer). O(1): the vehicles are kept ordered by wake-up.
    pub fn next_wakeup(&self, wall: Duration) -> Duration {
        let hb = self
            .last_heartbeat
            .map_or(wall, |t| t + Duration::from_secs(1));
        self.due.first().map_or(hb, |&(t, _)| t.min(hb))
    }

    /// Re-reads one vehicle's next wake-up after anything that may have changed it.
    /// Only ever earlier: a vehicle whose telemetry arrives every few milliseconds would
    /// otherwise push its 100 ms timer poll ahead of itself for good and never be ticked
    /// (its readiness wait, deadlines and link-loss check would never run).
    fn reschedule(&mut self, id: SystemId, wall: Duration) {
        let Some(v) = self.vehicles.get(&id) else {
            return;
        };
        let wake = v.next_wakeup(wall).min(self.wake_at[usize::from(id.0)]);
        self.set_wake(id, wake);
    }

    /// [`Self::reschedule`] for a vehicle just ticked: if it still claims to be due now it
    /// has nothing it can do yet (e.g. no setpoint to send), so look again a little later
    /// instead of spinning.
    fn reschedule_served(&mut self, id: SystemId, wall: Duration) {
        let Some(v) = self.vehicles.get(&id) else {
            return;
        };
        let wake = v.next_wakeup(wall).max(wall + Duration::from_micros(100));
        self.set_wake(id, wake);
    }

    fn set_wake(&mut self, id: SystemId, wake: Duration) {
        let slot = &mut self.wake_at[usize::from(id.0)];
        self.due.remove(&(*slot, id));
        *slot = wake;
        self.due.insert((wake, id));
    }

    fn reschedule_all(&mut self, wall: Duration) {
        let ids: Vec<SystemId> = self.vehicles.keys().copied().collect();
        for id in ids {
            self.reschedule(id, wall);
        }
    }

    /// Feeds one received message: telemetry to its vehicle, requests to the component.
    pub fn handle_message(&mut self, wall: Duration, inc: &Incoming) {
        if inc.sysid == self.component.sysid() && inc.compid == self.component.compid() {
            return; // our own echo
        }
        if inc.compid == crate::vehicle::AUTOPILOT_COMPONENT {
            self.neighbours.observe(wall, inc.sysid, &inc.msg);
        }
        let own = self.vehicles.get_mut(&inc.sysid).map(|v| {
            v.handle_message(wall, inc.compid, &inc.msg);
        });
        // Another system commanding one of our vehicles directly (a GCS "fly here"): a takeover.
        if own.is_none() {
            if let Some(id) = vehicle_target(&inc.msg) {
                if let Some(v) = self.vehicles.get_mut(&id) {
                    v.foreign_command(wall, inc.sysid, &inc.msg);
                    self.collect_one(id);
                    self.reschedule(id, wall);
                }
            }
        }
        // The vehicles' UTC is for checking an HP_START_TOW being set: found for a PARAM_SET
        // only, not by a search of every vehicle at every message (6 % of the CPU of a
        // 250-vehicle fleet whose autopilots send no SYSTEM_TIME).
        if matches!(inc.msg, MavMessage::PARAM_SET(_)) {
            let utc = self.utc_at(wall);
            self.component.set_utc_now(utc);
        }
        let actions =
            self.component
                .handle_at(wall.as_secs_f64(), (inc.sysid, inc.compid), &inc.msg);
        if actions.is_empty() {
            if own.is_some() {
                self.collect_one(inc.sysid);
                self.reschedule(inc.sysid, wall);
            }
            return;
        }
        for a in actions {
            self.apply(wall, a);
        }
        // A fleet command or parameter may have changed any vehicle.
        self.collect();
        self.reschedule_all(wall);
    }

    /// The vehicles' UTC (Unix s) at `wall`, from the first vehicle whose autopilot gave it.
    pub(crate) fn utc_at(&self, wall: Duration) -> Option<f64> {
        self.vehicles.values().find_map(|v| v.utc_at(wall))
    }

    /// Heartbeat, every machine's timers and due setpoints (all vehicles are ticked; the run
    /// loop uses [`Self::tick_due`]).
    pub fn tick(&mut self, wall: Duration) {
        self.heartbeat(wall);
        for v in self.vehicles.values_mut() {
            self.neighbours.show(wall, v);
            v.tick(wall);
            self.neighbours.note_clock(v.sysid(), patrol_clock(v));
        }
        self.collect();
        self.fleet_wide(wall);
        let ids: Vec<SystemId> = self.vehicles.keys().copied().collect();
        for id in ids {
            self.reschedule_served(id, wall);
        }
    }

    /// Heartbeat, then every vehicle whose wake-up ([`Self::next_wakeup`]) has come, in one
    /// pass: one wake-up of the run loop serves every vehicle due by `wall`, and vehicles not
    /// due are not visited (their timers are polled at their own wake-ups, at least every
    /// 100 ms).
    pub fn tick_due(&mut self, wall: Duration) {
        self.heartbeat(wall);
        while let Some(&(t, id)) = self.due.first() {
            if t > wall {
                break;
            }
            if let Some(v) = self.vehicles.get_mut(&id) {
                self.neighbours.show(wall, v);
                v.tick(wall);
                self.neighbours.note_clock(id, patrol_clock(v));
                self.served += 1;
            }
            self.collect_one(id);
            self.reschedule_served(id, wall);
        }
        self.fleet_wide(wall);
    }

    fn heartbeat(&mut self, wall: Duration) {
        if self
            .last_heartbeat
            .is_none_or(|t| wall >= t + Duration::from_secs(1))
        {
            self.last_heartbeat = Some(wall);
            self.outputs
                .push(FleetOutput::Send(self.component.heartbeat()));
        }
    }

    /// Autostart and the synchronised plan start: decisions that look at the whole fleet
    /// (plain state reads; the vehicles they act on are collected and rescheduled).
    fn fleet_wide(&mut self, wall: Duration) {
        for a in self.component.poll(wall.as_secs_f64()) {
            self.apply(wall, a);
        }
        self.poll_replan(wall);
        if self.autostart && !self.autostarted {
            self.autostart(wall);
        }
        if self.release_synchronized_start(wall) {
            self.collect();
            self.reschedule_all(wall);
        }
    }

    /// Starts the plans of the vehicles waiting at their first point together, once no other
    /// vehicle is still on its way there (the mission's separation check assumes the fleet's
    /// plans share one clock; transits of different lengths would skew it). Whether it did.
    fn release_synchronized_start(&mut self, wall: Duration) -> bool {
        if !self.vehicles.values().any(VehicleMachine::waiting_at_start) {
            return false;
        }
        // A start under way (arming, taking off, streaming, on its way) holds the release.
        let en_route = self.vehicles.values().any(VehicleMachine::starting);
        if en_route {
            return false;
        }
        for v in self.vehicles.values_mut() {
            v.release_start(wall);
        }
        true
    }

    /// Stops commanding every vehicle (SIGINT/SIGTERM): one hold request each, then silence.
    pub fn shutdown(&mut self) {
        for v in self.vehicles.values_mut() {
            v.shutdown();
        }
        self.collect();
    }

    fn apply(&mut self, wall: Duration, action: ComponentAction) {
        match action {
            ComponentAction::Reply(m) => self.outputs.push(FleetOutput::Send(m)),
            ComponentAction::ParamRefused(e) => self.outputs.push(FleetOutput::Send(statustext(
                mav::MavSeverity::MAV_SEVERITY_WARNING,
                &e.to_string(),
            ))),
            ComponentAction::ParamChanged(p, settings) => self.param_changed(p, &settings),
            ComponentAction::Fleet {
                command,
                requester,
                action,
            } => {
                let result = self.fleet_command(wall, action);
                self.outputs.push(FleetOutput::Send(DaemonComponent::ack(
                    command, result, requester,
                )));
            }
            ComponentAction::Keepouts(zones) => self.keepouts_changed(zones),
        }
    }

    fn param_changed(&mut self, p: Param, s: &Settings) {
        tracing::info!(param = %p, value = s.get(p), "parameter changed");
        match p {
            Param::RateHz => self
                .vehicles
                .values_mut()
                .for_each(|v| v.set_rate_hz(s.rate_hz)),
            Param::Speed => self
                .vehicles
                .values_mut()
                .for_each(|v| v.set_cruise_speed(s.speed)),
            Param::StartTow => self
                .vehicles
                .values_mut()
                .for_each(|v| v.set_start_tow(s.start_tow)),
            Param::FeedForward => self
                .vehicles
                .values_mut()
                .for_each(|v| v.set_feedforward(s.feedforward)),
            Param::Scale | Param::YawMode => self.replan_all(*s, "parameter"),
        }
    }

    /// Runs a fleet command; ACCEPTED when at least one addressed vehicle accepted it,
    /// DENIED when none did (each refusal is also announced by STATUSTEXT). A start for all
    /// is carried out for all or refused: while any vehicle would refuse it, nobody starts.
    fn fleet_command(&mut self, wall: Duration, action: FleetAction) -> mav::MavResult {
        if action == FleetAction::Start(Vehicles::All) {
            if let Some(result) = self.refuse_partial_start(wall, "start") {
                return result;
            }
        }
        let (target, cmd) = match action {
            FleetAction::Start(t) => (t, VehicleCommand::Start),
            FleetAction::Pause(t) => (t, VehicleCommand::Pause),
            FleetAction::Continue(t) => (t, VehicleCommand::Continue),
            FleetAction::Stop(t, a) => (t, VehicleCommand::Stop(a)),
        };
        let ids: Vec<SystemId> = match target {
            Vehicles::All => self.vehicles.keys().copied().collect(),
            Vehicles::One(id) if self.vehicles.contains_key(&id) => vec![id],
            Vehicles::One(id) => {
                self.outputs.push(FleetOutput::Send(statustext(
                    mav::MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("no vehicle {}", id.0),
                )));
                return mav::MavResult::MAV_RESULT_DENIED;
            }
        };
        let mut accepted = 0;
        for id in ids {
            let Some(v) = self.vehicles.get_mut(&id) else {
                continue;
            };
            match v.command(wall, cmd) {
                Ok(()) => accepted += 1,
                Err(e) => self.refused(&e),
            }
        }
        if accepted > 0 {
            mav::MavResult::MAV_RESULT_ACCEPTED
        } else {
            mav::MavResult::MAV_RESULT_DENIED
        }
    }

    fn refused(&mut self, e: &CommandError) {
        tracing::warn!(error = %e, "command refused");
        self.outputs.push(FleetOutput::Send(statustext(
            mav::MavSeverity::MAV_SEVERITY_WARNING,
            &e.to_string(),
        )));
    }

    /// Moves every vehicle's outputs to the fleet's.
    fn collect(&mut self) {
        for (id, v) in self.vehicles.iter_mut() {
            collect_from(*id, v, &mut self.outputs);
        }
    }

    /// Moves one vehicle's outputs to the fleet's.
    fn collect_one(&mut self, id: SystemId) {
        if let Some(v) = self.vehicles.get_mut(&id) {
            collect_from(id, v, &mut self.outputs);
        }
    }
}

/// The vehicle an addressed message is for: its autopilot (component 1) or all its components.
fn vehicle_target(msg: &MavMessage) -> Option<SystemId> {
    use mavlink::Message as _;
    let (system, component) = msg.target_system_id().zip(msg.target_component_id())?;
    (system != 0 && (component == 0 || component == crate::vehicle::AUTOPILOT_COMPONENT.0))
        .then_some(SystemId(system))
}

fn collect_from(id: SystemId, v: &mut VehicleMachine, out: &mut Vec<FleetOutput>) {
    for o in v.drain_outputs() {
        match o {
            Output::Send(m) => out.push(FleetOutput::Send(m)),
            Output::Row(r) => out.push(FleetOutput::Row(id, r)),
            Output::Event(e) => {
                if let Some(text) = status_line(id, &e) {
                    out.push(FleetOutput::Send(text));
                }
                out.push(FleetOutput::Event(id, e));
            }
        }
    }
}

/// A vehicle's plan clock while it patrols.
fn patrol_clock(v: &VehicleMachine) -> Option<f64> {
    (v.state() == crate::vehicle::State::Patrol).then(|| v.plan_time())
}

/// The STATUSTEXT announcing a vehicle event: every transition and every notice; the
/// autopilot's own texts are not repeated.
fn status_line(id: SystemId, e: &VehicleEvent) -> Option<MavMessage> {
    match e {
        VehicleEvent::Transition {
            to,
            reason,
            severity: s,
            ..
        } => Some(statustext(
            severity(*s),
            &format!("V{} {to}: {reason}", id.0),
        )),
        VehicleEvent::Notice { severity: s, text } => Some(statustext(severity(*s), text)),
        VehicleEvent::AutopilotText { .. } => None,
    }
}

/// The transport side of the run loop (the link hub): incoming messages from every link,
/// and outgoing messages from the daemon's component, routed by their target fields.
pub trait FleetIo {
    /// The next incoming message, or `None` when every link is closed.
    fn recv(&mut self) -> impl Future<Output = Option<Incoming>> + Send;
    /// Sends a message from the daemon's component. Transient failures (no peer yet,
    /// network unreachable) must be counted and swallowed by the implementation; an error
    /// here stops the daemon.
    fn send(&mut self, msg: MavMessage) -> impl Future<Output = Result<(), DaemonError>> + Send;
}

/// Where rows and events go (the recorder).
pub trait FleetSink {
    /// One setpoint row.
    fn row(&mut self, vehicle: SystemId, row: &TrackRow) -> Result<(), DaemonError>;
    /// One event.
    fn event(&mut self, vehicle: SystemId, event: &VehicleEvent) -> Result<(), DaemonError>;
    /// The end of one wake-up's outputs: the place to hand accumulated rows on or publish
    /// status once per batch instead of once per row.
    fn batch_done(&mut self) -> Result<(), DaemonError> {
        Ok(())
    }
    /// Whether the sink wants the fleet's [`FleetView`] now (a live view is watching and its
    /// last one is old enough); the loop asks after every turn, so this must be cheap.
    fn view_due(&mut self) -> bool {
        false
    }
    /// The fleet's view, taken because [`Self::view_due`] said so.
    fn view(&mut self, _view: FleetView) {}
    /// Flush everything to disk (on shutdown).
    fn flush(&mut self) -> Result<(), DaemonError>;
    /// A problem the operator must hear of (e.g. the log disk is full), taken once: the loop
    /// sends it as a STATUSTEXT and flies on.
    fn alert(&mut self) -> Option<String> {
        None
    }
}

/// A sink that records nothing.
#[derive(Debug, Default)]
pub struct NullSink;

impl FleetSink for NullSink {
    fn row(&mut self, _: SystemId, _: &TrackRow) -> Result<(), DaemonError> {
        Ok(())
    }
    fn event(&mut self, _: SystemId, _: &VehicleEvent) -> Result<(), DaemonError> {
        Ok(())
    }
    fn flush(&mut self) -> Result<(), DaemonError> {
        Ok(())
    }
}

/// Counts of one run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunSummary {
    /// Messages received.
    pub received: u64,
    /// Messages sent.
    pub sent: u64,
    /// Setpoint rows recorded.
    pub rows: u64,
    /// Timer wake-ups of the loop ([`Fleet::tick_due`] calls).
    pub wakeups: u64,
    /// Vehicle ticks those wake-ups made (vehicles served): with batching, several per
    /// wake-up.
    pub vehicle_ticks: u64,
    /// What the separation guard's looks cost (pairs per tick: `guard.pairs / guard.ticks`).
    pub guard: neighbours::LookCounts,
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "no SIGTERM handler; SIGINT only");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Hands the fleet's outputs to the link and the recorder. `spare` is swapped with the
/// fleet's output buffer so neither is reallocated per wake-up.
async fn flush_outputs<Io: FleetIo, S: FleetSink>(
    fleet: &mut Fleet,
    io: &mut Io,
    sink: &mut S,
    summary: &mut RunSummary,
    spare: &mut Vec<FleetOutput>,
) -> Result<(), DaemonError> {
    if fleet.outputs.is_empty() {
        return Ok(());
    }
    std::mem::swap(&mut fleet.outputs, spare);
    for o in spare.drain(..) {
        match o {
            FleetOutput::Send(m) => {
                io.send(m).await?;
                summary.sent += 1;
            }
            FleetOutput::Row(id, r) => {
                sink.row(id, &r)?;
                summary.rows += 1;
            }
            FleetOutput::Event(id, e) => sink.event(id, &e)?,
        }
    }
    sink.batch_done()?;
    if let Some(text) = sink.alert() {
        io.send(statustext(mav::MavSeverity::MAV_SEVERITY_ERROR, &text))
            .await?;
        summary.sent += 1;
    }
    Ok(())
}

/// The daemon loop: feeds incoming messages to the fleet, ticks it when its next setpoint or
/// timer is due, and on `shutdown` (e.g. [`shutdown_signal`]) stops commanding (each
/// commanded vehicle is asked once to hold) and flushes the recorder.
pub async fn run_fleet<Io, S, F>(
    mut fleet: Fleet,
    mut io: Io,
    mut sink: S,
    shutdown: F,
) -> Result<RunSummary, DaemonError>
where
    Io: FleetIo,
    S: FleetSink,
    F: Future<Output = ()>,
{
    let start = Instant::now();
    let mut summary = RunSummary::default();
    let mut spare = Vec::new();
    tokio::pin!(shutdown);
    // One timer, moved only when the fleet's next wake-up moves (re-arming a fresh timer on
    // every loop turn cost a timer-wheel insert and removal per incoming message).
    let timer = tokio::time::sleep_until(tokio::time::Instant::from_std(start));
    tokio::pin!(timer);
    let result = loop {
        let wall = start.elapsed();
        let deadline = tokio::time::Instant::from_std(start + fleet.next_wakeup(wall));
        if timer.is_elapsed() || timer.deadline() != deadline {
            timer.as_mut().reset(deadline);
        }
        tokio::select! {
            biased;
            _ = &mut shutdown => {
                tracing::info!("shutting down: releasing the vehicles");
                break Ok(());
            }
            inc = io.recv() => match inc {
                Some(inc) => {
                    summary.received += 1;
                    fleet.handle_message(start.elapsed(), &inc);
                }
                None => break Err(DaemonError::Link("all links closed".into())),
            },
            () = &mut timer => {
                summary.wakeups += 1;
                fleet.tick_due(start.elapsed());
            }
        }
        let flushed = flush_outputs(&mut fleet, &mut io, &mut sink, &mut summary, &mut spare);
        if let Err(e) = flushed.await {
            break Err(e);
        }
        if sink.view_due() {
            sink.view(fleet.view(start.elapsed()));
        }
    };
    summary.vehicle_ticks = fleet.served;
    summary.guard = fleet.neighbours().look_counts();
    let g = summary.guard;
    tracing::info!(
        wakeups = summary.wakeups,
        vehicle_ticks = summary.vehicle_ticks,
        received = summary.received,
        guard_ticks = g.ticks,
        guard_pairs = g.pairs,
        guard_scans = g.scans,
        guard_scanned = g.scanned,
        "fleet loop"
    );
    fleet.shutdown();
    let last = flush_outputs(&mut fleet, &mut io, &mut sink, &mut summary, &mut spare).await;
    let flushed = sink.flush();
    result.and(last).and(flushed).map(|()| summary)
}

#[cfg(test)]
mod tests;
