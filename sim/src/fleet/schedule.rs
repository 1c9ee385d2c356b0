//! Faults on a timetable of simulated time: `--cut LINK@T+D` cuts a link (or `all`) at T
//! seconds for D seconds, `--reboot SYSID@T` restarts a vehicle's autopilot at T. Simulated
//! time, so that a test at any speedup sees the fault at the same point of the flight.

use std::str::FromStr;

use super::control::LinkSel;

/// What happens at a scheduled instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Cut(LinkSel),
    Restore(LinkSel),
    Reboot(u8),
}

/// Why a schedule entry does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScheduleError {
    #[error(
        "bad --cut {0:?} (expected LINK@START+SECONDS, LINK a link number or `all`, e.g. 1@30+10)"
    )]
    BadCut(String),
    #[error("bad vehicle time {0:?} (expected SYSID@SECONDS, e.g. 1@40)")]
    BadReboot(String),
}

/// `--cut LINK@START+SECONDS`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CutSpec {
    pub link: LinkSel,
    pub at_s: f64,
    pub for_s: f64,
}

/// `--reboot SYSID@SECONDS` (and `--power-on`, the same form).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RebootSpec {
    pub sysid: u8,
    pub at_s: f64,
}

fn seconds(v: &str) -> Option<f64> {
    v.trim()
        .parse::<f64>()
        .ok()
        .filter(|s| s.is_finite() && *s >= 0.0)
}

impl FromStr for CutSpec {
    type Err = ScheduleError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ScheduleError::BadCut(s.to_string());
        let (link, when) = s.split_once('@').ok_or_else(bad)?;
        let (at, dur) = when.split_once('+').ok_or_else(bad)?;
        let link = match link.trim() {
            "all" => LinkSel::All,
            n => LinkSel::One(n.parse().map_err(|_| bad())?),
        };
        Ok(CutSpec {
            link,
            at_s: seconds(at).ok_or_else(bad)?,
            for_s: seconds(dur).ok_or_else(bad)?,
        })
    }
}

impl FromStr for RebootSpec {
    type Err = ScheduleError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ScheduleError::BadReboot(s.to_string());
        let (id, at) = s.split_once('@').ok_or_else(bad)?;
        let sysid = id
            .trim()
            .parse::<u8>()
            .ok()
            .filter(|&i| i > 0)
            .ok_or_else(bad)?;
        Ok(RebootSpec {
            sysid,
            at_s: seconds(at).ok_or_else(bad)?,
        })
    }
}

fn us(s: f64) -> u64 {
    (s * 1e6).round() as u64
}

/// The pending actions, earliest first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Schedule {
    /// Sorted by time, latest first, so that `pop` gives the next one.
    pending: Vec<(u64, Action)>,
}

impl Schedule {
    pub fn new(cuts: &[CutSpec], reboots: &[RebootSpec]) -> Schedule {
        let mut pending = Vec::new();
        for c in cuts {
            pending.push((us(c.at_s), Action::Cut(c.link)));
            pending.push((us(c.at_s + c.for_s), Action::Restore(c.link)));
        }
        for r in reboots {
            pending.push((us(r.at_s), Action::Reboot(r.sysid)));
        }
        // Stable: at equal times the order given is kept (a cut before its own restore).
        pending.sort_by_key(|(t, _)| *t);
        pending.reverse();
        Schedule { pending }
    }

    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// Every action scheduled (for validation before the run).
    pub fn actions(&self) -> impl Iterator<Item = &Action> {
        self.pending.iter().map(|(_, a)| a)
    }

    /// The next action due at or before `now_us`, if any.
    pub fn next_due(&mut self, now_us: u64) -> Option<Action> {
        if self.pending.last().is_some_and(|(t, _)| *t <= now_us) {
            self.pending.pop().map(|(_, a)| a)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_ones_are_errors() {
        let c: CutSpec = "1@30+10".parse().unwrap();
        assert_eq!(
            c,
            CutSpec {
                link: LinkSel::One(1),
                at_s: 30.0,
                for_s: 10.0
            }
        );
        let c: CutSpec = "all@2.5+0.5".parse().unwrap();
        assert_eq!(c.link, LinkSel::All);
        let r: RebootSpec = "2@40".parse().unwrap();
        assert_eq!(
            r,
            RebootSpec {
                sysid: 2,
                at_s: 40.0
            }
        );
        for bad in ["1@30", "x@1+2", "1@-1+2", "1@nan+1", "1+2", ""] {
            assert!(bad.parse::<CutSpec>().is_err(), "{bad:?}");
        }
        for bad in ["0@1", "1", "1@", "300@1", "1@inf"] {
            assert!(bad.parse::<RebootSpec>().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn actions_come_due_in_time_order() {
        let cuts = ["0@5+2".parse().unwrap(), "1@1+10".parse().unwrap()];
        let reboots = ["1@6".parse().unwrap()];
        let mut s = Schedule::new(&cuts, &reboots);
        assert_eq!(s.next_due(999_999), None);
        assert_eq!(s.next_due(1_000_000), Some(Action::Cut(LinkSel::One(1))));
        assert_eq!(s.next_due(5_000_000), Some(Action::Cut(LinkSel::One(0))));
        assert_eq!(s.next_due(5_000_000), None);
        assert_eq!(s.next_due(8_000_000), Some(Action::Reboot(1)));
        assert_eq!(
            s.next_due(8_000_000),
            Some(Action::Restore(LinkSel::One(0)))
        );
        assert_eq!(
            s.next_due(20_000_000),
            Some(Action::Restore(LinkSel::One(1)))
        );
        assert!(s.is_empty());
    }

    #[test]
    fn a_zero_length_cut_restores_after_cutting() {
        let mut s = Schedule::new(&["0@1+0".parse().unwrap()], &[]);
        assert_eq!(s.next_due(1_000_000), Some(Action::Cut(LinkSel::One(0))));
        assert_eq!(
            s.next_due(1_000_000),
            Some(Action::Restore(LinkSel::One(0)))
        );
    }
}
