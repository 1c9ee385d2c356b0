use super::*;
use clap::Parser;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    args: AnalyzeArgs,
}

fn run_cli(argv: &[&str]) -> anyhow::Result<String> {
    let cli = Cli::try_parse_from(std::iter::once("analyze").chain(argv.iter().copied()))?;
    let mut buf = Vec::new();
    run_to(&cli.args, &mut buf)?;
    Ok(String::from_utf8(buf)?)
}

#[test]
fn lyapunov_without_map_prints_table_1_for_all_three() {
    let text = run_cli(&["lyapunov", "--iterations", "200000"]).unwrap();
    assert!(text.contains("NDMH"), "{text}");
    assert!(text.contains("Hénon"), "{text}");
    assert!(text.contains("Lozi"), "{text}");
    assert!(text.contains("0.4112, 0.0625"), "{text}");
    assert_eq!(text.lines().count(), 5, "{text}");
}

#[test]
fn lyapunov_json_for_one_map_has_the_sum_rule() {
    let text = run_cli(&[
        "lyapunov",
        "--map",
        "henon",
        "--iterations",
        "100000",
        "--json",
    ])
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 1);
    let ex = rows[0]["exponents"].as_array().unwrap();
    let sum = ex[0].as_f64().unwrap() + ex[1].as_f64().unwrap();
    assert!((sum - 0.3f64.ln()).abs() < 1e-9);
}

#[test]
fn lyapunov_sweep_marks_divergent_values() {
    let text = run_cli(&[
        "lyapunov",
        "--param",
        "u",
        "--from",
        "0.9",
        "--to",
        "0.99",
        "--steps",
        "2",
        "--iterations",
        "20000",
    ])
    .unwrap();
    assert!(text.contains("diverged at iterate"), "{text}");
    assert!(
        text.contains("hyperchaotic") || text.contains("chaotic"),
        "{text}"
    );
}

#[test]
fn bifurcation_json_has_one_column_per_step() {
    let text = run_cli(&[
        "bifurcation",
        "--from",
        "-1",
        "--to",
        "-0.5",
        "--steps",
        "5",
        "--iterations",
        "30",
        "--transient",
        "100",
        "--json",
    ])
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["param"], "d");
    let cols = v["columns"].as_array().unwrap();
    assert_eq!(cols.len(), 5);
    assert_eq!(cols[0]["outcome"]["bounded"].as_array().unwrap().len(), 30);
}

#[test]
fn sensitivity_table_covers_the_window() {
    let text = run_cli(&["sensitivity", "--from-n", "10", "--to-n", "19"]).unwrap();
    // Title, header, 10 rows, summary.
    assert_eq!(text.lines().count(), 13, "{text}");
    assert!(text.contains("(0.11, 0.11)"), "{text}");
}

#[test]
fn coverage_compares_with_random_points() {
    let text = run_cli(&[
        "coverage",
        "--iterations",
        "2000",
        "--json",
        "--checkpoints",
        "4",
    ])
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[3]["points"], 2000);
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap();
    assert!(f(&rows[3], "orbit") >= f(&rows[0], "orbit"));
    assert!(f(&rows[3], "random") > 0.0);
}

#[test]
fn table_pads_columns_and_appends_notes() {
    let mut buf = Vec::new();
    let mut t = Table::new(&mut buf, &[6, 4]).names_first();
    t.row(&["map", "LE1"], Some("paper"))
        .and_then(|()| t.row(&["Hénon", "0.42"], None))
        .unwrap();
    let text = String::from_utf8(buf).unwrap();
    assert_eq!(text, "map     LE1  paper\nHénon  0.42\n");
    let mut buf = Vec::new();
    Table::new(&mut buf, &[5, 3])
        .row(&["1.5", "-"], None)
        .unwrap();
    assert_eq!(String::from_utf8(buf).unwrap(), "  1.5   -\n");
}

#[test]
fn bad_arguments_are_clear_errors() {
    let e = run_cli(&["lyapunov", "--set", "zz=1", "--map", "ndmh"]).unwrap_err();
    assert!(e.to_string().contains("no parameter `zz`"), "{e}");
    assert!(run_cli(&["bifurcation", "--param", "k"]).is_err());
    assert!(run_cli(&["lyapunov", "--set", "u"]).is_err());
    assert!(run_cli(&["sensitivity", "--init", "nan,1"]).is_err());
    let e = run_cli(&["sensitivity", "--set", "u=0.99", "--to-n", "59000"]).unwrap_err();
    assert!(e.to_string().contains("try u <= 0.95"), "{e}");
}

/// The tower at three cycles, in a file of its own (`analyze adversary` reads missions).
fn tower_cycles(name: &str) -> std::path::PathBuf {
    let src = include_str!("../../config/tower.toml")
        .replace("# waypoints: default", "cycles = 3\n# waypoints: default");
    let dir = std::env::temp_dir().join(format!("hp-adversary-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join(name);
    std::fs::write(&p, src).expect("mission");
    p
}

/// Every compared patrol is scored, and what holds by definition holds: success rates are
/// rates, and an intruder who predicts exactly (the mission file) never does worse than one
/// who predicts from what it watched (it starts in a free window whenever there is one).
#[test]
fn adversary_scores_every_variant_and_the_mission_file_is_the_best_predictor() {
    let path = tower_cycles("tower3.toml");
    let text = run_cli(&[
        "adversary",
        path.to_str().expect("utf-8"),
        "--json",
        "--points",
        "60",
    ])
    .expect("adversary");
    let rows: serde_json::Value = serde_json::from_str(&text).expect("json");
    let rows = rows.as_array().expect("rows");
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["variant"].as_str().expect("name"))
        .collect();
    assert_eq!(
        names,
        [
            "mission",
            "chaotic schedule",
            "steady, pace 0.51",
            "fixed orbit (S = 0)",
            "NDMH, one plan",
            "Henon",
            "Lozi",
            "uniform random"
        ]
    );
    for r in rows {
        let get = |o: &str, k: &str| r[o][k].as_f64().expect("a number");
        for o in ["analogue", "mission_file"] {
            for k in ["oblivious", "informed"] {
                assert!((0.0..=1.0).contains(&get(o, k)), "{r}");
            }
        }
        assert!(
            get("mission_file", "informed") >= get("analogue", "informed"),
            "{r}"
        );
        assert_eq!(
            get("mission_file", "oblivious"),
            get("analogue", "oblivious")
        );
        assert_eq!(get("visits", "oblivious"), get("analogue", "oblivious"));
        assert!((0.0..=1.0).contains(&get("visits", "informed")), "{r}");
        assert!(r["without_key"].is_null());
        let horizons = r["predictability"].as_array().expect("predictability");
        assert_eq!(horizons.len(), 4, "{r}");
    }
    // Watched for a cycle and a quarter, the fixed orbit is foretold to within a tenth of the
    // spread 30 s on (its period found); the mission's patrol is not.
    let at_30 = |i: usize| {
        let e = &rows[i]["predictability"][3];
        let best = e["analogue_m"]
            .as_f64()
            .expect("m")
            .min(e["velocity_m"].as_f64().expect("m"));
        best / e["guess_m"].as_f64().expect("m")
    };
    assert!(at_30(3) < 0.1, "fixed orbit: {}", rows[3]["predictability"]);
    assert!(at_30(0) > 0.5, "mission: {}", rows[0]["predictability"]);
    // The table form has the same rows, in both tables.
    let table =
        run_cli(&["adversary", path.to_str().expect("utf-8"), "--points", "60"]).expect("table");
    assert_eq!(table.lines().count(), 2 * (3 + names.len()), "{table}");
    // A watch of less than one sample (0.1 s at dt 0.5 s) predicts nothing, without a panic.
    let short = run_cli(&[
        "adversary",
        path.to_str().expect("utf-8"),
        "--observe",
        "0.1",
        "--points",
        "20",
    ])
    .expect("a watch shorter than a sample");
    assert!(short.contains(" - "), "{short}");
}

/// With the plan key, an intruder holding the mission file but not the key (observer iii)
/// predicts from the keyless plans; on the tower that is worth nothing like the key's own
/// plans (observer ii).
#[cfg(unix)]
#[test]
fn adversary_with_a_key_scores_the_observer_without_it() {
    use std::os::unix::fs::PermissionsExt;
    let path = tower_cycles("tower3k.toml");
    let key = path.with_file_name("plan.key");
    std::fs::write(&key, "adversary test key\n").expect("key");
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    let args = [
        "adversary",
        path.to_str().expect("utf-8"),
        "--plan-key",
        key.to_str().expect("utf-8"),
        "--json",
        "--points",
        "60",
    ];
    let rows: serde_json::Value =
        serde_json::from_str(&run_cli(&args).expect("adversary")).expect("json");
    let r = &rows[0];
    assert_eq!(r["variant"], "mission, keyed");
    let adv = |o: &str| r[o]["informed"].as_f64().unwrap() - r[o]["oblivious"].as_f64().unwrap();
    assert!(adv("without_key") < 0.5 * adv("mission_file"), "{r}");
}
