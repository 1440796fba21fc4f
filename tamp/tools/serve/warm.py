"""What a worker process keeps between requests: parsed problems, built worlds and
validation reports (a :class:`tamp.core.solve.TaskMemory`), in a
:class:`midlevel.cache.MemoryStore` (kinds ``"problem"``, ``"world"`` and ``"validation"``).

A worker runs one request at a time, so :class:`WarmState` (one per worker process, created
by :class:`tamp.tools.serve.jobs.JobRunner` and passed down, never global) needs no locks.

* Parsed problems (unified-planning ``Problem``), keyed by the domain and problem texts; the
  attachment loop adds learned facts to copies, never to the parsed problem.
* Worlds (:class:`~tamp.core.world.World`: the robot, gripper, collision scene, object models and
  the regrasp solvers with the nodes they have evaluated) are kept per scene, keyed by the
  scene file's bytes, the size and modification time of every file it references, and the
  cache settings; one is kept once :func:`tamp.core.task_checks.build_checked_world` built it (its
  checks of the scene passed). The solvers give the same results with or without their
  memory (it holds what the persistent result cache holds), so plans are the same as from a
  fresh world.
* Validation reports are kept per plan, keyed by the plan's content without its
  ``timings`` (which the validator does not read), the folder references resolve against and
  the resolution: the validator is deterministic, so the same plan gets the same report.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from midlevel.cache import MemoryStore
from tamp.checks.validate.report import ValidationReport
from tamp.core.pddl import load_problem
from tamp.core.scene import Scene
from tamp.core.task_checks import build_checked_world
from tamp.core.verdicts import file_stamp, validate_cached, validation_key
from tamp.core.world import World

__all__ = ["WarmState"]


class WarmState:
    """The :class:`tamp.core.solve.TaskMemory` of one worker process: least-recently-used parsed
    problems and worlds (at most ``max_worlds`` each) and validation reports (at most
    ``max_reports``)."""

    def __init__(self, max_worlds: int = 8, max_reports: int = 64) -> None:
        self.max_worlds = max_worlds
        self.max_reports = max_reports
        limits = {"problem": max_worlds, "world": max_worlds, "validation": max_reports}
        self._memory = MemoryStore(limits)

    # --- problems ----------------------------------------------------------------------------
    def load_problem(self, domain: Path, problem: Path) -> object:
        """:func:`tamp.core.pddl.load_problem`, remembered per domain and problem text."""
        try:
            texts = [Path(domain).read_bytes(), Path(problem).read_bytes()]
            key = hashlib.sha256(b"\0domain\0".join(texts)).hexdigest()
        except OSError:
            key = None  # load_problem names the file
        found = self._memory.get(key, "problem")
        if found is None:
            found = load_problem(domain, problem)
            self._memory.put(key, found, "problem")
        return found

    # --- worlds ------------------------------------------------------------------------------
    @staticmethod
    def world_key(scene: Scene, cache_dir: str | os.PathLike | None, use_cache: bool) -> str | None:
        """The key of the world of a :class:`~tamp.core.scene.Scene` read from a file (None for a
        scene without a file)."""
        if scene.path is None:
            return None
        try:
            data = Path(scene.path).read_bytes()
        except OSError:
            return None
        refs = [o.mesh for o in scene.obstacles] + [o.mesh for o in scene.objects.values()]
        refs = [r for r in refs if Path(r).is_absolute()]
        for robot in scene.robots:
            refs += [r for r in (robot.urdf, robot.srdf) if r is not None]
            if not isinstance(robot.gripper, str):
                refs.append(robot.gripper.urdf)
        parts = [hashlib.sha256(data).hexdigest(), *sorted(file_stamp(r) for r in refs)]
        parts += [str(cache_dir), str(bool(use_cache)), os.environ.get("REORIENT_CACHE_DIR", "")]
        return hashlib.sha256("\n".join(parts).encode("utf-8")).hexdigest()

    def build_world(
        self, scene: object, cache_dir: str | os.PathLike | None, use_cache: bool
    ) -> World:
        """:func:`tamp.core.task_checks.build_checked_world` of the
        :class:`~tamp.core.scene.Scene` ``scene``, remembered per scene (see the module
        docstring)."""
        assert isinstance(scene, Scene), "the pipeline passes the scene it loaded"
        key = self.world_key(scene, cache_dir, use_cache)
        found = self._memory.get(key, "world")
        if found is None:
            found = build_checked_world(scene, cache_dir=cache_dir, use_cache=use_cache)
            self._memory.put(key, found, "world")
        assert isinstance(found, World), "the memory keeps worlds under the kind 'world'"
        return found

    # --- validation --------------------------------------------------------------------------
    def validate(
        self,
        plan: dict,
        base_dir: str | os.PathLike | None = None,
        cache: object = None,
        **options: Any,
    ) -> ValidationReport:
        """:func:`tamp.core.verdicts.validate_cached` of ``plan`` with the result cache ``cache``
        (a :class:`~midlevel.cache.ResultCache`; None: :func:`tamp.checks.validate.validate_plan`),
        remembered per plan content (:func:`tamp.core.verdicts.validation_key`)."""
        key = validation_key(plan, base_dir, **options)
        found = self._memory.get(key, "validation")
        if found is None:
            found = validate_cached(plan, base_dir, cache, **options)
            self._memory.put(key, found, "validation")
        assert isinstance(found, ValidationReport), "the memory keeps reports as 'validation'"
        return found
