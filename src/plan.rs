//! Plans: the waypoints and trajectory of every vehicle of a mission, and the fleet's
//! separation check (SPEC §2.4–§2.6).
//!
//! A plan is pure and deterministic: the same mission always gives bit-identical plans, so the
//! daemon, `plan`, `check` and the tests all see the same trajectory.

use nalgebra::Vector3;
use serde::Serialize;

use crate::chaos::{self, ChaosError, MapKind, State};
use crate::contour::{ContourError, Station};
use crate::mission::{Mission, TimingMode, TimingSpec, VehicleId, YawMode};
use crate::timing::{TimingError, Trajectory};

/// Below this horizontal speed (m/s) `along_track` yaw holds the last heading.
const ALONG_TRACK_MIN_SPEED: f64 = 0.2;

/// Why a vehicle could not be planned.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("contour: {0}")]
    Contour(#[from] ContourError),
    #[error(
        "vehicle {vehicle} (vehicle[{index}]), initial [{x}, {q}]: {source}",
        x = initial[0], q = initial[1]
    )]
    Diverged {
        vehicle: VehicleId,
        index: usize,
        /// The map and its parameters, for the message.
        map: String,
        initial: State,
        /// Boxed: the chaos error carries strings and would bloat every `Result`.
        source: Box<ChaosError>,
    },
    #[error("vehicle {vehicle}: cannot time the trajectory: {source}")]
    Timing {
        vehicle: VehicleId,
        source: TimingError,
    },
}

/// One waypoint of a vehicle's patrol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// Waypoint index (0-based); it uses map iterate N0 + j.
    pub j: usize,
    /// Contour station it lies on.
    pub station: usize,
    /// ENU metres, mission frame.
    pub pos: Vector3<f64>,
}

/// The state of a plan at time `t` (all ENU, mission frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanSample {
    pub t: f64,
    pub pos: Vector3<f64>,
    pub vel: Vector3<f64>,
    pub acc: Vector3<f64>,
    /// ENU yaw, radians (0 = east, anticlockwise), in (−π, π].
    pub yaw: f64,
    /// Segment index: between waypoints `segment` and `segment + 1`.
    pub segment: usize,
    /// Index of the nearer waypoint of the segment (in time).
    pub waypoint: usize,
    /// Station of that waypoint.
    pub station: usize,
}

/// The patrol of one vehicle.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Position of the vehicle in the mission's list.
    pub vehicle_index: usize,
    pub vehicle_id: VehicleId,
    pub waypoints: Vec<Waypoint>,
    pub trajectory: Trajectory,
    pub yaw: YawMode,
    /// `along_track`: the heading held when (nearly) stopped at each waypoint, i.e. the
    /// direction of the last horizontal leg arriving there.
    held_yaw: Vec<f64>,
    /// Upper bound of the speed along the trajectory (m/s), for the separation check.
    speed_bound: f64,
}

/// Everything needed to plan one vehicle; built from a mission by [`PlanInputs::for_vehicle`]
/// and adjustable (e.g. a different `scale` in flight) before calling [`plan_vehicle`].
#[derive(Clone, Debug)]
pub struct PlanInputs<'a> {
    pub vehicle_index: usize,
    pub vehicle_id: VehicleId,
    pub stations: &'a [Station],
    pub closed: bool,
    pub map: MapKind,
    pub initial: State,
    pub transient: u64,
    pub waypoints: usize,
    pub bound: f64,
    pub scale: f64,
    pub phase: usize,
    pub timing: TimingSpec,
    pub yaw: YawMode,
}

impl<'a> PlanInputs<'a> {
    /// Inputs of vehicle `i` of the mission (`stations` from [`Mission::stations`]).
    ///
    /// # Panics
    /// If `i` is not a vehicle index of `m`.
    pub fn for_vehicle(m: &Mission, stations: &'a [Station], i: usize) -> Self {
        let v = &m.vehicles[i];
        PlanInputs {
            vehicle_index: i,
            vehicle_id: v.id,
            stations,
            closed: m.contour.is_closed(),
            map: m.map.kind,
            initial: v.initial,
            transient: m.map.transient,
            waypoints: m.map.waypoints,
            bound: m.map.bound,
            scale: m.map.scale,
            phase: v.phase,
            timing: m.timing,
            yaw: m.stream.yaw,
        }
    }
}

/// Station of waypoint `j`: the bounce sequence 0,1,…,steps−1,steps−2,…,1,0,1,… for open
/// contours, round and round for closed ones, shifted by `phase`.
pub fn station_of(j: usize, phase: usize, steps: usize, closed: bool) -> usize {
    if steps < 2 {
        return 0;
    }
    if closed {
        return (j + phase) % steps;
    }
    let cycle = 2 * (steps - 1);
    let k = (j + phase) % cycle;
    if k < steps {
        k
    } else {
        cycle - k
    }
}

fn describe_map(map: &MapKind) -> String {
    match map {
        MapKind::Ndmh(p) => format!(
            "NDMH (c = {}, u = {}, k = {}, r = {}, d = {})",
            p.c, p.u, p.k, p.r, p.d
        ),
        MapKind::Henon(p) => format!("Hénon (a = {}, b = {})", p.a, p.b),
        MapKind::Lozi(p) => format!("Lozi (a = {}, b = {})", p.a, p.b),
    }
}

/// Orbits stepped together by [`plan_mission`] and [`plan_each`]: enough independent
/// `sin(pi x)` chains to hide the sine's latency (one orbit alone waits for every sine), few
/// enough that the batch's output rows stay in cache.
const BATCH: usize = 32;

fn diverged(inp: &PlanInputs, source: ChaosError) -> PlanError {
    PlanError::Diverged {
        vehicle: inp.vehicle_id,
        index: inp.vehicle_index,
        map: describe_map(&inp.map),
        initial: inp.initial,
        source: Box::new(source),
    }
}

/// Plans one vehicle: W[j] = P[s] + S·(q·E1[s] + x·E2[s]) with the state at iterate N0 + j.
pub fn plan_vehicle(inp: &PlanInputs) -> Result<Plan, PlanError> {
    // Dispatch once, so the 10⁴–10⁵-step inner loop is monomorphised for the concrete map.
    let (init, first, count, bound) = (inp.initial, inp.transient, inp.waypoints, inp.bound);
    let states = match &inp.map {
        MapKind::Ndmh(m) => chaos::orbit(m, init, first, count, bound),
        MapKind::Henon(m) => chaos::orbit(m, init, first, count, bound),
        MapKind::Lozi(m) => chaos::orbit(m, init, first, count, bound),
    }
    .map_err(|e| diverged(inp, e))?;
    plan_from_orbit(inp, &states)
}

/// The orbits (iterates N0 .. N0 + waypoints) of vehicles that share the map, transient,
/// waypoint count and bound, stepped in lockstep with [`chaos::iterate_batch`] (bit-identical
/// to [`chaos::orbit`]). `None` when they do not share them or any orbit fails: the caller
/// then plans them one by one, which gives each vehicle its own exact error.
fn batch_orbits(inputs: &[PlanInputs]) -> Option<Vec<Vec<State>>> {
    let first = inputs.first()?;
    let shared = |i: &PlanInputs| {
        i.map == first.map
            && i.transient == first.transient
            && i.waypoints == first.waypoints
            && i.bound.to_bits() == first.bound.to_bits()
    };
    if first.transient == 0 || first.waypoints == 0 || !inputs.iter().all(shared) {
        return None;
    }
    let (map, n0, count, bound) = (&first.map, first.transient, first.waypoints, first.bound);
    let mut states: Vec<State> = inputs.iter().map(|i| i.initial).collect();
    chaos::advance_batch(map, &mut states, 1, n0 - 1, bound).ok()?;
    let mut out: Vec<Vec<State>> = inputs.iter().map(|_| Vec::with_capacity(count)).collect();
    chaos::iterate_batch(map, &mut states, n0, count as u64 - 1, bound, |_, s| {
        for (o, st) in out.iter_mut().zip(s) {
            o.push(*st);
        }
    })
    .ok()?;
    for (o, st) in out.iter_mut().zip(&states) {
        o.push(*st);
    }
    Some(out)
}

/// Plans a group of vehicles, in order: batched orbits when possible, one by one otherwise.
fn plan_batch(inputs: &[PlanInputs]) -> Vec<Result<Plan, PlanError>> {
    match batch_orbits(inputs) {
        Some(orbits) => inputs
            .iter()
            .zip(orbits)
            .map(|(inp, states)| plan_from_orbit(inp, &states))
            .collect(),
        None => inputs.iter().map(plan_vehicle).collect(),
    }
}

/// The plan of a vehicle whose orbit states (iterates N0 .. N0 + waypoints) are known.
fn plan_from_orbit(inp: &PlanInputs, states: &[State]) -> Result<Plan, PlanError> {
    let steps = inp.stations.len();
    let waypoints: Vec<Waypoint> = states
        .iter()
        .enumerate()
        .map(|(j, s)| {
            let station = station_of(j, inp.phase, steps, inp.closed);
            let st = &inp.stations[station];
            Waypoint {
                j,
                station,
                pos: st.position + (st.e1 * s[1] + st.e2 * s[0]) * inp.scale,
            }
        })
        .collect();
    let positions: Vec<Vector3<f64>> = waypoints.iter().map(|w| w.pos).collect();
    let timing_err = |source| PlanError::Timing {
        vehicle: inp.vehicle_id,
        source,
    };
    let (trajectory, speed_bound) = match inp.timing.mode {
        TimingMode::Smooth => (
            Trajectory::smooth(&positions, &inp.timing.limits).map_err(timing_err)?,
            inp.timing.limits.max_speed,
        ),
        TimingMode::Paper => {
            let t =
                Trajectory::paper(&positions, inp.timing.segment_duration).map_err(timing_err)?;
            // A rest-to-rest quintic peaks at 15/8 of its mean speed.
            let longest = positions
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .fold(0.0, f64::max);
            (t, 1.875 * longest / inp.timing.segment_duration)
        }
    };
    let held_yaw = match inp.yaw {
        YawMode::AlongTrack => held_headings(&positions),
        _ => Vec::new(),
    };
    Ok(Plan {
        vehicle_index: inp.vehicle_index,
        vehicle_id: inp.vehicle_id,
        waypoints,
        trajectory,
        yaw: inp.yaw,
        held_yaw,
        speed_bound,
    })
}

/// Heading of the last horizontal leg arriving at each waypoint (the first waypoint takes the
/// first leg's heading); legs shorter than 1 mm horizontally keep the previous heading.
fn held_headings(p: &[Vector3<f64>]) -> Vec<f64> {
    let heading = |a: &Vector3<f64>, b: &Vector3<f64>| {
        let d = b - a;
        (d.x.hypot(d.y) > 1e-3).then(|| d.y.atan2(d.x))
    };
    let first = p
        .windows(2)
        .find_map(|w| heading(&w[0], &w[1]))
        .unwrap_or(0.0);
    let mut out = Vec::with_capacity(p.len());
    out.push(first);
    for w in p.windows(2) {
        let prev = out.last().copied().unwrap_or(first);
        out.push(heading(&w[0], &w[1]).unwrap_or(prev));
    }
    out
}

/// Plans every vehicle of a validated mission; the first error (in vehicle order) stops it.
///
/// Same plans as [`plan_vehicle`] on each vehicle, bit for bit, but the orbits are stepped
/// [`BATCH`] vehicles at a time, and the stations are placed once for the whole fleet.
pub fn plan_mission(m: &Mission) -> Result<Vec<Plan>, PlanError> {
    let stations = m.stations()?;
    let mut plans = Vec::with_capacity(m.vehicles.len());
    for batch in batches(m, &stations) {
        for r in plan_batch(&batch) {
            plans.push(r?);
        }
    }
    Ok(plans)
}

/// Plans every vehicle of a mission with its stations (from [`Mission::stations`]), keeping
/// every vehicle's result: what `check` needs to report all the failures at once.
pub fn plan_each(m: &Mission, stations: &[Station]) -> Vec<Result<Plan, PlanError>> {
    batches(m, stations)
        .flat_map(|batch| plan_batch(&batch))
        .collect()
}

/// The vehicles' inputs, [`BATCH`] at a time.
fn batches<'a>(
    m: &'a Mission,
    stations: &'a [Station],
) -> impl Iterator<Item = Vec<PlanInputs<'a>>> + 'a {
    (0..m.vehicles.len()).step_by(BATCH).map(move |start| {
        (start..(start + BATCH).min(m.vehicles.len()))
            .map(|i| PlanInputs::for_vehicle(m, stations, i))
            .collect()
    })
}

impl Plan {
    /// Duration of the patrol, s.
    pub fn duration(&self) -> f64 {
        self.trajectory.duration()
    }

    /// Upper bound of the speed along the trajectory, m/s.
    pub fn speed_bound(&self) -> f64 {
        self.speed_bound
    }

    /// Segment containing `t` (clamped to the plan).
    fn segment_at(&self, t: f64) -> usize {
        let times = self.trajectory.waypoint_times();
        let last = times.len().saturating_sub(2);
        times
            .partition_point(|&w| w <= t)
            .saturating_sub(1)
            .min(last)
    }

    /// Position, velocity, acceleration and yaw at `t` (clamped to `[0, duration]`).
    /// No allocation: a binary search and a polynomial evaluation.
    pub fn sample(&self, t: f64) -> PlanSample {
        let t = t.clamp(0.0, self.duration());
        let k = self.trajectory.sample(t);
        let seg = self.segment_at(t);
        let times = self.trajectory.waypoint_times();
        let (t0, t1) = (
            times.get(seg).copied().unwrap_or(0.0),
            times.get(seg + 1).copied().unwrap_or(0.0),
        );
        let nearer = if t - t0 <= t1 - t { seg } else { seg + 1 };
        let nearer = nearer.min(self.waypoints.len().saturating_sub(1));
        let yaw = match self.yaw {
            YawMode::Fixed(y) => wrap_angle(y),
            YawMode::FaceAxis => {
                if k.pos.x.hypot(k.pos.y) > 1e-6 {
                    (-k.pos.y).atan2(-k.pos.x)
                } else {
                    // On the axis itself: look at the axis from the station instead.
                    let p = self.waypoints[nearer].pos;
                    (-p.y).atan2(-p.x)
                }
            }
            YawMode::AlongTrack => {
                if k.vel.x.hypot(k.vel.y) >= ALONG_TRACK_MIN_SPEED {
                    k.vel.y.atan2(k.vel.x)
                } else {
                    // Leaving waypoint `seg`: keep the heading we arrived with; arriving at
                    // `seg + 1`: keep the heading of this leg.
                    self.held_yaw.get(nearer).copied().unwrap_or(0.0)
                }
            }
        };
        PlanSample {
            t,
            pos: k.pos,
            vel: k.vel,
            acc: k.acc,
            yaw,
            segment: seg,
            waypoint: nearer,
            station: self.waypoints.get(nearer).map_or(0, |w| w.station),
        }
    }
}

fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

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

/// Minimum pairwise distance between the plans over `[0, longest duration]` (a plan that has
/// ended holds its last position).
///
/// Sampled every `dt` with a sort-and-sweep along x per step (near O(n) per step: the order
/// from the previous step is re-sorted by insertion), keeping every pair that comes within
/// `best + v_max·dt` of the best sampled distance (the most the distance can dip between
/// samples), then refined by a dense search plus golden section around each of them. `None`
/// with fewer than two plans.
pub fn separation(plans: &[Plan], dt: f64) -> Option<SeparationReport> {
    let n = plans.len();
    if n < 2 {
        return None;
    }
    let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.1 };
    let t_end = plans.iter().map(Plan::duration).fold(0.0, f64::max);
    let steps = (t_end / dt).ceil() as usize;
    let v_max = plans.iter().map(Plan::speed_bound).fold(0.0, f64::max);
    // Relative speed ≤ 2·v_max; the nearest sample is ≤ dt/2 away. 25 % slack.
    let margin = 1.25 * v_max * dt;

    let mut pos = vec![Vector3::zeros(); n];
    let mut order: Vec<usize> = (0..n).collect();
    let mut best = f64::INFINITY;
    // (sampled distance, time, a, b)
    let mut cands: Vec<(f64, f64, usize, usize)> = Vec::new();
    for step in 0..=steps {
        let t = (step as f64 * dt).min(t_end);
        for (p, plan) in pos.iter_mut().zip(plans) {
            *p = plan.trajectory.sample(t).pos;
        }
        insertion_sort_by_x(&mut order, &pos);
        let mut thr = best + margin;
        for ii in 0..n {
            let a = order[ii];
            for &b in &order[ii + 1..] {
                if pos[b].x - pos[a].x >= thr {
                    break;
                }
                let d = (pos[b] - pos[a]).norm();
                if d < thr {
                    cands.push((d, t, a.min(b), a.max(b)));
                    if d < best {
                        best = d;
                        thr = best + margin;
                    }
                }
            }
        }
        if cands.len() > 4096 {
            cands.retain(|c| c.0 < best + margin);
        }
    }
    cands.retain(|c| c.0 < best + margin);
    let mut report: Option<SeparationReport> = None;
    for &(_, t, a, b) in &cands {
        let (d, tm) = refine_pair(&plans[a], &plans[b], (t - dt).max(0.0), (t + dt).min(t_end));
        if report.is_none_or(|r| d < r.min_distance) {
            report = Some(SeparationReport {
                min_distance: d,
                t: tm,
                a,
                b,
            });
        }
    }
    report
}

fn insertion_sort_by_x(order: &mut [usize], pos: &[Vector3<f64>]) {
    for i in 1..order.len() {
        let cur = order[i];
        let x = pos[cur].x;
        let mut j = i;
        while j > 0 && pos[order[j - 1]].x > x {
            order[j] = order[j - 1];
            j -= 1;
        }
        order[j] = cur;
    }
}

/// Minimum distance of two plans over `[lo, hi]`: 32 sub-samples, then golden section around
/// the best one.
fn refine_pair(a: &Plan, b: &Plan, lo: f64, hi: f64) -> (f64, f64) {
    let dist = |t: f64| (a.trajectory.sample(t).pos - b.trajectory.sample(t).pos).norm();
    const SUB: usize = 32;
    let h = (hi - lo) / SUB as f64;
    let (mut bt, mut bd) = (lo, dist(lo));
    for i in 1..=SUB {
        let t = lo + h * i as f64;
        let d = dist(t);
        if d < bd {
            bd = d;
            bt = t;
        }
    }
    if h <= 0.0 {
        return (bd, bt);
    }
    let (mut l, mut r) = ((bt - h).max(lo), (bt + h).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = r - g * (r - l);
    let mut x2 = l + g * (r - l);
    let (mut f1, mut f2) = (dist(x1), dist(x2));
    for _ in 0..40 {
        if f1 < f2 {
            r = x2;
            x2 = x1;
            f2 = f1;
            x1 = r - g * (r - l);
            f1 = dist(x1);
        } else {
            l = x1;
            x1 = x2;
            f1 = f2;
            x2 = l + g * (r - l);
            f2 = dist(x2);
        }
    }
    for (t, d) in [(x1, f1), (x2, f2)] {
        if d < bd {
            bd = d;
            bt = t;
        }
    }
    (bd, bt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounce_sequence_open_and_closed() {
        let open: Vec<_> = (0..12).map(|j| station_of(j, 0, 4, false)).collect();
        assert_eq!(open, vec![0, 1, 2, 3, 2, 1, 0, 1, 2, 3, 2, 1]);
        let shifted: Vec<_> = (0..6).map(|j| station_of(j, 2, 4, false)).collect();
        assert_eq!(shifted, vec![2, 3, 2, 1, 0, 1]);
        let closed: Vec<_> = (0..7).map(|j| station_of(j, 1, 4, true)).collect();
        assert_eq!(closed, vec![1, 2, 3, 0, 1, 2, 3]);
    }

    /// A mission of `n` vehicles on a short open helix.
    fn fleet(n: usize, map: &str, transient: u64) -> Mission {
        let src = format!(
            r#"
name = "t"
[contour]
kind = "helix"
r0 = 15.0
pitch = 8.0
turns = 1.0
z0 = 5.0
steps = 12
[map]
{map}
transient = {transient}
waypoints = 60
[safety]
separation_policy = "warn"
min_separation = 0.1
[[vehicle]]
id = 1
home = [0, -40, 0]
"#
        );
        let mut m = Mission::from_toml_str(&src).expect("mission");
        let v0 = m.vehicles[0].clone();
        m.vehicles = (0..n)
            .map(|i| {
                let mut v = v0.clone();
                v.id = VehicleId((i % 255 + 1) as u8);
                v.initial = [0.1 + 1e-3 * i as f64, 0.1 - 1e-3 * i as f64];
                v.phase = i % 7;
                v
            })
            .collect();
        m
    }

    #[test]
    fn batched_plans_are_bit_identical_to_one_by_one() {
        // 2·BATCH + 3 vehicles: full batches and a partial one.
        for map in ["", "kind = \"henon\"\nbound = 10.0", "kind = \"lozi\""] {
            let m = fleet(2 * BATCH + 3, map, 500);
            let stations = m.stations().expect("stations");
            let fleet = plan_mission(&m).expect("plans");
            let each = plan_each(&m, &stations);
            assert_eq!(fleet.len(), m.vehicles.len());
            for (i, (p, e)) in fleet.iter().zip(&each).enumerate() {
                let alone = plan_vehicle(&PlanInputs::for_vehicle(&m, &stations, i)).expect("plan");
                let e = e.as_ref().expect("plan_each");
                for q in [p, e] {
                    assert_eq!(q.vehicle_index, i);
                    assert!(q.waypoints == alone.waypoints, "{map}: vehicle {i}");
                    assert!(
                        q.trajectory.waypoint_times() == alone.trajectory.waypoint_times(),
                        "{map}: vehicle {i} timing"
                    );
                }
            }
        }
    }

    #[test]
    fn a_divergent_vehicle_in_a_batch_gets_its_own_error() {
        let mut m = fleet(BATCH + 2, "", 2000);
        let stations = m.stations().expect("stations");
        // Far outside the attractor: escapes at once; the others stay bounded.
        let bad = [5, BATCH + 1];
        m.vehicles[bad[0]].initial = [f64::NAN, 0.1];
        m.vehicles[bad[1]].initial = [3.0e5, 3.0e5];
        let each = plan_each(&m, &stations);
        assert_eq!(each.len(), m.vehicles.len());
        for (i, r) in each.iter().enumerate() {
            match r {
                Err(PlanError::Diverged { index, .. }) => {
                    assert!(bad.contains(&i), "vehicle {i} should be fine: {r:?}");
                    assert_eq!(*index, i);
                }
                Err(e) => panic!("vehicle {i}: {e}"),
                Ok(_) => assert!(!bad.contains(&i), "vehicle {i} should diverge"),
            }
        }
        match plan_mission(&m) {
            Err(PlanError::Diverged { index, .. }) => assert_eq!(index, 5),
            other => panic!("expected vehicle 5's error, got {other:?}"),
        }
    }

    #[test]
    fn wrap_angle_range() {
        for a in [-7.0, -3.2, 0.0, 3.0, 3.2, 10.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI);
            assert!(
                ((w - a) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((w - a) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }

    #[test]
    fn held_heading_follows_last_horizontal_leg() {
        let p = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 5.0),
            Vector3::new(1.0, 1.0, 5.0),
        ];
        let h = held_headings(&p);
        let q = std::f64::consts::FRAC_PI_2;
        assert_eq!(h.len(), 4);
        assert!((h[0] - 0.0).abs() < 1e-12 && (h[1] - 0.0).abs() < 1e-12);
        assert!((h[2] - 0.0).abs() < 1e-12, "vertical leg keeps the heading");
        assert!((h[3] - q).abs() < 1e-12);
    }
}
