"""The allowed self-collision matrix of a robot without an SRDF, derived as MoveIt's Setup
Assistant derives it (``compute_default_collisions.cpp``).

Every pair of distinct links with collision geometry (a mounted tool's parts are links too)
is classified, in this order:

1. ``"adjacent"``: the links are parent and child in the tree of links with geometry (a link
   without geometry in between is skipped, like MoveIt's connection graph), or rigidly
   attached to each other (same joint frame; this includes two links fixed to the world);
2. ``"default"``: the links are in collision at the default configuration (the neutral
   configuration, zeros, clipped into the joint limits);
3. ``"always"``: the links collide in more than ``always_fraction`` (MoveIt's 95 %) of a batch
   of ``always_batch`` (MoveIt's 200) sampled configurations; batches repeat until one
   disables nothing new (MoveIt's fixpoint loop);
4. ``"never"``: the links collide in none of ``samples`` (MoveIt's default 10,000) further
   sampled configurations.

The other pairs stay checked. Configurations are drawn uniformly within the arm's joint
limits by ``numpy.random.default_rng(seed)`` (a joint spanning more than a turn, or without
finite limits, is drawn within one turn around its middle, or in ``[-pi, pi]``: every pose it
reaches), the jaw at its open width (``robot.width_limits[1]``, the fingers apart). Like
MoveIt's result, "never" is a statistical verdict: a pair that collides in a region of the
joint space the samples missed is disabled too.

Which pairs collide in a sampled configuration comes from the batched checker
:class:`lowlevel.robot_collision.RobotCollisionChecker` (numpy poses and broad phase for the
whole batch, fcl on the candidates); pairs already seen colliding leave the checked set, so
the expensive pairs are not tested again. The Panda's 10,000 samples take about 0.3 s, the
UR5's 0.2 s (2 cores shared).

:meth:`lowlevel.robot.Robot.with_disabled_pairs` applies the result:
``robot.with_disabled_pairs(matrix.disabled_pairs)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision import RobotCollisionChecker

__all__ = [
    "ADJACENT",
    "ALWAYS",
    "DEFAULT",
    "NEVER",
    "REASONS",
    "CollisionMatrix",
    "adjacent_pairs",
    "compute_collision_matrix",
    "geometry_pairs",
    "sample_configurations",
]

ADJACENT = "adjacent"
DEFAULT = "default"
ALWAYS = "always"
NEVER = "never"
#: The reasons a pair is disabled, in the order they are decided.
REASONS = (ADJACENT, DEFAULT, ALWAYS, NEVER)

#: Configurations checked together in the "never" phase (pairs seen colliding leave the
#: checked set between chunks).
_CHUNK = 1000

Pair = tuple[str, str]


@dataclass(frozen=True)
class CollisionMatrix:
    """The allowed self-collision matrix of a robot.

    Attributes:
        robot: the robot's name.
        links: the links (and tool parts) with collision geometry.
        disabled: ``(link_a, link_b, reason)`` with ``link_a < link_b``, sorted: the pairs never
            checked and why (one of :data:`REASONS`).
        checked: ``(link_a, link_b)`` sorted: the pairs still checked (each was seen colliding
            in some sampled configuration).
        samples: configurations of the "never" phase.
        seed: seed of the configuration sampler.
        always_fraction: the fraction of a batch above which a pair is "always" colliding.
        always_samples: configurations drawn by the "always" phase (batches of 200).
        width: metres, the jaw width of every checked configuration.
    """

    robot: str
    links: tuple[str, ...]
    disabled: tuple[tuple[str, str, str], ...]
    checked: tuple[Pair, ...]
    samples: int
    seed: int
    always_fraction: float
    always_samples: int
    width: float

    @property
    def disabled_pairs(self) -> frozenset[frozenset[str]]:
        """The disabled pairs as ``frozenset({link_a, link_b})`` (as ``Robot.disabled_pairs``)."""
        return frozenset(frozenset((a, b)) for a, b, _ in self.disabled)

    def reason(self, link_a: str, link_b: str) -> str | None:
        """Why the pair is disabled, or ``None`` when it is checked (or unknown)."""
        key = (link_a, link_b) if link_a < link_b else (link_b, link_a)
        return next((r for a, b, r in self.disabled if (a, b) == key), None)

    def pairs(self, reason: str) -> tuple[Pair, ...]:
        """The pairs disabled for ``reason``, sorted."""
        return tuple((a, b) for a, b, r in self.disabled if r == reason)

    def counts(self) -> dict[str, int]:
        """Number of disabled pairs per reason (every reason of :data:`REASONS`), and
        ``"checked"``."""
        out = {r: 0 for r in REASONS}
        for _, _, r in self.disabled:
            out[r] += 1
        out["checked"] = len(self.checked)
        return out


def geometry_pairs(robot: Robot) -> list[Pair]:
    """Every pair of distinct links with collision geometry, ``(a, b)`` with ``a < b``, sorted."""
    links = sorted(robot.link_names)
    return [(a, b) for i, a in enumerate(links) for b in links[i + 1 :]]


def adjacent_pairs(robot: Robot) -> set[Pair]:
    """The ``"adjacent"`` pairs: parent and child among the links with geometry
    (``robot.link_parents``), and links rigid with the same joint frame."""
    joint = {g.link: g.joint_id for g in robot.collision_geoms}
    out: set[Pair] = set()
    for a, parent in robot.link_parents.items():
        if parent is not None and parent != a and a in joint and parent in joint:
            out.add((a, parent) if a < parent else (parent, a))
    for a, b in geometry_pairs(robot):
        if joint[a] == joint[b]:
            out.add((a, b))
    return out


def sample_configurations(robot: Robot, n: int, rng: np.random.Generator) -> np.ndarray:
    """``(n, n_arm)`` configurations drawn uniformly within the joint limits (a joint spanning
    more than a turn within one turn around its middle, one without finite limits in
    ``[-pi, pi]``)."""
    lo = np.array(robot.q_lower, dtype=np.float64)
    hi = np.array(robot.q_upper, dtype=np.float64)
    infinite = ~(np.isfinite(lo) & np.isfinite(hi))
    lo[infinite], hi[infinite] = -math.pi, math.pi
    wide = (hi - lo > 2 * math.pi) & ~infinite
    mid = (lo + hi) / 2.0
    lo[wide], hi[wide] = mid[wide] - math.pi, mid[wide] + math.pi
    return rng.uniform(lo, hi, size=(int(n), robot.n_arm))


class _PairProbe(RobotCollisionChecker):
    """The batched checker restricted to given link pairs, reporting which of them collide."""

    def __init__(self, robot: Robot, pairs: Iterable[Pair]) -> None:
        keep = set(pairs)
        skip = frozenset(frozenset(p) for p in geometry_pairs(robot) if p not in keep)
        probe = robot.with_disabled_pairs(skip)
        # with_disabled_pairs only adds: the probe's set must be exactly the skipped pairs
        probe.disabled_pairs = skip
        super().__init__(probe, CollisionScene())
        self.pairs = sorted(keep)
        self._index = {p: i for i, p in enumerate(self.pairs)}

    def hits(self, Q: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
        """``(configuration indices, pair indices)`` of every colliding pair of ``self.pairs``
        at configurations ``Q`` ``(n, n_arm)`` and jaw ``width`` (m); each (configuration,
        pair) at most once."""
        if not self.pairs or not len(Q):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        Q, w = self._prepare(Q, width, batch=True)
        index = self._index
        found = {(c, index[p]) for c, p in self._collisions(Q, w, None, False)}
        arr = np.array(sorted(found), dtype=np.int64).reshape(-1, 2)
        return arr[:, 0], arr[:, 1]

    def ever(self, Q: np.ndarray, width: float) -> set[Pair]:
        """The pairs colliding in some configuration of ``Q``."""
        _, p = self.hits(Q, width)
        return {self.pairs[i] for i in np.unique(p)}


def compute_collision_matrix(
    robot: Robot,
    samples: int = 10_000,
    seed: int = 0,
    *,
    always_fraction: float = 0.95,
    always_batch: int = 200,
    width: float | None = None,
    q_default: np.ndarray | None = None,
) -> CollisionMatrix:
    """The allowed self-collision matrix of ``robot`` (see the module docstring).

    ``robot.disabled_pairs`` (e.g. an SRDF's) are ignored: every pair of links with geometry is
    classified afresh.

    Args:
        robot: the robot (with its mounted tool, if any).
        samples: configurations of the "never" phase (MoveIt's default 10,000), >= 1.
        seed: seed of ``numpy.random.default_rng``, which draws every configuration.
        always_fraction: a pair colliding in more than this fraction of a batch is "always"
            colliding (MoveIt's 0.95), in ``(0, 1]``.
        always_batch: configurations per batch of the "always" phase (MoveIt's 200), >= 1.
        width: metres, the jaw width of every configuration (default: open,
            ``robot.width_limits[1]``).
        q_default: ``(n_arm,)`` the default configuration (default: zeros clipped into the
            joint limits).
    """
    where = f"robot {robot.name!r} ({robot.urdf_path.name})"
    if int(samples) != samples or samples < 1:
        raise InputError(f"{where}: collision matrix samples must be a positive integer")
    if int(always_batch) != always_batch or always_batch < 1:
        raise InputError(f"{where}: collision matrix always_batch must be a positive integer")
    if not (0.0 < always_fraction <= 1.0):
        raise InputError(f"{where}: always_fraction must be in (0, 1], got {always_fraction}")
    w = float(robot.width_limits[1] if width is None else width)
    q0 = robot.clip(np.zeros(robot.n_arm)) if q_default is None else robot.check_q(q_default)
    rng = np.random.default_rng(int(seed))
    reasons: dict[Pair, str] = {p: ADJACENT for p in adjacent_pairs(robot)}
    remaining = [p for p in geometry_pairs(robot) if p not in reasons]

    # default configuration
    for p in _PairProbe(robot, remaining).ever(q0[None], w):
        reasons[p] = DEFAULT
    remaining = [p for p in remaining if p not in reasons]

    # always in collision: batches until one disables nothing new
    seen: set[Pair] = set()
    always_samples = 0
    limit = always_fraction * always_batch
    while remaining:
        probe = _PairProbe(robot, remaining)
        _, hit_index = probe.hits(sample_configurations(robot, always_batch, rng), w)
        always_samples += always_batch
        counts = np.bincount(hit_index, minlength=len(probe.pairs))
        seen |= {probe.pairs[i] for i in np.flatnonzero(counts)}
        new = [probe.pairs[i] for i in np.flatnonzero(counts > limit)]
        if not new:
            break
        for pair in new:
            reasons[pair] = ALWAYS
        remaining = [q for q in remaining if q not in reasons]

    # never in collision: pairs seen colliding leave the checked set
    unseen = [p for p in remaining if p not in seen]
    left = int(samples)
    while left > 0:
        n = min(_CHUNK, left)
        Q = sample_configurations(robot, n, rng)  # drawn even when no pair is left: same stream
        left -= n
        if unseen:
            hit = _PairProbe(robot, unseen).ever(Q, w)
            seen |= hit
            unseen = [p for p in unseen if p not in hit]
    for p in unseen:
        reasons[p] = NEVER
    checked = tuple(sorted(p for p in remaining if p not in reasons))
    return CollisionMatrix(
        robot=robot.name,
        links=tuple(robot.link_names),
        disabled=tuple(sorted((a, b, r) for (a, b), r in reasons.items())),
        checked=checked,
        samples=int(samples),
        seed=int(seed),
        always_fraction=float(always_fraction),
        always_samples=always_samples,
        width=w,
    )
