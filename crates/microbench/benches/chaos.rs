//! Benchmarks of the planner's hot path: iterating the NDMH map.
//!
//! The planning target (SPEC §7) is 1000 vehicles × (49,000 transient + 10,000 waypoints) in
//! well under 2 s, i.e. 59,000 steps per vehicle in well under 2 ms.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use hyperpatrol::chaos::{
    advance, advance_batch, iterate_into, lyapunov_spectrum, MapKind, State, DEFAULT_BOUND,
};

fn ndmh_steps(c: &mut Criterion) {
    let map = MapKind::default();
    c.bench_function("ndmh advance 59000 steps", |b| {
        b.iter(|| advance(&map, black_box([0.1, 0.1]), 1, 59_000, DEFAULT_BOUND))
    });
    let mut buf: Vec<State> = vec![[0.0; 2]; 10_000];
    c.bench_function("ndmh 49000 transient + 10000 stored", |b| {
        b.iter(|| iterate_into(&map, black_box([0.1, 0.1]), 49_001, &mut buf, DEFAULT_BOUND))
    });
    let mut group = c.benchmark_group("fleet");
    group.sample_size(10);
    group.bench_function("ndmh 1000 orbits x 59000 steps (batch)", |b| {
        b.iter(|| {
            let mut st: Vec<State> = (0..1000).map(|i| [0.1 + 1e-4 * i as f64, 0.1]).collect();
            advance_batch(&map, &mut st, 1, 59_000, DEFAULT_BOUND).map(|()| st)
        })
    });
    group.finish();
    let mut group = c.benchmark_group("lyapunov");
    group.sample_size(10);
    group.bench_function("ndmh spectrum 10^6 iterations", |b| {
        b.iter(|| {
            lyapunov_spectrum(
                &map,
                black_box([0.1, 0.1]),
                10_000,
                1_000_000,
                DEFAULT_BOUND,
            )
        })
    });
    group.finish();
}

criterion_group!(benches, ndmh_steps);
criterion_main!(benches);
