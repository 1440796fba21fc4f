"""Start-up: the commands that need no planning import none of the heavy libraries.

Each case runs in a fresh interpreter (the test process has imported everything already).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

# the slow tier: each test starts a Python that imports the CLI (about 2 s)
pytestmark = pytest.mark.slow

HEAVY = (
    "trimesh", "unified_planning", "matplotlib", "pinocchio", "scipy", "fcl", "ompl",
    "mujoco", "manifold3d", "networkx", "coacd", "fastapi", "uvicorn", "httpx", "ray",
)  # fmt: skip

_PROBE = """
import sys
from tamp.tools.cli import main
try:
    status = main({argv!r})
except SystemExit as exc:
    status = exc.code
print("loaded:" + ",".join(m for m in {heavy!r} if m in sys.modules))
sys.exit(status or 0)
"""


@pytest.mark.parametrize("argv", [["--help"], ["objects"], ["solve", "--help"]])
def test_command_imports_no_heavy_library(argv):
    code = _PROBE.format(argv=argv, heavy=HEAVY)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    marks = [line for line in out.stdout.splitlines() if line.startswith("loaded:")]
    assert marks == ["loaded:"], f"tamp {' '.join(argv)} imported {marks}"
