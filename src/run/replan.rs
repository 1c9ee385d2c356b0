//! The plan as the vehicle machine's trajectory, and the re-planner behind live keep-outs and
//! HP_SCALE / HP_SPEED / HP_YAW_MODE.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use crate::contour::Station;
use crate::daemon::{ReplanError, Replanner, Settings};
use crate::keepout::Keepout;
use crate::mission::{self, Mission};
use crate::plan::{self, Plan, PlanInputs};
use crate::vehicle::{SharedTrajectory, SystemId, TrajSample, Trajectory};

use super::cycling::{self, Endless};
use super::RunError;

impl Trajectory for Plan {
    fn sample(&self, t: f64) -> TrajSample {
        let s = Plan::sample(self, t);
        TrajSample {
            pos: s.pos,
            vel: s.vel,
            acc: s.acc,
            yaw: s.yaw,
        }
    }

    fn duration(&self) -> f64 {
        Plan::duration(self)
    }
}

/// The plans the recorder looks stations up in, by vehicle (updated on re-plans).
pub(crate) type PlanTable = Arc<Mutex<BTreeMap<SystemId, Arc<Plan>>>>;

/// Re-plans a vehicle with new HP_SCALE / HP_SPEED / HP_YAW_MODE through
/// [`plan::plan_vehicle`], from the mission it was first planned from.
#[derive(Debug)]
pub struct PlanReplanner {
    mission: Mission,
    stations: Vec<Station>,
    plans: PlanTable,
    /// An endless patrol's plans in force (re-planned as a whole, see [`cycling`]).
    endless: Option<Arc<Endless>>,
}

impl PlanReplanner {
    pub(crate) fn new(mission: &Mission, plans: PlanTable) -> Result<Self, RunError> {
        let stations = mission
            .stations()
            .map_err(|e| RunError::Plan(e.to_string()))?;
        Ok(Self {
            mission: mission.clone(),
            stations,
            plans,
            endless: None,
        })
    }

    /// Re-plans of an endless patrol replace `e`'s plans.
    pub(crate) fn with_endless(mut self, e: Arc<Endless>) -> Self {
        self.endless = Some(e);
        self
    }
}

fn yaw_for(settings: &Settings, mission: mission::YawMode) -> mission::YawMode {
    match (settings.yaw_mode, mission) {
        (mission::YawMode::Fixed(_), mission::YawMode::Fixed(y)) => mission::YawMode::Fixed(y),
        (mode, _) => mode,
    }
}

impl Replanner for PlanReplanner {
    fn replan(&self, sysid: SystemId, settings: &Settings) -> Result<SharedTrajectory, String> {
        if self.mission.map.cycles.searched() {
            // One vehicle re-planned alone would leave the cycles the fleet's search checked.
            return Err(
                "a mission of map.cycles is planned for the whole fleet by the cycle search: \
                 it cannot be re-planned for one vehicle in flight"
                    .into(),
            );
        }
        let i = self
            .mission
            .vehicles
            .iter()
            .position(|v| v.id.0 == sysid.0)
            .ok_or_else(|| format!("no vehicle {} in the mission", sysid.0))?;
        let mut inp = PlanInputs::for_vehicle(&self.mission, &self.stations, i);
        inp.scale = settings.scale;
        inp.timing.limits.cruise_speed = settings.speed.min(inp.timing.limits.max_speed);
        inp.yaw = yaw_for(settings, self.mission.stream.yaw);
        let p = Arc::new(plan::plan_vehicle(&inp).map_err(|e| e.to_string())?);
        if let Ok(mut t) = self.plans.lock() {
            t.insert(sysid, p.clone());
        }
        Ok(p)
    }

    fn replan_fleet(
        &self,
        ids: &[SystemId],
        settings: &Settings,
        live: &[Keepout],
    ) -> Result<Vec<(SystemId, SharedTrajectory)>, ReplanError> {
        let mut m = self.mission.clone();
        m.keepouts.extend(live.iter().cloned());
        if m.keepouts.is_empty() && !m.map.cycles.searched() {
            // Nothing to plan around: each vehicle alone, as before keep-outs existed.
            return crate::daemon::replan_each(self, ids, settings);
        }
        let refuse = |reason: String| ReplanError {
            reason,
            endangered: self.endangered(ids, &m.keepouts),
        };
        m.map.scale = settings.scale;
        m.timing.limits.cruise_speed = settings.speed.min(m.timing.limits.max_speed);
        m.stream.yaw = yaw_for(settings, self.mission.stream.yaw);
        if let Some(e) = &self.endless {
            if m.timing.limits.cruise_speed != self.mission.timing.limits.cruise_speed {
                return Err(refuse(format!(
                    "an endless patrol is re-planned at its mission's cruise speed: set HP_SPEED \
                     back to {} m/s first",
                    self.mission.timing.limits.cruise_speed
                )));
            }
            return self.replan_endless(e, m.clone(), ids).map_err(refuse);
        }
        // A mission of cycles (a count) is planned whole, by the cycle search, as `check` does.
        let v = crate::preflight::validate_mission(m.clone()).map_err(|e| {
            let first = e.issues.first().map_or_else(String::new, |i| i.to_string());
            refuse(first)
        })?;
        let Ok(mut table) = self.plans.lock() else {
            return Err(refuse("the plan table is poisoned".into()));
        };
        let mut out = Vec::new();
        for p in v.plans {
            let id = SystemId(p.vehicle_id.0);
            if !ids.contains(&id) {
                continue;
            }
            let same = table.get(&id).is_some_and(|old| {
                old.duration().to_bits() == p.duration().to_bits()
                    && old.waypoints().eq(p.waypoints())
            });
            if !same {
                let p = Arc::new(p);
                table.insert(id, p.clone());
                out.push((id, p as SharedTrajectory));
            }
        }
        Ok(out)
    }
}

impl PlanReplanner {
    /// An endless patrol planned again from its start with `m` (the cycle search checks each
    /// cycle's margins, separation and slip as `check` does), up to a cycle past the flown
    /// time, and put in force: each of `ids` with its view of the new plans.
    fn replan_endless(
        &self,
        e: &Endless,
        m: Mission,
        ids: &[SystemId],
    ) -> Result<Vec<(SystemId, SharedTrajectory)>, String> {
        let max_duration = m.map.max_duration;
        let v = crate::preflight::validate_mission(m)
            .map_err(|e| e.issues.first().map_or_else(String::new, |i| i.to_string()))?;
        let Some(c) = v.cycles else {
            return Err("the endless patrol has no cycle search".into());
        };
        let Some(old) = e.current() else {
            return Err("the endless plans' lock is poisoned".into());
        };
        let mut planner = c.planner;
        let flown = old.flown();
        planner
            .plan_past(flown, max_duration, cycling::KEEP_BEHIND_S)
            .map_err(|e| format!("planning again up to {flown:.0} s: {e}"))?;
        let new = e.replace(planner).map_err(|e| e.to_string())?;
        Ok(ids
            .iter()
            .filter_map(|id| {
                let i = v.mission.vehicles.iter().position(|u| u.id.0 == id.0)?;
                Some((*id, Arc::new(new.plan_of(i)) as SharedTrajectory))
            })
            .collect())
    }

    /// The vehicles among `ids` whose present plans come within a margin of `zones`.
    fn endangered(&self, ids: &[SystemId], zones: &[Keepout]) -> Vec<SystemId> {
        let Ok(table) = self.plans.lock() else {
            // Unknown plans: hold everyone rather than guess.
            return ids.to_vec();
        };
        let mut m = self.mission.clone();
        m.keepouts = zones.to_vec();
        ids.iter()
            .copied()
            .filter(|id| {
                table.get(id).is_none_or(|p| {
                    let plan: &Plan = p;
                    !plan::keepout::violations(&m, std::slice::from_ref(plan)).is_empty()
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector2;

    use super::*;
    use crate::keepout::Shape;

    /// `src` validated and planned, its plans in a table as `run` fills it, and the ids.
    fn planned(src: &str) -> (crate::preflight::Validated, PlanTable, Vec<SystemId>) {
        let v = crate::preflight::validate(src).expect("a valid mission");
        let table: PlanTable = Arc::new(Mutex::new(BTreeMap::new()));
        let ids: Vec<SystemId> = v.plans.iter().map(|p| SystemId(p.vehicle_id.0)).collect();
        for (id, p) in ids.iter().zip(&v.plans) {
            table
                .lock()
                .expect("table")
                .insert(*id, Arc::new(p.clone()));
        }
        (v, table, ids)
    }

    fn replanner() -> (PlanReplanner, PlanTable, Vec<SystemId>) {
        let (v, table, ids) = planned(include_str!("../../config/tower.toml"));
        let rp = PlanReplanner::new(&v.mission, table.clone()).expect("replanner");
        (rp, table, ids)
    }

    fn mast(x: f64, y: f64, radius: f64) -> Keepout {
        Keepout {
            name: "crane".into(),
            shape: Shape::Cylinder {
                centre: Vector2::new(x, y),
                radius,
                z_lo: crate::keepout::WHOLE_HEIGHT[0],
                z_hi: crate::keepout::WHOLE_HEIGHT[1],
            },
            margin: 2.0,
        }
    }

    #[test]
    fn a_live_keepout_beside_the_path_replans_the_fleet_around_it() {
        let (rp, table, ids) = replanner();
        let s = Settings::from(&rp.mission);
        let zone = mast(-19.5, 0.0, 1.0);
        let mut m = rp.mission.clone();
        m.keepouts = vec![zone.clone()];
        let before: Vec<Plan> = table
            .lock()
            .expect("table")
            .values()
            .map(|p| (**p).clone())
            .collect();
        assert!(
            !plan::keepout::violations(&m, &before).is_empty(),
            "the test needs a keep-out the present plans enter"
        );
        let new = rp.replan_fleet(&ids, &s, &[zone]).expect("re-planned");
        assert!(!new.is_empty());
        let after: Vec<Plan> = table
            .lock()
            .expect("table")
            .values()
            .map(|p| (**p).clone())
            .collect();
        assert!(plan::keepout::violations(&m, &after).is_empty());
        // Only changed plans are handed out, and the table holds what was handed out.
        for (id, t) in &new {
            let p = table.lock().expect("table").get(id).cloned().expect("plan");
            assert_eq!(t.duration().to_bits(), p.duration().to_bits());
        }
        // The same set again changes nothing.
        let again = rp
            .replan_fleet(&ids, &s, &[mast(-19.5, 0.0, 1.0)])
            .expect("again");
        assert!(again.is_empty());
    }

    /// The tower patrolled endlessly, its planner thread running, as `run` starts it.
    fn endless() -> (PlanReplanner, Arc<Endless>, Vec<SystemId>) {
        let src = include_str!("../../config/tower.toml").replace(
            "# waypoints: default",
            "cycles = \"endless\"\nmax_duration = 3000\n# waypoints: default",
        );
        let (v, table, ids) = planned(&src);
        let c = v.cycles.expect("a cycle search");
        let fleet = cycling::FleetCycles::new(&c.planner, v.mission.map.max_duration);
        let e = Endless::start(fleet, c.planner, table.clone(), ids.clone()).expect("planner");
        let rp = PlanReplanner::new(&v.mission, table)
            .expect("replanner")
            .with_endless(e.clone());
        (rp, e, ids)
    }

    /// The nearest any of `views` comes to `zone`'s margin (negative: inside) over plan times
    /// `from..from + span`, every 50 ms.
    fn worst(views: &[SharedTrajectory], zone: &Keepout, from: f64, span: f64) -> f64 {
        let n = (span * 20.0) as usize;
        views
            .iter()
            .flat_map(|t| (0..=n).map(move |k| t.sample(from + k as f64 / 20.0).pos))
            .map(|p| zone.clearance(&p))
            .fold(f64::INFINITY, f64::min)
    }

    /// Issue 22 for missions of cycles: a keep-out uploaded in the second cycle of an endless
    /// patrol re-plans it (from its start, by the cycle search, up to where it has got to), and
    /// the new plans keep its margin from there on, where the old ones did not.
    #[test]
    fn a_live_keepout_replans_an_endless_patrol_from_where_it_has_got_to() {
        let (rp, e, ids) = endless();
        let old = e.current().expect("plans");
        let old_views: Vec<SharedTrajectory> = (0..ids.len())
            .map(|i| Arc::new(old.plan_of(i)) as SharedTrajectory)
            .collect();
        let t0 = 300.0;
        old_views[0].sample(t0); // the fleet has flown to t0
        let zone = mast(-19.5, 0.0, 1.0);
        let before = worst(&old_views, &zone, t0, 180.0);
        assert!(
            before < 0.0,
            "the old plans must enter the margin ({before:.2} m)"
        );
        let s = Settings::from(&rp.mission);
        let new = rp
            .replan_fleet(&ids, &s, std::slice::from_ref(&zone))
            .expect("re-planned");
        assert_eq!(new.len(), ids.len(), "every vehicle flies the new plans");
        let cur = e.current().expect("plans");
        assert!(!Arc::ptr_eq(&cur, &old), "the new plans are in force");
        assert!(cur.flown() >= t0, "planned from where the fleet had got to");
        let views: Vec<SharedTrajectory> = new.into_iter().map(|(_, t)| t).collect();
        let after = worst(&views, &zone, t0, 180.0);
        println!("clearance from the margin over 180 s: {before:.2} m before, {after:.2} m after");
        assert!(
            after >= 0.0,
            "the new plans enter the margin by {:.2} m",
            -after
        );
        // A speed change would retime the cycles flown so far: refused.
        let fast = Settings { speed: 6.0, ..s };
        let err = rp.replan_fleet(&ids, &fast, &[zone]).expect_err("HP_SPEED");
        assert!(err.reason.contains("HP_SPEED"), "{}", err.reason);
        e.stop();
    }

    /// A mission of a count of cycles is re-planned whole by the cycle search, as `check`
    /// plans it, rather than refused.
    #[test]
    fn a_live_keepout_replans_a_mission_of_cycles_whole() {
        let src = include_str!("../../config/tower.toml")
            .replace("# waypoints: default", "cycles = 3\n# waypoints: default");
        let (v, table, ids) = planned(&src);
        let rp = PlanReplanner::new(&v.mission, table).expect("replanner");
        let zone = mast(-19.5, 0.0, 1.0);
        let old: Vec<SharedTrajectory> = v
            .plans
            .iter()
            .map(|p| Arc::new(p.clone()) as SharedTrajectory)
            .collect();
        let span = v.plans[0].duration();
        assert!(
            worst(&old, &zone, 0.0, span) < 0.0,
            "the old plans must enter the margin"
        );
        let s = Settings::from(&rp.mission);
        let new = rp
            .replan_fleet(&ids, &s, std::slice::from_ref(&zone))
            .expect("re-planned");
        assert!(!new.is_empty());
        let views: Vec<SharedTrajectory> = new.into_iter().map(|(_, t)| t).collect();
        let after = worst(&views, &zone, 0.0, span);
        assert!(
            after >= 0.0,
            "the new plans enter the margin by {:.2} m",
            -after
        );
        assert!(
            views.iter().all(|t| t.duration() > 0.9 * span),
            "all three cycles planned"
        );
    }

    /// A mast on the tower's contour, which no scale flies around: refused, naming it and
    /// the vehicles that must hold (all of the fleet's).
    fn refused_on_the_contour(rp: &PlanReplanner, ids: &[SystemId]) -> ReplanError {
        let s = Settings::from(&rp.mission);
        let e = rp
            .replan_fleet(ids, &s, &[mast(0.0, 15.0, 1.5)])
            .expect_err("the contour passes through it");
        assert!(e.reason.contains("keep-out crane"), "{}", e.reason);
        assert!(!e.endangered.is_empty());
        assert!(e.endangered.iter().all(|id| ids.contains(id)));
        e
    }

    #[test]
    fn a_keepout_on_the_contour_of_an_endless_patrol_is_refused() {
        let (rp, e, ids) = endless();
        let old = e.current().expect("plans");
        refused_on_the_contour(&rp, &ids);
        let cur = e.current().expect("plans");
        assert!(Arc::ptr_eq(&cur, &old), "nothing replaced on a refusal");
        e.stop();
    }

    #[test]
    fn a_keepout_on_the_contour_is_refused_and_names_who_must_hold() {
        let (rp, _table, ids) = replanner();
        refused_on_the_contour(&rp, &ids);
    }
}
