//! TODO: `mavio` (see docs/DESIGN.md).
