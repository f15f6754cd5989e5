"""The relay search (planner/relay.py): a connected team moved one robot and one edge
at a time, the planner's last resort with connectivity."""

import dataclasses
import itertools
import time

import numpy as np
import pytest

from mrpp_mj.report import format_report, plan_report
from mrpp_mj.scenario import parse_scenario
from planner import relay
from planner.connectivity import communication_weights, lambda2_series
from planner.errors import PlanningFailed
from planner.prioritized import PrioritizedPlanner
from planner.verify import verify_plan

from .conftest import at_range_team, sight_team, swap_team


def _sight_team(seed, budget=10.0):
    """A bench/planner.py --sight team (5 robots, line of sight, connectivity on)."""
    return parse_scenario(sight_team(seed, f"sight-{seed}", time_budget=budget), "test")


@pytest.mark.parametrize("seed", [56, 61])
def test_relay_moves_plan_teams_no_priority_order_nor_one_at_a_time_plans(seed):
    """Bench seeds 56 and 61 (and 55 until stop 39, which moves one at a time since
    robots standing still count exactly with line of sight too): no priority order of
    the 120 plans, nor the team moving one robot at a time straight to its goal;
    crawling one robot and one edge at a time does. The moves found one at a time are
    made together where they can be (fewer phases than moves, so a makespan below the
    moves' total time, and under 2.6 times the slowest robot's trip alone: 3.4 and 2.5
    times with stop 36's phases, each beginning when every move of the one before had
    ended), and the plan passes the independent checker with λ₂ above the threshold,
    also on a grid five times as fine."""
    sc = _sight_team(seed)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    assert pl._one_at_a_time(time.perf_counter() + 30)[0] is None
    plan, why = relay.relay_plan(pl, time.perf_counter() + 30)
    assert plan is not None and why == ""
    assert plan.connectivity and plan.info["relay"]
    moves = sorted(
        (d, d + p.duration)
        for r in plan.robots
        for d, p in zip(r.motion.departures, r.motion.profiles, strict=True)
    )
    assert len(moves) == plan.info["relay_moves"] > plan.info["relay_phases"] >= 2
    assert plan.makespan < sum(end - start for start, end in moves) - 1.0
    assert plan.makespan < 2.6 * max(pl.solo_arrivals().values())
    overlaps = sum(s2 < e1 - 1e-9 for (_, e1), (s2, _) in itertools.pairwise(moves))
    assert overlaps > 0  # some moves are made together
    pl._checked(plan)  # raises unless the checker and the λ₂ threshold pass
    fine = verify_plan(plan, dt=0.001)
    assert fine.ok and fine.min_lambda2 > sc.problem.communication.min_lambda2
    ends = {r.name: r.motion.position(np.array([plan.makespan]))[0] for r in plan.robots}
    for r in sc.problem.robots:
        assert np.allclose(ends[r.name], r.goal)
    # `auto`'s re-insertion rounds re-plan robots of each crawl: the report then says
    # the crawl was the first plan
    for base in (plan, pl._reinsert(plan, lambda _: True)):
        text = format_report(plan_report(pl, base, None))
        assert "crawls in" in text
        assert ("(its first plan; re-planned below)" in text) == (base is not plan)
    assert base is not plan and base.info["reinserted"]


def test_auto_plans_relay_moves_when_no_order_is_tether_compatible():
    """Starts in a chain a-b-c-d, goals in a chain b-d-a-c: no priority order can keep
    the sequential tether (found at once); the relay search plans it at once, the four
    moves in one phase. The report says how the team moves. (Until stop 39 the example
    was bench seed 82, whose goal links pass 0.01-0.02 m from an obstacle, within the
    tether's margin then; since robots standing still count exactly with line of
    sight too, a priority order plans it.)"""
    sc = parse_scenario(swap_team(), "test")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    with pytest.raises(PlanningFailed, match="no order keeps the team connected"):
        pl.check_tether()
    assert relay._margins(sc.problem).moving == 0.05
    t0 = time.perf_counter()
    plan = pl.plan()
    assert time.perf_counter() - t0 < 5.0  # the budget is 10 s: the search ends at once
    assert plan.info["relay"] and verify_plan(plan).ok
    assert plan.info["orders_tried"] == [
        {"order": list(plan.order), "result": "ok (relay moves: no tether-compatible order)"}
    ]
    text = format_report(plan_report(pl, plan, None))
    moves, phases = plan.info["relay_moves"], plan.info["relay_phases"]
    assert f"the team crawls in {moves} relay moves (each robot along one edge" in text
    assert f"made in {phases} phase{'s' if phases > 1 else ''}" in text
    assert f"{plan.info['relay_together']} moves made while another robot moves" in text


def test_relay_search_keeps_its_links_clear_by_its_margin_between_samples():
    """Every instant of a relay plan lies within the margin of a sample where the moving
    robot's links were counted that much longer: λ₂ with every link exact, on a grid of
    1 ms, stays above the threshold, and no link of a moving robot is longer than the
    range at any instant."""
    sc = _sight_team(61)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan, _ = relay.relay_plan(pl, time.perf_counter() + 30)
    assert plan is not None
    t = np.arange(0.0, plan.makespan, 0.001)
    pos = plan.positions(t)  # (T, N, 2)
    w = communication_weights(pos, sc.problem.communication, obstacles=sc.problem.world.obstacles)
    assert np.all(lambda2_series(w) > sc.problem.communication.min_lambda2)


def test_relay_search_says_when_the_ends_are_connected_only_at_the_range():
    """Two robots whose goals are 2 µm inside a 5 m range: connected, but not with the
    smallest margin the relay search counts its moving links with, nor with the
    checker's bow the priority orders count robots standing still with; the planner's
    failure gives the orders', moving one at a time's and the relay search's reasons.
    At 4.998 m (before stop 38 the same failure, within the orders' 0.018 m margin) a
    priority order plans them."""

    def doc(goal_b):
        return {
            "name": "edge",
            "workspace": {"size": [12.0, 6.0]},
            "robots": [
                {"name": "a", "start": [1.0, 3.0], "goal": [3.0, 3.0]},
                {"name": "b", "start": [2.0, 3.0], "goal": [goal_b, 3.0]},
            ],
            "communication": {"range": 5.0},
            "planner": {"connectivity": True, "time_budget": 5.0},
        }

    sc = parse_scenario(doc(8.0 - 2e-6), "test")
    assert relay._margins(sc.problem) is None
    with pytest.raises(PlanningFailed) as err:
        PrioritizedPlanner(sc.problem, sc.name).plan()
    msg = str(err.value)
    assert "no priority order gave a valid plan: all 2 orders tried" in msg
    assert "µm allowance for the motion between its samples (5 ms apart) on the range 5 m" in msg
    assert "place the goals closer together" in msg
    assert "the start or the goal configuration is connected only within 0.005 m" in msg
    sc = parse_scenario(doc(7.998), "test")
    assert relay._margins(sc.problem) is None
    plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    assert not plan.info.get("relay") and plan.info["orders_tried"][0]["result"] == "ok"


def test_no_relay_moves_for_a_replan_with_robots_in_trouble():
    """A replan's held robots (in trouble: they cannot be relied on to leave their stop
    points in time) would move on the relay plan's own schedule: with one held, the
    chain swap (no tether-compatible order) fails as it did before the relay search."""
    sc = parse_scenario(swap_team(), "test")
    pl = PrioritizedPlanner(sc.problem, sc.name, held=frozenset({"a"}))
    assert not pl._relay_allowed()
    with pytest.raises(PlanningFailed, match="no order keeps the team connected"):
        pl.plan()


def test_relay_moves_with_a_headway_are_made_one_at_a_time():
    """With ``planner.headway`` the checker keeps every moving robot's braking room clear:
    a lone moving robot's lies on its own edge, clear of the robots standing, but two
    moving together are not checked for it here, so no moves are made together."""
    sc = _sight_team(61)
    settings = dataclasses.replace(sc.problem.settings, headway=0.4)
    prob = dataclasses.replace(sc.problem, settings=settings)
    pl = PrioritizedPlanner(prob, sc.name)
    plan, _ = relay.relay_plan(pl, time.perf_counter() + 30)
    assert plan is not None
    assert plan.info["relay_phases"] == plan.info["relay_moves"]
    assert plan.info["relay_together"] == 0
    pl._checked(plan)


def test_relay_moves_with_a_robot_that_stays_where_it_is():
    """A robot whose goal is its start ends at its start vertex (its goal vertex, at the
    same point, has no edge to it: the search found no way before)."""
    base = _sight_team(61).to_dict()
    base["robots"][4]["goal"] = base["robots"][4]["start"]
    sc = parse_scenario(base, "test")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan, why = relay.relay_plan(pl, time.perf_counter() + 30)
    assert plan is not None, why
    pl._checked(plan)
    still = plan.robots[4].motion
    assert np.allclose(
        still.position(np.array([0.0, plan.makespan])), [sc.problem.robots[4].start] * 2
    )


def _orders_fail(monkeypatch, wait=0.0):
    """Every priority order fails (after ``wait`` seconds): since stop 39 the bench's
    line-of-sight teams that crawled before (seeds 55, 56, 59, 61, 82) all have one."""

    def fail(self, order, *args, **kwargs):
        time.sleep(wait)
        raise PlanningFailed(None, f"order {' > '.join(order)}: failed (stub)")

    monkeypatch.setattr(PrioritizedPlanner, "plan_order", fail)


def test_relay_search_gets_its_least_time_when_the_orders_used_up_the_budget(monkeypatch):
    """With no plan in hand the relay search gets at least RELAY_LEAST past the budget
    (line-of-sight-crawl with diff-drive robots had 0.02 s of its 3 s left for it): seed
    61, whose orders (failing here) use up the budget."""
    from planner import orders

    _orders_fail(monkeypatch, wait=0.25)
    sc = _sight_team(61, budget=0.2)
    t0 = time.perf_counter()
    plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    assert plan.info["relay"]
    assert time.perf_counter() - t0 < 0.2 + 0.25 + orders.RELAY_LEAST + 3.0


def test_a_relay_plan_that_fails_the_check_is_reported_not_returned(monkeypatch):
    """The independent checker passes every relay plan before it is returned: one that
    fails it (here each robot alone on its shortest path, which loses the team's
    connectivity) is not returned, and the failure says so."""
    from planner import orders
    from planner.plan import Plan

    def bad_relay(planner, until):
        robots = tuple(planner.solo_plan(r) for r in planner.problem.robots)
        info = {"relay": True, "relay_moves": len(robots), "relay_phases": 1}
        return Plan(planner.problem, planner.problem.names, robots, info=info), ""

    monkeypatch.setattr(orders, "relay_plan", bad_relay)
    with monkeypatch.context() as m:
        _orders_fail(m)
        sc = _sight_team(61, budget=0.2)
        with pytest.raises(PlanningFailed, match=r"the relay plan failed the check: .*λ₂"):
            PrioritizedPlanner(sc.problem, sc.name).plan()
    sc = parse_scenario(swap_team(0.2), "test")  # no tether-compatible order: the relay alone
    with pytest.raises(
        PlanningFailed, match=r"no order keeps the team connected.*relay plan failed"
    ):
        PrioritizedPlanner(sc.problem, sc.name).plan()


@pytest.mark.parametrize("seed", [60, 76, 80])
def test_relay_search_keeps_every_way_into_a_configuration(seed):
    """Bench seeds 60, 76 and 80 (which priority orders plan): the relay search alone gave
    up on them after its 8 000 configurations (about 20 s) while it dropped the dearer ways
    into a configuration as it queued them, and lost the configuration when the cheapest
    way failed its check; with every way kept it plans each within a second."""
    sc = _sight_team(seed)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    t0 = time.perf_counter()
    plan, why = relay.relay_plan(pl, time.perf_counter() + 30)
    assert plan is not None, why
    assert time.perf_counter() - t0 < 5.0
    pl._checked(plan)


def test_relay_search_keeps_the_best_plan_of_its_weights():
    """Each weight's search gives another plan; with time for all of them the one that
    scores best is kept (bench seed 56: makespan 51.4 s against 71.1 s with weight 10
    alone, the first to plan)."""
    sc = _sight_team(56)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    first, _ = relay.relay_plan(pl, time.perf_counter() + 30, weights=(10.0,))
    best, _ = relay.relay_plan(pl, time.perf_counter() + 30)
    assert first is not None and best is not None
    assert pl.score(best) < pl.score(first) - 0.1
    assert best.makespan < first.makespan - 5.0
    pl._checked(best)


def test_relay_moves_depart_in_turn_as_soon_as_the_team_keeps_its_conditions(monkeypatch):
    """The timing of the search's moves (bench seed 61): they depart in the search's
    order, each once its robot's move before it has ended; most depart while moves of
    other robots are under way, not only when the team is at rest, and some before
    those moves end. With the check refusing everything, the moves are made one after
    the other, as the search found them, and that plan passes too."""
    sc = _sight_team(61)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    seen = []
    timed = relay._timed

    def spy(planner, graphs, moves, sep, margins, **kw):
        seen.append(moves)
        return timed(planner, graphs, moves, sep, margins, **kw)

    monkeypatch.setattr(relay, "_timed", spy)
    plan, _ = relay.relay_plan(pl, time.perf_counter() + 30, weights=(3.0,))
    moves = seen[0]
    deps, ends = [], []
    count = [0] * len(plan.robots)
    for i, _a, _b in moves:
        m = plan.robots[i].motion
        deps.append(float(m.departures[count[i]]))
        ends.append(deps[-1] + m.profiles[count[i]].duration)
        if count[i]:
            assert deps[-1] >= float(m.arrivals[count[i] - 1]) - 1e-9
        count[i] += 1
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(deps))
    under_way = [
        k for k in range(1, len(moves)) if deps[k] < max(ends[:k]) - 1e-9
    ]  # some move before it has not ended
    assert len(under_way) >= len(moves) // 2
    mid = [  # departs while a move of another robot goes on, before it ends
        k
        for k in under_way
        if any(
            moves[j][0] != moves[k][0] and deps[j] < deps[k] - 1e-9 and deps[k] < ends[j] - 0.1
            for j in range(k)
        )
    ]
    assert mid
    pl._checked(plan)
    assert verify_plan(plan, dt=0.001).ok

    monkeypatch.setattr(relay, "_together_ok", lambda *args: False)
    seen.clear()
    one, _ = relay.relay_plan(pl, time.perf_counter() + 30, weights=(3.0,))
    assert seen[0] == moves
    spans = sorted(
        (float(d), float(d + p.duration))
        for r in one.robots
        for d, p in zip(r.motion.departures, r.motion.profiles, strict=True)
    )
    assert all(s2 >= e1 - 1e-9 for (_, e1), (s2, _) in itertools.pairwise(spans))
    assert one.info["relay_phases"] == len(moves) and one.info["relay_together"] == 0
    assert one.makespan > plan.makespan + 10.0
    pl._checked(one)


def _at_range(gap):
    """Three robots in a row whose goals spread out to ``gap`` apart, range 6 m."""
    return parse_scenario(at_range_team(gap), "test")


def test_relay_moves_stop_part_of_the_way_along_an_edge_when_vertices_are_too_far_apart():
    """Goals 1 cm inside the range (5.99 m apart, range 6 m), the relay search alone
    (with its own margins, at least 5 mm; a priority order plans this team since stop
    38): on the visibility graphs every move from the start
    configuration (to an obstacle's corner or a goal, all more than 6 m from a robot
    that stands) loses the team's range, so the relay search finds no moves. With stops
    every quarter of the range along the edges the team crawls to its goals, and the
    plan passes the checker; the priority order is better. A search that took
    every configuration its moves reach is not repeated with the other weights."""
    sc = _at_range(5.99)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plain = [pl.graph(r) for r in sc.problem.robots]
    got, why = relay._relay(pl, plain, relay._margins(sc.problem), time.perf_counter() + 30, None)
    assert got is None and "no moves reach the goals (1 configurations)" in why
    # every configuration the moves reach was taken: the other weights would take the
    # same ones, so they are not tried
    assert why == "weight 10: no moves reach the goals (1 configurations)"
    plan, why = relay.relay_plan(pl, time.perf_counter() + 30)
    assert plan is not None, why
    assert plan.info["relay_stops"] == pytest.approx(1.5)
    n_plain = max(g.n_vertices for g in plain)
    assert any(v >= n_plain for r in plan.robots for v in r.vertex_ids)  # a stop on an edge
    pl._checked(plan)
    assert verify_plan(plan, dt=0.001).ok
    ends = {r.name: r.motion.position(np.array([plan.makespan]))[0] for r in plan.robots}
    for r in sc.problem.robots:
        assert np.allclose(ends[r.name], r.goal)
    # since stop 38 a priority order plans the team itself (robots standing still are
    # counted in range exactly), and better than the crawl
    best = PrioritizedPlanner(sc.problem, sc.name).plan()
    assert not best.info.get("relay") and verify_plan(best).ok
    assert pl.score(best) < pl.score(plan)
    text = format_report(plan_report(pl, plan, None))
    assert "stops every 1.5 m along the edges" in text
    assert "(its first plan; re-planned below)" not in text


def test_relay_stops_along_the_edges_of_a_visibility_graph():
    """Every edge longer than the step gets stops at most the step apart, on the edge and
    joined only to their neighbours along it; the edge itself and every vertex stay, so
    the shortest paths keep their lengths."""
    from planner.search import dijkstra

    sc = _sight_team(61)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    g = pl.graph(sc.problem.robots[0])
    fine = relay._subdivided(g, 1.5)
    n = g.n_vertices
    assert np.array_equal(fine.points[:n], g.points) and fine.kinds[:n] == g.kinds
    assert set(fine.kinds[n:]) == {"extra"} and fine.vertex("goal", "r1") == g.vertex("goal", "r1")
    assert (fine.adjacency[:n, :n] != g.adjacency).nnz == 0
    lengths = g.adjacency.data
    assert fine.n_vertices - n == int(np.sum(np.ceil(lengths / 1.5 - 1e-9) - 1)) // 2
    for v in range(n, fine.n_vertices):
        nbrs, w = fine.neighbors(v)
        assert len(nbrs) == 2 and np.all(w <= 1.5 + 1e-9)
        a, b = fine.points[nbrs]
        # on the segment between its neighbours
        assert np.isclose(
            np.linalg.norm(a - fine.points[v]) + np.linalg.norm(b - fine.points[v]),
            np.linalg.norm(a - b),
        )
    s, t = g.vertex("start", "r1"), g.vertex("goal", "r1")
    assert dijkstra(fine, s, t).length == pytest.approx(dijkstra(g, s, t).length, rel=1e-12)


#: bench/planfuzz.py seed 288's team (coordinates to 0.1 mm), connectivity on, a
#: 0.4 s headway
_KEYS = ("name", "start", "goal", "radius", "max_velocity", "max_acceleration", "max_jerk", "model")
_PLANFUZZ_288 = {
    "name": "planfuzz-288",
    "workspace": {"size": [24.0, 16.0]},
    "obstacles": [
        [
            [10.0127, 13.851],
            [9.1794, 14.0313],
            [8.2564, 13.3778],
            [8.2107, 12.3405],
            [9.3642, 11.5766],
            [10.1332, 11.8561],
            [10.5519, 13.0923],
        ],
        [
            [8.037, 7.1383],
            [8.8365, 7.5112],
            [8.9848, 7.9182],
            [8.5786, 8.7402],
            [7.7817, 8.802],
            [7.3048, 8.3],
            [7.3866, 7.5386],
        ],
        [
            [18.8465, 13.1376],
            [19.179, 13.618],
            [18.9401, 14.4515],
            [18.2615, 14.6791],
            [17.7446, 14.4261],
            [17.5769, 13.488],
            [17.9498, 13.0843],
        ],
        [
            [20.9887, 9.3902],
            [20.958, 9.7854],
            [20.5495, 10.0993],
            [20.0353, 9.925],
            [19.8995, 9.4388],
            [20.2693, 9.0159],
            [20.8509, 9.1545],
        ],
        [
            [4.9839, 13.1102],
            [4.6479, 12.0851],
            [4.9464, 11.4857],
            [5.7513, 11.1228],
            [6.6976, 11.5641],
            [6.7712, 12.8885],
            [5.625, 13.4241],
        ],
    ],
    "robots": [
        dict(zip(_KEYS, r, strict=True))
        for r in [
            ("r1", [3.391, 1.03], [8.007, 3.898], 0.4251, 1.0571, 0.7836, 2.6342, "holonomic"),
            ("r2", [4.142, 3.675], [8.786, 3.936], 0.2361, 0.8802, 0.5586, 7.3511, "holonomic"),
            ("r3", [2.816, 0.651], [2.032, 5.747], 0.161, 0.6762, 1.048, 6.7522, "holonomic"),
            ("r4", [0.794, 1.877], [11.183, 3.501], 0.4175, 0.453, 2.416, 9.1883, "diff_drive"),
            ("r5", [3.847, 2.905], [7.185, 3.124], 0.3098, 0.9018, 1.6384, 5.1892, "holonomic"),
        ]
    ],
    "communication": {"range": 11.8203, "line_of_sight": False},
    "planner": {"connectivity": True, "time_budget": 3.0, "headway": 0.4, "clearance": 0.1},
}


def test_relay_moves_keep_the_braking_room_the_checker_allows_for_with_a_headway():
    """With a headway the checker keeps every moving robot's braking room the
    separation plus (v_i + v_j) * 2.5 ms away from everyone (its motion between
    samples); the relay search kept only 0.1 mm more than the separation, and on
    planfuzz seed 288's team (forced connected) its plan failed the check (r3 1.8 mm
    inside r1's braking room). Each move now keeps that margin from the robots
    standing: whatever plan it finds passes."""
    sc = parse_scenario(_PLANFUZZ_288, "test")
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan, why = relay.relay_plan(pl, time.perf_counter() + 3, weights=(10.0,))
    if plan is not None:
        pl._checked(plan)  # raises when the check fails
    else:
        assert "gave up" in why


def test_relay_moves_straight_on_are_made_as_one(monkeypatch):
    """A robot's moves in a row along one straight line (stops along an edge, or a
    vertex in line) sweep the points of one move while the others stand: they are
    made as one, without the stop. Moves with another robot's between them, or that
    turn, stay apart. The at-range team's crawl makes 6 moves instead of 10, r3 2
    instead of 6, and passes the checker."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.5, 0.0], [2.5, 1.0], [4.0, 0.0]])
    pos = [pts, pts]
    moves = [(0, 0, 1), (0, 1, 2), (1, 0, 3), (0, 2, 4), (0, 4, 3)]
    assert relay._merged(moves, pos) == [(0, 0, 2), (1, 0, 3), (0, 2, 4), (0, 4, 3)]
    assert relay._merged([(0, 0, 1), (0, 1, 2), (0, 2, 4)], pos) == [(0, 0, 4)]
    assert relay._merged([(0, 0, 2), (0, 2, 1)], pos) == [(0, 0, 2), (0, 2, 1)]  # back
    sc = _at_range(5.99)
    pl = PrioritizedPlanner(sc.problem, sc.name)
    plan, why = relay.relay_plan(pl, time.perf_counter() + 30)
    assert plan is not None, why
    pl._checked(plan)
    assert verify_plan(plan, dt=0.001).ok
    monkeypatch.setattr(relay, "_merged", lambda moves, pos: moves)
    apart, _ = relay.relay_plan(pl, time.perf_counter() + 30)
    assert apart is not None
    assert plan.info["relay_moves"] < apart.info["relay_moves"]
    segments = {r.name: len(r.motion.departures) for r in plan.robots}
    assert sum(segments.values()) == plan.info["relay_moves"]
    assert segments["r3"] < len(apart.robots[2].motion.departures)
