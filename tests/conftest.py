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


def untethered_team(gap=5e-6):
    """Fuzz seed 289: 5 robots with line of sight whose only link to r5 at the start
    (from r1) passes 1.6 mm from obstacle 7, moved (resolved, as a document) to pass
    ``gap`` from it (None: as drawn). Within the searches' margin (9.4 µm since stop 39,
    0.02 m before) no order keeps a tether."""
    from shapely.geometry import LineString, Polygon
    from shapely.ops import nearest_points

    from mrpp_mj.scenario import parse_scenario

    doc = sight_team(289, "fuzz-289", time_budget=30.0, headway=0.4)
    if gap is None:
        return doc
    doc = parse_scenario(doc, "fuzz-289").to_dict()
    starts = {r["name"]: r["start"] for r in doc["robots"]}
    link = LineString([starts["r1"], starts["r5"]])
    obstacle = np.asarray(doc["obstacles"][7], dtype=float)
    near_obstacle, near_link = nearest_points(Polygon(obstacle), link)
    shift = np.subtract(near_link.coords[0], near_obstacle.coords[0])
    dist = float(np.linalg.norm(shift))
    doc["obstacles"][7] = (obstacle + shift * (dist - gap) / dist).tolist()
    return doc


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


def swap_team(budget=10.0):
    """Four robots whose starts and goals are chains in other orders: no tether-compatible
    order (a document).

    Starts a-b-c-d and goals b-d-a-c, 3 m apart in a row under a 5 m range (only
    neighbours in range), the goals 4 m beyond the starts: no two robots are in range
    of each other at both their starts and their goals, so no priority order keeps
    the sequential tether, while the relay search crawls the team there.
    """
    xs = [2.0, 5.0, 8.0, 11.0]
    goal_x = {"b": xs[0], "d": xs[1], "a": xs[2], "c": xs[3]}
    return {
        "name": "swap",
        "workspace": {"size": [13.0, 8.0]},
        "robots": [
            {"name": n, "start": [x, 2.0], "goal": [goal_x[n], 6.0]}
            for n, x in zip("abcd", xs, strict=True)
        ],
        "communication": {"range": 5.0},
        "planner": {"connectivity": True, "time_budget": budget},
    }
