"""The one resolver of file references (:mod:`tamp.formats.paths`) as the CLI and the service use it,
and the service's checks that need no running service (:mod:`tamp.tools.serve.admit` and the modules it uses): published
roots, symlinks, package URLs, mesh face counts against trimesh, portable answers."""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import pytest

from lowlevel.errors import InputError
from tamp.core.scene import load_scene
from tamp.formats.paths import (
    AccessDenied,
    FileAccess,
    active_access,
    example_robot_data_share,
    resolve_package_url,
    resolve_reference,
    restricted,
)
from tamp.tools.serve.limits import Limits, Refusal
from tamp.tools.serve.models import Upload
from tamp.tools.serve.portable import Portable
from tamp.tools.serve.published import PROJECT_ROOT, Published
from tamp.tools.serve.uploads import count_mesh_faces, decode_uploads

LINK0 = "package://example-robot-data/robots/panda_description/meshes/collision/link0.stl"
SHARE = example_robot_data_share()
pytestmark = pytest.mark.skipif(SHARE is None, reason="example-robot-data is not installed")


def test_a_package_url_names_a_file_of_the_share_folder():
    path = resolve_package_url(LINK0)
    assert path.is_file() and path.is_relative_to(SHARE)
    assert path == (SHARE / LINK0.removeprefix("package://example-robot-data/")).resolve()


@pytest.mark.parametrize(
    "url",
    [
        "package://example-robot-data/../../../../etc/passwd",
        "package://example-robot-data/robots/../../../etc/passwd",
        "package://example-robot-data//etc/passwd",
    ],
)
def test_a_package_url_that_leaves_the_package_is_refused_even_in_the_cli(url):
    assert active_access() is None  # the CLI: no roots
    with pytest.raises(AccessDenied, match="leaves the example-robot-data package"):
        resolve_reference(url, None, field="robot.urdf")
    with pytest.raises(InputError, match="unknown package 'other'"):
        resolve_reference("package://other/x.urdf")


def test_the_cli_reads_any_local_file(tmp_path):
    outside = tmp_path / "mine.stl"
    outside.write_bytes(b"solid x\nendsolid x\n")
    assert resolve_reference("mine.stl", tmp_path) == outside.resolve()
    assert resolve_reference(str(outside)) == outside.resolve()


def test_an_access_allows_its_roots_after_following_symlinks(tmp_path):
    root = tmp_path / "root"
    (root / "sub").mkdir(parents=True)
    (root / "sub" / "a.stl").write_text("x")
    (root / "out").symlink_to(tmp_path)  # a symlink out of the root
    (root / "in").symlink_to(root / "sub")  # and one that stays inside
    access = FileAccess.of([root])
    assert access.allows(root / "sub" / "a.stl") and access.allows(root / "in" / "a.stl")
    assert access.allows(root / "sub" / "missing.stl")  # inside, whether or not it exists
    assert not access.allows(root / "out" / "root" / ".." / "x")
    assert not access.allows(root / ".." / "x") and not access.allows("/etc/passwd")
    with restricted(access):
        assert resolve_reference("in/a.stl", root) == (root / "sub" / "a.stl").resolve()
        for ref in ("out/x.stl", "../x.stl", "/etc/passwd"):
            with pytest.raises(AccessDenied) as info:
                resolve_reference(ref, root, field="objects.a.mesh")
            assert str(info.value).startswith("objects.a.mesh: not a file this service may read")
            assert ref not in str(info.value) and str(tmp_path) not in str(info.value)
    assert active_access() is None


def test_a_scene_names_package_url_meshes(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(
        '[[obstacles]]\nname = "base"\nmesh = "' + LINK0 + '"\npose = { xyz = [1, 1, 0] }\n'
        '[objects.a]\nmesh = "puzzle_l"\nstart = { xyz = [0.4, 0, 0] }\n'
    )
    (obstacle,) = load_scene(scene).obstacles
    assert Path(obstacle.mesh) == resolve_package_url(LINK0)
    scene.write_text(
        scene.read_text().replace("example-robot-data/robots", "example-robot-data/..")
    )
    with pytest.raises(AccessDenied, match=r"obstacles\[0\]\.mesh: the package URL leaves"):
        load_scene(scene)


def test_published_paths_resolve_in_the_data_roots_then_the_project(tmp_path):
    (tmp_path / "tasks" / "t").mkdir(parents=True)
    published = Published.of([tmp_path])
    assert published.locate("tasks/t", "request: task") == (tmp_path / "tasks" / "t").resolve()
    assert published.locate("domains/packing", "request: task") == (
        PROJECT_ROOT / "domains" / "packing"
    )
    assert published.locate(LINK0, "request: task") == resolve_package_url(LINK0)
    for ref in ("/etc", "../x", "tasks/../../x", str(PROJECT_ROOT / "tamp")):
        with pytest.raises(Refusal) as info:
            published.locate(ref, "request: task")
        assert info.value.status == 403 and str(info.value).startswith("request: task: not a")
    with pytest.raises(InputError, match="--data-root .*: not a folder"):
        Published.of([tmp_path / "missing"])


@pytest.mark.parametrize("fmt", ["stl", "obj", "ply", "off", "glb"])
def test_face_counts_are_those_trimesh_reads(fmt, tmp_path):
    import trimesh

    from midlevel.objects import load_object

    mesh = load_object("wrench").mesh
    data = mesh.export(file_type=fmt)
    data = data if isinstance(data, bytes) else data.encode()
    path = tmp_path / f"m.{fmt}"
    path.write_bytes(data)
    expected = len(trimesh.load(path, force="mesh", process=False).faces)
    assert count_mesh_faces(data, f".{fmt}") == expected
    if fmt == "stl":
        ascii_stl = trimesh.exchange.stl.export_stl_ascii(mesh).encode()
        assert count_mesh_faces(ascii_stl, ".stl") == len(mesh.faces)


def test_uploads_are_checked_before_they_are_written():
    limits = Limits(max_file_bytes=1000, max_upload_bytes=1500, max_mesh_faces=10)
    small = base64.b64encode(b"solid x\nendsolid x\n").decode()
    ok = decode_uploads({"parts/a.stl": Upload(format="stl", data=small)}, limits)
    assert ok == {"parts/a.stl": b"solid x\nendsolid x\n"}
    cases = {
        "../a.stl": (small, 422, "not a file name"),
        "a/../b.stl": (small, 422, "not a file name"),
        "a.txt": (small, 422, "only meshes"),
        "big.stl": (base64.b64encode(b"x" * 1001).decode(), 413, "file limit of 1000"),
        "bad.stl": ("%%%", 422, "not base64"),
    }
    for name, (data, status, text) in cases.items():
        with pytest.raises(Refusal, match=text) as info:
            decode_uploads({name: Upload(format="stl", data=data)}, limits)
        assert info.value.status == status, name
    many = np.zeros(11 * 50 + 84, dtype=np.uint8).tobytes()
    many = many[:80] + (11).to_bytes(4, "little") + many[84:]
    with pytest.raises(Refusal, match="a mesh of 11 faces") as info:
        decode_uploads(
            {"m.stl": Upload(format="stl", data=base64.b64encode(many).decode())}, limits
        )
    assert info.value.status == 422


def test_meshes_that_name_other_files_are_refused():
    import json
    import struct

    limits = Limits()
    obj = b"mtllib ../../../../etc/passwd\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    gltf = json.dumps({"buffers": [{"uri": "../../etc/passwd", "byteLength": 10}]}).encode()
    gltf += b" " * (-len(gltf) % 4)
    glb = b"glTF" + struct.pack("<II", 2, 20 + len(gltf)) + struct.pack("<I", len(gltf))
    glb += b"JSON" + gltf
    for name, data in (("a.obj", obj), ("a.glb", glb)):
        upload = Upload(format=name[-3:], data=base64.b64encode(data).decode())
        with pytest.raises(Refusal, match="the mesh names other files") as info:
            decode_uploads({name: upload}, limits)
        assert info.value.status == 422
    clean = obj.replace(b"mtllib ../../../../etc/passwd\n", b"")
    upload = Upload(format="obj", data=base64.b64encode(clean).decode())
    assert decode_uploads({"a.obj": upload}, limits) == {"a.obj": clean}


def test_answers_are_made_portable(tmp_path):
    published = Published.of([tmp_path])
    portable = Portable.of(published, tmp_path / "job-1")
    text = (
        f"{tmp_path}/job-1/task/scene.toml, {SHARE}/robots/x.urdf, {tmp_path}/mine.stl, "
        f"{PROJECT_ROOT}/domains/packing"
    )
    assert portable.text(text) == (
        "inline:task/scene.toml, package://example-robot-data/robots/x.urdf, mine.stl, "
        "domains/packing"
    )
    body = ('{"detail": "' + text + '", "n": [1, 2]}').encode()
    assert (
        portable.json_bytes(body)
        == ('{"detail": "' + portable.text(text) + '", "n": [1, 2]}').encode()
    )
