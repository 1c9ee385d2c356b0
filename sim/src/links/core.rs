//! What every transport shares: encoding with faults, delayed delivery, counters.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::mpsc;
use tokio::time::Instant;
use tracing::info;

use super::faults::Faults;
use super::{Inbound, OutFrame};
use crate::mavio::{Decoder, Encoder, Frame, LinkCounters, MavMessage, SimSigning};
use crate::protocol::LinkId;

/// Encoded frames ready for the transport; `ends` marks frame boundaries in `bytes`.
#[derive(Debug, Default)]
pub(super) struct Batch {
    pub(super) bytes: Vec<u8>,
    pub(super) ends: Vec<usize>,
    /// Indices (into `ends`) of the frames a full client queue must not drop: command
    /// acknowledgements, without which a client retries or gives up.
    pub(super) keep: Vec<usize>,
    /// Simulated time of the oldest frame, µs (the fleet's clock when it was sent).
    pub(super) t_us: u64,
}

impl Batch {
    pub(super) fn frames(&self) -> usize {
        self.ends.len()
    }

    /// The bytes of the frames in `keep` (None if there are none).
    pub(super) fn kept(&self) -> Option<Vec<u8>> {
        if self.keep.is_empty() {
            return None;
        }
        let mut out = Vec::new();
        for &i in &self.keep {
            let start = if i == 0 { 0 } else { self.ends[i - 1] };
            out.extend_from_slice(&self.bytes[start..self.ends[i]]);
        }
        Some(out)
    }

    /// Whole frames grouped into chunks of at most `max` bytes (one frame may exceed it).
    pub(super) fn chunks(&self, max: usize) -> Vec<&[u8]> {
        let mut out = Vec::new();
        let mut start = 0;
        let mut last = 0;
        for &end in &self.ends {
            if end - start > max && last > start {
                out.push(&self.bytes[start..last]);
                start = last;
            }
            last = end;
        }
        if last > start {
            out.push(&self.bytes[start..last]);
        }
        out
    }
}

/// What every transport shares: counters, cut flag, faults, encoder, delivery.
pub(super) struct Core {
    pub(super) id: LinkId,
    pub(super) counters: Arc<LinkCounters>,
    pub(super) cut: Arc<AtomicBool>,
    pub(super) faults: Faults,
    pub(super) encoder: Encoder,
    pub(super) signing: Arc<SimSigning>,
    pub(super) inbound: mpsc::Sender<Inbound>,
    pub(super) tx_delayed: VecDeque<(Instant, Batch)>,
    pub(super) rx_delayed: VecDeque<(Instant, Inbound)>,
}

impl Core {
    pub(super) fn is_cut(&self) -> bool {
        self.cut.load(Ordering::Relaxed)
    }

    /// Decode received bytes and deliver (or delay, or drop) what they hold.
    pub(super) fn on_rx(&mut self, decoder: &mut Decoder, bytes: &[u8], datagram: bool) {
        decoder.push(bytes, &self.counters);
        let signing = self.signing.clone();
        let signing = Some(&*signing);
        // A datagram is whole: a candidate its end cuts is no frame, and what follows its
        // marker is scanned on (a frame behind a false marker is still read).
        while let Some(frame) = if datagram {
            decoder.next_datagram_frame(&self.counters, signing)
        } else {
            decoder.next_frame_signed(&self.counters, signing)
        } {
            self.on_frame(frame);
        }
        if datagram {
            decoder.discard_partial(&self.counters);
        }
    }

    pub(super) fn on_frame(&mut self, frame: Frame) {
        if self.is_cut() || self.faults.lose() {
            self.counters.add_dropped(1);
            return;
        }
        let sysid = u8::try_from(frame.header.system_id).unwrap_or(u8::MAX);
        let inb = Inbound {
            link: self.id,
            sender: (sysid, frame.header.component_id),
            msg: frame.msg,
        };
        let copies = if self.faults.dup() { 2 } else { 1 };
        for _ in 0..copies {
            if self.faults.cfg.delays() {
                let due = due_after(&self.rx_delayed, self.faults.latency());
                self.rx_delayed.push_back((due, inb.clone()));
            } else {
                self.deliver(inb.clone());
            }
        }
    }

    pub(super) fn deliver(&self, inb: Inbound) {
        if self.inbound.try_send(inb).is_err() {
            self.counters.add_dropped(1);
        }
    }

    /// Encode queued frames, applying loss, corruption and duplication. Returns the batch to
    /// write now (None if empty or delayed).
    pub(super) fn encode(&mut self, frames: &mut Vec<OutFrame>) -> Option<Batch> {
        let mut batch = Batch {
            t_us: frames.first().map_or(0, |f| f.t_us),
            ..Batch::default()
        };
        let cut = self.is_cut();
        for f in frames.drain(..) {
            if let MavMessage::SETUP_SIGNING(d) = &f.msg {
                // The vehicle accepted a SETUP_SIGNING (protocol checks it is disarmed): its
                // key takes effect here, on every link, and is never transmitted.
                info!(link = self.id.0, "signing key set up by SETUP_SIGNING");
                self.signing.setup(d.secret_key, d.initial_timestamp);
                continue;
            }
            if cut || self.faults.lose() {
                self.counters.add_dropped(1);
                continue;
            }
            let start = batch.bytes.len();
            self.encoder
                .encode(f.sysid, f.compid, &f.msg, &mut batch.bytes);
            let end = batch.bytes.len();
            self.faults.corrupt(&mut batch.bytes[start..end]);
            if matches!(f.msg, MavMessage::COMMAND_ACK(_)) {
                batch.keep.push(batch.ends.len());
            }
            batch.ends.push(end);
            if self.faults.dup() {
                batch.bytes.extend_from_within(start..end);
                batch.ends.push(batch.bytes.len());
            }
        }
        if batch.ends.is_empty() {
            return None;
        }
        if self.faults.cfg.delays() {
            let due = due_after(&self.tx_delayed, self.faults.latency());
            self.tx_delayed.push_back((due, batch));
            None
        } else {
            Some(batch)
        }
    }

    /// When the next delayed item falls due.
    pub(super) fn next_due(&self) -> Option<Instant> {
        let a = self.tx_delayed.front().map(|x| x.0);
        let b = self.rx_delayed.front().map(|x| x.0);
        match (a, b) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Deliver due received frames; return due batches to send.
    pub(super) fn take_due(&mut self) -> Vec<Batch> {
        let now = Instant::now();
        while self.rx_delayed.front().is_some_and(|x| x.0 <= now) {
            if let Some((_, inb)) = self.rx_delayed.pop_front() {
                if self.is_cut() {
                    self.counters.add_dropped(1);
                } else {
                    self.deliver(inb);
                }
            }
        }
        let mut out = Vec::new();
        while self.tx_delayed.front().is_some_and(|x| x.0 <= now) {
            if let Some((_, b)) = self.tx_delayed.pop_front() {
                if self.is_cut() {
                    self.counters.add_dropped(b.frames());
                } else {
                    out.push(b);
                }
            }
        }
        out
    }
}

/// When an item delayed by `latency` now falls due: never before the one queued ahead of it,
/// so that jitter keeps the order of the frames.
pub(super) fn due_after<T>(queue: &VecDeque<(Instant, T)>, latency: Duration) -> Instant {
    let due = Instant::now() + latency;
    queue.back().map_or(due, |(last, _)| due.max(*last))
}

pub(super) async fn sleep_until_opt(t: Option<Instant>) {
    match t {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kept_frames_are_cut_out_whole() {
        let b = Batch {
            bytes: (0..30).collect(),
            ends: vec![10, 20, 30],
            keep: vec![0, 2],
            t_us: 0,
        };
        let k = b.kept().expect("two kept frames");
        assert_eq!(k, (0..10).chain(20..30).collect::<Vec<u8>>());
        assert_eq!(Batch::default().kept(), None);
    }

    #[test]
    fn batch_chunks_keep_frames_whole() {
        let b = Batch {
            bytes: vec![0; 30],
            ends: vec![10, 20, 30],
            ..Batch::default()
        };
        let c = b.chunks(15);
        assert_eq!(
            c.iter().map(|c| c.len()).collect::<Vec<_>>(),
            vec![10, 10, 10]
        );
        let c = b.chunks(25);
        assert_eq!(c.iter().map(|c| c.len()).collect::<Vec<_>>(), vec![20, 10]);
        let c = b.chunks(5);
        assert_eq!(
            c.iter().map(|c| c.len()).collect::<Vec<_>>(),
            vec![10, 10, 10]
        );
    }
}
