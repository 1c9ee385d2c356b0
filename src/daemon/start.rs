//! A start for the whole fleet: carried out for every vehicle or refused with the reason,
//! never for whichever part happened to be ready (MISSION_START for all, `--autostart`).

use super::{statustext, Fleet, FleetOutput};
use crate::mavio::SystemId;
use crate::vehicle::{CommandError, State, VehicleCommand};
use mavlink::dialects::ardupilotmega as mav;
use std::time::Duration;

impl Fleet {
    /// `--autostart` is a start for all: carried out once every vehicle can start (until then
    /// it waits, and logs what for when that changes), or refused for good with the reasons
    /// when one cannot start however long it waits (e.g. disarmed with no take-off asked).
    pub(super) fn autostart(&mut self, wall: Duration) {
        // Only vehicles found Ready: an autostart never takes back one someone else flies.
        let waiting: Vec<String> = self
            .vehicles
            .iter()
            .filter_map(|(id, v)| match (v.state(), v.start_refusal(wall)) {
                (_, Some(e)) if e.is_temporary() => Some(format!("V{} {}", id.0, e.waits_for())),
                (State::Ready, _) | (_, Some(_)) => None,
                (s, None) => Some(format!("V{} not Ready ({s})", id.0)),
            })
            .collect();
        if !waiting.is_empty() {
            let now = waiting.join("; ");
            if now != self.autostart_waiting {
                tracing::info!(waiting = %now, "autostart waits for every vehicle");
                self.autostart_waiting = now;
            }
            return;
        }
        self.autostarted = true;
        if self.refuse_partial_start(wall, "autostart").is_some() {
            return;
        }
        tracing::info!(
            vehicles = self.vehicles.len(),
            "autostart: starting every vehicle"
        );
        for v in self.vehicles.values_mut() {
            if let Err(e) = v.command(wall, VehicleCommand::Start) {
                // Checked just before: only a change within this call could get here.
                tracing::warn!(error = %e, "autostart refused");
            }
        }
        self.collect();
        self.reschedule_all(wall);
    }

    /// The vehicles a start for all would leave behind, each with what it waits for; `None`
    /// when every vehicle can start. Otherwise one STATUSTEXT naming them, one per vehicle
    /// with its reason, and TEMPORARILY_REJECTED (DENIED if waiting cannot cure one).
    pub(super) fn refuse_partial_start(
        &mut self,
        wall: Duration,
        what: &str,
    ) -> Option<mav::MavResult> {
        let waiting: Vec<(SystemId, CommandError)> = self
            .vehicles
            .iter()
            .filter_map(|(id, v)| v.start_refusal(wall).map(|e| (*id, e)))
            .collect();
        if waiting.is_empty() {
            return None;
        }
        let names: Vec<String> = waiting.iter().map(|(id, _)| format!("V{}", id.0)).collect();
        let summary = format!("{what} for all refused: waiting for {}", names.join(", "));
        let detail: Vec<String> = waiting
            .iter()
            .map(|(id, e)| format!("V{} {}", id.0, e.waits_for()))
            .collect();
        tracing::warn!(waiting = %detail.join("; "), "{summary}");
        let sev = mav::MavSeverity::MAV_SEVERITY_WARNING;
        self.outputs
            .push(FleetOutput::Send(statustext(sev, &summary)));
        for d in &detail {
            self.outputs.push(FleetOutput::Send(statustext(sev, d)));
        }
        Some(if waiting.iter().all(|(_, e)| e.is_temporary()) {
            mav::MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        } else {
            mav::MavResult::MAV_RESULT_DENIED
        })
    }
}
