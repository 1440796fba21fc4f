"""Packing where the first order the task planner tries is geometrically impossible: the
attachment loop learns which block blocks which and replans.

    .venv/bin/python examples/order_matters.py [OUT_DIR]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _run_task import run  # noqa: E402

if __name__ == "__main__":
    sys.exit(run("packing_order", sys.argv[1:]))
