//! What the vehicle machine flies: a [`Trajectory`] (the plan, mission ENU), and the short
//! synthetic pieces that join the vehicle to it without a jump (transits and blends).

use super::frames::wrap_pi;
use nalgebra::Vector3;
use std::fmt::Debug;
use std::sync::Arc;

/// One sample of a trajectory in mission ENU (metres, m/s, m/s², yaw in ENU radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajSample {
    /// Position.
    pub pos: Vector3<f64>,
    /// Velocity (feed-forward).
    pub vel: Vector3<f64>,
    /// Acceleration (feed-forward).
    pub acc: Vector3<f64>,
    /// Heading, ENU radians.
    pub yaw: f64,
}

impl TrajSample {
    /// At rest at `pos`, facing `yaw`.
    pub fn hold(pos: Vector3<f64>, yaw: f64) -> Self {
        Self {
            pos,
            vel: Vector3::zeros(),
            acc: Vector3::zeros(),
            yaw,
        }
    }
}

/// A patrol trajectory the machine can sample on its own clock.
///
/// Implemented by `plan::Plan`; tests implement it with simple curves. `t` runs from 0 to
/// `duration()`; samples outside are clamped by the implementation.
pub trait Trajectory: Send + Sync + Debug {
    /// Sample at trajectory time `t` (s).
    fn sample(&self, t: f64) -> TrajSample;
    /// Total duration (s).
    fn duration(&self) -> f64;
}

/// Shared handle on a trajectory.
pub type SharedTrajectory = Arc<dyn Trajectory>;

/// Quintic smoothstep s(τ) with its first and second derivatives in τ; zero velocity and
/// acceleration at both ends, peak ds/dτ = 1.875, peak |d²s/dτ²| ≈ 5.77.
pub fn smoothstep5(tau: f64) -> (f64, f64, f64) {
    let x = tau.clamp(0.0, 1.0);
    let s = x * x * x * (10.0 + x * (-15.0 + 6.0 * x));
    let ds = 30.0 * x * x * (1.0 - x) * (1.0 - x);
    let dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x);
    (s, ds, dds)
}

/// Interpolates yaw along the shorter arc.
pub fn lerp_yaw(a: f64, b: f64, w: f64) -> f64 {
    wrap_pi(a + wrap_pi(b - a) * w)
}

/// Mixes two moving samples with weight `w(τ)` over a blend of `dur` seconds, keeping the
/// derivatives consistent (product rule), so the feed-forward matches the blended path.
pub fn mix(from: &TrajSample, to: &TrajSample, tau: f64, dur: f64) -> TrajSample {
    let (w, dw, ddw) = smoothstep5(tau);
    let (dw, ddw) = if dur > 0.0 {
        (dw / dur, ddw / (dur * dur))
    } else {
        (0.0, 0.0)
    };
    let dp = to.pos - from.pos;
    let dv = to.vel - from.vel;
    TrajSample {
        pos: from.pos + dp * w,
        vel: from.vel * (1.0 - w) + to.vel * w + dp * dw,
        acc: from.acc * (1.0 - w) + to.acc * w + dv * (2.0 * dw) + dp * ddw,
        yaw: lerp_yaw(from.yaw, to.yaw, w),
    }
}

/// A rest-to-rest straight flight between two points with a quintic profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transit {
    /// Start (mission ENU).
    pub from: Vector3<f64>,
    /// Heading at the start.
    pub from_yaw: f64,
    /// End (mission ENU).
    pub to: Vector3<f64>,
    /// Heading at the end.
    pub to_yaw: f64,
    /// Duration, seconds of vehicle time.
    pub dur: f64,
}

impl Transit {
    /// A transit whose peak speed is `cruise` and peak acceleration at most `max_acc`,
    /// lasting at least `min_dur`.
    pub fn new(from: TrajSample, to: TrajSample, cruise: f64, max_acc: f64, min_dur: f64) -> Self {
        let d = (to.pos - from.pos).norm();
        let by_speed = 1.875 * d / cruise.max(0.1);
        let by_acc = (5.78 * d / max_acc.max(0.1)).sqrt();
        Self {
            from: from.pos,
            from_yaw: from.yaw,
            to: to.pos,
            to_yaw: to.yaw,
            dur: by_speed.max(by_acc).max(min_dur),
        }
    }

    /// Sample `elapsed` seconds after the start (clamped to the ends).
    pub fn sample(&self, elapsed: f64) -> TrajSample {
        let a = TrajSample::hold(self.from, self.from_yaw);
        let b = TrajSample::hold(self.to, self.to_yaw);
        mix(&a, &b, elapsed / self.dur, self.dur)
    }
}

/// What a trajectory time away from the expected one costs when matching a position to the
/// plan (m per trajectory s): a local minimum of the distance `Δt` from `t0` is taken only
/// if it is more than `TIME_COST_M_PER_S · Δt` nearer. A helix passes close to itself a loop later; matched by
/// distance alone, a vehicle that held through a lost link (tower mission, 50 % loss) was
/// rejoined 24 and 37 s ahead, skipping the plan between and leaving the shared plan clock
/// its separation was checked on. A vehicle flown elsewhere (a pilot's takeover) is still
/// matched where it is: 12 s of plan away costs 6 m.
pub const TIME_COST_M_PER_S: f64 = 0.5;

/// Trajectory time in `[t0 - window, t0 + window]` whose sample is nearest to `p`: of the
/// local minima of the distance (one per loop of a helix), the one nearest once `time_cost`
/// (m per s, [`TIME_COST_M_PER_S`] where `t0` is the expected time, 0 where it is only a
/// guess) is charged per second away from `t0`, then refined on the distance alone (coarse
/// scan, golden-section refinement). Ties favour times closer to `t0`.
pub fn nearest_time(
    traj: &dyn Trajectory,
    p: &Vector3<f64>,
    t0: f64,
    window: f64,
    time_cost: f64,
) -> f64 {
    let dur = traj.duration().max(0.0);
    let lo = (t0 - window).clamp(0.0, dur);
    let hi = (t0 + window).clamp(0.0, dur);
    let dist = |t: f64| (traj.sample(t).pos - p).norm();
    let step = 0.25;
    let n = (((hi - lo) / step).ceil() as usize).max(1);
    let scan: Vec<(f64, f64)> = (0..=n)
        .map(|i| {
            let t = (lo + i as f64 * step).min(hi);
            (t, dist(t))
        })
        .collect();
    let cost = |(t, d): (f64, f64)| d + time_cost * (t - t0).abs();
    let mut best: Option<(f64, f64)> = None;
    for (i, &(t, d)) in scan.iter().enumerate() {
        let before = i.checked_sub(1).map_or(f64::INFINITY, |k| scan[k].1);
        let after = scan.get(i + 1).map_or(f64::INFINITY, |s| s.1);
        if d > before || d > after {
            continue;
        }
        let better = best.is_none_or(|b| {
            let (c, cb) = (cost((t, d)), cost(b));
            c < cb - 1e-9 || ((c - cb).abs() <= 1e-9 && (t - t0).abs() < (b.0 - t0).abs())
        });
        if better {
            best = Some((t, d));
        }
    }
    let t_start = t0.clamp(lo, hi);
    let best = best.unwrap_or((t_start, dist(t_start)));
    let (best_t, best_d) = best;
    // Golden-section search within one step either side.
    let (mut a, mut b) = ((best_t - step).max(lo), (best_t + step).min(hi));
    let g = 0.618_033_988_75;
    for _ in 0..30 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if dist(c) < dist(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let refined = 0.5 * (a + b);
    if dist(refined) < best_d {
        refined
    } else {
        best_t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Line;
    impl Trajectory for Line {
        fn sample(&self, t: f64) -> TrajSample {
            let t = t.clamp(0.0, 100.0);
            TrajSample {
                pos: Vector3::new(t, 0.0, 10.0),
                vel: Vector3::new(1.0, 0.0, 0.0),
                acc: Vector3::zeros(),
                yaw: 0.0,
            }
        }
        fn duration(&self) -> f64 {
            100.0
        }
    }

    /// A helix of radius 5 m, one loop every 20 s, climbing 0.5 m a loop.
    #[derive(Debug)]
    struct Helix;
    impl Trajectory for Helix {
        fn sample(&self, t: f64) -> TrajSample {
            let w = std::f64::consts::TAU / 20.0;
            TrajSample {
                pos: Vector3::new(5.0 * (w * t).cos(), 5.0 * (w * t).sin(), 0.025 * t),
                vel: Vector3::new(-5.0 * w * (w * t).sin(), 5.0 * w * (w * t).cos(), 0.025),
                acc: Vector3::zeros(),
                yaw: 0.0,
            }
        }
        fn duration(&self) -> f64 {
            200.0
        }
    }

    #[test]
    fn nearest_time_stays_on_the_loop_it_was_on() {
        // 0.4 m above the point of t = 5 s: the next loop (t = 25 s, 0.1 m away) is nearer.
        let p = Helix.sample(5.0).pos + Vector3::new(0.0, 0.0, 0.4);
        let t = nearest_time(&Helix, &p, 5.5, 60.0, TIME_COST_M_PER_S);
        assert!((t - 5.0).abs() < 0.3, "t = {t}");
        // Flown 8 s along the plan (a takeover): matched there, not where the clock was.
        let t = nearest_time(
            &Helix,
            &Helix.sample(13.5).pos,
            5.5,
            60.0,
            TIME_COST_M_PER_S,
        );
        assert!((t - 13.5).abs() < 0.3, "t = {t}");
        // Without the cost (a neighbour, whose clock is unknown): the nearest, a loop on.
        let t = nearest_time(&Helix, &p, 5.5, 60.0, 0.0);
        assert!((t - 25.0).abs() < 0.3, "t = {t}");
    }

    #[test]
    fn nearest_time_finds_the_foot_of_the_perpendicular() {
        let t = nearest_time(&Line, &Vector3::new(42.3, 5.0, 10.0), 40.0, 30.0, 0.0);
        assert!((t - 42.3).abs() < 1e-3, "t {t}");
    }

    #[test]
    fn transit_respects_cruise_and_ends_at_rest() {
        let a = TrajSample::hold(Vector3::zeros(), 0.0);
        let b = TrajSample::hold(Vector3::new(30.0, 40.0, 0.0), 3.0);
        let tr = Transit::new(a, b, 5.0, 3.0, 1.0);
        let mut vmax: f64 = 0.0;
        let steps = 1000;
        for i in 0..=steps {
            let s = tr.sample(tr.dur * i as f64 / steps as f64);
            vmax = vmax.max(s.vel.norm());
        }
        assert!(vmax <= 5.0 + 1e-9 && vmax > 4.9, "vmax {vmax}");
        let end = tr.sample(tr.dur);
        assert!((end.pos - b.pos).norm() < 1e-9 && end.vel.norm() < 1e-9);
        assert!((end.yaw - 3.0).abs() < 1e-9);
    }

    #[test]
    fn mix_velocity_is_the_derivative_of_position() {
        let a = TrajSample {
            pos: Vector3::new(0.0, 0.0, 0.0),
            vel: Vector3::new(1.0, 0.0, 0.0),
            acc: Vector3::zeros(),
            yaw: 0.0,
        };
        let b = TrajSample {
            pos: Vector3::new(0.0, 4.0, 0.0),
            vel: Vector3::new(1.0, 0.0, 0.0),
            acc: Vector3::zeros(),
            yaw: 1.0,
        };
        // Both move at 1 m/s in x; numerically differentiate the blended path.
        let dur = 3.0;
        let at = |t: f64| {
            let mut fa = a;
            fa.pos += a.vel * t;
            let mut fb = b;
            fb.pos += b.vel * t;
            mix(&fa, &fb, t / dur, dur)
        };
        let h = 1e-5;
        let num = (at(1.2 + h).pos - at(1.2 - h).pos) / (2.0 * h);
        assert!((num - at(1.2).vel).norm() < 1e-6);
    }
}
