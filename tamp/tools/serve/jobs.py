"""How a worker process of the planning service runs a job: :class:`JobRunner` and
:func:`run_job`.

For every :class:`~tamp.tools.serve.worker.Job` a worker runs :func:`run_job` gives one
:class:`~tamp.tools.serve.worker.JobOutcome`: the answer as JSON bytes, or the tier and
one-line message of the :class:`~lowlevel.errors.ReorientError` that stopped it, or the type
and message of an unexpected exception (a bug, whose traceback goes to the service's stderr).
A job carries its time limit: the worker stops it itself when the limit passes
(:class:`~tamp.tools.workers.limits.JobTimeout`, raised from a timer signal) and goes on with
fresh memory.

Jobs run under the service's file access (:func:`tamp.formats.paths.restricted`: the published
files and the request's own folder, in the worker's scratch folder), and error messages and
answers name files as the client did (:class:`tamp.tools.serve.portable.Portable`).

This module imports the planners: a worker imports it once it has warmed up
(:meth:`tamp.tools.serve.worker.ServiceProgram.warm_up`), the service itself never does.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from lowlevel.errors import InputError, ReorientError
from tamp.core.reorient import reorient_object
from tamp.core.solve import solve_task
from tamp.formats.paths import AccessDenied, restricted
from tamp.tools.commands.solve import text_summary
from tamp.tools.serve.limits import Limits, Refusal
from tamp.tools.serve.models import (
    CrashRequest,
    ReorientRequest,
    SleepRequest,
    SolveRequest,
    ValidateRequest,
)
from tamp.tools.serve.portable import Portable
from tamp.tools.serve.published import Published
from tamp.tools.serve.uploads import decode_uploads
from tamp.tools.serve.warm import WarmState
from tamp.tools.serve.worker import Job, JobOutcome, WorkerSettings
from tamp.tools.workers.limits import JobTimeout, native_sleep, time_limit
from tamp.tools.workers.scratch import scratch_dir

__all__ = ["JobRunner", "run_job"]


def _dumps(answer: dict) -> bytes:
    return json.dumps(answer, allow_nan=False).encode("utf-8")


def _write_uploads(folder: Path, uploads: dict[str, bytes]) -> None:
    for name, data in uploads.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def _solve(request: SolveRequest, ctx: _Context, warm: WarmState, tmp: Path) -> bytes:
    settings = ctx.settings
    if request.task is not None:
        task: Path | tuple[Path | None, ...] = ctx.published.locate(request.task, "request: task")
    elif request.paths is not None:
        p = request.paths
        task = tuple(
            ctx.published.locate(ref, f"request: paths.{key}")
            for key, ref in (("domain", p.domain), ("problem", p.problem), ("scene", p.scene))
        )
        geometry = None  # only a declaration the request names (nothing looked up beside)
        if p.geometry is not None:
            geometry = ctx.published.locate(p.geometry, "request: paths.geometry")
        task = (*task, geometry)
    else:
        folder = tmp / request.name
        folder.mkdir()
        _write_uploads(folder, decode_uploads(request.files, ctx.limits))
        (folder / "domain.pddl").write_text(request.domain or "", encoding="utf-8")
        (folder / "problem.pddl").write_text(request.problem or "", encoding="utf-8")
        (folder / "scene.toml").write_text(request.scene or "", encoding="utf-8")
        if request.geometry is not None:
            (folder / "geometry.toml").write_text(request.geometry, encoding="utf-8")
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


def _reorient(request: ReorientRequest, ctx: _Context, tmp: Path) -> bytes:
    settings = ctx.settings
    if request.scene_path is not None:
        scene: object = ctx.published.locate(request.scene_path, "request: scene_path")
    else:
        _write_uploads(tmp, decode_uploads(request.files, ctx.limits))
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
    validation = outcome.validation_line()
    if validation is not None:
        lines.append(validation)
    outcome.check()
    return _dumps(
        {"summary": outcome.summary(), "text": "\n".join(lines), "plan": outcome.plan_json}
    )


def _validate(request: ValidateRequest, ctx: _Context, warm: WarmState) -> bytes:
    base_dir = None
    if request.base_dir is not None:
        base_dir = ctx.published.locate(request.base_dir, "request: base_dir")
    try:
        report = warm.validate(request.plan, base_dir=base_dir, resolution=request.resolution)
    except InputError as exc:
        if str(exc).startswith("resolution "):
            raise InputError(f"request: {exc}") from None
        raise
    return _dumps({"valid": report.ok, "summary": report.summary(), "report": report.to_json()})


@dataclass(frozen=True)
class _Context:
    """What a worker's jobs share: its settings, the published files and the limits."""

    settings: WorkerSettings
    published: Published
    limits: Limits


def _run_kind(job: Job, ctx: _Context, warm: WarmState, tmp: Path) -> bytes:
    settings = ctx.settings
    if job.kind == "solve":
        assert isinstance(job.request, SolveRequest)
        return _solve(job.request, ctx, warm, tmp)
    if job.kind == "reorient":
        assert isinstance(job.request, ReorientRequest)
        return _reorient(job.request, ctx, tmp)
    if job.kind == "validate":
        assert isinstance(job.request, ValidateRequest)
        return _validate(job.request, ctx, warm)
    if job.kind == "crash" and settings.allow_test_faults:
        assert isinstance(job.request, CrashRequest)
        if job.request.allocate_mib is not None:
            block = bytearray(job.request.allocate_mib * 1024 * 1024)
            del block
        sys.stderr.flush()
        os._exit(job.request.exit_code)
    if job.kind == "sleep" and settings.allow_test_faults:
        assert isinstance(job.request, SleepRequest)
        if job.request.native:
            native_sleep(job.request.seconds)
        else:
            time.sleep(job.request.seconds)
        return _dumps({"slept": job.request.seconds})
    raise InputError(f"unknown job kind {job.kind!r}")


def _error_status(exc: ReorientError) -> int | None:
    if isinstance(exc, Refusal):
        return exc.status
    if isinstance(exc, AccessDenied):
        return 403
    return None


def run_job(
    job: Job, settings: WorkerSettings, warm: WarmState, ctx: _Context | None = None
) -> JobOutcome:
    """Run ``job`` in this process with its ``warm`` state and return its outcome (never
    raises for a job's error). Files are read under the service's file access (the published
    files and the request's own folder); answers name no server path."""
    ctx = (
        ctx
        if ctx is not None
        else _Context(settings, Published.of(settings.data_roots), settings.limits)
    )
    try:
        with tempfile.TemporaryDirectory(prefix="job-", dir=scratch_dir()) as folder:
            tmp = Path(folder)
            portable = Portable.of(ctx.published, tmp)
            try:
                with restricted(ctx.published.access.with_root(tmp)), time_limit(job.time_limit_s):
                    body = _run_kind(job, ctx, warm, tmp)
            except JobTimeout:
                return JobOutcome(job.job_id, tier="service", timed_out=True, message="timeout")
            except MemoryError:
                cap = settings.memory_mib
                return JobOutcome(
                    job.job_id,
                    tier="input",
                    status=413,
                    retire=True,
                    message="the request needs more memory than a worker may use"
                    + (f" ({cap} MiB)" if cap else ""),
                )
            except ReorientError as exc:
                # files are named as the request named them, never by a server path
                message = portable.text(str(exc))
                return JobOutcome(
                    job.job_id, tier=exc.tier, message=message, status=_error_status(exc)
                )
            body = portable.json_bytes(body)
        return JobOutcome(job.job_id, body=body)
    except Exception as exc:  # a bug: reported as such, the worker goes on
        traceback.print_exc(file=sys.stderr)
        message = " ".join(f"{type(exc).__name__}: {exc}".split())
        message = Portable.of(ctx.published).text(message)
        return JobOutcome(job.job_id, tier="service", message=message, bug=True)


def _fresh_warm(settings: WorkerSettings) -> WarmState:
    return WarmState() if settings.memory else WarmState(max_worlds=0, max_reports=0)


class JobRunner:
    """The jobs of one warmed-up worker: its settings, the published files, the limits and its
    warm state (:class:`~tamp.tools.serve.warm.WarmState`, fresh after a request stopped
    midway)."""

    def __init__(self, settings: WorkerSettings) -> None:
        self.settings = settings
        self._warm = _fresh_warm(settings)
        self._ctx = _Context(settings, Published.of(settings.data_roots), settings.limits)

    def run(self, job: Job) -> JobOutcome:
        """The outcome of ``job`` (never raises for the job's own error)."""
        outcome = run_job(job, self.settings, self._warm, self._ctx)
        if outcome.timed_out:  # a request stopped midway may have left it half-filled
            self._warm = _fresh_warm(self.settings)
        return outcome
