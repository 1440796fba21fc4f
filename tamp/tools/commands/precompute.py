"""``tamp precompute``: fill the persistent result cache so that later solves start warm.

For every object x gripper x robot, in the static world of a scene (table, obstacles, regrasp
spots, planner settings), the grasps, the stable placements and the regrasp nodes at the
scene's spots are planned and cached (:mod:`tamp.tools.batch.precompute`), one executor task each:

* ``--scene SCENE.toml`` (default: ``domains/packing/scene.toml``) gives the world; its
  objects' meshes, robot and gripper are the defaults of ``--objects``, ``--robots`` and
  ``--grippers``;
* ``--objects NAME|FILE ...`` catalogue names or mesh files, ``--catalogue`` every catalogue
  object, ``--scale`` the mesh files' scale;
* ``--spec SPEC.toml`` takes the scene, the objects, the robots and the grippers of a batch
  spec (``tamp batch``) instead;
* ``--local N`` / ``--address ADDR`` / ``--retries`` as in ``tamp batch``.

Use the same ``--cache-dir`` for the solves. Exit status 0 when every job succeeded, 1 when
some failed (each is printed with its reason), 2 an error.
"""

from __future__ import annotations

import argparse

from tamp.tools.commands.batch import add_executor_arguments

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "precompute",
        help="fill the result cache (grasps, placements, regrasp nodes) for later solves",
        description="Plan and cache the grasps, placements and regrasp nodes of objects x "
        "grippers x robots in a scene's static world, in parallel, so later solves start warm.",
    )
    p.add_argument("--scene", metavar="SCENE", help="scene TOML: the static world and spots")
    p.add_argument(
        "--spec", metavar="SPEC", help="batch spec: its scene, objects, robots, grippers"
    )
    p.add_argument("--objects", nargs="+", metavar="OBJ", help="catalogue names or mesh files")
    p.add_argument("--catalogue", action="store_true", help="every catalogue object")
    p.add_argument("--scale", type=float, default=1.0, help="uniform scale of mesh files")
    p.add_argument("--robots", nargs="+", metavar="R", help="robot names (default: the scene's)")
    p.add_argument(
        "--grippers", nargs="+", metavar="G", help="gripper names (default: the scene's)"
    )
    add_executor_arguments(p)
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(action="tamp.tools.commands.run.precompute:run")
