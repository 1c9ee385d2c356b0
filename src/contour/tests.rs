use super::*;
use proptest::prelude::*;

/// Everything that must hold for every station's frame.
fn assert_frame(s: &Station) {
    let tol = 1e-9;
    assert!((s.tangent.norm() - 1.0).abs() < tol, "|T| at {}", s.index);
    assert!((s.e1.norm() - 1.0).abs() < tol, "|E1| at {}", s.index);
    assert!((s.e2.norm() - 1.0).abs() < tol, "|E2| at {}", s.index);
    assert!(s.e1.dot(&s.tangent).abs() < tol, "E1.T at {}", s.index);
    assert!(s.e2.dot(&s.tangent).abs() < tol, "E2.T at {}", s.index);
    assert!(s.e1.dot(&s.e2).abs() < tol, "E1.E2 at {}", s.index);
    assert!(
        (s.tangent.cross(&s.e1) - s.e2).norm() < tol,
        "E2 = T x E1 at {}",
        s.index
    );
    assert!(
        (s.e1.cross(&s.e2) - s.tangent).norm() < tol,
        "right-handed at {}",
        s.index
    );
}

/// Arc length of an analytic contour between two parameters by a dense chord sum: an
/// independent check of the Gauss–Legendre table.
fn chord_length(c: &Contour, t0: f64, t1: f64, pieces: usize) -> f64 {
    let mut total = 0.0;
    let mut prev = c.position(t0).unwrap();
    for k in 1..=pieces {
        let p = c
            .position(t0 + (t1 - t0) * k as f64 / pieces as f64)
            .unwrap();
        total += (p - prev).norm();
        prev = p;
    }
    total
}

/// Stations of an analytic contour: frames, tangents against a finite difference, positions
/// against the curve, and equal spacing measured by chords.
fn check_analytic(c: &Contour, steps: usize) {
    let placed = c.stations_with_params(steps).unwrap();
    assert_eq!(placed.len(), steps);
    let (t_start, t_end) = c.param_range().unwrap();
    let length = chord_length(c, t_start, t_end, 200_000);
    assert!((c.length().unwrap() - length).abs() <= 1e-6 * length);
    let spacing = if c.is_closed() {
        length / steps as f64
    } else {
        length / (steps - 1) as f64
    };
    for (k, (s, t)) in placed.iter().enumerate() {
        assert_eq!(s.index, k);
        assert_frame(s);
        assert!((c.position(*t).unwrap() - s.position).norm() < 1e-9);
        let h = 1e-5;
        let fd = (c.position(t + h).unwrap() - c.position(t - h).unwrap()).normalize();
        assert!((fd - s.tangent).norm() < 1e-6, "tangent vs FD at {k}");
    }
    for w in placed.windows(2) {
        let measured = chord_length(c, w[0].1, w[1].1, 2_000);
        assert!(
            (measured - spacing).abs() <= 1e-3 * spacing,
            "spacing {measured} vs {spacing}"
        );
        assert!((w[1].0.arc - w[0].0.arc - spacing).abs() <= 1e-6 * spacing);
    }
    if c.is_closed() {
        let last = placed[steps - 1].1;
        let closing = chord_length(c, last, t_end, 2_000);
        assert!((closing - spacing).abs() <= 1e-3 * spacing, "closing gap");
    } else {
        assert!((placed[0].0.position - c.position(t_start).unwrap()).norm() < 1e-9);
        let end = c.position(t_end).unwrap();
        assert!((placed[steps - 1].0.position - end).norm() < 1e-9);
    }
}

fn helix() -> impl Strategy<Value = Contour> {
    (
        0.5f64..50.0,
        -1.0f64..1.0,
        -10.0f64..10.0,
        0.25f64..8.0,
        -50.0f64..50.0,
    )
        .prop_map(|(r0, g_frac, pitch, turns, z0)| {
            // Keep the end radius at least 10 % of r0 when the helix shrinks.
            let t_end = TAU * turns;
            let growth = if g_frac < 0.0 {
                g_frac * 0.9 * r0 / t_end
            } else {
                g_frac * 2.0
            };
            Contour::Helix {
                r0,
                growth,
                pitch,
                turns,
                z0,
            }
        })
}

/// Random walks whose steps are never steeper than 60°, so the Gohari rule never nears its
/// vertical degeneracy (where the frame legitimately spins fast about T).
fn polyline_points(max_elevation: f64) -> impl Strategy<Value = Vec<Vector3<f64>>> {
    prop::collection::vec((0.5f64..20.0, 0.0f64..TAU, -1.0f64..1.0), 2..40).prop_map(move |steps| {
        let mut p = Vector3::new(10.0, 0.0, 5.0);
        let mut out = vec![p];
        for (len, heading, elev) in steps {
            let e = elev * max_elevation;
            p += len * Vector3::new(heading.cos() * e.cos(), heading.sin() * e.cos(), e.sin());
            out.push(p);
        }
        out
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn helix_stations_and_frames(c in helix(), steps in 2usize..120) {
        check_analytic(&c, steps);
        // Anticlockwise ascending helix: E2 points up, E1 has an inward component.
        if let Contour::Helix { pitch, .. } = c {
            for s in c.stations(steps).unwrap() {
                let inward = -Vector3::new(s.position.x, s.position.y, 0.0);
                prop_assert!(s.e1.dot(&inward) > 0.0);
                if pitch > 0.0 {
                    prop_assert!(s.e2.z > 0.0);
                }
            }
        }
    }

    #[test]
    fn circle_and_ellipse_stations(
        a in 0.5f64..100.0, ratio in 0.2f64..5.0, z in -20.0f64..100.0, steps in 2usize..150
    ) {
        check_analytic(&Contour::Circle { radius: a, z }, steps);
        check_analytic(&Contour::Ellipse { a, b: a * ratio, z }, steps);
    }

    #[test]
    fn polyline_stations_spaced_and_continuous(
        points in polyline_points(std::f64::consts::FRAC_PI_3),
        closed in any::<bool>(),
        steps in 2usize..200,
    ) {
        let points = if closed && points.len() < 3 {
            let mut p = points;
            p.push(p[0] + Vector3::new(0.0, 5.0, 0.0));
            p
        } else {
            points
        };
        let c = Contour::Polyline { points: points.clone(), closed };
        let stations = c.stations(steps).unwrap();
        prop_assert_eq!(stations.len(), steps);
        let n = points.len();
        let segs = if closed { n } else { n - 1 };
        let length: f64 = (0..segs).map(|i| (points[(i + 1) % n] - points[i]).norm()).sum();
        prop_assert!((c.length().unwrap() - length).abs() < 1e-9 * length);
        let spacing = if closed { length / steps as f64 } else { length / (steps - 1) as f64 };
        for s in &stations {
            assert_frame(s);
            // The station lies on the segment whose direction is its tangent.
            let on_segment = (0..segs).any(|i| {
                let (a, b) = (points[i], points[(i + 1) % n]);
                let d = (b - a).normalize();
                let u = (s.position - a).dot(&d);
                (s.tangent - d).norm() < 1e-9
                    && u >= -1e-9
                    && u <= (b - a).norm() + 1e-9
                    && (a + d * u - s.position).norm() < 1e-7
            });
            prop_assert!(on_segment, "station {} off its segment", s.index);
        }
        for w in stations.windows(2) {
            prop_assert!((w[1].arc - w[0].arc - spacing).abs() < 1e-9 * length);
            if w[0].tangent.dot(&w[1].tangent) > (20f64).to_radians().cos() {
                prop_assert!(w[0].e1.dot(&w[1].e1) > 0.0, "E1 flipped at {}", w[1].index);
                prop_assert!(w[0].e2.dot(&w[1].e2) > 0.0, "E2 flipped at {}", w[1].index);
            }
        }
        prop_assert!((stations[0].position - points[0]).norm() < 1e-12);
        if !closed {
            prop_assert!((stations[steps - 1].position - points[n - 1]).norm() < 1e-9);
        }
    }

    #[test]
    fn polyline_frames_valid_in_any_direction(
        points in polyline_points(std::f64::consts::FRAC_PI_2), steps in 2usize..100
    ) {
        for s in (Contour::Polyline { points, closed: false }).stations(steps).unwrap() {
            assert_frame(&s);
        }
    }
}

#[test]
fn cylindrical_helix_e1_points_exactly_at_the_axis() {
    let c = Contour::Helix {
        r0: 12.0,
        growth: 0.0,
        pitch: 3.0,
        turns: 3.0,
        z0: 2.0,
    };
    for s in c.stations(60).unwrap() {
        let inward = Vector3::new(-s.position.x, -s.position.y, 0.0).normalize();
        assert!((s.e1 - inward).norm() < 1e-12, "E1 at {}", s.index);
        assert!(s.e2.z > 0.0);
    }
    // g = 0: length is exact.
    let exact = 3.0 * (TAU * 12.0f64).hypot(3.0);
    assert!((c.length().unwrap() - exact).abs() < 1e-9 * exact);
}

#[test]
fn growing_helix_frames_are_orthogonalised_and_upward() {
    // With g != 0 the radius vector is not perpendicular to T: E1 must be corrected.
    let c = Contour::Helix {
        r0: 5.0,
        growth: 1.5,
        pitch: 4.0,
        turns: 2.0,
        z0: 0.0,
    };
    for s in c.stations(40).unwrap() {
        let rho = Vector3::new(-s.position.x, -s.position.y, 0.0);
        assert!(rho.normalize().dot(&s.tangent).abs() > 1e-3); // the paper's assumption fails
        assert!(s.e1.dot(&s.tangent).abs() < 1e-12);
        assert!(s.e2.z > 0.0);
    }
}

#[test]
fn growing_helix_stations_are_not_equal_in_t() {
    let c = Contour::Helix {
        r0: 2.0,
        growth: 2.0,
        pitch: 1.0,
        turns: 3.0,
        z0: 0.0,
    };
    let placed = c.stations_with_params(10).unwrap();
    let dt_first = placed[1].1 - placed[0].1;
    let dt_last = placed[9].1 - placed[8].1;
    assert!(dt_first > 1.5 * dt_last, "{dt_first} vs {dt_last}");
}

#[test]
fn horizontal_circle_embeds_map_x_as_height() {
    let z = 7.0;
    let c = Contour::Circle { radius: 20.0, z };
    let scale = 2.5;
    let (x, q) = (0.3, -0.7);
    for s in c.stations(24).unwrap() {
        assert!((s.e2 - Vector3::z()).norm() < 1e-12);
        let w = s.position + scale * (q * s.e1 + x * s.e2);
        assert!((w.z - (z + scale * x)).abs() < 1e-12);
        let radial = Vector3::new(s.position.x, s.position.y, 0.0).normalize();
        // q moves the point inward along the radius.
        assert!(((w - s.position).dot(&radial) + scale * q).abs() < 1e-12);
    }
}

#[test]
fn ellipse_frames_e2_up_and_e1_inward() {
    let c = Contour::Ellipse {
        a: 30.0,
        b: 10.0,
        z: 0.0,
    };
    for s in c.stations(37).unwrap() {
        assert!((s.e2 - Vector3::z()).norm() < 1e-12);
        assert!(s.e1.dot(&-s.position) > 0.0);
    }
}

#[test]
fn horizontal_polyline_uses_gohari_rule() {
    let points = vec![
        Vector3::new(0.0, 0.0, 3.0),
        Vector3::new(10.0, 0.0, 3.0),
        Vector3::new(10.0, 10.0, 3.0),
    ];
    let c = Contour::Polyline {
        points,
        closed: false,
    };
    let stations = c.stations(5).unwrap();
    // First leg heads east: E2 = z × x = y (left of travel), E1 = E2 × T = -z.
    assert!((stations[0].e2 - Vector3::y()).norm() < 1e-12);
    assert!((stations[0].e1 + Vector3::z()).norm() < 1e-12);
    // The last station (on the end) uses the last segment, heading north.
    assert!((stations[4].tangent - Vector3::y()).norm() < 1e-12);
    assert!((stations[4].e2 + Vector3::x()).norm() < 1e-12);
    // Station 2 sits exactly on the corner and takes the outgoing segment's direction.
    assert!((stations[2].position - Vector3::new(10.0, 0.0, 3.0)).norm() < 1e-12);
    assert!((stations[2].tangent - Vector3::y()).norm() < 1e-12);
}

#[test]
fn vertical_polyline_segments_fall_back_without_flips() {
    // Up a wall, across, and down again: the vertical legs have ẑ × T = 0.
    let points = vec![
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(10.0, 0.0, 0.0),
        Vector3::new(10.0, 0.0, 10.0),
        Vector3::new(0.0, 0.0, 10.0),
        Vector3::new(0.0, 0.0, 0.0),
    ];
    let c = Contour::Polyline {
        points,
        closed: false,
    };
    let stations = c.stations(41).unwrap();
    for s in &stations {
        assert_frame(s);
    }
    for w in stations.windows(2) {
        assert!(w[0].e2.dot(&w[1].e2) > 0.99, "E2 jumped at {}", w[1].index);
    }
    // A straight vertical line: no rule applies, the frame is carried and stays valid.
    let line = Contour::Polyline {
        points: vec![Vector3::zeros(), Vector3::new(0.0, 0.0, 30.0)],
        closed: false,
    };
    let stations = line.stations(4).unwrap();
    for s in &stations {
        assert_frame(s);
        assert!((s.e2 - stations[0].e2).norm() < 1e-12);
    }
}

#[test]
fn closed_polyline_goes_round_without_repeating_the_start() {
    let points = vec![
        Vector3::new(10.0, -10.0, 0.0),
        Vector3::new(10.0, 10.0, 0.0),
        Vector3::new(-10.0, 10.0, 0.0),
        Vector3::new(-10.0, -10.0, 0.0),
    ];
    let c = Contour::Polyline {
        points,
        closed: true,
    };
    assert!(c.is_closed());
    assert!((c.length().unwrap() - 80.0).abs() < 1e-12);
    let s = c.stations(8).unwrap();
    assert_eq!(s.len(), 8);
    assert!((s[7].arc - 70.0).abs() < 1e-12);
    assert!((s[7].position - s[0].position).norm() > 1.0);
    assert!((s[7].position - Vector3::new(0.0, -10.0, 0.0)).norm() < 1e-12);
}

#[test]
fn dense_sampler_covers_the_contour() {
    let c = Contour::Circle {
        radius: 5.0,
        z: 1.0,
    };
    let pts = c.polyline(101).unwrap();
    assert_eq!(pts.len(), 101);
    assert!((pts[0] - pts[100]).norm() < 1e-9);
    assert!(pts.iter().all(|p| (p.xy().norm() - 5.0).abs() < 1e-9));
    let poly = Contour::Polyline {
        points: vec![
            Vector3::zeros(),
            Vector3::new(3.0, 0.0, 0.0),
            Vector3::new(3.0, 4.0, 0.0),
        ],
        closed: false,
    };
    let pts = poly.polyline(3).unwrap();
    // Ends, the middle sample and the corner.
    assert_eq!(pts.len(), 4);
    assert!(pts.contains(&Vector3::new(3.0, 0.0, 0.0)));
    assert!((pts[3] - Vector3::new(3.0, 4.0, 0.0)).norm() < 1e-12);
}

#[test]
fn bad_contours_are_rejected_with_reasons() {
    let helix = |r0: f64, growth: f64, turns: f64| Contour::Helix {
        r0,
        growth,
        pitch: 1.0,
        turns,
        z0: 0.0,
    };
    assert!(matches!(
        helix(5.0, -1.0, 1.0).stations(10),
        Err(ContourError::RadiusVanishes { .. })
    ));
    assert!(matches!(
        helix(0.0, 1.0, 1.0).stations(10),
        Err(ContourError::NotPositive {
            field: "helix r0",
            ..
        })
    ));
    assert!(matches!(
        helix(5.0, f64::NAN, 1.0).stations(10),
        Err(ContourError::NonFinite {
            field: "helix growth",
            ..
        })
    ));
    assert!(matches!(
        helix(5.0, 0.0, 0.0).stations(10),
        Err(ContourError::NotPositive {
            field: "helix turns",
            ..
        })
    ));
    assert!(matches!(
        helix(5.0, 0.0, 1e9).stations(10),
        Err(ContourError::TooManyTurns { .. })
    ));
    assert!(matches!(
        helix(5.0, 0.0, 1.0).stations(1),
        Err(ContourError::TooFewSteps(1))
    ));
    assert!(matches!(
        helix(5.0, 0.0, 1.0).stations(MAX_STEPS + 1),
        Err(ContourError::TooManySteps { .. })
    ));
    assert!(matches!(
        Contour::Circle {
            radius: -1.0,
            z: 0.0
        }
        .stations(10),
        Err(ContourError::NotPositive { .. })
    ));
    assert!(matches!(
        Contour::Ellipse {
            a: 1.0,
            b: 0.0,
            z: 0.0
        }
        .length(),
        Err(ContourError::NotPositive {
            field: "ellipse b",
            ..
        })
    ));
    assert!(matches!(
        Contour::Circle {
            radius: 1e308,
            z: 0.0
        }
        .length(),
        Err(ContourError::BadLength(_))
    ));
    let poly = |points: Vec<Vector3<f64>>, closed| Contour::Polyline { points, closed };
    let p = Vector3::new(1.0, 2.0, 3.0);
    assert!(matches!(
        poly(vec![p], false).stations(3),
        Err(ContourError::TooFewPoints {
            need: 2,
            got: 1,
            ..
        })
    ));
    assert!(matches!(
        poly(vec![p, p * 2.0], true).stations(3),
        Err(ContourError::TooFewPoints { need: 3, .. })
    ));
    assert!(matches!(
        poly(vec![p, p, p * 2.0], false).stations(3),
        Err(ContourError::ZeroLengthSegment { from: 0, to: 1 })
    ));
    assert!(matches!(
        poly(vec![p, p * 2.0, p * 3.0, p], true).stations(3),
        Err(ContourError::ZeroLengthSegment { from: 3, to: 0 })
    ));
    assert!(matches!(
        poly(vec![p, Vector3::new(f64::INFINITY, 0.0, 0.0)], false).stations(3),
        Err(ContourError::NonFinitePoint { index: 1, .. })
    ));
    // Messages say what and why.
    let msg = helix(5.0, -1.0, 1.0).stations(10).unwrap_err().to_string();
    assert!(msg.contains("radius") && msg.contains("growth"), "{msg}");
}
