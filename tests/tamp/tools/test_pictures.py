"""Key-pose strips: one large panel per key pose with a caption, the legend's colours, the
moved object visible in every panel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tamp.core.solve import solve_task
from tamp.tools.captions import keypose_caption, node_text
from tamp.tools.pictures import STRIP_COLORS, action_strip

ROOT = Path(__file__).resolve().parents[3]


def test_captions_say_what_happens():
    assert node_text("p3@s1") == "spot 1, placement p3"
    assert keypose_caption("grasp", "item_2", "start", 417, 0.04) == (
        "grasp item_2 at grasp 417 (jaw 40 mm)"
    )
    assert keypose_caption("place", "item_2", "p3@s1", 417, 0.04) == (
        "place item_2 on spot 1, placement p3"
    )
    assert "open (jaw 60 mm)" in keypose_caption("release", "x", "goal", 1, 0.06)
    assert keypose_caption("pregrasp", "x", "start", 1, 0.06) != keypose_caption(
        "grasp", "x", "start", 1, 0.04
    )


@pytest.fixture(scope="module")
def packing(tmp_path_factory):
    result = solve_task(
        ROOT / "domains" / "packing", motion=False, out_dir=tmp_path_factory.mktemp("pk")
    )
    assert result.status == "solved"
    return result


def _count(img: np.ndarray, color, tol: int = 40) -> int:
    rgb = np.round(255 * np.asarray(color)).astype(int)
    return int(np.sum(np.abs(img.astype(int) - rgb).max(axis=2) <= tol))


@pytest.mark.slow
def test_strip_panels_are_large_and_show_the_object(packing, tmp_path):
    out = action_strip(packing.world, packing.actions, 0, tmp_path / "s" / "strip.png", "t")
    img = np.asarray(Image.open(out).convert("RGB"))
    n = len(packing.actions[0].plan.keyposes)
    cols = min(n, 5)
    rows = -(-n // cols)
    h, w, _ = img.shape
    assert w / cols >= 300 and (h - 90) / rows >= 300  # panels of at least 300 px
    moved = STRIP_COLORS["moved object"]
    # the legend and every panel between the homes show the moved object's colour
    for i in range(1, n - 1):
        r, c = divmod(i, cols)
        panel = img[
            90 + r * (h - 90) // rows : 90 + (r + 1) * (h - 90) // rows,
            c * w // cols : (c + 1) * w // cols,
        ]
        assert _count(panel, moved) >= 50, i
    for label in ("other objects", "robot", "hand", "next motion"):
        assert _count(img[:90], STRIP_COLORS[label], tol=20) >= 20, label
