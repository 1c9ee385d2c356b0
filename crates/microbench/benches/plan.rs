//! Planning benchmarks (SPEC §7: 1000 vehicles × (49,000 transient + 10,000 waypoints) in well
//! under 2 s). Run: `cargo bench -p hyperpatrol-microbench --bench plan`; one run under `/usr/bin/time -v`:
//! `HYPERPATROL_PLAN_ONCE=2 target/release/deps/plan-*` (2 threads).

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion};
use hyperpatrol::mission::{Mission, VehicleId};
use hyperpatrol::plan::{
    default_threads, plan_fleet, plan_mission, plan_vehicle, separation, PlanInputs,
};

/// A tower mission with `n` vehicles and `waypoints` waypoints each (smooth timing).
fn fleet(n: usize, waypoints: usize) -> Mission {
    let src = format!(
        r#"
name = "bench"
[contour]
kind = "helix"
r0 = 15.0
pitch = 8.333
turns = 3.0
z0 = 5.0
steps = 60
[map]
scale = 1.5
transient = 49000
waypoints = {waypoints}
[safety]
separation_policy = "warn"
[[vehicle]]
id = 1
home = [0, -40, 0]
"#
    );
    let mut m = match Mission::from_toml_str(&src) {
        Ok(m) => m,
        Err(e) => panic!("bench mission: {e}"),
    };
    let cycle = m.cycle_len();
    let v0 = m.vehicles[0].clone();
    m.vehicles = (0..n)
        .map(|i| {
            let mut v = v0.clone();
            // Ids repeat across links in a fleet this large; the planner does not care.
            v.id = VehicleId((i % 255 + 1) as u8);
            v.initial = [
                0.1 + 0.01 * i as f64 / n as f64,
                0.1 + 0.01 * i as f64 / n as f64,
            ];
            v.phase = i * cycle / n;
            v
        })
        .collect();
    m
}

/// This process's counters so far from `/proc/self/stat` (Linux): (user s, system s, minor
/// page faults); CPU times are in USER_HZ = 100 ticks per second. `None` elsewhere.
fn proc_counters() -> Option<(f64, f64, u64)> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name, from field 3 (state): minflt is field 10,
    // utime and stime are fields 14 and 15.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let minflt: u64 = fields.get(7)?.parse().ok()?;
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime / 100.0, stime / 100.0, minflt))
}

/// Peak resident set size of this process so far, MiB (`VmHWM`).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn load_average() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    load.split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// One timed planning of the whole fleet on `threads` threads, with its CPU time and page
/// faults: on a shared machine the wall time of the criterion samples includes waiting for a
/// core, the CPU time does not.
fn report_one_run(m: &Mission, threads: usize) {
    let load = load_average();
    let Ok(stations) = m.stations() else {
        println!("bench mission: no stations");
        return;
    };
    let (Some(before), t0) = (proc_counters(), Instant::now()) else {
        return;
    };
    let planned = black_box(plan_fleet(black_box(m), &stations, threads))
        .iter()
        .all(Result::is_ok);
    let wall = t0.elapsed().as_secs_f64();
    let Some(after) = proc_counters() else { return };
    println!(
        "plan_fleet {} vehicles on {threads} thread(s), one run: wall {wall:.3} s, CPU user \
         {:.2} s + system {:.2} s, {} minor page faults, peak RSS so far {:.0} MiB (load \
         average {load}){}",
        m.vehicles.len(),
        after.0 - before.0,
        after.1 - before.1,
        after.2 - before.2,
        peak_rss_mib().unwrap_or(f64::NAN),
        if planned { "" } else { ", FAILED" },
    );
}

fn bench_plan(c: &mut Criterion) {
    let big = fleet(1000, 10_000);
    report_one_run(&big, 1);
    report_one_run(&big, default_threads(&big));

    let mut g = c.benchmark_group("plan");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));

    g.bench_function("plan_mission 1000 vehicles x (49000 + 10000)", |b| {
        b.iter(|| black_box(plan_mission(black_box(&big)).map(|p| p.len())))
    });
    let big_stations = big.stations().expect("stations");
    g.bench_function(
        "plan_fleet 1 thread, 1000 vehicles x (49000 + 10000)",
        |b| b.iter(|| black_box(plan_fleet(black_box(&big), &big_stations, 1).len())),
    );

    let one = fleet(1, 10_000);
    let stations = one.stations().expect("stations");
    g.bench_function("plan_vehicle 1 vehicle x (49000 + 10000)", |b| {
        b.iter(|| {
            let inp = PlanInputs::for_vehicle(&one, &stations, 0);
            black_box(plan_vehicle(black_box(&inp)).map(|p| p.waypoint_count()))
        })
    });

    // The two halves of plan_vehicle, to see where the time goes.
    let inp = PlanInputs::for_vehicle(&one, &stations, 0);
    g.bench_function("chaos::orbit 49000 + 10000 (NDMH)", |b| {
        b.iter(|| {
            black_box(
                hyperpatrol::chaos::orbit(&inp.map, inp.initial, 49_000, 10_000, 1e3)
                    .map(|o| o.len()),
            )
        })
    });
    let plan1 = plan_vehicle(&inp).expect("plan");
    let wps: Vec<_> = plan1.waypoints().map(|w| w.pos).collect();
    g.bench_function("timing::Trajectory::smooth 10000 waypoints", |b| {
        b.iter(|| {
            black_box(
                hyperpatrol::timing::Trajectory::smooth(&wps, &one.timing.limits)
                    .map(|t| t.duration()),
            )
        })
    });

    let fleet100 = fleet(100, 200);
    let plans = plan_mission(&fleet100).expect("plans");
    let dur = plans.iter().map(|p| p.duration()).fold(0.0, f64::max);
    g.bench_function(
        format!("separation 100 vehicles, {dur:.0} s at dt = 0.1 s"),
        |b| b.iter(|| black_box(separation(black_box(&plans), 0.1))),
    );
    g.finish();

    let p = &plans[0];
    let d = p.duration();
    let mut k = 0u64;
    c.bench_function("Plan::sample", |b| {
        b.iter(|| {
            k = k.wrapping_add(7919);
            black_box(p.sample(black_box((k % 10_000) as f64 * d / 10_000.0)))
        })
    });
}

criterion_group!(benches, bench_plan);

/// `HYPERPATROL_PLAN_ONCE=<threads>` plans the 1000-vehicle fleet once on that many threads and
/// exits (for `/usr/bin/time -v`: the whole process is then that one run); otherwise criterion.
fn main() {
    if let Some(threads) = std::env::var("HYPERPATROL_PLAN_ONCE")
        .ok()
        .and_then(|t| t.parse::<usize>().ok())
    {
        report_one_run(&fleet(1000, 10_000), threads);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
