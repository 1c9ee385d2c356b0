//! Iterating a map with divergence detection.

use super::{check_bound, ChaosError, Map2D, State};

/// Returns the error for a state that failed the bound check at iterate `n`.
#[cold]
#[inline(never)]
pub(super) fn escaped(map: &impl Map2D, n: u64, s: State, bound: f64) -> ChaosError {
    if !(s[0].is_finite() && s[1].is_finite()) {
        ChaosError::NonFinite {
            map: map.describe(),
            what: format!("state {s:?}"),
            n,
        }
    } else {
        ChaosError::Diverged {
            map: map.describe(),
            n,
            value: s[0].abs().max(s[1].abs()),
            bound,
            hint: map.divergence_hint(),
        }
    }
}

/// True when both coordinates are within the bound (false for NaN).
#[inline(always)]
fn inside(s: State, bound: f64) -> bool {
    s[0].abs() <= bound && s[1].abs() <= bound
}

/// Checks iterate `n`'s state against the bound.
#[inline(always)]
fn check(map: &impl Map2D, n: u64, s: State, bound: f64) -> Result<State, ChaosError> {
    if inside(s, bound) {
        Ok(s)
    } else {
        Err(escaped(map, n, s, bound))
    }
}

fn check_first(first: u64) -> Result<(), ChaosError> {
    if first == 0 {
        Err(ChaosError::InvalidArgument(
            "iterates count from 1; iterate 0 does not exist".into(),
        ))
    } else {
        Ok(())
    }
}

/// From the state at iterate `from_n`, steps `steps` times and returns the state at iterate
/// `from_n + steps`, without storing anything (for skipping a transient).
///
/// Fails with [`ChaosError::Diverged`] (or `NonFinite`) at the first iterate whose state leaves
/// `max(|x|, |q|) <= bound`, the starting state included.
#[inline]
pub fn advance(
    map: &impl Map2D,
    init: State,
    from_n: u64,
    steps: u64,
    bound: f64,
) -> Result<State, ChaosError> {
    let bound = check_bound(bound)?;
    check_first(from_n)?;
    let mut s = check(map, from_n, init, bound)?;
    let mut n = from_n;
    for _ in 0..steps {
        s = map.step(n, s);
        n += 1;
        if !inside(s, bound) {
            return Err(escaped(map, n, s, bound));
        }
    }
    Ok(s)
}

/// Fills `out` with the states of iterates `first .. first + out.len()`, where `init` is the
/// state at iterate 1. Allocation-free form of [`orbit`] for the planner's hot path.
pub fn iterate_into(
    map: &impl Map2D,
    init: State,
    first: u64,
    out: &mut [State],
    bound: f64,
) -> Result<(), ChaosError> {
    check_first(first)?;
    let mut s = advance(map, init, 1, first - 1, bound)?;
    let mut n = first;
    let len = out.len();
    for (i, slot) in out.iter_mut().enumerate() {
        *slot = s;
        if i + 1 < len {
            s = map.step(n, s);
            n += 1;
            if !inside(s, bound) {
                return Err(escaped(map, n, s, bound));
            }
        }
    }
    Ok(())
}

/// States for iterates `first .. first + count` (1-based; `init` is iterate 1), failing if
/// `max(|x|, |q|)` exceeds `bound` on the way (transient included).
pub fn orbit(
    map: &impl Map2D,
    init: State,
    first: u64,
    count: usize,
    bound: f64,
) -> Result<Vec<State>, ChaosError> {
    let mut out = vec![[0.0; 2]; count];
    iterate_into(map, init, first, &mut out, bound)?;
    Ok(out)
}

/// An error in one orbit of a batch.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("orbit {index} of the batch: {source}")]
pub struct BatchError {
    /// Index of the failing orbit in the batch.
    pub index: usize,
    /// What went wrong with it.
    #[source]
    pub source: ChaosError,
}

/// Advances many orbits of the same map in lockstep, all at iterate `from_n`, by `steps`
/// steps, calling `visit(n, states)` with every iterate's states before stepping them
/// (so `visit` sees iterates `from_n .. from_n + steps`; afterwards `states` hold iterate
/// `from_n + steps`).
///
/// Why a batch: one NDMH step is a dependent chain through `sin(pi x)`, so a single orbit runs
/// at the latency of `sin`; independent orbits interleaved overlap those latencies, and the
/// state-independent forcing `sin(r n + r)` can be shared. Results are bit-identical to
/// stepping each orbit alone with [`Map2D::step`].
pub fn iterate_batch(
    map: &impl Map2D,
    states: &mut [State],
    from_n: u64,
    steps: u64,
    bound: f64,
    mut visit: impl FnMut(u64, &[State]),
) -> Result<(), BatchError> {
    let wrap = |index: usize| move |source: ChaosError| BatchError { index, source };
    let bound = check_bound(bound).map_err(wrap(0))?;
    check_first(from_n).map_err(wrap(0))?;
    for (i, s) in states.iter().enumerate() {
        check(map, from_n, *s, bound).map_err(wrap(i))?;
    }
    let mut n = from_n;
    for _ in 0..steps {
        visit(n, states);
        map.step_many(n, states);
        let ok = states.iter().fold(true, |ok, s| ok & inside(*s, bound));
        n += 1;
        if !ok {
            // Cold path: find the first escaped orbit.
            for (i, s) in states.iter().enumerate() {
                check(map, n, *s, bound).map_err(wrap(i))?;
            }
        }
    }
    Ok(())
}

/// [`iterate_batch`] without a visitor: skips a shared transient for many orbits.
pub fn advance_batch(
    map: &impl Map2D,
    states: &mut [State],
    from_n: u64,
    steps: u64,
    bound: f64,
) -> Result<(), BatchError> {
    iterate_batch(map, states, from_n, steps, bound, |_, _| {})
}

/// An endless orbit as an iterator of `(n, state)`, starting from a known iterate.
///
/// Yields `Ok((n, s))` for each iterate in turn, or one `Err` when the orbit leaves the bound,
/// after which it is exhausted. Use `.take(count)` to bound it.
#[derive(Debug, Clone)]
pub struct Orbit<'m, M> {
    map: &'m M,
    n: u64,
    state: State,
    bound: f64,
    done: bool,
}

impl<'m, M: Map2D> Orbit<'m, M> {
    /// An orbit whose state at iterate `n` is `state`.
    pub fn new(map: &'m M, state: State, n: u64, bound: f64) -> Result<Self, ChaosError> {
        let bound = check_bound(bound)?;
        check_first(n)?;
        Ok(Self {
            map,
            n,
            state,
            bound,
            done: false,
        })
    }

    /// The iterate index and state that the next call to `next` yields.
    pub fn peek(&self) -> (u64, State) {
        (self.n, self.state)
    }
}

impl<M: Map2D> Iterator for Orbit<'_, M> {
    type Item = Result<(u64, State), ChaosError>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let (n, s) = (self.n, self.state);
        if !inside(s, self.bound) {
            self.done = true;
            return Some(Err(escaped(self.map, n, s, self.bound)));
        }
        self.state = self.map.step(n, s);
        self.n += 1;
        Some(Ok((n, s)))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Henon, MapKind, Ndmh, DEFAULT_BOUND};
    use super::*;

    #[test]
    fn orbit_starts_at_iterate_one_with_the_initial_condition() {
        let m = MapKind::default();
        let o = orbit(&m, [0.1, 0.1], 1, 3, DEFAULT_BOUND).unwrap();
        assert_eq!(o[0], [0.1, 0.1]);
        assert_eq!(o[1], m.step(1, [0.1, 0.1]));
        assert_eq!(o[2], m.step(2, o[1]));
    }

    #[test]
    fn orbit_iterator_advance_and_iterate_into_agree() {
        let m = MapKind::default();
        let init = [0.1, 0.1];
        let full = orbit(&m, init, 1, 2000, DEFAULT_BOUND).unwrap();
        let tail = orbit(&m, init, 1500, 500, DEFAULT_BOUND).unwrap();
        assert!(
            full[1499..1999] == tail[..],
            "tail differs from the full orbit"
        );
        let s = advance(&m, init, 1, 1499, DEFAULT_BOUND).unwrap();
        assert_eq!(s, full[1499]);
        let it: Vec<(u64, State)> = Orbit::new(&m, init, 1, DEFAULT_BOUND)
            .unwrap()
            .take(2000)
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(it.len(), 2000);
        assert_eq!(it[0].0, 1);
        assert_eq!(it[1999], (2000, full[1999]));
        // Resuming from the middle gives the same states (non-autonomous n is carried).
        let resumed: Vec<(u64, State)> = Orbit::new(&m, full[999], 1000, DEFAULT_BOUND)
            .unwrap()
            .take(3)
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(resumed[2], (1002, full[1001]));
    }

    #[test]
    fn batch_iteration_is_bit_identical_to_single_orbits() {
        let m = MapKind::default();
        let inits: Vec<State> = (0..7)
            .map(|i| [0.1 + 0.01 * i as f64, 0.1 + 0.01 * i as f64])
            .collect();
        let mut states = inits.clone();
        let mut seen = vec![Vec::new(); inits.len()];
        iterate_batch(&m, &mut states, 1, 3000, DEFAULT_BOUND, |n, s| {
            if n > 2990 {
                for (k, v) in s.iter().enumerate() {
                    seen[k].push(*v);
                }
            }
        })
        .unwrap();
        for (k, init) in inits.iter().enumerate() {
            let o = orbit(&m, *init, 2991, 11, DEFAULT_BOUND).unwrap();
            assert!(seen[k][..] == o[..10], "orbit {k}");
            assert!(states[k] == o[10], "orbit {k} final state");
        }
        let mut st = inits.clone();
        advance_batch(&m, &mut st, 1, 3000, DEFAULT_BOUND).unwrap();
        assert!(st == states);
    }

    #[test]
    fn batch_reports_which_orbit_diverged() {
        let m = MapKind::Ndmh(Ndmh {
            u: 0.99,
            ..Ndmh::default()
        });
        let mut st = vec![[0.1, 0.1], [f64::NAN, 0.0]];
        let e = advance_batch(&m, &mut st, 1, 10, DEFAULT_BOUND).unwrap_err();
        assert_eq!(e.index, 1);
        assert!(matches!(e.source, ChaosError::NonFinite { .. }));
        let mut st = vec![[0.1, 0.1]];
        let e = advance_batch(&m, &mut st, 1, 59_000, DEFAULT_BOUND).unwrap_err();
        let single = advance(&m, [0.1, 0.1], 1, 59_000, DEFAULT_BOUND).unwrap_err();
        assert_eq!((e.index, e.source), (0, single));
    }

    #[test]
    fn orbits_are_deterministic() {
        let m = MapKind::default();
        let a = orbit(&m, [0.1, 0.1], 49_000, 100, DEFAULT_BOUND).unwrap();
        let b = orbit(&m, [0.1, 0.1], 49_000, 100, DEFAULT_BOUND).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn ndmh_u_099_diverges_with_a_clear_error_never_nan() {
        let m = MapKind::Ndmh(Ndmh {
            u: 0.99,
            ..Ndmh::default()
        });
        let err = orbit(&m, [0.1, 0.1], 1, 59_000, DEFAULT_BOUND).unwrap_err();
        match &err {
            ChaosError::Diverged {
                n, value, bound, ..
            } => {
                assert!(*n > 1);
                assert!(value.is_finite() && *value > *bound);
            }
            other => panic!("expected Diverged, got {other:?}"),
        }
        let text = err.to_string();
        assert!(text.contains("u=0.99"), "{text}");
        assert!(text.contains("try u <= 0.95"), "{text}");
        // The iterator and advance report the same iterate.
        let ChaosError::Diverged { n, .. } = err else {
            unreachable!()
        };
        let adv = advance(&m, [0.1, 0.1], 1, 59_000, DEFAULT_BOUND).unwrap_err();
        assert!(matches!(adv, ChaosError::Diverged { n: m2, .. } if m2 == n));
        let last = Orbit::new(&m, [0.1, 0.1], 1, DEFAULT_BOUND)
            .unwrap()
            .find_map(|r| r.err())
            .unwrap();
        assert!(matches!(last, ChaosError::Diverged { n: m2, .. } if m2 == n));
    }

    #[test]
    fn ndmh_defaults_stay_bounded_for_a_full_planning_run() {
        let s = advance(&MapKind::default(), [0.1, 0.1], 1, 59_000, 10.0).unwrap();
        assert!(s[0].abs() < 10.0 && s[1].abs() < 10.0);
    }

    #[test]
    fn henon_escapes_to_infinity_is_reported_as_diverged() {
        let m = Henon { a: 2.0, b: 0.3 };
        let err = advance(&m, [0.0, 0.0], 1, 1000, DEFAULT_BOUND).unwrap_err();
        assert!(matches!(err, ChaosError::Diverged { .. }), "{err:?}");
        // With the check disabled the orbit overflows: NonFinite, not a silent NaN.
        let err = advance(&m, [0.0, 0.0], 1, 1000, f64::INFINITY).unwrap_err();
        assert!(matches!(err, ChaosError::NonFinite { .. }), "{err:?}");
    }

    #[test]
    fn bad_arguments_are_errors() {
        let m = MapKind::default();
        assert!(orbit(&m, [0.1, 0.1], 0, 3, DEFAULT_BOUND).is_err());
        assert!(orbit(&m, [0.1, 0.1], 1, 3, 0.0).is_err());
        assert!(orbit(&m, [0.1, 0.1], 1, 3, f64::NAN).is_err());
        assert!(orbit(&m, [f64::NAN, 0.1], 1, 3, DEFAULT_BOUND).is_err());
        assert!(orbit(&m, [0.1, 0.1], 1, 0, DEFAULT_BOUND)
            .unwrap()
            .is_empty());
    }
}
