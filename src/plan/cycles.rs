//! Patrols of many cycles: every bounce cycle's map states chosen by a deterministic candidate
//! search, so that the fleet keeps its separation cycle after cycle (issue 23).
//!
//! The chaotic offsets keep vehicles apart where the bounce makes them pass; over many passes
//! two orbits eventually bring two vehicles together. So each cycle is planned on its own,
//! vehicle by vehicle in fleet order, and checked against everything already planned before it
//! is accepted:
//! - **Candidates.** Candidate 0 of vehicle v in cycle k continues v's orbit (the plan the map
//!   alone would give). Candidate c ≥ 1 takes the orbit's state [`PREROLL`] iterates before the
//!   cycle, moves it by a small δ drawn from a ChaCha8 stream seeded by (`map.search_seed`, k,
//!   v, c) and iterates it back to the cycle's start: a state on the attractor at the right
//!   iterate of the non-autonomous map, decorrelated from candidate 0 (δ grows e^{λ·PREROLL}).
//!   Every companion of a fleet derives the same candidates from the mission, so all compute
//!   the same cycle k + 1 without talking.
//! - **Hand-over.** Cycle k's trajectory starts from the position, velocity and acceleration
//!   that cycle k − 1's has at their shared waypoint ([`Trajectory::smooth_from`]): C² by
//!   construction. It runs on through [`GHOSTS`] waypoints of its own orbit to rest, so that it
//!   arrives at the next hand-over moving as the patrol does, and so that, if the next cycle
//!   cannot be planned, the vehicle can fly on to a stop on a path that was checked.
//! - **Checks.** A candidate leg (its ghost tail included) is sampled on the fleet clock and
//!   compared with every other vehicle's plan so far (its last leg's tail included): closest
//!   approach on one clock ≥ `min_separation` + [`FLOWN_ALLOWANCE_M`] (cycle 0: `min_separation`,
//!   as a one-cycle mission), inside the geofence, and, preferred, ≥ `min_separation` with the
//!   clocks up to ±`timing_slip` apart. Every instant of every pair is checked by whichever of
//!   its two legs was accepted later.
//! - **Bound.** At most [`DEFAULT_CANDIDATES`] candidates per vehicle and cycle; if none passes,
//!   the search fails with the reason and the fleet does not fly that cycle.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::chaos::{self, State};
use crate::contour::Station;
use crate::mission::{Cycles, Mission, Rekey, TimingMode, VehicleId};
use crate::timing::{Kinematics, TimingError, Trajectory};

use super::{held_headings, Leg, Plan, PlanError, PlanInputs, YawMode, FLOWN_ALLOWANCE_M};

/// Candidates tried per vehicle and cycle before the search gives up.
pub const DEFAULT_CANDIDATES: usize = 64;
/// Waypoints of a leg's orbit past its cycle: its path to rest, and what shapes its arrival at
/// the next hand-over.
pub const GHOSTS: usize = 4;
/// Iterates between a candidate's perturbed state and its cycle's first waypoint.
pub const PREROLL: usize = 40;
/// Candidates that keep the one-clock allowance among which the best slipped-clock margin is
/// chosen, when none keeps `min_separation` with slipped clocks too.
pub const SLIP_PATIENCE: usize = 12;
/// How far (a fraction of the fleet's mean cycle) a vehicle's hand-over may drift from its
/// place on the fleet's cycle clock. Each vehicle's cycles last a little longer or shorter
/// than the others' (their offsets make their paths longer or shorter); left alone the
/// differences add up, so that after enough cycles a vehicle catches up with the one ahead
/// of it on a loop (seen: a ring of 100 overtaking in its second cycle) and the spacing the
/// phases set is lost. Preferring candidates whose hand-over stays near
/// `first hand-over + k · mean cycle` holds every vehicle to it.
pub const DRIFT_MAX: f64 = 0.01;
/// The cycle that sets the fleet's cycle clock: the first that starts moving (cycle 0 starts
/// from rest and is shorter).
const CLOCK_CYCLE: usize = 1;
/// Times a cycle is searched again, the vehicles that failed choosing first.
pub const ATTEMPTS: usize = 4;
/// Size of a candidate's perturbation, map units per coordinate.
const DELTA: f64 = 1e-3;

/// Closest approach of a cycle.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Approach {
    /// Metres.
    pub distance: f64,
    /// Vehicle indices.
    pub a: usize,
    pub b: usize,
    /// Plan time (of vehicle `a`), s.
    pub t: f64,
}

/// What the search did for one cycle.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CycleReport {
    pub cycle: usize,
    /// Candidates tried over the fleet, and by the vehicle that needed most.
    pub tried: usize,
    pub most: usize,
    /// Closest approach of the cycle's new legs to everything planned, on one clock.
    pub one_clock: Option<Approach>,
    /// The same with clocks up to ±`timing_slip` apart (`None` when the slip is 0).
    pub slip: Option<Approach>,
    /// Plan time span of the cycle, s (first start to last hand-over over the fleet).
    pub start: f64,
    pub end: f64,
}

/// Why a cycle could not be planned.
#[derive(Debug, thiserror::Error)]
pub enum CycleError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(
        "cycle {cycle}: no candidate of vehicle {vehicle} keeps the separation ({tried} tried): \
         the best came {best:.2} m from vehicle {other} at t = {t:.1} s, needs {needed:.2} m"
    )]
    NoCandidate {
        cycle: usize,
        vehicle: VehicleId,
        tried: usize,
        best: f64,
        other: VehicleId,
        t: f64,
        needed: f64,
    },
    #[error("cycle {cycle}: every candidate of vehicle {vehicle} leaves the geofence or cannot be timed ({tried} tried): {last}")]
    NoFeasible {
        cycle: usize,
        vehicle: VehicleId,
        tried: usize,
        last: String,
    },
}

/// One vehicle's patrol so far and the orbit of its last leg.
#[derive(Clone, Debug)]
struct Patrol {
    plan: Plan,
    /// Orbit states of the last leg's trajectory waypoints: `orbit[i]` is iterate
    /// `orbit_n + i`.
    orbit: Vec<State>,
    orbit_n: u64,
}

/// A candidate leg before it is accepted.
struct Candidate {
    leg: Leg,
    orbit: Vec<State>,
    orbit_n: u64,
}

/// The search over a mission's cycles; [`CyclePlanner::next_cycle`] plans one more cycle.
#[derive(Clone, Debug)]
pub struct CyclePlanner {
    m: Mission,
    stations: Vec<Station>,
    /// By vehicle index; `None` until its first cycle is accepted.
    patrols: Vec<Option<Patrol>>,
    /// Cycles planned.
    done: usize,
    /// Cycles the plan has (`None`: endless).
    total: Option<usize>,
    candidates: usize,
    /// Sampling step of the checks, s.
    dt: f64,
    /// The fleet's cycle clock ([`DRIFT_MAX`]): each vehicle's hand-over at the end of cycle
    /// [`CLOCK_CYCLE`] (plan s; empty before it) and the fleet's mean duration of it (s).
    clock: Vec<f64>,
    mean_cycle: f64,
}

impl CyclePlanner {
    /// A search over `m`'s cycles (`Cycles::Single` counts as one).
    pub fn new(m: &Mission) -> Result<Self, PlanError> {
        let stations = m.stations()?;
        let total = match m.map.cycles {
            Cycles::Single => Some(1),
            Cycles::Count(n) => Some(n),
            Cycles::Endless => None,
        };
        Ok(CyclePlanner {
            dt: super::separation_dt(m),
            m: m.clone(),
            stations,
            patrols: vec![None; m.vehicles.len()],
            done: 0,
            total,
            candidates: DEFAULT_CANDIDATES,
            clock: Vec::new(),
            mean_cycle: 0.0,
        })
    }

    /// Candidates per vehicle and cycle (at least 1).
    pub fn with_candidates(mut self, n: usize) -> Self {
        self.candidates = n.max(1);
        self
    }

    /// A test's way to make every later cycle fail.
    #[cfg(test)]
    pub(crate) fn set_min_separation(&mut self, d: f64) {
        self.m.safety.min_separation = d;
    }

    /// Cycles planned so far.
    pub fn cycles_done(&self) -> usize {
        self.done
    }

    /// True when the mission's cycles are all planned.
    pub fn finished(&self) -> bool {
        self.total.is_some_and(|n| self.done >= n)
    }

    /// The plans so far, one per vehicle (their last leg flown to its end).
    pub fn plans(&self) -> Vec<Plan> {
        self.patrols
            .iter()
            .flatten()
            .map(|p| p.plan.clone())
            .collect()
    }

    /// Forgets the cycles that ended before plan time `t` (the last one always stays): what an
    /// endless patrol needs in memory stays bounded. Plans then start at their first kept
    /// cycle; waypoint and cycle indices keep counting from the patrol's start.
    pub fn forget_before(&mut self, t: f64) {
        for p in self.patrols.iter_mut().flatten() {
            let keep_from = p
                .plan
                .legs
                .iter()
                .position(|l| l.t_end() >= t)
                .unwrap_or(p.plan.legs.len() - 1)
                .min(p.plan.legs.len() - 1);
            if keep_from > 0 {
                p.plan.legs.drain(..keep_from);
                p.plan.first_cycle += keep_from;
            }
        }
    }

    /// Plans cycles until the plan reaches a cycle past plan time `t` (its last cycle starts
    /// after `t`: the condition the daemon's planner thread plans the next one on) or covers
    /// `max_duration`, forgetting the cycles that ended `keep_behind` s before `t`: a patrol
    /// planned again in flight starts where the old one had got to.
    pub fn plan_past(
        &mut self,
        t: f64,
        max_duration: Option<f64>,
        keep_behind: f64,
    ) -> Result<(), CycleError> {
        loop {
            let plans = self.patrols.iter().flatten().map(|p| &p.plan);
            let horizon = plans
                .clone()
                .map(Plan::duration)
                .fold(f64::INFINITY, f64::min);
            let last_start = plans
                .filter_map(|p| p.cycle_start(p.cycles() - 1))
                .fold(0.0, f64::max);
            if self.finished() || max_duration.is_some_and(|m| horizon >= m) || t < last_start {
                return Ok(());
            }
            self.forget_before(t - keep_behind);
            self.next_cycle()?;
        }
    }

    /// Vehicle `i`'s plan so far.
    pub fn plan(&self, i: usize) -> Option<&Plan> {
        self.patrols.get(i)?.as_ref().map(|p| &p.plan)
    }

    /// Waypoints of one cycle.
    fn cycle_len(&self) -> usize {
        self.m.cycle_len()
    }

    /// Plans the next cycle for the whole fleet, or fails with the reason (then nothing of the
    /// cycle is kept).
    ///
    /// Vehicles choose in fleet order; when one finds no candidate, the cycle starts again
    /// with the vehicles that failed choosing first (up to [`ATTEMPTS`] times).
    pub fn next_cycle(&mut self) -> Result<CycleReport, CycleError> {
        let k = self.done;
        let last = self.total.is_some_and(|n| k + 1 >= n);
        let saved: Vec<(Leg, Vec<State>, u64)> = self
            .patrols
            .iter()
            .flatten()
            .filter_map(|p| Some((p.plan.legs.last()?.clone(), p.orbit.clone(), p.orbit_n)))
            .collect();
        let n = self.m.vehicles.len();
        let mut first: Vec<usize> = Vec::new();
        let mut tried = 0;
        let attempts = ATTEMPTS;
        let mut failure = None;
        for attempt in 0..attempts {
            let order: Vec<usize> = first
                .iter()
                .copied()
                .chain((0..n).filter(|v| !first.contains(v)))
                .collect();
            let mut report = CycleReport {
                cycle: k,
                tried,
                most: 0,
                one_clock: None,
                slip: None,
                start: f64::INFINITY,
                end: 0.0,
            };
            match order
                .iter()
                .try_for_each(|&v| self.search_vehicle(v, k, last, attempt, &mut report))
            {
                Ok(()) => {
                    if k == CLOCK_CYCLE {
                        self.set_clock();
                    }
                    self.done += 1;
                    return Ok(report);
                }
                Err((v, e)) => {
                    tried = report.tried;
                    self.restore(k, &saved);
                    first.retain(|&u| u != v);
                    first.insert(0, v);
                    failure = Some(e);
                }
            }
        }
        Err(failure.unwrap_or(CycleError::NoFeasible {
            cycle: k,
            vehicle: VehicleId(0),
            tried,
            last: "no vehicles".into(),
        }))
    }

    /// Undoes a partly planned cycle `k`.
    fn restore(&mut self, k: usize, saved: &[(Leg, Vec<State>, u64)]) {
        if k == 0 {
            self.patrols.iter_mut().for_each(|p| *p = None);
            return;
        }
        for (p, (leg, orbit, n)) in self.patrols.iter_mut().flatten().zip(saved) {
            p.plan.legs.truncate(k - p.plan.first_cycle);
            if let Some(l) = p.plan.legs.last_mut() {
                *l = leg.clone();
            }
            p.orbit.clone_from(orbit);
            p.orbit_n = *n;
        }
    }

    /// Finds and accepts vehicle `v`'s leg of cycle `k`; on failure, `v` with the reason.
    ///
    /// Candidates rank by tier, then by margin: one-clock ≥ `min_separation` +
    /// [`FLOWN_ALLOWANCE_M`] with slipped clocks ≥ `min_separation` (taken at once), then
    /// one-clock ≥ that allowance (the best slip wins), then one-clock ≥ `min_separation`
    /// (the best one-clock wins). Below `min_separation` nothing is accepted.
    fn search_vehicle(
        &mut self,
        v: usize,
        k: usize,
        last: bool,
        attempt: usize,
        report: &mut CycleReport,
    ) -> Result<(), (usize, CycleError)> {
        let floor = self.m.safety.min_separation;
        let needed = floor + if k == 0 { 0.0 } else { FLOWN_ALLOWANCE_M };
        let mut best: Option<(Rank, Candidate, Option<Approach>, Option<Approach>)> = None;
        let mut closest_rejected: Option<Approach> = None;
        let mut last_err = String::new();
        let mut tried = 0;
        let mut good = 0;
        // A keyed cycle never flies the orbit's own state: its candidates all come from the key.
        let keyed = self.m.map.key.is_some() && (k == 0 || self.m.map.rekey == Rekey::Cycle);
        for c in 0..self.candidates {
            tried += 1;
            // Candidate 0 (the orbit's own) first in every attempt, fresh ones after it.
            let seed_index = if c == 0 && !keyed {
                0
            } else {
                attempt * self.candidates + c + usize::from(keyed)
            };
            let own = seed_index == 0;
            let cand = match self.candidate(v, k, seed_index, last) {
                Ok(cand) => cand,
                Err(CandidateError::Plan(p)) if k == 0 && own => {
                    // The mission's own plan fails: report that, as `check` does.
                    return Err((v, CycleError::Plan(p)));
                }
                Err(e) => {
                    last_err = e.to_string();
                    continue;
                }
            };
            if let Err(e) = self.in_fence(&cand.leg) {
                last_err = e;
                continue;
            }
            if !last && !self.continuable(v, &cand) {
                last_err = "the next cycle could not start from its hand-over".into();
                continue;
            }
            let one = self.closest(v, &cand.leg, floor, last);
            let one_d = slip_distance(one);
            if one_d < floor {
                if closest_rejected.is_none_or(|r| one_d > r.distance) {
                    closest_rejected = one;
                }
                continue;
            }
            // Cycle 0's own candidate passes as a one-cycle mission does.
            let slip = if k == 0 && own {
                None
            } else {
                self.slip_check(v, &cand.leg, last)
            };
            let slip_d = slip_distance(slip);
            let tier = if one_d >= needed && (slip_d >= floor || (k == 0 && own)) {
                2
            } else if one_d >= needed {
                1
            } else {
                0
            };
            let margin = [one_d, slip_d, 0.0][tier as usize];
            let drift = self.drift(v, k, &cand.leg);
            let locked = drift.is_none_or(|d| d.abs() <= DRIFT_MAX * self.mean_cycle);
            // Off the clock, the nearest to it: the drift is pulled back, never left to add up.
            let rank = match drift {
                Some(d) if !locked => Rank(0, 0, -d.abs()),
                _ => Rank(1, tier, margin),
            };
            if locked && tier >= 1 {
                good += 1;
            }
            // Slipped clocks are a preference: a few good candidates are enough to choose from.
            let done = (locked && tier == 2) || good >= SLIP_PATIENCE;
            if best.as_ref().is_none_or(|b| rank > b.0) {
                best = Some((rank, cand, one, slip));
            }
            if done {
                break;
            }
        }
        report.tried += tried;
        report.most = report.most.max(tried);
        let Some((_, cand, one, slip)) = best else {
            let vehicle = self.m.vehicles[v].id;
            return Err((
                v,
                match closest_rejected {
                    Some(a) => CycleError::NoCandidate {
                        cycle: k,
                        vehicle,
                        tried,
                        best: a.distance,
                        other: self.m.vehicles[a.b].id,
                        t: a.t,
                        needed: floor,
                    },
                    None => CycleError::NoFeasible {
                        cycle: k,
                        vehicle,
                        tried,
                        last: last_err,
                    },
                },
            ));
        };
        report.start = report.start.min(cand.leg.t0);
        // The cycle ends at its hand-over (its tail is flown only if no next cycle comes).
        let times = cand.leg.trajectory.waypoint_times();
        let hand_over = times[self.cycle_len().min(times.len() - 1)];
        report.end = report.end.max(cand.leg.t0 + hand_over);
        merge(&mut report.one_clock, one);
        merge(&mut report.slip, slip);
        self.accept(v, k, cand);
        Ok(())
    }

    /// How far (s) `leg`, vehicle `v`'s candidate for cycle `k`, hands over from its place on
    /// the fleet's cycle clock (`None` before the clock is set).
    fn drift(&self, v: usize, k: usize, leg: &Leg) -> Option<f64> {
        let first = *self.clock.get(v)?;
        let since = k.checked_sub(CLOCK_CYCLE)?;
        let times = leg.trajectory.waypoint_times();
        let t = leg.t0 + times[self.cycle_len().min(times.len() - 1)];
        Some(t - (first + since as f64 * self.mean_cycle))
    }

    /// Sets the fleet's cycle clock from cycle [`CLOCK_CYCLE`]: each vehicle's hand-over at its
    /// end, and the fleet's mean duration of it.
    fn set_clock(&mut self) {
        let l = self.cycle_len();
        let ends: Vec<(f64, f64)> = self
            .patrols
            .iter()
            .flatten()
            .filter_map(|p| {
                let leg = p
                    .plan
                    .legs
                    .get(CLOCK_CYCLE.checked_sub(p.plan.first_cycle)?)?;
                Some((leg.t0, leg.t0 + leg.state_at(l)?.0))
            })
            .collect();
        self.clock = ends.iter().map(|&(_, end)| end).collect();
        self.mean_cycle =
            ends.iter().map(|&(start, end)| end - start).sum::<f64>() / ends.len().max(1) as f64;
    }

    /// Makes `cand` vehicle `v`'s leg of cycle `k`.
    fn accept(&mut self, v: usize, k: usize, cand: Candidate) {
        if k == 0 {
            let mv = &self.m.vehicles[v];
            self.patrols[v] = Some(Patrol {
                plan: Plan {
                    vehicle_index: v,
                    vehicle_id: mv.id,
                    yaw: self.m.stream.yaw,
                    phase: mv.phase,
                    steps: self.stations.len(),
                    closed: self.m.contour.is_closed(),
                    legs: vec![cand.leg],
                    first_cycle: 0,
                    speed_bound: self.speed_bound(),
                },
                orbit: cand.orbit,
                orbit_n: cand.orbit_n,
            });
            return;
        }
        let Some(p) = self.patrols[v].as_mut() else {
            return; // cannot happen: every vehicle has cycle 0 before cycle 1
        };
        if let Some(prev) = p.plan.legs.last_mut() {
            // The previous leg is now flown only up to the hand-over.
            prev.flown = self.m.cycle_len() + 1;
        }
        p.plan.legs.push(cand.leg);
        p.orbit = cand.orbit;
        p.orbit_n = cand.orbit_n;
    }

    fn speed_bound(&self) -> f64 {
        match self.m.timing.mode {
            TimingMode::Smooth => self.m.timing.limits.max_speed,
            // Paper legs are rest-to-rest quintics: 15/8 of the longest segment's mean speed;
            // the vehicle limit bounds it from above in any sane mission.
            TimingMode::Paper => self
                .m
                .timing
                .limits
                .max_speed
                .max(1.875 * 2.0 * self.stations_span() / self.m.timing.segment_duration),
        }
    }

    /// An upper bound of one segment's length: station spacing plus the offset band.
    fn stations_span(&self) -> f64 {
        let spacing = self
            .stations
            .windows(2)
            .map(|w| (w[1].position - w[0].position).norm())
            .fold(0.0, f64::max);
        spacing + 4.0 * self.m.map.scale * ORBIT_EXTENT
    }
}

/// A bound of |state| on the attractors used (map units), for [`CyclePlanner::stations_span`].
const ORBIT_EXTENT: f64 = 3.0;

/// A candidate's rank, larger is better: on the fleet's cycle clock ([`DRIFT_MAX`]) or not;
/// on it, its tier and its margin within the tier; off it, how near it is.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd)]
struct Rank(u8, u8, f64);

fn slip_distance(a: Option<Approach>) -> f64 {
    a.map_or(f64::INFINITY, |a| a.distance)
}

fn merge(into: &mut Option<Approach>, a: Option<Approach>) {
    if let Some(a) = a {
        if into.is_none_or(|b| a.distance < b.distance) {
            *into = Some(a);
        }
    }
}

/// Why one candidate could not be built.
#[derive(Debug, thiserror::Error)]
enum CandidateError {
    #[error(transparent)]
    Plan(PlanError),
    #[error("the perturbed orbit diverged: {0}")]
    Orbit(chaos::ChaosError),
    #[error("cannot time the leg: {0}")]
    Timing(TimingError),
    #[error("the vehicle has no previous cycle to continue")]
    NoPreviousCycle,
}

/// The seed of candidate `c` of vehicle `v` in cycle `k`: SplitMix64 over the four numbers, so
/// that nearby inputs give unrelated streams.
pub fn candidate_seed(search_seed: u64, k: usize, v: usize, c: usize) -> u64 {
    let mut x = search_seed;
    for w in [k as u64, v as u64, c as u64] {
        x = splitmix(x ^ splitmix(w));
    }
    x
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

mod build;
mod check;
#[cfg(test)]
mod tests;
