//! The human-readable report.

use super::*;

/// `HH:MM:SS.ss` of Unix time `t` (UTC): what a person compares with a clock, not 1.8e9 s.
fn time_of_day(t: f64) -> String {
    // Whole hundredths first, so that 59.999 s prints as the next minute, never as 60.00.
    let cs = ((t * 100.0).round() as i64).rem_euclid(8_640_000);
    let (h, m, s, c) = (cs / 360_000, cs / 6000 % 60, cs / 100 % 60, cs % 100);
    format!("{h:02}:{m:02}:{s:02}.{c:02}")
}

fn opt_m(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |x| format!("{x:.3}"))
}

fn pct(c: &Option<Coverage>) -> String {
    c.map_or_else(|| "-".into(), |c| format!("{:.1}%", 100.0 * c.fraction))
}

impl FlightReport {
    /// The human-readable report: a table per vehicle, then the fleet lines.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Flight report: {}  (mission \"{}\")",
            self.dir.display(),
            self.mission
        );
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "{:>7} {:>7} {:>9} {:>9} {:>12} {:>8} {:>8} {:>9} {:>8} {:>8} {:>7} {:>7}",
            "vehicle",
            "rows",
            "total s",
            "patrol s",
            "error from",
            "rms m",
            "max m",
            "stations",
            "cover",
            "planned",
            "sp out",
            "pos out"
        );
        for v in &self.vehicles {
            let _ = writeln!(
                s,
                "{:>7} {:>7} {:>9.1} {:>9.1} {:>12} {:>8} {:>8} {:>9} {:>8} {:>8} {:>7} {:>7}",
                v.id,
                v.rows,
                v.total_s,
                v.patrol_s,
                v.source.label(),
                opt_m(v.tracking.map(|t| t.rms)),
                opt_m(v.tracking.map(|t| t.max)),
                format!("{}/{}", v.stations_visited, v.steps),
                pct(&v.coverage),
                pct(&v.planned_coverage),
                v.setpoints_outside_fence,
                v.positions_outside_fence,
            );
        }
        let _ = writeln!(s);
        self.vehicle_lines(&mut s);
        let _ = writeln!(s);
        self.fleet.write_separation(&mut s);
        self.fleet.write_coverage(&mut s);
        let _ = writeln!(
            s,
            "setpoints outside the geofence: {}",
            self.fleet.setpoints_outside_fence
        );
        self.write_keepouts(&mut s);
        self.trailer(&mut s);
        s
    }

    /// Keep-out violations (setpoints and flown positions within a margin), the closest
    /// flown approach, and the coverage price; nothing for a mission without keep-outs.
    fn write_keepouts(&self, s: &mut String) {
        let closest = self
            .vehicles
            .iter()
            .filter_map(|v| v.keepout_closest.as_ref().map(|c| (v.id, c)))
            .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
        let Some((id, (name, d))) = closest else {
            return;
        };
        let sp: usize = self.vehicles.iter().map(|v| v.keepout_setpoints).sum();
        let pos: usize = self.vehicles.iter().map(|v| v.keepout_positions).sum();
        let _ = writeln!(
            s,
            "keep-outs: {sp} setpoints and {pos} flown positions within a margin; closest flown approach {d:.2} m to \"{name}\" (vehicle {id})"
        );
        if let Some(p) = &self.fleet.keepout_price {
            let each: Vec<String> = p
                .each
                .iter()
                .map(|(n, f)| format!("\"{n}\" {:.1}", 100.0 * f))
                .collect();
            let _ = writeln!(
                s,
                "keep-out coverage price: planned {:.1} % of the band without keep-outs, {:.1} % with them; lifting one alone gives back (points): {}",
                100.0 * p.without.fraction,
                100.0 * p.with.fraction,
                each.join(", ")
            );
        }
    }

    /// Time per state of each vehicle, and both error sources where there are two.
    fn vehicle_lines(&self, s: &mut String) {
        for v in &self.vehicles {
            let states: Vec<String> = v
                .states
                .iter()
                .map(|(k, t)| format!("{k} {t:.1} s"))
                .collect();
            let _ = writeln!(s, "vehicle {} time per state: {}", v.id, states.join(", "));
            let _ = writeln!(s, "vehicle {} cycles flown: {:.2}", v.id, v.cycles_flown);
            if let (Some(l), Some(t)) = (v.tracking_log, v.tracking_truth) {
                let _ = writeln!(
                    s,
                    "vehicle {} error: truth rms {:.3} m max {:.3} m; flight log rms {:.3} m max {:.3} m",
                    v.id, t.rms, t.max, l.rms, l.max
                );
            }
        }
    }

    /// The plots written and the notes.
    fn trailer(&self, s: &mut String) {
        if !self.plots.is_empty() {
            let _ = writeln!(s);
            let _ = writeln!(s, "plots:");
            for p in &self.plots {
                let _ = writeln!(s, "  {}", p.display());
            }
        }
        if !self.notes.is_empty() {
            let _ = writeln!(s);
            let _ = writeln!(s, "notes:");
            for n in &self.notes {
                let _ = writeln!(s, "  {n}");
            }
        }
    }
}

impl FleetReport {
    /// The closest approach, with its time into the flight and on the clock used.
    fn write_separation(&self, s: &mut String) {
        let f = self;
        match f.separation {
            Some(sep) => {
                let since = sep.t - f.start.unwrap_or(sep.t);
                let clock = match (f.clock, f.wall) {
                    // The tlog's wall clock, fitted to the boot clocks (a simulator faster
                    // than real time runs them faster): the time of day it happened.
                    (Clock::Wall, Some(w)) => {
                        format!("{} UTC by the tlog", time_of_day(w.wall(sep.t)))
                    }
                    _ => format!("vehicle boot clock {:.2} s", sep.t),
                };
                let verdict = if sep.distance >= f.required_separation {
                    "ok"
                } else {
                    "VIOLATED"
                };
                let _ = writeln!(
                    s,
                    "fleet min separation: {:.3} m between vehicles {} and {} at t = {since:.2} s into the flight ({clock}); required {:.3} m: {verdict}",
                    sep.distance, sep.a, sep.b, f.required_separation
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "fleet min separation: - (fewer than two vehicles overlap in time)"
                );
            }
        }
    }

    /// The fleet's coverage of the band and the grid it was counted on.
    fn write_coverage(&self, s: &mut String) {
        let f = self;
        if let (Some(c), Some((a0, a1)), Some((b0, b1))) = (f.coverage, f.extent_a, f.extent_b) {
            let _ = writeln!(
                s,
                "fleet coverage: {}/{} cells = {:.1}% (planned {}); grid {g}x{g} per station over E1 [{a0:.3}, {a1:.3}] x E2 [{b0:.3}, {b1:.3}] map units",
                c.cells,
                c.total,
                100.0 * c.fraction,
                pct(&f.planned_coverage),
                g = f.grid
            );
        } else {
            let _ = writeln!(s, "fleet coverage: -");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::time_of_day;
    use super::*;

    fn fleet(wall: Option<ClockFit>) -> FleetReport {
        FleetReport {
            clock: if wall.is_some() {
                Clock::Wall
            } else {
                Clock::Boot
            },
            wall,
            start: Some(5.0),
            separation: Some(Separation {
                distance: 3.25,
                t: 125.0,
                a: 1,
                b: 2,
            }),
            required_separation: 2.0,
            separation_ok: Some(true),
            coverage: None,
            planned_coverage: None,
            grid: 10,
            extent_a: None,
            extent_b: None,
            setpoints_outside_fence: 0,
            keepout_price: None,
        }
    }

    #[test]
    fn the_closest_approach_is_told_in_flight_time_and_time_of_day() {
        // Fleet clock 0 at Unix 1797472000 (01:46:40 UTC); 125 s on it is 12.5 wall s later
        // at speedup 10, 125 s later at 1.
        for (speedup, when) in [(10.0, "01:46:52.50"), (1.0, "01:48:45.00")] {
            let wall = ClockFit {
                wall_at_boot: 1_797_472_000.0,
                speedup,
            };
            let mut s = String::new();
            fleet(Some(wall)).write_separation(&mut s);
            assert!(s.contains("at t = 120.00 s into the flight"), "{s}");
            assert!(s.contains(&format!("({when} UTC by the tlog)")), "{s}");
        }
        let mut s = String::new();
        fleet(None).write_separation(&mut s);
        assert!(s.contains("(vehicle boot clock 125.00 s)"), "{s}");
    }

    #[test]
    fn the_time_of_day_of_a_unix_time() {
        // 1797472197.40 s is 2026-12-17 01:49:57.40 UTC.
        assert_eq!(time_of_day(1_797_472_197.40), "01:49:57.40");
        assert_eq!(time_of_day(59.999), "00:01:00.00");
        assert_eq!(time_of_day(0.0), "00:00:00.00");
    }
}
