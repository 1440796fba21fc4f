"""Help texts read as sentences: every command's and benchmark's description, and README's
command table names every command."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from tamp.tools.cli import build_parser
from tamp.tools.commands.common import help_text

ROOT = Path(__file__).resolve().parents[3]


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _all_parsers():
    commands = _subparsers(build_parser())
    out = [(name, p) for name, p in commands.items()]
    out += [(f"bench {name}", p) for name, p in _subparsers(commands["bench"]).items()]
    return out


def _reads_as_a_sentence(text: str) -> str:
    """What is wrong with ``text`` as a help sentence (empty: nothing)."""
    if not text:
        return "empty"
    if "``" in text or re.search(r":[a-z]+:`", text):
        return "markup left in it"
    if not text[0].isupper():
        return "does not start with a capital letter"
    if not text.rstrip(")").endswith("."):
        return "does not end with a full stop (cut off?)"
    return ""


@pytest.mark.parametrize(("name", "parser"), _all_parsers(), ids=[n for n, _ in _all_parsers()])
def test_descriptions_read_as_sentences(name, parser):
    problem = _reads_as_a_sentence(parser.description or "")
    assert not problem, f"tamp {name} --help: {problem}: {parser.description!r}"


def test_help_text_removes_markup():
    doc = """``tamp placements OBJECT``: stable placements of an object, see :func:`~a.b.plan`
    and ``--json``.

    More text."""
    assert help_text(doc) == "Stable placements of an object, see plan and --json."


def test_readme_lists_every_command():
    readme = (ROOT / "README.md").read_text()
    table = readme.split("## Command line", 1)[1].split("\n## ", 1)[0]
    for name in _subparsers(build_parser()):
        assert f"| `tamp {name}" in table, f"README's command table lacks tamp {name}"
