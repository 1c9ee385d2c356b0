//! The framing core both MAVLink framers share: where a candidate frame starts, how long it
//! is, what its header says and whether its CRC holds for the dialect.
//!
//! It decides nothing about policy. The daemon's framer (`src/mavio.rs`) forwards frames of
//! unknown message ids and checks signatures per link; the simulator's (`sim/src/mavio.rs`)
//! refuses unknown ids and signs like ArduPilot. Both scan with [`find_marker`], judge the
//! bytes at a marker with [`candidate`], then check the CRC with [`Header::crc`] and parse
//! with [`Header::parse`]. Nothing here panics on any input.

use mavlink::{calculate_crc, MavlinkVersion, Message};

use crate::SIGNATURE_LEN;

/// MAVLink 1 start-of-frame marker.
pub const STX_V1: u8 = 0xFE;
/// MAVLink 2 start-of-frame marker.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the frame carries a signature. The only flag defined; a
/// frame with any other is refused, as the protocol requires.
pub const IFLAG_SIGNED: u8 = 0x01;
/// stx len seq sys comp msgid
pub const V1_HEADER: usize = 6;
/// stx len incompat compat seq sys comp msgid\[3\]
pub const V2_HEADER: usize = 10;
/// The CRC after the payload.
pub const CHECKSUM_LEN: usize = 2;
/// The largest frame (v2, 255-byte payload, signed).
pub const MAX_FRAME_LEN: usize = V2_HEADER + 255 + CHECKSUM_LEN + SIGNATURE_LEN;

/// Offset of the first frame marker (v1 or v2) in `b`.
pub fn find_marker(b: &[u8]) -> Option<usize> {
    b.iter().position(|&x| x == STX_V1 || x == STX_V2)
}

/// What the bytes at a marker are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Candidate {
    /// Too few bytes to judge (a stream waits for more; a datagram was cut).
    Incomplete,
    /// MAVLink 2 incompatibility flags other than "signed": not a frame we may read.
    BadFlags,
    /// A frame of this shape, its CRC not yet checked.
    Complete(Header),
}

/// The header of a complete candidate frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// Message id.
    pub msg_id: u32,
    /// Per-sender sequence number.
    pub sequence: u8,
    /// Sending system.
    pub system: u8,
    /// Sending component.
    pub component: u8,
    /// Whether a signature follows the CRC.
    pub signed: bool,
    /// Header length (6 or 10).
    header_len: usize,
    /// Payload length.
    payload_len: usize,
}

/// How a candidate's CRC compares with the dialect's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crc {
    /// The dialect knows the id and the CRC matches.
    Good,
    /// The dialect knows the id and the CRC does not match.
    Bad,
    /// The dialect does not define the id: its CRC_EXTRA, hence the CRC, is unknown.
    UnknownId,
}

/// Judges the bytes `c`, which start at a marker (`c[0]` is STX_V1 or STX_V2; anything else
/// is read as MAVLink 1). The incompatibility flags are judged as soon as they are there, so
/// a false marker is refused without waiting for a whole header.
pub fn candidate(c: &[u8]) -> Candidate {
    let v2 = c.first() == Some(&STX_V2);
    if c.len() < 3 {
        return Candidate::Incomplete;
    }
    if v2 && c[2] & !IFLAG_SIGNED != 0 {
        return Candidate::BadFlags;
    }
    let header_len = if v2 { V2_HEADER } else { V1_HEADER };
    if c.len() < header_len {
        return Candidate::Incomplete;
    }
    let signed = v2 && c[2] & IFLAG_SIGNED != 0;
    let (sequence, system, component, msg_id) = if v2 {
        (c[4], c[5], c[6], u32::from_le_bytes([c[7], c[8], c[9], 0]))
    } else {
        (c[2], c[3], c[4], u32::from(c[5]))
    };
    let header = Header {
        version: if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        },
        msg_id,
        sequence,
        system,
        component,
        signed,
        header_len,
        payload_len: usize::from(c[1]),
    };
    if c.len() < header.len() {
        return Candidate::Incomplete;
    }
    Candidate::Complete(header)
}

/// Whether dialect `M` defines `msg_id`. The generated `extra_crc` returns 0 for unknown ids,
/// so only an id whose CRC_EXTRA really is 0 needs the (dearer) default-message probe.
pub fn is_known<M: Message>(msg_id: u32) -> bool {
    M::extra_crc(msg_id) != 0 || M::default_message_from_id(msg_id).is_some()
}

impl Header {
    /// The whole frame's length: header, payload, CRC and any signature.
    pub fn len(&self) -> usize {
        self.header_len
            + self.payload_len
            + CHECKSUM_LEN
            + if self.signed { SIGNATURE_LEN } else { 0 }
    }

    /// Never true: a frame has at least a header and a CRC (for clippy's `len` rule).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The frame's bytes in `c`, the bytes this header was read from (empty for others
    /// too short).
    pub fn bytes<'a>(&self, c: &'a [u8]) -> &'a [u8] {
        c.get(..self.len()).unwrap_or_default()
    }

    /// The payload in `c` (empty if `c` is too short).
    pub fn payload<'a>(&self, c: &'a [u8]) -> &'a [u8] {
        c.get(self.header_len..self.header_len + self.payload_len)
            .unwrap_or_default()
    }

    /// Checks the CRC in `c` against dialect `M`'s CRC_EXTRA for the message id (`Bad` if `c`
    /// is too short to hold it).
    pub fn crc<M: Message>(&self, c: &[u8]) -> Crc {
        if !is_known::<M>(self.msg_id) {
            return Crc::UnknownId;
        }
        let body = self.header_len + self.payload_len;
        let (Some(covered), Some(&[lo, hi])) = (c.get(1..body), c.get(body..body + 2)) else {
            return Crc::Bad;
        };
        if calculate_crc(covered, M::extra_crc(self.msg_id)) == u16::from_le_bytes([lo, hi]) {
            Crc::Good
        } else {
            Crc::Bad
        }
    }

    /// Parses the payload in `c` as dialect `M`'s message (`None` if it does not parse).
    pub fn parse<M: Message>(&self, c: &[u8]) -> Option<M> {
        M::parse(self.version, self.msg_id, self.payload(c)).ok()
    }
}
