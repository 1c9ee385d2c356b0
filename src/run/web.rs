//! Starting the live web view of a run: the mission's scene, its plans and its vehicles
//! handed to [`crate::web::start`], and the URL an operator opens.

use std::io::Write as _;

use crate::mission::Mission;
use crate::vehicle::{SharedTrajectory, SystemId};
use crate::web::{
    self, LinkCounters, PlanLookup, Served, WebError, WebLink, WebOptions, WebServer,
};

use super::replan::PlanTable;
use super::status::StatusBoard;

/// Starts the view; returns it, the fleet loop's side of it, and the URL to open (with a
/// made-up token in its fragment, which browsers never send to the server).
pub(super) fn serve(
    opts: &WebOptions,
    m: &Mission,
    plans: &PlanTable,
    daemon: SystemId,
    board: &StatusBoard,
    links: Vec<LinkCounters>,
    hub: crate::link::HubHandle,
) -> Result<(WebServer, WebLink, String), WebError> {
    let table = plans.clone();
    let lookup: PlanLookup = std::sync::Arc::new(move |id| {
        let plan = table.lock().ok()?.get(&id).cloned()?;
        Some(plan as SharedTrajectory)
    });
    let vehicles = board.current().vehicles.iter().map(|v| v.sysid).collect();
    let served = Served {
        scene: web::scene(m),
        plans: lookup,
        daemon,
        vehicles,
        links,
        sequences: std::sync::Arc::new(move |id| hub.sequence_counts(id)),
    };
    let (server, link, token) = web::start(opts, served)?;
    let mut url = format!("http://{}/", server.addr());
    if token.generated() {
        url.push_str("#token=");
        url.push_str(token.reveal());
    }
    Ok((server, link, url))
}

/// Prints the view's URL on stdout (never in the log: a made-up token is in it).
pub(super) fn announce(url: &str) {
    let mut stdout = std::io::stdout().lock();
    // A closed stdout must not stop the daemon.
    let _ = writeln!(stdout, "web {url}").and_then(|()| stdout.flush());
}
