//! Links, routing, fault injection and the control port, in-process, with a test double for
//! the vehicle (it sends a heartbeat every simulated second and ACKs every COMMAND_LONG), so
//! that these tests exercise the transport layer alone. The real vehicle is flown through the
//! binary in `robustness.rs` and in the Python tests.

use std::io::Read;
use std::net::SocketAddr;
use std::time::Duration;

use hyperpatrol_sim::fleet::{
    control::{self, Command},
    ClockMode, ControlRequest, Fleet, FleetBuilder, FleetConfig, Scope, Vehicle,
};
use hyperpatrol_sim::links::{EndpointSpec, FaultConfig, LinkAddr};
use hyperpatrol_sim::mavio::{encode_v1, Decoder, Encoder, Frame, LinkCounters, MavMessage};
use hyperpatrol_sim::physics::BodyState;
use hyperpatrol_sim::protocol::{Dest, LinkId, Outgoing};
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavModeFlag, MavResult, MavState, MavType, COMMAND_ACK_DATA,
    COMMAND_LONG_DATA, HEARTBEAT_DATA,
};
use mavlink::MavHeader;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};
use tokio::sync::{mpsc, oneshot};
use tokio::time::timeout;

/// Guard against a hung test; never a timing assertion.
const GUARD: Duration = Duration::from_secs(30);

struct Fake {
    sysid: u8,
    next_hb_us: u64,
    state: BodyState,
}

impl Fake {
    fn new(sysid: u8) -> Fake {
        Fake {
            sysid,
            next_hb_us: 0,
            state: BodyState {
                pos: Default::default(),
                vel: Default::default(),
                att: Default::default(),
                rates: Default::default(),
                motors: [0.0; 4],
                landed: true,
            },
        }
    }
}

impl Vehicle for Fake {
    fn sysid(&self) -> u8 {
        self.sysid
    }
    fn attach_link(&mut self, _link: LinkId) {}
    fn handle(
        &mut self,
        _now_us: u64,
        link: LinkId,
        _sender: (u8, u8),
        msg: &MavMessage,
        out: &mut Vec<Outgoing>,
    ) {
        if let MavMessage::COMMAND_LONG(c) = msg {
            out.push(Outgoing {
                dest: Dest::Link(link),
                msg: MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result: MavResult::MAV_RESULT_ACCEPTED,
                    ..Default::default()
                }),
            });
        }
    }
    fn step(&mut self, _now_us: u64, dt: f64) {
        self.state.pos.x += dt;
    }
    fn poll(&mut self, now_us: u64, out: &mut Vec<Outgoing>) {
        if now_us >= self.next_hb_us {
            self.next_hb_us = now_us + 1_000_000;
            out.push(Outgoing {
                dest: Dest::All,
                msg: MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 4,
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    system_status: MavState::MAV_STATE_STANDBY,
                    mavlink_version: 3,
                }),
            });
        }
    }
    fn reboot(&mut self, _now_us: u64) {
        self.next_hb_us = 0;
    }
    fn truth(&self) -> &BodyState {
        &self.state
    }
    fn mode_name(&self) -> &str {
        "FAKE"
    }
    fn armed(&self) -> bool {
        false
    }
}

struct Sim {
    addrs: Vec<LinkAddr>,
    control: mpsc::Sender<ControlRequest>,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

impl Sim {
    /// `links`: (spec, Some(vehicle index) or None for all).
    async fn start(nveh: u8, links: &[(&str, Option<usize>)], clock: ClockMode) -> Sim {
        let vehicles = (1..=nveh).map(Fake::new).collect();
        let mut b = FleetBuilder::new(vehicles, 7).unwrap();
        for (spec, scope) in links {
            let spec: EndpointSpec = spec.parse().unwrap();
            let scope = scope.map(Scope::Vehicle).unwrap_or(Scope::All);
            b.add_link(&spec, FaultConfig::default(), scope)
                .await
                .unwrap();
        }
        let addrs = b.links().iter().map(|l| l.addr().clone()).collect();
        let fleet: Fleet<Fake> = b
            .build(FleetConfig {
                clock,
                ..Default::default()
            })
            .unwrap();
        let control = fleet.control();
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            fleet
                .run(async {
                    let _ = stopped.await;
                })
                .await
                .unwrap();
        });
        Sim {
            addrs,
            control,
            stop: Some(stop),
            task,
        }
    }

    fn sock(&self, i: usize) -> SocketAddr {
        match &self.addrs[i] {
            LinkAddr::UdpOut { local, .. }
            | LinkAddr::UdpIn { local }
            | LinkAddr::TcpIn { local } => *local,
            LinkAddr::Pty { .. } => panic!("link {i} is a pty"),
        }
    }

    async fn ctl(&self, line: &str) -> String {
        let cmd: Command = control::parse(line).unwrap();
        let (tx, rx) = oneshot::channel();
        self.control
            .send(ControlRequest { cmd, reply: tx })
            .await
            .unwrap();
        rx.await.unwrap()
    }

    /// A counter of link `i` from the `status` reply.
    async fn counter(&self, i: usize, name: &str) -> u64 {
        let status = self.ctl("status").await;
        let line = status
            .lines()
            .find(|l| l.starts_with(&format!("link {i} ")))
            .unwrap_or_else(|| panic!("no link {i} in {status}"));
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {name} in {line}"))
    }

    async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let _ = self.task.await;
    }
}

fn command(target: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: target,
        target_component: 0,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: 148.0,
        ..Default::default()
    })
}

fn encode_gcs(msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::new();
    Encoder::new().encode(255, 190, msg, &mut out);
    out
}

/// Read frames from a TCP stream until `pred` holds for one.
async fn tcp_until(s: &mut TcpStream, dec: &mut Decoder, pred: impl Fn(&Frame) -> bool) -> Frame {
    let c = LinkCounters::default();
    let mut buf = [0u8; 4096];
    timeout(GUARD, async {
        loop {
            while let Some(f) = dec.next_frame(&c) {
                if pred(&f) {
                    return f;
                }
            }
            let n = s.read(&mut buf).await.unwrap();
            assert!(n > 0, "simulator closed the connection");
            dec.push(&buf[..n], &c);
        }
    })
    .await
    .expect("no matching frame")
}

async fn udp_until(s: &UdpSocket, pred: impl Fn(&Frame) -> bool) -> (Frame, SocketAddr) {
    let c = LinkCounters::default();
    let mut buf = [0u8; 65536];
    timeout(GUARD, async {
        loop {
            let (n, from) = s.recv_from(&mut buf).await.unwrap();
            let mut dec = Decoder::new();
            dec.push(&buf[..n], &c);
            while let Some(f) = dec.next_frame(&c) {
                if pred(&f) {
                    return (f, from);
                }
            }
        }
    })
    .await
    .expect("no matching datagram")
}

fn is_hb(sysid: u32) -> impl Fn(&Frame) -> bool {
    move |f| f.header.system_id == sysid && matches!(f.msg, MavMessage::HEARTBEAT(_))
}

fn is_ack(f: &Frame) -> bool {
    matches!(f.msg, MavMessage::COMMAND_ACK(_)) && f.header.component_id == 1
}

const FAST: ClockMode = ClockMode::RealTime { speedup: 20.0 };

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_server_streams_heartbeats_to_every_client_unasked() {
    let sim = Sim::start(1, &[("tcpin:127.0.0.1:0", None)], FAST).await;
    let addr = sim.sock(0);
    let mut a = TcpStream::connect(addr).await.unwrap();
    let mut b = TcpStream::connect(addr).await.unwrap();
    let (mut da, mut db) = (Decoder::new(), Decoder::new());
    // Neither client has sent a byte.
    let f = tcp_until(&mut a, &mut da, is_hb(1)).await;
    assert_eq!(f.header.component_id, 1);
    tcp_until(&mut b, &mut db, is_hb(1)).await;
    // Sequence numbers increase per frame on a client's stream.
    let s1 = tcp_until(&mut a, &mut da, is_hb(1)).await.header.sequence;
    let s2 = tcp_until(&mut a, &mut da, is_hb(1)).await.header.sequence;
    assert_eq!(s2, s1.wrapping_add(1));
    // A command gets its ACK from (1, 1).
    a.write_all(&encode_gcs(&command(1))).await.unwrap();
    tcp_until(&mut a, &mut da, is_ack).await;
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mavlink1_commands_are_accepted() {
    let sim = Sim::start(1, &[("tcpin:127.0.0.1:0", None)], FAST).await;
    let mut s = TcpStream::connect(sim.sock(0)).await.unwrap();
    let mut d = Decoder::new();
    let mut bytes = Vec::new();
    let header = MavHeader {
        system_id: 255,
        component_id: 0,
        sequence: 0,
    };
    encode_v1(header, &command(0), &mut bytes);
    s.write_all(&bytes).await.unwrap();
    tcp_until(&mut s, &mut d, is_ack).await;
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn udpout_pushes_first_and_answers_each_source() {
    let gcs = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let target = gcs.local_addr().unwrap();
    let spec = format!("udpout:{target}");
    let sim = Sim::start(1, &[(spec.as_str(), None)], FAST).await;
    let (_, from) = udp_until(&gcs, is_hb(1)).await;
    assert_eq!(from, sim.sock(0));
    // A second client that talks to the simulator's port is answered too.
    let other = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    other.send_to(&encode_gcs(&command(1)), from).await.unwrap();
    udp_until(&other, is_ack).await;
    udp_until(&other, is_hb(1)).await;
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn udpin_is_silent_until_a_peer_speaks() {
    let sim = Sim::start(1, &[("udpin:127.0.0.1:0", None)], FAST).await;
    // Wait until heartbeats were produced and dropped for want of a peer.
    timeout(GUARD, async {
        while sim.counter(0, "dropped").await == 0 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    assert_eq!(sim.counter(0, "tx_frames").await, 0);
    let c = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    c.send_to(&encode_gcs(&command(1)), sim.sock(0))
        .await
        .unwrap();
    udp_until(&c, is_ack).await;
    udp_until(&c, is_hb(1)).await;
    assert!(sim.counter(0, "tx_frames").await > 0);
    assert_eq!(sim.counter(0, "rx_frames").await, 1);
    sim.stop().await;
}

/// A datagram is whole: a false frame marker whose claimed length runs past its end must not
/// swallow the real frame behind it (it did: the frame waited for bytes that never came).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_behind_a_false_marker_in_one_datagram_is_read() {
    let sim = Sim::start(1, &[("udpin:127.0.0.1:0", None)], FAST).await;
    let c = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut datagram = vec![0xFD, 200, 0, 0];
    datagram.extend(encode_gcs(&command(1)));
    c.send_to(&datagram, sim.sock(0)).await.unwrap();
    udp_until(&c, is_ack).await;
    assert_eq!(sim.counter(0, "rx_frames").await, 1);
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn target_system_routes_on_a_shared_link() {
    let sim = Sim::start(
        3,
        &[
            ("tcpin:127.0.0.1:0", Some(0)),
            ("tcpin:127.0.0.1:0", Some(1)),
            ("tcpin:127.0.0.1:0", Some(2)),
            ("tcpin:127.0.0.1:0", None),
        ],
        FAST,
    )
    .await;
    let mut shared = TcpStream::connect(sim.sock(3)).await.unwrap();
    let mut d = Decoder::new();
    for id in 1..=3 {
        tcp_until(&mut shared, &mut d, is_hb(id)).await;
    }
    shared.write_all(&encode_gcs(&command(2))).await.unwrap();
    let ack = tcp_until(&mut shared, &mut d, is_ack).await;
    assert_eq!(ack.header.system_id, 2);
    // Vehicle 1's own link carries only vehicle 1.
    let mut own = TcpStream::connect(sim.sock(0)).await.unwrap();
    let mut d1 = Decoder::new();
    for _ in 0..3 {
        let f = tcp_until(&mut own, &mut d1, |_| true).await;
        assert_eq!(f.header.system_id, 1);
    }
    sim.stop().await;
}

fn pty_path(sim: &Sim, i: usize) -> std::path::PathBuf {
    match &sim.addrs[i] {
        LinkAddr::Pty { path, .. } => path.clone(),
        other => panic!("link {i} is {other}"),
    }
}

/// Blocking reader of a pty slave on its own thread, handing frames over a channel.
fn pty_reader(path: &std::path::Path) -> (std::fs::File, mpsc::UnboundedReceiver<Frame>) {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .unwrap();
    let mut rd = file.try_clone().unwrap();
    let (tx, rx) = mpsc::unbounded_channel();
    std::thread::spawn(move || {
        let c = LinkCounters::default();
        let mut dec = Decoder::new();
        let mut buf = [0u8; 4096];
        while let Ok(n) = rd.read(&mut buf) {
            if n == 0 {
                break;
            }
            dec.push(&buf[..n], &c);
            while let Some(f) = dec.next_frame(&c) {
                if tx.send(f).is_err() {
                    return;
                }
            }
        }
    });
    (file, rx)
}

async fn chan_until(
    rx: &mut mpsc::UnboundedReceiver<Frame>,
    pred: impl Fn(&Frame) -> bool,
) -> Frame {
    timeout(GUARD, async {
        loop {
            let f = rx.recv().await.expect("reader ended");
            if pred(&f) {
                return f;
            }
        }
    })
    .await
    .expect("no matching frame on the pty")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pty_carries_heartbeats_and_commands() {
    let link = format!(
        "serial-pty:{}",
        std::env::temp_dir()
            .join(format!("hp-sim-pty-{}", std::process::id()))
            .display()
    );
    let sim = Sim::start(1, &[(link.as_str(), None)], FAST).await;
    let path = pty_path(&sim, 0);
    let LinkAddr::Pty {
        symlink: Some(symlink),
        ..
    } = sim.addrs[0].clone()
    else {
        panic!("no symlink")
    };
    assert_eq!(std::fs::read_link(&symlink).unwrap(), path);
    let (mut file, mut rx) = pty_reader(&symlink);
    chan_until(&mut rx, is_hb(1)).await;
    use std::io::Write;
    file.write_all(&encode_gcs(&command(1))).unwrap();
    chan_until(&mut rx, is_ack).await;
    sim.stop().await;
    assert!(
        std::fs::symlink_metadata(&symlink).is_err(),
        "symlink removed at shutdown"
    );
}

const TEN_MB: usize = 10 * 1024 * 1024;

fn random_bytes(seed: u64, n: usize) -> Vec<u8> {
    let mut v = vec![0u8; n];
    ChaCha8Rng::seed_from_u64(seed).fill_bytes(&mut v);
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_megabytes_of_garbage_on_every_endpoint_are_survived_and_counted() {
    let gcs = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let out = format!("udpout:{}", gcs.local_addr().unwrap());
    let sim = Sim::start(
        1,
        &[
            ("tcpin:127.0.0.1:0", None),
            ("udpin:127.0.0.1:0", None),
            (out.as_str(), None),
            ("serial-pty", None),
        ],
        FAST,
    )
    .await;
    let junk = random_bytes(42, TEN_MB);

    // TCP: the same connection carries the garbage, then a command.
    let mut tcp = TcpStream::connect(sim.sock(0)).await.unwrap();
    let mut d = Decoder::new();
    tcp_until(&mut tcp, &mut d, is_hb(1)).await;
    let (mut rd, mut wr) = tcp.into_split();
    // Keep reading while writing so neither side's buffers fill up.
    let reader = tokio::spawn(async move {
        let c = LinkCounters::default();
        let mut buf = [0u8; 4096];
        let mut acks = 0;
        let mut hbs = 0;
        while acks == 0 || hbs < 2 {
            let n = rd.read(&mut buf).await.unwrap();
            assert!(n > 0);
            d.push(&buf[..n], &c);
            while let Some(f) = d.next_frame(&c) {
                match f.msg {
                    MavMessage::COMMAND_ACK(_) => acks += 1,
                    MavMessage::HEARTBEAT(_) if acks > 0 => hbs += 1,
                    _ => {}
                }
            }
        }
    });
    wr.write_all(&junk).await.unwrap();
    wr.write_all(&encode_gcs(&command(1))).await.unwrap();
    timeout(GUARD, reader).await.unwrap().unwrap();
    assert!(sim.counter(0, "parse_errors").await > 1000);
    assert!(sim.counter(0, "garbage_bytes").await > (TEN_MB as u64) / 2);

    // UDP listen and UDP push endpoints: datagrams of garbage, then a command.
    for (i, client) in [
        (1usize, UdpSocket::bind("127.0.0.1:0").await.unwrap()),
        (2, gcs),
    ] {
        let to = sim.sock(i);
        for chunk in junk.chunks(1400) {
            client.send_to(chunk, to).await.unwrap();
        }
        client.send_to(&encode_gcs(&command(1)), to).await.unwrap();
        udp_until(&client, is_ack).await;
        udp_until(&client, is_hb(1)).await;
        assert!(sim.counter(i, "parse_errors").await > 1000, "link {i}");
    }

    // Pty.
    let (mut file, mut rx) = pty_reader(&pty_path(&sim, 3));
    chan_until(&mut rx, is_hb(1)).await;
    let junk2 = junk.clone();
    let mut wfile = file.try_clone().unwrap();
    tokio::task::spawn_blocking(move || {
        use std::io::Write;
        wfile.write_all(&junk2).unwrap();
    })
    .await
    .unwrap();
    use std::io::Write;
    file.write_all(&encode_gcs(&command(1))).unwrap();
    chan_until(&mut rx, is_ack).await;
    chan_until(&mut rx, is_hb(1)).await;
    assert!(sim.counter(3, "parse_errors").await > 1000);
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn loss_one_drops_everything_both_ways() {
    let sim = Sim::start(
        1,
        &[
            ("tcpin:127.0.0.1:0", None),
            ("tcpin:127.0.0.1:0,loss=1", None),
        ],
        FAST,
    )
    .await;
    let mut good = TcpStream::connect(sim.sock(0)).await.unwrap();
    let mut lossy = TcpStream::connect(sim.sock(1)).await.unwrap();
    let mut d = Decoder::new();
    // Let a few heartbeats reach the good link (so the lossy one had them too).
    for _ in 0..3 {
        tcp_until(&mut good, &mut d, is_hb(1)).await;
    }
    lossy.write_all(&encode_gcs(&command(1))).await.unwrap();
    timeout(GUARD, async {
        while sim.counter(1, "rx_frames").await == 0 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    // The command was received (framed) but dropped, and nothing was ever sent.
    assert_eq!(sim.counter(1, "tx_frames").await, 0);
    assert!(sim.counter(1, "dropped").await >= 4);
    let mut buf = [0u8; 64];
    assert!(matches!(
        lossy.try_read(&mut buf),
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock
    ));
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cut_and_restore_from_the_control_port() {
    let sim = Sim::start(1, &[("tcpin:127.0.0.1:0", None)], FAST).await;
    let mut s = TcpStream::connect(sim.sock(0)).await.unwrap();
    let mut d = Decoder::new();
    tcp_until(&mut s, &mut d, is_hb(1)).await;
    assert_eq!(sim.ctl("cut 0").await, "ok");
    assert!(sim.ctl("status").await.contains("link 0 listening tcp"));
    assert!(sim.ctl("status").await.contains("cut=1"));
    let tx_at_cut = sim.counter(0, "tx_frames").await;
    let dropped_at_cut = sim.counter(0, "dropped").await;
    s.write_all(&encode_gcs(&command(1))).await.unwrap();
    // While cut: the command is framed but dropped, heartbeats are dropped, nothing is sent.
    timeout(GUARD, async {
        while sim.counter(0, "dropped").await < dropped_at_cut + 3 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    assert_eq!(sim.counter(0, "tx_frames").await, tx_at_cut);
    assert_eq!(sim.ctl("restore 0").await, "ok");
    s.write_all(&encode_gcs(&command(1))).await.unwrap();
    tcp_until(&mut s, &mut d, is_ack).await;
    assert!(sim.ctl("cut 9").await.starts_with("error"));
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_advances_only_on_step() {
    let sim = Sim::start(1, &[("tcpin:127.0.0.1:0", None)], ClockMode::Lockstep).await;
    assert_eq!(sim.ctl("time").await, "ok t_us=0");
    assert_eq!(sim.ctl("step 1.5").await, "ok t_us=1500000");
    assert_eq!(sim.ctl("time").await, "ok t_us=1500000");
    // The fake moves 1 m per simulated second.
    let status = sim.ctl("status").await;
    assert!(
        status.contains("vehicle 1 mode=FAKE armed=0 n=1.500"),
        "{status}"
    );
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn control_port_speaks_text_over_tcp() {
    let vehicles = vec![Fake::new(1)];
    let mut b = FleetBuilder::new(vehicles, 1).unwrap();
    b.add_link(
        &"tcpin:127.0.0.1:0".parse().unwrap(),
        FaultConfig::default(),
        Scope::All,
    )
    .await
    .unwrap();
    let fleet = b
        .build(FleetConfig {
            clock: ClockMode::Lockstep,
            ..Default::default()
        })
        .unwrap();
    let addr = control::serve("127.0.0.1:0".parse().unwrap(), fleet.control())
        .await
        .unwrap();
    let task = tokio::spawn(fleet.run(std::future::pending()));
    let s = TcpStream::connect(addr).await.unwrap();
    let (rd, mut wr) = s.into_split();
    let mut lines = tokio::io::AsyncBufReadExt::lines(tokio::io::BufReader::new(rd));
    wr.write_all(b"step 0.25\nbogus\nquit\n").await.unwrap();
    assert_eq!(lines.next_line().await.unwrap().unwrap(), "ok t_us=250000");
    assert!(lines
        .next_line()
        .await
        .unwrap()
        .unwrap()
        .starts_with("error: unknown command"));
    assert_eq!(lines.next_line().await.unwrap().unwrap(), "ok t_us=250000");
    let summary = timeout(GUARD, task).await.unwrap().unwrap().unwrap();
    assert_eq!(summary.sim_time_us, 250_000);
}

/// Simulated µs from the control port's `time`.
async fn sim_us(sim: &Sim) -> u64 {
    let r = sim.ctl("time").await;
    r.strip_prefix("ok t_us=")
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("bad time reply {r:?}"))
}

/// Read what is waiting on `s` for `ms` of wall time.
async fn read_for(s: &mut TcpStream, ms: u64) {
    let mut buf = [0u8; 4096];
    let end = tokio::time::Instant::now() + Duration::from_millis(ms);
    while let Ok(Ok(n)) = tokio::time::timeout_at(end, s.read(&mut buf)).await {
        assert!(n > 0, "simulator closed the connection");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn as_fast_as_possible_waits_for_a_tcp_client_that_reads_and_not_for_one_that_stopped() {
    let sim = Sim::start(
        1,
        &[("tcpin:127.0.0.1:0", None)],
        ClockMode::AsFastAsPossible,
    )
    .await;
    // No client: nothing holds the clock.
    let a = sim_us(&sim).await;
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(sim_us(&sim).await > a + 10_000_000);
    // A client that reads nothing (yet): one heartbeat per simulated second piles up, and the
    // clock stops 2 s (plus one slice) after the oldest of them.
    let mut s = TcpStream::connect(sim.sock(0)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let t1 = sim_us(&sim).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let t2 = sim_us(&sim).await;
    assert_eq!(t1, t2, "the clock ran on while the client read nothing");
    // It reads: the clock moves, and stops again once it stops reading.
    read_for(&mut s, 100).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let t3 = sim_us(&sim).await;
    assert!(t3 > t2, "{t3} <= {t2}");
    tokio::time::sleep(Duration::from_millis(200)).await;
    let t4 = sim_us(&sim).await;
    assert_eq!(t3, t4);
    // Not reading for longer than IDLE_RELEASE: no longer waited for.
    tokio::time::sleep(hyperpatrol_sim::links::IDLE_RELEASE).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let t5 = sim_us(&sim).await;
    assert!(t5 > t4 + 10_000_000, "{t5} vs {t4}");
    // Reading again, it is waited for again (once it has read its backlog).
    read_for(&mut s, 300).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let t6 = sim_us(&sim).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(sim_us(&sim).await, t6);
    sim.stop().await;
}
