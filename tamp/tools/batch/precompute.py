"""Filling the persistent result cache ahead of the solves (``tamp precompute``).

For one object mesh, one gripper and one robot in the static world of a scene (its table,
obstacles, regrasp spots and planner settings) :func:`precompute_one` builds what every later
solve in that world reads from the cache (:mod:`midlevel.cache`): the grasps, the stable
placements and the regrasp nodes at the scene's spots (IK, approach and retreat motions,
collision checks). It calls the same functions as a solve
(:meth:`tamp.core.world.World.solver`, :meth:`midlevel.regrasp.RegraspSolver.regrasp_nodes`), so
the cache keys are those a solve looks up. What depends on a task's start and goal poses (the
start and goal nodes, trajectories) is not precomputed.

One :class:`PrecomputeJob` per (object, gripper, robot) runs as one executor task.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lowlevel.errors import ReorientError
from tamp.core.scene import load_scene
from tamp.core.world import build_world
from tamp.tools.taskgen import edit_scene, object_entry

__all__ = ["PrecomputeJob", "PrecomputeOutcome", "precompute_jobs", "precompute_one"]


@dataclass(frozen=True)
class PrecomputeJob:
    """One (object, gripper, robot) in the static world of a scene.

    Attributes:
        mesh: catalogue name or mesh file (absolute path); scale: its uniform scale.
        robot, gripper: names.
        scene_toml: the scene's text with this robot and gripper and the one object.
        cache_dir: the cache folder (None: the default cache).
    """

    mesh: str
    scale: float
    robot: str
    gripper: str
    scene_toml: str
    cache_dir: str | None = None


@dataclass(frozen=True)
class PrecomputeOutcome:
    """What :func:`precompute_one` did.

    Attributes:
        mesh, robot, gripper: the job.
        grasps, placements, regrasp_nodes: counts (0 after an error).
        warm: the grasps and placements were in the cache already.
        seconds: wall-clock seconds.
        error: ``"<tier>: <message>"`` when it failed, else None.
    """

    mesh: str
    robot: str
    gripper: str
    grasps: int = 0
    placements: int = 0
    regrasp_nodes: int = 0
    warm: bool = False
    seconds: float = 0.0
    error: str | None = None


_NAME = "precomputed"


def precompute_jobs(
    scene_path: str | os.PathLike,
    meshes: Sequence[tuple[str, float]],
    robots: Sequence[str] | None = None,
    grippers: Sequence[str] | None = None,
    cache_dir: str | os.PathLike | None = None,
) -> list[PrecomputeJob]:
    """The jobs of every mesh ``(mesh, scale)`` x gripper x robot in the static world of the
    scene file ``scene_path`` (robots and grippers default to the scene's)."""
    path = Path(scene_path)
    scene = load_scene(path)
    text = path.read_text()
    # (label, the value written into the scene: None keeps the scene's own robot section)
    robot_choices = [(scene.robot.name, None)] if not robots else [(r, r) for r in robots]
    gripper_choices = (
        [(scene.robot.gripper_name, None)] if not grippers else [(g, g) for g in grippers]
    )
    T = np.eye(4)  # the object's poses are never used: only the static world is
    jobs = []
    for mesh, scale in meshes:
        entry = object_entry(_NAME, mesh, T, T, scale=scale)
        for robot, robot_edit in robot_choices:
            for gripper, gripper_edit in gripper_choices:
                scene_toml = edit_scene(
                    text, keep=[], robot=robot_edit, gripper=gripper_edit, extra=[entry]
                )
                jobs.append(
                    PrecomputeJob(
                        mesh,
                        float(scale),
                        robot,
                        gripper,
                        scene_toml,
                        None if cache_dir is None else str(cache_dir),
                    )
                )
    return jobs


def precompute_one(job: PrecomputeJob) -> PrecomputeOutcome:
    """Plan (or find in the cache) the grasps, placements and regrasp nodes of ``job``; never
    raises for a failure of the planners (the outcome carries it)."""
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory(prefix="tamp-precompute-") as tmp:
            path = Path(tmp) / "scene.toml"
            path.write_text(job.scene_toml)
            scene = load_scene(path)
        world = build_world(scene, cache_dir=job.cache_dir, use_cache=True)
        solver = world.solver(_NAME)
        nodes = solver.regrasp_nodes()
    except ReorientError as exc:
        error = f"{exc.tier}: {' '.join(str(exc).split())}"
        return PrecomputeOutcome(
            job.mesh, job.robot, job.gripper, seconds=time.perf_counter() - t0, error=error
        )
    return PrecomputeOutcome(
        job.mesh,
        job.robot,
        job.gripper,
        grasps=len(solver.grasps),
        placements=len(solver.placements),
        regrasp_nodes=len(nodes),
        warm=bool(world.cache_hits.get(_NAME, False)),
        seconds=time.perf_counter() - t0,
    )
