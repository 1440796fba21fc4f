"""Helpers shared by the subcommands: output paths checked before planning, the one message
for an object without grasps, the scale hint of the mesh-file commands."""

from __future__ import annotations

import errno
import os
import re
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from lowlevel.errors import InputError, MidLevelError

if TYPE_CHECKING:
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel

#: errno values meaning "not allowed to write here".
_READ_ONLY = (errno.EPERM, errno.EACCES, errno.EROFS)

__all__ = [
    "check_output_file",
    "check_output_folder",
    "help_text",
    "no_grasp_error",
    "CLI_SCALE_HINT",
    "OBSTACLE_SCALE_HINT",
]

#: The rescaling hint of a mesh in millimetres given to ``tamp grasps`` / ``tamp placements``.
CLI_SCALE_HINT = "use --scale {scale}"
#: The same for an ``--obstacle`` mesh, which has no scale option.
OBSTACLE_SCALE_HINT = "rescale the file to metres (--obstacle meshes are not scaled)"


def help_text(doc: str | None, fallback: str = "") -> str:
    """The first paragraph of a docstring as a help sentence: lines joined, reStructuredText
    markup removed (``literal`` -> literal, :func:`~a.b` -> b), a leading "``cmd``: " title
    dropped."""
    text = (doc or "").strip().split("\n\n")[0]
    text = " ".join(line.strip() for line in text.splitlines())
    text = re.sub(r":[a-z]+:`~?([^`]+)`", lambda m: m.group(1).split(".")[-1], text)
    text = re.sub(r"^``[^`]+``: ", "", text)
    text = re.sub(r": ``[^`]+``\.?$", ".", text)
    text = text.replace("``", "")
    if text:
        text = text[0].upper() + text[1:]
    return text or fallback


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path.cwd()


def _check_folder_writable(option: str, shown: str, folder: Path) -> None:
    """Raise unless ``folder`` (existing) is a folder this process can create files in; the
    test creates and removes an unnamed temporary file (it honours ACLs, read-only mounts and
    users that ignore permissions)."""
    if not folder.is_dir():
        raise InputError(f"{option} {shown}: cannot write there: {folder} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        reason = "read-only" if exc.errno in _READ_ONLY else (exc.strerror or str(exc))
        raise InputError(
            f"{option} {shown}: cannot write there: the folder {folder} is {reason}"
        ) from None


def check_output_file(option: str, path: str | os.PathLike | None) -> Path | None:
    """Check, before any planning, that the file ``path`` given to ``option`` (e.g.
    ``"--json"``) can be written: not a folder, not under a regular file, its folder (or the
    nearest existing folder above it, the missing ones being created when writing) writable,
    and an existing file writable.

    Returns:
        ``path`` as a :class:`~pathlib.Path` (``None`` when ``path`` is ``None``).

    Raises:
        InputError: ``"<option> <path>: cannot write there: <reason>"``.
    """
    if path is None:
        return None
    shown = os.fspath(path)
    p = Path(path).expanduser()
    if p.is_dir():
        raise InputError(f"{option} {shown}: cannot write there: it is a folder, not a file")
    if p.exists():
        try:
            with open(p, "ab"):
                pass
        except OSError as exc:
            raise InputError(
                f"{option} {shown}: cannot write there: the file is read-only"
                if exc.errno in _READ_ONLY
                else f"{option} {shown}: cannot write there: {exc.strerror}"
            ) from None
        return p
    _check_folder_writable(option, shown, _nearest_existing(p.parent))
    return p


def check_output_folder(option: str, path: str | os.PathLike) -> Path:
    """:func:`check_output_file` for an output folder (it may exist; it must not be a file)."""
    shown = os.fspath(path)
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {shown}: cannot write there: it is a file, not a folder")
    _check_folder_writable(option, shown, _nearest_existing(p))
    return p


def no_grasp_error(obj: ObjectModel, gripper: Gripper, mu: float) -> MidLevelError:
    """The error of ``tamp grasps`` and ``tamp placements`` for an object without any
    force-closure, collision-free grasp with ``gripper``."""
    return MidLevelError(
        f"no force-closure, collision-free grasp of {obj.name} with the {gripper.name} "
        f"(stroke {gripper.max_width * 1000:.0f} mm, mu {mu:g}; the object is "
        f"{' x '.join(f'{1000 * e:.0f}' for e in obj.extents)} mm); "
        "try another gripper, a larger --mu or check --scale"
    )
