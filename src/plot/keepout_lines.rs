//! Keep-outs as wireframes for the path figures: each volume's outline and, lighter, the
//! outline its margin adds (what the plan keeps clear of).

use std::f64::consts::TAU;

use nalgebra::{Vector2, Vector3};

use crate::keepout::{Keepout, Shape};

/// Points per circle.
const ARC: usize = 48;

fn ring(c: Vector2<f64>, r: f64, z: f64) -> Vec<[f64; 3]> {
    (0..=ARC)
        .map(|i| {
            let a = TAU * i as f64 / ARC as f64;
            [c.x + r * a.cos(), c.y + r * a.sin(), z]
        })
        .collect()
}

/// Outline of a vertical extrusion of `outline` (closed) between two heights.
fn extrusion(outline: &[Vector2<f64>], lo: f64, hi: f64) -> Vec<Vec<[f64; 3]>> {
    let at = |z: f64| -> Vec<[f64; 3]> {
        outline
            .iter()
            .chain(outline.first())
            .map(|p| [p.x, p.y, z])
            .collect()
    };
    let mut out = vec![at(lo), at(hi)];
    let step = (outline.len() / 4).max(1);
    for p in outline.iter().step_by(step) {
        out.push(vec![[p.x, p.y, lo], [p.x, p.y, hi]]);
    }
    out
}

/// The lines of `z` grown by `grow` metres, heights clipped to `clip` (a cylinder "from the
/// ground up" would otherwise stretch the figure to 10 km).
pub fn wireframe(z: &Keepout, grow: f64, clip: (f64, f64)) -> Vec<Vec<[f64; 3]>> {
    let heights = |lo: f64, hi: f64| ((lo - grow).max(clip.0), (hi + grow).min(clip.1));
    match &z.shape {
        Shape::Cylinder {
            centre,
            radius,
            z_lo,
            z_hi,
        } => {
            let (lo, hi) = heights(*z_lo, *z_hi);
            let r = radius + grow;
            let outline: Vec<Vector2<f64>> = ring(*centre, r, 0.0)
                .iter()
                .take(ARC)
                .map(|p| Vector2::new(p[0], p[1]))
                .collect();
            extrusion(&outline, lo, hi)
        }
        Shape::Prism {
            vertices,
            z_lo,
            z_hi,
        } => {
            let (lo, hi) = heights(*z_lo, *z_hi);
            // Grown outward from the centroid: a sketch of the margin, not its exact offset.
            let c = vertices.iter().sum::<Vector2<f64>>() / vertices.len().max(1) as f64;
            let outline: Vec<Vector2<f64>> = vertices
                .iter()
                .map(|v| v + (v - c).try_normalize(1e-9).unwrap_or_default() * grow)
                .collect();
            extrusion(&outline, lo, hi)
        }
        Shape::Box { centre, half, yaw } => {
            let h = half.add_scalar(grow);
            let (s, c) = yaw.sin_cos();
            let corner = |u: f64, v: f64| {
                Vector2::new(
                    centre.x + c * u * h.x - s * v * h.y,
                    centre.y + s * u * h.x + c * v * h.y,
                )
            };
            let outline = [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ];
            let (lo, hi) = (centre.z - h.z, centre.z + h.z);
            extrusion(&outline, lo.max(clip.0), hi.min(clip.1))
        }
        Shape::Sphere { centre, radius } => {
            let r = radius + grow;
            let circle = |a: Vector3<f64>, b: Vector3<f64>| -> Vec<[f64; 3]> {
                (0..=ARC)
                    .map(|i| {
                        let t = TAU * i as f64 / ARC as f64;
                        let p = centre + (a * t.cos() + b * t.sin()) * r;
                        [p.x, p.y, p.z]
                    })
                    .collect()
            };
            vec![
                circle(Vector3::x(), Vector3::y()),
                circle(Vector3::x(), Vector3::z()),
                circle(Vector3::y(), Vector3::z()),
            ]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grown_outline_lies_on_the_margin() {
        let z = Keepout {
            name: "mast".into(),
            shape: Shape::Cylinder {
                centre: Vector2::new(5.0, 5.0),
                radius: 1.0,
                z_lo: 0.0,
                z_hi: 10_000.0,
            },
            margin: 2.0,
        };
        let lines = wireframe(&z, z.margin, (0.0, 40.0));
        for p in lines.iter().flatten() {
            let d = z.shape.distance(&Vector3::new(p[0], p[1], p[2]));
            assert!((d - 2.0).abs() < 1e-9 || p[2] == 0.0, "{p:?}: {d}");
            assert!(p[2] <= 40.0);
        }
        let b = Keepout {
            name: "box".into(),
            shape: Shape::Box {
                centre: Vector3::new(0.0, 0.0, 5.0),
                half: Vector3::new(2.0, 1.0, 1.0),
                yaw: 0.7,
            },
            margin: 0.0,
        };
        for p in wireframe(&b, 0.0, (-100.0, 100.0)).iter().flatten() {
            let d = b.shape.distance(&Vector3::new(p[0], p[1], p[2]));
            assert!(d.abs() < 1e-9, "{p:?} is {d} m off the box");
        }
    }
}
