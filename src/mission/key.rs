//! Plan keys (issue 19): a secret that, with the mission, decides the map states of a patrol,
//! so that the mission file alone no longer gives the patrol away.
//!
//! Without a key the per-cycle candidate search ([`crate::plan::cycles`]) draws its perturbations
//! from `map.search_seed`, which is in the mission: anyone holding the file computes every
//! plan. With a key they are drawn from HMAC-SHA-256(key, label ‖ mission name ‖ vehicle id ‖
//! cycle ‖ candidate), and a keyed cycle never takes the mission's own orbit (candidate 0):
//! every companion holding the key runs the same search and gets the same plans; without it
//! the states are 2 × 52 bits of a ±1e-3 box, iterated through 40 iterates of the chaotic map
//! before they are flown.
//!
//! The key is read from a file only its owner may access (as the signing key), is never
//! printed (`Debug` says `<redacted>`), and never leaves the process: nothing derived from it
//! but the flown positions goes on the wire.

use std::fmt;
use std::path::Path;

use hmac::{Hmac, KeyInit, Mac};
use sha2::{Digest, Sha256};

use super::{Mission, VehicleId};

/// Domain separation of the candidate streams (each use of the key has its own label).
const CANDIDATE_LABEL: &[u8] = b"hyperpatrol plan key v1: candidate";
/// Domain separation of the chaotic schedule's orbit.
const SCHEDULE_LABEL: &[u8] = b"hyperpatrol plan key v1: schedule";

/// Why a plan key cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PlanKeyError {
    /// Unreadable, or readable by group or others.
    #[error("plan key file: {0}")]
    File(#[from] mavframe::SecretFileError),
    /// Nothing but whitespace.
    #[error("plan key file {0} is empty")]
    Empty(String),
    /// `map.key_file` of a mission read from no file (nothing to resolve it against).
    #[error("map.key_file names the plan key relative to the mission file, and this mission was not read from one: give the key with --plan-key")]
    Unresolved,
}

/// Why a mission file could not be read with its key.
#[derive(Debug, thiserror::Error)]
pub enum MissionFileError {
    /// The mission file could not be read.
    #[error("cannot read mission {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Its plan key cannot be used.
    #[error("{path}: {source}")]
    Key {
        /// The mission file.
        path: String,
        /// Why.
        #[source]
        source: PlanKeyError,
    },
}

/// A mission file's text and the mission it holds, with its plan key (or its problems).
pub type KeyedMission = (String, Result<Mission, super::MissionErrors>);

/// Reads and parses a mission file and gives it its plan key (`plan_key`, else its
/// `map.key_file`). The inner error is the mission's own problems.
pub fn read_keyed(path: &Path, plan_key: Option<&Path>) -> Result<KeyedMission, MissionFileError> {
    let shown = || path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|source| MissionFileError::Read {
        path: shown(),
        source,
    })?;
    let m = match super::parse(&src) {
        Ok(m) => m,
        Err(e) => return Ok((src, Err(e))),
    };
    let key = mission_key(&m, Some(path), plan_key).map_err(|source| MissionFileError::Key {
        path: shown(),
        source,
    })?;
    Ok((src, m.with_plan_key(key)))
}

/// The plan key a mission is flown with: `arg` (`--plan-key FILE`) if given, else the
/// mission's `map.key_file`, relative to the directory of the mission file `mission_path`.
pub fn mission_key(
    m: &Mission,
    mission_path: Option<&Path>,
    arg: Option<&Path>,
) -> Result<Option<PlanKey>, PlanKeyError> {
    if let Some(p) = arg {
        return PlanKey::load(p).map(Some);
    }
    let Some(file) = m.key_file.as_deref() else {
        return Ok(None);
    };
    let dir = mission_path
        .ok_or(PlanKeyError::Unresolved)?
        .parent()
        .unwrap_or_else(|| Path::new(""));
    PlanKey::load(&dir.join(file)).map(Some)
}

/// A plan key: SHA-256 of the secret in the key file (surrounding whitespace, the file's
/// newline, is not part of it). Never printed.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct PlanKey([u8; 32]);

impl fmt::Debug for PlanKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("PlanKey(<redacted>)")
    }
}

impl PlanKey {
    /// The key of a secret (a passphrase or any text); `None` when it is blank.
    pub fn from_secret(text: &str) -> Option<Self> {
        let s = text.trim();
        (!s.is_empty()).then(|| Self(Sha256::digest(s.as_bytes()).into()))
    }

    /// Reads a key file, refused unless only its owner may access it.
    pub fn load(path: &Path) -> Result<Self, PlanKeyError> {
        let text = mavframe::read_secret_file(path)?;
        Self::from_secret(&text).ok_or_else(|| PlanKeyError::Empty(path.display().to_string()))
    }

    /// HMAC-SHA-256 under the key, fed `label` and the length-prefixed mission name.
    fn mac(&self, label: &[u8], mission: &str) -> Hmac<Sha256> {
        let mut mac = <Hmac<Sha256> as KeyInit>::new_from_slice(&self.0)
            .expect("HMAC takes a key of any length");
        mac.update(label);
        mac.update(&(mission.len() as u64).to_le_bytes());
        mac.update(mission.as_bytes());
        mac
    }

    /// The 32-byte seed of the chaotic schedule of the mission named `mission`.
    pub fn schedule_seed(&self, mission: &str) -> [u8; 32] {
        self.mac(SCHEDULE_LABEL, mission)
            .finalize()
            .into_bytes()
            .into()
    }

    /// The 32-byte seed of candidate `candidate` of vehicle `vehicle`'s cycle `cycle` in the
    /// mission named `mission`. Each field is length-prefixed or fixed-size, so no two
    /// different inputs share a message.
    pub fn candidate_seed(
        &self,
        mission: &str,
        vehicle: VehicleId,
        cycle: usize,
        candidate: usize,
    ) -> [u8; 32] {
        let mut mac = self.mac(CANDIDATE_LABEL, mission);
        mac.update(&u32::from(vehicle.0).to_le_bytes());
        mac.update(&(cycle as u64).to_le_bytes());
        mac.update(&(candidate as u64).to_le_bytes());
        mac.finalize().into_bytes().into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(s: &str) -> PlanKey {
        PlanKey::from_secret(s).expect("a key")
    }

    #[test]
    fn the_seed_depends_on_every_input_and_on_the_key() {
        let k = key("correct horse");
        let base = k.candidate_seed("tower", VehicleId(1), 3, 5);
        assert_eq!(
            base,
            key("correct horse\n").candidate_seed("tower", VehicleId(1), 3, 5)
        );
        for other in [
            key("correct horsf").candidate_seed("tower", VehicleId(1), 3, 5),
            k.candidate_seed("towe", VehicleId(1), 3, 5),
            k.candidate_seed("tower", VehicleId(2), 3, 5),
            k.candidate_seed("tower", VehicleId(1), 4, 5),
            k.candidate_seed("tower", VehicleId(1), 3, 6),
        ] {
            assert_ne!(base, other);
        }
    }

    #[test]
    fn the_seed_is_hmac_sha256_of_the_framed_inputs() {
        // RFC 2104 HMAC over the documented message, recomputed by hand with sha2 alone.
        let secret = "k";
        let k: [u8; 32] = Sha256::digest(secret.as_bytes()).into();
        let mut msg = CANDIDATE_LABEL.to_vec();
        msg.extend(5u64.to_le_bytes());
        msg.extend(b"tower");
        msg.extend(7u32.to_le_bytes());
        msg.extend(2u64.to_le_bytes());
        msg.extend(9u64.to_le_bytes());
        let pad = |b: u8| -> Vec<u8> {
            let mut p = [b; 64];
            for (x, y) in p.iter_mut().zip(k) {
                *x ^= y;
            }
            p.to_vec()
        };
        let inner = Sha256::digest([pad(0x36), msg].concat());
        let outer: [u8; 32] = Sha256::digest([pad(0x5c), inner.to_vec()].concat()).into();
        assert_eq!(
            key(secret).candidate_seed("tower", VehicleId(7), 2, 9),
            outer
        );
    }

    #[test]
    fn a_blank_secret_is_no_key_and_the_key_is_never_printed() {
        assert!(PlanKey::from_secret(" \n\t").is_none());
        let k = key("s3cret-passphrase");
        let shown = format!("{k:?} {:?}", Some(k));
        assert!(
            !shown.contains("s3cret") && shown.contains("redacted"),
            "{shown}"
        );
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_others_can_read_is_refused_and_an_empty_one_too() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("hp-plan-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("plan.key");
        std::fs::write(&path, "passphrase\n").expect("write");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        let e = PlanKey::load(&path)
            .expect_err("mode 644 refused")
            .to_string();
        assert!(e.contains("mode 644") && e.contains("chmod 600"), "{e}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
        assert_eq!(PlanKey::load(&path).expect("mode 600"), key("passphrase"));
        std::fs::write(&path, "\n").expect("write");
        let e = PlanKey::load(&path).expect_err("empty refused").to_string();
        assert!(e.contains("is empty"), "{e}");
        let e = PlanKey::load(&dir.join("missing"))
            .expect_err("missing")
            .to_string();
        assert!(e.contains("cannot read"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
