//! What the keep-outs cost in coverage: the fleet's planned coverage of the surveillance band
//! without them, with them, and each one's share (the coverage given back if only that one
//! were lifted). The band is fit to the plans without keep-outs, so all three are counted on
//! the same cells.

use nalgebra::Vector3;
use serde::Serialize;

use super::metrics::{coverage, Band, Coverage};
use crate::mission::Mission;
use crate::plan::{self, keepout::KeepoutError, Plan};

/// The coverage price of a mission's keep-outs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeepoutPrice {
    /// Planned coverage with no keep-out at all.
    pub without: Coverage,
    /// Planned coverage with every keep-out (the plan flown).
    pub with: Coverage,
    /// Per keep-out, in mission order: its name and the fraction of the band's cells lifting
    /// it alone would give back.
    pub each: Vec<(String, f64)>,
}

/// Every plan sampled at the stream rate.
fn points(m: &Mission, plans: &[Plan]) -> Vec<Vector3<f64>> {
    let dt = 1.0 / m.stream.rate_hz;
    plans
        .iter()
        .flat_map(|p| {
            let n = (p.duration() / dt).floor() as usize;
            (0..=n).map(move |i| p.sample(i as f64 * dt).pos)
        })
        .collect()
}

/// The one-cycle plans of `m` with its keep-outs adapted as the planner does.
fn plans_of(m: &Mission) -> Result<Vec<Plan>, KeepoutError> {
    let mut m = m.clone();
    m.reach = plan::keepout::adapt(&m)?;
    let st = m.stations().map_err(plan::PlanError::from)?;
    Ok(plan::plan_each(&m, &st)
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?)
}

/// The price on a `grid × grid` band per station; `None` for a mission without keep-outs.
pub fn keepout_price(m: &Mission, grid: usize) -> Result<Option<KeepoutPrice>, String> {
    if m.keepouts.is_empty() {
        return Ok(None);
    }
    let mut bare = m.clone();
    bare.keepouts.clear();
    bare.reach.clear();
    let free = plans_of(&bare).map_err(|e| e.to_string())?;
    let free_points = points(&bare, &free);
    let stations = bare.stations().map_err(|e| e.to_string())?;
    let band = Band::fit(stations, m.map.scale, grid, free_points.iter().copied())
        .map_err(|e| e.to_string())?;
    let without = coverage(&band, free_points);
    let with = coverage(&band, points(m, &plans_of(m).map_err(|e| e.to_string())?));
    let mut each = Vec::with_capacity(m.keepouts.len());
    for k in 0..m.keepouts.len() {
        let mut lifted = m.clone();
        lifted.keepouts.remove(k);
        let back = match plans_of(&lifted) {
            Ok(p) => coverage(&band, points(&lifted, &p)).fraction - with.fraction,
            Err(e) => return Err(format!("without keep-out {}: {e}", m.keepouts[k].name)),
        };
        each.push((m.keepouts[k].name.clone(), back));
    }
    Ok(Some(KeepoutPrice {
        without,
        with,
        each,
    }))
}
