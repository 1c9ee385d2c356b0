//! [`Plan`]: one vehicle's patrol as a chain of legs, one per planned cycle, sampled on the
//! fleet's plan clock.
//!
//! A plan of one cycle (or of the legacy `waypoints`) is a single leg: one trajectory, exactly
//! as before cycles existed. A plan of several cycles is a leg per cycle, each a trajectory that
//! starts from the previous leg's position, velocity and acceleration at their shared waypoint
//! (the hand-over) and runs on through a few "ghost" waypoints to rest; only its part up to the
//! next hand-over is flown, unless it is the last leg, which is flown to its end.

use nalgebra::Vector3;

use crate::mission::{VehicleId, YawMode};
use crate::timing::{Kinematics, Trajectory};

use super::{station_of, wrap_angle, PlanSample, Waypoint, ALONG_TRACK_MIN_SPEED};

/// One cycle of a plan.
#[derive(Clone, Debug)]
pub(crate) struct Leg {
    /// Plan time of the trajectory's t = 0 (the hand-over from the previous leg), s.
    pub(crate) t0: f64,
    /// Plan waypoint index of the trajectory's first waypoint.
    pub(crate) j0: usize,
    /// Waypoints of the trajectory that are flown (the first included): up to the next leg's
    /// first, or all of them on the last leg.
    pub(crate) flown: usize,
    pub(crate) trajectory: Trajectory,
    /// `along_track`: the heading held when (nearly) stopped at each of the trajectory's
    /// waypoints, i.e. the direction of the last horizontal leg arriving there (else empty).
    pub(crate) held_yaw: Vec<f64>,
}

impl Leg {
    /// Plan time at which the flown part ends.
    pub(crate) fn t_end(&self) -> f64 {
        self.t0 + self.trajectory.waypoint_times()[self.flown - 1]
    }

    /// Time (on the leg's trajectory) and position, velocity and acceleration at its
    /// waypoint `i`: where a next leg handing over there starts.
    pub(crate) fn state_at(&self, i: usize) -> Option<(f64, Kinematics)> {
        let t = *self.trajectory.waypoint_times().get(i)?;
        let mut k = self.trajectory.sample(t);
        // Bit for bit the waypoint, not the spline's rounding of it.
        k.pos = self.trajectory.waypoint(i)?;
        Some((t, k))
    }
}

/// The patrol of one vehicle.
///
/// Compact, because a fleet's plans are large (SPEC §7 plans 10⁷ waypoints): the waypoints
/// live only in the trajectories, and [`Plan::waypoint`] rebuilds each one's index and station.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Position of the vehicle in the mission's list.
    pub vehicle_index: usize,
    pub vehicle_id: VehicleId,
    pub yaw: YawMode,
    /// The bounce sequence: [`station_of`]`(j, phase, steps, closed)`.
    pub(crate) phase: usize,
    pub(crate) steps: usize,
    pub(crate) closed: bool,
    /// The cycles, in time order; never empty.
    pub(crate) legs: Vec<Leg>,
    /// Cycle number of `legs[0]`: an endless patrol forgets the cycles long flown.
    pub(crate) first_cycle: usize,
    /// Upper bound of the speed along the trajectory (m/s), for the separation check.
    pub(crate) speed_bound: f64,
}

/// Where to start looking for `t` in [`Plan::sample_hinted`]: the leg and the trajectory's
/// piece found last time.
#[derive(Clone, Copy, Debug, Default)]
pub struct SampleHint {
    leg: usize,
    piece: usize,
}

impl Plan {
    /// Number of waypoints.
    pub fn waypoint_count(&self) -> usize {
        self.legs.last().map_or(0, |l| l.j0 + l.flown)
    }

    /// Number of cycles planned (those forgotten included).
    pub fn cycles(&self) -> usize {
        self.first_cycle + self.legs.len()
    }

    /// Plan time at which cycle `k` starts (its first waypoint), if planned and kept.
    pub fn cycle_start(&self, k: usize) -> Option<f64> {
        self.legs
            .get(k.checked_sub(self.first_cycle)?)
            .map(|l| l.t0)
    }

    /// The leg flying waypoint `j` (a hand-over waypoint belongs to the leg it starts).
    fn leg_of_waypoint(&self, j: usize) -> Option<&Leg> {
        let k = self.legs.partition_point(|l| l.j0 <= j).checked_sub(1)?;
        let leg = &self.legs[k];
        (j < leg.j0 + leg.flown).then_some(leg)
    }

    /// Position of waypoint `j`, bit for bit as planned.
    fn waypoint_pos(&self, j: usize) -> Option<Vector3<f64>> {
        let leg = self.leg_of_waypoint(j)?;
        leg.trajectory.waypoint(j - leg.j0)
    }

    /// Waypoint `j` (index, station, position); `None` past the last.
    pub fn waypoint(&self, j: usize) -> Option<Waypoint> {
        Some(Waypoint {
            j,
            station: self.station_of(j),
            pos: self.waypoint_pos(j)?,
        })
    }

    /// The waypoints, in order.
    pub fn waypoints(&self) -> impl ExactSizeIterator<Item = Waypoint> + '_ {
        (0..self.waypoint_count()).map(|j| Waypoint {
            j,
            station: self.station_of(j),
            pos: self.waypoint_pos(j).unwrap_or_else(Vector3::zeros),
        })
    }

    /// Plan time of waypoint `j`.
    pub fn waypoint_time(&self, j: usize) -> Option<f64> {
        let leg = self.leg_of_waypoint(j)?;
        Some(leg.t0 + leg.trajectory.waypoint_times()[j - leg.j0])
    }

    /// The plan time of every waypoint, in order.
    pub fn waypoint_times(&self) -> impl Iterator<Item = f64> + '_ {
        self.legs.iter().enumerate().flat_map(move |(k, l)| {
            let last = k + 1 == self.legs.len();
            let n = if last { l.flown } else { l.flown - 1 };
            l.trajectory.waypoint_times()[..n]
                .iter()
                .map(move |t| l.t0 + t)
        })
    }

    /// Contour station of waypoint `j`.
    fn station_of(&self, j: usize) -> usize {
        station_of(j, self.phase, self.steps, self.closed)
    }

    /// Duration of the patrol, s.
    pub fn duration(&self) -> f64 {
        self.legs.last().map_or(0.0, Leg::t_end)
    }

    /// Upper bound of the speed along the trajectory, m/s.
    pub fn speed_bound(&self) -> f64 {
        self.speed_bound
    }

    /// The leg flying plan time `t` (already clamped).
    fn leg_at(&self, t: f64) -> usize {
        self.legs
            .partition_point(|l| l.t0 <= t)
            .saturating_sub(1)
            .min(self.legs.len() - 1)
    }

    /// Position, velocity and acceleration at plan time `t` (clamped to `[0, duration]`).
    pub fn kinematics(&self, t: f64) -> Kinematics {
        let t = self.clamp(t);
        let leg = &self.legs[self.leg_at(t)];
        leg.trajectory.sample(t - leg.t0)
    }

    /// [`Plan::kinematics`]'s position, O(1) when `t` is in or next to the piece in `hint` (as
    /// when sampling at a fixed step).
    pub fn position_hinted(&self, t: f64, hint: &mut SampleHint) -> Vector3<f64> {
        let t = self.clamp(t);
        let fits = |k: usize| {
            self.legs
                .get(k)
                .is_some_and(|l| l.t0 <= t && (k + 1 == self.legs.len() || t < l.t_end()))
        };
        if !fits(hint.leg) {
            let k = if fits(hint.leg + 1) {
                hint.leg + 1
            } else {
                self.leg_at(t)
            };
            *hint = SampleHint { leg: k, piece: 0 };
        }
        let leg = &self.legs[hint.leg];
        leg.trajectory
            .sample_hinted(t - leg.t0, &mut hint.piece)
            .pos
    }

    fn clamp(&self, t: f64) -> f64 {
        if t > 0.0 {
            t.min(self.duration())
        } else {
            0.0
        }
    }

    /// Position, velocity, acceleration and yaw at `t` (clamped to `[0, duration]`).
    /// No allocation: binary searches and a polynomial evaluation.
    pub fn sample(&self, t: f64) -> PlanSample {
        let t = self.clamp(t);
        let leg = &self.legs[self.leg_at(t)];
        let local = t - leg.t0;
        let k = leg.trajectory.sample(local);
        let (seg, nearer) = self.waypoints_at(leg, local);
        let yaw = self.yaw_at(leg, &k, nearer);
        PlanSample {
            t,
            pos: k.pos,
            vel: k.vel,
            acc: k.acc,
            yaw,
            segment: leg.j0 + seg,
            waypoint: nearer,
            station: self.station_of(nearer),
        }
    }

    /// [`Plan::sample`]'s station alone, without the kinematics and the yaw: the status
    /// board asks it of every setpoint the daemon sends.
    pub fn station_at(&self, t: f64) -> usize {
        let t = self.clamp(t);
        let leg = &self.legs[self.leg_at(t)];
        let (_, nearer) = self.waypoints_at(leg, t - leg.t0);
        self.station_of(nearer)
    }

    /// At `local` s into `leg`: the segment flown (an index of the leg's waypoints) and the
    /// plan index of the nearer of its two waypoints.
    fn waypoints_at(&self, leg: &Leg, local: f64) -> (usize, usize) {
        let times = leg.trajectory.waypoint_times();
        let seg = leg
            .trajectory
            .segment_at(local)
            .min(leg.flown.saturating_sub(2));
        let (t0, t1) = (
            times.get(seg).copied().unwrap_or(0.0),
            times.get(seg + 1).copied().unwrap_or(0.0),
        );
        let nearer = if local - t0 <= t1 - local {
            seg
        } else {
            seg + 1
        };
        let nearer = (leg.j0 + nearer).min(self.waypoint_count().saturating_sub(1));
        (seg, nearer)
    }

    /// Yaw at kinematics `k` of `leg`, `nearer` the plan index of the nearer waypoint.
    fn yaw_at(&self, leg: &Leg, k: &Kinematics, nearer: usize) -> f64 {
        match self.yaw {
            YawMode::Fixed(y) => wrap_angle(y),
            YawMode::FaceAxis => {
                if k.pos.x.hypot(k.pos.y) > 1e-6 {
                    (-k.pos.y).atan2(-k.pos.x)
                } else {
                    // On the axis itself: look at the axis from the station instead.
                    let p = self.waypoint_pos(nearer).unwrap_or_else(Vector3::zeros);
                    (-p.y).atan2(-p.x)
                }
            }
            YawMode::AlongTrack => {
                if k.vel.x.hypot(k.vel.y) >= ALONG_TRACK_MIN_SPEED {
                    k.vel.y.atan2(k.vel.x)
                } else {
                    // Leaving waypoint `seg`: keep the heading we arrived with; arriving at
                    // `seg + 1`: keep the heading of this leg.
                    let local = nearer.saturating_sub(leg.j0);
                    leg.held_yaw.get(local).copied().unwrap_or(0.0)
                }
            }
        }
    }
}
