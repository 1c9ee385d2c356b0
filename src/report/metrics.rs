//! The report's math on in-memory data: error statistics, time per state, stations visited,
//! separation on a common time grid, band coverage, geofence counts. No files, no I/O, so that
//! every number of a report can be checked against a hand-made log.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Vector3;
use serde::Serialize;

use crate::contour::Station;
use crate::record::FlightRow;
use crate::vehicle::State;

/// A time-sorted position track: `(seconds, mission ENU metres)`.
pub type Track = [(f64, Vector3<f64>)];

/// Whether a row was recorded while patrolling.
pub fn is_patrol(row: &FlightRow) -> bool {
    row.state == State::Patrol
}

/// Seconds on the vehicle's boot clock (`time_boot_ms`), which always advances, unlike the
/// trajectory time `t` that stands still while the vehicle is not patrolling.
pub fn boot_s(row: &FlightRow) -> f64 {
    f64::from(row.time_boot_ms) / 1000.0
}

/// Statistics of a tracking-error series (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Finite samples used.
    pub samples: usize,
    /// Root mean square.
    pub rms: f64,
    /// Largest value.
    pub max: f64,
    /// Arithmetic mean.
    pub mean: f64,
}

/// Statistics of the finite values of `errors`; `None` when there are none.
pub fn error_stats(errors: impl IntoIterator<Item = f64>) -> Option<ErrorStats> {
    let (mut n, mut sum, mut sq, mut max) = (0usize, 0.0, 0.0, f64::NEG_INFINITY);
    for e in errors.into_iter().filter(|e| e.is_finite()) {
        n += 1;
        sum += e;
        sq += e * e;
        max = max.max(e);
    }
    (n > 0).then(|| ErrorStats {
        samples: n,
        rms: (sq / n as f64).sqrt(),
        max,
        mean: sum / n as f64,
    })
}

/// Tracking error of the patrol rows from the flight log's own `err` column.
pub fn tracking_stats(rows: &[FlightRow]) -> Option<ErrorStats> {
    error_stats(rows.iter().filter(|r| is_patrol(r)).map(|r| r.err))
}

/// Tracking error of the patrol rows measured against an independent position track (ground
/// truth in mission ENU, sampled on the same clock as `boot_s`): `|truth(t) − sp_pos(t)|`.
/// Rows whose time falls outside the track, or in a gap wider than `max_gap`, are skipped.
pub fn truth_tracking_stats(rows: &[FlightRow], truth: &Track, max_gap: f64) -> Option<ErrorStats> {
    let mut cursor = Interpolator::new(truth, max_gap);
    error_stats(
        rows.iter()
            .filter(|r| is_patrol(r))
            .filter_map(|r| Some((cursor.at(boot_s(r))? - r.sp_pos).norm())),
    )
}

/// Seconds spent in each state: the time from a row to the next is charged to the row's state
/// (boot clock; a clock that steps back adds nothing). The last row adds nothing.
pub fn state_durations(rows: &[FlightRow]) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    for w in rows.windows(2) {
        let dt = boot_s(&w[1]) - boot_s(&w[0]);
        let slot = out.entry(w[0].state.to_string()).or_insert(0.0);
        if dt > 0.0 {
            *slot += dt;
        }
    }
    if let Some(last) = rows.last() {
        out.entry(last.state.to_string()).or_insert(0.0);
    }
    out
}

/// Time from the first row to the last on the boot clock (0 for fewer than two rows).
pub fn total_duration(rows: &[FlightRow]) -> f64 {
    match (rows.first(), rows.last()) {
        (Some(a), Some(b)) => (boot_s(b) - boot_s(a)).max(0.0),
        _ => 0.0,
    }
}

/// Distinct station indices recorded while patrolling.
pub fn stations_visited(rows: &[FlightRow]) -> BTreeSet<usize> {
    rows.iter()
        .filter(|r| is_patrol(r))
        .filter_map(|r| r.station)
        .collect()
}

/// Times the patrol's station changed from one row to the next (rows of other states are
/// skipped, so a pause or a rejoin does not count): one per waypoint passed.
pub fn station_changes(rows: &[FlightRow]) -> usize {
    let patrol = rows
        .iter()
        .filter(|r| is_patrol(r))
        .filter_map(|r| r.station);
    let mut last = None;
    let mut n = 0;
    for s in patrol {
        if last.is_some_and(|l| l != s) {
            n += 1;
        }
        last = Some(s);
    }
    n
}

/// Linear interpolation along a time-sorted track, with a cursor for monotone queries.
#[derive(Debug)]
pub struct Interpolator<'a> {
    track: &'a Track,
    max_gap: f64,
    i: usize,
}

impl<'a> Interpolator<'a> {
    /// `track` must be sorted by time; samples further apart than `max_gap` are not bridged.
    pub fn new(track: &'a Track, max_gap: f64) -> Self {
        Self {
            track,
            max_gap,
            i: 0,
        }
    }

    /// Position at `t`, or `None` outside the track or inside a gap. Fastest for increasing `t`.
    pub fn at(&mut self, t: f64) -> Option<Vector3<f64>> {
        let tr = self.track;
        if tr.is_empty() || !t.is_finite() || t < tr[0].0 || t > tr[tr.len() - 1].0 {
            return None;
        }
        if tr[self.i].0 > t {
            self.i = tr.partition_point(|s| s.0 <= t).saturating_sub(1);
        }
        while self.i + 1 < tr.len() && tr[self.i + 1].0 <= t {
            self.i += 1;
        }
        let (t0, p0) = tr[self.i];
        if t0 == t || self.i + 1 == tr.len() {
            return Some(p0);
        }
        let (t1, p1) = tr[self.i + 1];
        if t1 - t0 > self.max_gap {
            return None;
        }
        let f = (t - t0) / (t1 - t0);
        Some(p0 + (p1 - p0) * f)
    }
}

/// The closest approach of two vehicles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Separation<K> {
    /// Distance, metres.
    pub distance: f64,
    /// Time on the common clock, seconds.
    pub t: f64,
    /// The pair.
    pub a: K,
    pub b: K,
}

/// Minimum distance between any two tracks over time. Every track is interpolated on one
/// common grid `t0 + k·dt` (t0 the earliest sample of any track); a pair is compared at the
/// grid times where both are known (inside their spans, not inside a gap wider than
/// `max_gap`). The answer is exact to the grid. `None` if no two tracks overlap in time.
pub fn min_separation<K: Copy>(
    tracks: &[(K, &Track)],
    dt: f64,
    max_gap: f64,
) -> Option<Separation<K>> {
    if !(dt.is_finite() && dt > 0.0) {
        return None;
    }
    let spans: Vec<(f64, f64)> = tracks
        .iter()
        .filter_map(|(_, tr)| Some((tr.first()?.0, tr.last()?.0)))
        .collect();
    let t0 = spans.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
    let t1 = spans.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
    if !(t0.is_finite() && t1.is_finite()) {
        return None;
    }
    // Grid index k covers t0 + k·dt; the small epsilon keeps a sample that lands on the last
    // grid point despite rounding.
    let n = ((t1 - t0) / dt + 1e-9).floor() as usize + 1;
    let mut its: Vec<Interpolator> = tracks
        .iter()
        .map(|(_, tr)| Interpolator::new(tr, max_gap))
        .collect();
    let mut best: Option<Separation<K>> = None;
    let mut frame: Vec<Option<Vector3<f64>>> = Vec::with_capacity(tracks.len());
    for k in 0..n {
        let t = t0 + k as f64 * dt;
        frame.clear();
        frame.extend(its.iter_mut().map(|it| it.at(t)));
        for (i, pi) in frame.iter().enumerate() {
            let Some(pi) = pi else { continue };
            for (j, pj) in frame.iter().enumerate().skip(i + 1) {
                let Some(pj) = pj else { continue };
                let d = (pi - pj).norm();
                if best.is_none_or(|b| d < b.distance) {
                    best = Some(Separation {
                        distance: d,
                        t,
                        a: tracks[i].0,
                        b: tracks[j].0,
                    });
                }
            }
        }
    }
    best
}

/// The surveillance band cut into cells (see the module docs of `report` for the definition).
#[derive(Debug, Clone)]
pub struct Band {
    stations: Vec<Station>,
    scale: f64,
    grid: usize,
    a_range: (f64, f64),
    b_range: (f64, f64),
}

/// Where a point falls in the band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandPoint {
    /// Nearest station.
    pub station: usize,
    /// Offset along E1 of that station, in map units (metres / S): the map's `q`.
    pub a: f64,
    /// Offset along E2, in map units: the map's `x`.
    pub b: f64,
}

/// Why a band cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BandError {
    #[error("the band needs at least one station")]
    NoStations,
    #[error("scale must be a finite number > 0 (got {0})")]
    BadScale(f64),
    #[error("grid must be at least 1 cell per side (got {0})")]
    BadGrid(usize),
    #[error("band extent [{0}, {1}] is not a finite, non-empty range")]
    BadExtent(f64, f64),
}

impl Band {
    /// A band over `stations` with cells `grid × grid` per station spanning `a_range` × `b_range`
    /// (map units: offsets in metres divided by `scale`).
    pub fn new(
        stations: Vec<Station>,
        scale: f64,
        grid: usize,
        a_range: (f64, f64),
        b_range: (f64, f64),
    ) -> Result<Self, BandError> {
        if stations.is_empty() {
            return Err(BandError::NoStations);
        }
        if !(scale.is_finite() && scale > 0.0) {
            return Err(BandError::BadScale(scale));
        }
        if grid == 0 {
            return Err(BandError::BadGrid(grid));
        }
        for (lo, hi) in [a_range, b_range] {
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(BandError::BadExtent(lo, hi));
            }
        }
        Ok(Self {
            stations,
            scale,
            grid,
            a_range,
            b_range,
        })
    }

    /// A band whose extent is the bounding box of `reference` points (usually every planned
    /// patrol setpoint of the fleet), so that the plan itself reaches every edge. A degenerate
    /// side (all points at one offset) is widened to ±0.5 map units around it.
    pub fn fit(
        stations: Vec<Station>,
        scale: f64,
        grid: usize,
        reference: impl IntoIterator<Item = Vector3<f64>>,
    ) -> Result<Self, BandError> {
        let probe = Self::new(stations, scale, grid, (-1.0, 1.0), (-1.0, 1.0))?;
        let mut a = (f64::INFINITY, f64::NEG_INFINITY);
        let mut b = a;
        for p in reference {
            if let Some(bp) = probe.locate(p) {
                a = (a.0.min(bp.a), a.1.max(bp.a));
                b = (b.0.min(bp.b), b.1.max(bp.b));
            }
        }
        let widen = |r: (f64, f64)| {
            if r.0.is_finite() && r.1 > r.0 {
                r
            } else if r.0.is_finite() {
                (r.0 - 0.5, r.0 + 0.5)
            } else {
                (-1.0, 1.0)
            }
        };
        Self::new(probe.stations, scale, grid, widen(a), widen(b))
    }

    /// Cells per side of a station's grid.
    pub fn grid(&self) -> usize {
        self.grid
    }

    /// Extent along E1 and E2 (map units).
    pub fn extent(&self) -> ((f64, f64), (f64, f64)) {
        (self.a_range, self.b_range)
    }

    /// Number of stations.
    pub fn stations(&self) -> usize {
        self.stations.len()
    }

    /// All cells: stations × grid².
    pub fn total_cells(&self) -> usize {
        self.stations.len() * self.grid * self.grid
    }

    /// Nearest station (Euclidean distance to its position) and the offset projected on its
    /// frame. `None` for a non-finite point.
    pub fn locate(&self, p: Vector3<f64>) -> Option<BandPoint> {
        if !p.iter().all(|c| c.is_finite()) {
            return None;
        }
        let (station, st) = self.stations.iter().enumerate().min_by(|x, y| {
            let dx = (x.1.position - p).norm_squared();
            let dy = (y.1.position - p).norm_squared();
            dx.total_cmp(&dy)
        })?;
        let d = p - st.position;
        Some(BandPoint {
            station,
            a: d.dot(&st.e1) / self.scale,
            b: d.dot(&st.e2) / self.scale,
        })
    }

    /// Index of the cell a point falls in; `None` outside the band's extent (the upper edge
    /// belongs to the last cell).
    pub fn cell(&self, p: Vector3<f64>) -> Option<usize> {
        let bp = self.locate(p)?;
        let bin = |v: f64, (lo, hi): (f64, f64)| -> Option<usize> {
            if v < lo || v > hi {
                return None;
            }
            let k = ((v - lo) / (hi - lo) * self.grid as f64).floor() as usize;
            Some(k.min(self.grid - 1))
        };
        let i = bin(bp.a, self.a_range)?;
        let j = bin(bp.b, self.b_range)?;
        Some((bp.station * self.grid + i) * self.grid + j)
    }

    /// The set of cells that `points` occupy.
    pub fn occupied(&self, points: impl IntoIterator<Item = Vector3<f64>>) -> CellSet {
        let mut set = CellSet {
            hit: vec![false; self.total_cells()],
            outside: 0,
        };
        for p in points {
            match self.cell(p) {
                Some(c) => set.hit[c] = true,
                None => set.outside += 1,
            }
        }
        set
    }
}

/// Occupied cells of a [`Band`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellSet {
    hit: Vec<bool>,
    /// Points that fell outside the band's extent (or were not finite).
    pub outside: usize,
}

impl CellSet {
    /// Occupied cells.
    pub fn count(&self) -> usize {
        self.hit.iter().filter(|h| **h).count()
    }

    /// Occupied cells / all cells.
    pub fn fraction(&self) -> f64 {
        if self.hit.is_empty() {
            0.0
        } else {
            self.count() as f64 / self.hit.len() as f64
        }
    }

    /// Adds the cells (and outside count) of another set over the same band.
    pub fn union_with(&mut self, other: &CellSet) {
        for (a, b) in self.hit.iter_mut().zip(&other.hit) {
            *a |= *b;
        }
        self.outside += other.outside;
    }
}

/// Coverage numbers for the report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Coverage {
    /// Occupied cells.
    pub cells: usize,
    /// All cells of the band.
    pub total: usize,
    /// cells / total.
    pub fraction: f64,
    /// Points outside the band's extent.
    pub outside: usize,
}

impl From<&CellSet> for Coverage {
    fn from(s: &CellSet) -> Self {
        Self {
            cells: s.count(),
            total: s.hit.len(),
            fraction: s.fraction(),
            outside: s.outside,
        }
    }
}

/// Coverage of `points` over `band`.
pub fn coverage(band: &Band, points: impl IntoIterator<Item = Vector3<f64>>) -> Coverage {
    Coverage::from(&band.occupied(points))
}

/// The mission's geofence: a vertical cylinder round the axis between two heights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Fence {
    /// Horizontal distance from the axis, m.
    pub max_radius: f64,
    /// Mission z limits, m.
    pub min_alt: f64,
    pub max_alt: f64,
}

impl Fence {
    /// Whether a point is inside (boundary included). A non-finite point is not judged.
    pub fn contains(&self, p: Vector3<f64>) -> bool {
        p.x.hypot(p.y) <= self.max_radius && p.z >= self.min_alt && p.z <= self.max_alt
    }

    /// Finite points outside the fence.
    pub fn count_outside(&self, points: impl IntoIterator<Item = Vector3<f64>>) -> usize {
        points
            .into_iter()
            .filter(|p| p.iter().all(|c| c.is_finite()) && !self.contains(*p))
            .count()
    }
}

/// Whether all components are finite.
pub fn finite(p: &Vector3<f64>) -> bool {
    p.iter().all(|c| c.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(ms: u32, state: &str, err: f64, station: Option<usize>) -> FlightRow {
        FlightRow {
            t: f64::from(ms) / 1000.0,
            time_boot_ms: ms,
            state: crate::record::parse_state(state).expect("a state name"),
            err,
            station,
            ..FlightRow::default()
        }
    }

    #[test]
    fn stats_of_a_known_series() {
        let s = error_stats([3.0, 4.0, f64::NAN]).expect("two samples");
        assert_eq!(s.samples, 2);
        assert!((s.rms - (12.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(s.max, 4.0);
        assert_eq!(s.mean, 3.5);
        assert!(error_stats([f64::NAN]).is_none());
    }

    #[test]
    fn only_patrol_rows_count_for_tracking_and_stations() {
        let rows = vec![
            row(0, "Transit", 9.0, Some(7)),
            row(1000, "Patrol", 1.0, Some(0)),
            row(2000, "Patrol", 1.0, Some(1)),
            row(3000, "Paused", 9.0, Some(2)),
            row(3500, "Patrol", 1.0, Some(1)),
        ];
        let s = tracking_stats(&rows).expect("patrol rows");
        assert_eq!((s.samples, s.max), (3, 1.0));
        assert_eq!(
            stations_visited(&rows).into_iter().collect::<Vec<_>>(),
            vec![0, 1]
        );
        let d = state_durations(&rows);
        assert_eq!(d["Transit"], 1.0);
        assert_eq!(d["Patrol"], 2.0);
        assert_eq!(d["Paused"], 0.5);
        assert_eq!(total_duration(&rows), 3.5);
    }

    #[test]
    fn interpolator_bridges_small_gaps_only() {
        let tr = [
            (0.0, Vector3::new(0.0, 0.0, 0.0)),
            (1.0, Vector3::new(2.0, 0.0, 0.0)),
            (5.0, Vector3::new(2.0, 8.0, 0.0)),
        ];
        let mut it = Interpolator::new(&tr, 2.0);
        assert_eq!(it.at(0.25), Some(Vector3::new(0.5, 0.0, 0.0)));
        assert_eq!(it.at(3.0), None, "4 s gap is not bridged");
        assert_eq!(it.at(5.0), Some(Vector3::new(2.0, 8.0, 0.0)));
        assert_eq!(
            it.at(0.5),
            Some(Vector3::new(1.0, 0.0, 0.0)),
            "going back works"
        );
        assert_eq!(it.at(-1.0), None);
        assert_eq!(it.at(5.1), None);
    }

    #[test]
    fn fence_counts_points_outside() {
        let f = Fence {
            max_radius: 10.0,
            min_alt: 2.0,
            max_alt: 20.0,
        };
        let pts = [
            Vector3::new(6.0, 8.0, 5.0),  // on the cylinder: inside
            Vector3::new(6.0, 8.1, 5.0),  // outside radius
            Vector3::new(0.0, 0.0, 1.0),  // too low
            Vector3::new(0.0, 0.0, 21.0), // too high
            Vector3::new(f64::NAN, 0.0, 5.0),
        ];
        assert_eq!(f.count_outside(pts), 3);
    }

    #[test]
    fn band_rejects_bad_parameters() {
        assert_eq!(
            Band::new(vec![], 1.0, 4, (0.0, 1.0), (0.0, 1.0)).err(),
            Some(BandError::NoStations)
        );
    }
}
