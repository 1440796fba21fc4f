"""Scratch folders: one root per pool, one folder per worker in it, jobs' folders in that.

The parent makes the folders (:func:`make_root`, :func:`make_worker_folder`) and removes a
worker's folder with the worker however it ends, and the root when the pool closes
(:func:`remove`); a worker process learns its folder once at start (:func:`set_scratch_dir`)
and makes its jobs' temporary folders in it (:func:`scratch_dir`, None outside a worker: the
system's temporary folder).
"""

from __future__ import annotations

import shutil
import tempfile

__all__ = ["make_root", "make_worker_folder", "remove", "scratch_dir", "set_scratch_dir"]

_SCRATCH: str | None = None


def make_root(prefix: str) -> str:
    """A new root folder for a pool's workers (in the system's temporary folder)."""
    return tempfile.mkdtemp(prefix=prefix)


def make_worker_folder(root: str | None) -> str:
    """A new folder for one worker, in ``root`` (None: the system's temporary folder)."""
    return tempfile.mkdtemp(prefix="worker-", dir=root)


def remove(folder: str | None) -> None:
    """Remove ``folder`` and what it holds (nothing when None or gone)."""
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


def set_scratch_dir(folder: str | None) -> None:
    """Set this worker process's scratch folder (once, at its start)."""
    global _SCRATCH
    _SCRATCH = folder


def scratch_dir() -> str | None:
    """The folder of this worker's job folders (the parent removes it with the worker); None
    outside a worker of this runtime."""
    return _SCRATCH
