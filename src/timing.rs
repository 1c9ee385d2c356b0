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

use nalgebra::Vector3;
use thiserror::Error;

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
}

fn positive(field: &'static str, value: f64) -> Result<(), TimingError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TimingError::NotPositive { field, value })
    }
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
        Self::smooth_knots(knots, limits)
    }

    /// [`Trajectory::smooth`] keeping the waypoints' buffer: no copy when it has room for two
    /// more (`Vec::with_capacity(n + 2)`), for the extra knots.
    pub fn smooth_owned(
        mut waypoints: Vec<Vector3<f64>>,
        limits: &Limits,
    ) -> Result<Self, TimingError> {
        check_waypoints(&waypoints)?;
        limits.validate()?;
        let (first, last) = (waypoints[0], waypoints[waypoints.len() - 1]);
        waypoints.reserve_exact(2);
        waypoints.insert(0, first);
        waypoints.push(last);
        Self::smooth_knots(waypoints, limits)
    }

    /// The smooth timing of the waypoints `knots[1..knots.len() - 1]` (checked), the first and
    /// last repeated at both ends as the extra knots' starting values.
    fn smooth_knots(knots: Vec<Vector3<f64>>, limits: &Limits) -> Result<Self, TimingError> {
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
        let mut factors = vec![1.0; n - 1];
        let mut iterations = 0;
        loop {
            spline.solve(&durations);
            let worst = spline
                .violations(limits, &mut factors)
                .ok_or(TimingError::NonFiniteResult)?;
            if worst <= 1.0 {
                break;
            }
            iterations += 1;
            if iterations >= MAX_STRETCH_ITERATIONS {
                // Uniform scaling is exact for the spline; the small extra margin absorbs the
                // rounding of the re-solve, and the loop re-checks anyway.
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
                // Cannot happen short of floating-point overflow; never loop forever.
                return Err(TimingError::NonFiniteResult);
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

/// Time of knot `p` of the smooth spline whose waypoint times are `times` (at least 2): the
/// waypoint times with the two extra knots at the middle of the first and last segments, or at
/// its thirds when there is only one. [`Spline::solve`] places the knots with these same
/// expressions, so the stored trajectory needs no knot times of its own.
#[inline]
fn cubic_knot_time(times: &[f64], p: usize) -> f64 {
    let n = times.len();
    // The common case first: an interior knot is a waypoint time (2 <= p < n).
    if (2..n).contains(&p) {
        return times[p - 1];
    }
    if n == 2 {
        let h = times[1];
        return match p {
            0 => 0.0,
            1 => h / 3.0,
            2 => 2.0 * h / 3.0,
            _ => h,
        };
    }
    match p {
        0 => 0.0,
        1 => 0.5 * times[1],
        p if p < n => times[p - 1],
        p if p == n => 0.5 * (times[n - 2] + times[n - 1]),
        _ => times[n - 1],
    }
}

/// Stretches the initial durations where the spline would obviously break the acceleration
/// limit, so that the solve-and-check rounds start close to the answer. The spline's knot
/// accelerations are estimated by one Jacobi sweep on its moment equations (ignoring the extra
/// end knots); [`PRESIZE_GAIN`] makes up for the sweep's typical underestimate on zig-zags.
/// Only a starting point: every result is still checked piece by piece afterwards.
fn presize(waypoints: &[Vector3<f64>], durations: &mut [f64], accel_target: f64) {
    let n = waypoints.len();
    if n < 3 {
        return;
    }
    // Row i of the moment equations: rhs = 6 (chord[i] - chord[i-1]) (chords are segment
    // velocities), diagonal 2 (h[i-1] + h[i]); rhs / diagonal is the zeroth Jacobi iterate.
    // Streams over the rows carrying a window of chords and zeroth iterates (moments at the
    // end waypoints are 0); segment i-1 is stretched as soon as the estimates at both its
    // ends are known, after which no later row reads its duration.
    let chord = |j: usize, h: f64| (waypoints[j + 1] - waypoints[j]) * (6.0 / h);
    let mut chord_l = chord(0, durations[0]);
    let mut chord_r = chord(1, durations[1]);
    let mut rhs = chord_r - chord_l;
    let mut inv_diag = 0.5 / (durations[0] + durations[1]);
    let mut m_prev = Vector3::zeros();
    let mut m_here = rhs * inv_diag;
    let mut accel_prev: f64 = 0.0;
    for i in 1..n - 1 {
        let (m_next, rhs_next, inv_diag_next) = if i + 1 < n - 1 {
            chord_l = chord_r;
            chord_r = chord(i + 1, durations[i + 1]);
            let r = chord_r - chord_l;
            let d = 0.5 / (durations[i] + durations[i + 1]);
            (r * d, r, d)
        } else {
            (Vector3::zeros(), Vector3::zeros(), 0.0)
        };
        let m1 = (rhs - m_prev * durations[i - 1] - m_next * durations[i]) * inv_diag;
        let accel = PRESIZE_GAIN * m1.norm();
        stretch_for(&mut durations[i - 1], accel_prev.max(accel), accel_target);
        accel_prev = accel;
        (m_prev, m_here, rhs, inv_diag) = (m_here, m_next, rhs_next, inv_diag_next);
    }
    stretch_for(&mut durations[n - 2], accel_prev, accel_target);
}

/// Scales a duration so that an acceleration estimate comes down to the target.
fn stretch_for(h: &mut f64, accel: f64, target: f64) {
    if accel > target {
        *h *= (accel / target).sqrt();
    }
}

/// The C2 cubic spline through the waypoints with the two extra knots, in moment form: knot
/// times, knot positions and accelerations ("moments") `m`. Buffers are reused between stretch
/// rounds.
struct Spline {
    /// Number of waypoints.
    n: usize,
    times: Vec<f64>,
    knots: Vec<f64>,
    y: Vec<Vector3<f64>>,
    m: Vec<Vector3<f64>>,
    /// Thomas-algorithm scratch (the other half of the forward sweep lives in `m`).
    cp: Vec<f64>,
}

impl Spline {
    /// The spline through `y[1..y.len() - 1]`, whose first and last entries repeat the end
    /// waypoints: they are the extra knots' starting values. The spline keeps `y` (no copy). With
    /// two waypoints the single segment is cut in three by both extra knots; otherwise the first
    /// and last segments are halved.
    fn new(y: Vec<Vector3<f64>>) -> Self {
        let knots = y.len();
        let n = knots - 2;
        Spline {
            n,
            times: vec![0.0; n],
            knots: vec![0.0; knots],
            y,
            m: vec![Vector3::zeros(); knots],
            cp: vec![0.0; knots - 2],
        }
    }

    /// Number of polynomial pieces.
    fn pieces(&self) -> usize {
        self.knots.len() - 1
    }

    /// Waypoint segment that piece `p` belongs to.
    fn segment_of_piece(&self, p: usize) -> usize {
        if self.n == 2 || p <= 1 {
            0
        } else if p >= self.n - 1 {
            self.n - 2
        } else {
            p - 1
        }
    }

    /// Solves for the moments with the given segment durations.
    fn solve(&mut self, durations: &[f64]) {
        let n = self.n;
        let big_n = self.pieces();
        self.times[0] = 0.0;
        let mut t = 0.0;
        for (slot, h) in self.times[1..].iter_mut().zip(durations) {
            t += h;
            *slot = t;
        }
        if n == 2 {
            let h = self.times[1];
            self.knots
                .copy_from_slice(&[0.0, h / 3.0, 2.0 * h / 3.0, h]);
        } else {
            self.knots[0] = 0.0;
            self.knots[1] = 0.5 * self.times[1];
            self.knots[2..n].copy_from_slice(&self.times[1..n - 1]);
            self.knots[n] = 0.5 * (self.times[n - 2] + self.times[n - 1]);
            self.knots[n + 1] = self.times[n - 1];
        }
        // Extra knots back to their base positions: their offsets are the unknowns.
        self.y[1] = self.y[0];
        self.y[big_n - 1] = self.y[big_n];
        let h_first = self.knots[1] - self.knots[0];
        let h_last = self.knots[big_n] - self.knots[big_n - 1];
        let c_start = h_first * h_first / 6.0;
        let c_end = h_last * h_last / 6.0;

        // Row i (knot i = 1..N-1): continuity of velocity,
        //   hl M[i-1] + 2(hl + hr) M[i] + hr M[i+1] = 6 (y[i+1]-y[i])/hr - 6 (y[i]-y[i-1])/hl,
        // with M[0] = M[N] = 0 (rest: zero acceleration) and y[1] = y[0] + c_start M[1],
        // y[N-1] = y[N] + c_end M[N-1] (zero velocity); the extra-knot terms move to the left.
        // Forward sweep of the Thomas algorithm fused with the assembly.
        let mut prev_cp = 0.0;
        let mut prev_dp = Vector3::zeros();
        let mut hl = h_first;
        let mut al = 6.0 / hl;
        // 6 × the velocity of the chord left of knot i.
        let mut chord_l = (self.y[1] - self.y[0]) * al;
        for i in 1..big_n {
            let hr = self.knots[i + 1] - self.knots[i];
            let ar = 6.0 / hr;
            let chord_r = (self.y[i + 1] - self.y[i]) * ar;
            let mut sub = if i == 1 { 0.0 } else { hl };
            let mut diag = 2.0 * (hl + hr);
            let mut sup = hr;
            if i <= 2 || i + 2 >= big_n {
                let ac = -(al + ar);
                if i == 1 {
                    diag -= ac * c_start;
                }
                if i == 2 {
                    sub -= al * c_start;
                }
                if i == big_n - 1 {
                    diag -= ac * c_end;
                    sup = 0.0; // M[N] = 0
                }
                if i + 2 == big_n {
                    sup -= ar * c_end;
                }
            }
            let inv_denom = 1.0 / (diag - sub * prev_cp);
            prev_cp = sup * inv_denom;
            prev_dp = (chord_r - chord_l - prev_dp * sub) * inv_denom;
            self.cp[i - 1] = prev_cp;
            self.m[i] = prev_dp;
            hl = hr;
            al = ar;
            chord_l = chord_r;
        }
        // Back substitution in place.
        self.m[0] = Vector3::zeros();
        self.m[big_n] = Vector3::zeros();
        for i in (1..big_n - 1).rev() {
            let next = self.m[i + 1];
            self.m[i] -= next * self.cp[i - 1];
        }
        self.y[1] = self.y[0] + self.m[1] * c_start;
        self.y[big_n - 1] = self.y[big_n] + self.m[big_n - 1] * c_end;
    }

    /// Checks every piece against the limits. Writes into `factors` the stretch factor each
    /// waypoint segment needs (1 when fine) and returns the largest, or `None` if anything
    /// overflowed (a non-finite time, position or moment makes a piece's norms non-finite).
    ///
    /// Branch-free but for the rare speed refinement: after `presize` many pieces sit near the
    /// acceleration limit, so a per-piece "fine?" branch would be unpredictable. A fine piece
    /// has factor 1, which leaves `factors` and the worst factor as they are (both start at 1).
    fn violations(&self, limits: &Limits, factors: &mut [f64]) -> Option<f64> {
        if !self.knots[self.pieces()].is_finite() {
            return None;
        }
        factors.iter_mut().for_each(|f| *f = 1.0);
        let v_lim = limits.max_speed * ACCEPT;
        let a_lim = limits.max_accel * ACCEPT;
        let (v_lim2, a_lim2) = (v_lim * v_lim, a_lim * a_lim);
        let (a_aim, v_aim) = (limits.max_accel * AIM, limits.max_speed * AIM);
        let mut worst: f64 = 1.0;
        // Sum of every norm below: NaN and infinity propagate through it (`max` drops NaN).
        let mut sentinel = 0.0;
        // Velocity and |acceleration|² at the start of the piece, carried from the end of the
        // previous one (C1: they agree to rounding). The trajectory starts at rest.
        let mut v0: Vector3<f64> = Vector3::zeros();
        let mut nv0: f64 = 0.0;
        let mut nm0: f64 = 0.0;
        // Non-NaN max in one instruction: a NaN anywhere makes the sentinel NaN and the result
        // `None`, so what `larger` does with NaN never matters.
        let larger = |a: f64, b: f64| if a > b { a } else { b };
        let pieces = self.pieces();
        let rows = self.knots[..=pieces]
            .windows(2)
            .zip(self.y[..=pieces].windows(2))
            .zip(self.m[..=pieces].windows(2));
        for (p, ((k, y), m)) in rows.enumerate() {
            let h = k[1] - k[0];
            let (m0, m1) = (m[0], m[1]);
            let chord = (y[1] - y[0]) * (1.0 / h);
            // Velocity as a quadratic Bézier: start, middle control point, end.
            let v2 = chord + (m0 + m1 * 2.0) * (h / 6.0);
            let v1 = v0 + m0 * (0.5 * h);
            let (nm1, nv1, nv2) = (m1.norm_squared(), v1.norm_squared(), v2.norm_squared());
            sentinel += nm1 + nv1 + nv2;
            let a2 = larger(nm0, nm1);
            let hull2 = larger(larger(nv0, nv1), nv2);
            let start = v0;
            (v0, nv0, nm0) = (v2, nv2, nm1);
            // Acceleration is linear on a piece: its norm peaks at a knot.
            let accel_factor = (a2.sqrt() / a_aim).sqrt();
            let mut factor: f64 = if a2 > a_lim2 {
                larger(accel_factor, 1.0)
            } else {
                1.0
            };
            if hull2 > v_lim2 {
                if let Some(speed) = speed_over_limit(start, v1, v2, v_lim) {
                    factor = larger(factor, speed / v_aim);
                }
            }
            let seg = self.segment_of_piece(p);
            factors[seg] = larger(factors[seg], factor);
            worst = larger(worst, factor);
        }
        sentinel.is_finite().then_some(worst)
    }

    fn into_trajectory(self, stretch_iterations: usize) -> Trajectory {
        Trajectory {
            waypoint_times: self.times,
            knot_pos: self.y,
            shape: Shape::Cubic { acc: self.m },
            stretch_iterations,
        }
    }
}

/// Decides whether the norm of the quadratic Bézier `c0, c1, c2` exceeds `limit` anywhere on
/// it, by subdividing its control polygon (which contains the curve). Returns `None` when it
/// provably stays within `limit`, otherwise an estimate of its peak norm (a point on the curve
/// above the limit, or the remaining hull bound if the split budget ran out: conservative).
fn speed_over_limit(
    c0: Vector3<f64>,
    c1: Vector3<f64>,
    c2: Vector3<f64>,
    limit: f64,
) -> Option<f64> {
    let limit2 = limit * limit;
    let ends = c0.norm_squared().max(c2.norm_squared());
    if ends > limit2 {
        return Some(ends.sqrt());
    }
    let mut budget = SPEED_SPLITS;
    match bezier_over(c0, c1, c2, limit2, &mut budget) {
        Over::No => None,
        Over::Point(n2) | Over::Bound(n2) => Some(n2.sqrt()),
    }
}

/// Outcome of one subdivision step of [`speed_over_limit`], norms squared.
enum Over {
    No,
    /// A point of the curve is over the limit: the curve's peak is at least this.
    Point(f64),
    /// The split budget ran out with this hull bound still over the limit.
    Bound(f64),
}

fn bezier_over(
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    limit2: f64,
    budget: &mut usize,
) -> Over {
    if b.norm_squared() <= limit2 {
        return Over::No; // the ends are known to be within
    }
    let ab = (a + b) * 0.5;
    let bc = (b + c) * 0.5;
    let mid = (ab + bc) * 0.5;
    let mid2 = mid.norm_squared();
    if mid2 > limit2 {
        return Over::Point(mid2);
    }
    if *budget == 0 {
        return Over::Bound(b.norm_squared());
    }
    *budget -= 1;
    match bezier_over(a, ab, mid, limit2, budget) {
        Over::No => bezier_over(mid, bc, c, limit2, budget),
        over => over,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn limits(cruise: f64, max: f64, accel: f64) -> Limits {
        Limits {
            cruise_speed: cruise,
            max_speed: max,
            max_accel: accel,
        }
    }

    /// Random 3-D walk with steps of 0.5–20 m; `repeat` marks steps that repeat the previous
    /// waypoint instead (zero-length segments).
    fn walk() -> impl Strategy<Value = Vec<Vector3<f64>>> {
        prop::collection::vec(
            (
                0.5f64..20.0,
                0.0f64..std::f64::consts::TAU,
                -1.5f64..1.5,
                prop::bool::weighted(0.05),
            ),
            1..40,
        )
        .prop_map(|steps| {
            let mut p = Vector3::new(3.0, -4.0, 10.0);
            let mut out = vec![p];
            for (len, heading, elev, repeat) in steps {
                if !repeat {
                    p += len
                        * Vector3::new(
                            heading.cos() * elev.cos(),
                            heading.sin() * elev.cos(),
                            elev.sin(),
                        );
                }
                out.push(p);
            }
            out
        })
    }

    fn limit_set() -> impl Strategy<Value = Limits> {
        (1.0f64..10.0, 1.0f64..2.0, 1.0f64..10.0)
            .prop_map(|(cruise, over, accel)| limits(cruise, cruise * over, accel))
    }

    fn assert_passes_through(traj: &Trajectory, waypoints: &[Vector3<f64>]) {
        assert_eq!(traj.waypoint_times().len(), waypoints.len());
        for (w, &t) in waypoints.iter().zip(traj.waypoint_times()) {
            let p = traj.sample(t).pos;
            assert!(
                (p - w).norm() < 1e-6,
                "misses waypoint at t={t}: {p} vs {w}"
            );
        }
    }

    /// Left and right limits of position, velocity and acceleration agree at every knot.
    fn assert_c2(traj: &Trajectory) {
        for p in 0..traj.knot_pos.len() - 2 {
            let t = traj.knot_time(p + 1);
            let left = traj.eval(p, t);
            let right = traj.eval(p + 1, t);
            assert!(
                (left.pos - right.pos).norm() < 1e-6,
                "pos jump at knot {}",
                p + 1
            );
            assert!(
                (left.vel - right.vel).norm() < 1e-6,
                "vel jump at knot {}",
                p + 1
            );
            assert!(
                (left.acc - right.acc).norm() < 1e-6,
                "acc jump at knot {}",
                p + 1
            );
        }
    }

    fn assert_at_rest(k: Kinematics) {
        assert!(k.vel.norm() < 1e-9, "moving: {}", k.vel);
        assert!(k.acc.norm() < 1e-9, "accelerating: {}", k.acc);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn smooth_respects_limits_everywhere(waypoints in walk(), lim in limit_set()) {
            let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
            assert_passes_through(&traj, &waypoints);
            assert_c2(&traj);
            assert_at_rest(traj.sample(0.0));
            assert_at_rest(traj.sample(traj.duration()));
            let mut hint = 0;
            let samples = (traj.duration() * 1000.0).ceil() as usize;
            for k in 0..=samples {
                let t = k as f64 / 1000.0;
                let s = traj.sample_hinted(t, &mut hint);
                prop_assert!(s.vel.norm() <= lim.max_speed * (1.0 + 1e-9),
                    "|v| = {} > {} at t = {t}", s.vel.norm(), lim.max_speed);
                prop_assert!(s.acc.norm() <= lim.max_accel * (1.0 + 1e-9),
                    "|a| = {} > {} at t = {t}", s.acc.norm(), lim.max_accel);
            }
            // Times increase strictly and the segment lookup agrees with them.
            for (j, w) in traj.waypoint_times().windows(2).enumerate() {
                prop_assert!(w[1] > w[0]);
                prop_assert_eq!(traj.segment_at(0.5 * (w[0] + w[1])), j);
            }
        }

        #[test]
        fn paper_stops_at_every_waypoint(waypoints in walk(), tp in 0.5f64..60.0) {
            let traj = Trajectory::paper(&waypoints, tp).unwrap();
            assert_passes_through(&traj, &waypoints);
            assert_c2(&traj);
            for (j, &t) in traj.waypoint_times().iter().enumerate() {
                prop_assert!((t - j as f64 * tp).abs() < 1e-9);
                assert_at_rest(traj.sample(t));
            }
            prop_assert!((traj.duration() - tp * (waypoints.len() - 1) as f64).abs() < 1e-9);
        }

        #[test]
        fn hinted_sampling_matches_binary_search(waypoints in walk(), ts in prop::collection::vec(-5.0f64..500.0, 1..50)) {
            let traj = Trajectory::smooth(&waypoints, &limits(5.0, 8.0, 4.0)).unwrap();
            let mut hint = 0;
            for t in ts {
                prop_assert_eq!(traj.sample_hinted(t, &mut hint), traj.sample(t));
            }
        }
    }

    #[test]
    fn straight_runs_cruise_at_cruise_speed() {
        let waypoints: Vec<_> = (0..60)
            .map(|i| Vector3::new(5.0 * i as f64, 0.0, 20.0))
            .collect();
        let lim = limits(5.0, 8.0, 3.0);
        let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
        let mid = traj.sample(0.5 * traj.duration());
        assert!((mid.vel.norm() - 5.0).abs() < 0.05, "{}", mid.vel.norm());
        // The run cannot be much longer than distance / cruise plus speeding up and slowing.
        let nominal = 295.0 / 5.0;
        assert!(traj.duration() > nominal && traj.duration() < nominal + 2.0 * 5.0 / 3.0 * 3.0);
    }

    #[test]
    fn sharp_turns_are_slowed_to_the_acceleration_limit() {
        // Zig-zag: without stretching, the spline at cruise would need > 20 m/s².
        let waypoints: Vec<_> = (0..30)
            .map(|i| Vector3::new(2.0 * i as f64, if i % 2 == 0 { 0.0 } else { 2.0 }, 5.0))
            .collect();
        let lim = limits(5.0, 6.0, 2.0);
        let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
        let peak = (0..=(traj.duration() * 200.0) as usize)
            .map(|k| traj.sample(k as f64 / 200.0).acc.norm())
            .fold(0.0, f64::max);
        assert!(peak <= 2.0 * (1.0 + 1e-9));
        assert!(peak > 2.0 * 0.8, "limit not used: {peak}");
    }

    #[test]
    fn two_and_three_waypoints() {
        for waypoints in [
            vec![Vector3::zeros(), Vector3::new(10.0, 0.0, 0.0)],
            vec![
                Vector3::zeros(),
                Vector3::new(10.0, 0.0, 0.0),
                Vector3::new(10.0, 10.0, 5.0),
            ],
        ] {
            let lim = limits(4.0, 6.0, 2.0);
            let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
            assert_passes_through(&traj, &waypoints);
            assert_c2(&traj);
            assert_at_rest(traj.sample(0.0));
            assert_at_rest(traj.sample(traj.duration()));
        }
    }

    #[test]
    fn repeated_and_identical_waypoints_are_handled() {
        let p = Vector3::new(1.0, 2.0, 3.0);
        let lim = limits(5.0, 8.0, 3.0);
        let all_same = Trajectory::smooth(&[p, p, p, p], &lim).unwrap();
        for k in 0..=100 {
            let s = all_same.sample(all_same.duration() * k as f64 / 100.0);
            assert!((s.pos - p).norm() < 1e-12 && s.vel.norm() < 1e-12);
        }
        let q = p + Vector3::new(20.0, 0.0, 0.0);
        let waypoints = [p, q, q, p];
        let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
        assert_passes_through(&traj, &waypoints);
        assert!(traj.waypoint_times().windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn sample_clamps_outside_the_trajectory() {
        let waypoints = [
            Vector3::zeros(),
            Vector3::new(3.0, 4.0, 0.0),
            Vector3::new(3.0, 4.0, 12.0),
        ];
        for traj in [
            Trajectory::paper(&waypoints, 2.0).unwrap(),
            Trajectory::smooth(&waypoints, &limits(2.0, 3.0, 1.0)).unwrap(),
        ] {
            let end = traj.duration();
            assert_eq!(traj.sample(-3.0), traj.sample(0.0));
            assert_eq!(traj.sample(f64::NAN), traj.sample(0.0));
            assert_eq!(traj.sample(end + 7.0), traj.sample(end));
            assert_eq!(traj.sample(f64::INFINITY), traj.sample(end));
            assert!((traj.sample(end + 7.0).pos - waypoints[2]).norm() < 1e-9);
            assert_eq!(traj.segment_at(-1.0), 0);
            assert_eq!(traj.segment_at(end + 1.0), 1);
            assert_eq!(traj.segment_at(traj.waypoint_times()[1]), 1);
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let w = [Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0)];
        let ok = limits(5.0, 8.0, 3.0);
        assert_eq!(
            Trajectory::smooth(&w[..1], &ok).unwrap_err(),
            TimingError::TooFewWaypoints { got: 1 }
        );
        assert_eq!(
            Trajectory::paper(&[], 1.0).unwrap_err(),
            TimingError::TooFewWaypoints { got: 0 }
        );
        let nan = [Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 0.0)];
        assert_eq!(
            Trajectory::smooth(&nan, &ok).unwrap_err(),
            TimingError::NonFiniteWaypoint { index: 1 }
        );
        for tp in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Trajectory::paper(&w, tp),
                Err(TimingError::NotPositive {
                    field: "segment_duration",
                    ..
                })
            ));
        }
        for (lim, field) in [
            (limits(0.0, 8.0, 3.0), "cruise_speed"),
            (limits(5.0, f64::NAN, 3.0), "max_speed"),
            (limits(5.0, 8.0, -3.0), "max_accel"),
        ] {
            assert!(matches!(
                Trajectory::smooth(&w, &lim),
                Err(TimingError::NotPositive { field: f, .. }) if f == field
            ));
        }
        assert!(matches!(
            Trajectory::smooth(&w, &limits(9.0, 8.0, 3.0)),
            Err(TimingError::CruiseAboveMax { .. })
        ));
        let huge = [Vector3::zeros(), Vector3::new(1e308, 1e308, 0.0)];
        assert_eq!(
            Trajectory::smooth(&huge, &ok).unwrap_err(),
            TimingError::NonFiniteResult
        );
    }

    /// The stored trajectory derives its knot times: they must be the solver's, bit for bit,
    /// and the waypoints read back from the knots must be the inputs, bit for bit.
    #[test]
    fn derived_knots_and_waypoints_are_exact() {
        let lim = limits(5.0, 8.0, 3.0);
        let zigzag = |n: usize| -> Vec<Vector3<f64>> {
            (0..n)
                .map(|i| Vector3::new(3.0 * i as f64, (i % 3) as f64 * 1.7, 5.0 + 0.1 * i as f64))
                .collect()
        };
        for n in [2, 3, 4, 17] {
            let w = zigzag(n);
            let mut knots = Vec::with_capacity(n + 2);
            knots.push(w[0]);
            knots.extend_from_slice(&w);
            knots.push(w[n - 1]);
            let mut spline = Spline::new(knots);
            let durations: Vec<f64> = (0..n - 1).map(|i| 1.0 + 0.37 * i as f64).collect();
            spline.solve(&durations);
            for (p, &k) in spline.knots.iter().enumerate() {
                assert_eq!(
                    cubic_knot_time(&spline.times, p).to_bits(),
                    k.to_bits(),
                    "n {n} knot {p}"
                );
            }
            let smooth = Trajectory::smooth(&w, &lim).unwrap();
            let owned = Trajectory::smooth_owned(w.clone(), &lim).unwrap();
            let paper = Trajectory::paper(&w, 2.0).unwrap();
            for traj in [&smooth, &owned, &paper] {
                assert_eq!(traj.waypoint_count(), n);
                assert!(traj.waypoints().eq(w.iter().copied()), "n {n}");
                assert_eq!(traj.waypoint(n - 1), Some(w[n - 1]));
                assert_eq!(traj.waypoint(n), None);
            }
            assert_eq!(smooth.waypoint_times(), owned.waypoint_times());
            for k in 0..=40 {
                let t = smooth.duration() * k as f64 / 40.0;
                assert_eq!(smooth.sample(t), owned.sample(t));
            }
        }
    }

    /// The piece lookup counts knots at or before `t`; at a knot itself the later piece wins,
    /// and each piece's interval is [knot p, knot p + 1).
    #[test]
    fn piece_lookup_agrees_with_the_knots() {
        let w: Vec<_> = (0..6)
            .map(|i| Vector3::new(4.0 * i as f64, (i % 2) as f64, 3.0))
            .collect();
        for traj in [
            Trajectory::smooth(&w, &limits(4.0, 6.0, 2.0)).unwrap(),
            Trajectory::smooth(&w[..2], &limits(4.0, 6.0, 2.0)).unwrap(),
            Trajectory::paper(&w, 1.5).unwrap(),
        ] {
            let pieces = traj.knot_pos.len() - 1;
            for p in 0..pieces {
                let (a, b) = (traj.knot_time(p), traj.knot_time(p + 1));
                assert!(a < b, "knots increase");
                assert_eq!(traj.piece_at(a), p);
                assert_eq!(traj.piece_at(0.5 * (a + b)), p);
            }
            assert_eq!(traj.piece_at(traj.duration()), pieces - 1);
        }
    }

    #[test]
    fn speed_bound_is_exact_enough() {
        // A straight hodograph whose middle control point overshoots the curve: the curve peaks
        // at (0.5 + 2*1.2 + 0.5) / 4 = 0.85 while the control polygon reaches 1.2.
        let c0 = Vector3::new(0.5, 0.0, 0.0);
        let c1 = Vector3::new(1.2, 0.0, 0.0);
        let c2 = Vector3::new(0.5, 0.0, 0.0);
        assert_eq!(speed_over_limit(c0, c1, c2, 0.86), None);
        let peak = speed_over_limit(c0, c1, c2, 0.84).unwrap();
        assert!((0.85..1.2).contains(&peak), "{peak}");
        // An end over the limit is reported as such.
        assert_eq!(speed_over_limit(c1, c0, c2, 1.0), Some(1.2));
    }
}
