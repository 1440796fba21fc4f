"""What a worker process does with one batch task: solve it with all three tiers, validated.

:func:`solve_batch_task` is the function the executors send to their workers. It writes the
task's files into a temporary folder of the worker's machine (in the worker's scratch folder
under the local executor, removed with the worker however it ends), runs
:func:`tamp.core.solve.solve_task` (motion planning and the validator included) with the shared
persistent cache, in that folder as working directory (the task planner writes its
intermediate files there), and returns a :class:`TaskOutcome` holding the plan file's text, so the
driver writes the results wherever it runs. A :class:`~lowlevel.errors.ReorientError` (and any
other exception of the planners) becomes a ``failed`` outcome naming the tier and the reason:
one task never stops the batch.

:class:`FaultInjection` makes the worker process exit abruptly on the first attempts of some
tasks (marker files count the attempts), to test that a dead worker's task is run again.
"""

from __future__ import annotations

import os
import socket
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from lowlevel.errors import ReorientError
from tamp.checks.validate.report import ValidationReport
from tamp.core.solve import solve_task
from tamp.tools.batch.spec import BatchTask
from tamp.tools.workers.scratch import scratch_dir

__all__ = ["FaultInjection", "SolveSettings", "TaskOutcome", "solve_batch_task"]

#: ``timings`` keys of an outcome, seconds.
TIMING_KEYS = ("symbolic_s", "midlevel_s", "motion_s", "validation_s", "total_s")


@dataclass(frozen=True)
class FaultInjection:
    """Kill the worker process (``os._exit(1)``) on the first ``crashes`` attempts of the tasks
    ``task_ids``; attempts are counted by marker files in ``marker_dir`` (a folder every worker
    sees)."""

    marker_dir: str
    task_ids: tuple[str, ...]
    crashes: int = 1

    def attempts(self, task_id: str) -> int:
        """Attempts of ``task_id`` so far (marker files)."""
        return len(list(Path(self.marker_dir).glob(f"{task_id}.attempt-*")))

    def maybe_crash(self, task_id: str) -> None:
        if task_id not in self.task_ids:
            return
        n = self.attempts(task_id)
        Path(self.marker_dir, f"{task_id}.attempt-{n + 1}").write_text(str(os.getpid()))
        if n < self.crashes:
            os._exit(1)


@dataclass(frozen=True)
class SolveSettings:
    """How the workers solve.

    Attributes:
        cache_dir: the persistent result cache folder shared by the workers (None: the
            default cache of each worker's user).
        use_cache: read and write the cache.
        fault: test hook (see :class:`FaultInjection`), or None.
    """

    cache_dir: str | None = None
    use_cache: bool = True
    fault: FaultInjection | None = None


@dataclass(frozen=True)
class TaskOutcome:
    """The result of one batch task.

    Attributes:
        task_id: :attr:`BatchTask.id`.
        status: ``solved``, ``unsolvable`` (proven), ``undecided`` (out of rounds) or
            ``failed`` (an error of a tier, see ``failure_tier``).
        valid: whether the validator accepts the plan (None without a plan).
        regrasps: object -> regrasps of its action (solved tasks).
        timings: seconds: ``symbolic_s``, ``midlevel_s``, ``motion_s``, ``validation_s``,
            ``total_s`` (only ``total_s`` for a failed task).
        rounds: task-planning calls.
        failure_tier: the failed tier (``input``, ``symbolic``, ``mid-level``,
            ``low-level``), ``internal`` (an unexpected exception) or ``worker`` (the worker process died on every attempt);
            None when not failed.
        failure: one line: why (the first line of the report when unsolvable or undecided).
        plan_text: the plan file (JSON text) of a solved task, else None.
        worker: ``host:pid`` of the worker process.
    """

    task_id: str
    status: str
    valid: bool | None
    regrasps: dict[str, int] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    rounds: int = 0
    failure_tier: str | None = None
    failure: str | None = None
    plan_text: str | None = None
    worker: str = ""


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def solve_batch_task(job: tuple[BatchTask, SolveSettings]) -> TaskOutcome:
    """Solve ``job = (task, settings)``: all three tiers and the validator (see the module
    docstring); never raises for a failure of the task itself."""
    task, settings = job
    if settings.fault is not None:
        settings.fault.maybe_crash(task.id)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"tamp-batch-{task.id}-", dir=scratch_dir()) as tmp:
        folder = task.write(Path(tmp) / task.name)
        try:
            result = solve_task(
                folder,
                motion=True,
                seed=task.seed,
                cache_dir=settings.cache_dir,
                use_cache=settings.use_cache,
                out_dir=Path(tmp) / "out",
                max_rounds=task.max_rounds,
            )
        except ReorientError as exc:
            return TaskOutcome(
                task.id,
                "failed",
                None,
                timings={"total_s": time.perf_counter() - t0},
                failure_tier=exc.tier,
                failure=_one_line(exc),
                worker=worker,
            )
        except Exception as exc:  # a bug must not stop the batch: recorded with its type
            return TaskOutcome(
                task.id,
                "failed",
                None,
                timings={"total_s": time.perf_counter() - t0},
                failure_tier="internal",
                failure=_one_line(f"{type(exc).__name__}: {exc}"),
                worker=worker,
            )
        plan_text = None
        if result.plan_path is not None:
            plan_text = Path(result.plan_path).read_text()
    validation = result.validation
    assert validation is None or isinstance(validation, ValidationReport), "a validator report"
    timings = {k: float(result.timings.get(k, 0.0)) for k in TIMING_KEYS}
    failure = None
    if result.status != "solved":
        failure = _one_line(result.report.splitlines()[0]) if result.report else result.status
    elif not result.ok:
        assert validation is not None, "a solved result is not ok only when found invalid"
        failure = _one_line(validation.summary().splitlines()[0])
    return TaskOutcome(
        task.id,
        result.status,
        None if validation is None else bool(validation.ok),
        regrasps={a.object_name: a.regrasps for a in result.actions},
        timings=timings,
        rounds=result.rounds,
        failure=failure,
        plan_text=plan_text,
        worker=worker,
    )
