"""``tamp solve FOLDER``: task planning, regrasp planning, motion planning and validation.

``FOLDER`` holds ``domain.pddl``, ``problem.pddl`` and ``scene.toml``; ``--domain``,
``--problem`` and ``--scene`` name the three files instead. The plan goes to
``OUT/plan.json`` (default ``./out/<task>``). Progress lines go to stderr (``--quiet`` silences
them); ``--json`` prints a machine-readable summary on stdout. ``--server URL`` sends the
task's files inline to a running planning service (``tamp serve``) instead of planning here;
the output, the written plan and the exit status are the same (``--png`` and ``--view`` need
the local planners; the cache is the service's).

Exit status: 0 solved and valid, 1 unsolvable (proven; the report is printed), undecided
(``--max-rounds`` reached; the report says so) or an invalid plan (the validator's violations
are printed) or, with ``--simulate``, a plan that fails in the physics engine (its failures are
printed), 2 an error (``error (<tier>): ...``).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from tamp.core.solve import TaskResult

__all__ = ["register", "text_summary"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solve",
        help="solve a task: PDDL task planning, regrasp planning, motion planning, validation",
        description="Solve a task folder (domain.pddl, problem.pddl, scene.toml) with the three "
        "tiers; learn from geometric failures and replan; write and validate the plan.",
    )
    p.add_argument(
        "folder", nargs="?", help="task folder with domain.pddl, problem.pddl, scene.toml"
    )
    p.add_argument("--domain", metavar="D", help="PDDL domain file (instead of FOLDER)")
    p.add_argument("--problem", metavar="P", help="PDDL problem file (instead of FOLDER)")
    p.add_argument("--scene", metavar="S", help="scene TOML file (instead of FOLDER)")
    p.add_argument("--out", metavar="DIR", help="output folder (default ./out/<task>)")
    p.add_argument(
        "--png", action="store_true",
        help="draw each action's key poses and regrasp graph into the output folder",
    )  # fmt: skip
    p.add_argument(
        "--view", action="store_true",
        help="open the 3-D viewer on the plan (served on localhost until Ctrl-C; tamp view)",
    )  # fmt: skip
    p.add_argument("--no-motion", action="store_true", help="skip motion planning (key poses only)")
    p.add_argument(
        "--simulate", action="store_true",
        help="also execute the written plan in the physics engine (tamp simulate)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="motion planner seed")
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.add_argument(
        "--max-rounds", type=int, default=20, metavar="N", help="task-planning rounds at most"
    )
    p.add_argument(
        "--server", metavar="URL",
        help="solve on a running planning service (tamp serve) instead: the task files are "
        "sent inline, the plan written to --out",
    )  # fmt: skip
    p.set_defaults(action="tamp.tools.commands.run.solve:run")


def text_summary(result: TaskResult) -> str:
    """The text ``tamp solve`` prints for a solved task (a :class:`~tamp.core.solve.TaskResult`;
    also the planning service's answer text)."""
    t = result.timings
    lines = [
        f"{result.task}: solved in {result.rounds} round(s), "
        f"{len(result.learned)} learned fact(s), total {t['total_s']:.1f} s "
        f"(symbolic {t['symbolic_s']:.1f} s, mid-level {t['midlevel_s']:.1f} s, "
        f"motion {t['motion_s']:.1f} s, validation {t['validation_s']:.1f} s)"
    ]
    for a in result.actions:
        lines.append(
            f"  {a.action}: {a.regrasps} regrasp(s), {len(a.plan.keyposes)} key poses, "
            f"path {a.path_text}"
        )
    for f in result.learned:
        lines.append(f"  learned (round {f.round}): {f.pddl}")
    if result.validation is not None:
        lines.append(f"validation: {result.validation.summary().splitlines()[0]}")
    if result.plan_path is not None:
        lines.append(f"wrote {result.plan_path}")
    return "\n".join(lines)
