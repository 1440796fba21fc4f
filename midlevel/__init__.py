"""Mid-level tier: grasps, placements, motion primitives and the regrasp graph."""
