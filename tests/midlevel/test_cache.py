import multiprocessing
import sqlite3
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest
import trimesh

import midlevel.cache.versions
import midlevel.grasps
import midlevel.placements
from lowlevel.collision import CollisionScene
from lowlevel.transform import make_transform
from midlevel.cache import (
    ENV_VAR,
    CacheWarning,
    ResultCache,
    cache_writable,
    cached_plan_grasps,
    cached_plan_placements,
    default_cache_path,
    make_key,
    obstacles_digest,
)
from midlevel.grasps import GraspParams
from midlevel.gripper import robotiq_2f85
from midlevel.objects import ObjectModel
from midlevel.placements import PlacementParams
from tests.permissions import permissions_enforced

PARAMS = GraspParams(n_rotations=2, max_samples=300)


def box(extents=(0.05, 0.04, 0.03)):
    return ObjectModel("box", trimesh.creation.box(extents), "test")


@pytest.fixture
def counting(monkeypatch):
    """Counts calls of the real planners (the cache imports them at call time)."""
    calls = {"grasps": 0, "placements": 0}
    real_g, real_p = midlevel.grasps.plan_grasps, midlevel.placements.plan_placements

    def plan_grasps(*a, **k):
        calls["grasps"] += 1
        return real_g(*a, **k)

    def plan_placements(*a, **k):
        calls["placements"] += 1
        return real_p(*a, **k)

    monkeypatch.setattr(midlevel.grasps, "plan_grasps", plan_grasps)
    monkeypatch.setattr(midlevel.placements, "plan_placements", plan_placements)
    return calls


def same_grasps(a, b):
    np.testing.assert_array_equal(a.T_object_tcp, b.T_object_tcp)
    np.testing.assert_array_equal(a.widths, b.widths)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    np.testing.assert_array_equal(a.quality, b.quality)
    assert (a.gripper, a.mu) == (b.gripper, b.mu)


def test_result_cache_round_trip_and_clear(tmp_path):
    cache = ResultCache(tmp_path)
    assert cache.path == tmp_path / "cache.sqlite"
    assert cache.get("k") is None
    cache.put("k", {"a": np.arange(6).reshape(2, 3), "s": np.array("text")})
    got = cache.get("k")
    np.testing.assert_array_equal(got["a"], np.arange(6).reshape(2, 3))
    assert str(got["s"]) == "text" and len(cache) == 1
    cache.clear()
    assert cache.get("k") is None and len(cache) == 0
    assert ResultCache(tmp_path / "other.db").path == tmp_path / "other.db"


def test_cache_location_follows_argument_then_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "env"))
    assert default_cache_path() == tmp_path / "env" / "cache.sqlite"
    assert ResultCache().path == tmp_path / "env" / "cache.sqlite"
    assert default_cache_path(tmp_path / "arg") == tmp_path / "arg" / "cache.sqlite"
    monkeypatch.delenv(ENV_VAR)
    assert default_cache_path().name == "cache.sqlite"
    assert "reorient-tamp" in str(default_cache_path())


def test_grasps_hit_on_second_call_and_miss_when_inputs_change(tmp_path, counting):
    gripper = robotiq_2f85()
    first, hit = cached_plan_grasps(box(), gripper, PARAMS, cache_dir=tmp_path)
    assert not hit and counting["grasps"] == 1 and len(first) > 0
    second, hit = cached_plan_grasps(box(), gripper, PARAMS, cache_dir=tmp_path)
    assert hit and counting["grasps"] == 1
    same_grasps(first, second)
    # a parameter change, a mesh change and a seed change each miss
    _, hit = cached_plan_grasps(
        box(), gripper, GraspParams(mu=0.5, n_rotations=2, max_samples=300), tmp_path
    )
    assert not hit
    _, hit = cached_plan_grasps(box((0.05, 0.04, 0.031)), gripper, PARAMS, tmp_path)
    assert not hit
    _, hit = cached_plan_grasps(
        box(), gripper, GraspParams(n_rotations=2, max_samples=300, seed=1), tmp_path
    )
    assert not hit and counting["grasps"] == 4
    # use_cache=False neither reads nor writes
    _, hit = cached_plan_grasps(box(), gripper, PARAMS, tmp_path / "off", use_cache=False)
    assert not hit and not (tmp_path / "off").exists() and counting["grasps"] == 5


def test_placements_hit_and_miss_on_grasps_obstacles_and_params(tmp_path, counting):
    gripper = robotiq_2f85()
    obj = box()
    grasps, _ = cached_plan_grasps(obj, gripper, PARAMS, tmp_path)

    def scene(x=0.07, size=0.04):
        s = CollisionScene()
        s.add_box("block1", [size] * 3, make_transform(None, [x, 0.0, size / 2]))
        ball = trimesh.creation.icosphere(1, 0.02)
        s.add_mesh("ball", ball.vertices, ball.faces, make_transform(None, [-0.07, 0.0, 0.02]))
        return s

    first, hit = cached_plan_placements(obj, grasps, gripper, scene(), cache_dir=tmp_path)
    assert not hit and counting["placements"] == 1
    again, hit = cached_plan_placements(obj, grasps, gripper, scene(), cache_dir=tmp_path)
    assert hit and counting["placements"] == 1
    assert len(again) == len(first)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.T_world_object, b.T_world_object)
        assert a.grasp_ids == b.grasp_ids and a.margin == b.margin
        assert a.drop_probability == b.drop_probability
        np.testing.assert_array_equal(a.facet_normal, b.facet_normal)
    for changed in (
        dict(obstacles=scene(x=0.08)),  # an obstacle pose
        dict(obstacles=scene(size=0.05)),  # an obstacle's geometry
        dict(obstacles=None),
        dict(obstacles=scene(), params=PlacementParams(min_margin=0.003)),
        dict(obstacles=scene(), params=PlacementParams(open_width_check=False)),
        dict(obstacles=scene(), grasps=grasps.subset(np.arange(len(grasps) - 1))),
    ):
        kwargs = dict(grasps=grasps, params=None) | changed
        _, hit = cached_plan_placements(obj, kwargs["grasps"], gripper, kwargs["obstacles"],
                                        kwargs["params"], cache_dir=tmp_path)  # fmt: skip
        assert not hit, changed
    assert counting["placements"] == 7


def test_mesh_obstacle_fingerprint_changes_with_the_mesh():
    def scene(mesh):
        s = CollisionScene()
        s.add_mesh("m", mesh.vertices, mesh.faces)
        return s

    a = obstacles_digest(scene(trimesh.creation.box([0.1, 0.2, 0.3])))
    assert a == obstacles_digest(scene(trimesh.creation.box([0.1, 0.2, 0.3])))
    assert a != obstacles_digest(scene(trimesh.creation.box([0.1, 0.2, 0.31])))
    assert a != obstacles_digest(scene(trimesh.creation.cylinder(0.05, 0.3)))


def test_corrupt_database_file_is_rebuilt_with_a_warning(tmp_path, counting):
    gripper = robotiq_2f85()
    first, _ = cached_plan_grasps(box(), gripper, PARAMS, tmp_path)
    db = tmp_path / "cache.sqlite"
    for suffix in ("-wal", "-shm"):
        (tmp_path / f"cache.sqlite{suffix}").unlink(missing_ok=True)
    db.write_bytes(b"this is not a database at all" * 100)
    with pytest.warns(CacheWarning, match="corrupt") as record:
        again, hit = cached_plan_grasps(box(), gripper, PARAMS, tmp_path)
    assert all("\n" not in str(w.message) for w in record)
    assert not hit and counting["grasps"] == 2
    same_grasps(first, again)
    _, hit = cached_plan_grasps(box(), gripper, PARAMS, tmp_path)
    assert hit


def test_bad_checksum_and_schema_mismatch_are_detected(tmp_path, counting):
    gripper = robotiq_2f85()
    cached_plan_grasps(box(), gripper, PARAMS, tmp_path)
    db = tmp_path / "cache.sqlite"
    with sqlite3.connect(db) as con:
        (payload,) = con.execute("SELECT payload FROM results").fetchone()
        tampered = bytes(payload[:-10]) + b"0123456789"
        con.execute("UPDATE results SET payload = ?", (tampered,))
    with pytest.warns(CacheWarning, match="checksum"):
        _, hit = cached_plan_grasps(box(), gripper, PARAMS, tmp_path)
    assert not hit and counting["grasps"] == 2
    assert cached_plan_grasps(box(), gripper, PARAMS, tmp_path)[1]
    with sqlite3.connect(db) as con:
        con.execute("UPDATE meta SET value = '0' WHERE key = 'schema'")
    with pytest.warns(CacheWarning, match="schema version"):
        _, hit = cached_plan_grasps(box(), gripper, PARAMS, tmp_path)
    assert not hit and counting["grasps"] == 3
    assert cached_plan_grasps(box(), gripper, PARAMS, tmp_path)[1]


def _writer(args):
    path, worker = args
    cache = ResultCache(path, timeout=30.0)
    for i in range(15):
        cache.put(f"{worker}-{i}", {"v": np.full(50, worker * 100 + i)})
    return worker


@pytest.mark.slow
def test_concurrent_processes_share_one_database(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        assert sorted(pool.map(_writer, [(str(tmp_path), 1), (str(tmp_path), 2)])) == [1, 2]
    cache = ResultCache(tmp_path)
    assert len(cache) == 30
    for worker in (1, 2):
        for i in range(15):
            assert int(cache.get(f"{worker}-{i}")["v"][0]) == worker * 100 + i


# --- algorithm versions ----------------------------------------------------------------------
def test_entry_of_another_algorithm_version_is_not_served(tmp_path, counting, monkeypatch):
    gripper = robotiq_2f85()
    obj = box()
    grasps, _ = cached_plan_grasps(obj, gripper, PARAMS, tmp_path)
    cached_plan_placements(obj, grasps, gripper, cache_dir=tmp_path)
    assert cached_plan_grasps(obj, gripper, PARAMS, tmp_path)[1]
    assert counting == {"grasps": 1, "placements": 1}

    versions = dict(midlevel.cache.versions.ALGORITHM_VERSIONS)
    bumped = dict(versions, grasps=versions["grasps"] + 1)
    monkeypatch.setattr(midlevel.cache.versions, "ALGORITHM_VERSIONS", MappingProxyType(bumped))
    again, hit = cached_plan_grasps(obj, gripper, PARAMS, tmp_path)
    assert not hit and counting["grasps"] == 2  # the entry of the older version is not served
    same_grasps(grasps, again)
    assert cached_plan_grasps(obj, gripper, PARAMS, tmp_path)[1]  # stored under the new one
    # the placement planner's version did not change: its entry is still served
    assert cached_plan_placements(obj, again, gripper, cache_dir=tmp_path)[1]
    bumped["placements"] = versions["placements"] + 1
    monkeypatch.setattr(midlevel.cache.versions, "ALGORITHM_VERSIONS", MappingProxyType(bumped))
    assert not cached_plan_placements(obj, again, gripper, cache_dir=tmp_path)[1]
    assert counting == {"grasps": 2, "placements": 2}


@pytest.mark.parametrize("kind", ["regrasp-solver", "regrasp-nodes", "goal-node"])
def test_regrasp_keys_follow_the_regrasp_version_only(kind, monkeypatch):
    base = dict(midlevel.cache.versions.ALGORITHM_VERSIONS)
    key = make_key(kind, solver="s", spots=[(0.4, 0.2)])
    for name, same in (("grasps", True), ("placements", True), ("regrasp-nodes", False)):
        bumped = MappingProxyType({**base, name: base[name] + 1})
        monkeypatch.setattr(midlevel.cache.versions, "ALGORITHM_VERSIONS", bumped)
        assert (make_key(kind, solver="s", spots=[(0.4, 0.2)]) == key) is same, name
    # a kind that is not listed carries every version
    monkeypatch.setattr(midlevel.cache.versions, "ALGORITHM_VERSIONS", MappingProxyType(base))
    other = make_key("something-new", x=1)
    monkeypatch.setattr(
        midlevel.cache.versions,
        "ALGORITHM_VERSIONS",
        MappingProxyType({**base, "grasps": base["grasps"] + 1}),
    )
    assert make_key("something-new", x=1) != other


# --- read-only caches ------------------------------------------------------------------------
def _files(folder):
    """The database file's bytes (SQLite may add its -wal/-shm side files even when reading)."""
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.sqlite"))}


def _filled(folder):
    cache = ResultCache(folder)
    cache.put("k", {"a": np.arange(4)})
    del cache
    for suffix in ("-wal", "-shm"):  # as after the last writer closed it
        assert not (folder / f"cache.sqlite{suffix}").exists()
    return _files(folder)


def test_read_only_cache_is_read_and_not_written(tmp_path):
    before = _filled(tmp_path)
    cache = ResultCache(tmp_path, writable=lambda path: False)
    assert cache.read_only
    np.testing.assert_array_equal(cache.get("k")["a"], np.arange(4))
    assert len(cache) == 1
    with pytest.warns(CacheWarning, match="read-only") as record:
        cache.put("new", {"b": np.zeros(2)})
        cache.put("newer", {"b": np.zeros(2)})
    assert len(record) == 1 and "\n" not in str(record[0].message)
    assert cache.get("new") is None
    assert _files(tmp_path) == before  # nothing written, nothing deleted
    assert ResultCache(tmp_path).get("new") is None


def test_read_only_cache_is_not_deleted_when_unreadable_or_stale(tmp_path):
    db = tmp_path / "cache.sqlite"
    db.write_bytes(b"not a database" * 100)
    cache = ResultCache(tmp_path, writable=lambda path: False)
    with pytest.warns(CacheWarning, match="read-only and unreadable") as record:
        assert cache.get("k") is None
        assert cache.get("k") is None and len(cache) == 0
    assert len(record) == 1
    assert db.read_bytes() == b"not a database" * 100
    db.unlink()
    _filled(tmp_path)
    con = sqlite3.connect(db)
    with con:
        con.execute("UPDATE meta SET value = '0' WHERE key = 'schema'")
    con.close()
    before = _files(tmp_path)
    with pytest.warns(CacheWarning, match="schema version 0"):
        assert ResultCache(tmp_path, writable=lambda path: False).get("k") is None
    assert _files(tmp_path) == before


def test_read_only_cache_keeps_a_row_that_fails_its_checksum(tmp_path):
    _filled(tmp_path)
    with sqlite3.connect(tmp_path / "cache.sqlite") as con:
        con.execute("UPDATE results SET checksum = 'bad'")
    cache = ResultCache(tmp_path, writable=lambda path: False)
    with pytest.warns(CacheWarning, match="ignored"):
        assert cache.get("k") is None
    assert len(ResultCache(tmp_path)) == 1


@pytest.mark.skipif(
    not permissions_enforced(),
    reason="this user ignores file permissions (root); the injected-check tests cover the same paths",
)
@pytest.mark.parametrize("what", ["folder", "file"])
def test_cache_in_a_read_only_folder_or_file_is_read(tmp_path, what):
    folder = tmp_path / "c"
    folder.mkdir()
    before = _filled(folder)
    target = folder if what == "folder" else folder / "cache.sqlite"
    target.chmod(0o555 if what == "folder" else 0o444)
    try:
        cache = ResultCache(folder)
        assert cache.read_only
        np.testing.assert_array_equal(cache.get("k")["a"], np.arange(4))
        with pytest.warns(CacheWarning, match="read-only") as record:
            cache.put("new", {"b": np.zeros(2)})
            cache.put("newer", {"b": np.zeros(2)})
        assert len(record) == 1
        assert cache.get("new") is None and _files(folder) == before
    finally:
        target.chmod(0o755 if what == "folder" else 0o644)


def test_cache_location_defaults_to_a_test_folder():
    """The session fixture of tests/conftest.py keeps the tests out of the user's cache."""
    import os

    assert os.environ[ENV_VAR]
    assert default_cache_path().parent == Path(os.environ[ENV_VAR])
    assert Path(os.environ[ENV_VAR]).name.startswith("reorient-cache")


def test_cache_writable_follows_the_nearest_existing_folder(tmp_path):
    assert cache_writable(tmp_path / "new" / "deeper" / "cache.sqlite")
    regular = tmp_path / "notes.txt"
    regular.write_text("x")
    assert not cache_writable(regular / "cache.sqlite")
    # a cache under a regular file is unusable: planning goes on without it, with a warning
    with pytest.warns(CacheWarning, match="notes.txt is a file, not a folder"):
        ResultCache(regular).put("k", {"a": np.zeros(1)})
