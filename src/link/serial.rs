//! `serial:PATH:BAUD`: the `serialport` crate (raw mode, 8N1) on two blocking threads bridged
//! to the link task with channels. A port that disappears (USB unplugged) is reopened with
//! backoff, forever.

use std::io::{self, Read, Write};
use std::time::Duration;

use tokio::sync::mpsc;

use super::stream::SessionEnd;
use super::{LinkCtx, LinkError, StateLog};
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

pub(super) async fn run(
    ctx: LinkCtx,
    path: String,
    baud: u32,
    port: Port,
    mut out: mpsc::Receiver<RawFrame>,
) {
    let mut log = StateLog::default();
    let mut port = Some(port);
    let mut backoff = ctx.reconnect_min;
    loop {
        let p = match port.take() {
            Some(p) => p,
            None => {
                if ctx
                    .dropping_until(tokio::time::sleep(backoff), &mut out)
                    .await
                    .is_none()
                {
                    return;
                }
                backoff = (backoff * 2).min(ctx.reconnect_max);
                match open(path.clone(), baud).await {
                    Ok(p) => p,
                    Err(e) => {
                        log.err(&ctx.name, "cannot open", &e);
                        continue;
                    }
                }
            }
        };
        log.ok(&ctx.name, "open");
        ctx.stats.connected();
        ctx.stats.set_peers(1);
        backoff = ctx.reconnect_min;
        let end = session(&ctx, p, &mut out).await;
        ctx.stats.set_peers(0);
        match end {
            SessionEnd::Shutdown => return,
            SessionEnd::PeerGone(why) => log.err(&ctx.name, "port lost", &why),
        }
    }
}

async fn session(ctx: &LinkCtx, port: Port, out: &mut mpsc::Receiver<RawFrame>) -> SessionEnd {
    let reader = match port.try_clone() {
        Ok(r) => r,
        Err(e) => return SessionEnd::PeerGone(e.to_string()),
    };
    let (in_tx, mut in_rx) = mpsc::channel::<io::Result<Vec<u8>>>(64);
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
    let mut dec = ctx.decoder();
    loop {
        tokio::select! {
            r = in_rx.recv() => match r {
                None => return SessionEnd::PeerGone("reader stopped".into()),
                Some(Err(e)) => return SessionEnd::PeerGone(e.to_string()),
                Some(Ok(bytes)) => {
                    if !ctx.receive_stream(&mut dec, &bytes).await {
                        return SessionEnd::Shutdown;
                    }
                }
            },
            f = out.recv() => match f {
                None => return SessionEnd::Shutdown,
                Some(raw) => {
                    let raw = ctx.outgoing(raw);
                    let n = raw.len();
                    match wr_tx.try_send(raw) {
                        Ok(()) => ctx.stats.sent(n),
                        Err(mpsc::error::TrySendError::Full(_)) => ctx.stats.dropped(),
                        Err(mpsc::error::TrySendError::Closed(_)) => {
                            return SessionEnd::PeerGone("writer stopped".into())
                        }
                    }
                }
            },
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
