//! Closed-loop dynamics of the simulator: physics + cascade controller, in simulated time only.

use std::f64::consts::PI;

use hyperpatrol_sim::control::{ControlLimits, Controller, Setpoint};
use hyperpatrol_sim::model::{QuadModel, GRAVITY};
use hyperpatrol_sim::physics::{BodyState, Environment, Quad};
use nalgebra::Vector3;
use proptest::prelude::*;

const DT: f64 = 1.0 / 400.0;

struct Sim {
    quad: Quad,
    ctrl: Controller,
    t: f64,
}

impl Sim {
    fn new(model: &str) -> Sim {
        Sim::with_env(model, Environment::default(), 1)
    }

    fn with_env(model: &str, env: Environment, seed: u64) -> Sim {
        let m = QuadModel::by_name(model).expect("model exists");
        Sim {
            ctrl: Controller::new(&m),
            quad: Quad::new(m, env, seed),
            t: 0.0,
        }
    }

    fn step(&mut self, sp: &Setpoint) {
        let cmd = self.ctrl.update(sp, &self.quad.state, DT);
        self.quad.step(cmd, DT);
        self.t += DT;
    }

    /// Fly `secs` with a fixed setpoint, calling `each` after every step.
    fn run(&mut self, sp: &Setpoint, secs: f64, mut each: impl FnMut(&Sim)) {
        for _ in 0..steps(secs) {
            self.step(sp);
            each(self);
        }
    }

    fn state(&self) -> &BodyState {
        &self.quad.state
    }

    /// Take off and settle at `pos`.
    fn hover_at(&mut self, pos: Vector3<f64>, secs: f64) {
        self.run(&at(pos), secs, |_| {});
    }
}

fn steps(secs: f64) -> usize {
    (secs / DT).round() as usize
}

fn at(pos: Vector3<f64>) -> Setpoint {
    Setpoint {
        pos: Some(pos),
        ..Default::default()
    }
}

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

#[test]
fn hover_at_10m_drifts_less_than_5cm_over_60s() {
    for model in QuadModel::names() {
        let mut sim = Sim::new(model);
        let target = v(0.0, 0.0, -10.0);
        sim.hover_at(target, 15.0);
        let start = sim.state().pos;
        let mut drift: f64 = 0.0;
        let mut err: f64 = 0.0;
        sim.run(&at(target), 60.0, |s| {
            drift = drift.max((s.state().pos - start).norm());
            err = err.max((s.state().pos - target).norm());
        });
        println!("{model}: hover drift over 60 s {drift:.2e} m, max error {err:.2e} m");
        assert!(drift < 0.05, "{model}: drift {drift}");
        assert!(err < 0.05, "{model}: error {err}");
        assert!(!sim.state().landed);
    }
}

/// Overshoot (fraction of the step) and settle time (last moment outside 0.2 m) of a
/// 10 m north step from hover.
fn step_response(model: &str, limits: Option<ControlLimits>) -> (f64, f64, f64) {
    let mut sim = Sim::new(model);
    if let Some(l) = limits {
        sim.ctrl.limits = l;
    }
    sim.hover_at(v(0.0, 0.0, -10.0), 10.0);
    let target = v(10.0, 0.0, -10.0);
    let t0 = sim.t;
    let mut overshoot: f64 = 0.0;
    let mut settle = 0.0;
    let mut max_speed: f64 = 0.0;
    sim.run(&at(target), 15.0, |s| {
        let p = s.state().pos;
        overshoot = overshoot.max(p.x - 10.0);
        if (p - target).norm() > 0.2 {
            settle = s.t - t0;
        }
        max_speed = max_speed.max(s.state().vel.xy().norm());
    });
    (overshoot / 10.0, settle, max_speed)
}

#[test]
fn ten_metre_step_settles_within_5s_with_little_overshoot() {
    for model in QuadModel::names() {
        let (overshoot, settle, _) = step_response(model, None);
        println!(
            "{model}: 10 m step overshoot {:.1} %, settles (0.2 m) in {settle:.2} s",
            overshoot * 100.0
        );
        assert!(overshoot < 0.2, "{model}: overshoot {overshoot}");
        assert!(settle < 5.0, "{model}: settle {settle}");
    }
}

#[test]
fn takeoff_climb_honours_vertical_limits() {
    for (up, down) in [(5.0, 3.0), (1.5, 1.0)] {
        let mut sim = Sim::new("default");
        sim.ctrl.limits.max_speed_up = up;
        sim.ctrl.limits.max_speed_down = down;
        let mut max_up: f64 = 0.0;
        let mut max_alt: f64 = 0.0;
        sim.run(&at(v(0.0, 0.0, -20.0)), 25.0, |s| {
            max_up = max_up.max(-s.state().vel.z);
            max_alt = max_alt.max(-s.state().pos.z);
        });
        let alt = -sim.state().pos.z;
        let mut max_down: f64 = 0.0;
        sim.run(&at(v(0.0, 0.0, -5.0)), 25.0, |s| {
            max_down = max_down.max(s.state().vel.z)
        });
        println!(
            "limits up {up} down {down}: climb {max_up:.2} m/s, overshoot {:.3} m, descent {max_down:.2} m/s",
            max_alt - 20.0
        );
        assert!((alt - 20.0).abs() < 0.05, "{alt}");
        assert!(max_alt - 20.0 < 0.3, "overshoot {max_alt}");
        assert!(max_up < up * 1.08 && max_up > up * 0.9, "climb {max_up}");
        assert!(
            max_down < down * 1.08 && max_down > down * 0.9,
            "descent {max_down}"
        );
        assert!((sim.state().pos.z + 5.0).abs() < 0.05);
    }
}

#[test]
fn speed_limit_changes_behaviour() {
    let slow = ControlLimits {
        max_speed_xy: 2.0,
        ..ControlLimits::default()
    };
    let (_, settle_slow, vmax_slow) = step_response("default", Some(slow));
    let (_, settle_fast, vmax_fast) = step_response("default", None);
    println!("max speed {vmax_slow:.2} (limit 2) vs {vmax_fast:.2}");
    // A few percent over while the acceleration tapers (attitude lag), like real autopilots.
    assert!(vmax_slow < 2.0 * 1.08, "{vmax_slow}");
    assert!(vmax_fast > 4.0, "{vmax_fast}");
    assert!(settle_slow > settle_fast + 1.0);
}

#[test]
fn tilt_limit_holds_in_an_aggressive_step() {
    for max_tilt_deg in [35.0f64, 15.0] {
        let mut sim = Sim::new("default");
        sim.ctrl.limits.max_tilt = max_tilt_deg.to_radians();
        sim.ctrl.limits.max_accel_xy = 20.0;
        sim.hover_at(v(0.0, 0.0, -20.0), 8.0);
        let mut max_tilt: f64 = 0.0;
        let mut min_alt = f64::INFINITY;
        // A 60 m diagonal step plus an absurd acceleration feed-forward.
        let sp = Setpoint {
            pos: Some(v(60.0, -40.0, -20.0)),
            acc: Some(v(30.0, 0.0, 0.0)),
            ..Default::default()
        };
        sim.run(&sp, 6.0, |s| {
            max_tilt = max_tilt.max(s.state().tilt());
            min_alt = min_alt.min(-s.state().pos.z);
        });
        let max_tilt = max_tilt.to_degrees();
        println!(
            "tilt limit {max_tilt_deg}: max tilt {max_tilt:.2} deg, min altitude {min_alt:.2}"
        );
        assert!(
            max_tilt <= max_tilt_deg + 2.0,
            "{max_tilt} > {max_tilt_deg}"
        );
        assert!(
            max_tilt > max_tilt_deg - 5.0,
            "limit never reached: {max_tilt}"
        );
        assert!(min_alt > 18.0, "lost altitude: {min_alt}");
    }
}

#[test]
fn weak_motor_stays_upright() {
    for (model, health) in [("default", 0.55), ("paper", 0.55)] {
        let mut sim = Sim::new(model);
        let target = v(0.0, 0.0, -15.0);
        sim.hover_at(target, 8.0);
        sim.quad.motor_health[0] = health;
        let mut max_tilt: f64 = 0.0;
        let mut worst_alt: f64 = 0.0;
        let target2 = v(5.0, 5.0, -15.0);
        sim.run(&at(target), 10.0, |s| {
            max_tilt = max_tilt.max(s.state().tilt());
            worst_alt = worst_alt.max((s.state().pos.z - target.z).abs());
        });
        sim.run(&at(target2), 10.0, |s| {
            max_tilt = max_tilt.max(s.state().tilt());
            worst_alt = worst_alt.max((s.state().pos.z - target.z).abs());
        });
        let err = (sim.state().pos - target2).norm();
        println!(
            "{model} motor 1 at {health}: max tilt {:.1} deg, worst altitude error {worst_alt:.2} m, final error {err:.2} m, yaw rate {:.2} rad/s",
            max_tilt.to_degrees(),
            sim.state().rates.z
        );
        assert!(
            max_tilt < 60f64.to_radians(),
            "{model}: tilt {}",
            max_tilt.to_degrees()
        );
        assert!(worst_alt < 3.0, "{model}: altitude error {worst_alt}");
        assert!(err < 2.0, "{model}: position error {err}");
    }
}

/// Circle at `speed` with a smooth speed ramp; returns the RMS position error after the ramp.
fn circle_rms(model: &str, radius: f64, speed: f64, alt: f64) -> f64 {
    let mut sim = Sim::new(model);
    let centre = v(0.0, 0.0, -alt);
    sim.hover_at(centre + v(radius, 0.0, 0.0), 10.0);
    let ramp = 4.0;
    let laps = 2.0;
    let total = ramp + laps * 2.0 * PI * radius / speed;
    let mut theta: f64 = 0.0;
    let (mut sq, mut n) = (0.0, 0usize);
    let mut max_err: f64 = 0.0;
    for k in 0..steps(total) {
        let t = k as f64 * DT;
        // Speed ramps with a smoothstep so position, velocity and acceleration stay consistent.
        let (s, sdot) = if t < ramp {
            let u = t / ramp;
            (
                speed * u * u * (3.0 - 2.0 * u),
                speed * 6.0 * u * (1.0 - u) / ramp,
            )
        } else {
            (speed, 0.0)
        };
        let radial = v(theta.cos(), theta.sin(), 0.0);
        let tangent = v(-theta.sin(), theta.cos(), 0.0);
        let sp = Setpoint {
            pos: Some(centre + radius * radial),
            vel: Some(s * tangent),
            acc: Some(sdot * tangent - s * s / radius * radial),
            yaw: Some(theta + PI / 2.0),
            yaw_rate: Some(s / radius),
        };
        sim.step(&sp);
        theta += s / radius * DT;
        // Compare against the setpoint for the time the state now has.
        let radial = v(theta.cos(), theta.sin(), 0.0);
        let e = (sim.state().pos - (centre + radius * radial)).norm();
        if t >= ramp {
            sq += e * e;
            n += 1;
            max_err = max_err.max(e);
        }
    }
    let rms = (sq / n as f64).sqrt();
    println!("{model}: circle r={radius} m at {speed} m/s: RMS {rms:.3} m, max {max_err:.3} m");
    rms
}

#[test]
fn circle_at_5ms_tracks_with_rms_under_half_a_metre() {
    // Not SIH's airframe: its drag (1 N per m/s on 1 kg, 5 m/s^2 at 5 m/s) is what makes PX4
    // SITL track at metres, and tests/python/test_daemon_px4_tracking.py pins that.
    for model in QuadModel::names().iter().filter(|m| **m != "sih") {
        for radius in [10.0, 25.0] {
            let rms = circle_rms(model, radius, 5.0, 20.0);
            assert!(rms < 0.5, "{model} r={radius}: RMS {rms}");
        }
    }
}

#[test]
fn rests_on_ground_then_takes_off_and_lands() {
    let mut sim = Sim::new("default");
    for _ in 0..steps(5.0) {
        sim.quad.step([0.0; 4], DT);
        assert!(sim.state().landed);
        assert_eq!(sim.state().pos, Vector3::zeros());
        assert_eq!(sim.state().vel, Vector3::zeros());
    }
    // Thrust just under weight: still landed. Just over: lifts off.
    let h = sim.quad.model.hover_level();
    sim.quad.step([h * 0.98; 4], DT);
    for _ in 0..steps(1.0) {
        sim.quad.step([h * 0.98; 4], DT);
    }
    assert!(sim.state().landed);
    assert_eq!(sim.state().pos.z, 0.0);
    for _ in 0..steps(1.0) {
        sim.quad.step([h * 1.1; 4], DT);
    }
    assert!(!sim.state().landed);
    assert!(sim.state().pos.z < -0.1);

    // Controller takeoff, then a landing descent onto the ground.
    sim.hover_at(v(0.0, 0.0, -5.0), 8.0);
    assert!(!sim.state().landed);
    let land = Setpoint {
        vel: Some(v(0.0, 0.0, 1.0)),
        ..Default::default()
    };
    sim.run(&land, 10.0, |s| assert!(s.state().pos.z <= 0.0));
    assert!(sim.state().landed);
    assert_eq!(sim.state().pos.z, 0.0);
    let xy = sim.state().pos.xy();
    sim.run(&land, 2.0, |_| {});
    assert_eq!(sim.state().pos.xy(), xy, "slid while landed");
}

#[test]
fn free_fall_matches_gravity() {
    let mut m = QuadModel::by_name("default").expect("default");
    m.drag_linear = 0.0;
    m.drag_quadratic = 0.0;
    let mut q = Quad::new(m, Environment::default(), 3);
    q.state.pos = v(0.0, 0.0, -200.0);
    q.state.landed = false;
    let t = 3.0;
    for _ in 0..steps(t) {
        q.step([0.0; 4], DT);
    }
    let fallen = q.state.pos.z + 200.0;
    assert!(
        (q.state.vel.z - GRAVITY * t).abs() < 1e-9,
        "{}",
        q.state.vel.z
    );
    // Semi-implicit Euler overshoots by g t dt / 2.
    assert!(
        (fallen - 0.5 * GRAVITY * t * t).abs() < GRAVITY * t * DT,
        "{fallen}"
    );
    assert!((q.acceleration().z - GRAVITY).abs() < 1e-12);
    assert!(
        q.specific_force_body().norm() < 1e-9,
        "free fall feels weightless"
    );
}

#[test]
fn velocity_and_acceleration_modes() {
    let mut sim = Sim::new("default");
    sim.hover_at(v(0.0, 0.0, -10.0), 8.0);
    let vel = Setpoint {
        vel: Some(v(3.0, -2.0, -0.5)),
        ..Default::default()
    };
    sim.run(&vel, 6.0, |_| {});
    assert!(
        (sim.state().vel - v(3.0, -2.0, -0.5)).norm() < 0.05,
        "{:?}",
        sim.state().vel
    );

    // Acceleration only: 1 m/s^2 east, hold altitude (zero vertical acceleration).
    let acc = Setpoint {
        acc: Some(v(0.0, 1.0, 0.0)),
        ..Default::default()
    };
    sim.ctrl.reset();
    let v0 = sim.state().vel;
    sim.run(&acc, 3.0, |_| {});
    let dv = sim.state().vel - v0;
    assert!((dv.y - 3.0).abs() < 0.5, "{dv:?}");

    // Nothing set: brake and hold where it was.
    sim.run(&Setpoint::default(), 10.0, |_| {});
    let here = sim.state().pos;
    sim.run(&Setpoint::default(), 5.0, |_| {});
    assert!((sim.state().pos - here).norm() < 0.05);
}

#[test]
fn yaw_setpoints_hold_target_and_rate() {
    let mut sim = Sim::new("default");
    let p = v(0.0, 0.0, -10.0);
    sim.hover_at(p, 6.0);
    let yaw_of = |s: &Sim| s.quad.euler().2;
    let turn = Setpoint {
        pos: Some(p),
        yaw: Some(2.0),
        ..Default::default()
    };
    sim.run(&turn, 6.0, |_| {});
    assert!((yaw_of(&sim) - 2.0).abs() < 0.02, "{}", yaw_of(&sim));
    // Hold: yaw unset stays put.
    sim.run(&at(p), 4.0, |_| {});
    assert!((yaw_of(&sim) - 2.0).abs() < 0.02);
    // Rate: 0.5 rad/s for 4 s turns about 2 rad (wrapping through pi).
    let spin = Setpoint {
        pos: Some(p),
        yaw_rate: Some(0.5),
        ..Default::default()
    };
    sim.run(&spin, 4.0, |_| {});
    let expected = hyperpatrol_sim::control::wrap_pi(4.0);
    let err = hyperpatrol_sim::control::wrap_pi(yaw_of(&sim) - expected);
    assert!(err.abs() < 0.15, "yaw {} vs {expected}", yaw_of(&sim));
    // The yaw-rate limit caps a fast request.
    sim.ctrl.limits.max_yaw_rate = 30f64.to_radians();
    let fast = Setpoint {
        pos: Some(p),
        yaw_rate: Some(5.0),
        ..Default::default()
    };
    let mut max_r: f64 = 0.0;
    sim.run(&fast, 3.0, |s| max_r = max_r.max(s.state().rates.z.abs()));
    assert!(max_r < 35f64.to_radians(), "{max_r}");
    assert!(max_r > 25f64.to_radians(), "{max_r}");
}

fn trajectory(seed: u64) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let env = Environment {
        wind: v(3.0, -1.0, 0.0),
        gust_std: 1.5,
        gps_noise_std: 0.8,
        vel_bias_std: 0.0,
    };
    let mut sim = Sim::with_env("default", env, seed);
    let mut out = Vec::new();
    let sp = at(v(5.0, 0.0, -10.0));
    for k in 0..steps(8.0) {
        sim.step(&sp);
        if k % 40 == 0 {
            let gps = sim.quad.gps_position();
            out.push((sim.state().pos, gps));
        }
    }
    out
}

#[test]
fn wind_and_noise_are_deterministic_per_seed() {
    let a = trajectory(11);
    let b = trajectory(11);
    let c = trajectory(12);
    assert_eq!(a, b);
    assert_ne!(a, c);
    // The gusts move the vehicle differently, not just the GPS.
    let last_a = a.last().expect("samples").0;
    let last_c = c.last().expect("samples").0;
    assert!((last_a - last_c).norm() > 1e-6);
}

#[test]
fn gps_noise_has_the_configured_spread_and_is_smooth() {
    let env = Environment {
        gps_noise_std: 0.8,
        ..Default::default()
    };
    let mut q = Quad::new(QuadModel::by_name("default").expect("default"), env, 9);
    let n = 20_000;
    let (mut sq, mut jump_sq) = (0.0, 0.0);
    let mut prev = q.gps_position();
    for _ in 0..n {
        q.step([0.0; 4], 0.1);
        let g = q.gps_position();
        assert_eq!(g.z, 0.0, "altitude is left exact");
        sq += g.xy().norm_squared();
        jump_sq += (g - prev).xy().norm_squared();
        prev = g;
    }
    let per_axis = (sq / (2.0 * n as f64)).sqrt();
    let jump = (jump_sq / (2.0 * n as f64)).sqrt();
    assert!((per_axis - 0.8).abs() < 0.08, "spread {per_axis}");
    // Correlated over ~1 s: 10 Hz fixes move far less than independent draws would (1.13 m).
    assert!(jump < 0.45, "fix-to-fix jump {jump}");
}

#[test]
fn steady_wind_is_rejected() {
    let env = Environment {
        wind: v(6.0, 3.0, 0.0),
        ..Default::default()
    };
    let mut sim = Sim::with_env("default", env, 5);
    let p = v(0.0, 0.0, -10.0);
    sim.hover_at(p, 20.0);
    assert!((sim.state().pos - p).norm() < 0.05, "{:?}", sim.state().pos);
    // Leaning into the wind (it blows towards north-east): nose up, left side down.
    let (roll, pitch, _) = sim.quad.euler();
    assert!(pitch > 0.01 && roll < -0.005, "roll {roll} pitch {pitch}");
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 24,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_setpoints_stay_finite_and_unit(
        model in 0usize..2,
        sps in prop::collection::vec(
            (
                prop::option::of((-50.0..50.0f64, -50.0..50.0f64, -60.0..5.0f64)),
                prop::option::of((-20.0..20.0f64, -20.0..20.0f64, -8.0..8.0f64)),
                prop::option::of((-15.0..15.0f64, -15.0..15.0f64, -15.0..15.0f64)),
                prop::option::of(-10.0..10.0f64),
                prop::option::of(-5.0..5.0f64),
            ),
            1..6,
        ),
    ) {
        let name = QuadModel::names()[model % QuadModel::names().len()];
        let mut sim = Sim::new(name);
        for (pos, vel, acc, yaw, yaw_rate) in sps {
            let sp = Setpoint {
                pos: pos.map(|(x, y, z)| v(x, y, z)),
                vel: vel.map(|(x, y, z)| v(x, y, z)),
                acc: acc.map(|(x, y, z)| v(x, y, z)),
                yaw,
                yaw_rate,
            };
            for _ in 0..steps(1.5) {
                sim.step(&sp);
                let s = sim.state();
                prop_assert!((s.att.quaternion().norm() - 1.0).abs() < 1e-9);
                prop_assert!(s.pos.iter().chain(s.vel.iter()).chain(s.rates.iter()).all(|c| c.is_finite()));
                prop_assert!(s.pos.z <= 0.0);
                prop_assert!(s.motors.iter().all(|m| (0.0..=1.0).contains(m)));
                prop_assert!(s.tilt() < 80f64.to_radians(), "tilt {}", s.tilt().to_degrees());
            }
        }
    }
}

#[test]
fn velocity_estimate_error_has_the_configured_spread_and_is_slow() {
    let env = Environment {
        vel_bias_std: 0.27,
        ..Default::default()
    };
    let model = QuadModel::by_name("sih").expect("sih");
    let mut q = Quad::new(model.clone(), env, 11);
    assert_eq!(
        q.estimate(),
        q.state,
        "landed: the estimator knows it is at rest"
    );
    q.state.pos = v(0.0, 0.0, -1000.0);
    q.state.landed = false;
    let h = model.hover_level();
    let dt = 0.02;
    let mut errs = Vec::new();
    for _ in 0..100_000 {
        q.step([h; 4], dt);
        // Held in place: only the estimator's error is under test here.
        q.state.pos = v(0.0, 0.0, -1000.0);
        q.state.vel = Vector3::zeros();
        let e = q.estimate();
        assert_eq!(
            e.pos, q.state.pos,
            "the position estimate stays on the truth"
        );
        errs.push(e.vel - q.state.vel);
    }
    let n = errs.len() as f64;
    let rms = |k: usize| (errs.iter().map(|e| e[k] * e[k]).sum::<f64>() / n).sqrt();
    let (x, y, z) = (rms(0), rms(1), rms(2));
    assert!(
        (x - 0.27).abs() < 0.05 && (y - 0.27).abs() < 0.05,
        "{x} {y}"
    );
    assert!((z - 0.17).abs() < 0.04, "{z}");
    // Slow: a second apart it is still most of itself (EKF2 on SIH: ~0.87).
    let lag = (1.0 / dt) as usize;
    let c = errs
        .windows(lag + 1)
        .map(|w| w[0].x * w[lag].x)
        .sum::<f64>()
        / (n - lag as f64);
    assert!(
        c / (x * x) > 0.75,
        "autocorrelation at 1 s: {}",
        c / (x * x)
    );
}
