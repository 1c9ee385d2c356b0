//! Every vehicle's own position reports, as the fleet hears them: the neighbour tracks the
//! separation guard works from.
//!
//! A track is the latest GLOBAL_POSITION_INT of one system's autopilot (component 1): the
//! fleet's own vehicles and every other one whose reports reach the daemon (forwarded over
//! the ground-station network by the other companions, mavlink-router or MAVProxy). Tracks
//! are geodetic; each observing vehicle places them in its own mission frame. They are never
//! dropped: a stale one only grows more uncertain.
//!
//! Each vehicle looks only at the tracks a broad phase says can reach its guard before the
//! broad phase looks again: every [`LOOK_AGAIN_S`] of the vehicle's time (and at once when its
//! state changes or a new system is heard) the tracks within
//! [`VehicleMachine::guard_reach`] of it, on distances in one level frame kept for the whole
//! fleet. So a tick costs the pairs that can meet, not the size of the fleet: in a fleet
//! spread along a contour, a handful, however many fly.

use std::collections::BTreeMap;
use std::time::Duration;

use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

use crate::geo::LocalLevelFrame;
use crate::vehicle::frames::{self, GeoPoint};
use crate::vehicle::{Neighbour, SharedTrajectory, State, SystemId, VehicleMachine};

/// One system's latest report.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Track {
    at: GeoPoint,
    /// `at` in the fleet's level frame (see [`Neighbours::level`]), for the broad phase.
    level: Vector3<f64>,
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

/// How often (the vehicle's s) the broad phase chooses again the tracks a vehicle looks at.
pub const LOOK_AGAIN_S: f64 = 0.25;
/// Added to the broad phase's reach (m): its distances are between reported global
/// positions in one level frame, the guard's between a placed report and the vehicle's own
/// fix in its mission frame (another message, another origin).
const BROAD_SLACK_M: f64 = 3.0;

/// A table by system id: one slot for each of the 256, so that every look-up of a tick is an
/// index, not a search.
#[derive(Debug, Clone)]
struct ById<T> {
    slots: Vec<Option<T>>,
    len: usize,
}

impl<T> Default for ById<T> {
    fn default() -> Self {
        Self {
            slots: Vec::new(),
            len: 0,
        }
    }
}

impl<T> ById<T> {
    fn get(&self, id: SystemId) -> Option<&T> {
        self.slots.get(usize::from(id.0))?.as_ref()
    }

    fn get_mut(&mut self, id: SystemId) -> Option<&mut T> {
        self.slots.get_mut(usize::from(id.0))?.as_mut()
    }

    /// Sets `id`'s entry; `true` if it had none.
    fn insert(&mut self, id: SystemId, value: T) -> bool {
        let i = usize::from(id.0);
        if self.slots.len() <= i {
            self.slots.resize_with(i + 1, || None);
        }
        let new = self.slots[i].replace(value).is_none();
        self.len += usize::from(new);
        new
    }

    fn iter(&self) -> impl Iterator<Item = (SystemId, &T)> + '_ {
        self.slots
            .iter()
            .enumerate()
            .filter_map(|(i, v)| Some((SystemId(i as u8), v.as_ref()?)))
    }
}

impl<T> FromIterator<(SystemId, T)> for ById<T> {
    fn from_iter<I: IntoIterator<Item = (SystemId, T)>>(iter: I) -> Self {
        let mut t = Self::default();
        for (id, v) in iter {
            t.insert(id, v);
        }
        t
    }
}

/// The tracks one vehicle looks at, until it is time to choose again.
#[derive(Debug, Clone)]
struct Near {
    ids: Vec<SystemId>,
    until: Duration,
    state: State,
    generation: u64,
}

/// What the guard's looks cost, counted since the start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LookCounts {
    /// Tracks a vehicle's tick looked at (pairs evaluated), over all ticks of vehicles that
    /// patrol or fly a transit.
    pub pairs: u64,
    /// Those ticks.
    pub ticks: u64,
    /// Broad-phase choices made.
    pub scans: u64,
    /// Tracks those choices went through.
    pub scanned: u64,
}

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

/// The tracks, and the mission's knowledge of each vehicle.
#[derive(Debug, Default)]
pub struct Neighbours {
    tracks: ById<Track>,
    known: BTreeMap<SystemId, Known>,
    /// The vehicles this daemon flies, with their plan clocks while they patrol (see
    /// [`Self::flown_here`]).
    own: ById<Option<f64>>,
    scratch: Vec<Neighbour>,
    /// The level frame of the broad phase: at the first report heard.
    level: Option<LocalLevelFrame>,
    near: BTreeMap<SystemId, Near>,
    /// Bumped when a system is first heard or a plan changes: every vehicle chooses again.
    generation: u64,
    counts: LookCounts,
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
    }

    /// Notes an own vehicle's plan clock after its tick (`None`: not patrolling).
    pub fn note_clock(&mut self, id: SystemId, plan_t: Option<f64>) {
        if let Some(t) = self.own.get_mut(id) {
            *t = plan_t;
        }
    }

    /// Whether `other` is one of ours flying on the same plan clock as `me` at `my_t`.
    fn on_shared_clock(&self, my_t: f64, other: SystemId) -> bool {
        matches!(self.own.get(other), Some(Some(t)) if (t - my_t).abs() <= SHARED_CLOCK_S)
    }

    /// Adds what the mission says of vehicle `id` (the plan its own daemon flies).
    pub fn know(&mut self, id: SystemId, known: Known) {
        self.known.insert(id, known);
    }

    /// A re-plan gave vehicle `id` a new plan: the guard predicts it by that one from now on
    /// (and an endless patrol's old plans are no longer held, so their planner thread ends).
    pub fn replanned(&mut self, id: SystemId, plan: SharedTrajectory) {
        if let Some(k) = self.known.get_mut(&id) {
            k.plan = plan;
        }
        self.generation += 1;
    }

    /// What the looks have cost so far.
    pub fn look_counts(&self) -> LookCounts {
        self.counts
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
        let ned = Vector3::new(f64::from(g.vx), f64::from(g.vy), f64::from(g.vz)) / 100.0;
        let vel_enu = frames::ned_to_enu(&ned);
        let acc_enu = match self.tracks.get(id) {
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
        let level = self.level.get_or_insert_with(|| LocalLevelFrame::new(at));
        let level = level.geodetic_to_enu(at);
        let track = Track {
            at,
            level,
            vel_enu,
            acc_enu,
            boot_ms: g.time_boot_ms,
            wall,
        };
        if self.tracks.insert(id, track) {
            self.generation += 1;
        }
    }

    /// Number of systems tracked.
    pub fn len(&self) -> usize {
        self.tracks.len
    }

    /// Whether no system is tracked.
    pub fn is_empty(&self) -> bool {
        self.tracks.len == 0
    }

    /// Every tracked system's last reported place and its age (wall s), for the live view.
    pub fn heard(&self, wall: Duration) -> impl Iterator<Item = (SystemId, GeoPoint, f64)> + '_ {
        self.tracks
            .iter()
            .map(move |(id, t)| (id, t.at, wall.saturating_sub(t.wall).as_secs_f64()))
    }

    /// Lets vehicle `v` look at the tracked systems the broad phase chose for it (its guard
    /// acts while it patrols or flies a transit).
    pub fn show(&mut self, wall: Duration, v: &mut VehicleMachine) {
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
        let ids = self.choose(wall, v);
        self.counts.ticks += 1;
        self.counts.pairs += ids.len() as u64;
        self.scratch.clear();
        for &id in &ids {
            if self.on_shared_clock(my_t, id) {
                continue;
            }
            let Some(t) = self.tracks.get(id) else {
                continue;
            };
            let Some(pos) = v.place(&t.at) else {
                continue;
            };
            let known = self.known.get(&id);
            self.scratch.push(Neighbour {
                sysid: id,
                pos,
                vel: t.vel_enu,
                acc: t.acc_enu,
                age_s: wall.saturating_sub(t.wall).as_secs_f64() * rate,
                priority: known.map(|k| k.priority),
                plan: known.map(|k| k.plan.clone()),
            });
        }
        if let Some(near) = self.near.get_mut(&me) {
            near.ids = ids;
        }
        v.observe_neighbours(&self.scratch);
    }

    /// The tracks `v` looks at now: those the broad phase chose, chosen again when
    /// [`LOOK_AGAIN_S`] of its time has passed, its state changed or the generation moved on.
    /// Without its own report every other track is chosen.
    fn choose(&mut self, wall: Duration, v: &VehicleMachine) -> Vec<SystemId> {
        let me = v.sysid();
        if let Some(near) = self.near.get_mut(&me) {
            if wall < near.until && near.state == v.state() && near.generation == self.generation {
                return std::mem::take(&mut near.ids);
            }
        }
        self.counts.scans += 1;
        self.counts.scanned += self.tracks.len as u64;
        let rate = v.clock().rate().max(1e-3);
        let own = self.tracks.get(me);
        let reach = own.map(|o| (o, v.guard_reach(o.vel_enu.norm(), LOOK_AGAIN_S)));
        let ids: Vec<SystemId> = self
            .tracks
            .iter()
            .filter(|(id, t)| {
                *id != me
                    && reach.is_none_or(|(o, reach)| {
                        let age_s = wall.saturating_sub(t.wall).as_secs_f64() * rate;
                        let r = reach.of(t.vel_enu.norm(), age_s) + BROAD_SLACK_M;
                        (t.level - o.level).norm_squared() <= r * r
                    })
            })
            .map(|(id, _)| id)
            .collect();
        self.near.insert(
            me,
            Near {
                ids: Vec::new(),
                until: wall + Duration::from_secs_f64(LOOK_AGAIN_S / rate),
                state: v.state(),
                generation: self.generation,
            },
        );
        ids
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        n.tracks
            .get(SystemId(2))
            .map_or_else(Vector3::zeros, |t| t.acc_enu)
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
