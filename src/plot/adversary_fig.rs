//! `plot adversary`: the figure of `analyze adversary` (docs/adversary.md). Left, for each
//! compared patrol, the intruder's advantage with each observer's prediction; right, how much
//! better than guessing the best observer without the mission file knows where the vehicles
//! will be, against the horizon.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{chart_2d, color, label_line, legend, mesh, render, DrawResult, Figure, PlotError};
use crate::analyze::adversary::Row;

/// The observers' bars: name and advantage (`None`: not played for that patrol).
type Observer = (&'static str, fn(&Row) -> Option<f64>);

const OBSERVERS: [Observer; 4] = [
    ("(i) analogue, tracks", |r| Some(r.analogue.advantage())),
    ("(i)v visits, own point", |r| Some(r.visits.advantage())),
    ("(ii) mission file", |r| Some(r.mission_file.advantage())),
    ("(iii) file, no key", |r| {
        r.without_key.map(|s| s.advantage())
    }),
];

struct Adversary<'a> {
    rows: &'a [Row],
    title: &'a str,
}

impl Figure for Adversary<'_> {
    fn size(&self) -> (u32, u32) {
        (1500, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let titled = root.titled(self.title, super::caption_style())?;
        let (left, right) = titled.split_horizontally(900);
        self.bars(&left)?;
        self.horizons(&right)
    }
}

impl Adversary<'_> {
    /// Horizontal bars, a group per patrol (its name beside it, the first on top).
    fn bars<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult {
        let n = self.rows.len();
        let values = self
            .rows
            .iter()
            .flat_map(|r| OBSERVERS.iter().filter_map(move |(_, f)| f(r)));
        let lo = values.fold(0.0_f64, f64::min).min(-0.05);
        let mut chart = ChartBuilder::on(area)
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(190)
            .build_cartesian_2d(lo..1.0, -0.5..n as f64 - 0.5)?;
        let names: Vec<String> = self.rows.iter().map(|r| r.variant.clone()).collect();
        // Row i is drawn at y = n − 1 − i, so that the table's order reads from the top.
        let name_at = |y: &f64| {
            let k = y.round();
            let i = n as f64 - 1.0 - k;
            if (y - k).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        mesh(
            &mut chart,
            "intruder's advantage (informed − oblivious)",
            "",
        )
        .y_labels(n.max(1))
        .y_label_formatter(&name_at)
        .draw()?;
        let height = 0.8 / OBSERVERS.len() as f64;
        for (k, (name, f)) in OBSERVERS.iter().enumerate() {
            let c = color(k);
            let bars: Vec<Rectangle<(f64, f64)>> = self
                .rows
                .iter()
                .enumerate()
                .filter_map(|(i, r)| {
                    let v = f(r)?;
                    let y0 = (n - 1 - i) as f64 + 0.4 - (k + 1) as f64 * height;
                    Some(Rectangle::new([(0.0, y0), (v, y0 + height)], c.filled()))
                })
                .collect();
            if bars.is_empty() {
                continue;
            }
            let anno = chart.draw_series(bars)?;
            label_line(anno, *name, c);
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    }

    fn horizons<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult {
        let mut chart = chart_2d(area, None, 0.0..32.0, 0.0..1.3)?;
        mesh(
            &mut chart,
            "seconds after the watch",
            "best prediction's error / guessing's",
        )
        .draw()?;
        for (i, r) in self.rows.iter().enumerate() {
            let line: Vec<(f64, f64)> = r
                .predictability
                .iter()
                .filter(|e| e.guess_m > 0.0 && e.best_m().is_finite())
                .map(|e| (e.horizon_s, e.best_m() / e.guess_m))
                .collect();
            let c = color(i + OBSERVERS.len());
            let anno = chart.draw_series(LineSeries::new(line.clone(), c.stroke_width(2)))?;
            label_line(anno, r.variant.clone(), c);
            chart.draw_series(line.into_iter().map(|p| Circle::new(p, 4, c.filled())))?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)
    }
}

/// Draws the adversary figure of `rows` into `path` (.svg or .png).
pub fn adversary(rows: &[Row], title: &str, path: &Path) -> Result<(), PlotError> {
    render(&Adversary { rows, title }, path)
}

#[cfg(test)]
mod tests {
    use super::super::test_util::texts_containing;
    use super::*;
    use crate::analyze::adversary::predict::HorizonError;
    use crate::analyze::adversary::Score;

    fn row(name: &str, adv: f64, keyed: bool) -> Row {
        let s = Score {
            oblivious: 0.1,
            informed: 0.1 + adv,
        };
        Row {
            variant: name.into(),
            analogue: s,
            visits: s,
            mission_file: s,
            without_key: keyed.then_some(s),
            observed_s: 10.0,
            played_s: 10.0,
            predictability: vec![HorizonError {
                horizon_s: 1.0,
                analogue_m: 1.0,
                velocity_m: 2.0,
                guess_m: 4.0,
            }],
        }
    }

    /// Every patrol is named and drawn; the key's bars only when a row has them.
    #[test]
    fn the_figure_names_every_patrol_and_draws_the_observers_played() {
        let dir = std::env::temp_dir().join(format!("hp-advfig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let svg = dir.join("a.svg");
        let rows = [row("mission", 0.3, false), row("fixed orbit", -0.02, false)];
        adversary(&rows, "test figure", &svg).expect("drawn");
        for name in ["mission", "fixed orbit", "test figure"] {
            assert!(texts_containing(&svg, name) >= 1, "{name} missing");
        }
        assert_eq!(texts_containing(&svg, "no key"), 0);
        let keyed = dir.join("k.svg");
        adversary(&[row("mission, keyed", 0.3, true)], "t", &keyed).expect("drawn");
        assert_eq!(texts_containing(&keyed, "no key"), 1);
        adversary(&[], "nothing", &dir.join("e.png")).expect("an empty figure");
    }
}
