"""The action of ``tamp robot check`` (:mod:`tamp.tools.commands.robot`): load a robot from a
scene or a URDF (tolerantly: collision meshes that do not load are left out and listed),
derive its self-collision matrix through the cache, measure its reach and print the report."""

from __future__ import annotations

import argparse
import json
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import trimesh

from lowlevel.collision import CollisionScene
from lowlevel.collision_matrix import REASONS, CollisionMatrix, sample_configurations
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_home import check_home
from lowlevel.robot_loading import parse_srdf
from midlevel.cache import cached_collision_matrix
from tamp.core.robot_setup import build_robot
from tamp.core.scene import load_scene
from tamp.formats.paths import PACKAGE_SCHEME, resolve_package_url

__all__ = ["run", "RobotReport", "check_robot", "default_tcp_frame", "REACH_BAND"]

#: Metres above the table of the TCP positions the reach is measured over.
REACH_BAND = (0.0, 0.3)


@dataclass
class RobotReport:
    """What ``tamp robot check`` reports (see :mod:`tamp.tools.commands.robot`)."""

    source: str
    name: str
    tcp_frame: str
    flange_frame: str
    joints: list[dict]
    matrix: CollisionMatrix
    cache_hit: bool
    reach: float | None  # metres; None: no sample in the band
    reach_samples: int  # the samples the reach was measured over
    home: list[float]
    home_problem: str | None
    unloaded_meshes: list[str] = field(default_factory=list)
    srdf: dict | None = None
    home_source: str | None = None  # where a scene's home came from (scene, SRDF, found)

    def to_json(self) -> dict:
        m = self.matrix
        return {
            "source": self.source,
            "robot": self.name,
            "tcp_frame": self.tcp_frame,
            "flange_frame": self.flange_frame,
            "joints": self.joints,
            "reach": self.reach,
            "reach_samples": self.reach_samples,
            "reach_band": list(REACH_BAND),
            "home": self.home,
            "home_problem": self.home_problem,
            "home_source": self.home_source,
            "collision_matrix": {
                "samples": m.samples,
                "seed": m.seed,
                "always_fraction": m.always_fraction,
                "width": m.width,
                "cache_hit": self.cache_hit,
                "counts": m.counts(),
                "disabled": [{"links": [a, b], "reason": r} for a, b, r in m.disabled],
                "checked": [list(p) for p in m.checked],
            },
            "unloaded_meshes": self.unloaded_meshes,
            "srdf": self.srdf,
        }

    def text(self) -> str:
        m = self.matrix
        lines = [f"robot {self.name} ({self.source})", "arm joints (position limits, velocity):"]
        for j in self.joints:
            unit = "rad" if j["revolute"] else "m"
            lines.append(
                f"  {j['name']}: [{j['lower']:.4f}, {j['upper']:.4f}] {unit}, "
                f"{j['velocity']:.3f} {unit}/s"
            )
        lines.append(f"TCP frame: {self.tcp_frame} (flange: {self.flange_frame})")
        band = f"{REACH_BAND[0]:g} to {REACH_BAND[1]:g} m above the table"
        if self.reach is None:
            lines.append(f"reach: no collision-free sample with the TCP {band}")
        else:
            lines.append(
                f"reach: {self.reach:.3f} m from the base (TCP {band}, "
                f"{self.reach_samples} collision-free samples)"
            )
        home = ", ".join(f"{v:.4f}" for v in self.home)
        lines.append(f"home: [{home}] " + (self.home_problem or "collision-free"))
        if self.home_source is not None:
            lines.append(f"  from: {self.home_source}")
        counts = m.counts()
        cached = " (from the cache)" if self.cache_hit else ""
        lines.append(
            f"self-collision matrix ({m.samples} samples, seed {m.seed}{cached}): "
            + ", ".join(f"{counts[r]} {r}" for r in REASONS)
            + f", {counts['checked']} checked"
        )
        for a, b, r in m.disabled:
            lines.append(f"  disabled {a} {b} ({r})")
        for a, b in m.checked:
            lines.append(f"  checked {a} {b}")
        if self.srdf is not None:
            s = self.srdf
            lines.append(
                f"SRDF {s['file']}: {s['agree']} of {s['pairs']} pairs classified alike; "
                f"disabled by the SRDF only: {len(s['srdf_only'])}, by the matrix only: "
                f"{len(s['matrix_only'])}"
            )
            lines += [f"  SRDF only {a} {b}" for a, b in s["srdf_only"]]
            lines += [f"  matrix only {a} {b}" for a, b in s["matrix_only"]]
        if self.unloaded_meshes:
            lines.append("collision meshes not loaded (left out):")
            lines += [f"  {u}" for u in self.unloaded_meshes]
        else:
            lines.append("collision meshes not loaded: none")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# tolerant URDF loading
# --------------------------------------------------------------------------------------------
def _mesh_path(filename: str, urdf: Path) -> Path:
    if filename.startswith(PACKAGE_SCHEME):
        return resolve_package_url(filename, "mesh filename")
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    p = Path(filename)
    return p if p.is_absolute() else (urdf.parent / p).resolve()


def _mesh_problem(path: Path) -> str | None:
    """Why the mesh file does not load as a triangle mesh, or ``None`` when it does."""
    if not path.is_file():
        return "file not found"
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many types on broken files
        return f"{type(exc).__name__}: {exc}"
    if len(getattr(mesh, "faces", ())) == 0:
        return "no triangles"
    return None


def _parse_urdf(urdf: Path) -> ET.Element:
    if not urdf.is_file():
        raise InputError(f"URDF file not found: {urdf}")
    try:
        return ET.parse(urdf).getroot()
    except ET.ParseError as exc:
        raise InputError(f"URDF file {urdf} is not valid XML: {exc}") from None


def default_tcp_frame(urdf: str | Path) -> str:
    """The last link of the chain of a URDF: the leaf link with the most revolute (or
    continuous) joints above it, then the fewest prismatic ones (a finger is not the TCP),
    then the deepest; ties go to the link declared last."""
    root = _parse_urdf(Path(urdf))
    parent: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint type)
    for j in root.findall("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is not None and c is not None:
            parent[c.get("link", "")] = (p.get("link", ""), j.get("type", "fixed"))
    links = [lk.get("name", "") for lk in root.findall("link")]
    parents = {p for p, _ in parent.values()}
    best: tuple[int, int, int, int] | None = None
    name = ""
    for order, link in enumerate(links):
        if link in parents:
            continue
        revolute = prismatic = depth = 0
        k, seen = link, set()
        while k in parent and k not in seen:
            seen.add(k)
            k, kind = parent[k]
            revolute += kind in ("revolute", "continuous")
            prismatic += kind == "prismatic"
            depth += 1
        key = (revolute, -prismatic, depth, order)
        if best is None or key > best:
            best, name = key, link
    if not name:
        raise InputError(f"URDF file {urdf} has no link")
    return name


@contextmanager
def tolerant_urdf(urdf: str | Path) -> Iterator[tuple[Path, list[str]]]:
    """``(path, problems)``: the URDF itself when every collision mesh loads, else a copy (in a
    temporary folder, removed on exit; mesh paths made absolute) without the collision
    elements whose mesh does not load, and one line per left-out mesh."""
    urdf = Path(urdf)
    root = _parse_urdf(urdf)
    problems: list[str] = []
    for link in root.findall("link"):
        for col in list(link.findall("collision")):
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            filename = mesh.get("filename", "")
            try:
                why = _mesh_problem(_mesh_path(filename, urdf))
            except InputError as exc:
                why = str(exc)
            if why is not None:
                problems.append(f"link {link.get('name')}: {filename} ({why})")
                link.remove(col)
    if not problems:
        yield urdf, problems
        return
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        try:
            mesh.set("filename", str(_mesh_path(filename, urdf)))
        except InputError:
            pass  # a visual mesh: pinocchio does not load them for collision
    with tempfile.TemporaryDirectory(prefix="tamp-robot-") as folder:
        path = Path(folder) / urdf.name
        ET.ElementTree(root).write(path)
        yield path, problems


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------
def _joints(robot: Robot) -> list[dict]:
    model = robot.model
    revolute = [
        not model.joints[model.getJointId(n)].shortname().startswith("JointModelP")
        for n in robot.arm_joint_names
    ]
    return [
        {
            "name": n,
            "lower": float(lo),
            "upper": float(hi),
            "velocity": float(v),
            "revolute": rv,
        }
        for n, lo, hi, v, rv in zip(
            robot.arm_joint_names,
            robot.q_lower,
            robot.q_upper,
            robot.velocity_limits,
            revolute,
            strict=True,
        )
    ]


def _reach(robot: Robot, samples: int, seed: int) -> tuple[float | None, int]:
    """The reach (m) and the number of samples it is measured over (see the command's help)."""
    table = CollisionScene()
    table.add_halfspace("table")
    Q = sample_configurations(robot, samples, np.random.default_rng(seed))
    ok = RobotCollisionChecker(robot, table).is_valid_batch(Q, robot.width_limits[1])
    T = robot.fk_batch(Q[ok])
    z = T[:, 2, 3]
    band = (z >= REACH_BAND[0]) & (z <= REACH_BAND[1])
    if not band.any():
        return None, 0
    d = np.linalg.norm(T[band, :2, 3] - robot.T_world_base[:2, 3], axis=1)
    return float(d.max()), int(band.sum())


def _srdf_comparison(srdf: Path, matrix: CollisionMatrix) -> dict:
    disabled, _ = parse_srdf(srdf)
    ours = matrix.disabled_pairs
    links = sorted(matrix.links)
    pairs = [frozenset((a, b)) for i, a in enumerate(links) for b in links[i + 1 :]]
    srdf_only = sorted(tuple(sorted(p)) for p in pairs if p in disabled and p not in ours)
    ours_only = sorted(tuple(sorted(p)) for p in pairs if p in ours and p not in disabled)
    return {
        "file": str(srdf),
        "pairs": len(pairs),
        "agree": len(pairs) - len(srdf_only) - len(ours_only),
        "srdf_only": srdf_only,
        "matrix_only": ours_only,
    }


def _flange_frame(robot: Robot) -> str:
    if robot.tool is not None:
        return robot.tool.flange_frame
    return str(robot.model.frames[robot.model.getFrameId(robot.tcp_frame)].name)


def check_robot(
    robot: Robot,
    source: str,
    samples: int,
    seed: int,
    cache_dir: str | None,
    use_cache: bool,
    srdf: Path | None = None,
    unloaded: list[str] | None = None,
) -> RobotReport:
    """The report of ``tamp robot check`` for a loaded ``robot``."""
    matrix, hit = cached_collision_matrix(robot, cache_dir, use_cache, samples=samples, seed=seed)
    derived = robot.with_disabled_pairs(matrix.disabled_pairs)
    reach, n_reach = _reach(derived, samples, seed)
    table = CollisionScene()
    table.add_halfspace("table")
    try:
        check_home(derived, derived.q_home, table)
        problem = None
    except InputError as exc:
        problem = str(exc)
    return RobotReport(
        source=source,
        name=robot.name,
        tcp_frame=robot.tcp_frame,
        flange_frame=_flange_frame(robot),
        joints=_joints(robot),
        matrix=matrix,
        cache_hit=hit,
        reach=reach,
        reach_samples=n_reach,
        home=[float(v) for v in robot.q_home],
        home_problem=problem,
        unloaded_meshes=list(unloaded or []),
        srdf=None if srdf is None else _srdf_comparison(srdf, matrix),
    )


def run(args: argparse.Namespace) -> int:
    if args.samples < 1:
        raise InputError(
            f"--samples must be a positive number of configurations, got {args.samples}"
        )
    path = Path(args.model)
    srdf = None if args.srdf is None else Path(args.srdf)
    if srdf is not None and not srdf.is_file():
        raise InputError(f"--srdf {srdf}: file not found")
    use_cache = not args.no_cache
    suffix = path.suffix.lower()
    if suffix == ".toml":
        if args.tcp_frame:
            raise InputError("--tcp-frame applies to a URDF; a scene file names its TCP")
        setup = build_robot(load_scene(path).robot, cache_dir=args.cache_dir, use_cache=use_cache)
        report = check_robot(setup.robot, str(path), args.samples, args.seed, args.cache_dir,
                             use_cache, srdf)  # fmt: skip
        report = replace(report, home_source=setup.home_source)
    elif suffix == ".urdf":
        tcp = args.tcp_frame or default_tcp_frame(path)
        with tolerant_urdf(path) as (loadable, unloaded):
            robot = Robot.from_urdf(loadable, tcp, srdf_path=srdf)
            report = check_robot(robot, str(path), args.samples, args.seed, args.cache_dir,
                                 use_cache, srdf, unloaded)  # fmt: skip
    else:
        raise InputError(f"{path}: expected a scene file (.toml) or a URDF file (.urdf)")
    print(json.dumps(report.to_json(), indent=1) if args.json else report.text())
    return 0
