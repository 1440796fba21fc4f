"""The learning interface added to a plain PDDL domain by a compiler, from a declaration.

A user writes a domain of their own (STRIPS with typing: their predicates and actions only)
and declares, beside it in ``geometry.toml``, which actions are geometric, the way PDDLStream
declares streams beside a domain::

    format = "reorient-geometry/1"   # optional
    [actions.pack]
    object = "?o"    # the parameter naming the scene object the action moves
    kind = "place"   # place | insert | hold

The goal of a geometric action is its object's goal in ``scene.toml``; ``kind`` says what
happens there and must agree with the scene (:func:`check_scene`): ``place`` and ``insert``
release the object (``goal_kind = "place"``; ``place`` lowers it from above, so its
``backward`` direction is up, ``insert`` moves it in along any ``backward``: an assembly),
``hold`` keeps it in the hand (``goal_kind = "hold"``).

:func:`compile_task` loads the plain domain and problem and adds what :mod:`tamp.core.learning` and
:mod:`tamp.core.attachment` need (the interface documented in ``domains/packing/domain.pddl``):

* types ``count`` and ``nogood``, the constant ``c0 - count``, and the interface predicates
  (:data:`tamp.core.learning.INTERFACE_PREDICATES`) typed on the moved objects' type (the declared
  parameters' type, or their nearest common supertype);
* on each geometric action, preconditions ``(at-start ?o)`` (first) and ``(waiting ?o c0)``
  (last) and effects ``(not (at-start ?o))`` (first) and ``(placed ?o)`` (last);
* the bookkeeping actions ``satisfy``, ``defer``, ``release`` and ``unblock``;
* in the problem, ``(at-start x)`` (first) and ``(waiting x c0)`` (last) for every object of
  the moved type.

Written this way, the packing domain without its bookkeeping compiles to the shipped
``domains/packing`` task, fact for fact and in the same order. Names of the user's that the
interface uses (a predicate ``placed``, a type ``count``) are renamed in the compiled task
(``placed`` becomes ``user-placed``; :attr:`CompiledTask.renamed`); an action named like a
bookkeeping action is an error. Every error is one line naming the file and the key.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from tamp.core.learning import INTERFACE_PREDICATES
from tamp.core.pddl import _read, parse_problem_texts
from tamp.formats import parse_geometry

if TYPE_CHECKING:  # pragma: no cover
    from unified_planning.model import Problem

    from tamp.core.scene import Scene

__all__ = [
    "BOOKKEEPING_ACTIONS",
    "GEOMETRY_FILE",
    "CompiledTask",
    "Declaration",
    "GeometricAction",
    "check_scene",
    "compile_task",
    "load_declaration",
]

#: The declaration's file name in a task folder (beside ``domain.pddl``).
GEOMETRY_FILE = "geometry.toml"
#: The actions the compiler adds (hidden from the user's plan; the validator skips them too).
BOOKKEEPING_ACTIONS = ("satisfy", "defer", "release", "unblock")
#: The scene's ``goal_kind`` each declared kind needs.
KIND_GOAL = {"place": "place", "insert": "place", "hold": "hold"}
#: A ``place`` goal's ``backward`` direction may lean this far from up (radians).
PLACE_MAX_TILT = math.radians(1.0)

_RESERVED_NAMES = (*INTERFACE_PREDICATES, "count", "nogood", "c0")
_ACTION_RE = re.compile(r"\(\s*:action\s+([^\s()]+)", re.IGNORECASE)


@dataclass(frozen=True)
class GeometricAction:
    """One declared geometric action: ``action`` moves the object bound to ``parameter``
    (its name without ``?``) to that object's goal; ``kind`` is place, insert or hold."""

    action: str
    parameter: str
    kind: str


@dataclass(frozen=True)
class Declaration:
    """A parsed ``geometry.toml``: its ``path`` and the declared ``actions``, in file order."""

    path: Path
    actions: tuple[GeometricAction, ...]


@dataclass(frozen=True)
class CompiledTask:
    """A plain task with the learning interface added.

    Attributes:
        problem: the compiled unified-planning problem (what the attachment loop solves).
        declaration: the declaration it was compiled from.
        moved_type: the type of the interface predicates (the moved objects' type).
        renamed: user names the interface needed -> their names in ``problem``.
    """

    problem: Problem
    declaration: Declaration
    moved_type: str
    renamed: Mapping[str, str] = field(default_factory=dict)

    def notes(self) -> list[str]:
        """One line per renamed user name."""
        return [
            f"{self.declaration.path.name}: the domain's name {old!r} is {new!r} in the "
            "compiled task (the learning interface uses the name)"
            for old, new in self.renamed.items()
        ]


def load_declaration(path: str | Path) -> Declaration:
    """Read and check a geometry declaration (:mod:`tamp.formats` ``GeometryFile``).

    Raises:
        InputError: the file is missing or unreadable, not TOML, or breaks the format (one
            line naming the file and the key path).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise InputError(f"geometry declaration not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read geometry declaration {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path.name}: not valid TOML: {exc} ({path})") from None
    model = parse_geometry(data, path.name)
    actions = tuple(
        GeometricAction(name.lower(), entry.object.removeprefix("?").lower(), entry.kind)
        for name, entry in model.actions.items()
    )
    return Declaration(path, actions)


# --------------------------------------------------------------------------------------------
# names the interface needs


def _tokens(text: str) -> set[str]:
    return set(re.findall(r"(?<![\w?:-])[a-z][\w-]*", re.sub(r";[^\n]*", "", text.lower())))


def _rename(text: str, old: str, new: str) -> str:
    return re.sub(rf"(?<![\w?:-]){re.escape(old)}(?![\w-])", new, text, flags=re.IGNORECASE)


def _free_names(domain: Path, dtext: str, ptext: str, decl: Declaration):
    """``(domain text, problem text, renamed)`` with the user's reserved names renamed."""
    actions = [a.lower() for a in _ACTION_RE.findall(re.sub(r";[^\n]*", "", dtext))]
    if set(BOOKKEEPING_ACTIONS) <= set(actions):
        raise InputError(
            f"{decl.path.name}: {domain.name} already carries the learning interface (its "
            f"actions {', '.join(BOOKKEEPING_ACTIONS)}): remove {decl.path.name}, or the "
            f"interface from the domain ({decl.path})"
        )
    for name in actions:
        if name in BOOKKEEPING_ACTIONS or name in _RESERVED_NAMES:
            raise InputError(
                f"{domain.name}: action {name}: the learning interface uses the name (the "
                f"compiler adds the actions {', '.join(BOOKKEEPING_ACTIONS)} and the predicates "
                f"{', '.join(INTERFACE_PREDICATES)}); rename the action ({domain})"
            )
    used = _tokens(dtext) | _tokens(ptext)
    renamed: dict[str, str] = {}
    for name in _RESERVED_NAMES:
        if name not in used:
            continue
        new, k = f"user-{name}", 2
        while new in used:
            new, k = f"user-{name}-{k}", k + 1
        dtext, ptext = _rename(dtext, name, new), _rename(ptext, name, new)
        used.add(new)
        renamed[name] = new
    return dtext, ptext, renamed


# --------------------------------------------------------------------------------------------
# the declaration against the plain domain


def _declared_parameters(plain: Problem, decl: Declaration) -> dict[str, int]:
    """Declared action -> index of its moved parameter; InputError naming a bad key."""
    where = decl.path.name
    index: dict[str, int] = {}
    known = [a.name for a in plain.actions]
    for g in decl.actions:
        if not plain.has_action(g.action):
            raise InputError(
                f"{where}: actions.{g.action}: the domain has no action {g.action} "
                f"(its actions: {', '.join(known) or 'none'})"
            )
        params = [p.name for p in plain.action(g.action).parameters]
        if g.parameter not in params:
            shown = ", ".join(f"?{p}" for p in params) or "none"
            raise InputError(
                f"{where}: actions.{g.action}.object: action {g.action} has no parameter "
                f"?{g.parameter} (its parameters: {shown})"
            )
        index[g.action] = params.index(g.parameter)
    undeclared = [a for a in known if a not in index]
    if undeclared:
        raise InputError(
            f"{where}: the domain's actions {', '.join(undeclared)} are not declared: declare "
            "every action of the domain as geometric (the validator counts every plan step "
            "but the bookkeeping as a motion)"
        )
    return index


def _ancestors(t) -> list:
    out = []
    while t is not None:
        out.append(t)
        t = t.father
    return out


def _moved_type(plain: Problem, decl: Declaration, index: Mapping[str, int]):
    """The moved parameters' type, or their nearest common supertype; InputError if none."""
    where = decl.path.name
    types = []
    for g in decl.actions:
        t = plain.action(g.action).parameters[index[g.action]].type
        if not t.is_user_type():
            raise InputError(
                f"{where}: actions.{g.action}.object: ?{g.parameter} has no type; give the "
                "moved objects a type of their own (e.g. ?o - item)"
            )
        types.append(t)
    common = _ancestors(types[0])
    for t in types[1:]:
        mine = _ancestors(t)
        common = [c for c in common if c in mine]
    if not common:
        names = sorted({t.name for t in types})
        raise InputError(
            f"{where}: the geometric actions move objects of the types {', '.join(names)}, "
            f"which have no common supertype: declare one ({' '.join(names)} - movable)"
        )
    moved = {o.name for t in types for o in plain.objects(t)}
    unmoved = sorted(o.name for o in plain.objects(common[0]) if o.name not in moved)
    if unmoved:  # they would be movable objects, obstacles at their starts, in the scene
        shown = ", ".join(unmoved[:5]) + (", ..." if len(unmoved) > 5 else "")
        raise InputError(
            f"{where}: the moved objects' type {common[0].name} also holds {shown}, which no "
            "geometric action moves: give the moved objects a type of their own"
        )
    return common[0]


# --------------------------------------------------------------------------------------------
# the compiled problem


def compile_task(
    domain_path: str | Path, problem_path: str | Path, declaration: Declaration
) -> CompiledTask:
    """The plain ``domain_path`` + ``problem_path`` with the learning interface added.

    Raises:
        InputError: a file is missing, a declaration that does not fit the domain (an unknown
            action or parameter, an untyped moved parameter, an undeclared action), an action
            named like a bookkeeping action.
        SymbolicError: a PDDL error in the plain files (naming the file and the line).
    """
    domain_path, dtext = _read(domain_path, "domain")
    problem_path, ptext = _read(problem_path, "problem")
    dtext, ptext, renamed = _free_names(domain_path, dtext, ptext, declaration)
    plain = parse_problem_texts(domain_path, dtext, problem_path, ptext)
    index = _declared_parameters(plain, declaration)
    moved = _moved_type(plain, declaration, index)
    return CompiledTask(_build(plain, index, moved), declaration, moved.name, renamed)


def _build(plain: Problem, index: Mapping[str, int], T) -> Problem:
    """A new problem: the user's fluents, then the interface's (typed on ``T``); ``c0`` and the
    user's objects; the user's actions made geometric, then the bookkeeping actions; the
    initial state between the ``(at-start x)`` and the ``(waiting x c0)`` facts."""
    # heavy: unified-planning, only when a geometry declaration is compiled (tamp.core.task,
    # which the service client imports, reads this module)
    from unified_planning.model import Fluent, Object, Problem

    env = plain.environment
    C = env.type_manager.UserType("count")
    G = env.type_manager.UserType("nogood")
    B = env.type_manager.BoolType()
    fl = {
        "at-start": {"x": T},
        "placed": {"x": T},
        "after": {"x": T, "y": T},
        "waiting": {"x": T, "n": C},
        "next": {"n": C, "m": C},
        "nogood-for": {"g": G, "o": T},
        "nogood-blocker": {"g": G, "b": T},
        "nogood-open": {"g": G},
        "deferred": {"g": G, "b": T},
        "nogood-unmoved": {"g": G, "u": T},
    }
    new = Problem(plain.name, env, initial_defaults=plain.initial_defaults)
    for f in plain.fluents:
        new.add_fluent(f, default_initial_value=plain.fluents_defaults.get(f))
    f = {}
    for name, sig in fl.items():
        f[name] = Fluent(name, B, environment=env, **sig)
        new.add_fluent(f[name], default_initial_value=False)
    c0 = Object("c0", C, env)
    new.add_object(c0)
    for o in plain.all_objects:
        new.add_object(o)
    for action in plain.actions:
        new.add_action(_geometric(action, index[action.name], f, c0))
    for a in _bookkeeping(env, T, C, G, f):
        new.add_action(a)
    movable = list(new.objects(T))
    for o in movable:
        new.set_initial_value(f["at-start"](o), True)
    for fluent_exp, value in plain.explicit_initial_values.items():
        new.set_initial_value(fluent_exp, value)
    for o in movable:
        new.set_initial_value(f["waiting"](o, c0), True)
    for goal in plain.goals:
        new.add_goal(goal)
    return new


def _geometric(action, i: int, f: Mapping, c0):
    """A copy of ``action`` that needs ``(at-start ?o) (waiting ?o c0)`` and adds
    ``(not (at-start ?o)) (placed ?o)`` for its moved parameter ``?o`` (number ``i``)."""
    new = action.clone()
    o = new.parameters[i]
    new.clear_preconditions()
    new.add_precondition(f["at-start"](o))
    for pre in action.preconditions:
        for part in pre.args if pre.is_and() else (pre,):
            new.add_precondition(part)
    new.add_precondition(f["waiting"](o, c0))
    new.clear_effects()
    new.add_effect(f["at-start"](o), False)
    for eff in action.effects:
        new._add_effect_instance(eff)
    new.add_effect(f["placed"](o), True)
    return new


def _bookkeeping(env, T, C, G, f: Mapping) -> list:
    """``satisfy``, ``defer``, ``release`` and ``unblock`` (``domains/packing/domain.pddl``)."""
    # heavy: unified-planning, only when a geometry declaration is compiled (tamp.core.task,
    # which the service client imports, reads this module)
    from unified_planning.model import InstantaneousAction

    def act(name, **params):
        a = InstantaneousAction(name, _env=env, **params)
        return a, [a.parameter(p) for p in params]

    satisfy, (x, y, n, m) = act("satisfy", x=T, y=T, n=C, m=C)
    for pre in (f["after"](x, y), f["placed"](y), f["waiting"](x, m), f["next"](n, m)):
        satisfy.add_precondition(pre)
    satisfy.add_effect(f["after"](x, y), False)
    satisfy.add_effect(f["waiting"](x, m), False)
    satisfy.add_effect(f["waiting"](x, n), True)

    defer, (g, o, b, n, m, k, l_) = act("defer", g=G, o=T, b=T, n=C, m=C, k=C, l=C)
    for pre in (
        f["nogood-for"](g, o), f["nogood-blocker"](g, b), f["nogood-open"](g), f["at-start"](b),
        f["waiting"](o, m), f["next"](n, m), f["waiting"](b, k), f["next"](k, l_),
    ):  # fmt: skip
        defer.add_precondition(pre)
    defer.add_effect(f["nogood-open"](g), False)
    defer.add_effect(f["deferred"](g, b), True)
    defer.add_effect(f["waiting"](o, m), False)
    defer.add_effect(f["waiting"](o, n), True)
    defer.add_effect(f["waiting"](b, k), False)
    defer.add_effect(f["waiting"](b, l_), True)

    release, (g, o, b, n, m) = act("release", g=G, o=T, b=T, n=C, m=C)
    for pre in (
        f["deferred"](g, b), f["nogood-for"](g, o), f["placed"](o), f["waiting"](b, m),
        f["next"](n, m),
    ):  # fmt: skip
        release.add_precondition(pre)
    release.add_effect(f["deferred"](g, b), False)
    release.add_effect(f["waiting"](b, m), False)
    release.add_effect(f["waiting"](b, n), True)

    unblock, (g, o, u, n, m) = act("unblock", g=G, o=T, u=T, n=C, m=C)
    for pre in (
        f["nogood-for"](g, o), f["nogood-unmoved"](g, u), f["nogood-open"](g), f["placed"](u),
        f["waiting"](o, m), f["next"](n, m),
    ):  # fmt: skip
        unblock.add_precondition(pre)
    unblock.add_effect(f["nogood-open"](g), False)
    unblock.add_effect(f["waiting"](o, m), False)
    unblock.add_effect(f["waiting"](o, n), True)
    return [satisfy, defer, release, unblock]


# --------------------------------------------------------------------------------------------
# the declaration against the scene


def check_scene(compiled: CompiledTask, scene: Scene, scene_path: str | Path) -> None:
    """InputError unless every object a declared action can move is a scene object whose
    ``goal_kind`` (and, for ``place``, ``backward`` direction) agrees with the declared kind.

    Args:
        compiled: the compiled task.
        scene: the task's :class:`~tamp.core.scene.Scene`.
        scene_path: the scene file, for messages.
    """
    decl, problem = compiled.declaration, compiled.problem
    where, scene_name = decl.path.name, Path(scene_path).name
    for g in decl.actions:
        action = problem.action(g.action)
        t = next(p.type for p in action.parameters if p.name == g.parameter)
        for o in problem.objects(t):
            if o.name not in scene.objects:
                raise InputError(
                    f"{where}: actions.{g.action}.object: ?{g.parameter} may be {o.name}, which "
                    f"{scene_name} does not have (its objects: "
                    f"{', '.join(sorted(scene.objects)) or 'none'})"
                )
            spec = scene.object(o.name)
            need = KIND_GOAL[g.kind]
            if spec.goal_kind != need:
                raise InputError(
                    f"{where}: actions.{g.action}.kind: {g.kind!r} needs goal_kind = {need!r} "
                    f"but {scene_name} gives {o.name} goal_kind = {spec.goal_kind!r}"
                )
            up = float(np.dot(spec.backward, (0.0, 0.0, 1.0)))
            if g.kind == "place" and up < math.cos(PLACE_MAX_TILT):
                raise InputError(
                    f"{where}: actions.{g.action}.kind: 'place' lowers {o.name} from above, but "
                    f"{scene_name} gives it a slanted backward direction "
                    f"{np.round(spec.backward, 3).tolist()}: declare kind = 'insert'"
                )
