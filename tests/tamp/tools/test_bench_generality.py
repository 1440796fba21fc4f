"""Smoke test of ``tamp bench generality`` at a small size."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tamp.tools.bench.generality import TABLE_KEYS, make_mesh
from tamp.tools.bench.options import MESHES
from tamp.tools.cli import main


@pytest.mark.parametrize("name", MESHES)
def test_benchmark_meshes_have_the_size_asked(name):
    mesh = make_mesh(name, 0.05, seed=1, large_faces=2000)
    assert np.max(mesh.extents) == pytest.approx(0.05, rel=0.03)
    assert mesh.is_watertight == (name not in ("open_box", "torn_sphere"))


@pytest.mark.slow
def test_bench_generality_rows(tmp_path, capsys):
    out = tmp_path / "rows.json"
    argv = ["bench", "generality", "--meshes", "open_box", "concave_union", "large_sphere",
            "--sizes", "0.05", "--large-faces", "2000", "--grasp-noise", "--catalogue-noise", "0",
            "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    rows = json.loads(out.read_text())
    assert [r["mesh"] for r in rows] == ["open_box", "concave_union", "large_sphere"]
    for r in rows:
        assert set(r) == set(TABLE_KEYS) and r["error"] is None
        assert r["grasps_panda"] > 0 and r["grasps_robotiq85"] > 0 and r["peak_mb"] > 0
        assert r["total_s"] == pytest.approx(r["grasps_s"] + r["placements_s"], abs=2e-3)
        assert r["mesh"] in printed
    by_name = {r["mesh"]: r for r in rows}
    assert by_name["open_box"]["repair"] == "closed" and by_name["open_box"]["placements"] >= 6
    assert by_name["concave_union"]["repair"] == "union"
    assert by_name["large_sphere"]["faces"] >= 1800
    # the boxes hold on every face they rest on, and so they stay when dropped again; the
    # sphere rests on its facets but holds on none
    for box in ("open_box", "concave_union"):
        r = by_name[box]
        assert r["holding"] == r["placements"] == r["drop_stay"] and r["holding_tip"] == 0
    sphere = by_name["large_sphere"]
    assert sphere["placements"] > 0 and sphere["holding"] == 0 and sphere["holding_tip"] == 0


def test_bench_generality_noisy_catalogue_keeps_the_placements_that_hold():
    """Noisy copies (0.5 mm) of the catalogue's blocks hold on the faces the clean blocks
    hold on: the rows count them by support normal."""
    from tamp.tools.bench.generality import noisy_catalogue_rows

    rows = {r["object"]: r for r in noisy_catalogue_rows(5e-4, seed=0)}
    for name in ("puzzle_l", "puzzle_z", "interlock_top", "drill"):
        r = rows[name]
        assert r["clean_holding"] >= 5 and r["kept"] == r["clean_holding"], r
    assert all(r["kept"] <= r["clean_holding"] for r in rows.values())


def test_bench_generality_rejects_bad_sizes(capsys):
    assert main(["bench", "generality", "--sizes", "3"]) == 2
    assert "--sizes" in capsys.readouterr().err


@pytest.mark.slow
def test_grasp_noise_rows_compare_noisy_copies_with_the_clean_mesh(capsys):
    """The noisy-copy rows (tamp.tools.bench.grasp_noise) on the capacitor: the noisy copy is the
    mesh subdivided to 4 mm edges with the noise; its grasps are counted against the clean
    mesh's, next to the figures before pads seated."""
    import trimesh

    from tamp.tools.bench.grasp_noise import NOISE_KEYS, grasp_noise_rows, noisy_copy, print_rows

    box = trimesh.creation.box((0.05, 0.03, 0.07))
    copy = noisy_copy(box, 5e-4, seed=0)
    assert len(copy.faces) == 6144 and copy.is_watertight
    moved = np.linalg.norm(copy.vertices[:8] - noisy_copy(box, 0.0).vertices[:8], axis=1)
    assert 1e-4 < np.median(moved) < 2e-3
    rows = grasp_noise_rows((5e-4,), objects=["capacitor"], repeats=1)
    assert [(r["object"], r["gripper"]) for r in rows] == [
        ("box_50x30x70", "robotiq85"), ("capacitor", "panda"), ("capacitor", "robotiq85"),
    ]  # fmt: skip
    for r in rows:
        assert set(r) == set(NOISE_KEYS)
        assert r["clean"] > 0 and r["noisy"] > 0
        assert r["kept"] == pytest.approx(r["noisy"] / r["clean"], abs=1e-3)
        assert r["before_clean"] > 0
    print_rows(rows)
    assert "capacitor" in capsys.readouterr().out
