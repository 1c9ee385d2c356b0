//! The pseudo-terminal endpoint.
use std::collections::VecDeque;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

use tracing::debug;

use super::core::{Batch, Core};
use super::{LinkError, Transport, PTY_PENDING_MAX};
use crate::mavio::Decoder;
use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::pty::{grantpt, posix_openpt, ptsname_r, unlockpt, PtyMaster};
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use tokio::io::unix::AsyncFd;

pub(super) struct Pty {
    master: PtyMaster,
    /// Held open so that the terminal lives while clients come and go.
    slave: std::fs::File,
    path: PathBuf,
}

impl Pty {
    pub(super) fn open() -> Result<Pty, LinkError> {
        let e = |what: &str, err: nix::Error| LinkError::Pty(format!("{what}: {err}"));
        let master =
            posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).map_err(|x| e("posix_openpt", x))?;
        grantpt(&master).map_err(|x| e("grantpt", x))?;
        unlockpt(&master).map_err(|x| e("unlockpt", x))?;
        let name = ptsname_r(&master).map_err(|x| e("ptsname", x))?;
        let slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc_o_noctty())
            .open(&name)
            .map_err(|x| LinkError::Pty(format!("open {name}: {x}")))?;
        let mut tio = tcgetattr(&slave).map_err(|x| e("tcgetattr", x))?;
        cfmakeraw(&mut tio);
        tcsetattr(&slave, SetArg::TCSANOW, &tio).map_err(|x| e("tcsetattr", x))?;
        let flags = fcntl(master.as_raw_fd(), FcntlArg::F_GETFL).map_err(|x| e("fcntl", x))?;
        fcntl(
            master.as_raw_fd(),
            FcntlArg::F_SETFL(OFlag::from_bits_retain(flags) | OFlag::O_NONBLOCK),
        )
        .map_err(|x| e("fcntl", x))?;
        Ok(Pty {
            master,
            slave,
            path: PathBuf::from(name),
        })
    }

    pub(super) fn slave_path(&self) -> &Path {
        &self.path
    }
}

fn libc_o_noctty() -> i32 {
    OFlag::O_NOCTTY.bits()
}

/// The open terminal as a transport: what is sent waits in `out` until the master is
/// writable (nobody reading the slave must not block the link).
pub(super) struct PtyLink {
    fd: AsyncFd<PtyMaster>,
    /// Held open so that the terminal lives while clients come and go.
    _slave: std::fs::File,
    decoder: Decoder,
    buf: Vec<u8>,
    out: VecDeque<u8>,
}

impl PtyLink {
    pub(super) fn new(pty: Pty) -> Result<PtyLink, LinkError> {
        let Pty { master, slave, .. } = pty;
        // SAFETY: the PtyMaster owns its descriptor and moves into the AsyncFd, so the
        // descriptor stays open and unchanged for the AsyncFd's whole life.
        let fd = unsafe { AsyncFd::register(master) }
            .map_err(|err| LinkError::Pty(format!("pty cannot be polled: {err}")))?;
        Ok(PtyLink {
            fd,
            _slave: slave,
            decoder: Decoder::new(),
            buf: vec![0u8; 16384],
            out: VecDeque::new(),
        })
    }
}

impl Transport for PtyLink {
    async fn event(&mut self, core: &mut Core) {
        tokio::select! {
            r = self.fd.readable() => {
                if let Ok(mut guard) = r {
                    let buf = &mut self.buf;
                    match guard.try_io(|inner| inner.get_ref().read(buf)) {
                        Ok(Ok(n)) if n > 0 => core.on_rx(&mut self.decoder, &self.buf[..n], false),
                        Ok(Ok(_)) => {}
                        Ok(Err(err)) => {
                            // EIO while no client holds the slave on some kernels: wait.
                            debug!(link = core.id.0, "pty read: {err}");
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                        Err(_would_block) => {}
                    }
                }
            }
            w = self.fd.writable(), if !self.out.is_empty() => {
                if let Ok(mut guard) = w {
                    let (a, _) = self.out.as_slices();
                    match guard.try_io(|inner| inner.get_ref().write(a)) {
                        Ok(Ok(n)) => { self.out.drain(..n); }
                        Ok(Err(err)) => {
                            debug!(link = core.id.0, "pty write: {err}");
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                        Err(_would_block) => {}
                    }
                }
            }
        }
    }

    async fn send(&mut self, core: &mut Core, batch: Batch) {
        if self.out.len() + batch.bytes.len() > PTY_PENDING_MAX {
            core.counters.add_dropped(batch.frames());
            return;
        }
        core.counters.add_tx(batch.frames(), batch.bytes.len());
        self.out.extend(batch.bytes.iter());
    }
}
