//! The simulator's MAVLink endpoints (UDP push, UDP listen, TCP server, pseudo-terminal), each a
//! tokio task with its own framing, counters and fault injection.
//!
//! Endpoint specs (`--link`, `--out`, `--link-vehicle`):
//! - `udpout:HOST:PORT` pushes to HOST:PORT from the first tick, without waiting for a peer (SITL's
//!   "speak first": a pymavlink `udpin:` client can only learn our address from our packets), and
//!   also sends to every address a packet came from. Option `from=HOST:PORT` binds the local end
//!   (PX4 SITL sends to 14540+i from 14580+i); the default is an OS-chosen port.
//! - `udpin:HOST:PORT` binds and sends only to peers it has heard from.
//! - `tcpin:HOST:PORT` is a TCP server that streams everything to every accepted client at once
//!   (MAVSDK as a TCP client sends nothing until it hears a heartbeat). Unlike an ArduPilot serial
//!   port it accepts several clients at a time; they share one link (one stream-rate state), as
//!   several GCSs behind a router would.
//! - `serial-pty` opens a pseudo-terminal in raw mode and prints its slave path;
//!   `serial-pty:/path` also makes `/path` a symlink to it. The simulator keeps the slave open
//!   itself so that clients may come and go; what it writes while nobody reads waits in the
//!   terminal's buffer, and beyond that is dropped (counted).
//!
//! Port 0 binds an OS-chosen port; [`LinkHandle::local_addr`] says which.
//!
//! Options after the address, comma-separated, override the global fault flags for that link:
//! `loss=P`, `dup=P`, `corrupt=P` (probabilities per frame), `delay=MS` (milliseconds, wall
//! clock) and `jitter=MS` (up to that much more, uniform per frame or sent batch, order kept).
//! Loss and delay act in both directions, duplication on both, corruption (one flipped
//! bit, caught by the receiver's CRC) on what the simulator sends. A link can also be cut and
//! restored at run time ([`LinkHandle::set_cut`], driven by the control port): while cut it
//! neither delivers nor sends anything, like a radio out of range, but keeps its sockets.

use std::collections::{HashMap, VecDeque};
use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::mpsc;
use tokio::time::Instant;
use tracing::{debug, info, warn};

use crate::mavio::{
    CounterSnapshot, Decoder, Encoder, Frame, LinkCounters, MavMessage, SimSigning,
};
use crate::protocol::LinkId;

mod faults;
mod pty;

pub use faults::{parse_delay_ms, FaultConfig, FaultOverrides};
use faults::{parse_prob, Faults};

/// Outgoing frames waiting per link before new ones are dropped (a dead or slow peer must not
/// stall the simulation).
const TX_QUEUE: usize = 4096;
/// Frames handed to a TCP client's writer before that client starts losing frames.
const CLIENT_QUEUE: usize = 256;
/// UDP datagrams carry whole frames, packed up to about this many bytes.
const DATAGRAM_PACK: usize = 1200;
/// Learned UDP peers kept per link (the oldest is forgotten beyond this).
const MAX_UDP_PEERS: usize = 16;
/// Bytes kept for a pty nobody reads before frames are dropped.
const PTY_PENDING_MAX: usize = 64 * 1024;

/// A frame received on a link, as the fleet consumes it.
#[derive(Debug, Clone)]
pub struct Inbound {
    pub link: LinkId,
    /// Sender (system id, component id) from the frame header.
    pub sender: (u8, u8),
    pub msg: MavMessage,
}

/// A frame to send, from (sysid, compid).
#[derive(Debug, Clone)]
pub struct OutFrame {
    pub sysid: u8,
    pub compid: u8,
    pub msg: MavMessage,
}

/// Why an endpoint spec was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpecError {
    #[error("unknown endpoint {0:?} (expected udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT or serial-pty[:SYMLINK])")]
    UnknownKind(String),
    #[error("bad address {0:?} (expected IP:PORT, e.g. 127.0.0.1:14550)")]
    BadAddress(String),
    #[error("bad link option {0:?} (expected loss=P, dup=P, corrupt=P, delay=MS, jitter=MS or, for udpout, from=IP:PORT)")]
    BadOption(String),
    #[error("{name} must be a probability in [0, 1], got {value}")]
    BadProbability { name: &'static str, value: String },
    #[error("delay must be a number of milliseconds >= 0, got {0:?}")]
    BadDelay(String),
}

/// Why an endpoint could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot bind {addr}: {source}")]
    Bind { addr: SocketAddr, source: io::Error },
    #[error("cannot open a pseudo-terminal: {0}")]
    Pty(String),
    #[error("cannot create symlink {path}: {reason}")]
    Symlink { path: PathBuf, reason: String },
}

/// Which transport, and where.
#[derive(Debug, Clone, PartialEq)]
pub enum EndpointKind {
    UdpOut {
        target: SocketAddr,
        bind: Option<SocketAddr>,
    },
    UdpIn {
        bind: SocketAddr,
    },
    TcpIn {
        bind: SocketAddr,
    },
    SerialPty {
        symlink: Option<PathBuf>,
    },
}

/// A parsed `--link` spec.
#[derive(Debug, Clone, PartialEq)]
pub struct EndpointSpec {
    pub kind: EndpointKind,
    pub faults: FaultOverrides,
    /// The signing store the link shares with the simulator's other links (`None`: a store
    /// of its own, without a key until SETUP_SIGNING).
    pub signing: Option<Arc<SimSigning>>,
}

fn parse_addr(s: &str) -> Result<SocketAddr, SpecError> {
    let s2 = s
        .strip_prefix("localhost:")
        .map(|p| format!("127.0.0.1:{p}"))
        .unwrap_or_else(|| s.to_string());
    s2.parse().map_err(|_| SpecError::BadAddress(s.to_string()))
}

impl FromStr for EndpointSpec {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut parts = s.split(',');
        let head = parts.next().unwrap_or_default().trim();
        let mut faults = FaultOverrides::default();
        let mut from = None;
        for opt in parts {
            let (k, v) = opt
                .split_once('=')
                .ok_or_else(|| SpecError::BadOption(opt.to_string()))?;
            match k.trim() {
                "loss" => faults.loss = Some(parse_prob("loss", v.trim())?),
                "dup" => faults.dup = Some(parse_prob("dup", v.trim())?),
                "corrupt" => faults.corrupt = Some(parse_prob("corrupt", v.trim())?),
                "delay" => faults.delay = Some(parse_delay_ms(v.trim())?),
                "jitter" => faults.jitter = Some(parse_delay_ms(v.trim())?),
                "from" => from = Some(parse_addr(v.trim())?),
                _ => return Err(SpecError::BadOption(opt.to_string())),
            }
        }
        let kind = if let Some(a) = head.strip_prefix("udpout:") {
            EndpointKind::UdpOut {
                target: parse_addr(a)?,
                bind: from,
            }
        } else if let Some(a) = head.strip_prefix("udpin:") {
            EndpointKind::UdpIn {
                bind: parse_addr(a)?,
            }
        } else if let Some(a) = head.strip_prefix("tcpin:") {
            EndpointKind::TcpIn {
                bind: parse_addr(a)?,
            }
        } else if head == "serial-pty" {
            EndpointKind::SerialPty { symlink: None }
        } else if let Some(p) = head.strip_prefix("serial-pty:") {
            if p.is_empty() {
                return Err(SpecError::UnknownKind(s.to_string()));
            }
            EndpointKind::SerialPty {
                symlink: Some(PathBuf::from(p)),
            }
        } else {
            return Err(SpecError::UnknownKind(s.to_string()));
        };
        if from.is_some() && !matches!(kind, EndpointKind::UdpOut { .. }) {
            return Err(SpecError::BadOption("from= (only for udpout)".to_string()));
        }
        Ok(EndpointSpec {
            kind,
            faults,
            signing: None,
        })
    }
}

/// Where an open link actually is (after port 0 was resolved and the pty opened).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkAddr {
    UdpOut {
        local: SocketAddr,
        target: SocketAddr,
    },
    UdpIn {
        local: SocketAddr,
    },
    TcpIn {
        local: SocketAddr,
    },
    Pty {
        path: PathBuf,
        symlink: Option<PathBuf>,
    },
}

impl fmt::Display for LinkAddr {
    /// The readiness-line wording: `listening tcp 127.0.0.1:5760`, `sending udp 127.0.0.1:14540
    /// from 127.0.0.1:14580`, `listening udp 127.0.0.1:9000`, `serial-pty: /dev/pts/3`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkAddr::UdpOut { local, target } => write!(f, "sending udp {target} from {local}"),
            LinkAddr::UdpIn { local } => write!(f, "listening udp {local}"),
            LinkAddr::TcpIn { local } => write!(f, "listening tcp {local}"),
            LinkAddr::Pty { path, symlink } => {
                write!(f, "serial-pty: {}", path.display())?;
                if let Some(s) = symlink {
                    write!(f, " symlink {}", s.display())?;
                }
                Ok(())
            }
        }
    }
}

/// The fleet's handle on one running link.
#[derive(Debug)]
pub struct LinkHandle {
    id: LinkId,
    addr: LinkAddr,
    counters: Arc<LinkCounters>,
    cut: Arc<AtomicBool>,
    tx: mpsc::Sender<OutFrame>,
    task: tokio::task::JoinHandle<()>,
}

impl LinkHandle {
    pub fn id(&self) -> LinkId {
        self.id
    }

    pub fn addr(&self) -> &LinkAddr {
        &self.addr
    }

    /// The bound socket address (None for a pty).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.addr {
            LinkAddr::UdpOut { local, .. }
            | LinkAddr::UdpIn { local }
            | LinkAddr::TcpIn { local } => Some(*local),
            LinkAddr::Pty { .. } => None,
        }
    }

    /// Queue a frame; a full queue or a finished task drops it (counted).
    pub fn send(&self, frame: OutFrame) {
        // A cut loses what the vehicle sends while it lasts, in simulated time: checked here,
        // not only when the link task gets to the frame (in lockstep it may run far behind).
        // SETUP_SIGNING is no frame on the wire but the key for every link: it always goes.
        let key = matches!(frame.msg, MavMessage::SETUP_SIGNING(_));
        if (self.is_cut() && !key) || self.tx.try_send(frame).is_err() {
            self.counters.add_dropped(1);
        }
    }

    /// Cut (true) or restore (false) the link.
    pub fn set_cut(&self, cut: bool) {
        self.cut.store(cut, Ordering::Relaxed);
        info!(link = self.id.0, cut, "link state changed");
    }

    pub fn is_cut(&self) -> bool {
        self.cut.load(Ordering::Relaxed)
    }

    pub fn counters(&self) -> CounterSnapshot {
        self.counters.snapshot()
    }

    /// Stop the link task and remove a pty symlink it made.
    pub fn close(&self) {
        self.task.abort();
        if let LinkAddr::Pty {
            symlink: Some(s), ..
        } = &self.addr
        {
            if std::fs::symlink_metadata(s).is_ok_and(|m| m.file_type().is_symlink()) {
                let _ = std::fs::remove_file(s);
            }
        }
    }
}

/// Open an endpoint and start its task. Frames it receives go to `inbound`; `seed` seeds its
/// fault-injection RNG (mixed with the link id so links draw independently).
pub async fn open(
    id: LinkId,
    spec: &EndpointSpec,
    faults: FaultConfig,
    seed: u64,
    inbound: mpsc::Sender<Inbound>,
) -> Result<LinkHandle, LinkError> {
    let counters = Arc::new(LinkCounters::default());
    let cut = Arc::new(AtomicBool::new(false));
    let (tx, rx) = mpsc::channel(TX_QUEUE);
    let signing = spec.signing.clone().unwrap_or_default();
    let core = Core {
        id,
        counters: counters.clone(),
        cut: cut.clone(),
        faults: Faults::new(faults, seed, id),
        encoder: Encoder::with_signing(signing.clone()),
        signing,
        inbound,
        tx_delayed: VecDeque::new(),
        rx_delayed: VecDeque::new(),
    };
    let (addr, task) = match &spec.kind {
        EndpointKind::UdpOut { target, bind } => {
            let bind_addr = bind.unwrap_or_else(|| {
                if target.is_ipv4() {
                    SocketAddr::from(([127, 0, 0, 1], 0))
                } else {
                    SocketAddr::from((std::net::Ipv6Addr::LOCALHOST, 0))
                }
            });
            let sock = bind_udp(bind_addr).await?;
            let local = sock.local_addr().map_err(|e| LinkError::Bind {
                addr: bind_addr,
                source: e,
            })?;
            let peers = Peers::new(Some(*target));
            let t = tokio::spawn(run(core, Udp::new(sock, peers), rx));
            (
                LinkAddr::UdpOut {
                    local,
                    target: *target,
                },
                t,
            )
        }
        EndpointKind::UdpIn { bind } => {
            let sock = bind_udp(*bind).await?;
            let local = sock.local_addr().map_err(|e| LinkError::Bind {
                addr: *bind,
                source: e,
            })?;
            let t = tokio::spawn(run(core, Udp::new(sock, Peers::new(None)), rx));
            (LinkAddr::UdpIn { local }, t)
        }
        EndpointKind::TcpIn { bind } => {
            let listener = TcpListener::bind(bind).await.map_err(|e| LinkError::Bind {
                addr: *bind,
                source: e,
            })?;
            let local = listener.local_addr().map_err(|e| LinkError::Bind {
                addr: *bind,
                source: e,
            })?;
            let t = tokio::spawn(run(core, Tcp::new(listener), rx));
            (LinkAddr::TcpIn { local }, t)
        }
        EndpointKind::SerialPty { symlink } => {
            let pty = pty::Pty::open()?;
            let path = pty.slave_path().to_path_buf();
            let link = pty::PtyLink::new(pty)?;
            if let Some(s) = symlink {
                make_symlink(&path, s)?;
            }
            let t = tokio::spawn(run(core, link, rx));
            (
                LinkAddr::Pty {
                    path,
                    symlink: symlink.clone(),
                },
                t,
            )
        }
    };
    Ok(LinkHandle {
        id,
        addr,
        counters,
        cut,
        tx,
        task,
    })
}

async fn bind_udp(addr: SocketAddr) -> Result<UdpSocket, LinkError> {
    UdpSocket::bind(addr)
        .await
        .map_err(|e| LinkError::Bind { addr, source: e })
}

fn make_symlink(target: &Path, link: &Path) -> Result<(), LinkError> {
    let err = |reason: String| LinkError::Symlink {
        path: link.to_path_buf(),
        reason,
    };
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::remove_file(link).map_err(|e| err(e.to_string()))?
        }
        Ok(_) => return Err(err("a file that is not a symlink is in the way".into())),
        Err(_) => {}
    }
    std::os::unix::fs::symlink(target, link).map_err(|e| err(e.to_string()))
}

/// Encoded frames ready for the transport; `ends` marks frame boundaries in `bytes`.
#[derive(Debug, Default)]
struct Batch {
    bytes: Vec<u8>,
    ends: Vec<usize>,
}

impl Batch {
    fn frames(&self) -> usize {
        self.ends.len()
    }

    /// Whole frames grouped into chunks of at most `max` bytes (one frame may exceed it).
    fn chunks(&self, max: usize) -> Vec<&[u8]> {
        let mut out = Vec::new();
        let mut start = 0;
        let mut last = 0;
        for &end in &self.ends {
            if end - start > max && last > start {
                out.push(&self.bytes[start..last]);
                start = last;
            }
            last = end;
        }
        if last > start {
            out.push(&self.bytes[start..last]);
        }
        out
    }
}

/// What every transport shares: counters, cut flag, faults, encoder, delivery.
struct Core {
    id: LinkId,
    counters: Arc<LinkCounters>,
    cut: Arc<AtomicBool>,
    faults: Faults,
    encoder: Encoder,
    signing: Arc<SimSigning>,
    inbound: mpsc::Sender<Inbound>,
    tx_delayed: VecDeque<(Instant, Batch)>,
    rx_delayed: VecDeque<(Instant, Inbound)>,
}

impl Core {
    fn is_cut(&self) -> bool {
        self.cut.load(Ordering::Relaxed)
    }

    /// Decode received bytes and deliver (or delay, or drop) what they hold.
    fn on_rx(&mut self, decoder: &mut Decoder, bytes: &[u8], datagram: bool) {
        decoder.push(bytes, &self.counters);
        while let Some(frame) = decoder.next_frame_signed(&self.counters, Some(&self.signing)) {
            self.on_frame(frame);
        }
        if datagram {
            decoder.discard_partial(&self.counters);
        }
    }

    fn on_frame(&mut self, frame: Frame) {
        if self.is_cut() || self.faults.lose() {
            self.counters.add_dropped(1);
            return;
        }
        let sysid = u8::try_from(frame.header.system_id).unwrap_or(u8::MAX);
        let inb = Inbound {
            link: self.id,
            sender: (sysid, frame.header.component_id),
            msg: frame.msg,
        };
        let copies = if self.faults.dup() { 2 } else { 1 };
        for _ in 0..copies {
            if self.faults.cfg.delays() {
                let due = due_after(&self.rx_delayed, self.faults.latency());
                self.rx_delayed.push_back((due, inb.clone()));
            } else {
                self.deliver(inb.clone());
            }
        }
    }

    fn deliver(&self, inb: Inbound) {
        if self.inbound.try_send(inb).is_err() {
            self.counters.add_dropped(1);
        }
    }

    /// Encode queued frames, applying loss, corruption and duplication. Returns the batch to
    /// write now (None if empty or delayed).
    fn encode(&mut self, frames: &mut Vec<OutFrame>) -> Option<Batch> {
        let mut batch = Batch::default();
        let cut = self.is_cut();
        for f in frames.drain(..) {
            if let MavMessage::SETUP_SIGNING(d) = &f.msg {
                // The vehicle accepted a SETUP_SIGNING (protocol checks it is disarmed): its
                // key takes effect here, on every link, and is never transmitted.
                info!(link = self.id.0, "signing key set up by SETUP_SIGNING");
                self.signing.setup(d.secret_key, d.initial_timestamp);
                continue;
            }
            if cut || self.faults.lose() {
                self.counters.add_dropped(1);
                continue;
            }
            let start = batch.bytes.len();
            self.encoder
                .encode(f.sysid, f.compid, &f.msg, &mut batch.bytes);
            let end = batch.bytes.len();
            self.faults.corrupt(&mut batch.bytes[start..end]);
            batch.ends.push(end);
            if self.faults.dup() {
                batch.bytes.extend_from_within(start..end);
                batch.ends.push(batch.bytes.len());
            }
        }
        if batch.ends.is_empty() {
            return None;
        }
        if self.faults.cfg.delays() {
            let due = due_after(&self.tx_delayed, self.faults.latency());
            self.tx_delayed.push_back((due, batch));
            None
        } else {
            Some(batch)
        }
    }

    /// When the next delayed item falls due.
    fn next_due(&self) -> Option<Instant> {
        let a = self.tx_delayed.front().map(|x| x.0);
        let b = self.rx_delayed.front().map(|x| x.0);
        match (a, b) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Deliver due received frames; return due batches to send.
    fn take_due(&mut self) -> Vec<Batch> {
        let now = Instant::now();
        while self.rx_delayed.front().is_some_and(|x| x.0 <= now) {
            if let Some((_, inb)) = self.rx_delayed.pop_front() {
                if self.is_cut() {
                    self.counters.add_dropped(1);
                } else {
                    self.deliver(inb);
                }
            }
        }
        let mut out = Vec::new();
        while self.tx_delayed.front().is_some_and(|x| x.0 <= now) {
            if let Some((_, b)) = self.tx_delayed.pop_front() {
                if self.is_cut() {
                    self.counters.add_dropped(b.frames());
                } else {
                    out.push(b);
                }
            }
        }
        out
    }
}

/// When an item delayed by `latency` now falls due: never before the one queued ahead of it,
/// so that jitter keeps the order of the frames.
fn due_after<T>(queue: &VecDeque<(Instant, T)>, latency: Duration) -> Instant {
    let due = Instant::now() + latency;
    queue.back().map_or(due, |(last, _)| due.max(*last))
}

async fn sleep_until_opt(t: Option<Instant>) {
    match t {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}

/// UDP peers: the fixed target (udpout) and the addresses heard from, most recent last.
struct Peers {
    fixed: Option<SocketAddr>,
    learned: Vec<SocketAddr>,
}

impl Peers {
    fn new(fixed: Option<SocketAddr>) -> Peers {
        Peers {
            fixed,
            learned: Vec::new(),
        }
    }

    fn learn(&mut self, from: SocketAddr) {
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

    fn all(&self) -> impl Iterator<Item = &SocketAddr> {
        self.fixed.iter().chain(self.learned.iter())
    }
}

/// One transport's side of a link task: its own input events and how a batch leaves. The
/// shared loop ([`run`]) owns the outgoing queue, the fault delays and the counters' policy, so
/// UDP, TCP and the pty differ only here.
trait Transport {
    /// Waits for the transport's next input (a datagram, a TCP client's bytes or arrival, pty
    /// readiness) and handles it; received bytes go to [`Core::on_rx`]. Must be cancel-safe:
    /// the loop drops it whenever a frame to send or a delayed item comes first.
    async fn event(&mut self, core: &mut Core);

    /// Hands one batch to the transport and counts it sent or dropped.
    async fn send(&mut self, core: &mut Core, batch: Batch);
}

/// The link task: input events, frames to send and due delayed items, until the fleet drops
/// its sender.
async fn run(mut core: Core, mut transport: impl Transport, mut rx: mpsc::Receiver<OutFrame>) {
    let mut pending = Vec::with_capacity(256);
    loop {
        let due = core.next_due();
        let ready: Vec<Batch> = tokio::select! {
            () = transport.event(&mut core) => Vec::new(),
            n = rx.recv_many(&mut pending, 256) => {
                if n == 0 {
                    return;
                }
                core.encode(&mut pending).into_iter().collect()
            }
            _ = sleep_until_opt(due) => core.take_due(),
        };
        for batch in ready {
            transport.send(&mut core, batch).await;
        }
    }
}

/// A UDP socket with its peers (udpout's fixed target and whoever it heard from).
struct Udp {
    sock: UdpSocket,
    peers: Peers,
    buf: Vec<u8>,
    decoder: Decoder,
}

impl Udp {
    fn new(sock: UdpSocket, peers: Peers) -> Udp {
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

enum ClientEvent {
    Bytes(u64, Vec<u8>),
    Closed(u64),
}

struct Client {
    tx: mpsc::Sender<Arc<Vec<u8>>>,
    decoder: Decoder,
}

/// A TCP server: every accepted client gets a reader and a writer task of its own, and
/// everything sent goes to all of them.
struct Tcp {
    listener: TcpListener,
    ev_tx: mpsc::Sender<ClientEvent>,
    ev_rx: mpsc::Receiver<ClientEvent>,
    clients: HashMap<u64, Client>,
    next_client: u64,
}

impl Tcp {
    fn new(listener: TcpListener) -> Tcp {
        let (ev_tx, ev_rx) = mpsc::channel::<ClientEvent>(256);
        Tcp {
            listener,
            ev_tx,
            ev_rx,
            clients: HashMap::new(),
            next_client: 0,
        }
    }

    fn accepted(&mut self, core: &Core, stream: tokio::net::TcpStream, peer: SocketAddr) {
        let _ = stream.set_nodelay(true);
        let id = self.next_client;
        self.next_client += 1;
        info!(link = core.id.0, %peer, client = id, "tcp client connected");
        let (mut rd, mut wr) = stream.into_split();
        let (ctx, mut crx) = mpsc::channel::<Arc<Vec<u8>>>(CLIENT_QUEUE);
        let evs = self.ev_tx.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 16384];
            loop {
                match rd.read(&mut buf).await {
                    Ok(0) | Err(_) => break,
                    Ok(n) => {
                        if evs
                            .send(ClientEvent::Bytes(id, buf[..n].to_vec()))
                            .await
                            .is_err()
                        {
                            return;
                        }
                    }
                }
            }
            let _ = evs.send(ClientEvent::Closed(id)).await;
        });
        tokio::spawn(async move {
            while let Some(chunk) = crx.recv().await {
                if wr.write_all(&chunk).await.is_err() {
                    break;
                }
            }
        });
        self.clients.insert(
            id,
            Client {
                tx: ctx,
                decoder: Decoder::new(),
            },
        );
    }
}

impl Transport for Tcp {
    async fn event(&mut self, core: &mut Core) {
        tokio::select! {
            acc = self.listener.accept() => match acc {
                Ok((stream, peer)) => self.accepted(core, stream, peer),
                Err(e) => {
                    warn!(link = core.id.0, "tcp accept: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            },
            ev = self.ev_rx.recv() => match ev {
                Some(ClientEvent::Bytes(id, bytes)) => {
                    if let Some(c) = self.clients.get_mut(&id) {
                        core.on_rx(&mut c.decoder, &bytes, false);
                    }
                }
                Some(ClientEvent::Closed(id)) => {
                    info!(link = core.id.0, client = id, "tcp client disconnected");
                    self.clients.remove(&id);
                }
                // Never: `self` holds a sender.
                None => {}
            },
        }
    }

    async fn send(&mut self, core: &mut Core, batch: Batch) {
        if self.clients.is_empty() {
            core.counters.add_dropped(batch.frames());
            return;
        }
        let frames = batch.frames();
        let shared = Arc::new(batch.bytes);
        let mut delivered = false;
        self.clients
            .retain(|id, c| match c.tx.try_send(shared.clone()) {
                Ok(()) => {
                    delivered = true;
                    true
                }
                Err(mpsc::error::TrySendError::Full(_)) => {
                    debug!(client = id, "tcp client too slow, frames dropped");
                    true
                }
                Err(mpsc::error::TrySendError::Closed(_)) => false,
            });
        if delivered {
            core.counters.add_tx(frames, shared.len());
        } else {
            core.counters.add_dropped(frames);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse() {
        let s: EndpointSpec = "udpout:127.0.0.1:14540,from=127.0.0.1:14580"
            .parse()
            .unwrap();
        assert_eq!(
            s.kind,
            EndpointKind::UdpOut {
                target: "127.0.0.1:14540".parse().unwrap(),
                bind: Some("127.0.0.1:14580".parse().unwrap())
            }
        );
        let s: EndpointSpec = "tcpin:127.0.0.1:0,loss=0.5,delay=20".parse().unwrap();
        assert_eq!(s.faults.loss, Some(0.5));
        assert_eq!(s.faults.delay, Some(Duration::from_millis(20)));
        let s: EndpointSpec = "serial-pty:/tmp/x".parse().unwrap();
        assert_eq!(
            s.kind,
            EndpointKind::SerialPty {
                symlink: Some("/tmp/x".into())
            }
        );
        assert!(matches!(
            "udpin:localhost:9".parse::<EndpointSpec>().unwrap().kind,
            EndpointKind::UdpIn { .. }
        ));
    }

    #[test]
    fn bad_specs_are_clear_errors() {
        assert!(matches!(
            "tcp:127.0.0.1:1".parse::<EndpointSpec>(),
            Err(SpecError::UnknownKind(_))
        ));
        assert!(matches!(
            "tcpin:nowhere".parse::<EndpointSpec>(),
            Err(SpecError::BadAddress(_))
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,loss=2".parse::<EndpointSpec>(),
            Err(SpecError::BadProbability { .. })
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,delay=-1".parse::<EndpointSpec>(),
            Err(SpecError::BadDelay(_))
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,from=127.0.0.1:2".parse::<EndpointSpec>(),
            Err(SpecError::BadOption(_))
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,bogus".parse::<EndpointSpec>(),
            Err(SpecError::BadOption(_))
        ));
    }

    #[test]
    fn batch_chunks_keep_frames_whole() {
        let b = Batch {
            bytes: vec![0; 30],
            ends: vec![10, 20, 30],
        };
        let c = b.chunks(15);
        assert_eq!(
            c.iter().map(|c| c.len()).collect::<Vec<_>>(),
            vec![10, 10, 10]
        );
        let c = b.chunks(25);
        assert_eq!(c.iter().map(|c| c.len()).collect::<Vec<_>>(), vec![20, 10]);
        let c = b.chunks(5);
        assert_eq!(
            c.iter().map(|c| c.len()).collect::<Vec<_>>(),
            vec![10, 10, 10]
        );
    }

    #[test]
    fn overrides_fall_back_to_globals() {
        let g = FaultConfig {
            loss: 0.1,
            delay: Duration::from_millis(5),
            jitter: Duration::ZERO,
            dup: 0.2,
            corrupt: 0.3,
        };
        let o = FaultOverrides {
            loss: Some(1.0),
            ..Default::default()
        };
        let r = o.over(g);
        assert_eq!(r.loss, 1.0);
        assert_eq!(r.dup, 0.2);
        assert_eq!(r.delay, Duration::from_millis(5));
    }
}
