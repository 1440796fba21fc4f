"""A Python client of the planning service (``tamp serve``).

::

    from tamp.tools.client import Client

    with Client("http://127.0.0.1:8000") as client:
        answer = client.solve("domains/packing")       # the files are sent inline
        print(answer.status, answer.valid, answer.text)
        plan = answer.plan                              # the plan file's content

Every method returns the answer's typed model (:mod:`tamp.tools.serve.models`). An error answer is
raised as the :class:`~lowlevel.errors.ReorientError` subclass of its tier with the service's
message (:class:`~tamp.tools.serve.errors.ServiceError` for the tier ``"service"``, with the HTTP
status); a service that cannot be reached, or an answer that is not the service's, is a
``ServiceError`` naming the URL. No ``httpx`` exception leaves this module.

A service started with a token needs it: ``Client(url, token=...)``, or the environment
variable ``TAMP_SERVE_TOKEN`` (read when ``token`` is not given). With ``inline`` (the
default), a task's mesh files named by relative paths in its scene are uploaded with it.
"""

from __future__ import annotations

import base64
import json
import os
import tomllib
from collections.abc import Sequence
from pathlib import Path

from pydantic import ValidationError

from lowlevel.errors import InputError
from tamp.core.task import resolve_task
from tamp.formats import format_validation_error, is_mesh_file
from tamp.tools.serve.errors import ErrorAnswer, ServiceError
from tamp.tools.serve.models import (
    CancelAnswer,
    HealthAnswer,
    JobsAnswer,
    ObjectsAnswer,
    ReorientAnswer,
    SolveAnswer,
    ValidateAnswer,
)

__all__ = ["Client", "read_task_texts", "scene_uploads", "TOKEN_ENV"]

_TASK_FILES = ("domain.pddl", "problem.pddl", "scene.toml")
#: The environment variable a client reads its token from (the service's too).
TOKEN_ENV = "TAMP_SERVE_TOKEN"


def scene_uploads(scene_text: str, folder: str | os.PathLike) -> dict[str, dict[str, str]]:
    """The ``files`` of an inline request: every mesh file the scene names by a relative path
    (under ``folder``, the scene's folder), as ``{name: {"format", "data"}}`` (base64).

    Raises:
        InputError: a named mesh file that cannot be read.
    """
    try:
        data = tomllib.loads(scene_text)
    except tomllib.TOMLDecodeError:
        return {}  # the service names the syntax error
    refs = [o.get("mesh") for o in data.get("obstacles") or [] if isinstance(o, dict)]
    objects = data.get("objects")
    if isinstance(objects, dict):
        refs += [o.get("mesh") for o in objects.values() if isinstance(o, dict)]
    files: dict[str, dict[str, str]] = {}
    for ref in refs:
        if not isinstance(ref, str) or not is_mesh_file(ref) or "://" in ref:
            continue
        if Path(ref).is_absolute() or ref in files:
            continue
        path = Path(folder) / ref
        try:
            content = path.read_bytes()
        except OSError as exc:
            raise InputError(f"cannot read the mesh {path}: {exc.strerror or exc}") from None
        files[ref] = {
            "format": Path(ref).suffix.lower().lstrip("."),
            "data": base64.b64encode(content).decode("ascii"),
        }
    return files


def read_task_texts(
    task: str | os.PathLike | Sequence[str | os.PathLike],
) -> tuple[str, dict[str, str]]:
    """The name and the texts (``domain``, ``problem``, ``scene``, and ``geometry`` when the
    task has a declaration, :func:`tamp.core.task.resolve_task`) of a task folder or of a
    ``(domain, problem, scene)`` triple of files, for an inline ``POST /solve``.

    Raises:
        InputError: a missing folder or file, a file that is not UTF-8 text.
    """
    files = resolve_task(task)
    texts: dict[str, str] = {}
    named = [("domain", files.domain), ("problem", files.problem), ("scene", files.scene)]
    if files.geometry is not None:
        named.append(("geometry", files.geometry))
    for key, path in named:
        try:
            texts[key] = Path(path).read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise InputError(f"{path}: not a text file") from None
        except OSError as exc:
            raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    name = "".join(c if c.isalnum() or c in "_.-" else "_" for c in files.name)[:64] or "task"
    return name, texts


def _scene_folder(task: str | os.PathLike | Sequence[str | os.PathLike]) -> Path:
    if isinstance(task, str | os.PathLike):
        return Path(task)
    return Path(list(task)[2]).parent


class Client:
    """A connection to the planning service at ``url``.

    Args:
        url: the service, e.g. ``"http://127.0.0.1:8000"``.
        timeout: seconds to wait for an answer (None: no limit); the service's own time limit
            for a request is ``time_limit_s`` of that request.
        token: the service's bearer token (default: ``$TAMP_SERVE_TOKEN``, if set).
    """

    def __init__(self, url: str, timeout: float | None = 600.0, token: str | None = None) -> None:
        import httpx  # heavy: httpx (~0.1 s), only once a client connects, not for a local solve

        self.url = url.rstrip("/")
        token = token if token is not None else os.environ.get(TOKEN_ENV, "").strip()
        headers = {"authorization": f"Bearer {token}"} if token else {}
        try:
            self._http = httpx.Client(base_url=self.url, timeout=timeout, headers=headers)
        except httpx.InvalidURL as exc:
            raise InputError(f"not a service URL: {url!r} ({exc})") from None
        if self._http.base_url.scheme not in ("http", "https"):
            raise InputError(f"not a service URL: {url!r} (give e.g. http://127.0.0.1:8000)")

    def close(self) -> None:
        """Close the connection."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- transport -----------------------------------------------------------------------------
    def _request(self, method: str, path: str, body: dict | None = None) -> bytes:
        import httpx  # heavy: httpx (~0.1 s), only once a client connects, not for a local solve

        try:
            content = None if body is None else json.dumps(body, allow_nan=False).encode()
            headers = {"content-type": "application/json"} if content is not None else None
            response = self._http.request(method, path, content=content, headers=headers)
        except httpx.TimeoutException:
            raise ServiceError(
                f"no answer from the planning service at {self.url} within the client's timeout"
            ) from None
        except (httpx.HTTPError, httpx.InvalidURL) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise ServiceError(
                f"cannot reach the planning service at {self.url}: {reason}"
            ) from None
        if response.status_code >= 400:
            raise self._error(response).exception()
        return response.content

    def _error(self, response) -> ErrorAnswer:
        try:
            error = response.json()["error"]
            return ErrorAnswer(response.status_code, str(error["tier"]), str(error["message"]))
        except (ValueError, KeyError, TypeError):
            text = " ".join(response.text.split())[:200]
            return ErrorAnswer(
                response.status_code,
                "service",
                f"{self.url}: HTTP {response.status_code} without a service error: {text}",
            )

    def _parse(self, model, content: bytes):
        try:
            return model.model_validate_json(content)
        except ValidationError as exc:
            raise ServiceError(
                f"{self.url}: an answer that is not the service's: "
                f"{format_validation_error(exc, 'answer', style='json')}"
            ) from None

    # --- endpoints -----------------------------------------------------------------------------
    def health(self) -> HealthAnswer:
        """``GET /health``: workers alive and busy, version."""
        return self._parse(HealthAnswer, self._request("GET", "/health"))

    def objects(self) -> ObjectsAnswer:
        """``GET /objects``: the catalogue."""
        return self._parse(ObjectsAnswer, self._request("GET", "/objects"))

    def solve(
        self,
        task: str | os.PathLike | Sequence[str | os.PathLike] | None = None,
        *,
        inline: bool = True,
        domain: str | None = None,
        problem: str | None = None,
        scene: str | None = None,
        name: str | None = None,
        **options: object,
    ) -> SolveAnswer:
        """``POST /solve``.

        Args:
            task: a task folder or a ``(domain, problem, scene)`` triple of files; with
                ``inline`` their texts are read here and sent (the service may run elsewhere),
                else their paths are sent for the service to read.
            domain, problem, scene: the texts of a task instead of ``task``.
            name: the task's name for inline texts (default: the folder name, or ``task``).
            options: ``seed``, ``motion``, ``max_rounds``, ``time_limit_s``,
                ``queue_timeout_s``, ``job_id``.
        """
        body: dict = dict(options)
        if task is not None:
            if any(v is not None for v in (domain, problem, scene)):
                raise InputError("give either a task or the domain, problem and scene texts")
            if inline:
                task_name, texts = read_task_texts(task)
                body.update(texts, name=name or task_name)
                files = scene_uploads(texts["scene"], _scene_folder(task))
                if files:
                    body["files"] = files
            elif isinstance(task, str | os.PathLike):
                body["task"] = str(Path(task).resolve())
            else:
                located = resolve_task(task)
                d, p, s = (
                    str(Path(x).resolve()) for x in (located.domain, located.problem, located.scene)
                )
                body["paths"] = {"domain": d, "problem": p, "scene": s}
                if located.geometry is not None:
                    body["paths"]["geometry"] = str(Path(located.geometry).resolve())
        else:
            body.update(domain=domain, problem=problem, scene=scene)
            if name is not None:
                body["name"] = name
        return self._parse(SolveAnswer, self._request("POST", "/solve", body))

    def reorient(
        self,
        scene: str | os.PathLike,
        object_name: str,
        *,
        inline: bool = True,
        **options: object,
    ) -> ReorientAnswer:
        """``POST /reorient``: ``object_name`` of the scene file ``scene`` (its text sent with
        ``inline``, else its path); ``options``: ``motion``, ``time_limit_s``, ..."""
        body: dict = {"object": object_name, **options}
        path = Path(scene)
        if inline:
            try:
                body["scene"] = path.read_text(encoding="utf-8")
            except FileNotFoundError:
                raise InputError(f"scene file not found: {path}") from None
            except (OSError, UnicodeDecodeError) as exc:
                raise InputError(f"cannot read the scene {path}: {exc}") from None
            files = scene_uploads(body["scene"], path.parent)
            if files:
                body["files"] = files
        else:
            body["scene_path"] = str(path.resolve())
        return self._parse(ReorientAnswer, self._request("POST", "/reorient", body))

    def validate(self, plan: dict, **options: object) -> ValidateAnswer:
        """``POST /validate``: the plan file's content; ``options``: ``resolution``,
        ``base_dir``, ``time_limit_s``, ..."""
        body = {"plan": plan, **options}
        return self._parse(ValidateAnswer, self._request("POST", "/validate", body))

    def jobs(self) -> JobsAnswer:
        """``GET /jobs``: the queued and running requests."""
        return self._parse(JobsAnswer, self._request("GET", "/jobs"))

    def cancel(self, job_id: str) -> CancelAnswer:
        """``DELETE /jobs/{job_id}``: stop a queued or running request."""
        return self._parse(CancelAnswer, self._request("DELETE", f"/jobs/{job_id}"))
