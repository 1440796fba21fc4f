"""The files the planning service publishes, and how a client's path is found in them.

:class:`Published`: its catalogue, the shipped robots and domains, the operator's
``--data-root`` folders as a :class:`~tamp.formats.paths.FileAccess`; :meth:`Published.locate`
looks a relative path up in the data roots, then in the project folder; every path,
``package://`` URLs included, must stay inside a root after following symlinks, else 403 naming
the field.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from lowlevel.errors import InputError
from tamp.formats.paths import (
    PACKAGE_SCHEME,
    AccessDenied,
    FileAccess,
    check_access,
    example_robot_data_share,
    resolve_package_url,
)
from tamp.tools.serve.limits import Refusal, denied

__all__ = ["Published", "PROJECT_ROOT"]

#: The folder holding ``domains/`` and ``examples/`` (client paths relative to it are found).
PROJECT_ROOT = Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class Published:
    """The files the service publishes.

    Attributes:
        data_roots: the operator's ``--data-root`` folders, resolved, in the order given.
        access: every root (shipped domains and examples, example-robot-data, data roots).
    """

    data_roots: tuple[Path, ...]
    access: FileAccess

    @classmethod
    def of(cls, data_roots: Iterable[str | os.PathLike] = ()) -> Published:
        """The shipped files and ``data_roots`` (each must be a folder).

        Raises:
            InputError: a data root that is not a folder.
        """
        roots = []
        for r in data_roots:
            p = Path(r).expanduser().resolve()
            if not p.is_dir():
                raise InputError(f"--data-root {r}: not a folder")
            roots.append(p)
        shipped = [PROJECT_ROOT / "domains", PROJECT_ROOT / "examples"]
        share = example_robot_data_share()
        if share is not None:
            shipped.append(share)
        return cls(tuple(roots), FileAccess.of([*roots, *shipped]))

    def locate(self, ref: str, field: str, access: FileAccess | None = None) -> Path:
        """The published file or folder a client's ``ref`` names (not checked to exist).

        A package URL names a file of example-robot-data; an absolute path is taken as it is;
        a relative one is looked up in the data roots, then in the project folder (so
        ``domains/packing`` names a shipped domain), the first where it exists.

        Raises:
            Refusal: 403 outside every root, or a bad package URL (422).
        """
        access = access if access is not None else self.access
        try:
            if ref.startswith(PACKAGE_SCHEME):
                path = resolve_package_url(ref, field)
            else:
                path = Path(ref)
                if not path.is_absolute():
                    bases = [*self.data_roots, PROJECT_ROOT]
                    path = next((b / ref for b in bases if (b / ref).exists()), bases[0] / ref)
            return check_access(path, field, access)
        except AccessDenied as exc:
            raise denied(exc) from None
        except InputError as exc:
            raise Refusal(str(exc), 422) from None
