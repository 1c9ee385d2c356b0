//! A chaotic schedule (issue 19 §3): the plan time the fleet reads as a function of a common
//! schedule clock.
//!
//! Every vehicle runs a schedule clock σ (seconds of the patrol, times the operator's speed
//! and the separation guard's pace) and reads its plan at `p = W(σ)`. `W`'s slope, the pace
//! `g(σ) = W'(σ)`, is what an intruder watching the patrol cannot foretell: it speeds the
//! fleet up, slows it to a dwell and turns it back along its paths (`g < 0`). Vehicles that
//! start together at σ = 0 read the same plan time at every instant, so their configuration
//! is always one that `check` verified on one clock, whatever `W` is — a pace that depended
//! on plan time instead (dp/dt = f(p)) could never reverse: it would rest at a root of f.
//!
//! `g` runs through knots `period` schedule seconds apart, joined by the quintic
//! smootherstep, so `g` is C² with zero slope at the knots and the setpoints' acceleration
//! stays continuous. `W` is its exact integral. Past the last knot the pace is 1 (a schedule
//! that ends on a knot of 1 joins it smoothly: [`crate::plan::schedule`]'s do).

/// The schedule: knot paces and their integral.
#[derive(Clone, Debug, PartialEq)]
pub struct Warp {
    period: f64,
    knots: Vec<f64>,
    /// `W(k·period)` for every knot k.
    cum: Vec<f64>,
}

/// The smootherstep 6s⁵ − 15s⁴ + 10s³, its derivative and its integral from 0: 0 → 1 with
/// zero first and second derivatives at both ends; ∫₀¹ = ½.
pub fn smootherstep(s: f64) -> (f64, f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let v = s * s * s * (s * (6.0 * s - 15.0) + 10.0);
    let d = 30.0 * s * s * (s - 1.0) * (s - 1.0);
    let i = s * s * s * s * (s * (s - 3.0) + 2.5);
    (v, d, i)
}

/// Largest slope of the smootherstep (at s = 1/2).
pub const SMOOTHERSTEP_MAX_SLOPE: f64 = 1.875;

/// Samples per knot interval where [`Warp::reach`] looks for the first crossing.
const REACH_SAMPLES: usize = 64;

impl Warp {
    /// The schedule through `knots` (paces) `period` schedule seconds apart; `None` unless
    /// the period is positive and there are two finite knots or more.
    pub fn new(period: f64, knots: Vec<f64>) -> Option<Self> {
        if !(period.is_finite() && period > 0.0)
            || knots.len() < 2
            || knots.iter().any(|k| !k.is_finite())
        {
            return None;
        }
        let mut cum = Vec::with_capacity(knots.len());
        let mut w = 0.0;
        cum.push(w);
        for pair in knots.windows(2) {
            w += period * 0.5 * (pair[0] + pair[1]);
            cum.push(w);
        }
        Some(Self { period, knots, cum })
    }

    /// One steady pace `pace` for `span` schedule seconds (the analysis's yardstick).
    pub fn steady(pace: f64, span: f64) -> Option<Self> {
        Self::new(span.max(1.0), vec![pace; 2])
    }

    /// Schedule seconds between knots.
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The knot paces.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// Where σ falls: knot interval k and the fraction s through it (`None` before 0, past
    /// the last knot, or not a number).
    fn locate(&self, sigma: f64) -> Option<(usize, f64)> {
        if !(sigma.is_finite() && sigma >= 0.0) {
            return None;
        }
        let x = sigma / self.period;
        let k = x.floor() as usize;
        (k + 1 < self.knots.len()).then_some((k, x - k as f64))
    }

    /// The pace g(σ) (plan seconds per schedule second) and its derivative d g / d σ.
    pub fn pace(&self, sigma: f64) -> (f64, f64) {
        let Some((k, s)) = self.locate(sigma) else {
            return (1.0, 0.0);
        };
        let (a, b) = (self.knots[k], self.knots[k + 1]);
        let (v, d, _) = smootherstep(s);
        (a + (b - a) * v, (b - a) * d / self.period)
    }

    /// The plan time W(σ) read at schedule time σ (σ itself before 0: no schedule there).
    pub fn plan_time(&self, sigma: f64) -> f64 {
        if !sigma.is_finite() || sigma < 0.0 {
            return sigma;
        }
        match self.locate(sigma) {
            Some((k, s)) => {
                let (a, b) = (self.knots[k], self.knots[k + 1]);
                let (_, _, i) = smootherstep(s);
                self.cum[k] + self.period * (a * s + (b - a) * i)
            }
            None => {
                let last = self.knots.len() - 1;
                self.cum[last] + (sigma - last as f64 * self.period)
            }
        }
    }

    /// The slowest pace (negative: the schedule turns the fleet back).
    pub fn min_pace(&self) -> f64 {
        self.knots.iter().copied().fold(1.0, f64::min)
    }

    /// The fastest pace (1 past the last knot).
    pub fn max_pace(&self) -> f64 {
        self.knots.iter().copied().fold(1.0, f64::max)
    }

    /// The largest |d g / d σ| anywhere (for the acceleration bound of `check`).
    pub fn max_slope(&self) -> f64 {
        let step = self
            .knots
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        step * SMOOTHERSTEP_MAX_SLOPE / self.period
    }

    /// The first schedule time at which plan time `p` is reached (0 for `p ≤ 0`). Past the
    /// last knot the pace is 1, so every plan time is reached.
    pub fn reach(&self, p: f64) -> f64 {
        if p <= 0.0 || !p.is_finite() {
            return 0.0;
        }
        let last = self.knots.len() - 1;
        for k in 0..last {
            let (a, b) = (self.knots[k], self.knots[k + 1]);
            // The interval's highest plan time: at an end, or where the pace falls through 0.
            let top = self.cum[k].max(self.cum[k + 1]).max(if a > 0.0 && b < 0.0 {
                self.plan_time(self.root_in(k))
            } else {
                f64::NEG_INFINITY
            });
            if top < p {
                continue;
            }
            let t0 = k as f64 * self.period;
            let step = self.period / REACH_SAMPLES as f64;
            let mut lo = t0;
            for i in 1..=REACH_SAMPLES {
                let hi = t0 + i as f64 * step;
                if self.plan_time(hi) >= p {
                    return self.bisect(lo, hi, p);
                }
                lo = hi;
            }
            // Only a peak between samples reached p: it is the first time.
            return self.root_in(k);
        }
        last as f64 * self.period + (p - self.cum[last])
    }

    /// Where the pace falls through 0 in knot interval `k` (its knots of opposite signs).
    fn root_in(&self, k: usize) -> f64 {
        let (a, b) = (self.knots[k], self.knots[k + 1]);
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            let (v, _, _) = smootherstep(mid);
            if (a + (b - a) * v > 0.0) == (a > 0.0) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (k as f64 + 0.5 * (lo + hi)) * self.period
    }

    /// The first σ in [lo, hi] with W(σ) ≥ p, given W(lo) < p ≤ W(hi) and W rising there.
    fn bisect(&self, mut lo: f64, mut hi: f64, p: f64) -> f64 {
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.plan_time(mid) >= p {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn warp() -> Warp {
        Warp::new(10.0, vec![1.0, 1.4, -0.5, 0.0, 0.9, 0.3, 1.0]).expect("a schedule")
    }

    #[test]
    fn the_pace_passes_through_the_knots_stays_between_them_and_is_1_beyond_them() {
        let w = warp();
        for (k, &g) in w.knots().iter().enumerate().take(6) {
            let (f, d) = w.pace(k as f64 * 10.0);
            assert!((f - g).abs() < 1e-12 && d.abs() < 1e-12, "knot {k}");
        }
        for i in 0..5000 {
            let (f, _) = w.pace(i as f64 * 0.01);
            assert!((-0.5..=1.4).contains(&f), "{f}");
        }
        assert_eq!(w.pace(61.0), (1.0, 0.0));
        assert_eq!(w.pace(-1.0), (1.0, 0.0));
        assert_eq!(w.pace(f64::NAN), (1.0, 0.0));
        assert_eq!((w.min_pace(), w.max_pace()), (-0.5, 1.4));
        assert!(Warp::new(0.0, vec![1.0, 1.0]).is_none());
        assert!(Warp::new(1.0, vec![1.0]).is_none());
        assert!(Warp::new(1.0, vec![1.0, f64::NAN]).is_none());
    }

    /// C¹ with the derivative given, and W is the integral of the pace: a fine Riemann sum of
    /// g agrees with W everywhere, and W's own difference quotient with g.
    #[test]
    fn the_plan_time_is_the_integral_of_a_smooth_pace() {
        let w = warp();
        let h = 1e-5;
        for p in [3.0, 10.0, 17.5, 20.0, 30.0, 49.0, 50.0, 60.0, 65.0] {
            let (f0, d0) = w.pace(p);
            let (fm, _) = w.pace(p - h);
            let (fp, _) = w.pace(p + h);
            assert!(((fp - fm) / (2.0 * h) - d0).abs() < 1e-6, "slope at {p}");
            let dw = (w.plan_time(p + h) - w.plan_time(p - h)) / (2.0 * h);
            assert!((dw - f0).abs() < 1e-6, "W' at {p}: {dw} against {f0}");
        }
        let (mut sum, dt) = (0.0, 1e-3);
        for i in 0..70_000 {
            let s = (i as f64 + 0.5) * dt;
            sum += w.pace(s).0 * dt;
            if (i + 1) % 5000 == 0 {
                let at = (i + 1) as f64 * dt;
                assert!((sum - w.plan_time(at)).abs() < 1e-6, "W({at})");
            }
        }
        let steepest = (0..60_000)
            .map(|i| w.pace(i as f64 * 0.001).1.abs())
            .fold(0.0, f64::max);
        assert!(steepest <= w.max_slope() + 1e-9 && steepest > 0.95 * w.max_slope());
    }

    /// The pace turns negative between knots 1 and 2: the plan time goes back, and `reach`
    /// finds the first time a plan time is met, also one met before the reversal.
    #[test]
    fn a_negative_pace_turns_the_plan_back_and_reach_finds_the_first_time() {
        let w = warp();
        let peak_at = w.root_in(1);
        let peak = w.plan_time(peak_at);
        assert!(w.plan_time(peak_at + 5.0) < peak - 0.5, "goes back");
        for p in [0.5, 7.0, peak - 0.1, peak + 0.2, 40.0, 80.0] {
            let s = w.reach(p);
            assert!((w.plan_time(s) - p).abs() < 1e-6, "reach {p}: W({s})");
            let before = (0..1000).map(|i| s * i as f64 / 1000.0);
            assert!(before.into_iter().all(|q| w.plan_time(q) < p + 1e-9), "{p}");
        }
        assert_eq!(w.reach(-1.0), 0.0);
        let steady = Warp::steady(0.5, 100.0).expect("steady");
        assert!((steady.plan_time(40.0) - 20.0).abs() < 1e-12);
        assert!((steady.reach(20.0) - 40.0).abs() < 1e-9);
    }
}
