//! The `plot` subcommand: writes the chaos figures into a directory.

use std::path::PathBuf;

use anyhow::Context;

use crate::analyze::{
    default_bifurcation_param, default_lyapunov_param, MapArgs, Progress, SweepArgs,
    LYAPUNOV_TRANSIENT, SWEEP_ITERATIONS,
};
use crate::chaos::{self, BifurcationSpec, BoundingBox, MapKind, State};
use crate::preflight::Validated;

/// Which picture to draw.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotKind {
    /// Attractor scatter (x against q).
    Attractor,
    /// Bifurcation diagram (x against a parameter).
    Bifurcation,
    /// Lyapunov exponents against a parameter.
    Lyapunov,
    /// Two nearby orbits against n.
    Sensitivity,
    /// Box-counting coverage of the orbit against uniform random points.
    Coverage,
    /// The mission's contour with its stations' frames and planes (needs MISSION).
    Contour,
    /// Every vehicle's waypoints and trajectory, 3-D and XY/XZ (needs MISSION).
    Trajectories,
    /// The mission's figures, contour and trajectories: its keep-outs, their margins and
    /// each station's plane at its adapted scale S_n (needs MISSION).
    Mission,
    /// `analyze adversary`'s figure at its defaults: the intruder's advantage per patrol and
    /// observer, and position predictability against the horizon (needs MISSION).
    Adversary,
    /// All of the above (the mission figures only with MISSION).
    All,
}

/// Image format of the files written.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// Scalable vector graphics.
    Svg,
    /// PNG bitmap.
    Png,
}

/// `hyperpatrol plot <what> --out DIR`
#[derive(clap::Args, Debug, Clone)]
pub struct PlotArgs {
    /// The picture to draw.
    #[arg(value_enum)]
    pub what: PlotKind,
    /// Mission file: its map, first vehicle's initial condition, contour and plans are drawn.
    pub mission: Option<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long, default_value = "plots")]
    pub out: PathBuf,
    /// Image format.
    #[arg(long, value_enum, default_value_t = ImageFormat::Svg)]
    pub format: ImageFormat,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub map: MapArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub sweep: SweepArgs,
    /// Orbit points drawn (attractor, coverage) or kept per parameter value (bifurcation).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Iterations discarded first.
    #[arg(long, default_value_t = 1000)]
    pub transient: u64,
}

/// Runs `hyperpatrol plot`, printing the files written.
pub fn run(args: &PlotArgs) -> anyhow::Result<()> {
    for f in write_plots(args)? {
        println!("{}", f.display());
    }
    Ok(())
}

/// Writes the requested figures and returns their paths.
pub fn write_plots(args: &PlotArgs) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let validated = match &args.mission {
        Some(p) => {
            let src = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read mission {}", p.display()))?;
            Some(
                crate::preflight::validate(&src)
                    .with_context(|| format!("invalid mission {}", p.display()))?,
            )
        }
        None => None,
    };
    let (m, init) = match &validated {
        Some(v) if args.map.map.is_none() && args.map.set.is_empty() => {
            let m = v.mission.map.kind;
            let init = v
                .mission
                .vehicles
                .first()
                .map(|veh| veh.initial)
                .unwrap_or_else(|| m.default_initial());
            (m, args.map.init.unwrap_or(init))
        }
        _ => {
            let m = args.map.resolve()?;
            (m, args.map.init_for(&m))
        }
    };
    let mut written = chaos_figures(args, &m, init)?;
    let mission_kind = matches!(
        args.what,
        PlotKind::Contour | PlotKind::Trajectories | PlotKind::Mission | PlotKind::Adversary
    );
    match &validated {
        None if mission_kind => anyhow::bail!("`plot {:?}` needs a MISSION file", args.what),
        None => {}
        Some(v) => written.extend(mission_figures(args, v)?),
    }
    if let (Some(path), Some(v)) = (&args.mission, &validated) {
        if args.wants(PlotKind::Adversary) {
            written.push(adversary_figure(args, path, &v.mission.name)?);
        }
    }
    Ok(written)
}

/// `analyze adversary MISSION` at its defaults, drawn.
fn adversary_figure(
    args: &PlotArgs,
    mission: &std::path::Path,
    name: &str,
) -> anyhow::Result<PathBuf> {
    #[derive(clap::Parser)]
    struct Defaults {
        #[command(flatten)]
        a: crate::analyze::AdversaryArgs,
    }
    use clap::Parser as _;
    let d = Defaults::try_parse_from([std::ffi::OsStr::new("adversary"), mission.as_os_str()])
        .context("the adversary analysis' defaults")?;
    let r = crate::analyze::adversary::analyse(&d.a)?;
    let f = args.out.join(format!("{name}-adversary.{}", args.ext()));
    let title = format!(
        "{name}: an intruder unseen {} s (sensor {} m) after watching {:.0} s",
        r.game.dwell_s, r.game.range_m, r.game.observe_s
    );
    super::adversary(&r.rows, &title, &f)?;
    Ok(f)
}

impl PlotArgs {
    fn ext(&self) -> &'static str {
        match self.format {
            ImageFormat::Svg => "svg",
            ImageFormat::Png => "png",
        }
    }

    fn wants(&self, k: PlotKind) -> bool {
        let mission = matches!(k, PlotKind::Contour | PlotKind::Trajectories);
        self.what == k || self.what == PlotKind::All || (mission && self.what == PlotKind::Mission)
    }
}

/// The figures of the map alone (attractor, bifurcation, Lyapunov, sensitivity, coverage).
fn chaos_figures(args: &PlotArgs, m: &MapKind, init: State) -> anyhow::Result<Vec<PathBuf>> {
    let m = *m;
    let names = m.coordinate_names();
    let file = |stem: &str| args.out.join(format!("{}-{stem}.{}", m.name(), args.ext()));
    let want = |k: PlotKind| args.wants(k);
    let mut written = Vec::new();

    if want(PlotKind::Attractor) {
        let n = args.iterations.unwrap_or(10_000);
        let o = chaos::orbit(&m, init, args.transient + 1, n, args.map.bound)?;
        let f = file("attractor");
        super::attractor(&o, names, &format!("{m} attractor"), &f)?;
        written.push(f);
    }
    if want(PlotKind::Bifurcation) {
        let spec = BifurcationSpec {
            map: m,
            range: args.sweep.range(&m, default_bifurcation_param(&m))?,
            init,
            transient: args.transient,
            samples: args.iterations.unwrap_or(200),
            coordinate: 0,
            bound: args.map.bound,
        };
        let mut p = Progress::new("bifurcation");
        let cols = chaos::bifurcation(&spec, &mut |d, t| p.update(d, t))?;
        let f = file("bifurcation");
        let title = format!("{m}: {} versus {}", names[0], spec.range.name);
        super::bifurcation(&cols, &spec.range.name, names[0], &title, &f)?;
        written.push(f);
    }
    if want(PlotKind::Lyapunov) {
        let range = args.sweep.range(&m, default_lyapunov_param(&m))?;
        let mut p = Progress::new("lyapunov sweep");
        let pts = chaos::lyapunov_sweep(
            &m,
            &range,
            init,
            LYAPUNOV_TRANSIENT,
            SWEEP_ITERATIONS,
            args.map.bound,
            &mut |d, t| p.update(d, t),
        )?;
        let f = file("lyapunov");
        let title = format!("{m}: Lyapunov exponents versus {}", range.name);
        super::lyapunov_sweep(&pts, &range.name, &title, &f)?;
        written.push(f);
    }
    if want(PlotKind::Sensitivity) {
        let b = [init[0] + 0.01, init[1] + 0.01];
        let s = chaos::sensitivity(&m, init, b, 1950, 2000, args.map.bound)?;
        let f = file("sensitivity");
        super::sensitivity(&s, names, &format!("{m}: sensitivity"), &f)?;
        written.push(f);
    }
    if want(PlotKind::Coverage) {
        let n = args.iterations.unwrap_or(10_000).max(1);
        let o = chaos::orbit(&m, init, args.transient + 1, n, args.map.bound)?;
        let bbox = BoundingBox::of(&o).context("the orbit has no finite point")?;
        let r = chaos::uniform_random_points(&bbox, n, 1);
        let cps: Vec<usize> = (1..=20).map(|i| i * n / 20).collect();
        let co = chaos::coverage_curve(&o, &bbox, 100, &cps)?;
        let cr = chaos::coverage_curve(&r, &bbox, 100, &cps)?;
        let f = file("coverage");
        super::coverage_curves(
            &[(m.name(), &co), ("uniform random", &cr)],
            &format!("{m}: coverage of a 100x100 grid over its bounding box"),
            &f,
        )?;
        written.push(f);
    }
    Ok(written)
}

/// The figures of a mission: its contour with the stations' frames, and the fleet's plans.
fn mission_figures(args: &PlotArgs, v: &Validated) -> anyhow::Result<Vec<PathBuf>> {
    let ext = args.ext();
    let want = |k: PlotKind| args.wants(k);
    let mut written = Vec::new();
    let name = &v.mission.name;
    let mfile = |stem: &str| args.out.join(format!("{name}-{stem}.{ext}"));
    let contour: Vec<[f64; 3]> = v
        .mission
        .contour
        .polyline(600)?
        .iter()
        .map(|p| [p.x, p.y, p.z])
        .collect();
    if want(PlotKind::Contour) {
        let stations = v.mission.stations()?;
        let scale = v.mission.map.scale;
        let every = (stations.len() / 20).max(1);
        let f = mfile("contour");
        super::contour_frames(
            &contour,
            &stations,
            super::FrameStyle {
                every,
                axis_len: scale,
                plane_half: 1.5 * scale,
            },
            &v.mission.keepouts,
            &format!("{name}: contour, moving frames and planes"),
            &f,
        )?;
        written.push(f);
    }
    if want(PlotKind::Trajectories) {
        let f = mfile("trajectories");
        super::fleet_paths(
            &contour,
            &v.plans,
            0.2,
            &v.mission.keepouts,
            &format!("{name}: waypoints and trajectories"),
            &f,
        )?;
        written.push(f);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: PlotArgs,
    }

    #[test]
    fn plot_all_writes_every_figure() {
        let dir = std::env::temp_dir().join(format!("hyperpatrol-plotcli-{}", std::process::id()));
        let cli = Cli::try_parse_from([
            "plot",
            "all",
            "--out",
            dir.to_str().unwrap(),
            "--format",
            "png",
            "--steps",
            "5",
            "--iterations",
            "500",
        ])
        .unwrap();
        let files = write_plots(&cli.args).unwrap();
        assert_eq!(files.len(), 5);
        for f in &files {
            let len = std::fs::metadata(f).unwrap().len();
            assert!(len > 1000, "{} is {len} bytes", f.display());
        }
    }

    #[test]
    fn mission_figures_need_a_mission_and_are_drawn_from_one() {
        let dir =
            std::env::temp_dir().join(format!("hyperpatrol-plotcli-m-{}", std::process::id()));
        let out = dir.to_str().unwrap();
        let cli = Cli::try_parse_from(["plot", "contour", "--out", out]).unwrap();
        assert!(write_plots(&cli.args).is_err());
        let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/config/tower.toml");
        for what in ["contour", "trajectories"] {
            let cli = Cli::try_parse_from(["plot", what, mission, "--out", out]).unwrap();
            let files = write_plots(&cli.args).unwrap();
            assert_eq!(files.len(), 1);
            assert!(std::fs::metadata(&files[0]).unwrap().len() > 1000);
        }
        for what in ["mission", "adversary"] {
            let cli = Cli::try_parse_from(["plot", what, "--out", out]).unwrap();
            assert!(
                write_plots(&cli.args).is_err(),
                "`plot {what}` needs a MISSION"
            );
        }
        let cli = Cli::try_parse_from(["plot", "adversary", mission, "--out", out]).unwrap();
        let files = write_plots(&cli.args).unwrap();
        assert_eq!(files.len(), 1, "{files:?}");
        assert!(files[0].ends_with("tower-adversary.svg"), "{files:?}");
    }

    /// `plot mission`: the mission's two figures and none of the map's, with the keep-outs
    /// drawn (their outlines add to the figure, which is otherwise the same).
    #[test]
    fn plot_mission_draws_the_mission_figures_with_its_keepouts() {
        let dir =
            std::env::temp_dir().join(format!("hyperpatrol-plotcli-k-{}", std::process::id()));
        let out = dir.to_str().unwrap();
        let crane = concat!(env!("CARGO_MANIFEST_DIR"), "/config/tower-crane.toml");
        let cli = Cli::try_parse_from(["plot", "mission", crane, "--out", out]).unwrap();
        let files = write_plots(&cli.args).unwrap();
        let names: Vec<String> = files
            .iter()
            .filter_map(|f| Some(f.file_name()?.to_str()?.to_owned()))
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(
            names.iter().any(|n| n.ends_with("-contour.svg")),
            "{names:?}"
        );
        assert!(
            names.iter().any(|n| n.ends_with("-trajectories.svg")),
            "{names:?}"
        );
        let with = std::fs::read_to_string(&files[0]).unwrap();
        let mut v = crate::preflight::validate(&std::fs::read_to_string(crane).unwrap()).unwrap();
        v.mission.keepouts.clear();
        let bare = dir.join("bare");
        std::fs::create_dir_all(&bare).unwrap();
        let cli = Cli::try_parse_from(["plot", "mission", crane, "--out", bare.to_str().unwrap()])
            .unwrap();
        let without = mission_figures(&cli.args, &v).unwrap();
        let without = std::fs::read_to_string(&without[0]).unwrap();
        assert!(
            with.len() > without.len() + 1000,
            "keep-outs add {} bytes to the contour figure",
            with.len() as i64 - without.len() as i64
        );
    }

    #[test]
    fn divergent_parameters_are_a_clear_error() {
        let dir =
            std::env::temp_dir().join(format!("hyperpatrol-plotcli-d-{}", std::process::id()));
        let cli = Cli::try_parse_from([
            "plot",
            "attractor",
            "--out",
            dir.to_str().unwrap(),
            "--set",
            "u=0.99",
        ])
        .unwrap();
        let e = write_plots(&cli.args).unwrap_err();
        assert!(e.to_string().contains("u=0.99"), "{e}");
    }
}
