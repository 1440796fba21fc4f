"""The planning service (``tamp serve``): warm worker processes behind an HTTP/JSON interface.

Modules: :mod:`~tamp.serve.models` (requests and answers), :mod:`~tamp.serve.errors` (the
error answers and :class:`ServiceError`), :mod:`~tamp.serve.settings`,
:mod:`~tamp.serve.admit` (the published files, the limits and the checks of a request before
it is queued; portable answers), :mod:`~tamp.serve.guard` (the Host header, tokens, JSON only,
the header deadline of connections), :mod:`~tamp.serve.worker` (what runs in a worker
process), :mod:`~tamp.serve.pool` (the bounded pool of workers) and :mod:`~tamp.serve.app`
(the FastAPI application; it imports FastAPI, so it is not imported here). The Python client is :class:`tamp.client.Client`.
"""

from tamp.serve.errors import ServiceError
from tamp.serve.models import API_VERSION
from tamp.serve.settings import ServeSettings

__all__ = ["API_VERSION", "ServeSettings", "ServiceError"]
