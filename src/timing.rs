//! TODO: `timing` (see docs/DESIGN.md).
