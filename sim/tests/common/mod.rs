//! A sans-I/O bench for one simulated vehicle: messages in, physics stepped at 400 Hz,
//! everything it sends collected with its simulated time.

#![allow(dead_code)] // Each test file uses part of it.
#![allow(deprecated)] // REQUEST_DATA_STREAM is what ArduPilot clients send.

use hyperpatrol_sim::model::QuadModel;
use hyperpatrol_sim::protocol::{Flavor, LinkId, MavMessage, Outgoing, SimVehicle, VehicleConfig};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavDataStream, MavResult, COMMAND_LONG_DATA, REQUEST_DATA_STREAM_DATA,
};

pub const GCS: (u8, u8) = (255, 190);
pub const LINK: LinkId = LinkId(0);
pub const DT: f64 = 1.0 / 400.0;
pub const STEP_US: u64 = 2_500;
/// 2026-06-01T00:00:00Z, µs.
pub const UTC0: u64 = 1_780_272_000_000_000;

pub struct Bench {
    pub v: SimVehicle,
    pub now_us: u64,
}

impl Bench {
    pub fn new(flavor: Flavor, tweak: impl FnOnce(&mut VehicleConfig)) -> Bench {
        let mut cfg = VehicleConfig::new(1, flavor, QuadModel::default_quad());
        tweak(&mut cfg);
        let mut v = SimVehicle::new(cfg);
        v.attach_link(LINK);
        let mut b = Bench { v, now_us: 0 };
        // What ArduPilot clients do (PX4 streams without being asked and ignores it).
        b.send(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 4,
            target_system: 1,
            target_component: 0,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_ALL,
            start_stop: 1,
        }));
        b
    }

    pub fn send(&mut self, msg: MavMessage) -> Vec<Outgoing> {
        let mut out = Vec::new();
        self.v.handle(self.now_us, LINK, GCS, &msg, &mut out);
        out
    }

    /// Step `secs` of simulated time; everything sent, with the time it was sent.
    pub fn run(&mut self, secs: f64) -> Vec<(f64, MavMessage)> {
        let mut got = Vec::new();
        for _ in 0..(secs / DT).round() as u64 {
            self.now_us += STEP_US;
            self.v.step(self.now_us, DT);
            let mut out = Vec::new();
            self.v.poll(self.now_us, &mut out);
            let t = self.now_us as f64 * 1e-6;
            got.extend(out.into_iter().map(|o| (t, o.msg)));
        }
        got
    }

    pub fn arm(&mut self) -> (MavResult, Vec<String>) {
        self.arm_disarm(true)
    }

    /// ARM_DISARM(1 or 0): the ACK's result and the STATUSTEXTs before it.
    pub fn arm_disarm(&mut self, arm: bool) -> (MavResult, Vec<String>) {
        let out = self.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: if arm { 1.0 } else { 0.0 },
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }));
        let mut texts = Vec::new();
        let mut result = None;
        for o in out {
            match o.msg {
                // A refusal's reasons come before the ACK, as the real stacks send them.
                MavMessage::STATUSTEXT(t) if result.is_none() => {
                    texts.push(t.text.to_str().unwrap_or("").to_string());
                }
                MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                    result = Some(a.result);
                }
                _ => {}
            }
        }
        (result.expect("an ACK"), texts)
    }
}

impl Bench {
    /// COMMAND_LONG to (1, 1); the ACK's result.
    pub fn command(&mut self, command: MavCmd, p: [f32; 7]) -> MavResult {
        let out = self.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command,
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }));
        out.into_iter()
            .find_map(|o| match o.msg {
                MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
                _ => None,
            })
            .expect("an ACK")
    }
}
