//! hyperpatrol-sim: a MAVLink quadrotor fleet that behaves like ArduPilot Copter SITL or PX4 SITL.
//!
//! It deliberately shares no code with the `hyperpatrol` crate: it stands in for a real
//! autopilot, and shared code would let one bug hide on both sides.

pub mod autopilot;
pub mod control;
pub mod fleet;
pub mod links;
pub mod mavio;
pub mod model;
pub mod physics;
pub mod protocol;
