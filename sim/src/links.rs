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

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::mpsc;
use tracing::info;

use crate::mavio::{CounterSnapshot, Encoder, LinkCounters, MavMessage};
use crate::protocol::LinkId;

mod backlog;
mod core;
mod faults;
mod pty;
mod spec;
mod tcp;
mod udp;

use self::core::{sleep_until_opt, Batch, Core};
use backlog::Backlog;
pub use backlog::IDLE_RELEASE;
use faults::Faults;
pub use faults::{parse_delay_ms, FaultConfig, FaultOverrides};
pub use spec::{EndpointKind, EndpointSpec, LinkAddr, LinkError, SpecError};
use tcp::Tcp;
use udp::{Peers, Udp};

/// Outgoing frames waiting per link before new ones are dropped (a dead or slow peer must not
/// stall the simulation).
const TX_QUEUE: usize = 4096;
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
    /// Simulated time it was sent at, µs (what `--speedup 0` paces its clients on).
    pub t_us: u64,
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
    /// What its TCP clients or UDP peers have not read yet (None for a pty, which cannot say).
    backlog: Option<Arc<Backlog>>,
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

    /// Simulated time (µs) of the oldest frame one of its TCP clients or UDP peers has not
    /// read yet, if any is behind and still reading (see [`IDLE_RELEASE`]). `measure` asks the
    /// kernel; otherwise the last measurement answers, which can only be older than the truth.
    pub fn oldest_unread_us(&self, measure: bool) -> Option<u64> {
        self.backlog.as_ref()?.oldest_unread_us(measure)
    }

    /// Whether the link keeps count of what its clients have not read (`--speedup 0` only).
    pub fn set_paced(&self, on: bool) {
        if let Some(b) = &self.backlog {
            b.enable(on);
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
    let mut backlog = None;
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
            let b = Arc::new(Backlog::default());
            backlog = Some(b.clone());
            let t = tokio::spawn(run(core, Udp::new(sock, local, peers, b), rx));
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
            let b = Arc::new(Backlog::default());
            backlog = Some(b.clone());
            let t = tokio::spawn(run(core, Udp::new(sock, local, Peers::new(None), b), rx));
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
            let b = Arc::new(Backlog::default());
            backlog = Some(b.clone());
            let t = tokio::spawn(run(core, Tcp::new(listener, b), rx));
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
        backlog,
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
