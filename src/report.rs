//! TODO: `report` (see docs/DESIGN.md).
