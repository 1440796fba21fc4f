"""The plan -> check -> learn -> replan loop, driven by rule-based oracles written here."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from lowlevel.errors import InputError, SymbolicError
from tamp.core.attachment import (
    Feasible,
    GeometricOracle,
    GeometricState,
    Infeasible,
    solve_with_attachments,
)
from tamp.core.learning import Nogood, add_nogoods, geometric_action_names, nogood_pddl
from tamp.core.pddl import GroundAction, domain_files, load_problem
from tamp.core.symbolic import solve_symbolic, task_plan_is_valid


@dataclass
class RuleOracle:
    """Rejects moving ``obj`` whenever every object of ``blockers`` is already placed.

    ``rules`` is a list of ``(obj, blockers)``; an empty ``blockers`` rejects in every context.
    Records every call as ``(action, placed tuple)`` and its whole state in ``states``.
    """

    rules: list[tuple[str, tuple[str, ...]]]
    calls: list[tuple[GroundAction, tuple[str, ...]]] = field(default_factory=list)
    states: list[tuple[GroundAction, GeometricState]] = field(default_factory=list)

    def check(self, action: GroundAction, state: GeometricState) -> Feasible | Infeasible:
        self.calls.append((action, state.placed))
        self.states.append((action, state))
        for obj, blockers in self.rules:
            if action.args[0] == obj and set(blockers) <= state.placed_set:
                return Infeasible(f"no collision-free grasp of {obj} at the goal", blockers, "goal")
        return Feasible(payload={"action": action, "obstacles": state.placed})


def _violates(order: list[str], rules) -> bool:
    """Independent check: does the placing ``order`` hit any rule?"""
    for i, obj in enumerate(order):
        for rule_obj, blockers in rules:
            if obj == rule_obj and set(blockers) <= set(order[:i]):
                return True
    return False


def _first_order(name: str, engine: str = "fast-downward", paths=None) -> list[str]:
    """Placing order of the planner's first plan, before anything is learned."""
    problem = load_problem(*(paths or domain_files(name)))
    geo = geometric_action_names(problem)
    plan = solve_symbolic(problem, engine=engine, fallback=None)
    return [a.args[0] for a in plan if a.name in geo]


def test_rule_oracle_satisfies_the_protocol():
    assert isinstance(RuleOracle([]), GeometricOracle)


@pytest.mark.slow
def test_order_matters_learns_precedence_and_replans():
    first = _first_order("packing_order")
    a, b = first[0], first[-1]  # the planner's own first choice puts a before b
    rules = [(b, (a,))]
    oracle = RuleOracle(rules)
    events: list[str] = []
    result = solve_with_attachments(*domain_files("packing_order"), oracle, on_event=events.append)
    assert result.status == "solved"
    assert result.stop_reason == "accepted"
    assert result.rounds == 2
    # the learned fact, readable and in PDDL
    assert result.learned_pddl == (f"(after {a} {b})",)
    assert a in result.learned_text[0] and b in result.learned_text[0]
    assert "infeasible once" in result.learned_text[0]
    # the final order puts b before a, visits every item once, and breaks no rule
    order = [act.args[0] for act in result.plan]
    assert sorted(order) == sorted(first)
    assert order.index(b) < order.index(a)
    assert not _violates(order, rules)
    # the payload of each accepted action is what the oracle returned for it
    placed: list[str] = []
    for act, payload in zip(result.plan, result.payloads, strict=True):
        assert payload == {"action": act, "obstacles": tuple(placed)}
        placed.append(act.args[0])
    # the full plan is valid for the problem with the learned fact
    problem = load_problem(*domain_files("packing_order"))
    learned = add_nogoods(problem, [f.nogood for f in result.learned])
    assert task_plan_is_valid(learned, result.symbolic_plan)
    assert any("learned" in e for e in events)
    assert result.symbolic_time_s > 0 and result.oracle_time_s >= 0


@pytest.mark.slow
def test_order_matters_story_of_the_problem_file():
    """puzzle_z in the box blocks every grasp of puzzle_t: puzzle_t must go first."""
    rules = [("puzzle_t", ("puzzle_z",))]
    first = _first_order("packing_order")
    result = solve_with_attachments(*domain_files("packing_order"), RuleOracle(rules))
    assert result.status == "solved"
    order = [act.args[0] for act in result.plan]
    assert order.index("puzzle_t") < order.index("puzzle_z")
    expected = (
        ("(after puzzle_z puzzle_t)",) if first.index("puzzle_z") < first.index("puzzle_t") else ()
    )
    assert result.learned_pddl == expected


@pytest.mark.parametrize(
    "engine", [pytest.param("fast-downward", marks=pytest.mark.slow), "pyperplan"]
)
def test_multi_blocker_nogood(engine):
    first = _first_order("packing", engine)
    last, others = first[-1], tuple(first[:-1])
    rules = [(last, others)]  # the last item fails once both others are in the box
    result = solve_with_attachments(
        *domain_files("packing"), RuleOracle(rules), engine=engine, fallback=None
    )
    assert result.status == "solved"
    order = [act.args[0] for act in result.plan]
    assert sorted(order) == sorted(first)
    assert order[-1] != last
    assert not _violates(order, rules)
    (fact,) = result.learned
    assert fact.nogood.blockers == tuple(sorted(others))
    assert f"(nogood-for learned_nogood_1 {last})" in fact.pddl
    for other in others:
        assert f"(nogood-blocker learned_nogood_1 {other})" in fact.pddl


def test_infeasible_in_every_context_is_unsolvable_with_report():
    oracle = RuleOracle([("drill", ())])
    result = solve_with_attachments(*domain_files("tool"), oracle, max_rounds=20)
    assert result.status == "unsolvable"
    assert result.stop_reason == "no-plan"
    assert result.rounds == 2  # plan, learn, prove there is no plan
    assert result.plan == () and result.results == ()
    assert len(oracle.calls) == 1
    assert "(move-to-work drill)" in result.report
    assert "infeasible in every context" in result.report
    assert result.learned_pddl[0] in result.report
    assert "unsolvable" in result.report.splitlines()[0]


@pytest.mark.slow
def test_cyclic_rules_end_unsolvable_in_bounded_rounds():
    # each item is blocked by another one: every order fails somewhere
    rules = [
        ("puzzle_t", ("puzzle_l",)),
        ("puzzle_z", ("puzzle_t",)),
        ("puzzle_l", ("puzzle_z",)),
    ]
    oracle = RuleOracle(rules)
    result = solve_with_attachments(*domain_files("packing_order"), oracle, max_rounds=20)
    assert result.status == "unsolvable"
    assert result.stop_reason == "no-plan"
    assert result.rounds == len(rules) + 1
    assert sorted(result.learned_pddl) == sorted(f"(after {b[0]} {o})" for o, b in rules)
    for fact in result.learned:
        assert fact.text in result.report


@pytest.mark.slow
def test_oracle_results_are_cached(tmp_path):
    # an assembly where block_base goes first and the other two follow in any order
    domain, problem = domain_files("assembly")
    text = problem.read_text()
    for old, new in [
        ("    (after block_top block_middle)\n", ""),
        ("(waiting block_top c2)", "(waiting block_top c1)"),
    ]:
        assert old in text
        text = text.replace(old, new)
    relaxed = tmp_path / "relaxed.pddl"
    relaxed.write_text(text)
    first = _first_order("", paths=(domain, relaxed))
    assert first[0] == "block_base"
    rules = [(first[2], (first[1],))]  # the planner's third part fails after its second
    oracle = RuleOracle(rules)
    events: list[str] = []
    result = solve_with_attachments(domain, relaxed, oracle, on_event=events.append)
    assert result.status == "solved" and result.rounds == 2
    assert [a.args[0] for a in result.plan] == [first[0], first[2], first[1]]
    keys = [(act, s.placed_set, s.present) for act, s in oracle.states]
    assert len(keys) == len(set(keys))  # never the same question twice
    # five checks along the two plans, and one proof: the failure persists with only the
    # blamed part present
    assert result.oracle_calls == len(oracle.calls) == 6
    proof = oracle.states[3]
    assert proof[0].args[0] == first[2] and proof[1].present == {first[1]}
    # round 2 asked again about block_base with nothing placed: answered from the cache
    cached = [e for e in events if "(cached)" in e]
    assert len(cached) == 1 and "(assemble block_base)" in cached[0]


@pytest.mark.slow
def test_max_rounds_stops_the_loop():
    first = _first_order("packing_order")
    oracle = RuleOracle([(first[-1], (first[0],))])
    result = solve_with_attachments(*domain_files("packing_order"), oracle, max_rounds=1)
    assert result.status == "undecided"  # running out of rounds proves nothing
    assert result.stop_reason == "max-rounds"
    assert result.rounds == 1
    assert "max_rounds=1" in result.report
    assert len(result.learned) == 1
    with pytest.raises(InputError, match="max_rounds"):
        solve_with_attachments(*domain_files("packing_order"), oracle, max_rounds=0)


@pytest.mark.slow
def test_protocol_violations_are_symbolic_errors():
    class StrayBlocker:
        def check(self, action, state):
            return Infeasible("blocked", ("item_9",), "goal")

    class WrongType:
        def check(self, action, state):
            return True

    with pytest.raises(SymbolicError, match="item_9"):
        solve_with_attachments(*domain_files("packing"), StrayBlocker())
    with pytest.raises(SymbolicError, match="expected Feasible or Infeasible"):
        solve_with_attachments(*domain_files("packing"), WrongType())
    with pytest.raises(InputError, match="check"):
        solve_with_attachments(*domain_files("packing"), object())


def test_structural_precedence_is_respected_without_learning():
    oracle = RuleOracle([])
    result = solve_with_attachments(*domain_files("assembly"), oracle, engine="pyperplan")
    assert result.status == "solved" and result.rounds == 1 and not result.learned
    assert [a.args[0] for a in result.plan] == ["block_base", "block_middle", "block_top"]
    # the oracle saw the parts placed before each one, and the others at their starts
    assert [placed for _, placed in oracle.calls] == [
        (),
        ("block_base",),
        ("block_base", "block_middle"),
    ]
    assert [s.waiting for _, s in oracle.states] == [
        ("block_middle", "block_top"),
        ("block_top",),
        (),
    ]


def test_missing_and_broken_files(tmp_path):
    domain, problem = domain_files("tool")
    with pytest.raises(InputError):
        solve_with_attachments(tmp_path / "none.pddl", problem, RuleOracle([]))
    broken = tmp_path / "broken.pddl"
    broken.write_text(
        problem.read_text().replace("(:goal (at-work drill))", "(:goal (at-work drill)")
    )
    with pytest.raises(SymbolicError, match="broken.pddl"):
        solve_with_attachments(domain, broken, RuleOracle([]))


# --- soundness: random problems against brute force ---------------------------------------------


def _packing_problem(names: list[str]) -> str:
    """A packing problem moving ``names``, each into its own slot, in any order."""
    init = " ".join(
        f"(at-start {n}) (goal-slot {n} s_{n}) (slot-free s_{n}) (waiting {n} c0)" for n in names
    )
    return (
        f"(define (problem random-order) (:domain packing)"
        f" (:objects {' '.join(names)} - item {' '.join(f's_{n}' for n in names)} - slot)"
        f" (:init {init}) (:goal (and {' '.join(f'(packed {n} s_{n})' for n in names)})))"
    )


@dataclass
class MonotoneOracle:
    """Moving ``o`` fails while, for one of its rules ``(P, W)``, every object of ``P`` is placed
    and every object of ``W`` is still at its start (absent objects satisfy neither: more objects
    present only ever remove options, as with collisions).

    ``hint`` chooses what the answer blames: ``"exact"`` the rule's objects, ``"none"`` nobody
    (like a mid-level stage that names no blocker), ``"all"`` everything present.
    """

    rules: dict[str, list[tuple[tuple[str, ...], tuple[str, ...]]]]
    hint: str

    def check(self, action: GroundAction, state: GeometricState) -> Feasible | Infeasible:
        for placed, waiting in self.rules.get(action.args[0], ()):
            if set(placed) <= state.placed_set and set(waiting) <= set(state.waiting):
                blamed = {
                    "exact": (*placed, *waiting),
                    "none": (),
                    "all": tuple(sorted(state.present)),
                }[self.hint]
                return Infeasible("blocked", blamed, "start")
        return Feasible()


def _feasible_order(names, rules) -> tuple[str, ...] | None:
    """Brute force: the first order in which every object can be moved, or None."""
    import itertools

    for order in itertools.permutations(names):
        if all(
            not any(
                set(p) <= set(order[:i]) and set(w) <= set(order[i + 1 :])
                for p, w in rules.get(obj, ())
            )
            for i, obj in enumerate(order)
        ):
            return order
    return None


@pytest.mark.slow
@pytest.mark.parametrize("engine,count", [("pyperplan", 60), ("fast-downward", 8)])
def test_unsolvable_only_when_brute_force_agrees(tmp_path, engine, count):
    import random

    rng = random.Random(20261215)
    domain, _ = domain_files("packing")
    outcomes = {"solved": 0, "unsolvable": 0}
    for k in range(count):
        names = [f"o{i}" for i in range(rng.choice([2, 3, 4]))]
        rules: dict = {}
        for obj in names:
            for _ in range(rng.choice([0, 0, 1, 1, 2])):
                others = [x for x in names if x != obj]
                blamed = rng.sample(others, rng.randint(0, min(2, len(others))))
                cut = rng.randint(0, len(blamed))
                rules.setdefault(obj, []).append((tuple(blamed[:cut]), tuple(blamed[cut:])))
        problem = tmp_path / f"p{k}.pddl"
        problem.write_text(_packing_problem(names))
        oracle = MonotoneOracle(rules, rng.choice(["exact", "none", "all"]))
        result = solve_with_attachments(
            domain, problem, oracle, engine=engine, fallback=None, max_rounds=60
        )
        expected = _feasible_order(names, rules)
        assert result.status == ("solved" if expected else "unsolvable"), (rules, result.report)
        outcomes[result.status] += 1
        if result.status == "solved":
            order = [a.args[0] for a in result.plan]
            assert sorted(order) == names
            for i, obj in enumerate(order):
                assert not any(
                    set(p) <= set(order[:i]) and set(w) <= set(order[i + 1 :])
                    for p, w in rules.get(obj, ())
                ), (order, rules)
        # every learned nogood is true of the rules: its objects really make the action fail
        for fact in result.learned:
            ng = fact.nogood
            state = GeometricState(ng.blockers, ng.unmoved)
            assert isinstance(oracle.check(ng.action, state), Infeasible), fact.text
    assert outcomes["solved"] and outcomes["unsolvable"]  # the seed exercises both outcomes


@pytest.mark.slow
def test_unmoved_blocker_is_learned_as_move_it_first():
    # the planner's first item fails while its last one still stands at its start
    first = _first_order("packing")
    a, b = first[0], first[-1]
    oracle = MonotoneOracle({a: [((), (b,))]}, "exact")
    result = solve_with_attachments(*domain_files("packing"), oracle)
    assert result.status == "solved" and result.rounds == 2
    order = [act.args[0] for act in result.plan]
    assert order.index(b) < order.index(a)
    (fact,) = result.learned
    assert fact.nogood.unmoved == (b,) and fact.nogood.blockers == ()
    assert fact.pddl == f"(after {a} {b})"
    assert f"move {b} first" in fact.text


@pytest.mark.parametrize(
    "engine", [pytest.param("fast-downward", marks=pytest.mark.slow), "pyperplan"]
)
def test_mixed_nogood_encoding_is_exact(engine):
    """item_3 fails while item_1 is placed and item_2 still at its start."""
    problem = load_problem(*domain_files("packing"))
    geo = geometric_action_names(problem)
    pack = {f"item_{i}": GroundAction("pack", (f"item_{i}", f"slot_{i}")) for i in (1, 2, 3)}
    mixed = Nogood(pack["item_3"], ("item_1",), unmoved=("item_2",))
    # item_1 first: it is in the way of both others
    first = [Nogood(pack[o], (), unmoved=("item_1",)) for o in ("item_2", "item_3")]
    assert nogood_pddl(first[0], 1) == "(after item_2 item_1)"
    assert "(nogood-unmoved learned_nogood_3 item_2)" in nogood_pddl(mixed, 3)
    # of 1-2-3 and 1-3-2 only 1-2-3 keeps the mixed nogood
    plan = solve_symbolic(add_nogoods(problem, [*first, mixed]), engine=engine, fallback=None)
    assert [a.args[0] for a in plan if a.name in geo] == ["item_1", "item_2", "item_3"]
    assert any(a.name == "unblock" for a in plan)  # resolved because item_2 moved
    # item_3 also before item_2: every order left breaks the mixed nogood
    last = Nogood(pack["item_2"], (), unmoved=("item_3",))
    assert solve_symbolic(add_nogoods(problem, [*first, mixed, last]), engine=engine) is None
    # without item_1 first the mixed nogood can also be resolved by keeping item_1 back
    plan = solve_symbolic(add_nogoods(problem, [mixed, last]), engine=engine, fallback=None)
    order = [a.args[0] for a in plan if a.name in geo]
    i = order.index("item_3")
    assert order.index("item_3") < order.index("item_2")
    assert "item_1" not in order[:i]
