"""``tamp batch`` and ``tamp precompute``: 20 small tasks on a local Ray instance with 2 CPUs
and on the local executor give the results of one-by-one solves; reruns resume; a dead
worker's task runs again; a precomputed cache makes a solve start warm."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import pytest

from lowlevel.errors import ReorientError
from tamp.tools.batch.executor import LocalExecutor, RayExecutor
from tamp.tools.batch.runner import SUMMARY_FILE, read_summary, run_batch
from tamp.tools.batch.spec import expand_spec, parse_spec
from tamp.tools.batch.worker import FaultInjection, SolveSettings
from tamp.tools.cli import main

# the slow tier: the module's batches solve tasks on Ray and local workers, 40 to 100 s of setup
# for the first test that takes them on a loaded 2-core machine, hence twice the default limit
pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

ROOT = Path(__file__).resolve().parents[3]
PACKING_SCENE = ROOT / "domains" / "packing" / "scene.toml"

#: 10 draws x 2 motion seeds: 20 one-object packing tasks.
SPEC = {
    "version": 1,
    "name": "t",
    "draws": 10,
    "seed": 3,
    "motion_seeds": [0, 1],
    "template": {"scene": str(PACKING_SCENE)},
    "objects": {"template": ["item_1", "item_2", "item_3"], "per_task": 1},
    "start": {"lower": [0.34, -0.36], "upper": [0.62, -0.08]},
}


def canonical(value):
    """A plan without its timings (seconds differ from run to run): the ``timings`` tables
    and the segments' ``planning_time_s``."""
    if isinstance(value, dict):
        return {
            k: canonical(v) for k, v in value.items() if k not in ("timings", "planning_time_s")
        }
    if isinstance(value, list):
        return [canonical(v) for v in value]
    return value


@pytest.fixture(scope="module")
def tasks():
    out = expand_spec(parse_spec(SPEC))
    assert len(out) == 20
    return out


@pytest.fixture(scope="module")
def one_by_one(tasks, tmp_path_factory):
    """id -> (status, regrasps per object, canonical plan or the failure tier), solved in this
    process with solve_task."""
    from tamp.core.solve import solve_task

    root = tmp_path_factory.mktemp("one-by-one")
    out = {}
    for t in tasks:
        folder = t.write(root / t.id)
        try:
            r = solve_task(
                folder, motion=True, seed=t.seed, cache_dir=root / "cache", out_dir=folder / "out"
            )
        except ReorientError as exc:
            out[t.id] = ("failed", {}, exc.tier)
            continue
        plan = None if r.plan_path is None else canonical(json.loads(r.plan_path.read_text()))
        out[t.id] = (r.status, {a.object_name: a.regrasps for a in r.actions}, plan)
    return out


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip(
        "ray",
        reason="the distributed extra is not installed (pip install 'reorient-tamp[distributed]')",
    )

    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": str(ROOT)}},
    )
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def ray_dir(tasks, ray_cluster, tmp_path_factory):
    root = tmp_path_factory.mktemp("ray-batch")
    with RayExecutor() as ex:
        assert ex.workers == 2
        report = run_batch(
            tasks, root / "out", ex, SolveSettings(str(root / "cache")), progress=None
        )
    assert report.total == 20 and report.ran == 20 and report.skipped == 0
    return root / "out"


@pytest.fixture(scope="module")
def local_dir(tasks, tmp_path_factory):
    """The same batch through the CLI with the local executor (2 workers)."""
    root = tmp_path_factory.mktemp("local-batch")
    spec = root / "spec.toml"
    spec.write_text(_toml(SPEC))
    argv = ["batch", str(spec), "--out", str(root / "out"), "--local", "2", "--quiet"]
    status = main([*argv, "--cache-dir", str(root / "cache")])
    records = read_summary(root / "out")
    assert status == (0 if all(r["valid"] for r in records.values()) else 1)
    return root / "out"


def results(out_dir: Path) -> dict:
    """id -> (status, regrasps per object, canonical plan on disk or the failure tier)."""
    out = {}
    for tid, rec in read_summary(out_dir).items():
        if rec["plan"] is None:
            out[tid] = (rec["status"], rec["regrasps_per_object"], rec["failure_tier"])
        else:
            plan = json.loads((out_dir / rec["plan"]).read_text())
            out[tid] = (rec["status"], rec["regrasps_per_object"], canonical(plan))
    return out


def test_ray_batch_gives_the_one_by_one_results(ray_dir, one_by_one):
    got = results(ray_dir)
    assert set(got) == set(one_by_one)
    solved = [tid for tid, r in one_by_one.items() if r[0] == "solved"]
    assert len(solved) >= 15  # the family is mostly solvable: the comparison has substance
    for tid, expected in one_by_one.items():
        assert got[tid] == expected, tid


def test_local_executor_gives_the_ray_results(local_dir, ray_dir):
    assert results(local_dir) == results(ray_dir)


def test_summary_counts_match_the_plans_on_disk(ray_dir, tasks):
    from tamp.checks.validate import validate_plan
    from tamp.core.plan_io import read_plan

    lines = (ray_dir / SUMMARY_FILE).read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert sorted(r["id"] for r in records) == sorted(t.id for t in tasks)
    plans = sorted(ray_dir.glob("tasks/*/plan.json"))
    solved = [r for r in records if r["status"] == "solved"]
    assert len(plans) == len(solved)
    assert {p.parent.name for p in plans} == {r["id"] for r in solved}
    for r in records:
        assert (r["plan"] is not None) == (r["status"] == "solved")
        if r["status"] == "solved":
            assert r["regrasps"] == sum(r["regrasps_per_object"].values())
            assert set(r["timings"]) >= {"symbolic_s", "midlevel_s", "motion_s", "validation_s"}
        else:
            assert r["failure"]
    for p in plans:
        report = validate_plan(read_plan(p), base_dir=p.parent)
        assert report.ok, report.summary()


def test_rerun_skips_finished_tasks_and_finishes_the_missing_ones(ray_dir, tasks, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(ray_dir, out)
    before = (out / SUMMARY_FILE).read_bytes()
    with LocalExecutor(2) as ex:
        again = run_batch(tasks, out, ex, SolveSettings(str(tmp_path / "cache")), progress=None)
    assert again.ran == 0 and again.skipped == 20
    assert (out / SUMMARY_FILE).read_bytes() == before
    lines = before.decode().splitlines()
    dropped = [json.loads(line)["id"] for line in lines[:3]]
    # three records gone and a half-written last line (a crash while appending)
    (out / SUMMARY_FILE).write_text("\n".join(lines[3:]) + "\n" + lines[0][:40])
    with LocalExecutor(2) as ex:
        rest = run_batch(tasks, out, ex, SolveSettings(str(tmp_path / "cache")), progress=None)
    assert rest.ran == 3 and rest.skipped == 17
    assert rest.counts == again.counts
    records = [json.loads(line) for line in (out / SUMMARY_FILE).read_text().splitlines()]
    assert sorted(r["id"] for r in records) == sorted(t.id for t in tasks)
    assert results(out) == results(ray_dir)
    assert {r["id"] for r in records[-3:]} == set(dropped)


def _two_tasks(tasks):
    return [tasks[0], tasks[2]]


@pytest.mark.parametrize("executor", ["ray", "local"])
def test_a_killed_worker_task_is_retried(executor, tasks, tmp_path, request):
    two = _two_tasks(tasks)
    fault = FaultInjection(str(tmp_path), (two[0].id,), crashes=1)
    if executor == "ray":
        request.getfixturevalue("ray_cluster")
        ex = RayExecutor(max_retries=2)
    else:
        ex = LocalExecutor(2, max_retries=1)
    with ex:
        report = run_batch(
            two,
            tmp_path / "out",
            ex,
            SolveSettings(str(tmp_path / "c"), fault=fault),
            progress=None,
        )
    recs = read_summary(tmp_path / "out")
    assert fault.attempts(two[0].id) == 2  # killed once, then solved
    assert recs[two[0].id]["status"] == recs[two[1].id]["status"] == "solved"
    assert report.counts["solved"] == 2


def test_a_ray_task_whose_worker_always_dies_is_failed_with_the_reason(
    ray_cluster, tasks, tmp_path
):
    two = _two_tasks(tasks)
    fault = FaultInjection(str(tmp_path), (two[0].id,), crashes=10)
    with RayExecutor(max_retries=1) as ex:
        run_batch(
            two,
            tmp_path / "out",
            ex,
            SolveSettings(str(tmp_path / "c"), fault=fault),
            progress=None,
        )
    recs = read_summary(tmp_path / "out")
    assert fault.attempts(two[0].id) == 2  # the first run and one retry
    bad = recs[two[0].id]
    assert bad["status"] == "failed" and bad["failure_tier"] == "worker"
    assert "worker process died on each of 2 attempts" in bad["failure"]
    assert recs[two[1].id]["status"] == "solved"
    assert not (tmp_path / "out" / "tasks" / two[0].id / "plan.json").exists()


def test_a_local_task_whose_worker_always_dies_is_failed_and_spares_the_others(tasks, tmp_path):
    three = [tasks[0], tasks[2], tasks[4]]
    fault = FaultInjection(str(tmp_path), (three[0].id,), crashes=10)
    with LocalExecutor(2, max_retries=1) as ex:
        run_batch(
            three,
            tmp_path / "out",
            ex,
            SolveSettings(str(tmp_path / "c"), fault=fault),
            progress=None,
        )
    recs = read_summary(tmp_path / "out")
    bad = recs[three[0].id]
    assert bad["status"] == "failed" and bad["failure_tier"] == "worker"
    assert "worker process died on each of 2 attempts (1 retry)" in bad["failure"]
    assert bad["crashes"] == 2
    for t in three[1:]:  # tasks that shared the broken pool are not charged
        assert recs[t.id]["status"] == "solved" and recs[t.id]["crashes"] == 0


def _kinds(cache_dir: Path) -> dict[str, int]:
    con = sqlite3.connect(cache_dir / "cache.sqlite")
    try:
        rows = con.execute("SELECT kind, COUNT(*) FROM results GROUP BY kind").fetchall()
    finally:
        con.close()
    return dict(rows)


def test_precompute_makes_a_solve_start_warm(tasks, tmp_path, capsys):
    from tamp.core.solve import solve_task

    task = next(t for t in tasks if t.objects == ("item_1",))
    folder = task.write(tmp_path / "task")
    cold = solve_task(folder, seed=task.seed, cache_dir=tmp_path / "cold", out_dir=tmp_path / "a")
    assert cold.world.cache_hits["item_1"] is False

    warm_dir = tmp_path / "warm"
    argv = ["precompute", "--objects", "puzzle_l", "--scene", str(PACKING_SCENE), "--local", "1"]
    assert main([*argv, "--cache-dir", str(warm_dir), "--quiet"]) == 0
    assert "puzzle_l + panda on panda" in capsys.readouterr().out
    filled = _kinds(warm_dir)
    assert filled.get("grasps") == 1 and filled.get("placements") == 1
    assert filled.get("regrasp-nodes", 0) >= 1

    warm = solve_task(folder, seed=task.seed, cache_dir=warm_dir, out_dir=tmp_path / "b")
    assert warm.world.cache_hits["item_1"] is True  # grasps and placements from the cache
    after = _kinds(warm_dir)
    for kind in ("grasps", "placements", "regrasp-nodes"):  # nothing of these planned again
        assert after.get(kind) == filled.get(kind), kind
    assert canonical(warm.plan_json) == canonical(cold.plan_json)


def _toml(data: dict) -> str:
    from tests.tamp.tools.test_batch_spec import _toml as write

    return write(data)


def test_bench_batch_rows(tmp_path, capsys):
    from tamp.tools.bench.batch import TABLE_KEYS

    out = tmp_path / "batch.json"
    argv = ["bench", "batch", "--tasks", "2", "--executors", "local", "--workers", "1", "2"]
    assert main([*argv, "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [(r["executor"], r["workers"]) for r in rows] == [("local", 1), ("local", 2)]
    for r in rows:
        assert set(r) == set(TABLE_KEYS) and r["tasks"] == r["solved"] == 2
        assert abs(r["tasks_per_min"] - 60 * 2 / r["seconds"]) < 0.2  # seconds are rounded
    assert rows[0]["speedup"] == 1.0
    captured = capsys.readouterr()
    assert "tasks/min" in captured.out and "[batch] 2 tasks on local, 2 workers" in captured.err


def test_catalogue_objects_at_goal_slots_are_solved_and_valid(tmp_path):
    from tamp.checks.validate import validate_plan
    from tamp.core.plan_io import read_plan

    spec = dict(SPEC, draws=2, seed=1, motion_seeds=[0])
    spec["objects"] = {"meshes": ["puzzle_l", "capacitor"], "per_task": 1}
    spec["slots"] = [{"xy": [0.45, -0.2], "yaw": 0.5}]
    two = expand_spec(parse_spec(spec))
    with LocalExecutor(2) as ex:
        report = run_batch(
            two, tmp_path / "out", ex, SolveSettings(str(tmp_path / "c")), progress=None
        )
    assert report.counts["solved"] == report.valid == 2
    for t in two:
        rec = read_summary(tmp_path / "out")[t.id]
        plan = read_plan(tmp_path / "out" / rec["plan"])
        assert validate_plan(plan, base_dir=tmp_path / "out" / "tasks" / t.id).ok
        assert rec["objects"] == ["obj_1"] and rec["meshes"] == list(t.meshes)
