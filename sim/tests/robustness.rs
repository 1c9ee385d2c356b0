//! The `hyperpatrol-sim` binary with real vehicles: garbage on every endpoint, determinism of
//! the truth file, speed-up independence of the flown path, and the fault flags.
//!
//! Every test binds OS-chosen ports (`:0`) and learns them from the readiness lines.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use hyperpatrol_sim::mavio::{Decoder, Encoder, Frame, LinkCounters, MavMessage};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavResult, PositionTargetTypemask, COMMAND_LONG_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Guard against a hung test; never a timing assertion.
const GUARD: Duration = Duration::from_secs(60);

struct Sim {
    child: Child,
    lines: Vec<String>,
}

impl Sim {
    fn spawn(args: &[&str]) -> Sim {
        let mut child = Command::new(env!("CARGO_BIN_EXE_hyperpatrol-sim"))
            // These tests are about links, time and determinism, not the boot sequence.
            .arg("--instant-ready")
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start hyperpatrol-sim");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut lines = Vec::new();
        loop {
            let line = rx.recv_timeout(GUARD).expect("readiness lines");
            let done = line.starts_with("ready");
            lines.push(line);
            if done {
                break;
            }
        }
        Sim { child, lines }
    }

    /// The address of the n-th line that starts with `prefix` (e.g. "listening tcp").
    fn addr(&self, prefix: &str, n: usize) -> SocketAddr {
        self.lines
            .iter()
            .filter(|l| l.starts_with(prefix))
            .nth(n)
            .and_then(|l| l[prefix.len()..].split_whitespace().next())
            .and_then(|a| a.parse().ok())
            .unwrap_or_else(|| panic!("no {prefix:?} #{n} in {:?}", self.lines))
    }

    fn pty(&self) -> PathBuf {
        self.lines
            .iter()
            .find_map(|l| l.strip_prefix("serial-pty: "))
            .and_then(|r| r.split_whitespace().next())
            .map(PathBuf::from)
            .expect("a serial-pty line")
    }

    fn ctl(&self, line: &str) -> String {
        let mut s = TcpStream::connect(self.addr("control tcp", 0)).expect("control port");
        s.write_all(format!("{line}\n").as_bytes())
            .expect("control write");
        let mut r = BufReader::new(s);
        let mut out = String::new();
        loop {
            let mut l = String::new();
            if r.read_line(&mut l).expect("control read") == 0 {
                break;
            }
            let last = l.starts_with("ok") || l.starts_with("error");
            out.push_str(&l);
            if last {
                break;
            }
        }
        out
    }

    /// `name=value` from the status line that starts with `who` ("link 0 ", "vehicle 1 ").
    fn stat(&self, who: &str, name: &str) -> String {
        let st = self.ctl("status");
        let line = st
            .lines()
            .find(|l| l.starts_with(who))
            .unwrap_or_else(|| panic!("no {who:?} in {st}"));
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .unwrap_or_else(|| panic!("no {name} in {line}"))
            .to_string()
    }

    fn statf(&self, who: &str, name: &str) -> f64 {
        self.stat(who, name).parse().expect("a number")
    }

    fn wait_exit(mut self) -> std::process::ExitStatus {
        self.child.wait().expect("wait")
    }

    /// Stop with SIGINT (the way a user would) and check the exit status.
    fn interrupt(mut self) {
        let sent = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .expect("kill -INT");
        assert!(sent.success());
        let status = self.child.wait().expect("wait");
        assert!(status.success(), "exit status {status}");
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A minimal GCS over TCP built on the crate's own framing.
struct Gcs {
    s: TcpStream,
    dec: Decoder,
    enc: Encoder,
    counters: LinkCounters,
}

impl Gcs {
    fn connect(addr: SocketAddr) -> Gcs {
        let s = TcpStream::connect(addr).expect("connect");
        s.set_read_timeout(Some(Duration::from_millis(200)))
            .expect("timeout");
        Gcs {
            s,
            dec: Decoder::new(),
            enc: Encoder::new(),
            counters: LinkCounters::default(),
        }
    }

    fn send(&mut self, msg: &MavMessage) {
        let mut b = Vec::new();
        self.enc.encode(255, 190, msg, &mut b);
        self.s.write_all(&b).expect("send");
    }

    fn until(&mut self, pred: impl Fn(&Frame) -> bool) -> Frame {
        let t0 = Instant::now();
        let mut buf = [0u8; 8192];
        loop {
            while let Some(f) = self.dec.next_frame(&self.counters) {
                if pred(&f) {
                    return f;
                }
            }
            assert!(t0.elapsed() < GUARD, "no matching frame");
            match self.s.read(&mut buf) {
                Ok(0) => panic!("simulator closed the connection"),
                Ok(n) => self.dec.push(&buf[..n], &self.counters),
                Err(e)
                    if e.kind() == std::io::ErrorKind::WouldBlock
                        || e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) => panic!("read: {e}"),
            }
        }
    }

    /// Send COMMAND_LONG to (1, 0) and return the ACK's result.
    fn command(&mut self, cmd: MavCmd, p: [f32; 7]) -> MavResult {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 0,
            command: cmd,
            confirmation: 0,
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
        }));
        let f = self.until(|f| matches!(&f.msg, MavMessage::COMMAND_ACK(a) if a.command == cmd));
        match f.msg {
            MavMessage::COMMAND_ACK(a) => a.result,
            _ => unreachable!(),
        }
    }

    fn heartbeat(&mut self) {
        self.until(|f| matches!(f.msg, MavMessage::HEARTBEAT(_)) && f.header.system_id == 1);
    }

    /// GUIDED, retried on heartbeats until the position estimate allows it.
    fn guided(&mut self) {
        let t0 = Instant::now();
        while self.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ) != MavResult::MAV_RESULT_ACCEPTED
        {
            assert!(t0.elapsed() < GUARD, "GUIDED never accepted");
            self.heartbeat();
        }
    }

    fn arm(&mut self) -> MavResult {
        self.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn takeoff(&mut self, alt: f32) {
        let r = self.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, alt],
        );
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    }

    fn goto_local(&mut self, n: f32, e: f32, d: f32) {
        self.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: 0,
                target_system: 1,
                target_component: 0,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                type_mask: PositionTargetTypemask::from_bits_retain(3576),
                x: n,
                y: e,
                z: d,
                ..Default::default()
            },
        ));
    }

    /// A command whose ACK proves that everything sent before it was handled.
    fn sync(&mut self) {
        let r = self.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    }
}

/// Wait (wall clock, polling the control port) until `cond` holds for the vehicle's truth.
fn wait_truth(sim: &Sim, what: &str, cond: impl Fn(&Sim) -> bool) {
    let t0 = Instant::now();
    while !cond(sim) {
        assert!(t0.elapsed() < GUARD, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn near(sim: &Sim, target: [f64; 3], tol: f64, still: f64) -> bool {
    let p = ["n", "e", "d"].map(|k| sim.statf("vehicle 1 ", k));
    let v = ["vn", "ve", "vd"].map(|k| sim.statf("vehicle 1 ", k));
    let dist = (0..3)
        .map(|i| (p[i] - target[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let speed = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    dist < tol && speed < still
}

fn arm_when_ready(g: &mut Gcs) {
    let t0 = Instant::now();
    loop {
        if g.arm() == MavResult::MAV_RESULT_ACCEPTED {
            return;
        }
        assert!(t0.elapsed() < GUARD, "never armable");
        g.heartbeat();
    }
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("hp-sim-{}-{name}", std::process::id()))
}

#[test]
fn ten_megabytes_of_garbage_on_every_endpoint_leave_it_flying() {
    let sim = Sim::spawn(&[
        "--no-default-links",
        "--link",
        "tcpin:127.0.0.1:0",
        "--link",
        "udpin:127.0.0.1:0",
        "--link",
        "serial-pty",
        "--control",
        "tcpin:127.0.0.1:0",
        "--speedup",
        "10",
    ]);
    let mut g = Gcs::connect(sim.addr("listening tcp", 0));
    g.heartbeat();
    g.guided();
    arm_when_ready(&mut g);
    g.takeoff(5.0);
    wait_truth(&sim, "climb", |s| s.statf("vehicle 1 ", "d") < -4.0);

    let mut junk = vec![0u8; 10 * 1024 * 1024];
    ChaCha8Rng::seed_from_u64(11).fill_bytes(&mut junk);
    // TCP, on a connection of its own.
    let mut t = TcpStream::connect(sim.addr("listening tcp", 0)).expect("connect");
    t.write_all(&junk).expect("tcp junk");
    wait_truth(&sim, "tcp garbage counted", |s| {
        s.statf("link 0 ", "garbage_bytes") > 9.9e6
    });
    // UDP listen endpoint: in bursts that fit a socket buffer, each sent once the simulator
    // has read the previous one (flow control on its own rx counter, so the kernel drops none).
    let u = UdpSocket::bind("127.0.0.1:0").expect("udp");
    let udp_to = sim.addr("listening udp", 0);
    let mut sent = 0usize;
    for burst in junk.chunks(1400 * 64) {
        for chunk in burst.chunks(1400) {
            sent += u.send_to(chunk, udp_to).expect("udp junk");
        }
        wait_truth(&sim, "udp burst read", |s| {
            s.statf("link 1 ", "rx_bytes") >= sent as f64
        });
    }
    // The pty.
    let mut p = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(sim.pty())
        .expect("open pty");
    p.write_all(&junk).expect("pty junk");
    for (i, what) in [(0, "tcp"), (1, "udp"), (2, "pty")] {
        let who = format!("link {i} ");
        wait_truth(&sim, &format!("{what} garbage counted"), |s| {
            s.statf(&who, "garbage_bytes") > 9.9e6
        });
        assert!(sim.statf(&who, "parse_errors") > 1000.0, "{what}");
    }
    // Still flying, still talking, still obeying.
    g.heartbeat();
    g.heartbeat();
    g.sync();
    let mut enc = Encoder::new();
    let mut b = Vec::new();
    enc.encode(
        255,
        190,
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            param1: 148.0,
            ..Default::default()
        }),
        &mut b,
    );
    u.send_to(&b, udp_to).expect("udp command");
    u.set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let t0 = Instant::now();
    let mut buf = [0u8; 65536];
    let c = LinkCounters::default();
    'wait: loop {
        assert!(t0.elapsed() < GUARD, "no ACK over UDP after the garbage");
        if let Ok((n, _)) = u.recv_from(&mut buf) {
            let mut d = Decoder::new();
            d.push(&buf[..n], &c);
            while let Some(f) = d.next_frame(&c) {
                if matches!(f.msg, MavMessage::COMMAND_ACK(_)) {
                    break 'wait;
                }
            }
        }
    }
    assert_eq!(sim.stat("vehicle 1 ", "armed"), "1");
    assert!(sim.statf("vehicle 1 ", "d") < -4.0);
    sim.interrupt();
}

/// One scripted flight in lockstep; returns the truth file's contents.
fn lockstep_flight(seed: u64, name: &str) -> String {
    let path = tmp(name);
    let seed = seed.to_string();
    let sim = Sim::spawn(&[
        "--no-default-links",
        "--link",
        "tcpin:127.0.0.1:0",
        "--control",
        "tcpin:127.0.0.1:0",
        "--lockstep",
        "--seed",
        &seed,
        "--wind",
        "1.0,0.5,0",
        "--gust",
        "0.8",
        "--gps-noise",
        "0.3",
        "--record",
        path.to_str().expect("utf-8 path"),
        "--record-rate",
        "50",
    ]);
    let mut g = Gcs::connect(sim.addr("listening tcp", 0));
    assert!(sim.ctl("step 3").starts_with("ok t_us=3000000"));
    g.guided();
    assert_eq!(g.arm(), MavResult::MAV_RESULT_ACCEPTED);
    g.takeoff(5.0);
    assert!(sim.ctl("step 6").starts_with("ok"));
    g.goto_local(8.0, 3.0, -6.0);
    g.sync();
    assert!(sim.ctl("step 6").starts_with("ok t_us=15000000"));
    assert!(sim.ctl("quit").starts_with("ok"));
    assert!(sim.wait_exit().success());
    let text = std::fs::read_to_string(&path).expect("truth file");
    let _ = std::fs::remove_file(&path);
    text
}

fn last_position(csv: &str) -> [f64; 3] {
    let last = csv.lines().last().expect("rows");
    let f: Vec<&str> = last.split(',').collect();
    [2, 3, 4].map(|i| f[i].parse().expect("a number"))
}

#[test]
fn same_seed_same_commands_give_an_identical_truth_file() {
    let a = lockstep_flight(3, "a.csv");
    let b = lockstep_flight(3, "b.csv");
    let c = lockstep_flight(4, "c.csv");
    assert!(a.starts_with("t,sysid,n,e,d,vn,ve,vd,roll,pitch,yaw,mode,armed,landed\n"));
    // 15 s at 50 Hz, plus the row at t = 0.
    assert_eq!(a.lines().count(), 1 + 751);
    assert_eq!(a, b, "same seed, same commands, different truth");
    assert_ne!(
        a, c,
        "the seed drives the gusts, so another seed must fly differently"
    );
    let p = last_position(&a);
    assert!(
        (p[0] - 8.0).abs() < 1.5 && (p[1] - 3.0).abs() < 1.5 && (p[2] + 6.0).abs() < 1.5,
        "{p:?}"
    );
}

/// Fly takeoff to 3 m, then to (6, 0, -3), in calm air at `speedup`; return the truth path.
fn real_time_flight(speedup: &str, name: &str) -> Vec<[f64; 3]> {
    let path = tmp(name);
    let sim = Sim::spawn(&[
        "--no-default-links",
        "--link",
        "tcpin:127.0.0.1:0",
        "--control",
        "tcpin:127.0.0.1:0",
        "--speedup",
        speedup,
        "--record",
        path.to_str().expect("utf-8 path"),
        "--record-rate",
        "50",
    ]);
    let mut g = Gcs::connect(sim.addr("listening tcp", 0));
    g.heartbeat();
    g.guided();
    arm_when_ready(&mut g);
    g.takeoff(3.0);
    wait_truth(&sim, "hover at 3 m", |s| {
        near(s, [0.0, 0.0, -3.0], 0.02, 0.01)
    });
    g.goto_local(6.0, 0.0, -3.0);
    wait_truth(&sim, "arrival", |s| near(s, [6.0, 0.0, -3.0], 0.02, 0.01));
    sim.interrupt();
    let text = std::fs::read_to_string(&path).expect("truth file");
    let _ = std::fs::remove_file(&path);
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            [2, 3, 4].map(|i| f[i].parse::<f64>().expect("a number"))
        })
        .collect()
}

/// Largest distance from a point of `a` to the polyline `b`.
fn max_deviation(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let seg = |p: &[f64; 3], u: &[f64; 3], v: &[f64; 3]| {
        let d: Vec<f64> = (0..3).map(|i| v[i] - u[i]).collect();
        let w: Vec<f64> = (0..3).map(|i| p[i] - u[i]).collect();
        let dd: f64 = d.iter().map(|x| x * x).sum();
        let t = if dd > 0.0 {
            (w.iter().zip(&d).map(|(x, y)| x * y).sum::<f64>() / dd).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (0..3)
            .map(|i| (w[i] - t * d[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    a.iter()
        .map(|p| {
            b.windows(2)
                .map(|w| seg(p, &w[0], &w[1]))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

#[test]
fn speedups_50_200_and_as_fast_as_possible_fly_the_same_path_as_real_time() {
    // All four at once: the real-time flight sets the wall time (~10 s), and the fast ones
    // run beside it as they would beside any other load.
    let fast: Vec<_> = ["50", "200", "0"]
        .into_iter()
        .map(|s| std::thread::spawn(move || (s, real_time_flight(s, &format!("fast{s}.csv")))))
        .collect();
    let slow = real_time_flight("1", "slow.csv");
    // And the path did go somewhere.
    let far = slow.iter().map(|p| p[0]).fold(f64::MIN, f64::max);
    assert!(far > 5.9, "{far}");
    for h in fast {
        let (speedup, path) = h.join().expect("flight thread");
        let dev = max_deviation(&slow, &path).max(max_deviation(&path, &slow));
        assert!(dev < 0.1, "--speedup {speedup}: paths differ by {dev:.3} m");
    }
}

#[test]
fn loss_flag_drops_everything_and_cut_restore_work_end_to_end() {
    let sim = Sim::spawn(&[
        "--no-default-links",
        "--link",
        "tcpin:127.0.0.1:0",
        "--link",
        "tcpin:127.0.0.1:0,loss=1",
        "--control",
        "tcpin:127.0.0.1:0",
        "--speedup",
        "10",
    ]);
    let mut good = Gcs::connect(sim.addr("listening tcp", 0));
    let mut lossy = TcpStream::connect(sim.addr("listening tcp", 1)).expect("connect");
    good.heartbeat();
    good.heartbeat();
    good.sync();
    let mut b = Vec::new();
    Encoder::new().encode(
        255,
        190,
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            param1: 148.0,
            ..Default::default()
        }),
        &mut b,
    );
    lossy.write_all(&b).expect("write");
    wait_truth(&sim, "lossy rx", |s| s.statf("link 1 ", "rx_frames") >= 1.0);
    assert_eq!(sim.statf("link 1 ", "tx_frames"), 0.0);
    assert!(sim.statf("link 1 ", "dropped") > 2.0);
    lossy.set_nonblocking(true).expect("nonblocking");
    let mut buf = [0u8; 16];
    assert!(matches!(lossy.read(&mut buf), Err(e) if e.kind() == std::io::ErrorKind::WouldBlock));

    // Cut the good link: the vehicle goes quiet there; restore: it answers again.
    assert_eq!(sim.ctl("cut 0").trim(), "ok");
    let tx = sim.statf("link 0 ", "tx_frames");
    let dropped = sim.statf("link 0 ", "dropped");
    wait_truth(&sim, "drops while cut", |s| {
        s.statf("link 0 ", "dropped") > dropped + 5.0
    });
    assert_eq!(sim.statf("link 0 ", "tx_frames"), tx);
    assert_eq!(sim.ctl("restore 0").trim(), "ok");
    good.sync();
    sim.interrupt();
}

#[test]
fn bad_command_lines_are_clear_errors() {
    for (args, want) in [
        (vec!["--link", "tcp:127.0.0.1:1"], "unknown endpoint"),
        (vec!["--loss", "1.5"], "probability"),
        (vec!["--model", "blimp"], "unknown model"),
        (vec!["--home", "95,0,0"], "latitude"),
        (vec!["--lockstep"], "--control"),
        (vec!["--link-vehicle", "3=tcpin:127.0.0.1:0"], "no vehicle"),
        (vec!["--utc-start", "yesterday"], "RFC 3339"),
        (vec!["--boot-time=-3"], "--boot-time must be"),
        (
            vec!["--param", "NAV_MC_ALT_RAD=0.3"],
            "has no parameter NAV_MC_ALT_RAD",
        ),
        (vec!["--param", "WPNAV_SPEED"], "NAME=VALUE"),
        (
            vec![
                "--speedup=-1",
                "--no-default-links",
                "--link",
                "tcpin:127.0.0.1:0",
            ],
            "speedup",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_hyperpatrol-sim"))
            .args(&args)
            .output()
            .expect("run");
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
