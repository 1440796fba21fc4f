"""The viewer page: one self-contained HTML file (no network access at all) holding three.js
(the package's bundled copy, MIT), the viewer script and the scene as JSON, meshes and poses
as base64 arrays of little-endian float32 / uint32.

The same page is written by ``tamp view --html FILE`` and served by ``tamp view`` (see
:mod:`tamp.tools.view.server`).
"""

from __future__ import annotations

import base64
import html
import json
import os
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lowlevel.errors import InputError
from tamp.tools.view.model import LAYERS, ViewerScene

__all__ = ["LAYER_TITLES", "scene_json", "page_html", "write_html"]

#: What the page's check boxes say for each layer.
LAYER_TITLES = {
    "visual": "robot (visual meshes)",
    "collision": "collision geometry",
    "world": "world",
    "goals": "goal poses",
    "grasps": "grasps of the current placement",
    "placements": "placements at the regrasp spots",
    "path": "planned TCP path",
}

_STYLE = """
html, body { margin: 0; height: 100%; font: 13px/1.35 system-ui, sans-serif; color: #222; }
body { display: flex; flex-direction: column; }
#top { padding: 6px 10px; background: #fff; border-bottom: 1px solid #ddd; }
#top h1 { font-size: 14px; margin: 0; display: inline; }
#legend { margin-left: 14px; }
#legend span { margin-right: 10px; white-space: nowrap; }
#legend i { display: inline-block; width: 10px; height: 10px; margin-right: 3px;
  border: 1px solid #555; vertical-align: -1px; }
#main { position: relative; flex: 1; min-height: 0; }
#view { position: absolute; inset: 0; }
#view canvas { width: 100%; height: 100%; display: block; }
#labels { position: absolute; inset: 0; pointer-events: none; overflow: hidden; }
.label { position: absolute; transform: translate(-50%, -100%); background: rgba(255,255,255,.85);
  border: 1px solid #999; padding: 0 4px; font-size: 11px; white-space: nowrap; }
#panel { padding: 6px 10px; background: #fff; border-top: 1px solid #ddd; }
#panel .row { display: flex; gap: 8px; align-items: center; margin: 2px 0; }
#panel button, #panel label { white-space: nowrap; }
#time { flex: 1; }
#keys { max-width: 50%; }
#keyinfo { font-weight: 600; min-height: 1.3em; }
#notice { color: #a33; }
#notice:empty { display: none; }
#toggles label { margin-right: 12px; white-space: nowrap; }
#scale { position: absolute; left: 10px; bottom: 8px; background: rgba(255,255,255,.8);
  padding: 1px 5px; font-size: 11px; }
body.bare #top, body.bare #panel, body.bare #scale { display: none; }
"""

_BODY = """
<div id="top"><h1>{title}</h1><span id="legend">{legend}</span></div>
<div id="main"><div id="view"></div><div id="labels"></div>
<div id="scale">table grid: 10 cm squares</div></div>
<div id="panel">
 <div class="row"><button id="play">play</button>
  <select id="speed" title="playback speed"><option value="0.25">0.25x</option>
   <option value="0.5">0.5x</option><option value="1" selected>1x</option>
   <option value="2">2x</option><option value="4">4x</option></select>
  <input id="time" type="range" min="0" value="0"><span id="clock"></span></div>
 <div class="row"><button id="prev">&lt; key pose</button><button id="next">key pose &gt;</button>
  <select id="keys"></select>
  <label title="at a key pose, aim the camera at the moved object and the hand">
   <input type="checkbox" id="follow" checked> frame object and hand</label>
  <button id="whole" title="frame the whole scene">whole scene</button></div>
 <div class="row" id="notice"></div>
 <div class="row" id="keyinfo"></div>
 <div class="row" id="toggles"></div>
</div>
"""


def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _hex(color) -> str:
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in color)
    return f"#{r:02x}{g:02x}{b:02x}"


def _tracks_array(tracks: np.ndarray) -> np.ndarray:
    """``(k, s, 4, 4)`` poses as ``(k, s, 7)``: position and unit quaternion ``(x, y, z, w)``,
    signs chosen continuous along each track (for interpolation)."""
    k, s = tracks.shape[:2]
    if k == 0:
        return np.zeros((0, s, 7))
    q = Rotation.from_matrix(tracks[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(k, s, 4)
    for i in range(1, s):
        flip = np.sum(q[:, i] * q[:, i - 1], axis=1) < 0
        q[flip, i] *= -1.0
    return np.concatenate([tracks[..., :3, 3], q], axis=2)


def scene_json(scene: ViewerScene, layers_on: tuple[str, ...] | None = None) -> dict:
    """The JSON document the page script reads (see ``assets/viewer.js``)."""
    lo, grid = None, 2.0
    for b in scene.bodies:
        if b.kind == "table":
            lo = b.T_track_body[:2, 3]
            V = scene.meshes[b.mesh].vertices
            grid = float(np.ceil(10.0 * np.max(np.ptp(V[:, :2], axis=0))) / 10.0)
    return {
        "title": scene.title,
        "meshes": [
            {
                "name": m.name,
                "positions": _b64(m.vertices, "<f4"),
                "indices": _b64(m.faces, "<u4"),
            }
            for m in scene.meshes
        ],
        "bodies": [
            {
                "name": b.name,
                "kind": b.kind,
                "layer": b.layer,
                "mesh": b.mesh,
                "color": _hex(b.color),
                "opacity": round(float(b.opacity), 3),
                "track": b.track,
                "T": [round(float(v), 7) for v in np.asarray(b.T_track_body).reshape(-1)],
                "window": None if b.window is None else list(b.window),
            }
            for b in scene.bodies
        ],
        "times": _b64(scene.times, "<f4"),
        "tracks": _b64(_tracks_array(scene.tracks), "<f4"),
        "track_names": list(scene.track_names),
        "keyposes": [
            {
                "sample": k.sample,
                "time": round(k.time, 6),
                "action": k.action,
                "index": k.index,
                "kind": k.kind,
                "node": k.node,
                "grasp": k.grasp,
                "label": k.label,
                "object": k.object,
                "view": [round(float(v), 6) for v in k.view],
                **({"arm": k.arm} if k.arm else {}),
            }
            for k in scene.keyposes
        ],
        "actions": [list(a) for a in scene.actions],
        "lines": [
            {
                "name": line.name,
                "layer": line.layer,
                "segments": _b64(line.segments.reshape(-1, 3), "<f4"),
                "color": _hex(line.color),
                "window": None if line.window is None else list(line.window),
            }
            for line in scene.lines
        ],
        "labels": [
            {
                "text": lab.text,
                "position": list(lab.position),
                "layer": lab.layer,
                "window": None if lab.window is None else list(lab.window),
            }
            for lab in scene.labels
        ],
        "camera": {
            "position": list(scene.camera.position),
            "target": list(scene.camera.target),
            "fov_deg": scene.camera.fov_deg,
            "bounds": None
            if scene.camera.bounds is None
            else [list(scene.camera.bounds[0]), list(scene.camera.bounds[1])],
        },
        "table_z": scene.table_z,
        "grid_center": [0.0, 0.0] if lo is None else [float(lo[0]), float(lo[1])],
        "grid_size": grid,
        "layers": list(LAYERS),
        "layer_titles": LAYER_TITLES,
        "layers_on": list(scene.layers_on if layers_on is None else layers_on),
    }


def _asset(name: str) -> str:
    return resources.files("tamp.tools.view").joinpath("assets", name).read_text(encoding="utf-8")


def _legend(scene: ViewerScene) -> str:
    seen: dict[str, str] = {}
    for b in scene.bodies:
        if b.kind == "object":
            seen[b.name.split("/")[1]] = _hex(b.color)
        elif b.kind in ("obstacle", "hand", "robot") and b.layer != "collision":
            seen.setdefault(
                {"obstacle": "obstacle", "hand": "hand", "robot": "robot"}[b.kind], _hex(b.color)
            )
    seen.setdefault("collision geometry", "#d94d4d")
    return "".join(
        f'<span><i style="background:{c}"></i>{html.escape(n)}</span>' for n, c in seen.items()
    )


def page_html(scene: ViewerScene, layers_on: tuple[str, ...] | None = None) -> str:
    """The whole page as one string (everything inlined)."""
    payload = json.dumps(scene_json(scene, layers_on), separators=(",", ":"))
    payload = payload.replace("</", "<\\/")
    title = html.escape(scene.title)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<title>{title}</title><meta name="viewport" content="width=device-width">'
        f"<style>{_STYLE}</style></head><body>"
        + _BODY.format(title=title, legend=_legend(scene))
        + f'<script id="scene-data" type="application/json">{payload}</script>\n'
        + f"<script>{_asset('three.bundle.min.js')}</script>\n"
        + f"<script>{_asset('viewer.js')}</script>\n</body></html>\n"
    )


def write_html(
    scene: ViewerScene, path: str | os.PathLike, layers_on: tuple[str, ...] | None = None
) -> Path:
    """Write the page of ``scene`` to ``path`` (parent folders created); returns the path.

    Raises:
        InputError: the file cannot be written.
    """
    p = Path(path).expanduser()
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(page_html(scene, layers_on), encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot write {p}: {exc.strerror}") from None
    return p
