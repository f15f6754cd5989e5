import numpy as np
import pytest
from shapely.geometry import Polygon

from planner.errors import GeometryError
from planner.geometry import configuration_space, inflate_convex, normalize_polygon


def test_normalize_orientation_and_collinear():
    cw = [[0, 0], [0, 2], [2, 2], [2, 0]]
    p = normalize_polygon(cw, "o")
    assert Polygon(p).exterior.is_ccw
    q = normalize_polygon([[0, 0], [1, 0], [2, 0], [2, 2], [0, 2], [0, 0]], "o")
    assert len(q) == 4


@pytest.mark.parametrize(
    ("pts", "needle"),
    [
        ([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]], "non-convex"),
        ([[0, 0], [2, 2], [2, 0], [0, 2]], "self-intersecting"),
        ([[0, 0], [1, 1], [2, 2]], "degenerate"),
        ([[0, 0], [1, 0]], "degenerate"),
        ([[0, 0], [0, 0], [0, 0]], "degenerate"),
    ],
)
def test_bad_polygons(pts, needle):
    with pytest.raises(GeometryError, match=needle):
        normalize_polygon(pts, "obstacle 4")


def test_inflation_is_the_mitred_shapely_buffer():
    tri = normalize_polygon([[0, 0], [4, 0], [2, 1]], "o")  # sharp corners get bevelled
    inf = inflate_convex(tri, 0.35)
    ref = Polygon(tri).buffer(0.35, join_style="mitre", mitre_limit=2.0)
    assert Polygon(inf).symmetric_difference(ref).area < 1e-9
    assert len(inf) > 3


def test_merged_groups_and_corners():
    a = normalize_polygon([[2, 2], [4, 2], [4, 4], [2, 4]], "a")
    b = a + [2.5, 0.0]  # 0.5 m gap, closed by a 0.35 m inflation on both sides
    cs = configuration_space((10.0, 10.0), [a, b], 0.35)
    assert len(cs.union.geoms) == 1
    assert len(cs.merged_groups) == 1
    # the merged union is a rectangle: four convex corners
    assert len(cs.corners) == 4
    assert cs.point_clearance(np.array([[4.25, 3.0]]))[0] < 0
    assert cs.point_clearance(np.array([[1.0, 1.0]]))[0] == pytest.approx(0.65)


def test_free_part_tells_walled_off_points_apart():
    """A wall across the workspace splits the free space in two parts."""
    wall = np.array([[4.8, 0.0], [5.2, 0.0], [5.2, 6.0], [4.8, 6.0]])
    cs = configuration_space((10.0, 6.0), [wall], 0.3)
    left, right, other_left = (
        cs.free_part([2.0, 3.0]),
        cs.free_part([8.0, 3.0]),
        cs.free_part([1.0, 1.0]),
    )
    assert left >= 0 and right >= 0 and left != right and other_left == left
    assert cs.free_part([5.0, 3.0]) == -1  # inside the wall
