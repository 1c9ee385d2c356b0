//! The fleet's chaotic schedule (issue 19 §3, [`crate::timing::warp`]): its pace knots, read
//! from a second orbit of the mission's map.
//!
//! The orbit starts in a ±10⁻³ box around the map's usual initial state, at a point drawn
//! from the plan key (HMAC label "schedule") or, without a key, from `map.search_seed`, and
//! runs through the mission's transient first. Knot k is the orbit's first coordinate at
//! iterate k after a further [`BOUNDS_ITERATES`], scaled to [0, 1] by the range those took.
//! Every companion computes the same knots from the mission (and the key).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::chaos::{self, MapKind};
use crate::mission::{Mission, Schedule, DEFAULT_INITIAL};
use crate::timing::warp::Warp;

/// Iterates whose range of x scales the knots.
pub const BOUNDS_ITERATES: usize = 1000;
/// Plan time covered when nothing bounds the patrol (an endless one without max_duration):
/// past it the pace is the plan's own.
pub const OPEN_HORIZON_S: f64 = 86_400.0;

/// The schedule of mission `m` over `horizon_s` plan seconds; `None` for the bounce.
pub fn warp_of(m: &Mission, horizon_s: f64) -> Result<Option<Warp>, chaos::ChaosError> {
    let Schedule::Chaotic { min_pace, period } = m.timing.schedule else {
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
    let count = (horizon_s.max(0.0) / period).ceil() as usize + 2;
    let xs = orbit_x(
        &m.map.kind,
        start,
        m.map.transient,
        BOUNDS_ITERATES + count,
        m.map.bound,
    )?;
    let (bounds, rest) = xs.split_at(BOUNDS_ITERATES);
    let lo = bounds.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = bounds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = (hi - lo).max(1e-12);
    let knots = rest
        .iter()
        .map(|x| ((x - lo) / span).clamp(0.0, 1.0))
        .collect();
    Ok(Some(Warp {
        period,
        min_pace,
        knots,
    }))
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

    #[test]
    fn the_schedule_is_the_missions_own_and_the_keys_own() {
        let m = mission("");
        let w = warp_of(&m, 600.0).expect("orbit").expect("chaotic");
        assert_eq!(w.knots.len(), 32);
        assert_eq!((w.min_pace, w.period), (0.5, 20.0));
        assert!(w.knots.iter().all(|u| (0.0..=1.0).contains(u)));
        // Spread over its range, not stuck.
        let lo = w.knots.iter().copied().fold(1.0, f64::min);
        let hi = w.knots.iter().copied().fold(0.0, f64::max);
        assert!(hi - lo > 0.5, "{:?}", w.knots);
        assert_eq!(warp_of(&m, 600.0).expect("orbit"), Some(w.clone()));
        let key = crate::mission::key::PlanKey::from_secret("k");
        let keyed = m.clone().with_plan_key(None).expect("no key needed");
        let mut keyed = keyed;
        keyed.map.key = key;
        let wk = warp_of(&keyed, 600.0).expect("orbit").expect("chaotic");
        assert_ne!(wk.knots, w.knots);
        let bounce =
            Mission::from_toml_str(include_str!("../../config/tower.toml")).expect("tower");
        assert_eq!(warp_of(&bounce, 600.0).expect("orbit"), None);
    }
}
