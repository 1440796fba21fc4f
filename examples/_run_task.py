"""Shared helper of the task examples: solve a shipped problem folder with all three tiers."""

from __future__ import annotations

import sys
from pathlib import Path

DOMAINS = Path(__file__).resolve().parents[1] / "domains"


def run(task: str, argv: list[str] | None = None) -> int:
    """Solve ``domains/<task>``, print what each tier did, write ``out/<task>/plan.json``."""
    from tamp.core.solve import solve_task

    out = Path(argv[0]) if argv else Path("out") / task
    result = solve_task(DOMAINS / task, out_dir=out, on_event=lambda line: print("  " + line))
    print(f"\n{task}: {result.status} in {result.rounds} round(s)")
    for fact in result.learned:
        print(f"  learned: {fact.text}")
    for action in result.actions:
        print(f"  {action.action}: {action.regrasps} regrasp(s)")
    if result.validation is not None:
        print(f"  validation: {result.validation.summary().splitlines()[0]}")
    return 0 if result.ok else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run(sys.argv[1], sys.argv[2:]))
