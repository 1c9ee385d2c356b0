//! TODO: `contour` (see docs/DESIGN.md).
