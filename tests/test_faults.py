"""Faults, the online monitor's triggers and replanning during execution."""

import itertools
import json
import re
from dataclasses import replace

import numpy as np
import pytest

from mrpp_mj.modelinfo import MODELS
from mrpp_mj.resources import bundled_scenarios
from mrpp_mj.run import run_mission
from mrpp_mj.scenario import MonitorSpec, load_scenario, parse_scenario
from planner.connectivity import communication_weights, lambda2_series
from planner.prioritized import PrioritizedPlanner

from .conftest import fuzz_team


def _events(run_dir):
    """The run directory's events, in order."""
    return [json.loads(x) for x in (run_dir / "events.jsonl").read_text().splitlines()]


def _fuzz_mission(run_dir, name, obstacles, robots, model, faults, **sections):
    """Run a ``bench/fuzz.py``-like team (:func:`fuzz_team`): (the mission, its events)."""
    sc = parse_scenario(fuzz_team(name, obstacles, robots, model=model, faults=faults, **sections))
    mission = run_mission(sc, run_dir)
    return mission, _events(run_dir)


def _quiet_executor(sc, plan=None):
    """An executor of scenario ``sc`` (planned unless ``plan`` is given) recording nothing."""
    from mrpp_mj.executor import Executor, ExecutorSettings
    from mrpp_mj.records import EventLog
    from mrpp_mj.world import build_world

    plan = plan or PrioritizedPlanner(sc.problem, sc.name).plan()
    return Executor(build_world(sc), plan, ExecutorSettings(), EventLog(None))


#: Fuzz seed 833 (``_fuzz_mission``'s arguments after the run directory): r4
#: (diff-drive), pushed at 3.5 m/s, comes to rest against r5; later r3 is pushed at
#: 5.2 m/s while r1 drives towards the east wall.
FUZZ_833 = (
    "fuzz-833",
    (4, 833),
    (5, 836),
    "diff_drive",
    [
        {"kind": "push", "robot": "r4", "at": 2.71, "impulse": [34.5, -0.1]},
        {"kind": "push", "robot": "r3", "at": 23.99, "impulse": [39.9, 34.1]},
    ],
)
FUZZ_833_SECTIONS = {
    "communication": {"range": 6.0, "range_noise": 0.05},
    "planner": {"connectivity": True, "headway": 0.4, "time_budget": 3.0},
}


FAULT_SCENARIOS = sorted(n for n in bundled_scenarios() if n.startswith("faults-"))


def test_fault_scenarios_are_bundled():
    assert FAULT_SCENARIOS == [
        "faults-failure",
        "faults-link-drop",
        "faults-push",
        "faults-stall",
    ]


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("scenario", FAULT_SCENARIOS)
def test_fault_scenarios_complete_without_collisions(scenario, model, tmp_path):
    sc = load_scenario(scenario).with_model(model)
    mission = run_mission(sc, tmp_path)
    s = mission.summary
    assert mission.success, s["reason"]
    assert s["collisions"] == 0
    # every surviving robot ends at its goal; a failed robot is reported
    for name, r in s["robots"].items():
        if not r["failed"]:
            assert r["final_error"] <= 0.05, name
    events = _events(tmp_path)
    kinds = [e["kind"] for e in events]
    assert "fault" in kinds
    # the team is connected again within a bounded time after every fault
    assert all(r is not None and r <= 5.0 for r in s["reconnect_times"]), s["reconnect_times"]
    # every executed plan is kept, and every replan is an event with time, reason and λ₂
    replans = [e for e in events if e["kind"] == "replan"]
    assert len(replans) == s["replans"]
    for i, e in enumerate(replans, start=1):
        assert e["reason"] and "lambda2" in e and e["t"] <= e["start_time"]
        doc = json.loads((tmp_path / f"plan_{i}.json").read_text())
        assert doc["start_time"] == pytest.approx(e["start_time"])
    if scenario in ("faults-stall", "faults-push", "faults-failure"):
        assert s["replans"] >= 1
    if scenario == "faults-stall" and model == "holonomic":
        # r3 coasts after its actuators go off: the replan waits until it is at rest
        # (the others braked and holding) instead of planning past its brake point
        deferred = [e for e in events if e["kind"] == "replan_deferred"]
        assert deferred and deferred[0]["coasting"] == ["r3"]
        assert deferred[0]["t"] < replans[0]["t"]
        traj = np.load(tmp_path / "trajectory.npz")
        k = int(np.searchsorted(traj["t"], replans[0]["t"]))
        i3 = list(traj["names"]).index("r3")
        v = np.linalg.norm(traj["pos"][k, i3] - traj["pos"][k - 1, i3]) / (
            traj["t"][k] - traj["t"][k - 1]
        )
        assert v <= 0.03, v
    if scenario == "faults-failure":
        assert s["failed_robots"] == ["r4"]
        last = json.loads((tmp_path / "plan.json").read_text())
        assert sorted(r["name"] for r in last["robots"]) == ["r1", "r2", "r3"]
    if scenario == "faults-link-drop":
        # cut off for at most the 3 s the link is down (exactly that when r1 is a leaf then)
        assert s["time_disconnected"] <= 3.0 + 0.1
        if model == "holonomic":
            assert s["time_disconnected"] == pytest.approx(3.0, abs=0.1)


def _two_robots(**comm):
    return parse_scenario(
        {
            "name": "los",
            "workspace": {"size": [12.0, 6.0]},
            "obstacles": [[[5.0, 1.0], [7.0, 1.0], [7.0, 5.0], [5.0, 5.0]]],
            "robots": [
                {"name": "a", "start": [2.0, 3.0], "goal": [2.0, 3.0]},
                {"name": "b", "start": [10.0, 3.0], "goal": [10.0, 3.0]},
            ],
            "communication": {"range": 9.0, **comm},
            "planner": {"connectivity": False},
            "simulation": {"max_time": 2.0},
        }
    )


def test_line_of_sight_blocking_by_ray_casts(tmp_path):
    clear = run_mission(_two_robots(), tmp_path / "clear")
    blocked = run_mission(_two_robots(line_of_sight=True), tmp_path / "blocked")
    assert clear.summary["min_lambda2"] == pytest.approx(2.0)
    # the obstacle between them hides each from the other: the measured graph is cut
    assert blocked.summary["min_lambda2"] == 0.0
    with np.load(tmp_path / "blocked" / "trajectory.npz") as npz:
        tr = dict(npz)
    assert np.all(tr["lambda2"] == 0.0) and np.all(tr["lambda2_true"] > 1.9)


def test_range_noise_and_dropout_change_only_the_measurement(tmp_path):
    sc = load_scenario("paper-s1")
    from dataclasses import replace

    noisy = replace(
        sc,
        problem=replace(
            sc.problem,
            communication=replace(sc.problem.communication, range_noise=0.5, dropout=0.2),
        ),
    )
    mission = run_mission(noisy, tmp_path, plan=None)
    with np.load(tmp_path / "trajectory.npz") as npz:
        tr = dict(npz)
    idx = np.searchsorted(tr["t"], tr["monitor_t"] - 1e-9)
    exact = lambda2_series(communication_weights(tr["pos"][idx], sc.problem.communication))
    assert np.allclose(tr["lambda2_true"], exact, atol=1e-9)
    assert not np.allclose(tr["lambda2"], exact)  # noise and dropout show in the measurement
    assert mission.summary["collisions"] == 0


@pytest.mark.parametrize("timeout", [0.0, 0.25])
def test_a_lost_packet_is_not_a_lost_link(timeout, tmp_path):
    """10 % packet dropout on paper-s1: without a link timeout every dropped packet on a
    bridge reads as a disconnection (48 'connectivity_lost' events, 10 replans, the
    mission gives up); with the default 0.25 s a link lasts until it is not heard for
    that long, and the team stays connected."""
    from dataclasses import replace

    sc = load_scenario("paper-s1")
    comm = replace(sc.problem.communication, dropout=0.1, link_timeout=timeout)
    mission = run_mission(replace(sc, problem=replace(sc.problem, communication=comm)), tmp_path)
    events = _events(tmp_path)
    lost = sum(e["kind"] == "connectivity_lost" for e in events)
    if timeout == 0.0:
        assert not mission.success and "gave up" in mission.summary["reason"]
        assert lost > 20
    else:
        assert mission.success, mission.summary["reason"]
        assert lost == 0 and mission.summary["replans"] <= 1
    assert mission.summary["collisions"] == 0


def test_without_connectivity_a_low_lambda2_is_logged_but_no_trigger(tmp_path):
    """The same lossy links with ``planner.connectivity: false``: the plan does not keep
    the team connected and a replan would not either, so the disconnections are logged
    but trigger nothing, and the mission completes (fuzz seed 153: a team planned
    without connectivity replanned ten times for λ₂ and gave the mission up)."""
    from dataclasses import replace

    sc = load_scenario("paper-s1")
    comm = replace(sc.problem.communication, dropout=0.1, link_timeout=0.0)
    settings = replace(sc.problem.settings, connectivity=False)
    prob = replace(sc.problem, communication=comm, settings=settings)
    mission = run_mission(replace(sc, problem=prob), tmp_path)
    events = _events(tmp_path)
    assert sum(e["kind"] == "connectivity_lost" for e in events) > 20
    assert not [e for e in events if e["kind"] == "trigger" and "λ₂" in e["reason"]]
    assert mission.success, mission.summary["reason"]
    assert mission.summary["replans"] == 0 and mission.summary["collisions"] == 0


def test_monitor_off_runs_the_faults_without_replanning(tmp_path):
    mission = run_mission(load_scenario("faults-push"), tmp_path, monitor=False)
    s = mission.summary
    assert s["replans"] == 0 and s["monitor"] is False
    assert s["min_lambda2"] is not None  # λ₂ from positions is still reported


def test_decentralised_estimate_converges_to_exact_lambda2():
    import networkx as nx

    from mrpp_mj.decentralised import DistributedLambda2, metropolis
    from planner.connectivity import algebraic_connectivity

    for n, seed in ((4, 0), (10, 1), (25, 2)):
        g = nx.connected_watts_strogatz_graph(n, 2 if n < 5 else 4, 0.3, seed=seed)
        w = nx.to_numpy_array(g)
        m = metropolis(w)
        assert np.allclose(m.sum(axis=0), 1) and np.allclose(m.sum(axis=1), 1)
        assert np.all(m[(w == 0) & ~np.eye(n, dtype=bool)] == 0)  # only neighbours talk
        est = DistributedLambda2(n, seed=seed)
        for _ in range(60):  # 300 power iterations from a random start
            e = est.update(w)
        # exact up to the finite consensus (4 N rounds per average)
        assert np.allclose(e, algebraic_connectivity(w), rtol=1e-3)
        assert est.exchanges > 0


def test_decentralised_estimate_sees_only_its_component():
    from mrpp_mj.decentralised import DistributedLambda2

    # two disjoint triangles: every robot estimates its triangle's λ₂ (3), not 0
    w = np.zeros((6, 6))
    for a, b in ((0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5)):
        w[a, b] = w[b, a] = 1.0
    est = DistributedLambda2(6)
    for _ in range(30):
        e = est.update(w)
    assert np.allclose(e, 3.0, rtol=1e-6)


def test_decentralised_estimate_of_a_team_of_one_is_zero():
    import warnings

    from mrpp_mj.decentralised import DistributedLambda2

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 0/0 from normalising a 1-vector with its mean removed
        est = DistributedLambda2(1)
        assert np.array_equal(est.update(np.zeros((1, 1))), [0.0])


def test_decentralised_estimate_is_recorded(tmp_path):
    mission = run_mission(load_scenario("paper-s1"), tmp_path)
    with np.load(tmp_path / "trajectory.npz") as npz:
        tr = dict(npz)
    n = len(tr["names"])
    assert tr["lambda2_decentralised"].shape == (len(tr["decentralised_t"]), n)
    d = mission.summary["decentralised"]
    assert d["samples"] == len(tr["decentralised_t"]) > 10
    assert d["settled_count"] > 0 and d["settled_max_rel_error"] < 1e-6


def test_line_of_sight_plan_stays_connected_under_ray_casts(tmp_path):
    """Planned with line of sight, the team measured by MuJoCo ray casts never
    loses connectivity and needs no replan."""
    mission = run_mission(load_scenario("line-of-sight"), tmp_path)
    s = mission.summary
    assert s["success"] and s["collisions"] == 0
    assert s["replans"] == 0 and s["time_disconnected"] == 0.0
    with np.load(tmp_path / "trajectory.npz") as npz:
        tr = dict(npz)
    assert tr["lambda2"].min() > 0.5  # measured with the obstacle blocking rays


def test_replanning_clearance_keeps_the_planners_certification_margin():
    """Stop points closer than the nominal clearance: the replan's clearance leaves the
    planner its certification margin beyond it, so the starts are valid and it plans (a
    margin of 1 mm made every such replan fail: 'start within the separation at t=0')."""
    from mrpp_mj.replan import _relaxed_clearance, _Spaces
    from planner.prioritized import PrioritizedPlanner
    from planner.problem import CommunicationSpec, PlannerSettings, Problem, RobotSpec, World

    world = World((10.0, 6.0), ())
    robots = [
        RobotSpec("a", (4.0, 3.0), (1.0, 3.0)),
        RobotSpec("b", (4.512, 3.0), (9.0, 3.0)),  # 12 mm between the discs
    ]
    relaxed = _relaxed_clearance(_Spaces(world), robots, 0.1, 0.0)
    assert relaxed.obstacles == () and len(relaxed.pairs) == 1
    a, b, c = relaxed.pairs[0]
    assert (a, b) == ("a", "b") and 0.0 < c < 0.012
    prob = Problem(
        world,
        tuple(robots),
        CommunicationSpec(range=8.0),
        PlannerSettings(clearance=0.1, connectivity=False),
        relaxed,
    )
    plan = PrioritizedPlanner(prob).plan()
    assert {r.name for r in plan.robots} == {"a", "b"}


def test_replanning_relaxes_the_clearance_of_the_close_pairs_and_robots_only():
    """Before, one pair stopped 12 mm apart (or one robot 7 cm from an obstacle) cut the
    clearance of the whole replan, every robot and pair. Now only that pair keeps what it
    has, and that robot half the clearance to obstacles: the robots crossing the pair's way
    and passing round the same obstacle keep the nominal 0.1 m from both (with the whole
    plan's clearance cut to the pair's, c and b came within 0.081 m, c and e within
    0.051 m, and e within 0.02 m of the box)."""
    from mrpp_mj.replan import _relaxed_clearance, _Spaces
    from planner.problem import (
        CommunicationSpec,
        PlannerSettings,
        Problem,
        Relaxed,
        RobotSpec,
        World,
    )
    from planner.verify import verify_plan

    box = np.array([[4.0, 0.0], [6.0, 0.0], [6.0, 1.6], [4.0, 1.6]])
    world = World((10.0, 6.0), (box,))
    robots = [
        RobotSpec("a", (4.0, 3.0), (1.0, 3.0)),
        RobotSpec("b", (4.512, 3.0), (9.0, 3.0)),  # 12 mm between the discs
        RobotSpec("c", (6.0, 5.0), (6.0, 2.1)),  # crosses b's way, ends beside the box
        RobotSpec("d", (6.32, 1.0), (2.0, 2.3)),  # 7 cm from the box's side
        RobotSpec("e", (2.5, 0.6), (7.0, 2.2)),  # round the box's corner
    ]
    relaxed = _relaxed_clearance(_Spaces(world), robots, 0.1, 0.0)
    assert relaxed.obstacles == (("d", 0.05),)
    assert [p[:2] for p in relaxed.pairs] == [("a", "b")] and 0.0 < relaxed.pairs[0][2] < 0.012
    settings = PlannerSettings(clearance=0.1, connectivity=False)
    prob = Problem(world, tuple(robots), CommunicationSpec(range=12.0), settings, relaxed)
    assert prob.obstacle_clearance("d") == 0.05 and prob.obstacle_clearance("c") == 0.1
    m = prob.clearances()
    assert m[0, 1] == m[1, 0] == relaxed.pairs[0][2] and (m[2:, :] == 0.1).all()
    plan = PrioritizedPlanner(prob).plan()
    assert verify_plan(plan).ok
    t = plan.time_grid(0.005)
    pos = {r.name: r.motion.position(t) for r in plan.robots}
    gap = {
        (x, y): np.linalg.norm(pos[x] - pos[y], axis=1).min() - 0.5
        for x, y in itertools.combinations("abcde", 2)
    }
    assert gap[("a", "b")] < 0.012  # they start that close
    assert min(v for k, v in gap.items() if k != ("a", "b")) >= 0.1 - 1e-6
    # e passes the box's corner with the nominal clearance: its graph is not d's
    inflated = PrioritizedPlanner(prob).cspace(robots[4])
    assert inflated.point_clearance(pos["e"]).min() >= -1e-6
    # the plan file says what was relaxed, and its slack is against that
    doc = plan.to_json()
    assert doc["relaxed_clearance"] == {
        "nominal": 0.1,
        "obstacles": {"d": 0.05},
        "pairs": [{"robots": ["a", "b"], "clearance": relaxed.pairs[0][2]}],
    }
    assert doc["metrics"]["min_separation_slack"] >= -1e-6
    # without the relaxation the same plan breaks the clearance at the start
    strict = Problem(world, tuple(robots), CommunicationSpec(range=12.0), settings)
    assert not verify_plan(replace(plan, problem=strict)).ok
    with pytest.raises(ValueError, match="relaxed clearance a-b"):
        Problem(world, tuple(robots), settings=settings, relaxed=Relaxed(pairs=(("a", "b", 0.2),)))


def test_a_robot_failure_beside_an_obstacle_relaxes_one_robots_clearance(tmp_path):
    """Fuzz seed 133: r5 fails at 8.06 s and r2 brakes to a stop 5-10 cm from an
    obstacle. The replan keeps half the clearance between r2 and the obstacles only (it
    cut every robot's clearance, to obstacles and to each other, to 0.05 m before); the
    plan file records it, and its separation slack is against the nominal clearance."""
    mission, events = _fuzz_mission(
        tmp_path,
        "fuzz-133",
        (12, 133),
        (6, 136),
        "holonomic",
        [{"kind": "robot_failure", "robot": "r5", "at": 8.06}],
        communication={"range": 4.0, "range_noise": 0.05, "dropout": 0.1},
        planner={"connectivity": True, "time_budget": 3.0},
    )
    assert mission.success and mission.summary["collisions"] == 0
    (replan,) = [e for e in events if e["kind"] == "replan"]
    assert replan["notes"] == [
        "clearance reduced from 0.1 m at the stop points, for these only: r2 to obstacles 0.050 m"
    ]
    doc = json.loads((tmp_path / "plan_1.json").read_text())
    assert doc["relaxed_clearance"] == {"nominal": 0.1, "obstacles": {"r2": 0.05}, "pairs": []}
    assert doc["metrics"]["min_separation_slack"] >= 0.0
    assert "relaxed_clearance" not in json.loads((tmp_path / "plan_0.json").read_text())


def test_a_held_robot_stops_short_of_the_robot_it_was_pushed_towards():
    """A hold brakes every robot from its measured state; a robot pushed towards another
    brakes through it (1.5 m from 3 m/s). Its reference now stops 2 cm short of touching
    the other, so that, once the contact has stopped it, it does not go on pressing into
    it; a robot moving away, and one at rest, keep their brakes."""
    from mrpp_mj.replan import CONTACT_MARGIN, _stop_short
    from planner.problem import KinematicLimits
    from planner.timing import brake

    lim = KinematicLimits(1.0, 3.0, 6.0)
    t = np.arange(0.0, 2.0, 0.005)
    starts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 3.0]])
    vels = np.array([[3.0, 0.0], [0.0, 0.0], [-1.0, 0.0]])  # a towards b; c away from both
    pos, vel, acc = (np.zeros((len(t), 3, 2)) for _ in range(3))
    for i in range(3):
        pos[:, i], vel[:, i], acc[:, i] = brake(starts[i], vels[i], np.zeros(2), lim).state(t)
    before = pos.copy()
    assert np.linalg.norm(before[-1, 0] - before[-1, 1]) < 0.5  # the brake runs through b
    _stop_short(pos, vel, acc, np.full(3, 0.25))
    gap = np.linalg.norm(pos[:, 0] - pos[:, 1], axis=1)
    assert gap.min() >= 0.5 + CONTACT_MARGIN - 3.0 * 0.005  # one row of a's motion at most
    k = int(np.argmax(np.all(vel[:, 0] == 0.0, axis=1)))
    assert 0 < k and np.array_equal(pos[k:, 0], np.broadcast_to(pos[k, 0], pos[k:, 0].shape))
    assert np.array_equal(pos[:k, 0], before[:k, 0])  # the same brake until then
    assert np.array_equal(pos[:, 1:], before[:, 1:])


def test_a_push_into_another_robot_is_held_without_pressing_on(tmp_path):
    """Fuzz seed 321: r2, pushed at 3.9 m/s, hits r5 0.15 s later. The replan failed
    (their stop points overlapped) and the team held; the hold's reference drove r2 on
    into r5 (26 contacts until the next replan). Now the hold stops short of r5 (and
    the replan waits for the pushed robot to come to rest, the hold made again from
    where the robots are): the one contact the push made is the only one."""
    mission, events = _fuzz_mission(
        tmp_path,
        "fuzz-321",
        (4, 321),
        (5, 324),
        "diff_drive",
        [{"kind": "push", "robot": "r2", "at": 9.36, "impulse": [36.5, -12.7]}],
        communication={"range": 4.0, "range_noise": 0.05, "dropout": 0.1},
        planner={"connectivity": False, "time_budget": 3.0},
    )
    contacts = [e for e in events if e["kind"] == "collision"]
    assert [e["robots"] for e in contacts] == [["r2", "r5"]]
    holds = [e for e in events if e["kind"] in ("replan_failed", "replan_deferred")]
    assert holds and all(e["action"] == "hold" for e in holds)
    assert mission.summary["collisions"] == 1


def test_a_pushed_robot_is_waited_for_and_not_pulled_back_to_its_brake(tmp_path):
    """Fuzz seed 391: a diff-drive robot pushed at 4.4 m/s skids 1.1 m past its brake's
    stop point. The replan planned from that point at once, and the robot, driven back
    towards it, scraped along an obstacle (14 contacts). Now the replan waits, as for a
    coasting robot, until the pushed robot is at rest, and while it waits the hold is
    made again from where the robots are whenever one is off it: two contacts (the
    skid's), and the robot never more than 0.35 m off its reference."""
    mission, events = _fuzz_mission(
        tmp_path,
        "fuzz-391",
        (12, 391),
        (6, 394),
        "diff_drive",
        [{"kind": "push", "robot": "r1", "at": 16.66, "impulse": [-28.2, 33.6]}],
        communication={"range": 10.0},
        planner={"connectivity": False, "time_budget": 3.0},
    )
    deferred = [e for e in events if e["kind"] == "replan_deferred"]
    assert [e["coasting"] for e in deferred] == [["r1"]]
    (replan,) = [e for e in events if e["kind"] == "replan"]
    assert replan["t"] > deferred[0]["t"] + 1.0  # at rest first
    assert 1 <= mission.summary["collisions"] <= 2
    assert mission.summary["max_tracking_error"] < 0.35


def test_a_robot_resting_against_a_sharp_corner_is_moved_out_of_the_mitre():
    """Fuzz seed 528: a robot pushed against an obstacle's sharp corner rests with its
    disc touching the obstacle but 9.9 cm inside the obstacle's mitred inflation: deeper
    than NUDGE, so its stop point stayed invalid and all ten replans failed. A stop
    point whose disc clears every obstacle is moved out by up to CORNER_NUDGE; one
    really inside an obstacle by 6 cm is left as it was."""
    from shapely.geometry import Point, Polygon

    from mrpp_mj.replan import CORNER_NUDGE, NUDGE, _nudge_free, _Spaces
    from planner.problem import RobotSpec, World

    spike = np.array([[4.0, 2.0], [8.0, 3.0], [4.0, 4.0]])  # a 28° corner at (8, 3)
    world = World((12.0, 6.0), (spike,))
    spaces = _Spaces(world)
    touching = RobotSpec("a", (8.25, 3.0), (1.0, 1.0))  # its disc touches the corner
    inside = RobotSpec("b", (4.0, 4.19), (1.0, 5.0))  # 6 cm into the top corner's disc
    assert Polygon(spike).distance(Point(touching.start)) == pytest.approx(0.25)
    depth = -spaces(0.25).point_clearance(np.array([touching.start]))[0]
    assert NUDGE < depth < CORNER_NUDGE  # the mitre's excess
    assert spaces(0.25).point_clearance(np.array([inside.start]))[0] < -NUDGE
    moved, kept = _nudge_free(spaces, [touching, inside])
    assert kept is inside
    assert spaces(0.25).point_clearance(np.array([moved.start]))[0] > 0.0
    assert np.hypot(*np.subtract(moved.start, touching.start)) <= CORNER_NUDGE + 2e-3


def test_robots_at_rest_in_contact_are_moved_apart_before_the_replan(tmp_path):
    """Two robots at rest in contact (a pushed robot waited for until at rest) are
    moved CONTACT_MARGIN apart before the replan, and drive there. Fuzz seed 498
    (until stop 34, when its r4 came to rest against r3): the replan moved their stop
    points 1 mm apart and planned the pair 2 mm apart, and they bumped together 15
    times after it; with 1.1 cm each, none. Seed 833: r4, pushed at 3.5 m/s, rests
    against r5; the only contact is the push's, before the replan."""
    mission, events = _fuzz_mission(tmp_path, *FUZZ_833, **FUZZ_833_SECTIONS)
    replan = next(e for e in events if e["kind"] == "replan")
    assert any("r4 and r5 moved apart" in n and "0.02 m" in n for n in replan["notes"])
    assert any(n.startswith("r4 drives") for n in replan["notes"])
    contacts = [e for e in events if e["kind"] == "collision"]
    pair = [e for e in contacts if e["robots"] == ["r4", "r5"]]
    assert pair and all(e["t"] < replan["t"] for e in pair)
    assert mission.summary["collisions"] == len(contacts)


def test_a_robot_stalled_in_the_others_way_is_waited_for_and_avoided(tmp_path):
    """Found by fuzzing (6 robots, r6 stalled 7.7 s while r1's plan passes where r6 should
    have gone on): the predicted-separation trigger fires while r6 is 0.1 m off its
    reference, the replan waits until r6 has stopped coasting, and plans round where
    it stands (its start held: the others avoid it for good). Before: r1 ran into r6."""
    sc = parse_scenario(
        fuzz_team(
            "stalled-in-the-way",
            (12, 40),
            (6, 43),
            communication={"range": 10.0, "range_noise": 0.05},
            planner={"connectivity": True, "time_budget": 10.0},
            faults=[
                {"kind": "push", "robot": "r3", "at": 3.21, "impulse": [-17.8, 19.5]},
                {"kind": "stall", "robot": "r6", "at": 6.13, "duration": 7.7},
            ],
        )
    )
    mission = run_mission(sc, tmp_path)
    assert mission.success, mission.summary["reason"]
    assert mission.summary["collisions"] == 0
    events = _events(tmp_path)
    predicted = [e for e in events if e["kind"] == "trigger" and "predicted within" in e["reason"]]
    assert predicted and "r6 is off its reference" in predicted[0]["reason"]
    assert predicted[0]["t"] < 8.0  # long before the 0.3 m tracking trigger would fire
    assert any(e["kind"] == "replan_deferred" and e["coasting"] == ["r6"] for e in events)


def test_a_stalled_robot_is_never_planned_to_move(tmp_path):
    """Found by fuzzing (seed 20): r1 stalls at 10.29 s for 7.95 s where r4 must pass.
    Before, the replan put r1 last with its start held, found no plan (the held start
    was ignored by the last search pass, so r4 drove over it; then, with that fixed,
    the fallback order planned r1 first, moving), and r4 hit the stalled r1. Now a
    stalled robot stays where it stopped in every replan; the team holds until the
    stall is over and then finishes."""
    sc = parse_scenario(
        fuzz_team(
            "fuzz-20",
            (8, 20),
            (4, 23),
            communication={"range": 6.0, "range_noise": 0.05, "dropout": 0.1},
            # the order auto chose when this was found (its plan, before re-insertion
            # with connectivity shortened it)
            planner={
                "connectivity": True,
                "time_budget": 3.0,
                "headway": 0.4,
                "order": ["r2", "r1", "r4", "r3"],
            },
            faults=[
                {"kind": "stall", "robot": "r1", "at": 10.29, "duration": 7.95},
                {"kind": "stall", "robot": "r2", "at": 21.8, "duration": 4.63},
            ],
        )
    )
    mission = run_mission(sc, tmp_path)
    assert mission.success, mission.summary["reason"]
    assert mission.summary["collisions"] == 0
    events = _events(tmp_path)
    stall_end = {e["robots"][0]: e["t"] for e in events if e["kind"] == "fault_end"}
    for e in events:
        if e["kind"] == "replan" and e["t"] < stall_end["r1"]:
            raise AssertionError(f"replanned while r1 was stalled: {e}")
    kept = [e for e in events if e["kind"] == "replan" and "stalled" in str(e["notes"])]
    assert kept and "kept where they stopped: r2" in str(kept[0]["notes"])


def test_a_failure_that_cuts_a_goal_off_ends_the_mission_at_once(tmp_path):
    """Found by fuzzing: r5 failed beside r1's goal (r1's goal was then 0.10 m inside r5's
    disc inflated by r1's radius and the clearance); every replan can only say so again,
    so the mission ends at the first one (it held and retried 10 times, 20 s, before),
    naming the failed robot and the depth. The robot that fails and when are taken from
    the plan (where a robot passes deepest over a goal not reached yet), so that the
    case stays the same when the planner finds other motions."""
    team = {
        "communication": {"range": 4.0},
        "planner": {"connectivity": True, "time_budget": 10.0},
    }
    base = parse_scenario(fuzz_team("cut-off", (12, 12), (6, 15), **team))
    plan = PrioritizedPlanner(base.problem, base.name).plan("auto")
    motion = {r.name: r.motion for r in plan.robots}
    spec = {r.name: r for r in base.problem.robots}
    t = np.arange(0.0, plan.makespan, 0.01)
    deepest = (0.0, 0.0, "", "")  # depth, time, the robot failing, the robot cut off
    for f, v in itertools.permutations(spec, 2):
        sep = spec[f].radius + spec[v].radius + base.problem.settings.clearance
        depth = sep - np.linalg.norm(motion[f].position(t) - np.array(spec[v].goal), axis=1)
        k = int(np.argmax(depth))
        deepest = max(deepest, (float(depth[k]), float(t[k]), f, v))
    depth, at, failed, cut = deepest
    assert depth > 0.05 and at < motion[cut].arrival_time
    sc = parse_scenario(
        fuzz_team(
            "cut-off",
            (12, 12),
            (6, 15),
            **team,
            faults=[{"kind": "robot_failure", "robot": failed, "at": round(at, 2)}],
        )
    )
    mission = run_mission(sc, tmp_path)
    s = mission.summary
    assert not mission.success
    said = re.search(rf"robot {cut}: its goal lies ([0-9.]+) m deep inside", s["reason"])
    # as deep as measured in the simulation, where the robot lags its plan a little
    assert said and 0.0 < float(said[1]) < depth + 0.05
    assert f"failed robots, now obstacles: {failed}" in s["reason"]
    events = _events(tmp_path)
    ends = [e for e in events if e["kind"] == "replan_failed"]
    assert len(ends) == 1 and ends[0]["action"] == "end" and ends[0]["t"] < at + 0.74
    assert (tmp_path / "summary.json").exists()


def test_a_diff_drive_robot_left_beside_its_goal_is_brought_back(tmp_path):
    """Found by fuzzing: r2 (diff-drive) is pushed after it has arrived; its replan ended
    with it 0.075 m from its goal: on track (within 0.1 m of the reference), so no trigger
    fired, and it cannot move sideways, so the run timed out at max_time. Now, at rest off
    its goal once the plan is over, it is replanned after stall_time. (That push, 3.2 m/s,
    is now waited for until r2 is at rest, and its replan ends at the goal; this push,
    1.1 m/s, leaves it 0.05 m beside its goal without any replan.)"""
    sc = parse_scenario(
        fuzz_team(
            "pushed-beside-its-goal",
            (4, 13),
            (5, 16),
            model="diff_drive",
            communication={"range": 10.0, "dropout": 0.1},
            planner={"connectivity": True, "time_budget": 10.0},
            simulation={"max_time": 60},
            faults=[
                {"kind": "push", "robot": "r1", "at": 1.77, "impulse": [27.7, 19.6]},
                {"kind": "push", "robot": "r2", "at": 16.3, "impulse": [5.0, 10.0]},
            ],
        )
    )
    mission = run_mission(sc, tmp_path)
    assert mission.success, mission.summary["reason"]
    assert mission.summary["robots"]["r2"]["final_error"] <= 0.05
    events = _events(tmp_path)
    assert any(
        e["kind"] == "replan" and "r2 stopped" in e["reason"] and "from its goal" in e["reason"]
        for e in events
    )


def test_robots_touching_at_their_stop_points_are_moved_apart_to_replan():
    """Found by fuzzing: after a collision two robots touch (1 cm deep), no start is valid
    at any clearance, and every replan failed until the mission gave up. They are moved
    apart along their centre line, half the shortfall each (at most 5 cm), and it plans.
    They end CONTACT_MARGIN apart at least (2 mm before: a pair replanned from touching,
    fuzz seed 498, bumped together again and again while it waited there)."""
    from mrpp_mj.replan import CONTACT_MARGIN, _nudge_apart, _relaxed_clearance, _Spaces
    from planner.prioritized import PrioritizedPlanner
    from planner.problem import CommunicationSpec, PlannerSettings, Problem, RobotSpec, World

    world = World((10.0, 6.0), ())
    robots = [
        RobotSpec("a", (4.0, 3.0), (1.0, 3.0)),
        RobotSpec("b", (4.49, 3.0), (9.0, 3.0)),  # 1 cm deep
        RobotSpec("c", (8.0, 5.0), (8.0, 1.0)),  # far: not moved
    ]
    moved, notes = _nudge_apart(_Spaces(world), robots, 0.0)
    assert len(notes) == 1 and "a and b moved apart" in notes[0]
    assert moved[2] is robots[2]
    a, b = np.array(moved[0].start), np.array(moved[1].start)
    assert np.isclose(a[1], 3.0) and np.isclose(b[1], 3.0) and a[0] < 4.0 < 4.49 < b[0]
    assert (4.0 - a[0]) == pytest.approx(b[0] - 4.49) and 4.0 - a[0] <= 0.05
    assert b[0] - a[0] - 0.5 >= CONTACT_MARGIN
    relaxed = _relaxed_clearance(_Spaces(world), moved, 0.1, 0.0)
    assert relaxed.pairs[0][2] >= CONTACT_MARGIN - 0.002  # less the certification margin
    settings = PlannerSettings(clearance=0.1, connectivity=False)
    prob = Problem(world, tuple(moved), CommunicationSpec(), settings, relaxed)
    plan = PrioritizedPlanner(prob).plan()
    assert len(plan.robots) == 3
    # 12 cm deep is more than two nudges: left as it is (the replan then fails and holds)
    deep = [robots[0], RobotSpec("b", (4.38, 3.0), (9.0, 3.0))]
    assert _nudge_apart(_Spaces(world), deep, 0.0) == (deep, [])


def test_a_diff_drive_robot_that_tips_over_fails_and_is_planned_round(tmp_path):
    """Found by fuzzing (seed 227): a 5.2 m/s push threw a diff-drive robot on its back;
    lying there it drove away from every new reference until the mission gave up.
    Now a robot whose up axis tilts more than 60° fails: it becomes an obstacle and
    the others finish. (Since the replan waits for a pushed robot to come to rest, its
    hold made again from where it is, that push no longer tips it: this one is 6.7 m/s.)"""
    doc = {
        "name": "tip",
        "workspace": {"size": [16.0, 10.0]},
        "robot_defaults": {"model": "diff_drive", "max_velocity": 1.0},
        "robots": [
            {"name": "a", "start": [2.0, 3.0], "goal": [14.0, 3.0]},
            {"name": "b", "start": [2.0, 6.0], "goal": [14.0, 6.0]},
        ],
        "communication": {"range": 8.0},
        "planner": {"connectivity": False},
        "simulation": {"max_time": 40},
        "faults": [{"kind": "push", "robot": "b", "at": 4.0, "impulse": [38.5, 35.0]}],
    }
    upright = run_mission(parse_scenario(doc), tmp_path / "upright").summary
    assert upright["success"] and upright["failed_robots"] == [] and upright["collisions"] == 0
    doc["faults"][0]["impulse"] = [50.0, 45.0]
    mission = run_mission(parse_scenario(doc), tmp_path)
    s = mission.summary
    assert mission.success, s["reason"]
    assert s["failed_robots"] == ["b"] and s["collisions"] == 0
    events = _events(tmp_path)
    tipped = [e for e in events if e["kind"] == "tipped_over"]
    assert len(tipped) == 1 and tipped[0]["robots"] == ["b"] and tipped[0]["up"] < 0.5
    after = [e for e in events if e["kind"] == "replan" and e["t"] >= tipped[0]["t"]]
    assert after and after[0]["reason"] == "b tipped over" and after[0]["robots"] == ["a"]


def test_brakes_that_would_meet_use_the_emergency_limits():
    """Two robots heading for each other: at the normal limits their stops come within
    their radii plus half the clearance, so both brake at the emergency limits, which
    keep them apart; robots whose normal stops stay apart keep the normal limits."""
    import dataclasses
    from types import SimpleNamespace

    from mrpp_mj.replan import _brake_alive, _brake_limits, _brakes_meet
    from planner.problem import KinematicLimits
    from planner.timing import brake

    lim = KinematicLimits(1.0, 1.0, 2.0)
    doc = {
        "name": "head-on",
        "workspace": {"size": [12.0, 6.0]},
        "robots": [
            {"name": "a", "start": [2.0, 3.0], "goal": [10.0, 3.0], **dataclasses.asdict(lim)},
            {"name": "b", "start": [10.0, 3.0], "goal": [2.0, 3.0], **dataclasses.asdict(lim)},
        ],
        "planner": {"connectivity": False},
    }
    sc = parse_scenario(doc, "head-on")
    robots = sc.problem.robots

    def fake(gap):
        x = 5.0 + gap / 2 + robots[0].radius  # b's centre; a's mirrored about 5.0
        pos = np.array([10.0 - x, 3.0, x, 3.0])
        vel = np.array([1.0, 0.0, -1.0, 0.0])
        return SimpleNamespace(
            data=SimpleNamespace(qpos=pos, qvel=vel, qacc=np.zeros(4)),
            team=SimpleNamespace(qxy=np.arange(4).reshape(2, 2), vxy=np.arange(4).reshape(2, 2)),
            faults=SimpleNamespace(alive=np.array([True, True])),
            world=SimpleNamespace(scenario=sc),
            control_dt=0.01,
        )

    def stops(ex, urgent):
        p = ex.data.qpos.reshape(2, 2)
        v = ex.data.qvel.reshape(2, 2)
        return {i: brake(p[i], v[i], np.zeros(2), _brake_limits(robots[i], urgent)) for i in (0, 1)}

    near = fake(1.4)  # normal stops ~0.75 m each: they meet; emergency ones do not
    pos = near.data.qpos.reshape(2, 2)
    assert _brakes_meet(stops(near, False), pos, near)
    assert not _brakes_meet(stops(near, True), pos, near)
    got = _brake_alive(near, urgent=False)
    want = stops(near, True)
    assert [b.duration for b in got.values()] == [b.duration for b in want.values()]
    far = fake(4.0)
    got = _brake_alive(far, urgent=False)
    assert [b.duration for b in got.values()] == [b.duration for b in stops(far, False).values()]
    assert got[0].duration > want[0].duration


def test_fuzz_219_stalls_and_a_failure_without_contact(tmp_path):
    """Found by fuzzing (seed 219, diff-drive): braking at the normal limits for a
    stalled robot's replan, r1 and r5 ran into each other (5 contacts). With the
    emergency limits for brakes that would meet (above) the mission completes without
    contact (the plans since stop 21 no longer bring those stops together)."""
    sc = parse_scenario(
        fuzz_team(
            "fuzz-219",
            (12, 219),
            (5, 222),
            model="diff_drive",
            communication={"range": 4.0, "line_of_sight": True},
            planner={"connectivity": True, "time_budget": 3.0},
            faults=[
                {"kind": "stall", "robot": "r4", "at": 3.34, "duration": 5.14},
                {"kind": "stall", "robot": "r3", "at": 8.22, "duration": 5.89},
                {"kind": "robot_failure", "robot": "r4", "at": 8.49},
            ],
        )
    )
    mission = run_mission(sc, tmp_path)
    assert mission.success, mission.summary["reason"]
    assert mission.summary["collisions"] == 0


def test_a_robot_failure_replans_at_once(tmp_path):
    """Found by fuzzing (seed 315): r3 failed 0.4 s after a replan, and the failure's
    replan waited for min_replan_interval (2 s); meanwhile r5 drove into r3. A failure
    now replans at once (one extra replan per failure): no contact."""
    sc = parse_scenario(
        fuzz_team(
            "fuzz-315",
            (12, 315),
            (6, 318),
            model="holonomic",
            communication={
                "range": 4.0,
                "line_of_sight": True,
                "range_noise": 0.05,
                "dropout": 0.1,
            },
            # the order auto chose when this was found (its plan, before re-insertion
            # with connectivity shortened it)
            planner={
                "connectivity": True,
                "time_budget": 3.0,
                "order": ["r6", "r3", "r5", "r1", "r2", "r4"],
            },
            faults=[
                {"kind": "stall", "robot": "r2", "at": 1.97, "duration": 5.96},
                {"kind": "link_drop", "robots": ["r1", "r6"], "at": 2.37, "duration": 4.07},
                {"kind": "robot_failure", "robot": "r3", "at": 8.4},
            ],
        )
    )
    mission = run_mission(sc, tmp_path)
    assert mission.success, mission.summary["reason"]
    assert mission.summary["collisions"] == 0
    events = _events(tmp_path)
    replans = [e for e in events if e["kind"] == "replan"]
    failed = next(e for e in replans if e["reason"] == "robot_failure of r3")
    before = [e for e in replans if e["t"] < failed["t"]]
    assert failed["t"] - 8.4 < 0.11  # within one monitor period of the failure
    assert before and failed["t"] - before[-1]["t"] < sc.monitor.min_replan_interval


def test_a_relaxed_pair_is_monitored_against_its_planned_clearance():
    """Fuzz seed 833: the replan plans r4 and r5 1.6 cm apart (their clearance relaxed;
    seed 498's r3 and r4 until stop 34).
    Against the nominal clearance their separation condition stayed active through the
    replan, and so, edge-triggered, could not fire again while they were that close.
    Against the plan's own clearance it clears at once, and every other pair keeps the
    nominal threshold."""
    name, obstacles, robots, model, faults = FUZZ_833
    sc = parse_scenario(
        fuzz_team(name, obstacles, robots, model=model, faults=faults, **FUZZ_833_SECTIONS)
    )
    ex = _quiet_executor(sc)
    names = list(ex.team.names)
    a, b = names.index("r4"), names.index("r5")
    r = ex.team.radius
    nominal = sc.problem.settings.clearance
    seen = {}

    def on_replan(ex, rp):
        (pair,) = rp.plan.problem.relaxed.pairs
        seen["pair"] = pair
        seen["need"] = ex._need.copy()
        seen["at"] = ex.time

    def on_tick(ex):
        if "at" in seen and "active" not in seen and ex.time > seen["at"] + 0.2:
            seen["active"] = {k for k in ex._active if k.startswith("separation:")}
            ex.interrupt()

    ex.on_replan.append(on_replan)
    ex.on_tick.append(on_tick)
    ex.run()
    assert seen["pair"][:2] == ("r4", "r5") and seen["pair"][2] < 0.05
    need = seen["need"]
    assert need[a, b] == pytest.approx(r[a] + r[b] + seen["pair"][2])
    others = np.ones_like(need, dtype=bool)
    others[[a, b], [b, a]] = False
    assert np.allclose(need[others], (r[:, None] + r[None, :] + nominal)[others])
    assert seen["active"] == set()  # with the nominal clearance: {"separation:r4:r5"}


def test_a_relaxed_pairs_contact_stays_a_trigger_until_the_replan():
    """A pair planned closer than the clearance (relaxed) triggers on contact, and the
    trigger stays pending though the contact ends: fuzz seed 495 (until stalled robots
    were kept where they stopped) had r4 bump into r3 and part 17 times, and without
    this its replan came 10 s later. A pair with the nominal clearance whose condition
    clears no longer asks for a replan."""
    sc = load_scenario("paper-s1")
    ex = _quiet_executor(sc)
    names = list(ex.team.names)
    r = ex.team.radius
    n = len(names)
    clear = np.full((n, n), sc.problem.settings.clearance)
    clear[0, 1] = clear[1, 0] = 0.021
    ex._set_separation(clear)
    ex._last_replan = 0.0  # no replan is due before min_replan_interval
    pos = ex.ref.pos[0].copy()
    far = np.full((n, n), 100.0)

    def sample(t, d01=None, d02=None):
        d2 = far.copy()
        if d01 is not None:
            d2[0, 1] = d2[1, 0] = d01**2
        if d02 is not None:
            d2[0, 2] = d2[2, 0] = d02**2
        ex.monitor.last_d2 = d2
        ex._triggers(t, pos, 0, 10.0)

    relaxed, nominal = f"separation:{names[0]}:{names[1]}", f"separation:{names[0]}:{names[2]}"
    sample(0.5, d01=r[0] + r[1] + 0.01)  # 1 cm apart: closer than planned, no contact
    assert relaxed not in ex._pending_triggers
    sample(0.6, d01=r[0] + r[1] - 0.001, d02=r[0] + r[2] + 0.01)  # contact; 1 cm
    assert "of its relaxed clearance 0.021 m" in ex._pending_triggers[relaxed]
    assert nominal in ex._pending_triggers
    sample(0.7)  # both parted
    assert relaxed in ex._pending_triggers and nominal not in ex._pending_triggers


def test_a_stalled_robot_is_kept_where_it_stopped(tmp_path):
    """Fuzz seed 495: r3 stalls beside r4. The replan moved both stop points 4 cm
    apart; r3, stalled, could not go, and r4 bumped into it 17 times. Now r3 stays
    (and the other robot of a pair moves the whole shortfall, at most NUDGE, or the
    team holds until the stall ends), and nothing touches."""
    mission, events = _fuzz_mission(
        tmp_path,
        "fuzz-495",
        (8, 495),
        (4, 498),
        "diff_drive",
        [{"kind": "stall", "robot": "r3", "at": 24.11, "duration": 1.71}],
        communication={"range": 4.0},
        planner={"connectivity": True, "time_budget": 3.0},
    )
    during = [e for e in events if e["kind"].startswith("replan") and 24.11 < e["t"] < 25.82]
    assert during
    for e in during:
        if e["kind"] == "replan":
            assert "stalled, kept where they stopped: r3" in e["notes"]
            assert not any(re.match(r"r3 (and|moved|drives)", n) for n in e["notes"])
        else:  # the others have no plan round it: the team holds until the stall ends
            assert e["action"] == "hold" and "stalled robots (r3)" in e["error"]
    assert mission.success and mission.summary["collisions"] == 0
    # once the stall is over, r3 is sent on at the next replan the interval allows
    # (it waited for the settle trigger, 11 s, until stop 34)
    over = next(e for e in events if e["kind"] == "replan" and e["t"] > 25.82)
    assert over["reason"].startswith("r3's stall is over")
    interval = MonitorSpec().min_replan_interval
    assert over["t"] <= max(25.83, during[-1]["t"] + interval) + 0.06
    assert mission.summary["makespan"] < 33.0


def test_robots_on_their_holds_keep_them_while_a_pushed_robot_is_waited_for(tmp_path):
    """Fuzz seed 833: r3 is pushed at 5.2 m/s while r1 drives at 1 m/s towards the
    east wall (its plan stops 0.35 m from it). While the team waited for r3, the hold
    was made again for everyone at every monitor tick; r1's brake, begun again each
    time, never got past its jerk-limited ramp: r1 sped up to 1.3 m/s and hit the
    wall. Now only the robots off their holds get new ones: r1 brakes to rest and
    touches nothing."""
    mission, events = _fuzz_mission(tmp_path, *FUZZ_833, **FUZZ_833_SECTIONS)
    deferred = [e for e in events if e["kind"] == "replan_deferred" and e["t"] > 20.0]
    assert deferred and deferred[0]["coasting"] == ["r3"]
    contacts = [e for e in events if e["kind"] == "collision"]
    assert not any("r1" in e["robots"] for e in contacts)
    assert mission.summary["collisions"] == len(contacts)
    z = np.load(tmp_path / "trajectory.npz")
    t, pos = z["t"], z["pos"][:, 0]
    # over 0.04 s: the wheels' ripple makes single 0.01 s steps ±4 % at a steady 1 m/s
    speed = np.linalg.norm(pos[4:] - pos[:-4], axis=1) / (t[4:] - t[:-4])
    wait = (t[4:] > deferred[0]["t"]) & (t[4:] < deferred[0]["t"] + 0.6)
    assert speed[wait].max() < 1.05  # braking, not speeding up
    assert pos[:, 0].max() < 24.0 - 0.25  # r1's disc never reaches the east wall


def test_a_hold_made_again_keeps_the_holds_of_the_robots_on_them():
    """``hold_rows(keep=...)``: the robots kept follow their reference from the tick on
    (to its end); the others brake from their state now."""
    from mrpp_mj.replan import hold_rows

    ex = _quiet_executor(load_scenario("paper-s1"))
    ex.on_tick.append(lambda e: e.interrupt() if e.time > 3.0 else None)
    ex.run()
    first = hold_rows(ex, ex.tick, urgent=True)
    ex.ref = ex.ref.spliced(ex.tick, *first)
    keep = np.array([True, False, True])
    pos, vel, acc, yaw, rate = hold_rows(ex, ex.tick, urgent=True, keep=keep)
    assert len(pos) == len(ex.ref) - ex.tick
    np.testing.assert_array_equal(pos[:, keep], first[0][:, keep])
    np.testing.assert_array_equal(vel[:, keep], first[1][:, keep])
    np.testing.assert_array_equal(acc[:, keep], first[2][:, keep])
    np.testing.assert_array_equal(yaw[:, keep], first[3][:, keep])
    np.testing.assert_array_equal(rate[:, keep], first[4][:, keep])
    np.testing.assert_allclose(pos[0, 1], ex.data.qpos[ex.team.qxy][1])
    assert np.linalg.norm(vel[0, 1]) > 0.1 and np.all(vel[-1] == 0.0)


def test_a_robot_replanned_beside_an_obstacle_keeps_the_clearance_beyond_its_way_out():
    """Fuzz seed 841: r6, pushed against an obstacle, was replanned with no clearance to
    obstacles (its stop point's), for its whole way: it drove off along the obstacle and
    touched it 46 times in 8 s, over three replans. Now the relaxed clearance holds only
    on the way out (a vertex just outside the nominal clearance, and the first ESCAPE of
    the edges from its start): from 0.3 m on it keeps the nominal 0.1 m. Here d rests
    2 cm above a 6 m box; its straight way to the goal, the plan before, stays within
    0.1 m of the box for its first 0.75 m."""
    from shapely.geometry import Point, Polygon

    from mrpp_mj.replan import _relaxed_clearance, _Spaces
    from planner.prioritized import ESCAPE
    from planner.problem import CommunicationSpec, PlannerSettings, Problem, RobotSpec, World
    from planner.verify import verify_plan

    box = np.array([[2.0, 0.0], [8.0, 0.0], [8.0, 1.6], [2.0, 1.6]])
    world = World((10.0, 6.0), (box,))
    robots = [RobotSpec("d", (3.0, 1.87), (7.0, 2.3))]
    relaxed = _relaxed_clearance(_Spaces(world), robots, 0.1, 0.0)
    assert relaxed.obstacles == (("d", 0.0),)
    settings = PlannerSettings(clearance=0.1, connectivity=False)
    prob = Problem(world, tuple(robots), CommunicationSpec(range=12.0), settings, relaxed)
    plan = PrioritizedPlanner(prob).plan()
    assert verify_plan(plan).ok
    (d,) = plan.robots
    pos = d.motion.position(plan.time_grid(0.005))
    gap = np.array([Polygon(box).distance(Point(*p)) for p in pos]) - 0.25
    away = np.linalg.norm(pos - robots[0].start, axis=1) >= ESCAPE
    assert gap.min() >= -1e-6 and gap[away].min() >= 0.1 - 1e-6
    assert d.length < 4.2  # a way out, not a detour (the straight way is 4.02 m)


def test_a_robot_at_rest_against_a_wall_is_moved_off_it_before_the_replan(tmp_path):
    """Fuzz seed 928: r2 (diff-drive), pushed at 5.1 m/s into the east wall, comes to
    rest against it. Its stop point was moved 3 mm off, within the 2 mm margin then,
    and it touched the wall 6 times more while it waited and turned away. Now a stop
    point within CONTACT_MARGIN of an obstacle or a wall is moved to it, as for two
    robots: one contact after the replan."""
    from mrpp_mj.replan import CONTACT_MARGIN

    mission, events = _fuzz_mission(
        tmp_path,
        "fuzz-928",
        (4, 928),
        (5, 931),
        "diff_drive",
        [
            {"kind": "push", "robot": "r2", "at": 19.42, "impulse": [35.6, 36.5]},
            {"kind": "link_drop", "robots": ["r2", "r1"], "at": 15.4, "duration": 7.86},
        ],
        communication={"range": 10.0, "dropout": 0.1},
        planner={"connectivity": False, "time_budget": 3.0},
    )
    (replan,) = [e for e in events if e["kind"] == "replan"]
    plan = json.loads((tmp_path / "plan_1.json").read_text())
    (r2,) = [r for r in plan["robots"] if r["name"] == "r2"]
    assert 24.0 - r2["radius"] - r2["start"][0] >= CONTACT_MARGIN - 1e-6  # off the wall
    contacts = [e for e in events if e["kind"] == "collision"]
    assert contacts and all(e["robots"] == ["r2"] for e in contacts)
    assert sum(e["t"] > replan["t"] for e in contacts) <= 1
    assert mission.summary["collisions"] == len(contacts)


def _diff_drive(name="d", start=(0.0, 0.0), yaw=0.0):
    from planner.problem import KinematicLimits, RobotSpec

    return RobotSpec(
        name, start, (5.0, 5.0), model="diff_drive", limits=KinematicLimits(1.0, 1.0, 5.0),
        turn_limits=KinematicLimits(1.5, 3.0, 15.0), start_yaw=yaw,
    )  # fmt: skip


def test_an_approach_turns_a_diff_drive_robot_a_quarter_turn_at_most():
    """A start moved off the stop point is driven to, rest to rest: a diff-drive robot
    turns to face it or to face away from it, whichever is shorter, and drives there
    forwards or backwards; a holonomic one goes straight."""
    from mrpp_mj.replan import approach
    from planner.problem import RobotSpec

    stop = np.array([1.0, 1.0])
    assert approach(_diff_drive(), stop, stop + 5e-5, 0.3) is None  # the same point
    for yaw, goal_dir, turn in [(0.0, 0.3, 0.3), (0.0, np.pi - 0.3, -0.3), (2.0, 2.0 - np.pi, 0.0)]:
        start = stop + 0.04 * np.array([np.cos(goal_dir), np.sin(goal_dir)])
        ap = approach(_diff_drive(), stop, start, yaw)
        t = np.linspace(0.0, ap.arrival_time, 400)
        pos, yaws = ap.position(t), ap.yaw(t)
        assert np.allclose(pos[0], stop) and np.allclose(pos[-1], start)
        assert np.allclose(ap.velocity(t[[0, -1]]), 0.0)
        moving = np.linalg.norm(ap.velocity(t), axis=1) > 0
        # it turns first, at rest, and only by the shorter of the two ways
        assert yaws[-1] - yaw == pytest.approx(np.angle(np.exp(1j * turn)), abs=1e-9)
        assert np.ptp(yaws[moving]) < 1e-12 and not moving[t < ap.departures[0] - 1e-9].any()
    holo = RobotSpec("h", (1.0, 1.0), (5.0, 5.0))
    ap = approach(holo, stop, stop + [0.0, 0.03], 1.0)
    assert ap.departures[0] == 0.0 and np.allclose(ap.position([ap.arrival_time]), [1.0, 1.03])


def test_an_approach_backs_a_robot_out_of_contact_before_it_turns():
    """A diff-drive robot resting against something rubs along it while it turns in
    place (fuzz seed 928): one closer than TURN_CLEAR first drives straight out along
    its heading, the way that gets it clear soonest, and turns there."""
    from mrpp_mj.replan import TURN_CLEAR, approach

    def clear(pts):  # a wall along x = 1.25: the disc (0.25 m) at x = 1.0 touches it
        return 1.25 - 0.25 - np.asarray(pts)[:, 0]

    stop = np.array([1.0, 2.0])
    start = np.array([0.98, 2.0])  # moved 2 cm off the wall
    ap = approach(_diff_drive(), stop, start, -np.pi / 4, clear)  # facing the wall, askew
    assert len(ap.waypoints) == 3
    out = ap.waypoints[1]
    assert clear(out[None])[0] == pytest.approx(TURN_CLEAR, abs=1e-3)
    assert np.cross(out - stop, [np.cos(-np.pi / 4), np.sin(-np.pi / 4)]) == pytest.approx(0.0)
    t = np.linspace(0.0, ap.arrival_time, 2000)
    pos, yaws = ap.position(t), ap.yaw(t)
    turning = np.abs(ap.yaw_rate(t)) > 0
    assert (clear(pos[turning]) >= TURN_CLEAR - 1e-9).all()  # no turn while touching
    assert clear(pos).min() >= -1e-12 and np.allclose(pos[-1], start)
    assert abs(yaws[-1] + np.pi / 4) <= np.pi / 2 + 1e-9
    # without anything to touch, it turns at once
    assert len(approach(_diff_drive(), stop, start, -np.pi / 4).waypoints) == 2


def test_a_robot_moved_off_an_obstacle_drives_there_before_the_replan_starts(tmp_path):
    """Fuzz seed 841: r6 (diff-drive), pushed under an obstacle's sharp corner, rests
    against it inside the mitred inflation, and its start is moved out. The reference
    stepped there when the plan began; the controller crept r6 forward along its
    heading, into the corner, and it touched it 6 times more while it turned. Now it
    backs out along its heading before the plan starts: no contact after the push's."""
    mission, events = _fuzz_mission(
        tmp_path,
        "fuzz-841",
        (8, 841),
        (6, 844),
        "diff_drive",
        [{"kind": "push", "robot": "r6", "at": 13.16, "impulse": [-9.5, 38.5]}],
        communication={"range": 10.0, "range_noise": 0.05},
        planner={"connectivity": False, "time_budget": 3.0},
    )
    (replan,) = [e for e in events if e["kind"] == "replan"]
    assert any(n.startswith("r6 drives") for n in replan["notes"])
    contacts = [e for e in events if e["kind"] == "collision"]
    assert contacts and all(e["t"] <= replan["t"] for e in contacts)
    assert mission.summary["collisions"] == len(contacts)
    z = np.load(tmp_path / "trajectory.npz")
    t, ref = z["t"], z["ref"][:, list(z["names"]).index("r6")]
    after = t[1:] > replan["t"] + 0.011  # its brake starts where it is: no step after
    steps = np.linalg.norm(np.diff(ref, axis=0), axis=1)[after]
    assert steps.max() <= 1.0 * np.diff(t).max() + 1e-3  # no step: at most 1 m/s


def test_a_diff_drive_robot_moved_apart_goes_along_its_heading():
    """Two robots touching are moved apart along their centre line; a diff-drive one
    goes along its heading's line instead when that is within APART_ANGLE of it, as
    far as it takes to gain its share along the centre line, so it needs no turn."""
    from mrpp_mj.replan import APART_ANGLE, _apart, approach

    away = np.array([1.0, 0.0])
    for yaw in (0.0, np.pi, 0.9, np.pi + 0.9, -0.9):
        move = _apart(_diff_drive(yaw=yaw), away, 0.01)
        assert move @ away == pytest.approx(0.01)
        assert abs(np.cross(move, [np.cos(yaw), np.sin(yaw)])) < 1e-12
        ap = approach(_diff_drive(yaw=yaw), np.zeros(2), move, yaw)
        assert len(ap.waypoints) == 2 and ap.departures[0] < 1e-6  # no turn
    side = _apart(_diff_drive(yaw=APART_ANGLE + 0.1), away, 0.01)
    assert np.allclose(side, [0.01, 0.0])  # too far askew: the centre line
    assert np.allclose(_apart(_diff_drive(), away, 0.0), 0.0)


def test_a_diff_drive_robot_brakes_from_its_reference_not_its_rattle():
    """A diff-drive chassis rattles on its wheel contacts: its measured acceleration
    along the velocity, cruising at 1 m/s, ranges over tens of m/s². A brake begun
    from it (clipped to the emergency +3 m/s²) sped up to 1.17 m/s (fuzz seed 833's
    r1); it starts from the reference's acceleration now, and a robot nearly at rest
    is held where it is (its measured velocity points anywhere)."""
    from mrpp_mj.replan import REST_SPEED, _brake_alive

    name, obstacles, robots, model, _ = FUZZ_833  # no faults: it only cruises
    sc = parse_scenario(fuzz_team(name, obstacles, robots, model=model, **FUZZ_833_SECTIONS))
    ex = _quiet_executor(sc)

    def on_tick(ex):
        if ex.time >= 8.0:
            ex.interrupt()

    ex.on_tick.append(on_tick)
    ex.run()
    d, tm = ex.data, ex.team
    vel = d.qvel[tm.vxy].copy()
    speed = np.linalg.norm(vel, axis=1)
    i = int(np.argmax(speed))
    assert speed[i] > 0.5  # cruising
    d.qacc[tm.vxy[i]] = 40.0 * vel[i] / speed[i]  # a rattle forwards
    b = _brake_alive(ex, urgent=True)[i]
    assert b.samples[:, 2].max() <= speed[i] + 0.02  # it does not speed up
    d.qvel[tm.vxy[i]] = 0.5 * REST_SPEED * vel[i] / speed[i]
    still = _brake_alive(ex, urgent=True)[i]
    assert still.duration == 0.0 and np.allclose(still.stop, d.qpos[tm.qxy][i])
