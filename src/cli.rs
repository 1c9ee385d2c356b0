//! Command-line interface: clap definitions and dispatch.
//!
//! Adding a subcommand is one [`Command`] variant (with its `Args` struct) and one arm in
//! [`dispatch`]. Errors reach the edge as `anyhow::Error`; an [`InvalidInput`] (or a
//! [`MissionErrors`]) anywhere in the chain exits with 2, anything else with 1.

use std::fs;
use std::io::{self, BufWriter, IsTerminal as _, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::mission::MissionErrors;
use crate::plan::Plan;
use crate::preflight::Validated;

/// Exit code for invalid input (a bad mission, bad arguments), as clap uses for usage errors.
pub const EXIT_INVALID: u8 = 2;
/// Exit code for runtime errors.
pub const EXIT_RUNTIME: u8 = 1;

pub use crate::error::InvalidInput;
pub use run_cmd::RunArgs;

mod run_cmd;
mod stations;

pub use stations::STATION_COLUMNS;

#[derive(Debug, Parser)]
#[command(
    name = "hyperpatrol",
    version,
    about = "Hyperchaotic surveillance patrols for MAVLink quadrotors"
)]
pub struct Cli {
    /// Log level (error, warn, info, debug, trace) or `target=level` directives, comma-separated
    /// (`info,hyperpatrol::link=debug`);
    /// default info. `demo` in a terminal logs to its output directory unless this is given.
    #[arg(long, global = true)]
    pub log_level: Option<String>,
    /// Logs as JSON lines (on stderr, like all logs).
    #[arg(long, global = true)]
    pub log_json: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Plan a mission: waypoints or the sampled trajectory as CSV or JSON (no MAVLink).
    Plan(PlanArgs),
    /// Validate a mission: limits, divergence, geofence, separation (exit 2 if invalid).
    Check(CheckArgs),
    /// Analyse the chaotic maps: Lyapunov spectrum, bifurcation, sensitivity, coverage.
    Analyze(crate::analyze::AnalyzeArgs),
    /// Draw pictures (SVG/PNG): contour and frames, trajectories, attractor, bifurcation, LE sweep.
    Plot(crate::plot::PlotArgs),
    /// Report on a flight-log directory: tracking error, separation, coverage, with plots.
    Report(crate::report::ReportArgs),
    /// Run the daemon: fly MISSION through MAVLink links (see `run --help`).
    #[command(long_about = run_cmd::RUN_LONG_ABOUT)]
    Run(RunArgs),
    /// The simulator and the daemon on the built-in mission, then the report.
    Demo(crate::demo::DemoArgs),
}

/// Runs the subcommand.
pub fn dispatch(cmd: &Command) -> Result<()> {
    match cmd {
        Command::Plan(a) => run_plan(a),
        Command::Check(a) => run_check(a),
        Command::Analyze(a) => crate::analyze::run(a),
        Command::Plot(a) => crate::plot::run(a),
        Command::Report(a) => crate::report::run(a),
        Command::Run(a) => run_cmd::run(a),
        Command::Demo(a) => crate::demo::run(a),
    }
}

/// Entry point of the `hyperpatrol` binary.
pub fn main() -> ExitCode {
    // clap prints usage errors itself and exits with 2; --help/--version exit 0.
    let cli = Cli::parse();
    // `demo` in a terminal shows live progress lines and sets up its own log file (see
    // `demo::run`); everything else logs on stderr from here.
    let demo_live = matches!(cli.command, Command::Demo(_))
        && cli.log_level.is_none()
        && !cli.log_json
        && io::stdout().is_terminal();
    if !demo_live {
        let level = cli.log_level.as_deref().unwrap_or("info");
        if let Err(e) = init_tracing(level, cli.log_json) {
            eprintln!("error: {e:#}");
            return ExitCode::from(EXIT_INVALID);
        }
    }
    match dispatch(&cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit_code(&e))
        }
    }
}

/// 2 for invalid input anywhere in the error chain, else 1.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    let invalid = e
        .chain()
        .any(|c| c.is::<InvalidInput>() || c.is::<MissionErrors>());
    if invalid {
        EXIT_INVALID
    } else {
        EXIT_RUNTIME
    }
}

fn init_tracing(level: &str, json: bool) -> Result<()> {
    use tracing_subscriber::filter::Targets;
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let filter: Targets = level
        .parse()
        .map_err(|e| InvalidInput(format!("--log-level {level:?}: {e}")))?;
    // Colours only on a terminal: a log redirected to a file or read by journald stays text.
    let builder = tracing_subscriber::fmt()
        .with_ansi(io::stderr().is_terminal())
        .with_writer(io::stderr);
    let res = if json {
        builder.json().finish().with(filter).try_init()
    } else {
        builder.finish().with(filter).try_init()
    };
    res.map_err(|e| anyhow::anyhow!("cannot set up logging: {e}"))
}

// ---------------------------------------------------------------------------------------------
// Shared helpers.

/// Reads and validates a mission file. Unreadable file: runtime error; invalid: [`MissionErrors`].
pub fn load_mission(path: &Path) -> Result<Validated> {
    load_mission_cycles(path, None, None)
}

/// [`load_mission`] planning `cycles` cycles of a mission of `map.cycles`, with a plan key.
fn load_mission_cycles(
    path: &Path,
    cycles: Option<usize>,
    plan_key: Option<&Path>,
) -> Result<Validated> {
    let v = crate::error::mission_file(crate::mission::key::read_keyed(path, plan_key))?
        .1
        .and_then(|m| crate::preflight::validate_mission_cycles(m, cycles))
        .with_context(|| format!("invalid mission {}", path.display()))?;
    for w in &v.warnings {
        tracing::warn!("{w}");
    }
    Ok(v)
}

/// Output to a file or stdout, buffered.
fn open_out(out: Option<&Path>) -> Result<Box<dyn Write>> {
    Ok(match out {
        Some(p) => Box::new(BufWriter::new(
            fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None => Box::new(BufWriter::new(io::stdout().lock())),
    })
}

// ---------------------------------------------------------------------------------------------
// check

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Print the problems as a JSON list of {path, message} (and `[]` when valid).
    #[arg(long)]
    pub json: bool,
    /// A mission of `map.cycles`: plan and check this many cycles (default: all of a count,
    /// 3 of an endless patrol) and print each one's margins.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub cycles: Option<u64>,
    /// The plan key (a file only its owner may read; overrides `map.key_file`): the plans
    /// checked are the keyed ones every companion with the key flies (docs/mission.md).
    #[arg(long, value_name = "FILE")]
    pub plan_key: Option<PathBuf>,
}

fn run_check(a: &CheckArgs) -> Result<()> {
    let mission = crate::error::mission_file(crate::mission::key::read_keyed(
        &a.mission,
        a.plan_key.as_deref(),
    ))?
    .1;
    let mut out = io::stdout().lock();
    let cycles = a.cycles.map(|n| n as usize);
    match mission.and_then(|m| crate::preflight::validate_mission_cycles(m, cycles)) {
        Ok(v) => {
            if a.json {
                writeln!(out, "[]")?;
            } else {
                for w in &v.warnings {
                    writeln!(out, "warning: {w}")?;
                }
                writeln!(out, "{}", summary(&a.mission, &v))?;
                write!(out, "{}", stations::keepout_table(&v))?;
                if let Some(c) = &v.cycles {
                    write!(out, "{}", cycle_table(&v, &c.reports))?;
                }
            }
            Ok(())
        }
        Err(errs) => {
            if a.json {
                serde_json::to_writer_pretty(&mut out, &errs.issues)?;
                writeln!(out)?;
            } else {
                for i in &errs.issues {
                    writeln!(out, "{i}")?;
                }
            }
            out.flush()?;
            Err(InvalidInput(format!(
                "{}: {} problem{}",
                a.mission.display(),
                errs.issues.len(),
                if errs.issues.len() == 1 { "" } else { "s" }
            ))
            .into())
        }
    }
}

fn summary(path: &Path, v: &Validated) -> String {
    let m = &v.mission;
    let dur = v.plans.iter().map(Plan::duration).fold(0.0, f64::max);
    let sep = match &v.separation {
        Some(r) => format!(
            ", closest approach {:.2} m (vehicles {} and {} at t = {:.1} s)",
            r.min_distance, v.plans[r.a].vehicle_id, v.plans[r.b].vehicle_id, r.t
        ),
        None => String::new(),
    };
    let slip = match &v.slip {
        Some(r) => format!(
            ", slip margin {:.2} m at ±{} s (vehicle {} at t = {:.1} s, {} at t = {:.1} s)",
            r.min_distance, r.slip, v.plans[r.a].vehicle_id, r.t_a, v.plans[r.b].vehicle_id, r.t_b
        ),
        None => String::new(),
    };
    let waypoints = v.plans.iter().map(Plan::waypoint_count).max().unwrap_or(0);
    let cycles = match (&v.cycles, m.map.cycles) {
        (Some(c), crate::mission::Cycles::Endless) => {
            format!(", {} cycles of an endless patrol checked", c.reports.len())
        }
        (Some(c), _) => format!(", {} cycles", c.reports.len()),
        (None, _) => String::new(),
    };
    format!(
        "ok: {} \"{}\": {} vehicle{}, {} waypoints each{}, {:.1} s{}{}",
        path.display(),
        m.name,
        m.vehicles.len(),
        if m.vehicles.len() == 1 { "" } else { "s" },
        waypoints,
        cycles,
        dur,
        sep,
        slip
    )
}

/// One line per planned cycle: when it flies, its closest approaches and the search's work.
fn cycle_table(v: &Validated, reports: &[crate::plan::cycles::CycleReport]) -> String {
    use std::fmt::Write as _;
    let id = |i: usize| v.plans.get(i).map_or(0, |p| p.vehicle_id.0);
    let approach = |a: &Option<crate::plan::cycles::Approach>| match a {
        Some(a) => format!(
            "{:>7.2} m ({}-{} at {:>7.1} s)",
            a.distance,
            id(a.a),
            id(a.b),
            a.t
        ),
        None => format!("{:>29}", "-"),
    };
    let mut out = String::from(
        "cycle    start s      end s   closest on one clock          with slipped clocks           candidates (most)\n",
    );
    for r in reports {
        let _ = writeln!(
            out,
            "{:>5} {:>10.1} {:>10.1}   {}   {}   {:>5} ({})",
            r.cycle,
            r.start,
            r.end,
            approach(&r.one_clock),
            approach(&r.slip),
            r.tried,
            r.most
        );
    }
    out
}

// ---------------------------------------------------------------------------------------------
// plan

/// `plan --deconflict`: the search runs on the parsed mission (a mission whose plan fails the
/// separation check can be repaired too), its proposal is checked like `check` would.
fn run_deconflict(a: &PlanArgs) -> Result<()> {
    use crate::preflight::deconflict::{deconflict, vehicle_tables, DeconflictOptions};
    let src = fs::read_to_string(&a.mission)
        .with_context(|| format!("cannot read mission {}", a.mission.display()))?;
    let mut m = crate::mission::parse(&src)
        .with_context(|| format!("invalid mission {}", a.mission.display()))?;
    // Search with the keep-outs' per-station scale: the plans flown are those.
    m.reach = crate::plan::keepout::adapt(&m)
        .map_err(|e| InvalidInput(format!("{}: keepout: {e}", a.mission.display())))?;
    let opts = DeconflictOptions {
        iterations: a.iterations,
        seed: a.seed,
    };
    let d =
        deconflict(&m, &opts).map_err(|e| InvalidInput(format!("{}: {e}", a.mission.display())))?;
    let mut proposed = m.clone();
    proposed.vehicles = d.vehicles.clone();
    crate::preflight::validate_mission(proposed)
        .context("the proposed vehicles do not pass check (please report this)")?;
    let mut out = open_out(a.out.as_deref())?;
    let slip = m.safety.timing_slip;
    writeln!(
        out,
        "# hyperpatrol plan --deconflict {} --iterations {} --seed {} ({} change{} kept)",
        a.mission.display(),
        a.iterations,
        a.seed,
        d.accepted,
        if d.accepted == 1 { "" } else { "s" }
    )?;
    writeln!(
        out,
        "# slip margin at ±{slip} s: {:.2} m -> {:.2} m; closest approach on one clock: {:.2} m -> {:.2} m",
        d.before.min_distance, d.after.min_distance, d.separation_before, d.separation_after
    )?;
    writeln!(
        out,
        "# replace the mission's [[vehicle]] tables with these:\n"
    )?;
    write!(out, "{}", vehicle_tables(&d.vehicles))?;
    out.flush()?;
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Csv,
    Json,
}

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// The plan key (a file only its owner may read; overrides `map.key_file`).
    #[arg(long, value_name = "FILE")]
    pub plan_key: Option<PathBuf>,
    /// Only this vehicle (system id).
    #[arg(long)]
    pub vehicle: Option<u8>,
    /// Sample this long, s (default: each vehicle's own plan duration).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Samples per second (default: the mission's stream.rate_hz).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Print the waypoints instead of the sampled trajectory.
    #[arg(long)]
    pub waypoints: bool,
    /// Print the stations instead: position, the map's scale there (S_n, smaller near
    /// keep-outs) and the nearest keep-out's clearance.
    #[arg(long, conflicts_with_all = ["waypoints", "vehicle", "duration", "rate"])]
    pub stations: bool,
    #[arg(long, value_enum, default_value_t = Format::Csv)]
    pub format: Format,
    /// Write here instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Instead of the plan: search the vehicles' phases and initial states for the largest
    /// slip margin (closest approach with clocks ±safety.timing_slip off) and print the
    /// `[[vehicle]]` tables it proposes, with the margins before and after as comments.
    #[arg(long, conflicts_with_all = ["vehicle", "duration", "rate", "waypoints"])]
    pub deconflict: bool,
    /// --deconflict: proposals to try (each re-plans one vehicle).
    #[arg(long, default_value_t = 300, requires = "deconflict")]
    pub iterations: usize,
    /// --deconflict: seed of the search (the result depends only on mission, seed, iterations).
    #[arg(long, default_value_t = 1, requires = "deconflict")]
    pub seed: u64,
    /// A mission of `map.cycles`: plan this many cycles (default: all of a count, 3 of an
    /// endless patrol); each one's margins go to stderr.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub cycles: Option<u64>,
}

/// CSV header of the sampled trajectory (ENU m, m/s, m/s², s, rad).
pub const TRAJECTORY_COLUMNS: &str = "vehicle,t,station,x,y,z,vx,vy,vz,ax,ay,az,yaw";
/// CSV header of `--waypoints`.
pub const WAYPOINT_COLUMNS: &str = "vehicle,j,station,x,y,z";

#[derive(serde::Serialize)]
struct TrajRow {
    vehicle: u8,
    t: f64,
    station: usize,
    x: f64,
    y: f64,
    z: f64,
    vx: f64,
    vy: f64,
    vz: f64,
    ax: f64,
    ay: f64,
    az: f64,
    yaw: f64,
}

#[derive(serde::Serialize)]
struct WpRow {
    vehicle: u8,
    j: usize,
    station: usize,
    x: f64,
    y: f64,
    z: f64,
}

fn run_plan(a: &PlanArgs) -> Result<()> {
    if a.deconflict {
        return run_deconflict(a);
    }
    if let Some(d) = a.duration {
        if !(d.is_finite() && d >= 0.0) {
            return Err(InvalidInput(format!("--duration must be >= 0 s, got {d}")).into());
        }
    }
    if let Some(r) = a.rate {
        if !(r.is_finite() && r > 0.0 && r <= 10_000.0) {
            return Err(InvalidInput(format!("--rate must be in (0, 10000] Hz, got {r}")).into());
        }
    }
    let v = load_mission_cycles(
        &a.mission,
        a.cycles.map(|n| n as usize),
        a.plan_key.as_deref(),
    )?;
    if let Some(c) = &v.cycles {
        eprint!("{}", cycle_table(&v, &c.reports));
    }
    let plans: Vec<&Plan> = v
        .plans
        .iter()
        .filter(|p| a.vehicle.is_none_or(|id| p.vehicle_id.0 == id))
        .collect();
    if plans.is_empty() {
        let id = a.vehicle.unwrap_or(0);
        return Err(InvalidInput(format!(
            "no vehicle with id {id} in {}",
            a.mission.display()
        ))
        .into());
    }
    let rate = a.rate.unwrap_or(v.mission.stream.rate_hz);
    let mut out = open_out(a.out.as_deref())?;
    if a.stations {
        stations::write_stations(&mut out, &v.mission, a.format)?;
    } else if a.waypoints {
        write_waypoints(&mut out, &plans, a.format)?;
    } else {
        write_trajectory(&mut out, &plans, a.format, rate, a.duration)?;
    }
    out.flush()?;
    Ok(())
}

/// `plan --waypoints`: every vehicle's waypoints, as CSV rows or one JSON array.
fn write_waypoints(out: &mut impl Write, plans: &[&Plan], format: Format) -> Result<()> {
    if format == Format::Csv {
        writeln!(out, "{WAYPOINT_COLUMNS}")?;
        for p in plans {
            for w in p.waypoints() {
                writeln!(
                    out,
                    "{},{},{},{},{},{}",
                    p.vehicle_id, w.j, w.station, w.pos.x, w.pos.y, w.pos.z
                )?;
            }
        }
        return Ok(());
    }
    let rows: Vec<WpRow> = plans
        .iter()
        .flat_map(|p| {
            p.waypoints().map(|w| WpRow {
                vehicle: p.vehicle_id.0,
                j: w.j,
                station: w.station,
                x: w.pos.x,
                y: w.pos.y,
                z: w.pos.z,
            })
        })
        .collect();
    serde_json::to_writer(&mut *out, &rows)?;
    writeln!(out)?;
    Ok(())
}

/// `plan`: every vehicle's trajectory sampled at i/rate for i = 0..=floor(duration·rate),
/// the duration its plan's unless `--duration`, as CSV rows or one JSON array.
fn write_trajectory(
    out: &mut impl Write,
    plans: &[&Plan],
    fmt: Format,
    rate: f64,
    duration: Option<f64>,
) -> Result<()> {
    if fmt == Format::Csv {
        writeln!(out, "{TRAJECTORY_COLUMNS}")?;
    } else {
        write!(out, "[")?;
    }
    let mut first = true;
    for p in plans {
        let duration = duration.unwrap_or_else(|| p.duration());
        let n = (duration * rate + 1e-9).floor() as u64;
        for i in 0..=n {
            let s = p.sample(i as f64 / rate);
            let t = i as f64 / rate;
            let row = TrajRow {
                vehicle: p.vehicle_id.0,
                t,
                station: s.station,
                x: s.pos.x,
                y: s.pos.y,
                z: s.pos.z,
                vx: s.vel.x,
                vy: s.vel.y,
                vz: s.vel.z,
                ax: s.acc.x,
                ay: s.acc.y,
                az: s.acc.z,
                yaw: s.yaw,
            };
            if fmt == Format::Csv {
                writeln!(
                    out,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                    row.vehicle,
                    row.t,
                    row.station,
                    row.x,
                    row.y,
                    row.z,
                    row.vx,
                    row.vy,
                    row.vz,
                    row.ax,
                    row.ay,
                    row.az,
                    row.yaw
                )?;
            } else {
                if !first {
                    write!(out, ",")?;
                }
                serde_json::to_writer(&mut *out, &row)?;
            }
            first = false;
        }
    }
    if fmt == Format::Json {
        writeln!(out, "]")?;
    }
    Ok(())
}
