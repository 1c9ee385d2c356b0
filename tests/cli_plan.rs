//! `hyperpatrol plan`: CSV/JSON output, columns, row counts, filters.

use std::fs;
use std::path::PathBuf;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_hyperpatrol");

/// Two vehicles on a circle, paper timing with T_P = 2 s and 13 waypoints: 24 s each.
const MISSION: &str = r#"
name = "cli-plan"
[contour]
kind = "circle"
radius = 10.0
z = 10.0
steps = 12
[map]
scale = 1.0
transient = 1000
[timing]
mode = "paper"
segment_duration = 2.0
max_speed = 10.0
[stream]
rate_hz = 20
[safety]
separation_policy = "warn"
[[vehicle]]
id = 3
home = [0.0, -40.0, 0.0]
[[vehicle]]
id = 7
home = [5.0, -40.0, 0.0]
"#;

fn mission_file(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_plan_{name}.toml"));
    fs::write(&p, MISSION).expect("write the mission");
    p
}

fn plan(name: &str, args: &[&str]) -> Output {
    plan_at(&mission_file(name), args)
}

/// `plan` of the mission file `mission` with `args`; it must succeed.
fn plan_at<S: AsRef<std::ffi::OsStr>>(mission: &std::path::Path, args: &[S]) -> Output {
    let out = Command::new(BIN)
        .args(["--log-level", "error", "plan"])
        .arg(mission)
        .args(args)
        .output()
        .expect("run the hyperpatrol binary");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn rows(out: &Output) -> Vec<Vec<String>> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn trajectory_csv_header_and_rows() {
    let r = rows(&plan("traj", &["--duration", "3", "--rate", "10"]));
    assert_eq!(
        r[0].join(","),
        "vehicle,t,station,x,y,z,vx,vy,vz,ax,ay,az,yaw"
    );
    // 3 s at 10 Hz: t = 0.0 .. 3.0, 31 rows per vehicle, two vehicles.
    assert_eq!(r.len() - 1, 2 * 31);
    for row in &r[1..] {
        assert_eq!(row.len(), 13);
        for v in row {
            let x: f64 = v.parse().expect("numeric cell");
            assert!(x.is_finite());
        }
    }
    let ts: Vec<f64> = r[1..32].iter().map(|row| row[1].parse().unwrap()).collect();
    assert_eq!(ts[0], 0.0);
    assert!((ts[30] - 3.0).abs() < 1e-12);
    assert_eq!(r[1][0], "3");
    assert_eq!(r[32][0], "7");
    // Paper timing stops at every waypoint: zero velocity at t = 0 and t = 2 s.
    let speed = |row: &Vec<String>| -> f64 {
        (6..9)
            .map(|i| row[i].parse::<f64>().unwrap().powi(2))
            .sum::<f64>()
            .sqrt()
    };
    assert!(speed(&r[1]) < 1e-9 && speed(&r[21]) < 1e-9);
    assert!(speed(&r[11]) > 0.1, "moving mid-segment");
}

#[test]
fn default_duration_and_rate_come_from_the_plan() {
    // 24 s at the mission's 20 Hz: 481 rows for the one vehicle.
    let r = rows(&plan("default", &["--vehicle", "7"]));
    assert_eq!(r.len() - 1, 481);
    assert!(r[1..].iter().all(|row| row[0] == "7"));
    let last: f64 = r[481][1].parse().unwrap();
    assert!((last - 24.0).abs() < 1e-9);
}

#[test]
fn waypoints_csv() {
    let r = rows(&plan("wps", &["--waypoints"]));
    assert_eq!(r[0].join(","), "vehicle,j,station,x,y,z");
    // Closed contour of 12 stations: one lap + 1 = 13 waypoints per vehicle.
    assert_eq!(r.len() - 1, 2 * 13);
    let stations: Vec<usize> = r[1..14].iter().map(|row| row[2].parse().unwrap()).collect();
    let js: Vec<usize> = r[1..14].iter().map(|row| row[1].parse().unwrap()).collect();
    assert_eq!(js, (0..13).collect::<Vec<_>>());
    // Vehicle 0 has phase 0: round the lap and back to station 0.
    assert_eq!(stations, vec![0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 0]);
}

#[test]
fn json_outputs_parse() {
    let out = plan(
        "json",
        &["--format", "json", "--duration", "1", "--rate", "4"],
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let list = v.as_array().expect("list");
    assert_eq!(list.len(), 2 * 5);
    for key in [
        "vehicle", "t", "station", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw",
    ] {
        assert!(list[0].get(key).is_some(), "missing {key}");
    }
    let out = plan(
        "jsonwp",
        &["--format", "json", "--waypoints", "--vehicle", "3"],
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let list = v.as_array().expect("list");
    assert_eq!(list.len(), 13);
    assert_eq!(list[12]["j"], 12);
    assert_eq!(list[0]["vehicle"], 3);
}

#[test]
fn out_file_matches_stdout() {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_plan_out.csv");
    let _ = fs::remove_file(&path);
    let a = plan("out1", &["--duration", "2"]);
    let b = plan(
        "out2",
        &["--duration", "2", "--out", path.to_str().unwrap()],
    );
    assert!(b.stdout.is_empty());
    assert_eq!(fs::read(&path).expect("the --out file"), a.stdout);
}

#[test]
fn unknown_vehicle_and_bad_arguments_exit_2() {
    for args in [
        &["--vehicle", "9"][..],
        &["--rate", "0"][..],
        &["--duration", "-1"][..],
        &["--format", "xml"][..],
    ] {
        let out = Command::new(BIN)
            .arg("plan")
            .arg(mission_file("bad"))
            .args(args)
            .output()
            .expect("run");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    }
}

#[test]
fn invalid_mission_exits_2_with_its_problems() {
    let bad =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad_missions/rate_200.toml");
    let out = Command::new(BIN)
        .arg("plan")
        .arg(bad)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("stream.rate_hz"));
}

/// The check summary's slip margin, as printed ("slip margin 1.23 m").
fn printed_slip_margin(check_stdout: &str) -> String {
    let rest = check_stdout
        .split_once("slip margin ")
        .unwrap_or_else(|| panic!("no slip margin in {check_stdout}"))
        .1;
    rest.split_once(" m").expect("metres").0.to_string()
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(["--log-level", "error"])
        .args(args)
        .output()
        .expect("run the hyperpatrol binary")
}

fn check(path: &std::path::Path) -> Output {
    Command::new(BIN)
        .args(["--log-level", "error", "check"])
        .arg(path)
        .output()
        .expect("run check")
}

/// `plan --deconflict` on the stadium mission: the margin it starts from is `check`'s, it does
/// not get worse, the same seed gives the same proposal, and its tables pasted in place of the
/// mission's pass `check` (policy refuse) with the margin it announced.
#[test]
fn deconflict_proposes_vehicles_that_pass_check() {
    let stadium = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config/stadium.toml");
    let src = fs::read_to_string(&stadium).expect("read stadium");
    let before = check(&stadium);
    assert_eq!(before.status.code(), Some(0));
    let before = printed_slip_margin(&String::from_utf8_lossy(&before.stdout));
    let args = ["plan", "--deconflict", "--iterations", "40", "--seed", "7"];
    let out = run(&[&args[..], &[stadium.to_str().expect("utf-8 path")]].concat());
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let proposal = String::from_utf8_lossy(&out.stdout).to_string();
    let line = proposal
        .lines()
        .find(|l| l.starts_with("# slip margin at ±2 s: "))
        .unwrap_or_else(|| panic!("no margins line in {proposal}"));
    let (from, to) = line
        .trim_start_matches("# slip margin at ±2 s: ")
        .split_once(';')
        .expect("margins")
        .0
        .split_once(" m -> ")
        .expect("before -> after");
    let to = to.trim_end_matches(" m");
    assert_eq!(from, before, "{line}");
    let (from_m, to_m): (f64, f64) = (from.parse().expect("m"), to.parse().expect("m"));
    assert!(to_m >= from_m, "{line}");
    let again = run(&[&args[..], &[stadium.to_str().expect("utf-8 path")]].concat());
    assert_eq!(
        String::from_utf8_lossy(&again.stdout),
        proposal,
        "same seed, same result"
    );

    let head = src
        .split("[[vehicle]]")
        .next()
        .expect("the mission before its vehicles");
    let pasted = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_plan_deconflicted.toml");
    fs::write(&pasted, format!("{head}{proposal}")).expect("write");
    let after = check(&pasted);
    let stdout = String::from_utf8_lossy(&after.stdout);
    assert_eq!(
        after.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&after.stderr)
    );
    assert_eq!(printed_slip_margin(&stdout), to, "{stdout}");
}

#[test]
fn deconflict_refuses_a_single_vehicle_and_other_plan_flags() {
    let p = mission_file("deconflict_one");
    let one = MISSION
        .split("[[vehicle]]\nid = 7")
        .next()
        .expect("first vehicle");
    fs::write(&p, one).expect("write");
    let out = run(&["plan", "--deconflict", p.to_str().expect("utf-8")]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least two"));
    let out = run(&[
        "plan",
        "--deconflict",
        "--waypoints",
        p.to_str().expect("utf-8"),
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "--waypoints conflicts with --deconflict"
    );
}

/// A plan key as a user keeps one: in a file only its owner may read.
#[cfg(unix)]
fn key_file(dir: &std::path::Path, name: &str, secret: &str, mode: u32) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    fs::write(&p, secret).expect("write the key");
    fs::set_permissions(&p, fs::Permissions::from_mode(mode)).expect("chmod");
    p
}

/// `--plan-key` (issue 19 §2): the keyed plan is not the mission's own nor another key's, the
/// same key gives it byte for byte (every companion with the key flies it), `map.key_file`
/// names the same key relative to the mission, and a key others may read or a mission
/// without cycles is refused with exit 2, saying why, without the secret.
#[cfg(unix)]
#[test]
fn a_plan_key_makes_the_plan_its_own() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_plan_key");
    fs::create_dir_all(&dir).expect("dir");
    let cycles = MISSION.replace("transient = 1000", "transient = 1000\ncycles = 2");
    let path = dir.join("keyed.toml");
    fs::write(&path, &cycles).expect("mission");
    let key = key_file(&dir, "plan.key", "the fleet's secret\n", 0o600);
    let other = key_file(&dir, "other.key", "another secret", 0o600);
    let plan_with =
        |args: &[&std::ffi::OsStr], mission: &std::path::Path| plan_at(mission, args).stdout;
    let flag = std::ffi::OsStr::new("--plan-key");
    let bare = plan_with(&[], &path);
    let keyed = plan_with(&[flag, key.as_os_str()], &path);
    assert_eq!(keyed, plan_with(&[flag, key.as_os_str()], &path));
    assert_ne!(keyed, bare);
    assert_ne!(keyed, plan_with(&[flag, other.as_os_str()], &path));
    assert_eq!(bare.len() > 1000, keyed.len() > 1000);
    let named = dir.join("named.toml");
    fs::write(
        &named,
        cycles.replace("cycles = 2", "cycles = 2\nkey_file = \"plan.key\""),
    )
    .expect("mission");
    assert_eq!(
        plan_with(&[], &named),
        keyed,
        "map.key_file names the same key"
    );

    let refused = |args: &[&std::ffi::OsStr], mission: &std::path::Path| {
        let out = Command::new(BIN)
            .arg("check")
            .arg(mission)
            .args(args)
            .output()
            .expect("run");
        assert_eq!(out.status.code(), Some(2));
        let text = String::from_utf8_lossy(&out.stderr).to_string()
            + &String::from_utf8_lossy(&out.stdout);
        assert!(!text.contains("secret"), "{text}");
        text
    };
    let open = key_file(&dir, "open.key", "an open secret", 0o644);
    let text = refused(&[flag, open.as_os_str()], &path);
    assert!(
        text.contains("mode 644") && text.contains("chmod 600"),
        "{text}"
    );
    let single = dir.join("single.toml");
    fs::write(&single, MISSION).expect("mission");
    let text = refused(&[flag, key.as_os_str()], &single);
    assert!(
        text.contains("map.key_file") && text.contains("needs map.cycles"),
        "{text}"
    );
}
