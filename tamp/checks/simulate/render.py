"""Recording a simulation: a PNG strip of the key frames, or an animated GIF.

The strip shows the moments that matter (:func:`key_frames`): per action its first grasp,
its first lift, every placement on a regrasp spot, the release at the goal (or, for a tool
kept in the hand, the first hold and every use at the goal), then one final frame once the
last action has settled; in a plan of several arms, also every handover (the receiving hand
closing). Each panel
is :data:`PANEL_SIZE` pixels, seen by a camera aimed at the moved object and the hand (the
bounding boxes of their geoms fill the picture but for a margin; the final panel frames
every object; the camera turns away from the front when the arm hides the object), and
captioned with what happens, the action and its time. Panels are laid out
:data:`COLUMNS` a row by :func:`strip_layout`, the layout data the drawing follows.

Frames are rendered offscreen by MuJoCo (OpenGL through EGL by default; ``MUJOCO_GL``
chooses another backend). A machine without a working backend gets one clear error.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from lowlevel.errors import InputError
from tamp.checks.simulate.control import SETTLE_S
from tamp.checks.simulate.model import import_mujoco
from tamp.formats import PlanFile

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "VIDEO_FPS",
    "FRAME_SIZE",
    "PANEL_SIZE",
    "COLUMNS",
    "CAPTION_H",
    "GAP",
    "CAMERA_AZIMUTH_DEG",
    "CAMERA_ELEVATION_DEG",
    "CAMERA_DIRECTIONS_DEG",
    "TURN_GAIN",
    "FRAME_MARGIN",
    "KeyFrame",
    "StripPanel",
    "StripLayout",
    "key_frames",
    "strip_layout",
    "camera_axes",
    "fit_camera",
    "geom_corners",
    "draw_strip",
    "Recorder",
]

#: Frames per second of ``--video`` (GIF).
VIDEO_FPS = 20
#: Width and height of a video frame, pixels.
FRAME_SIZE = (480, 360)
#: Width and height of a strip panel's picture, pixels.
PANEL_SIZE = (560, 420)
#: Panels per row of the strip.
COLUMNS = 4
#: Height of the caption under each panel (two lines), pixels.
CAPTION_H = 50
#: Space between panels and around the sheet, pixels.
GAP = 10
#: Direction the strip's cameras look from (MuJoCo free camera, degrees): from the front of
#: the robot (its +x side), above. A panel turns to another of :data:`CAMERA_DIRECTIONS_DEG`
#: when the arm hides much of the object from there.
CAMERA_AZIMUTH_DEG = 200.0
CAMERA_ELEVATION_DEG = -35.0
#: The directions ``(azimuth, elevation)`` (degrees) a panel's camera may look from, the
#: preferred first: the front, turned by up to 180 degrees, and from higher above.
CAMERA_DIRECTIONS_DEG = tuple(
    (CAMERA_AZIMUTH_DEG + d, el)
    for el in (CAMERA_ELEVATION_DEG, -60.0)
    for d in (0, 45, -45, 90, -90, 135, -135, 180)
)
#: A direction further down :data:`CAMERA_DIRECTIONS_DEG` is taken only if it shows the
#: object on this many times the pixels of the best earlier one.
TURN_GAIN = 1.25
#: Size (pixels) of the segmentation renders that count how much of the object each
#: direction shows.
PROBE_SIZE = (160, 120)
#: Room left around the framed bodies: this fraction of the picture's half-width and
#: half-height on each side.
FRAME_MARGIN = 0.08
#: The smallest half-size (m) a panel frames: a small object is not blown up past its context.
MIN_FRAME_HALF_M = 0.06

_REGRASP_NODE = re.compile(r"^p(\d+)@s(\d+)$")


@dataclass(frozen=True)
class KeyFrame:
    """One panel of the strip.

    Attributes:
        action: the action's index in the plan (0-based).
        keypose: the key pose's index in the action, -1 for the final frame.
        kind: ``grasp``, ``lift``, ``regrasp`` (placed on a regrasp spot), ``release``,
            ``hold``, ``use``, ``handover`` (several arms: the receiving hand closes) or
            ``final``.
        object: the object the action moves.
        time_s: when, seconds from the action's start (the trajectory's clock); the final
            frame is :data:`~tamp.checks.simulate.control.SETTLE_S` after the last action's end.
        caption: two lines: what happens, then the action and the time.
        arm: several arms: the arm of the key pose (``None``: the robot's, or the final
            frame).
    """

    action: int
    keypose: int
    kind: str
    object: str
    time_s: float
    caption: tuple[str, str]
    arm: str | None = None


@dataclass(frozen=True)
class StripPanel:
    """Where a key frame goes on the sheet: its picture in ``image_box`` ``(x0, y0, x1, y1)``
    (pixels, exclusive ends) and its caption lines starting at ``caption_xy``."""

    frame: KeyFrame
    image_box: tuple[int, int, int, int]
    caption_xy: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class StripLayout:
    """The strip: its ``size`` ``(width, height)`` in pixels and its panels in time order."""

    size: tuple[int, int]
    panels: tuple[StripPanel, ...]


def _where(node: str) -> str:
    m = _REGRASP_NODE.match(node)
    if m is not None:
        return f"regrasp spot {m.group(2)} in placement p{m.group(1)}"
    return {"start": "its start", "goal": "its goal"}.get(node, node)


def _what(kind: str, obj: str, kp) -> str:
    jaw = f"jaw {1000.0 * kp.gripper_width:.0f} mm"
    grasp = f"grasp {kp.grasp}, " if kp.grasp >= 0 else ""
    where = _where(kp.node)
    if kp.arm is not None and kind != "handover":  # several arms: say whose hand
        obj = f"{obj} ({kp.arm})"
    return {
        "handover": f"{kp.arm} takes {obj} over ({grasp}{jaw})",
        "grasp": f"grasp {obj} at {where} ({grasp}{jaw})",
        "lift": f"lift {obj} from {where}",
        "regrasp": f"place {obj} on {where} to regrasp it",
        "release": f"release {obj} at {where} ({jaw})",
        "hold": f"hold {obj} at its goal",
        "use": f"use {obj} at its goal",
    }[kind]


def _pick(action) -> list[tuple[int, str]]:
    """``(key pose index, frame kind)`` of the moments of one action that the strip shows."""
    keys = action.keyposes
    picked: list[tuple[int, str]] = []
    releases = [i for i, k in enumerate(keys) if k.kind == "release"]
    at_goal = [i for i in releases if keys[i].node == "goal"]
    holds = any(k.kind in ("hold", "use") for k in keys)  # a tool kept in the hand
    candidates = at_goal or ([] if holds else releases)
    release = candidates[-1] if candidates else None
    seen: set[str] = set()
    holder = None  # several arms: the arm that last held the object
    for i, k in enumerate(keys):
        if k.kind == "handover" and k.holding and holder is not None and k.arm != holder:
            picked.append((i, "handover"))  # the receiving hand closes
        if k.holding:
            holder = k.arm
        if k.kind in ("grasp", "lift", "hold") and k.kind in seen:
            continue
        if k.kind in ("grasp", "lift", "hold", "use"):
            seen.add(k.kind)
            picked.append((i, k.kind))
        elif k.kind == "place" and _REGRASP_NODE.match(k.node):
            picked.append((i, "regrasp"))
        elif i == release:
            picked.append((i, "release"))
    return picked


def key_frames(plan: PlanFile) -> tuple[KeyFrame, ...]:
    """The strip's panels of ``plan``, in time order (actions without a timed trajectory are
    not simulated and have none)."""
    out: list[KeyFrame] = []
    last: tuple[int, str, float] | None = None
    for ai, a in enumerate(plan.actions):
        several = a.arm_trajectories is not None
        trajectories = a.arm_trajectories or ({} if a.trajectory is None else {"": a.trajectory})
        tr = next(iter(trajectories.values()), None)
        if tr is None or tr.times is None:
            continue
        t0 = float(tr.times[0])
        when: dict[int, float] = {}
        for arm, arm_tr in trajectories.items():
            assert arm_tr.times is not None  # one time base (tamp.formats)
            for row, k in enumerate(arm_tr.keypose):
                # several arms: a key pose's time is when its own arm is at it
                if k >= 0 and (not several or a.keyposes[k].arm == arm):
                    when.setdefault(k, float(arm_tr.times[row]) - t0)
        duration = float(tr.times[-1]) - t0
        frames = []
        for i, kind in _pick(a):
            if i not in when:
                continue
            t = when[i]
            frames.append(
                KeyFrame(
                    action=ai,
                    keypose=i,
                    kind=kind,
                    object=a.object,
                    time_s=t,
                    caption=(
                        _what(kind, a.object, a.keyposes[i]),
                        f"action {ai + 1} {a.name}, t = {t:.1f} s of {duration:.1f} s",
                    ),
                    arm=a.keyposes[i].arm if several else None,
                )
            )
        if several:  # key poses of several arms need not be in time order
            frames.sort(key=lambda f: f.time_s)
        out += frames
        last = (ai, a.object, duration)
    if last is not None:
        ai, obj, duration = last
        t = duration + SETTLE_S
        out.append(
            KeyFrame(
                action=ai,
                keypose=-1,
                kind="final",
                object=obj,
                time_s=t,
                caption=(
                    "final: the scene once everything has settled",
                    f"after action {ai + 1}, t = {t:.1f} s ({SETTLE_S:.1f} s after its end)",
                ),
            )
        )
    return tuple(out)


def strip_layout(
    frames: Sequence[KeyFrame],
    panel: tuple[int, int] = PANEL_SIZE,
    columns: int = COLUMNS,
) -> StripLayout:
    """Panels ``columns`` a row, each a ``panel`` ``(width, height)`` picture with its
    caption below, :data:`GAP` pixels apart and from the sheet's edges."""
    n = len(frames)
    cols = max(1, min(columns, n))
    rows = -(-n // cols)
    w, h = panel
    cell_w, cell_h = w + GAP, h + CAPTION_H + GAP
    panels = []
    for i, f in enumerate(frames):
        r, c = divmod(i, cols)
        x0, y0 = GAP + c * cell_w, GAP + r * cell_h
        line = (CAPTION_H - 6) // 2
        panels.append(
            StripPanel(
                frame=f,
                image_box=(x0, y0, x0 + w, y0 + h),
                caption_xy=tuple((x0 + 4, y0 + h + 4 + j * line) for j in range(len(f.caption))),
            )
        )
    return StripLayout(
        size=(GAP + cols * cell_w, GAP + max(rows, 1) * cell_h), panels=tuple(panels)
    )


def camera_axes(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """``(3, 3)`` rows: the right, up and forward unit vectors (world) of a MuJoCo free camera
    looking along ``azimuth_deg`` / ``elevation_deg``."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    f = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    return np.stack([r, np.cross(r, f), f])


def fit_camera(
    points: np.ndarray,
    azimuth_deg: float,
    elevation_deg: float,
    fovy_deg: float,
    aspect: float,
    margin: float = FRAME_MARGIN,
) -> tuple[np.ndarray, float]:
    """Where a camera looking along ``azimuth_deg`` / ``elevation_deg`` aims and how far back
    it stands so that every point is in the picture, ``margin`` of the half-width and
    half-height left free on each side, the points' extent centred.

    Args:
        points: ``(n, 3)`` points (m, world).
        azimuth_deg, elevation_deg: the view direction (MuJoCo free camera, degrees).
        fovy_deg: the vertical field of view (degrees).
        aspect: width / height of the picture.
        margin: free fraction of the picture's half-sizes (0..1).

    Returns:
        ``(lookat (3,), distance m)``; the points span at least :data:`MIN_FRAME_HALF_M`.
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    axes = camera_axes(azimuth_deg, elevation_deg)
    tan = np.array(
        [np.tan(np.radians(fovy_deg) / 2.0) * aspect, np.tan(np.radians(fovy_deg) / 2.0)]
    )
    tan = tan * (1.0 - margin)
    lo, hi = P.min(axis=0), P.max(axis=0)
    lookat = (lo + hi) / 2.0
    pad = np.maximum(MIN_FRAME_HALF_M - (hi - lo) / 2.0, 0.0)
    P = np.concatenate([P, [lookat - pad, lookat + pad]])
    for _ in range(3):  # centre the picture on the points' extent, then stand back to fit
        V = (P - lookat) @ axes.T  # (n, 3): right, up, forward
        dist = float(np.max(np.abs(V[:, :2]) / tan - V[:, 2:3]))
        ndc = V[:, :2] / ((V[:, 2:3] + dist) * tan)
        shift = (ndc.max(axis=0) + ndc.min(axis=0)) / 2.0  # where the extent's centre sits
        depth = float(np.median(V[:, 2])) + dist
        lookat = lookat + (shift * tan * depth) @ axes[:2]
    V = (P - lookat) @ axes.T
    return lookat, float(np.max(np.abs(V[:, :2]) / tan - V[:, 2:3]))


def geom_corners(model: mujoco.MjModel, data: mujoco.MjData, mask: np.ndarray) -> np.ndarray:
    """``(8 k, 3)`` world corners of the bounding boxes of the ``k`` geoms in ``mask``
    ``(ngeom,)`` bool (MuJoCo's ``geom_aabb``, in each geom's frame)."""
    ids = np.flatnonzero(mask)
    box = np.asarray(model.geom_aabb)[ids]  # (k, 6): centre, half sizes
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    local = box[:, None, :3] + signs[None] * box[:, None, 3:]  # (k, 8, 3)
    R = np.asarray(data.geom_xmat)[ids].reshape(-1, 3, 3)
    world = np.einsum("kij,kcj->kci", R, local) + np.asarray(data.geom_xpos)[ids][:, None]
    return world.reshape(-1, 3)


def _subtree(model, root: int) -> np.ndarray:
    """``(nbody,)`` bool: the bodies of the kinematic subtree rooted at body ``root``."""
    inside = np.zeros(model.nbody, dtype=bool)
    inside[root] = True
    for b in range(root + 1, model.nbody):  # MuJoCo orders parents before children
        inside[b] = inside[model.body_parentid[b]]
    return inside


class Recorder:
    """Collects frames during :func:`tamp.checks.simulate.simulate_plan` (pass it as ``recorder``):
    the :func:`key_frames` (``strip``), or :data:`VIDEO_FPS` frames per second (``video``)."""

    def __init__(self, plan: PlanFile, mode: str) -> None:
        if mode not in ("strip", "video"):
            raise ValueError(mode)
        self.mode = mode
        self.frames: list[np.ndarray] = []
        #: The key frame of each recorded strip frame.
        self.recorded: list[KeyFrame] = []
        self._renderers: dict[tuple, Any] = {}  # mujoco.Renderer (an untyped module)
        self._wanted = key_frames(plan) if mode == "strip" else ()
        self._next = 0
        self._last_video = -1.0
        self._geoms: dict[str, np.ndarray] | None = None

    def layout(self) -> StripLayout:
        """The layout of the frames recorded so far."""
        return strip_layout(self.recorded)

    def __call__(self, sim, data, index: int, t: float) -> None:
        if self.mode == "video":
            if data.time - self._last_video >= 1.0 / VIDEO_FPS - 1e-9:
                self._last_video = float(data.time)
                self.frames.append(self._render(sim, data, FRAME_SIZE, self._overview()))
            return
        tol = 0.5 * float(sim.model.opt.timestep)
        while self._next < len(self._wanted):
            f = self._wanted[self._next]
            if f.action < index:  # its action ended before its time (never, normally)
                self._next += 1
                continue
            if f.action > index or f.time_s > t + tol:
                return
            self._next += 1
            self.frames.append(self._render(sim, data, PANEL_SIZE, self._focus(sim, data, f)))
            self.recorded.append(f)

    @staticmethod
    def _overview():
        return np.array([0.45, 0.0, 0.1]), 1.1, CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG

    def _focus(self, sim, data, frame: KeyFrame):
        """The camera ``(lookat, distance, azimuth, elevation)`` of a key frame: framing the
        moved object and the hand (every object for the final frame), from the first of
        :data:`CAMERA_DIRECTIONS_DEG` that shows the object about as well as any (pixels of a
        segmentation render, :data:`TURN_GAIN`)."""
        mujoco = import_mujoco()
        model = sim.model
        if self._geoms is None:
            self._geoms = _focus_geoms(sim)
        if frame.kind == "final":
            keep = self._geoms["objects"] | self._geoms["obstacles"]
        elif frame.kind == "handover":  # both hands
            keep = self._geoms[f"object/{frame.object}"] | self._geoms["hands"]
        else:
            hand = "hand" if frame.arm is None else f"hand/{frame.arm}"
            keep = self._geoms[f"object/{frame.object}"] | self._geoms[hand]
        keep &= np.asarray(model.geom_type) != int(mujoco.mjtGeom.mjGEOM_PLANE)
        points = geom_corners(model, data, keep)
        shown = self._geoms["objects" if frame.kind == "final" else f"object/{frame.object}"]
        fovy, aspect = float(model.vis.global_.fovy), PANEL_SIZE[0] / PANEL_SIZE[1]
        best, best_px = None, -1
        for az, el in CAMERA_DIRECTIONS_DEG:
            lookat, dist = fit_camera(points, az, el, fovy, aspect)
            camera = (lookat, dist, az, el)
            seg = self._render(sim, data, PROBE_SIZE, camera, segment=True)
            geom = seg[..., 0][seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)]
            px = int(np.count_nonzero(shown[geom[geom >= 0]]))
            if best_px < 0 or px > TURN_GAIN * best_px:
                best, best_px = camera, px
        return best

    def _render(self, sim, data, size: tuple[int, int], camera, segment=False) -> np.ndarray:
        """``(h, w, 3)`` uint8 picture, or with ``segment`` ``(h, w, 2)`` (object id, type)."""
        mujoco = import_mujoco()
        renderer = self._renderers.get((size, segment))
        if renderer is None:
            try:
                renderer = mujoco.Renderer(sim.model, size[1], size[0])
            except Exception as exc:  # no OpenGL backend on this machine
                raise InputError(
                    f"rendering is unavailable: MuJoCo found no working OpenGL backend "
                    f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
                    f"{str(exc).splitlines()[0]}"
                ) from None
            if segment:
                renderer.enable_segmentation_rendering()
            self._renderers[(size, segment)] = renderer
        lookat, distance, azimuth, elevation = camera
        cam = mujoco.MjvCamera()
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = float(distance), azimuth, elevation
        renderer.update_scene(data, camera=cam)
        return renderer.render().copy()

    def save(self, path: str | Path) -> Path:
        """Write the frames: the strip (:meth:`layout`) as PNG, or an animated GIF."""
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        if not self.frames:
            raise InputError(f"{out}: nothing was recorded")
        if self.mode == "video":
            images = [Image.fromarray(f) for f in self.frames]
            images[0].save(
                out, save_all=True, append_images=images[1:], duration=1000 // VIDEO_FPS, loop=0
            )
            return out
        draw_strip(self.layout(), self.frames).save(out)
        return out


def _focus_geoms(sim) -> dict[str, np.ndarray]:
    """``(ngeom,)`` bool masks: ``object/<name>`` per object, ``objects`` (all of them),
    ``obstacles`` and ``hand``: the body that carries the fingers and everything below it
    (the TCP's parent without finger joints), the first arm's; ``hand/<arm>`` every arm's
    and ``hands`` all of them."""
    model = sim.model
    body_of = np.asarray(model.geom_bodyid)
    out = {f"object/{n}": _subtree(model, int(b))[body_of] for n, b in sim.object_bodies.items()}

    def hand_of(finger_qpos, tcp_body: int) -> np.ndarray:
        fingers = set(finger_qpos)
        finger_joints = [j for j in range(model.njnt) if model.jnt_qposadr[j] in fingers]
        if finger_joints:
            hand = int(model.body_parentid[model.jnt_bodyid[finger_joints[0]]])
        else:
            hand = int(model.body_parentid[tcp_body])
        return _subtree(model, hand)[body_of]

    out["hand"] = hand_of(sim.finger_qpos, sim.tcp_body)
    out["hands"] = out["hand"].copy()
    for arm in sim.arms:
        out[f"hand/{arm.name}"] = hand_of(arm.finger_qpos, arm.tcp_body)
        out["hands"] |= out[f"hand/{arm.name}"]
    out["objects"] = np.zeros(model.ngeom, dtype=bool)
    for n in sim.object_bodies:
        out["objects"] |= out[f"object/{n}"]
    out["obstacles"] = sim.world_geom & (body_of != 0)
    return out


def draw_strip(layout: StripLayout, images: Sequence[np.ndarray]) -> Image.Image:
    """The strip as a PIL image: each picture in its box, its caption below."""
    sheet = Image.new("RGB", layout.size, (255, 255, 255))
    pen = ImageDraw.Draw(sheet)
    bold = ImageFont.load_default(size=17)
    plain = ImageFont.load_default(size=15)
    for i, (p, img) in enumerate(zip(layout.panels, images, strict=True)):
        x0, y0, x1, y1 = p.image_box
        sheet.paste(Image.fromarray(img).resize((x1 - x0, y1 - y0)), (x0, y0))
        pen.rectangle((x0 - 1, y0 - 1, x1, y1), outline=(170, 170, 170))
        for j, (xy, text) in enumerate(zip(p.caption_xy, p.frame.caption, strict=True)):
            label = f"{i + 1}. {text}" if j == 0 else text
            pen.text(xy, label, fill=(20, 20, 20) if j == 0 else (90, 90, 90),
                     font=bold if j == 0 else plain)  # fmt: skip
    return sheet
