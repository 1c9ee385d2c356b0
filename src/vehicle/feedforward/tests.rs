//! The estimator on synthetic flights: a point mass with drag under a PX4-like position law
//! whose gains the estimator does not know, its thrust lagging the command.

use super::*;
use proptest::prelude::*;

/// A horizontal circle, r = 15 m at 5 m/s (the tower patrol's speed and radius).
fn circle(t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let (r, w) = (15.0, 5.0 / 15.0);
    let (s, c) = (w * t).sin_cos();
    (
        Vector3::new(r * c, r * s, 20.0),
        Vector3::new(-r * w * s, r * w * c, 0.0),
        Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
    )
}

type Setpoint = (Vector3<f64>, Vector3<f64>, Vector3<f64>);

/// The synthetic vehicle: drag `c` (1/s) against the air moving at `wind`, PX4's default
/// horizontal gains, a first-order thrust lag of 0.1 s, and setpoints acted on `delay` s
/// after they were sent. Its position estimate runs off the truth at `drift(t)` (m/s) while
/// its velocity estimate is the truth's, as PX4's EKF2 on SIH does; it controls, and
/// reports, the estimate.
struct Sim {
    c: f64,
    wind: Vector3<f64>,
    delay: usize,
    drift: fn(f64) -> Vector3<f64>,
    offset: Vector3<f64>,
    t: f64,
    queue: std::collections::VecDeque<Setpoint>,
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    thrust: Vector3<f64>,
    integ: Vector3<f64>,
}

impl Sim {
    fn new(c: f64, wind: Vector3<f64>) -> Self {
        let (pos, vel, _) = circle(0.0);
        Self {
            c,
            wind,
            delay: 0,
            drift: |_| Vector3::zeros(),
            offset: Vector3::zeros(),
            t: 0.0,
            queue: Default::default(),
            pos,
            vel,
            thrust: Vector3::zeros(),
            integ: Vector3::zeros(),
        }
    }

    fn delayed(mut self, seconds: f64) -> Self {
        self.delay = (seconds * 400.0) as usize;
        self
    }

    fn drifting(mut self, drift: fn(f64) -> Vector3<f64>) -> Self {
        self.drift = drift;
        self
    }

    /// The estimate of the position: what the autopilot reports and controls.
    fn pos_est(&self) -> Vector3<f64> {
        self.pos + self.offset
    }

    fn step(&mut self, sp: Setpoint, dt: f64) {
        self.queue.push_back(sp);
        while self.queue.len() > self.delay + 1 {
            self.queue.pop_front();
        }
        let acted = self.queue.front().copied().unwrap_or(sp);
        self.fly(acted, dt);
    }

    fn fly(&mut self, sp: Setpoint, dt: f64) {
        let (kp, kv, ki, tau) = (0.95, 1.8, 0.4, 0.1);
        let ev = sp.1 + (sp.0 - self.pos_est()) * kp - self.vel;
        self.integ += ev * (ki * dt);
        let u = ev * kv + self.integ + sp.2;
        self.thrust += (u - self.thrust) * (dt / tau);
        let acc = self.thrust - (self.vel - self.wind) * self.c;
        self.vel += acc * dt;
        self.pos += self.vel * dt;
        self.offset += (self.drift)(self.t) * dt;
        self.t += dt;
    }

    fn axis(&self) -> Vector3<f64> {
        (self.thrust + Vector3::z() * GRAVITY).normalize()
    }
}

/// Flies `seconds` of the circle with the estimator in the loop (`apply`: its correction
/// goes into the setpoints); the RMS tracking error over the last half.
fn fly(ff: &mut FeedForward, sim: &mut Sim, seconds: f64, apply: bool) -> f64 {
    let gate = Gate {
        moving: true,
        learn: true,
        apply,
        drag: true,
    };
    fly_parts(ff, sim, seconds, gate, true)
}

/// [`fly`] under `gate`, with the drift correction left out of the setpoints unless `drift`.
fn fly_parts(ff: &mut FeedForward, sim: &mut Sim, seconds: f64, gate: Gate, drift: bool) -> f64 {
    let dt = 1.0 / 400.0;
    let steps = (seconds / dt) as usize;
    let (mut sum, mut n) = (0.0, 0);
    let mut fix: Option<Observation> = None;
    for k in 0..steps {
        let t = k as f64 * dt;
        // Telemetry at 20 Hz, setpoints at 20 Hz 20 ms later: fixes are 20 ms old.
        if k % 20 == 0 {
            fix = Some(Observation {
                t,
                pos: sim.pos_est(),
                vel: sim.vel,
                axis: Some(sim.axis()),
            });
        }
        if k % 20 == 8 {
            let (p, v, _) = circle(t);
            ff.step(t, gate, v, p, fix.as_ref());
            if t > seconds / 2.0 {
                if let Some(f) = &fix {
                    sum += (circle(f.t).0 - f.pos).norm_squared();
                    n += 1;
                }
            }
        }
        let a = ff.applied();
        let (p, v, acc) = circle(t + a.advance);
        let b = if drift { a.drift } else { Vector3::zeros() };
        sim.step((p, v - b, acc + v * a.drag), dt);
    }
    (sum / f64::from(n.max(1))).sqrt()
}

#[test]
fn learns_the_drag_of_a_dragged_lagging_vehicle() {
    for c in [0.2, 1.0, 1.5] {
        let mut ff = FeedForward::new(1);
        let mut sim = Sim::new(c, Vector3::zeros());
        fly(&mut ff, &mut sim, 60.0, false);
        let e = ff.estimate();
        assert!((e.drag - c).abs() < 0.05 * c.max(1.0), "c {c}: {e:?}");
        assert!(e.drag_converged, "{e:?}");
        assert!(
            e.drift_measured && e.drift.norm() < 0.02,
            "a consistent estimate: {e:?}"
        );
        assert_eq!(
            ff.applied(),
            Applied::default(),
            "not applied when not allowed"
        );
    }
}

#[test]
fn a_steady_wind_does_not_bias_the_drag() {
    let mut ff = FeedForward::new(1);
    let mut sim = Sim::new(1.0, Vector3::new(2.0, -1.0, 0.0));
    fly(&mut ff, &mut sim, 60.0, false);
    let e = ff.estimate();
    assert!((e.drag - 1.0).abs() < 0.05, "{e:?}");
}

#[test]
fn the_correction_cuts_the_tracking_error() {
    let delay = 0.25;
    let mut off = FeedForward::new(1);
    let without = fly(
        &mut off,
        &mut Sim::new(1.0, Vector3::zeros()).delayed(delay),
        120.0,
        false,
    );
    let mut on = FeedForward::new(1);
    let with = fly(
        &mut on,
        &mut Sim::new(1.0, Vector3::zeros()).delayed(delay),
        120.0,
        true,
    );
    let e = on.estimate();
    eprintln!("with {with:.3} without {without:.3} {e:?}");
    assert!(e.drag_converged && e.lag_converged, "{e:?}");
    assert!((e.lag - delay).abs() < 0.05, "{e:?}");
    assert!(
        with < 0.3 * without,
        "RMS {with:.3} m with, {without:.3} m without"
    );
    let a = on.applied();
    assert!(
        (a.drag - e.drag).abs() < 1e-9 && (a.advance - e.lag).abs() < 1e-9,
        "{a:?}"
    );
}

/// A drift that turns round (0.3 m/s, once a minute), as an estimate's does in the turns.
fn turning_drift(t: f64) -> Vector3<f64> {
    let (s, c) = (t * std::f64::consts::TAU / 60.0).sin_cos();
    Vector3::new(0.3 * c, 0.3 * s, 0.1 * s)
}

#[test]
fn a_drifting_estimate_is_measured_and_flown_out() {
    let mut off = FeedForward::new(1);
    let mut sim = Sim::new(1.0, Vector3::zeros()).drifting(turning_drift);
    let gate = Gate {
        moving: true,
        learn: true,
        apply: true,
        drag: true,
    };
    let without = fly_parts(&mut off, &mut sim, 120.0, gate, false);
    let mut on = FeedForward::new(1);
    let mut sim = Sim::new(1.0, Vector3::zeros()).drifting(turning_drift);
    let with = fly(&mut on, &mut sim, 120.0, true);
    let mut steady = FeedForward::new(1);
    let consistent = fly(
        &mut steady,
        &mut Sim::new(1.0, Vector3::zeros()),
        120.0,
        true,
    );
    let e = on.estimate();
    eprintln!(
        "drifting: with {with:.3}, without the drift part {without:.3}; consistent {consistent:.3}; {e:?}"
    );
    assert!(
        (e.drift - turning_drift(sim.t)).norm() < 0.03,
        "measured {:?}, true {:?}",
        e.drift,
        turning_drift(sim.t)
    );
    assert!((on.applied().drift - e.drift).norm() < 1e-9);
    // Leaving the plan (a pause) cuts the drift at once: a hold must be still.
    let stop = Gate {
        moving: false,
        learn: false,
        apply: false,
        drag: true,
    };
    let t = sim.t + 0.05;
    on.step(t, stop, Vector3::zeros(), sim.pos_est(), None);
    assert_eq!(on.applied().drift, Vector3::zeros());
    assert!(
        on.applied().drag > 0.9,
        "the drag fades: {:?}",
        on.applied()
    );
    assert!(
        with < consistent + 0.1 && with < 0.5 * without,
        "RMS {with:.3} m with, {without:.3} m without the drift part, {consistent:.3} m with no drift"
    );
}

#[test]
fn moving_off_the_plan_teaches_the_drag_but_not_the_lag() {
    // A transit: the reports are not the plan's tracking, but the physics is the same.
    let mut ff = FeedForward::new(1);
    let gate = Gate {
        moving: true,
        learn: false,
        apply: false,
        drag: true,
    };
    fly_parts(
        &mut ff,
        &mut Sim::new(1.0, Vector3::zeros()),
        30.0,
        gate,
        true,
    );
    let e = ff.estimate();
    assert!(e.drag_converged && (e.drag - 1.0).abs() < 0.05, "{e:?}");
    assert!(!e.lag_converged && e.lag == 0.0, "{e:?}");
    assert_eq!(ff.applied(), Applied::default());
}

#[test]
fn a_jump_of_the_estimate_is_no_drift() {
    let mut ff = FeedForward::new(1);
    let gate = Gate {
        moving: false,
        learn: false,
        apply: true,
        drag: true,
    };
    let v = Vector3::new(5.0, 0.0, 0.0);
    let step = |ff: &mut FeedForward, k: u32, jump: f64| {
        let t = 0.05 * f64::from(k);
        let pos = v * t + Vector3::new(0.0, jump, 0.0);
        let f = Observation {
            t,
            pos,
            vel: v,
            axis: None,
        };
        ff.step(t, gate, v, pos, Some(&f));
        ff.estimate()
    };
    for k in 0..40 {
        step(&mut ff, k, 0.0);
    }
    assert!(ff.estimate().drift_measured);
    // An EKF reset moves the estimate 2 m sideways in one report.
    let e = step(&mut ff, 40, 2.0);
    assert!(!e.drift_measured && e.drift == Vector3::zeros(), "{e:?}");
    let e = (41..70)
        .map(|k| step(&mut ff, k, 2.0))
        .last()
        .expect("steps");
    assert!(e.drift_measured && e.drift.norm() < 1e-6, "{e:?}");
}

#[test]
fn where_the_acceleration_is_kinematic_the_drag_is_learnt_but_not_sent() {
    let mut ff = FeedForward::new(1);
    let gate = Gate {
        moving: true,
        learn: true,
        apply: true,
        drag: false,
    };
    let mut sim = Sim::new(1.0, Vector3::zeros()).drifting(turning_drift);
    fly_parts(&mut ff, &mut sim, 60.0, gate, true);
    let (e, a) = (ff.estimate(), ff.applied());
    assert!(e.drag_converged && (e.drag - 1.0).abs() < 0.05, "{e:?}");
    assert_eq!(a.drag, 0.0, "{a:?}");
    assert!(a.drift.norm() > 0.2, "the drift is still sent: {a:?}");
}

#[test]
fn switched_off_it_learns_but_sends_nothing() {
    let mut ff = FeedForward::new(1);
    ff.set_enabled(false);
    fly(&mut ff, &mut Sim::new(1.0, Vector3::zeros()), 60.0, true);
    assert!(ff.estimate().drag_converged);
    assert_eq!(ff.applied(), Applied::default());
}

#[test]
fn frozen_it_learns_nothing_and_the_correction_fades() {
    let mut ff = FeedForward::new(1);
    let mut sim = Sim::new(1.0, Vector3::zeros());
    fly(&mut ff, &mut sim, 60.0, true);
    let before = ff.estimate();
    assert!(ff.applied().drag > 0.9, "{:?}", ff.applied());
    // Garbage while frozen: a vehicle far off its plan, moving oddly.
    let gate = Gate {
        moving: false,
        learn: false,
        apply: false,
        drag: true,
    };
    for k in 0..60 {
        let t = 60.0 + 0.05 * f64::from(k);
        let f = Observation {
            t,
            pos: Vector3::new(3.0, 0.0, 0.0),
            vel: Vector3::new(0.0, 9.0 * f64::from(k % 2), 0.0),
            axis: Some(Vector3::new(0.3, 0.0, 1.0).normalize()),
        };
        ff.step(
            t,
            gate,
            Vector3::new(5.0, 0.0, 0.0),
            Vector3::zeros(),
            Some(&f),
        );
    }
    // The drift is a measurement of the reports, taken whatever the gate; the fits are not.
    let after = ff.estimate();
    assert_eq!(
        (
            after.drag,
            after.lag,
            after.drag_converged,
            after.lag_converged
        ),
        (
            before.drag,
            before.lag,
            before.drag_converged,
            before.lag_converged
        )
    );
    assert_eq!(ff.applied(), Applied::default(), "faded out within 3 s");
}

#[test]
fn hovering_teaches_nothing() {
    let mut ff = FeedForward::new(1);
    let gate = Gate {
        moving: true,
        learn: true,
        apply: true,
        drag: true,
    };
    for k in 0..2000 {
        let t = 0.05 * f64::from(k);
        let f = Observation {
            t,
            pos: Vector3::new(0.0, 0.0, 10.0),
            vel: Vector3::zeros(),
            axis: Some(Vector3::z()),
        };
        ff.step(t, gate, Vector3::zeros(), f.pos, Some(&f));
    }
    let e = ff.estimate();
    assert!(!e.drag_converged && !e.lag_converged, "{e:?}");
    assert_eq!(ff.applied(), Applied::default());
}

#[test]
fn thrust_axis_tilts_the_way_the_attitude_does() {
    let near = |a: Vector3<f64>, b: Vector3<f64>| (a - b).norm() < 1e-12;
    assert!(near(thrust_axis_enu(0.0, 0.0, 1.0), Vector3::z()));
    let s = 0.3_f64.sin();
    let c = 0.3_f64.cos();
    // Nose up facing north: thrust leans south; right side down: east.
    assert!(near(
        thrust_axis_enu(0.0, 0.3, 0.0),
        Vector3::new(0.0, -s, c)
    ));
    assert!(near(
        thrust_axis_enu(0.3, 0.0, 0.0),
        Vector3::new(s, 0.0, c)
    ));
    // Nose up facing east: thrust leans west.
    let east = std::f64::consts::FRAC_PI_2;
    assert!(near(
        thrust_axis_enu(0.0, 0.3, east),
        Vector3::new(-s, 0.0, c)
    ));
}

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e9..1e9f64,
        -50.0..50.0f64,
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
    ]
}

fn vec3() -> impl Strategy<Value = Vector3<f64>> {
    (wild(), wild(), wild()).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Whatever it is fed, the estimate stays finite and in range, and so does what is sent.
    #[test]
    fn garbage_keeps_it_bounded(
        obs in proptest::collection::vec((wild(), vec3(), vec3(), vec3(), vec3(), vec3()), 1..300)
    ) {
        let mut ff = FeedForward::new(1);
        let gate = Gate { moving: true, learn: true, apply: true, drag: true };
        let mut t = 0.0;
        for (dt, pos, vel, axis, pv, pp) in obs {
            t += if dt.is_finite() { dt.abs().min(1.0) } else { 0.05 };
            let f = Observation { t, pos, vel, axis: Some(axis) };
            ff.step(t, gate, pv, pp, Some(&f));
            let e = ff.estimate();
            prop_assert!(e.drag.is_finite() && (0.0..=DRAG_MAX).contains(&e.drag), "{e:?}");
            prop_assert!(e.lag.is_finite() && (0.0..=LAG_MAX_S).contains(&e.lag), "{e:?}");
            let a = ff.applied();
            prop_assert!((0.0..=DRAG_MAX).contains(&a.drag), "{a:?}");
            prop_assert!((0.0..=LAG_MAX_S).contains(&a.advance), "{a:?}");
            prop_assert!(a.drift.norm() <= DRIFT_MAX + 1e-9, "{a:?}");
            prop_assert!(e.drift.iter().all(|c| c.is_finite()), "{e:?}");
        }
    }
}
