//! The TCP server endpoint (`tcpin`): every accepted client gets a reader and a writer task.

use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio::sync::mpsc;
use tracing::{debug, info, warn};

use super::backlog::Backlog;
use super::core::{Batch, Core};
use super::Transport;
use crate::mavio::Decoder;

/// Frames handed to a TCP client's writer before that client starts losing frames.
const CLIENT_QUEUE: usize = 256;
/// Command acknowledgements kept for a client whose queue is full (the oldest beyond are lost).
const HELD_MAX: usize = 1024;

pub(super) enum ClientEvent {
    Bytes(u64, Vec<u8>),
    Closed(u64),
}

pub(super) struct Client {
    tx: mpsc::Sender<Arc<Vec<u8>>>,
    decoder: Decoder,
    /// Acknowledgements (with their simulated time) that found the queue full: they go
    /// before anything else once there is room, and nothing else goes while they wait.
    held: VecDeque<(Arc<Vec<u8>>, u64)>,
}

/// The writer task went away (the client disconnected).
struct Gone;

impl Client {
    /// Hands `bytes` (stamped `t_us`) to the writer; true if it took them. On a full queue
    /// only `kept` (the batch's acknowledgements) is kept for later.
    fn offer(
        &mut self,
        id: u64,
        backlog: &Backlog,
        bytes: &Arc<Vec<u8>>,
        kept: Option<&Arc<Vec<u8>>>,
        t_us: u64,
    ) -> Result<bool, Gone> {
        self.flush_held(id, backlog)?;
        if self.held.is_empty() {
            match self.tx.try_send(bytes.clone()) {
                Ok(()) => {
                    backlog.queued(id, bytes.len(), t_us);
                    return Ok(true);
                }
                Err(mpsc::error::TrySendError::Full(_)) => {}
                Err(mpsc::error::TrySendError::Closed(_)) => return Err(Gone),
            }
        }
        debug!(client = id, "tcp client too slow, frames dropped");
        if let Some(k) = kept {
            if self.held.len() == HELD_MAX {
                warn!(
                    client = id,
                    "tcp client too slow, a command acknowledgement lost"
                );
                self.held.pop_front();
            }
            self.held.push_back((k.clone(), t_us));
        }
        Ok(false)
    }

    fn flush_held(&mut self, id: u64, backlog: &Backlog) -> Result<(), Gone> {
        while let Some((h, t)) = self.held.front() {
            match self.tx.try_send(h.clone()) {
                Ok(()) => {
                    backlog.queued(id, h.len(), *t);
                    self.held.pop_front();
                }
                Err(mpsc::error::TrySendError::Full(_)) => break,
                Err(mpsc::error::TrySendError::Closed(_)) => return Err(Gone),
            }
        }
        Ok(())
    }
}

/// A TCP server: every accepted client gets a reader and a writer task of its own, and
/// everything sent goes to all of them.
pub(super) struct Tcp {
    listener: TcpListener,
    ev_tx: mpsc::Sender<ClientEvent>,
    ev_rx: mpsc::Receiver<ClientEvent>,
    clients: HashMap<u64, Client>,
    next_client: u64,
    backlog: Arc<Backlog>,
}

impl Tcp {
    pub(super) fn new(listener: TcpListener, backlog: Arc<Backlog>) -> Tcp {
        let (ev_tx, ev_rx) = mpsc::channel::<ClientEvent>(256);
        Tcp {
            listener,
            ev_tx,
            ev_rx,
            clients: HashMap::new(),
            next_client: 0,
            backlog,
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
        let written = match stream.local_addr() {
            Ok(local) => self.backlog.add_client(id, local, peer),
            // Not measurable, so not waited for.
            Err(_) => Arc::new(AtomicU64::new(0)),
        };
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
                let mut at = 0;
                while at < chunk.len() {
                    match wr.write(&chunk[at..]).await {
                        Ok(0) | Err(_) => return,
                        Ok(n) => {
                            at += n;
                            written.fetch_add(n as u64, Ordering::Release);
                        }
                    }
                }
            }
        });
        self.clients.insert(
            id,
            Client {
                tx: ctx,
                decoder: Decoder::new(),
                held: VecDeque::new(),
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
                    self.backlog.remove_client(id);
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
        let kept = batch.kept().map(Arc::new);
        let t_us = batch.t_us;
        let shared = Arc::new(batch.bytes);
        let mut delivered = false;
        let backlog = &self.backlog;
        self.clients.retain(
            |id, c| match c.offer(*id, backlog, &shared, kept.as_ref(), t_us) {
                Ok(took) => {
                    delivered |= took;
                    true
                }
                Err(Gone) => {
                    backlog.remove_client(*id);
                    false
                }
            },
        );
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
    fn a_full_client_queue_holds_acknowledgements_and_sends_them_first() {
        let (tx, mut rx) = mpsc::channel(1);
        let mut c = Client {
            tx,
            decoder: Decoder::new(),
            held: VecDeque::new(),
        };
        let b = Backlog::default();
        let bytes = |v: u8| Arc::new(vec![v; 3]);
        assert!(matches!(c.offer(0, &b, &bytes(1), None, 10), Ok(true)));
        // Full: telemetry is dropped, the acknowledgement kept.
        assert!(matches!(c.offer(0, &b, &bytes(2), None, 20), Ok(false)));
        let ack = bytes(9);
        assert!(matches!(
            c.offer(0, &b, &bytes(3), Some(&ack), 30),
            Ok(false)
        ));
        assert_eq!(c.held.len(), 1);
        assert_eq!(*rx.try_recv().unwrap(), vec![1; 3]);
        // Room again: the acknowledgement goes first; the frame behind it finds the queue
        // full and is dropped.
        assert!(matches!(c.offer(0, &b, &bytes(4), None, 40), Ok(false)));
        assert_eq!(*rx.try_recv().unwrap(), vec![9; 3]);
        assert!(c.held.is_empty());
        assert!(matches!(c.offer(0, &b, &bytes(5), None, 50), Ok(true)));
        assert_eq!(*rx.try_recv().unwrap(), vec![5; 3]);
        drop(rx);
        assert!(matches!(c.offer(0, &b, &bytes(6), None, 60), Err(Gone)));
    }
}
