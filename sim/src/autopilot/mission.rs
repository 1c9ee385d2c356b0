//! Mission items and the executor that flies them in AUTO / AUTO.MISSION.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::geo::GeoPoint;
use super::{
    Autopilot, Behavior, Event, Flavor, LandState, RtlPhase, RtlState, Setpoint, Severity,
};

/// MAV_CMD numbers the executor understands.
pub mod cmd {
    pub const NAV_WAYPOINT: u16 = 16;
    pub const NAV_LOITER_UNLIM: u16 = 17;
    pub const NAV_LOITER_TURNS: u16 = 18;
    pub const NAV_LOITER_TIME: u16 = 19;
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    pub const NAV_LAND: u16 = 21;
    pub const NAV_TAKEOFF: u16 = 22;
    pub const NAV_SPLINE_WAYPOINT: u16 = 82;
    pub const DO_JUMP: u16 = 177;
    pub const DO_CHANGE_SPEED: u16 = 178;
}

/// One stored mission item, with positions already in degrees (global frames) or metres
/// (local frames) whatever the wire form (MISSION_ITEM or MISSION_ITEM_INT) was.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionItem {
    pub seq: u16,
    pub command: u16,
    /// MAV_FRAME number.
    pub frame: u8,
    pub params: [f32; 4],
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub autocontinue: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Phase {
    /// The current item has not been started.
    #[default]
    Begin,
    Goto {
        target: Vector3<f64>,
        radius: f64,
        hold_s: f64,
        forever: bool,
    },
    Holding {
        target: Vector3<f64>,
        until_us: Option<u64>,
    },
    Takeoff {
        target: Vector3<f64>,
    },
    /// Flying to the landing point at the current altitude.
    Approach {
        target: Vector3<f64>,
        radius: f64,
    },
    Landing(LandState),
    Rtl(RtlState),
}

/// Progress through the mission.
#[derive(Debug, Clone, Default)]
pub struct MissionRun {
    /// Sequence number of the current item.
    pub current: usize,
    /// Ran past the last item.
    pub finished: bool,
    phase: Phase,
    /// DO_JUMP repeats left, by the jump item's index.
    jumps: HashMap<usize, i64>,
    /// Where the last navigation item left the vehicle (held at the end).
    last_target: Option<Vector3<f64>>,
}

impl MissionRun {
    pub fn restart_at(&mut self, seq: usize) {
        self.current = seq;
        self.finished = false;
        self.phase = Phase::Begin;
    }

    pub fn in_takeoff(&self) -> bool {
        matches!(self.phase, Phase::Takeoff { .. })
    }

    pub fn in_landing(&self) -> bool {
        matches!(
            self.phase,
            Phase::Landing(_)
                | Phase::Rtl(RtlState {
                    phase: RtlPhase::Land(_),
                    ..
                })
        )
    }
}

fn pos_sp(target: Vector3<f64>, yaw: f64) -> Setpoint {
    Setpoint {
        pos: Some(target),
        vel: None,
        acc: None,
        yaw: Some(yaw),
        yaw_rate: None,
    }
}

impl Autopilot {
    /// Position of a navigation item, NED from the origin. Latitude/longitude 0 (and, in
    /// relative frames, altitude 0) mean "where the vehicle is", as ArduPilot reads them.
    fn item_position(&self, item: &MissionItem) -> Option<Vector3<f64>> {
        let here = self.frame.to_geo(&self.pos());
        match item.frame {
            0 | 3 | 5 | 6 | 10 | 11 => {
                let (lat, lon) = if item.x == 0.0 && item.y == 0.0 {
                    (here.lat_deg, here.lon_deg)
                } else {
                    (item.x, item.y)
                };
                let alt = match item.frame {
                    0 | 5 => item.z,
                    _ if item.z == 0.0 => here.alt_m,
                    3 | 6 => self.home_geo().alt_m + item.z,
                    _ => self.frame.origin().alt_m + item.z,
                };
                let p = GeoPoint {
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: alt,
                };
                (lat.is_finite() && lon.is_finite() && alt.is_finite())
                    .then(|| self.frame.to_ned(&p))
            }
            1 => {
                let v = Vector3::new(item.x, item.y, item.z);
                v.iter().all(|c| c.is_finite()).then_some(v)
            }
            _ => None,
        }
    }

    /// Whether a navigation item's position counts as reached. PX4: mission_block.cpp,
    /// is_mission_item_reached_or_completed: a multicopter is there when within the acceptance
    /// radius horizontally (param 2, else NAV_ACC_RAD) and within NAV_MC_ALT_RAD vertically.
    fn waypoint_reached(&self, here: Vector3<f64>, target: Vector3<f64>, radius: f64) -> bool {
        match self.flavor {
            Flavor::ArduPilot => (here - target).norm() <= radius,
            Flavor::Px4 => {
                (here.xy() - target.xy()).norm() <= radius
                    && (here.z - target.z).abs() <= self.tuning.takeoff_alt_rad
            }
        }
    }

    /// How far below its target a mission take-off counts as reached. PX4: mission_block.cpp,
    /// is_mission_item_reached_or_completed (NAV_CMD_TAKEOFF, rotary wing): NAV_MC_ALT_RAD, or
    /// half the take-off height when that is smaller; altitude only.
    fn takeoff_item_alt_rad(&self, target: Vector3<f64>) -> f64 {
        match self.flavor {
            Flavor::ArduPilot => 0.5,
            Flavor::Px4 => {
                let rad = self.tuning.takeoff_alt_rad;
                let height = self.home_ned.z - target.z;
                if height > 0.0 && height < rad {
                    height / 2.0
                } else {
                    rad
                }
            }
        }
    }

    fn mission_reached(&mut self, idx: usize) {
        self.events.push(Event::MissionItemReached(idx as u16));
        self.mission_advance();
    }

    fn mission_advance(&mut self) {
        self.run.current += 1;
        self.run.phase = Phase::Begin;
        if self.run.current < self.mission_items.len() {
            self.events
                .push(Event::MissionCurrent(self.run.current as u16));
        }
    }

    /// A mission LAND (or RTL) item touched down: the item is reached and the mission is over.
    pub(super) fn mission_landed(&mut self) {
        let idx = self.run.current;
        self.events.push(Event::MissionItemReached(idx as u16));
        self.run.phase = Phase::Begin;
        self.run.current = (idx + 1).min(self.mission_items.len());
        self.run.finished = true;
        self.text(Severity::Info, "Mission: landed, mission complete");
    }

    fn mission_finish(&mut self) {
        self.run.finished = true;
        self.text(Severity::Info, "Mission: complete");
        let target = self.run.last_target;
        // PX4: the navigator loiters at the end of a mission; whether v1.15 also leaves
        // AUTO.MISSION for AUTO.LOITER was not checked (§7).
        if self.flavor == Flavor::Px4 {
            self.enter_behavior(Behavior::Hold);
        }
        if let Some(t) = target {
            self.hold_pos = t;
        }
    }

    /// Start the current item: set its phase, or execute it at once (DO_* items).
    fn mission_begin_item(&mut self, idx: usize, item: &MissionItem) {
        let p1 = f64::from(item.params[0]);
        let p2 = f64::from(item.params[1]);
        match item.command {
            cmd::NAV_WAYPOINT
            | cmd::NAV_SPLINE_WAYPOINT
            | cmd::NAV_LOITER_UNLIM
            | cmd::NAV_LOITER_TIME
            | cmd::NAV_LOITER_TURNS => {
                let Some(target) = self.item_position(item) else {
                    self.text(
                        Severity::Warning,
                        format!("Mission: item {idx} has no position, skipped"),
                    );
                    self.mission_advance();
                    return;
                };
                let radius = if item.command == cmd::NAV_WAYPOINT && p2.is_finite() && p2 > 0.0 {
                    p2
                } else {
                    self.tuning.wp_radius
                };
                let hold_s = match item.command {
                    cmd::NAV_WAYPOINT | cmd::NAV_LOITER_TIME if p1.is_finite() => p1.max(0.0),
                    _ => 0.0,
                };
                self.run.last_target = Some(target);
                self.run.phase = Phase::Goto {
                    target,
                    radius: radius.max(0.1),
                    hold_s,
                    forever: item.command == cmd::NAV_LOITER_UNLIM,
                };
            }
            cmd::NAV_TAKEOFF => {
                let alt = match item.frame {
                    0 | 5 => item.z - self.home_geo().alt_m,
                    _ => item.z,
                };
                let alt = if alt.is_finite() && alt > 0.5 {
                    alt
                } else {
                    self.tuning.takeoff_alt.max(1.0)
                };
                let target = self.takeoff_point(alt);
                self.run.last_target = Some(target);
                self.run.phase = Phase::Takeoff { target };
            }
            cmd::NAV_LAND => {
                let here = self.pos();
                let landing_point = if item.x != 0.0 || item.y != 0.0 {
                    self.item_position(item)
                        .map(|t| Vector3::new(t.x, t.y, here.z))
                } else {
                    None
                };
                self.run.phase = match landing_point {
                    Some(target) => Phase::Approach {
                        target,
                        radius: 1.0,
                    },
                    None => Phase::Landing(self.land_here()),
                };
            }
            cmd::NAV_RETURN_TO_LAUNCH => {
                self.run.phase = Phase::Rtl(self.rtl_begin());
            }
            cmd::DO_CHANGE_SPEED => {
                let kind = if p1.is_finite() && p1 >= 0.0 {
                    p1 as u32
                } else {
                    1
                };
                // A bad speed item is skipped, as the real stacks do.
                let _ = self.change_speed(kind, p2);
                self.mission_advance();
            }
            cmd::DO_JUMP => {
                let target = if p1.is_finite() && p1 >= 0.0 {
                    p1 as usize
                } else {
                    usize::MAX
                };
                let repeats = if p2.is_finite() { p2 as i64 } else { 0 };
                let left = self.run.jumps.entry(idx).or_insert(repeats);
                if *left != 0 && target < self.mission_items.len() {
                    if *left > 0 {
                        *left -= 1;
                    }
                    self.run.current = target;
                    self.run.phase = Phase::Begin;
                    self.events.push(Event::MissionCurrent(target as u16));
                } else {
                    self.mission_advance();
                }
            }
            _ => self.mission_advance(),
        }
    }

    /// Setpoint of the mission executor for this step.
    pub(super) fn mission_setpoint(&mut self, dt: f64) -> Setpoint {
        // DO_* items take no time: run a bounded number of them per step.
        for _ in 0..32 {
            if self.run.finished {
                return self.hold_setpoint();
            }
            let idx = self.run.current;
            let Some(item) = self.mission_items.get(idx).cloned() else {
                self.mission_finish();
                return self.hold_setpoint();
            };
            let here = self.pos();
            let yaw = self.yaw_hold;
            match self.run.phase {
                Phase::Begin => self.mission_begin_item(idx, &item),
                Phase::Goto {
                    target,
                    radius,
                    hold_s,
                    forever,
                } => {
                    self.start_flying();
                    if !self.waypoint_reached(here, target, radius) {
                        return pos_sp(target, yaw);
                    }
                    if forever || hold_s > 0.0 {
                        let until_us =
                            (!forever).then(|| self.now_us.saturating_add((hold_s * 1e6) as u64));
                        self.run.phase = Phase::Holding { target, until_us };
                        return pos_sp(target, yaw);
                    }
                    self.mission_reached(idx);
                }
                Phase::Holding { target, until_us } => {
                    if until_us.is_some_and(|u| self.now_us >= u) {
                        self.mission_reached(idx);
                    } else {
                        return pos_sp(target, yaw);
                    }
                }
                Phase::Takeoff { target } => {
                    self.start_flying();
                    if here.z > target.z + self.takeoff_item_alt_rad(target) {
                        return pos_sp(target, yaw);
                    }
                    self.mission_reached(idx);
                }
                Phase::Approach { target, radius } => {
                    self.start_flying();
                    if (here.xy() - target.xy()).norm() > radius {
                        return pos_sp(target, yaw);
                    }
                    self.run.phase = Phase::Landing(LandState {
                        x: target.x,
                        y: target.y,
                        z: here.z,
                    });
                }
                Phase::Landing(mut l) => {
                    let sp = self.land_step(&mut l, dt);
                    self.run.phase = Phase::Landing(l);
                    return sp;
                }
                Phase::Rtl(mut st) => {
                    if !self.flying && !matches!(st.phase, RtlPhase::Land(_)) {
                        if self.on_ground() {
                            st.phase = RtlPhase::Land(self.land_here());
                        } else {
                            self.start_flying();
                        }
                    }
                    let sp = self.rtl_step(&mut st, dt);
                    self.run.phase = Phase::Rtl(st);
                    return sp;
                }
            }
        }
        self.hold_setpoint()
    }
}
