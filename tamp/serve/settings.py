"""Settings of one planning service (``tamp serve`` options), fixed at its start."""

from __future__ import annotations

from dataclasses import dataclass, field

from tamp.serve.worker import WorkerSettings

__all__ = ["ServeSettings", "DEFAULT_MAX_BODY"]

#: Largest request body, bytes, by default (a plan for ``POST /validate`` holds its meshes).
DEFAULT_MAX_BODY = 32 * 1024 * 1024


@dataclass(frozen=True)
class ServeSettings:
    """How the service runs.

    Attributes:
        workers: worker processes (each runs one request at a time).
        time_limit_s: seconds a request may run (a request may ask for less); then its worker
            is stopped and replaced and the answer is 504.
        queue_timeout_s: seconds a request may wait for a free worker; then 503.
        max_queue: requests that may wait at once; one more is answered 503 at once.
        max_body: largest request body, bytes; a larger one is answered 413.
        start_timeout_s: seconds a worker may take to warm up.
        worker: the result cache and the test-fault switch, shared by every worker.
    """

    workers: int = 2
    time_limit_s: float = 300.0
    queue_timeout_s: float = 60.0
    max_queue: int = 64
    max_body: int = DEFAULT_MAX_BODY
    start_timeout_s: float = 300.0
    worker: WorkerSettings = field(default_factory=WorkerSettings)
