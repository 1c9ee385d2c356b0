//! TODO: `geo` (see docs/DESIGN.md).
