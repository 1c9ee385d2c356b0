//! The `analyze` subcommand's clap arguments, their parsers and defaults.

use super::*;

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
    /// How predictable a mission's patrol is to an intruder (docs/adversary.md).
    Adversary(AdversaryArgs),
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
    pub(super) fn index(self) -> usize {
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

/// `analyze adversary`
#[derive(clap::Args, Debug, Clone)]
pub struct AdversaryArgs {
    /// Mission file (TOML).
    pub mission: std::path::PathBuf,
    /// The plan key the patrol is flown with (as `run --plan-key`; overrides `map.key_file`).
    #[arg(long, value_name = "FILE")]
    pub plan_key: Option<std::path::PathBuf>,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub output: OutputArgs,
    /// Seconds the intruder must stay unseen.
    #[arg(long, default_value_t = 20.0)]
    pub dwell: f64,
    /// A vehicle within this many metres sees the intruder.
    #[arg(long, default_value_t = 10.0)]
    pub sensor_range: f64,
    /// Seconds the intruder watched before acting (default: the patrol's first cycle and a
    /// quarter, or half of a shorter plan).
    #[arg(long)]
    pub observe: Option<f64>,
    /// Cycles planned and played over (a mission of `map.cycles`; others play their plan).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(2..=100))]
    pub cycles: u64,
    /// Intruder points along the contour.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub points: u64,
    /// Sampling step (s).
    #[arg(long, default_value_t = 0.5)]
    pub dt: f64,
    /// Seed of the intruder points.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Games averaged: the intruder acts after the watch, and after longer ones spread over
    /// the first half of what follows.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..=100))]
    pub origins: u64,
    /// A flight of the mission (the directory `run --log-dir` or `demo --out` wrote): its
    /// flown positions are scored too, in a row of their own.
    #[arg(long, value_name = "DIR")]
    pub flight: Option<std::path::PathBuf>,
}

pub(super) fn parse_assignment(s: &str) -> Result<(String, f64), String> {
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

pub(super) fn parse_state(s: &str) -> Result<State, String> {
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
pub(super) fn default_range(map: &MapKind, param: &str) -> Option<(f64, f64)> {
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
