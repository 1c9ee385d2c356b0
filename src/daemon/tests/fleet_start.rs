//! A start for the whole fleet is carried out for every vehicle or refused with the reason,
//! never for whichever vehicles happened to be ready (issue 20: a start for all sent while
//! one of two vehicles was still 6 ms from discovery started only the first).

use super::*;

fn statustexts(msgs: &[MavMessage]) -> Vec<String> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(s) => Some(
                String::from_utf8_lossy(s.text.as_ref())
                    .trim_end_matches('\0')
                    .to_string(),
            ),
            _ => None,
        })
        .collect()
}

/// Feeds the given vehicles' telemetry for `n` steps of 50 ms.
fn feed(f: &mut Fleet, vs: &mut [&mut Vehicle], wall: &mut Duration, n: usize) {
    for _ in 0..n {
        *wall += Duration::from_millis(50);
        for v in vs.iter_mut() {
            v.feed(f, *wall);
        }
        f.tick(*wall);
    }
}

/// A MISSION_START for all at `wall`: the ACK's result, the daemon's texts, all it sent.
fn start_all(f: &mut Fleet, wall: Duration) -> (mav::MavResult, Vec<String>, Vec<MavMessage>) {
    let start = mav::MavCmd::MAV_CMD_MISSION_START;
    let _ = sends(f);
    f.handle_message(wall, &command(start, 0.0, 0.0, DAEMON_COMPONENT.0));
    let got = sends(f);
    let acks = acks(&got);
    assert_eq!(acks.len(), 1, "one ACK: {acks:?}");
    assert_eq!(acks[0].0, start);
    (acks[0].1, statustexts(&got), got)
}

const REJECTED: mav::MavResult = mav::MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
const ACCEPTED: mav::MavResult = mav::MavResult::MAV_RESULT_ACCEPTED;

fn state(f: &Fleet, id: u8) -> Option<State> {
    f.vehicle(SystemId(id)).map(|v| v.state())
}

#[test]
fn a_start_for_all_waits_for_every_vehicle_and_names_the_missing_ones() {
    let mut f = fleet(&[1, 2, 3], None);
    let (mut v1, mut v2, mut v3) = (Vehicle::new(1), Vehicle::new(2), Vehicle::new(3));
    let mut wall = Duration::from_secs(2);
    // Vehicle 1 is discovered; 2 and 3 are not heard yet.
    feed(&mut f, &mut [&mut v1], &mut wall, 10);
    assert_eq!(state(&f, 1), Some(State::Ready));
    let (result, texts, got) = start_all(&mut f, wall);
    assert_eq!(result, REJECTED);
    assert!(
        texts
            .iter()
            .any(|t| t == "start for all refused: waiting for V2, V3"),
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|t| t.starts_with("V2 not discovered")),
        "{texts:?}"
    );
    // Nobody was started, not even the vehicle that was ready.
    assert_eq!(state(&f, 1), Some(State::Ready));
    assert!(!got.iter().any(|m| matches!(m, MavMessage::COMMAND_LONG(_))));

    // Vehicle 2 shows up: still one missing.
    feed(&mut f, &mut [&mut v1, &mut v2], &mut wall, 10);
    let (result, texts, _) = start_all(&mut f, wall);
    assert_eq!(result, REJECTED);
    assert!(texts
        .iter()
        .any(|t| t == "start for all refused: waiting for V3"));
    assert_eq!(state(&f, 2), Some(State::Ready));

    // All three: the start is carried out for all.
    feed(&mut f, &mut [&mut v1, &mut v2, &mut v3], &mut wall, 10);
    assert_eq!(start_all(&mut f, wall).0, ACCEPTED);
    for id in [1, 2, 3] {
        assert_eq!(state(&f, id), Some(State::PreStream), "vehicle {id}");
    }
}

#[test]
fn a_start_for_one_vehicle_stays_possible_while_others_are_missing() {
    let mut f = fleet(&[1, 2], None);
    let start = mav::MavCmd::MAV_CMD_MISSION_START;
    let mut v1 = Vehicle::new(1);
    let mut wall = Duration::from_secs(2);
    feed(&mut f, &mut [&mut v1], &mut wall, 10);
    let _ = sends(&mut f);
    f.handle_message(wall, &command(start, 1.0, 0.0, DAEMON_COMPONENT.0));
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(start, mav::MavResult::MAV_RESULT_ACCEPTED)]
    );
    assert_eq!(state(&f, 1), Some(State::PreStream));
    assert_eq!(state(&f, 2), Some(State::Discovering));
}

#[test]
fn an_autostart_starts_every_vehicle_together_once_all_are_ready() {
    let comp = DaemonComponent::new(DEFAULT_DAEMON_SYSID, DAEMON_COMPONENT, settings());
    let mut f = match Fleet::new(comp, vec![vehicle(1), vehicle(2)], None, true) {
        Ok(f) => f,
        Err(e) => panic!("fleet: {e}"),
    };
    let (mut v1, mut v2) = (Vehicle::new(1), Vehicle::new(2));
    let mut wall = Duration::from_secs(2);
    feed(&mut f, &mut [&mut v1], &mut wall, 20);
    // Vehicle 1 alone is ready: the autostart waits rather than start half the fleet.
    assert_eq!(state(&f, 1), Some(State::Ready));
    feed(&mut f, &mut [&mut v1, &mut v2], &mut wall, 7);
    assert_ne!(state(&f, 1), Some(State::Ready));
    assert_ne!(state(&f, 2), Some(State::Ready));
    assert_eq!(state(&f, 1), state(&f, 2));
}

/// SYSTEM_TIME of vehicle `v` at its current boot clock: its GPS time is known.
fn gps_time(f: &mut Fleet, v: &Vehicle, wall: Duration) {
    f.handle_message(
        wall,
        &Incoming {
            sysid: SystemId(v.id),
            compid: ComponentId(1),
            msg: MavMessage::SYSTEM_TIME(mav::SYSTEM_TIME_DATA {
                time_unix_usec: 1_797_465_600_000_000 + u64::from(v.boot_ms) * 1000,
                time_boot_ms: v.boot_ms,
            }),
        },
    );
}

#[test]
fn a_common_start_for_all_waits_for_every_vehicles_gps_time() {
    let mut f = fleet(&[1, 2], None);
    let (mut v1, mut v2) = (Vehicle::new(1), Vehicle::new(2));
    let mut wall = Duration::from_secs(2);
    feed(&mut f, &mut [&mut v1, &mut v2], &mut wall, 10);
    gps_time(&mut f, &v1, wall);
    // HP_START_TOW two minutes ahead of vehicle 1's GPS time.
    let tow = crate::vehicle::gps_time::tow_of_unix(1_797_465_600.0 + f64::from(v1.boot_ms) / 1e3);
    f.handle_message(
        wall,
        &from_gcs(MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
            param_value: (tow + 120.0).round() as f32,
            target_system: DEFAULT_DAEMON_SYSID.0,
            target_component: DAEMON_COMPONENT.0,
            param_id: "HP_START_TOW".into(),
            param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
        })),
    );
    assert!(f.component().settings().start_tow.is_some());
    let (result, texts, _) = start_all(&mut f, wall);
    assert_eq!(result, REJECTED);
    assert!(
        texts.iter().any(|t| t.starts_with("V2 no GPS time")),
        "{texts:?}"
    );
    assert_eq!(state(&f, 1), Some(State::Ready));
    // Vehicle 2's GPS time arrives: the common start is taken by both.
    gps_time(&mut f, &v2, wall);
    assert_eq!(start_all(&mut f, wall).0, ACCEPTED);
    assert_eq!(state(&f, 1), Some(State::PreStream));
    assert_eq!(state(&f, 2), Some(State::PreStream));
}
