//! Fleet separation before flight: the times of `check`'s separation work (closest approach on
//! one clock, slip margin at ±2 s) and of `plan --deconflict` for fleets of 10, 100 and 1000
//! vehicles at the same density (a helix whose height grows with the fleet: 10 stations ~5 m
//! apart per vehicle, 200 waypoints each), so that near-linear shows as ~10× per row.
//!
//! Run: `cargo bench -p hyperpatrol --bench fleet` (release; add sizes to run only those, e.g.
//! `cargo bench -p hyperpatrol --bench fleet -- 10 100`). One timed run per size: these are
//! seconds, not microseconds, and criterion's repetitions would take minutes for 1000.

use std::time::Instant;

mod common;

use hyperpatrol::mission::Mission;
use hyperpatrol::plan::{plan_mission, separation, slip_margin};
use hyperpatrol::preflight::deconflict::{deconflict, DeconflictOptions};
use hyperpatrol::preflight::separation_dt;

/// Deconfliction budget of the bench.
const ITERATIONS: usize = 100;

/// The bench's fleet: 200 waypoints each, the separation only measured.
fn fleet(n: usize) -> Mission {
    common::fleet(n, "waypoints = 200", "separation_policy = \"warn\"")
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
