//! The report's pictures, each as SVG and PNG: planned vs flown paths (3-D, XY, XZ) and
//! tracking error over time. The drawing is the `plot` module's; this file only turns the
//! report's data into its inputs.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::ReportError;
use crate::plot::{self, PlotError, VehiclePaths, View};

/// Most points drawn per series: a long log is thinned evenly (the file stays small and the
/// picture does not change visibly).
const MAX_POINTS: usize = 4000;

/// One vehicle's data for the pictures (mission ENU metres, seconds).
#[derive(Debug, Clone, Default)]
pub struct VehicleSeries {
    /// Legend label.
    pub label: String,
    /// Setpoint positions in order (the planned path as flown by the daemon).
    pub planned: Vec<Vector3<f64>>,
    /// Measured (or true) positions in order.
    pub flown: Vec<Vector3<f64>>,
    /// `(time, tracking error)`.
    pub error: Vec<(f64, f64)>,
}

/// The pictures' inputs.
#[derive(Debug, Clone, Default)]
pub struct PlotData {
    /// Title prefix (mission name).
    pub title: String,
    /// Station positions (drawn as the contour).
    pub contour: Vec<Vector3<f64>>,
    pub vehicles: Vec<VehicleSeries>,
    /// Where the error series comes from ("ground truth" or "flight log").
    pub error_source: String,
}

/// Base names of the pictures (each written as `.svg` and `.png`).
pub const PLOT_NAMES: [&str; 4] = ["paths-3d", "paths-xy", "paths-xz", "tracking-error"];

fn thin<T: Copy>(v: &[T]) -> Vec<T> {
    if v.len() <= MAX_POINTS {
        return v.to_vec();
    }
    let step = v.len().div_ceil(MAX_POINTS);
    let mut out: Vec<T> = v.iter().step_by(step).copied().collect();
    if let Some(last) = v.last() {
        out.push(*last);
    }
    out
}

fn enu(points: &[Vector3<f64>]) -> Vec<[f64; 3]> {
    thin(points).iter().map(|p| [p.x, p.y, p.z]).collect()
}

/// Draws one picture as `<dir>/<name>.svg` and `.png`, returning both paths.
fn both(
    dir: &Path,
    name: &str,
    draw: impl Fn(&Path) -> Result<(), PlotError>,
) -> Result<[PathBuf; 2], ReportError> {
    let files = ["svg", "png"].map(|ext| dir.join(format!("{name}.{ext}")));
    for file in &files {
        draw(file).map_err(|e| ReportError::Plot {
            path: file.clone(),
            reason: match e {
                PlotError::Draw { message, .. } => message,
                other => other.to_string(),
            },
        })?;
    }
    Ok(files)
}

/// Writes every picture into `dir`; returns the files written.
pub fn write_plots(dir: &Path, d: &PlotData) -> Result<Vec<PathBuf>, ReportError> {
    let stations = enu(&d.contour);
    let planned: Vec<Vec<[f64; 3]>> = d.vehicles.iter().map(|v| enu(&v.planned)).collect();
    let flown: Vec<Vec<[f64; 3]>> = d.vehicles.iter().map(|v| enu(&v.flown)).collect();
    let vehicles: Vec<VehiclePaths> = d
        .vehicles
        .iter()
        .zip(planned.iter().zip(&flown))
        .map(|(v, (planned, flown))| VehiclePaths {
            label: &v.label,
            planned,
            flown,
        })
        .collect();
    let views = [
        (View::ThreeD, "3-D, E/U/N m"),
        (View::Xy, "E-N"),
        (View::Xz, "E-U"),
    ];
    let mut out = Vec::new();
    for (name, (view, what)) in PLOT_NAMES.iter().zip(views) {
        let title = format!("{}: planned vs flown ({what})", d.title);
        out.extend(both(dir, name, |file| {
            plot::planned_vs_flown_view(&stations, &vehicles, view, &title, file)
        })?);
    }
    let errors: Vec<Vec<(f64, f64)>> = d.vehicles.iter().map(|v| thin(&v.error)).collect();
    let series: Vec<(&str, &[(f64, f64)])> = d
        .vehicles
        .iter()
        .zip(&errors)
        .map(|(v, e)| (v.label.as_str(), e.as_slice()))
        .collect();
    let title = format!("{}: tracking error ({})", d.title, d.error_source);
    out.extend(both(dir, PLOT_NAMES[3], |file| {
        plot::magnitude_over_time(&series, ["vehicle time (s)", "error (m)"], &title, file)
    })?);
    Ok(out)
}
