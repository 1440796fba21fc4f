"""Batched inverse kinematics in numpy: many targets at once, seeded restarts, joint limits.

Algorithm
---------
For every target pose ``T* = (R*, p*)`` the solver minimises the pose error

    e(q) = [ p* - p(q) ;  log(R* R(q)^T) ]        (metres ; radians, world-aligned axes)

i.e. the logarithm on SE(3) taken as the product R^3 x SO(3) (translation difference and the
exact SO(3) logarithm of the rotation error, robust up to and at pi). The geometric Jacobian
``J`` (world-aligned, at the TCP) is exact for this error to first order. Each iteration is a
Levenberg-Marquardt step with the error-dependent damping of Sugihara (2011),

    dq = (J^T J + (mu |e|^2 + lambda) I)^-1 J^T e,

which behaves like gradient descent far from the target and like Gauss-Newton near it. The
step is scaled so that no joint moves more than ``max_step`` rad, then the configuration is
projected into ``[q_lower + margin, q_upper - margin]``, so every iterate (and every returned
solution) is strictly within the joint limits.

Everything is vectorised over the targets: forward kinematics and the Jacobian come from
:meth:`lowlevel.robot.Robot.fk_soa` (numpy, built from pinocchio's joint placements), the
linear systems from one batched ``numpy.linalg.solve``. Converged targets leave the active set
each iteration, so the cost follows the number of unsolved targets. A few targets (at most
:data:`SMALL_BATCH`) are solved one at a time with pinocchio's C++ kinematics and the same
steps, seeds and choice among restarts, which avoids the batch's per-iteration overhead.

Restarts: restart 0 starts from the reference configuration ``q_ref``; restarts 1.. start
from uniform random configurations within the limits (``numpy.random.default_rng(seed)``,
drawn for every target whether it needs them or not, so a target's result depends only on
its own data, the seed and the batch size). Restarts run in rounds of 1, 2, 4, ... parallel
seeds for the targets still unsolved; within a round, and across rounds, the successful
solution closest to ``q_ref`` (Euclidean joint distance) wins. With ``exhaustive=False``
(default) a target stops after the first round that solves it -- the q_ref-seeded solution,
when it exists, is usually the nearest. With ``exhaustive=True`` all ``n_restarts`` seeds run
in one round for every target. Revolute joints whose range
exceeds 2 pi are shifted by multiples of 2 pi towards ``q_ref`` when that stays in limits.

Modules: the iterations are in :mod:`lowlevel.ik_solvers`, the seeds, restart rounds and the
choice among restarts in :mod:`lowlevel.ik_seeds`, the SO(3) logarithm and the pose
interpolation in :mod:`lowlevel.transform`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError
from lowlevel.ik_seeds import (
    BestSolutions,
    reference_configurations,
    restart_rounds,
    round_seeds,
    wrap_toward,
)
from lowlevel.ik_solvers import PinocchioTCP, iterate, iterate_each
from lowlevel.robot import Robot
from lowlevel.transform import interpolate_poses

__all__ = [
    "IKParams",
    "IKResult",
    "solve_ik",
    "solve_ik_path",
    "SMALL_BATCH",
]


@dataclass(frozen=True)
class IKParams:
    """Parameters of :func:`solve_ik`.

    Attributes:
        pos_tol: position tolerance, metres.
        rot_tol: rotation tolerance, radians.
        max_iters: iterations per restart.
        damping: constant part ``lambda`` of the LM damping.
        error_damping: weight of the squared error in the LM damping.
        n_restarts: restarts per target (the first from ``q_ref``).
        seed: seed of the random restarts.
        max_step: largest joint change per iteration, rad (or m).
        limit_margin: solutions are kept this far inside the joint limits.
        exhaustive: run every restart and keep the success closest to ``q_ref``.
        stall_iters: a restart whose error has not improved by 1 % over this many iterations
            is abandoned (0 disables).
    """

    pos_tol: float = 1e-4
    rot_tol: float = 1e-3
    max_iters: int = 25
    damping: float = 1e-6
    error_damping: float = 0.01
    n_restarts: int = 12
    seed: int = 0
    max_step: float = 1.0
    limit_margin: float = 1e-6
    exhaustive: bool = False
    stall_iters: int = 8

    def __post_init__(self) -> None:
        if self.pos_tol <= 0 or self.rot_tol <= 0:
            raise InputError("IKParams: pos_tol and rot_tol must be positive")
        if self.max_iters < 1 or self.n_restarts < 1:
            raise InputError("IKParams: max_iters and n_restarts must be >= 1")
        if (
            self.damping < 0
            or self.error_damping < 0
            or self.max_step <= 0
            or self.limit_margin < 0
        ):
            raise InputError("IKParams: damping >= 0, max_step > 0, limit_margin >= 0 required")


@dataclass(frozen=True)
class IKResult:
    """Result of :func:`solve_ik` for ``n`` targets.

    Attributes:
        q: ``(n, n_arm)`` float, the solutions (the best attempt where ``success`` is False).
        success: ``(n,)`` bool, within ``pos_tol`` and ``rot_tol``.
        pos_err: ``(n,)`` float, metres.
        rot_err: ``(n,)`` float, radians.
    """

    q: np.ndarray
    success: np.ndarray
    pos_err: np.ndarray
    rot_err: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q", "success", "pos_err", "rot_err"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return len(self.success)

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success)) if len(self.success) else 0.0


def _check_targets(T: np.ndarray) -> tuple[np.ndarray, bool]:
    T = np.asarray(T, dtype=np.float64)
    single = T.shape == (4, 4)
    if single:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"IK targets must be (4, 4) or (n, 4, 4), got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError("IK targets contain NaN or inf")
    R = T[:, :3, :3]
    if not np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-6):
        raise InputError("IK targets must be rigid transforms (orthonormal rotation blocks)")
    return T, single


#: Batches of at most this many targets are iterated one seed at a time (:func:`lowlevel.ik_solvers.iterate_each`,
#: pinocchio's C++ kinematics) instead of the numpy batch, whose per-iteration overhead
#: dominates below about 40 targets (Panda: 1 target 1,100/s instead of 170/s; the two meet
#: near 40 targets at ~1,700/s).
SMALL_BATCH = 32


def solve_ik(
    robot: Robot,
    T_world_tcp: np.ndarray,
    q_ref: np.ndarray | None = None,
    params: IKParams | None = None,
) -> IKResult:
    """Solve IK for a batch of TCP poses.

    Args:
        robot: the robot.
        T_world_tcp: ``(n, 4, 4)`` (or ``(4, 4)``) float target TCP poses in the world.
        q_ref: ``(n_arm,)`` or ``(n, n_arm)`` reference configuration(s): the first restart's
            seed and the distance reference (default ``robot.q_home``).
        params: solver parameters (default :class:`IKParams()`).

    Returns:
        :class:`IKResult` with ``n`` rows (``n = 1`` for a single ``(4, 4)`` target). Failure
        is reported through ``success``, never raised.
    """
    params = params or IKParams()
    T, _ = _check_targets(T_world_tcp)
    n = len(T)
    Q_ref = reference_configurations(robot, q_ref, n)
    margin = np.minimum(params.limit_margin, 0.25 * (robot.q_upper - robot.q_lower))
    lo, hi = robot.q_lower + margin, robot.q_upper - margin
    R_t, p_t = T[:, :3, :3], T[:, :3, 3]
    rng = np.random.default_rng(params.seed)
    iterate_fn = iterate
    # pinocchio's model has no mimic joints (they are independent there): an arm whose chain
    # holds one runs the numpy kinematics, which make the followers follow
    if n <= SMALL_BATCH and not robot.chain_mimic_joint_names:
        kin = PinocchioTCP(robot)

        def iterate_fn(robot, Q, R_t, p_t, lo, hi, params):
            return iterate_each(kin, robot, Q, R_t, p_t, lo, hi, params)

    best = BestSolutions(Q_ref, lo, hi)
    for first, k in restart_rounds(params):
        todo = np.arange(n) if params.exhaustive else np.flatnonzero(~best.success)
        if len(todo) == 0:
            break
        seeds, rows = round_seeds(rng, first, k, todo, Q_ref, lo, hi)
        q, pe, re = iterate_fn(robot, seeds, R_t[rows], p_t[rows], lo, hi, params)
        q = wrap_toward(robot, q, Q_ref[rows], lo, hi)
        ok = (pe < params.pos_tol) & (re < params.rot_tol)
        dist = np.linalg.norm(q - Q_ref[rows], axis=1)
        best.update(rows, q, pe, re, ok, dist)
    return IKResult(q=best.q, success=best.success, pos_err=best.pe, rot_err=best.re)


def solve_ik_path(
    robot: Robot,
    T_start: np.ndarray,
    T_goal: np.ndarray,
    n_steps: int,
    q_start: np.ndarray,
    max_joint_step: float = 0.2,
    params: IKParams | None = None,
) -> tuple[np.ndarray, np.ndarray | bool]:
    """Track IK along straight Cartesian segments (linear position, geodesic rotation).

    Step ``k`` solves IK at ``interpolate(T_start, T_goal, k / (n_steps - 1))`` seeded from
    step ``k - 1`` (step 0 from ``q_start``) with a single restart. A segment is ok when every
    step converges and no joint moves more than ``max_joint_step`` between consecutive steps
    (including ``q_start`` to step 0): a larger step is a configuration jump (a branch switch
    near a singularity or a joint limit).

    Args:
        T_start, T_goal: ``(4, 4)`` or ``(m, 4, 4)`` float world TCP poses.
        n_steps: number of waypoints (>= 2), both ends included.
        q_start: ``(n_arm,)`` or ``(m, n_arm)`` configurations at ``T_start``.
        max_joint_step: jump threshold, rad (or m) per step.
        params: IK parameters (``n_restarts`` and ``exhaustive`` are ignored).

    Returns:
        ``(Q, ok)``: ``(m, n_steps, n_arm)`` float and ``(m,)`` bool; ``(n_steps, n_arm)`` and
        a bool for single-segment input.
    """
    if n_steps < 2:
        raise InputError(f"solve_ik_path needs n_steps >= 2, got {n_steps}")
    if max_joint_step <= 0:
        raise InputError("max_joint_step must be positive")
    Ta, single = _check_targets(T_start)
    Tb, _ = _check_targets(T_goal)
    if Tb.shape != Ta.shape:
        raise InputError(f"T_start and T_goal shapes differ: {Ta.shape} vs {Tb.shape}")
    m = len(Ta)
    q0 = reference_configurations(robot, q_start, m)
    base = params or IKParams()
    step_params = IKParams(
        pos_tol=base.pos_tol,
        rot_tol=base.rot_tol,
        max_iters=base.max_iters,
        damping=base.damping,
        error_damping=base.error_damping,
        n_restarts=1,
        seed=base.seed,
        max_step=min(base.max_step, max_joint_step),
        limit_margin=base.limit_margin,
        exhaustive=False,
        stall_iters=base.stall_iters,
    )
    margin = np.minimum(step_params.limit_margin, 0.25 * (robot.q_upper - robot.q_lower))
    lo, hi = robot.q_lower + margin, robot.q_upper - margin
    poses = interpolate_poses(Ta, Tb, np.linspace(0.0, 1.0, n_steps))
    out = np.empty((m, n_steps, robot.n_arm))
    ok = np.array(robot.within_limits(q0, tol=1e-9), dtype=bool)  # (m,): q0 is (m, n_arm)
    prev = np.clip(q0, lo, hi)
    for k in range(n_steps):
        Tk = poses[:, k]
        q, pe, re = iterate(robot, prev, Tk[:, :3, :3], Tk[:, :3, 3], lo, hi, step_params)
        # a joint wider than a turn takes the angle nearest the previous step's (the solver
        # may return another turn of it: no motion, not a jump)
        q = wrap_toward(robot, q, prev, lo, hi)
        conv = (pe < step_params.pos_tol) & (re < step_params.rot_tol)
        jump = np.max(np.abs(q - prev), axis=1) > max_joint_step
        ok &= conv & ~jump
        out[:, k] = q
        prev = q
    if single:
        return out[0], bool(ok[0])
    return out, ok
