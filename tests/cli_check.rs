//! `hyperpatrol check`: every bad mission of the corpus exits 2 naming its field, without a
//! panic; every shipped config exits 0.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_hyperpatrol");

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn check(args: &[&str], mission: &Path) -> Output {
    Command::new(BIN)
        .arg("--log-level")
        .arg("warn")
        .arg("check")
        .args(args)
        .arg(mission)
        .output()
        .expect("run the hyperpatrol binary")
}

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir)
        .expect("read the directory")
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_bad_mission_exits_2_and_names_its_field() {
    let files = toml_files(&root().join("tests/data/bad_missions"));
    assert!(files.len() >= 25, "only {} bad missions", files.len());
    let mut failures = Vec::new();
    for f in &files {
        let src = fs::read_to_string(f).expect("read the mission");
        let expect = src
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{} lacks its '# expect: <path>' line", f.display()))
            .trim()
            .to_string();
        let out = check(&[], f);
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        // The problem must be reported as a `path: message` line for that very path.
        let names_it = stdout
            .lines()
            .any(|l| l.starts_with(&format!("{expect}: ")));
        if out.status.code() != Some(2) || !names_it || stderr.contains("panicked") {
            failures.push(format!(
                "{}: exit {:?}, expected a line '{expect}: ...'\nstdout: {stdout}\nstderr: {stderr}",
                f.display(),
                out.status.code()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn json_output_is_a_list_of_issues() {
    let f = root().join("tests/data/bad_missions/rate_200.toml");
    let out = check(&["--json"], &f);
    assert_eq!(out.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    let list = v.as_array().expect("a JSON list");
    assert_eq!(list.len(), 1);
    assert_eq!(list[0]["path"], "stream.rate_hz");
    assert!(list[0]["message"]
        .as_str()
        .is_some_and(|m| m.contains("200")));
}

#[test]
fn every_config_is_valid() {
    let files = toml_files(&root().join("config"));
    assert!(files.len() >= 3, "tower, stadium and pyramid at least");
    for f in &files {
        let out = check(&[], f);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}: {}{}",
            f.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        // Warnings (a slip margin below min_separation is one), the summary, then the
        // keep-outs' lines of a mission that has them.
        let keepout_line = |l: &str| {
            ["keep-out \"", "scale adapted at ", "coverage price: "]
                .iter()
                .any(|p| l.starts_with(p))
        };
        let (ko, rest): (Vec<&str>, Vec<&str>) = stdout.lines().partition(|l| keepout_line(l));
        let (ok, warnings): (Vec<&str>, Vec<&str>) =
            rest.into_iter().partition(|l| l.starts_with("ok: "));
        assert_eq!(ok.len(), 1, "{stdout}");
        assert!(
            warnings.iter().all(|w| w.starts_with("warning: ")),
            "{stdout}"
        );
        if f.ends_with("tower-crane.toml") {
            // One line per keep-out, the adapted stations and the price.
            assert_eq!(ko.len(), 3 + 2, "{stdout}");
            assert!(ko.iter().all(|l| !l.contains("closest -")), "{stdout}");
        } else {
            assert!(ko.is_empty(), "{stdout}");
        }
        let stdout = ok[0];
        // Every shipped mission has a fleet: the closest approach and the slip margin, which
        // can only be smaller (a slip of 0 is one of the slips allowed).
        let closest = number_after(stdout, "closest approach ");
        let slip = number_after(stdout, "slip margin ");
        assert!(slip <= closest, "{}: {stdout}", f.display());
        assert!(stdout.contains(" m at ±2 s (vehicle "), "{stdout}");
        let json = check(&["--json"], f);
        assert_eq!(json.status.code(), Some(0));
        let v: serde_json::Value = serde_json::from_slice(&json.stdout).expect("JSON");
        assert_eq!(v, serde_json::json!([]));
    }
}

/// The number (metres) printed right after `label`.
fn number_after(text: &str, label: &str) -> f64 {
    let rest = text
        .split_once(label)
        .unwrap_or_else(|| panic!("no {label:?} in {text}"))
        .1;
    let num: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.')
        .collect();
    num.parse()
        .unwrap_or_else(|e| panic!("{label:?} {num:?}: {e}"))
}

#[test]
fn unreadable_file_is_a_runtime_error() {
    let out = check(&[], &root().join("tests/data/no-such-mission.toml"));
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read mission"));
}

#[test]
fn usage_errors_exit_2() {
    let out = Command::new(BIN)
        .args(["check", "--no-such-flag", "x.toml"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let out = Command::new(BIN).arg("frobnicate").output().expect("run");
    assert_eq!(out.status.code(), Some(2));
}

/// `check --cycles N` of a mission of cycles prints one line per cycle, the same lines for the
/// same cycles whatever N (the search is a function of the mission); on a mission without
/// cycles it is refused with the reason.
#[test]
fn check_cycles_prints_each_cycle_the_same_way_every_time() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli-check-cycles");
    fs::create_dir_all(&dir).expect("tmp dir");
    let tower = fs::read_to_string(root().join("config/tower.toml")).expect("tower");
    let endless = dir.join("tower-endless.toml");
    fs::write(
        &endless,
        tower.replace(
            "# waypoints: default",
            "cycles = \"endless\"\n# waypoints: default",
        ),
    )
    .expect("write");
    let rows = |n: &str| {
        let out = check(&["--cycles", n], &endless);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stdout)
        );
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let rows: Vec<String> = text
            .lines()
            .skip_while(|l| !l.starts_with("cycle "))
            .skip(1)
            .map(str::to_string)
            .collect();
        (text, rows)
    };
    let (two_text, two) = rows("2");
    let (_, four) = rows("4");
    assert!(
        two_text.contains("2 cycles of an endless patrol checked"),
        "{two_text}"
    );
    assert_eq!(two.len(), 2, "{two:?}");
    assert_eq!(four.len(), 4, "{four:?}");
    assert_eq!(
        two[..],
        four[..2],
        "the first cycles depend on nothing after them"
    );
    for (k, row) in four.iter().enumerate() {
        assert!(row.trim_start().starts_with(&k.to_string()), "{row}");
        // Every cycle's closest approach on one clock keeps min_separation (2 m).
        let d: f64 = row
            .split_whitespace()
            .nth(3)
            .and_then(|w| w.parse().ok())
            .unwrap_or_else(|| panic!("no distance in {row}"));
        assert!(d >= 2.0, "{row}");
    }
    let out = check(&["--cycles", "2"], &root().join("config/tower.toml"));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stdout).contains("map.cycles: is not set"));
}
