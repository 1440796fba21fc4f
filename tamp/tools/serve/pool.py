"""A bounded pool of warm worker processes for the planning service.

:class:`WorkerPool` starts ``settings.workers`` processes (spawn context: the parent may have
imported native libraries that do not survive a fork) running
:func:`tamp.tools.serve.worker.worker_main`, and hands each request to a free one. It lives in the
service's event loop; waiting never blocks the loop (pipe readiness is watched with
``add_reader``, the pickling of large messages runs in a thread).

* A request waits at most its queue timeout for a free worker (503 afterwards); at most
  ``max_queue`` requests wait at once (503 at once beyond that).
* A request that runs longer than its time limit is stopped by its worker, which goes on
  (504); a worker that does not answer within ``stop_grace_s`` more seconds (stuck in native
  code) is killed and replaced. A cancelled request (:meth:`WorkerPool.cancel`, or its task
  cancelled, e.g. the client went away) has its worker killed (409).
* Requests belong to an owner (the hash of the client's token, or ``""`` without tokens):
  :meth:`WorkerPool.jobs` and :meth:`WorkerPool.cancel` see the owner's requests only.
* Each worker keeps its request folders in a scratch folder of its own, removed with the
  worker however it ends (and every one at :meth:`WorkerPool.close`).
* A worker that dies while running a request (a crash in a native library, ``os._exit``)
  gives a 500 answer naming its exit status.

Every killed or dead worker is replaced by a fresh, warmed-up one in the background.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import multiprocessing
import shutil
import signal
import tempfile
from dataclasses import dataclass, field

from tamp.tools.serve.errors import SERVICE_TIER, ErrorAnswer
from tamp.tools.serve.models import WorkerCounts
from tamp.tools.serve.settings import ServeSettings
from tamp.tools.serve.worker import Job, JobOutcome, Ready, worker_main

__all__ = ["WorkerPool", "PoolError"]

log = logging.getLogger(__name__)


class PoolError(Exception):
    """A request the pool could not answer with a worker's outcome; ``answer`` says why."""

    def __init__(self, answer: ErrorAnswer) -> None:
        super().__init__(answer.message)
        self.answer = answer


def _service(status: int, message: str) -> PoolError:
    return PoolError(ErrorAnswer(status, SERVICE_TIER, message))


@dataclass(eq=False)
class _Slot:
    """One worker process (mutable: the pool's own bookkeeping)."""

    process: multiprocessing.process.BaseProcess
    conn: object
    pid: int
    scratch: str
    job_id: str | None = None


@dataclass(eq=False)
class _Ticket:
    """A queued or running request."""

    job_id: str
    owner: str = ""
    cancel: asyncio.Event = field(default_factory=asyncio.Event)
    running: bool = False


def _exit_text(code: int | None) -> str:
    if code is None:
        return "exit status unknown"
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


async def _readable(conn) -> None:
    """Return when ``conn`` has data or is closed by the other end."""
    loop = asyncio.get_running_loop()
    ready = loop.create_future()
    fd = conn.fileno()

    def wake() -> None:
        if not ready.done():
            ready.set_result(None)

    loop.add_reader(fd, wake)
    try:
        await ready
    finally:
        loop.remove_reader(fd)


class WorkerPool:
    """Worker processes shared by the service's requests (see the module docstring).

    Use ``await pool.start()`` once in the event loop, ``await pool.run(job, ...)`` per
    request and ``await pool.close()`` at the end.
    """

    def __init__(self, settings: ServeSettings) -> None:
        self.settings = settings
        self._ctx = multiprocessing.get_context("spawn")
        self._idle: asyncio.Queue[_Slot] | None = None
        self._slots: set[_Slot] = set()
        self._tickets: dict[tuple[str, str], _Ticket] = {}
        self._scratch_root: str | None = None
        self._background: set[asyncio.Task] = set()
        self._starting = 0
        self._queued = 0
        self._restarts = 0
        self._closed = False

    # --- life cycle --------------------------------------------------------------------------
    async def start(self) -> None:
        """Start every worker and wait until each is warm (or failed to start)."""
        self._idle = asyncio.Queue()
        self._scratch_root = tempfile.mkdtemp(prefix="tamp-serve-")
        await asyncio.gather(*(self._spawn() for _ in range(self.settings.workers)))
        if not self._slots:
            raise RuntimeError("no worker process could be started (see the log above)")

    async def close(self) -> None:
        """Stop every worker (and every replacement being started)."""
        self._closed = True
        for task in list(self._background):
            task.cancel()
        for slot in list(self._slots):
            try:
                slot.conn.send(None)
            except OSError:
                pass
        for slot in list(self._slots):
            await asyncio.to_thread(slot.process.join, 2.0)
            if slot.process.is_alive():
                slot.process.kill()
                await asyncio.to_thread(slot.process.join, 2.0)
            slot.conn.close()
            shutil.rmtree(slot.scratch, ignore_errors=True)
        self._slots.clear()
        if self._scratch_root is not None:
            shutil.rmtree(self._scratch_root, ignore_errors=True)

    async def _spawn(self) -> None:
        """Start one worker and add it to the idle queue once it has warmed up."""
        self._starting += 1
        process = None
        scratch = tempfile.mkdtemp(prefix="worker-", dir=self._scratch_root)
        try:
            parent, child = self._ctx.Pipe(duplex=True)
            process = self._ctx.Process(
                target=worker_main,
                args=(child, self.settings.worker, scratch),
                name="tamp-serve-worker",
                daemon=True,
            )
            await asyncio.to_thread(process.start)
            child.close()
            try:
                await asyncio.wait_for(_readable(parent), self.settings.start_timeout_s)
                ready = await asyncio.to_thread(parent.recv)
            except (TimeoutError, EOFError, OSError):
                ready = None
            if not isinstance(ready, Ready):
                process.kill()
                await asyncio.to_thread(process.join, 5.0)
                parent.close()
                shutil.rmtree(scratch, ignore_errors=True)
                log.error("a worker process failed to start (%s)", _exit_text(process.exitcode))
                return
            slot = _Slot(process, parent, ready.pid, scratch)
            if self._closed:
                parent.send(None)
                return
            self._slots.add(slot)
            self._idle.put_nowait(slot)
            log.info("worker %d ready (warm-up %.1f s)", ready.pid, ready.warm_s)
        except asyncio.CancelledError:
            if process is not None and process.is_alive():
                process.kill()
            shutil.rmtree(scratch, ignore_errors=True)
            raise
        finally:
            self._starting -= 1

    def _retire(self, slot: _Slot) -> None:
        """Kill ``slot``'s worker (if alive) and start a replacement in the background."""
        if slot not in self._slots:
            return
        self._slots.discard(slot)
        if slot.process.is_alive():
            slot.process.kill()
        self._restarts += 1

        async def reap_and_replace() -> None:
            await asyncio.to_thread(slot.process.join, 5.0)
            slot.conn.close()
            shutil.rmtree(slot.scratch, ignore_errors=True)  # what the worker left behind
            if not self._closed:
                await self._spawn()

        task = asyncio.get_running_loop().create_task(reap_and_replace())
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    # --- status ------------------------------------------------------------------------------
    def counts(self) -> WorkerCounts:
        """Workers alive, busy, idle and starting."""
        alive = sum(1 for s in self._slots if s.process.is_alive())
        busy = sum(1 for s in self._slots if s.job_id is not None)
        return WorkerCounts(
            size=self.settings.workers,
            alive=alive,
            busy=busy,
            idle=self._idle.qsize() if self._idle is not None else 0,
            starting=self._starting,
            restarts=self._restarts,
        )

    @property
    def queued(self) -> int:
        """Requests waiting for a worker."""
        return self._queued

    @property
    def running(self) -> int:
        """Requests running on a worker."""
        return sum(1 for t in self._tickets.values() if t.running)

    def jobs(self, owner: str = "") -> list[str]:
        """Ids of ``owner``'s queued and running requests, oldest first."""
        return [job_id for o, job_id in self._tickets if o == owner]

    def cancel(self, job_id: str, owner: str = "") -> bool:
        """Cancel ``owner``'s queued or running request ``job_id`` (its worker is killed and
        replaced); False when ``owner`` has no such request."""
        ticket = self._tickets.get((owner, job_id))
        if ticket is None:
            return False
        ticket.cancel.set()
        return True

    # --- requests ----------------------------------------------------------------------------
    async def run(
        self,
        job: Job,
        time_limit_s: float | None = None,
        queue_timeout_s: float | None = None,
        owner: str = "",
    ) -> JobOutcome:
        """Run ``job`` on a free worker and return its outcome.

        Args:
            job: the request.
            time_limit_s: seconds it may run, at most the pool's ``time_limit_s``.
            queue_timeout_s: seconds it may wait for a worker, at most the pool's.
            owner: whose request it is (see the module docstring).

        Raises:
            PoolError: 503 no worker in time or the queue full, 504 time limit exceeded,
                409 cancelled or the job id in use, 500 the worker died.
        """
        s = self.settings
        limit = min(time_limit_s or math.inf, s.time_limit_s)
        wait = min(math.inf if queue_timeout_s is None else queue_timeout_s, s.queue_timeout_s)
        key = (owner, job.job_id)
        if key in self._tickets:
            raise PoolError(
                ErrorAnswer(409, "input", f"job_id {job.job_id!r} is already queued or running")
            )
        if self._queued >= s.max_queue:
            raise _service(
                503,
                f"the queue is full: {self._queued} requests wait for {s.workers} worker(s); "
                "try again later",
            )
        ticket = _Ticket(job.job_id, owner)
        self._tickets[key] = ticket
        job = dataclasses.replace(job, time_limit_s=None if math.isinf(limit) else limit)
        try:
            slot = await self._acquire(ticket, wait)
            return await self._run_on(slot, job, ticket, limit)
        finally:
            del self._tickets[key]

    async def _acquire(self, ticket: _Ticket, wait: float) -> _Slot:
        """A free, live worker within ``wait`` seconds (dead idle ones are replaced)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + wait
        while True:
            try:  # a free worker now (a queue timeout of 0 must still find it)
                slot = self._idle.get_nowait()
            except asyncio.QueueEmpty:
                pass
            else:
                if self._usable(slot):
                    return slot
                self._retire(slot)
                continue
            self._queued += 1
            getter = asyncio.ensure_future(self._idle.get())
            cancelled = asyncio.ensure_future(ticket.cancel.wait())
            try:
                await asyncio.wait(
                    {getter, cancelled},
                    timeout=max(0.0, deadline - loop.time()),
                    return_when=asyncio.FIRST_COMPLETED,
                )
            except BaseException:
                if getter.done() and not getter.cancelled():
                    self._release(getter.result())
                raise
            finally:
                self._queued -= 1
                cancelled.cancel()
                if not getter.done():
                    getter.cancel()
            slot = getter.result() if getter.done() and not getter.cancelled() else None
            if ticket.cancel.is_set():
                if slot is not None:
                    self._release(slot)
                raise _service(409, f"job {ticket.job_id} was cancelled while it waited")
            if slot is None:
                raise _service(
                    503,
                    f"no free worker within {wait:g} s: all {self.settings.workers} worker(s) "
                    "are busy; try again later",
                )
            if self._usable(slot):
                return slot
            self._retire(slot)  # it died while idle: wait for the next one

    def _release(self, slot: _Slot) -> None:
        """Give an unused ``slot`` back (or replace it when its worker is gone)."""
        if self._usable(slot):
            self._idle.put_nowait(slot)
        else:
            self._retire(slot)

    def _usable(self, slot: _Slot) -> bool:
        return slot in self._slots and slot.process.is_alive()

    async def _run_on(self, slot: _Slot, job: Job, ticket: _Ticket, limit: float) -> JobOutcome:
        ticket.running = True
        slot.job_id = job.job_id
        healthy = False
        try:
            try:
                await asyncio.to_thread(slot.conn.send, job)
            except OSError:
                pass  # the worker is gone: the pipe tells below
            readable = asyncio.ensure_future(_readable(slot.conn))
            cancelled = asyncio.ensure_future(ticket.cancel.wait())
            try:
                done, _ = await asyncio.wait(
                    {readable, cancelled},
                    timeout=None if math.isinf(limit) else limit + self.settings.stop_grace_s,
                    return_when=asyncio.FIRST_COMPLETED,
                )
            finally:
                readable.cancel()
                cancelled.cancel()
            if readable in done:
                try:
                    outcome = await asyncio.to_thread(slot.conn.recv)
                except (EOFError, OSError):
                    await asyncio.to_thread(slot.process.join, 5.0)
                    raise _service(
                        500,
                        f"the worker process {slot.pid} died while running the request "
                        f"({_exit_text(slot.process.exitcode)}); a new worker replaces it",
                    ) from None
                healthy = not outcome.retire
                if outcome.timed_out:
                    raise _service(
                        504,
                        f"time limit exceeded: the request ran longer than its limit of "
                        f"{limit:g} s and was stopped",
                    )
                return outcome
            if cancelled in done:
                raise _service(
                    409, f"job {job.job_id} was cancelled; its worker was stopped and replaced"
                )
            raise _service(
                504,
                f"time limit exceeded: the request ran longer than its limit of {limit:g} s; "
                "its worker was stopped and replaced",
            )
        finally:
            slot.job_id = None
            if healthy:
                self._idle.put_nowait(slot)
            else:
                self._retire(slot)
