"""A bounded pool of warm worker processes for an asyncio event loop: :class:`WarmPool`.

:meth:`WarmPool.start` starts ``size`` workers (:class:`~tamp.tools.workers.process.WorkerProcess`)
and waits until each is warm; a job then takes a free worker (:meth:`WarmPool.acquire`: within a
deadline, or until its cancel event is set) and runs on it (:meth:`WarmPool.run_on`: until its
outcome arrives, its deadline passes, its cancel event is set or the worker dies). Waiting never
blocks the loop (pipe readiness is watched with ``add_reader``, the pickling of large messages
runs in a thread).

Every killed or dead worker — it crashed, ran past its deadline, its job was cancelled, its
outcome asked for it (:func:`~tamp.tools.workers.protocol.retires`) — is reaped (its scratch
folder removed) and replaced by a fresh, warmed-up one in the background. What a job is, who
owns it and how failures are answered are the caller's: the pool raises :class:`NoFreeWorker`,
:class:`JobCancelled`, :class:`Overdue` and :class:`WorkerDied`.
"""

from __future__ import annotations

import asyncio
import logging
import math
from typing import Any

from tamp.tools.workers.process import WorkerProcess, readable
from tamp.tools.workers.protocol import WorkerProgram, retires
from tamp.tools.workers.scratch import make_root, make_worker_folder, remove

__all__ = ["WarmPool", "NoFreeWorker", "JobCancelled", "Overdue", "WorkerDied"]

log = logging.getLogger(__name__)


class NoFreeWorker(Exception):
    """No worker became free within the job's wait."""


class JobCancelled(Exception):
    """The job's cancel event was set; ``waiting``: before it had a worker (else its worker
    was killed and is replaced)."""

    def __init__(self, waiting: bool) -> None:
        super().__init__("cancelled while waiting" if waiting else "cancelled while running")
        self.waiting = waiting


class Overdue(Exception):
    """The worker did not answer within the job's deadline; it was killed and is replaced."""


class WorkerDied(Exception):
    """The worker died while running the job (``pid``, ``how``: its exit in words)."""

    def __init__(self, pid: int, how: str) -> None:
        super().__init__(f"worker {pid} died ({how})")
        self.pid = pid
        self.how = how


class WarmPool:
    """Warm worker processes running ``program`` (see the module docstring).

    Args:
        program: what each worker runs.
        size: workers.
        start_timeout_s: seconds a worker may take to warm up (else it is killed).
        memory_mib: the cap on each worker's address space (None: no cap).
        name: the processes' name.
        scratch_prefix: the prefix of the pool's scratch root (in the temporary folder).
    """

    def __init__(
        self,
        program: WorkerProgram,
        size: int,
        start_timeout_s: float,
        memory_mib: int | None = None,
        name: str = "tamp-worker",
        scratch_prefix: str = "tamp-workers-",
    ) -> None:
        self.program = program
        self.size = size
        self.start_timeout_s = start_timeout_s
        self.memory_mib = memory_mib
        self.name = name
        self.scratch_prefix = scratch_prefix
        self._idle: asyncio.Queue[WorkerProcess] | None = None
        self._workers: set[WorkerProcess] = set()
        self._scratch_root: str | None = None
        self._background: set[asyncio.Task] = set()
        self._starting = 0
        self._queued = 0
        self._restarts = 0
        self._closed = False

    # --- life cycle --------------------------------------------------------------------------
    async def start(self) -> None:
        """Start every worker and wait until each is warm (or failed to start).

        Raises:
            RuntimeError: no worker could be started.
        """
        self._idle = asyncio.Queue()
        self._scratch_root = make_root(self.scratch_prefix)
        await asyncio.gather(*(self._spawn() for _ in range(self.size)))
        if not self._workers:
            raise RuntimeError("no worker process could be started (see the log above)")

    async def close(self) -> None:
        """Stop every worker (and every replacement being started)."""
        self._closed = True
        for task in list(self._background):
            task.cancel()
        for worker in list(self._workers):
            worker.ask_to_stop()
        for worker in list(self._workers):
            await asyncio.to_thread(worker.finish, 2.0)
        self._workers.clear()
        remove(self._scratch_root)

    async def _spawn(self) -> None:
        """Start one worker and add it to the idle queue once it has warmed up."""
        self._starting += 1
        worker = None
        scratch = make_worker_folder(self._scratch_root)
        try:
            worker = WorkerProcess.create(self.program, scratch, self.memory_mib, self.name)
            await asyncio.to_thread(worker.start)
            ready = await worker.wait_ready_async(self.start_timeout_s)
            if ready is None:
                worker.kill()
                await asyncio.to_thread(worker.reap, 5.0)
                log.error("a worker process failed to start (%s)", worker.exit_text)
                return
            if self._closed:
                worker.ask_to_stop()
                return
            self._workers.add(worker)
            self._idle_queue().put_nowait(worker)
            log.info("worker %d ready (warm-up %.1f s)", ready.pid, ready.warm_s)
        except asyncio.CancelledError:
            if worker is not None and worker.alive:
                worker.kill()
            remove(scratch)
            raise
        finally:
            self._starting -= 1

    def retire(self, worker: WorkerProcess) -> None:
        """Kill ``worker`` (if alive) and start a replacement in the background."""
        if worker not in self._workers:
            return
        self._workers.discard(worker)
        worker.kill()
        self._restarts += 1

        async def reap_and_replace() -> None:
            await asyncio.to_thread(worker.reap, 5.0)
            if not self._closed:
                await self._spawn()

        task = asyncio.get_running_loop().create_task(reap_and_replace())
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    # --- status ------------------------------------------------------------------------------
    @property
    def alive(self) -> int:
        """Workers whose process runs."""
        return sum(1 for w in self._workers if w.alive)

    @property
    def busy(self) -> int:
        """Workers running a job."""
        return sum(1 for w in self._workers if w.job_id is not None)

    @property
    def idle(self) -> int:
        """Workers waiting for a job."""
        return self._idle.qsize() if self._idle is not None else 0

    @property
    def starting(self) -> int:
        """Workers warming up."""
        return self._starting

    @property
    def restarts(self) -> int:
        """Workers killed or dead, and replaced, so far."""
        return self._restarts

    @property
    def queued(self) -> int:
        """Jobs waiting for a worker."""
        return self._queued

    # --- jobs --------------------------------------------------------------------------------
    async def acquire(self, wait: float, cancel: asyncio.Event) -> WorkerProcess:
        """A free, live worker within ``wait`` seconds (dead idle ones are replaced).

        Raises:
            JobCancelled: ``cancel`` was set while waiting (``waiting`` True).
            NoFreeWorker: none became free in time.
        """
        loop = asyncio.get_running_loop()
        deadline = loop.time() + wait
        worker: WorkerProcess | None
        while True:
            try:  # a free worker now (a wait of 0 must still find it)
                worker = self._idle_queue().get_nowait()
            except asyncio.QueueEmpty:
                pass
            else:
                if self._usable(worker):
                    return worker
                self.retire(worker)
                continue
            self._queued += 1
            getter = asyncio.ensure_future(self._idle_queue().get())
            cancelled = asyncio.ensure_future(cancel.wait())
            try:
                await asyncio.wait(
                    {getter, cancelled},
                    timeout=max(0.0, deadline - loop.time()),
                    return_when=asyncio.FIRST_COMPLETED,
                )
            except BaseException:
                if getter.done() and not getter.cancelled():
                    self.release(getter.result())
                raise
            finally:
                self._queued -= 1
                cancelled.cancel()
                if not getter.done():
                    getter.cancel()
            worker = getter.result() if getter.done() and not getter.cancelled() else None
            if cancel.is_set():
                if worker is not None:
                    self.release(worker)
                raise JobCancelled(waiting=True)
            if worker is None:
                raise NoFreeWorker()
            if self._usable(worker):
                return worker
            self.retire(worker)  # it died while idle: wait for the next one

    def release(self, worker: WorkerProcess) -> None:
        """Give an unused ``worker`` back (or replace it when its process is gone)."""
        if self._usable(worker):
            self._idle_queue().put_nowait(worker)
        else:
            self.retire(worker)

    def _idle_queue(self) -> asyncio.Queue[WorkerProcess]:
        """The queue of idle workers (made by :meth:`start`)."""
        assert self._idle is not None, "the worker pool is not started"
        return self._idle

    def _usable(self, worker: WorkerProcess) -> bool:
        return worker in self._workers and worker.alive

    async def run_on(
        self,
        worker: WorkerProcess,
        job: Any,
        job_id: str,
        deadline_s: float,
        cancel: asyncio.Event,
    ) -> Any:
        """Send ``job`` to ``worker`` (from :meth:`acquire`) and return its outcome; the worker
        goes back to the idle queue, or is replaced when the outcome
        :func:`~tamp.tools.workers.protocol.retires` it or anything below happens.

        Args:
            deadline_s: seconds to wait for the outcome (``math.inf``: no limit).
            cancel: set to stop the job (its worker is killed).

        Raises:
            WorkerDied: the worker died running it.
            JobCancelled: ``cancel`` was set (``waiting`` False).
            Overdue: no outcome within ``deadline_s``.
        """
        worker.job_id = job_id
        healthy = False
        try:
            try:
                await asyncio.to_thread(worker.conn.send, job)
            except OSError:
                pass  # the worker is gone: the pipe tells below
            answer = asyncio.ensure_future(readable(worker.conn))
            cancelled = asyncio.ensure_future(cancel.wait())
            try:
                done, _ = await asyncio.wait(
                    {answer, cancelled},
                    timeout=None if math.isinf(deadline_s) else deadline_s,
                    return_when=asyncio.FIRST_COMPLETED,
                )
            finally:
                answer.cancel()
                cancelled.cancel()
            if answer in done:
                try:
                    outcome = await asyncio.to_thread(worker.conn.recv)
                except (EOFError, OSError):
                    await asyncio.to_thread(worker.process.join, 5.0)
                    raise WorkerDied(worker.pid, worker.exit_text) from None
                healthy = not retires(outcome)
                return outcome
            if cancelled in done:
                raise JobCancelled(waiting=False)
            raise Overdue()
        finally:
            worker.job_id = None
            if healthy:
                self._idle_queue().put_nowait(worker)
            else:
                self.retire(worker)
