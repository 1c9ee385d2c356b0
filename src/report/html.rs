//! `hyperpatrol report DIR --html`: the live view's picture of a finished flight, as one
//! self-contained HTML file (`DIR/report.html`): the mission's scene, every vehicle's flown
//! track and setpoints in top and side view, and its tracking error over time, with the
//! flight's numbers on hover. The data is embedded as JSON, the script and style inline: the
//! file opens anywhere, offline, and can be mailed.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{vehicle_log_file, ReportError, MISSION_FILE};
use crate::mission::Mission;
use crate::record::{read_flight_log, FlightRow};

/// The file written into the log directory.
pub const HTML_FILE: &str = "report.html";
/// Rows kept per vehicle (evenly spaced over the log): enough for the eye and the hover, small
/// enough that a long flight's file stays a few megabytes at most.
const MAX_ROWS: usize = 4000;

const TEMPLATE: &str = include_str!("assets/report.html");
const SCRIPT: &str = include_str!("assets/report.js");
const STYLE: &str = include_str!("../web/assets/style.css");

#[derive(Serialize)]
struct Data {
    #[serde(flatten)]
    scene: crate::web::Scene,
    states: Vec<String>,
    vehicles: Vec<VehicleData>,
}

/// One vehicle's rows, column by column (the file is a third of the size of row objects).
#[derive(Serialize, Default)]
struct VehicleData {
    id: u8,
    /// Vehicle time (s since its boot).
    time: Vec<f64>,
    /// Plan time (s).
    t: Vec<f64>,
    /// Index into `states`.
    state: Vec<usize>,
    /// Flown position, `null` where the row had none.
    pos: Vec<Option<[f64; 3]>>,
    /// Setpoint.
    sp: Vec<[f64; 3]>,
    /// Tracking error (m), `null` where unknown.
    err: Vec<Option<f64>>,
    /// Station (0-based) while patrolling.
    station: Vec<Option<usize>>,
}

fn point(v: &nalgebra::Vector3<f64>) -> Option<[f64; 3]> {
    v.iter().all(|c| c.is_finite()).then(|| crate::web::arr(v))
}

fn vehicle(id: u8, rows: &[FlightRow], states: &mut Vec<String>) -> VehicleData {
    let step = rows.len().div_ceil(MAX_ROWS).max(1);
    let mut d = VehicleData {
        id,
        ..Default::default()
    };
    for r in rows.iter().step_by(step) {
        let name = r.state.to_string();
        let s = match states.iter().position(|n| *n == name) {
            Some(i) => i,
            None => {
                states.push(name);
                states.len() - 1
            }
        };
        d.time.push(f64::from(r.time_boot_ms) / 1000.0);
        d.t.push(crate::web::cm(r.t));
        d.state.push(s);
        d.pos.push(point(&r.pos));
        d.sp.push(point(&r.sp_pos).unwrap_or([f64::NAN; 3]));
        d.err
            .push(r.err.is_finite().then(|| (r.err * 1000.0).round() / 1000.0));
        d.station.push(r.station);
    }
    d
}

/// The page's text: the template with the style, the data and the script put in. The JSON is
/// made safe inside `<script>` (no `</` can close it early).
fn page(data: &Data) -> Result<String, serde_json::Error> {
    let json = serde_json::to_string(data)?.replace("</", "<\\/");
    // The data last: a mission name cannot hold a placeholder that is replaced after it.
    Ok(TEMPLATE
        .replacen("/*STYLE*/", STYLE, 1)
        .replacen("/*DRAW*/", crate::web::DRAW_JS, 1)
        .replacen("/*SCRIPT*/", SCRIPT, 1)
        .replacen("/*DATA*/null", &json, 1))
}

/// Writes `dir/report.html` for the flight logged in `dir`; returns its path.
pub fn write(dir: &Path) -> Result<PathBuf, ReportError> {
    let path = dir.join(MISSION_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    let m = Mission::from_toml_str(&text).map_err(|e| ReportError::Mission {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    let ids: Vec<u8> = m.vehicles.iter().map(|v| v.id.0).collect();
    let mut states = Vec::new();
    let mut vehicles = Vec::new();
    for (i, id) in ids.iter().enumerate() {
        let log = dir.join(vehicle_log_file(&ids, i));
        if !log.is_file() {
            continue; // flown by another companion
        }
        let rows = read_flight_log(&log)?;
        vehicles.push(vehicle(*id, &rows, &mut states));
    }
    if vehicles.is_empty() {
        return Err(ReportError::Missing {
            what: "flight log",
            path: dir.join(vehicle_log_file(&ids, 0)),
        });
    }
    let data = Data {
        scene: crate::web::scene(&m),
        states,
        vehicles,
    };
    let html = page(&data).map_err(|e| ReportError::Mission {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    let out = dir.join(HTML_FILE);
    std::fs::write(&out, html).map_err(|source| ReportError::Io {
        path: out.clone(),
        source,
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::State;
    use nalgebra::Vector3;

    fn row(i: usize, state: State) -> FlightRow {
        FlightRow {
            t: i as f64 * 0.1,
            time_boot_ms: 1000 + i as u32 * 100,
            state,
            sp_pos: Vector3::new(i as f64, 0.0, 10.0),
            sp_vel: Vector3::zeros(),
            sp_acc: Vector3::zeros(),
            sp_yaw: 0.0,
            pos: if i == 0 {
                Vector3::from_element(f64::NAN)
            } else {
                Vector3::new(i as f64, 0.25, 10.0)
            },
            vel: Vector3::zeros(),
            err: if i == 0 { f64::NAN } else { 0.25 },
            station: (state == State::Patrol).then_some(i % 4),
            ff_drag: 0.0,
            ff_lag: 0.0,
            ff_advance: 0.0,
            ff_acc: Vector3::zeros(),
            ff_vel: Vector3::zeros(),
        }
    }

    #[test]
    fn a_long_log_is_thinned_evenly_and_states_are_named_once() {
        let rows: Vec<FlightRow> = (0..10_000)
            .map(|i| {
                row(
                    i,
                    if i < 100 {
                        State::Transit
                    } else {
                        State::Patrol
                    },
                )
            })
            .collect();
        let mut states = Vec::new();
        let d = vehicle(3, &rows, &mut states);
        assert!(
            d.t.len() <= MAX_ROWS && d.t.len() >= MAX_ROWS / 2,
            "{}",
            d.t.len()
        );
        assert_eq!(states, vec!["Transit".to_string(), "Patrol".to_string()]);
        assert_eq!(d.pos[0], None);
        assert_eq!(d.err[0], None);
        assert_eq!(d.err[1], Some(0.25));
        assert!((d.time[1] - d.time[0] - 0.3).abs() < 1e-9);
    }

    #[test]
    fn the_embedded_data_cannot_close_its_script_early() {
        let data = Data {
            scene: crate::web::Scene {
                mission: "</script><script>alert(1)/*SCRIPT*/".into(),
                ..Default::default()
            },
            states: vec![],
            vehicles: vec![],
        };
        let html = page(&data).unwrap_or_default();
        assert!(!html.contains("</script><script>alert"));
        assert!(html.contains("<\\/script><script>alert"));
        assert!(!html.contains("/*DATA*/"));
        assert!(!html.contains("/*DRAW*/"));
        // Only the mission's own text still says it.
        assert_eq!(html.matches("/*SCRIPT*/").count(), 1);
    }
}
