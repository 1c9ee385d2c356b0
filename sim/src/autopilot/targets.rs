//! SET_POSITION_TARGET_* after decoding: counting, frame resolution and what each flavour
//! flies of it.

use nalgebra::{Rotation3, Vector3};

use super::*;

impl Autopilot {
    // ----- setpoints ---------------------------------------------------------------------------

    /// A SET_POSITION_TARGET_* addressed to this vehicle. Counted in any mode; flown in
    /// GUIDED/OFFBOARD. Returns whether the target was taken (now or, for PX4, for later).
    pub fn position_target(
        &mut self,
        now_us: u64,
        sender: (u8, u8),
        frame: TargetFrame,
        raw: RawTarget,
    ) -> bool {
        self.count_setpoint(now_us, sender);
        let Some(sp) = self.resolve_target(frame, &raw) else {
            return false;
        };
        let expires = sp.vel.is_some() || sp.acc.is_some();
        let target = GuidedTarget {
            sp,
            received_us: now_us,
            expires,
        };
        match self.flavor {
            Flavor::Px4 => {
                // PX4: mavlink_receiver.cpp publishes trajectory_setpoint and
                // offboard_control_mode for every accepted setpoint, in any mode.
                self.offboard = Some(target);
                if self.mode.behavior == Behavior::Guided {
                    self.guided = Some(target);
                }
                true
            }
            Flavor::ArduPilot => {
                if self.mode.behavior != Behavior::Guided {
                    return false;
                }
                self.takeoff = None;
                self.guided = Some(target);
                true
            }
        }
    }

    pub(super) fn count_setpoint(&mut self, now_us: u64, sender: (u8, u8)) {
        self.now_us = self.now_us.max(now_us);
        self.setpoints_total += 1;
        *self.setpoints_by_sender.entry(sender).or_insert(0) += 1;
        self.last_setpoint_us = Some(now_us);
    }

    /// A setpoint the flavour refuses (PX4: bad frame, force, nothing usable): counted, not
    /// flown, and no offboard proof of life.
    pub fn setpoint_refused(&mut self, now_us: u64, sender: (u8, u8)) {
        self.count_setpoint(now_us, sender);
    }

    /// ArduPilot's answer to a setpoint it cannot use (`mode_guided.init(true)`): in GUIDED, stop
    /// and hold where the vehicle is; in any other mode, nothing.
    pub fn guided_stop(&mut self, now_us: u64, sender: (u8, u8)) {
        self.count_setpoint(now_us, sender);
        if self.mode.behavior != Behavior::Guided {
            return;
        }
        self.takeoff = None;
        self.capture_hold();
        self.guided = None;
    }

    pub(super) fn resolve_target(
        &mut self,
        frame: TargetFrame,
        raw: &RawTarget,
    ) -> Option<Setpoint> {
        let here = self.pos();
        let yaw = self.heading();
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let (pos, vel, acc) = match frame {
            TargetFrame::LocalNed => (raw.pos, raw.vel, raw.acc),
            TargetFrame::LocalOffsetNed => (raw.pos.map(|p| p + here), raw.vel, raw.acc),
            TargetFrame::BodyNed | TargetFrame::BodyOffsetNed => (
                raw.pos.map(|p| rot * p + here),
                raw.vel.map(|v| rot * v),
                raw.acc.map(|a| rot * a),
            ),
            TargetFrame::Global(alt_ref) => {
                let pos = raw.pos.map(|g| {
                    let alt = match alt_ref {
                        AltRef::Amsl => g.z,
                        AltRef::RelHome => self.home_geo().alt_m + g.z,
                        AltRef::Terrain => self.frame.origin().alt_m + g.z,
                    };
                    self.frame.to_ned(&GeoPoint {
                        lat_deg: g.x,
                        lon_deg: g.y,
                        alt_m: alt,
                    })
                });
                (pos, raw.vel, raw.acc)
            }
        };
        // PX4 reads targets per axis: an unset position axis holds where the vehicle is, an
        // unset velocity or acceleration axis has no feed-forward.
        let fill = |v: Vector3<f64>, with: Vector3<f64>| {
            v.zip_map(&with, |a, b| if a.is_finite() { a } else { b })
        };
        let pos = pos.map(|p| fill(p, here));
        let vel = vel.map(|v| fill(v, Vector3::zeros()));
        let acc = acc.map(|a| fill(a, Vector3::zeros()));
        if pos.is_none()
            && vel.is_none()
            && acc.is_none()
            && raw.yaw.is_none()
            && raw.yaw_rate.is_none()
        {
            return None;
        }
        if let Some(y) = raw.yaw {
            self.yaw_hold = y;
        }
        let (yaw, yaw_rate) = match (raw.yaw, raw.yaw_rate) {
            (None, None) => (Some(self.yaw_hold), None),
            other => other,
        };
        // Yaw-only targets keep the current position.
        let pos = if pos.is_none() && vel.is_none() && acc.is_none() {
            Some(self.hold_pos)
        } else {
            pos
        };
        Some(Setpoint {
            pos,
            vel,
            acc,
            yaw,
            yaw_rate,
        })
    }
}
