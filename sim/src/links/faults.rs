//! Fault injection of one link: loss, delay with jitter, duplication and corruption, drawn
//! from a seeded RNG so that a run with the same `--seed` loses the same frames.

use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::SpecError;
use crate::protocol::LinkId;

/// Fault injection settings of one link.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultConfig {
    /// Probability that a frame is lost (each direction).
    pub loss: f64,
    /// Extra latency (each direction), wall clock.
    pub delay: Duration,
    /// Up to this much more latency, drawn uniformly per frame. Frames keep their order (a
    /// stream link cannot reorder, and a radio link rarely does), so jitter bunches frames up.
    pub jitter: Duration,
    /// Probability that a frame is delivered twice.
    pub dup: f64,
    /// Probability that a sent frame has one bit flipped.
    pub corrupt: f64,
}

impl FaultConfig {
    /// Check that the probabilities are probabilities.
    pub fn validate(&self) -> Result<(), SpecError> {
        for (name, v) in [
            ("loss", self.loss),
            ("dup", self.dup),
            ("corrupt", self.corrupt),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(SpecError::BadProbability {
                    name,
                    value: v.to_string(),
                });
            }
        }
        Ok(())
    }

    /// Whether frames wait before they go (delay or jitter set).
    pub fn delays(&self) -> bool {
        !(self.delay.is_zero() && self.jitter.is_zero())
    }
}

/// Per-link fault overrides given in a spec; unset fields fall back to the global flags.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultOverrides {
    pub loss: Option<f64>,
    pub delay: Option<Duration>,
    pub jitter: Option<Duration>,
    pub dup: Option<f64>,
    pub corrupt: Option<f64>,
}

impl FaultOverrides {
    pub fn over(&self, global: FaultConfig) -> FaultConfig {
        FaultConfig {
            loss: self.loss.unwrap_or(global.loss),
            delay: self.delay.unwrap_or(global.delay),
            jitter: self.jitter.unwrap_or(global.jitter),
            dup: self.dup.unwrap_or(global.dup),
            corrupt: self.corrupt.unwrap_or(global.corrupt),
        }
    }
}

pub(super) fn parse_prob(name: &'static str, v: &str) -> Result<f64, SpecError> {
    match v.parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => Err(SpecError::BadProbability {
            name,
            value: v.to_string(),
        }),
    }
}

/// Milliseconds (fractions allowed) to a duration.
pub fn parse_delay_ms(v: &str) -> Result<Duration, SpecError> {
    match v.parse::<f64>() {
        Ok(ms) if ms.is_finite() && ms >= 0.0 => Ok(Duration::from_secs_f64(ms / 1000.0)),
        _ => Err(SpecError::BadDelay(v.to_string())),
    }
}

/// Seeded fault draws.
#[derive(Debug)]
pub(super) struct Faults {
    pub(super) cfg: FaultConfig,
    rng: ChaCha8Rng,
}

impl Faults {
    pub(super) fn new(cfg: FaultConfig, seed: u64, id: LinkId) -> Faults {
        let mix = seed ^ (u64::from(id.0) + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        Faults {
            cfg,
            rng: ChaCha8Rng::seed_from_u64(mix),
        }
    }

    fn draw(&mut self, p: f64) -> bool {
        p > 0.0 && (p >= 1.0 || self.rng.gen::<f64>() < p)
    }

    pub(super) fn lose(&mut self) -> bool {
        self.draw(self.cfg.loss)
    }

    pub(super) fn dup(&mut self) -> bool {
        self.draw(self.cfg.dup)
    }

    /// The latency of one frame: the fixed delay plus a uniform draw of the jitter.
    pub(super) fn latency(&mut self) -> Duration {
        if self.cfg.jitter.is_zero() {
            return self.cfg.delay;
        }
        self.cfg.delay + self.cfg.jitter.mul_f64(self.rng.gen::<f64>())
    }

    /// Flip one bit of `frame` with the corruption probability; true if it did.
    pub(super) fn corrupt(&mut self, frame: &mut [u8]) -> bool {
        if frame.is_empty() || !self.draw(self.cfg.corrupt) {
            return false;
        }
        let i = self.rng.gen_range(0..frame.len());
        let bit = self.rng.gen_range(0..8);
        frame[i] ^= 1 << bit;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn faults(cfg: FaultConfig) -> Faults {
        Faults::new(cfg, 7, LinkId(0))
    }

    #[test]
    fn loss_and_dup_draw_at_their_rates() {
        let mut f = faults(FaultConfig {
            loss: 0.2,
            dup: 0.1,
            ..Default::default()
        });
        let n = 20_000;
        let lost = (0..n).filter(|_| f.lose()).count() as f64 / n as f64;
        let dup = (0..n).filter(|_| f.dup()).count() as f64 / n as f64;
        assert!((lost - 0.2).abs() < 0.02, "loss drawn {lost}");
        assert!((dup - 0.1).abs() < 0.02, "dup drawn {dup}");
        let mut none = faults(FaultConfig::default());
        assert!(!(0..1000).any(|_| none.lose() || none.dup()));
    }

    #[test]
    fn jitter_spreads_latency_between_delay_and_delay_plus_jitter() {
        let mut f = faults(FaultConfig {
            delay: Duration::from_millis(200),
            jitter: Duration::from_millis(50),
            ..Default::default()
        });
        let l: Vec<Duration> = (0..2000).map(|_| f.latency()).collect();
        let (lo, hi) = (l.iter().min().unwrap(), l.iter().max().unwrap());
        assert!(*lo >= Duration::from_millis(200) && *hi <= Duration::from_millis(250));
        assert!(*hi - *lo > Duration::from_millis(45), "{lo:?}..{hi:?}");
        assert!(f.cfg.delays());
        assert!(!FaultConfig::default().delays());
    }

    #[test]
    fn corruption_flips_exactly_one_bit() {
        let mut f = faults(FaultConfig {
            corrupt: 1.0,
            ..Default::default()
        });
        let mut frame = vec![0u8; 40];
        assert!(f.corrupt(&mut frame));
        let ones: u32 = frame.iter().map(|b| b.count_ones()).sum();
        assert_eq!(ones, 1);
    }

    #[test]
    fn overrides_fall_back_to_globals() {
        let g = FaultConfig {
            loss: 0.1,
            delay: Duration::from_millis(5),
            jitter: Duration::ZERO,
            dup: 0.2,
            corrupt: 0.3,
        };
        let o = FaultOverrides {
            loss: Some(1.0),
            ..Default::default()
        };
        let r = o.over(g);
        assert_eq!(r.loss, 1.0);
        assert_eq!(r.dup, 0.2);
        assert_eq!(r.delay, Duration::from_millis(5));
    }
}
