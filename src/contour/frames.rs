//! Moving frames on polyline stations (the Gohari rule), made continuous.

use super::*;

/// Frames for polyline stations by the Gohari rule, made continuous.
pub(super) fn gohari_frames(
    placed: &[(usize, f64, Vector3<f64>, Vector3<f64>)],
) -> Vec<(Station, f64)> {
    let up = Vector3::z();
    // Candidate E2 per station: ẑ × T, else T[n-1] × T[n]; `None` where both are degenerate
    // (a straight vertical run), filled below by carrying the neighbouring frame along.
    let candidates: Vec<Option<Vector3<f64>>> = placed
        .iter()
        .enumerate()
        .map(|(i, &(_, _, _, tangent))| {
            let c = up.cross(&tangent);
            if c.norm() > DEGENERATE_SIN {
                return Some(c.normalize());
            }
            if i > 0 {
                let c = placed[i - 1].3.cross(&tangent);
                if c.norm() > DEGENERATE_SIN {
                    return Some(c.normalize());
                }
            }
            None
        })
        .collect();
    // Seed: the first defined candidate, or for an all-vertical polyline a fixed horizontal
    // axis (east), which is perpendicular to a vertical T.
    let (seed_index, seed) = candidates
        .iter()
        .enumerate()
        .find_map(|(i, c)| c.map(|c| (i, c)))
        .unwrap_or((0, Vector3::x()));
    let mut e2s = vec![Vector3::zeros(); placed.len()];
    // Stations before the seed take the seed carried back (projected onto their normal plane).
    e2s[seed_index] = seed;
    for i in (0..seed_index).rev() {
        e2s[i] = carry(e2s[i + 1], placed[i].3);
    }
    for i in seed_index + 1..placed.len() {
        let previous = e2s[i - 1];
        let tangent = placed[i].3;
        let mut e2 = candidates[i].unwrap_or_else(|| carry(previous, tangent));
        if e2.dot(&previous) < 0.0 {
            e2 = -e2;
        }
        e2s[i] = e2;
    }
    placed
        .iter()
        .zip(e2s)
        .map(|(&(index, arc, position, tangent), e2)| {
            let e1 = e2.cross(&tangent);
            (
                Station {
                    index,
                    arc,
                    position,
                    tangent,
                    e1,
                    e2,
                    reach: 1.0,
                },
                arc,
            )
        })
        .collect()
}

/// `v` projected onto the plane normal to the unit vector `t`, normalised; falls back to any
/// unit vector perpendicular to `t` if `v` is parallel to it.
pub(super) fn carry(v: Vector3<f64>, t: Vector3<f64>) -> Vector3<f64> {
    let p = v - t * v.dot(&t);
    if p.norm() > DEGENERATE_SIN {
        p.normalize()
    } else {
        let helper = if t.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (helper - t * helper.dot(&t)).normalize()
    }
}
