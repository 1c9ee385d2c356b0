//! TODO: `analyze` (see docs/DESIGN.md).
