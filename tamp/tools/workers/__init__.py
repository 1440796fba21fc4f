"""The warm-worker runtime shared by ``tamp serve`` and ``tamp batch`` / ``tamp precompute``.

Worker processes are started with ``spawn`` (the parent may have imported native libraries that
do not survive a fork), warm up once (the tiers imported, the default robot loaded), then run
one job at a time over a pipe until told to stop; a crashed, timed-out or cancelled worker is
killed, its scratch folder removed, and a fresh warm one started in its place.

* :mod:`~tamp.tools.workers.protocol`: the job protocol (:class:`~tamp.tools.workers.protocol.Ready`,
  :class:`~tamp.tools.workers.protocol.WorkerProgram`) and the worker process's main loop;
* :mod:`~tamp.tools.workers.process`: one worker process seen from its parent (start, wait until
  warm, stop, kill, reap);
* :mod:`~tamp.tools.workers.pool`: a bounded pool of warm workers for an asyncio event loop
  (waiting with a deadline, cancelling, kill-and-replace) — the planning service's;
* :mod:`~tamp.tools.workers.group`: warm workers driven from plain code (submit, wait for the
  next answers, a dead worker replaced) — the local batch executor's;
* :mod:`~tamp.tools.workers.call`: a program that calls a module-level function per job;
* :mod:`~tamp.tools.workers.limits`: a job's time limit (a timer signal) and a worker's memory cap;
* :mod:`~tamp.tools.workers.scratch`: the scratch folders of workers and their jobs;
* :mod:`~tamp.tools.workers.warm`: warming a worker up (the tiers and the default robot).

Nothing here is imported by ``tamp --help``.
"""

__all__: list[str] = []
