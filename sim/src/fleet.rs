//! TODO: `fleet` (see docs/DESIGN.md).
