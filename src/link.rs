//! TODO: `link` (see docs/DESIGN.md).
