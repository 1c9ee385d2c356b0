use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;

use super::*;
use crate::keepout::Shape;

const TOWER: &str = include_str!("../../../config/tower.toml");

fn tower() -> Mission {
    Mission::from_toml_str(TOWER).expect("tower")
}

/// The tower's first two vehicles, a shorter patrol: quick to plan many times.
fn small() -> Mission {
    let mut m = tower();
    m.vehicles.truncate(2);
    m.map.waypoints = 40;
    m
}

fn plans_of(m: &Mission) -> Vec<Plan> {
    let st = m.stations().expect("stations");
    plan_each(m, &st)
        .into_iter()
        .collect::<Result<_, _>>()
        .expect("plans")
}

fn zone(shape: Shape, margin: f64) -> Keepout {
    Keepout {
        name: "k".into(),
        shape,
        margin,
    }
}

/// The smallest clearance of any plan sampled every 5 ms, waypoints included.
fn finest_clearance(m: &Mission, plans: &[Plan]) -> f64 {
    let mut worst = f64::INFINITY;
    for p in plans {
        let n = (p.duration() / 0.005).ceil() as usize;
        let points = (0..=n)
            .map(|i| p.sample((i as f64 * 0.005).min(p.duration())).pos)
            .chain(p.waypoints().map(|w| w.pos));
        for pos in points {
            if let Some((_, c)) = keepout::nearest(&m.keepouts, &pos) {
                worst = worst.min(c);
            }
        }
    }
    worst
}

#[test]
fn without_keepouts_nothing_changes() {
    let m = tower();
    assert_eq!(adapt(&m).expect("adapt"), Vec::<f64>::new());
    assert!(m
        .stations()
        .expect("stations")
        .iter()
        .all(|s| s.reach == 1.0));
}

#[test]
fn a_far_keepout_leaves_the_plans_bit_identical() {
    let before = plans_of(&tower());
    let mut m = tower();
    m.keepouts.push(zone(
        Shape::Sphere {
            centre: Vector3::new(200.0, 0.0, 20.0),
            radius: 5.0,
        },
        2.0,
    ));
    m.reach = adapt(&m).expect("adapt");
    assert!(m.reach.iter().all(|r| *r == 1.0), "{:?}", m.reach);
    let after = plans_of(&m);
    for (a, b) in before.iter().zip(&after) {
        assert!(a.waypoints().eq(b.waypoints()), "vehicle {}", a.vehicle_id);
        assert_eq!(a.duration().to_bits(), b.duration().to_bits());
    }
}

#[test]
fn a_mast_beside_the_contour_shrinks_the_scale_near_it_only() {
    let mut m = small();
    m.keepouts.push(zone(
        Shape::Cylinder {
            centre: Vector2::new(19.0, 0.0),
            radius: 1.0,
            z_lo: 0.0,
            z_hi: 40.0,
        },
        1.5,
    ));
    let unadapted = finest_clearance(&m, &plans_of(&m));
    assert!(
        unadapted < 0.0,
        "the test needs a mast the raw plan hits: {unadapted}"
    );
    m.reach = adapt(&m).expect("adapt");
    let c = finest_clearance(&m, &plans_of(&m));
    assert!(c >= 0.0, "a plan comes {c} m inside the margin");
    let st = m.stations().expect("stations");
    for (s, r) in st.iter().zip(&m.reach) {
        // Stations on the far side of the tower keep the whole scale.
        if s.position.x < -5.0 {
            assert_eq!(*r, 1.0, "station {} at {:?}", s.index, s.position);
        }
    }
    assert!(m.reach.iter().any(|r| *r < 0.7), "{:?}", m.reach);
    for w in m.reach.windows(2) {
        assert!((w[1] - w[0]).abs() <= TAPER + 1e-12, "{:?}", m.reach);
    }
}

#[test]
fn a_keepout_on_the_contour_is_refused_with_its_stations() {
    let mut m = tower();
    m.keepouts.push(zone(
        Shape::Cylinder {
            centre: Vector2::new(15.0, 0.0),
            radius: 1.0,
            z_lo: 0.0,
            z_hi: 12.0,
        },
        1.0,
    ));
    match adapt(&m) {
        Err(KeepoutError::Through {
            from, to, distance, ..
        }) => {
            assert!(from <= to && to < 40);
            // The first turn's station at angle 0 is station 0 (z = 5 m).
            assert_eq!(from, 0);
            assert!(distance < 1.0, "{distance}");
        }
        other => panic!("expected Through, got {other:?}"),
    }
    let mut m = tower();
    m.keepouts.push(zone(
        Shape::Cylinder {
            centre: Vector2::zeros(),
            radius: 30.0,
            z_lo: 0.0,
            z_hi: 50.0,
        },
        1.0,
    ));
    assert!(matches!(adapt(&m), Err(KeepoutError::Swallows { .. })));
}

fn arb_zone() -> impl Strategy<Value = Keepout> {
    let cylinder = (
        0.0..std::f64::consts::TAU,
        17.0..24.0f64,
        0.3..2.5f64,
        0.0..30.0f64,
        2.0..20.0f64,
    )
        .prop_map(|(a, d, r, lo, h)| Shape::Cylinder {
            centre: Vector2::new(d * a.cos(), d * a.sin()),
            radius: r,
            z_lo: lo,
            z_hi: lo + h,
        });
    let sphere = (
        0.0..std::f64::consts::TAU,
        0.0..22.0f64,
        5.0..35.0f64,
        0.5..3.0f64,
    )
        .prop_map(|(a, d, z, r)| Shape::Sphere {
            centre: Vector3::new(d * a.cos(), d * a.sin(), z),
            radius: r,
        });
    let boxed = (
        0.0..std::f64::consts::TAU,
        18.0..24.0f64,
        0.0..30.0f64,
        -3.2..3.2f64,
    )
        .prop_map(|(a, d, z, yaw)| Shape::Box {
            centre: Vector3::new(d * a.cos(), d * a.sin(), z),
            half: Vector3::new(2.0, 1.0, 3.0),
            yaw,
        });
    (prop_oneof![cylinder, sphere, boxed], 0.5..2.5f64).prop_map(|(s, m)| zone(s, m))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Whatever the keep-outs, an adapted plan never comes within a margin (sampled every
    /// 5 ms, far finer than the checks), the reach tapers, and a refusal is real: the swept
    /// contour itself is inside a margin.
    #[test]
    fn adapted_plans_keep_every_margin(zones in prop::collection::vec(arb_zone(), 1..4)) {
        let mut m = small();
        m.keepouts = zones;
        match adapt(&m) {
            Ok(reach) => {
                prop_assert_eq!(reach.len(), m.steps);
                for w in reach.windows(2) {
                    prop_assert!((w[1] - w[0]).abs() <= TAPER + 1e-12);
                }
                m.reach = reach;
                let c = finest_clearance(&m, &plans_of(&m));
                prop_assert!(c >= 0.0, "a plan comes {} m inside a margin", c);
            }
            Err(KeepoutError::Through { from, .. }) => {
                let st = m.contour.stations(m.steps).expect("stations");
                let probe = Probe::new(&st, from, m.contour.is_closed(), (0.0, 0.0), &m.keepouts);
                prop_assert!(probe.clearance(0.0, 0.0).1 < 0.0);
            }
            // The spline between stations bends off their chords: even at S_n = 0 it can
            // come nearer than the probe saw, by a few centimetres.
            Err(KeepoutError::Unresolved { scale, distance, margin, .. }) => {
                prop_assert_eq!(scale, 0.0);
                prop_assert!(distance < margin + 0.3, "{} m, margin {} m", distance, margin);
            }
            Err(e) => prop_assert!(false, "{}", e),
        }
    }
}
