//! Live per-link counters and their snapshots.

use super::*;

/// Live counters of one link; read them at any time with [`LinkStats::snapshot`].
#[derive(Debug, Default)]
pub struct LinkStats {
    packets_in: AtomicU64,
    packets_out: AtomicU64,
    bytes_in: AtomicU64,
    bytes_out: AtomicU64,
    parse_errors: AtomicU64,
    crc_errors: AtomicU64,
    garbage_bytes: AtomicU64,
    unknown_ids: AtomicU64,
    signature_rejects: AtomicU64,
    unsigned_rejects: AtomicU64,
    bad_signatures: AtomicU64,
    replays: AtomicU64,
    drops: AtomicU64,
    peers: AtomicU64,
    connects: AtomicU64,
}

/// A copy of a link's counters at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStatsSnapshot {
    /// Frames received and accepted.
    pub packets_in: u64,
    /// Frames written (counted once per peer written to).
    pub packets_out: u64,
    /// Bytes received (including garbage).
    pub bytes_in: u64,
    /// Bytes written.
    pub bytes_out: u64,
    /// Bad candidates: CRC, header, undecodable payload.
    pub parse_errors: u64,
    /// Of which bad CRCs.
    pub crc_errors: u64,
    /// Received bytes that belonged to no frame.
    pub garbage_bytes: u64,
    /// Frames of unknown message id (forwarded raw).
    pub unknown_ids: u64,
    /// Frames dropped by signature checks (the sum of the next three).
    pub signature_rejects: u64,
    /// Of which unsigned (or MAVLink 1) on a link that requires signatures.
    pub unsigned_rejects: u64,
    /// Of which signed with another key (or a malformed signature).
    pub bad_signatures: u64,
    /// Of which replays (timestamp not newer than the stream's last).
    pub replays: u64,
    /// Outgoing frames dropped (queue full, no peer yet, disconnected, send error).
    pub drops: u64,
    /// Peers now: UDP peers within the timeout, TCP clients, 1 if a tcpout/serial is up.
    pub peers: u64,
    /// Successful (re)connections (tcpout, serial) or accepted clients (tcpin).
    pub connects: u64,
}

impl LinkStats {
    /// Reads every counter.
    pub fn snapshot(&self) -> LinkStatsSnapshot {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LinkStatsSnapshot {
            packets_in: g(&self.packets_in),
            packets_out: g(&self.packets_out),
            bytes_in: g(&self.bytes_in),
            bytes_out: g(&self.bytes_out),
            parse_errors: g(&self.parse_errors),
            crc_errors: g(&self.crc_errors),
            garbage_bytes: g(&self.garbage_bytes),
            unknown_ids: g(&self.unknown_ids),
            signature_rejects: g(&self.signature_rejects),
            unsigned_rejects: g(&self.unsigned_rejects),
            bad_signatures: g(&self.bad_signatures),
            replays: g(&self.replays),
            drops: g(&self.drops),
            peers: g(&self.peers),
            connects: g(&self.connects),
        }
    }

    pub(super) fn add_decode(&self, c: &DecodeCounts) {
        let a = |x: &AtomicU64, v: u64| {
            if v > 0 {
                x.fetch_add(v, Ordering::Relaxed);
            }
        };
        a(&self.packets_in, c.frames);
        a(&self.parse_errors, c.parse_errors());
        a(&self.crc_errors, c.crc_errors);
        a(&self.garbage_bytes, c.garbage_bytes);
        a(&self.unknown_ids, c.unknown_ids);
        a(&self.signature_rejects, c.signature_rejects);
        a(&self.unsigned_rejects, c.unsigned);
        a(&self.bad_signatures, c.bad_signatures);
        a(&self.replays, c.replays);
    }

    pub(super) fn sent(&self, bytes: usize) {
        self.sent_frames(1, bytes);
    }

    /// `frames` frames in `bytes` bytes (one datagram of a `,pack` link).
    pub(super) fn sent_frames(&self, frames: usize, bytes: usize) {
        self.packets_out.fetch_add(frames as u64, Ordering::Relaxed);
        self.bytes_out.fetch_add(bytes as u64, Ordering::Relaxed);
    }

    pub(super) fn dropped(&self) {
        self.drops.fetch_add(1, Ordering::Relaxed);
    }

    pub(super) fn received_bytes(&self, n: usize) {
        self.bytes_in.fetch_add(n as u64, Ordering::Relaxed);
    }

    pub(super) fn set_peers(&self, n: usize) {
        self.peers.store(n as u64, Ordering::Relaxed);
    }

    pub(super) fn connected(&self) {
        self.connects.fetch_add(1, Ordering::Relaxed);
    }
}
