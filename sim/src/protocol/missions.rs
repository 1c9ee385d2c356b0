//! The mission micro-service (contract §6): upload, download, clear, set current.
//!
//! Only the flight plan (`MAV_MISSION_TYPE_MISSION`) is stored. Geofence and rally lists read
//! back empty, clear and empty uploads of them are accepted, and a non-empty upload of one is
//! refused with `MAV_MISSION_UNSUPPORTED`; every reply carries the request's mission type, as
//! MAVSDK and pymavlink match replies on it.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MISSION_ACK_DATA,
    MISSION_COUNT_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_DATA,
    MISSION_REQUEST_INT_DATA,
};

use super::{Dest, LinkId, Outgoing, SimVehicle};
use crate::autopilot::geo::{deg_to_e7, e7_to_deg};
use crate::autopilot::mission::MissionItem;
use crate::autopilot::Flavor;

/// Re-request a missing item after this long without progress...
const UPLOAD_RETRY_US: u64 = 1_500_000;
/// ...this many times, then give up.
const UPLOAD_RETRIES: u8 = 5;

/// Frames whose x/y are latitude/longitude.
fn is_global(frame: u32) -> bool {
    matches!(frame, 0 | 3 | 5 | 6 | 10 | 11)
}

/// Frames whose x/y are metres (·1e4 in the INT form).
fn is_local(frame: u32) -> bool {
    matches!(frame, 1 | 4 | 7 | 8 | 9 | 12..=21)
}

#[derive(Debug, Clone)]
struct Upload {
    link: LinkId,
    peer: (u8, u8),
    count: u16,
    next: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
    last_us: u64,
    retries: u8,
    /// Answer with MISSION_REQUEST_INT (else MISSION_REQUEST).
    int: bool,
}

/// The stored mission (in its INT wire form, for download) and an upload in progress.
#[derive(Debug, Clone, Default)]
pub(super) struct MissionStore {
    items: Vec<MISSION_ITEM_INT_DATA>,
    upload: Option<Upload>,
}

fn to_int(d: &MISSION_ITEM_DATA) -> MISSION_ITEM_INT_DATA {
    let f = d.frame as u32;
    let (x, y) = if is_global(f) {
        (deg_to_e7(f64::from(d.x)), deg_to_e7(f64::from(d.y)))
    } else if is_local(f) {
        (
            (f64::from(d.x) * 1e4).round() as i32,
            (f64::from(d.y) * 1e4).round() as i32,
        )
    } else {
        (d.x.round() as i32, d.y.round() as i32)
    };
    MISSION_ITEM_INT_DATA {
        param1: d.param1,
        param2: d.param2,
        param3: d.param3,
        param4: d.param4,
        x,
        y,
        z: d.z,
        seq: d.seq,
        command: d.command,
        target_system: d.target_system,
        target_component: d.target_component,
        frame: d.frame,
        current: d.current,
        autocontinue: d.autocontinue,
        mission_type: d.mission_type,
    }
}

fn to_float(d: &MISSION_ITEM_INT_DATA) -> MISSION_ITEM_DATA {
    let f = d.frame as u32;
    let (x, y) = if is_global(f) {
        (e7_to_deg(d.x) as f32, e7_to_deg(d.y) as f32)
    } else if is_local(f) {
        (
            (f64::from(d.x) * 1e-4) as f32,
            (f64::from(d.y) * 1e-4) as f32,
        )
    } else {
        (d.x as f32, d.y as f32)
    };
    MISSION_ITEM_DATA {
        param1: d.param1,
        param2: d.param2,
        param3: d.param3,
        param4: d.param4,
        x,
        y,
        z: d.z,
        seq: d.seq,
        command: d.command,
        target_system: d.target_system,
        target_component: d.target_component,
        frame: d.frame,
        current: d.current,
        autocontinue: d.autocontinue,
        mission_type: d.mission_type,
    }
}

fn to_autopilot(d: &MISSION_ITEM_INT_DATA) -> MissionItem {
    let f = d.frame as u32;
    let (x, y) = if is_global(f) {
        (e7_to_deg(d.x), e7_to_deg(d.y))
    } else if is_local(f) {
        (f64::from(d.x) * 1e-4, f64::from(d.y) * 1e-4)
    } else {
        (f64::from(d.x), f64::from(d.y))
    };
    MissionItem {
        seq: d.seq,
        command: (d.command as u32).min(u32::from(u16::MAX)) as u16,
        frame: f.min(255) as u8,
        params: [d.param1, d.param2, d.param3, d.param4],
        x,
        y,
        z: f64::from(d.z),
        autocontinue: d.autocontinue != 0,
    }
}

const PLAN: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

fn ack(peer: (u8, u8), result: MavMissionResult, mission_type: MavMissionType) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: peer.0,
        target_component: peer.1,
        mavtype: result,
        mission_type,
        ..Default::default()
    })
}

/// Uploads are of the flight plan only, so requests for items are too.
fn request(peer: (u8, u8), seq: u16, int: bool) -> MavMessage {
    if int {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: peer.0,
            target_component: peer.1,
            mission_type: PLAN,
        })
    } else {
        MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
            seq,
            target_system: peer.0,
            target_component: peer.1,
            mission_type: PLAN,
        })
    }
}

impl SimVehicle {
    /// The mission as a client downloads it. ArduPilot reports home as item 0.
    fn download_items(&self) -> Vec<MISSION_ITEM_INT_DATA> {
        let mut items = self.mission.items.clone();
        if self.flavor == Flavor::ArduPilot {
            let h = self.ap.home_geo();
            #[allow(deprecated)]
            let frame = MavFrame::MAV_FRAME_GLOBAL_INT;
            let home = MISSION_ITEM_INT_DATA {
                x: deg_to_e7(h.lat_deg),
                y: deg_to_e7(h.lon_deg),
                z: h.alt_m as f32,
                seq: 0,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame,
                autocontinue: 1,
                ..Default::default()
            };
            if items.is_empty() {
                items.push(home);
            } else {
                items[0] = home;
            }
        }
        items
    }

    fn commit_mission(&mut self, items: Vec<MISSION_ITEM_INT_DATA>) {
        let ap_items = items.iter().map(to_autopilot).collect();
        self.mission.items = items;
        self.ap.set_mission(ap_items);
    }

    pub(super) fn handle_mission(
        &mut self,
        now_us: u64,
        link: LinkId,
        sender: (u8, u8),
        msg: &MavMessage,
        out: &mut Vec<Outgoing>,
    ) {
        let reply = match msg {
            MavMessage::MISSION_COUNT(d) => self.upload_start(now_us, link, sender, d),
            MavMessage::MISSION_ITEM_INT(d) => self.upload_item(now_us, sender, d.clone()),
            MavMessage::MISSION_ITEM(d) => self.upload_item(now_us, sender, to_int(d)),
            MavMessage::MISSION_REQUEST_LIST(d) => {
                let count = if d.mission_type == PLAN {
                    self.download_items().len() as u16
                } else {
                    0
                };
                Some(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count,
                    target_system: sender.0,
                    target_component: sender.1,
                    mission_type: d.mission_type,
                    ..Default::default()
                }))
            }
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq, mission_type, ..
            }) => Some(self.download_item(sender, *seq, *mission_type, true)),
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq, mission_type, ..
            }) => Some(self.download_item(sender, *seq, *mission_type, false)),
            MavMessage::MISSION_CLEAR_ALL(d) => {
                // MAV_MISSION_TYPE_ALL clears the plan too; fence and rally lists are empty.
                if matches!(d.mission_type, PLAN | MavMissionType::MAV_MISSION_TYPE_ALL) {
                    self.mission.upload = None;
                    self.commit_mission(Vec::new());
                }
                Some(ack(
                    sender,
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                    d.mission_type,
                ))
            }
            // Accepted: the MISSION_CURRENT event goes out with the other events.
            MavMessage::MISSION_SET_CURRENT(d) => (!self.ap.mission_set_current(d.seq))
                .then(|| ack(sender, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, PLAN)),
            // The client's ACK closes a download; nothing to keep.
            _ => None,
        };
        if let Some(m) = reply {
            out.push(Outgoing {
                dest: Dest::Link(link),
                msg: m,
            });
        }
    }

    /// MISSION_COUNT: an empty plan clears it at once, otherwise the upload starts with a
    /// request for item 0. Other mission types (fence, rally) take only an empty list.
    fn upload_start(
        &mut self,
        now_us: u64,
        link: LinkId,
        sender: (u8, u8),
        d: &MISSION_COUNT_DATA,
    ) -> Option<MavMessage> {
        if d.mission_type != PLAN {
            let result = if d.count == 0 {
                MavMissionResult::MAV_MISSION_ACCEPTED
            } else {
                MavMissionResult::MAV_MISSION_UNSUPPORTED
            };
            return Some(ack(sender, result, d.mission_type));
        }
        if d.count == 0 {
            self.mission.upload = None;
            self.commit_mission(Vec::new());
            return Some(ack(sender, MavMissionResult::MAV_MISSION_ACCEPTED, PLAN));
        }
        let int = self.mission_request_int;
        self.mission.upload = Some(Upload {
            link,
            peer: sender,
            count: d.count,
            next: 0,
            items: Vec::with_capacity(usize::from(d.count)),
            last_us: now_us,
            retries: 0,
            int,
        });
        Some(request(sender, 0, int))
    }

    /// One uploaded item: the request for the next one, or the final ACK.
    fn upload_item(
        &mut self,
        now_us: u64,
        sender: (u8, u8),
        item: MISSION_ITEM_INT_DATA,
    ) -> Option<MavMessage> {
        // Not uploading (e.g. an old-style guided "goto" item): ignore.
        let up = self.mission.upload.as_mut()?;
        if up.peer != sender || item.mission_type != PLAN {
            return None;
        }
        if item.seq < up.next {
            // A duplicate of an item we have: the request for `next` is already out.
            return None;
        }
        if item.seq > up.next {
            return Some(request(up.peer, up.next, up.int));
        }
        up.items.push(item);
        up.next += 1;
        up.last_us = now_us;
        up.retries = 0;
        if up.next < up.count {
            return Some(request(up.peer, up.next, up.int));
        }
        let up = self.mission.upload.take()?;
        self.commit_mission(up.items);
        Some(ack(sender, MavMissionResult::MAV_MISSION_ACCEPTED, PLAN))
    }

    /// The downloaded item `seq` (as MISSION_ITEM_INT when `int`, else MISSION_ITEM), or an
    /// INVALID_SEQUENCE ack.
    fn download_item(
        &self,
        sender: (u8, u8),
        seq: u16,
        mission_type: MavMissionType,
        int: bool,
    ) -> MavMessage {
        let items = if mission_type == PLAN {
            self.download_items()
        } else {
            Vec::new()
        };
        let Some(item) = items.get(usize::from(seq)) else {
            return ack(
                sender,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                mission_type,
            );
        };
        let mut item = item.clone();
        item.target_system = sender.0;
        item.target_component = sender.1;
        item.mission_type = PLAN;
        item.current = u8::from(usize::from(item.seq) == usize::from(self.ap.mission_current()));
        if int {
            MavMessage::MISSION_ITEM_INT(item)
        } else {
            MavMessage::MISSION_ITEM(to_float(&item))
        }
    }

    /// Re-request a stalled upload item, and give up after a few tries.
    pub(super) fn mission_timeouts(&mut self, now_us: u64, out: &mut Vec<Outgoing>) {
        let Some(up) = self.mission.upload.as_mut() else {
            return;
        };
        if now_us.saturating_sub(up.last_us) < UPLOAD_RETRY_US {
            return;
        }
        if up.retries >= UPLOAD_RETRIES {
            let (link, peer) = (up.link, up.peer);
            self.mission.upload = None;
            out.push(Outgoing {
                dest: Dest::Link(link),
                msg: ack(
                    peer,
                    MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                    PLAN,
                ),
            });
            return;
        }
        up.retries += 1;
        up.last_us = now_us;
        out.push(Outgoing {
            dest: Dest::Link(up.link),
            msg: request(up.peer, up.next, up.int),
        });
    }
}
