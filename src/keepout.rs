//! Keep-out volumes in the mission frame (ENU metres): the crane beside the tower, a mast on
//! the roof, a no-fly cone over the entrance. Pure geometry: a signed distance per shape, so
//! the planner (per-station scale), `check`, the daemon's setpoint filter and the simulator's
//! ground-truth count all measure the same thing.

use nalgebra::{Vector2, Vector3};

/// The default `margin` of a keep-out (m): room for tracking error and gusts.
pub const DEFAULT_MARGIN: f64 = 2.0;

/// Height range (m, `[z_lo, z_hi]`) of a vertical keep-out given without one (a mission
/// cylinder without `z`, a MAVLink fence item without heights): from below the ground to far
/// above any structure.
pub const WHOLE_HEIGHT: [f64; 2] = [-100.0, 10_000.0];

/// A keep-out's volume.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A vertical cylinder from `z_lo` to `z_hi`.
    Cylinder {
        centre: Vector2<f64>,
        radius: f64,
        z_lo: f64,
        z_hi: f64,
    },
    /// A box: `half` extents around `centre`, turned by `yaw` (rad, counter-clockwise from x).
    Box {
        centre: Vector3<f64>,
        half: Vector3<f64>,
        yaw: f64,
    },
    /// A ball.
    Sphere { centre: Vector3<f64>, radius: f64 },
    /// A vertical prism over a simple polygon (a MAVLink exclusion polygon), `z_lo`..`z_hi`.
    Prism {
        vertices: Vec<Vector2<f64>>,
        z_lo: f64,
        z_hi: f64,
    },
}

/// One keep-out: its volume and the distance to keep from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Keepout {
    /// Name for messages (`keepout[i]` when the mission gives none).
    pub name: String,
    pub shape: Shape,
    /// Distance to keep from the volume (m, ≥ 0).
    pub margin: f64,
}

/// Signed distance of a vertical range: negative inside `lo..hi`.
fn slab(z: f64, lo: f64, hi: f64) -> f64 {
    (lo - z).max(z - hi)
}

/// Signed distance of the extrusion of a 2-D signed distance `d2` over `lo..hi`.
fn extrude(d2: f64, z: f64, lo: f64, hi: f64) -> f64 {
    let dz = slab(z, lo, hi);
    let outside = d2.max(0.0).hypot(dz.max(0.0));
    outside + d2.max(dz).min(0.0)
}

/// Signed distance of a point to a simple polygon (negative inside, even-odd rule).
fn polygon(v: &[Vector2<f64>], p: Vector2<f64>) -> f64 {
    let mut best = f64::INFINITY;
    let mut inside = false;
    for (i, a) in v.iter().enumerate() {
        let b = v[(i + 1) % v.len()];
        let e = b - a;
        let t = ((p - a).dot(&e) / e.norm_squared().max(1e-18)).clamp(0.0, 1.0);
        best = best.min((p - (a + e * t)).norm());
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    if inside {
        -best
    } else {
        best
    }
}

impl Shape {
    /// Signed distance from `p` to the volume's surface (m): negative inside.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Shape::Cylinder {
                centre,
                radius,
                z_lo,
                z_hi,
            } => extrude((p.xy() - centre).norm() - radius, p.z, *z_lo, *z_hi),
            Shape::Box { centre, half, yaw } => {
                let d = p - centre;
                let (s, c) = yaw.sin_cos();
                let local = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
                let q = local.abs() - half;
                let outside = q.map(|x| x.max(0.0)).norm();
                outside + q.max().min(0.0)
            }
            Shape::Sphere { centre, radius } => (p - centre).norm() - radius,
            Shape::Prism {
                vertices,
                z_lo,
                z_hi,
            } => extrude(polygon(vertices, p.xy()), p.z, *z_lo, *z_hi),
        }
    }

    /// What the shape is, in a few words, for messages.
    pub fn describe(&self) -> String {
        match self {
            Shape::Cylinder {
                centre,
                radius,
                z_lo,
                z_hi,
            } => format!(
                "cylinder r = {radius} m at ({:.1}, {:.1}), z {z_lo}..{z_hi} m",
                centre.x, centre.y
            ),
            Shape::Box { centre, half, yaw } => format!(
                "box {:.1}×{:.1}×{:.1} m at ({:.1}, {:.1}, {:.1}), yaw {:.1}°",
                2.0 * half.x,
                2.0 * half.y,
                2.0 * half.z,
                centre.x,
                centre.y,
                centre.z,
                yaw.to_degrees()
            ),
            Shape::Sphere { centre, radius } => format!(
                "sphere r = {radius} m at ({:.1}, {:.1}, {:.1})",
                centre.x, centre.y, centre.z
            ),
            Shape::Prism {
                vertices,
                z_lo,
                z_hi,
            } => format!("polygon of {} vertices, z {z_lo}..{z_hi} m", vertices.len()),
        }
    }
}

impl Keepout {
    /// Distance from `p` to the volume minus the margin: negative means too close.
    pub fn clearance(&self, p: &Vector3<f64>) -> f64 {
        self.shape.distance(p) - self.margin
    }
}

/// The keep-out nearest to `p` (by clearance) and that clearance; `None` without keep-outs.
pub fn nearest(zones: &[Keepout], p: &Vector3<f64>) -> Option<(usize, f64)> {
    zones
        .iter()
        .enumerate()
        .map(|(i, k)| (i, k.clearance(p)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The first keep-out whose margin `p` is inside of, with the clearance (negative).
/// A non-finite point is inside every keep-out.
pub fn violated(zones: &[Keepout], p: &Vector3<f64>) -> Option<(usize, f64)> {
    if !p.iter().all(|c| c.is_finite()) {
        return (!zones.is_empty()).then_some((0, f64::NEG_INFINITY));
    }
    zones
        .iter()
        .enumerate()
        .map(|(i, k)| (i, k.clearance(p)))
        .find(|(_, c)| *c < 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cyl() -> Shape {
        Shape::Cylinder {
            centre: Vector2::new(10.0, 0.0),
            radius: 2.0,
            z_lo: 0.0,
            z_hi: 30.0,
        }
    }

    #[test]
    fn cylinder_distances() {
        let c = cyl();
        assert!((c.distance(&Vector3::new(15.0, 0.0, 10.0)) - 3.0).abs() < 1e-12);
        assert!((c.distance(&Vector3::new(10.0, 0.0, 10.0)) + 2.0).abs() < 1e-12);
        assert!((c.distance(&Vector3::new(10.0, 0.0, 34.0)) - 4.0).abs() < 1e-12);
        // Off the top edge: the distance to the rim.
        assert!((c.distance(&Vector3::new(15.0, 0.0, 34.0)) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn box_turned_and_sphere() {
        let b = Shape::Box {
            centre: Vector3::new(0.0, 0.0, 5.0),
            half: Vector3::new(4.0, 1.0, 5.0),
            yaw: std::f64::consts::FRAC_PI_2,
        };
        // Turned a quarter: the long side lies along y.
        assert!((b.distance(&Vector3::new(0.0, 6.0, 5.0)) - 2.0).abs() < 1e-9);
        assert!((b.distance(&Vector3::new(3.0, 0.0, 5.0)) - 2.0).abs() < 1e-9);
        assert!(b.distance(&Vector3::new(0.0, 3.0, 5.0)) < 0.0);
        let s = Shape::Sphere {
            centre: Vector3::new(0.0, 0.0, 40.0),
            radius: 3.0,
        };
        assert!((s.distance(&Vector3::new(0.0, 4.0, 40.0)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn prism_square_matches_box() {
        let sq = Shape::Prism {
            vertices: vec![
                Vector2::new(-1.0, -1.0),
                Vector2::new(1.0, -1.0),
                Vector2::new(1.0, 1.0),
                Vector2::new(-1.0, 1.0),
            ],
            z_lo: 0.0,
            z_hi: 2.0,
        };
        let bx = Shape::Box {
            centre: Vector3::new(0.0, 0.0, 1.0),
            half: Vector3::new(1.0, 1.0, 1.0),
            yaw: 0.0,
        };
        for p in [
            Vector3::new(3.0, 0.5, 1.0),
            Vector3::new(0.2, 0.1, 0.5),
            Vector3::new(2.0, 2.0, 4.0),
            Vector3::new(-0.5, 0.9, 1.9),
        ] {
            assert!((sq.distance(&p) - bx.distance(&p)).abs() < 1e-9, "{p:?}");
        }
    }

    #[test]
    fn violated_and_nearest() {
        let zones = vec![Keepout {
            name: "crane".into(),
            shape: cyl(),
            margin: 2.0,
        }];
        assert_eq!(violated(&zones, &Vector3::new(15.0, 0.0, 5.0)), None);
        assert!(violated(&zones, &Vector3::new(13.5, 0.0, 5.0)).is_some());
        assert!(violated(&zones, &Vector3::new(f64::NAN, 0.0, 5.0)).is_some());
        let (i, c) = nearest(&zones, &Vector3::new(15.0, 0.0, 5.0)).expect("one zone");
        assert_eq!(i, 0);
        assert!((c - 1.0).abs() < 1e-12);
        assert_eq!(nearest(&[], &Vector3::zeros()), None);
    }

    proptest! {
        /// A signed distance is 1-Lipschitz: no point moves the distance by more than it moves.
        #[test]
        fn distances_are_lipschitz(
            ax in -20.0f64..20.0, ay in -20.0f64..20.0, az in -5.0f64..40.0,
            bx in -20.0f64..20.0, by in -20.0f64..20.0, bz in -5.0f64..40.0,
            yaw in -3.2f64..3.2,
        ) {
            let (a, b) = (Vector3::new(ax, ay, az), Vector3::new(bx, by, bz));
            for s in [
                cyl(),
                Shape::Box { centre: Vector3::new(1.0, 2.0, 10.0), half: Vector3::new(3.0, 1.0, 4.0), yaw },
                Shape::Sphere { centre: Vector3::new(0.0, 0.0, 20.0), radius: 5.0 },
                Shape::Prism {
                    vertices: vec![Vector2::new(0.0, 0.0), Vector2::new(8.0, 1.0), Vector2::new(2.0, 6.0)],
                    z_lo: 0.0,
                    z_hi: 12.0,
                },
            ] {
                prop_assert!((s.distance(&a) - s.distance(&b)).abs() <= (a - b).norm() + 1e-9);
            }
        }
    }
}
