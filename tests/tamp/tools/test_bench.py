"""Smoke tests of ``tamp bench motion`` and ``tamp bench regrasp`` at tiny sizes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tamp.tools.cli import main

SCENE = Path(__file__).resolve().parents[3] / "examples" / "scenes" / "puzzle_flip.toml"
REGRASP_KEYS = {
    "object",
    "ik_init_s",
    "ik_regrasp_s",
    "ik_goal_s",
    "search_s",
    "total_s",
    "regrasps",
    "cache",
}


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


def test_bench_lists_motion_and_regrasp():
    from tamp.tools.commands.bench import available

    assert {"motion", "regrasp"} <= set(available())


@pytest.mark.slow
def test_bench_motion_rows(tmp_path, capsys):
    out = tmp_path / "motion.json"
    argv = ["bench", "motion", "--queries", "2", "--checks", "60", "--scene", str(SCENE)]
    assert main([*argv, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "median_s" in printed and "checks/s" in printed
    rows = json.loads(out.read_text())
    segs = [r for r in rows if r["kind"] == "segment"]
    summary = {r["source"]: r for r in rows if r["kind"] == "summary"}
    checks = [r for r in rows if r["kind"] == "checks"]
    assert not [r for r in rows if r["kind"] == "error"]
    sources = [r["source"] for r in segs]
    # a one-regrasp plan has five free segments; the two random queries one each
    assert sources.count("plan") == 5 and sources.count("random") == 2
    for r in segs:
        assert r["planning_time_s"] > 0
        assert r["n_validity_checks"] > 0
        assert r["method"] in ("straight", "rrtconnect", "rrtconnect+simplify")
        # no path is shorter than the straight joint-space segment; simplifying shortens
        assert r["length_after_simplify"] >= r["straight_length"] - 1e-9
        assert r["length_after_simplify"] <= r["length_before_simplify"] + 1e-9
        if r["method"] == "straight":
            assert r["length_after_simplify"] == pytest.approx(r["straight_length"])
    for source, group in (("plan", 5), ("random", 2), ("all", 7)):
        s = summary[source]
        assert s["segments"] == group and s["failures"] == 0
        times = [r["planning_time_s"] for r in segs if source in ("all", r["source"])]
        assert s["median_s"] == pytest.approx(float(np.median(times)))
        assert 0 < s["median_s"] <= s["p95_s"] <= s["max_s"] == pytest.approx(max(times))
    assert {(r["scene"], r["mode"]) for r in checks} == {
        ("cluttered", "single"),
        ("cluttered", "batch"),
        ("cluttered", "edges"),
        ("puzzle_flip", "single"),
        ("puzzle_flip", "batch"),
        ("puzzle_flip", "edges"),
    }
    for r in checks:
        assert r["checks_per_s"] > 0 and 0.0 <= r["valid_fraction"] <= 1.0
        assert r["n_checks"] == 60


@pytest.mark.slow
def test_bench_regrasp_rows(tmp_path, capsys):
    out = tmp_path / "regrasp.json"
    assert main(["bench", "regrasp", "--objects", "puzzle_l", "--json", str(out)]) == 0
    assert "ik_regrasp" in capsys.readouterr().out
    rows = json.loads(out.read_text())
    assert [r["cache"] for r in rows] == ["cold", "warm"]
    cold, warm = rows
    for r in rows:
        assert REGRASP_KEYS <= set(r)
        assert r["object"] == "puzzle_l"
        stages = [r[k] for k in ("ik_init_s", "ik_regrasp_s", "ik_goal_s", "search_s")]
        assert all(t >= 0 for t in stages)
        assert r["total_s"] >= sum(stages)  # the query's wall time covers its stages
    assert cold["shared_grasps"] == 0 and cold["regrasps"] >= 1  # a regrasp is needed
    assert warm["regrasps"] >= 0
    assert min(cold["ik_init_s"], cold["ik_regrasp_s"], cold["ik_goal_s"]) > 0
    # warm: the regrasp spots and the goal come from the solver's cache
    assert warm["ik_regrasp_s"] < 0.1 * cold["ik_regrasp_s"]
    assert warm["ik_goal_s"] < 0.1 * cold["ik_goal_s"]
    assert warm["ik_init_s"] > 0


def test_bench_rejects_bad_sizes(capsys):
    assert main(["bench", "motion", "--queries", "-1", "--scene"]) == 2
    assert "--queries" in capsys.readouterr().err
    assert main(["bench", "regrasp", "--objects", "no_such_object"]) == 2
    assert "no_such_object" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_ik_figures(tmp_path, capsys):
    out = tmp_path / "ik.json"
    argv = ["bench", "ik", "--n", "300", "--checks", "100", "--no-coal", "--no-objects"]
    assert main([*argv, "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["n_targets"] == 300
    assert data["solves_per_s"] > 0 and data["checks_per_s"] > 0
    assert 0.99 <= data["success_rate"] <= 1.0  # targets are FK of valid configurations
    assert data["max_pos_err_m"] <= 1e-4 + 1e-12 and data["within_limits"] is True
    # one target per call: verified by forward kinematics in the benchmark
    assert data["single_target_solves_per_s"] > 0 and data["single_target_success_rate"] >= 0.99
    captured = capsys.readouterr()
    assert "solves_per_s" in captured.out
    # progress while it runs, on stderr: before the IK, before and after the collision checks
    assert captured.err.count("[ik] ") >= 3 and "checks/s one by one" in captured.err


def test_variant_scene_replaces_each_start():
    import tomllib

    from tamp.core.scene import load_scene, scene_from_dict
    from tamp.tools.bench.variants import variant_scene

    src = Path(__file__).resolve().parents[3] / "domains" / "assembly" / "scene.toml"
    scene = load_scene(src)
    moved = {n: np.array(o.T_world_start) for n, o in scene.objects.items()}
    for k, T in enumerate(moved.values()):
        T[:2, 3] += 0.01 * (k + 1)
    text = variant_scene(src.read_text(), moved)
    again = scene_from_dict(tomllib.loads(text), src.parent / "never_written.toml")
    for name, T in moved.items():
        np.testing.assert_allclose(again.object(name).T_world_start, T, atol=1e-8)
        np.testing.assert_allclose(again.object(name).T_world_goal, scene.object(name).T_world_goal)
    with pytest.raises(ValueError, match="no start line for ghost"):
        variant_scene(src.read_text(), {"ghost": np.eye(4)})


@pytest.mark.slow
def test_bench_variants_rows(tmp_path, capsys):
    """One variant of the tool task: drawn, solved with motion, validated and simulated."""
    from tamp.tools.bench.variants import TABLE_KEYS

    out = tmp_path / "variants.json"
    assert main(["bench", "variants", "--tasks", "tool", "--count", "1", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())
    assert set(row) == set(TABLE_KEYS) and row["task"] == "tool" and row["variant"] == 0
    assert row["status"] == "solved" and row["valid"] is True and row["physics"] == "ok"
    assert "1 variants: 1 solved, 1 valid, 1 pass the physics check" in capsys.readouterr().out


def test_placement_connected():
    from tamp.tools.bench.flips import placement_connected

    sets = [np.array([1, 2]), np.array([2, 3]), np.array([4]), np.array([3, 5])]
    assert placement_connected(sets, 0, 3)  # 0 -[2]- 1 -[3]- 3
    assert not placement_connected(sets, 0, 2)


@pytest.mark.slow
def test_bench_flips_rows(tmp_path, capsys):
    """One flip of the rough box: a query connected at the placement level, solved with
    motion, validated, and executed in physics without a release that topples."""
    from tamp.tools.bench.flips import TABLE_KEYS

    out = tmp_path / "flips.json"
    argv = ["bench", "flips", "--meshes", "rough_box", "--pairs", "1", "--json", str(out)]
    assert main(argv) == 0
    (row,) = json.loads(out.read_text())
    assert set(row) == set(TABLE_KEYS) and row["mesh"] == "rough_box"
    assert row["flip"] and row["connected"]
    assert row["status"] == "solved" and row["valid"] is True and row["regrasps"] >= 1
    assert row["physics"] == "ok" and row["topples"] == 0  # every release stays put
    assert "1 connected at the placement level: 1 solved (100 %), 1 of them valid" in (
        capsys.readouterr().out
    )
