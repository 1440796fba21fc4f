"""The one table of versions: every kind of cached result and the version of the code behind it.

:func:`midlevel.cache.keys.make_key` puts the version of its kind into every key, so an entry
written by another version is never served (it simply misses). Bump a number in the same commit
as any change that alters what that code returns for the same inputs. Modules that cache a
result name its kind (the first argument of ``make_key``); none defines a version of its own.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["SCHEMA_VERSION", "ALGORITHM_VERSIONS", "KIND_VERSIONS", "algorithm_version", "version"]

#: Bumped whenever the layout of stored values changes; older databases are rebuilt.
SCHEMA_VERSION = 1

#: Version of the algorithm behind each kind of cached result:
#:
#: * ``"grasps"``: :func:`midlevel.grasps.plan_grasps` (sampling, pad seating, friction-cone
#:   test, robustness under pose noise, hand rotations, hand collision, de-duplication) and the
#:   gripper models it uses;
#: * ``"placements"``: :func:`midlevel.placements.plan_placements` (stable facets, margins,
#:   drop probabilities, tipping angles, which placements hold, grasp association against the
#:   table and obstacles);
#: * ``"drop-test"``: the MuJoCo drop test of :mod:`midlevel.droptest` (model, protocol,
#:   thresholds): it keys the drop test's verdicts kept in memory, and the cached placements
#:   (which hold its verdicts) carry it too;
#: * ``"regrasp-nodes"``: the offline part of :class:`midlevel.regrasp.RegraspSolver` (the
#:   grasps that survive hand collision, IK, the straight primitives and robot collision at
#:   each regrasp or goal node), including the IK and collision code of :mod:`lowlevel` it
#:   calls;
#: * ``"symbolic"``: what :func:`tamp.core.symbolic.plan_symbolic` returns for the same PDDL (the
#:   engines' calls, the result's form);
#: * ``"motion"``: what :func:`tamp.core.motion.plan_action_motion` returns for the same inputs,
#:   including the motion planning, IK and collision code of :mod:`lowlevel` it calls;
#: * ``"validation"``: the reports of :func:`tamp.core.verdicts.validate_cached` beyond the
#:   validator's own source (which its keys hold as a digest): the :mod:`lowlevel` code the
#:   validator calls and the report's stored form;
#: * ``"collision-matrix"``: the allowed self-collision matrix of
#:   :func:`lowlevel.collision_matrix.compute_collision_matrix` (the classification, the
#:   configuration sampler, the collision code of :mod:`lowlevel` it calls) and its stored form.
ALGORITHM_VERSIONS: Mapping[str, int] = MappingProxyType(
    {
        "grasps": 9,
        "placements": 6,
        "drop-test": 1,
        "regrasp-nodes": 11,
        "symbolic": 2,
        "motion": 1,
        "validation": 1,
        "collision-matrix": 1,
    }
)
#: Cache kinds (the first argument of ``make_key``) -> their entry of :data:`ALGORITHM_VERSIONS`.
KIND_VERSIONS: Mapping[str, str] = MappingProxyType(
    {
        "grasps": "grasps",
        "placements": "placements",
        "regrasp-solver": "regrasp-nodes",
        "regrasp-nodes": "regrasp-nodes",
        "goal-node": "regrasp-nodes",
        "start-node": "regrasp-nodes",
        "symbolic": "symbolic",
        "motion": "motion",
        "validation": "validation",
        "collision-matrix": "collision-matrix",
    }
)


def algorithm_version(kind: str, versions: Mapping[str, int] | None = None) -> object:
    """The algorithm version that goes into the keys of ``kind``: its entry of ``versions``
    (default :data:`ALGORITHM_VERSIONS`), or for a kind not listed in :data:`KIND_VERSIONS` the
    whole table (so that bumping any version invalidates it too)."""
    table = ALGORITHM_VERSIONS if versions is None else versions
    family = KIND_VERSIONS.get(kind)
    if family is None:
        return dict(sorted(table.items()))
    return {family: int(table[family])}


def version(entry: str) -> int:
    """The version of the table entry ``entry`` (e.g. ``"drop-test"``), as it stands now."""
    return int(ALGORITHM_VERSIONS[entry])
