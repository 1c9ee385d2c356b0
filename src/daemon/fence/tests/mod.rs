//! The fence protocol through `DaemonComponent::handle_at`, as a GCS drives it.

use super::*;
use crate::daemon::component::{DaemonComponent, DAEMON_COMPONENT, DEFAULT_DAEMON_SYSID};
use crate::daemon::params::{Settings, YawMode};
use crate::vehicle::{ComponentId, SystemId};

const GCS: Requester = (SystemId(255), ComponentId(190));
const FENCE: Type = Type::MAV_MISSION_TYPE_FENCE;
const CIRCLE: MavCmd = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
const VERTEX: MavCmd = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION;
const ENU: MavFrame = MavFrame::MAV_FRAME_LOCAL_ENU;

fn component(origin: Origin) -> DaemonComponent {
    let settings = Settings {
        scale: 10.0,
        speed: 5.0,
        rate_hz: 20.0,
        yaw_mode: YawMode::FaceAxis,
        start_tow: None,
        feedforward: true,
    };
    DaemonComponent::new(DEFAULT_DAEMON_SYSID, DAEMON_COMPONENT, settings).with_origin(origin)
}

fn global_origin() -> Origin {
    Origin::Global(GeoPoint::new(47.0, 8.0, 400.0))
}

/// An item for the daemon; `x`, `y` as sent (m × 1e4 or deg × 1e7).
fn item(seq: u16, command: MavCmd, frame: MavFrame, x: i32, y: i32, p: [f32; 3]) -> Item {
    Item {
        param1: p[0],
        param3: p[1],
        param4: p[2],
        x,
        y,
        seq,
        command,
        target_system: DEFAULT_DAEMON_SYSID.0,
        target_component: DAEMON_COMPONENT.0,
        frame,
        mission_type: FENCE,
        ..Default::default()
    }
}

fn m(v: f64) -> i32 {
    (v * 1e4).round() as i32
}

fn circle(seq: u16, x: f64, y: f64, r: f32) -> Item {
    item(seq, CIRCLE, ENU, m(x), m(y), [r, 0.0, 0.0])
}

fn vertex(seq: u16, n: f32, x: f64, y: f64) -> Item {
    item(seq, VERTEX, ENU, m(x), m(y), [n, 0.0, 0.0])
}

fn count(n: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(mav::MISSION_COUNT_DATA {
        count: n,
        target_system: DEFAULT_DAEMON_SYSID.0,
        target_component: DAEMON_COMPONENT.0,
        mission_type: FENCE,
        ..Default::default()
    })
}

fn acks(out: &[ComponentAction]) -> Vec<(u8, u8, Res, Type)> {
    out.iter()
        .filter_map(|a| match a {
            ComponentAction::Reply(MavMessage::MISSION_ACK(a)) => Some((
                a.target_system,
                a.target_component,
                a.mavtype,
                a.mission_type,
            )),
            _ => None,
        })
        .collect()
}

fn results(out: &[ComponentAction]) -> Vec<Res> {
    acks(out).into_iter().map(|a| a.2).collect()
}

fn requests(out: &[ComponentAction]) -> Vec<u16> {
    out.iter()
        .filter_map(|a| match a {
            ComponentAction::Reply(MavMessage::MISSION_REQUEST_INT(r)) => {
                assert_eq!((r.target_system, r.target_component), (255, 190));
                assert_eq!(r.mission_type, FENCE);
                Some(r.seq)
            }
            _ => None,
        })
        .collect()
}

fn new_set(out: &[ComponentAction]) -> Option<Vec<Keepout>> {
    out.iter().find_map(|a| match a {
        ComponentAction::Keepouts(k) => Some(k.clone()),
        _ => None,
    })
}

/// Uploads `items` as a GCS would, each answering the daemon's request; the actions of the
/// last message. Panics if the daemon requests anything but the next item before the end.
fn upload(c: &mut DaemonComponent, items: &[Item]) -> Vec<ComponentAction> {
    let mut out = c.handle_at(0.0, GCS, &count(items.len() as u16));
    for (i, it) in items.iter().enumerate() {
        if requests(&out) != vec![i as u16] {
            return out; // refused (or a protocol error the caller checks)
        }
        out = c.handle_at(
            0.1 * (i + 1) as f64,
            GCS,
            &MavMessage::MISSION_ITEM_INT(it.clone()),
        );
    }
    out
}

fn square() -> [Item; 4] {
    [
        vertex(1, 4.0, 20.0, 20.0),
        vertex(2, 4.0, 30.0, 20.0),
        vertex(3, 4.0, 30.0, 30.5),
        vertex(4, 4.0, 20.0, 30.5),
    ]
}

/// A circle and a 4-vertex polygon in LOCAL_ENU: each item requested in turn, the ACK, and
/// the shapes with their numbers, names and margin.
#[test]
fn upload_of_a_circle_and_a_polygon() {
    let mut c = component(Origin::Local);
    let mut first = item(0, CIRCLE, ENU, m(10.0), m(-5.25), [3.5, 0.0, 40.0]);
    first.param3 = 1.5;
    let mut items = vec![first];
    items.extend(square());
    let out = upload(&mut c, &items);
    assert_eq!(
        acks(&out),
        vec![(255, 190, Res::MAV_MISSION_ACCEPTED, FENCE)]
    );
    let zones = new_set(&out).expect("a new set");
    let expected = vec![
        Keepout {
            name: "fence circle 0".into(),
            shape: Shape::Cylinder {
                centre: Vector2::new(10.0, -5.25),
                radius: 3.5,
                z_lo: 1.5,
                z_hi: 40.0,
            },
            margin: DEFAULT_MARGIN,
        },
        Keepout {
            name: "fence polygon 1".into(),
            shape: Shape::Prism {
                vertices: vec![
                    Vector2::new(20.0, 20.0),
                    Vector2::new(30.0, 20.0),
                    Vector2::new(30.0, 30.5),
                    Vector2::new(20.0, 30.5),
                ],
                z_lo: WHOLE_HEIGHT[0],
                z_hi: WHOLE_HEIGHT[1],
            },
            margin: DEFAULT_MARGIN,
        },
    ];
    assert_eq!(zones, expected);
    assert_eq!(c.fence().keepouts(), expected.as_slice());
    assert!(!c.fence().uploading());
}

/// LOCAL_NED items are the mission frame with north first.
#[test]
fn local_ned_swaps_the_axes() {
    let mut c = component(Origin::Local);
    let it = item(
        0,
        CIRCLE,
        MavFrame::MAV_FRAME_LOCAL_NED,
        m(12.0),
        m(-3.0),
        [2.0, 0.0, 0.0],
    );
    let zones = new_set(&upload(&mut c, &[it])).expect("accepted");
    let Shape::Cylinder { centre, .. } = &zones[0].shape else {
        panic!("{zones:?}");
    };
    assert_eq!(*centre, Vector2::new(-3.0, 12.0));
}

/// A circle 100 m due north and one 70 m east of a global origin (lat/lon from the
/// meridian and prime-vertical radii, not from the conversion under test) land within 0.1 m.
#[test]
#[allow(deprecated)]
fn global_circle_lands_at_its_mission_frame_position() {
    let mut c = component(global_origin());
    let (mr, nr) = crate::geo::radii(47f64.to_radians());
    let north = GeoPoint::new(47.0 + (100.0 / mr).to_degrees(), 8.0, 0.0);
    let east = GeoPoint::new(
        47.0,
        8.0 + (70.0 / (nr * 47f64.to_radians().cos())).to_degrees(),
        0.0,
    );
    let (la, lo) = north.to_deg_e7();
    let (lb, lob) = east.to_deg_e7();
    let items = [
        item(
            0,
            CIRCLE,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            la,
            lo,
            [5.0, 0.0, 0.0],
        ),
        item(
            1,
            CIRCLE,
            MavFrame::MAV_FRAME_GLOBAL,
            lb,
            lob,
            [5.0, 0.0, 0.0],
        ),
    ];
    let zones = new_set(&upload(&mut c, &items)).expect("accepted");
    let centres: Vec<Vector2<f64>> = zones
        .iter()
        .filter_map(|z| match &z.shape {
            Shape::Cylinder { centre, .. } => Some(*centre),
            _ => None,
        })
        .collect();
    assert!(
        (centres[0] - Vector2::new(0.0, 100.0)).norm() < 0.1,
        "{centres:?}"
    );
    assert!(
        (centres[1] - Vector2::new(70.0, 0.0)).norm() < 0.1,
        "{centres:?}"
    );
}

fn initial(c: &mut DaemonComponent) -> Vec<Keepout> {
    let zones = new_set(&upload(c, &[circle(0, 1.0, 2.0, 3.0)])).expect("initial set");
    assert_eq!(zones.len(), 1);
    zones
}

/// Uploads `items` over an accepted set: the final ACK's result, checking that the upload is
/// over, nothing new is in force, and a STATUSTEXT says why.
fn refused(origin: Origin, items: &[Item]) -> Res {
    let mut c = component(origin);
    let before = initial(&mut c);
    let out = upload(&mut c, items);
    assert_eq!(new_set(&out), None, "{out:?}");
    assert_eq!(c.fence().keepouts(), before.as_slice());
    assert!(!c.fence().uploading());
    assert!(
        out.iter()
            .any(|a| matches!(a, ComponentAction::Reply(MavMessage::STATUSTEXT(_)))),
        "{out:?}"
    );
    let r = results(&out);
    assert_eq!(r.len(), 1, "{out:?}");
    r[0]
}

#[test]
fn global_frame_on_a_local_mission_is_refused() {
    let it = item(
        0,
        CIRCLE,
        MavFrame::MAV_FRAME_GLOBAL,
        470_000_000,
        80_000_000,
        [5.0, 0.0, 0.0],
    );
    assert_eq!(
        refused(Origin::Local, &[it]),
        Res::MAV_MISSION_UNSUPPORTED_FRAME
    );
}

#[test]
fn refusals_give_their_result_and_keep_the_old_set() {
    use Res::*;
    let with = |mut it: Item, f: &dyn Fn(&mut Item)| {
        f(&mut it);
        it
    };
    let c0 = circle(0, 0.0, 0.0, 5.0);
    let sq = square().map(|mut v| {
        v.seq -= 1;
        v
    });
    let cases: Vec<(&str, Vec<Item>, Res)> = vec![
        (
            "inclusion circle",
            vec![with(c0.clone(), &|i| {
                i.command = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
            })],
            MAV_MISSION_UNSUPPORTED,
        ),
        (
            "inclusion vertex",
            vec![with(sq[0].clone(), &|i| {
                i.command = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            })],
            MAV_MISSION_UNSUPPORTED,
        ),
        (
            "return point",
            vec![with(c0.clone(), &|i| {
                i.command = MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT
            })],
            MAV_MISSION_UNSUPPORTED,
        ),
        (
            "waypoint, odd frame",
            vec![with(c0.clone(), &|i| {
                i.command = MavCmd::MAV_CMD_NAV_WAYPOINT;
                i.frame = MavFrame::MAV_FRAME_BODY_FRD
            })],
            MAV_MISSION_UNSUPPORTED,
        ),
        (
            "body frame",
            vec![with(c0.clone(), &|i| {
                i.frame = MavFrame::MAV_FRAME_BODY_FRD
            })],
            MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        (
            "radius 0",
            vec![with(c0.clone(), &|i| i.param1 = 0.0)],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "radius < 0",
            vec![with(c0.clone(), &|i| i.param1 = -2.0)],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "radius NaN",
            vec![with(c0.clone(), &|i| i.param1 = f32::NAN)],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "radius 20 km",
            vec![with(c0.clone(), &|i| i.param1 = 20_000.0)],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "heights reversed",
            vec![with(c0.clone(), &|i| {
                i.param3 = 5.0;
                i.param4 = 3.0
            })],
            MAV_MISSION_INVALID_PARAM4,
        ),
        (
            "z_lo NaN",
            vec![with(c0.clone(), &|i| {
                i.param3 = f32::NAN;
                i.param4 = 3.0
            })],
            MAV_MISSION_INVALID_PARAM3,
        ),
        (
            "z_hi infinite",
            vec![with(c0.clone(), &|i| {
                i.param3 = 1.0;
                i.param4 = f32::INFINITY
            })],
            MAV_MISSION_INVALID_PARAM4,
        ),
        (
            "2 vertices",
            vec![vertex(0, 2.0, 0.0, 0.0), vertex(1, 2.0, 1.0, 0.0)],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "3.5 vertices",
            vec![
                vertex(0, 3.5, 0.0, 0.0),
                vertex(1, 3.5, 1.0, 0.0),
                vertex(2, 3.5, 1.0, 1.0),
            ],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "polygon past the end",
            sq[..3].to_vec(),
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "polygon cut by a circle",
            vec![
                sq[0].clone(),
                sq[1].clone(),
                circle(2, 0.0, 0.0, 1.0),
                sq[3].clone(),
            ],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "vertex counts differ",
            vec![
                sq[0].clone(),
                with(sq[1].clone(), &|i| i.param1 = 3.0),
                sq[2].clone(),
                sq[3].clone(),
            ],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "vertex heights differ",
            vec![
                sq[0].clone(),
                with(sq[1].clone(), &|i| {
                    i.param3 = 1.0;
                    i.param4 = 9.0
                }),
                sq[2].clone(),
                sq[3].clone(),
            ],
            MAV_MISSION_INVALID_PARAM3,
        ),
        (
            "bow tie",
            vec![
                vertex(0, 4.0, 0.0, 0.0),
                vertex(1, 4.0, 10.0, 10.0),
                vertex(2, 4.0, 10.0, 0.0),
                vertex(3, 4.0, 0.0, 10.0),
            ],
            MAV_MISSION_INVALID,
        ),
    ];
    for (what, items, expected) in cases {
        assert_eq!(refused(Origin::Local, &items), expected, "{what}");
    }
    let lat = item(
        0,
        CIRCLE,
        MavFrame::MAV_FRAME_GLOBAL,
        950_000_000,
        0,
        [5.0, 0.0, 0.0],
    );
    assert_eq!(
        refused(global_origin(), &[lat]),
        MAV_MISSION_INVALID_PARAM5_X
    );
    let lon = item(
        0,
        CIRCLE,
        MavFrame::MAV_FRAME_GLOBAL,
        0,
        -1_850_000_000,
        [5.0, 0.0, 0.0],
    );
    assert_eq!(
        refused(global_origin(), &[lon]),
        MAV_MISSION_INVALID_PARAM6_Y
    );
    let many: Vec<Item> = (0..=MAX_ITEMS).map(|i| circle(i, 0.0, 0.0, 1.0)).collect();
    assert_eq!(refused(Origin::Local, &many), MAV_MISSION_NO_SPACE);
}

fn clear_all(t: Type) -> MavMessage {
    MavMessage::MISSION_CLEAR_ALL(mav::MISSION_CLEAR_ALL_DATA {
        target_system: DEFAULT_DAEMON_SYSID.0,
        target_component: DAEMON_COMPONENT.0,
        mission_type: t,
    })
}

/// A count of 0 and MISSION_CLEAR_ALL (fence, or all types) empty the set; clearing the
/// mission (which the daemon does not store) is unsupported and keeps the fence.
#[test]
fn clear_by_count_zero_or_clear_all() {
    for clear in [
        count(0),
        clear_all(FENCE),
        clear_all(Type::MAV_MISSION_TYPE_ALL),
    ] {
        let mut c = component(Origin::Local);
        initial(&mut c);
        let out = c.handle_at(5.0, GCS, &clear);
        assert_eq!(results(&out), vec![Res::MAV_MISSION_ACCEPTED], "{clear:?}");
        assert_eq!(new_set(&out), Some(Vec::new()));
        assert!(c.fence().keepouts().is_empty() && c.fence().items().is_empty());
    }
    let mut c = component(Origin::Local);
    let before = initial(&mut c);
    let out = c.handle_at(5.0, GCS, &clear_all(Type::MAV_MISSION_TYPE_MISSION));
    assert_eq!(results(&out), vec![Res::MAV_MISSION_UNSUPPORTED]);
    assert_eq!(c.fence().keepouts(), before.as_slice());
}

#[allow(deprecated)] // MISSION_REQUEST: still sent by older GCSs
fn request_msg(seq: u16, int: bool) -> MavMessage {
    let (target_system, target_component) = (DEFAULT_DAEMON_SYSID.0, DAEMON_COMPONENT.0);
    if int {
        MavMessage::MISSION_REQUEST_INT(mav::MISSION_REQUEST_INT_DATA {
            seq,
            target_system,
            target_component,
            mission_type: FENCE,
        })
    } else {
        MavMessage::MISSION_REQUEST(mav::MISSION_REQUEST_DATA {
            seq,
            target_system,
            target_component,
            mission_type: FENCE,
        })
    }
}

/// Download: the count, then every item as uploaded (addressed to the requester),
/// INVALID_SEQUENCE past the end, silence for the ACK, DENIED during an upload.
#[test]
fn download_returns_what_was_uploaded() {
    let mut c = component(global_origin());
    let mut items = vec![item(
        0,
        CIRCLE,
        MavFrame::MAV_FRAME_GLOBAL,
        470_001_000,
        80_002_000,
        [4.0, 2.0, 30.0],
    )];
    items.extend(square());
    items[1].current = 1; // odd fields survive too
    assert_eq!(
        results(&upload(&mut c, &items)),
        vec![Res::MAV_MISSION_ACCEPTED]
    );
    let other = (SystemId(245), ComponentId(0));
    let list = MavMessage::MISSION_REQUEST_LIST(mav::MISSION_REQUEST_LIST_DATA {
        target_system: DEFAULT_DAEMON_SYSID.0,
        target_component: DAEMON_COMPONENT.0,
        mission_type: FENCE,
    });
    let out = c.handle_at(9.0, other, &list);
    let [ComponentAction::Reply(MavMessage::MISSION_COUNT(n))] = out.as_slice() else {
        panic!("{out:?}");
    };
    assert_eq!(
        (n.count, n.target_system, n.target_component, n.mission_type),
        (5, 245, 0, FENCE)
    );
    // Item for item, for MISSION_REQUEST_INT and the old MISSION_REQUEST alike.
    for int in [true, false] {
        for (i, sent) in items.iter().enumerate() {
            let out = c.handle_at(9.0, other, &request_msg(i as u16, int));
            let [ComponentAction::Reply(MavMessage::MISSION_ITEM_INT(got))] = out.as_slice() else {
                panic!("{out:?}");
            };
            let mut want = sent.clone();
            (want.target_system, want.target_component) = (245, 0);
            assert_eq!(*got, want);
        }
    }
    let out = c.handle_at(9.0, other, &request_msg(5, true));
    assert_eq!(results(&out), vec![Res::MAV_MISSION_INVALID_SEQUENCE]);
    let done = MavMessage::MISSION_ACK(mav::MISSION_ACK_DATA {
        target_system: DEFAULT_DAEMON_SYSID.0,
        target_component: DAEMON_COMPONENT.0,
        mission_type: FENCE,
        ..Default::default()
    });
    assert!(c.handle_at(9.0, other, &done).is_empty());
    c.handle_at(10.0, GCS, &count(1));
    let out = c.handle_at(10.0, other, &request_msg(0, true));
    assert_eq!(results(&out), vec![Res::MAV_MISSION_DENIED]);
}

/// No answer: the pending item is requested again every 1.5 s, 5 times, then the upload is
/// abandoned (OPERATION_CANCELLED) and the old set stays; an item answered resets the count.
#[test]
fn timeouts_re_request_then_abandon() {
    let mut c = component(Origin::Local);
    let before = initial(&mut c);
    assert_eq!(requests(&c.handle_at(100.0, GCS, &count(2))), vec![0]);
    assert!(c.poll(101.0).is_empty());
    assert_eq!(requests(&c.poll(101.6)), vec![0]);
    let next = c.handle_at(
        102.0,
        GCS,
        &MavMessage::MISSION_ITEM_INT(circle(0, 0.0, 0.0, 1.0)),
    );
    assert_eq!(requests(&next), vec![1]);
    let mut t = 102.0;
    for _ in 0..MAX_RETRIES {
        assert!(c.poll(t + 1.0).is_empty());
        t += 1.6;
        assert_eq!(requests(&c.poll(t)), vec![1], "at {t}");
    }
    assert!(c.fence().uploading());
    let out = c.poll(t + 1.6);
    assert_eq!(results(&out), vec![Res::MAV_MISSION_OPERATION_CANCELLED]);
    assert!(!c.fence().uploading());
    assert_eq!(c.fence().keepouts(), before.as_slice());
    assert!(c.poll(t + 10.0).is_empty());
    // A late item after the abandonment is not taken.
    let late = c.handle_at(
        t + 11.0,
        GCS,
        &MavMessage::MISSION_ITEM_INT(circle(1, 0.0, 0.0, 1.0)),
    );
    assert!(late.is_empty());
    assert_eq!(c.fence().keepouts(), before.as_slice());
}

/// An item out of sequence gets the expected one requested again, and the upload goes on.
#[test]
fn out_of_order_item_is_re_requested() {
    let mut c = component(Origin::Local);
    c.handle_at(0.0, GCS, &count(2));
    let send = |c: &mut DaemonComponent, it: Item| {
        c.handle_at(0.5, GCS, &MavMessage::MISSION_ITEM_INT(it))
    };
    assert_eq!(requests(&send(&mut c, circle(1, 5.0, 5.0, 1.0))), vec![0]);
    assert_eq!(requests(&send(&mut c, circle(0, 1.0, 1.0, 1.0))), vec![1]);
    // A duplicate of the item just taken: request the next again.
    assert_eq!(requests(&send(&mut c, circle(0, 1.0, 1.0, 1.0))), vec![1]);
    let out = send(&mut c, circle(1, 5.0, 5.0, 2.0));
    assert_eq!(results(&out), vec![Res::MAV_MISSION_ACCEPTED]);
    assert_eq!(new_set(&out).map(|z| z.len()), Some(2));
}

/// A second count from the uploader restarts the upload; one from another GCS is DENIED
/// and leaves the upload to its owner.
#[test]
fn second_count_restarts_and_other_uploader_is_denied() {
    let mut c = component(Origin::Local);
    c.handle_at(0.0, GCS, &count(3));
    c.handle_at(
        0.1,
        GCS,
        &MavMessage::MISSION_ITEM_INT(circle(0, 0.0, 0.0, 1.0)),
    );
    assert_eq!(requests(&c.handle_at(0.2, GCS, &count(1))), vec![0]);
    let other = (SystemId(246), ComponentId(1));
    assert_eq!(
        results(&c.handle_at(0.3, other, &count(1))),
        vec![Res::MAV_MISSION_DENIED]
    );
    let out = c.handle_at(
        0.4,
        GCS,
        &MavMessage::MISSION_ITEM_INT(circle(0, 7.0, 0.0, 1.0)),
    );
    assert_eq!(results(&out), vec![Res::MAV_MISSION_ACCEPTED]);
    assert_eq!(new_set(&out).map(|z| z.len()), Some(1));
}

/// Fence messages for the autopilot (component 1) or another system are not ours.
#[test]
fn messages_for_other_targets_are_ignored() {
    let mut c = component(Origin::Local);
    for (sys, comp) in [
        (DEFAULT_DAEMON_SYSID.0, 1),
        (1, DAEMON_COMPONENT.0),
        (1, 1),
        (DEFAULT_DAEMON_SYSID.0, 0),
    ] {
        let mut msgs = vec![count(1), clear_all(FENCE), request_msg(0, true)];
        let mut it = circle(0, 0.0, 0.0, 1.0);
        (it.target_system, it.target_component) = (sys, comp);
        msgs.push(MavMessage::MISSION_ITEM_INT(it));
        for mut msg in msgs {
            match &mut msg {
                MavMessage::MISSION_COUNT(d) => (d.target_system, d.target_component) = (sys, comp),
                MavMessage::MISSION_CLEAR_ALL(d) => {
                    (d.target_system, d.target_component) = (sys, comp)
                }
                MavMessage::MISSION_REQUEST_INT(d) => {
                    (d.target_system, d.target_component) = (sys, comp)
                }
                _ => {}
            }
            assert!(c.handle_at(0.0, GCS, &msg).is_empty(), "{msg:?}");
        }
        assert!(!c.fence().uploading());
    }
}

#[allow(deprecated)]
/// Mission and rally transfers addressed to the daemon get UNSUPPORTED at once (typed as
/// asked); their ACKs get nothing.
#[test]
fn mission_and_rally_are_unsupported() {
    let mut c = component(Origin::Local);
    for t in [Type::MAV_MISSION_TYPE_MISSION, Type::MAV_MISSION_TYPE_RALLY] {
        let mut msgs = vec![count(2), request_msg(0, true), request_msg(0, false)];
        for msg in &mut msgs {
            match msg {
                MavMessage::MISSION_COUNT(d) => d.mission_type = t,
                MavMessage::MISSION_REQUEST_INT(d) => d.mission_type = t,
                MavMessage::MISSION_REQUEST(d) => d.mission_type = t,
                _ => {}
            }
        }
        for msg in msgs {
            assert_eq!(
                acks(&c.handle_at(0.0, GCS, &msg)),
                vec![(255, 190, Res::MAV_MISSION_UNSUPPORTED, t)]
            );
        }
        let ack = MavMessage::MISSION_ACK(mav::MISSION_ACK_DATA {
            target_system: DEFAULT_DAEMON_SYSID.0,
            target_component: DAEMON_COMPONENT.0,
            mission_type: t,
            ..Default::default()
        });
        assert!(c.handle_at(0.0, GCS, &ack).is_empty());
    }
    assert!(!c.fence().uploading());
}

#[test]
fn simple_polygons() {
    let v = |p: &[(f64, f64)]| {
        p.iter()
            .map(|&(x, y)| Vector2::new(x, y))
            .collect::<Vec<_>>()
    };
    assert!(is_simple(&v(&[
        (0.0, 0.0),
        (1.0, 0.0),
        (1.0, 1.0),
        (0.0, 1.0)
    ])));
    assert!(is_simple(&v(&[
        (0.0, 0.0),
        (4.0, 0.0),
        (2.0, 1.0),
        (4.0, 4.0),
        (0.0, 4.0)
    ])));
    assert!(
        !is_simple(&v(&[(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)])),
        "bow tie"
    );
    assert!(
        !is_simple(&v(&[(0.0, 0.0), (2.0, 0.0), (1.0, 0.0)])),
        "folded"
    );
    assert!(
        !is_simple(&v(&[(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 1.0)])),
        "repeated"
    );
    assert!(
        !is_simple(&v(&[
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 2.0),
            (1.0, 0.0),
            (0.0, 2.0)
        ])),
        "touching"
    );
}

mod traffic;
