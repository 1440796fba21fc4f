"""Executing a plan in a physics engine (MuJoCo), with geometry rebuilt from the plan file.

The simulator is independent of the planners: it reads the plan through :mod:`tamp.formats`
only and builds robot, gripper, objects and obstacles with code of its own
(:mod:`tamp.checks.simulate.model`, :mod:`tamp.checks.simulate.geometry`), follows the trajectories with
position-controlled joints and force-limited fingers (:mod:`tamp.checks.simulate.control`) and
reports per action whether the grasp held, how far the object slipped in the hand, where it
was released and where it came to rest, and how far every other object drifted
(:mod:`tamp.checks.simulate.report`, whose constants are the thresholds).

A plan of several arms (``arms``) runs in one model holding every arm, each with its servos
and its gripper, each following its own trajectory of ``arm_trajectories`` on the shared
clock; the arms collide with each other. Its report judges every transfer with the arm that
holds the object in it, tells handovers from table regrasps, and fails a drop: a waypoint
where none of the hands that plan to hold the object holds it.

Example::

    from tamp.checks.simulate import load_plan_file, simulate_plan

    plan, folder = load_plan_file("out/packing/plan.json")
    report = simulate_plan(plan, base_dir=folder)
    print(report.summary())

The same run gives the same report: MuJoCo is deterministic and so is the decomposition.
``mujoco`` (and ``coacd``, only for meshes that are neither convex nor unions of boxes) are
imported when a plan is simulated, not when this package is imported.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path

from lowlevel.errors import InputError
from tamp.checks.simulate.control import PREROLL_S, SETTLE_S, run_plan
from tamp.checks.simulate.model import DENSITY, FINGER_FORCE_N, TIMESTEP, build_model
from tamp.checks.simulate.report import (
    DRIFT_MAX_DEG,
    DRIFT_MAX_MM,
    FINAL_MAX_DEG,
    FINAL_MAX_MM,
    HELD_MAX_DEG,
    HELD_MAX_MM,
    RELEASE_MAX_DEG,
    RELEASE_MAX_MM,
    SLIP_MAX_DEG,
    SLIP_MAX_MM,
    ActionResult,
    PoseError,
    SimulationReport,
    TransferResult,
    evaluate,
)
from tamp.formats import PlanFile, parse_plan

__all__ = [
    "simulate_plan",
    "load_plan_file",
    "SimulationReport",
    "ActionResult",
    "TransferResult",
    "PoseError",
    "DENSITY",
    "TIMESTEP",
    "FINGER_FORCE_N",
    "PREROLL_S",
    "SETTLE_S",
    "HELD_MAX_MM",
    "HELD_MAX_DEG",
    "SLIP_MAX_MM",
    "SLIP_MAX_DEG",
    "RELEASE_MAX_MM",
    "RELEASE_MAX_DEG",
    "FINAL_MAX_MM",
    "FINAL_MAX_DEG",
    "DRIFT_MAX_MM",
    "DRIFT_MAX_DEG",
]


def load_plan_file(path: str | os.PathLike) -> tuple[PlanFile, Path]:
    """Read and parse the plan file ``path``; returns the plan and its folder (for relative
    references).

    Raises:
        InputError: a missing file, invalid JSON, or not a plan of the current format.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise InputError(f"{p}: cannot read the plan: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: not JSON: {exc.msg} at line {exc.lineno}") from None
    return parse_plan(data, label=str(p)), p.resolve().parent


def simulate_plan(
    plan: PlanFile,
    base_dir: str | os.PathLike | None = None,
    friction: float | None = None,
    density: float = DENSITY,
    recorder: Callable[[object, object, int, float], None] | None = None,
    on_event: Callable[[str], None] | None = None,
    release_tilt: float = 0.0,
) -> SimulationReport:
    """Execute ``plan`` in MuJoCo and report on every action.

    Args:
        plan: a parsed plan (:func:`load_plan_file`, or :func:`tamp.formats.parse_plan`).
        base_dir: the plan's folder, for references relative to it.
        friction: μ of every contact (default: the plan's ``world.friction``).
        density: object density, kg/m³ (default :data:`DENSITY`).
        recorder: called after every step with ``(sim model, data, action index, action time
            s)``, e.g. :class:`tamp.checks.simulate.render.Recorder`.
        on_event: progress lines.
        release_tilt: rad/s; at every release key pose the released object is set turning
            at this rate towards the nearest edge of its support (a knife-edge test, see
            :func:`tamp.checks.simulate.control.run_plan`); 0: none.

    Raises:
        InputError: the plan cannot be simulated (no timed trajectory, missing URDF, ...).
    """
    if friction is not None and not (friction > 0 and friction < float("inf")):
        raise InputError(f"friction must be a positive finite number, got {friction}")
    t0 = time.perf_counter()
    sim = build_model(plan, base_dir=base_dir, friction=friction, density=density)
    if on_event:
        on_event(
            f"model: {sim.model.nbody} bodies, {sim.model.ngeom} geoms "
            f"({', '.join(f'{k}: {v}' for k, v in sim.decomposition.items())})"
        )
    on_step = None
    if recorder is not None:

        def on_step(data, index, t):
            recorder(sim, data, index, t)

    if not (release_tilt >= 0 and release_tilt < float("inf")):
        raise InputError(f"release tilt must be a finite rate >= 0 rad/s, got {release_tilt}")
    runs = run_plan(sim, plan, on_step=on_step, release_tilt=release_tilt)
    results = evaluate(plan, runs)
    return SimulationReport(
        actions=tuple(results),
        plan_duration_s=float(sum(r.duration for r in runs)),
        wall_s=time.perf_counter() - t0,
        decomposition=dict(sim.decomposition),
    )
