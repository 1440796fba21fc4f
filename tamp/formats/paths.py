"""The one resolver of file references: the CLI, the planning service and plan files.

A reference is a package URL (``package://NAME/path``), an absolute path or a path relative to
a base folder (the scene's or the plan's folder). A package is found as ROS tools find it
(:func:`find_package`): ``example-robot-data`` is the installed example-robot-data share folder
(``package://example-robot-data/robots/panda_description/meshes/link0.stl``); any other name is
a folder of that name holding a ``package.xml`` under a ``ROS_PACKAGE_PATH`` entry (ROS 1), or
``share/NAME`` under an ``AMENT_PREFIX_PATH`` prefix (ROS 2). :func:`resolve_reference`
turns one into a normalised path; a package URL that leaves its package
(``package://example-robot-data/../../etc/passwd``) is refused everywhere.

Where files may be read is a :class:`FileAccess`: the CLI has none (it reads any local file the
user names); the planning service's workers run under one (:func:`restricted`) that allows only
the files the service publishes (the catalogue, the shipped robots and domains, the operator's
``--data-root`` folders, the request's own uploaded files). A path is allowed when, normalised
and with every symlink followed, it lies inside one of the roots; else :class:`AccessDenied`
names the field, never the file (and whether the file exists is not looked at first, so the
answer tells nothing about files outside the roots).

This module depends on :mod:`lowlevel.errors` only: the validator and the physics check
resolve through it as the planners do.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from lowlevel.errors import InputError

__all__ = [
    "PACKAGE_SCHEME",
    "ERD_PACKAGE",
    "AccessDenied",
    "FileAccess",
    "example_robot_data_share",
    "find_package",
    "package_root",
    "package_resolver",
    "package_of",
    "resolve_package_url",
    "resolve_reference",
    "check_access",
    "restricted",
    "active_access",
]

#: The scheme of package URLs.
PACKAGE_SCHEME = "package://"
#: The package of the installed example-robot-data share folder (the shipped robots).
ERD_PACKAGE = "example-robot-data"
#: How deep below a ``ROS_PACKAGE_PATH`` entry a package folder is looked for.
ROS_SEARCH_DEPTH = 3


class AccessDenied(InputError):
    """A file reference outside the files this process may read (the service answers 403)."""


def example_robot_data_share() -> Path | None:
    """The installed example-robot-data share folder (holding ``robots/``), resolved, or None."""
    candidates: list[Path] = []
    try:
        dist = importlib.metadata.distribution(ERD_PACKAGE)
        candidates.append(Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data"))))
    except importlib.metadata.PackageNotFoundError:
        pass
    env = os.environ.get("EXAMPLE_ROBOT_DATA_DIR")
    if env:
        candidates.insert(0, Path(env))
    for c in candidates:
        if (c / "robots").is_dir():
            return c.resolve()
    return None


def _inside(path: Path, root: Path) -> bool:
    return path == root or path.is_relative_to(root)


@dataclass(frozen=True)
class FileAccess:
    """Folders whose files may be read (each normalised, symlinks followed).

    Attributes:
        roots: the allowed folders.
    """

    roots: tuple[Path, ...]

    @classmethod
    def of(cls, roots: Sequence[str | os.PathLike]) -> FileAccess:
        """The access to ``roots`` (resolved now; duplicates dropped, order kept)."""
        seen: dict[Path, None] = {}
        for r in roots:
            seen.setdefault(Path(r).expanduser().resolve(), None)
        return cls(tuple(seen))

    def with_root(self, root: str | os.PathLike) -> FileAccess:
        """This access and ``root`` (e.g. a request's own folder)."""
        return FileAccess.of([*self.roots, root])

    def allows(self, path: str | os.PathLike) -> bool:
        """Whether ``path``, normalised with its symlinks followed, lies inside a root."""
        real = Path(path).expanduser().resolve()
        return any(_inside(real, r) for r in self.roots)


_ACTIVE: FileAccess | None = None


def active_access() -> FileAccess | None:
    """The access this process runs under (None: any file, as the CLI)."""
    return _ACTIVE


@contextlib.contextmanager
def restricted(access: FileAccess | None) -> Iterator[None]:
    """Run the block with ``access`` as this process's file access (None: unrestricted)."""
    global _ACTIVE
    before, _ACTIVE = _ACTIVE, access
    try:
        yield
    finally:
        _ACTIVE = before


def check_access(path: str | os.PathLike, field: str, access: FileAccess | None = None) -> Path:
    """``path`` normalised, when ``access`` (default: the active one) allows it.

    Raises:
        AccessDenied: ``path`` lies outside every root; the message names ``field`` only.
    """
    access = access if access is not None else _ACTIVE
    p = Path(path).expanduser()
    if access is not None and not access.allows(p):
        raise AccessDenied(
            f"{field}: not a file this service may read (it reads its catalogue, shipped "
            "robots and domains, the folders its operator lists with --data-root, and the "
            "request's own files)"
        )
    return p.resolve()


def _ros_packages(root: Path, name: str, depth: int) -> Path | None:
    """The folder ``name`` holding a ``package.xml`` at most ``depth`` levels below ``root``
    (``root`` itself when it is that package), or None."""
    if root.name == name and (root / "package.xml").is_file():
        return root
    if depth == 0 or not root.is_dir():
        return None
    try:
        children = sorted(c for c in root.iterdir() if c.is_dir() and not c.name.startswith("."))
    except OSError:
        return None
    for child in children:
        found = _ros_packages(child, name, depth - 1)
        if found is not None:
            return found
    return None


def _env_paths(var: str) -> list[str]:
    return [e for e in os.environ.get(var, "").split(os.pathsep) if e]


def find_package(name: str) -> tuple[Path | None, str]:
    """The folder of package ``name`` (resolved) and, for an error message, what was searched.

    ``example-robot-data``: the installed share folder. Other names: the first folder ``name``
    with a ``package.xml`` under a ``ROS_PACKAGE_PATH`` entry (searched to
    :data:`ROS_SEARCH_DEPTH` levels, entries in order), then ``PREFIX/share/name`` for each
    ``AMENT_PREFIX_PATH`` prefix in order."""
    if name == ERD_PACKAGE:
        share = example_robot_data_share()
        return share, f"the {ERD_PACKAGE} distribution (not installed)"
    ros, ament = _env_paths("ROS_PACKAGE_PATH"), _env_paths("AMENT_PREFIX_PATH")
    for entry in ros:
        found = _ros_packages(Path(entry).expanduser(), name, ROS_SEARCH_DEPTH)
        if found is not None:
            return found.resolve(), ""
    for prefix in ament:
        folder = Path(prefix).expanduser() / "share" / name
        if folder.is_dir():
            return folder.resolve(), ""
    searched = (
        f"{ERD_PACKAGE} (the shipped robots); "
        f"ROS_PACKAGE_PATH: {', '.join(ros) if ros else 'not set'}; "
        f"AMENT_PREFIX_PATH: {', '.join(f'{p}/share' for p in ament) if ament else 'not set'}"
    )
    return None, searched


def package_root(name: str) -> Path:
    """The folder of package ``name`` (:func:`find_package`), the resolver robot and gripper
    URDFs' ``package://`` meshes go through.

    Raises:
        InputError: naming the package and what was searched.
    """
    folder, searched = find_package(name)
    if folder is None:
        if name == ERD_PACKAGE:
            raise InputError(f"the {ERD_PACKAGE} package is not installed")
        raise InputError(f"unknown package {name!r} (searched {searched})")
    return folder


def package_resolver(description: str | os.PathLike) -> Callable[[str], Path]:
    """The ``package://`` resolver of a robot or gripper description file: the ROS package the
    file itself lies in (the nearest folder above it with a ``package.xml``, by its ``<name>``
    or its folder's name: a description names its own meshes so even when the package is on no
    search path), else :func:`package_root`."""
    path = Path(description).resolve()
    own: tuple[set[str], Path] | None = None
    for folder in path.parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            try:
                declared = (ET.parse(manifest).getroot().findtext("name") or "").strip()
            except ET.ParseError:
                declared = ""
            own = ({folder.name, declared} - {""}, folder)
            break

    def resolve(name: str) -> Path:
        if own is not None and name in own[0]:
            return own[1]
        return package_root(name)

    return resolve


def package_of(path: str | os.PathLike) -> tuple[str, Path] | None:
    """``(name, folder)`` of the ROS package a file lies in: the nearest folder above it with
    a ``package.xml`` whose package :func:`find_package` finds there (so that a package URL
    written for it resolves back to it), else None."""
    p = Path(path).resolve()
    for folder in p.parents:
        if (folder / "package.xml").is_file():
            found, _ = find_package(folder.name)
            return (folder.name, folder) if found == folder else None
    return None


def resolve_package_url(url: str, field: str = "package URL") -> Path:
    """The file a ``package://NAME/path`` URL names, normalised (:func:`find_package`).

    Raises:
        InputError: a package that is not found (naming what was searched), or a URL whose
            path leaves the package's folder (``..``, an absolute path, a symlink out).
    """
    package, _, rest = url[len(PACKAGE_SCHEME) :].partition("/")
    folder, searched = find_package(package)
    if folder is None:
        if package == ERD_PACKAGE:
            raise InputError(f"{field}: the {ERD_PACKAGE} package is not installed")
        raise InputError(f"{field}: unknown package {package!r} (searched {searched})")
    path = (folder / rest).resolve()
    if Path(rest).is_absolute() or not _inside(path, folder):
        raise AccessDenied(f"{field}: the package URL leaves the {package} package")
    return path


def resolve_reference(
    ref: str,
    base_dir: str | os.PathLike | None = None,
    *,
    field: str = "file reference",
    access: FileAccess | None = None,
) -> Path:
    """The file a reference names: a package URL, an absolute path, or a path relative to
    ``base_dir`` (the current folder when None), normalised and checked against ``access``
    (default: the active one; none in the CLI).

    Raises:
        InputError: a bad package URL.
        AccessDenied: a file outside the allowed roots (the message names ``field``).
    """
    if ref.startswith(PACKAGE_SCHEME):
        path = resolve_package_url(ref, field)
    else:
        path = Path(ref).expanduser()
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
    return check_access(path, field, access)
