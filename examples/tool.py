"""Bring the toy drill from the table into its working pose above a work piece.

.venv/bin/python examples/tool.py [OUT_DIR]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _run_task import run  # noqa: E402

if __name__ == "__main__":
    sys.exit(run("tool", sys.argv[1:]))
