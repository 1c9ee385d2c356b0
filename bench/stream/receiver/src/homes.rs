//! The fake vehicles' homes: one common home, or each vehicle's home of the mission
//! (`--homes`) placed around it.

use anyhow::{Context, Result};

/// Home of every fake vehicle without `--homes` (they then only differ in the local frame,
/// which is per vehicle), and the point the homes of `--homes` are measured from.
pub const HOME_LAT_E7: i32 = -353_632_610;
pub const HOME_LON_E7: i32 = 1_491_652_300;
pub const HOME_ALT_MM: i32 = 584_000;
/// Metres per degE7 of latitude and of longitude at the home (WGS-84 radii at -35.36°,
/// 584 m): with them the daemon places each home within millimetres of the mission's.
pub const M_PER_E7_LAT: f64 = 0.011_095_743;
pub const M_PER_E7_LON: f64 = 0.009_089_121;

/// Reads `--homes` (JSON `{sysid: [east, north, up]}`, mission metres): every vehicle 1..=n
/// must have one. Returns each home's (lat, lon) in degE7, by sysid − 1.
pub fn read_homes(path: &std::path::Path, n: u8) -> Result<Vec<(i32, i32)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let map: std::collections::HashMap<String, [f64; 3]> =
        serde_json::from_str(&text).with_context(|| format!("parse {}", path.display()))?;
    (1..=n)
        .map(|id| {
            let [east, north, _] = map
                .get(&id.to_string())
                .with_context(|| format!("{}: no home for vehicle {id}", path.display()))?;
            Ok((
                HOME_LAT_E7 + (north / M_PER_E7_LAT).round() as i32,
                HOME_LON_E7 + (east / M_PER_E7_LON).round() as i32,
            ))
        })
        .collect()
}
