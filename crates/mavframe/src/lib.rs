//! MAVLink 2 message signing shared by the hyperpatrol daemon and its simulator.
//!
//! Both sides must agree byte for byte on the key convention, the timestamps and the replay
//! rules, so they live here once (the simulator may depend on this crate; it must not depend
//! on the daemon). The HMAC itself is rust-mavlink 0.21's
//! (`MAVLinkV2MessageRaw::calculate_signature`); what this crate adds on top:
//!
//! * [`SigningKey`]: MAVProxy's `signing setup PASSPHRASE` convention (the key is SHA-256 of
//!   the passphrase's ASCII bytes), read from a file only its owner may read;
//! * [`Signing`]: one link's signing state. rust-mavlink's `SigningData` answers a bare
//!   yes/no and cannot sign a frame of an unknown message id (a router forwards those); this
//!   one says *why* a frame is refused ([`Verdict`]), so unsigned, forged and replayed
//!   frames can be counted apart, and signs any MAVLink 2 frame as bytes.
//!
//! The framing core both framers share (header, length, CRC via the dialect) is [`frame`].
//!
//! Timestamps are 10 µs units since 2015-01-01 00:00:00 UTC, strictly increasing for every
//! frame a [`Signing`] signs. A frame is a replay when its timestamp is not newer than the last
//! one accepted for its (link id, system, component) stream; a stream never seen before is
//! refused when it is more than a minute older than the newest timestamp known (the rule of
//! the MAVLink C library and rust-mavlink).

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use mavlink::{calculate_crc, MAVLinkV2MessageRaw};
use sha2::{Digest, Sha256};

pub mod frame;

use frame::{CHECKSUM_LEN as CHECKSUM, IFLAG_SIGNED, STX_V2, V2_HEADER};

/// Bytes a signature adds to a frame: link id, 6-byte timestamp, 6-byte HMAC.
pub const SIGNATURE_LEN: usize = 13;
/// Unix time of 2015-01-01 00:00:00 UTC, the signing epoch.
pub const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;
/// A new stream may start this far (10 µs units) behind the newest timestamp known: 1 minute.
pub const NEW_STREAM_WINDOW: u64 = 60 * 100_000;

/// The current signing timestamp from the system clock (0 before 2015).
pub fn timestamp_now() -> u64 {
    let us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    let since = us.saturating_sub(u128::from(SIGNING_EPOCH_UNIX_S) * 1_000_000) / 10;
    u64::try_from(since).unwrap_or(u64::MAX)
}

/// Why a key file was refused.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// The file could not be read.
    #[error("cannot read signing key file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Group or others may access the file.
    #[error(
        "signing key file {path} is accessible by group or others (mode {mode:03o}): \
         run `chmod 600 {path}`"
    )]
    Permissions {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// The passphrase does not follow the convention.
    #[error("signing key file {path}: {reason}")]
    Passphrase {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: PassphraseError,
    },
}

/// Why a secret file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SecretFileError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Group or others may access the file.
    #[error("{path} is accessible by group or others (mode {mode:03o}): run `chmod 600 {path}`")]
    Permissions {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
}

/// Reads a file holding a secret (a signing key, a plan key). Refused unless only its owner
/// may access it: a secret any local user can read protects nothing.
pub fn read_secret_file(path: &Path) -> Result<String, SecretFileError> {
    let read_err = |source| SecretFileError::Read {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(read_err)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(SecretFileError::Permissions {
                path: path.to_path_buf(),
                mode,
            });
        }
    }
    #[cfg(not(unix))]
    let _ = meta;
    std::fs::read_to_string(path).map_err(read_err)
}

/// Why a passphrase cannot be used the way MAVProxy's `signing setup PASSPHRASE` uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PassphraseError {
    /// Nothing but whitespace.
    #[error("the passphrase is empty")]
    Empty,
    /// MAVProxy takes one word: a passphrase with spaces would give a different key there.
    #[error("the passphrase contains whitespace (MAVProxy's `signing setup` takes one word)")]
    Whitespace,
    /// MAVProxy hashes the ASCII encoding and refuses anything else.
    #[error("the passphrase is not ASCII (MAVProxy hashes its ASCII bytes)")]
    NotAscii,
}

/// A 32-byte MAVLink 2 signing secret. Never printed.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

impl SigningKey {
    /// A key given as bytes (e.g. SETUP_SIGNING's `secret_key`).
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    /// The key bytes.
    pub fn bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// SHA-256 of the passphrase, as MAVProxy's `signing setup`/`signing key` and pymavlink
    /// scripts derive it. Surrounding whitespace (the file's newline) is not part of it.
    pub fn from_passphrase(text: &str) -> Result<Self, PassphraseError> {
        let p = text.trim();
        if p.is_empty() {
            return Err(PassphraseError::Empty);
        }
        if !p.is_ascii() {
            return Err(PassphraseError::NotAscii);
        }
        if p.chars().any(|c| c.is_ascii_whitespace()) {
            return Err(PassphraseError::Whitespace);
        }
        Ok(Self(Sha256::digest(p.as_bytes()).into()))
    }

    /// Reads a passphrase file. Refused unless only its owner may access it (a shared secret
    /// readable by any local user authenticates nobody).
    pub fn load(path: &Path) -> Result<Self, KeyError> {
        let text = read_secret_file(path).map_err(|e| match e {
            SecretFileError::Read { path, source } => KeyError::Read { path, source },
            SecretFileError::Permissions { path, mode } => KeyError::Permissions { path, mode },
        })?;
        Self::from_passphrase(&text).map_err(|reason| KeyError::Passphrase {
            path: path.to_path_buf(),
            reason,
        })
    }
}

/// What a receiver makes of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Signed with our key, newer than anything seen on its stream.
    Signed,
    /// No signature (MAVLink 1, or MAVLink 2 without the signed flag).
    Unsigned,
    /// A signature that does not verify with our key (or a malformed signed frame).
    BadSignature,
    /// A good signature whose timestamp is not newer than its stream's last one.
    Replay,
}

/// One link's signing state: the key, our link id and timestamp, and the last timestamp
/// accepted per received (link id, system, component) stream.
#[derive(Clone)]
pub struct Signing {
    key: SigningKey,
    link_id: u8,
    timestamp: u64,
    streams: HashMap<(u8, u8, u8), u64>,
}

impl fmt::Debug for Signing {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Signing")
            .field("link_id", &self.link_id)
            .field("timestamp", &self.timestamp)
            .field("streams", &self.streams.len())
            .finish_non_exhaustive()
    }
}

/// Copies a complete frame into rust-mavlink's fixed buffer (`None` if it cannot be one).
fn raw_of(frame: &[u8]) -> Option<MAVLinkV2MessageRaw> {
    let mut buf = [0u8; mavlink::consts::MAX_FRAME_SIZE];
    buf.get_mut(..frame.len())?.copy_from_slice(frame);
    Some(MAVLinkV2MessageRaw::from_bytes_unparsed(buf))
}

impl Signing {
    /// Fresh state: our signatures carry `link_id`; timestamps start from the clock.
    pub fn new(key: SigningKey, link_id: u8) -> Self {
        Self {
            key,
            link_id,
            timestamp: 0,
            streams: HashMap::new(),
        }
    }

    /// Starts our timestamps no lower than `ts` (SETUP_SIGNING's `initial_timestamp`).
    pub fn with_initial_timestamp(mut self, ts: u64) -> Self {
        self.timestamp = self.timestamp.max(ts);
        self
    }

    /// The key in use.
    pub fn key(&self) -> &SigningKey {
        &self.key
    }

    /// Checks one complete received frame against the key and the replay table (updated only
    /// by frames that pass).
    pub fn verify(&mut self, frame: &[u8]) -> Verdict {
        self.verify_at(frame, timestamp_now())
    }

    /// [`verify`](Self::verify) with an explicit current timestamp (for tests).
    pub fn verify_at(&mut self, frame: &[u8], now: u64) -> Verdict {
        if frame.len() < V2_HEADER || frame[0] != STX_V2 || frame[2] & IFLAG_SIGNED == 0 {
            return Verdict::Unsigned;
        }
        let body = V2_HEADER + usize::from(frame[1]);
        if frame.len() != body + CHECKSUM + SIGNATURE_LEN {
            return Verdict::BadSignature;
        }
        let Some(raw) = raw_of(frame) else {
            return Verdict::BadSignature;
        };
        let mut mac = [0u8; 6];
        raw.calculate_signature(&self.key.0, &mut mac);
        if mac != raw.signature_value() {
            return Verdict::BadSignature;
        }
        let ts = raw.signature_timestamp();
        let stream = (raw.signature_link_id(), frame[5], frame[6]);
        let newest = self.timestamp.max(now);
        let fresh = match self.streams.get(&stream) {
            Some(&last) => ts > last,
            None => ts.saturating_add(NEW_STREAM_WINDOW) >= newest,
        };
        if !fresh {
            return Verdict::Replay;
        }
        self.streams.insert(stream, ts);
        self.timestamp = self.timestamp.max(ts);
        Verdict::Signed
    }

    /// The timestamp for the next frame we sign: after every one before, never behind the clock.
    fn next_timestamp(&mut self, now: u64) -> u64 {
        self.timestamp = self.timestamp.saturating_add(1).max(now);
        self.timestamp
    }

    /// Signs a MAVLink 2 frame of any message id: an unsigned one gets the signed flag (its
    /// CRC patched without needing CRC_EXTRA), a signed one (forwarded from elsewhere) its
    /// signature replaced. `None` for MAVLink 1 or a malformed frame.
    pub fn sign(&mut self, frame: &[u8]) -> Option<Vec<u8>> {
        self.sign_at(frame, timestamp_now())
    }

    /// [`sign`](Self::sign) with an explicit current timestamp (for tests).
    pub fn sign_at(&mut self, frame: &[u8], now: u64) -> Option<Vec<u8>> {
        if frame.len() < V2_HEADER + CHECKSUM || frame[0] != STX_V2 {
            return None;
        }
        let body = V2_HEADER + usize::from(frame[1]);
        let signed = frame[2] & IFLAG_SIGNED != 0;
        let want = body + CHECKSUM + if signed { SIGNATURE_LEN } else { 0 };
        if frame.len() != want {
            return None;
        }
        let mut out = Vec::with_capacity(body + CHECKSUM + SIGNATURE_LEN);
        out.extend_from_slice(&frame[..body + CHECKSUM]);
        if !signed {
            out[2] |= IFLAG_SIGNED;
            // CRC-16/MCRF4XX is affine: for equal lengths crc(a ^ b) = crc(a) ^ crc(b) ^
            // crc(0..). The CRC covers bytes 1..body (+ CRC_EXTRA, equal on both sides); only
            // the flags byte changes.
            let n = body - 1;
            let mut delta = vec![0u8; n];
            delta[1] = IFLAG_SIGNED;
            let zeros = vec![0u8; n];
            let old = u16::from_le_bytes([frame[body], frame[body + 1]]);
            let new = old ^ calculate_crc(&delta, 0) ^ calculate_crc(&zeros, 0);
            out[body..body + CHECKSUM].copy_from_slice(&new.to_le_bytes());
        }
        let ts = self.next_timestamp(now);
        out.push(self.link_id);
        out.extend_from_slice(&ts.to_le_bytes()[..6]);
        out.extend_from_slice(&[0u8; 6]);
        let mut raw = raw_of(&out)?;
        let mut mac = [0u8; 6];
        raw.calculate_signature(&self.key.0, &mut mac);
        raw.signature_value_mut().copy_from_slice(&mac);
        let len = out.len();
        out.copy_from_slice(&raw.raw_bytes()[..len]);
        Some(out)
    }
}

#[cfg(test)]
mod tests;
