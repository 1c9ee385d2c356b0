//! Frames lost on the way, counted from MAVLink sequence numbers: every sender numbers its
//! frames 0..=255 and wraps, so a gap between two frames of one (link, system, component) is
//! that many frames lost (as pymavlink and MAVProxy count it). A frame a little behind the
//! last one is a duplicate or reordered, not a loss of 255.

use std::collections::HashMap;

use super::LinkId;
use crate::mavio::{ComponentId, SystemId};

/// A frame this far behind the last one (or less) is a duplicate or arrived out of order.
const BEHIND: u8 = 32;

#[derive(Debug, Clone, Copy, Default)]
struct Stream {
    last: u8,
    received: u64,
    lost: u64,
}

/// Frames received and lost per sender, on every link.
#[derive(Debug, Clone, Default)]
pub struct SequenceLoss {
    streams: HashMap<(LinkId, SystemId, ComponentId), Stream>,
}

impl SequenceLoss {
    /// Counts one frame of `system`/`component` numbered `seq`, received on `link`.
    pub fn frame(&mut self, link: LinkId, system: SystemId, component: ComponentId, seq: u8) {
        let key = (link, system, component);
        let Some(s) = self.streams.get_mut(&key) else {
            self.streams.insert(
                key,
                Stream {
                    last: seq,
                    received: 1,
                    lost: 0,
                },
            );
            return;
        };
        let gap = seq.wrapping_sub(s.last.wrapping_add(1));
        s.received += 1;
        if gap >= u8::MAX - BEHIND {
            return; // behind the last: a duplicate or a late one
        }
        s.lost += u64::from(gap);
        s.last = seq;
    }

    /// Frames received and lost of `system` (every component, every link) so far.
    pub fn counts(&self, system: SystemId) -> (u64, u64) {
        self.streams
            .iter()
            .filter(|((_, s, _), _)| *s == system)
            .fold((0, 0), |(r, l), (_, s)| (r + s.received, l + s.lost))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(loss: &mut SequenceLoss, seqs: impl IntoIterator<Item = u8>) {
        for s in seqs {
            loss.frame(LinkId(0), SystemId(1), ComponentId(1), s);
        }
    }

    #[test]
    fn gaps_are_losses_across_the_wrap_and_duplicates_are_not() {
        let mut l = SequenceLoss::default();
        feed(&mut l, [250, 251, 252, 255, 0, 1, 5]);
        // 253, 254 and 2, 3, 4 missing.
        assert_eq!(l.counts(SystemId(1)), (7, 5));
        // The same frame again (two links merged upstream) and one reordered: no loss.
        feed(&mut l, [5, 4, 6]);
        assert_eq!(l.counts(SystemId(1)), (10, 5));
        // Another component and another link count apart, and add up for the system.
        l.frame(LinkId(1), SystemId(1), ComponentId(1), 100);
        l.frame(LinkId(1), SystemId(1), ComponentId(1), 102);
        l.frame(LinkId(0), SystemId(1), ComponentId(191), 7);
        assert_eq!(l.counts(SystemId(1)), (13, 6));
        assert_eq!(l.counts(SystemId(2)), (0, 0));
    }
}
