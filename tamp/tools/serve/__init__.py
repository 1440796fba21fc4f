"""The planning service (``tamp serve``): warm worker processes behind an HTTP/JSON interface.

Modules: :mod:`~tamp.tools.serve.models` (requests and answers), :mod:`~tamp.tools.serve.errors` (the
error answers and :class:`ServiceError`), :mod:`~tamp.tools.serve.settings`,
:mod:`~tamp.tools.serve.limits` (the bounds on a request and its refusal),
:mod:`~tamp.tools.serve.published` (the published files), :mod:`~tamp.tools.serve.uploads` (uploaded
meshes), :mod:`~tamp.tools.serve.admit` (the checks of a request before it is queued),
:mod:`~tamp.tools.serve.portable` (answers that name no server path), :mod:`~tamp.tools.serve.guard` (the Host header, tokens, JSON only,
the header deadline of connections), :mod:`~tamp.tools.serve.worker` (a worker
process, its jobs and their outcomes), :mod:`~tamp.tools.serve.jobs` (how a worker runs a job), :mod:`~tamp.tools.serve.pool` (the bounded pool of workers, its job
ids and owners; the processes themselves run on the shared runtime, :mod:`tamp.tools.workers`) and :mod:`~tamp.tools.serve.app`
(the FastAPI application; it imports FastAPI, so it is not imported here). The Python client is :class:`tamp.tools.client.Client`.
"""

from tamp.tools.serve.errors import ServiceError
from tamp.tools.serve.models import API_VERSION
from tamp.tools.serve.settings import ServeSettings

__all__ = ["API_VERSION", "ServeSettings", "ServiceError"]
