//! What a person reads in the logs: plain text when stderr is not a terminal (a file, a pipe,
//! journald), so a redirected log has no colour escape codes.

use std::process::Command;

#[test]
fn logs_to_a_pipe_have_no_escape_codes() {
    let mission = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/python/missions/ring1.toml"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_hyperpatrol"))
        .args([
            "run",
            mission,
            "--link",
            "udpin:127.0.0.1:0",
            "--duration",
            "0.3",
        ])
        .output()
        .expect("hyperpatrol runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("link open"),
        "no log line on stderr: {stderr}"
    );
    assert!(
        !stderr.contains('\u{1b}'),
        "escape codes in a piped log: {stderr:?}"
    );
}
