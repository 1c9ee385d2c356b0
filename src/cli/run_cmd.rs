//! `hyperpatrol run`: its arguments, and their translation into [`run::RunOptions`].

use std::path::PathBuf;
use std::time::Duration;

use crate::error::InvalidInput;
use crate::run::{self, Finish, RunOptions, StopReason};
use crate::vehicle::State;

/// `hyperpatrol run --help`.
pub const RUN_LONG_ABOUT: &str = "\
Run the daemon: fly MISSION through MAVLink links.

Opens every vehicle `link` of the mission plus each --link (vehicles are found by system id on
whichever link their heartbeat arrives) and each --gcs endpoint; traffic is forwarded between all
of them by the MAVLink routing rules, so a GCS script sees the vehicles and the daemon (system
199, component 191). Endpoints: udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT,
tcpout:HOST:PORT, serial:PATH:BAUD; port 0 lets the OS choose. Once open, one line per endpoint
and then `ready` are printed on stdout:
  link 0 udpin 127.0.0.1:41234
  gcs 1 udpin 127.0.0.1:41235
  ready

Without --autostart the patrol starts on MAV_CMD_MISSION_START (param1 = vehicle, 0 = all).
One companion per vehicle: --vehicle ID flies only that vehicle (system ID, component 191);
HP_START_TOW (GPS time of week) gives every companion's plan clock one common zero.
SIGINT/SIGTERM: each flying vehicle is asked to hold, logs are flushed, exit 0. An invalid
mission is refused before any link opens, with `check`'s messages (exit 2). See docs/daemon.md.";

/// `hyperpatrol run` arguments (the help text is [`RUN_LONG_ABOUT`]).
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Extra vehicle endpoint shared by all vehicles (repeatable).
    #[arg(long = "link", value_name = "SPEC")]
    pub links: Vec<String>,
    /// Ground-station endpoint (repeatable), e.g. udpin:0.0.0.0:14550.
    #[arg(long = "gcs", value_name = "SPEC")]
    pub gcs: Vec<String>,
    /// Write mission.toml, vehicle-<sysid>.csv and traffic.tlog here (see `report`).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Fly only this vehicle of the mission (repeatable): one companion per vehicle. Only
    /// its `link` is opened; the other vehicles are still planned and known as neighbours.
    /// With a single --vehicle the daemon's system id defaults to that vehicle's.
    #[arg(long = "vehicle", value_name = "ID",
          value_parser = clap::value_parser!(u8).range(1..=255))]
    pub vehicles: Vec<u8>,
    /// The daemon's own MAVLink system id (default 199, or the vehicle's with a single
    /// --vehicle; the component is always 191).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=255))]
    pub sysid: Option<u8>,
    /// Turn the in-flight separation guard off: encounters are still announced, nothing
    /// slows down (for tests and for comparing; never in normal flight).
    #[arg(long)]
    pub no_separation_guard: bool,
    /// Start with the adaptive feed-forward off (HP_FF = 0; a PARAM_SET turns it on): the
    /// setpoints are the plan's alone, as for comparing with and without it.
    #[arg(long)]
    pub no_feedforward: bool,
    /// Start the patrol as soon as the vehicles are ready (no MISSION_START needed).
    #[arg(long)]
    pub autostart: bool,
    /// Exit once no vehicle has anything left to do: 0 when all confirmed their end action, 1
    /// if one failed or was taken over (pilot or failsafe mode change) and not started again.
    #[arg(long)]
    pub exit_when_done: bool,
    /// Stop after this many seconds (wall clock).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// MAVLink 2 signing: FILE holds a passphrase (key = SHA-256 of it, as MAVProxy's
    /// `signing setup`); mode 600. Every link then signs and accepts only frames signed with
    /// it; endpoint options `,unsigned` and `,key=FILE` change that per link.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<std::path::PathBuf>,
    /// The plan key (a file only its owner may read; overrides `map.key_file`): every
    /// companion given the same key flies the same keyed plans (docs/mission.md).
    #[arg(long, value_name = "FILE")]
    pub plan_key: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub web: crate::web::WebArgs,
}

/// The `run` subcommand.
pub fn run(a: &RunArgs) -> anyhow::Result<()> {
    let mission = run::load(&a.mission, a.plan_key.as_deref())?;
    let duration = match a.duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(Duration::from_secs_f64(d)),
        Some(d) => return Err(InvalidInput(format!("--duration must be > 0 s, got {d}")).into()),
        None => None,
    };
    let opts = RunOptions {
        links: a.links.clone(),
        gcs: a.gcs.clone(),
        log_dir: a.log_dir.clone(),
        sysid: a.sysid,
        vehicles: a.vehicles.clone(),
        no_separation_guard: a.no_separation_guard,
        no_feedforward: a.no_feedforward,
        autostart: a.autostart,
        exit_when_done: a.exit_when_done,
        duration,
        announce: true,
        signing_key: a.signing_key.clone(),
        web: a.web.options()?,
        ..RunOptions::default()
    };
    let outcome = run::runtime()?
        .block_on(run::run(&mission, opts))
        .map_err(run::cli_error)?;
    if let StopReason::Finished(Finish::Failed | Finish::Abandoned) = outcome.reason {
        let not_done: Vec<String> = outcome
            .status
            .vehicles
            .iter()
            .filter(|v| v.state != State::Done)
            .map(|v| format!("{} ({})", v.sysid, v.state))
            .collect();
        anyhow::bail!(
            "vehicle(s) did not finish their patrol: {}",
            not_done.join(", ")
        );
    }
    Ok(())
}
