//! `serial:PATH:BAUD`: the `serialport` crate (raw mode, 8N1) on two blocking threads bridged
//! to the link task with channels. A port that disappears (USB unplugged) is reopened with
//! backoff, forever.

use std::io::{self, Read, Write};
use std::time::Duration;

use tokio::sync::mpsc;

use super::stream::{self, ByteReader, ByteWriter, Connect, SessionEnd};
use super::{LinkCtx, LinkError};
use crate::mavio::RawFrame;

/// Read timeout of the blocking reader: also how soon it notices the link has stopped.
const READ_TIMEOUT: Duration = Duration::from_millis(100);

pub(super) type Port = Box<dyn serialport::SerialPort>;

/// Opens the device now (on a blocking thread), so a wrong path is a clear startup error.
pub(super) async fn open(path: String, baud: u32) -> Result<Port, LinkError> {
    let p = path.clone();
    let opened = tokio::task::spawn_blocking(move || {
        serialport::new(p, baud)
            .timeout(READ_TIMEOUT)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .open()
    })
    .await;
    match opened {
        Ok(Ok(port)) => Ok(port),
        Ok(Err(source)) => Err(LinkError::Serial { path, source }),
        Err(join) => Err(LinkError::Serial {
            path,
            source: serialport::Error::new(serialport::ErrorKind::Unknown, join.to_string()),
        }),
    }
}

/// Runs the port, and reopens it whenever it is lost ([`stream::keep_connected`]).
pub(super) async fn run(
    ctx: LinkCtx,
    path: String,
    baud: u32,
    port: Port,
    out: mpsc::Receiver<RawFrame>,
) {
    stream::keep_connected(ctx, SerialPath { path, baud }, Some(port), out).await;
}

/// A `serial:` device.
struct SerialPath {
    path: String,
    baud: u32,
}

impl Connect for SerialPath {
    type Conn = Port;
    const WORDS: [&'static str; 3] = ["open", "port lost", "cannot open"];

    async fn connect(&mut self) -> Result<Port, String> {
        open(self.path.clone(), self.baud)
            .await
            .map_err(|e| e.to_string())
    }

    async fn session(
        &mut self,
        ctx: &LinkCtx,
        port: Port,
        out: &mut mpsc::Receiver<RawFrame>,
    ) -> SessionEnd {
        session(ctx, port, out).await
    }
}

/// Starts the port's blocking reader and writer threads and runs a session over them.
async fn session(ctx: &LinkCtx, port: Port, out: &mut mpsc::Receiver<RawFrame>) -> SessionEnd {
    let reader = match port.try_clone() {
        Ok(r) => r,
        Err(e) => return SessionEnd::PeerGone(e.to_string()),
    };
    let (in_tx, in_rx) = mpsc::channel::<io::Result<Vec<u8>>>(64);
    let (wr_tx, wr_rx) = mpsc::channel::<RawFrame>(ctx.queue_len);
    let spawned = std::thread::Builder::new()
        .name("serial-rx".into())
        .spawn(move || read_loop(reader, in_tx))
        .and_then(|_| {
            std::thread::Builder::new()
                .name("serial-tx".into())
                .spawn(move || write_loop(port, wr_rx))
        });
    if let Err(e) = spawned {
        return SessionEnd::PeerGone(format!("cannot start serial threads: {e}"));
    }
    let rd = ThreadReader {
        rx: in_rx,
        pending: Vec::new(),
    };
    stream::session(ctx, rd, ThreadWriter(wr_tx), out).await
}

/// The reader thread's chunks, as a [`ByteReader`].
struct ThreadReader {
    rx: mpsc::Receiver<io::Result<Vec<u8>>>,
    /// What did not fit the caller's buffer last time.
    pending: Vec<u8>,
}

impl ByteReader for ThreadReader {
    async fn read_some(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.pending.is_empty() {
            self.pending = match self.rx.recv().await {
                None => return Err(io::Error::other("reader stopped")),
                Some(r) => r?,
            };
        }
        let n = self.pending.len().min(buf.len());
        buf[..n].copy_from_slice(&self.pending[..n]);
        self.pending.drain(..n);
        Ok(n)
    }
}

/// The writer thread's queue, as a [`ByteWriter`]: a full queue drops the frame.
struct ThreadWriter(mpsc::Sender<RawFrame>);

impl ByteWriter for ThreadWriter {
    async fn write_frame(&mut self, raw: RawFrame) -> io::Result<bool> {
        match self.0.try_send(raw) {
            Ok(()) => Ok(true),
            Err(mpsc::error::TrySendError::Full(_)) => Ok(false),
            Err(mpsc::error::TrySendError::Closed(_)) => Err(io::Error::other("writer stopped")),
        }
    }
}

/// Blocking reader: ends on a port error (reported) or when the session is gone.
fn read_loop(mut port: Port, tx: mpsc::Sender<io::Result<Vec<u8>>>) {
    let mut buf = vec![0u8; 4096];
    loop {
        if tx.is_closed() {
            return;
        }
        match port.read(&mut buf) {
            Ok(0) => {
                // A pty whose other side closed reads 0: treat as lost, not as a busy loop.
                let _ = tx.blocking_send(Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "end of file",
                )));
                return;
            }
            Ok(n) => {
                if tx.blocking_send(Ok(buf[..n].to_vec())).is_err() {
                    return;
                }
            }
            Err(e)
                if e.kind() == io::ErrorKind::TimedOut
                    || e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => {
                let _ = tx.blocking_send(Err(e));
                return;
            }
        }
    }
}

/// Blocking writer: ends when the session drops its sender or on a write error.
fn write_loop(mut port: Port, mut rx: mpsc::Receiver<RawFrame>) {
    while let Some(raw) = rx.blocking_recv() {
        if port.write_all(&raw).is_err() {
            return;
        }
    }
}
