"""Shipped PDDL domains, loading errors, task planning and the learned-knowledge encoding."""

from __future__ import annotations

import itertools
import random
import re

import pytest

from lowlevel.errors import InputError, SymbolicError
from tamp.core.learning import (
    Nogood,
    add_nogoods,
    check_learning_interface,
    geometric_action_names,
    geometric_actions,
    geometric_objects,
    nogood_pddl,
)
from tamp.core.pddl import DOMAINS_DIR, GroundAction, domain_files, load_problem
from tamp.core.symbolic import plan_symbolic, solve_symbolic, task_plan_is_valid

DOMAINS = ("packing", "packing_order", "assembly", "tool")
ENGINES = ("fast-downward", "pyperplan")


def _line_of(text: str, needle: str) -> int:
    """1-based line of the first occurrence of ``needle`` in ``text``."""
    return text[: text.index(needle)].count("\n") + 1


def _geometric_order(problem, plan) -> list[str]:
    geo = geometric_action_names(problem)
    return [a.args[0] for a in plan if a.name in geo]


def _goal_objects(problem) -> set[str]:
    """Objects named by the goal (independent of the learning interface)."""
    names = set()
    for goal in problem.goals:
        for atom in goal.args if goal.is_and() else (goal,):
            names.update(arg.object().name for arg in atom.args)
    return names


# -- the shipped domains ---------------------------------------------------------------------


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", DOMAINS)
def test_domain_solves_with_valid_plan(name, engine):
    problem = load_problem(*domain_files(name))
    check_learning_interface(problem)
    result = plan_symbolic(problem, engine=engine, fallback=None)
    assert result.engine == engine
    assert result.actions is not None, result.status
    assert task_plan_is_valid(problem, result.actions)
    # every movable object is moved exactly once, and those are the goal's objects
    order = _geometric_order(problem, result.actions)
    assert sorted(order) == list(geometric_objects(problem))
    assert set(order) <= _goal_objects(problem)


@pytest.mark.parametrize("name", DOMAINS)
def test_domains_are_plain_strips_with_typing(name):
    domain, _ = domain_files(name)
    text = domain.read_text()
    req = re.search(r"\(:requirements([^)]*)\)", text).group(1).split()
    assert req == [":strips", ":typing"]
    problem = load_problem(*domain_files(name))
    assert set(problem.kind.features) <= {"ACTION_BASED", "FLAT_TYPING"}


def test_packing_order_shares_the_packing_domain():
    assert (DOMAINS_DIR / "packing_order" / "domain.pddl").read_text() == (
        DOMAINS_DIR / "packing" / "domain.pddl"
    ).read_text()


def test_assembly_follows_the_structure():
    problem = load_problem(*domain_files("assembly"))
    # structural precedences, read from the initial state: (after p q) = q before p
    after = {
        tuple(arg.object().name for arg in fe.args)
        for fe, v in problem.explicit_initial_values.items()
        if fe.fluent().name == "after" and v.is_true()
    }
    assert after  # the structure imposes an order
    for engine in ENGINES:
        order = _geometric_order(problem, solve_symbolic(problem, engine=engine, fallback=None))
        for p, q in after:
            assert order.index(q) < order.index(p)


def test_invalid_plan_is_rejected():
    problem = load_problem(*domain_files("assembly"))
    wrong = [GroundAction("assemble", ("block_top",))]
    assert not task_plan_is_valid(problem, wrong)
    with pytest.raises(SymbolicError, match="block_nope"):
        task_plan_is_valid(problem, [GroundAction("assemble", ("block_nope",))])


# -- loading errors ----------------------------------------------------------------------------


def test_missing_files_are_input_errors(tmp_path):
    domain, problem = domain_files("packing")
    with pytest.raises(InputError, match="nope_domain.pddl"):
        load_problem(tmp_path / "nope_domain.pddl", problem)
    with pytest.raises(InputError, match="nope_problem.pddl"):
        load_problem(domain, tmp_path / "nope_problem.pddl")
    with pytest.raises(InputError, match="unknown domain"):
        domain_files("no-such-domain")


def _broken_copy(tmp_path, which: str, old: str, new: str):
    domain, problem = domain_files("packing")
    src = domain if which == "domain" else problem
    text = src.read_text()
    assert old in text
    broken = tmp_path / f"broken_{which}.pddl"
    broken.write_text(text.replace(old, new, 1))
    line = _line_of(text, old)
    paths = (broken, problem) if which == "domain" else (domain, broken)
    return paths, broken.name, line


@pytest.mark.parametrize(
    ("which", "old", "new"),
    [
        # grammar error (pyparsing): a parameter without a type
        ("domain", ":parameters (?o - item ?s - slot)", ":parameters (?o - item ?s - )"),
        # unknown predicate used in an action (reader SyntaxError)
        ("domain", "(slot-free ?s) (waiting ?o c0)", "(slot-fre ?s) (waiting ?o c0)"),
        # unbalanced parenthesis in the problem (pyparsing)
        (
            "problem",
            "(slot-free slot_1) (slot-free slot_2)",
            "(slot-free slot_1)) (slot-free slot_2)",
        ),
        # unknown predicate in the goal
        ("problem", "(packed item_2 slot_2)", "(packd item_2 slot_2)"),
        # unknown type of an object
        ("problem", "item_1 item_2 item_3 - item", "item_1 item_2 item_3 - itm"),
    ],
)
def test_syntax_error_names_file_and_line(tmp_path, which, old, new):
    paths, file_name, line = _broken_copy(tmp_path, which, old, new)
    with pytest.raises(SymbolicError) as info:
        load_problem(*paths)
    message = str(info.value)
    assert file_name in message
    assert f"line {line}," in message
    assert "\n" not in message


# -- task planning ----------------------------------------------------------------------------


def test_unknown_engine_is_an_input_error():
    problem = load_problem(*domain_files("tool"))
    with pytest.raises(InputError, match="no-such-planner"):
        plan_symbolic(problem, engine="no-such-planner")


def test_fallback_when_the_first_engine_cannot_handle_the_problem(tmp_path):
    # pyperplan does not support negative preconditions; Fast Downward does
    (tmp_path / "d.pddl").write_text(
        "(define (domain neg) (:requirements :strips :negative-preconditions)"
        " (:predicates (done) (blocked))"
        " (:action go :parameters () :precondition (not (blocked)) :effect (done)))"
    )
    (tmp_path / "p.pddl").write_text("(define (problem neg1) (:domain neg) (:init) (:goal (done)))")
    problem = load_problem(tmp_path / "d.pddl", tmp_path / "p.pddl")
    result = plan_symbolic(problem, engine="pyperplan", fallback="fast-downward")
    assert result.engine == "fast-downward"
    assert result.actions == (GroundAction("go", ()),)
    with pytest.raises(SymbolicError, match="pyperplan"):
        plan_symbolic(problem, engine="pyperplan", fallback=None)


def test_domain_without_learning_interface_is_reported(tmp_path):
    (tmp_path / "d.pddl").write_text(
        "(define (domain bare) (:requirements :strips)"
        " (:predicates (done)) (:action go :parameters () :precondition () :effect (done)))"
    )
    (tmp_path / "p.pddl").write_text("(define (problem b1) (:domain bare) (:init) (:goal (done)))")
    problem = load_problem(tmp_path / "d.pddl", tmp_path / "p.pddl")
    with pytest.raises(SymbolicError, match="learning interface.*declares its geometric actions"):
        check_learning_interface(problem)


def test_the_moved_parameter_is_the_one_placed(tmp_path):
    """A hand-written domain whose geometric action adds (placed ?o) for its second
    parameter: that parameter is the moved object, and learned facts are about it."""
    domain, problem = domain_files("packing")
    text = domain.read_text().replace(
        ":parameters (?o - item ?s - slot)", ":parameters (?s - slot ?o - item)"
    )
    assert text.count("?s - slot ?o - item") == 1
    (tmp_path / "domain.pddl").write_text(text)
    swapped = load_problem(tmp_path / "domain.pddl", problem)
    assert geometric_actions(swapped) == {"pack": 1}
    assert geometric_actions(load_problem(domain, problem)) == {"pack": 0}
    action = GroundAction("pack", ("slot_2", "item_2"), 1)
    ng = Nogood(action, ("item_1",))
    assert ng.obj == "item_2" and nogood_pddl(ng, 1) == "(after item_1 item_2)"
    plan = solve_symbolic(add_nogoods(swapped, [ng]), engine="pyperplan", fallback=None)
    order = [a.args[1] for a in plan if a.name == "pack"]
    assert order.index("item_2") < order.index("item_1")


# -- learned knowledge ----------------------------------------------------------------------


def _pack(problem, item: str) -> GroundAction:
    """The geometric ground action of ``item`` in a packing problem (via its goal slot)."""
    for fe, v in problem.explicit_initial_values.items():
        if fe.fluent().name == "goal-slot" and v.is_true() and fe.arg(0).object().name == item:
            return GroundAction("pack", (item, fe.arg(1).object().name))
    raise AssertionError(item)


def _allowed(order, nogoods) -> bool:
    """Brute force: ``order`` places each nogood's object while a placed blocker is still
    missing or an unmoved blocker has already moved."""
    for ng in nogoods:
        i = order.index(ng.obj)
        before, after = set(order[:i]), set(order[i + 1 :])
        if set(ng.blockers) <= before and set(ng.unmoved) <= after:
            return False
    return True


def test_nogood_pddl_forms():
    act = GroundAction("pack", ("a", "s1"))
    assert nogood_pddl(Nogood(act, ("b",)), 1) == "(after b a)"
    assert nogood_pddl(Nogood(act, ("c", "b", "c")), 2) == (
        "(nogood-for learned_nogood_2 a) (nogood-blocker learned_nogood_2 b) "
        "(nogood-blocker learned_nogood_2 c) (nogood-open learned_nogood_2)"
    )
    assert nogood_pddl(Nogood(act, ()), 3) == (
        "(nogood-for learned_nogood_3 a) (nogood-open learned_nogood_3)"
    )
    with pytest.raises(SymbolicError, match="block itself"):
        Nogood(act, ("a",))
    assert nogood_pddl(Nogood(act, (), unmoved=("b",)), 4) == "(after a b)"
    assert nogood_pddl(Nogood(act, ("b",), unmoved=("c",)), 5) == (
        "(nogood-for learned_nogood_5 a) (nogood-blocker learned_nogood_5 b) "
        "(nogood-unmoved learned_nogood_5 c) (nogood-open learned_nogood_5)"
    )
    with pytest.raises(SymbolicError, match="placed and unmoved"):
        Nogood(act, ("b",), unmoved=("b",))
    assert "move b first" in Nogood(act, (), unmoved=("b",)).describe()


def _with_problem_text(tmp_path, name: str, old: str, new: str):
    domain, problem = domain_files(name)
    text = problem.read_text()
    assert old in text
    path = tmp_path / "problem.pddl"
    path.write_text(text.replace(old, new))
    return domain, path


def test_problem_for_another_domain_is_an_error(tmp_path):
    domain, path = _with_problem_text(tmp_path, "packing", "(:domain packing)", "(:domain tool)")
    with pytest.raises(
        SymbolicError,
        match=r"problem.pddl line \d+: .*domain 'tool' but domain.pddl defines domain 'packing'",
    ):
        load_problem(domain, path)


@pytest.mark.parametrize(
    "old,new,fact",
    [
        ("(waiting item_2 c0)", "", "(waiting item_2 c0)"),
        ("(at-start item_1) ", "", "(at-start item_1)"),
        ("(waiting item_3 c0)", "(waiting item_3 c7)", "c7 is not on the"),
        ("(waiting item_3 c0)", "(waiting item_3 c0) (waiting item_3 c7)", "several waiting"),
    ],
)
def test_problem_missing_a_learning_fact_is_rejected(tmp_path, old, new, fact):
    from tamp.core.attachment import Feasible, solve_with_attachments

    class Accept:
        def check(self, action, state):
            return Feasible()

    domain, path = _with_problem_text(tmp_path, "packing", old, new)
    text = path.read_text().replace("- slot)", "- slot c7 - count)")  # an off-chain count
    path.write_text(text)
    problem = load_problem(domain, path)
    with pytest.raises(SymbolicError, match=re.escape(fact)):
        check_learning_interface(problem)
    # the attachment loop refuses it before planning instead of calling it unsolvable
    with pytest.raises(SymbolicError, match=re.escape(fact)):
        solve_with_attachments(domain, path, Accept())


def test_add_nogoods_leaves_the_original_unchanged():
    problem = load_problem(*domain_files("packing"))
    before = dict(problem.explicit_initial_values)
    learned = add_nogoods(problem, [Nogood(_pack(problem, "item_1"), ("item_2", "item_3"))])
    assert dict(problem.explicit_initial_values) == before
    assert len(learned.all_objects) > len(problem.all_objects)


def test_add_nogoods_rejects_unknown_objects():
    problem = load_problem(*domain_files("packing"))
    with pytest.raises(SymbolicError, match="item_9"):
        add_nogoods(problem, [Nogood(GroundAction("pack", ("item_9", "slot_1")), ("item_1",))])


@pytest.mark.slow
@pytest.mark.parametrize("engine", ENGINES)
def test_encoding_matches_brute_force(engine):
    """Random nogood sets: solvable iff some order is allowed, and the plan's order is allowed."""
    problem = load_problem(*domain_files("packing"))
    items = list(geometric_objects(problem))
    rng = random.Random(7)
    n_cases = 40 if engine == "pyperplan" else 6
    seen_unsolvable = seen_solvable = 0
    for _ in range(n_cases):
        nogoods = []
        for _ in range(rng.randint(1, 4)):
            obj = rng.choice(items)
            others = [x for x in items if x != obj]
            blamed = rng.sample(others, rng.randint(0 if rng.random() < 0.1 else 1, 2))
            cut = rng.randint(0, len(blamed))  # placed blockers, then unmoved ones
            nogoods.append(Nogood(_pack(problem, obj), blamed[:cut], unmoved=blamed[cut:]))
        allowed = [o for o in itertools.permutations(items) if _allowed(list(o), nogoods)]
        learned = add_nogoods(problem, nogoods)
        plan = solve_symbolic(learned, engine=engine, fallback=None)
        if not allowed:
            assert plan is None
            seen_unsolvable += 1
            continue
        seen_solvable += 1
        assert plan is not None
        assert task_plan_is_valid(learned, plan)
        assert tuple(_geometric_order(learned, plan)) in allowed
    assert seen_solvable and seen_unsolvable  # the seed exercises both outcomes


def test_single_order_is_forced_on_assembly_counters():
    """Learned precedences add to the structural ones; the counter chain grows as needed."""
    problem = load_problem(*domain_files("assembly"))
    # structure forces base < middle < top; nothing learned can reorder it, but a nogood that
    # needs top before middle makes it unsolvable
    ng = Nogood(GroundAction("assemble", ("block_top",)), ("block_middle",))
    assert solve_symbolic(add_nogoods(problem, [ng]), fallback=None) is None
    # top failing once base and middle are both placed cannot be avoided either
    ng2 = Nogood(GroundAction("assemble", ("block_top",)), ("block_base", "block_middle"))
    assert solve_symbolic(add_nogoods(problem, [ng2]), engine="pyperplan", fallback=None) is None
    # a nogood the structure already enforces ((after block_top block_middle) is in the
    # problem) is not counted twice: the problem stays solvable
    ng3 = Nogood(GroundAction("assemble", ("block_middle",)), ("block_top",))
    learned = add_nogoods(problem, [ng3])
    plan = solve_symbolic(learned, fallback=None)
    assert plan is not None and task_plan_is_valid(learned, plan)
    assert _geometric_order(learned, plan) == ["block_base", "block_middle", "block_top"]


def test_task_plans_are_cached_under_their_pddl(tmp_path, monkeypatch):
    """With a result cache, the same PDDL is planned once: the answer read back is the plan
    found (every action, the engine and status); a changed problem (a learned fact) is another
    key and is planned again."""
    import tamp.core.pddl as pddl_module
    import tamp.core.symbolic as symbolic_module
    from midlevel.cache import ResultCache
    from tamp.core.learning import Nogood, add_nogoods
    from tamp.core.pddl import GroundAction, load_problem
    from tamp.core.symbolic import plan_symbolic

    problem = load_problem(*pddl_module.domain_files("packing"))
    cache = ResultCache(tmp_path)
    first = plan_symbolic(problem, cache=cache)
    calls = []
    real = symbolic_module._plan_symbolic
    monkeypatch.setattr(
        symbolic_module, "_plan_symbolic", lambda *a, **k: calls.append(1) or real(*a, **k)
    )
    again = plan_symbolic(problem, cache=cache)
    assert calls == [] and first.actions and again.actions == first.actions
    assert (again.engine, again.status) == (first.engine, first.status)
    geometric = next(a for a in first.actions if a.name.startswith("pack"))
    learned = add_nogoods(
        problem, [Nogood(GroundAction(geometric.name, geometric.args), (), "test", "goal")]
    )
    other = plan_symbolic(learned, cache=cache)
    assert calls == [1] and other.actions != first.actions


def test_fast_downward_runs_clear_of_the_working_directory(tmp_path, monkeypatch):
    """Fast Downward's driver writes and reads ``output.sas`` in its working directory; the
    planner runs in a folder of its own, so another solve's file there (here: a stale one of
    another problem) cannot change the answer, and the caller's folder is left as it was."""
    monkeypatch.chdir(tmp_path)
    other = plan_symbolic(load_problem(*domain_files("tool")), fallback=None)
    assert other.actions is not None
    stale = tmp_path / "output.sas"
    stale.write_text("begin_version\n3\nend_version\n")  # not a task for the problem below
    before = sorted(p.name for p in tmp_path.iterdir())
    problem = load_problem(*domain_files("packing"))
    result = plan_symbolic(problem, fallback=None)
    assert result.engine == "fast-downward" and result.actions is not None
    assert task_plan_is_valid(problem, result.actions)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert stale.read_text() == "begin_version\n3\nend_version\n"
    import os

    assert os.getcwd() == str(tmp_path)
