//! `hyperpatrol-sim`: a MAVLink quadrotor fleet that stands in for ArduPilot Copter SITL or
//! PX4 SITL.
//!
//! On start it prints one line per endpoint on stdout, then `ready`, so that scripts and tests
//! can wait for it:
//! ```text
//! listening tcp 127.0.0.1:5760 sysid 1 link 0
//! sending udp 127.0.0.1:14540 from 127.0.0.1:14580 sysid 1 link 0
//! listening udp 127.0.0.1:40000 sysid all link 2
//! serial-pty: /dev/pts/7 sysid 1 link 3
//! control tcp 127.0.0.1:40001
//! ready vehicles 2 flavor ardupilot
//! ```
//! Logs go to stderr (`RUST_LOG` filters them).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::{Parser, ValueEnum};
use nalgebra::Vector3;
use tracing::info;

use hyperpatrol_sim::fleet::schedule::{CutSpec, RebootSpec, Schedule};
use hyperpatrol_sim::fleet::{self, ClockMode, FleetBuilder, FleetConfig, RecordConfig, Scope};
use hyperpatrol_sim::links::{parse_delay_ms, EndpointKind, EndpointSpec, FaultConfig};
use hyperpatrol_sim::mavio::{SigningKey, SimSigning};
use hyperpatrol_sim::model::QuadModel;
use hyperpatrol_sim::physics::Environment;
use hyperpatrol_sim::protocol::{BootTimes, Flavor, SimVehicle, VehicleConfig};

/// EKF2 on SIH (PX4 v1.15.4 SITL, measured on the tower patrol): the rate of its position less
/// its velocity, 0.27 m/s rms per horizontal axis.
const SIH_VELOCITY_BIAS: f64 = 0.27;
/// Earth radius used to place the vehicles' homes side by side, m.
const EARTH_RADIUS_M: f64 = 6_378_137.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FlavorArg {
    Ardupilot,
    Px4,
}

/// MAVLink quadrotor fleet simulator speaking like ArduPilot Copter SITL or PX4 SITL.
///
/// Default links per vehicle i (0-based, sysid i+1): ArduPilot: TCP server on 127.0.0.1,
/// port 5760+10i. PX4: UDP push to 127.0.0.1:14540+i from local port 14580+i (API/offboard
/// link) and to 127.0.0.1:14550 from 18570+i (GCS link). --base-port shifts all of them.
#[derive(Debug, Parser)]
#[command(name = "hyperpatrol-sim", version, about, long_about = None)]
struct Cli {
    /// Which autopilot to imitate.
    #[arg(long, value_enum, default_value_t = FlavorArg::Ardupilot)]
    flavor: FlavorArg,
    /// Number of vehicles (system ids 1..=N).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=254))]
    vehicles: u8,
    /// Airframe: `default` (1.5 kg quad) or `paper` (200 g quad).
    #[arg(long, default_value = "default")]
    model: String,
    /// Home of vehicle 0 as LAT,LON,ALT (degrees, degrees, metres AMSL). Default: CMAC for
    /// ArduPilot (-35.363261,149.165230,584), Zurich for PX4 (47.397742,8.545594,488).
    #[arg(long, value_parser = parse_home, allow_hyphen_values = true)]
    home: Option<[f64; 3]>,
    /// Vehicle i spawns this many metres east of vehicle 0.
    #[arg(long, default_value_t = 5.0)]
    spacing: f64,
    /// First default port (ArduPilot: TCP 5760; PX4: API UDP 14540); the others keep their
    /// offsets.
    #[arg(long)]
    base_port: Option<u16>,
    /// Open no default links (use --link / --link-vehicle).
    #[arg(long)]
    no_default_links: bool,
    /// Extra endpoint shared by all vehicles (repeatable): udpout:IP:PORT[,from=IP:PORT],
    /// udpin:IP:PORT, tcpin:IP:PORT, serial-pty[:SYMLINK]; options ,loss=P ,dup=P ,corrupt=P
    /// ,delay=MS override the global fault flags. Port 0 picks a free port.
    #[arg(long = "link", visible_alias = "out", value_name = "SPEC")]
    links: Vec<EndpointSpec>,
    /// Extra endpoint for one vehicle: SYSID=SPEC (repeatable).
    #[arg(long = "link-vehicle", value_name = "SYSID=SPEC", value_parser = parse_link_vehicle)]
    link_vehicle: Vec<(u8, EndpointSpec)>,
    /// Control port (cut/restore links, status, lockstep steps): tcpin:IP:PORT.
    #[arg(long, value_name = "tcpin:IP:PORT")]
    control: Option<String>,
    /// Seed of every random draw (gusts, GPS noise, link faults).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write ground truth to this CSV file.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Ground-truth rows per simulated second.
    #[arg(long, default_value_t = 10.0)]
    record_rate: f64,
    /// Simulated seconds per wall second. 0: as fast as possible while clients keep up (never
    /// over 2 simulated s ahead of what a reading TCP/UDP client has read; docs/autopilots.md §5).
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// Advance time only on the control port's `step S` (needs --control).
    #[arg(long)]
    lockstep: bool,
    /// Physics rate, Hz.
    #[arg(long, default_value_t = 400.0)]
    rate: f64,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// ArduPilot: stream the default telemetry set without being asked (PX4 always does).
    #[arg(long)]
    stream_default: bool,
    /// PX4: accept OFFBOARD without a setpoint stream and never fail-safe on its loss.
    #[arg(long)]
    lenient_offboard: bool,
    /// Skip the boot sequence: GPS fix, EKF origin and pre-arm at t = 0 (fast tests). By
    /// default the vehicle boots like its SITL (ArduPilot pre-arm ~24 s, PX4 ~35 s simulated).
    #[arg(long, conflicts_with = "boot_time")]
    instant_ready: bool,
    /// Simulated seconds from boot until pre-arm passes; the flavour's stages (attitude, GPS
    /// fix, EKF origin) scale with it. Default: the flavour's measured boot (24 s / 35 s).
    #[arg(long, value_name = "SECONDS")]
    boot_time: Option<f64>,
    /// The fleet's simulated UTC at boot (SYSTEM_TIME = this + simulated time, the same for
    /// every vehicle): `now` (default), RFC 3339 (2026-06-01T12:00:00Z) or Unix seconds.
    #[arg(long, value_name = "UTC", default_value = "now", value_parser = parse_utc_start)]
    utc_start: UtcStart,
    /// Set a parameter of every vehicle before boot (repeatable): NAME=VALUE, in the flavour's
    /// units (e.g. NAV_MC_ALT_RAD=0.3 for PX4, WPNAV_SPEED=500 for ArduPilot).
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = parse_param)]
    params: Vec<(String, f64)>,
    /// Probability that a frame is lost, every link, both directions.
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// Added latency on every link, milliseconds.
    #[arg(long, default_value = "0", value_parser = parse_delay_ms)]
    delay: Duration,
    /// Probability that a frame is duplicated.
    #[arg(long, default_value_t = 0.0)]
    dup: f64,
    /// Probability that a sent frame has a bit flipped.
    #[arg(long, default_value_t = 0.0)]
    corrupt: f64,
    /// Up to this much more latency on every link, milliseconds, uniform per frame (order kept).
    #[arg(long, default_value = "0", value_parser = parse_delay_ms)]
    jitter: Duration,
    /// Cut a link at START simulated seconds for SECONDS, then restore it (repeatable):
    /// LINK@START+SECONDS, LINK = the link number of the readiness lines or `all`.
    #[arg(long = "cut", value_name = "LINK@START+SECONDS")]
    cuts: Vec<CutSpec>,
    /// Reboot a vehicle's autopilot at this simulated time (repeatable): SYSID@SECONDS. It
    /// comes back disarmed on the ground at home, `time_boot_ms` from 0, boot sequence again.
    #[arg(long = "reboot", value_name = "SYSID@SECONDS")]
    reboots: Vec<RebootSpec>,
    /// Power a vehicle on only at this simulated time (repeatable): SYSID@SECONDS. Until then
    /// it is silent (no heartbeat); then it boots, `time_boot_ms` from 0.
    #[arg(long = "power-on", value_name = "SYSID@SECONDS")]
    power_ons: Vec<RebootSpec>,
    /// How far the altitude estimate wanders while a vehicle sits disarmed, metres (home
    /// follows in steps, arming sets it again). Default: 0.5 for PX4 (as SIH's), 0 for
    /// ArduPilot.
    #[arg(long, value_name = "METRES")]
    home_wander: Option<f64>,
    /// Steady wind N,E,D in m/s.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    wind: Option<[f64; 3]>,
    /// Gust standard deviation, m/s.
    #[arg(long, default_value_t = 0.0)]
    gust: f64,
    /// GPS horizontal noise standard deviation, m.
    #[arg(long, default_value_t = 0.0)]
    gps_noise: f64,
    /// Slow error of the velocity estimate, standard deviation m/s (horizontal; vertical
    /// 0.63 of it; correlation time 7 s): the reported velocity and the rate of the reported
    /// position disagree by it, and the controller flies on it. Default: 0.27 for PX4 with
    /// `--model sih` (EKF2 on SIH, measured), else 0.
    #[arg(long, value_name = "M/S")]
    velocity_bias: Option<f64>,
    /// MAVLink 2 signing as ArduPilot: FILE holds a passphrase (key = SHA-256 of it, as
    /// MAVProxy's `signing setup`; mode 600). Everything sent is signed; only signed frames are
    /// accepted (RADIO_STATUS/RADIO excepted). SETUP_SIGNING changes the key at run time.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
}

fn parse_floats<const N: usize>(s: &str, what: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != N {
        return Err(format!("expected {what}, got {s:?}"));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{p:?} is not a number (in {what})"))?;
    }
    Ok(out)
}

fn parse_home(s: &str) -> Result<[f64; 3], String> {
    let h = parse_floats::<3>(s, "LAT,LON,ALT")?;
    if !(-90.0..=90.0).contains(&h[0]) || !(-180.0..=180.0).contains(&h[1]) {
        return Err(format!("home {s:?} is not a valid latitude/longitude"));
    }
    Ok(h)
}

fn parse_param(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=VALUE, got {s:?}"))?;
    let value: f64 = value
        .trim()
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite())
        .ok_or_else(|| format!("{value:?} is not a number (in --param {s})"))?;
    Ok((name.trim().to_string(), value))
}

/// `--utc-start`: resolved to Unix µs when the simulator starts.
#[derive(Debug, Clone, Copy, PartialEq)]
enum UtcStart {
    Now,
    UnixUs(u64),
}

fn parse_utc_start(s: &str) -> Result<UtcStart, String> {
    let s = s.trim();
    if s.eq_ignore_ascii_case("now") {
        return Ok(UtcStart::Now);
    }
    if let Ok(secs) = s.parse::<f64>() {
        if (0.0..1e11).contains(&secs) {
            return Ok(UtcStart::UnixUs((secs * 1e6).round() as u64));
        }
        return Err(format!("{s:?} is not a Unix time in seconds"));
    }
    let t = humantime::parse_rfc3339_weak(s)
        .map_err(|e| format!("{s:?} is neither now, Unix seconds nor RFC 3339: {e}"))?;
    let us = t
        .duration_since(std::time::UNIX_EPOCH)
        .map_err(|_| format!("{s:?} is before 1970"))?
        .as_micros();
    u64::try_from(us)
        .map_err(|_| format!("{s:?} is too far in the future"))
        .map(UtcStart::UnixUs)
}

impl UtcStart {
    fn unix_us(self) -> u64 {
        match self {
            UtcStart::UnixUs(us) => us,
            UtcStart::Now => std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
                .unwrap_or(0),
        }
    }
}

fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    parse_floats::<3>(s, "N,E,D")
}

fn parse_link_vehicle(s: &str) -> Result<(u8, EndpointSpec), String> {
    let (id, spec) = s
        .split_once('=')
        .ok_or_else(|| format!("expected SYSID=SPEC, got {s:?}"))?;
    let id: u8 = id
        .trim()
        .parse()
        .map_err(|_| format!("bad system id {id:?}"))?;
    let spec: EndpointSpec = spec.parse().map_err(|e| format!("{e}"))?;
    Ok((id, spec))
}

fn port(base: u16, offset: u32) -> Result<u16> {
    u16::try_from(u32::from(base) + offset)
        .with_context(|| format!("port {base}+{offset} is beyond 65535 (lower --base-port)"))
}

fn loopback(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// The SITL-convention endpoints of vehicle `i`.
fn default_links(flavor: FlavorArg, base: Option<u16>, i: u32) -> Result<Vec<EndpointSpec>> {
    let spec = |kind| EndpointSpec {
        kind,
        faults: Default::default(),
        signing: None,
    };
    Ok(match flavor {
        FlavorArg::Ardupilot => {
            let b = base.unwrap_or(5760);
            vec![spec(EndpointKind::TcpIn {
                bind: loopback(port(b, 10 * i)?),
            })]
        }
        FlavorArg::Px4 => {
            let b = base.unwrap_or(14540);
            // Keep PX4's offsets: API 14540+i from 14580+i, GCS 14550 from 18570+i.
            // PX4: ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink (udp_offboard/gcs ports).
            vec![
                spec(EndpointKind::UdpOut {
                    target: loopback(port(b, i)?),
                    bind: Some(loopback(port(b, 40 + i)?)),
                }),
                spec(EndpointKind::UdpOut {
                    target: loopback(port(b, 10)?),
                    bind: Some(loopback(port(b, 4030 + i)?)),
                }),
            ]
        }
    })
}

/// Home of vehicle i: `spacing * i` metres east of `home`.
fn home_of(home: [f64; 3], spacing: f64, i: u32) -> [f64; 3] {
    let east = spacing * f64::from(i);
    let dlon = (east / (EARTH_RADIUS_M * home[0].to_radians().cos())).to_degrees();
    [home[0], home[1] + dlon, home[2]]
}

async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    match (
        signal(SignalKind::interrupt()),
        signal(SignalKind::terminate()),
    ) {
        (Ok(mut int), Ok(mut term)) => {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        }
        _ => {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

async fn run(cli: Cli) -> Result<()> {
    let vehicles = build_vehicles(&cli)?;
    if cli.lockstep && cli.control.is_none() {
        bail!("--lockstep needs --control tcpin:IP:PORT to receive `step` commands");
    }
    let faults = FaultConfig {
        loss: cli.loss,
        delay: cli.delay,
        jitter: cli.jitter,
        dup: cli.dup,
        corrupt: cli.corrupt,
    };
    faults.validate()?;
    for (sysid, _) in &cli.link_vehicle {
        if *sysid == 0 || *sysid > cli.vehicles {
            bail!("--link-vehicle {sysid}=...: there is no vehicle with system id {sysid}");
        }
    }
    let mut builder = FleetBuilder::new(vehicles, cli.seed)?;
    add_links(&mut builder, &cli, faults).await?;
    let mut out = String::new();
    for l in builder.links() {
        out.push_str(&builder.announce(l));
        out.push('\n');
    }
    let fleet = builder.build(FleetConfig {
        rate_hz: cli.rate,
        clock: clock_mode(&cli),
        record: cli.record.clone().map(|path| RecordConfig {
            path,
            rate_hz: cli.record_rate,
        }),
        duration_s: cli.duration,
        schedule: Schedule::new(&cli.cuts, &cli.reboots),
        power_on: cli.power_ons.clone(),
    })?;
    if let Some(c) = &cli.control {
        out.push_str(&serve_control(c, &fleet).await?);
    }
    out.push_str(&format!(
        "ready vehicles {} flavor {}\n",
        cli.vehicles,
        match cli.flavor {
            FlavorArg::Ardupilot => "ardupilot",
            FlavorArg::Px4 => "px4",
        }
    ));
    {
        use std::io::Write;
        let mut stdout = std::io::stdout().lock();
        stdout.write_all(out.as_bytes())?;
        stdout.flush()?;
    }
    let summary = fleet.run(shutdown_signal()).await?;
    info!(
        sim_s = summary.sim_time_us as f64 * 1e-6,
        wall_s = summary.wall.as_secs_f64(),
        ticks = summary.ticks,
        handled = summary.handled,
        unrouted = summary.unrouted,
        "simulator stopped"
    );
    Ok(())
}

/// The fleet's vehicles from the command line: flavour, model, homes, environment, boot
/// times, seeds and `--param` values.
fn build_vehicles(cli: &Cli) -> Result<Vec<SimVehicle>> {
    let flavor = match cli.flavor {
        FlavorArg::Ardupilot => Flavor::ArduPilot,
        FlavorArg::Px4 => Flavor::Px4,
    };
    let model = QuadModel::by_name(&cli.model)
        .with_context(|| format!("unknown model {:?} (default, paper, sih)", cli.model))?;
    let home = cli.home.unwrap_or(match cli.flavor {
        FlavorArg::Ardupilot => [-35.363261, 149.165230, 584.0],
        // PX4: SITL's default PX4_HOME_LAT/LON/ALT (Zurich).
        FlavorArg::Px4 => [47.397742, 8.545594, 488.0],
    });
    if !cli.spacing.is_finite() {
        bail!("--spacing must be a number");
    }
    let sih_px4 = flavor == Flavor::Px4 && cli.model == "sih";
    let vel_bias = cli
        .velocity_bias
        .unwrap_or(if sih_px4 { SIH_VELOCITY_BIAS } else { 0.0 });
    for (name, v) in [
        ("--gust", cli.gust),
        ("--gps-noise", cli.gps_noise),
        ("--velocity-bias", vel_bias),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            bail!("{name} must be a standard deviation >= 0, got {v}");
        }
    }
    if let Some(w) = cli.home_wander {
        if !(w.is_finite() && w >= 0.0) {
            bail!("--home-wander must be metres >= 0, got {w}");
        }
    }
    let w = cli.wind.unwrap_or([0.0; 3]);
    let env = Environment {
        wind: Vector3::new(w[0], w[1], w[2]),
        gust_std: cli.gust,
        gps_noise_std: cli.gps_noise,
        vel_bias_std: vel_bias,
    };
    let boot = if cli.instant_ready {
        BootTimes::INSTANT
    } else {
        match cli.boot_time {
            Some(t) if !(t.is_finite() && t >= 0.0) => {
                bail!("--boot-time must be seconds >= 0, got {t}")
            }
            Some(t) => BootTimes::scaled(flavor, t),
            None => BootTimes::realistic(flavor),
        }
    };
    // One simulated UTC clock for the whole fleet (SYSTEM_TIME), fixed at start.
    let utc_at_boot_us = cli.utc_start.unix_us();
    let mut vehicles: Vec<SimVehicle> = (0..u32::from(cli.vehicles))
        .map(|i| {
            let h = home_of(home, cli.spacing, i);
            let mut cfg = VehicleConfig::new((i + 1) as u8, flavor, model.clone());
            cfg.home_lat_deg = h[0];
            cfg.home_lon_deg = h[1];
            cfg.home_alt_m = h[2];
            cfg.seed = cli
                .seed
                .wrapping_add(u64::from(i).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            cfg.env = env.clone();
            cfg.stream_by_default = cli.stream_default;
            cfg.strict_px4_offboard = !cli.lenient_offboard;
            cfg.boot = boot;
            cfg.unix_time_at_boot_us = utc_at_boot_us;
            if let Some(w) = cli.home_wander {
                cfg.home_wander_m = w;
            }
            SimVehicle::new(cfg)
        })
        .collect();
    for (name, value) in &cli.params {
        for v in &mut vehicles {
            if !v.set_param(name, *value) {
                bail!("--param {name}={value}: the {flavor:?} flavour has no parameter {name}");
            }
        }
    }
    Ok(vehicles)
}

/// Every link: each vehicle's default and `--link-vehicle` links, then the shared `--link`s,
/// all with one signing store, as ArduPilot keeps one key for all its channels.
async fn add_links(
    builder: &mut FleetBuilder<SimVehicle>,
    cli: &Cli,
    faults: FaultConfig,
) -> Result<()> {
    let key = cli
        .signing_key
        .as_deref()
        .map(SigningKey::load)
        .transpose()?;
    let store = Arc::new(SimSigning::new(key));
    let signed = |spec: &EndpointSpec| EndpointSpec {
        signing: Some(store.clone()),
        ..spec.clone()
    };
    for i in 0..u32::from(cli.vehicles) {
        if !cli.no_default_links {
            for spec in default_links(cli.flavor, cli.base_port, i)? {
                builder
                    .add_link(&signed(&spec), faults, Scope::Vehicle(i as usize))
                    .await?;
            }
        }
        for (sysid, spec) in &cli.link_vehicle {
            if u32::from(*sysid) == i + 1 {
                builder
                    .add_link(&signed(spec), faults, Scope::Vehicle(i as usize))
                    .await?;
            }
        }
    }
    for spec in &cli.links {
        builder.add_link(&signed(spec), faults, Scope::All).await?;
    }
    if builder.links().is_empty() {
        bail!("no links: drop --no-default-links or add --link");
    }
    Ok(())
}

fn clock_mode(cli: &Cli) -> ClockMode {
    if cli.lockstep {
        ClockMode::Lockstep
    } else if cli.speedup == 0.0 {
        ClockMode::AsFastAsPossible
    } else {
        ClockMode::RealTime {
            speedup: cli.speedup,
        }
    }
}

/// Opens the `--control` port (tcpin only); returns the line announcing it.
async fn serve_control(spec: &str, fleet: &fleet::Fleet<SimVehicle>) -> Result<String> {
    let bind = match spec.parse::<EndpointSpec>() {
        Ok(EndpointSpec {
            kind: EndpointKind::TcpIn { bind },
            ..
        }) => bind,
        _ => bail!("--control must be tcpin:IP:PORT, got {spec:?}"),
    };
    let addr = fleet::control::serve(bind, fleet.control())
        .await
        .with_context(|| format!("cannot bind the control port {bind}"))?;
    Ok(format!("control tcp {addr}\n"))
}

fn main() -> ExitCode {
    use std::io::IsTerminal;
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    // RUST_LOG as `target=level` directives (`info`, `hyperpatrol_sim=debug`); else info.
    let filter = std::env::var("RUST_LOG")
        .ok()
        .and_then(|s| s.parse::<Targets>().ok())
        .unwrap_or_else(|| Targets::new().with_default(LevelFilter::INFO));
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .finish()
        .with(filter)
        .init();
    let cli = Cli::parse();
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn homes_are_spaced_east() {
        let h = home_of([-35.363261, 149.165230, 584.0], 5.0, 2);
        let dx =
            (h[1] - 149.165230).to_radians() * EARTH_RADIUS_M * (-35.363261f64).to_radians().cos();
        assert!((dx - 10.0).abs() < 1e-6, "{dx}");
        assert_eq!(h[0], -35.363261);
    }

    #[test]
    fn sitl_ports() {
        let ap = default_links(FlavorArg::Ardupilot, None, 1).unwrap();
        assert_eq!(
            ap[0].kind,
            EndpointKind::TcpIn {
                bind: loopback(5770)
            }
        );
        let px = default_links(FlavorArg::Px4, None, 2).unwrap();
        assert_eq!(
            px[0].kind,
            EndpointKind::UdpOut {
                target: loopback(14542),
                bind: Some(loopback(14582))
            }
        );
        assert_eq!(
            px[1].kind,
            EndpointKind::UdpOut {
                target: loopback(14550),
                bind: Some(loopback(18572))
            }
        );
        assert!(default_links(FlavorArg::Px4, Some(65000), 0).is_err());
    }

    #[test]
    fn cli_parses() {
        let cli = Cli::try_parse_from([
            "hyperpatrol-sim",
            "--home",
            "-35.1,149.2,500",
            "--wind",
            "-1,2,0",
            "--link",
            "tcpin:127.0.0.1:0",
            "--out",
            "udpout:127.0.0.1:14550",
            "--link-vehicle",
            "1=serial-pty",
            "--delay",
            "20",
        ])
        .unwrap();
        assert_eq!(cli.home, Some([-35.1, 149.2, 500.0]));
        assert_eq!(cli.links.len(), 2);
        assert_eq!(cli.link_vehicle[0].0, 1);
        assert_eq!(cli.delay, Duration::from_millis(20));
        assert!(Cli::try_parse_from(["hyperpatrol-sim", "--home", "1,2"]).is_err());
        assert!(Cli::try_parse_from(["hyperpatrol-sim", "--vehicles", "0"]).is_err());
        assert!(Cli::try_parse_from(["hyperpatrol-sim", "--link", "bogus"]).is_err());
        assert_eq!(cli.utc_start, UtcStart::Now);
        assert!(!cli.instant_ready);
    }

    #[test]
    fn utc_start_and_boot_flags_parse() {
        assert_eq!(
            parse_utc_start("2026-06-01T00:00:00Z"),
            Ok(UtcStart::UnixUs(1_780_272_000_000_000))
        );
        assert_eq!(
            parse_utc_start("1780272000.5"),
            Ok(UtcStart::UnixUs(1_780_272_000_500_000))
        );
        assert!(parse_utc_start("yesterday").is_err());
        assert!(parse_utc_start("-5").is_err());
        assert!(UtcStart::Now.unix_us() > 1_700_000_000_000_000);
        let cli = Cli::try_parse_from(["hyperpatrol-sim", "--instant-ready"]).unwrap();
        assert!(cli.instant_ready);
        assert!(
            Cli::try_parse_from(["hyperpatrol-sim", "--instant-ready", "--boot-time", "5"])
                .is_err()
        );
    }
}
