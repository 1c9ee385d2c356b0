//! The per-cycle candidate search (`plan::cycles`): its time per cycle on the shipped tower
//! (three vehicles, 34 cycles: two hours), on fleets of 10 and 100 vehicles at the density of
//! `benches/fleet.rs` (a helix whose height grows with the fleet, 10 stations ~5 m apart per
//! vehicle: they meet head-on at every bounce) and on rings of 100 and 250 vehicles (one way
//! round: no meetings), with the candidates it tried and the margins it kept.
//!
//! Run: `cargo bench -p hyperpatrol --bench cycles` (release; add names to run only those:
//! `tower`, `10`, `100`, `ring`). One timed run each: cycles take milliseconds to seconds.

use std::time::Instant;

mod common;

use hyperpatrol::mission::{Cycles, Mission};
use hyperpatrol::plan::cycles::CyclePlanner;

/// The shipped tower mission with `cycles`.
fn tower(cycles: usize) -> Mission {
    let src = include_str!("../config/tower.toml").replace(
        "# waypoints: default = one bounce cycle",
        &format!("cycles = {cycles}\n# waypoints: default"),
    );
    Mission::from_toml_str(&src).unwrap_or_else(|e| panic!("tower: {e}"))
}

/// The fleet of `benches/fleet.rs`, with `cycles` cycles and 1 m of separation (at this
/// density its one-cycle plan keeps 1.95 m: 2 m fails in cycle 0 already).
fn fleet(n: usize, cycles: usize) -> Mission {
    common::fleet(
        n,
        &format!("cycles = {cycles}"),
        "min_separation = 1.0\nmax_radius = 25.0",
    )
}

/// `n` vehicles on a closed circle of `10·n` stations ~5 m apart, one per 10 stations: they
/// all go round the same way, so they never meet head-on and candidate 0 passes; the row
/// measures what the checks cost per cycle at that fleet size.
fn ring(n: usize, cycles: usize) -> Mission {
    let steps = 10 * n.max(2);
    let radius = steps as f64 * 5.0 / (2.0 * std::f64::consts::PI);
    let src = format!(
        r#"
name = "ring-{n}"
[contour]
kind = "circle"
radius = {radius}
z = 10.0
steps = {steps}
[map]
scale = 1.5
transient = 49000
cycles = {cycles}
[safety]
min_separation = 2.0
max_radius = {fence}
max_alt = 40.0
[[vehicle]]
id = 1
home = [0, 0, 0]
"#,
        fence = radius + 20.0
    );
    let mut m = Mission::from_toml_str(&src).unwrap_or_else(|e| panic!("ring: {e}"));
    let v0 = m.vehicles[0].clone();
    m.vehicles = (0..n)
        .map(|i| {
            let mut v = v0.clone();
            v.id = hyperpatrol::mission::VehicleId((i % 255 + 1) as u8);
            v.initial = [0.1 + 1e-4 * i as f64, 0.1 + 1e-4 * i as f64];
            v.phase = 10 * i;
            v
        })
        .collect();
    m
}

/// Plans every cycle of `m`, printing one table row.
fn run(name: &str, m: &Mission) {
    let Cycles::Count(n) = m.map.cycles else {
        panic!("{name}: not a count of cycles")
    };
    let mut planner = CyclePlanner::new(m).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut times = Vec::new();
    let (mut tried, mut closest, mut slip) = (0, f64::INFINITY, f64::INFINITY);
    let mut outcome = format!("{n} of {n} cycles");
    for k in 0..n {
        let t = Instant::now();
        match planner.next_cycle() {
            Ok(r) => {
                times.push(t.elapsed().as_secs_f64());
                tried += r.tried;
                closest = closest.min(r.one_clock.map_or(f64::INFINITY, |a| a.distance));
                slip = slip.min(r.slip.map_or(f64::INFINITY, |a| a.distance));
            }
            Err(e) => {
                times.push(t.elapsed().as_secs_f64());
                outcome = format!("stopped at cycle {k}: {e}");
                break;
            }
        }
    }
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    let max = times.iter().copied().fold(0.0, f64::max);
    println!(
        "| {name} | {} | {:.1} ms | {:.1} ms | {:.1} | {closest:.2} m | {slip:.2} m | {outcome} |",
        m.vehicles.len(),
        mean * 1e3,
        max * 1e3,
        tried as f64 / times.len() as f64,
    );
}

fn main() {
    let wanted: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |n: &str| wanted.is_empty() || wanted.iter().any(|w| w == n);
    println!(
        "| mission | vehicles | mean per cycle | slowest cycle | candidates per cycle | closest, one clock | closest, slipped ±2 s | outcome |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    if want("tower") {
        run("tower, 34 cycles", &tower(34));
    }
    if want("10") {
        run("fleet-10, 10 cycles", &fleet(10, 10));
    }
    if want("100") {
        run("fleet-100, 3 cycles", &fleet(100, 3));
    }
    if want("ring") {
        run("ring-100, 3 cycles", &ring(100, 3));
        run("ring-250, 2 cycles", &ring(250, 2));
    }
}
