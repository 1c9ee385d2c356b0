//! `plan --stations`: the contour's stations with the map's scale at each (S_n, adapted around
//! the keep-outs) and the nearest keep-out's clearance there.

use std::io::Write;

use anyhow::Result;

use super::Format;
use crate::keepout;
use crate::mission::Mission;
use crate::preflight::Validated;

/// CSV header of `--stations` (m; `reach` is S_n / S; `keepout` and `clearance` (m, distance
/// to the volume less its margin) are empty without keep-outs).
pub const STATION_COLUMNS: &str = "station,arc,x,y,z,reach,scale,keepout,clearance";

#[derive(serde::Serialize)]
struct Row<'a> {
    station: usize,
    arc: f64,
    x: f64,
    y: f64,
    z: f64,
    reach: f64,
    scale: f64,
    keepout: Option<&'a str>,
    clearance: Option<f64>,
}

pub(super) fn write_stations(out: &mut impl Write, m: &Mission, format: Format) -> Result<()> {
    let stations = m.stations()?;
    let rows: Vec<Row> = stations
        .iter()
        .map(|s| {
            let near = keepout::nearest(&m.keepouts, &s.position);
            Row {
                station: s.index,
                arc: s.arc,
                x: s.position.x,
                y: s.position.y,
                z: s.position.z,
                reach: s.reach,
                scale: s.reach * m.map.scale,
                keepout: near.map(|(k, _)| m.keepouts[k].name.as_str()),
                clearance: near.map(|(_, c)| c),
            }
        })
        .collect();
    if format == Format::Json {
        serde_json::to_writer(&mut *out, &rows)?;
        writeln!(out)?;
        return Ok(());
    }
    writeln!(out, "{STATION_COLUMNS}")?;
    for r in rows {
        // A name with a comma or quote is quoted, as CSV says.
        let name = r.keepout.map_or(String::new(), |n| {
            if n.contains([',', '"']) {
                format!("\"{}\"", n.replace('"', "\"\""))
            } else {
                n.to_string()
            }
        });
        let clearance = r.clearance.map_or(String::new(), |c| c.to_string());
        writeln!(
            out,
            "{},{},{},{},{},{},{},{name},{clearance}",
            r.station, r.arc, r.x, r.y, r.z, r.reach, r.scale
        )?;
    }
    Ok(())
}

/// One line per keep-out: its closest approach (distance to the volume, where and when) and
/// the stations whose scale it reduced.
pub(super) fn keepout_table(v: &Validated) -> String {
    use std::fmt::Write as _;
    let m = &v.mission;
    let mut s = String::new();
    let closest = crate::plan::keepout::closest(m, &v.plans);
    for (z, a) in m.keepouts.iter().zip(closest) {
        let _ = write!(
            s,
            "keep-out \"{}\" ({}, margin {} m):",
            z.name,
            z.shape.describe(),
            z.margin
        );
        match a {
            Some(a) => {
                let _ = writeln!(
                    s,
                    " closest {:.2} m, vehicle {} at t = {:.1} s near station {} ({:.1}, {:.1}, {:.1})",
                    a.clearance + z.margin,
                    v.plans[a.plan].vehicle_id,
                    a.t,
                    a.station,
                    a.pos.x,
                    a.pos.y,
                    a.pos.z
                );
            }
            None => {
                let _ = writeln!(s, " no plan");
            }
        }
    }
    let reduced: Vec<(usize, f64)> = m
        .reach
        .iter()
        .enumerate()
        .filter(|(_, r)| **r < 1.0)
        .map(|(n, r)| (n, *r))
        .collect();
    if let (Some(first), Some(last)) = (reduced.first(), reduced.last()) {
        let least = reduced.iter().map(|r| r.1).fold(1.0, f64::min);
        let _ = writeln!(
            s,
            "scale adapted at {} of {} stations ({}..={}): S_n down to {:.2} m of S = {} m",
            reduced.len(),
            m.reach.len(),
            first.0,
            last.0,
            least * m.map.scale,
            m.map.scale
        );
    }
    match crate::report::keepout_price(m, crate::report::ReportOptions::default().grid) {
        Ok(Some(p)) => {
            let share: Vec<String> = p
                .each
                .iter()
                .map(|(n, f)| format!("\"{n}\" {:.1}", 100.0 * f))
                .collect();
            let _ = writeln!(
                s,
                "coverage price: planned coverage {:.1} % of the band without keep-outs, {:.1} % with them ({:+.1} points); lifting one alone gives back: {}",
                100.0 * p.without.fraction,
                100.0 * p.with.fraction,
                100.0 * (p.with.fraction - p.without.fraction),
                share.join(", ")
            );
        }
        Ok(None) => {}
        Err(e) => {
            let _ = writeln!(s, "coverage price: not computed: {e}");
        }
    }
    s
}
