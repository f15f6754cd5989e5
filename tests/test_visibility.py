import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.geometry import configuration_space
from planner.visibility import visibility_graph, visibility_matrix
from planner.worldgen import random_obstacles

from .conftest import free_points


def _truth(cs, pts):
    n = len(pts)
    iu, ju = np.triu_indices(n, 1)
    lines = shapely.linestrings(np.stack([pts[iu], pts[ju]], axis=1))
    ok = ~shapely.relate_pattern(lines, cs.union, "T********")
    m = np.zeros((n, n), dtype=bool)
    m[iu, ju] = ok
    return m | m.T


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    spacing=st.sampled_from([0.0, 0.3, 0.8]),
    inflation=st.sampled_from([0.2, 0.35, 0.6]),
)
def test_graph_matches_exact_shapely_visibility(seed, spacing, inflation):
    obs = random_obstacles((18.0, 12.0), 7, seed, spacing=spacing)
    cs = configuration_space((18.0, 12.0), obs, inflation)
    rng = np.random.default_rng(seed)
    pts = free_points(cs, rng, 6)
    g = visibility_graph(cs, pts, ("extra",) * 6, ("",) * 6)
    truth = _truth(cs, g.points)
    mine = g.adjacency.toarray() > 0
    np.fill_diagonal(truth, False)
    assert np.array_equal(mine, truth)


def test_no_edge_crosses_an_interior(small_world):
    _, cs = small_world
    g = visibility_graph(cs)
    e = g.edges
    lines = shapely.linestrings(np.stack([g.points[e[:, 0]], g.points[e[:, 1]]], axis=1))
    shrunk = cs.union.buffer(-1e-7)
    assert not np.any(shapely.intersects(lines, shrunk))
    # obstacle edges themselves are graph edges (segments may touch boundaries)
    assert g.n_edges > 2 * len(cs.inflated)


def test_collinear_and_touching():
    # three squares in a row: corners are collinear along their top and bottom edges
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    obs = [sq + [2, 2], sq + [4, 2], sq + [6, 2]]
    cs = configuration_space((10.0, 6.0), obs, 0.25)
    g = visibility_graph(cs)
    truth = _truth(cs, g.points)
    np.fill_diagonal(truth, False)
    assert np.array_equal(g.adjacency.toarray() > 0, truth)
    # a segment grazing a corner is visible, one cutting a corner is not
    a, b = np.array([[1.0, 3.25]]), np.array([[9.0, 3.25]])
    assert visibility_matrix(a, b, cs.pieces)[0, 0]
    assert not visibility_matrix(a, b - [0, 0.01], cs.pieces)[0, 0]


def test_targets_straight_left_at_the_same_height_are_tested():
    """Regression: a cone wrapping past ±π must contain a target at exactly π."""
    from planner.geometry import ConvexPieces

    # regular 16-gon; its two corners at the same height see each other only through it
    ang = (np.arange(16) + 0.5) * 2 * np.pi / 16
    poly = np.stack([np.cos(ang), np.sin(ang)], axis=1) + [5.0, 5.0]
    pieces = ConvexPieces.from_polygons([poly])
    a, b = poly[1], poly[6]  # same y up to rounding: make it exact
    b = np.array([b[0], a[1]])
    a = np.array([a[0], a[1]])
    for src, tgt in ((a, b), (b, a)):
        assert not visibility_matrix(src[None], tgt[None], pieces)[0, 0]
    # and a target at exactly π outside the obstacle's shadow stays visible
    free = np.array([[8.0, 9.0]])
    far = np.array([[2.0, 9.0]])
    assert visibility_matrix(free, far, pieces)[0, 0]


def test_a_batch_of_sources_sees_what_each_source_sees_alone():
    """Regression (replanning fuzz seed 960): a failed robot's 16-gon, inflated, has
    corners at the same height on both sides; from the right one the left one lies at
    -π + δ (δ from rounding). Sources are tested in batches, their angles offset per
    row, and in some rows the offset rounded the target onto -π, where the wrapped
    cone's second part began: the chord through the obstacle was an edge, and every
    replan failed the checker. Every row of a batch now gives each source's own
    answer, and the graph is shapely's."""
    ang = (np.arange(16) + 0.5) * 2 * np.pi / 16
    robot = np.stack([np.cos(ang), np.sin(ang)], axis=1) * 0.25 + [7.5399, 3.4361]
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cs = configuration_space((24.0, 16.0), [robot, square + [2.0, 2.0]], 0.25)
    g = visibility_graph(cs)
    truth = _truth(cs, g.points)
    np.fill_diagonal(truth, False)
    assert np.array_equal(g.adjacency.toarray() > 0, truth)
    pts = g.points
    alone = np.array([visibility_matrix(p[None], pts, cs.pieces)[0] for p in pts])
    for lo in range(len(pts)):  # the same source in every row of a batch
        batch = visibility_matrix(pts[lo:], pts, cs.pieces)
        assert np.array_equal(batch, alone[lo:]), lo


def test_edges_near_points_and_joined_without_them(small_world):
    """``edges_near`` equals shapely distances; removing every edge near the points
    around one vertex cuts it off, removing none keeps the graph connected."""
    _, cs = small_world
    g = visibility_graph(cs)
    rng = np.random.default_rng(2)
    pts = free_points(cs, rng, 5)
    dist = rng.uniform(0.2, 1.5, 5)
    near = g.edges_near(pts, dist)
    e = g.edges
    lines = shapely.linestrings(np.stack([g.points[e[:, 0]], g.points[e[:, 1]]], axis=1))
    for p, d, row in zip(pts, dist, near, strict=True):
        assert np.array_equal(row, shapely.distance(lines, shapely.points(p)) < d)
    assert g.joined(0, g.n_vertices - 1, np.zeros(g.n_edges, bool))
    cut = (e == 0).any(axis=1)  # every edge at vertex 0
    assert not g.joined(0, 1, cut)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    spacing=st.sampled_from([0.0, 0.3, 0.8]),
    n_extra=st.sampled_from([1, 7, 40, 150]),
)
def test_graph_grown_from_a_base_equals_a_full_build(seed, spacing, n_extra):
    obs = random_obstacles((18.0, 12.0), 9, seed, spacing=spacing)
    cs = configuration_space((18.0, 12.0), obs, 0.35)
    rng = np.random.default_rng(seed)
    pts, extra = free_points(cs, rng, 6), free_points(cs, rng, n_extra)
    kinds, labels = ("start", "goal") * 3, ("a", "a", "b", "b", "c", "c")
    base = visibility_graph(cs, pts, kinds, labels)
    full = visibility_graph(cs, pts, kinds, labels, extra)
    grown = visibility_graph(cs, pts, kinds, labels, extra, base=base)
    assert np.array_equal(grown.points, full.points) and grown.kinds == full.kinds
    assert (grown.adjacency != full.adjacency).nnz == 0
    # a base of another space is not reused (and the result is still right)
    other = visibility_graph(configuration_space((18.0, 12.0), obs, 0.2), pts, kinds, labels)
    again = visibility_graph(cs, pts, kinds, labels, extra, base=other)
    assert (again.adjacency != full.adjacency).nnz == 0


def test_a_start_or_goal_inside_an_obstacle_gets_no_edges():
    """Replanning turns a failed robot into an obstacle, which may cover another robot's
    goal. Such a point used to see out through the boundary it never crosses (fuzz seed
    119: a plan through it failed the checker ten times until the mission gave up); now
    it has no edges, and the robot whose goal it is is unreachable, with the depth."""
    from planner.errors import Unreachable
    from planner.prioritized import PrioritizedPlanner
    from planner.problem import PlannerSettings, Problem, RobotSpec, World

    box = np.array([[4.0, 2.0], [6.0, 2.0], [6.0, 4.0], [4.0, 4.0]])
    cs = configuration_space((10.0, 6.0), [box], 0.35)
    pts = np.array([[1.0, 3.0], [5.0, 3.2], [9.0, 3.0], [8.0, 1.0]])
    g = visibility_graph(cs, pts, ("start", "goal", "start", "goal"), ("a", "a", "b", "b"))
    assert g.adjacency[1].nnz == 0  # a's goal, inside the box: isolated
    assert g.adjacency[0].nnz > 0 and g.adjacency[2, 3] > 0
    prob = Problem(
        World((10.0, 6.0), (box,)),
        (RobotSpec("a", (1.0, 3.0), (5.0, 3.2)), RobotSpec("b", (9.0, 3.0), (8.0, 1.0))),
        settings=PlannerSettings(connectivity=False),
    )
    with pytest.raises(Unreachable, match=r"robot a: its goal lies 1\.150 m deep inside"):
        PrioritizedPlanner(prob).plan("given")
