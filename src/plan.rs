//! TODO: `plan` (see docs/DESIGN.md).
