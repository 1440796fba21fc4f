"""Portable file references in plans: a catalogue name or a mesh file (:func:`is_mesh_file`),
stored as a package URL into the example-robot-data share folder or a path relative to the plan's
folder (:func:`portable_reference`) and resolved back (:func:`resolve_reference`, through
:mod:`tamp.formats.paths`)."""

from __future__ import annotations

import os
from pathlib import Path

from tamp.formats.paths import ERD_PACKAGE as _ERD
from tamp.formats.paths import PACKAGE_SCHEME as _PACKAGE
from tamp.formats.paths import example_robot_data_share, package_of
from tamp.formats.paths import resolve_reference as _resolve

__all__ = ["MESH_SUFFIXES", "is_mesh_file", "portable_reference", "resolve_reference"]

#: File suffixes that make a mesh reference a file (anything else is a catalogue name).
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb")


def is_mesh_file(ref: str) -> bool:
    """Whether a mesh reference names a file (by its suffix) rather than a catalogue entry."""
    return ref.lower().endswith(MESH_SUFFIXES)


def portable_reference(path: str | os.PathLike, base_dir: str | os.PathLike | None) -> str:
    """How a plan stores the file ``path``: a package URL when it lies in the
    example-robot-data share folder or in a ROS package found on ``ROS_PACKAGE_PATH`` /
    ``AMENT_PREFIX_PATH`` (:func:`tamp.formats.paths.package_of`), else a path relative to
    ``base_dir`` (the plan's folder), or the absolute path when ``base_dir`` is None."""
    p = Path(path)
    if str(path).startswith(_PACKAGE):
        return str(path)
    p = p.resolve()
    share = example_robot_data_share()
    if share is not None and p.is_relative_to(share):
        return f"{_PACKAGE}{_ERD}/{p.relative_to(share).as_posix()}"
    package = package_of(p)
    if package is not None:
        name, folder = package
        return f"{_PACKAGE}{name}/{p.relative_to(folder).as_posix()}"
    if base_dir is None:
        return str(p)
    return Path(os.path.relpath(p, Path(base_dir).resolve())).as_posix()


def resolve_reference(
    ref: str, base_dir: str | os.PathLike | None, field: str = "file reference"
) -> Path:
    """The file a plan reference names: a package URL, or a path relative to ``base_dir``
    (:func:`tamp.formats.paths.resolve_reference`, the one resolver of the CLI, the service and plan
    files: checked against the process's file access, none in the CLI).

    Raises:
        InputError: an unknown package, example-robot-data not installed, a package URL that
            leaves its package, or (:class:`~tamp.formats.paths.AccessDenied`) a file outside the
            service's roots.
    """
    return _resolve(ref, base_dir, field=field)
