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
    wall: Duration,
}

/// What the mission says of a vehicle: its guard rank and its plan.
#[derive(Debug, Clone)]
pub struct Known {
    /// Guard rank (see `GuardConfig::rank`).
    pub rank: u32,
    /// Its plan.
    pub plan: SharedTrajectory,
}

/// The tracks, and the mission's knowledge of each vehicle.
#[derive(Debug, Default)]
pub struct Neighbours {
    tracks: BTreeMap<SystemId, Track>,
    known: BTreeMap<SystemId, Known>,
    /// The vehicles this daemon flies: not each other's neighbours (see [`Self::flown_here`]).
    own: Vec<SystemId>,
    scratch: Vec<Neighbour>,
}

impl Neighbours {
    /// The vehicles flown by this daemon. They share one plan clock whose separation `check`
    /// verified, so the guard leaves them to it: measured on the tower mission flown by one
    /// daemon, its slowdowns among them were slips the plan was not checked for and made the
    /// closest approach worse (2.35 m → 1.95 m). Between companions, where the clocks are
    /// only as common as the start protocol makes them, it guards every pair.
    pub fn flown_here(&mut self, ids: Vec<SystemId>) {
        self.own = ids;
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
        let ned = Vector3::new(f64::from(g.vx), f64::from(g.vy), f64::from(g.vz)) / 100.0;
        self.tracks.insert(
            id,
            Track {
                at,
                vel_enu: frames::ned_to_enu(&ned),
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

    /// Lets vehicle `v` look at every other tracked system (its guard acts while it
    /// patrols).
    pub fn show(&mut self, wall: Duration, v: &mut VehicleMachine) {
        if v.state() != crate::vehicle::State::Patrol {
            v.observe_neighbours(&[]);
            return;
        }
        let me = v.sysid();
        let rate = v.clock().rate().max(1e-3);
        self.scratch.clear();
        for (id, t) in &self.tracks {
            if *id == me || self.own.contains(id) {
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
                age_s: wall.saturating_sub(t.wall).as_secs_f64() * rate,
                rank: known.map(|k| k.rank),
                plan: known.map(|k| k.plan.clone()),
            });
        }
        v.observe_neighbours(&self.scratch);
    }
}
