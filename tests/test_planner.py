import itertools
import math
import time
from typing import Any

import numpy as np
import pytest

from mrpp_mj.resources import bundled_scenarios
from mrpp_mj.scenario import load_scenario
from planner import orders, rounds
from planner.connectivity import communication_weights, lambda2_series
from planner.errors import PlanningFailed
from planner.geometry import normalize_polygon
from planner.prioritized import PrioritizedPlanner
from planner.problem import (
    CommunicationSpec,
    KinematicLimits,
    PlannerSettings,
    Problem,
    RobotSpec,
    World,
)
from planner.timing import segment_duration
from planner.verify import verify_plan, verify_plan_json


def _problem(robots, obstacles=(), size=(12.0, 8.0), comm=8.0, connectivity=False):
    obs = tuple(normalize_polygon(o, "o") for o in obstacles)
    return Problem(
        World(size, obs),
        tuple(robots),
        CommunicationSpec(range=comm),
        PlannerSettings(connectivity=connectivity, order="given"),
    )


def _check(plan):
    res = verify_plan(plan)
    assert res.ok, res.violations
    sep = plan.metrics()["min_separation_slack"]
    assert sep >= -1e-9
    return res


def test_head_on_swap_in_open_space():
    p = _problem([RobotSpec("a", (1.0, 4.0), (11.0, 4.0)), RobotSpec("b", (11.0, 4.0), (1.0, 4.0))])
    plan = PrioritizedPlanner(p).plan()
    _check(plan)
    # b cannot drive straight through a: it detours or waits
    assert len(plan.robot("b").waypoints) > 2 or plan.robot("b").arrival_time > 15


def test_crossing_and_following():
    robots = [
        RobotSpec("a", (1.0, 4.0), (11.0, 4.0)),
        RobotSpec("b", (6.0, 1.0), (6.0, 7.0)),  # crosses a's path
        RobotSpec("c", (2.0, 5.2), (10.0, 5.2)),  # runs beside/behind a
    ]
    plan = PrioritizedPlanner(_problem(robots)).plan()
    _check(plan)


def test_corridor_needs_waiting():
    # a narrow gap between two walls: only one robot fits at a time
    obstacles = [
        [[5.0, 0.0], [7.0, 0.0], [7.0, 3.6], [5.0, 3.6]],
        [[5.0, 4.4], [7.0, 4.4], [7.0, 8.0], [5.0, 8.0]],
    ]
    robots = [
        RobotSpec("a", (1.0, 4.0), (11.0, 4.0), radius=0.2),
        RobotSpec("b", (11.0, 4.0), (1.0, 4.0), radius=0.2),
    ]
    p = _problem(robots, obstacles)
    p = Problem(
        p.world,
        p.robots,
        p.communication,
        PlannerSettings(clearance=0.05, order="given", connectivity=False),
    )
    plan = PrioritizedPlanner(p).plan()
    _check(plan)
    a, b = plan.robot("a"), plan.robot("b")
    # the second robot enters the corridor only after the first has left it
    assert b.arrival_time > a.arrival_time


def test_connectivity_tether_keeps_team_connected():
    slow = KinematicLimits(max_velocity=0.3)
    robots = [
        RobotSpec("a", (1.0, 1.0), (11.0, 1.0), limits=slow),
        RobotSpec("b", (1.0, 4.0), (9.0, 4.0)),
    ]
    off = PrioritizedPlanner(_problem(robots, comm=4.0)).plan()
    assert off.metrics()["min_lambda2"] == 0.0  # b races ahead of the slow a
    on = PrioritizedPlanner(_problem(robots, comm=4.0, connectivity=True)).plan(order="auto")
    _check(on)
    assert on.metrics()["min_lambda2"] > 0.0
    assert on.order[0] == "a"  # the slow robot leads, b waits for it
    assert on.robot("b").arrival_time > off.robot("b").arrival_time + 5


def test_a_given_order_whose_prefix_is_disconnected_at_the_start_says_so():
    """a and c start out of range of each other, b links them: the order a, c, b cannot
    tether c at t=0, and the failure says that (not a vague "start not safe")."""
    robots = [
        RobotSpec("a", (1.0, 4.0), (1.0, 6.0)),
        RobotSpec("b", (4.0, 4.0), (4.0, 6.0)),
        RobotSpec("c", (7.0, 4.0), (7.0, 6.0)),
    ]
    pl = PrioritizedPlanner(_problem(robots, comm=4.0, connectivity=True))
    with pytest.raises(PlanningFailed, match="at t=0 its start is out of communication range"):
        pl.plan(order=("a", "c", "b"))
    _check(pl.plan(order=("a", "b", "c")))


def test_infeasible_is_reported():
    # goal walled in
    obstacles = [[[8.0, 0.0], [9.0, 0.0], [9.0, 8.0], [8.0, 8.0]]]
    p = _problem([RobotSpec("a", (1.0, 4.0), (11.0, 4.0))], obstacles)
    with pytest.raises(PlanningFailed, match="not reachable"):
        PrioritizedPlanner(p).plan()


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_bundled_scenarios_plan_and_verify(name):
    sc = load_scenario(name)
    if len(sc.problem.robots) > 12:
        pytest.skip("large scenario: covered by bench/planner.py")
    planner = PrioritizedPlanner(sc.problem, sc.name)
    plan = planner.plan()
    _check(plan)
    doc = plan.to_json(0.05)
    t = np.asarray(doc["robots"][0]["samples"]["t"])
    assert t[0] == 0.0 and t[-1] == pytest.approx(doc["metrics"]["makespan"], abs=1e-12)
    assert np.allclose(np.diff(t)[:-1], 0.05)
    for r in doc["robots"]:
        assert r["samples"]["t"] == doc["robots"][0]["samples"]["t"]
        wp = np.asarray(r["waypoints"])
        assert r["length"] == pytest.approx(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum())
        assert [r["samples"]["x"][-1], r["samples"]["y"][-1]] == pytest.approx(r["goal"])
    assert verify_plan_json(doc, sc.problem).ok
    if sc.problem.settings.connectivity:
        assert doc["metrics"]["min_lambda2"] > sc.problem.communication.min_lambda2


@pytest.mark.parametrize("headway", [0.0, 0.6])
@pytest.mark.parametrize("order", [("lead", "follow"), ("follow", "lead")])
def test_time_headway_grows_the_gap_with_speed(headway, order):
    """A follower keeps separation + headway * speed behind its leader, up to where it
    stops anyway (the end of its segment), whichever of the two is planned first."""
    from dataclasses import replace

    slow = KinematicLimits(max_velocity=0.4)
    robots = [
        RobotSpec("lead", (3.0, 4.0), (15.0, 4.0), limits=slow),
        RobotSpec("follow", (1.5, 4.0), (13.5, 4.0)),
    ]
    p = _problem(robots, size=(17.0, 8.0))
    p = replace(p, settings=replace(p.settings, headway=headway))
    plan = PrioritizedPlanner(p).plan(order)
    _check(plan)
    need = 2 * 0.25 + p.settings.clearance
    slack = _braking_slack(plan, 0.6, need)
    if headway:
        assert slack >= -1e-6
    elif order == ("lead", "follow"):  # without headway it tails as closely as it may
        assert slack < -0.1


def _braking_slack(plan, headway, need):
    """Least distance, less ``need``, from a robot to where another one moving at speed v
    may still go while it brakes (``headway * v`` ahead, up to its segment's end)."""
    t = plan.time_grid(0.01)
    least = np.inf
    for x in plan.robots:
        m = x.motion
        vel = m.velocity(t)
        speed = np.linalg.norm(vel, axis=1)
        arc = m.arc(t)
        cum = m.cumulative
        seg_end = cum[np.minimum(np.searchsorted(cum, arc, side="right"), len(cum) - 1)]
        room = np.minimum(headway * speed, np.maximum(seg_end - arc, 0.0))
        u = vel / np.maximum(speed, 1e-12)[:, None]
        a = m.position(t)
        for y in plan.robots:
            if y is x:
                continue
            q = y.motion.position(t) - a
            along = np.clip(np.sum(q * u, axis=1), 0.0, room)
            d = np.linalg.norm(q - along[:, None] * u, axis=1)
            least = min(least, float(np.min(d - need)))
    return least


def test_time_headway_is_room_ahead_not_around():
    """Braking room lies ahead of a moving robot: two robots starting side by side drive
    off in parallel lanes at the bare separation, each at its time alone (a headway
    around them, as before, held the second back until the first was a headway ahead),
    and still keep each other's braking room."""
    from dataclasses import replace

    need = 2 * 0.25 + 0.1
    robots = [
        RobotSpec("a", (2.0, 4.0), (14.0, 4.0)),
        RobotSpec("b", (2.0, 4.0 + need + 0.02), (14.0, 4.0 + need + 0.02)),
    ]
    p = _problem(robots, size=(17.0, 8.0))
    p = replace(p, settings=replace(p.settings, headway=0.6))
    pl = PrioritizedPlanner(p)
    plan = pl.plan("given")
    _check(plan)
    solo = pl.solo_arrivals()
    for r in plan.robots:
        assert len(r.waypoints) == 2  # straight on
        assert r.arrival_time == pytest.approx(solo[r.name], abs=1e-9)
    assert _braking_slack(plan, 0.6, need) >= -1e-6


def _sight_problem(line_of_sight):
    """The bundled ``line-of-sight`` team, with or without line of sight."""
    from dataclasses import replace

    prob = load_scenario("line-of-sight").problem
    comm = replace(prob.communication, line_of_sight=line_of_sight)
    return replace(prob, communication=comm, settings=replace(prob.settings, order="given"))


def test_line_of_sight_tether_keeps_links_unblocked():
    """With line_of_sight the team stays connected counting only unblocked links;
    planned on range alone, the same team loses line-of-sight connectivity."""
    from planner.connectivity import connected_stack
    from planner.sight import links_blocked

    def los_disconnected(plan, problem):
        pos = plan.positions(plan.time_grid(0.01))
        d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
        linked = (d <= problem.communication.range) & ~links_blocked(pos, problem.world.obstacles)
        return int((~connected_stack(linked)).sum())

    for los in (False, True):
        prob = _sight_problem(los)
        plan = PrioritizedPlanner(prob).plan()
        _check(plan)
        if los:
            assert los_disconnected(plan, prob) == 0
            assert plan.metrics()["min_lambda2"] > 0
        else:
            assert los_disconnected(plan, prob) > 50


def test_sight_of_a_segment_past_a_convex_obstacle_matches_shapely():
    """The compiled line-of-sight pass leaves exactly the part of a segment not hidden
    by the obstacle, seen from a point outside it."""
    from shapely.geometry import LineString, Point, Polygon

    from planner.kernels import sight_pieces
    from planner.sight import Sight, links_blocked

    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(40):
        ang = np.sort(rng.uniform(0, 2 * np.pi, int(rng.integers(3, 8))))
        poly = Polygon(rng.uniform(4, 6, 2) + np.stack([np.cos(ang), np.sin(ang)], 1)).convex_hull
        if poly.area < 0.1:
            continue
        sight = Sight.build([np.asarray(poly.exterior.coords)[:-1]])
        p = rng.uniform(0, 10, 2)
        if poly.buffer(1e-6).contains(Point(p)):
            continue
        a, b = rng.uniform(0, 10, (2, 2))
        length = float(np.linalg.norm(b - a))
        u = (b - a) / length
        _, lo, hi = sight_pieces(
            p[None], a[None], u[None], np.array([length]), np.array([0.0]), np.array([length]),
            sight.vertices, sight.count, sight.normals, sight.centroid, sight.box, sight.radius,
        )  # fmt: skip
        for s in np.linspace(0, length, 200):
            x = a + s * u
            hidden = LineString([p, x]).intersection(poly).length > 1e-9
            seen = bool(((lo - 1e-6 <= s) & (s <= hi + 1e-6)).any())
            deep = bool(((lo + 1e-6 < s) & (s < hi - 1e-6)).any())
            if hidden:
                assert not deep, f"{s} reported seen but hidden"
            else:
                assert seen, f"{s} reported hidden but seen"
            checked += 1
        ends = np.array([[p, x] for x in (a, b)])
        ref = [LineString(e).intersection(poly).length > 1e-9 for e in ends]
        assert [bool(links_blocked(e, sight.polygons())[0, 1]) for e in ends] == ref
    assert checked > 4000


def test_prefix_cache_and_bound_do_not_change_plans():
    """Orders sharing a prefix reuse its plans; the result equals a fresh planner's.
    An order that cannot beat the bound is given up, one that can is planned."""
    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    names = sc.problem.names
    first = pl.plan_order(names, check=False)
    swapped = (*names[:-2], names[-1], names[-2])
    shared = pl.plan_order(swapped, check=False)
    fresh = PrioritizedPlanner(sc.problem, sc.name).plan_order(swapped, check=False)
    for a, b in zip(shared.robots, fresh.robots, strict=True):
        assert a.vertex_ids == b.vertex_ids
        assert np.array_equal(a.motion.departures, b.motion.departures)
    # the shared prefix is the same object: planned once
    assert shared.robots[names.index(names[0])] is first.robots[names.index(names[0])]
    with pytest.raises(PlanningFailed, match="pruned"):
        pl.plan_order(tuple(reversed(names)), check=False, bound=0.5)
    score = pl.score(first)
    again = pl.plan_order(names, check=False, bound=score + 1e-6)
    assert pl.score(again) == pytest.approx(score)
    # the bound's per-robot times are true lower bounds, tighter than straight lines
    least = pl.least_arrivals()
    for plan in (first, shared, fresh):
        for r in plan.robots:
            assert least[r.name] <= r.motion.arrival_time + 1e-9
    for r in sc.problem.robots:
        straight = segment_duration(float(np.hypot(*np.subtract(r.goal, r.start))), r.limits)
        assert straight - 1e-9 <= least[r.name] <= pl.solo_arrivals()[r.name] + 1e-9
    assert sum(least.values()) > 1.1 * sum(
        segment_duration(float(np.hypot(*np.subtract(r.goal, r.start))), r.limits)
        for r in sc.problem.robots
    )


def _motions(problem, paths, departures, limits=None):
    from planner.plan import Plan, RobotPlan
    from planner.timing import TimedPath

    plans = []
    for r, wp, dep in zip(problem.robots, paths, departures, strict=True):
        wp = np.asarray(wp, dtype=float)
        motion = TimedPath.build(wp, dep, limits or r.limits)
        plans.append(RobotPlan(r.name, r.radius, tuple(range(len(wp))), motion))
    return Plan(problem, problem.names, tuple(plans), connectivity=False)


def test_checker_finds_a_collision_between_far_apart_stretches():
    """Two robots that are far apart for most of a long plan and meet head-on once:
    the checker (windowed pair pruning) reports the meeting and its time."""
    p = _problem(
        [RobotSpec("a", (1.0, 1.0), (23.0, 1.0)), RobotSpec("b", (23.0, 1.0), (1.0, 1.0))],
        size=(24.0, 14.0),
    )
    # a long excursion north first (apart for tens of seconds), then the straight swap
    paths = [[r.start, (r.start[0], 13.0), r.start, r.goal] for r in p.robots]
    plan = _motions(p, paths, [[0.0, 30.0, 60.0]] * 2)
    plans = plan.robots
    res = verify_plan(plan)
    assert not res.ok and res.min_separation_slack < -0.5
    (msg,) = [v for v in res.violations if "closer than" in v]
    t_meet = float(msg.split("t=")[1].split("s")[0])
    # they meet half-way through the swap that starts at t = 60 s
    swap = plans[0].motion.arrival_time - 60.0
    assert abs(t_meet - (60.0 + swap / 2)) < 0.5


def test_checker_certifies_robots_in_contact_at_rest_and_moving_apart():
    """Exactly r_i + r_j + clearance apart at their starts (allowed): standing, then
    one and then both moving apart, the certified slack is 0 within rounding (the
    speed bound used until stop 21 took 5 mm off it and failed the plan)."""
    sep = 0.25 + 0.25 + 0.1
    a0, b0 = (4.0, 4.0), (4.0 + sep, 4.0)
    p = _problem([RobotSpec("a", a0, (1.0, 4.0)), RobotSpec("b", b0, (9.0, 5.0))])
    for dep_b in (3.0, 0.0):  # b leaves later, or at the same time
        plan = _motions(p, [[a0, (1.0, 4.0)], [b0, (9.0, 5.0)]], [[1.0], [dep_b]])
        res = verify_plan(plan)
        assert res.ok, res.violations
        assert -1e-6 < res.min_separation_slack < 1e-6


def test_checker_bounds_the_distance_between_samples_soundly_and_tightly():
    """Random crossing and passing motions: the certified slack never exceeds the true
    least slack (found on a 0.1 ms grid) and is at most the two robots' bow below it."""
    from planner.verify import verify_samples

    rng = np.random.default_rng(11)
    for _ in range(40):
        lim = [KinematicLimits(rng.uniform(0.5, 2.0), rng.uniform(0.5, 3.0), 5.0) for _ in "ab"]
        # two straight motions through points near the middle: they cross or pass
        mid = np.array([6.0, 4.0]) + rng.uniform(-0.6, 0.6, (2, 2))
        heading = rng.uniform(0, 2 * np.pi, 2)
        u = np.stack([np.cos(heading), np.sin(heading)], axis=1) * 3.0
        ends = np.stack([mid - u, mid + u], axis=1)
        robots = [
            RobotSpec(n, tuple(e[0]), tuple(e[1]), limits=li)
            for n, e, li in zip("ab", ends, lim, strict=True)
        ]
        p = _problem(robots)
        plan = _motions(p, [e for e in ends], [[0.0], [rng.uniform(0.0, 3.0)]])
        t = plan.time_grid(0.005)
        got = verify_samples(p, p.names, t, plan.positions(t), [e for e in ends], False)
        fine = plan.time_grid(0.0001)
        x = plan.positions(fine)
        true = float(np.min(np.linalg.norm(x[:, 0] - x[:, 1], axis=-1))) - 0.6
        bow = (lim[0].max_acceleration + lim[1].max_acceleration) * 0.005**2 / 8
        assert got.min_separation_slack <= true + 1e-9
        if true < 0.9:  # farther, pairs are pruned by boxes and the slack is a bound
            assert true - 2 * bow - 1e-6 <= got.min_separation_slack


def test_checker_finds_motion_beyond_the_acceleration_limit():
    """The bound between samples rests on the acceleration limit: a motion timed with
    a higher one fails the check (sampled second differences)."""
    p = _problem([RobotSpec("a", (1.0, 4.0), (11.0, 4.0))])
    fast = KinematicLimits(1.0, 1.5, 5.0)
    res = verify_plan(_motions(p, [[(1.0, 4.0), (11.0, 4.0)]], [[0.0]], fast))
    assert not res.ok
    assert any("acceleration limit exceeded: 1.5" in v for v in res.violations)
    assert verify_plan(_motions(p, [[(1.0, 4.0), (11.0, 4.0)]], [[0.0]])).ok


def test_lambda2_series_reuses_repeated_graphs():
    from planner.connectivity import algebraic_connectivity, lambda2_series

    rng = np.random.default_rng(2)
    base = rng.uniform(0, 1, (5, 6, 6))
    base = (base + np.transpose(base, (0, 2, 1))) * (rng.uniform(0, 1, (5, 6, 6)) > 0.4)
    base = np.minimum(base, np.transpose(base, (0, 2, 1)))
    base[:, np.arange(6), np.arange(6)] = 0.0
    stack = base[[0, 0, 1, 1, 1, 2, 0, 3, 3, 4]]
    got = lambda2_series(stack)
    assert np.allclose(got, [algebraic_connectivity(w) for w in stack], atol=1e-12)


def test_reinsertion_only_shortens_arrivals():
    """Re-planning delayed robots against everyone else's final motion keeps the plan
    valid and never delays anyone; here it shortens some arrivals. ``auto`` uses it
    within the time budget, with connectivity too (there it keeps the team connected:
    the checker certifies λ₂, and every robot re-planned arrives earlier)."""
    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    base = pl.plan_order(sc.problem.names, connectivity=False, check=False)
    assert pl._reinsert(base, lambda expect: False) is base  # no room: unchanged
    better = pl._reinsert(base, lambda expect: True)
    _check(better)
    moved = better.info["reinserted"]
    assert moved and better.order == base.order
    for a, b in zip(base.robots, better.robots, strict=True):
        if a.name in moved:
            assert b.arrival_time < a.arrival_time - 1e-6
        else:
            assert b is a
    assert better.makespan <= base.makespan + 1e-9
    auto = pl.plan("auto", connectivity=False)
    _check(auto)
    assert auto.info["reinserted"]
    base = pl.plan_order(sc.problem.names, connectivity=True, check=False)
    better = pl._reinsert(base, lambda expect: True)
    moved = better.info["reinserted"]
    assert moved and better.connectivity
    res = _check(better)
    assert res.min_lambda2 > sc.problem.communication.min_lambda2
    for a, b in zip(base.robots, better.robots, strict=True):
        if a.name in moved:
            assert b.arrival_time < a.arrival_time - 1e-6
        else:
            assert b is a
    auto = pl.plan("auto", connectivity=True)
    assert auto.info["reinserted"] and auto.connectivity


def test_detour_rings_near_the_path_route_around_a_parked_robot():
    """b's only straight routes pass where a parks: b needs detour vertices, and the
    rings near its own path (not around c, behind a wall) are enough."""
    from planner import prioritized

    wall = [(2.5, 0.2), (3.5, 0.2), (3.5, 7.8), (2.5, 7.8)]  # no corner in the free space
    p = _problem(
        [
            RobotSpec("a", (6.0, 4.7), (6.0, 4.0)),
            RobotSpec("b", (6.0, 1.0), (6.0, 7.0)),
            RobotSpec("c", (1.0, 1.0), (1.0, 7.0)),
        ],
        obstacles=[wall],
    )
    pl = PrioritizedPlanner(p)
    plan = pl.plan_order(("a", "c", "b"))
    _check(plan)
    b = plan.robots[1]
    near = pl.graph(p.robot("b"), "near")
    full = pl.graph(p.robot("b"), True)
    plain = pl.graph(p.robot("b"))
    assert len(b.waypoints) > 2  # around a, not straight through
    assert any(near.kinds[v] == "extra" for v in b.vertex_ids)
    assert np.allclose(near.points[list(b.vertex_ids)], b.waypoints)
    # the near rings are a subset of all rings, without those around c
    extra = near.points[plain.n_vertices :]
    all_extra = full.points[plain.n_vertices :]
    assert 0 < len(extra) < len(all_extra)
    assert all(np.min(np.linalg.norm(all_extra - q, axis=1)) < 1e-12 for q in extra)
    assert np.all(np.abs(extra[:, 0] - 6.0) <= prioritized.NEAR_DETOURS + 1.0)


def test_near_ring_graphs_equal_graphs_built_on_their_vertices():
    """A robot's graph with the near rings is cut out of the graph with every ring:
    the same vertices, kinds, labels and edge lengths, bit for bit, as building the
    graph on those vertices (visibility depends on the two ends only)."""
    from mrpp_mj.scenario import parse_scenario
    from planner import prioritized
    from planner.geometry import near_path
    from planner.visibility import visibility_graph

    doc = {
        "name": "rings",
        "workspace": {"size": [24.0, 16.0]},
        "random_obstacles": {"count": 12, "seed": 3, "spacing": 1.0},
        "random_robots": {"count": 6, "seed": 4},
        "robots": [{"name": "big", "start": [1.0, 1.0], "goal": [23.0, 15.0], "radius": 0.4}],
        "planner": {"connectivity": False},
    }
    sc = parse_scenario(doc, "rings")
    pl = PrioritizedPlanner(sc.problem)
    for robot in sc.problem.robots:
        near = pl.graph(robot, "near")
        plain = pl.graph(robot)
        cs = pl.cspace(robot)
        extra, centre = pl._detour_points(robot, cs)
        path = plain.points[list(pl.shortest_path(robot).vertices)]
        extra = extra[near_path(pl._detour_centres(), path, prioritized.NEAR_DETOURS)[centre]]
        nb = sum(1 for k in plain.kinds if k in ("start", "goal"))
        ref = visibility_graph(
            cs, plain.points[:nb], plain.kinds[:nb], plain.labels[:nb], extra, plain
        )
        assert np.array_equal(near.points, ref.points)
        assert near.kinds == ref.kinds and near.labels == ref.labels
        assert np.array_equal(near.adjacency.indptr, ref.adjacency.indptr)
        assert np.array_equal(near.adjacency.indices, ref.adjacency.indices)
        assert np.array_equal(near.adjacency.data, ref.adjacency.data)
        assert plain.n_vertices < near.n_vertices < pl.graph(robot, True).n_vertices


def test_near_path_matches_shapely_distances():
    from shapely.geometry import LineString, Point

    from planner.geometry import near_path

    rng = np.random.default_rng(5)
    for k in (1, 2, 5):
        path = rng.uniform(0, 10, (k, 2))
        pts = rng.uniform(-2, 12, (40, 2))
        geom = Point(path[0]) if k == 1 else LineString(path)
        want = np.array([geom.distance(Point(q)) for q in pts])
        for dist in (0.5, 2.5, 6.0):
            got = near_path(pts, path, dist)
            assert np.array_equal(got, want <= dist)
        per_point = rng.uniform(0.5, 6.0, len(pts))
        assert np.array_equal(near_path(pts, path, per_point), want <= per_point)


def test_time_budget_ends_the_order_search():
    """Past the deadline an order is given up in its next robot's search, which is not
    taken for that robot's failure (nothing is cached); with no budget left ``auto``
    still completes its first order and returns that plan."""
    import dataclasses
    import time

    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    names = sc.problem.names
    with pytest.raises(PlanningFailed, match="given up at robot 1: out of the time budget"):
        pl.plan_order(names, False, check=False, deadline=time.perf_counter() - 1)
    assert not pl._robot_plans and not pl._failed_with
    fresh = PrioritizedPlanner(sc.problem, sc.name).plan_order(names, False, check=False)
    again = pl.plan_order(names, False, check=False)
    assert [r.vertex_ids for r in again.robots] == [r.vertex_ids for r in fresh.robots]
    assert [r.arrival_time for r in again.robots] == [r.arrival_time for r in fresh.robots]
    settings = dataclasses.replace(sc.problem.settings, time_budget=0.0)
    prob = dataclasses.replace(sc.problem, settings=settings)
    plan = PrioritizedPlanner(prob, sc.name).plan("auto", connectivity=False)
    _check(plan)
    assert len(plan.info["orders_tried"]) == 1 and "reinserted" not in plan.info


def _sight_team(seed, budget=10.0):
    """A bench/planner.py --sight team (5 robots, line of sight, connectivity on)."""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import sight_team

    return parse_scenario(sight_team(seed, f"sight-{seed}", time_budget=budget), "test")


def test_auto_says_when_every_order_failed(monkeypatch):
    """A line-of-sight team with no working tethered order among all 6 (the 5.99 m
    at-range team with a pillar 1 mm beside the middle of the r1-r2 goal link: the
    robot arriving at r2's goal can be in r1's sight on its last piece only when the
    links it sweeps pass the pillar by more than the checker's 2.5 mm): ``auto`` tries
    every one (the held orders' long searches do not use up the room for the quick
    ones) and says so, instead of blaming the budget. (Bench seed 56 of the
    line-of-sight teams until stop 39, and 55 before; both plan since then.)"""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import at_range_team

    monkeypatch.setattr(orders, "RELAY_ROBOTS", 0)
    doc = at_range_team(5.99)
    doc["communication"]["line_of_sight"] = True
    doc["obstacles"].append([[22.7, 8.001], [23.3, 8.001], [23.3, 8.601], [22.7, 8.601]])
    sc = parse_scenario(doc, "test")
    with pytest.raises(PlanningFailed, match=r"valid plan: all 6 orders tried \(and \d+ with"):
        PrioritizedPlanner(sc.problem, sc.name).plan()


def test_a_team_no_priority_order_keeps_connected_moves_one_robot_at_a_time():
    """Bench seed 27: every one of the 120 orders fails under the sequential tether (r5's
    start is in range and sight of r1's alone), but the team can move one robot at a
    time, the others standing connected:
    each robot leaves once the one before it has arrived, tethered to all the others,
    and the plan passes the independent checker with λ₂ above the threshold. The same
    order planned as a priority order fails."""
    sc = _sight_team(27)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan, why = pl._one_at_a_time(math.inf)
    assert plan is not None and why == ""
    assert plan.connectivity and plan.info["one_at_a_time"]
    by = {r.name: r for r in plan.robots}
    for a, b in itertools.pairwise(plan.order):
        assert by[b].motion.departures[0] >= by[a].arrival_time - 1e-9  # one at a time
    pl._checked(plan)  # raises unless the checker and the λ₂ threshold pass
    check = verify_plan(plan)
    assert check.ok and check.min_lambda2 > sc.problem.communication.min_lambda2
    with pytest.raises(PlanningFailed):
        pl.plan_order(plan.order)
    from mrpp_mj.report import format_report, plan_report

    assert "the robots move one at a time in this order" in format_report(
        plan_report(pl, plan, None)
    )


def test_moving_one_at_a_time_says_why_it_cannot():
    """Bench seed 61: some robot's move leaves the robots standing disconnected in every
    order; seed 56: the orders that keep them connected all fail (the moving robot
    loses range or sight on every way). (Seed 55 did until stop 39; since robots
    standing still count exactly with line of sight too, it moves one at a time.)"""
    pl = PrioritizedPlanner(_sight_team(61).problem, "sight-61")
    plan, why = pl._one_at_a_time(math.inf)
    assert plan is None and why == "no order keeps the robots standing connected at every move"
    pl = PrioritizedPlanner(_sight_team(56).problem, "sight-56")
    plan, why = pl._one_at_a_time(math.inf)
    assert plan is None
    assert why == "4 orders keep the robots standing connected at every move; 4 tried, none planned"


def test_auto_reports_its_first_plan_and_why_its_rounds_stopped():
    """auto (an anytime search) records when its first plan passed the check and why the
    neighbourhood rounds ended; the report prints both. One order records neither."""
    from mrpp_mj.report import ROUNDS_STOPPED, format_report, plan_report

    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan = pl.plan("auto", connectivity=False)
    first = plan.info["first_plan_time"]
    assert 0 < first < plan.planning_time
    assert plan.info["rounds_stopped"] in ROUNDS_STOPPED
    assert plan.info["rounds_stopped"] != "budget"  # 10 s: the rounds end on their own
    text = format_report(plan_report(pl, plan, None))
    assert f"(the first valid plan after {first:.3f} s)" in text
    assert ROUNDS_STOPPED[plan.info["rounds_stopped"]] in text
    one = pl.plan(sc.problem.names, connectivity=False)
    assert "first_plan_time" not in one.info and "rounds_stopped" not in one.info
    assert "first valid plan" not in format_report(plan_report(pl, one, None))


def test_auto_checks_its_first_plan_once_and_goes_on_when_it_fails(monkeypatch):
    """The first plan is checked when it is found (its time is kept free at the end of
    the budget) and not again when it is returned; one failing the check is dropped
    and the search goes on to another order."""
    import dataclasses

    sc = load_scenario("random-10")
    settings = dataclasses.replace(sc.problem.settings, time_budget=0.0)
    prob = dataclasses.replace(sc.problem, settings=settings)
    calls = []
    real = PrioritizedPlanner._checked

    def counted(self, plan):
        calls.append(plan.order)
        return real(self, plan)

    monkeypatch.setattr(PrioritizedPlanner, "_checked", counted)
    plan = PrioritizedPlanner(prob, sc.name).plan("auto", connectivity=False)
    assert calls == [plan.order]

    def first_fails(self, plan):
        calls.append(plan.order)
        if len(calls) == 1:
            raise PlanningFailed(None, "made up")
        return real(self, plan)

    calls.clear()
    monkeypatch.setattr(PrioritizedPlanner, "_checked", first_fails)
    plan = PrioritizedPlanner(prob, sc.name).plan("auto", connectivity=False)
    _check(plan)
    results = [o["result"] for o in plan.info["orders_tried"]]
    assert results[1] == "failed the check: made up" and len(calls) == 2
    assert plan.order == calls[1] != calls[0]


def test_arrival_bound_is_where_the_score_reaches_the_target():
    """Below the bound one more robot's arrival keeps the score under the target, above
    it not (the robot the last to arrive or not)."""
    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    rng = np.random.default_rng(3)
    for _ in range(200):
        others = rng.uniform(1.0, 30.0, 9).tolist()
        target = pl._score_arrivals([*others, rng.uniform(1.0, 40.0)])
        a = pl._arrival_bound(others, target)
        assert pl._score_arrivals([*others, a]) == pytest.approx(target, rel=1e-12)
        assert pl._score_arrivals([*others, a - 1e-6]) < target
        assert pl._score_arrivals([*others, a + 1e-6]) > target


def test_neighbourhood_rounds_keep_the_plan_valid_and_never_worse():
    """Groups of a delayed robot and robots near it are re-planned together; what is
    kept scores better, the others are untouched, and the rounds are deterministic."""
    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    base = pl.plan_order(tuple(reversed(sc.problem.names)), connectivity=False, check=False)
    assert pl._neighbourhoods(base, lambda expect: False)[0] is base  # no room: unchanged
    better, _ = pl._neighbourhoods(base, lambda expect: True)
    again, _ = pl._neighbourhoods(base, lambda expect: True)
    _check(better)
    groups = better.info["replanned_groups"]
    assert groups and groups == again.info["replanned_groups"]
    assert pl.score(better) < pl.score(base)
    touched = {n for g in groups for n in g}
    for a, b in zip(base.robots, better.robots, strict=True):
        if a.name not in touched:
            assert b is a


def test_neighbourhood_rounds_with_connectivity_keep_the_team_connected(
    monkeypatch: pytest.MonkeyPatch,
):
    """With connectivity the rounds re-plan groups tethered to the others and keep a
    group only if λ₂ of the whole team stays above the threshold: the plan improves and
    the checker certifies its λ₂; with the screening always failing, nothing is kept."""
    from planner.plan import Plan

    sc = load_scenario("random-10")
    assert sc.problem.settings.connectivity
    pl = PrioritizedPlanner(sc.problem, sc.name)
    base = pl.plan_order(pl.candidate_orders(True)[0], connectivity=True, check=False)
    better, _ = pl._neighbourhoods(base, lambda expect: True)
    assert better.connectivity and better.info["replanned_groups"]
    assert pl.score(better) < pl.score(base)
    res = _check(better)
    assert res.min_lambda2 > sc.problem.communication.min_lambda2
    monkeypatch.setattr(Plan, "lambda2", lambda self, t, names=None: np.zeros(len(t)))
    fresh = PrioritizedPlanner(sc.problem, sc.name)
    base = fresh.plan_order(fresh.candidate_orders(True)[0], connectivity=True, check=False)
    assert fresh._neighbourhoods(base, lambda expect: True)[0] is base


def test_neighbourhood_rounds_with_connectivity_tether_only_groups_that_lose_the_team(
    monkeypatch: pytest.MonkeyPatch,
):
    """With connectivity a group (or, in re-insertion, a robot) is re-planned untethered
    first, and tethered only when untethered it improves the score but the λ₂ screening
    fails: with the screening always passing no robot is tethered and every change kept
    was screened; with it always failing the improving groups are re-planned tethered,
    and nothing is kept."""
    sc = load_scenario("random-10")

    def counting(pl: PrioritizedPlanner, passes: bool) -> tuple[list[bool], list[int]]:
        tethered: list[bool] = []  # the conn flag of each robot re-planned
        screened: list[int] = []  # the searches done before each screening
        plan_robot = pl._plan_robot

        def counted(name: str, planned: Any, conn: bool, *a: Any, **k: Any) -> Any:
            tethered.append(conn)
            return plan_robot(name, planned, conn, *a, **k)

        def screen(plan: Any, robots: Any) -> bool:
            screened.append(len(tethered))
            return passes

        monkeypatch.setattr(pl, "_plan_robot", counted)
        monkeypatch.setattr(pl, "_stays_connected", screen)
        return tethered, screened

    pl = PrioritizedPlanner(sc.problem, sc.name)
    base = pl.plan_order(pl.candidate_orders(True)[0], connectivity=True, check=False)
    tethered, screened = counting(pl, True)
    better, _ = pl._neighbourhoods(base, lambda expect: True)
    assert tethered and not any(tethered)
    assert len(screened) == len(better.info["replanned_groups"]) > 0
    assert pl.score(better) < pl.score(base)

    fresh = PrioritizedPlanner(sc.problem, sc.name)
    base = fresh.plan_order(fresh.candidate_orders(True)[0], connectivity=True, check=False)
    tethered, screened = counting(fresh, False)
    assert fresh._neighbourhoods(base, lambda expect: True)[0] is base
    assert screened
    # no tethered re-plan before the first screening, and some after it
    assert not any(tethered[: screened[0]]) and any(tethered[screened[0] :])
    # the re-insertion rounds alike
    for passes in (True, False):
        pl = PrioritizedPlanner(sc.problem, sc.name)
        base = pl.plan_order(pl.candidate_orders(True)[0], connectivity=True, check=False)
        tethered, screened = counting(pl, passes)
        got = pl._reinsert(base, lambda expect: True)
        assert screened and not any(tethered[: screened[0]])
        if passes:
            assert not any(tethered) and len(screened) == len(got.info["reinserted"])
        else:
            assert got is base and any(tethered)


def test_stalled_neighbourhood_rounds_restart_with_other_draws_while_that_pays(
    monkeypatch: pytest.MonkeyPatch,
):
    """Rounds that stall start again from the plan they reached with the next seed,
    counting their stall from their own start, until a restart improves nothing or
    the rounds stop for another reason; the groups of every restart are listed."""
    from planner.plan import Plan

    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    first = pl.plan_order(pl.candidate_orders(False)[0], connectivity=False, check=False)
    # the rounds list their groups after those of the plan they start from
    once, _ = pl._neighbourhoods(first, lambda expect: True)
    groups = once.info["replanned_groups"]
    assert groups
    marked = Plan(first.problem, first.order, first.robots, info={"replanned_groups": [["x"]]})
    again, _ = pl._neighbourhoods(marked, lambda expect: True)
    assert again.info["replanned_groups"] == [["x"], *groups]
    # the restarts, with scripted rounds: two improve, the third does not
    twice = object()
    plans = [first, once, twice]
    calls: list[tuple[Any, int | None, int]] = []

    def scripted(plan: Any, room: Any, deadline: Any = None, started: Any = None, seed=0):
        calls.append((plan, started, seed))
        return plans[min(len(calls), 2)] if len(calls) < 3 else plan, "stalled"

    monkeypatch.setattr(pl, "_neighbourhoods", scripted)
    got, why = pl._restarted_neighbourhoods(first, lambda expect: True, np.inf, 123)
    assert got is twice and why == "stalled"
    # the first from the given start, the restarts each from their own (None)
    assert calls == [(first, 123, 0), (once, None, 1), (twice, None, 2)]
    # a restart that stops for another reason ends them
    calls.clear()
    monkeypatch.setattr(
        pl,
        "_neighbourhoods",
        lambda plan, room, deadline=None, started=None, seed=0: (
            calls.append((plan, started, seed)) or (once if seed == 0 else twice),
            "stalled" if seed == 0 else "budget",
        ),
    )
    assert pl._restarted_neighbourhoods(first, lambda expect: True) == (twice, "budget")
    assert [c[2] for c in calls] == [0, 1]


def test_neighbourhood_rounds_stop_once_stalled_for_as_long_as_they_were_productive(
    monkeypatch: pytest.MonkeyPatch,
):
    """After LNS_PATIENCE failed rounds in a row (or one per robot) the rounds go on
    until the work since the last improvement (edge evaluations: the planner's work
    clock) is LNS_STALL times the work from the start until then; drawing only groups
    tried already also ends them."""
    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    first = pl.plan_order(pl.candidate_orders(False)[0], connectivity=False, check=False)
    calls: list[int] = []
    plan_robot = pl._plan_robot

    def counted(*a: Any, **k: Any) -> Any:
        calls.append(pl._work)
        return plan_robot(*a, **k)

    monkeypatch.setattr(pl, "_plan_robot", counted)
    # 40 000 before: they go on long enough to improve the first order's plan, and end
    # once every group they draw was tried already
    w0 = pl._work
    base, why = pl._neighbourhoods(first, lambda expect: True, started=w0 - 40_000)
    assert why == "repeats"
    assert pl.score(base) < pl.score(first)
    _check(base)
    # the work clock: one per robot re-planned, plus the searches' edge evaluations
    assert pl._work - w0 > len(calls)
    # from that plan, counted from their own start: nothing before, so they stop after
    # the patience
    calls.clear()
    w_short = pl._work
    drawn: list[float] = []  # the rounds: each asks for room first
    short, why = pl._neighbourhoods(base, lambda expect: drawn.append(expect) is None)
    assert why == "stalled" and short is base  # no round improved it
    assert len(drawn) >= rounds.LNS_PATIENCE
    n_short = len(calls)
    # as if that work had been spent before the rounds, all of it productive: they go
    # on until the work since the last improvement is LNS_STALL times as much
    # (so much that the rounds go on for twice the short run's work)
    spent = pl._work - w_short
    earlier = math.ceil(2 * spent / rounds.LNS_STALL)
    calls.clear()
    w0 = pl._work
    again, why = pl._neighbourhoods(base, lambda expect: True, started=w0 - earlier)
    assert len(calls) > n_short
    if why == "stalled":
        assert pl._work - w0 >= rounds.LNS_STALL * earlier >= 2 * spent
    else:
        assert why in ("repeats", "no delay")
    assert pl.score(again) <= pl.score(short)


def test_neighbourhood_rounds_search_a_repeated_re_plan_once(monkeypatch: pytest.MonkeyPatch):
    """A robot re-planned again against the same motions with the same bound (a round
    drawing the same robots in another order) is not searched again: its plan or its
    failure is given again and the work clock charged what the search took, so the
    rounds end with the same plan at the same point as when every re-plan is searched."""
    sc = load_scenario("random-10")
    runs = []
    for remember in (True, False):
        pl = PrioritizedPlanner(sc.problem, sc.name)
        base = pl.plan_order(pl.candidate_orders(False)[0], connectivity=False, check=False)
        searched: list[str] = []
        plan_robot, replan = pl._plan_robot, pl._replan

        def counted(
            name: str, *a: Any, _log: list[str] = searched, _f: Any = plan_robot, **k: Any
        ) -> Any:
            _log.append(name)
            return _f(name, *a, **k)

        def forgetful(
            name: str,
            planned: Any,
            before: float,
            deadline: float,
            memo: Any,
            conn: bool = False,
            _f: Any = replan,
        ) -> Any:
            return _f(name, planned, before, deadline, {}, conn)  # a new memo every time

        monkeypatch.setattr(pl, "_plan_robot", counted)
        if not remember:
            monkeypatch.setattr(pl, "_replan", forgetful)
        w0 = pl._work
        got, why = pl._neighbourhoods(base, lambda expect: True, started=w0 - 40_000)
        runs.append((got, why, pl._work - w0, searched))
    (a, why_a, work_a, searched_a), (b, why_b, work_b, searched_b) = runs
    assert why_a == why_b and work_a == work_b
    assert a.info["replanned_groups"] == b.info["replanned_groups"]
    assert [r.arrival_time for r in a.robots] == [r.arrival_time for r in b.robots]
    assert len(searched_a) < len(searched_b)  # the repeats were not searched again
    _check(a)


def test_paper_order_ranks_robots_by_the_lambda2_they_carry_then_by_trip(
    monkeypatch: pytest.MonkeyPatch,
):
    """The paper's priority: each robot's importance is how much λ₂ of the start and of
    the goal communication graphs drops without it (networkx on the graph left, 0 when
    it is cut), ties to the longer trip; the order ranks by that."""
    import networkx as nx

    from planner.connectivity import communication_weights

    for name in ("random-10", "paper-s1"):
        sc = load_scenario(name)
        prob = sc.problem
        pl = PrioritizedPlanner(prob, sc.name)
        solo = pl.solo_arrivals()
        order = pl.paper_order(solo)
        drop = dict.fromkeys(prob.names, 0.0)
        for pts in ([r.start for r in prob.robots], [r.goal for r in prob.robots]):
            w = communication_weights(
                np.array(pts), prob.communication, obstacles=prob.world.obstacles
            )

            def lam2(idx: list[int], w: np.ndarray = w) -> float:
                g = nx.from_numpy_array(w[np.ix_(idx, idx)])
                if len(idx) < 2 or not nx.is_connected(g):
                    return 0.0
                return float(nx.algebraic_connectivity(g, method="tracemin_lu", tol=1e-12))

            every = list(range(len(pts)))
            for i, r in enumerate(prob.robots):
                drop[r.name] += lam2(every) - lam2([j for j in every if j != i])
        key = {n: (-round(drop[n], 6), -solo[n]) for n in prob.names}
        assert sorted(order, key=key.__getitem__) == list(order)
        assert sorted(order) == sorted(prob.names)
        # solved a few graphs at a time (the stacks are bounded in size): the same order
        monkeypatch.setattr(orders, "PAPER_STACK", 2 * (len(prob.names) - 1) ** 2)
        assert pl.paper_order(solo) == order
        monkeypatch.undo()


def test_blocking_order_parks_late_and_leaves_early():
    """a parks on b's straight path and c starts on d's: a goes after b, c before d,
    whatever the base order; robots blocking nobody keep their base positions."""
    p = _problem(
        [
            RobotSpec("a", (1.0, 1.0), (6.0, 4.0)),  # goal on b's path
            RobotSpec("b", (1.0, 4.0), (11.0, 4.0)),
            RobotSpec("c", (6.0, 6.8), (1.0, 7.0)),  # start on d's path
            RobotSpec("d", (11.0, 6.5), (3.0, 6.5)),
            RobotSpec("e", (11.0, 1.0), (9.0, 1.0)),  # out of everyone's way
        ],
        size=(12.0, 8.0),
    )
    pl = PrioritizedPlanner(p)
    for base in (("a", "b", "c", "d", "e"), ("e", "d", "c", "b", "a"), ("d", "a", "e", "c", "b")):
        for both in (False, True):
            o = pl.blocking_order(base, both_ends=both)
            assert sorted(o) == sorted(base)
            assert o.index("a") > o.index("b") and o.index("c") < o.index("d"), (base, both, o)
    # with connectivity off, auto starts with them, counted at both ends first; the
    # plan is valid
    solo = pl.solo_arrivals()
    slow_first = tuple(sorted(p.names, key=lambda n: -solo[n]))
    cands = pl.candidate_orders(connectivity=False)
    assert cands[0] == pl.blocking_order(slow_first, both_ends=True)
    assert pl.blocking_order(slow_first) in cands[:2]
    _check(pl.plan("auto"))


def test_a_long_way_round_a_parked_robot_is_searched_again_with_rings(monkeypatch):
    """a parks on b's straight path; without rings b's only way round is via a's far
    start. That plan is late and long, so b is searched again with the rings near its
    path and passes a closely."""
    from planner import prioritized

    p = _problem(
        [
            RobotSpec("a", (11.2, 7.2), (6.0, 4.0)),
            RobotSpec("b", (1.0, 4.0), (9.0, 4.0)),
        ]
    )
    monkeypatch.setattr(prioritized, "LATE_RETRY", np.inf)
    far = PrioritizedPlanner(p).plan_order(("a", "b"))
    assert far.robot("b").length > 12.0  # via a's start
    monkeypatch.setattr(prioritized, "LATE_RETRY", 0.2)
    near = PrioritizedPlanner(p).plan_order(("a", "b"))
    _check(near)
    assert near.robot("b").length < 9.5
    assert near.robot("b").arrival_time < far.robot("b").arrival_time - 2.0


def test_tether_subset_is_the_robots_most_often_in_range():
    """The cheap first tether set: the earlier robots in range of the robot most of the
    time (on its schedule, at its start, at its goal), not the far ones."""
    from planner import prioritized
    from planner.timing import TimedPath

    robots = [
        RobotSpec("z", (1.0, 4.0), (11.0, 4.0)),
        RobotSpec("beside", (1.0, 5.5), (11.0, 5.5)),  # drives alongside z
        RobotSpec("start", (2.0, 2.5), (2.0, 2.5)),  # parked by z's start
        RobotSpec("far", (11.0, 7.5), (1.0, 7.5)),  # the other way, 3.5 m off
        RobotSpec("away", (6.0, 0.5), (6.0, 0.5)),  # 3.5 m off the middle only
    ]
    pl = PrioritizedPlanner(_problem(robots, comm=3.0, connectivity=True))
    others = robots[1:]
    paths = [
        pl.solo_plan(r).motion if r.start != r.goal else TimedPath.stationary(np.array(r.start))
        for r in others
    ]
    tether = np.ones(len(others), bool)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(prioritized, "TETHER_ROBOTS", 2)
        few = pl._tether_subset(robots[0], paths, tether)
        mp.setattr(prioritized, "TETHER_ROBOTS", 4)
        assert pl._tether_subset(robots[0], paths, tether) is None  # no fewer: all
    assert few is not None
    assert [r.name for r, f in zip(others, few, strict=True) if f] == ["beside", "start"]


def test_tether_subset_keeps_a_robot_in_range_of_the_goal_and_of_the_start():
    """When none of the robots most often in range ends in range of the robot's goal (or
    starts in range of its start) but another one does, that one takes the last place:
    with the few only, the search would fail at the goal (or the start). The goal first."""
    from planner import prioritized
    from planner.timing import TimedPath

    z = RobotSpec("z", (1.0, 4.0), (11.0, 4.0))

    def few(robots: list[RobotSpec], k: int) -> list[str]:
        pl = PrioritizedPlanner(_problem([z, *robots], comm=3.0, connectivity=True))
        paths = [TimedPath.stationary(np.array(r.start)) for r in robots]  # parked
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(prioritized, "TETHER_ROBOTS", k)
            got = pl._tether_subset(z, paths, np.ones(len(robots), bool))
        assert got is not None
        return [r.name for r, f in zip(robots, got, strict=True) if f]

    start = RobotSpec("start", (2.0, 2.5), (2.0, 2.5))  # by z's start (2.5 m)
    goal = RobotSpec("goal", (11.0, 6.9), (11.0, 6.9))  # by its goal (2.9 m), less often
    far = RobotSpec("far", (6.0, 7.8), (6.0, 7.8))  # never in range
    assert few([start, goal, far], 1) == ["goal"]  # "start" is in range most often
    assert few([start, goal, far], 2) == ["start", "goal"]
    assert few([start, far], 1) == ["start"]  # nobody ends in range of the goal
    # two by the goal in range most often, one by the start (2.9 m) less often
    g1 = RobotSpec("g1", (10.0, 6.0), (10.0, 6.0))
    g2 = RobotSpec("g2", (10.5, 6.5), (10.5, 6.5))
    by_start = RobotSpec("s", (1.0, 6.9), (1.0, 6.9))
    assert few([g1, g2, by_start, far], 2) == ["g1", "s"]


@pytest.mark.parametrize("tether_robots", [1, 1000])
def test_connected_plans_with_a_tether_subset_and_its_fallback(monkeypatch, tether_robots):
    """Tethered to one earlier robot first (falling back to all when that fails) or to
    all from the start: the team stays connected either way."""
    from planner import prioritized

    monkeypatch.setattr(prioritized, "TETHER_ROBOTS", tether_robots)
    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan = pl.plan_order(pl.candidate_orders(True)[0], connectivity=True)
    res = _check(plan)
    assert res.min_lambda2 > sc.problem.communication.min_lambda2


@pytest.mark.parametrize(("park", "open_"), [((6.0, 4.0), False), ((9.0, 4.0), True)])
def test_a_robot_parked_on_the_only_way_closes_it_for_good(park, open_):
    """b's way from (6, 1) to (6, 7), right of a wall, without rings: a robot parked on
    it closes it once everyone has parked; parked off it, not."""
    from planner.timing import TimedPath

    wall = [(2.5, 0.2), (3.5, 0.2), (3.5, 7.8), (2.5, 7.8)]
    robots = [
        RobotSpec("a", (6.0, 4.7), park),
        RobotSpec("b", (6.0, 1.0), (6.0, 7.0)),
        RobotSpec("c", (1.0, 1.0), (1.0, 7.0)),
    ]
    pl = PrioritizedPlanner(_problem(robots, obstacles=[wall]))
    parked = [TimedPath.stationary(np.array(park)), TimedPath.stationary(np.array((1.0, 1.0)))]
    assert pl._open_for_good(robots[1], parked, np.full(2, 0.6)) is open_
    assert pl._open_for_good(robots[1], parked, np.zeros(2))  # nobody counted: open
    plan = pl.plan_order(("a", "c", "b"))  # closed: the rings near b's path take it round
    _check(plan)


def test_a_failure_reports_the_proof_not_an_effort_limit(monkeypatch):
    """a parks in the one-robot corridor b must take: every search of b fails; the
    last one stops at its (here tiny) effort limit, and b's reason is still the proof
    from the searches before it."""
    from planner import prioritized

    left = [(0.2, 3.0), (5.4, 3.0), (5.4, 5.0), (0.2, 5.0)]
    right = [(6.6, 3.0), (11.8, 3.0), (11.8, 5.0), (6.6, 5.0)]
    p = _problem(
        [
            RobotSpec("a", (6.0, 1.0), (6.0, 4.0)),
            RobotSpec("b", (6.0, 6.8), (6.0, 1.8)),
            RobotSpec("c", (1.0, 7.0), (2.0, 7.5)),  # far from b's way: rings of its own
        ],
        obstacles=[left, right],
    )
    pl = PrioritizedPlanner(p)
    assert pl.graph(p.robot("b"), True).n_vertices > pl.graph(p.robot("b"), "near").n_vertices
    monkeypatch.setattr(prioritized, "FULL_RING_EVALUATIONS", 0)
    with pytest.raises(PlanningFailed, match="no collision-free path") as err:
        pl.plan_order(("a", "b", "c"))
    assert "gave up" not in str(err.value)


def _a_drives_over_the_start_of(b):
    """a drives straight along y = 4 and is planned first; ``b`` starts on that line."""
    return PrioritizedPlanner(_problem([RobotSpec("a", (1.0, 4.0), (11.0, 4.0)), b]))


def test_a_neighbourhood_re_plan_crosses_the_starts_of_the_group_still_to_re_plan():
    """In a neighbourhood round a robot re-planned before b (b in the group, not re-planned
    yet) may drive over b's start, which b must then leave in time: a goes straight; b
    re-planned after it does leave in time, and the pair passes the checker. A robot
    that never moves cannot leave: its start is avoided (a detours)."""
    from planner.plan import Plan

    b = RobotSpec("b", (6.0, 4.0), (6.0, 7.0))
    pl = _a_drives_over_the_start_of(b)
    memo: dict = {}
    a = pl._replan("a", {}, np.inf, np.inf, memo)
    assert len(a.waypoints) == 2
    assert a.arrival_time == pytest.approx(pl.solo_arrivals()["a"])
    then_b = pl._replan("b", {"a": a}, np.inf, np.inf, memo)
    _check(Plan(pl.problem, ("a", "b"), (a, then_b)))
    still = RobotSpec("b", (6.0, 4.0), (6.0, 4.0))
    pl = _a_drives_over_the_start_of(still)
    assert pl.immovable == frozenset({"b"})
    around = pl._replan("a", {}, np.inf, np.inf, {})
    assert len(around.waypoints) > 2
    assert around.arrival_time > pl.solo_arrivals()["a"] + 0.1


def test_an_earlier_robot_drives_over_a_later_start_the_later_robot_leaves_in_time():
    """Lazy start protection: a goes straight over b's start and b leaves it in time;
    with every later start protected, a detours round b's start and arrives later."""
    b = RobotSpec("b", (6.0, 4.0), (6.0, 7.0))
    pl = _a_drives_over_the_start_of(b)
    lazy = pl.plan_order(("a", "b"))
    _check(lazy)
    assert lazy.info["protected_starts"] == []
    a = lazy.robot("a")
    assert len(a.waypoints) == 2
    assert a.arrival_time == pytest.approx(pl.solo_arrivals()["a"])
    # b has left its start before a comes within their separation of it
    t = np.linspace(0.0, a.arrival_time, 2001)
    sep = 2 * b.radius + pl.problem.settings.clearance
    near = t[np.linalg.norm(a.motion.position(t) - np.array(b.start), axis=1) < sep]
    assert len(near) and lazy.robot("b").motion.departures[0] < near[0]
    every = pl.plan_order(("a", "b"), protect="all")
    _check(every)
    assert every.info["protected_starts"] == "all"
    assert every.robot("a").arrival_time > a.arrival_time + 0.1
    # the prefix cache keeps the two apart: each equals a fresh planner's
    for mode, plan in (("lazy", lazy), ("all", every)):
        fresh = _a_drives_over_the_start_of(b).plan_order(("a", "b"), protect=mode)
        for x, y in zip(plan.robots, fresh.robots, strict=True):
            assert x.vertex_ids == y.vertex_ids
            assert np.array_equal(x.motion.departures, y.motion.departures)


def test_a_lazy_try_gives_up_at_its_effort_limit_and_the_fallback_searches_fully(monkeypatch):
    """The searches of an order's lazy try stop at LAZY_EVALUATIONS (the fallback, every
    start protected, searches again without the limit): with a limit of one evaluation
    every lazy search round the wall gives up, and the order plans as revised
    prioritised planning does, the same motions. The first robot's lazy failure, with
    nothing planned before it, is not taken for its failure with every start protected.
    The first search that stops at the limit ends the robot's lazy try: the passes after
    it are the fallback's (seed 507 of the 50-robot bench spent 5.8 s on three more)."""
    from planner import prioritized

    wall = [(5.5, 2.0), (6.5, 2.0), (6.5, 6.0), (5.5, 6.0)]
    robots = [RobotSpec("a", (1.0, 4.0), (11.0, 4.0)), RobotSpec("b", (1.0, 1.0), (11.0, 7.0))]
    every = PrioritizedPlanner(_problem(robots, [wall])).plan_order(("a", "b"), protect="all")
    lazy = PrioritizedPlanner(_problem(robots, [wall])).plan_order(("a", "b"))
    assert lazy.info["protected_starts"] == []
    monkeypatch.setattr(prioritized, "LAZY_EVALUATIONS", 1)
    limits: list[float] = []
    search = prioritized.SafeIntervalPlanner.plan

    def counted(self, *args, **kw):
        limits.append(kw["max_evaluations"])
        return search(self, *args, **kw)

    monkeypatch.setattr(prioritized.SafeIntervalPlanner, "plan", counted)
    pl = PrioritizedPlanner(_problem(robots, [wall]))
    capped = pl.plan_order(("a", "b"))
    assert limits.count(1) == 1 and limits[0] == 1  # then a's searches without the limit
    _check(capped)
    assert capped.info["protected_starts"] == "all"
    for x, y in zip(capped.robots, every.robots, strict=True):
        assert len(x.vertex_ids) > 2
        assert x.vertex_ids == y.vertex_ids
        assert np.array_equal(x.motion.departures, y.motion.departures)
    # the lazy try's failure, kept for other lazy tries, says it gave up
    ((mine, failed),) = pl._failed_with[(False, ("a", 0.0), frozenset())]
    assert mine == frozenset() and type(failed).__name__ == "SearchGaveUp"


def test_a_held_robots_start_is_avoided_for_good():
    """``held`` (replanning: a stalled robot cannot leave in time): a keeps clear of b's
    start at every instant instead of driving over it."""
    b = RobotSpec("b", (6.0, 4.0), (6.0, 7.0))
    pl = PrioritizedPlanner(_a_drives_over_the_start_of(b).problem, held=frozenset({"b"}))
    plan = pl.plan_order(("a", "b"))
    _check(plan)
    assert plan.info["protected_starts"] == ["b"]
    a = plan.robot("a")
    t = np.linspace(0.0, a.arrival_time, 4001)
    sep = 2 * b.radius + pl.problem.settings.clearance
    assert np.linalg.norm(a.motion.position(t) - np.array(b.start), axis=1).min() >= sep - 1e-6
    assert a.arrival_time > pl.solo_arrivals()["a"] + 0.1


def test_a_later_robot_that_cannot_leave_in_time_gets_its_start_protected():
    """b is too slow to clear a's line before a passes: it finds no plan, its start is
    protected and a is planned again round it."""
    slow = KinematicLimits(max_velocity=0.05, max_acceleration=0.05)
    b = RobotSpec("b", (2.5, 4.0), (2.5, 6.0), limits=slow)
    pl = _a_drives_over_the_start_of(b)
    plan = pl.plan_order(("a", "b"))
    _check(plan)
    assert plan.info["protected_starts"] == ["b"]
    from mrpp_mj.report import format_report, plan_report

    rep = plan_report(pl, plan, None)
    assert rep["protected_starts"] == ["b"]
    assert "starts avoided for good by the robots before them: b" in format_report(rep)
    a = plan.robot("a").motion
    t = np.linspace(0.0, a.arrival_time, 2001)
    gap = np.min(np.linalg.norm(a.position(t) - np.array(b.start), axis=1))
    assert gap >= 2 * b.radius + pl.problem.settings.clearance - 1e-9
    # without the protection, b has no plan after a's straight run
    straight = pl._plan_robot("a", {}, False, protected=frozenset())[0]
    assert len(straight.waypoints) == 2
    with pytest.raises(PlanningFailed):
        pl._plan_robot("b", {"a": straight}, False)


def test_the_sampled_braking_check_never_reports_more_room_than_there_is():
    """The checker measures braking room on 5 ms samples, with the motion allowance
    (v_a + v_b) dt / 2: wherever it reports no violation, the braking room of a robot
    (h * v ahead of it, up to its segment's end, v its instantaneous speed) keeps the
    separation from another robot at every instant too (0.125 ms grid). Random
    one-segment motions (slow robots braking hard, long headways: the mean speed of a
    step is furthest from the speed at its start there), the other robot standing or
    crossing, moved until the check is exactly at its limit."""
    from planner.timing import TimedPath
    from planner.verify import VERIFY_DT, _braking_slack

    rng = np.random.default_rng(2)
    dt, sep = VERIFY_DT, 0.5
    limits, checked = [], 0
    for _ in range(40):
        v, a, j = rng.uniform(0.1, 1.2), rng.uniform(0.3, 5.0), rng.uniform(2.0, 40.0)
        h, length = rng.choice([0.2, 0.4, 1.0, 2.0]), rng.uniform(0.2, 4.0)
        path_a = np.array([[0.0, 0.0], [length, 0.0]])
        ma = TimedPath.build(path_a, [rng.uniform(0, dt)], KinematicLimits(v, a, j))
        vb = rng.uniform(0.1, 1.2)
        b0 = np.array([rng.uniform(-1, length + 1), rng.uniform(-1.5, 1.5)])
        ang = rng.uniform(0, 2 * np.pi)
        path_b = np.array([b0, b0 + rng.uniform(0.5, 4.0) * np.array([np.cos(ang), np.sin(ang)])])
        moving = rng.random() < 0.6
        mb = TimedPath.build(
            path_b if moving else path_b[:1],
            [rng.uniform(0, ma.arrival_time)] if moving else [],
            KinematicLimits(vb, rng.uniform(0.3, 5.0), rng.uniform(2.0, 40.0)),
        )
        end = max(ma.arrival_time, mb.arrival_time) + 0.02
        t, fine = np.arange(0, end, dt), np.arange(0, end, dt / 40)
        pa, pf, speed = ma.position(t), ma.position(fine), np.linalg.norm(ma.velocity(fine), axis=1)
        room = np.minimum(h * speed, np.maximum(length - pf[:, 0], 0.0))
        shift = rng.normal(size=2)
        shift /= np.linalg.norm(shift)
        need = np.full((2, 2), sep + (v + vb) / 2 * dt)
        need[1] = -np.inf  # a's braking room only

        def sampled(s, need=need, t=t, pa=pa, mb=mb, shift=shift, wa=path_a, wb=path_b, h=h):
            pos = np.stack([pa, mb.position(t) + s * shift], axis=1)
            wps = [wa, wb + s * shift]
            return _braking_slack(t, pos, np.diff(pos, axis=0), wps, h, need)[0]

        grid = np.linspace(-3.0, 3.0, 41)
        vals = np.array([sampled(s) for s in grid])
        for i in np.flatnonzero((vals[:-1] < 0) != (vals[1:] < 0)):
            lo, hi = grid[i], grid[i + 1]
            neg_lo = sampled(lo) < 0
            for _ in range(40):  # the shift where the sampled check is at its limit
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if (sampled(mid) < 0) == neg_lo else (lo, mid)
            s = hi if sampled(hi) >= 0 else lo
            assert sampled(s) >= 0
            q = mb.position(fine) + s * shift - pf
            along = np.clip(q[:, 0], 0.0, room)
            gap = np.hypot(q[:, 0] - along, q[:, 1]) - sep
            # instants with a room of at least 0.1 mm (below that, the separation check)
            limits.append(float(np.min(gap[room > 1e-4], initial=np.inf)))
            checked += 1
    assert checked >= 40
    assert min(limits) >= 0.0, min(limits)


def test_a_robot_that_never_moves_is_always_protected():
    b = RobotSpec("b", (6.0, 4.0), (6.0, 4.0))
    plan = _a_drives_over_the_start_of(b).plan_order(("a", "b"))
    _check(plan)
    assert plan.info["protected_starts"] == ["b"]
    assert len(plan.robot("a").waypoints) > 2


def test_checker_finds_a_follower_without_braking_room():
    """The checker measures the braking room: a plan made without headway, where the
    follower tails its leader at the separation, fails it once the problem asks for a
    headway; planned with that headway it passes."""
    from dataclasses import replace

    slow = KinematicLimits(max_velocity=0.4)
    robots = [
        RobotSpec("lead", (3.0, 4.0), (15.0, 4.0), limits=slow),
        RobotSpec("follow", (1.5, 4.0), (13.5, 4.0)),
    ]
    p = _problem(robots, size=(17.0, 8.0))
    tail = PrioritizedPlanner(p).plan(("lead", "follow"))
    assert verify_plan(tail).min_braking_slack == np.inf  # no headway: not measured
    with_h = replace(p, settings=replace(p.settings, headway=0.6))
    res = verify_plan(replace(tail, problem=with_h))
    assert not res.ok and res.min_braking_slack < -0.1
    assert any("braking room of follow" in v for v in res.violations), res.violations
    good = verify_plan(PrioritizedPlanner(with_h).plan(("lead", "follow")))
    assert good.ok and good.min_braking_slack >= -1e-9


def test_auto_tries_the_robot_that_failed_later_and_first_next():
    """While no order has worked, an order failing at robot X is followed by the
    tether-compatible order that keeps the robots before X and plans another robot
    right before it, and by the one that starts with X. In this team (a fuzzing case:
    connectivity with line of sight) the first heuristic order fails at r4, and the
    order with r6 planned before r4 works; the next heuristic order fails at r6, and
    the order from r6 works (within a 3 s budget the plain heuristics never got that
    far)."""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import fuzz_team

    doc = fuzz_team(
        "fuzz-17",
        (8, 17),
        (6, 20),
        model="diff_drive",
        communication={"range": 10.0, "line_of_sight": True},
        planner={"connectivity": True, "time_budget": 30.0},
    )
    sc = parse_scenario(doc, "fuzz-17")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan = pl.plan()
    _check(plan)
    tried = plan.info["orders_tried"]
    heuristic = pl.candidate_orders()
    solo, score = pl.solo_arrivals(), pl.blocking_scores()
    first = heuristic[0]
    assert tuple(tried[0]["order"]) == first
    assert tried[0]["result"].startswith("failed: robot r4:")
    k = first.index("r4")
    later = pl._connected_order(first[0], solo, score=score, prefix=first[:k], not_next="r4")
    assert later[:k] == first[:k] and later[k] != "r4"
    assert tuple(tried[1]["order"]) == later and tried[1]["result"] == "ok"
    # the next heuristic order fails at r6: then r6 later, then the order from r6
    failed = PlanningFailed("r6", "no path")
    after = pl._after_failure(heuristic[1], failed, None)
    k = heuristic[1].index("r6")
    assert after[0][:k] == heuristic[1][:k] and after[0][k] != "r6"
    from_r6 = pl._connected_order("r6", solo, score=score)
    assert after[1] == from_r6
    with pytest.raises(PlanningFailed, match="robot r6"):
        pl.plan_order(heuristic[1])
    _check(pl.plan_order(from_r6))


def test_a_line_of_sight_within_the_margin_fails_at_once():
    """Fuzz seed 289: r5 starts in sight of r1 only, and that line of sight grazes an
    obstacle (moved to pass 5 µm from it: within the searches' 9.4 µm margin; as drawn
    it passes 1.6 mm away, within the 0.020 m margin before stop 39, and since then it
    plans). The scenario's team is connected, but no tether can use that link: the
    planner says so at once instead of trying every order (120 orders and 47 s before)."""
    from mrpp_mj.scenario import parse_scenario
    from planner.connectivity import communication_links, components

    from .conftest import untethered_team

    doc = untethered_team()
    sc = parse_scenario(doc, "fuzz-289")
    prob = sc.problem
    starts = np.array([r.start for r in prob.robots])
    exact = communication_links(starts, prob.communication, prob.world.obstacles)
    assert len(components(exact, list(prob.names))) == 1
    pl = PrioritizedPlanner(prob, sc.name)
    tether = pl.tether_links(starts)
    assert not np.any(tether & ~exact)  # a subset of the scenario's links
    i, j = prob.names.index("r1"), prob.names.index("r5")
    assert exact[i, j] and not tether[i, j]
    t0 = time.perf_counter()
    with pytest.raises(PlanningFailed) as err:
        pl.plan()
    assert time.perf_counter() - t0 < 5.0
    msg = str(err.value)
    assert "at the start the robots that may stay tethered form components" in msg
    assert "{r1, r2, r3, r4} and {r5}" in msg and "line of sight of r1-r5" in msg
    # without connectivity it plans, and without line of sight the tether works
    _check(pl.plan(connectivity=False))
    from dataclasses import replace

    plain = replace(prob, communication=replace(prob.communication, line_of_sight=False))
    _check(PrioritizedPlanner(plain).plan())


def test_no_tether_compatible_order_fails_at_once():
    """Starts in a chain a-b-c-d and goals in a chain b-d-a-c (range 4 m, 3 m apart):
    both configurations are connected, but in every order some robot has no earlier
    robot in range at its start or at its goal, so no order keeps the tether."""
    starts = {"a": (2.0, 2.0), "b": (5.0, 2.0), "c": (8.0, 2.0), "d": (11.0, 2.0)}
    goals = {"b": (2.0, 10.0), "d": (5.0, 10.0), "a": (8.0, 10.0), "c": (11.0, 10.0)}
    robots = [RobotSpec(n, starts[n], goals[n]) for n in "abcd"]
    p = _problem(robots, size=(14.0, 12.0), comm=4.0, connectivity=True)
    pl = PrioritizedPlanner(p)
    for mode in ("auto", "given", "best"):
        with pytest.raises(PlanningFailed, match="in none does every robot start in range"):
            pl.plan(mode)
    assert all(pl._connected_order(n, pl.solo_arrivals()) is None for n in "abcd")
    _check(pl.plan("auto", connectivity=False))


def test_checker_certifies_a_tether_at_the_end_of_the_range():
    """A tether link held 0.03 m inside the range, beyond the planner's 0.02 m margin:
    on the 50 ms λ₂ grid the checker's allowance (0.05 m) breaks it; the windows
    that fail are checked again on the 5 ms samples (0.005 m), which certify it.
    (Fuzz-like seed 19 with line of sight: a link 0.02-0.05 m from an obstacle made
    the best plan fail the final check, and the team had no plan.) 0.06 m beyond the
    range still fails."""
    from dataclasses import replace

    from planner.verify import verify_plan

    def team(gap):
        a = RobotSpec("a", (2.0, 4.0), (2.0, 4.0))
        b = RobotSpec("b", (4.0, 4.0), (7.0 - gap, 4.0))
        return _problem([a, b], size=(12.0, 8.0), comm=5.0, connectivity=True)

    plan = PrioritizedPlanner(team(0.03)).plan()
    res = verify_plan(plan)
    assert res.ok and res.min_lambda2 > 0
    gone = team(-0.06)  # planned without the tether, then checked with it
    off = PrioritizedPlanner(gone).plan(connectivity=False)
    res = verify_plan(replace(off, connectivity=True))
    assert not res.ok and "communication graph λ₂ = 0" in res.violations[0]


def test_checker_certifies_links_between_robots_at_rest_just_inside_the_range():
    """Step by step (stop 38), the checker certifies a link from the larger of a step's
    two sampled distances plus the bow (a few micrometres): b parked 10 µm inside the
    range of a standing robot is certified (the speed bound, 5 mm at 1 m/s, broke it
    even though neither moves), 1 µm beyond it is not."""
    from dataclasses import replace

    from planner.verify import verify_plan

    for gap, ok in ((1e-5, True), (-1e-6, False)):
        a = RobotSpec("a", (2.0, 4.0), (2.0, 4.0))
        b = RobotSpec("b", (4.0, 4.0), (7.0 - gap, 4.0))
        p = _problem([a, b], size=(12.0, 8.0), comm=5.0, connectivity=True)
        plan = _motions(p, [[a.start], [b.start, b.goal]], [[], [0.0]])
        res = verify_plan(replace(plan, connectivity=True))
        assert res.ok == ok, (gap, res.violations)


def test_checker_certified_lambda2_is_sound_step_by_step():
    """Random motions of two robots around the end of the range: whenever the checker
    certifies the link (λ₂ above 0 at all times), the robots are within the range on
    a 0.1 ms grid too."""
    from dataclasses import replace

    from planner.verify import verify_plan

    rng = np.random.default_rng(5)
    certified = 0
    for _ in range(40):
        lim = KinematicLimits(rng.uniform(0.5, 2.0), rng.uniform(0.5, 3.0), 5.0)
        a = RobotSpec("a", (3.0, 4.0), (3.0, 4.0))
        ang = rng.uniform(-0.5, 0.5, 2)
        rad = 5.0 + rng.uniform(-0.05, 0.01, 2)
        ends = 3.0 + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        ends[:, 1] += 1.0
        b = RobotSpec("b", tuple(ends[0]), tuple(ends[1]), limits=lim)
        p = _problem([a, b], size=(12.0, 8.0), comm=5.0, connectivity=True)
        plan = replace(_motions(p, [[a.start], ends], [[], [0.0]]), connectivity=True)
        res = verify_plan(plan)
        if res.ok:
            certified += 1
            x = plan.positions(plan.time_grid(0.0001))
            assert np.max(np.linalg.norm(x[:, 0] - x[:, 1], axis=-1)) <= 5.0
    assert 5 <= certified < 40


def _sight_pair(robots, obstacles, comm=5.0):
    from dataclasses import replace

    p = _problem(robots, obstacles, size=(12.0, 8.0), comm=comm, connectivity=True)
    return replace(p, communication=replace(p.communication, line_of_sight=True))


def test_checker_certifies_links_at_rest_passing_just_clear_of_an_obstacle():
    """With line of sight, step by step (stop 39), the checker asks a link to pass an
    obstacle by as much as its ends can move within half a step: micrometres for robots
    at rest. A link between two robots at rest passing 20 µm from an obstacle's corner is
    certified (with the speed bound's 5 mm growth it was not); one whose link crosses
    the corner by 1 µm is not."""
    from dataclasses import replace

    from planner.verify import verify_plan

    square = [(5.0, 1.5), (5.4, 1.5), (5.4, 3.0 - 2e-5), (5.0, 3.0 - 2e-5)]
    # the link ends 4.9 m apart; lowered by 32 µm at b it crosses the corner (5.4, 3)
    for lift, ok in ((0.0, True), (-3.2e-5, False)):
        a = RobotSpec("a", (2.0, 3.0), (2.0, 3.0))
        b = RobotSpec("b", (2.0, 5.0), (6.9, 3.0 + lift))
        p = _sight_pair([a, b], [square], comm=5.0)
        plan = _motions(p, [[a.start], [b.start, b.goal]], [[], [0.0]])
        res = verify_plan(replace(plan, connectivity=True))
        assert res.ok == ok, (lift, res.violations)
        if not ok:
            assert "communication graph λ₂ = 0" in res.violations[0]


def test_checker_line_of_sight_certification_is_sound_step_by_step():
    """Random motions of two robots whose link sweeps past an obstacle's corner near the
    end of the range: whenever the checker certifies the link, on a 0.1 ms grid the
    robots are within the range and their link crosses no obstacle."""
    from dataclasses import replace

    from planner.sight import links_blocked
    from planner.verify import verify_plan

    rng = np.random.default_rng(7)
    block = np.array([(5.0, 1.0), (6.0, 1.0), (6.0, 3.0), (5.0, 3.0)])
    certified = 0
    for _ in range(40):
        lim = KinematicLimits(rng.uniform(0.5, 2.0), rng.uniform(0.5, 3.0), 5.0)
        a = RobotSpec("a", (2.0, 3.0), (2.0, 3.0))
        # seen from a, b dips towards the corner (6, 3) and back (below angle 0 the
        # link crosses the obstacle), 0-10 mm inside the range
        ang = rng.uniform(0.0, 1e-4, 3)
        ang[1] = rng.uniform(-1e-5, 3e-5)
        rad = 5.0 - rng.uniform(0.0, 0.01, 3)
        pts = 2.0 + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        pts[:, 1] += 1.0
        b = RobotSpec("b", tuple(pts[0]), tuple(pts[2]), limits=lim)
        p = _sight_pair([a, b], [block], comm=5.0)
        plan = replace(_motions(p, [[a.start], pts], [[], [0.0, 0.5]]), connectivity=True)
        res = verify_plan(plan)
        if res.ok:
            certified += 1
            x = plan.positions(plan.time_grid(0.0001))
            assert np.max(np.linalg.norm(x[:, 0] - x[:, 1], axis=-1)) <= 5.0
            assert not links_blocked(x, [block]).any()
    assert 5 <= certified < 40


def test_goals_just_inside_the_range_plan_with_a_priority_order():
    """Tether robots standing still are counted in range exactly (up to the checker's
    bow): three goals 5.99 m apart under a 6 m range plan by a priority order at the
    solo makespan (before stop 38 no order did, within the searches' 0.02 m margin, and
    only relay moves planned them), and their links hold on a 1 ms grid; 6.0 m apart
    (at the range) they still do not, and the planner says by how much."""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import at_range_team

    def team(far):
        return parse_scenario(at_range_team(far), "test")

    sc = team(5.99)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan = pl.plan()
    _check(plan)
    assert not plan.info.get("relay") and not plan.info.get("one_at_a_time")
    assert plan.makespan == pytest.approx(max(pl.solo_arrivals().values()), abs=1e-6)
    t = np.arange(0.0, plan.makespan + 1.0, 0.001)
    w = communication_weights(plan.positions(t), sc.problem.communication)
    assert np.all(lambda2_series(w) > 0)
    sc = team(6.0)
    with pytest.raises(PlanningFailed, match="µm allowance for the motion between its samples"):
        PrioritizedPlanner(sc.problem, sc.name).plan()


def test_goal_links_just_clear_of_an_obstacle_plan_with_line_of_sight():
    """With line of sight (since stop 39), the goals 5.99 m apart under a 6 m range, and
    a pillar whose edge runs 5 mm beside the middle of the r1-r2 goal link (within the
    searches' 0.02 m margin for robots standing still, and 0.17 m from a tether
    piece's middle for robots on the move, which ruled every order out before; r2
    comes to its goal from the other side of the link, which its links to r1 then
    sweep 5 mm clear of the pillar, more than the 2.5 mm the checker allows for): a
    priority order plans them, and on a 1 ms grid every link of the plan's
    communication graph holds with its line of sight; with the pillar moved to cross
    the link by 1 µm, the scenario checks refuse the team as disconnected."""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import at_range_team

    def team(lift):
        doc = at_range_team(5.99)
        doc["communication"]["line_of_sight"] = True
        y = 8.0 + lift
        doc["obstacles"].append([[22.7, y], [23.3, y], [23.3, y + 0.6], [22.7, y + 0.6]])
        return parse_scenario(doc, "test")

    sc = team(5e-3)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan = pl.plan()
    _check(plan)
    assert not plan.info.get("relay") and not plan.info.get("one_at_a_time")
    t = np.arange(0.0, plan.makespan + 1.0, 0.001)
    w = communication_weights(
        plan.positions(t), sc.problem.communication, obstacles=sc.problem.world.obstacles
    )
    assert np.all(lambda2_series(w) > 0)
    from planner.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"goal configuration is disconnected .* sight"):
        team(-1e-6)


def test_starts_in_range_of_a_hub_start_only_plan_with_the_hub_held():
    """bench/planfuzz.py --at-range seed 189: three starts 13 µm, 16 µm and 2.4 cm inside
    the range of r0's start and of no other (smooth weights). Whichever robot goes
    first, a robot planned after it is in range at t=0 only while the robots before it
    stand at their starts (counted exactly since stop 38), and they leave at once:
    the failure says so (LeftTooSoon, not a failure of the start's position), the
    held orders hold them there, and hold the robots before each later robot that
    fails the same way; a held order plans and passes the checker. Before, every
    order failed at the start, and no held order was tried for it."""
    from mrpp_mj.scenario import parse_scenario
    from planner.errors import LeftTooSoon

    doc = {
        "name": "at-range-189",
        "workspace": {"size": [40.0, 30.0]},
        "random_obstacles": {"count": 5, "seed": 189, "spacing": 1.0},
        "robots": [
            {"name": "r0", "start": [9.604508, 21.545334], "goal": [29.777282, 19.221385]},
            {"name": "r1", "start": [11.862631, 24.300792], "goal": [27.619581, 22.056165]},
            {"name": "r2", "start": [10.902089, 24.863154], "goal": [33.117327, 20.455912]},
            {"name": "r3", "start": [6.766394, 23.65795], "goal": [36.550644, 19.505512]},
        ],
        "communication": {"range": 3.5625500147052165, "weight": "smooth"},
        "planner": {"connectivity": True, "time_budget": 5.0},
    }
    sc = parse_scenario(doc, "test")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    with pytest.raises(LeftTooSoon, match="only while they stand at their starts"):
        pl.plan_order(("r0", "r1", "r2", "r3"), True)
    plan = pl.plan_order(("r0", "r1", "r2", "r3"), True, release={"r0": 5.0})
    _check(plan)
    plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    _check(plan)
    ok = [t["result"] for t in plan.info["orders_tried"] if t["result"].startswith("ok")]
    assert ok and "held at their starts" in ok[0]


def test_a_failure_after_the_same_motions_is_not_searched_again():
    """A robot's plan is cached by the motions before it and the later starts it
    protects, and a failure stands for any superset of those starts. In this
    line-of-sight team (random, seed 54) r2 > r3 > r4 > ... fails at r4; the order
    is planned again protecting every start; r2 and r3 move as before, and r4's
    failure protecting fewer starts stands. (Seed 37, r2 > r1 > r5, was the example
    until stop 39, when robots standing still came to count exactly with line of
    sight too, and r5 found a way; its failure had been searched again, 3 s of the 8 s
    the order took.)"""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import sight_team

    sc = parse_scenario(sight_team(54, time_budget=10.0), "los-54")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    calls = []
    search = pl._plan_robot

    def counted(name, *args, **kwargs):
        calls.append(name)
        return search(name, *args, **kwargs)

    pl._plan_robot = counted
    order = ("r2", "r3", "r4", "r1", "r5")
    with pytest.raises(PlanningFailed, match="robot r4: no collision-free and connected"):
        pl.plan_order(order, check=False)
    assert calls == ["r2", "r3", "r4", "r2", "r3"]
    n = len(calls)
    with pytest.raises(PlanningFailed, match="robot r4"):
        pl.plan_order(order, check=False)
    assert len(calls) == n  # all cached
    _check(pl.plan_order(("r4", "r2", "r3", "r1", "r5")))  # others work


def test_repair_rounds_skip_orders_without_a_tether():
    """With connectivity the repair rounds only plan tether-compatible orders: an order
    in which some robot starts or ends out of range of every earlier robot fails at
    once, and used up the rounds' order budget (6 of the 15 orders tried here)."""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import fuzz_team

    doc = fuzz_team(
        "rand-22",
        (12, 22),
        (6, 25),
        model="holonomic",
        communication={"range": 6.0},
        planner={"connectivity": True, "time_budget": 3.0},
    )
    sc = parse_scenario(doc, "rand-22")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan = pl.plan()
    _check(plan)
    names = list(sc.problem.names)
    at_start = pl.tether_links(np.array([r.start for r in sc.problem.robots]))
    at_goal = pl.tether_links(np.array([r.goal for r in sc.problem.robots]))

    def compatible(order):
        idx = [names.index(n) for n in order]
        return all(
            at_start[i, idx[:k]].any() and at_goal[i, idx[:k]].any() for k, i in enumerate(idx) if k
        )

    heuristic = set(pl.candidate_orders())
    repairs = [tuple(t["order"]) for t in plan.info["orders_tried"]]
    repairs = [o for o in repairs if o not in heuristic]
    assert repairs and all(compatible(o) for o in repairs)


def test_a_released_robot_waits_at_its_start():
    """``release``: a robot leaves its start no earlier than its release time; alone
    it then arrives exactly that much later than alone at once."""
    a = RobotSpec("a", (1.0, 4.0), (11.0, 4.0))
    b = RobotSpec("b", (1.0, 1.0), (11.0, 1.0))
    p = _problem([a, b], size=(12.0, 8.0))
    pl = PrioritizedPlanner(p)
    plan = pl.plan_order(("a", "b"), release={"a": 3.0, "b": 0.0})
    _check(plan)
    solo = pl.solo_arrivals()
    assert plan.robot("a").motion.departures[0] >= 3.0 - 1e-9
    assert plan.robot("a").arrival_time == pytest.approx(3.0 + solo["a"], abs=1e-6)
    assert plan.robot("b").arrival_time == pytest.approx(solo["b"], abs=1e-6)
    assert plan.info["released"] == {"a": 3.0}


def test_held_robots_let_a_later_robot_keep_up():
    """A random 5-robot line-of-sight team (seed 99): in r1 > r2 > r4 > r3 > r5, r5
    cannot stay tethered to robots that run ahead. Held at their starts until twice
    r5's time alone, they wait in range while r5 drives to its goal, and the plan
    passes the checker. ``auto`` tries that after the orders fail (``_held_orders``).
    (Seed 96 was the example until stop 39, when robots standing still came to count
    exactly with line of sight too, and that order planned.)"""
    from mrpp_mj.scenario import parse_scenario

    from .conftest import sight_team

    sc = parse_scenario(sight_team(99, time_budget=30.0), "los-99")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    order = ("r1", "r2", "r4", "r3", "r5")
    with pytest.raises(PlanningFailed, match="robot r5"):
        pl.plan_order(order, check=False)
    hold = 2 * pl.solo_arrivals()["r5"]
    plan = pl.plan_order(order, release={n: hold for n in order[:4]})
    _check(plan)
    assert plan.metrics()["min_lambda2"] > 0
    for n in order[:4]:
        assert plan.robot(n).motion.departures[0] >= hold - 1e-9


def test_the_checker_certifies_lambda2_only_when_asked_or_required():
    """Without connectivity the planner's own check skips the λ₂ certification (most of
    the check's time), which then reads NaN; asked for, it is the certified minimum,
    a lower bound of the plan's sampled λ₂. With connectivity it is always certified."""
    import math

    sc = load_scenario("random-10")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    off = pl.plan(order="given", connectivity=False)
    quick, full = verify_plan(off, lambda2=False), verify_plan(off)
    assert quick.ok and full.ok and quick.violations == full.violations
    assert quick.min_separation_slack == full.min_separation_slack
    assert math.isnan(quick.min_lambda2)
    assert 0.0 <= full.min_lambda2 <= off.metrics()["min_lambda2"] + 1e-9
    on = pl.plan(order="given", connectivity=True)
    assert verify_plan(on, lambda2=False).min_lambda2 == verify_plan(on).min_lambda2 > 0.0


@pytest.mark.parametrize("where", ["start", "goal"])
def test_robots_within_the_certification_margin_are_told_how_far_to_move(where):
    """Two robots exactly r_i + r_j + clearance apart at their starts (or goals) are a
    valid scenario, but the planner keeps a certification margin (the checker samples
    every 5 ms and allows for the bow of the motion between samples, 0.1 mm with the
    float margin, not 5 mm since stop 21): the failure says so and how much further
    apart to place them, and with that much more they plan."""
    import re

    from mrpp_mj.scenario import parse_scenario

    def team(gap):
        a = {"name": "a", "start": [2.0, 4.0], "goal": [10.0, 2.0]}
        b = {"name": "b", "start": [2.6 + gap, 4.0], "goal": [10.0, 6.0]}
        if where == "goal":
            b = {"name": "b", "start": [2.0, 6.0], "goal": [10.6 + gap, 2.0]}
        doc = {"name": "row", "workspace": {"size": [12.0, 8.0]}, "robots": [a, b]}
        doc["planner"] = {"connectivity": False}
        return parse_scenario(doc, "row").problem

    with pytest.raises(PlanningFailed) as caught:
        PrioritizedPlanner(team(0.0), "row").plan()
    why = str(caught.value.__cause__)
    assert "0.0000 m beyond r_i + r_j + clearance" in why and "certification margin" in why
    more = float(re.search(r"at least ([0-9.]+) m further apart", why).group(1))
    assert 0.0 < more < 0.0005
    plan = PrioritizedPlanner(team(more), "row").plan()
    assert verify_plan(plan).ok
