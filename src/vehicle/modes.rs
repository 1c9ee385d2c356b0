//! Autopilot flavours and their flight-mode encodings (docs/autopilot-contract.md §2).
//!
//! PX4 packs `(main << 16) | (sub << 24)` into `custom_mode`; ArduPilot Copter uses its mode
//! number. The machine compares modes only through [`Flavour::mode_of`] and [`ModeTarget`], so
//! the two encodings never leak into the control logic.

use std::fmt;

/// Which flight stack a vehicle runs, from HEARTBEAT.autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavour {
    /// MAV_AUTOPILOT_PX4 (12).
    Px4,
    /// MAV_AUTOPILOT_ARDUPILOTMEGA (3).
    ArduPilot,
}

impl Flavour {
    /// Flavour from the raw MAV_AUTOPILOT value; `None` for stacks we do not fly.
    pub fn from_autopilot(autopilot: u8) -> Option<Self> {
        match autopilot {
            12 => Some(Self::Px4),
            3 => Some(Self::ArduPilot),
            _ => None,
        }
    }

    /// The `custom_mode` value of a target mode in this flavour.
    pub fn custom_mode(self, target: ModeTarget) -> u32 {
        match self {
            Self::Px4 => {
                let (main, sub) = match target {
                    ModeTarget::Control => (6, 0),
                    ModeTarget::Hold => (4, 3),
                    ModeTarget::Rtl => (4, 5),
                    ModeTarget::Land => (4, 6),
                    ModeTarget::Takeoff => (4, 2),
                };
                px4_custom_mode(main, sub)
            }
            Self::ArduPilot => match target {
                ModeTarget::Control => 4,
                // BRAKE, as MAVSDK's `hold()`: stops and holds position until the next mode change.
                ModeTarget::Hold => 17,
                ModeTarget::Rtl => 6,
                ModeTarget::Land => 9,
                // ArduPilot takes off inside GUIDED.
                ModeTarget::Takeoff => 4,
            },
        }
    }

    /// Whether a heartbeat's `custom_mode` is the given target mode.
    pub fn is_mode(self, custom_mode: u32, target: ModeTarget) -> bool {
        match self {
            // Compare only main/sub: the low 16 bits are unused by PX4.
            Self::Px4 => custom_mode & 0xFFFF_0000 == self.custom_mode(target),
            Self::ArduPilot => custom_mode == self.custom_mode(target),
        }
    }

    /// A decoded, printable mode.
    pub fn mode_of(self, custom_mode: u32) -> FlightMode {
        FlightMode {
            flavour: self,
            custom_mode,
        }
    }

    /// DO_SET_MODE parameters (p1, p2, p3) that request `target`.
    ///
    /// p1 carries only CUSTOM_MODE_ENABLED: autopilots decode the mode from p2/p3.
    pub fn set_mode_params(self, target: ModeTarget) -> (f32, f32, f32) {
        let cm = self.custom_mode(target);
        match self {
            Self::Px4 => (1.0, ((cm >> 16) & 0xFF) as f32, ((cm >> 24) & 0xFF) as f32),
            Self::ArduPilot => (1.0, cm as f32, 0.0),
        }
    }
}

/// Builds a PX4 custom_mode from its main and sub modes.
pub fn px4_custom_mode(main: u8, sub: u8) -> u32 {
    (u32::from(main) << 16) | (u32::from(sub) << 24)
}

/// The modes the daemon asks for, independent of flavour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeTarget {
    /// PX4 OFFBOARD / ArduPilot GUIDED: the mode in which our setpoints are obeyed.
    Control,
    /// PX4 AUTO.LOITER / ArduPilot BRAKE.
    Hold,
    /// PX4 AUTO.RTL / ArduPilot RTL.
    Rtl,
    /// PX4 AUTO.LAND / ArduPilot LAND.
    Land,
    /// PX4 AUTO.TAKEOFF / ArduPilot GUIDED.
    Takeoff,
}

/// A flight mode as reported by a heartbeat, printable by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlightMode {
    /// Flavour used to decode `custom_mode`.
    pub flavour: Flavour,
    /// Raw HEARTBEAT.custom_mode.
    pub custom_mode: u32,
}

impl fmt::Display for FlightMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.flavour {
            Flavour::Px4 => {
                let main = (self.custom_mode >> 16) & 0xFF;
                let sub = (self.custom_mode >> 24) & 0xFF;
                let name = match (main, sub) {
                    (1, _) => "MANUAL",
                    (2, _) => "ALTCTL",
                    (3, _) => "POSCTL",
                    (4, 1) => "AUTO.READY",
                    (4, 2) => "AUTO.TAKEOFF",
                    (4, 3) => "AUTO.LOITER",
                    (4, 4) => "AUTO.MISSION",
                    (4, 5) => "AUTO.RTL",
                    (4, 6) => "AUTO.LAND",
                    (4, 7) => "AUTO.RTGS",
                    (4, 8) => "AUTO.FOLLOW_TARGET",
                    (5, _) => "ACRO",
                    (6, _) => "OFFBOARD",
                    (7, _) => "STABILIZED",
                    (8, _) => "RATTITUDE",
                    _ => return write!(f, "PX4({main},{sub})"),
                };
                f.write_str(name)
            }
            Flavour::ArduPilot => {
                let name = match self.custom_mode {
                    0 => "STABILIZE",
                    1 => "ACRO",
                    2 => "ALT_HOLD",
                    3 => "AUTO",
                    4 => "GUIDED",
                    5 => "LOITER",
                    6 => "RTL",
                    7 => "CIRCLE",
                    9 => "LAND",
                    16 => "POSHOLD",
                    17 => "BRAKE",
                    21 => "SMART_RTL",
                    n => return write!(f, "APM({n})"),
                };
                f.write_str(name)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_loiter_matches_contract_example() {
        assert_eq!(Flavour::Px4.custom_mode(ModeTarget::Hold), 50_593_792);
        assert!(Flavour::Px4.is_mode(0x0006_0000, ModeTarget::Control));
        assert!(!Flavour::Px4.is_mode(0x0304_0000, ModeTarget::Control));
        assert_eq!(Flavour::Px4.mode_of(0x0304_0000).to_string(), "AUTO.LOITER");
    }

    #[test]
    fn set_mode_params_decode_per_flavour() {
        assert_eq!(
            Flavour::Px4.set_mode_params(ModeTarget::Control),
            (1.0, 6.0, 0.0)
        );
        assert_eq!(
            Flavour::Px4.set_mode_params(ModeTarget::Rtl),
            (1.0, 4.0, 5.0)
        );
        assert_eq!(
            Flavour::ArduPilot.set_mode_params(ModeTarget::Control),
            (1.0, 4.0, 0.0)
        );
        assert_eq!(Flavour::ArduPilot.mode_of(17).to_string(), "BRAKE");
        assert_eq!(Flavour::from_autopilot(8), None);
    }
}
