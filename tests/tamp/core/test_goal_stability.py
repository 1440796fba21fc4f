"""Goal poses are checked for static stability before any planning (tamp.core.task_checks)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lowlevel.errors import InputError
from tamp.core.goal_support import goal_support
from tamp.core.scene import load_scene
from tamp.core.task_checks import build_checked_world, goal_problems
from tamp.core.world import build_world

ROOT = Path(__file__).resolve().parents[3]
OLD_Z_GOAL = (
    "goal = { xyz = [0.5, 0.205, 0.035], rpy = [1.5707963267948966, 1.5707963267948966, 0.0] }"
)
NEW_Z_GOAL = (
    "goal = { xyz = [0.5, 0.2, 0.025], rpy = [-1.5707963267948966, 0.0, 3.141592653589793] }"
)


def _scene_with(tmp_path: Path, task: str, old: str, new: str) -> Path:
    text = (ROOT / "domains" / task / "scene.toml").read_text()
    assert text.count(old) == 1
    path = tmp_path / "scene.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("task,name", [("packing", "item_3"), ("packing_order", "puzzle_z")])
def test_the_old_puzzle_z_goal_on_its_end_face_is_rejected_naming_object_and_margin(
    tmp_path, task, name
):
    scene = load_scene(_scene_with(tmp_path, task, NEW_Z_GOAL, OLD_Z_GOAL))
    with pytest.raises(InputError) as err:
        build_checked_world(scene, cache_dir=tmp_path / "cache")
    # the planner's minimum margin: a thousandth of the object's radius (~37 um)
    need = build_world(scene, cache_dir=tmp_path / "cache").min_margin(name)
    assert 3e-5 < need < 4e-5
    assert str(err.value) == (
        f"object {name}: the goal pose is not stable: its centre of mass is only 0.000 mm "
        f"inside the support polygon on box (at least {1000 * need:.3f} mm inside needed)"
    )
    assert "\n" not in str(err.value)
    # independently: at the old goal the Z stands on a 20 x 20 mm end face whose edge passes
    # right under its centre of mass
    world = build_world(scene, cache_dir=tmp_path / "cache")
    obj = world.objects[name]
    T = scene.objects[name].T_world_goal
    V = obj.vertices @ T[:3, :3].T + T[:3, 3]
    low = V[V[:, 2] <= V[:, 2].min() + 1e-6]
    com = T[:3, :3] @ obj.center_of_mass + T[:3, 3]
    lo, hi = low[:, :2].min(axis=0), low[:, :2].max(axis=0)
    assert np.allclose(hi - lo, 0.02)
    assert min(np.min(com[:2] - lo), np.min(hi - com[:2])) == pytest.approx(0.0, abs=1e-9)


SHIPPED = sorted((ROOT / "domains").glob("*/scene.toml")) + sorted(
    (ROOT / "examples" / "scenes").glob("*.toml")
)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_shipped_goal_is_stable_or_held(path, tmp_path):
    scene = load_scene(path)
    world = build_world(scene, cache_dir=tmp_path / "cache")
    problems = goal_problems(scene, world)
    assert problems == []
    for name, spec in scene.objects.items():
        if spec.T_world_goal is not None and not spec.hold:
            assert goal_support(name, scene, world).margin >= 0.002


def test_a_goal_resting_on_another_objects_goal_is_judged_by_its_contacts(tmp_path):
    # a 20 mm cube on a 40 mm cube (both at their goals); the small cube's centre of mass is
    # 10 mm - |dx| inside the top face it touches, whatever the big cube's own footprint
    big = trimesh.creation.box([0.04, 0.04, 0.04])
    big.apply_translation([0, 0, 0.02])
    small = trimesh.creation.box([0.02, 0.02, 0.02])
    small.apply_translation([0, 0, 0.01])
    big.export(tmp_path / "big.stl")
    small.export(tmp_path / "small.stl")

    def scene(dx: float) -> Path:
        text = f"""
[[regrasp]]
xy = [0.45, -0.25]

[objects.base]
mesh = "big.stl"
start = {{ xyz = [0.4, -0.2, 0.0] }}
goal = {{ xyz = [0.5, 0.1, 0.0] }}

[objects.top]
mesh = "small.stl"
start = {{ xyz = [0.5, -0.2, 0.0] }}
goal = {{ xyz = [{0.5 + dx}, 0.1, 0.04] }}
"""
        path = tmp_path / f"scene_{dx}.toml"
        path.write_text(text)
        return path

    for dx in (0.0, 0.005, 0.015, 0.019, 0.022):
        # by hand: the patch is the small cube's bottom face cut at the big cube's edge
        # (x <= 20 mm); the centre of mass is at x = dx, the patch spans y = +-10 mm
        x_lo, x_hi = dx - 0.01, min(dx + 0.01, 0.02)
        expected = min(dx - x_lo, x_hi - dx, 0.01)
        sc = load_scene(scene(dx))
        world = build_world(sc, cache_dir=tmp_path / "cache")
        sup = goal_support("top", sc, world)
        assert sup.supports == ("base",)
        # found to the 0.5 mm spacing of the points along the edges, never larger
        assert expected - 5e-4 - 1e-9 <= sup.margin <= expected + 1e-9, dx
        problems = goal_problems(sc, world)
        # the planner's minimum margin for the 20 mm cube: a thousandth of its radius
        need = world.min_margin("top")
        assert need == pytest.approx(1e-3 * np.sqrt(3) * 0.01)
        # and to hold, a tipping angle of 5 degrees: the centre of mass is 10 mm above the top
        assert sup.com_height == pytest.approx(0.01, abs=1e-9)
        hold = 0.01 * np.tan(np.radians(5.0))
        if sup.margin >= max(need, hold):
            assert problems == []
            continue
        if sup.margin >= need:  # stable, but a tilt of less than 5 degrees tips it
            assert expected < hold + 5e-4  # only near the big cube's edge
            (line,) = problems
            assert line.startswith(
                "object top: the goal pose does not hold: released there it tips at "
            )
            assert f"a margin of at least {1000 * hold:.3f} mm (5°) is needed" in line
            assert f"margin {1000 * sup.margin:.3f} mm on base" in line
            continue
        assert expected < 0  # only the cube overhanging by 2 mm is refused
        (line,) = problems
        assert line == (
            "object top: the goal pose is not stable: its centre of mass is "
            f"{-sup.margin * 1000:.1f} mm outside the support polygon on base (at least "
            f"{1000 * need:.3f} mm inside needed)"
        )
        # the same goal under the scene's own minimum of 2 mm is refused from 1 mm inside on
        strict = goal_problems(sc, world, min_margin=0.002)
        assert (strict == []) == (expected >= 0.002)
    # the base cube itself rests on the table
    base = goal_support("base", sc, world)
    assert base.supports == ("table",) and base.margin == pytest.approx(0.02, abs=1e-9)


def test_a_tall_goal_that_tips_within_5_degrees_is_refused_and_its_start_accepted(tmp_path):
    """A 12 x 12 x 150 mm stick standing on its end: statically stable with 6 mm to spare (far
    beyond the planner's minimum), but turned by atan(6 / 75) = 4.6 degrees it tips. Released
    there it would not hold: the goal is refused with the margin it has and the one it needs
    (75 mm x tan 5 degrees = 6.56 mm); a start standing that way already rests and is taken
    as it is."""
    from tamp.core.task_checks import start_problems

    stick = trimesh.creation.box([0.012, 0.012, 0.15])
    stick.apply_translation([0, 0, 0.075])
    stick.export(tmp_path / "stick.stl")
    path = tmp_path / "scene.toml"
    path.write_text(
        """
[[regrasp]]
xy = [0.45, -0.25]

[objects.stick]
mesh = "stick.stl"
start = { xyz = [0.45, -0.1, 0.0] }
goal = { xyz = [0.5, 0.1, 0.0] }
"""
    )
    scene = load_scene(path)
    world = build_world(scene, cache_dir=tmp_path / "cache")
    sup = goal_support("stick", scene, world)
    assert sup.margin == pytest.approx(0.006, abs=1e-6)  # an STL file: float32
    assert sup.com_height == pytest.approx(0.075, abs=1e-6)
    assert np.degrees(sup.tip_angle) == pytest.approx(
        np.degrees(np.arctan(0.006 / 0.075)), abs=1e-3
    )
    assert start_problems(world) == []
    (line,) = goal_problems(scene, world)
    need = 0.075 * np.tan(np.radians(5.0))
    m = re.fullmatch(
        r"object stick: the goal pose does not hold: released there it tips at ([\d.]+)° "
        r"\(margin ([\d.]+) mm on table, centre of mass ([\d.]+) mm above the support\); a "
        r"margin of at least ([\d.]+) mm \(5°\) is needed",
        line,
    )
    assert m is not None, line
    tips, has, high, needs = (float(x) for x in m.groups())
    assert tips == pytest.approx(np.degrees(np.arctan(0.006 / 0.075)), abs=0.06)
    assert (has, high) == (pytest.approx(6.0, abs=0.06), pytest.approx(75.0, abs=0.06))
    assert needs == pytest.approx(1000 * need, abs=0.06)
    with pytest.raises(InputError, match="does not hold"):
        build_checked_world(scene, cache_dir=tmp_path / "cache")
    # a looser criterion (4 degrees) accepts it
    assert goal_problems(scene, world, min_tip_angle=np.radians(4.0)) == []
