//! Walking a contour by arc length

use super::*;

/// Validated geometry with what is needed to walk the contour by arc length.
pub(super) enum Geometry {
    Analytic(ArcTable),
    Poly(PolyPath),
}

impl Geometry {
    pub(super) fn new(contour: &Contour) -> Result<Self, ContourError> {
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

    pub(super) fn length(&self) -> f64 {
        match self {
            Geometry::Analytic(table) => table.length(),
            Geometry::Poly(poly) => poly.length(),
        }
    }
}

/// Cumulative arc length at the ends of small parameter intervals, each accurate to
/// [`ARC_REL_TOL`]; arc length inside an interval is one more Gauss–Legendre integral.
pub(super) struct ArcTable {
    /// Interval ends in `t`, ascending; `t[0] = 0`.
    t: Vec<f64>,
    /// Arc length at each `t`.
    s: Vec<f64>,
}

/// 8-point Gauss–Legendre nodes (positive half) and weights on [-1, 1].
pub(super) const GL_X: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
pub(super) const GL_W: [f64; 4] = [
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
    pub(super) fn param_at(&self, contour: &Contour, arc: f64) -> f64 {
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
pub(super) fn refine(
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

pub(super) fn speed(contour: &Contour, t: f64) -> f64 {
    contour.derivative(t).map_or(0.0, |d| d.norm())
}

pub(super) fn gauss_legendre(contour: &Contour, a: f64, b: f64) -> f64 {
    let half = 0.5 * (b - a);
    let centre = 0.5 * (a + b);
    let mut sum = 0.0;
    for (x, w) in GL_X.iter().zip(GL_W.iter()) {
        sum += w * (speed(contour, centre - half * x) + speed(contour, centre + half * x));
    }
    sum * half
}

/// A polyline walked by arc length.
pub(super) struct PolyPath {
    points: Vec<Vector3<f64>>,
    /// Arc length at each vertex, with the closing vertex (the first again) appended when
    /// closed; `cum.len()` = number of segments + 1.
    pub(super) cum: Vec<f64>,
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

    pub(super) fn vertex(&self, i: usize) -> Vector3<f64> {
        self.points[i % self.points.len()]
    }

    /// Position and unit tangent at arc length `arc`: the tangent is the direction of the
    /// segment being travelled, i.e. towards the next point; the end of an open polyline uses
    /// its last segment.
    pub(super) fn at(&self, arc: f64) -> (Vector3<f64>, Vector3<f64>) {
        let segments = self.cum.len() - 1;
        let seg = self.cum.partition_point(|&c| c <= arc).clamp(1, segments) - 1;
        let a = self.vertex(seg);
        let b = self.vertex(seg + 1);
        let len = self.cum[seg + 1] - self.cum[seg];
        let u = ((arc - self.cum[seg]) / len).clamp(0.0, 1.0);
        (a + (b - a) * u, (b - a) / len)
    }
}
