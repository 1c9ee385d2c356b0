//! Reading a log directory's flight logs, truth and tlog clocks for the report.

use super::*;
use crate::vehicle::State;

/// Reads the flight logs (and truth, and the tlog's clocks) of every vehicle of the mission.
/// Missing logs are notes unless no vehicle has one.
pub fn load_logs(
    ld: &LogDir,
    mission: &MissionInfo,
    notes: &mut Vec<String>,
) -> Result<Vec<VehicleLog>, ReportError> {
    let ids: Vec<u8> = mission.vehicles.iter().map(|v| v.id).collect();
    let mut logs = Vec::new();
    let mut first_missing = None;
    let mut first_empty = None;
    for (i, v) in mission.vehicles.iter().enumerate() {
        let path = ld.vehicle_log(&ids, i);
        if !path.is_file() {
            notes.push(format!(
                "vehicle {}: no flight log {}",
                v.id,
                path.display()
            ));
            first_missing.get_or_insert(path);
            continue;
        }
        let read = read_flight_log_tolerant(&path)?;
        let rows = read.rows;
        if read.torn_tail {
            notes.push(format!(
                "vehicle {}: {} ends inside a row (left out): the daemon did not stop cleanly",
                v.id,
                path.display()
            ));
        }
        let ended = ld.dir().join(END_FILE).is_file();
        if let Some(last) = rows.last().filter(|r| !ended && still_flying(r.state)) {
            notes.push(format!(
                "vehicle {}: the flight was cut short: the log ends in {} at t = {:.1} s \
                 and the daemon never wrote {END_FILE} (killed or crashed mid-flight)",
                v.id, last.state, last.t
            ));
        }
        if rows.is_empty() {
            notes.push(format!("vehicle {}: {} has no rows", v.id, path.display()));
            first_empty.get_or_insert(path);
            continue;
        }
        logs.push(VehicleLog {
            vehicle: *v,
            path,
            rows,
            truth: None,
            clock: None,
        });
    }
    if logs.is_empty() {
        return Err(match (first_empty, first_missing) {
            (Some(path), _) => ReportError::EmptyLog { path },
            (None, Some(path)) => ReportError::Missing {
                what: "flight log",
                path,
            },
            (None, None) => ReportError::Missing {
                what: "vehicle in the mission",
                path: ld.mission(),
            },
        });
    }
    let unique = |id: u8| ids.iter().filter(|&&x| x == id).count() == 1;
    let truth_path = ld.truth();
    if truth_path.is_file() {
        let truth = read_truth(&truth_path)?;
        for log in &mut logs {
            let id = log.vehicle.id;
            match (truth.get(&id), log.vehicle.home, unique(id)) {
                (Some(tr), Some(home), true) => {
                    log.truth = Some(truth_to_mission(tr, home));
                }
                (None, _, _) => notes.push(format!("vehicle {id}: not in {TRUTH_FILE}")),
                (_, None, _) => notes.push(format!(
                    "vehicle {id}: truth ignored (global origin: no home in the mission frame)"
                )),
                (_, _, false) => notes.push(format!(
                    "vehicle {id}: truth ignored (system id shared by several vehicles)"
                )),
            }
        }
    }
    let tlog_path = ld.tlog();
    if tlog_path.is_file() {
        let pairs = read_clock_pairs(&tlog_path)?;
        if let Some(why) = &pairs.stopped {
            notes.push(format!("{TLOG_FILE}: read stopped early: {why}"));
        }
        let all_known = logs
            .iter()
            .all(|l| unique(l.vehicle.id) && pairs.fits.contains_key(&l.vehicle.id));
        if all_known && logs.len() > 1 {
            for log in &mut logs {
                log.clock = pairs.fits.get(&log.vehicle.id).copied();
            }
        } else if logs.len() > 1 {
            notes.push(format!(
                "{TLOG_FILE} lacks timed messages of some vehicle: boot clocks taken as one clock"
            ));
        }
    }
    Ok(logs)
}

/// Whether a logged state is one in which the daemon was flying the vehicle: a log that ends
/// there ends mid-flight (a clean end leaves Done, Failed, an override or a release).
fn still_flying(state: State) -> bool {
    matches!(
        state,
        State::Arming
            | State::TakingOff
            | State::PreStream
            | State::ModeSwitch
            | State::Transit
            | State::Patrol
            | State::Paused(_)
            | State::Ending(_)
    )
}
