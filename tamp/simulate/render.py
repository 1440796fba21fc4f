"""Recording a simulation: a PNG strip of frames at the key poses, or an animated GIF.

Frames are rendered offscreen by MuJoCo (OpenGL through EGL by default; ``MUJOCO_GL``
chooses another backend). A machine without a working backend gets one clear error.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from tamp.formats import PlanFile

__all__ = ["VIDEO_FPS", "FRAME_SIZE", "Recorder"]

#: Frames per second of ``--video`` (GIF).
VIDEO_FPS = 20
#: Width and height of a frame, pixels.
FRAME_SIZE = (480, 360)


class Recorder:
    """Collects frames during :func:`tamp.simulate.simulate_plan` (pass it as ``recorder``):
    every key pose waypoint time of every action (``strip``), or :data:`VIDEO_FPS` frames per
    second (``video``)."""

    def __init__(self, plan: PlanFile, mode: str) -> None:
        if mode not in ("strip", "video"):
            raise ValueError(mode)
        self.mode = mode
        self.frames: list[np.ndarray] = []
        self._renderer = None
        self._keytimes = []
        for a in plan.actions:
            t = a.trajectory
            if t is None or t.times is None:
                self._keytimes.append([])
                continue
            t0 = t.times[0]
            self._keytimes.append([t.times[i] - t0 for i, k in enumerate(t.keypose) if k >= 0])
        self._next = 0
        self._action = -2
        self._last_video = -1.0

    def __call__(self, sim, data, index: int, t: float) -> None:
        if index != self._action:
            self._action, self._next = index, 0
        if self.mode == "video":
            if data.time - self._last_video >= 1.0 / VIDEO_FPS - 1e-9:
                self._last_video = float(data.time)
                self._grab(sim, data)
            return
        if index < 0:
            return
        keys = self._keytimes[index]
        while self._next < len(keys) and keys[self._next] <= t + 1e-9:
            self._next += 1
            self._grab(sim, data)

    def _grab(self, sim, data) -> None:
        from tamp.simulate.model import import_mujoco

        mujoco = import_mujoco()
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(sim.model, FRAME_SIZE[1], FRAME_SIZE[0])
            except Exception as exc:  # no OpenGL backend on this machine
                raise InputError(
                    f"rendering is unavailable: MuJoCo found no working OpenGL backend "
                    f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
                    f"{str(exc).splitlines()[0]}"
                ) from None
        cam = mujoco.MjvCamera()
        cam.lookat[:] = [0.45, 0.0, 0.1]
        cam.distance, cam.azimuth, cam.elevation = 1.1, 200.0, -35.0
        self._renderer.update_scene(data, camera=cam)
        self.frames.append(self._renderer.render().copy())

    def save(self, path: str | Path) -> Path:
        """Write the frames: a strip (rows of 7) as PNG, or an animated GIF."""
        from PIL import Image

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
        cols = min(7, len(self.frames))
        rows = -(-len(self.frames) // cols)
        h, w = self.frames[0].shape[:2]
        sheet = np.full((rows * h, cols * w, 3), 255, dtype=np.uint8)
        for i, f in enumerate(self.frames):
            r, c = divmod(i, cols)
            sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = f
        Image.fromarray(sheet).save(out)
        return out
