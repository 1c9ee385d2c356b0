//! Figures of a planned mission: the contour with its stations' frames and planes (paper
//! Fig. 4), and every vehicle's waypoints and trajectory.

use std::path::Path;

use crate::contour::Station;
use crate::keepout::Keepout;
use crate::plan::Plan;

use super::{paths, three_views, Path3, PlotError, SeriesKind, View};

fn p3(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// How [`contour_frames`] draws the stations' frames.
#[derive(Debug, Clone, Copy)]
pub struct FrameStyle {
    /// Draw every this many stations' frames (≥ 1).
    pub every: usize,
    /// Length of each axis (m).
    pub axis_len: f64,
    /// Half-side of a station's plane at full scale (m); shrinks with the station's S_n.
    pub plane_half: f64,
}

/// The contour with, at every `style.every`-th station, its moving frame (T red, E1 green,
/// E2 blue, each `axis_len` long) and its plane (a square of half-side `plane_half` spanned by
/// E1 and E2, where the chaotic map is embedded), and the keep-outs, in 3-D.
pub fn contour_frames(
    contour: &[[f64; 3]],
    stations: &[Station],
    style: FrameStyle,
    zones: &[Keepout],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let FrameStyle {
        every: frame_every,
        axis_len,
        plane_half,
    } = style;
    if frame_every == 0 {
        return Err(PlotError::InvalidData(
            "frame_every must be at least 1".into(),
        ));
    }
    let shown: Vec<&Station> = stations.iter().step_by(frame_every).collect();
    let seg = |s: &Station, d: &nalgebra::Vector3<f64>| {
        vec![p3(&s.position), p3(&(s.position + d * axis_len))]
    };
    let t: Vec<Vec<[f64; 3]>> = shown.iter().map(|s| seg(s, &s.tangent)).collect();
    let e1: Vec<Vec<[f64; 3]>> = shown.iter().map(|s| seg(s, &s.e1)).collect();
    let e2: Vec<Vec<[f64; 3]>> = shown.iter().map(|s| seg(s, &s.e2)).collect();
    let planes: Vec<Vec<[f64; 3]>> = shown
        .iter()
        .map(|s| {
            // The plane shrinks with the station's scale (S_n, adapted to keep-outs).
            let (a, b) = (s.e1 * (plane_half * s.reach), s.e2 * (plane_half * s.reach));
            [
                (1.0, 1.0),
                (-1.0, 1.0),
                (-1.0, -1.0),
                (1.0, -1.0),
                (1.0, 1.0),
            ]
            .iter()
            .map(|(u, v)| p3(&(s.position + a * *u + b * *v)))
            .collect()
        })
        .collect();
    let station_pts: Vec<[f64; 3]> = stations.iter().map(|s| p3(&s.position)).collect();
    let mut series = vec![
        Path3 {
            label: "contour",
            points: contour,
            kind: SeriesKind::Line,
            color: 0,
        },
        Path3 {
            label: "stations",
            points: &station_pts,
            kind: SeriesKind::Points,
            color: 9,
        },
    ];
    let clip = z_clip(contour);
    let (vol, margin) = outlines(zones, clip);
    push_outlines(&mut series, &vol, &margin);
    for (group, label, color) in [
        (&planes, "planes (E1, E2)", 4),
        (&t, "T", 1),
        (&e1, "E1", 2),
        (&e2, "E2", 7),
    ] {
        for (i, pts) in group.iter().enumerate() {
            series.push(Path3 {
                label: if i == 0 { label } else { "" },
                points: pts,
                kind: SeriesKind::Line,
                color,
            });
        }
    }
    paths(&series, View::ThreeD, title, path)
}

/// Every vehicle's waypoints (markers) and sampled trajectory (line), with the contour, in a
/// 3-D view and the XY and XZ projections. `dt` is the trajectory sampling step in seconds.
pub fn fleet_paths(
    contour: &[[f64; 3]],
    plans: &[Plan],
    dt: f64,
    zones: &[Keepout],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(PlotError::InvalidData(format!(
            "sampling step must be > 0, got {dt}"
        )));
    }
    // Per vehicle: (waypoint label, waypoints, trajectory label, sampled trajectory).
    type Owned = (String, Vec<[f64; 3]>, String, Vec<[f64; 3]>);
    let mut owned: Vec<Owned> = Vec::new();
    for p in plans {
        let wps: Vec<[f64; 3]> = p.waypoints().map(|w| p3(&w.pos)).collect();
        let d = p.duration();
        let n = ((d / dt).ceil() as usize).clamp(1, 200_000);
        let traj: Vec<[f64; 3]> = (0..=n)
            .map(|i| p3(&p.sample(d * i as f64 / n as f64).pos))
            .collect();
        owned.push((
            format!("vehicle {} waypoints", p.vehicle_id),
            wps,
            format!("vehicle {} trajectory", p.vehicle_id),
            traj,
        ));
    }
    let mut series = vec![Path3 {
        label: "contour",
        points: contour,
        kind: SeriesKind::Line,
        color: 9,
    }];
    let (vol, margin) = outlines(zones, z_clip(contour));
    push_outlines(&mut series, &vol, &margin);
    for (i, (lw, w, lt, t)) in owned.iter().enumerate() {
        series.push(Path3 {
            label: lt,
            points: t,
            kind: SeriesKind::Line,
            color: 2 * i,
        });
        series.push(Path3 {
            label: lw,
            points: w,
            kind: SeriesKind::Points,
            color: 2 * i + 1,
        });
    }
    three_views(&series, title, path)
}

type Lines = Vec<Vec<[f64; 3]>>;

/// Heights the keep-outs are drawn between: the contour's, 10 m more each way.
fn z_clip(contour: &[[f64; 3]]) -> (f64, f64) {
    let (lo, hi) = contour
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p[2]), h.max(p[2]))
        });
    if lo.is_finite() {
        ((lo - 10.0).max(0.0), hi + 10.0)
    } else {
        (0.0, 50.0)
    }
}

/// The keep-outs' volume lines and their margins' lines.
fn outlines(zones: &[Keepout], clip: (f64, f64)) -> (Lines, Lines) {
    let vol = zones
        .iter()
        .flat_map(|z| super::keepout_lines::wireframe(z, 0.0, clip))
        .collect();
    let margin = zones
        .iter()
        .filter(|z| z.margin > 0.0)
        .flat_map(|z| super::keepout_lines::wireframe(z, z.margin, clip))
        .collect();
    (vol, margin)
}

/// Adds the outlines as two legend entries: "keep-outs" and "keep-out margins".
fn push_outlines<'a>(series: &mut Vec<Path3<'a>>, vol: &'a Lines, margin: &'a Lines) {
    for (group, label, kind, color) in [
        (vol, "keep-outs", SeriesKind::Line, 3),
        (margin, "keep-out margins", SeriesKind::Dashed, 3),
    ] {
        for (i, pts) in group.iter().enumerate() {
            series.push(Path3 {
                label: if i == 0 { label } else { "" },
                points: pts,
                kind,
                color,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{assert_png, series_colours, texts_containing};
    use super::*;

    const MISSION: &str = include_str!("../../config/tower.toml");

    fn style(every: usize, axis_len: f64, plane_half: f64) -> FrameStyle {
        FrameStyle {
            every,
            axis_len,
            plane_half,
        }
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("hyperpatrol-mfig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn contour_and_fleet_figures_from_a_real_mission() {
        let v = crate::preflight::validate(MISSION).unwrap();
        let stations = v.mission.stations().unwrap();
        let contour: Vec<[f64; 3]> = v
            .mission
            .contour
            .polyline(400)
            .unwrap()
            .iter()
            .map(p3)
            .collect();
        let svg = tmp("contour.svg");
        contour_frames(&contour, &stations, style(5, 1.0, 1.5), &[], "frames", &svg).unwrap();
        // contour, stations, planes, T, E1, E2.
        assert_eq!(series_colours(&svg).len(), 6);
        assert_eq!(texts_containing(&svg, "planes"), 1);
        let png = tmp("contour.png");
        contour_frames(&contour, &stations, style(5, 1.0, 1.5), &[], "frames", &png).unwrap();
        assert_png(&png);

        let plans: Vec<Plan> = v.plans.into_iter().take(2).collect();
        let svg = tmp("fleet.svg");
        fleet_paths(&contour, &plans, 0.5, &[], "fleet", &svg).unwrap();
        assert_eq!(series_colours(&svg).len(), 1 + 2 * plans.len());
        let png = tmp("fleet.png");
        fleet_paths(&contour, &plans, 0.5, &[], "fleet", &png).unwrap();
        assert_png(&png);
        assert!(fleet_paths(&contour, &plans, 0.0, &[], "x", &svg).is_err());
        assert!(contour_frames(&contour, &stations, style(0, 1.0, 1.0), &[], "x", &svg).is_err());
    }

    #[test]
    fn empty_mission_figures_do_not_panic() {
        contour_frames(
            &[],
            &[],
            style(1, 1.0, 1.0),
            &[],
            "none",
            &tmp("none-contour.svg"),
        )
        .unwrap();
        fleet_paths(&[], &[], 1.0, &[], "none", &tmp("none-fleet.svg")).unwrap();
    }
}
