//! The control port: a line-based TCP text protocol that tests (or a person with `nc`) use to
//! drive a running simulator deterministically.
//!
//! Commands, one per line; every reply ends with a line starting `ok` or `error:`:
//! - `cut N` / `restore N` (N = link number from the readiness lines, or `all`): the link stops
//!   (or resumes) carrying frames in both directions, keeping its sockets and clients.
//! - `reboot SYSID`: the vehicle's autopilot restarts (`time_boot_ms` from 0, disarmed on the
//!   ground at home, boot sequence again, parameters kept), as `--reboot SYSID@T` does on a
//!   timetable.
//! - `status`: one `link ...` line per link (cut flag and counters), one `vehicle ...` line per
//!   vehicle (mode, armed, NED truth, landed, `setpoints=N` received so far in any mode and
//!   `last_sp_us=T` of the newest, `-` before the first, both since the vehicle's last boot;
//!   `boots=N` reboots so far), then `ok t_us=T`.
//! - `time`: `ok t_us=T` (simulated microseconds).
//! - `step S` (only with `--lockstep`): advance S simulated seconds, reply when done.
//! - `quit`: stop the simulator cleanly (flushes the truth file).

use std::net::SocketAddr;

use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpListener;
use tokio::sync::{mpsc, oneshot};
use tracing::debug;

use super::ControlRequest;

/// Which link(s) a cut/restore names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkSel {
    One(u16),
    All,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    Cut(LinkSel),
    Restore(LinkSel),
    Reboot(u8),
    Status,
    Time,
    Step(f64),
    Quit,
}

/// Parse one control line.
pub fn parse(line: &str) -> Result<Command, String> {
    let mut it = line.split_whitespace();
    let word = it.next().unwrap_or_default();
    let arg = it.next();
    if it.next().is_some() {
        return Err(format!("too many words in {line:?}"));
    }
    let sel = |a: Option<&str>| -> Result<LinkSel, String> {
        match a {
            Some("all") => Ok(LinkSel::All),
            Some(n) => n
                .parse()
                .map(LinkSel::One)
                .map_err(|_| format!("bad link number {n:?}")),
            None => Err("missing link number (or `all`)".to_string()),
        }
    };
    match (word, arg) {
        ("cut", a) => Ok(Command::Cut(sel(a)?)),
        ("restore", a) => Ok(Command::Restore(sel(a)?)),
        ("reboot", Some(n)) => match n.parse::<u8>() {
            Ok(id) if id > 0 => Ok(Command::Reboot(id)),
            _ => Err(format!("bad system id {n:?}")),
        },
        ("reboot", None) => Err("reboot needs a system id".to_string()),
        ("status", None) => Ok(Command::Status),
        ("time", None) => Ok(Command::Time),
        ("quit", None) => Ok(Command::Quit),
        ("step", Some(s)) => match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => Ok(Command::Step(v)),
            _ => Err(format!("bad step {s:?} (seconds >= 0)")),
        },
        ("step", None) => Err("step needs a number of seconds".to_string()),
        ("", _) => Err("empty command".to_string()),
        _ => Err(format!(
            "unknown command {line:?} (cut N, restore N, reboot SYSID, status, time, step S, quit)"
        )),
    }
}

/// Bind the control port and serve it in the background; returns the bound address.
pub async fn serve(
    bind: SocketAddr,
    fleet: mpsc::Sender<ControlRequest>,
) -> std::io::Result<SocketAddr> {
    let listener = TcpListener::bind(bind).await?;
    let local = listener.local_addr()?;
    tokio::spawn(async move {
        while let Ok((stream, peer)) = listener.accept().await {
            debug!(%peer, "control client");
            let fleet = fleet.clone();
            tokio::spawn(async move {
                let (rd, mut wr) = stream.into_split();
                let mut lines = BufReader::new(rd).lines();
                while let Ok(Some(line)) = lines.next_line().await {
                    let reply = match parse(&line) {
                        // Answer before stopping: once the fleet stops, the process exits.
                        Ok(Command::Quit) => {
                            let now = ask(&fleet, Command::Time).await;
                            let _ = wr.write_all(format!("{now}\n").as_bytes()).await;
                            let _ = wr.flush().await;
                            ask(&fleet, Command::Quit).await;
                            break;
                        }
                        Ok(cmd) => ask(&fleet, cmd).await,
                        Err(e) => format!("error: {e}"),
                    };
                    if wr.write_all(format!("{reply}\n").as_bytes()).await.is_err() {
                        break;
                    }
                }
            });
        }
    });
    Ok(local)
}

async fn ask(fleet: &mpsc::Sender<ControlRequest>, cmd: Command) -> String {
    let (tx, rx) = oneshot::channel();
    if fleet.send(ControlRequest { cmd, reply: tx }).await.is_err() {
        return "error: simulator stopped".to_string();
    }
    rx.await
        .unwrap_or_else(|_| "error: simulator stopped".to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse() {
        assert_eq!(parse("cut 3"), Ok(Command::Cut(LinkSel::One(3))));
        assert_eq!(parse(" restore all "), Ok(Command::Restore(LinkSel::All)));
        assert_eq!(parse("step 0.5"), Ok(Command::Step(0.5)));
        assert_eq!(parse("status"), Ok(Command::Status));
        assert_eq!(parse("reboot 2"), Ok(Command::Reboot(2)));
        assert!(parse("reboot 0").is_err());
        assert!(parse("reboot").is_err());
        assert!(parse("cut").is_err());
        assert!(parse("cut x").is_err());
        assert!(parse("step -1").is_err());
        assert!(parse("step nan").is_err());
        assert!(parse("fly").is_err());
        assert!(parse("status now").is_err());
    }
}
