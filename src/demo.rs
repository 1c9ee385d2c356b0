//! `hyperpatrol demo`: the bundled simulator and the daemon on the built-in tower mission,
//! one bounce cycle with takeoff and landing, then the report.
//!
//! Also home of [`SimProcess`], the one way this crate starts `hyperpatrol-sim` (the demo
//! and the integration tests share it): OS-chosen ports, readiness lines parsed, clean `quit`
//! over the control port so the truth file is complete, killed on drop otherwise.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::process::{Child, Command};
use tokio::sync::watch;

use crate::report::TRUTH_FILE;
use crate::run::{self, Finish, FleetStatus, LoadedMission, RunOptions, StopReason};

/// The built-in mission: three vehicles round a 30 m tower, one bounce cycle.
pub const DEFAULT_MISSION: &str = include_str!("../config/tower.toml");

/// Name of the simulator binary.
pub const SIM_BIN: &str = "hyperpatrol-sim";

/// How long the simulator may take to print `ready` (a guard against a hung process).
const SIM_READY_GUARD: Duration = Duration::from_secs(60);

/// Autopilot flavour the simulator imitates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Flavor {
    /// ArduPilot Copter SITL.
    Ardupilot,
    /// PX4 SITL.
    Px4,
}

impl Flavor {
    /// The simulator's `--flavor` value.
    pub fn arg(self) -> &'static str {
        match self {
            Self::Ardupilot => "ardupilot",
            Self::Px4 => "px4",
        }
    }
}

/// `hyperpatrol demo`: simulate three quadrotors and fly the built-in tower patrol.
///
/// Starts `hyperpatrol-sim` (building it with cargo if it is missing), runs the daemon on the
/// mission with takeoff, one full bounce cycle and a landing, prints progress while it flies,
/// then the flight report. Logs, ground truth and plots stay in the output directory.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Autopilot flavour to simulate.
    #[arg(long, value_enum, default_value_t = Flavor::Ardupilot)]
    pub flavor: Flavor,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 10.0)]
    pub speedup: f64,
    /// Fly this mission instead of the built-in tower (its vehicle homes must be 5 m apart
    /// eastwards, like the simulator's spawn points).
    #[arg(long)]
    pub mission: Option<PathBuf>,
    /// Output directory (default demo-out/<UTC timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seconds between progress lines (wall clock).
    #[arg(long, default_value_t = 3.0)]
    pub progress_every: f64,
    /// Fly signed: the daemon and the simulator both use this passphrase file (as `run
    /// --signing-key`).
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Fly the plans of this plan key (as `run --plan-key`; the mission needs `map.cycles`).
    #[arg(long, value_name = "FILE")]
    pub plan_key: Option<PathBuf>,
    #[command(flatten)]
    pub web: crate::web::WebArgs,
}

// ---------------------------------------------------------------------------------------------
// The simulator process.

/// How to start the simulator.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// The binary.
    pub bin: PathBuf,
    /// Flavour.
    pub flavor: Flavor,
    /// Number of vehicles (sysids 1..=N).
    pub vehicles: u8,
    /// Simulated seconds per wall second.
    pub speedup: f64,
    /// Ground-truth CSV to write.
    pub record: Option<PathBuf>,
    /// Where its stderr goes (discarded when `None`).
    pub log: Option<PathBuf>,
    /// Further arguments.
    pub extra: Vec<String>,
}

/// A running simulator with one shared TCP server for all vehicles and a control port.
#[derive(Debug)]
pub struct SimProcess {
    child: Child,
    /// The readiness lines it printed.
    pub lines: Vec<String>,
    /// Its TCP server (every vehicle): connect with `tcpout:ADDR`.
    pub tcp: SocketAddr,
    control: SocketAddr,
}

fn addr_after(line: &str, prefix: &str) -> Option<SocketAddr> {
    line.strip_prefix(prefix)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

impl SimProcess {
    /// Starts the simulator on `tcpin:127.0.0.1:0` and waits for its `ready` line.
    pub async fn spawn(o: &SimOptions) -> Result<Self> {
        let mut cmd = Command::new(&o.bin);
        cmd.arg("--flavor")
            .arg(o.flavor.arg())
            .arg("--vehicles")
            .arg(o.vehicles.to_string())
            .arg("--speedup")
            .arg(o.speedup.to_string())
            .arg("--no-default-links")
            .arg("--link")
            .arg("tcpin:127.0.0.1:0")
            .arg("--control")
            .arg("tcpin:127.0.0.1:0");
        if let Some(r) = &o.record {
            cmd.arg("--record").arg(r);
        }
        cmd.args(&o.extra);
        cmd.stdin(Stdio::null()).stdout(Stdio::piped());
        match &o.log {
            Some(p) => {
                let f = std::fs::File::create(p)
                    .with_context(|| format!("cannot create {}", p.display()))?;
                cmd.stderr(f);
            }
            None => {
                cmd.stderr(Stdio::null());
            }
        }
        cmd.kill_on_drop(true);
        let mut child = cmd
            .spawn()
            .with_context(|| format!("cannot start {}", o.bin.display()))?;
        let stdout = child
            .stdout
            .take()
            .context("the simulator's stdout is not piped")?;
        let mut reader = BufReader::new(stdout).lines();
        let mut lines = Vec::new();
        let read = async {
            while let Some(line) = reader.next_line().await? {
                let done = line.starts_with("ready");
                lines.push(line);
                if done {
                    return Ok::<bool, std::io::Error>(true);
                }
            }
            Ok(false)
        };
        let ready = tokio::time::timeout(SIM_READY_GUARD, read)
            .await
            .map_err(|_| anyhow::anyhow!("the simulator did not get ready: {lines:?}"))??;
        if !ready {
            let status = child.wait().await.ok();
            bail!("the simulator exited ({status:?}) before it was ready: {lines:?}");
        }
        // Keep draining stdout so the simulator never blocks on a full pipe.
        tokio::spawn(async move { while let Ok(Some(_)) = reader.next_line().await {} });
        let tcp = lines
            .iter()
            .find_map(|l| addr_after(l, "listening tcp "))
            .context("the simulator announced no TCP server")?;
        let control = lines
            .iter()
            .find_map(|l| addr_after(l, "control tcp "))
            .context("the simulator announced no control port")?;
        Ok(Self {
            child,
            lines,
            tcp,
            control,
        })
    }

    /// Sends one control-port command and returns the reply lines.
    pub async fn control(&self, command: &str) -> Result<String> {
        let mut s = tokio::net::TcpStream::connect(self.control)
            .await
            .context("cannot reach the simulator's control port")?;
        s.write_all(format!("{command}\n").as_bytes()).await?;
        let mut reply = String::new();
        let read = async {
            let mut buf = [0u8; 4096];
            loop {
                let n = s.read(&mut buf).await?;
                if n == 0 {
                    break;
                }
                reply.push_str(&String::from_utf8_lossy(&buf[..n]));
                if reply
                    .lines()
                    .any(|l| l.starts_with("ok") || l.starts_with("error"))
                {
                    break;
                }
            }
            Ok::<(), std::io::Error>(())
        };
        tokio::time::timeout(Duration::from_secs(10), read)
            .await
            .map_err(|_| anyhow::anyhow!("no reply from the simulator to {command:?}"))??;
        Ok(reply)
    }

    /// Stops the simulator cleanly (`quit`: the truth file is flushed), killing it if it does
    /// not exit in time.
    pub async fn quit(mut self) -> Result<()> {
        let asked = self.control("quit").await;
        let waited = tokio::time::timeout(Duration::from_secs(10), self.child.wait()).await;
        match waited {
            Ok(Ok(_)) => Ok(()),
            _ => {
                let _ = self.child.kill().await;
                asked.and(Err(anyhow::anyhow!("the simulator did not quit; killed")))
            }
        }
    }
}

/// Where the simulator binary should be: next to the running executable (or its parent,
/// for test binaries in `target/*/deps`).
pub fn find_sim() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?;
    let found = [Some(dir), dir.parent()]
        .into_iter()
        .flatten()
        .map(|d| d.join(SIM_BIN))
        .find(|p| p.is_file());
    found
}

/// How `cargo build` must be called to put the simulator next to the executable in `dir`
/// (a cargo profile directory such as `target/release`, or its `deps`): that profile, that
/// target directory, this workspace. The daemon's package is named too, so that the shared
/// dependencies are resolved with the features the daemon was just built with and only the
/// simulator's own crates compile (measured on a fresh clone: the simulator alone resolved
/// fewer features and compiled 21 dependencies again, 50 s; with the daemon, 18 s).
/// `None` when `dir` is not a cargo output directory (an installed binary).
pub fn sim_build_args(dir: &Path, manifest: &Path) -> Option<Vec<String>> {
    let dir = if dir.ends_with("deps") {
        dir.parent()?
    } else {
        dir
    };
    // Every cargo profile directory has a .fingerprint; the target directory a CACHEDIR.TAG.
    if !dir.join(".fingerprint").is_dir() {
        return None;
    }
    let profile = match dir.file_name()?.to_str()? {
        "debug" => "dev",
        name => name,
    };
    let parent = dir.parent()?;
    let mut args: Vec<String> = [
        "build",
        "-p",
        "hyperpatrol-sim",
        "-p",
        "hyperpatrol",
        "--bin",
        SIM_BIN,
    ]
    .into_iter()
    .map(String::from)
    .collect();
    args.extend(["--profile".into(), profile.into()]);
    args.extend(["--manifest-path".into(), manifest.display().to_string()]);
    let target_dir = if parent.join("CACHEDIR.TAG").is_file() {
        parent
    } else {
        // target/<triple>/<profile>: the same triple again.
        let triple = parent.file_name()?.to_str()?;
        args.extend(["--target".into(), triple.into()]);
        parent.parent()?
    };
    args.extend(["--target-dir".into(), target_dir.display().to_string()]);
    Some(args)
}

/// The simulator binary, building it with cargo when it is missing and this executable is
/// one cargo built (`cargo run --profile quick -- demo` on a fresh clone).
pub fn ensure_sim() -> Result<PathBuf> {
    if let Some(p) = find_sim() {
        return Ok(p);
    }
    let exe = std::env::current_exe().context("cannot locate this executable")?;
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
    let args = exe
        .parent()
        .filter(|_| manifest.is_file())
        .and_then(|dir| sim_build_args(dir, &manifest))
        .with_context(|| {
            format!(
                "{SIM_BIN} not found next to {}: install it beside this executable (or build \
                 the workspace: `cargo build --release --workspace`)",
                exe.display()
            )
        })?;
    eprintln!(
        "{SIM_BIN} not found next to this executable: building it with `cargo {}` (only the \
         simulator's own crates, the rest is shared with this build: about 2 min on 2 busy \
         cores)",
        args.join(" ")
    );
    let status = std::process::Command::new("cargo").args(&args).status();
    match status {
        Ok(s) if s.success() => {}
        _ => bail!(
            "{SIM_BIN} is missing and could not be built: run `cargo build --release --workspace` \
             (or `cargo build -p hyperpatrol-sim`) first"
        ),
    }
    find_sim().with_context(|| {
        format!("{SIM_BIN} still not found next to the executable after building it")
    })
}

// ---------------------------------------------------------------------------------------------
// The demo mission.

/// Prepares mission text for a simulated flight: drops every vehicle's own `link` (the
/// simulator's address is passed instead), optionally forces the takeoff and the end action.
pub fn simulated_mission(text: &str, takeoff: bool, end_action: Option<&str>) -> Result<String> {
    let mut doc: toml::Table = text.parse().context("the mission is not valid TOML")?;
    if let Some(toml::Value::Array(vs)) = doc.get_mut("vehicle") {
        for v in vs.iter_mut() {
            if let toml::Value::Table(t) = v {
                t.remove("link");
            }
        }
    }
    let safety = doc
        .entry("safety")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(s) = safety {
        if takeoff {
            s.insert("takeoff".into(), toml::Value::Boolean(true));
        }
        if let Some(a) = end_action {
            s.insert("end_action".into(), toml::Value::String(a.into()));
        }
    }
    toml::to_string(&doc).context("cannot write the mission back as TOML")
}

/// `YYYYmmdd-HHMMSS` in UTC.
fn utc_stamp(t: SystemTime) -> String {
    let secs = t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// One progress line: `t 12s  V1 Patrol 34%  V2 Transit 0%  ...`.
pub fn progress_line(wall: Duration, s: &FleetStatus) -> String {
    let mut line = format!("[{:5.1} s]", wall.as_secs_f64());
    for v in &s.vehicles {
        line.push_str(&format!(
            "  V{} {} {:3.0}%",
            v.sysid,
            v.state,
            100.0 * v.progress()
        ));
        if let Some(e) = v.tracking_error {
            line.push_str(&format!(" err {e:.2} m"));
        }
    }
    line
}

/// Redraws one line per vehicle in place (a terminal), or prints a plain progress line.
#[derive(Debug)]
struct Progress {
    live: bool,
    drawn: usize,
}

impl Progress {
    fn show(&mut self, wall: Duration, s: &FleetStatus) {
        use std::io::Write as _;
        if !self.live {
            println!("{}", progress_line(wall, s));
            return;
        }
        let mut out = String::new();
        if self.drawn > 0 {
            // Back to the first line drawn last time.
            out.push_str(&format!("\x1b[{}F", self.drawn));
        }
        for line in vehicle_lines(wall, s) {
            out.push_str(&format!("\x1b[2K{line}\n"));
        }
        self.drawn = s.vehicles.len();
        let mut stdout = std::io::stdout().lock();
        let _ = stdout
            .write_all(out.as_bytes())
            .and_then(|()| stdout.flush());
    }
}

/// One line per vehicle: `V1  Patrol    station 12/60  err 0.21 m   [ 34.5 s]`.
pub fn vehicle_lines(wall: Duration, s: &FleetStatus) -> Vec<String> {
    s.vehicles
        .iter()
        .map(|v| {
            let station = match (v.station, v.stations) {
                (Some(i), n) if n > 0 => format!("station {:>3}/{n}", i + 1),
                _ => format!("{:>3.0}%", 100.0 * v.progress()),
            };
            let err = v
                .tracking_error
                .map_or_else(String::new, |e| format!("  err {e:.2} m"));
            format!(
                "V{:<3} {:<14} {station}{err}   [{:5.1} s]",
                v.sysid,
                v.state.to_string(),
                wall.as_secs_f64()
            )
        })
        .collect()
}

/// Logs into `path` (the demo's output directory) instead of the terminal the progress lines
/// are drawn on.
fn log_to_file(path: &Path) -> Result<()> {
    let f =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let info = tracing_subscriber::filter::Targets::new()
        .with_default(tracing_subscriber::filter::LevelFilter::INFO);
    tracing_subscriber::fmt()
        .with_ansi(false)
        .with_writer(std::sync::Mutex::new(f))
        .finish()
        .with(info)
        .try_init()
        .map_err(|e| anyhow::anyhow!("cannot set up logging: {e}"))
}

/// The `demo` subcommand. Without a logger set up (the CLI leaves it to the demo in a
/// terminal), the log goes to `demo.log` in the output directory and the progress is one
/// line per vehicle, redrawn in place; otherwise plain progress lines.
pub fn run(a: &DemoArgs) -> Result<()> {
    if !(a.speedup.is_finite() && a.speedup > 0.0 && a.speedup <= 100.0) {
        return Err(crate::error::InvalidInput(format!(
            "--speedup must be in (0, 100], got {}",
            a.speedup
        ))
        .into());
    }
    let text = match &a.mission {
        Some(p) => std::fs::read_to_string(p)
            .with_context(|| format!("cannot read mission {}", p.display()))?,
        None => DEFAULT_MISSION.to_string(),
    };
    let text = simulated_mission(&text, true, Some("land"))?;
    let parsed = crate::mission::parse(&text).context("invalid mission")?;
    let key =
        crate::mission::key::mission_key(&parsed, a.mission.as_deref(), a.plan_key.as_deref())
            .map_err(|e| crate::error::InvalidInput(e.to_string()))?;
    let keyed = parsed.with_plan_key(key).context("invalid mission")?;
    let mission = LoadedMission::from_mission(&text, keyed).context("invalid mission")?;
    let n = mission.validated.mission.vehicles.len();
    let vehicles = u8::try_from(n)
        .ok()
        .filter(|n| *n > 0)
        .context("the mission needs 1..=254 vehicles")?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("demo-out").join(utc_stamp(SystemTime::now())));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    if let Some(k) = &a.signing_key {
        // Refuse a bad key file before anything starts.
        crate::mavio::SigningKey::load(k).map_err(|e| crate::error::InvalidInput(e.to_string()))?;
    }
    let sim_extra: Vec<String> = match &a.signing_key {
        Some(k) => vec!["--signing-key".into(), k.display().to_string()],
        None => Vec::new(),
    };
    let live = !tracing::dispatcher::has_been_set();
    if live {
        log_to_file(&out.join("demo.log"))?;
    }
    let web = a.web.options()?;
    let sim_bin = ensure_sim()?;
    let every = Duration::from_secs_f64(a.progress_every.clamp(0.5, 60.0));
    println!(
        "demo: {} vehicles, {} flavour, {}x real time; logs in {}",
        vehicles,
        a.flavor.arg(),
        a.speedup,
        out.display()
    );
    let rt = run::runtime()?;
    let outcome = rt.block_on(async {
        let sim = SimProcess::spawn(&SimOptions {
            bin: sim_bin,
            flavor: a.flavor,
            vehicles,
            speedup: a.speedup,
            record: Some(out.join(TRUTH_FILE)),
            log: Some(out.join("sim.log")),
            extra: sim_extra,
        })
        .await?;
        let (tx, mut rx) = watch::channel(FleetStatus::default());
        let (web_tx, web_rx) = tokio::sync::oneshot::channel::<String>();
        tokio::spawn(async move {
            if let Ok(url) = web_rx.await {
                println!("demo: live view at {url}");
            }
        });
        let opts = RunOptions {
            links: vec![format!("tcpout:{}", sim.tcp)],
            log_dir: Some(out.clone()),
            autostart: true,
            exit_when_done: true,
            status: Some(tx),
            signing_key: a.signing_key.clone(),
            web: web.clone(),
            on_web: Some(web_tx),
            ..RunOptions::default()
        };
        let start = std::time::Instant::now();
        let printer = tokio::spawn(async move {
            let mut progress = Progress { live, drawn: 0 };
            // Redrawn lines can be frequent; printed ones not.
            let every = if live {
                Duration::from_millis(250)
            } else {
                every
            };
            let mut tick = tokio::time::interval(every);
            tick.tick().await;
            loop {
                tick.tick().await;
                let s = rx.borrow_and_update().clone();
                progress.show(start.elapsed(), &s);
            }
        });
        let outcome = run::run(&mission, opts).await;
        printer.abort();
        let quit = sim.quit().await;
        let outcome = outcome.map_err(run::cli_error)?;
        if let Err(e) = quit {
            tracing::warn!(error = %e, "simulator stop");
        }
        Ok::<_, anyhow::Error>(outcome)
    })?;
    match outcome.reason {
        StopReason::Finished(Finish::Done) => println!("demo: every vehicle landed"),
        StopReason::Finished(Finish::Failed) => println!("demo: a vehicle failed"),
        StopReason::Finished(Finish::Abandoned) => {
            println!("demo: a vehicle left the daemon's control (failsafe)");
        }
        other => println!("demo: stopped ({other:?})"),
    }
    let report = crate::report::analyze_dir(&out)
        .with_context(|| format!("cannot analyse {}", out.display()))?;
    println!("{}", report.to_text());
    println!("logs and plots: {}", out.display());
    if let StopReason::Finished(Finish::Failed | Finish::Abandoned) = outcome.reason {
        bail!("not every vehicle finished (see {})", out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_matches_known_dates() {
        assert_eq!(utc_stamp(UNIX_EPOCH), "19700101-000000");
        let t = UNIX_EPOCH + Duration::from_secs(1_709_210_096); // 2024-02-29 12:34:56
        assert_eq!(utc_stamp(t), "20240229-123456");
    }

    /// A fake cargo layout under a fresh temporary directory: `target/CACHEDIR.TAG` and each
    /// `profile_dirs` entry (relative to `target`) with a `.fingerprint`.
    fn fake_target(name: &str, profile_dirs: &[&str]) -> PathBuf {
        let root = std::env::temp_dir().join(format!("hp-demo-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let target = root.join("target");
        for d in profile_dirs {
            std::fs::create_dir_all(target.join(d).join(".fingerprint")).unwrap();
        }
        std::fs::write(target.join("CACHEDIR.TAG"), "").unwrap();
        target
    }

    fn arg_after<'a>(args: &'a [String], flag: &str) -> Option<&'a str> {
        let i = args.iter().position(|a| a == flag)?;
        args.get(i + 1).map(String::as_str)
    }

    #[test]
    fn the_simulator_is_built_in_the_profile_and_target_dir_of_the_executable() {
        let manifest = Path::new("/src/hyperpatrol/Cargo.toml");
        let t = fake_target(
            "profiles",
            &["release", "debug", "x86_64-unknown-linux-gnu/release"],
        );
        std::fs::create_dir_all(t.join("debug").join("deps")).unwrap();

        let a = sim_build_args(&t.join("release"), manifest).unwrap();
        assert_eq!(arg_after(&a, "--profile"), Some("release"), "{a:?}");
        assert_eq!(arg_after(&a, "--target-dir"), Some(t.to_str().unwrap()));
        assert_eq!(
            arg_after(&a, "--manifest-path"),
            Some("/src/hyperpatrol/Cargo.toml")
        );
        assert_eq!(arg_after(&a, "-p"), Some("hyperpatrol-sim"));
        // With the daemon's package: its features, nothing compiled twice.
        assert!(a.windows(2).any(|w| w == ["-p", "hyperpatrol"]), "{a:?}");
        assert_eq!(arg_after(&a, "--bin"), Some("hyperpatrol-sim"));
        assert!(!a.iter().any(|x| x == "--target"), "{a:?}");

        // A test binary in target/debug/deps: the dev profile, the same target directory.
        let a = sim_build_args(&t.join("debug").join("deps"), manifest).unwrap();
        assert_eq!(arg_after(&a, "--profile"), Some("dev"), "{a:?}");
        assert_eq!(arg_after(&a, "--target-dir"), Some(t.to_str().unwrap()));

        // Cross builds keep their triple.
        let a = sim_build_args(&t.join("x86_64-unknown-linux-gnu/release"), manifest).unwrap();
        assert_eq!(
            arg_after(&a, "--target"),
            Some("x86_64-unknown-linux-gnu"),
            "{a:?}"
        );
        assert_eq!(arg_after(&a, "--target-dir"), Some(t.to_str().unwrap()));

        // An installed binary (no cargo layout around it) is not built.
        assert!(sim_build_args(&t.parent().unwrap().join("bin"), manifest).is_none());
        let _ = std::fs::remove_dir_all(t.parent().unwrap());
    }

    #[test]
    fn simulated_mission_drops_links_and_forces_landing() {
        let text = simulated_mission(DEFAULT_MISSION, true, Some("land")).unwrap();
        assert!(!text.contains("tcpout"), "{text}");
        let m = LoadedMission::from_toml(&text).unwrap();
        let m = &m.validated.mission;
        assert!(m.vehicles.iter().all(|v| v.link.is_none()));
        assert!(m.safety.takeoff);
        assert_eq!(m.safety.end_action, crate::mission::EndAction::Land);
        assert_eq!(m.vehicles.len(), 3);
    }

    #[test]
    fn one_progress_line_per_vehicle_with_its_station_and_error() {
        use crate::run::VehicleStatus;
        use crate::vehicle::State;
        let v = |sysid, state, station, err| VehicleStatus {
            sysid,
            state,
            plan_time: 25.0,
            duration: 100.0,
            tracking_error: err,
            station,
            stations: 60,
        };
        let s = FleetStatus {
            vehicles: vec![
                v(1, State::Patrol, Some(11), Some(0.214)),
                v(2, State::Transit, None, None),
            ],
            finished: None,
        };
        let lines = vehicle_lines(Duration::from_secs_f64(34.5), &s);
        assert_eq!(lines.len(), 2);
        assert!(lines[0].starts_with("V1 "), "{}", lines[0]);
        assert!(lines[0].contains("station  12/60"), "{}", lines[0]);
        assert!(lines[0].contains("err 0.21 m"), "{}", lines[0]);
        assert!(lines[0].ends_with("[ 34.5 s]"), "{}", lines[0]);
        assert!(
            lines[1].contains(" 25%") && !lines[1].contains("err"),
            "{}",
            lines[1]
        );
    }
}
