//! A chaotic schedule (issue 19 §3) in the vehicle machine, against the scripted autopilot:
//! the plan clock is W(σ) of the schedule clock σ — faster than the plan, slower, and back
//! along it — the setpoints' velocity is the plan's times the pace g = W', and nothing jumps.

use std::sync::Arc;

use crate::fake_autopilot::*;
use hyperpatrol::timing::warp::Warp;
use hyperpatrol::vehicle::{shared, Flavour, State, VehicleMachine};
use nalgebra::Vector3;

/// Knots 5 s apart: a speed-up to 1.2, a reversal down to −0.6, a dwell near 0.2.
fn warp() -> Warp {
    Warp::new(
        5.0,
        vec![1.0, 1.2, 0.4, -0.6, -0.3, 0.8, 1.0, 0.2, 0.9, 1.0, 0.4, 1.0],
    )
    .expect("a schedule")
}

/// A vehicle patrolling the 20 m circle (2 m/s) with `warp`, `secs` into its patrol: the fake
/// and the machine, where the patrol started (vehicle time, schedule time, plan time), and
/// the plan time after every tick.
fn warped(w: Option<Warp>, secs: f64) -> (Fake, VehicleMachine, (f64, f64, f64), Vec<f64>) {
    let mut f = Fake::new(Flavour::ArduPilot);
    let mut m = VehicleMachine::new(config(limits()), shared(circle(20.0)));
    m.set_warp(w.map(Arc::new));
    to_patrol(&mut f, &mut m);
    let start = (f.boot, m.schedule_time(), m.plan_time());
    let mut clock = Vec::new();
    for _ in 0..(secs / 0.05).round() as usize {
        m.observe_neighbours(&[]);
        f.run(&mut m, 0.05);
        clock.push(m.plan_time());
    }
    (f, m, start, clock)
}

#[test]
fn the_plan_clock_is_the_schedules_plan_time_and_turns_back() {
    let w = warp();
    let (f, m, (v0, s0, p0), clock) = warped(Some(w.clone()), 60.0);
    assert_eq!(m.state(), State::Patrol);
    // The schedule clock ran with the vehicle's; the plan clock moved by W's change over it.
    let elapsed = f.boot - v0;
    assert!((m.schedule_time() - s0 - elapsed).abs() < 0.05);
    let want = p0 + w.plan_time(s0 + elapsed) - w.plan_time(s0);
    let got = m.plan_time();
    assert!(
        (got - want).abs() < 0.02,
        "plan clock {got:.3} s, the schedule says {want:.3} s"
    );
    // Back along the plan for a while (the reversal), then on again.
    let back = clock.windows(2).filter(|p| p[1] < p[0] - 1e-9).count();
    assert!(back > 60, "turned back on {back} ticks");
    assert!(got > 30.0, "and on again: {got:.1} s");
    // Without the schedule the clock runs at the plan's own pace.
    let (g, bare, (b0, _, q0), _) = warped(None, 40.0);
    assert!((bare.plan_time() - q0 - (g.boot - b0)).abs() < 0.05);
}

#[test]
fn the_setpoints_move_at_the_plans_speed_times_the_pace_without_a_jump() {
    let w = warp();
    let (f, m, (v0, _, _), _) = warped(Some(w.clone()), 60.0);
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
    // The circle's speed is 2 m/s: the setpoint velocity is 2·|g(σ)|, up to 2.4 m/s, down
    // to a stop where the schedule turns back.
    let speeds: Vec<f64> = sps.iter().map(|(_, _, v)| v.norm()).collect();
    let lo = speeds.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = speeds.iter().copied().fold(0.0, f64::max);
    assert!(
        lo < 0.1 && hi < 2.4 + 0.02 && hi > 2.3,
        "speeds {lo:.3}..{hi:.3} m/s"
    );
    // The circle is flown counter-clockwise seen from above (ENU): turning back flies it the
    // other way, clockwise, for a while. The setpoints are NED: ENU z = −down.
    let clockwise = sps
        .iter()
        .filter(|(_, p, v)| {
            let (e, n) = (p.y, p.x);
            let (ve, vn) = (v.y, v.x);
            e * vn - n * ve < -0.5 // the ENU z of r × v, negative: clockwise
        })
        .count();
    assert!(clockwise > 40, "{clockwise} setpoints flown back");
    // The speed sent matches the plan's at the pace of the schedule time reached.
    let (_, _, last_v) = sps[sps.len() - 1];
    let pace = w.pace(m.schedule_time()).0.abs();
    assert!(
        (last_v.norm() - 2.0 * pace).abs() < 0.05,
        "{} vs {}",
        last_v.norm(),
        2.0 * pace
    );
    // No jump: consecutive setpoints (20 Hz) at most 2.4 m/s apart, velocity steps small.
    for pair in sps.windows(2) {
        let (t0, p0, v0) = pair[0];
        let (t1, p1, v1) = pair[1];
        let dt = t1 - t0;
        assert!(
            (p1 - p0).norm() <= 2.4 * dt + 0.01,
            "jump of {:.3} m",
            (p1 - p0).norm()
        );
        assert!(
            (v1 - v0).norm() <= 0.1,
            "velocity step {:.3} m/s",
            (v1 - v0).norm()
        );
    }
}
