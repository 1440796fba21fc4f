"""The bounds on one request of the planning service and the refusal of a request beyond one.

* :class:`Limits`: file and upload sizes, mesh faces, objects per scene, PDDL size and the floor
  on ``time_limit_s`` (``tamp serve`` options).
* :class:`Refusal`: a request refused before it runs, with its HTTP status (403, 404, 413, 422);
  :func:`too_large`, :func:`pddl_too_large` and :func:`denied` make the usual ones.
"""

from __future__ import annotations

from dataclasses import dataclass

from lowlevel.errors import InputError
from tamp.formats.paths import AccessDenied

__all__ = ["Limits", "Refusal", "denied", "too_large", "pddl_too_large"]


@dataclass(frozen=True)
class Limits:
    """Bounds on the work of one request (each a ``tamp serve`` option).

    Attributes:
        max_file_bytes: largest file a request may name or upload (mesh, URDF, PDDL, scene).
        max_upload_bytes: all uploaded files of a request together (decoded).
        max_mesh_faces: most faces of one mesh (a file, an upload or a plan's geometry).
        max_objects: most objects and obstacles in a scene (or a plan).
        max_pddl_bytes: largest PDDL domain or problem.
        min_time_limit_s: smallest ``time_limit_s`` a request may ask for (s).
    """

    max_file_bytes: int = 16 * 1024 * 1024
    max_upload_bytes: int = 16 * 1024 * 1024
    max_mesh_faces: int = 200_000
    max_objects: int = 32
    max_pddl_bytes: int = 1024 * 1024
    min_time_limit_s: float = 1.0


class Refusal(InputError):
    """A request refused before it runs; ``status`` is the HTTP status (403, 404, 413, 422)."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status

    def __reduce__(self):
        return (type(self), (self.args[0] if self.args else "", self.status))


def denied(exc: AccessDenied) -> Refusal:
    """A path outside the published files: 403."""
    return Refusal(str(exc), 403)


def too_large(field: str, limit: int) -> Refusal:
    """``field`` larger than the file limit ``limit`` bytes: 413."""
    return Refusal(f"{field}: larger than the service's file limit of {limit} bytes", 413)


def pddl_too_large(field: str, limits: Limits) -> Refusal:
    """A PDDL text of ``field`` beyond ``max_pddl_bytes``: 413."""
    return Refusal(
        f"{field}: a PDDL text larger than the service's limit of {limits.max_pddl_bytes} bytes",
        413,
    )
