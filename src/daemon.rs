//! TODO: `daemon` (see docs/DESIGN.md).
