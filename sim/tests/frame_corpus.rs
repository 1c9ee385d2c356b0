//! The shared frame corpus (`tests/data/frames/corpus.txt` at the workspace root, made by the
//! daemon's `tests/frame_corpus.rs`) through the simulator's framer.
//!
//! The simulator's verdicts (third column), each frame pushed as one datagram and read with
//! `Decoder::next_datagram_frame`:
//! * `frame`: decoded to a message (any bytes before it count as garbage);
//! * `reject`: no message, a parse error counted, every byte garbage (bad CRC, unknown message
//!   id, unknown incompatibility flag, payload that does not parse);
//! * `cut`: no message and every byte garbage; on a stream the bytes wait for the rest.
//!
//! Signed frames decode without a key; with the corpus key they are accepted and unsigned
//! ones refused, as ArduPilot does.

use std::path::PathBuf;

use hyperpatrol_sim::mavio::{Decoder, LinkCounters, MavMessage, SigningKey, SimSigning};

/// The key the daemon's corpus generator signs `signed_v2` with.
const CORPUS_KEY: [u8; 32] = [7; 32];

/// The corpus: (name, simulator verdict, bytes).
fn read_corpus() -> Vec<(String, String, Vec<u8>)> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/frames/corpus.txt");
    let text = std::fs::read_to_string(&path).expect("tests/data/frames/corpus.txt");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 4, "corpus line {l:?}");
            let bytes = (0..f[3].len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&f[3][i..i + 2], 16).expect("hex"))
                .collect();
            (f[0].to_string(), f[2].to_string(), bytes)
        })
        .collect()
}

fn entry<'a>(corpus: &'a [(String, String, Vec<u8>)], name: &str) -> &'a [u8] {
    corpus
        .iter()
        .find(|e| e.0 == name)
        .map(|e| &e.2[..])
        .unwrap_or_else(|| panic!("corpus has no {name}"))
}

#[test]
fn the_simulator_framer_gives_each_frame_its_verdict() {
    let corpus = read_corpus();
    assert!(corpus.len() >= 9, "{} entries", corpus.len());
    for (name, verdict, bytes) in &corpus {
        let c = LinkCounters::default();
        let mut d = Decoder::new();
        d.push(bytes, &c);
        let got = d.next_datagram_frame(&c, None);
        assert!(
            d.next_datagram_frame(&c, None).is_none(),
            "{name}: one frame at most"
        );
        assert_eq!(d.pending(), 0, "{name}: a datagram leaves nothing pending");
        match verdict.as_str() {
            "frame" => {
                let f = got.unwrap_or_else(|| panic!("{name}: no frame"));
                assert!(matches!(f.msg, MavMessage::HEARTBEAT(_)), "{name}");
                let s = c.snapshot();
                assert_eq!(s.rx_frames, 1, "{name}");
                assert!(s.garbage_bytes < bytes.len() as u64, "{name}: {s}");
            }
            "reject" => {
                assert!(got.is_none(), "{name}");
                let s = c.snapshot();
                assert!(s.parse_errors >= 1, "{name}: {s}");
                assert_eq!(s.garbage_bytes, bytes.len() as u64, "{name}: {s}");
            }
            "cut" => {
                assert!(got.is_none(), "{name}");
                assert_eq!(c.snapshot().garbage_bytes, bytes.len() as u64, "{name}");
                let mut stream = Decoder::new();
                stream.push(bytes, &c);
                assert!(stream.next_frame(&c).is_none(), "{name}");
                assert_eq!(stream.pending(), bytes.len(), "{name}: a stream waits");
            }
            other => panic!("{name}: unknown simulator verdict {other:?}"),
        }
    }
}

#[test]
fn with_a_key_signed_frames_pass_and_unsigned_ones_are_refused() {
    let corpus = read_corpus();
    let signing = SimSigning::new(Some(SigningKey::from_bytes(CORPUS_KEY)));
    let c = LinkCounters::default();
    let mut d = Decoder::new();
    d.push(entry(&corpus, "signed_v2"), &c);
    assert!(d.next_frame_signed(&c, Some(&signing)).is_some());
    d.push(entry(&corpus, "heartbeat_v2"), &c);
    assert!(d.next_frame_signed(&c, Some(&signing)).is_none());
    assert_eq!(c.snapshot().signature_rejects, 1);
}
