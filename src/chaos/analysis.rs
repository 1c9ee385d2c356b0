//! Lyapunov spectrum, parameter sweeps, sensitivity and box-counting coverage.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::orbit::escaped;
use super::{advance, check_bound, orbit, ChaosError, Map2D, MapKind, State};

/// The Lyapunov spectrum of a 2-D map, by the QR (Benettin) method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LyapunovSpectrum {
    /// `[LE1, LE2]`, largest first, in nats per iterate.
    pub exponents: [f64; 2],
    /// Mean of `ln |det J|` over the same iterates: equals `LE1 + LE2` (the sum rule).
    pub mean_log_det: f64,
    /// Iterates discarded before averaging.
    pub transient: u64,
    /// Iterates averaged over.
    pub iterations: usize,
}

/// Lyapunov exponents by QR re-orthonormalisation of the tangent map (Benettin et al.).
///
/// Iterates `transient` steps from `init` (iterate 1) without measuring, then for `iterations`
/// steps applies the Jacobian to an orthonormal tangent frame, re-orthonormalises it by
/// (modified) Gram–Schmidt and averages the logarithms of the diagonal of R. The mean
/// `ln |det J|` is accumulated independently from the Jacobian over the same iterates.
///
/// Convergence is slow (statistical error roughly `1/sqrt(iterations)`): 10^6 iterations after a
/// transient of 10^4 reproduce Hénon's LE1 = 0.419 to about ±0.002 (see the tests); the paper's
/// Table 1 is reproduced with those counts.
pub fn lyapunov_spectrum(
    map: &impl Map2D,
    init: State,
    transient: u64,
    iterations: usize,
    bound: f64,
) -> Result<LyapunovSpectrum, ChaosError> {
    if iterations == 0 {
        return Err(ChaosError::InvalidArgument(
            "Lyapunov spectrum needs at least one iteration".into(),
        ));
    }
    let bound = check_bound(bound)?;
    let mut s = advance(map, init, 1, transient, bound)?;
    let mut n = 1 + transient;
    // Columns of the orthonormal tangent frame Q.
    let (mut q1, mut q2) = ([1.0, 0.0], [0.0, 1.0]);
    let (mut sum1, mut sum2, mut sum_det) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..iterations {
        let j = map.jacobian(n, s);
        let m1 = [
            j[0][0] * q1[0] + j[0][1] * q1[1],
            j[1][0] * q1[0] + j[1][1] * q1[1],
        ];
        let m2 = [
            j[0][0] * q2[0] + j[0][1] * q2[1],
            j[1][0] * q2[0] + j[1][1] * q2[1],
        ];
        let r11 = m1[0].hypot(m1[1]);
        let e1 = [m1[0] / r11, m1[1] / r11];
        let p = e1[0] * m2[0] + e1[1] * m2[1];
        let v2 = [m2[0] - p * e1[0], m2[1] - p * e1[1]];
        let r22 = v2[0].hypot(v2[1]);
        let det = (j[0][0] * j[1][1] - j[0][1] * j[1][0]).abs();
        if !(r11 > 0.0 && r22 > 0.0 && det > 0.0 && r11.is_finite() && r22.is_finite()) {
            return Err(ChaosError::NonFinite {
                map: map.describe(),
                what: format!("tangent frame (R diagonal {r11}, {r22}; |det J| {det})"),
                n,
            });
        }
        q1 = e1;
        q2 = [v2[0] / r22, v2[1] / r22];
        sum1 += r11.ln();
        sum2 += r22.ln();
        sum_det += det.ln();
        s = map.step(n, s);
        n += 1;
        if !(s[0].abs() <= bound && s[1].abs() <= bound) {
            return Err(escaped(map, n, s, bound));
        }
    }
    let k = iterations as f64;
    let (l1, l2) = (sum1 / k, sum2 / k);
    Ok(LyapunovSpectrum {
        exponents: if l1 >= l2 { [l1, l2] } else { [l2, l1] },
        mean_log_det: sum_det / k,
        transient,
        iterations,
    })
}

/// A parameter of a map swept over `[from, to]` in `steps` equally spaced values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamRange {
    /// The parameter's name (`u`, `d`, ... for NDMH; `a`, `b` for Hénon/Lozi).
    pub name: String,
    /// First value.
    pub from: f64,
    /// Last value (included).
    pub to: f64,
    /// Number of values (1 means just `from`).
    pub steps: usize,
}

impl ParamRange {
    /// The swept values, `from` and `to` included.
    pub fn values(&self) -> Result<Vec<f64>, ChaosError> {
        if self.steps == 0 {
            return Err(ChaosError::InvalidArgument(
                "a sweep needs at least one step".into(),
            ));
        }
        if !(self.from.is_finite() && self.to.is_finite()) {
            return Err(ChaosError::InvalidArgument(format!(
                "sweep range [{}, {}] must be finite",
                self.from, self.to
            )));
        }
        if self.steps == 1 {
            return Ok(vec![self.from]);
        }
        let h = (self.to - self.from) / (self.steps - 1) as f64;
        Ok((0..self.steps)
            .map(|i| {
                if i + 1 == self.steps {
                    self.to
                } else {
                    self.from + h * i as f64
                }
            })
            .collect())
    }

    /// One map per swept value (fails on an unknown parameter name before any work is done).
    fn maps(&self, base: &MapKind) -> Result<Vec<(f64, MapKind)>, ChaosError> {
        self.values()?
            .into_iter()
            .map(|v| Ok((v, base.with_param(&self.name, v)?)))
            .collect()
    }
}

/// The result at one parameter value of a sweep: a bounded result or where the orbit escaped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome<T> {
    /// The orbit stayed bounded.
    Bounded(T),
    /// The orbit left the bound (or overflowed) at iterate `n`, where `max(|x|,|q|)` was `value`.
    Diverged {
        /// First iterate out of bounds.
        n: u64,
        /// Its `max(|x|, |q|)` (may be infinite for an overflow).
        value: f64,
    },
}

impl<T> Outcome<T> {
    /// The bounded result, if any.
    pub fn bounded(&self) -> Option<&T> {
        match self {
            Outcome::Bounded(t) => Some(t),
            Outcome::Diverged { .. } => None,
        }
    }

    /// Turns a divergence error into `Diverged`, keeping other errors as errors.
    fn from_result(r: Result<T, ChaosError>) -> Result<Self, ChaosError> {
        match r {
            Ok(t) => Ok(Outcome::Bounded(t)),
            Err(ChaosError::Diverged { n, value, .. }) => Ok(Outcome::Diverged { n, value }),
            Err(ChaosError::NonFinite { n, .. }) => Ok(Outcome::Diverged {
                n,
                value: f64::INFINITY,
            }),
            Err(e) => Err(e),
        }
    }
}

/// What to compute for a bifurcation diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct BifurcationSpec {
    /// The map, with every parameter except the swept one as wanted.
    pub map: MapKind,
    /// The swept parameter.
    pub range: ParamRange,
    /// Initial condition (iterate 1), the same for every parameter value.
    pub init: State,
    /// Iterates discarded per parameter value.
    pub transient: u64,
    /// Orbit values kept per parameter value.
    pub samples: usize,
    /// Which coordinate is recorded: 0 = x, 1 = q (or y).
    pub coordinate: usize,
    /// Divergence bound.
    pub bound: f64,
}

/// One column of a bifurcation diagram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BifurcationColumn {
    /// The parameter value.
    pub param: f64,
    /// The recorded coordinate for iterates `transient + 1 ..= transient + samples`.
    pub outcome: Outcome<Vec<f64>>,
}

/// A bifurcation diagram: for each parameter value, the orbit's coordinate after a transient.
/// Calls `progress(done, total)` after each parameter value.
pub fn bifurcation(
    spec: &BifurcationSpec,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<BifurcationColumn>, ChaosError> {
    if spec.coordinate > 1 {
        return Err(ChaosError::InvalidArgument(format!(
            "coordinate must be 0 or 1, got {}",
            spec.coordinate
        )));
    }
    let maps = spec.range.maps(&spec.map)?;
    let total = maps.len();
    let mut out = Vec::with_capacity(total);
    for (i, (param, map)) in maps.into_iter().enumerate() {
        let values = orbit(
            &map,
            spec.init,
            spec.transient + 1,
            spec.samples,
            spec.bound,
        )
        .map(|o| o.iter().map(|s| s[spec.coordinate]).collect());
        out.push(BifurcationColumn {
            param,
            outcome: Outcome::from_result(values)?,
        });
        progress(i + 1, total);
    }
    Ok(out)
}

/// One point of a Lyapunov-versus-parameter sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LyapunovSweepPoint {
    /// The parameter value.
    pub param: f64,
    /// The spectrum, or where the orbit diverged.
    pub outcome: Outcome<LyapunovSpectrum>,
}

/// The Lyapunov spectrum at each value of a parameter (paper Fig. 2d: LE versus u).
/// Calls `progress(done, total)` after each parameter value.
pub fn lyapunov_sweep(
    map: &MapKind,
    range: &ParamRange,
    init: State,
    transient: u64,
    iterations: usize,
    bound: f64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<LyapunovSweepPoint>, ChaosError> {
    let maps = range.maps(map)?;
    let total = maps.len();
    let mut out = Vec::with_capacity(total);
    for (i, (param, m)) in maps.into_iter().enumerate() {
        let r = lyapunov_spectrum(&m, init, transient, iterations, bound);
        out.push(LyapunovSweepPoint {
            param,
            outcome: Outcome::from_result(r)?,
        });
        progress(i + 1, total);
    }
    Ok(out)
}

/// Two orbits from nearby initial conditions, compared iterate by iterate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    /// First initial condition (iterate 1).
    pub init_a: State,
    /// Second initial condition (iterate 1).
    pub init_b: State,
    /// One entry per iterate in the requested window.
    pub points: Vec<SensitivityPoint>,
}

/// Both orbits at one iterate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensitivityPoint {
    /// Iterate index.
    pub n: u64,
    /// State of orbit A.
    pub a: State,
    /// State of orbit B.
    pub b: State,
    /// `|x_a - x_b|`.
    pub dx: f64,
    /// `|q_a - q_b|` (or `|y_a - y_b|`).
    pub dq: f64,
}

impl Sensitivity {
    /// Largest `max(dx, dq)` over the window (0 for an empty window).
    pub fn max_separation(&self) -> f64 {
        self.points
            .iter()
            .map(|p| p.dx.max(p.dq))
            .fold(0.0, f64::max)
    }
}

/// Sensitivity to initial conditions: the orbits from `init_a` and `init_b` over iterates
/// `from_n ..= to_n` (the paper shows 1950..=2000 for (0.1, 0.1) against a nearby point).
pub fn sensitivity(
    map: &impl Map2D,
    init_a: State,
    init_b: State,
    from_n: u64,
    to_n: u64,
    bound: f64,
) -> Result<Sensitivity, ChaosError> {
    if from_n == 0 || to_n < from_n {
        return Err(ChaosError::InvalidArgument(format!(
            "sensitivity window {from_n}..={to_n} must satisfy 1 <= from <= to"
        )));
    }
    let count = usize::try_from(to_n - from_n + 1)
        .map_err(|_| ChaosError::InvalidArgument("sensitivity window too long".into()))?;
    let a = orbit(map, init_a, from_n, count, bound)?;
    let b = orbit(map, init_b, from_n, count, bound)?;
    let points = a
        .iter()
        .zip(&b)
        .zip(from_n..)
        .map(|((a, b), n)| SensitivityPoint {
            n,
            a: *a,
            b: *b,
            dx: (a[0] - b[0]).abs(),
            dq: (a[1] - b[1]).abs(),
        })
        .collect();
    Ok(Sensitivity {
        init_a,
        init_b,
        points,
    })
}

/// An axis-aligned box in the map's plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox {
    /// Lower corner.
    pub min: State,
    /// Upper corner.
    pub max: State,
}

impl BoundingBox {
    /// The smallest box holding every finite point (None if there is none).
    pub fn of(points: &[State]) -> Option<BoundingBox> {
        let mut it = points
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite());
        let first = *it.next()?;
        let mut b = BoundingBox {
            min: first,
            max: first,
        };
        for p in it {
            b.min = [b.min[0].min(p[0]), b.min[1].min(p[1])];
            b.max = [b.max[0].max(p[0]), b.max[1].max(p[1])];
        }
        Some(b)
    }

    /// The cell `(ix, iy)` of a G×G grid over the box holding `p`, or None outside the box.
    /// A zero-width side has a single cell.
    #[inline]
    fn cell(&self, p: State, grid: usize) -> Option<(usize, usize)> {
        let mut idx = [0usize; 2];
        for k in 0..2 {
            if !(p[k] >= self.min[k] && p[k] <= self.max[k]) {
                return None;
            }
            let w = self.max[k] - self.min[k];
            idx[k] = if w > 0.0 {
                (((p[k] - self.min[k]) / w * grid as f64) as usize).min(grid - 1)
            } else {
                0
            };
        }
        Some((idx[0], idx[1]))
    }
}

/// Coverage after a number of points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CoveragePoint {
    /// Points considered (a prefix of the sequence).
    pub points: usize,
    /// Fraction of the G×G cells holding at least one of them.
    pub fraction: f64,
}

const MAX_GRID: usize = 4096;

fn check_grid(grid: usize) -> Result<(), ChaosError> {
    if grid == 0 || grid > MAX_GRID {
        Err(ChaosError::InvalidArgument(format!(
            "grid must be 1..={MAX_GRID} cells per side, got {grid}"
        )))
    } else {
        Ok(())
    }
}

/// Box-counting coverage: the fraction of the `grid`×`grid` cells of `bbox` that hold at least
/// one point after each prefix length in `checkpoints` (ascending; larger than `points.len()`
/// is clamped). Points outside the box or non-finite are ignored.
pub fn coverage_curve(
    points: &[State],
    bbox: &BoundingBox,
    grid: usize,
    checkpoints: &[usize],
) -> Result<Vec<CoveragePoint>, ChaosError> {
    check_grid(grid)?;
    if checkpoints.windows(2).any(|w| w[0] > w[1]) {
        return Err(ChaosError::InvalidArgument(
            "coverage checkpoints must be ascending".into(),
        ));
    }
    let mut occupied = vec![false; grid * grid];
    let mut count = 0usize;
    let mut next = 0usize;
    let mut out = Vec::with_capacity(checkpoints.len());
    let total = (grid * grid) as f64;
    for &cp in checkpoints {
        let cp = cp.min(points.len());
        for p in &points[next..cp] {
            if let Some((ix, iy)) = bbox.cell(*p, grid) {
                let slot = &mut occupied[iy * grid + ix];
                if !*slot {
                    *slot = true;
                    count += 1;
                }
            }
        }
        next = next.max(cp);
        out.push(CoveragePoint {
            points: cp,
            fraction: count as f64 / total,
        });
    }
    Ok(out)
}

/// Box-counting coverage of all `points` on a `grid`×`grid` grid over their own bounding box
/// (0 for no finite point).
pub fn box_coverage(points: &[State], grid: usize) -> Result<f64, ChaosError> {
    check_grid(grid)?;
    let Some(bbox) = BoundingBox::of(points) else {
        return Ok(0.0);
    };
    let c = coverage_curve(points, &bbox, grid, &[points.len()])?;
    Ok(c.first().map_or(0.0, |c| c.fraction))
}

/// `count` points uniformly distributed in `bbox`, from a seeded ChaCha8 generator: the
/// "random patrol" baseline that chaotic coverage is compared with.
pub fn uniform_random_points(bbox: &BoundingBox, count: usize, seed: u64) -> Vec<State> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let mut p = [0.0; 2];
            for (k, v) in p.iter_mut().enumerate() {
                let t: f64 = rng.gen();
                *v = bbox.min[k] + t * (bbox.max[k] - bbox.min[k]);
            }
            p
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::{Henon, Lozi, Ndmh, DEFAULT_BOUND};
    use super::*;

    /// Iteration counts used for the Table 1 checks (and by `analyze lyapunov`).
    const TRANSIENT: u64 = 10_000;
    const ITERATIONS: usize = 1_000_000;

    fn spectrum(m: MapKind) -> LyapunovSpectrum {
        lyapunov_spectrum(
            &m,
            m.default_initial(),
            TRANSIENT,
            ITERATIONS,
            DEFAULT_BOUND,
        )
        .unwrap()
    }

    fn assert_sum_rule(s: &LyapunovSpectrum) {
        eprintln!("spectrum {s:?}");
        let sum = s.exponents[0] + s.exponents[1];
        assert!(
            (sum - s.mean_log_det).abs() < 1e-9,
            "LE1 + LE2 = {sum} but mean ln|det J| = {}",
            s.mean_log_det
        );
    }

    #[test]
    fn ndmh_default_spectrum_is_hyperchaotic_as_in_the_paper() {
        let s = spectrum(MapKind::Ndmh(Ndmh::default()));
        let [l1, l2] = s.exponents;
        assert!((0.40..=0.42).contains(&l1), "LE1 = {l1}");
        assert!((0.03..=0.10).contains(&l2), "LE2 = {l2}");
        assert_sum_rule(&s);
    }

    #[test]
    fn henon_spectrum_matches_table_1_and_sums_to_ln_b() {
        let s = spectrum(MapKind::Henon(Henon::default()));
        let [l1, l2] = s.exponents;
        assert!((l1 - 0.419).abs() < 0.005, "LE1 = {l1}");
        assert!((l2 - -1.623).abs() < 0.01, "LE2 = {l2}");
        assert_sum_rule(&s);
        assert!((l1 + l2 - 0.3f64.ln()).abs() < 1e-9, "sum {}", l1 + l2);
    }

    #[test]
    fn lozi_spectrum_matches_table_1() {
        let s = spectrum(MapKind::Lozi(Lozi::default()));
        let [l1, l2] = s.exponents;
        assert!((l1 - 0.470).abs() < 0.01, "LE1 = {l1}");
        assert!((l2 - -1.163).abs() < 0.01, "LE2 = {l2}");
        assert_sum_rule(&s);
        assert!((l1 + l2 - 0.5f64.ln()).abs() < 1e-9);
    }

    #[test]
    fn lyapunov_rejects_divergent_parameters_and_zero_iterations() {
        let m = MapKind::Ndmh(Ndmh {
            u: 0.99,
            ..Ndmh::default()
        });
        let e = lyapunov_spectrum(&m, [0.1, 0.1], 1000, 100_000, DEFAULT_BOUND).unwrap_err();
        assert!(matches!(e, ChaosError::Diverged { .. }), "{e:?}");
        assert!(lyapunov_spectrum(&MapKind::default(), [0.1, 0.1], 0, 0, DEFAULT_BOUND).is_err());
    }

    #[test]
    fn param_range_includes_both_ends() {
        let r = ParamRange {
            name: "u".into(),
            from: 0.0,
            to: 1.0,
            steps: 11,
        };
        let v = r.values().unwrap();
        assert_eq!(v.len(), 11);
        assert_eq!(v[0], 0.0);
        assert_eq!(v[10], 1.0);
        assert!((v[3] - 0.3).abs() < 1e-15);
        assert!(ParamRange {
            steps: 0,
            ..r.clone()
        }
        .values()
        .is_err());
        assert_eq!(ParamRange { steps: 1, ..r }.values().unwrap(), vec![0.0]);
    }

    #[test]
    fn bifurcation_reports_divergence_as_such_and_keeps_values_elsewhere() {
        let spec = BifurcationSpec {
            map: MapKind::default(),
            range: ParamRange {
                name: "u".into(),
                from: 0.8,
                to: 1.0,
                steps: 3,
            },
            init: [0.1, 0.1],
            transient: 2000,
            samples: 50,
            coordinate: 0,
            bound: DEFAULT_BOUND,
        };
        let mut calls = Vec::new();
        let cols = bifurcation(&spec, &mut |d, t| calls.push((d, t))).unwrap();
        assert_eq!(calls, vec![(1, 3), (2, 3), (3, 3)]);
        assert_eq!(cols.len(), 3);
        let first = cols[0].outcome.bounded().unwrap();
        assert_eq!(first.len(), 50);
        assert!(first.iter().all(|v| v.is_finite() && v.abs() < 5.0));
        // The same values as a direct orbit, iterates 2001..=2050.
        let o = orbit(&MapKind::default(), [0.1, 0.1], 2001, 50, DEFAULT_BOUND).unwrap();
        assert_eq!(first[7], o[7][0]);
        assert!(matches!(cols[2].outcome, Outcome::Diverged { .. }));
        // Unknown parameter: an error before any work.
        let bad = BifurcationSpec {
            range: ParamRange {
                name: "zz".into(),
                ..spec.range.clone()
            },
            ..spec
        };
        assert!(bifurcation(&bad, &mut |_, _| {}).is_err());
    }

    #[test]
    fn lyapunov_sweep_over_u_marks_divergence() {
        let r = ParamRange {
            name: "u".into(),
            from: 0.8,
            to: 0.99,
            steps: 2,
        };
        let pts = lyapunov_sweep(
            &MapKind::default(),
            &r,
            [0.1, 0.1],
            1000,
            50_000,
            DEFAULT_BOUND,
            &mut |_, _| {},
        )
        .unwrap();
        let s = pts[0].outcome.bounded().unwrap();
        assert!(s.exponents[0] > 0.3 && s.exponents[1] > 0.0, "{s:?}");
        assert!(matches!(pts[1].outcome, Outcome::Diverged { .. }));
    }

    #[test]
    fn nearby_initial_conditions_separate_by_iterate_1950() {
        let m = MapKind::default();
        let s = sensitivity(
            &m,
            [0.1, 0.1],
            [0.1 + 1e-10, 0.1],
            1950,
            2000,
            DEFAULT_BOUND,
        )
        .unwrap();
        assert_eq!(s.points.len(), 51);
        assert_eq!(s.points[0].n, 1950);
        assert!(s.max_separation() > 0.1, "{}", s.max_separation());
        // Identical initial conditions never separate.
        let same = sensitivity(&m, [0.1, 0.1], [0.1, 0.1], 1950, 2000, DEFAULT_BOUND).unwrap();
        assert_eq!(same.max_separation(), 0.0);
        assert!(sensitivity(&m, [0.1, 0.1], [0.1, 0.1], 10, 5, DEFAULT_BOUND).is_err());
    }

    #[test]
    fn box_counting_on_known_points() {
        let bbox = BoundingBox {
            min: [0.0, 0.0],
            max: [1.0, 1.0],
        };
        // One point per cell of a 2x2 grid, plus a duplicate and an outsider.
        let pts = [
            [0.1, 0.1],
            [0.9, 0.1],
            [0.1, 0.1],
            [0.1, 0.9],
            [5.0, 5.0],
            [1.0, 1.0],
        ];
        let c = coverage_curve(&pts, &bbox, 2, &[0, 1, 3, 6, 100]).unwrap();
        let f: Vec<f64> = c.iter().map(|c| c.fraction).collect();
        assert_eq!(f, vec![0.0, 0.25, 0.5, 1.0, 1.0]);
        assert_eq!(c[4].points, 6);
        assert!(coverage_curve(&pts, &bbox, 0, &[1]).is_err());
        assert!(coverage_curve(&pts, &bbox, 2, &[3, 1]).is_err());
        assert_eq!(box_coverage(&[], 10).unwrap(), 0.0);
        assert_eq!(box_coverage(&[[1.0, 2.0]], 10).unwrap(), 0.01);
    }

    #[test]
    fn random_points_are_seeded_and_inside_the_box() {
        let bbox = BoundingBox {
            min: [-1.0, 2.0],
            max: [1.0, 3.0],
        };
        let a = uniform_random_points(&bbox, 1000, 7);
        assert_eq!(a, uniform_random_points(&bbox, 1000, 7));
        assert_ne!(a, uniform_random_points(&bbox, 1000, 8));
        assert!(a
            .iter()
            .all(|p| (-1.0..=1.0).contains(&p[0]) && (2.0..=3.0).contains(&p[1])));
        // 1000 uniform points fill most of a 10x10 grid.
        assert!(coverage_curve(&a, &bbox, 10, &[1000]).unwrap()[0].fraction > 0.95);
    }

    #[test]
    fn ndmh_covers_more_of_its_box_than_henon() {
        let cover = |m: MapKind| {
            let o = orbit(&m, m.default_initial(), 1001, 10_000, DEFAULT_BOUND).unwrap();
            box_coverage(&o, 50).unwrap()
        };
        let ndmh = cover(MapKind::default());
        let henon = cover(MapKind::Henon(Henon::default()));
        assert!(ndmh > henon, "NDMH {ndmh} vs Hénon {henon}");
    }
}
