//! The daemon's MAVLink endpoints and the hub that routes between them.
//!
//! Each endpoint (`udpin:`, `udpout:`, `tcpin:`, `tcpout:`, `serial:`) is one tokio task that owns
//! its socket or port. Tasks talk over channels only: every received frame goes into one shared
//! queue read by the hub's routing task, which records it to the `.tlog` (if any), forwards it by
//! the MAVLink routing rules ([`router`]) and hands the daemon the frames addressed to it
//! (broadcasts and its own system/component). Outgoing frames reach a link through that link's
//! own bounded queue; a full queue drops the frame (and counts it) rather than stall a setpoint
//! stream behind a slow link.
//!
//! ```no_run
//! # async fn demo() -> Result<(), hyperpatrol::link::LinkError> {
//! use hyperpatrol::link::{parse_endpoint, Hub, HubConfig};
//! use hyperpatrol::mavio::SystemId;
//! let specs = [parse_endpoint("udpout:127.0.0.1:14550")?, parse_endpoint("tcpin:127.0.0.1:0")?];
//! let (hub, mut incoming) = Hub::open(HubConfig::new(SystemId(250)), &specs).await?;
//! let tx = hub.handle();
//! while let Some(rx) = incoming.recv().await {
//!     let h = rx.frame.header;
//!     println!("{} from {}/{} on {}", rx.frame.msg_id, h.system, h.component, rx.link);
//!     # let _ = &tx;
//! }
//! hub.shutdown().await;
//! # Ok(()) }
//! ```

pub mod router;
pub mod sequence;
mod serial;
pub mod signing;
mod stream;
mod tcp;
mod udp;

use std::collections::HashMap;
use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use thiserror::Error;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use crate::mavio::{
    encode_v2, ComponentId, DecodeCounts, Frame, FrameHeader, MavMessage, RawFrame, Signer,
    SigningSpec, SystemId, Target,
};
use crate::record::TlogSink;
pub use router::{Decision, Router};
mod endpoint;
mod stats;

pub use endpoint::*;
pub use stats::*;

/// A frame received on a link, as handed to the daemon.
#[derive(Debug, Clone)]
pub struct Received {
    /// The link it came in on.
    pub link: LinkId,
    /// The frame: header, parsed message (if known), exact bytes, whether it was signed
    /// (verified, if the link checks signatures).
    pub frame: Frame,
}

impl Received {
    /// Routing target from the message's target fields (broadcast if unparsed).
    pub fn target(&self) -> Target {
        self.frame.target()
    }
}

/// Hub settings. Build with [`HubConfig::new`] and adjust fields.
#[derive(Debug, Clone)]
pub struct HubConfig {
    /// The daemon's own system id.
    pub system: SystemId,
    /// The daemon's own component id (default 191, MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component: ComponentId,
    /// Deliver every frame to the daemon, not just broadcasts and frames addressed to it.
    pub promiscuous: bool,
    /// A udpin peer silent this long stops getting frames (default 10 s).
    pub udp_peer_timeout: Duration,
    /// First reconnect delay of tcpout/serial (default 100 ms), doubling up to `reconnect_max`.
    pub reconnect_min: Duration,
    /// Longest reconnect delay (default 2 s). They never give up.
    pub reconnect_max: Duration,
    /// Outgoing queue length per link and of the incoming queue (default 1024).
    pub queue_len: usize,
    /// Where to record all traffic (in, and the daemon's own out) as a `.tlog`.
    pub tlog: Option<TlogSink>,
    /// The vehicles the daemon drives ([`router::Router::watch`]).
    pub watched: Vec<SystemId>,
}

impl HubConfig {
    /// Defaults for a daemon with this system id and component 191.
    pub fn new(system: SystemId) -> Self {
        Self {
            system,
            component: ComponentId::ONBOARD_COMPUTER,
            promiscuous: false,
            udp_peer_timeout: Duration::from_secs(10),
            reconnect_min: Duration::from_millis(100),
            reconnect_max: Duration::from_secs(2),
            queue_len: 1024,
            tlog: None,
            watched: Vec::new(),
        }
    }
}

/// One opened link, as the hub reports it.
#[derive(Debug, Clone)]
pub struct LinkInfo {
    /// Its id.
    pub id: LinkId,
    /// What it was opened from.
    pub spec: EndpointSpec,
    /// The bound local address (udpin/udpout/tcpin; tells the OS-chosen port for port 0).
    pub local_addr: Option<SocketAddr>,
    /// Its live counters.
    pub stats: Arc<LinkStats>,
}

/// Where a message from the daemon goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// By the message's own target fields (broadcast if it has none).
    Auto,
    /// To wherever this target was seen, whatever the message's fields say.
    To(Target),
    /// Out of exactly this link.
    Link(LinkId),
    /// Out of every link.
    Broadcast,
}

/// Hub-wide counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HubStats {
    /// Frames received from all links.
    pub received: u64,
    /// Frame copies forwarded to other links.
    pub forwarded: u64,
    /// Frames handed to the daemon.
    pub delivered: u64,
    /// Frames for the daemon dropped because it did not keep up.
    pub local_drops: u64,
    /// Frames that claimed the daemon's own ids (echo loops, duplicate ids), dropped.
    pub echoes: u64,
    /// Frames the daemon sent (once per message, not per link).
    pub sent: u64,
}

#[derive(Debug, Default)]
struct HubCounters {
    received: AtomicU64,
    forwarded: AtomicU64,
    delivered: AtomicU64,
    local_drops: AtomicU64,
    echoes: AtomicU64,
    sent: AtomicU64,
}

struct LinkSlot {
    info: LinkInfo,
    tx: mpsc::Sender<RawFrame>,
}

struct HubInner {
    system: SystemId,
    component: ComponentId,
    promiscuous: bool,
    router: Mutex<Router>,
    links: Vec<LinkSlot>,
    seq: Mutex<HashMap<ComponentId, u8>>,
    counters: HubCounters,
    tlog: Option<TlogSink>,
}

impl HubInner {
    fn router(&self) -> MutexGuard<'_, Router> {
        // The router holds plain tables; a panic elsewhere cannot leave them half-updated
        // in a way that matters, so a poisoned lock is simply taken over.
        self.router.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn queue(&self, link: LinkId, raw: &RawFrame) -> bool {
        let Some(slot) = self.links.get(usize::from(link.0)) else {
            return false;
        };
        match slot.tx.try_send(raw.clone()) {
            Ok(()) => true,
            Err(_) => {
                slot.info.stats.dropped();
                false
            }
        }
    }
}

/// Cheap, cloneable handle for sending through a hub (give one to each vehicle task).
#[derive(Clone)]
pub struct HubHandle {
    inner: Arc<HubInner>,
}

impl fmt::Debug for HubHandle {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("HubHandle")
            .field("system", &self.inner.system)
            .field("component", &self.inner.component)
            .field("links", &self.inner.links.len())
            .finish()
    }
}

impl HubHandle {
    /// The daemon's own (system, component).
    pub fn own_ids(&self) -> (SystemId, ComponentId) {
        (self.inner.system, self.inner.component)
    }

    /// Sends from the daemon's component, routed by the message's target fields. Returns the
    /// number of links it was queued on.
    pub fn send(&self, msg: &MavMessage) -> Result<usize, LinkError> {
        self.send_with(self.inner.component, Route::Auto, msg)
    }

    /// Sends to wherever (system, component) was seen (component 0: any of the system's).
    pub fn send_to(
        &self,
        system: SystemId,
        component: ComponentId,
        msg: &MavMessage,
    ) -> Result<usize, LinkError> {
        let route = Route::To(Target::to(system, component));
        self.send_with(self.inner.component, route, msg)
    }

    /// Sends out of one given link.
    pub fn send_on(&self, link: LinkId, msg: &MavMessage) -> Result<usize, LinkError> {
        self.send_with(self.inner.component, Route::Link(link), msg)
    }

    /// Sends out of every link.
    pub fn broadcast(&self, msg: &MavMessage) -> Result<usize, LinkError> {
        self.send_with(self.inner.component, Route::Broadcast, msg)
    }

    /// The general form: sends as `from` (a component of the daemon's own system, each with
    /// its own sequence numbers), along `route`. The frame is MAVLink 2, signed per link where
    /// the link is configured to sign. Returns the number of links it was queued on;
    /// `NoRoute` if a targeted route has no link yet (nothing is sent then).
    pub fn send_with(
        &self,
        from: ComponentId,
        route: Route,
        msg: &MavMessage,
    ) -> Result<usize, LinkError> {
        let inner = &self.inner;
        let links = {
            let router = inner.router();
            match route {
                Route::Auto => router.destinations(Target::of(msg), None),
                Route::To(t) => router.destinations(t, None),
                Route::Broadcast => router.destinations(Target::Broadcast, None),
                Route::Link(l) => {
                    if usize::from(l.0) >= inner.links.len() {
                        return Err(LinkError::UnknownLink(l));
                    }
                    vec![l]
                }
            }
        };
        if links.is_empty() {
            let target = match route {
                Route::Auto => Target::of(msg),
                Route::To(t) => t,
                _ => Target::Broadcast,
            };
            match target {
                Target::System(system) => {
                    return Err(LinkError::NoRoute {
                        system,
                        component: ComponentId::ALL,
                    })
                }
                Target::Component(system, component) => {
                    return Err(LinkError::NoRoute { system, component })
                }
                Target::Broadcast => {}
            }
        }
        let sequence = {
            let mut seq = inner.seq.lock().unwrap_or_else(|p| p.into_inner());
            let s = seq.entry(from).or_insert(0);
            let now = *s;
            *s = s.wrapping_add(1);
            now
        };
        let header = FrameHeader {
            system: inner.system,
            component: from,
            sequence,
        };
        let raw = encode_v2(header, msg);
        if let Some(t) = &inner.tlog {
            t.record(&raw);
        }
        inner.counters.sent.fetch_add(1, Ordering::Relaxed);
        Ok(links.into_iter().filter(|&l| inner.queue(l, &raw)).count())
    }

    /// Queues prebuilt frame bytes out of one link unchanged (e.g. replaying a tlog).
    pub fn send_raw_on(&self, link: LinkId, raw: RawFrame) -> Result<bool, LinkError> {
        if usize::from(link.0) >= self.inner.links.len() {
            return Err(LinkError::UnknownLink(link));
        }
        Ok(self.inner.queue(link, &raw))
    }

    /// The opened links.
    pub fn links(&self) -> Vec<LinkInfo> {
        self.inner.links.iter().map(|s| s.info.clone()).collect()
    }

    /// Counters of one link.
    pub fn link_stats(&self, link: LinkId) -> Option<LinkStatsSnapshot> {
        self.inner
            .links
            .get(usize::from(link.0))
            .map(|s| s.info.stats.snapshot())
    }

    /// Hub-wide counters.
    pub fn stats(&self) -> HubStats {
        let c = &self.inner.counters;
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        HubStats {
            received: g(&c.received),
            forwarded: g(&c.forwarded),
            delivered: g(&c.delivered),
            local_drops: g(&c.local_drops),
            echoes: g(&c.echoes),
            sent: g(&c.sent),
        }
    }

    /// Every (system, component) seen so far and the links it was seen on.
    pub fn routes(&self) -> Vec<(SystemId, ComponentId, Vec<LinkId>)> {
        self.inner.router().known()
    }

    /// Frames of `system` received and lost on the way so far, from their sequence numbers
    /// (every link and component).
    pub fn sequence_counts(&self, system: SystemId) -> (u64, u64) {
        self.inner.router().sequence_counts(system)
    }

    /// Whether `system` has been seen on any link (i.e. targeted sends to it can go out).
    pub fn knows(&self, system: SystemId) -> bool {
        !self.inner.router().system_links(system).is_empty()
    }
}

/// What a link task needs: its identity, counters, the shared incoming queue, its signing.
#[derive(Clone)]
struct LinkCtx {
    id: LinkId,
    name: String,
    stats: Arc<LinkStats>,
    to_hub: mpsc::Sender<Received>,
    signer: Option<Arc<Signer>>,
    udp_peer_timeout: Duration,
    reconnect_min: Duration,
    reconnect_max: Duration,
    queue_len: usize,
    /// `,pack`: several frames to a datagram, at most this many bytes (UDP).
    pack: Option<usize>,
}

impl LinkCtx {
    /// Hands decoded frames to the hub; `false` once the hub is gone (the task should end).
    async fn deliver(&self, frames: Vec<Frame>) -> bool {
        for f in frames {
            if self
                .to_hub
                .send(Received {
                    link: self.id,
                    frame: f,
                })
                .await
                .is_err()
            {
                return false;
            }
        }
        true
    }

    /// Decodes bytes read from a stream (TCP, serial) and hands the frames to the hub;
    /// `false` once the hub is gone (the task should end).
    async fn receive_stream(&self, dec: &mut crate::mavio::FrameDecoder, bytes: &[u8]) -> bool {
        self.stats.received_bytes(bytes.len());
        dec.push(bytes);
        let mut frames = Vec::new();
        while let Some(f) = dec.next_frame() {
            frames.push(f);
        }
        self.stats.add_decode(&dec.take_counts());
        self.deliver(frames).await
    }

    /// Awaits `fut` (a reconnect delay, a connection attempt) while dropping, and counting,
    /// what is queued for the link: nobody may wait on a link that is down, and stale
    /// setpoints must not arrive in a burst later. `None` if the queue closed (the task
    /// should end).
    async fn dropping_until<F: std::future::Future>(
        &self,
        fut: F,
        out: &mut mpsc::Receiver<RawFrame>,
    ) -> Option<F::Output> {
        tokio::pin!(fut);
        loop {
            tokio::select! {
                r = &mut fut => return Some(r),
                f = out.recv() => match f {
                    None => return None,
                    Some(_) => self.stats.dropped(),
                },
            }
        }
    }

    /// Applies this link's outgoing signing policy to a frame.
    fn outgoing(&self, raw: RawFrame) -> RawFrame {
        match &self.signer {
            Some(s) if s.signs_outgoing() => s.sign(&raw).unwrap_or(raw),
            _ => raw,
        }
    }

    fn decoder(&self) -> crate::mavio::FrameDecoder {
        crate::mavio::FrameDecoder::with_signer(self.signer.clone())
    }
}

/// The running hub: owns the link tasks and the routing task. Dropping it stops them.
pub struct Hub {
    handle: HubHandle,
    tasks: Vec<JoinHandle<()>>,
}

impl fmt::Debug for Hub {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Hub").field("handle", &self.handle).finish()
    }
}

async fn resolve(addr: &str) -> Result<SocketAddr, LinkError> {
    let mut it = tokio::net::lookup_host(addr)
        .await
        .map_err(|source| LinkError::Resolve {
            addr: addr.to_string(),
            source,
        })?;
    it.next().ok_or_else(|| LinkError::Resolve {
        addr: addr.to_string(),
        source: std::io::Error::new(std::io::ErrorKind::NotFound, "no address"),
    })
}

impl Hub {
    /// Opens every endpoint (binding sockets and opening ports now, so configuration errors
    /// surface here) and starts routing. Returns the hub and the daemon's incoming frames:
    /// broadcasts and frames addressed to the daemon's own ids (all frames if promiscuous).
    pub async fn open(
        config: HubConfig,
        endpoints: &[EndpointSpec],
    ) -> Result<(Hub, mpsc::Receiver<Received>), LinkError> {
        let queue_len = config.queue_len.max(1);
        let (to_hub, from_links) = mpsc::channel::<Received>(queue_len);
        let (local_tx, local_rx) = mpsc::channel::<Received>(queue_len);
        let mut router = Router::new(config.system, config.component);
        for system in &config.watched {
            router.watch(*system);
        }
        let mut slots = Vec::new();
        let mut tasks: Vec<JoinHandle<()>> = Vec::new();
        for (i, spec) in endpoints.iter().enumerate() {
            let id = LinkId(u16::try_from(i).map_err(|_| LinkError::BadEndpoint {
                spec: spec.to_string(),
                reason: "more than 65535 endpoints".into(),
            })?);
            let stats = Arc::new(LinkStats::default());
            let ctx = LinkCtx {
                id,
                name: spec.to_string(),
                stats: stats.clone(),
                to_hub: to_hub.clone(),
                signer: spec.signing.as_ref().map(|s| Arc::new(Signer::new(s))),
                udp_peer_timeout: config.udp_peer_timeout,
                reconnect_min: config.reconnect_min,
                reconnect_max: config.reconnect_max.max(config.reconnect_min),
                queue_len,
                pack: spec.pack,
            };
            let (tx, rx) = mpsc::channel::<RawFrame>(queue_len);
            let (local_addr, task) = match &spec.endpoint {
                Endpoint::UdpIn(a) => {
                    let addr = resolve(a).await?;
                    let sock = udp::bind(addr).await?;
                    let local = sock.local_addr().ok();
                    (local, tokio::spawn(udp::run(ctx, sock, rx, None)))
                }
                Endpoint::UdpOut(a) => {
                    let addr = resolve(a).await?;
                    let sock = udp::bind(udp::ephemeral_for(addr)).await?;
                    let local = sock.local_addr().ok();
                    (local, tokio::spawn(udp::run(ctx, sock, rx, Some(addr))))
                }
                Endpoint::TcpIn(a) => {
                    let addr = resolve(a).await?;
                    let listener = tokio::net::TcpListener::bind(addr)
                        .await
                        .map_err(|source| LinkError::Bind { addr, source })?;
                    let local = listener.local_addr().ok();
                    (local, tokio::spawn(tcp::run_server(ctx, listener, rx)))
                }
                Endpoint::TcpOut(a) => {
                    let addr = resolve(a).await?;
                    (None, tokio::spawn(tcp::run_client(ctx, addr, rx)))
                }
                Endpoint::Serial { path, baud } => {
                    let port = serial::open(path.clone(), *baud).await?;
                    let task = tokio::spawn(serial::run(ctx, path.clone(), *baud, port, rx));
                    (None, task)
                }
            };
            let signing = match &spec.signing {
                None => "off",
                Some(s) if s.allow_unsigned => "signs, accepts unsigned",
                Some(_) => "signs, requires signatures",
            };
            tracing::info!(link = %id, endpoint = %spec, local = ?local_addr, signing, "link open");
            tasks.push(task);
            router.add_link(id);
            slots.push(LinkSlot {
                info: LinkInfo {
                    id,
                    spec: spec.clone(),
                    local_addr,
                    stats,
                },
                tx,
            });
        }
        drop(to_hub);
        let inner = Arc::new(HubInner {
            system: config.system,
            component: config.component,
            promiscuous: config.promiscuous,
            router: Mutex::new(router),
            links: slots,
            seq: Mutex::new(HashMap::new()),
            counters: HubCounters::default(),
            tlog: config.tlog,
        });
        if endpoints.iter().any(|e| e.signing.is_some()) {
            tasks.push(tokio::spawn(signing::report_refused(inner.clone())));
        }
        tasks.push(tokio::spawn(route_loop(
            inner.clone(),
            from_links,
            local_tx,
        )));
        let hub = Hub {
            handle: HubHandle { inner },
            tasks,
        };
        Ok((hub, local_rx))
    }

    /// A handle for sending (clone it freely).
    pub fn handle(&self) -> HubHandle {
        self.handle.clone()
    }

    /// The opened links, in the order given.
    pub fn links(&self) -> Vec<LinkInfo> {
        self.handle.links()
    }

    /// The bound local address of a link (for port 0 endpoints).
    pub fn local_addr(&self, link: LinkId) -> Option<SocketAddr> {
        self.handle
            .inner
            .links
            .get(usize::from(link.0))
            .and_then(|s| s.info.local_addr)
    }

    /// Stops every task and waits until their sockets are closed.
    pub async fn shutdown(mut self) {
        for t in &self.tasks {
            t.abort();
        }
        for t in self.tasks.drain(..) {
            let _ = t.await;
        }
    }
}

impl Drop for Hub {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// The routing task: records, forwards and delivers every received frame, in arrival order.
async fn route_loop(
    inner: Arc<HubInner>,
    mut from_links: mpsc::Receiver<Received>,
    local: mpsc::Sender<Received>,
) {
    let c = &inner.counters;
    while let Some(rx) = from_links.recv().await {
        c.received.fetch_add(1, Ordering::Relaxed);
        if let Some(t) = &inner.tlog {
            t.record(&rx.frame.raw);
        }
        let decision = inner
            .router()
            .incoming(rx.link, &rx.frame.header, rx.target());
        if decision.echo {
            c.echoes.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        for l in &decision.forward {
            if inner.queue(*l, &rx.frame.raw) {
                c.forwarded.fetch_add(1, Ordering::Relaxed);
            }
        }
        if decision.local || inner.promiscuous {
            match local.try_send(rx) {
                Ok(()) => {
                    c.delivered.fetch_add(1, Ordering::Relaxed);
                }
                // A driven vehicle's telemetry is never dropped (a lost heartbeat would fake a
                // lost link): wait for room. Anything else is dropped and counted.
                Err(mpsc::error::TrySendError::Full(rx))
                    if inner.router().is_watched(rx.frame.header.system) =>
                {
                    if local.send(rx).await.is_ok() {
                        c.delivered.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(mpsc::error::TrySendError::Full(_)) => {
                    c.local_drops.fetch_add(1, Ordering::Relaxed);
                }
                // Nobody listens locally any more: keep routing for the others.
                Err(mpsc::error::TrySendError::Closed(_)) => {}
            }
        }
    }
}

/// Logs a link's state only when it changes (so a dead peer does not flood the log).
#[derive(Debug, Default)]
struct StateLog {
    last: Option<String>,
}

impl StateLog {
    fn ok(&mut self, name: &str, what: &str) {
        if self.last.as_deref() != Some(what) {
            tracing::info!(link = %name, "{what}");
            self.last = Some(what.to_string());
        }
    }

    fn err(&mut self, name: &str, what: &str, err: &dyn fmt::Display) {
        if self.last.as_deref() != Some(what) {
            tracing::warn!(link = %name, error = %err, "{what}");
            self.last = Some(what.to_string());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_good_specs() {
        let s = parse_endpoint("udpin:0.0.0.0:14550").expect("valid");
        assert_eq!(s.endpoint, Endpoint::UdpIn("0.0.0.0:14550".into()));
        assert_eq!(s.to_string(), "udpin:0.0.0.0:14550");
        let s = parse_endpoint("tcpout:localhost:5760").expect("valid");
        assert_eq!(s.endpoint, Endpoint::TcpOut("localhost:5760".into()));
        let s = parse_endpoint("udpin:[::1]:0").expect("valid");
        assert_eq!(s.endpoint, Endpoint::UdpIn("[::1]:0".into()));
        let s: EndpointSpec = "serial:/dev/ttyACM0:921600".parse().expect("valid");
        assert_eq!(
            s.endpoint,
            Endpoint::Serial {
                path: "/dev/ttyACM0".into(),
                baud: 921_600
            }
        );
        assert_eq!(s.pack, None);
        let s = parse_endpoint("udpout:127.0.0.1:14550,pack").expect("valid");
        assert_eq!(s.pack, Some(endpoint::PACK_DEFAULT));
        let s = parse_endpoint("udpin:0.0.0.0:14550,unsigned,pack=600").expect("valid");
        assert_eq!((s.pack, s.allow_unsigned), (Some(600), true));
    }

    #[test]
    fn rejects_bad_specs_with_reasons() {
        for (text, needle) in [
            ("udpin", "KIND:ADDRESS"),
            ("bogus:1.2.3.4:5", "unknown kind"),
            ("udpin:1.2.3.4", "HOST:PORT"),
            ("udpin:1.2.3.4:99999", "port"),
            ("tcpout::5760", "missing host"),
            ("udpout:127.0.0.1:0", "port 0"),
            ("udpin:::1:5", "brackets"),
            ("serial:/dev/ttyS0:fast", "baud"),
            ("serial:/dev/ttyS0:0", "baud"),
            ("serial::57600", "path"),
            ("udpout:127.0.0.1:14550,pack=100", "datagram size"),
            ("udpout:127.0.0.1:14550,pack=70000", "datagram size"),
            ("udpout:127.0.0.1:14550,pack=big", "datagram size"),
            ("tcpout:127.0.0.1:5760,pack", "UDP links"),
            ("udpout:127.0.0.1:14550,packed", "unknown option"),
        ] {
            match parse_endpoint(text) {
                Err(LinkError::BadEndpoint { spec, reason }) => {
                    assert_eq!(spec, text);
                    assert!(reason.contains(needle), "{text}: {reason}");
                }
                other => panic!("{text}: expected BadEndpoint, got {other:?}"),
            }
        }
    }
}
