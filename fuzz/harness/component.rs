//! The daemon component's parameter and command handling on arbitrary messages: settings stay
//! valid, every command addressed to the daemon gets exactly one answer (an ACK or a fleet
//! action that will be acknowledged), replies go back to the requester.

use crate::common::message;
use arbitrary::{Result, Unstructured};
use hyperpatrol::daemon::component::{ComponentAction, DaemonComponent, DAEMON_COMPONENT};
use hyperpatrol::daemon::params::Settings;
use hyperpatrol::daemon::YawMode;
use hyperpatrol::mavio::{ComponentId, MavMessage, SystemId};

const SYSID: SystemId = SystemId(199);

fn valid(s: &Settings) -> bool {
    s.scale.is_finite()
        && s.scale > 0.0
        && s.speed.is_finite()
        && s.speed > 0.0
        && (2.0..=100.0).contains(&s.rate_hz)
}

fn run(u: &mut Unstructured<'_>) -> Result<()> {
    let settings = Settings {
        scale: 2.0,
        speed: 4.0,
        rate_hz: 20.0,
        yaw_mode: YawMode::FaceAxis,
        start_tow: None,
        feedforward: true,
    };
    let mut c = DaemonComponent::new(SYSID, DAEMON_COMPONENT, settings);
    c.set_shares_vehicle_sysid(u.arbitrary()?);
    while !u.is_empty() {
        let from = (SystemId(u.arbitrary()?), ComponentId(u.arbitrary()?));
        let Some(msg) = message(u)? else { continue };
        let actions = c.handle(from, &msg);
        assert!(valid(c.settings()), "{:?} after {msg:?}", c.settings());
        // Commands must name the daemon's component (broadcast commands are the vehicles').
        let for_daemon = |ts: u8, tc: u8| (ts == SYSID.0 || ts == 0) && tc == DAEMON_COMPONENT.0;
        let is_command = match &msg {
            MavMessage::COMMAND_LONG(m) => for_daemon(m.target_system, m.target_component),
            MavMessage::COMMAND_INT(m) => for_daemon(m.target_system, m.target_component),
            _ => false,
        };
        if is_command {
            assert_eq!(actions.len(), 1, "{msg:?} -> {actions:?}");
        }
        for a in &actions {
            match a {
                ComponentAction::Reply(MavMessage::COMMAND_ACK(ack)) => {
                    assert_eq!(
                        (ack.target_system, ack.target_component),
                        (from.0 .0, from.1 .0)
                    );
                }
                ComponentAction::Reply(MavMessage::PARAM_VALUE(p)) => {
                    assert!(p.param_index < p.param_count);
                    assert!(p.param_value.is_finite());
                }
                ComponentAction::Fleet { requester, .. } => assert_eq!(*requester, from),
                ComponentAction::ParamChanged(_, s) => assert!(valid(s)),
                _ => {}
            }
        }
    }
    Ok(())
}

/// One input of the target (what cargo-fuzz runs, and the test suite replays on the seeds).
pub fn fuzz(data: &[u8]) {
    let _ = run(&mut Unstructured::new(data));
}
