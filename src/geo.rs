//! Frame conversions between the mission frame and what autopilots speak.
//!
//! * **Mission frame**: ENU metres (x east, y north, z up) with the origin at the base of the
//!   structure's axis; yaw in ENU radians (0 = east, anticlockwise positive).
//! * **Vehicle local frame**: MAVLink `MAV_FRAME_LOCAL_NED` (x north, y east, z down) relative to
//!   the vehicle's home / EKF origin; yaw in NED radians (0 = north, clockwise positive).
//! * **Geodetic**: WGS-84 latitude/longitude in degrees and altitude in metres (use the same
//!   altitude datum for the origin and the points: AMSL with AMSL, or relative with relative).
//!
//! The planner never sees NED or lat/lon: these conversions happen in the daemon only, and
//! the classic ENU/NED mistakes (a missing 90° in yaw, z sign) live and are tested here.

use nalgebra::Vector3;
use std::f64::consts::{PI, TAU};

pub use crate::mavio::{ComponentId, SystemId};

/// WGS-84 semi-major axis (m).
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 first eccentricity squared.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// Wraps an angle to (−π, π].
pub fn wrap_pi(angle: f64) -> f64 {
    if !angle.is_finite() {
        return angle;
    }
    let mut a = angle.rem_euclid(TAU); // [0, 2π)
    if a > PI {
        a -= TAU;
    }
    a
}

/// ENU vector (east, north, up) to NED (north, east, down). Works for positions, velocities and
/// accelerations alike (the map is its own inverse up to the order of the components).
pub fn enu_to_ned(v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// NED vector (north, east, down) to ENU (east, north, up).
pub fn ned_to_enu(v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// ENU yaw (0 = east, anticlockwise) to NED yaw (0 = north, clockwise), wrapped to (−π, π].
pub fn yaw_enu_to_ned(yaw_enu: f64) -> f64 {
    wrap_pi(PI / 2.0 - yaw_enu)
}

/// NED yaw (0 = north, clockwise) to ENU yaw (0 = east, anticlockwise), wrapped to (−π, π].
pub fn yaw_ned_to_enu(yaw_ned: f64) -> f64 {
    wrap_pi(PI / 2.0 - yaw_ned)
}

/// Mission-frame position (ENU, structure origin) to the vehicle's local NED position, given
/// where the vehicle's home (its local NED origin) sits in the mission frame.
pub fn mission_to_local_ned(pos_enu: Vector3<f64>, home_enu: Vector3<f64>) -> Vector3<f64> {
    enu_to_ned(pos_enu - home_enu)
}

/// Vehicle local NED position back to the mission frame (inverse of [`mission_to_local_ned`]).
pub fn local_ned_to_mission(pos_ned: Vector3<f64>, home_enu: Vector3<f64>) -> Vector3<f64> {
    ned_to_enu(pos_ned) + home_enu
}

/// A geodetic position: WGS-84 latitude and longitude in degrees, altitude in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoPoint {
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Altitude, metres (same datum as the origin it is compared with).
    pub alt_m: f64,
}

impl GeoPoint {
    /// Builds a point from degrees and metres.
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Self {
            lat_deg,
            lon_deg,
            alt_m,
        }
    }

    /// Latitude and longitude in MAVLink's `degE7` integers (as in `*_GLOBAL_INT` messages).
    /// Out-of-range values saturate (they cannot come from a valid point).
    pub fn to_deg_e7(&self) -> (i32, i32) {
        let c = |d: f64| (d * 1e7).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        (c(self.lat_deg), c(self.lon_deg))
    }

    /// Builds a point from MAVLink `degE7` latitude/longitude and an altitude in metres.
    pub fn from_deg_e7(lat_e7: i32, lon_e7: i32, alt_m: f64) -> Self {
        Self::new(f64::from(lat_e7) * 1e-7, f64::from(lon_e7) * 1e-7, alt_m)
    }
}

/// Local level frame around a geodetic origin, for lat/lon/alt ↔ local NED.
///
/// Horizontal: the exact WGS-84 tangent-plane (ECEF rotated to ENU at the origin) coordinates of
/// the point taken at the origin's altitude; vertical: the plain altitude difference, as
/// autopilots treat relative altitude (a true tangent plane would put a point 2 km away and at
/// the same altitude 0.31 m "above" the plane, which would make setpoints sag with distance).
/// Within a few km the horizontal part agrees with the azimuthal-equidistant projection PX4 uses
/// to well under a millimetre. The inverse is solved by Newton iteration on the forward map, so
/// both directions agree to micrometres (tested at 2 km: within 1 cm of the closed forms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalLevelFrame {
    origin: GeoPoint,
    origin_ecef: Vector3<f64>,
    sin_lat: f64,
    cos_lat: f64,
    sin_lon: f64,
    cos_lon: f64,
}

impl LocalLevelFrame {
    /// Frame with its origin at `origin` (NED (0,0,0) there).
    pub fn new(origin: GeoPoint) -> Self {
        let (sin_lat, cos_lat) = origin.lat_deg.to_radians().sin_cos();
        let (sin_lon, cos_lon) = origin.lon_deg.to_radians().sin_cos();
        Self {
            origin,
            origin_ecef: geodetic_to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m),
            sin_lat,
            cos_lat,
            sin_lon,
            cos_lon,
        }
    }

    /// The origin of the frame.
    pub fn origin(&self) -> GeoPoint {
        self.origin
    }

    /// Horizontal (east, north) of a lat/lon taken at the origin's altitude.
    fn east_north(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let d = geodetic_to_ecef(lat_deg, lon_deg, self.origin.alt_m) - self.origin_ecef;
        let east = -self.sin_lon * d.x + self.cos_lon * d.y;
        let north = -self.sin_lat * self.cos_lon * d.x - self.sin_lat * self.sin_lon * d.y
            + self.cos_lat * d.z;
        (east, north)
    }

    /// Geodetic point to local NED metres.
    pub fn geodetic_to_ned(&self, p: GeoPoint) -> Vector3<f64> {
        let (east, north) = self.east_north(p.lat_deg, p.lon_deg);
        Vector3::new(north, east, self.origin.alt_m - p.alt_m)
    }

    /// Local NED metres to a geodetic point.
    pub fn ned_to_geodetic(&self, ned: Vector3<f64>) -> GeoPoint {
        let alt_m = self.origin.alt_m - ned.z;
        let (m, n) = radii(self.origin.lat_deg.to_radians());
        let h = self.origin.alt_m;
        // Equirectangular first guess, then Newton steps with the local scale as Jacobian
        // (the forward map is smooth and nearly linear here: 3 steps reach micrometres).
        let scale_n = (m + h).recip().to_degrees();
        let scale_e = ((n + h) * self.cos_lat.max(1e-12)).recip().to_degrees();
        let mut lat = self.origin.lat_deg + ned.x * scale_n;
        let mut lon = self.origin.lon_deg + ned.y * scale_e;
        for _ in 0..6 {
            let (e, nn) = self.east_north(lat, lon);
            let (de, dn) = (ned.y - e, ned.x - nn);
            lat += dn * scale_n;
            lon += de * scale_e;
            if de.abs() < 1e-7 && dn.abs() < 1e-7 {
                break;
            }
        }
        GeoPoint::new(lat, wrap_deg_180(lon), alt_m)
    }

    /// Geodetic point to local ENU metres (the mission frame when the origin is the structure).
    pub fn geodetic_to_enu(&self, p: GeoPoint) -> Vector3<f64> {
        ned_to_enu(self.geodetic_to_ned(p))
    }

    /// Local ENU metres to a geodetic point.
    pub fn enu_to_geodetic(&self, enu: Vector3<f64>) -> GeoPoint {
        self.ned_to_geodetic(enu_to_ned(enu))
    }
}

fn wrap_deg_180(lon: f64) -> f64 {
    wrap_pi(lon.to_radians()).to_degrees()
}

/// Meridional (M) and prime-vertical (N) radii of curvature at a latitude (radians).
pub fn radii(lat_rad: f64) -> (f64, f64) {
    let s = lat_rad.sin();
    let w2 = 1.0 - WGS84_E2 * s * s;
    let n = WGS84_A / w2.sqrt();
    let m = WGS84_A * (1.0 - WGS84_E2) / (w2 * w2.sqrt());
    (m, n)
}

/// WGS-84 geodetic (degrees, metres) to Earth-centred Earth-fixed metres.
pub fn geodetic_to_ecef(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
    let (sl, cl) = lat_deg.to_radians().sin_cos();
    let (so, co) = lon_deg.to_radians().sin_cos();
    let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
    Vector3::new(
        (n + alt_m) * cl * co,
        (n + alt_m) * cl * so,
        (n * (1.0 - WGS84_E2) + alt_m) * sl,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: Vector3<f64>, b: Vector3<f64>, tol: f64) -> bool {
        (a - b).norm() <= tol
    }

    #[test]
    fn enu_ned_axes() {
        let east = Vector3::new(1.0, 0.0, 0.0);
        let north = Vector3::new(0.0, 1.0, 0.0);
        let up = Vector3::new(0.0, 0.0, 1.0);
        assert_eq!(enu_to_ned(east), Vector3::new(0.0, 1.0, 0.0));
        assert_eq!(enu_to_ned(north), Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(enu_to_ned(up), Vector3::new(0.0, 0.0, -1.0));
    }

    #[test]
    fn yaw_cardinal_directions() {
        // Facing east: 0 in ENU, +π/2 in NED. Facing north: π/2 ENU, 0 NED.
        assert!((yaw_enu_to_ned(0.0) - PI / 2.0).abs() < 1e-12);
        assert!(yaw_enu_to_ned(PI / 2.0).abs() < 1e-12);
        assert!((yaw_ned_to_enu(PI / 2.0)).abs() < 1e-12);
        // Facing west: π ENU, −π/2 NED. Facing south: −π/2 ENU, π NED (wrapped into (−π, π]).
        assert!((yaw_enu_to_ned(PI) + PI / 2.0).abs() < 1e-12);
        assert!((yaw_enu_to_ned(-PI / 2.0) - PI).abs() < 1e-12);
    }

    #[test]
    fn wrap_pi_interval() {
        assert_eq!(wrap_pi(PI), PI);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-9);
        assert!((wrap_pi(0.5 + 4.0 * TAU) - 0.5).abs() < 1e-9);
        assert!(wrap_pi(f64::NAN).is_nan());
    }

    #[test]
    fn mission_to_local_uses_home() {
        let home = Vector3::new(10.0, -5.0, 2.0);
        let p = Vector3::new(12.0, -2.0, 7.0);
        // 3 m north, 2 m east, 5 m up of home.
        let ned = mission_to_local_ned(p, home);
        assert!(close(ned, Vector3::new(3.0, 2.0, -5.0), 1e-12));
        assert!(close(local_ned_to_mission(ned, home), p, 1e-12));
    }

    #[test]
    fn meridian_arc_matches_north() {
        // Due north of the origin along the meridian: the north coordinate must equal the
        // meridian arc length (computed independently by Simpson integration of M(φ)),
        // up to the chord/arc difference (s³/6R² ≈ 3e-5 m at 2 km).
        let origin = GeoPoint::new(47.3, 8.5, 400.0);
        let frame = LocalLevelFrame::new(origin);
        let dlat = 0.018_f64; // ≈ 2 km
        let (a, b) = (
            origin.lat_deg.to_radians(),
            (origin.lat_deg + dlat).to_radians(),
        );
        let steps = 1000;
        let hstep = (b - a) / steps as f64;
        let mut s = 0.0;
        for i in 0..=steps {
            let w = if i == 0 || i == steps {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            s += w * (radii(a + i as f64 * hstep).0 + origin.alt_m);
        }
        let arc = s * hstep / 3.0;
        let ned = frame.geodetic_to_ned(GeoPoint::new(origin.lat_deg + dlat, 8.5, 400.0));
        assert!(arc > 1900.0 && arc < 2100.0);
        assert!((ned.x - arc).abs() < 0.01, "north {} arc {}", ned.x, arc);
        assert!(ned.y.abs() < 1e-6 && ned.z.abs() < 1e-9);
    }

    #[test]
    fn parallel_matches_closed_form_east() {
        // Same latitude, 2 km east: tangent-plane east = (N+h) cos φ sin Δλ, and north drops
        // by (N+h) cos φ sin φ (1 − cos Δλ) (parallels curve away from the plane).
        let origin = GeoPoint::new(-33.9, 151.2, 50.0);
        let frame = LocalLevelFrame::new(origin);
        let lat = origin.lat_deg.to_radians();
        let (_, n) = radii(lat);
        let dlon = 2000.0 / ((n + 50.0) * lat.cos());
        let p = GeoPoint::new(origin.lat_deg, origin.lon_deg + dlon.to_degrees(), 80.0);
        let ned = frame.geodetic_to_ned(p);
        let east = (n + 50.0) * lat.cos() * dlon.sin();
        let north = (n + 50.0) * lat.cos() * lat.sin() * (1.0 - dlon.cos());
        assert!((ned.y - east).abs() < 0.01);
        assert!((ned.x - north).abs() < 0.01);
        assert!((ned.z - -30.0).abs() < 1e-9);
    }

    #[test]
    fn deg_e7_round_trip() {
        let p = GeoPoint::new(47.397_742_1, 8.545_594_3, 488.0);
        let (la, lo) = p.to_deg_e7();
        assert_eq!((la, lo), (473_977_421, 85_455_943));
        let q = GeoPoint::from_deg_e7(la, lo, 488.0);
        assert!((q.lat_deg - p.lat_deg).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn enu_ned_round_trip(x in -1e4..1e4f64, y in -1e4..1e4f64, z in -1e4..1e4f64) {
            let v = Vector3::new(x, y, z);
            prop_assert_eq!(ned_to_enu(enu_to_ned(v)), v);
            prop_assert_eq!(enu_to_ned(ned_to_enu(v)), v);
        }

        #[test]
        fn yaw_round_trip(yaw in -10.0..10.0f64) {
            let back = yaw_ned_to_enu(yaw_enu_to_ned(yaw));
            prop_assert!(wrap_pi(back - yaw).abs() < 1e-9);
            let ned = yaw_enu_to_ned(yaw);
            prop_assert!(ned > -PI && ned <= PI);
            // The heading vector is the same physical direction in both frames.
            let enu_dir = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
            let ned_dir = Vector3::new(ned.cos(), ned.sin(), 0.0);
            prop_assert!(close(enu_to_ned(enu_dir), ned_dir, 1e-9));
        }

        #[test]
        fn geodetic_round_trips_at_2km(
            lat in -80.0..80.0f64, lon in -180.0..180.0f64, alt in -100.0..3000.0f64,
            n in -2000.0..2000.0f64, e in -2000.0..2000.0f64, d in -500.0..100.0f64,
        ) {
            let frame = LocalLevelFrame::new(GeoPoint::new(lat, lon, alt));
            let ned = Vector3::new(n, e, d);
            let p = frame.ned_to_geodetic(ned);
            prop_assert!(close(frame.geodetic_to_ned(p), ned, 0.01));
            // Geodetic -> NED -> geodetic, compared as a distance on the ground.
            let q = frame.ned_to_geodetic(frame.geodetic_to_ned(p));
            let gap = geodetic_to_ecef(p.lat_deg, p.lon_deg, p.alt_m)
                - geodetic_to_ecef(q.lat_deg, q.lon_deg, q.alt_m);
            prop_assert!(gap.norm() < 0.01);
            // Horizontal distances from the origin are true (chord) distances to ~1e-4 m.
            let flat = Vector3::new(n, e, 0.0).norm();
            let p0 = frame.ned_to_geodetic(Vector3::new(n, e, 0.0));
            let chord = (geodetic_to_ecef(p0.lat_deg, p0.lon_deg, p0.alt_m)
                - geodetic_to_ecef(lat, lon, alt)).norm();
            prop_assert!((chord - flat).abs() < 0.01, "chord {} flat {}", chord, flat);
        }
    }
}
