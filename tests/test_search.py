import numpy as np
import pytest
from extremitypathfinder import PolygonEnvironment

from planner.geometry import configuration_space
from planner.search import astar, dijkstra, point_to_point
from planner.visibility import visibility_graph
from planner.worldgen import random_obstacles

from .conftest import free_points


@pytest.mark.parametrize("seed", range(12))
def test_lengths_equal_extremitypathfinder(seed):
    size = (24.0, 16.0)
    obs = random_obstacles(size, 10, seed, spacing=0.8)
    cs = configuration_space(size, obs, 0.35)
    g = visibility_graph(cs)
    env = PolygonEnvironment()
    xmin, ymin, xmax, ymax = cs.bounds
    env.store(
        [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)],
        [[tuple(p) for p in o[::-1]] for o in cs.inflated],
        validate=False,
    )
    rng = np.random.default_rng(seed)
    pts = free_points(cs, rng, 16)
    for s, t in zip(pts[:8], pts[8:], strict=True):
        ours = point_to_point(g, s, t)
        _, ref = env.find_shortest_path(tuple(s), tuple(t))
        if ours is None:
            assert ref is None or not np.isfinite(ref)
            continue
        assert ours[1] == pytest.approx(ref, rel=1e-6)
        # the waypoints' length is the reported length
        assert np.linalg.norm(np.diff(ours[0], axis=0), axis=1).sum() == pytest.approx(ours[1])


@pytest.mark.parametrize("seed", range(8))
def test_astar_equals_dijkstra(seed):
    obs = random_obstacles((18.0, 12.0), 8, seed, spacing=0.5)
    g = visibility_graph(configuration_space((18.0, 12.0), obs, 0.35))
    rng = np.random.default_rng(seed)
    for a, b in rng.integers(0, g.n_vertices, (20, 2)):
        d, s = dijkstra(g, int(a), int(b)), astar(g, int(a), int(b))
        assert (d is None) == (s is None)
        if d is not None:
            assert s.length == pytest.approx(d.length, rel=1e-12, abs=1e-12)
