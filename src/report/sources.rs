//! Readers for the log directory's other sources: the simulator's ground truth and the tlog's
//! clock pairs (wall clock vs each vehicle's `time_boot_ms`).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use super::ReportError;
use crate::geo::local_ned_to_mission;
use crate::mavio::MavMessage;
use crate::record::TlogReader;

/// Columns the simulator's `--record` CSV starts with (`hyperpatrol-sim`'s `TRUTH_HEADER`).
pub const TRUTH_COLUMNS: [&str; 14] = [
    "t", "sysid", "n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw", "mode", "armed",
    "landed",
];

/// Ground-truth positions per system id: `(sim seconds, NED metres from the vehicle's own
/// home)`, time-sorted.
pub type TruthTracks = BTreeMap<u8, Vec<(f64, Vector3<f64>)>>;

/// Reads a truth CSV. The simulator's clock is also every simulated vehicle's boot clock, so
/// `t` lines up with `time_boot_ms / 1000` of the flight logs.
pub fn read_truth(path: &Path) -> Result<TruthTracks, ReportError> {
    let f = File::open(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_truth(BufReader::new(f), path)
}

/// Parses truth CSV text (`path` names it in errors).
pub fn parse_truth(r: impl BufRead, path: &Path) -> Result<TruthTracks, ReportError> {
    let bad = |line: usize, reason: String| ReportError::BadRow {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut out = TruthTracks::new();
    let mut header = false;
    for (i, line) in r.lines().enumerate() {
        let n = i + 1;
        let line = line.map_err(|source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let line = line.trim_end_matches('\r');
        if !header {
            let want = TRUTH_COLUMNS.join(",");
            if !line.starts_with(&want) {
                return Err(bad(n, format!("header must start with `{want}`")));
            }
            header = true;
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < TRUTH_COLUMNS.len() {
            return Err(bad(
                n,
                format!("{} fields, expected {}", f.len(), TRUTH_COLUMNS.len()),
            ));
        }
        let num = |k: usize| -> Result<f64, ReportError> {
            f[k].trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    bad(
                        n,
                        format!("column {}: `{}` is not a number", TRUTH_COLUMNS[k], f[k]),
                    )
                })
        };
        let sysid = f[1]
            .trim()
            .parse::<u8>()
            .map_err(|_| bad(n, format!("column sysid: `{}` is not a system id", f[1])))?;
        let sample = (num(0)?, Vector3::new(num(2)?, num(3)?, num(4)?));
        out.entry(sysid).or_default().push(sample);
    }
    if !header {
        return Err(ReportError::EmptyLog {
            path: path.to_path_buf(),
        });
    }
    for track in out.values_mut() {
        track.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(out)
}

/// Converts a truth track (NED from the vehicle's home) into the mission frame (ENU), given the
/// vehicle's home in mission ENU.
pub fn truth_to_mission(
    track: &[(f64, Vector3<f64>)],
    home_enu: Vector3<f64>,
) -> Vec<(f64, Vector3<f64>)> {
    track
        .iter()
        .map(|(t, ned)| (*t, local_ned_to_mission(*ned, home_enu)))
        .collect()
}

/// How one vehicle's boot clock runs against the tlog's wall clock:
/// `wall = wall_at_boot + boot / speedup` (seconds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClockFit {
    /// Wall-clock (Unix) seconds at boot 0, from the least delayed message.
    pub wall_at_boot: f64,
    /// Boot seconds per wall second: the simulator's `--speedup`, 1 on real hardware.
    pub speedup: f64,
}

impl ClockFit {
    /// The wall-clock time of boot time `boot` (s).
    pub fn wall(&self, boot: f64) -> f64 {
        self.wall_at_boot + boot / self.speedup
    }

    /// Fits `pairs` of (boot s, wall s): the slope by least squares (a recording delay that
    /// does not grow with time does not tilt it), then the intercept through the least
    /// delayed pair, since a message is recorded after its stamp, never before. Fewer than
    /// two distinct boot times, or a slope that is no clock, give speedup 1.
    pub fn fit(pairs: &[(f64, f64)]) -> Option<ClockFit> {
        let n = pairs.len() as f64;
        let (mb, mw) = pairs
            .iter()
            .fold((0.0, 0.0), |(b, w), p| (b + p.0 / n, w + p.1 / n));
        let (sbw, sbb) = pairs.iter().fold((0.0, 0.0), |(bw, bb), (b, w)| {
            (bw + (b - mb) * (w - mw), bb + (b - mb) * (b - mb))
        });
        // Wall seconds per boot second.
        let slope = sbw / sbb;
        let speedup = if slope.is_finite() && slope > 0.0 {
            1.0 / slope
        } else {
            1.0
        };
        let wall_at_boot = pairs
            .iter()
            .map(|(b, w)| w - b / speedup)
            .reduce(f64::min)?;
        Some(ClockFit {
            wall_at_boot,
            speedup,
        })
    }
}

/// What the tlog says about the clocks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClockPairs {
    /// Per system id: its boot clock against the wall clock.
    pub fits: BTreeMap<u8, ClockFit>,
    /// Frames read.
    pub frames: u64,
    /// The first corrupt entry, if reading stopped early.
    pub stopped: Option<String>,
}

/// Reads `(recorded at, time_boot_ms)` pairs from a tlog's position and attitude messages and
/// fits each vehicle's boot clock to the wall clock, so that vehicles whose boot clocks differ
/// can be put on one clock, and a time on it told as a time of day (a simulator faster than
/// real time runs its boot clocks faster than the wall clock). A corrupt tail is not an
/// error: what was read before it is used, and the reason is kept.
pub fn read_clock_pairs(path: &Path) -> Result<ClockPairs, ReportError> {
    let reader = TlogReader::open(path)?;
    let mut out = ClockPairs::default();
    let mut pairs: BTreeMap<u8, Vec<(f64, f64)>> = BTreeMap::new();
    for entry in reader {
        let entry = match entry {
            Ok(e) => e,
            Err(e) => {
                out.stopped = Some(e.to_string());
                break;
            }
        };
        out.frames += 1;
        let boot_ms = match &entry.frame.msg {
            Some(MavMessage::LOCAL_POSITION_NED(m)) => m.time_boot_ms,
            Some(MavMessage::GLOBAL_POSITION_INT(m)) => m.time_boot_ms,
            Some(MavMessage::ATTITUDE(m)) => m.time_boot_ms,
            _ => continue,
        };
        let wall = entry.timestamp_us as f64 / 1e6;
        pairs
            .entry(entry.frame.header.system.0)
            .or_default()
            .push((f64::from(boot_ms) / 1000.0, wall));
    }
    out.fits = pairs
        .into_iter()
        .filter_map(|(id, p)| Some((id, ClockFit::fit(&p)?)))
        .collect();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_rows_convert_ned_to_mission_enu() {
        let text = "t,sysid,n,e,d,vn,ve,vd,roll,pitch,yaw,mode,armed,landed\n\
                    0.5,2,1.0,2.0,-3.0,0,0,0,0,0,0,GUIDED,1,0\n\
                    0.0,2,0,0,0,0,0,0,0,0,0,GUIDED,1,1\n";
        let tr = parse_truth(text.as_bytes(), Path::new("truth.csv")).expect("valid");
        let v = &tr[&2];
        assert_eq!(v[0].0, 0.0, "sorted by time");
        let enu = truth_to_mission(v, Vector3::new(10.0, 20.0, 1.0));
        // n=1, e=2, d=-3 → ENU (2, 1, 3) + home.
        assert_eq!(enu[1].1, Vector3::new(12.0, 21.0, 4.0));
    }

    #[test]
    fn bad_truth_rows_name_the_line() {
        let text = "t,sysid,n,e,d,vn,ve,vd,roll,pitch,yaw,mode,armed,landed\n\
                    0.5,2,1.0,2.0,-3.0,0,0,0,0,0,0,GUIDED,1,0\n\
                    0.6,2,1.0,oops,-3.0,0,0,0,0,0,0,GUIDED,1,0\n";
        match parse_truth(text.as_bytes(), Path::new("truth.csv")) {
            Err(ReportError::BadRow { line, reason, .. }) => {
                assert_eq!(line, 3);
                assert!(reason.contains("column e"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            parse_truth("".as_bytes(), Path::new("t")),
            Err(ReportError::EmptyLog { .. })
        ));
        assert!(matches!(
            parse_truth("x,y\n".as_bytes(), Path::new("t")),
            Err(ReportError::BadRow { line: 1, .. })
        ));
    }

    /// A tlog of vehicles 1 and 2 booted at wall 1000 s and 1003.5 s, their boot clocks
    /// running `speedup` times the wall clock, each message recorded 0..40 ms late.
    fn synthetic_tlog(speedup: f64, name: &str) -> std::path::PathBuf {
        use crate::mavio::{dialect, encode_v2, ComponentId, FrameHeader, SystemId};
        use crate::record::TlogWriter;
        let frame = |sys: u8, boot_ms: u32| {
            let msg = MavMessage::LOCAL_POSITION_NED(dialect::LOCAL_POSITION_NED_DATA {
                time_boot_ms: boot_ms,
                ..Default::default()
            });
            encode_v2(
                FrameHeader {
                    system: SystemId(sys),
                    component: ComponentId(1),
                    sequence: 0,
                },
                &msg,
            )
        };
        let mut entries = Vec::new();
        for k in 0..200u32 {
            let late_us = u64::from(k % 5) * 10_000;
            let boot_ms = 100 * k;
            for (sys, booted_s) in [(1, 1000.0), (2, 1003.5)] {
                let wall_s = booted_s + f64::from(boot_ms) / 1000.0 / speedup;
                entries.push(((wall_s * 1e6).round() as u64 + late_us, sys, boot_ms));
            }
        }
        // A tlog is in recording order.
        entries.sort_unstable();
        let mut w = TlogWriter::new(Vec::new());
        for (at, sys, boot_ms) in entries {
            w.write(at, &frame(sys, boot_ms)).expect("write");
        }
        let mut bytes = w.into_inner().expect("bytes");
        bytes.extend_from_slice(&[0u8; 5]); // a cut tail: reported, not fatal
        let dir = std::env::temp_dir().join(format!("hp-report-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("traffic.tlog");
        std::fs::write(&path, &bytes).expect("write");
        path
    }

    #[test]
    fn tlog_clock_pairs_fit_boot_to_wall_at_speedup_1_and_10() {
        for speedup in [1.0, 10.0] {
            let path = synthetic_tlog(speedup, &format!("tlog{speedup}"));
            let pairs = read_clock_pairs(&path).expect("pairs");
            assert_eq!(pairs.frames, 400);
            assert!(pairs.stopped.is_some());
            for (id, booted) in [(1, 1000.0), (2, 1003.5)] {
                let f = pairs.fits[&id];
                assert!(
                    (f.speedup - speedup).abs() < 1e-3 * speedup,
                    "{speedup}: {f:?}"
                );
                // The delays tilt the slope by 6e-5 (their pattern correlates a little with
                // time), which moves the intercept by about a millisecond: well below the
                // report's hundredths of a second.
                assert!((f.wall_at_boot - booted).abs() < 5e-3, "{speedup}: {f:?}");
                // 19.9 boot s later is 19.9/speedup wall s later.
                let want = booted + 19.9 / speedup;
                assert!((f.wall(19.9) - want).abs() < 5e-3, "{speedup}: {f:?}");
            }
            std::fs::remove_dir_all(path.parent().expect("dir")).ok();
        }
    }

    #[test]
    fn one_pair_or_one_boot_time_fits_speedup_1() {
        let one = ClockFit::fit(&[(5.0, 105.0)]).expect("fit");
        assert_eq!((one.speedup, one.wall_at_boot), (1.0, 100.0));
        let same = ClockFit::fit(&[(5.0, 105.2), (5.0, 105.0)]).expect("fit");
        assert_eq!((same.speedup, same.wall_at_boot), (1.0, 100.0));
        assert_eq!(ClockFit::fit(&[]), None);
    }
}
