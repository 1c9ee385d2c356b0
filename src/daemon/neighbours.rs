//! Every vehicle's own position reports, as the fleet hears them: the neighbour tracks the
//! separation guard works from.
//!
//! A track is the latest GLOBAL_POSITION_INT of one system's autopilot (component 1): the
//! fleet's own vehicles and every other one whose reports reach the daemon (forwarded over
//! the ground-station network by the other companions, mavlink-router or MAVProxy). Tracks
//! are geodetic; each observing vehicle places them in its own mission frame. They are never
//! dropped: a stale one only grows more uncertain.

use std::cmp::Ordering;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

use crate::geo::PlacedPoint;
use crate::vehicle::frames::{self, GeoPoint};
use crate::vehicle::{Neighbour, SharedTrajectory, SystemId, VehicleMachine};

/// One system's latest report.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Track {
    at: PlacedPoint,
    vel_enu: Vector3<f64>,
    /// Acceleration from the velocities of its last two reports (zero when unknown).
    acc_enu: Vector3<f64>,
    /// The report's own `time_boot_ms` (the sender's clock, which the acceleration is over).
    boot_ms: u32,
    wall: Duration,
}

/// Two reports this far apart (the sender's s) or closer give an acceleration: nearer ones
/// are duplicates (one report over two links), farther ones are too old to say what it does
/// now.
const ACC_DT_MIN_S: f64 = 0.02;
const ACC_DT_MAX_S: f64 = 1.0;
/// An estimate above this is noise or a collision, not a manoeuvre (m/s²).
const ACC_MAX_MPS2: f64 = 5.0;

/// What the mission says of a vehicle: its guard priority and its plan.
#[derive(Debug, Clone)]
pub struct Known {
    /// Guard priority (see `GuardConfig::priority`).
    pub priority: u8,
    /// Its plan.
    pub plan: SharedTrajectory,
}

/// Two of this daemon's vehicles whose plan clocks differ by no more than this (s) fly the
/// plan `check` verified; the common start puts them within a few ms of each other.
pub const SHARED_CLOCK_S: f64 = 0.25;

/// A plan clock as an ordered key (plan clocks are finite).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Clock(f64);

impl Eq for Clock {}

impl PartialOrd for Clock {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Clock {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Clocks this much inside the [`SHARED_CLOCK_S`] window are shared whatever the rounding of
/// the exact test (s): the window's inside is skipped without looking at it.
const CLOCK_EPS_S: f64 = 1e-6;

/// The tracks, and the mission's knowledge of each vehicle.
///
/// Which tracks a vehicle's guard looks at is the broad phase of the fleet's separation:
/// every tracked system except the vehicles flown here on this vehicle's plan clock. Those
/// are found without visiting the others: the own vehicles are kept ordered by plan clock,
/// so a vehicle patrolling with the fleet visits only the few off its clock (a fleet on one
/// clock: none), the companions' vehicles and the own vehicles not patrolling. Looking at
/// every track on every tick made the guard O(N) per setpoint, O(N²) per period.
#[derive(Debug, Default)]
pub struct Neighbours {
    tracks: BTreeMap<SystemId, Track>,
    known: BTreeMap<SystemId, Known>,
    /// The vehicles this daemon flies, with their plan clocks while they patrol (see
    /// [`Self::flown_here`]).
    own: BTreeMap<SystemId, Option<f64>>,
    /// The own vehicles patrolling, by plan clock.
    by_clock: BTreeSet<(Clock, SystemId)>,
    /// The own vehicles not patrolling.
    unclocked: BTreeSet<SystemId>,
    /// The tracked systems not flown here.
    foreign: BTreeSet<SystemId>,
    scratch_ids: Vec<SystemId>,
    scratch: Vec<Neighbour>,
}

impl Neighbours {
    /// The vehicles flown by this daemon. While two of them patrol on one plan clock (within
    /// [`SHARED_CLOCK_S`]) the separation `check` verified holds and the guard leaves them
    /// to it: measured on the tower mission flown by one daemon, guarding those pairs too made
    /// slips the plan was not checked for and the closest approach worse (2.35 m → 1.95 m).
    /// Once one of them is off that clock (paused, held, taken over, rejoined late, or not
    /// patrolling) the pair is guarded as companions' pairs always are.
    pub fn flown_here(&mut self, ids: Vec<SystemId>) {
        self.own = ids.into_iter().map(|id| (id, None)).collect();
        self.by_clock.clear();
        self.unclocked = self.own.keys().copied().collect();
        self.foreign = self
            .tracks
            .keys()
            .filter(|id| !self.own.contains_key(id))
            .copied()
            .collect();
    }

    /// Notes an own vehicle's plan clock after its tick (`None`: not patrolling).
    pub fn note_clock(&mut self, id: SystemId, plan_t: Option<f64>) {
        let Some(t) = self.own.get_mut(&id) else {
            return;
        };
        // A clock that is not finite cannot be on anyone's (the exact test says so too).
        let plan_t = plan_t.filter(|t| t.is_finite());
        if *t == plan_t {
            return;
        }
        match std::mem::replace(t, plan_t) {
            Some(old) => self.by_clock.remove(&(Clock(old), id)),
            None => self.unclocked.remove(&id),
        };
        match plan_t {
            Some(new) => self.by_clock.insert((Clock(new), id)),
            None => self.unclocked.insert(id),
        };
    }

    /// Whether `other` is one of ours flying on the same plan clock as `me` at `my_t`.
    fn on_shared_clock(&self, my_t: f64, other: SystemId) -> bool {
        matches!(self.own.get(&other), Some(Some(t)) if (t - my_t).abs() <= SHARED_CLOCK_S)
    }

    /// Adds what the mission says of vehicle `id` (the plan its own daemon flies).
    pub fn know(&mut self, id: SystemId, known: Known) {
        self.known.insert(id, known);
    }

    /// Feeds a position report of system `id`'s autopilot; other messages are ignored.
    pub fn observe(&mut self, wall: Duration, id: SystemId, msg: &mav::MavMessage) {
        let mav::MavMessage::GLOBAL_POSITION_INT(g) = msg else {
            return;
        };
        let at = GeoPoint {
            lat_deg: f64::from(g.lat) / 1e7,
            lon_deg: f64::from(g.lon) / 1e7,
            alt_m: f64::from(g.alt) / 1000.0,
        };
        if !(at.lat_deg.abs() <= 90.0 && at.lon_deg.abs() <= 180.0) || (g.lat, g.lon) == (0, 0) {
            return;
        }
        let at = PlacedPoint::new(at);
        let ned = Vector3::new(f64::from(g.vx), f64::from(g.vy), f64::from(g.vz)) / 100.0;
        let vel_enu = frames::ned_to_enu(&ned);
        let acc_enu = match self.tracks.get(&id) {
            Some(prev) => {
                let dt = f64::from(g.time_boot_ms.wrapping_sub(prev.boot_ms) as i32) / 1000.0;
                if dt.abs() < ACC_DT_MIN_S {
                    prev.acc_enu
                } else if (ACC_DT_MIN_S..=ACC_DT_MAX_S).contains(&dt) {
                    let a = (vel_enu - prev.vel_enu) / dt;
                    a.cap_magnitude(ACC_MAX_MPS2)
                } else {
                    Vector3::zeros()
                }
            }
            None => Vector3::zeros(),
        };
        if !self.own.contains_key(&id) {
            self.foreign.insert(id);
        }
        self.tracks.insert(
            id,
            Track {
                at,
                vel_enu,
                acc_enu,
                boot_ms: g.time_boot_ms,
                wall,
            },
        );
    }

    /// Number of systems tracked.
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// Whether no system is tracked.
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// The systems whose tracks vehicle `me`, at plan clock `my_t` (NaN: not patrolling),
    /// guards against, in system id order: every tracked one but itself and the own vehicles
    /// on its plan clock. The same as testing every track with [`Self::on_shared_clock`],
    /// without visiting the own vehicles well inside the clock window.
    fn guarded(&self, me: SystemId, my_t: f64, out: &mut Vec<SystemId>) {
        out.clear();
        if !my_t.is_finite() {
            out.extend(self.tracks.keys().filter(|&&id| id != me));
            return;
        }
        let tracked = |id: &&SystemId| **id != me && self.tracks.contains_key(id);
        out.extend(self.foreign.iter().filter(tracked));
        out.extend(self.unclocked.iter().filter(tracked));
        let eps = CLOCK_EPS_S.max(my_t.abs() * 1e-12);
        let inner = (
            Clock(my_t - SHARED_CLOCK_S + eps),
            Clock(my_t + SHARED_CLOCK_S - eps),
        );
        let off_clock = |&&(_, id): &&(Clock, SystemId)| !self.on_shared_clock(my_t, id);
        let below = self.by_clock.range(..(inner.0, SystemId(0)));
        let above = self.by_clock.range((inner.1, SystemId(u8::MAX))..);
        let ids = below.chain(above).filter(off_clock).map(|&(_, id)| id);
        out.extend(ids.filter(|id| id != &me && self.tracks.contains_key(id)));
        out.sort_unstable();
    }

    /// Lets vehicle `v` look at the tracked systems it guards against (its guard acts while
    /// it patrols or flies a transit).
    pub fn show(&mut self, wall: Duration, v: &mut VehicleMachine) {
        use crate::vehicle::State;
        if !matches!(v.state(), State::Patrol | State::Transit) {
            v.observe_neighbours(&[]);
            return;
        }
        let me = v.sysid();
        // Off the plan (a transit) no clock is shared: every pair is guarded.
        let my_t = if v.state() == State::Patrol {
            v.plan_time()
        } else {
            f64::NAN
        };
        let rate = v.clock().rate().max(1e-3);
        let mut ids = std::mem::take(&mut self.scratch_ids);
        self.guarded(me, my_t, &mut ids);
        self.scratch.clear();
        let placer = v.placer();
        for id in &ids {
            let (Some(t), Some(placer)) = (self.tracks.get(id), &placer) else {
                continue;
            };
            let Some(pos) = placer.place(&t.at) else {
                continue;
            };
            let known = self.known.get(id);
            self.scratch.push(Neighbour {
                sysid: *id,
                pos,
                vel: t.vel_enu,
                acc: t.acc_enu,
                age_s: wall.saturating_sub(t.wall).as_secs_f64() * rate,
                priority: known.map(|k| k.priority),
                plan: known.map(|k| k.plan.clone()),
            });
        }
        self.scratch_ids = ids;
        v.observe_neighbours(&self.scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn own_vehicles_are_left_to_check_only_while_their_plan_clocks_agree() {
        let mut n = Neighbours::default();
        n.flown_here(vec![SystemId(1), SystemId(2)]);
        // Not patrolling (transit, paused out of Patrol, taken over): guarded.
        assert!(!n.on_shared_clock(30.0, SystemId(2)));
        n.note_clock(SystemId(2), Some(30.1));
        assert!(n.on_shared_clock(30.0, SystemId(2)));
        // Paused for a while, or slowed by the guard: its clock fell behind.
        n.note_clock(SystemId(2), Some(29.0));
        assert!(!n.on_shared_clock(30.0, SystemId(2)));
        n.note_clock(SystemId(2), None);
        assert!(!n.on_shared_clock(30.0, SystemId(2)));
        // A companion's vehicle (not flown here) is always guarded.
        n.note_clock(SystemId(3), Some(30.0));
        assert!(!n.on_shared_clock(30.0, SystemId(3)));
    }

    proptest! {
        /// The broad phase (own vehicles ordered by plan clock) finds exactly the tracks
        /// that testing every one finds, on random fleets: own vehicles patrolling on, near
        /// and off the observer's clock (right at the window's edges too) or not at all,
        /// companions' vehicles, untracked vehicles.
        #[test]
        fn broad_phase_equals_brute_force(
            own in proptest::collection::vec(
                (proptest::option::of(0u8..5), -1.0..1.0f64, proptest::bool::ANY), 1..60),
            foreign in proptest::collection::btree_set(100u8..=255, 0..20),
            me in 0usize..60,
            my_t in proptest::prop_oneof![
                Just(f64::NAN),
                0.0..3600.0f64,
            ],
        ) {
            let mut n = Neighbours::default();
            let ids: Vec<SystemId> = (1..=own.len() as u8).map(SystemId).collect();
            n.flown_here(ids.clone());
            let t0 = if my_t.is_finite() { my_t } else { 30.0 };
            for (id, (kind, x, tracked)) in ids.iter().zip(&own) {
                // Kinds: on the clock, at either edge of the window (either side of it by
                // an ulp), off it, or not patrolling.
                let t = kind.map(|k| match k {
                    0 => t0 + x * 0.2,
                    1 => t0 + SHARED_CLOCK_S,
                    2 => t0 - SHARED_CLOCK_S,
                    3 => f64::from_bits((t0 + SHARED_CLOCK_S).to_bits() + 1),
                    _ => t0 + x * 10.0,
                });
                n.note_clock(*id, Some(t0 + 99.0));
                n.note_clock(*id, t);
                if *tracked {
                    n.observe(Duration::ZERO, *id, &report(1000, 0));
                }
            }
            for id in &foreign {
                n.observe(Duration::ZERO, SystemId(*id), &report(1000, 0));
            }
            let me = ids.get(me).copied().unwrap_or(SystemId(255));
            let brute: Vec<SystemId> = n
                .tracks
                .keys()
                .filter(|&&id| id != me && !n.on_shared_clock(my_t, id))
                .copied()
                .collect();
            let mut fast = Vec::new();
            n.guarded(me, my_t, &mut fast);
            prop_assert_eq!(fast, brute);
        }
    }

    fn report(boot_ms: u32, vx_cm: i16) -> mav::MavMessage {
        mav::MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
            time_boot_ms: boot_ms,
            lat: 473_977_420,
            lon: 85_455_940,
            alt: 500_000,
            vx: vx_cm,
            ..Default::default()
        })
    }

    fn acc(n: &Neighbours) -> Vector3<f64> {
        n.tracks[&SystemId(2)].acc_enu
    }

    #[test]
    fn a_track_knows_its_acceleration_from_its_last_two_reports() {
        let mut n = Neighbours::default();
        let id = SystemId(2);
        n.observe(Duration::ZERO, id, &report(10_000, 0));
        assert_eq!(acc(&n), Vector3::zeros());
        // North (NED x) 0 → 0.4 m/s in 0.2 s: 2 m/s² north, which is ENU y.
        n.observe(Duration::from_millis(200), id, &report(10_200, 40));
        assert!(
            (acc(&n) - Vector3::new(0.0, 2.0, 0.0)).norm() < 1e-9,
            "{}",
            acc(&n)
        );
        // The same report again (a second link): the estimate is kept.
        n.observe(Duration::from_millis(210), id, &report(10_200, 40));
        assert!((acc(&n).y - 2.0).abs() < 1e-9);
        // A report after a gap of two seconds says nothing of the acceleration now.
        n.observe(Duration::from_millis(2300), id, &report(12_300, 40));
        assert_eq!(acc(&n), Vector3::zeros());
        // A jump of 20 m/s in 0.1 s is capped.
        n.observe(Duration::from_millis(2400), id, &report(12_400, 2040));
        assert!((acc(&n).norm() - ACC_MAX_MPS2).abs() < 1e-9);
    }
}
