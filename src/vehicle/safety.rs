//! Safety monitors beside the machine: the autopilot's readiness to arm, the tracking
//! error, the fence checked on the vehicle's *reported* position, telemetry loss, and a
//! link that keeps dropping.

use super::machine::Phase;
use super::telemetry::POSITION_FRESH_S;
use super::{EndAction, Flavour, HoldReason, SafetyLimits, Severity, VehicleMachine};
use crate::keepout;
use nalgebra::Vector3;
use std::time::Duration;

/// With no readiness report at all (no SYS_STATUS, GPS_RAW_INT or EKF_STATUS_REPORT) this
/// long after the start, arm anyway: the autopilot's answer to the arm decides.
const READINESS_GRACE_S: f64 = 2.0;
/// Positions older than this (by their own stamps, vehicle s) while the patrol flies: hold.
const TELEMETRY_TIMEOUT_S: f64 = 2.0;
/// A vehicle outside the geofence this long (vehicle s) gets the mission's end action.
pub(super) const FENCE_OUT_LIMIT_S: f64 = 10.0;
/// SYS_STATUS sensor bit the autopilots set in `health` once their pre-arm checks pass.
const PREARM_CHECK: u32 = 0x1000_0000;
/// EKF_STATUS_REPORT flags a position-controlled takeoff needs: attitude, horizontal and
/// vertical velocity, absolute horizontal and vertical position.
const EKF_NEEDED: u16 = 0x01 | 0x02 | 0x04 | 0x10 | 0x20;
/// A vehicle whose link was lost this many times in flight within [`LINK_LOSS_WINDOW_S`]
/// is not rejoined to its patrol but held. On the tower mission at 50 % frame loss a link
/// was lost every 10 s or so: the vehicle stopped, rejoined and stopped again, each time
/// with the separation guard starting over, and two vehicles came 1.0 m apart
/// (`min_separation` 2 m). At 20 % loss it was lost 4 times in 3 vehicle-patrols of 250 s
/// (0.005 /s a vehicle): four in a minute is then about 1 in 3,000 a minute, while at 50 %
/// it comes within a minute.
pub(super) const LINK_LOSSES_MAX: usize = 4;
/// The window of [`LINK_LOSSES_MAX`] (vehicle s).
pub(super) const LINK_LOSS_WINDOW_S: f64 = 60.0;
/// EKF flags that make it unusable: constant-position mode, uninitialised, GPS glitching.
const EKF_BAD: u16 = 0x80 | 0x400 | 0x8000;

/// The autopilot's own readiness reports.
#[derive(Debug, Clone, Default)]
pub(super) struct Readiness {
    /// SYS_STATUS (present, health) bits.
    sys: Option<(u32, u32)>,
    gps_fix: Option<u8>,
    ekf_flags: Option<u16>,
}

impl Readiness {
    pub fn sys_status(&mut self, present: u32, health: u32) {
        self.sys = Some((present, health));
    }

    pub fn gps(&mut self, fix_type: u8) {
        self.gps_fix = Some(fix_type);
    }

    pub fn ekf(&mut self, flags: u16) {
        self.ekf_flags = Some(flags);
    }

    /// Whether every report this flavour sends has been heard (EKF_STATUS_REPORT is
    /// ArduPilot's); the telemetry request is repeated until then.
    pub fn complete(&self, flavour: Option<Flavour>) -> bool {
        self.sys.is_some()
            && self.gps_fix.is_some()
            && (self.ekf_flags.is_some() || flavour != Some(Flavour::ArduPilot))
    }

    /// `Ok` when the reports say the vehicle is armable (or none came within the grace
    /// period), else what it is waiting for.
    pub fn verdict(&self, flavour: Option<Flavour>, waited: f64) -> Result<(), String> {
        if self.sys.is_none() && self.gps_fix.is_none() && self.ekf_flags.is_none() {
            return if waited >= READINESS_GRACE_S {
                Ok(())
            } else {
                Err("waiting for the autopilot's status".into())
            };
        }
        if let Some(fix) = self.gps_fix.filter(|f| *f < 3) {
            return Err(format!("waiting for a 3D GPS fix (fix type {fix})"));
        }
        if let Some(flags) = self.ekf_flags {
            if flags & EKF_NEEDED != EKF_NEEDED || flags & EKF_BAD != 0 {
                return Err(format!("waiting for the EKF (flags 0x{flags:04x})"));
            }
        }
        if let Some((present, health)) = self.sys {
            // ArduPilot declares the pre-arm bit present and sets its health when the checks
            // pass; PX4 sets it in health only (its SYS_STATUS stream; what MAVSDK's
            // is_armable reads), so there an unset health bit is "not yet", not "not used".
            let declared = present & PREARM_CHECK != 0 || flavour == Some(Flavour::Px4);
            if declared && health & PREARM_CHECK == 0 {
                return Err("pre-arm checks not passing".into());
            }
        }
        Ok(())
    }
}

/// Timers and memories of the safety reactions.
#[derive(Debug, Clone, Default)]
pub(super) struct SafetyMonitor {
    pub readiness: Readiness,
    track_err_since: Option<f64>,
    outside_since: Option<f64>,
    /// The last autopilot text about arming ("PreArm: ...", "Arm: ...").
    arm_text: Option<String>,
    /// The last refusal of an arming request (result name).
    refusal: Option<String>,
    /// What the readiness wait is waiting for.
    waiting: Option<String>,
    /// When (vehicle s) the link was lost in flight, within the last window.
    link_losses: Vec<f64>,
}

impl SafetyMonitor {
    pub fn reset_tracking(&mut self) {
        self.track_err_since = None;
    }

    /// Notes a link lost in flight at `v` (older losses than the window are dropped).
    pub fn link_lost(&mut self, v: f64) {
        self.link_losses.retain(|&t| v - t < LINK_LOSS_WINDOW_S);
        self.link_losses.push(v);
    }

    /// Losses in the window ending at `v`.
    pub fn link_losses(&self, v: f64) -> usize {
        self.link_losses
            .iter()
            .filter(|&&t| v - t < LINK_LOSS_WINDOW_S)
            .count()
    }

    /// An explicit start forgives the link's past.
    pub fn forget_link_losses(&mut self) {
        self.link_losses.clear();
    }

    pub fn reset_breach(&mut self) {
        self.outside_since = None;
    }

    pub fn clear_refusal(&mut self) {
        self.arm_text = None;
        self.refusal = None;
        self.waiting = None;
    }

    pub fn autopilot_text(&mut self, text: &str) {
        let t = text.trim_start().to_ascii_lowercase();
        if t.starts_with("prearm") || t.starts_with("arm") || t.contains("arming denied") {
            self.arm_text = Some(text.trim().to_string());
        }
    }

    pub fn arm_refused(&mut self, result: &str) {
        self.refusal = Some(result.to_string());
    }

    pub fn waiting_for(&mut self, why: String) {
        self.waiting = Some(why);
    }

    /// The autopilot's reason first (its STATUSTEXT), then ours.
    pub fn not_armable_reason(&self, flavour: Option<Flavour>, waited: f64) -> String {
        if let Some(t) = &self.arm_text {
            return t.clone();
        }
        if let Err(w) = self.readiness.verdict(flavour, waited) {
            return w;
        }
        match (&self.refusal, &self.waiting, flavour) {
            (Some(r), _, _) => format!("arm answered {r}"),
            (None, Some(w), _) => w.clone(),
            _ => "no answer from the autopilot".into(),
        }
    }

    /// `Some(error)` once the tracking error has exceeded the bound for the grace period.
    pub fn tracking_exceeded(
        &mut self,
        v: f64,
        err: Option<f64>,
        limits: &SafetyLimits,
    ) -> Option<f64> {
        match err {
            Some(e) if e > limits.max_tracking_error => {
                let since = *self.track_err_since.get_or_insert(v);
                (v - since >= limits.tracking_grace).then_some(e)
            }
            _ => {
                self.track_err_since = None;
                None
            }
        }
    }

    /// How long the vehicle has been outside the fence (`None` when inside).
    fn breach(&mut self, v: f64, outside: bool) -> Option<f64> {
        if !outside {
            self.outside_since = None;
            return None;
        }
        Some(v - *self.outside_since.get_or_insert(v))
    }
}

impl VehicleMachine {
    /// Why a setpoint at `p` may not be sent (`None`: it may): outside the geofence, or
    /// within a keep-out's margin (the plan keeps every margin; so does anything we send).
    pub(super) fn barred(&self, p: &Vector3<f64>) -> Option<String> {
        if !self.cfg.safety.contains(p) {
            return Some("outside geofence".into());
        }
        keepout::violated(&self.keepouts, p).map(|(k, _)| {
            let z = &self.keepouts[k];
            format!("inside keep-out \"{}\" (margin {} m)", z.name, z.margin)
        })
    }

    /// Whether a setpoint (or hold point) at `p` may be sent.
    pub(super) fn allowed(&self, p: &Vector3<f64>) -> bool {
        self.barred(p).is_none()
    }

    /// Why the vehicle's reported position `p` is where it must not be: outside the geofence,
    /// or within half a keep-out's margin (the other half is room for tracking error, so a
    /// plan that grazes its margin does not stop the patrol).
    fn fix_barred(&self, p: &Vector3<f64>) -> Option<String> {
        if !self.cfg.safety.contains(p) {
            return Some("outside the geofence".into());
        }
        self.keepouts
            .iter()
            .find(|z| z.shape.distance(p) < 0.5 * z.margin)
            .map(|z| format!("inside keep-out \"{}\"", z.name))
    }

    /// Watches the patrol: telemetry loss (positions stop while heartbeats go on) and the
    /// vehicle's reported position against the fence.
    pub(super) fn watch(&mut self, v: f64, wall: Duration) {
        if !self.state().commanding() {
            self.safety.reset_breach();
            return;
        }
        let Some(fix) = self.ap.fix else { return };
        // Age by the positions' own stamps (other telemetry keeps the clock going), and by
        // wall time at the clock's rate (nothing else arrives either).
        let stamp_age = v - fix.vtime;
        let wall_age = wall.saturating_sub(fix.wall).as_secs_f64() * self.clock.rate();
        let lost = stamp_age > TELEMETRY_TIMEOUT_S || wall_age > self.cfg.safety.link_timeout;
        if let Phase::Paused(HoldReason::Telemetry) = self.phase {
            if stamp_age <= POSITION_FRESH_S && wall_age <= POSITION_FRESH_S {
                self.positions_back(v);
            } else if v - self.state_since_v > self.cfg.safety.link_timeout.max(5.0) {
                let why = format!(
                    "no position for {:.0} s: autopilot hold",
                    stamp_age.max(wall_age)
                );
                self.begin_ending(v, EndAction::Hold, &why);
            }
            return;
        }
        if lost {
            self.streams.wanted = true;
            let hold = self.hold_point(false);
            let why = format!("no position for {:.1} s", stamp_age.max(wall_age));
            self.enter_hold(v, HoldReason::Telemetry, hold, &why);
            return;
        }
        if stamp_age > POSITION_FRESH_S {
            return;
        }
        let barred = self.fix_barred(&fix.enu);
        let Some(out_for) = self.safety.breach(v, barred.is_some()) else {
            return;
        };
        let place = barred.unwrap_or_default();
        if matches!(self.phase, Phase::Transit { .. } | Phase::Patrol) {
            let p = fix.enu;
            let why = format!("vehicle {place} at ({:.1}, {:.1}, {:.1})", p.x, p.y, p.z);
            let hold = self.hold_point(false);
            self.enter_hold(v, HoldReason::Geofence, hold, &why);
        } else if out_for > FENCE_OUT_LIMIT_S {
            let action = self.cfg.safety.end_action;
            let why = format!("{place} for {FENCE_OUT_LIMIT_S:.0} s");
            self.notice(Severity::Warning, format!("V{} {why}", self.cfg.sysid.0));
            self.begin_ending(v, action, &why);
        }
    }
}
