"""Test-run fixtures shared by every test folder, and the opt-in check of the test tiers
(``REORIENT_CHECK_TIERS=1``: the tests outside the slow tier that took over 2 s)."""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import pytest

from midlevel.cache import ENV_VAR
from tests.shipped import plan_shipped

#: set to ``1`` to list, after the run, the tests not marked ``slow`` that took too long
CHECK_TIERS_ENV = "REORIENT_CHECK_TIERS"
#: s, the longest a test outside the slow tier may take (setup, call and teardown together)
FAST_TIER_LIMIT_S = 2.0


class _TierCheck:
    """Adds up each test's setup, call and teardown times and reports, in the terminal summary,
    the tests outside the slow tier that took over :data:`FAST_TIER_LIMIT_S`: a module fixture's
    setup counts for the first test that takes it, as it would in ``-m "not slow"``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        if "slow" not in report.keywords:
            self.seconds[report.nodeid] += report.duration

    def pytest_terminal_summary(self, terminalreporter) -> None:
        over = sorted(
            ((s, nodeid) for nodeid, s in self.seconds.items() if s > FAST_TIER_LIMIT_S),
            reverse=True,
        )
        terminalreporter.section("test tiers")
        if not over:
            terminalreporter.write_line(
                f"every test outside the slow tier took at most {FAST_TIER_LIMIT_S:g} s"
            )
            return
        terminalreporter.write_line(
            f"{len(over)} test(s) not marked slow took over {FAST_TIER_LIMIT_S:g} s "
            "(fixture setup included): mark them @pytest.mark.slow"
        )
        for s, nodeid in over:
            terminalreporter.write_line(f"{s:7.2f}s {nodeid}")


def pytest_configure(config: pytest.Config) -> None:
    if os.environ.get(CHECK_TIERS_ENV, "") not in ("", "0"):
        config.pluginmanager.register(_TierCheck(), "reorient-tier-check")


@pytest.fixture(scope="session", autouse=True)
def _test_cache_folder(tmp_path_factory):
    """Point the result cache at a temporary folder for the whole run, so that no test reads
    or writes the user's cache: ``REORIENT_CACHE_DIR`` (also seen by subprocesses) and
    ``XDG_CACHE_HOME``, where the platformdirs default would be on Linux."""
    folder = tmp_path_factory.mktemp("reorient-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(ENV_VAR, str(folder))
        mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg-cache")))
        yield folder


@pytest.fixture(scope="session")
def shipped(tmp_path_factory):
    """name -> plan file of every shipped task and example scene (:data:`tests.shipped.SHIPPED`,
    solved once per session, motion on)."""
    made: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in made:
            made[name] = plan_shipped(name, tmp_path_factory.mktemp(name))
        return made[name]

    return get
