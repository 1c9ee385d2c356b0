//! Each message and type_mask the way ArduCopter and PX4 read it.

use super::*;
use mavlink::dialects::ardupilotmega::{MavFrame, PositionTargetTypemask};

/// pos + vel + acc + yaw (what the daemon streams).
const PVA: u16 = 0b1000_0000_0000;
/// pos + vel, acceleration ignored.
const PV: u16 = 0b1001_1100_0000;
/// Position only (pymavlink scripts: 3576).
const P: u16 = 0x0DF8;
/// Velocity only.
const V: u16 = 0x0DC7;
/// Acceleration only.
const A: u16 = 0x0C3F;
/// Position + acceleration, no velocity: no ArduCopter setter takes it.
const PA: u16 = 0x0C38;
/// Nothing but yaw.
const YAW_ONLY: u16 = 0x09FF;

fn local(mask: u16, frame: MavFrame) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: 1.0,
        y: 2.0,
        z: -3.0,
        vx: 0.5,
        vy: 0.25,
        vz: -0.1,
        afx: 0.2,
        afy: 0.1,
        afz: 0.05,
        yaw: 0.7,
        type_mask: PositionTargetTypemask::from_bits_retain(mask),
        coordinate_frame: frame,
        ..Default::default()
    }
}

#[allow(deprecated)]
fn global(mask: u16, frame: MavFrame) -> SET_POSITION_TARGET_GLOBAL_INT_DATA {
    SET_POSITION_TARGET_GLOBAL_INT_DATA {
        lat_int: -353_632_610,
        lon_int: 1_491_652_300,
        alt: 10.0,
        vx: 0.5,
        vy: 0.25,
        vz: -0.1,
        afx: 0.2,
        afy: 0.1,
        afz: 0.05,
        yaw: 0.7,
        type_mask: PositionTargetTypemask::from_bits_retain(mask),
        coordinate_frame: frame,
        ..Default::default()
    }
}

fn fields(d: &Decoded) -> (bool, bool, bool) {
    match d {
        Decoded::Fly(_, r) => (r.pos.is_some(), r.vel.is_some(), r.acc.is_some()),
        other => panic!("not flown: {other:?}"),
    }
}

#[test]
fn ardupilot_local_ned_honours_the_copter_combinations() {
    let ap = |mask| {
        local_ned(
            Flavor::ArduPilot,
            &local(mask, MavFrame::MAV_FRAME_LOCAL_NED),
        )
    };
    assert_eq!(fields(&ap(PVA)), (true, true, true));
    assert_eq!(fields(&ap(PV)), (true, true, false));
    assert_eq!(fields(&ap(P)), (true, false, false));
    assert_eq!(fields(&ap(V)), (false, true, false));
    assert_eq!(fields(&ap(V & !ACC_BITS)), (false, true, true));
    assert_eq!(fields(&ap(A)), (false, false, true));
    assert_eq!(ap(PA), Decoded::Stop);
    assert_eq!(ap(YAW_ONLY), Decoded::Stop);
    // One ignored axis ignores the whole vector.
    assert_eq!(fields(&ap(PVA | 0b100)), (false, true, true));
    // Force with acceleration: refused by stopping.
    assert_eq!(ap(PVA | FORCE_BIT), Decoded::Stop);
    let Decoded::Fly(frame, raw) = ap(PVA) else {
        unreachable!()
    };
    assert_eq!(frame, TargetFrame::LocalNed);
    assert_eq!(raw.yaw, Some(f64::from(0.7f32)));
    assert_eq!(raw.acc, Some(v3([0.2, 0.1, 0.05])));
}

#[test]
fn ardupilot_frames_and_bad_values_stop() {
    let with = |frame| local_ned(Flavor::ArduPilot, &local(P, frame));
    assert!(matches!(
        with(MavFrame::MAV_FRAME_LOCAL_OFFSET_NED),
        Decoded::Fly(TargetFrame::LocalOffsetNed, _)
    ));
    assert!(matches!(
        with(MavFrame::MAV_FRAME_BODY_NED),
        Decoded::Fly(TargetFrame::BodyNed, _)
    ));
    assert!(matches!(
        with(MavFrame::MAV_FRAME_BODY_OFFSET_NED),
        Decoded::Fly(TargetFrame::BodyOffsetNed, _)
    ));
    assert_eq!(with(MavFrame::MAV_FRAME_LOCAL_ENU), Decoded::Stop);
    let mut nan_vel = local(V, MavFrame::MAV_FRAME_LOCAL_NED);
    nan_vel.vx = f32::NAN;
    assert_eq!(local_ned(Flavor::ArduPilot, &nan_vel), Decoded::Stop);
}

#[test]
fn ardupilot_global_int_drops_the_acceleration_of_a_position_velocity_target() {
    let ap = |mask, frame| global_int(Flavor::ArduPilot, &global(mask, frame));
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    // The daemon's pos + vel + acc: ArduCopter's set_destination_posvel takes pos + vel only.
    assert_eq!(fields(&ap(PVA, rel)), (true, true, false));
    assert_eq!(fields(&ap(PV, rel)), (true, true, false));
    assert_eq!(fields(&ap(P, rel)), (true, false, false));
    // Velocity alone keeps its acceleration (set_velaccel), as in the local frame.
    assert_eq!(fields(&ap(V & !ACC_BITS, rel)), (false, true, true));
    assert_eq!(fields(&ap(A, rel)), (false, false, true));
    assert_eq!(ap(PA, rel), Decoded::Stop);
    let Decoded::Fly(frame, raw) = ap(P, rel) else {
        unreachable!()
    };
    assert_eq!(frame, TargetFrame::Global(AltRef::RelHome));
    let p = raw.pos.expect("position");
    assert!((p.x + 35.363261).abs() < 1e-7 && (p.y - 149.16523).abs() < 1e-7 && p.z == 10.0);
    #[allow(deprecated)]
    let amsl = MavFrame::MAV_FRAME_GLOBAL;
    assert!(matches!(
        ap(P, amsl),
        Decoded::Fly(TargetFrame::Global(AltRef::Amsl), _)
    ));
    // Terrain altitudes: position alone flies, position + velocity stops.
    let terrain = MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT;
    assert!(matches!(
        ap(P, terrain),
        Decoded::Fly(TargetFrame::Global(AltRef::Terrain), _)
    ));
    assert_eq!(ap(PV, terrain), Decoded::Stop);
    assert_eq!(ap(P, MavFrame::MAV_FRAME_LOCAL_NED), Decoded::Stop);
    let mut bad = global(P, rel);
    bad.lat_int = 950_000_000;
    assert_eq!(global_int(Flavor::ArduPilot, &bad), Decoded::Stop);
}

#[test]
fn px4_uses_position_velocity_and_acceleration_in_both_messages() {
    let px = |mask| local_ned(Flavor::Px4, &local(mask, MavFrame::MAV_FRAME_LOCAL_NED));
    assert_eq!(fields(&px(PVA)), (true, true, true));
    assert_eq!(fields(&px(PA)), (true, false, true));
    let g = |mask, frame| global_int(Flavor::Px4, &global(mask, frame));
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    assert_eq!(fields(&g(PVA, rel)), (true, true, true));
    // Per axis: z ignored leaves x and y, z is NaN.
    let Decoded::Fly(_, raw) = px(PVA | 0b100) else {
        unreachable!()
    };
    let p = raw.pos.expect("x and y");
    assert!(p.x == 1.0 && p.y == 2.0 && p.z.is_nan());
    // A global position needs all three bits.
    assert_eq!(fields(&g(PVA | 0b100, rel)), (false, true, true));
}

#[test]
fn px4_refuses_frames_force_and_empty_targets_with_its_texts() {
    let px = |mask, frame| local_ned(Flavor::Px4, &local(mask, frame));
    assert_eq!(
        px(P, MavFrame::MAV_FRAME_LOCAL_OFFSET_NED),
        Decoded::Reject("SET_POSITION_TARGET_LOCAL_NED coordinate frame 7 unsupported".into())
    );
    // BODY_NED: velocity and acceleration only.
    assert_eq!(
        fields(&px(PVA, MavFrame::MAV_FRAME_BODY_NED)),
        (false, true, true)
    );
    assert_eq!(
        px(YAW_ONLY, MavFrame::MAV_FRAME_LOCAL_NED),
        Decoded::Reject("SET_POSITION_TARGET_LOCAL_NED invalid".into())
    );
    assert_eq!(
        px(PVA | FORCE_BIT, MavFrame::MAV_FRAME_LOCAL_NED),
        Decoded::Reject("SET_POSITION_TARGET_LOCAL_NED force not supported".into())
    );
    let g = |mask, frame| global_int(Flavor::Px4, &global(mask, frame));
    #[allow(deprecated)]
    let non_int = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
    assert_eq!(
        g(P, non_int),
        Decoded::Reject("SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame 3".into())
    );
    assert_eq!(g(YAW_ONLY, MavFrame::MAV_FRAME_GLOBAL_INT), Decoded::Ignore);
    assert!(matches!(
        g(P, MavFrame::MAV_FRAME_GLOBAL_INT),
        Decoded::Fly(TargetFrame::Global(AltRef::Amsl), _)
    ));
}
