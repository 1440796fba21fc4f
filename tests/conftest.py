"""Test-run fixtures shared by every test folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from midlevel.cache import ENV_VAR
from tests.shipped import plan_shipped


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
