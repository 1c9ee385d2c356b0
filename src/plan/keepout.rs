//! The paper's use of S around obstacles: a per-station scale S_n = reach[n]·S ≤ S that keeps
//! every vehicle's reachable offsets, and the smooth trajectory between stations, `margin`
//! away from every keep-out.
//!
//! Three steps. (1) Per station, the largest reach for which the station plane's reachable box
//! (the attractor's extent times S_n, swept half-way towards both neighbouring stations) keeps
//! the margin plus a pad for the spline's overshoot. (2) A taper: reach may change by at most
//! [`TAPER`] per station, so S_n varies smoothly along the contour. (3) The plans are sampled
//! finely; where one still comes within a margin the reach around that time shrinks and the
//! fleet is planned again. Without keep-outs the reach is 1 everywhere and the plans are
//! bit-identical to those of a mission without them.

use nalgebra::Vector3;

use crate::chaos::{self, MapKind};
use crate::contour::Station;
use crate::keepout::{self, Keepout};
use crate::mission::Mission;

use super::{plan_each, Plan, PlanError};

/// Largest change of reach from one station to the next.
pub const TAPER: f64 = 0.25;
/// Room kept beyond the margin in step (1) for the spline's overshoot (m).
const PAD: f64 = 0.3;
/// Rounds of step (3) before giving up.
const ROUNDS: usize = 12;
/// Each round's shrink of a station's reach near a violation.
const SHRINK: f64 = 0.7;
/// Iterates of the orbit that measures the attractor's extent.
const EXTENT_ITERATES: usize = 20_000;
/// Grid of the reachable box, per side.
const GRID: usize = 7;

/// Why the keep-outs cannot be kept.
#[derive(Debug, thiserror::Error)]
pub enum KeepoutError {
    #[error(
        "the contour itself passes {} keep-out {zone} (margin {margin} m) at stations {from}..={to}: even S_n = 0 cannot keep the margin there; move the keep-out or the contour", near(*distance)
    )]
    Through {
        zone: String,
        margin: f64,
        from: usize,
        to: usize,
        distance: f64,
    },
    #[error(
        "swallows the whole contour: every station is within keep-out {zone}'s {margin} m margin (the deepest {} it)", near(*distance)
    )]
    Swallows {
        zone: String,
        margin: f64,
        distance: f64,
    },
    #[error(
        "vehicle {vehicle} still comes {distance:.2} m from keep-out {zone} (margin {margin} m) at t = {t:.2} s near station {station}, with S_n = {scale:.3} m there after {ROUNDS} rounds of adaptation"
    )]
    Unresolved {
        vehicle: u8,
        zone: String,
        margin: f64,
        t: f64,
        station: usize,
        scale: f64,
        distance: f64,
    },
    #[error("{0}")]
    Plan(#[from] PlanError),
}

/// "1.20 m from" or "0.50 m inside", for messages.
fn near(distance: f64) -> String {
    if distance < 0.0 {
        format!("{:.2} m inside", -distance)
    } else {
        format!("{distance:.2} m from")
    }
}

/// Half extents of the attractor in map units: (|q| along E1, |x| along E2), 5 % added.
pub fn extent(m: &Mission) -> (f64, f64) {
    let init = m
        .vehicles
        .first()
        .map_or(crate::mission::DEFAULT_INITIAL, |v| v.initial);
    let (n0, bound) = (m.map.transient, m.map.bound);
    let states = match &m.map.kind {
        MapKind::Ndmh(p) => chaos::orbit(p, init, n0, EXTENT_ITERATES, bound),
        MapKind::Henon(p) => chaos::orbit(p, init, n0, EXTENT_ITERATES, bound),
        MapKind::Lozi(p) => chaos::orbit(p, init, n0, EXTENT_ITERATES, bound),
    };
    let (mut q, mut x) = (0.0f64, 0.0f64);
    for s in states.iter().flatten() {
        x = x.max(s[0].abs());
        q = q.max(s[1].abs());
    }
    if q == 0.0 && x == 0.0 {
        // A diverging orbit: the planner reports it; assume the documented bound meanwhile.
        return (3.0, 3.0);
    }
    (1.05 * q, 1.05 * x)
}

/// The reach of every station of `m` (empty when it has no keep-outs), or why the keep-outs
/// cannot be kept.
pub fn adapt(m: &Mission) -> Result<Vec<f64>, KeepoutError> {
    if m.keepouts.is_empty() {
        return Ok(Vec::new());
    }
    let stations = m.contour.stations(m.steps).map_err(PlanError::from)?;
    let closed = m.contour.is_closed();
    let (ea, eb) = extent(m);
    let half = (m.map.scale * ea, m.map.scale * eb);
    let mut reach = Vec::with_capacity(stations.len());
    for n in 0..stations.len() {
        let probe = Probe::new(&stations, n, closed, half, &m.keepouts);
        reach.push(
            probe
                .reach()
                .map_err(|(k, d)| through(m, &stations, closed, half, k, d, n))?,
        );
    }
    taper(&mut reach, closed);
    let mut shrunk = reach;
    for round in 0..=ROUNDS {
        let mut trial = m.clone();
        trial.reach = shrunk.clone();
        let st = trial.stations().map_err(PlanError::from)?;
        let plans: Vec<Plan> = plan_each(&trial, &st)
            .into_iter()
            .collect::<Result<_, _>>()?;
        let hits = violations(&trial, &plans);
        let Some(first) = hits.first() else {
            return Ok(shrunk);
        };
        if round == ROUNDS {
            let z = &m.keepouts[first.zone];
            return Err(KeepoutError::Unresolved {
                vehicle: plans[first.plan].vehicle_id.0,
                zone: z.name.clone(),
                margin: z.margin,
                t: first.t,
                station: first.station,
                scale: shrunk[first.station] * m.map.scale,
                distance: first.clearance + z.margin,
            });
        }
        for h in &hits {
            for s in neighbours(h.station, stations.len(), closed) {
                shrunk[s] *= SHRINK;
                if shrunk[s] < 0.02 {
                    shrunk[s] = 0.0;
                }
            }
        }
        taper(&mut shrunk, closed);
    }
    Ok(shrunk)
}

/// The stations whose reach shapes the trajectory near station `n`.
fn neighbours(n: usize, len: usize, closed: bool) -> Vec<usize> {
    let mut out = vec![n];
    if n > 0 {
        out.push(n - 1);
    } else if closed {
        out.push(len - 1);
    }
    if n + 1 < len {
        out.push(n + 1);
    } else if closed {
        out.push(0);
    }
    out
}

/// Limits the change of reach between neighbouring stations to [`TAPER`] (the lower-envelope
/// of cones below each station's value).
fn taper(r: &mut [f64], closed: bool) {
    let len = r.len();
    // Two passes each way settle a closed contour's wrap-around too.
    for _ in 0..if closed { 2 } else { 1 } {
        for i in 1..len {
            r[i] = r[i].min(r[i - 1] + TAPER);
        }
        if closed && len > 1 {
            r[0] = r[0].min(r[len - 1] + TAPER);
        }
        for i in (0..len.saturating_sub(1)).rev() {
            r[i] = r[i].min(r[i + 1] + TAPER);
        }
        if closed && len > 1 {
            r[len - 1] = r[len - 1].min(r[0] + TAPER);
        }
    }
}

/// The reachable box of one station, swept towards its neighbours.
struct Probe<'a> {
    centres: Vec<Vector3<f64>>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    half: (f64, f64),
    zones: &'a [Keepout],
}

impl<'a> Probe<'a> {
    fn new(st: &[Station], n: usize, closed: bool, half: (f64, f64), zones: &'a [Keepout]) -> Self {
        let p = st[n].position;
        let mut centres = vec![p];
        for m in neighbours(n, st.len(), closed).into_iter().skip(1) {
            for t in [0.25, 0.5] {
                centres.push(p + (st[m].position - p) * t);
            }
        }
        Probe {
            centres,
            e1: st[n].e1,
            e2: st[n].e2,
            half,
            zones,
        }
    }

    /// Smallest clearance over the box scaled by `f`, less the grid's blind spot and the pad;
    /// with the zone it belongs to.
    fn clearance(&self, f: f64, pad: f64) -> (usize, f64) {
        let (a, b) = (self.half.0 * f, self.half.1 * f);
        let step = 2.0 / (GRID - 1) as f64;
        let blind = 0.5 * (a * step).hypot(b * step);
        let mut worst = (0, f64::INFINITY);
        for c in &self.centres {
            for i in 0..GRID {
                for j in 0..GRID {
                    let (u, v) = (-1.0 + step * i as f64, -1.0 + step * j as f64);
                    let p = c + self.e1 * (u * a) + self.e2 * (v * b);
                    if let Some((k, d)) = keepout::nearest(self.zones, &p) {
                        if d < worst.1 {
                            worst = (k, d);
                        }
                    }
                }
            }
        }
        (worst.0, worst.1 - blind - pad)
    }

    /// The largest reach in [0, 1] that keeps margin and pad; `Err((zone, distance))` when the
    /// swept station itself (reach 0) is inside a margin.
    fn reach(&self) -> Result<f64, (usize, f64)> {
        if self.clearance(1.0, PAD).1 >= 0.0 {
            return Ok(1.0);
        }
        let (k, c0) = self.clearance(0.0, 0.0);
        if c0 < 0.0 {
            return Err((k, c0 + self.zones[k].margin));
        }
        if self.clearance(0.0, PAD).1 < 0.0 {
            return Ok(0.0);
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if self.clearance(mid, PAD).1 >= 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(lo)
    }
}

/// The error for a station the contour itself takes inside a margin, with the run of
/// neighbouring stations that are too.
fn through(
    m: &Mission,
    st: &[Station],
    closed: bool,
    half: (f64, f64),
    zone: usize,
    distance: f64,
    n: usize,
) -> KeepoutError {
    let inside = |i: usize| {
        Probe::new(st, i, closed, half, &m.keepouts)
            .clearance(0.0, 0.0)
            .1
            < 0.0
    };
    let mut to = n;
    let mut worst = distance;
    while to + 1 < st.len() && inside(to + 1) {
        to += 1;
        let d = keepout::nearest(&m.keepouts, &st[to].position).map_or(worst, |x| x.1);
        worst = worst.min(d + m.keepouts[zone].margin);
    }
    let z = &m.keepouts[zone];
    if n == 0 && to + 1 == st.len() {
        return KeepoutError::Swallows {
            zone: z.name.clone(),
            margin: z.margin,
            distance: worst,
        };
    }
    KeepoutError::Through {
        zone: z.name.clone(),
        margin: z.margin,
        from: n,
        to,
        distance: worst,
    }
}

/// A sample of a plan inside a keep-out's margin.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Index of the plan in the fleet.
    pub plan: usize,
    pub zone: usize,
    pub t: f64,
    pub station: usize,
    /// Clearance (negative: inside the margin by that much).
    pub clearance: f64,
}

/// Every plan's worst sample too near a margin (at most one per plan and keep-out), sampled
/// at half the stream period. "Too near" leaves room for the motion between samples (half a
/// sample step at the plan's speed bound), so that no point between them is inside either:
/// a signed distance changes no faster than the point moves.
pub fn violations(m: &Mission, plans: &[Plan]) -> Vec<Hit> {
    let mut out = Vec::new();
    let dt = sample_dt(m);
    for (i, p) in plans.iter().enumerate() {
        let room = 0.5 * dt * p.speed_bound();
        for (k, a) in closest(m, &plans[i..=i]).into_iter().enumerate() {
            if let Some(a) = a.filter(|a| a.clearance < room) {
                out.push(Hit {
                    plan: i,
                    zone: k,
                    t: a.t,
                    station: a.station,
                    clearance: a.clearance,
                });
            }
        }
    }
    out
}

/// The sample step of the keep-out checks: half the stream period.
fn sample_dt(m: &Mission) -> f64 {
    0.5 / m.stream.rate_hz
}

/// The closest a plan comes to a keep-out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approach {
    /// Index of the plan in the slice given.
    pub plan: usize,
    pub t: f64,
    pub station: usize,
    pub pos: Vector3<f64>,
    /// Distance to the volume less its margin.
    pub clearance: f64,
}

/// Per keep-out, the closest approach of any of `plans` (sampled at half the stream period).
pub fn closest(m: &Mission, plans: &[Plan]) -> Vec<Option<Approach>> {
    let dt = sample_dt(m);
    let mut best: Vec<Option<Approach>> = vec![None; m.keepouts.len()];
    for (i, p) in plans.iter().enumerate() {
        let n = (p.duration() / dt).ceil() as usize;
        for s in 0..=n {
            let t = (s as f64 * dt).min(p.duration());
            let sample = p.sample(t);
            for (k, z) in m.keepouts.iter().enumerate() {
                let c = z.clearance(&sample.pos);
                if best[k].is_none_or(|b| c < b.clearance) {
                    best[k] = Some(Approach {
                        plan: i,
                        t,
                        station: sample.station,
                        pos: sample.pos,
                        clearance: c,
                    });
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests;
