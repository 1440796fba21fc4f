import numpy as np
import pytest
import trimesh

from lowlevel.collision import CollisionScene
from lowlevel.transform import make_transform
from midlevel.gripper import robotiq_2f85
from midlevel.placements import associate_grasps, stable_placements
from midlevel.plotting import plot_grasps, plot_placements
from tests.midlevel.test_placements import BOX, box_grasps, box_object

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == PNG_MAGIC and len(data) > 2000


def test_plot_grasps_writes_a_png_and_its_parent_dirs(tmp_path):
    gripper = robotiq_2f85()
    grasps = box_grasps(BOX, gripper)
    out = plot_grasps(box_object(), grasps, gripper, tmp_path / "a" / "b" / "grasps.png", 50)
    assert out == tmp_path / "a" / "b" / "grasps.png"
    assert _is_png(out)


@pytest.mark.slow
def test_plot_placements_with_obstacles_writes_a_png(tmp_path):
    gripper = robotiq_2f85()
    obj = box_object()
    grasps = box_grasps(BOX, gripper)
    placements = associate_grasps(stable_placements(obj), grasps, gripper)
    block = trimesh.creation.box([0.03, 0.03, 0.03])
    block.apply_translation([0.07, 0.0, 0.015])
    a = plot_placements(obj, placements, grasps, tmp_path / "mesh.png", obstacles=[block])
    scene = CollisionScene()
    scene.add_box("block1", [0.03, 0.03, 0.03], make_transform(None, [0.07, 0.0, 0.015]))
    scene.add_mesh("ball", *_ball(), make_transform(None, [-0.07, 0.0, 0.02]))
    scene.add_halfspace("floor")
    b = plot_placements(obj, placements, grasps, tmp_path / "scene.png", obstacles=scene)
    c = plot_placements(obj, placements[:1], grasps, tmp_path / "none.png")
    assert _is_png(a) and _is_png(b) and _is_png(c)
    assert a.read_bytes() != c.read_bytes()  # the obstacle is drawn


def _ball():
    m = trimesh.creation.icosphere(1, 0.02)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _colour_count(path, color, tol=14):
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    rgb = np.round(255 * np.asarray(color)).astype(int)
    return int(np.sum(np.abs(img - rgb).max(axis=2) <= tol))


@pytest.mark.slow
def test_pictures_carry_their_legend_colours_and_captions(tmp_path):
    """The quality colours of the legend are in both pictures (legend and segments), the
    object's colour too; the placements picture is one panel per placement, larger."""
    from PIL import Image

    from midlevel.plotting import OBJECT_COLOR, QUALITY_COLORS

    gripper = robotiq_2f85()
    obj = box_object()
    grasps = box_grasps(BOX, gripper)
    placements = associate_grasps(stable_placements(obj), grasps, gripper)
    g = plot_grasps(obj, grasps, gripper, tmp_path / "g.png", 50)
    p = plot_placements(obj, placements, grasps, tmp_path / "p.png")
    used = {label for lo, label, _ in QUALITY_COLORS if np.any(grasps.quality >= lo)}
    for path in (g, p):
        for _, label, color in QUALITY_COLORS:
            if label in used:
                assert _colour_count(path, color) >= 20, (path.name, label)
        assert _colour_count(path, OBJECT_COLOR, tol=30) >= 50
    w, h = Image.open(p).size
    cols = min(len(placements), 3)
    assert w >= 390 * cols and h >= 390 * -(-len(placements) // cols)
