//! The simulator's autopilot (ArduPilot or PX4 flavour) fed arbitrary messages, physics steps
//! and telemetry polls: never panics, and the simulated body stays finite.

use crate::common::message;
use arbitrary::{Result, Unstructured};
use hyperpatrol_sim::autopilot::Flavor;
use hyperpatrol_sim::model::QuadModel;
use hyperpatrol_sim::protocol::{LinkId, SimVehicle, VehicleConfig};

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    let flavor = if u.arbitrary()? {
        Flavor::Px4
    } else {
        Flavor::ArduPilot
    };
    let Some(model) = QuadModel::by_name("default") else {
        return Ok(());
    };
    let mut v = SimVehicle::new(VehicleConfig::new(1, flavor, model));
    let mut now_us = 0u64;
    let mut out = Vec::new();
    let mut steps = 0u32;
    while !u.is_empty() && steps < 20_000 {
        match u.int_in_range(0..=3u8)? {
            0 | 1 => {
                let link = LinkId(u.int_in_range(0..=2u16)?);
                let sender = (u.arbitrary()?, u.arbitrary()?);
                if let Some(msg) = message(u)? {
                    v.handle(now_us, link, sender, &msg, &mut out);
                }
            }
            2 => {
                // Up to 2 s of physics at the simulator's 400 Hz step.
                let n = u.int_in_range(1..=800u32)?;
                for _ in 0..n {
                    now_us += 2500;
                    v.step(now_us, 0.0025);
                }
                steps += n;
                let t = v.truth();
                assert!(
                    t.pos.iter().chain(t.vel.iter()).all(|c| c.is_finite()),
                    "body state not finite: {t:?}"
                );
            }
            _ => v.poll(now_us, &mut out),
        }
        out.clear();
    }
    Ok(())
}

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let _ = run(&mut Unstructured::new(data));
}
