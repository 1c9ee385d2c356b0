//! The fleet missions of the fleet-scale benches (`fleet`, `cycles`).

use hyperpatrol::mission::{Mission, VehicleId};

/// `n` vehicles on a helix of `10·n` stations (~5 m apart, 8 m between turns), spread evenly
/// along it going up (the default phases), map states 1e-4 apart; `map` and `safety` are extra
/// lines of those tables.
pub fn fleet(n: usize, map: &str, safety: &str) -> Mission {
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
{map}
[safety]
max_alt = 100000.0
{safety}
[[vehicle]]
id = 1
home = [0, -20, 0]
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
