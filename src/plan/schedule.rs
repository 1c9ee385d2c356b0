//! The fleet's chaotic schedule (issue 19 §3, [`crate::timing::warp`]): its pace knots, read
//! from a second orbit of the mission's map.
//!
//! The orbit starts in a ±10⁻³ box around the map's usual initial state, at a point drawn
//! from the plan key (HMAC label "schedule") or, without a key, from `map.search_seed`, and
//! runs through the mission's transient first. Knot k is the rank of the orbit's first
//! coordinate at iterate k after a further [`BOUNDS_ITERATES`] among those, in [0, 1].
//! Every companion computes the same knots from the mission (and the key).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::chaos::{self, MapKind};
use crate::mission::{Mission, Schedule, DEFAULT_INITIAL};
use crate::plan::Plan;
use crate::timing::warp::Warp;

/// Iterates whose range of x scales the knots.
pub const BOUNDS_ITERATES: usize = 1000;
/// Plan time covered when nothing bounds the patrol (an endless one without max_duration):
/// past it the pace is the plan's own.
pub const OPEN_HORIZON_S: f64 = 86_400.0;

/// The schedule of mission `m` with plans `plans` until its plan time reaches `horizon_s`;
/// `None` for the bounce.
///
/// Knot 0 is the plan's own pace (the patrol starts as planned); knot k ≥ 1 is the orbit's
/// k-th value mapped onto [`min_pace`, `max_pace`], then:
/// - a reversal is kept only while the plan time at its knot leaves a period of turning back
///   at `min_pace` above 0 (else its mirror, forward, is taken): the fleet never backs out of
///   the plan's start;
/// - a knot that would take a plan past max_speed or max_accel over its interval
///   ([`Rules::flyable`]) is drawn towards the previous knot, at worst to it (at most 1):
///   speed-ups and reversals happen where the plans leave room for them.
///
/// Past the knots the pace is 1. Every companion computes the same knots from the mission,
/// its plans and the key.
pub fn warp_of(
    m: &Mission,
    plans: &[Plan],
    horizon_s: f64,
) -> Result<Option<Warp>, chaos::ChaosError> {
    let Schedule::Chaotic {
        min_pace,
        max_pace,
        period,
    } = m.timing.schedule
    else {
        return Ok(None);
    };
    let mut rng = match &m.map.key {
        Some(key) => ChaCha8Rng::from_seed(key.schedule_seed(&m.name)),
        None => ChaCha8Rng::seed_from_u64(m.map.search_seed ^ 0x5c4e_d01e),
    };
    let start = [
        DEFAULT_INITIAL[0] + rng.gen_range(-1e-3..1e-3),
        DEFAULT_INITIAL[1] + rng.gen_range(-1e-3..1e-3),
    ];
    let horizon = horizon_s.max(0.0);
    let mean = (0.5 * (min_pace + max_pace)).max(0.1);
    let mut count = (horizon / (period * mean)).ceil() as usize + 8;
    let rules = Rules::new(period, min_pace, plans, m.timing.limits);
    loop {
        let xs = orbit_x(
            &m.map.kind,
            start,
            m.map.transient,
            BOUNDS_ITERATES + count,
            m.map.bound,
        )?;
        let (bounds, rest) = xs.split_at(BOUNDS_ITERATES);
        // Each value's rank among the first iterates: spread evenly over [0, 1], where the
        // attractor's own density would gather the paces near the middle of their range.
        let mut sorted = bounds.to_vec();
        sorted.sort_by(f64::total_cmp);
        let paces = rest.iter().map(|x| {
            let u = sorted.partition_point(|b| b < x) as f64 / sorted.len() as f64;
            min_pace + (max_pace - min_pace) * u
        });
        let (knots, reached) = knots_from(paces, &rules, horizon);
        if reached || count > MAX_KNOTS {
            return Ok(Warp::new(period, knots));
        }
        count *= 2;
    }
}

/// Knots beyond which a schedule is not extended (a patrol past them runs at its own pace).
const MAX_KNOTS: usize = 1 << 20;

/// Schedule seconds between the samples at which [`Rules::flyable`] checks an interval.
const CHECK_STEP_S: f64 = 0.1;

/// How far over max_speed and max_accel the plans' own timing may round (`check`'s bound).
pub const LIMIT_ROUNDING: f64 = 1.02;

/// What [`knots_from`] keeps a knot within.
struct Rules<'a> {
    period: f64,
    /// Plan time a knot must leave above 0 to turn back.
    reserve: f64,
    plans: &'a [Plan],
    /// The plans' largest speed and acceleration, for plan times past them (cycles not
    /// planned yet).
    top: (f64, f64),
    limits: crate::timing::Limits,
}

impl<'a> Rules<'a> {
    fn new(period: f64, min_pace: f64, plans: &'a [Plan], limits: crate::timing::Limits) -> Self {
        let mut top = (0.0_f64, 0.0_f64);
        for p in plans {
            for k in 0..=(p.duration() / 0.05).ceil() as usize {
                let s = p.kinematics(k as f64 * 0.05);
                top = (top.0.max(s.vel.norm()), top.1.max(s.acc.norm()));
            }
        }
        Self {
            period,
            reserve: period * (-min_pace).max(0.0),
            plans,
            top,
            limits,
        }
    }

    /// Whether the interval from knot `a` to knot `b`, starting at plan time `w`, keeps
    /// every plan within max_speed and max_accel: its velocity read at the schedule is v·g,
    /// its acceleration a·g² + v·g', checked every [`CHECK_STEP_S`]; past the plans, with
    /// their largest speed and acceleration.
    fn flyable(&self, w: f64, a: f64, b: f64) -> bool {
        let t = self.period;
        let n = (t / CHECK_STEP_S).ceil() as usize;
        // `check`'s own bounds: the plans' limits up to their spline's rounding.
        let (vmax, amax) = (
            self.limits.max_speed * LIMIT_ROUNDING,
            self.limits.max_accel * LIMIT_ROUNDING,
        );
        (0..=n).all(|j| {
            let s = j as f64 / n as f64;
            let (v, d, i) = crate::timing::warp::smootherstep(s);
            let g = a + (b - a) * v;
            let dg = (b - a) * d / t;
            let p = w + t * (a * s + (b - a) * i);
            let beyond = self.plans.iter().all(|pl| p > pl.duration());
            if beyond {
                let (sv, sa) = self.top;
                return sv * g.abs() <= vmax && sa * g * g + sv * dg.abs() <= amax;
            }
            self.plans.iter().filter(|pl| p <= pl.duration()).all(|pl| {
                let k = pl.kinematics(p);
                k.vel.norm() * g.abs() <= vmax && (k.acc * (g * g) + k.vel * dg).norm() <= amax
            })
        })
    }
}

/// The knots from the orbit's paces (the rules of [`warp_of`]) until the plan time at a knot
/// passes `horizon`; whether it did.
fn knots_from(paces: impl Iterator<Item = f64>, r: &Rules, horizon: f64) -> (Vec<f64>, bool) {
    let mut knots = vec![1.0];
    let mut w = 0.0;
    for g in paces {
        if w >= horizon {
            // The last knot is the plan's own pace, as past it.
            let prev = knots[knots.len() - 1];
            if prev != 1.0 {
                knots.push(1.0);
            }
            return (knots, true);
        }
        let prev = knots[knots.len() - 1];
        let g = if g < 0.0 && w + r.period * 0.5 * (prev + g) < r.reserve {
            -g
        } else {
            g
        };
        // A speed-up is kept only with a way back down to the plan's pace in the interval
        // after it, so the next knot always has a flyable choice (at worst that way down).
        let g = [1.0, 0.75, 0.5, 0.25, 0.0]
            .into_iter()
            .map(|f| prev + (g - prev) * f)
            .chain([prev.min(1.0)])
            .find(|&c| {
                r.flyable(w, prev, c)
                    && (c <= 1.0 || r.flyable(w + r.period * 0.5 * (prev + c), c, 1.0))
            })
            .unwrap_or(prev.min(1.0));
        w += r.period * 0.5 * (prev + g);
        knots.push(g);
    }
    (knots, w >= horizon)
}

/// The first coordinate of `n` iterates of `map` from `start`, after `transient` of them.
fn orbit_x(
    map: &MapKind,
    start: chaos::State,
    transient: u64,
    n: usize,
    bound: f64,
) -> Result<Vec<f64>, chaos::ChaosError> {
    let states = match map {
        MapKind::Ndmh(p) => chaos::orbit(p, start, transient, n, bound),
        MapKind::Henon(p) => chaos::orbit(p, start, transient, n, bound),
        MapKind::Lozi(p) => chaos::orbit(p, start, transient, n, bound),
    }?;
    Ok(states.into_iter().map(|s| s[0]).collect())
}

/// The plan time a warped schedule must cover for `m` with plans of `plan_s` seconds.
pub fn horizon(m: &Mission, plan_s: f64) -> f64 {
    match m.map.cycles {
        crate::mission::Cycles::Endless => m.map.max_duration.unwrap_or(OPEN_HORIZON_S),
        _ => plan_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mission(extra: &str) -> Mission {
        let src = include_str!("../../config/tower.toml").replace(
            "[timing]",
            &format!("[timing]\nschedule = \"chaotic\"\n{extra}"),
        );
        Mission::from_toml_str(&src).expect("tower, chaotic")
    }

    fn plans(m: &Mission) -> Vec<Plan> {
        crate::plan::plan_mission(m).expect("the tower")
    }

    #[test]
    fn the_schedule_is_the_missions_own_and_the_keys_own() {
        let m = mission("");
        let ps = plans(&m);
        let w = warp_of(&m, &ps, 600.0).expect("orbit").expect("chaotic");
        assert_eq!(w.period(), 10.0);
        assert_eq!(w.knots()[0], 1.0);
        assert!(w.plan_time(w.period() * (w.knots().len() - 1) as f64) >= 600.0);
        // Spread over its range, not stuck.
        let lo = w.knots().iter().copied().fold(1.0, f64::min);
        let hi = w.knots().iter().copied().fold(-1.0, f64::max);
        assert!(hi - lo > 0.5, "{:?}", w.knots());
        assert_eq!(warp_of(&m, &ps, 600.0).expect("orbit"), Some(w.clone()));
        let key = crate::mission::key::PlanKey::from_secret("k");
        let mut keyed = m.clone().with_plan_key(None).expect("no key needed");
        keyed.map.key = key;
        let wk = warp_of(&keyed, &ps, 600.0)
            .expect("orbit")
            .expect("chaotic");
        assert_ne!(wk.knots(), w.knots());
        let bounce =
            Mission::from_toml_str(include_str!("../../config/tower.toml")).expect("tower");
        assert_eq!(warp_of(&bounce, &ps, 600.0).expect("orbit"), None);
    }

    /// The default schedule turns back, speeds up where the plans allow, never backs out of
    /// the plan's start, and keeps max_speed and max_accel (what `check` verifies).
    #[test]
    fn the_schedule_turns_back_speeds_up_and_stays_flyable() {
        let m = mission("");
        let ps = plans(&m);
        let horizon = ps.iter().map(Plan::duration).fold(0.0, f64::max);
        let w = warp_of(&m, &ps, horizon).expect("orbit").expect("chaotic");
        assert_eq!(w.knots()[w.knots().len() - 1], 1.0);
        let (lo, hi) = (w.min_pace(), w.max_pace());
        // The tower's plans brake at every station at max_accel: no room to speed up there.
        assert!(lo < -0.1, "paces {lo:.2}..{hi:.2}: {:?}", w.knots());
        assert!(lo >= -0.3 - 1e-12 && hi <= 1.5 + 1e-12);
        let end = w.period() * (w.knots().len() - 1) as f64;
        let steps = (end / 0.1) as usize;
        let mut back = 0;
        for k in 0..steps {
            let sigma = k as f64 * 0.1;
            assert!(w.plan_time(sigma) >= -1e-9, "backed out at σ = {sigma}");
            back += usize::from(w.pace(sigma).0 < 0.0);
        }
        assert!(back > steps / 50, "{back} of {steps} samples turn back");
        let limits = m.timing.limits;
        for p in &ps {
            for k in 0..(w.reach(p.duration()) / 0.1) as usize {
                let sigma = k as f64 * 0.1;
                let s = p.kinematics(w.plan_time(sigma));
                let (g, dg) = w.pace(sigma);
                assert!(s.vel.norm() * g.abs() <= limits.max_speed * 1.02);
                assert!((s.acc * (g * g) + s.vel * dg).norm() <= limits.max_accel * 1.02);
            }
        }
        // A narrower range is honoured too: no reversal at a positive minimum.
        let slow = mission("schedule_min_pace = 0.5\nschedule_max_pace = 1.0");
        let ws = warp_of(&slow, &ps, 600.0).expect("orbit").expect("chaotic");
        assert!(ws.min_pace() >= 0.5 && ws.max_pace() <= 1.0);
    }
}
