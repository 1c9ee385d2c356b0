//! The daemon's own MAVLink component: heartbeat, parameter protocol, and the parsing of
//! the commands addressed to it (executing them is the fleet's job, which knows the
//! vehicles and therefore the right COMMAND_ACK).
//!
//! Command conventions (documented for GCS scripts):
//! - `MAV_CMD_MISSION_START` (300): param1 = vehicle sysid, 0 (or NaN) = all vehicles.
//! - `MAV_CMD_DO_PAUSE_CONTINUE` (193): param1 = 0 pause, 1 continue; param2 = vehicle sysid,
//!   0 (or NaN) = all.
//! - `MAV_CMD_OVERRIDE_GOTO` (252): param1 = 0 (MAV_GOTO_DO_HOLD) stops the patrol and puts
//!   every vehicle in its hold mode; param1 = 1 (MAV_GOTO_DO_CONTINUE) = continue all.
//! - `MAV_CMD_NAV_LAND` (21) / `MAV_CMD_NAV_RETURN_TO_LAUNCH` (20) / `MAV_CMD_NAV_LOITER_UNLIM`
//!   (17) addressed to the daemon: stop the patrol and land / RTL / hold; param3 = vehicle
//!   sysid, 0 (or NaN) = all vehicles (param 3 is unused by these commands in MAVLink).
//! - Anything else addressed to the daemon: MAV_RESULT_UNSUPPORTED.
//!
//! The daemon has no MAVLink FTP server: every FTP request addressed to it gets a NAK with
//! MAV_FTP_ERR_UNKNOWNCOMMAND at once, so that MAVProxy or QGC fall back to the parameter
//! protocol instead of waiting for their FTP download to time out.
//!
//! Mission-protocol messages addressed to the daemon go to its [`FenceServer`]: keep-out
//! zones uploaded as a MAVLink fence (mission and rally transfers are refused at once).

use super::fence::{self, FenceServer};
use super::params::{Param, ParamError, Settings, PARAMS};
use crate::keepout::Keepout;
use crate::mission::Origin;
use crate::vehicle::{ComponentId, EndAction, MavMessage, SystemId};
use mavlink::dialects::ardupilotmega as mav;

/// The component id of the daemon (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const DAEMON_COMPONENT: ComponentId = ComponentId(191);
/// The default system id of the daemon: not a vehicle (1..) and not a GCS (255, 245).
pub const DEFAULT_DAEMON_SYSID: SystemId = SystemId(199);

/// Which vehicles a fleet command addresses (not to be confused with `mavio::Target`, whom a
/// frame is addressed to).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vehicles {
    /// Every vehicle of the mission.
    All,
    /// One vehicle.
    One(SystemId),
}

/// A command for the fleet, parsed from COMMAND_LONG/COMMAND_INT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FleetAction {
    /// Start (or explicitly resume) the patrol.
    Start(Vehicles),
    /// Pause.
    Pause(Vehicles),
    /// Continue.
    Continue(Vehicles),
    /// Stop and run an end action.
    Stop(Vehicles, EndAction),
}

/// What the component wants done after a message.
// Short-lived values handed straight to the fleet: boxing every reply would cost more.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum ComponentAction {
    /// Send this reply (PARAM_VALUE, COMMAND_ACK, ...).
    Reply(MavMessage),
    /// Execute a fleet command and ACK `command` with the outcome to `requester`.
    Fleet {
        /// The command to acknowledge.
        command: mav::MavCmd,
        /// Who sent it: the ACK is addressed to them.
        requester: Requester,
        /// What to do.
        action: FleetAction,
    },
    /// A parameter changed: apply it to the vehicles.
    ParamChanged(Param, Settings),
    /// A parameter set was refused (for a STATUSTEXT).
    ParamRefused(ParamError),
    /// A fence upload (or clear) was accepted: these keep-outs are now in force, replacing
    /// the previous live set (empty: cleared).
    Keepouts(Vec<Keepout>),
}

/// The sender of a request, `(sysid, compid)`: replies carry it as their target, so that
/// several GCSs and scripts on one link each recognise their own COMMAND_ACK.
pub type Requester = (SystemId, ComponentId);

/// The daemon's component state.
#[derive(Debug, Clone)]
pub struct DaemonComponent {
    sysid: SystemId,
    compid: ComponentId,
    settings: Settings,
    shares_vehicle_sysid: bool,
    /// The vehicles' UTC (Unix s) when the message being handled arrived, if any autopilot
    /// has told its GPS time: HP_START_TOW is checked against it.
    utc_now: Option<f64>,
    /// Live keep-outs uploaded over the fence protocol.
    fence: FenceServer,
    /// The time (s) of the last [`Self::handle_at`] or [`Self::poll`]: what [`Self::handle`]
    /// passes to the fence protocol.
    now_s: f64,
}

fn vehicle_param(p: f32) -> Vehicles {
    if p.is_finite() && (1.0..=255.0).contains(&p) {
        Vehicles::One(SystemId(p.round() as u8))
    } else {
        Vehicles::All
    }
}

fn param_id(name: &str) -> mavlink::types::CharArray<16> {
    name.into()
}

fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    let bytes: &[u8] = id.as_ref();
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// MAVLink FTP payload header: seq_number (u16 LE), session, opcode, size, req_opcode,
/// burst_complete, padding, offset (u32 LE); data from byte 12.
const FTP_HEADER_LEN: usize = 12;
/// FTP opcodes of the replies (MAV_FTP_OPCODE_ACK, MAV_FTP_OPCODE_NAK).
const FTP_OPCODE_ACK: u8 = 128;
const FTP_OPCODE_NAK: u8 = 129;
/// MAV_FTP_ERR_UNKNOWNCOMMAND: what a component without an FTP server answers.
const FTP_ERR_UNKNOWN_COMMAND: u8 = 7;

/// The NAK for an FTP request (`None` for a reply, which must never be answered: two
/// FTP-less components would otherwise NAK each other's NAKs forever).
fn ftp_nak(to: Requester, request: &[u8]) -> Option<MavMessage> {
    let header = request.get(..FTP_HEADER_LEN)?;
    let opcode = header[3];
    if opcode >= FTP_OPCODE_ACK {
        return None;
    }
    let seq = u16::from_le_bytes([header[0], header[1]]).wrapping_add(1);
    let mut payload = [0u8; 251];
    payload[..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = header[2]; // session
    payload[3] = FTP_OPCODE_NAK;
    payload[4] = 1; // size: the error code only
    payload[5] = opcode; // req_opcode
    payload[FTP_HEADER_LEN] = FTP_ERR_UNKNOWN_COMMAND;
    Some(MavMessage::FILE_TRANSFER_PROTOCOL(
        mav::FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: to.0 .0,
            target_component: to.1 .0,
            payload,
        },
    ))
}

impl DaemonComponent {
    /// A component with its ids and initial settings.
    pub fn new(sysid: SystemId, compid: ComponentId, settings: Settings) -> Self {
        Self {
            sysid,
            compid,
            settings,
            shares_vehicle_sysid: false,
            utc_now: None,
            fence: FenceServer::new(Origin::Local),
            now_s: 0.0,
        }
    }

    /// The same component for a mission placed at `origin`: fence items in global frames are
    /// converted with it (a local origin refuses them). Starts with an empty fence.
    pub fn with_origin(mut self, origin: Origin) -> Self {
        self.fence = FenceServer::new(origin);
        self
    }

    /// The fence server (the live keep-outs in force, the stored items).
    pub fn fence(&self) -> &FenceServer {
        &self.fence
    }

    /// Set for a single-vehicle companion using its vehicle's sysid: it then answers only
    /// requests addressed to its own component id, never the (sysid, 0) broadcast meant for
    /// the autopilot (whose parameter list would otherwise get mixed with ours).
    pub fn set_shares_vehicle_sysid(&mut self, shares: bool) {
        self.shares_vehicle_sysid = shares;
    }

    /// The vehicles' UTC now (Unix s), for checking HP_START_TOW; `None`: not known yet (a
    /// start time is then checked at the start).
    pub fn set_utc_now(&mut self, utc: Option<f64>) {
        self.utc_now = utc;
    }

    /// Own system id.
    pub fn sysid(&self) -> SystemId {
        self.sysid
    }

    /// Own component id.
    pub fn compid(&self) -> ComponentId {
        self.compid
    }

    /// Current settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The 1 Hz HEARTBEAT: an onboard controller with no autopilot, so that pymavlink and
    /// MAVSDK never take the daemon for a vehicle.
    pub fn heartbeat(&self) -> MavMessage {
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: mav::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: mav::MavModeFlag::empty(),
            system_status: mav::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn for_me(&self, target_system: u8, target_component: u8, allow_broadcast: bool) -> bool {
        let sys_ok = target_system == self.sysid.0 || target_system == 0;
        let comp_ok = target_component == self.compid.0
            || (allow_broadcast && target_component == 0 && !self.shares_vehicle_sysid);
        sys_ok && comp_ok
    }

    fn param_value(&self, p: Param) -> MavMessage {
        MavMessage::PARAM_VALUE(mav::PARAM_VALUE_DATA {
            param_value: self.settings.get(p),
            param_count: PARAMS.len() as u16,
            param_index: p.index(),
            param_id: param_id(p.name()),
            param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    /// A start time of week must be within the coming hour of the vehicles' GPS time.
    fn check_start_tow(&self, p: Param, value: f32) -> Result<(), ParamError> {
        match (p, self.utc_now) {
            (Param::StartTow, Some(utc)) if value >= 0.0 && value.fract() == 0.0 => {
                crate::vehicle::gps_time::next_start(utc, value as u32)
                    .map(|_| ())
                    .map_err(ParamError::StartTime)
            }
            _ => Ok(()),
        }
    }

    /// An ACK for `command`, addressed to the requester (MAVLink 2 extension fields; a
    /// MAVLink 1 peer simply does not see them).
    pub fn ack(command: mav::MavCmd, result: mav::MavResult, to: Requester) -> MavMessage {
        MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
            command,
            result,
            target_system: to.0 .0,
            target_component: to.1 .0,
            ..Default::default()
        })
    }

    /// [`Self::handle`] at `now_s` (any monotonic clock, seconds; the one of [`Self::poll`]):
    /// the fence protocol's retries are timed with it.
    pub fn handle_at(
        &mut self,
        now_s: f64,
        from: Requester,
        msg: &MavMessage,
    ) -> Vec<ComponentAction> {
        self.now_s = now_s;
        self.handle(from, msg)
    }

    /// Timers: re-requests the pending item of a fence upload, or abandons it.
    pub fn poll(&mut self, now_s: f64) -> Vec<ComponentAction> {
        self.now_s = now_s;
        self.fence.poll(now_s)
    }

    /// Handles one message from `from` (at the time of the last [`Self::handle_at`] or
    /// [`Self::poll`]); returns nothing for messages not addressed to the daemon.
    pub fn handle(&mut self, from: Requester, msg: &MavMessage) -> Vec<ComponentAction> {
        match msg {
            MavMessage::PARAM_REQUEST_LIST(r)
                if self.for_me(r.target_system, r.target_component, true) =>
            {
                PARAMS
                    .iter()
                    .map(|p| ComponentAction::Reply(self.param_value(*p)))
                    .collect()
            }
            MavMessage::PARAM_REQUEST_READ(r)
                if self.for_me(r.target_system, r.target_component, true) =>
            {
                let p = if r.param_index >= 0 {
                    PARAMS.get(r.param_index as usize).copied()
                } else {
                    Param::from_name(&param_name(&r.param_id))
                };
                // Unknown parameters get no answer (the requester times out), as autopilots do.
                p.map(|p| vec![ComponentAction::Reply(self.param_value(p))])
                    .unwrap_or_default()
            }
            MavMessage::PARAM_SET(s) if self.for_me(s.target_system, s.target_component, true) => {
                let Some(p) = Param::from_name(&param_name(&s.param_id)) else {
                    return Vec::new();
                };
                let mut out = Vec::new();
                let checked = self.check_start_tow(p, s.param_value);
                match checked.and_then(|()| self.settings.set(p, s.param_value)) {
                    Ok(true) => out.push(ComponentAction::ParamChanged(p, self.settings)),
                    Ok(false) => {}
                    Err(e) => out.push(ComponentAction::ParamRefused(e)),
                }
                // The echo carries the value now in force (unchanged when refused).
                out.push(ComponentAction::Reply(self.param_value(p)));
                out
            }
            MavMessage::COMMAND_LONG(c)
                if self.for_me(c.target_system, c.target_component, false) =>
            {
                self.command(from, c.command, [c.param1, c.param2, c.param3])
            }
            MavMessage::COMMAND_INT(c)
                if self.for_me(c.target_system, c.target_component, false) =>
            {
                self.command(from, c.command, [c.param1, c.param2, c.param3])
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(f)
                if self.for_me(f.target_system, f.target_component, false) =>
            {
                ftp_nak(from, &f.payload)
                    .map(|m| vec![ComponentAction::Reply(m)])
                    .unwrap_or_default()
            }
            _ if fence::mission_target(msg).is_some_and(|(s, c)| self.for_me(s, c, false)) => {
                self.fence.handle(self.now_s, from, msg)
            }
            _ => Vec::new(),
        }
    }

    fn command(&self, from: Requester, command: mav::MavCmd, p: [f32; 3]) -> Vec<ComponentAction> {
        use mav::MavCmd as C;
        let action = match command {
            C::MAV_CMD_MISSION_START => Some(FleetAction::Start(vehicle_param(p[0]))),
            C::MAV_CMD_DO_PAUSE_CONTINUE => {
                let target = vehicle_param(p[1]);
                if p[0] == 0.0 {
                    Some(FleetAction::Pause(target))
                } else if p[0] == 1.0 {
                    Some(FleetAction::Continue(target))
                } else {
                    return vec![ComponentAction::Reply(Self::ack(
                        command,
                        mav::MavResult::MAV_RESULT_DENIED,
                        from,
                    ))];
                }
            }
            C::MAV_CMD_OVERRIDE_GOTO => {
                if p[0] == 1.0 {
                    Some(FleetAction::Continue(Vehicles::All))
                } else {
                    Some(FleetAction::Stop(Vehicles::All, EndAction::Hold))
                }
            }
            // Param 3 is unused by all three in MAVLink: here the vehicle (0 or NaN: all).
            C::MAV_CMD_NAV_LAND => Some(FleetAction::Stop(vehicle_param(p[2]), EndAction::Land)),
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                Some(FleetAction::Stop(vehicle_param(p[2]), EndAction::Rtl))
            }
            C::MAV_CMD_NAV_LOITER_UNLIM => {
                Some(FleetAction::Stop(vehicle_param(p[2]), EndAction::Hold))
            }
            _ => None,
        };
        match action {
            Some(action) => vec![ComponentAction::Fleet {
                command,
                requester: from,
                action,
            }],
            None => vec![ComponentAction::Reply(Self::ack(
                command,
                mav::MavResult::MAV_RESULT_UNSUPPORTED,
                from,
            ))],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn component() -> DaemonComponent {
        let settings = Settings {
            scale: 10.0,
            speed: 5.0,
            rate_hz: 20.0,
            yaw_mode: super::super::params::YawMode::FaceAxis,
            start_tow: None,
            feedforward: true,
        };
        DaemonComponent::new(DEFAULT_DAEMON_SYSID, DAEMON_COMPONENT, settings)
    }

    fn command(command: mav::MavCmd, param1: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            target_system: DEFAULT_DAEMON_SYSID.0,
            target_component: DAEMON_COMPONENT.0,
            command,
            param1,
            ..Default::default()
        })
    }

    fn ack_target(a: &ComponentAction) -> Option<(u8, u8, mav::MavResult)> {
        match a {
            ComponentAction::Reply(MavMessage::COMMAND_ACK(a)) => {
                Some((a.target_system, a.target_component, a.result))
            }
            _ => None,
        }
    }

    #[test]
    fn acks_are_addressed_to_the_requester() {
        let mut c = component();
        let gcs = (SystemId(255), ComponentId(190));
        let script = (SystemId(245), ComponentId(0));
        let out = c.handle(gcs, &command(mav::MavCmd::MAV_CMD_DO_SET_SERVO, 0.0));
        assert_eq!(
            out.iter().filter_map(ack_target).collect::<Vec<_>>(),
            vec![(255, 190, mav::MavResult::MAV_RESULT_UNSUPPORTED)]
        );
        let out = c.handle(
            script,
            &command(mav::MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 7.0),
        );
        assert_eq!(
            out.iter().filter_map(ack_target).collect::<Vec<_>>(),
            vec![(245, 0, mav::MavResult::MAV_RESULT_DENIED)]
        );
        // A fleet command is ACKed by the fleet, which is told whom to address.
        let out = c.handle(gcs, &command(mav::MavCmd::MAV_CMD_MISSION_START, 0.0));
        assert_eq!(
            out,
            vec![ComponentAction::Fleet {
                command: mav::MavCmd::MAV_CMD_MISSION_START,
                requester: gcs,
                action: FleetAction::Start(Vehicles::All),
            }]
        );
        let MavMessage::COMMAND_ACK(a) = DaemonComponent::ack(
            mav::MavCmd::MAV_CMD_MISSION_START,
            mav::MavResult::MAV_RESULT_ACCEPTED,
            gcs,
        ) else {
            unreachable!()
        };
        assert_eq!((a.target_system, a.target_component), (255, 190));
    }

    /// LAND / RTL / LOITER_UNLIM end the patrol of every vehicle, or with param 3 of one
    /// (the live view's per-vehicle end, and a GCS script's).
    #[test]
    fn an_end_action_takes_its_vehicle_from_param_3() {
        let mut c = component();
        let gcs = (SystemId(255), ComponentId(190));
        let end = |c: &mut DaemonComponent, cmd, p3: f32| {
            let mut msg = command(cmd, 0.0);
            if let MavMessage::COMMAND_LONG(d) = &mut msg {
                d.param3 = p3;
            }
            match c.handle(gcs, &msg).as_slice() {
                [ComponentAction::Fleet { action, .. }] => Some(*action),
                _ => None,
            }
        };
        use mav::MavCmd as C;
        let cases = [
            (C::MAV_CMD_NAV_LAND, 0.0, Vehicles::All, EndAction::Land),
            (
                C::MAV_CMD_NAV_LAND,
                2.0,
                Vehicles::One(SystemId(2)),
                EndAction::Land,
            ),
            (
                C::MAV_CMD_NAV_RETURN_TO_LAUNCH,
                f32::NAN,
                Vehicles::All,
                EndAction::Rtl,
            ),
            (
                C::MAV_CMD_NAV_RETURN_TO_LAUNCH,
                3.0,
                Vehicles::One(SystemId(3)),
                EndAction::Rtl,
            ),
            (
                C::MAV_CMD_NAV_LOITER_UNLIM,
                1.0,
                Vehicles::One(SystemId(1)),
                EndAction::Hold,
            ),
        ];
        for (cmd, p3, who, how) in cases {
            assert_eq!(
                end(&mut c, cmd, p3),
                Some(FleetAction::Stop(who, how)),
                "{cmd:?} {p3}"
            );
        }
    }

    #[test]
    fn commands_for_others_get_no_ack() {
        let mut c = component();
        let mut msg = command(mav::MavCmd::MAV_CMD_MISSION_START, 0.0);
        if let MavMessage::COMMAND_LONG(d) = &mut msg {
            d.target_system = 1;
            d.target_component = 1;
        }
        assert!(c.handle((SystemId(255), ComponentId(190)), &msg).is_empty());
    }

    /// An FTP OpenFileRO (what MAVProxy sends for `@PARAM/param.pck`) gets a NAK at once:
    /// the same session, seq + 1, req_opcode = OpenFileRO, one data byte UnknownCommand; a
    /// NAK sent to the daemon is not answered, nor is FTP for another component.
    #[test]
    fn ftp_requests_get_a_nak_and_replies_get_nothing() {
        let mut c = component();
        let mut payload = [0u8; 251];
        payload[..2].copy_from_slice(&41u16.to_le_bytes());
        payload[2] = 3; // session
        payload[3] = 4; // OpenFileRO
        let path = b"@PARAM/param.pck";
        payload[4] = path.len() as u8;
        payload[12..12 + path.len()].copy_from_slice(path);
        let request = |payload, target_component| {
            MavMessage::FILE_TRANSFER_PROTOCOL(mav::FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: 199,
                target_component,
                payload,
            })
        };
        let out = c.handle((SystemId(255), ComponentId(190)), &request(payload, 191));
        let [ComponentAction::Reply(MavMessage::FILE_TRANSFER_PROTOCOL(nak))] = out.as_slice()
        else {
            panic!("expected one FTP reply, got {out:?}");
        };
        assert_eq!((nak.target_system, nak.target_component), (255, 190));
        let p = &nak.payload;
        assert_eq!(u16::from_le_bytes([p[0], p[1]]), 42);
        assert_eq!((p[2], p[3], p[4], p[5]), (3, 129, 1, 4));
        assert_eq!(p[12], 7);
        // The NAK itself, sent back to the daemon: no answer.
        assert!(c
            .handle(
                (SystemId(255), ComponentId(190)),
                &request(nak.payload, 191)
            )
            .is_empty());
        // FTP for the autopilot of the same system: not ours.
        assert!(c
            .handle((SystemId(255), ComponentId(190)), &request(payload, 1))
            .is_empty());
    }
}
