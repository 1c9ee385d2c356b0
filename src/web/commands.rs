//! The page's controls, carried out by the command path MAVLink uses: a control becomes the
//! COMMAND_LONG a ground station would send the daemon, handed to the fleet loop as if it had
//! come in on a link, and its COMMAND_ACK (with the STATUSTEXTs giving the reasons) comes
//! back as the answer. [`CommandIo`] wraps the fleet loop's transport to do that.

use std::collections::VecDeque;
use std::future::Future;

use mavlink::dialects::ardupilotmega as mav;
use tokio::sync::{mpsc, oneshot};

use crate::daemon::{DaemonError, FleetIo, Incoming, DAEMON_COMPONENT};
use crate::vehicle::{ComponentId, MavMessage, SystemId};

/// The component the page's commands come from (MAV_COMP_ID_USER1, inside the daemon's own
/// system): its ACKs are answered to the page and never sent on a link.
pub const WEB_COMPONENT: ComponentId = ComponentId(25);

/// A control of the page.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Start (or start again after a takeover).
    Start,
    /// Pause.
    Pause,
    /// Continue.
    Continue,
    /// Stop the patrol and land.
    Land,
    /// Stop the patrol and return to launch.
    Rtl,
    /// Stop the patrol and hold.
    Hold,
}

impl Control {
    /// A control by its name in the page's requests.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "start" => Self::Start,
            "pause" => Self::Pause,
            "continue" => Self::Continue,
            "land" => Self::Land,
            "rtl" => Self::Rtl,
            "hold" => Self::Hold,
            _ => return None,
        })
    }

    /// The COMMAND_LONG a ground station sends the daemon for this control of `vehicle`
    /// (0: every vehicle), as daemon/component.rs documents them.
    pub fn command(self, daemon: SystemId, vehicle: u8) -> MavMessage {
        use mav::MavCmd as C;
        let v = f32::from(vehicle);
        let (command, p) = match self {
            Self::Start => (C::MAV_CMD_MISSION_START, [v, 0.0, 0.0]),
            Self::Pause => (C::MAV_CMD_DO_PAUSE_CONTINUE, [0.0, v, 0.0]),
            Self::Continue => (C::MAV_CMD_DO_PAUSE_CONTINUE, [1.0, v, 0.0]),
            Self::Land => (C::MAV_CMD_NAV_LAND, [0.0, 0.0, v]),
            Self::Rtl => (C::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0, 0.0, v]),
            Self::Hold => (C::MAV_CMD_NAV_LOITER_UNLIM, [0.0, 0.0, v]),
        };
        MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command,
            param1: p[0],
            param2: p[1],
            param3: p[2],
            target_system: daemon.0,
            target_component: DAEMON_COMPONENT.0,
            ..Default::default()
        })
    }
}

/// What the fleet answered a control.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The COMMAND_ACK's result.
    pub result: mav::MavResult,
    /// The STATUSTEXTs sent with it (each refusal's reason).
    pub reasons: Vec<String>,
}

/// A control on its way to the fleet loop, with where its answer goes.
#[derive(Debug)]
pub struct WebCommand {
    /// The COMMAND_LONG.
    pub msg: MavMessage,
    /// The answer.
    pub reply: oneshot::Sender<Answer>,
}

/// The fleet's transport with the page's commands merged in (see the module docs).
pub struct CommandIo<Io> {
    inner: Io,
    commands: mpsc::Receiver<WebCommand>,
    /// Whether the page's side is still there (after it is gone, only `inner` is read).
    open: bool,
    daemon: SystemId,
    /// Commands handed to the fleet, oldest first, waiting for their ACK.
    pending: VecDeque<(mav::MavCmd, oneshot::Sender<Answer>, Vec<String>)>,
    /// The `id` of the last chunked STATUSTEXT (its chunks make one reason).
    text_id: u16,
}

impl<Io> CommandIo<Io> {
    /// `inner` with the commands of `commands` merged in, for the daemon `daemon`.
    pub fn new(inner: Io, commands: mpsc::Receiver<WebCommand>, daemon: SystemId) -> Self {
        Self {
            inner,
            commands,
            open: true,
            daemon,
            pending: VecDeque::new(),
            text_id: 0,
        }
    }

    fn requester(&self) -> (u8, u8) {
        (self.daemon.0, WEB_COMPONENT.0)
    }

    /// A message the fleet sends: an answer to a pending command is taken (and not sent),
    /// a STATUSTEXT is noted as the pending command's reason (and sent). `true`: send it.
    fn intercept(&mut self, msg: &MavMessage) -> bool {
        match msg {
            MavMessage::COMMAND_ACK(a)
                if (a.target_system, a.target_component) == self.requester() =>
            {
                if let Some(i) = self.pending.iter().position(|(c, _, _)| *c == a.command) {
                    if let Some((_, reply, reasons)) = self.pending.remove(i) {
                        let _ = reply.send(Answer {
                            result: a.result,
                            reasons,
                        });
                    }
                }
                false
            }
            MavMessage::STATUSTEXT(t) => {
                if let Some((_, _, reasons)) = self.pending.front_mut() {
                    let bytes: &[u8] = t.text.as_ref();
                    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
                    let text = String::from_utf8_lossy(&bytes[..end]).into_owned();
                    match reasons.last_mut() {
                        Some(last) if t.id != 0 && t.id == self.text_id => last.push_str(&text),
                        _ => reasons.push(text),
                    }
                    self.text_id = t.id;
                }
                true
            }
            _ => true,
        }
    }
}

impl<Io: FleetIo + Send> FleetIo for CommandIo<Io> {
    async fn recv(&mut self) -> Option<Incoming> {
        loop {
            let command = tokio::select! {
                biased;
                inc = self.inner.recv() => return inc,
                c = self.commands.recv(), if self.open => c,
            };
            let Some(c) = command else {
                self.open = false;
                continue;
            };
            let MavMessage::COMMAND_LONG(long) = &c.msg else {
                continue;
            };
            // A page whose answer is overdue has gone: its entry would hold the next
            // STATUSTEXTs, so answers that can no longer be delivered are dropped first.
            self.pending.retain(|(_, reply, _)| !reply.is_closed());
            self.pending.push_back((long.command, c.reply, Vec::new()));
            let (sysid, compid) = self.requester();
            return Some(Incoming {
                sysid: SystemId(sysid),
                compid: ComponentId(compid),
                msg: c.msg,
            });
        }
    }

    fn send(&mut self, msg: MavMessage) -> impl Future<Output = Result<(), DaemonError>> + Send {
        let forward = self.intercept(&msg);
        let sent = forward.then(|| self.inner.send(msg));
        async move {
            match sent {
                Some(f) => f.await,
                None => Ok(()),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::statustext;

    /// A transport that records what is sent and receives nothing.
    struct Quiet(Vec<MavMessage>);

    impl FleetIo for Quiet {
        async fn recv(&mut self) -> Option<Incoming> {
            std::future::pending().await
        }
        async fn send(&mut self, msg: MavMessage) -> Result<(), DaemonError> {
            self.0.push(msg);
            Ok(())
        }
    }

    #[tokio::test]
    async fn a_control_comes_in_as_a_command_and_its_ack_goes_back_with_the_reasons() {
        let (tx, rx) = mpsc::channel(4);
        let mut io = CommandIo::new(Quiet(Vec::new()), rx, SystemId(199));
        let (reply, answer) = oneshot::channel();
        let msg = Control::Pause.command(SystemId(199), 2);
        assert!(tx.send(WebCommand { msg, reply }).await.is_ok());
        let inc = io.recv().await;
        let Some(Incoming {
            sysid,
            compid,
            msg: MavMessage::COMMAND_LONG(c),
        }) = inc
        else {
            panic!("no command: {inc:?}");
        };
        assert_eq!((sysid, compid), (SystemId(199), WEB_COMPONENT));
        assert_eq!(c.command, mav::MavCmd::MAV_CMD_DO_PAUSE_CONTINUE);
        assert_eq!((c.param1, c.param2), (0.0, 2.0));
        // The fleet's refusal text, then its ACK to the page's component.
        let text = statustext(
            mav::MavSeverity::MAV_SEVERITY_WARNING,
            "V2 is not patrolling",
        );
        assert!(io.send(text).await.is_ok());
        let ack = crate::daemon::DaemonComponent::ack(
            c.command,
            mav::MavResult::MAV_RESULT_DENIED,
            (SystemId(199), WEB_COMPONENT),
        );
        assert!(io.send(ack).await.is_ok());
        let a = answer.await.unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a.result, mav::MavResult::MAV_RESULT_DENIED);
        assert_eq!(a.reasons, vec!["V2 is not patrolling".to_string()]);
        // The text went out on the links, the page's ACK did not.
        assert_eq!(io.inner.0.len(), 1);
        assert!(matches!(io.inner.0[0], MavMessage::STATUSTEXT(_)));
    }

    #[test]
    fn every_control_is_the_documented_command() {
        use mav::MavCmd as C;
        let expect = [
            ("start", C::MAV_CMD_MISSION_START, [3.0, 0.0, 0.0]),
            ("pause", C::MAV_CMD_DO_PAUSE_CONTINUE, [0.0, 3.0, 0.0]),
            ("continue", C::MAV_CMD_DO_PAUSE_CONTINUE, [1.0, 3.0, 0.0]),
            ("land", C::MAV_CMD_NAV_LAND, [0.0, 0.0, 3.0]),
            ("rtl", C::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0, 0.0, 3.0]),
            ("hold", C::MAV_CMD_NAV_LOITER_UNLIM, [0.0, 0.0, 3.0]),
        ];
        for (name, cmd, p) in expect {
            let c = Control::parse(name).unwrap_or_else(|| panic!("{name}"));
            let MavMessage::COMMAND_LONG(m) = c.command(SystemId(7), 3) else {
                panic!("{name}");
            };
            assert_eq!(m.command, cmd, "{name}");
            assert_eq!([m.param1, m.param2, m.param3], p, "{name}");
            assert_eq!((m.target_system, m.target_component), (7, 191));
        }
        assert_eq!(Control::parse("arm"), None);
    }
}
