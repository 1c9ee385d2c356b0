//! SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT as each real autopilot reads them: which frames,
//! which type_mask combinations, which fields are used and what is refused.
//!
//! ArduPilot (ArduCopter/GCS_MAVLink_Copter.cpp, `handle_message_set_position_target_local_ned`
//! and `_global_int`): a vector counts only if all three of its ignore bits are clear. Position
//! with velocity flies `set_destination_posvelaccel` in the local frames but
//! `set_destination_posvel` in the global ones: **the acceleration of a GLOBAL_INT target is
//! dropped**. Velocity alone flies velocity and acceleration, acceleration alone flies
//! acceleration, position alone flies position; any other combination (position with
//! acceleration, nothing at all), an unknown frame, a force setpoint with acceleration or a
//! non-finite velocity makes guided mode stop where it is (`mode_guided.init(true)`).
//!
//! PX4 (src/modules/mavlink/mavlink_receiver.cpp): LOCAL_NED per axis (an ignored or NaN axis is
//! NaN in the trajectory setpoint), BODY_NED velocity and acceleration only (rotated to NED),
//! any other local frame refused with a STATUSTEXT; GLOBAL_INT frames 5, 6 and 11 only, the
//! position when all three position bits are clear, velocity and acceleration per axis — all of
//! position, velocity and acceleration are used in both messages. A refused message is not an
//! offboard proof of life.

use mavlink::dialects::ardupilotmega::{
    SET_POSITION_TARGET_GLOBAL_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::Vector3;

use crate::autopilot::geo::e7_to_deg;
use crate::autopilot::{AltRef, Flavor, RawTarget, TargetFrame};

const POS_BITS: u16 = 0b111;
const VEL_BITS: u16 = 0b111 << 3;
const ACC_BITS: u16 = 0b111 << 6;
const FORCE_BIT: u16 = 1 << 9;
const YAW_BIT: u16 = 1 << 10;
const YAW_RATE_BIT: u16 = 1 << 11;

/// What the autopilot makes of one setpoint message.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    /// Fly this target (in GUIDED/OFFBOARD).
    Fly(TargetFrame, RawTarget),
    /// ArduPilot: stop and hold where the vehicle is (guided mode re-initialised).
    Stop,
    /// PX4: refused, with the STATUSTEXT it logs (critical).
    Reject(String),
    /// Dropped without a word (PX4 GLOBAL_INT with nothing usable).
    Ignore,
}

fn v3(v: [f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
}

fn all_clear(mask: u16, bits: u16) -> bool {
    mask & bits == 0
}

/// PX4: one vector per axis; an ignored or non-finite axis is NaN, and a vector with no usable
/// axis is None.
fn per_axis(mask: u16, shift: u16, v: [f32; 3]) -> Option<Vector3<f64>> {
    let mut out = Vector3::repeat(f64::NAN);
    for i in 0..3 {
        if mask & (1 << (shift + i as u16)) == 0 && v[i].is_finite() {
            out[i] = f64::from(v[i]);
        }
    }
    out.iter().any(|c| c.is_finite()).then_some(out)
}

fn yaws(mask: u16, yaw: f32, yaw_rate: f32) -> (Option<f64>, Option<f64>) {
    let s = |bit: u16, v: f32| (mask & bit == 0 && v.is_finite()).then_some(f64::from(v));
    (s(YAW_BIT, yaw), s(YAW_RATE_BIT, yaw_rate))
}

/// Position, velocity, acceleration a target flies.
type Pva = (
    Option<Vector3<f64>>,
    Option<Vector3<f64>>,
    Option<Vector3<f64>>,
);

/// ArduCopter's choice among its guided setters; `keep_acc_with_pos` is false for GLOBAL_INT.
fn ardupilot(
    mask: u16,
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    acc: Vector3<f64>,
    keep_acc_with_pos: bool,
) -> Option<Pva> {
    let (p, v, a) = (
        all_clear(mask, POS_BITS),
        all_clear(mask, VEL_BITS),
        all_clear(mask, ACC_BITS),
    );
    if (mask & FORCE_BIT != 0 && a) || (v && !vel.iter().all(|c| c.is_finite())) {
        return None;
    }
    let acc_if = |keep: bool| (a && keep).then_some(acc);
    match (p, v, a) {
        (true, true, _) => Some((Some(pos), Some(vel), acc_if(keep_acc_with_pos))),
        (false, true, _) => Some((None, Some(vel), acc_if(true))),
        (false, false, true) => Some((None, None, Some(acc))),
        (true, false, false) => Some((Some(pos), None, None)),
        _ => None,
    }
}

/// SET_POSITION_TARGET_LOCAL_NED.
pub fn local_ned(flavor: Flavor, d: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> Decoded {
    let mask = d.type_mask.bits();
    let frame_no = d.coordinate_frame as u32;
    let (yaw, yaw_rate) = yaws(mask, d.yaw, d.yaw_rate);
    let (pos, vel, acc) = ([d.x, d.y, d.z], [d.vx, d.vy, d.vz], [d.afx, d.afy, d.afz]);
    match flavor {
        Flavor::ArduPilot => {
            let frame = match frame_no {
                1 => TargetFrame::LocalNed,
                7 => TargetFrame::LocalOffsetNed,
                8 => TargetFrame::BodyNed,
                9 => TargetFrame::BodyOffsetNed,
                _ => return Decoded::Stop,
            };
            if all_clear(mask, POS_BITS) && !pos.iter().all(|c| c.is_finite()) {
                return Decoded::Stop;
            }
            match ardupilot(mask, v3(pos), v3(vel), v3(acc), true) {
                Some((pos, vel, acc)) => Decoded::Fly(
                    frame,
                    RawTarget {
                        pos,
                        vel,
                        acc,
                        yaw,
                        yaw_rate,
                    },
                ),
                None => Decoded::Stop,
            }
        }
        // PX4: mavlink_receiver.cpp handle_message_set_position_target_local_ned.
        Flavor::Px4 => {
            let (frame, raw) = match frame_no {
                1 => (
                    TargetFrame::LocalNed,
                    RawTarget {
                        pos: per_axis(mask, 0, pos),
                        vel: per_axis(mask, 3, vel),
                        acc: per_axis(mask, 6, acc),
                        yaw,
                        yaw_rate,
                    },
                ),
                8 => {
                    let whole = |bits: u16, v: [f32; 3]| {
                        (all_clear(mask, bits) && v.iter().all(|c| c.is_finite())).then(|| v3(v))
                    };
                    (
                        TargetFrame::BodyNed,
                        RawTarget {
                            pos: None,
                            vel: whole(VEL_BITS, vel),
                            acc: whole(ACC_BITS, acc),
                            yaw,
                            yaw_rate,
                        },
                    )
                }
                n => {
                    return Decoded::Reject(format!(
                        "SET_POSITION_TARGET_LOCAL_NED coordinate frame {n} unsupported"
                    ))
                }
            };
            px4_checks(mask, frame, raw, "SET_POSITION_TARGET_LOCAL_NED invalid")
        }
    }
}

/// PX4's common tail: force is refused, and at least one of position, velocity, acceleration.
fn px4_checks(mask: u16, frame: TargetFrame, raw: RawTarget, invalid: &str) -> Decoded {
    if raw.acc.is_some() && mask & FORCE_BIT != 0 {
        return Decoded::Reject("SET_POSITION_TARGET_LOCAL_NED force not supported".into());
    }
    if raw.pos.is_none() && raw.vel.is_none() && raw.acc.is_none() {
        return if invalid.is_empty() {
            Decoded::Ignore
        } else {
            Decoded::Reject(invalid.into())
        };
    }
    Decoded::Fly(frame, raw)
}

/// SET_POSITION_TARGET_GLOBAL_INT; the position comes out as (lat deg, lon deg, alt m).
pub fn global_int(flavor: Flavor, d: &SET_POSITION_TARGET_GLOBAL_INT_DATA) -> Decoded {
    let mask = d.type_mask.bits();
    let frame_no = d.coordinate_frame as u32;
    let (yaw, yaw_rate) = yaws(mask, d.yaw, d.yaw_rate);
    let (vel, acc) = ([d.vx, d.vy, d.vz], [d.afx, d.afy, d.afz]);
    let geo = Vector3::new(e7_to_deg(d.lat_int), e7_to_deg(d.lon_int), f64::from(d.alt));
    let pos_used = all_clear(mask, POS_BITS);
    match flavor {
        Flavor::ArduPilot => {
            // mavlink_coordinate_frame_to_location_alt_frame; checked only for a position.
            let alt_ref = match frame_no {
                0 | 5 => AltRef::Amsl,
                3 | 6 => AltRef::RelHome,
                10 | 11 => AltRef::Terrain,
                _ if pos_used => return Decoded::Stop,
                _ => AltRef::RelHome,
            };
            // unsigned_abs: i32::MIN has no i32 absolute value (found by fuzzing).
            let lat_ok = d.lat_int.unsigned_abs() <= 900_000_000
                && d.lon_int.unsigned_abs() <= 1_800_000_000;
            if pos_used && (!lat_ok || !geo.z.is_finite()) {
                return Decoded::Stop;
            }
            match ardupilot(mask, geo, v3(vel), v3(acc), false) {
                // The position + velocity controller cannot follow terrain altitudes.
                Some((Some(_), Some(_), _)) if alt_ref == AltRef::Terrain => Decoded::Stop,
                Some((pos, vel, acc)) => Decoded::Fly(
                    TargetFrame::Global(alt_ref),
                    RawTarget {
                        pos,
                        vel,
                        acc,
                        yaw,
                        yaw_rate,
                    },
                ),
                None => Decoded::Stop,
            }
        }
        // PX4: mavlink_receiver.cpp handle_message_set_position_target_global_int.
        Flavor::Px4 => {
            let alt_ref = match frame_no {
                5 => AltRef::Amsl,
                6 => AltRef::RelHome,
                11 => AltRef::Terrain,
                n if pos_used => {
                    return Decoded::Reject(format!(
                        "SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame {n}"
                    ))
                }
                _ => AltRef::RelHome,
            };
            let raw = RawTarget {
                pos: (pos_used && geo.iter().all(|c| c.is_finite())).then_some(geo),
                vel: per_axis(mask, 3, vel),
                acc: per_axis(mask, 6, acc),
                yaw,
                yaw_rate,
            };
            px4_checks(mask, TargetFrame::Global(alt_ref), raw, "")
        }
    }
}

#[cfg(test)]
mod tests;
