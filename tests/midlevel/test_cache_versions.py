"""The cache layer's one table of versions: it lists every kind of cached result the code keys,
and bumping one entry changes the keys of that kind only."""

import ast
import hashlib
import json
import re
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest
import trimesh

import midlevel.cache.versions
import midlevel.droptest
from midlevel.cache import (
    ALGORITHM_VERSIONS,
    KIND_VERSIONS,
    SCHEMA_VERSION,
    grasps_key,
    make_key,
    placements_key,
    version,
)
from midlevel.grasps import GraspParams
from midlevel.gripper import robotiq_2f85
from midlevel.objects import ObjectModel
from midlevel.placements import PlacementParams

ROOT = Path(__file__).resolve().parents[2]
#: Calls whose first argument is a cache kind: make_key itself and the regrasp solver's helpers
#: that pass theirs on to it.
_KIND_FIRST = {"make_key", "_key", "_load", "_store", "_cached_node"}


def _name(func: ast.expr) -> str | None:
    if isinstance(func, ast.Name):
        return func.id
    return func.attr if isinstance(func, ast.Attribute) else None


def _kinds_in_sources() -> dict[str, set[str]]:
    """Cache kind -> the source files that key a result of it (a string literal as the first
    argument of :data:`_KIND_FIRST`) or store one under it (``.put(..., kind="...")``)."""
    found: dict[str, set[str]] = {}
    for package in ("lowlevel", "midlevel", "tamp"):
        for path in sorted((ROOT / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if not isinstance(node, ast.Call):
                    continue
                name = _name(node.func)
                literals = []
                if name in _KIND_FIRST and node.args:
                    literals.append(node.args[0])
                if name == "put":
                    literals += [k.value for k in node.keywords if k.arg == "kind"]
                for arg in literals:
                    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                        found.setdefault(arg.value, set()).add(str(path.relative_to(ROOT)))
    return found


def test_the_table_lists_every_kind_the_code_keys():
    found = _kinds_in_sources()
    # the scan sees the kinds of every tier that caches
    assert {"grasps", "placements", "regrasp-solver", "regrasp-nodes", "goal-node"} <= set(found)
    assert {"start-node", "symbolic", "motion", "validation"} <= set(found)
    missing = {kind: sorted(paths) for kind, paths in found.items() if kind not in KIND_VERSIONS}
    assert missing == {}, f"kinds keyed without an entry of the version table: {missing}"
    assert set(KIND_VERSIONS.values()) <= set(ALGORITHM_VERSIONS)
    # every entry versions something: a kind, or the drop test that the placements carry
    assert set(ALGORITHM_VERSIONS) == set(KIND_VERSIONS.values()) | {"drop-test"}


def test_no_module_keeps_a_version_of_its_own():
    pattern = re.compile(r"^(\w*_VERSIONS?)\s*(?::[^=\n]*)?=", re.MULTILINE)
    own = []
    for package in ("lowlevel", "midlevel", "tamp"):
        for path in sorted((ROOT / package).rglob("*.py")):
            for name in pattern.findall(path.read_text(encoding="utf-8")):
                own.append(f"{path.relative_to(ROOT)}: {name}")
    # the layer's table (and kinds) and schema; the service's and the batch spec's formats are no caches
    assert sorted(own) == [
        "midlevel/cache/versions.py: ALGORITHM_VERSIONS",
        "midlevel/cache/versions.py: KIND_VERSIONS",
        "midlevel/cache/versions.py: SCHEMA_VERSION",
        "tamp/tools/batch/spec.py: SPEC_VERSION",
        "tamp/tools/serve/models.py: API_VERSION",
    ]


def test_key_holds_the_kind_the_schema_and_the_kind_version_only():
    for kind, entry in KIND_VERSIONS.items():
        payload = {
            "kind": kind,
            "schema": SCHEMA_VERSION,
            "algorithm": {entry: ALGORITHM_VERSIONS[entry]},
            "parts": {"x": 1},
        }
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        assert make_key(kind, x=1) == hashlib.sha256(text.encode()).hexdigest(), kind


def _box():
    return ObjectModel("box", trimesh.creation.box((0.05, 0.04, 0.03)), "test")


class _Grasps:
    """What :func:`midlevel.cache.keys.grasps_digest` reads of a grasp set."""

    gripper, mu = "robotiq_2f85", 0.3
    T_object_tcp = np.tile(np.eye(4), (2, 1, 1))
    widths = quality = robustness = np.zeros(2)
    contacts = normals = np.zeros((2, 2, 3))


def _keys(obj, gripper) -> dict[str, str]:
    """One key of every kind of the table (and the drop test's own, kept in memory)."""
    hull = np.asarray(obj.vertices, dtype=np.float64)
    mass = (1.0, np.zeros(3), np.eye(3))
    keys = {kind: make_key(kind, solver="s", pose=np.eye(4)) for kind in KIND_VERSIONS}
    keys["grasps"] = grasps_key(obj, gripper, GraspParams())
    keys["placements"] = placements_key(obj, _Grasps(), gripper, None, PlacementParams())
    keys["drop-test"] = midlevel.droptest._key(hull, mass, np.eye(4)[None], 0.3, 1e-3, 1.0)
    return keys


@pytest.mark.parametrize("entry", sorted(ALGORITHM_VERSIONS))
def test_bumping_one_version_changes_the_keys_of_that_kind_only(entry, monkeypatch):
    obj, gripper = _box(), robotiq_2f85()
    before = _keys(obj, gripper)
    assert before == _keys(obj, gripper)  # keys are deterministic
    bumped = dict(ALGORITHM_VERSIONS, **{entry: ALGORITHM_VERSIONS[entry] + 1})
    monkeypatch.setattr(midlevel.cache.versions, "ALGORITHM_VERSIONS", MappingProxyType(bumped))
    assert version(entry) == ALGORITHM_VERSIONS[entry] + 1
    after = _keys(obj, gripper)
    changed = sorted(kind for kind in before if before[kind] != after[kind])
    expected = {kind for kind, e in KIND_VERSIONS.items() if e == entry}
    if entry == "drop-test":  # its verdicts, and the placements that hold them
        expected |= {"drop-test", "placements"}
    assert changed == sorted(expected)
