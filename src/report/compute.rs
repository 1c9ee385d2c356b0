//! The metrics of loaded logs, and the pictures' inputs.

use super::*;
use crate::keepout::{self, Keepout};
use crate::vehicle::State;

/// Positions used for separation and coverage: truth when present, else the flight log's
/// measured positions, on the vehicle's boot clock.
pub(super) fn position_track(log: &VehicleLog) -> TrackBuf {
    match &log.truth {
        Some(tr) => {
            // Only the span the daemon logged: before and after, the vehicle was not flown.
            let (t0, t1) = match (log.rows.first(), log.rows.last()) {
                (Some(a), Some(b)) => (boot_s(a), boot_s(b)),
                _ => return Vec::new(),
            };
            tr.iter()
                .filter(|(t, _)| *t >= t0 && *t <= t1)
                .copied()
                .collect()
        }
        None => log
            .rows
            .iter()
            .filter(|r| metrics::finite(&r.pos))
            .map(|r| (boot_s(r), r.pos))
            .collect(),
    }
}

/// Flown position at each row's time (truth interpolated at the row, or the row's `pos`).
pub(super) fn flown_at_rows(log: &VehicleLog, max_gap: f64) -> Vec<Option<Vector3<f64>>> {
    match &log.truth {
        Some(tr) => {
            let mut it = Interpolator::new(tr, max_gap);
            log.rows.iter().map(|r| it.at(boot_s(r))).collect()
        }
        None => log
            .rows
            .iter()
            .map(|r| metrics::finite(&r.pos).then_some(r.pos))
            .collect(),
    }
}

/// The metrics of loaded logs (no files touched): the band from the fleet's patrol setpoints,
/// each vehicle's metrics and coverage, then the fleet's.
pub fn analyze(
    mission: &MissionInfo,
    logs: &[VehicleLog],
    opts: &ReportOptions,
    notes: &mut Vec<String>,
) -> Result<FlightReport, ReportError> {
    check_options(opts)?;
    let band = fit_band(mission, logs, opts, notes);
    let mut fleet_flown: Option<CellSet> = None;
    let mut fleet_planned: Option<CellSet> = None;
    let mut vehicles = Vec::new();
    for log in logs {
        let (report, cells) = vehicle_report(mission, log, band.as_ref(), opts);
        if let Some((f, p)) = cells {
            union_into(&mut fleet_flown, f);
            union_into(&mut fleet_planned, p);
        }
        vehicles.push(report);
    }
    let extent = band.as_ref().map(|b| b.extent());
    let mut fleet = fleet_separation(mission, logs, opts);
    fleet.coverage = fleet_flown.as_ref().map(Coverage::from);
    fleet.planned_coverage = fleet_planned.as_ref().map(Coverage::from);
    fleet.grid = opts.grid;
    fleet.extent_a = extent.map(|e| e.0);
    fleet.extent_b = extent.map(|e| e.1);
    fleet.setpoints_outside_fence = vehicles.iter().map(|v| v.setpoints_outside_fence).sum();
    match &mission.keepout_price {
        Some(Ok(p)) => fleet.keepout_price = Some(p.clone()),
        Some(Err(e)) => notes.push(format!("keep-out coverage price not computed: {e}")),
        None => {}
    }
    Ok(FlightReport {
        dir: PathBuf::new(),
        mission: mission.name.clone(),
        vehicles,
        fleet,
        plots: Vec::new(),
        notes: Vec::new(),
    })
}

fn check_options(opts: &ReportOptions) -> Result<(), ReportError> {
    if opts.grid == 0 || opts.grid > 1000 {
        return Err(ReportError::Options(format!(
            "grid must be 1..=1000 cells per side (got {})",
            opts.grid
        )));
    }
    if !(opts.dt.is_finite() && opts.dt > 0.0 && opts.max_gap.is_finite() && opts.max_gap > 0.0) {
        return Err(ReportError::Options(
            "dt and max_gap must be finite and > 0".into(),
        ));
    }
    Ok(())
}

/// The patrol setpoints of one log (the band's extent and the planned coverage).
fn planned_patrol(log: &VehicleLog) -> impl Iterator<Item = Vector3<f64>> + '_ {
    log.rows
        .iter()
        .filter(|r| is_patrol(r) && metrics::finite(&r.sp_pos))
        .map(|r| r.sp_pos)
}

/// The surveillance band over every patrol setpoint of the fleet, or a note why there is none.
fn fit_band(
    mission: &MissionInfo,
    logs: &[VehicleLog],
    opts: &ReportOptions,
    notes: &mut Vec<String>,
) -> Option<Band> {
    let planned_points = || logs.iter().flat_map(planned_patrol);
    if planned_points().next().is_none() {
        notes.push("coverage not computed: no patrol setpoints".into());
        return None;
    }
    match Band::fit(
        mission.stations.clone(),
        mission.scale,
        opts.grid,
        planned_points(),
    ) {
        Ok(b) => Some(b),
        Err(e) => {
            notes.push(format!("coverage not computed: {e}"));
            None
        }
    }
}

fn union_into(fleet: &mut Option<CellSet>, cells: CellSet) {
    match fleet {
        Some(s) => s.union_with(&cells),
        None => *fleet = Some(cells),
    }
}

/// One vehicle's metrics, and its flown and planned cells when there is a band.
fn vehicle_report(
    mission: &MissionInfo,
    log: &VehicleLog,
    band: Option<&Band>,
    opts: &ReportOptions,
) -> (VehicleReport, Option<(CellSet, CellSet)>) {
    let flown = flown_at_rows(log, opts.max_gap);
    let tracking_log = tracking_stats(&log.rows);
    let tracking_truth = log
        .truth
        .as_ref()
        .and_then(|tr| truth_tracking_stats(&log.rows, tr, opts.max_gap));
    let (source, tracking) = if log.truth.is_some() {
        (Source::Truth, tracking_truth)
    } else {
        (Source::FlightLog, tracking_log)
    };
    let states = state_durations(&log.rows);
    let patrol_s = states
        .get(&State::Patrol.to_string())
        .copied()
        .unwrap_or(0.0);
    let flown_patrol = log
        .rows
        .iter()
        .zip(&flown)
        .filter(|(r, _)| is_patrol(r))
        .filter_map(|(_, p)| *p);
    let cells = band.map(|b| (b.occupied(flown_patrol), b.occupied(planned_patrol(log))));
    let report = VehicleReport {
        id: log.vehicle.id,
        log: log.path.clone(),
        rows: log.rows.len(),
        source,
        tracking,
        tracking_log,
        tracking_truth,
        patrol_s,
        total_s: total_duration(&log.rows),
        states,
        stations_visited: stations_visited(&log.rows).len(),
        cycles_flown: station_changes(&log.rows) as f64 / mission.cycle_len.max(1) as f64,
        steps: mission.steps,
        coverage: cells.as_ref().map(|(f, _)| Coverage::from(f)),
        planned_coverage: cells.as_ref().map(|(_, p)| Coverage::from(p)),
        setpoints_outside_fence: mission
            .fence
            .count_outside(log.rows.iter().map(|r| r.sp_pos)),
        positions_outside_fence: mission.fence.count_outside(flown.iter().flatten().copied()),
        keepout_setpoints: in_margins(&mission.keepouts, log.rows.iter().map(|r| r.sp_pos)),
        keepout_positions: in_margins(&mission.keepouts, flown.iter().flatten().copied()),
        keepout_closest: nearest_volume(&mission.keepouts, flown.iter().flatten().copied()),
    };
    (report, cells)
}

/// The fleet's clock, start and closest approach (its coverage is filled in by [`analyze`]).
fn fleet_separation(
    mission: &MissionInfo,
    logs: &[VehicleLog],
    opts: &ReportOptions,
) -> FleetReport {
    let wall = fleet_wall_clock(logs);
    let clock = if wall.is_some() {
        Clock::Wall
    } else {
        Clock::Boot
    };
    let tracks: Vec<(u8, TrackBuf)> = logs
        .iter()
        .map(|l| {
            // Boot seconds to fleet seconds: the vehicle's boot, later than the first's by
            // that much wall time, at the fleet's pace.
            let offset = match (l.clock, wall) {
                (Some(f), Some(w)) => (f.wall_at_boot - w.wall_at_boot) * w.speedup,
                _ => 0.0,
            };
            let tr = position_track(l)
                .into_iter()
                .map(|(t, p)| (t + offset, p))
                .collect();
            (l.vehicle.id, tr)
        })
        .collect();
    let refs: Vec<(u8, &Track)> = tracks.iter().map(|(k, v)| (*k, v.as_slice())).collect();
    let separation = min_separation(&refs, opts.dt, opts.max_gap);
    let start = refs
        .iter()
        .filter_map(|(_, tr)| tr.first().map(|s| s.0))
        .reduce(f64::min);
    FleetReport {
        clock,
        wall,
        start,
        separation,
        required_separation: mission.min_separation,
        separation_ok: separation.map(|s| s.distance >= mission.min_separation),
        coverage: None,
        planned_coverage: None,
        grid: opts.grid,
        extent_a: None,
        extent_b: None,
        setpoints_outside_fence: 0,
        keepout_price: None,
    }
}

/// Finite points within a keep-out's margin.
fn in_margins(zones: &[Keepout], points: impl Iterator<Item = Vector3<f64>>) -> usize {
    points
        .filter(|p| metrics::finite(p) && keepout::violated(zones, p).is_some())
        .count()
}

/// The keep-out a finite point comes nearest to (by distance to its volume) and that distance.
fn nearest_volume(
    zones: &[Keepout],
    points: impl Iterator<Item = Vector3<f64>>,
) -> Option<(String, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for p in points.filter(metrics::finite) {
        for (k, z) in zones.iter().enumerate() {
            let d = z.shape.distance(&p);
            if best.is_none_or(|b| d < b.1) {
                best = Some((k, d));
            }
        }
    }
    best.map(|(k, d)| (zones[k].name.clone(), d))
}

/// The fleet clock when the tlog fits every vehicle's boot clock: vehicle seconds from the
/// earliest boot, at the vehicles' mean speedup (one simulator runs them all at one pace; real
/// clocks all run at 1), as the wall clock against it.
fn fleet_wall_clock(logs: &[VehicleLog]) -> Option<ClockFit> {
    let fits: Vec<ClockFit> = logs.iter().map(|l| l.clock).collect::<Option<_>>()?;
    let wall_at_boot = fits.iter().map(|f| f.wall_at_boot).reduce(f64::min)?;
    let speedup = fits.iter().map(|f| f.speedup).sum::<f64>() / fits.len() as f64;
    Some(ClockFit {
        wall_at_boot,
        speedup,
    })
}

/// The pictures' inputs from the logs and the report.
pub fn plot_data(mission: &MissionInfo, logs: &[VehicleLog], report: &FlightReport) -> PlotData {
    let vehicles = logs
        .iter()
        .zip(&report.vehicles)
        .map(|(log, vr)| {
            let planned = log.rows.iter().map(|r| r.sp_pos).collect();
            let flown = position_track(log).into_iter().map(|(_, p)| p).collect();
            let error = match (&log.truth, vr.source) {
                (Some(tr), Source::Truth) => {
                    let mut it = Interpolator::new(tr, 1.0);
                    log.rows
                        .iter()
                        .filter(|r| is_patrol(r))
                        .filter_map(|r| Some((boot_s(r), (it.at(boot_s(r))? - r.sp_pos).norm())))
                        .collect()
                }
                _ => log
                    .rows
                    .iter()
                    .filter(|r| is_patrol(r))
                    .map(|r| (boot_s(r), r.err))
                    .collect(),
            };
            VehicleSeries {
                label: format!("vehicle {}", log.vehicle.id),
                planned,
                flown,
                error,
            }
        })
        .collect();
    let source = if report.vehicles.iter().any(|v| v.source == Source::Truth) {
        Source::Truth
    } else {
        Source::FlightLog
    };
    PlotData {
        title: mission.name.clone(),
        contour: mission.stations.iter().map(|s| s.position).collect(),
        vehicles,
        error_source: source.label().into(),
    }
}
