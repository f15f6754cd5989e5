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


def fuzz_team(name, obstacles, robots, *, model=None, **sections):
    """A scenario document like those of ``bench/fuzz.py``: a random team on 24 x 16 m.

    ``obstacles`` and ``robots`` are (count, seed) of the random obstacles (spacing
    1 m) and of the random connected team; ``sections`` are further top-level keys
    (``communication``, ``planner``, ``faults``...). ``simulation.max_time`` is 90 s
    unless given.
    """
    doc = {
        "name": name,
        "workspace": {"size": [24.0, 16.0]},
        "random_obstacles": {"count": obstacles[0], "seed": obstacles[1], "spacing": 1.0},
        "random_robots": {"count": robots[0], "seed": robots[1], "connected": True},
        "simulation": {"max_time": 90},
    }
    if model is not None:
        doc["robot_defaults"] = {"model": model, "max_velocity": 1.0}
    doc.update(sections)
    return doc


def sight_team(seed, name=None, **planner):
    """A random 5-robot line-of-sight team like seed ``seed`` of ``bench/planner.py
    --sight``: 12 obstacles (seed ``seed``), robots seeded ``seed + 3``, range 10 m,
    holonomic, connectivity on; ``planner`` adds to or overrides its section."""
    return fuzz_team(
        name or f"los-{seed}",
        (12, seed),
        (5, seed + 3),
        model="holonomic",
        communication={"range": 10.0, "line_of_sight": True},
        planner={"connectivity": True, **planner},
    )


def untethered_team():
    """Fuzz seed 289: 5 robots with line of sight whose only link to r5 at the start
    (from r1) grazes an obstacle within the planner's margin: no order keeps a tether."""
    return sight_team(289, "fuzz-289", time_budget=30.0, headway=0.4)


def at_range_team(gap):
    """Three robots in a row whose goals spread out to ``gap`` apart, range 6 m (a document)."""
    return {
        "name": "at-range",
        "workspace": {"size": [30.0, 12.0]},
        "obstacles": [[[12.0, 2.0], [15.0, 2.0], [15.0, 5.0], [12.0, 5.0]]],
        "robots": [
            {"name": "r1", "start": [2.0, 8.0], "goal": [20.0, 8.0]},
            {"name": "r2", "start": [4.0, 8.0], "goal": [20.0 + gap, 8.0]},
            {"name": "r3", "start": [6.0, 8.0], "goal": [20.0 - gap, 8.0]},
        ],
        "communication": {"range": 6.0},
        "planner": {"connectivity": True, "time_budget": 5.0},
    }
