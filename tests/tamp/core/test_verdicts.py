"""Validation verdicts kept by plan content (:mod:`tamp.core.verdicts`)."""

from __future__ import annotations

import json

import pytest

from midlevel.cache import ResultCache
from tamp.checks.validate import validate_plan
from tamp.core import verdicts
from tamp.core.plan_io import read_plan

# the slow tier: the tests solve or replay whole plans of the shipped tasks
pytestmark = pytest.mark.slow


@pytest.fixture
def tool_plan(shipped):
    path = shipped("tool")
    return read_plan(path), path.parent


def test_a_valid_plan_keeps_its_report_and_timings_do_not_matter(tool_plan, tmp_path):
    plan, folder = tool_plan
    cache = ResultCache(tmp_path)
    first = verdicts.validate_cached(plan, folder, cache)
    assert first.ok and not first.cached
    again = dict(plan, timings={"total_s": 123.0})  # the validator does not read timings
    second = verdicts.validate_cached(again, folder, cache)
    assert second.cached and second.ok
    assert second.summary() == first.summary() == validate_plan(plan, base_dir=folder).summary()
    assert len(cache) == 1


def test_another_plan_another_folder_or_validator_code_is_replayed(
    tool_plan, tmp_path, monkeypatch
):
    plan, folder = tool_plan
    cache = ResultCache(tmp_path)
    assert not verdicts.validate_cached(plan, folder, cache).cached
    moved = json.loads(json.dumps(plan))
    q = moved["actions"][0]["keyposes"][0]["q"]
    q[0] += 1e-9  # one joint of one key pose
    assert not verdicts.validate_cached(moved, folder, cache).cached
    assert not verdicts.validate_cached(
        plan, tmp_path, cache
    ).cached  # references resolve elsewhere
    monkeypatch.setattr(verdicts, "validator_digest", lambda: "another validator")
    assert not verdicts.validate_cached(plan, folder, cache).cached


def test_an_invalid_plan_is_never_taken_from_the_cache(tool_plan, tmp_path):
    plan, folder = tool_plan
    cache = ResultCache(tmp_path)
    bad = json.loads(json.dumps(plan))
    bad["actions"][0]["keyposes"][0]["q"] = [9.0] * len(bad["actions"][0]["keyposes"][0]["q"])
    for _ in range(2):
        report = verdicts.validate_cached(bad, folder, cache)
        assert not report.ok and not report.cached and report.violations
    assert len(cache) == 0


def test_solve_validates_a_repeated_plan_from_the_cache(tmp_path):
    from tamp.core.solve import solve_task
    from tests.shipped import ROOT

    events: list[str] = []
    runs = [
        solve_task(ROOT / "domains" / "tool", cache_dir=tmp_path, on_event=events.append)
        for _ in range(2)
    ]
    assert [r.validation.cached for r in runs] == [False, True]
    assert runs[0].validation.summary() == runs[1].validation.summary()
    assert any("verdict of the same plan kept in the cache" in e for e in events)
    plain = solve_task(ROOT / "domains" / "tool", cache_dir=tmp_path, use_cache=False)
    assert not plain.validation.cached and plain.validation.ok
