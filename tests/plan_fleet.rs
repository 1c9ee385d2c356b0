//! Planning a fleet: sensitivity of the chaos, the bounce sequence, the paper's u-sweep,
//! separation against a brute-force scan, yaw modes and determinism.

use hyperpatrol::chaos::{MapKind, Ndmh};
use hyperpatrol::mission::{Mission, YawMode};
use hyperpatrol::plan::{self, plan_mission, plan_vehicle, station_of, PlanInputs};

fn mission(src: &str) -> Mission {
    match Mission::from_toml_str(src) {
        Ok(m) => m,
        Err(e) => panic!("test mission is invalid:\n{e}"),
    }
}

/// A helix with `n` vehicles; `extra` is appended to the [[vehicle]] tables' common part.
fn helix(n: usize, vehicle_extra: &str, map_extra: &str) -> String {
    let mut s = format!(
        r#"
name = "fleet"
[contour]
kind = "helix"
r0 = 15.0
pitch = 8.0
turns = 2.0
z0 = 5.0
steps = 30
[map]
scale = 2.0
{map_extra}
[safety]
separation_policy = "warn"
max_radius = 30.0
max_alt = 60.0
"#
    );
    for i in 0..n {
        s += &format!(
            "[[vehicle]]\nid = {}\nhome = [{}, -40, 0]\n{vehicle_extra}\n",
            i + 1,
            5 * i
        );
    }
    s
}

#[test]
fn close_initial_conditions_give_different_offsets_after_the_transient() {
    // (0.1, 0.1) and (0.11, 0.11) (the defaults of vehicles 0 and 1), same phase.
    let m = mission(&helix(2, "phase = 0", "transient = 49000\nwaypoints = 200"));
    assert_eq!(m.vehicles[0].initial, [0.1, 0.1]);
    assert_eq!(m.vehicles[1].initial, [0.11, 0.11]);
    let stations = m.stations().expect("stations");
    let plans = plan_mission(&m).expect("plans");
    let s = m.map.scale;
    let far = plans[0]
        .waypoints()
        .zip(plans[1].waypoints())
        .filter(|(a, b)| {
            assert_eq!(a.station, b.station);
            let p = stations[a.station].position;
            ((a.pos - p) - (b.pos - p)).norm() > s / 2.0
        })
        .count();
    assert!(
        far > 200 * 6 / 10,
        "only {far}/200 waypoints apart by > S/2"
    );
}

#[test]
fn waypoints_follow_the_bounce_sequence_with_the_phase() {
    let m = mission(&helix(1, "phase = 5", "transient = 100\nwaypoints = 130"));
    let plans = plan_mission(&m).expect("plans");
    let stations: Vec<usize> = plans[0].waypoints().map(|w| w.station).collect();
    // steps = 30: 5,6,...,29,28,...,0,1,... (cycle 58).
    let mut expect = Vec::new();
    let mut s: i64 = 5;
    let mut dir: i64 = 1;
    for _ in 0..130 {
        expect.push(s as usize);
        if s + dir < 0 || s + dir > 29 {
            dir = -dir;
        }
        s += dir;
    }
    assert_eq!(stations, expect);
    assert_eq!(station_of(0, 5, 30, false), 5);
    // Waypoint j lies at P[s] + S·(q·E1 + x·E2): its offset from the station is ≤ S·|state|.
    let st = m.stations().expect("stations");
    for w in plans[0].waypoints() {
        let off = w.pos - st[w.station].position;
        assert!(
            off.dot(&st[w.station].tangent).abs() < 1e-9,
            "offset in the normal plane"
        );
    }
}

#[test]
fn station_at_is_the_station_of_the_sample() {
    // The status board takes each setpoint's station from `station_at`, not a whole sample.
    let m = mission(&helix(2, "", "transient = 100\nwaypoints = 40"));
    let plans = plan_mission(&m).expect("plans");
    for p in &plans {
        let n = (p.duration() / 0.013).ceil() as usize;
        let mut seen = std::collections::BTreeSet::new();
        for i in 0..=n + 10 {
            let t = i as f64 * 0.013 - 0.05;
            assert_eq!(p.station_at(t), p.sample(t).station, "t = {t}");
            seen.insert(p.station_at(t));
        }
        assert!(seen.len() > 5, "stations seen: {seen:?}");
    }
}

#[test]
fn default_phases_start_vehicles_on_different_stations() {
    let m = mission(&helix(3, "", "transient = 100"));
    let plans = plan_mission(&m).expect("plans");
    let firsts: Vec<usize> = plans
        .iter()
        .map(|p| p.waypoint(0).expect("waypoint 0").station)
        .collect();
    assert_eq!(firsts, vec![0, 10, 19]);
}

/// Paper §5: on a horizontal circle of radius 3 the waypoints' z' = S·x; over a u-sweep the
/// band spans about ±1.65 at S = 1 and ±0.82 at S = 0.5.
#[test]
fn u_sweep_of_z_matches_the_paper() {
    let src = r#"
name = "usweep"
[contour]
kind = "circle"
radius = 3.0
z = 0.0
steps = 25
[map]
scale = 1.0
transient = 1000
waypoints = 200
[safety]
min_alt = -10.0
[[vehicle]]
id = 1
home = [0, -40, 0]
"#;
    let m = mission(src);
    let stations = m.stations().expect("stations");
    for (scale, expect) in [(1.0, 1.65), (0.5, 0.82)] {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..=97 {
            let mut inp = PlanInputs::for_vehicle(&m, &stations, 0);
            inp.scale = scale;
            inp.map = MapKind::Ndmh(Ndmh {
                u: i as f64 / 100.0,
                ..Ndmh::default()
            });
            let p = plan_vehicle(&inp).expect("bounded for u in 0..0.97");
            for w in p.waypoints() {
                lo = lo.min(w.pos.z);
                hi = hi.max(w.pos.z);
            }
        }
        assert!(
            (hi - expect).abs() < 0.1 * scale / 1.0,
            "S = {scale}: max z {hi}"
        );
        assert!(
            (lo + expect).abs() < 0.1 * scale / 1.0,
            "S = {scale}: min z {lo}"
        );
    }
}

#[test]
fn divergent_orbit_is_an_error_naming_the_vehicle() {
    let m = mission(&helix(1, "", "transient = 100"));
    let stations = m.stations().expect("stations");
    let mut inp = PlanInputs::for_vehicle(&m, &stations, 0);
    inp.map = MapKind::Ndmh(Ndmh {
        u: 0.99,
        ..Ndmh::default()
    });
    inp.transient = 49_000;
    let e = plan_vehicle(&inp).expect_err("u = 0.99 diverges");
    assert!(matches!(e, plan::PlanError::Diverged { .. }));
    assert!(e.to_string().contains("vehicle 1"), "{e}");
}

/// Brute-force O(n²) closest approach sampled every `dt`.
fn brute_force(plans: &[plan::Plan], dt: f64) -> (f64, usize, usize) {
    let t_end = plans.iter().map(|p| p.duration()).fold(0.0, f64::max);
    let mut best = (f64::INFINITY, 0, 0);
    let mut t = 0.0;
    while t <= t_end {
        for a in 0..plans.len() {
            for b in a + 1..plans.len() {
                let d = (plans[a].sample(t).pos - plans[b].sample(t).pos).norm();
                if d < best.0 {
                    best = (d, a, b);
                }
            }
        }
        t += dt;
    }
    best
}

#[test]
fn separation_matches_a_brute_force_scan() {
    for (n, extra, scale) in [
        (6, "transient = 500\nwaypoints = 40", "2.0"),
        (4, "transient = 777\nwaypoints = 30", "3.0"),
    ] {
        let src = helix(n, "", extra).replace("scale = 2.0", &format!("scale = {scale}"));
        let m = mission(&src);
        let plans = plan_mission(&m).expect("plans");
        let fast = plan::separation(&plans, 0.5).expect("two or more plans");
        let (d, a, b) = brute_force(&plans, 0.01);
        // The refined minimum is continuous-time: never above the fine scan, and the fine
        // scan (vehicles ≤ 8 m/s, dt = 0.01) is at most 0.08 m above the true minimum.
        assert!(fast.min_distance <= d + 1e-9, "fast {fast:?} vs brute {d}");
        assert!(d - fast.min_distance < 0.1, "fast {fast:?} vs brute {d}");
        assert_eq!((fast.a, fast.b), (a, b));
        let at = (plans[fast.a].sample(fast.t).pos - plans[fast.b].sample(fast.t).pos).norm();
        assert!(
            (at - fast.min_distance).abs() < 1e-9,
            "reported t gives the distance"
        );
    }
}

#[test]
fn separation_of_one_vehicle_is_none() {
    let m = mission(&helix(1, "", "transient = 100"));
    let plans = plan_mission(&m).expect("plans");
    assert!(plan::separation(&plans, 0.1).is_none());
}

#[test]
fn yaw_modes() {
    let base = helix(1, "", "transient = 100");
    // face_axis: from the vehicle towards the axis point at its height.
    let m = mission(&base);
    let p = &plan_mission(&m).expect("plans")[0];
    for k in 0..50 {
        let s = p.sample(p.duration() * k as f64 / 50.0);
        let expect = (-s.pos.y).atan2(-s.pos.x);
        assert!((s.yaw - expect).abs() < 1e-12);
    }
    // along_track: the direction of horizontal velocity while moving.
    let m = mission(&base.replace("[safety]", "[stream]\nyaw = \"along_track\"\n[safety]"));
    assert_eq!(m.stream.yaw, YawMode::AlongTrack);
    let p = &plan_mission(&m).expect("plans")[0];
    let mut moving = 0;
    for k in 0..200 {
        let s = p.sample(p.duration() * k as f64 / 200.0);
        assert!(s.yaw.is_finite());
        if s.vel.x.hypot(s.vel.y) > 0.5 {
            moving += 1;
            assert!((s.yaw - s.vel.y.atan2(s.vel.x)).abs() < 1e-12);
        }
    }
    assert!(moving > 100);
    // fixed: 90° ENU is north.
    let m = mission(&base.replace(
        "[safety]",
        "[stream]\nyaw = \"fixed\"\nfixed_yaw_deg = 90\n[safety]",
    ));
    let p = &plan_mission(&m).expect("plans")[0];
    assert!((p.sample(1.0).yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn samples_clamp_and_name_their_station() {
    let m = mission(&helix(1, "", "transient = 100"));
    let p = &plan_mission(&m).expect("plans")[0];
    let end = p.sample(p.duration() + 100.0);
    assert_eq!(end.t, p.duration());
    let last = p.waypoint(p.waypoint_count() - 1).expect("last waypoint");
    assert_eq!(end.waypoint, last.j);
    assert!((end.pos - last.pos).norm() < 1e-6);
    let start = p.sample(-5.0);
    let first = p.waypoint(0).expect("waypoint 0");
    assert_eq!(start.station, first.station);
    assert!((start.pos - first.pos).norm() < 1e-6);
    // At each waypoint time the sample sits on that waypoint and names its station.
    for (w, t) in p.waypoints().zip(p.waypoint_times()) {
        let s = p.sample(t);
        assert!((s.pos - w.pos).norm() < 1e-6);
        assert_eq!(s.station, w.station);
    }
}

#[test]
fn planning_is_deterministic() {
    let src = helix(3, "", "transient = 2000");
    let a = plan_mission(&mission(&src)).expect("plans");
    let b = plan_mission(&mission(&src)).expect("plans");
    for (pa, pb) in a.iter().zip(&b) {
        assert!(pa.waypoints().eq(pb.waypoints()));
        for k in 0..100 {
            let t = pa.duration() * k as f64 / 100.0;
            assert_eq!(pa.sample(t), pb.sample(t));
        }
    }
}

/// `plan --deconflict` never trades the room a flown plan needs for slip margin: on the tower
/// mission it used to raise the slip margin by taking the one-clock approach from 2.52 m to
/// 2.16 m, less than the tracking error leaves above `min_separation` (2 m) in flight.
#[test]
fn deconflict_keeps_the_flown_allowance_above_min_separation_on_one_clock() {
    use hyperpatrol::preflight::deconflict::{deconflict, DeconflictOptions, FLOWN_ALLOWANCE_M};
    let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/tower.toml"))
        .expect("read tower");
    let m = mission(&src);
    let floor = m.safety.min_separation + FLOWN_ALLOWANCE_M;
    for seed in [1, 2] {
        let opts = DeconflictOptions {
            iterations: 300,
            seed,
        };
        let d = deconflict(&m, &opts).expect("deconflict");
        assert!(d.separation_before >= floor);
        assert!(
            d.separation_after >= floor,
            "seed {seed}: one clock {:.2} -> {:.2} m",
            d.separation_before,
            d.separation_after
        );
        assert!(d.after.min_distance >= d.before.min_distance);
    }
}

/// The adversary analysis's uniform random offsets: as large as the map's (each waypoint's
/// offset inside the box the vehicle's own offsets span), but not the map's, and the same for
/// the same seed.
#[test]
fn random_offsets_fill_the_maps_box_and_repeat_with_the_seed() {
    let m = mission(&helix(1, "", "waypoints = 120"));
    let stations = m.stations().expect("stations");
    let inp = PlanInputs::for_vehicle(&m, &stations, 0);
    let chaotic = plan_vehicle(&inp).expect("plan");
    let a = plan::plan_vehicle_random(&inp, 7).expect("random");
    let b = plan::plan_vehicle_random(&inp, 7).expect("random");
    let c = plan::plan_vehicle_random(&inp, 8).expect("random");
    let w = |p: &plan::Plan| p.waypoints().map(|w| w.pos).collect::<Vec<_>>();
    assert_eq!(w(&a), w(&b));
    assert_ne!(w(&a), w(&c));
    assert_ne!(w(&a), w(&chaotic));
    // Offsets from each waypoint's station, along the station's (e1, e2): inside the box
    // the map's own offsets span.
    let offsets = |p: &plan::Plan| -> Vec<(f64, f64)> {
        p.waypoints()
            .map(|w| {
                let st = &stations[w.station];
                let d = w.pos - st.position;
                (d.dot(&st.e1), d.dot(&st.e2))
            })
            .collect()
    };
    let (mine, theirs) = (offsets(&a), offsets(&chaotic));
    let span = |v: &[(f64, f64)], f: fn(&(f64, f64)) -> f64| {
        let it = v.iter().map(f);
        (
            it.clone().fold(f64::INFINITY, f64::min),
            it.fold(f64::NEG_INFINITY, f64::max),
        )
    };
    for f in [|o: &(f64, f64)| o.0, |o: &(f64, f64)| o.1] {
        let (lo, hi) = span(&theirs, f);
        let (rlo, rhi) = span(&mine, f);
        assert!(
            rlo >= lo - 1e-9 && rhi <= hi + 1e-9,
            "{rlo}..{rhi} outside {lo}..{hi}"
        );
        // 120 uniform draws fill most of the box.
        assert!(
            rhi - rlo > 0.8 * (hi - lo),
            "{rlo}..{rhi} against {lo}..{hi}"
        );
    }
}
