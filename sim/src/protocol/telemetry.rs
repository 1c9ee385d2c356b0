//! Telemetry: which messages stream on which link at which rate, and how each is built
//! (contract §2 and §3).

use mavlink::dialects::ardupilotmega::{
    EkfStatusFlags, GpsFixType, MavAutopilot, MavBatteryFunction, MavBatteryType, MavFrame,
    MavLandedState, MavMessage, MavModeFlag, MavProtocolCapability, MavState, MavSysStatusSensor,
    MavType, MavVtolState, PositionTargetTypemask, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA,
    AUTOPILOT_VERSION_DATA, BATTERY_STATUS_DATA, EKF_STATUS_REPORT_DATA, EXTENDED_SYS_STATE_DATA,
    GLOBAL_POSITION_INT_DATA, GPS_GLOBAL_ORIGIN_DATA, GPS_RAW_INT_DATA, HEARTBEAT_DATA,
    HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA,
    POSITION_TARGET_GLOBAL_INT_DATA, POSITION_TARGET_LOCAL_NED_DATA, SYSTEM_TIME_DATA,
    SYS_STATUS_DATA, TIMESYNC_DATA, VFR_HUD_DATA,
};

use super::{Dest, Outgoing, SimVehicle};
use crate::autopilot::boot::BootStage;
use crate::autopilot::geo::deg_to_e7;
use crate::autopilot::{Behavior, Flavor, LandedState};

/// The messages the vehicle can stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Telem {
    Heartbeat,
    SysStatus,
    SystemTime,
    GpsRawInt,
    Attitude,
    AttitudeQuaternion,
    LocalPositionNed,
    GlobalPositionInt,
    MissionCurrent,
    GpsGlobalOrigin,
    VfrHud,
    PositionTargetLocalNed,
    PositionTargetGlobalInt,
    Timesync,
    BatteryStatus,
    EkfStatusReport,
    HomePosition,
    ExtendedSysState,
}

/// MAV_DATA_STREAM group numbers (REQUEST_DATA_STREAM.req_stream_id).
const STREAM_ALL: u32 = 0;
const STREAM_EXTENDED_STATUS: u32 = 2;
const STREAM_POSITION: u32 = 6;
const STREAM_EXTRA1: u32 = 10;
const STREAM_EXTRA2: u32 = 11;
const STREAM_EXTRA3: u32 = 12;

impl Telem {
    pub const ALL: [Telem; 18] = [
        Telem::Heartbeat,
        Telem::SysStatus,
        Telem::SystemTime,
        Telem::GpsRawInt,
        Telem::Attitude,
        Telem::AttitudeQuaternion,
        Telem::LocalPositionNed,
        Telem::GlobalPositionInt,
        Telem::MissionCurrent,
        Telem::GpsGlobalOrigin,
        Telem::VfrHud,
        Telem::PositionTargetLocalNed,
        Telem::PositionTargetGlobalInt,
        Telem::Timesync,
        Telem::BatteryStatus,
        Telem::EkfStatusReport,
        Telem::HomePosition,
        Telem::ExtendedSysState,
    ];

    fn index(self) -> usize {
        self as usize
    }

    pub fn msg_id(self) -> u32 {
        match self {
            Telem::Heartbeat => 0,
            Telem::SysStatus => 1,
            Telem::SystemTime => 2,
            Telem::GpsRawInt => 24,
            Telem::Attitude => 30,
            Telem::AttitudeQuaternion => 31,
            Telem::LocalPositionNed => 32,
            Telem::GlobalPositionInt => 33,
            Telem::MissionCurrent => 42,
            Telem::GpsGlobalOrigin => 49,
            Telem::VfrHud => 74,
            Telem::PositionTargetLocalNed => 85,
            Telem::PositionTargetGlobalInt => 87,
            Telem::Timesync => 111,
            Telem::BatteryStatus => 147,
            Telem::EkfStatusReport => 193,
            Telem::HomePosition => 242,
            Telem::ExtendedSysState => 245,
        }
    }

    pub fn from_msg_id(id: u32) -> Option<Telem> {
        Telem::ALL.into_iter().find(|t| t.msg_id() == id)
    }

    /// Interval used for "0 = default" in SET_MESSAGE_INTERVAL and for the default set.
    pub fn default_interval_us(self) -> u64 {
        let hz = match self {
            Telem::Heartbeat | Telem::SystemTime | Telem::MissionCurrent | Telem::BatteryStatus => {
                1.0
            }
            Telem::EkfStatusReport | Telem::ExtendedSysState | Telem::GpsGlobalOrigin => 1.0,
            Telem::SysStatus | Telem::PositionTargetLocalNed | Telem::PositionTargetGlobalInt => {
                2.0
            }
            Telem::GpsRawInt => 5.0,
            Telem::VfrHud => 4.0,
            Telem::Attitude
            | Telem::AttitudeQuaternion
            | Telem::LocalPositionNed
            | Telem::GlobalPositionInt => 10.0,
            Telem::HomePosition => 0.5,
            Telem::Timesync => 0.1,
        };
        (1e6 / hz) as u64
    }

    /// In the flavour's default set (PX4 always; ArduPilot with `stream_by_default`)?
    fn in_default_set(self, flavor: Flavor) -> bool {
        match self {
            Telem::GpsGlobalOrigin => false,
            Telem::EkfStatusReport => flavor == Flavor::ArduPilot,
            // PX4: mavlink_main.cpp configure_streams: HOME_POSITION at 0.5 Hz in the default set.
            Telem::HomePosition => flavor == Flavor::Px4,
            _ => true,
        }
    }

    /// The ArduPilot stream group the message belongs to.
    fn ardupilot_group(self) -> Option<u32> {
        match self {
            Telem::SysStatus
            | Telem::GpsRawInt
            | Telem::MissionCurrent
            | Telem::PositionTargetGlobalInt
            | Telem::ExtendedSysState => Some(STREAM_EXTENDED_STATUS),
            Telem::GlobalPositionInt | Telem::LocalPositionNed | Telem::PositionTargetLocalNed => {
                Some(STREAM_POSITION)
            }
            Telem::Attitude | Telem::AttitudeQuaternion => Some(STREAM_EXTRA1),
            Telem::VfrHud => Some(STREAM_EXTRA2),
            Telem::SystemTime | Telem::BatteryStatus | Telem::EkfStatusReport => {
                Some(STREAM_EXTRA3)
            }
            Telem::Heartbeat | Telem::Timesync | Telem::HomePosition | Telem::GpsGlobalOrigin => {
                None
            }
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    interval_us: Option<u64>,
    next_due_us: u64,
}

/// Stream schedule of one link.
#[derive(Debug, Clone)]
pub(super) struct LinkStreams {
    pub id: super::LinkId,
    slots: [Slot; Telem::ALL.len()],
}

impl LinkStreams {
    pub fn new(id: super::LinkId, flavor: Flavor, defaults: bool) -> LinkStreams {
        let mut slots = [Slot::default(); Telem::ALL.len()];
        for t in Telem::ALL {
            let on = matches!(t, Telem::Heartbeat | Telem::Timesync)
                || (defaults && t.in_default_set(flavor));
            if on {
                slots[t.index()].interval_us = Some(t.default_interval_us());
            }
        }
        LinkStreams { id, slots }
    }

    pub fn interval_us(&self, t: Telem) -> Option<u64> {
        self.slots[t.index()].interval_us
    }

    /// SET_MESSAGE_INTERVAL semantics: −1 stop, 0 default, else µs.
    pub fn set_interval(&mut self, t: Telem, interval_us: i64, now_us: u64) {
        let slot = &mut self.slots[t.index()];
        slot.interval_us = match interval_us {
            i if i < 0 => None,
            0 => Some(t.default_interval_us()),
            i => Some((i as u64).max(1_000)),
        };
        slot.next_due_us = now_us;
    }

    /// REQUEST_DATA_STREAM: `rate_hz` 0 stops the group.
    pub fn request_data_stream(&mut self, group: u32, rate_hz: u16, now_us: u64) {
        for t in Telem::ALL {
            let Some(g) = t.ardupilot_group() else {
                continue;
            };
            if group == STREAM_ALL || group == g {
                let slot = &mut self.slots[t.index()];
                slot.interval_us = (rate_hz > 0).then(|| 1_000_000 / u64::from(rate_hz));
                slot.next_due_us = now_us;
            }
        }
    }

    /// Streams due now; advances their schedule.
    fn due(&mut self, now_us: u64, buf: &mut Vec<Telem>) {
        buf.clear();
        for t in Telem::ALL {
            let slot = &mut self.slots[t.index()];
            let Some(iv) = slot.interval_us else {
                continue;
            };
            if now_us >= slot.next_due_us {
                buf.push(t);
                // Keep the cadence, but never burst to catch up after a long gap.
                slot.next_due_us = if now_us - slot.next_due_us >= iv {
                    now_us.saturating_add(iv)
                } else {
                    slot.next_due_us.saturating_add(iv)
                };
            }
        }
    }
}

/// SYS_STATUS sensor bits of contract §3 (present = enabled = health once ready).
const SENSORS: u32 = 0x1
    | 0x2
    | 0x4
    | 0x8
    | 0x20
    | 0x400
    | 0x800
    | 0x1000
    | 0x2000
    | 0x4000
    | 0x8000
    | 0x200000
    | 0x2000000
    | 0x10000000;
const SENSOR_GPS: u32 = 0x20;
const SENSOR_PREARM: u32 = 0x1000_0000;
/// 3-D gyro, accelerometer and magnetometer: healthy once the attitude is aligned.
const SENSOR_IMU: u32 = 0x1 | 0x2 | 0x4;

/// SYS_STATUS health bits at a boot stage: the IMU once the attitude is aligned, the GPS with
/// its 3-D fix, the pre-arm bit (what MAVSDK's `is_armable` reads) once pre-arm passes.
fn sensor_health(stage: BootStage) -> u32 {
    let mut health = SENSORS & !(SENSOR_GPS | SENSOR_PREARM | SENSOR_IMU);
    if stage >= BootStage::Attitude {
        health |= SENSOR_IMU;
    }
    if stage >= BootStage::GpsFix {
        health |= SENSOR_GPS;
    }
    if stage == BootStage::Ready {
        health |= SENSOR_PREARM;
    }
    health
}

pub(super) fn mission_current(seq: u16) -> MavMessage {
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
        seq,
        ..Default::default()
    })
}

pub(super) fn mission_item_reached(seq: u16) -> MavMessage {
    MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq })
}

fn sat_i16(v: f64) -> i16 {
    v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

fn sat_u16(v: f64) -> u16 {
    v.round().clamp(0.0, f64::from(u16::MAX)) as u16
}

fn sat_i32(v: f64) -> i32 {
    v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// Heading in [0, 360) degrees from a yaw in radians.
fn heading_deg(yaw: f64) -> f64 {
    yaw.to_degrees().rem_euclid(360.0)
}

impl SimVehicle {
    /// SYSTEM_TIME.time_unix_usec: the fleet's shared simulated UTC clock. ArduPilot takes its
    /// UTC from the GPS (AP_RTC), so it reports 0 until the 3-D fix; PX4 SITL has the host's
    /// clock from boot.
    pub(super) fn utc_usec(&self, now_us: u64) -> u64 {
        if self.flavor == Flavor::ArduPilot && self.ap.boot_stage() < BootStage::GpsFix {
            return 0;
        }
        self.unix_time_at_boot_us.saturating_add(now_us)
    }

    pub(super) fn heartbeat(&self) -> MavMessage {
        let mode = self.ap.mode();
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.ap.armed() {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        match mode.behavior {
            Behavior::Manual => base |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
            Behavior::Hold => {
                base |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
            }
            _ => {
                base |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
                // PX4: commander get_mavlink_mode_and_state (mavlink streams/HEARTBEAT.hpp):
                // AUTO_ENABLED in auto and offboard states.
                if self.flavor == Flavor::Px4 {
                    base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
                }
            }
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode.custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: match self.flavor {
                Flavor::ArduPilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                Flavor::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
            },
            base_mode: base,
            system_status: if self.ap.armed() {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    pub(super) fn autopilot_version(&self) -> MavMessage {
        let encoding = match self.flavor {
            // PX4: mavlink_main.cpp send_autopilot_capabilities: PARAM_ENCODE_BYTEWISE.
            Flavor::Px4 => MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
            Flavor::ArduPilot => MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
        };
        let caps = encoding
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2;
        // Version words: major<<24 | minor<<16 | patch<<8 | 255 (official release).
        let flight_sw_version = match self.flavor {
            Flavor::ArduPilot => (4 << 24) | (5 << 16) | (7 << 8) | 255,
            Flavor::Px4 => (1 << 24) | (15 << 16) | (255),
        };
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: caps,
            uid: 0x4850_0000_0000_0000 | u64::from(self.sysid),
            flight_sw_version,
            middleware_sw_version: 0,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: 0,
            product_id: 0,
            flight_custom_version: *b"hpsim\0\0\0",
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
            ..Default::default()
        })
    }

    /// Build one telemetry message from the current state; `None` when it has nothing to say
    /// yet (no position before the GPS fix, no target when not flying one).
    pub(super) fn build(&mut self, t: Telem, now_us: u64) -> Option<MavMessage> {
        match t {
            Telem::Heartbeat
            | Telem::SysStatus
            | Telem::SystemTime
            | Telem::BatteryStatus
            | Telem::EkfStatusReport
            | Telem::ExtendedSysState
            | Telem::Timesync
            | Telem::MissionCurrent => self.status_message(t, now_us),
            Telem::GpsRawInt | Telem::Attitude | Telem::AttitudeQuaternion => {
                self.sensor_message(t, now_us)
            }
            Telem::LocalPositionNed
            | Telem::GlobalPositionInt
            | Telem::GpsGlobalOrigin
            | Telem::VfrHud
            | Telem::HomePosition => self.position_message(t, now_us),
            Telem::PositionTargetLocalNed | Telem::PositionTargetGlobalInt => {
                self.target_message(t, now_us)
            }
        }
    }

    /// Heartbeat, SYS_STATUS, SYSTEM_TIME, battery, EKF and landed state: what says whether the
    /// vehicle is healthy and ready.
    fn status_message(&mut self, t: Telem, now_us: u64) -> Option<MavMessage> {
        let time_boot_ms = (now_us / 1000) as u32;
        let stage = self.ap.boot_stage();
        let positioned = self.ap.boot_stage() >= BootStage::Origin;
        Some(match t {
            Telem::Heartbeat => self.heartbeat(),
            Telem::SysStatus => {
                let health = sensor_health(stage);
                let b = self.ap.battery();
                // PX4: mavlink streams/SYS_STATUS.hpp: the pre-arm bit is set in health only
                // (v1.15.4 SITL, measured 2026-12-23); ArduPilot declares it present too.
                let declared = match self.flavor {
                    Flavor::Px4 => SENSORS & !SENSOR_PREARM,
                    Flavor::ArduPilot => SENSORS,
                };
                MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                    onboard_control_sensors_present: MavSysStatusSensor::from_bits_retain(declared),
                    onboard_control_sensors_enabled: MavSysStatusSensor::from_bits_retain(declared),
                    onboard_control_sensors_health: MavSysStatusSensor::from_bits_retain(health),
                    load: 200,
                    voltage_battery: sat_u16(b.voltage() * 1000.0),
                    current_battery: sat_i16(b.current_a * 100.0),
                    battery_remaining: b.remaining_pct().round() as i8,
                    ..Default::default()
                })
            }
            Telem::SystemTime => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                time_unix_usec: self.utc_usec(now_us),
                time_boot_ms,
            }),
            Telem::BatteryStatus => {
                let b = self.ap.battery();
                let cell_mv = sat_u16(b.voltage() / 4.0 * 1000.0);
                let mut voltages = [u16::MAX; 10];
                voltages[..4].fill(cell_mv);
                MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                    current_consumed: sat_i32(b.used_mah),
                    energy_consumed: -1,
                    temperature: i16::MAX,
                    voltages,
                    current_battery: sat_i16(b.current_a * 100.0),
                    id: 0,
                    battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                    mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                    battery_remaining: b.remaining_pct().round() as i8,
                    ..Default::default()
                })
            }
            Telem::EkfStatusReport => {
                let flags = if stage == BootStage::Initialising {
                    EkfStatusFlags::empty()
                } else if positioned {
                    EkfStatusFlags::EKF_ATTITUDE
                        | EkfStatusFlags::EKF_VELOCITY_HORIZ
                        | EkfStatusFlags::EKF_VELOCITY_VERT
                        | EkfStatusFlags::EKF_POS_HORIZ_REL
                        | EkfStatusFlags::EKF_POS_HORIZ_ABS
                        | EkfStatusFlags::EKF_POS_VERT_ABS
                        | EkfStatusFlags::EKF_PRED_POS_HORIZ_REL
                        | EkfStatusFlags::EKF_PRED_POS_HORIZ_ABS
                } else {
                    EkfStatusFlags::EKF_ATTITUDE
                        | EkfStatusFlags::EKF_VELOCITY_VERT
                        | EkfStatusFlags::EKF_POS_VERT_ABS
                        | EkfStatusFlags::EKF_CONST_POS_MODE
                };
                MavMessage::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
                    velocity_variance: 0.05,
                    pos_horiz_variance: 0.05,
                    pos_vert_variance: 0.05,
                    compass_variance: 0.02,
                    terrain_alt_variance: 0.0,
                    flags,
                    ..Default::default()
                })
            }
            Telem::ExtendedSysState => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: match self.ap.landed_state() {
                    LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                    LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                    LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                    LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
                },
            }),
            Telem::Timesync => MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: (now_us as i64).saturating_mul(1000),
                ..Default::default()
            }),
            Telem::MissionCurrent => mission_current(self.ap.mission_current()),
            _ => return None,
        })
    }

    /// GPS and attitude: raw sensor-like messages.
    fn sensor_message(&mut self, t: Telem, now_us: u64) -> Option<MavMessage> {
        let time_boot_ms = (now_us / 1000) as u32;
        let stage = self.ap.boot_stage();
        let frame = *self.ap.local_frame();
        let s = self.ap.truth().clone();
        Some(match t {
            Telem::GpsRawInt => {
                if stage >= BootStage::GpsFix {
                    let gps = self.ap.gps_position();
                    let g = frame.to_geo(&gps);
                    let speed = s.vel.xy().norm();
                    let cog = if speed > 0.2 {
                        sat_u16(heading_deg(s.vel.y.atan2(s.vel.x)) * 100.0) % 36000
                    } else {
                        u16::MAX
                    };
                    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                        time_usec: now_us,
                        lat: deg_to_e7(g.lat_deg),
                        lon: deg_to_e7(g.lon_deg),
                        alt: sat_i32(g.alt_m * 1000.0),
                        eph: 70,
                        epv: 110,
                        vel: sat_u16(speed * 100.0),
                        cog,
                        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                        satellites_visible: 12,
                        ..Default::default()
                    })
                } else {
                    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                        time_usec: now_us,
                        eph: u16::MAX,
                        epv: u16::MAX,
                        cog: u16::MAX,
                        fix_type: GpsFixType::GPS_FIX_TYPE_NO_FIX,
                        satellites_visible: 3,
                        ..Default::default()
                    })
                }
            }
            Telem::Attitude => {
                let (roll, pitch, yaw) = self.ap.euler();
                MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms,
                    roll: roll as f32,
                    pitch: pitch as f32,
                    yaw: yaw as f32,
                    rollspeed: s.rates.x as f32,
                    pitchspeed: s.rates.y as f32,
                    yawspeed: s.rates.z as f32,
                })
            }
            Telem::AttitudeQuaternion => {
                let q = s.att.quaternion();
                MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms,
                    q1: q.w as f32,
                    q2: q.i as f32,
                    q3: q.j as f32,
                    q4: q.k as f32,
                    rollspeed: s.rates.x as f32,
                    pitchspeed: s.rates.y as f32,
                    yawspeed: s.rates.z as f32,
                    ..Default::default()
                })
            }
            _ => return None,
        })
    }

    /// Position estimates, home and origin: nothing before the EKF origin is set.
    fn position_message(&mut self, t: Telem, now_us: u64) -> Option<MavMessage> {
        let time_boot_ms = (now_us / 1000) as u32;
        let positioned = self.ap.boot_stage() >= BootStage::Origin;
        let frame = *self.ap.local_frame();
        let s = self.ap.estimate();
        Some(match t {
            Telem::LocalPositionNed => {
                if !positioned {
                    return None;
                }
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms,
                    x: s.pos.x as f32,
                    y: s.pos.y as f32,
                    z: s.pos.z as f32,
                    vx: s.vel.x as f32,
                    vy: s.vel.y as f32,
                    vz: s.vel.z as f32,
                })
            }
            Telem::GlobalPositionInt => {
                if !positioned {
                    return None;
                }
                let g = frame.to_geo(&s.pos);
                let home = self.ap.home_ned();
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms,
                    lat: deg_to_e7(g.lat_deg),
                    lon: deg_to_e7(g.lon_deg),
                    alt: sat_i32(g.alt_m * 1000.0),
                    relative_alt: sat_i32((home.z - s.pos.z) * 1000.0),
                    vx: sat_i16(s.vel.x * 100.0),
                    vy: sat_i16(s.vel.y * 100.0),
                    vz: sat_i16(s.vel.z * 100.0),
                    hdg: sat_u16(heading_deg(self.ap.euler().2) * 100.0) % 36000,
                })
            }
            Telem::GpsGlobalOrigin => {
                if !positioned {
                    return None;
                }
                let o = frame.origin();
                MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
                    latitude: deg_to_e7(o.lat_deg),
                    longitude: deg_to_e7(o.lon_deg),
                    altitude: sat_i32(o.alt_m * 1000.0),
                    ..Default::default()
                })
            }
            Telem::VfrHud => {
                let wind = self.ap.quad().env.wind;
                let g = frame.to_geo(&s.pos);
                let throttle = s.motors.iter().sum::<f64>() / 4.0 * 100.0;
                MavMessage::VFR_HUD(VFR_HUD_DATA {
                    airspeed: (s.vel - wind).norm() as f32,
                    groundspeed: s.vel.xy().norm() as f32,
                    alt: g.alt_m as f32,
                    climb: -s.vel.z as f32,
                    heading: sat_i16(heading_deg(self.ap.euler().2)) % 360,
                    throttle: sat_u16(throttle).min(100),
                })
            }
            Telem::HomePosition => {
                if !positioned {
                    return None;
                }
                let h = self.ap.home_ned();
                let g = self.ap.home_geo();
                MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                    latitude: deg_to_e7(g.lat_deg),
                    longitude: deg_to_e7(g.lon_deg),
                    altitude: sat_i32(g.alt_m * 1000.0),
                    x: h.x as f32,
                    y: h.y as f32,
                    z: h.z as f32,
                    q: [1.0, 0.0, 0.0, 0.0],
                    approach_x: 0.0,
                    approach_y: 0.0,
                    approach_z: 0.0,
                    ..Default::default()
                })
            }
            _ => return None,
        })
    }

    /// Echoes of the setpoint flown (nothing when none is).
    fn target_message(&mut self, t: Telem, now_us: u64) -> Option<MavMessage> {
        let time_boot_ms = (now_us / 1000) as u32;
        let frame = *self.ap.local_frame();
        Some(match t {
            Telem::PositionTargetLocalNed => {
                let sp = *self.ap.current_setpoint()?;
                let (mask, p, v, a) = target_fields(&sp);
                MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
                    time_boot_ms,
                    x: p.x as f32,
                    y: p.y as f32,
                    z: p.z as f32,
                    vx: v.x as f32,
                    vy: v.y as f32,
                    vz: v.z as f32,
                    afx: a.x as f32,
                    afy: a.y as f32,
                    afz: a.z as f32,
                    yaw: sp.yaw.unwrap_or(0.0) as f32,
                    yaw_rate: sp.yaw_rate.unwrap_or(0.0) as f32,
                    type_mask: PositionTargetTypemask::from_bits_retain(mask),
                    coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                })
            }
            Telem::PositionTargetGlobalInt => {
                let sp = *self.ap.current_setpoint()?;
                let (mask, p, v, a) = target_fields(&sp);
                let g = frame.to_geo(&p);
                #[allow(deprecated)]
                let coordinate_frame = MavFrame::MAV_FRAME_GLOBAL_INT;
                MavMessage::POSITION_TARGET_GLOBAL_INT(POSITION_TARGET_GLOBAL_INT_DATA {
                    time_boot_ms,
                    lat_int: deg_to_e7(g.lat_deg),
                    lon_int: deg_to_e7(g.lon_deg),
                    alt: g.alt_m as f32,
                    vx: v.x as f32,
                    vy: v.y as f32,
                    vz: v.z as f32,
                    afx: a.x as f32,
                    afy: a.y as f32,
                    afz: a.z as f32,
                    yaw: sp.yaw.unwrap_or(0.0) as f32,
                    yaw_rate: sp.yaw_rate.unwrap_or(0.0) as f32,
                    type_mask: PositionTargetTypemask::from_bits_retain(mask),
                    coordinate_frame,
                })
            }
            _ => return None,
        })
    }

    pub(super) fn poll_streams(&mut self, now_us: u64, out: &mut Vec<Outgoing>) {
        // Build each message at most once per poll, whatever the number of links.
        let mut cache: [Option<Option<MavMessage>>; Telem::ALL.len()] = Default::default();
        let mut due = Vec::new();
        for li in 0..self.links.len() {
            self.links[li].due(now_us, &mut due);
            let id = self.links[li].id;
            for &t in &due {
                let slot = &mut cache[t.index()];
                if slot.is_none() {
                    *slot = Some(self.build(t, now_us));
                }
                if let Some(Some(msg)) = &cache[t.index()] {
                    out.push(Outgoing {
                        dest: Dest::Link(id),
                        msg: msg.clone(),
                    });
                }
            }
        }
    }
}

/// POSITION_TARGET_* fields of a setpoint: the type_mask of what it controls and the
/// vectors (zeros where unused).
fn target_fields(
    sp: &crate::control::Setpoint,
) -> (
    u16,
    nalgebra::Vector3<f64>,
    nalgebra::Vector3<f64>,
    nalgebra::Vector3<f64>,
) {
    let mut mask = 0u16;
    let z = nalgebra::Vector3::zeros();
    if sp.pos.is_none() {
        mask |= 0b111;
    }
    if sp.vel.is_none() {
        mask |= 0b111 << 3;
    }
    if sp.acc.is_none() {
        mask |= 0b111 << 6;
    }
    if sp.yaw.is_none() {
        mask |= 1 << 10;
    }
    if sp.yaw_rate.is_none() {
        mask |= 1 << 11;
    }
    (
        mask,
        sp.pos.unwrap_or(z),
        sp.vel.unwrap_or(z),
        sp.acc.unwrap_or(z),
    )
}
