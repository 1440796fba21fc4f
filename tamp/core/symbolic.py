"""Task planning: a unified-planning engine (Fast Downward, falling back to pyperplan) on a
PDDL problem (:func:`plan_symbolic`, answers optionally cached under the problem's PDDL), and
unified-planning's validator on a plan (:func:`task_plan_is_valid`)."""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from unified_planning.engines import PlanGenerationResultStatus as Status
from unified_planning.engines import ValidationResultStatus
from unified_planning.plans import ActionInstance, SequentialPlan
from unified_planning.shortcuts import OneshotPlanner, PlanValidator

from lowlevel.errors import InputError, SymbolicError
from midlevel.cache import make_key
from tamp.core.pddl import GroundAction, problem_pddl

if TYPE_CHECKING:  # pragma: no cover
    from unified_planning.model import Problem

    from midlevel.cache import ResultCache

__all__ = [
    "SymbolicPlan",
    "plan_symbolic",
    "solve_symbolic",
    "task_plan_is_valid",
]


@dataclass(frozen=True)
class SymbolicPlan:
    """Outcome of one task-planning call.

    Attributes:
        actions: the plan (all actions, bookkeeping included), or None when no plan exists.
        engine: the engine that produced the answer.
        status: unified-planning result status name, e.g. ``"SOLVED_SATISFICING"``,
            ``"UNSOLVABLE_PROVEN"``.
        time_s: wall-clock time of the call, seconds.
    """

    actions: tuple[GroundAction, ...] | None
    engine: str
    status: str
    time_s: float

    @property
    def proven_unsolvable(self) -> bool:
        return self.status == "UNSOLVABLE_PROVEN"


def _to_ground(action_instance) -> GroundAction:
    args = tuple(p.object().name for p in action_instance.actual_parameters)
    return GroundAction(action_instance.action.name, args)


def plan_symbolic(
    problem: Problem,
    engine: str = "fast-downward",
    fallback: str | None = "pyperplan",
    timeout: float | None = 60.0,
    cache: ResultCache | None = None,
) -> SymbolicPlan:
    """Run a task planner on ``problem``; fall back to ``fallback`` if ``engine`` gives no answer.

    An answer is a plan or a report that no plan exists. Errors, timeouts and unsupported
    problems of ``engine`` hand over to ``fallback``. With a
    :class:`~midlevel.cache.ResultCache` ``cache``, answers are kept under a key of the
    problem's PDDL (as :func:`~tamp.core.pddl.problem_pddl` writes it, learned facts included), the engines
    and the version of kind ``"symbolic"`` (:data:`midlevel.cache.ALGORITHM_VERSIONS`), and
    read back (the engines are deterministic); the ``time_s`` of an answer read back is the
    time it took to read it.

    Args:
        problem: a unified-planning problem (e.g. from :func:`~tamp.core.pddl.load_problem`).
        engine: unified-planning engine name (``"fast-downward"``, ``"pyperplan"``, ...).
        fallback: second engine, or None.
        timeout: seconds per engine call (pyperplan cannot be interrupted and ignores it).
        cache: a result cache, or None.

    Raises:
        InputError: an engine name is not installed.
        SymbolicError: no engine gave an answer.
    """
    if cache is None:
        return _plan_symbolic(problem, engine, fallback, timeout)

    start = time.perf_counter()
    key = make_key(
        "symbolic", pddl=list(problem_pddl(problem)), engine=engine, fallback=fallback,
    )  # fmt: skip
    arrays = cache.get(key)
    if arrays is not None:
        try:
            actions = None
            if bool(arrays["has_plan"]):
                actions = tuple(
                    GroundAction(str(n), tuple(str(a).split()))
                    for n, a in zip(arrays["names"], arrays["args"], strict=True)
                )
            engine_used, status = (str(x) for x in arrays["answer"])
            return SymbolicPlan(actions, engine_used, status, time.perf_counter() - start)
        except (KeyError, ValueError):
            pass  # an entry of another layout: plan again and replace it
    result = _plan_symbolic(problem, engine, fallback, timeout)
    acts = result.actions or ()
    cache.put(
        key,
        {
            "has_plan": np.array(result.actions is not None),
            "names": np.array([a.name for a in acts], dtype=str),
            "args": np.array([" ".join(a.args) for a in acts], dtype=str),
            "answer": np.array([result.engine, result.status], dtype=str),
        },
        kind="symbolic",
    )
    return result


@contextlib.contextmanager
def _private_working_directory():
    """Run the block in a new temporary folder as the working directory, then go back.

    Fast Downward's driver writes its translation (``output.sas``) into the working directory;
    two solves started from one folder at once (a batch, a service, two shells) would read each
    other's and answer wrongly (e.g. "unsolvable"). The working directory is the process's, so
    this assumes one task planner call at a time per process (as every caller here makes)."""

    back = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="tamp-planner-") as folder:
        os.chdir(folder)
        try:
            yield
        finally:
            os.chdir(back)


def _plan_symbolic(problem, engine, fallback, timeout) -> SymbolicPlan:

    env = problem.environment
    env.credits_stream = None
    installed = set(env.factory.engines)
    names = [engine] + ([fallback] if fallback and fallback != engine else [])
    for name in names:
        if name not in installed:
            raise InputError(
                f"planner engine {name!r} is not installed (available: {', '.join(sorted(installed))})"
            )
    solved = {Status.SOLVED_SATISFICING, Status.SOLVED_OPTIMALLY}
    unsolvable = {Status.UNSOLVABLE_PROVEN, Status.UNSOLVABLE_INCOMPLETELY}
    failures = []
    for name in names:
        if not env.factory.engine(name).supports(problem.kind):
            failures.append(f"{name}: does not support this problem kind")
            continue
        start = time.perf_counter()
        try:
            with (
                _private_working_directory(),
                OneshotPlanner(name=name, problem_kind=problem.kind) as planner,
            ):
                kwargs = {"timeout": timeout} if timeout is not None and name != "pyperplan" else {}
                result = planner.solve(problem, **kwargs)
        except Exception as exc:  # engine crash, unsupported kind, ...
            failures.append(
                f"{name}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            )
            continue
        elapsed = time.perf_counter() - start
        if result.status in solved and result.plan is not None:
            actions = tuple(_to_ground(a) for a in result.plan.actions)
            return SymbolicPlan(actions, name, result.status.name, elapsed)
        if result.status in unsolvable:
            return SymbolicPlan(None, name, result.status.name, elapsed)
        failures.append(f"{name}: {result.status.name}")
    raise SymbolicError(
        f"no task planner answered for problem {problem.name}: {'; '.join(failures)}"
    )


def solve_symbolic(
    problem: Problem,
    engine: str = "fast-downward",
    fallback: str | None = "pyperplan",
    timeout: float | None = 60.0,
) -> list[GroundAction] | None:
    """The plan of ``problem`` as ground actions, or None when it has no plan.

    See :func:`plan_symbolic` for the arguments and errors.
    """
    result = plan_symbolic(problem, engine=engine, fallback=fallback, timeout=timeout)
    return None if result.actions is None else list(result.actions)


def task_plan_is_valid(problem: Problem, actions: Sequence[GroundAction]) -> bool:
    """True when ``actions`` is a valid plan of ``problem`` (unified-planning's validator).

    Raises:
        SymbolicError: an action or object name does not exist in ``problem``.
    """

    instances = []
    for act in actions:
        if not problem.has_action(act.name):
            raise SymbolicError(f"plan action {act} does not exist in problem {problem.name}")
        missing = [a for a in act.args if not problem.has_object(a)]
        if missing:
            raise SymbolicError(f"plan action {act} names unknown objects {', '.join(missing)}")
        objs = [problem.object(a) for a in act.args]
        instances.append(ActionInstance(problem.action(act.name), objs))
    plan = SequentialPlan(instances, problem.environment)
    with PlanValidator(problem_kind=problem.kind, plan_kind=plan.kind) as validator:
        result = validator.validate(problem, plan)
    return result.status == ValidationResultStatus.VALID
