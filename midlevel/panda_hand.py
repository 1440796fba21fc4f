"""The Franka Emika hand, from example-robot-data's Panda collision meshes.

The geometry is read from the ``example-robot-data`` distribution installed in the
environment (``robots/panda_description/meshes/collision/{hand,finger}.stl``), located through
the package metadata, never through a fixed path.

Kinematics (from ``panda.urdf``): the finger joints sit 58.4 mm along the hand's ``z`` and move
along ``±y`` by ``width/2`` each (0 to 40 mm); the TCP (``panda_hand_tcp``) is 103.4 mm along the
hand's ``z``; the hand is mounted on ``panda_link8`` (the flange) rotated by ``-pi/4`` about
``z``. The rubber pads are 17.5 mm wide (``x``) and 18.5 mm long (``z``), centred 0.25 mm past
the TCP.
"""

from __future__ import annotations

import importlib.metadata
import sys
from pathlib import Path
from typing import cast

import numpy as np
import trimesh

from lowlevel.errors import InputError
from lowlevel.transform import make_transform, rotation_about_axis
from midlevel.gripper import Gripper, GripperPart

__all__ = ["panda_hand", "panda_description_dir", "PANDA_TCP_OFFSET", "PANDA_MAX_WIDTH"]

#: Distance from the hand frame to the TCP along the hand's ``z``, metres.
PANDA_TCP_OFFSET = 0.1034
#: Height of the finger joints above the hand frame, metres.
PANDA_FINGER_JOINT_Z = 0.0584
#: Full stroke, metres (two fingers of 0..40 mm each).
PANDA_MAX_WIDTH = 0.08

_DESCRIPTION = Path("share") / "example-robot-data" / "robots" / "panda_description"


def panda_description_dir() -> Path:
    """The installed ``panda_description`` directory of example-robot-data.

    Looked up through the distribution's metadata first, then under every ``cmeel.prefix``
    found on ``sys.path`` and ``sys.prefix``.

    Raises:
        InputError: example-robot-data is not installed.
    """
    candidates: list[Path] = []
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        candidates.append(Path(str(dist.locate_file(Path("cmeel.prefix") / _DESCRIPTION))))
    except importlib.metadata.PackageNotFoundError:
        pass
    for entry in (*sys.path, sys.prefix):
        if entry:
            candidates.append(Path(entry) / "cmeel.prefix" / _DESCRIPTION)
            candidates.append(Path(entry) / _DESCRIPTION)
    for path in candidates:
        if (path / "meshes" / "collision" / "hand.stl").is_file():
            return path
    raise InputError(
        "the Panda hand needs the example-robot-data package (panda_description meshes); "
        "install it with pip install example-robot-data"
    )


def _hull_part(path: Path, name: str, T_tcp_part: np.ndarray, finger_sign: int) -> GripperPart:
    try:
        # force="mesh": one Trimesh (trimesh.load is typed as any of its geometries)
        mesh = cast(trimesh.Trimesh, trimesh.load(path, force="mesh"))
    except Exception as exc:  # a broken installation
        raise InputError(f"cannot read the Panda mesh {path}: {exc}") from None
    hull = mesh.convex_hull
    return GripperPart(
        name=name,
        vertices=np.asarray(hull.vertices, dtype=np.float64),
        faces=np.asarray(hull.faces, dtype=np.int64),
        T_tcp_part_closed=T_tcp_part,
        finger_sign=finger_sign,
    )


def panda_hand() -> Gripper:
    """The Franka hand as a :class:`~midlevel.gripper.Gripper` named ``"panda"``.

    Parts (convex hulls of the collision meshes, which are nearly convex already: the hull of
    ``hand.stl`` adds 0.01 % volume):

    * ``palm``: ``hand.stl``, fixed, at ``z = -0.1034`` in the TCP frame;
    * ``finger_left`` (``finger_sign=+1``) and ``finger_right`` (``-1``, the same mesh turned
      by ``pi`` about ``z``): ``finger.stl`` at ``z = 0.0584 - 0.1034`` whose inner faces lie
      at ``y = ±width/2``; the fingertips reach 8.8 mm past the TCP.

    ``max_width`` is 0.08 m, ``finger_length`` 17.6 mm (the rubber pad, 18.5 mm long, clipped to
    the 8.8 mm the mesh reaches past the TCP, kept symmetric about it), ``pad_width`` 17.5 mm,
    and ``T_mount_tcp`` the TCP pose in ``panda_link8``.
    """
    root = panda_description_dir() / "meshes" / "collision"
    z_joint = PANDA_FINGER_JOINT_Z - PANDA_TCP_OFFSET
    T_left = make_transform(None, [0.0, 0.0, z_joint])
    T_right = make_transform(rotation_about_axis([0, 0, 1], np.pi), [0.0, 0.0, z_joint])
    parts = (
        _hull_part(root / "hand.stl", "palm", make_transform(None, [0, 0, -PANDA_TCP_OFFSET]), 0),
        _hull_part(root / "finger.stl", "finger_left", T_left, +1),
        _hull_part(root / "finger.stl", "finger_right", T_right, -1),
    )
    T_flange_hand = make_transform(rotation_about_axis([0, 0, 1], -np.pi / 4), None)
    T_hand_tcp = make_transform(None, [0.0, 0.0, PANDA_TCP_OFFSET])
    return Gripper(
        name="panda",
        max_width=PANDA_MAX_WIDTH,
        parts=parts,
        finger_length=0.0176,
        pad_width=0.0175,
        T_mount_tcp=T_flange_hand @ T_hand_tcp,
        min_width=0.0,
    )
