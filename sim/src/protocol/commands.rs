//! COMMAND_LONG / COMMAND_INT (contract §4): every copy of a command is ACKed to its sender's
//! link, refused commands say why in a STATUSTEXT first, unknown ones get UNSUPPORTED.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA,
    MESSAGE_INTERVAL_DATA,
};

use super::{statustext, Dest, LinkId, Outgoing, SimVehicle, Telem};
use crate::autopilot::geo::{e7_to_deg, GeoPoint};
use crate::autopilot::modes::{self, px4_custom_mode};
use crate::autopilot::{CmdResult, Flavor, Refusal, Severity};

/// A command in a form common to COMMAND_LONG and COMMAND_INT.
#[derive(Debug, Clone)]
pub(super) struct Cmd {
    pub cmd: MavCmd,
    pub p: [f32; 4],
    /// param5/param6: COMMAND_LONG floats, COMMAND_INT raw integers.
    pub x: f64,
    pub y: f64,
    pub z: f32,
    /// COMMAND_INT frame, `None` for COMMAND_LONG.
    pub frame: Option<u32>,
}

impl Cmd {
    pub fn from_long(d: &COMMAND_LONG_DATA) -> Cmd {
        Cmd {
            cmd: d.command,
            p: [d.param1, d.param2, d.param3, d.param4],
            x: f64::from(d.param5),
            y: f64::from(d.param6),
            z: d.param7,
            frame: None,
        }
    }

    pub fn from_int(d: &COMMAND_INT_DATA) -> Cmd {
        Cmd {
            cmd: d.command,
            p: [d.param1, d.param2, d.param3, d.param4],
            x: f64::from(d.x),
            y: f64::from(d.y),
            z: d.z,
            frame: Some(d.frame as u32),
        }
    }

    fn id(&self) -> u32 {
        self.cmd as u32
    }

    fn param(&self, i: usize) -> f64 {
        f64::from(self.p[i])
    }

    /// Latitude/longitude in degrees (COMMAND_INT carries degrees·1e7).
    fn lat_lon(&self) -> (f64, f64) {
        match self.frame {
            Some(_) => (e7_to_deg(self.x as i32), e7_to_deg(self.y as i32)),
            None => (self.x, self.y),
        }
    }
}

/// A whole number in an f32 parameter, or None when it is NaN/out of range.
fn whole(v: f64) -> Option<u32> {
    (v.is_finite() && v >= 0.0 && v <= f64::from(u32::MAX)).then(|| v.round() as u32)
}

fn mav_result(r: CmdResult) -> MavResult {
    match r {
        CmdResult::Accepted => MavResult::MAV_RESULT_ACCEPTED,
        CmdResult::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        CmdResult::Denied => MavResult::MAV_RESULT_DENIED,
        CmdResult::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
        CmdResult::Failed => MavResult::MAV_RESULT_FAILED,
    }
}

fn plain(result: CmdResult) -> Refusal {
    Refusal {
        result,
        reason: None,
    }
}

impl SimVehicle {
    pub(super) fn handle_command(
        &mut self,
        now_us: u64,
        link: LinkId,
        sender: (u8, u8),
        c: &Cmd,
        out: &mut Vec<Outgoing>,
    ) {
        // Messages a command asks for go out after its ACK.
        let mut follow_up = Vec::new();
        let outcome = self.run_command(now_us, link, c, &mut follow_up);
        let result = match outcome {
            Ok(()) => CmdResult::Accepted,
            Err(Refusal { result, reason }) => {
                // What the stack said while refusing (PreArm lines) goes out before the ACK,
                // as the real stacks send it.
                self.drain_events(now_us, out);
                if let Some(r) = reason {
                    out.push(Outgoing {
                        dest: Dest::All,
                        msg: statustext(Severity::Warning, &r),
                    });
                }
                result
            }
        };
        out.push(Outgoing {
            dest: Dest::Link(link),
            // Addressed to the requester (contract §4): MAVSDK and pymavlink sharing a link
            // each take only their own ACK.
            msg: MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: c.cmd,
                result: mav_result(result),
                target_system: sender.0,
                target_component: sender.1,
                ..Default::default()
            }),
        });
        out.extend(follow_up.into_iter().map(|msg| Outgoing {
            dest: Dest::Link(link),
            msg,
        }));
    }

    fn run_command(
        &mut self,
        now_us: u64,
        link: LinkId,
        c: &Cmd,
        follow_up: &mut Vec<MavMessage>,
    ) -> Result<(), Refusal> {
        match c.id() {
            // MAV_CMD_COMPONENT_ARM_DISARM
            400 => {
                let force = (c.param(1) - 21196.0).abs() < 0.5;
                match c.param(0) {
                    v if (v - 1.0).abs() < 1e-3 => self.ap.arm(force),
                    v if v.abs() < 1e-3 => self.ap.disarm(force),
                    _ => Err(plain(CmdResult::Failed)),
                }
            }
            // MAV_CMD_NAV_TAKEOFF: altitude in param7.
            22 => self.ap.takeoff(f64::from(c.z)),
            // MAV_CMD_NAV_LAND
            21 => self.ap.land(),
            // MAV_CMD_NAV_RETURN_TO_LAUNCH
            20 => self.ap.rtl(),
            // MAV_CMD_NAV_LOITER_UNLIM
            17 => self.ap.loiter(),
            // MAV_CMD_MISSION_START(first, last)
            300 => {
                let first = whole(c.param(0))
                    .filter(|&v| v > 0)
                    .map(|v| v.min(u32::from(u16::MAX)) as u16);
                self.ap.mission_start(first)
            }
            // MAV_CMD_DO_SET_MODE
            176 => self.set_mode_command(c),
            // MAV_CMD_GET/SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES
            510 | 511 | 512 | 520 => self.message_command(now_us, link, c, follow_up),
            // MAV_CMD_DO_REPOSITION
            192 => self.reposition(c),
            // MAV_CMD_DO_CHANGE_SPEED(type, speed, ...)
            178 => self
                .ap
                .change_speed(whole(c.param(0)).unwrap_or(1), c.param(1)),
            // MAV_CMD_DO_SET_HOME(use current, ..., lat, lon, alt)
            179 => {
                if (c.param(0) - 1.0).abs() < 1e-3 {
                    self.ap.set_home(None)
                } else {
                    let (lat, lon) = c.lat_lon();
                    self.ap.set_home(Some(GeoPoint {
                        lat_deg: lat,
                        lon_deg: lon,
                        alt_m: f64::from(c.z),
                    }))
                }
            }
            _ => Err(plain(CmdResult::Unsupported)),
        }
    }

    /// MAV_CMD_DO_SET_MODE: decoded from param2 (+ param3 for PX4) only; param1 is unreliable
    /// across clients.
    fn set_mode_command(&mut self, c: &Cmd) -> Result<(), Refusal> {
        let custom = match self.flavor {
            Flavor::ArduPilot => whole(c.param(1)),
            // PX4: Commander.cpp handle_command(VEHICLE_CMD_DO_SET_MODE): param2 main mode,
            // param3 sub mode.
            Flavor::Px4 => match (whole(c.param(1)), whole(c.param(2)).or(Some(0))) {
                (Some(main), Some(sub)) if main <= 255 && sub <= 255 => {
                    Some(px4_custom_mode(main as u8, sub as u8))
                }
                _ => None,
            },
        };
        match custom.and_then(|cm| modes::by_custom_mode(self.flavor, cm)) {
            Some(mode) => self.ap.request_mode(mode),
            None => Err(Refusal {
                result: CmdResult::Failed,
                reason: Some("Unknown flight mode".into()),
            }),
        }
    }

    /// The message commands: intervals per link, and messages asked for once.
    fn message_command(
        &mut self,
        now_us: u64,
        link: LinkId,
        c: &Cmd,
        follow_up: &mut Vec<MavMessage>,
    ) -> Result<(), Refusal> {
        match c.id() {
            // MAV_CMD_SET_MESSAGE_INTERVAL(msg id, interval µs): per link.
            511 => {
                // PX4: mavlink_receiver.cpp, set_message_interval: HEARTBEAT's rate is not
                // settable and an id with no stream is an error; both are ACKed FAILED.
                let refused = match self.flavor {
                    Flavor::Px4 => CmdResult::Failed,
                    Flavor::ArduPilot => CmdResult::Unsupported,
                };
                if self.flavor == Flavor::Px4 && whole(c.param(0)) == Some(0) {
                    return Err(plain(CmdResult::Failed));
                }
                let t = whole(c.param(0))
                    .and_then(Telem::from_msg_id)
                    .ok_or(plain(refused))?;
                let iv = c.param(1);
                if !iv.is_finite() {
                    return Err(plain(CmdResult::Failed));
                }
                let iv = if iv < 0.0 { -1 } else { iv.round() as i64 };
                if let Some(l) = self.link_mut(link) {
                    l.set_interval(t, iv, now_us);
                }
            }
            // MAV_CMD_GET_MESSAGE_INTERVAL
            510 => {
                let id = whole(c.param(0)).ok_or(plain(CmdResult::Failed))?;
                let interval_us = match Telem::from_msg_id(id) {
                    Some(t) => self
                        .stream_interval_us(link, t.msg_id())
                        .map(|v| v.min(i32::MAX as u64) as i32)
                        .unwrap_or(-1),
                    None => 0,
                };
                follow_up.push(MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                    interval_us,
                    message_id: id.min(u32::from(u16::MAX)) as u16,
                }));
            }
            // MAV_CMD_REQUEST_MESSAGE(msg id, ...)
            512 => {
                let id = whole(c.param(0)).ok_or(plain(CmdResult::Failed))?;
                match id {
                    148 => follow_up.push(self.autopilot_version()),
                    22 => {
                        let i = whole(c.param(1)).ok_or(plain(CmdResult::Failed))? as usize;
                        follow_up.push(self.param_value(i).ok_or(plain(CmdResult::Failed))?);
                    }
                    _ => {
                        let t = Telem::from_msg_id(id).ok_or(plain(CmdResult::Unsupported))?;
                        // Home and origin exist only after the GPS fix; the message follows
                        // by itself (HomeChanged) once they do.
                        if let Some(m) = self.build(t, now_us) {
                            follow_up.push(m);
                        }
                    }
                }
            }
            // MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
            520 => follow_up.push(self.autopilot_version()),
            _ => return Err(plain(CmdResult::Unsupported)),
        }
        Ok(())
    }

    /// MAV_CMD_DO_REPOSITION(speed, flags, -, yaw deg, lat, lon, alt). The altitude is in the
    /// command's frame: relative to home (3, 6), above terrain (10, 11: the simulator has no
    /// terrain, so above the local origin), or AMSL.
    fn reposition(&mut self, c: &Cmd) -> Result<(), Refusal> {
        let (lat, lon) = c.lat_lon();
        let alt = f64::from(c.z);
        let home_alt = self.ap.home_geo().alt_m;
        let alt_amsl = match c.frame {
            Some(3) | Some(6) => alt + home_alt,
            Some(10) | Some(11) => alt + self.ap.local_frame().origin().alt_m,
            _ => alt,
        };
        let change_mode = whole(c.param(1)).is_some_and(|f| f & 1 != 0);
        self.ap.reposition(
            lat,
            lon,
            alt_amsl,
            c.param(3).to_radians(),
            c.param(0),
            change_mode,
        )
    }
}
