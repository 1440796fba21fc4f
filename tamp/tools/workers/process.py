"""One worker process seen from its parent: :class:`WorkerProcess`.

It is made with a pipe and a :class:`~tamp.tools.workers.protocol.WorkerProgram`
(:meth:`WorkerProcess.create`, spawn context: the parent may have imported native libraries
that do not survive a fork), started, and waited for until warm (its
:class:`~tamp.tools.workers.protocol.Ready`, from plain code or from an event loop). It is
stopped politely (``None`` down the pipe, then a kill after a grace period) or killed, and
reaped: its pipe closed and its scratch folder removed, whatever it left there.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import signal
from dataclasses import dataclass
from typing import Any

from tamp.tools.workers.protocol import Ready, WorkerProgram, worker_main
from tamp.tools.workers.scratch import remove

__all__ = ["WorkerProcess", "exit_text", "readable", "spawn_context"]


def spawn_context() -> multiprocessing.context.SpawnContext:
    """The ``spawn`` start method's context."""
    return multiprocessing.get_context("spawn")


def exit_text(code: int | None) -> str:
    """A process's exit code in words (``exit status 3``, ``killed by signal SIGKILL``)."""
    if code is None:
        return "exit status unknown"
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


async def readable(conn: Any) -> None:
    """Return when ``conn`` has data or is closed by the other end (never blocks the loop)."""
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


@dataclass(eq=False)
class WorkerProcess:
    """A worker process, its end of the pipe and its scratch folder (mutable: the owner's
    bookkeeping: ``pid`` once warm, ``job_id`` of the job it runs)."""

    process: multiprocessing.process.BaseProcess
    conn: Any
    scratch: str
    child_conn: Any = None
    pid: int = 0
    job_id: str | None = None

    @classmethod
    def create(
        cls,
        program: WorkerProgram,
        scratch: str,
        memory_mib: int | None = None,
        name: str = "tamp-worker",
    ) -> WorkerProcess:
        """A worker (not started yet) running ``program`` with its job folders in ``scratch``
        and its address space capped at ``memory_mib`` MiB (None: no cap)."""
        ctx = spawn_context()
        parent, child = ctx.Pipe(duplex=True)
        process = ctx.Process(
            target=worker_main,
            args=(child, program, scratch, memory_mib),
            name=name,
            daemon=True,
        )
        return cls(process, parent, scratch, child_conn=child)

    def start(self) -> None:
        """Start the process (blocking: run it in a thread from an event loop)."""
        self.process.start()
        self.child_conn.close()
        self.child_conn = None

    @property
    def alive(self) -> bool:
        """Whether the process runs."""
        return self.process.is_alive()

    @property
    def exit_text(self) -> str:
        """How the process ended, in words (:func:`exit_text`)."""
        return exit_text(self.process.exitcode)

    def _take_ready(self, message: object) -> Ready | None:
        if not isinstance(message, Ready):
            return None
        self.pid = message.pid
        return message

    def wait_ready(self, timeout: float | None = None) -> Ready | None:
        """The worker's :class:`Ready` within ``timeout`` seconds (None: no limit); None when
        it ends or sends anything else first, or the time passes."""
        try:
            if not self.conn.poll(timeout):
                return None
            return self._take_ready(self.conn.recv())
        except (EOFError, OSError):
            return None

    async def wait_ready_async(self, timeout: float) -> Ready | None:
        """:meth:`wait_ready` from an event loop (the loop is never blocked)."""
        try:
            await asyncio.wait_for(readable(self.conn), timeout)
            return self._take_ready(await asyncio.to_thread(self.conn.recv))
        except (TimeoutError, EOFError, OSError):
            return None

    def ask_to_stop(self) -> None:
        """Tell the worker to stop after its job (``None`` down the pipe)."""
        try:
            self.conn.send(None)
        except OSError:
            pass

    def kill(self) -> None:
        """Kill the process if it runs."""
        if self.process.is_alive():
            self.process.kill()

    def reap(self, timeout: float = 5.0) -> None:
        """Wait up to ``timeout`` s for the process to end, close the pipe and remove the
        scratch folder (what the worker left behind)."""
        self.process.join(timeout)
        self.conn.close()
        remove(self.scratch)

    def finish(self, grace_s: float = 2.0) -> None:
        """After :meth:`ask_to_stop`: wait ``grace_s`` s, kill the process if it still runs,
        then :meth:`reap` it."""
        self.process.join(grace_s)
        if self.process.is_alive():
            self.process.kill()
        self.reap(grace_s)
