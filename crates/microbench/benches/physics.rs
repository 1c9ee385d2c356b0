//! Physics + control throughput for one vehicle at the default 400 Hz rate.
//!
//! `cargo bench -p hyperpatrol-microbench --bench physics`. One iteration = one 1/400 s step of
//! controller update + rigid-body step, so real-time multiple = steps/s / 400.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use hyperpatrol_sim::control::{Controller, Setpoint};
use hyperpatrol_sim::model::QuadModel;
use hyperpatrol_sim::physics::{Environment, Quad};
use nalgebra::Vector3;

const DT: f64 = 1.0 / 400.0;

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("physics");
    group.throughput(Throughput::Elements(1));
    for (label, env) in [
        ("calm", Environment::default()),
        (
            "gusts",
            Environment {
                wind: Vector3::new(4.0, 1.0, 0.0),
                gust_std: 1.5,
                gps_noise_std: 0.5,
                vel_bias_std: 0.0,
            },
        ),
    ] {
        for model in QuadModel::names() {
            let m = QuadModel::by_name(model).expect("listed model");
            let mut ctrl = Controller::new(&m);
            let mut quad = Quad::new(m, env.clone(), 1);
            // Fly a slow circle so every branch of the cascade is live (not resting landed).
            let mut t = 0.0f64;
            let sp_at = |t: f64| {
                let th = 0.5 * t;
                Setpoint {
                    pos: Some(Vector3::new(10.0 * th.cos(), 10.0 * th.sin(), -10.0)),
                    vel: Some(Vector3::new(-5.0 * th.sin(), 5.0 * th.cos(), 0.0)),
                    acc: Some(Vector3::new(-2.5 * th.cos(), -2.5 * th.sin(), 0.0)),
                    yaw: Some(th),
                    yaw_rate: Some(0.5),
                }
            };
            for _ in 0..4000 {
                let cmd = ctrl.update(&sp_at(t), &quad.state, DT);
                quad.step(cmd, DT);
                t += DT;
            }
            group.bench_function(format!("step_{model}_{label}"), |b| {
                b.iter(|| {
                    let sp = sp_at(t);
                    let cmd = ctrl.update(black_box(&sp), &quad.state, DT);
                    quad.step(black_box(cmd), DT);
                    t += DT;
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
