//! Plans: the waypoints and trajectory of every vehicle of a mission, and the fleet's
//! separation check (SPEC §2.4–§2.6).
//!
//! A plan is pure and deterministic: the same mission always gives bit-identical plans, so the
//! daemon, `plan`, `check` and the tests all see the same trajectory.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector3;

use crate::chaos::{self, ChaosError, MapKind, State};
use crate::contour::{ContourError, Station};
use crate::mission::{Mission, TimingMode, TimingSpec, VehicleId, YawMode};
use crate::timing::{TimingError, Trajectory};

pub mod cycles;
pub mod keepout;
mod patrol;
pub mod schedule;
pub(crate) mod separation;

pub(crate) use patrol::Leg;
pub use patrol::{Plan, SampleHint};

pub use separation::{
    separation, separation_dt, slip_margin, SeparationReport, SlipReport, FLOWN_ALLOWANCE_M,
};

/// Below this horizontal speed (m/s) `along_track` yaw holds the last heading.
pub(crate) const ALONG_TRACK_MIN_SPEED: f64 = 0.2;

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

/// One waypoint of a vehicle's patrol, as [`Plan::waypoint`] reports it (plans do not store
/// these: the station and index follow from the bounce sequence, the position is in the
/// trajectory).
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

/// Orbits stepped together by [`plan_mission`] and [`plan_each`]: independent `sin(pi x)`
/// chains hide the sine's latency (one orbit alone waits for every sine); a block this large
/// lets NDMH's `step_many` group its sines by argument range (about 25 % faster than 32 at a
/// time), and its states still take only 4 KiB.
const BATCH: usize = 256;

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
    let states = orbit_states(inp)?;
    plan_from_waypoints(inp, waypoints_of(inp, &states))
}

/// Vehicle `inp`'s plan with its map states drawn uniformly (ChaCha8 from `seed`) from the
/// box its own orbit spans: offsets as large as the map's, with no dynamics to learn from.
/// The adversary analysis compares it (`analyze adversary`'s "uniform random offsets").
pub fn plan_vehicle_random(inp: &PlanInputs, seed: u64) -> Result<Plan, PlanError> {
    let states = orbit_states(inp)?;
    let random = match chaos::BoundingBox::of(&states) {
        Some(b) => chaos::uniform_random_points(&b, states.len(), seed),
        None => states,
    };
    plan_from_waypoints(inp, waypoints_of(inp, &random))
}

/// The orbit's states for the waypoints (iterates N0 .. N0 + waypoints).
fn orbit_states(inp: &PlanInputs) -> Result<Vec<State>, PlanError> {
    // Dispatch once, so the 10⁴–10⁵-step inner loop is monomorphised for the concrete map.
    let (init, first, count, bound) = (inp.initial, inp.transient, inp.waypoints, inp.bound);
    match &inp.map {
        MapKind::Ndmh(m) => chaos::orbit(m, init, first, count, bound),
        MapKind::Henon(m) => chaos::orbit(m, init, first, count, bound),
        MapKind::Lozi(m) => chaos::orbit(m, init, first, count, bound),
    }
    .map_err(|e| diverged(inp, e))
}

/// The waypoints of vehicles that share the map, transient, waypoint count and bound, their
/// orbits stepped in lockstep with [`chaos::iterate_batch`] (bit-identical to
/// [`chaos::orbit`]) and each state placed as it comes (no orbit is stored). `None` when they
/// do not share them or any orbit fails: the caller then plans them one by one, which gives
/// each vehicle its own exact error.
fn batch_waypoints(inputs: &[PlanInputs]) -> Option<Vec<Vec<Vector3<f64>>>> {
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
    let mut out: Vec<Vec<Vector3<f64>>> = inputs
        .iter()
        .map(|_| Vec::with_capacity(count + TRAJECTORY_SPARE))
        .collect();
    let place = |out: &mut [Vec<Vector3<f64>>], s: &[State]| {
        for ((o, st), inp) in out.iter_mut().zip(s).zip(inputs) {
            o.push(waypoint(inp, o.len(), st));
        }
    };
    chaos::iterate_batch(map, &mut states, n0, count as u64 - 1, bound, |_, s| {
        place(&mut out, s)
    })
    .ok()?;
    place(&mut out, &states);
    Some(out)
}

/// Plans a group of vehicles, in order: batched orbits when possible, one by one otherwise.
fn plan_batch(inputs: &[PlanInputs]) -> Vec<Result<Plan, PlanError>> {
    match batch_waypoints(inputs) {
        Some(waypoints) => inputs
            .iter()
            .zip(waypoints)
            .map(|(inp, w)| plan_from_waypoints(inp, w))
            .collect(),
        None => inputs.iter().map(plan_vehicle).collect(),
    }
}

/// Room left after a vehicle's waypoints for [`Trajectory::smooth_owned`]'s extra knots, so
/// that the waypoints' buffer becomes the trajectory's without a copy.
const TRAJECTORY_SPARE: usize = 2;

/// The plan of a vehicle whose waypoint positions are placed (their buffer becomes the
/// trajectory's).
fn plan_from_waypoints(inp: &PlanInputs, positions: Vec<Vector3<f64>>) -> Result<Plan, PlanError> {
    let held_yaw = match inp.yaw {
        YawMode::AlongTrack => held_headings(&positions),
        _ => Vec::new(),
    };
    let (trajectory, speed_bound) =
        time_path(inp, positions).map_err(|source| PlanError::Timing {
            vehicle: inp.vehicle_id,
            source,
        })?;
    Ok(Plan {
        vehicle_index: inp.vehicle_index,
        vehicle_id: inp.vehicle_id,
        legs: vec![Leg {
            t0: 0.0,
            j0: 0,
            flown: trajectory.waypoint_count(),
            trajectory,
            held_yaw,
        }],
        first_cycle: 0,
        yaw: inp.yaw,
        phase: inp.phase,
        steps: inp.stations.len(),
        closed: inp.closed,
        speed_bound,
    })
}

/// Position of waypoint `j`, from the orbit state at iterate N0 + j:
/// W[j] = P[s] + S·(q·E1[s] + x·E2[s]), s the station of waypoint j.
#[inline]
pub(crate) fn waypoint(inp: &PlanInputs, j: usize, s: &State) -> Vector3<f64> {
    let station = station_of(j, inp.phase, inp.stations.len(), inp.closed);
    let st = &inp.stations[station];
    st.position + (st.e1 * s[1] + st.e2 * s[0]) * (inp.scale * st.reach)
}

/// The waypoint positions of a vehicle from its orbit states (iterates N0 .. N0 + waypoints).
fn waypoints_of(inp: &PlanInputs, states: &[State]) -> Vec<Vector3<f64>> {
    let mut out = Vec::with_capacity(states.len() + TRAJECTORY_SPARE);
    out.extend(states.iter().enumerate().map(|(j, s)| waypoint(inp, j, s)));
    out
}

/// The trajectory through the waypoints in the mission's timing mode, with an upper bound of
/// its speed.
pub(crate) fn time_path(
    inp: &PlanInputs,
    positions: Vec<Vector3<f64>>,
) -> Result<(Trajectory, f64), TimingError> {
    match inp.timing.mode {
        TimingMode::Smooth => Ok((
            Trajectory::smooth_owned(positions, &inp.timing.limits)?,
            inp.timing.limits.max_speed,
        )),
        TimingMode::Paper => {
            // A rest-to-rest quintic peaks at 15/8 of its mean speed.
            let longest = positions
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .fold(0.0, f64::max);
            let t = Trajectory::paper_owned(positions, inp.timing.segment_duration)?;
            Ok((t, 1.875 * longest / inp.timing.segment_duration))
        }
    }
}

/// Heading of the last horizontal leg arriving at each waypoint (the first waypoint takes the
/// first leg's heading); legs shorter than 1 mm horizontally keep the previous heading.
pub(crate) fn held_headings(p: &[Vector3<f64>]) -> Vec<f64> {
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

/// Plans every vehicle of a validated mission; the first error (in vehicle order) is returned.
///
/// Same plans as [`plan_vehicle`] on each vehicle, bit for bit, but the orbits are stepped
/// [`BATCH`] vehicles at a time, the batches are spread over the available cores, and the
/// stations are placed once for the whole fleet.
pub fn plan_mission(m: &Mission) -> Result<Vec<Plan>, PlanError> {
    let stations = m.stations()?;
    plan_each(m, &stations).into_iter().collect()
}

/// Plans every vehicle of a mission with its stations (from [`Mission::stations`]), keeping
/// every vehicle's result: what `check` needs to report all the failures at once. Uses
/// [`default_threads`] threads.
pub fn plan_each(m: &Mission, stations: &[Station]) -> Vec<Result<Plan, PlanError>> {
    plan_fleet(m, stations, default_threads(m))
}

/// Map steps below which planning stays on the calling thread: starting a thread costs tens of
/// microseconds, a map step tens of nanoseconds.
const PARALLEL_MIN_STEPS: u64 = 1_000_000;

/// Threads [`plan_each`] uses for `m`: every available core when the fleet's orbits are long
/// enough to be worth it, otherwise 1.
pub fn default_threads(m: &Mission) -> usize {
    let per_vehicle = m.map.transient.saturating_add(m.map.waypoints as u64);
    let steps = per_vehicle.saturating_mul(m.vehicles.len() as u64);
    if steps < PARALLEL_MIN_STEPS {
        return 1;
    }
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// [`plan_each`] on up to `threads` threads (the caller's included; 0 counts as 1). The
/// results, in vehicle order, do not depend on `threads`: each batch's plans are bit-identical
/// to planning its vehicles alone. Batches are handed out as threads become free, so a core
/// busy with something else slows the fleet down less. A thread that cannot be started is
/// done without.
pub fn plan_fleet(
    m: &Mission,
    stations: &[Station],
    threads: usize,
) -> Vec<Result<Plan, PlanError>> {
    let n = m.vehicles.len();
    let threads = threads.clamp(1, n.max(1));
    // At least one batch per thread, none larger than BATCH.
    let size = BATCH.min(n.div_ceil(threads)).max(1);
    let batches: Vec<std::ops::Range<usize>> = (0..n)
        .step_by(size)
        .map(|start| start..(start + size).min(n))
        .collect();
    let plan_range = |r: &std::ops::Range<usize>| {
        let inputs: Vec<PlanInputs> = r
            .clone()
            .map(|i| PlanInputs::for_vehicle(m, stations, i))
            .collect();
        plan_batch(&inputs)
    };
    if threads == 1 || batches.len() < 2 {
        return batches.iter().flat_map(plan_range).collect();
    }
    let next = AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        loop {
            let b = next.fetch_add(1, Ordering::Relaxed);
            let Some(r) = batches.get(b) else { break };
            done.push((b, plan_range(r)));
        }
        done
    };
    let mut by_batch: Vec<Option<Vec<Result<Plan, PlanError>>>> =
        batches.iter().map(|_| None).collect();
    std::thread::scope(|scope| {
        let helpers: Vec<_> = (1..threads)
            .filter_map(|k| {
                std::thread::Builder::new()
                    .name(format!("plan-{k}"))
                    .spawn_scoped(scope, work)
                    .ok()
            })
            .collect();
        let mut done = work();
        for h in helpers {
            match h.join() {
                Ok(d) => done.extend(d),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        for (b, results) in done {
            by_batch[b] = Some(results);
        }
    });
    by_batch.into_iter().flatten().flatten().collect()
}

pub(crate) fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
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
                    assert!(q.waypoints().eq(alone.waypoints()), "{map}: vehicle {i}");
                    assert!(
                        q.waypoint_times().eq(alone.waypoint_times()),
                        "{map}: vehicle {i} timing"
                    );
                }
            }
        }
    }

    /// Bit-for-bit equality of two plans: waypoints, times and samples (including yaw).
    fn assert_same_plan(a: &Plan, b: &Plan, what: &str) {
        assert_eq!(a.vehicle_index, b.vehicle_index, "{what}");
        assert!(a.waypoints().eq(b.waypoints()), "{what}: waypoints");
        assert!(a.waypoint_times().eq(b.waypoint_times()), "{what}: times");
        for k in 0..=50 {
            let t = a.duration() * k as f64 / 50.0;
            assert_eq!(a.sample(t), b.sample(t), "{what}: sample at {t}");
        }
    }

    #[test]
    fn threads_do_not_change_the_plans() {
        // 2·BATCH + 3 vehicles: several batches per thread count, a partial one at the end.
        let mut m = fleet(2 * BATCH + 3, "", 300);
        m.stream.yaw = YawMode::AlongTrack;
        let stations = m.stations().expect("stations");
        let serial = plan_fleet(&m, &stations, 1);
        assert_eq!(serial.len(), m.vehicles.len());
        for threads in [2, 3, 7] {
            let par = plan_fleet(&m, &stations, threads);
            assert_eq!(par.len(), serial.len(), "{threads} threads");
            for (i, (a, b)) in serial.iter().zip(&par).enumerate() {
                let (a, b) = (a.as_ref().expect("plan"), b.as_ref().expect("plan"));
                assert_same_plan(a, b, &format!("vehicle {i}, {threads} threads"));
            }
        }
        // Vehicle 0 alone, to tie the fleet to the one-vehicle path too.
        let alone = plan_vehicle(&PlanInputs::for_vehicle(&m, &stations, 0)).expect("plan");
        assert_same_plan(serial[0].as_ref().expect("plan"), &alone, "vehicle 0 alone");
    }

    #[test]
    fn waypoints_are_rebuilt_from_the_trajectory() {
        let m = fleet(3, "", 200);
        let stations = m.stations().expect("stations");
        let inp = PlanInputs::for_vehicle(&m, &stations, 2);
        let states = match &inp.map {
            MapKind::Ndmh(map) => {
                chaos::orbit(map, inp.initial, inp.transient, inp.waypoints, inp.bound)
            }
            _ => unreachable!("the default map is NDMH"),
        }
        .expect("orbit");
        let plan = plan_vehicle(&inp).expect("plan");
        assert_eq!(plan.waypoint_count(), 60);
        assert_eq!(plan.waypoints().len(), 60);
        assert_eq!(plan.waypoint(60), None);
        for (j, (w, s)) in plan.waypoints().zip(&states).enumerate() {
            assert_eq!(w.j, j);
            assert_eq!(w.station, station_of(j, inp.phase, stations.len(), false));
            // Exactly the embedding of the orbit state, not an approximation.
            let st = &stations[w.station];
            assert_eq!(
                w.pos,
                st.position + (st.e1 * s[1] + st.e2 * s[0]) * inp.scale
            );
            assert_eq!(plan.waypoint(j), Some(w));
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
