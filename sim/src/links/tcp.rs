//! The TCP server endpoint (`tcpin`): every accepted client gets a reader and a writer task.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio::sync::mpsc;
use tracing::{debug, info, warn};

use super::core::{Batch, Core};
use super::Transport;
use crate::mavio::Decoder;

/// Frames handed to a TCP client's writer before that client starts losing frames.
const CLIENT_QUEUE: usize = 256;

pub(super) enum ClientEvent {
    Bytes(u64, Vec<u8>),
    Closed(u64),
}

pub(super) struct Client {
    tx: mpsc::Sender<Arc<Vec<u8>>>,
    decoder: Decoder,
}

/// A TCP server: every accepted client gets a reader and a writer task of its own, and
/// everything sent goes to all of them.
pub(super) struct Tcp {
    listener: TcpListener,
    ev_tx: mpsc::Sender<ClientEvent>,
    ev_rx: mpsc::Receiver<ClientEvent>,
    clients: HashMap<u64, Client>,
    next_client: u64,
}

impl Tcp {
    pub(super) fn new(listener: TcpListener) -> Tcp {
        let (ev_tx, ev_rx) = mpsc::channel::<ClientEvent>(256);
        Tcp {
            listener,
            ev_tx,
            ev_rx,
            clients: HashMap::new(),
            next_client: 0,
        }
    }

    pub(super) fn accepted(
        &mut self,
        core: &Core,
        stream: tokio::net::TcpStream,
        peer: SocketAddr,
    ) {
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
