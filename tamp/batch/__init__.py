"""Many solves at once: ``tamp batch`` and ``tamp precompute``.

* :mod:`tamp.batch.spec`: batch specs (TOML) expanded into :class:`~tamp.batch.spec.BatchTask`;
* :mod:`tamp.batch.executor`: where the work runs: :class:`~tamp.batch.executor.LocalExecutor`
  (this machine's cores) or :class:`~tamp.batch.executor.RayExecutor` (a Ray cluster);
* :mod:`tamp.batch.worker`: what one worker does for one task (solve, or fill the cache);
* :mod:`tamp.batch.runner`: the resumable batch run writing plans and ``summary.jsonl``;
* :mod:`tamp.batch.precompute`: filling the persistent result cache ahead of the solves.

Nothing here is imported by ``tamp --help``; Ray is imported only by the Ray executor.
"""

__all__: list[str] = []
