//! Guiding contours around the structure and the moving frames placed on them (SPEC §2.3, §2.4).
//!
//! Coordinates are ENU metres; the structure's axis is the z axis through the origin.
//! A contour is cut into `steps` stations at *equal arc length* (the paper's helix with a growing
//! radius would bunch stations at its narrow end if they were spaced in the parameter `t`).
//! Every station carries a right-handed orthonormal frame `{E1, E2, T}`: `T` is the direction of
//! travel and the chaotic map is drawn in the `E1`/`E2` plane, whose normal is exactly `T`.
//!
//! Frames on the analytic contours (helix, circle, ellipse) use the axis rule: `E1` is the inward
//! radius vector made orthogonal to `T` (SPEC erratum: the paper assumes the radius vector is
//! already orthogonal, which only holds for g = 0) and `E2 = T × E1`.
//!
//! Polylines have no axis of their own: their frames follow the paper's Gohari rule,
//! `E2 = normalise(ẑ × T)` with `ẑ = (0, 0, 1)`, falling back to `T[n-1] × T[n]` where `T` is
//! (nearly) vertical, and `E1 = E2 × T`. This is kept even for a polyline that runs round the
//! axis, on purpose: a polyline is the user's free-form path and must not silently change
//! meaning with its position. Consequence worth knowing: on a *horizontal* polyline `E2` is
//! horizontal (to the left of travel) and `E1 = -ẑ`, so the map is drawn in a vertical plane
//! rotated 90° from a circle's. Signs are chosen to keep frames continuous (no flips).

use nalgebra::Vector3;
use std::f64::consts::TAU;
use thiserror::Error;

mod frames;
use frames::*;
mod arc;
use arc::*;

/// Largest accepted number of helix turns: the arc-length table grows with the turns, and a
/// real structure is never wound more than a few hundred times.
pub const MAX_TURNS: f64 = 10_000.0;
/// Largest accepted number of stations (guards against an accidental huge allocation).
pub const MAX_STEPS: usize = 10_000_000;
/// Polyline segments shorter than this (metres) count as repeated points.
pub const MIN_SEGMENT_LENGTH: f64 = 1e-9;

/// `|ẑ × T|` below this means `T` is vertical for the Gohari rule, which then falls back.
const DEGENERATE_SIN: f64 = 1e-6;
/// Initial arc-table intervals per 2π of parameter, refined adaptively from there.
const INTERVALS_PER_TURN: f64 = 16.0;
/// Relative tolerance of one arc-table interval.
const ARC_REL_TOL: f64 = 1e-13;
/// Bisection depth limit of one arc-table interval (the integrand is smooth: a handful of
/// levels suffice even for very flat ellipses).
const MAX_REFINE_DEPTH: u32 = 24;

/// A guiding contour. The helix, circle and ellipse run anticlockwise seen from above
/// (increasing `t`); a polyline runs in the order of its points.
#[derive(Debug, Clone, PartialEq)]
pub enum Contour {
    /// `x = (r0 + g t) cos t`, `y = (r0 + g t) sin t`, `z = z0 + p t / 2π`, `t ∈ [0, 2π·turns]`.
    /// Open. `growth` is metres of radius per radian, `pitch` metres of climb per turn.
    Helix {
        r0: f64,
        growth: f64,
        pitch: f64,
        turns: f64,
        z0: f64,
    },
    /// Horizontal circle of `radius` round the axis at height `z`. Closed.
    Circle { radius: f64, z: f64 },
    /// Horizontal ellipse with semi-axes `a` (along x) and `b` (along y) at height `z`. Closed.
    Ellipse { a: f64, b: f64, z: f64 },
    /// Straight segments through `points`; `closed` adds the segment from the last point back to
    /// the first (do not repeat the first point at the end).
    Polyline {
        points: Vec<Vector3<f64>>,
        closed: bool,
    },
}

/// One station on a contour: where a moving frame sits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Station {
    /// 0-based position in the station sequence.
    pub index: usize,
    /// Arc length from the start of the contour, metres.
    pub arc: f64,
    pub position: Vector3<f64>,
    /// Unit tangent, direction of travel.
    pub tangent: Vector3<f64>,
    /// First in-plane axis (inward for the axis rule); carries the map's second coordinate.
    pub e1: Vector3<f64>,
    /// Second in-plane axis, `T × E1`; carries the map's first coordinate.
    pub e2: Vector3<f64>,
    /// Factor of the map's scale at this station (1 unless a keep-out is near): S_n = reach·S.
    pub reach: f64,
}

/// Why a contour (or a request on it) was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ContourError {
    #[error("steps must be at least 2 (got {0}): a contour needs a start and a next station")]
    TooFewSteps(usize),
    #[error("steps {got} is more than the supported {max}")]
    TooManySteps { got: usize, max: usize },
    #[error("{field} must be a finite number (got {value})")]
    NonFinite { field: &'static str, value: f64 },
    #[error("{field} must be greater than 0 (got {value})")]
    NotPositive { field: &'static str, value: f64 },
    #[error("helix turns {got} is more than the supported {max}")]
    TooManyTurns { got: f64, max: f64 },
    #[error(
        "helix radius r0 + growth*t must stay above 0 over the whole helix, but it is {radius} \
         at the end (t = {t:.3} rad): reduce the shrinking growth or the turns"
    )]
    RadiusVanishes { radius: f64, t: f64 },
    #[error("polyline point {index} is not finite ({x}, {y}, {z})")]
    NonFinitePoint {
        index: usize,
        x: f64,
        y: f64,
        z: f64,
    },
    #[error("{kind} polyline needs at least {need} points (got {got})")]
    TooFewPoints {
        kind: &'static str,
        need: usize,
        got: usize,
    },
    #[error(
        "polyline segment from point {from} to point {to} has zero length: remove repeated \
         points (a closed polyline must not repeat its first point at the end)"
    )]
    ZeroLengthSegment { from: usize, to: usize },
    #[error("the contour's length is not a finite positive number ({0}): coordinates too large")]
    BadLength(f64),
}

impl Contour {
    /// Whether the contour is a loop (circle, ellipse, closed polyline).
    pub fn is_closed(&self) -> bool {
        match self {
            Contour::Helix { .. } => false,
            Contour::Circle { .. } | Contour::Ellipse { .. } => true,
            Contour::Polyline { closed, .. } => *closed,
        }
    }

    /// Checks every parameter, saying what is wrong and why.
    pub fn validate(&self) -> Result<(), ContourError> {
        match self {
            Contour::Helix {
                r0,
                growth,
                pitch,
                turns,
                z0,
            } => {
                finite("helix r0", *r0)?;
                finite("helix growth", *growth)?;
                finite("helix pitch", *pitch)?;
                finite("helix turns", *turns)?;
                finite("helix z0", *z0)?;
                positive("helix r0", *r0)?;
                positive("helix turns", *turns)?;
                if *turns > MAX_TURNS {
                    return Err(ContourError::TooManyTurns {
                        got: *turns,
                        max: MAX_TURNS,
                    });
                }
                // The radius is linear in t, so checking both ends covers the whole helix.
                let t_end = TAU * turns;
                let r_end = r0 + growth * t_end;
                if r_end.is_nan() || r_end <= 0.0 {
                    return Err(ContourError::RadiusVanishes {
                        radius: r_end,
                        t: t_end,
                    });
                }
                Ok(())
            }
            Contour::Circle { radius, z } => {
                finite("circle radius", *radius)?;
                finite("circle z", *z)?;
                positive("circle radius", *radius)
            }
            Contour::Ellipse { a, b, z } => {
                finite("ellipse a", *a)?;
                finite("ellipse b", *b)?;
                finite("ellipse z", *z)?;
                positive("ellipse a", *a)?;
                positive("ellipse b", *b)
            }
            Contour::Polyline { points, closed } => {
                let (kind, need) = if *closed { ("closed", 3) } else { ("open", 2) };
                if points.len() < need {
                    return Err(ContourError::TooFewPoints {
                        kind,
                        need,
                        got: points.len(),
                    });
                }
                for (index, p) in points.iter().enumerate() {
                    if !p.iter().all(|c| c.is_finite()) {
                        return Err(ContourError::NonFinitePoint {
                            index,
                            x: p.x,
                            y: p.y,
                            z: p.z,
                        });
                    }
                }
                let n = points.len();
                let segments = if *closed { n } else { n - 1 };
                for from in 0..segments {
                    let to = (from + 1) % n;
                    let len = (points[to] - points[from]).norm();
                    if len.is_nan() || len < MIN_SEGMENT_LENGTH {
                        return Err(ContourError::ZeroLengthSegment { from, to });
                    }
                }
                Ok(())
            }
        }
    }

    /// Parameter range `[0, t_end]` of an analytic contour; `None` for a polyline.
    pub fn param_range(&self) -> Option<(f64, f64)> {
        match self {
            Contour::Helix { turns, .. } => Some((0.0, TAU * turns)),
            Contour::Circle { .. } | Contour::Ellipse { .. } => Some((0.0, TAU)),
            Contour::Polyline { .. } => None,
        }
    }

    /// Analytic position at parameter `t` (helix, circle, ellipse); `None` for a polyline, which
    /// has no analytic parameter (use [`Contour::stations`] or [`Contour::polyline`]).
    pub fn position(&self, t: f64) -> Option<Vector3<f64>> {
        match *self {
            Contour::Helix {
                r0,
                growth,
                pitch,
                z0,
                ..
            } => {
                let r = r0 + growth * t;
                let (s, c) = t.sin_cos();
                Some(Vector3::new(r * c, r * s, z0 + pitch * t / TAU))
            }
            Contour::Circle { radius, z } => {
                let (s, c) = t.sin_cos();
                Some(Vector3::new(radius * c, radius * s, z))
            }
            Contour::Ellipse { a, b, z } => {
                let (s, c) = t.sin_cos();
                Some(Vector3::new(a * c, b * s, z))
            }
            Contour::Polyline { .. } => None,
        }
    }

    /// Analytic derivative d position / dt (SPEC §2.3 erratum for the helix); `None` for a
    /// polyline.
    pub fn derivative(&self, t: f64) -> Option<Vector3<f64>> {
        match *self {
            Contour::Helix {
                r0, growth, pitch, ..
            } => {
                let r = r0 + growth * t;
                let (s, c) = t.sin_cos();
                Some(Vector3::new(
                    growth * c - r * s,
                    growth * s + r * c,
                    pitch / TAU,
                ))
            }
            Contour::Circle { radius, .. } => {
                let (s, c) = t.sin_cos();
                Some(Vector3::new(-radius * s, radius * c, 0.0))
            }
            Contour::Ellipse { a, b, .. } => {
                let (s, c) = t.sin_cos();
                Some(Vector3::new(-a * s, b * c, 0.0))
            }
            Contour::Polyline { .. } => None,
        }
    }

    /// Total arc length in metres (a closed contour includes its closing part).
    pub fn length(&self) -> Result<f64, ContourError> {
        Ok(Geometry::new(self)?.length())
    }

    /// `steps` stations at equal arc length with their moving frames. An open contour has its
    /// first and last station on its ends; a closed one has `steps` evenly spaced stations round
    /// the loop, the first at the start and none repeating it.
    pub fn stations(&self, steps: usize) -> Result<Vec<Station>, ContourError> {
        Ok(self
            .stations_with_params(steps)?
            .into_iter()
            .map(|(s, _)| s)
            .collect())
    }

    /// Stations together with their curve parameter (`t` for analytic contours, arc length for
    /// polylines); the parameter lets tests check the stations against the analytic curve.
    fn stations_with_params(&self, steps: usize) -> Result<Vec<(Station, f64)>, ContourError> {
        if steps < 2 {
            return Err(ContourError::TooFewSteps(steps));
        }
        if steps > MAX_STEPS {
            return Err(ContourError::TooManySteps {
                got: steps,
                max: MAX_STEPS,
            });
        }
        let geometry = Geometry::new(self)?;
        let length = geometry.length();
        let spacing = if self.is_closed() {
            length / steps as f64
        } else {
            length / (steps - 1) as f64
        };
        let arc_of = |k: usize| {
            if !self.is_closed() && k == steps - 1 {
                length // land exactly on the end, free of rounding
            } else {
                k as f64 * spacing
            }
        };
        match &geometry {
            Geometry::Analytic(table) => Ok((0..steps)
                .map(|index| {
                    let arc = arc_of(index);
                    let t = table.param_at(self, arc);
                    (self.axis_station(index, arc, t), t)
                })
                .collect()),
            Geometry::Poly(poly) => {
                let mut placed = Vec::with_capacity(steps);
                for index in 0..steps {
                    let arc = arc_of(index);
                    let (position, tangent) = poly.at(arc);
                    placed.push((index, arc, position, tangent));
                }
                Ok(gohari_frames(&placed))
            }
        }
    }

    /// A dense sampling of the contour for plotting: `n` points at equal arc length from the
    /// start to the end (a closed contour repeats its first point at the end, closing the
    /// picture). A polyline also gets all its corners, so its picture is exact.
    pub fn polyline(&self, n: usize) -> Result<Vec<Vector3<f64>>, ContourError> {
        if n < 2 {
            return Err(ContourError::TooFewSteps(n));
        }
        if n > MAX_STEPS {
            return Err(ContourError::TooManySteps {
                got: n,
                max: MAX_STEPS,
            });
        }
        let geometry = Geometry::new(self)?;
        let length = geometry.length();
        let arc_of = |k: usize| {
            if k == n - 1 {
                length
            } else {
                length * k as f64 / (n - 1) as f64
            }
        };
        match &geometry {
            Geometry::Analytic(table) => Ok((0..n)
                .map(|k| {
                    let t = table.param_at(self, arc_of(k));
                    self.position(t).unwrap_or_else(Vector3::zeros)
                })
                .collect()),
            Geometry::Poly(poly) => {
                let mut out = Vec::with_capacity(n + poly.cum.len());
                let mut corner = 1; // next corner (index into cum) not yet emitted
                for k in 0..n {
                    let arc = arc_of(k);
                    while corner + 1 < poly.cum.len() && poly.cum[corner] < arc {
                        out.push(poly.vertex(corner));
                        corner += 1;
                    }
                    out.push(poly.at(arc).0);
                }
                Ok(out)
            }
        }
    }

    /// A station on an analytic contour with the axis-rule frame (SPEC §2.4).
    fn axis_station(&self, index: usize, arc: f64, t: f64) -> Station {
        let position = self.position(t).unwrap_or_else(Vector3::zeros);
        let tangent = self
            .derivative(t)
            .unwrap_or_else(Vector3::zeros)
            .normalize();
        // Inward radius vector to the axis point at the same height; it is horizontal and never
        // parallel to T (T always has a positive tangential component), so E1 is well defined.
        let rho = Vector3::new(-position.x, -position.y, 0.0);
        let e1 = (rho - tangent * rho.dot(&tangent)).normalize();
        let e2 = tangent.cross(&e1);
        Station {
            index,
            arc,
            position,
            tangent,
            e1,
            e2,
            reach: 1.0,
        }
    }
}

fn finite(field: &'static str, value: f64) -> Result<(), ContourError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ContourError::NonFinite { field, value })
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), ContourError> {
    if value > 0.0 {
        Ok(())
    } else {
        Err(ContourError::NotPositive { field, value })
    }
}

#[cfg(test)]
mod tests;
