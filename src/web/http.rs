//! The HTTP side of the live view: the page and its assets, the snapshot (`/api/status`),
//! the live feed (`/api/events`, server-sent events) and the controls (`/api/command`).
//! Every bad request gets a status code and a one-line JSON error; nothing here can reach
//! the fleet loop except a well-formed control with the right token, through a bounded queue.

use std::convert::Infallible;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode, Uri};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use mavlink::dialects::ardupilotmega as mav;
use serde::Deserialize;
use tokio::sync::{mpsc, oneshot, watch};

use super::commands::{Control, WebCommand};
use super::Token;
use crate::vehicle::SystemId;

/// Live feeds served at once; more are refused (503) so a flood of pages cannot grow the
/// web thread without bound.
pub const MAX_FEEDS: usize = 32;
/// How long a control waits for the fleet loop's answer.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);
/// The largest request body taken (a control is ~40 bytes).
const BODY_LIMIT: usize = 4096;

const INDEX_HTML: &str = include_str!("assets/index.html");
const APP_JS: &str = include_str!("assets/app.js");
/// Drawing shared with `report --html`.
pub(crate) const DRAW_JS: &str = include_str!("assets/draw.js");
const STYLE_CSS: &str = include_str!("assets/style.css");

/// What the handlers share.
#[derive(Clone)]
pub(super) struct Shared {
    /// The latest snapshot's JSON (`None` until the first).
    pub frames: watch::Receiver<Option<Arc<str>>>,
    /// The fleet loop's command queue (`None`: read-only server).
    pub commands: Option<mpsc::Sender<WebCommand>>,
    pub token: Arc<Token>,
    pub daemon: SystemId,
    /// The vehicles this daemon flies.
    pub vehicles: Arc<[u8]>,
    pub feeds: Arc<AtomicUsize>,
}

fn error(status: StatusCode, message: impl Into<String>) -> Response {
    let body = serde_json::json!({ "error": message.into() }).to_string();
    (status, [(header::CONTENT_TYPE, "application/json")], body).into_response()
}

fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

/// The router of the live view.
pub(super) fn router(shared: Shared) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }),
        )
        .route(
            "/app.js",
            get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }),
        )
        .route(
            "/draw.js",
            get(|| async { asset("text/javascript; charset=utf-8", DRAW_JS) }),
        )
        .route(
            "/style.css",
            get(|| async { asset("text/css; charset=utf-8", STYLE_CSS) }),
        )
        .route("/api/status", get(status))
        .route("/api/events", get(events))
        .route("/api/command", post(command))
        .fallback(|uri: Uri| async move {
            error(
                StatusCode::NOT_FOUND,
                format!("no such page: {}", uri.path()),
            )
        })
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(axum::middleware::map_response(security_headers))
        .with_state(shared)
}

/// The page runs only its own scripts and is never framed by another site.
async fn security_headers(mut r: Response) -> Response {
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static("default-src 'self'; frame-ancestors 'none'"),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    r
}

async fn status(State(s): State<Shared>) -> Response {
    let latest = s.frames.borrow().clone();
    match latest {
        Some(json) => (
            [(header::CONTENT_TYPE, "application/json")],
            json.to_string(),
        )
            .into_response(),
        None => error(
            StatusCode::SERVICE_UNAVAILABLE,
            "no status yet: the daemon is starting",
        ),
    }
}

/// Counts a live feed while it is served.
struct FeedSlot(Arc<AtomicUsize>);

impl Drop for FeedSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

async fn events(State(s): State<Shared>) -> Response {
    if s.feeds.fetch_add(1, Ordering::SeqCst) >= MAX_FEEDS {
        s.feeds.fetch_sub(1, Ordering::SeqCst);
        return error(
            StatusCode::SERVICE_UNAVAILABLE,
            format!("{MAX_FEEDS} live feeds are open already"),
        );
    }
    let slot = FeedSlot(s.feeds.clone());
    let mut rx = s.frames.clone();
    rx.mark_changed();
    // Each page gets the latest snapshot whenever it is ready for one: a slow page skips
    // snapshots (the watch keeps only the newest), it never queues them.
    let stream = futures_util::stream::unfold((rx, slot), |(mut rx, slot)| async move {
        loop {
            rx.changed().await.ok()?;
            let json = rx.borrow_and_update().clone();
            if let Some(json) = json {
                let event = Event::default().data(json.as_ref());
                return Some((Ok::<_, Infallible>(event), (rx, slot)));
            }
        }
    });
    Sse::new(stream)
        .keep_alive(KeepAlive::new().interval(Duration::from_secs(10)))
        .into_response()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CommandRequest {
    action: String,
    #[serde(default)]
    vehicle: u8,
}

fn result_name(r: mav::MavResult) -> &'static str {
    use mav::MavResult as R;
    match r {
        R::MAV_RESULT_ACCEPTED => "accepted",
        R::MAV_RESULT_TEMPORARILY_REJECTED => "temporarily_rejected",
        R::MAV_RESULT_DENIED => "denied",
        R::MAV_RESULT_UNSUPPORTED => "unsupported",
        R::MAV_RESULT_FAILED => "failed",
        R::MAV_RESULT_IN_PROGRESS => "in_progress",
        _ => "other",
    }
}

fn bearer(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(header::AUTHORIZATION)?
        .to_str()
        .ok()?
        .strip_prefix("Bearer ")
        .map(str::trim)
}

async fn command(State(s): State<Shared>, headers: HeaderMap, body: Bytes) -> Response {
    let Some(commands) = &s.commands else {
        return error(StatusCode::FORBIDDEN, "this view is read-only");
    };
    match bearer(&headers) {
        None => {
            return error(
                StatusCode::UNAUTHORIZED,
                "a control needs the token: Authorization: Bearer TOKEN",
            )
        }
        Some(t) if !s.token.matches(t) => {
            tracing::warn!("web: a control with a wrong token was refused");
            return error(StatusCode::UNAUTHORIZED, "wrong token");
        }
        Some(_) => {}
    }
    let req: CommandRequest = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => {
            return error(
                StatusCode::BAD_REQUEST,
                format!("a control is {{\"action\": \"start|pause|continue|land|rtl|hold\", \"vehicle\": ID or 0}}: {e}"),
            )
        }
    };
    let Some(control) = Control::parse(&req.action) else {
        return error(
            StatusCode::BAD_REQUEST,
            format!(
                "unknown action {:?}: start, pause, continue, land, rtl or hold",
                req.action
            ),
        );
    };
    if req.vehicle != 0 && !s.vehicles.contains(&req.vehicle) {
        let flown: Vec<String> = s.vehicles.iter().map(u8::to_string).collect();
        return error(
            StatusCode::NOT_FOUND,
            format!(
                "no vehicle {} here (this daemon flies {}; 0 = all)",
                req.vehicle,
                flown.join(", ")
            ),
        );
    }
    let (reply, answer) = oneshot::channel();
    let msg = control.command(s.daemon, req.vehicle);
    if let Err(e) = commands.try_send(WebCommand { msg, reply }) {
        let why = match e {
            mpsc::error::TrySendError::Full(_) => "busy: too many controls at once",
            mpsc::error::TrySendError::Closed(_) => "the daemon is shutting down",
        };
        return error(StatusCode::SERVICE_UNAVAILABLE, why);
    }
    let who = match req.vehicle {
        0 => "all".to_string(),
        v => format!("V{v}"),
    };
    let a = match tokio::time::timeout(ANSWER_TIMEOUT, answer).await {
        Ok(Ok(a)) => a,
        Ok(Err(_)) => {
            return error(
                StatusCode::SERVICE_UNAVAILABLE,
                "the daemon is shutting down",
            )
        }
        Err(_) => {
            return error(
                StatusCode::GATEWAY_TIMEOUT,
                "no answer from the fleet loop within 5 s",
            )
        }
    };
    let accepted = a.result == mav::MavResult::MAV_RESULT_ACCEPTED;
    tracing::info!(
        action = req.action,
        vehicles = %who,
        result = result_name(a.result),
        "web: control"
    );
    let body = serde_json::json!({
        "action": req.action,
        "vehicle": req.vehicle,
        "result": result_name(a.result),
        "accepted": accepted,
        "reasons": a.reasons,
    })
    .to_string();
    let code = if accepted {
        StatusCode::OK
    } else {
        StatusCode::CONFLICT
    };
    (code, [(header::CONTENT_TYPE, "application/json")], body).into_response()
}
