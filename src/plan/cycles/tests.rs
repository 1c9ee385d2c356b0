use super::*;
use crate::plan::separation;
use proptest::prelude::*;

/// A helix mission of `vehicles` vehicles with `cycles` (TOML value) and extra `[map]` lines.
fn mission(vehicles: usize, steps: usize, cycles: &str, map: &str, min_sep: f64) -> Mission {
    let mut src = format!(
        r#"
name = "t"
[contour]
kind = "helix"
r0 = 15.0
pitch = 8.0
turns = 2.0
z0 = 5.0
steps = {steps}
[map]
scale = 2.5
transient = 2000
cycles = {cycles}
{map}
[safety]
min_separation = {min_sep}
max_radius = 25.0
max_alt = 40.0
"#
    );
    for i in 0..vehicles {
        src.push_str(&format!(
            "[[vehicle]]\nid = {}\nphase = {}\ninitial = [{}, {}]\nhome = [{}, -20, 0]\n",
            i + 1,
            (i * (2 * steps - 2)) / vehicles,
            0.1 + 0.013 * i as f64,
            0.12 - 0.007 * i as f64,
            5 * i
        ));
    }
    Mission::from_toml_str(&src).expect("mission")
}

/// Plans `n` cycles, or the error.
fn plan(m: &Mission, n: usize) -> Result<(CyclePlanner, Vec<CycleReport>), CycleError> {
    let mut p = CyclePlanner::new(m).expect("planner");
    let mut reports = Vec::new();
    for _ in 0..n {
        reports.push(p.next_cycle()?);
    }
    Ok((p, reports))
}

/// Left and right limits of the plan at every hand-over agree (C²).
fn assert_joins_c2(p: &Plan) {
    for w in p.legs.windows(2) {
        let (prev, next) = (&w[0], &w[1]);
        let t_local = prev.trajectory.waypoint_times()[prev.flown - 1];
        let left = prev.trajectory.sample(t_local);
        let right = next.trajectory.sample(0.0);
        assert!((prev.t0 + t_local - next.t0).abs() < 1e-9, "hand-over time");
        for (what, a, b) in [
            ("position", left.pos, right.pos),
            ("velocity", left.vel, right.vel),
            ("acceleration", left.acc, right.acc),
        ] {
            assert!(
                (a - b).norm() <= 1e-6 * (1.0 + a.norm()),
                "{what} jumps at the hand-over at t = {}: {a} vs {b}",
                next.t0
            );
        }
    }
}

#[test]
fn one_cycle_is_the_plan_of_a_one_cycle_mission_until_its_tail() {
    // Cycle 0 of a mission of cycles starts like the mission without them: same waypoints.
    let m = mission(2, 12, "3", "", 1.0);
    let (p, _) = plan(&m, 1).expect("cycle 0");
    let mut single = m.clone();
    single.map.cycles = crate::mission::Cycles::Single;
    let plans = crate::plan::plan_mission(&single).expect("single");
    for (a, b) in p.plans().iter().zip(&plans) {
        let l = m.cycle_len();
        assert!(a.waypoints().take(l + 1).eq(b.waypoints()));
        // Then the ghosts, to rest: more waypoints than the single plan.
        assert_eq!(a.waypoint_count(), l + 1 + GHOSTS);
    }
}

#[test]
fn cycles_hand_over_without_a_jump_and_keep_every_station() {
    let m = mission(3, 12, "4", "", 1.5);
    let (p, reports) = plan(&m, 4).expect("4 cycles");
    assert_eq!(reports.len(), 4);
    let l = m.cycle_len();
    for plan in p.plans() {
        assert_eq!(plan.cycles(), 4);
        // The last cycle ends at rest on its own last waypoint.
        assert_eq!(plan.waypoint_count(), 4 * l + 1);
        let end = plan.kinematics(plan.duration());
        assert!(end.vel.norm() < 1e-9 && end.acc.norm() < 1e-9);
        assert_joins_c2(&plan);
        for k in 0..4 {
            let mut seen = vec![false; m.steps];
            for j in k * l..=(k + 1) * l {
                seen[plan.waypoint(j).expect("waypoint").station] = true;
            }
            assert!(seen.iter().all(|&s| s), "cycle {k} visits every station");
        }
    }
    for r in &reports {
        let a = r.one_clock.expect("closest");
        assert!(a.distance >= m.safety.min_separation, "{r:?}");
    }
}

#[test]
fn the_search_is_deterministic_and_seeded() {
    let m = mission(3, 12, "4", "", 1.5);
    let (a, _) = plan(&m, 4).expect("a");
    let (b, _) = plan(&m, 4).expect("b");
    for (pa, pb) in a.plans().iter().zip(&b.plans()) {
        assert!(pa.waypoints().eq(pb.waypoints()));
        assert!(pa.waypoint_times().eq(pb.waypoint_times()));
    }
    assert_ne!(candidate_seed(0, 1, 0, 1), candidate_seed(1, 1, 0, 1));
    assert_ne!(candidate_seed(0, 1, 0, 1), candidate_seed(0, 2, 0, 1));
    assert_ne!(candidate_seed(0, 1, 0, 1), candidate_seed(0, 1, 1, 1));
}

#[test]
fn a_separation_no_candidate_can_keep_fails_with_the_reason() {
    // 12 m apart is more than the offsets can ever give vehicles that pass each other.
    let m = mission(2, 12, "3", "", 12.0);
    match plan(&m, 3) {
        Err(CycleError::NoCandidate {
            best,
            needed,
            tried,
            ..
        }) => {
            assert!(best < needed);
            assert!(tried >= 1);
        }
        other => panic!("expected NoCandidate, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn a_failed_cycle_keeps_the_cycles_before() {
    let m = mission(2, 12, "\"endless\"", "", 1.0);
    let (mut p, _) = plan(&m, 2).expect("2 cycles");
    let before: Vec<usize> = p.plans().iter().map(Plan::waypoint_count).collect();
    p.candidates = 1;
    p.m.safety.min_separation = 50.0;
    assert!(p.next_cycle().is_err());
    let after: Vec<usize> = p.plans().iter().map(Plan::waypoint_count).collect();
    assert_eq!(before, after);
    assert_eq!(p.cycles_done(), 2);
    // The last cycle still runs on along its tail to rest.
    for plan in p.plans() {
        let end = plan.kinematics(plan.duration());
        assert!(end.vel.norm() < 1e-9);
    }
}

#[test]
fn endless_patrols_extend_cycle_by_cycle() {
    let m = mission(2, 10, "\"endless\"", "max_duration = 600", 1.0);
    let (p, _) = plan(&m, 5).expect("5 cycles");
    assert!(!p.finished());
    for plan in p.plans() {
        assert_eq!(plan.cycles(), 5);
        assert_joins_c2(&plan);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]

    /// Every cycle the search accepts passes the brute-force separation check of the whole
    /// plan, and the hand-overs are C².
    #[test]
    fn accepted_cycles_pass_the_brute_force_check(
        vehicles in 2usize..4,
        steps in 8usize..16,
        seed in 0u64..1000,
        scale in 1.5f64..3.0,
        min_sep in 0.5f64..1.5,
    ) {
        let mut m = mission(vehicles, steps, "3", &format!("search_seed = {seed}"), min_sep);
        m.map.scale = scale;
        let planned = plan(&m, 3);
        // A refusal is an answer (another case is drawn); what is accepted must be right.
        prop_assume!(planned.is_ok());
        let (p, reports) = planned.map_err(|e| TestCaseError::fail(e.to_string()))?;
        let plans = p.plans();
        let dt = crate::plan::separation_dt(&m);
        let brute = separation(&plans, dt).expect("a fleet");
        prop_assert!(
            brute.min_distance >= min_sep - 1e-3,
            "brute force {} m at t = {} < {min_sep}; search: {:?}",
            brute.min_distance, brute.t, reports
        );
        for plan in &plans {
            assert_joins_c2(plan);
        }
    }
}

#[test]
fn an_endless_patrol_forgets_cycles_long_flown_and_plans_on_the_same() {
    let m = mission(2, 10, "\"endless\"", "", 1.0);
    let (mut a, _) = plan(&m, 4).expect("4 cycles");
    let (mut b, _) = plan(&m, 4).expect("4 cycles");
    let t = a.plans()[0].cycle_start(2).expect("cycle 2");
    a.forget_before(t);
    for (pa, pb) in a.plans().iter().zip(&b.plans()) {
        assert!(pa.cycles() == 4 && pa.legs.len() < 4, "forgot nothing");
        assert_eq!(pa.waypoint_count(), pb.waypoint_count());
        let end = pb.duration();
        for k in 0..100 {
            let s = t + (end - t) * k as f64 / 100.0;
            assert_eq!(pa.sample(s), pb.sample(s), "at {s}");
        }
    }
    // The next cycle is the same as without forgetting.
    a.next_cycle().expect("cycle 4");
    b.next_cycle().expect("cycle 4");
    for (pa, pb) in a.plans().iter().zip(&b.plans()) {
        let (s0, s1) = (pb.cycle_start(4).expect("4"), pb.duration());
        assert_eq!(pa.cycle_start(4), Some(s0));
        assert_eq!(pa.sample(0.5 * (s0 + s1)), pb.sample(0.5 * (s0 + s1)));
    }
}

/// The 8 h long run's fleet (bench/long_run.sh): before the search checked that a hand-over
/// can be continued, cycle 167 found no timeable candidate (the moving start was out of the
/// stretch loop's reach for all 64) and the patrol stopped.
#[test]
fn a_long_endless_patrol_never_reaches_a_hand_over_it_cannot_continue() {
    let src = include_str!("../../../tests/python/missions/ring3.toml")
        .replace("waypoints = 65", "cycles = \"endless\"\n# waypoints = 65");
    let m = Mission::from_toml_str(&src).expect("ring3");
    let mut p = CyclePlanner::new(&m).expect("planner");
    for k in 0..200 {
        if let Err(e) = p.next_cycle() {
            panic!("{e} (after {k} cycles)");
        }
        p.forget_before(p.plans()[0].duration() - 600.0);
    }
}

/// A vehicle's last cycle is compared with another's rest point only once that other's last
/// cycle is planned: before, ring3_fleet's three laps (vehicles on nearly one circle) were
/// refused for a rest point vehicle 2 never stops at (0.30 m at t = 42.4 s).
#[test]
fn the_last_cycle_is_not_checked_against_rest_points_that_are_not_the_end() {
    let src = include_str!("../../../tests/python/missions/ring3_fleet.toml");
    let m = Mission::from_toml_str(src).expect("ring3_fleet");
    assert_eq!(m.map.cycles, crate::mission::Cycles::Count(3));
    let (p, reports) = plan(&m, 3).expect("three laps");
    let plans = p.plans();
    let brute = separation(&plans, crate::plan::separation_dt(&m)).expect("fleet");
    assert!(brute.min_distance >= m.safety.min_separation, "{brute:?}");
    assert!(reports.iter().all(|r| r.one_clock.is_some()));
}

/// Every vehicle hands over within DRIFT_MAX of its place on the fleet's cycle clock, cycle
/// after cycle: the spacing the phases set is kept (one-way fleets would otherwise drift into
/// each other). Without the clock the tower's vehicles drifted 2-8 s a cycle, 63-85 s by
/// cycle 10.
#[test]
fn the_fleet_keeps_its_cycle_clock() {
    let src = include_str!("../../../config/tower.toml")
        .replace("# waypoints: default", "cycles = 12\n# waypoints: default");
    let m = Mission::from_toml_str(&src).expect("tower");
    let (p, _) = plan(&m, 12).expect("12 cycles");
    let l = m.cycle_len();
    let plans = p.plans();
    // The clock: each vehicle's end of cycle 1, and the fleet's mean cycle 1.
    let ends: Vec<(f64, f64)> = plans
        .iter()
        .map(|q| {
            (
                q.waypoint_time(l).expect("0"),
                q.waypoint_time(2 * l).expect("1"),
            )
        })
        .collect();
    let mean = ends.iter().map(|(a, b)| b - a).sum::<f64>() / ends.len() as f64;
    let mut worst: f64 = 0.0;
    for (q, (_, first)) in plans.iter().zip(&ends) {
        for k in 2..11 {
            let t = q.waypoint_time((k + 1) * l).expect("hand-over");
            worst = worst.max((t - (first + (k - 1) as f64 * mean)).abs() / mean);
        }
    }
    println!("worst drift {:.2} % of a {mean:.1} s cycle", 100.0 * worst);
    // Within the window when the separation allows, pulled back towards it when not.
    assert!(worst <= 3.0 * DRIFT_MAX, "drift {worst}");
}

/// Every waypoint of every vehicle's plan, bit for bit.
fn waypoints(plans: &[Plan]) -> Vec<[u64; 3]> {
    plans
        .iter()
        .flat_map(|p| {
            p.waypoints()
                .map(|w| w.pos.map(f64::to_bits).into())
                .collect::<Vec<_>>()
        })
        .collect()
}

fn keyed(m: &Mission, secret: &str) -> Mission {
    let key = crate::mission::key::PlanKey::from_secret(secret);
    m.clone()
        .with_plan_key(key)
        .expect("a mission of cycles takes a key")
}

/// With a key the plans are the key's: unlike the keyless ones and another key's, the same
/// for everyone holding it, and still checked like any other (issue 19 §2).
#[test]
fn a_plan_key_decides_the_plans_and_the_same_key_gives_the_same_plans() {
    let m = mission(2, 6, "2", "", 2.0);
    let bare = waypoints(&plan(&m, 2).expect("keyless").0.plans());
    let (p, reports) = plan(&keyed(&m, "first key"), 2).expect("keyed");
    let first = waypoints(&p.plans());
    let again = waypoints(&plan(&keyed(&m, "first key"), 2).expect("keyed").0.plans());
    let other = waypoints(&plan(&keyed(&m, "other key"), 2).expect("keyed").0.plans());
    assert_eq!(first, again, "one key, one plan");
    assert_ne!(first, bare);
    assert_ne!(first, other);
    assert_eq!(first.len(), bare.len());
    // Checked as the keyless plans are: one clock at or above min_separation, in the fence.
    let brute = separation(&p.plans(), crate::plan::separation_dt(&m)).expect("fleet");
    assert!(brute.min_distance >= m.safety.min_separation, "{brute:?}");
    assert!(reports.iter().all(|r| r.one_clock.is_some()));
}

/// `rekey = "cycle"`: every cycle's states come from the key; by default only the first's
/// (the later ones continue its orbit, as without a key).
#[test]
fn rekey_cycle_gives_every_cycle_states_of_its_own() {
    let m = mission(2, 6, "3", "", 2.0);
    let start = plan(&keyed(&m, "k"), 3).expect("keyed").0.plans();
    let mut every = m.clone();
    every.map.rekey = crate::mission::Rekey::Cycle;
    let every = plan(&keyed(&every, "k"), 3).expect("rekeyed").0.plans();
    for (a, b) in start.iter().zip(&every) {
        // Cycle 0 is keyed alike; the next cycles differ.
        assert_eq!(
            a.legs[0].trajectory.waypoint(3),
            b.legs[0].trajectory.waypoint(3)
        );
        assert_ne!(
            a.legs[1].trajectory.waypoint(3),
            b.legs[1].trajectory.waypoint(3)
        );
        assert_joins_c2(b);
    }
}

/// A key needs a mission of cycles, and `rekey = "cycle"` a key: both refused by name.
#[test]
fn a_key_without_cycles_and_rekey_without_a_key_are_refused() {
    let mut single = mission(1, 6, "2", "", 2.0);
    single.map.cycles = Cycles::Single;
    let key = crate::mission::key::PlanKey::from_secret("k");
    let e = single.with_plan_key(key).expect_err("no cycles");
    assert_eq!(e.issues[0].path, "map.key_file");
    let mut m = mission(1, 6, "2", "", 2.0);
    m.map.rekey = crate::mission::Rekey::Cycle;
    let e = m.with_plan_key(None).expect_err("no key");
    assert_eq!(e.issues[0].path, "map.rekey");
}
