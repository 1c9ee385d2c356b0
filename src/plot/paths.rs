//! 3-D paths (ENU metres) in a 3-D chart and as XY / XZ projections: contours, waypoints,
//! trajectories, and the "planned versus flown" comparison that `report` reuses.

use std::path::Path;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::{
    axis_range, caption_style, chart_2d, color, desc_style, label_style, legend, mesh, render,
    runs, DrawResult, Figure, PlotError,
};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesKind {
    /// A solid line through the points.
    Line,
    /// A dashed line (e.g. a flown path over its plan).
    Dashed,
    /// A marker at each point (e.g. waypoints).
    Points,
}

/// One named series of ENU points.
#[derive(Debug, Clone, Copy)]
pub struct Path3<'a> {
    /// Legend text (empty: no legend entry).
    pub label: &'a str,
    /// The points, `[east, north, up]` in metres.
    pub points: &'a [[f64; 3]],
    /// Line, dashed line or markers.
    pub kind: SeriesKind,
    /// Palette index of the colour.
    pub color: usize,
}

/// Which view of the paths to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// A 3-D chart (up is vertical).
    ThreeD,
    /// Top view: east against north.
    Xy,
    /// Side view: east against up.
    Xz,
}

fn finite(p: &[f64; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// Equal-aspect ranges: every axis gets the span of the largest, so circles look round.
fn cube_ranges(series: &[Path3]) -> [std::ops::Range<f64>; 3] {
    let r = [0, 1, 2].map(|k| {
        axis_range(
            series
                .iter()
                .flat_map(|s| s.points.iter().filter(|p| finite(p)).map(move |p| p[k])),
        )
    });
    let half = r
        .iter()
        .map(|r| (r.end - r.start) / 2.0)
        .fold(0.0f64, f64::max);
    r.map(|r| {
        let mid = (r.start + r.end) / 2.0;
        (mid - half)..(mid + half)
    })
}

pub(crate) fn draw_3d<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &[Path3],
    title: &str,
) -> DrawResult {
    let [xr, yr, zr] = cube_ranges(series);
    let (x1, y0, z0) = (xr.end, yr.start, zr.start);
    let (x0, y1, z1) = (xr.start, yr.end, zr.end);
    // plotters' 3-D y axis is vertical: chart (x, y, z) = ENU (east, up, north).
    let mut chart = ChartBuilder::on(area)
        .caption(title, caption_style())
        .margin(10)
        .margin_left(45)
        .build_cartesian_3d(xr, zr, yr)?;
    chart.with_projection(|mut pb| {
        pb.yaw = 0.6;
        pb.pitch = 0.35;
        pb.scale = 0.8;
        pb.into_matrix()
    });
    chart
        .configure_axes()
        .label_style(label_style())
        .light_grid_style(BLACK.mix(0.08))
        .max_light_lines(3)
        .draw()?;
    // Axis names at the far ends of the axes (3-D charts have no axis descriptions).
    let names = [
        ("east (m)", (x1, z0, y0)),
        ("up (m)", (x0, z1, y0)),
        ("north (m)", (x0, z0, y1)),
    ];
    chart.draw_series(names.iter().map(|(t, p)| Text::new(*t, *p, desc_style())))?;
    draw_series_and_legend(&mut chart, series, |p| (p[0], p[2], p[1]))
}

/// The elements that draw one run of a series (a line, a dashed line or markers).
fn elements<DB: DrawingBackend, C: Clone + 'static>(
    kind: SeriesKind,
    pts: Vec<C>,
    c: RGBColor,
) -> Vec<DynElement<'static, DB, C>> {
    match kind {
        SeriesKind::Line => LineSeries::new(pts, c.stroke_width(2)).collect(),
        SeriesKind::Dashed => {
            vec![DashedPathElement::new(pts, 6, 4, c.stroke_width(2)).into_dyn()]
        }
        SeriesKind::Points => pts
            .into_iter()
            .map(|p| Circle::new(p, 3, c.filled()).into_dyn())
            .collect(),
    }
}

/// Draws every series in `chart` (3-D or a projection: `project` maps ENU to chart
/// coordinates), lines broken where a point is not finite, then the legend if any is named.
fn draw_series_and_legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    series: &[Path3],
    project: impl Fn(&[f64; 3]) -> CT::From,
) -> DrawResult
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate,
    CT::From: Clone + 'static,
{
    for s in series {
        let c = color(s.color);
        let mut pieces: Vec<Vec<CT::From>> = match s.kind {
            SeriesKind::Points => vec![s
                .points
                .iter()
                .filter(|p| finite(p))
                .map(&project)
                .collect()],
            SeriesKind::Line | SeriesKind::Dashed => runs(s.points, finite)
                .into_iter()
                .map(|r| r.iter().map(&project).collect())
                .collect(),
        };
        if pieces.is_empty() {
            // Still one (empty) series, so that its name reaches the legend.
            pieces.push(Vec::new());
        }
        for (i, pts) in pieces.into_iter().enumerate() {
            let anno = chart.draw_series(elements(s.kind, pts, c))?;
            if i == 0 && !s.label.is_empty() {
                anno.label(s.label).legend(legend_mark(s.kind, c));
            }
        }
    }
    if series.iter().any(|s| !s.label.is_empty()) {
        legend(chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

fn legend_mark<DB: DrawingBackend>(
    kind: SeriesKind,
    c: RGBColor,
) -> impl Fn((i32, i32)) -> DynElement<'static, DB, (i32, i32)> {
    move |(x, y)| match kind {
        SeriesKind::Points => Circle::new((x + 10, y), 4, c.filled()).into_dyn(),
        SeriesKind::Line | SeriesKind::Dashed => {
            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)).into_dyn()
        }
    }
}

fn draw_projection<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &[Path3],
    view: View,
    title: &str,
) -> DrawResult {
    let (k1, k2, d1, d2) = match view {
        View::Xz => (0, 2, "east (m)", "up (m)"),
        View::Xy | View::ThreeD => (0, 1, "east (m)", "north (m)"),
    };
    let ranges = cube_ranges(series);
    let mut chart = chart_2d(area, Some(title), ranges[k1].clone(), ranges[k2].clone())?;
    mesh(&mut chart, d1, d2).draw()?;
    draw_series_and_legend(&mut chart, series, |p| (p[k1], p[k2]))
}

struct PathsFig<'a> {
    series: &'a [Path3<'a>],
    view: View,
    title: &'a str,
}

impl Figure for PathsFig<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        match self.view {
            View::ThreeD => draw_3d(root, self.series, self.title),
            v => draw_projection(root, self.series, v, self.title),
        }
    }
}

/// Draws named 3-D series (contours, waypoints, trajectories) in one view.
pub fn paths(series: &[Path3], view: View, title: &str, path: &Path) -> Result<(), PlotError> {
    render(
        &PathsFig {
            series,
            view,
            title,
        },
        path,
    )
}

/// One vehicle's planned and flown paths.
#[derive(Debug, Clone, Copy)]
pub struct VehiclePaths<'a> {
    /// Legend name, e.g. `uav1`.
    pub label: &'a str,
    /// The planned trajectory, sampled (ENU metres).
    pub planned: &'a [[f64; 3]],
    /// The flown path, from telemetry or ground truth (ENU metres).
    pub flown: &'a [[f64; 3]],
}

struct ThreeViews<'a> {
    series: &'a [Path3<'a>],
    title: &'a str,
}

impl Figure for ThreeViews<'_> {
    fn size(&self) -> (u32, u32) {
        (1600, 1000)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let root = root.titled(self.title, caption_style())?;
        let (left, right) = root.split_horizontally(900);
        let (top, bottom) = right.split_vertically(475);
        draw_3d(&left, self.series, "3-D")?;
        draw_projection(&top, self.series, View::Xy, "top view (XY)")?;
        draw_projection(&bottom, self.series, View::Xz, "side view (XZ)")?;
        Ok(())
    }
}

/// One picture with a 3-D view and the XY and XZ projections of the same series.
pub fn three_views(series: &[Path3], title: &str, path: &Path) -> Result<(), PlotError> {
    render(&ThreeViews { series, title }, path)
}

/// Planned against flown paths for every vehicle: a 3-D view and the XY and XZ projections
/// (planned: solid line; flown: dashed line in the paired colour).
pub fn planned_vs_flown(
    vehicles: &[VehiclePaths],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let labels = comparison_labels(vehicles);
    three_views(&comparison_series(&[], vehicles, &labels), title, path)
}

/// One view of [`planned_vs_flown`] in a picture of its own, with the contour's stations as
/// grey markers (none if `stations` is empty): the flight report's figures.
pub fn planned_vs_flown_view(
    stations: &[[f64; 3]],
    vehicles: &[VehiclePaths],
    view: View,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let labels = comparison_labels(vehicles);
    paths(
        &comparison_series(stations, vehicles, &labels),
        view,
        title,
        path,
    )
}

/// Legend names of each vehicle's planned and flown series.
fn comparison_labels(vehicles: &[VehiclePaths]) -> Vec<(String, String)> {
    vehicles
        .iter()
        .map(|v| (format!("{} planned", v.label), format!("{} flown", v.label)))
        .collect()
}

/// The series of a planned-versus-flown picture: stations (if any), then per vehicle its plan
/// (solid) and its flight (dashed, the next colour).
fn comparison_series<'a>(
    stations: &'a [[f64; 3]],
    vehicles: &'a [VehiclePaths],
    labels: &'a [(String, String)],
) -> Vec<Path3<'a>> {
    let stations = (!stations.is_empty()).then_some(Path3 {
        label: "stations",
        points: stations,
        kind: SeriesKind::Points,
        color: 9,
    });
    let paths = vehicles
        .iter()
        .zip(labels)
        .enumerate()
        .flat_map(|(i, (v, (lp, lf)))| {
            [
                Path3 {
                    label: lp.as_str(),
                    points: v.planned,
                    kind: SeriesKind::Line,
                    color: 2 * i,
                },
                Path3 {
                    label: lf.as_str(),
                    points: v.flown,
                    kind: SeriesKind::Dashed,
                    color: 2 * i + 1,
                },
            ]
        });
    stations.into_iter().chain(paths).collect()
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{assert_png, series_colours, texts_containing};
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("hyperpatrol-paths-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn helix(n: usize, r: f64, phase: f64) -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.1 + phase;
                [r * t.cos(), r * t.sin(), 0.5 * t]
            })
            .collect()
    }

    #[test]
    fn paths_in_every_view() {
        let c = helix(200, 10.0, 0.0);
        let w = helix(20, 11.0, 0.05);
        let series = [
            Path3 {
                label: "contour",
                points: &c,
                kind: SeriesKind::Line,
                color: 0,
            },
            Path3 {
                label: "waypoints",
                points: &w,
                kind: SeriesKind::Points,
                color: 1,
            },
        ];
        for (view, name) in [(View::ThreeD, "3d"), (View::Xy, "xy"), (View::Xz, "xz")] {
            let svg = tmp(&format!("paths-{name}.svg"));
            paths(&series, view, "helix", &svg).unwrap();
            assert_eq!(series_colours(&svg).len(), 2, "{name}");
            assert_eq!(texts_containing(&svg, "waypoints"), 1, "{name}");
        }
        let png = tmp("paths-3d.png");
        paths(&series, View::ThreeD, "helix", &png).unwrap();
        assert_png(&png);
    }

    #[test]
    fn planned_vs_flown_for_two_vehicles() {
        let p1 = helix(100, 10.0, 0.0);
        let f1 = helix(100, 10.3, 0.02);
        let p2 = helix(100, 10.0, 3.0);
        let f2 = helix(100, 9.8, 3.02);
        let v = [
            VehiclePaths {
                label: "uav1",
                planned: &p1,
                flown: &f1,
            },
            VehiclePaths {
                label: "uav2",
                planned: &p2,
                flown: &f2,
            },
        ];
        let svg = tmp("pvf.svg");
        planned_vs_flown(&v, "planned vs flown", &svg).unwrap();
        assert_eq!(series_colours(&svg).len(), 4);
        // Each legend entry appears once in each of the three panels.
        assert_eq!(texts_containing(&svg, "uav2 flown"), 3);
        let png = tmp("pvf.png");
        planned_vs_flown(&v, "planned vs flown", &png).unwrap();
        assert_png(&png);
    }

    #[test]
    fn degenerate_paths_do_not_panic() {
        let one = [[1.0, 2.0, 3.0]];
        let s = [Path3 {
            label: "one",
            points: &one,
            kind: SeriesKind::Line,
            color: 0,
        }];
        paths(&s, View::ThreeD, "one", &tmp("one-3d.svg")).unwrap();
        paths(&[], View::Xz, "none", &tmp("none-xz.png")).unwrap();
        planned_vs_flown(&[], "none", &tmp("pvf-none.svg")).unwrap();
    }
}
