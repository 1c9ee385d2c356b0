//! The adaptive feed-forward through the vehicle machine: a scripted autopilot that flies its
//! setpoints with a PX4-like position law (gains the daemon does not know) against drag,
//! reporting position, velocity and attitude as PX4 does.

use crate::fake_autopilot;

use fake_autopilot::*;
use hyperpatrol::vehicle::{
    shared, ComponentId, Flavour, MavMessage, Output, State, TrackRow, Trajectory, VehicleCommand,
    VehicleMachine,
};
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use std::time::Duration;

const GRAVITY: f64 = 9.80665;

/// r = 20 m at 5 m/s.
fn fast_circle() -> Circle {
    Circle {
        radius: 20.0,
        z: 15.0,
        omega: 0.25,
        duration: 600.0,
    }
}

/// A point mass with linear drag `c` (1/s) under PX4's default horizontal gains, its thrust
/// lagging the command by 0.1 s; NED.
struct Dragged {
    c: f64,
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    thrust: Vector3<f64>,
    integ: Vector3<f64>,
    target: Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)>,
}

impl Dragged {
    fn step(&mut self, dt: f64) {
        let Some((p, v, a)) = self.target else {
            return;
        };
        let ev = v + (p - self.pos) * 0.95 - self.vel;
        self.integ += ev * (0.4 * dt);
        let u = ev * 1.8 + self.integ + a;
        self.thrust += (u - self.thrust) * (dt / 0.1);
        let acc = self.thrust - self.vel * self.c;
        self.vel += acc * dt;
        self.pos += self.vel * dt;
    }

    /// ATTITUDE of the thrust direction (NED thrust = thrust − g·down), heading north.
    fn attitude(&self, time_boot_ms: u32) -> MavMessage {
        let t = (self.thrust - Vector3::new(0.0, 0.0, GRAVITY)).normalize();
        // Thrust (NED) = −body z; at yaw 0 body z = (sin p·cos r, −sin r, cos p·cos r).
        let (bx, by, bz) = (-t.x, -t.y, -t.z);
        MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
            time_boot_ms,
            roll: (-by).asin() as f32,
            pitch: bx.atan2(bz) as f32,
            yaw: 0.0,
            ..Default::default()
        })
    }
}

struct Flight {
    rows: Vec<TrackRow>,
    /// (vehicle time, acceleration sent, NED).
    sent_acc: Vec<(f64, Vector3<f64>)>,
}

/// Starts a PX4 patrol of the fast circle, then flies `secs` of it on the dragged vehicle.
fn fly(c: f64, feedforward: bool, secs: f64, pause_at: Option<f64>) -> (Flight, VehicleMachine) {
    fly_as(Flavour::Px4, c, feedforward, secs, pause_at)
}

/// [`fly`] with an autopilot of `flavour` (the vehicle's law is PX4's either way).
fn fly_as(
    flavour: Flavour,
    c: f64,
    feedforward: bool,
    secs: f64,
    pause_at: Option<f64>,
) -> (Flight, VehicleMachine) {
    let plan = fast_circle();
    let mut f = Fake::new(flavour);
    let mut m = machine(shared(plan), limits());
    m.set_feedforward(feedforward);
    to_patrol(&mut f, &mut m);
    f.rows.clear();
    let first = plan.sample(m.plan_time());
    let mut quad = Dragged {
        c,
        pos: f.pos_ned,
        vel: Vector3::new(first.vel.y, first.vel.x, -first.vel.z),
        thrust: Vector3::zeros(),
        integ: Vector3::zeros(),
        target: None,
    };
    let mut out = Flight {
        rows: Vec::new(),
        sent_acc: Vec::new(),
    };
    let dt = 0.005;
    let (mut next_pos, mut next_hb) = (f.boot, f.boot);
    for _ in 0..(secs / dt) as usize {
        f.boot += dt;
        f.wall += Duration::from_secs_f64(dt);
        quad.step(dt);
        let ms = (f.boot * 1000.0) as u32;
        if f.boot >= next_hb {
            next_hb += 1.0;
            m.handle_message(f.wall, ComponentId(1), &f.heartbeat());
        }
        if f.boot >= next_pos {
            next_pos += 0.05;
            let p = MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: quad.pos.x as f32,
                y: quad.pos.y as f32,
                z: quad.pos.z as f32,
                vx: quad.vel.x as f32,
                vy: quad.vel.y as f32,
                vz: quad.vel.z as f32,
            });
            m.handle_message(f.wall, ComponentId(1), &p);
            m.handle_message(f.wall, ComponentId(1), &quad.attitude(ms));
        }
        if pause_at.is_some_and(|t| f.boot >= t && m.state() == State::Patrol) {
            m.command(f.wall, VehicleCommand::Pause).expect("pause");
        }
        m.tick(f.wall);
        for o in m.drain_outputs().collect::<Vec<_>>() {
            match o {
                Output::Send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)) => {
                    let v3 = |x: f32, y: f32, z: f32| {
                        Vector3::new(f64::from(x), f64::from(y), f64::from(z))
                    };
                    let acc = v3(sp.afx, sp.afy, sp.afz);
                    quad.target = Some((v3(sp.x, sp.y, sp.z), v3(sp.vx, sp.vy, sp.vz), acc));
                    out.sent_acc.push((f.boot, acc));
                }
                Output::Row(r) => out.rows.push(r),
                _ => {}
            }
        }
    }
    (out, m)
}

fn rms_after(rows: &[TrackRow], t0: f64) -> f64 {
    let e: Vec<f64> = rows
        .iter()
        .filter(|r| r.vehicle_time >= t0 && r.state == State::Patrol)
        .filter_map(|r| r.tracking_error)
        .collect();
    assert!(e.len() > 100, "{} samples", e.len());
    (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
}

#[test]
fn learns_the_drag_and_tracks_the_plan() {
    let (with, m) = fly(1.0, true, 90.0, None);
    let e = m.feedforward();
    assert!(e.drag_converged && (e.drag - 1.0).abs() < 0.05, "{e:?}");
    let (without, off) = fly(1.0, false, 90.0, None);
    // Switched off, it still learns (to apply a settled estimate when switched on).
    assert!(off.feedforward().drag_converged, "{:?}", off.feedforward());
    let t0 = with.rows[0].vehicle_time + 60.0;
    let (a, b) = (rms_after(&with.rows, t0), rms_after(&without.rows, t0));
    println!("RMS {a:.3} m with the feed-forward, {b:.3} m without; learnt {e:?}");
    assert!(a < 0.25 * b, "RMS {a:.3} m with, {b:.3} m without");
    let plan = fast_circle();
    for r in with.rows.iter().filter(|r| r.vehicle_time > t0) {
        // The row's setpoint is the plan's; the correction is logged beside it.
        let s = plan.sample(r.plan_time);
        assert!((r.setpoint.pos - s.pos).norm() < 1e-9, "{r:?}");
        assert!((r.setpoint.acc - s.acc).norm() < 1e-9, "{r:?}");
        let ff = r.feedforward;
        assert!(ff.drag > 0.95 && ff.advance >= 0.0, "{ff:?}");
        // Drag along the velocity: 5 m/s at ~1 /s (plus what the time advance changes).
        assert!((ff.acc.norm() - 5.0).abs() < 0.5, "{ff:?}");
    }
    // What went out: the plan's acceleration (1.25 m/s² inwards) plus ~5 m/s² of drag.
    let late: Vec<_> = with.sent_acc.iter().filter(|(t, _)| *t > t0).collect();
    assert!(
        late.iter().all(|(_, a)| a.norm() > 4.5),
        "{:?}",
        late.first()
    );
    let plain: Vec<_> = without.sent_acc.iter().filter(|(t, _)| *t > t0).collect();
    assert!(plain.iter().all(|(_, a)| (a.norm() - 1.25).abs() < 0.01));
    for r in without.rows.iter().filter(|r| r.vehicle_time > t0) {
        assert_eq!(r.feedforward.acc, Vector3::zeros());
        assert_eq!(r.feedforward.advance, 0.0);
    }
}

#[test]
fn ardupilot_is_sent_no_drag() {
    // ArduCopter integrates its target with the acceleration field (AC_PosControl), so a
    // drag term there runs the target ahead: the drag is learnt and logged, not sent.
    let (fl, m) = fly_as(Flavour::ArduPilot, 1.0, true, 90.0, None);
    let e = m.feedforward();
    assert!(e.drag_converged && (e.drag - 1.0).abs() < 0.05, "{e:?}");
    let t0 = fl.rows[0].vehicle_time + 60.0;
    let late: Vec<_> = fl.sent_acc.iter().filter(|(t, _)| *t > t0).collect();
    assert!(late.len() > 100, "{}", late.len());
    // The plan's 1.25 m/s² inwards, sampled at most the time advance ahead.
    assert!(
        late.iter().all(|(_, a)| (a.norm() - 1.25).abs() < 0.01),
        "{:?}",
        late[0]
    );
    for r in fl.rows.iter().filter(|r| r.vehicle_time > t0) {
        assert!(
            (r.feedforward.drag - 1.0).abs() < 0.05,
            "{:?}",
            r.feedforward
        );
        // What was sent is the plan's own acceleration, a little ahead: no drag on it.
        let sent = r.setpoint.acc + r.feedforward.acc;
        assert!((sent.norm() - 1.25).abs() < 0.01, "{:?}", r.feedforward);
    }
}

#[test]
fn a_pause_freezes_the_estimate_and_fades_the_correction() {
    let (fl, m) = fly(1.0, true, 80.0, Some(110.0));
    assert_eq!(
        m.state(),
        State::Paused(hyperpatrol::vehicle::HoldReason::Commanded)
    );
    let paused_at = fl
        .rows
        .iter()
        .find(|r| matches!(r.state, State::Paused(_)))
        .map(|r| r.vehicle_time)
        .expect("paused");
    let later: Vec<_> = fl
        .rows
        .iter()
        .filter(|r| r.vehicle_time > paused_at + 2.0)
        .collect();
    assert!(!later.is_empty());
    let learnt = later[0].feedforward;
    for r in &later {
        // Nothing is added to the hold, and nothing is learnt from it.
        assert_eq!(r.feedforward.acc, Vector3::zeros(), "{r:?}");
        assert_eq!(r.feedforward.advance, 0.0);
        assert_eq!(
            (r.feedforward.drag, r.feedforward.lag),
            (learnt.drag, learnt.lag)
        );
    }
    assert!((learnt.drag - 1.0).abs() < 0.05, "{learnt:?}");
}
