//! Inputs the fuzz targets (fuzz/, see BENCHMARKS.md "Robustness") found to break a property,
//! replayed through the same public API so they stay fixed.

use hyperpatrol::link::{LinkId, Router};
use hyperpatrol::mavio::{ComponentId, FrameHeader, SystemId, Target};

fn hdr(system: u8, component: u8) -> FrameHeader {
    FrameHeader {
        system: SystemId(system),
        component: ComponentId(component),
        sequence: 0,
    }
}

/// fuzz target `router`: a frame that arrived on a link the router does not have (removed, or
/// never added) taught it a route there, and later frames were forwarded to that link.
#[test]
fn router_never_forwards_to_a_link_it_does_not_have() {
    let mut r = Router::new(SystemId(199), ComponentId(191));
    r.add_link(LinkId(0));
    r.add_link(LinkId(1));
    r.incoming(LinkId(1), &hdr(7, 1), Target::Broadcast);
    r.remove_link(LinkId(1));
    // Still in flight from the removed link, and one from a link never added.
    r.incoming(LinkId(1), &hdr(7, 1), Target::Broadcast);
    r.incoming(LinkId(4), &hdr(8, 1), Target::Broadcast);
    for target in [
        Target::System(SystemId(7)),
        Target::Component(SystemId(8), ComponentId(1)),
    ] {
        let d = r.incoming(LinkId(0), &hdr(255, 190), target);
        assert!(
            d.forward.is_empty(),
            "{target:?} forwarded to {:?}",
            d.forward
        );
    }
    // Nor through `learn` itself (the second input the target found).
    r.learn(LinkId(2), SystemId(9), ComponentId(1));
    let d = r.incoming(LinkId(0), &hdr(255, 190), Target::System(SystemId(9)));
    assert!(d.forward.is_empty(), "forwarded to {:?}", d.forward);
    assert_eq!(r.links(), &[LinkId(0)]);
}
