//! Building the typed [`Mission`] from the raw schema, every field checked (contour and map
//! are in `geometry`).

use std::collections::HashMap;

use nalgebra::Vector3;

use super::geometry::{build_contour, build_map};
use super::issues::*;
use super::raw::*;
use super::*;

pub(super) fn build(raw: RawMission, is: &mut Issues) -> Option<Mission> {
    if raw.name.trim().is_empty() {
        is.push("name", "must not be empty");
    }
    let origin = build_origin(&raw.origin, is);
    let contour = build_contour(&raw.contour, is);
    let steps = raw.contour.steps.map_or(Some(60), |s| {
        let before = is.len();
        is.int("contour.steps", s, 2, MAX_STEPS);
        (is.len() == before).then_some(s as usize)
    });
    let closed = contour.as_ref().map(Contour::is_closed);
    let cycle = match (steps, closed) {
        (Some(s), Some(c)) => Some(cycle_len(s, c)),
        _ => None,
    };
    let map = build_map(&raw.map, cycle, is);
    let timing = build_timing(&raw.timing, is);
    let stream = build_stream(&raw.stream, is);
    let safety = build_safety(&raw.safety, is);
    let base = map.as_ref().map_or(DEFAULT_INITIAL, |m| m.1);
    let vehicles = build_vehicles(&raw.vehicle, &origin, base, cycle, closed, is);
    let keepouts = super::keepouts::build_keepouts(&raw.keepout, &vehicles, is);
    let (map, _) = map?;
    // Bound the work the planner (and so `check`) does for the whole fleet.
    let n = vehicles.len().max(1) as u64;
    if n * map.waypoints as u64 > MAX_FLEET_WAYPOINTS {
        is.push(
            "map.waypoints",
            format!(
                "{} waypoints × {n} vehicles is more than the {MAX_FLEET_WAYPOINTS} a fleet may plan",
                map.waypoints
            ),
        );
    }
    if n * map.transient > MAX_FLEET_TRANSIENT {
        is.push(
            "map.transient",
            format!(
                "{} iterates × {n} vehicles is more than the {MAX_FLEET_TRANSIENT} a fleet may iterate",
                map.transient
            ),
        );
    }
    Some(Mission {
        name: raw.name,
        description: raw.description,
        origin: origin?,
        contour: contour?,
        steps: steps?,
        map,
        timing: timing?,
        stream: stream?,
        safety: safety?,
        vehicles,
        key_file: raw.map.key_file,
        keepouts,
        reach: Vec::new(),
    })
}

fn build_origin(o: &RawOrigin, is: &mut Issues) -> Option<Origin> {
    match o.frame {
        Frame::Local => {
            for (name, v) in [("lat", &o.lat), ("lon", &o.lon), ("alt", &o.alt)] {
                is.unused(
                    &format!("origin.{name}"),
                    v,
                    "with origin.frame = \"local\"",
                );
            }
            Some(Origin::Local)
        }
        Frame::Global => {
            let before = is.len();
            let mut get = |name: &str, v: Option<f64>, lo: f64, hi: f64, unit: &str| {
                let path = format!("origin.{name}");
                match v {
                    None => {
                        is.push(path, "is required with origin.frame = \"global\"");
                        0.0
                    }
                    Some(v) => is.range(&path, v, Bound::Closed(lo), Bound::Closed(hi), unit),
                }
            };
            let lat = get("lat", o.lat, -90.0, 90.0, "deg");
            let lon = get("lon", o.lon, -180.0, 180.0, "deg");
            let alt = get("alt", o.alt, -500.0, 10_000.0, "m");
            (is.len() == before).then_some(Origin::Global(GeoPoint {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
            }))
        }
    }
}

fn build_timing(t: &RawTiming, is: &mut Issues) -> Option<TimingSpec> {
    let before = is.len();
    let segment_duration = is.field(&TIMING_SEGMENT_DURATION, t.segment_duration);
    let cruise = is.field(&TIMING_CRUISE_SPEED, t.cruise_speed);
    let max_speed = is.field(
        &TIMING_MAX_SPEED,
        Some(t.max_speed.unwrap_or(8.0_f64.max(cruise))),
    );
    let max_accel = is.field(&TIMING_MAX_ACCEL, t.max_accel);
    if is.len() == before && cruise > max_speed {
        is.push(
            "timing.cruise_speed",
            format!("must be <= timing.max_speed ({max_speed} m/s), got {cruise} m/s"),
        );
    }
    let schedule = match t.schedule.unwrap_or_default() {
        RawSchedule::Bounce => {
            for (path, v) in [
                ("timing.schedule_min_pace", &t.schedule_min_pace),
                ("timing.schedule_max_pace", &t.schedule_max_pace),
                ("timing.schedule_period", &t.schedule_period),
            ] {
                is.unused(path, v, "with timing.schedule = \"bounce\"");
            }
            Schedule::Bounce
        }
        RawSchedule::Chaotic => {
            let min_pace = is.field(&TIMING_SCHEDULE_MIN_PACE, t.schedule_min_pace);
            let max_pace = is.field(&TIMING_SCHEDULE_MAX_PACE, t.schedule_max_pace);
            if max_pace - min_pace < 0.1 {
                is.push(
                    "timing.schedule_max_pace",
                    format!(
                        "must be at least 0.1 above timing.schedule_min_pace ({min_pace}), got {max_pace}"
                    ),
                );
            }
            Schedule::Chaotic {
                min_pace,
                max_pace,
                period: is.field(&TIMING_SCHEDULE_PERIOD, t.schedule_period),
            }
        }
    };
    (is.len() == before).then_some(TimingSpec {
        mode: t.mode.unwrap_or(TimingMode::Smooth),
        segment_duration,
        schedule,
        limits: Limits {
            cruise_speed: cruise,
            max_speed,
            max_accel,
        },
    })
}

fn build_stream(s: &RawStream, is: &mut Issues) -> Option<StreamSpec> {
    let before = is.len();
    let rate_hz = is.field(&STREAM_RATE_HZ, s.rate_hz);
    let yaw = match s.yaw.unwrap_or_default() {
        RawYaw::FaceAxis | RawYaw::AlongTrack if s.fixed_yaw_deg.is_some() => {
            is.push(
                "stream.fixed_yaw_deg",
                "is only used with stream.yaw = \"fixed\"",
            );
            YawMode::FaceAxis
        }
        RawYaw::FaceAxis => YawMode::FaceAxis,
        RawYaw::AlongTrack => YawMode::AlongTrack,
        RawYaw::Fixed => {
            let deg = is.field(&STREAM_FIXED_YAW_DEG, s.fixed_yaw_deg);
            YawMode::Fixed(deg.to_radians())
        }
    };
    (is.len() == before).then_some(StreamSpec { rate_hz, yaw })
}

fn build_safety(s: &RawSafety, is: &mut Issues) -> Option<Safety> {
    let before = is.len();
    let min_separation = is.field(&SAFETY_MIN_SEPARATION, s.min_separation);
    let timing_slip = is.field(&SAFETY_TIMING_SLIP, s.timing_slip);
    let max_radius = is.field(&SAFETY_MAX_RADIUS, s.max_radius);
    let min_alt = is.field(&SAFETY_MIN_ALT, s.min_alt);
    let max_alt = is.field(&SAFETY_MAX_ALT, s.max_alt);
    let alt_ok = is.len() == before;
    if alt_ok && min_alt >= max_alt {
        is.push(
            "safety.max_alt",
            format!("must be > safety.min_alt ({min_alt} m), got {max_alt} m"),
        );
    }
    let max_tracking_error = is.field(&SAFETY_MAX_TRACKING_ERROR, s.max_tracking_error);
    let link_timeout = is.field(&SAFETY_LINK_TIMEOUT, s.link_timeout);
    let takeoff = s.takeoff.unwrap_or(false);
    let takeoff_alt = is.field(&SAFETY_TAKEOFF_ALT, s.takeoff_alt);
    if alt_ok && takeoff_alt.is_finite() && takeoff_alt > max_alt {
        is.push(
            "safety.takeoff_alt",
            format!("must be <= safety.max_alt ({max_alt} m), got {takeoff_alt} m"),
        );
    }
    (is.len() == before).then_some(Safety {
        min_separation,
        separation_policy: s.separation_policy.unwrap_or(SeparationPolicy::Refuse),
        timing_slip,
        max_radius,
        min_alt,
        max_alt,
        max_tracking_error,
        link_timeout,
        end_action: s.end_action.unwrap_or(EndAction::Hold),
        takeoff,
        takeoff_alt,
    })
}

fn build_vehicles(
    raw: &[RawVehicle],
    origin: &Option<Origin>,
    base: State,
    cycle: Option<usize>,
    closed: Option<bool>,
    is: &mut Issues,
) -> Vec<VehicleSpec> {
    if raw.is_empty() {
        is.push("vehicle", "the mission needs at least one [[vehicle]]");
    }
    let n = raw.len();
    // One id per mission, whatever the links: the daemon drives one machine per system id
    // (and `run` refuses a second one), so vehicles on two links must differ too.
    let mut seen: HashMap<i64, usize> = HashMap::new();
    let mut out = Vec::with_capacity(n);
    for (i, v) in raw.iter().enumerate() {
        let p = |f: &str| format!("vehicle[{i}].{f}");
        let before = is.len();
        is.int(&p("id"), v.id, 1, 255);
        if let Some(first) = seen.insert(v.id, i) {
            let links = if v.link.is_some() {
                " (system ids must differ across links too)"
            } else {
                ""
            };
            is.push(
                p("id"),
                format!(
                    "duplicate vehicle id {} (also vehicle[{first}]){links}",
                    v.id
                ),
            );
        }
        let initial = match &v.initial {
            Some(x) => is.vector::<2>(&p("initial"), x).unwrap_or(base),
            None => [
                base[0] + INITIAL_STEP * i as f64,
                base[1] + INITIAL_STEP * i as f64,
            ],
        };
        let phase = match (v.phase, cycle) {
            (Some(ph), Some(c)) => is.int(&p("phase"), ph, 0, c as i64 - 1) as usize,
            (Some(ph), None) => ph.max(0) as usize,
            // Spread along the contour, all starting in the same direction: on an open
            // contour phases k and cycle−k share a station, so spread over the stations.
            (None, Some(c)) => {
                let span = if closed == Some(true) { c } else { c / 2 };
                (i * span + n / 2) / n.max(1) % c.max(1)
            }
            (None, None) => 0,
        };
        let home = match (origin, &v.home) {
            (Some(Origin::Local), None) => {
                is.push(
                    p("home"),
                    "is required with origin.frame = \"local\" (the vehicle's home in mission ENU metres)",
                );
                None
            }
            (Some(Origin::Global { .. }), Some(_)) => {
                is.push(
                    p("home"),
                    "is not used with origin.frame = \"global\" (the vehicle's reported home is)",
                );
                None
            }
            (_, Some(h)) => is.vector::<3>(&p("home"), h).map(Vector3::from),
            (_, None) => None,
        };
        if let Some(link) = &v.link {
            if link.trim().is_empty() {
                is.push(p("link"), "must not be empty");
            }
        }
        let priority = v
            .priority
            .map_or(0, |x| is.int(&p("priority"), x, 0, 255) as u8);
        if is.len() == before {
            out.push(VehicleSpec {
                id: VehicleId(v.id as u8),
                initial,
                phase,
                home,
                link: v.link.clone(),
                priority,
            });
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
