//! The three maps: NDMH (the paper's hyperchaotic map), Hénon and Lozi (its comparisons).

use std::f64::consts::PI;
use std::fmt;

use serde::{Deserialize, Serialize};

use super::{ChaosError, Map2D, State};

/// The non-autonomous discrete memristor hyperchaotic map (paper eq. NDM_map):
///
/// ```text
/// x[n+1] = u x[n] (q[n]^2 - 1 + c sin(r n + r)) + d sin(pi x[n])
/// q[n+1] = q[n] + k x[n]
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ndmh {
    /// Amplitude of the periodic memristance term.
    pub c: f64,
    /// Gain of the memristor branch (u > 0.95 eventually escapes with the other defaults).
    pub u: f64,
    /// Charge increment per unit of x.
    pub k: f64,
    /// Angular frequency of the non-autonomous term, per iterate.
    pub r: f64,
    /// Gain of the sine-map branch.
    pub d: f64,
}

impl Default for Ndmh {
    fn default() -> Self {
        Self {
            c: 0.56,
            u: 0.8,
            k: 1.0,
            r: 0.05,
            d: -0.8,
        }
    }
}

impl Ndmh {
    /// The state-independent forcing term `c sin(r n + r)` of iterate `n`.
    #[inline(always)]
    fn forcing(&self, n: u64) -> f64 {
        self.c * (self.r * n as f64 + self.r).sin()
    }

    /// One step given iterate `n`'s forcing and `sin(pi x)`: the single code path of `step`
    /// and `step_many`, so that both give the same bits.
    #[inline(always)]
    fn step_sine(&self, forcing: f64, sine: f64, s: State) -> State {
        let [x, q] = s;
        let m = q * q - 1.0 + forcing;
        [self.u * x * m + self.d * sine, q + self.k * x]
    }
}

impl Map2D for Ndmh {
    #[inline]
    fn step(&self, n: u64, s: State) -> State {
        self.step_sine(self.forcing(n), (PI * s[0]).sin(), s)
    }

    /// One forcing sine for the whole batch; the states' `sin(pi x)` are independent of each
    /// other, so the CPU overlaps them.
    #[inline]
    fn step_many(&self, n: u64, states: &mut [State]) {
        let forcing = self.forcing(n);
        for s in states {
            *s = self.step_sine(forcing, (PI * s[0]).sin(), *s);
        }
    }

    #[inline]
    fn jacobian(&self, n: u64, s: State) -> [[f64; 2]; 2] {
        let [x, q] = s;
        let m = q * q - 1.0 + self.c * (self.r * n as f64 + self.r).sin();
        [
            [
                self.u * m + self.d * PI * (PI * x).cos(),
                2.0 * self.u * x * q,
            ],
            [self.k, 1.0],
        ]
    }

    fn describe(&self) -> String {
        self.to_string()
    }

    fn divergence_hint(&self) -> Option<String> {
        let defaults = Ndmh::default();
        let others_default = self.c == defaults.c
            && self.k == defaults.k
            && self.r == defaults.r
            && self.d == defaults.d;
        // Measured: with the other parameters at their defaults, u = 0.95 stays bounded for
        // 5·10^5 iterates, while u >= 0.961 escapes within 59,000 (after a long chaotic
        // transient: the attractor's crisis, so the escape iterate varies erratically).
        Some(if others_default && self.u > 0.95 {
            "try u <= 0.95 (with the other parameters at their defaults, larger u escapes \
             after a long chaotic transient)"
                .to_string()
        } else {
            format!("try parameters nearer the defaults ({defaults})")
        })
    }
}

impl fmt::Display for Ndmh {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "NDMH (c={}, u={}, k={}, r={}, d={})",
            self.c, self.u, self.k, self.r, self.d
        )
    }
}

/// The Hénon map: `x' = 1 - a x^2 + y`, `y' = b x`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Henon {
    /// Nonlinearity (1.4 classic; above about 1.43 orbits escape).
    pub a: f64,
    /// Contraction: `det J = -b` everywhere.
    pub b: f64,
}

impl Default for Henon {
    fn default() -> Self {
        Self { a: 1.4, b: 0.3 }
    }
}

impl Map2D for Henon {
    #[inline]
    fn step(&self, _n: u64, s: State) -> State {
        let [x, y] = s;
        [1.0 - self.a * x * x + y, self.b * x]
    }

    #[inline]
    fn jacobian(&self, _n: u64, s: State) -> [[f64; 2]; 2] {
        [[-2.0 * self.a * s[0], 1.0], [self.b, 0.0]]
    }

    fn describe(&self) -> String {
        self.to_string()
    }

    fn divergence_hint(&self) -> Option<String> {
        Some(format!(
            "try parameters nearer the defaults ({})",
            Henon::default()
        ))
    }
}

impl fmt::Display for Henon {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Hénon (a={}, b={})", self.a, self.b)
    }
}

/// The Lozi map: `x' = 1 - a |x| + y`, `y' = b x` (piecewise-linear Hénon).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Lozi {
    /// Slope of the tent.
    pub a: f64,
    /// Contraction: `det J = -b` everywhere.
    pub b: f64,
}

impl Default for Lozi {
    fn default() -> Self {
        Self { a: 1.7, b: 0.5 }
    }
}

impl Map2D for Lozi {
    #[inline]
    fn step(&self, _n: u64, s: State) -> State {
        let [x, y] = s;
        [1.0 - self.a * x.abs() + y, self.b * x]
    }

    /// At the kink `x = 0` the right-hand derivative is used.
    #[inline]
    fn jacobian(&self, _n: u64, s: State) -> [[f64; 2]; 2] {
        let sign = if s[0] < 0.0 { -1.0 } else { 1.0 };
        [[-self.a * sign, 1.0], [self.b, 0.0]]
    }

    fn describe(&self) -> String {
        self.to_string()
    }

    fn divergence_hint(&self) -> Option<String> {
        Some(format!(
            "try parameters nearer the defaults ({})",
            Lozi::default()
        ))
    }
}

impl fmt::Display for Lozi {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Lozi (a={}, b={})", self.a, self.b)
    }
}

/// Any of the three maps, as written in a mission file:
/// `{ kind = "ndmh", u = 0.9 }` (missing parameters take their defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum MapKind {
    /// The paper's hyperchaotic map.
    Ndmh(Ndmh),
    /// The Hénon map.
    Henon(Henon),
    /// The Lozi map.
    Lozi(Lozi),
}

impl Default for MapKind {
    fn default() -> Self {
        MapKind::Ndmh(Ndmh::default())
    }
}

impl MapKind {
    /// All three maps at their default parameters, in the paper's Table 1 order of interest.
    pub fn all_defaults() -> [MapKind; 3] {
        [
            MapKind::Ndmh(Ndmh::default()),
            MapKind::Henon(Henon::default()),
            MapKind::Lozi(Lozi::default()),
        ]
    }

    /// The map at its default parameters, from its short name (`ndmh`, `henon`, `lozi`).
    pub fn from_name(name: &str) -> Result<MapKind, ChaosError> {
        match name.to_ascii_lowercase().as_str() {
            "ndmh" => Ok(MapKind::Ndmh(Ndmh::default())),
            "henon" | "hénon" => Ok(MapKind::Henon(Henon::default())),
            "lozi" => Ok(MapKind::Lozi(Lozi::default())),
            other => Err(ChaosError::InvalidArgument(format!(
                "unknown map `{other}` (known: ndmh, henon, lozi)"
            ))),
        }
    }

    /// The short name, as in the serde tag: `ndmh`, `henon` or `lozi`.
    pub fn name(&self) -> &'static str {
        match self {
            MapKind::Ndmh(_) => "ndmh",
            MapKind::Henon(_) => "henon",
            MapKind::Lozi(_) => "lozi",
        }
    }

    /// The conventional initial condition (iterate 1): (0.1, 0.1) for NDMH as in the paper,
    /// (0, 0) for Hénon and Lozi as in the paper's Table 1 (both lie in the attractors' basins).
    pub fn default_initial(&self) -> State {
        match self {
            MapKind::Ndmh(_) => [0.1, 0.1],
            MapKind::Henon(_) | MapKind::Lozi(_) => [0.0, 0.0],
        }
    }

    /// Names of the two state coordinates: `["x", "q"]` for NDMH, `["x", "y"]` otherwise.
    pub fn coordinate_names(&self) -> [&'static str; 2] {
        match self {
            MapKind::Ndmh(_) => ["x", "q"],
            MapKind::Henon(_) | MapKind::Lozi(_) => ["x", "y"],
        }
    }

    /// The names of the map's parameters, in display order.
    pub fn param_names(&self) -> &'static [&'static str] {
        match self {
            MapKind::Ndmh(_) => &["c", "u", "k", "r", "d"],
            MapKind::Henon(_) | MapKind::Lozi(_) => &["a", "b"],
        }
    }

    fn unknown(&self, name: &str) -> ChaosError {
        ChaosError::UnknownParameter {
            map: self.name(),
            name: name.to_string(),
            known: self.param_names().join(", "),
        }
    }

    /// The value of a named parameter.
    pub fn param(&self, name: &str) -> Result<f64, ChaosError> {
        let v = match (self, name) {
            (MapKind::Ndmh(m), "c") => m.c,
            (MapKind::Ndmh(m), "u") => m.u,
            (MapKind::Ndmh(m), "k") => m.k,
            (MapKind::Ndmh(m), "r") => m.r,
            (MapKind::Ndmh(m), "d") => m.d,
            (MapKind::Henon(m), "a") => m.a,
            (MapKind::Henon(m), "b") => m.b,
            (MapKind::Lozi(m), "a") => m.a,
            (MapKind::Lozi(m), "b") => m.b,
            _ => return Err(self.unknown(name)),
        };
        Ok(v)
    }

    /// A copy with one named parameter changed; the value must be finite.
    pub fn with_param(&self, name: &str, value: f64) -> Result<MapKind, ChaosError> {
        if !value.is_finite() {
            return Err(ChaosError::InvalidArgument(format!(
                "parameter {name} must be finite, got {value}"
            )));
        }
        let mut out = *self;
        let slot = match (&mut out, name) {
            (MapKind::Ndmh(m), "c") => &mut m.c,
            (MapKind::Ndmh(m), "u") => &mut m.u,
            (MapKind::Ndmh(m), "k") => &mut m.k,
            (MapKind::Ndmh(m), "r") => &mut m.r,
            (MapKind::Ndmh(m), "d") => &mut m.d,
            (MapKind::Henon(m), "a") => &mut m.a,
            (MapKind::Henon(m), "b") => &mut m.b,
            (MapKind::Lozi(m), "a") => &mut m.a,
            (MapKind::Lozi(m), "b") => &mut m.b,
            _ => return Err(self.unknown(name)),
        };
        *slot = value;
        Ok(out)
    }

    /// Checks that every parameter is finite (a mission file could say `u = nan`).
    pub fn validate(&self) -> Result<(), ChaosError> {
        for name in self.param_names() {
            let v = self.param(name)?;
            if !v.is_finite() {
                return Err(ChaosError::InvalidArgument(format!(
                    "{} parameter {name} must be finite, got {v}",
                    self.name()
                )));
            }
        }
        Ok(())
    }
}

impl fmt::Display for MapKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapKind::Ndmh(m) => m.fmt(f),
            MapKind::Henon(m) => m.fmt(f),
            MapKind::Lozi(m) => m.fmt(f),
        }
    }
}

impl Map2D for MapKind {
    #[inline]
    fn step(&self, n: u64, s: State) -> State {
        match self {
            MapKind::Ndmh(m) => m.step(n, s),
            MapKind::Henon(m) => m.step(n, s),
            MapKind::Lozi(m) => m.step(n, s),
        }
    }

    /// Dispatches once per batch rather than once per state.
    #[inline]
    fn step_many(&self, n: u64, states: &mut [State]) {
        match self {
            MapKind::Ndmh(m) => m.step_many(n, states),
            MapKind::Henon(m) => m.step_many(n, states),
            MapKind::Lozi(m) => m.step_many(n, states),
        }
    }

    #[inline]
    fn jacobian(&self, n: u64, s: State) -> [[f64; 2]; 2] {
        match self {
            MapKind::Ndmh(m) => m.jacobian(n, s),
            MapKind::Henon(m) => m.jacobian(n, s),
            MapKind::Lozi(m) => m.jacobian(n, s),
        }
    }

    fn describe(&self) -> String {
        self.to_string()
    }

    fn divergence_hint(&self) -> Option<String> {
        match self {
            MapKind::Ndmh(m) => m.divergence_hint(),
            MapKind::Henon(m) => m.divergence_hint(),
            MapKind::Lozi(m) => m.divergence_hint(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Central finite-difference Jacobian.
    fn fd_jacobian(map: &impl Map2D, n: u64, s: State) -> [[f64; 2]; 2] {
        let h = 1e-6;
        let mut j = [[0.0; 2]; 2];
        for k in 0..2 {
            let mut sp = s;
            let mut sm = s;
            sp[k] += h;
            sm[k] -= h;
            let fp = map.step(n, sp);
            let fm = map.step(n, sm);
            for i in 0..2 {
                j[i][k] = (fp[i] - fm[i]) / (2.0 * h);
            }
        }
        j
    }

    fn assert_jacobian_close(map: &impl Map2D, n: u64, s: State) {
        let a = map.jacobian(n, s);
        let b = fd_jacobian(map, n, s);
        for i in 0..2 {
            for k in 0..2 {
                let tol = 1e-6 * (1.0 + b[i][k].abs());
                assert!(
                    (a[i][k] - b[i][k]).abs() < tol,
                    "J[{i}][{k}] analytic {} vs fd {} at n={n} s={s:?}",
                    a[i][k],
                    b[i][k]
                );
            }
        }
    }

    #[test]
    fn ndmh_step_matches_the_paper_formula_at_iterate_one() {
        let m = Ndmh::default();
        let [x, q] = m.step(1, [0.1, 0.1]);
        let expect_x = 0.8 * 0.1 * (0.01 - 1.0 + 0.56 * (0.1f64).sin()) - 0.8 * (PI * 0.1).sin();
        assert!((x - expect_x).abs() < 1e-15);
        assert!((q - 0.2).abs() < 1e-15);
        // Non-autonomous: the same state at another iterate maps elsewhere.
        assert_ne!(m.step(2, [0.1, 0.1]), m.step(1, [0.1, 0.1]));
    }

    #[test]
    fn henon_and_lozi_steps() {
        assert_eq!(Henon::default().step(1, [0.0, 0.0]), [1.0, 0.0]);
        let [x, y] = Henon::default().step(7, [1.0, 0.0]);
        assert!((x - (-0.4)).abs() < 1e-15 && (y - 0.3).abs() < 1e-15);
        let [x, y] = Lozi::default().step(1, [-1.0, 0.5]);
        assert!((x - (1.0 - 1.7 + 0.5)).abs() < 1e-15 && (y + 0.5).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn ndmh_jacobian_matches_finite_differences(
            x in -2.0f64..2.0, q in -3.0f64..3.0, n in 1u64..100_000,
            u in 0.1f64..1.0, d in -1.0f64..0.0,
        ) {
            let m = Ndmh { u, d, ..Ndmh::default() };
            assert_jacobian_close(&m, n, [x, q]);
            assert_jacobian_close(&MapKind::Ndmh(m), n, [x, q]);
        }

        #[test]
        fn henon_jacobian_matches_finite_differences(x in -2.0f64..2.0, y in -1.0f64..1.0) {
            assert_jacobian_close(&MapKind::Henon(Henon::default()), 3, [x, y]);
        }

        #[test]
        fn lozi_jacobian_matches_finite_differences_off_the_kink(
            x in prop_oneof![-2.0f64..-1e-3, 1e-3f64..2.0], y in -1.0f64..1.0,
        ) {
            assert_jacobian_close(&MapKind::Lozi(Lozi::default()), 3, [x, y]);
        }
    }

    #[test]
    fn map_kind_serde_uses_kind_tag_defaults_and_rejects_unknown_fields() {
        let m: MapKind = serde_json::from_str(r#"{"kind":"ndmh","u":0.9}"#).unwrap();
        assert_eq!(
            m,
            MapKind::Ndmh(Ndmh {
                u: 0.9,
                ..Ndmh::default()
            })
        );
        let h: MapKind = serde_json::from_str(r#"{"kind":"henon"}"#).unwrap();
        assert_eq!(h, MapKind::Henon(Henon::default()));
        assert!(serde_json::from_str::<MapKind>(r#"{"kind":"ndmh","uu":0.9}"#).is_err());
        assert!(serde_json::from_str::<MapKind>(r#"{"kind":"logistic"}"#).is_err());
        let text = serde_json::to_string(&MapKind::Lozi(Lozi::default())).unwrap();
        assert_eq!(
            serde_json::from_str::<MapKind>(&text).unwrap(),
            MapKind::Lozi(Lozi::default())
        );
        let t: MapKind = toml::from_str("kind = \"lozi\"\na = 1.6\n").unwrap();
        assert_eq!(t.param("a").unwrap(), 1.6);
        assert!(toml::from_str::<MapKind>("kind = \"lozi\"\nc = 1.6\n").is_err());
    }

    #[test]
    fn named_parameters_round_trip_and_unknown_names_are_errors() {
        let m = MapKind::default().with_param("u", 0.9).unwrap();
        assert_eq!(m.param("u").unwrap(), 0.9);
        assert_eq!(m.param("c").unwrap(), 0.56);
        assert!(matches!(
            m.with_param("a", 1.0),
            Err(ChaosError::UnknownParameter { .. })
        ));
        assert!(m.with_param("u", f64::NAN).is_err());
        assert!(MapKind::from_name("Henon").is_ok());
        assert!(MapKind::from_name("tent").is_err());
        let bad = MapKind::Ndmh(Ndmh {
            u: f64::INFINITY,
            ..Ndmh::default()
        });
        assert!(bad.validate().is_err());
        assert!(MapKind::default().validate().is_ok());
    }
}
