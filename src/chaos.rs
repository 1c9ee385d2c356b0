//! TODO: `chaos` (see docs/DESIGN.md).
