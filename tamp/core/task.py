"""A task: its files (a PDDL domain, a PDDL problem, a scene file and, for a plain domain,
the declaration of its geometric actions) and how they are found from a folder or paths."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lowlevel.errors import InputError
from tamp.core.compile import GEOMETRY_FILE

__all__ = ["TASK_FILES", "GEOMETRY_FILE", "TaskFiles", "resolve_task"]

#: File names of a task folder (and, for a plain domain, :data:`GEOMETRY_FILE`).
TASK_FILES = ("domain.pddl", "problem.pddl", "scene.toml")


@dataclass(frozen=True)
class TaskFiles:
    """The files of a task and its name (the folder name, or the problem file stem);
    ``geometry`` is the declaration of a plain domain's geometric actions, or None."""

    name: str
    domain: Path
    problem: Path
    scene: Path
    geometry: Path | None = None


def resolve_task(
    task: str | os.PathLike | TaskFiles | Sequence[str | os.PathLike | None],
) -> TaskFiles:
    """A :class:`TaskFiles` from a task folder, a ``(domain, problem, scene)`` triple, a
    ``(domain, problem, scene, geometry)`` quadruple or itself. A folder's or the domain's
    folder's ``geometry.toml`` is the task's declaration when it exists; a quadruple's
    ``geometry`` None says there is none (nothing is looked for beside the domain).

    Raises:
        InputError: the folder or a file does not exist.
    """
    if isinstance(task, TaskFiles):
        files = task
    elif isinstance(task, str | os.PathLike):
        folder = Path(task)
        if not folder.is_dir():
            raise InputError(
                f"task folder not found: {folder} (a task folder holds {', '.join(TASK_FILES)})"
            )
        missing = [f for f in TASK_FILES if not (folder / f).is_file()]
        if missing:
            raise InputError(f"task folder {folder} lacks {', '.join(missing)}")
        name = folder.resolve().name
        geometry = folder / GEOMETRY_FILE
        domain, problem, scene = (folder / f for f in TASK_FILES)
        files = TaskFiles(name, domain, problem, scene, geometry if geometry.is_file() else None)
    else:
        parts = [None if x is None else Path(x) for x in task]
        paths = [x for x in parts[:3] if x is not None]
        if len(parts) not in (3, 4) or len(paths) < 3:
            raise InputError(
                "a task is a folder or three paths: domain, problem, scene (and a geometry "
                "declaration)"
            )
        d, p, s = paths
        if len(parts) == 4:
            g = parts[3]
        else:
            beside = d.parent / GEOMETRY_FILE
            g = beside if beside.is_file() else None
        files = TaskFiles(p.parent.resolve().name if p.stem == "problem" else p.stem, d, p, s, g)
    for label, path in (("domain", files.domain), ("problem", files.problem)):
        if not Path(path).is_file():
            raise InputError(f"PDDL {label} file not found: {path}")
    if not Path(files.scene).is_file():
        raise InputError(f"scene file not found: {files.scene}")
    if files.geometry is not None and not Path(files.geometry).is_file():
        raise InputError(f"geometry declaration not found: {files.geometry}")
    return files
