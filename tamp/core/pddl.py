"""PDDL problems of the symbolic tier: the shipped domains, loading a domain and problem into
a unified-planning ``Problem`` (errors naming the file and the line), the ground actions of a plan
and the PDDL text of a problem as it stands.

The domains shipped in ``domains/`` (packing, packing_order, assembly, tool) are plain STRIPS
with typing, so both Fast Downward and pyperplan read them through unified-planning
(:mod:`tamp.core.symbolic` plans them). Each one contains the same *learning interface*
(:mod:`tamp.core.learning`; documented at the top of every domain file). A domain of one's own
need not carry the interface: :mod:`tamp.core.compile` adds it to a plain domain from a
declaration of its geometric actions (``geometry.toml``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from lowlevel.errors import InputError, SymbolicError

if TYPE_CHECKING:  # pragma: no cover
    from unified_planning.model import Problem

__all__ = [
    "DOMAINS_DIR",
    "GroundAction",
    "domain_files",
    "load_problem",
    "parse_problem_texts",
    "problem_pddl",
]

#: Folder holding the shipped domains (``<name>/domain.pddl`` + ``<name>/problem.pddl``).
DOMAINS_DIR = Path(__file__).resolve().parents[2] / "domains"


class GroundAction(NamedTuple):
    """One ground action of a plan: ``name`` and its object ``args`` (lower-case PDDL names).

    ``moved`` is the index in ``args`` of the object a geometric action moves (the parameter
    whose ``(placed ?p)`` it adds, :func:`~tamp.core.learning.geometric_actions`); 0 for every other action."""

    name: str
    args: tuple[str, ...]
    moved: int = 0

    def __str__(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"

    @property
    def obj(self) -> str:
        """The moved object (``args[moved]``), or ``""`` for an action without arguments."""
        return self.args[self.moved] if self.args else ""


def domain_files(name: str) -> tuple[Path, Path]:
    """``(domain.pddl, problem.pddl)`` of a shipped domain, e.g. ``domain_files("packing")``."""
    folder = DOMAINS_DIR / name
    domain, problem = folder / "domain.pddl", folder / "problem.pddl"
    if not domain.is_file() or not problem.is_file():
        known = sorted(p.name for p in DOMAINS_DIR.iterdir() if (p / "domain.pddl").is_file())
        raise InputError(f"unknown domain {name!r} (shipped: {', '.join(known)})")
    return domain, problem


def _read(path: str | Path, what: str) -> tuple[Path, str]:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"PDDL {what} file not found: {path}")
    try:
        return path, path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read PDDL {what} file {path}: {exc}") from exc


_LINE_RE = re.compile(r"line:?\s*(\d+)(?:,\s*col(?:umn)?:?\s*(\d+))?", re.IGNORECASE)


def _syntax_error(path: Path, text: str, exc: Exception) -> SymbolicError:
    """Map a reader exception to a one-line SymbolicError naming ``path`` and the line."""
    lineno = getattr(exc, "lineno", None)
    col = getattr(exc, "col", None)
    message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if lineno is None or isinstance(exc, SyntaxError):
        match = _LINE_RE.search(str(exc))
        if match:
            lineno = int(match.group(1))
            col = int(match.group(2)) if match.group(2) else None
    if lineno is None and isinstance(exc, KeyError) and exc.args:
        # an unknown name (type, object, predicate): point at its first use
        name = str(exc.args[0])
        message = f"unknown name {name!r}"
        found = re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", text.lower())
        if found:
            lineno = text.count("\n", 0, found.start()) + 1
            col = found.start() - (text.rfind("\n", 0, found.start()) + 1) + 1
    where = path.name
    if lineno is not None:
        where += f" line {lineno}" + (f", column {col}" if col is not None else "")
    message = re.sub(r"\s*\(at char \d+\),?\s*\(line:\s*\d+,\s*col:\s*\d+\)", "", message)
    return SymbolicError(f"PDDL error in {where}: {message} ({path})")


_DOMAIN_NAME_RE = re.compile(r"\(\s*define\s*\(\s*domain\s+([^\s()]+)", re.IGNORECASE)
_PROBLEM_DOMAIN_RE = re.compile(r"\(\s*:domain\s+([^\s()]+)", re.IGNORECASE)


def _uncommented(text: str) -> str:
    return re.sub(r";[^\n]*", "", text)


def _check_domain_name(domain_path: Path, domain_text: str, problem_path: Path, text: str) -> None:
    """SymbolicError when the problem's ``(:domain ...)`` is not the domain file's name."""
    d = _DOMAIN_NAME_RE.search(_uncommented(domain_text))
    uncommented = _uncommented(text)
    p = _PROBLEM_DOMAIN_RE.search(uncommented)
    if d is None or p is None:
        return  # the reader reports the missing header with its line
    if d.group(1).lower() != p.group(1).lower():
        raw = _PROBLEM_DOMAIN_RE.search(text)
        if raw is not None:
            line = text.count("\n", 0, raw.start()) + 1
        else:  # a comment inside the header: comments keep their line breaks
            line = uncommented.count("\n", 0, p.start()) + 1
        raise SymbolicError(
            f"PDDL error in {problem_path.name} line {line}: the problem is for domain "
            f"{p.group(1)!r} but {domain_path.name} defines domain {d.group(1)!r} ({problem_path})"
        )


def load_problem(domain_path: str | Path, problem_path: str | Path) -> Problem:
    """Parse a PDDL domain and problem into a unified-planning ``Problem``.

    Raises:
        InputError: a file is missing or unreadable.
        SymbolicError: a syntax or semantic error, or a problem whose ``(:domain ...)`` names
            another domain; the message names the file and the line.
    """

    domain_path, domain_text = _read(domain_path, "domain")
    problem_path, problem_text = _read(problem_path, "problem")
    return parse_problem_texts(domain_path, domain_text, problem_path, problem_text)


def parse_problem_texts(
    domain_path: Path, domain_text: str, problem_path: Path, problem_text: str
) -> Problem:
    """:func:`load_problem` on texts already read; the paths name the files in errors."""
    # heavy: unified-planning (~1 s); tamp --help imports this module for DOMAINS_DIR
    from unified_planning.io import PDDLReader

    _check_domain_name(domain_path, domain_text, problem_path, problem_text)
    try:
        problem = PDDLReader().parse_problem_string(domain_text, problem_text)
    except Exception as exc:  # pyparsing, SyntaxError, UP exceptions, KeyError ...
        try:  # the domain alone decides which file the error belongs to
            PDDLReader().parse_problem_string(domain_text)
        except Exception as domain_exc:
            raise _syntax_error(domain_path, domain_text, domain_exc) from domain_exc
        raise _syntax_error(problem_path, problem_text, exc) from exc
    problem.environment.credits_stream = None
    return problem


def problem_pddl(problem: Problem) -> tuple[str, str]:
    """``(domain, problem)`` PDDL texts of ``problem`` as it stands (learned objects and facts
    included), written by unified-planning so that any PDDL tool can replay a plan of it."""
    # heavy: unified-planning (~1 s); tamp --help imports this module for DOMAINS_DIR
    from unified_planning.io import PDDLWriter

    writer = PDDLWriter(problem)
    return writer.get_domain(), writer.get_problem()
