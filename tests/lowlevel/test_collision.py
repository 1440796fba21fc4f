import numpy as np

from lowlevel.collision import CollisionScene, box_geometry, collide_pair, mesh_geometry
from lowlevel.transform import make_transform


def box_mesh(extents):
    import trimesh

    m = trimesh.creation.box(extents)
    return m.vertices, m.faces


def test_scene_reports_the_bodies_touched():
    scene = CollisionScene()
    scene.add_halfspace("table")
    scene.add_box("block", [0.05, 0.05, 0.05], make_transform(None, [0.0, 0.0, 0.025]))
    v, f = box_mesh([0.02, 0.02, 0.02])
    scene.add_mesh("cube", v, f, make_transform(None, [0.2, 0.0, 0.011]))
    probe = box_geometry([0.04, 0.04, 0.04])
    assert scene.colliding(probe, make_transform(None, [0.0, 0.0, 0.0])) == ["block", "table"]
    assert scene.colliding(probe, make_transform(None, [0.0, 0.0, 0.1])) == []
    assert scene.colliding(probe, make_transform(None, [0.2, 0.0, 0.05])) == []
    assert scene.colliding(probe, make_transform(None, [0.2, 0.0, 0.035])) == ["cube"]
    assert scene.in_collision(probe, make_transform(None, [0.2, 0.0, 0.035]))
    assert not scene.in_collision(probe, make_transform(None, [0.2, 0.0, 0.035]), ignore=["cube"])


def test_mesh_against_box_matches_analytic_overlap():
    v, f = box_mesh([0.1, 0.1, 0.1])
    mesh = mesh_geometry(v, f)
    box = box_geometry([0.1, 0.1, 0.1])
    for dx, expected in [(0.099, True), (0.101, False), (0.05, True)]:
        assert collide_pair(mesh, np.eye(4), box, make_transform(None, [dx, 0, 0])) is expected
