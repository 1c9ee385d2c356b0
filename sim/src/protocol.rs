//! MAVLink in and out for one simulated vehicle, sans I/O.
//!
//! The I/O layer feeds every received message to [`SimVehicle::handle`], advances physics with
//! [`SimVehicle::step`] and collects periodic telemetry with [`SimVehicle::poll`]; it sends each
//! [`Outgoing`] with header (sysid, compid 1), MAVLink 2. Nothing here touches a socket or the
//! wall clock: all times are the simulated `now_us` since boot.
//!
//! What the messages mean and which fields the clients read is laid down in
//! `docs/autopilot-contract.md` (shared docs); the section numbers below refer to it.
//!
//! Note: the workspace builds rust-mavlink without `mav2-message-extensions`, so MAVLink 2
//! extension fields (e.g. COMMAND_ACK.target_system, MISSION_COUNT.mission_type) are neither
//! sent nor read. Clients accept that (MAVSDK treats target 0 as "anyone"); missions are
//! therefore always of type MISSION.

// The clients this stands in for still send (and expect) messages MAVLink has deprecated:
// SET_MODE, REQUEST_DATA_STREAM, PING, MISSION_ITEM/MISSION_REQUEST, MISSION_SET_CURRENT.
#![allow(deprecated)]

mod commands;
mod missions;
pub mod setpoints;
mod telemetry;

pub use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::dialects::ardupilotmega::{
    MavParamType, MavSeverity, PARAM_VALUE_DATA, PING_DATA, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA, STATUSTEXT_DATA, TIMESYNC_DATA,
};
use mavlink::Message;

pub use crate::autopilot::boot::{BootStage, BootTimes};
use crate::autopilot::geo::GeoPoint;
use crate::autopilot::modes;
use crate::autopilot::params::{ParamKind, ParamTable};
pub use crate::autopilot::Flavor;
use crate::autopilot::{Autopilot, AutopilotConfig, Event, LandedState, Refusal, Severity};
use crate::model::QuadModel;
use crate::physics::{BodyState, Environment};

use missions::MissionStore;
use telemetry::LinkStreams;
pub use telemetry::Telem;

/// One attachment of the vehicle to the outside world (a UDP peer, a TCP client, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LinkId(pub u16);

/// PX4 v1.15.4 SIH, disarmed for a minute: the altitude estimate spanned 31.85-32.83 m and
/// 31.59-32.43 m in two runs (std 0.27 and 0.17 m); ±0.5 m spans 1 m (docs/autopilots.md 4a).
pub const DEFAULT_PX4_HOME_WANDER_M: f64 = 0.5;

/// How to build one vehicle.
#[derive(Debug, Clone)]
pub struct VehicleConfig {
    pub sysid: u8,
    pub flavor: Flavor,
    pub model: QuadModel,
    pub home_lat_deg: f64,
    pub home_lon_deg: f64,
    pub home_alt_m: f64,
    pub seed: u64,
    pub env: Environment,
    /// ArduPilot: stream a default set without being asked (real SITL streams only
    /// HEARTBEAT and TIMESYNC until a client asks). PX4 always streams its default set.
    pub stream_by_default: bool,
    /// PX4 offboard proof-of-life rules: refuse OFFBOARD without a > 2 Hz setpoint stream,
    /// leave it after COM_OF_LOSS_T without setpoints.
    pub strict_px4_offboard: bool,
    /// When attitude, GPS fix, EKF origin and pre-arm come good (simulated time).
    pub boot: BootTimes,
    /// Ask for mission items with MISSION_REQUEST_INT (true) or the old MISSION_REQUEST.
    pub mission_request_int: bool,
    /// Unix time at boot, µs (SYSTEM_TIME.time_unix_usec = this + now_us).
    pub unix_time_at_boot_us: u64,
    /// How far the altitude estimate wanders while the vehicle sits disarmed (m; 0: it stays).
    /// PX4 on SIH: it drifts, home follows in steps, and arming sets home again.
    pub home_wander_m: f64,
}

impl VehicleConfig {
    /// Defaults of the flavour's SITL: ArduPilot at CMAC, PX4 at Zurich; ids and seed from
    /// `sysid`.
    pub fn new(sysid: u8, flavor: Flavor, model: QuadModel) -> VehicleConfig {
        let (lat, lon, alt) = match flavor {
            Flavor::ArduPilot => (-35.363261, 149.165230, 584.0),
            Flavor::Px4 => (47.397742, 8.545594, 488.0),
        };
        VehicleConfig {
            sysid,
            flavor,
            model,
            home_lat_deg: lat,
            home_lon_deg: lon,
            home_alt_m: alt,
            seed: u64::from(sysid),
            env: Environment::default(),
            stream_by_default: false,
            strict_px4_offboard: true,
            boot: BootTimes::realistic(flavor),
            mission_request_int: true,
            // 2026-01-01T00:00:00Z: deterministic unless the I/O layer sets the wall clock.
            unix_time_at_boot_us: 1_767_225_600_000_000,
            home_wander_m: match flavor {
                Flavor::ArduPilot => 0.0,
                Flavor::Px4 => DEFAULT_PX4_HOME_WANDER_M,
            },
        }
    }
}

/// Where an outgoing message goes: one link, or every link this vehicle is attached to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dest {
    Link(LinkId),
    All,
}

/// One message to send, from (sysid, 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Outgoing {
    pub dest: Dest,
    pub msg: MavMessage,
}

/// One simulated vehicle: flight stack + MAVLink protocol state.
#[derive(Debug, Clone)]
pub struct SimVehicle {
    /// What it was built from: a reboot builds it again.
    cfg: VehicleConfig,
    sysid: u8,
    flavor: Flavor,
    stream_by_default: bool,
    mission_request_int: bool,
    unix_time_at_boot_us: u64,
    ap: Autopilot,
    links: Vec<LinkStreams>,
    mission: MissionStore,
    /// Messages ignored because they were addressed to someone else.
    not_for_us: u64,
}

fn statustext(severity: Severity, text: &str) -> MavMessage {
    let severity = match severity {
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
    };
    // STATUSTEXT carries at most 50 bytes; cut on a character boundary.
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text[..end].into(),
        ..Default::default()
    })
}

impl SimVehicle {
    pub fn new(cfg: VehicleConfig) -> SimVehicle {
        let ap = Autopilot::new(&AutopilotConfig {
            sysid: cfg.sysid,
            flavor: cfg.flavor,
            model: cfg.model.clone(),
            env: cfg.env.clone(),
            seed: cfg.seed,
            home: GeoPoint {
                lat_deg: cfg.home_lat_deg,
                lon_deg: cfg.home_lon_deg,
                alt_m: cfg.home_alt_m,
            },
            boot: cfg.boot,
            strict_px4_offboard: cfg.strict_px4_offboard,
            home_wander_m: cfg.home_wander_m,
        });
        SimVehicle {
            cfg: cfg.clone(),
            sysid: cfg.sysid,
            flavor: cfg.flavor,
            stream_by_default: cfg.stream_by_default,
            mission_request_int: cfg.mission_request_int,
            unix_time_at_boot_us: cfg.unix_time_at_boot_us,
            ap,
            links: Vec::new(),
            mission: MissionStore::default(),
            not_for_us: 0,
        }
    }

    pub fn sysid(&self) -> u8 {
        self.sysid
    }

    /// Restart the autopilot `now_us` after its boot, as a watchdog reset or a power cycle
    /// does: it comes back disarmed on the ground at home, in the boot mode, with its boot
    /// sequence (GPS, EKF, pre-arm) to run again, its clock (`time_boot_ms`) counting from 0
    /// again, no mission and default stream rates. What the flight controller keeps in its
    /// EEPROM survives: the parameters. The caller restarts this vehicle's time at 0.
    pub fn reboot(&mut self, now_us: u64) {
        let params: Vec<(&'static str, f64)> =
            self.ap.params().iter().map(|p| (p.name, p.value)).collect();
        let links: Vec<LinkId> = self.links().collect();
        let mut cfg = self.cfg.clone();
        cfg.unix_time_at_boot_us = self.unix_time_at_boot_us.saturating_add(now_us);
        *self = SimVehicle::new(cfg);
        for (name, value) in params {
            self.ap.set_param(name, value);
        }
        for l in links {
            self.attach_link(l);
        }
    }

    pub fn flavor(&self) -> Flavor {
        self.flavor
    }

    /// A link was attached: its HEARTBEAT starts at the next poll, and for PX4 (or ArduPilot
    /// with `stream_by_default`) the default telemetry set too. Attaching twice is a no-op.
    pub fn attach_link(&mut self, link: LinkId) {
        if self.links.iter().any(|l| l.id == link) {
            return;
        }
        // PX4: mavlink_main.cpp configure_streams: every instance streams its mode's set at once.
        let defaults = self.flavor == Flavor::Px4 || self.stream_by_default;
        self.links
            .push(LinkStreams::new(link, self.flavor, defaults));
    }

    /// Forget a link (its streams stop).
    pub fn detach_link(&mut self, link: LinkId) {
        self.links.retain(|l| l.id != link);
    }

    /// Links currently attached.
    pub fn links(&self) -> impl Iterator<Item = LinkId> + '_ {
        self.links.iter().map(|l| l.id)
    }

    /// Handle one received message; `sender` = (sysid, compid) from its header.
    pub fn handle(
        &mut self,
        now_us: u64,
        link: LinkId,
        sender: (u8, u8),
        msg: &MavMessage,
        out: &mut Vec<Outgoing>,
    ) {
        self.attach_link(link);
        if !self.addressed_to_us(msg) {
            self.not_for_us += 1;
            return;
        }
        let to_link = |msg: MavMessage| Outgoing {
            dest: Dest::Link(link),
            msg,
        };
        match msg {
            MavMessage::COMMAND_LONG(d) => {
                let c = commands::Cmd::from_long(d);
                self.handle_command(now_us, link, sender, &c, out);
            }
            MavMessage::COMMAND_INT(d) => {
                let c = commands::Cmd::from_int(d);
                self.handle_command(now_us, link, sender, &c, out);
            }
            MavMessage::SET_MODE(d) => self.set_mode(d.custom_mode, out),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => {
                self.local_target(now_us, sender, d, out)
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d) => {
                self.global_target(now_us, sender, d, out)
            }
            // ArduPilot's handle_setup_signing refuses while armed; otherwise the message goes
            // back to the links, which install the key on all of them (sim/src/links.rs).
            MavMessage::SETUP_SIGNING(_) if self.ap.armed() => out.push(Outgoing {
                dest: Dest::All,
                msg: statustext(Severity::Warning, "ERROR: Won't setup signing when armed"),
            }),
            MavMessage::SETUP_SIGNING(_) => out.push(Outgoing {
                dest: Dest::All,
                msg: msg.clone(),
            }),
            MavMessage::PARAM_REQUEST_LIST(_)
            | MavMessage::PARAM_REQUEST_READ(_)
            | MavMessage::PARAM_SET(_) => self.handle_param(link, msg, out),
            // ArduPilot applies stream groups per link; PX4 ignores the message. No ACK.
            // PX4: mavlink_receiver.cpp handle_message has no REQUEST_DATA_STREAM case.
            MavMessage::REQUEST_DATA_STREAM(d) if self.flavor == Flavor::ArduPilot => {
                let rate = if d.start_stop == 0 {
                    0
                } else {
                    d.req_message_rate
                };
                if let Some(l) = self.link_mut(link) {
                    l.request_data_stream(d.req_stream_id as u32, rate, now_us);
                }
            }
            // A TIMESYNC request (tc1 = 0) is answered with our clock in ns.
            MavMessage::TIMESYNC(d) if d.tc1 == 0 => {
                out.push(to_link(MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: (now_us as i64).saturating_mul(1000),
                    ts1: d.ts1,
                    target_system: sender.0,
                    target_component: sender.1,
                })));
            }
            // A PING to everyone is a request; answer it to the sender.
            MavMessage::PING(d) if d.target_system == 0 => {
                out.push(to_link(MavMessage::PING(PING_DATA {
                    time_usec: d.time_usec,
                    seq: d.seq,
                    target_system: sender.0,
                    target_component: sender.1,
                })));
            }
            MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_ITEM(_)
            | MavMessage::MISSION_REQUEST_LIST(_)
            | MavMessage::MISSION_REQUEST_INT(_)
            | MavMessage::MISSION_REQUEST(_)
            | MavMessage::MISSION_CLEAR_ALL(_)
            | MavMessage::MISSION_SET_CURRENT(_)
            | MavMessage::MISSION_ACK(_) => self.handle_mission(now_us, link, sender, msg, out),
            _ => {}
        }
        self.drain_events(now_us, out);
    }

    /// SET_MODE: the flavour's custom mode, or a warning why not.
    fn set_mode(&mut self, custom_mode: u32, out: &mut Vec<Outgoing>) {
        let warning = match modes::by_custom_mode(self.flavor, custom_mode) {
            Some(mode) => match self.ap.request_mode(mode) {
                Err(Refusal {
                    reason: Some(r), ..
                }) => r,
                _ => return,
            },
            None => "Unknown mode".to_string(),
        };
        out.push(Outgoing {
            dest: Dest::All,
            msg: statustext(Severity::Warning, &warning),
        });
    }

    /// The parameter protocol: PARAM_REQUEST_LIST and _READ answer on the asking link, a
    /// PARAM_SET that changed a value is echoed to every link; unknown names get no answer.
    fn handle_param(&mut self, link: LinkId, msg: &MavMessage, out: &mut Vec<Outgoing>) {
        let to_link = |msg: MavMessage| Outgoing {
            dest: Dest::Link(link),
            msg,
        };
        match msg {
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..self.ap.params().len() {
                    if let Some(m) = self.param_value(i) {
                        out.push(to_link(m));
                    }
                }
            }
            MavMessage::PARAM_REQUEST_READ(d) => {
                let index = if d.param_index < 0 {
                    d.param_id
                        .to_str()
                        .ok()
                        .and_then(|n| self.ap.params().index_of(n))
                } else {
                    Some(d.param_index as usize)
                };
                if let Some(m) = index.and_then(|i| self.param_value(i)) {
                    out.push(to_link(m));
                }
            }
            MavMessage::PARAM_SET(d) => {
                let Ok(name) = d.param_id.to_str() else {
                    return;
                };
                let name = name.to_string();
                let Some(kind) = self
                    .ap
                    .params()
                    .index_of(&name)
                    .and_then(|i| self.ap.params().by_index(i))
                    .map(|p| p.kind)
                else {
                    return;
                };
                let value = ParamTable::decode(self.flavor, kind, d.param_value);
                if let Some(i) = self.ap.set_param(&name, value) {
                    if let Some(m) = self.param_value(i) {
                        out.push(Outgoing {
                            dest: Dest::All,
                            msg: m,
                        });
                    }
                }
            }
            _ => {}
        }
    }

    /// Advance physics + autopilot by `dt` simulated seconds; `now_us` = time since boot.
    pub fn step(&mut self, now_us: u64, dt: f64) {
        self.ap.step(now_us, dt);
    }

    /// Telemetry and periodic messages due at `now_us`, plus anything the flight stack has to
    /// announce (mode changes, STATUSTEXT, mission progress).
    pub fn poll(&mut self, now_us: u64, out: &mut Vec<Outgoing>) {
        self.drain_events(now_us, out);
        self.mission_timeouts(now_us, out);
        self.poll_streams(now_us, out);
    }

    pub fn truth(&self) -> &BodyState {
        self.ap.truth()
    }

    pub fn mode_name(&self) -> &str {
        self.ap.mode().name
    }

    pub fn armed(&self) -> bool {
        self.ap.armed()
    }

    pub fn landed_state(&self) -> LandedState {
        self.ap.landed_state()
    }

    /// SET_POSITION_TARGET_* messages addressed to this vehicle (any mode, any sender).
    pub fn setpoints_received(&self) -> u64 {
        self.ap.setpoints_received()
    }

    /// ... from one sender (sysid, compid).
    pub fn setpoints_from(&self, sender: (u8, u8)) -> u64 {
        self.ap.setpoints_from(sender)
    }

    /// Simulated time of the newest setpoint.
    pub fn last_setpoint_us(&self) -> Option<u64> {
        self.ap.last_setpoint_us()
    }

    /// Messages dropped because their target was another system or component.
    pub fn not_for_us(&self) -> u64 {
        self.not_for_us
    }

    pub fn autopilot(&self) -> &Autopilot {
        &self.ap
    }

    /// Set a parameter by name in engineering units (for CLI overrides before flight).
    pub fn set_param(&mut self, name: &str, value: f64) -> bool {
        self.ap.set_param(name, value).is_some()
    }

    /// Current interval of a stream on a link (None = off or unknown link).
    pub fn stream_interval_us(&self, link: LinkId, msg_id: u32) -> Option<u64> {
        let t = Telem::from_msg_id(msg_id)?;
        self.links.iter().find(|l| l.id == link)?.interval_us(t)
    }

    // ----- internals ---------------------------------------------------------------------------

    fn link_mut(&mut self, link: LinkId) -> Option<&mut LinkStreams> {
        self.links.iter_mut().find(|l| l.id == link)
    }

    /// target_system 0 or ours, target_component 0 or 1 (autopilot); messages without target
    /// fields are for everyone.
    fn addressed_to_us(&self, msg: &MavMessage) -> bool {
        let sys_ok = msg
            .target_system_id()
            .is_none_or(|t| t == 0 || t == self.sysid);
        let comp_ok = msg.target_component_id().is_none_or(|c| c == 0 || c == 1);
        sys_ok && comp_ok
    }

    fn drain_events(&mut self, now_us: u64, out: &mut Vec<Outgoing>) {
        let events: Vec<Event> = self.ap.drain_events().collect();
        let mut heartbeat = false;
        let mut home = false;
        for e in events {
            match e {
                Event::StatusText(sev, text) => out.push(Outgoing {
                    dest: Dest::All,
                    msg: statustext(sev, &text),
                }),
                Event::StateChanged => heartbeat = true,
                Event::HomeChanged => home = true,
                // ArduPilot announces its new EKF origin; PX4 sends it only on request.
                Event::OriginSet if self.flavor == Flavor::ArduPilot => {
                    if let Some(m) = self.build(Telem::GpsGlobalOrigin, now_us) {
                        out.push(Outgoing {
                            dest: Dest::All,
                            msg: m,
                        });
                    }
                }
                Event::OriginSet => {}
                Event::MissionCurrent(seq) => out.push(Outgoing {
                    dest: Dest::All,
                    msg: telemetry::mission_current(seq),
                }),
                Event::MissionItemReached(seq) => out.push(Outgoing {
                    dest: Dest::All,
                    msg: telemetry::mission_item_reached(seq),
                }),
            }
        }
        if heartbeat {
            out.push(Outgoing {
                dest: Dest::All,
                msg: self.heartbeat(),
            });
        }
        if home {
            if let Some(m) = self.build(Telem::HomePosition, now_us) {
                out.push(Outgoing {
                    dest: Dest::All,
                    msg: m,
                });
            }
        }
    }

    fn param_value(&self, index: usize) -> Option<MavMessage> {
        let params = self.ap.params();
        let p = params.by_index(index)?;
        let param_type = match p.kind {
            ParamKind::Int8 => MavParamType::MAV_PARAM_TYPE_INT8,
            ParamKind::Int16 => MavParamType::MAV_PARAM_TYPE_INT16,
            ParamKind::Int32 => MavParamType::MAV_PARAM_TYPE_INT32,
            ParamKind::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
        };
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: ParamTable::encode(self.flavor, p),
            param_count: params.len() as u16,
            param_index: index as u16,
            param_id: p.name.into(),
            param_type,
        }))
    }

    fn local_target(
        &mut self,
        now_us: u64,
        sender: (u8, u8),
        d: &SET_POSITION_TARGET_LOCAL_NED_DATA,
        out: &mut Vec<Outgoing>,
    ) {
        let decoded = setpoints::local_ned(self.flavor, d);
        self.apply_target(now_us, sender, decoded, out);
    }

    fn global_target(
        &mut self,
        now_us: u64,
        sender: (u8, u8),
        d: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
        out: &mut Vec<Outgoing>,
    ) {
        let decoded = setpoints::global_int(self.flavor, d);
        self.apply_target(now_us, sender, decoded, out);
    }

    /// Fly, stop or refuse a decoded setpoint; every one counts as received.
    fn apply_target(
        &mut self,
        now_us: u64,
        sender: (u8, u8),
        decoded: setpoints::Decoded,
        out: &mut Vec<Outgoing>,
    ) {
        match decoded {
            setpoints::Decoded::Fly(frame, raw) => {
                self.ap.position_target(now_us, sender, frame, raw);
            }
            setpoints::Decoded::Stop => self.ap.guided_stop(now_us, sender),
            setpoints::Decoded::Reject(text) => {
                self.ap.setpoint_refused(now_us, sender);
                out.push(Outgoing {
                    dest: Dest::All,
                    msg: statustext(Severity::Critical, &text),
                });
            }
            setpoints::Decoded::Ignore => self.ap.setpoint_refused(now_us, sender),
        }
    }
}
