//! The daemon's own run-time settings, exposed through the MAVLink parameter protocol.
//!
//! All values are REAL32 on the wire. A change is validated here; what it does to the
//! vehicles (re-plan with a blend, re-time, new rate) is the fleet's business.

use std::fmt;

/// Yaw policy selectable at run time (HP_YAW_MODE): the mission's type, whose
/// `param_index`/`from_param_index` are the parameter's values.
pub use crate::mission::YawMode;

/// The settings behind the HP_* parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// HP_SCALE: metres per map unit (re-plans, blended).
    pub scale: f64,
    /// HP_SPEED: cruise speed, m/s (re-times smoothly).
    pub speed: f64,
    /// HP_RATE_HZ: setpoint rate, 2..100 Hz.
    pub rate_hz: f64,
    /// HP_YAW_MODE.
    pub yaw_mode: YawMode,
    /// HP_START_TOW: GPS time of week (whole s) at which every plan clock reads 0; −1: each
    /// vehicle starts when it reaches its first point.
    pub start_tow: Option<u32>,
    /// HP_FF: send the adaptive feed-forward's correction (1, default) or not (0).
    pub feedforward: bool,
}

/// One parameter of [`Settings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// HP_SCALE.
    Scale,
    /// HP_SPEED.
    Speed,
    /// HP_RATE_HZ.
    RateHz,
    /// HP_YAW_MODE.
    YawMode,
    /// HP_START_TOW.
    StartTow,
    /// HP_FF.
    FeedForward,
}

/// All parameters, in PARAM_VALUE index order.
pub const PARAMS: [Param; 6] = [
    Param::Scale,
    Param::Speed,
    Param::RateHz,
    Param::YawMode,
    Param::StartTow,
    Param::FeedForward,
];

impl Param {
    /// The on-wire name (≤ 16 characters).
    pub fn name(self) -> &'static str {
        match self {
            Self::Scale => "HP_SCALE",
            Self::Speed => "HP_SPEED",
            Self::RateHz => "HP_RATE_HZ",
            Self::YawMode => "HP_YAW_MODE",
            Self::StartTow => "HP_START_TOW",
            Self::FeedForward => "HP_FF",
        }
    }

    /// Looks a parameter up by its wire name.
    pub fn from_name(name: &str) -> Option<Self> {
        PARAMS.into_iter().find(|p| p.name() == name)
    }

    /// Position in [`PARAMS`].
    pub fn index(self) -> u16 {
        PARAMS.iter().position(|p| *p == self).unwrap_or(0) as u16
    }

    fn range(self) -> (f64, f64) {
        match self {
            Self::Scale => (0.01, 1000.0),
            Self::Speed => (0.1, 50.0),
            Self::RateHz => (2.0, 100.0),
            Self::YawMode => (0.0, 2.0),
            // A GPS week has 604800 s; f32 holds every whole second of it exactly.
            Self::StartTow => (-1.0, 604_799.0),
            Self::FeedForward => (0.0, 1.0),
        }
    }
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a PARAM_SET was refused (the echo then carries the unchanged value).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// Not a finite number, or outside the allowed range.
    #[error("{param} = {value} outside [{min}, {max}]")]
    OutOfRange {
        /// Which parameter.
        param: Param,
        /// The refused value.
        value: f32,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
    /// HP_START_TOW past, or more than an hour ahead, of the vehicles' GPS time.
    #[error("HP_START_TOW: {0}")]
    StartTime(crate::vehicle::gps_time::StartTimeError),
}

impl Settings {
    /// Current value as sent in PARAM_VALUE.
    pub fn get(&self, p: Param) -> f32 {
        match p {
            Param::Scale => self.scale as f32,
            Param::Speed => self.speed as f32,
            Param::RateHz => self.rate_hz as f32,
            Param::YawMode => f32::from(self.yaw_mode.param_index()),
            Param::StartTow => self.start_tow.map_or(-1.0, |t| t as f32),
            Param::FeedForward => f32::from(u8::from(self.feedforward)),
        }
    }

    /// Validates and applies a new value; `Ok(true)` when it changed.
    pub fn set(&mut self, p: Param, value: f32) -> Result<bool, ParamError> {
        let (min, max) = p.range();
        let v = f64::from(value);
        if !v.is_finite() || v < min || v > max {
            return Err(ParamError::OutOfRange {
                param: p,
                value,
                min,
                max,
            });
        }
        let before = *self;
        let out_of_range = ParamError::OutOfRange {
            param: p,
            value,
            min,
            max,
        };
        match p {
            Param::Scale => self.scale = v,
            Param::Speed => self.speed = v,
            Param::RateHz => self.rate_hz = v,
            Param::YawMode => {
                let i = v.round() as u8;
                // The same mode again keeps its fixed heading (no change, no re-plan).
                if i != self.yaw_mode.param_index() {
                    self.yaw_mode = YawMode::from_param_index(i).ok_or(out_of_range)?;
                }
            }
            // Whole seconds, or −1 (off).
            Param::StartTow if v.fract() != 0.0 => return Err(out_of_range),
            Param::StartTow => self.start_tow = (v >= 0.0).then_some(v as u32),
            // 0 or 1.
            Param::FeedForward if v.fract() != 0.0 => return Err(out_of_range),
            Param::FeedForward => self.feedforward = v == 1.0,
        }
        Ok(before != *self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> Settings {
        Settings {
            scale: 10.0,
            speed: 5.0,
            rate_hz: 20.0,
            yaw_mode: YawMode::FaceAxis,
            start_tow: None,
            feedforward: true,
        }
    }

    #[test]
    fn names_fit_param_id_and_round_trip() {
        for p in PARAMS {
            assert!(p.name().len() <= 16);
            assert_eq!(Param::from_name(p.name()), Some(p));
            assert_eq!(PARAMS[usize::from(p.index())], p);
        }
    }

    #[test]
    fn out_of_range_and_nan_are_refused_without_change() {
        let mut s = settings();
        assert!(s.set(Param::RateHz, 150.0).is_err());
        assert!(s.set(Param::RateHz, 1.0).is_err());
        assert!(s.set(Param::Scale, f32::NAN).is_err());
        assert!(s.set(Param::YawMode, 3.0).is_err());
        assert_eq!(s, settings());
        assert_eq!(s.set(Param::RateHz, 50.0), Ok(true));
        assert_eq!(s.set(Param::RateHz, 50.0), Ok(false));
        assert_eq!(s.set(Param::YawMode, 2.0), Ok(true));
        assert_eq!(s.get(Param::YawMode), 2.0);
    }

    #[test]
    fn yaw_mode_again_keeps_the_missions_fixed_heading() {
        let mut s = Settings {
            yaw_mode: YawMode::Fixed(0.5),
            ..settings()
        };
        assert_eq!(s.get(Param::YawMode), 2.0);
        assert_eq!(s.set(Param::YawMode, 2.0), Ok(false));
        assert_eq!(s.yaw_mode, YawMode::Fixed(0.5));
        assert_eq!(s.set(Param::YawMode, 1.0), Ok(true));
        assert_eq!(s.yaw_mode, YawMode::AlongTrack);
        for i in 0..3 {
            let m = YawMode::from_param_index(i).map(YawMode::param_index);
            assert_eq!(m, Some(i));
        }
        assert_eq!(YawMode::from_param_index(3), None);
    }

    #[test]
    fn start_tow_takes_whole_seconds_of_the_week_or_minus_one() {
        let mut s = settings();
        assert_eq!(s.get(Param::StartTow), -1.0);
        assert_eq!(s.set(Param::StartTow, 604_799.0), Ok(true));
        assert_eq!(s.start_tow, Some(604_799));
        assert_eq!(s.get(Param::StartTow), 604_799.0);
        for bad in [0.5, -0.5, 604_800.0, -2.0, f32::INFINITY] {
            assert!(s.set(Param::StartTow, bad).is_err(), "{bad}");
        }
        assert_eq!(s.set(Param::StartTow, -1.0), Ok(true));
        assert_eq!(s.start_tow, None);
    }

    #[test]
    fn feedforward_is_on_or_off() {
        let mut s = settings();
        assert_eq!(s.get(Param::FeedForward), 1.0);
        assert_eq!(Param::from_name("HP_FF"), Some(Param::FeedForward));
        for bad in [0.5, -1.0, 2.0, f32::NAN] {
            assert!(s.set(Param::FeedForward, bad).is_err(), "{bad}");
        }
        assert_eq!(s.set(Param::FeedForward, 0.0), Ok(true));
        assert!(!s.feedforward);
        assert_eq!(s.get(Param::FeedForward), 0.0);
        assert_eq!(s.set(Param::FeedForward, 1.0), Ok(true));
        assert!(s.feedforward);
    }
}
