"""A parallel gripper from its own URDF: the derived stroke, closing axis, TCP and finger poses
against an independent reading of the URDF (plain XML and numpy), both mimic conventions,
primitives and scaled meshes, the errors, and grasps planned with the example gripper."""

from __future__ import annotations

import runpy
import xml.etree.ElementTree as ET
from pathlib import Path

import fcl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from lowlevel.errors import InputError
from lowlevel.robot_loading import example_robot_data_dir
from lowlevel.robots import load_robot
from midlevel.grasps import plan_grasps
from midlevel.gripper import JAW_AXIS, PAD_COMPLIANCE, Gripper, get_gripper
from midlevel.gripper_urdf import enclosing_package_resolver, load_gripper_urdf
from midlevel.objects import load_object
from midlevel.panda_hand import PANDA_MAX_WIDTH, panda_hand
from tamp.core.robot_setup import hand_tool

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "robots" / "grippers" / "parallel_gripper_85"
EXAMPLE_URDF = EXAMPLE / "urdf" / "parallel_gripper_85.urdf"


def _example(**kwargs) -> Gripper:
    kwargs.setdefault("tcp_frame", "tcp")
    return load_gripper_urdf(
        EXAMPLE_URDF, resolve_package=lambda name: {"parallel_gripper_85": EXAMPLE}[name], **kwargs
    )


# --------------------------------------------------------------------------------------------
# an independent reading of a URDF: XML and numpy only
# --------------------------------------------------------------------------------------------
def _attr(elem: ET.Element, path: str, name: str) -> str:
    """Attribute ``name`` of the child at ``path`` (``"."``: the element itself)."""
    child = elem.find(path)
    assert child is not None and child.get(name) is not None, (path, name)
    return str(child.get(name))


def _origin(elem: ET.Element) -> np.ndarray:
    T = np.eye(4)
    o = elem.find("origin")
    if o is not None:
        T[:3, :3] = Rotation.from_euler(
            "xyz", [float(v) for v in o.get("rpy", "0 0 0").split()]
        ).as_matrix()
        T[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
    return T


class _Reading:
    """Joint origins, axes, limits and collision boxes of a URDF, read directly."""

    def __init__(self, path: Path) -> None:
        root = ET.parse(path).getroot()
        self.joints = {_attr(j, ".", "name"): j for j in root.findall("joint")}
        self.links = {_attr(link, ".", "name"): link for link in root.findall("link")}
        self.parent = {_attr(j, "child", "link"): j for j in self.joints.values()}

    def T_root(self, link: str) -> np.ndarray:
        """The link in the root frame, every joint at 0."""
        T = np.eye(4)
        while link in self.parent:
            j = self.parent[link]
            T = _origin(j) @ T
            link = _attr(j, "parent", "link")
        return T

    def axis_root(self, joint: str) -> np.ndarray:
        j = self.joints[joint]
        a = np.array([float(v) for v in _attr(j, "axis", "xyz").split()])
        return self.T_root(_attr(j, "child", "link"))[:3, :3] @ (a / np.linalg.norm(a))

    def limits(self, joint: str) -> tuple[float, float]:
        j = self.joints[joint]
        return float(_attr(j, "limit", "lower")), float(_attr(j, "limit", "upper"))

    def boxes(self, link: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """(T_root_box at joint value 0, extents) of the link's collision boxes."""
        out = []
        for c in self.links[link].findall("collision"):
            box = c.find("geometry/box")
            if box is not None:
                ext = np.array([float(v) for v in _attr(box, ".", "size").split()])
                out.append((self.T_root(link) @ _origin(c), ext))
        return out


def _palm_stl() -> trimesh.Trimesh:
    """The example's palm mesh as the STL holds it (millimetres)."""
    mesh = trimesh.load(EXAMPLE / "meshes" / "palm.stl", force="mesh")
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh


def _box_corners(T: np.ndarray, ext: np.ndarray) -> np.ndarray:
    c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * ext / 2
    return c @ T[:3, :3].T + T[:3, 3]


def _finger_at(reading: _Reading, joint: str, mimic_value: float, link: str):
    """The finger's boxes in the root frame with its joint at ``mimic_value``."""
    a = reading.axis_root(joint)
    out = []
    for T, ext in reading.boxes(link):
        T = T.copy()
        T[:3, 3] += mimic_value * a
        out.append((T, ext))
    return out


# --------------------------------------------------------------------------------------------
# the example gripper
# --------------------------------------------------------------------------------------------
def test_example_stroke_axis_and_tcp_agree_with_the_urdf():
    g = _example()
    r = _Reading(EXAMPLE_URDF)
    lo, hi = r.limits("finger_left_joint")
    a = r.axis_root("finger_left_joint")
    widths = []
    for q in (lo, hi):
        left = np.vstack(
            [_box_corners(*b) for b in _finger_at(r, "finger_left_joint", q, "finger_left")]
        )
        # finger_right_joint mimics with multiplier 1 along its own (flipped) axis
        right = np.vstack(
            [_box_corners(*b) for b in _finger_at(r, "finger_right_joint", q, "finger_right")]
        )
        widths.append(float((left @ a).min() - (right @ a).max()))
    assert g.min_width == pytest.approx(max(0.0, min(widths)), abs=1e-12)
    assert g.max_width == pytest.approx(max(widths), abs=1e-12)
    assert g.max_width == pytest.approx(0.085, abs=1e-12)
    # the TCP is the tcp link, its y the closing axis
    assert np.allclose(g.T_mount_tcp, r.T_root("tcp"), atol=1e-12)
    assert abs(float(g.T_mount_tcp[:3, :3] @ JAW_AXIS @ a)) == pytest.approx(1.0)
    # the pads: 24 mm long (the pad box, symmetric about the TCP) and 20 mm wide
    (T_pad, ext_pad) = r.boxes("finger_left")[1]
    pad_z = T_pad[2, 3] + np.array([-1, 1]) * ext_pad[2] / 2 - r.T_root("tcp")[2, 3]
    assert g.finger_length == pytest.approx(2 * min(-pad_z[0], pad_z[1]), abs=1e-12)
    assert g.pad_width == pytest.approx(ext_pad[0], abs=1e-12)


@pytest.mark.parametrize("width", [0.0, 0.013, 0.05, 0.085])
def test_example_finger_poses_agree_with_the_joint_origins(width):
    g = _example()
    r = _Reading(EXAMPLE_URDF)
    T_tcp_root = np.linalg.inv(r.T_root("tcp"))
    q = width / 2  # each pad is at y = 0 at joint value 0 (checked in the test above)
    expected = {}
    for side, joint in (("left", "finger_left_joint"), ("right", "finger_right_joint")):
        for name, (T, _) in zip(
            ("body", "pad"), _finger_at(r, joint, q, f"finger_{side}"), strict=True
        ):
            expected[f"finger_{side}/{name}"] = T_tcp_root @ T
    expected["base_link"] = T_tcp_root
    poses = dict(zip((p.name for p in g.parts), g.part_poses(width), strict=True))
    assert set(poses) == set(expected)
    for name, T in expected.items():
        assert np.allclose(poses[name], T, atol=1e-12), name
    signs = {p.name: p.finger_sign for p in g.parts}
    assert signs == {
        "base_link": 0, "finger_left/body": 1, "finger_left/pad": 1,
        "finger_right/body": -1, "finger_right/pad": -1,
    }  # fmt: skip


def test_example_palm_is_the_scaled_stl_and_the_fingers_meet_the_convention():
    g = _example()
    palm = _palm_stl()
    part = next(p for p in g.parts if p.name == "base_link")
    assert np.allclose(part.vertices, palm.vertices * 0.001, atol=1e-12)
    for width in (0.0, 0.03, g.max_width):
        P = {
            s: np.vstack(
                [p.vertices @ T[:3, :3].T + T[:3, 3]
                 for p, T in zip(g.parts, g.part_poses(width), strict=True) if p.finger_sign == s]
            )
            for s in (1, -1)
        }  # fmt: skip
        assert P[1][:, 1].min() == pytest.approx(width / 2, abs=1e-12)
        assert P[-1][:, 1].max() == pytest.approx(-width / 2, abs=1e-12)
        for f in P.values():
            assert f[:, 2].min() <= -g.finger_length / 2 + 1e-12
            assert f[:, 2].max() >= g.finger_length / 2 - 1e-12


def test_derived_tcp_is_the_pads_centre():
    g = _example(tcp_frame=None)
    r = _Reading(EXAMPLE_URDF)
    T_pad, ext = r.boxes("finger_left")[1]
    assert np.allclose(g.T_mount_tcp[:3, :3], np.eye(3), atol=1e-12)
    assert np.allclose(g.T_mount_tcp[:3, 3], [0.0, 0.0, T_pad[2, 3]], atol=1e-12)
    assert g.finger_length == pytest.approx(ext[2], abs=1e-12)


def test_enclosing_package_resolver_finds_the_urdfs_own_package():
    resolve = enclosing_package_resolver(EXAMPLE_URDF)
    assert resolve("parallel_gripper_85") == EXAMPLE.resolve()
    g = load_gripper_urdf(EXAMPLE_URDF, tcp_frame="tcp", resolve_package=resolve)
    assert np.allclose(g.T_mount_tcp, _example().T_mount_tcp)
    with pytest.raises(InputError, match="other_pkg"):
        resolve("other_pkg")


def test_the_committed_palm_is_what_make_meshes_writes():
    module = runpy.run_path(str(EXAMPLE.parent / "make_meshes.py"))
    made = module["palm_mesh"]()
    palm = _palm_stl()
    assert np.allclose(np.sort(made.vertices, axis=0), np.sort(palm.vertices, axis=0), atol=1e-4)
    assert palm.is_watertight and len(palm.faces) == len(made.faces)


# --------------------------------------------------------------------------------------------
# URDFs written here: conventions, frames, geometry
# --------------------------------------------------------------------------------------------
def _write(
    tmp_path: Path,
    *,
    convention: str = "flip",
    body_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
    body_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
    tcp: bool = True,
    gap: float = 0.0,
    limits: str = 'lower="0" upper="0.04"',
    palm: str = '<box size="0.05 0.1 0.04"/>',
    palm_origin: str = '<origin xyz="0 0 0.02"/>',
    extra: str = "",
) -> Path:
    """A two-finger gripper: base_link -> (fixed, body_rpy/xyz) body holding the palm; fingers
    on prismatic joints at z = 0.05 in the body, pads ``gap / 2`` off the centre at 0.

    ``convention``: ``flip`` (right axis -y, mimic multiplier 1), ``negative`` (right axis +y,
    multiplier -1), ``independent`` (right axis -y, no mimic)."""
    right_axis = "0 1 0" if convention == "negative" else "0 -1 0"
    mimic = {
        "flip": '<mimic joint="left_joint" multiplier="1"/>',
        "negative": '<mimic joint="left_joint" multiplier="-1"/>',
        "independent": "",
    }[convention]
    h = gap / 2
    tcp_xml = (
        '<link name="tcp"/><joint name="tcp_joint" type="fixed"><parent link="body"/>'
        '<child link="tcp"/><origin xyz="0 0 0.09"/></joint>'
        if tcp
        else ""
    )
    text = f"""<?xml version="1.0"?>
<robot name="test_gripper">
  <link name="base_link"/>
  <link name="body"><collision>{palm_origin}<geometry>{palm}</geometry></collision></link>
  <joint name="mount" type="fixed"><parent link="base_link"/><child link="body"/>
    <origin xyz="{" ".join(map(str, body_xyz))}" rpy="{" ".join(map(str, body_rpy))}"/></joint>
  {tcp_xml}
  <link name="left"><collision><origin xyz="0 {h + 0.005} 0.04"/>
    <geometry><box size="0.02 0.01 0.04"/></geometry></collision></link>
  <joint name="left_joint" type="prismatic"><parent link="body"/><child link="left"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 1 0"/><limit {limits} effort="1" velocity="1"/></joint>
  <link name="right"><collision><origin xyz="0 {-h - 0.005} 0.04"/>
    <geometry><box size="0.02 0.01 0.04"/></geometry></collision></link>
  <joint name="right_joint" type="prismatic"><parent link="body"/><child link="right"/>
    <origin xyz="0 0 0.05"/><axis xyz="{right_axis}"/><limit {limits} effort="1" velocity="1"/>
    {mimic}</joint>
  {extra}
</robot>
"""
    path = tmp_path / "gripper.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize("convention", ["flip", "negative", "independent"])
@pytest.mark.parametrize(
    ("rpy", "xyz"),
    [((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ((0.3, -0.5, 1.2), (0.01, -0.02, 0.03))],
)
def test_mimic_conventions_and_a_turned_mount(tmp_path, convention, rpy, xyz):
    path = _write(tmp_path, convention=convention, body_rpy=rpy, body_xyz=xyz, gap=0.006)
    g = load_gripper_urdf(path, tcp_frame="tcp")
    T_root_body = np.eye(4)
    T_root_body[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T_root_body[:3, 3] = xyz
    T_root_tcp = T_root_body.copy()
    T_root_tcp[:3, 3] += T_root_body[:3, 2] * 0.09
    assert np.allclose(g.T_mount_tcp, T_root_tcp, atol=1e-12)
    # the pads are 6 mm apart at joint value 0 and each travels 0..40 mm
    assert g.min_width == pytest.approx(0.006, abs=1e-12)
    assert g.max_width == pytest.approx(0.086, abs=1e-12)
    for width in (0.006, 0.05):
        q = (width - 0.006) / 2
        for link, sign in (("left", 1), ("right", -1)):
            part = next(p for p in g.parts if p.name == link)
            assert part.finger_sign == sign
            # the box centre, body frame: joint origin + box origin, moved by q outwards
            centre_body = np.array([0.0, sign * (0.003 + 0.005 + q), 0.05 + 0.04, 1.0])
            centre_tcp = np.linalg.inv(T_root_tcp) @ T_root_body @ centre_body
            pose = g.part_poses(width)[g.parts.index(part)]
            assert np.allclose(pose[:3, 3], centre_tcp[:3], atol=1e-12)
            assert np.allclose(pose[:3, :3], np.eye(3), atol=1e-12)


def test_a_stated_tcp_moves_onto_the_pads_mid_plane_and_keeps_its_approach(tmp_path):
    path = _write(tmp_path, tcp=False)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", np.pi).as_matrix()  # y against the joint axis
    T[:3, 3] = [0.002, 0.0004, 0.09]
    g = load_gripper_urdf(path, T_root_tcp=T)
    assert np.allclose(g.T_mount_tcp[:3, :3], T[:3, :3], atol=1e-12)
    assert np.allclose(g.T_mount_tcp[:3, 3], [0.002, 0.0, 0.09], atol=1e-12)
    # the TCP frame's +y finger is now the URDF's "right" one
    assert {p.name: p.finger_sign for p in g.parts}["right"] == 1


def test_primitives_and_a_scaled_mesh(tmp_path):
    path = _write(tmp_path, palm='<cylinder radius="0.03" length="0.04"/>')
    g = load_gripper_urdf(path)
    palm = g.parts[[p.name for p in g.parts].index("body")]
    r = np.linalg.norm(palm.vertices[:, :2], axis=1)
    assert r.max() == pytest.approx(0.03, abs=1e-12) and not palm.is_box
    assert np.ptp(palm.vertices[:, 2]) == pytest.approx(0.04, abs=1e-12)

    g = load_gripper_urdf(_write(tmp_path, palm='<sphere radius="0.025"/>'))
    palm = g.parts[[p.name for p in g.parts].index("body")]
    assert np.linalg.norm(palm.vertices, axis=1) == pytest.approx(0.025, abs=1e-12)

    # a unit cube in "cm", stretched, next to the URDF (a relative file name)
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(tmp_path / "cube.stl")
    mesh = '<mesh filename="cube.stl" scale="0.04 0.08 0.02"/>'
    g = load_gripper_urdf(_write(tmp_path, palm=mesh))
    palm = g.parts[[p.name for p in g.parts].index("body")]
    assert np.allclose(np.ptp(palm.vertices, axis=0), [0.04, 0.08, 0.02], atol=1e-12)
    T = g.part_poses(0.0)[g.parts.index(palm)]
    world = palm.vertices @ T[:3, :3].T + T[:3, 3]
    # body z = 0.02 in the TCP frame (z = 0.09 in the body) is at -0.07
    assert world[:, 2].min() == pytest.approx(0.02 - 0.01 - 0.09, abs=1e-12)
    # and the box fingers are box parts
    assert all(p.is_box for p in g.parts if p.finger_sign)


def test_a_stated_tcp_turns_about_its_approach_to_the_closing_axis(tmp_path):
    path = _write(tmp_path, tcp=False)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xz", [0.2, np.pi / 2]).as_matrix()
    T[:3, 3] = [0.0, 0.0, 0.09]
    g = load_gripper_urdf(path, T_root_tcp=T)
    R = g.T_mount_tcp[:3, :3]
    assert abs(float(R[:, 1] @ [0.0, 1.0, 0.0])) == pytest.approx(1.0, abs=1e-12)
    # z: the stated approach made orthogonal to the closing axis y
    z = T[:3, 2] - T[1, 2] * np.array([0.0, 1.0, 0.0])
    assert np.allclose(R[:, 2], z / np.linalg.norm(z), atol=1e-12)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0


@pytest.mark.parametrize("suffix", ["stl", "obj", "dae"])
def test_mesh_fingers_give_the_box_fingers_gripper(tmp_path, suffix):
    """Fingers as unit-cube mesh files scaled to the boxes' sizes (STL, OBJ, COLLADA)."""
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(tmp_path / f"cube.{suffix}")
    boxes = load_gripper_urdf(_write(tmp_path, gap=0.004))
    text = _write(tmp_path, gap=0.004).read_text()
    mesh = f'<mesh filename="cube.{suffix}" scale="0.02 0.01 0.04"/>'
    (tmp_path / "meshes.urdf").write_text(text.replace('<box size="0.02 0.01 0.04"/>', mesh))
    meshes = load_gripper_urdf(tmp_path / "meshes.urdf")
    assert [p.is_box for p in meshes.parts] == [p.name == "body" for p in meshes.parts]
    assert meshes.max_width == pytest.approx(boxes.max_width, abs=1e-9)
    assert meshes.min_width == pytest.approx(boxes.min_width, abs=1e-9)
    assert np.allclose(meshes.T_mount_tcp, boxes.T_mount_tcp, atol=1e-9)
    assert meshes.finger_length == pytest.approx(boxes.finger_length, abs=1e-9)
    for width in (0.004, 0.07):
        a, b = meshes.mesh(width), boxes.mesh(width)
        assert np.allclose(a.bounds, b.bounds, atol=1e-9)


def test_a_hand_inside_an_arm_urdf_loads_from_its_flange_link():
    """The Panda hand, from panda.urdf's sub-tree below panda_link8, against panda_hand.py."""
    data = example_robot_data_dir()
    urdf = data / "robots" / "panda_description" / "urdf" / "panda.urdf"
    g = load_gripper_urdf(
        urdf, root_link="panda_link8", tcp_frame="panda_hand_tcp", resolve_package=lambda _: data
    )
    ref = panda_hand()
    # the URDF's rubber tips overlap by 0.02 mm each at joint value 0
    assert g.max_width == pytest.approx(PANDA_MAX_WIDTH, abs=1e-4)
    assert g.min_width == 0.0
    assert np.allclose(g.T_mount_tcp, ref.T_mount_tcp, atol=1e-9)
    assert g.pad_width == pytest.approx(ref.pad_width, abs=1e-9)
    assert g.finger_length == pytest.approx(ref.finger_length, abs=0.5e-3)
    assert {p.finger_sign for p in g.parts if p.name.startswith("panda_leftfinger")} == {1}
    # below panda_hand, the TCP derived: the rubber pads' centre, 0.25 mm past panda_hand_tcp
    g = load_gripper_urdf(urdf, root_link="panda_hand", resolve_package=lambda _: data)
    assert np.allclose(g.T_mount_tcp[:3, 3], [0.0, 0.0, 0.1034 + 0.00025], atol=1e-9)


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------
def _error(path: Path, **kwargs) -> str:
    with pytest.raises(InputError) as info:
        load_gripper_urdf(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    return message


def test_errors_name_the_file_and_the_part(tmp_path):
    path = _write(tmp_path)
    text = path.read_text()
    path.write_text(text.replace('type="prismatic"', 'type="fixed"'))
    assert "needs a prismatic finger joint" in _error(path)

    path.write_text(text.replace('<axis xyz="0 -1 0"/>', '<axis xyz="1 0 0"/>'))
    message = _error(path)
    assert "left_joint" in message and "right_joint" in message and "not opposite" in message

    path.write_text(text.replace('<limit lower="0" upper="0.04" effort="1" velocity="1"/>', "", 1))
    assert "left_joint" in _error(path) and "limit" in _error(path)

    path = _write(tmp_path, palm='<mesh filename="package://nowhere/palm.stl"/>')
    assert "nowhere" in _error(path) and "resolve_package" in _error(path)
    message = _error(path, resolve_package=lambda _: tmp_path)
    assert "body" in message and "palm.stl" in message and "not found" in message

    path = _write(tmp_path, extra='<link name="stray"/>')
    message = _error(path)
    assert "one root" in message and "stray" in message and "base_link" in message

    path = _write(tmp_path)
    path.write_text(text.replace('multiplier="1"', 'multiplier="2"'))
    assert "right_joint" in _error(path) and "multiplier 2" in _error(path)

    path = _write(tmp_path, convention="independent")
    path.write_text(path.read_text().replace('<axis xyz="0 -1 0"/>', '<axis xyz="0 1 0"/>'))
    assert "same way" in _error(path)

    extra = (
        '<link name="wrist"><collision><geometry><sphere radius="0.01"/></geometry>'
        '</collision></link><joint name="turn" type="revolute"><parent link="body"/>'
        '<child link="wrist"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>'
    )
    assert "'turn'" in _error(_write(tmp_path, extra=extra))

    path = _write(tmp_path, tcp=False)
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.002, 0.09]
    assert "2.00 mm off the plane midway" in _error(path, T_root_tcp=T)
    T[:3, :3] = Rotation.from_euler("x", np.pi / 2).as_matrix()  # z along the closing axis
    T[:3, 3] = [0.0, 0.0, 0.09]
    assert "closing axis" in _error(path, T_root_tcp=T)
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.2]  # beyond the fingertips
    assert "not between the finger pads" in _error(path, T_root_tcp=T)
    assert "tcp_frame 'left' moves with joint 'left_joint'" in _error(path, tcp_frame="left")
    assert "not found" in _error(tmp_path / "missing.urdf")


# --------------------------------------------------------------------------------------------
# end to end: grasps and the tool
# --------------------------------------------------------------------------------------------
def _strict_boxes(width: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The example hand at ``width`` in its TCP frame, minus the pad layers, read from the
    URDF: (T_tcp_box, extents) of each finger box's part at least PAD_COMPLIANCE behind its
    pad plane (y = ±width/2)."""
    r = _Reading(EXAMPLE_URDF)
    T_tcp_root = np.linalg.inv(r.T_root("tcp"))
    out = []
    for side, sign in (("left", 1), ("right", -1)):
        for T, ext in _finger_at(r, f"finger_{side}_joint", width / 2, f"finger_{side}"):
            T = T_tcp_root @ T
            y = T[1, 3] + np.array([-1, 1]) * ext[1] / 2
            if sign > 0:
                keep = (max(y[0], width / 2 + PAD_COMPLIANCE), y[1])
            else:
                keep = (y[0], min(y[1], -width / 2 - PAD_COMPLIANCE))
            if keep[1] - keep[0] > 1e-9:
                T = T.copy()
                T[1, 3] = (keep[0] + keep[1]) / 2
                out.append((T, np.array([ext[0], keep[1] - keep[0], ext[2]])))
    return out


def _inside(point: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether ``point`` (3,) is inside the closed mesh: its winding number (the triangles'
    solid angles, van Oosterom and Strackee) is 1, not 0."""
    a, b, c = (np.asarray(vertices)[faces[:, k]] - point for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
    den += np.einsum("ij,ij->i", c, a) * lb
    return bool(abs(np.sum(2.0 * np.arctan2(num, den)) / (4.0 * np.pi)) > 0.5)


def _bvh(vertices: np.ndarray, faces: np.ndarray) -> fcl.BVHModel:
    m = fcl.BVHModel()
    m.beginModel(len(vertices), len(faces))
    m.addSubModel(np.asarray(vertices, np.float64), np.asarray(faces, np.int32))
    m.endModel()
    return m


def test_the_containment_check_of_the_test_sees_inside():
    """On a ring (not convex): inside iff between the radii and the faces."""
    ring = trimesh.creation.annulus(r_min=0.01, r_max=0.03, height=0.02, sections=256)
    points = np.random.default_rng(3).uniform(-0.035, 0.035, (200, 3))
    r = np.linalg.norm(points[:, :2], axis=1)
    expected = (r > 0.0101) & (r < 0.0299) & (np.abs(points[:, 2]) < 0.01)
    clear = (np.abs(r - 0.01) > 3e-4) & (np.abs(r - 0.03) > 3e-4)
    got = np.array([_inside(p, ring.vertices, ring.faces) for p in points])
    assert np.array_equal(got[clear], expected[clear]) and expected[clear].any()


def _hand_hits(obj, T_object_tcp: np.ndarray, width: float) -> list[str]:
    """The pieces of the example hand (read from its URDF and STL, pad layers left out) that
    overlap ``obj`` with the TCP at ``T_object_tcp`` and the jaws at ``width``."""
    obj_fcl = fcl.CollisionObject(_bvh(obj.vertices, obj.faces))
    palm = _palm_stl()
    T_tcp_palm = np.linalg.inv(_Reading(EXAMPLE_URDF).T_root("tcp"))
    pieces = [(fcl.CollisionObject(_bvh(palm.vertices * 0.001, palm.faces)), T_tcp_palm, "palm")]
    pieces += [(fcl.CollisionObject(fcl.Box(*e)), T, "finger") for T, e in _strict_boxes(width)]
    hits = []
    for probe, T_tcp_piece, what in pieces:
        T = T_object_tcp @ T_tcp_piece
        probe.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
        hit = fcl.collide(probe, obj_fcl, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        # a finger box wholly inside the object touches no triangle
        if hit or (what == "finger" and _inside(T[:3, 3], obj.vertices, obj.faces)):
            hits.append(what)
    return hits


@pytest.mark.parametrize("object_name", ["puzzle_l", "capacitor"])
def test_grasps_with_the_example_gripper_keep_out_of_the_object(object_name):
    g = _example()
    obj = load_object(object_name)
    grasps = plan_grasps(obj, g)
    assert len(grasps) > 0
    assert np.all(grasps.widths <= g.max_width) and np.all(grasps.widths >= g.min_width)
    rng = np.random.default_rng(7)
    picked = rng.choice(len(grasps), size=min(150, len(grasps)), replace=False)
    hits = [
        (int(i), h)
        for i in picked
        for h in _hand_hits(obj, grasps.T_object_tcp[i], grasps.widths[i])
    ]
    assert not hits, f"{len(hits)} grasp parts in {object_name}: {hits[:5]}"
    # the check sees a finger 2 mm into the object, and the palm pushed onto it
    T, w = grasps.T_object_tcp[0], grasps.widths[0]
    assert "finger" in _hand_hits(obj, T, w - 0.004)
    T_deep = T.copy()
    T_deep[:3, 3] += T[:3, 2] * 0.038  # the palm's top face (38 mm behind the TCP) to the TCP
    assert "palm" in _hand_hits(obj, T_deep, w)


def test_the_example_grasp_count_is_like_the_robotiq_s():
    """The example's stroke and pads are the catalogue Robotiq 2F-85's, within a few mm: so is
    the number of grasps found (a quarter either way)."""
    obj = load_object("puzzle_l")
    ours, robotiq = (
        len(plan_grasps(obj, _example())),
        len(plan_grasps(obj, get_gripper("robotiq85"))),
    )
    assert 0.75 * robotiq <= ours <= 1.25 * robotiq


def test_hand_tool_accepts_the_example_gripper():
    g = _example()
    tool = hand_tool(g)
    assert [p.name for p in tool.parts] == [p.name for p in g.parts]
    assert tool.width_limits == (g.min_width, g.max_width)
    assert np.allclose(tool.T_flange_tcp, g.T_mount_tcp)
    # the jaw axis is the finger joints' axis, in the mount (root link) frame
    assert abs(
        float(tool.jaw_axis @ _Reading(EXAMPLE_URDF).axis_root("finger_left_joint"))
    ) == pytest.approx(1.0)
    for part, tp in zip(g.parts, tool.parts, strict=True):
        assert tp.jaw_sign == part.finger_sign
        assert np.allclose(tp.T_flange_part, g.T_mount_tcp @ part.T_tcp_part_closed)


def test_the_example_gripper_mounts_on_the_ur5():
    g = _example()
    robot = load_robot("ur5", tool=hand_tool(g))
    bare = load_robot("ur5")  # its TCP is the flange, tool0
    q = robot.q_home
    assert np.allclose(robot.fk(q), bare.fk(q) @ g.T_mount_tcp, atol=1e-9)
    assert robot.width_limits == pytest.approx((0.0, 0.085))
    # the fingers' pads at a width sit at +-width/2 along the TCP's y
    width = 0.05
    poses = robot.link_poses(q, width)
    T_world_tcp = robot.fk(q)
    for part in g.parts:
        expected = T_world_tcp @ g.part_poses(width)[g.parts.index(part)]
        assert np.allclose(poses[part.name], expected, atol=1e-9), part.name
