"""The checks of a planning request before it is queued: :func:`admit`.

Every path field and every file a scene names must be published
(:class:`~tamp.tools.serve.published.Published`), present and within the service's
:class:`~tamp.tools.serve.limits.Limits` (sizes, mesh faces, objects per scene, PDDL size, the
floor on ``time_limit_s``); a request beyond one is refused up front with
:class:`~tamp.tools.serve.limits.Refusal` (413 for sizes, 422 for counts), never discovered
by a worker running out of time or memory.
"""

from __future__ import annotations

import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

from lowlevel.errors import InputError
from midlevel.catalogue import CATALOGUE
from tamp.formats import MESH_SUFFIXES, is_mesh_file
from tamp.formats.paths import (
    PACKAGE_SCHEME,
    AccessDenied,
    FileAccess,
    check_access,
    resolve_package_url,
)
from tamp.tools.serve.limits import Limits, Refusal, denied, pddl_too_large, too_large
from tamp.tools.serve.models import ServiceRequest
from tamp.tools.serve.published import Published
from tamp.tools.serve.uploads import check_mesh_content, decode_uploads

__all__ = ["admit", "check_scene"]


def _read_file(path: Path, field: str, client_name: str, limits: Limits, kind: str) -> bytes:
    """A published file's content, at most ``max_file_bytes``: 404 missing, 413 too large."""
    if not path.is_file():
        raise Refusal(f"{field}: {kind} {client_name!r} not found", 404)
    size = path.stat().st_size
    if size > limits.max_file_bytes:
        raise too_large(field, limits.max_file_bytes)
    if kind == "PDDL file" and size > limits.max_pddl_bytes:
        raise pddl_too_large(field, limits)
    with open(path, "rb") as f:
        return f.read(limits.max_file_bytes + 1)


#: The robot section's file keys besides the gripper's URDF.
_ROBOT_FILES = ("urdf", "srdf")
#: The robot description files of an arm's section (``robot.``, ``robots[i].``), and their
#: kind in messages.
_DESCRIPTIONS = {"urdf": "URDF", "srdf": "SRDF", "gripper.urdf": "URDF"}


def _description_kind(key: str) -> str | None:
    """``"URDF"`` / ``"SRDF"`` for a scene key naming a robot description file, else None."""
    if not key.startswith(("robot.", "robots[")):
        return None
    return _DESCRIPTIONS.get(key.split(".", 1)[1])


def _scene_refs(data: dict) -> list[tuple[str, str]]:
    """``(key, reference)`` of every file a scene's TOML names."""
    refs: list[tuple[str, object]] = []
    arms = [("robot", data.get("robot"))]
    robots = data.get("robots")
    if isinstance(robots, list):
        arms += [(f"robots[{i}]", r) for i, r in enumerate(robots)]
    for where, robot in arms:
        if not isinstance(robot, dict):
            continue
        for key in _ROBOT_FILES:
            if robot.get(key) is not None:
                refs.append((f"{where}.{key}", robot.get(key)))
        gripper = robot.get("gripper")
        if isinstance(gripper, dict) and gripper.get("urdf") is not None:
            refs.append((f"{where}.gripper.urdf", gripper.get("urdf")))
    for i, o in enumerate(data.get("obstacles") or []):
        if isinstance(o, dict):
            refs.append((f"obstacles[{i}].mesh", o.get("mesh")))
    objects = data.get("objects")
    if isinstance(objects, dict):
        for name, o in objects.items():
            if isinstance(o, dict):
                refs.append((f"objects.{name}.mesh", o.get("mesh", name)))
    return [(k, r) for k, r in refs if isinstance(r, str)]


#: Obstacle meshes by name besides the catalogue (:func:`tamp.core.world.build_world`).
_FIXTURES = ("packing_box",)


def _count_entries(data: dict) -> int:
    obstacles = data.get("obstacles")
    objects = data.get("objects")
    return (len(obstacles) if isinstance(obstacles, list) else 0) + (
        len(objects) if isinstance(objects, dict) else 0
    )


def check_scene(
    text: str,
    label: str,
    base: Path | None,
    access: FileAccess,
    limits: Limits,
    uploads: dict[str, bytes] | None = None,
) -> None:
    """Check a scene's TOML: its size in objects, and every file it names (inside ``access``,
    present, within the size and face limits). ``base`` is the folder relative paths resolve
    against (None: an inline scene, whose relative paths must name ``uploads``).

    Raises:
        Refusal: 403, 404, 413 or 422 (the message names ``label`` and the key).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return  # the scene loader names the syntax error
    n = _count_entries(data)
    if n > limits.max_objects:
        raise Refusal(
            f"{label}: {n} objects and obstacles, more than the service's limit of "
            f"{limits.max_objects}",
            422,
        )
    for key, ref in _scene_refs(data):
        field = f"{label}: {key}"
        kind = _description_kind(key)
        if kind is None and not is_mesh_file(ref):
            fixtures = _FIXTURES if key.startswith("obstacles") else ()
            if ref not in CATALOGUE and ref not in fixtures:  # said without looking for a file
                raise Refusal(
                    f"{field}: unknown object {ref!r}; known objects: {', '.join(CATALOGUE)} "
                    f"(or a mesh file: {', '.join(MESH_SUFFIXES)})",
                    422,
                )
            continue
        relative = not ref.startswith(PACKAGE_SCHEME) and not Path(ref).is_absolute()
        if relative and base is None:
            if uploads is not None and ref in uploads:
                continue  # checked with the uploads
            raise Refusal(
                f"{field}: {ref!r} is a relative path, but an inline scene has no folder to "
                "resolve it against: upload the file (files) or name a published one "
                "(a package:// URL, or a path in a --data-root folder)",
                422,
            )
        try:
            if ref.startswith(PACKAGE_SCHEME):
                path = resolve_package_url(ref, field)
            elif relative:
                assert base is not None, "a relative path without a folder is refused above"
                path = base / ref
            else:
                path = Path(ref)
            path = check_access(path, field, access)
        except AccessDenied as exc:
            raise denied(exc) from None
        except InputError as exc:
            raise Refusal(str(exc), 422) from None
        kind = kind or "mesh file"
        content = _read_file(path, field, ref, limits, kind)
        if kind == "mesh file":
            check_mesh_content(field, content, path.suffix, limits)
        elif kind == "URDF":
            _check_urdf_meshes(content, path, field, access, limits)


def _check_urdf_meshes(
    content: bytes, urdf: Path, field: str, access: FileAccess, limits: Limits
) -> None:
    """Every mesh file a URDF names must be published and within the size limit, like the
    scene's own files (a URDF may not read the server's other files for its client)."""
    try:
        root = ET.fromstring(content)
    except ET.ParseError:
        return  # the robot loader names the syntax error
    for mesh in root.iter("mesh"):
        ref = mesh.get("filename", "")
        where = f"{field}: mesh {ref!r}"
        try:
            if ref.startswith(PACKAGE_SCHEME):
                path = resolve_package_url(ref, where)
            else:
                ref_path = Path(ref.removeprefix("file://"))
                path = ref_path if ref_path.is_absolute() else urdf.parent / ref_path
            path = check_access(path, where, access)
        except AccessDenied as exc:
            raise denied(exc) from None
        except InputError as exc:
            raise Refusal(str(exc), 422) from None
        if path.is_file() and path.stat().st_size > limits.max_file_bytes:
            raise too_large(where, limits.max_file_bytes)


def _check_time_limit(request, limits: Limits) -> None:
    t = getattr(request, "time_limit_s", None)
    if t is not None and t < limits.min_time_limit_s:
        raise Refusal(
            f"request: time_limit_s: {t:g} s is below the service's floor of "
            f"{limits.min_time_limit_s:g} s",
            422,
        )


def _check_pddl_text(field: str, text: str, limits: Limits) -> None:
    if len(text.encode("utf-8")) > limits.max_pddl_bytes:
        raise pddl_too_large(field, limits)


def _task_folder(published: Published, ref: str, limits: Limits) -> tuple[Path, Path, Path]:
    folder = published.locate(ref, "request: task")
    if not folder.is_dir():
        raise Refusal(f"request: task: task folder {ref!r} not found", 404)
    return folder / "domain.pddl", folder / "problem.pddl", folder / "scene.toml"


def admit(kind: str, request: ServiceRequest, published: Published, limits: Limits) -> None:
    """Check a request before it is queued (see the module docstring).

    Raises:
        Refusal: the first problem found, with its HTTP status.
    """
    _check_time_limit(request, limits)
    if kind == "solve":
        _admit_solve(request, published, limits)
    elif kind == "reorient":
        _admit_reorient(request, published, limits)
    elif kind == "validate":
        _admit_validate(request, published, limits)


def _admit_solve(request, published: Published, limits: Limits) -> None:
    if request.task is None and request.paths is None:
        uploads = decode_uploads(request.files, limits)
        _check_pddl_text("request: domain", request.domain or "", limits)
        _check_pddl_text("request: problem", request.problem or "", limits)
        _check_pddl_text("request: geometry", request.geometry or "", limits)
        check_scene(
            request.scene or "",
            f"{request.name}/scene.toml",
            None,
            published.access,
            limits,
            uploads,
        )
        return
    if request.task is not None:
        files: tuple[Path, ...] = _task_folder(published, request.task, limits)
        names = [f"{request.task}/{p.name}" for p in files]
        fields = ["request: task"] * 3
        declaration = files[0].parent / "geometry.toml"
        if declaration.is_file():
            ref = f"{request.task}/geometry.toml"
            _read_file(declaration, "request: task", ref, limits, "geometry file")
    else:
        p = request.paths
        names = [p.domain, p.problem, p.scene]
        fields = ["request: paths.domain", "request: paths.problem", "request: paths.scene"]
        files = tuple(published.locate(n, f) for n, f in zip(names, fields, strict=True))
        if p.geometry is not None:
            path = published.locate(p.geometry, "request: paths.geometry")
            _read_file(path, "request: paths.geometry", p.geometry, limits, "geometry file")
    kinds = ("PDDL file", "PDDL file", "scene file")
    contents = [
        _read_file(path, field, name, limits, kind)
        for path, field, name, kind in zip(files, fields, names, kinds, strict=True)
    ]
    text = contents[2].decode("utf-8", errors="replace")
    check_scene(text, names[2], files[2].parent, published.access, limits)


def _admit_reorient(request, published: Published, limits: Limits) -> None:
    if request.scene_path is None:
        uploads = decode_uploads(request.files, limits)
        check_scene(request.scene or "", "scene.toml", None, published.access, limits, uploads)
        return
    path = published.locate(request.scene_path, "request: scene_path")
    content = _read_file(path, "request: scene_path", request.scene_path, limits, "scene file")
    text = content.decode("utf-8", errors="replace")
    check_scene(text, request.scene_path, path.parent, published.access, limits)


def _admit_validate(request, published: Published, limits: Limits) -> None:
    base = None
    if request.base_dir is not None:
        base = published.locate(request.base_dir, "request: base_dir")
        if not base.is_dir():
            raise Refusal(f"request: base_dir: folder {request.base_dir!r} not found", 404)
    plan = request.plan
    robot = plan.get("robot") if isinstance(plan, dict) else None
    urdf = robot.get("urdf") if isinstance(robot, dict) else None
    if isinstance(urdf, str):
        field = "request: plan.robot.urdf"
        if not urdf.startswith(PACKAGE_SCHEME) and not Path(urdf).is_absolute() and base is None:
            raise Refusal(
                f"{field}: {urdf!r} is a relative path without base_dir: give a package:// "
                "URL or a published file",
                422,
            )
        try:
            if urdf.startswith(PACKAGE_SCHEME):
                path = resolve_package_url(urdf, field)
            elif Path(urdf).is_absolute():
                path = Path(urdf)
            else:
                assert base is not None, "a relative path without base_dir is refused above"
                path = base / urdf
            path = check_access(path, field, published.access)
        except AccessDenied as exc:
            raise denied(exc) from None
        except InputError as exc:
            raise Refusal(str(exc), 422) from None
        _read_file(path, field, urdf, limits, "URDF")
    _check_plan_geometry(plan, limits)


def _check_plan_geometry(plan: dict, limits: Limits) -> None:
    if not isinstance(plan, dict):
        return
    world = plan.get("world")
    if not isinstance(world, dict):
        world = {}
    bodies: list[tuple[str, object]] = []
    objects = plan.get("objects")
    if isinstance(objects, dict):
        bodies += [(f"plan.objects.{k}", v) for k, v in objects.items()]
    obstacles = world.get("obstacles")
    if isinstance(obstacles, list):
        bodies += [(f"plan.world.obstacles[{i}]", v) for i, v in enumerate(obstacles)]
    if len(bodies) > limits.max_objects:
        raise Refusal(
            f"request: plan: {len(bodies)} objects and obstacles, more than the service's "
            f"limit of {limits.max_objects}",
            422,
        )
    for field, body in bodies:
        geometry = body.get("geometry") if isinstance(body, dict) else None
        faces = geometry.get("faces") if isinstance(geometry, dict) else None
        if isinstance(faces, list) and len(faces) > limits.max_mesh_faces:
            raise Refusal(
                f"request: {field}.geometry: a mesh of {len(faces)} faces, more than the "
                f"service's limit of {limits.max_mesh_faces}",
                422,
            )
