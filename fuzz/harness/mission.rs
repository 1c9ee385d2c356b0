//! The mission TOML parser, validator and planner (`hyperpatrol check`): never panics, and
//! (run with `-timeout`) never takes long, whatever the file asks for.

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match hyperpatrol::preflight::validate(text) {
        Ok(v) => {
            assert_eq!(v.plans.len(), v.mission.vehicles.len());
            for p in &v.plans {
                let d = p.duration();
                assert!(d.is_finite() && d >= 0.0);
                let s = p.sample(d * 0.5);
                assert!(s.pos.iter().all(|c| c.is_finite()), "{s:?}");
            }
        }
        Err(e) => assert!(!e.issues.is_empty()),
    }
}
