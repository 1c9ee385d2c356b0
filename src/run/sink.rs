//! Where the fleet loop's rows and events go: the flight logs ([`FlightLogs`]) and the
//! fleet's status ([`StatusBoard`]). Transitions and texts are logged by the vehicle machine
//! itself; this sink does not log them a second time.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use tokio::sync::watch;

use crate::daemon::{DaemonError, FleetSink, FleetView};
use crate::record::{FlightLogError, FlightLogs, FlightRow};
use crate::vehicle::{State, SystemId, TrackRow, VehicleEvent};
use crate::web::{LiveFrame, RecordedVehicle};

use super::replan::PlanTable;
use super::status::StatusBoard;

/// The run's [`FleetSink`].
#[derive(Debug)]
pub(crate) struct RunSink {
    logs: Option<FlightLogs>,
    plans: PlanTable,
    board: StatusBoard,
    /// The tlog recorder, to hear of its failure.
    pub(crate) tlog: Option<crate::record::TlogSink>,
    /// A recording failure was reported (it is reported once).
    alerted: bool,
    /// The live web view's feed, when `--web` serves one.
    pub(crate) web: Option<WebFeed>,
}

/// Where the run's frames for the live web view go, and what only the sink hears of (the
/// autopilots' texts).
#[derive(Debug)]
pub(crate) struct WebFeed {
    tx: watch::Sender<Option<Arc<LiveFrame>>>,
    last: Option<Instant>,
    texts: BTreeMap<SystemId, String>,
}

impl WebFeed {
    pub(crate) fn new(tx: watch::Sender<Option<Arc<LiveFrame>>>) -> Self {
        Self {
            tx,
            last: None,
            texts: BTreeMap::new(),
        }
    }
}

fn record_err(e: FlightLogError) -> DaemonError {
    DaemonError::Record(e.to_string())
}

impl RunSink {
    pub(crate) fn new(logs: Option<FlightLogs>, plans: PlanTable, board: StatusBoard) -> Self {
        Self {
            logs,
            plans,
            board,
            tlog: None,
            alerted: false,
            web: None,
        }
    }

    /// The plan's station at the row's time, while patrolling (the plan is sampled again).
    fn station(&self, vehicle: SystemId, row: &TrackRow) -> Option<usize> {
        if row.state != State::Patrol {
            return None;
        }
        let plans = self.plans.lock().ok()?;
        plans.get(&vehicle).map(|p| p.station_at(row.plan_time))
    }
}

impl FleetSink for RunSink {
    fn row(&mut self, vehicle: SystemId, row: &TrackRow) -> Result<(), DaemonError> {
        let station = self.station(vehicle, row);
        if let Some(logs) = &mut self.logs {
            logs.push(vehicle, FlightRow::from_track(row, station));
        }
        self.board.row(vehicle, row, station);
        Ok(())
    }

    fn batch_done(&mut self) -> Result<(), DaemonError> {
        if let Some(logs) = &mut self.logs {
            logs.send_if_due().map_err(record_err)?;
        }
        self.board.publish_if_due();
        Ok(())
    }

    fn event(&mut self, vehicle: SystemId, event: &VehicleEvent) -> Result<(), DaemonError> {
        match event {
            VehicleEvent::Transition { to, .. } => self.board.transition(vehicle, *to),
            VehicleEvent::AutopilotText { text, .. } => {
                if let Some(web) = &mut self.web {
                    web.texts.insert(vehicle, text.clone());
                }
            }
            VehicleEvent::Notice { .. } => {}
        }
        Ok(())
    }

    fn view_due(&mut self) -> bool {
        self.web.as_ref().is_some_and(|w| {
            w.last
                .is_none_or(|t| t.elapsed() >= crate::web::FRAME_EVERY)
        })
    }

    fn view(&mut self, view: FleetView) {
        let Some(web) = &mut self.web else {
            return;
        };
        web.last = Some(Instant::now());
        let status = self.board.current();
        let vehicles = status
            .vehicles
            .iter()
            .map(|v| {
                let id = SystemId(v.sysid);
                (
                    id,
                    RecordedVehicle {
                        station: v.station,
                        stations: v.stations,
                        duration: v.duration,
                        error: v.tracking_error,
                        text: web.texts.get(&id).cloned(),
                    },
                )
            })
            .collect();
        let finished = status.finished.map(|f| format!("{f:?}"));
        web.tx.send_replace(Some(Arc::new(LiveFrame {
            view,
            vehicles,
            finished,
        })));
    }

    fn alert(&mut self) -> Option<String> {
        if self.alerted {
            return None;
        }
        let flight = self
            .logs
            .as_ref()
            .and_then(FlightLogs::error)
            .map(|e| e.to_string());
        let tlog = self.tlog.as_ref().and_then(crate::record::TlogSink::failed);
        let e = flight.or(tlog.map(|e| e.to_string()))?;
        self.alerted = true;
        tracing::error!(error = %e, "logging failed; the flight goes on unrecorded");
        Some(format!("hyperpatrol: logging failed: {e}"))
    }

    fn flush(&mut self) -> Result<(), DaemonError> {
        self.board.publish_pending();
        match &mut self.logs {
            Some(logs) => logs.flush().map_err(record_err),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::sync::{Arc, Mutex};
    use std::time::Duration;

    use nalgebra::Vector3;
    use tokio::sync::watch;

    use super::*;
    use crate::record::{read_flight_log, FlightLogWriter, FlushPolicy};
    use crate::run::{Finish, FleetStatus, VehicleStatus};
    use crate::vehicle::TrajSample;

    fn row(i: usize, state: State) -> TrackRow {
        TrackRow {
            vehicle_time: 10.0 + i as f64 * 0.02,
            plan_time: i as f64 * 0.02,
            state,
            setpoint: TrajSample::hold(Vector3::new(i as f64, 2.0, 15.0), 0.0),
            position: None,
            velocity: None,
            tracking_error: None,
            feedforward: Default::default(),
        }
    }

    fn sink(
        logs: Option<FlightLogs>,
        status: FleetStatus,
    ) -> (RunSink, watch::Receiver<FleetStatus>) {
        let (tx, rx) = watch::channel(status.clone());
        let index = status
            .vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| (SystemId(v.sysid), i))
            .collect();
        let plans: PlanTable = Arc::new(Mutex::new(BTreeMap::new()));
        let board = StatusBoard::new(status, index, tx);
        (RunSink::new(logs, plans, board), rx)
    }

    fn vehicle(sysid: u8, state: State) -> VehicleStatus {
        VehicleStatus {
            sysid,
            state,
            plan_time: 0.0,
            duration: 100.0,
            tracking_error: None,
            station: None,
            stations: 12,
        }
    }

    /// `--exit-when-done` ends on the fleet status: only when no vehicle has anything left to
    /// do, and then Done only if every vehicle confirmed its end action.
    #[test]
    fn the_fleet_finishes_when_no_vehicle_is_left_in_our_hands() {
        let status = FleetStatus {
            vehicles: vec![vehicle(1, State::Patrol), vehicle(2, State::Patrol)],
            finished: None,
        };
        let (mut sink, rx) = sink(None, status);
        let mut after = |a: State, b: State| {
            assert!(sink.row(SystemId(1), &row(0, a)).is_ok());
            assert!(sink.row(SystemId(2), &row(0, b)).is_ok());
            assert!(sink.batch_done().is_ok());
            rx.borrow().finished
        };
        assert_eq!(after(State::Done, State::Patrol), None);
        assert_eq!(after(State::Done, State::LinkLost), None);
        assert_eq!(
            after(State::Done, State::PilotOverride),
            Some(Finish::Abandoned)
        );
        assert_eq!(
            after(State::Interrupted, State::Failed),
            Some(Finish::Failed)
        );
        // A vehicle started again after an override is back in our hands.
        assert_eq!(after(State::Done, State::Transit), None);
        assert_eq!(after(State::Done, State::Done), Some(Finish::Done));
    }

    /// Rows are handed on in batches, but a flush (what the run does on SIGINT/SIGTERM and
    /// every other stop) writes every row recorded, up to the last one; and the status is
    /// published at once on a state change, and with the final progress at the flush.
    #[test]
    fn batched_rows_are_all_on_disk_after_the_flush() {
        let dir = std::env::temp_dir().join(format!("hp-logsink-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(std::fs::create_dir_all(&dir).is_ok());
        let path = dir.join("vehicle-1.csv");
        let f = std::fs::File::create(&path).unwrap_or_else(|e| panic!("{e}"));
        let w =
            FlightLogWriter::with_policy(f, &path, FlushPolicy::Every(Duration::from_millis(500)))
                .unwrap_or_else(|e| panic!("{e}"));
        let id = SystemId(1);
        let logs = FlightLogs::start(BTreeMap::from([(id, w)])).unwrap_or_else(|e| panic!("{e}"));
        let status = FleetStatus {
            vehicles: vec![vehicle(1, State::Transit)],
            finished: None,
        };
        let (mut sink, mut rx) = sink(Some(logs), status);
        let n = 1234;
        for i in 0..n {
            let state = if i < 10 {
                State::Transit
            } else {
                State::Patrol
            };
            assert!(sink.row(id, &row(i, state)).is_ok());
            assert!(sink.batch_done().is_ok());
            if i == 10 {
                // The state change is published with the batch that carried it.
                assert!(rx.has_changed().unwrap_or(false));
                assert_eq!(rx.borrow_and_update().vehicles[0].state, State::Patrol);
            }
        }
        assert!(sink.flush().is_ok());
        let back = read_flight_log(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.len(), n);
        assert_eq!(back[n - 1].sp_pos.x, (n - 1) as f64);
        assert!(back.iter().enumerate().all(|(i, r)| r.sp_pos.x == i as f64));
        let last = rx.borrow_and_update().vehicles[0].plan_time;
        assert_eq!(last, (n - 1) as f64 * 0.02);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
