//! Parameters digested into the numbers the stack and its controller use every step.

use super::{Flavor, ParamTable};
use crate::control::{Gains, Px4Gains};
use crate::model::QuadModel;

/// Parameters digested into the numbers the stack uses every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Tuning {
    pub(super) speed_xy: f64,
    pub(super) speed_up: f64,
    pub(super) speed_dn: f64,
    pub(super) tilt: f64,
    pub(super) yaw_rate: f64,
    pub(super) land_speed: f64,
    pub(super) land_alt_low: f64,
    pub(super) rtl_alt: f64,
    pub(super) rtl_speed: Option<f64>,
    pub(super) mission_speed: Option<f64>,
    pub(super) guided_timeout_s: f64,
    pub(super) offboard_loss_s: f64,
    pub(super) offboard_loss_action: i64,
    pub(super) disarm_delay_preflight_s: f64,
    pub(super) disarm_delay_land_s: f64,
    pub(super) takeoff_alt: f64,
    /// How far below its target a take-off counts as complete.
    pub(super) takeoff_alt_rad: f64,
    pub(super) wp_radius: f64,
    pub(super) arming_checks: bool,
}

impl Tuning {
    pub(super) fn from_params(flavor: Flavor, p: &ParamTable) -> Tuning {
        match flavor {
            Flavor::ArduPilot => {
                let rtl_speed = p.get_or("RTL_SPEED", 0.0) / 100.0;
                let land_high = p.get_or("LAND_SPEED_HIGH", 0.0) / 100.0;
                let speed_dn = p.get_or("WPNAV_SPEED_DN", 150.0) / 100.0;
                let delay = p.get_or("DISARM_DELAY", 10.0);
                Tuning {
                    speed_xy: p.get_or("WPNAV_SPEED", 1000.0) / 100.0,
                    speed_up: p.get_or("WPNAV_SPEED_UP", 250.0) / 100.0,
                    speed_dn: if land_high > 0.0 { land_high } else { speed_dn },
                    tilt: (p.get_or("ANGLE_MAX", 3000.0) / 100.0).to_radians(),
                    yaw_rate: (p.get_or("ATC_SLEW_YAW", 6000.0) / 100.0).to_radians(),
                    land_speed: p.get_or("LAND_SPEED", 50.0) / 100.0,
                    land_alt_low: p.get_or("LAND_ALT_LOW", 1000.0) / 100.0,
                    rtl_alt: p.get_or("RTL_ALT", 1500.0) / 100.0,
                    rtl_speed: (rtl_speed > 0.0).then_some(rtl_speed),
                    mission_speed: None,
                    guided_timeout_s: p.get_or("GUID_TIMEOUT", 3.0),
                    offboard_loss_s: f64::INFINITY,
                    offboard_loss_action: 1,
                    disarm_delay_preflight_s: delay,
                    disarm_delay_land_s: delay,
                    takeoff_alt: 2.0,
                    takeoff_alt_rad: 0.3,
                    wp_radius: p.get_or("WPNAV_RADIUS", 200.0) / 100.0,
                    arming_checks: p.get_or("ARMING_CHECK", 1.0) != 0.0,
                }
            }
            Flavor::Px4 => Tuning {
                speed_xy: p.get_or("MPC_XY_VEL_MAX", 12.0),
                speed_up: p.get_or("MPC_Z_VEL_MAX_UP", 3.0),
                speed_dn: p.get_or("MPC_Z_VEL_MAX_DN", 1.5),
                tilt: p.get_or("MPC_TILTMAX_AIR", 45.0).to_radians(),
                yaw_rate: p.get_or("MPC_YAWRAUTO_MAX", 45.0).to_radians(),
                land_speed: p.get_or("MPC_LAND_SPEED", 0.7),
                land_alt_low: p.get_or("MPC_LAND_ALT2", 5.0),
                rtl_alt: p.get_or("RTL_RETURN_ALT", 30.0),
                rtl_speed: None,
                mission_speed: Some(p.get_or("MPC_XY_CRUISE", 5.0)),
                guided_timeout_s: f64::INFINITY,
                offboard_loss_s: p.get_or("COM_OF_LOSS_T", 1.0),
                offboard_loss_action: p.get_or("COM_OBL_ACT", 1.0) as i64,
                disarm_delay_preflight_s: p.get_or("COM_DISARM_PRFLT", 10.0),
                disarm_delay_land_s: p.get_or("COM_DISARM_LAND", 2.0),
                takeoff_alt: p.get_or("MIS_TAKEOFF_ALT", 2.5),
                takeoff_alt_rad: p.get_or("NAV_MC_ALT_RAD", 0.8),
                wp_radius: p.get_or("NAV_ACC_RAD", 2.0),
                arming_checks: p.get_or("COM_ARM_WO_GPS", 0.0) == 0.0,
            },
        }
    }
}

/// The controller gains of a flavour in a behaviour. PX4 in OFFBOARD flies its position law
/// with the MPC_* gains on the raw setpoints (control/px4.rs); its own modes feed that
/// controller jerk-limited trajectories (flight tasks), which the shaped law with its ramps
/// stands for, as it does for every ArduPilot mode.
pub(super) fn controller_gains(
    flavor: Flavor,
    offboard: bool,
    model: &QuadModel,
    p: &ParamTable,
) -> Gains {
    match flavor {
        Flavor::Px4 if offboard => {
            let d = Px4Gains::default();
            Gains::px4(
                model,
                &Px4Gains {
                    xy_p: p.get_or("MPC_XY_P", d.xy_p),
                    z_p: p.get_or("MPC_Z_P", d.z_p),
                    xy_vel_p: p.get_or("MPC_XY_VEL_P_ACC", d.xy_vel_p),
                    xy_vel_i: p.get_or("MPC_XY_VEL_I_ACC", d.xy_vel_i),
                    xy_vel_d: p.get_or("MPC_XY_VEL_D_ACC", d.xy_vel_d),
                    z_vel_p: p.get_or("MPC_Z_VEL_P_ACC", d.z_vel_p),
                    z_vel_i: p.get_or("MPC_Z_VEL_I_ACC", d.z_vel_i),
                    z_vel_d: p.get_or("MPC_Z_VEL_D_ACC", d.z_vel_d),
                    veld_lp_hz: d.veld_lp_hz,
                    att_p: p.get_or("MC_ROLL_P", d.att_p),
                },
            )
        }
        _ => Gains::for_model(model),
    }
}
