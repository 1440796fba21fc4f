"""A resumable batch run: tasks solved on an executor, results streamed into a folder.

Layout of the output folder ``DIR``::

    DIR/tasks/<id>/domain.pddl, problem.pddl, scene.toml   # the task (written before solving)
    DIR/tasks/<id>/plan.json                               # its plan, when solved
    DIR/summary.jsonl                                      # one JSON line per finished task

A line of ``summary.jsonl`` (:class:`SummaryRecord`) is appended after the task's plan file is
in place, in one ``write`` of the whole line followed by ``fsync``; a line that does not parse
(a crash mid-write) is dropped when the folder is read again. A task whose id has a line is
finished: a rerun on the same folder skips it, so an interrupted batch resumes where it
stopped and deleting lines makes a rerun solve those tasks again.

A progress line on stderr shows ``done/total``, solved, failed (every other outcome), running
and queued tasks; on a terminal it is rewritten in place.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TextIO

from lowlevel.errors import InputError
from midlevel.cache import ResultCache
from tamp.tools.batch.executor import Executor
from tamp.tools.batch.spec import BatchTask
from tamp.tools.batch.worker import SolveSettings, TaskOutcome, solve_batch_task

__all__ = [
    "SummaryRecord",
    "BatchReport",
    "run_batch",
    "read_summary",
    "prepare_cache",
    "SUMMARY_FILE",
    "STATUSES",
]

#: The summary table's file name in the output folder.
SUMMARY_FILE = "summary.jsonl"
#: Outcomes of a task.
STATUSES = ("solved", "unsolvable", "undecided", "failed")


@dataclass(frozen=True)
class SummaryRecord:
    """One line of ``summary.jsonl``.

    Attributes:
        id, name, draw: the task (:class:`~tamp.tools.batch.spec.BatchTask`).
        status: one of :data:`STATUSES`.
        valid: the validator accepts the plan (None without a plan).
        regrasps: regrasps summed over the task's actions (None without a plan).
        regrasps_per_object: object -> regrasps.
        timings: seconds per tier (``symbolic_s``, ``midlevel_s``, ``motion_s``,
            ``validation_s``) and ``total_s``.
        rounds: task-planning calls.
        failure_tier, failure: what failed and why (None when solved and valid).
        seed: motion planner seed; robot, gripper: names.
        objects, meshes: the moved objects and their meshes.
        plan: the plan file, relative to the output folder (None without a plan).
        worker: ``host:pid`` of the worker that solved it.
        crashes: worker processes that died running it (None when unknown: Ray).
    """

    id: str
    name: str
    draw: int
    status: str
    valid: bool | None
    regrasps: int | None
    regrasps_per_object: dict[str, int]
    timings: dict[str, float]
    rounds: int
    failure_tier: str | None
    failure: str | None
    seed: int
    robot: str
    gripper: str
    objects: list[str]
    meshes: list[str]
    plan: str | None
    worker: str
    crashes: int | None = 0

    def to_json(self) -> str:
        """The record as one JSON line (no newline)."""
        return json.dumps(asdict(self), separators=(",", ":"), sort_keys=False)


@dataclass(frozen=True)
class BatchReport:
    """What a run did.

    Attributes:
        total: tasks of the batch.
        skipped: tasks already finished in the folder (not run again).
        counts: status -> tasks (every task of the batch, skipped ones included).
        valid: solved tasks whose plan is valid.
        summary: the summary file.
        seconds: wall-clock seconds of this run.
    """

    total: int
    skipped: int
    counts: dict[str, int]
    valid: int
    summary: Path
    seconds: float
    ran: int = 0
    records: tuple[SummaryRecord, ...] = field(default=(), repr=False)

    def line(self) -> str:
        """The final count line."""
        c = self.counts
        return (
            f"{self.total} tasks: {c.get('solved', 0)} solved ({self.valid} valid), "
            f"{c.get('unsolvable', 0)} unsolvable, {c.get('undecided', 0)} undecided, "
            f"{c.get('failed', 0)} failed; {self.skipped} already done; "
            f"{self.ran} run in {self.seconds:.1f} s; summary: {self.summary}"
        )


def read_summary(out_dir: str | os.PathLike) -> dict[str, dict]:
    """Task id -> record (a dict of :class:`SummaryRecord` fields) of ``out_dir``'s summary;
    lines that do not parse are left out (the last one wins for an id twice)."""
    path = Path(out_dir) / SUMMARY_FILE
    records: dict[str, dict] = {}
    if not path.is_file():
        return records
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and isinstance(rec.get("id"), str):
            records[rec["id"]] = rec
    return records


def prepare_cache(cache_dir: str | os.PathLike | None) -> None:
    """Create the result cache's database (schema, write-ahead log) before the workers start:
    workers that all find no database at once race to create it (``database is locked``)."""
    len(ResultCache(cache_dir))


def _repair(path: Path) -> None:
    """Drop lines that do not parse (and a last line without its newline)."""
    if not path.is_file():
        return
    text = path.read_text()
    good = []
    for line in text.splitlines(keepends=True):
        try:
            ok = line.endswith("\n") and isinstance(json.loads(line), dict)
        except json.JSONDecodeError:
            ok = False
        if ok:
            good.append(line)
    if "".join(good) != text:
        tmp = path.with_suffix(".jsonl.tmp")
        tmp.write_text("".join(good))
        os.replace(tmp, path)


def _append(path: Path, line: str) -> None:
    data = (line + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class _Progress:
    """The progress line on ``stream`` (in place on a terminal, else one line per change)."""

    def __init__(self, stream: TextIO | None, total: int, workers: int) -> None:
        self.stream = stream
        self.total = total
        self.workers = workers
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.shown = False

    def show(self, done: int, solved: int, failed: int, remaining: int) -> None:
        if self.stream is None:
            return
        running = min(self.workers, remaining)
        text = (
            f"[batch] {done}/{self.total} done: {solved} solved, {failed} failed; "
            f"{running} running, {remaining - running} queued"
        )
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.shown = True

    def end(self) -> None:
        if self.stream is not None and self.tty and self.shown:
            self.stream.write("\n")
            self.stream.flush()


def _record(task: BatchTask, outcome: TaskOutcome, plan: str | None, crashes) -> SummaryRecord:
    return SummaryRecord(
        id=task.id,
        name=task.name,
        draw=task.draw,
        status=outcome.status,
        valid=outcome.valid,
        regrasps=sum(outcome.regrasps.values()) if outcome.status == "solved" else None,
        regrasps_per_object=dict(outcome.regrasps),
        timings={k: round(float(v), 4) for k, v in outcome.timings.items()},
        rounds=outcome.rounds,
        failure_tier=outcome.failure_tier,
        failure=outcome.failure,
        seed=task.seed,
        robot=task.robot,
        gripper=task.gripper,
        objects=list(task.objects),
        meshes=list(task.meshes),
        plan=plan,
        worker=outcome.worker,
        crashes=crashes,
    )


def run_batch(
    tasks: Sequence[BatchTask],
    out_dir: str | os.PathLike,
    executor: Executor,
    settings: SolveSettings | None = None,
    progress: TextIO | None = sys.stderr,
) -> BatchReport:
    """Solve the ``tasks`` not yet finished in ``out_dir`` on ``executor`` (see the module
    docstring for the folder's layout).

    Args:
        tasks: the batch (e.g. :func:`tamp.tools.batch.spec.expand_spec`); ids must be unique.
        out_dir: the output folder (created).
        executor: where the tasks run.
        settings: cache and test settings of the workers.
        progress: the stream of the progress line, or None.

    Returns:
        a :class:`BatchReport` over every task of the batch.
    """
    settings = SolveSettings() if settings is None else settings
    ids = [t.id for t in tasks]
    if len(set(ids)) != len(ids):
        raise InputError("the batch holds the same task twice (equal ids)")
    out = Path(out_dir)
    (out / "tasks").mkdir(parents=True, exist_ok=True)
    summary = out / SUMMARY_FILE
    _repair(summary)
    done = read_summary(out)
    todo = [t for t in tasks if t.id not in done]
    for t in todo:
        t.write(out / "tasks" / t.id)
        (out / "tasks" / t.id / "plan.json").unlink(missing_ok=True)
    records: dict[str, dict] = {t.id: done[t.id] for t in tasks if t.id in done}
    if todo and settings.use_cache:
        prepare_cache(settings.cache_dir)

    def tally() -> tuple[int, int]:
        solved = sum(r["status"] == "solved" for r in records.values())
        return solved, len(records) - solved

    bar = _Progress(progress, len(tasks), executor.workers)
    bar.show(len(records), *tally(), len(todo))
    t0 = time.perf_counter()
    jobs = [(t, settings) for t in todo]
    remaining = len(todo)
    for item in executor.map(solve_batch_task, jobs):
        task = todo[item.index]
        if item.error is not None:
            outcome = TaskOutcome(
                task.id, "failed", None, failure_tier="worker", failure=item.error
            )
        else:
            outcome = item.value
        plan = None
        if outcome.plan_text is not None:
            path = out / "tasks" / task.id / "plan.json"
            _write_atomic(path, outcome.plan_text)
            plan = str(path.relative_to(out))
        rec = _record(task, outcome, plan, item.crashes)
        _append(summary, rec.to_json())
        records[task.id] = asdict(rec)
        remaining -= 1
        bar.show(len(records), *tally(), remaining)
    bar.end()
    counts = {s: 0 for s in STATUSES}
    for r in records.values():
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return BatchReport(
        total=len(tasks),
        skipped=len(tasks) - len(todo),
        counts=counts,
        valid=sum(bool(r["status"] == "solved" and r["valid"]) for r in records.values()),
        summary=summary,
        seconds=time.perf_counter() - t0,
        ran=len(todo),
        records=tuple(SummaryRecord(**r) for r in records.values()),
    )
