//! The contour and the chaotic map of a mission, built from the raw schema and checked.

use nalgebra::Vector3;

use super::issues::*;
use super::raw::*;
use super::*;
use crate::chaos::{Henon, Lozi, MapKind, Ndmh};

pub(super) fn build_contour(c: &RawContour, is: &mut Issues) -> Option<Contour> {
    let before = is.len();
    let kind = match c.kind {
        ContourKind::Helix => "helix",
        ContourKind::Circle => "circle",
        ContourKind::Ellipse => "ellipse",
        ContourKind::Polyline => "polyline",
    };
    check_unused_contour_fields(c, kind, is);
    let contour = match c.kind {
        ContourKind::Helix => build_helix(c, kind, is),
        ContourKind::Circle => {
            let radius = required(kind, "radius", c.radius, is);
            if c.radius.is_some() {
                is.positive("contour.radius", radius, MAX_LENGTH, "m");
            }
            let z = is.field(&CONTOUR_Z, c.z);
            Contour::Circle { radius, z }
        }
        ContourKind::Ellipse => {
            let a = required(kind, "a", c.a, is);
            let b = required(kind, "b", c.b, is);
            if c.a.is_some() {
                is.positive("contour.a", a, MAX_LENGTH, "m");
            }
            if c.b.is_some() {
                is.positive("contour.b", b, MAX_LENGTH, "m");
            }
            let z = is.field(&CONTOUR_Z, c.z);
            Contour::Ellipse { a, b, z }
        }
        ContourKind::Polyline => build_polyline(c, is),
    };
    if is.len() == before {
        // Backstop: the contour module's own checks (e.g. a length that overflows).
        if let Err(e) = contour.validate() {
            is.push("contour", e.to_string());
        }
    }
    (is.len() == before).then_some(contour)
}

/// A number the contour kind needs (NaN, with an issue, when it is missing).
fn required(kind: &str, name: &str, v: Option<f64>, is: &mut Issues) -> f64 {
    match v {
        Some(v) => v,
        None => {
            is.push(
                format!("contour.{name}"),
                format!("is required for contour.kind = \"{kind}\""),
            );
            f64::NAN
        }
    }
}

/// The numbers each contour kind uses; the others must be absent.
fn check_unused_contour_fields(c: &RawContour, kind: &str, is: &mut Issues) {
    let why = format!("by contour.kind = \"{kind}\"");
    let uses: &[&str] = match c.kind {
        ContourKind::Helix => &["r0", "growth", "pitch", "turns", "z0"],
        ContourKind::Circle => &["radius", "z"],
        ContourKind::Ellipse => &["a", "b", "z"],
        ContourKind::Polyline => &[],
    };
    let numbers = [
        ("r0", &c.r0),
        ("growth", &c.growth),
        ("pitch", &c.pitch),
        ("turns", &c.turns),
        ("z0", &c.z0),
        ("radius", &c.radius),
        ("z", &c.z),
        ("a", &c.a),
        ("b", &c.b),
    ];
    for (n, v) in numbers.into_iter().filter(|(n, _)| !uses.contains(n)) {
        is.unused(&format!("contour.{n}"), v, &why);
    }
    if !matches!(c.kind, ContourKind::Polyline) {
        is.unused("contour.points", &c.points, &why);
        is.unused("contour.closed", &c.closed, &why);
    }
}

fn build_helix(c: &RawContour, kind: &str, is: &mut Issues) -> Contour {
    let r0 = required(kind, "r0", c.r0, is);
    let pitch = required(kind, "pitch", c.pitch, is);
    let turns = required(kind, "turns", c.turns, is);
    let n = is.len();
    if c.r0.is_some() {
        is.positive("contour.r0", r0, MAX_LENGTH, "m");
    }
    let growth = is.field(&CONTOUR_GROWTH, c.growth);
    if c.pitch.is_some() {
        is.range(
            "contour.pitch",
            pitch,
            Bound::Closed(-MAX_LENGTH),
            Bound::Closed(MAX_LENGTH),
            "m/turn",
        );
    }
    if c.turns.is_some() {
        is.positive("contour.turns", turns, 1000.0, "turns");
    }
    let z0 = is.field(&CONTOUR_Z0, c.z0);
    if is.len() == n && c.r0.is_some() && c.turns.is_some() {
        let r_end = r0 + growth * std::f64::consts::TAU * turns;
        if r_end <= 0.0 {
            is.push(
                "contour.growth",
                format!("the helix radius must stay > 0 m: r0 + growth·2π·turns = {r_end:.3} m"),
            );
        }
    }
    Contour::Helix {
        r0,
        growth,
        pitch,
        turns,
        z0,
    }
}

fn build_polyline(c: &RawContour, is: &mut Issues) -> Contour {
    let closed = c.closed.unwrap_or(false);
    let mut points: Vec<Vector3<f64>> = Vec::new();
    match &c.points {
        None => is.push(
            "contour.points",
            "is required for contour.kind = \"polyline\"",
        ),
        Some(ps) => {
            let need = if closed { 3 } else { 2 };
            if ps.len() < need {
                is.push(
                    "contour.points",
                    format!(
                        "needs at least {need} points for a{} polyline, got {}",
                        if closed { " closed" } else { "n open" },
                        ps.len()
                    ),
                );
            }
            for (i, p) in ps.iter().enumerate() {
                if let Some(v) = is.vector::<3>(&format!("contour.points[{i}]"), p) {
                    let v = Vector3::from(v);
                    if let Some(prev) = points.last() {
                        if (v - prev).norm() < 1e-6 {
                            is.push(format!("contour.points[{i}]"), "repeats the previous point");
                        }
                    }
                    points.push(v);
                }
            }
        }
    }
    Contour::Polyline { points, closed }
}

/// Returns the map spec and the base initial condition.
pub(super) fn build_map(
    m: &RawMap,
    cycle: Option<usize>,
    is: &mut Issues,
) -> Option<(MapSpec, State)> {
    let before = is.len();
    let get = |v: Option<f64>, default: f64, name: &str, is: &mut Issues| -> f64 {
        let v = v.unwrap_or(default);
        is.finite(&format!("map.{name}"), v)
    };
    let kind = match m.kind {
        RawMapKind::Ndmh => {
            let why = "by map.kind = \"ndmh\"";
            is.unused("map.a", &m.a, why);
            is.unused("map.b", &m.b, why);
            let def = Ndmh::default();
            MapKind::Ndmh(Ndmh {
                c: get(m.c, def.c, "c", is),
                u: get(m.u, def.u, "u", is),
                k: get(m.k, def.k, "k", is),
                r: get(m.r, def.r, "r", is),
                d: get(m.d, def.d, "d", is),
            })
        }
        RawMapKind::Henon | RawMapKind::Lozi => {
            let why = if m.kind == RawMapKind::Henon {
                "by map.kind = \"henon\""
            } else {
                "by map.kind = \"lozi\""
            };
            for (n, v) in [
                ("c", &m.c),
                ("u", &m.u),
                ("k", &m.k),
                ("r", &m.r),
                ("d", &m.d),
            ] {
                is.unused(&format!("map.{n}"), v, why);
            }
            if m.kind == RawMapKind::Henon {
                let def = Henon::default();
                MapKind::Henon(Henon {
                    a: get(m.a, def.a, "a", is),
                    b: get(m.b, def.b, "b", is),
                })
            } else {
                let def = Lozi::default();
                MapKind::Lozi(Lozi {
                    a: get(m.a, def.a, "a", is),
                    b: get(m.b, def.b, "b", is),
                })
            }
        }
    };
    let initial = match &m.initial {
        None => Some(DEFAULT_INITIAL),
        Some(v) => is.vector::<2>("map.initial", v),
    };
    let scale = is.field(&MAP_SCALE, m.scale);
    let transient = is.int(
        "map.transient",
        m.transient.unwrap_or(DEFAULT_TRANSIENT as i64),
        1,
        MAX_TRANSIENT,
    );
    let cycles = build_cycles(m, cycle, is);
    let waypoints = match (m.waypoints, cycle) {
        (Some(w), _) => is.int("map.waypoints", w, 2, MAX_WAYPOINTS) as usize,
        // One full cycle, ending where it started.
        (None, Some(c)) => c + 1,
        (None, None) => 2,
    };
    let max_duration = m.max_duration.map(|d| is.field(&MAP_MAX_DURATION, Some(d)));
    if max_duration.is_some() && !cycles.searched() {
        is.push(
            "map.max_duration",
            "needs map.cycles (a count or \"endless\"): without cycles the plan's own length ends the patrol",
        );
    }
    for (path, set) in [
        ("map.key_file", m.key_file.is_some()),
        ("map.rekey", m.rekey.is_some()),
    ] {
        if set && !cycles.searched() {
            is.push(
                path,
                "needs map.cycles (a count or \"endless\"): the keyed states are chosen cycle by cycle",
            );
        }
    }
    if m.key_file.as_deref().is_some_and(|f| f.trim().is_empty()) {
        is.push(
            "map.key_file",
            "is empty: the path of a file holding the plan key",
        );
    }
    let search_seed = m
        .search_seed
        .map_or(0, |s| is.int("map.search_seed", s, 0, i64::MAX) as u64);
    let bound = is.field(&MAP_BOUND, m.bound);
    (is.len() == before).then_some((
        MapSpec {
            kind,
            scale,
            transient: transient as u64,
            waypoints,
            bound,
            cycles,
            max_duration,
            search_seed,
            key: None,
            rekey: m.rekey.unwrap_or_default(),
        },
        initial?,
    ))
}

/// `map.cycles`: a count or "endless", exclusive with `map.waypoints` (a cycle's waypoints
/// follow from the contour).
fn build_cycles(m: &RawMap, cycle: Option<usize>, is: &mut Issues) -> Cycles {
    let Some(raw) = &m.cycles else {
        return Cycles::Single;
    };
    if m.waypoints.is_some() {
        is.push(
            "map.waypoints",
            "cannot be given with map.cycles: a cycle is one bounce cycle of the contour's stations",
        );
    }
    if cycle.is_none() {
        is.push("map.cycles", "needs a contour with at least 2 stations");
    }
    match raw {
        RawCycles::Count(n) => Cycles::Count(is.int("map.cycles", *n, 1, MAX_CYCLES) as usize),
        RawCycles::Word(w) if w == "endless" => Cycles::Endless,
        RawCycles::Word(w) => {
            is.push(
                "map.cycles",
                format!("must be a whole number of cycles or \"endless\" (got \"{w}\")"),
            );
            Cycles::Single
        }
    }
}
