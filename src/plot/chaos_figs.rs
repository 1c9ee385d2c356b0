//! Figures of the chaotic maps (paper Fig. 2): attractor, bifurcation, LE sweep, sensitivity,
//! and box-counting coverage.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    axis_range, caption_style, chart_2d, color, label_dots, label_line, legend, mesh, render, runs,
    DrawResult, Figure, PlotError,
};
use crate::chaos::{
    BifurcationColumn, CoveragePoint, LyapunovSweepPoint, Outcome, Sensitivity, State,
};

const DIVERGED: RGBColor = RGBColor(0xd6, 0x27, 0x28);

/// Red crosses on the bottom edge at the parameter values whose orbit diverged.
fn mark_diverged<DB: DrawingBackend>(
    chart: &mut super::Chart2d<'_, DB>,
    params: impl Iterator<Item = f64>,
    y_floor: f64,
) -> DrawResult {
    let crosses: Vec<_> = params
        .map(|p| Cross::new((p, y_floor), 5, DIVERGED.stroke_width(2)))
        .collect();
    if !crosses.is_empty() {
        chart
            .draw_series(crosses)?
            .label("diverged")
            .legend(|(x, y)| Cross::new((x + 10, y), 5, DIVERGED.stroke_width(2)));
    }
    Ok(())
}

struct Attractor<'a> {
    points: &'a [State],
    names: [&'a str; 2],
    title: &'a str,
}

impl Figure for Attractor<'_> {
    fn size(&self) -> (u32, u32) {
        (900, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let xr = axis_range(self.points.iter().map(|p| p[0]));
        let yr = axis_range(self.points.iter().map(|p| p[1]));
        let mut chart = chart_2d(root, Some(self.title), xr, yr)?;
        mesh(&mut chart, self.names[0], self.names[1]).draw()?;
        let c = color(0);
        let anno = chart.draw_series(
            self.points
                .iter()
                .filter(|p| p[0].is_finite() && p[1].is_finite())
                .map(|p| Circle::new((p[0], p[1]), 1, c.filled())),
        )?;
        label_dots(anno, format!("{} points", self.points.len()), c);
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// Attractor scatter plot: `points[i][0]` against `points[i][1]` (x against q for NDMH).
pub fn attractor(
    points: &[State],
    names: [&str; 2],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    render(
        &Attractor {
            points,
            names,
            title,
        },
        path,
    )
}

struct Bifurcation<'a> {
    columns: &'a [BifurcationColumn],
    param: &'a str,
    coord: &'a str,
    title: &'a str,
}

impl Figure for Bifurcation<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 750)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let xr = axis_range(self.columns.iter().map(|c| c.param));
        let yr = axis_range(
            self.columns
                .iter()
                .filter_map(|c| c.outcome.bounded())
                .flatten()
                .copied(),
        );
        let y_floor = yr.start;
        let mut chart = chart_2d(root, Some(self.title), xr, yr)?;
        mesh(&mut chart, self.param, self.coord).draw()?;
        let c = color(0);
        let anno = chart.draw_series(self.columns.iter().flat_map(|col| {
            let values: &[f64] = col.outcome.bounded().map_or(&[], |v| v.as_slice());
            values
                .iter()
                .filter(|v| v.is_finite())
                .map(move |v| Circle::new((col.param, *v), 1, c.mix(0.6).filled()))
        }))?;
        label_dots(anno, format!("{} after the transient", self.coord), c);
        let diverged = self
            .columns
            .iter()
            .filter(|c| matches!(c.outcome, Outcome::Diverged { .. }))
            .map(|c| c.param);
        mark_diverged(&mut chart, diverged, y_floor)?;
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// Bifurcation diagram: for each parameter value its orbit values; diverged values are marked
/// with a red cross on the bottom edge.
pub fn bifurcation(
    columns: &[BifurcationColumn],
    param: &str,
    coord: &str,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    render(
        &Bifurcation {
            columns,
            param,
            coord,
            title,
        },
        path,
    )
}

struct LeSweep<'a> {
    points: &'a [LyapunovSweepPoint],
    param: &'a str,
    title: &'a str,
}

impl Figure for LeSweep<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let xr = axis_range(self.points.iter().map(|p| p.param));
        let yr = axis_range(
            self.points
                .iter()
                .filter_map(|p| p.outcome.bounded())
                .flat_map(|s| s.exponents)
                .chain([0.0]),
        );
        let (x0, x1, y_floor) = (xr.start, xr.end, yr.start);
        let mut chart = chart_2d(root, Some(self.title), xr, yr)?;
        mesh(&mut chart, self.param, "Lyapunov exponent (nats / iterate)").draw()?;
        chart.draw_series(LineSeries::new([(x0, 0.0), (x1, 0.0)], BLACK.mix(0.5)))?;
        for (k, name) in ["LE1", "LE2"].iter().enumerate() {
            let c = color(k);
            // Exponent k where the orbit stayed bounded; None breaks the line.
            let values: Vec<(f64, Option<f64>)> = self
                .points
                .iter()
                .map(|p| {
                    let v = p.outcome.bounded().map(|s| s.exponents[k]);
                    (p.param, v.filter(|v| v.is_finite()))
                })
                .collect();
            for (i, run) in runs(&values, |v| v.1.is_some()).into_iter().enumerate() {
                let line = run.iter().filter_map(|&(p, v)| Some((p, v?)));
                let anno = chart.draw_series(LineSeries::new(line, c.stroke_width(2)))?;
                if i == 0 {
                    label_line(anno, *name, c);
                }
            }
        }
        let diverged = self
            .points
            .iter()
            .filter(|p| matches!(p.outcome, Outcome::Diverged { .. }))
            .map(|p| p.param);
        mark_diverged(&mut chart, diverged, y_floor)?;
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

/// Lyapunov exponents against a parameter (paper Fig. 2d); lines break at diverged values,
/// which are marked with red crosses.
pub fn lyapunov_sweep(
    points: &[LyapunovSweepPoint],
    param: &str,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    render(
        &LeSweep {
            points,
            param,
            title,
        },
        path,
    )
}

struct SensitivityFig<'a> {
    data: &'a Sensitivity,
    names: [&'a str; 2],
    title: &'a str,
}

impl Figure for SensitivityFig<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, 850)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let root = root.titled(self.title, caption_style())?;
        let panels = root.split_evenly((2, 1));
        let pts = &self.data.points;
        let ns = axis_range(pts.iter().map(|p| p.n as f64));
        for (k, panel) in panels.iter().enumerate() {
            let yr = axis_range(pts.iter().flat_map(|p| [p.a[k], p.b[k]]));
            let mut chart = chart_2d(panel, None, ns.clone(), yr)?;
            mesh(&mut chart, "iterate n", &format!("{}_n", self.names[k]))
                .x_label_formatter(&|v| format!("{v:.0}"))
                .draw()?;
            let a = self.data.init_a;
            let b = self.data.init_b;
            // Red and blue as in the paper.
            for (i, (init, pick)) in [(a, 0usize), (b, 1usize)].into_iter().enumerate() {
                let c = color(1 - i);
                let series: Vec<(f64, f64)> = pts
                    .iter()
                    .map(|p| (p.n as f64, if pick == 0 { p.a[k] } else { p.b[k] }))
                    .filter(|(_, v)| v.is_finite())
                    .collect();
                let anno = chart.draw_series(LineSeries::new(series.clone(), c.stroke_width(2)))?;
                label_line(anno, format!("from ({}, {})", init[0], init[1]), c);
                chart.draw_series(series.into_iter().map(|p| Circle::new(p, 3, c.filled())))?;
            }
            legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
        }
        Ok(())
    }
}

/// Sensitivity to initial conditions (paper Fig. 2c): both orbits' coordinates against n,
/// one panel per coordinate (red: first initial condition, blue: second).
pub fn sensitivity(
    data: &Sensitivity,
    names: [&str; 2],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    render(&SensitivityFig { data, names, title }, path)
}

struct Coverage<'a> {
    series: &'a [(&'a str, &'a [CoveragePoint])],
    title: &'a str,
}

impl Figure for Coverage<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let xr = axis_range(
            self.series
                .iter()
                .flat_map(|(_, s)| s.iter().map(|p| p.points as f64))
                .chain([0.0]),
        );
        let mut chart = chart_2d(root, Some(self.title), xr, 0.0..100.0)?;
        mesh(&mut chart, "points", "cells covered (%)").draw()?;
        for (i, (name, pts)) in self.series.iter().enumerate() {
            let c = color(i);
            let line: Vec<(f64, f64)> = pts
                .iter()
                .map(|p| (p.points as f64, 100.0 * p.fraction))
                .collect();
            let anno = chart.draw_series(LineSeries::new(line.clone(), c.stroke_width(2)))?;
            label_line(anno, *name, c);
            chart.draw_series(line.into_iter().map(|p| Circle::new(p, 3, c.filled())))?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

/// Box-counting coverage curves (e.g. the chaotic orbit against uniform random points).
pub fn coverage_curves(
    series: &[(&str, &[CoveragePoint])],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    render(&Coverage { series, title }, path)
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{assert_png, series_colours, texts_containing};
    use super::*;
    use crate::chaos::{self, BifurcationSpec, MapKind, ParamRange, DEFAULT_BOUND};

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("hyperpatrol-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn attractor_svg_and_png() {
        let m = MapKind::default();
        let o = chaos::orbit(&m, [0.1, 0.1], 1001, 3000, DEFAULT_BOUND).unwrap();
        let svg = tmp("attractor.svg");
        attractor(&o, ["x", "q"], "NDMH attractor", &svg).unwrap();
        assert_eq!(series_colours(&svg).len(), 1);
        assert_eq!(texts_containing(&svg, "NDMH attractor"), 1);
        let png = tmp("attractor.png");
        attractor(&o, ["x", "q"], "NDMH attractor", &png).unwrap();
        assert_png(&png);
    }

    #[test]
    fn single_point_and_empty_inputs_draw_without_panic() {
        attractor(&[[0.3, 0.3]], ["x", "q"], "one", &tmp("one.svg")).unwrap();
        attractor(&[], ["x", "q"], "none", &tmp("none.png")).unwrap();
        bifurcation(&[], "u", "x", "none", &tmp("bif-none.svg")).unwrap();
        lyapunov_sweep(&[], "u", "none", &tmp("le-none.svg")).unwrap();
        coverage_curves(&[], "none", &tmp("cov-none.svg")).unwrap();
        let s = chaos::sensitivity(&MapKind::default(), [0.1, 0.1], [0.1, 0.1], 5, 5, 1e6).unwrap();
        sensitivity(&s, ["x", "q"], "one", &tmp("sens-one.png")).unwrap();
    }

    #[test]
    fn bifurcation_marks_divergence() {
        let spec = BifurcationSpec {
            map: MapKind::default(),
            range: ParamRange {
                name: "u".into(),
                from: 0.5,
                to: 1.0,
                steps: 11,
            },
            init: [0.1, 0.1],
            transient: 500,
            samples: 50,
            coordinate: 0,
            bound: DEFAULT_BOUND,
        };
        let cols = chaos::bifurcation(&spec, &mut |_, _| {}).unwrap();
        let svg = tmp("bif.svg");
        bifurcation(&cols, "u", "x", "bifurcation", &svg).unwrap();
        // Orbit points (blue) and the diverged markers (red).
        assert_eq!(series_colours(&svg).len(), 2);
        assert_eq!(texts_containing(&svg, "diverged"), 1);
    }

    #[test]
    fn le_sweep_has_two_series() {
        let r = ParamRange {
            name: "u".into(),
            from: 0.6,
            to: 0.9,
            steps: 4,
        };
        let pts = chaos::lyapunov_sweep(
            &MapKind::default(),
            &r,
            [0.1, 0.1],
            500,
            5000,
            1e6,
            &mut |_, _| {},
        )
        .unwrap();
        let svg = tmp("le.svg");
        lyapunov_sweep(&pts, "u", "LE vs u", &svg).unwrap();
        assert_eq!(series_colours(&svg).len(), 2);
        assert_eq!(texts_containing(&svg, "LE1"), 1);
        assert_eq!(texts_containing(&svg, "LE2"), 1);
    }

    #[test]
    fn sensitivity_and_coverage_figures() {
        let m = MapKind::default();
        let s = chaos::sensitivity(&m, [0.1, 0.1], [0.11, 0.11], 1950, 2000, 1e6).unwrap();
        let svg = tmp("sens.svg");
        sensitivity(&s, ["x", "q"], "sensitivity", &svg).unwrap();
        assert_eq!(series_colours(&svg).len(), 2);
        assert_eq!(texts_containing(&svg, "iterate n"), 2);
        let a = [
            CoveragePoint {
                points: 10,
                fraction: 0.1,
            },
            CoveragePoint {
                points: 20,
                fraction: 0.3,
            },
        ];
        let b = [CoveragePoint {
            points: 10,
            fraction: 0.2,
        }];
        let svg = tmp("cov.svg");
        coverage_curves(&[("orbit", &a), ("random", &b)], "coverage", &svg).unwrap();
        assert_eq!(series_colours(&svg).len(), 2);
    }
}
