//! Mission ENU ↔ vehicle frames, as the vehicle machine needs them: a thin adapter over
//! [`crate::geo`] (the one place the conversions live), plus yaw helpers.

use crate::geo;
use nalgebra::Vector3;

pub use crate::geo::GeoPoint;

/// ENU vector to NED (x north, y east, z down).
pub fn enu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    geo::enu_to_ned(*v)
}

/// NED vector to ENU.
pub fn ned_to_enu(v: &Vector3<f64>) -> Vector3<f64> {
    geo::ned_to_enu(*v)
}

/// Wraps an angle to (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    geo::wrap_pi(a)
}

/// ENU yaw (0 = east, anticlockwise) to NED yaw (0 = north, clockwise).
pub fn yaw_enu_to_ned(yaw: f64) -> f64 {
    geo::yaw_enu_to_ned(yaw)
}

/// NED yaw to ENU yaw.
pub fn yaw_ned_to_enu(yaw: f64) -> f64 {
    geo::yaw_ned_to_enu(yaw)
}

/// Mission-ENU offset from `origin` to geodetic.
pub fn enu_to_geodetic(origin: &GeoPoint, enu: &Vector3<f64>) -> GeoPoint {
    geo::LocalLevelFrame::new(*origin).enu_to_geodetic(*enu)
}

/// Geodetic point to mission-ENU offset from `origin`.
pub fn geodetic_to_enu(origin: &GeoPoint, p: &GeoPoint) -> Vector3<f64> {
    geo::LocalLevelFrame::new(*origin).geodetic_to_enu(*p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn enu_ned_round_trip_and_axes() {
        let v = Vector3::new(1.0, 2.0, 3.0);
        assert_eq!(enu_to_ned(&v), Vector3::new(2.0, 1.0, -3.0));
        assert_eq!(ned_to_enu(&enu_to_ned(&v)), v);
        // East in ENU (0) is 90° in NED; north (π/2) is 0.
        assert!((yaw_enu_to_ned(0.0) - FRAC_PI_2).abs() < 1e-12);
        assert!(yaw_enu_to_ned(FRAC_PI_2).abs() < 1e-12);
        assert!((yaw_ned_to_enu(yaw_enu_to_ned(2.5)) - 2.5).abs() < 1e-12);
    }

    #[test]
    fn geodetic_round_trip() {
        let o = GeoPoint::new(47.397742, 8.545594, 488.0);
        let e = Vector3::new(120.0, -80.0, 35.0);
        let g = enu_to_geodetic(&o, &e);
        assert!((geodetic_to_enu(&o, &g) - e).norm() < 1e-4);
        // Relative altitude is the plain altitude difference.
        assert!((g.alt_m - 523.0).abs() < 1e-6);
    }
}
