"""Assemble three interlocking blocks: the structure fixes the order, each block is placed along its assembly direction.

.venv/bin/python examples/assembly.py [OUT_DIR]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _run_task import run  # noqa: E402

if __name__ == "__main__":
    sys.exit(run("assembly", sys.argv[1:]))
