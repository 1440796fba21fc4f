"""Batch specs: parsing, clear errors, deterministic expansion (no solving here)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from lowlevel.errors import InputError
from tamp.tools.batch.spec import expand_spec, load_spec, parse_spec
from tamp.tools.cli import main

ROOT = Path(__file__).resolve().parents[3]
PACKING_SCENE = ROOT / "domains" / "packing" / "scene.toml"


def spec_data(**changes) -> dict:
    data = {
        "version": 1,
        "name": "t",
        "draws": 3,
        "seed": 0,
        "template": {"scene": str(PACKING_SCENE)},
        "objects": {"template": ["item_1", "item_2", "item_3"], "per_task": 1},
        "start": {"lower": [0.34, -0.36], "upper": [0.62, -0.08]},
    }
    data.update(changes)
    return data


def starts(task) -> dict[str, np.ndarray]:
    from tamp.core.scene import scene_from_dict

    scene = scene_from_dict(tomllib.loads(task.scene_toml), PACKING_SCENE)
    return {n: np.asarray(o.T_world_start) for n, o in scene.objects.items()}


def test_unknown_key_is_one_clear_line():
    with pytest.raises(
        InputError, match=r"spec: objects\.per_tsak: unknown key \(did you mean 'per_task'\?\)"
    ):
        parse_spec(spec_data(objects={"template": ["item_1"], "per_tsak": 1}))
    with pytest.raises(InputError, match=r"spec: colour: unknown key"):
        parse_spec(spec_data(colour="red"))


def test_version_and_required_keys():
    with pytest.raises(InputError, match=r"unknown batch spec version 2 \(this code reads 1\)"):
        parse_spec(spec_data(version=2))
    data = spec_data()
    del data["draws"]
    with pytest.raises(InputError, match=r"spec: draws: missing required key"):
        parse_spec(data)
    with pytest.raises(InputError, match=r"draws: must be > 0"):
        parse_spec(spec_data(draws=0))


def test_objects_need_exactly_one_source_and_enough_slots():
    both = {"template": ["item_1"], "meshes": ["puzzle_l"]}
    with pytest.raises(
        InputError, match=r"give exactly one of template, meshes or folder \(got template, meshes\)"
    ):
        parse_spec(spec_data(objects=both))
    with pytest.raises(InputError, match=r"per_task 4 is more than the 3 template objects"):
        parse_spec(spec_data(objects={"template": ["item_1", "item_2", "item_3"], "per_task": 4}))
    with pytest.raises(InputError, match=r"need at least per_task = 1 \[\[slots\]\], got 0"):
        parse_spec(spec_data(objects={"meshes": ["puzzle_l"]}))


def test_expansion_is_deterministic_and_seeded():
    spec = parse_spec(spec_data(motion_seeds=[0, 1]))
    a, b = expand_spec(spec), expand_spec(spec)
    assert len(a) == 3 * 2
    assert [t.id for t in a] == [t.id for t in b]
    assert [t.scene_toml for t in a] == [t.scene_toml for t in b]
    assert len({t.id for t in a}) == len(a)  # the motion seed is part of the id
    assert a[0].scene_toml == a[1].scene_toml and a[0].seed == 0 and a[1].seed == 1
    other = expand_spec(parse_spec(spec_data(seed=7, motion_seeds=[0, 1])))
    assert {t.id for t in other}.isdisjoint({t.id for t in a})
    for t, u in zip(a, other, strict=True):
        s, o = starts(t), starts(u)
        if set(s) == set(o):  # the same object drawn: its start differs
            assert not any(np.allclose(s[n], o[n]) for n in s)


def test_generated_scenes_pass_the_start_checks_and_keep_the_goals(tmp_path):
    from tamp.core.scene import load_scene
    from tamp.core.task_checks import build_checked_world

    template = load_scene(PACKING_SCENE)
    spec = parse_spec(
        spec_data(draws=4, objects={"template": ["item_1", "item_2", "item_3"], "per_task": 2})
    )
    for task in expand_spec(spec):
        assert len(task.objects) == 2 and task.problem_pddl.count("(packed ") == 2
        folder = task.write(tmp_path / task.id)
        scene = load_scene(folder / "scene.toml")
        assert set(scene.objects) == set(task.objects)
        build_checked_world(scene, use_cache=False)  # raises on an overlapping or unstable start
        for name in task.objects:
            np.testing.assert_allclose(
                scene.object(name).T_world_goal, template.object(name).T_world_goal
            )
            lo, hi = np.array([0.34, -0.36]), np.array([0.62, -0.08])
            assert scene.object(name).mesh == template.object(name).mesh
            assert np.all(scene.object(name).T_world_start[:2, 3] > lo - 0.08)
            assert np.all(scene.object(name).T_world_start[:2, 3] < hi + 0.08)


def test_mesh_objects_go_to_slots_with_the_named_robot():
    from midlevel.objects import load_object
    from tamp.core.scene import scene_from_dict

    spec = parse_spec(
        spec_data(
            objects={"meshes": ["puzzle_l", "capacitor"], "per_task": 1},
            slots=[{"xy": [0.45, -0.25], "yaw": 0.3}],
            robots=["panda", "ur5"],
            grippers=["robotiq85"],
        )
    )
    tasks = expand_spec(spec)
    assert [t.robot for t in tasks] == ["panda", "ur5"] * 3
    for t in tasks:
        scene = scene_from_dict(tomllib.loads(t.scene_toml), PACKING_SCENE)
        assert scene.robot.name == t.robot and scene.robot.gripper == "robotiq85"
        assert list(scene.objects) == ["obj_1"] and scene.object("obj_1").mesh == t.meshes[0]
        obj = load_object(t.meshes[0])
        T = scene.object("obj_1").T_world_goal
        com = T[:3, :3] @ obj.center_of_mass + T[:3, 3]
        np.testing.assert_allclose(com[:2], [0.45, -0.25], atol=1e-9)


def test_spec_file_errors_via_the_cli(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('version = 1\ndraws = 2\nrobts = ["panda"]\n')
    assert main(["batch", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error (input): bad.toml: robts: unknown key (did you mean 'robots'?)")
    assert len(err.splitlines()) == 1
    missing_mesh = tmp_path / "m.toml"
    data = spec_data(objects={"meshes": ["no_such_thing"]}, slots=[{"xy": [0.4, -0.2]}])
    missing_mesh.write_text(_toml(data))
    assert main(["batch", str(missing_mesh), "--out", str(tmp_path / "out")]) == 2
    assert "'no_such_thing' is neither a catalogue object" in capsys.readouterr().err


def test_ray_missing_is_a_clear_input_error(monkeypatch, tmp_path, capsys):
    import sys

    spec = tmp_path / "s.toml"
    spec.write_text(_toml(spec_data(draws=1)))
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails
    assert main(["batch", str(spec), "--out", str(tmp_path / "o"), "--address", "auto"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'reorient-tamp[distributed]'" in err and "Traceback" not in err


def test_list_prints_the_tasks(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(_toml(spec_data(draws=2)))
    assert main(["batch", str(spec), "--out", str(tmp_path / "o"), "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    ids = [t.id for t in expand_spec(load_spec(spec), tmp_path)]
    assert [line.split()[0] for line in lines] == ids
    assert not (tmp_path / "o").exists()


def test_shipped_example_spec_expands():
    path = ROOT / "examples" / "batch" / "packing_sweep.toml"
    tasks = expand_spec(load_spec(path), path.parent)
    assert len(tasks) == 6 and all(len(t.objects) == 1 for t in tasks)


def _toml(data: dict) -> str:
    """A small TOML writer for the spec dicts of these tests."""

    def value(v):
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\") + '"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return repr(v)

    top = [
        f"{k} = {value(v)}"
        for k, v in data.items()
        if not isinstance(v, dict | list)
        or (isinstance(v, list) and not (v and isinstance(v[0], dict)))
    ]
    tables = [
        f"[{k}]\n" + "\n".join(f"{a} = {value(b)}" for a, b in v.items())
        for k, v in data.items()
        if isinstance(v, dict)
    ]
    arrays = [
        "\n".join(f"[[{k}]]\n" + "\n".join(f"{a} = {value(b)}" for a, b in e.items()) for e in v)
        for k, v in data.items()
        if isinstance(v, list) and v and isinstance(v[0], dict)
    ]
    return "\n".join(top) + "\n\n" + "\n\n".join(tables + arrays) + "\n"


def test_template_keeps_the_template_scenes_own_arm(tmp_path):
    # an arm given by its URDF in the template scene: "template" solves every draw with it
    from tamp.core.scene import scene_from_dict
    from tamp.tools.batch.spec import TEMPLATE

    template = ROOT / "examples" / "robots" / "xarm7" / "packing.toml"
    spec = parse_spec(
        spec_data(template={"scene": str(template)}, robots=[TEMPLATE], grippers=[TEMPLATE])
    )
    tasks = expand_spec(spec)
    assert len(tasks) == 3 and {t.robot for t in tasks} == {TEMPLATE}
    for t in tasks:
        scene = scene_from_dict(tomllib.loads(t.scene_toml), template)
        assert scene.robot.urdf is not None and scene.robot.urdf.endswith("xarm7.urdf")
        assert scene.robot.flange == "link7" and scene.robot.gripper == "panda"


@pytest.mark.slow
def test_a_batch_with_an_arm_by_its_urdf_solves(tmp_path, capsys):
    import json

    template = ROOT / "examples" / "robots" / "xarm7" / "packing.toml"
    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'version = 1\nname = "xarm"\ndraws = 1\nrobots = ["template"]\ngrippers = ["template"]\n'
        f'[template]\nscene = "{template}"\n[objects]\ntemplate = ["item_1"]\nper_task = 1\n'
        "[start]\nlower = [0.34, -0.36]\nupper = [0.62, -0.08]\n"
    )
    out = tmp_path / "out"
    assert main(["batch", str(spec), "--out", str(out), "--local", "1", "--quiet"]) == 0
    rows = [json.loads(line) for line in (out / "summary.jsonl").read_text().splitlines()]
    assert len(rows) == 1 and rows[0]["status"] == "solved", rows


def test_template_keeps_a_scene_of_two_arms(tmp_path):
    from tamp.core.scene import scene_from_dict
    from tamp.tools.batch.spec import TEMPLATE

    template = ROOT / "examples" / "arms" / "packing_two_arms.toml"
    spec = parse_spec(
        spec_data(template={"scene": str(template)}, robots=[TEMPLATE], grippers=[TEMPLATE])
    )
    for t in expand_spec(spec):
        scene = scene_from_dict(tomllib.loads(t.scene_toml), template)
        assert scene.arm_names == ("left", "right")
        assert len(scene.objects) == 1  # one block per task, its start drawn
