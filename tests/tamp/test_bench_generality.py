"""Smoke test of ``tamp bench generality`` at a small size."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tamp.bench.generality import MESHES, TABLE_KEYS, make_mesh
from tamp.cli import main


@pytest.mark.parametrize("name", MESHES)
def test_benchmark_meshes_have_the_size_asked(name):
    mesh = make_mesh(name, 0.05, seed=1, large_faces=2000)
    assert np.max(mesh.extents) == pytest.approx(0.05, rel=0.03)
    assert mesh.is_watertight == (name not in ("open_box", "torn_sphere"))


def test_bench_generality_rows(tmp_path, capsys):
    out = tmp_path / "rows.json"
    argv = ["bench", "generality", "--meshes", "open_box", "concave_union", "large_sphere",
            "--sizes", "0.05", "--large-faces", "2000", "--json", str(out)]  # fmt: skip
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


def test_bench_generality_rejects_bad_sizes(capsys):
    assert main(["bench", "generality", "--sizes", "3"]) == 2
    assert "--sizes" in capsys.readouterr().err
