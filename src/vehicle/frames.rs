//! Mission ENU ↔ vehicle frames (local NED, geodetic). Private stand-in for `crate::geo`
//! until the link engineer's module lands; the vehicle machine calls only these functions.

use nalgebra::Vector3;
use std::f64::consts::{FRAC_PI_2, PI};

/// WGS-84 semi-major axis (m) and first eccentricity squared.
const WGS84_A: f64 = 6_378_137.0;
const WGS84_E2: f64 = 6.694_379_990_14e-3;

/// ENU vector to NED (x north, y east, z down).
pub fn enu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// NED vector to ENU.
pub fn ned_to_enu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// Wraps an angle to (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let mut x = a % (2.0 * PI);
    if x <= -PI {
        x += 2.0 * PI;
    } else if x > PI {
        x -= 2.0 * PI;
    }
    x
}

/// ENU yaw (0 = east, anticlockwise) to NED yaw (0 = north, clockwise).
pub fn yaw_enu_to_ned(yaw: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw)
}

/// NED yaw to ENU yaw (the map is its own inverse).
pub fn yaw_ned_to_enu(yaw: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw)
}

/// A geodetic reference point (degrees, metres AMSL).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoPoint {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, metres.
    pub alt_m: f64,
}

fn radii(lat_rad: f64) -> (f64, f64) {
    let s = lat_rad.sin();
    let d = 1.0 - WGS84_E2 * s * s;
    let n = WGS84_A / d.sqrt();
    let m = WGS84_A * (1.0 - WGS84_E2) / (d * d.sqrt());
    (m, n)
}

/// ENU offset from `origin` to geodetic (local-tangent approximation, good to centimetres
/// over the few hundred metres of a patrol).
pub fn enu_to_geodetic(origin: &GeoPoint, enu: &Vector3<f64>) -> GeoPoint {
    let lat0 = origin.lat_deg.to_radians();
    let (m, n) = radii(lat0);
    GeoPoint {
        lat_deg: origin.lat_deg + (enu.y / (m + origin.alt_m)).to_degrees(),
        lon_deg: origin.lon_deg + (enu.x / ((n + origin.alt_m) * lat0.cos())).to_degrees(),
        alt_m: origin.alt_m + enu.z,
    }
}

/// Geodetic point to ENU offset from `origin` (inverse of [`enu_to_geodetic`]).
pub fn geodetic_to_enu(origin: &GeoPoint, p: &GeoPoint) -> Vector3<f64> {
    let lat0 = origin.lat_deg.to_radians();
    let (m, n) = radii(lat0);
    Vector3::new(
        (p.lon_deg - origin.lon_deg).to_radians() * (n + origin.alt_m) * lat0.cos(),
        (p.lat_deg - origin.lat_deg).to_radians() * (m + origin.alt_m),
        p.alt_m - origin.alt_m,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let o = GeoPoint {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 488.0,
        };
        let e = Vector3::new(120.0, -80.0, 35.0);
        let g = enu_to_geodetic(&o, &e);
        let back = geodetic_to_enu(&o, &g);
        assert!((back - e).norm() < 1e-6);
        // One arc-second of latitude is about 30.9 m.
        let g1 = enu_to_geodetic(&o, &Vector3::new(0.0, 30.87, 0.0));
        assert!(((g1.lat_deg - o.lat_deg) * 3600.0 - 1.0).abs() < 1e-2);
    }
}
