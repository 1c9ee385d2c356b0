//! Helpers shared by the fuzz harnesses: turning fuzz bytes into MAVLink messages.

use arbitrary::{Result, Unstructured};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavlinkVersion, Message};

/// Message ids the daemon and the simulator act on; most fuzzed messages are one of these, so
/// the fuzzer spends its time in the handlers rather than in ignored messages.
pub const INTERESTING_IDS: &[u32] = &[
    0,   // HEARTBEAT
    1,   // SYS_STATUS
    2,   // SYSTEM_TIME
    11,  // SET_MODE
    20,  // PARAM_REQUEST_READ
    21,  // PARAM_REQUEST_LIST
    23,  // PARAM_SET
    24,  // GPS_RAW_INT
    30,  // ATTITUDE
    32,  // LOCAL_POSITION_NED
    33,  // GLOBAL_POSITION_INT
    39,  // MISSION_ITEM
    40,  // MISSION_REQUEST
    41,  // MISSION_SET_CURRENT
    43,  // MISSION_REQUEST_LIST
    44,  // MISSION_COUNT
    45,  // MISSION_CLEAR_ALL
    47,  // MISSION_ACK
    51,  // MISSION_REQUEST_INT
    66,  // REQUEST_DATA_STREAM
    73,  // MISSION_ITEM_INT
    75,  // COMMAND_INT
    76,  // COMMAND_LONG
    77,  // COMMAND_ACK
    84,  // SET_POSITION_TARGET_LOCAL_NED
    85,  // POSITION_TARGET_LOCAL_NED
    86,  // SET_POSITION_TARGET_GLOBAL_INT
    87,  // POSITION_TARGET_GLOBAL_INT
    111, // TIMESYNC
    242, // HOME_POSITION
    245, // EXTENDED_SYS_STATE
    253, // STATUSTEXT
];

/// COMMAND_LONG/INT command numbers the daemon and the simulator act on, used for most fuzzed
/// commands (the payload's own command field is overwritten with one of these).
pub const INTERESTING_COMMANDS: &[u16] = &[
    16, 20, 21, 22, 176, 178, 179, 192, 252, 300, 400, 511, 512, 520, 31000, 31001, 31002, 31003,
    31010, 42000,
];

/// A message parsed from fuzz bytes: an id (usually an interesting one), a version and a
/// payload, through the dialect's own parser (what a received frame goes through). `None` if
/// the payload does not parse.
pub fn message(u: &mut Unstructured<'_>) -> Result<Option<MavMessage>> {
    let id = if u.ratio(9u8, 10u8)? {
        *u.choose(INTERESTING_IDS)?
    } else {
        u.int_in_range(0..=0x00FF_FFFF)?
    };
    let version = if u.ratio(1u8, 8u8)? {
        MavlinkVersion::V1
    } else {
        MavlinkVersion::V2
    };
    let len = u.int_in_range(0..=255usize)?;
    let mut payload = u.bytes(len.min(u.len()))?.to_vec();
    if (id == 75 || id == 76) && payload.len() >= 30 && u.ratio(3u8, 4u8)? {
        // COMMAND_LONG has `command` at bytes 28..30, COMMAND_INT at 28..30 too.
        let c = *u.choose(INTERESTING_COMMANDS)?;
        payload[28..30].copy_from_slice(&c.to_le_bytes());
    }
    Ok(MavMessage::parse(version, id, &payload).ok())
}
