//! MAVLink framing between raw bytes and messages, with per-link counters.
//!
//! The simulator faces clients it does not control (pymavlink scripts, MAVSDK, the daemon,
//! and the tests' garbage generators), so nothing that arrives on a link may be fatal:
//! - [`Decoder`] turns an arbitrary byte stream (TCP, pty) or a datagram into frames. It accepts
//!   MAVLink 1 and 2 (pymavlink speaks v1 until it hears v2), checks the CRC with the dialect's
//!   CRC_EXTRA and parses with rust-mavlink's generated parsers. Bad CRCs, unknown message ids,
//!   unsupported flags and bytes between frames are dropped and counted; after garbage the
//!   decoder resynchronises on the next frame marker, retrying from the byte after a rejected
//!   marker so a real frame hidden just behind a false one is not lost.
//! - [`Encoder`] writes MAVLink 2 frames with a header (sysid, compid) and a sequence number kept
//!   per sending system, per link (what a receiver uses to count loss).
//!
//! - [`SimSigning`] is MAVLink 2 signing as ArduPilot does it: one key for every link (from
//!   `--signing-key` or installed at run time by SETUP_SIGNING), everything sent is signed, and
//!   while a key is set only frames signed with it (and newer than their stream's last) are
//!   accepted, except RADIO_STATUS and RADIO, which ArduPilot's `accept_unsigned_callback`
//!   lets through for radios that cannot sign. (ArduPilot also trusts its USB port, channel 0,
//!   unsigned; the simulator has no such port.) Key files, timestamps and the replay table
//!   are the workspace's `mavframe` crate, shared with the daemon.
//!
//! The framing is our own rather than mavlink-core's reader because the reader skips invalid
//! candidates silently and we must count them. Its core (header, length, flags, CRC via the
//! dialect) is the workspace's `mavframe::frame`, shared with the daemon; this file keeps the
//! simulator's policy: unknown message ids are refused like bad CRCs (ArduPilot and PX4 cannot
//! check them either), and signing is ArduPilot's.

use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use mavframe::{frame, Signing};
pub use mavframe::{SigningKey, Verdict};

use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion};

pub use mavlink::dialects::ardupilotmega::MavMessage;

/// The largest frame (v2, 255-byte payload, signed).
pub use mavframe::frame::MAX_FRAME_LEN;

/// Traffic counters of one link. Atomic so that the control port and tests can read them while
/// the link task updates them (relaxed ordering: they are statistics, not synchronisation).
#[derive(Debug, Default)]
pub struct LinkCounters {
    rx_frames: AtomicU64,
    rx_bytes: AtomicU64,
    tx_frames: AtomicU64,
    tx_bytes: AtomicU64,
    parse_errors: AtomicU64,
    garbage_bytes: AtomicU64,
    dropped: AtomicU64,
    signature_rejects: AtomicU64,
}

/// A copy of a link's counters at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CounterSnapshot {
    /// Frames received that parsed as a message of the dialect.
    pub rx_frames: u64,
    /// Raw bytes received (good or bad).
    pub rx_bytes: u64,
    /// Frames handed to the transport.
    pub tx_frames: u64,
    /// Bytes handed to the transport.
    pub tx_bytes: u64,
    /// Frame candidates rejected: bad CRC, unknown message id, bad flags, bad payload.
    pub parse_errors: u64,
    /// Bytes skipped while looking for a frame (garbage, rejected candidates, partial datagrams).
    pub garbage_bytes: u64,
    /// Well-formed frames not delivered: fault injection (loss, cut), full queues, dead peers.
    pub dropped: u64,
    /// Well-formed frames refused by signing (unsigned, wrong key, replayed).
    pub signature_rejects: u64,
}

impl LinkCounters {
    pub fn snapshot(&self) -> CounterSnapshot {
        CounterSnapshot {
            rx_frames: self.rx_frames.load(Ordering::Relaxed),
            rx_bytes: self.rx_bytes.load(Ordering::Relaxed),
            tx_frames: self.tx_frames.load(Ordering::Relaxed),
            tx_bytes: self.tx_bytes.load(Ordering::Relaxed),
            parse_errors: self.parse_errors.load(Ordering::Relaxed),
            garbage_bytes: self.garbage_bytes.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            signature_rejects: self.signature_rejects.load(Ordering::Relaxed),
        }
    }

    pub fn add_rx_bytes(&self, n: usize) {
        self.rx_bytes.fetch_add(n as u64, Ordering::Relaxed);
    }

    pub fn add_tx(&self, frames: usize, bytes: usize) {
        self.tx_frames.fetch_add(frames as u64, Ordering::Relaxed);
        self.tx_bytes.fetch_add(bytes as u64, Ordering::Relaxed);
    }

    pub fn add_dropped(&self, n: usize) {
        self.dropped.fetch_add(n as u64, Ordering::Relaxed);
    }

    fn add_rx_frame(&self) {
        self.rx_frames.fetch_add(1, Ordering::Relaxed);
    }

    fn add_signature_reject(&self) {
        self.signature_rejects.fetch_add(1, Ordering::Relaxed);
    }

    fn add_parse_error(&self) {
        self.parse_errors.fetch_add(1, Ordering::Relaxed);
    }

    fn add_garbage(&self, n: usize) {
        if n > 0 {
            self.garbage_bytes.fetch_add(n as u64, Ordering::Relaxed);
        }
    }
}

impl fmt::Display for CounterSnapshot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "rx_frames={} rx_bytes={} tx_frames={} tx_bytes={} parse_errors={} garbage_bytes={} dropped={} signature_rejects={}",
            self.rx_frames,
            self.rx_bytes,
            self.tx_frames,
            self.tx_bytes,
            self.parse_errors,
            self.garbage_bytes,
            self.dropped,
            self.signature_rejects
        )
    }
}

/// One received message with the header it came with.
#[derive(Debug, Clone)]
pub struct Frame {
    pub header: MavHeader,
    pub version: MavlinkVersion,
    pub msg: MavMessage,
}

/// Incremental MAVLink 1/2 decoder for one byte stream (or one datagram at a time).
#[derive(Debug, Default)]
pub struct Decoder {
    buf: Vec<u8>,
    start: usize,
}

impl Decoder {
    pub fn new() -> Decoder {
        Decoder {
            buf: Vec::with_capacity(4096),
            start: 0,
        }
    }

    /// Append received bytes (counted as received).
    pub fn push(&mut self, bytes: &[u8], counters: &LinkCounters) {
        counters.add_rx_bytes(bytes.len());
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        } else if self.start > 4096 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes held while waiting for the rest of a frame.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Forget an incomplete frame at the end of a datagram: datagrams carry whole frames, so
    /// whatever is left over is garbage.
    pub fn discard_partial(&mut self, counters: &LinkCounters) {
        counters.add_garbage(self.pending());
        self.buf.clear();
        self.start = 0;
    }

    /// The next valid message, or `None` when more bytes are needed.
    pub fn next_frame(&mut self, counters: &LinkCounters) -> Option<Frame> {
        self.next_frame_signed(counters, None)
    }

    /// [`next_frame`](Self::next_frame), refusing frames `signing` does not accept.
    pub fn next_frame_signed(
        &mut self,
        counters: &LinkCounters,
        signing: Option<&SimSigning>,
    ) -> Option<Frame> {
        self.scan(counters, signing, false)
    }

    /// [`next_frame_signed`](Self::next_frame_signed) for a decoder fed one whole datagram at
    /// a time: a candidate the datagram's end cuts is rejected like a bad one (its marker
    /// skipped), so a frame behind a false marker in the same datagram is still found, as the
    /// daemon's framer does. Nothing is left pending.
    pub fn next_datagram_frame(
        &mut self,
        counters: &LinkCounters,
        signing: Option<&SimSigning>,
    ) -> Option<Frame> {
        self.scan(counters, signing, true)
    }

    fn scan(
        &mut self,
        counters: &LinkCounters,
        signing: Option<&SimSigning>,
        datagram: bool,
    ) -> Option<Frame> {
        loop {
            let avail = &self.buf[self.start..];
            let Some(offset) = frame::find_marker(avail) else {
                counters.add_garbage(avail.len());
                self.buf.clear();
                self.start = 0;
                return None;
            };
            counters.add_garbage(offset);
            self.start += offset;
            match self.try_frame_at_start(signing) {
                Candidate::Incomplete if !datagram => return None,
                Candidate::Refused(len) => {
                    counters.add_signature_reject();
                    self.start += len;
                }
                Candidate::Reject | Candidate::Incomplete => {
                    counters.add_parse_error();
                    counters.add_garbage(1);
                    self.start += 1;
                }
                Candidate::Unparsable(len) => {
                    counters.add_parse_error();
                    counters.add_garbage(len);
                    self.start += len;
                }
                Candidate::Good(len, frame) => {
                    counters.add_rx_frame();
                    self.start += len;
                    return Some(*frame);
                }
            }
        }
    }

    /// Judges the candidate at `start`. Its shape and CRC are `mavframe::frame`'s (shared
    /// with the daemon); refusing unknown ids and the signing rule are the simulator's.
    fn try_frame_at_start(&self, signing: Option<&SimSigning>) -> Candidate {
        let c = &self.buf[self.start..];
        let h = match frame::candidate(c) {
            frame::Candidate::Incomplete => return Candidate::Incomplete,
            frame::Candidate::BadFlags => return Candidate::Reject,
            frame::Candidate::Complete(h) => h,
        };
        // An unknown id's CRC cannot be checked: as untrustworthy as a bad one.
        if h.crc::<MavMessage>(c) != frame::Crc::Good {
            return Candidate::Reject;
        }
        let frame_len = h.len();
        if let Some(sg) = signing {
            if !sg.accepts(h.bytes(c), h.msg_id) {
                return Candidate::Refused(frame_len);
            }
        }
        match h.parse::<MavMessage>(c) {
            Some(msg) => Candidate::Good(
                frame_len,
                Box::new(Frame {
                    header: MavHeader {
                        system_id: u32::from(h.system),
                        component_id: h.component,
                        sequence: h.sequence,
                    },
                    version: h.version,
                    msg,
                }),
            ),
            None => Candidate::Unparsable(frame_len),
        }
    }
}

enum Candidate {
    /// Not enough bytes yet to judge.
    Incomplete,
    /// Not a frame: skip the marker byte only.
    Reject,
    /// A CRC-valid frame whose payload the dialect cannot parse: skip it whole.
    Unparsable(usize),
    /// A CRC-valid frame that signing refuses: skip it whole.
    Refused(usize),
    Good(usize, Box<Frame>),
}

/// MAVLink 2 encoder for one link: sequence numbers per sending system id, signed while
/// its [`SimSigning`] has a key.
#[derive(Debug, Clone)]
pub struct Encoder {
    seq: [u8; 256],
    signing: Option<Arc<SimSigning>>,
}

impl Default for Encoder {
    fn default() -> Self {
        Encoder {
            seq: [0; 256],
            signing: None,
        }
    }
}

impl Encoder {
    pub fn new() -> Encoder {
        Encoder::default()
    }

    /// An encoder that signs while `signing` has a key.
    pub fn with_signing(signing: Arc<SimSigning>) -> Encoder {
        Encoder {
            signing: Some(signing),
            ..Encoder::default()
        }
    }

    /// Append one v2 frame for `msg` sent by (sysid, compid); returns its length.
    pub fn encode(&mut self, sysid: u8, compid: u8, msg: &MavMessage, out: &mut Vec<u8>) -> usize {
        let seq = &mut self.seq[usize::from(sysid)];
        let header = MavHeader {
            system_id: u32::from(sysid),
            component_id: compid,
            sequence: *seq,
        };
        *seq = seq.wrapping_add(1);
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        let bytes = raw.raw_bytes();
        if let Some(signed) = self.signing.as_ref().and_then(|s| s.sign(bytes)) {
            out.extend_from_slice(&signed);
            return signed.len();
        }
        out.extend_from_slice(bytes);
        bytes.len()
    }
}

/// RADIO_STATUS and RADIO: what ArduPilot accepts unsigned while signing is on.
pub const ACCEPT_UNSIGNED: [u32; 2] = [109, 166];

/// The simulator's signing key and state, shared by all its links (see the module doc).
#[derive(Default)]
pub struct SimSigning {
    /// Whether a key is set (read on every frame without taking the lock).
    on: AtomicBool,
    state: Mutex<Option<Signing>>,
}

impl fmt::Debug for SimSigning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SimSigning")
            .field("on", &self.is_on())
            .finish_non_exhaustive()
    }
}

/// Two handles are equal when they are the same store (links share one).
impl PartialEq for SimSigning {
    fn eq(&self, other: &Self) -> bool {
        std::ptr::eq(self, other)
    }
}

impl SimSigning {
    /// A store with this key (or none: unsigned until SETUP_SIGNING installs one).
    pub fn new(key: Option<SigningKey>) -> SimSigning {
        let s = SimSigning::default();
        if let Some(k) = key {
            s.install(Some(Signing::new(k, 0)));
        }
        s
    }

    fn state(&self) -> MutexGuard<'_, Option<Signing>> {
        // A key, a counter and a table: usable whatever a panicking holder left.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn install(&self, signing: Option<Signing>) {
        let mut st = self.state();
        self.on.store(signing.is_some(), Ordering::Relaxed);
        *st = signing;
    }

    /// Whether a key is set.
    pub fn is_on(&self) -> bool {
        self.on.load(Ordering::Relaxed)
    }

    /// SETUP_SIGNING, as ArduPilot's `handle_setup_signing`: the key and initial timestamp
    /// take effect on every link at once; an all-zero key with timestamp 0 turns signing off.
    pub fn setup(&self, secret_key: [u8; 32], initial_timestamp: u64) {
        if initial_timestamp == 0 && secret_key == [0u8; 32] {
            self.install(None);
        } else {
            let key = SigningKey::from_bytes(secret_key);
            self.install(Some(
                Signing::new(key, 0).with_initial_timestamp(initial_timestamp),
            ));
        }
    }

    /// Receive check of one complete, CRC-valid frame of message id `msgid`.
    pub fn accepts(&self, frame: &[u8], msgid: u32) -> bool {
        if !self.is_on() {
            return true;
        }
        let verdict = match self.state().as_mut() {
            Some(s) => s.verify(frame),
            None => return true,
        };
        verdict == Verdict::Signed || ACCEPT_UNSIGNED.contains(&msgid)
    }

    /// Signs a frame while a key is set (`None`: send it as it is).
    pub fn sign(&self, frame: &[u8]) -> Option<Vec<u8>> {
        if !self.is_on() {
            return None;
        }
        self.state().as_mut()?.sign(frame)
    }
}

/// Encode `msg` as a MAVLink 1 frame (for tests that imitate pymavlink before it switches to v2).
pub fn encode_v1(header: MavHeader, msg: &MavMessage, out: &mut Vec<u8>) -> usize {
    let mut raw = mavlink::MAVLinkV1MessageRaw::new();
    raw.serialize_message(header, msg);
    let bytes = raw.raw_bytes();
    out.extend_from_slice(bytes);
    bytes.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavframe::frame::IFLAG_SIGNED;
    use mavlink::calculate_crc;
    use mavlink::dialects::ardupilotmega::{
        MavAutopilot, MavModeFlag, MavState, MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA,
    };
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn heartbeat(custom_mode: u32) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn decode_all(dec: &mut Decoder, c: &LinkCounters) -> Vec<Frame> {
        std::iter::from_fn(|| dec.next_frame(c)).collect()
    }

    #[test]
    fn v2_roundtrip_with_sequence_per_system() {
        let mut enc = Encoder::new();
        let mut bytes = Vec::new();
        for i in 0..3 {
            enc.encode(1, 1, &heartbeat(i), &mut bytes);
        }
        enc.encode(2, 1, &heartbeat(9), &mut bytes);
        let c = LinkCounters::default();
        let mut dec = Decoder::new();
        dec.push(&bytes, &c);
        let frames = decode_all(&mut dec, &c);
        assert_eq!(frames.len(), 4);
        let seqs: Vec<(u32, u8)> = frames
            .iter()
            .map(|f| (f.header.system_id, f.header.sequence))
            .collect();
        assert_eq!(seqs, vec![(1, 0), (1, 1), (1, 2), (2, 0)]);
        assert!(frames.iter().all(|f| f.version == MavlinkVersion::V2));
        assert!(matches!(frames[2].msg, MavMessage::HEARTBEAT(ref h) if h.custom_mode == 2));
        let s = c.snapshot();
        assert_eq!((s.rx_frames, s.parse_errors, s.garbage_bytes), (4, 0, 0));
    }

    #[test]
    fn v1_frames_decode() {
        let mut bytes = Vec::new();
        let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            command: mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            ..Default::default()
        });
        let header = MavHeader {
            system_id: 255,
            component_id: 0,
            sequence: 7,
        };
        encode_v1(header, &msg, &mut bytes);
        let c = LinkCounters::default();
        let mut dec = Decoder::new();
        dec.push(&bytes, &c);
        let f = dec.next_frame(&c).expect("a v1 frame");
        assert_eq!(f.version, MavlinkVersion::V1);
        assert_eq!(f.header, header);
        assert!(matches!(f.msg, MavMessage::COMMAND_LONG(ref d) if d.param1 == 1.0));
    }

    #[test]
    fn command_ack_targets_travel_in_v2_and_are_absent_in_v1() {
        use mavlink::dialects::ardupilotmega::{MavCmd, MavResult, COMMAND_ACK_DATA};
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: MavResult::MAV_RESULT_ACCEPTED,
            target_system: 245,
            target_component: 190,
            ..Default::default()
        });
        let mut bytes = Vec::new();
        Encoder::new().encode(1, 1, &ack, &mut bytes);
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        encode_v1(header, &ack, &mut bytes);
        let c = LinkCounters::default();
        let mut dec = Decoder::new();
        dec.push(&bytes, &c);
        let frames = decode_all(&mut dec, &c);
        let targets: Vec<(MavlinkVersion, u8, u8)> = frames
            .iter()
            .filter_map(|f| match &f.msg {
                MavMessage::COMMAND_ACK(a) => {
                    Some((f.version, a.target_system, a.target_component))
                }
                _ => None,
            })
            .collect();
        // MAVLink 1 has no extension fields: the receiver reads them as 0.
        assert_eq!(
            targets,
            vec![(MavlinkVersion::V2, 245, 190), (MavlinkVersion::V1, 0, 0)]
        );
    }

    #[test]
    fn byte_at_a_time_and_resync_after_garbage() {
        let mut enc = Encoder::new();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut stream = Vec::new();
        let mut expected = 0;
        for i in 0..200 {
            let junk: Vec<u8> = (0..rng.gen_range(0..300)).map(|_| rng.gen()).collect();
            stream.extend_from_slice(&junk);
            enc.encode(1, 1, &heartbeat(i), &mut stream);
            expected += 1;
        }
        let c = LinkCounters::default();
        let mut dec = Decoder::new();
        let mut got = Vec::new();
        for chunk in stream.chunks(7) {
            dec.push(chunk, &c);
            got.extend(decode_all(&mut dec, &c));
        }
        // Random junk may by chance hide a heartbeat behind a long false candidate only until the
        // candidate is rejected; every real frame must come out, in order.
        let modes: Vec<u32> = got
            .iter()
            .filter_map(|f| match &f.msg {
                MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
                _ => None,
            })
            .collect();
        let want: Vec<u32> = (0..expected).collect();
        assert_eq!(modes, want);
        let s = c.snapshot();
        assert!(s.garbage_bytes > 10_000, "{s}");
        assert!(s.parse_errors > 0, "{s}");
        assert_eq!(s.rx_bytes, stream.len() as u64);
    }

    #[test]
    fn bad_crc_and_unknown_id_are_counted() {
        let mut enc = Encoder::new();
        let mut bytes = Vec::new();
        enc.encode(1, 1, &heartbeat(1), &mut bytes);
        let last = bytes.len() - 1;
        bytes[last] ^= 0x55; // break the CRC
        let mut unknown = Vec::new();
        enc.encode(1, 1, &heartbeat(2), &mut unknown);
        // Message id 0x00FFFF is not in the dialect: refused whatever its CRC (here one made
        // with CRC_EXTRA 0, what the generated table answers for unknown ids).
        unknown[7] = 0xFF;
        unknown[8] = 0xFF;
        let end = unknown.len() - 2;
        let crc = calculate_crc(&unknown[1..end], 0);
        unknown[end..].copy_from_slice(&crc.to_le_bytes());
        bytes.extend_from_slice(&unknown);
        enc.encode(1, 1, &heartbeat(3), &mut bytes);
        let c = LinkCounters::default();
        let mut dec = Decoder::new();
        dec.push(&bytes, &c);
        let frames = decode_all(&mut dec, &c);
        assert_eq!(frames.len(), 1);
        assert!(matches!(frames[0].msg, MavMessage::HEARTBEAT(ref h) if h.custom_mode == 3));
        assert!(c.snapshot().parse_errors >= 2);
    }

    #[test]
    fn signing_like_ardupilot() {
        let key = SigningKey::from_passphrase("abc").expect("valid");
        let store = Arc::new(SimSigning::new(None));
        let mut enc = Encoder::with_signing(store.clone());
        let c = LinkCounters::default();
        let mut bytes = Vec::new();
        enc.encode(1, 1, &heartbeat(1), &mut bytes);
        assert_eq!(bytes[2] & IFLAG_SIGNED, 0, "no key: unsigned");
        // SETUP_SIGNING's key: everything sent is signed, unsigned frames are refused...
        store.setup(*key.bytes(), 1);
        let mut signed = Vec::new();
        enc.encode(1, 1, &heartbeat(2), &mut signed);
        assert_eq!(signed[2] & IFLAG_SIGNED, IFLAG_SIGNED);
        let mut peer = Signing::new(key, 7);
        assert_eq!(peer.verify(&signed), Verdict::Signed);
        let mut dec = Decoder::new();
        dec.push(&bytes, &c);
        assert!(dec.next_frame_signed(&c, Some(&store)).is_none());
        assert_eq!(c.snapshot().signature_rejects, 1);
        // ...except RADIO_STATUS, and frames signed with the key.
        let mut radio = Vec::new();
        let rs = MavMessage::RADIO_STATUS(Default::default());
        Encoder::new().encode(51, 68, &rs, &mut radio);
        let good = peer.sign(&bytes).expect("signs");
        dec.push(&radio, &c);
        dec.push(&good, &c);
        assert!(dec.next_frame_signed(&c, Some(&store)).is_some());
        assert!(dec.next_frame_signed(&c, Some(&store)).is_some());
        // The same signed frame again is a replay.
        dec.push(&good, &c);
        assert!(dec.next_frame_signed(&c, Some(&store)).is_none());
        assert_eq!(c.snapshot().signature_rejects, 2);
        // An all-zero key with timestamp 0 turns signing off.
        store.setup([0; 32], 0);
        assert!(!store.is_on());
        dec.push(&bytes, &c);
        assert!(dec.next_frame_signed(&c, Some(&store)).is_some());
    }

    #[test]
    fn partial_datagram_is_discarded() {
        let mut enc = Encoder::new();
        let mut bytes = Vec::new();
        enc.encode(1, 1, &heartbeat(1), &mut bytes);
        let c = LinkCounters::default();
        let mut dec = Decoder::new();
        dec.push(&bytes[..bytes.len() - 3], &c);
        assert!(dec.next_frame(&c).is_none());
        dec.discard_partial(&c);
        assert_eq!(dec.pending(), 0);
        dec.push(&bytes, &c);
        assert!(dec.next_frame(&c).is_some());
        assert_eq!(c.snapshot().garbage_bytes, bytes.len() as u64 - 3);
    }
}
