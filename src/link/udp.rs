//! `udpin` (bind, reply to the peers heard from) and `udpout` (send to one address).

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use super::{LinkCtx, LinkError, StateLog};
use crate::mavio::RawFrame;

/// Binds a UDP socket (port 0: the OS picks).
pub(super) async fn bind(addr: SocketAddr) -> Result<UdpSocket, LinkError> {
    UdpSocket::bind(addr)
        .await
        .map_err(|source| LinkError::Bind { addr, source })
}

/// The local address a `udpout` sends from: loopback for a loopback target, else any.
pub(super) fn ephemeral_for(target: SocketAddr) -> SocketAddr {
    let ip = match target.ip() {
        IpAddr::V4(v4) if v4.is_loopback() => IpAddr::V4(Ipv4Addr::LOCALHOST),
        IpAddr::V4(_) => IpAddr::V4(Ipv4Addr::UNSPECIFIED),
        IpAddr::V6(v6) if v6.is_loopback() => IpAddr::V6(Ipv6Addr::LOCALHOST),
        IpAddr::V6(_) => IpAddr::V6(Ipv6Addr::UNSPECIFIED),
    };
    SocketAddr::new(ip, 0)
}

/// Runs a UDP link. With `fixed` (udpout) frames go to that address only; without (udpin) to
/// every peer that sent a valid frame within the peer timeout. Network errors are logged once
/// per state change and never end the link.
pub(super) async fn run(
    ctx: LinkCtx,
    sock: UdpSocket,
    mut out: mpsc::Receiver<RawFrame>,
    fixed: Option<SocketAddr>,
) {
    let mut peers: HashMap<SocketAddr, Instant> = HashMap::new();
    let mut dec = ctx.decoder();
    let mut buf = vec![0u8; 65_536];
    let mut rx_log = StateLog::default();
    let mut tx_log = StateLog::default();
    if fixed.is_some() {
        ctx.stats.set_peers(1);
    }
    loop {
        tokio::select! {
            r = sock.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    rx_log.ok(&ctx.name, "receiving");
                    ctx.stats.received_bytes(n);
                    let mut frames = Vec::new();
                    dec.decode_datagram(&buf[..n], &mut frames);
                    ctx.stats.add_decode(&dec.take_counts());
                    if !frames.is_empty() && fixed.is_none() {
                        if peers.insert(from, Instant::now()).is_none() {
                            tracing::info!(link = %ctx.name, peer = %from, "new UDP peer");
                        }
                        ctx.stats.set_peers(peers.len());
                    }
                    if !ctx.deliver(frames).await {
                        return;
                    }
                }
                Err(e) => {
                    // E.g. ECONNREFUSED from an ICMP error: not fatal. Pause briefly so a
                    // persistent error cannot spin the task.
                    rx_log.err(&ctx.name, "receive error", &e);
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
            },
            f = out.recv() => {
                let Some(raw) = f else { return };
                let raw = ctx.outgoing(raw);
                let targets: Vec<SocketAddr> = match fixed {
                    Some(a) => vec![a],
                    None => {
                        let timeout = ctx.udp_peer_timeout;
                        peers.retain(|_, seen| seen.elapsed() <= timeout);
                        ctx.stats.set_peers(peers.len());
                        peers.keys().copied().collect()
                    }
                };
                if targets.is_empty() {
                    // udpin cannot talk before someone has talked to it.
                    ctx.stats.dropped();
                    continue;
                }
                for t in targets {
                    match sock.send_to(&raw, t).await {
                        Ok(n) => {
                            tx_log.ok(&ctx.name, "sending");
                            ctx.stats.sent(n);
                        }
                        Err(e) => {
                            tx_log.err(&ctx.name, "send error", &e);
                            ctx.stats.dropped();
                        }
                    }
                }
            }
        }
    }
}
