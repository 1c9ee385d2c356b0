//! The fleet and the daemon component against scripted traffic (sans-IO), plus one run of
//! the async loop over in-memory channels.

use super::*;
use crate::vehicle::modes::px4_custom_mode;
use crate::vehicle::{
    shared, EndAction, Origin, SafetyLimits, SharedTrajectory, TrajSample, Trajectory,
    VehicleConfig,
};
use nalgebra::Vector3;
use std::sync::{Arc, Mutex};

#[derive(Debug)]
struct Circle(f64);
impl Trajectory for Circle {
    fn sample(&self, t: f64) -> TrajSample {
        let a = 0.1 * t;
        TrajSample::hold(Vector3::new(self.0 * a.cos(), self.0 * a.sin(), 15.0), 0.0)
    }
    fn duration(&self) -> f64 {
        600.0
    }
}

fn settings() -> Settings {
    Settings {
        scale: 10.0,
        speed: 5.0,
        rate_hz: 20.0,
        yaw_mode: YawMode::FaceAxis,
        start_tow: None,
        feedforward: true,
    }
}

fn vehicle(id: u8) -> VehicleMachine {
    VehicleMachine::new(
        VehicleConfig {
            sysid: SystemId(id),
            home_enu: Vector3::zeros(),
            origin: Origin::Local,
            safety: SafetyLimits {
                max_radius: 50.0,
                min_alt: 1.0,
                max_alt: 50.0,
                max_tracking_error: 10.0,
                tracking_grace: 2.0,
                link_timeout: 3.0,
                end_action: EndAction::Hold,
                takeoff_alt: None,
            },
            rate_hz: 20.0,
            cruise_speed: 5.0,
            max_speed: 10.0,
            max_acc: 3.0,
            guard: Default::default(),
        },
        shared(Circle(20.0)),
    )
}

fn fleet(ids: &[u8], replanner: Option<Box<dyn Replanner>>) -> Fleet {
    let comp = DaemonComponent::new(DEFAULT_DAEMON_SYSID, DAEMON_COMPONENT, settings());
    let machines = ids.iter().map(|i| vehicle(*i)).collect();
    match Fleet::new(comp, machines, replanner, false) {
        Ok(f) => f,
        Err(e) => panic!("fleet: {e}"),
    }
}

const GCS: (SystemId, ComponentId) = (SystemId(255), ComponentId(190));

fn from_gcs(msg: MavMessage) -> Incoming {
    Incoming {
        sysid: GCS.0,
        compid: GCS.1,
        msg,
    }
}

fn sends(f: &mut Fleet) -> Vec<MavMessage> {
    f.drain_outputs()
        .filter_map(|o| match o {
            FleetOutput::Send(m) => Some(m),
            _ => None,
        })
        .collect()
}

fn acks(msgs: &[MavMessage]) -> Vec<(mav::MavCmd, mav::MavResult)> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

fn command(cmd: mav::MavCmd, p1: f32, p2: f32, comp: u8) -> Incoming {
    from_gcs(MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: cmd,
        target_system: DEFAULT_DAEMON_SYSID.0,
        target_component: comp,
        confirmation: 0,
    }))
}

/// Makes vehicle `id` (PX4, armed, hovering at 10 m, in POSCTL) discovered and Ready.
struct Vehicle {
    id: u8,
    boot_ms: u32,
    mode: u32,
    /// Reported LOCAL_POSITION_NED x, y, z.
    ned: (f32, f32, f32),
}

impl Vehicle {
    fn new(id: u8) -> Self {
        Self {
            id,
            boot_ms: 10_000,
            mode: px4_custom_mode(3, 0),
            ned: (0.0, 20.0, -10.0),
        }
    }
    fn feed(&mut self, f: &mut Fleet, wall: Duration) {
        self.boot_ms += 50;
        let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            custom_mode: self.mode,
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: mav::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        let pos = MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            time_boot_ms: self.boot_ms,
            x: self.ned.0,
            y: self.ned.1,
            z: self.ned.2,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
        });
        for msg in [hb, pos] {
            f.handle_message(
                wall,
                &Incoming {
                    sysid: SystemId(self.id),
                    compid: ComponentId(1),
                    msg,
                },
            );
        }
    }
}

#[test]
fn heartbeat_is_an_onboard_controller_without_autopilot_at_1_hz() {
    let mut f = fleet(&[1], None);
    let mut hbs = Vec::new();
    for ms in (0..3000).step_by(10) {
        f.tick(Duration::from_millis(ms));
        for m in sends(&mut f) {
            if let MavMessage::HEARTBEAT(h) = m {
                hbs.push((ms, h));
            }
        }
    }
    assert_eq!(
        hbs.len(),
        3,
        "{:?}",
        hbs.iter().map(|h| h.0).collect::<Vec<_>>()
    );
    for (_, h) in &hbs {
        assert_eq!(h.mavtype as u32, 18);
        assert_eq!(h.autopilot as u32, 8);
        assert!(h.base_mode.is_empty());
    }
}

#[test]
fn param_list_read_and_set_follow_the_protocol() {
    let mut f = fleet(&[1], None);
    let wall = Duration::from_secs(1);
    f.handle_message(
        wall,
        &from_gcs(MavMessage::PARAM_REQUEST_LIST(
            mav::PARAM_REQUEST_LIST_DATA {
                target_system: DEFAULT_DAEMON_SYSID.0,
                target_component: 0,
            },
        )),
    );
    let values: Vec<mav::PARAM_VALUE_DATA> = sends(&mut f)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(v) => Some(v),
            _ => None,
        })
        .collect();
    assert_eq!(values.len(), 6);
    for (i, v) in values.iter().enumerate() {
        assert_eq!(v.param_count, 6);
        assert_eq!(usize::from(v.param_index), i);
        assert_eq!(v.param_type, mav::MavParamType::MAV_PARAM_TYPE_REAL32);
    }
    assert_eq!(param_name(&values[2]), "HP_RATE_HZ");
    assert_eq!(values[2].param_value, 20.0);

    // Read by name (index -1).
    f.handle_message(
        wall,
        &from_gcs(MavMessage::PARAM_REQUEST_READ(
            mav::PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: DEFAULT_DAEMON_SYSID.0,
                target_component: DAEMON_COMPONENT.0,
                param_id: "HP_SPEED".into(),
            },
        )),
    );
    let got = sends(&mut f);
    assert!(
        matches!(&got[..], [MavMessage::PARAM_VALUE(v)] if v.param_index == 1 && v.param_value == 5.0)
    );

    // A valid set is echoed with the new value; an invalid one with the old value.
    for (value, echoed, refused) in [(50.0, 50.0, false), (500.0, 50.0, true)] {
        f.handle_message(
            wall,
            &from_gcs(MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
                param_value: value,
                target_system: DEFAULT_DAEMON_SYSID.0,
                target_component: DAEMON_COMPONENT.0,
                param_id: "HP_RATE_HZ".into(),
                param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
            })),
        );
        let got = sends(&mut f);
        let echo = got.iter().find_map(|m| match m {
            MavMessage::PARAM_VALUE(v) => Some(v.param_value),
            _ => None,
        });
        assert_eq!(echo, Some(echoed));
        let warned = got.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_)));
        assert_eq!(warned, refused);
    }
    assert_eq!(f.component().settings().rate_hz, 50.0);
}

fn param_name(v: &mav::PARAM_VALUE_DATA) -> String {
    let b: &[u8] = v.param_id.as_ref();
    String::from_utf8_lossy(b)
        .trim_end_matches('\0')
        .to_string()
}

#[test]
fn mission_start_pause_continue_are_acked_by_outcome() {
    let mut f = fleet(&[1, 2], None);
    let start = mav::MavCmd::MAV_CMD_MISSION_START;
    let pause = mav::MavCmd::MAV_CMD_DO_PAUSE_CONTINUE;
    let comp = DAEMON_COMPONENT.0;
    // Nobody discovered yet: refused for now, with a reason by STATUSTEXT.
    f.handle_message(Duration::from_secs(1), &command(start, 0.0, 0.0, comp));
    let got = sends(&mut f);
    assert_eq!(
        acks(&got),
        vec![(start, mav::MavResult::MAV_RESULT_TEMPORARILY_REJECTED)]
    );
    assert!(got.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));

    let mut v1 = Vehicle::new(1);
    let mut wall = Duration::from_secs(2);
    for _ in 0..10 {
        wall += Duration::from_millis(50);
        v1.feed(&mut f, wall);
        f.tick(wall);
    }
    assert_eq!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::Ready)
    );
    let _ = sends(&mut f);
    // Start vehicle 1 only (param1 = sysid).
    f.handle_message(wall, &command(start, 1.0, 0.0, comp));
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(start, mav::MavResult::MAV_RESULT_ACCEPTED)]
    );
    assert_eq!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::PreStream)
    );
    assert_eq!(
        f.vehicle(SystemId(2)).map(|v| v.state()),
        Some(State::Discovering)
    );
    // An unknown vehicle is denied.
    f.handle_message(wall, &command(start, 9.0, 0.0, comp));
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(start, mav::MavResult::MAV_RESULT_DENIED)]
    );

    // Fly vehicle 1 into Transit: the fake switches to OFFBOARD when asked.
    for _ in 0..60 {
        wall += Duration::from_millis(50);
        v1.feed(&mut f, wall);
        f.tick(wall);
        for m in sends(&mut f) {
            if let MavMessage::COMMAND_LONG(c) = m {
                if c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE {
                    v1.mode = px4_custom_mode(c.param2 as u8, c.param3 as u8);
                }
            }
        }
    }
    assert!(matches!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::Transit | State::Patrol)
    ));
    f.handle_message(wall, &command(pause, 0.0, 0.0, comp));
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(pause, mav::MavResult::MAV_RESULT_ACCEPTED)]
    );
    assert!(matches!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::Paused(_))
    ));
    f.handle_message(wall, &command(pause, 1.0, 1.0, comp));
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(pause, mav::MavResult::MAV_RESULT_ACCEPTED)]
    );
    assert!(matches!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::Transit | State::Patrol)
    ));
    // Continue for vehicle 2, which is not flying: denied.
    f.handle_message(wall, &command(pause, 1.0, 2.0, comp));
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(pause, mav::MavResult::MAV_RESULT_DENIED)]
    );
}

/// An end action for one vehicle (NAV_LAND with param 3 = its sysid, what the live view's
/// per-vehicle Land sends) ends that vehicle's patrol and no other's.
#[test]
fn an_end_action_for_one_vehicle_leaves_the_others_flying() {
    let mut f = fleet(&[1, 2], None);
    let comp = DAEMON_COMPONENT.0;
    let mut vs = [Vehicle::new(1), Vehicle::new(2)];
    vs[1].ned = (0.0, -20.0, -10.0);
    let mut wall = Duration::from_secs(2);
    let fly = |f: &mut Fleet, wall: &mut Duration, vs: &mut [Vehicle; 2], steps: usize| {
        for _ in 0..steps {
            *wall += Duration::from_millis(50);
            for v in vs.iter_mut() {
                v.feed(f, *wall);
            }
            f.tick(*wall);
            for m in sends(f) {
                if let MavMessage::COMMAND_LONG(c) = m {
                    if c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE {
                        if let Some(v) = vs.iter_mut().find(|v| v.id == c.target_system) {
                            v.mode = px4_custom_mode(c.param2 as u8, c.param3 as u8);
                        }
                    }
                }
            }
        }
    };
    fly(&mut f, &mut wall, &mut vs, 10);
    let start = mav::MavCmd::MAV_CMD_MISSION_START;
    f.handle_message(wall, &command(start, 0.0, 0.0, comp));
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(start, mav::MavResult::MAV_RESULT_ACCEPTED)]
    );
    fly(&mut f, &mut wall, &mut vs, 60);
    let flying = |s: Option<State>| matches!(s, Some(State::Transit | State::Patrol));
    assert!(flying(f.vehicle(SystemId(1)).map(|v| v.state())));
    assert!(flying(f.vehicle(SystemId(2)).map(|v| v.state())));
    let land = mav::MavCmd::MAV_CMD_NAV_LAND;
    let mut msg = command(land, 0.0, 0.0, comp);
    if let MavMessage::COMMAND_LONG(c) = &mut msg.msg {
        c.param3 = 1.0;
    }
    f.handle_message(wall, &msg);
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(land, mav::MavResult::MAV_RESULT_ACCEPTED)]
    );
    assert_eq!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::Ending(crate::vehicle::EndAction::Land))
    );
    assert!(flying(f.vehicle(SystemId(2)).map(|v| v.state())));
}

#[test]
fn unsupported_and_misaddressed_commands() {
    let mut f = fleet(&[1], None);
    let wall = Duration::from_secs(1);
    f.handle_message(
        wall,
        &command(
            mav::MavCmd::MAV_CMD_DO_SET_SERVO,
            0.0,
            0.0,
            DAEMON_COMPONENT.0,
        ),
    );
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(
            mav::MavCmd::MAV_CMD_DO_SET_SERVO,
            mav::MavResult::MAV_RESULT_UNSUPPORTED
        )]
    );
    // Addressed to the autopilot's component (or the broadcast 0): not ours to ACK.
    for comp in [1, 0] {
        f.handle_message(
            wall,
            &command(mav::MavCmd::MAV_CMD_MISSION_START, 0.0, 0.0, comp),
        );
        assert!(acks(&sends(&mut f)).is_empty());
    }
    // RTL addressed to the daemon stops everyone; nobody is discovered: denied.
    f.handle_message(
        wall,
        &command(
            mav::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            0.0,
            0.0,
            DAEMON_COMPONENT.0,
        ),
    );
    assert_eq!(
        acks(&sends(&mut f)),
        vec![(
            mav::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            mav::MavResult::MAV_RESULT_DENIED
        )]
    );
}

struct Recording(Arc<Mutex<Vec<f64>>>);
impl Replanner for Recording {
    fn replan(&self, _: SystemId, s: &Settings) -> Result<SharedTrajectory, String> {
        self.0.lock().map_err(|e| e.to_string())?.push(s.scale);
        Ok(shared(Circle(2.0 * s.scale)))
    }
}

#[test]
fn scale_parameter_replans_every_vehicle() {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let mut f = fleet(&[1, 2], Some(Box::new(Recording(seen.clone()))));
    f.handle_message(
        Duration::from_secs(1),
        &from_gcs(MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
            param_value: 12.5,
            target_system: DEFAULT_DAEMON_SYSID.0,
            target_component: DAEMON_COMPONENT.0,
            param_id: "HP_SCALE".into(),
            param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
        })),
    );
    // The re-plan runs on its own thread; the loop applies it when it is done.
    let mut wall = Duration::from_secs(1);
    for _ in 0..2000 {
        if !f.replan_pending() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
        wall += Duration::from_millis(1);
        f.tick(wall);
    }
    assert!(!f.replan_pending());
    let scales = seen.lock().map(|v| v.clone()).unwrap_or_default();
    assert_eq!(scales, vec![12.5, 12.5]);
}

#[test]
fn feedforward_parameter_reaches_every_vehicle() {
    let comp = DaemonComponent::new(
        DEFAULT_DAEMON_SYSID,
        DAEMON_COMPONENT,
        Settings {
            feedforward: false,
            ..settings()
        },
    );
    let mut f = match Fleet::new(comp, vec![vehicle(1), vehicle(2)], None, false) {
        Ok(f) => f,
        Err(e) => panic!("fleet: {e}"),
    };
    // --no-feedforward: the initial setting reaches the machines.
    assert!(f.vehicles.values().all(|v| !v.feedforward_on()));
    for (value, on) in [(1.0, true), (0.5, true), (0.0, false)] {
        f.handle_message(
            Duration::from_secs(1),
            &from_gcs(MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
                param_value: value,
                target_system: DEFAULT_DAEMON_SYSID.0,
                target_component: DAEMON_COMPONENT.0,
                param_id: "HP_FF".into(),
                param_type: mav::MavParamType::MAV_PARAM_TYPE_REAL32,
            })),
        );
        // 0.5 is refused: the last good value stays.
        assert!(
            f.vehicles.values().all(|v| v.feedforward_on() == on),
            "HP_FF {value}"
        );
    }
}

#[test]
fn sharing_a_sysid_is_only_for_one_vehicle() {
    let comp = DaemonComponent::new(SystemId(1), DAEMON_COMPONENT, settings());
    assert!(Fleet::new(comp.clone(), vec![vehicle(1), vehicle(2)], None, false).is_err());
    assert!(Fleet::new(comp, vec![vehicle(1)], None, false).is_ok());
    let comp = DaemonComponent::new(DEFAULT_DAEMON_SYSID, DAEMON_COMPONENT, settings());
    assert!(Fleet::new(comp, vec![vehicle(1), vehicle(1)], None, false).is_err());
}

#[test]
fn statustext_is_cut_to_fifty_bytes_on_a_char_boundary() {
    let long = "é".repeat(40);
    match statustext(mav::MavSeverity::MAV_SEVERITY_INFO, &long) {
        MavMessage::STATUSTEXT(s) => {
            let b: &[u8] = s.text.as_ref();
            let text = String::from_utf8_lossy(b)
                .trim_end_matches('\0')
                .to_string();
            assert_eq!(text.chars().count(), 25);
        }
        other => panic!("{other:?}"),
    }
}

/// In-memory transport: the test plays the vehicle through channels.
struct ChannelIo {
    rx: tokio::sync::mpsc::Receiver<Incoming>,
    tx: tokio::sync::mpsc::Sender<MavMessage>,
}

impl FleetIo for ChannelIo {
    fn recv(&mut self) -> impl Future<Output = Option<Incoming>> + Send {
        self.rx.recv()
    }
    fn send(&mut self, msg: MavMessage) -> impl Future<Output = Result<(), DaemonError>> + Send {
        let tx = self.tx.clone();
        async move {
            tx.send(msg)
                .await
                .map_err(|e| DaemonError::Link(e.to_string()))
        }
    }
}

#[tokio::test]
async fn run_loop_answers_and_shuts_down_on_request() {
    let (in_tx, in_rx) = tokio::sync::mpsc::channel(64);
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel(1024);
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let io = ChannelIo {
        rx: in_rx,
        tx: out_tx,
    };
    let f = fleet(&[1], None);
    let task = tokio::spawn(run_fleet(f, io, NullSink, async move {
        let _ = stop_rx.await;
    }));
    // The daemon speaks first: its heartbeat.
    let first = out_rx.recv().await;
    assert!(matches!(first, Some(MavMessage::HEARTBEAT(h)) if h.mavtype as u32 == 18));
    // A parameter request is answered.
    let req = from_gcs(MavMessage::PARAM_REQUEST_LIST(
        mav::PARAM_REQUEST_LIST_DATA {
            target_system: DEFAULT_DAEMON_SYSID.0,
            target_component: DAEMON_COMPONENT.0,
        },
    ));
    assert!(in_tx.send(req).await.is_ok());
    let mut values = 0;
    while values < 4 {
        match out_rx.recv().await {
            Some(MavMessage::PARAM_VALUE(_)) => values += 1,
            Some(_) => {}
            None => break,
        }
    }
    assert_eq!(values, 4);
    assert!(stop_tx.send(()).is_ok());
    let summary = match task.await {
        Ok(Ok(s)) => s,
        other => panic!("run_fleet: {other:?}"),
    };
    assert!(summary.received >= 1 && summary.sent >= 5);
}

#[test]
fn fleet_plans_start_together_after_transits_of_different_lengths() {
    let mut f = fleet(&[1, 2], None);
    let mut near = Vehicle::new(1); // 5 m from the plan's start
    let mut far = Vehicle::new(2);
    far.ned = (0.0, -10.0, -10.0); // 30 m from it
    let mut wall = Duration::from_secs(1);
    let step = |f: &mut Fleet, near: &mut Vehicle, far: &mut Vehicle, wall: Duration| {
        near.feed(f, wall);
        far.feed(f, wall);
        f.tick(wall);
        for m in sends(f) {
            match m {
                MavMessage::COMMAND_LONG(c) if c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE => {
                    let mode = px4_custom_mode(c.param2 as u8, c.param3 as u8);
                    match c.target_system {
                        1 => near.mode = mode,
                        2 => far.mode = mode,
                        _ => {}
                    }
                }
                // A perfect autopilot: it is where it was told to be.
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => match sp.target_system {
                    1 => near.ned = (sp.x, sp.y, sp.z),
                    2 => far.ned = (sp.x, sp.y, sp.z),
                    _ => {}
                },
                _ => {}
            }
        }
    };
    for _ in 0..10 {
        wall += Duration::from_millis(50);
        step(&mut f, &mut near, &mut far, wall);
    }
    f.handle_message(
        wall,
        &command(
            mav::MavCmd::MAV_CMD_MISSION_START,
            0.0,
            0.0,
            DAEMON_COMPONENT.0,
        ),
    );
    let _ = sends(&mut f);
    let state = |f: &Fleet, id: u8| f.vehicle(SystemId(id)).map(|v| v.state());
    let mut waited = false;
    let mut patrol_at = [None, None];
    for i in 0..2000 {
        wall += Duration::from_millis(50);
        step(&mut f, &mut near, &mut far, wall);
        waited |= f
            .vehicle(SystemId(1))
            .is_some_and(VehicleMachine::waiting_at_start)
            && state(&f, 2) == Some(State::Transit);
        for (k, id) in [1u8, 2].iter().enumerate() {
            if patrol_at[k].is_none() && state(&f, *id) == Some(State::Patrol) {
                patrol_at[k] = Some(i);
            }
        }
        if patrol_at.iter().all(Option::is_some) {
            break;
        }
    }
    assert!(waited, "the near vehicle never waited for the far one");
    assert!(patrol_at[0].is_some(), "never patrolled: {patrol_at:?}");
    assert_eq!(patrol_at[0], patrol_at[1], "plans started apart");
    let t1 = f.vehicle(SystemId(1)).map(VehicleMachine::plan_time);
    let t2 = f.vehicle(SystemId(2)).map(VehicleMachine::plan_time);
    assert_eq!(t1, t2);
}

mod fleet_start;
mod pacing;

/// A fence upload through the fleet: the requests and the ACK go out, the new set becomes
/// the fleet's live keep-outs (the hook the re-planning will hang on), and a silent GCS gets
/// the pending item re-requested by the fleet's ticks.
#[test]
fn fence_upload_reaches_the_fleet_and_ticks_re_request() {
    let mut f = fleet(&[1], None);
    let to_daemon = |msg| from_gcs(msg);
    f.handle_message(
        Duration::from_secs(1),
        &to_daemon(MavMessage::MISSION_COUNT(mav::MISSION_COUNT_DATA {
            count: 1,
            target_system: DEFAULT_DAEMON_SYSID.0,
            target_component: DAEMON_COMPONENT.0,
            mission_type: mav::MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        })),
    );
    let requested = |msgs: &[MavMessage]| {
        msgs.iter()
            .filter(|m| matches!(m, MavMessage::MISSION_REQUEST_INT(r) if r.seq == 0))
            .count()
    };
    assert_eq!(requested(&sends(&mut f)), 1);
    f.tick_due(Duration::from_millis(3000));
    assert_eq!(requested(&sends(&mut f)), 1, "re-requested after 1.5 s");
    f.handle_message(
        Duration::from_millis(3100),
        &to_daemon(MavMessage::MISSION_ITEM_INT(mav::MISSION_ITEM_INT_DATA {
            param1: 4.0,
            x: 100_000,
            y: 0,
            command: mav::MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            target_system: DEFAULT_DAEMON_SYSID.0,
            target_component: DAEMON_COMPONENT.0,
            frame: mav::MavFrame::MAV_FRAME_LOCAL_ENU,
            mission_type: mav::MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        })),
    );
    let out = sends(&mut f);
    assert!(
        out.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(a)
            if a.mavtype == mav::MavMissionResult::MAV_MISSION_ACCEPTED && a.target_system == 255)),
        "{out:?}"
    );
    let names: Vec<&str> = f.live_keepouts().iter().map(|k| k.name.as_str()).collect();
    assert_eq!(names, ["fence circle 0"]);
    assert_eq!(f.component().fence().keepouts(), f.live_keepouts());
}
