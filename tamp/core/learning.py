"""Learned knowledge of the symbolic tier: the *learning interface* every domain contains
(documented at the top of every shipped domain file) and the nogoods written into a problem.

* ``(at-start ?x)`` -- ``?x`` has not been moved; ``(placed ?x)`` -- ``?x`` is at its goal pose.
  A *geometric* action is one that adds ``(placed ?p)`` for one of its parameters ``?p`` (the
  moved object; the shipped domains' first); the other actions (``satisfy``, ``defer``,
  ``release``, ``unblock``) are bookkeeping for the planner only.

A domain of one's own need not carry the interface: :mod:`tamp.core.compile` adds it to a plain
domain from a declaration of its geometric actions (``geometry.toml``).
* ``(after ?x ?y)`` -- ``?x`` may only be placed once ``?y`` is; ``(waiting ?x ?n)`` counts the
  unmet conditions of ``?x`` on the chain ``(next c0 c1) (next c1 c2) ...``; a geometric action
  needs ``(waiting ?p c0)``.
* ``(nogood-for ?g ?o)``, ``(nogood-blocker ?g ?b)``, ``(nogood-unmoved ?g ?u)``,
  ``(nogood-open ?g)``, ``(deferred ?g ?b)`` -- a learned nogood and how it was resolved.

A :class:`Nogood` says "the geometric action ``a(o, ...)`` is infeasible while every object of
``blockers`` is placed and every object of ``unmoved`` is still at its start" (whatever the other
objects do: the attachment loop proves it with only those objects present). :func:`add_nogoods`
writes nogoods into a *copy* of a problem (the domain never changes):

* one placed blocker ``b``: ``(after b o)`` -- ``b`` may only be placed after ``o``. Exact,
  because nothing is ever un-placed: "``o`` not after ``b``" is "``b`` not before ``o``".
* one unmoved blocker ``u``: ``(after o u)`` -- ``o`` may only be placed once ``u`` is (moved
  out of the way). Exact for the same reason.
* several blockers: a fresh object ``learned_nogood_<i> - nogood`` with ``(nogood-for g o)``,
  ``(nogood-blocker g b)`` for every placed blocker, ``(nogood-unmoved g u)`` for every
  unmoved one and ``(nogood-open g)``; ``o`` waits on it, and the planner resolves it either
  with ``(defer g o b ...)`` for a placed blocker ``b`` that is still at its start, which makes
  ``b`` wait (``(deferred g b)``) until ``(release g o b ...)`` after ``o`` is placed, or with
  ``(unblock g o u ...)`` once an unmoved blocker ``u`` is placed. Exact: ``o`` is placed while
  at least one blocker is not placed or at least one unmoved blocker has moved.
* no blocker at all (infeasible with no other movable object present, hence in every
  context): the same nogood object without blockers; it can never be resolved, so ``o`` can
  never be placed.

The ``(waiting ?x ?n)`` counts are recomputed and the counter chain is extended as needed.
Learned knowledge is keyed on the moved object (the parameter ``?p``). In these domains every
object has exactly one geometric ground action (one goal pose), so this loses nothing.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from unified_planning.model import Object

from lowlevel.errors import SymbolicError
from tamp.core.pddl import GroundAction

if TYPE_CHECKING:  # pragma: no cover
    from unified_planning.model import Problem

__all__ = [
    "ARM_TYPE",
    "INTERFACE_PREDICATES",
    "Nogood",
    "add_nogoods",
    "arm_objects",
    "check_learning_interface",
    "geometric_action_names",
    "geometric_actions",
    "geometric_objects",
    "nogood_pddl",
]

#: Predicates every domain must declare for learned knowledge (name -> arity).
INTERFACE_PREDICATES = {
    "at-start": 1,
    "placed": 1,
    "after": 2,
    "waiting": 2,
    "next": 2,
    "nogood-for": 2,
    "nogood-blocker": 2,
    "nogood-unmoved": 2,
    "nogood-open": 1,
    "deferred": 2,
}
_ZERO_COUNT = "c0"
_NOGOOD_PREFIX = "learned_nogood_"


@dataclass(frozen=True)
class Nogood:
    """Learned knowledge: ``action`` is infeasible while all ``blockers`` are placed and all
    ``unmoved`` objects are still at their starts.

    Attributes:
        action: the rejected geometric action; its :attr:`~GroundAction.obj` is the moved
            object.
        blockers: objects whose presence at their goals made it infeasible (sorted, unique).
        unmoved: objects whose presence at their start poses made it infeasible (sorted,
            unique). Both empty means infeasible in every context.
        reason: the mid-level's explanation, for reports.
        stage: where the mid-level failed (e.g. ``"start"``, ``"goal"``, ``"graph"``).
    """

    action: GroundAction
    blockers: tuple[str, ...] = ()
    reason: str = ""
    stage: str = ""
    unmoved: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.action.args:
            raise SymbolicError(f"nogood for {self.action}: the action has no moved object")
        blockers = tuple(sorted(set(self.blockers)))
        unmoved = tuple(sorted(set(self.unmoved)))
        if self.obj in blockers or self.obj in unmoved:
            raise SymbolicError(f"nogood for {self.action}: {self.obj} cannot block itself")
        both = sorted(set(blockers) & set(unmoved))
        if both:
            raise SymbolicError(
                f"nogood for {self.action}: {', '.join(both)} cannot be placed and unmoved at once"
            )
        object.__setattr__(self, "blockers", blockers)
        object.__setattr__(self, "unmoved", unmoved)

    @property
    def obj(self) -> str:
        """The moved object (:attr:`GroundAction.obj` of the action)."""
        return self.action.obj

    @property
    def unconditional(self) -> bool:
        """Infeasible in every context (no blocker of either kind)."""
        return not self.blockers and not self.unmoved

    def describe(self) -> str:
        """One readable line, e.g. ``(pack a s1) is infeasible once b is placed [goal: ...]``."""
        parts = []
        if len(self.blockers) == 1:
            parts.append(f"{self.blockers[0]} is placed")
        elif self.blockers:
            parts.append(f"all of {', '.join(self.blockers)} are placed")
        if len(self.unmoved) == 1:
            parts.append(f"{self.unmoved[0]} is still at its start")
        elif self.unmoved:
            parts.append(f"all of {', '.join(self.unmoved)} are still at their starts")
        if not parts:
            text = f"{self.action} is infeasible in every context"
        elif not self.blockers and len(self.unmoved) == 1:
            text = f"{self.action} is infeasible while {parts[0]} (move {self.unmoved[0]} first)"
        elif not self.unmoved:
            text = f"{self.action} is infeasible once {parts[0]}"
        else:
            text = f"{self.action} is infeasible while {' and '.join(parts)}"
        detail = ": ".join(s for s in (self.stage, self.reason) if s)
        return f"{text} [{detail}]" if detail else text


def geometric_actions(problem: Problem) -> dict[str, int]:
    """Geometric action name -> index of its moved parameter: the actions that add
    ``(placed ?p)`` for one of their parameters ``?p`` (the first such effect counts)."""
    found: dict[str, int] = {}
    for action in problem.actions:
        params = list(action.parameters)
        for eff in action.effects:
            fl = eff.fluent
            if (
                fl.is_fluent_exp()
                and fl.fluent().name == "placed"
                and eff.value.is_true()
                and fl.arg(0).is_parameter_exp()
                and fl.arg(0).parameter() in params
            ):
                found.setdefault(action.name, params.index(fl.arg(0).parameter()))
    return found


#: The PDDL type of objects naming arms (a scene of several arms: ``[[robots]]`` entries' ``arm``
#: names); a task that names one must find it in the scene.
ARM_TYPE = "arm"


def arm_objects(problem: Problem) -> tuple[str, ...]:
    """The problem's objects of type :data:`ARM_TYPE`, sorted (empty without that type)."""
    types = [t for t in problem.user_types if str(t) == ARM_TYPE]
    if not types:
        return ()
    return tuple(sorted(o.name for o in problem.objects(types[0])))


def geometric_action_names(problem: Problem) -> frozenset[str]:
    """Actions that add ``(placed ?p)`` for one of their parameters ``?p``."""
    return frozenset(geometric_actions(problem))


def geometric_objects(problem: Problem) -> tuple[str, ...]:
    """Objects that geometric actions move (those of the type of ``(placed ?x)``), sorted."""
    check_learning_interface(problem)
    placed_type = problem.fluent("placed").signature[0].type
    return tuple(sorted(o.name for o in problem.objects(placed_type)))


def check_learning_interface(problem: Problem) -> None:
    """Raise SymbolicError unless ``problem``'s domain has the learning interface."""
    missing = [
        f"({name} ...)/{arity}"
        for name, arity in INTERFACE_PREDICATES.items()
        if not problem.has_fluent(name) or problem.fluent(name).arity != arity
    ]
    for type_name in ("count", "nogood"):
        if not problem.has_type(type_name):
            missing.append(f"type {type_name}")
    if not problem.has_object(_ZERO_COUNT):
        missing.append(f"constant {_ZERO_COUNT} - count")
    if not geometric_action_names(problem):
        missing.append("an action adding (placed ?p) for one of its parameters")
    if missing:
        raise SymbolicError(
            f"domain of problem {problem.name} lacks the learning interface: {', '.join(missing)} "
            "(a plain domain declares its geometric actions in geometry.toml beside it instead: "
            "docs/own_task.md)"
        )
    _check_initial_state(problem)


def _check_initial_state(problem: Problem) -> None:
    """SymbolicError naming the first fact of the learning interface missing from ``:init``.

    Every movable object (of the type of ``(placed ?x)``) needs exactly one ``(waiting ?x ?n)``
    fact with ``?n`` on the ``(next ...)`` chain from ``c0``, and ``(at-start ?x)`` unless it is
    already ``(placed ?x)``.
    """
    placed_type = problem.fluent("placed").signature[0].type
    movable = sorted(o.name for o in problem.objects(placed_type))
    chain = set(_counter_chain(problem))
    waiting: dict[str, list[str]] = {}
    true_unary: dict[str, set[str]] = {"at-start": set(), "placed": set()}
    for fluent_exp, value in problem.explicit_initial_values.items():
        if not value.is_true():
            continue
        name = fluent_exp.fluent().name
        if name == "waiting":
            x, n = (arg.object().name for arg in fluent_exp.args)
            waiting.setdefault(x, []).append(n)
        elif name in true_unary:
            true_unary[name].add(fluent_exp.args[0].object().name)
    where = f"problem {problem.name}"
    for x in movable:
        counts = waiting.get(x, [])
        if not counts:
            raise SymbolicError(
                f"{where} lacks the fact (waiting {x} {_ZERO_COUNT}) in :init: every movable "
                f"object needs one (waiting ?x ?n) fact, (waiting ?x {_ZERO_COUNT}) when nothing "
                "must come before it (learning interface, see the domain file)"
            )
        if len(counts) > 1:
            facts = " ".join(f"(waiting {x} {n})" for n in counts)
            raise SymbolicError(f"{where}: {x} has several waiting facts in :init: {facts}")
        if counts[0] not in chain:
            raise SymbolicError(
                f"{where}: (waiting {x} {counts[0]}): {counts[0]} is not on the "
                f"(next {_ZERO_COUNT} c1) (next c1 c2) ... chain of :init"
            )
        if x not in true_unary["at-start"] and x not in true_unary["placed"]:
            raise SymbolicError(
                f"{where} lacks the fact (at-start {x}) in :init: a movable object is either "
                "(at-start ?x) or already (placed ?x) (learning interface, see the domain file)"
            )


def nogood_pddl(nogood: Nogood, index: int) -> str:
    """The PDDL facts that encode ``nogood`` as learned nogood number ``index`` (1-based).

    The matching ``(waiting ...)`` count changes are made by :func:`add_nogoods`.
    """
    if len(nogood.blockers) == 1 and not nogood.unmoved:
        return f"(after {nogood.blockers[0]} {nogood.obj})"
    if len(nogood.unmoved) == 1 and not nogood.blockers:
        return f"(after {nogood.obj} {nogood.unmoved[0]})"
    g = f"{_NOGOOD_PREFIX}{index}"
    facts = [f"(nogood-for {g} {nogood.obj})"]
    facts += [f"(nogood-blocker {g} {b})" for b in nogood.blockers]
    facts += [f"(nogood-unmoved {g} {u})" for u in nogood.unmoved]
    facts.append(f"(nogood-open {g})")
    return " ".join(facts)


def _counter_chain(problem: Problem) -> list[str]:
    """Names c0, c1, ... following the ``(next ?n ?m)`` facts of the initial state."""
    succ: dict[str, str] = {}
    for fluent_exp, value in problem.explicit_initial_values.items():
        if fluent_exp.fluent().name == "next" and value.is_true():
            a, b = (arg.object().name for arg in fluent_exp.args)
            succ[a] = b
    chain = [_ZERO_COUNT]
    while chain[-1] in succ and succ[chain[-1]] not in chain:
        chain.append(succ[chain[-1]])
    return chain


def add_nogoods(problem: Problem, nogoods: Iterable[Nogood]) -> Problem:
    """A copy of ``problem`` with ``nogoods`` written in (see the module docstring).

    Raises:
        SymbolicError: the domain lacks the learning interface, an object is unknown, or an
            object's ``(waiting ...)`` count is missing from the initial state.
    """

    check_learning_interface(problem)
    nogoods = list(nogoods)
    new = problem.clone()
    fl = {name: new.fluent(name) for name in INTERFACE_PREDICATES}
    placed_type = new.fluent("placed").signature[0].type
    movable = {o.name for o in new.objects(placed_type)}
    for ng in nogoods:
        unknown = [x for x in (ng.obj, *ng.blockers, *ng.unmoved) if x not in movable]
        if unknown:
            raise SymbolicError(
                f"nogood {ng.describe()}: {', '.join(unknown)} not movable objects of {problem.name}"
            )
    # current waiting counts
    chain = _counter_chain(new)
    index_of = {name: i for i, name in enumerate(chain)}
    waiting: dict[str, int] = {}
    for fluent_exp, value in new.explicit_initial_values.items():
        if fluent_exp.fluent().name == "waiting" and value.is_true():
            x, n = (arg.object().name for arg in fluent_exp.args)
            if n not in index_of:
                raise SymbolicError(f"(waiting {x} {n}): {n} is not on the (next ...) chain")
            if x in waiting:
                raise SymbolicError(f"object {x} has two (waiting ...) facts in {problem.name}")
            waiting[x] = index_of[n]
    absent = sorted(movable - waiting.keys())
    if absent:
        raise SymbolicError(f"objects without a (waiting ?x c0) fact in {problem.name}: {absent}")
    target = dict(waiting)
    deferrable = dict.fromkeys(movable, 0)  # how much `defer` may still add, per object
    nogood_type = new.user_type("nogood")
    for i, ng in enumerate(nogoods, start=1):
        single = None  # (x, y): "(after x y)", x waits for y
        if len(ng.blockers) == 1 and not ng.unmoved:
            single = (ng.blockers[0], ng.obj)
        elif len(ng.unmoved) == 1 and not ng.blockers:
            single = (ng.obj, ng.unmoved[0])
        if single is not None:
            x, y = single
            after = fl["after"](new.object(x), new.object(y))
            if not new.initial_value(after).is_true():  # else already enforced
                new.set_initial_value(after, True)
                target[x] += 1
            continue
        name = f"{_NOGOOD_PREFIX}{i}"
        if new.has_object(name):
            raise SymbolicError(f"problem {problem.name} already has an object named {name}")
        g = new.add_object(Object(name, nogood_type, new.environment))
        new.set_initial_value(fl["nogood-for"](g, new.object(ng.obj)), True)
        new.set_initial_value(fl["nogood-open"](g), True)
        for b in ng.blockers:
            new.set_initial_value(fl["nogood-blocker"](g, new.object(b)), True)
            deferrable[b] += 1
        for u in ng.unmoved:
            new.set_initial_value(fl["nogood-unmoved"](g, new.object(u)), True)
        target[ng.obj] += 1
    # extend the counter chain to the largest count a plan can reach
    needed = max(target[x] + deferrable[x] for x in movable) + 1
    count_type = new.user_type("count")
    k = len(chain)
    while len(chain) < needed:
        name = f"c{k}"
        k += 1
        if new.has_object(name):
            continue
        new.add_object(Object(name, count_type, new.environment))
        new.set_initial_value(fl["next"](new.object(chain[-1]), new.object(name)), True)
        chain.append(name)
    for x in movable:
        if target[x] != waiting[x]:
            obj = new.object(x)
            new.set_initial_value(fl["waiting"](obj, new.object(chain[waiting[x]])), False)
            new.set_initial_value(fl["waiting"](obj, new.object(chain[target[x]])), True)
    return new
