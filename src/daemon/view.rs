//! The fleet as an operator sees it at one moment (the live web view): its vehicles' views,
//! the other companions' vehicles it hears, and what the fleet waits for. Taken by the run
//! loop a few times a second when a view is wanted, never per setpoint.

use super::Fleet;
use crate::vehicle::{gps_time, State, SystemId, VehicleView};
use nalgebra::Vector3;
use std::time::Duration;

/// A vehicle of another companion, heard on the network.
#[derive(Debug, Clone, PartialEq)]
pub struct NeighbourView {
    /// System id.
    pub id: SystemId,
    /// Where it reported itself, mission ENU (m).
    pub position: Vector3<f64>,
    /// Seconds since its report.
    pub age: f64,
}

/// The fleet at one moment.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FleetView {
    /// Seconds since the run loop started.
    pub t: f64,
    /// This daemon's vehicles, by system id.
    pub vehicles: Vec<VehicleView>,
    /// Other systems' vehicles heard on the network.
    pub neighbours: Vec<NeighbourView>,
    /// The fleet's plan clock (s): the furthest patrolling vehicle's.
    pub plan_clock: Option<f64>,
    /// Seconds to the common start (HP_START_TOW), negative once past; `None`: none set or
    /// no GPS time yet.
    pub start_in: Option<f64>,
    /// What the autostart waits for, while it waits.
    pub waiting: Option<String>,
}

impl Fleet {
    /// The operator's view of the fleet at `wall`.
    pub fn view(&self, wall: Duration) -> FleetView {
        let vehicles: Vec<VehicleView> = self.vehicles.values().map(|v| v.view(wall)).collect();
        let plan_clock = vehicles
            .iter()
            .filter(|v| v.state == State::Patrol)
            .map(|v| v.plan_time)
            .reduce(f64::max);
        let utc_now = self.utc_at(wall);
        let latched = self.vehicles.values().find_map(|v| v.common_start_utc());
        let start_in = utc_now.and_then(|now| {
            let at = latched.or_else(|| {
                let tow = self.component.settings().start_tow?;
                gps_time::next_start(now, tow).ok()
            })?;
            Some(at - now)
        });
        let waiting = (self.autostart && !self.autostarted && !self.autostart_waiting.is_empty())
            .then(|| self.autostart_waiting.clone());
        // Another companion's vehicles are placed through one of ours (its origin or home).
        let neighbours = match self.vehicles.values().next() {
            Some(placer) => self
                .neighbours
                .heard(wall)
                .filter(|(id, _, _)| !self.vehicles.contains_key(id))
                .filter_map(|(id, at, age)| {
                    Some(NeighbourView {
                        id,
                        position: placer.place(&at)?,
                        age,
                    })
                })
                .collect(),
            None => Vec::new(),
        };
        FleetView {
            t: wall.as_secs_f64(),
            vehicles,
            neighbours,
            plan_clock,
            start_in,
            waiting,
        }
    }
}
