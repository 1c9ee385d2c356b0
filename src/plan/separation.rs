//! The fleet's separation before flight: the closest approach of the plans on one clock
//! ([`separation`]) and the slip margin ([`slip_margin`]), the closest approach when the
//! vehicles' plan clocks drift apart by up to ±Δt each.
//!
//! Both are one computation. The slip margin of vehicles `a` and `b` is
//! `min |p_a(u) − p_b(w)|` over all plan times `u`, `w` with `|u − w| ≤ 2Δt` (each plan clamped
//! to its start and end: a vehicle waits at its first point and holds its last). Any lateness
//! of each vehicle within ±Δt, constant or varying in flight, puts the two at some such pair of
//! plan times, and every such pair is reached by constant lateness; so this is exactly the
//! worst case. With Δt = 0 it is the closest approach on one clock.
//!
//! The times are sampled on a grid of step h (2Δt a whole number of steps). The broad phase
//! cuts the mission into windows of the two samples' midpoint; per window each vehicle has the
//! bounding box of its samples there (±Δt around the window), and a sort-and-sweep along the
//! axis the fleet spreads most over finds the pairs of boxes closer than the best distance so
//! far. The narrow phase walks the pair's offset diagonals `j − i`, skipping samples that cannot
//! beat the best (the distance shrinks by at most the two speed bounds × h per step). Every grid
//! point within `v_max·h` of the best (how far the continuous minimum can lie below its nearest
//! sample) is then refined by golden sections in continuous time.

use nalgebra::Vector3;
use serde::Serialize;

use super::{Plan, SampleHint};

/// The closest approach of two vehicles over the whole mission.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SeparationReport {
    /// Metres.
    pub min_distance: f64,
    /// Seconds from the common start.
    pub t: f64,
    /// Indices into the `plans` slice, `a < b`.
    pub a: usize,
    pub b: usize,
}

/// The slip margin of a fleet: its closest approach when every plan clock may run up to
/// ±`slip` from the common one (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SlipReport {
    /// Metres.
    pub min_distance: f64,
    /// Δt, seconds.
    pub slip: f64,
    /// Indices into the `plans` slice, `a < b`.
    pub a: usize,
    pub b: usize,
    /// Plan times of `a` and `b` at the closest approach, s (`|t_a − t_b| ≤ 2·slip`).
    pub t_a: f64,
    pub t_b: f64,
}

/// Minimum pairwise distance between the plans over `[0, longest duration]` (a plan that has
/// ended holds its last position), sampled every `dt` and refined. `None` with fewer than two
/// plans.
pub fn separation(plans: &[Plan], dt: f64) -> Option<SeparationReport> {
    let r = slip_margin(plans, dt, 0.0)?;
    Some(SeparationReport {
        min_distance: r.min_distance,
        t: r.t_a,
        a: r.a,
        b: r.b,
    })
}

/// The slip margin for clocks slipping up to ±`slip` s (0 for the closest approach on one
/// clock), sampled about every `dt` s and refined. `None` with fewer than two plans.
pub fn slip_margin(plans: &[Plan], dt: f64, slip: f64) -> Option<SlipReport> {
    margin_all(plans, &Grid::new(plans, dt, slip), Broad::Sweep)
}

/// How the pairs to examine are chosen: the sort-and-sweep, or every pair (for tests).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Broad {
    Sweep,
    #[cfg_attr(not(test), allow(dead_code))]
    AllPairs,
}

/// Shortest window, in steps: shorter ones cost more in sorting than they save in pairs.
const MIN_WINDOW: usize = 32;
/// Grid points kept, and refined, at most (lowest first). A stretch where two vehicles keep
/// the same distance (both holding their last points, or following each other) puts every one
/// of its grid points within the tolerance of the minimum; any of them refines to it.
const MAX_KEPT: usize = 4096;
const MAX_REFINED: usize = 64;
/// Slack on the plans' speed bounds (the timing accepts pieces within 1e-9 of its limits).
const SLACK: f64 = 1.25;

/// Sampling step of the separation check: fine enough that vehicles move a fraction of the
/// separation between samples (the check refines around near-misses anyway).
pub fn separation_dt(m: &crate::mission::Mission) -> f64 {
    let v = m.timing.limits.max_speed.max(0.1);
    (m.safety.min_separation.max(0.5) / (4.0 * v)).clamp(0.02, 0.5)
}

/// Room kept above `min_separation` on one clock for the vehicles' tracking error in flight
/// (measured 0.23-0.30 m RMS, up to 0.9 m at worst on the tower patrol, both flavours): a plan
/// whose margins are bought by giving this up would lose them flown.
pub const FLOWN_ALLOWANCE_M: f64 = 0.5;

/// The time grid of a computation.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Grid {
    h: f64,
    /// Last sample index: `n·h ≥` the longest plan.
    n: usize,
    /// Largest offset between the samples of two vehicles, in steps: `d·h = 2Δt`.
    d: usize,
    /// Window length (of the samples' midpoint), steps.
    wn: usize,
    t_end: f64,
    /// 2Δt, s.
    band: f64,
    slip: f64,
    /// Distance the grid can overestimate the minimum by: `SLACK·v_max·h`.
    tol: f64,
}

impl Grid {
    pub(crate) fn new(plans: &[Plan], dt: f64, slip: f64) -> Grid {
        let t_end = plans.iter().map(Plan::duration).fold(0.0, f64::max);
        Grid::with_end(plans, dt, slip, t_end)
    }

    /// A grid up to `t_end` (for plans that may be replaced by longer ones).
    pub(crate) fn with_end(plans: &[Plan], dt: f64, slip: f64, t_end: f64) -> Grid {
        let h0 = if dt.is_finite() && dt > 0.0 { dt } else { 0.1 };
        let slip = if slip.is_finite() && slip > 0.0 {
            slip
        } else {
            0.0
        };
        let d = (2.0 * slip / h0).ceil() as usize;
        let h = if d > 0 { 2.0 * slip / d as f64 } else { h0 };
        let v_max = plans.iter().map(Plan::speed_bound).fold(0.0, f64::max);
        Grid {
            h,
            n: (t_end / h).ceil() as usize,
            d,
            wn: (2 * d).max(MIN_WINDOW),
            t_end,
            band: 2.0 * slip,
            slip,
            tol: SLACK * v_max * h,
        }
    }

    pub(crate) fn t_end(&self) -> f64 {
        self.t_end
    }

    fn t(&self, i: usize) -> f64 {
        (i as f64 * self.h).min(self.t_end)
    }

    pub(crate) fn windows(&self) -> usize {
        self.n / self.wn + 1
    }

    /// Samples of window `k`: every `i` with a `j`, `|i − j| ≤ d`, `i + j` in the window's
    /// `[2k·wn, 2(k+1)·wn)`.
    fn range(&self, k: usize) -> (usize, usize) {
        let half = self.d.div_ceil(2);
        (
            (k * self.wn).saturating_sub(half),
            ((k + 1) * self.wn + half).min(self.n),
        )
    }

    /// Samples per window, at most.
    fn span(&self) -> usize {
        self.wn + 2 * self.d.div_ceil(2) + 1
    }

    /// Positions of `plan` over window `k`, into `out` (cleared).
    fn sample(&self, plan: &Plan, k: usize, hint: &mut SampleHint, out: &mut Vec<Vector3<f64>>) {
        let (lo, hi) = self.range(k);
        out.clear();
        out.extend((lo..=hi).map(|i| plan.position_hinted(self.t(i), hint)));
    }
}

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Aabb {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl Aabb {
    fn of(points: &[Vector3<f64>]) -> Aabb {
        let first = points.first().copied().unwrap_or_else(Vector3::zeros);
        points.iter().fold(
            Aabb {
                lo: first,
                hi: first,
            },
            |b, p| Aabb {
                lo: b.lo.inf(p),
                hi: b.hi.sup(p),
            },
        )
    }

    /// Smallest distance between a point of `self` and one of `o`.
    fn distance(&self, o: &Aabb) -> f64 {
        let gap = (o.lo - self.hi)
            .sup(&(self.lo - o.hi))
            .sup(&Vector3::zeros());
        gap.norm()
    }
}

/// A grid point `(i, j)` of the pair `a < b` (sample `i` of `a`, `j` of `b`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cand {
    d: f64,
    a: usize,
    b: usize,
    i: usize,
    j: usize,
}

/// Lowest distance first, then a fixed order (so that which grid points are kept does not
/// depend on the order they were found in).
fn cand_order(x: &Cand, y: &Cand) -> std::cmp::Ordering {
    x.d.total_cmp(&y.d)
        .then((x.a, x.b, x.i, x.j).cmp(&(y.a, y.b, y.i, y.j)))
}

/// The best distance so far and the grid points that may still be the minimum.
struct Search<'g> {
    grid: &'g Grid,
    best: f64,
    /// `best + tol`, or the caller's cap: grid points at or above it are not kept.
    thr: f64,
    cands: Vec<Cand>,
}

impl<'g> Search<'g> {
    fn new(grid: &'g Grid, cap: f64) -> Self {
        Search {
            grid,
            best: f64::INFINITY,
            thr: cap,
            cands: Vec::new(),
        }
    }

    fn consider(&mut self, d: f64, a: usize, b: usize, i: usize, j: usize) {
        if d >= self.thr {
            return;
        }
        let c = if a < b {
            Cand { d, a, b, i, j }
        } else {
            Cand {
                d,
                a: b,
                b: a,
                i: j,
                j: i,
            }
        };
        self.cands.push(c);
        if d < self.best {
            self.best = d;
            self.thr = self.thr.min(d + self.grid.tol);
        }
        if self.cands.len() > MAX_KEPT {
            let thr = self.thr;
            self.cands.retain(|c| c.d < thr);
            if self.cands.len() > MAX_KEPT / 2 {
                self.cands.sort_by(cand_order);
                self.cands.truncate(MAX_KEPT / 2);
            }
        }
    }

    /// The grid points of `a` and `b` in window `k` (`pa`, `pb` its samples, from `lo`):
    /// along each offset diagonal, skipping what cannot come under the threshold.
    /// `speeds`: the two plans' speed bounds.
    fn narrow(
        &mut self,
        (a, b): (usize, usize),
        speeds: (f64, f64),
        (pa, pb): (&[Vector3<f64>], &[Vector3<f64>]),
        k: usize,
    ) {
        let g = self.grid;
        let (lo, hi) = g.range(k);
        let (lo, hi) = (lo as i64, hi as i64);
        let rel = SLACK * (speeds.0 + speeds.1) * g.h;
        let (s_lo, s_hi) = ((2 * k * g.wn) as i64, (2 * (k + 1) * g.wn) as i64);
        let d = g.d as i64;
        for o in -d..=d {
            // i in [lo, hi], j = i + o in [lo, hi], s_lo <= 2i + o < s_hi.
            let i_min = lo.max(lo - o).max((s_lo - o + 1).div_euclid(2));
            let i_max = hi.min(hi - o).min((s_hi - 1 - o).div_euclid(2));
            let mut i = i_min;
            while i <= i_max {
                let j = i + o;
                let dist = (pa[(i - lo) as usize] - pb[(j - lo) as usize]).norm();
                self.consider(dist, a, b, i as usize, j as usize);
                let gap = dist - self.thr;
                let skip = if gap <= 0.0 {
                    0
                } else if rel > 0.0 {
                    (gap / rel).min(i64::MAX as f64 / 4.0) as i64
                } else {
                    i64::MAX / 4
                };
                i = i.saturating_add(1 + skip);
            }
        }
    }

    /// Refines the grid points that may hold the minimum; `None` if none was under the cap.
    /// `plan(v)`: the plan of vehicle `v`.
    fn finish<'p>(mut self, plan: impl Fn(usize) -> &'p Plan) -> Option<SlipReport> {
        let thr = self.thr;
        self.cands.retain(|c| c.d < thr);
        self.cands.sort_by(cand_order);
        self.cands.truncate(MAX_REFINED);
        let g = self.grid;
        let mut report: Option<SlipReport> = None;
        for c in &self.cands {
            // Refining stays within half a step of the grid point, where the distance is at
            // least `c.d − tol`: once that cannot beat the best, neither can the rest.
            if report.is_some_and(|r| c.d >= r.min_distance + g.tol) {
                break;
            }
            let (d, t_a, t_b) = refine(plan(c.a), plan(c.b), g.t(c.i), g.t(c.j), g);
            if report.is_none_or(|r| d < r.min_distance) {
                report = Some(SlipReport {
                    min_distance: d,
                    slip: g.slip,
                    a: c.a,
                    b: c.b,
                    t_a,
                    t_b,
                });
            }
        }
        report
    }
}

/// The axis (0 x, 1 y, 2 z) along which the boxes' centres spread most.
fn widest_axis(boxes: &[Aabb]) -> usize {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for b in boxes {
        let c = (b.lo + b.hi) * 0.5;
        lo = lo.inf(&c);
        hi = hi.sup(&c);
    }
    let spread = hi - lo;
    (0..3)
        .max_by(|&x, &y| spread[x].total_cmp(&spread[y]))
        .unwrap_or(0)
}

/// The margin of the whole fleet on `grid`, window by window.
pub(crate) fn margin_all(plans: &[Plan], grid: &Grid, broad: Broad) -> Option<SlipReport> {
    let n = plans.len();
    if n < 2 {
        return None;
    }
    let span = grid.span();
    let mut samples: Vec<Vec<Vector3<f64>>> = vec![Vec::with_capacity(span); n];
    let mut hints = vec![SampleHint::default(); n];
    let mut boxes = vec![
        Aabb {
            lo: Vector3::zeros(),
            hi: Vector3::zeros()
        };
        n
    ];
    let mut order: Vec<usize> = (0..n).collect();
    let mut search = Search::new(grid, f64::INFINITY);
    for k in 0..grid.windows() {
        for v in 0..n {
            grid.sample(&plans[v], k, &mut hints[v], &mut samples[v]);
            boxes[v] = Aabb::of(&samples[v]);
        }
        let (lo, _) = grid.range(k);
        match broad {
            Broad::AllPairs => {
                for a in 0..n {
                    for b in a + 1..n {
                        let speeds = (plans[a].speed_bound(), plans[b].speed_bound());
                        search.narrow((a, b), speeds, (&samples[a], &samples[b]), k);
                    }
                }
            }
            Broad::Sweep => {
                let axis = widest_axis(&boxes);
                order.sort_by(|&x, &y| boxes[x].lo[axis].total_cmp(&boxes[y].lo[axis]));
                // Neighbours in the order at one common time: a cheap first bound.
                let i0 = (k * grid.wn).min(grid.n);
                for w in order.windows(2) {
                    let d = (samples[w[0]][i0 - lo] - samples[w[1]][i0 - lo]).norm();
                    search.consider(d, w[0], w[1], i0, i0);
                }
                for (ii, &a) in order.iter().enumerate() {
                    for &b in &order[ii + 1..] {
                        if boxes[b].lo[axis] - boxes[a].hi[axis] >= search.thr {
                            break;
                        }
                        if boxes[a].distance(&boxes[b]) < search.thr {
                            let speeds = (plans[a].speed_bound(), plans[b].speed_bound());
                            search.narrow((a, b), speeds, (&samples[a], &samples[b]), k);
                        }
                    }
                }
            }
        }
    }
    search.finish(|v| &plans[v])
}

/// Per-vehicle window boxes of a fleet, kept up to date as single vehicles are re-planned:
/// what [`super::deconflict`] needs to evaluate one changed vehicle against all the others
/// without sampling them all again.
pub(crate) struct SlipIndex {
    grid: Grid,
    windows: usize,
    /// Vehicle-major: `boxes[v·windows + k]`.
    boxes: Vec<Aabb>,
}

impl SlipIndex {
    pub(crate) fn new(plans: &[Plan], grid: Grid) -> Self {
        let windows = grid.windows();
        let mut idx = SlipIndex {
            grid,
            windows,
            boxes: Vec::with_capacity(plans.len() * windows),
        };
        let mut buf = Vec::with_capacity(grid.span());
        for p in plans {
            let mut hint = SampleHint::default();
            for k in 0..windows {
                grid.sample(p, k, &mut hint, &mut buf);
                idx.boxes.push(Aabb::of(&buf));
            }
        }
        idx
    }

    pub(crate) fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Window boxes of a plan (for [`SlipIndex::set`] or [`SlipIndex::margin_of`]).
    pub(crate) fn boxes_of(&self, plan: &Plan) -> Vec<Aabb> {
        let mut buf = Vec::with_capacity(self.grid.span());
        let mut hint = SampleHint::default();
        (0..self.windows)
            .map(|k| {
                self.grid.sample(plan, k, &mut hint, &mut buf);
                Aabb::of(&buf)
            })
            .collect()
    }

    /// Replaces vehicle `v`'s boxes (its plan changed).
    pub(crate) fn set(&mut self, v: usize, boxes: &[Aabb]) {
        let w = self.windows;
        self.boxes[v * w..(v + 1) * w].copy_from_slice(boxes);
    }

    /// The margin of vehicle `v` flying `plan` (its `boxes` from [`SlipIndex::boxes_of`])
    /// against every other vehicle of `plans`; only distances below `cap` are looked for
    /// (`None`: none below it).
    pub(crate) fn margin_of(
        &self,
        plans: &[Plan],
        v: usize,
        plan: &Plan,
        boxes: &[Aabb],
        cap: f64,
    ) -> Option<SlipReport> {
        let g = &self.grid;
        let w = self.windows;
        // `plans` with vehicle v replaced, for the narrow phase and refinement.
        let pick = |u: usize| if u == v { plan } else { &plans[u] };
        let mut search = Search::new(g, cap);
        let (mut pv, mut pb) = (Vec::new(), Vec::new());
        for (k, own) in boxes.iter().enumerate().take(w) {
            let mut sampled = false;
            let mut hint = SampleHint::default();
            for u in (0..plans.len()).filter(|&u| u != v) {
                if own.distance(&self.boxes[u * w + k]) >= search.thr {
                    continue;
                }
                if !sampled {
                    g.sample(plan, k, &mut hint, &mut pv);
                    sampled = true;
                }
                let mut hu = SampleHint::default();
                g.sample(&plans[u], k, &mut hu, &mut pb);
                let speeds = (plan.speed_bound(), plans[u].speed_bound());
                search.narrow((v, u), speeds, (&pv, &pb), k);
            }
        }
        search.finish(pick)
    }
}

/// Minimum of `|a(u) − b(w)|` in the cell of the grid point `(u0, w0)` (within half a step
/// each, `|u − w| ≤ 2Δt`: the nearest grid point of any such pair is in that band too): golden sections along `u = w` without slip, else alternately in `u` and in `w`.
/// Returns the distance and the two times, never worse than the grid point itself.
fn refine(a: &Plan, b: &Plan, u0: f64, w0: f64, g: &Grid) -> (f64, f64, f64) {
    let f = |u: f64, w: f64| (a.kinematics(u).pos - b.kinematics(w).pos).norm();
    let (mut u, mut w, mut best) = (u0, w0, f(u0, w0));
    let r = 0.5 * g.h;
    if g.band == 0.0 {
        let (s, d) = golden(|s| f(s, s), (u0 - r).max(0.0), (u0 + r).min(g.t_end));
        if d < best {
            (u, w, best) = (s, s, d);
        }
        return (best, u, w);
    }
    for _ in 0..3 {
        let (l, h) = (
            (u0 - r).max(w - g.band).max(0.0),
            (u0 + r).min(w + g.band).min(g.t_end),
        );
        let (s, d) = golden(|s| f(s, w), l, h);
        if d < best {
            (u, best) = (s, d);
        }
        let (l, h) = (
            (w0 - r).max(u - g.band).max(0.0),
            (w0 + r).min(u + g.band).min(g.t_end),
        );
        let (s, d) = golden(|s| f(u, s), l, h);
        if d < best {
            (w, best) = (s, d);
        }
    }
    (best, u, w)
}

/// Golden-section search of `f` over `[lo, hi]`: the best point it evaluated and its value
/// (`+inf` for an empty interval).
pub(crate) fn golden(f: impl Fn(f64) -> f64, lo: f64, hi: f64) -> (f64, f64) {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return (lo, f64::INFINITY);
    }
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut l, mut r) = (lo, hi);
    let mut x1 = r - g * (r - l);
    let mut x2 = l + g * (r - l);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..32 {
        if f1 < f2 {
            r = x2;
            x2 = x1;
            f2 = f1;
            x1 = r - g * (r - l);
            f1 = f(x1);
        } else {
            l = x1;
            x1 = x2;
            f1 = f2;
            x2 = l + g * (r - l);
            f2 = f(x2);
        }
    }
    if f1 < f2 {
        (x1, f1)
    } else {
        (x2, f2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{VehicleId, YawMode};
    use crate::plan::Leg;
    use crate::timing::Trajectory;
    use proptest::prelude::*;

    /// A plan through `points` in paper timing (rest-to-rest quintics of `seg` s each).
    fn paper(points: &[[f64; 3]], seg: f64) -> Plan {
        let pos: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::from(*p)).collect();
        let longest = pos
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .fold(0.0, f64::max);
        Plan {
            vehicle_index: 0,
            vehicle_id: VehicleId(1),
            legs: vec![Leg {
                t0: 0.0,
                j0: 0,
                flown: pos.len(),
                trajectory: Trajectory::paper(&pos, seg).expect("trajectory"),
                held_yaw: Vec::new(),
            }],
            first_cycle: 0,
            yaw: YawMode::FaceAxis,
            phase: 0,
            steps: 1,
            closed: false,
            speed_bound: 1.875 * longest / seg,
        }
    }

    /// Fraction of a rest-to-rest quintic covered at fraction `x` of its time.
    fn quintic(x: f64) -> f64 {
        x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
    }

    #[test]
    fn a_follower_loses_what_the_leader_gains_in_the_slip() {
        // b 3 m ahead of a on the same line, both 10 m in 10 s: 3 m on one clock. With each
        // clock ±0.5 s, b may be 1 s behind a; the most a quintic covers in 1 s is around its
        // middle, 10·(q(0.55) − q(0.45)) m, so the margin is 3 m minus that.
        let plans = [
            paper(&[[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], 10.0),
            paper(&[[3.0, 0.0, 0.0], [13.0, 0.0, 0.0]], 10.0),
        ];
        let zero = separation(&plans, 0.1).expect("two plans");
        assert!((zero.min_distance - 3.0).abs() < 1e-9, "{zero:?}");
        let r = slip_margin(&plans, 0.1, 0.5).expect("two plans");
        let expected = 3.0 - 10.0 * (quintic(0.55) - quintic(0.45));
        assert!(
            (r.min_distance - expected).abs() < 1e-6,
            "{r:?} vs {expected}"
        );
        assert!(
            (r.t_a - 5.5).abs() < 1e-3 && (r.t_b - 4.5).abs() < 1e-3,
            "{r:?}"
        );
        assert_eq!((r.a, r.b, r.slip), (0, 1, 0.5));
        // ±2 s lets b be 4 s behind: a covers 6.7 m of it, so they meet.
        let r = slip_margin(&plans, 0.1, 2.0).expect("two plans");
        assert!(r.min_distance < 1e-6, "{r:?}");
    }

    #[test]
    fn a_head_on_pass_keeps_its_lateral_offset_whatever_the_slip() {
        let plans = [
            paper(&[[-10.0, 0.0, 5.0], [10.0, 0.0, 5.0]], 10.0),
            paper(&[[10.0, 2.0, 5.0], [-10.0, 2.0, 5.0]], 10.0),
        ];
        for slip in [0.0, 0.5, 2.0, 7.0] {
            let r = slip_margin(&plans, 0.2, slip).expect("two plans");
            assert!((r.min_distance - 2.0).abs() < 1e-9, "slip {slip}: {r:?}");
        }
    }

    /// The smallest distance over the grid by brute force: every pair, every sample, every
    /// offset, with no windows.
    fn brute_grid(plans: &[Plan], g: &Grid) -> f64 {
        let mut best = f64::INFINITY;
        for a in 0..plans.len() {
            for b in a + 1..plans.len() {
                for i in 0..=g.n {
                    let pa = plans[a].kinematics(g.t(i)).pos;
                    let lo = i.saturating_sub(g.d);
                    for j in lo..=(i + g.d).min(g.n) {
                        let pb = plans[b].kinematics(g.t(j)).pos;
                        best = best.min((pa - pb).norm());
                    }
                }
            }
        }
        best
    }

    fn point() -> impl Strategy<Value = [f64; 3]> {
        [-6.0..6.0f64, -6.0..6.0f64, -2.0..2.0f64]
    }

    fn fleet() -> impl Strategy<Value = Vec<Plan>> {
        prop::collection::vec((prop::collection::vec(point(), 2..6), 0.5..4.0f64), 2..7)
            .prop_map(|vs| vs.iter().map(|(p, seg)| paper(p, *seg)).collect())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// The sweep finds what examining every pair finds, and both match a brute-force scan
        /// of the grid; the reported times are a real approach within the slip.
        #[test]
        fn broad_phase_equals_brute_force(
            plans in fleet(),
            dt in 0.05..0.5f64,
            slip in prop_oneof![Just(0.0), 0.0..2.5f64],
        ) {
            let g = Grid::new(&plans, dt, slip);
            let sweep = margin_all(&plans, &g, Broad::Sweep).expect("two plans");
            let all = margin_all(&plans, &g, Broad::AllPairs).expect("two plans");
            prop_assert_eq!(sweep, all);
            let brute = brute_grid(&plans, &g);
            prop_assert!(sweep.min_distance <= brute + 1e-9, "{:?} vs grid {}", sweep, brute);
            prop_assert!(sweep.min_distance >= brute - g.tol - 1e-9, "{:?} vs grid {}", sweep, brute);
            prop_assert!((sweep.t_a - sweep.t_b).abs() <= 2.0 * slip + 1e-9, "{:?}", sweep);
            let at = (plans[sweep.a].kinematics(sweep.t_a).pos
                - plans[sweep.b].kinematics(sweep.t_b).pos)
                .norm();
            prop_assert!((at - sweep.min_distance).abs() < 1e-12, "{:?}: {}", sweep, at);
        }

        /// Vehicle by vehicle (as the deconfliction evaluates a change) gives the fleet's
        /// margin too, within the grid's tolerance.
        #[test]
        fn per_vehicle_margins_give_the_fleet_margin(plans in fleet(), slip in 0.0..2.0f64) {
            let g = Grid::new(&plans, 0.1, slip);
            let all = margin_all(&plans, &g, Broad::Sweep).expect("two plans");
            let idx = SlipIndex::new(&plans, g);
            let worst = (0..plans.len())
                .filter_map(|v| {
                    let boxes = idx.boxes_of(&plans[v]);
                    idx.margin_of(&plans, v, &plans[v], &boxes, f64::INFINITY)
                })
                .map(|r| r.min_distance)
                .fold(f64::INFINITY, f64::min);
            // Equal but where a flat stretch has more grid points than are refined (then any
            // of them is within the grid's tolerance of the minimum).
            prop_assert!((worst - all.min_distance).abs() <= g.tol, "{} vs {:?}", worst, all);
        }
    }
}
