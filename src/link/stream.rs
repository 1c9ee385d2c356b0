//! The byte-stream links' shared loops, one of each: a session (decode what comes in, write
//! what goes out) over any [`ByteReader`]/[`ByteWriter`] pair — a TCP connection's halves, a
//! serial port's threads — and [`keep_connected`], the reconnect loop with backoff and
//! queue draining around sessions that `tcpout` and `serial` share (over [`Connect`]).

use std::future::Future;
use std::io;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::mpsc;

use super::{LinkCtx, StateLog};
use crate::mavio::RawFrame;

/// Why a session ended.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum SessionEnd {
    /// The peer closed or the connection failed: reconnect / forget the client.
    PeerGone(String),
    /// The hub or the link's queue is gone: the task should end.
    Shutdown,
}

/// The reading half of a connected byte stream.
pub(super) trait ByteReader {
    /// Reads the next bytes into `buf`: how many, `Ok(0)` when the peer closed.
    fn read_some(&mut self, buf: &mut [u8]) -> impl Future<Output = io::Result<usize>> + Send;
}

/// The writing half of a connected byte stream.
pub(super) trait ByteWriter {
    /// Writes one frame: `Ok(true)` written, `Ok(false)` dropped (the port's queue is full).
    fn write_frame(&mut self, raw: RawFrame) -> impl Future<Output = io::Result<bool>> + Send;
}

impl<T: AsyncRead + Unpin + Send> ByteReader for T {
    async fn read_some(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.read(buf).await
    }
}

impl<T: AsyncWrite + Unpin + Send> ByteWriter for T {
    async fn write_frame(&mut self, raw: RawFrame) -> io::Result<bool> {
        self.write_all(&raw).await.map(|()| true)
    }
}

/// Runs a session on a tokio byte stream (a TCP connection) until it ends.
pub(super) async fn run<S>(
    ctx: &LinkCtx,
    stream: S,
    out: &mut mpsc::Receiver<RawFrame>,
) -> SessionEnd
where
    S: AsyncRead + AsyncWrite + Unpin + Send,
{
    let (rd, wr) = tokio::io::split(stream);
    session(ctx, rd, wr, out).await
}

/// Runs until the stream ends. Frames from `out` are signed per the link's policy.
pub(super) async fn session(
    ctx: &LinkCtx,
    mut rd: impl ByteReader,
    mut wr: impl ByteWriter,
    out: &mut mpsc::Receiver<RawFrame>,
) -> SessionEnd {
    let mut dec = ctx.decoder();
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        tokio::select! {
            r = rd.read_some(&mut buf) => match r {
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
                    let n = raw.len();
                    match wr.write_frame(raw).await {
                        Ok(true) => ctx.stats.sent(n),
                        Ok(false) => ctx.stats.dropped(),
                        Err(e) => {
                            ctx.stats.dropped();
                            return SessionEnd::PeerGone(e.to_string());
                        }
                    }
                }
            },
        }
    }
}

/// A link that connects (or opens) again when its connection is lost.
pub(super) trait Connect {
    /// One connection.
    type Conn: Send;
    /// What the log says when it is up, lost, and cannot be made.
    const WORDS: [&'static str; 3];
    /// Makes one connection, or says why not.
    fn connect(&mut self) -> impl Future<Output = Result<Self::Conn, String>> + Send;
    /// Runs one session on a connection until it ends.
    fn session(
        &mut self,
        ctx: &LinkCtx,
        conn: Self::Conn,
        out: &mut mpsc::Receiver<RawFrame>,
    ) -> impl Future<Output = SessionEnd> + Send;
}

/// Keeps a link connected, forever: a session on `first` (a port opened at startup) or on a
/// new connection, and after it ends or a connection fails, again after a backoff
/// (`reconnect_min` doubling to `reconnect_max`). Frames queued while down are dropped and
/// counted: stale setpoints must not arrive in a burst on reconnection.
pub(super) async fn keep_connected<C: Connect + Send>(
    ctx: LinkCtx,
    mut link: C,
    mut first: Option<C::Conn>,
    mut out: mpsc::Receiver<RawFrame>,
) {
    let [up, lost, failed] = C::WORDS;
    let mut log = StateLog::default();
    let mut backoff = ctx.reconnect_min;
    loop {
        let conn = match first.take() {
            Some(c) => Ok(c),
            None => match ctx.dropping_until(link.connect(), &mut out).await {
                Some(r) => r,
                None => return,
            },
        };
        match conn {
            Ok(conn) => {
                log.ok(&ctx.name, up);
                ctx.stats.connected();
                ctx.stats.set_peers(1);
                backoff = ctx.reconnect_min;
                let end = link.session(&ctx, conn, &mut out).await;
                ctx.stats.set_peers(0);
                match end {
                    SessionEnd::Shutdown => return,
                    SessionEnd::PeerGone(why) => log.err(&ctx.name, lost, &why),
                }
            }
            Err(why) => log.err(&ctx.name, failed, &why),
        }
        if ctx
            .dropping_until(tokio::time::sleep(backoff), &mut out)
            .await
            .is_none()
        {
            return;
        }
        backoff = (backoff * 2).min(ctx.reconnect_max);
    }
}
