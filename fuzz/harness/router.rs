//! Router decisions on arbitrary frames and link changes: a frame is never sent back where it
//! came from, only to links the router has, and the daemon's own (sys, comp) is an echo.

use arbitrary::{Result, Unstructured};
use hyperpatrol::link::{LinkId, Router};
use hyperpatrol::mavio::{ComponentId, FrameDecoder, FrameHeader, SystemId, Target};

const OWN: (u8, u8) = (199, 191);

fn target(u: &mut Unstructured<'_>) -> Result<Target> {
    Ok(match u.int_in_range(0..=2u8)? {
        0 => Target::Broadcast,
        1 => Target::System(SystemId(u.arbitrary()?)),
        _ => Target::Component(SystemId(u.arbitrary()?), ComponentId(u.arbitrary()?)),
    })
}

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    let mut r = Router::new(SystemId(OWN.0), ComponentId(OWN.1));
    let mut dec = FrameDecoder::new();
    while !u.is_empty() {
        let link = LinkId(u.int_in_range(0..=5u16)?);
        match u.int_in_range(0..=9u8)? {
            0 => r.add_link(link),
            1 => r.remove_link(link),
            2 => {
                let (s, c) = (SystemId(u.arbitrary()?), ComponentId(u.arbitrary()?));
                r.learn(link, s, c);
            }
            3 => {
                // A real frame through the framer, then routed as the hub routes it.
                let len = u.int_in_range(0..=300usize)?;
                let bytes = u.bytes(len.min(u.len()))?;
                let mut frames = Vec::new();
                dec.decode_datagram(bytes, &mut frames);
                for f in frames {
                    check(&mut r, link, &f.header, f.target());
                }
            }
            _ => {
                let header = FrameHeader {
                    system: SystemId(u.arbitrary()?),
                    component: ComponentId(u.arbitrary()?),
                    sequence: u.arbitrary()?,
                };
                let t = target(u)?;
                check(&mut r, link, &header, t);
                let _ = r.destinations(t, Some(link));
                let _ = r.is_local(t);
            }
        }
    }
    Ok(())
}

fn check(r: &mut Router, link: LinkId, header: &FrameHeader, t: Target) {
    let known_link = r.links().contains(&link);
    let d = r.incoming(link, header, t);
    if (header.system.0, header.component.0) == OWN {
        assert!(d.echo, "own id not treated as an echo");
    }
    assert!(!d.forward.contains(&link), "sent back to {link:?}");
    for l in &d.forward {
        assert!(
            r.links().contains(l),
            "forwarded to a link it does not have"
        );
    }
    let mut sorted = d.forward.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), d.forward.len(), "forwarded twice");
    let _ = known_link;
}

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let _ = run(&mut Unstructured::new(data));
}
