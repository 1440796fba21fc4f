"""Test-run fixtures shared by every test folder."""

from __future__ import annotations

import pytest

from midlevel.cache import ENV_VAR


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
