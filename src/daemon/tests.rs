//! The fleet and the daemon component against scripted traffic (sans-IO), plus one run of
//! the async loop over in-memory channels.

use super::*;
use crate::vehicle::modes::px4_custom_mode;
use crate::vehicle::{
    shared, EndAction, Origin, SafetyLimits, TrajSample, Trajectory, VehicleConfig,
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
    assert_eq!(values.len(), 5);
    for (i, v) in values.iter().enumerate() {
        assert_eq!(v.param_count, 5);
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
    // Nobody discovered yet: denied, with a reason by STATUSTEXT.
    f.handle_message(Duration::from_secs(1), &command(start, 0.0, 0.0, comp));
    let got = sends(&mut f);
    assert_eq!(acks(&got), vec![(start, mav::MavResult::MAV_RESULT_DENIED)]);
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
    let scales = seen.lock().map(|v| v.clone()).unwrap_or_default();
    assert_eq!(scales, vec![12.5, 12.5]);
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

/// A fleet of PX4 vehicles whose clocks run `speedup` times faster than the wall, flown by a
/// driver that wakes like the run loop does (at [`Fleet::next_wakeup`], but late by a random
/// 0–3 ms, as a loaded host's timer would), for the pacing tests.
struct Paced {
    fleet: Fleet,
    vehicles: Vec<Vehicle>,
    speedup: u64,
    wall: Duration,
    next_telemetry: Duration,
    rng: rand_chacha::ChaCha8Rng,
    /// Every setpoint sent: (target sysid, time_boot_ms), in order.
    setpoints: Vec<(u8, u32)>,
    /// Wake-ups (tick_due calls), and how many of them sent a setpoint.
    wakeups: u64,
    wakeups_sending: u64,
    /// Per vehicle, the stamp of the first setpoint after it joined (entered Transit): the
    /// origin of its setpoint schedule from then on.
    joined: BTreeMap<u8, Option<u32>>,
}

impl Paced {
    fn new(ids: &[u8], speedup: u64) -> Self {
        use rand::SeedableRng as _;
        let wall = Duration::from_secs(1);
        Self {
            fleet: fleet(ids, None),
            vehicles: ids.iter().map(|i| Vehicle::new(*i)).collect(),
            speedup,
            wall,
            next_telemetry: wall,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(17),
            setpoints: Vec::new(),
            wakeups: 0,
            wakeups_sending: 0,
            joined: BTreeMap::new(),
        }
    }

    /// Heartbeat and position of every vehicle, stamped with its true clock.
    fn telemetry(&mut self) {
        let boot = 10_000 + (self.wall.as_micros() as u64 * self.speedup) / 1_000;
        for v in &mut self.vehicles {
            v.boot_ms = u32::try_from(boot).unwrap_or(u32::MAX) - 50; // feed adds 50
            v.feed(&mut self.fleet, self.wall);
        }
    }

    /// Runs the loop until `until` (wall), answering mode changes like a perfect autopilot.
    fn run(&mut self, until: Duration) {
        use rand::Rng as _;
        while self.wall < until {
            let wake = self.fleet.next_wakeup(self.wall).min(self.next_telemetry);
            let late = Duration::from_micros(self.rng.gen_range(0..3_000));
            self.wall = self.wall.max(wake + late);
            if self.wall >= self.next_telemetry {
                self.telemetry();
                self.next_telemetry += Duration::from_millis(50);
            }
            self.fleet.tick_due(self.wall);
            self.wakeups += 1;
            let mut sent = false;
            let outs: Vec<FleetOutput> = self.fleet.drain_outputs().collect();
            for o in outs {
                let m = match o {
                    FleetOutput::Send(m) => m,
                    FleetOutput::Event(
                        id,
                        VehicleEvent::Transition {
                            to: State::Transit, ..
                        },
                    ) => {
                        self.joined.insert(id.0, None);
                        continue;
                    }
                    _ => continue,
                };
                match m {
                    MavMessage::COMMAND_LONG(c)
                        if c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE =>
                    {
                        let mode = px4_custom_mode(c.param2 as u8, c.param3 as u8);
                        for v in &mut self.vehicles {
                            if v.id == c.target_system {
                                v.mode = mode;
                            }
                        }
                    }
                    MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                        self.setpoints.push((sp.target_system, sp.time_boot_ms));
                        if let Some(o @ None) = self.joined.get_mut(&sp.target_system) {
                            *o = Some(sp.time_boot_ms);
                        }
                        for v in &mut self.vehicles {
                            if v.id == sp.target_system {
                                v.ned = (sp.x, sp.y, sp.z);
                            }
                        }
                        sent = true;
                    }
                    _ => {}
                }
            }
            self.wakeups_sending += u64::from(sent);
        }
    }

    fn start_all(&mut self) {
        let start = command(
            mav::MavCmd::MAV_CMD_MISSION_START,
            0.0,
            0.0,
            DAEMON_COMPONENT.0,
        );
        self.fleet.handle_message(self.wall, &start);
        let got = sends(&mut self.fleet);
        assert_eq!(
            acks(&got),
            vec![(
                mav::MavCmd::MAV_CMD_MISSION_START,
                mav::MavResult::MAV_RESULT_ACCEPTED
            )]
        );
    }

    /// One vehicle's setpoint stamps (vehicle ms).
    fn stamps(&self, id: u8) -> Vec<u32> {
        self.setpoints
            .iter()
            .filter(|(t, _)| *t == id)
            .map(|(_, b)| *b)
            .collect()
    }
}

#[test]
fn jittery_wake_ups_stream_exactly_rate_hz_of_vehicle_time_none_early() {
    // 20 Hz at 5x: a setpoint every 50 ms of vehicle time, 10 ms of wall; the driver wakes
    // up to 3 ms (15 vehicle ms) late at random.
    let ids = [1u8, 2, 3, 4];
    let mut p = Paced::new(&ids, 5);
    p.run(Duration::from_millis(1_500));
    p.start_all();
    p.run(Duration::from_secs(8));
    for id in ids {
        assert_eq!(
            p.fleet.vehicle(SystemId(id)).map(VehicleMachine::state),
            Some(State::Patrol),
            "vehicle {id}"
        );
        // The schedule starts at the join's first setpoint: setpoint k after it is due at
        // origin + k·50 ms. None goes out before that (1 ms: stamps are truncated), none
        // later than the driver's lateness (3 ms wall, 15 ms vehicle) and the stamps'
        // truncation allow: no drift, no slot lost, exactly 20 Hz of vehicle time.
        let origin = p.joined.get(&id).copied().flatten();
        let Some(origin) = origin else {
            panic!("vehicle {id} never joined: {:?}", p.joined);
        };
        let after: Vec<u32> = p.stamps(id).into_iter().filter(|&b| b >= origin).collect();
        assert!(after.len() > 500, "vehicle {id}: {} setpoints", after.len());
        for (k, b) in after.iter().enumerate() {
            let nominal = origin + 50 * k as u32;
            assert!(
                *b + 1 >= nominal,
                "vehicle {id}: setpoint {k} early: {b} < {nominal}"
            );
            assert!(
                *b <= nominal + 17,
                "vehicle {id}: setpoint {k} late: {b} vs {nominal}"
            );
        }
        let in_window = after.iter().filter(|&&b| b < origin + 20_000).count();
        assert_eq!(
            in_window, 400,
            "vehicle {id}: setpoints in 20 s of vehicle time"
        );
    }
}

#[test]
fn one_wake_up_serves_every_due_vehicle_and_skips_missed_slots() {
    let ids = [1u8, 2, 3, 4, 5, 6];
    let mut p = Paced::new(&ids, 1);
    p.run(Duration::from_millis(1_500));
    p.start_all();
    p.run(Duration::from_secs(4));
    // Started together, the vehicles share their phase: each wake-up that sends at all sends
    // to every vehicle (far fewer wake-ups than setpoints).
    let streaming = p.setpoints.len() as u64;
    assert!(streaming > 6 * 40, "{streaming} setpoints");
    assert!(
        p.wakeups_sending * 5 < streaming,
        "{} wake-ups sent {streaming} setpoints",
        p.wakeups_sending
    );
    // A wake-up 175 ms late (3.5 periods at 20 Hz) sends one setpoint per vehicle, not a
    // burst of the missed ones, and the schedule stays on its grid.
    let before: Vec<u32> = ids
        .iter()
        .filter_map(|&id| p.stamps(id).last().copied())
        .collect();
    let n = p.setpoints.len();
    p.wall = p.fleet.next_wakeup(p.wall) + Duration::from_millis(175);
    p.fleet.tick_due(p.wall);
    let late: Vec<(u8, u32)> = sends(&mut p.fleet)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                Some((sp.target_system, sp.time_boot_ms))
            }
            _ => None,
        })
        .collect();
    let mut targets: Vec<u8> = late.iter().map(|(t, _)| *t).collect();
    targets.sort_unstable();
    assert_eq!(targets, ids.to_vec(), "one setpoint each after the stall");
    assert_eq!(p.setpoints.len(), n);
    p.setpoints.extend(late);
    p.run(p.wall + Duration::from_millis(500));
    for (id, last) in ids.iter().zip(before) {
        let after: Vec<u32> = p.stamps(*id).into_iter().filter(|&b| b > last).collect();
        // The stalled one (due at last + 50, sent 175 ms late), then on the old grid from
        // last + 250 ms on (`last` itself was up to 3 ms late on its slot).
        assert!(after.len() >= 8, "vehicle {id}: {after:?}");
        for (k, b) in after.iter().enumerate().skip(1) {
            let nominal = last + 50 * (k as u32 + 4);
            assert!(
                *b + 4 >= nominal && *b <= nominal + 4,
                "vehicle {id}: setpoint {k} after the stall at {b}, grid {nominal}"
            );
        }
    }
}

/// A vehicle whose telemetry arrives every few milliseconds is still ticked: its timers (here
/// the link-loss check once heartbeats stop while positions go on) run at their own pace.
#[test]
fn frequent_telemetry_does_not_starve_a_vehicles_timers() {
    let mut f = fleet(&[1], None);
    let mut v = Vehicle::new(1);
    let mut wall = Duration::from_secs(1);
    for _ in 0..40 {
        wall += Duration::from_millis(50);
        v.feed(&mut f, wall);
        f.tick_due(wall);
    }
    assert_eq!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::Ready)
    );
    // From now on positions every 5 ms, no heartbeat: the link times out after 3 s.
    for _ in 0..1000 {
        wall += Duration::from_millis(5);
        v.boot_ms += 5;
        let pos = MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            time_boot_ms: v.boot_ms,
            x: v.ned.0,
            y: v.ned.1,
            z: v.ned.2,
            ..Default::default()
        });
        f.handle_message(
            wall,
            &Incoming {
                sysid: SystemId(1),
                compid: ComponentId(1),
                msg: pos,
            },
        );
        if f.next_wakeup(wall) <= wall {
            f.tick_due(wall);
        }
    }
    assert_eq!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::LinkLost)
    );
}
