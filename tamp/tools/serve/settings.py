"""Settings of one planning service (``tamp serve`` options), fixed at its start."""

from __future__ import annotations

from dataclasses import dataclass, field

from tamp.tools.serve.worker import WorkerSettings

__all__ = ["ServeSettings", "DEFAULT_MAX_BODY"]

#: Largest request body, bytes, by default (a plan for ``POST /validate`` holds its meshes).
DEFAULT_MAX_BODY = 32 * 1024 * 1024


@dataclass(frozen=True)
class ServeSettings:
    """How the service runs.

    Attributes:
        workers: worker processes (each runs one request at a time).
        time_limit_s: seconds a request may run (a request may ask for less); then its worker
            stops it and the answer is 504.
        stop_grace_s: seconds a worker may take past a time limit to stop its request; then it
            is killed and replaced.
        queue_timeout_s: seconds a request may wait for a free worker; then 503.
        max_queue: requests that may wait at once; one more is answered 503 at once.
        max_body: largest request body, bytes; a larger one is answered 413.
        start_timeout_s: seconds a worker may take to warm up.
        worker: the result cache, the data roots, the limits, the memory cap and the
            test-fault switch, shared by every worker.
        tokens: the bearer tokens a request must carry one of (empty: none needed).
        allowed_hosts: the names a request's ``Host`` header may give (empty: any).
        any_ip_host: also accept any IP address in the ``Host`` header.
        cors_origins: the origins allowed to call the service from a browser (empty: none).
        header_timeout_s: seconds a connection may take to send a request's headers.
        body_timeout_s: seconds a request may take to send its body; then 408.
        max_connections: open connections at once; one more is answered 503.
    """

    workers: int = 2
    time_limit_s: float = 300.0
    stop_grace_s: float = 5.0
    queue_timeout_s: float = 60.0
    max_queue: int = 64
    max_body: int = DEFAULT_MAX_BODY
    start_timeout_s: float = 300.0
    worker: WorkerSettings = field(default_factory=WorkerSettings)
    tokens: tuple[str, ...] = ()
    allowed_hosts: tuple[str, ...] = ()
    any_ip_host: bool = False
    cors_origins: tuple[str, ...] = ()
    header_timeout_s: float = 10.0
    body_timeout_s: float = 30.0
    max_connections: int = 256
