//! hyperpatrol: hyperchaotic surveillance patrols for MAVLink quadrotors.
//!
//! The planner (`chaos`, `contour`, `timing`, `plan`, `mission`) is pure and knows nothing of
//! MAVLink; the daemon side (`mavio`, `link`, `vehicle`, `daemon`, `record`) flies it.
//! See `docs/DESIGN.md` for the map of the modules.

pub mod analyze;
pub mod chaos;
pub mod cli;
pub mod contour;
pub mod daemon;
pub mod demo;
pub mod error;
pub mod geo;
pub mod keepout;
pub mod link;
pub mod mavio;
pub mod mission;
pub mod plan;
pub mod plot;
pub mod preflight;
pub mod record;
pub mod report;
pub mod run;
pub mod timing;
pub mod vehicle;
pub mod web;
