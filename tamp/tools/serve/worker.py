"""A worker process of the planning service: :class:`ServiceProgram`, the :class:`Job` it
receives and the :class:`JobOutcome` it sends back.

A worker runs on the shared runtime (:mod:`tamp.tools.workers`: started by
:class:`tamp.tools.serve.pool.WorkerPool`, spawn context, warmed up by
:func:`tamp.tools.workers.warm.warm_up`). For every :class:`Job` it receives it sends back one
:class:`JobOutcome` (:func:`tamp.tools.serve.jobs.run_job`): the answer as JSON bytes, or the
tier and one-line message of the :class:`~lowlevel.errors.ReorientError` that stopped it
(exceptions are not pickled: their constructors may not allow it), or the type and message of
an unexpected exception. A job carries its time limit: the worker stops it itself when the
limit passes and goes on with fresh memory; the pool kills the worker only when it does not
answer soon after (stuck in native code), or when the request is cancelled, and starts another.

The address space of a worker is capped (:attr:`WorkerSettings.memory_mib`; a request that
runs out of it is answered 413 and the worker replaced). Between requests a worker keeps
parsed problems, built worlds and validation reports (:class:`tamp.tools.serve.warm.WarmState`,
handed to :func:`tamp.core.solve.solve_task` as its ``memory``) unless
:attr:`WorkerSettings.memory` is off; the plans are the same either way.

This module stays light: a worker imports it to unpickle its program, before it caps its
memory; the planners load in :meth:`ServiceProgram.warm_up`, under the cap.
"""

from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from tamp.tools.serve.limits import Limits
from tamp.tools.serve.models import ServiceRequest
from tamp.tools.workers.warm import warm_up

if TYPE_CHECKING:
    from tamp.tools.serve.jobs import JobRunner

__all__ = ["WorkerSettings", "JobKind", "Job", "JobOutcome", "ServiceProgram"]

#: What a job does: a planning request, or (test faults only) a crash or a sleep.
JobKind = Literal["solve", "reorient", "validate", "crash", "sleep"]


@dataclass(frozen=True)
class WorkerSettings:
    """What every worker shares: the result cache (``cache_dir`` None: the default folder;
    ``use_cache`` False: neither read nor written), whether it keeps parsed problems, worlds
    and validation reports between requests (``memory``, :mod:`tamp.tools.serve.warm`), whether
    test faults are allowed, the operator's ``data_roots`` (the folders besides the shipped
    files whose files requests may name) and the cap on a worker's address space
    (``memory_mib``, MiB; None: no cap), and the request limits."""

    cache_dir: str | None = None
    use_cache: bool = True
    memory: bool = True
    allow_test_faults: bool = False
    data_roots: tuple[str, ...] = ()
    memory_mib: int | None = None
    limits: Limits = field(default_factory=Limits)


@dataclass(frozen=True)
class Job:
    """One request for a worker: its id, kind, validated request model and the seconds it may
    run (None: no limit; past it the worker stops the request itself and answers
    ``timed_out``)."""

    job_id: str
    kind: JobKind
    request: ServiceRequest
    time_limit_s: float | None = None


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
        status: the HTTP status the error asks for (403 a file outside the published ones,
            404, 413, 422...), None for the default of its tier.
        timed_out: the request ran past its time limit and was stopped by the worker.
        retire: the worker should be replaced (it ran out of memory).
    """

    job_id: str
    body: bytes | None = None
    tier: str | None = None
    message: str | None = None
    bug: bool = False
    status: int | None = None
    timed_out: bool = False
    retire: bool = False


class ServiceProgram:
    """What a service worker runs (:class:`tamp.tools.workers.protocol.WorkerProgram`): it
    warms up, then answers every :class:`Job` with a :class:`JobOutcome`
    (:class:`tamp.tools.serve.jobs.JobRunner`), with fresh memory after a request stopped
    midway."""

    def __init__(self, settings: WorkerSettings) -> None:
        self.settings = settings
        self._runner: JobRunner | None = None

    def warm_up(self) -> float | None:
        """Warm up (:func:`tamp.tools.workers.warm.warm_up`); None (with the reason on stderr)
        when the worker's memory cap is too small for it."""
        settings = self.settings
        warnings.filterwarnings("once", category=UserWarning)
        try:
            warm_s = warm_up()
            # heavy: the planners, by the job code (a worker imports this module before capping its memory)
            from tamp.tools.serve.jobs import JobRunner
        except (MemoryError, ImportError, OSError) as exc:
            if settings.memory_mib is None:
                raise
            detail = " ".join(f"{type(exc).__name__}: {exc}".split())[:200]
            print(
                f"tamp serve: a worker cannot warm up within --worker-memory {settings.memory_mib} "
                "MiB of address space (native libraries map more on machines with many cores): "
                f"raise it, or give 0 for no cap ({detail})",
                file=sys.stderr,
                flush=True,
            )
            return None
        self._runner = JobRunner(settings)
        return warm_s

    def run(self, job: Job) -> JobOutcome:
        """The outcome of ``job`` (never raises for the job's own error)."""
        assert self._runner is not None, "a job runs once the worker has warmed up"
        return self._runner.run(job)
