//! Keep-outs in the vehicle machine (issue 22), against the scripted fake autopilot: no
//! setpoint goes within a keep-out's margin, and a vehicle reported deep inside one is held,
//! then given the mission's end action, as the geofence does.

use std::sync::Arc;

use crate::fake_autopilot::*;
use hyperpatrol::keepout::{Keepout, Shape};
use hyperpatrol::vehicle::{shared, EndAction, Flavour, HoldReason, State, VehicleEvent};
use nalgebra::Vector3;

/// The fake's home in mission ENU (setpoints are NED from it).
const HOME: Vector3<f64> = Vector3::new(30.0, -5.0, 0.0);

fn ball(centre: Vector3<f64>, radius: f64, margin: f64) -> Arc<[Keepout]> {
    Arc::from(vec![Keepout {
        name: "mast".into(),
        shape: Shape::Sphere { centre, radius },
        margin,
    }])
}

fn enu(s: &Sent) -> Vector3<f64> {
    let n = sp_ned(s);
    HOME + Vector3::new(n.y, n.x, -n.z)
}

#[test]
fn no_setpoint_enters_a_margin_and_the_vehicle_holds_before_it() {
    // On the 20 m circle 0.6 rad ahead of the start: reached after about 6 s at 2 m/s.
    let c = Vector3::new(20.0 * 0.6f64.cos(), 20.0 * 0.6f64.sin(), 15.0);
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), limits());
    m.set_keepouts(ball(c, 1.0, 1.5));
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 20.0);
    let setpoints: Vec<_> = f.sent.iter().filter(|s| is_setpoint(&s.msg)).collect();
    assert!(setpoints.len() > 100);
    for s in setpoints {
        let d = (enu(s) - c).norm();
        assert!(d >= 2.5 - 1e-3, "a setpoint {d:.2} m from the centre");
    }
    assert_eq!(m.state(), State::Paused(HoldReason::Geofence));
    assert!(f.events.iter().any(|e| matches!(e,
        VehicleEvent::Notice { text, .. } if text.contains("inside keep-out \"mast\""))));
}

#[test]
fn a_vehicle_blown_into_a_keepout_is_held_then_ended() {
    let mut safety = limits();
    safety.end_action = EndAction::Rtl;
    let c = Vector3::new(-10.0, -10.0, 15.0);
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = machine(shared(circle(20.0)), safety);
    m.set_keepouts(ball(c, 2.0, 2.0));
    to_patrol(&mut f, &mut m);
    f.run(&mut m, 2.0);
    assert_eq!(
        m.state(),
        State::Patrol,
        "the plan is far from the keep-out"
    );
    // Inside the margin but not half of it: room for tracking error, the patrol goes on.
    let graze = c + Vector3::new(3.5, 0.0, 0.0) - HOME;
    f.stuck = true;
    f.pos_ned = Vector3::new(graze.y, graze.x, -graze.z);
    f.run(&mut m, 0.5);
    assert_eq!(m.state(), State::Patrol);
    // 0.5 m from the volume: held, named, then the end action.
    let deep = c + Vector3::new(2.5, 0.0, 0.0) - HOME;
    f.pos_ned = Vector3::new(deep.y, deep.x, -deep.z);
    f.run(&mut m, 0.5);
    assert_eq!(m.state(), State::Paused(HoldReason::Geofence));
    assert!(f.events.iter().any(|e| matches!(e,
        VehicleEvent::Transition { reason, .. } if reason.contains("vehicle inside keep-out \"mast\""))));
    f.run(&mut m, 11.0);
    assert_eq!(m.state(), State::Ending(EndAction::Rtl));
}
