"""A parallel-jaw gripper described by its own URDF, as a grasp-planning :class:`Gripper`.

:func:`load_gripper_urdf` reads a URDF whose root link is the mount (the flange side of the
gripper) and whose two fingers slide on prismatic joints (one joint and a second one that
mimics it with multiplier ``±1``, or two independent joints moving oppositely), and builds the
:class:`~midlevel.gripper.Gripper` of the project's TCP convention (:mod:`midlevel.gripper`):

* the *closing axis* is the finger joints' axis; the TCP frame's ``y`` lies along it;
* the *pads* are the faces of the fingers' collision geometry that face each other: on each
  finger, the vertices within :data:`PAD_TOLERANCE` of its innermost point along the closing
  axis; the jaw *width* is the distance between the two fingers' innermost points;
* the *TCP* is the given ``tcp_frame`` link or ``T_root_tcp``, moved along the closing axis
  onto the plane midway between the pads; without either, the centre of the pads' bounding
  box midway between them; the approach ``z`` is the given frame's ``z`` (made orthogonal to
  the closing axis), else the direction from the root link's origin to the pads' mean point
  (made orthogonal too); ``x = y x z``;
* the *stroke* is the widths at the driving joint's limits (both fingers travel; a width
  below zero at a limit, fingers modelled slightly overlapping, is clipped to zero);
* every collision element (mesh, box, cylinder, sphere) becomes a
  :class:`~midlevel.gripper.GripperPart`: the links rigid with the root are fixed parts
  (``finger_sign = 0``), the links a finger joint moves are finger parts posed at jaw width 0,
  their ``finger_sign`` the side of the TCP they sit on (the side they move to when opening).

Mesh files (STL, OBJ, DAE, anything trimesh reads) are named relative to the URDF file, by an
absolute path or ``file://`` URL, or as ``package://NAME/path``, resolved by the caller's
``resolve_package`` (package name -> the package's root folder);
:func:`enclosing_package_resolver` finds the ROS package the URDF file itself sits in. The
per-mesh ``scale`` attribute is applied.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np
import trimesh

from lowlevel.errors import InputError
from lowlevel.transform import invert, is_rigid, make_transform, rpy_to_matrix
from midlevel.gripper import Gripper, GripperPart, box_part

__all__ = [
    "PAD_TOLERANCE",
    "TCP_PLANE_TOLERANCE",
    "PackageResolver",
    "enclosing_package_resolver",
    "load_gripper_urdf",
]

#: m, how far behind a finger's innermost point (along the closing axis) a vertex of the
#: finger's collision geometry may lie and still belong to the finger's pad.
PAD_TOLERANCE = 1e-3
#: m, how far off the plane midway between the pads a given TCP may lie (it is moved onto it).
TCP_PLANE_TOLERANCE = 1e-3
#: the largest |cos| between the given approach axis and the closing axis
_MAX_APPROACH_COS = 0.1
#: the smallest |cos| between the two finger joints' axes (parallel or opposite within 1 mrad)
_MIN_AXIS_COS = float(np.cos(1e-3))

#: ``resolve_package``: a ROS package name -> the package's root folder
PackageResolver = Callable[[str], Path]


@dataclass
class _Joint:
    name: str
    type: str
    parent: str
    child: str
    T_parent_child: np.ndarray  # (4, 4) the joint origin, at joint value 0
    axis: np.ndarray  # (3,) unit, in the child frame
    limits: tuple[float, float] | None
    mimic: tuple[str, float, float] | None  # (joint, multiplier, offset)


@dataclass
class _Element:
    """One collision element of a link: a triangle mesh in its own frame."""

    name: str
    T_link_element: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    box_extents: np.ndarray | None = None


@dataclass
class _Urdf:
    path: Path
    name: str
    links: dict[str, ET.Element] = field(default_factory=dict)
    joints: dict[str, _Joint] = field(default_factory=dict)

    def where(self, part: str) -> str:
        return f"gripper URDF {self.path}: {part}"


# --------------------------------------------------------------------------------------------
# parsing
# --------------------------------------------------------------------------------------------
def _floats(urdf: _Urdf, text: str | None, count: int, what: str, default: str) -> np.ndarray:
    raw = (text if text is not None else default).split()
    try:
        values = np.array([float(v) for v in raw], dtype=np.float64)
    except ValueError:
        raise InputError(urdf.where(f"{what} must be {count} numbers, got {text!r}")) from None
    if len(values) != count or not np.all(np.isfinite(values)):
        raise InputError(urdf.where(f"{what} must be {count} finite numbers, got {text!r}"))
    return values


def _origin(urdf: _Urdf, elem: ET.Element, what: str) -> np.ndarray:
    origin = elem.find("origin")
    if origin is None:
        return np.eye(4)
    xyz = _floats(urdf, origin.get("xyz"), 3, f"{what} origin xyz", "0 0 0")
    rpy = _floats(urdf, origin.get("rpy"), 3, f"{what} origin rpy", "0 0 0")
    return make_transform(rpy_to_matrix(*rpy), xyz)


def _parse(path: Path) -> _Urdf:
    if not path.is_file():
        raise InputError(f"gripper URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"gripper URDF {path} is not valid XML: {exc}") from None
    if root.tag != "robot":
        raise InputError(f"gripper URDF {path}: the root element is <{root.tag}>, not <robot>")
    urdf = _Urdf(path=path, name=root.get("name") or path.stem)
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise InputError(urdf.where("a <link> has no name"))
        if name in urdf.links:
            raise InputError(urdf.where(f"link {name!r} is defined twice"))
        urdf.links[name] = link
    for elem in root.findall("joint"):
        joint = _parse_joint(urdf, elem)
        if joint.name in urdf.joints:
            raise InputError(urdf.where(f"joint {joint.name!r} is defined twice"))
        urdf.joints[joint.name] = joint
    return urdf


def _parse_joint(urdf: _Urdf, elem: ET.Element) -> _Joint:
    name = elem.get("name") or ""
    what = f"joint {name!r}"
    jtype = elem.get("type") or ""
    if not name or not jtype:
        raise InputError(urdf.where("a <joint> needs a name and a type"))
    parent, child = elem.find("parent"), elem.find("child")
    links = [None if e is None else e.get("link") for e in (parent, child)]
    for role, link in zip(("parent", "child"), links, strict=True):
        if link not in urdf.links:
            raise InputError(urdf.where(f"{what} names an unknown {role} link {link!r}"))
    axis_elem = elem.find("axis")
    axis = _floats(urdf, None if axis_elem is None else axis_elem.get("xyz"), 3, what, "1 0 0")
    norm = float(np.linalg.norm(axis))
    if jtype in ("prismatic", "revolute", "continuous") and norm < 1e-9:
        raise InputError(urdf.where(f"{what} has a zero axis"))
    limits = None
    limit = elem.find("limit")
    if limit is not None and limit.get("lower") is not None and limit.get("upper") is not None:
        lo, hi = (
            float(_floats(urdf, limit.get(k), 1, f"{what} limit {k}", "0")[0])
            for k in ("lower", "upper")
        )
        if lo > hi:
            raise InputError(urdf.where(f"{what} has lower limit {lo} above its upper {hi}"))
        limits = (lo, hi)
    mimic = None
    mimic_elem = elem.find("mimic")
    if mimic_elem is not None:
        mult = float(_floats(urdf, mimic_elem.get("multiplier"), 1, f"{what} mimic", "1")[0])
        off = float(_floats(urdf, mimic_elem.get("offset"), 1, f"{what} mimic", "0")[0])
        mimic = (mimic_elem.get("joint") or "", mult, off)
    return _Joint(
        name=name,
        type=jtype,
        parent=cast(str, links[0]),
        child=cast(str, links[1]),
        T_parent_child=_origin(urdf, elem, what),
        axis=axis / max(norm, 1e-300),
        limits=limits,
        mimic=mimic,
    )


# --------------------------------------------------------------------------------------------
# the tree
# --------------------------------------------------------------------------------------------
@dataclass
class _Tree:
    root: str
    T_root_link: dict[str, np.ndarray]  # every joint at value 0
    moved_by: dict[str, tuple[str, ...]]  # link -> the non-fixed joints between root and it
    joints: list[_Joint]  # the joints of the sub-tree


def _tree(urdf: _Urdf, root_link: str | None) -> _Tree:
    children: dict[str, list[_Joint]] = {name: [] for name in urdf.links}
    parent_of: dict[str, str] = {}
    for joint in urdf.joints.values():
        if joint.child in parent_of:
            raise InputError(
                urdf.where(
                    f"link {joint.child!r} is the child of two joints "
                    f"({parent_of[joint.child]!r} and {joint.name!r})"
                )
            )
        parent_of[joint.child] = joint.name
        children[joint.parent].append(joint)
    if root_link is None:
        roots = [name for name in urdf.links if name not in parent_of]
        if len(roots) != 1:
            raise InputError(
                urdf.where(
                    f"a gripper URDF needs exactly one root link (the mount), found "
                    f"{len(roots)}: {', '.join(roots) or 'none (the joints form a loop)'}"
                )
            )
        root_link = roots[0]
    elif root_link not in urdf.links:
        raise InputError(urdf.where(f"root link {root_link!r} is not a link of it"))
    tree = _Tree(root_link, {root_link: np.eye(4)}, {root_link: ()}, [])
    stack = [root_link]
    while stack:
        link = stack.pop()
        for joint in children[link]:
            if joint.child in tree.T_root_link:
                raise InputError(urdf.where(f"joint {joint.name!r} closes a loop"))
            tree.joints.append(joint)
            tree.T_root_link[joint.child] = tree.T_root_link[link] @ joint.T_parent_child
            moving = () if joint.type == "fixed" else (joint.name,)
            tree.moved_by[joint.child] = tree.moved_by[link] + moving
            stack.append(joint.child)
    return tree


# --------------------------------------------------------------------------------------------
# collision geometry
# --------------------------------------------------------------------------------------------
def enclosing_package_resolver(urdf_path: str | os.PathLike) -> PackageResolver:
    """A ``resolve_package`` for :func:`load_gripper_urdf` that knows the ROS package holding
    ``urdf_path``: the nearest folder above the file with a ``package.xml``, under the name
    that file's ``<name>`` gives. Any other package name is an :class:`InputError`."""
    path = Path(urdf_path).resolve()
    found: tuple[str, Path] | None = None
    for folder in path.parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            try:
                name = (ET.parse(manifest).getroot().findtext("name") or "").strip()
            except ET.ParseError as exc:
                raise InputError(f"{manifest} is not valid XML: {exc}") from None
            found = (name or folder.name, folder)
            break

    def resolve(package: str) -> Path:
        if found is not None and package == found[0]:
            return found[1]
        own = f"the package holding it is {found[0]!r}" if found else "it is in no ROS package"
        raise InputError(
            f"gripper URDF {path} names package {package!r}, but {own}: pass a "
            "resolve_package that knows it"
        )

    return resolve


def _mesh_file(
    urdf: _Urdf, filename: str, what: str, resolve_package: PackageResolver | None
) -> Path:
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        if resolve_package is None:
            raise InputError(
                urdf.where(
                    f"{what} names package {package!r} ({filename}): pass resolve_package "
                    "(package name -> its root folder) to find it"
                )
            )
        path = Path(resolve_package(package)) / rest
    elif filename.startswith("file://"):
        path = Path(filename[len("file://") :])
    else:
        path = Path(filename)
        if not path.is_absolute():
            path = urdf.path.parent / path
    if not path.is_file():
        raise InputError(urdf.where(f"{what}: mesh file {filename!r} not found (at {path})"))
    return path


def _element(
    urdf: _Urdf, elem: ET.Element, what: str, resolve_package: PackageResolver | None
) -> _Element:
    T = _origin(urdf, elem, what)
    geom = elem.find("geometry")
    shape = None if geom is None or len(geom) == 0 else geom[0]
    if shape is None:
        raise InputError(urdf.where(f"{what} has no geometry"))

    def positive(attr: str, count: int) -> np.ndarray:
        values = _floats(urdf, shape.get(attr), count, f"{what} {shape.tag} {attr}", "")
        if np.any(values <= 0):
            raise InputError(urdf.where(f"{what} {shape.tag} {attr} must be > 0, got {values}"))
        return values

    if shape.tag == "box":
        ext = positive("size", 3)
        part = box_part(what, ext, [0.0, 0.0, 0.0])
        return _Element(what, T, np.asarray(part.vertices), np.asarray(part.faces), ext)
    if shape.tag == "cylinder":
        r, h = positive("radius", 1)[0], positive("length", 1)[0]
        mesh = trimesh.creation.cylinder(radius=r, height=h, sections=32)
    elif shape.tag == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=positive("radius", 1)[0])
    elif shape.tag == "mesh":
        path = _mesh_file(urdf, shape.get("filename") or "", what, resolve_package)
        try:
            # force="mesh": one Trimesh (trimesh.load is typed as any of its geometries)
            mesh = cast(trimesh.Trimesh, trimesh.load(path, force="mesh"))
        except Exception as exc:  # trimesh raises many kinds on a broken file
            raise InputError(urdf.where(f"{what}: cannot read mesh {path}: {exc}")) from None
        raw_scale = (shape.get("scale") or "1 1 1").split()
        scale = _floats(
            urdf,
            " ".join(raw_scale * 3 if len(raw_scale) == 1 else raw_scale),
            3,
            f"{what} mesh scale",
            "",
        )
        if np.any(scale == 0):
            raise InputError(urdf.where(f"{what} mesh scale must not be zero, got {scale}"))
        V = np.asarray(mesh.vertices, dtype=np.float64) * scale
        F = np.asarray(mesh.faces, dtype=np.int64)
        if np.prod(scale) < 0:  # a mirroring scale turns the triangles inside out
            F = F[:, ::-1]
        if len(V) < 4 or len(F) == 0 or not np.all(np.isfinite(V)):
            raise InputError(urdf.where(f"{what}: mesh {path} has no usable triangles"))
        return _Element(what, T, V, F)
    else:
        raise InputError(urdf.where(f"{what} has an unknown geometry <{shape.tag}>"))
    return _Element(
        what, T, np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    )


def _link_elements(
    urdf: _Urdf, link: str, resolve_package: PackageResolver | None
) -> list[_Element]:
    collisions = urdf.links[link].findall("collision")
    out = []
    for i, elem in enumerate(collisions):
        what = link if len(collisions) == 1 else f"{link}/{elem.get('name') or i}"
        out.append(_element(urdf, elem, f"link {what!r} collision", resolve_package))
        out[-1].name = what
    return out


# --------------------------------------------------------------------------------------------
# finger joints
# --------------------------------------------------------------------------------------------
@dataclass
class _Finger:
    joint: _Joint
    multiplier: float  # joint value = multiplier * q + offset, q the driving joint's value
    offset: float
    axis_root: np.ndarray  # (3,) the joint axis in the root frame


def _fingers(urdf: _Urdf, tree: _Tree, finger_joints: Sequence[str] | None) -> list[_Finger]:
    in_tree = {j.name: j for j in tree.joints}
    if finger_joints is not None:
        names = list(finger_joints)
        for n in names:
            if n not in in_tree:
                raise InputError(
                    urdf.where(f"finger joint {n!r} is not a joint below {tree.root!r}")
                )
            if in_tree[n].type != "prismatic":
                raise InputError(
                    urdf.where(f"finger joint {n!r} is {in_tree[n].type}, not prismatic")
                )
        # a named single joint brings the joint mimicking it
        if len(names) == 1:
            names += [
                j.name
                for j in tree.joints
                if j.mimic is not None and j.mimic[0] == names[0] and j.type == "prismatic"
            ]
    else:
        names = [j.name for j in tree.joints if j.type == "prismatic"]
    if not names:
        raise InputError(
            urdf.where(
                "a gripper URDF needs a prismatic finger joint (and a second finger joint "
                f"mimicking it), found none below {tree.root!r}"
            )
        )
    if len(names) == 1:
        raise InputError(
            urdf.where(
                f"finger joint {names[0]!r} moves one finger only: a parallel gripper needs a "
                "second prismatic joint mimicking it (multiplier 1 or -1)"
            )
        )
    if len(names) > 2:
        raise InputError(
            urdf.where(
                f"{len(names)} prismatic joints ({', '.join(names)}): name the two finger "
                "joints with finger_joints"
            )
        )
    a, b = (in_tree[n] for n in names)
    if b.mimic is None and a.mimic is not None:
        a, b = b, a
    if a.mimic is not None:
        raise InputError(
            urdf.where(f"finger joints {a.name!r} and {b.name!r} both mimic another joint")
        )
    if b.mimic is not None:
        target, mult, off = b.mimic
        if target != a.name:
            raise InputError(
                urdf.where(
                    f"finger joint {b.name!r} mimics {target!r}, not the finger joint {a.name!r}"
                )
            )
        if not np.isclose(abs(mult), 1.0, atol=1e-9):
            raise InputError(
                urdf.where(
                    f"finger joint {b.name!r} mimics {a.name!r} with multiplier {mult}: "
                    "the fingers of a parallel gripper move alike (multiplier 1 or -1)"
                )
            )
        b_mult, b_off = float(np.sign(mult)), off
    else:
        b_mult, b_off = 1.0, 0.0
    fingers = []
    for joint, mult, off in ((a, 1.0, 0.0), (b, b_mult, b_off)):
        R = tree.T_root_link[joint.child][:3, :3]
        fingers.append(_Finger(joint, mult, off, R @ joint.axis))
    if abs(float(fingers[0].axis_root @ fingers[1].axis_root)) < _MIN_AXIS_COS:
        raise InputError(
            urdf.where(
                f"finger joints {a.name!r} and {b.name!r} move along different axes "
                f"({np.round(fingers[0].axis_root, 4)} and {np.round(fingers[1].axis_root, 4)} "
                "in the root frame) that are not opposite"
            )
        )
    return fingers


def _stroke_range(urdf: _Urdf, fingers: list[_Finger]) -> tuple[float, float]:
    """The driving joint's range: its limits, within those of an independent second joint."""
    lo, hi = -np.inf, np.inf
    for f in fingers if fingers[1].joint.mimic is None else fingers[:1]:
        if f.joint.limits is None:
            raise InputError(
                urdf.where(
                    f"finger joint {f.joint.name!r} has no <limit lower= upper=>: the "
                    "stroke comes from the finger joints' limits"
                )
            )
        lo, hi = max(lo, f.joint.limits[0]), min(hi, f.joint.limits[1])
    if lo > hi:
        raise InputError(urdf.where("the two finger joints' limits do not overlap"))
    return float(lo), float(hi)


# --------------------------------------------------------------------------------------------
# the gripper
# --------------------------------------------------------------------------------------------
def _hint_frame(
    urdf: _Urdf, tree: _Tree, tcp_frame: str | None, T_root_tcp: np.ndarray | None
) -> np.ndarray | None:
    if tcp_frame is not None and T_root_tcp is not None:
        raise InputError(urdf.where("give tcp_frame or T_root_tcp, not both"))
    if tcp_frame is not None:
        if tcp_frame not in tree.T_root_link:
            raise InputError(
                urdf.where(f"tcp_frame {tcp_frame!r} is not a link below {tree.root!r}")
            )
        if tree.moved_by[tcp_frame]:
            raise InputError(
                urdf.where(
                    f"tcp_frame {tcp_frame!r} moves with joint "
                    f"{tree.moved_by[tcp_frame][0]!r}: the TCP must be rigid with the root"
                )
            )
        return tree.T_root_link[tcp_frame]
    if T_root_tcp is not None:
        T = np.asarray(T_root_tcp, dtype=np.float64)
        if T.shape != (4, 4) or not bool(is_rigid(T)):
            raise InputError(urdf.where("T_root_tcp must be a rigid (4, 4) transform"))
        return T
    return None


def load_gripper_urdf(
    urdf_path: str | os.PathLike,
    *,
    root_link: str | None = None,
    tcp_frame: str | None = None,
    T_root_tcp: np.ndarray | None = None,
    finger_joints: Sequence[str] | None = None,
    finger_length: float | None = None,
    pad_width: float | None = None,
    resolve_package: PackageResolver | None = None,
    name: str | None = None,
) -> Gripper:
    """The :class:`~midlevel.gripper.Gripper` of a parallel gripper's URDF (module docstring).

    Args:
        urdf_path: the URDF file.
        root_link: the link to take as the mount (default: the URDF's one root link); the
            gripper is the sub-tree below it, so a hand inside an arm's URDF loads from its
            flange link (``"panda_link8"``).
        tcp_frame: a link rigid with the root whose origin is the TCP and whose ``z`` is the
            approach direction; exclusive with ``T_root_tcp``.
        T_root_tcp: ``(4, 4)`` float, the same as a pose in the root link's frame (metres).
        finger_joints: the finger joints' names (two, or one that another mimics); default:
            the prismatic joints of the tree, which must be two.
        finger_length: m, pad length along the approach axis, symmetric about the TCP;
            default: the pads' extent along ``z`` (symmetric about a given TCP: twice its
            distance to the nearer pad end).
        pad_width: m, the same across the pads (along the TCP's ``x``).
        resolve_package: package name -> its root folder, for ``package://NAME/...`` mesh
            names (see :func:`enclosing_package_resolver`); default: such a name is an error.
        name: the gripper's name; default: the URDF's robot name.

    Returns:
        a gripper whose ``T_mount_tcp`` is the TCP in the root link frame, ``min_width`` and
        ``max_width`` the jaw widths at the driving finger joint's limits.

    Raises:
        InputError: naming the URDF file and the part: unreadable file, not one root, no
            prismatic finger joint or only one finger, finger joints along different axes
            that are not opposite, moving the same way, or mimicking with a multiplier other
            than ``±1``, a finger joint without limits, another moving joint carrying
            collision geometry, a missing or unreadable mesh, a finger without collision
            geometry, a TCP off the pads.
    """
    path = Path(urdf_path)
    urdf = _parse(path)
    tree = _tree(urdf, root_link)
    fingers = _fingers(urdf, tree, finger_joints)
    q_lo, q_hi = _stroke_range(urdf, fingers)
    finger_names = {f.joint.name for f in fingers}

    fixed: list[tuple[_Element, np.ndarray]] = []  # (element, T_root_element)
    finger_elems: list[list[tuple[_Element, np.ndarray]]] = [[], []]
    for link, moved in tree.moved_by.items():
        elems = _link_elements(urdf, link, resolve_package)
        if not elems:
            continue
        others = [j for j in moved if j not in finger_names]
        if others:
            raise InputError(
                urdf.where(
                    f"link {link!r} moves with joint {others[0]!r}, which is not a "
                    "finger joint: a parallel gripper moves only its two fingers"
                )
            )
        if len(moved) > 1:
            raise InputError(urdf.where(f"link {link!r} moves with both finger joints"))
        # pose at the driving joint's value 0 (a mimicking joint then sits at its offset)
        T_link = tree.T_root_link[link]
        target = fixed
        for i, f in enumerate(fingers):
            if moved and moved[0] == f.joint.name:
                T_link = make_transform(None, f.axis_root * f.offset) @ T_link
                target = finger_elems[i]
        target.extend((e, T_link @ e.T_link_element) for e in elems)
    for f, placed in zip(fingers, finger_elems, strict=True):
        if not placed:
            raise InputError(
                urdf.where(
                    f"the finger moved by joint {f.joint.name!r} has no collision "
                    "geometry (its pad is found on it)"
                )
            )

    y0 = fingers[0].axis_root  # the closing axis, root frame
    rates = [f.multiplier * float(np.sign(f.axis_root @ y0)) for f in fingers]  # dy/dq
    if rates[0] == rates[1]:
        raise InputError(
            urdf.where(
                f"finger joints {fingers[0].joint.name!r} and {fingers[1].joint.name!r} "
                "move both fingers the same way"
            )
        )
    points = [np.vstack([_world(e, T) for e, T in placed]) for placed in finger_elems]
    centres = [float(np.mean(P @ y0)) for P in points]
    plus = 0 if centres[0] > centres[1] else 1  # the finger on the +y0 side
    minus = 1 - plus
    pad_plus = float((points[plus] @ y0).min())
    pad_minus = float((points[minus] @ y0).max())
    mid = (pad_plus + pad_minus) / 2.0
    pads = np.vstack(
        [
            points[plus][points[plus] @ y0 <= pad_plus + PAD_TOLERANCE],
            points[minus][points[minus] @ y0 >= pad_minus - PAD_TOLERANCE],
        ]
    )
    # width(q) = (pad_plus - pad_minus) + (rate_plus - rate_minus) q
    w0, rate = pad_plus - pad_minus, rates[plus] - rates[minus]
    widths = sorted((w0 + rate * q_lo, w0 + rate * q_hi))
    if widths[1] <= 0:
        raise InputError(urdf.where("the fingers never open: the jaw width stays <= 0"))
    min_width, max_width = max(0.0, widths[0]), widths[1]

    T_root_tcp_frame = _tcp(urdf, tree, tcp_frame, T_root_tcp, y0, mid, pads)
    T_tcp_root = invert(T_root_tcp_frame)
    R = T_root_tcp_frame[:3, :3]
    tcp_x = (pads - T_root_tcp_frame[:3, 3]) @ R[:, 0]
    tcp_z = (pads - T_root_tcp_frame[:3, 3]) @ R[:, 2]
    length = _pad_size(urdf, tcp_z, finger_length, "finger_length", "approach (z)")
    width = _pad_size(urdf, tcp_x, pad_width, "pad_width", "x")

    parts: list[GripperPart] = [_part(e, T_tcp_root @ T, 0) for e, T in fixed]
    for placed, P in zip(finger_elems, points, strict=True):
        y_tcp = (P - T_root_tcp_frame[:3, 3]) @ R[:, 1]
        sign = 1 if y_tcp.mean() > 0 else -1
        pad = y_tcp.min() if sign > 0 else y_tcp.max()
        shift = make_transform(None, [0.0, -pad, 0.0])  # to jaw width 0
        parts.extend(_part(e, shift @ T_tcp_root @ T, sign) for e, T in placed)
    names = [p.name for p in parts]
    if len(set(names)) != len(names):
        raise InputError(urdf.where(f"collision element names repeat: {names}"))
    return Gripper(
        name=name or urdf.name,
        max_width=float(max_width),
        parts=tuple(parts),
        finger_length=length,
        pad_width=width,
        T_mount_tcp=T_root_tcp_frame,
        min_width=float(min_width),
    )


def _world(e: _Element, T: np.ndarray) -> np.ndarray:
    return e.vertices @ T[:3, :3].T + T[:3, 3]


def _tcp(
    urdf: _Urdf,
    tree: _Tree,
    tcp_frame: str | None,
    T_root_tcp: np.ndarray | None,
    y0: np.ndarray,
    mid: float,
    pads: np.ndarray,
) -> np.ndarray:
    """The TCP frame in the root frame (module docstring); ``y0`` the closing axis, ``mid``
    the mid-plane's offset along it, ``pads`` ``(n, 3)`` the pad points, root frame."""
    hint = _hint_frame(urdf, tree, tcp_frame, T_root_tcp)
    if hint is None:
        z = pads.mean(axis=0)
        what = "the direction from the root to the pads"
    else:
        z = hint[:3, 2]
        what = "the TCP's z axis"
    norm = float(np.linalg.norm(z))
    if norm < 1e-9 or abs(float(z @ y0)) / norm > _MAX_APPROACH_COS:
        raise InputError(
            urdf.where(
                f"{what} ({np.round(z, 4)}) is (nearly) along the closing axis "
                f"{np.round(y0, 4)}: give a tcp_frame whose z is the approach"
            )
        )
    z = z - (z @ y0) * y0
    z = z / np.linalg.norm(z)
    y = y0 if hint is None or hint[:3, 1] @ y0 >= 0 else -y0
    R = np.stack([np.cross(y, z), y, z], axis=1)
    if hint is None:
        lo, hi = (pads @ R).min(axis=0), (pads @ R).max(axis=0)
        centre = (lo + hi) / 2.0
        origin = R[:, 0] * centre[0] + y0 * mid + R[:, 2] * centre[2]
    else:
        origin = hint[:3, 3].copy()
        off = float(origin @ y0) - mid
        if abs(off) > TCP_PLANE_TOLERANCE:
            raise InputError(
                urdf.where(
                    f"the TCP lies {1000 * off:.2f} mm off the plane midway between the "
                    f"finger pads along the closing axis (at most "
                    f"{1000 * TCP_PLANE_TOLERANCE:.1f} mm)"
                )
            )
        origin -= off * y0
    return make_transform(R, origin)


def _pad_size(urdf: _Urdf, coords: np.ndarray, given: float | None, what: str, axis: str) -> float:
    """``given`` (checked), else twice the TCP's distance to the nearer end of the pads
    along ``coords`` ``(n,)`` (the pad points' coordinates, TCP frame)."""
    if given is not None:
        if not (np.isfinite(given) and given > 0):
            raise InputError(urdf.where(f"{what} must be a length > 0 m, got {given}"))
        return float(given)
    size = 2.0 * min(-float(coords.min()), float(coords.max()))
    if size <= 1e-6:
        raise InputError(
            urdf.where(
                f"the TCP is not between the finger pads along {axis} (the pads span "
                f"{1000 * coords.min():.1f} to {1000 * coords.max():.1f} mm from it): "
                f"give {what} or another TCP"
            )
        )
    return size


def _part(e: _Element, T_tcp_element: np.ndarray, sign: int) -> GripperPart:
    return GripperPart(
        name=e.name,
        vertices=e.vertices,
        faces=e.faces,
        T_tcp_part_closed=T_tcp_element,
        finger_sign=sign,
        is_box=e.box_extents is not None,
        extents=e.box_extents,
    )
