//! The checks a candidate leg must pass: the geofence, and its closest approach to the rest of
//! the fleet's plans on one clock and with slipped clocks.

use super::*;
use crate::plan::separation::golden;
use crate::plan::SampleHint;

/// Samples per box of the slipped-clock check's broad phase.
const CHUNK: usize = 16;

impl CyclePlanner {
    /// The leg's waypoints and its path, sampled at the stream rate, inside the geofence.
    pub(super) fn in_fence(&self, leg: &Leg) -> Result<(), String> {
        let s = &self.m.safety;
        let traj = &leg.trajectory;
        let dt = 1.0 / self.m.stream.rate_hz;
        let end = traj.duration();
        let n = (end / dt).ceil() as usize;
        let points = traj
            .waypoints()
            .chain((0..=n).map(|i| traj.sample((i as f64 * dt).min(end)).pos));
        for p in points {
            let r = p.x.hypot(p.y);
            if r > s.max_radius {
                return Err(format!(
                    "reaches {r:.2} m from the axis, outside the geofence radius {} m",
                    s.max_radius
                ));
            }
            if p.z < s.min_alt || p.z > s.max_alt {
                return Err(format!(
                    "reaches z = {:.2} m, outside the geofence's {}..{} m",
                    p.z, s.min_alt, s.max_alt
                ));
            }
            if let Some((k, c)) = crate::keepout::violated(&self.m.keepouts, &p) {
                let z = &self.m.keepouts[k];
                return Err(format!(
                    "comes {:.2} m from keep-out {}, inside its {} m margin",
                    c + z.margin,
                    z.name,
                    z.margin
                ));
            }
        }
        Ok(())
    }

    /// The other vehicles whose plans a leg of vehicle `v` is checked against.
    fn others(&self, v: usize) -> impl Iterator<Item = (usize, &Plan)> {
        self.patrols
            .iter()
            .enumerate()
            .filter(move |(u, _)| *u != v)
            .filter_map(|(u, p)| Some((u, &p.as_ref()?.plan)))
    }

    /// Times of the check's samples over the whole leg, `t0 + i·dt`; on the plan's `last`
    /// cycle also while another vehicle's plan goes on, since a vehicle whose plan has ended
    /// waits at its last point, which the others pass (the last sample at the latest end).
    fn sample_times(&self, leg: &Leg, last: bool) -> impl Iterator<Item = f64> + Clone {
        let others_end = if last {
            self.patrols
                .iter()
                .flatten()
                .map(|p| p.plan.duration())
                .fold(0.0, f64::max)
        } else {
            0.0
        };
        let (t0, dt) = (leg.t0, self.dt);
        let dur = leg.trajectory.duration().max(others_end - t0);
        let n = (dur / dt).ceil() as usize;
        (0..=n).map(move |i| t0 + (i as f64 * dt).min(dur))
    }

    /// The samples of `times` at which another vehicle's plan is to be compared: all of them
    /// once its own last cycle is planned (then it waits at its last point), else those up to
    /// the end of its plan so far (its tail's rest point is where it would wait only if planning
    /// stopped, and then this vehicle flies its own tail to rest too; its next cycle is checked
    /// against this leg when it comes).
    fn compared(&self, times: &[f64], plan: &Plan, last: bool) -> usize {
        if last && plan.cycles() > self.done {
            times.len()
        } else {
            times.partition_point(|&t| t <= plan.duration())
        }
    }

    /// Closest approach on one clock of the leg (all of it, tail included) to every other
    /// vehicle's plan so far, refined between samples. Stops early once below `floor`.
    pub(super) fn closest(&self, v: usize, leg: &Leg, floor: f64, last: bool) -> Option<Approach> {
        let mut hint = 0usize;
        let mine: Vec<Vector3<f64>> = self
            .sample_times(leg, last)
            .map(|t| leg.trajectory.sample_hinted(t - leg.t0, &mut hint).pos)
            .collect();
        let times: Vec<f64> = self.sample_times(leg, last).collect();
        // Two vehicles close by at most this much between samples.
        let tol = 2.0 * self.speed_bound() * self.dt;
        let mut best: Option<Approach> = None;
        for (u, plan) in self.others(v) {
            let mut h = SampleHint::default();
            let n = self.compared(&times, plan, last);
            let d: Vec<f64> = times[..n]
                .iter()
                .zip(&mine)
                .map(|(&t, p)| (plan.position_hinted(t, &mut h) - p).norm())
                .collect();
            for (i, &di) in d.iter().enumerate() {
                // The distance changes by at most `tol` between samples, so only a local
                // minimum of the samples within `tol / 2` of the best so far can hide a
                // closer approach in its cells.
                let left = i.checked_sub(1).map_or(f64::INFINITY, |j| d[j]);
                let right = d.get(i + 1).copied().unwrap_or(f64::INFINITY);
                let bound = best.map_or(f64::INFINITY, |b| b.distance);
                if di > left || di > right || di - 0.5 * tol >= bound {
                    continue;
                }
                let lo = times[i.saturating_sub(1)];
                let hi = times[(i + 1).min(n - 1)];
                let f = |t: f64| (plan.kinematics(t).pos - leg_pos(leg, t)).norm();
                let (t, dist) = match golden(f, lo, hi) {
                    (t, d) if d < di => (t, d),
                    _ => (times[i], di),
                };
                if dist < bound {
                    best = Some(Approach {
                        distance: dist,
                        a: v,
                        b: u,
                        t,
                    });
                }
            }
            if best.is_some_and(|b| b.distance < floor) {
                return best;
            }
        }
        best
    }

    /// Closest approach of the leg to every other vehicle's plan with each clock up to
    /// ±`timing_slip` off (so the two up to 2·`timing_slip` apart, as
    /// [`crate::plan::slip_margin`] has it), on the samples (`None` without slip).
    pub(super) fn slip_check(&self, v: usize, leg: &Leg, last: bool) -> Option<Approach> {
        let slip = self.m.safety.timing_slip;
        if slip <= 0.0 {
            return None;
        }
        let d = (2.0 * slip / self.dt).ceil() as usize;
        let times: Vec<f64> = self.sample_times(leg, last).collect();
        let mut hint = 0usize;
        let mine: Vec<Vector3<f64>> = times
            .iter()
            .map(|t| leg.trajectory.sample_hinted(t - leg.t0, &mut hint).pos)
            .collect();
        let mut best: Option<Approach> = None;
        for (u, plan) in self.others(v) {
            let n = self.compared(&times, plan, last);
            let mine = &mine[..n];
            // The other's samples from d steps before the leg to d after it.
            let mut h = SampleHint::default();
            let theirs: Vec<Vector3<f64>> = (0..n + 2 * d)
                .map(|j| plan.position_hinted(leg.t0 + (j as f64 - d as f64) * self.dt, &mut h))
                .collect();
            for i0 in (0..mine.len()).step_by(CHUNK) {
                let i1 = (i0 + CHUNK).min(mine.len());
                let (j0, j1) = (i0, (i1 + 2 * d).min(theirs.len()));
                let gap = box_gap(&mine[i0..i1], &theirs[j0..j1]);
                if best.is_some_and(|b| gap >= b.distance) {
                    continue;
                }
                for (i, p) in mine.iter().enumerate().take(i1).skip(i0) {
                    // theirs[j] is at t0 + (j − d)·dt: within ±d steps of mine[i].
                    for q in &theirs[i..(i + 2 * d + 1).min(theirs.len())] {
                        let dist = (q - p).norm();
                        if best.is_none_or(|b| dist < b.distance) {
                            best = Some(Approach {
                                distance: dist,
                                a: v,
                                b: u,
                                t: times[i],
                            });
                        }
                    }
                }
            }
        }
        best
    }
}

/// Position of `leg` at plan time `t`.
fn leg_pos(leg: &Leg, t: f64) -> Vector3<f64> {
    leg.trajectory.sample(t - leg.t0).pos
}

/// Smallest distance between the bounding boxes of two point sets.
fn box_gap(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    let bbox = |p: &[Vector3<f64>]| {
        let first = p.first().copied().unwrap_or_else(Vector3::zeros);
        p.iter()
            .fold((first, first), |(lo, hi), q| (lo.inf(q), hi.sup(q)))
    };
    let ((alo, ahi), (blo, bhi)) = (bbox(a), bbox(b));
    (blo - ahi).sup(&(alo - bhi)).sup(&Vector3::zeros()).norm()
}
