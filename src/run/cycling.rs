//! Endless patrols in flight: the fleet's plans grow a cycle at a time, planned by the cycle
//! search on a thread of its own while the fleet flies the cycles before.
//!
//! Every vehicle machine (and every neighbour track) flies a [`CyclingPlan`], a view of one
//! vehicle's plan in the shared [`FleetCycles`]. Sampling it notes how far the fleet's plan
//! clock has got; once it is into the last planned cycle, the planner thread plans the next one
//! for the whole fleet, so the plan always reaches at least one cycle past the flown time. The
//! search is deterministic, so every companion of a fleet extends its plans the same way.
//!
//! When the search cannot keep the separation (or `max_duration` is reached), planning stops:
//! each vehicle flies its last planned cycle on along its checked tail to rest, and the machine's
//! end of plan runs the mission's end action, with the reason in the log.
//!
//! A re-plan in flight (live keep-outs, HP_SCALE) plans the patrol again from its start with the
//! new inputs, up to a cycle past the flown time ([`CyclePlanner::plan_past`]), and [`Endless::replace`] puts
//! the new plans in place of the old ones: a new planner thread extends them, the old plans are
//! superseded (their thread stops updating the recorder's table, and ends when nothing flies
//! them any more), and the machines blend onto views of the new ones.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Duration;

use crate::plan::cycles::CyclePlanner;
use crate::plan::Plan;
use crate::vehicle::{SystemId, TrajSample, Trajectory};

use super::replan::PlanTable;

/// Cycles that ended longer ago than this (plan s) are forgotten: nothing samples that far
/// back (a rejoin looks 60 s, the guard and the recorder at now and ahead).
pub(crate) const KEEP_BEHIND_S: f64 = 600.0;
/// How often the planner thread looks at the fleet's plan clock.
const POLL: Duration = Duration::from_millis(200);

/// The fleet's plans of an endless patrol, extended as it flies.
#[derive(Debug)]
pub(crate) struct FleetCycles {
    plans: RwLock<Vec<Arc<Plan>>>,
    /// The furthest plan time sampled (f64 bits; times are ≥ 0, so the bits order as the
    /// numbers do).
    flown: AtomicU64,
    /// Planning has stopped (failed search or `max_duration` covered).
    ended: AtomicBool,
    max_duration: Option<f64>,
    /// Why planning stopped, for the log.
    reason: Mutex<Option<String>>,
    /// A re-plan put other plans in place of these.
    superseded: AtomicBool,
}

impl FleetCycles {
    pub(crate) fn new(planner: &CyclePlanner, max_duration: Option<f64>) -> Arc<Self> {
        let plans = planner.plans().into_iter().map(Arc::new).collect();
        Arc::new(FleetCycles {
            plans: RwLock::new(plans),
            flown: AtomicU64::new(0),
            ended: AtomicBool::new(false),
            max_duration,
            reason: Mutex::new(None),
            superseded: AtomicBool::new(false),
        })
    }

    /// Vehicle `index`'s view.
    pub(crate) fn plan_of(self: &Arc<Self>, index: usize) -> CyclingPlan {
        CyclingPlan {
            fleet: self.clone(),
            index,
        }
    }

    fn note(&self, t: f64) {
        if t.is_finite() && t > 0.0 {
            self.flown.fetch_max(t.to_bits(), Ordering::Relaxed);
        }
    }

    /// The furthest plan time any vehicle has sampled.
    pub(crate) fn flown(&self) -> f64 {
        f64::from_bits(self.flown.load(Ordering::Relaxed))
    }

    fn superseded(&self) -> bool {
        self.superseded.load(Ordering::Acquire)
    }

    /// Vehicle `index`'s plan as it stands.
    fn plan(&self, index: usize) -> Option<Arc<Plan>> {
        self.plans.read().ok()?.get(index).cloned()
    }

    /// Why planning stopped, once it has.
    pub(crate) fn reason(&self) -> Option<String> {
        self.reason.lock().ok()?.clone()
    }

    fn stop(&self, why: String) {
        if let Ok(mut r) = self.reason.lock() {
            *r = Some(why);
        }
        self.ended.store(true, Ordering::Release);
    }

    /// The start of the last planned cycle of the fleet (the latest over its vehicles).
    fn last_cycle_start(&self) -> f64 {
        let Ok(plans) = self.plans.read() else {
            return f64::INFINITY;
        };
        plans
            .iter()
            .filter_map(|p| p.cycle_start(p.cycles() - 1))
            .fold(0.0, f64::max)
    }

    /// The earliest end of the planned cycles over the fleet.
    fn horizon(&self) -> f64 {
        let Ok(plans) = self.plans.read() else {
            return 0.0;
        };
        plans
            .iter()
            .map(|p| p.duration())
            .fold(f64::INFINITY, f64::min)
    }
}

/// One vehicle's endless plan.
#[derive(Debug, Clone)]
pub(crate) struct CyclingPlan {
    fleet: Arc<FleetCycles>,
    index: usize,
}

impl Trajectory for CyclingPlan {
    fn sample(&self, t: f64) -> TrajSample {
        self.fleet.note(t);
        match self.fleet.plan(self.index) {
            Some(p) => {
                let s = p.sample(t);
                TrajSample {
                    pos: s.pos,
                    vel: s.vel,
                    acc: s.acc,
                    yaw: s.yaw,
                }
            }
            None => TrajSample::hold(nalgebra::Vector3::zeros(), 0.0),
        }
    }

    /// `max_duration` (or never) while planning goes on; once it has stopped, the end of the
    /// last planned cycle's tail (or `max_duration`, if sooner).
    fn duration(&self) -> f64 {
        let cap = self.fleet.max_duration.unwrap_or(f64::INFINITY);
        if !self.fleet.ended.load(Ordering::Acquire) {
            return cap;
        }
        self.fleet
            .plan(self.index)
            .map_or(0.0, |p| p.duration().min(cap))
    }
}

/// Plans cycles ahead of the fleet until `stop` is set, planning has ended, or the plans reach
/// past `max_duration`. New plans also go into `table` (the recorder's station lookups).
pub(crate) fn spawn_planner(
    fleet: Arc<FleetCycles>,
    mut planner: CyclePlanner,
    table: PlanTable,
    ids: Vec<SystemId>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("cycle-planner".into())
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) && !fleet.ended.load(Ordering::Acquire) {
                // Superseded, and no machine or neighbour track flies these plans any more.
                if fleet.superseded() && Arc::strong_count(&fleet) == 1 {
                    break;
                }
                if fleet.max_duration.is_some_and(|m| fleet.horizon() >= m) {
                    fleet.stop(format!(
                        "the plan covers max_duration ({} s) in {} cycles",
                        fleet.max_duration.unwrap_or(0.0),
                        planner.cycles_done()
                    ));
                    break;
                }
                if fleet.flown() < fleet.last_cycle_start() {
                    std::thread::sleep(POLL);
                    continue;
                }
                extend(&fleet, &mut planner, &table, &ids);
            }
        })
}

/// Plans one more cycle and publishes it, or stops planning with the reason.
fn extend(fleet: &FleetCycles, planner: &mut CyclePlanner, table: &PlanTable, ids: &[SystemId]) {
    let started = std::time::Instant::now();
    planner.forget_before(fleet.flown() - KEEP_BEHIND_S);
    match planner.next_cycle() {
        Ok(r) => {
            let plans: Vec<Arc<Plan>> = planner.plans().into_iter().map(Arc::new).collect();
            // Under the table's lock, as a re-plan supersedes these plans: no stale entry can
            // land after the new plans'.
            if let Ok(mut t) = table.lock() {
                if !fleet.superseded() {
                    publish(&mut t, ids, &plans);
                }
            }
            if let Ok(mut w) = fleet.plans.write() {
                *w = plans;
            }
            tracing::info!(
                cycle = r.cycle,
                candidates = r.tried,
                closest_m = r.one_clock.map(|a| a.distance),
                slip_m = r.slip.map(|a| a.distance),
                ms = started.elapsed().as_secs_f64() * 1e3,
                "planned cycle {} ({:.0}..{:.0} s)",
                r.cycle,
                r.start,
                r.end
            );
        }
        Err(e) => {
            tracing::warn!(
                "endless patrol: {e}; each vehicle flies its last cycle to rest, then the end action"
            );
            fleet.stop(e.to_string());
        }
    }
}

/// The plans of the vehicles `table` already holds (this daemon's own) into it.
fn publish(table: &mut BTreeMap<SystemId, Arc<Plan>>, ids: &[SystemId], plans: &[Arc<Plan>]) {
    for (id, p) in ids.iter().zip(plans) {
        if table.contains_key(id) {
            table.insert(*id, p.clone());
        }
    }
}

/// The endless patrol's plans in force, shared by the run (which stops the planning at its
/// end) and the re-planner (which replaces them).
#[derive(Debug)]
pub(crate) struct Endless {
    current: Mutex<Arc<FleetCycles>>,
    stop: Arc<AtomicBool>,
    table: PlanTable,
    ids: Vec<SystemId>,
}

impl Endless {
    /// Starts planning `fleet`'s cycles ahead with `planner`; `ids`: the mission's vehicles
    /// in order.
    pub(crate) fn start(
        fleet: Arc<FleetCycles>,
        planner: CyclePlanner,
        table: PlanTable,
        ids: Vec<SystemId>,
    ) -> std::io::Result<Arc<Self>> {
        let stop = Arc::new(AtomicBool::new(false));
        spawn_planner(
            fleet.clone(),
            planner,
            table.clone(),
            ids.clone(),
            stop.clone(),
        )?;
        Ok(Arc::new(Endless {
            current: Mutex::new(fleet),
            stop,
            table,
            ids,
        }))
    }

    /// The plans in force.
    pub(crate) fn current(&self) -> Option<Arc<FleetCycles>> {
        self.current.lock().ok().map(|c| c.clone())
    }

    /// `planner`'s plans (caught up with the flown time) in place of the ones in force, with
    /// a planner thread of their own: the new plans, for the machines to blend onto.
    pub(crate) fn replace(&self, planner: CyclePlanner) -> std::io::Result<Arc<FleetCycles>> {
        let mut cur = self
            .current
            .lock()
            .map_err(|_| std::io::Error::other("the endless plans' lock is poisoned"))?;
        let new = FleetCycles::new(&planner, cur.max_duration);
        new.note(cur.flown());
        let plans: Vec<Arc<Plan>> = planner.plans().into_iter().map(Arc::new).collect();
        spawn_planner(
            new.clone(),
            planner,
            self.table.clone(),
            self.ids.clone(),
            self.stop.clone(),
        )?;
        let table = self.table.lock();
        cur.superseded.store(true, Ordering::Release);
        if let Ok(mut t) = table {
            publish(&mut t, &self.ids, &plans);
        }
        *cur = new.clone();
        Ok(new)
    }

    /// Stops every planner thread; why planning of the plans in force stopped, if it had.
    pub(crate) fn stop(&self) -> Option<String> {
        self.stop.store(true, Ordering::Relaxed);
        self.current()?.reason()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Mission;

    /// A re-plan supersedes an endless patrol's plans: their planner thread goes on while a
    /// machine or a neighbour track still flies them (a blend from them, another companion's
    /// vehicle), and ends once nothing does.
    #[test]
    fn a_superseded_plan_no_one_flies_stops_its_planner_thread() {
        let src = include_str!("../../tests/python/missions/ring3.toml").replace(
            "waypoints = 65",
            "cycles = \"endless\"\nmax_duration = 600\n# waypoints = 65",
        );
        let m = Mission::from_toml_str(&src).expect("ring3");
        let mut planner = CyclePlanner::new(&m).expect("planner");
        planner.next_cycle().expect("cycle");
        let fleet = FleetCycles::new(&planner, m.map.max_duration);
        let view = fleet.plan_of(0);
        let table: PlanTable = Arc::new(Mutex::new(std::collections::BTreeMap::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let ids = vec![SystemId(1), SystemId(2), SystemId(3)];
        let thread = spawn_planner(fleet.clone(), planner, table, ids, stop.clone())
            .expect("planner thread");
        fleet.superseded.store(true, Ordering::Release);
        drop(fleet);
        std::thread::sleep(3 * POLL);
        assert!(!thread.is_finished(), "a view of the plans is still flown");
        drop(view);
        for _ in 0..50 {
            if thread.is_finished() {
                break;
            }
            std::thread::sleep(POLL);
        }
        stop.store(true, Ordering::Relaxed);
        assert!(
            thread.is_finished(),
            "the thread outlived every view of its plans"
        );
    }

    /// When the next cycle cannot be planned, every vehicle's plan ends on its last cycle's
    /// tail, at rest, and `duration` says so, so that the machine's end of plan runs the end
    /// action there; before, it is `max_duration`.
    #[test]
    fn a_failed_search_ends_the_patrol_on_the_checked_tail() {
        let src = include_str!("../../tests/python/missions/ring3.toml").replace(
            "waypoints = 65",
            "cycles = \"endless\"\nmax_duration = 600\n# waypoints = 65",
        );
        let m = Mission::from_toml_str(&src).expect("ring3");
        let mut planner = CyclePlanner::new(&m).expect("planner");
        for _ in 0..2 {
            planner.next_cycle().expect("cycle");
        }
        let fleet = FleetCycles::new(&planner, m.map.max_duration);
        let view = fleet.plan_of(0);
        assert_eq!(view.duration(), 600.0);
        let table: PlanTable = Arc::new(Mutex::new(std::collections::BTreeMap::new()));
        // Nothing can keep 50 m: the search of cycle 2 fails.
        let mut failing = planner.clone().with_candidates(2);
        failing.set_min_separation(50.0);
        extend(&fleet, &mut failing, &table, &[SystemId(1)]);
        let why = fleet.reason().expect("planning stopped");
        assert!(why.contains("cycle 2"), "{why}");
        let end = view.duration();
        let plan = planner.plan(0).expect("plan");
        assert_eq!(end, plan.duration(), "the end of the last cycle's tail");
        let s = view.sample(end + 5.0);
        assert!(s.vel.norm() < 1e-9 && s.acc.norm() < 1e-9, "at rest: {s:?}");
    }
}
