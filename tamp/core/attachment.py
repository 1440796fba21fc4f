"""Semantic attachments: check a task plan geometrically, learn from failures, replan.

unified-planning's engines do not evaluate simulated effects, so the geometric checks run in a
loop of our own:

1. plan symbolically (:func:`tamp.core.symbolic.plan_symbolic`);
2. replay the plan; before each geometric action (one that adds ``(placed ?p)``: ``?p`` is
   the moved object, :attr:`GroundAction.obj <tamp.core.pddl.GroundAction.obj>`) ask the
   :class:`GeometricOracle` whether it is feasible given where the other movable objects are:
   the ones already placed at their goals, the others still at their starts;
3. on the first :class:`Infeasible`, *prove* which objects the failure depends on (see below),
   turn them into a :class:`tamp.core.learning.Nogood` ("this action fails while these objects are
   placed and those are still at their starts"), write every nogood learned so far into a copy
   of the problem (:func:`tamp.core.learning.add_nogoods` documents the encoding) and go to 1;
4. stop when every action of a plan is accepted (``"solved"``), when the planner proves that no
   plan respects what was learned (``"unsolvable"``), or when ``max_rounds`` is reached
   (``"undecided"``: not a proof).

Soundness. The oracle's ``blockers`` are a hint: the objects whose presence removed
candidates. The loop only learns what it has checked, assuming that the oracle is *monotone*
(another object present never makes an action feasible that was infeasible without it, which
holds for collision-based checks). The failure is re-checked with only the hinted objects
present; if it persists they are the nogood's objects, otherwise the loop starts from every
object present and drops, one at a time, each object without which the failure persists. A
nogood with no objects ("infeasible in every context") is therefore learned only when the
action fails with no other movable object present at all.

Oracle answers are cached within one solve: the same ground action with the same *sets* of
placed and waiting objects is never checked twice.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

from lowlevel.errors import InputError, SymbolicError
from tamp.core.learning import (
    Nogood,
    add_nogoods,
    check_learning_interface,
    geometric_actions,
    geometric_objects,
    nogood_pddl,
)
from tamp.core.pddl import GroundAction, load_problem
from tamp.core.symbolic import plan_symbolic

if TYPE_CHECKING:  # pragma: no cover
    from unified_planning.model import Problem

    from midlevel.cache import ResultCache

__all__ = [
    "AttachmentResult",
    "Feasible",
    "GeometricOracle",
    "GeometricState",
    "Infeasible",
    "LearnedFact",
    "solve_problem_with_attachments",
    "solve_with_attachments",
]


@dataclass(frozen=True)
class GeometricState:
    """Where the other movable objects are during one check.

    Attributes:
        placed: objects at their goal poses, in the order they were placed.
        waiting: objects still at their start poses (obstacles where they stand), sorted.
            A movable object in neither is absent: the attachment loop leaves objects out only
            to prove which objects a failure depends on.
    """

    placed: tuple[str, ...] = ()
    waiting: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        both = sorted(set(self.placed) & set(self.waiting))
        if both:
            raise SymbolicError(f"geometric state: {both} both placed and waiting")
        object.__setattr__(self, "placed", tuple(self.placed))
        object.__setattr__(self, "waiting", tuple(sorted(self.waiting)))

    @property
    def placed_set(self) -> frozenset[str]:
        return frozenset(self.placed)

    @property
    def present(self) -> frozenset[str]:
        """Every movable object in the world for this check (placed or waiting)."""
        return frozenset(self.placed) | frozenset(self.waiting)

    def only(self, names: Iterable[str]) -> GeometricState:
        """The same state with only ``names`` present (placement order kept)."""
        keep = set(names)
        return GeometricState(
            tuple(p for p in self.placed if p in keep), tuple(w for w in self.waiting if w in keep)
        )

    def __contains__(self, name: object) -> bool:
        return name in self.placed


@dataclass(frozen=True)
class Feasible:
    """The action is geometrically feasible; ``payload`` is the oracle's result (e.g. a plan:
    :class:`tamp.core.oracle.MidLevelOracle` answers with a
    :class:`~midlevel.regrasp_search.RegraspPlan`)."""

    payload: object = None


@dataclass(frozen=True)
class Infeasible:
    """The action is geometrically infeasible.

    Attributes:
        reason: one-line explanation.
        blockers: objects of the state (placed or waiting) whose presence removed candidates;
            empty when the oracle found the failure independent of them. A hint: the loop
            checks it before learning from it (see the module docstring).
        stage: where the check failed, e.g. ``"start"``, ``"goal"``, ``"graph"``.
    """

    reason: str
    blockers: tuple[str, ...] = ()
    stage: str = ""


@runtime_checkable
class GeometricOracle(Protocol):
    """Checks one geometric action in a geometric state."""

    def check(self, action: GroundAction, state: GeometricState) -> Feasible | Infeasible: ...


@dataclass(frozen=True)
class LearnedFact:
    """One piece of learned knowledge: readable ``text``, its ``pddl`` facts, the ``round``."""

    text: str
    pddl: str
    nogood: Nogood
    round: int


@dataclass(frozen=True)
class AttachmentResult:
    """Outcome of :func:`solve_with_attachments`.

    Attributes:
        status: ``"solved"`` (every geometric action accepted), ``"unsolvable"`` (the task
            planner found no plan that respects the proven nogoods) or ``"undecided"``
            (``max_rounds`` reached; not a proof).
        plan: the geometric actions of the accepted plan, in order (empty when unsolvable).
        results: the oracle's :class:`Feasible` answer for each action of ``plan``.
        learned: what was learned, in order.
        rounds: symbolic planning calls made.
        symbolic_time_s: total time in the task planner, seconds.
        oracle_time_s: total time in the oracle, seconds.
        oracle_calls: oracle calls made (cache hits excluded), proofs included.
        symbolic_plan: the accepted plan with its bookkeeping actions (empty when unsolvable).
        stop_reason: ``"accepted"``, ``"no-plan"`` or ``"max-rounds"``.
        report: a human-readable summary (a proof-of-failure when unsolvable).
        problem: the problem with every learned nogood written in (what ``symbolic_plan``
            solves), or None when nothing was planned.
    """

    status: Literal["solved", "unsolvable", "undecided"]
    plan: tuple[GroundAction, ...]
    results: tuple[Feasible, ...]
    learned: tuple[LearnedFact, ...]
    rounds: int
    symbolic_time_s: float
    oracle_time_s: float
    oracle_calls: int
    symbolic_plan: tuple[GroundAction, ...] = field(default=())
    stop_reason: str = ""
    report: str = ""
    problem: Problem | None = field(default=None, repr=False, compare=False)

    @property
    def payloads(self) -> tuple[object, ...]:
        """The oracle payload of each action of ``plan``."""
        return tuple(r.payload for r in self.results)

    @property
    def learned_text(self) -> tuple[str, ...]:
        return tuple(f.text for f in self.learned)

    @property
    def learned_pddl(self) -> tuple[str, ...]:
        return tuple(f.pddl for f in self.learned)


def solve_with_attachments(
    domain_path: str | Path,
    problem_path: str | Path,
    oracle: GeometricOracle,
    max_rounds: int = 20,
    engine: str = "fast-downward",
    fallback: str | None = "pyperplan",
    timeout: float | None = 60.0,
    on_event: Callable[[str], None] | None = None,
) -> AttachmentResult:
    """Plan, check every geometric action with ``oracle``, learn from failures, replan.

    Args:
        domain_path, problem_path: PDDL files (see :func:`tamp.core.pddl.load_problem`).
        oracle: the geometric check of each action.
        max_rounds: at most this many symbolic planning calls (>= 1).
        engine, fallback, timeout: task planner choice (see :func:`tamp.core.symbolic.plan_symbolic`).
        on_event: called with one line of progress text at each step, or None.

    Raises:
        InputError: a file is missing, ``max_rounds`` < 1, or an engine is not installed.
        SymbolicError: a PDDL error, a domain without the learning interface, a planner
            failure, or an oracle answer that breaks the protocol.
    """
    problem = load_problem(domain_path, problem_path)
    return solve_problem_with_attachments(
        problem,
        oracle,
        max_rounds=max_rounds,
        engine=engine,
        fallback=fallback,
        timeout=timeout,
        on_event=on_event,
    )


def solve_problem_with_attachments(
    problem: Problem,
    oracle: GeometricOracle,
    max_rounds: int = 20,
    engine: str = "fast-downward",
    fallback: str | None = "pyperplan",
    timeout: float | None = 60.0,
    on_event: Callable[[str], None] | None = None,
    result_cache: ResultCache | None = None,
) -> AttachmentResult:
    """:func:`solve_with_attachments` on an already loaded unified-planning ``problem``;
    ``result_cache`` (a :class:`~midlevel.cache.ResultCache`, or None) keeps the task plans
    (:func:`tamp.core.symbolic.plan_symbolic`)."""
    if int(max_rounds) != max_rounds or max_rounds < 1:
        raise InputError(f"max_rounds must be a positive integer, got {max_rounds!r}")
    if not callable(getattr(oracle, "check", None)):
        raise InputError(f"oracle {oracle!r} has no check(action, state) method")
    check_learning_interface(problem)
    loop = _Loop(problem, oracle, on_event)
    for rnd in range(1, int(max_rounds) + 1):
        loop.current = add_nogoods(problem, loop.nogoods) if loop.nogoods else problem
        loop.emit(f"round {rnd}: task planning ({len(loop.nogoods)} learned facts)")
        sym = plan_symbolic(
            loop.current, engine=engine, fallback=fallback, timeout=timeout, cache=result_cache
        )
        loop.symbolic_time += sym.time_s
        if sym.actions is None:
            kind = "proved" if sym.proven_unsolvable else "found"
            loop.emit(f"round {rnd}: {sym.engine} {kind} no plan ({sym.time_s:.2f} s)")
            return loop.finish("unsolvable", "no-plan", rnd, used=f"{sym.engine}:{sym.status}")
        geo_plan = [
            GroundAction(a.name, a.args, loop.geometric[a.name])
            for a in sym.actions
            if a.name in loop.geometric
        ]
        loop.emit(
            f"round {rnd}: {sym.engine} plan in {sym.time_s:.2f} s: "
            + " ".join(str(a) for a in geo_plan)
        )
        results, failure = loop.check_plan(geo_plan)
        if failure is None:
            used = f"{sym.engine}:{sym.status}"
            return loop.finish("solved", "accepted", rnd, geo_plan, results, sym.actions, used)
        loop.learn(failure, rnd)
    return loop.finish("undecided", "max-rounds", int(max_rounds))


class _Loop:
    """The state of one run of the attachment loop: what was learned, the oracle's answers
    by action and state, and the time spent in each tier."""

    def __init__(
        self, problem: Problem, oracle: GeometricOracle, on_event: Callable[[str], None] | None
    ):
        self.problem = problem
        self.current = problem
        self.oracle = oracle
        self.emit = on_event if on_event is not None else (lambda _msg: None)
        self.geometric = geometric_actions(problem)  # name -> index of the moved parameter
        self.movable = geometric_objects(problem)
        self.nogoods: list[Nogood] = []
        self.learned: list[LearnedFact] = []
        self.answers: dict[tuple, Feasible | Infeasible] = {}
        self.symbolic_time = 0.0
        self.oracle_time = 0.0
        self.calls = 0

    def finish(self, status, stop_reason, rounds, plan=(), results=(), symbolic_plan=(), used=""):
        report = _report(self.problem.name, status, stop_reason, rounds, plan, self.learned, used)
        self.emit(report.splitlines()[0])
        return AttachmentResult(
            status=status,
            plan=tuple(plan),
            results=tuple(results),
            learned=tuple(self.learned),
            rounds=rounds,
            symbolic_time_s=self.symbolic_time,
            oracle_time_s=self.oracle_time,
            oracle_calls=self.calls,
            symbolic_plan=tuple(symbolic_plan),
            stop_reason=stop_reason,
            report=report,
            problem=self.current,
        )

    def ask(self, action: GroundAction, state: GeometricState) -> tuple[Feasible | Infeasible, str]:
        """The oracle's answer for ``action`` in ``state`` (asked once per action and state)
        and a tag for the progress line.

        Raises:
            SymbolicError: the oracle answered something else, or named a blocker that is
                not present.
        """
        key = (action, frozenset(state.placed), frozenset(state.waiting))
        answer = self.answers.get(key)
        if answer is not None:
            return answer, "(cached)"
        start = time.perf_counter()
        answer = self.oracle.check(action, state)
        elapsed = time.perf_counter() - start
        self.oracle_time += elapsed
        self.calls += 1
        if not isinstance(answer, Feasible | Infeasible):
            raise SymbolicError(
                f"oracle returned {type(answer).__name__} for {action}; "
                "expected Feasible or Infeasible"
            )
        if isinstance(answer, Infeasible):
            stray = sorted(set(answer.blockers) - state.present)
            if stray:
                raise SymbolicError(
                    f"oracle named blockers {stray} for {action}, but only "
                    f"{sorted(state.present) or 'nothing'} is present"
                )
        self.answers[key] = answer
        return answer, f"({elapsed:.2f} s)"

    def check_plan(self, geo_plan: list[GroundAction]) -> tuple[list[Feasible], Nogood | None]:
        """Check the task plan's geometric actions in order; the answers of the feasible
        prefix and the proven nogood of the first infeasible action (None: all feasible)."""
        placed: list[str] = []
        results: list[Feasible] = []
        for action in geo_plan:
            moved = action.obj
            waiting = [o for o in self.movable if o != moved and o not in placed]
            state = GeometricState(tuple(placed), tuple(waiting))
            answer, tag = self.ask(action, state)
            where = ", ".join(placed) if placed else "nothing"
            if isinstance(answer, Feasible):
                self.emit(f"  check {action} with {where} placed: feasible {tag}")
                results.append(answer)
                placed.append(moved)
                continue
            self.emit(f"  check {action} with {where} placed: infeasible {tag}: {answer.reason}")
            return results, self.prove(action, state, answer)
        return results, None

    def prove(self, action: GroundAction, state: GeometricState, answer: Infeasible) -> Nogood:
        """The nogood of a failure, checked with only its objects present (module docstring)."""
        present = state.present
        core, why = present, answer
        hint = frozenset(answer.blockers)
        if hint != present:
            sub = state.only(hint)
            again, tag = self.ask(action, sub)
            self.emit(f"  prove {action} with {_where(sub)}: {_verdict(again)} {tag}")
            if isinstance(again, Infeasible):
                core, why = hint, again
        if core != hint or len(core) > 1:
            for name in sorted(core):
                sub = state.only(core - {name})
                again, tag = self.ask(action, sub)
                self.emit(f"  prove {action} without {name}: {_verdict(again)} {tag}")
                if isinstance(again, Infeasible):
                    core, why = core - {name}, again
        return Nogood(
            action,
            tuple(sorted(core & state.placed_set)),
            why.reason,
            why.stage,
            unmoved=tuple(sorted(core - state.placed_set)),
        )

    def learn(self, failure: Nogood, rnd: int) -> None:
        """Add ``failure`` to the learned facts.

        Raises:
            SymbolicError: the task planner repeated a choice already ruled out.
        """
        if any(
            n.obj == failure.obj and n.blockers == failure.blockers and n.unmoved == failure.unmoved
            for n in self.nogoods
        ):
            raise SymbolicError(
                f"task planner repeated a choice already ruled out: {failure.describe()}"
            )
        self.nogoods.append(failure)
        fact = LearnedFact(
            failure.describe(), nogood_pddl(failure, len(self.nogoods)), failure, rnd
        )
        self.learned.append(fact)
        self.emit(f"  learned: {fact.text} -> {fact.pddl}")


def _where(state: GeometricState) -> str:
    parts = []
    if state.placed:
        parts.append(f"{', '.join(state.placed)} placed")
    if state.waiting:
        parts.append(f"{', '.join(state.waiting)} at the start")
    return "only " + " and ".join(parts) if parts else "no other movable object"


def _verdict(answer: Feasible | Infeasible) -> str:
    return "feasible" if isinstance(answer, Feasible) else "still infeasible"


def _report(
    name: str,
    status: str,
    stop_reason: str,
    rounds: int,
    plan: tuple[GroundAction, ...] | list[GroundAction],
    learned: list[LearnedFact],
    used: str,
) -> str:
    lines = []
    if status == "solved":
        lines.append(
            f"problem {name}: solved in {rounds} round(s); every action is geometrically feasible"
        )
        lines.append("plan: " + (" ".join(str(a) for a in plan) if plan else "(empty)"))
    elif stop_reason == "no-plan":
        engine, _, code = used.partition(":")
        how = "proved that no plan exists" if code == "UNSOLVABLE_PROVEN" else "found no plan"
        lines.append(
            f"problem {name}: unsolvable -- after {rounds} round(s) the task planner "
            f"({engine}) {how} that respects what the geometric checks showed"
        )
    else:
        lines.append(
            f"problem {name}: undecided -- max_rounds={rounds} reached and every plan so far "
            "failed a geometric check (not a proof that no plan exists)"
        )
    if learned:
        lines.append(f"learned ({len(learned)}):")
        for i, fact in enumerate(learned, start=1):
            lines.append(f"  {i}. round {fact.round}: {fact.text}")
            lines.append(f"     pddl: {fact.pddl}")
    else:
        lines.append("learned: nothing")
    return "\n".join(lines)
