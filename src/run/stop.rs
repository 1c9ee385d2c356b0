//! When the run stops: a signal, `--duration`, the caller's stop, or (with `exit_when_done`)
//! the fleet's end.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{oneshot, watch};

use crate::daemon;

use super::{FleetStatus, StopReason};

/// What stops the run.
pub(crate) struct StopWhen {
    pub exit_when_done: bool,
    pub duration: Option<Duration>,
    pub requested: Option<oneshot::Receiver<()>>,
}

/// Resolves once the run should stop; `reason` then says why and `snapshot` holds the status
/// as it was at that moment (the release that follows marks everyone Done).
pub(crate) async fn stop_future(
    when: StopWhen,
    mut status_rx: watch::Receiver<FleetStatus>,
    reason: Arc<Mutex<StopReason>>,
    snapshot: Arc<Mutex<Option<FleetStatus>>>,
) {
    {
        let finished = async {
            loop {
                if let Some(f) = status_rx.borrow_and_update().finished {
                    if when.exit_when_done {
                        return f;
                    }
                }
                if status_rx.changed().await.is_err() {
                    std::future::pending::<()>().await;
                }
            }
        };
        let timer = async {
            match when.duration {
                Some(d) => tokio::time::sleep(d).await,
                None => std::future::pending().await,
            }
        };
        let requested = async {
            match when.requested {
                Some(rx) => {
                    if rx.await.is_err() {
                        std::future::pending::<()>().await;
                    }
                }
                None => std::future::pending().await,
            }
        };
        let r = tokio::select! {
            _ = daemon::shutdown_signal() => StopReason::Signal,
            f = finished => StopReason::Finished(f),
            _ = timer => StopReason::Duration,
            _ = requested => StopReason::Requested,
        };
        if let Ok(mut g) = reason.lock() {
            *g = r;
        }
        if let Ok(mut g) = snapshot.lock() {
            *g = Some(status_rx.borrow_and_update().clone());
        }
    }
}
