//! Quantities against time, one line per named series (e.g. each vehicle's tracking error).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    axis_range, chart_2d, color, label_line, legend, mesh, render, runs, DrawResult, Figure,
    PlotError,
};

struct MagnitudeOverTime<'a> {
    series: &'a [(&'a str, &'a [(f64, f64)])],
    axes: [&'a str; 2],
    title: &'a str,
}

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

impl Figure for MagnitudeOverTime<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let points = || {
            self.series
                .iter()
                .flat_map(|(_, s)| s.iter())
                .filter(|p| finite(p))
        };
        let xr = axis_range(points().map(|p| p.0));
        let top = points().map(|p| p.1).fold(0.0, f64::max);
        let mut chart = chart_2d(root, Some(self.title), xr, 0.0..(top * 1.05).max(0.1))?;
        mesh(&mut chart, self.axes[0], self.axes[1]).draw()?;
        for (i, (name, pts)) in self.series.iter().enumerate() {
            let c = color(i);
            let mut pieces = runs(pts, finite);
            if pieces.is_empty() {
                // Still one (empty) series, so that its name reaches the legend.
                pieces.push(&[]);
            }
            for (k, run) in pieces.into_iter().enumerate() {
                let anno =
                    chart.draw_series(LineSeries::new(run.iter().copied(), c.stroke_width(2)))?;
                if k == 0 {
                    label_line(anno, *name, c);
                }
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// A non-negative quantity (an error, a distance) against time: one line per named series of
/// `(t, value)`, broken where a value is missing (not finite); the value axis starts at zero.
/// `axes` names the time and value axes.
pub fn magnitude_over_time(
    series: &[(&str, &[(f64, f64)])],
    axes: [&str; 2],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    render(
        &MagnitudeOverTime {
            series,
            axes,
            title,
        },
        path,
    )
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{assert_png, series_colours, texts_containing};
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("hyperpatrol-ts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn one_line_per_series_with_gaps_and_legend() {
        let a: Vec<(f64, f64)> = (0..50).map(|i| (i as f64, 0.1 * i as f64)).collect();
        let mut b: Vec<(f64, f64)> = (0..50).map(|i| (i as f64, 0.5)).collect();
        b[20].1 = f64::NAN;
        let series = [("vehicle 1", a.as_slice()), ("vehicle 2", b.as_slice())];
        let svg = tmp("err.svg");
        magnitude_over_time(&series, ["time (s)", "error (m)"], "errors", &svg).unwrap();
        assert_eq!(series_colours(&svg).len(), 2);
        assert_eq!(texts_containing(&svg, "vehicle 2"), 1);
        assert_eq!(texts_containing(&svg, "error (m)"), 1);
        // Vehicle 2's gap splits its line in two: three polylines in the two series' colours.
        let text = std::fs::read_to_string(&svg).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        let colours: Vec<String> = [0, 1]
            .map(|i| {
                let c = super::super::color(i);
                format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
            })
            .to_vec();
        let lines = doc
            .descendants()
            .filter(|n| n.tag_name().name() == "polyline")
            .filter(|n| {
                n.attribute("stroke")
                    .is_some_and(|s| colours.contains(&s.to_ascii_uppercase()))
            })
            .count();
        // Legend marks are polylines too (one per series).
        assert_eq!(lines, 3 + 2);
        let png = tmp("err.png");
        magnitude_over_time(&series, ["time (s)", "error (m)"], "errors", &png).unwrap();
        assert_png(&png);
    }

    #[test]
    fn empty_and_degenerate_input_draws() {
        magnitude_over_time(&[], ["t", "e"], "none", &tmp("none.svg")).unwrap();
        let nan = [(f64::NAN, 1.0)];
        magnitude_over_time(&[("x", &nan)], ["t", "e"], "nan", &tmp("nan.svg")).unwrap();
    }
}
