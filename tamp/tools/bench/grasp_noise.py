"""Grasps on noisy copies of meshes, the shape of a scan (issue 21), for ``tamp bench generality``.

A *noisy copy* of a mesh is the mesh subdivided to edges of at most 4 mm (6,144 faces for the
50 x 30 x 70 mm box) with every vertex moved by seeded Gaussian noise of ``sigma`` per
coordinate. The rows (:data:`NOISE_KEYS`):

* ``box_50x30x70`` with the Robotiq 2F-85 at every ``sigma``: the clean box's grasps (the
  12-face box), the noisy copy's, the fraction kept;
* every catalogue object with both grippers at the first ``sigma``: the same, and the CPU
  seconds of grasp planning on the clean object (the best of ``repeats`` runs; CPU time, so
  that other work on the machine counts less).

Each row also carries the figures of the planner before pads seated (main at d6ea57b, the
same meshes and seeds, measured on the same machine): ``before_clean``, ``before_noisy``,
``before_kept`` and ``before_s`` (:data:`BEFORE`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import trimesh

from midlevel.catalogue import CATALOGUE
from midlevel.grasps import plan_grasps
from midlevel.gripper import get_gripper
from midlevel.objects import ObjectModel, load_object

__all__ = ["NOISE_KEYS", "BEFORE", "noisy_copy", "grasp_noise_rows", "print_rows"]

#: Keys of every row, in print order.
NOISE_KEYS = (
    "object", "gripper", "sigma_mm", "clean", "noisy", "kept", "clean_s",
    "before_clean", "before_noisy", "before_kept", "before_s",
)  # fmt: skip
#: (object, gripper, sigma in mm) -> (clean grasps, noisy grasps, clean CPU seconds) of main at
#: d6ea57b (seed 0; seconds: the best of 12 runs, 3 in each of 4 rounds alternating with this
#: planner on the same machine).
BEFORE: dict[tuple[str, str, float], tuple[int, int, float | None]] = {
    ("box_50x30x70", "robotiq85", 0.5): (2280, 65, None),
    ("box_50x30x70", "robotiq85", 1.0): (2280, 0, None),
    ("puzzle_l", "panda", 0.5): (1411, 104, 0.048),
    ("puzzle_l", "robotiq85", 0.5): (1249, 81, 0.037),
    ("puzzle_t", "panda", 0.5): (1296, 91, 0.049),
    ("puzzle_t", "robotiq85", 0.5): (1135, 62, 0.035),
    ("puzzle_z", "panda", 0.5): (1228, 48, 0.049),
    ("puzzle_z", "robotiq85", 0.5): (1079, 26, 0.037),
    ("interlock_base", "panda", 0.5): (1106, 47, 0.056),
    ("interlock_base", "robotiq85", 0.5): (976, 45, 0.049),
    ("interlock_middle", "panda", 0.5): (1078, 46, 0.113),
    ("interlock_middle", "robotiq85", 0.5): (971, 39, 0.127),
    ("interlock_top", "panda", 0.5): (1476, 45, 0.055),
    ("interlock_top", "robotiq85", 0.5): (1275, 22, 0.042),
    ("capacitor", "panda", 0.5): (405, 0, 0.023),
    ("capacitor", "robotiq85", 0.5): (400, 0, 0.031),
    ("wrench", "panda", 0.5): (1332, 3, 0.161),
    ("wrench", "robotiq85", 0.5): (1044, 7, 0.096),
    ("drill", "panda", 0.5): (1637, 21, 0.478),
    ("drill", "robotiq85", 0.5): (1295, 14, 0.358),
}
_BOX = (0.05, 0.03, 0.07)
_EDGE = 0.004


def noisy_copy(
    mesh: trimesh.Trimesh, sigma: float, seed: int = 0, edge: float = _EDGE
) -> trimesh.Trimesh:
    """``mesh`` (``trimesh.Trimesh``) subdivided to edges of at most ``edge`` m, every vertex
    moved by Gaussian noise of ``sigma`` m per coordinate drawn with ``seed``."""
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, edge)
    rng = np.random.default_rng(seed)
    return trimesh.Trimesh(v + rng.normal(0.0, sigma, v.shape), f)


def _row(name: str, gripper: str, sigma: float, clean: int, noisy: int, seconds) -> dict:
    before = BEFORE.get((name, gripper, round(sigma * 1000, 3)))
    row = dict.fromkeys(NOISE_KEYS)
    row.update(
        object=name, gripper=gripper, sigma_mm=round(sigma * 1000, 3), clean=clean, noisy=noisy,
        kept=round(noisy / clean, 3) if clean else None, clean_s=seconds,
    )  # fmt: skip
    if before is not None:
        row.update(
            before_clean=before[0], before_noisy=before[1],
            before_kept=round(before[1] / before[0], 3), before_s=before[2],
        )  # fmt: skip
    return row


def grasp_noise_rows(
    sigmas: Sequence[float] = (0.0005, 0.001),
    seed: int = 0,
    objects: Iterable[str] | None = None,
    repeats: int = 3,
    progress: Callable[[str], None] | None = None,
) -> list[dict]:
    """The rows of the module docstring (``objects``: catalogue names, default all)."""
    rows = []
    robotiq = get_gripper("robotiq85")
    box = trimesh.creation.box(_BOX)
    clean = len(plan_grasps(ObjectModel("box", box, "bench:box"), robotiq))
    for sigma in sigmas:
        noisy = ObjectModel("noisy_box", noisy_copy(box, sigma, seed), "bench:noisy_box")
        rows.append(
            _row("box_50x30x70", "robotiq85", sigma, clean, len(plan_grasps(noisy, robotiq)), None)
        )
    for name in CATALOGUE if objects is None else objects:
        if progress is not None:
            progress(f"[generality] noisy {name} ...")
        obj = load_object(name)
        copy = ObjectModel(f"{name}_noisy", noisy_copy(obj.mesh, sigmas[0], seed), "bench:noisy")
        for g in ("panda", "robotiq85"):
            gripper = get_gripper(g)
            best = float("inf")
            for _ in range(max(1, repeats)):
                t0 = time.process_time()
                grasps = plan_grasps(obj, gripper)
                best = min(best, time.process_time() - t0)
            n_noisy = len(plan_grasps(copy, gripper))
            rows.append(_row(name, g, sigmas[0], len(grasps), n_noisy, round(best, 3)))
    return rows


def _cell(value, width: int, fmt: str = "") -> str:
    return f"{'-' if value is None else format(value, fmt):>{width}}"


def print_rows(rows: list[dict]) -> None:
    """The rows as a table (``before``: main at d6ea57b)."""
    head = (
        f"{'object':<17} {'gripper':<9} {'mm':>4} {'clean':>6} {'noisy':>6} {'kept':>6} "
        f"{'grasp_s':>7} | {'before: clean':>13} {'noisy':>6} {'kept':>6} {'grasp_s':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['object']:<17} {r['gripper']:<9} {r['sigma_mm']:>4g} {_cell(r['clean'], 6)} "
            f"{_cell(r['noisy'], 6)} {_cell(r['kept'], 6, '.0%')} {_cell(r['clean_s'], 7, '.3f')}"
            f" | {_cell(r['before_clean'], 13)} {_cell(r['before_noisy'], 6)} "
            f"{_cell(r['before_kept'], 6, '.0%')} {_cell(r['before_s'], 7, '.3f')}"
        )
    timed = [r for r in rows if r["clean_s"] is not None and r["before_s"] is not None]
    if timed:
        now = sum(r["clean_s"] for r in timed)
        before = sum(r["before_s"] for r in timed)
        print(f"clean catalogue grasp planning: {now:.2f} s CPU (before: {before:.2f} s)")
