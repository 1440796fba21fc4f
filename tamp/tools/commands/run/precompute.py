"""The action of ``tamp precompute`` (:mod:`tamp.tools.commands.precompute`): the jobs (mesh x
gripper x robot in a scene's static world) run on an executor, one line per job."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lowlevel.errors import InputError
from midlevel.catalogue import CATALOGUE
from tamp.core.pddl import DOMAINS_DIR
from tamp.core.scene import load_scene
from tamp.formats import is_mesh_file
from tamp.tools.batch.precompute import precompute_jobs, precompute_one
from tamp.tools.batch.runner import prepare_cache
from tamp.tools.batch.spec import load_spec, mesh_list
from tamp.tools.commands.run.batch import make_executor

__all__ = ["run"]


def _meshes(args, scene_path, spec, spec_dir) -> list[tuple[str, float]]:
    if args.catalogue:
        return [(name, 1.0) for name in CATALOGUE]
    if args.objects:
        out = []
        for o in args.objects:
            if is_mesh_file(o):
                path = Path(o).expanduser().resolve()
                if not path.is_file():
                    raise InputError(f"--objects: mesh file not found: {o}")
                out.append((str(path), args.scale))
            elif o in CATALOGUE:
                out.append((o, 1.0))
            else:
                raise InputError(
                    f"--objects: {o!r} is neither a catalogue object ({', '.join(CATALOGUE)}) "
                    "nor a mesh file"
                )
        return out
    if spec is not None and spec.objects.template is None:
        return [(m, spec.objects.scale) for m in mesh_list(spec, spec_dir)]
    scene = load_scene(scene_path)
    names = spec.objects.template if spec is not None else list(scene.objects)
    seen: dict[tuple[str, float], None] = {}
    for n in names:
        o = scene.object(n)
        seen[(o.mesh, float(o.scale))] = None
    if not seen:
        raise InputError(f"{scene_path}: no objects; name them with --objects or --catalogue")
    return list(seen)


def run(args: argparse.Namespace) -> int:
    if args.spec and args.scene:
        raise InputError("give --spec or --scene, not both")
    spec = spec_dir = None
    if args.spec:
        spec = load_spec(args.spec)
        spec_dir = Path(args.spec).resolve().parent
        scene_path = (spec_dir / spec.template.scene).resolve()
        robots, grippers = args.robots or spec.robots, args.grippers or spec.grippers
    else:
        scene_path = Path(args.scene) if args.scene else DOMAINS_DIR / "packing" / "scene.toml"
        robots, grippers = args.robots, args.grippers
    if not scene_path.is_file():
        raise InputError(f"scene file not found: {scene_path}")
    cache_dir = None if args.cache_dir is None else str(Path(args.cache_dir).expanduser())
    meshes = _meshes(args, scene_path, spec, spec_dir)
    jobs = precompute_jobs(scene_path, meshes, robots, grippers, cache_dir)
    failed = 0
    prepare_cache(cache_dir)
    with make_executor(args) as executor:
        if not args.quiet:
            print(f"[precompute] {len(jobs)} jobs on {executor.description}", file=sys.stderr)
        for done in executor.map(precompute_one, jobs):
            job = jobs[done.index]
            what = f"{Path(job.mesh).name} + {job.gripper} on {job.robot}"
            out = done.value
            error = done.error if out is None else out.error
            if error is not None:
                failed += 1
                print(f"{what}: failed: {error}")
                continue
            state = "grasps and placements were cached" if out.warm else "planned"
            print(
                f"{what}: {out.grasps} grasps, {out.placements} placements, "
                f"{out.regrasp_nodes} regrasp nodes ({state}, {out.seconds:.1f} s)"
            )
    print(f"{len(jobs) - failed} of {len(jobs)} cached" + (f", {failed} failed" if failed else ""))
    return 0 if failed == 0 else 1
