"""The contact gate: a run with MuJoCo's collision stage switched off while no
contact can occur is the same run, step for step, and still sees every contact."""

import math

import mujoco
import numpy as np
import pytest
import shapely

from mrpp_mj.executor import Executor, ExecutorSettings
from mrpp_mj.gate import MAX_NODES, RESOLUTION, ContactGate, clearance_table, table_resolution
from mrpp_mj.scenario import load_scenario, parse_scenario
from mrpp_mj.team import Team
from mrpp_mj.world import build_world
from planner.plan import Plan, RobotPlan
from planner.prioritized import PrioritizedPlanner
from planner.timing import TimedPath


def _both(sc, plan, **kw):
    world = build_world(sc)
    runs = {}
    for gate in (True, False):
        ex = Executor(world, plan, ExecutorSettings(contact_gate=gate, **kw))
        runs[gate] = (ex, ex.run())
    return runs


def _same(runs):
    (ga, a), (gb, b) = runs[True], runs[False]
    for key in ("t", "pos", "yaw", "lambda2"):
        assert np.array_equal(a.arrays[key], b.arrays[key], equal_nan=True), key
    assert a.summary["collisions"] == b.summary["collisions"]
    assert [e["kind"] for e in ga.events.events] == [e["kind"] for e in gb.events.events]


def test_gated_run_is_the_same_run():
    sc = load_scenario("random-10")
    plan = PrioritizedPlanner(sc.problem, sc.name).plan(order=sc.problem.names)
    runs = _both(sc, plan)
    _same(runs)
    ex, res = runs[True]
    assert res.success
    assert ex.gated_ticks > 0.9 * ex.tick  # the planned clearance keeps contacts far
    assert runs[False][0].gated_ticks == 0
    # the run's own model: the flag does not leak into the world's
    assert not ex.world.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_gate_sees_a_collision_and_a_push():
    sc = parse_scenario(
        {
            "name": "crash",
            "workspace": {"size": [10.0, 6.0]},
            "obstacles": [[[4.0, 1.0], [6.0, 1.0], [6.0, 5.0], [4.0, 5.0]]],
            "robots": [
                {"name": "a", "start": [1.0, 3.0], "goal": [9.0, 3.0]},
                {"name": "b", "start": [1.0, 5.2], "goal": [2.0, 5.2]},
            ],
            "simulation": {"max_time": 12},
            # b is pushed into the north wall
            "faults": [{"kind": "push", "robot": "b", "at": 1.0, "impulse": [0.0, 30.0]}],
        }
    )
    motions = [
        # a, wrongly, straight through the obstacle
        TimedPath.build(np.array([r.start, r.goal]), [0.0], r.limits)
        for r in sc.problem.robots
    ]
    plan = Plan(
        sc.problem,
        ("a", "b"),
        tuple(
            RobotPlan(r.name, r.radius, (0, 1), m)
            for r, m in zip(sc.problem.robots, motions, strict=True)
        ),
    )
    runs = _both(sc, plan, monitor=False)
    _same(runs)
    ex, res = runs[True]
    assert not res.success
    hits = [e for e in ex.events.events if e["kind"] == "collision"]
    assert {tuple(h["robots"]) for h in hits} == {("a",), ("b",)}
    assert 0 < ex.gated_ticks < ex.tick


def test_clearance_table_is_a_tight_lower_bound():
    sc = load_scenario("random-25")
    world = build_world(sc)
    table = clearance_table(world)
    w, h = sc.problem.world.size
    rng = np.random.default_rng(3)
    pts = rng.uniform([0, 0], [w, h], size=(4000, 2))
    obstacles = shapely.MultiPolygon([shapely.Polygon(p) for p in sc.problem.world.obstacles])
    exact = np.minimum(
        shapely.distance(shapely.points(pts), obstacles),
        np.minimum.reduce([pts[:, 0], w - pts[:, 0], pts[:, 1], h - pts[:, 1]]),
    )
    idx = np.rint(pts / RESOLUTION).astype(int)
    got = table[idx[:, 0], idx[:, 1]]
    near = exact < 2.5  # the table stops at its cap
    assert (got <= exact + 1e-12).all()
    assert (got[near] >= exact[near] - 2 * RESOLUTION).all()


def test_safe_ticks_bound_the_worst_motion():
    sc = load_scenario("paper-s1")
    world = build_world(sc)
    team = Team.from_world(world)
    gate = ContactGate.for_world(world, world.model, team, 5)
    assert gate is not None
    pos = np.array([r.start for r in sc.problem.robots], dtype=float)
    rng = np.random.default_rng(0)
    for _ in range(200):
        vel = rng.normal(size=pos.shape)
        k = gate.safe_ticks(pos, vel)
        # worst case: full acceleration along the velocity for k ticks of 5 steps
        n = 5 * k
        dt = gate.timestep
        reach = n * dt * np.linalg.norm(vel, axis=1) + gate.accel * dt * dt * n * (n + 1) / 2
        static = clearance_table(world)[tuple(np.rint(pos / RESOLUTION).astype(int).T)]
        assert (reach < static - team.radius).all()
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1) - team.radius * 2
        np.fill_diagonal(gaps, np.inf)
        assert (reach[:, None] + reach[None] < gaps).all()
    # two robots touching: no tick is safe
    assert gate.safe_ticks(np.array([[5.0, 6.0], [5.5, 6.0], [9.0, 1.0]]), np.zeros((3, 2))) == 0


@pytest.mark.parametrize("model", ["diff_drive"])
def test_no_gate_where_other_contacts_matter(model):
    sc = load_scenario("paper-s1").with_model(model)
    world = build_world(sc)
    assert ContactGate.for_world(world, world.model, Team.from_world(world), 5) is None


def test_a_failed_robot_does_not_change_the_world():
    sc = load_scenario("faults-failure")
    world = build_world(sc)
    before = world.model.dof_damping.copy()
    plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    Executor(world, plan, ExecutorSettings(monitor=False)).run()
    assert np.array_equal(world.model.dof_damping, before)


def test_a_large_world_gets_a_coarser_table_that_still_bounds_from_below():
    sc = parse_scenario(
        {
            "name": "large",
            "workspace": {"size": [400.0, 300.0]},
            "obstacles": [[[100.0, 100.0], [104.0, 100.0], [102.0, 103.0]]],
            "robots": [
                {"name": "a", "start": [10.0, 10.0], "goal": [390.0, 290.0]},
                {"name": "b", "start": [10.0, 15.0], "goal": [390.0, 285.0]},
            ],
        }
    )
    world = build_world(sc)
    res = table_resolution((400.0, 300.0))
    assert res > RESOLUTION
    gate = ContactGate.for_world(world, world.model, Team.from_world(world), 5)
    assert gate is not None and gate.resolution == res
    assert gate.table.size <= 1.01 * MAX_NODES
    rng = np.random.default_rng(1)
    pts = np.concatenate(
        [rng.uniform([95, 95], [110, 110], (500, 2)), rng.uniform([0, 0], [400, 300], (500, 2))]
    )
    tri = shapely.Polygon(sc.problem.world.obstacles[0])
    exact = np.minimum(
        shapely.distance(shapely.points(pts), tri),
        np.minimum.reduce([pts[:, 0], 400 - pts[:, 0], pts[:, 1], 300 - pts[:, 1]]),
    )
    idx = np.rint(pts / res).astype(int)
    assert (gate.table[idx[:, 0], idx[:, 1]] <= exact + 1e-12).all()
    assert gate.safe_ticks(np.array([[10.0, 10.0], [10.0, 15.0]]), np.zeros((2, 2))) > 0


@pytest.mark.parametrize("size", [(1e6, 12.0), (12.0, 1e6), (1e6, 0.01), (1e6, 1e6), (18.0, 12.0)])
def test_the_clearance_table_stays_small_whatever_the_aspect(size):
    # a 1e21 x 12 m workspace asked for 1e13 nodes along its long side (72 TiB)
    res = table_resolution(size)
    nodes = (math.ceil(size[0] / res) + 1) * (math.ceil(size[1] / res) + 1)
    assert nodes <= 2 * MAX_NODES + 1
    if size == (18.0, 12.0):
        assert res == RESOLUTION  # a small workspace keeps the fine table
