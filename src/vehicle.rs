//! TODO: `vehicle` (see docs/DESIGN.md).
