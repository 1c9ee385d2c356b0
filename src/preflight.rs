//! Preflight: the checks of a mission that need its plan — the map's divergence, the geofence
//! (homes, stations, the planned trajectory) and the fleet's separation — and the
//! [`Validated`] result that `check`, `plan` and `run` accept. `mission` owns the schema and
//! the field checks and knows nothing of planning; this module sits above both.

use nalgebra::Vector3;

pub mod deconflict;

use crate::chaos::{Henon, Lozi, MapKind, Ndmh};
use crate::contour::Station;
use crate::mission::{self, Issues, Mission, MissionErrors, MissionIssue, SeparationPolicy};
use crate::plan::cycles::{CycleError, CyclePlanner, CycleReport};
use crate::plan::{self, Plan, PlanError, SeparationReport, SlipReport};

/// Cycles `check` plans of an endless mission unless told (`check --cycles N`).
pub const DEFAULT_CHECK_CYCLES: usize = 3;

/// A mission that passed every check, with its plans and any warnings (policy `warn`).
#[derive(Clone, Debug)]
pub struct Validated {
    pub mission: Mission,
    pub plans: Vec<Plan>,
    pub separation: Option<SeparationReport>,
    /// The closest approach with every plan clock ±`safety.timing_slip` off (`None` with one
    /// vehicle or no slip).
    pub slip: Option<SlipReport>,
    pub warnings: Vec<MissionIssue>,
    /// A mission of `map.cycles`: what the search did per cycle, and the search itself, to
    /// plan further cycles of an endless patrol in flight.
    pub cycles: Option<Cycled>,
    /// The chaotic schedule (`timing.schedule = "chaotic"`), checked against max_accel.
    pub warp: Option<crate::timing::warp::Warp>,
}

/// The cycles planned by [`validate`] and the search that planned them.
#[derive(Clone, Debug)]
pub struct Cycled {
    pub reports: Vec<CycleReport>,
    pub planner: CyclePlanner,
}

/// Parses, validates and plans a mission; returns every problem found.
///
/// Problems of the file's syntax or types (toml stops at the first) are one issue; range and
/// consistency problems are all collected; plan-level checks (divergence, geofence, separation)
/// run only once the fields they depend on are valid.
pub fn validate(src: &str) -> Result<Validated, MissionErrors> {
    validate_mission(mission::parse(src)?)
}

/// [`validate`] planning `cycles` cycles of a mission of `map.cycles` (at most its count;
/// `None`: all of a count, [`DEFAULT_CHECK_CYCLES`] of an endless patrol).
pub fn validate_cycles(src: &str, cycles: Option<usize>) -> Result<Validated, MissionErrors> {
    validate_mission_cycles(mission::parse(src)?, cycles)
}

/// The plan-level checks of [`validate`] on a parsed mission (e.g. one whose vehicles were
/// changed by [`deconflict`]).
pub fn validate_mission(mission: Mission) -> Result<Validated, MissionErrors> {
    validate_mission_cycles(mission, None)
}

/// [`validate_mission`] with [`validate_cycles`]'s count of cycles.
pub fn validate_mission_cycles(
    mut mission: Mission,
    cycles: Option<usize>,
) -> Result<Validated, MissionErrors> {
    let mut is = Issues::default();
    match plan::keepout::adapt(&mission) {
        Ok(reach) => mission.reach = reach,
        Err(e) => {
            is.push("keepout", e.to_string());
            return Err(MissionErrors { issues: is.0 });
        }
    }
    check_links(&mission, &mut is);
    if cycles.is_some() && !mission.map.cycles.searched() {
        is.push(
            "map.cycles",
            "is not set: --cycles needs a mission of cycles (map.cycles = N or \"endless\")",
        );
    }
    let mut warnings = Vec::new();
    let mut cycled = None;
    let (plans, separation) = check_plan(&mission, cycles, &mut cycled, &mut is, &mut warnings);
    if is.len() > 0 {
        return Err(MissionErrors { issues: is.0 });
    }
    let warp = check_schedule(&mission, &plans)?;
    // A schedule clock off by δ reads plans up to |g|·δ apart: at its fastest pace (or
    // fastest reversal) the slip in plan time is that much larger.
    let stretch = warp
        .as_ref()
        .map_or(1.0, |w| w.max_pace().max(-w.min_pace()).max(1.0));
    let slip = check_slip(&mission, &plans, stretch, &mut warnings);
    Ok(Validated {
        mission,
        plans,
        separation,
        slip,
        warnings,
        cycles: cycled,
        warp,
    })
}

/// The chaotic schedule of a mission that has one, checked against max_speed and max_accel:
/// read at plan time W(σ), the plan's velocity becomes v·g and its acceleration a·g² + v·g'
/// (g = W', g' = d g / d σ), sampled every 0.1 schedule s until every plan has ended. The
/// knots are drawn within these bounds already (`plan::schedule`); this catches the one
/// fallback that may not be (a knot no candidate fitted) and a schedule built otherwise.
fn check_schedule(
    m: &Mission,
    plans: &[Plan],
) -> Result<Option<crate::timing::warp::Warp>, MissionErrors> {
    let plan_s = plans.iter().map(Plan::duration).fold(0.0, f64::max);
    let horizon = plan::schedule::horizon(m, plan_s);
    let fail = |message: String| MissionErrors {
        issues: vec![MissionIssue {
            path: "timing.schedule".into(),
            message,
        }],
    };
    let Some(w) = plan::schedule::warp_of(m, plans, horizon)
        .map_err(|e| fail(format!("the schedule's orbit diverged: {e}")))?
    else {
        return Ok(None);
    };
    let limits = m.timing.limits;
    let steps = (w.reach(plan_s) / 0.1).ceil() as usize;
    // The largest acceleration and speed: (value, vehicle, σ) each.
    let (mut acc_worst, mut speed_worst) = ((0.0_f64, 0, 0.0), (0.0_f64, 0, 0.0));
    for (i, p) in plans.iter().enumerate() {
        for k in 0..=steps {
            let sigma = k as f64 * 0.1;
            let t = w.plan_time(sigma);
            if t > p.duration() {
                continue;
            }
            let s = p.kinematics(t);
            let (g, dg) = w.pace(sigma);
            let acc = (s.acc * (g * g) + s.vel * dg).norm();
            let speed = s.vel.norm() * g.abs();
            if acc > acc_worst.0 {
                acc_worst = (acc, i, sigma);
            }
            if speed > speed_worst.0 {
                speed_worst = (speed, i, sigma);
            }
        }
    }
    // The plans' own timing keeps its limits up to its spline's rounding: the same 2 % here.
    let (acc, i, sigma) = acc_worst;
    if acc > limits.max_accel * plan::schedule::LIMIT_ROUNDING {
        let id = m.vehicles[i].id;
        return Err(fail(format!(
            "the chaotic pace brings vehicle {id} to {acc:.2} m/s² at schedule time {sigma:.1} s, above max_accel = {} m/s²: raise schedule_period or narrow schedule_min_pace..schedule_max_pace",
            limits.max_accel
        )));
    }
    let (speed, i, sigma) = speed_worst;
    if speed > limits.max_speed * plan::schedule::LIMIT_ROUNDING {
        let id = m.vehicles[i].id;
        return Err(fail(format!(
            "the chaotic pace brings vehicle {id} to {speed:.2} m/s at schedule time {sigma:.1} s, above max_speed = {} m/s: lower schedule_max_pace",
            limits.max_speed
        )));
    }
    Ok(Some(w))
}

/// How many cycles to plan: `asked` (at most the mission's count), else all of a count and
/// [`DEFAULT_CHECK_CYCLES`] of an endless patrol.
fn cycles_to_plan(m: &Mission, asked: Option<usize>) -> usize {
    match (m.map.cycles, asked) {
        (mission::Cycles::Count(n), Some(a)) => a.clamp(1, n),
        (mission::Cycles::Count(n), None) => n,
        (mission::Cycles::Endless, Some(a)) => a.max(1),
        (mission::Cycles::Endless, None) => DEFAULT_CHECK_CYCLES,
        (mission::Cycles::Single, _) => 1,
    }
}

/// The plans of a mission of cycles, by the search; its failures as issues.
fn plan_cycles(m: &Mission, asked: Option<usize>, is: &mut Issues) -> Option<(Vec<Plan>, Cycled)> {
    let mut planner = match CyclePlanner::new(m) {
        Ok(p) => p,
        Err(e) => {
            is.push("contour", e.to_string());
            return None;
        }
    };
    let mut reports = Vec::new();
    for _ in 0..cycles_to_plan(m, asked) {
        match planner.next_cycle() {
            Ok(r) => reports.push(r),
            Err(CycleError::Plan(e)) => {
                let i = match &e {
                    PlanError::Diverged { index, .. } => *index,
                    _ => 0,
                };
                is.push(plan_error_path(m, i, &e), e.to_string());
                return None;
            }
            Err(e) => {
                is.push("map.cycles", e.to_string());
                return None;
            }
        }
    }
    Some((planner.plans(), Cycled { reports, planner }))
}

/// Every vehicle `link` must be an endpoint `run` can open: `check` fails what `run` would
/// refuse (the endpoint grammar is [`crate::link::parse_endpoint`]'s).
fn check_links(m: &Mission, is: &mut Issues) {
    for (i, v) in m.vehicles.iter().enumerate() {
        if let Some(l) = &v.link {
            if let Err(e) = crate::link::parse_endpoint(l) {
                is.push(format!("vehicle[{i}].link"), e.to_string());
            }
        }
    }
}

/// Plans the mission and checks what needs the plan: divergence, geofence, separation.
fn check_plan(
    m: &Mission,
    cycles: Option<usize>,
    cycled: &mut Option<Cycled>,
    is: &mut Issues,
    warnings: &mut Vec<MissionIssue>,
) -> (Vec<Plan>, Option<SeparationReport>) {
    let stations = match m.stations() {
        Ok(s) => s,
        Err(e) => {
            is.push("contour", format!("cannot place stations: {e}"));
            return (Vec::new(), None);
        }
    };
    check_homes_in_fence(m, is);
    let before = is.len();
    check_stations_in_fence(m, &stations, is);
    let mut plans = Vec::with_capacity(m.vehicles.len());
    if !m.map.cycles.searched() {
        for (i, r) in plan::plan_each(m, &stations).into_iter().enumerate() {
            match r {
                Ok(p) => plans.push(p),
                Err(e) => {
                    is.push(plan_error_path(m, i, &e), e.to_string());
                }
            }
        }
    } else if is.len() == before {
        if let Some((p, c)) = plan_cycles(m, cycles, is) {
            plans = p;
            *cycled = Some(c);
        }
    }
    if plans.len() != m.vehicles.len() {
        return (plans, None);
    }
    if is.len() > before {
        // The stations are already outside the fence: no point repeating it per waypoint.
        return (plans, None);
    }
    for p in &plans {
        check_plan_in_fence(m, p, is);
    }
    let report = plan::separation(&plans, separation_dt(m));
    if let Some(r) = &report {
        if r.min_distance < m.safety.min_separation {
            let (a, b) = (&m.vehicles[r.a], &m.vehicles[r.b]);
            let issue = MissionIssue {
                path: "safety.min_separation".into(),
                message: format!(
                    "vehicles {} (vehicle[{}]) and {} (vehicle[{}]) come {:.2} m apart at t = {:.2} s, below the minimum of {} m",
                    a.id, r.a, b.id, r.b, r.min_distance, r.t, m.safety.min_separation
                ),
            };
            match m.safety.separation_policy {
                SeparationPolicy::Refuse => is.0.push(issue),
                SeparationPolicy::Warn => {
                    tracing::warn!(path = %issue.path, "{}", issue.message);
                    warnings.push(issue);
                }
            }
        }
    }
    (plans, report)
}

/// The slip margin, and a warning when it is below `min_separation`. A warning whatever the
/// `separation_policy`: the plan itself keeps the separation (that is what the policy
/// enforces); the margin says how much start-time error and lateness in flight it tolerates
/// before the daemon's in-flight guard has to step in, which is the operator's call.
///
/// `stretch`: plan seconds per second of clock error (a chaotic schedule's fastest pace).
fn check_slip(
    m: &Mission,
    plans: &[Plan],
    stretch: f64,
    warnings: &mut Vec<MissionIssue>,
) -> Option<SlipReport> {
    let slip = m.safety.timing_slip * stretch;
    if slip <= 0.0 {
        return None;
    }
    let r = plan::slip_margin(plans, separation_dt(m), slip)?;
    if r.min_distance < m.safety.min_separation {
        let (a, b) = (&m.vehicles[r.a], &m.vehicles[r.b]);
        let issue = MissionIssue {
            path: "safety.timing_slip".into(),
            message: format!(
                "with plan clocks up to ±{slip} s off, vehicles {} (vehicle[{}]) at t = {:.2} s and {} (vehicle[{}]) at t = {:.2} s come {:.2} m apart, below the minimum of {} m (`hyperpatrol plan --deconflict` searches phases and initial states for more)",
                a.id, r.a, r.t_a, b.id, r.b, r.t_b, r.min_distance, m.safety.min_separation
            ),
        };
        tracing::warn!(path = %issue.path, "{}", issue.message);
        warnings.push(issue);
    }
    Some(r)
}

pub use crate::plan::separation_dt;

/// Names the field an operator should change for a planning error.
fn plan_error_path(m: &Mission, i: usize, e: &PlanError) -> String {
    match e {
        PlanError::Diverged { .. } => {
            let changed = changed_map_params(&m.map.kind);
            match changed.first() {
                Some(name) => format!("map.{name}"),
                None => format!("vehicle[{i}].initial"),
            }
        }
        PlanError::Timing { .. } => "timing".into(),
        PlanError::Contour(_) => "contour".into(),
    }
}

/// Map parameters that differ from the paper's defaults (the likely cause of a divergence).
pub fn changed_map_params(kind: &MapKind) -> Vec<&'static str> {
    let mut out = Vec::new();
    let mut cmp = |name, v: f64, d: f64| {
        if v != d {
            out.push(name);
        }
    };
    match kind {
        MapKind::Ndmh(p) => {
            let d = Ndmh::default();
            cmp("u", p.u, d.u);
            cmp("c", p.c, d.c);
            cmp("k", p.k, d.k);
            cmp("r", p.r, d.r);
            cmp("d", p.d, d.d);
        }
        MapKind::Henon(p) => {
            let d = Henon::default();
            cmp("a", p.a, d.a);
            cmp("b", p.b, d.b);
        }
        MapKind::Lozi(p) => {
            let d = Lozi::default();
            cmp("a", p.a, d.a);
            cmp("b", p.b, d.b);
        }
    }
    out
}

fn horizontal_radius(p: &Vector3<f64>) -> f64 {
    p.x.hypot(p.y)
}

/// Fraction of `takeoff_alt` at which the daemon ends the take-off and may start the patrol
/// (`vehicle.rs`, `State::TakingOff`): the lowest height above home a start can see.
const TAKEOFF_DONE_FRACTION: f64 = 0.9;

/// With `takeoff = true` the daemon starts each vehicle where its take-off leaves it, straight
/// above its home, and refuses to start one outside the geofence (`SafetyLimits::contains` in
/// `vehicle.rs`: horizontal distance from the axis ≤ max_radius, min_alt ≤ z ≤ max_alt). The
/// same rule here, so that `check` fails what `run` could never start. Without take-off the
/// vehicle starts wherever the operator flew it, which no file tells.
fn check_homes_in_fence(m: &Mission, is: &mut Issues) {
    let s = &m.safety;
    if !s.takeoff {
        return;
    }
    for (i, v) in m.vehicles.iter().enumerate() {
        let Some(home) = v.home else { continue };
        let path = format!("vehicle[{i}].home");
        // The same expression as the daemon's fence test.
        let r = (home.x * home.x + home.y * home.y).sqrt();
        if r > s.max_radius {
            is.push(
                &path,
                format!(
                    "is {r:.2} m from the axis, outside the geofence radius {} m: the daemon \
                     starts a vehicle above its home only inside the fence",
                    s.max_radius
                ),
            );
        }
        let low = home.z + TAKEOFF_DONE_FRACTION * s.takeoff_alt;
        let high = home.z + s.takeoff_alt;
        if low < s.min_alt {
            is.push(
                &path,
                format!(
                    "take-off from z = {} m ends at z = {low:.2} m ({TAKEOFF_DONE_FRACTION} × \
                     takeoff_alt {} m up), below the geofence floor {} m",
                    home.z, s.takeoff_alt, s.min_alt
                ),
            );
        }
        if high > s.max_alt {
            is.push(
                &path,
                format!(
                    "take-off from z = {} m climbs to z = {high:.2} m (takeoff_alt {} m up), \
                     above the geofence ceiling {} m",
                    home.z, s.takeoff_alt, s.max_alt
                ),
            );
        }
    }
}

fn check_stations_in_fence(m: &Mission, stations: &[Station], is: &mut Issues) {
    let s = &m.safety;
    if let Some(st) = stations
        .iter()
        .find(|st| horizontal_radius(&st.position) > s.max_radius)
    {
        is.push(
            "safety.max_radius",
            format!(
                "contour station {} is {:.2} m from the axis, outside the geofence radius {} m",
                st.index,
                horizontal_radius(&st.position),
                s.max_radius
            ),
        );
    }
    if let Some(st) = stations.iter().find(|st| st.position.z < s.min_alt) {
        is.push(
            "safety.min_alt",
            format!(
                "contour station {} is at z = {:.2} m, below the geofence floor {} m",
                st.index, st.position.z, s.min_alt
            ),
        );
    }
    if let Some(st) = stations.iter().find(|st| st.position.z > s.max_alt) {
        is.push(
            "safety.max_alt",
            format!(
                "contour station {} is at z = {:.2} m, above the geofence ceiling {} m",
                st.index, st.position.z, s.max_alt
            ),
        );
    }
}

/// The planned trajectory (waypoints and the curve between them, sampled at the stream rate)
/// must stay inside the geofence: the daemon refuses setpoints outside it.
fn check_plan_in_fence(m: &Mission, p: &Plan, is: &mut Issues) {
    let s = &m.safety;
    let dt = 1.0 / m.stream.rate_hz;
    let n = (p.duration() / dt).ceil() as usize;
    let mut worst_r: Option<(f64, f64)> = None;
    let mut worst_lo: Option<(f64, f64)> = None;
    let mut worst_hi: Option<(f64, f64)> = None;
    let mut consider = |t: f64, pos: &Vector3<f64>| {
        let r = horizontal_radius(pos);
        if r > s.max_radius && worst_r.is_none_or(|(w, _)| r > w) {
            worst_r = Some((r, t));
        }
        if pos.z < s.min_alt && worst_lo.is_none_or(|(w, _)| pos.z < w) {
            worst_lo = Some((pos.z, t));
        }
        if pos.z > s.max_alt && worst_hi.is_none_or(|(w, _)| pos.z > w) {
            worst_hi = Some((pos.z, t));
        }
    };
    for (wp, t) in p.waypoints().zip(p.waypoint_times()) {
        consider(t, &wp.pos);
    }
    for k in 0..=n {
        let t = (k as f64 * dt).min(p.duration());
        consider(t, &p.kinematics(t).pos);
    }
    let who = format!("vehicle {}", p.vehicle_id);
    if let Some((r, t)) = worst_r {
        is.push(
            "safety.max_radius",
            format!(
                "{who} reaches {r:.2} m from the axis at t = {t:.2} s (contour ± scaled map band), outside the geofence radius {} m",
                s.max_radius
            ),
        );
    }
    if let Some((z, t)) = worst_lo {
        is.push(
            "safety.min_alt",
            format!(
                "{who} goes down to z = {z:.2} m at t = {t:.2} s, below the geofence floor {} m",
                s.min_alt
            ),
        );
    }
    if let Some((z, t)) = worst_hi {
        is.push(
            "safety.max_alt",
            format!(
                "{who} climbs to z = {z:.2} m at t = {t:.2} s, above the geofence ceiling {} m",
                s.max_alt
            ),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::mission::tests::MINIMAL;

    fn issues(src: &str) -> Vec<MissionIssue> {
        match validate(src) {
            Ok(_) => Vec::new(),
            Err(e) => e.issues,
        }
    }

    #[test]
    fn a_vehicle_link_must_be_an_endpoint() {
        let src = MINIMAL.replace("id = 1", "id = 1\nlink = \"udpp:127.0.0.1:5760\"");
        let is = issues(&src);
        assert_eq!(is.len(), 1, "{is:?}");
        assert_eq!(is[0].path, "vehicle[0].link");
        assert!(is[0].message.contains("udpp"), "{}", is[0].message);
        let src = MINIMAL.replace("id = 1", "id = 1\nlink = \"tcpout:127.0.0.1:5760\"");
        assert!(issues(&src).is_empty());
    }

    #[test]
    fn the_minimal_mission_plans() {
        let v = validate(MINIMAL).map_err(|e| e.to_string());
        assert_eq!(v.map(|v| v.plans.len()), Ok(1));
    }

    /// `run` takes off above each home and refuses a start outside the fence: `check` must
    /// fail the same homes, with the distance and the limit in the message.
    #[test]
    fn homes_must_be_inside_the_fence_when_the_daemon_takes_off() {
        let fenced = |safety: &str, home: &str| {
            MINIMAL.replace(
                "home = [0, -40, 0]",
                &format!("home = {home}\n[safety]\n{safety}"),
            )
        };
        let take_off = "takeoff = true\nmax_radius = 30.0\nmax_alt = 40.0";
        // 40 m from the axis, fence 30 m.
        let is = issues(&fenced(take_off, "[0, -40, 0]"));
        assert_eq!(is.len(), 1, "{is:?}");
        assert_eq!(is[0].path, "vehicle[0].home");
        assert!(
            is[0].message.contains("40.00 m") && is[0].message.contains("radius 30 m"),
            "{}",
            is[0].message
        );
        // On the fence itself is inside, as for the daemon (r <= max_radius).
        assert!(issues(&fenced(take_off, "[18, -24, 0]")).is_empty());
        // Take-off from 10 m down ends at 0.9 * 5 - 10 = -5.5 m, below the 2 m floor.
        let is = issues(&fenced(take_off, "[0, -20, -10]"));
        assert_eq!(is.len(), 1, "{is:?}");
        assert_eq!(is[0].path, "vehicle[0].home");
        assert!(
            is[0].message.contains("-5.50 m") && is[0].message.contains("floor 2 m"),
            "{}",
            is[0].message
        );
        // Take-off from a 38 m roof climbs to 43 m, above the 40 m ceiling.
        let is = issues(&fenced(take_off, "[0, -20, 38]"));
        assert_eq!(is.len(), 1, "{is:?}");
        assert!(is[0].message.contains("ceiling 40 m"), "{}", is[0].message);
        // Without take-off the vehicle starts wherever the operator flew it: no home rule.
        assert!(issues(&fenced("max_radius = 30.0", "[0, -40, 0]")).is_empty());
    }

    #[test]
    fn divergence_names_the_changed_parameter() {
        let src = MINIMAL
            .replace("scale = 1.0", "scale = 1.0\nu = 0.99")
            .replace("transient = 100", "transient = 49000");
        let is = issues(&src);
        assert_eq!(is.len(), 1, "{is:?}");
        assert_eq!(is[0].path, "map.u");
    }
}
