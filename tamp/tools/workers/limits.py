"""Resource limits of a worker process: a job's time limit and the cap on its address space.

* :func:`time_limit`: raises :class:`JobTimeout` in the block once its seconds pass (a timer
  signal, so the job stops in Python code; a worker stuck in native code is killed by its
  parent instead);
* :func:`native_sleep`: sleeps with that signal blocked, as a long call into native code does
  (for tests of the parent's kill);
* :func:`cap_memory`: caps the process's address space (``RLIMIT_AS``).
"""

from __future__ import annotations

import contextlib
import math
import resource
import signal
import time
from collections.abc import Iterator

__all__ = ["JobTimeout", "time_limit", "native_sleep", "cap_memory"]


class JobTimeout(BaseException):
    """Raised in a worker's job when its time limit passes (a ``BaseException``, so that the
    planners' ``except Exception`` clauses let it through)."""


def _on_alarm(_signum: int, _frame: object) -> None:
    raise JobTimeout()


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`JobTimeout` in the block after ``seconds`` (None: never)."""
    if seconds is None or not math.isfinite(seconds):
        yield
        return
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, max(seconds, 1e-3))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def native_sleep(seconds: float) -> None:
    """Sleep with the time-limit signal blocked, as a long call into native code does."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    try:
        time.sleep(seconds)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGALRM})


def cap_memory(mib: int | None) -> None:
    """Cap this process's address space at ``mib`` MiB (None: no cap)."""
    if mib is None:
        return
    limit = mib * 1024 * 1024
    _soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
