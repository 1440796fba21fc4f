"""``tamp view PLAN.json | SCENE.toml | OBJECT``: look at a plan, a scene or an object in the
browser (three.js, everything in one page, nothing fetched from the network).

* ``PLAN.json``: the robot, gripper, table, obstacles and objects animated along the plan's
  trajectories, with a timeline, play/pause, speed, jumps to the key poses and toggles for
  the grasps of the current placement, the placements at the regrasp spots, the TCP path and
  the collision geometry.
* ``SCENE.toml``: the scene before planning (robot at home, objects at their starts, goals as
  ghosts, the regrasp spots).
* ``OBJECT`` (catalogue name or mesh file) with ``--grasps`` and/or ``--placements``: its
  grasps as gripper glyphs and its stable placements side by side.

``--html FILE`` writes the page and exits; otherwise the page is served on
``http://127.0.0.1:PORT/`` (``--port``, 0 = a free port; the URL is printed) until Ctrl-C.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="look at a plan, a scene or an object in the browser (3-D, animated)",
        description="An interactive 3-D viewer in the browser: a plan animated along its "
        "trajectories, a scene file, or an object's grasps and placements. Writes one "
        "self-contained HTML file (--html) or serves it on localhost.",
    )
    p.add_argument("target", metavar="PLAN|SCENE|OBJECT", help="plan JSON, scene TOML, or object")
    p.add_argument("--html", metavar="FILE", help="write the page to FILE and exit")
    p.add_argument(
        "--port", type=int, default=8080, metavar="N", help="port to serve on (0: any free one)"
    )
    p.add_argument("--fps", type=float, default=30.0, help="animation samples per second")
    p.add_argument(
        "--layers", metavar="L,L", help="layers shown at first (visual, collision, goals, "
        "grasps, placements, path; default visual,goals,path)",
    )  # fmt: skip
    p.add_argument("--grasps", action="store_true", help="OBJECT: show its grasps")
    p.add_argument("--placements", action="store_true", help="OBJECT: show its placements")
    p.add_argument("--gripper", default="panda", help="OBJECT: panda or robotiq85")
    p.add_argument("--mu", type=float, default=0.3, help="OBJECT: friction coefficient")
    p.add_argument("--scale", type=float, default=1.0, help="OBJECT: mesh scale (0.001 for mm)")
    p.add_argument(
        "--no-overlays", action="store_true",
        help="PLAN: skip the grasp and placement layers (no grasp planning)",
    )  # fmt: skip
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.set_defaults(action="tamp.tools.commands.run.view:run")
