"""Grasp checks: the object's section between the finger pads and the fingers' penetration,
computed on the plan's object mesh and the plan's finger parts.

Everything here works in the *jaw frame*: the TCP frame turned about its z so that the jaw
axis is ``y`` (:meth:`~tamp.validate.robot.ReplayGripper.T_tcp_jaw`); the pads span
``|x| <= pad_width / 2`` and ``|z| <= finger_length / 2``.
"""

from __future__ import annotations

import numpy as np

from tamp.validate.geometry import invert
from tamp.validate.robot import ReplayGripper
from tamp.validate.tolerances import FINGER_PENETRATION_TOL, WIDTH_MATCH_TOL

__all__ = ["jaw_lines", "pad_section", "finger_penetration", "grasp_contact_problem"]


def jaw_lines(
    vertices: np.ndarray, faces: np.ndarray, T_object_jaw: np.ndarray, xz: np.ndarray
) -> list[np.ndarray]:
    """Sorted ``y`` of the crossings of the object's surface with the lines along the jaw axis
    through the points ``xz`` ``(g, 2)`` (jaw frame, metres); one array per line."""
    T = invert(T_object_jaw)
    P = np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    tri = P[np.asarray(faces)]  # (m, 3, 3)
    xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2) + np.array([1.234e-7, 2.345e-7])
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    near = (lo[:, 0] <= xz[:, 0].max()) & (hi[:, 0] >= xz[:, 0].min())
    near &= (lo[:, 2] <= xz[:, 1].max()) & (hi[:, 2] >= xz[:, 1].min())
    tri = tri[near]
    if len(tri) == 0:
        return [np.zeros(0) for _ in range(len(xz))]
    a = tri[:, 0]
    e1 = tri[:, 1] - a
    e2 = tri[:, 2] - a
    den = e1[:, 0] * e2[:, 2] - e2[:, 0] * e1[:, 2]
    ok = np.abs(den) > 1e-14  # triangles seen edge-on along y cannot be hit by a y line
    a, e1, e2, den = a[ok], e1[ok], e2[ok], den[ok]
    dx = xz[:, :1] - a[None, :, 0]  # (g, m)
    dz = xz[:, 1:] - a[None, :, 2]
    u = (dx * e2[None, :, 2] - e2[None, :, 0] * dz) / den
    v = (e1[None, :, 0] * dz - dx * e1[None, :, 2]) / den
    hit = (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0)
    y = a[None, :, 1] + u * e1[None, :, 1] + v * e2[None, :, 1]
    return [np.sort(y[r][hit[r]]) for r in range(len(xz))]


def pad_section(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_jaw: np.ndarray,
    pad_width: float,
    pad_length: float,
    n: int = 9,
) -> list[np.ndarray] | None:
    """Crossings of the object's surface with lines along the jaw axis through an ``n x n``
    grid of the pad rectangle, one sorted array per line that meets the object; ``None`` when
    none does."""
    hx, hz = pad_width / 2.0, pad_length / 2.0
    gx, gz = np.meshgrid(np.linspace(-hx, hx, n) * 0.999, np.linspace(-hz, hz, n) * 0.999)
    lines = jaw_lines(vertices, faces, T_object_jaw, np.stack([gx.ravel(), gz.ravel()], 1))
    lines = [ys for ys in lines if len(ys)]
    return lines or None


def finger_penetration(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_jaw: np.ndarray,
    gripper: ReplayGripper,
    width: float,
    tol: float,
) -> float:
    """How deep (m) the plan's fingers, at ``width`` (m), reach into the object: sample points
    of each finger (its vertices and face centres, pulled ``tol`` towards the finger's centre)
    that lie inside the object (crossing parity along the jaw axis), as their depth below the
    surface."""
    deepest = 0.0
    T_jaw_tcp = invert(gripper.T_tcp_jaw())
    for part in gripper.parts:
        if part.finger_sign == 0:
            continue
        T = T_jaw_tcp @ gripper.part_pose(part, width)
        V = np.asarray(part.vertices, dtype=np.float64)
        pts = np.vstack([V, V[np.asarray(part.faces)].mean(axis=1)])
        c = V.mean(axis=0)
        d = c - pts
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        pts = pts + np.where(norm > tol, d / np.maximum(norm, 1e-12) * tol, d)
        pts = pts @ T[:3, :3].T + T[:3, 3]  # jaw frame
        for p, ys in zip(
            pts, jaw_lines(vertices, faces, T_object_jaw, pts[:, [0, 2]]), strict=True
        ):
            above = ys[ys > p[1]]
            if len(above) % 2 == 1:
                below = ys[ys < p[1]]
                depth = min(above.min() - p[1], p[1] - below.max() if len(below) else np.inf)
                deepest = max(deepest, float(depth) + tol)
    return deepest


def grasp_contact_problem(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_tcp: np.ndarray,
    gripper: ReplayGripper,
    width: float,
    obj: str,
) -> str:
    """Why the hand closed at ``width`` (m) with the TCP at ``T_object_tcp`` does not hold
    ``obj`` between its pads ('' when it does): nothing between the pads, fingers inside the
    object, or pads that do not touch it (within :data:`WIDTH_MATCH_TOL`)."""
    T_object_jaw = T_object_tcp @ gripper.T_tcp_jaw()
    lines = pad_section(vertices, faces, T_object_jaw, gripper.pad_width, gripper.finger_length)
    if lines is None:
        return f"no part of {obj} lies between the finger pads"
    tol = FINGER_PENETRATION_TOL
    pen = finger_penetration(vertices, faces, T_object_jaw, gripper, width, tol)
    if pen > 0.0:
        return f"fingers penetrate {obj} by {1000 * pen:.1f} mm (jaw width {1000 * width:.1f} mm)"
    between = np.concatenate([ys[np.abs(ys) <= width / 2.0 + tol] for ys in lines])
    if len(between) == 0:
        return f"no part of {obj} lies between the finger pads"
    y0, y1 = float(between.min()), float(between.max())
    extent = y1 - y0
    if extent < width - WIDTH_MATCH_TOL:
        return (
            f"{obj} spans {1000 * extent:.1f} mm between the pads but the jaw width is "
            f"{1000 * width:.1f} mm (the pads do not touch it)"
        )
    if min(y0 + width / 2.0, width / 2.0 - y1) > WIDTH_MATCH_TOL:
        return f"{obj} touches neither pad (jaw width {1000 * width:.1f} mm)"
    return ""
