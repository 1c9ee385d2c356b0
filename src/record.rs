//! TODO: `record` (see docs/DESIGN.md).
