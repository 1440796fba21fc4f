"""Grasp regions: which grasps lie in a box of the object frame."""

import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.transform import make_transform
from midlevel.objects import load_object
from midlevel.regions import CATALOGUE_GRASP_REGIONS, GraspRegion, catalogue_grasp_region


def test_contains_tests_the_tcp_point():
    region = GraspRegion((-0.01, -0.01, 0.0), (0.01, 0.02, 0.05))
    T = np.stack(
        [
            make_transform(None, [0.0, 0.0, 0.01]),  # inside
            make_transform(None, [0.0, 0.021, 0.01]),  # beyond upper y
            make_transform(None, [-0.011, 0.0, 0.01]),  # below lower x
            make_transform(None, [0.01, 0.02, 0.05]),  # on the corner: inside
        ]
    )
    assert region.contains(T).tolist() == [True, False, False, True]


@pytest.mark.parametrize(
    "lower, upper, words",
    [((0, 0, 0), (0, 1, 1), "below upper"), ((0, 0), (1, 1, 1), "three numbers"),
     ((0, 0, float("nan")), (1, 1, 1), "three numbers")],
)  # fmt: skip
def test_bad_regions_are_input_errors(lower, upper, words):
    with pytest.raises(InputError, match=words):
        GraspRegion(lower, upper)


def test_the_drill_region_is_its_handle():
    """The catalogue's drill region lies on the handle: its box overlaps the drill's mesh
    there (vertices of the handle's faces inside it) and misses the bit and the chuck."""
    region = catalogue_grasp_region("drill")
    assert region is not None and catalogue_grasp_region("puzzle_l") is None
    assert set(CATALOGUE_GRASP_REGIONS) == {"drill"}
    drill = load_object("drill")
    v = drill.vertices
    inside = np.all((v >= region.lower) & (v <= region.upper), axis=1)
    assert inside.any()  # handle vertices
    # the bit and chuck are the drill's far +x end: nothing of them in the region
    assert region.upper[0] < v[:, 0].max() - 0.1


def test_admits_checks_the_closing_direction():
    """With an axis, a grasp lies in the region when its TCP point is in the box and its
    contact line is within max_angle of the axis, either sign."""
    from types import SimpleNamespace

    region = GraspRegion((-0.01, -0.01, 0.0), (0.01, 0.02, 0.05), (0.0, 1.0, 0.0), np.radians(20))
    T = np.stack([make_transform(None, [0.0, 0.0, 0.01])] * 4 + [make_transform(None, [1, 0, 0])])
    a = np.radians(19.0)
    contacts = np.array(
        [
            [[0, -0.01, 0.01], [0, 0.01, 0.01]],  # along y
            [[0, 0.01, 0.01], [0, -0.01, 0.01]],  # along -y
            [[0, -np.cos(a) * 0.01, -np.sin(a) * 0.01], [0, np.cos(a) * 0.01, np.sin(a) * 0.01]],
            [[-0.01, 0, 0.01], [0.01, 0, 0.01]],  # along x: not admitted
            [[1, -0.01, 0], [1, 0.01, 0]],  # along y, outside the box
        ]
    )
    grasps = SimpleNamespace(T_object_tcp=T, contacts=contacts)
    assert region.admits(grasps).tolist() == [True, True, True, False, False]
    assert GraspRegion(region.lower, region.upper).admits(grasps).tolist() == [True] * 4 + [False]
    assert region.key() != GraspRegion(region.lower, region.upper).key()
    with pytest.raises(InputError, match="not all zero"):
        GraspRegion(region.lower, region.upper, (0.0, 0.0, 0.0))
