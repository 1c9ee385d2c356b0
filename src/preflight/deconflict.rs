//! `plan --deconflict`: a seeded local search over the vehicles' phases and initial map states
//! for the largest slip margin ([`crate::plan::slip_margin`]).
//!
//! Each iteration re-plans one vehicle with a new phase or initial state (a vehicle of the
//! worst pair, now and then any vehicle) and keeps it when that vehicle's own margin against
//! all the others grows: pairs without it are unchanged, so the fleet's margin never shrinks.
//! The change must also keep the vehicle inside the geofence and its closest approach on one
//! clock at or above `min_separation` + [`FLOWN_ALLOWANCE_M`] (or no worse than before, if it
//! already was not), so the result still passes `check` and keeps its separation when flown. Only the changed vehicle is sampled again: the others' window
//! boxes are kept ([`SlipIndex`]).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::mission::{Issues, Mission, VehicleSpec};
use crate::plan::separation::{Grid, SlipIndex};
use crate::plan::{self, plan_vehicle, Plan, PlanError, PlanInputs, SlipReport};

/// Budget and seed of a search.
#[derive(Clone, Copy, Debug)]
pub struct DeconflictOptions {
    /// Proposals tried (each re-plans one vehicle).
    pub iterations: usize,
    pub seed: u64,
}

/// What the search proposes.
#[derive(Clone, Debug)]
pub struct Deconflicted {
    /// The fleet with the proposed phases and initial states (ids, homes, links unchanged).
    pub vehicles: Vec<VehicleSpec>,
    /// Slip margin before and after (at the mission's `timing_slip`).
    pub before: SlipReport,
    pub after: SlipReport,
    /// Closest approach on one clock before and after, m.
    pub separation_before: f64,
    pub separation_after: f64,
    /// Proposals kept.
    pub accepted: usize,
}

/// Why the search could not run.
#[derive(Debug, thiserror::Error)]
pub enum DeconflictError {
    #[error("the mission has {0} vehicle(s): deconfliction needs at least two")]
    TooFewVehicles(usize),
    #[error("cannot plan the mission: {0}")]
    Plan(#[from] PlanError),
}

/// Half-width of the box of initial states tried around each vehicle's own, in steps of
/// 1 / [`INITIAL_STEPS_PER_UNIT`] map units: whole multiples print short and parse back to the
/// same number.
const INITIAL_SPREAD_STEPS: i64 = 500;
const INITIAL_STEPS_PER_UNIT: f64 = 10_000.0;
/// Share of proposals for a random vehicle instead of one of the worst pair (to get out of a
/// pair that cannot be improved alone).
const RANDOM_VEHICLE: f64 = 0.2;
/// A change whose slip margin grows by giving up one-clock separation below
/// `min_separation` + this would lose it flown.
pub use crate::plan::FLOWN_ALLOWANCE_M;

/// One vehicle's plan with its window boxes on the slip and one-clock grids.
struct Candidate {
    plan: Plan,
    slip_boxes: Vec<crate::plan::separation::Aabb>,
    zero_boxes: Vec<crate::plan::separation::Aabb>,
}

struct Search<'m> {
    m: &'m Mission,
    stations: Vec<crate::contour::Station>,
    plans: Vec<Plan>,
    slip: SlipIndex,
    zero: SlipIndex,
}

impl Search<'_> {
    fn candidate(&self, plan: Plan) -> Candidate {
        Candidate {
            slip_boxes: self.slip.boxes_of(&plan),
            zero_boxes: self.zero.boxes_of(&plan),
            plan,
        }
    }

    /// Vehicle `v`'s margin (slip grid) and closest approach (one clock) flying `c`.
    fn margins(&self, v: usize, c: &Candidate) -> (f64, f64) {
        let inf = f64::INFINITY;
        let slip = self
            .slip
            .margin_of(&self.plans, v, &c.plan, &c.slip_boxes, inf);
        let zero = self
            .zero
            .margin_of(&self.plans, v, &c.plan, &c.zero_boxes, inf);
        (
            slip.map_or(inf, |r| r.min_distance),
            zero.map_or(inf, |r| r.min_distance),
        )
    }

    /// The plan of vehicle `v` with `spec`'s phase and initial state, if it plans, fits the
    /// grids and stays in the geofence.
    fn plan_with(&self, v: usize, spec: &VehicleSpec) -> Option<Plan> {
        let mut inp = PlanInputs::for_vehicle(self.m, &self.stations, v);
        inp.phase = spec.phase;
        inp.initial = spec.initial;
        let plan = plan_vehicle(&inp).ok()?;
        if plan.duration() > self.slip.grid().t_end() {
            return None;
        }
        let mut is = Issues::default();
        super::check_plan_in_fence(self.m, &plan, &mut is);
        (is.len() == 0).then_some(plan)
    }

    fn fleet_margin(&self) -> Option<SlipReport> {
        plan::separation::margin_all(
            &self.plans,
            self.slip.grid(),
            plan::separation::Broad::Sweep,
        )
    }
}

/// Searches phases and initial states for the largest slip margin of a (parsed) mission.
/// Deterministic for a given mission, budget and seed.
pub fn deconflict(m: &Mission, opts: &DeconflictOptions) -> Result<Deconflicted, DeconflictError> {
    let n = m.vehicles.len();
    if n < 2 {
        return Err(DeconflictError::TooFewVehicles(n));
    }
    let stations = m.stations().map_err(PlanError::from)?;
    let plans = plan::plan_mission(m)?;
    let dt = super::separation_dt(m);
    let slip_s = m.safety.timing_slip;
    let report = |plans: &[Plan]| {
        let slip = plan::slip_margin(plans, dt, slip_s);
        let zero = plan::separation(plans, dt);
        (slip, zero.map_or(f64::INFINITY, |r| r.min_distance))
    };
    let (Some(before), separation_before) = report(&plans) else {
        return Err(DeconflictError::TooFewVehicles(n));
    };
    // Room for re-planned vehicles whose patrol takes longer.
    let t_end = 2.0 * plans.iter().map(Plan::duration).fold(0.0, f64::max);
    let slip_grid = Grid::with_end(&plans, dt, slip_s, t_end);
    let zero_grid = Grid::with_end(&plans, dt, 0.0, t_end);
    let mut s = Search {
        m,
        stations,
        slip: SlipIndex::new(&plans, slip_grid),
        zero: SlipIndex::new(&plans, zero_grid),
        plans,
    };
    let mut vehicles = m.vehicles.clone();
    let cycle = m.cycle_len();
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut worst = s.fleet_margin().unwrap_or(before);
    let mut accepted = 0;
    for _ in 0..opts.iterations {
        let v = if rng.gen_bool(RANDOM_VEHICLE) {
            rng.gen_range(0..n)
        } else if rng.gen_bool(0.5) {
            worst.a
        } else {
            worst.b
        };
        let mut spec = vehicles[v].clone();
        if cycle >= 2 && rng.gen_bool(0.5) {
            spec.phase = rng.gen_range(0..cycle);
        } else {
            let q = INITIAL_SPREAD_STEPS;
            let around = m.vehicles[v].initial;
            spec.initial = around.map(|x| {
                let k = (x * INITIAL_STEPS_PER_UNIT).round() as i64 + rng.gen_range(-q..=q);
                k as f64 / INITIAL_STEPS_PER_UNIT
            });
        }
        if spec == vehicles[v] {
            continue;
        }
        let Some(plan) = s.plan_with(v, &spec) else {
            continue;
        };
        let now = s.candidate(s.plans[v].clone());
        let (slip_now, zero_now) = s.margins(v, &now);
        let new = s.candidate(plan);
        let (slip_new, zero_new) = s.margins(v, &new);
        let floor = zero_now.min(m.safety.min_separation + FLOWN_ALLOWANCE_M);
        if slip_new <= slip_now || zero_new < floor {
            continue;
        }
        s.slip.set(v, &new.slip_boxes);
        s.zero.set(v, &new.zero_boxes);
        s.plans[v] = new.plan;
        vehicles[v] = spec;
        accepted += 1;
        worst = s.fleet_margin().unwrap_or(worst);
    }
    let (after, separation_after) = report(&s.plans);
    Ok(Deconflicted {
        vehicles,
        before,
        after: after.unwrap_or(before),
        separation_before,
        separation_after,
        accepted,
    })
}

/// The `[[vehicle]]` tables of `vehicles`, ready to replace a mission's.
pub fn vehicle_tables(vehicles: &[VehicleSpec]) -> String {
    let mut out = String::new();
    for v in vehicles {
        out += &format!(
            "[[vehicle]]\nid = {}\ninitial = [{:?}, {:?}]\nphase = {}\n",
            v.id, v.initial[0], v.initial[1], v.phase
        );
        if let Some(h) = v.home {
            out += &format!("home = [{:?}, {:?}, {:?}]\n", h.x, h.y, h.z);
        }
        if let Some(l) = &v.link {
            out += &format!("link = {}\n", toml_string(l));
        }
        if v.priority != 0 {
            out += &format!("priority = {}\n", v.priority);
        }
        out.push('\n');
    }
    out
}

/// A TOML basic string.
fn toml_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out += "\\\"",
            '\\' => out += "\\\\",
            c if c.is_control() => out += &format!("\\u{:04X}", c as u32),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
