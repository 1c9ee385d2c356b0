//! `tcpin` (server, any number of clients) and `tcpout` (client reconnecting forever).

use std::net::SocketAddr;
use std::time::Duration;

use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::task::JoinSet;

use super::stream::{self, Connect, SessionEnd};
use super::{LinkCtx, StateLog};
use crate::mavio::RawFrame;

/// Longest wait for one connection attempt (a black-holed SYN would otherwise take minutes).
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// Serves clients: every client gets every outgoing frame; frames from clients go to the hub
/// (clients of one server are one link: they are not forwarded to each other).
pub(super) async fn run_server(
    ctx: LinkCtx,
    listener: TcpListener,
    mut out: mpsc::Receiver<RawFrame>,
) {
    // Dropping the JoinSet (when this task is aborted) aborts every client task.
    let mut clients_tasks = JoinSet::new();
    let mut clients: Vec<mpsc::Sender<RawFrame>> = Vec::new();
    let mut log = StateLog::default();
    loop {
        tokio::select! {
            acc = listener.accept() => match acc {
                Ok((sock, peer)) => {
                    log.ok(&ctx.name, "accepting");
                    let _ = sock.set_nodelay(true);
                    tracing::info!(link = %ctx.name, %peer, "TCP client connected");
                    ctx.stats.connected();
                    let (tx, mut rx) = mpsc::channel(ctx.queue_len);
                    clients.push(tx);
                    ctx.stats.set_peers(clients.len());
                    let cctx = ctx.clone();
                    clients_tasks.spawn(async move {
                        let end = stream::run(&cctx, sock, &mut rx).await;
                        tracing::info!(link = %cctx.name, %peer, ?end, "TCP client gone");
                    });
                }
                Err(e) => {
                    log.err(&ctx.name, "accept error", &e);
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
            },
            Some(_) = clients_tasks.join_next() => {
                clients.retain(|c| !c.is_closed());
                ctx.stats.set_peers(clients.len());
            }
            f = out.recv() => {
                let Some(raw) = f else { return };
                if clients.is_empty() {
                    ctx.stats.dropped();
                }
                clients.retain(|c| match c.try_send(raw.clone()) {
                    Ok(()) => true,
                    Err(mpsc::error::TrySendError::Full(_)) => {
                        ctx.stats.dropped();
                        true
                    }
                    Err(mpsc::error::TrySendError::Closed(_)) => false,
                });
                ctx.stats.set_peers(clients.len());
            }
        }
    }
}

/// Connects to `addr`, and again whenever the connection drops ([`stream::keep_connected`]).
pub(super) async fn run_client(ctx: LinkCtx, addr: SocketAddr, out: mpsc::Receiver<RawFrame>) {
    stream::keep_connected(ctx, TcpOut(addr), None, out).await;
}

/// A `tcpout` target.
struct TcpOut(SocketAddr);

impl Connect for TcpOut {
    type Conn = TcpStream;
    const WORDS: [&'static str; 3] = ["connected", "disconnected", "cannot connect"];

    async fn connect(&mut self) -> Result<TcpStream, String> {
        match tokio::time::timeout(CONNECT_TIMEOUT, TcpStream::connect(self.0)).await {
            Ok(Ok(sock)) => {
                let _ = sock.set_nodelay(true);
                Ok(sock)
            }
            Ok(Err(e)) => Err(e.to_string()),
            Err(_) => Err("timed out".into()),
        }
    }

    async fn session(
        &mut self,
        ctx: &LinkCtx,
        sock: TcpStream,
        out: &mut mpsc::Receiver<RawFrame>,
    ) -> SessionEnd {
        stream::run(ctx, sock, out).await
    }
}
