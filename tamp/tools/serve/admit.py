"""What the planning service lets a request read and do, checked before it is queued.

* :class:`Limits`: file and upload sizes, mesh faces, objects per scene, PDDL size and the floor
  on ``time_limit_s`` (``tamp serve`` options); a request beyond one is refused up front (413
  for sizes, 422 for counts), never discovered by a worker running out of time or memory.
* :class:`Published`: the files the service publishes (its catalogue, the shipped robots and
  domains, the operator's ``--data-root`` folders) as a :class:`~tamp.formats.paths.FileAccess`, and
  how a client's path is found in them (:meth:`Published.locate`: a relative path is looked
  up in the data roots, then in the project folder; every path, ``package://`` URLs included,
  must stay inside a root after following symlinks, else 403 naming the field).
* :func:`admit`: the checks of one request (every path field, every file a scene names, the
  sizes and counts), raising :class:`Refusal` with the HTTP status.
* :class:`Portable`: rewrites server paths in answers to what clients know (``inline:`` for
  the request's own files, ``package://example-robot-data/...``, paths relative to a data root
  or the project folder, ``<site-packages>``).
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import site
import struct
import sys
import sysconfig
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from lowlevel.errors import InputError
from tamp.formats import MESH_SUFFIXES, is_mesh_file
from tamp.formats.paths import (
    PACKAGE_SCHEME,
    AccessDenied,
    FileAccess,
    check_access,
    example_robot_data_share,
    resolve_package_url,
)

__all__ = [
    "Limits",
    "Refusal",
    "Published",
    "Portable",
    "admit",
    "count_mesh_faces",
    "decode_uploads",
    "PROJECT_ROOT",
]

#: The folder holding ``domains/`` and ``examples/`` (client paths relative to it are found).
PROJECT_ROOT = Path(__file__).resolve().parents[3]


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


def _denied(exc: AccessDenied) -> Refusal:
    return Refusal(str(exc), 403)


# --------------------------------------------------------------------------------------------
# published files
# --------------------------------------------------------------------------------------------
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
            raise _denied(exc) from None
        except InputError as exc:
            raise Refusal(str(exc), 422) from None


# --------------------------------------------------------------------------------------------
# meshes
# --------------------------------------------------------------------------------------------
def _glb_faces(data: bytes) -> int | None:
    if len(data) < 20 or data[:4] != b"glTF":
        return None
    length, kind = struct.unpack_from("<I4s", data, 12)
    if kind != b"JSON":
        return None
    try:
        gltf = json.loads(data[20 : 20 + length])
        accessors = gltf.get("accessors", [])
        faces = 0
        for mesh in gltf.get("meshes", []):
            for prim in mesh.get("primitives", []):
                index = prim.get("indices", prim.get("attributes", {}).get("POSITION"))
                faces += int(accessors[index]["count"]) // 3
        return faces
    except (ValueError, KeyError, IndexError, TypeError, AttributeError):
        return None


def _header_count(data: bytes, key: bytes) -> int | None:
    """The number after ``key`` in a PLY header (``element face N``)."""
    head = data[:4096]
    at = head.find(key)
    if at < 0:
        return None
    tokens = head[at + len(key) :].split(None, 1)
    return int(tokens[0]) if tokens and tokens[0].isdigit() else None


def _off_faces(data: bytes) -> int | None:
    lines = (ln.strip() for ln in data[:4096].splitlines())
    tokens: list[bytes] = []
    for line in lines:
        if not line or line.startswith(b"#"):
            continue
        tokens += line.split()
        if tokens and tokens[0].endswith(b"OFF"):
            tokens = tokens[1:]
        if len(tokens) >= 2:
            return int(tokens[1]) if tokens[1].isdigit() else None
    return None


def count_mesh_faces(data: bytes, suffix: str) -> int | None:
    """The number of faces of a mesh file's content (``suffix``: ``.stl``, ``.obj``, ``.ply``,
    ``.off``, ``.glb``), read from its header or by counting face records (no mesh is built);
    None when the content does not say (the mesh loader then names the problem)."""
    suffix = suffix.lower()
    if suffix == ".stl":
        if len(data) >= 84:
            (n,) = struct.unpack_from("<I", data, 80)
            if len(data) == 84 + 50 * n:
                return n
        return data.count(b"endfacet")
    if suffix == ".obj":
        return data.count(b"\nf ") + data.startswith(b"f ")
    if suffix == ".ply":
        return _header_count(data, b"element face")
    if suffix == ".off":
        return _off_faces(data)
    if suffix == ".glb":
        return _glb_faces(data)
    return None


# --------------------------------------------------------------------------------------------
# uploads
# --------------------------------------------------------------------------------------------
def _check_upload_name(name: str) -> None:
    parts = name.split("/")
    if (
        not name
        or name.startswith("/")
        or any(not p or set(p) <= {"."} for p in parts)
        or any(not all(c.isalnum() or c in "_.-" for c in p) for p in parts)
    ):
        raise Refusal(
            f"request: files: {name!r} is not a file name (relative, parts of letters, digits "
            "and _ . -; no '.' or '..')",
            422,
        )
    if not name.lower().endswith(MESH_SUFFIXES):
        raise Refusal(
            f"request: files: {name!r}: only meshes are uploaded ({', '.join(MESH_SUFFIXES)})",
            422,
        )


def decode_uploads(files: dict | None, limits: Limits) -> dict[str, bytes]:
    """The uploaded files of a request (name -> bytes), checked: names, formats, sizes, faces.

    Raises:
        Refusal: 422 a bad name, format or base64, or too many faces; 413 too large.
    """
    out: dict[str, bytes] = {}
    total = 0
    for name, upload in (files or {}).items():
        _check_upload_name(name)
        if not name.lower().endswith("." + upload.format):
            raise Refusal(
                f"request: files.{name}: the name does not end in its format .{upload.format}",
                422,
            )
        if len(upload.data) > 4 * (limits.max_file_bytes // 3 + 1):
            raise _too_large(f"request: files.{name}", limits.max_file_bytes)
        try:
            data = base64.b64decode(upload.data, validate=True)
        except (binascii.Error, ValueError):
            raise Refusal(f"request: files.{name}.data: not base64", 422) from None
        if len(data) > limits.max_file_bytes:
            raise _too_large(f"request: files.{name}", limits.max_file_bytes)
        total += len(data)
        if total > limits.max_upload_bytes:
            raise Refusal(
                f"request: files: the uploads exceed the service's limit of "
                f"{limits.max_upload_bytes} bytes together",
                413,
            )
        _check_faces(f"request: files.{name}", data, Path(name).suffix, limits)
        out[name] = data
    return out


def _too_large(field: str, limit: int) -> Refusal:
    return Refusal(f"{field}: larger than the service's file limit of {limit} bytes", 413)


def _external_references(data: bytes, suffix: str) -> bool:
    """Whether a mesh file names other files, which the mesh loader would read: an OBJ's
    material library (``mtllib``), a GLB's buffers or images by URI (other than ``data:``)."""
    suffix = suffix.lower()
    if suffix == ".obj":
        return b"mtllib" in data
    if suffix == ".glb" and len(data) >= 20 and data[:4] == b"glTF":
        (length,) = struct.unpack_from("<I", data, 12)
        try:
            gltf = json.loads(data[20 : 20 + length])
        except ValueError:
            return False  # the loader names the broken file
        entries = [*gltf.get("buffers", []), *gltf.get("images", [])]
        return any(
            isinstance(e, dict) and not str(e.get("uri", "data:")).startswith("data:")
            for e in entries
        )
    return False


def _check_faces(field: str, data: bytes, suffix: str, limits: Limits) -> None:
    """A mesh's content: no references to other files (422), at most ``max_mesh_faces``."""
    if _external_references(data, suffix):
        raise Refusal(
            f"{field}: the mesh names other files (an OBJ's mtllib, a GLB's buffer or image "
            "URIs), which the service does not read: send a self-contained mesh",
            422,
        )
    faces = count_mesh_faces(data, suffix)
    if faces is not None and faces > limits.max_mesh_faces:
        raise Refusal(
            f"{field}: a mesh of {faces} faces, more than the service's limit of "
            f"{limits.max_mesh_faces}",
            422,
        )


# --------------------------------------------------------------------------------------------
# the checks of a request
# --------------------------------------------------------------------------------------------
def _read_file(path: Path, field: str, client_name: str, limits: Limits, kind: str) -> bytes:
    """A published file's content, at most ``max_file_bytes``: 404 missing, 413 too large."""
    if not path.is_file():
        raise Refusal(f"{field}: {kind} {client_name!r} not found", 404)
    size = path.stat().st_size
    if size > limits.max_file_bytes:
        raise _too_large(field, limits.max_file_bytes)
    if kind == "PDDL file" and size > limits.max_pddl_bytes:
        raise _pddl_too_large(field, limits)
    with open(path, "rb") as f:
        return f.read(limits.max_file_bytes + 1)


def _pddl_too_large(field: str, limits: Limits) -> Refusal:
    return Refusal(
        f"{field}: a PDDL text larger than the service's limit of {limits.max_pddl_bytes} bytes",
        413,
    )


def _scene_refs(data: dict) -> list[tuple[str, str]]:
    """``(key, reference)`` of every file a scene's TOML names."""
    refs: list[tuple[str, object]] = []
    robot = data.get("robot")
    if isinstance(robot, dict) and robot.get("urdf") is not None:
        refs.append(("robot.urdf", robot.get("urdf")))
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
    from midlevel.catalogue import CATALOGUE

    for key, ref in _scene_refs(data):
        field = f"{label}: {key}"
        if key != "robot.urdf" and not is_mesh_file(ref):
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
            else:
                path = Path(ref) if not relative else base / ref
            path = check_access(path, field, access)
        except AccessDenied as exc:
            raise _denied(exc) from None
        except InputError as exc:
            raise Refusal(str(exc), 422) from None
        kind = "URDF" if key == "robot.urdf" else "mesh file"
        content = _read_file(path, field, ref, limits, kind)
        if kind == "mesh file":
            _check_faces(field, content, path.suffix, limits)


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
        raise _pddl_too_large(field, limits)


def _task_folder(published: Published, ref: str, limits: Limits) -> tuple[Path, Path, Path]:
    folder = published.locate(ref, "request: task")
    if not folder.is_dir():
        raise Refusal(f"request: task: task folder {ref!r} not found", 404)
    return folder / "domain.pddl", folder / "problem.pddl", folder / "scene.toml"


def admit(kind: str, request, published: Published, limits: Limits) -> None:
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
        files = _task_folder(published, request.task, limits)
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
            else:
                path = Path(urdf) if Path(urdf).is_absolute() else base / urdf
            path = check_access(path, field, published.access)
        except AccessDenied as exc:
            raise _denied(exc) from None
        except InputError as exc:
            raise Refusal(str(exc), 422) from None
        _read_file(path, field, urdf, limits, "URDF")
    _check_plan_geometry(plan, limits)


def _check_plan_geometry(plan: dict, limits: Limits) -> None:
    if not isinstance(plan, dict):
        return
    world = plan.get("world") if isinstance(plan.get("world"), dict) else {}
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


# --------------------------------------------------------------------------------------------
# portable answers
# --------------------------------------------------------------------------------------------
def _python_folders() -> list[str]:
    folders = set()
    with_site = getattr(site, "getsitepackages", lambda: [])()
    for p in [
        *with_site,
        sysconfig.get_paths().get("purelib"),
        sysconfig.get_paths().get("platlib"),
    ]:
        if p:
            folders.add(str(Path(p).resolve()))
    return sorted(folders)


@dataclass(frozen=True)
class Portable:
    """Rewrites server paths in answer texts (see the module docstring).

    Attributes:
        replacements: ``(server prefix, portable prefix)``, longest prefix first.
    """

    replacements: tuple[tuple[str, str], ...]

    @classmethod
    def of(cls, published: Published, request_folder: Path | None = None) -> Portable:
        pairs: list[tuple[str, str]] = []
        if request_folder is not None:
            pairs.append((f"{request_folder}{os.sep}", "inline:"))
            pairs.append((f"{request_folder.resolve()}{os.sep}", "inline:"))
        share = example_robot_data_share()
        if share is not None:
            pairs.append((f"{share}{os.sep}", f"{PACKAGE_SCHEME}example-robot-data/"))
        pairs += [(f"{r}{os.sep}", "") for r in published.data_roots]
        pairs.append((f"{PROJECT_ROOT}{os.sep}", ""))
        pairs += [(f"{p}{os.sep}", "<site-packages>/") for p in _python_folders()]
        pairs.append((f"{Path(sys.prefix).resolve()}{os.sep}", "<python>/"))
        pairs.sort(key=lambda kv: -len(kv[0]))
        return cls(tuple(pairs))

    def text(self, text: str) -> str:
        """``text`` with every server prefix replaced."""
        for server, portable in self.replacements:
            if server in text:
                text = text.replace(server, portable)
        return text

    def json_bytes(self, body: bytes) -> bytes:
        """A JSON answer's bytes with every server prefix replaced (in its strings)."""
        text = body.decode("utf-8")
        for server, portable in self.replacements:
            escaped = json.dumps(server)[1:-1]
            if escaped in text:
                text = text.replace(escaped, json.dumps(portable)[1:-1])
        return text.encode("utf-8")
