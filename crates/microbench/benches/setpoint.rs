//! CPU cost of one setpoint on the daemon's hot path (SPEC §7: "a few microseconds").
//! Run: `cargo bench -p hyperpatrol-microbench --bench setpoint`.
//!
//! - `plan sample`: `Plan::sample(t)` of a smooth 201-waypoint plan.
//! - `setpoint message`: sample + ENU→NED + SET_POSITION_TARGET_LOCAL_NED + MAVLink 2 encoding
//!   (`mavio::encode_v2`): what the machine and the link do for every setpoint.
//! - `vehicle tick (setpoint due)`: one `VehicleMachine::tick` in Patrol that sends a setpoint
//!   (plus draining its outputs), with the 50 Hz cadence of a real run and the telemetry a
//!   fake ArduPilot sends (heartbeat 1 Hz, LOCAL_POSITION_NED 5 Hz) fed in between, amortised.
//! - `vehicle tick (nothing due)`: a tick between setpoints (the fleet no longer ticks
//!   machines that are not due, so a run pays this only for its 100 ms timer polls).
//! - `fleet tick_due, 250 vehicles`: the daemon's fleet loop without I/O, per setpoint: 250
//!   patrolling machines due together, one `Fleet::tick_due` per 20 ms serving all of them,
//!   with their telemetry (heartbeat 1 Hz, LOCAL_POSITION_NED 5 Hz each) fed in between.

use std::hint::black_box;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use hyperpatrol::daemon::{
    DaemonComponent, Fleet, FleetOutput, Incoming, Settings, YawMode, DAEMON_COMPONENT,
};
use hyperpatrol::mavio::{encode_v2, FrameHeader};
use hyperpatrol::mission::Mission;
use hyperpatrol::plan::{plan_mission, Plan};
use hyperpatrol::vehicle::{
    ComponentId, EndAction, MavMessage, Origin, SafetyLimits, State, SystemId, VehicleCommand,
    VehicleConfig, VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;

const RATE_HZ: f64 = 50.0;
const SYSID: u8 = 1;

/// The mission of `bench/stream/run.sh` (100 vehicles on a 100 m circle), vehicle 1 only.
fn plan() -> Plan {
    let src = r#"
name = "setpoint-bench"
[origin]
frame = "local"
[contour]
kind = "circle"
radius = 100.0
z = 15.0
steps = 200
[map]
kind = "ndmh"
scale = 0.5
[timing]
mode = "smooth"
cruise_speed = 5.0
max_speed = 8.0
max_accel = 3.0
[stream]
rate_hz = 50
[safety]
max_radius = 120.0
min_alt = 2.0
max_alt = 40.0
[[vehicle]]
id = 1
home = [0.0, 0.0, 0.0]
"#;
    let m = match Mission::from_toml_str(src) {
        Ok(m) => m,
        Err(e) => panic!("bench mission: {e}"),
    };
    match plan_mission(&m) {
        Ok(mut p) if !p.is_empty() => p.swap_remove(0),
        Ok(_) => panic!("bench mission has no vehicle"),
        Err(e) => panic!("bench plan: {e}"),
    }
}

/// What a patrolling `VehicleMachine` builds for a setpoint (its own builder), then the link's
/// encoding.
fn setpoint_frame(m: &VehicleMachine, plan: &Plan, t: f64, seq: u8) -> usize {
    let Some(msg) = m.setpoint_message(&hyperpatrol::vehicle::Trajectory::sample(plan, t), t)
    else {
        panic!("no setpoint message in the local frame");
    };
    let header = FrameHeader {
        system: SystemId(199),
        component: ComponentId(191),
        sequence: seq,
    };
    encode_v2(header, &msg).len()
}

/// A scripted ArduPilot for one machine: armed in GUIDED, follows every setpoint exactly.
struct Fake {
    wall: Duration,
    boot: f64,
    pos_ned: Vector3<f64>,
    next_hb: f64,
    next_pos: f64,
}

impl Fake {
    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            custom_mode: 4,
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | mav::MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED,
            system_status: mav::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn position(&self) -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            // Whole milliseconds of its own clock, as an autopilot stamps them.
            time_boot_ms: (self.boot * 1000.0).round() as u32,
            x: self.pos_ned.x as f32,
            y: self.pos_ned.y as f32,
            z: self.pos_ned.z as f32,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
        })
    }

    /// Advances `dt` seconds (vehicle = wall), delivers due telemetry, ticks, follows the
    /// setpoints. Returns how many setpoints the tick sent.
    fn step(&mut self, m: &mut VehicleMachine, dt: f64) -> usize {
        self.boot += dt;
        self.wall += Duration::from_secs_f64(dt);
        if self.boot >= self.next_hb {
            self.next_hb += 1.0;
            m.handle_message(self.wall, ComponentId(1), &Self::heartbeat());
        }
        if self.boot >= self.next_pos {
            self.next_pos += 0.2;
            let p = self.position();
            m.handle_message(self.wall, ComponentId(1), &p);
        }
        m.tick(self.wall);
        let mut sent = 0;
        for o in m.drain_outputs() {
            if let hyperpatrol::vehicle::Output::Send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
                sp,
            )) = o
            {
                self.pos_ned = Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
                sent += 1;
            }
        }
        sent
    }
}

/// A machine in Patrol (driven there by the fake, as `tests/vehicle_machine.rs` does), and
/// its fake, one setpoint period after the last setpoint.
fn patrolling(traj: &Arc<Plan>) -> (VehicleMachine, Fake) {
    patrolling_as(traj, SYSID)
}

fn patrolling_as(traj: &Arc<Plan>, sysid: u8) -> (VehicleMachine, Fake) {
    let first = traj.sample(0.0).pos;
    let home = Vector3::new(first.x, first.y, 0.0);
    let cfg = VehicleConfig {
        sysid: SystemId(sysid),
        home_enu: home,
        origin: Origin::Local,
        safety: SafetyLimits {
            max_radius: 120.0,
            min_alt: 2.0,
            max_alt: 40.0,
            max_tracking_error: 5.0,
            tracking_grace: 2.0,
            link_timeout: 3.0,
            end_action: EndAction::Hold,
            takeoff_alt: None,
        },
        rate_hz: RATE_HZ,
        cruise_speed: 5.0,
        max_speed: 8.0,
        max_acc: 3.0,
        guard: Default::default(),
    };
    let shared: hyperpatrol::vehicle::SharedTrajectory = traj.clone();
    let mut m = VehicleMachine::new(cfg, shared);
    let mut f = Fake {
        wall: Duration::from_secs(100),
        boot: 50.0,
        pos_ned: Vector3::new(0.0, 0.0, -first.z),
        next_hb: 50.0,
        next_pos: 50.0,
    };
    let dt = 1.0 / RATE_HZ;
    for _ in 0..100 {
        f.step(&mut m, dt);
        if m.state() == State::Ready {
            break;
        }
    }
    if let Err(e) = m.command(f.wall, VehicleCommand::Start) {
        panic!("start refused: {e}");
    }
    for _ in 0..1000 {
        f.step(&mut m, dt);
        if m.state() == State::Patrol {
            break;
        }
    }
    assert_eq!(m.state(), State::Patrol, "the machine did not reach Patrol");
    (m, f)
}

/// `n` machines in Patrol on the same plan and clock (so due together), as one fleet, and
/// the fake that drove them (its clock and position are every vehicle's).
fn patrolling_fleet(traj: &Arc<Plan>, n: u8) -> (Fleet, Fake) {
    let mut fake = None;
    let machines = (1..=n)
        .map(|id| {
            let (m, f) = patrolling_as(traj, id);
            fake = Some(f);
            m
        })
        .collect();
    let settings = Settings {
        scale: 0.5,
        speed: 5.0,
        rate_hz: RATE_HZ,
        yaw_mode: YawMode::FaceAxis,
        start_tow: None,
        feedforward: true,
    };
    // Above the vehicles' ids 1..=250, as `bench/stream/run.sh` runs the daemon.
    let component = DaemonComponent::new(SystemId(254), DAEMON_COMPONENT, settings);
    let fleet = match Fleet::new(component, machines, None, false) {
        Ok(f) => f,
        Err(e) => panic!("bench fleet: {e}"),
    };
    match fake {
        Some(f) => (fleet, f),
        None => panic!("empty bench fleet"),
    }
}

/// One 20 ms period of the fleet: telemetry of every vehicle when due, one `tick_due`.
/// Returns the setpoints sent.
fn fleet_period(fleet: &mut Fleet, f: &mut Fake, n: u8) -> usize {
    let dt = 1.0 / RATE_HZ;
    f.boot += dt;
    f.wall += Duration::from_secs_f64(dt);
    let mut feed = Vec::new();
    if f.boot >= f.next_hb {
        f.next_hb += 1.0;
        feed.push(Fake::heartbeat());
    }
    if f.boot >= f.next_pos {
        f.next_pos += 0.2;
        feed.push(f.position());
    }
    for msg in feed {
        for id in 1..=n {
            let inc = Incoming {
                sysid: SystemId(id),
                compid: ComponentId(1),
                msg: msg.clone(),
            };
            fleet.handle_message(f.wall, &inc);
        }
    }
    fleet.tick_due(f.wall);
    let mut sent = 0;
    for o in fleet.drain_outputs() {
        if let FleetOutput::Send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)) = o {
            // Every vehicle flies the same plan from the same home: one position for all.
            f.pos_ned = Vector3::new(f64::from(sp.x), f64::from(sp.y), f64::from(sp.z));
            sent += 1;
        }
    }
    sent
}

fn bench_setpoint(c: &mut Criterion) {
    let plan = plan();
    let dur = plan.duration();
    let mut g = c.benchmark_group("setpoint");

    let mut t = 0.0;
    g.bench_function("plan sample", |b| {
        b.iter(|| {
            t = (t + 1.0 / RATE_HZ) % dur;
            black_box(plan.sample(black_box(t)))
        })
    });

    let traj = Arc::new(plan.clone());
    let (machine, _) = patrolling(&traj);
    let mut t = 0.0;
    let mut seq = 0u8;
    g.bench_function("setpoint message (sample + NED + encode_v2)", |b| {
        b.iter(|| {
            t = (t + 1.0 / RATE_HZ) % dur;
            seq = seq.wrapping_add(1);
            black_box(setpoint_frame(&machine, &plan, black_box(t), seq))
        })
    });

    // The plan lasts ~250 s = 12,500 setpoints: fresh machines are made (untimed) as needed.
    let chunk = ((dur - 20.0) * RATE_HZ) as u64;
    g.bench_function("vehicle tick in Patrol (setpoint due)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let n = left.min(chunk);
                let (mut m, mut f) = patrolling(&traj);
                let mut sent = 0u64;
                let t0 = Instant::now();
                for _ in 0..n {
                    sent += black_box(f.step(&mut m, 1.0 / RATE_HZ)) as u64;
                }
                total += t0.elapsed();
                assert_eq!(m.state(), State::Patrol);
                // One setpoint per tick (the first may land a hair early and wait a tick).
                assert!(sent + 1 >= n, "{sent} setpoints in {n} ticks");
                left -= n;
            }
            total
        })
    });

    g.bench_function("vehicle tick in Patrol (nothing due)", |b| {
        b.iter_custom(|iters| {
            let (mut m, mut f) = patrolling(&traj);
            // Just after a setpoint: ticks 1 µs of wall apart never reach the next one
            // (1 s of ticks at most, then a fresh period).
            f.step(&mut m, 1.0 / RATE_HZ);
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let n = left.min(10_000);
                let t0 = Instant::now();
                for _ in 0..n {
                    f.wall += Duration::from_nanos(1000);
                    m.tick(black_box(f.wall));
                    black_box(m.drain_outputs().count());
                }
                total += t0.elapsed();
                // Vehicle time follows the wall time spent, then one period with telemetry
                // (so the link never times out and the next chunk starts after a setpoint).
                f.boot += n as f64 * 1e-6;
                f.step(&mut m, 1.0 / RATE_HZ);
                left -= n;
            }
            total
        })
    });

    const FLEET: u8 = 250;
    g.bench_function("fleet tick_due, 250 vehicles (per setpoint)", |b| {
        b.iter_custom(|iters| {
            let periods = iters.div_ceil(u64::from(FLEET));
            let mut total = Duration::ZERO;
            let mut left = periods;
            while left > 0 {
                let n = left.min(chunk);
                let (mut fleet, mut f) = patrolling_fleet(&traj, FLEET);
                let mut sent = 0u64;
                let t0 = Instant::now();
                for _ in 0..n {
                    sent += black_box(fleet_period(&mut fleet, &mut f, FLEET)) as u64;
                }
                total += t0.elapsed();
                let want = n * u64::from(FLEET);
                assert!(
                    sent + u64::from(FLEET) >= want,
                    "{sent} setpoints, {want} due"
                );
                left -= n;
            }
            // Per setpoint, as the group's other cases.
            total.mul_f64(iters as f64 / (periods * u64::from(FLEET)) as f64)
        })
    });
    g.finish();
}

criterion_group!(benches, bench_setpoint);
criterion_main!(benches);
