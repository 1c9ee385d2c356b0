//! `--speedup 0`: as fast as possible while the clients keep up.
//!
//! The fleet runs slices of simulated time back to back, but before each slice it checks how
//! far behind its slowest reading client (TCP client or UDP peer on this host) is: the
//! simulated time of the oldest frame that client has not read yet (links'
//! [`LinkHandle::oldest_unread_us`], measured by the kernel's queues). Once that is more than [`MAX_CLIENT_LAG_US`] behind the clock, the clock waits,
//! [`PACE_POLL`] of wall time at a time, until the client has read more. So a script sees
//! every reply at most that much simulated time after it was sent, and a command it sends in
//! answer arrives at most about twice that after the event: what a slow radio link would do,
//! not a flood it cannot parse. With no client on this host (or only pty links, which cannot
//! show what their peer read) nothing holds the clock.

use std::time::{Duration, Instant};

use tracing::info;

use crate::links::LinkHandle;

/// At most this much simulated time (µs) between the clock and the oldest frame a reading
/// client has not read. It must exceed what the client reads while the clock sleeps one
/// [`PACE_POLL`] (1-2 ms in practice: at 500x up to 1 s of simulated time), or the client
/// runs dry and waits on the clock: measured here, 1 s gave a pymavlink reader 16 000
/// messages per wall second, 2 s gave 31 000 (its parsing limit). And it must stay well under
/// the autopilots' timeouts between a reply and the next command (ArduCopter disarms 10 s
/// after arming without a take-off).
pub const MAX_CLIENT_LAG_US: u64 = 2_000_000;

/// Wall time between two looks at the clients' queues while the clock waits for them.
pub const PACE_POLL: Duration = Duration::from_millis(1);

/// How far (µs of simulated time) the slowest reading client is behind `now_us`: 0 if none
/// is. `measure` asks the kernel; otherwise the last measurement answers (never too small).
pub fn client_lag_us(links: &[LinkHandle], now_us: u64, measure: bool) -> u64 {
    links
        .iter()
        .filter_map(|l| l.oldest_unread_us(measure))
        .min()
        .map_or(0, |t| now_us.saturating_sub(t))
}

/// True if the clock must wait for a client; measures only when the last measurement says so.
pub fn clients_behind(links: &[LinkHandle], now_us: u64) -> bool {
    client_lag_us(links, now_us, false) > MAX_CLIENT_LAG_US
        && client_lag_us(links, now_us, true) > MAX_CLIENT_LAG_US
}

/// Wall time the clock spent waiting for clients (logged when the run ends, so that the
/// achieved speed can be told apart from the simulator's own).
#[derive(Debug, Default)]
pub struct Waits {
    /// Separate waits (from the first look that found a client behind to the next slice).
    pub count: u64,
    pub total: Duration,
    since: Option<Instant>,
}

impl Waits {
    /// The clock found a client behind (again).
    pub fn waiting(&mut self) {
        if self.since.is_none() {
            self.since = Some(Instant::now());
            self.count += 1;
        }
    }

    /// The clock runs again.
    pub fn running(&mut self) {
        if let Some(t) = self.since.take() {
            self.total += t.elapsed();
        }
    }

    /// At the end of the run.
    pub fn log(&mut self) {
        self.running();
        info!(
            waits = self.count,
            waited_s = self.total.as_secs_f64(),
            "as fast as possible: wall time the clock waited for clients to read"
        );
    }
}
