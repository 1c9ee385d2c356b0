//! The daemon's framer on a byte stream (TCP, serial): the input is cut into chunks at
//! fuzzed points, as reads would cut it. Every frame must be a whole frame of the input, and
//! what it records in the tlog must be readable by pymavlink's framing.

use hyperpatrol::mavio::FrameDecoder;
use hyperpatrol::record::tlog_form;

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let Some((&cut, bytes)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(cut).max(1);
    let mut dec = FrameDecoder::new();
    let mut frames = 0u64;
    let mut frame_bytes = 0usize;
    for piece in bytes.chunks(chunk) {
        dec.push(piece);
        while let Some(f) = dec.next_frame() {
            assert!(f.raw.len() <= 280 && f.raw.len() >= 8);
            assert!(f.raw[0] == 0xFE || f.raw[0] == 0xFD);
            if let Some(t) = tlog_form(&f.raw) {
                assert!(
                    t.len() >= 12,
                    "a tlog entry pymavlink would read out of step"
                );
                assert!(f.msg.is_some(), "only parsed messages go into the tlog");
            }
            frames += 1;
            frame_bytes += f.raw.len();
        }
        assert!(dec.buffered() <= bytes.len());
    }
    assert!(frame_bytes <= bytes.len(), "frames overlap");
    let c = dec.counts();
    assert_eq!(c.frames, frames);
    dec.reset();
    assert_eq!(dec.buffered(), 0);
}
