"""Where batch work runs: this machine's cores, or a Ray cluster, behind one small interface.

An :class:`Executor` maps a picklable module-level function over a list of items in worker
processes and yields a :class:`Done` for each item as it finishes (in finishing order). Worker
processes live as long as the executor, so a worker keeps its imports and loaded models warm
from one item to the next. When a worker process dies (killed, out of memory, a crash in a
native library) the item it was running is run again, at most ``max_retries`` times; after that
its :class:`Done` carries the reason instead of a value. An exception raised by the function is
not retried (it is the item's result: the function should catch what it expects).

* :class:`LocalExecutor`: ``n_workers`` warm processes of the shared runtime
  (:class:`tamp.tools.workers.group.WorkerGroup`, spawn context) running
  :class:`~tamp.tools.workers.call.CallProgram`. A dead worker is replaced by a fresh one and
  only the item it was running is charged a retry; the others go on.
* :class:`RayExecutor`: Ray tasks (one CPU each, ``max_retries``), on the cluster at
  ``address`` (``"auto"``, ``"ray://host:10001"``, or ``"local"`` for a new local instance
  with ``num_cpus`` CPUs), or on the Ray instance this process already started. Ray is
  imported only here and is an optional dependency (``pip install 'reorient-tamp[distributed]'``).
"""

from __future__ import annotations

import logging
import os
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lowlevel.errors import InputError
from tamp.tools.workers.call import Call, CallProgram, error_text
from tamp.tools.workers.group import Died, WorkerGroup

__all__ = ["Done", "Executor", "LocalExecutor", "RayExecutor", "available_cores", "RAY_HINT"]

#: How to install the optional Ray executor.
RAY_HINT = "pip install 'reorient-tamp[distributed]'"


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Done:
    """One finished item.

    Attributes:
        index: the item's position in the sequence given to :meth:`Executor.map`.
        value: what the function returned (None when ``error`` is set).
        error: why there is no value: the worker process died on every attempt, or the
            function raised (``"<Type>: <message>"``); None on success.
        crashes: how many worker processes died running this item (known to
            :class:`LocalExecutor`; None for :class:`RayExecutor`, which retries by itself).
    """

    index: int
    value: Any = None
    error: str | None = None
    crashes: int | None = 0


class Executor(ABC):
    """Runs a function over items in worker processes (see the module docstring).

    Attributes:
        workers: how many items run at the same time.
        max_retries: runs of an item again after its worker process died.
    """

    workers: int
    max_retries: int

    @property
    @abstractmethod
    def description(self) -> str:
        """One line: what runs the work, e.g. ``local, 2 workers``."""

    @abstractmethod
    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Done]:
        """Run ``fn(item)`` for every item; yield a :class:`Done` per item as it finishes.

        ``fn`` must be a module-level function (it is sent to the workers by reference) and
        the items picklable.
        """

    @abstractmethod
    def close(self) -> None:
        """Stop the worker processes (and what the executor started)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LocalExecutor(Executor):
    """Worker processes on this machine.

    Args:
        n_workers: processes (default: the available cores).
        max_retries: runs of an item again after its worker process died (>= 0).
        initializer: optional module-level function each worker process runs once (e.g.
            imports that keep the worker warm).
    """

    def __init__(
        self,
        n_workers: int | None = None,
        max_retries: int = 2,
        initializer: Callable[[], object] | None = None,
    ) -> None:
        n = available_cores() if n_workers is None else n_workers
        if not isinstance(n, int) or n < 1:
            raise InputError(f"--local: the number of workers must be at least 1, got {n}")
        if not isinstance(max_retries, int) or max_retries < 0:
            raise InputError(f"--retries must be 0 or more, got {max_retries}")
        self.workers = n
        self.max_retries = max_retries
        self._initializer = initializer
        self._group: WorkerGroup[int] | None = None

    @property
    def description(self) -> str:
        return f"local, {self.workers} worker{'s' if self.workers != 1 else ''}"

    def _get_group(self) -> WorkerGroup[int]:
        if self._group is None:
            self._group = WorkerGroup(
                CallProgram(self._initializer),
                self.workers,
                name="tamp-batch-worker",
                scratch_prefix="tamp-batch-",
            )
            self._group.start()
        return self._group

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Done]:
        group = self._get_group()
        queue: deque[int] = deque(range(len(items)))
        crashes: dict[int, int] = {}
        try:
            while queue or group.running:
                while queue and group.free:
                    i = queue.popleft()
                    group.submit(Call(fn, items[i]), i)
                for i, result in group.wait():
                    if isinstance(result, Died):
                        crashes[i] = crashes.get(i, 0) + 1
                        if crashes[i] > self.max_retries:
                            yield Done(
                                i,
                                error=f"the worker process died on each of {crashes[i]} "
                                f"attempts ({self.max_retries} "
                                f"retr{'y' if self.max_retries == 1 else 'ies'})",
                                crashes=crashes[i],
                            )
                        else:
                            queue.appendleft(i)
                    elif result.error is not None:
                        yield Done(i, error=result.error, crashes=crashes.get(i, 0))
                    else:
                        yield Done(i, value=result.value, crashes=crashes.get(i, 0))
        finally:
            group.abandon()  # items still running when the caller stopped early

    def close(self) -> None:
        if self._group is not None:
            self._group.close()
            self._group = None


class RayExecutor(Executor):
    """Ray tasks on a cluster.

    Args:
        address: ``None`` (the Ray instance this process already started, else a new local
            one), ``"auto"`` (the running cluster), ``"ray://host:port"`` (Ray client) or
            ``"local"`` (a new local instance, even if one runs).
        num_cpus: CPUs of a new local instance (None: all); ignored when connecting.
        max_retries: runs of a task again after its worker process died (Ray's
            ``max_retries``).

    Raises:
        InputError: Ray is not installed, or the cluster cannot be reached.
    """

    def __init__(
        self, address: str | None = None, num_cpus: int | None = None, max_retries: int = 2
    ) -> None:
        try:
            import ray  # optional: Ray is an extra, needed by this executor only
        except ImportError:
            raise InputError(f"the Ray executor needs Ray: {RAY_HINT}") from None
        if not isinstance(max_retries, int) or max_retries < 0:
            raise InputError(f"--retries must be 0 or more, got {max_retries}")
        if num_cpus is not None and (not isinstance(num_cpus, int) or num_cpus < 1):
            raise InputError(f"--num-cpus must be at least 1, got {num_cpus}")
        self._ray = ray
        self.max_retries = max_retries
        self._owned = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "logging_level": logging.WARNING,
                "log_to_driver": False,
            }
            local = address in (None, "local")
            if local and num_cpus is not None:
                kwargs["num_cpus"] = num_cpus
            if local:  # the workers import this package as the driver does
                path = os.pathsep.join(p for p in (os.environ.get("PYTHONPATH"), _root()) if p)
                kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": path}}
            try:
                ray.init(address=address, **kwargs)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise InputError(
                    f"--address {address}: cannot start or reach Ray ({exc})"
                ) from None
            self._owned = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._address = address

    @property
    def description(self) -> str:
        where = "local instance" if self._address in (None, "local") else self._address
        return f"Ray ({where}), {self.workers} CPU{'s' if self.workers != 1 else ''}"

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Done]:
        ray = self._ray
        from ray.exceptions import RayTaskError  # optional: Ray is an extra (see __init__)

        remote = ray.remote(num_cpus=1, max_retries=self.max_retries, retry_exceptions=False)(fn)
        refs = {remote.remote(item): i for i, item in enumerate(items)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                i = refs[ref]
                try:
                    value = ray.get(ref)
                except RayTaskError as exc:  # the function raised
                    cause = exc.cause if exc.cause is not None else exc
                    yield Done(i, error=error_text(cause), crashes=None)
                    continue
                except Exception as exc:  # the worker died on every attempt, or Ray failed
                    yield Done(
                        i,
                        error=f"the worker process died on each of {self.max_retries + 1} "
                        f"attempts ({type(exc).__name__})",
                        crashes=None,
                    )
                    continue
                yield Done(i, value=value, crashes=None)

    def close(self) -> None:
        if self._owned:
            self._ray.shutdown()
            self._owned = False


def _root() -> str:
    """The folder holding this package (for a local Ray instance's workers)."""
    return str(Path(__file__).resolve().parents[3])
