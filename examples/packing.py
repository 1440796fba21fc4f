"""Pack three puzzle blocks into a box: the task planner picks the order, the mid-level plans each block's regrasps with the blocks already packed as obstacles, OMPL plans the motions.

.venv/bin/python examples/packing.py [OUT_DIR]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _run_task import run  # noqa: E402

if __name__ == "__main__":
    sys.exit(run("packing", sys.argv[1:]))
