"""Forward kinematics of a robot's joint tree: the one implementation behind IK, collision
checking and pictures.

:class:`TreeKinematics` is built once from a pinocchio model (revolute and prismatic joints
only) and evaluates joint frames for batches of configurations in two layouts:

* :meth:`TreeKinematics.forward_soa`, batch axis last, numpy: every joint frame is
  re-expressed so that the joint moves about (or along) its local ``z`` axis, which turns each
  joint into two cheap column mixes; a fixed number of array operations per joint whatever the
  batch size. IK's Levenberg-Marquardt loop works in this layout.
* :meth:`TreeKinematics.frames`, batch axis first: pinocchio's own joint frames (``oMi``) in
  the world, ``(n, s, 3, 4)``. Batches of at most :data:`SMALL_BATCH_MAX` configurations are
  evaluated by pinocchio's C++ ``forwardKinematics``, one call per configuration (cheaper than
  numpy's fixed cost per joint and per array operation); larger batches by
  :meth:`forward_soa`, converted. The two agree to rounding (about ``1e-15``).

:meth:`TreeKinematics.place` turns joint frames into the poses (and points) of rigid
attachments, collision geometries, the TCP, a held body, with one matrix product for all.

Frames slots (:meth:`TreeKinematics.slot`): slot 0 is the model's root (the robot base),
slot ``1 + k`` the ``k``-th evaluated joint; for the whole tree the slot of a joint is its
pinocchio joint index.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["SMALL_BATCH_MAX", "TreeKinematics", "frame_id", "jacobian_soa", "se3_to_matrix"]

_EYE4 = np.eye(4)
_EYE4.setflags(write=False)

#: Largest batch whose joint frames :meth:`TreeKinematics.frames` takes from pinocchio's C++
#: forward kinematics, one call per configuration; larger batches use the numpy evaluation.
#: Measured (process time) on the Panda (9 joints) and the UR5 (6 joints): pinocchio costs
#: 6 to 8 us per configuration (mostly reading its joint placements), numpy 60 to 90 us for
#: any batch up to a few hundred configurations; they break even at 10 to 12 configurations.
SMALL_BATCH_MAX = 10


def _z_aligning_rotation(axis: np.ndarray) -> np.ndarray:
    """A rotation ``A`` with ``A @ e_z = axis`` (unit); the identity when axis is +z."""
    a = axis / np.linalg.norm(axis)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ a)
    if c > 1.0 - 1e-12:
        return np.eye(3)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(z, a)
    s = np.linalg.norm(v)
    k = v / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


def se3_to_matrix(M: pin.SE3) -> np.ndarray:
    """``(4, 4)`` float copy of a pinocchio ``SE3``."""
    return np.array(M.homogeneous, dtype=np.float64)


@dataclass(frozen=True)
class _Joint:
    index: int  # pinocchio joint index
    parent: int  # position of the parent in TreeKinematics.joints, -1 for the root
    R_parent: np.ndarray  # (3, 3) rotation of the z-aligned joint frame in the parent's
    t_parent: np.ndarray  # (3,)
    revolute: bool


class TreeKinematics:
    """Batched forward kinematics of a pinocchio model's joint tree (1-dof joints only).

    Joint frames are evaluated in numpy in a z-aligned form: ``F_j = oMi_j @ A_j`` with
    ``A_j e_z = axis_j``; ``frame_offset(j, M)`` gives the constant transform turning ``F_j``
    back into a pose ``oMi_j @ M``. :meth:`frames` returns pinocchio's ``oMi`` themselves.

    The instance keeps one pinocchio ``Data`` as scratch space for :meth:`frames`: it is not
    meant to be shared between threads.

    Args:
        model: a pinocchio Model.
        joint_ids: the pinocchio joint indices to evaluate, parents before children (default:
            every joint; the root-to-TCP chain for IK).
    """

    def __init__(self, model: pin.Model, joint_ids: Sequence[int] | None = None) -> None:
        # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
        import pinocchio as pin

        if joint_ids is None:
            joint_ids = range(1, model.njoints)
        self.model = model
        self.joint_ids = tuple(int(j) for j in joint_ids)
        pos = {j: k for k, j in enumerate(self.joint_ids)}
        self._align: dict[int, np.ndarray] = {0: np.eye(3)}
        joints: list[_Joint] = []
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        for j in self.joint_ids:
            jm = model.joints[j]
            if jm.nq != 1 or jm.nv != 1:
                raise InputError(
                    f"joint {model.names[j]!r} ({jm.shortname()}) is not a 1-dof joint; "
                    "only revolute and prismatic joints are supported"
                )
            S = np.array(data.joints[j].S, dtype=np.float64).reshape(6)
            revolute = bool(np.linalg.norm(S[3:]) > 0.5)
            axis = S[3:] if revolute else S[:3]
            A = _z_aligning_rotation(axis)
            self._align[j] = A
            parent = int(model.parents[j])
            if parent != 0 and parent not in pos:
                raise InputError(f"joint {model.names[j]!r}: its parent joint is not evaluated")
            M = se3_to_matrix(model.jointPlacements[j])
            A_p = self._align[parent]
            joints.append(
                _Joint(
                    index=j,
                    parent=pos.get(parent, -1),
                    R_parent=A_p.T @ M[:3, :3] @ A,
                    t_parent=A_p.T @ M[:3, 3],
                    revolute=revolute,
                )
            )
        self.joints = tuple(joints)
        self._pos = pos
        #: ``(k,)`` int: the configuration index (``idx_q``) of every evaluated joint.
        self.idx_q = np.array([model.joints[j].idx_q for j in self.joint_ids], dtype=np.int64)
        # numpy frames -> pinocchio frames: R_oMi = R_F @ A^T, joints whose A is not identity
        A = np.array([self._align[j] for j in self.joint_ids]).reshape(-1, 3, 3)
        self._turned = np.flatnonzero(np.any(np.abs(A - np.eye(3)) > 0.0, axis=(1, 2)))
        self._A_T = np.ascontiguousarray(A[self._turned].transpose(0, 2, 1))
        # the pinocchio path: its scratch data, placements and function (looked up once)
        self._pin_data = model.createData()
        self._pin_oMi = self._pin_data.oMi
        self._pin_fk = pin.forwardKinematics

    # --- layout -----------------------------------------------------------------------------
    @property
    def n_slots(self) -> int:
        """Number of frame slots of :meth:`frames`: the root plus every evaluated joint."""
        return 1 + len(self.joint_ids)

    def position(self, joint_id: int) -> int:
        """Position of pinocchio joint ``joint_id`` in the evaluated joint list (-1: universe)."""
        return -1 if joint_id == 0 else self._pos[joint_id]

    def slot(self, joint_id: int) -> int:
        """Slot of pinocchio joint ``joint_id`` in :meth:`frames` (0: the root)."""
        return 0 if joint_id == 0 else 1 + self._pos[joint_id]

    def frame_offset(self, joint_id: int, M_joint_x: np.ndarray) -> np.ndarray:
        """``(4, 4)``: the transform from frame ``F_joint`` to ``oMi_joint @ M_joint_x``."""
        A = self._align[int(joint_id)]
        out = np.eye(4)
        out[:3, :3] = A.T @ M_joint_x[:3, :3]
        out[:3, 3] = A.T @ M_joint_x[:3, 3]
        return out

    # --- numpy, batch axis last -------------------------------------------------------------
    def forward_soa(
        self, V: np.ndarray, R_base: np.ndarray, t_base: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Z-aligned joint frames ``F_j`` for a batch, batch axis last.

        Args:
            V: ``(k, n)`` float, one row per evaluated joint (``joint_ids`` order), rad or m.
            R_base, t_base: ``(3, 3)`` and ``(3,)``, the world pose of the model's root.

        Returns:
            ``(C, t)``: ``C`` is ``(k, 3, 3, n)`` with ``C[m, i, :, b]`` the world direction of
            axis ``i`` of frame ``m`` (the rotation's column ``i``) for batch item ``b``;
            ``t`` is ``(k, 3, n)``, the frame origins (m).
        """
        k, n = V.shape
        c = np.cos(V)
        s = np.sin(V)
        C = np.empty((k, 3, 3, n))
        t = np.empty((k, 3, n))
        tmp = np.empty((2, 3, n))
        for m, jt in enumerate(self.joints):
            Cm = C[m]
            if jt.parent < 0:
                Rp = R_base @ jt.R_parent
                Cm[:] = Rp.T[:, :, None]
                t[m] = (R_base @ jt.t_parent + t_base)[:, None]
            else:
                Cp = C[jt.parent].reshape(3, -1)
                np.matmul(jt.R_parent.T, Cp, out=Cm.reshape(3, -1))
                np.add(jt.t_parent @ Cp, t[jt.parent].reshape(-1), out=t[m].reshape(-1))
            if jt.revolute:
                cm = c[m]
                sm = s[m]
                x, y = tmp[0], tmp[1]
                np.multiply(Cm[0], cm, out=x)
                np.multiply(Cm[1], sm, out=y)
                x += y  # new x axis: c x + s y
                np.multiply(Cm[0], sm, out=y)
                Cm[1] *= cm
                Cm[1] -= y  # new y axis: c y - s x
                Cm[0] = x
            else:
                t[m] += Cm[2] * V[m]
        return C, t

    # --- joint frames, batch axis first -----------------------------------------------------
    def frames(self, Q_model: np.ndarray, T_world_root: np.ndarray | None = None) -> np.ndarray:
        """World joint frames (pinocchio's ``oMi``) of a batch of model configurations.

        Args:
            Q_model: ``(n, model.nq)`` float, pinocchio configurations (rad or m).
            T_world_root: ``(4, 4)`` float, the world pose of the model's root; ``None`` for
                the identity.

        Returns:
            ``(n, n_slots, 3, 4)`` float: ``[R | t]`` of every frame slot (:meth:`slot`; slot 0
            is ``T_world_root``), in the world. Batches of at most :data:`SMALL_BATCH_MAX`
            come from pinocchio, larger ones from :meth:`forward_soa`.
        """
        if len(Q_model) <= SMALL_BATCH_MAX:
            return self._frames_pinocchio(Q_model, T_world_root)
        return self._frames_numpy(Q_model, T_world_root)

    def _frames_pinocchio(self, Q_model: np.ndarray, T: np.ndarray | None) -> np.ndarray:
        fk, model, data, oMi = self._pin_fk, self.model, self._pin_data, self._pin_oMi
        ids = self.joint_ids
        n = len(Q_model)
        # indexing pinocchio's placement vector is faster than iterating over it
        if n == 1:
            fk(model, data, Q_model[0])
            M = np.array([_EYE4, *[oMi[j].homogeneous for j in ids]])[None]
        else:
            M = np.empty((n, self.n_slots, 4, 4))
            for i in range(n):
                fk(model, data, Q_model[i])
                M[i] = [_EYE4, *[oMi[j].homogeneous for j in ids]]
        if T is not None:
            M = np.matmul(T, M)
        return M[..., :3, :]

    def _frames_numpy(self, Q_model: np.ndarray, T: np.ndarray | None) -> np.ndarray:
        T = _EYE4 if T is None else T
        V = np.ascontiguousarray(Q_model[:, self.idx_q].T)
        C, t = self.forward_soa(V, T[:3, :3], T[:3, 3])
        n = V.shape[1]
        F = np.empty((n, self.n_slots, 3, 4))
        F[:, 0] = T[:3]
        F[:, 1:, :, :3] = C.transpose(3, 0, 2, 1)  # rows of R_F
        F[:, 1:, :, 3] = t.transpose(2, 0, 1)
        if len(self._turned):
            sl = 1 + self._turned
            F[:, sl, :, :3] = np.matmul(F[:, sl, :, :3], self._A_T)
        return F

    @staticmethod
    def place(F: np.ndarray, slots: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """World columns of rigid attachments of the joint frames.

        Args:
            F: ``(n, s, 3, 4)`` joint frames from :meth:`frames`.
            slots: ``(g,)`` int, the frame slot each attachment is rigid with.
            offsets: ``(g, 4, c)`` or ``(n, g, 4, c)`` float, homogeneous columns in the joint
                frame: a pose ``M_joint_x`` is 4 columns (3 axes, then the origin); a point
                ``(x, y, z, 1)``; a direction ``(x, y, z, 0)``.

        Returns:
            ``(n, g, 3, c)``: the columns in the world (for a pose: ``[R | t]``).
        """
        return np.matmul(F.take(slots, axis=1), offsets)


def jacobian_soa(
    revolute: np.ndarray, p_tcp: np.ndarray, axes: np.ndarray, origins: np.ndarray
) -> np.ndarray:
    """``(6, d, n)`` world-aligned geometric Jacobian at the TCP, batch axis last.

    Args:
        revolute: ``(d,)`` bool, revolute (else prismatic) joints.
        p_tcp: ``(3, n)`` TCP positions; axes, origins: ``(d, 3, n)`` joint axes and origins.
    """
    d, _, n = axes.shape
    J = np.empty((6, d, n))
    r = p_tcp[None] - origins
    ax, ay, az = axes[:, 0], axes[:, 1], axes[:, 2]
    rx, ry, rz = r[:, 0], r[:, 1], r[:, 2]
    np.subtract(ay * rz, az * ry, out=J[0])
    np.subtract(az * rx, ax * rz, out=J[1])
    np.subtract(ax * ry, ay * rx, out=J[2])
    J[3:] = axes.transpose(1, 0, 2)
    if not np.all(revolute):
        pr = ~np.asarray(revolute)
        J[:3, pr] = axes[pr].transpose(1, 0, 2)
        J[3:, pr] = 0.0
    return J


def frame_id(model: pin.Model, name: str) -> int:
    """The id of frame ``name``; when a link and a joint share the name (the z1's
    ``gripperStator``), the operational frame, else the link's."""
    ids = [k for k, f in enumerate(model.frames) if f.name == name]
    if len(ids) <= 1:
        return int(model.getFrameId(name))
    # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
    import pinocchio as pin

    rank = {pin.FrameType.OP_FRAME: 0, pin.FrameType.BODY: 1}
    return min(ids, key=lambda k: (rank.get(model.frames[k].type, 2), k))
