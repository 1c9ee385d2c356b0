//! `analyze adversary --flight DIR`: the patrol as it was flown, from the daemon's flight logs
//! (`run --log-dir` or `demo --out`), scored like its plans. An observer watches the flown
//! positions; the mission file's observer (ii) predicts them with the plans, which a flight
//! follows to its tracking error (a few decimetres, against a 10 m sensor range).

use std::path::Path;

use anyhow::Context;
use nalgebra::Vector3;

use super::{score_row, FilePredictions, Game, Row, Tracks};
use crate::mission::Mission;
use crate::record::{read_flight_log, vehicle_log_file, FlightRow};
use crate::vehicle::State;

/// The clock a flight is sampled on: the plans' own on the bounce, where plan time is
/// patrol time; the vehicle's on a chaotic schedule, whose plan time runs back and forth
/// (patrol seconds from each vehicle's first patrol row, the fleet's schedule clock while
/// nothing slowed it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlightClock {
    Plan,
    Vehicle,
}

/// Every vehicle's reported positions while it patrolled, on `clock` (the rows' `t`, or
/// their vehicle time from the first patrol row, plus that row's `t`), sampled every `dt`
/// from 0 (the first patrol position before its first row) to the earliest last row over
/// the fleet, linearly between rows.
pub fn flown_tracks(
    dir: &Path,
    m: &Mission,
    dt: f64,
    clock: FlightClock,
) -> anyhow::Result<Tracks> {
    let ids: Vec<u8> = m.vehicles.iter().map(|v| v.id.0).collect();
    let mut rows = Vec::with_capacity(ids.len());
    for (i, id) in ids.iter().enumerate() {
        let path = dir.join(vehicle_log_file(&ids, i));
        let log = read_flight_log(&path)
            .with_context(|| format!("--flight: vehicle {id}'s flight log"))?;
        let patrol: Vec<&FlightRow> = log
            .iter()
            .filter(|r| r.state == State::Patrol && r.t.is_finite() && finite(r))
            .collect();
        if patrol.len() < 2 {
            anyhow::bail!(
                "--flight: vehicle {id} did not patrol in {} ({} rows, {} in Patrol)",
                path.display(),
                log.len(),
                patrol.len()
            );
        }
        let first = patrol[0];
        let time = |r: &FlightRow| match clock {
            FlightClock::Plan => r.t,
            FlightClock::Vehicle => {
                first.t + (f64::from(r.time_boot_ms) - f64::from(first.time_boot_ms)) / 1000.0
            }
        };
        rows.push(patrol.iter().map(|r| (time(r), r.pos)).collect::<Vec<_>>());
    }
    let end = rows
        .iter()
        .filter_map(|r| r.last().map(|l| l.0))
        .fold(f64::INFINITY, f64::min);
    let n = (end / dt).floor() as usize + 1;
    Ok(rows
        .iter()
        .map(|r| (0..n).map(|i| at(r, i as f64 * dt)).collect())
        .collect())
}

/// The row of `--flight DIR`: the flown positions scored, the mission file's observer
/// predicting them with the plans (`planned`), as far as the flight went.
pub(super) fn flown_row(
    dir: &std::path::Path,
    m: &crate::mission::Mission,
    planned: &Tracks,
    keyless: FilePredictions,
    points: &[Vector3<f64>],
    (g, origins): (&Game, usize),
) -> anyhow::Result<Row> {
    use crate::error::InvalidInput;
    let clock = match m.timing.schedule {
        crate::mission::Schedule::Bounce => FlightClock::Plan,
        crate::mission::Schedule::Chaotic { .. } => FlightClock::Vehicle,
    };
    let flown = flown_tracks(dir, m, g.dt, clock)?;
    let steps = flown.iter().map(Vec::len).min().unwrap_or(0);
    let flown_s = steps as f64 * g.dt;
    if flown_s <= g.observe_s + g.dwell_s {
        return Err(InvalidInput(format!(
            "--flight: {} has {flown_s:.0} s of patrol, not more than the watch and a dwell \
             ({:.0} s): fly longer or give a shorter --observe",
            dir.display(),
            g.observe_s + g.dwell_s
        ))
        .into());
    }
    let cut =
        |t: &Tracks| -> Tracks { t.iter().map(|v| v[..steps.min(v.len())].to_vec()).collect() };
    let (file, bare) = (cut(planned), keyless.without_key.map(cut));
    let predictions = FilePredictions {
        file: Some(&file),
        without_key: bare.as_ref(),
    };
    let label = format!(
        "flown ({})",
        dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    );
    Ok(score_row(label, &flown, predictions, points, g, origins))
}

fn finite(r: &FlightRow) -> bool {
    r.pos.iter().all(|c| c.is_finite())
}

/// The position at time `t` between the rows around it (rows in time order, as the daemon
/// writes them; a rejoin that moved the plan clock back is taken as it comes).
fn at(rows: &[(f64, Vector3<f64>)], t: f64) -> Vector3<f64> {
    let k = rows.partition_point(|r| r.0 <= t);
    match (k.checked_sub(1).and_then(|j| rows.get(j)), rows.get(k)) {
        (Some(a), Some(b)) if b.0 > a.0 => a.1 + (b.1 - a.1) * ((t - a.0) / (b.0 - a.0)),
        (Some(a), _) => a.1,
        (None, Some(b)) => b.1,
        (None, None) => Vector3::from_element(f64::NAN),
    }
}

#[cfg(test)]
mod tests {
    use super::super::sample_plans;
    use super::*;
    use crate::record::FlightLogWriter;

    /// Flight logs of `plans` in `dir`: rows k = 0..=n every 50 ms of vehicle time at plan
    /// time `at(k)`, in Patrol, at the plan's position there; after a Transit row far off
    /// the plans when `transit_first`.
    fn write_logs(
        dir: &Path,
        ids: &[u8],
        plans: &[crate::plan::Plan],
        n: u32,
        at: impl Fn(u32) -> f64,
        transit_first: bool,
    ) {
        for (i, p) in plans.iter().enumerate() {
            let mut log = FlightLogWriter::create(dir.join(vehicle_log_file(ids, i))).expect("log");
            if transit_first {
                let transit = FlightRow {
                    state: State::Transit,
                    pos: Vector3::new(99.0, 99.0, 99.0),
                    ..FlightRow::default()
                };
                log.write_row(&transit).expect("row");
            }
            for k in 0..=n {
                let t = at(k);
                let row = FlightRow {
                    t,
                    time_boot_ms: 30_000 + 50 * k,
                    state: State::Patrol,
                    pos: p.sample(t).pos,
                    ..FlightRow::default()
                };
                log.write_row(&row).expect("row");
            }
            log.flush().expect("flush");
        }
    }

    /// The largest distance between two tracks' positions at the same steps.
    fn farthest(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).norm())
            .fold(0.0, f64::max)
    }

    /// Flight logs written from the plans themselves (every 50 ms of plan time, the daemon's
    /// rate, with a transit row first): the flown tracks are the plans' samples, to the
    /// interpolation between rows.
    #[test]
    fn flown_tracks_follow_the_rows_and_fail_clearly_without_them() {
        let v =
            crate::preflight::validate(include_str!("../../../config/tower.toml")).expect("tower");
        let dir = std::env::temp_dir().join(format!("hp-adv-flight-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let ids: Vec<u8> = v.mission.vehicles.iter().map(|u| u.id.0).collect();
        let span = 60.0;
        write_logs(
            &dir,
            &ids,
            &v.plans,
            (span * 20.0) as u32,
            |k| f64::from(k) / 20.0,
            true,
        );
        let flown = flown_tracks(&dir, &v.mission, 0.5, FlightClock::Plan).expect("tracks");
        let plans = sample_plans(&v.plans, 0.5, span);
        assert_eq!(flown.len(), plans.len());
        for (f, p) in flown.iter().zip(&plans) {
            assert_eq!(f.len(), p.len());
            let worst = farthest(f, p);
            assert!(worst < 1e-9, "off the plan by {worst} m");
        }
        // A vehicle's log missing: the error names the file.
        std::fs::remove_file(dir.join(vehicle_log_file(&ids, 1))).expect("rm");
        let e = format!(
            "{:#}",
            flown_tracks(&dir, &v.mission, 0.5, FlightClock::Plan).expect_err("missing")
        );
        assert!(e.contains("vehicle 2"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A chaotic schedule's flight (its plan clock runs back and forth) is sampled on the
    /// vehicle clock: flight logs written at the plans' warped plan time every 50 ms of
    /// vehicle time give the fleet as the analysis plays it (`sample_fleet`).
    #[test]
    fn a_chaotic_flight_is_sampled_on_the_vehicle_clock() {
        use super::super::sample_fleet;
        use crate::timing::warp::Warp;
        let v =
            crate::preflight::validate(include_str!("../../../config/tower.toml")).expect("tower");
        let w = Warp::new(10.0, vec![1.0, 1.2, -0.4, 0.5, 1.0]).expect("a schedule");
        let dir = std::env::temp_dir().join(format!("hp-adv-chaotic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let ids: Vec<u8> = v.mission.vehicles.iter().map(|u| u.id.0).collect();
        write_logs(
            &dir,
            &ids,
            &v.plans,
            1200,
            |k| w.plan_time(f64::from(k) / 20.0),
            false,
        );
        let flown = flown_tracks(&dir, &v.mission, 0.5, FlightClock::Vehicle).expect("tracks");
        let played = sample_fleet(&v.plans, Some(&w), 0.5);
        for (f, p) in flown.iter().zip(&played) {
            assert_eq!(f.len(), 121);
            let worst = farthest(f, p);
            assert!(worst < 0.01, "off the played fleet by {worst} m");
        }
        // On the plan clock the same rows would be read out of order: not the flight.
        let muddled = flown_tracks(&dir, &v.mission, 0.5, FlightClock::Plan).expect("tracks");
        assert!(muddled[0].len() < 121);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
