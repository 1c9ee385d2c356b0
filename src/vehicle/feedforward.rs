//! Adaptive feed-forward, sans-IO: learns per vehicle what the autopilot's position
//! controller leaves out of our setpoints, and adds it to them.
//!
//! Two things are learnt, each by least squares with exponential forgetting over a window of
//! vehicle time (never wall time):
//!
//! * **Drag** `ĉ` (1/s, acceleration per m/s). Observable without knowing the autopilot's
//!   feedback terms: a multicopter accelerates along its thrust axis `t̂` (from ATTITUDE), so
//!   whatever it meets across that axis is drag. With `a` the measured acceleration (velocity
//!   fixes differenced over ~0.2 s), `v` the velocity, `g` gravity and `P⊥ = I − t̂t̂ᵀ`:
//!   `P⊥(a + g·ẑ) = −c·P⊥v + P⊥b`, with `b` a constant horizontal acceleration (wind drag,
//!   attitude bias) estimated beside `c` so that it does not bias it.
//! * **Lag** `τ̂` (s): what the vehicle still trails its plan by. With the setpoint sent `τ_a`
//!   ahead of the plan, a vehicle lagging its setpoint by `L` is `e = (L − τ_a)·v_plan` behind
//!   the plan, so `z = e + τ_a·v_plan ≈ L·v_plan`: regressing `z` on `v_plan` gives `L`
//!   whatever advance is applied (the position error `e` is taken against the plan at the
//!   fix's own time).
//!
//! And one thing is measured, not fitted:
//!
//! * **Drift** `b̂` (m/s): how fast the reported position moves beyond what the reported
//!   velocity accounts for, `b̂ = (Δp − ∫v dt)/T` over the last second (`DRIFT_WINDOW_S`). An
//!   estimator that corrects its position from GNSS but not its velocity in step (PX4's EKF2
//!   on SIH: 0.27 m/s RMS horizontally and 0.17 m/s vertically, measured) makes the vehicle fly
//!   its velocity setpoint while its position runs off at `b`, until the position loop's
//!   `K_p·e` balances it (PX4's MPC_XY_P 0.95: `e ≈ b/K_p`, a third of a metre). Sending the
//!   velocity `v_ff − b̂` cancels it. A consistent estimator (ArduCopter's EKF3 in SITL: 0.02
//!   m/s; the simulator's ArduPilot flavour) gives `b̂ ≈ 0`.
//!
//! The machine sends `a_ff + w_c·ĉ·v` (capped at [`DRAG_ACC_MAX`]; PX4 only, see
//! [`Gate::drag`]) and `v_ff − w_b·b̂` (at most [`DRIFT_MAX`], fading out
//! beyond it), and samples the plan `w_τ·τ̂` ahead (at most [`LAG_MAX_S`]). The weights `w`
//! slew between 0 and 1, so the correction fades in once an estimate has converged and out
//! when it may not be used; the drift's drops to 0 at once (a hold must be still).

use nalgebra::{Matrix3, Vector3};

/// Standard gravity (m/s²), as the autopilots use it.
const GRAVITY: f64 = 9.80665;
/// Physical range of the learnt drag (1/s): SIH's airframe has 1, a real quadrotor 0.1–0.5.
pub const DRAG_MAX: f64 = 2.0;
/// Largest acceleration the drag term may add (m/s², ≈ 31° of tilt).
pub const DRAG_ACC_MAX: f64 = 6.0;
/// Largest time advance (s).
pub const LAG_MAX_S: f64 = 0.5;
/// Largest drift the velocity sent is corrected by (m/s): beyond it the estimator is not
/// drifting but failing (or the reports carry no real velocity), and that is the
/// autopilot's to handle: the correction fades out.
pub const DRIFT_MAX: f64 = 1.0;
/// The drift is measured over this span of reports (vehicle s): it changes within seconds
/// (measured on PX4 SIH: the last second's drift predicts the next second's to half).
const DRIFT_WINDOW_S: f64 = 1.0;
/// A report whose position moved this much (m) beyond its velocity is an estimator reset
/// or a glitch, not drift: the measurement starts again.
const DRIFT_STEP_MAX: f64 = 0.5;
/// Largest constant acceleration (wind drag, attitude bias) the drag fit absorbs (m/s²).
const BIAS_MAX: f64 = 3.0;
/// Forgetting windows (vehicle s): long enough to average a patrol's turns, short enough to
/// follow a change of payload or wind.
const DRAG_WINDOW_S: f64 = 30.0;
const LAG_WINDOW_S: f64 = 20.0;
/// Acceleration is the velocity difference over at least this span (vehicle s) …
const ACC_SPAN_MIN_S: f64 = 0.15;
/// … and at most this one (longer: a gap in the telemetry, skipped).
const ACC_SPAN_MAX_S: f64 = 0.5;
/// Below this speed (m/s) a sample says little about drag or lag and is not used.
const SPEED_MIN: f64 = 1.0;
/// Samples beyond these are garbage, not flight (m/s, m/s², m).
const SPEED_SANE: f64 = 50.0;
const ACC_SANE: f64 = 30.0;
const ERROR_SANE: f64 = 10.0;
/// Samples needed before an estimate may count as converged: the drag fit sees the physics
/// directly and settles in a couple of seconds; the lag fit averages a tracking error.
const DRAG_MIN_SAMPLES: u32 = 40;
const LAG_MIN_SAMPLES: u32 = 100;
/// A drag fit that has not converged after this many samples (no clear drag, a noisy
/// vehicle) no longer holds the lag fit back.
const DRAG_PENDING_SAMPLES: u32 = 600;
/// Converged when the estimate's standard error is below the first bound; no longer
/// converged above the second (hysteresis: no flapping, no flood of log lines).
const DRAG_SE: (f64, f64) = (0.03, 0.08);
const LAG_SE: (f64, f64) = (0.02, 0.05);
/// How fast a correction fades in or out (share per vehicle s).
const WEIGHT_SLEW: f64 = 1.0;
/// Initial variance of the drag fit's parameters.
const P0: f64 = 10.0;

/// One position-and-velocity report, mission ENU, with the thrust axis of the latest
/// attitude report (`None`: no attitude, no drag sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Vehicle time of the report (s).
    pub t: f64,
    /// Position (m).
    pub pos: Vector3<f64>,
    /// Velocity (m/s).
    pub vel: Vector3<f64>,
    /// Unit thrust axis (up when level).
    pub axis: Option<Vector3<f64>>,
}

/// What the machine lets the estimator do this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gate {
    /// Flying under our setpoints (transit or patrol): its motion shows its drag, which is
    /// physics whatever it is asked to do, so that is learnt before the patrol begins.
    pub moving: bool,
    /// Steady following of the plan: the samples are the vehicle tracking its plan.
    pub learn: bool,
    /// The correction may be sent (the weights slew to 1; else to 0).
    pub apply: bool,
    /// The autopilot takes the acceleration field as a force feed-forward, so the drag may go
    /// there (else it is learnt and logged only). PX4 adds that field to its velocity loop's
    /// output (`PositionControl::_velocityControl`). ArduCopter takes it as the target's own
    /// acceleration and integrates its target with it (`AC_PosControl::
    /// input_pos_vel_accel_NE_m`, `update_pos_vel_accel_xy`): a drag term there runs the
    /// target ahead of the setpoint (ArduCopter SITL, tower patrol: 0.26 m RMS without the
    /// feed-forward, 0.49 m with the drag sent).
    pub drag: bool,
}

/// The correction to send now.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Applied {
    /// Drag added: `a_ff += drag · v_ff` (1/s).
    pub drag: f64,
    /// Time advance: the plan is sampled this far ahead (vehicle s).
    pub advance: f64,
    /// Drift taken off the velocity sent (m/s, mission ENU).
    pub drift: Vector3<f64>,
}

/// The estimator's state, for the flight log and tests.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Learnt drag (1/s).
    pub drag: f64,
    /// Learnt lag (s).
    pub lag: f64,
    /// The drag estimate is good enough to send.
    pub drag_converged: bool,
    /// The lag estimate is good enough to send.
    pub lag_converged: bool,
    /// Measured drift of the reported position beyond the reported velocity (m/s).
    pub drift: Vector3<f64>,
    /// A full window of drift is measured.
    pub drift_measured: bool,
}

/// `θ = [c, b_east, b_north]` of `P⊥(a + g·ẑ) = −c·P⊥v + P⊥b`, by recursive least squares.
#[derive(Debug, Clone)]
struct DragFit {
    theta: Vector3<f64>,
    p: Matrix3<f64>,
    /// Forgetting-weighted sum of squared residuals (m²/s⁴) and of the weights: their
    /// ratio is the residual variance, from the first sample on.
    rss: f64,
    weights: f64,
    samples: u32,
    converged: bool,
}

impl DragFit {
    fn new() -> Self {
        Self {
            theta: Vector3::zeros(),
            p: Matrix3::identity() * P0,
            rss: 0.0,
            weights: 0.0,
            samples: 0,
            converged: false,
        }
    }

    fn update(&mut self, acc: Vector3<f64>, vel: Vector3<f64>, axis: Vector3<f64>, dt: f64) {
        let perp = Matrix3::identity() - axis * axis.transpose();
        let y = perp * (acc + Vector3::z() * GRAVITY);
        let pv = perp * vel;
        if pv.norm() < SPEED_MIN {
            return; // no drag to see across the thrust axis (hovering, or climbing straight)
        }
        let lambda = (-dt / DRAG_WINDOW_S).exp();
        let mut r2 = 0.0;
        for i in 0..3 {
            let phi = Vector3::new(-pv[i], perp[(i, 0)], perp[(i, 1)]);
            // Forget once per sample, not once per row.
            let lam = if i == 0 { lambda } else { 1.0 };
            let pphi = self.p * phi;
            let denom = lam + phi.dot(&pphi);
            if !(denom.is_finite() && denom > 1e-12) {
                continue;
            }
            let k = pphi / denom;
            // A sample far off the fit (a bump, a glitch) moves it by a bounded amount.
            let clip = 5.0 * self.noise().sqrt().max(0.1);
            let r = (y[i] - phi.dot(&self.theta)).clamp(-clip, clip);
            r2 += r * r;
            self.theta += k * r;
            self.p = (self.p - k * pphi.transpose()) / lam;
        }
        // Two of the three rows carry information (the third is along the thrust axis).
        self.rss = lambda * self.rss + r2 / 2.0;
        self.weights = lambda * self.weights + 1.0;
        self.bound();
        self.samples = self.samples.saturating_add(1);
    }

    /// Keeps the estimate in its physical range and the covariance from winding up.
    fn bound(&mut self) {
        let ok = self
            .theta
            .iter()
            .chain(self.p.iter())
            .all(|x| x.is_finite());
        if !ok || self.p.trace() > 3.0 * P0 {
            *self = Self::new();
            return;
        }
        self.theta[0] = self.theta[0].clamp(0.0, DRAG_MAX);
        for i in 1..3 {
            self.theta[i] = self.theta[i].clamp(-BIAS_MAX, BIAS_MAX);
        }
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    /// The residual variance (m²/s⁴); a generous 4 before any sample.
    fn noise(&self) -> f64 {
        if self.weights > 0.0 {
            self.rss / self.weights
        } else {
            4.0
        }
    }

    fn std_error(&self) -> f64 {
        (self.p[(0, 0)].max(0.0) * self.noise()).sqrt()
    }
}

/// `L` of `z ≈ L·v_plan`, by least squares with forgetting.
#[derive(Debug, Clone, Default)]
struct LagFit {
    s_zv: f64,
    s_vv: f64,
    s_zz: f64,
    samples: u32,
    converged: bool,
}

impl LagFit {
    fn update(&mut self, z: Vector3<f64>, v: Vector3<f64>, dt: f64) {
        let lambda = (-dt / LAG_WINDOW_S).exp();
        self.s_zv = lambda * self.s_zv + z.dot(&v);
        self.s_vv = lambda * self.s_vv + v.norm_squared();
        self.s_zz = lambda * self.s_zz + z.norm_squared();
        self.samples = self.samples.saturating_add(1);
    }

    fn lag(&self) -> f64 {
        if self.s_vv > 0.0 {
            (self.s_zv / self.s_vv).clamp(0.0, LAG_MAX_S)
        } else {
            0.0
        }
    }

    /// The standard error of the lag, from the residual left by the fit (per sample as if
    /// independent: a rough but monotone measure of how settled the fit is).
    fn std_error(&self) -> f64 {
        if self.s_vv <= 0.0 || self.samples < 2 {
            return f64::INFINITY;
        }
        let l = self.s_zv / self.s_vv;
        let rss = (self.s_zz - 2.0 * l * self.s_zv + l * l * self.s_vv).max(0.0);
        // Effective samples: a window's worth, or fewer early on.
        let n = f64::from(self.samples.min(400)).max(2.0);
        (rss / self.s_vv / n).sqrt()
    }
}

/// The reported position against the reported velocity's integral: `d = p − ∫v dt`, whose
/// rate over the window is the drift.
#[derive(Debug, Clone, Default)]
struct DriftMeter {
    /// `(t, d)` of the reports within the window (and the one just before it).
    samples: std::collections::VecDeque<(f64, Vector3<f64>)>,
    /// The last report: time, position, velocity.
    last: Option<(f64, Vector3<f64>, Vector3<f64>)>,
    /// `∫v dt` since the measurement began (m).
    dead_reckoned: Vector3<f64>,
}

impl DriftMeter {
    fn update(&mut self, t: f64, pos: Vector3<f64>, vel: Vector3<f64>) {
        let sane = pos.iter().chain(vel.iter()).all(|c| c.is_finite()) && vel.norm() < SPEED_SANE;
        if !sane {
            *self = Self::default();
            return;
        }
        if let Some((t0, p0, v0)) = self.last {
            let dt = t - t0;
            let step = (pos - p0) - (v0 + vel) * 0.5 * dt;
            if !(dt > 0.0 && dt <= ACC_SPAN_MAX_S) || step.norm() > DRIFT_STEP_MAX {
                // A gap, the clock going back, or a jump of the estimate: begin again here.
                *self = Self::default();
            } else {
                self.dead_reckoned += (v0 + vel) * 0.5 * dt;
            }
        }
        self.last = Some((t, pos, vel));
        self.samples.push_back((t, pos - self.dead_reckoned));
        while self
            .samples
            .get(1)
            .is_some_and(|&(t1, _)| t - t1 >= DRIFT_WINDOW_S)
        {
            self.samples.pop_front();
        }
    }

    /// The drift over a full window (`None` before one is measured).
    fn drift(&self) -> Option<Vector3<f64>> {
        let (&(t0, d0), &(t1, d1)) = (self.samples.front()?, self.samples.back()?);
        let span = t1 - t0;
        (span >= DRIFT_WINDOW_S).then(|| (d1 - d0) / span)
    }
}

/// A velocity report kept for differencing.
#[derive(Debug, Clone, Copy)]
struct Motion {
    t: f64,
    vel: Vector3<f64>,
    axis: Vector3<f64>,
}

/// The adaptive feed-forward of one vehicle.
#[derive(Debug, Clone)]
pub struct FeedForward {
    sysid: u8,
    enabled: bool,
    drag: DragFit,
    lag: LagFit,
    drift: DriftMeter,
    /// Recent velocity reports (≤ [`ACC_SPAN_MAX_S`]).
    recent: Vec<Motion>,
    last_fix_t: Option<f64>,
    last_drag_t: Option<f64>,
    last_lag_t: Option<f64>,
    last_v: Option<f64>,
    w_drag: f64,
    w_lag: f64,
    w_drift: f64,
    /// The drag correction in force when the lag fit began.
    lag_basis: f64,
}

impl FeedForward {
    /// A fresh estimator for vehicle `sysid` (named in its log lines), switched on.
    pub fn new(sysid: u8) -> Self {
        Self {
            sysid,
            enabled: true,
            drag: DragFit::new(),
            lag: LagFit::default(),
            drift: DriftMeter::default(),
            recent: Vec::new(),
            last_fix_t: None,
            last_drag_t: None,
            last_lag_t: None,
            last_v: None,
            w_drag: 0.0,
            w_lag: 0.0,
            w_drift: 0.0,
            lag_basis: 0.0,
        }
    }

    /// HP_FF: off, the correction fades out (learning goes on, so that switching it on again
    /// applies a settled estimate).
    pub fn set_enabled(&mut self, on: bool) {
        self.enabled = on;
    }

    /// Whether the correction is switched on (HP_FF).
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The estimates.
    pub fn estimate(&self) -> Estimate {
        Estimate {
            drag: self.drag.theta[0],
            lag: self.lag.lag(),
            drag_converged: self.drag.converged,
            lag_converged: self.lag.converged,
            drift: self.drift.drift().unwrap_or_else(Vector3::zeros),
            drift_measured: self.drift.drift().is_some(),
        }
    }

    /// The correction to send now.
    pub fn applied(&self) -> Applied {
        Applied {
            drag: self.w_drag * self.drag.theta[0],
            advance: self.w_lag * self.lag.lag(),
            // Capped as well as faded, so that what is sent stays continuous.
            drift: self.drift.drift().map_or_else(Vector3::zeros, |b| {
                b * (self.w_drift * DRIFT_MAX / b.norm().max(DRIFT_MAX))
            }),
        }
    }

    /// One setpoint tick at vehicle time `v`: `plan_vel` and `plan_pos` are the plan's
    /// setpoint now (not the corrected one), `fix` the latest report (a report already seen
    /// is not used twice).
    pub fn step(
        &mut self,
        v: f64,
        gate: Gate,
        plan_vel: Vector3<f64>,
        plan_pos: Vector3<f64>,
        fix: Option<&Observation>,
    ) {
        if !v.is_finite() {
            return;
        }
        let dt = self.last_v.map_or(0.0, |last| (v - last).clamp(0.0, 1.0));
        self.last_v = Some(v);
        if let Some(f) = fix.filter(|f| self.last_fix_t.is_none_or(|t| f.t > t)) {
            self.last_fix_t = Some(f.t);
            self.remember(f);
            self.drift.update(f.t, f.pos, f.vel);
            if gate.learn || gate.moving {
                self.learn_drag();
            }
            if gate.learn {
                // The lag is what is left with the drag correction in force: once that has
                // changed, what was learnt of it no longer holds. And while the drag fit is
                // young and about to be sent, the lag is not worth learning yet.
                let basis = self.applied().drag;
                if (basis - self.lag_basis).abs() > 0.05 + 0.1 * self.lag_basis {
                    self.lag = LagFit::default();
                    self.lag_basis = basis;
                }
                let drag_pending = self.drag.samples > 0
                    && !self.drag.converged
                    && self.drag.samples < DRAG_PENDING_SAMPLES;
                if !drag_pending {
                    self.learn_lag(v, f, plan_vel, plan_pos);
                }
            }
        }
        self.converge();
        let allow = gate.apply && self.enabled;
        let slew = |w: &mut f64, on: bool| {
            let target = if on { 1.0 } else { 0.0 };
            *w += (target - *w).clamp(-WEIGHT_SLEW * dt, WEIGHT_SLEW * dt);
        };
        slew(&mut self.w_drag, allow && gate.drag && self.drag.converged);
        slew(&mut self.w_lag, allow && self.lag.converged);
        // A drift beyond DRIFT_MAX fades out; leaving the plan cuts it at once (a hold must
        // be still, and its setpoint changes there anyway).
        let drifting = self.drift.drift().is_some_and(|b| b.norm() <= DRIFT_MAX);
        if allow {
            slew(&mut self.w_drift, drifting);
        } else {
            self.w_drift = 0.0;
        }
    }

    fn remember(&mut self, f: &Observation) {
        if self.recent.last().is_some_and(|m| f.t <= m.t) {
            self.recent.clear(); // the clock went back: a reboot
        }
        let sane = f.vel.iter().all(|c| c.is_finite()) && f.vel.norm() < SPEED_SANE;
        let axis = f
            .axis
            .filter(|a| a.iter().all(|c| c.is_finite()) && (a.norm() - 1.0).abs() < 0.05);
        match axis {
            Some(axis) if sane => self.recent.push(Motion {
                t: f.t,
                vel: f.vel,
                axis: axis.normalize(),
            }),
            _ => self.recent.clear(),
        }
        let newest = f.t;
        self.recent.retain(|m| newest - m.t <= ACC_SPAN_MAX_S);
    }

    /// A drag sample from the velocity difference over the recent reports.
    fn learn_drag(&mut self) {
        let Some(new) = self.recent.last().copied() else {
            return;
        };
        // The oldest report at least ACC_SPAN_MIN_S back, the span's midpoint values.
        let Some(i) = self
            .recent
            .iter()
            .rposition(|m| new.t - m.t >= ACC_SPAN_MIN_S)
        else {
            return;
        };
        let old = self.recent[i];
        let span = new.t - old.t;
        let acc = (new.vel - old.vel) / span;
        if acc.norm().is_nan() || acc.norm() >= ACC_SANE {
            return;
        }
        let vel = (new.vel + old.vel) * 0.5;
        let axis: Vector3<f64> = self.recent[i..].iter().map(|m| m.axis).sum();
        if axis.norm() < 1e-6 {
            return;
        }
        let dt = self
            .last_drag_t
            .map_or(span, |t| (new.t - t).clamp(0.0, 1.0));
        self.last_drag_t = Some(new.t);
        self.drag.update(acc, vel, axis.normalize(), dt);
    }

    /// A lag sample: the plan now, moved back to the fix's time, against the fix.
    fn learn_lag(
        &mut self,
        v: f64,
        f: &Observation,
        plan_vel: Vector3<f64>,
        plan_pos: Vector3<f64>,
    ) {
        let age = (v - f.t).max(0.0);
        let e = plan_pos - plan_vel * age - f.pos;
        let ok = e.iter().chain(plan_vel.iter()).all(|c| c.is_finite())
            && e.norm() < ERROR_SANE
            && plan_vel.norm() >= SPEED_MIN
            && plan_vel.norm() < SPEED_SANE;
        if !ok {
            return;
        }
        let dt = self.last_lag_t.map_or(0.05, |t| (f.t - t).clamp(0.0, 1.0));
        self.last_lag_t = Some(f.t);
        let z = e + plan_vel * self.applied().advance;
        self.lag.update(z, plan_vel, dt);
    }

    /// Converged / no longer converged, with hysteresis; a convergence is logged once.
    fn converge(&mut self) {
        let id = self.sysid;
        let se = self.drag.std_error();
        if !self.drag.converged && self.drag.samples >= DRAG_MIN_SAMPLES && se < DRAG_SE.0 {
            self.drag.converged = true;
            tracing::info!(
                vehicle = id,
                drag = self.drag.theta[0],
                std_error = se,
                "feed-forward: drag learnt"
            );
        } else if self.drag.converged && (se.is_nan() || se >= DRAG_SE.1) {
            self.drag.converged = false;
            tracing::debug!(vehicle = id, std_error = se, "feed-forward: drag unsettled");
        }
        let se = self.lag.std_error();
        if !self.lag.converged && self.lag.samples >= LAG_MIN_SAMPLES && se < LAG_SE.0 {
            self.lag.converged = true;
            tracing::info!(
                vehicle = id,
                lag = self.lag.lag(),
                std_error = se,
                "feed-forward: lag learnt"
            );
        } else if self.lag.converged && (se.is_nan() || se >= LAG_SE.1) {
            self.lag.converged = false;
            tracing::debug!(vehicle = id, std_error = se, "feed-forward: lag unsettled");
        }
    }
}

/// The thrust axis (unit, mission ENU, up when level) of an attitude report (NED Euler
/// angles, rad): minus the body z axis.
pub fn thrust_axis_enu(roll: f64, pitch: f64, yaw: f64) -> Vector3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    // Body z in NED: the third column of Rz(yaw)·Ry(pitch)·Rx(roll).
    let z_ned = Vector3::new(cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr);
    // Thrust is −z; NED (n, e, d) → ENU (e, n, −d).
    Vector3::new(-z_ned.y, -z_ned.x, z_ned.z)
}

#[cfg(test)]
mod tests;
