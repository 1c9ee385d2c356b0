//! The plan as the vehicle machine's trajectory, and the re-planner behind HP_SCALE /
//! HP_SPEED / HP_YAW_MODE.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use crate::contour::Station;
use crate::daemon::{Replanner, Settings};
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
}
