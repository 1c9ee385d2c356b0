//! One byte-stream session (a TCP connection): decode what comes in, write what goes out.

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::mpsc;

use super::LinkCtx;
use crate::mavio::RawFrame;

/// Why a session ended.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum SessionEnd {
    /// The peer closed or the connection failed: reconnect / forget the client.
    PeerGone(String),
    /// The hub or the link's queue is gone: the task should end.
    Shutdown,
}

/// Runs until the connection ends. Frames from `out` are signed per the link's policy.
pub(super) async fn run<S>(
    ctx: &LinkCtx,
    stream: S,
    out: &mut mpsc::Receiver<RawFrame>,
) -> SessionEnd
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let (mut rd, mut wr) = tokio::io::split(stream);
    let mut dec = ctx.decoder();
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        tokio::select! {
            r = rd.read(&mut buf) => match r {
                Ok(0) => return SessionEnd::PeerGone("closed by peer".into()),
                Ok(n) => {
                    if !ctx.receive_stream(&mut dec, &buf[..n]).await {
                        return SessionEnd::Shutdown;
                    }
                }
                Err(e) => return SessionEnd::PeerGone(e.to_string()),
            },
            f = out.recv() => match f {
                None => return SessionEnd::Shutdown,
                Some(raw) => {
                    let raw = ctx.outgoing(raw);
                    if let Err(e) = wr.write_all(&raw).await {
                        ctx.stats.dropped();
                        return SessionEnd::PeerGone(e.to_string());
                    }
                    ctx.stats.sent(raw.len());
                }
            },
        }
    }
}
