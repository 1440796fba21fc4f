"""The action of ``tamp view`` (:mod:`tamp.tools.commands.view`): the viewer scene of a plan, a
scene file or an object, written as one HTML page or served on localhost; :func:`open_view`
also serves ``tamp solve --view`` and ``tamp reorient --view``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from lowlevel.errors import InputError
from midlevel.objects import MeshScaleError, load_object
from tamp.tools.commands.common import CLI_SCALE_HINT, check_output_file
from tamp.tools.view.model import LAYERS, ViewerScene
from tamp.tools.view.objects import scene_from_object
from tamp.tools.view.page import page_html, write_html
from tamp.tools.view.scene import scene_from_plan_file, scene_from_scene_file
from tamp.tools.view.server import serve_page

__all__ = ["run", "build_view_scene", "open_view"]


def _layers(text: str | None) -> tuple[str, ...] | None:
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


def build_view_scene(args: argparse.Namespace) -> ViewerScene:
    """The :class:`~tamp.tools.view.scene.ViewerScene` of the command's target."""
    target = args.target
    cache = {"cache_dir": args.cache_dir, "use_cache": not args.no_cache}
    suffix = Path(target).suffix.lower()
    if args.grasps or args.placements:
        if suffix in (".json", ".toml"):
            raise InputError("--grasps and --placements are for an OBJECT, not a plan or scene")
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
        return scene_from_plan_file(target, fps=args.fps, overlays=not args.no_overlays, **cache)
    if suffix == ".toml":
        return scene_from_scene_file(target, **cache)
    raise InputError(
        f"{target}: give a plan (.json), a scene (.toml), or an object with --grasps and/or "
        "--placements"
    )


def open_view(
    scene: ViewerScene,
    html: str | None,
    port: int,
    layers: tuple[str, ...] | None = None,
    out: TextIO | None = None,
) -> int:
    """Write ``scene``'s page to ``html``, or serve it on ``port`` until Ctrl-C; messages go
    to ``out`` (default stdout)."""
    out = sys.stdout if out is None else out
    layers_on = layers
    if html is not None:
        path = write_html(scene, html, layers_on)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)", file=out)
        return 0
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
