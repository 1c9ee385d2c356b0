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

/// Reads a tlog the way pymavlink's `mavlogfile` does (8 bytes of time from the file, then the
/// parser asks for `bytes_needed()` bytes at a time, starting from the previous frame's header
/// and CRC length) and returns the frames it separated, or the entry where it lost step (bytes
/// of the next entry read into a frame).
fn pymavlink_framing(bytes: &[u8]) -> Result<Vec<Vec<u8>>, usize> {
    let mut pos = 0;
    let mut expected: usize = 8; // HEADER_LEN_V1 + 2
    let mut frames = Vec::new();
    while pos + 8 <= bytes.len() {
        pos += 8;
        let mut buf: Vec<u8> = Vec::new();
        loop {
            let need = expected.saturating_sub(buf.len()).max(1);
            let end = (pos + need).min(bytes.len());
            if end == pos {
                return Err(frames.len());
            }
            buf.extend_from_slice(&bytes[pos..end]);
            pos = end;
            let header = if buf[0] == 0xFD { 10 } else { 6 };
            if buf.len() >= 3 {
                let sig = if buf[0] == 0xFD && buf[2] & 1 != 0 {
                    13
                } else {
                    0
                };
                expected = usize::from(buf[1]) + sig + header + 2;
            }
            if buf.len() >= expected {
                if buf.len() != expected {
                    return Err(frames.len());
                }
                expected = header + 2;
                frames.push(buf);
                break;
            }
        }
    }
    Ok(frames)
}

fn param_request_list() -> MavMessage {
    MavMessage::PARAM_REQUEST_LIST(hyperpatrol::mavio::dialect::PARAM_REQUEST_LIST_DATA {
        target_system: 250,
        target_component: 191,
    })
}

#[test]
fn tlog_leaves_out_frames_a_reader_cannot_frame() {
    let good = encode_v2(hdr(1, 1, 3), &setpoint(1.0));
    let mut unknown_id = good.to_vec();
    unknown_id[7] = 0x10; // message id 0x2710 (no such message), CRC unchanged
    unknown_id[8] = 0x27;
    let mut bad_crc = good.to_vec();
    let n = bad_crc.len();
    bad_crc[n - 1] ^= 0xFF;
    let cut = good[..good.len() - 4].to_vec();
    let mut bad_flags = good.to_vec();
    bad_flags[2] = 0x02;
    let junk = vec![0xFD, 0x05, 0x00, 0x01, 0x02];
    let mut w = TlogWriter::new(Vec::new());
    for raw in [
        &good[..],
        &unknown_id,
        &bad_crc,
        &cut,
        &bad_flags,
        &junk,
        &[],
        &good[..],
    ] {
        w.write(1_765_000_000_000_000, raw).expect("write");
    }
    assert_eq!((w.frames(), w.skipped()), (2, 6));
    let bytes = w.into_inner().expect("bytes");
    assert_eq!(bytes.len(), 2 * (8 + good.len()));
    let frames = pymavlink_framing(&bytes).expect("in step");
    assert_eq!(frames, vec![good.to_vec(), good.to_vec()]);
}

#[test]
fn short_mavlink1_frames_are_recorded_as_mavlink2() {
    // PARAM_REQUEST_LIST in MAVLink 1 is 10 bytes; after a MAVLink 2 frame pymavlink reads 12.
    let v2 = encode_v2(hdr(250, 191, 0), &heartbeat(0));
    let v1 = encode_v1(hdr(255, 190, 77), &param_request_list()).expect("v1");
    assert_eq!(v1.len(), 10);
    let mut w = TlogWriter::new(Vec::new());
    for raw in [&v2, &v1, &v2] {
        w.write(1_765_000_000_000_000, raw).expect("write");
    }
    let bytes = w.into_inner().expect("bytes");
    let frames = pymavlink_framing(&bytes).expect("in step");
    assert_eq!(frames.len(), 3);
    assert_eq!(frames[1][0], 0xFD, "rewritten as MAVLink 2");
    // Our reader (and so pymavlink) sees the same sender, sequence and message.
    let path = temp_path("shortv1");
    std::fs::write(&path, &bytes).expect("write");
    let entries = read_tlog(&path).expect("valid");
    assert_eq!(entries[1].frame.header, hdr(255, 190, 77));
    assert_eq!(entries[1].frame.msg, Some(param_request_list()));
    // The same bytes unconverted make the pymavlink framing lose step: what this guards.
    let mut raw = Vec::new();
    for f in [&v2, &v1, &v2] {
        raw.extend_from_slice(&1_765_000_000_000_000u64.to_be_bytes());
        raw.extend_from_slice(f);
    }
    assert_eq!(pymavlink_framing(&raw), Err(1));
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}

#[tokio::test]
async fn hub_tlog_stays_in_step_after_hostile_datagrams() {
    let path = temp_path("hostile");
    let recorder = TlogRecorder::create(&path).expect("recorder");
    let mut cfg = HubConfig::new(SystemId(250));
    cfg.tlog = Some(recorder.sink());
    let (hub, mut rx) = Hub::open(cfg, &[parse_endpoint("udpin:127.0.0.1:0").unwrap()])
        .await
        .expect("open");
    let addr = hub.local_addr(LinkId(0)).unwrap();
    let peer = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let hb = encode_v2(hdr(1, 1, 0), &heartbeat(4));
    let short_v1 = encode_v1(hdr(255, 190, 1), &param_request_list()).expect("v1");
    // What the router forwards but a reader cannot frame: unknown ids (a whole datagram, so
    // the framer accepts them raw), in MAVLink 1 and 2, of every length.
    let v1_unknown = (200..=255u8)
        .find(|&id| !hyperpatrol::mavio::is_known(u32::from(id)))
        .expect("an unused MAVLink 1 id");
    let mut hostile: Vec<Vec<u8>> = Vec::new();
    for len in [0u8, 1, 2, 3, 40, 255] {
        let mut v1 = vec![0xFE, len, 0, 9, 9, v1_unknown];
        v1.resize(6 + usize::from(len) + 2, 0xAB);
        hostile.push(v1);
        let mut v2 = vec![0xFD, len, 0, 0, 0, 9, 9, 0x10, 0x27, 0x00];
        v2.resize(10 + usize::from(len) + 2, 0xCD);
        hostile.push(v2);
    }
    let mut sent_valid = 0;
    for (i, h) in hostile.iter().enumerate() {
        peer.send_to(h, addr).await.unwrap();
        let valid = if i % 2 == 0 { &hb } else { &short_v1 };
        peer.send_to(valid, addr).await.unwrap();
        sent_valid += 1;
    }
    let mut valid_seen = 0;
    while valid_seen < sent_valid {
        let got = tokio::time::timeout(Duration::from_secs(20), rx.recv())
            .await
            .expect("in time")
            .expect("frame");
        if got.frame.msg.is_some() {
            valid_seen += 1;
        }
    }
    hub.shutdown().await;
    let summary = recorder.finish().await.expect("finish");
    assert_eq!(summary.frames, sent_valid);
    assert_eq!(summary.skipped, hostile.len() as u64);
    let bytes = std::fs::read(&path).expect("read");
    let frames = pymavlink_framing(&bytes).expect("in step");
    assert_eq!(frames.len() as u64, sent_valid);
    let entries = read_tlog(&path).expect("every entry valid");
    assert!(entries.iter().all(|e| e.frame.msg.is_some()));
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}

#[tokio::test]
async fn recorder_stops_at_its_size_cap_and_says_so() {
    let path = temp_path("cap");
    let frame = encode_v2(hdr(1, 1, 0), &setpoint(2.0));
    let entry = 8 + frame.len() as u64;
    let cap = 10 * entry + 4;
    let recorder = TlogRecorder::create_capped(&path, cap).expect("recorder");
    let sink = recorder.sink();
    for _ in 0..25 {
        sink.record(&frame);
    }
    // The recorder thread polls: wait until it has seen the frames.
    let t0 = std::time::Instant::now();
    while sink.failed().is_none() && t0.elapsed() < Duration::from_secs(20) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let why = sink.failed().expect("the cap is reported");
    assert!(why.contains("size cap"), "{why}");
    let summary = recorder.finish().await.expect("a cap is not an error");
    assert_eq!(summary.frames, 10);
    let size = std::fs::metadata(&path).expect("file").len();
    assert!(size <= cap, "{size} > {cap}");
    assert_eq!(read_tlog(&path).expect("clean").len(), 10);
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}
