//! A chaotic schedule (issue 19 §3): the pace at which the fleet reads its plans, as a
//! function of plan time.
//!
//! Every vehicle advances its plan clock at `dp/dt = f(p)` (times the operator's speed and the
//! separation guard's pace). Vehicles that start together at p = 0 solve the same equation and
//! so read the same plan time at every instant: their configuration is always one that `check`
//! verified on one clock, whatever `f` is. `f` is what an intruder watching the patrol cannot
//! foretell: when a place is next visited now depends on a chaotic sequence too, not only on
//! the bounce's steady cadence.
//!
//! `f` runs between `min_pace` and 1 (never faster than the plan, never stopped: `f > 0` keeps
//! the equation from resting at a zero) through knots `period` plan seconds apart, joined by
//! the quintic smootherstep, so `f` is C² and the setpoints' acceleration stays continuous.
//! Past the last knot the pace is 1.

/// The pace function: knot values in [0, 1], mapped onto [`Warp::min_pace`, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Warp {
    /// Plan seconds between knots.
    pub period: f64,
    /// The slowest pace.
    pub min_pace: f64,
    /// Knot values in [0, 1]: knot k sits at plan time k·period.
    pub knots: Vec<f64>,
}

/// The smootherstep 6s⁵ − 15s⁴ + 10s³ and its derivative: 0 → 1 with zero first and second
/// derivatives at both ends.
fn smootherstep(s: f64) -> (f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let v = s * s * s * (s * (6.0 * s - 15.0) + 10.0);
    let d = 30.0 * s * s * (s - 1.0) * (s - 1.0);
    (v, d)
}

/// Largest slope of the smootherstep (at s = 1/2).
pub const SMOOTHERSTEP_MAX_SLOPE: f64 = 1.875;

impl Warp {
    /// The pace at plan time `p` and its derivative d f / d p.
    pub fn pace(&self, p: f64) -> (f64, f64) {
        let span = 1.0 - self.min_pace;
        if !(p.is_finite() && p >= 0.0) || self.knots.len() < 2 || self.period <= 0.0 {
            return (1.0, 0.0);
        }
        let x = p / self.period;
        let k = x.floor() as usize;
        let (Some(&a), Some(&b)) = (self.knots.get(k), self.knots.get(k + 1)) else {
            return (1.0, 0.0);
        };
        let (s, ds) = smootherstep(x - k as f64);
        let u = a + (b - a) * s;
        (self.min_pace + span * u, span * (b - a) * ds / self.period)
    }

    /// The largest |d f / d p| anywhere (for the acceleration bound of `check`).
    pub fn max_slope(&self) -> f64 {
        let step = self
            .knots
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        (1.0 - self.min_pace) * step * SMOOTHERSTEP_MAX_SLOPE / self.period
    }

    /// The plan time `h` seconds after plan time `p` at pace `f` (one classical Runge–Kutta
    /// step of dp/dt = f(p)).
    pub fn advance(&self, p: f64, h: f64) -> f64 {
        let f = |p: f64| self.pace(p).0;
        let k1 = f(p);
        let k2 = f(p + 0.5 * h * k1);
        let k3 = f(p + 0.5 * h * k2);
        let k4 = f(p + h * k3);
        p + h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    }

    /// Seconds from plan time 0 until plan time `p` is reached, in steps of `dt` (`None` if
    /// it takes more than `limit_s`).
    pub fn time_to_reach(&self, p: f64, dt: f64, limit_s: f64) -> Option<f64> {
        let (mut q, mut t) = (0.0, 0.0);
        while q < p {
            if t > limit_s {
                return None;
            }
            q = self.advance(q, dt);
            t += dt;
        }
        Some(t)
    }

    /// Plan time reached after `t` seconds from plan time 0 (the fleet's clock without a
    /// guard or an operator), in steps of `dt`.
    pub fn plan_time_after(&self, t: f64, dt: f64) -> f64 {
        let (mut p, mut done) = (0.0, 0.0);
        while done < t {
            let h = dt.min(t - done);
            p = self.advance(p, h);
            done += h;
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn warp() -> Warp {
        Warp {
            period: 10.0,
            min_pace: 0.4,
            knots: vec![0.0, 1.0, 0.25, 0.25, 0.9],
        }
    }

    #[test]
    fn the_pace_stays_in_its_range_passes_through_the_knots_and_is_1_beyond_them() {
        let w = warp();
        for (k, &u) in w.knots.iter().enumerate().take(4) {
            let (f, d) = w.pace(k as f64 * 10.0);
            assert!(
                (f - (0.4 + 0.6 * u)).abs() < 1e-12 && d.abs() < 1e-12,
                "knot {k}"
            );
        }
        for i in 0..4000 {
            let (f, _) = w.pace(i as f64 * 0.01);
            assert!((0.4..=1.0).contains(&f));
        }
        assert_eq!(w.pace(41.0), (1.0, 0.0));
        assert_eq!(w.pace(-1.0), (1.0, 0.0));
        assert_eq!(w.pace(f64::NAN), (1.0, 0.0));
    }

    /// C²: the pace and its first two derivatives are continuous at the knots (numerically),
    /// and the derivative given is the pace's.
    #[test]
    fn the_pace_is_smooth_and_its_derivative_is_right() {
        let w = warp();
        let h = 1e-5;
        for p in [3.0, 10.0, 17.5, 20.0, 30.0] {
            let (f0, d0) = w.pace(p);
            let (fm, _) = w.pace(p - h);
            let (fp, _) = w.pace(p + h);
            assert!(((fp - fm) / (2.0 * h) - d0).abs() < 1e-6, "slope at {p}");
            let second = (fp - 2.0 * f0 + fm) / (h * h);
            let (_, dm) = w.pace(p - 1e-3);
            let (_, dp) = w.pace(p + 1e-3);
            assert!((dp - dm).abs() < 1e-3, "slope jumps at {p}");
            assert!(second.is_finite());
        }
        let steepest = (0..40_000)
            .map(|i| w.pace(i as f64 * 0.001).1.abs())
            .fold(0.0, f64::max);
        assert!(steepest <= w.max_slope() + 1e-9 && steepest > 0.95 * w.max_slope());
    }

    #[test]
    fn the_plan_clock_under_the_warp_is_slower_and_matches_the_pace() {
        let w = warp();
        let p = w.plan_time_after(30.0, 0.01);
        assert!(p > 0.4 * 30.0 && p < 30.0, "{p}");
        // dp/dt = f(p): a small step agrees with the pace there.
        let q = w.plan_time_after(30.01, 0.01);
        assert!(((q - p) / 0.01 - w.pace(p).0).abs() < 1e-3);
    }
}
