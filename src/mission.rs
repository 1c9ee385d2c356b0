//! TODO: `mission` (see docs/DESIGN.md).
