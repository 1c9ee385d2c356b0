//! GPS time of week: the clock of the fleet's common start (HP_START_TOW).
//!
//! GPS time runs ahead of UTC by the leap seconds inserted since 1980 (18 s since
//! 2017-01-01; none announced since) and counts weeks from 1980-01-06. The time of week is
//! what drone-show systems and u-blox receivers use for an absolute start: a single number a
//! ground station can set on every vehicle without caring about dates.

/// Seconds in a GPS week.
pub const WEEK_S: f64 = 604_800.0;
/// GPS − UTC (s).
pub const LEAP_SECONDS: f64 = 18.0;
/// Unix time of the GPS epoch, 1980-01-06T00:00:00Z.
const GPS_EPOCH_UNIX: f64 = 315_964_800.0;
/// The furthest ahead a common start may be set (s).
pub const MAX_LEAD_S: f64 = 3600.0;

/// GPS time of week (s) at a Unix time.
pub fn tow_of_unix(unix_s: f64) -> f64 {
    (unix_s - GPS_EPOCH_UNIX + LEAP_SECONDS).rem_euclid(WEEK_S)
}

/// Why a start time of week cannot be used now.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StartTimeError {
    /// It has passed (by this many seconds).
    #[error("start TOW {tow} is {ago:.0} s past")]
    Past {
        /// The requested time of week.
        tow: u32,
        /// How long ago (s).
        ago: f64,
    },
    /// It is more than [`MAX_LEAD_S`] ahead.
    #[error("start TOW {tow} is {ahead:.0} s ahead (max {MAX_LEAD_S:.0})")]
    TooFar {
        /// The requested time of week.
        tow: u32,
        /// How far ahead (s).
        ahead: f64,
    },
}

/// The Unix time of the next occurrence of time of week `tow` after `unix_now`, if that is
/// at most an hour ahead (across a week rollover too). A time of week up to half a week
/// behind is reported as past, further behind as too far ahead (it recurs next week).
pub fn next_start(unix_now: f64, tow: u32) -> Result<f64, StartTimeError> {
    let ahead = (f64::from(tow) - tow_of_unix(unix_now)).rem_euclid(WEEK_S);
    if ahead <= MAX_LEAD_S {
        Ok(unix_now + ahead)
    } else if WEEK_S - ahead <= WEEK_S / 2.0 {
        Err(StartTimeError::Past {
            tow,
            ago: WEEK_S - ahead,
        })
    } else {
        Err(StartTimeError::TooFar { tow, ahead })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_of_week_matches_a_known_date() {
        // 2026-12-17T00:00:00Z is a Thursday: 4 days into the GPS week, plus 18 leap s.
        let unix = 1_797_465_600.0;
        assert_eq!(tow_of_unix(unix), 4.0 * 86_400.0 + 18.0);
    }

    #[test]
    fn next_start_accepts_the_coming_hour_and_refuses_the_rest() {
        let now = 1_797_465_600.25;
        let tow_now = tow_of_unix(now);
        let t = next_start(now, (tow_now + 60.0) as u32).unwrap();
        assert!((t - now - 59.75).abs() < 1e-6, "{t}");
        assert!(matches!(
            next_start(now, (tow_now - 10.0) as u32),
            Err(StartTimeError::Past { ago, .. }) if (ago - 10.25).abs() < 1e-6
        ));
        assert!(matches!(
            next_start(now, (tow_now + 7200.0) as u32),
            Err(StartTimeError::TooFar { .. })
        ));
    }

    #[test]
    fn next_start_crosses_the_week_rollover() {
        // 30 s before the end of a GPS week, a start at time of week 30 is 60 s ahead.
        let week_end = GPS_EPOCH_UNIX - LEAP_SECONDS + 2000.0 * WEEK_S;
        let now = week_end - 30.0;
        let t = next_start(now, 30).unwrap();
        assert!((t - now - 60.0).abs() < 1e-6);
    }
}
