//! `udpin` (bind, reply to the peers heard from) and `udpout` (send to one address).

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use super::{LinkCtx, LinkError, StateLog};
use crate::mavio::RawFrame;

/// The most frames taken off the queue for one round of sends.
const MAX_BATCH: usize = 256;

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
    let mut batch: Vec<RawFrame> = Vec::with_capacity(MAX_BATCH);
    let mut packed: Vec<u8> = Vec::with_capacity(ctx.pack.unwrap_or(0));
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
                // What else is queued was sent in the same turn of the fleet loop: it goes
                // out now too, without a wake-up of this task for each frame.
                batch.clear();
                batch.push(ctx.outgoing(raw));
                while batch.len() < MAX_BATCH {
                    match out.try_recv() {
                        Ok(raw) => batch.push(ctx.outgoing(raw)),
                        Err(_) => break,
                    }
                }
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
                    batch.iter().for_each(|_| ctx.stats.dropped());
                    continue;
                }
                for t in targets {
                    send_frames(&sock, t, &batch, &ctx, &mut packed, &mut tx_log).await;
                }
            }
        }
    }
}

/// Sends `frames` to `to`: one datagram each, or with `,pack` as few datagrams as fit them
/// whole (a frame is never split across two).
async fn send_frames(
    sock: &UdpSocket,
    to: SocketAddr,
    frames: &[RawFrame],
    ctx: &LinkCtx,
    packed: &mut Vec<u8>,
    log: &mut StateLog,
) {
    let Some(limit) = ctx.pack else {
        for f in frames {
            send_datagram(sock, to, f, 1, ctx, log).await;
        }
        return;
    };
    packed.clear();
    let mut n = 0;
    for f in frames {
        if n > 0 && packed.len() + f.len() > limit {
            send_datagram(sock, to, packed, n, ctx, log).await;
            packed.clear();
            n = 0;
        }
        packed.extend_from_slice(f);
        n += 1;
    }
    if n > 0 {
        send_datagram(sock, to, packed, n, ctx, log).await;
    }
}

/// One datagram of `frames` frames; a failed send drops (and counts) all of them.
async fn send_datagram(
    sock: &UdpSocket,
    to: SocketAddr,
    bytes: &[u8],
    frames: usize,
    ctx: &LinkCtx,
    log: &mut StateLog,
) {
    match sock.send_to(bytes, to).await {
        Ok(n) => {
            log.ok(&ctx.name, "sending");
            ctx.stats.sent_frames(frames, n);
        }
        Err(e) => {
            log.err(&ctx.name, "send error", &e);
            (0..frames).for_each(|_| ctx.stats.dropped());
        }
    }
}
