import numpy as np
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
