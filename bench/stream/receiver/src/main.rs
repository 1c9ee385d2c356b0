//! A fleet of fake ArduPilot vehicles on one UDP socket, for `bench/stream/run.sh`.
//!
//! Vehicles 1..=N answer like ArduCopter just enough for hyperpatrol's vehicle machines to
//! reach Patrol: a HEARTBEAT per second each (armed, GUIDED unless told otherwise),
//! LOCAL_POSITION_NED at a low rate (the position is the last setpoint received, so transits
//! "arrive" at once), GLOBAL_POSITION_INT and HOME_POSITION at 1 Hz, COMMAND_ACK ACCEPTED to
//! every COMMAND_LONG, and DO_SET_MODE / ARM obeyed (with an immediate heartbeat showing it).
//! `--passive` turns all of that off, for a sender that needs no telemetry (pymavlink loop).
//!
//! Every SET_POSITION_TARGET_LOCAL_NED is stamped by the kernel when it reaches the socket
//! (SO_TIMESTAMPNS), so intervals measure the sender and not this process's scheduling; the
//! socket buffer is made large so no burst is dropped. One thread receives and does nothing
//! else; telemetry goes out from a second thread. Once every
//! vehicle has had a setpoint, the receiver waits `--warmup` seconds, then measures for
//! `--window` seconds: setpoints per vehicle, inter-arrival intervals, and the CPU time
//! (utime + stime from /proc) of the sender whose pid is in `--pid-file`. It prints one JSON
//! object on stdout and exits. Everything is bounded by `--timeout`.

use std::fs;
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;
use mavlink::dialects::common::{self as mav, MavMessage};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkReader};

mod kstamp;
use serde::Serialize;

/// ArduCopter's GUIDED mode number.
const GUIDED: u32 = 4;
/// Longest a blocking receive waits, so the window and timeout checks always run.
const RECV_POLL: Duration = Duration::from_millis(20);
/// Receive buffer: several seconds of 250 vehicles at 100 Hz.
const RCVBUF: usize = 32 << 20;

#[derive(Parser, Debug)]
#[command(about = "Fake ArduPilot fleet on one UDP socket; times every setpoint")]
struct Args {
    /// Address to bind (127.0.0.1 only; port 0 = the OS picks). The port is printed first.
    #[arg(long, default_value = "127.0.0.1:0")]
    bind: SocketAddr,
    /// Number of vehicles (system ids 1..=N).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..))]
    vehicles: u8,
    /// Nominal setpoint rate (Hz): jitter is |interval − 1/rate|.
    #[arg(long, default_value_t = 50.0)]
    rate_hz: f64,
    /// Send no telemetry and answer nothing (just time setpoints).
    #[arg(long)]
    passive: bool,
    /// LOCAL_POSITION_NED rate per vehicle (Hz).
    #[arg(long, default_value_t = 4.0)]
    position_hz: f64,
    /// Altitude (m above home) the vehicles report before their first setpoint.
    #[arg(long, default_value_t = 15.0)]
    start_alt: f64,
    /// Initial custom_mode (ArduCopter numbering; 4 = GUIDED, 5 = LOITER).
    #[arg(long, default_value_t = GUIDED)]
    initial_mode: u32,
    /// The vehicles' homes, a JSON object {sysid: [east, north, up]} in metres from one
    /// point (gen_mission.py's --homes-out): each reports its own HOME_POSITION and its
    /// GLOBAL_POSITION_INT from it, so the fleet is spread as the mission flies it. Without
    /// it every vehicle's home is one point.
    #[arg(long)]
    homes: Option<std::path::PathBuf>,
    /// Seconds after every vehicle has had its first setpoint before measuring.
    #[arg(long, default_value_t = 8.0)]
    warmup: f64,
    /// Length of the measurement window (s).
    #[arg(long, default_value_t = 20.0)]
    window: f64,
    /// Give up (exit 2) if the window has not ended this long after start (s).
    #[arg(long, default_value_t = 120.0)]
    timeout: f64,
    /// File holding the pid of the process whose CPU time is measured (read at window start).
    #[arg(long)]
    pid_file: Option<PathBuf>,
    /// Kernel clock ticks per second (`getconf CLK_TCK`).
    #[arg(long, default_value_t = 100)]
    clk_tck: u64,
    /// Label copied into the JSON result.
    #[arg(long, default_value = "")]
    label: String,
}

/// What the receive thread tells the telemetry thread.
enum Event {
    /// A datagram arrived from this address (where telemetry goes).
    Peer(SocketAddr),
    /// A setpoint for vehicle `sysid` (index sysid − 1), NED metres.
    Setpoint { sysid: u8, ned: [f32; 3] },
    /// A COMMAND_LONG for vehicle `sysid`.
    Command {
        sysid: u8,
        cmd: mav::COMMAND_LONG_DATA,
    },
}

#[derive(Debug, Clone, Copy)]
struct Vehicle {
    sysid: u8,
    mode: u32,
    armed: bool,
    ned: [f32; 3],
    /// Home (east, north) from HOME_*, metres.
    home: [f64; 2],
    seq: u8,
    next_hb: Duration,
    next_pos: Duration,
}

fn main() {
    match run() {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("stream-receiver: {e:#}");
            std::process::exit(1);
        }
    }
}

fn run() -> Result<i32> {
    let args = Args::parse();
    if !args.bind.ip().is_loopback() {
        bail!("--bind must be a loopback address, got {}", args.bind);
    }
    for (name, v) in [
        ("--rate-hz", args.rate_hz),
        ("--position-hz", args.position_hz),
        ("--window", args.window),
        ("--timeout", args.timeout),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} must be > 0, got {v}");
        }
    }
    if !(args.warmup.is_finite() && args.warmup >= 0.0) {
        bail!("--warmup must be >= 0, got {}", args.warmup);
    }
    let sock = UdpSocket::bind(args.bind).with_context(|| format!("bind {}", args.bind))?;
    let local = sock.local_addr()?;
    println!("listening {local}");
    std::io::stdout().flush()?;

    let start = Instant::now();
    let (tx, rx) = mpsc::channel::<Event>();
    let telemetry = if args.passive {
        None
    } else {
        let sock = sock.try_clone()?;
        let cfg = TelemetryCfg {
            vehicles: args.vehicles,
            position_hz: args.position_hz,
            start_alt: args.start_alt as f32,
            initial_mode: args.initial_mode,
            timeout: Duration::from_secs_f64(args.timeout),
            homes: read_homes(args.homes.as_deref())?,
        };
        Some(thread::spawn(move || {
            telemetry_loop(&sock, &cfg, start, &rx)
        }))
    };
    let result = receive_loop(&sock, &args, start, &tx, local.port());
    drop(tx);
    if let Some(t) = telemetry {
        // The telemetry thread ends when the channel closes (it polls at least every 50 ms).
        let _ = t.join();
    }
    match result? {
        Some(report) => {
            println!("{}", serde_json::to_string(&report)?);
            Ok(0)
        }
        None => {
            eprintln!("stream-receiver: timed out before the window ended");
            Ok(2)
        }
    }
}

// ----------------------------------------------------------------------------------------------
// Receiving and measuring
// ----------------------------------------------------------------------------------------------

#[derive(Debug, Default, Clone, Copy, Serialize)]
struct Stats {
    p50: f64,
    p99: f64,
    max: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    label: String,
    vehicles: u8,
    rate_hz: f64,
    window_s: f64,
    /// Vehicles that had at least one setpoint in the window.
    vehicles_streaming: usize,
    setpoints: u64,
    setpoints_per_s: f64,
    /// Slowest and fastest vehicle (setpoints per second in the window).
    vehicle_rate_min_hz: f64,
    vehicle_rate_max_hz: f64,
    interval_mean_ms: f64,
    interval_ms: Stats,
    jitter_ms: Stats,
    /// CPU seconds of the measured sender in the window (utime + stime).
    sender_cpu_s: f64,
    sender_cpu_share: f64,
    cpu_us_per_setpoint: f64,
    /// CPU share of this receiver over the window (it must not be the bottleneck).
    receiver_cpu_share: f64,
    /// Datagrams the kernel dropped on our socket over the whole run (/proc/net/udp).
    receiver_socket_drops: Option<u64>,
    /// Frames that were not MAVLink we could parse.
    parse_errors: u64,
    /// Whether every setpoint had a kernel stamp (else some were stamped on reading).
    kernel_timestamps: bool,
    /// 1-minute load average at the end (the machine is shared).
    loadavg: Option<f64>,
    /// Share of the machine's CPU time that was idle over the window (/proc/stat, all
    /// cores): how much room the other tenants left the senders.
    machine_idle_share: Option<f64>,
}

/// Wall clock (CLOCK_REALTIME, ns): the clock of the kernel's receive stamps.
fn realtime_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// The measurement window, on the realtime clock of the stamps.
#[derive(Debug, Clone, Copy)]
struct Window {
    /// When to open it (our monotonic clock).
    open_at: Duration,
    /// Opened: realtime ns, sender and own CPU ticks, machine (idle, total) ticks then.
    opened: Option<(i64, Option<u64>, Option<u64>, Option<(u64, u64)>)>,
}

/// Everything seen so far.
struct Recorder<'a> {
    args: &'a Args,
    tx: &'a mpsc::Sender<Event>,
    start: Instant,
    /// Arrival stamps (realtime ns) per vehicle, from its first setpoint on.
    arrivals: Vec<Vec<i64>>,
    waiting_for_first: usize,
    window: Option<Window>,
    peer: Option<SocketAddr>,
    parse_errors: u64,
    user_stamps: u64,
}

impl Recorder<'_> {
    fn datagram(&mut self, bytes: &[u8], from: SocketAddr, kernel_ns: Option<i64>) {
        let stamp = kernel_ns.unwrap_or_else(|| {
            self.user_stamps += 1;
            realtime_ns()
        });
        if self.peer != Some(from) {
            self.peer = Some(from);
            let _ = self.tx.send(Event::Peer(from));
        }
        let n = self.arrivals.len();
        let mut reader = MavlinkReader::new(bytes);
        // A datagram holds whole frames; 32 is far more than any sender packs into one.
        for _ in 0..32 {
            let msg = match reader.read_any_message::<MavMessage>() {
                Ok((_, msg)) => msg,
                Err(mavlink::error::MessageReadError::Io(_)) => break,
                Err(_) => {
                    self.parse_errors += 1;
                    continue;
                }
            };
            match msg {
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                    let id = usize::from(sp.target_system);
                    if id == 0 || id > n {
                        continue;
                    }
                    if self.arrivals[id - 1].is_empty() {
                        self.first_setpoint();
                    }
                    self.arrivals[id - 1].push(stamp);
                    if !self.args.passive {
                        let _ = self.tx.send(Event::Setpoint {
                            sysid: sp.target_system,
                            ned: [sp.x, sp.y, sp.z],
                        });
                    }
                }
                MavMessage::COMMAND_LONG(cmd) if !self.args.passive => {
                    let id = usize::from(cmd.target_system);
                    if (1..=n).contains(&id) && matches!(cmd.target_component, 0 | 1) {
                        let _ = self.tx.send(Event::Command {
                            sysid: cmd.target_system,
                            cmd,
                        });
                    }
                }
                _ => {}
            }
        }
    }

    fn first_setpoint(&mut self) {
        self.waiting_for_first -= 1;
        if self.waiting_for_first > 0 {
            return;
        }
        let t = self.start.elapsed();
        let open_at = t + Duration::from_secs_f64(self.args.warmup);
        eprintln!(
            "stream-receiver: all {} vehicles streaming at {:.2} s; window {:.2}..{:.2} s",
            self.arrivals.len(),
            t.as_secs_f64(),
            open_at.as_secs_f64(),
            open_at.as_secs_f64() + self.args.window
        );
        self.window = Some(Window {
            open_at,
            opened: None,
        });
    }
}

fn receive_loop(
    sock: &UdpSocket,
    args: &Args,
    start: Instant,
    tx: &mpsc::Sender<Event>,
    port: u16,
) -> Result<Option<Report>> {
    kstamp::enable(sock, RCVBUF).context("SO_TIMESTAMPNS / SO_RCVBUF")?;
    sock.set_read_timeout(Some(RECV_POLL))?;
    let n = usize::from(args.vehicles);
    let expected = (args.rate_hz * (args.warmup + args.window + 5.0)).ceil() as usize;
    let mut rec = Recorder {
        args,
        tx,
        start,
        arrivals: (0..n).map(|_| Vec::with_capacity(expected)).collect(),
        waiting_for_first: n,
        window: None,
        peer: None,
        parse_errors: 0,
        user_stamps: 0,
    };
    let mut buf = [0u8; 2048];
    let timeout = Duration::from_secs_f64(args.timeout);
    let length = Duration::from_secs_f64(args.window);
    loop {
        let now = start.elapsed();
        if now > timeout {
            return Ok(None);
        }
        match rec.window {
            Some(Window {
                open_at,
                opened: None,
            }) if now >= open_at => {
                let cpu = sender_pid(args).and_then(cpu_ticks);
                if cpu.is_none() {
                    eprintln!("stream-receiver: no sender pid/CPU at window start");
                }
                rec.window = Some(Window {
                    open_at: now,
                    opened: Some((realtime_ns(), cpu, cpu_ticks_self(), machine_ticks())),
                });
            }
            Some(Window {
                open_at,
                opened: Some((w0, cpu0, self0, machine0)),
            }) if now >= open_at + length => {
                let cpu1 = sender_pid(args).and_then(cpu_ticks);
                let self1 = cpu_ticks_self();
                let machine1 = machine_ticks();
                let w1 = realtime_ns();
                // What is still queued was sent before w1: take it in.
                sock.set_nonblocking(true)?;
                while let Ok(Some((len, from, k))) = kstamp::recv(sock, &mut buf) {
                    rec.datagram(&buf[..len], from, k);
                }
                let cpu = |a: Option<u64>, b: Option<u64>| match (a, b) {
                    (Some(a), Some(b)) => b.saturating_sub(a) as f64 / args.clk_tck.max(1) as f64,
                    _ => f64::NAN,
                };
                let idle = match (machine0, machine1) {
                    (Some((i0, t0)), Some((i1, t1))) if t1 > t0 => {
                        Some(i1.saturating_sub(i0) as f64 / (t1 - t0) as f64)
                    }
                    _ => None,
                };
                let mut report =
                    summarize(&rec, (w0, w1), cpu(cpu0, cpu1), cpu(self0, self1), port);
                report.machine_idle_share = idle;
                return Ok(Some(report));
            }
            _ => {}
        }
        match kstamp::recv(sock, &mut buf) {
            Ok(Some((len, from, k))) => rec.datagram(&buf[..len], from, k),
            Ok(None) => {} // timeout or interrupted
            Err(e) => return Err(e).context("recvmsg"),
        }
    }
}

fn summarize(
    rec: &Recorder<'_>,
    (w0, w1): (i64, i64),
    sender_cpu_s: f64,
    self_cpu_s: f64,
    port: u16,
) -> Report {
    let args = rec.args;
    let nominal = 1.0 / args.rate_hz;
    let span = (w1 - w0) as f64 * 1e-9;
    let mut intervals = Vec::new();
    let mut count = 0u64;
    let mut streaming = 0usize;
    let mut rate_min = f64::INFINITY;
    let mut rate_max = 0.0f64;
    for times in &rec.arrivals {
        let mut k = 0u64;
        for (i, &t) in times.iter().enumerate() {
            if t < w0 || t >= w1 {
                continue;
            }
            k += 1;
            // An interval belongs to the window when it ends inside it.
            if i > 0 {
                intervals.push((t - times[i - 1]) as f64 * 1e-9);
            }
        }
        count += k;
        if k > 0 {
            streaming += 1;
        }
        let r = k as f64 / span;
        rate_min = rate_min.min(r);
        rate_max = rate_max.max(r);
    }
    let mean = if intervals.is_empty() {
        f64::NAN
    } else {
        intervals.iter().sum::<f64>() / intervals.len() as f64
    };
    let mut jitter: Vec<f64> = intervals.iter().map(|d| (d - nominal).abs()).collect();
    let ms = |s: Stats| Stats {
        p50: s.p50 * 1e3,
        p99: s.p99 * 1e3,
        max: s.max * 1e3,
    };
    Report {
        label: args.label.clone(),
        vehicles: args.vehicles,
        rate_hz: args.rate_hz,
        window_s: span,
        vehicles_streaming: streaming,
        setpoints: count,
        setpoints_per_s: count as f64 / span,
        vehicle_rate_min_hz: if rate_min.is_finite() { rate_min } else { 0.0 },
        vehicle_rate_max_hz: rate_max,
        interval_mean_ms: mean * 1e3,
        interval_ms: ms(stats(&mut intervals)),
        jitter_ms: ms(stats(&mut jitter)),
        sender_cpu_s,
        sender_cpu_share: sender_cpu_s / span,
        cpu_us_per_setpoint: if count > 0 {
            sender_cpu_s / count as f64 * 1e6
        } else {
            f64::NAN
        },
        receiver_cpu_share: self_cpu_s / span,
        receiver_socket_drops: socket_drops(port),
        parse_errors: rec.parse_errors,
        kernel_timestamps: rec.user_stamps == 0,
        loadavg: fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|l| l.split_whitespace().next()?.parse().ok()),
        machine_idle_share: None,
    }
}

/// (idle + iowait, total) jiffies of all cores, from the first line of /proc/stat.
fn machine_ticks() -> Option<(u64, u64)> {
    let stat = fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().next()?.strip_prefix("cpu ")?;
    // user nice system idle iowait irq softirq steal (guest time is already in user).
    let f: Vec<u64> = line
        .split_whitespace()
        .take(8)
        .map(str::parse)
        .collect::<Result<_, _>>()
        .ok()?;
    let idle = f.get(3)? + f.get(4).copied().unwrap_or(0);
    Some((idle, f.iter().sum()))
}

/// Nearest-rank percentiles (sorts in place).
fn stats(v: &mut [f64]) -> Stats {
    if v.is_empty() {
        return Stats {
            p50: f64::NAN,
            p99: f64::NAN,
            max: f64::NAN,
        };
    }
    v.sort_by(f64::total_cmp);
    let rank = |p: f64| {
        let k = (p * v.len() as f64).ceil() as usize;
        v[k.clamp(1, v.len()) - 1]
    };
    Stats {
        p50: rank(0.50),
        p99: rank(0.99),
        max: v[v.len() - 1],
    }
}

fn sender_pid(args: &Args) -> Option<u32> {
    let path = args.pid_file.as_deref()?;
    fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// utime + stime (clock ticks) of a process, from /proc/PID/stat.
fn cpu_ticks(pid: u32) -> Option<u64> {
    parse_stat_cpu(&fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)
}

fn cpu_ticks_self() -> Option<u64> {
    parse_stat_cpu(&fs::read_to_string("/proc/self/stat").ok()?)
}

/// Fields 14 and 15 of /proc/PID/stat; the command name (field 2) may hold spaces, so count
/// from the last ')'.
fn parse_stat_cpu(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // rest starts at field 3 (state): utime is field 14 -> index 11, stime index 12.
    let utime: u64 = f.get(11)?.parse().ok()?;
    let stime: u64 = f.get(12)?.parse().ok()?;
    Some(utime + stime)
}

/// The `drops` column of our socket's line in /proc/net/udp.
fn socket_drops(port: u16) -> Option<u64> {
    socket_drops_in(Path::new("/proc/net/udp"), port)
}

fn socket_drops_in(path: &Path, port: u16) -> Option<u64> {
    let text = fs::read_to_string(path).ok()?;
    let want = format!("0100007F:{port:04X}");
    text.lines()
        .skip(1)
        .find(|l| l.split_whitespace().nth(1) == Some(want.as_str()))
        .and_then(|l| l.split_whitespace().last()?.parse().ok())
}

// ----------------------------------------------------------------------------------------------
// Telemetry
// ----------------------------------------------------------------------------------------------

struct TelemetryCfg {
    vehicles: u8,
    position_hz: f64,
    start_alt: f32,
    initial_mode: u32,
    timeout: Duration,
    /// (east, north) of each vehicle's home from HOME_*, metres; by sysid.
    homes: std::collections::HashMap<u8, [f64; 2]>,
}

fn read_homes(path: Option<&std::path::Path>) -> Result<std::collections::HashMap<u8, [f64; 2]>> {
    let Some(path) = path else {
        return Ok(Default::default());
    };
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let raw: std::collections::HashMap<String, [f64; 3]> =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    raw.into_iter()
        .map(|(k, v)| Ok((k.parse::<u8>().with_context(|| format!("sysid `{k}`"))?, [v[0], v[1]])))
        .collect()
}

/// The point the vehicles' homes are given from (`--homes`); without it, every home.
const HOME_LAT_E7: i32 = -353_632_610;
const HOME_LON_E7: i32 = 1_491_652_300;
const HOME_ALT_MM: i32 = 584_000;

fn telemetry_loop(
    sock: &UdpSocket,
    cfg: &TelemetryCfg,
    start: Instant,
    rx: &mpsc::Receiver<Event>,
) {
    let n = u32::from(cfg.vehicles);
    let pos_period = Duration::from_secs_f64(1.0 / cfg.position_hz);
    // Spread every vehicle's messages over the period so they never come in bursts.
    let mut fleet: Vec<Vehicle> = (1..=cfg.vehicles)
        .map(|sysid| {
            let k = u32::from(sysid - 1);
            Vehicle {
                sysid,
                mode: cfg.initial_mode,
                armed: true,
                ned: [0.0, 0.0, -cfg.start_alt],
                home: cfg.homes.get(&sysid).copied().unwrap_or_default(),
                seq: 0,
                next_hb: Duration::from_secs(1) * k / n,
                next_pos: pos_period * k / n,
            }
        })
        .collect();
    let mut peer: Option<SocketAddr> = None;
    loop {
        let now = start.elapsed();
        if now > cfg.timeout {
            return;
        }
        let next_due = fleet
            .iter()
            .map(|v| v.next_hb.min(v.next_pos))
            .min()
            .unwrap_or(now + Duration::from_millis(50));
        let wait = next_due.saturating_sub(now).min(Duration::from_millis(50));
        match rx.recv_timeout(wait) {
            Ok(ev) => {
                handle_event(sock, &mut fleet, &mut peer, ev);
                // Drain what else is queued before sending telemetry.
                while let Ok(ev) = rx.try_recv() {
                    handle_event(sock, &mut fleet, &mut peer, ev);
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        }
        let Some(to) = peer else { continue };
        let now = start.elapsed();
        for v in &mut fleet {
            if now >= v.next_hb {
                v.next_hb += Duration::from_secs(1);
                send(sock, to, v, &heartbeat(v));
                send(sock, to, v, &global_position(v, now));
                send(sock, to, v, &home_position(v));
            }
            if now >= v.next_pos {
                v.next_pos += pos_period;
                send(sock, to, v, &local_position(v, now));
            }
        }
    }
}

fn handle_event(sock: &UdpSocket, fleet: &mut [Vehicle], peer: &mut Option<SocketAddr>, ev: Event) {
    match ev {
        Event::Peer(a) => *peer = Some(a),
        Event::Setpoint { sysid, ned } => {
            if let Some(v) = fleet.get_mut(usize::from(sysid) - 1) {
                if v.mode == GUIDED && ned.iter().all(|c| c.is_finite()) {
                    v.ned = ned;
                }
            }
        }
        Event::Command { sysid, cmd } => {
            let Some(v) = fleet.get_mut(usize::from(sysid) - 1) else {
                return;
            };
            let Some(to) = *peer else { return };
            let ack = MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
                command: cmd.command,
                result: mav::MavResult::MAV_RESULT_ACCEPTED,
            });
            send(sock, to, v, &ack);
            match cmd.command {
                mav::MavCmd::MAV_CMD_DO_SET_MODE => {
                    v.mode = cmd.param2 as u32;
                    send(sock, to, v, &heartbeat(v));
                }
                mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                    v.armed = cmd.param1 == 1.0;
                    send(sock, to, v, &heartbeat(v));
                }
                mav::MavCmd::MAV_CMD_REQUEST_MESSAGE if cmd.param1 == 242.0 => {
                    send(sock, to, v, &home_position(v));
                }
                _ => {}
            }
        }
    }
}

fn send(sock: &UdpSocket, to: SocketAddr, v: &mut Vehicle, msg: &MavMessage) {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: u32::from(v.sysid),
            component_id: 1,
            sequence: v.seq,
        },
        msg,
    );
    v.seq = v.seq.wrapping_add(1);
    // Loopback: a failed send (the peer went away) is not worth stopping for.
    let _ = sock.send_to(raw.raw_bytes(), to);
}

fn boot_ms(now: Duration) -> u32 {
    // A vehicle that booted 10 s before the receiver started.
    (now.as_millis() as u64 + 10_000).min(u64::from(u32::MAX)) as u32
}

fn heartbeat(v: &Vehicle) -> MavMessage {
    let mut base = mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | mav::MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
    if v.armed {
        base |= mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    if v.mode == GUIDED {
        base |= mav::MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: v.mode,
        mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: base,
        system_status: mav::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn local_position(v: &Vehicle, now: Duration) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
        time_boot_ms: boot_ms(now),
        x: v.ned[0],
        y: v.ned[1],
        z: v.ned[2],
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
    })
}

/// Degrees of latitude per metre north (1e-7 degrees are about 1.1 cm: good enough for a
/// fake), and of longitude per metre east at the home's latitude (cos 35.36° = 0.8).
const DEG_E7_PER_M_NORTH: f64 = 1.0 / 0.011_132;
const DEG_E7_PER_M_EAST: f64 = 1.0 / (0.011_132 * 0.8);

/// A point `north`, `east` metres from HOME_*, in 1e-7 degrees.
fn lat_lon(north: f64, east: f64) -> (i32, i32) {
    (
        HOME_LAT_E7 + (north * DEG_E7_PER_M_NORTH) as i32,
        HOME_LON_E7 + (east * DEG_E7_PER_M_EAST) as i32,
    )
}

fn global_position(v: &Vehicle, now: Duration) -> MavMessage {
    let (lat, lon) = lat_lon(
        v.home[1] + f64::from(v.ned[0]),
        v.home[0] + f64::from(v.ned[1]),
    );
    MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms(now),
        lat,
        lon,
        alt: HOME_ALT_MM - (v.ned[2] * 1000.0) as i32,
        relative_alt: -(v.ned[2] * 1000.0) as i32,
        vx: 0,
        vy: 0,
        vz: 0,
        hdg: u16::MAX,
    })
}

fn home_position(v: &Vehicle) -> MavMessage {
    let (latitude, longitude) = lat_lon(v.home[1], v.home[0]);
    MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
        latitude,
        longitude,
        altitude: HOME_ALT_MM,
        q: [1.0, 0.0, 0.0, 0.0],
        ..mav::HOME_POSITION_DATA::DEFAULT
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_cpu_counts_from_the_last_paren() {
        let line = "1234 (tokio (rt) x) S 1 2 3 4 5 6 7 8 9 10 250 50 0 0 20 0";
        assert_eq!(parse_stat_cpu(line), Some(300));
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let mut v: Vec<f64> = (1..=100).map(f64::from).collect();
        let s = stats(&mut v);
        assert_eq!((s.p50, s.p99, s.max), (50.0, 99.0, 100.0));
    }
}
