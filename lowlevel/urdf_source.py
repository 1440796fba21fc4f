"""Preparing a URDF for pinocchio: one angle per joint, resolved mesh files, checked limits.

:func:`prepare_urdf` reads a URDF file and returns the XML the robot's pinocchio models are
built from (``pin.buildModelFromXML`` / ``pin.buildGeomFromUrdfString``), with everything a
user's own robot file may hold that the planner cannot take as it is turned into what it can,
before any pinocchio call:

* **continuous joints** become revolute joints with limits ``[-2π, 2π]`` (their URDF velocity
  and effort kept): the planning configuration holds one angle per joint (pinocchio would
  give a continuous joint two entries, ``cos θ`` and ``sin θ``), and a revolute joint spanning
  a full turn wraps in IK. Their names are recorded (:attr:`PreparedUrdf.continuous_joints`).
* **mesh files**: ``package://NAME/rel/path`` becomes ``resolve_package(NAME) / rel/path``;
  ``file://`` URLs and plain paths (relative ones from the URDF's folder) become absolute
  paths. The default resolver (:func:`package_resolver`) finds package ``NAME`` as
  ``<dir>/NAME`` under the given ``package_dirs`` (pinocchio's convention) and, for
  ``example-robot-data``, the installed example-robot-data share folder.
* **limits**: per-joint overrides (:class:`JointLimits`) replace the URDF's lower / upper
  position and velocity; a revolute or prismatic joint without ``lower`` and ``upper``, or a
  moving joint without a positive velocity limit, is an :class:`~lowlevel.errors.InputError`
  naming the file and the joint (the override fixes it).
* **mimic joints** are recorded with their leader, multiplier and offset
  (:attr:`PreparedUrdf.mimic_joints`); pinocchio builds them as independent joints and the
  robot makes them follow.

Every error names the URDF file and the part (link, joint, mesh filename as written). The
visual geometry, for viewers, comes from :func:`visual_meshes`; planning uses the collision
geometry only.
"""

from __future__ import annotations

import importlib.metadata
import math
import urllib.parse
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from lowlevel.errors import InputError
from lowlevel.transform import rpy_to_matrix

__all__ = [
    "CONTINUOUS_LIMIT",
    "ERD_PACKAGE",
    "JointLimits",
    "MimicJoint",
    "PackageResolver",
    "PreparedUrdf",
    "VisualMesh",
    "example_robot_data_dir",
    "package_resolver",
    "prepare_urdf",
    "visual_meshes",
]

#: rad, the position limits ``[-CONTINUOUS_LIMIT, CONTINUOUS_LIMIT]`` of a continuous joint.
CONTINUOUS_LIMIT = 2.0 * math.pi
#: The package name under which URDFs of the example-robot-data package name its files.
ERD_PACKAGE = "example-robot-data"

#: A package's root folder from its name (``package://NAME/...``); raises InputError when the
#: package is not found.
PackageResolver = Callable[[str], Path]

_MOVING = ("revolute", "prismatic", "continuous")
_SUPPORTED = (*_MOVING, "fixed")


@dataclass(frozen=True)
class JointLimits:
    """Overrides of one joint's limits; ``None`` keeps the URDF's value.

    Attributes:
        lower, upper: position limits, rad (revolute, continuous) or m (prismatic).
        velocity: rad/s or m/s, positive.
        acceleration: rad/s^2 or m/s^2, positive (URDFs state none; see
            :data:`lowlevel.robot_loading.DEFAULT_ACCELERATION`).
    """

    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    acceleration: float | None = None

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "velocity", "acceleration"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(float(v)):
                raise InputError(f"joint limit override {name} must be a finite number, got {v}")
        for name in ("velocity", "acceleration"):
            v = getattr(self, name)
            if v is not None and float(v) <= 0.0:
                raise InputError(f"joint limit override {name} must be positive, got {v}")
        if self.lower is not None and self.upper is not None and self.lower > self.upper:
            raise InputError(f"joint limit override lower {self.lower} > upper {self.upper}")


@dataclass(frozen=True)
class MimicJoint:
    """A joint whose value follows another: ``value = multiplier * leader + offset``.

    ``leader`` is never itself a mimic joint (chains of mimic joints are composed).
    """

    leader: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class PreparedUrdf:
    """A URDF made ready for pinocchio (:func:`prepare_urdf`).

    Attributes:
        urdf_path: the URDF file read.
        xml: the XML to build the pinocchio models from (continuous joints made revolute,
            limit overrides applied, collision mesh filenames absolute paths).
        continuous_joints: names of the joints that were continuous, in file order.
        mimic_joints: joint name -> :class:`MimicJoint` (leaders resolved to non-mimic joints).
        joint_types: joint name -> URDF type after preparation (``"revolute"``, ...).
        acceleration_overrides: joint name -> acceleration limit (rad/s^2 or m/s^2) given in
            the overrides.
        resolve_package: the resolver used for ``package://`` files.
    """

    urdf_path: Path
    xml: str
    continuous_joints: tuple[str, ...]
    mimic_joints: Mapping[str, MimicJoint]
    joint_types: Mapping[str, str]
    acceleration_overrides: Mapping[str, float] = field(default_factory=dict)
    resolve_package: PackageResolver | None = None


@dataclass(frozen=True)
class VisualMesh:
    """One visual element of a link, for viewers.

    Attributes:
        link: the URDF link.
        T_link_visual: ``(4, 4)`` the visual's frame in the link frame.
        vertices: ``(v, 3)`` float metres in the visual frame (scale applied), or ``None``
            when meshes were not loaded (then ``filename`` is the file to show).
        faces: ``(f, 3)`` int, or ``None`` (as ``vertices``).
        rgba: ``(4,)`` colour in ``[0, 1]`` from the URDF material, or ``None``.
        filename: the mesh file (absolute), ``None`` for a primitive shape.
        scale: ``(3,)`` the mesh's scale (ones for primitives).
    """

    link: str
    T_link_visual: np.ndarray
    vertices: np.ndarray | None
    faces: np.ndarray | None
    rgba: np.ndarray | None
    filename: Path | None
    scale: np.ndarray


# --------------------------------------------------------------------------------------------
# packages
# --------------------------------------------------------------------------------------------
def example_robot_data_dir() -> Path:
    """The installed ``example-robot-data`` share folder (holding ``robots/``).

    Located from the installed distribution's metadata, with the pinocchio package location as
    a fallback (both ship inside the same ``cmeel.prefix``).
    """
    candidates: list[Path] = []
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        candidates.append(Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data"))))
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
        import pinocchio

        prefix = Path(pinocchio.__file__).resolve().parents[4]  # .../cmeel.prefix
        candidates.append(prefix / "share" / "example-robot-data")
    except (ImportError, IndexError):
        pass
    for path in candidates:
        if (path / "robots").is_dir():
            return path.resolve()
    raise InputError(
        "the example-robot-data package is not installed (pip install example-robot-data)"
    )


def package_resolver(package_dirs: Sequence[str | Path] | None = None) -> PackageResolver:
    """The default package resolver: package ``NAME`` is ``<dir>/NAME`` (or ``dir`` itself
    when its name is ``NAME``) for the first of ``package_dirs`` holding it, else, for
    ``example-robot-data``, the installed example-robot-data share folder. An unknown package
    is an InputError naming what was searched."""
    dirs = tuple(Path(d).expanduser() for d in (package_dirs or ()))

    def resolve(name: str) -> Path:
        looked: list[str] = []
        for d in dirs:
            for cand in (d / name, d):
                if cand.name == name and cand.is_dir():
                    return cand.resolve()
            looked.append(str(d / name))
        if name == ERD_PACKAGE:
            return example_robot_data_dir()
        where = ", ".join(looked) if looked else "no package folders were given (package_dirs)"
        raise InputError(f"unknown package {name!r} (looked in: {where})")

    return resolve


def _resolve_filename(
    filename: str, base: Path, resolve_package: PackageResolver
) -> tuple[Path | None, str]:
    """``(absolute path, '')`` of a URDF file reference, or ``(None, why)``."""
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        name, _, rel = rest.partition("/")
        if not name or not rel:
            return None, "a package URL must be package://NAME/path"
        try:
            root = Path(resolve_package(name))
        except InputError as exc:
            return None, str(exc)
        return (root / rel).resolve(), ""
    if filename.startswith("file://"):
        parsed = urllib.parse.urlparse(filename)
        p = Path(urllib.parse.unquote(parsed.netloc + parsed.path))
    else:
        p = Path(filename)
    p = p.expanduser()
    return (p if p.is_absolute() else base / p).resolve(), ""


# --------------------------------------------------------------------------------------------
# preparation
# --------------------------------------------------------------------------------------------
def prepare_urdf(
    urdf_path: str | Path,
    resolve_package: PackageResolver | None = None,
    package_dirs: Sequence[str | Path] | None = None,
    joint_limits: Mapping[str, JointLimits] | None = None,
) -> PreparedUrdf:
    """Read ``urdf_path`` and prepare its XML for pinocchio (module docstring).

    Args:
        urdf_path: the URDF file.
        resolve_package: a package's root folder from its name (default:
            :func:`package_resolver` of ``package_dirs``).
        package_dirs: folders holding packages as ``<dir>/NAME`` (default resolver only).
        joint_limits: joint name -> :class:`JointLimits` overrides.

    Raises:
        InputError: naming the file and the part: unreadable or invalid XML, an unsupported
            joint type, missing position or velocity limits, an unknown overridden or
            mimicked joint, a collision mesh whose file does not exist or whose package is
            unknown.
    """
    path = Path(urdf_path)
    if not path.is_file():
        raise InputError(f"URDF file not found: {path}")
    resolver = resolve_package or package_resolver(package_dirs)
    try:
        root = ET.fromstring(path.read_text(encoding="utf-8"))
    except ET.ParseError as exc:
        raise InputError(f"cannot parse URDF {path}: not valid XML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read URDF file {path}: {exc}") from None
    if root.tag != "robot":
        raise InputError(f"URDF file {path}: the root element is <{root.tag}>, not <robot>")
    overrides = dict(joint_limits or {})
    joints = root.findall("joint")
    names = [j.get("name", "") for j in joints]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise InputError(
            f"URDF file {path}: joint limits given for unknown joints {unknown} "
            f"(joints: {', '.join(names)})"
        )
    continuous: list[str] = []
    types: dict[str, str] = {}
    direct_mimics: dict[str, MimicJoint] = {}
    for j, name in zip(joints, names, strict=True):
        jtype = j.get("type", "")
        if jtype not in _SUPPORTED:
            raise InputError(
                f"URDF file {path}: joint {name!r} has type {jtype!r}; only revolute, "
                "continuous, prismatic and fixed joints are supported"
            )
        if jtype == "fixed":
            if name in overrides:
                raise InputError(f"URDF file {path}: joint {name!r} is fixed; it has no limits")
            types[name] = jtype
            continue
        if jtype == "continuous":
            continuous.append(name)
            j.set("type", "revolute")
        types[name] = j.get("type", "")
        _prepare_limit(path, j, name, jtype, overrides.get(name))
        mimic = j.find("mimic")
        if mimic is not None:
            direct_mimics[name] = _mimic_of(path, name, mimic)
    mimics = _compose_mimics(path, direct_mimics, set(names))
    _resolve_meshes(path, root, resolver)
    accel = {
        n: float(lim.acceleration) for n, lim in overrides.items() if lim.acceleration is not None
    }
    return PreparedUrdf(
        urdf_path=path,
        xml=ET.tostring(root, encoding="unicode"),
        continuous_joints=tuple(continuous),
        mimic_joints=mimics,
        joint_types=types,
        acceleration_overrides=accel,
        resolve_package=resolver,
    )


def _float_attr(path: Path, el: ET.Element, attr: str, what: str) -> float | None:
    text = el.get(attr)
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        raise InputError(f"URDF file {path}: {what} {attr}={text!r} is not a number") from None


def _prepare_limit(
    path: Path, joint: ET.Element, name: str, jtype: str, override: JointLimits | None
) -> None:
    """Apply ``override`` to the joint's ``<limit>`` (made for a continuous joint) and check
    that it has position limits (revolute, prismatic) and a positive velocity limit."""
    limit = joint.find("limit")
    if limit is None:
        limit = ET.SubElement(joint, "limit")
    what = f"joint {name!r} <limit>"
    lower = _float_attr(path, limit, "lower", what)
    upper = _float_attr(path, limit, "upper", what)
    velocity = _float_attr(path, limit, "velocity", what)
    if jtype == "continuous":
        lower, upper = -CONTINUOUS_LIMIT, CONTINUOUS_LIMIT
    if override is not None:
        lower = lower if override.lower is None else float(override.lower)
        upper = upper if override.upper is None else float(override.upper)
        velocity = velocity if override.velocity is None else float(override.velocity)
    hint = f"(it can be overridden: joint_limits={{{name!r}: JointLimits(...)}})"
    if lower is None or upper is None:
        raise InputError(
            f"URDF file {path}: {jtype} joint {name!r} has no position limits "
            f"<limit lower=... upper=...> {hint}"
        )
    if not (math.isfinite(lower) and math.isfinite(upper)) or lower > upper:
        raise InputError(
            f"URDF file {path}: joint {name!r} position limits [{lower}, {upper}] are not a "
            f"finite range {hint}"
        )
    if velocity is None or not math.isfinite(velocity) or velocity <= 0.0:
        why = "missing" if velocity is None else f"{velocity}, not positive"
        raise InputError(f"URDF file {path}: joint {name!r} velocity limit is {why} {hint}")
    limit.set("lower", repr(float(lower)))
    limit.set("upper", repr(float(upper)))
    limit.set("velocity", repr(float(velocity)))
    if limit.get("effort") is None:
        limit.set("effort", "0")  # urdfdom requires it; planning does not use it


def _mimic_of(path: Path, name: str, mimic: ET.Element) -> MimicJoint:
    leader = mimic.get("joint")
    if not leader:
        raise InputError(f"URDF file {path}: joint {name!r} <mimic> names no joint")
    what = f"joint {name!r} <mimic>"
    m = _float_attr(path, mimic, "multiplier", what)
    c = _float_attr(path, mimic, "offset", what)
    return MimicJoint(leader, 1.0 if m is None else m, 0.0 if c is None else c)


def _compose_mimics(
    path: Path, direct: dict[str, MimicJoint], joint_names: set[str]
) -> dict[str, MimicJoint]:
    """Every mimic joint in terms of a non-mimic leader (chains composed, cycles refused)."""
    out: dict[str, MimicJoint] = {}
    for name, mj in direct.items():
        m, c, leader, seen = mj.multiplier, mj.offset, mj.leader, [name]
        while leader in direct:
            if leader in seen:
                raise InputError(f"URDF file {path}: mimic joints {seen} form a cycle")
            seen.append(leader)
            nxt = direct[leader]
            m, c, leader = m * nxt.multiplier, m * nxt.offset + c, nxt.leader
        if leader not in joint_names:
            raise InputError(f"URDF file {path}: joint {name!r} mimics unknown joint {leader!r}")
        out[name] = MimicJoint(leader, m, c)
    return out


def _resolve_meshes(path: Path, root: ET.Element, resolver: PackageResolver) -> None:
    """Mesh filenames made absolute; a collision mesh that cannot be found is an InputError
    (a visual one is left as written: :func:`visual_meshes` reports it)."""
    base = path.parent
    for link in root.findall("link"):
        lname = link.get("name", "")
        for kind in ("collision", "visual"):
            for el in link.findall(kind):
                mesh = el.find("geometry/mesh")
                if mesh is None:
                    continue
                written = mesh.get("filename", "")
                if not written:
                    if kind == "collision":
                        raise InputError(
                            f"URDF file {path}: collision mesh of link {lname!r} has no filename"
                        )
                    continue
                resolved, why = _resolve_filename(written, base, resolver)
                if resolved is not None and resolved.is_file():
                    mesh.set("filename", str(resolved))
                elif kind == "collision":
                    where = why or f"looked at {resolved}"
                    raise InputError(
                        f"URDF file {path}: collision mesh {written!r} of link {lname!r} "
                        f"not found ({where})"
                    )


# --------------------------------------------------------------------------------------------
# visual geometry
# --------------------------------------------------------------------------------------------
def _origin(el: ET.Element, path: Path, what: str) -> np.ndarray:
    T = np.eye(4)
    o = el.find("origin")
    if o is not None:
        xyz = _vector(path, o.get("xyz"), 3, f"{what} origin xyz", 0.0)
        rpy = _vector(path, o.get("rpy"), 3, f"{what} origin rpy", 0.0)
        T[:3, :3] = rpy_to_matrix(*rpy)
        T[:3, 3] = xyz
    return T


def _vector(path: Path, text: str | None, n: int, what: str, default: float) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    try:
        v = np.array([float(x) for x in text.split()], dtype=np.float64)
    except ValueError:
        v = np.zeros(0)
    if v.shape == (1,) and n == 3:
        v = np.repeat(v, 3)
    if v.shape != (n,):
        raise InputError(f"URDF file {path}: {what} {text!r} is not {n} numbers")
    return v


def _materials(root: ET.Element, path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for m in root.findall("material"):
        c = m.find("color")
        if c is not None and c.get("rgba"):
            out[m.get("name", "")] = _vector(path, c.get("rgba"), 4, "material rgba", 1.0)
    return out


def visual_meshes(prepared: PreparedUrdf, load: bool = True) -> list[VisualMesh]:
    """The visual elements of every link of a prepared URDF, in file order.

    Meshes are loaded with trimesh (scale applied) when ``load``; primitives (box, cylinder,
    sphere) are tessellated. The colour is the visual's material, inline or named at the top
    of the file. A mesh file that cannot be found or read is an InputError naming the file,
    the link and the filename as written.
    """
    # heavy: trimesh (tamp --help imports this module, via tamp.tools.workers.warm)
    import trimesh

    path = prepared.urdf_path
    root = ET.fromstring(prepared.xml)
    resolver = prepared.resolve_package or package_resolver()
    named = _materials(root, path)
    out: list[VisualMesh] = []
    for link in root.findall("link"):
        lname = link.get("name", "")
        for el in link.findall("visual"):
            geom = el.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            shape = geom[0]
            what = f"visual of link {lname!r}"
            T = _origin(el, path, what)
            rgba = _visual_colour(el, named, path)
            scale = np.ones(3)
            filename: Path | None = None
            if shape.tag == "mesh":
                written = shape.get("filename", "")
                resolved, why = _resolve_filename(written, path.parent, resolver)
                if resolved is None or not resolved.is_file():
                    where = why or f"looked at {resolved}"
                    raise InputError(
                        f"URDF file {path}: visual mesh {written!r} of link {lname!r} not "
                        f"found ({where})"
                    )
                filename = resolved
                scale = _vector(path, shape.get("scale"), 3, f"{what} mesh scale", 1.0)
                tm = None
                if load:
                    try:
                        tm = cast(trimesh.Trimesh, trimesh.load(str(resolved), force="mesh"))
                    except Exception as exc:  # trimesh raises many types on broken files
                        raise InputError(
                            f"URDF file {path}: cannot load visual mesh {written!r} of link "
                            f"{lname!r}: {exc}"
                        ) from None
            else:
                tm = _primitive(path, shape, what)
            verts = faces = None
            if tm is not None:
                verts = np.array(tm.vertices, dtype=np.float64) * scale
                faces = np.array(tm.faces, dtype=np.int64)
            out.append(VisualMesh(lname, T, verts, faces, rgba, filename, scale))
    return out


def _visual_colour(el: ET.Element, named: dict[str, np.ndarray], path: Path) -> np.ndarray | None:
    mat = el.find("material")
    if mat is None:
        return None
    c = mat.find("color")
    if c is not None and c.get("rgba"):
        return _vector(path, c.get("rgba"), 4, "material rgba", 1.0)
    return named.get(mat.get("name", ""))


def _primitive(path: Path, shape: ET.Element, what: str):  # -> trimesh.Trimesh
    """A tessellated URDF primitive (box, cylinder along z, sphere)."""
    # heavy: trimesh (tamp --help imports this module, via tamp.tools.workers.warm)
    import trimesh

    def num(attr: str) -> float:
        v = _float_attr(path, shape, attr, f"{what} {shape.tag}")
        if v is None or v <= 0:
            raise InputError(f"URDF file {path}: {what} {shape.tag} needs a positive {attr}")
        return v

    if shape.tag == "box":
        return trimesh.creation.box(_vector(path, shape.get("size"), 3, f"{what} box size", 0))
    if shape.tag == "cylinder":
        return trimesh.creation.cylinder(radius=num("radius"), height=num("length"))
    if shape.tag == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=num("radius"))
    raise InputError(f"URDF file {path}: {what} has unsupported geometry <{shape.tag}>")
