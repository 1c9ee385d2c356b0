//! Simulator fleet benchmark: 50 PX4-flavour vehicles in real time with their default
//! telemetry streams on, each pushing over its own UDP link to a consumer in this process.
//! Reports the simulator's CPU use (user + system, from /proc/PID/stat) over a measured
//! window, the telemetry rate actually received, and whether simulated time kept up.
//!
//! `cargo bench -p hyperpatrol-sim --bench fleet` (env: FLEET_VEHICLES, FLEET_SECONDS).

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpStream, UdpSocket};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use hyperpatrol_sim::mavio::{Decoder, LinkCounters};

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// utime + stime of a process, seconds.
fn cpu_seconds(pid: u32, clk_tck: f64) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("/proc stat");
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')').expect("comm") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().expect("utime") + f[12].parse::<f64>().expect("stime");
    ticks / clk_tck
}

fn sim_time_s(control: &str) -> f64 {
    let mut s = TcpStream::connect(control).expect("control");
    s.write_all(b"time\n").expect("write");
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).expect("read");
    line.trim()
        .strip_prefix("ok t_us=")
        .and_then(|v| v.parse::<f64>().ok())
        .expect("t_us")
        / 1e6
}

fn main() {
    // `cargo test --benches` runs benches with --bench absent; only measure under cargo bench.
    if !std::env::args().any(|a| a == "--bench") {
        println!("fleet bench: skipped (run with cargo bench)");
        return;
    }
    let vehicles = env_or("FLEET_VEHICLES", 50);
    let seconds = env_or("FLEET_SECONDS", 20);
    let clk_tck: f64 = Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(100.0);

    let consumer = UdpSocket::bind("127.0.0.1:0").expect("bind");
    consumer
        .set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let port = consumer.local_addr().expect("addr").port();
    let frames = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let (f2, s2) = (frames.clone(), stop.clone());
    let reader = std::thread::spawn(move || {
        let c = LinkCounters::default();
        let mut buf = [0u8; 65536];
        while !s2.load(Ordering::Relaxed) {
            if let Ok(n) = consumer.recv(&mut buf) {
                let mut d = Decoder::new();
                d.push(&buf[..n], &c);
                while d.next_frame(&c).is_some() {
                    f2.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    });

    let mut args: Vec<String> = vec![
        "--flavor".into(),
        "px4".into(),
        "--vehicles".into(),
        vehicles.to_string(),
        "--no-default-links".into(),
        "--control".into(),
        "tcpin:127.0.0.1:0".into(),
        "--speedup".into(),
        "1".into(),
    ];
    for i in 1..=vehicles {
        args.push("--link-vehicle".into());
        args.push(format!("{i}=udpout:127.0.0.1:{port}"));
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_hyperpatrol-sim"))
        .args(&args)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn simulator");
    let pid = child.id();
    let mut control = String::new();
    for line in BufReader::new(child.stdout.take().expect("stdout"))
        .lines()
        .map_while(Result::ok)
    {
        if let Some(a) = line.strip_prefix("control tcp ") {
            control = a.to_string();
        }
        if line.starts_with("ready") {
            break;
        }
    }
    std::thread::sleep(Duration::from_secs(2)); // warm-up

    let (cpu0, sim0, f0, t0) = (
        cpu_seconds(pid, clk_tck),
        sim_time_s(&control),
        frames.load(Ordering::Relaxed),
        Instant::now(),
    );
    std::thread::sleep(Duration::from_secs(seconds));
    let (cpu1, sim1, f1, wall) = (
        cpu_seconds(pid, clk_tck),
        sim_time_s(&control),
        frames.load(Ordering::Relaxed),
        t0.elapsed().as_secs_f64(),
    );
    let _ = child.kill();
    let _ = child.wait();
    stop.store(true, Ordering::Relaxed);
    let _ = reader.join();

    let cpu = (cpu1 - cpu0) / wall;
    println!(
        "fleet: {vehicles} PX4 vehicles, 400 Hz physics, default telemetry over {vehicles} UDP links, \
         real time, {wall:.1} s window"
    );
    println!("  simulator CPU: {:.1} % of one core", cpu * 100.0);
    println!("  simulated/wall time: {:.3}", (sim1 - sim0) / wall);
    println!(
        "  telemetry received: {:.0} frames/s ({:.1} per vehicle per s)",
        (f1 - f0) as f64 / wall,
        (f1 - f0) as f64 / wall / vehicles as f64
    );
}
