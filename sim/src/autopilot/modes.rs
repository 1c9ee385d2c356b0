//! Flight modes of both flavours: their wire encoding and what the simulated stack does in them.

use super::Flavor;

/// What the flight stack does in a mode (several modes share one behaviour).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Behavior {
    /// Pilot-flown modes (STABILIZE, ACRO, MANUAL, STABILIZED). With no pilot in the loop the
    /// sim idles on the ground and holds position in the air.
    Manual,
    /// Hold position (ALT_HOLD, LOITER, POSHOLD, BRAKE, AUTO.LOITER, POSCTL, ALTCTL, ...).
    Hold,
    /// Follow external setpoints (ArduPilot GUIDED, PX4 OFFBOARD).
    Guided,
    /// Climb to the takeoff altitude, then hold (PX4 AUTO.TAKEOFF).
    Takeoff,
    /// Fly the uploaded mission (ArduPilot AUTO, PX4 AUTO.MISSION).
    Mission,
    /// Climb, return home, land, disarm.
    Rtl,
    /// Descend where we are, disarm on touchdown.
    Land,
}

/// One flight mode of a flavour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mode {
    /// pymavlink-style name (`GUIDED`, `AUTO.LOITER`, ...).
    pub name: &'static str,
    /// HEARTBEAT.custom_mode.
    pub custom_mode: u32,
    pub behavior: Behavior,
    /// Needs a position estimate (GPS fix) to be entered.
    pub needs_position: bool,
}

const fn m(name: &'static str, custom_mode: u32, behavior: Behavior, needs_position: bool) -> Mode {
    Mode {
        name,
        custom_mode,
        behavior,
        needs_position,
    }
}

/// PX4 custom_mode: main mode in byte 2, sub mode in byte 3.
// PX4: src/modules/commander/px4_custom_mode.h: union px4_custom_mode (main_mode, sub_mode).
pub const fn px4_custom_mode(main: u8, sub: u8) -> u32 {
    ((main as u32) << 16) | ((sub as u32) << 24)
}

use Behavior::*;

/// ArduPilot Copter modes (numbers as in ArduCopter's `Mode::Number`).
pub const ARDUPILOT_MODES: &[Mode] = &[
    m("STABILIZE", 0, Manual, false),
    m("ACRO", 1, Manual, false),
    m("ALT_HOLD", 2, Hold, false),
    m("AUTO", 3, Mission, true),
    m("GUIDED", 4, Guided, true),
    m("LOITER", 5, Hold, true),
    m("RTL", 6, Rtl, true),
    m("CIRCLE", 7, Hold, true),
    m("LAND", 9, Land, false),
    m("POSHOLD", 16, Hold, true),
    m("BRAKE", 17, Hold, true),
    m("SMART_RTL", 21, Rtl, true),
];

/// PX4 multicopter modes.
pub const PX4_MODES: &[Mode] = &[
    m("MANUAL", px4_custom_mode(1, 0), Manual, false),
    m("ALTCTL", px4_custom_mode(2, 0), Hold, false),
    m("POSCTL", px4_custom_mode(3, 0), Hold, true),
    m("AUTO.READY", px4_custom_mode(4, 1), Hold, true),
    m("AUTO.TAKEOFF", px4_custom_mode(4, 2), Takeoff, true),
    m("AUTO.LOITER", px4_custom_mode(4, 3), Hold, true),
    m("AUTO.MISSION", px4_custom_mode(4, 4), Mission, true),
    m("AUTO.RTL", px4_custom_mode(4, 5), Rtl, true),
    m("AUTO.LAND", px4_custom_mode(4, 6), Land, false),
    m("ACRO", px4_custom_mode(5, 0), Manual, false),
    m("OFFBOARD", px4_custom_mode(6, 0), Guided, true),
    m("STABILIZED", px4_custom_mode(7, 0), Manual, false),
];

pub fn table(flavor: Flavor) -> &'static [Mode] {
    match flavor {
        Flavor::ArduPilot => ARDUPILOT_MODES,
        Flavor::Px4 => PX4_MODES,
    }
}

/// Look a mode up by its HEARTBEAT custom_mode. For PX4 an AUTO main mode with sub mode 0 is
/// read as AUTO.LOITER (what PX4 does with it).
pub fn by_custom_mode(flavor: Flavor, custom_mode: u32) -> Option<Mode> {
    let cm = match flavor {
        Flavor::Px4 if custom_mode == px4_custom_mode(4, 0) => px4_custom_mode(4, 3),
        Flavor::Px4 => custom_mode & 0xFFFF_0000,
        Flavor::ArduPilot => custom_mode,
    };
    table(flavor).iter().copied().find(|m| m.custom_mode == cm)
}

/// Look a mode up by name (case-insensitive).
pub fn by_name(flavor: Flavor, name: &str) -> Option<Mode> {
    table(flavor)
        .iter()
        .copied()
        .find(|m| m.name.eq_ignore_ascii_case(name))
}

/// The mode a flavour wants for a behaviour when the stack itself switches (failsafes,
/// end of takeoff, end of mission, `MAV_CMD_NAV_*` commands).
pub fn for_behavior(flavor: Flavor, b: Behavior) -> Mode {
    let name = match (flavor, b) {
        (Flavor::ArduPilot, Manual) => "STABILIZE",
        (Flavor::ArduPilot, Hold) => "LOITER",
        (Flavor::ArduPilot, Guided) | (Flavor::ArduPilot, Takeoff) => "GUIDED",
        (Flavor::ArduPilot, Mission) => "AUTO",
        (Flavor::ArduPilot, Rtl) => "RTL",
        (Flavor::ArduPilot, Land) => "LAND",
        (Flavor::Px4, Manual) => "MANUAL",
        (Flavor::Px4, Hold) => "AUTO.LOITER",
        (Flavor::Px4, Guided) => "OFFBOARD",
        (Flavor::Px4, Takeoff) => "AUTO.TAKEOFF",
        (Flavor::Px4, Mission) => "AUTO.MISSION",
        (Flavor::Px4, Rtl) => "AUTO.RTL",
        (Flavor::Px4, Land) => "AUTO.LAND",
    };
    // Every name above is in its table (checked by a test), the fallback never runs.
    by_name(flavor, name).unwrap_or(table(flavor)[0])
}

/// The mode a vehicle boots in.
pub fn boot_mode(flavor: Flavor) -> Mode {
    match flavor {
        Flavor::ArduPilot => for_behavior(flavor, Manual),
        // PX4: commander boots in AUTO.LOITER (Hold) on a multicopter without RC (what SITL's
        // heartbeat shows; contract notes).
        Flavor::Px4 => for_behavior(flavor, Hold),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_loiter_encoding_matches_the_contract() {
        let m = by_name(Flavor::Px4, "AUTO.LOITER").expect("in table");
        assert_eq!(m.custom_mode, 50_593_792);
        assert_eq!(boot_mode(Flavor::Px4), m);
        assert_eq!(
            by_custom_mode(Flavor::Px4, px4_custom_mode(6, 0)).map(|m| m.name),
            Some("OFFBOARD")
        );
    }

    #[test]
    fn every_behavior_has_a_mode_in_both_flavours() {
        for f in [Flavor::ArduPilot, Flavor::Px4] {
            for b in [Manual, Hold, Guided, Takeoff, Mission, Rtl, Land] {
                let m = for_behavior(f, b);
                let expected = if f == Flavor::ArduPilot && b == Takeoff {
                    Guided
                } else {
                    b
                };
                assert_eq!(m.behavior, expected, "{f:?} {b:?}");
            }
        }
        assert_eq!(boot_mode(Flavor::ArduPilot).name, "STABILIZE");
    }
}
