//! The smooth flavour's machinery

use super::*;

/// Time of knot `p` of the smooth spline whose waypoint times are `times` (at least 2): the
/// waypoint times with the two extra knots at the middle of the first and last segments, or at
/// its thirds when there is only one. [`Spline::solve`] places the knots with these same
/// expressions, so the stored trajectory needs no knot times of its own.
#[inline]
pub(super) fn cubic_knot_time(times: &[f64], p: usize) -> f64 {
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
pub(super) fn presize(waypoints: &[Vector3<f64>], durations: &mut [f64], accel_target: f64) {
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
pub(super) fn stretch_for(h: &mut f64, accel: f64, target: f64) {
    if accel > target {
        *h *= (accel / target).sqrt();
    }
}

/// A moving start of [`Trajectory::smooth_from`], checked.
#[derive(Debug, Clone, Copy)]
pub(super) struct Start {
    pub(super) vel: Vector3<f64>,
    pub(super) acc: Vector3<f64>,
}

/// The C2 cubic spline through the waypoints with the two extra knots, in moment form: knot
/// times, knot positions and accelerations ("moments") `m`. Buffers are reused between stretch
/// rounds.
pub(super) struct Spline {
    /// Number of waypoints.
    n: usize,
    pub(super) times: Vec<f64>,
    pub(super) knots: Vec<f64>,
    y: Vec<Vector3<f64>>,
    m: Vec<Vector3<f64>>,
    /// Thomas-algorithm scratch (the other half of the forward sweep lives in `m`).
    cp: Vec<f64>,
    /// Velocity and acceleration at the first knot; `None` is rest.
    pub(super) start: Option<Start>,
}

impl Spline {
    /// The spline through `y[1..y.len() - 1]`, whose first and last entries repeat the end
    /// waypoints: they are the extra knots' starting values. The spline keeps `y` (no copy). With
    /// two waypoints the single segment is cut in three by both extra knots; otherwise the first
    /// and last segments are halved.
    pub(super) fn new(y: Vec<Vector3<f64>>) -> Self {
        let knots = y.len();
        let n = knots - 2;
        Spline {
            n,
            times: vec![0.0; n],
            knots: vec![0.0; knots],
            y,
            m: vec![Vector3::zeros(); knots],
            cp: vec![0.0; knots - 2],
            start: None,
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
    pub(super) fn solve(&mut self, durations: &[f64]) {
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
        let h_first = self.knots[1] - self.knots[0];
        let h_last = self.knots[big_n] - self.knots[big_n - 1];
        let c_start = h_first * h_first / 6.0;
        let c_end = h_last * h_last / 6.0;
        // Extra knots back to their base positions: their offsets are the unknowns. From a
        // moving start, v(0) = (y[1] - y[0])/h - (2 a0 + M[1]) h/6 = v0 moves the base by
        // h v0 + h² a0/3.
        let (base_start, start_acc) = match self.start {
            None => (self.y[0], Vector3::zeros()),
            Some(s) => (
                self.y[0] + s.vel * h_first + s.acc * (h_first * h_first / 3.0),
                s.acc,
            ),
        };
        self.y[1] = base_start;
        self.y[big_n - 1] = self.y[big_n];

        // Row i (knot i = 1..N-1): continuity of velocity,
        //   hl M[i-1] + 2(hl + hr) M[i] + hr M[i+1] = 6 (y[i+1]-y[i])/hr - 6 (y[i]-y[i-1])/hl,
        // with M[0] = a0 (0 at rest), M[N] = 0 (zero acceleration) and y[1] = base_start +
        // c_start M[1], y[N-1] = y[N] + c_end M[N-1] (the end velocities); the extra-knot terms
        // move to the left, the known h_first M[0] of row 1 to the right (through `chord_l`).
        // Forward sweep of the Thomas algorithm fused with the assembly.
        let mut prev_cp = 0.0;
        let mut prev_dp = Vector3::zeros();
        let mut hl = h_first;
        let mut al = 6.0 / hl;
        // 6 × the velocity of the chord left of knot i (plus h_first a0 for row 1).
        let mut chord_l = (self.y[1] - self.y[0]) * al;
        if let Some(s) = self.start {
            chord_l += s.acc * h_first;
        }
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
        self.m[0] = start_acc;
        self.m[big_n] = Vector3::zeros();
        for i in (1..big_n - 1).rev() {
            let next = self.m[i + 1];
            self.m[i] -= next * self.cp[i - 1];
        }
        self.y[1] = base_start + self.m[1] * c_start;
        self.y[big_n - 1] = self.y[big_n] + self.m[big_n - 1] * c_end;
    }

    /// Checks every piece against the limits. Writes into `factors` the stretch factor each
    /// waypoint segment needs (1 when fine) and returns the largest, or `None` if anything
    /// overflowed (a non-finite time, position or moment makes a piece's norms non-finite).
    ///
    /// Branch-free but for the rare speed refinement: after `presize` many pieces sit near the
    /// acceleration limit, so a per-piece "fine?" branch would be unpredictable. A fine piece
    /// has factor 1, which leaves `factors` and the worst factor as they are (both start at 1).
    pub(super) fn violations(&self, limits: &Limits, factors: &mut [f64]) -> Option<f64> {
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
        // previous one (C1: they agree to rounding). At the first knot, the start state: it was
        // checked against the hard limits and cannot change, so it is capped at the acceptance
        // limits (a start at exactly a limit would otherwise never be accepted). The capped
        // velocity moves the Bézier by at most 1e-9 of the limit; the cap is a hair under the
        // acceptance limit so that its rounded norm is not above it.
        let (mut v0, mut nv0, mut nm0) = match self.start {
            None => (Vector3::zeros(), 0.0, 0.0),
            Some(s) => {
                let nv = s.vel.norm_squared();
                let vel = if nv > v_lim2 {
                    s.vel * (v_lim * (1.0 - 1e-12) / nv.sqrt())
                } else {
                    s.vel
                };
                (vel, vel.norm_squared(), s.acc.norm_squared().min(a_lim2))
            }
        };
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

    pub(super) fn into_trajectory(self, stretch_iterations: usize) -> Trajectory {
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
pub(super) fn speed_over_limit(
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
pub(super) enum Over {
    No,
    /// A point of the curve is over the limit: the curve's peak is at least this.
    Point(f64),
    /// The split budget ran out with this hull bound still over the limit.
    Bound(f64),
}

pub(super) fn bezier_over(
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
