"""Errors of the planning service and their JSON form.

Every error answer of ``tamp serve`` is ``{"error": {"tier": ..., "message": ...}}`` with the
tier of the :class:`~lowlevel.errors.ReorientError` that failed (``"input"``, ``"symbolic"``,
``"mid-level"``, ``"low-level"``, the same words as the CLI's ``error (<tier>): <message>``)
or ``"service"`` for the service itself (queue full, time limit, a crashed worker, a bug).
"""

from __future__ import annotations

from dataclasses import dataclass

from lowlevel.errors import (
    InputError,
    LowLevelError,
    MidLevelError,
    ReorientError,
    SymbolicError,
)

__all__ = ["ServiceError", "ErrorAnswer", "error_class", "SERVICE_TIER"]

#: The tier of errors of the service itself.
SERVICE_TIER = "service"


class ServiceError(ReorientError):
    """The planning service failed: unreachable, busy, a time limit, a crashed worker, a bug.

    Attributes:
        status: the HTTP status of the answer (0 when there was none, e.g. no connection).
    """

    tier = SERVICE_TIER

    def __init__(self, message: str, status: int = 0) -> None:
        super().__init__(message)
        self.status = status

    def __reduce__(self):  # picklable despite the extra constructor argument
        return (type(self), (self.args[0] if self.args else "", self.status))


_CLASSES: dict[str, type[ReorientError]] = {
    InputError.tier: InputError,
    SymbolicError.tier: SymbolicError,
    MidLevelError.tier: MidLevelError,
    LowLevelError.tier: LowLevelError,
}


def error_class(tier: str) -> type[ReorientError]:
    """The :class:`~lowlevel.errors.ReorientError` subclass of ``tier`` (``ServiceError`` for
    ``"service"`` and for a tier this version does not know)."""
    return _CLASSES.get(tier, ServiceError)


@dataclass(frozen=True)
class ErrorAnswer:
    """An error answer: HTTP ``status``, ``tier`` and a one-line ``message``."""

    status: int
    tier: str
    message: str

    def body(self) -> dict:
        """The JSON body ``{"error": {"tier": ..., "message": ...}}``."""
        return {"error": {"tier": self.tier, "message": " ".join(self.message.split())}}

    def exception(self) -> ReorientError:
        """The exception a client raises for this answer."""
        cls = error_class(self.tier)
        if cls is ServiceError:
            return ServiceError(self.message, self.status)
        return cls(self.message)
