//! Arbitrary mission-protocol traffic: nothing panics, replies go to their senders.

use super::*;
use proptest::prelude::*;

fn arb_command() -> impl Strategy<Value = MavCmd> {
    prop_oneof![
        Just(CIRCLE),
        Just(VERTEX),
        Just(MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION),
        Just(MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT),
        Just(MavCmd::MAV_CMD_NAV_WAYPOINT),
    ]
}

#[allow(deprecated)]
fn arb_frame() -> impl Strategy<Value = MavFrame> {
    prop_oneof![
        Just(ENU),
        Just(MavFrame::MAV_FRAME_LOCAL_NED),
        Just(MavFrame::MAV_FRAME_GLOBAL),
        Just(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
        Just(MavFrame::MAV_FRAME_BODY_FRD),
    ]
}

fn arb_type() -> impl Strategy<Value = Type> {
    prop_oneof![
        4 => Just(FENCE),
        1 => Just(Type::MAV_MISSION_TYPE_MISSION),
        1 => Just(Type::MAV_MISSION_TYPE_RALLY),
        1 => Just(Type::MAV_MISSION_TYPE_ALL),
    ]
}

fn arb_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(0.0f32),
        Just(3.0),
        Just(4.0),
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(-1.0),
        -100.0f32..20_000.0,
        any::<f32>(),
    ]
}

fn arb_message() -> impl Strategy<Value = MavMessage> {
    let target = prop_oneof![8 => Just((DEFAULT_DAEMON_SYSID.0, DAEMON_COMPONENT.0)), 1 => any::<(u8, u8)>()];
    let item = (
        0u16..6,
        arb_command(),
        arb_frame(),
        any::<i32>(),
        any::<i32>(),
        [arb_f32(), arb_f32(), arb_f32()],
    )
        .prop_map(|(seq, c, f, x, y, p)| item(seq, c, f, x, y, p));
    (
        target,
        arb_type(),
        0u8..6,
        prop_oneof![0u16..7, any::<u16>()],
        item,
        any::<u8>(),
    )
        .prop_map(|((ts, tc), t, kind, n, mut it, r)| {
            (it.target_system, it.target_component, it.mission_type) = (ts, tc, t);
            match kind {
                0 => MavMessage::MISSION_COUNT(mav::MISSION_COUNT_DATA {
                    count: n,
                    target_system: ts,
                    target_component: tc,
                    mission_type: t,
                    ..Default::default()
                }),
                1 | 2 => MavMessage::MISSION_ITEM_INT(it),
                3 => MavMessage::MISSION_REQUEST_INT(mav::MISSION_REQUEST_INT_DATA {
                    seq: n,
                    target_system: ts,
                    target_component: tc,
                    mission_type: t,
                }),
                4 => MavMessage::MISSION_ACK(mav::MISSION_ACK_DATA {
                    target_system: ts,
                    target_component: tc,
                    mavtype: if r % 2 == 0 {
                        Res::MAV_MISSION_ACCEPTED
                    } else {
                        Res::MAV_MISSION_OPERATION_CANCELLED
                    },
                    mission_type: t,
                    ..Default::default()
                }),
                _ => MavMessage::MISSION_CLEAR_ALL(mav::MISSION_CLEAR_ALL_DATA {
                    target_system: ts,
                    target_component: tc,
                    mission_type: t,
                }),
            }
        })
}

proptest! {
    /// Arbitrary mission-protocol traffic from two senders, with polls in between, never
    /// panics; every reply goes to the sender, and a new set only ever comes with an ACK.
    #[test]
    fn arbitrary_traffic_never_panics(
        steps in proptest::collection::vec((arb_message(), any::<bool>(), 0.0f64..4.0), 1..60),
        global in any::<bool>(),
    ) {
        let mut c = component(if global { global_origin() } else { Origin::Local });
        let mut t = 0.0;
        for (msg, second, dt) in steps {
            t += dt;
            let from = if second { (SystemId(246), ComponentId(1)) } else { GCS };
            let out = c.handle_at(t, from, &msg);
            if new_set(&out).is_some() {
                prop_assert_eq!(results(&out), vec![Res::MAV_MISSION_ACCEPTED]);
            }
            for (s, cc, _, _) in acks(&out) {
                prop_assert_eq!((s, cc), (from.0 .0, from.1 .0));
            }
            let polled = c.poll(t);
            prop_assert!(new_set(&polled).is_none());
        }
    }
}
