//! The live web view (`run --web ADDR:PORT`): a page served by the daemon itself, on a thread
//! of its own, showing where each vehicle is and is meant to be, and taking the operator's
//! controls through the MAVLink command path.
//!
//! Isolation from the fleet loop is the point of the design: the loop hands over a copy of
//! its view at most every [`FRAME_EVERY`] on a watch channel (lossy, latest wins) and reads
//! controls from a bounded queue; everything else (history, JSON, HTTP, slow or stuck
//! browsers, floods of requests) happens on the web thread's own runtime.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot, watch};

mod args;
mod commands;
mod frame;
mod http;

pub use args::WebArgs;
/// The page's drawing code, which `report --html` inlines too.
pub const DRAW_JS: &str = http::DRAW_JS;
pub use commands::{Answer, CommandIo, Control, WebCommand, WEB_COMPONENT};
pub use frame::{
    arr, closest_pair, cm, Closest, KeepoutOutline, LinkCounters, LiveFrame, PlanLookup,
    RecordedVehicle, Scene, SequenceLookup, Snapshots,
};

use crate::mission::Mission;
use crate::vehicle::SystemId;

/// The fleet loop hands the web thread its view at most this often.
pub const FRAME_EVERY: Duration = Duration::from_millis(100);
/// Snapshots are sent to the pages this often (5 Hz).
pub const SNAPSHOT_EVERY: Duration = Duration::from_millis(200);
/// Controls queued for the fleet loop at most.
const COMMAND_QUEUE: usize = 8;
/// Points of the contour polyline drawn.
const CONTOUR_POINTS: usize = 240;

/// Errors of the live view.
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    /// `--web` did not parse.
    #[error("--web {given}: not ADDR:PORT (e.g. 127.0.0.1:8080): {reason}")]
    Address {
        /// What was given.
        given: String,
        /// Why it is not an address.
        reason: String,
    },
    /// A non-loopback address without a token file.
    #[error(
        "--web {0}: serving beyond this machine needs --web-token-file FILE (an owner-only file \
         with the token): a token printed at start is readable by whoever sees the console"
    )]
    NeedsTokenFile(SocketAddr),
    /// The token file cannot be used.
    #[error("--web-token-file: {0}")]
    TokenFile(String),
    /// The address could not be bound.
    #[error("--web {addr}: cannot listen: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The web thread could not be started.
    #[error("web view: {0}")]
    Start(String),
}

/// What `--web` and `--web-token-file` ask for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WebOptions {
    /// Where to listen.
    pub addr: SocketAddr,
    /// The token's file (owner-only); without it a token is made up and printed.
    pub token_file: Option<PathBuf>,
}

impl WebOptions {
    /// Parses `--web ADDR:PORT`; a non-loopback address is refused without a token file.
    pub fn parse(addr: &str, token_file: Option<&Path>) -> Result<Self, WebError> {
        let parsed: SocketAddr =
            addr.parse()
                .map_err(|e: std::net::AddrParseError| WebError::Address {
                    given: addr.to_string(),
                    reason: e.to_string(),
                })?;
        if !parsed.ip().is_loopback() && token_file.is_none() {
            return Err(WebError::NeedsTokenFile(parsed));
        }
        Ok(Self {
            addr: parsed,
            token_file: token_file.map(Path::to_path_buf),
        })
    }
}

/// The secret a control must carry. Never printed by `Debug`, never logged.
pub struct Token {
    secret: String,
    /// Whether it was made up here (and is to be shown to the operator once).
    generated: bool,
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(<redacted>)")
    }
}

impl Token {
    /// The token of `file` (owner-only, not blank), or a new random one.
    pub fn load(file: Option<&Path>) -> Result<Self, WebError> {
        match file {
            Some(p) => {
                let text = mavframe::read_secret_file(p)
                    .map_err(|e| WebError::TokenFile(e.to_string()))?;
                let secret = text.trim().to_string();
                if secret.is_empty() {
                    return Err(WebError::TokenFile(format!("{} is blank", p.display())));
                }
                Ok(Self {
                    secret,
                    generated: false,
                })
            }
            None => {
                use rand::RngCore;
                let mut bytes = [0u8; 16];
                rand::rngs::OsRng.fill_bytes(&mut bytes);
                let secret = bytes.iter().map(|b| format!("{b:02x}")).collect();
                Ok(Self {
                    secret,
                    generated: true,
                })
            }
        }
    }

    /// Whether it was made up here: then the operator must be shown it once, at start.
    pub fn generated(&self) -> bool {
        self.generated
    }

    /// The secret, for the one line at start that shows the operator a made-up token.
    pub fn reveal(&self) -> &str {
        &self.secret
    }

    /// A token with this secret (tests).
    pub fn from_secret(secret: &str) -> Self {
        Self {
            secret: secret.to_string(),
            generated: false,
        }
    }

    /// Whether `given` is the token, compared in time independent of where they differ.
    pub fn matches(&self, given: &str) -> bool {
        let (a, b) = (self.secret.as_bytes(), given.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }
}

/// The mission's geometry for the page.
pub fn scene(m: &Mission) -> Scene {
    use frame::arr;
    Scene {
        mission: m.name.clone(),
        min_separation: m.safety.min_separation,
        contour: m
            .contour
            .polyline(CONTOUR_POINTS)
            .map(|p| p.iter().map(arr).collect())
            .unwrap_or_default(),
        stations: m
            .contour
            .stations(m.steps)
            .map(|s| s.iter().map(|s| arr(&s.position)).collect())
            .unwrap_or_default(),
        keepouts: m.keepouts.iter().map(KeepoutOutline::of).collect(),
    }
}

/// The running view: stops its thread when dropped.
pub struct WebServer {
    addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl std::fmt::Debug for WebServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebServer")
            .field("addr", &self.addr)
            .finish()
    }
}

impl WebServer {
    /// The address it listens on (the OS's port for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for WebServer {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What [`start`] serves.
pub struct Served {
    /// The mission's geometry.
    pub scene: Scene,
    /// The vehicles' plans.
    pub plans: PlanLookup,
    /// This daemon's system id.
    pub daemon: SystemId,
    /// The vehicles flown here.
    pub vehicles: Vec<u8>,
    /// The links, with their counters.
    pub links: Vec<LinkCounters>,
    /// Each vehicle's frames received and lost.
    pub sequences: SequenceLookup,
}

/// The live view's side of the fleet loop: where its frames and controls go.
pub struct WebLink {
    /// Frames for the web thread.
    pub frames: watch::Sender<Option<Arc<LiveFrame>>>,
    /// Controls from the page.
    pub commands: mpsc::Receiver<WebCommand>,
}

/// Binds `opts.addr` and starts the web thread; returns the server, the fleet loop's side of
/// it and the token (to print once, if made up here).
pub fn start(
    opts: &WebOptions,
    served: Served,
) -> Result<(WebServer, WebLink, Arc<Token>), WebError> {
    let token = Arc::new(Token::load(opts.token_file.as_deref())?);
    let listener = std::net::TcpListener::bind(opts.addr).map_err(|source| WebError::Bind {
        addr: opts.addr,
        source,
    })?;
    let addr = listener.local_addr().map_err(|source| WebError::Bind {
        addr: opts.addr,
        source,
    })?;
    listener
        .set_nonblocking(true)
        .map_err(|e| WebError::Start(e.to_string()))?;
    let (cmd_tx, cmd_rx) = mpsc::channel(COMMAND_QUEUE);
    let (frames_tx, frames) = watch::channel(None::<Arc<LiveFrame>>);
    let (stop_tx, stop_rx) = oneshot::channel();
    let (json_tx, json_rx) = watch::channel(None::<Arc<str>>);
    let shared = http::Shared {
        frames: json_rx,
        commands: Some(cmd_tx),
        token: token.clone(),
        daemon: served.daemon,
        vehicles: served.vehicles.clone().into(),
        feeds: Arc::new(AtomicUsize::new(0)),
    };
    let snapshots = Snapshots::new(served.scene, served.plans, served.links, true)
        .with_sequences(served.sequences);
    let thread = std::thread::Builder::new()
        .name("web".into())
        .spawn(move || serve(listener, shared, snapshots, frames, json_tx, stop_rx))
        .map_err(|e| WebError::Start(e.to_string()))?;
    Ok((
        WebServer {
            addr,
            stop: Some(stop_tx),
            thread: Some(thread),
        },
        WebLink {
            frames: frames_tx,
            commands: cmd_rx,
        },
        token,
    ))
}

/// The web thread: its own one-thread runtime, the HTTP server and the snapshot task, until
/// told to stop (open feeds are dropped with the runtime).
fn serve(
    listener: std::net::TcpListener,
    shared: http::Shared,
    snapshots: Snapshots,
    frames: watch::Receiver<Option<Arc<LiveFrame>>>,
    json_tx: watch::Sender<Option<Arc<str>>>,
    stop: oneshot::Receiver<()>,
) {
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            tracing::error!(error = %e, "web view: no runtime; the page is not served");
            return;
        }
    };
    rt.block_on(async move {
        let listener = match tokio::net::TcpListener::from_std(listener) {
            Ok(l) => l,
            Err(e) => {
                tracing::error!(error = %e, "web view: cannot listen; the page is not served");
                return;
            }
        };
        let app = http::router(shared);
        tokio::select! {
            r = axum::serve(listener, app) => {
                if let Err(e) = r {
                    tracing::error!(error = %e, "web view stopped");
                }
            }
            () = snapshot_loop(snapshots, frames, json_tx) => {}
            _ = stop => {}
        }
    });
}

/// Turns the fleet loop's frames into the pages' snapshots, every [`SNAPSHOT_EVERY`].
async fn snapshot_loop(
    mut snapshots: Snapshots,
    mut frames: watch::Receiver<Option<Arc<LiveFrame>>>,
    json_tx: watch::Sender<Option<Arc<str>>>,
) {
    let mut every = tokio::time::interval(SNAPSHOT_EVERY);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        every.tick().await;
        match frames.has_changed() {
            Ok(true) => {}
            Ok(false) => continue,
            // The run is over: keep serving the last snapshot until stopped.
            Err(_) => return std::future::pending().await,
        }
        let frame = frames.borrow_and_update().clone();
        if let Some(frame) = frame {
            let json: Arc<str> = snapshots.json(&frame).into();
            json_tx.send_replace(Some(json));
        }
    }
}

#[cfg(test)]
mod tests;
