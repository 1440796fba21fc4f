"""The planning service's HTTP/JSON interface (FastAPI): :func:`create_app`.

Endpoints (every body and answer is JSON; see :mod:`tamp.tools.serve.models`):

* ``POST /solve`` (:class:`~tamp.tools.serve.models.SolveRequest`): ``tamp solve`` on a task;
  200 with :class:`~tamp.tools.serve.models.SolveAnswer` (also when unsolvable or invalid: see
  ``status`` and ``valid``).
* ``POST /reorient`` (:class:`~tamp.tools.serve.models.ReorientRequest`): ``tamp reorient``.
* ``POST /validate`` (:class:`~tamp.tools.serve.models.ValidateRequest`): ``tamp validate``.
* ``GET /health`` (counts, no ids; the one endpoint without a token), ``GET /objects`` (the
  catalogue), ``GET /jobs`` (the caller's queued and running ids), ``DELETE /jobs/{job_id}``
  (cancel one of the caller's jobs: its worker is killed and replaced; the job's own request
  is answered 409).
* ``POST /debug/crash`` and ``POST /debug/sleep`` only when the service was started with test
  faults allowed (off by default; ``tamp serve --allow-test-faults``): the worker running it
  exits at once, or sleeps (for the service's own tests of crashes, queues and cancelling).

Every request passes :class:`tamp.tools.serve.guard.Guard` (the Host header, the token, JSON only)
and, before it is queued, :func:`tamp.tools.serve.admit.admit` (published files only, the limits).

Errors are ``{"error": {"tier": ..., "message": ...}}``: 400 malformed JSON, 401 no or a wrong
token, 403 a path outside the published files, 404 a published file or folder not found (and
unknown endpoints and other clients' jobs), 408 a body not sent in time, 409 a cancelled
job, 413 a body, file, upload or PDDL text beyond its limit, 415 a body that is not JSON, 421
a Host header that does not name the service, 422 a request that does not match its model
(unknown key, wrong type), beyond a count limit (faces, objects, the floor on
``time_limit_s``), or a task the planners refuse (a tier's error: bad scene, PDDL error,
unknown catalogue object, no grasp...), 503 no free worker in time, 504 the time limit, 500 a
crashed worker or a bug. No message names a server path. A client that disconnects before its
answer cancels its job.
"""

from __future__ import annotations

import asyncio
import contextlib
import secrets
import time
from importlib.metadata import PackageNotFoundError, version
from typing import TypeVar

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.middleware.cors import CORSMiddleware

from midlevel.catalogue import CATALOGUE
from tamp.formats import format_validation_error
from tamp.tools.serve.admit import admit
from tamp.tools.serve.errors import SERVICE_TIER, ErrorAnswer
from tamp.tools.serve.guard import Guard
from tamp.tools.serve.limits import Refusal
from tamp.tools.serve.models import (
    API_VERSION,
    CancelAnswer,
    CatalogueObject,
    CrashRequest,
    HealthAnswer,
    JobsAnswer,
    ObjectsAnswer,
    ReorientRequest,
    ServiceLimits,
    ServiceRequest,
    SleepRequest,
    SolveRequest,
    ValidateRequest,
)
from tamp.tools.serve.pool import PoolError, WorkerPool
from tamp.tools.serve.published import Published
from tamp.tools.serve.settings import ServeSettings
from tamp.tools.serve.worker import Job, JobKind, JobOutcome

__all__ = ["create_app", "package_version"]

#: A body this many times larger than ``max_body`` is refused without reading it to its end.
_DRAIN_FACTOR = 16


class _Refused(Exception):
    def __init__(self, answer: ErrorAnswer) -> None:
        super().__init__(answer.message)
        self.answer = answer


def package_version() -> str:
    """The installed version of this package (``"unknown"`` when not installed)."""
    try:
        return version("reorient-tamp")
    except PackageNotFoundError:
        return "unknown"


def _error(answer: ErrorAnswer) -> JSONResponse:
    return JSONResponse(answer.body(), status_code=answer.status)


async def _read_body(request: Request, max_body: int) -> bytes:
    """The request body; 413 beyond ``max_body`` bytes (declared or sent)."""
    too_large = ErrorAnswer(
        413, "input", f"request body larger than the service's limit of {max_body} bytes"
    )
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > _DRAIN_FACTOR * max_body:
        raise _Refused(too_large)
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > _DRAIN_FACTOR * max_body:
            raise _Refused(too_large)
        if size <= max_body:
            chunks.append(chunk)
    if size > max_body:
        raise _Refused(too_large)
    return b"".join(chunks)


_ModelT = TypeVar("_ModelT", bound=BaseModel)


def _parse(model: type[_ModelT], body: bytes) -> _ModelT:
    """``body`` as ``model``: 400 not JSON, 422 not the model."""
    try:
        return model.model_validate_json(body)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        if first.get("type") == "json_invalid":
            detail = (first.get("ctx") or {}).get("error", "not JSON")
            raise _Refused(ErrorAnswer(400, "input", f"malformed JSON: {detail}")) from None
        message = format_validation_error(exc, "request", style="json")
        raise _Refused(ErrorAnswer(422, "input", message)) from None


def _outcome_status(tier: str, message: str, bug: bool, status: int | None = None) -> int:
    if bug:
        return 500
    if status is not None:
        return status
    if tier == "input" and "not found" in message:
        return 404
    return 422


async def _watch_disconnect(request: Request) -> None:
    """Return when the client closes the connection (the body has been read already)."""
    while True:
        message = await request.receive()
        if message["type"] == "http.disconnect":
            return


def create_app(settings: ServeSettings | None = None) -> FastAPI:
    """The service's application; its worker pool starts and stops with the application's
    lifespan (so the port opens once every worker is warm)."""
    settings = settings if settings is not None else ServeSettings()
    pool = WorkerPool(settings)
    published = Published.of(settings.worker.data_roots)

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI):
        await pool.start()
        try:
            yield
        finally:
            await pool.close()

    app = FastAPI(
        title="tamp serve",
        version=package_version(),
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
        openapi_url=None,
    )
    app.state.pool = pool
    app.state.settings = settings
    _add_middleware(app, settings)
    _add_error_handlers(app)
    _add_planning_routes(app, settings, pool, published)
    _add_status_routes(app, settings, pool)
    return app


def _add_middleware(app: FastAPI, settings: ServeSettings) -> None:
    """The guard (Host header, tokens, JSON only) and, when asked for, CORS."""
    app.add_middleware(
        Guard, tokens=settings.tokens, hosts=settings.allowed_hosts, any_ip=settings.any_ip_host
    )
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["authorization", "content-type"],
        )


def _add_error_handlers(app: FastAPI) -> None:
    """Unknown endpoints and methods, and bugs, answered in the service's error shape."""

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 404:
            message = f"no such endpoint: {request.method} {request.url.path}"
        elif exc.status_code == 405:
            message = f"{request.method} is not allowed on {request.url.path}"
        else:
            message = str(exc.detail)
        tier = "input" if exc.status_code < 500 else SERVICE_TIER
        return _error(ErrorAnswer(exc.status_code, tier, message))

    @app.exception_handler(Exception)
    async def _bug(_request: Request, exc: Exception) -> JSONResponse:
        return _error(ErrorAnswer(500, SERVICE_TIER, f"internal error: {type(exc).__name__}"))


async def _admitted(
    request: Request,
    kind: str,
    model: type[ServiceRequest],
    settings: ServeSettings,
    published: Published,
) -> ServiceRequest:
    """The request's body read in time, parsed as ``model`` and admitted.

    Raises:
        _Refused: 400, 403, 404, 408, 413 or 422.
    """
    try:
        async with asyncio.timeout(settings.body_timeout_s):
            body = await _read_body(request, settings.max_body)
    except TimeoutError:
        raise _Refused(
            ErrorAnswer(
                408,
                "input",
                f"request body not received within {settings.body_timeout_s:g} s",
            )
        ) from None
    req = _parse(model, body)
    try:
        await asyncio.to_thread(admit, kind, req, published, settings.worker.limits)
    except Refusal as exc:
        raise _Refused(ErrorAnswer(exc.status, "input", str(exc))) from None
    return req


def _outcome_response(outcome: JobOutcome, job_id: str, t0: float) -> Response:
    """A worker's outcome as the HTTP answer (an error's status from its tier)."""
    if outcome.body is None:
        status = _outcome_status(
            outcome.tier or SERVICE_TIER, outcome.message or "", outcome.bug, outcome.status
        )
        message = outcome.message or "unknown error"
        if outcome.bug:
            message = f"internal error in a worker: {message}"
        return _error(ErrorAnswer(status, outcome.tier or SERVICE_TIER, message))
    head = (
        f'{{"version": {API_VERSION}, "job_id": "{job_id}", '
        f'"seconds": {time.perf_counter() - t0:.6f}, '
    ).encode()
    rest = outcome.body[1:]
    return Response(head + rest, media_type="application/json")


def _add_planning_routes(
    app: FastAPI, settings: ServeSettings, pool: WorkerPool, published: Published
) -> None:
    """``POST /solve``, ``/reorient``, ``/validate`` (and ``/debug/*`` with test faults)."""

    async def planning(request: Request, kind: JobKind, model: type[ServiceRequest]) -> Response:
        t0 = time.perf_counter()
        owner = request.scope.get("tamp.owner", "")
        try:
            req = await _admitted(request, kind, model, settings, published)
        except _Refused as exc:
            return _error(exc.answer)
        job = Job(req.job_id or secrets.token_hex(16), kind, req)
        run = asyncio.ensure_future(
            pool.run(job, req.time_limit_s, req.queue_timeout_s, owner=owner)
        )
        gone = asyncio.ensure_future(_watch_disconnect(request))
        try:
            await asyncio.wait({run, gone}, return_when=asyncio.FIRST_COMPLETED)
            if not run.done():  # the client went away: stop its job
                pool.cancel(job.job_id, owner)
            try:
                outcome = await run
            except PoolError as exc:
                return _error(exc.answer)
        finally:
            gone.cancel()
            if not run.done():  # this handler is cancelled (shutdown): its worker stops too
                run.cancel()
        return _outcome_response(outcome, job.job_id, t0)

    @app.post("/solve")
    async def solve(request: Request) -> Response:
        return await planning(request, "solve", SolveRequest)

    @app.post("/reorient")
    async def reorient(request: Request) -> Response:
        return await planning(request, "reorient", ReorientRequest)

    @app.post("/validate")
    async def validate(request: Request) -> Response:
        return await planning(request, "validate", ValidateRequest)

    if settings.worker.allow_test_faults:

        @app.post("/debug/crash")
        async def crash(request: Request) -> Response:
            return await planning(request, "crash", CrashRequest)

        @app.post("/debug/sleep")
        async def sleep(request: Request) -> Response:
            return await planning(request, "sleep", SleepRequest)


def _add_status_routes(app: FastAPI, settings: ServeSettings, pool: WorkerPool) -> None:
    """``GET /health``, ``GET /objects``, ``GET /jobs`` and ``DELETE /jobs/{job_id}``."""
    limits = settings.worker.limits
    service_limits = ServiceLimits(
        max_file_bytes=limits.max_file_bytes,
        max_upload_bytes=limits.max_upload_bytes,
        max_pddl_bytes=limits.max_pddl_bytes,
        max_mesh_faces=limits.max_mesh_faces,
        max_objects=limits.max_objects,
        min_time_limit_s=limits.min_time_limit_s,
        worker_memory_mib=settings.worker.memory_mib,
    )

    @app.get("/health")
    async def health() -> HealthAnswer:
        counts = pool.counts()
        return HealthAnswer(
            status="ok" if counts.alive > 0 else "starting",
            tamp_version=package_version(),
            workers=counts,
            queued=pool.queued,
            running=pool.running,
            time_limit_s=settings.time_limit_s,
            max_body=settings.max_body,
            limits=service_limits,
            memory=settings.worker.memory,
            auth=bool(settings.tokens),
        )

    @app.get("/objects")
    async def objects() -> ObjectsAnswer:
        return ObjectsAnswer(
            objects=[
                CatalogueObject(
                    name=name,
                    description=e.description,
                    extents=[float(x) for x in e.extents],
                    volume=float(e.volume),
                )
                for name, e in CATALOGUE.items()
            ]
        )

    @app.get("/jobs")
    async def jobs(request: Request) -> JobsAnswer:
        return JobsAnswer(jobs=pool.jobs(request.scope.get("tamp.owner", "")))

    @app.delete("/jobs/{job_id}")
    async def cancel(request: Request, job_id: str) -> Response:
        if not pool.cancel(job_id, request.scope.get("tamp.owner", "")):
            return _error(ErrorAnswer(404, "input", f"no queued or running job {job_id!r}"))
        return JSONResponse(CancelAnswer(job_id=job_id, cancelled=True).model_dump())
