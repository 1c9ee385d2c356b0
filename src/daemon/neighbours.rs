//! Every vehicle's own position reports, as the fleet hears them: the neighbour tracks the
//! separation guard works from.
//!
//! A track is the latest GLOBAL_POSITION_INT of one system's autopilot (component 1): the
//! fleet's own vehicles and every other one whose reports reach the daemon (forwarded over
//! the ground-station network by the other companions, mavlink-router or MAVProxy). Tracks
//! are geodetic; each observing vehicle places them in its own mission frame. They are never
//! dropped: a stale one only grows more uncertain.

use std::collections::BTreeMap;
use std::time::Duration;

use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

use crate::vehicle::frames::{self, GeoPoint};
use crate::vehicle::{Neighbour, SharedTrajectory, SystemId, VehicleMachine};

/// One system's latest report.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Track {
    at: GeoPoint,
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

/// The tracks, and the mission's knowledge of each vehicle.
#[derive(Debug, Default)]
pub struct Neighbours {
    tracks: BTreeMap<SystemId, Track>,
    known: BTreeMap<SystemId, Known>,
    /// The vehicles this daemon flies, with their plan clocks while they patrol (see
    /// [`Self::flown_here`]).
    own: BTreeMap<SystemId, Option<f64>>,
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
    }

    /// Notes an own vehicle's plan clock after its tick (`None`: not patrolling).
    pub fn note_clock(&mut self, id: SystemId, plan_t: Option<f64>) {
        if let Some(t) = self.own.get_mut(&id) {
            *t = plan_t;
        }
    }

    /// Whether `other` is one of ours flying on the same plan clock as `me` at `my_t`.
    fn on_shared_clock(&self, my_t: f64, other: SystemId) -> bool {
        matches!(self.own.get(&other), Some(Some(t)) if (t - my_t).abs() <= SHARED_CLOCK_S)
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

    /// Every tracked system's last reported place and its age (wall s), for the live view.
    pub fn heard(&self, wall: Duration) -> impl Iterator<Item = (SystemId, GeoPoint, f64)> + '_ {
        self.tracks
            .iter()
            .map(move |(id, t)| (*id, t.at, wall.saturating_sub(t.wall).as_secs_f64()))
    }

    /// Lets vehicle `v` look at every other tracked system (its guard acts while it
    /// patrols or flies a transit).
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
        self.scratch.clear();
        for (id, t) in &self.tracks {
            if *id == me || self.on_shared_clock(my_t, *id) {
                continue;
            }
            let Some(pos) = v.place(&t.at) else {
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
        v.observe_neighbours(&self.scratch);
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
