//! The report's metrics on synthetic logs with known answers, and `analyze_dir` on the fixture
//! directory `tests/data/flight/` (regenerate it with
//! `cargo test -p hyperpatrol --test integration report_metrics:: -- --ignored regenerate_fixture`).

use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use hyperpatrol::contour::{Contour, Station};
use hyperpatrol::geo::enu_to_ned;
use hyperpatrol::record::{
    parse_state, FlightLogWriter, FlightRow, FlushPolicy, FLIGHT_LOG_COLUMNS,
};
use hyperpatrol::report::{
    self, analyze_dir, analyze_dir_with, min_separation, stations_visited, tracking_stats,
    truth_to_mission, truth_tracking_stats, Band, ReportError, ReportOptions, Source, Track,
};
use hyperpatrol::vehicle::State;

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/flight")
}

/// A fresh, empty directory under the target dir (unique per test).
fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("report-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn copy_dir(from: &Path, to: &Path) {
    for e in std::fs::read_dir(from).expect("read fixture") {
        let e = e.expect("entry");
        let name = e.file_name();
        let keep = name
            .to_str()
            .is_some_and(|n| n.ends_with(".csv") || n.ends_with(".toml") || n.ends_with(".tlog"));
        if keep {
            std::fs::copy(e.path(), to.join(name)).expect("copy");
        }
    }
}

fn patrol_row(ms: u32, sp: Vector3<f64>, pos: Vector3<f64>, station: usize) -> FlightRow {
    FlightRow {
        t: f64::from(ms) / 1000.0,
        time_boot_ms: ms,
        state: State::Patrol,
        sp_pos: sp,
        pos,
        err: (pos - sp).norm(),
        station: Some(station),
        ..FlightRow::default()
    }
}

#[test]
fn constant_error_gives_that_rms_and_max() {
    let rows: Vec<FlightRow> = (0..200)
        .map(|k| {
            let sp = Vector3::new(k as f64 * 0.1, 3.0, 10.0);
            // A constant 0.3 m error in a direction that turns with k.
            let a = k as f64 * 0.37;
            let off = Vector3::new(a.cos(), a.sin(), 0.0) * 0.3;
            patrol_row(1000 + 50 * k, sp, sp + off, 0)
        })
        .collect();
    let s = tracking_stats(&rows).expect("patrol rows");
    assert_eq!(s.samples, 200);
    assert!((s.rms - 0.3).abs() < 1e-12, "rms {}", s.rms);
    assert!((s.max - 0.3).abs() < 1e-12, "max {}", s.max);
}

#[test]
fn crossing_vehicles_min_separation_is_exact_on_the_grid() {
    // A flies east along y = 0, B north along x = 0, 2 m higher; both pass over the origin at
    // t = 5 s, so the closest approach is exactly 2 m at t = 5. Different sample rates and
    // start times exercise the interpolation (exact for straight-line motion).
    let a: Vec<(f64, Vector3<f64>)> = (0..=100)
        .map(|k| {
            let t = k as f64 * 0.1;
            (t, Vector3::new(t - 5.0, 0.0, 10.0))
        })
        .collect();
    let b: Vec<(f64, Vector3<f64>)> = (0..=60)
        .map(|k| {
            let t = 0.3 + k as f64 / 7.0;
            (t, Vector3::new(0.0, 2.0 * (t - 5.0), 12.0))
        })
        .collect();
    let far: Vec<(f64, Vector3<f64>)> = a
        .iter()
        .map(|(t, p)| (*t, p + Vector3::new(0.0, 100.0, 0.0)))
        .collect();
    let tracks: [(u8, &Track); 3] = [(1, &a), (2, &b), (3, &far)];
    let s = min_separation(&tracks, 0.05, 1.0).expect("overlap");
    assert_eq!((s.a, s.b), (1, 2));
    assert!((s.distance - 2.0).abs() < 1e-9, "distance {}", s.distance);
    assert!((s.t - 5.0).abs() < 1e-9, "t {}", s.t);
    // No overlap in time: no answer.
    let late: Vec<(f64, Vector3<f64>)> = a.iter().map(|(t, p)| (t + 100.0, *p)).collect();
    let apart: [(u8, &Track); 2] = [(1, &a), (2, &late)];
    assert!(min_separation(&apart, 0.05, 1.0).is_none());
}

#[test]
fn stations_visited_counts_distinct_patrol_stations() {
    let p = Vector3::new(0.0, 0.0, 10.0);
    let mut rows: Vec<FlightRow> = [0, 1, 1, 2, 3, 2, 1]
        .iter()
        .enumerate()
        .map(|(k, s)| patrol_row(100 * k as u32, p, p, *s))
        .collect();
    // Not patrolling: does not count.
    rows.push(FlightRow {
        state: State::Transit,
        station: Some(9),
        ..FlightRow::default()
    });
    let v = stations_visited(&rows);
    assert_eq!(v.into_iter().collect::<Vec<_>>(), vec![0, 1, 2, 3]);
}

fn circle_stations(steps: usize) -> Vec<Station> {
    Contour::Circle {
        radius: 20.0,
        z: 10.0,
    }
    .stations(steps)
    .expect("stations")
}

#[test]
fn coverage_is_one_when_every_cell_is_visited_and_one_cell_when_still() {
    let stations = circle_stations(6);
    let (g, scale) = (4usize, 2.0);
    let band = Band::new(stations.clone(), scale, g, (-1.0, 1.0), (-1.5, 1.5)).expect("band");
    assert_eq!(band.total_cells(), 6 * g * g);
    // The centre of every cell of every station.
    let mut every = Vec::new();
    for st in &stations {
        for i in 0..g {
            for j in 0..g {
                let a = -1.0 + (i as f64 + 0.5) * 2.0 / g as f64;
                let b = -1.5 + (j as f64 + 0.5) * 3.0 / g as f64;
                every.push(st.position + scale * (a * st.e1 + b * st.e2));
            }
        }
    }
    let c = report::coverage(&band, every.iter().copied());
    assert_eq!(c.cells, c.total);
    assert_eq!(c.fraction, 1.0);
    assert_eq!(c.outside, 0);
    // Missing one cell is noticed.
    let c = report::coverage(&band, every[1..].iter().copied());
    assert_eq!(c.cells, c.total - 1);
    // Sitting still: one cell.
    let still = std::iter::repeat_n(every[7], 500);
    let c = report::coverage(&band, still);
    assert_eq!(c.cells, 1);
    assert!((c.fraction - 1.0 / (6 * g * g) as f64).abs() < 1e-15);
    // A point beyond the extent is counted as outside, not binned.
    let beyond = stations[0].position + scale * 1.2 * stations[0].e1;
    let c = report::coverage(&band, [beyond]);
    assert_eq!((c.cells, c.outside), (0, 1));
}

#[test]
fn truth_is_converted_from_ned_to_mission_enu_with_the_home() {
    let home = Vector3::new(5.0, -40.0, 1.0);
    let sps: Vec<Vector3<f64>> = (0..50)
        .map(|k| {
            Vector3::new(
                20.0 * (k as f64 * 0.1).cos(),
                20.0 * (k as f64 * 0.1).sin(),
                10.0,
            )
        })
        .collect();
    let rows: Vec<FlightRow> = sps
        .iter()
        .enumerate()
        .map(|(k, sp)| patrol_row(2000 + 100 * k as u32, *sp, *sp, 0))
        .collect();
    // The vehicle is truly 0.5 m above and 1.2 m north of each setpoint; truth is NED from
    // the vehicle's home, as the simulator records it.
    let truth_ned: Vec<(f64, Vector3<f64>)> = sps
        .iter()
        .enumerate()
        .map(|(k, sp)| {
            let true_enu = sp + Vector3::new(0.0, 1.2, 0.5);
            (2.0 + 0.1 * k as f64, enu_to_ned(true_enu - home))
        })
        .collect();
    let truth = truth_to_mission(&truth_ned, home);
    let s = truth_tracking_stats(&rows, &truth, 1.0).expect("overlap");
    assert_eq!(s.samples, 50);
    assert!((s.rms - 1.3).abs() < 1e-9, "rms {}", s.rms);
    assert!((s.max - 1.3).abs() < 1e-9);
    // The log's own err column says 0: the two sources are really different.
    assert_eq!(tracking_stats(&rows).expect("rows").max, 0.0);
}

#[test]
fn a_corrupted_flight_log_line_is_an_error_naming_file_and_line() {
    let dir = scratch("corrupt");
    copy_dir(&fixture_dir(), &dir);
    let path = dir.join("vehicle-2.csv");
    let text = std::fs::read_to_string(&path).expect("read");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[4] = lines[4].replacen(',', ",zz", 1); // line 5: time_boot_ms no longer a number
    std::fs::write(&path, lines.join("\n") + "\n").expect("write");
    let err = analyze_dir_with(
        &dir,
        &ReportOptions {
            plots: false,
            ..ReportOptions::default()
        },
    )
    .expect_err("corrupt log");
    let msg = err.to_string();
    assert!(msg.contains("vehicle-2.csv:5"), "{msg}");
    // A truncated truth line too.
    copy_dir(&fixture_dir(), &dir);
    let tpath = dir.join("truth.csv");
    let mut t = std::fs::read_to_string(&tpath).expect("read");
    t.push_str("47.0,1,3.5\n");
    std::fs::write(&tpath, &t).expect("write");
    let n = t.lines().count();
    match analyze_dir_with(&dir, &ReportOptions::default()) {
        Err(ReportError::BadRow { line, path, .. }) => {
            assert_eq!(line, n);
            assert!(path.ends_with("truth.csv"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn missing_and_empty_inputs_are_clear_errors() {
    let dir = scratch("missing");
    assert!(matches!(
        analyze_dir(dir.join("nope")),
        Err(ReportError::Missing {
            what: "log directory",
            ..
        })
    ));
    assert!(matches!(
        analyze_dir(&dir),
        Err(ReportError::Missing {
            what: "mission copy",
            ..
        })
    ));
    std::fs::copy(fixture_dir().join("mission.toml"), dir.join("mission.toml")).expect("copy");
    assert!(matches!(
        analyze_dir(&dir),
        Err(ReportError::Missing {
            what: "flight log",
            ..
        })
    ));
    let header = FLIGHT_LOG_COLUMNS.join(",") + "\n";
    std::fs::write(dir.join("vehicle-1.csv"), &header).expect("write");
    assert!(matches!(
        analyze_dir(&dir),
        Err(ReportError::EmptyLog { .. })
    ));
    std::fs::write(dir.join("vehicle-1.csv"), "").expect("write");
    assert!(matches!(analyze_dir(&dir), Err(ReportError::Record(_))));
    std::fs::write(dir.join("mission.toml"), "name = 3\n").expect("write");
    assert!(matches!(
        analyze_dir(&dir),
        Err(ReportError::Mission { .. })
    ));
}

#[test]
fn analyze_dir_on_the_fixture_reports_truth_metrics_and_writes_plots() {
    let dir = scratch("fixture");
    copy_dir(&fixture_dir(), &dir);
    let r = analyze_dir(&dir).expect("report");
    println!("{}", r.to_text());
    assert_eq!(r.mission, "report-fixture");
    assert_eq!(r.vehicles.len(), 2);
    for v in &r.vehicles {
        assert_eq!(v.source, Source::Truth);
        let t = v.tracking.expect("tracking");
        // Truth sits 0.2 m above the setpoint; the log's pos is 0.3 m inside it.
        assert!((t.rms - 0.2).abs() < 1e-3, "truth rms {}", t.rms);
        let l = v.tracking_log.expect("log tracking");
        assert!((l.rms - 0.3).abs() < 1e-3 && (l.max - 0.3).abs() < 1e-3);
        assert_eq!((v.stations_visited, v.steps), (12, 12));
        assert!((v.patrol_s - 30.0).abs() < 1e-9, "patrol {}", v.patrol_s);
        assert!((v.total_s - 33.8).abs() < 1e-9, "total {}", v.total_s);
        assert!((v.states["Transit"] - 2.0).abs() < 1e-9);
        assert_eq!(v.setpoints_outside_fence, 0);
        let c = v.coverage.expect("coverage");
        let p = v.planned_coverage.expect("planned coverage");
        assert!(c.fraction > 0.0 && c.fraction <= 1.0);
        assert!(p.fraction > 0.0);
    }
    // Opposite on a 20 m circle, offsets under 1 m: about 40 m apart all the time.
    let s = r.fleet.separation.expect("separation");
    assert!(s.distance > 37.0 && s.distance < 41.0, "{}", s.distance);
    assert_eq!(r.fleet.separation_ok, Some(true));
    let text = r.to_text();
    assert!(text.contains("ground truth"), "{text}");
    assert!(text.contains("fleet min separation"));
    let json = serde_json::to_value(&r).expect("json");
    assert_eq!(json["vehicles"][0]["source"], "truth");
    // The pictures: SVG and PNG of each, non-trivial.
    assert_eq!(r.plots.len(), 2 * report::PLOT_NAMES.len());
    for name in report::PLOT_NAMES {
        let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).expect("svg");
        assert!(svg.contains("<svg") && svg.contains("<text"), "{name}.svg");
        let png = std::fs::read(dir.join(format!("{name}.png"))).expect("png");
        assert!(
            png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000,
            "{name}.png"
        );
    }
    // The subcommand entry point runs on the same directory (JSON, no pictures).
    report::run(&report::ReportArgs {
        dir: dir.clone(),
        json: true,
        no_plots: true,
        grid: 4,
        html: true,
    })
    .expect("report run");
    // --html: one page with the flight's data and the script inline.
    let page = std::fs::read_to_string(dir.join("report.html")).expect("report.html");
    assert!(
        page.contains("const DATA = {\"mission\""),
        "no data in the page"
    );
    assert!(
        page.contains("\"vehicles\":[{\"id\":"),
        "no vehicle in the page"
    );
    assert!(!page.contains("/*SCRIPT*/") && !page.contains("src=\"http"));
    // Without the truth file the flight log is the source.
    std::fs::remove_file(dir.join("truth.csv")).expect("rm");
    let r = analyze_dir_with(
        &dir,
        &ReportOptions {
            plots: false,
            ..ReportOptions::default()
        },
    )
    .expect("report");
    assert!(r.plots.is_empty());
    for v in &r.vehicles {
        assert_eq!(v.source, Source::FlightLog);
        assert!((v.tracking.expect("t").rms - 0.3).abs() < 1e-3);
    }
}

// ----------------------------------------------------------------------------------------
// The fixture: two vehicles opposite each other on a 20 m circle at 10 m, one lap in 30 s.

const FIXTURE_MISSION: &str = r#"# Fixture for tests/report_metrics.rs (generated by regenerate_fixture).
name = "report-fixture"

[origin]
frame = "local"

[contour]
kind = "circle"
radius = 20.0
z = 10.0
steps = 12

[map]
scale = 1.0

[safety]
min_separation = 3.0
max_radius = 40.0
min_alt = 2.0
max_alt = 30.0

[[vehicle]]
id = 1
home = [0.0, -40.0, 0.0]

[[vehicle]]
id = 2
home = [5.0, -40.0, 0.0]
"#;

fn round4(v: Vector3<f64>) -> Vector3<f64> {
    v.map(|c| (c * 1e4).round() / 1e4)
}

/// Setpoint of vehicle `i` at patrol time `tp` (s), with a bounded wobble in its frame, and
/// the frame (E1 inward, E2 up).
fn fixture_setpoint(i: usize, tp: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, usize) {
    let theta = TAU * tp / 30.0 + i as f64 * TAU / 2.0;
    let (s, c) = theta.sin_cos();
    let e1 = Vector3::new(-c, -s, 0.0);
    let e2 = Vector3::new(0.0, 0.0, 1.0);
    let a = 0.8 * (1.3 * tp + i as f64).sin();
    let b = 0.8 * (0.7 * tp).cos();
    let p = Vector3::new(20.0 * c, 20.0 * s, 10.0) + a * e1 + b * e2;
    let station = ((theta.rem_euclid(TAU) / (TAU / 12.0)).round() as usize) % 12;
    (p, e1, e2, station)
}

fn fixture_logs() -> Vec<(String, Vec<u8>)> {
    let homes = [Vector3::new(0.0, -40.0, 0.0), Vector3::new(5.0, -40.0, 0.0)];
    let mut files = vec![(
        "mission.toml".to_string(),
        FIXTURE_MISSION.as_bytes().to_vec(),
    )];
    let mut truth = String::from("t,sysid,n,e,d,vn,ve,vd,roll,pitch,yaw,mode,armed,landed\n");
    // Truth at 10 Hz over 9..45 s (wider than the logs), 0.2 m above the setpoint.
    for k in 0..=360 {
        let boot = 9.0 + 0.1 * k as f64;
        for (i, home) in homes.iter().enumerate() {
            let tp = (boot - 12.0).clamp(0.0, 30.0);
            let (sp, _, e2, _) = fixture_setpoint(i, tp);
            let ned = round4(enu_to_ned(sp + 0.2 * e2 - home));
            truth.push_str(&format!(
                "{boot:.1},{},{},{},{},0,0,0,0,0,0,GUIDED,1,0\n",
                i + 1,
                ned.x,
                ned.y,
                ned.z
            ));
        }
    }
    // Flight logs at 5 Hz from boot 10 s: 2 s transit, 30 s patrol, 1.8 s paused.
    for i in 0..2 {
        let mut w =
            FlightLogWriter::with_policy(Vec::new(), "mem", FlushPolicy::EveryRow).expect("writer");
        for k in 0..=169u32 {
            let ms = 10_000 + 200 * k;
            let boot = f64::from(ms) / 1000.0;
            let (state, tp) = match boot {
                b if b < 12.0 => ("Transit", 0.0),
                b if b < 42.0 => ("Patrol", b - 12.0),
                _ => ("Paused", 30.0),
            };
            let (sp, e1, _, station) = fixture_setpoint(i, tp);
            let sp = round4(sp);
            let pos = sp + 0.3 * round4(e1) / round4(e1).norm();
            w.write_row(&FlightRow {
                t: tp,
                time_boot_ms: ms,
                state: parse_state(state).expect("a state name"),
                sp_pos: sp,
                sp_vel: Vector3::zeros(),
                sp_acc: Vector3::zeros(),
                sp_yaw: 0.0,
                pos,
                vel: Vector3::zeros(),
                err: (pos - sp).norm(),
                station: (state == "Patrol").then_some(station),
                ..FlightRow::default()
            })
            .expect("row");
        }
        files.push((
            format!("vehicle-{}.csv", i + 1),
            w.into_inner().expect("bytes"),
        ));
    }
    files.push(("truth.csv".into(), truth.into_bytes()));
    let readme = "Report fixture: two vehicles opposite each other on a 20 m circle (one lap in \
                  30 s), flight logs at 5 Hz (pos 0.3 m inside the setpoint), truth at 10 Hz \
                  (0.2 m above it). Generated by `cargo test -p hyperpatrol --test \
                  integration report_metrics:: -- --ignored regenerate_fixture`.\n";
    files.push(("README.md".into(), readme.as_bytes().to_vec()));
    files
}

#[test]
#[ignore = "writes tests/data/flight/; run by hand when the fixture must change"]
fn regenerate_fixture() {
    let dir = fixture_dir();
    std::fs::create_dir_all(&dir).expect("fixture dir");
    for (name, bytes) in fixture_logs() {
        std::fs::write(dir.join(name), bytes).expect("write fixture");
    }
}
