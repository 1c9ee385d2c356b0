//! `[[keepout]]` tables: each kind's fields checked and turned into a [`Keepout`].

use nalgebra::{Vector2, Vector3};

use super::issues::{Bound, Issues};
use super::raw::{KeepoutKind, RawKeepout};
use super::VehicleSpec;
use crate::keepout::{Keepout, Shape, DEFAULT_MARGIN, WHOLE_HEIGHT};

/// Largest keep-out size and margin accepted (m): beyond it the number is a typo.
const MAX_SIZE: f64 = 10_000.0;

pub(super) fn build_keepouts(
    raw: &[RawKeepout],
    vehicles: &[VehicleSpec],
    is: &mut Issues,
) -> Vec<Keepout> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, k) in raw.iter().enumerate() {
        let path = format!("keepout[{i}]");
        let before = is.len();
        let margin = k.margin.map_or(DEFAULT_MARGIN, |m| {
            is.range(
                &format!("{path}.margin"),
                m,
                Bound::Closed(0.0),
                Bound::Closed(MAX_SIZE),
                "m",
            )
        });
        let shape = build_shape(k, &path, is);
        let (Some(shape), true) = (shape, is.len() == before) else {
            continue;
        };
        let name = k.name.clone().unwrap_or_else(|| path.clone());
        let zone = Keepout {
            name,
            shape,
            margin,
        };
        for (j, v) in vehicles.iter().enumerate() {
            if let Some(home) = v.home {
                let c = zone.clearance(&home);
                if c < 0.0 {
                    is.push(
                        path.clone(),
                        format!(
                            "swallows vehicle {}'s home (vehicle[{j}].home is {:.2} m inside the keep-out and its {margin} m margin): it could not take off",
                            v.id, -c
                        ),
                    );
                }
            }
        }
        out.push(zone);
    }
    out
}

fn build_shape(k: &RawKeepout, path: &str, is: &mut Issues) -> Option<Shape> {
    let f = |name: &str| format!("{path}.{name}");
    let kind = match k.kind {
        KeepoutKind::Cylinder => "with kind = \"cylinder\"",
        KeepoutKind::Box => "with kind = \"box\"",
        KeepoutKind::Sphere => "with kind = \"sphere\"",
    };
    let required = |is: &mut Issues, name: &str, v: &Option<Vec<f64>>| -> Option<Vec<f64>> {
        if v.is_none() {
            is.push(f(name), format!("is required {kind}"));
        }
        v.clone()
    };
    let radius = |is: &mut Issues| match k.radius {
        None => {
            is.push(f("radius"), format!("is required {kind}"));
            None
        }
        Some(r) => {
            let before = is.len();
            is.positive(&f("radius"), r, MAX_SIZE, "m");
            (is.len() == before).then_some(r)
        }
    };
    match k.kind {
        KeepoutKind::Cylinder => {
            for (name, v) in [("min", &k.min), ("max", &k.max)] {
                is.unused(&f(name), v, kind);
            }
            is.unused(&f("yaw_deg"), &k.yaw_deg, kind);
            let centre =
                required(is, "centre", &k.centre).and_then(|c| is.vector::<2>(&f("centre"), &c));
            let r = radius(is);
            let z = match &k.z {
                Some(z) => range(is, &f("z"), z)?,
                None => WHOLE_HEIGHT,
            };
            Some(Shape::Cylinder {
                centre: Vector2::from(centre?),
                radius: r?,
                z_lo: z[0],
                z_hi: z[1],
            })
        }
        KeepoutKind::Sphere => {
            for (name, v) in [("min", &k.min), ("max", &k.max), ("z", &k.z)] {
                is.unused(&f(name), v, kind);
            }
            is.unused(&f("yaw_deg"), &k.yaw_deg, kind);
            let centre =
                required(is, "centre", &k.centre).and_then(|c| is.vector::<3>(&f("centre"), &c));
            let r = radius(is);
            Some(Shape::Sphere {
                centre: Vector3::from(centre?),
                radius: r?,
            })
        }
        KeepoutKind::Box => {
            for (name, v) in [("centre", &k.centre), ("z", &k.z)] {
                is.unused(&f(name), v, kind);
            }
            is.unused(&f("radius"), &k.radius, kind);
            let lo = required(is, "min", &k.min).and_then(|c| is.vector::<3>(&f("min"), &c));
            let hi = required(is, "max", &k.max).and_then(|c| is.vector::<3>(&f("max"), &c));
            let yaw = k.yaw_deg.map_or(0.0, |y| {
                is.range(
                    &f("yaw_deg"),
                    y,
                    Bound::Closed(-360.0),
                    Bound::Closed(360.0),
                    "°",
                )
            });
            let (lo, hi) = (Vector3::from(lo?), Vector3::from(hi?));
            let before = is.len();
            for (axis, (a, b)) in ["x", "y", "z"].iter().zip(lo.iter().zip(hi.iter())) {
                if a >= b {
                    is.push(
                        f("max"),
                        format!(
                            "{axis} must be > min's {axis} ({a} m), got {b} m: the box is empty"
                        ),
                    );
                } else if b - a > 2.0 * MAX_SIZE {
                    is.push(
                        f("max"),
                        format!(
                            "{axis} extent {} m is more than {} m",
                            b - a,
                            2.0 * MAX_SIZE
                        ),
                    );
                }
            }
            (is.len() == before).then(|| Shape::Box {
                centre: (lo + hi) / 2.0,
                half: (hi - lo) / 2.0,
                yaw: yaw.to_radians(),
            })
        }
    }
}

/// A `[lo, hi]` height range with lo < hi.
fn range(is: &mut Issues, path: &str, z: &[f64]) -> Option<[f64; 2]> {
    let [lo, hi] = is.vector::<2>(path, z)?;
    if lo >= hi {
        is.push(
            path,
            format!("must be [lo, hi] with lo < hi, got [{lo}, {hi}]: the range is empty"),
        );
        return None;
    }
    Some([lo, hi])
}
