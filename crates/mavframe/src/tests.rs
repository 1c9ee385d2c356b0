use super::*;
use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};
use mavlink::{MavHeader, Message};

fn frame(sys: u8, comp: u8, seq: u8) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    let header = MavHeader {
        system_id: u32::from(sys),
        component_id: comp,
        sequence: seq,
    };
    raw.serialize_message(header, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    raw.raw_bytes().to_vec()
}

fn key(p: &str) -> SigningKey {
    SigningKey::from_passphrase(p).expect("valid passphrase")
}

/// SHA-256("abc") from FIPS 180-2, appendix B.1.
const SHA256_ABC: &str = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn key_is_sha256_of_the_trimmed_passphrase() {
    assert_eq!(hex(key("abc").bytes()), SHA256_ABC);
    // The file's newline (and CRLF) is not part of the passphrase.
    assert_eq!(key("abc\n"), key("abc"));
    assert_eq!(key("  abc\r\n"), key("abc"));
    assert_ne!(key("abd"), key("abc"));
    assert_eq!(
        SigningKey::from_passphrase(" \n"),
        Err(PassphraseError::Empty)
    );
    assert_eq!(
        SigningKey::from_passphrase("two words"),
        Err(PassphraseError::Whitespace)
    );
    assert_eq!(
        SigningKey::from_passphrase("clé"),
        Err(PassphraseError::NotAscii)
    );
    assert!(!format!("{:?}", key("abc")).contains("ba78"));
}

#[cfg(unix)]
#[test]
fn key_file_readable_by_others_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("mavframe-key-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("key");
    std::fs::write(&path, "abc\n").expect("write");
    for mode in [0o644, 0o640, 0o604, 0o660] {
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).expect("chmod");
        let e = SigningKey::load(&path).expect_err("refused");
        let text = e.to_string();
        assert!(matches!(e, KeyError::Permissions { .. }), "{text}");
        assert!(text.contains(&path.display().to_string()), "{text}");
        assert!(text.contains("chmod 600"), "{text}");
    }
    for mode in [0o600, 0o400] {
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).expect("chmod");
        assert_eq!(SigningKey::load(&path).expect("accepted"), key("abc"));
    }
    let missing = dir.join("nope");
    let e = SigningKey::load(&missing).expect_err("missing");
    assert!(e.to_string().contains("nope"), "{e}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn signed_frames_verify_and_keep_their_message() {
    let now = 1_000_000_000;
    let mut tx = Signing::new(key("abc"), 3);
    let mut rx = Signing::new(key("abc"), 0);
    let plain = frame(1, 1, 0);
    let signed = tx.sign_at(&plain, now).expect("signs");
    assert_eq!(signed.len(), plain.len() + SIGNATURE_LEN);
    assert_eq!(signed[2] & IFLAG_SIGNED, IFLAG_SIGNED);
    // rust-mavlink's own parser accepts the patched CRC and reads the same message back.
    let raw = raw_of(&signed).expect("fits");
    assert!(raw.has_valid_crc::<MavMessage>());
    assert_eq!(raw.signature_link_id(), 3);
    assert_eq!(raw.signature_timestamp(), now);
    assert_eq!(rx.verify_at(&signed, now), Verdict::Signed);
    assert_eq!(rx.verify_at(&plain, now), Verdict::Unsigned);
    let mut other = Signing::new(key("abd"), 3);
    let forged = other.sign_at(&plain, now + 5).expect("signs");
    assert_eq!(rx.verify_at(&forged, now), Verdict::BadSignature);
    let mut tampered = tx.sign_at(&plain, now).expect("signs");
    tampered[12] ^= 1; // a payload byte
    assert_eq!(rx.verify_at(&tampered, now), Verdict::BadSignature);
    assert_eq!(
        rx.verify_at(&signed[..signed.len() - 1], now),
        Verdict::BadSignature
    );
    let back = MavMessage::parse(mavlink::MavlinkVersion::V2, 0, raw.payload());
    assert!(matches!(back, Ok(MavMessage::HEARTBEAT(_))));
}

#[test]
fn replays_are_refused_per_stream() {
    let now = 5_000_000_000;
    let mut tx = Signing::new(key("abc"), 1);
    let mut rx = Signing::new(key("abc"), 0);
    let a = tx.sign_at(&frame(1, 1, 0), now).expect("signs");
    let b = tx.sign_at(&frame(1, 1, 1), now).expect("signs");
    assert_eq!(rx.verify_at(&b, now), Verdict::Signed);
    // Same bytes again, and an older frame of the same stream: replays.
    assert_eq!(rx.verify_at(&b, now), Verdict::Replay);
    assert_eq!(rx.verify_at(&a, now), Verdict::Replay);
    // Another component is another stream; its first frame may be a little older...
    let c = tx.sign_at(&frame(1, 2, 0), now).expect("signs");
    assert_eq!(rx.verify_at(&c, now), Verdict::Signed);
    // ...but not more than a minute older than the newest timestamp known.
    let mut late = Signing::new(key("abc"), 1);
    let old = late
        .sign_at(&frame(9, 1, 0), now - NEW_STREAM_WINDOW - 10)
        .expect("signs");
    assert_eq!(rx.verify_at(&old, now), Verdict::Replay);
    let recent = late
        .sign_at(&frame(8, 1, 0), now - NEW_STREAM_WINDOW + 10)
        .expect("signs");
    assert_eq!(rx.verify_at(&recent, now), Verdict::Signed);
    // A refused frame does not move the stream on.
    assert_eq!(rx.verify_at(&a, now), Verdict::Replay);
}

#[test]
fn our_timestamps_strictly_increase() {
    let mut tx = Signing::new(key("abc"), 1).with_initial_timestamp(100);
    let f = frame(1, 1, 0);
    let stamps: Vec<u64> = [50, 50, 50, 400, 10]
        .iter()
        .map(|&now| {
            let s = tx.sign_at(&f, now).expect("signs");
            raw_of(&s).expect("fits").signature_timestamp()
        })
        .collect();
    assert_eq!(stamps, vec![101, 102, 103, 400, 401]);
    // Re-signing a signed frame (a forwarded one) replaces its signature.
    let once = tx.sign_at(&f, 0).expect("signs");
    let twice = tx.sign_at(&once, 0).expect("re-signs");
    assert_eq!(twice.len(), once.len());
    let mut rx = Signing::new(key("abc"), 0);
    assert_eq!(rx.verify_at(&twice, 0), Verdict::Signed);
    assert!(tx.sign_at(&f[..f.len() - 1], 0).is_none());
    assert!(timestamp_now() > 3_500_000_000_000 / 10); // after 2016
}
