//! The plan as the vehicle machine's trajectory, and the re-planner behind HP_SCALE /
//! HP_SPEED / HP_YAW_MODE.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use crate::contour::Station;
use crate::daemon::{ReplanError, Replanner, Settings};
use crate::keepout::Keepout;
use crate::mission::{self, Mission};
use crate::plan::{self, Plan, PlanInputs};
use crate::vehicle::{SharedTrajectory, SystemId, TrajSample, Trajectory};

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
        })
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
        if m.keepouts.is_empty() {
            // Nothing to plan around: each vehicle alone, as before keep-outs existed.
            return crate::daemon::replan_each(self, ids, settings);
        }
        let refuse = |reason: String| ReplanError {
            reason,
            endangered: self.endangered(ids, &m.keepouts),
        };
        if m.map.cycles.searched() {
            return Err(refuse(
                "a mission of map.cycles cannot be re-planned in flight around new keep-outs"
                    .into(),
            ));
        }
        m.map.scale = settings.scale;
        m.timing.limits.cruise_speed = settings.speed.min(m.timing.limits.max_speed);
        m.stream.yaw = yaw_for(settings, self.mission.stream.yaw);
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

    fn replanner() -> (PlanReplanner, PlanTable, Vec<SystemId>) {
        let v = crate::preflight::validate(include_str!("../../config/tower.toml")).expect("tower");
        let table: PlanTable = Arc::new(Mutex::new(BTreeMap::new()));
        for p in &v.plans {
            if let Ok(mut t) = table.lock() {
                t.insert(SystemId(p.vehicle_id.0), Arc::new(p.clone()));
            }
        }
        let ids = v.plans.iter().map(|p| SystemId(p.vehicle_id.0)).collect();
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

    #[test]
    fn a_keepout_on_the_contour_is_refused_and_names_who_must_hold() {
        let (rp, _table, ids) = replanner();
        let s = Settings::from(&rp.mission);
        let e = rp
            .replan_fleet(&ids, &s, &[mast(0.0, 15.0, 1.5)])
            .expect_err("the contour passes through it");
        assert!(e.reason.contains("keep-out crane"), "{}", e.reason);
        assert!(!e.endangered.is_empty());
        assert!(e.endangered.iter().all(|id| ids.contains(id)));
    }
}
