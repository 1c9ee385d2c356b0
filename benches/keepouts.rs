//! The cost of keep-outs in planning: 10 masts beside the helix of the fleet benches, for 1 and
//! 100 vehicles: the plan without them, the per-station scale's adaptation (`adapt`: the probe
//! of every station and the rounds of re-planning it takes), and the whole check a live fence
//! upload runs before any vehicle flies the new plan (`validate_mission`: adaptation, plans,
//! geofence, margins, separation, slip). Then a live keep-out in the tower's endless patrol:
//! the re-plan replays the cycle search from the start up to the flown time, so it costs more
//! the longer the patrol has flown.
//!
//! Run: `cargo bench -p hyperpatrol --bench keepouts` (release; sizes as arguments, e.g.
//! `-- 1 100`). Each row is the median of 5 timed runs.

use std::time::Instant;

mod common;

use hyperpatrol::keepout::{Keepout, Shape};
use hyperpatrol::mission::Mission;
use hyperpatrol::plan::{keepout::adapt, plan_mission};
use hyperpatrol::preflight::validate_mission;

/// What the daemon keeps of the cycles behind the flown time (run::cycling).
const KEEP_BEHIND_S: f64 = 600.0;
use nalgebra::Vector2;

/// Ten masts 4.5 m outside the helix (r = 15 m), spread round it, each over two turns.
fn with_masts(mut m: Mission) -> Mission {
    let top = m
        .stations()
        .map_or(10.0, |s| s.last().map_or(10.0, |s| s.position.z));
    for k in 0..10 {
        let a = k as f64 * std::f64::consts::TAU / 10.0 + 0.3;
        let z0 = top * k as f64 / 10.0;
        m.keepouts.push(Keepout {
            name: format!("mast {k}"),
            shape: Shape::Cylinder {
                centre: Vector2::new(19.5 * a.cos(), 19.5 * a.sin()),
                radius: 1.0,
                z_lo: z0,
                z_hi: z0 + 16.0,
            },
            margin: 2.0,
        });
    }
    m
}

/// The tower patrolled endlessly with a mast beside it: the re-plan of a live upload after
/// `flown` s of patrol (the check, then the search up to a cycle past `flown`), and the cycles
/// it planned.
fn endless_replan(flown: f64) -> (f64, usize) {
    let src = include_str!("../config/tower.toml").replace(
        "# waypoints: default",
        "cycles = \"endless\"\n# waypoints: default",
    );
    let mut m = Mission::from_toml_str(&src).unwrap_or_else(|e| panic!("tower: {e}"));
    m.keepouts.push(Keepout {
        name: "crane".into(),
        shape: Shape::Cylinder {
            centre: Vector2::new(-19.5, 0.0),
            radius: 1.0,
            z_lo: -100.0,
            z_hi: 10_000.0,
        },
        margin: 2.0,
    });
    timed(|| {
        let v = validate_mission(m.clone()).unwrap_or_else(|e| panic!("{e}"));
        let Some(c) = v.cycles else {
            panic!("an endless mission without its cycle search")
        };
        let mut planner = c.planner;
        if let Err(e) = planner.plan_past(flown, None, KEEP_BEHIND_S) {
            panic!("{e}");
        }
        planner.cycles_done()
    })
}

fn median(mut f: impl FnMut() -> f64) -> f64 {
    let mut t: Vec<f64> = (0..5).map(|_| f()).collect();
    t.sort_by(f64::total_cmp);
    t[2]
}

fn timed<T>(f: impl FnOnce() -> T) -> (f64, T) {
    let t = Instant::now();
    let out = f();
    (t.elapsed().as_secs_f64(), out)
}

fn main() {
    let mut sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    if sizes.is_empty() {
        sizes = vec![1, 100];
    }
    println!("| vehicles | stations | plan, no keep-outs | adapt S_n (10 keep-outs) | stations adapted | live re-plan check (validate) |");
    println!("|---|---|---|---|---|---|");
    for n in sizes {
        let bare = common::fleet(n, "waypoints = 200", "separation_policy = \"warn\"");
        let m = with_masts(bare.clone());
        let t_plan = median(|| timed(|| plan_mission(&bare).map(|p| p.len())).0);
        let reach = match adapt(&m) {
            Ok(r) => r,
            Err(e) => panic!("{n} vehicles: {e}"),
        };
        let adapted = reach.iter().filter(|r| **r < 1.0).count();
        let t_adapt = median(|| timed(|| adapt(&m).map(|r| r.len())).0);
        let t_check = median(|| {
            let (t, v) = timed(|| validate_mission(m.clone()));
            if let Err(e) = v {
                panic!("{n} vehicles: {e}");
            }
            t
        });
        println!(
            "| {n} | {} | {:.1} ms | {:.1} ms | {adapted} | {:.1} ms |",
            m.steps,
            1e3 * t_plan,
            1e3 * t_adapt,
            1e3 * t_check
        );
    }
    println!();
    println!("| endless tower, live keep-out after | cycles planned | re-plan |");
    println!("|---|---|---|");
    for flown in [0.0, 900.0, 3600.0] {
        let (_, cycles) = endless_replan(flown);
        let t = median(|| endless_replan(flown).0);
        println!("| {:.0} min | {cycles} | {:.0} ms |", flown / 60.0, 1e3 * t);
    }
}
