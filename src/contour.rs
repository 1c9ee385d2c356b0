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

/// Frames for polyline stations by the Gohari rule, made continuous.
fn gohari_frames(placed: &[(usize, f64, Vector3<f64>, Vector3<f64>)]) -> Vec<(Station, f64)> {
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
                },
                arc,
            )
        })
        .collect()
}

/// `v` projected onto the plane normal to the unit vector `t`, normalised; falls back to any
/// unit vector perpendicular to `t` if `v` is parallel to it.
fn carry(v: Vector3<f64>, t: Vector3<f64>) -> Vector3<f64> {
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

/// Validated geometry with what is needed to walk the contour by arc length.
enum Geometry {
    Analytic(ArcTable),
    Poly(PolyPath),
}

impl Geometry {
    fn new(contour: &Contour) -> Result<Self, ContourError> {
        contour.validate()?;
        let geometry = match contour {
            Contour::Polyline { points, closed } => Geometry::Poly(PolyPath::new(points, *closed)),
            _ => Geometry::Analytic(ArcTable::new(contour)),
        };
        let length = geometry.length();
        if !(length.is_finite() && length > 0.0) {
            return Err(ContourError::BadLength(length));
        }
        Ok(geometry)
    }

    fn length(&self) -> f64 {
        match self {
            Geometry::Analytic(table) => table.length(),
            Geometry::Poly(poly) => poly.length(),
        }
    }
}

/// Cumulative arc length at the ends of small parameter intervals, each accurate to
/// [`ARC_REL_TOL`]; arc length inside an interval is one more Gauss–Legendre integral.
struct ArcTable {
    /// Interval ends in `t`, ascending; `t[0] = 0`.
    t: Vec<f64>,
    /// Arc length at each `t`.
    s: Vec<f64>,
}

/// 8-point Gauss–Legendre nodes (positive half) and weights on [-1, 1].
const GL_X: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
const GL_W: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

impl ArcTable {
    fn new(contour: &Contour) -> Self {
        let (t0, t1) = contour.param_range().unwrap_or((0.0, 1.0));
        let intervals = ((t1 - t0) / TAU * INTERVALS_PER_TURN).ceil().max(1.0) as usize;
        let mut t = vec![t0];
        let mut s = vec![0.0];
        for k in 0..intervals {
            let a = t0 + (t1 - t0) * k as f64 / intervals as f64;
            let b = if k + 1 == intervals {
                t1
            } else {
                t0 + (t1 - t0) * (k + 1) as f64 / intervals as f64
            };
            refine(
                contour,
                a,
                b,
                gauss_legendre(contour, a, b),
                0,
                &mut t,
                &mut s,
            );
        }
        ArcTable { t, s }
    }

    fn length(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// The parameter at arc length `arc` (clamped to the contour), by Newton's method on the
    /// arc integral inside the table interval, safeguarded by bisection.
    fn param_at(&self, contour: &Contour, arc: f64) -> f64 {
        let last = self.t.len() - 1;
        if arc <= 0.0 {
            return self.t[0];
        }
        if arc >= self.s[last] {
            return self.t[last];
        }
        let k = self.s.partition_point(|&s| s <= arc).clamp(1, last) - 1;
        let (ta, tb) = (self.t[k], self.t[k + 1]);
        let (sa, sb) = (self.s[k], self.s[k + 1]);
        let target = arc - sa;
        let (mut lo, mut hi) = (ta, tb);
        let mut t = ta + (tb - ta) * target / (sb - sa);
        let tolerance = 1e-14 * self.s[last].max(1.0);
        for _ in 0..60 {
            let f = gauss_legendre(contour, ta, t) - target;
            if f.abs() <= tolerance {
                break;
            }
            if f > 0.0 {
                hi = t;
            } else {
                lo = t;
            }
            let speed = speed(contour, t);
            let newton = t - f / speed;
            t = if newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
                break;
            }
        }
        t
    }
}

/// Splits `[a, b]` until Gauss–Legendre on it agrees with its two halves, appending the
/// accepted interval ends to the table.
fn refine(
    contour: &Contour,
    a: f64,
    b: f64,
    whole: f64,
    depth: u32,
    t: &mut Vec<f64>,
    s: &mut Vec<f64>,
) {
    let mid = 0.5 * (a + b);
    let left = gauss_legendre(contour, a, mid);
    let right = gauss_legendre(contour, mid, b);
    let sum = left + right;
    // Non-finite sums (overflowing coordinates) stop here; `Geometry::new` rejects them.
    if depth >= MAX_REFINE_DEPTH || !sum.is_finite() || (sum - whole).abs() <= ARC_REL_TOL * sum {
        let base = s.last().copied().unwrap_or(0.0);
        t.push(mid);
        s.push(base + left);
        t.push(b);
        s.push(base + left + right);
    } else {
        refine(contour, a, mid, left, depth + 1, t, s);
        refine(contour, mid, b, right, depth + 1, t, s);
    }
}

fn speed(contour: &Contour, t: f64) -> f64 {
    contour.derivative(t).map_or(0.0, |d| d.norm())
}

fn gauss_legendre(contour: &Contour, a: f64, b: f64) -> f64 {
    let half = 0.5 * (b - a);
    let centre = 0.5 * (a + b);
    let mut sum = 0.0;
    for (x, w) in GL_X.iter().zip(GL_W.iter()) {
        sum += w * (speed(contour, centre - half * x) + speed(contour, centre + half * x));
    }
    sum * half
}

/// A polyline walked by arc length.
struct PolyPath {
    points: Vec<Vector3<f64>>,
    /// Arc length at each vertex, with the closing vertex (the first again) appended when
    /// closed; `cum.len()` = number of segments + 1.
    cum: Vec<f64>,
}

impl PolyPath {
    fn new(points: &[Vector3<f64>], closed: bool) -> Self {
        let n = points.len();
        let segments = if closed { n } else { n - 1 };
        let mut cum = Vec::with_capacity(segments + 1);
        cum.push(0.0);
        for i in 0..segments {
            let len = (points[(i + 1) % n] - points[i]).norm();
            cum.push(cum[i] + len);
        }
        PolyPath {
            points: points.to_vec(),
            cum,
        }
    }

    fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    fn vertex(&self, i: usize) -> Vector3<f64> {
        self.points[i % self.points.len()]
    }

    /// Position and unit tangent at arc length `arc`: the tangent is the direction of the
    /// segment being travelled, i.e. towards the next point; the end of an open polyline uses
    /// its last segment.
    fn at(&self, arc: f64) -> (Vector3<f64>, Vector3<f64>) {
        let segments = self.cum.len() - 1;
        let seg = self.cum.partition_point(|&c| c <= arc).clamp(1, segments) - 1;
        let a = self.vertex(seg);
        let b = self.vertex(seg + 1);
        let len = self.cum[seg + 1] - self.cum[seg];
        let u = ((arc - self.cum[seg]) / len).clamp(0.0, 1.0);
        (a + (b - a) * u, (b - a) / len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Everything that must hold for every station's frame.
    fn assert_frame(s: &Station) {
        let tol = 1e-9;
        assert!((s.tangent.norm() - 1.0).abs() < tol, "|T| at {}", s.index);
        assert!((s.e1.norm() - 1.0).abs() < tol, "|E1| at {}", s.index);
        assert!((s.e2.norm() - 1.0).abs() < tol, "|E2| at {}", s.index);
        assert!(s.e1.dot(&s.tangent).abs() < tol, "E1.T at {}", s.index);
        assert!(s.e2.dot(&s.tangent).abs() < tol, "E2.T at {}", s.index);
        assert!(s.e1.dot(&s.e2).abs() < tol, "E1.E2 at {}", s.index);
        assert!(
            (s.tangent.cross(&s.e1) - s.e2).norm() < tol,
            "E2 = T x E1 at {}",
            s.index
        );
        assert!(
            (s.e1.cross(&s.e2) - s.tangent).norm() < tol,
            "right-handed at {}",
            s.index
        );
    }

    /// Arc length of an analytic contour between two parameters by a dense chord sum: an
    /// independent check of the Gauss–Legendre table.
    fn chord_length(c: &Contour, t0: f64, t1: f64, pieces: usize) -> f64 {
        let mut total = 0.0;
        let mut prev = c.position(t0).unwrap();
        for k in 1..=pieces {
            let p = c
                .position(t0 + (t1 - t0) * k as f64 / pieces as f64)
                .unwrap();
            total += (p - prev).norm();
            prev = p;
        }
        total
    }

    /// Stations of an analytic contour: frames, tangents against a finite difference, positions
    /// against the curve, and equal spacing measured by chords.
    fn check_analytic(c: &Contour, steps: usize) {
        let placed = c.stations_with_params(steps).unwrap();
        assert_eq!(placed.len(), steps);
        let (t_start, t_end) = c.param_range().unwrap();
        let length = chord_length(c, t_start, t_end, 200_000);
        assert!((c.length().unwrap() - length).abs() <= 1e-6 * length);
        let spacing = if c.is_closed() {
            length / steps as f64
        } else {
            length / (steps - 1) as f64
        };
        for (k, (s, t)) in placed.iter().enumerate() {
            assert_eq!(s.index, k);
            assert_frame(s);
            assert!((c.position(*t).unwrap() - s.position).norm() < 1e-9);
            let h = 1e-5;
            let fd = (c.position(t + h).unwrap() - c.position(t - h).unwrap()).normalize();
            assert!((fd - s.tangent).norm() < 1e-6, "tangent vs FD at {k}");
        }
        for w in placed.windows(2) {
            let measured = chord_length(c, w[0].1, w[1].1, 2_000);
            assert!(
                (measured - spacing).abs() <= 1e-3 * spacing,
                "spacing {measured} vs {spacing}"
            );
            assert!((w[1].0.arc - w[0].0.arc - spacing).abs() <= 1e-6 * spacing);
        }
        if c.is_closed() {
            let last = placed[steps - 1].1;
            let closing = chord_length(c, last, t_end, 2_000);
            assert!((closing - spacing).abs() <= 1e-3 * spacing, "closing gap");
        } else {
            assert!((placed[0].0.position - c.position(t_start).unwrap()).norm() < 1e-9);
            let end = c.position(t_end).unwrap();
            assert!((placed[steps - 1].0.position - end).norm() < 1e-9);
        }
    }

    fn helix() -> impl Strategy<Value = Contour> {
        (
            0.5f64..50.0,
            -1.0f64..1.0,
            -10.0f64..10.0,
            0.25f64..8.0,
            -50.0f64..50.0,
        )
            .prop_map(|(r0, g_frac, pitch, turns, z0)| {
                // Keep the end radius at least 10 % of r0 when the helix shrinks.
                let t_end = TAU * turns;
                let growth = if g_frac < 0.0 {
                    g_frac * 0.9 * r0 / t_end
                } else {
                    g_frac * 2.0
                };
                Contour::Helix {
                    r0,
                    growth,
                    pitch,
                    turns,
                    z0,
                }
            })
    }

    /// Random walks whose steps are never steeper than 60°, so the Gohari rule never nears its
    /// vertical degeneracy (where the frame legitimately spins fast about T).
    fn polyline_points(max_elevation: f64) -> impl Strategy<Value = Vec<Vector3<f64>>> {
        prop::collection::vec((0.5f64..20.0, 0.0f64..TAU, -1.0f64..1.0), 2..40).prop_map(
            move |steps| {
                let mut p = Vector3::new(10.0, 0.0, 5.0);
                let mut out = vec![p];
                for (len, heading, elev) in steps {
                    let e = elev * max_elevation;
                    p += len
                        * Vector3::new(heading.cos() * e.cos(), heading.sin() * e.cos(), e.sin());
                    out.push(p);
                }
                out
            },
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn helix_stations_and_frames(c in helix(), steps in 2usize..120) {
            check_analytic(&c, steps);
            // Anticlockwise ascending helix: E2 points up, E1 has an inward component.
            if let Contour::Helix { pitch, .. } = c {
                for s in c.stations(steps).unwrap() {
                    let inward = -Vector3::new(s.position.x, s.position.y, 0.0);
                    prop_assert!(s.e1.dot(&inward) > 0.0);
                    if pitch > 0.0 {
                        prop_assert!(s.e2.z > 0.0);
                    }
                }
            }
        }

        #[test]
        fn circle_and_ellipse_stations(
            a in 0.5f64..100.0, ratio in 0.2f64..5.0, z in -20.0f64..100.0, steps in 2usize..150
        ) {
            check_analytic(&Contour::Circle { radius: a, z }, steps);
            check_analytic(&Contour::Ellipse { a, b: a * ratio, z }, steps);
        }

        #[test]
        fn polyline_stations_spaced_and_continuous(
            points in polyline_points(std::f64::consts::FRAC_PI_3),
            closed in any::<bool>(),
            steps in 2usize..200,
        ) {
            let points = if closed && points.len() < 3 {
                let mut p = points;
                p.push(p[0] + Vector3::new(0.0, 5.0, 0.0));
                p
            } else {
                points
            };
            let c = Contour::Polyline { points: points.clone(), closed };
            let stations = c.stations(steps).unwrap();
            prop_assert_eq!(stations.len(), steps);
            let n = points.len();
            let segs = if closed { n } else { n - 1 };
            let length: f64 = (0..segs).map(|i| (points[(i + 1) % n] - points[i]).norm()).sum();
            prop_assert!((c.length().unwrap() - length).abs() < 1e-9 * length);
            let spacing = if closed { length / steps as f64 } else { length / (steps - 1) as f64 };
            for s in &stations {
                assert_frame(s);
                // The station lies on the segment whose direction is its tangent.
                let on_segment = (0..segs).any(|i| {
                    let (a, b) = (points[i], points[(i + 1) % n]);
                    let d = (b - a).normalize();
                    let u = (s.position - a).dot(&d);
                    (s.tangent - d).norm() < 1e-9
                        && u >= -1e-9
                        && u <= (b - a).norm() + 1e-9
                        && (a + d * u - s.position).norm() < 1e-7
                });
                prop_assert!(on_segment, "station {} off its segment", s.index);
            }
            for w in stations.windows(2) {
                prop_assert!((w[1].arc - w[0].arc - spacing).abs() < 1e-9 * length);
                if w[0].tangent.dot(&w[1].tangent) > (20f64).to_radians().cos() {
                    prop_assert!(w[0].e1.dot(&w[1].e1) > 0.0, "E1 flipped at {}", w[1].index);
                    prop_assert!(w[0].e2.dot(&w[1].e2) > 0.0, "E2 flipped at {}", w[1].index);
                }
            }
            prop_assert!((stations[0].position - points[0]).norm() < 1e-12);
            if !closed {
                prop_assert!((stations[steps - 1].position - points[n - 1]).norm() < 1e-9);
            }
        }

        #[test]
        fn polyline_frames_valid_in_any_direction(
            points in polyline_points(std::f64::consts::FRAC_PI_2), steps in 2usize..100
        ) {
            for s in (Contour::Polyline { points, closed: false }).stations(steps).unwrap() {
                assert_frame(&s);
            }
        }
    }

    #[test]
    fn cylindrical_helix_e1_points_exactly_at_the_axis() {
        let c = Contour::Helix {
            r0: 12.0,
            growth: 0.0,
            pitch: 3.0,
            turns: 3.0,
            z0: 2.0,
        };
        for s in c.stations(60).unwrap() {
            let inward = Vector3::new(-s.position.x, -s.position.y, 0.0).normalize();
            assert!((s.e1 - inward).norm() < 1e-12, "E1 at {}", s.index);
            assert!(s.e2.z > 0.0);
        }
        // g = 0: length is exact.
        let exact = 3.0 * (TAU * 12.0f64).hypot(3.0);
        assert!((c.length().unwrap() - exact).abs() < 1e-9 * exact);
    }

    #[test]
    fn growing_helix_frames_are_orthogonalised_and_upward() {
        // With g != 0 the radius vector is not perpendicular to T: E1 must be corrected.
        let c = Contour::Helix {
            r0: 5.0,
            growth: 1.5,
            pitch: 4.0,
            turns: 2.0,
            z0: 0.0,
        };
        for s in c.stations(40).unwrap() {
            let rho = Vector3::new(-s.position.x, -s.position.y, 0.0);
            assert!(rho.normalize().dot(&s.tangent).abs() > 1e-3); // the paper's assumption fails
            assert!(s.e1.dot(&s.tangent).abs() < 1e-12);
            assert!(s.e2.z > 0.0);
        }
    }

    #[test]
    fn growing_helix_stations_are_not_equal_in_t() {
        let c = Contour::Helix {
            r0: 2.0,
            growth: 2.0,
            pitch: 1.0,
            turns: 3.0,
            z0: 0.0,
        };
        let placed = c.stations_with_params(10).unwrap();
        let dt_first = placed[1].1 - placed[0].1;
        let dt_last = placed[9].1 - placed[8].1;
        assert!(dt_first > 1.5 * dt_last, "{dt_first} vs {dt_last}");
    }

    #[test]
    fn horizontal_circle_embeds_map_x_as_height() {
        let z = 7.0;
        let c = Contour::Circle { radius: 20.0, z };
        let scale = 2.5;
        let (x, q) = (0.3, -0.7);
        for s in c.stations(24).unwrap() {
            assert!((s.e2 - Vector3::z()).norm() < 1e-12);
            let w = s.position + scale * (q * s.e1 + x * s.e2);
            assert!((w.z - (z + scale * x)).abs() < 1e-12);
            let radial = Vector3::new(s.position.x, s.position.y, 0.0).normalize();
            // q moves the point inward along the radius.
            assert!(((w - s.position).dot(&radial) + scale * q).abs() < 1e-12);
        }
    }

    #[test]
    fn ellipse_frames_e2_up_and_e1_inward() {
        let c = Contour::Ellipse {
            a: 30.0,
            b: 10.0,
            z: 0.0,
        };
        for s in c.stations(37).unwrap() {
            assert!((s.e2 - Vector3::z()).norm() < 1e-12);
            assert!(s.e1.dot(&-s.position) > 0.0);
        }
    }

    #[test]
    fn horizontal_polyline_uses_gohari_rule() {
        let points = vec![
            Vector3::new(0.0, 0.0, 3.0),
            Vector3::new(10.0, 0.0, 3.0),
            Vector3::new(10.0, 10.0, 3.0),
        ];
        let c = Contour::Polyline {
            points,
            closed: false,
        };
        let stations = c.stations(5).unwrap();
        // First leg heads east: E2 = z × x = y (left of travel), E1 = E2 × T = -z.
        assert!((stations[0].e2 - Vector3::y()).norm() < 1e-12);
        assert!((stations[0].e1 + Vector3::z()).norm() < 1e-12);
        // The last station (on the end) uses the last segment, heading north.
        assert!((stations[4].tangent - Vector3::y()).norm() < 1e-12);
        assert!((stations[4].e2 + Vector3::x()).norm() < 1e-12);
        // Station 2 sits exactly on the corner and takes the outgoing segment's direction.
        assert!((stations[2].position - Vector3::new(10.0, 0.0, 3.0)).norm() < 1e-12);
        assert!((stations[2].tangent - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn vertical_polyline_segments_fall_back_without_flips() {
        // Up a wall, across, and down again: the vertical legs have ẑ × T = 0.
        let points = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(10.0, 0.0, 10.0),
            Vector3::new(0.0, 0.0, 10.0),
            Vector3::new(0.0, 0.0, 0.0),
        ];
        let c = Contour::Polyline {
            points,
            closed: false,
        };
        let stations = c.stations(41).unwrap();
        for s in &stations {
            assert_frame(s);
        }
        for w in stations.windows(2) {
            assert!(w[0].e2.dot(&w[1].e2) > 0.99, "E2 jumped at {}", w[1].index);
        }
        // A straight vertical line: no rule applies, the frame is carried and stays valid.
        let line = Contour::Polyline {
            points: vec![Vector3::zeros(), Vector3::new(0.0, 0.0, 30.0)],
            closed: false,
        };
        let stations = line.stations(4).unwrap();
        for s in &stations {
            assert_frame(s);
            assert!((s.e2 - stations[0].e2).norm() < 1e-12);
        }
    }

    #[test]
    fn closed_polyline_goes_round_without_repeating_the_start() {
        let points = vec![
            Vector3::new(10.0, -10.0, 0.0),
            Vector3::new(10.0, 10.0, 0.0),
            Vector3::new(-10.0, 10.0, 0.0),
            Vector3::new(-10.0, -10.0, 0.0),
        ];
        let c = Contour::Polyline {
            points,
            closed: true,
        };
        assert!(c.is_closed());
        assert!((c.length().unwrap() - 80.0).abs() < 1e-12);
        let s = c.stations(8).unwrap();
        assert_eq!(s.len(), 8);
        assert!((s[7].arc - 70.0).abs() < 1e-12);
        assert!((s[7].position - s[0].position).norm() > 1.0);
        assert!((s[7].position - Vector3::new(0.0, -10.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn dense_sampler_covers_the_contour() {
        let c = Contour::Circle {
            radius: 5.0,
            z: 1.0,
        };
        let pts = c.polyline(101).unwrap();
        assert_eq!(pts.len(), 101);
        assert!((pts[0] - pts[100]).norm() < 1e-9);
        assert!(pts.iter().all(|p| (p.xy().norm() - 5.0).abs() < 1e-9));
        let poly = Contour::Polyline {
            points: vec![
                Vector3::zeros(),
                Vector3::new(3.0, 0.0, 0.0),
                Vector3::new(3.0, 4.0, 0.0),
            ],
            closed: false,
        };
        let pts = poly.polyline(3).unwrap();
        // Ends, the middle sample and the corner.
        assert_eq!(pts.len(), 4);
        assert!(pts.contains(&Vector3::new(3.0, 0.0, 0.0)));
        assert!((pts[3] - Vector3::new(3.0, 4.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn bad_contours_are_rejected_with_reasons() {
        let helix = |r0: f64, growth: f64, turns: f64| Contour::Helix {
            r0,
            growth,
            pitch: 1.0,
            turns,
            z0: 0.0,
        };
        assert!(matches!(
            helix(5.0, -1.0, 1.0).stations(10),
            Err(ContourError::RadiusVanishes { .. })
        ));
        assert!(matches!(
            helix(0.0, 1.0, 1.0).stations(10),
            Err(ContourError::NotPositive {
                field: "helix r0",
                ..
            })
        ));
        assert!(matches!(
            helix(5.0, f64::NAN, 1.0).stations(10),
            Err(ContourError::NonFinite {
                field: "helix growth",
                ..
            })
        ));
        assert!(matches!(
            helix(5.0, 0.0, 0.0).stations(10),
            Err(ContourError::NotPositive {
                field: "helix turns",
                ..
            })
        ));
        assert!(matches!(
            helix(5.0, 0.0, 1e9).stations(10),
            Err(ContourError::TooManyTurns { .. })
        ));
        assert!(matches!(
            helix(5.0, 0.0, 1.0).stations(1),
            Err(ContourError::TooFewSteps(1))
        ));
        assert!(matches!(
            helix(5.0, 0.0, 1.0).stations(MAX_STEPS + 1),
            Err(ContourError::TooManySteps { .. })
        ));
        assert!(matches!(
            Contour::Circle {
                radius: -1.0,
                z: 0.0
            }
            .stations(10),
            Err(ContourError::NotPositive { .. })
        ));
        assert!(matches!(
            Contour::Ellipse {
                a: 1.0,
                b: 0.0,
                z: 0.0
            }
            .length(),
            Err(ContourError::NotPositive {
                field: "ellipse b",
                ..
            })
        ));
        assert!(matches!(
            Contour::Circle {
                radius: 1e308,
                z: 0.0
            }
            .length(),
            Err(ContourError::BadLength(_))
        ));
        let poly = |points: Vec<Vector3<f64>>, closed| Contour::Polyline { points, closed };
        let p = Vector3::new(1.0, 2.0, 3.0);
        assert!(matches!(
            poly(vec![p], false).stations(3),
            Err(ContourError::TooFewPoints {
                need: 2,
                got: 1,
                ..
            })
        ));
        assert!(matches!(
            poly(vec![p, p * 2.0], true).stations(3),
            Err(ContourError::TooFewPoints { need: 3, .. })
        ));
        assert!(matches!(
            poly(vec![p, p, p * 2.0], false).stations(3),
            Err(ContourError::ZeroLengthSegment { from: 0, to: 1 })
        ));
        assert!(matches!(
            poly(vec![p, p * 2.0, p * 3.0, p], true).stations(3),
            Err(ContourError::ZeroLengthSegment { from: 3, to: 0 })
        ));
        assert!(matches!(
            poly(vec![p, Vector3::new(f64::INFINITY, 0.0, 0.0)], false).stations(3),
            Err(ContourError::NonFinitePoint { index: 1, .. })
        ));
        // Messages say what and why.
        let msg = helix(5.0, -1.0, 1.0).stations(10).unwrap_err().to_string();
        assert!(msg.contains("radius") && msg.contains("growth"), "{msg}");
    }
}
