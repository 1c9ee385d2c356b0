//! TODO: `protocol` (see docs/DESIGN.md).
