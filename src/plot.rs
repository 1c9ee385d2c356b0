//! TODO: `plot` (see docs/DESIGN.md).
