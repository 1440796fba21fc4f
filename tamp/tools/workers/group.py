"""Warm worker processes driven from plain (not asyncio) code: :class:`WorkerGroup`.

``size`` workers (:class:`~tamp.tools.workers.process.WorkerProcess`) start at
:meth:`WorkerGroup.start` and warm up in parallel. :meth:`WorkerGroup.submit` hands a job to an
idle, warm worker; :meth:`WorkerGroup.wait` blocks until at least one running job ends and
returns each as ``(tag, outcome)``, the outcome being :class:`Died` when its worker died running
it (killed, out of memory, a crash in a native library). A dead (or retired) worker is reaped,
its scratch folder removed, and a replacement started at once; it warms up while the others
run. Only the job that was on a dead worker is affected.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass
from multiprocessing.connection import wait as wait_any
from typing import Any, Generic, TypeVar

from tamp.tools.workers.process import WorkerProcess
from tamp.tools.workers.protocol import WorkerProgram, retires
from tamp.tools.workers.scratch import make_root, make_worker_folder, remove

__all__ = ["Died", "WorkerGroup"]

# The type of the tags that name the jobs of a WorkerGroup.
_TagT = TypeVar("_TagT", bound=Hashable)


@dataclass(frozen=True)
class Died:
    """The outcome of a job whose worker died running it: the worker's ``pid`` and ``how``
    (its exit in words)."""

    pid: int
    how: str


class WorkerGroup(Generic[_TagT]):
    """Warm workers running ``program`` (see the module docstring); jobs are named by tags
    of one hashable type, the class's type parameter (``WorkerGroup[int]``: job indices).

    Args:
        program: what each worker runs.
        size: workers.
        memory_mib: the cap on each worker's address space (None: no cap).
        name: the processes' name.
        scratch_prefix: the prefix of the group's scratch root (in the temporary folder).
    """

    def __init__(
        self,
        program: WorkerProgram,
        size: int,
        memory_mib: int | None = None,
        name: str = "tamp-worker",
        scratch_prefix: str = "tamp-workers-",
    ) -> None:
        self.program = program
        self.size = size
        self.memory_mib = memory_mib
        self.name = name
        self.scratch_prefix = scratch_prefix
        self._root: str | None = None
        self._starting: list[WorkerProcess] = []
        self._idle: list[WorkerProcess] = []
        self._busy: dict[WorkerProcess, _TagT] = {}

    def start(self) -> None:
        """Start the workers (they warm up in the background)."""
        self._root = make_root(self.scratch_prefix)
        for _ in range(self.size):
            self._launch()

    @property
    def running(self) -> int:
        """Jobs running."""
        return len(self._busy)

    @property
    def free(self) -> int:
        """Workers that could take a job now or once warm."""
        return len(self._idle) + len(self._starting)

    def _launch(self) -> None:
        worker = WorkerProcess.create(
            self.program, make_worker_folder(self._root), self.memory_mib, self.name
        )
        worker.start()
        self._starting.append(worker)

    def _replace(self, worker: WorkerProcess) -> None:
        worker.kill()
        worker.reap(5.0)
        self._launch()

    def _warm_one(self) -> None:
        """Wait until a starting worker is warm (it becomes idle).

        Raises:
            RuntimeError: a worker ended before it was warm.
        """
        ready = {w.conn: w for w in self._starting}
        for conn in wait_any(list(ready)):
            worker = ready[conn]
            self._starting.remove(worker)
            if worker.wait_ready(0) is None:
                worker.kill()
                worker.reap(5.0)
                raise RuntimeError(f"a worker process failed to start ({worker.exit_text})")
            self._idle.append(worker)

    def submit(self, job: Any, tag: _TagT) -> None:
        """Send ``job`` to an idle worker (waiting for one to warm up if need be); ``tag``
        names it in :meth:`wait`'s answers.

        Raises:
            RuntimeError: no worker is free (:attr:`free` is 0), or one failed to start.
        """
        if not self._idle and not self._starting:
            raise RuntimeError("no free worker")
        while not self._idle:
            self._warm_one()
        worker = self._idle.pop(0)
        self._busy[worker] = tag
        try:
            worker.conn.send(job)
        except OSError:
            pass  # the worker is gone: wait() tells

    def wait(self) -> list[tuple[_TagT, Any]]:
        """Block until at least one running job ends; ``(tag, outcome)`` of each that ended
        (:class:`Died` for a worker that died; it is replaced)."""
        if not self._busy:
            return []
        busy = {w.conn: w for w in self._busy}
        ended: list[tuple[_TagT, Any]] = []
        for conn in wait_any(list(busy)):
            worker = busy[conn]
            tag = self._busy.pop(worker)
            try:
                outcome = worker.conn.recv()
            except (EOFError, OSError):
                worker.process.join(5.0)
                ended.append((tag, Died(worker.pid, worker.exit_text)))
                self._replace(worker)
                continue
            ended.append((tag, outcome))
            if retires(outcome):
                self._replace(worker)
            else:
                self._idle.append(worker)
        return ended

    def abandon(self) -> None:
        """Kill the workers of the jobs still running and replace them (their outcomes are
        not wanted)."""
        for worker in list(self._busy):
            del self._busy[worker]
            self._replace(worker)

    def close(self) -> None:
        """Stop every worker and remove the scratch folders."""
        for worker in self._starting:  # no job to finish: not worth waiting for its warm-up
            worker.kill()
            worker.reap(5.0)
        workers = [*self._idle, *self._busy]
        for worker in workers:
            worker.ask_to_stop()
        for worker in workers:
            worker.finish(2.0)
        self._starting.clear()
        self._idle.clear()
        self._busy.clear()
        remove(self._root)
        self._root = None
