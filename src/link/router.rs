//! MAVLink routing between links, sans IO (after the mavlink.io routing guide and
//! mavlink-router's "known components" tables).
//!
//! * The router learns, from every frame received, on which link its sender (system,
//!   component) lives.
//! * Broadcasts (no target field, or target_system 0) go to every link but the one they came
//!   in on, and are delivered locally.
//! * A message for a system goes only to the links where that system was seen; if it names a
//!   component that was seen somewhere, only to the links where that component was seen (a
//!   component never heard directly, e.g. a gimbal behind the autopilot, is reached through
//!   its system's links).
//! * Nothing goes back out of the link it came in on; targeted messages to a system never seen
//!   are not forwarded at all.
//! * Messages for the daemon's own component (or own system with component 0) are delivered
//!   locally; frames that claim to come *from* the daemon's own ids are echoes or duplicate ids
//!   and are dropped unlearned.

use std::collections::HashMap;

use super::sequence::SequenceLoss;
use super::LinkId;
use crate::mavio::{ComponentId, FrameHeader, SystemId, Target};

/// What to do with one incoming frame.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Decision {
    /// Links to forward the frame to (never the incoming one).
    pub forward: Vec<LinkId>,
    /// Whether the daemon itself should see it.
    pub local: bool,
    /// The frame claimed the daemon's own (system, component): dropped.
    pub echo: bool,
}

/// The routing table: which (system, component) was seen on which link.
#[derive(Debug, Clone)]
pub struct Router {
    own_system: SystemId,
    own_component: ComponentId,
    links: Vec<LinkId>,
    seen: HashMap<SystemId, HashMap<ComponentId, Vec<LinkId>>>,
    /// Systems the daemon drives: frames other systems address to them are seen locally too
    /// (a GCS commanding a vehicle directly is a takeover), and their own frames are never
    /// dropped on the way to the daemon.
    watched: Vec<SystemId>,
    /// Frames received and lost per sender, from their sequence numbers.
    sequences: SequenceLoss,
}

impl Router {
    /// An empty router for a daemon with the given own ids.
    pub fn new(own_system: SystemId, own_component: ComponentId) -> Self {
        Self {
            own_system,
            own_component,
            links: Vec::new(),
            seen: HashMap::new(),
            watched: Vec::new(),
            sequences: SequenceLoss::default(),
        }
    }

    /// Frames of `system` received and lost on the way so far (every link and component).
    pub fn sequence_counts(&self, system: SystemId) -> (u64, u64) {
        self.sequences.counts(system)
    }

    /// Watches a system the daemon drives (see the field's doc).
    pub fn watch(&mut self, system: SystemId) {
        if !self.watched.contains(&system) {
            self.watched.push(system);
        }
    }

    /// Whether `system` is one the daemon drives.
    pub fn is_watched(&self, system: SystemId) -> bool {
        self.watched.contains(&system)
    }

    /// A frame from someone else addressed to a watched system.
    fn for_watched(&self, target: Target, sender: SystemId) -> bool {
        match target {
            Target::System(s) | Target::Component(s, _) => s != sender && self.is_watched(s),
            Target::Broadcast => false,
        }
    }

    /// Registers a link (broadcasts go to every registered link).
    pub fn add_link(&mut self, link: LinkId) {
        if !self.links.contains(&link) {
            self.links.push(link);
        }
    }

    /// Forgets a link and every route through it.
    pub fn remove_link(&mut self, link: LinkId) {
        self.links.retain(|&l| l != link);
        for comps in self.seen.values_mut() {
            for links in comps.values_mut() {
                links.retain(|&l| l != link);
            }
            comps.retain(|_, links| !links.is_empty());
        }
        self.seen.retain(|_, comps| !comps.is_empty());
    }

    /// The registered links.
    pub fn links(&self) -> &[LinkId] {
        &self.links
    }

    /// Records that (system, component) talks on `link`, if the router has that link: a frame
    /// still in flight from a removed link must not bring it back as a route (later frames
    /// would be forwarded into nothing).
    pub fn learn(&mut self, link: LinkId, system: SystemId, component: ComponentId) {
        if !self.links.contains(&link) {
            return;
        }
        let links = self
            .seen
            .entry(system)
            .or_default()
            .entry(component)
            .or_default();
        if !links.contains(&link) {
            links.push(link);
        }
    }

    /// Links on which `system` was seen (any component), in first-seen order.
    pub fn system_links(&self, system: SystemId) -> Vec<LinkId> {
        let mut out = Vec::new();
        if let Some(comps) = self.seen.get(&system) {
            for links in comps.values() {
                for &l in links {
                    if !out.contains(&l) {
                        out.push(l);
                    }
                }
            }
        }
        out.sort();
        out
    }

    /// Links on which exactly (system, component) was seen.
    pub fn component_links(&self, system: SystemId, component: ComponentId) -> Vec<LinkId> {
        self.seen
            .get(&system)
            .and_then(|c| c.get(&component))
            .cloned()
            .unwrap_or_default()
    }

    /// Every (system, component) seen, with its links (for status displays).
    pub fn known(&self) -> Vec<(SystemId, ComponentId, Vec<LinkId>)> {
        let mut v: Vec<_> = self
            .seen
            .iter()
            .flat_map(|(s, comps)| comps.iter().map(|(c, l)| (*s, *c, l.clone())))
            .collect();
        v.sort();
        v
    }

    /// Links a message with this target goes to (outgoing or forwarded), minus `exclude`.
    pub fn destinations(&self, target: Target, exclude: Option<LinkId>) -> Vec<LinkId> {
        let mut links = match target {
            Target::Broadcast => self.links.clone(),
            Target::System(s) => self.system_links(s),
            Target::Component(s, c) => {
                let exact = self.component_links(s, c);
                if exact.is_empty() {
                    self.system_links(s)
                } else {
                    exact
                }
            }
        };
        if let Some(x) = exclude {
            links.retain(|&l| l != x);
        }
        links
    }

    /// Whether a message with this target is for the daemon itself.
    pub fn is_local(&self, target: Target) -> bool {
        match target {
            Target::Broadcast => true,
            Target::System(s) => s == self.own_system,
            Target::Component(s, c) => s == self.own_system && c == self.own_component,
        }
    }

    /// Learns the sender of a frame received on `link` and decides where it goes.
    pub fn incoming(&mut self, link: LinkId, header: &FrameHeader, target: Target) -> Decision {
        if header.system == self.own_system && header.component == self.own_component {
            return Decision {
                echo: true,
                ..Decision::default()
            };
        }
        self.learn(link, header.system, header.component);
        self.sequences
            .frame(link, header.system, header.component, header.sequence);
        let local = self.is_local(target) || self.for_watched(target, header.system);
        let forward = match target {
            // Exactly for us: nobody else needs it.
            Target::Component(..) if self.is_local(target) => Vec::new(),
            _ => self.destinations(target, Some(link)),
        };
        Decision {
            forward,
            local,
            echo: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OWN: SystemId = SystemId(250);
    const ME: ComponentId = ComponentId::ONBOARD_COMPUTER;

    fn h(s: u8, c: u8) -> FrameHeader {
        FrameHeader {
            system: SystemId(s),
            component: ComponentId(c),
            sequence: 0,
        }
    }

    fn three() -> Router {
        let mut r = Router::new(OWN, ME);
        for i in 0..3 {
            r.add_link(LinkId(i));
        }
        // Vehicle 1 on link 0, vehicle 2 on link 1, GCS 255 on link 2.
        r.incoming(LinkId(0), &h(1, 1), Target::Broadcast);
        r.incoming(LinkId(1), &h(2, 1), Target::Broadcast);
        r.incoming(LinkId(2), &h(255, 190), Target::Broadcast);
        r
    }

    #[test]
    fn frames_for_a_watched_vehicle_are_also_seen_locally() {
        let mut r = three();
        r.watch(SystemId(1));
        // The GCS commands vehicle 1 directly: forwarded to it, and the daemon sees it.
        let d = r.incoming(
            LinkId(2),
            &h(255, 190),
            Target::Component(SystemId(1), ComponentId(1)),
        );
        assert_eq!(d.forward, vec![LinkId(0)]);
        assert!(d.local);
        // Vehicle 2 is not watched: forwarded only.
        let d = r.incoming(
            LinkId(2),
            &h(255, 190),
            Target::Component(SystemId(2), ComponentId(1)),
        );
        assert!(!d.local);
        // Vehicle 1's own frames to the GCS are not the daemon's business.
        let d = r.incoming(
            LinkId(0),
            &h(1, 1),
            Target::Component(SystemId(255), ComponentId(190)),
        );
        assert!(!d.local);
    }

    #[test]
    fn broadcast_goes_everywhere_but_source() {
        let mut r = three();
        let d = r.incoming(LinkId(0), &h(1, 1), Target::Broadcast);
        assert_eq!(d.forward, vec![LinkId(1), LinkId(2)]);
        assert!(d.local);
    }

    #[test]
    fn targeted_goes_only_where_seen() {
        let mut r = three();
        let d = r.incoming(
            LinkId(2),
            &h(255, 190),
            Target::Component(SystemId(2), ComponentId(1)),
        );
        assert_eq!(d.forward, vec![LinkId(1)]);
        assert!(!d.local);
        // System-wide target.
        let d = r.incoming(LinkId(2), &h(255, 190), Target::System(SystemId(1)));
        assert_eq!(d.forward, vec![LinkId(0)]);
        // Unknown system: nowhere.
        let d = r.incoming(LinkId(2), &h(255, 190), Target::System(SystemId(9)));
        assert!(d.forward.is_empty());
        // Never back to the source, even if the target was seen there too.
        r.learn(LinkId(2), SystemId(2), ComponentId(1));
        let d = r.incoming(
            LinkId(2),
            &h(255, 190),
            Target::Component(SystemId(2), ComponentId(1)),
        );
        assert_eq!(d.forward, vec![LinkId(1)]);
    }

    #[test]
    fn unseen_component_falls_back_to_system() {
        let mut r = three();
        let d = r.incoming(
            LinkId(2),
            &h(255, 190),
            Target::Component(SystemId(1), ComponentId(154)),
        );
        assert_eq!(d.forward, vec![LinkId(0)]);
    }

    #[test]
    fn local_delivery_and_echo() {
        let mut r = three();
        let d = r.incoming(LinkId(2), &h(255, 190), Target::Component(OWN, ME));
        assert!(d.local);
        assert!(d.forward.is_empty());
        let d = r.incoming(LinkId(2), &h(255, 190), Target::System(OWN));
        assert!(d.local);
        let d = r.incoming(
            LinkId(2),
            &h(255, 190),
            Target::Component(SystemId(1), ComponentId(1)),
        );
        assert!(!d.local);
        let d = r.incoming(LinkId(0), &h(OWN.0, ME.0), Target::Broadcast);
        assert!(d.echo && d.forward.is_empty() && !d.local);
        assert!(r.component_links(OWN, ME).is_empty());
    }

    #[test]
    fn shared_system_id_routes_to_autopilot() {
        // Companion sharing its vehicle's sysid 1: (1,1) is the autopilot on link 0.
        let mut r = Router::new(SystemId(1), ME);
        r.add_link(LinkId(0));
        r.add_link(LinkId(1));
        r.incoming(LinkId(0), &h(1, 1), Target::Broadcast);
        let d = r.incoming(
            LinkId(1),
            &h(255, 190),
            Target::Component(SystemId(1), ComponentId(1)),
        );
        assert_eq!(d.forward, vec![LinkId(0)]);
        assert!(!d.local);
        let d = r.incoming(LinkId(1), &h(255, 190), Target::System(SystemId(1)));
        assert_eq!(d.forward, vec![LinkId(0)]);
        assert!(d.local);
    }

    #[test]
    fn remove_link_forgets_routes() {
        let mut r = three();
        r.remove_link(LinkId(1));
        assert!(r.system_links(SystemId(2)).is_empty());
        assert_eq!(r.links(), &[LinkId(0), LinkId(2)]);
        assert_eq!(
            r.destinations(Target::Broadcast, None),
            vec![LinkId(0), LinkId(2)]
        );
    }
}
