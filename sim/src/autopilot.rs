//! TODO: `autopilot` (see docs/DESIGN.md).
