"""The single exception root of the project and its per-tier branches.

Every error raised on purpose by ``lowlevel``, ``midlevel`` or ``tamp`` derives from
:class:`ReorientError`. Each carries the ``tier`` that failed so that a user (or the CLI)
can report *which* part of the system gave up and why.
"""

from __future__ import annotations

__all__ = [
    "ReorientError",
    "InputError",
    "LowLevelError",
    "MidLevelError",
    "SymbolicError",
]


class ReorientError(Exception):
    """Root of every error raised by this project.

    Attributes:
        tier: ``"input"``, ``"low-level"``, ``"mid-level"`` or ``"symbolic"``.
    """

    tier: str = "unknown"

    def __str__(self) -> str:  # one line, no traceback material
        return " ".join(super().__str__().split())


class InputError(ReorientError, ValueError):
    """Bad input from the user: a missing file, a broken mesh, an invalid parameter."""

    tier = "input"


class LowLevelError(ReorientError):
    """The low-level tier (robot model, kinematics, collision, motion planning) failed."""

    tier = "low-level"


class MidLevelError(ReorientError):
    """The mid-level tier (grasps, placements, regrasp graph) failed."""

    tier = "mid-level"


class SymbolicError(ReorientError):
    """The symbolic tier (PDDL parsing, task planning, attachment loop) failed."""

    tier = "symbolic"
