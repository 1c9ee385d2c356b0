//! The UDP endpoints: `udpout` (a fixed target plus whoever it heard from) and `udpin`.

use std::net::SocketAddr;

use tokio::net::UdpSocket;
use tracing::debug;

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
    peers: Peers,
    buf: Vec<u8>,
    decoder: Decoder,
}

impl Udp {
    pub(super) fn new(sock: UdpSocket, peers: Peers) -> Udp {
        Udp {
            sock,
            peers,
            buf: vec![0u8; 65536],
            decoder: Decoder::new(),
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
        for chunk in batch.chunks(DATAGRAM_PACK) {
            for peer in self.peers.all() {
                match self.sock.send_to(chunk, peer).await {
                    Ok(_) => sent = true,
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
