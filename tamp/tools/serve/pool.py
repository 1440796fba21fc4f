"""The planning service's bounded pool of warm workers: :class:`WorkerPool`.

It runs ``settings.workers`` processes of :class:`tamp.tools.serve.worker.ServiceProgram` on the
shared runtime (:class:`tamp.tools.workers.pool.WarmPool`: spawn, warm-up, kill-and-replace,
scratch folders) and owns what is the service's: job ids and owners, the queue bound, and the
HTTP answers of what went wrong.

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
import math
from dataclasses import dataclass, field

from tamp.tools.serve.errors import SERVICE_TIER, ErrorAnswer
from tamp.tools.serve.models import WorkerCounts
from tamp.tools.serve.settings import ServeSettings
from tamp.tools.serve.worker import Job, JobOutcome, ServiceProgram
from tamp.tools.workers.pool import JobCancelled, NoFreeWorker, Overdue, WarmPool, WorkerDied
from tamp.tools.workers.process import WorkerProcess

__all__ = ["WorkerPool", "PoolError"]


class PoolError(Exception):
    """A request the pool could not answer with a worker's outcome; ``answer`` says why."""

    def __init__(self, answer: ErrorAnswer) -> None:
        super().__init__(answer.message)
        self.answer = answer


def _service(status: int, message: str) -> PoolError:
    return PoolError(ErrorAnswer(status, SERVICE_TIER, message))


@dataclass(eq=False)
class _Ticket:
    """A queued or running request."""

    job_id: str
    owner: str = ""
    cancel: asyncio.Event = field(default_factory=asyncio.Event)
    running: bool = False


class WorkerPool:
    """Worker processes shared by the service's requests (see the module docstring).

    Use ``await pool.start()`` once in the event loop, ``await pool.run(job, ...)`` per
    request and ``await pool.close()`` at the end.
    """

    def __init__(self, settings: ServeSettings) -> None:
        self.settings = settings
        self._warm = WarmPool(
            ServiceProgram(settings.worker),
            settings.workers,
            settings.start_timeout_s,
            memory_mib=settings.worker.memory_mib,
            name="tamp-serve-worker",
            scratch_prefix="tamp-serve-",
        )
        self._tickets: dict[tuple[str, str], _Ticket] = {}

    # --- life cycle --------------------------------------------------------------------------
    async def start(self) -> None:
        """Start every worker and wait until each is warm (or failed to start)."""
        await self._warm.start()

    async def close(self) -> None:
        """Stop every worker (and every replacement being started)."""
        await self._warm.close()

    # --- status ------------------------------------------------------------------------------
    def counts(self) -> WorkerCounts:
        """Workers alive, busy, idle and starting."""
        w = self._warm
        return WorkerCounts(
            size=self.settings.workers,
            alive=w.alive,
            busy=w.busy,
            idle=w.idle,
            starting=w.starting,
            restarts=w.restarts,
        )

    @property
    def queued(self) -> int:
        """Requests waiting for a worker."""
        return self._warm.queued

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
        if self.queued >= s.max_queue:
            raise _service(
                503,
                f"the queue is full: {self.queued} requests wait for {s.workers} worker(s); "
                "try again later",
            )
        ticket = _Ticket(job.job_id, owner)
        self._tickets[key] = ticket
        job = dataclasses.replace(job, time_limit_s=None if math.isinf(limit) else limit)
        try:
            try:
                worker = await self._warm.acquire(wait, ticket.cancel)
            except JobCancelled:
                raise _service(409, f"job {ticket.job_id} was cancelled while it waited") from None
            except NoFreeWorker:
                raise _service(
                    503,
                    f"no free worker within {wait:g} s: all {s.workers} worker(s) "
                    "are busy; try again later",
                ) from None
            ticket.running = True
            return await self._run_on(worker, job, ticket, limit)
        finally:
            del self._tickets[key]

    async def _run_on(
        self, worker: WorkerProcess, job: Job, ticket: _Ticket, limit: float
    ) -> JobOutcome:
        deadline = math.inf if math.isinf(limit) else limit + self.settings.stop_grace_s
        try:
            outcome = await self._warm.run_on(worker, job, job.job_id, deadline, ticket.cancel)
        except WorkerDied as exc:
            raise _service(
                500,
                f"the worker process {exc.pid} died while running the request "
                f"({exc.how}); a new worker replaces it",
            ) from None
        except JobCancelled:
            raise _service(
                409, f"job {job.job_id} was cancelled; its worker was stopped and replaced"
            ) from None
        except Overdue:
            raise _service(
                504,
                f"time limit exceeded: the request ran longer than its limit of {limit:g} s; "
                "its worker was stopped and replaced",
            ) from None
        if outcome.timed_out:
            raise _service(
                504,
                f"time limit exceeded: the request ran longer than its limit of "
                f"{limit:g} s and was stopped",
            )
        return outcome
