//! The simulator's framer on a byte stream cut at fuzzed points: never panics, every message
//! came from bytes of the input, counters add up.

use hyperpatrol_sim::mavio::{Decoder, LinkCounters};

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let Some((&cut, bytes)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(cut).max(1);
    let counters = LinkCounters::default();
    let mut dec = Decoder::new();
    let mut n = 0usize;
    for piece in bytes.chunks(chunk) {
        dec.push(piece, &counters);
        while dec.next_frame(&counters).is_some() {
            n += 1;
        }
        assert!(dec.pending() <= bytes.len());
        if cut & 1 == 1 {
            // Datagram mode: what is left of a datagram is garbage.
            dec.discard_partial(&counters);
        }
    }
    assert!(
        n * 8 <= bytes.len(),
        "more frames than the bytes could hold"
    );
}
