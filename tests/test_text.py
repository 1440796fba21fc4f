"""The test helper that compares messages carrying formatted numbers (tests/text.py)."""

import pytest

from tamp.checks.validate.stability import _mm as validator_mm
from tamp.core.task_checks import _mm as checks_mm
from tests.text import numbers_in, text_close


@pytest.mark.parametrize(
    ("actual", "expected", "same"),
    [
        ("only 1.000 mm inside", "only 1.0 mm inside", True),
        ("only 0.99999 mm inside", "only 1.0 mm inside", True),
        ("only 1.2 mm inside", "only 1.0 mm inside", False),
        ("only 1.0 mm outside", "only 1.0 mm inside", False),
        ("-5.0 mm", "5.0 mm", False),
        ("joint2 at 0.400 m/s", "joint1 at 0.400 m/s", False),
        ("3 contact points", "4 contact points", False),
    ],
)
def test_text_close(actual, expected, same):
    assert text_close(actual, expected) is same


def test_contains_close():
    assert text_close("a joint1 b 0.039 mm c", "joint1 b 0.040 mm", contains=True)
    assert not text_close("a joint1 b 0.049 mm c", "joint1 b 0.040 mm", contains=True)
    assert numbers_in("from 50.0 -> 80 mm") == [50.0, 80.0]


@pytest.mark.parametrize("mm", [checks_mm, validator_mm])
def test_lengths_on_the_millimetre_edge_read_the_same(mm):
    """The message formatter's precision follows the rounded value: a margin that computes as
    0.99999 mm on one machine and 1.00001 mm on another reads the same."""
    assert mm(0.99999e-3) == mm(1.00001e-3) == "1.0 mm"
    assert mm(0.5e-3) == "0.500 mm"
    assert mm(-2e-3) == "-2.0 mm"
