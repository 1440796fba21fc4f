"""Mid-level planners on meshes as users bring them: rough, noisy, concave, open, large.

The benchmark makes its meshes (seeded) and writes them as STL files, so that each goes
through :func:`midlevel.objects.load_object` the way a user's file does (hole closing, the
convex-hull substitute, the union of overlapping parts):

* ``rough_box``: a box (1 x 0.6 x 0.4 of the size) subdivided three times, every vertex
  moved by up to 0.5 % of the size;
* ``noisy_sphere``: a 5120-face icosphere with 1 % radial noise;
* ``concave_union``: a cross of two overlapping bars written as one file (the parts are
  merged on loading);
* ``open_box``: a box (1 x 0.7 x 0.5) without its top side (closed on loading);
* ``torn_sphere``: a sphere with a quarter cut away (planned on its convex hull);
* ``large_sphere``: a sphere of about ``--large-faces`` faces (100 000 by default);
* ``cylinder``: a 256-sided cylinder (height the size, diameter half of it) tessellated
  into 16 320 faces.

Each mesh is made at every ``--sizes`` (its largest side, metres; default 3, 6 and 12 cm)
and planned in a child process of its own (so that the peak memory is that mesh's): grasps
with the Panda hand and the Robotiq 2F-85, then the stable placements with the Panda grasps
associated (table only, :func:`~midlevel.placements.associate_grasps`; not for more than
:data:`MAX_ASSOCIATED` placements), without the result cache. One row per mesh and size with the keys
``mesh``, ``size_m``, ``faces`` (after loading), ``repair`` (see
:attr:`midlevel.objects.ObjectModel.repair`), ``grasps_panda``, ``grasps_robotiq85``,
``placements`` (listed: every statically stable resting pose), ``holding`` (those that hold:
a tipping angle of 5 degrees or more, confirmed by the planner's MuJoCo drop test; the only
ones offered for a release), ``drop_stay`` and ``holding_tip`` (every listed placement dropped
again, harder: from 3 mm above its pose for 2 s, :data:`CHECK_HEIGHT`, :data:`CHECK_SETTLE_S`;
how many of all stay put within 5 mm / 5 degrees, ``None`` beyond :data:`MAX_DROPPED`
placements, and how many of the holding ones do not: the target is none), ``load_s``, ``grasps_s``
(both grippers), ``placements_s`` (the planner's drop test included), ``total_s``
(the three), ``peak_mb`` (the child's peak resident memory, imports included) and ``error``
(``None``, or the one-line error of a mesh that could not be planned) and ``note``
(``None``, or why the grasps were not associated).

Then, unless ``--grasp-noise`` is given empty, the grasps on noisy copies of the 50 x 30 x 70
mm box and of every catalogue object, next to the figures before pads seated, and the seconds
of grasp planning on the clean catalogue (:mod:`tamp.tools.bench.grasp_noise`; its rows follow in
``--json`` with their own keys).

And, unless ``--catalogue-noise 0``, one row per catalogue object and a noisy copy of it
(subdivided to at least 4,000 faces, Gaussian noise of ``--catalogue-noise`` metres on every
vertex, seeded; default 0.5 mm, a scan's), with the keys ``object``, ``noise_m``, ``clean``
and ``noisy`` (listed placements), ``clean_holding``, ``noisy_holding`` and ``kept`` (the
clean holding placements that the noisy copy holds too: one of its holding placements within
10 degrees of the same support normal).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import sys
import tempfile
import time
import warnings
from pathlib import Path

import manifold3d as m3
import numpy as np
import trimesh

from lowlevel.errors import InputError, MidLevelError, ReorientError
from midlevel.catalogue import CATALOGUE
from midlevel.droptest import drop_placements
from midlevel.grasps import GraspParams, plan_grasps
from midlevel.gripper import get_gripper
from midlevel.objects import ObjectModel, load_object
from midlevel.placements import associate_grasps, stable_placements
from tamp.tools.bench import progress as _progress
from tamp.tools.bench import write_rows
from tamp.tools.bench.grasp_noise import grasp_noise_rows, print_rows

__all__ = [
    "run", "make_mesh", "bench_mesh", "noisy_catalogue_rows",
    "TABLE_KEYS",
]  # fmt: skip

#: Keys of every row, in print order.
TABLE_KEYS = (
    "mesh", "size_m", "faces", "repair", "grasps_panda", "grasps_robotiq85", "placements",
    "holding", "drop_stay", "holding_tip", "load_s", "grasps_s", "placements_s", "total_s",
    "peak_mb", "error", "note",
)  # fmt: skip
#: More listed placements than this are not dropped again (a sphere lists hundreds).
MAX_DROPPED = 600
#: The bench's own drop of every listed placement: metres above its pose ...
CHECK_HEIGHT = 3e-3
#: ... and seconds simulated (harder than the planner's 1 mm and 1 s).
CHECK_SETTLE_S = 2.0
_GRIPPERS = ("panda", "robotiq85")
#: More stable placements than this (a finely tessellated curved surface rests on thousands
#: of facets) are counted but not associated with grasps, which would take minutes and
#: gigabytes; the row's error says so.
MAX_ASSOCIATED = 500


def _box_between(lo, hi):
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return trimesh.creation.box(hi - lo, trimesh.transformations.translation_matrix((lo + hi) / 2))


def make_mesh(name: str, size: float, seed: int = 0, large_faces: int = 100_000) -> trimesh.Trimesh:
    """The ``trimesh.Trimesh`` of benchmark mesh ``name`` (see the module docstring) whose
    largest side is about ``size`` metres; the noise is drawn with ``seed``."""
    rng = np.random.default_rng(seed)

    def from_manifold(solid) -> trimesh.Trimesh:
        mesh = solid.to_mesh64()
        return trimesh.Trimesh(
            np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts), process=True
        )

    if name == "rough_box":
        mesh = trimesh.creation.box([size, 0.6 * size, 0.4 * size])
        for _ in range(3):
            mesh = mesh.subdivide()
        mesh.vertices += rng.uniform(-0.005 * size, 0.005 * size, mesh.vertices.shape)
        return mesh
    if name == "noisy_sphere":
        mesh = trimesh.creation.icosphere(subdivisions=4, radius=size / 2)
        v = np.asarray(mesh.vertices)
        mesh.vertices = v * (1.0 + 0.01 * rng.standard_normal(len(v)))[:, None]
        return mesh
    if name == "concave_union":
        w, h = 0.3 * size, 0.3 * size
        bar_x = _box_between([-size / 2, -w / 2, 0.0], [size / 2, w / 2, h])
        bar_y = _box_between([-w / 2, -size / 2, 0.0], [w / 2, size / 2, h])
        union = trimesh.util.concatenate([bar_x, bar_y])
        assert isinstance(union, trimesh.Trimesh), "two meshes concatenate to a mesh"
        return union
    if name == "open_box":
        box = trimesh.creation.box([size, 0.7 * size, 0.5 * size])
        keep = box.face_normals[:, 2] < 0.5
        return trimesh.Trimesh(box.vertices, box.faces[keep], process=False)
    if name == "torn_sphere":
        sphere = trimesh.creation.icosphere(subdivisions=4, radius=size / 2)
        c = sphere.triangles_center
        keep = ~((c[:, 0] > 0) & (c[:, 2] > 0))
        mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False)
        mesh.remove_unreferenced_vertices()
        return mesh
    if name == "large_sphere":
        segments = max(8, int(round(np.sqrt(2.0 * large_faces) / 4.0)) * 4)
        return from_manifold(m3.Manifold.sphere(size / 2, segments))
    if name == "cylinder":
        solid = m3.Manifold.cylinder(size, size / 4, circular_segments=256)
        return from_manifold(solid.refine(4))
    raise ValueError(f"unknown benchmark mesh {name!r}")


def bench_mesh(path: str | Path, name: str, size: float) -> dict:
    """Load and plan the mesh file ``path`` in this process; its row (see the module
    docstring; ``peak_mb`` is this process's peak so far)."""
    row: dict = dict.fromkeys(TABLE_KEYS)
    row.update(mesh=name, size_m=size)
    try:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the repair is reported in the row
            obj = load_object(path)
        t1 = time.perf_counter()
        row.update(faces=len(obj.faces), repair=obj.repair or "-", load_s=round(t1 - t0, 3))
        grasps = {}
        for g in _GRIPPERS:
            grasps[g] = plan_grasps(obj, get_gripper(g), GraspParams())
            row[f"grasps_{g}"] = len(grasps[g])
        t2 = time.perf_counter()
        try:
            stable = stable_placements(obj)
        except MidLevelError:  # no stable facet
            stable = []
        placements = len(stable)
        row["holding"] = sum(p.holds for p in stable)
        if 0 < placements <= MAX_ASSOCIATED:
            associate_grasps(stable, grasps["panda"], get_gripper("panda"))
        elif placements:
            row["note"] = f"{placements} stable placements: grasps not associated"
        t3 = time.perf_counter()
        # every listed placement dropped again, harder (beyond MAX_DROPPED, the holding ones)
        again = stable if placements <= MAX_DROPPED else [p for p in stable if p.holds]
        if again:
            check = drop_placements(
                obj, [p.T_world_object for p in again], height=CHECK_HEIGHT,
                settle_s=CHECK_SETTLE_S,
            )  # fmt: skip
            if placements <= MAX_DROPPED:
                row["drop_stay"] = int(check.holds.sum())
            row["holding_tip"] = sum(
                bool(p.holds and not h) for p, h in zip(again, check.holds, strict=True)
            )
        elif placements:
            row["holding_tip"] = 0
        row.update(
            placements=placements,
            grasps_s=round(t2 - t1, 3),
            placements_s=round(t3 - t2, 3),
            total_s=round(t3 - t1, 3),
        )
    except ReorientError as exc:
        row["error"] = str(exc)
        row["repair"] = row["repair"] or "-"
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kilobytes on Linux
    row["peak_mb"] = round(
        peak_kb / (1024.0 * 1024.0) if sys.platform == "darwin" else peak_kb / 1024.0, 1
    )
    return row


def _child(path: str, name: str, size: float, queue) -> None:
    queue.put(bench_mesh(path, name, size))


def _bench_in_child(path: Path, name: str, size: float) -> dict:
    """:func:`bench_mesh` in a child process of its own (its peak memory is that mesh's)."""
    ctx = mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(str(path), name, size, queue))
    proc.start()
    try:
        row = queue.get(timeout=3600)
    finally:
        proc.join()
    return row


def _cell(value, width: int, fmt: str = "") -> str:
    return f"{'-' if value is None else format(value, fmt):>{width}}"


def run(args: argparse.Namespace) -> int:
    if any(not (0 <= s < 0.01) for s in args.grasp_noise):
        raise InputError(f"--grasp-noise must lie between 0 and 0.01 m, got {args.grasp_noise}")
    if any(not (0 < s < 2.0) for s in args.sizes):
        raise InputError(f"--sizes must lie between 0 and 2 m, got {args.sizes}")
    if not (0 <= args.catalogue_noise < 0.01):
        raise InputError(f"--catalogue-noise must lie in [0, 0.01) m, got {args.catalogue_noise}")
    if args.large_faces < 100:
        raise InputError(f"--large-faces must be at least 100, got {args.large_faces}")
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-generality-") as tmp:
        for name in args.meshes:
            for size in args.sizes:
                path = Path(tmp) / f"{name}_{round(size * 1000)}mm.stl"
                make_mesh(name, size, args.seed, args.large_faces).export(path)
                _progress(f"[generality] {name} at {size * 100:g} cm ...")
                row = _bench_in_child(path, name, size)
                rows.append(row)
                _progress(
                    f"[generality] {name} at {size * 100:g} cm: "
                    + (row["error"] or f"{row['total_s']:.2f} s, {row['peak_mb']:.0f} MB")
                )
    head = (
        f"{'mesh':<14} {'cm':>4} {'faces':>7} {'repair':>7} {'panda':>6} {'2f85':>6} "
        f"{'places':>6} {'hold':>5} {'stay':>5} {'h-tip':>5} {'load_s':>7} {'grasp_s':>7} "
        f"{'place_s':>7} {'total_s':>7} {'peak_MB':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['mesh']:<14} {r['size_m'] * 100:>4g} {_cell(r['faces'], 7)} "
            f"{_cell(r['repair'], 7)} {_cell(r['grasps_panda'], 6)} "
            f"{_cell(r['grasps_robotiq85'], 6)} {_cell(r['placements'], 6)} "
            f"{_cell(r['holding'], 5)} {_cell(r['drop_stay'], 5)} {_cell(r['holding_tip'], 5)} "
            f"{_cell(r['load_s'], 7, '.3f')} {_cell(r['grasps_s'], 7, '.3f')} "
            f"{_cell(r['placements_s'], 7, '.3f')} {_cell(r['total_s'], 7, '.3f')} "
            f"{_cell(r['peak_mb'], 7, '.0f')}"
            + (f"  error: {r['error']}" if r["error"] else "")
            + (f"  ({r['note']})" if r["note"] else "")
        )
    if args.grasp_noise:
        noise = grasp_noise_rows(args.grasp_noise, args.seed, progress=_progress)
        print()
        print_rows(noise)
        rows = [*rows, *noise]
    if args.catalogue_noise > 0:
        noisy = noisy_catalogue_rows(args.catalogue_noise, args.seed)
        print()
        head = f"{'object (noisy copy)':<20} {'places':>6} {'noisy':>6} {'hold':>5} {'noisy':>6} {'kept':>5}"
        print(head)
        print("-" * len(head))
        for r in noisy:
            print(
                f"{r['object']:<20} {r['clean']:>6} {r['noisy']:>6} {r['clean_holding']:>5} "
                f"{r['noisy_holding']:>6} {r['kept']:>5}"
            )
        rows = rows + noisy
    write_rows(args.json, rows)
    return 0 if all(r.get("error") is None for r in rows) else 1


#: A noisy copy's placement keeps a clean one when their support normals lie this close (rad).
KEPT_ANGLE = 0.17453292519943295  # 10 degrees


def noisy_catalogue_rows(noise: float, seed: int = 0) -> list[dict]:
    """The placements of every catalogue object and of a noisy copy of it (see the module
    docstring), one row each."""
    rng = np.random.default_rng(seed)
    rows = []
    for name in CATALOGUE:
        obj = load_object(name)
        mesh = obj.mesh.copy()
        while len(mesh.faces) < 4000:
            mesh = mesh.subdivide()
        mesh = trimesh.Trimesh(mesh.vertices + rng.normal(0.0, noise, mesh.vertices.shape),
                               mesh.faces)  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            copy = ObjectModel(name=f"{name}_noisy", mesh=mesh, source=f"noisy:{name}")
            clean, noisy = stable_placements(obj), stable_placements(copy)
        hold = [p.facet_normal for p in clean if p.holds]
        noisy_hold = np.array([p.facet_normal for p in noisy if p.holds]).reshape(-1, 3)
        kept = sum(bool(np.any(noisy_hold @ n >= np.cos(KEPT_ANGLE))) for n in hold)
        rows.append(
            {"object": name, "noise_m": noise, "clean": len(clean), "noisy": len(noisy),
             "clean_holding": len(hold), "noisy_holding": len(noisy_hold), "kept": kept}
        )  # fmt: skip
    return rows
