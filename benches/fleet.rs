//! Fleet separation before flight: the times of `check`'s separation work (closest approach on
//! one clock, slip margin at ±2 s) and of `plan --deconflict` for fleets of 10, 100 and 1000
//! vehicles at the same density (a helix whose height grows with the fleet: 10 stations ~5 m
//! apart per vehicle, 200 waypoints each), so that near-linear shows as ~10× per row.
//!
//! Run: `cargo bench -p hyperpatrol --bench fleet` (release; add sizes to run only those, e.g.
//! `cargo bench -p hyperpatrol --bench fleet -- 10 100`). One timed run per size: these are
//! seconds, not microseconds, and criterion's repetitions would take minutes for 1000.

use std::time::Instant;

use hyperpatrol::mission::{Mission, VehicleId};
use hyperpatrol::plan::{plan_mission, separation, slip_margin};
use hyperpatrol::preflight::deconflict::{deconflict, DeconflictOptions};
use hyperpatrol::preflight::separation_dt;

/// Deconfliction budget of the bench.
const ITERATIONS: usize = 100;

/// `n` vehicles on a helix of `10·n` stations (~5 m apart, 8 m between turns), 200 waypoints
/// each, spread evenly along it going up (the default phases), map states 1e-4 apart.
fn fleet(n: usize) -> Mission {
    let steps = 10 * n.max(2);
    let turns = steps as f64 * 5.0 / (2.0 * std::f64::consts::PI * 15.0);
    let src = format!(
        r#"
name = "fleet-{n}"
[contour]
kind = "helix"
r0 = 15.0
pitch = 8.0
turns = {turns}
z0 = 5.0
steps = {steps}
[map]
scale = 1.5
transient = 49000
waypoints = 200
[safety]
separation_policy = "warn"
max_alt = 100000.0
[[vehicle]]
id = 1
home = [0, -40, 0]
"#
    );
    let mut m = match Mission::from_toml_str(&src) {
        Ok(m) => m,
        Err(e) => panic!("bench mission: {e}"),
    };
    let span = m.cycle_len() / 2;
    let v0 = m.vehicles[0].clone();
    m.vehicles = (0..n)
        .map(|i| {
            let mut v = v0.clone();
            // Ids repeat past 255 (a mission file could not hold this fleet); the planner and
            // the separation work do not look at them.
            v.id = VehicleId((i % 255 + 1) as u8);
            v.initial = [0.1 + 1e-4 * i as f64, 0.1 + 1e-4 * i as f64];
            v.phase = (i * span + n / 2) / n;
            v
        })
        .collect();
    m
}

fn main() {
    let mut sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    if sizes.is_empty() {
        sizes = vec![10, 100, 1000];
    }
    println!(
        "| vehicles | plan | closest approach (one clock) | slip margin ±2 s | deconflict, {ITERATIONS} iterations | margins |"
    );
    println!("|---|---|---|---|---|---|");
    for n in sizes {
        let m = fleet(n);
        let dt = separation_dt(&m);
        let t = Instant::now();
        let plans = match plan_mission(&m) {
            Ok(p) => p,
            Err(e) => panic!("{n} vehicles: {e}"),
        };
        let t_plan = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let sep = separation(&plans, dt).map_or(f64::NAN, |r| r.min_distance);
        let t_sep = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let slip =
            slip_margin(&plans, dt, m.safety.timing_slip).map_or(f64::NAN, |r| r.min_distance);
        let t_slip = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let opts = DeconflictOptions {
            iterations: ITERATIONS,
            seed: 1,
        };
        let d = match deconflict(&m, &opts) {
            Ok(d) => d,
            Err(e) => panic!("{n} vehicles: {e}"),
        };
        let t_dec = t.elapsed().as_secs_f64();
        println!(
            "| {n} | {t_plan:.3} s | {t_sep:.3} s | {t_slip:.3} s | {t_dec:.2} s | one clock {sep:.2} m, slip {slip:.2} m -> {:.2} m ({} kept) |",
            d.after.min_distance, d.accepted
        );
    }
}
