"""Many solves at once: ``tamp batch`` and ``tamp precompute``.

* :mod:`tamp.tools.batch.spec`: batch specs (TOML) expanded into :class:`~tamp.tools.batch.spec.BatchTask`;
* :mod:`tamp.tools.batch.executor`: where the work runs:
  :class:`~tamp.tools.batch.executor.LocalExecutor` (this machine's cores: warm workers of the
  shared runtime, :mod:`tamp.tools.workers`) or :class:`~tamp.tools.batch.executor.RayExecutor`
  (a Ray cluster);
* :mod:`tamp.tools.batch.worker`: what one worker does for one task (solve, or fill the cache);
* :mod:`tamp.tools.batch.runner`: the resumable batch run writing plans and ``summary.jsonl``;
* :mod:`tamp.tools.batch.precompute`: filling the persistent result cache ahead of the solves.

Nothing here is imported by ``tamp --help``; Ray is imported only by the Ray executor.
"""

__all__: list[str] = []
