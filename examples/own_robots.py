"""Plan, validate and simulate the tasks of the arms in examples/robots/ (your own robot, by
its URDF: docs/own_robot.md), and print one line per task: planning time and result.

    python examples/own_robots.py [OUT_DIR] [--only NAME]

Each arm has a reorientation (``flip.toml``: the L block turned upside down, a regrasp on the
table between) and the packing task of ``domains/packing`` in its own scene (``packing.toml``);
``ur5_urdf`` is the UR5 given by its URDF with the example gripper given by its own URDF.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "examples" / "robots"
PACKING = ROOT / "domains" / "packing"


@dataclass(frozen=True)
class Task:
    """One example task: ``robot/kind`` (``flip`` or ``packing``) and its scene file."""

    robot: str
    kind: str
    scene: Path

    @property
    def name(self) -> str:
        return f"{self.robot}/{self.kind}"


def tasks() -> list[Task]:
    """Every example task under examples/robots/, in name order."""
    out = []
    for scene in sorted(ROBOTS.glob("*/*.toml")):
        out.append(Task(scene.parent.name, scene.stem, scene))
    return out


def run(task: Task, out_dir: Path) -> dict:
    """Plan ``task`` into ``out_dir`` (the CLI's own validation on), then simulate the plan;
    the figures of one line."""
    from tamp.tools.cli import main

    folder = out_dir / task.robot / task.kind
    folder.mkdir(parents=True, exist_ok=True)
    plan = folder / "plan.json"
    if task.kind == "packing":
        argv = ["solve", "--domain", str(PACKING / "domain.pddl"), "--problem"]
        argv += [str(PACKING / "problem.pddl"), "--scene", str(task.scene), "--out", str(folder)]
        argv += ["--quiet", "--no-cache"]
    else:
        argv = ["reorient", str(task.scene), "--object", "puzzle_l", "--json", str(plan)]
        argv += ["--no-cache"]
    t0 = time.perf_counter()
    planned = main(argv) == 0 and plan.is_file()
    seconds = time.perf_counter() - t0
    simulated = planned and main(["simulate", str(plan), "--json", str(folder / "sim.json")]) == 0
    actions = len(json.loads(plan.read_text())["actions"]) if planned else 0
    return {
        "task": task.name,
        "planned": planned,
        "planning_s": seconds,
        "actions": actions,
        "simulated": simulated,
        "plan": str(plan) if planned else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/own_robots", help="output folder")
    parser.add_argument("--only", help="run only the tasks whose name contains this")
    args = parser.parse_args(argv)
    rows = [run(t, Path(args.out)) for t in tasks() if not args.only or args.only in t.name]
    print(f"{'task':<20} {'planned':<8} {'time':>7}  {'actions':>7}  simulated")
    for r in rows:
        planned = "yes" if r["planned"] else "NO"
        simulated = "yes" if r["simulated"] else "NO"
        print(
            f"{r['task']:<20} {planned:<8} {r['planning_s']:6.1f}s  {r['actions']:>7}  {simulated}"
        )
    return 0 if rows and all(r["planned"] and r["simulated"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
