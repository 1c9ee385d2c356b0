//! Observer (i) by the periodicity of visits: an intruder who watched only its own point,
//! not the vehicles' tracks. It noted when the point was seen (some vehicle within range) and
//! assumes that record repeats with the period that explains it best.
//!
//! With the watch `0..from` ending at `e = from − 1` and the window `W` = the larger of the
//! dwell and a quarter of the watch (as the analogue observer's), the period is the lag
//! `L ≥ W` whose past best matches the last `W` steps: the share of steps `e − w`, `w < k`,
//! where `seen(e − w) ≠ seen(e − w − L)`, over the `k = min(W, from − L)` steps both have (at
//! least [`MIN_OVERLAP`]; the smallest such lag on a tie). The prediction repeats the record:
//! `seen'(e + s) = seen(e + 1 − L + (s − 1) mod L)`. A watch too short for any lag predicts
//! that the point stays as it was at its end.

use nalgebra::Vector3;

use super::{Game, Score, Tracks, MIN_OVERLAP};

/// The visits observer's predicted `seen` at every step (the watch as it was).
pub fn predict(seen: &[bool], from: usize, window: usize) -> Vec<bool> {
    let from = from.min(seen.len());
    let mut out = seen.to_vec();
    let Some(e) = from.checked_sub(1) else {
        out.iter_mut().for_each(|s| *s = false);
        return out;
    };
    let window = window.max(1);
    let mut best: Option<(f64, usize)> = None;
    for lag in window..from {
        let k = window.min(from - lag);
        if k < MIN_OVERLAP.min(window) {
            break;
        }
        let miss = (0..k).filter(|&w| seen[e - w] != seen[e - w - lag]).count();
        let cost = miss as f64 / k as f64;
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, lag));
        }
    }
    match best {
        Some((_, lag)) => {
            for i in from..out.len() {
                out[i] = seen[e + 1 - lag + (i - e - 1) % lag];
            }
        }
        None => out[from..].iter_mut().for_each(|s| *s = seen[e]),
    }
    out
}

/// The visits observer's score of the patrol `truth` over `points`.
pub fn score(truth: &Tracks, points: &[Vector3<f64>], g: &Game) -> Score {
    super::score_by(truth, points, g, |_, seen, from, d| {
        predict(seen, from, d.max(from / 4))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seen for 4 steps of every 20 (the hand-solved schedule of the game's tests): watching
    /// 100 steps, matching the last 20, the period is found and the prediction is the
    /// schedule itself, so the intruder always wins.
    #[test]
    fn a_fixed_schedule_is_foretold_from_its_visits() {
        let seen: Vec<bool> = (0..400).map(|i| i % 20 < 4).collect();
        assert_eq!(predict(&seen, 100, 20), seen);
        let g = Game {
            dwell_s: 4.0,
            range_m: 1.0,
            observe_s: 50.0,
            dt: 0.5,
        };
        let x = Vector3::zeros();
        let far = Vector3::new(100.0, 0.0, 0.0);
        let track = vec![(0..400).map(|i| if i % 20 < 4 { x } else { far }).collect()];
        let s = score(&track, &[x], &g);
        assert_eq!(s.informed, 1.0);
        assert!(s.advantage() > 0.5, "{s:?}");
    }

    /// A watch too short for a lag keeps the point as it was at its end; nothing watched is
    /// unseen.
    #[test]
    fn a_short_watch_keeps_the_last_state() {
        let mut seen = vec![false; 100];
        seen[5..9].iter_mut().for_each(|s| *s = true);
        let p = predict(&seen, 8, 20);
        assert_eq!(p[..8], seen[..8]);
        assert!(
            p[8..].iter().all(|&s| s),
            "seen at the end of the watch: seen on"
        );
        assert!(predict(&seen, 0, 20).iter().all(|&s| !s));
    }

    /// Two rhythms: the lag that best matches the last window wins (a 30-step period with
    /// its 3-step visit, watched for 120 steps), not the first lag tried.
    #[test]
    fn the_best_matching_lag_is_the_period() {
        let seen: Vec<bool> = (0..300).map(|i| i % 30 < 3).collect();
        let p = predict(&seen, 120, 30);
        assert_eq!(p, seen);
    }
}
