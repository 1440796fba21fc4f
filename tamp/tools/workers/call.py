"""A worker program that calls a module-level function per job: :class:`CallProgram`.

A job is a :class:`Call` (the function, sent by reference, and its argument); its outcome a
:class:`CallResult`: the function's value, or the exception it raised as one line
(:func:`error_text`; an exception is the job's result, not a reason to retry it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["Call", "CallResult", "CallProgram", "error_text"]


def error_text(exc: BaseException) -> str:
    """``"<Type>: <message>"`` on one line (the type alone without a message)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass(frozen=True)
class Call:
    """A job: ``fn(item)`` (``fn`` a module-level function, ``item`` picklable)."""

    fn: Callable[[Any], Any]
    item: Any


@dataclass(frozen=True)
class CallResult:
    """What a :class:`Call` gave: ``value``, or ``error`` (:func:`error_text`) when it raised."""

    value: Any = None
    error: str | None = None


@dataclass(frozen=True)
class CallProgram:
    """Runs :class:`Call` jobs; ``initializer`` (a module-level function, or None) runs once per
    worker before its first job (e.g. :func:`tamp.tools.workers.warm.warm_up`)."""

    initializer: Callable[[], object] | None = None

    def warm_up(self) -> float:
        """Run the initializer; the seconds it took."""
        t0 = time.perf_counter()
        if self.initializer is not None:
            self.initializer()
        return time.perf_counter() - t0

    def run(self, job: Call) -> CallResult:
        """``job.fn(job.item)``'s value, or the exception it raised as text."""
        try:
            return CallResult(value=job.fn(job.item))
        except Exception as exc:  # the function raised: the job's result
            return CallResult(error=error_text(exc))
