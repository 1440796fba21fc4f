"""Requests and answers of the planning service (``tamp serve``), as typed models.

Every request and answer carries ``version`` (:data:`API_VERSION`); unknown keys are refused
(the answer names the key). A request's optional ``time_limit_s`` lowers the service's time
limit for it (it never raises it, and may not go below the service's floor,
``--min-time-limit``), ``queue_timeout_s`` lowers how long it may wait for a free
worker, and ``job_id`` (letters, digits, ``_ . -``; at most 64) names it for
``DELETE /jobs/{job_id}``.

A task for ``POST /solve`` is given in exactly one way:

* ``task``: a published task folder (``domain.pddl``, ``problem.pddl``, ``scene.toml``):
  ``domains/packing``, or a folder in a ``--data-root``;
* ``paths``: ``{"domain": ..., "problem": ..., "scene": ...}``, three published files (and
  ``"geometry"``, the declaration of a plain domain's geometric actions, when it has one);
* ``domain``, ``problem`` and ``scene``: the texts themselves (PDDL, PDDL, TOML), and
  ``geometry`` (TOML) for a plain domain (:mod:`tamp.core.compile`). They are
  written to a fresh folder of their own for the request, named ``name`` (not ``.`` or
  ``..``), with the uploaded ``files`` (meshes: ``{"parts/z.stl": {"format": "stl", "data":
  BASE64}}``) beside them, so that the scene may name them by relative paths; any other
  file an inline scene names must be published by the service (a ``package://`` URL, or a
  path in one of its ``--data-root`` folders).

Paths a client names (``task``, ``paths``, ``scene_path``, ``base_dir``, the files of a scene)
are published files only (:mod:`tamp.tools.serve.published`): anything else is refused (403).
"""

from __future__ import annotations

from typing import Annotated, Final, Literal

from pydantic import AfterValidator, Field, model_validator
from pydantic_core import PydanticCustomError

from tamp.formats import StrictModel

__all__ = [
    "API_VERSION",
    "ServiceRequest",
    "TaskPaths",
    "Upload",
    "SolveRequest",
    "ReorientRequest",
    "ValidateRequest",
    "CrashRequest",
    "SleepRequest",
    "SolveAnswer",
    "ReorientAnswer",
    "ValidateAnswer",
    "WorkerCounts",
    "ServiceLimits",
    "HealthAnswer",
    "CatalogueObject",
    "ObjectsAnswer",
    "JobsAnswer",
    "CancelAnswer",
]

#: Version of the request and answer formats.
API_VERSION: Final = 1


def _not_dots(value: str) -> str:
    if set(value) <= {"."}:
        raise PydanticCustomError("dots", "'{value}' is not a name", {"value": value})
    return value


JobId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$"), AfterValidator(_not_dots)]
TaskName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$"), AfterValidator(_not_dots)]
MeshFormat = Literal["stl", "obj", "ply", "off", "glb"]


class _Model(StrictModel):
    """Base of the request and answer models: the file formats' strict base (unknown keys
    are errors naming the nearest valid key, no coercion, frozen)."""


class ServiceRequest(_Model):
    """Fields every planning request may carry.

    Attributes:
        version: the request format, :data:`API_VERSION`.
        time_limit_s: seconds the request may run, at most the service's ``--timeout``.
        queue_timeout_s: seconds it may wait for a free worker, at most the service's.
        job_id: a name for cancelling it with ``DELETE /jobs/{job_id}``.
    """

    version: Literal[1] = API_VERSION
    time_limit_s: Annotated[float, Field(gt=0)] | None = None
    queue_timeout_s: Annotated[float, Field(ge=0)] | None = None
    job_id: JobId | None = None


class TaskPaths(_Model):
    """The files of a task, as published paths on the server (``geometry``: a plain
    domain's declaration of its geometric actions, or None)."""

    domain: str
    problem: str
    scene: str
    geometry: str | None = None


class Upload(_Model):
    """An uploaded file: its ``format`` (the suffix its name must end in) and its bytes,
    base64-encoded (``data``)."""

    format: MeshFormat
    data: str


class SolveRequest(ServiceRequest):
    """``POST /solve``: the options of ``tamp solve`` (motion, seed, max_rounds)."""

    task: str | None = None
    paths: TaskPaths | None = None
    domain: str | None = None
    problem: str | None = None
    scene: str | None = None
    geometry: str | None = None
    files: dict[str, Upload] | None = None
    name: TaskName = "task"
    seed: int = 0
    motion: bool = True
    max_rounds: Annotated[int, Field(ge=1, le=1000)] = 20

    @model_validator(mode="after")
    def _one_task(self):
        inline = [self.domain, self.problem, self.scene]
        ways = [self.task is not None, self.paths is not None, any(v is not None for v in inline)]
        if sum(ways) != 1:
            raise PydanticCustomError(
                "one_task",
                "give the task in exactly one way: task (a folder on the server), paths "
                "(domain, problem, scene files on the server) or domain, problem and scene "
                "(the texts)",
            )
        if self.geometry is not None and not ways[2]:
            raise PydanticCustomError(
                "geometry",
                "geometry (the text) comes with an inline task (domain, problem, scene) only; "
                "a task folder holds its geometry.toml, paths name it as paths.geometry",
            )
        if self.files is not None and not ways[2]:
            raise PydanticCustomError(
                "files", "files are uploaded with an inline task (domain, problem, scene) only"
            )
        if ways[2] and not all(v is not None for v in inline):
            missing = [
                n for n, v in zip(("domain", "problem", "scene"), inline, strict=True) if v is None
            ]
            raise PydanticCustomError(
                "inline_task",
                "an inline task also needs {missing}",
                {"missing": ", ".join(missing)},
            )
        return self


class ReorientRequest(ServiceRequest):
    """``POST /reorient``: one object of a scene (``scene`` text, with uploaded ``files``, or
    a published ``scene_path``) from its start to its goal, as ``tamp reorient``."""

    scene: str | None = None
    scene_path: str | None = None
    files: dict[str, Upload] | None = None
    object: Annotated[str, Field(min_length=1)]
    motion: bool = True

    @model_validator(mode="after")
    def _one_scene(self):
        if (self.scene is None) == (self.scene_path is None):
            raise PydanticCustomError(
                "one_scene", "give exactly one of scene (the TOML text) and scene_path"
            )
        if self.files is not None and self.scene is None:
            raise PydanticCustomError(
                "files", "files are uploaded with an inline scene (scene) only"
            )
        return self


class ValidateRequest(ServiceRequest):
    """``POST /validate``: a plan (the plan file's content), as ``tamp validate``; relative
    file references resolve against ``base_dir`` (a published folder on the server)."""

    plan: dict
    resolution: Annotated[float, Field(gt=0)] = 0.005
    base_dir: str | None = None


class CrashRequest(ServiceRequest):
    """``POST /debug/crash`` (only with the test-fault setting): the worker exits at once with
    ``exit_code``, as a crashing native library would; with ``allocate_mib`` it first asks for
    that much memory at once (beyond the worker's cap: the answer is 413 and the worker is
    replaced)."""

    exit_code: Annotated[int, Field(ge=1, le=255)] = 3
    allocate_mib: Annotated[int, Field(ge=1, le=1 << 20)] | None = None


class SleepRequest(ServiceRequest):
    """``POST /debug/sleep`` (only with the test-fault setting): the worker sleeps
    ``seconds``, then answers ``{"slept": seconds}``; with ``native`` it sleeps as native code
    runs, deaf to its time limit (so the pool must kill it)."""

    seconds: Annotated[float, Field(ge=0, le=3600)] = 1.0
    native: bool = False


class _Answer(_Model):
    version: Literal[1] = API_VERSION


class SolveAnswer(_Answer):
    """The answer of ``POST /solve``.

    Attributes:
        job_id: the request's job id.
        status: ``"solved"``, ``"unsolvable"`` or ``"undecided"``.
        valid: the validator's verdict (None when not solved).
        summary: what ``tamp solve --json`` prints (``plan_file`` is None).
        text: what ``tamp solve`` prints (the report when not solved).
        plan: the plan file's content (None when not solved).
        seconds: wall time of the request in the service, queueing included.
    """

    job_id: str
    status: Literal["solved", "unsolvable", "undecided"]
    valid: bool | None
    summary: dict
    text: str
    plan: dict | None
    seconds: float


class ReorientAnswer(_Answer):
    """The answer of ``POST /reorient``: ``summary`` (object, regrasps, key poses, path,
    waypoints, valid, validation), ``text`` (the lines ``tamp reorient`` prints) and the
    plan."""

    job_id: str
    summary: dict
    text: str
    plan: dict
    seconds: float


class ValidateAnswer(_Answer):
    """The answer of ``POST /validate``: ``valid``, ``summary`` (what ``tamp validate``
    prints) and ``report`` (``ValidationReport.to_json()``)."""

    job_id: str
    valid: bool
    summary: str
    report: dict
    seconds: float


class WorkerCounts(_Model):
    """Worker processes: the pool ``size``, those ``alive``, ``busy`` with a request,
    ``idle`` and ``starting`` (being replaced or warming up); ``restarts``: workers replaced
    since the start (time limits, cancellations, crashes)."""

    size: int
    alive: int
    busy: int
    idle: int
    starting: int
    restarts: int


class ServiceLimits(_Model):
    """The limits of the service (``tamp serve`` options; :class:`tamp.tools.serve.limits.Limits`):
    bytes of a file, of a request's uploads and of a PDDL text, faces of a mesh, objects and
    obstacles of a scene, the floor on ``time_limit_s`` and the worker memory cap in MiB
    (None: no cap)."""

    max_file_bytes: int
    max_upload_bytes: int
    max_pddl_bytes: int
    max_mesh_faces: int
    max_objects: int
    min_time_limit_s: float
    worker_memory_mib: int | None


class HealthAnswer(_Answer):
    """``GET /health`` (the one endpoint without a token): ``status`` (``"ok"``: at least one
    worker alive, else ``"starting"``), the package version, workers, the numbers of requests
    ``queued`` and ``running`` (counts, never ids), the time limit, the body limit, the other
    limits, whether workers keep ``memory`` between requests and whether requests need a
    token (``auth``)."""

    status: Literal["ok", "starting"]
    tamp_version: str
    workers: WorkerCounts
    queued: int
    running: int
    time_limit_s: float
    max_body: int
    limits: ServiceLimits
    memory: bool
    auth: bool


class CatalogueObject(_Model):
    """A catalogue object: extents in metres, volume in cubic metres."""

    name: str
    description: str
    extents: Annotated[list[float], Field(min_length=3, max_length=3)]
    volume: float


class ObjectsAnswer(_Answer):
    """``GET /objects``: the catalogue, in catalogue order."""

    objects: list[CatalogueObject]


class JobsAnswer(_Answer):
    """``GET /jobs``: the ids of the caller's queued and running requests, oldest first (with
    tokens, the requests made with the caller's token)."""

    jobs: list[str]


class CancelAnswer(_Answer):
    """``DELETE /jobs/{job_id}``: the job was running or queued and is now stopped."""

    job_id: str
    cancelled: bool
