import numpy as np
import pytest

from planner.geometry import configuration_space
from planner.worldgen import random_obstacles


@pytest.fixture
def small_world():
    obs = random_obstacles((18.0, 12.0), 6, 3, spacing=0.8)
    return obs, configuration_space((18.0, 12.0), obs, 0.35)


def free_points(cs, rng, n):
    xmin, ymin, xmax, ymax = cs.bounds
    out = []
    while len(out) < n:
        p = rng.uniform([xmin, ymin], [xmax, ymax], (4 * n, 2))
        out.extend(p[cs.point_clearance(p) > 1e-3])
    return np.array(out[:n])
