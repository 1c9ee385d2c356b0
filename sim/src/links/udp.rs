//! The UDP endpoints: `udpout` (a fixed target plus whoever it heard from) and `udpin`.

use std::net::SocketAddr;
use std::sync::Arc;

use tokio::net::UdpSocket;
use tracing::debug;

use super::backlog::Backlog;
use super::core::{Batch, Core};
use super::Transport;
use crate::mavio::Decoder;

/// UDP datagrams carry whole frames, packed up to about this many bytes.
const DATAGRAM_PACK: usize = 1200;
/// Learned UDP peers kept per link (the oldest is forgotten beyond this).
const MAX_UDP_PEERS: usize = 16;

/// UDP peers: the fixed target (udpout) and the addresses heard from, most recent last.
pub(super) struct Peers {
    fixed: Option<SocketAddr>,
    learned: Vec<SocketAddr>,
}

impl Peers {
    pub(super) fn new(fixed: Option<SocketAddr>) -> Peers {
        Peers {
            fixed,
            learned: Vec::new(),
        }
    }

    pub(super) fn learn(&mut self, from: SocketAddr) {
        if Some(from) == self.fixed {
            return;
        }
        if let Some(i) = self.learned.iter().position(|p| *p == from) {
            if i + 1 != self.learned.len() {
                let p = self.learned.remove(i);
                self.learned.push(p);
            }
            return;
        }
        if self.learned.len() == MAX_UDP_PEERS {
            self.learned.remove(0);
        }
        debug!(%from, "new UDP peer");
        self.learned.push(from);
    }

    pub(super) fn all(&self) -> impl Iterator<Item = &SocketAddr> {
        self.fixed.iter().chain(self.learned.iter())
    }
}

/// A UDP socket with its peers (udpout's fixed target and whoever it heard from).
pub(super) struct Udp {
    sock: UdpSocket,
    /// Our address, for looking up what a peer has not read yet.
    local: SocketAddr,
    peers: Peers,
    buf: Vec<u8>,
    decoder: Decoder,
    backlog: Arc<Backlog>,
}

impl Udp {
    pub(super) fn new(
        sock: UdpSocket,
        local: SocketAddr,
        peers: Peers,
        backlog: Arc<Backlog>,
    ) -> Udp {
        Udp {
            sock,
            local,
            peers,
            buf: vec![0u8; 65536],
            decoder: Decoder::new(),
            backlog,
        }
    }

    /// Where a datagram to `peer` comes from as the peer sees it (a wildcard bind answers
    /// from the address the peer sent to; on loopback, the peer's own).
    fn source_for(&self, peer: &SocketAddr) -> SocketAddr {
        if self.local.ip().is_unspecified() {
            SocketAddr::new(peer.ip(), self.local.port())
        } else {
            self.local
        }
    }
}

impl Transport for Udp {
    async fn event(&mut self, core: &mut Core) {
        match self.sock.recv_from(&mut self.buf).await {
            Ok((n, from)) => {
                self.peers.learn(from);
                core.on_rx(&mut self.decoder, &self.buf[..n], true);
            }
            // Linux reports ICMP port-unreachable of an earlier send here; harmless.
            Err(e) => debug!(link = core.id.0, "udp recv: {e}"),
        }
    }

    async fn send(&mut self, core: &mut Core, batch: Batch) {
        let mut sent = false;
        // Paced (`--speedup 0`): one frame per datagram, so that the peer's socket queue is
        // what it has not parsed. pymavlink reads a whole datagram per message it returns,
        // so frames packed together pile up in its own buffer, where the kernel cannot see.
        let pack = if self.backlog.is_enabled() {
            0
        } else {
            DATAGRAM_PACK
        };
        for chunk in batch.chunks(pack) {
            for peer in self.peers.all() {
                match self.sock.send_to(chunk, peer).await {
                    Ok(_) => {
                        sent = true;
                        self.backlog
                            .udp_sent(self.source_for(peer), *peer, batch.t_us);
                    }
                    Err(e) => debug!(link = core.id.0, %peer, "udp send: {e}"),
                }
            }
        }
        if sent {
            core.counters.add_tx(batch.frames(), batch.bytes.len());
        } else {
            core.counters.add_dropped(batch.frames());
        }
    }
}
