"""The job protocol between a worker process and its parent, and the worker's main loop.

A worker is started (spawn context) with one end of a pipe and a :class:`WorkerProgram`. It caps
its address space, warms up (:meth:`WorkerProgram.warm_up`), sends :class:`Ready`, then for
every job it receives sends back exactly one outcome (:meth:`WorkerProgram.run`, which must not
raise for a job's error: exceptions are not pickled, their constructors may not allow it). It
stops when the pipe closes, when ``None`` arrives, or after an outcome that asks for it
(:func:`retires`: an outcome whose ``retire`` attribute is true, e.g. it ran out of memory);
the parent then replaces it. A worker ignores SIGINT: its parent stops it.
"""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass
from typing import Any, Protocol

from tamp.tools.workers.limits import cap_memory
from tamp.tools.workers.scratch import set_scratch_dir

__all__ = ["Ready", "WorkerProgram", "retires", "worker_main"]


@dataclass(frozen=True)
class Ready:
    """Sent once by a warmed-up worker: its process id and warm-up seconds."""

    pid: int
    warm_s: float


class WorkerProgram(Protocol):
    """What a worker process runs (a picklable object; its state after :meth:`warm_up` lives in
    the worker)."""

    def warm_up(self) -> float | None:
        """Load what the jobs need; the seconds it took, or None when the worker cannot start
        (it then exits without :class:`Ready`, having said why on stderr)."""

    def run(self, job: Any) -> Any:
        """The outcome of ``job`` (picklable; never raises for the job's own error)."""


def retires(outcome: object) -> bool:
    """Whether ``outcome`` ends its worker (its ``retire`` attribute is true)."""
    return bool(getattr(outcome, "retire", False))


def worker_main(
    conn: Any, program: WorkerProgram, scratch: str | None = None, memory_mib: int | None = None
) -> None:
    """The worker process: cap its memory at ``memory_mib`` MiB (None: no cap), warm up, send
    :class:`Ready`, then answer jobs until the pipe closes or ``None`` arrives. Job folders go in
    ``scratch`` (:func:`tamp.tools.workers.scratch.scratch_dir`)."""
    set_scratch_dir(scratch)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops its workers itself
    cap_memory(memory_mib)
    warm_s = program.warm_up()
    if warm_s is None:
        return
    conn.send(Ready(os.getpid(), warm_s))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        outcome = program.run(job)
        conn.send(outcome)
        if retires(outcome):
            return
