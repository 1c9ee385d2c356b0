use super::*;
use proptest::prelude::*;

fn limits(cruise: f64, max: f64, accel: f64) -> Limits {
    Limits {
        cruise_speed: cruise,
        max_speed: max,
        max_accel: accel,
    }
}

/// Random 3-D walk with steps of 0.5–20 m; `repeat` marks steps that repeat the previous
/// waypoint instead (zero-length segments).
fn walk() -> impl Strategy<Value = Vec<Vector3<f64>>> {
    prop::collection::vec(
        (
            0.5f64..20.0,
            0.0f64..std::f64::consts::TAU,
            -1.5f64..1.5,
            prop::bool::weighted(0.05),
        ),
        1..40,
    )
    .prop_map(|steps| {
        let mut p = Vector3::new(3.0, -4.0, 10.0);
        let mut out = vec![p];
        for (len, heading, elev, repeat) in steps {
            if !repeat {
                p += len
                    * Vector3::new(
                        heading.cos() * elev.cos(),
                        heading.sin() * elev.cos(),
                        elev.sin(),
                    );
            }
            out.push(p);
        }
        out
    })
}

fn limit_set() -> impl Strategy<Value = Limits> {
    (1.0f64..10.0, 1.0f64..2.0, 1.0f64..10.0)
        .prop_map(|(cruise, over, accel)| limits(cruise, cruise * over, accel))
}

fn assert_passes_through(traj: &Trajectory, waypoints: &[Vector3<f64>]) {
    assert_eq!(traj.waypoint_times().len(), waypoints.len());
    for (w, &t) in waypoints.iter().zip(traj.waypoint_times()) {
        let p = traj.sample(t).pos;
        assert!(
            (p - w).norm() < 1e-6,
            "misses waypoint at t={t}: {p} vs {w}"
        );
    }
}

/// Left and right limits of position, velocity and acceleration agree at every knot.
fn assert_c2(traj: &Trajectory) {
    for p in 0..traj.knot_pos.len() - 2 {
        let t = traj.knot_time(p + 1);
        let left = traj.eval(p, t);
        let right = traj.eval(p + 1, t);
        assert!(
            (left.pos - right.pos).norm() < 1e-6,
            "pos jump at knot {}",
            p + 1
        );
        assert!(
            (left.vel - right.vel).norm() < 1e-6,
            "vel jump at knot {}",
            p + 1
        );
        assert!(
            (left.acc - right.acc).norm() < 1e-6,
            "acc jump at knot {}",
            p + 1
        );
    }
}

fn assert_at_rest(k: Kinematics) {
    assert!(k.vel.norm() < 1e-9, "moving: {}", k.vel);
    assert!(k.acc.norm() < 1e-9, "accelerating: {}", k.acc);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn smooth_respects_limits_everywhere(waypoints in walk(), lim in limit_set()) {
        let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
        assert_passes_through(&traj, &waypoints);
        assert_c2(&traj);
        assert_at_rest(traj.sample(0.0));
        assert_at_rest(traj.sample(traj.duration()));
        let mut hint = 0;
        let samples = (traj.duration() * 1000.0).ceil() as usize;
        for k in 0..=samples {
            let t = k as f64 / 1000.0;
            let s = traj.sample_hinted(t, &mut hint);
            prop_assert!(s.vel.norm() <= lim.max_speed * (1.0 + 1e-9),
                "|v| = {} > {} at t = {t}", s.vel.norm(), lim.max_speed);
            prop_assert!(s.acc.norm() <= lim.max_accel * (1.0 + 1e-9),
                "|a| = {} > {} at t = {t}", s.acc.norm(), lim.max_accel);
        }
        // Times increase strictly and the segment lookup agrees with them.
        for (j, w) in traj.waypoint_times().windows(2).enumerate() {
            prop_assert!(w[1] > w[0]);
            prop_assert_eq!(traj.segment_at(0.5 * (w[0] + w[1])), j);
        }
    }

    #[test]
    fn paper_stops_at_every_waypoint(waypoints in walk(), tp in 0.5f64..60.0) {
        let traj = Trajectory::paper(&waypoints, tp).unwrap();
        assert_passes_through(&traj, &waypoints);
        assert_c2(&traj);
        for (j, &t) in traj.waypoint_times().iter().enumerate() {
            prop_assert!((t - j as f64 * tp).abs() < 1e-9);
            assert_at_rest(traj.sample(t));
        }
        prop_assert!((traj.duration() - tp * (waypoints.len() - 1) as f64).abs() < 1e-9);
    }

    #[test]
    fn hinted_sampling_matches_binary_search(waypoints in walk(), ts in prop::collection::vec(-5.0f64..500.0, 1..50)) {
        let traj = Trajectory::smooth(&waypoints, &limits(5.0, 8.0, 4.0)).unwrap();
        let mut hint = 0;
        for t in ts {
            prop_assert_eq!(traj.sample_hinted(t, &mut hint), traj.sample(t));
        }
    }
}

#[test]
fn straight_runs_cruise_at_cruise_speed() {
    let waypoints: Vec<_> = (0..60)
        .map(|i| Vector3::new(5.0 * i as f64, 0.0, 20.0))
        .collect();
    let lim = limits(5.0, 8.0, 3.0);
    let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
    let mid = traj.sample(0.5 * traj.duration());
    assert!((mid.vel.norm() - 5.0).abs() < 0.05, "{}", mid.vel.norm());
    // The run cannot be much longer than distance / cruise plus speeding up and slowing.
    let nominal = 295.0 / 5.0;
    assert!(traj.duration() > nominal && traj.duration() < nominal + 2.0 * 5.0 / 3.0 * 3.0);
}

#[test]
fn sharp_turns_are_slowed_to_the_acceleration_limit() {
    // Zig-zag: without stretching, the spline at cruise would need > 20 m/s².
    let waypoints: Vec<_> = (0..30)
        .map(|i| Vector3::new(2.0 * i as f64, if i % 2 == 0 { 0.0 } else { 2.0 }, 5.0))
        .collect();
    let lim = limits(5.0, 6.0, 2.0);
    let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
    let peak = (0..=(traj.duration() * 200.0) as usize)
        .map(|k| traj.sample(k as f64 / 200.0).acc.norm())
        .fold(0.0, f64::max);
    assert!(peak <= 2.0 * (1.0 + 1e-9));
    assert!(peak > 2.0 * 0.8, "limit not used: {peak}");
}

#[test]
fn two_and_three_waypoints() {
    for waypoints in [
        vec![Vector3::zeros(), Vector3::new(10.0, 0.0, 0.0)],
        vec![
            Vector3::zeros(),
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(10.0, 10.0, 5.0),
        ],
    ] {
        let lim = limits(4.0, 6.0, 2.0);
        let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
        assert_passes_through(&traj, &waypoints);
        assert_c2(&traj);
        assert_at_rest(traj.sample(0.0));
        assert_at_rest(traj.sample(traj.duration()));
    }
}

#[test]
fn repeated_and_identical_waypoints_are_handled() {
    let p = Vector3::new(1.0, 2.0, 3.0);
    let lim = limits(5.0, 8.0, 3.0);
    let all_same = Trajectory::smooth(&[p, p, p, p], &lim).unwrap();
    for k in 0..=100 {
        let s = all_same.sample(all_same.duration() * k as f64 / 100.0);
        assert!((s.pos - p).norm() < 1e-12 && s.vel.norm() < 1e-12);
    }
    let q = p + Vector3::new(20.0, 0.0, 0.0);
    let waypoints = [p, q, q, p];
    let traj = Trajectory::smooth(&waypoints, &lim).unwrap();
    assert_passes_through(&traj, &waypoints);
    assert!(traj.waypoint_times().windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn sample_clamps_outside_the_trajectory() {
    let waypoints = [
        Vector3::zeros(),
        Vector3::new(3.0, 4.0, 0.0),
        Vector3::new(3.0, 4.0, 12.0),
    ];
    for traj in [
        Trajectory::paper(&waypoints, 2.0).unwrap(),
        Trajectory::smooth(&waypoints, &limits(2.0, 3.0, 1.0)).unwrap(),
    ] {
        let end = traj.duration();
        assert_eq!(traj.sample(-3.0), traj.sample(0.0));
        assert_eq!(traj.sample(f64::NAN), traj.sample(0.0));
        assert_eq!(traj.sample(end + 7.0), traj.sample(end));
        assert_eq!(traj.sample(f64::INFINITY), traj.sample(end));
        assert!((traj.sample(end + 7.0).pos - waypoints[2]).norm() < 1e-9);
        assert_eq!(traj.segment_at(-1.0), 0);
        assert_eq!(traj.segment_at(end + 1.0), 1);
        assert_eq!(traj.segment_at(traj.waypoint_times()[1]), 1);
    }
}

#[test]
fn bad_inputs_are_errors() {
    let w = [Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0)];
    let ok = limits(5.0, 8.0, 3.0);
    assert_eq!(
        Trajectory::smooth(&w[..1], &ok).unwrap_err(),
        TimingError::TooFewWaypoints { got: 1 }
    );
    assert_eq!(
        Trajectory::paper(&[], 1.0).unwrap_err(),
        TimingError::TooFewWaypoints { got: 0 }
    );
    let nan = [Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 0.0)];
    assert_eq!(
        Trajectory::smooth(&nan, &ok).unwrap_err(),
        TimingError::NonFiniteWaypoint { index: 1 }
    );
    for tp in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            Trajectory::paper(&w, tp),
            Err(TimingError::NotPositive {
                field: "segment_duration",
                ..
            })
        ));
    }
    for (lim, field) in [
        (limits(0.0, 8.0, 3.0), "cruise_speed"),
        (limits(5.0, f64::NAN, 3.0), "max_speed"),
        (limits(5.0, 8.0, -3.0), "max_accel"),
    ] {
        assert!(matches!(
            Trajectory::smooth(&w, &lim),
            Err(TimingError::NotPositive { field: f, .. }) if f == field
        ));
    }
    assert!(matches!(
        Trajectory::smooth(&w, &limits(9.0, 8.0, 3.0)),
        Err(TimingError::CruiseAboveMax { .. })
    ));
    let huge = [Vector3::zeros(), Vector3::new(1e308, 1e308, 0.0)];
    assert_eq!(
        Trajectory::smooth(&huge, &ok).unwrap_err(),
        TimingError::NonFiniteResult
    );
}

/// The stored trajectory derives its knot times: they must be the solver's, bit for bit,
/// and the waypoints read back from the knots must be the inputs, bit for bit.
#[test]
fn derived_knots_and_waypoints_are_exact() {
    let lim = limits(5.0, 8.0, 3.0);
    let zigzag = |n: usize| -> Vec<Vector3<f64>> {
        (0..n)
            .map(|i| Vector3::new(3.0 * i as f64, (i % 3) as f64 * 1.7, 5.0 + 0.1 * i as f64))
            .collect()
    };
    for n in [2, 3, 4, 17] {
        let w = zigzag(n);
        let mut knots = Vec::with_capacity(n + 2);
        knots.push(w[0]);
        knots.extend_from_slice(&w);
        knots.push(w[n - 1]);
        let mut spline = Spline::new(knots);
        let durations: Vec<f64> = (0..n - 1).map(|i| 1.0 + 0.37 * i as f64).collect();
        spline.solve(&durations);
        for (p, &k) in spline.knots.iter().enumerate() {
            assert_eq!(
                cubic_knot_time(&spline.times, p).to_bits(),
                k.to_bits(),
                "n {n} knot {p}"
            );
        }
        let smooth = Trajectory::smooth(&w, &lim).unwrap();
        let owned = Trajectory::smooth_owned(w.clone(), &lim).unwrap();
        let paper = Trajectory::paper(&w, 2.0).unwrap();
        for traj in [&smooth, &owned, &paper] {
            assert_eq!(traj.waypoint_count(), n);
            assert!(traj.waypoints().eq(w.iter().copied()), "n {n}");
            assert_eq!(traj.waypoint(n - 1), Some(w[n - 1]));
            assert_eq!(traj.waypoint(n), None);
        }
        assert_eq!(smooth.waypoint_times(), owned.waypoint_times());
        for k in 0..=40 {
            let t = smooth.duration() * k as f64 / 40.0;
            assert_eq!(smooth.sample(t), owned.sample(t));
        }
    }
}

/// The piece lookup counts knots at or before `t`; at a knot itself the later piece wins,
/// and each piece's interval is [knot p, knot p + 1).
#[test]
fn piece_lookup_agrees_with_the_knots() {
    let w: Vec<_> = (0..6)
        .map(|i| Vector3::new(4.0 * i as f64, (i % 2) as f64, 3.0))
        .collect();
    for traj in [
        Trajectory::smooth(&w, &limits(4.0, 6.0, 2.0)).unwrap(),
        Trajectory::smooth(&w[..2], &limits(4.0, 6.0, 2.0)).unwrap(),
        Trajectory::paper(&w, 1.5).unwrap(),
    ] {
        let pieces = traj.knot_pos.len() - 1;
        for p in 0..pieces {
            let (a, b) = (traj.knot_time(p), traj.knot_time(p + 1));
            assert!(a < b, "knots increase");
            assert_eq!(traj.piece_at(a), p);
            assert_eq!(traj.piece_at(0.5 * (a + b)), p);
        }
        assert_eq!(traj.piece_at(traj.duration()), pieces - 1);
    }
}

#[test]
fn speed_bound_is_exact_enough() {
    // A straight hodograph whose middle control point overshoots the curve: the curve peaks
    // at (0.5 + 2*1.2 + 0.5) / 4 = 0.85 while the control polygon reaches 1.2.
    let c0 = Vector3::new(0.5, 0.0, 0.0);
    let c1 = Vector3::new(1.2, 0.0, 0.0);
    let c2 = Vector3::new(0.5, 0.0, 0.0);
    assert_eq!(speed_over_limit(c0, c1, c2, 0.86), None);
    let peak = speed_over_limit(c0, c1, c2, 0.84).unwrap();
    assert!((0.85..1.2).contains(&peak), "{peak}");
    // An end over the limit is reported as such.
    assert_eq!(speed_over_limit(c1, c0, c2, 1.0), Some(1.2));
}

/// Speed and acceleration within the limits (to rounding), sampled at 1 kHz.
fn assert_within_limits(traj: &Trajectory, lim: &Limits) {
    let mut hint = 0;
    let samples = (traj.duration() * 1000.0).ceil() as usize;
    for k in 0..=samples {
        let t = k as f64 / 1000.0;
        let s = traj.sample_hinted(t, &mut hint);
        assert!(
            s.vel.norm() <= lim.max_speed * (1.0 + 1e-9),
            "|v| = {} > {} at t = {t}",
            s.vel.norm(),
            lim.max_speed
        );
        assert!(
            s.acc.norm() <= lim.max_accel * (1.0 + 1e-9),
            "|a| = {} > {} at t = {t}",
            s.acc.norm(),
            lim.max_accel
        );
    }
}

/// `a` and `b` agree to 1e-9 relative (absolute below 1).
fn assert_close(a: Vector3<f64>, b: Vector3<f64>, what: &str) {
    assert!(
        (a - b).norm() <= 1e-9 * a.norm().max(1.0),
        "{what}: {a} vs {b}"
    );
}

fn assert_same_bits(a: &Trajectory, b: &Trajectory) {
    let bits = |ts: &[f64]| ts.iter().map(|t| t.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(a.waypoint_times()), bits(b.waypoint_times()));
    let kin_bits = |k: Kinematics| {
        [k.pos, k.vel, k.acc]
            .iter()
            .flat_map(|v| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    };
    for k in 0..=200 {
        let t = a.duration() * k as f64 / 200.0;
        assert_eq!(kin_bits(a.sample(t)), kin_bits(b.sample(t)), "t = {t}");
    }
}

/// A start velocity or acceleration of norm `fraction × limit`, along the first leg
/// (`along`) or in the direction `(heading, elev)`.
fn start_vector(
    waypoints: &[Vector3<f64>],
    along: bool,
    heading: f64,
    elev: f64,
    norm: f64,
) -> Vector3<f64> {
    let leg = waypoints[1] - waypoints[0];
    let dir = if along && leg.norm() > 0.0 {
        leg.normalize()
    } else {
        Vector3::new(
            heading.cos() * elev.cos(),
            heading.sin() * elev.cos(),
            elev.sin(),
        )
    };
    dir * norm
}

/// One start vector: along the first leg?, heading, elevation, fraction of the limit.
type StartVector = (bool, f64, f64, f64);

/// Start velocity and acceleration as fractions of the limits, each along the first leg or
/// in a random direction.
fn start_set() -> impl Strategy<Value = (StartVector, StartVector)> {
    let one = || {
        (
            prop::bool::ANY,
            0.0f64..std::f64::consts::TAU,
            -1.5f64..1.5,
            0.0f64..0.6,
        )
    };
    (one(), one())
}

fn moving_start(
    waypoints: &[Vector3<f64>],
    lim: &Limits,
    (vel, acc): (StartVector, StartVector),
) -> Kinematics {
    Kinematics {
        pos: waypoints[0],
        vel: start_vector(waypoints, vel.0, vel.1, vel.2, vel.3 * lim.max_speed),
        acc: start_vector(waypoints, acc.0, acc.1, acc.2, acc.3 * lim.max_accel),
    }
}

/// The trajectory, or the case rejected when the start is not reachable (a known limit of the
/// stretch-only search, a few % of random starts; proptest fails if rejections pile up).
/// Any other error fails the test.
fn reachable(r: Result<Trajectory, TimingError>) -> Result<Trajectory, TestCaseError> {
    match r {
        Err(TimingError::StartNotReachable { .. }) => {
            Err(TestCaseError::reject("start not reachable"))
        }
        r => Ok(r.unwrap()),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn smooth_from_rest_is_smooth_owned_bit_for_bit(waypoints in walk(), lim in limit_set(), nudge in -1e-7f64..1e-7) {
        let owned = Trajectory::smooth_owned(waypoints.clone(), &lim).unwrap();
        // A negative zero and a position off by rounding are still rest at the waypoint.
        let rest = Kinematics {
            pos: waypoints[0] + Vector3::new(nudge, 0.0, 0.0),
            vel: Vector3::new(-0.0, 0.0, 0.0),
            acc: Vector3::zeros(),
        };
        let from = Trajectory::smooth_from(&rest, waypoints.clone(), &lim).unwrap();
        assert_same_bits(&owned, &from);
        prop_assert_eq!(owned.stretch_iterations(), from.stretch_iterations());
    }

    #[test]
    fn smooth_from_a_moving_start(waypoints in walk(), lim in limit_set(), start in start_set()) {
        let start = moving_start(&waypoints, &lim, start);
        let traj = reachable(Trajectory::smooth_from(&start, waypoints.clone(), &lim))?;
        assert_passes_through(&traj, &waypoints);
        assert_c2(&traj);
        let s = traj.sample(0.0);
        prop_assert_eq!(s.pos, waypoints[0]);
        assert_close(s.vel, start.vel, "start velocity");
        assert_close(s.acc, start.acc, "start acceleration");
        assert_at_rest(traj.sample(traj.duration()));
        assert_within_limits(&traj, &lim);
        prop_assert!(traj.waypoint_times().windows(2).all(|w| w[1] > w[0]));
    }

    /// Planning cycle by cycle: A looks `ghosts` waypoints past the hand-over waypoint `n`,
    /// B continues from A's state there through the rest of the walk and a further one.
    #[test]
    fn hand_over_is_c2(
        w in walk(),
        tail in walk(),
        lim in limit_set(),
        cut in 0.0f64..1.0,
        ghosts in 1usize..4,
    ) {
        let n = ((cut * (w.len() - 1) as f64) as usize).min(w.len() - 2);
        let a = Trajectory::smooth(&w[..(n + ghosts).min(w.len() - 1) + 1], &lim).unwrap();
        let t_n = a.waypoint_times()[n];
        let state = a.sample(t_n);
        let mut later = w[n..].to_vec();
        let shift = w[w.len() - 1] - tail[0];
        later.extend(tail[1..].iter().map(|p| p + shift));
        let b = reachable(Trajectory::smooth_from(&state, later.clone(), &lim))?;
        // A's left limit at t_n (the piece ending there) against B's start.
        let left = if n == 0 { a.sample(0.0) } else { a.eval(a.piece_at(t_n) - 1, t_n) };
        let right = b.sample(0.0);
        assert_close(left.pos, right.pos, "join position");
        assert_close(left.vel, right.vel, "join velocity");
        assert_close(left.acc, right.acc, "join acceleration");
        assert_passes_through(&b, &later);
        assert_c2(&b);
        assert_at_rest(b.sample(b.duration()));
        assert_within_limits(&b, &lim);
    }

    #[test]
    fn any_start_is_a_result_not_a_panic(
        waypoints in walk(),
        v in prop::array::uniform3(prop::num::f64::ANY),
        a in prop::array::uniform3(prop::num::f64::ANY),
        scale in prop::sample::select(vec![1e-300, 1e-3, 1.0, 1e3, 1e300]),
    ) {
        let start = Kinematics {
            pos: waypoints[0],
            vel: Vector3::from(v).map(|c| c * scale),
            acc: Vector3::from(a).map(|c| c * scale),
        };
        let _ = Trajectory::smooth_from(&start, waypoints, &limits(5.0, 8.0, 3.0));
    }
}

#[test]
fn smooth_from_two_waypoints_and_limit_states() {
    let w = vec![Vector3::zeros(), Vector3::new(10.0, 0.0, 0.0)];
    let lim = limits(4.0, 6.0, 2.0);
    for (vel, acc) in [
        (Vector3::new(3.0, 0.0, 0.0), Vector3::new(-1.0, 0.5, 0.0)),
        (Vector3::new(-3.0, 2.0, 1.0), Vector3::new(1.0, 1.0, 0.0)),
        // At exactly the speed and acceleration limits, braking.
        (Vector3::new(6.0, 0.0, 0.0), Vector3::new(-2.0, 0.0, 0.0)),
    ] {
        let start = Kinematics {
            pos: w[0],
            vel,
            acc,
        };
        let traj = Trajectory::smooth_from(&start, w.clone(), &lim).unwrap();
        assert_passes_through(&traj, &w);
        assert_c2(&traj);
        let s = traj.sample(0.0);
        assert_close(s.vel, vel, "start velocity");
        assert_close(s.acc, acc, "start acceleration");
        assert_at_rest(traj.sample(traj.duration()));
        assert_within_limits(&traj, &lim);
    }
}

#[test]
fn bad_starts_are_errors() {
    let w = vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(11.0, 2.0, 3.0)];
    let lim = limits(5.0, 8.0, 3.0);
    let ok = Kinematics {
        pos: w[0],
        vel: Vector3::new(2.0, 0.0, 0.0),
        acc: Vector3::new(0.0, 1.0, 0.0),
    };
    let from = |k: Kinematics| Trajectory::smooth_from(&k, w.clone(), &lim);
    assert!(from(ok).is_ok());
    let nan = Vector3::new(f64::NAN, 0.0, 0.0);
    let inf = Vector3::new(0.0, f64::INFINITY, 0.0);
    for bad in [
        Kinematics { pos: nan, ..ok },
        Kinematics { vel: nan, ..ok },
        Kinematics { acc: inf, ..ok },
    ] {
        assert_eq!(from(bad).unwrap_err(), TimingError::NonFiniteStart);
    }
    assert!(matches!(
        from(Kinematics {
            vel: Vector3::new(8.1, 0.0, 0.0),
            ..ok
        }),
        Err(TimingError::StartOverLimit {
            quantity: "speed",
            ..
        })
    ));
    assert!(matches!(
        from(Kinematics {
            acc: Vector3::new(0.0, 0.0, -3.1),
            ..ok
        }),
        Err(TimingError::StartOverLimit {
            quantity: "acceleration",
            ..
        })
    ));
    let off = Kinematics {
        pos: w[0] + Vector3::new(0.0, 1e-3, 0.0),
        ..ok
    };
    assert!(matches!(
        from(off),
        Err(TimingError::StartOffWaypoint { distance }) if (distance - 1e-3).abs() < 1e-12
    ));
    let near = Kinematics {
        pos: w[0] + Vector3::new(0.0, 5e-7, 0.0),
        ..ok
    };
    assert_eq!(from(near).unwrap().waypoint(0), Some(w[0]));
    // Waypoint and limit errors come first.
    assert_eq!(
        Trajectory::smooth_from(&ok, w[..1].to_vec(), &lim).unwrap_err(),
        TimingError::TooFewWaypoints { got: 1 }
    );
    assert!(matches!(
        Trajectory::smooth_from(&ok, w.clone(), &limits(5.0, 8.0, 0.0)),
        Err(TimingError::NotPositive {
            field: "max_accel",
            ..
        })
    ));
    // At full speed and still speeding up: the speed limit is broken at once, however long
    // the segments.
    let flooring_it = Kinematics {
        vel: Vector3::new(8.0, 0.0, 0.0),
        acc: Vector3::new(3.0, 0.0, 0.0),
        ..ok
    };
    assert!(matches!(
        from(flooring_it),
        Err(TimingError::StartNotReachable { .. })
    ));
}

/// Three planning cycles over a patrol, each looking two waypoints ahead: every hand-over is
/// reachable and C2.
#[test]
fn patrol_planned_cycle_by_cycle() {
    let w: Vec<_> = (0..15)
        .map(|i| {
            let a = 0.7 * i as f64;
            Vector3::new(15.0 * a.cos(), 15.0 * a.sin(), 10.0 + (i % 3) as f64)
        })
        .collect();
    let lim = limits(5.0, 7.0, 2.5);
    let mut state = Kinematics {
        pos: w[0],
        vel: Vector3::zeros(),
        acc: Vector3::zeros(),
    };
    for first in [0, 4, 8] {
        let cycle = Trajectory::smooth_from(&state, w[first..first + 7].to_vec(), &lim).unwrap();
        assert_c2(&cycle);
        assert_within_limits(&cycle, &lim);
        let s = cycle.sample(0.0);
        assert_close(s.vel, state.vel, "hand-over velocity");
        assert_close(s.acc, state.acc, "hand-over acceleration");
        state = cycle.sample(cycle.waypoint_times()[4]);
        assert!(state.vel.norm() > 0.5, "still moving at the hand-over");
    }
}
