"""Defects of today's planners and shipped scenes that the independent validator reports,
each fixed in another part of issue 9.

A test that needs a fully valid shipped plan is a strict xfail naming the defects it waits
for (:func:`pending`): it fails (XPASS) as soon as the last of them is fixed, and the marker
must then go. Tests that check the rest of such a plan accept exactly these violation kinds
(:data:`KIND`), so that any other violation still fails them.
"""

from __future__ import annotations

import pytest

__all__ = ["FINGER_SPEED", "DRILL_IN_MID_AIR", "PUZZLE_Z_GOAL", "UR5_FINGERS", "KIND", "pending"]

FINGER_SPEED = (
    "the jaws close and open within one 5 mm Cartesian step, faster than the URDF finger "
    "limit (finger-speed), see issue 9 item 6"
)
DRILL_IN_MID_AIR = "drill released in mid-air, see issue 9 item 4"
PUZZLE_Z_GOAL = (
    "puzzle_z's goal has its centre of mass over the edge of its support face "
    "(unstable-release), see issue 9 item 3"
)
UR5_FINGERS = (
    "the planners do not see the Robotiq fingers, which hit the table (collision), see issue 9 "
    "item 1"
)
#: The violation kind each defect shows as.
KIND = {
    FINGER_SPEED: "finger-speed",
    DRILL_IN_MID_AIR: "unstable-release",
    PUZZLE_Z_GOAL: "unstable-release",
    UR5_FINGERS: "collision",
}


def pending(*defects: str) -> pytest.MarkDecorator:
    """A strict xfail waiting for ``defects``."""
    return pytest.mark.xfail(strict=True, reason="; ".join(defects))
