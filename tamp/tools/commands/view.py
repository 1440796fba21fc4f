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
import sys
from pathlib import Path

from lowlevel.errors import InputError
from tamp.tools.commands.common import CLI_SCALE_HINT, check_output_file

__all__ = ["register", "run", "build_view_scene", "open_view"]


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
    p.set_defaults(func=run)


def _layers(text: str | None) -> tuple[str, ...] | None:
    from tamp.tools.view.model import LAYERS

    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in LAYERS or n == "world"]
    if bad:
        raise InputError(
            f"--layers: unknown layer {bad[0]!r} (known: "
            f"{', '.join(n for n in LAYERS if n != 'world')})"
        )
    return names


def build_view_scene(args: argparse.Namespace):
    """The :class:`~tamp.tools.view.model.ViewerScene` of the command's target."""
    target = args.target
    cache = {"cache_dir": args.cache_dir, "use_cache": not args.no_cache}
    suffix = Path(target).suffix.lower()
    if args.grasps or args.placements:
        if suffix in (".json", ".toml"):
            raise InputError("--grasps and --placements are for an OBJECT, not a plan or scene")
        from midlevel.objects import MeshScaleError, load_object
        from tamp.tools.view.objects import scene_from_object

        try:
            obj = load_object(target, scale=args.scale)
        except MeshScaleError as exc:
            raise exc.with_hint(CLI_SCALE_HINT) from None
        return scene_from_object(
            obj,
            args.gripper,
            mu=args.mu,
            grasps=args.grasps,
            placements=args.placements,
            **cache,
        )
    if suffix == ".json":
        from tamp.tools.view.scene import scene_from_plan_file

        return scene_from_plan_file(target, fps=args.fps, overlays=not args.no_overlays, **cache)
    if suffix == ".toml":
        from tamp.tools.view.scene import scene_from_scene_file

        return scene_from_scene_file(target, **cache)
    raise InputError(
        f"{target}: give a plan (.json), a scene (.toml), or an object with --grasps and/or "
        "--placements"
    )


def open_view(scene, html: str | None, port: int, layers=None, out=None) -> int:
    """Write ``scene``'s page to ``html``, or serve it on ``port`` until Ctrl-C; messages go
    to ``out`` (default stdout)."""
    out = sys.stdout if out is None else out
    from tamp.tools.view.page import page_html, write_html

    layers_on = layers
    if html is not None:
        path = write_html(scene, html, layers_on)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)", file=out)
        return 0
    from tamp.tools.view.server import serve_page

    server = serve_page(page_html(scene, layers_on), port)
    print(f"viewer at {server.url} (Ctrl-C to stop)", file=out, flush=True)
    try:
        server.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


def run(args: argparse.Namespace) -> int:
    check_output_file("--html", args.html)
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be 0..65535, got {args.port}")
    layers = _layers(args.layers)
    scene = build_view_scene(args)
    return open_view(scene, args.html, args.port, layers)
