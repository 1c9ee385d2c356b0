//! Position predictability (issue 19 §1): how far off the best observer without the mission
//! file is about where each vehicle will be `h` seconds after it stops watching, against
//! guessing. The intruder game scores *when* a point is free; this scores *where* a vehicle is.
//!
//! After watching steps `0..observed` (the last seen at index `e = observed − 1`), a prediction
//! for index `e + k` (horizon `k·dt`) by
//! - the **analogue** observer is its track of [`super::analogue_prediction`];
//! - **constant velocity** is `p[e] + k·(p[e] − p[e−1])`, the last step seen, held;
//! - **guessing** is the vehicle's mean watched position (no prediction at all: its error is
//!   the spread of the vehicle's positions about where it usually is).
//!
//! Each error is the distance to the true position, averaged over the vehicles (and, by the
//! caller, over the games). "Best" is the better of analogue and constant velocity at each
//! horizon; best / guess near 1 means the observer knows no more than where the patrol
//! usually is.

use nalgebra::Vector3;

use super::Tracks;

/// The horizons reported (s).
pub const HORIZONS_S: [f64; 4] = [1.0, 5.0, 10.0, 30.0];

/// The mean errors of each predictor at one horizon (m); NaN when no track reaches it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct HorizonError {
    /// Seconds after the end of the watch.
    pub horizon_s: f64,
    /// The analogue observer's prediction.
    pub analogue_m: f64,
    /// Constant velocity from the last two positions seen.
    pub velocity_m: f64,
    /// The vehicle's mean watched position.
    pub guess_m: f64,
}

impl HorizonError {
    /// The better observer's error.
    pub fn best_m(&self) -> f64 {
        self.analogue_m.min(self.velocity_m)
    }
}

/// The errors at [`HORIZONS_S`] of predictions made after watching `observed` steps of
/// `truth` (sampled every `dt`), the analogue observer's being `analogue`.
pub fn errors(truth: &Tracks, analogue: &Tracks, observed: usize, dt: f64) -> Vec<HorizonError> {
    let steps: Vec<usize> = HORIZONS_S
        .iter()
        .map(|h| (h / dt).round().max(1.0) as usize)
        .collect();
    let mut sums = vec![[0.0; 3]; HORIZONS_S.len()];
    let mut n = vec![0usize; HORIZONS_S.len()];
    // At least two positions seen (the velocity needs them).
    let e = observed.checked_sub(1).filter(|&e| e >= 1);
    for (v, a) in truth.iter().zip(analogue) {
        let Some(e) = e.filter(|&e| e < v.len()) else {
            continue;
        };
        let guess = v[..=e].iter().sum::<Vector3<f64>>() / (e + 1) as f64;
        let step = v[e] - v[e - 1];
        for (i, &k) in steps.iter().enumerate() {
            // The horizon within both tracks.
            let (Some(at), Some(pred)) = (v.get(e + k), a.get(e + k)) else {
                continue;
            };
            let velocity = v[e] + step * k as f64;
            sums[i][0] += (pred - at).norm();
            sums[i][1] += (velocity - at).norm();
            sums[i][2] += (guess - at).norm();
            n[i] += 1;
        }
    }
    HORIZONS_S
        .iter()
        .zip(sums.iter().zip(&n))
        .map(|(&h, (s, &n))| {
            let mean = |x: f64| if n > 0 { x / n as f64 } else { f64::NAN };
            HorizonError {
                horizon_s: h,
                analogue_m: mean(s[0]),
                velocity_m: mean(s[1]),
                guess_m: mean(s[2]),
            }
        })
        .collect()
}

/// The mean over games of [`errors`], horizon by horizon (games whose tracks did not reach
/// a horizon left out of it).
pub fn mean(games: &[Vec<HorizonError>]) -> Vec<HorizonError> {
    HORIZONS_S
        .iter()
        .enumerate()
        .map(|(i, &h)| {
            let at: Vec<&HorizonError> = games
                .iter()
                .filter_map(|g| g.get(i))
                .filter(|e| e.guess_m.is_finite())
                .collect();
            let avg = |f: fn(&HorizonError) -> f64| {
                if at.is_empty() {
                    f64::NAN
                } else {
                    at.iter().map(|e| f(e)).sum::<f64>() / at.len() as f64
                }
            };
            HorizonError {
                horizon_s: h,
                analogue_m: avg(|e| e.analogue_m),
                velocity_m: avg(|e| e.velocity_m),
                guess_m: avg(|e| e.guess_m),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::analogue_prediction;
    use super::*;

    const DT: f64 = 0.5;

    fn track(n: usize, f: impl Fn(f64) -> Vector3<f64>) -> Tracks {
        vec![(0..n).map(|i| f(i as f64 * DT)).collect()]
    }

    /// A vehicle flying a straight line at constant speed: constant velocity is exact, and
    /// guessing its mean position is off by how far it has got since (hand-computed).
    #[test]
    fn a_straight_line_is_foretold_by_constant_velocity() {
        let truth = track(200, |t| Vector3::new(2.0 * t, 0.0, 0.0));
        let observed = 100; // 50 s watched, positions 0..=99 m
        let e = errors(&truth, &truth, observed, DT);
        for h in &e {
            assert!(h.velocity_m < 1e-9, "{h:?}");
            // Mean watched x is 49.5 m; at horizon h the vehicle is at 99 + 2h m.
            let want = 99.0 + 2.0 * h.horizon_s - 49.5;
            assert!((h.guess_m - want).abs() < 1e-9, "{h:?} vs {want}");
        }
    }

    /// A vehicle circling with a 10 s period: the analogue observer finds the period and
    /// predicts it exactly; constant velocity flies off the circle.
    #[test]
    fn a_periodic_track_is_foretold_by_the_analogue_observer() {
        let w = std::f64::consts::TAU / 10.0;
        let truth = track(200, |t| {
            Vector3::new(5.0 * (w * t).cos(), 5.0 * (w * t).sin(), 0.0)
        });
        let observed = 80; // 40 s: four periods
        let pred = analogue_prediction(&truth, observed, 20);
        let e = errors(&truth, &pred, observed, DT);
        for h in &e {
            assert!(h.analogue_m < 1e-9, "{h:?}");
            assert_eq!(h.best_m(), h.analogue_m);
        }
        assert!(e[2].velocity_m > 5.0, "{:?}", e[2]); // 10 s straight on: far off the circle
    }

    /// A vehicle that never moves: nothing to predict, every error is 0; a horizon past the
    /// track's end has no value.
    #[test]
    fn a_still_vehicle_has_nothing_to_predict_and_short_tracks_say_so() {
        let truth = track(30, |_| Vector3::new(1.0, 2.0, 3.0));
        let e = errors(&truth, &truth, 10, DT);
        assert!(e[..2].iter().all(|h| h.guess_m == 0.0 && h.best_m() == 0.0));
        // 10 s and 30 s after step 9 are steps 29 and 69: 69 is past the 30 steps.
        assert!(e[3].guess_m.is_nan());
        let m = mean(&[e.clone(), e]);
        assert!(m[3].guess_m.is_nan() && m[0].guess_m == 0.0);
        // Nothing or one position watched (`--observe` under half a `--dt`): no prediction,
        // and no panic.
        for observed in [0, 1] {
            let e = errors(&truth, &truth, observed, DT);
            assert!(e.iter().all(|h| h.guess_m.is_nan()), "{observed}: {e:?}");
        }
    }
}
