//! MAVLink framing for the daemon: bytes and datagrams in, frames out (and back).
//!
//! Why our own framer rather than rust-mavlink's `MavlinkReader`: a router must forward frames
//! of message ids it does not know (their CRC cannot be checked without the CRC_EXTRA byte, so
//! the crate drops them), must keep each frame's exact bytes (for the `.tlog` and to forward it
//! unchanged), and must count what it throws away. The CRC, the payload parsers, the encoders
//! and the signature HMAC are still rust-mavlink 0.21's; key files, timestamps and the replay
//! table are the workspace's `mavframe` crate, shared with the simulator.
//!
//! Rules, per candidate frame (STX 0xFE = MAVLink 1, 0xFD = MAVLink 2):
//! * known message id: CRC must match, else the candidate is dropped and scanning resumes at the
//!   next byte (so a marker inside garbage cannot hide a real frame);
//! * unknown message id: accepted raw (`msg: None`) only if the frame is followed by another
//!   marker or ends exactly where the input ends (the end of a datagram or of the bytes read so
//!   far); otherwise it is treated as garbage;
//! * MAVLink 2 incompatibility flags other than "signed" are rejected (as the spec says);
//! * with signing configured, signed frames must verify with the link's key and be newer than
//!   their (link id, system, component) stream's last ([`mavframe::Signing`]); unsigned ones
//!   (and all MAVLink 1) pass only if `allow_unsigned`. Refusals are counted by reason.
//!
//! The candidate's shape (v1/v2 header, length, incompatibility flags, CRC via the dialect) is
//! `mavframe::frame`'s, shared with the simulator; these rules are the daemon's.
//!
//! Everything dropped is counted in [`DecodeCounts`]; nothing here panics on any input.

use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};

use mavframe::frame::{self, Candidate, Crc};
use mavframe::Signing;
pub use mavframe::{SigningKey, Verdict};
use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader, Message};
use thiserror::Error;

/// The dialect the daemon speaks (ardupilotmega includes common).
pub use mavlink::dialects::ardupilotmega as dialect;
/// A parsed MAVLink message of the daemon's dialect.
pub use mavlink::dialects::ardupilotmega::MavMessage;
pub use mavlink::MavlinkVersion;

/// The exact bytes of one MAVLink frame, shared cheaply between link queues and the tlog.
pub type RawFrame = Arc<[u8]>;

/// The longest MAVLink frame: MAVLink 2's 10-byte header and 255 bytes of payload, its
/// checksum, and a 13-byte signature.
pub const MAX_FRAME_LEN: usize = 10 + 255 + 2 + 13;

/// A MAVLink system id (1..=255; 0 means "all systems" as a target).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct SystemId(pub u8);

impl SystemId {
    /// Target value meaning "every system".
    pub const BROADCAST: SystemId = SystemId(0);
}

impl fmt::Display for SystemId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "sys{}", self.0)
    }
}

/// A MAVLink component id within a system (0 means "all components" as a target).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct ComponentId(pub u8);

impl ComponentId {
    /// Target value meaning "every component".
    pub const ALL: ComponentId = ComponentId(0);
    /// MAV_COMP_ID_AUTOPILOT1: where setpoints go.
    pub const AUTOPILOT: ComponentId = ComponentId(1);
    /// MAV_COMP_ID_ONBOARD_COMPUTER: the daemon's own component.
    pub const ONBOARD_COMPUTER: ComponentId = ComponentId(191);
}

impl fmt::Display for ComponentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "comp{}", self.0)
    }
}

/// Sender fields of a frame header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameHeader {
    /// Sending system.
    pub system: SystemId,
    /// Sending component.
    pub component: ComponentId,
    /// Per-sender sequence number (wraps at 255).
    pub sequence: u8,
}

impl From<FrameHeader> for MavHeader {
    fn from(h: FrameHeader) -> Self {
        MavHeader {
            system_id: u32::from(h.system.0),
            component_id: h.component.0,
            sequence: h.sequence,
        }
    }
}

/// Whom a message is addressed to, from its target fields (MAVLink routing rules).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Target {
    /// No target field, or target_system 0: every system.
    Broadcast,
    /// A system (no target_component field, or target_component 0).
    System(SystemId),
    /// One component of one system.
    Component(SystemId, ComponentId),
}

impl Target {
    /// Target of a parsed message, from rust-mavlink's generated target helpers.
    pub fn of(msg: &MavMessage) -> Target {
        match (msg.target_system_id(), msg.target_component_id()) {
            (None | Some(0), _) => Target::Broadcast,
            (Some(s), None | Some(0)) => Target::System(SystemId(s)),
            (Some(s), Some(c)) => Target::Component(SystemId(s), ComponentId(c)),
        }
    }

    /// Target from explicit ids (0 in either place widens it).
    pub fn to(system: SystemId, component: ComponentId) -> Target {
        match (system.0, component.0) {
            (0, _) => Target::Broadcast,
            (_, 0) => Target::System(system),
            _ => Target::Component(system, component),
        }
    }
}

/// One received (or encoded) frame: header, parsed message if known, and its exact bytes.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Sender and sequence number.
    pub header: FrameHeader,
    /// MAVLink 1 or 2 on the wire.
    pub version: MavlinkVersion,
    /// Message id (known or not).
    pub msg_id: u32,
    /// The parsed message; `None` for unknown ids or payloads that failed to parse.
    pub msg: Option<MavMessage>,
    /// The frame exactly as it was on the wire (including any signature).
    pub raw: RawFrame,
    /// Whether the frame carried a MAVLink 2 signature.
    pub signed: bool,
}

impl Frame {
    /// Routing target; unparseable frames are treated as broadcast.
    pub fn target(&self) -> Target {
        self.msg.as_ref().map_or(Target::Broadcast, Target::of)
    }
}

/// What the decoder accepted and threw away since its counts were last taken.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeCounts {
    /// Frames accepted.
    pub frames: u64,
    /// Bytes skipped that belonged to no accepted frame.
    pub garbage_bytes: u64,
    /// Candidates of a known message id whose CRC did not match.
    pub crc_errors: u64,
    /// Candidates rejected otherwise (bad flags, implausible unknown frame, cut datagram).
    pub bad_frames: u64,
    /// Frames of unknown message id, accepted raw.
    pub unknown_ids: u64,
    /// Frames with a good CRC whose payload failed to parse (kept raw).
    pub undecodable: u64,
    /// Frames dropped by signature checking (the sum of the next three).
    pub signature_rejects: u64,
    /// Of which unsigned (or MAVLink 1) on a link that requires signatures.
    pub unsigned: u64,
    /// Of which signed with another key, or malformed signatures.
    pub bad_signatures: u64,
    /// Of which replays: timestamps not newer than their stream's last.
    pub replays: u64,
}

impl DecodeCounts {
    /// Candidates that were not MAVLink (CRC, header or parse problems).
    pub fn parse_errors(&self) -> u64 {
        self.crc_errors + self.bad_frames + self.undecodable
    }

    /// Adds another set of counts into this one.
    pub fn add(&mut self, o: &DecodeCounts) {
        self.frames += o.frames;
        self.garbage_bytes += o.garbage_bytes;
        self.crc_errors += o.crc_errors;
        self.bad_frames += o.bad_frames;
        self.unknown_ids += o.unknown_ids;
        self.undecodable += o.undecodable;
        self.signature_rejects += o.signature_rejects;
        self.unsigned += o.unsigned;
        self.bad_signatures += o.bad_signatures;
        self.replays += o.replays;
    }

    fn refused(&mut self, why: Verdict) {
        self.signature_rejects += 1;
        match why {
            Verdict::Unsigned => self.unsigned += 1,
            Verdict::BadSignature => self.bad_signatures += 1,
            Verdict::Replay => self.replays += 1,
            Verdict::Signed => {}
        }
    }
}

/// Errors of the encoding helpers.
#[derive(Debug, Error)]
pub enum MavioError {
    /// MAVLink 1 carries 8-bit message ids only.
    #[error("message id {0} cannot be sent as MAVLink 1")]
    V2Only(u32),
}

/// Per-link MAVLink 2 signing settings (the secret key is never printed).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SigningSpec {
    /// The 32-byte shared secret.
    pub key: SigningKey,
    /// The link id written into our signatures.
    pub link_id: u8,
    /// Sign every MAVLink 2 frame sent on the link (forwarded signed frames are re-signed).
    pub sign_outgoing: bool,
    /// Accept unsigned frames (and all MAVLink 1) on receive. Badly signed and replayed
    /// frames are refused regardless.
    pub allow_unsigned: bool,
}

/// Live signing state of one link (timestamps and replay protection), from a [`SigningSpec`].
/// Shared by the sessions of a link (the clients of one `tcpin`), hence the lock.
pub struct Signer {
    state: Mutex<Signing>,
    sign_outgoing: bool,
    allow_unsigned: bool,
}

impl fmt::Debug for Signer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Signer")
            .field("sign_outgoing", &self.sign_outgoing)
            .field("allow_unsigned", &self.allow_unsigned)
            .finish_non_exhaustive()
    }
}

impl Signer {
    /// Fresh signing state for a link.
    pub fn new(spec: &SigningSpec) -> Self {
        Self {
            state: Mutex::new(Signing::new(spec.key.clone(), spec.link_id)),
            sign_outgoing: spec.sign_outgoing,
            allow_unsigned: spec.allow_unsigned,
        }
    }

    fn state(&self) -> MutexGuard<'_, Signing> {
        // The state is a key, a counter and a table; a panic elsewhere leaves it usable.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Whether outgoing frames are to be signed.
    pub fn signs_outgoing(&self) -> bool {
        self.sign_outgoing
    }

    /// Receive-side check of one complete frame: `Ok` to accept it, else why it is refused.
    pub fn check(&self, frame: &[u8]) -> Result<(), Verdict> {
        match self.state().verify(frame) {
            Verdict::Signed => Ok(()),
            Verdict::Unsigned if self.allow_unsigned => Ok(()),
            v => Err(v),
        }
    }

    /// Signs a MAVLink 2 frame of any message id (an already signed one, e.g. forwarded from
    /// a vehicle, gets this link's signature instead). `None` for MAVLink 1 or a malformed
    /// frame; such frames are sent as they are.
    pub fn sign(&self, raw: &[u8]) -> Option<RawFrame> {
        self.state().sign(raw).map(Arc::from)
    }
}

/// Encodes a message as an unsigned MAVLink 2 frame.
pub fn encode_v2(header: FrameHeader, msg: &MavMessage) -> RawFrame {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(header.into(), msg);
    Arc::from(raw.raw_bytes())
}

/// Encodes a message as a MAVLink 1 frame (for tests and old peers; the daemon sends v2).
pub fn encode_v1(header: FrameHeader, msg: &MavMessage) -> Result<RawFrame, MavioError> {
    let id = msg.message_id();
    if id > 255 {
        return Err(MavioError::V2Only(id));
    }
    let mut raw = MAVLinkV1MessageRaw::new();
    raw.serialize_message(header.into(), msg);
    Ok(Arc::from(raw.raw_bytes()))
}

/// Whether the dialect defines `msg_id` (its CRC can be checked).
pub fn is_known(msg_id: u32) -> bool {
    frame::is_known::<MavMessage>(msg_id)
}

/// Incremental, sans-IO decoder of MAVLink frames; one per byte stream or datagram socket.
#[derive(Debug, Default)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    /// Bytes of `buf` before this offset are consumed (compacted on the next `push`).
    start: usize,
    signer: Option<Arc<Signer>>,
    counts: DecodeCounts,
}

impl FrameDecoder {
    /// Decoder without signature checking.
    pub fn new() -> Self {
        Self::default()
    }

    /// Decoder that checks signatures with the given link signing state (if any).
    pub fn with_signer(signer: Option<Arc<Signer>>) -> Self {
        Self {
            signer,
            ..Self::default()
        }
    }

    /// Appends bytes read from a stream (TCP, serial, a file).
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 {
            // Usually only a partial frame is left: this moves a few bytes at most.
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Next complete frame from the pushed stream bytes; `None` when more bytes are needed.
    /// A partial frame at the end stays buffered for the next `push`.
    pub fn next_frame(&mut self) -> Option<Frame> {
        let rest = &self.buf[self.start..];
        let (used, frame) = scan(&mut self.counts, self.signer.as_deref(), rest, false);
        self.start += used;
        if self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        }
        frame
    }

    /// Decodes one datagram on its own (frames never span datagrams); appends to `out`.
    pub fn decode_datagram(&mut self, datagram: &[u8], out: &mut Vec<Frame>) {
        let mut rest = datagram;
        loop {
            let (used, frame) = scan(&mut self.counts, self.signer.as_deref(), rest, true);
            rest = &rest[used..];
            match frame {
                Some(f) => out.push(f),
                None => break,
            }
        }
    }

    /// Stream end: whatever is buffered is garbage. Also used on reconnect.
    pub fn reset(&mut self) {
        self.counts.garbage_bytes += self.buffered() as u64;
        self.buf.clear();
        self.start = 0;
    }

    /// Bytes waiting for the rest of a frame.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Counts since the last [`take_counts`](Self::take_counts).
    pub fn counts(&self) -> DecodeCounts {
        self.counts
    }

    /// Returns the counts and zeroes them (for adding into shared link statistics).
    pub fn take_counts(&mut self) -> DecodeCounts {
        std::mem::take(&mut self.counts)
    }
}

/// Scans `b` for the next frame. Returns how many leading bytes are consumed and the frame.
/// With `final_input` (a datagram), nothing is left waiting: `(b.len(), None)` at the end.
/// The shape and CRC of a candidate are `mavframe::frame`'s; the policy (unknown ids kept
/// raw when plausibly framed, signatures, counts) is the daemon's.
fn scan(
    counts: &mut DecodeCounts,
    signer: Option<&Signer>,
    b: &[u8],
    final_input: bool,
) -> (usize, Option<Frame>) {
    let mut pos = 0;
    loop {
        let Some(off) = frame::find_marker(&b[pos..]) else {
            counts.garbage_bytes += (b.len() - pos) as u64;
            return (b.len(), None);
        };
        counts.garbage_bytes += off as u64;
        pos += off;
        let c = &b[pos..];
        // Every rejected candidate resumes at the next byte, so a marker inside garbage
        // cannot hide a real frame.
        let mut skip = |counter: &mut u64| {
            *counter += 1;
            counts.garbage_bytes += 1;
            pos += 1;
        };
        let h = match frame::candidate(c) {
            // Cut or fake candidate in a datagram.
            Candidate::Incomplete if final_input => {
                skip(&mut counts.bad_frames);
                continue;
            }
            Candidate::Incomplete => return (pos, None),
            Candidate::BadFlags => {
                skip(&mut counts.bad_frames);
                continue;
            }
            Candidate::Complete(h) => h,
        };
        let len = h.len();
        let crc = h.crc::<MavMessage>(c);
        match crc {
            Crc::Good => {}
            Crc::Bad => {
                skip(&mut counts.crc_errors);
                continue;
            }
            Crc::UnknownId => {
                let ends_input = c.len() == len;
                let marker_next = c
                    .get(len)
                    .is_some_and(|&x| x == frame::STX_V1 || x == frame::STX_V2);
                if !(ends_input || marker_next) {
                    skip(&mut counts.bad_frames);
                    continue;
                }
            }
        }
        let raw = h.bytes(c);
        if let Some(s) = signer {
            if let Err(why) = s.check(raw) {
                counts.refused(why);
                pos += len;
                continue;
            }
        }
        let msg = if crc == Crc::Good {
            let msg = h.parse::<MavMessage>(c);
            counts.undecodable += u64::from(msg.is_none());
            msg
        } else {
            counts.unknown_ids += 1;
            None
        };
        counts.frames += 1;
        let frame = Frame {
            header: FrameHeader {
                system: SystemId(h.system),
                component: ComponentId(h.component),
                sequence: h.sequence,
            },
            version: h.version,
            msg_id: h.msg_id,
            msg,
            raw: Arc::from(raw),
            signed: h.signed,
        };
        return (pos + len, Some(frame));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dialect::{
        MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, PARAM_REQUEST_READ_DATA,
    };
    use mavframe::frame::STX_V2;
    use mavframe::SIGNATURE_LEN;
    use mavlink::calculate_crc;

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 4,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn hdr(s: u8, c: u8, q: u8) -> FrameHeader {
        FrameHeader {
            system: SystemId(s),
            component: ComponentId(c),
            sequence: q,
        }
    }

    /// A v2 frame of an id no dialect defines (CRC computed with an arbitrary extra byte).
    fn unknown_v2(payload: &[u8]) -> Vec<u8> {
        let mut f = vec![
            STX_V2,
            payload.len() as u8,
            0,
            0,
            7,
            42,
            1,
            0x10,
            0x27,
            0x0F,
        ];
        assert!(!is_known(0x0F2710));
        f.extend_from_slice(payload);
        let crc = calculate_crc(&f[1..], 99);
        f.extend_from_slice(&crc.to_le_bytes());
        f
    }

    #[test]
    fn v1_and_v2_round_trip() {
        let mut d = FrameDecoder::new();
        let a = encode_v2(hdr(1, 1, 5), &hb());
        let b = encode_v1(hdr(2, 1, 6), &hb()).expect("heartbeat fits v1");
        d.push(&a);
        d.push(&b);
        let fa = d.next_frame().expect("v2 frame");
        let fb = d.next_frame().expect("v1 frame");
        assert!(d.next_frame().is_none());
        assert_eq!(fa.version, MavlinkVersion::V2);
        assert_eq!(fb.version, MavlinkVersion::V1);
        assert_eq!(fa.header, hdr(1, 1, 5));
        assert_eq!(fb.header.system, SystemId(2));
        assert_eq!(&fa.raw[..], &a[..]);
        assert_eq!(&fb.raw[..], &b[..]);
        assert!(matches!(fa.msg, Some(MavMessage::HEARTBEAT(ref h)) if h.custom_mode == 4));
        assert_eq!(d.counts().frames, 2);
        assert_eq!(d.counts().garbage_bytes, 0);
    }

    #[test]
    fn split_stream_waits_for_rest() {
        let mut d = FrameDecoder::new();
        let a = encode_v2(hdr(1, 1, 0), &hb());
        d.push(&a[..7]);
        assert!(d.next_frame().is_none());
        assert_eq!(d.buffered(), 7);
        d.push(&a[7..]);
        assert!(d.next_frame().is_some());
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn bad_crc_dropped_and_resynced() {
        let mut d = FrameDecoder::new();
        let good = encode_v2(hdr(1, 1, 0), &hb());
        let mut bad = good.to_vec();
        let last = bad.len() - 1;
        bad[last] ^= 0xFF;
        let mut bytes = vec![0x00, 0xFD, 0x33];
        bytes.extend_from_slice(&bad);
        bytes.extend_from_slice(&good);
        d.push(&bytes);
        let f = d.next_frame().expect("good frame after the bad one");
        assert_eq!(&f.raw[..], &good[..]);
        assert!(d.next_frame().is_none());
        let c = d.counts();
        assert_eq!(c.frames, 1);
        assert!(c.crc_errors >= 1);
        assert!(c.garbage_bytes >= bad.len() as u64);
    }

    #[test]
    fn unknown_id_kept_raw_when_framed() {
        let u = unknown_v2(&[1, 2, 3, 4]);
        let good = encode_v2(hdr(1, 1, 0), &hb());
        let mut d = FrameDecoder::new();
        let mut out = Vec::new();
        let mut dgram = u.clone();
        dgram.extend_from_slice(&good);
        d.decode_datagram(&dgram, &mut out);
        assert_eq!(out.len(), 2);
        assert!(out[0].msg.is_none());
        assert_eq!(out[0].msg_id, 0x0F2710);
        assert_eq!(&out[0].raw[..], &u[..]);
        assert_eq!(out[0].target(), Target::Broadcast);
        assert_eq!(d.counts().unknown_ids, 1);
        // Followed by garbage instead of a marker: not a plausible frame.
        let mut junk = u.clone();
        junk.extend_from_slice(&[0x11, 0x22]);
        out.clear();
        d.decode_datagram(&junk, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn random_bytes_never_panic_and_frames_survive() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let good = encode_v2(hdr(3, 1, 9), &hb());
        let mut d = FrameDecoder::new();
        let mut got = 0;
        let mut count = |d: &mut FrameDecoder| {
            while let Some(f) = d.next_frame() {
                if f.raw[..] == good[..] {
                    got += 1;
                }
            }
        };
        for _ in 0..200 {
            let n = rng.gen_range(0..600);
            let junk: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
            d.push(&junk);
            count(&mut d);
            d.push(&good);
            d.push(&good);
            count(&mut d);
        }
        // Zeros hold no marker: they complete any pending candidate.
        d.push(&[0u8; 600]);
        count(&mut d);
        // A fake candidate may swallow a frame now and then; nearly all must survive.
        assert!(got >= 380, "got {got}");
        assert!(d.counts().garbage_bytes > 10_000);
    }

    #[test]
    fn targets_from_fields() {
        let m = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 3,
            target_component: 1,
            param_id: "SPEED".into(),
        });
        assert_eq!(
            Target::of(&m),
            Target::Component(SystemId(3), ComponentId(1))
        );
        assert_eq!(Target::of(&hb()), Target::Broadcast);
        assert_eq!(
            Target::to(SystemId(4), ComponentId::ALL),
            Target::System(SystemId(4))
        );
    }

    #[test]
    fn signing_round_trip_and_rejects() {
        let spec = SigningSpec {
            key: SigningKey::from_bytes([7u8; 32]),
            link_id: 1,
            sign_outgoing: true,
            allow_unsigned: false,
        };
        let tx = Signer::new(&spec);
        let rx = Arc::new(Signer::new(&spec));
        let plain = encode_v2(hdr(1, 191, 0), &hb());
        let signed = tx.sign(&plain).expect("v2 frame signs");
        assert_eq!(signed.len(), plain.len() + SIGNATURE_LEN);
        let mut d = FrameDecoder::with_signer(Some(rx));
        d.push(&plain);
        d.push(&signed);
        let f = d.next_frame().expect("signed frame accepted");
        assert!(f.signed);
        assert!(matches!(f.msg, Some(MavMessage::HEARTBEAT(_))));
        assert_eq!((d.counts().signature_rejects, d.counts().unsigned), (1, 1));
        // The same bytes again: a replay.
        d.push(&signed);
        assert!(d.next_frame().is_none());
        assert_eq!(d.counts().replays, 1);
        // A forwarded signed frame is re-signed: a new timestamp, accepted again.
        let again = tx.sign(&signed).expect("re-signs");
        assert_eq!(again.len(), signed.len());
        d.push(&again);
        assert!(d.next_frame().is_some());
        // Wrong key: rejected.
        let other = Signer::new(&SigningSpec {
            key: SigningKey::from_bytes([8u8; 32]),
            ..spec.clone()
        });
        let forged = other.sign(&plain).expect("signs");
        d.push(&forged);
        assert!(d.next_frame().is_none());
        let c = d.counts();
        assert_eq!((c.signature_rejects, c.bad_signatures), (3, 1));
        // Unknown ids can be signed too (CRC patched without CRC_EXTRA).
        let u = unknown_v2(&[5, 6]);
        let us = tx.sign(&u).expect("signs unknown id");
        let mut out = Vec::new();
        d.decode_datagram(&us, &mut out);
        assert_eq!(out.len(), 1);
        assert!(out[0].signed);
        assert!(format!("{spec:?}").contains("redacted"));
        assert!(!format!("{spec:?}").contains("7, 7"));
    }

    #[test]
    fn allow_unsigned_still_refuses_forgeries() {
        let spec = SigningSpec {
            key: SigningKey::from_bytes([7u8; 32]),
            link_id: 0,
            sign_outgoing: true,
            allow_unsigned: true,
        };
        let mut d = FrameDecoder::with_signer(Some(Arc::new(Signer::new(&spec))));
        let plain = encode_v2(hdr(1, 1, 0), &hb());
        let v1 = encode_v1(hdr(1, 1, 1), &hb()).expect("fits v1");
        let forged = Signer::new(&SigningSpec {
            key: SigningKey::from_bytes([9u8; 32]),
            ..spec.clone()
        })
        .sign(&plain)
        .expect("signs");
        d.push(&plain);
        d.push(&v1);
        d.push(&forged);
        assert!(d.next_frame().is_some());
        assert!(d.next_frame().is_some());
        assert!(d.next_frame().is_none());
        assert_eq!(d.counts().bad_signatures, 1);
    }

    #[test]
    fn v1_refuses_v2_only_ids() {
        let m = MavMessage::default_message_from_id(300).expect("PROTOCOL_VERSION");
        assert!(matches!(
            encode_v1(hdr(1, 1, 0), &m),
            Err(MavioError::V2Only(300))
        ));
    }
}
