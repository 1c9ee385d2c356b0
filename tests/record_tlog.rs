//! The `.tlog` format, byte for byte, and the hub recording all traffic into it.

use std::path::PathBuf;
use std::time::Duration;

use hyperpatrol::link::{parse_endpoint, Hub, HubConfig, LinkId};
use hyperpatrol::mavio::dialect::{
    MavAutopilot, MavFrame, MavModeFlag, MavState, MavType, PositionTargetTypemask, HEARTBEAT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use hyperpatrol::mavio::{encode_v1, encode_v2, ComponentId, FrameHeader, MavMessage, SystemId};
use hyperpatrol::record::{read_tlog, TlogRecorder, TlogWriter};

fn temp_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hp-tlog-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(format!("{name}.tlog"))
}

fn hdr(system: u8, component: u8, sequence: u8) -> FrameHeader {
    FrameHeader {
        system: SystemId(system),
        component: ComponentId(component),
        sequence,
    }
}

fn heartbeat(mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn setpoint(x: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 12_345,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        x,
        y: -2.5,
        z: -30.0,
        vx: 1.0,
        vy: 0.5,
        vz: 0.0,
        afx: 0.1,
        afy: 0.0,
        afz: 0.0,
        yaw: 1.2,
        yaw_rate: 0.0,
    })
}

#[test]
fn tlog_bytes_are_exactly_timestamp_then_frame() {
    let path = temp_path("exact");
    let f1 = encode_v2(hdr(250, 191, 0), &heartbeat(0));
    let f2 = encode_v1(hdr(1, 1, 9), &heartbeat(5)).expect("v1");
    {
        let mut w = TlogWriter::create(&path).expect("create");
        w.write(1_700_000_000_000_001, &f1).expect("write");
        w.write(1_700_000_000_000_002, &f2).expect("write");
        w.flush().expect("flush");
    }
    let bytes = std::fs::read(&path).expect("read");
    let mut expect = Vec::new();
    expect.extend_from_slice(&1_700_000_000_000_001u64.to_be_bytes());
    expect.extend_from_slice(&f1);
    expect.extend_from_slice(&1_700_000_000_000_002u64.to_be_bytes());
    expect.extend_from_slice(&f2);
    assert_eq!(bytes, expect);
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}

#[test]
fn tlog_round_trip_known_messages() {
    let path = temp_path("roundtrip");
    let msgs: Vec<MavMessage> = (0..20)
        .map(|i| {
            if i % 3 == 0 {
                heartbeat(i)
            } else {
                setpoint(i as f32 * 0.5)
            }
        })
        .collect();
    let base = 1_765_000_000_000_000u64;
    {
        let mut w = TlogWriter::create(&path).expect("create");
        for (i, m) in msgs.iter().enumerate() {
            let raw = encode_v2(hdr(250, 191, i as u8), m);
            // One timestamp goes backwards: the writer keeps the file monotonic.
            let ts = if i == 10 {
                base
            } else {
                base + 1000 * i as u64
            };
            w.write(ts, &raw).expect("write");
        }
    }
    let entries = read_tlog(&path).expect("read back");
    assert_eq!(entries.len(), msgs.len());
    for w in entries.windows(2) {
        assert!(w[0].timestamp_us <= w[1].timestamp_us, "monotonic");
    }
    assert_eq!(entries[0].timestamp_us, base);
    assert_eq!(entries[10].timestamp_us, entries[9].timestamp_us);
    for (i, (e, m)) in entries.iter().zip(&msgs).enumerate() {
        assert_eq!(e.frame.header, hdr(250, 191, i as u8));
        let got = e.frame.msg.as_ref().expect("known message parses");
        assert_eq!(got, m);
    }
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}

#[tokio::test]
async fn hub_records_incoming_and_own_outgoing_traffic() {
    let path = temp_path("hub");
    let recorder = TlogRecorder::create(&path).expect("recorder");
    let mut cfg = HubConfig::new(SystemId(250));
    cfg.tlog = Some(recorder.sink());
    let (hub, mut rx) = Hub::open(cfg, &[parse_endpoint("udpin:127.0.0.1:0").unwrap()])
        .await
        .expect("open");
    let addr = hub.local_addr(LinkId(0)).unwrap();
    let peer = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let incoming = encode_v2(hdr(1, 1, 0), &heartbeat(4));
    peer.send_to(&incoming, addr).await.unwrap();
    let got = tokio::time::timeout(Duration::from_secs(20), rx.recv())
        .await
        .expect("in time")
        .expect("frame");
    assert_eq!(&got.frame.raw[..], &incoming[..]);
    let sent = hub
        .handle()
        .send(&setpoint(3.0))
        .expect("routed to vehicle 1");
    assert_eq!(sent, 1);
    let mut buf = [0u8; 512];
    let (n, _) = tokio::time::timeout(Duration::from_secs(20), peer.recv_from(&mut buf))
        .await
        .expect("in time")
        .expect("datagram");
    hub.shutdown().await;
    let summary = recorder.finish().await.expect("finish");
    assert_eq!(summary.frames, 2);
    assert_eq!(summary.dropped, 0);

    let entries = read_tlog(&path).expect("read");
    assert_eq!(entries.len(), 2);
    assert_eq!(&entries[0].frame.raw[..], &incoming[..]);
    assert_eq!(
        &entries[1].frame.raw[..],
        &buf[..n],
        "own frame recorded as sent"
    );
    assert!(entries[0].timestamp_us <= entries[1].timestamp_us);
    // Timestamps are wall-clock microseconds (after 2020-01-01).
    assert!(entries[0].timestamp_us > 1_577_836_800_000_000);
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}
