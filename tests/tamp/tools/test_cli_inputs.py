"""Bad inputs through ``tamp.tools.cli.main``: each is one line ``error (<tier>): ...`` and exit
status 2 (or, where stated, one ``warning: ...`` line)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

import midlevel.cache.disk
import midlevel.grasps
import tamp.core.solve
import tamp.tools.bench.midlevel
from midlevel.resting_poses import resting_margin
from tamp.core.scene import load_scene
from tamp.tools.cli import main
from tamp.tools.commands.grasps import DEFAULT_GRIPPER
from tests.permissions import permissions_enforced
from tests.text import assert_contains_close, assert_text_close

ROOT = Path(__file__).resolve().parents[3]
FLIP = (ROOT / "examples" / "scenes" / "puzzle_flip.toml").read_text()
FLIP_START = "start = { xyz = [0.5, 0.0, 0.0], rpy = [0.0, 0.0, 0.3] }"


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_error(code: int, err: str, tier: str = "input") -> str:
    """The single error line (asserting exit status 2 and nothing else on stderr)."""
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error ({tier}): "), err
    assert "Traceback" not in err
    return lines[0]


def scene_file(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def no_planning(monkeypatch):
    """Planning of any kind fails the test: errors must come before it."""

    def refuse(*args, **kwargs):
        raise AssertionError("planning started before the input was checked")

    monkeypatch.setattr(midlevel.grasps, "plan_grasps", refuse)
    monkeypatch.setattr(tamp.core.solve, "solve_task", refuse)
    monkeypatch.setattr(tamp.tools.bench.midlevel, "run", refuse)


def _output_commands(tmp_path: Path, bad: Path) -> list[tuple[list, str]]:
    scene = scene_file(tmp_path, FLIP)
    plan = tmp_path / "plan.json"
    plan.write_text("{}")
    return [
        (["grasps", "puzzle_l", "--no-cache", "--json", bad], "--json"),
        (["grasps", "puzzle_l", "--no-cache", "--png", bad], "--png"),
        (["placements", "puzzle_l", "--no-cache", "--json", bad], "--json"),
        (["placements", "puzzle_l", "--no-cache", "--png", bad], "--png"),
        (["reorient", scene, "--object", "puzzle_l", "--no-cache", "--json", bad], "--json"),
        (["reorient", scene, "--object", "puzzle_l", "--no-cache", "--png", bad], "--png"),
        (["validate", plan, "--json", bad], "--json"),
        (["solve", ROOT / "domains" / "packing", "--out", bad], "--out"),
        (["bench", "midlevel", "--json", bad], "--json"),
    ]


# --- output paths ----------------------------------------------------------------------------
@pytest.mark.parametrize("case", range(9))
def test_output_under_a_regular_file_is_rejected_before_planning(
    case, tmp_path, capsys, no_planning
):
    regular = tmp_path / "notes.txt"
    regular.write_text("a file, not a folder")
    bad = regular / "sub" / "out.json"
    argv, option = _output_commands(tmp_path, bad)[case]
    line = one_error(*run(capsys, *argv)[::2])
    assert line == (
        f"error (input): {option} {bad}: cannot write there: {regular} is a file, not a folder"
    )
    assert regular.read_text() == "a file, not a folder"


def test_output_that_is_a_folder_is_rejected(tmp_path, capsys, no_planning):
    line = one_error(*run(capsys, "grasps", "puzzle_l", "--json", tmp_path)[::2])
    assert (
        line == f"error (input): --json {tmp_path}: cannot write there: it is a folder, not a file"
    )


@pytest.mark.skipif(
    not permissions_enforced(),
    reason="this user ignores file permissions (root): it can write there; the injected-check tests cover the same paths",
)
@pytest.mark.parametrize("case", range(9))
def test_output_in_a_read_only_folder_is_rejected_before_planning(
    case, tmp_path, capsys, no_planning
):
    locked = tmp_path / "locked"
    locked.mkdir()
    argv, option = _output_commands(tmp_path, locked / "out.json")[case]
    locked.chmod(0o555)
    try:
        line = one_error(*run(capsys, *argv)[::2])
    finally:
        locked.chmod(0o755)
    assert line == (
        f"error (input): {option} {locked / 'out.json'}: cannot write there: the folder "
        f"{locked} is read-only"
    )


# --- meshes ----------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_garbage_mesh_file(suffix, tmp_path, capsys):
    path = tmp_path / f"part{suffix}"
    path.write_bytes(bytes(np.random.default_rng(7).integers(0, 256, 4000, dtype=np.uint8)))
    line = one_error(*run(capsys, "grasps", path, "--no-cache")[::2])
    assert line.startswith(
        f"error (input): cannot read mesh file {path}: not a valid {suffix[1:].upper()} file"
    )
    assert "charset_normalizer" not in line


def test_flat_mesh_has_no_volume(tmp_path, capsys):
    path = tmp_path / "sheet.stl"
    v = np.array([[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]], dtype=float)
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False).export(path)
    line = one_error(*run(capsys, "placements", path, "--no-cache")[::2])
    assert line == (
        f"error (input): {path}: the mesh has no volume (all its vertices lie in one plane); "
        "an object must be a closed solid"
    )


@pytest.fixture
def mm_mesh(tmp_path) -> Path:
    path = tmp_path / "block_mm.stl"
    trimesh.creation.box([80.0, 40.0, 20.0]).export(path)  # an 80 mm block written in mm
    return path


@pytest.mark.parametrize("command", ["grasps", "placements"])
def test_mesh_in_millimetres_hints_at_scale_option(command, mm_mesh, capsys):
    line = one_error(*run(capsys, command, mm_mesh, "--no-cache")[::2])
    assert_text_close(
        line,
        f"error (input): {mm_mesh}: the mesh is 80.0 m across (more than 2 m); if the file is "
        "in millimetres, use --scale 0.001",
    )
    assert run(capsys, command, mm_mesh, "--no-cache", "--scale", "0.001")[0] == 0


def test_obstacle_in_millimetres_hints_at_rescaling_the_file(mm_mesh, capsys):
    line = one_error(*run(capsys, "placements", "puzzle_l", "--obstacle", f"{mm_mesh}@1,0,0")[::2])
    assert line.endswith(
        "if the file is in millimetres, rescale the file to metres (--obstacle meshes are not "
        "scaled)"
    )


def test_scene_mesh_in_millimetres_hints_at_the_scene_entry(tmp_path, mm_mesh, capsys):
    text = FLIP.replace('mesh = "interlock_base"', f'mesh = "{mm_mesh.name}"')
    scene = scene_file(mm_mesh.parent, text)
    line = one_error(*run(capsys, "reorient", scene, "--object", "puzzle_l", "--no-cache")[::2])
    assert line.endswith("millimetres, set scale = 0.001 in the scene entry")
    assert_contains_close(line, "the mesh is 80.0 m across (more than 2 m); if the file is in ")
    assert "--scale" not in line


# --- grasps and placements -------------------------------------------------------------------
def test_object_too_big_for_the_gripper_is_an_error_in_grasps_and_placements(tmp_path, capsys):
    path = tmp_path / "crate.stl"
    trimesh.creation.box([0.2, 0.2, 0.2]).export(path)
    lines = [one_error(*run(capsys, c, path, "--no-cache")[::2], tier="mid-level")
             for c in ("grasps", "placements")]  # fmt: skip
    assert lines[0] == lines[1]
    assert lines[0].startswith(
        "error (mid-level): no force-closure, collision-free grasp of crate with the panda "
        "(stroke 80 mm, mu 0.3; the object is 200 x 200 x 200 mm)"
    )


def test_obstacle_intersecting_the_object_everywhere_is_an_error(capsys):
    code, _, err = run(capsys, "placements", "puzzle_l", "--obstacle", "puzzle_t@0,0,0")
    assert one_error(code, err) == (
        "error (input): --obstacle puzzle_t@0,0,0: the obstacle intersects the object puzzle_l "
        "in every one of its 6 placements (the object's centre of mass is above the origin); "
        "move the obstacle away"
    )


def test_obstacle_intersecting_the_object_somewhere_is_one_warning(capsys):
    code, out, err = run(capsys, "placements", "puzzle_l", "--obstacle", "puzzle_t@0.045,0,0")
    assert code == 0
    assert err.strip().splitlines() == [
        "warning: --obstacle puzzle_t@0.045,0,0: the obstacle intersects the object puzzle_l "
        "in placements #0, #1, #2, #3, #4 (of 6)"
    ]
    rows = [line for line in out.splitlines() if line.lstrip().startswith("#")]
    assert len(rows) == 6 and all("intersects puzzle_t" in r for r in rows[:5])
    assert "intersects" not in rows[5]
    # further away it touches nothing: no warning
    code, _, err = run(capsys, "placements", "puzzle_l", "--obstacle", "puzzle_t@0.2,0,0")
    assert code == 0 and err == ""


def test_one_default_gripper_everywhere(tmp_path, capsys):
    scene = load_scene(scene_file(tmp_path, FLIP.replace('gripper = "panda"\n', "")))
    assert DEFAULT_GRIPPER == scene.robot.gripper == "panda"
    counts = []
    for command in ("grasps", "placements"):
        code, out, _ = run(capsys, command, "puzzle_l")
        assert code == 0 and "panda" in out
        counts.append(int(out.split(" grasps")[0].split()[-1] if command == "grasps"
                          else out.split("grasps: ")[1].split()[0]))  # fmt: skip
    assert counts[0] == counts[1]
    for command in ("grasps", "placements"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "default: panda" in " ".join(capsys.readouterr().out.split())


# --- start states ----------------------------------------------------------------------------
EDGE_START = "start = { xyz = [0.5, 0.0, 0.014142135623730951], rpy = [0.7853981633974483, 0, 0] }"


def test_start_balanced_on_an_edge_is_rejected(tmp_path, capsys, no_planning):
    scene = scene_file(tmp_path, FLIP.replace(FLIP_START, EDGE_START))
    line = one_error(*run(capsys, "reorient", scene, "--object", "puzzle_l", "--no-cache")[::2])
    assert_text_close(
        line,
        "error (input): object puzzle_l: the start pose is not stable: it stands on an edge "
        "(4 contact points), not on a face, so its centre of mass has no support polygon to "
        "stay 0.039 mm inside",
    )


def test_resting_margin_of_a_box():
    box = trimesh.creation.box([0.04, 0.02, 0.02])
    flat = np.eye(4)
    flat[2, 3] = 0.01
    margin, n = resting_margin(box.vertices, flat, np.zeros(3))
    assert margin == pytest.approx(0.01) and n == 4
    off = np.zeros(3)
    off[0] = 0.025  # centre of mass beyond the x = 0.02 face
    assert resting_margin(box.vertices, flat, off)[0] == pytest.approx(-0.005)


def _two_objects(where: str) -> str:
    return FLIP + f'\n[objects.other]\nmesh = "puzzle_t"\nstart = {{ xyz = {where} }}\n'


def test_two_objects_at_the_same_start_are_rejected_by_reorient(tmp_path, capsys, no_planning):
    scene = scene_file(tmp_path, _two_objects("[0.5, 0.0, 0.0]"))
    line = one_error(*run(capsys, "reorient", scene, "--object", "puzzle_l", "--no-cache")[::2])
    assert line == "error (input): objects puzzle_l and other overlap at their start poses"


def test_overlapping_starts_are_rejected_by_solve(tmp_path, capsys):
    task = tmp_path / "task"
    shutil.copytree(ROOT / "domains" / "packing_order", task)
    text = (task / "scene.toml").read_text()
    z_start = "start = { xyz = [0.42, -0.3, 0.02], rpy = [3.141592653589793, 0.0, 0.2] }"
    assert z_start in text
    l_start = "start = { xyz = [0.42, -0.112212, 0.0], rpy = [0.0, 0.0, 0.4] }"
    (task / "scene.toml").write_text(text.replace(z_start, l_start))
    code, _, err = run(capsys, "solve", task, "--no-motion", "--quiet", "--out", tmp_path / "o")
    assert one_error(code, err) == (
        "error (input): objects puzzle_l and puzzle_z overlap at their start poses"
    )


# --- reorient: the other objects are obstacles -----------------------------------------------
def test_reorient_treats_the_other_objects_as_obstacles(tmp_path, capsys):
    """``other`` stands where puzzle_l must go: without it the plan exists (the shipped
    scene), with it the goal is blocked."""
    scene = scene_file(tmp_path, _two_objects("[0.4, 0.2, 0.0]"))
    argv = ["reorient", scene, "--object", "puzzle_l", "--no-motion"]
    line = one_error(*run(capsys, *argv)[::2])
    # before any planning, with how far the goal reaches into other: the L, upside down on
    # the table, is freed when lifted over the T's top
    from midlevel.objects import load_object

    top_mm = 1000 * float(load_object("puzzle_t").vertices[:, 2].max())
    assert_text_close(
        line,
        f"error (input): object puzzle_l: the goal pose is inside other: it reaches "
        f"{top_mm:.1f} mm into it",
    )
    code, out, _ = run(capsys, "reorient", scene_file(tmp_path, FLIP, "alone.toml"),
                       "--object", "puzzle_l", "--no-motion")  # fmt: skip
    assert code == 0 and "regrasp" in out


@pytest.mark.slow
def test_reorient_one_object_of_a_packing_scene(tmp_path, capsys):
    """Only item_1 must reach its goal; the other items stay at their starts as obstacles of
    the regrasp and motion planners, and the replay of the written plan agrees."""
    scene = ROOT / "domains" / "packing" / "scene.toml"
    plan = tmp_path / "plan.json"
    code, out, err = run(capsys, "reorient", scene, "--object", "item_1", "--json", plan)
    assert code == 0, err
    assert out.startswith("item_1: ") and "validation: valid" in out
    code, out, err = run(capsys, "validate", plan)
    assert code == 0 and out.startswith("valid"), out + err


# --- warnings --------------------------------------------------------------------------------
def test_read_only_cache_gives_one_warning_line(tmp_path, capsys, monkeypatch):
    cache = tmp_path / "cache"
    assert run(capsys, "placements", "puzzle_l", "--cache-dir", cache)[0] == 0
    monkeypatch.setattr(midlevel.cache.disk, "cache_writable", lambda path: False)
    code, out, err = run(capsys, "placements", "puzzle_l", "--cache-dir", cache)
    assert code == 0 and out.count("cache hit") == 2 and err == ""  # read, nothing to write
    code, out, err = run(capsys, "placements", "puzzle_l", "--cache-dir", cache, "--seed", "4")
    assert code == 0 and out.count("cache miss") == 2
    assert err.splitlines() == [
        f"warning: result cache {cache / 'cache.sqlite'} is read-only; it is read but new "
        "results are not written"
    ]


def test_corrupt_cache_warning_is_one_line_without_source_location(tmp_path, capsys):
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "cache.sqlite").write_bytes(b"garbage" * 200)
    code, _, err = run(capsys, "grasps", "puzzle_l", "--cache-dir", cache)
    assert code == 0
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"warning: result cache {cache}")
    assert "corrupt" in lines[0] and ".py:" not in lines[0] and "CacheWarning" not in lines[0]


def test_start_overlapping_an_obstacle_is_rejected(tmp_path, capsys, no_planning):
    text = FLIP.replace("pose = { xyz = [0.62, 0.0, 0.0] }", "pose = { xyz = [0.52, 0.0, 0.0] }")
    scene = scene_file(tmp_path, text)
    line = one_error(*run(capsys, "reorient", scene, "--object", "puzzle_l", "--no-cache")[::2])
    # the L stands on the table beside the interlock base, overlapping its side: lifted over
    # the base's top it is free
    from midlevel.objects import load_object

    top_mm = 1000 * float(load_object("interlock_base").vertices[:, 2].max())
    assert_text_close(
        line,
        f"error (input): object puzzle_l: the start pose is inside block: it reaches "
        f"{top_mm:.1f} mm into it",
    )


def test_missing_task_folder_speaks_of_flags_only_on_the_command_line(tmp_path, capsys):
    """The library's message names the folder's files; the CLI's adds its own flags (the
    service, which has request fields instead, gets the library's)."""
    from lowlevel.errors import InputError
    from tamp.core.task import resolve_task

    missing = tmp_path / "nowhere"
    with pytest.raises(InputError) as err:
        resolve_task(missing)
    assert str(err.value) == (
        f"task folder not found: {missing} (a task folder holds domain.pddl, problem.pddl, "
        "scene.toml)"
    )
    line = one_error(*run(capsys, "solve", missing)[::2])
    assert line.endswith("or --domain, --problem and --scene)")
