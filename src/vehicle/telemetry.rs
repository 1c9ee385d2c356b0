//! What the autopilot tells the machine: heartbeats, positions, acks, texts, and the
//! telemetry requests that make it talk (ArduPilot sends nothing until asked).

use super::feedforward;
use super::frames::{self, GeoPoint};
use super::machine::{Join, Phase};
use super::{
    ComponentId, Flavour, MavMessage, ModeTarget, Origin, Output, Severity, VehicleEvent,
    VehicleMachine, AUTOPILOT_COMPONENT,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use std::time::Duration;

/// A position older than this (vehicle seconds) is not used for decisions.
pub(super) const POSITION_FRESH_S: f64 = 1.0;
/// A vehicle is discovered once its boot clock has taken this many stamps without going
/// back (two interleaving clocks go back every other stamp or so).
const STEADY_STAMPS: u32 = 5;
/// Telemetry requests are repeated this often while data is missing.
const STREAM_RETRY_S: f64 = 2.0;

/// One reported position, in mission ENU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Fix {
    pub enu: Vector3<f64>,
    /// Velocity, mission ENU (`None`: the report had none usable).
    pub vel: Option<Vector3<f64>>,
    pub rel_alt: f64,
    pub vtime: f64,
    pub wall: Duration,
}

/// What the machine knows of the autopilot.
#[derive(Debug, Clone, Default)]
pub(super) struct Autopilot {
    pub flavour: Option<Flavour>,
    pub armed: bool,
    pub mode: Option<u32>,
    pub last_hb_wall: Option<Duration>,
    pub fix: Option<Fix>,
    pub home_alt_amsl: Option<f64>,
    /// The vehicle's own altitude AMSL (GLOBAL_POSITION_INT.alt, m) and the vehicle time it
    /// was heard: what PX4 aims a take-off from (its home moves at arming).
    pub alt_amsl: Option<(f64, f64)>,
    pub heading_enu: Option<f64>,
    /// The thrust axis (mission ENU) of the latest ATTITUDE, and its vehicle time.
    pub thrust_axis: Option<(Vector3<f64>, f64)>,
    pub landed: Option<mav::MavLandedState>,
    /// ArduPilot's EKF origin (GPS_GLOBAL_ORIGIN): the reference of its LOCAL_NED frame.
    pub ekf_origin: Option<GeoPoint>,
    /// Home (HOME_POSITION), geodetic: anchors neighbours' positions in a local mission.
    pub home: Option<GeoPoint>,
    /// UTC − vehicle clock (s), from SYSTEM_TIME once the autopilot has GPS time.
    pub utc_offset: Option<f64>,
}

impl Autopilot {
    /// Whether the last heartbeat shows our control mode (OFFBOARD / GUIDED).
    pub fn in_control(&self) -> bool {
        self.is_mode(ModeTarget::Control)
    }

    pub fn is_mode(&self, target: ModeTarget) -> bool {
        self.mode
            .zip(self.flavour)
            .is_some_and(|(m, fl)| fl.is_mode(m, target))
    }

    pub fn fresh_fix(&self, v: f64) -> Option<Fix> {
        self.fix.filter(|f| v - f.vtime <= POSITION_FRESH_S)
    }
}

/// Telemetry requests: when they were last made and whether they are owed.
#[derive(Debug, Clone, Default)]
pub(super) struct StreamRequests {
    /// Wall time of the last request (the vehicle clock stalls when telemetry stops).
    pub requested_wall: Option<Duration>,
    pub wanted: bool,
}

impl VehicleMachine {
    /// Feeds one message received from this vehicle's system (`compid` = sender component).
    pub fn handle_message(&mut self, wall: Duration, compid: ComponentId, msg: &MavMessage) {
        if compid != AUTOPILOT_COMPONENT {
            return;
        }
        match msg {
            MavMessage::HEARTBEAT(hb) => self.on_heartbeat(wall, hb),
            MavMessage::LOCAL_POSITION_NED(p) => {
                self.stamp(wall, p.time_boot_ms);
                if self.cfg.origin == Origin::Local {
                    let ned = Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                    let vel = Vector3::new(f64::from(p.vx), f64::from(p.vy), f64::from(p.vz));
                    let vel = finite(vel).map(|v| frames::ned_to_enu(&v));
                    if ned.iter().all(|c| c.is_finite()) {
                        let enu = self.cfg.home_enu + frames::ned_to_enu(&ned);
                        self.on_fix(wall, enu, vel, -ned.z);
                    }
                }
            }
            MavMessage::GLOBAL_POSITION_INT(g) => self.on_global_position(wall, g),
            MavMessage::ATTITUDE(a) => {
                self.stamp(wall, a.time_boot_ms);
                if a.yaw.is_finite() {
                    self.ap.heading_enu = Some(frames::yaw_ned_to_enu(f64::from(a.yaw)));
                }
                let (r, p, y) = (f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw));
                let axis = feedforward::thrust_axis_enu(r, p, y);
                let v = self.clock.now(wall);
                self.ap.thrust_axis = finite(axis).zip(v);
            }
            MavMessage::GPS_GLOBAL_ORIGIN(o) => {
                let p = GeoPoint {
                    lat_deg: f64::from(o.latitude) / 1e7,
                    lon_deg: f64::from(o.longitude) / 1e7,
                    alt_m: f64::from(o.altitude) / 1000.0,
                };
                if p.lat_deg.abs() <= 90.0
                    && p.lon_deg.abs() <= 180.0
                    && (o.latitude, o.longitude) != (0, 0)
                {
                    self.ap.ekf_origin = Some(p);
                }
            }
            MavMessage::HOME_POSITION(h) => {
                self.ap.home_alt_amsl = Some(f64::from(h.altitude) / 1000.0);
                let home = GeoPoint {
                    lat_deg: f64::from(h.latitude) / 1e7,
                    lon_deg: f64::from(h.longitude) / 1e7,
                    alt_m: f64::from(h.altitude) / 1000.0,
                };
                if home.lat_deg.abs() <= 90.0 && home.lon_deg.abs() <= 180.0 {
                    self.ap.home = Some(home);
                }
            }
            MavMessage::SYSTEM_TIME(t) => {
                self.stamp(wall, t.time_boot_ms);
                // 0 until the autopilot has GPS time (ArduPilot); the two fields are sampled
                // together, so their difference is the offset to the millisecond.
                if t.time_unix_usec > 0 {
                    let offset = t.time_unix_usec as f64 / 1e6 - f64::from(t.time_boot_ms) / 1e3;
                    self.ap.utc_offset = Some(offset);
                }
            }
            MavMessage::COMMAND_ACK(ack) => {
                let v = self.clock.now(wall).unwrap_or(self.state_since_v);
                self.on_ack(v, ack);
            }
            MavMessage::EXTENDED_SYS_STATE(x) => {
                self.ap.landed = Some(x.landed_state);
                let on_ground = x.landed_state == mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND;
                if let Phase::Ending(e) = self.phase {
                    if e.handed_back && on_ground {
                        let v = self.clock.now(wall).unwrap_or(self.state_since_v);
                        self.set_phase(Phase::Done, v, "landed (on ground)", Severity::Info);
                    }
                }
            }
            MavMessage::SYS_STATUS(s) => self.safety.readiness.sys_status(
                s.onboard_control_sensors_present.bits(),
                s.onboard_control_sensors_health.bits(),
            ),
            MavMessage::GPS_RAW_INT(g) => self.safety.readiness.gps(g.fix_type as u8),
            MavMessage::EKF_STATUS_REPORT(e) => self.safety.readiness.ekf(e.flags.bits()),
            MavMessage::STATUSTEXT(s) => {
                let text = String::from_utf8_lossy(s.text.as_ref())
                    .trim_end_matches('\0')
                    .to_string();
                tracing::info!(vehicle = self.cfg.sysid.0, %text, "autopilot says");
                self.safety.autopilot_text(&text);
                self.outputs
                    .push(Output::Event(VehicleEvent::AutopilotText {
                        severity: s.severity as u8,
                        text,
                    }));
            }
            _ => {}
        }
    }

    fn on_global_position(&mut self, wall: Duration, g: &mav::GLOBAL_POSITION_INT_DATA) {
        self.stamp(wall, g.time_boot_ms);
        let alt = f64::from(g.alt) / 1000.0;
        if let Some(v) = self.clock.now(wall) {
            self.ap.alt_amsl = Some((alt, v));
        }
        if g.hdg != u16::MAX {
            let hdg_ned = (f64::from(g.hdg) / 100.0).to_radians();
            self.ap.heading_enu = Some(frames::yaw_ned_to_enu(hdg_ned));
        }
        let Origin::Global(origin) = self.cfg.origin else {
            return;
        };
        let Some(home_alt) = self.ap.home_alt_amsl else {
            return;
        };
        let rel_alt = f64::from(g.relative_alt) / 1000.0;
        let p = GeoPoint {
            lat_deg: f64::from(g.lat) / 1e7,
            lon_deg: f64::from(g.lon) / 1e7,
            alt_m: home_alt + rel_alt,
        };
        let enu = frames::geodetic_to_enu(&origin, &p);
        // cm/s, NED.
        let ned = Vector3::new(f64::from(g.vx), f64::from(g.vy), f64::from(g.vz)) / 100.0;
        if enu.iter().all(|c| c.is_finite()) {
            self.on_fix(wall, enu, Some(frames::ned_to_enu(&ned)), rel_alt);
        }
    }

    fn on_fix(
        &mut self,
        wall: Duration,
        enu: Vector3<f64>,
        vel: Option<Vector3<f64>>,
        rel_alt: f64,
    ) {
        let vtime = self.clock.now(wall).unwrap_or(0.0);
        self.ap.fix = Some(Fix {
            enu,
            vel,
            rel_alt,
            vtime,
            wall,
        });
        let v = vtime;
        match self.phase {
            // Discovered once its clock has run steadily for a moment: two autopilots with
            // one system id (their clocks interleave) never are, so no start can arm both.
            Phase::Discovering
                if self.ap.flavour.is_some() && self.clock.steady_stamps() >= STEADY_STAMPS =>
            {
                self.streams.wanted = self.ap.home_alt_amsl.is_none();
                // Discovered: ready for a start. Nothing arms before an explicit start.
                self.set_phase(Phase::Ready, v, "discovered", Severity::Info);
            }
            Phase::TakingOff(l) => self.takeoff_progress(v, l),
            Phase::LinkLost {
                prior,
                back_wall: Some(back),
            } if wall >= back => self.on_link_restored(v, prior),
            _ => {}
        }
    }

    fn on_heartbeat(&mut self, wall: Duration, hb: &mav::HEARTBEAT_DATA) {
        let Some(fl) = Flavour::from_autopilot(hb.autopilot as u8) else {
            return;
        };
        let v = self.clock.now(wall).unwrap_or(self.state_since_v);
        if self.ap.flavour.is_none() {
            self.ap.flavour = Some(fl);
            self.streams.wanted = true;
            let text = format!("V{} discovered: {fl:?}", self.cfg.sysid.0);
            self.notice(Severity::Info, text);
            self.request_streams(wall);
        }
        let prev_mode = self.ap.mode;
        self.ap.mode = Some(hb.custom_mode);
        self.ap.armed = hb
            .base_mode
            .contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        self.ap.last_hb_wall = Some(wall);

        if let Phase::LinkLost { back_wall, .. } = &mut self.phase {
            *back_wall = Some(wall);
            // Ask again for the telemetry (ArduPilot forgets per-link stream rates).
            self.request_streams(wall);
            let text = format!("V{} heartbeat back", self.cfg.sysid.0);
            self.notice(Severity::Info, text);
            return;
        }

        let in_control = fl.is_mode(hb.custom_mode, ModeTarget::Control);
        let mode = fl.mode_of(hb.custom_mode);
        match self.phase {
            // Someone else changed the mode (or disarmed): stop commanding at once.
            _ if self.state().commanding() && (!in_control || !self.ap.armed) => {
                let why = if self.ap.armed {
                    format!("mode changed to {mode}")
                } else {
                    "vehicle disarmed".to_string()
                };
                self.taken_over(v, &why);
            }
            Phase::ModeSwitch { .. } if !self.ap.armed => self.taken_over(v, "vehicle disarmed"),
            Phase::ModeSwitch { join } if in_control => {
                self.cmd.clear();
                self.join_trajectory(v, join, "control mode confirmed");
            }
            Phase::Arming(l) => self.arming_heartbeat(v, l, in_control),
            Phase::TakingOff(mut l) => {
                let takeoff_mode = fl.is_mode(hb.custom_mode, ModeTarget::Takeoff);
                let expected = takeoff_mode
                    || (fl == Flavour::Px4 && fl.is_mode(hb.custom_mode, ModeTarget::Hold));
                if !self.ap.armed {
                    self.taken_over(v, "vehicle disarmed during takeoff");
                } else if !expected {
                    self.taken_over(v, &format!("mode changed to {mode} during takeoff"));
                } else if takeoff_mode && fl == Flavour::Px4 {
                    l.takeoff_mode_seen = true;
                    self.phase = Phase::TakingOff(l);
                } else {
                    self.takeoff_progress(v, l);
                }
            }
            Phase::Ending(e) => self.ending_heartbeat(v, e, hb.custom_mode),
            _ => {}
        }
        if prev_mode != self.ap.mode {
            tracing::debug!(vehicle = self.cfg.sysid.0, %mode, "mode");
        }
    }

    fn ending_heartbeat(&mut self, v: f64, mut e: super::machine::Ending, custom_mode: u32) {
        let Some(fl) = self.ap.flavour else { return };
        let target = end_mode(e.action);
        let in_end_mode = fl.is_mode(custom_mode, target);
        let someone_else = !in_end_mode
            && !fl.is_mode(custom_mode, ModeTarget::Control)
            && e.start_mode != Some(custom_mode);
        if someone_else {
            // A pilot took over while we were handing back: do not fight them.
            self.taken_over(v, &format!("mode changed to {}", fl.mode_of(custom_mode)));
        } else if in_end_mode {
            self.cmd.clear();
            self.motion = super::setpoint::Motion::Idle;
            let mode = fl.mode_of(custom_mode);
            if e.action == super::EndAction::Hold || !self.ap.armed {
                let why = if e.action == super::EndAction::Hold {
                    format!("vehicle in {mode}")
                } else {
                    format!("landed ({mode}, disarmed)")
                };
                self.set_phase(Phase::Done, v, &why, Severity::Info);
            } else if !e.handed_back {
                // LAND/RTL fly on by themselves: done once the vehicle is down.
                e.handed_back = true;
                self.phase = Phase::Ending(e);
                self.state_since_v = v;
                let text = format!("V{} in {mode}: waiting for touchdown", self.cfg.sysid.0);
                self.notice(Severity::Info, text);
            }
        }
    }

    /// Re-requests telemetry while something the machine needs is missing or stale.
    pub(super) fn retry_streams(&mut self, wall: Duration) {
        let stale = self.ap.fix.is_some_and(|f| {
            wall.saturating_sub(f.wall).as_secs_f64() * self.clock.rate() > POSITION_FRESH_S
        });
        let missing = self.ap.fix.is_none()
            || stale
            || matches!(
                self.phase,
                Phase::LinkLost {
                    back_wall: Some(_),
                    ..
                }
            )
            || (matches!(self.phase, Phase::Preflight(_))
                && !self.safety.readiness.complete(self.ap.flavour))
            || (matches!(self.cfg.origin, Origin::Global(_))
                && (self.ap.home_alt_amsl.is_none()
                    || (self.ap.flavour == Some(Flavour::ArduPilot)
                        && self.ap.ekf_origin.is_none())));
        if !(self.streams.wanted || missing) || self.ap.flavour.is_none() {
            return;
        }
        let rate = self.clock.rate();
        if self
            .streams
            .requested_wall
            .is_some_and(|last| wall.saturating_sub(last).as_secs_f64() * rate < STREAM_RETRY_S)
        {
            return;
        }
        self.request_streams(wall);
    }

    /// Asks for the telemetry the machine needs. ArduPilot sends nothing until asked
    /// (per link, and again after a reconnect); PX4 streams by default, and accepts the same
    /// SET_MESSAGE_INTERVAL requests.
    // REQUEST_DATA_STREAM is deprecated in the XML but is what ArduPilot's stream groups use.
    #[allow(deprecated)]
    pub(super) fn request_streams(&mut self, wall: Duration) {
        let Some(fl) = self.ap.flavour else { return };
        self.streams.requested_wall = Some(wall);
        let hz = self.cfg.rate_hz.clamp(5.0, 50.0);
        let us = (1e6 / hz) as f32;
        let cmd = mav::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
        for (id, interval) in [
            (32.0, us),           // LOCAL_POSITION_NED
            (33.0, us),           // GLOBAL_POSITION_INT
            (30.0, us),           // ATTITUDE
            (242.0, 1_000_000.0), // HOME_POSITION
            (245.0, 1_000_000.0), // EXTENDED_SYS_STATE
            (1.0, 1_000_000.0),   // SYS_STATUS (pre-arm health)
            (24.0, 1_000_000.0),  // GPS_RAW_INT (fix)
            (193.0, 1_000_000.0), // EKF_STATUS_REPORT (ArduPilot)
            (2.0, 1_000_000.0),   // SYSTEM_TIME (GPS time: the common start)
        ] {
            self.emit_command(cmd, [id, interval, 0.0, 0.0, 0.0, 0.0, 0.0], 0);
        }
        // HOME_POSITION once right now, and the EKF origin a global mission flies against.
        self.emit_command(
            mav::MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
        );
        if matches!(self.cfg.origin, Origin::Global(_)) {
            self.emit_command(
                mav::MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [49.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                0,
            );
        }
        if fl == Flavour::ArduPilot {
            use mav::MavDataStream as S;
            for (stream, rate) in [
                (S::MAV_DATA_STREAM_POSITION, hz as u16),
                (S::MAV_DATA_STREAM_EXTRA1, hz as u16),
                (S::MAV_DATA_STREAM_EXTENDED_STATUS, 2),
                (S::MAV_DATA_STREAM_EXTRA3, 1),
            ] {
                self.outputs
                    .push(Output::Send(MavMessage::REQUEST_DATA_STREAM(
                        mav::REQUEST_DATA_STREAM_DATA {
                            req_message_rate: rate,
                            target_system: self.cfg.sysid.0,
                            target_component: AUTOPILOT_COMPONENT.0,
                            req_stream_id: stream,
                            start_stop: 1,
                        },
                    )));
            }
        }
        self.streams.wanted = false;
    }

    /// Resumes after positions came back (telemetry hold).
    pub(super) fn positions_back(&mut self, v: f64) {
        self.join_trajectory(v, Join::Resume, "positions back");
    }
}

fn finite(v: Vector3<f64>) -> Option<Vector3<f64>> {
    v.iter().all(|c| c.is_finite()).then_some(v)
}

/// The mode that shows an end action is with the autopilot.
pub(super) fn end_mode(action: super::EndAction) -> ModeTarget {
    match action {
        super::EndAction::Hold => ModeTarget::Hold,
        super::EndAction::Land => ModeTarget::Land,
        super::EndAction::Rtl => ModeTarget::Rtl,
    }
}
