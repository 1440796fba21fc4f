"""The Levenberg-Marquardt iterations of the IK solver, from given seeds towards given targets.

Two implementations of the same steps (see :mod:`lowlevel.ik` for the algorithm): the numpy
batch (:func:`iterate`, every array with the batch axis last, kinematics from
:meth:`lowlevel.robot.Robot.fk_soa`) and one seed at a time with pinocchio's C++ kinematics
(:func:`iterate_each`, cheaper for a few targets). Both stop a seed on convergence, after
``max_iters`` or when it stalls, and keep joints at a limit out of the step when the error
pulls them outwards.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from lowlevel.kinematics import jacobian_soa
from lowlevel.transform import so3_log

if TYPE_CHECKING:
    from lowlevel.ik import IKParams
    from lowlevel.robot import Robot

__all__ = ["PinocchioTCP", "iterate", "iterate_each"]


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


def iterate(
    robot: Robot,
    Q: np.ndarray,
    R_t: np.ndarray,
    p_t: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    params: IKParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


class PinocchioTCP:
    """The TCP pose and its geometric Jacobian at one configuration, from pinocchio (C++)."""

    def __init__(self, robot: Robot) -> None:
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


def _iterate_one(kin: PinocchioTCP, robot: Robot, q, R_t, p_t, lo, hi, params: IKParams):
    """:func:`iterate` for one seed ``q`` ``(n_arm,)`` and one target; returns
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


def iterate_each(
    kin: PinocchioTCP,
    robot: Robot,
    Q: np.ndarray,
    R_t: np.ndarray,
    p_t: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    params: IKParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`iterate` one seed at a time with :func:`_iterate_one` (for a few seeds)."""
    out_q = np.empty_like(Q)
    out_pe = np.empty(len(Q))
    out_re = np.empty(len(Q))
    for i in range(len(Q)):
        out_q[i], out_pe[i], out_re[i] = _iterate_one(
            kin, robot, Q[i], R_t[i], p_t[i], lo, hi, params
        )
    return out_q, out_pe, out_re
