"""Comparing messages that carry numbers formatted from floats.

A message such as ``"centre of mass only 1.0 mm inside"`` is made from a computed float; on
another machine the last bit of arithmetic may print it as ``"1.000 mm"`` or ``"0.999 mm"``.
Tests compare such text with :func:`assert_text_close` / :func:`text_close`: the words must
be equal, and every decimal number must be within one unit of the expected number's last
printed digit (integers must be equal, so ``joint1`` never matches ``joint2``).
"""

from __future__ import annotations

import re

__all__ = ["assert_contains_close", "assert_text_close", "numbers_in", "text_close"]

#: A number: digits with an optional fraction (no sign: a minus stays a word character, so
#: "-5.0 mm" and "5.0 mm" differ).
_NUMBER = r"\d+(?:\.\d+)?"


def numbers_in(text: str) -> list[float]:
    """Every number of ``text``, in order."""
    return [float(m) for m in re.findall(_NUMBER, text)]


def _pattern(expected: str) -> tuple[re.Pattern, list[str]]:
    parts = re.split(f"({_NUMBER})", expected)
    regex = "".join(f"({_NUMBER})" if i % 2 else re.escape(p) for i, p in enumerate(parts))
    return re.compile(regex), parts[1::2]


def _close(found: str, wanted: str) -> bool:
    if "." not in wanted:
        return "." not in found and int(found) == int(wanted)
    unit = 10.0 ** -len(wanted.split(".")[1])
    return abs(float(found) - float(wanted)) <= unit * 1.0001


def text_close(actual: str, expected: str, *, contains: bool = False) -> bool:
    """Whether ``actual`` reads as ``expected`` (``contains``: somewhere inside it), numbers
    compared to the expected number's last printed digit."""
    regex, wanted = _pattern(expected)
    matches = regex.finditer(actual) if contains else [regex.fullmatch(actual)]
    for m in matches:
        if m is not None and all(_close(f, w) for f, w in zip(m.groups(), wanted, strict=True)):
            return True
    return False


def assert_text_close(actual: str, expected: str) -> None:
    """Assert ``actual`` reads as ``expected`` (see the module docstring)."""
    assert text_close(actual, expected), f"{actual!r}\n  does not read as\n{expected!r}"


def assert_contains_close(actual: str, expected: str) -> None:
    """Assert ``expected`` occurs in ``actual``, numbers compared as in
    :func:`assert_text_close`."""
    assert text_close(actual, expected, contains=True), f"{expected!r}\n  not found in\n{actual!r}"
