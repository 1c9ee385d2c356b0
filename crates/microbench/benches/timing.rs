//! Trajectory build and sampling cost. The planning budget (SPEC §7) is 1000 vehicles × 10,000
//! waypoints: multiply the 10k-waypoint build times here by 1000.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use hyperpatrol::contour::Contour;
use hyperpatrol::timing::{Limits, Trajectory};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WAYPOINTS: usize = 10_000;

const LIMITS: Limits = Limits {
    cruise_speed: 5.0,
    max_speed: 8.0,
    max_accel: 4.0,
};

/// A 3-D random walk with steps of 0.5–20 m in random directions.
fn random_walk(seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p = Vector3::zeros();
    (0..WAYPOINTS)
        .map(|_| {
            let len = rng.gen_range(0.5..20.0);
            let dir = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            p += dir.normalize() * len;
            p
        })
        .collect()
}

/// Patrol-like waypoints: the NDMH map (SPEC §2.1 defaults, 49,000 transient) embedded on a
/// 60-station tower helix with scale 2 m, the station index bouncing along the helix.
fn patrol(init: [f64; 2]) -> Vec<Vector3<f64>> {
    let helix = Contour::Helix {
        r0: 15.0,
        growth: 0.0,
        pitch: 3.0,
        turns: 3.0,
        z0: 5.0,
    };
    let stations = helix.stations(60).expect("valid helix");
    let (c, u, k, r, d) = (0.56, 0.8, 1.0, 0.05, -0.8);
    let step = |n: f64, [x, q]: [f64; 2]| {
        [
            u * x * (q * q - 1.0 + c * (r * n + r).sin()) + d * (std::f64::consts::PI * x).sin(),
            q + k * x,
        ]
    };
    let mut s = init;
    for n in 1..49_000 {
        s = step(n as f64, s);
    }
    let period = 2 * (stations.len() - 1);
    (0..WAYPOINTS)
        .map(|j| {
            s = step((49_000 + j) as f64, s);
            let b = j % period;
            let st = &stations[if b < stations.len() { b } else { period - b }];
            st.position + 2.0 * (s[1] * st.e1 + s[0] * st.e2)
        })
        .collect()
}

fn describe(name: &str, waypoints: &[Vector3<f64>]) {
    let t = Trajectory::smooth(waypoints, &LIMITS).expect("feasible");
    let path: f64 = waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    eprintln!(
        "{name}: {} stretch iterations, {:.0} s for {:.0} m (mean {:.2} m/s)",
        t.stretch_iterations(),
        t.duration(),
        path,
        path / t.duration()
    );
}

fn bench(c: &mut Criterion) {
    let walk = random_walk(1);
    let tour = patrol([0.1, 0.1]);
    for seed in 1..6 {
        describe(&format!("random walk seed {seed}"), &random_walk(seed));
    }
    for i in 0..5 {
        let x = 0.1 + 0.01 * i as f64;
        describe(&format!("patrol vehicle {i}"), &patrol([x, x]));
    }

    c.bench_function("smooth_10k_random_walk", |b| {
        b.iter(|| Trajectory::smooth(black_box(&walk), &LIMITS))
    });
    c.bench_function("smooth_10k_patrol", |b| {
        b.iter(|| Trajectory::smooth(black_box(&tour), &LIMITS))
    });
    c.bench_function("paper_10k", |b| {
        b.iter(|| Trajectory::paper(black_box(&tour), 10.0))
    });

    let traj = Trajectory::smooth(&tour, &LIMITS).expect("feasible");
    let duration = traj.duration();
    let mut t = 0.0;
    c.bench_function("sample_binary_search", |b| {
        b.iter(|| {
            t = (t + 0.02) % duration;
            traj.sample(black_box(t))
        })
    });
    let mut hint = 0;
    let mut t = 0.0;
    c.bench_function("sample_hinted_50hz", |b| {
        b.iter(|| {
            t = (t + 0.02) % duration;
            traj.sample_hinted(black_box(t), &mut hint)
        })
    });
    c.bench_function("helix_stations_60", |b| {
        let helix = Contour::Helix {
            r0: 10.0,
            growth: 0.5,
            pitch: 3.0,
            turns: 3.0,
            z0: 0.0,
        };
        b.iter(|| black_box(&helix).stations(60))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
