//! A chaotic schedule (issue 19 §3) in the vehicle machine, against the scripted autopilot:
//! the plan clock runs at the schedule's pace f(p), the setpoints' velocity is the plan's
//! times f, and nothing jumps.

use std::sync::Arc;

use crate::fake_autopilot::*;
use hyperpatrol::timing::warp::Warp;
use hyperpatrol::vehicle::{shared, Flavour, State, VehicleMachine};
use nalgebra::Vector3;

fn warp() -> Warp {
    Warp {
        period: 5.0,
        min_pace: 0.4,
        knots: vec![1.0, 0.2, 0.9, 0.0, 0.6, 1.0, 0.3, 0.8, 0.1, 0.5, 1.0, 0.4],
    }
}

/// A vehicle patrolling the 20 m circle (2 m/s) with `warp`, `secs` into its patrol: the fake
/// and the machine, and where the patrol started (vehicle time, plan time).
fn warped(w: Option<Warp>, secs: f64) -> (Fake, VehicleMachine, (f64, f64)) {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = VehicleMachine::new(config(limits()), shared(circle(20.0)));
    m.set_warp(w.map(Arc::new));
    to_patrol(&mut f, &mut m);
    let start = (f.boot, m.plan_time());
    for _ in 0..(secs / 0.05).round() as usize {
        m.observe_neighbours(&[]);
        f.run(&mut m, 0.05);
    }
    (f, m, start)
}

#[test]
fn the_plan_clock_runs_at_the_schedules_pace() {
    let w = warp();
    let (f, m, (v0, p0)) = warped(Some(w.clone()), 40.0);
    assert_eq!(m.state(), State::Patrol);
    // From the patrol's start at plan time p0 (a few ticks in), dp/dt = f(p).
    let mut p = p0;
    let mut done = 0.0;
    while done < f.boot - v0 - 1e-9 {
        let h = (0.005_f64).min(f.boot - v0 - done);
        p = w.advance(p, h);
        done += h;
    }
    let got = m.plan_time();
    assert!(
        (got - p).abs() < 0.05,
        "plan clock {got:.3} s, the schedule says {p:.3} s"
    );
    assert!(
        got < 0.95 * (f.boot - v0),
        "not slowed: {got:.1} s in {:.1} s",
        f.boot - v0
    );
    // Without the schedule the clock runs at the plan's own pace.
    let (g, bare, (b0, q0)) = warped(None, 40.0);
    assert!((bare.plan_time() - q0 - (g.boot - b0)).abs() < 0.05);
}

#[test]
fn the_setpoints_move_at_the_plans_speed_times_the_pace_without_a_jump() {
    let w = warp();
    let (f, m, (v0, _)) = warped(Some(w.clone()), 40.0);
    let sps: Vec<(f64, Vector3<f64>, Vector3<f64>)> = f
        .sent
        .iter()
        .filter(|s| s.vt > v0 + 1.0 && is_setpoint(&s.msg))
        .filter_map(|s| {
            let sp = local(&s.msg)?;
            let vel = Vector3::new(f64::from(sp.vx), f64::from(sp.vy), f64::from(sp.vz));
            Some((s.vt, sp_ned(s), vel))
        })
        .collect();
    assert!(sps.len() > 500, "{} setpoints", sps.len());
    // The circle's speed is 2 m/s: the setpoint velocity is 2·f(p), between 0.8 and 2 m/s.
    let speeds: Vec<f64> = sps.iter().map(|(_, _, v)| v.norm()).collect();
    let lo = speeds.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = speeds.iter().copied().fold(0.0, f64::max);
    assert!(
        lo > 0.8 - 0.02 && hi < 2.0 + 0.02,
        "speeds {lo:.3}..{hi:.3} m/s"
    );
    assert!(
        hi - lo > 0.8,
        "the pace hardly changed: {lo:.3}..{hi:.3} m/s"
    );
    // The speed sent matches the plan's at the pace of the plan time reached.
    let (_, _, last_v) = sps[sps.len() - 1];
    let pace = w.pace(m.plan_time()).0;
    assert!(
        (last_v.norm() - 2.0 * pace).abs() < 0.05,
        "{} vs {}",
        last_v.norm(),
        2.0 * pace
    );
    // No jump: consecutive setpoints (20 Hz) at most 2 m/s apart, velocity steps small.
    for pair in sps.windows(2) {
        let (t0, p0, v0) = pair[0];
        let (t1, p1, v1) = pair[1];
        let dt = t1 - t0;
        assert!(
            (p1 - p0).norm() <= 2.0 * dt + 0.01,
            "jump of {:.3} m",
            (p1 - p0).norm()
        );
        assert!(
            (v1 - v0).norm() <= 0.05,
            "velocity step {:.3} m/s",
            (v1 - v0).norm()
        );
    }
}
