//! Geodesy for the simulator: NED metres around a fixed origin <-> WGS-84 latitude/longitude.
//!
//! Method: a local tangent plane ("flat earth") at the origin. North metres per radian of
//! latitude is the WGS-84 meridian radius of curvature `M` at the origin latitude, east metres
//! per radian of longitude is the prime-vertical radius `N` times cos(latitude); both are
//! taken at the origin altitude. The map is linear, so the two directions are exact inverses
//! of each other (to floating-point rounding) and agree with a full ellipsoidal solution to
//! well under a metre within a few kilometres of the origin, which is all a patrol needs.

use nalgebra::Vector3;

/// WGS-84 semi-major axis, m.
const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
const WGS84_E2: f64 = 6.694_379_990_141_3e-3;

/// A geodetic position: degrees and metres above mean sea level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// The local NED frame of one vehicle (origin = the EKF origin = the first home).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: GeoPoint,
    /// Metres north per radian of latitude.
    m_per_rad_lat: f64,
    /// Metres east per radian of longitude.
    m_per_rad_lon: f64,
}

impl LocalFrame {
    pub fn new(origin: GeoPoint) -> LocalFrame {
        let phi = origin.lat_deg.to_radians();
        let s2 = phi.sin().powi(2);
        let w = (1.0 - WGS84_E2 * s2).sqrt();
        let meridian = WGS84_A * (1.0 - WGS84_E2) / (w * w * w);
        let prime_vertical = WGS84_A / w;
        LocalFrame {
            origin,
            m_per_rad_lat: meridian + origin.alt_m,
            m_per_rad_lon: (prime_vertical + origin.alt_m) * phi.cos(),
        }
    }

    pub fn origin(&self) -> GeoPoint {
        self.origin
    }

    /// The same frame with its origin at another altitude: a drifting altitude estimate moves
    /// every AMSL figure, never latitude or longitude (the scales stay those of the first
    /// origin; a metre of altitude changes them by 2e-7).
    pub fn with_alt(&self, alt_m: f64) -> LocalFrame {
        LocalFrame {
            origin: GeoPoint {
                alt_m,
                ..self.origin
            },
            ..*self
        }
    }

    /// NED metres from the origin -> geodetic point.
    pub fn to_geo(&self, ned: &Vector3<f64>) -> GeoPoint {
        GeoPoint {
            lat_deg: self.origin.lat_deg + (ned.x / self.m_per_rad_lat).to_degrees(),
            lon_deg: self.origin.lon_deg + (ned.y / self.m_per_rad_lon).to_degrees(),
            alt_m: self.origin.alt_m - ned.z,
        }
    }

    /// Geodetic point -> NED metres from the origin.
    pub fn to_ned(&self, p: &GeoPoint) -> Vector3<f64> {
        let mut dlon = p.lon_deg - self.origin.lon_deg;
        // Keep the shortest way round near the antimeridian.
        if dlon > 180.0 {
            dlon -= 360.0;
        } else if dlon < -180.0 {
            dlon += 360.0;
        }
        Vector3::new(
            (p.lat_deg - self.origin.lat_deg).to_radians() * self.m_per_rad_lat,
            dlon.to_radians() * self.m_per_rad_lon,
            self.origin.alt_m - p.alt_m,
        )
    }
}

/// Degrees -> MAVLink integer degrees·1e7 (saturating; lat/lon always fit).
pub fn deg_to_e7(deg: f64) -> i32 {
    (deg * 1e7).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

/// MAVLink integer degrees·1e7 -> degrees.
pub fn e7_to_deg(v: i32) -> f64 {
    f64::from(v) * 1e-7
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmac() -> LocalFrame {
        LocalFrame::new(GeoPoint {
            lat_deg: -35.363261,
            lon_deg: 149.165230,
            alt_m: 584.0,
        })
    }

    #[test]
    fn round_trip_is_within_a_centimetre_at_a_kilometre() {
        let f = cmac();
        for ned in [
            Vector3::new(1000.0, 0.0, 0.0),
            Vector3::new(0.0, -1000.0, -50.0),
            Vector3::new(707.1, 707.1, -120.0),
        ] {
            let back = f.to_ned(&f.to_geo(&ned));
            assert!((back - ned).norm() < 0.01, "{ned:?} -> {back:?}");
            // And through the MAVLink 1e7 integer encoding (1.1 cm quantum).
            let g = f.to_geo(&ned);
            let q = GeoPoint {
                lat_deg: e7_to_deg(deg_to_e7(g.lat_deg)),
                lon_deg: e7_to_deg(deg_to_e7(g.lon_deg)),
                alt_m: g.alt_m,
            };
            assert!((f.to_ned(&q) - ned).norm() < 0.02);
        }
    }

    #[test]
    fn one_degree_of_latitude_is_about_111_km() {
        let f = cmac();
        let o = f.origin();
        let p = GeoPoint {
            lat_deg: o.lat_deg + 1.0,
            ..o
        };
        let n = f.to_ned(&p);
        assert!((n.x - 110_950.0).abs() < 300.0, "{}", n.x);
        assert!(n.y.abs() < 1e-6);
    }
}
