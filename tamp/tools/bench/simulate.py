"""Physics simulation speed: seconds per plan and the ratio to the plan's duration.

Every task of ``domains/`` named on the command line (default: packing, packing_order,
assembly, tool) is solved with motion planning (into a temporary folder, with the result
cache) and its plan simulated with :func:`tamp.checks.simulate.simulate_plan` (model building
included; the first simulation of a plan with a concave, non-box mesh includes CoACD).
A task that cannot be solved is reported on the progress stream and left out. ``--plans``
simulates given plan files instead. One row per plan with the keys ``plan``,
``actions``, ``plan_s`` (the plan's duration), ``wall_s`` (the simulation's wall-clock time),
``ratio`` (``wall_s / plan_s``: below 1 is faster than real time) and ``ok`` (every action
succeeded).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from lowlevel.errors import ReorientError
from tamp.checks.simulate import load_plan_file, simulate_plan
from tamp.core.solve import solve_task
from tamp.core.task import resolve_task
from tamp.tools.bench import progress as _progress
from tamp.tools.bench import write_rows

__all__ = ["run", "bench_plan", "TABLE_KEYS"]

#: Keys of every row, in print order.
TABLE_KEYS = ("plan", "actions", "plan_s", "wall_s", "ratio", "ok")
_DOMAINS = Path(__file__).resolve().parents[3] / "domains"


def bench_plan(path: str | Path, label: str | None = None) -> dict:
    """Simulate the plan file ``path`` once; its row (see the module docstring)."""
    plan, folder = load_plan_file(path)
    t0 = time.perf_counter()
    report = simulate_plan(plan, base_dir=folder)
    wall = time.perf_counter() - t0
    dur = report.plan_duration_s
    return {
        "plan": label or str(path),
        "actions": len(report.actions),
        "plan_s": round(dur, 3),
        "wall_s": round(wall, 3),
        "ratio": round(wall / dur, 3) if dur > 0 else None,
        "ok": report.ok,
    }


def run(args: argparse.Namespace) -> int:
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-simulate-") as tmp:
        for name in args.tasks:
            _progress(f"[simulate] solving {name} ...")
            out = Path(tmp) / name
            try:
                result = solve_task(resolve_task(str(_DOMAINS / name)), motion=True, out_dir=out)
            except ReorientError as exc:  # e.g. a goal the planners cannot take yet
                _progress(f"[simulate] {name}: not solved, no plan to simulate: {exc}")
                continue
            if result.plan_path is None:
                _progress(f"[simulate] {name}: {result.status}, no plan to simulate")
                continue
            _progress(f"[simulate] simulating {name} ...")
            rows.append(bench_plan(result.plan_path, label=name))
            _progress(f"[simulate] {name}: {rows[-1]['wall_s']:.2f} s, ratio {rows[-1]['ratio']}")
    for p in args.plans:
        _progress(f"[simulate] simulating {p} ...")
        rows.append(bench_plan(p, label=Path(p).name))
    head = f"{'plan':<24} {'actions':>7} {'plan_s':>8} {'wall_s':>8} {'ratio':>7}  ok"
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['plan'][-24:]:<24} {r['actions']:>7} {r['plan_s']:>8.2f} {r['wall_s']:>8.2f} "
            f"{r['ratio'] if r['ratio'] is not None else '-':>7}  {'yes' if r['ok'] else 'no'}"
        )
    write_rows(args.json, rows)
    return 0
