"""The JSON documents of the CLI's object commands: the grasps of ``tamp grasps --json`` and
the placements of ``tamp placements --json`` (plans become JSON in :mod:`tamp.core.plan_io`)."""

from __future__ import annotations

import numpy as np

from midlevel.grasps import Grasp, GraspSet
from midlevel.placements import Placement

__all__ = ["grasp_json", "grasps_json", "placement_json"]


def grasp_json(g: Grasp) -> dict:
    """One grasp of a grasp set, as ``tamp grasps --json`` writes it."""
    return {
        "pose_in_object": g.T_object_tcp.tolist(),
        "width": g.width,
        "contacts": g.contacts.tolist(),
        "normals": g.normals.tolist(),
        "quality": g.quality,
        "seat_points": _filled(g.seat_count),
        "seat_spread": _filled(g.seat_spread),
        "seat_tilt": _filled(g.seat_tilt),
        "robustness": g.robustness,
    }


def _filled(seat: np.ndarray | None) -> list:
    """A seat array of a grasp as a list (a :class:`~midlevel.grasps.Grasp` fills them in)."""
    assert seat is not None, "a Grasp fills its seat arrays in (zeros when none are given)"
    return seat.tolist()


def grasps_json(grasps: GraspSet) -> list[dict]:
    """Every grasp of ``grasps`` (:func:`grasp_json`)."""
    return [grasp_json(g) for g in grasps]


def placement_json(p: Placement) -> dict:
    """One stable placement, as ``tamp placements --json`` writes it."""
    return {
        "pose": p.T_world_object.tolist(),
        "margin": float(p.margin),
        "relative_margin": float(p.relative_margin),
        "fragility": float(p.fragility),
        "drop_probability": float(p.drop_probability),
        "com_height": float(p.com_height),
        "tip_angle_deg": float(np.degrees(p.tip_angle)),
        "holds": bool(p.holds),
        "why": p.why,
        "grasps": list(p.grasp_ids),
    }
