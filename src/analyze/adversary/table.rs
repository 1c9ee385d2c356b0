//! The tables `analyze adversary` prints: the intruder game's, and where the vehicles will be.

use super::{predict, Game, Row};
use crate::analyze::{fixed, Table};

pub(super) fn write_table(
    out: &mut dyn std::io::Write,
    g: &Game,
    (points, origins): (usize, usize),
    rows: &[Row],
) -> anyhow::Result<()> {
    writeln!(
        out,
        "intruder: {points} points on the contour, unseen {} s (no vehicle within {} m), after watching its first cycle and a quarter (or --observe), {origins} games; sampled every {} s",
        g.dwell_s, g.range_m, g.dt
    )?;
    writeln!(
        out,
        "success: oblivious (random start) / informed (first start its prediction says is safe); advantage = informed - oblivious; observer (i) by analogues of the tracks, (i)v by the period of the visits it saw at its point"
    )?;
    let widths = [20, 9, 9, 9, 9, 9, 9, 9, 9, 10, 8];
    let mut t = Table::new(out, &widths).names_first();
    t.row(
        &[
            "patrol",
            "oblivious",
            "analogue",
            "adv (i)",
            "visits",
            "adv (i)v",
            "file",
            "adv (ii)",
            "adv (iii)",
            "watched s",
            "played s",
        ],
        None,
    )?;
    for r in rows {
        let nokey = r
            .without_key
            .map_or_else(|| "-".to_string(), |s| fixed(s.advantage(), 3));
        t.row(
            &[
                r.variant.clone(),
                fixed(r.analogue.oblivious, 3),
                fixed(r.analogue.informed, 3),
                fixed(r.analogue.advantage(), 3),
                fixed(r.visits.informed, 3),
                fixed(r.visits.advantage(), 3),
                fixed(r.mission_file.informed, 3),
                fixed(r.mission_file.advantage(), 3),
                nokey,
                fixed(r.observed_s, 1),
                fixed(r.played_s, 0),
            ],
            None,
        )?;
    }
    Ok(())
}

/// The second table: for each patrol, the best observer's position error without the mission
/// file at each horizon, against guessing.
pub(super) fn write_predictability(
    out: &mut dyn std::io::Write,
    rows: &[Row],
) -> anyhow::Result<()> {
    writeln!(out)?;
    writeln!(
        out,
        "where the vehicles will be, h s after the watch: best of analogue and constant velocity / guessing the mean watched position (m, mean over vehicles and games)"
    )?;
    let widths = [20, 13, 13, 13, 13];
    let mut t = Table::new(out, &widths).names_first();
    let mut head = vec!["patrol".to_string()];
    head.extend(predict::HORIZONS_S.iter().map(|h| format!("{h:.0} s")));
    t.row(&head, None)?;
    for r in rows {
        let mut cells = vec![r.variant.clone()];
        cells.extend(r.predictability.iter().map(|e| {
            if e.guess_m.is_finite() {
                format!("{} / {}", fixed(e.best_m(), 2), fixed(e.guess_m, 2))
            } else {
                "-".to_string()
            }
        }));
        t.row(&cells, None)?;
    }
    Ok(())
}
