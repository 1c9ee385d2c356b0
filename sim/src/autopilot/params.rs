//! Parameter tables of the two flavours and their wire encodings.
//!
//! Values are kept as `f64` in engineering units of the real autopilot (ArduPilot speeds in
//! cm/s, angles in centidegrees; PX4 in m/s and degrees), so that scripts written for SITL set
//! the same numbers here.

use super::Flavor;

/// Storage type of a parameter, as reported in PARAM_VALUE.param_type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    Int8,
    Int16,
    Int32,
    Real32,
}

impl ParamKind {
    pub fn is_int(self) -> bool {
        !matches!(self, ParamKind::Real32)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub name: &'static str,
    pub value: f64,
    pub kind: ParamKind,
    /// Allowed range; PARAM_SET values are clamped into it.
    pub min: f64,
    pub max: f64,
}

/// The parameter table of one vehicle.
#[derive(Debug, Clone)]
pub struct ParamTable {
    params: Vec<Param>,
}

const fn p(name: &'static str, value: f64, kind: ParamKind, min: f64, max: f64) -> Param {
    Param {
        name,
        value,
        kind,
        min,
        max,
    }
}

use ParamKind::{Int16, Int32, Int8, Real32};

fn ardupilot_table(sysid: u8) -> Vec<Param> {
    vec![
        p("SYSID_THISMAV", f64::from(sysid), Int16, 1.0, 255.0),
        p("SYSID_MYGCS", 255.0, Int16, 1.0, 255.0),
        p("FRAME_CLASS", 1.0, Int8, 0.0, 20.0),
        p("ARMING_CHECK", 1.0, Int32, 0.0, 1.0e6),
        p("WPNAV_SPEED", 1000.0, Real32, 20.0, 2000.0),
        p("WPNAV_SPEED_UP", 250.0, Real32, 10.0, 1000.0),
        p("WPNAV_SPEED_DN", 150.0, Real32, 10.0, 500.0),
        p("WPNAV_ACCEL", 250.0, Real32, 50.0, 500.0),
        p("WPNAV_RADIUS", 200.0, Real32, 5.0, 1000.0),
        p("ANGLE_MAX", 3000.0, Int16, 1000.0, 8000.0),
        p("RTL_ALT", 1500.0, Int32, 200.0, 300_000.0),
        p("RTL_SPEED", 0.0, Int16, 0.0, 2000.0),
        p("DISARM_DELAY", 10.0, Int8, 0.0, 127.0),
        p("LAND_SPEED", 50.0, Int16, 30.0, 200.0),
        p("LAND_SPEED_HIGH", 0.0, Int16, 0.0, 500.0),
        p("LAND_ALT_LOW", 1000.0, Int16, 100.0, 10_000.0),
        p("GUID_TIMEOUT", 3.0, Real32, 0.1, 5.0),
        p("PILOT_SPEED_UP", 250.0, Int16, 50.0, 500.0),
        p("ATC_SLEW_YAW", 6000.0, Real32, 500.0, 18000.0),
        p("SR0_POSITION", 0.0, Int16, 0.0, 50.0),
        p("SR0_EXTRA1", 0.0, Int16, 0.0, 50.0),
    ]
}

// PX4: defaults of v1.15's module params (mc_pos_control/multicopter_*_params.c,
// navigator/navigator_params.c, mission_params.c, rtl_params.c, commander_params.c); checked
// today: MIS_TAKEOFF_ALT 2.5, NAV_MC_ALT_RAD 0.8, COM_OF_LOSS_T 1.0. COM_OBL_ACT is the
// pre-1.14 name (v1.15: COM_OBL_RC_ACT), RTL_RETURN_ALT's default was not checked (§7).
fn px4_table(sysid: u8) -> Vec<Param> {
    vec![
        p("MAV_SYS_ID", f64::from(sysid), Int32, 1.0, 250.0),
        p("MAV_TYPE", 2.0, Int32, 0.0, 40.0),
        p("MIS_TAKEOFF_ALT", 2.5, Real32, 0.0, 1000.0),
        p("MPC_XY_VEL_MAX", 12.0, Real32, 0.0, 20.0),
        p("MPC_XY_CRUISE", 5.0, Real32, 3.0, 20.0),
        p("MPC_Z_VEL_MAX_UP", 3.0, Real32, 0.5, 8.0),
        p("MPC_Z_VEL_MAX_DN", 1.5, Real32, 0.5, 4.0),
        p("MPC_ACC_HOR", 3.0, Real32, 2.0, 15.0),
        // Position-controller gains (mc_pos_control); OFFBOARD setpoints meet them directly.
        p("MPC_XY_P", 0.95, Real32, 0.0, 2.0),
        p("MPC_Z_P", 1.0, Real32, 0.1, 1.5),
        p("MPC_XY_VEL_P_ACC", 1.8, Real32, 1.2, 5.0),
        p("MPC_XY_VEL_I_ACC", 0.4, Real32, 0.0, 60.0),
        p("MPC_XY_VEL_D_ACC", 0.2, Real32, 0.1, 2.0),
        p("MPC_Z_VEL_P_ACC", 4.0, Real32, 2.0, 15.0),
        p("MPC_Z_VEL_I_ACC", 2.0, Real32, 0.2, 3.0),
        p("MPC_Z_VEL_D_ACC", 0.0, Real32, 0.0, 2.0),
        p("MC_ROLL_P", 6.5, Real32, 0.0, 12.0),
        p("MPC_TILTMAX_AIR", 45.0, Real32, 20.0, 89.0),
        p("MPC_LAND_SPEED", 0.7, Real32, 0.6, 3.0),
        p("MPC_LAND_ALT2", 5.0, Real32, 0.0, 122.0),
        p("MPC_YAWRAUTO_MAX", 45.0, Real32, 5.0, 360.0),
        p("NAV_ACC_RAD", 2.0, Real32, 0.05, 200.0),
        // Altitude acceptance of a multicopter: the take-off is "reached" this far below.
        p("NAV_MC_ALT_RAD", 0.8, Real32, 0.05, 200.0),
        p("COM_OF_LOSS_T", 1.0, Real32, 0.0, 60.0),
        p("COM_OBL_ACT", 1.0, Int32, 0.0, 2.0),
        p("COM_DISARM_PRFLT", 10.0, Real32, -1.0, 20.0),
        p("COM_DISARM_LAND", 2.0, Real32, -1.0, 20.0),
        p("RTL_RETURN_ALT", 30.0, Real32, 0.0, 150.0),
        p("RTL_DESCEND_ALT", 30.0, Real32, 2.0, 100.0),
        p("COM_ARM_WO_GPS", 0.0, Int32, 0.0, 1.0),
    ]
}

impl ParamTable {
    pub fn for_flavor(flavor: Flavor, sysid: u8) -> ParamTable {
        let params = match flavor {
            Flavor::ArduPilot => ardupilot_table(sysid),
            Flavor::Px4 => px4_table(sysid),
        };
        ParamTable { params }
    }

    pub fn len(&self) -> usize {
        self.params.len()
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = &Param> {
        self.params.iter()
    }

    /// Index of a parameter by name (MAVLink names are upper case; match case-insensitively).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.params
            .iter()
            .position(|p| p.name.eq_ignore_ascii_case(name))
    }

    pub fn by_index(&self, index: usize) -> Option<&Param> {
        self.params.get(index)
    }

    /// Value by name; `None` if the table has no such parameter.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.index_of(name).map(|i| self.params[i].value)
    }

    /// Value by name, or `fallback` when the flavour lacks it (keeps callers total).
    pub fn get_or(&self, name: &str, fallback: f64) -> f64 {
        self.get(name).unwrap_or(fallback)
    }

    /// Set by name: integers are rounded, everything is clamped into the parameter's range
    /// and non-finite values are refused. Returns the index of the changed parameter.
    pub fn set(&mut self, name: &str, value: f64) -> Option<usize> {
        if !value.is_finite() {
            return None;
        }
        let i = self.index_of(name)?;
        let p = &mut self.params[i];
        let v = if p.kind.is_int() {
            value.round()
        } else {
            value
        };
        p.value = v.clamp(p.min, p.max);
        Some(i)
    }

    /// The float that goes into PARAM_VALUE.param_value: PX4 puts integers bytewise into the
    /// field, ArduPilot casts them (C cast).
    pub fn encode(flavor: Flavor, param: &Param) -> f32 {
        match (flavor, param.kind.is_int()) {
            // PX4: mavlink_parameters.cpp sends INT32 bytewise (capability PARAM_ENCODE_BYTEWISE).
            (Flavor::Px4, true) => f32::from_bits((param.value as i32) as u32),
            _ => param.value as f32,
        }
    }

    /// Decode PARAM_SET.param_value for a parameter of kind `kind` as the flavour's clients
    /// send it (MAVSDK/QGC encode PX4 integers bytewise).
    pub fn decode(flavor: Flavor, kind: ParamKind, wire: f32) -> f64 {
        match (flavor, kind) {
            (Flavor::Px4, k) if k.is_int() => {
                // A bytewise INT32 is a float with the int's bits. A client that cast instead
                // (pymavlink without care) sends a "normal" float; accept that too when the
                // bit pattern is obviously not a small integer.
                let bits = wire.to_bits() as i32;
                if wire.is_finite() && wire.fract() == 0.0 && wire.abs() >= 1.0 {
                    f64::from(wire)
                } else {
                    f64::from(bits)
                }
            }
            _ => f64::from(wire),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_ints_are_bytewise_and_round_trip() {
        let t = ParamTable::for_flavor(Flavor::Px4, 7);
        let i = t.index_of("MAV_SYS_ID").expect("present");
        let p = t.by_index(i).expect("present");
        let wire = ParamTable::encode(Flavor::Px4, p);
        assert_eq!(wire.to_bits(), 7);
        assert_eq!(ParamTable::decode(Flavor::Px4, ParamKind::Int32, wire), 7.0);
        // A plain cast float is understood too.
        assert_eq!(ParamTable::decode(Flavor::Px4, ParamKind::Int32, 2.0), 2.0);
        // A bytewise zero is +0.0 either way.
        assert_eq!(ParamTable::decode(Flavor::Px4, ParamKind::Int32, 0.0), 0.0);
    }

    #[test]
    fn ardupilot_ints_are_cast() {
        let t = ParamTable::for_flavor(Flavor::ArduPilot, 3);
        let p = t
            .by_index(t.index_of("RTL_ALT").expect("present"))
            .expect("present");
        assert_eq!(ParamTable::encode(Flavor::ArduPilot, p), 1500.0);
    }

    #[test]
    fn set_clamps_rounds_and_refuses_nan() {
        let mut t = ParamTable::for_flavor(Flavor::ArduPilot, 1);
        assert!(t.set("WPNAV_SPEED", 1.0e9).is_some());
        assert_eq!(t.get("WPNAV_SPEED"), Some(2000.0));
        assert!(t.set("disarm_delay", 4.6).is_some());
        assert_eq!(t.get("DISARM_DELAY"), Some(5.0));
        assert!(t.set("WPNAV_SPEED", f64::NAN).is_none());
        assert!(t.set("NO_SUCH_PARAM", 1.0).is_none());
    }
}
