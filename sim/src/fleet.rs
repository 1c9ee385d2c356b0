//! The fleet: N vehicles, one simulated clock, routing between vehicles and links, and the
//! ground-truth recording.
//!
//! One task owns every vehicle, so the simulation is a plain loop with no locks: each physics
//! tick steps every vehicle by `dt` (default 1/400 s) in sysid order, then lets each emit its
//! telemetry at the new time. Messages from links are handled between ticks, at the current
//! simulated time, and every time a vehicle reports comes from that clock. Given the seed and
//! the sequence of (simulated time, message) it received, a run is exactly reproducible.
//!
//! Clock modes ([`ClockMode`]):
//! - `RealTime { speedup }`: simulated time runs `speedup` times faster than the wall clock.
//!   When the host cannot keep up, the simulation runs late rather than skipping ticks. The
//!   stall limit is in wall time, so any speedup runs (at 200x the clock is simply always a
//!   little behind, by the wake-up latency).
//! - `AsFastAsPossible` (`--speedup 0`): no wall-clock pacing; time runs in 20 ms slices of
//!   simulated time with a yield to the link tasks between slices, and telemetry stays on
//!   simulated time: a client sees what it would see at a very high speedup, and its messages
//!   are handled at most one slice after they arrive. The clock does wait for clients (TCP, or
//!   UDP on this host) that fall more than 2 s of simulated time behind in reading ([`pace`]).
//! - `Lockstep`: time advances only when the control port says `step SECONDS`; messages are
//!   handled at once at the paused time. A client that waits for a reply to its last command
//!   before stepping gets bit-identical runs whatever the machine load.
//!
//! Routing: a vehicle hears a link it is attached to (its own default links, plus the shared
//! `--link`s). A message with a target_system goes to that vehicle only; target 0 or no target
//! goes to every vehicle on the link. A vehicle's `Dest::All` goes to all its links.

pub mod control;
pub mod pace;
mod recorder;
mod router;
pub mod schedule;
mod sim_vehicle;

use std::future::Future;
use std::io;
use std::path::PathBuf;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;
use tracing::{info, warn};

use crate::links::{self, EndpointSpec, FaultConfig, Inbound, LinkError, LinkHandle, OutFrame};
use crate::mavio::MavMessage;
use crate::physics::BodyState;
use crate::protocol::{Dest, LinkId, Outgoing};

pub use recorder::{Recorder, TRUTH_HEADER};
pub use router::Router;
use schedule::{Action, RebootSpec, Schedule};

/// Inbound frames queued for the fleet before links start dropping them.
const INBOUND_QUEUE: usize = 8192;
/// Ticks run back to back before the loop looks at its channels again.
const MAX_BATCH: u32 = 400;
/// In real time, at most this much simulated time (µs) runs before the link tasks get to
/// deliver new frames: after a stall of the process, the catch-up must not fly a second of
/// simulated time on setpoints that are already waiting, unread, in the sockets (PX4's
/// offboard-loss timeout would fire, and every vehicle would lag its stream).
const REALTIME_BATCH_US: u64 = 20_000;
/// In real time, the most wall time (µs) the fleet may be behind the wall clock before it gives
/// the lag up and runs late, as SITL does. Catching up a longer stall in a burst would fly that
/// time on the setpoints of before the stall: the companion computer, which follows the
/// vehicle's clock, gets no chance to answer in between. It is wall time, not simulated time:
/// at 200x one millisecond of timer slack is already 200 ms of simulated time, and a limit in
/// simulated time made every wake-up look like a stall (the clock never advanced above ~100x).
const MAX_CATCH_UP_WALL_US: f64 = 100_000.0;

/// What the fleet needs from a vehicle. [`crate::protocol::SimVehicle`] is the real one; tests
/// use doubles.
pub trait Vehicle {
    fn sysid(&self) -> u8;
    fn attach_link(&mut self, link: LinkId);
    /// Handle one received message at simulated time `now_us`.
    fn handle(
        &mut self,
        now_us: u64,
        link: LinkId,
        sender: (u8, u8),
        msg: &MavMessage,
        out: &mut Vec<Outgoing>,
    );
    /// Advance physics from `now_us` by `dt` seconds.
    fn step(&mut self, now_us: u64, dt: f64);
    /// Emit whatever is due at `now_us` (telemetry, timeouts).
    fn poll(&mut self, now_us: u64, out: &mut Vec<Outgoing>);
    /// Restart the autopilot `now_us` after its boot (its own clock); the fleet then runs its
    /// time from 0 again.
    fn reboot(&mut self, now_us: u64);
    fn truth(&self) -> &BodyState;
    fn mode_name(&self) -> &str;
    fn armed(&self) -> bool;
    /// SET_POSITION_TARGET_* received so far (any mode), for the control port's `status`:
    /// tests check that a companion stopped streaming. Doubles that do not count report 0.
    fn setpoints_received(&self) -> u64 {
        0
    }
    /// Simulated time of the newest setpoint received.
    fn last_setpoint_us(&self) -> Option<u64> {
        None
    }
}

/// How simulated time relates to the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClockMode {
    RealTime { speedup: f64 },
    AsFastAsPossible,
    Lockstep,
}

/// Ground-truth CSV settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordConfig {
    pub path: PathBuf,
    pub rate_hz: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FleetConfig {
    /// Physics rate, Hz.
    pub rate_hz: f64,
    pub clock: ClockMode,
    pub record: Option<RecordConfig>,
    /// Stop after this much simulated time.
    pub duration_s: Option<f64>,
    /// Link cuts and reboots at given simulated times (`--cut`, `--reboot`).
    pub schedule: Schedule,
    /// Vehicles powered on late (`--power-on SYSID@SECONDS`): silent until then, then booting
    /// from `time_boot_ms` 0, as a vehicle switched on after the others.
    pub power_on: Vec<RebootSpec>,
}

impl Default for FleetConfig {
    fn default() -> Self {
        FleetConfig {
            rate_hz: 400.0,
            clock: ClockMode::RealTime { speedup: 1.0 },
            record: None,
            duration_s: None,
            schedule: Schedule::default(),
            power_on: Vec::new(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    #[error("physics rate must be between 1 and 100000 Hz, got {0}")]
    BadRate(f64),
    #[error("speedup must be a finite number > 0, got {0}")]
    BadSpeedup(f64),
    #[error("record rate must be > 0 Hz, got {0}")]
    BadRecordRate(f64),
    #[error("duplicate system id {0}")]
    DuplicateSysid(u8),
    #[error("no vehicle {0}")]
    NoSuchVehicle(usize),
    #[error("the fault schedule names link {0}, but there is no such link")]
    NoSuchLink(u16),
    #[error("the fault schedule reboots system id {0}, but there is no such vehicle")]
    NoSuchSysid(u8),
    #[error("cannot write {path}: {source}")]
    Record { path: PathBuf, source: io::Error },
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// Which vehicles a new link serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    Vehicle(usize),
    All,
}

/// Assembles vehicles and links, then becomes a [`Fleet`].
pub struct FleetBuilder<V: Vehicle> {
    vehicles: Vec<V>,
    router: Router,
    links: Vec<LinkHandle>,
    inbound_tx: mpsc::Sender<Inbound>,
    inbound_rx: mpsc::Receiver<Inbound>,
    seed: u64,
}

impl<V: Vehicle> FleetBuilder<V> {
    pub fn new(vehicles: Vec<V>, seed: u64) -> Result<FleetBuilder<V>, FleetError> {
        let sysids: Vec<u8> = vehicles.iter().map(|v| v.sysid()).collect();
        for (i, s) in sysids.iter().enumerate() {
            if sysids[..i].contains(s) {
                return Err(FleetError::DuplicateSysid(*s));
            }
        }
        let (inbound_tx, inbound_rx) = mpsc::channel(INBOUND_QUEUE);
        Ok(FleetBuilder {
            router: Router::new(&sysids),
            vehicles,
            links: Vec::new(),
            inbound_tx,
            inbound_rx,
            seed,
        })
    }

    pub fn vehicles(&self) -> &[V] {
        &self.vehicles
    }

    /// Open an endpoint for one vehicle or for all; returns the new link's handle.
    pub async fn add_link(
        &mut self,
        spec: &EndpointSpec,
        global_faults: FaultConfig,
        scope: Scope,
    ) -> Result<&LinkHandle, FleetError> {
        if let Scope::Vehicle(i) = scope {
            if i >= self.vehicles.len() {
                return Err(FleetError::NoSuchVehicle(i));
            }
        }
        let id = LinkId(self.links.len() as u16);
        let faults = spec.faults.over(global_faults);
        let handle = links::open(id, spec, faults, self.seed, self.inbound_tx.clone()).await?;
        let members: Vec<usize> = match scope {
            Scope::Vehicle(i) => vec![i],
            Scope::All => (0..self.vehicles.len()).collect(),
        };
        for i in members {
            self.router.attach(i, id);
            self.vehicles[i].attach_link(id);
        }
        self.links.push(handle);
        Ok(&self.links[self.links.len() - 1])
    }

    /// The readiness line of a link: `listening tcp 127.0.0.1:5760 sysid 1 link 0`.
    pub fn announce(&self, link: &LinkHandle) -> String {
        let members: Vec<String> = self
            .vehicles
            .iter()
            .enumerate()
            .filter(|(i, _)| self.router.is_attached(*i, link.id()))
            .map(|(_, v)| v.sysid().to_string())
            .collect();
        let who = if members.len() > 1 && members.len() == self.vehicles.len() {
            "all".to_string()
        } else {
            members.join(",")
        };
        format!("{} sysid {} link {}", link.addr(), who, link.id().0)
    }

    pub fn links(&self) -> &[LinkHandle] {
        &self.links
    }

    pub fn build(self, cfg: FleetConfig) -> Result<Fleet<V>, FleetError> {
        if !(1.0..=100_000.0).contains(&cfg.rate_hz) {
            return Err(FleetError::BadRate(cfg.rate_hz));
        }
        if let ClockMode::RealTime { speedup } = cfg.clock {
            if !(speedup.is_finite() && speedup > 0.0) {
                return Err(FleetError::BadSpeedup(speedup));
            }
        }
        let recorder = match &cfg.record {
            Some(r) => Some(Recorder::create(&r.path, r.rate_hz)?),
            None => None,
        };
        for a in cfg.schedule.actions() {
            match *a {
                Action::Cut(control::LinkSel::One(n))
                | Action::Restore(control::LinkSel::One(n))
                    if usize::from(n) >= self.links.len() =>
                {
                    return Err(FleetError::NoSuchLink(n));
                }
                Action::Reboot(id) if !self.vehicles.iter().any(|v| v.sysid() == id) => {
                    return Err(FleetError::NoSuchSysid(id));
                }
                _ => {}
            }
        }
        let mut boot_us = vec![0; self.vehicles.len()];
        for p in &cfg.power_on {
            let i = self
                .vehicles
                .iter()
                .position(|v| v.sysid() == p.sysid)
                .ok_or(FleetError::NoSuchSysid(p.sysid))?;
            boot_us[i] = (p.at_s * 1e6).round() as u64;
        }
        for l in &self.links {
            l.set_paced(cfg.clock == ClockMode::AsFastAsPossible);
        }
        let dt_us = (1e6 / cfg.rate_hz).round().max(1.0) as u64;
        let n = self.vehicles.len();
        let (control_tx, control_rx) = mpsc::channel(64);
        Ok(Fleet {
            vehicles: self.vehicles,
            boot_us,
            boots: vec![0; n],
            schedule: cfg.schedule,
            router: self.router,
            links: self.links,
            inbound_rx: self.inbound_rx,
            control_tx,
            control_rx,
            now_us: 0,
            dt_us,
            end_us: cfg.duration_s.map(|d| (d.max(0.0) * 1e6).round() as u64),
            clock: cfg.clock,
            recorder,
            out: Vec::with_capacity(64),
            ticks: 0,
            handled: 0,
            unrouted: 0,
        })
    }
}

/// A request from the control port; the reply is one or more lines, the last `ok ...` or
/// `error: ...`.
#[derive(Debug)]
pub struct ControlRequest {
    pub cmd: control::Command,
    pub reply: oneshot::Sender<String>,
}

/// What a finished run reports.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetSummary {
    pub sim_time_us: u64,
    pub ticks: u64,
    pub handled: u64,
    pub unrouted: u64,
    pub wall: Duration,
}

/// The running simulation. Build it with [`FleetBuilder`], then [`Fleet::run`] it.
pub struct Fleet<V: Vehicle> {
    vehicles: Vec<V>,
    /// Fleet time at which each vehicle last booted: a vehicle runs on its own clock,
    /// `now_us - boot_us[i]`, which a reboot restarts at 0. Before its first boot
    /// (`--power-on`) a vehicle is off: no physics, no telemetry, deaf.
    boot_us: Vec<u64>,
    /// Reboots of each vehicle so far (the control port's `status`).
    boots: Vec<u32>,
    schedule: Schedule,
    router: Router,
    links: Vec<LinkHandle>,
    inbound_rx: mpsc::Receiver<Inbound>,
    control_tx: mpsc::Sender<ControlRequest>,
    control_rx: mpsc::Receiver<ControlRequest>,
    now_us: u64,
    dt_us: u64,
    end_us: Option<u64>,
    clock: ClockMode,
    recorder: Option<Recorder>,
    out: Vec<Outgoing>,
    ticks: u64,
    handled: u64,
    unrouted: u64,
}

impl<V: Vehicle> Fleet<V> {
    /// A sender for control requests (what the control port uses).
    pub fn control(&self) -> mpsc::Sender<ControlRequest> {
        self.control_tx.clone()
    }

    pub fn links(&self) -> &[LinkHandle] {
        &self.links
    }

    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    pub fn vehicles(&self) -> &[V] {
        &self.vehicles
    }

    /// One physics tick for every vehicle, then telemetry at the new time.
    pub fn tick(&mut self) {
        while let Some(a) = self.schedule.next_due(self.now_us) {
            // `build` checked that the schedule names only links and vehicles that exist.
            if let Err(e) = self.apply(a) {
                warn!("scheduled fault skipped: {e}");
            }
        }
        let dt = self.dt_us as f64 * 1e-6;
        let t0 = self.now_us;
        for (v, boot) in self.vehicles.iter_mut().zip(&self.boot_us) {
            if let Some(local) = t0.checked_sub(*boot) {
                v.step(local, dt);
            }
        }
        self.now_us += self.dt_us;
        self.ticks += 1;
        for i in 0..self.vehicles.len() {
            let Some(local) = self.local_us(i) else {
                continue;
            };
            self.vehicles[i].poll(local, &mut self.out);
            self.route_out(i);
        }
        self.record();
    }

    /// Carry out a scheduled (or control-port) fault; an error names what does not exist.
    fn apply(&mut self, action: Action) -> Result<(), String> {
        match action {
            Action::Cut(sel) | Action::Restore(sel) => {
                let cut = matches!(action, Action::Cut(_));
                info!(t_us = self.now_us, ?sel, cut, "link cut/restore");
                match sel {
                    control::LinkSel::All => self.links.iter().for_each(|l| l.set_cut(cut)),
                    control::LinkSel::One(n) => match self.links.get(usize::from(n)) {
                        Some(l) => l.set_cut(cut),
                        None => return Err(format!("no link {n}")),
                    },
                }
            }
            Action::Reboot(sysid) => {
                let i = self
                    .vehicles
                    .iter()
                    .position(|v| v.sysid() == sysid)
                    .ok_or_else(|| format!("no vehicle with system id {sysid}"))?;
                let local = self.local_us(i).unwrap_or(0);
                info!(
                    t_us = self.now_us,
                    sysid,
                    uptime_us = local,
                    "autopilot reboot"
                );
                self.vehicles[i].reboot(local);
                self.boot_us[i] = self.now_us;
                self.boots[i] += 1;
            }
        }
        Ok(())
    }

    /// Vehicle `i`'s own clock now; `None` while it is not powered on yet.
    fn local_us(&self, i: usize) -> Option<u64> {
        self.now_us.checked_sub(self.boot_us[i])
    }

    /// Handle one received message at the current simulated time.
    pub fn handle_inbound(&mut self, inb: Inbound) {
        let targets = self.router.inbound_targets(inb.link, &inb.msg);
        if targets.is_empty() {
            self.unrouted += 1;
        }
        for i in targets {
            let Some(local) = self.local_us(i) else {
                continue;
            };
            self.handled += 1;
            self.vehicles[i].handle(local, inb.link, inb.sender, &inb.msg, &mut self.out);
            self.route_out(i);
        }
    }

    fn route_out(&mut self, vehicle: usize) {
        if self.out.is_empty() {
            return;
        }
        let sysid = self.vehicles[vehicle].sysid();
        let now_us = self.now_us;
        let mut out = std::mem::take(&mut self.out);
        for o in out.drain(..) {
            match o.dest {
                Dest::Link(l) => {
                    if self.router.is_attached(vehicle, l) {
                        if let Some(h) = self.links.get(usize::from(l.0)) {
                            h.send(OutFrame {
                                sysid,
                                compid: 1,
                                msg: o.msg,
                                t_us: now_us,
                            });
                        }
                    }
                }
                Dest::All => {
                    let links = &self.links;
                    let send = |l: &LinkId, msg: MavMessage| {
                        if let Some(h) = links.get(usize::from(l.0)) {
                            h.send(OutFrame {
                                sysid,
                                compid: 1,
                                msg,
                                t_us: now_us,
                            });
                        }
                    };
                    if let Some((last, rest)) = self.router.links_of(vehicle).split_last() {
                        for l in rest {
                            send(l, o.msg.clone());
                        }
                        send(last, o.msg);
                    }
                }
            }
        }
        self.out = out;
    }

    fn record(&mut self) {
        if let Some(r) = &mut self.recorder {
            if let Err(e) = r.maybe_write(self.now_us, &self.vehicles) {
                warn!("truth recording stopped: {e}");
                self.recorder = None;
            }
        }
    }

    /// Ticks per slice between two looks at the channels (REALTIME_BATCH_US of simulated time).
    fn realtime_batch(&self) -> u32 {
        u32::try_from((REALTIME_BATCH_US / self.dt_us.max(1)).max(1))
            .unwrap_or(MAX_BATCH)
            .min(MAX_BATCH)
    }

    /// `--speedup 0`: the same slice as in real time, then a yield: the link tasks deliver what
    /// arrived and write what was sent, so a client's reply lands within 20 ms of simulated
    /// time, as it would at any speedup. But not while a client is too far behind
    /// ([`pace`]): false if the clock waits for one.
    fn fast_slice(&mut self, waits: &mut pace::Waits) -> bool {
        if pace::clients_behind(&self.links, self.now_us) {
            waits.waiting();
            return false;
        }
        waits.running();
        for _ in 0..self.realtime_batch() {
            if self.finished() {
                break;
            }
            self.tick();
            self.drain_inbound();
        }
        true
    }

    fn drain_inbound(&mut self) {
        while let Ok(inb) = self.inbound_rx.try_recv() {
            self.handle_inbound(inb);
        }
    }

    fn finished(&self) -> bool {
        self.end_us.is_some_and(|e| self.now_us >= e)
    }

    /// Run until `shutdown` resolves, the duration elapses, or the control port says `quit`.
    /// The truth file is flushed on every exit path.
    pub async fn run(
        mut self,
        shutdown: impl Future<Output = ()>,
    ) -> Result<FleetSummary, FleetError> {
        tokio::pin!(shutdown);
        let wall0 = Instant::now();
        // Wall-clock anchor of the real-time mapping; re-anchored after a stall so that a
        // late simulation does not race to "catch up" in a burst.
        let mut anchor = (wall0, self.now_us);
        let mut late_warned = false;
        let mut step_target: Option<(u64, oneshot::Sender<String>)> = None;
        let mut waits = pace::Waits::default();
        self.record();
        loop {
            // 1. Run the ticks that are due.
            let mut busy = false;
            let mut waiting = false;
            match self.clock {
                ClockMode::RealTime { speedup } => {
                    let elapsed = anchor.0.elapsed().as_secs_f64();
                    let mut target = anchor.1 + (elapsed * speedup * 1e6) as u64;
                    let lag = target.saturating_sub(self.now_us);
                    if lag as f64 / speedup > MAX_CATCH_UP_WALL_US {
                        if !late_warned {
                            warn!(
                                lag_sim_ms = lag / 1000,
                                "simulation cannot keep up with the wall clock; running late"
                            );
                            late_warned = true;
                        }
                        anchor = (Instant::now(), self.now_us);
                        target = self.now_us;
                    }
                    let batch = self.realtime_batch();
                    let mut n = 0;
                    while self.now_us + self.dt_us <= target && n < batch && !self.finished() {
                        self.tick();
                        self.drain_inbound();
                        n += 1;
                    }
                    busy = n == batch;
                }
                ClockMode::AsFastAsPossible => {
                    busy = self.fast_slice(&mut waits);
                    waiting = !busy;
                }
                ClockMode::Lockstep => {
                    if let Some((t, _)) = &step_target {
                        let t = *t;
                        let mut n = 0;
                        while self.now_us < t && n < MAX_BATCH && !self.finished() {
                            self.tick();
                            self.drain_inbound();
                            n += 1;
                        }
                        if self.now_us >= t || self.finished() {
                            if let Some((_, reply)) = step_target.take() {
                                let _ = reply.send(format!("ok t_us={}", self.now_us));
                            }
                        } else {
                            busy = true;
                        }
                    }
                }
            }
            if self.finished() {
                info!(t_us = self.now_us, "duration reached");
                break;
            }
            // 2. Wait for the next tick, a message or a control request.
            let next_tick = match self.clock {
                ClockMode::RealTime { speedup } => {
                    let next_us = (self.now_us + self.dt_us).saturating_sub(anchor.1);
                    Some(anchor.0 + Duration::from_secs_f64(next_us as f64 / (speedup * 1e6)))
                }
                ClockMode::AsFastAsPossible if waiting => Some(Instant::now() + pace::PACE_POLL),
                _ => None,
            };
            tokio::select! {
                biased;
                _ = &mut shutdown => {
                    info!(t_us = self.now_us, "shutdown requested");
                    break;
                }
                Some(req) = self.control_rx.recv() => {
                    if self.on_control(req, &mut step_target) {
                        break;
                    }
                }
                Some(inb) = self.inbound_rx.recv() => self.handle_inbound(inb),
                _ = tokio::task::yield_now(), if busy => {}
                _ = sleep_until_opt(next_tick), if !busy && next_tick.is_some() => {}
            }
        }
        if let Some((_, reply)) = step_target.take() {
            let _ = reply.send(format!("error: stopped at t_us={}", self.now_us));
        }
        if self.clock == ClockMode::AsFastAsPossible {
            waits.log();
        }
        self.flush()?;
        Ok(FleetSummary {
            sim_time_us: self.now_us,
            ticks: self.ticks,
            handled: self.handled,
            unrouted: self.unrouted,
            wall: wall0.elapsed(),
        })
    }

    fn flush(&mut self) -> Result<(), FleetError> {
        if let Some(r) = &mut self.recorder {
            r.flush()?;
        }
        for l in &self.links {
            l.close();
        }
        Ok(())
    }

    fn apply_reply(&mut self, action: Action) -> String {
        match self.apply(action) {
            Ok(()) => "ok".to_string(),
            Err(e) => format!("error: {e}"),
        }
    }

    /// Apply a control request; true means stop.
    fn on_control(
        &mut self,
        req: ControlRequest,
        step_target: &mut Option<(u64, oneshot::Sender<String>)>,
    ) -> bool {
        use control::Command;
        let reply = match req.cmd {
            Command::Cut(sel) => self.apply_reply(Action::Cut(sel)),
            Command::Restore(sel) => self.apply_reply(Action::Restore(sel)),
            Command::Reboot(sysid) => self.apply_reply(Action::Reboot(sysid)),
            Command::Status => {
                let mut s = String::new();
                for l in &self.links {
                    s.push_str(&format!(
                        "link {} {} cut={} {}\n",
                        l.id().0,
                        l.addr(),
                        u8::from(l.is_cut()),
                        l.counters()
                    ));
                }
                for (v, boots) in self.vehicles.iter().zip(&self.boots) {
                    let (p, vel) = (v.truth().pos, v.truth().vel);
                    s.push_str(&format!(
                        "vehicle {} mode={} armed={} n={:.3} e={:.3} d={:.3} vn={:.3} ve={:.3} vd={:.3} landed={} setpoints={} last_sp_us={} boots={}\n",
                        v.sysid(),
                        v.mode_name(),
                        u8::from(v.armed()),
                        p.x,
                        p.y,
                        p.z,
                        vel.x,
                        vel.y,
                        vel.z,
                        u8::from(v.truth().landed),
                        v.setpoints_received(),
                        v.last_setpoint_us()
                            .map_or_else(|| "-".to_string(), |t| t.to_string()),
                        boots
                    ));
                }
                s.push_str(&format!("ok t_us={}", self.now_us));
                s
            }
            Command::Time => format!("ok t_us={}", self.now_us),
            Command::Step(secs) => {
                if self.clock != ClockMode::Lockstep {
                    "error: step needs --lockstep".to_string()
                } else if step_target.is_some() {
                    "error: a step is already running".to_string()
                } else {
                    let t = self.now_us + (secs * 1e6).round() as u64;
                    *step_target = Some((t, req.reply));
                    return false;
                }
            }
            Command::Quit => {
                let _ = req.reply.send(format!("ok t_us={}", self.now_us));
                return true;
            }
        };
        let _ = req.reply.send(reply);
        false
    }
}

async fn sleep_until_opt(t: Option<Instant>) {
    match t {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}
