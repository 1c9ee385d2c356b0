//! The HTTP side without a browser: routes, the token, bad requests, and a control carried
//! through to a (stand-in) fleet loop and back. Requests are written as raw HTTP/1.1 on a
//! TCP connection, as a browser or curl would send them, malformed ones included.

use super::*;
use mavlink::dialects::ardupilotmega as mav;
use nalgebra::Vector3;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const TOKEN: &str = "s3cret-token";

struct Fixture {
    server: WebServer,
    link: WebLink,
}

fn fixture() -> Fixture {
    let dir = std::env::temp_dir().join(format!(
        "hp-web-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    let _ = std::fs::create_dir_all(&dir);
    let file = dir.join("token");
    assert!(std::fs::write(&file, format!("{TOKEN}\n")).is_ok());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert!(std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).is_ok());
    }
    let opts = WebOptions::parse("127.0.0.1:0", Some(&file)).unwrap_or_else(|e| panic!("{e}"));
    let plans: PlanLookup = Arc::new(|_| None);
    let served = Served {
        scene: Scene {
            mission: "test".into(),
            min_separation: 2.0,
            ..Default::default()
        },
        plans,
        daemon: SystemId(199),
        vehicles: vec![1, 2],
        links: Vec::new(),
        sequences: Arc::new(|_| (0, 0)),
    };
    let (server, link, token) = start(&opts, served).unwrap_or_else(|e| panic!("{e}"));
    assert!(token.matches(TOKEN));
    let _ = std::fs::remove_dir_all(&dir);
    Fixture { server, link }
}

/// Sends `raw` and returns the status code and the body (the connection is closed after).
async fn request(addr: SocketAddr, raw: &str) -> (u16, String) {
    let mut s = tokio::net::TcpStream::connect(addr)
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(s.write_all(raw.as_bytes()).await.is_ok());
    let mut out = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut out)).await;
    assert!(read.is_ok(), "no answer to {raw:?}");
    let text = String::from_utf8_lossy(&out).into_owned();
    let code = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (code, body)
}

fn get(path: &str) -> String {
    format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
}

fn post(body: &str, token: Option<&str>) -> String {
    let auth = token
        .map(|t| format!("Authorization: Bearer {t}\r\n"))
        .unwrap_or_default();
    format!(
        "POST /api/command HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Type: application/json\r\n{auth}Content-Length: {}\r\n\r\n{body}",
        body.len()
    )
}

#[tokio::test]
async fn the_page_and_its_assets_are_served_and_unknown_paths_are_404() {
    let f = fixture();
    let addr = f.server.addr();
    let (code, body) = request(addr, &get("/")).await;
    assert_eq!(code, 200);
    assert!(body.contains("<title>"), "{body}");
    assert!(body.contains("app.js"));
    for path in ["/app.js", "/draw.js", "/style.css"] {
        let (code, body) = request(addr, &get(path)).await;
        assert_eq!(code, 200, "{path}");
        assert!(body.len() > 100, "{path}: {} bytes", body.len());
    }
    let (code, body) = request(addr, &get("/etc/passwd")).await;
    assert_eq!(code, 404);
    assert!(body.contains("no such page: /etc/passwd"), "{body}");
    // Before the first frame the status says why it has none.
    let (code, body) = request(addr, &get("/api/status")).await;
    assert_eq!(code, 503);
    assert!(body.contains("starting"), "{body}");
}

#[tokio::test]
async fn the_status_is_the_fleet_loops_latest_frame() {
    let f = fixture();
    let mut frame = LiveFrame::default();
    frame.view.t = 12.5;
    frame.view.vehicles.push(crate::vehicle::VehicleView {
        id: SystemId(2),
        state: crate::vehicle::State::Patrol,
        flavour: None,
        mode: None,
        armed: true,
        position: Some(Vector3::new(1.0, 2.0, 3.0)),
        setpoint: None,
        plan_time: 4.0,
        vehicle_time: Some(40.0),
        last_heard: Some(0.3),
        guard_pace: 1.0,
        behind: 0.0,
        yielding_to: None,
        waits_for: None,
    });
    f.link.frames.send_replace(Some(Arc::new(frame)));
    // The snapshot task turns it into JSON within a snapshot period or two.
    let mut last = (0, String::new());
    for _ in 0..50 {
        last = request(f.server.addr(), &get("/api/status")).await;
        if last.0 == 200 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(last.0, 200, "{}", last.1);
    let v: serde_json::Value = serde_json::from_str(&last.1).unwrap_or_default();
    assert_eq!(v["t"].as_f64(), Some(12.5));
    assert_eq!(v["mission"].as_str(), Some("test"));
    assert_eq!(v["vehicles"][0]["id"].as_u64(), Some(2));
    assert_eq!(v["vehicles"][0]["state"].as_str(), Some("Patrol"));
    assert_eq!(v["vehicles"][0]["position"][2].as_f64(), Some(3.0));
    assert_eq!(v["controls"].as_bool(), Some(true));
}

#[tokio::test]
async fn a_control_without_the_right_token_never_reaches_the_fleet() {
    let mut f = fixture();
    let addr = f.server.addr();
    let body = r#"{"action":"pause","vehicle":1}"#;
    let (code, text) = request(addr, &post(body, None)).await;
    assert_eq!(code, 401);
    assert!(text.contains("needs the token"), "{text}");
    let (code, text) = request(addr, &post(body, Some("guess"))).await;
    assert_eq!(code, 401);
    assert!(text.contains("wrong token"), "{text}");
    let (code, _) = request(addr, &post(body, Some(&format!("{TOKEN}x")))).await;
    assert_eq!(code, 401);
    assert!(
        f.link.commands.try_recv().is_err(),
        "a refused control reached the fleet"
    );
}

#[tokio::test]
async fn bad_controls_get_a_clear_error() {
    let mut f = fixture();
    let addr = f.server.addr();
    let t = Some(TOKEN);
    let cases = [
        ("{not json", 400, "a control is"),
        (r#"{"action":"arm","vehicle":1}"#, 400, "unknown action"),
        (
            r#"{"action":"pause","vehicle":9}"#,
            404,
            "no vehicle 9 here (this daemon flies 1, 2",
        ),
        (r#"{"action":"pause","vehicle":300}"#, 400, "a control is"),
        (r#"{"action":"pause","extra":1}"#, 400, "unknown field"),
    ];
    for (body, want, says) in cases {
        let (code, text) = request(addr, &post(body, t)).await;
        assert_eq!(code, want, "{body}: {text}");
        assert!(text.contains(says), "{body}: {text}");
    }
    // A body past the limit is refused before it is read whole.
    let big = format!(r#"{{"action":"pause","pad":"{}"}}"#, "x".repeat(10_000));
    let (code, _) = request(addr, &post(&big, t)).await;
    assert_eq!(code, 413);
    // Not HTTP at all: the server answers 400 and keeps serving.
    let (code, _) = request(addr, "BLAH\r\n\r\n").await;
    assert_eq!(code, 400);
    let (code, _) = request(
        addr,
        "GET /api/command HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
    )
    .await;
    assert_eq!(code, 405);
    let (code, _) = request(addr, &get("/")).await;
    assert_eq!(code, 200);
    assert!(f.link.commands.try_recv().is_err());
}

#[tokio::test]
async fn a_control_goes_to_the_fleet_as_its_command_and_answers_with_its_ack() {
    let f = fixture();
    let addr = f.server.addr();
    let Fixture { server, link } = f;
    // The fleet loop's side: the transport with the page's commands merged in, answered as
    // the fleet answers a refused pause (its reason, then DENIED).
    struct Silent;
    impl crate::daemon::FleetIo for Silent {
        async fn recv(&mut self) -> Option<crate::daemon::Incoming> {
            std::future::pending().await
        }
        async fn send(
            &mut self,
            _: crate::vehicle::MavMessage,
        ) -> Result<(), crate::daemon::DaemonError> {
            Ok(())
        }
    }
    let fleet = tokio::spawn(async move {
        use crate::daemon::FleetIo as _;
        let mut io = CommandIo::new(Silent, link.commands, SystemId(199));
        let inc = io.recv().await;
        let Some(crate::daemon::Incoming {
            sysid,
            compid,
            msg: crate::vehicle::MavMessage::COMMAND_LONG(c),
        }) = inc
        else {
            return None;
        };
        let text = crate::daemon::statustext(
            mav::MavSeverity::MAV_SEVERITY_WARNING,
            "V1 is not patrolling",
        );
        let _ = io.send(text).await;
        let ack = crate::daemon::DaemonComponent::ack(
            c.command,
            mav::MavResult::MAV_RESULT_DENIED,
            (sysid, compid),
        );
        let _ = io.send(ack).await;
        Some((c.command, c.param1, c.param2))
    });
    let (code, text) = request(
        addr,
        &post(r#"{"action":"pause","vehicle":1}"#, Some(TOKEN)),
    )
    .await;
    assert_eq!(code, 409, "{text}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    assert_eq!(v["result"].as_str(), Some("denied"));
    assert_eq!(v["accepted"].as_bool(), Some(false));
    assert_eq!(v["reasons"][0].as_str(), Some("V1 is not patrolling"));
    let seen = fleet.await.ok().flatten();
    assert_eq!(
        seen,
        Some((mav::MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 0.0, 1.0))
    );
    drop(server);
}

#[test]
fn an_address_beyond_loopback_needs_a_token_file_and_bad_addresses_are_refused() {
    let e = WebOptions::parse("0.0.0.0:8080", None)
        .err()
        .map(|e| e.to_string());
    assert!(
        e.as_deref()
            .is_some_and(|e| e.contains("needs --web-token-file")),
        "{e:?}"
    );
    let e = WebOptions::parse("localhost", None)
        .err()
        .map(|e| e.to_string());
    assert!(
        e.as_deref().is_some_and(|e| e.contains("not ADDR:PORT")),
        "{e:?}"
    );
    assert!(WebOptions::parse("127.0.0.1:8080", None).is_ok());
    assert!(WebOptions::parse("[::1]:8080", None).is_ok());
}

#[test]
fn a_token_file_others_can_read_is_refused_and_a_made_up_token_is_never_printed() {
    let dir = std::env::temp_dir().join(format!("hp-webtok-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let file = dir.join("token");
    assert!(std::fs::write(&file, "abc\n").is_ok());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert!(std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o644)).is_ok());
        let e = Token::load(Some(&file)).err().map(|e| e.to_string());
        assert!(e.as_deref().is_some_and(|e| e.contains("chmod")), "{e:?}");
        assert!(std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).is_ok());
    }
    let t = Token::load(Some(&file)).unwrap_or_else(|e| panic!("{e}"));
    assert!(t.matches("abc") && !t.matches("abd") && !t.matches("ab"));
    assert_eq!(format!("{t:?}"), "Token(<redacted>)");
    let made = Token::load(None).unwrap_or_else(|e| panic!("{e}"));
    assert!(made.generated);
    assert_eq!(made.secret.len(), 32);
    assert!(!format!("{made:?}").contains(&made.secret));
    let _ = std::fs::remove_dir_all(&dir);
}
