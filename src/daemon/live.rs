//! Changes in flight that re-plan the whole fleet: a live keep-out set (fence upload or clear)
//! and HP_SCALE / HP_YAW_MODE. One path: the re-planner plans and checks the fleet as `check`
//! does; only then does any vehicle get a new plan (blended onto without a jump). A change
//! the fleet cannot fly is refused as a whole: no vehicle is re-planned, and the vehicles
//! whose present plans would enter a new keep-out's margin are held.
//!
//! The re-plan runs on a thread of its own (it takes ~30 ms for 3 vehicles, ~1 s for 100:
//! BENCHMARKS "Keep-outs"), so the setpoints never wait for it; meanwhile the machines' filter
//! already refuses setpoints inside the new margins. Re-plans are applied in the order they
//! were asked for; one asked for while another runs starts when it is done, with the settings
//! and keep-outs in force then.

use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega as mav;

use super::{statustext, Fleet, FleetOutput, Settings};
use crate::keepout::Keepout;
use crate::vehicle::SharedTrajectory;
use crate::vehicle::{SystemId, VehicleCommand};

/// Re-plans one vehicle with new settings (HP_SCALE, HP_YAW_MODE). Implemented over
/// `plan::plan_vehicle` by the caller; the fleet only needs the new trajectory.
pub trait Replanner: Send + Sync {
    /// The vehicle's trajectory under `settings` (timed for `settings.speed`).
    fn replan(&self, sysid: SystemId, settings: &Settings) -> Result<SharedTrajectory, String>;

    /// The whole fleet `ids` re-planned under `settings` with `live` keep-outs in force
    /// beside the mission's, checked as `check` checks a mission (keep-out margins, geofence,
    /// separation, slip): the vehicles whose plan changed, with their new trajectories, or
    /// why not and which vehicles' present plans enter a margin. Without keep-outs the
    /// default re-plans each vehicle with [`Self::replan`].
    fn replan_fleet(
        &self,
        ids: &[SystemId],
        settings: &Settings,
        live: &[Keepout],
    ) -> Result<Vec<(SystemId, SharedTrajectory)>, ReplanError> {
        if !live.is_empty() {
            return Err(ReplanError {
                reason: "this re-planner cannot plan around keep-outs".into(),
                endangered: ids.to_vec(),
            });
        }
        replan_each(self, ids, settings)
    }
}

/// Each of `ids` re-planned alone with [`Replanner::replan`] (no keep-outs to plan around);
/// the first failure, named by its vehicle.
pub fn replan_each<R: Replanner + ?Sized>(
    rp: &R,
    ids: &[SystemId],
    settings: &Settings,
) -> Result<Vec<(SystemId, SharedTrajectory)>, ReplanError> {
    ids.iter()
        .map(|id| {
            rp.replan(*id, settings)
                .map(|t| (*id, t))
                .map_err(|reason| ReplanError {
                    reason: format!("V{}: {reason}", id.0),
                    endangered: Vec::new(),
                })
        })
        .collect()
}

/// Why a fleet re-plan was refused, and the vehicles whose present plans the change makes
/// unsafe (they are held).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{reason}")]
pub struct ReplanError {
    pub reason: String,
    pub endangered: Vec<SystemId>,
}

type Outcome = Result<Vec<(SystemId, SharedTrajectory)>, ReplanError>;

/// The fleet's re-plans: the one running (its result's receiver and what it was for) and,
/// while it runs, whether another was asked for.
#[derive(Default)]
pub(super) struct Replans {
    running: Option<(Receiver<Outcome>, Settings, &'static str)>,
    again: Option<&'static str>,
}

impl Fleet {
    /// Whether a fleet re-plan is running or waiting to run.
    pub fn replan_pending(&self) -> bool {
        self.replans.running.is_some() || self.replans.again.is_some()
    }

    /// The mission's own keep-outs (in force whatever is uploaded).
    pub fn set_mission_keepouts(&mut self, zones: Vec<Keepout>) {
        self.mission_keepouts = zones;
    }

    /// Every keep-out in force: the mission's, then the live ones.
    pub fn keepouts_in_force(&self) -> Vec<Keepout> {
        self.mission_keepouts
            .iter()
            .chain(&self.live_keepouts)
            .cloned()
            .collect()
    }

    /// A fence upload (or clear) was accepted: `zones` replace the live set. The machines
    /// refuse setpoints inside the new margins at once; then the fleet is re-planned around
    /// them.
    pub(super) fn keepouts_changed(&mut self, zones: Vec<Keepout>) {
        let names: Vec<&str> = zones.iter().map(|k| k.name.as_str()).collect();
        tracing::info!(count = zones.len(), names = ?names, "live keep-outs changed (fence upload)");
        self.live_keepouts = zones;
        let all: Arc<[Keepout]> = Arc::from(self.keepouts_in_force());
        for v in self.vehicles.values_mut() {
            v.set_keepouts(all.clone());
        }
        let settings = *self.component.settings();
        self.replan_all(settings, "keep-outs");
    }

    /// Asks for a fleet re-plan under `settings` and the live keep-outs; it runs on its own
    /// thread (after the one running, if any), and [`Self::poll_replan`] applies it.
    /// `what` names the change in messages.
    pub(super) fn replan_all(&mut self, settings: Settings, what: &'static str) {
        if self.replans.running.is_some() {
            self.replans.again = Some(what);
            return;
        }
        let Some(rp) = self.replanner.clone() else {
            self.say(
                mav::MavSeverity::MAV_SEVERITY_WARNING,
                &format!("{what}: re-planning unavailable, change ignored"),
            );
            return;
        };
        let ids: Vec<SystemId> = self.vehicles.keys().copied().collect();
        let live = self.live_keepouts.clone();
        let (tx, rx) = mpsc::channel();
        let job = move || {
            // The receiver may be gone (the daemon stopping): nothing to tell then.
            let _ = tx.send(rp.replan_fleet(&ids, &settings, &live));
        };
        match std::thread::Builder::new().name("replan".into()).spawn(job) {
            Ok(_) => self.replans.running = Some((rx, settings, what)),
            Err(e) => {
                tracing::warn!(error = %e, "cannot start the re-plan thread");
                self.say(
                    mav::MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("{what}: re-plan not started: {e}"),
                );
            }
        }
    }

    /// Applies a finished re-plan, and starts the one asked for meanwhile.
    pub(super) fn poll_replan(&mut self, wall: Duration) {
        let Some((rx, settings, what)) = &self.replans.running else {
            return;
        };
        let (settings, what) = (*settings, *what);
        let outcome = match rx.try_recv() {
            Ok(o) => o,
            Err(TryRecvError::Empty) => return,
            Err(TryRecvError::Disconnected) => Err(ReplanError {
                reason: "the re-plan thread stopped without an answer".into(),
                endangered: Vec::new(),
            }),
        };
        self.replans.running = None;
        self.apply_replan(wall, settings, what, outcome);
        if let Some(next) = self.replans.again.take() {
            let now = *self.component.settings();
            self.replan_all(now, next);
        }
    }

    /// New plans to the vehicles, or the refusal announced and the endangered held.
    fn apply_replan(&mut self, wall: Duration, settings: Settings, what: &str, outcome: Outcome) {
        match outcome {
            Ok(plans) => {
                let n = plans.len();
                for (id, plan) in plans {
                    self.neighbours.replanned(id, plan.clone());
                    if let Some(v) = self.vehicles.get_mut(&id) {
                        v.replace_plan(wall, plan, settings.speed);
                    }
                }
                tracing::info!(what, replanned = n, "fleet re-planned");
                self.say(
                    mav::MavSeverity::MAV_SEVERITY_INFO,
                    &format!("{what}: {n} vehicles re-planned"),
                );
                self.collect();
            }
            Err(e) => {
                tracing::warn!(what, error = %e, endangered = ?e.endangered, "re-plan refused");
                self.say(
                    mav::MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("{what}: re-plan refused: {}", e.reason),
                );
                for id in &e.endangered {
                    let Some(v) = self.vehicles.get_mut(id) else {
                        continue;
                    };
                    // A vehicle not flying the patrol refuses the pause: nothing to hold.
                    if v.command(wall, VehicleCommand::Pause).is_ok() {
                        self.outputs.push(FleetOutput::Send(statustext(
                            mav::MavSeverity::MAV_SEVERITY_WARNING,
                            &format!("V{} held: its plan enters a keep-out", id.0),
                        )));
                    }
                }
                self.collect();
            }
        }
    }

    /// A message of any length: one STATUSTEXT when it fits, else 50-byte chunks with one
    /// `id` and their `chunk_seq` (MAVLink 2's long STATUSTEXT, which pymavlink and ground
    /// stations join; the last chunk is shorter than 50 bytes or ends with a NUL).
    fn say(&mut self, sev: mav::MavSeverity, text: &str) {
        if text.len() <= 50 {
            self.outputs.push(FleetOutput::Send(statustext(sev, text)));
            return;
        }
        self.text_id = self.text_id.wrapping_add(1).max(1);
        let mut rest = text;
        let mut seq = 0u8;
        while !rest.is_empty() {
            let mut end = rest.len().min(50);
            while !rest.is_char_boundary(end) {
                end -= 1;
            }
            let mut chunk = statustext(sev, &rest[..end]);
            if let crate::vehicle::MavMessage::STATUSTEXT(d) = &mut chunk {
                d.id = self.text_id;
                d.chunk_seq = seq;
            }
            self.outputs.push(FleetOutput::Send(chunk));
            rest = &rest[end..];
            seq = seq.saturating_add(1);
        }
        if text.len().is_multiple_of(50) {
            // A full last chunk has no NUL: an empty one ends the message.
            let mut end = statustext(sev, "");
            if let crate::vehicle::MavMessage::STATUSTEXT(d) = &mut end {
                d.id = self.text_id;
                d.chunk_seq = seq;
            }
            self.outputs.push(FleetOutput::Send(end));
        }
    }
}
