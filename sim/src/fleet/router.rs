//! Which vehicles hear which links: a frame for system N goes only to vehicle N, and only on
//! a link vehicle N is attached to.

use std::collections::HashMap;

use mavlink::Message;

use crate::mavio::MavMessage;
use crate::protocol::LinkId;

/// Which vehicles hear which links.
#[derive(Debug, Default, Clone)]
pub struct Router {
    by_sysid: HashMap<u8, usize>,
    link_vehicles: HashMap<LinkId, Vec<usize>>,
    vehicle_links: Vec<Vec<LinkId>>,
}

impl Router {
    /// A router for vehicles with these system ids (index = vehicle index).
    pub fn new(sysids: &[u8]) -> Router {
        Router {
            by_sysid: sysids.iter().enumerate().map(|(i, s)| (*s, i)).collect(),
            link_vehicles: HashMap::new(),
            vehicle_links: vec![Vec::new(); sysids.len()],
        }
    }

    pub fn attach(&mut self, vehicle: usize, link: LinkId) {
        let vs = self.link_vehicles.entry(link).or_default();
        if !vs.contains(&vehicle) {
            vs.push(vehicle);
            vs.sort_unstable();
        }
        if let Some(ls) = self.vehicle_links.get_mut(vehicle) {
            if !ls.contains(&link) {
                ls.push(link);
            }
        }
    }

    /// Vehicles (indices) that must handle `msg` received on `link`.
    pub fn inbound_targets(&self, link: LinkId, msg: &MavMessage) -> Vec<usize> {
        let Some(on_link) = self.link_vehicles.get(&link) else {
            return Vec::new();
        };
        match msg.target_system_id() {
            Some(t) if t != 0 => match self.by_sysid.get(&t) {
                Some(i) if on_link.contains(i) => vec![*i],
                _ => Vec::new(),
            },
            _ => on_link.clone(),
        }
    }

    /// Links of a vehicle (in attachment order).
    pub fn links_of(&self, vehicle: usize) -> &[LinkId] {
        self.vehicle_links
            .get(vehicle)
            .map(Vec::as_slice)
            .unwrap_or(&[])
    }

    pub fn is_attached(&self, vehicle: usize, link: LinkId) -> bool {
        self.links_of(vehicle).contains(&link)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, HEARTBEAT_DATA};

    fn cmd(target: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: target,
            ..Default::default()
        })
    }

    #[test]
    fn routing_by_target_system() {
        let mut r = Router::new(&[1, 2, 3]);
        let own = [LinkId(0), LinkId(1), LinkId(2)];
        for (i, l) in own.iter().enumerate() {
            r.attach(i, *l);
        }
        let shared = LinkId(3);
        for i in 0..3 {
            r.attach(i, shared);
        }
        assert_eq!(r.inbound_targets(shared, &cmd(2)), vec![1]);
        assert_eq!(r.inbound_targets(shared, &cmd(0)), vec![0, 1, 2]);
        assert_eq!(
            r.inbound_targets(shared, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())),
            vec![0, 1, 2]
        );
        // A vehicle's own link does not carry commands for another vehicle.
        assert!(r.inbound_targets(own[0], &cmd(2)).is_empty());
        assert_eq!(r.inbound_targets(own[0], &cmd(1)), vec![0]);
        assert_eq!(r.inbound_targets(own[0], &cmd(0)), vec![0]);
        assert!(r.inbound_targets(LinkId(9), &cmd(0)).is_empty());
        assert_eq!(r.links_of(1), &[LinkId(1), shared]);
    }
}
