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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError
from lowlevel.kinematics import jacobian_soa
from lowlevel.robot import Robot

__all__ = [
    "IKParams",
    "IKResult",
    "solve_ik",
    "solve_ik_path",
    "pose_error",
    "so3_log",
    "so3_exp",
    "interpolate_poses",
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


# --------------------------------------------------------------------------------------------
# SO(3) helpers
# --------------------------------------------------------------------------------------------
def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of rotations ``(..., 3, 3)`` (angle in [0, pi])."""
    R = np.asarray(R, dtype=np.float64)
    w = 0.5 * np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    s = np.linalg.norm(w, axis=-1)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    theta = np.arctan2(s, c)
    small = s < 1e-9
    factor = np.where(small, 1.0 + theta * theta / 6.0, theta / np.where(small, 1.0, s))
    out = w * factor[..., None]
    near_pi = c < -0.99
    if np.any(near_pi):
        Rn = R[near_pi]
        cn = c[near_pi][:, None, None]
        # symmetric part: (R + R^T) / 2 = cos(t) I + (1 - cos(t)) a a^T, exact for the axis
        B = (0.5 * (Rn + np.swapaxes(Rn, -1, -2)) - cn * np.eye(3)) / (1.0 - cn)
        k = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        col = np.take_along_axis(B, k[:, None, None].repeat(3, axis=1), axis=2)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        wn = w[near_pi]
        sign = np.where(np.sum(axis * wn, axis=-1) < 0, -1.0, 1.0)
        out[near_pi] = axis * (sign * theta[near_pi])[:, None]
    return out


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` of rotation vectors ``(..., 3)`` (Rodrigues)."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)
    small = theta < 1e-9
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(theta) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(theta)) / (safe * safe))
    K = np.zeros((*w.shape[:-1], 3, 3))
    K[..., 0, 1] = -w[..., 2]
    K[..., 0, 2] = w[..., 1]
    K[..., 1, 0] = w[..., 2]
    K[..., 1, 2] = -w[..., 0]
    K[..., 2, 0] = -w[..., 1]
    K[..., 2, 1] = w[..., 0]
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def pose_error(T_target: np.ndarray, T_actual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m) and rotation angle error (rad) between ``(..., 4, 4)`` poses."""
    T_target = np.asarray(T_target, dtype=np.float64)
    T_actual = np.asarray(T_actual, dtype=np.float64)
    dp = np.linalg.norm(T_target[..., :3, 3] - T_actual[..., :3, 3], axis=-1)
    Rerr = T_target[..., :3, :3] @ np.swapaxes(T_actual[..., :3, :3], -1, -2)
    return dp, np.linalg.norm(so3_log(Rerr), axis=-1)


def interpolate_poses(T_a: np.ndarray, T_b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses ``(m, k, 4, 4)`` along straight segments: linear position, geodesic rotation.

    Args:
        T_a, T_b: ``(m, 4, 4)`` float segment ends.
        s: ``(k,)`` float fractions in [0, 1].
    """
    s = np.asarray(s, dtype=np.float64)
    Ra, Rb = T_a[:, :3, :3], T_b[:, :3, :3]
    w = so3_log(np.swapaxes(Ra, -1, -2) @ Rb)  # (m, 3) in the frame of a
    out = np.zeros((len(T_a), len(s), 4, 4))
    out[..., :3, :3] = Ra[:, None] @ so3_exp(w[:, None, :] * s[None, :, None])
    out[..., :3, 3] = (1 - s)[None, :, None] * T_a[:, None, :3, 3] + s[None, :, None] * T_b[
        :, None, :3, 3
    ]
    out[..., 3, 3] = 1.0
    return out


# --------------------------------------------------------------------------------------------
# the solver
# --------------------------------------------------------------------------------------------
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


def _reference(robot: Robot, q_ref, n: int) -> np.ndarray:
    if q_ref is None:
        return np.repeat(robot.q_home[None], n, axis=0)
    q = np.asarray(q_ref, dtype=np.float64)
    if q.shape == (robot.n_arm,):
        q = np.repeat(q[None], n, axis=0)
    if q.shape != (n, robot.n_arm):
        raise InputError(f"q_ref must be ({robot.n_arm},) or ({n}, {robot.n_arm}), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError("q_ref contains NaN or inf")
    return q


def _wrap_toward(robot: Robot, Q: np.ndarray, Q_ref: np.ndarray, lo, hi) -> np.ndarray:
    """Shift revolute joints by multiples of 2 pi towards ``Q_ref`` where limits allow."""
    span = robot.q_upper - robot.q_lower
    wide = span > 2 * math.pi
    if not np.any(wide):
        return Q
    k = np.round((Q_ref - Q) / (2 * math.pi))
    shifted = Q + 2 * math.pi * k
    use = wide[None, :] & (shifted >= lo) & (shifted <= hi)
    return np.where(use, shifted, Q)


def _so3_log_soa(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(3, n)`` of rotations ``(3, 3, n)`` (batch axis last)."""
    w = 0.5 * np.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = np.arctan2(s, c)
    small = s < 1e-9
    factor = np.where(small, 1.0 + theta * theta / 6.0, theta / np.where(small, 1.0, s))
    out = w * factor
    near_pi = c < -0.99
    if np.any(near_pi):
        out[:, near_pi] = so3_log(R[:, :, near_pi].transpose(2, 0, 1)).T
    return out


def _solve_spd(A: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve ``A x = g`` for symmetric positive definite ``A`` ``(d, d, n)``, ``g`` ``(d, n)``.

    A right-looking Cholesky factorisation written over the batch axis (much faster than
    ``numpy.linalg.solve`` on many tiny systems). ``A`` is overwritten.
    """
    d = A.shape[0]
    for j in range(d):
        A[j, j] = np.sqrt(A[j, j])
        if j + 1 < d:
            col = A[j + 1 :, j]
            col /= A[j, j]
            A[j + 1 :, j + 1 :] -= col[:, None] * col[None, :]
    y = np.empty_like(g)
    for i in range(d):
        acc = g[i] - np.einsum("kn,kn->n", A[i, :i], y[:i]) if i else g[i]
        y[i] = acc / A[i, i]
    x = np.empty_like(g)
    for i in reversed(range(d)):
        acc = y[i] - np.einsum("kn,kn->n", A[i + 1 :, i], x[i + 1 :]) if i < d - 1 else y[i]
        x[i] = acc / A[i, i]
    return x


def _lm_step(J: np.ndarray, e: np.ndarray, lam: np.ndarray, free=None) -> np.ndarray:
    """``(d, n)`` step ``(J^T J + lam I)^-1 J^T e`` for ``J (6, d, n)``, ``e (6, n)``.

    ``free`` ``(d, n)`` bool removes the joints where it is False (their step is 0).
    """
    d = J.shape[1]
    if free is not None:
        J = J * free[None]
    A = np.einsum("rin,rjn->ijn", J, J)
    A[np.arange(d), np.arange(d)] += lam
    g = np.einsum("rin,rn->in", J, e)
    return _solve_spd(A, g)


def _iterate(robot, Q, R_t, p_t, lo, hi, params):
    """Run LM from seeds ``Q`` (m, n_arm) towards targets; returns (Q, pos_err, rot_err).

    Internally every array keeps the batch axis last (``(.., m)``) for vectorised speed.
    """
    m, d = Q.shape
    Qt = np.ascontiguousarray(Q.T)  # (d, m)
    Rt = np.ascontiguousarray(np.asarray(R_t).transpose(1, 2, 0))  # (3, 3, m) target rows
    pt = np.ascontiguousarray(np.asarray(p_t).T)  # (3, m)
    lo_c, hi_c = lo[:, None], hi[:, None]
    out_q = Qt.copy()
    out_pe = np.full(m, np.inf)
    out_re = np.full(m, np.inf)
    idx = np.arange(m)  # original rows of the active columns
    best = np.full(m, np.inf)
    best_it = np.zeros(m, dtype=np.int64)
    wrap = robot._arm_wraps[:, None]
    any_wrap = bool(np.any(wrap))
    revolute = robot._arm_revolute
    for it in range(params.max_iters + 1):
        C, p, axes, origins = robot.fk_soa(Qt)
        e_p = pt - p
        # R_err = R_target @ R^T, with R's columns in C: R_err[a, b] = sum_k Rt[a, k] C[k, b]
        R_err = np.einsum("akn,kbn->abn", Rt, C)
        e_r = _so3_log_soa(R_err)
        pe = np.sqrt(np.einsum("in,in->n", e_p, e_p))
        re = np.sqrt(np.einsum("in,in->n", e_r, e_r))
        out_q[:, idx] = Qt
        out_pe[idx] = pe
        out_re[idx] = re
        done = (pe < params.pos_tol) & (re < params.rot_tol)
        if it == params.max_iters:
            break
        err2 = pe * pe + re * re
        if params.stall_iters > 0:
            improved = err2 < 0.98 * best
            best = np.where(improved, err2, best)
            best_it = np.where(improved, it, best_it)
            done |= (it - best_it) > params.stall_iters
        if done.any():
            keep = ~done
            if not keep.any():
                break
            idx = idx[keep]
            Qt, Rt, pt = Qt[:, keep], Rt[:, :, keep], pt[:, keep]
            best, best_it, err2 = best[keep], best_it[keep], err2[keep]
            e_p, e_r, p = e_p[:, keep], e_r[:, keep], p[:, keep]
            axes, origins = axes[:, :, keep], origins[:, :, keep]
        J = jacobian_soa(revolute, p, axes, origins)  # (6, d, k)
        e = np.concatenate([e_p, e_r], axis=0)  # (6, k)
        lam = params.error_damping * err2 + params.damping
        # joints pinned at a limit whose error gradient J^T e points outwards leave the
        # Jacobian (an active set of joint limits)
        grad = np.einsum("rin,rn->in", J, e)
        blocked = ((Qt <= lo_c + 1e-12) & (grad < 0)) | ((Qt >= hi_c - 1e-12) & (grad > 0))
        if any_wrap:
            blocked &= ~wrap
        dq = _lm_step(J, e, lam, None if not blocked.any() else ~blocked)
        big = np.max(np.abs(dq), axis=0)
        scale = np.minimum(1.0, params.max_step / np.maximum(big, 1e-300))
        Qt = Qt + dq * scale
        if any_wrap:  # joints spanning a full turn are continuous: wrap instead of clamping
            Qt = np.where(wrap, (Qt - lo_c) % (2 * math.pi) + lo_c, Qt)
        Qt = np.clip(Qt, lo_c, hi_c)
    return out_q.T, out_pe, out_re


_SCHEDULE = (1, 2, 4, 8)


def _rounds(params: IKParams) -> list[tuple[int, int]]:
    """Restart schedule ``[(first restart index, restarts in the round), ...]``.

    Exhaustive: one round with every restart. Otherwise 1, 2, 4, ... restarts per round for the
    targets still unsolved (parallel restarts keep the arrays long and the rounds few).
    """
    if params.exhaustive:
        return [(0, params.n_restarts)]
    out, first = [], 0
    for k in _SCHEDULE:
        if first >= params.n_restarts:
            break
        k = min(k, params.n_restarts - first)
        out.append((first, k))
        first += k
    while first < params.n_restarts:
        k = min(_SCHEDULE[-1], params.n_restarts - first)
        out.append((first, k))
        first += k
    return out


#: Batches of at most this many targets are iterated one seed at a time (:func:`_iterate_one`,
#: pinocchio's C++ kinematics) instead of the numpy batch, whose per-iteration overhead
#: dominates below about 40 targets (Panda: 1 target 1,100/s instead of 170/s; the two meet
#: near 40 targets at ~1,700/s).
SMALL_BATCH = 32


class _PinocchioTCP:
    """The TCP pose and its geometric Jacobian at one configuration, from pinocchio (C++)."""

    def __init__(self, robot: Robot) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = robot.model
        self.data = robot.model.createData()
        self.q_full = np.array(robot._q_neutral, dtype=np.float64)
        self.idx_q = robot._arm_idx_q
        self.idx_v = np.array([robot.model.joints[j].idx_v for j in robot._arm_ids])
        self.frame = robot._tcp_frame_id
        self.R_base = np.array(robot.T_world_base[:3, :3], dtype=np.float64)
        self.t_base = np.array(robot.T_world_base[:3, 3], dtype=np.float64)
        self.reference = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.identity_base = bool(np.array_equal(robot.T_world_base, np.eye(4)))

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World TCP rotation ``(3, 3)``, position ``(3,)`` and Jacobian ``(6, n_arm)`` (rows
        v, w; world-aligned axes at the TCP) at ``q`` ``(n_arm,)``."""
        self.q_full[self.idx_q] = q
        J = self._pin.computeFrameJacobian(
            self.model, self.data, self.q_full, self.frame, self.reference
        )[:, self.idx_v]
        M = self.data.oMf[self.frame]
        if self.identity_base:
            return M.rotation, M.translation, J
        R = self.R_base @ M.rotation
        p = self.R_base @ M.translation + self.t_base
        J = np.concatenate([self.R_base @ J[:3], self.R_base @ J[3:]])
        return R, p, J


def _iterate_one(kin: _PinocchioTCP, robot: Robot, q, R_t, p_t, lo, hi, params):
    """:func:`_iterate` for one seed ``q`` ``(n_arm,)`` and one target; returns
    ``(q, pos_err, rot_err)`` of the last iterate (the same steps, stall rule and joint-limit
    active set)."""
    log3 = kin._pin.log3
    wrap = robot._arm_wraps
    any_wrap = bool(wrap.any())
    diag = np.arange(len(q))
    lo_edge, hi_edge = lo + 1e-12, hi - 1e-12
    pos_tol, rot_tol, max_step = params.pos_tol, params.rot_tol, params.max_step
    best, best_it = math.inf, 0
    e = np.empty(6)
    for it in range(params.max_iters + 1):
        R, p, J = kin(q)
        e[:3] = p_t - p
        e[3:] = log3(R_t @ R.T)
        pe = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        re = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
        if (pe < pos_tol and re < rot_tol) or it == params.max_iters:
            break
        err2 = pe * pe + re * re
        if params.stall_iters > 0:
            if err2 < 0.98 * best:
                best, best_it = err2, it
            if it - best_it > params.stall_iters:
                break
        grad = J.T @ e
        blocked = ((q <= lo_edge) & (grad < 0)) | ((q >= hi_edge) & (grad > 0))
        if any_wrap:
            blocked &= ~wrap
        if blocked.any():
            J = J * ~blocked
            grad = J.T @ e
        A = J.T @ J
        A[diag, diag] += params.error_damping * err2 + params.damping
        dq = np.linalg.solve(A, grad)
        big = float(np.abs(dq).max())
        q = q + dq * (max_step / big if big > max_step else 1.0)
        if any_wrap:
            q = np.where(wrap, (q - lo) % (2 * math.pi) + lo, q)
        q = np.minimum(np.maximum(q, lo), hi)
    return q, pe, re


def _iterate_each(kin: _PinocchioTCP, robot, Q, R_t, p_t, lo, hi, params):
    """:func:`_iterate` one seed at a time with :func:`_iterate_one` (for a few seeds)."""
    out_q = np.empty_like(Q)
    out_pe = np.empty(len(Q))
    out_re = np.empty(len(Q))
    for i in range(len(Q)):
        out_q[i], out_pe[i], out_re[i] = _iterate_one(
            kin, robot, Q[i], R_t[i], p_t[i], lo, hi, params
        )
    return out_q, out_pe, out_re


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
    n, d = len(T), robot.n_arm
    Q_ref = _reference(robot, q_ref, n)
    margin = np.minimum(params.limit_margin, 0.25 * (robot.q_upper - robot.q_lower))
    lo, hi = robot.q_lower + margin, robot.q_upper - margin
    R_t, p_t = T[:, :3, :3], T[:, :3, 3]
    rng = np.random.default_rng(params.seed)
    iterate = _iterate
    if n <= SMALL_BATCH:
        kin = _PinocchioTCP(robot)

        def iterate(robot, Q, R_t, p_t, lo, hi, params):
            return _iterate_each(kin, robot, Q, R_t, p_t, lo, hi, params)

    best_q = np.clip(Q_ref, lo, hi)
    best_pe = np.full(n, np.inf)
    best_re = np.full(n, np.inf)
    success = np.zeros(n, dtype=bool)
    best_dist = np.full(n, np.inf)
    for first, k in _rounds(params):
        todo = np.arange(n) if params.exhaustive else np.flatnonzero(~success)
        if len(todo) == 0:
            break
        # (k, len(todo), d) seeds: restart 0 from q_ref, the others uniform within limits
        n_rand = k - (1 if first == 0 else 0)
        rand = rng.uniform(lo, hi, size=(n_rand, n, d))[:, todo]
        parts = [np.clip(Q_ref[todo], lo, hi)[None]] if first == 0 else []
        seeds = np.concatenate(parts + [rand], axis=0).reshape(-1, d)
        rows = np.tile(todo, k)
        q, pe, re = iterate(robot, seeds, R_t[rows], p_t[rows], lo, hi, params)
        q = _wrap_toward(robot, q, Q_ref[rows], lo, hi)
        ok = (pe < params.pos_tol) & (re < params.rot_tol)
        dist = np.linalg.norm(q - Q_ref[rows], axis=1)
        # best candidate per target: successes first, then closest to q_ref / smallest error
        score = np.where(ok, dist, np.inf)
        fallback = pe + re
        order = np.lexsort((fallback, score, rows))
        first_of = np.ones(len(order), dtype=bool)
        first_of[1:] = rows[order][1:] != rows[order][:-1]
        pick = order[first_of]  # one candidate per target of `todo`, in ascending row order
        t_idx = rows[pick]
        ok_p, dist_p = ok[pick], dist[pick]
        better = np.where(
            ok_p,
            ~success[t_idx] | (dist_p < best_dist[t_idx]),
            ~success[t_idx] & (fallback[pick] < best_pe[t_idx] + best_re[t_idx]),
        )
        idx = t_idx[better]
        sel = pick[better]
        best_q[idx] = q[sel]
        best_pe[idx] = pe[sel]
        best_re[idx] = re[sel]
        best_dist[idx] = np.where(ok[sel], dist[sel], np.inf)
        success[idx] |= ok[sel]
    return IKResult(q=best_q, success=success, pos_err=best_pe, rot_err=best_re)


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
    q0 = _reference(robot, q_start, m)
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
    ok = robot.within_limits(q0, tol=1e-9).copy()
    prev = np.clip(q0, lo, hi)
    for k in range(n_steps):
        Tk = poses[:, k]
        q, pe, re = _iterate(robot, prev, Tk[:, :3, :3], Tk[:, :3, 3], lo, hi, step_params)
        conv = (pe < step_params.pos_tol) & (re < step_params.rot_tol)
        jump = np.max(np.abs(q - prev), axis=1) > max_joint_step
        ok &= conv & ~jump
        out[:, k] = q
        prev = q
    if single:
        return out[0], bool(ok[0])
    return out, ok
