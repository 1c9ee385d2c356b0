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
/// after they were sent.
struct Sim {
    c: f64,
    wind: Vector3<f64>,
    delay: usize,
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
        let ev = sp.1 + (sp.0 - self.pos) * kp - self.vel;
        self.integ += ev * (ki * dt);
        let u = ev * kv + self.integ + sp.2;
        self.thrust += (u - self.thrust) * (dt / tau);
        let acc = self.thrust - (self.vel - self.wind) * self.c;
        self.vel += acc * dt;
        self.pos += self.vel * dt;
    }

    fn axis(&self) -> Vector3<f64> {
        (self.thrust + Vector3::z() * GRAVITY).normalize()
    }
}

/// Flies `seconds` of the circle with the estimator in the loop (`apply`: its correction
/// goes into the setpoints); the RMS tracking error over the last half.
fn fly(ff: &mut FeedForward, sim: &mut Sim, seconds: f64, apply: bool) -> f64 {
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
                pos: sim.pos,
                vel: sim.vel,
                axis: Some(sim.axis()),
            });
        }
        if k % 20 == 8 {
            let (p, v, _) = circle(t);
            let gate = Gate { learn: true, apply };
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
        sim.step((p, v, acc + v * a.drag), dt);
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
        learn: false,
        apply: false,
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
    assert_eq!(ff.estimate(), before);
    assert_eq!(ff.applied(), Applied::default(), "faded out within 3 s");
}

#[test]
fn hovering_teaches_nothing() {
    let mut ff = FeedForward::new(1);
    let gate = Gate {
        learn: true,
        apply: true,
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
        let gate = Gate { learn: true, apply: true };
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
        }
    }
}
