//! [`FleetIo`] over the link engineer's [`crate::link::Hub`].

use super::{DaemonError, FleetIo, Incoming};
use crate::link::{HubHandle, LinkError, Received};
use crate::vehicle::MavMessage;
use std::future::Future;
use tokio::sync::mpsc;

/// The hub as the fleet's transport. Frames whose payload did not parse are skipped (the
/// hub already counts them); a send with no route yet (the vehicle not heard on any link,
/// pitfall 13) is counted and dropped, never fatal. Only a closed hub stops the daemon.
/// The hub itself stays with the caller, which shuts it down after the fleet loop.
pub struct HubIo {
    handle: HubHandle,
    rx: mpsc::Receiver<Received>,
    unroutable: u64,
}

impl HubIo {
    /// Wraps a hub's handle and its incoming queue (from [`crate::link::Hub::open`]).
    pub fn new(handle: HubHandle, rx: mpsc::Receiver<Received>) -> Self {
        Self {
            handle,
            rx,
            unroutable: 0,
        }
    }

    /// Messages dropped because their target had not been seen on any link.
    pub fn unroutable(&self) -> u64 {
        self.unroutable
    }
}

impl FleetIo for HubIo {
    async fn recv(&mut self) -> Option<Incoming> {
        loop {
            let r = self.rx.recv().await?;
            if let Some(msg) = r.frame.msg {
                return Some(Incoming {
                    sysid: r.frame.header.system,
                    compid: r.frame.header.component,
                    msg,
                });
            }
        }
    }

    fn send(&mut self, msg: MavMessage) -> impl Future<Output = Result<(), DaemonError>> + Send {
        if let MavMessage::STATUSTEXT(t) = &msg {
            tracing::debug!(text = %String::from_utf8_lossy(t.text.as_ref()).trim_end_matches('\0'), "statustext");
        }
        let result = self.handle.send(&msg);
        if let Err(LinkError::NoRoute { .. }) = &result {
            self.unroutable += 1;
        }
        async move {
            match result {
                Ok(_) => Ok(()),
                Err(LinkError::Closed) => Err(DaemonError::Link("the hub has shut down".into())),
                Err(e) => {
                    tracing::debug!(error = %e, "message not sent");
                    Ok(())
                }
            }
        }
    }
}
