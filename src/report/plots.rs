//! The report's pictures, drawn with plotters into SVG and PNG: planned vs flown paths (3-D,
//! XY, XZ) and tracking error over time. Text needs a font and the machine may have none, so
//! the DejaVu Sans font compiled into the binary is registered as `sans-serif` first.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;

use super::ReportError;

/// The font family the plots use (registered from the embedded DejaVu Sans).
const FONT: &str = "sans-serif";
/// Picture size, pixels.
const SIZE: (u32, u32) = (1000, 800);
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

fn ensure_font() -> Result<(), ReportError> {
    static FONT_OK: OnceLock<bool> = OnceLock::new();
    let ok = *FONT_OK
        .get_or_init(|| register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok());
    if ok {
        Ok(())
    } else {
        Err(ReportError::Plot {
            path: PathBuf::from(FONT),
            reason: "the embedded font could not be loaded".into(),
        })
    }
}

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

/// Range of the finite values, padded by 5 % (and at least ±1 around a single value).
fn range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    if hi - lo < 1e-9 {
        return lo - 1.0..hi + 1.0;
    }
    lo - pad..hi + pad
}

fn finite(p: &Vector3<f64>) -> bool {
    p.iter().all(|c| c.is_finite())
}

fn all_points(d: &PlotData) -> impl Iterator<Item = &Vector3<f64>> {
    d.contour
        .iter()
        .chain(
            d.vehicles
                .iter()
                .flat_map(|v| v.planned.iter().chain(&v.flown)),
        )
        .filter(|p| finite(p))
}

/// Splits a path at non-finite points so that a gap is not drawn as a straight jump.
fn runs<T>(pts: &[Vector3<f64>], f: impl Fn(&Vector3<f64>) -> T) -> Vec<Vec<T>> {
    let mut out = vec![Vec::new()];
    for p in thin(pts) {
        if finite(&p) {
            if let Some(last) = out.last_mut() {
                last.push(f(&p));
            }
        } else if out.last().is_some_and(|l| !l.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

type DrawResult = Result<(), String>;

fn colour(i: usize) -> RGBColor {
    let c = Palette99::pick(i).to_rgba();
    RGBColor(c.0, c.1, c.2)
}

/// A 2-D projection: `axes` picks the components (0 = E, 1 = N, 2 = U).
fn draw_projection<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &PlotData,
    axes: (usize, usize),
    names: (&str, &str),
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let xr = range(all_points(d).map(|p| p[axes.0]));
    let yr = range(all_points(d).map(|p| p[axes.1]));
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: planned vs flown ({}-{})", d.title, names.0, names.1),
            (FONT, 24),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(xr, yr)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(format!("{} (m)", names.0))
        .y_desc(format!("{} (m)", names.1))
        .label_style((FONT, 14))
        .draw()
        .map_err(e)?;
    let pick = |p: &Vector3<f64>| (p[axes.0], p[axes.1]);
    if !d.contour.is_empty() {
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(PointSeries::of_element(
                d.contour.iter().filter(|p| finite(p)).map(pick),
                2,
                grey.filled(),
                &|c, s, st| Circle::new(c, s, st),
            ))
            .map_err(e)?
            .label("stations")
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, grey.filled()));
    }
    for (i, v) in d.vehicles.iter().enumerate() {
        let c = colour(i);
        let light = c.mix(0.45);
        for (k, run) in runs(&v.planned, pick).into_iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(run, light.stroke_width(1)))
                .map_err(e)?;
            if k == 0 {
                s.label(format!("{} planned", v.label))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], light.stroke_width(2))
                    });
            }
        }
        for (k, run) in runs(&v.flown, pick).into_iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(run, c.stroke_width(2)))
                .map_err(e)?;
            if k == 0 {
                s.label(format!("{} flown", v.label)).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

fn draw_3d<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &PlotData) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    // plotters' 3-D y axis is up: plot (E, U, N).
    let xr = range(all_points(d).map(|p| p.x));
    let yr = range(all_points(d).map(|p| p.z));
    let zr = range(all_points(d).map(|p| p.y));
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: planned vs flown (3-D, E/U/N m)", d.title),
            (FONT, 24),
        )
        .margin(20)
        .build_cartesian_3d(xr, yr, zr)
        .map_err(e)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.35;
        p.yaw = 0.7;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FONT, 12))
        .draw()
        .map_err(e)?;
    let pick = |p: &Vector3<f64>| (p.x, p.z, p.y);
    if !d.contour.is_empty() {
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(PointSeries::of_element(
                d.contour.iter().filter(|p| finite(p)).map(pick),
                2,
                grey.filled(),
                &|c, s, st| Circle::new(c, s, st),
            ))
            .map_err(e)?
            .label("stations")
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, grey.filled()));
    }
    for (i, v) in d.vehicles.iter().enumerate() {
        let c = colour(i);
        let light = c.mix(0.45);
        for (k, run) in runs(&v.planned, pick).into_iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(run, light.stroke_width(1)))
                .map_err(e)?;
            if k == 0 {
                s.label(format!("{} planned", v.label))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], light.stroke_width(2))
                    });
            }
        }
        for (k, run) in runs(&v.flown, pick).into_iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(run, c.stroke_width(2)))
                .map_err(e)?;
            if k == 0 {
                s.label(format!("{} flown", v.label)).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

fn draw_error<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &PlotData) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let series = || d.vehicles.iter().flat_map(|v| v.error.iter());
    let xr = range(series().map(|p| p.0));
    let top = series()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let yr = 0.0..(top * 1.05).max(0.1);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: tracking error ({})", d.title, d.error_source),
            (FONT, 24),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(xr, yr)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("vehicle time (s)")
        .y_desc("error (m)")
        .label_style((FONT, 14))
        .draw()
        .map_err(e)?;
    for (i, v) in d.vehicles.iter().enumerate() {
        let c = colour(i);
        let pts: Vec<(f64, f64)> = thin(&v.error)
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(e)?
            .label(v.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

/// One picture, drawable on any backend (SVG and PNG share the code).
trait Picture {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static;
}

struct Paths3d<'a>(&'a PlotData);
struct Projection<'a>(&'a PlotData, (usize, usize), (&'static str, &'static str));
struct ErrorOverTime<'a>(&'a PlotData);

impl Picture for Paths3d<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        draw_3d(root, self.0)
    }
}

impl Picture for Projection<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        draw_projection(root, self.0, self.1, self.2)
    }
}

impl Picture for ErrorOverTime<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        draw_error(root, self.0)
    }
}

/// Draws one picture into `<dir>/<name>.svg` and `.png`, returning both paths.
fn both(dir: &Path, name: &str, pic: &impl Picture) -> Result<Vec<PathBuf>, ReportError> {
    let svg = dir.join(format!("{name}.svg"));
    let png = dir.join(format!("{name}.png"));
    let fail = |path: &Path| {
        let path = path.to_path_buf();
        move |reason: String| ReportError::Plot { path, reason }
    };
    pic.draw(&SVGBackend::new(&svg, SIZE).into_drawing_area())
        .map_err(fail(&svg))?;
    pic.draw(&BitMapBackend::new(&png, SIZE).into_drawing_area())
        .map_err(fail(&png))?;
    Ok(vec![svg, png])
}

/// Writes every picture into `dir`; returns the files written.
pub fn write_plots(dir: &Path, d: &PlotData) -> Result<Vec<PathBuf>, ReportError> {
    ensure_font()?;
    let mut out = Vec::new();
    out.extend(both(dir, PLOT_NAMES[0], &Paths3d(d))?);
    out.extend(both(
        dir,
        PLOT_NAMES[1],
        &Projection(d, (0, 1), ("E", "N")),
    )?);
    out.extend(both(
        dir,
        PLOT_NAMES[2],
        &Projection(d, (0, 2), ("E", "U")),
    )?);
    out.extend(both(dir, PLOT_NAMES[3], &ErrorOverTime(d))?);
    Ok(out)
}
