//! The vehicle machine (public API only) fed arbitrary decoded messages, operator commands and
//! ticks at fuzzed wall times. Asserts: no panic; every setpoint it sends is inside the
//! geofence and altitude band; after a takeover (PilotOverride, Interrupted) it sends no
//! setpoint, mode change, arm, takeoff or landing command until an operator command is
//! accepted.
// SET_MODE is deprecated in the XML, but the machine may send it: the check must name it.
#![allow(deprecated)]

use std::time::Duration;

use crate::common::message;
use arbitrary::{Result, Unstructured};
use hyperpatrol::vehicle::frames::ned_to_enu;
use hyperpatrol::vehicle::{
    shared, ComponentId, EndAction, MavMessage, Origin, Output, SafetyLimits, State, SystemId,
    TrajSample, Trajectory, VehicleCommand, VehicleConfig, VehicleMachine,
};
use nalgebra::Vector3;

/// A circle inside the fence (as the machine's tests fly).
#[derive(Debug)]
struct Circle;

impl Trajectory for Circle {
    fn sample(&self, t: f64) -> TrajSample {
        let t = t.clamp(0.0, 600.0);
        let (s, c) = (0.1 * t).sin_cos();
        TrajSample {
            pos: Vector3::new(20.0 * c, 20.0 * s, 15.0),
            vel: Vector3::new(-2.0 * s, 2.0 * c, 0.0),
            acc: Vector3::new(-0.2 * c, -0.2 * s, 0.0),
            yaw: (-s).atan2(-c),
        }
    }
    fn duration(&self) -> f64 {
        600.0
    }
}

const SYSID: u8 = 3;
const HOME: Vector3<f64> = Vector3::new(30.0, -5.0, 0.0);

fn limits(end_action: EndAction, takeoff: bool) -> SafetyLimits {
    SafetyLimits {
        max_radius: 40.0,
        min_alt: 2.0,
        max_alt: 40.0,
        max_tracking_error: 5.0,
        tracking_grace: 2.0,
        link_timeout: 3.0,
        end_action,
        takeoff_alt: takeoff.then_some(10.0),
    }
}

fn command(u: &mut Unstructured<'_>) -> Result<VehicleCommand> {
    Ok(match u.int_in_range(0..=5u8)? {
        0 => VehicleCommand::Start,
        1 => VehicleCommand::Pause,
        2 => VehicleCommand::Continue,
        3 => VehicleCommand::Stop(EndAction::Hold),
        4 => VehicleCommand::Stop(EndAction::Land),
        _ => VehicleCommand::Stop(EndAction::Rtl),
    })
}

/// Whether an output is the machine commanding the vehicle (not asking for telemetry).
fn commands_vehicle(msg: &MavMessage) -> bool {
    use hyperpatrol::mavio::dialect::MavCmd as C;
    match msg {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
        | MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_)
        | MavMessage::SET_MODE(_) => true,
        MavMessage::COMMAND_LONG(c) => matches!(
            c.command,
            C::MAV_CMD_DO_SET_MODE
                | C::MAV_CMD_COMPONENT_ARM_DISARM
                | C::MAV_CMD_NAV_TAKEOFF
                | C::MAV_CMD_NAV_LAND
                | C::MAV_CMD_NAV_RETURN_TO_LAUNCH
        ),
        _ => false,
    }
}

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    let end = *u.choose(&[EndAction::Hold, EndAction::Land, EndAction::Rtl])?;
    let safety = limits(end, u.arbitrary()?);
    let cfg = VehicleConfig {
        sysid: SystemId(SYSID),
        home_enu: HOME,
        origin: Origin::Local,
        safety,
        rate_hz: 20.0,
        cruise_speed: 5.0,
        max_speed: 10.0,
        max_acc: 3.0,
        guard: Default::default(),
    };
    let mut m = VehicleMachine::new(cfg, shared(Circle));
    // Slack for the f32 of the message: a setpoint on the fence itself is inside.
    let fence = SafetyLimits {
        max_radius: safety.max_radius + 1e-3,
        min_alt: safety.min_alt - 1e-3,
        max_alt: safety.max_alt + 1e-3,
        ..safety
    };
    let mut wall = Duration::from_secs(100);
    let mut taken_over = false;
    let mut ops = 0u32;
    while !u.is_empty() && ops < 5_000 {
        ops += 1;
        match u.int_in_range(0..=9u8)? {
            0..=4 => {
                let comp = if u.ratio(15u8, 16u8)? {
                    ComponentId(1)
                } else {
                    ComponentId(u.arbitrary()?)
                };
                if let Some(msg) = message(u)? {
                    m.handle_message(wall, comp, &msg);
                }
            }
            5 => {
                if m.command(wall, command(u)?).is_ok() {
                    taken_over = false;
                }
            }
            _ => {
                // Up to 2 s of wall time in steps of 1 ms, then a tick.
                wall += Duration::from_millis(u.int_in_range(0..=2000u64)?);
                m.tick(wall);
            }
        }
        if matches!(m.state(), State::PilotOverride | State::Interrupted) {
            taken_over = true;
        }
        for out in m.drain_outputs() {
            let Output::Send(msg) = out else { continue };
            if taken_over {
                assert!(!commands_vehicle(&msg), "after a takeover: {msg:?}");
            }
            if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) = &msg {
                let ned = Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
                let enu = HOME + ned_to_enu(&ned);
                // Only position setpoints carry a position (bit 0..2 of the mask clear).
                if sp.type_mask.bits() & 0b111 == 0 {
                    assert!(fence.contains(&enu), "setpoint outside the fence: {enu:?}");
                }
            }
        }
    }
    Ok(())
}

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let _ = run(&mut Unstructured::new(data));
}
