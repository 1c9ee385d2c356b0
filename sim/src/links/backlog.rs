//! What each TCP client or UDP peer has not read yet, in simulated time: the signal
//! `--speedup 0` paces on.
//!
//! Our own send queue cannot show it: on loopback a byte is acknowledged as soon as it lands in
//! the client's receive buffer, which the kernel grows to megabytes (`tcp_rmem`), so a client
//! that parses slowly falls hundreds of simulated seconds behind before our queue fills. The
//! kernel knows both sockets, though: `sock_diag` (netlink, [`SockDiag`]) gives our socket's
//! send queue and the peer's receive queue by address. Bytes written minus both is what the
//! client has read; every batch written to it carries its simulated time, so the oldest
//! unread batch says how far behind the client is.
//!
//! A UDP peer on this host is seen through its socket's receive queue alone (what we sent is
//! delivered at once on loopback): the queue is kernel accounting, not a count of datagrams,
//! so all it says is "empty" (everything sent so far was read) or "smaller" (it is reading).
//!
//! A client that reads nothing for [`IDLE_RELEASE`] of wall time while data waits for it is
//! stopped being waited for (it may be a test that polls the control port instead, or a hung
//! script) until it reads again. A TCP client on another host is seen through our send queue
//! only (its own buffer is invisible); a UDP peer on another host not at all.

use std::collections::{HashMap, VecDeque};
use std::io;
use std::net::SocketAddr;
use std::os::fd::{AsRawFd, OwnedFd};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nix::sys::socket::{
    recv, sendto, socket, AddressFamily, MsgFlags, NetlinkAddr, SockFlag, SockProtocol, SockType,
};
use tracing::{info, warn};

/// Wall time a client may read nothing, with data waiting, before it is no longer waited for.
pub const IDLE_RELEASE: Duration = Duration::from_secs(1);

/// Batches remembered per client; beyond that the oldest are forgotten (a client this far
/// behind, ~80 simulated s of telemetry, is one that stopped reading).
const MAX_UNREAD: usize = 4096;
/// How often a client that is not waited for is looked at, to see whether it reads again.
const IDLE_RECHECK: Duration = Duration::from_millis(10);

/// `SOCK_DIAG_BY_FAMILY` (linux/sock_diag.h).
const SOCK_DIAG_BY_FAMILY: u16 = 20;
/// `NLMSG_ERROR` (linux/netlink.h).
const NLMSG_ERROR: u16 = 2;
const IPPROTO_TCP: u8 = 6;
const IPPROTO_UDP: u8 = 17;
/// `NLM_F_REQUEST`.
const NLM_F_REQUEST: u16 = 1;
/// `INET_DIAG_NOCOOKIE`: look the socket up by address alone.
const NO_COOKIE: u32 = !0;
/// Bytes of `nlmsghdr` + `inet_diag_req_v2` (whose `inet_diag_sockid` is 48 bytes).
const REQUEST_LEN: usize = 16 + 8 + 48;
/// Offsets of `idiag_rqueue` and `idiag_wqueue` in a reply (after the 16-byte `nlmsghdr`,
/// 4 bytes of family/state/timer/retrans, the 48-byte id and `idiag_expires`).
const RQUEUE_AT: usize = 16 + 4 + 48 + 4;
const WQUEUE_AT: usize = RQUEUE_AT + 4;

/// A netlink `NETLINK_SOCK_DIAG` socket for looking up TCP sockets' queues by address.
#[derive(Debug)]
pub struct SockDiag {
    fd: OwnedFd,
    seq: u32,
}

/// The queues of one TCP socket, bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Queues {
    /// Received, not yet read by its owner.
    pub recv: u32,
    /// Written by its owner, not yet acknowledged by the peer.
    pub send: u32,
}

impl SockDiag {
    pub fn open() -> io::Result<SockDiag> {
        let fd = socket(
            AddressFamily::Netlink,
            SockType::Datagram,
            SockFlag::SOCK_CLOEXEC | SockFlag::SOCK_NONBLOCK,
            SockProtocol::NetlinkSockDiag,
        )?;
        Ok(SockDiag { fd, seq: 0 })
    }

    /// The queues of the TCP socket whose own address is `local` and whose peer is `remote`;
    /// None if this host has no such socket (the peer is elsewhere, or gone).
    pub fn tcp_queues(
        &mut self,
        local: SocketAddr,
        remote: SocketAddr,
    ) -> io::Result<Option<Queues>> {
        self.queues(IPPROTO_TCP, local, remote)
    }

    /// The queues of the UDP socket that receives what `from` sends to `to` (bound to `to`,
    /// connected to `from` or to nobody); None if there is none on this host.
    pub fn udp_queues(&mut self, from: SocketAddr, to: SocketAddr) -> io::Result<Option<Queues>> {
        self.queues(IPPROTO_UDP, from, to)
    }

    fn queues(&mut self, proto: u8, a: SocketAddr, b: SocketAddr) -> io::Result<Option<Queues>> {
        self.seq = self.seq.wrapping_add(1);
        let req = request(proto, a, b, self.seq)
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "mixed address families"))?;
        sendto(
            self.fd.as_raw_fd(),
            &req,
            &NetlinkAddr::new(0, 0),
            MsgFlags::empty(),
        )?;
        // The kernel answers inside sendto, so the reply is already queued.
        let mut buf = [0u8; 512];
        let n = recv(self.fd.as_raw_fd(), &mut buf, MsgFlags::MSG_DONTWAIT)?;
        parse_reply(&buf[..n])
    }
}

/// The `SOCK_DIAG_BY_FAMILY` request for one TCP socket (None if the families differ).
fn request(
    proto: u8,
    local: SocketAddr,
    remote: SocketAddr,
    seq: u32,
) -> Option<[u8; REQUEST_LEN]> {
    let family: u8 = match (local, remote) {
        (SocketAddr::V4(_), SocketAddr::V4(_)) => libc_af(AddressFamily::Inet),
        (SocketAddr::V6(_), SocketAddr::V6(_)) => libc_af(AddressFamily::Inet6),
        _ => return None,
    };
    let mut b = [0u8; REQUEST_LEN];
    b[0..4].copy_from_slice(&(REQUEST_LEN as u32).to_ne_bytes());
    b[4..6].copy_from_slice(&SOCK_DIAG_BY_FAMILY.to_ne_bytes());
    b[6..8].copy_from_slice(&NLM_F_REQUEST.to_ne_bytes());
    b[8..12].copy_from_slice(&seq.to_ne_bytes());
    // inet_diag_req_v2: family, protocol (TCP), ext, pad, states (all).
    b[16] = family;
    b[17] = proto;
    b[20..24].copy_from_slice(&u32::MAX.to_ne_bytes());
    // inet_diag_sockid: sport, dport (network order), src[4], dst[4], if, cookie[2].
    let id = &mut b[24..];
    id[0..2].copy_from_slice(&local.port().to_be_bytes());
    id[2..4].copy_from_slice(&remote.port().to_be_bytes());
    put_ip(&mut id[4..20], local);
    put_ip(&mut id[20..36], remote);
    id[40..44].copy_from_slice(&NO_COOKIE.to_ne_bytes());
    id[44..48].copy_from_slice(&NO_COOKIE.to_ne_bytes());
    Some(b)
}

fn libc_af(af: AddressFamily) -> u8 {
    // AF_INET = 2 and AF_INET6 = 10 fit a byte.
    u8::try_from(af as i32).unwrap_or(0)
}

fn put_ip(dst: &mut [u8], a: SocketAddr) {
    match a {
        SocketAddr::V4(v4) => dst[0..4].copy_from_slice(&v4.ip().octets()),
        SocketAddr::V6(v6) => dst[0..16].copy_from_slice(&v6.ip().octets()),
    }
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_ne_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn parse_reply(b: &[u8]) -> io::Result<Option<Queues>> {
    let bad = || io::Error::new(io::ErrorKind::InvalidData, "short sock_diag reply");
    let kind = b.get(4..6).ok_or_else(bad)?;
    match u16::from_ne_bytes([kind[0], kind[1]]) {
        NLMSG_ERROR => {
            let err = i32::from_ne_bytes(
                b.get(16..20)
                    .ok_or_else(bad)?
                    .try_into()
                    .map_err(|_| bad())?,
            );
            if err == -nix::libc::ENOENT || err == 0 {
                Ok(None)
            } else {
                Err(io::Error::from_raw_os_error(-err))
            }
        }
        SOCK_DIAG_BY_FAMILY => Ok(Some(Queues {
            recv: u32_at(b, RQUEUE_AT).ok_or_else(bad)?,
            send: u32_at(b, WQUEUE_AT).ok_or_else(bad)?,
        })),
        other => Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("unexpected netlink message type {other}"),
        )),
    }
}

/// Which client: a TCP connection (by the link's number for it) or a UDP peer address.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Key {
    Tcp(u64),
    Udp(SocketAddr),
}

impl std::fmt::Display for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Key::Tcp(id) => write!(f, "tcp client {id}"),
            Key::Udp(a) => write!(f, "udp peer {a}"),
        }
    }
}

#[derive(Debug)]
enum Kind {
    /// Bytes the writer task has written to the socket (it adds, we read).
    Tcp { written: Arc<AtomicU64> },
    /// The peer socket's receive queue at the last look, bytes (kernel accounting, not
    /// payload: only "empty" and "smaller" can be read from it).
    Udp { last_recv: u32 },
}

/// One client: what was handed to it, what it has read, and the simulated time of every
/// batch (TCP) or datagram (UDP) not yet known to be read.
#[derive(Debug)]
struct Client {
    kind: Kind,
    local: SocketAddr,
    peer: SocketAddr,
    /// Handed to it so far: bytes (TCP) or datagrams (UDP).
    queued: u64,
    /// Read by the client so far (as last measured), in the same unit.
    consumed: u64,
    /// (`queued` after the item, simulated time of its oldest frame).
    unread: VecDeque<(u64, u64)>,
    /// When the client last read something, or data started waiting for it.
    progress: Instant,
    /// Not waited for: it read nothing for IDLE_RELEASE with data waiting.
    idle: bool,
}

impl Client {
    fn new(kind: Kind, local: SocketAddr, peer: SocketAddr) -> Client {
        Client {
            kind,
            local,
            peer,
            queued: 0,
            consumed: 0,
            unread: VecDeque::new(),
            progress: Instant::now(),
            idle: false,
        }
    }

    fn push(&mut self, amount: u64, t_us: u64) {
        if self.unread.is_empty() {
            self.progress = Instant::now();
        }
        self.queued += amount;
        if self.unread.len() == MAX_UNREAD {
            self.unread.pop_front();
        }
        self.unread.push_back((self.queued, t_us));
    }

    /// What the client has read by now, and whether it read anything since the last look.
    fn look(&mut self, d: &mut SockDiag) -> io::Result<(u64, bool)> {
        match &mut self.kind {
            Kind::Tcp { written } => {
                // Read `written` first: bytes written after it only make the client look
                // further behind, never ahead.
                let w = written.load(Ordering::Acquire);
                let consumed = w.saturating_sub(unread_in_kernel(d, self.local, self.peer)?);
                Ok((consumed, consumed > self.consumed))
            }
            Kind::Udp { last_recv } => {
                // No socket there (nobody listens, or not on this host): nothing to wait for.
                let recv = d.udp_queues(self.local, self.peer)?.map_or(0, |q| q.recv);
                let progressed = recv < *last_recv || (recv == 0 && !self.unread.is_empty());
                *last_recv = recv;
                let consumed = if recv == 0 {
                    self.queued
                } else {
                    self.consumed
                };
                Ok((consumed, progressed))
            }
        }
    }
}

#[derive(Debug, Default)]
struct State {
    clients: HashMap<Key, Client>,
    diag: Option<SockDiag>,
    /// sock_diag could not be opened: nothing can be measured (warned once).
    blind: bool,
    last_measure: Option<Instant>,
}

/// The unread data of a link's clients, shared by the link task (which records what it hands
/// each TCP writer or sends each UDP peer) and the fleet (which asks how far behind the
/// slowest client is).
#[derive(Debug, Default)]
pub struct Backlog {
    state: Mutex<State>,
    /// Only `--speedup 0` paces on it; otherwise nothing is recorded.
    enabled: AtomicBool,
}

impl Backlog {
    /// Record what is handed to the clients (the fleet turns this on at `--speedup 0`).
    pub fn enable(&self, on: bool) {
        self.enabled.store(on, Ordering::Relaxed);
    }

    /// Whether the fleet paces on it (`--speedup 0`).
    pub fn is_enabled(&self) -> bool {
        self.enabled.load(Ordering::Relaxed)
    }

    /// A new TCP client; returns the counter its writer task adds written bytes to.
    pub fn add_client(&self, id: u64, local: SocketAddr, peer: SocketAddr) -> Arc<AtomicU64> {
        let written = Arc::new(AtomicU64::new(0));
        let kind = Kind::Tcp {
            written: written.clone(),
        };
        self.lock()
            .clients
            .insert(Key::Tcp(id), Client::new(kind, local, peer));
        written
    }

    pub fn remove_client(&self, id: u64) {
        self.lock().clients.remove(&Key::Tcp(id));
    }

    /// `len` bytes stamped `t_us` (simulated) were handed to TCP client `id`'s writer.
    pub fn queued(&self, id: u64, len: usize, t_us: u64) {
        if !self.is_enabled() {
            return;
        }
        if let Some(c) = self.lock().clients.get_mut(&Key::Tcp(id)) {
            c.push(len as u64, t_us);
        }
    }

    /// A datagram stamped `t_us` went from `local` to the UDP peer `peer`.
    pub fn udp_sent(&self, local: SocketAddr, peer: SocketAddr, t_us: u64) {
        if !self.is_enabled() {
            return;
        }
        self.lock()
            .clients
            .entry(Key::Udp(peer))
            .or_insert_with(|| Client::new(Kind::Udp { last_recv: 0 }, local, peer))
            .push(1, t_us);
    }

    /// Simulated time of the oldest item a client that is waited for has not read. With
    /// `measure`, asks the kernel first; without, answers from the last measurement (which
    /// only errs on the old side), except that a client not waited for is looked at every
    /// IDLE_RECHECK (nothing else would notice that it reads again).
    pub fn oldest_unread_us(&self, measure: bool) -> Option<u64> {
        let mut st = self.lock();
        let recheck = st.clients.values().any(|c| c.idle)
            && st.last_measure.is_none_or(|t| t.elapsed() > IDLE_RECHECK);
        if measure || recheck {
            st.measure();
        }
        st.clients
            .values()
            .filter(|c| !c.idle)
            .filter_map(|c| c.unread.front().map(|u| u.1))
            .min()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // Nothing panics while holding it; a poisoned lock still holds consistent counters.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl State {
    fn measure(&mut self) {
        if self.diag.is_none() && !self.blind {
            match SockDiag::open() {
                Ok(d) => self.diag = Some(d),
                Err(e) => {
                    warn!("sock_diag unavailable ({e}): --speedup 0 cannot see its clients and runs unpaced");
                    self.blind = true;
                }
            }
        }
        let now = Instant::now();
        self.last_measure = Some(now);
        for (key, c) in &mut self.clients {
            let (consumed, progressed) = match &mut self.diag {
                Some(d) => match c.look(d) {
                    Ok(r) => r,
                    Err(e) => {
                        warn!(%key, "sock_diag: {e}");
                        continue;
                    }
                },
                None => (c.queued, true),
            };
            if progressed {
                c.progress = now;
                if c.idle {
                    info!(%key, "client reads again: waited for");
                    c.idle = false;
                }
            }
            c.consumed = c.consumed.max(consumed);
            while c.unread.front().is_some_and(|u| u.0 <= c.consumed) {
                c.unread.pop_front();
            }
            if !c.idle && !c.unread.is_empty() && now - c.progress > IDLE_RELEASE {
                info!(%key, "client reads nothing: no longer waited for");
                c.idle = true;
            }
        }
    }
}

/// Bytes in our send queue plus the peer's receive queue (0 for a peer on another host).
fn unread_in_kernel(d: &mut SockDiag, local: SocketAddr, peer: SocketAddr) -> io::Result<u64> {
    // Ours first, then the peer's: a byte moving between them is counted twice, not missed.
    let ours = d.tcp_queues(local, peer)?.map_or(0, |q| q.send);
    let theirs = d.tcp_queues(peer, local)?.map_or(0, |q| q.recv);
    Ok(u64::from(ours) + u64::from(theirs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};
    use std::net::{TcpListener, TcpStream};

    #[test]
    fn sock_diag_sees_both_ends_of_a_loopback_connection() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let mut client = TcpStream::connect(l.local_addr().unwrap()).unwrap();
        let (mut server, _) = l.accept().unwrap();
        let (s_local, s_peer) = (server.local_addr().unwrap(), server.peer_addr().unwrap());
        server.write_all(&[7u8; 3000]).unwrap();
        let mut d = SockDiag::open().unwrap();
        // Unread at the client, whatever the server's queue says.
        let wait = Instant::now();
        let theirs = loop {
            let q = d
                .tcp_queues(s_peer, s_local)
                .unwrap()
                .expect("client socket");
            if q.recv == 3000 || wait.elapsed() > Duration::from_secs(5) {
                break q.recv;
            }
        };
        assert_eq!(theirs, 3000);
        let mut buf = [0u8; 1000];
        client.read_exact(&mut buf).unwrap();
        let q = d
            .tcp_queues(s_peer, s_local)
            .unwrap()
            .expect("client socket");
        assert_eq!(q.recv, 2000);
        assert!(d.tcp_queues(s_local, s_peer).unwrap().is_some());
        // A socket that does not exist is None, not an error.
        let gone: SocketAddr = "127.0.0.1:1".parse().unwrap();
        assert_eq!(d.tcp_queues(gone, s_local).unwrap(), None);
    }

    #[test]
    fn a_udp_peer_is_behind_until_its_socket_is_empty() {
        let client = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let server = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let (c, sv) = (client.local_addr().unwrap(), server.local_addr().unwrap());
        let mut d = SockDiag::open().unwrap();
        assert_eq!(d.udp_queues(sv, c).unwrap().map(|q| q.recv), Some(0));
        let b = Backlog::default();
        b.enable(true);
        for t in [10u64, 20, 30] {
            server.send_to(&[1u8; 100], c).unwrap();
            b.udp_sent(sv, c, t);
        }
        assert!(d.udp_queues(sv, c).unwrap().expect("client socket").recv > 0);
        assert_eq!(b.oldest_unread_us(true), Some(10));
        // Read but not emptied: still counted from the oldest (the queue is kernel
        // accounting, not datagrams).
        let mut buf = [0u8; 200];
        client.recv(&mut buf).unwrap();
        assert_eq!(b.oldest_unread_us(true), Some(10));
        client.recv(&mut buf).unwrap();
        client.recv(&mut buf).unwrap();
        assert_eq!(b.oldest_unread_us(true), None);
        // A peer nobody listens on holds nothing.
        let gone = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let g = gone.local_addr().unwrap();
        drop(gone);
        b.udp_sent(sv, g, 40);
        assert_eq!(b.oldest_unread_us(true), None);
    }

    #[test]
    fn backlog_follows_what_the_client_reads() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let mut client = TcpStream::connect(l.local_addr().unwrap()).unwrap();
        let (mut server, _) = l.accept().unwrap();
        let b = Backlog::default();
        b.enable(true);
        let written = b.add_client(0, server.local_addr().unwrap(), server.peer_addr().unwrap());
        assert_eq!(b.oldest_unread_us(true), None);
        for (i, t) in [100u64, 200, 300].into_iter().enumerate() {
            server.write_all(&[i as u8; 500]).unwrap();
            written.fetch_add(500, Ordering::Release);
            b.queued(0, 500, t);
        }
        assert_eq!(b.oldest_unread_us(true), Some(100));
        let mut buf = [0u8; 700];
        client.read_exact(&mut buf).unwrap();
        assert_eq!(b.oldest_unread_us(true), Some(200));
        let mut rest = [0u8; 800];
        client.read_exact(&mut rest).unwrap();
        assert_eq!(b.oldest_unread_us(true), None);
        b.remove_client(0);
        assert_eq!(b.oldest_unread_us(true), None);
    }

    #[test]
    fn a_client_that_reads_nothing_is_released_after_idle_release() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let _client = TcpStream::connect(l.local_addr().unwrap()).unwrap();
        let (mut server, _) = l.accept().unwrap();
        let b = Backlog::default();
        b.enable(true);
        let written = b.add_client(3, server.local_addr().unwrap(), server.peer_addr().unwrap());
        server.write_all(&[1u8; 100]).unwrap();
        written.fetch_add(100, Ordering::Release);
        b.queued(3, 100, 42);
        assert_eq!(b.oldest_unread_us(true), Some(42));
        std::thread::sleep(IDLE_RELEASE + Duration::from_millis(50));
        assert_eq!(b.oldest_unread_us(true), None);
    }

    #[test]
    fn nothing_is_recorded_unless_enabled() {
        let b = Backlog::default();
        let local: SocketAddr = "127.0.0.1:1".parse().unwrap();
        b.add_client(0, local, local);
        b.queued(0, 10, 5);
        assert_eq!(b.oldest_unread_us(false), None);
        b.enable(true);
        b.queued(0, 10, 6);
        assert_eq!(b.oldest_unread_us(false), Some(6));
    }

    #[test]
    fn bad_replies_are_errors_not_panics() {
        assert!(parse_reply(&[1, 2]).is_err());
        let mut r = [0u8; 20];
        r[4..6].copy_from_slice(&NLMSG_ERROR.to_ne_bytes());
        r[16..20].copy_from_slice(&(-nix::libc::ENOENT).to_ne_bytes());
        assert_eq!(parse_reply(&r).unwrap(), None);
        r[4..6].copy_from_slice(&SOCK_DIAG_BY_FAMILY.to_ne_bytes());
        assert!(parse_reply(&r).is_err());
    }
}
