//! Real sockets on 127.0.0.1 with OS-chosen ports: endpoints, framing, counters, routing.
//!
//! Waiting is always for an event (a frame, a counter reaching a value), with a generous
//! deadline only as a safety net so a broken build fails instead of hanging.

use std::future::Future;
use std::net::SocketAddr;
use std::time::Duration;

use hyperpatrol::link::{parse_endpoint, Hub, HubConfig, LinkId, Received};
use hyperpatrol::mavio::dialect::{
    MavAutopilot, MavCmd, MavModeFlag, MavState, MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA,
};
use hyperpatrol::mavio::{
    encode_v1, encode_v2, ComponentId, FrameDecoder, FrameHeader, MavMessage, MavlinkVersion,
    Signer, SigningKey, SigningSpec, SystemId,
};
use rand::{RngCore, SeedableRng};
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpStream, UdpSocket};
use tokio::sync::mpsc;

const DEADLINE: Duration = Duration::from_secs(20);

fn hb(custom_mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

fn command(target_system: u8, target_component: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system,
        target_component,
        confirmation: 0,
    })
}

fn hdr(system: u8, component: u8, sequence: u8) -> FrameHeader {
    FrameHeader {
        system: SystemId(system),
        component: ComponentId(component),
        sequence,
    }
}

fn config(system: u8) -> HubConfig {
    let mut c = HubConfig::new(SystemId(system));
    c.reconnect_min = Duration::from_millis(20);
    c.reconnect_max = Duration::from_millis(200);
    c
}

async fn within<T>(what: &str, f: impl Future<Output = T>) -> T {
    match tokio::time::timeout(DEADLINE, f).await {
        Ok(v) => v,
        Err(_) => panic!("timed out waiting for {what}"),
    }
}

/// Waits for the first frame matching `pred`, returning it and everything skipped before it.
async fn next_matching(
    rx: &mut mpsc::Receiver<Received>,
    what: &str,
    pred: impl Fn(&Received) -> bool,
) -> (Received, Vec<Received>) {
    within(what, async {
        let mut skipped = Vec::new();
        loop {
            let r = rx.recv().await.expect("hub still running");
            if pred(&r) {
                return (r, skipped);
            }
            skipped.push(r);
        }
    })
    .await
}

/// Polls a condition (counters are updated by other tasks) until it holds.
async fn wait_until(what: &str, cond: impl Fn() -> bool) {
    within(what, async {
        while !cond() {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
}

fn is_hb(r: &Received, sys: u8, custom: u32) -> bool {
    r.frame.header.system == SystemId(sys)
        && matches!(&r.frame.msg, Some(MavMessage::HEARTBEAT(h)) if h.custom_mode == custom)
}

/// A plain UDP peer: sends raw bytes, and decodes what it receives.
struct UdpPeer {
    sock: UdpSocket,
    dec: FrameDecoder,
}

impl UdpPeer {
    async fn new() -> Self {
        Self {
            sock: UdpSocket::bind("127.0.0.1:0").await.expect("bind peer"),
            dec: FrameDecoder::new(),
        }
    }

    async fn send(&self, to: SocketAddr, bytes: &[u8]) {
        self.sock.send_to(bytes, to).await.expect("send");
    }

    /// Receives frames until one matches, returning all received up to and including it.
    async fn until(
        &mut self,
        what: &str,
        pred: impl Fn(&hyperpatrol::mavio::Frame) -> bool,
    ) -> Vec<hyperpatrol::mavio::Frame> {
        let mut buf = vec![0u8; 65_536];
        let mut seen = Vec::new();
        within(what, async {
            loop {
                let (n, _) = self.sock.recv_from(&mut buf).await.expect("recv");
                let mut frames = Vec::new();
                self.dec.decode_datagram(&buf[..n], &mut frames);
                for f in frames {
                    let hit = pred(&f);
                    seen.push(f);
                    if hit {
                        return;
                    }
                }
            }
        })
        .await;
        seen
    }
}

#[tokio::test]
async fn udpin_udpout_round_trip_v1_v2_and_counters() {
    let (a, mut a_rx) = Hub::open(config(250), &[parse_endpoint("udpin:127.0.0.1:0").unwrap()])
        .await
        .expect("open udpin");
    let a_addr = a.local_addr(LinkId(0)).expect("bound address");
    assert_ne!(a_addr.port(), 0);

    // udpin cannot send before a peer spoke: the frame is dropped and counted.
    let ah = a.handle();
    assert_eq!(ah.broadcast(&hb(1)).expect("broadcast"), 1);
    wait_until("udpin drop", || {
        ah.link_stats(LinkId(0)).unwrap().drops == 1
    })
    .await;

    let out = parse_endpoint(&format!("udpout:127.0.0.1:{}", a_addr.port())).unwrap();
    let (b, mut b_rx) = Hub::open(config(251), &[out]).await.expect("open udpout");
    let bh = b.handle();
    bh.broadcast(&hb(7)).expect("udpout speaks first");
    let (got, _) = next_matching(&mut a_rx, "heartbeat at udpin", |r| is_hb(r, 251, 7)).await;
    assert_eq!(got.frame.version, MavlinkVersion::V2);
    assert_eq!(got.frame.header.component, ComponentId::ONBOARD_COMPUTER);
    assert_eq!(got.frame.header.sequence, 0);

    // Now the udpin knows its peer and replies reach the udpout.
    ah.broadcast(&hb(8)).expect("reply");
    let (got, _) = next_matching(&mut b_rx, "reply at udpout", |r| is_hb(r, 250, 8)).await;
    assert_eq!(
        got.frame.header.sequence, 1,
        "second frame of component 191"
    );

    // MAVLink 1 in: a raw v1 heartbeat from a plain socket.
    let peer = UdpPeer::new().await;
    let v1 = encode_v1(hdr(9, 1, 3), &hb(9)).expect("v1");
    peer.send(a_addr, &v1).await;
    let (got, _) = next_matching(&mut a_rx, "v1 heartbeat", |r| is_hb(r, 9, 9)).await;
    assert_eq!(got.frame.version, MavlinkVersion::V1);
    assert_eq!(&got.frame.raw[..], &v1[..], "raw bytes kept exactly");

    let sa = ah.link_stats(LinkId(0)).unwrap();
    assert_eq!(sa.packets_in, 2);
    assert_eq!(sa.packets_out, 1);
    assert_eq!(sa.peers, 2);
    let sb = bh.link_stats(LinkId(0)).unwrap();
    assert_eq!(sb.packets_out, 1);
    assert_eq!(sb.packets_in, 1);
    assert_eq!(sb.bytes_out, sa.bytes_in - v1.len() as u64);
    assert_eq!(sa.parse_errors + sb.parse_errors, 0);
    a.shutdown().await;
    b.shutdown().await;
}

#[tokio::test]
async fn tcpin_tcpout_round_trip_and_reconnect_after_server_restart() {
    let (s, mut s_rx) = Hub::open(config(250), &[parse_endpoint("tcpin:127.0.0.1:0").unwrap()])
        .await
        .expect("open tcpin");
    let port = s.local_addr(LinkId(0)).expect("bound").port();
    let out = parse_endpoint(&format!("tcpout:127.0.0.1:{port}")).unwrap();
    let (c, mut c_rx) = Hub::open(config(251), &[out]).await.expect("open tcpout");
    let (sh, ch) = (s.handle(), c.handle());

    wait_until("client connected", || {
        sh.link_stats(LinkId(0)).unwrap().peers == 1
    })
    .await;
    sh.broadcast(&hb(1)).expect("server sends");
    next_matching(&mut c_rx, "server heartbeat", |r| is_hb(r, 250, 1)).await;
    ch.broadcast(&hb(2)).expect("client sends");
    next_matching(&mut s_rx, "client heartbeat", |r| is_hb(r, 251, 2)).await;

    // The server goes away: the client notices and keeps trying.
    s.shutdown().await;
    wait_until("client sees the drop", || {
        ch.link_stats(LinkId(0)).unwrap().peers == 0
    })
    .await;

    // A new server on the same port: the client reconnects by itself.
    let again = parse_endpoint(&format!("tcpin:127.0.0.1:{port}")).unwrap();
    let (s2, mut s2_rx) = Hub::open(config(250), &[again]).await.expect("reopen");
    let s2h = s2.handle();
    wait_until("client reconnected", || {
        s2h.link_stats(LinkId(0)).unwrap().peers == 1
            && ch.link_stats(LinkId(0)).unwrap().connects == 2
    })
    .await;
    ch.broadcast(&hb(3)).expect("client sends again");
    next_matching(&mut s2_rx, "heartbeat after reconnect", |r| {
        is_hb(r, 251, 3)
    })
    .await;
    s2h.broadcast(&hb(4)).expect("server sends again");
    next_matching(&mut c_rx, "server heartbeat after reconnect", |r| {
        is_hb(r, 250, 4)
    })
    .await;
    s2.shutdown().await;
    c.shutdown().await;
}

#[tokio::test]
async fn garbage_between_frames_is_skipped_and_counted() {
    let (s, mut s_rx) = Hub::open(config(250), &[parse_endpoint("tcpin:127.0.0.1:0").unwrap()])
        .await
        .expect("open tcpin");
    let addr = s.local_addr(LinkId(0)).expect("bound");
    let sh = s.handle();
    let mut tcp = TcpStream::connect(addr).await.expect("connect");

    let good1 = encode_v2(hdr(3, 1, 1), &hb(11));
    let good2 = encode_v1(hdr(3, 1, 2), &hb(12)).expect("v1");
    let good3 = encode_v2(hdr(3, 1, 3), &hb(13));
    let mut bad = encode_v2(hdr(3, 1, 4), &hb(14)).to_vec();
    let last = bad.len() - 1;
    bad[last] ^= 0x5A; // CRC broken
    let junk: Vec<u8> = (0..200u32).map(|i| (i % 250) as u8).collect(); // no 0xFD/0xFE
    let mut bytes = Vec::new();
    bytes.extend_from_slice(&junk);
    bytes.extend_from_slice(&good1);
    bytes.extend_from_slice(&junk[..17]);
    bytes.extend_from_slice(&good2);
    bytes.extend_from_slice(&bad);
    bytes.extend_from_slice(&good3);
    tcp.write_all(&bytes).await.expect("write");

    let (r1, skipped) = next_matching(&mut s_rx, "first frame", |r| is_hb(r, 3, 11)).await;
    assert!(skipped.is_empty());
    assert_eq!(&r1.frame.raw[..], &good1[..]);
    let (r2, skipped) = next_matching(&mut s_rx, "v1 frame", |r| is_hb(r, 3, 12)).await;
    assert!(skipped.is_empty());
    assert_eq!(r2.frame.version, MavlinkVersion::V1);
    let (_, skipped) = next_matching(&mut s_rx, "frame after bad CRC", |r| is_hb(r, 3, 13)).await;
    assert!(
        skipped.is_empty(),
        "the corrupted frame must not be delivered"
    );

    let st = sh.link_stats(LinkId(0)).unwrap();
    assert_eq!(st.packets_in, 3);
    assert_eq!(st.crc_errors, 1);
    assert!(st.parse_errors >= 1);
    // Everything that was not one of the three frames is garbage (the bad frame included).
    assert_eq!(st.garbage_bytes, (junk.len() + 17 + bad.len()) as u64);
    assert_eq!(st.bytes_in, bytes.len() as u64);
    s.shutdown().await;
}

#[tokio::test]
async fn random_megabyte_does_not_kill_tcp_or_udp_links() {
    let specs = [
        parse_endpoint("tcpin:127.0.0.1:0").unwrap(),
        parse_endpoint("udpin:127.0.0.1:0").unwrap(),
    ];
    let (s, mut s_rx) = Hub::open(config(250), &specs).await.expect("open");
    let sh = s.handle();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let mut blob = vec![0u8; 1 << 20];
    rng.fill_bytes(&mut blob);

    // TCP: the blob in one stream, then 20 heartbeats (420 bytes: more than the longest frame,
    // so a fake header at the end of the junk cannot hold them all back).
    let mut tcp = TcpStream::connect(s.local_addr(LinkId(0)).unwrap())
        .await
        .expect("connect");
    tcp.write_all(&blob).await.expect("write blob");
    for seq in 0..20u8 {
        let f = encode_v2(hdr(5, 1, seq), &hb(77));
        tcp.write_all(&f).await.expect("write heartbeat");
    }
    let (r, _) = next_matching(&mut s_rx, "tcp heartbeat after blob", |r| is_hb(r, 5, 77)).await;
    assert_eq!(r.link, LinkId(0));
    let st = sh.link_stats(LinkId(0)).unwrap();
    assert!(st.garbage_bytes > 900_000, "garbage counted: {st:?}");
    assert!(st.parse_errors > 1000, "bad candidates counted: {st:?}");

    // UDP: the blob as 1 KiB datagrams, then one heartbeat datagram.
    let peer = UdpPeer::new().await;
    let udp_addr = s.local_addr(LinkId(1)).unwrap();
    let mut sent = 0u64;
    for chunk in blob.chunks(1024) {
        // At most 32 KiB in flight, so the socket buffer never overflows.
        wait_until("hub reading", || {
            sh.link_stats(LinkId(1)).unwrap().bytes_in + 32 * 1024 >= sent
        })
        .await;
        peer.send(udp_addr, chunk).await;
        sent += chunk.len() as u64;
    }
    let f = encode_v2(hdr(6, 1, 0), &hb(78));
    peer.send(udp_addr, &f).await;
    let (r, _) = next_matching(&mut s_rx, "udp heartbeat after blob", |r| is_hb(r, 6, 78)).await;
    assert_eq!(r.link, LinkId(1));
    let su = sh.link_stats(LinkId(1)).unwrap();
    assert!(su.garbage_bytes > 900_000, "{su:?}");
    s.shutdown().await;
}

#[tokio::test]
async fn routing_targeted_only_where_seen_broadcast_all_but_source() {
    let specs = [
        parse_endpoint("udpin:127.0.0.1:0").unwrap(),
        parse_endpoint("udpin:127.0.0.1:0").unwrap(),
        parse_endpoint("udpin:127.0.0.1:0").unwrap(),
    ];
    let (hub, mut local) = Hub::open(config(250), &specs).await.expect("open");
    let h = hub.handle();
    let addr: Vec<SocketAddr> = (0..3).map(|i| hub.local_addr(LinkId(i)).unwrap()).collect();
    // Vehicle 1 on link 0, vehicle 2 on link 1, a GCS (255/190) on link 2.
    let mut v1 = UdpPeer::new().await;
    let mut v2 = UdpPeer::new().await;
    let mut gcs = UdpPeer::new().await;
    let hb_of = |sys: u8, comp: u8, mode: u32| encode_v2(hdr(sys, comp, 0), &hb(mode));

    // Each speaks once (a udpin link can only reply to peers it has heard).
    v1.send(addr[0], &hb_of(1, 1, 100)).await;
    next_matching(&mut local, "v1 hb locally", |r| is_hb(r, 1, 100)).await;
    v2.send(addr[1], &hb_of(2, 1, 200)).await;
    let mut at_v1 = v1
        .until("v2 hb at v1", |f| f.header.system == SystemId(2))
        .await;
    gcs.send(addr[2], &hb_of(255, 190, 300)).await;
    at_v1.extend(
        v1.until("gcs hb at v1", |f| f.header.system == SystemId(255))
            .await,
    );
    let seen = v2
        .until("gcs hb at v2", |f| f.header.system == SystemId(255))
        .await;
    assert!(
        seen.iter().all(|f| f.header.system != SystemId(2)),
        "no echo to the source"
    );

    // Broadcast from vehicle 1: reaches links 1 and 2 and the daemon.
    v1.send(addr[0], &hb_of(1, 1, 101)).await;
    let got = v2
        .until("v1 hb at v2", |f| f.header.system == SystemId(1))
        .await;
    assert_eq!(got.len(), 1);
    gcs.until("v1 hb at gcs", |f| f.header.system == SystemId(1))
        .await;
    next_matching(&mut local, "v1 hb locally", |r| is_hb(r, 1, 101)).await;

    // GCS commands vehicle 2: only link 1 gets it. A broadcast marker from the GCS follows;
    // everything before the marker has been routed when the marker arrives.
    let cmd = encode_v2(hdr(255, 190, 1), &command(2, 1));
    gcs.send(addr[2], &cmd).await;
    gcs.send(addr[2], &hb_of(255, 190, 301)).await;
    let is_marker = |f: &hyperpatrol::mavio::Frame| matches!(&f.msg, Some(MavMessage::HEARTBEAT(h)) if h.custom_mode == 301);
    let at_v2 = v2.until("marker at v2", is_marker).await;
    assert!(
        at_v2.iter().any(|f| f.raw[..] == cmd[..]),
        "target got the command"
    );
    let at_v1 = v1.until("marker at v1", is_marker).await;
    assert!(
        at_v1
            .iter()
            .all(|f| !matches!(f.msg, Some(MavMessage::COMMAND_LONG(_)))),
        "vehicle 1 must not see a command for vehicle 2"
    );
    let (_, skipped) = next_matching(&mut local, "marker locally", |r| is_hb(r, 255, 301)).await;
    assert!(
        skipped
            .iter()
            .all(|r| !matches!(r.frame.msg, Some(MavMessage::COMMAND_LONG(_)))),
        "a command for vehicle 2 is not the daemon's"
    );

    // A command for the daemon itself is delivered locally and forwarded nowhere.
    gcs.send(addr[2], &encode_v2(hdr(255, 190, 2), &command(250, 191)))
        .await;
    gcs.send(addr[2], &hb_of(255, 190, 302)).await;
    let (cmd_local, _) = next_matching(&mut local, "own command", |r| {
        matches!(r.frame.msg, Some(MavMessage::COMMAND_LONG(_)))
    })
    .await;
    assert_eq!(cmd_local.link, LinkId(2));
    let marker2 = |f: &hyperpatrol::mavio::Frame| matches!(&f.msg, Some(MavMessage::HEARTBEAT(h)) if h.custom_mode == 302);
    for p in [&mut v1, &mut v2] {
        let seen = p.until("marker 302", marker2).await;
        assert!(seen
            .iter()
            .all(|f| !matches!(f.msg, Some(MavMessage::COMMAND_LONG(_)))));
    }

    // The daemon's own targeted send goes only to the target's link.
    assert_eq!(h.send(&command(1, 1)).expect("routed"), 1);
    let seen = v1
        .until("own command at v1", |f| {
            matches!(f.msg, Some(MavMessage::COMMAND_LONG(_)))
        })
        .await;
    let last = seen.last().unwrap();
    assert_eq!(last.header.system, SystemId(250));
    assert_eq!(last.header.component, ComponentId(191));
    assert!(matches!(
        h.send(&command(42, 1)),
        Err(hyperpatrol::link::LinkError::NoRoute {
            system: SystemId(42),
            ..
        })
    ));
    assert_eq!(h.routes().len(), 3);
    let st = h.stats();
    assert!(st.forwarded >= 7, "{st:?}");
    hub.shutdown().await;
}

#[tokio::test]
async fn signed_link_accepts_only_signed_frames() {
    let spec = SigningSpec {
        key: SigningKey::from_bytes(*b"0123456789abcdef0123456789abcdef"),
        link_id: 3,
        sign_outgoing: true,
        allow_unsigned: false,
    };
    let inp = parse_endpoint("udpin:127.0.0.1:0")
        .unwrap()
        .with_signing(spec.clone());
    let (a, mut a_rx) = Hub::open(config(250), &[inp]).await.expect("open");
    let a_addr = a.local_addr(LinkId(0)).unwrap();
    let out = parse_endpoint(&format!("udpout:127.0.0.1:{}", a_addr.port()))
        .unwrap()
        .with_signing(spec.clone());
    let (b, mut b_rx) = Hub::open(config(251), &[out]).await.expect("open");

    let peer = UdpPeer::new().await;
    peer.send(a_addr, &encode_v2(hdr(7, 1, 0), &hb(1))).await;
    // A frame signed with the key, sent twice: the second copy is a replay.
    let signed = Signer::new(&spec)
        .sign(&encode_v2(hdr(8, 1, 0), &hb(3)))
        .expect("signs");
    peer.send(a_addr, &signed).await;
    peer.send(a_addr, &signed).await;
    b.handle().broadcast(&hb(2)).expect("signed send");
    let (got, skipped) = next_matching(&mut a_rx, "signed heartbeat", |r| is_hb(r, 251, 2)).await;
    assert!(got.frame.signed);
    assert!(
        skipped.iter().all(|r| is_hb(r, 8, 3)) && skipped.len() <= 1,
        "the unsigned frame and the replay must be dropped: {skipped:?}"
    );
    wait_until("refusals counted", || {
        let st = a.handle().link_stats(LinkId(0)).unwrap();
        (st.signature_rejects, st.unsigned_rejects, st.replays) == (2, 1, 1)
    })
    .await;
    // The refusals are reported on STATUSTEXT (signed, so the other hub accepts it).
    let (text, _) = next_matching(&mut b_rx, "signing report", |r| {
        matches!(&r.frame.msg, Some(MavMessage::STATUSTEXT(_)))
    })
    .await;
    let Some(MavMessage::STATUSTEXT(t)) = &text.frame.msg else {
        unreachable!()
    };
    let t = t.text.to_str().expect("ascii");
    assert_eq!(t, "link0 refused 1 unsigned 0 badsig 1 replay");
    assert!(text.frame.signed);
    a.shutdown().await;
    b.shutdown().await;
}

#[tokio::test]
async fn serial_link_over_a_pty() {
    use serialport::SerialPort;
    let (mut master, slave) = serialport::TTYPort::pair().expect("pty pair");
    let path = slave.name().expect("pty name");
    let spec = parse_endpoint(&format!("serial:{path}:57600")).unwrap();
    let (hub, mut rx) = Hub::open(config(250), &[spec]).await.expect("open serial");
    let h = hub.handle();
    wait_until("serial open", || {
        h.link_stats(LinkId(0)).unwrap().peers == 1
    })
    .await;

    let f = encode_v2(hdr(4, 1, 0), &hb(44));
    let mut to_pty = f.to_vec();
    to_pty.extend_from_slice(&[0x00, 0x13, 0x37]); // trailing junk
    use std::io::Write;
    master.write_all(&to_pty).expect("write to pty");
    next_matching(&mut rx, "heartbeat over serial", |r| is_hb(r, 4, 44)).await;

    h.broadcast(&hb(45)).expect("send over serial");
    let got = tokio::task::spawn_blocking(move || {
        use std::io::Read;
        let mut dec = FrameDecoder::new();
        let mut buf = [0u8; 512];
        for _ in 0..200 {
            match master.read(&mut buf) {
                Ok(n) => {
                    dec.push(&buf[..n]);
                    if let Some(f) = dec.next_frame() {
                        return Some(f);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(_) => return None,
            }
        }
        None
    })
    .await
    .expect("reader")
    .expect("a frame from the daemon");
    assert!(matches!(got.msg, Some(MavMessage::HEARTBEAT(ref b)) if b.custom_mode == 45));
    assert_eq!(got.header.system, SystemId(250));
    drop(slave);
    hub.shutdown().await;
}

/// Queues `n` heartbeats on a udpout towards a plain socket and reads datagrams until all
/// `n` frames came: the datagrams' sizes, and the frames' sequence numbers in order.
async fn queued_heartbeats(options: &str, n: u8) -> (Vec<usize>, Vec<u8>, u64) {
    let peer = UdpSocket::bind("127.0.0.1:0").await.expect("bind peer");
    let port = peer.local_addr().expect("addr").port();
    let spec = parse_endpoint(&format!("udpout:127.0.0.1:{port}{options}")).expect("spec");
    let (hub, _rx) = Hub::open(config(251), &[spec]).await.expect("open udpout");
    let h = hub.handle();
    // One turn of this (one-thread) runtime: all are queued before the link task runs.
    for i in 0..n {
        h.broadcast(&hb(u32::from(i))).expect("queued");
    }
    let (mut sizes, mut seqs) = (Vec::new(), Vec::new());
    let mut dec = FrameDecoder::new();
    let mut buf = vec![0u8; 65_536];
    within("every frame", async {
        while seqs.len() < usize::from(n) {
            let (len, _) = peer.recv_from(&mut buf).await.expect("recv");
            sizes.push(len);
            let mut frames = Vec::new();
            dec.decode_datagram(&buf[..len], &mut frames);
            seqs.extend(frames.iter().map(|f| f.header.sequence));
        }
    })
    .await;
    let out = h.link_stats(LinkId(0)).expect("stats").packets_out;
    hub.shutdown().await;
    (sizes, seqs, out)
}

#[tokio::test]
async fn a_pack_link_sends_the_queued_frames_several_to_a_datagram_and_none_split() {
    let (sizes, seqs, out) = queued_heartbeats(",pack=300", 40).await;
    let frame = encode_v2(hdr(251, 191, 0), &hb(0)).len();
    assert_eq!(seqs, (0..40).collect::<Vec<u8>>(), "every frame, in order");
    assert!(
        sizes.iter().all(|&s| s <= 300 && s % frame == 0),
        "{sizes:?}"
    );
    // 14 frames of 21 bytes fit in 300: 40 frames in 3 datagrams.
    assert_eq!(sizes.len(), 40_usize.div_ceil(300 / frame), "{sizes:?}");
    assert_eq!(out, 40, "packets_out counts frames");

    // Without the option, one frame to a datagram, as every MAVLink peer reads them.
    let (sizes, seqs, out) = queued_heartbeats("", 40).await;
    assert_eq!(seqs, (0..40).collect::<Vec<u8>>());
    assert_eq!(sizes, vec![frame; 40]);
    assert_eq!(out, 40);
}

#[tokio::test]
async fn bad_endpoints_fail_clearly_at_open() {
    let err = Hub::open(
        config(250),
        &[parse_endpoint("serial:/nonexistent/tty:57600").unwrap()],
    )
    .await
    .expect_err("no such device");
    assert!(err.to_string().contains("/nonexistent/tty"), "{err}");
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let port = taken.local_addr().unwrap().port();
    let err = Hub::open(
        config(250),
        &[parse_endpoint(&format!("udpin:127.0.0.1:{port}")).unwrap()],
    )
    .await
    .expect_err("port in use");
    assert!(
        matches!(err, hyperpatrol::link::LinkError::Bind { .. }),
        "{err}"
    );
}
