//! The daemon's framer on datagrams (UDP): the input is split into datagrams at 0xA5 0x5A
//! pairs. Frames never span datagrams, every byte is a frame's or counted as garbage, and the
//! tlog form of any input (a frame or not) is either refused or a whole valid frame.

use hyperpatrol::mavio::FrameDecoder;
use hyperpatrol::record::tlog_form;

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let mut dec = FrameDecoder::new();
    let mut out = Vec::new();
    let mut start = 0;
    let mut datagrams = Vec::new();
    for i in 1..data.len() {
        if data[i - 1] == 0xA5 && data[i] == 0x5A {
            datagrams.push(&data[start..i - 1]);
            start = i + 1;
        }
    }
    datagrams.push(&data[start.min(data.len())..]);
    for d in datagrams {
        let before = dec.counts();
        out.clear();
        dec.decode_datagram(d, &mut out);
        let after = dec.counts();
        let in_frames: usize = out.iter().map(|f| f.raw.len()).sum();
        let garbage = (after.garbage_bytes - before.garbage_bytes) as usize;
        assert_eq!(in_frames + garbage, d.len(), "every byte accounted for");
        assert_eq!(dec.buffered(), 0, "nothing waits after a datagram");
        for f in &out {
            if let Some(t) = tlog_form(&f.raw) {
                assert!(t.len() >= 12);
            }
        }
        if let Some(t) = tlog_form(d) {
            // Accepted as a tlog entry: the framer must see exactly that one parsed frame.
            let mut again = FrameDecoder::new();
            let mut one = Vec::new();
            again.decode_datagram(&t, &mut one);
            assert_eq!(one.len(), 1);
            assert!(one[0].msg.is_some());
            assert_eq!(one[0].raw.len(), t.len());
        }
    }
}
