//! The `analyze` subcommand: Lyapunov table (paper Table 1), bifurcation, sensitivity and
//! coverage, as readable tables on stdout or as JSON (`--json`); progress of sweeps on stderr.

use std::io::{IsTerminal, Write};

use anyhow::{bail, Context};
use serde::Serialize;

use crate::chaos::{
    self, BifurcationColumn, BifurcationSpec, BoundingBox, LyapunovSpectrum, MapKind, Outcome,
    ParamRange, Sensitivity, State, DEFAULT_BOUND,
};

/// Iterations for a single spectrum: enough for Hénon's LE1 to ±0.002 (see chaos tests).
pub const LYAPUNOV_ITERATIONS: usize = 1_000_000;
/// Iterations per parameter value in an LE sweep (200 values × 10^5 ≈ 2·10^7 steps).
pub const SWEEP_ITERATIONS: usize = 100_000;
/// Transient discarded before measuring.
pub const LYAPUNOV_TRANSIENT: u64 = 10_000;

/// `hyperpatrol analyze ...`
#[derive(clap::Args, Debug, Clone)]
pub struct AnalyzeArgs {
    /// What to compute.
    #[command(subcommand)]
    pub command: AnalyzeCommand,
}

/// The analyses.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum AnalyzeCommand {
    /// Lyapunov spectrum (the paper's Table 1 without --map), or LE versus a parameter (--param).
    Lyapunov(LyapunovArgs),
    /// Bifurcation diagram: orbit values after a transient, per parameter value.
    Bifurcation(BifurcationArgs),
    /// Sensitivity to initial conditions: two nearby orbits compared over a window.
    Sensitivity(SensitivityArgs),
    /// Box-counting coverage of an orbit, against uniform random points.
    Coverage(CoverageArgs),
}

/// Map names on the command line.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapName {
    /// The paper's non-autonomous discrete memristor hyperchaotic map.
    Ndmh,
    /// The Hénon map.
    Henon,
    /// The Lozi map.
    Lozi,
}

impl MapName {
    fn default_map(self) -> MapKind {
        let name = match self {
            MapName::Ndmh => "ndmh",
            MapName::Henon => "henon",
            MapName::Lozi => "lozi",
        };
        MapKind::from_name(name).unwrap_or_default()
    }
}

/// Options shared by every analysis.
#[derive(clap::Args, Debug, Clone)]
pub struct MapArgs {
    /// The map (default: ndmh; `lyapunov` without --map compares all three).
    #[arg(long, value_enum)]
    pub map: Option<MapName>,
    /// Set a map parameter, e.g. `--set u=0.9` (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE", value_parser = parse_assignment)]
    pub set: Vec<(String, f64)>,
    /// Initial condition (iterate 1), e.g. `--init 0.1,0.1` (default: the map's usual one).
    #[arg(long, value_name = "X,Q", value_parser = parse_state, allow_hyphen_values = true)]
    pub init: Option<State>,
    /// Divergence bound on max(|x|, |q|).
    #[arg(long, default_value_t = DEFAULT_BOUND)]
    pub bound: f64,
}

/// Output format of an analysis.
#[derive(clap::Args, Debug, Clone)]
pub struct OutputArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// A parameter sweep.
#[derive(clap::Args, Debug, Clone)]
pub struct SweepArgs {
    /// The swept parameter (ndmh: c, u, k, r, d; henon/lozi: a, b).
    #[arg(long)]
    pub param: Option<String>,
    /// First value (default: the paper's range for the parameter).
    #[arg(long, allow_hyphen_values = true)]
    pub from: Option<f64>,
    /// Last value.
    #[arg(long, allow_hyphen_values = true)]
    pub to: Option<f64>,
    /// Number of values, both ends included.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
}

/// `analyze lyapunov`
#[derive(clap::Args, Debug, Clone)]
pub struct LyapunovArgs {
    #[command(flatten)]
    #[allow(missing_docs)]
    pub map: MapArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub output: OutputArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub sweep: SweepArgs,
    /// Iterations averaged (default: 1,000,000; 100,000 per value in a sweep).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Iterations discarded first.
    #[arg(long, default_value_t = LYAPUNOV_TRANSIENT)]
    pub transient: u64,
}

/// `analyze bifurcation`
#[derive(clap::Args, Debug, Clone)]
pub struct BifurcationArgs {
    #[command(flatten)]
    #[allow(missing_docs)]
    pub map: MapArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub output: OutputArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub sweep: SweepArgs,
    /// Orbit values kept per parameter value.
    #[arg(long, default_value_t = 200)]
    pub iterations: usize,
    /// Iterations discarded first, per parameter value.
    #[arg(long, default_value_t = 1000)]
    pub transient: u64,
    /// Which coordinate to record.
    #[arg(long, value_enum, default_value_t = Coordinate::X)]
    pub coord: Coordinate,
}

/// A state coordinate.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coordinate {
    /// The first coordinate (x).
    X,
    /// The second coordinate (q for NDMH, y for Hénon/Lozi).
    #[value(alias = "y")]
    Q,
}

impl Coordinate {
    fn index(self) -> usize {
        match self {
            Coordinate::X => 0,
            Coordinate::Q => 1,
        }
    }
}

/// `analyze sensitivity`
#[derive(clap::Args, Debug, Clone)]
pub struct SensitivityArgs {
    #[command(flatten)]
    #[allow(missing_docs)]
    pub map: MapArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub output: OutputArgs,
    /// Offset of the second initial condition on both coordinates (the paper's fleet spacing:
    /// (0.1, 0.1) against (0.11, 0.11)).
    #[arg(long, default_value_t = 0.01, allow_hyphen_values = true)]
    pub delta: f64,
    /// First iterate shown.
    #[arg(long, default_value_t = 1950)]
    pub from_n: u64,
    /// Last iterate shown.
    #[arg(long, default_value_t = 2000)]
    pub to_n: u64,
}

/// `analyze coverage`
#[derive(clap::Args, Debug, Clone)]
pub struct CoverageArgs {
    #[command(flatten)]
    #[allow(missing_docs)]
    pub map: MapArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub output: OutputArgs,
    /// Orbit points counted.
    #[arg(long, default_value_t = 10_000)]
    pub iterations: usize,
    /// Iterations discarded first.
    #[arg(long, default_value_t = 1000)]
    pub transient: u64,
    /// Cells per side of the counting grid over the orbit's bounding box.
    #[arg(long, default_value_t = 100)]
    pub grid: usize,
    /// Seed of the uniform random points compared with.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of checkpoints (rows) between 0 and all points.
    #[arg(long, default_value_t = 10)]
    pub checkpoints: usize,
}

fn parse_assignment(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=VALUE, got `{s}`"))?;
    let v: f64 = value
        .trim()
        .parse()
        .map_err(|e| format!("bad value in `{s}`: {e}"))?;
    if !v.is_finite() {
        return Err(format!("value in `{s}` must be finite"));
    }
    Ok((name.trim().to_string(), v))
}

fn parse_state(s: &str) -> Result<State, String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Q, got `{s}`"))?;
    let x: f64 = a
        .trim()
        .parse()
        .map_err(|e| format!("bad x in `{s}`: {e}"))?;
    let q: f64 = b
        .trim()
        .parse()
        .map_err(|e| format!("bad q in `{s}`: {e}"))?;
    if !(x.is_finite() && q.is_finite()) {
        return Err(format!("initial condition `{s}` must be finite"));
    }
    Ok([x, q])
}

impl MapArgs {
    /// The map with `--set` applied.
    pub fn resolve(&self) -> anyhow::Result<MapKind> {
        let mut m = self.map.unwrap_or(MapName::Ndmh).default_map();
        for (name, v) in &self.set {
            m = m.with_param(name, *v)?;
        }
        Ok(m)
    }

    /// The initial condition: `--init` or the map's usual one.
    pub fn init_for(&self, m: &MapKind) -> State {
        self.init.unwrap_or_else(|| m.default_initial())
    }
}

/// The paper's ranges for its figures, used when --from/--to are left out.
fn default_range(map: &MapKind, param: &str) -> Option<(f64, f64)> {
    match (map.name(), param) {
        ("ndmh", "u") => Some((0.0, 1.0)),
        ("ndmh", "d") => Some((-1.0, 0.0)),
        ("ndmh", "c") => Some((0.0, 1.0)),
        ("henon", "a") => Some((1.0, 1.4)),
        ("henon", "b") => Some((0.0, 0.3)),
        ("lozi", "a") => Some((1.0, 1.8)),
        ("lozi", "b") => Some((0.0, 0.5)),
        _ => None,
    }
}

impl SweepArgs {
    /// The swept range: `--param` (or `default_param`) over `--from..--to` (or the paper's range).
    pub fn range(&self, map: &MapKind, default_param: &str) -> anyhow::Result<ParamRange> {
        let name = self
            .param
            .clone()
            .unwrap_or_else(|| default_param.to_string());
        map.param(&name)?;
        let (from, to) = match (self.from, self.to, default_range(map, &name)) {
            (Some(f), Some(t), _) => (f, t),
            (f, t, Some((df, dt))) => (f.unwrap_or(df), t.unwrap_or(dt)),
            _ => bail!("sweeping `{name}` needs --from and --to"),
        };
        if self.steps == 0 {
            bail!("--steps must be at least 1");
        }
        Ok(ParamRange {
            name,
            from,
            to,
            steps: self.steps,
        })
    }
}

/// The parameter a bifurcation diagram sweeps by default (paper Fig. 2b: x versus d).
pub fn default_bifurcation_param(map: &MapKind) -> &'static str {
    match map {
        MapKind::Ndmh(_) => "d",
        MapKind::Henon(_) | MapKind::Lozi(_) => "a",
    }
}

/// The parameter an LE sweep varies by default (paper Fig. 2d: LE versus u).
pub fn default_lyapunov_param(map: &MapKind) -> &'static str {
    match map {
        MapKind::Ndmh(_) => "u",
        MapKind::Henon(_) | MapKind::Lozi(_) => "a",
    }
}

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
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: AnalyzeArgs,
    }

    fn run_cli(argv: &[&str]) -> anyhow::Result<String> {
        let cli = Cli::try_parse_from(std::iter::once("analyze").chain(argv.iter().copied()))?;
        let mut buf = Vec::new();
        run_to(&cli.args, &mut buf)?;
        Ok(String::from_utf8(buf)?)
    }

    #[test]
    fn lyapunov_without_map_prints_table_1_for_all_three() {
        let text = run_cli(&["lyapunov", "--iterations", "200000"]).unwrap();
        assert!(text.contains("NDMH"), "{text}");
        assert!(text.contains("Hénon"), "{text}");
        assert!(text.contains("Lozi"), "{text}");
        assert!(text.contains("0.4112, 0.0625"), "{text}");
        assert_eq!(text.lines().count(), 5, "{text}");
    }

    #[test]
    fn lyapunov_json_for_one_map_has_the_sum_rule() {
        let text = run_cli(&[
            "lyapunov",
            "--map",
            "henon",
            "--iterations",
            "100000",
            "--json",
        ])
        .unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let rows = v.as_array().unwrap();
        assert_eq!(rows.len(), 1);
        let ex = rows[0]["exponents"].as_array().unwrap();
        let sum = ex[0].as_f64().unwrap() + ex[1].as_f64().unwrap();
        assert!((sum - 0.3f64.ln()).abs() < 1e-9);
    }

    #[test]
    fn lyapunov_sweep_marks_divergent_values() {
        let text = run_cli(&[
            "lyapunov",
            "--param",
            "u",
            "--from",
            "0.9",
            "--to",
            "0.99",
            "--steps",
            "2",
            "--iterations",
            "20000",
        ])
        .unwrap();
        assert!(text.contains("diverged at iterate"), "{text}");
        assert!(
            text.contains("hyperchaotic") || text.contains("chaotic"),
            "{text}"
        );
    }

    #[test]
    fn bifurcation_json_has_one_column_per_step() {
        let text = run_cli(&[
            "bifurcation",
            "--from",
            "-1",
            "--to",
            "-0.5",
            "--steps",
            "5",
            "--iterations",
            "30",
            "--transient",
            "100",
            "--json",
        ])
        .unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["param"], "d");
        let cols = v["columns"].as_array().unwrap();
        assert_eq!(cols.len(), 5);
        assert_eq!(cols[0]["outcome"]["bounded"].as_array().unwrap().len(), 30);
    }

    #[test]
    fn sensitivity_table_covers_the_window() {
        let text = run_cli(&["sensitivity", "--from-n", "10", "--to-n", "19"]).unwrap();
        // Title, header, 10 rows, summary.
        assert_eq!(text.lines().count(), 13, "{text}");
        assert!(text.contains("(0.11, 0.11)"), "{text}");
    }

    #[test]
    fn coverage_compares_with_random_points() {
        let text = run_cli(&[
            "coverage",
            "--iterations",
            "2000",
            "--json",
            "--checkpoints",
            "4",
        ])
        .unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let rows = v["rows"].as_array().unwrap();
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[3]["points"], 2000);
        let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap();
        assert!(f(&rows[3], "orbit") >= f(&rows[0], "orbit"));
        assert!(f(&rows[3], "random") > 0.0);
    }

    #[test]
    fn table_pads_columns_and_appends_notes() {
        let mut buf = Vec::new();
        let mut t = Table::new(&mut buf, &[6, 4]).names_first();
        t.row(&["map", "LE1"], Some("paper"))
            .and_then(|()| t.row(&["Hénon", "0.42"], None))
            .unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert_eq!(text, "map     LE1  paper\nHénon  0.42\n");
        let mut buf = Vec::new();
        Table::new(&mut buf, &[5, 3])
            .row(&["1.5", "-"], None)
            .unwrap();
        assert_eq!(String::from_utf8(buf).unwrap(), "  1.5   -\n");
    }

    #[test]
    fn bad_arguments_are_clear_errors() {
        let e = run_cli(&["lyapunov", "--set", "zz=1", "--map", "ndmh"]).unwrap_err();
        assert!(e.to_string().contains("no parameter `zz`"), "{e}");
        assert!(run_cli(&["bifurcation", "--param", "k"]).is_err());
        assert!(run_cli(&["lyapunov", "--set", "u"]).is_err());
        assert!(run_cli(&["sensitivity", "--init", "nan,1"]).is_err());
        let e = run_cli(&["sensitivity", "--set", "u=0.99", "--to-n", "59000"]).unwrap_err();
        assert!(e.to_string().contains("try u <= 0.95"), "{e}");
    }
}
