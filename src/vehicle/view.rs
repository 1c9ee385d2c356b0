//! What a vehicle's machine shows an operator at one moment (the live web view): a plain
//! copy of the few fields a person reads, taken a few times a second, never on the
//! setpoint path.

use super::{Flavour, FlightMode, State, SystemId, VehicleMachine};
use nalgebra::Vector3;
use std::time::Duration;

/// One vehicle as the operator sees it now.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleView {
    /// System id.
    pub id: SystemId,
    /// State of the machine.
    pub state: State,
    /// The autopilot, once discovered.
    pub flavour: Option<Flavour>,
    /// The autopilot's flight mode, from its last heartbeat.
    pub mode: Option<String>,
    /// Whether its last heartbeat said armed.
    pub armed: bool,
    /// Latest reported position, mission ENU (m).
    pub position: Option<Vector3<f64>>,
    /// The plan's latest setpoint while setpoints are streamed, mission ENU (m).
    pub setpoint: Option<Vector3<f64>>,
    /// Trajectory time (s).
    pub plan_time: f64,
    /// The vehicle's own clock (s since its boot), once known.
    pub vehicle_time: Option<f64>,
    /// Seconds since the autopilot's last heartbeat.
    pub last_heard: Option<f64>,
    /// The pace the separation guard allows the plan clock (1 = the plan's own).
    pub guard_pace: f64,
    /// Plan seconds lost to giving way and to link outages, not yet made up.
    pub behind: f64,
    /// The neighbour this vehicle gives way to, while it does.
    pub yielding_to: Option<SystemId>,
    /// What a start of this vehicle waits for now (pre-arm, GPS, EKF), if it would wait.
    pub waits_for: Option<String>,
}

impl VehicleMachine {
    /// The operator's view of this vehicle at `wall`.
    pub fn view(&self, wall: Duration) -> VehicleView {
        // Before a start: what it would wait for; while it waits for readiness: the
        // autopilot's own reason (its PreArm text) first.
        let waits_for = match self.state() {
            State::Preflight => Some(self.safety.not_armable_reason(self.ap.flavour, 0.0)),
            State::Discovering | State::Ready => self
                .start_refusal(wall)
                .filter(|e| e.is_temporary())
                .map(|e| e.waits_for()),
            _ => None,
        };
        VehicleView {
            id: self.sysid(),
            state: self.state(),
            flavour: self.ap.flavour,
            mode: self.ap.mode.zip(self.ap.flavour).map(|(m, fl)| {
                FlightMode {
                    flavour: fl,
                    custom_mode: m,
                }
                .to_string()
            }),
            armed: self.ap.armed,
            position: self.position(),
            // Only while setpoints go out: after the patrol the last one means nothing.
            setpoint: self
                .last_sp
                .filter(|_| self.state().streams())
                .map(|s| s.pos),
            plan_time: self.plan_t,
            vehicle_time: self.clock.peek(wall),
            last_heard: self
                .ap
                .last_hb_wall
                .map(|t| wall.saturating_sub(t).as_secs_f64()),
            guard_pace: self.guard.scale,
            behind: self.guard.behind,
            yielding_to: self.guard.yielding_to,
            waits_for,
        }
    }
}
