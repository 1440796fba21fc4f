"""The worker processes of the planning service: warm once, then run one request at a time.

A worker is started (by :class:`tamp.serve.pool.WorkerPool`, spawn context) with one end of a
pipe. It imports the three tiers and unified-planning and loads the default robot and gripper
(:func:`warm_up`), sends :class:`Ready`, then for every :class:`Job` it receives sends back one
:class:`JobOutcome`: the answer as JSON bytes, or the tier and one-line message of the
:class:`~lowlevel.errors.ReorientError` that stopped it (exceptions are not pickled: their
constructors may not allow it), or the type and message of an unexpected exception (a bug,
whose traceback goes to the service's stderr). The worker is not told of time limits: the pool
kills it when one is exceeded, or when the request is cancelled, and starts another.

Between requests a worker keeps parsed problems, built worlds and validation reports
(:class:`tamp.serve.warm.WarmState`, handed to :func:`tamp.solve.solve_task` as its
``memory``) unless :attr:`WorkerSettings.memory` is off; the plans are the same either way.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
import tomllib
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from lowlevel.errors import InputError, ReorientError
from tamp.serve.models import (
    CrashRequest,
    ReorientRequest,
    ServiceRequest,
    SleepRequest,
    SolveRequest,
    ValidateRequest,
)
from tamp.serve.warm import WarmState

__all__ = ["WorkerSettings", "Job", "JobOutcome", "Ready", "worker_main", "run_job", "warm_up"]

JobKind = Literal["solve", "reorient", "validate", "crash", "sleep"]


@dataclass(frozen=True)
class WorkerSettings:
    """What every worker shares: the result cache (``cache_dir`` None: the default folder;
    ``use_cache`` False: neither read nor written), whether it keeps parsed problems, worlds
    and validation reports between requests (``memory``, :mod:`tamp.serve.warm`) and whether
    test faults are allowed."""

    cache_dir: str | None = None
    use_cache: bool = True
    memory: bool = True
    allow_test_faults: bool = False


@dataclass(frozen=True)
class Job:
    """One request for a worker: its id, kind and validated request model."""

    job_id: str
    kind: JobKind
    request: ServiceRequest


@dataclass(frozen=True)
class JobOutcome:
    """A worker's answer to a :class:`Job`.

    Attributes:
        job_id: the job answered.
        body: the answer as UTF-8 JSON (an object without ``version``, ``job_id`` and
            ``seconds``, which the service adds), or None on an error.
        tier: the failing tier on an error (``"input"``, ``"symbolic"``, ...).
        message: the one-line error message.
        bug: the error was not a :class:`~lowlevel.errors.ReorientError` (an internal error).
    """

    job_id: str
    body: bytes | None = None
    tier: str | None = None
    message: str | None = None
    bug: bool = False


@dataclass(frozen=True)
class Ready:
    """Sent once by a warmed-up worker: its process id and warm-up seconds."""

    pid: int
    warm_s: float


def warm_up() -> float:
    """Import the tiers and unified-planning, load the default robot and gripper and parse a
    PDDL task once, so that a worker's first request is as fast as its next ones; returns
    the seconds it took."""
    t0 = time.perf_counter()
    import unified_planning.shortcuts  # noqa: F401

    import tamp.attachment  # noqa: F401
    import tamp.checks  # noqa: F401
    import tamp.motion  # noqa: F401
    import tamp.plan_io  # noqa: F401
    import tamp.reorient  # noqa: F401
    import tamp.solve  # noqa: F401
    import tamp.validate  # noqa: F401
    from lowlevel.robots import load_robot
    from midlevel.gripper import get_gripper
    from tamp.pddl import DOMAINS_DIR, load_problem

    load_robot("panda")
    get_gripper("panda")
    packing = DOMAINS_DIR / "packing"
    if (packing / "problem.pddl").is_file():
        load_problem(packing / "domain.pddl", packing / "problem.pddl")
    return time.perf_counter() - t0


def _check_inline_scene(text: str, label: str) -> None:
    """Refuse an inline scene whose mesh files or URDF are relative paths."""
    from tamp.formats import is_mesh_file

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return  # load_scene names the syntax error
    refs: list[tuple[str, object]] = []
    robot = data.get("robot")
    if isinstance(robot, dict):
        refs.append(("robot.urdf", robot.get("urdf")))
    for i, o in enumerate(data.get("obstacles") or []):
        if isinstance(o, dict):
            refs.append((f"obstacles[{i}].mesh", o.get("mesh")))
    objects = data.get("objects")
    if isinstance(objects, dict):
        for name, o in objects.items():
            if isinstance(o, dict):
                refs.append((f"objects.{name}.mesh", o.get("mesh")))
    for key, ref in refs:
        if not isinstance(ref, str):
            continue
        is_file = key == "robot.urdf" or is_mesh_file(ref)
        if (
            is_file
            and not ref.startswith("package://")
            and not Path(ref).expanduser().is_absolute()
        ):
            raise InputError(
                f"{label}: {key}: {ref!r} is a relative path, but an inline scene has no folder "
                "to resolve it against: give an absolute path on the server, or send the task "
                "as a folder (task) or as files (paths)"
            )


def _dumps(answer: dict) -> bytes:
    return json.dumps(answer, allow_nan=False).encode("utf-8")


def _solve(request: SolveRequest, settings: WorkerSettings, warm: WarmState, tmp: Path) -> bytes:
    from tamp.commands.solve import text_summary
    from tamp.solve import solve_task

    if request.task is not None:
        task: object = request.task
    elif request.paths is not None:
        task = (request.paths.domain, request.paths.problem, request.paths.scene)
    else:
        _check_inline_scene(request.scene or "", f"{request.name}/scene.toml")
        folder = tmp / request.name
        folder.mkdir()
        (folder / "domain.pddl").write_text(request.domain or "", encoding="utf-8")
        (folder / "problem.pddl").write_text(request.problem or "", encoding="utf-8")
        (folder / "scene.toml").write_text(request.scene or "", encoding="utf-8")
        task = folder
    result = solve_task(
        task,
        motion=request.motion,
        seed=request.seed,
        cache_dir=settings.cache_dir,
        use_cache=settings.use_cache,
        max_rounds=request.max_rounds,
        memory=warm,
    )
    text = text_summary(result) if result.status == "solved" else result.report
    summary = result.summary()
    return _dumps(
        {
            "status": result.status,
            "valid": summary["valid"],
            "summary": summary,
            "text": text,
            "plan": result.plan_json,
        }
    )


def _reorient(request: ReorientRequest, settings: WorkerSettings, tmp: Path) -> bytes:
    from tamp.reorient import reorient_object

    if request.scene_path is not None:
        scene: object = request.scene_path
    else:
        _check_inline_scene(request.scene or "", "scene.toml")
        scene = tmp / "scene.toml"
        scene.write_text(request.scene or "", encoding="utf-8")
    outcome = reorient_object(
        scene,
        request.object,
        motion=request.motion,
        cache_dir=settings.cache_dir,
        use_cache=settings.use_cache,
    )
    lines = [outcome.summary_line()]
    if outcome.validation_line() is not None:
        lines.append(outcome.validation_line())
    outcome.check()
    return _dumps({"summary": outcome.summary(), "text": "\n".join(lines), "plan": outcome.plan})


def _validate(request: ValidateRequest, warm: WarmState) -> bytes:
    try:
        report = warm.validate(
            request.plan, base_dir=request.base_dir, resolution=request.resolution
        )
    except InputError as exc:
        if str(exc).startswith("resolution "):
            raise InputError(f"request: {exc}") from None
        raise
    return _dumps({"valid": report.ok, "summary": report.summary(), "report": report.to_json()})


def run_job(job: Job, settings: WorkerSettings, warm: WarmState) -> JobOutcome:
    """Run ``job`` in this process with its ``warm`` state and return its outcome (never
    raises for a job's error)."""
    try:
        with tempfile.TemporaryDirectory(prefix="tamp-serve-") as folder:
            tmp = Path(folder)
            try:
                if job.kind == "solve":
                    body = _solve(job.request, settings, warm, tmp)
                elif job.kind == "reorient":
                    body = _reorient(job.request, settings, tmp)
                elif job.kind == "validate":
                    body = _validate(job.request, warm)
                elif job.kind == "crash" and settings.allow_test_faults:
                    assert isinstance(job.request, CrashRequest)
                    sys.stderr.flush()
                    os._exit(job.request.exit_code)
                elif job.kind == "sleep" and settings.allow_test_faults:
                    assert isinstance(job.request, SleepRequest)
                    time.sleep(job.request.seconds)
                    body = _dumps({"slept": job.request.seconds})
                else:
                    raise InputError(f"unknown job kind {job.kind!r}")
            except ReorientError as exc:
                # inline files are named as the request named them, not by the worker's folder
                message = str(exc).replace(f"{tmp}{os.sep}", "inline:")
                return JobOutcome(job.job_id, tier=exc.tier, message=message)
        return JobOutcome(job.job_id, body=body)
    except Exception as exc:  # a bug: reported as such, the worker goes on
        traceback.print_exc(file=sys.stderr)
        message = " ".join(f"{type(exc).__name__}: {exc}".split())
        return JobOutcome(job.job_id, tier="service", message=message, bug=True)


def worker_main(conn, settings: WorkerSettings) -> None:
    """The worker process: warm up, send :class:`Ready`, then answer jobs until the pipe
    closes or ``None`` arrives."""
    import signal
    import warnings

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service stops its workers itself
    warnings.filterwarnings("once", category=UserWarning)
    warm_s = warm_up()
    warm = WarmState() if settings.memory else WarmState(max_worlds=0, max_reports=0)
    conn.send(Ready(os.getpid(), warm_s))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        conn.send(run_job(job, settings, warm))
