//! The `analyze` subcommand: Lyapunov table (paper Table 1), bifurcation, sensitivity and
//! coverage, as readable tables on stdout or as JSON (`--json`); progress of sweeps on stderr.

use std::io::{IsTerminal, Write};

use anyhow::{bail, Context};
use serde::Serialize;

use crate::chaos::{
    self, BifurcationColumn, BifurcationSpec, BoundingBox, LyapunovSpectrum, MapKind, Outcome,
    ParamRange, Sensitivity, State, DEFAULT_BOUND,
};

pub mod adversary;
mod args;

pub use args::*;

/// Iterations for a single spectrum: enough for Hénon's LE1 to ±0.002 (see chaos tests).
pub const LYAPUNOV_ITERATIONS: usize = 1_000_000;
/// Iterations per parameter value in an LE sweep (200 values × 10^5 ≈ 2·10^7 steps).
pub const SWEEP_ITERATIONS: usize = 100_000;
/// Transient discarded before measuring.
pub const LYAPUNOV_TRANSIENT: u64 = 10_000;

/// Progress on stderr: a rewritten line on a terminal, a line per 10% otherwise.
pub struct Progress {
    label: &'static str,
    tty: bool,
    last_decile: usize,
}

impl Progress {
    /// A progress reporter for a named task.
    pub fn new(label: &'static str) -> Self {
        Self {
            label,
            tty: std::io::stderr().is_terminal(),
            last_decile: 0,
        }
    }

    /// Reports `done` of `total`.
    pub fn update(&mut self, done: usize, total: usize) {
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r{}: {done}/{total}", self.label);
            if done == total {
                let _ = writeln!(err);
            }
        } else {
            let decile = done * 10 / total.max(1);
            if decile > self.last_decile {
                self.last_decile = decile;
                let _ = writeln!(err, "{}: {done}/{total}", self.label);
            }
        }
    }
}

/// Runs `hyperpatrol analyze`, printing to stdout.
pub fn run(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    run_to(args, &mut out)?;
    out.flush().context("writing to stdout")?;
    Ok(())
}

/// Runs the analysis, writing the table or JSON to `out` (progress still goes to stderr).
pub fn run_to(args: &AnalyzeArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    match &args.command {
        AnalyzeCommand::Lyapunov(a) => lyapunov(a, out),
        AnalyzeCommand::Bifurcation(a) => bifurcation(a, out),
        AnalyzeCommand::Sensitivity(a) => sensitivity(a, out),
        AnalyzeCommand::Coverage(a) => coverage(a, out),
        AnalyzeCommand::Adversary(a) => adversary::run(a, out),
    }
}

fn write_json(out: &mut dyn Write, v: &impl Serialize) -> anyhow::Result<()> {
    serde_json::to_writer_pretty(&mut *out, v)?;
    writeln!(out)?;
    Ok(())
}

/// The fixed-width tables every analysis prints: cells separated by one space, each padded to
/// its column's width (numbers right-aligned), and an optional free-text note after two spaces
/// (remarks such as "diverged at iterate n" do not fit a column). Scripts read these columns,
/// so the layout is kept in one place.
struct Table<'a> {
    out: &'a mut dyn Write,
    widths: &'a [usize],
    /// The first column holds names, left-aligned.
    names_first: bool,
}

impl<'a> Table<'a> {
    fn new(out: &'a mut dyn Write, widths: &'a [usize]) -> Self {
        Table {
            out,
            widths,
            names_first: false,
        }
    }

    /// Left-aligns the first column (names rather than numbers).
    fn names_first(mut self) -> Self {
        self.names_first = true;
        self
    }

    /// Writes one line: `cells`, one per column, then the note.
    fn row<S: AsRef<str>>(&mut self, cells: &[S], note: Option<&str>) -> std::io::Result<()> {
        debug_assert_eq!(cells.len(), self.widths.len(), "cells and columns differ");
        let mut line = String::new();
        for (i, (cell, &w)) in cells.iter().zip(self.widths).enumerate() {
            if i > 0 {
                line.push(' ');
            }
            let cell = cell.as_ref();
            line.push_str(&if i == 0 && self.names_first {
                format!("{cell:<w$}")
            } else {
                format!("{cell:>w$}")
            });
        }
        if let Some(note) = note {
            line.push_str("  ");
            line.push_str(note);
        }
        writeln!(self.out, "{line}")
    }
}

/// `x` with `decimals` digits after the point, for a table cell.
fn fixed(x: f64, decimals: usize) -> String {
    format!("{x:.decimals$}")
}

/// The paper's Table 1 values, for comparison.
fn paper_values(m: &MapKind) -> Option<[f64; 2]> {
    if *m == MapKind::from_name(m.name()).ok()? {
        Some(match m {
            MapKind::Ndmh(_) => [0.4112, 0.0625],
            MapKind::Henon(_) => [0.4208, -1.6248],
            MapKind::Lozi(_) => [0.4701, -1.1632],
        })
    } else {
        None
    }
}

#[derive(Serialize)]
struct SpectrumRow {
    map: String,
    name: &'static str,
    init: State,
    #[serde(flatten)]
    spectrum: LyapunovSpectrum,
    paper: Option<[f64; 2]>,
}

#[derive(Serialize)]
struct SweepReport<'a, T> {
    map: String,
    param: &'a str,
    init: State,
    points: &'a [T],
}

fn lyapunov(a: &LyapunovArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    if a.sweep.param.is_some() || a.sweep.from.is_some() || a.sweep.to.is_some() {
        return lyapunov_sweep(a, out);
    }
    let maps: Vec<MapKind> = if a.map.map.is_none() && a.map.set.is_empty() {
        MapKind::all_defaults().to_vec()
    } else {
        vec![a.map.resolve()?]
    };
    let iterations = a.iterations.unwrap_or(LYAPUNOV_ITERATIONS);
    let mut rows = Vec::new();
    for m in maps {
        let init = a.map.init_for(&m);
        let spectrum = chaos::lyapunov_spectrum(&m, init, a.transient, iterations, a.map.bound)?;
        rows.push(SpectrumRow {
            map: m.to_string(),
            name: m.name(),
            init,
            spectrum,
            paper: if init == m.default_initial() {
                paper_values(&m)
            } else {
                None
            },
        });
    }
    if a.output.json {
        return write_json(out, &rows);
    }
    writeln!(
        out,
        "Lyapunov spectrum (QR method; transient {}, {} iterations)",
        a.transient, iterations
    )?;
    let mut table = Table::new(out, &[44, 16, 9, 9, 10, 12]).names_first();
    table.row(
        &["map", "initial", "LE1", "LE2", "LE1+LE2", "<ln|det J|>"],
        Some("paper LE1, LE2"),
    )?;
    for r in &rows {
        let [l1, l2] = r.spectrum.exponents;
        let paper = r
            .paper
            .map(|[p1, p2]| format!("{p1:.4}, {p2:.4}"))
            .unwrap_or_else(|| "-".into());
        table.row(
            &[
                r.map.clone(),
                format!("({}, {})", r.init[0], r.init[1]),
                fixed(l1, 4),
                fixed(l2, 4),
                fixed(l1 + l2, 6),
                fixed(r.spectrum.mean_log_det, 6),
            ],
            Some(&paper),
        )?;
    }
    Ok(())
}

fn lyapunov_sweep(a: &LyapunovArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let m = a.map.resolve()?;
    let range = a.sweep.range(&m, default_lyapunov_param(&m))?;
    let init = a.map.init_for(&m);
    let iterations = a.iterations.unwrap_or(SWEEP_ITERATIONS);
    let mut progress = Progress::new("lyapunov sweep");
    let points = chaos::lyapunov_sweep(
        &m,
        &range,
        init,
        a.transient,
        iterations,
        a.map.bound,
        &mut |d, t| progress.update(d, t),
    )?;
    if a.output.json {
        return write_json(
            out,
            &SweepReport {
                map: m.to_string(),
                param: &range.name,
                init,
                points: &points,
            },
        );
    }
    writeln!(
        out,
        "Lyapunov exponents of {m} versus {} (transient {}, {iterations} iterations each)",
        range.name, a.transient
    )?;
    let mut table = Table::new(out, &[10; 3]);
    table.row(&[range.name.as_str(), "LE1", "LE2"], Some("behaviour"))?;
    for p in &points {
        match &p.outcome {
            Outcome::Bounded(s) => {
                let [l1, l2] = s.exponents;
                table.row(
                    &[fixed(p.param, 4), fixed(l1, 4), fixed(l2, 4)],
                    Some(behaviour(s.exponents)),
                )?;
            }
            Outcome::Diverged { n, .. } => {
                table.row(
                    &[fixed(p.param, 4), "-".into(), "-".into()],
                    Some(&format!("diverged at iterate {n}")),
                )?;
            }
        }
    }
    Ok(())
}

/// Classifies a spectrum (0.005 nats/iterate counts as zero: finite-time estimates jitter).
fn behaviour([l1, l2]: [f64; 2]) -> &'static str {
    const EPS: f64 = 0.005;
    if l2 > EPS {
        "hyperchaotic"
    } else if l1 > EPS {
        "chaotic"
    } else if l1 > -EPS {
        "quasi-periodic / marginal"
    } else {
        "periodic"
    }
}

/// Counts values distinct at a 1e-6 resolution (1 = fixed point, small = periodic window).
fn distinct(values: &[f64]) -> usize {
    let mut v: Vec<i64> = values.iter().map(|x| (x * 1e6).round() as i64).collect();
    v.sort_unstable();
    v.dedup();
    v.len()
}

fn bifurcation(a: &BifurcationArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let m = a.map.resolve()?;
    let range = a.sweep.range(&m, default_bifurcation_param(&m))?;
    let spec = BifurcationSpec {
        map: m,
        range,
        init: a.map.init_for(&m),
        transient: a.transient,
        samples: a.iterations,
        coordinate: a.coord.index(),
        bound: a.map.bound,
    };
    let mut progress = Progress::new("bifurcation");
    let cols = chaos::bifurcation(&spec, &mut |d, t| progress.update(d, t))?;
    if a.output.json {
        #[derive(Serialize)]
        struct Report<'a> {
            map: String,
            param: &'a str,
            coordinate: &'static str,
            init: State,
            transient: u64,
            columns: &'a [BifurcationColumn],
        }
        return write_json(
            out,
            &Report {
                map: m.to_string(),
                param: &spec.range.name,
                coordinate: m.coordinate_names()[spec.coordinate],
                init: spec.init,
                transient: spec.transient,
                columns: &cols,
            },
        );
    }
    let coord = m.coordinate_names()[spec.coordinate];
    writeln!(
        out,
        "Bifurcation of {m}: {coord} versus {} ({} values after a transient of {})",
        spec.range.name, spec.samples, spec.transient
    )?;
    let mut table = Table::new(out, &[10, 10, 10, 9]);
    table.row(
        &[
            spec.range.name.clone(),
            format!("min {coord}"),
            format!("max {coord}"),
            "distinct".into(),
        ],
        None,
    )?;
    for c in &cols {
        match &c.outcome {
            Outcome::Bounded(v) => {
                let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                table.row(
                    &[
                        fixed(c.param, 4),
                        fixed(lo, 4),
                        fixed(hi, 4),
                        distinct(v).to_string(),
                    ],
                    None,
                )?;
            }
            Outcome::Diverged { n, .. } => table.row(
                &[fixed(c.param, 4), "-".into(), "-".into(), "-".into()],
                Some(&format!("diverged at iterate {n}")),
            )?,
        }
    }
    Ok(())
}

fn sensitivity(a: &SensitivityArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let m = a.map.resolve()?;
    let init_a = a.map.init_for(&m);
    let init_b = [init_a[0] + a.delta, init_a[1] + a.delta];
    let s: Sensitivity = chaos::sensitivity(&m, init_a, init_b, a.from_n, a.to_n, a.map.bound)?;
    if a.output.json {
        return write_json(out, &s);
    }
    let [cx, cq] = m.coordinate_names();
    writeln!(
        out,
        "Sensitivity of {m}: ({}, {}) against ({}, {})",
        init_a[0], init_a[1], init_b[0], init_b[1]
    )?;
    let mut table = Table::new(out, &[7, 10, 10, 9, 10, 10, 9]);
    table.row(
        &[
            "n".into(),
            format!("{cx}_a"),
            format!("{cx}_b"),
            format!("|d{cx}|"),
            format!("{cq}_a"),
            format!("{cq}_b"),
            format!("|d{cq}|"),
        ],
        None,
    )?;
    for p in &s.points {
        table.row(
            &[
                p.n.to_string(),
                fixed(p.a[0], 5),
                fixed(p.b[0], 5),
                fixed(p.dx, 5),
                fixed(p.a[1], 5),
                fixed(p.b[1], 5),
                fixed(p.dq, 5),
            ],
            None,
        )?;
    }
    let mean = |f: fn(&chaos::SensitivityPoint) -> f64| {
        s.points.iter().map(f).sum::<f64>() / s.points.len().max(1) as f64
    };
    writeln!(
        out,
        "mean |d{cx}| = {:.4}, mean |d{cq}| = {:.4}, max separation = {:.4}",
        mean(|p| p.dx),
        mean(|p| p.dq),
        s.max_separation()
    )?;
    Ok(())
}

#[derive(Serialize)]
struct CoverageRow {
    points: usize,
    orbit: f64,
    random: f64,
}

fn coverage(a: &CoverageArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let m = a.map.resolve()?;
    let init = a.map.init_for(&m);
    if a.iterations == 0 {
        bail!("--iterations must be at least 1");
    }
    let o = chaos::orbit(&m, init, a.transient + 1, a.iterations, a.map.bound)?;
    let bbox = BoundingBox::of(&o).context("the orbit has no finite point")?;
    let random = chaos::uniform_random_points(&bbox, o.len(), a.seed);
    let k = a.checkpoints.max(1);
    let cps: Vec<usize> = (1..=k).map(|i| i * o.len() / k).collect();
    let co = chaos::coverage_curve(&o, &bbox, a.grid, &cps)?;
    let cr = chaos::coverage_curve(&random, &bbox, a.grid, &cps)?;
    let rows: Vec<CoverageRow> = co
        .iter()
        .zip(&cr)
        .map(|(o, r)| CoverageRow {
            points: o.points,
            orbit: o.fraction,
            random: r.fraction,
        })
        .collect();
    if a.output.json {
        #[derive(Serialize)]
        struct Report<'a> {
            map: String,
            grid: usize,
            bbox: BoundingBox,
            seed: u64,
            rows: &'a [CoverageRow],
        }
        return write_json(
            out,
            &Report {
                map: m.to_string(),
                grid: a.grid,
                bbox,
                seed: a.seed,
                rows: &rows,
            },
        );
    }
    writeln!(
        out,
        "Box-counting coverage of {m} on a {g}x{g} grid over its bounding box \
         [{:.3}, {:.3}] x [{:.3}, {:.3}]",
        bbox.min[0],
        bbox.max[0],
        bbox.min[1],
        bbox.max[1],
        g = a.grid
    )?;
    let percent = |f: f64| format!("{:.2}%", 100.0 * f);
    let mut table = Table::new(out, &[9; 3]);
    table.row(&["points", "orbit", "random"], None)?;
    for r in &rows {
        table.row(
            &[r.points.to_string(), percent(r.orbit), percent(r.random)],
            None,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
