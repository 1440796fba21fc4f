"""The files a request uploads (meshes, base64 in the request) and the checks of a mesh's
content: names, formats, sizes, faces (counted without building the mesh) and no references
to other files.
"""

from __future__ import annotations

import base64
import binascii
import json
import struct
from pathlib import Path

from tamp.formats import MESH_SUFFIXES
from tamp.tools.serve.limits import Limits, Refusal, too_large

__all__ = ["count_mesh_faces", "decode_uploads", "check_mesh_content"]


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
            raise too_large(f"request: files.{name}", limits.max_file_bytes)
        try:
            data = base64.b64decode(upload.data, validate=True)
        except (binascii.Error, ValueError):
            raise Refusal(f"request: files.{name}.data: not base64", 422) from None
        if len(data) > limits.max_file_bytes:
            raise too_large(f"request: files.{name}", limits.max_file_bytes)
        total += len(data)
        if total > limits.max_upload_bytes:
            raise Refusal(
                f"request: files: the uploads exceed the service's limit of "
                f"{limits.max_upload_bytes} bytes together",
                413,
            )
        check_mesh_content(f"request: files.{name}", data, Path(name).suffix, limits)
        out[name] = data
    return out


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


def check_mesh_content(field: str, data: bytes, suffix: str, limits: Limits) -> None:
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
