//! The boot sequence of each flavour: when, after power-on, the attitude estimate, the GPS 3-D
//! fix, the EKF origin and the pre-arm checks come good, and what the autopilot answers to an
//! arm request before then.
//!
//! Real SITL is not armable at once: ArduCopter needs ~24 s at speedup 1 (GPS fix ~10 s, EKF
//! origin and LOCAL_POSITION_NED ~20 s), PX4 with SIH says "Ready for takeoff!" after ~35 s. A
//! simulator that is armable at t = 0 hides every client bug of arming too early, so the
//! realistic sequence is the default and `--instant-ready` skips it. Times are simulated time.
//! Where the texts come from (ArduPilot AP_Arming_Copter, PX4 commander) is in
//! docs/autopilots.md.

use super::{CmdResult, Flavor};

/// How far the boot has got. Ordered: each stage implies the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum BootStage {
    /// Heartbeat only: the estimator has no attitude yet.
    Initialising,
    /// Attitude (tilt and yaw) aligned; no GPS fix.
    Attitude,
    /// GPS 3-D fix; the EKF does not use it yet (no origin, no position).
    GpsFix,
    /// EKF origin and home set: positions are reported, modes that need a position work.
    Origin,
    /// Pre-arm checks pass (SYS_STATUS pre-arm bit): the vehicle can arm.
    Ready,
}

/// Simulated seconds from boot at which each stage begins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BootTimes {
    pub attitude_s: f64,
    pub gps_fix_s: f64,
    pub origin_s: f64,
    pub ready_s: f64,
}

impl BootTimes {
    /// Ready at t = 0 (`--instant-ready`).
    pub const INSTANT: BootTimes = BootTimes {
        attitude_s: 0.0,
        gps_fix_s: 0.0,
        origin_s: 0.0,
        ready_s: 0.0,
    };

    /// The flavour's measured sequence. ArduCopter SITL (4.7/4.8-dev, speedup 1): GPS fix ~10 s,
    /// origin set ~20 s, pre-arm passes ~24 s. PX4 v1.15 SIH: "Ready for takeoff!" ~35 s; the
    /// fix and origin times are chosen to match the same GPS and EKF2 settling.
    pub fn realistic(flavor: Flavor) -> BootTimes {
        match flavor {
            Flavor::ArduPilot => BootTimes {
                attitude_s: 3.0,
                gps_fix_s: 10.0,
                origin_s: 20.0,
                ready_s: 24.0,
            },
            Flavor::Px4 => BootTimes {
                attitude_s: 3.0,
                gps_fix_s: 10.0,
                origin_s: 30.0,
                ready_s: 35.0,
            },
        }
    }

    /// The flavour's sequence stretched (or shrunk) so that pre-arm passes at `ready_s`
    /// (`--boot-time`). Zero or less is instant.
    pub fn scaled(flavor: Flavor, ready_s: f64) -> BootTimes {
        if !(ready_s.is_finite() && ready_s > 0.0) {
            return BootTimes::INSTANT;
        }
        let r = BootTimes::realistic(flavor);
        let k = ready_s / r.ready_s;
        BootTimes {
            attitude_s: r.attitude_s * k,
            gps_fix_s: r.gps_fix_s * k,
            origin_s: r.origin_s * k,
            ready_s,
        }
    }

    /// Every stage at once, `secs` after boot.
    pub fn all_at(secs: f64) -> BootTimes {
        let s = if secs.is_finite() { secs.max(0.0) } else { 0.0 };
        BootTimes {
            attitude_s: s,
            gps_fix_s: s,
            origin_s: s,
            ready_s: s,
        }
    }

    /// The stage reached at `now_us`.
    pub fn stage_at(&self, now_us: u64) -> BootStage {
        let t = now_us as f64 * 1e-6;
        if t >= self.ready_s {
            BootStage::Ready
        } else if t >= self.origin_s {
            BootStage::Origin
        } else if t >= self.gps_fix_s {
            BootStage::GpsFix
        } else if t >= self.attitude_s {
            BootStage::Attitude
        } else {
            BootStage::Initialising
        }
    }
}

/// What the autopilot answers to an ARM at `stage` (None = the boot does not stand in the way),
/// and the STATUSTEXT lines it sends with the refusal. ArduPilot: MAV_RESULT_FAILED and one
/// "PreArm: ..." line (AP_Arming::arm runs the pre-arm checks with reporting on). PX4: the
/// commander answers TEMPORARILY_REJECTED, after the failing health check and its own line.
pub fn arm_refusal(
    flavor: Flavor,
    stage: BootStage,
) -> Option<(CmdResult, &'static [&'static str])> {
    use BootStage::*;
    let texts: &'static [&'static str] = match (flavor, stage) {
        (_, Ready) => return None,
        (Flavor::ArduPilot, Initialising) => &["PreArm: EKF attitude is bad"],
        (Flavor::ArduPilot, Attitude) => &["PreArm: Need 3D Fix"],
        (Flavor::ArduPilot, GpsFix | Origin) => &["PreArm: Need Position Estimate"],
        // PX4: Commander::arm, "Arming denied: Resolve system health failures first" after the
        // HealthAndArmingChecks report ("Preflight Fail: ..."); TEMPORARILY_REJECTED.
        (Flavor::Px4, Initialising) => &[
            "Preflight Fail: ekf2 missing data",
            "Arming denied: Resolve system health failures first",
        ],
        (Flavor::Px4, _) => &[
            "Preflight Fail: GPS fix too low",
            "Arming denied: Resolve system health failures first",
        ],
    };
    let result = match flavor {
        Flavor::ArduPilot => CmdResult::Failed,
        Flavor::Px4 => CmdResult::TemporarilyRejected,
    };
    Some((result, texts))
}

/// STATUSTEXT lines the flavour sends when it enters `stage`.
pub fn stage_texts(flavor: Flavor, stage: BootStage) -> &'static [&'static str] {
    use BootStage::*;
    match (flavor, stage) {
        (Flavor::ArduPilot, Attitude) => &[
            "EKF3 IMU0 tilt alignment complete",
            "EKF3 IMU0 MAG0 initial yaw alignment complete",
        ],
        (Flavor::ArduPilot, GpsFix) => &["GPS 1: detected u-blox"],
        (Flavor::ArduPilot, Origin) => &["EKF3 IMU0 origin set", "EKF3 IMU0 is using GPS"],
        (Flavor::Px4, Ready) => &["Ready for takeoff!"],
        _ => &[],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realistic_sequences_reach_ready_when_the_real_autopilots_do() {
        let ap = BootTimes::realistic(Flavor::ArduPilot);
        assert_eq!(ap.stage_at(0), BootStage::Initialising);
        assert_eq!(ap.stage_at(9_999_999), BootStage::Attitude);
        assert_eq!(ap.stage_at(10_000_000), BootStage::GpsFix);
        assert_eq!(ap.stage_at(20_000_000), BootStage::Origin);
        assert_eq!(ap.stage_at(23_999_999), BootStage::Origin);
        assert_eq!(ap.stage_at(24_000_000), BootStage::Ready);
        let px4 = BootTimes::realistic(Flavor::Px4);
        assert_eq!(px4.stage_at(34_999_999), BootStage::Origin);
        assert_eq!(px4.stage_at(35_000_000), BootStage::Ready);
        assert_eq!(BootTimes::INSTANT.stage_at(0), BootStage::Ready);
    }

    #[test]
    fn scaled_keeps_the_order_and_ends_at_the_given_time() {
        let s = BootTimes::scaled(Flavor::ArduPilot, 12.0);
        assert_eq!(s.ready_s, 12.0);
        assert!((s.origin_s - 10.0).abs() < 1e-9 && (s.gps_fix_s - 5.0).abs() < 1e-9);
        assert_eq!(BootTimes::scaled(Flavor::Px4, 0.0), BootTimes::INSTANT);
        assert_eq!(BootTimes::scaled(Flavor::Px4, f64::NAN), BootTimes::INSTANT);
    }

    #[test]
    fn refusals_use_each_flavours_result_and_texts() {
        let (r, t) = arm_refusal(Flavor::ArduPilot, BootStage::Attitude).expect("refused");
        assert_eq!(r, CmdResult::Failed);
        assert_eq!(t, &["PreArm: Need 3D Fix"]);
        let (r, t) = arm_refusal(Flavor::Px4, BootStage::Origin).expect("refused");
        assert_eq!(r, CmdResult::TemporarilyRejected);
        assert!(t.iter().any(|l| l.starts_with("Arming denied")));
        assert!(arm_refusal(Flavor::Px4, BootStage::Ready).is_none());
        for stage in [
            BootStage::Initialising,
            BootStage::Attitude,
            BootStage::GpsFix,
            BootStage::Origin,
        ] {
            let (_, t) = arm_refusal(Flavor::ArduPilot, stage).expect("refused");
            assert!(t[0].starts_with("PreArm: "), "{t:?}");
        }
    }
}
