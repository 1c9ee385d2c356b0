//! Chaotic maps and their analysis (SPEC §2.1, §2.2; paper section 2).
//!
//! Everything here is pure, deterministic and allocation-conscious: the planner iterates one
//! orbit per vehicle for tens of thousands of steps, so the hot path ([`Map2D::step`],
//! [`advance`], [`Orbit`], [`iterate_into`]) never allocates and checks divergence with two
//! comparisons per step.
//!
//! Conventions (docs/DESIGN.md): a state is `[f64; 2]` (`[x, q]` for NDMH, `[x, y]` for Hénon and
//! Lozi); the iterate index `n` counts from 1, the initial condition being iterate 1, and
//! `step(n, s)` maps iterate `n` to iterate `n + 1`. NDMH is non-autonomous, so `n` matters.

mod analysis;
mod maps;
mod orbit;

pub use analysis::{
    bifurcation, box_coverage, coverage_curve, lyapunov_spectrum, lyapunov_sweep, sensitivity,
    uniform_random_points, BifurcationColumn, BifurcationSpec, BoundingBox, CoveragePoint,
    LyapunovSpectrum, LyapunovSweepPoint, Outcome, ParamRange, Sensitivity, SensitivityPoint,
};
pub use maps::{Henon, Lozi, MapKind, Ndmh};
pub use orbit::{advance, advance_batch, iterate_batch, iterate_into, orbit, BatchError, Orbit};

/// A map state: `[x, q]` for NDMH, `[x, y]` for Hénon and Lozi.
pub type State = [f64; 2];

/// Orbits are rejected once `max(|x|, |q|)` exceeds this (the planner's default bound): the
/// attractors of interest stay within a few units, so anything beyond this has escaped.
pub const DEFAULT_BOUND: f64 = 1e6;

/// A two-dimensional, possibly non-autonomous, discrete map.
pub trait Map2D {
    /// Maps iterate `n` (1-based) to iterate `n + 1`.
    fn step(&self, n: u64, s: State) -> State;

    /// The Jacobian `d step(n, s) / d s` at iterate `n`, row-major: `j[i][k] = d s'_i / d s_k`.
    fn jacobian(&self, n: u64, s: State) -> [[f64; 2]; 2];

    /// Steps many states that are all at iterate `n`, in place (default: `step` on each).
    ///
    /// Must give exactly the same bits as `step`; maps override it to share the
    /// state-independent work of an iterate (NDMH's forcing `c sin(r n + r)`).
    #[inline]
    fn step_many(&self, n: u64, states: &mut [State]) {
        for s in states {
            *s = self.step(n, *s);
        }
    }

    /// A human-readable name with the parameters, for error messages.
    fn describe(&self) -> String {
        "map".to_string()
    }

    /// Advice for a user whose orbit diverged (e.g. which parameter to change).
    fn divergence_hint(&self) -> Option<String> {
        None
    }
}

/// What can go wrong when iterating or analysing a map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChaosError {
    /// The orbit left the allowed region: the parameters do not give a bounded attractor.
    #[error(
        "{map} orbit left |state| <= {bound:e} at iterate {n} (|state| = {value:e}){}",
        hint.as_ref().map(|h| format!(": {h}")).unwrap_or_default()
    )]
    Diverged {
        /// The map with its parameters, e.g. `NDMH (c=0.56, u=0.99, k=1, r=0.05, d=-0.8)`.
        map: String,
        /// The first iterate whose state exceeded the bound.
        n: u64,
        /// `max(|x|, |q|)` at that iterate.
        value: f64,
        /// The bound that was exceeded.
        bound: f64,
        /// What to try instead.
        hint: Option<String>,
    },
    /// A state or tangent quantity became NaN or infinite.
    #[error("{map}: {what} became non-finite at iterate {n}")]
    NonFinite {
        /// The map with its parameters.
        map: String,
        /// Which quantity (state, tangent vector, ...).
        what: String,
        /// The iterate at which it happened.
        n: u64,
    },
    /// A caller passed an argument outside its domain.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A named parameter does not exist for this map.
    #[error("{map} has no parameter `{name}` (known: {known})")]
    UnknownParameter {
        /// The map's short name.
        map: &'static str,
        /// The name that was asked for.
        name: String,
        /// The map's parameter names, comma separated.
        known: String,
    },
}

/// Checks a bound argument (positive, not NaN) and returns the bound to compare against.
///
/// Infinity is allowed and means "only reject overflow": it is lowered to `f64::MAX`, so that
/// an infinite state still fails the `|s| <= bound` test.
pub(crate) fn check_bound(bound: f64) -> Result<f64, ChaosError> {
    if bound > 0.0 {
        Ok(bound.min(f64::MAX))
    } else {
        Err(ChaosError::InvalidArgument(format!(
            "divergence bound must be > 0, got {bound}"
        )))
    }
}
