//! The vehicle's clock, estimated from the `time_boot_ms` stamps of its telemetry.
//!
//! The trajectory is flown on vehicle time so that a simulator running at K× real time is
//! flown correctly: between stamps the clock is extrapolated with the measured rate
//! (vehicle seconds per wall second), and it never runs backwards except on a real reset.

use std::collections::VecDeque;
use std::time::Duration;

/// Samples older than this (wall seconds) no longer shape the rate estimate.
const RATE_WINDOW_S: f64 = 3.0;
/// The rate is re-measured only over at least this much wall time, to average out jitter.
const MIN_RATE_SPAN_S: f64 = 0.3;
/// Stamps this recent (wall seconds) form the delivery-delay envelope of the prediction: long
/// enough to include a promptly delivered stamp, short enough that a rate error stays small.
const ENVELOPE_S: f64 = 0.5;
/// A prediction this far (vehicle seconds) from a fresh stamp means the model is stale: snap.
const SNAP_S: f64 = 0.5;
/// The furthest (vehicle seconds) the clock runs past the newest stamp. Telemetry stamps come
/// every 0.1 s or so; when they stop, the vehicle (or a simulator stalled on a busy host) may
/// have stopped too, and setpoints raced ahead of it would be flown as a jump once it resumes.
const MAX_AHEAD_S: f64 = 0.3;

/// Resets this close together (wall s) are no reboots but two boot clocks interleaving: two
/// autopilots sending as one system id (see [`VehicleClock::interleaved`]).
const INTERLEAVE_WINDOW_S: f64 = 10.0;
/// Resets within [`INTERLEAVE_WINDOW_S`] that make two clocks (one reboot is one reset; a
/// frame of the old boot delivered late after it, a second).
const INTERLEAVE_RESETS: usize = 3;

/// Estimates vehicle time (seconds since boot) at any wall time.
#[derive(Debug, Clone, Default)]
pub struct VehicleClock {
    samples: VecDeque<(f64, f64)>,
    rate: f64,
    /// The upper envelope of the recent stamps at the newest one (see [`Self::predict`]): it
    /// changes only with a stamp, so it is found once per stamp, not once per question.
    envelope: Option<(f64, f64)>,
    last_out: Option<f64>,
    resets: u32,
    /// Wall times (s) of the recent resets.
    reset_walls: VecDeque<f64>,
    /// Stamps taken since the first of this boot.
    stamps: u32,
}

impl VehicleClock {
    /// A clock that has seen no stamp yet.
    pub fn new() -> Self {
        Self {
            rate: 1.0,
            ..Self::default()
        }
    }

    /// Feeds a telemetry stamp received at wall time `wall`. Returns `true` when the stamp
    /// went back by more than a second: the vehicle rebooted and the clock starts over.
    pub fn observe(&mut self, wall: Duration, time_boot_ms: u32) -> bool {
        let b = f64::from(time_boot_ms) / 1000.0;
        if let Some(&(_, last_b)) = self.samples.back() {
            if b + 1.0 < last_b {
                // The vehicle rebooted (or a different clock source): start over.
                self.samples.clear();
                self.envelope = None;
                self.last_out = None;
                self.rate = 1.0;
                self.resets += 1;
                let w = wall.as_secs_f64();
                self.reset_walls.retain(|&r| w - r < INTERLEAVE_WINDOW_S);
                self.reset_walls.push_back(w);
                self.stamps = 0;
                self.push(wall, b);
                return true;
            } else if b < last_b {
                // Stamps of different messages interleave slightly out of order: ignore.
                return false;
            }
        }
        self.push(wall, b);
        false
    }

    fn push(&mut self, wall: Duration, b: f64) {
        let w = wall.as_secs_f64();
        self.stamps = self.stamps.saturating_add(1);
        if let Some(pred) = self.predict(wall) {
            if (pred - b).abs() > SNAP_S {
                self.last_out = None;
            }
        }
        self.samples.push_back((w, b));
        while let Some(&(w0, _)) = self.samples.front() {
            if w - w0 > RATE_WINDOW_S && self.samples.len() > 2 {
                self.samples.pop_front();
            } else {
                break;
            }
        }
        if let (Some(&(w0, b0)), Some(&(w1, b1))) = (self.samples.front(), self.samples.back()) {
            let span = w1 - w0;
            if span >= MIN_RATE_SPAN_S && b1 > b0 {
                self.rate = ((b1 - b0) / span).clamp(0.01, 1000.0);
            }
        }
        self.envelope = self.find_envelope();
    }

    /// Every stamp arrives late by its delivery delay (queues, scheduling), and a sped-up
    /// simulator multiplies that delay by its rate. The stamp that arrived with the least
    /// delay bounds the vehicle's time from below: the upper envelope of the recent stamps,
    /// projected to the newest one with the measured rate. Only the stamps since the last gap
    /// in the stream count: across a stall (a simulator on a busy host running late) the rate
    /// says nothing about how far the vehicle got. `(wall of the newest stamp, vehicle time
    /// there)`.
    fn find_envelope(&self) -> Option<(f64, f64)> {
        let &(w1, b1) = self.samples.back()?;
        let max_gap = MAX_AHEAD_S / self.rate;
        let mut newer = w1;
        let at_w1 = self
            .samples
            .iter()
            .rev()
            .take_while(|&&(w, _)| {
                let unbroken = w1 - w <= ENVELOPE_S && newer - w <= max_gap;
                newer = w;
                unbroken
            })
            .map(|&(w, b)| b + self.rate * (w1 - w))
            .fold(b1, f64::max);
        Some((w1, at_w1))
    }

    fn predict(&self, wall: Duration) -> Option<f64> {
        let (w1, at_w1) = self.envelope?;
        let &(_, b1) = self.samples.back()?;
        let ahead = self.rate * (wall.as_secs_f64() - w1).max(0.0);
        Some((at_w1 + ahead).min(b1 + MAX_AHEAD_S))
    }

    /// Vehicle time (s since boot) at wall time `wall`, or `None` before the first stamp.
    /// Monotonic between resets.
    pub fn now(&mut self, wall: Duration) -> Option<f64> {
        let pred = self.predict(wall)?;
        let out = match self.last_out {
            Some(prev) => prev.max(pred),
            None => pred,
        };
        self.last_out = Some(out);
        Some(out)
    }

    /// The same as [`Self::now`] without updating the monotonic floor.
    pub fn peek(&self, wall: Duration) -> Option<f64> {
        let pred = self.predict(wall)?;
        Some(self.last_out.map_or(pred, |prev| prev.max(pred)))
    }

    /// Measured vehicle seconds per wall second.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// How many times the vehicle clock restarted (reboots).
    pub fn resets(&self) -> u32 {
        self.resets
    }

    /// Stamps taken since the first of this boot (or the last reset): a clock that has
    /// taken a few without going back is one autopilot's.
    pub fn steady_stamps(&self) -> u32 {
        self.stamps
    }

    /// Whether the stamps went back [`INTERLEAVE_RESETS`] times within the last
    /// [`INTERLEAVE_WINDOW_S`] of `wall`: not an autopilot rebooting but two of them, booted
    /// over a second apart, whose stamps interleave (two vehicles given one system id, on one
    /// link or two). Two booted within a second of each other look like jitter.
    pub fn interleaved(&self, wall: Duration) -> bool {
        let w = wall.as_secs_f64();
        self.reset_walls
            .iter()
            .filter(|&&r| w - r < INTERLEAVE_WINDOW_S)
            .count()
            >= INTERLEAVE_RESETS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(x: u64) -> Duration {
        Duration::from_millis(x)
    }

    #[test]
    fn measures_a_tenfold_speedup_and_interpolates() {
        let mut c = VehicleClock::new();
        // The vehicle advances 100 ms for every 10 ms of wall time.
        for i in 0..100u64 {
            c.observe(ms(i * 10), (i * 100) as u32);
        }
        assert!((c.rate() - 10.0).abs() < 1e-6, "rate {}", c.rate());
        // 5 ms of wall after the last stamp (9.9 s) is 50 ms of vehicle time.
        let t = c.now(ms(995)).unwrap_or(f64::NAN);
        assert!((t - 9.95).abs() < 1e-6, "t {t}");
    }

    #[test]
    fn stops_shortly_after_the_stamps_stop() {
        let mut c = VehicleClock::new();
        for i in 0..100u64 {
            c.observe(ms(i * 10), (i * 100) as u32);
        }
        // The simulator stalls for 200 ms of wall time (2 s at 10x): the clock does not run
        // more than MAX_AHEAD_S past the last stamp (9.9 s) ...
        let t = c.now(ms(1190)).unwrap_or(f64::NAN);
        assert!((t - (9.9 + MAX_AHEAD_S)).abs() < 1e-9, "t {t}");
        // ... and follows the stamps again when they resume.
        c.observe(ms(1200), 10_000);
        let t = c.now(ms(1201)).unwrap_or(f64::NAN);
        // (The monotonic floor holds it at the 10.2 s it had reached.)
        assert!((10.0..10.21).contains(&t), "t {t}");
    }

    #[test]
    fn late_stamps_do_not_drag_the_clock_behind() {
        let mut c = VehicleClock::new();
        // 10x: every stamp b = 10·w, but most arrive 8 ms (80 ms of vehicle time) late and
        // only every tenth promptly.
        for i in 0..300u64 {
            let sent = i * 10;
            let delay = if i % 10 == 0 { 0 } else { 8 };
            c.observe(ms(sent + delay), (sent * 10) as u32);
        }
        let w = 2998; // just after the last (late) stamp of t = 29.9 s, sent at 2990 ms
        let t = c.now(ms(w)).unwrap_or(f64::NAN);
        // Truth is 29.98 s; the newest stamp alone would give 29.9 s.
        assert!((t - 29.98).abs() < 0.01, "t {t}");
    }

    #[test]
    fn never_runs_backwards_on_jitter_and_resets_on_reboot() {
        let mut c = VehicleClock::new();
        c.observe(ms(0), 0);
        c.observe(ms(1000), 1000);
        let a = c.now(ms(1400)).unwrap_or(f64::NAN);
        // A late stamp (arrived 100 ms after its time) would pull the prediction back.
        assert!(!c.observe(ms(1500), 1300), "a late stamp is not a reboot");
        let b = c.now(ms(1500)).unwrap_or(f64::NAN);
        assert!(b >= a, "{b} < {a}");
        assert!(c.observe(ms(2000), 10), "a stamp back by 1.5 s is a reboot");
        assert_eq!(c.resets(), 1);
        let r = c.now(ms(2000)).unwrap_or(f64::NAN);
        assert!((r - 0.01).abs() < 1e-9);
        assert!(!c.interleaved(ms(2000)), "one reboot is not two clocks");
    }

    #[test]
    fn two_boot_clocks_interleaving_are_told_from_a_reboot() {
        // Autopilot A booted 40 s before B; their stamps alternate every 50 ms.
        let mut c = VehicleClock::new();
        let mut resets = 0;
        for i in 0..20u64 {
            let w = 1000 + 50 * i;
            let boot = if i % 2 == 0 { 40_000 + w } else { w };
            resets += u32::from(c.observe(ms(w), boot as u32));
            if resets >= 3 {
                assert!(c.interleaved(ms(w)));
                assert!(c.steady_stamps() < 3);
                // Once B is gone the window runs out: a reboot later is a reboot again.
                assert!(!c.interleaved(ms(w + 10_001)));
                return;
            }
            assert!(!c.interleaved(ms(w)), "after {resets} resets");
        }
        panic!("never told ({resets} resets)");
    }
}
