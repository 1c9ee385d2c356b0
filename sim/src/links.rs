//! TODO: `links` (see docs/DESIGN.md).
