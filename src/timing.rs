//! Time parametrisation of a waypoint sequence (SPEC §2.6, paper section 4).
//!
//! Two flavours, both passing through every waypoint exactly:
//! - [`Trajectory::paper`]: one rest-to-rest quintic per segment of fixed duration `T_P`, as in
//!   the paper; the vehicle stops at every waypoint.
//! - [`Trajectory::smooth`]: one C2 cubic spline in time through all waypoints (continuous
//!   position, velocity and acceleration), starting and ending at rest with zero velocity *and*
//!   zero acceleration, whose segment durations come from the vehicle's limits.
//!
//! ## How `smooth` picks its durations
//! Durations start at distance / cruise speed (with a floor, so a repeated waypoint becomes a
//! short loop back through the same point rather than a zero-length segment), then a cheap
//! presize pass stretches those whose acceleration, estimated by one Jacobi sweep of the
//! spline's equations, is obviously too high. The spline is solved (one tridiagonal
//! solve, three right-hand sides), every piece is checked against the limits on its whole
//! interval, not only at knots, and the waypoint segments that violate are stretched by the
//! factor that would fix an isolated piece (time scaling by `f` divides speed by `f` and
//! acceleration by `f²`), aimed slightly under the limit. Repeat until nothing violates. The
//! checks are exact or guaranteed upper bounds: acceleration is linear on a cubic piece, so its
//! norm peaks at a knot; velocity is a quadratic Bézier whose control polygon bounds it, refined
//! by subdivision only where the cheap bound is not enough. If the local stretching has not
//! settled after [`MAX_STRETCH_ITERATIONS`], all durations are scaled by the worst factor, which
//! is exact for a spline (uniform time scaling), so the result always satisfies the limits.
//!
//! Zero velocity and acceleration at both ends come from two extra knots (not waypoints) at the
//! middle of the first and last segments, whose positions are unknowns of the same
//! tridiagonal system (the classic "virtual points" construction); the system stays
//! tridiagonal and diagonally dominant.
//!
//! [`Trajectory::smooth_from`] starts from a given moving state instead, so that a patrol
//! planned cycle by cycle continues C2 across the hand-over: the start acceleration is the first
//! moment, and the start velocity fixes the first extra knot's base value. Rest is the special
//! case (same code, same bits). A moving start does not scale with the durations: the part of
//! the spline due to the start acceleration has speed growing with the durations, so
//! stretching may make things worse, and uniform scaling is no longer exact. Some starts within
//! the limits are then out of reach of this knot layout (measured: about 0.5 % of states
//! sampled on a previous trajectory, 8 % of random starts up to 0.6 of the limits), which
//! gives [`TimingError::StartNotReachable`] rather than a trajectory over the limits.

use nalgebra::Vector3;
use thiserror::Error;

mod spline;
pub mod warp;
use spline::*;

/// Local stretch rounds before falling back to one global time scaling.
pub const MAX_STRETCH_ITERATIONS: usize = 40;
/// Stretched pieces aim at this fraction of a limit, so that the coupling with neighbouring
/// pieces does not push them straight back over it.
const AIM: f64 = 0.93;
/// A piece is accepted when its (upper-bounded) speed and acceleration are within this
/// fraction of the limits.
const ACCEPT: f64 = 1.0 - 1e-9;
/// Shortest segment, as a fraction of the time to reach cruise speed at full acceleration.
const FLOOR_FRACTION: f64 = 0.1;
/// Absolute floor on a segment's duration, seconds: keeps knot times distinct in floating point.
const MIN_SEGMENT_SECONDS: f64 = 1e-3;
/// Gain on the presize acceleration estimate (one Jacobi sweep), tuned on random walks and
/// NDMH patrols: fewer solve rounds at equal mission duration (within 1 %).
const PRESIZE_GAIN: f64 = 1.2;
/// Subdivision budget of the tight speed bound on one piece.
const SPEED_SPLITS: usize = 256;
/// How far, metres, the start state of [`Trajectory::smooth_from`] may be from the first
/// waypoint (rounding of a sampled trajectory).
pub const START_POS_TOLERANCE: f64 = 1e-6;

/// Position, velocity and acceleration at one instant (ENU metres, m/s, m/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub acc: Vector3<f64>,
}

/// Vehicle limits for [`Trajectory::smooth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Nominal speed along straight runs, m/s.
    pub cruise_speed: f64,
    /// Never exceeded anywhere on the trajectory, m/s.
    pub max_speed: f64,
    /// Never exceeded anywhere on the trajectory, m/s².
    pub max_accel: f64,
}

impl Limits {
    /// Checks that every limit is a finite positive number and cruise ≤ max speed.
    pub fn validate(&self) -> Result<(), TimingError> {
        positive("cruise_speed", self.cruise_speed)?;
        positive("max_speed", self.max_speed)?;
        positive("max_accel", self.max_accel)?;
        if self.cruise_speed > self.max_speed {
            return Err(TimingError::CruiseAboveMax {
                cruise: self.cruise_speed,
                max: self.max_speed,
            });
        }
        Ok(())
    }
}

/// Why a trajectory could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TimingError {
    #[error("a trajectory needs at least 2 waypoints (got {got})")]
    TooFewWaypoints { got: usize },
    #[error("waypoint {index} is not finite")]
    NonFiniteWaypoint { index: usize },
    #[error("{field} must be a finite number greater than 0 (got {value})")]
    NotPositive { field: &'static str, value: f64 },
    #[error("cruise_speed {cruise} m/s is above max_speed {max} m/s")]
    CruiseAboveMax { cruise: f64, max: f64 },
    #[error(
        "timing overflowed (non-finite times or coefficients): waypoints too far apart or \
         limits too extreme"
    )]
    NonFiniteResult,
    #[error("the start state (position, velocity or acceleration) is not finite")]
    NonFiniteStart,
    #[error(
        "the start position is {distance} m from the first waypoint (at most \
         {START_POS_TOLERANCE} m)"
    )]
    StartOffWaypoint { distance: f64 },
    #[error("the start {quantity} {value} is above its limit {max}")]
    StartOverLimit {
        quantity: &'static str,
        value: f64,
        max: f64,
    },
    #[error(
        "no segment durations found within {iterations} stretch rounds that keep the limits \
         from this start state (e.g. at full speed and still speeding up)"
    )]
    StartNotReachable { iterations: usize },
}

fn positive(field: &'static str, value: f64) -> Result<(), TimingError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TimingError::NotPositive { field, value })
    }
}

/// The start's velocity and acceleration, or `None` at rest (exact zeros, so that rest takes
/// the rest path bit for bit), once checked against the first waypoint and the limits.
fn check_start(
    start: &Kinematics,
    first: Vector3<f64>,
    limits: &Limits,
) -> Result<Option<Start>, TimingError> {
    let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
    if !(finite(&start.pos) && finite(&start.vel) && finite(&start.acc)) {
        return Err(TimingError::NonFiniteStart);
    }
    let distance = (start.pos - first).norm();
    if distance > START_POS_TOLERANCE {
        return Err(TimingError::StartOffWaypoint { distance });
    }
    for (quantity, value, max) in [
        ("speed", start.vel.norm(), limits.max_speed),
        ("acceleration", start.acc.norm(), limits.max_accel),
    ] {
        if value > max {
            return Err(TimingError::StartOverLimit {
                quantity,
                value,
                max,
            });
        }
    }
    let rest = start.vel == Vector3::zeros() && start.acc == Vector3::zeros();
    Ok((!rest).then_some(Start {
        vel: start.vel,
        acc: start.acc,
    }))
}

fn check_waypoints(waypoints: &[Vector3<f64>]) -> Result<(), TimingError> {
    if waypoints.len() < 2 {
        return Err(TimingError::TooFewWaypoints {
            got: waypoints.len(),
        });
    }
    match waypoints
        .iter()
        .position(|w| !w.iter().all(|c| c.is_finite()))
    {
        Some(index) => Err(TimingError::NonFiniteWaypoint { index }),
        None => Ok(()),
    }
}

/// A timed curve through a sequence of waypoints, sampled at any time.
///
/// Compact on purpose (a fleet plan holds 10⁷ waypoints): per waypoint one time, one knot
/// position and, for `smooth`, one knot acceleration (56 bytes); the waypoints themselves are
/// not stored elsewhere ([`Trajectory::waypoint`] reads them from the knots), and the knot
/// times of `smooth` are derived from the waypoint times ([`cubic_knot_time`]).
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Time at each waypoint; starts at 0.
    waypoint_times: Vec<f64>,
    /// Position at each polynomial piece boundary ("knot"): the waypoints for `paper`; for
    /// `smooth` the waypoints with an extra knot after the first and before the last.
    knot_pos: Vec<Vector3<f64>>,
    shape: Shape,
    stretch_iterations: usize,
}

#[derive(Debug, Clone)]
enum Shape {
    /// Rest-to-rest quintic between consecutive knots.
    Quintic,
    /// Cubic spline: acceleration at each knot (the spline's "moments").
    Cubic { acc: Vec<Vector3<f64>> },
}

impl Trajectory {
    /// The paper's timing: each segment a quintic with zero velocity and acceleration at both
    /// ends and duration `segment_duration` (T_P); the vehicle stops at every waypoint.
    pub fn paper(waypoints: &[Vector3<f64>], segment_duration: f64) -> Result<Self, TimingError> {
        check_waypoints(waypoints)?;
        Self::paper_owned(waypoints.to_vec(), segment_duration)
    }

    /// [`Trajectory::paper`] keeping the waypoints' buffer (no copy).
    pub fn paper_owned(
        waypoints: Vec<Vector3<f64>>,
        segment_duration: f64,
    ) -> Result<Self, TimingError> {
        check_waypoints(&waypoints)?;
        positive("segment_duration", segment_duration)?;
        let times: Vec<f64> = (0..waypoints.len())
            .map(|j| j as f64 * segment_duration)
            .collect();
        if !times.iter().all(|t| t.is_finite()) {
            return Err(TimingError::NonFiniteResult);
        }
        Ok(Trajectory {
            waypoint_times: times,
            knot_pos: waypoints,
            shape: Shape::Quintic,
            stretch_iterations: 0,
        })
    }

    /// A C2 curve through every waypoint, at rest at both ends, with durations chosen so that
    /// speed ≤ `max_speed` and acceleration ≤ `max_accel` everywhere, cruising at about
    /// `cruise_speed` where the waypoints allow.
    pub fn smooth(waypoints: &[Vector3<f64>], limits: &Limits) -> Result<Self, TimingError> {
        check_waypoints(waypoints)?;
        limits.validate()?;
        let n = waypoints.len();
        let mut knots = Vec::with_capacity(n + 2);
        knots.push(waypoints[0]);
        knots.extend_from_slice(waypoints);
        knots.push(waypoints[n - 1]);
        Self::smooth_knots(knots, None, limits)
    }

    /// [`Trajectory::smooth`] keeping the waypoints' buffer: no copy when it has room for two
    /// more (`Vec::with_capacity(n + 2)`), for the extra knots.
    pub fn smooth_owned(
        waypoints: Vec<Vector3<f64>>,
        limits: &Limits,
    ) -> Result<Self, TimingError> {
        Self::smooth_owned_start(None, waypoints, limits)
    }

    /// [`Trajectory::smooth_owned`] starting from `start` (its `pos` must equal `waypoints[0]`
    /// to [`START_POS_TOLERANCE`]; velocity and acceleration within the limits) instead of
    /// rest; still at rest at the end. For planning cycle by cycle: a trajectory from a state
    /// sampled on the previous one continues it C2. From rest, bit-identical to `smooth_owned`.
    pub fn smooth_from(
        start: &Kinematics,
        waypoints: Vec<Vector3<f64>>,
        limits: &Limits,
    ) -> Result<Self, TimingError> {
        Self::smooth_owned_start(Some(start), waypoints, limits)
    }

    /// `smooth_owned` and `smooth_from` (`start` unchecked yet), validating once.
    fn smooth_owned_start(
        start: Option<&Kinematics>,
        mut waypoints: Vec<Vector3<f64>>,
        limits: &Limits,
    ) -> Result<Self, TimingError> {
        check_waypoints(&waypoints)?;
        limits.validate()?;
        let start = match start {
            Some(s) => check_start(s, waypoints[0], limits)?,
            None => None,
        };
        let (first, last) = (waypoints[0], waypoints[waypoints.len() - 1]);
        waypoints.reserve_exact(2);
        waypoints.insert(0, first);
        waypoints.push(last);
        Self::smooth_knots(waypoints, start, limits)
    }

    /// The smooth timing of the waypoints `knots[1..knots.len() - 1]` (checked), the first and
    /// last repeated at both ends as the extra knots' starting values, from a checked moving
    /// `start` (`None`: rest).
    fn smooth_knots(
        knots: Vec<Vector3<f64>>,
        start: Option<Start>,
        limits: &Limits,
    ) -> Result<Self, TimingError> {
        let n = knots.len() - 2;
        let waypoints = &knots[1..=n];
        let floor =
            (FLOOR_FRACTION * limits.cruise_speed / limits.max_accel).max(MIN_SEGMENT_SECONDS);
        let mut durations: Vec<f64> = waypoints
            .windows(2)
            .map(|w| ((w[1] - w[0]).norm() / limits.cruise_speed).max(floor))
            .collect();
        presize(waypoints, &mut durations, limits.max_accel * AIM);
        let mut spline = Spline::new(knots);
        spline.start = start;
        let mut factors = vec![1.0; n - 1];
        let mut iterations = 0;
        loop {
            spline.solve(&durations);
            let worst = spline.violations(limits, &mut factors).ok_or(match start {
                // The first round was finite: stretching against the start state overflowed.
                Some(_) if iterations > 0 => TimingError::StartNotReachable { iterations },
                _ => TimingError::NonFiniteResult,
            })?;
            if worst <= 1.0 {
                break;
            }
            iterations += 1;
            if iterations >= MAX_STRETCH_ITERATIONS {
                // Uniform scaling is exact for the spline from rest (not from a moving start:
                // its state does not scale); the small extra margin absorbs the rounding of the
                // re-solve, and the loop re-checks anyway.
                let scale = worst * (1.0 + 1e-6);
                durations.iter_mut().for_each(|h| *h *= scale);
            } else {
                for (h, f) in durations.iter_mut().zip(factors.iter()) {
                    if *f > 1.0 {
                        *h *= f;
                    }
                }
            }
            if iterations > MAX_STRETCH_ITERATIONS + 8 {
                // From rest this cannot happen short of floating-point overflow; never loop
                // forever.
                return Err(match start {
                    Some(_) => TimingError::StartNotReachable { iterations },
                    None => TimingError::NonFiniteResult,
                });
            }
        }
        Ok(spline.into_trajectory(iterations))
    }

    /// Position, velocity and acceleration at time `t`, clamped to `[0, duration]` (NaN gives the
    /// start). O(log n) in the number of waypoints.
    pub fn sample(&self, t: f64) -> Kinematics {
        let t = self.clamp(t);
        self.eval(self.piece_at(t), t)
    }

    /// Like [`Trajectory::sample`], O(1) when `t` is in or next to the piece in `hint` (as when
    /// streaming at a fixed rate); `hint` is updated.
    pub fn sample_hinted(&self, t: f64, hint: &mut usize) -> Kinematics {
        let t = self.clamp(t);
        let last = self.knot_pos.len() - 2;
        let fits = |p: usize| {
            p <= last && self.knot_time(p) <= t && (t < self.knot_time(p + 1) || p == last)
        };
        let piece = if fits(*hint) {
            *hint
        } else if fits(hint.saturating_add(1)) {
            *hint + 1
        } else {
            self.piece_at(t)
        };
        *hint = piece;
        self.eval(piece, t)
    }

    /// Total duration, seconds.
    pub fn duration(&self) -> f64 {
        self.waypoint_times.last().copied().unwrap_or(0.0)
    }

    /// The time at which the trajectory passes each waypoint.
    pub fn waypoint_times(&self) -> &[f64] {
        &self.waypoint_times
    }

    /// Number of waypoints (at least 2).
    pub fn waypoint_count(&self) -> usize {
        self.waypoint_times.len()
    }

    /// Waypoint `j`, bit for bit as given; `None` past the last.
    pub fn waypoint(&self, j: usize) -> Option<Vector3<f64>> {
        (j < self.waypoint_count()).then(|| self.knot_pos[self.waypoint_knot(j)])
    }

    /// The waypoints, in order, bit for bit as given.
    pub fn waypoints(&self) -> impl ExactSizeIterator<Item = Vector3<f64>> + '_ {
        (0..self.waypoint_count()).map(|j| self.knot_pos[self.waypoint_knot(j)])
    }

    /// Knot of waypoint `j < waypoint_count()`: `smooth` has an extra knot after the first
    /// waypoint and another before the last.
    fn waypoint_knot(&self, j: usize) -> usize {
        match self.shape {
            Shape::Quintic => j,
            Shape::Cubic { .. } if j == 0 => 0,
            Shape::Cubic { .. } if j + 1 == self.waypoint_count() => j + 2,
            Shape::Cubic { .. } => j + 1,
        }
    }

    /// Time of knot `p` (a piece boundary).
    fn knot_time(&self, p: usize) -> f64 {
        match self.shape {
            Shape::Quintic => self.waypoint_times[p],
            Shape::Cubic { .. } => cubic_knot_time(&self.waypoint_times, p),
        }
    }

    /// Index of the waypoint segment (from waypoint `i` to `i + 1`) containing `t`, clamped.
    pub fn segment_at(&self, t: f64) -> usize {
        let t = self.clamp(t);
        let segments = self.waypoint_times.len() - 1;
        self.waypoint_times
            .partition_point(|&w| w <= t)
            .clamp(1, segments)
            - 1
    }

    /// How many stretch rounds `smooth` needed (0 for `paper`); a diagnostic.
    pub fn stretch_iterations(&self) -> usize {
        self.stretch_iterations
    }

    fn clamp(&self, t: f64) -> f64 {
        if t > 0.0 {
            t.min(self.duration())
        } else {
            0.0
        }
    }

    /// The piece containing `t`: the number of knots at or before `t`, less one (clamped).
    /// Knot times never decrease, so that count is the waypoint times' count plus that of the
    /// extra knots of `smooth`.
    fn piece_at(&self, t: f64) -> usize {
        let pieces = self.knot_pos.len() - 1;
        let mut below = self.waypoint_times.partition_point(|&k| k <= t);
        if let Shape::Cubic { .. } = self.shape {
            below +=
                usize::from(self.knot_time(1) <= t) + usize::from(self.knot_time(pieces - 1) <= t);
        }
        below.clamp(1, pieces) - 1
    }

    /// Evaluates piece `p` at `t` (not clamped to the piece: tests use it for one-sided limits).
    fn eval(&self, p: usize, t: f64) -> Kinematics {
        let t0 = self.knot_time(p);
        let h = self.knot_time(p + 1) - t0;
        let u = t - t0;
        let y0 = self.knot_pos[p];
        let y1 = self.knot_pos[p + 1];
        match &self.shape {
            Shape::Quintic => {
                let s = u / h;
                let d = y1 - y0;
                let s2 = s * s;
                let s3 = s2 * s;
                Kinematics {
                    pos: y0 + d * (s3 * (10.0 + s * (-15.0 + 6.0 * s))),
                    vel: d * (s2 * (30.0 + s * (-60.0 + 30.0 * s)) / h),
                    acc: d * (s * (60.0 + s * (-180.0 + 120.0 * s)) / (h * h)),
                }
            }
            Shape::Cubic { acc } => {
                let m0 = acc[p];
                let m1 = acc[p + 1];
                let jerk = (m1 - m0) / h;
                let b = (y1 - y0) / h - (m0 * 2.0 + m1) * (h / 6.0);
                Kinematics {
                    pos: y0 + (b + (m0 * 0.5 + jerk * (u / 6.0)) * u) * u,
                    vel: b + (m0 + jerk * (u * 0.5)) * u,
                    acc: m0 + jerk * u,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
