"""Headless execution: tracking figures, run-directory contract, failures and interrupts."""

import json

import numpy as np
import pytest
import yaml

from mrpp_mj.cli import main
from mrpp_mj.executor import Executor
from mrpp_mj.modelinfo import MODELS
from mrpp_mj.resources import bundled_scenarios
from mrpp_mj.run import run_mission
from mrpp_mj.scenario import load_scenario, parse_scenario
from mrpp_mj.world import build_world
from planner.connectivity import communication_weights, lambda2_series
from planner.errors import ScenarioError
from planner.plan import Plan, RobotPlan
from planner.problem import KinematicLimits
from planner.timing import TimedPath

#: Issue figures: max tracking error per model [m].
TRACKING = {"holonomic": 0.05, "diff_drive": 0.10}

_RUNS: dict = {}


def _mission(scenario, model, tmp_path_factory):
    key = (scenario, model)
    if key not in _RUNS:
        out = tmp_path_factory.mktemp(f"{scenario}-{model}")
        sc = load_scenario(scenario).with_model(model)
        _RUNS[key] = (sc, run_mission(sc, out))
    return _RUNS[key]


#: fault scenarios are covered (with their own figures) in test_faults.py
NOMINAL = sorted(n for n in bundled_scenarios() if not n.startswith("faults-"))


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("scenario", NOMINAL)
def test_bundled_scenarios_execute_to_success(scenario, model, tmp_path_factory):
    sc, mission = _mission(scenario, model, tmp_path_factory)
    s = mission.summary
    assert mission.success, s["reason"]
    assert s["collisions"] == 0
    assert s["max_tracking_error"] <= TRACKING[model]
    assert abs(s["makespan"] - s["planned_makespan"]) <= 0.05 * s["planned_makespan"]
    assert s["min_lambda2"] > sc.problem.communication.min_lambda2
    assert s["time_disconnected"] == 0.0
    # every robot ends at its goal
    for name, r in s["robots"].items():
        assert r["final_error"] <= 0.05, name


def test_run_directory_contract(tmp_path_factory):
    sc, mission = _mission("paper-s1", "holonomic", tmp_path_factory)
    out = mission.out
    for f in ("scenario.yaml", "plan.json", "plan_0.json", "trajectory.npz", "events.jsonl"):
        assert (out / f).is_file(), f
    assert not list(out.glob("*.tmp"))
    resolved = yaml.safe_load((out / "scenario.yaml").read_text())
    assert resolved["name"] == "paper-s1"
    assert json.loads((out / "plan.json").read_text())["schema"] == "mrpp-mj/plan/1"
    s = json.loads((out / "summary.json").read_text())
    for key in (
        "success",
        "collisions",
        "makespan",
        "planned_makespan",
        "min_lambda2",
        "time_disconnected",
        "min_separation_slack",
        "max_tracking_error",
        "replans",
        "real_time_factor",
        "wall_time",
    ):
        assert key in s, key
    with np.load(out / "trajectory.npz") as npz:
        tr = dict(npz)
    n, T = len(sc.problem.robots), len(tr["t"])
    assert tr["pos"].shape == (T, n, 2) and tr["ref"].shape == (T, n, 2)
    assert tr["yaw"].shape == (T, n)
    assert list(tr["names"]) == list(sc.problem.names)
    assert tr["monitor_t"].shape == tr["lambda2"].shape and len(tr["lambda2"]) > 10
    # starts and goals
    assert np.allclose(tr["pos"][0], [r.start for r in sc.problem.robots])
    # the recorded λ₂ is the λ₂ of the recorded positions (no noise in this version)
    idx = np.searchsorted(tr["t"], tr["monitor_t"] - 1e-9)
    lam = lambda2_series(communication_weights(tr["pos"][idx], sc.problem.communication))
    assert np.allclose(lam, tr["lambda2"], atol=1e-9)
    kinds = [json.loads(line)["kind"] for line in (out / "events.jsonl").read_text().splitlines()]
    assert kinds[0] == "plan" and kinds[-1] == "end"
    # the real-time factor is honest: simulated time / wall time of the loop
    assert s["real_time_factor"] == pytest.approx(s["simulated_time"] / s["simulation_wall_time"])


def _one_robot(goal, obstacles):
    return parse_scenario(
        {
            "name": "crash",
            "workspace": {"size": [10.0, 6.0]},
            "obstacles": obstacles,
            "robots": [{"name": "a", "start": [1.0, 3.0], "goal": goal}],
            "simulation": {"max_time": 20},
        }
    )


def test_collision_is_detected_and_fails_the_mission(tmp_path):
    sc = _one_robot([9.0, 3.0], [[[4.0, 1.0], [6.0, 1.0], [6.0, 5.0], [4.0, 5.0]]])
    spec = sc.problem.robots[0]
    # a deliberately wrong plan straight through the obstacle
    motion = TimedPath.build(np.array([spec.start, spec.goal]), [0.0], spec.limits)
    plan = Plan(sc.problem, ("a",), (RobotPlan("a", spec.radius, (0, 1), motion),))
    # with the monitor off the wrong plan is executed blindly and hits the obstacle
    mission = run_mission(sc, tmp_path / "run", plan=plan, monitor=False)
    assert not mission.success
    assert mission.summary["collisions"] >= 1
    assert "collision" in mission.reason or "timeout" in mission.reason
    events = [json.loads(x) for x in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    hits = [e for e in events if e["kind"] == "collision"]
    assert hits and hits[0]["robots"] == ["a"] and "obstacle_0" in hits[0]["geoms"]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["success"] is False


def test_interrupted_run_leaves_valid_records(tmp_path):
    sc = load_scenario("paper-s1")
    from planner.prioritized import PrioritizedPlanner

    plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    world = build_world(sc)
    ex = Executor(world, plan)

    def ctrl_c(ex):
        if ex.time > 2.0:
            raise KeyboardInterrupt

    ex.on_tick.append(ctrl_c)
    res = ex.run()
    assert not res.success and res.reason == "interrupted"
    assert 1.9 < res.arrays["t"][-1] < 2.1
    # through the mission API the same interruption is recorded on disk
    seen = {}

    def monitor(ex, lam):
        seen.setdefault("lam", []).append(lam)

    world2 = build_world(sc)
    ex2 = Executor(world2, plan)
    ex2.on_monitor.append(monitor)
    ex2.on_tick.append(lambda e: e.interrupt() if e.time > 1.0 else None)
    r2 = ex2.run()
    assert r2.reason == "interrupted" and len(seen["lam"]) == len(r2.arrays["lambda2"])


@pytest.mark.parametrize("model", MODELS)
def test_a_run_stopped_before_its_first_tick_still_has_records(model):
    # an error in the very first tick (simulation.timestep 1e-12 s did that, before the
    # scenario checks refused it) left finish() unable to decode zero recorded ticks,
    # and the mission's records were lost to a second traceback
    doc = yaml.safe_load(bundled_scenarios()["paper-s1"].read_text())
    doc["robot_defaults"]["model"] = model
    doc.setdefault("simulation", {})["timestep"] = 0.002
    sc = parse_scenario(doc, "paper-s1")
    from planner.prioritized import PrioritizedPlanner

    plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    ex = Executor(build_world(sc), plan)
    res = ex.finish()
    assert not res.success and res.reason == "interrupted"
    assert res.arrays["t"].shape == (0,)
    assert res.arrays["pos"].shape == (0, 3, 2) and res.arrays["yaw"].shape == (0, 3)


@pytest.mark.parametrize("radius", [0.01, 0.1, 0.5])
def test_a_holonomic_robot_of_any_size_keeps_to_its_plan(radius):
    # the drive's damping scales with the mass: with the nominal 10 N s/m a 0.1 m
    # robot (6.4 N of drive) could not go faster than 0.64 m/s and gave the mission up
    doc = yaml.safe_load(bundled_scenarios()["paper-s1"].read_text())
    doc["robot_defaults"]["radius"] = radius
    sc = parse_scenario(doc, "paper-s1")
    mission = run_mission(sc, None)
    assert mission.success, mission.reason
    assert mission.summary["max_tracking_error"] < 0.002


def test_cli_run(tmp_path, capsys):
    out = tmp_path / "run"
    fig = tmp_path / "run.png"
    assert main(["run", "paper-s2", "--out", str(out), "--json", "--figure", str(fig)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["success"] and s["out"] == str(out)
    assert s["figure"] == str(fig) and fig.stat().st_size > 20_000
    assert main(["run", "paper-s2", "--out", str(tmp_path / "r2"), "--no-monitor"]) == 0
    text = capsys.readouterr().out
    assert "SUCCESS" in text and "real-time factor" in text
    s2 = json.loads((tmp_path / "r2" / "summary.json").read_text())
    assert s2["monitor"] is False and s2["replans"] == 0
    assert s2["min_lambda2"] == s2["min_lambda2_true"]  # without the monitor: from positions


def test_cli_run_bad_input_and_failed_plan(tmp_path, capsys):
    assert main(["run", "no-such-scenario", "--out", str(tmp_path / "x")]) == 2
    assert "no-such-scenario" in capsys.readouterr().err
    assert main(["run", "paper-s1", "--out", str(tmp_path / "y"), "--max-time", "-1"]) == 2
    bad = tmp_path / "fast.yaml"
    bad.write_text(
        yaml.safe_dump(
            {
                "name": "fast",
                "workspace": {"size": [10, 6]},
                "robots": [{"name": "a", "start": [1, 1], "goal": [9, 5], "max_velocity": 3.0}],
                "robot_defaults": {"model": "diff_drive"},
            }
        )
    )
    assert main(["run", str(bad), "--out", str(tmp_path / "z")]) == 2
    err = capsys.readouterr().err
    assert "robots[0].max_velocity" in err and "diff_drive" in err
    # a goal walled in: no plan, exit 1, records still written
    walled = tmp_path / "walled.yaml"
    walled.write_text(
        yaml.safe_dump(
            {
                "name": "walled",
                "workspace": {"size": [10, 6]},
                "obstacles": [[[4, 0], [5, 0], [5, 6], [4, 6]]],
                "robots": [{"name": "a", "start": [1, 3], "goal": [9, 3]}],
            }
        )
    )
    assert main(["run", str(walled), "--out", str(tmp_path / "w")]) == 1
    s = json.loads((tmp_path / "w" / "summary.json").read_text())
    assert s["success"] is False and "no plan" in s["reason"]
    assert "not reachable" in capsys.readouterr().out
    events = (tmp_path / "w" / "events.jsonl").read_text()
    assert "plan_failed" in events


def test_cli_export(tmp_path, capsys):
    import mujoco

    out = tmp_path / "w.xml"
    assert main(["export", "random-10", str(out), "--model", "diff_drive"]) == 0
    assert "written to" in capsys.readouterr().out
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nu == 20


def test_monitor_recovers_a_plan_that_runs_into_an_obstacle(tmp_path):
    sc = _one_robot([9.0, 3.0], [[[4.0, 1.0], [6.0, 1.0], [6.0, 5.0], [4.0, 5.0]]])
    spec = sc.problem.robots[0]
    motion = TimedPath.build(np.array([spec.start, spec.goal]), [0.0], spec.limits)
    plan = Plan(sc.problem, ("a",), (RobotPlan("a", spec.radius, (0, 1), motion),))
    mission = run_mission(sc, tmp_path / "run", plan=plan)
    # blocked by the obstacle, the robot falls behind its reference: the monitor replans
    assert mission.summary["replans"] >= 1
    assert mission.summary["robots"]["a"]["final_error"] <= 0.05
    assert mission.summary["min_lambda2"] is None  # one robot: λ₂ is undefined


def test_reference_bands_bound_the_measured_graph():
    from mrpp_mj.monitor import ReferenceBands

    rng = np.random.default_rng(3)
    n, rows, r = 8, 60, 4.0
    ref = np.cumsum(rng.normal(scale=0.3, size=(rows, n, 2)), axis=0) + rng.uniform(0, 8, (n, 2))
    sep = np.full((n, n), 0.6)
    bands = ReferenceBands(ref, r, sep)
    iu = np.triu_indices(n, 1)
    quiet = 0
    for k in range(rows):
        margin2, key = bands.row(k, stride=3)
        for _ in range(20):
            # a deviation of max-norm e passes the executor's test iff 8 e² < margin²
            e = rng.uniform(0, 0.2)
            pos = ref[k] + rng.uniform(-e, e, size=(n, 2))
            e = np.abs(pos - ref[k]).max()
            if not 8.0 * e * e < margin2:
                continue
            quiet += 1
            d2 = ((pos[:, None] - pos[None]) ** 2).sum(-1)
            assert bands.key_of(d2 <= r * r) == key  # the same adjacency as the reference
            assert (np.sqrt(d2[iu]) > 0.6).all()  # and nobody below the separation threshold
        d2_ref = ((ref[k][:, None] - ref[k][None]) ** 2).sum(-1)
        assert key == bands.key_of(d2_ref <= r * r)
    assert quiet > 100  # the test exercised the bound


def test_quiet_monitor_path_respects_a_small_tracking_tolerance():
    """A robot off its reference by more than ``monitor.tracking_tolerance`` (here below
    the on-track distance) never takes the quiet path: the tracking trigger fires."""
    from dataclasses import replace

    from planner.prioritized import PrioritizedPlanner

    sc = load_scenario("paper-s1")
    sc = replace(sc, monitor=replace(sc.monitor, tracking_tolerance=0.02, replan=False))
    plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    ex = Executor(build_world(sc), plan)
    for _ in range(3 * ex.monitor_every):
        ex.step()
    kk = ex.tick
    pos = ex.ref.pos[kk].copy()
    assert ex._monitor_quiet(float(ex.data.time), pos, kk)  # on its reference: quiet
    pos[0, 0] += 0.04  # off by more than the tolerance, less than the on-track distance
    assert not ex._monitor_quiet(float(ex.data.time), pos, kk)
    ex._monitor(pos, kk)
    assert any(
        e["kind"] == "trigger" and "off its reference" in e["reason"] for e in ex.events.events
    )


def test_quiet_monitor_path_changes_nothing(monkeypatch):
    from planner.prioritized import PrioritizedPlanner

    sc = load_scenario("random-10")
    plan = PrioritizedPlanner(sc.problem, sc.name).plan(order=sc.problem.names)
    world = build_world(sc)
    fast = Executor(world, plan)
    hits = []
    quiet = Executor._monitor_quiet

    def counted(self, t, pos, kk):
        hits.append(quiet(self, t, pos, kk))
        return hits[-1]

    monkeypatch.setattr(Executor, "_monitor_quiet", counted)
    a = fast.run()
    assert sum(hits) > 0.5 * len(hits)  # the quiet path is the common case
    monkeypatch.setattr(Executor, "_monitor_quiet", lambda self, t, pos, kk: False)
    slow = Executor(build_world(sc), plan)
    b = slow.run()
    for key in ("t", "pos", "lambda2", "lambda2_decentralised", "monitor_t"):
        assert np.array_equal(a.arrays[key], b.arrays[key], equal_nan=True), key
    assert [e["kind"] for e in fast.events.events] == [e["kind"] for e in slow.events.events]


def test_a_splice_after_the_end_of_a_shorter_table_starts_at_its_tick():
    """Found by fuzzing: a hold table that ended before the next replan had the new plan's
    rows appended at its end, so they ran 1.8 s early (1.2 m reference jumps and a
    collision). The table is held at its last row up to the splice."""
    import numpy as np

    from mrpp_mj.executor import Reference

    k, n = 5, 2
    old = Reference(
        0.01,
        np.arange(k * n * 2, dtype=float).reshape(k, n, 2),
        np.ones((k, n, 2)),
        np.ones((k, n, 2)),
        np.zeros((k, n)),
        np.zeros((k, n)),
        np.ones((k, n)),
    )
    rows = (np.full((3, n, 2), -1.0), np.zeros((3, n, 2)), np.zeros((3, n, 2)))
    new = old.spliced(8, *rows, np.zeros((3, n)), np.zeros((3, n)))
    assert len(new.pos) == 11
    assert np.array_equal(new.pos[:5], old.pos)
    assert np.array_equal(new.pos[5:8], np.repeat(old.pos[-1:], 3, axis=0))  # held
    assert np.all(new.pos[8:] == -1.0)  # the new rows from tick 8 on
    inner = old.spliced(2, *rows, np.zeros((3, n)), np.zeros((3, n)))
    assert len(inner.pos) == 5 and np.all(inner.pos[2:] == -1.0)


@pytest.mark.parametrize(
    ("v", "a", "worst"),
    [(2.0, 2.0, 0.01), (1.0, 3.0, 0.01), (3.0, 3.0, None)],
)
def test_holonomic_drive_tracks_every_limit_its_check_accepts(tmp_path, v, a, worst):
    # the scenario check (peak_drive_demand) accepts (2, 2) and (1, 3) with max_jerk 50 and
    # refuses (3, 3); a plan timed with (3, 3) anyway shows why: the drive falls behind
    sc = _one_robot([9.0, 3.0], [])
    spec = sc.problem.robots[0]
    limits = KinematicLimits(max_velocity=v, max_acceleration=a, max_jerk=50.0)
    motion = TimedPath.build(np.array([spec.start, spec.goal]), [0.0], limits)
    plan = Plan(sc.problem, ("a",), (RobotPlan("a", spec.radius, (0, 1), motion),))
    mission = run_mission(sc, tmp_path / "run", plan=plan, monitor=False)
    err = mission.summary["max_tracking_error"]
    if worst is not None:
        assert err < worst
    else:
        assert err > 0.1
    doc = {
        **sc.to_dict(),
        "robot_defaults": {"max_velocity": v, "max_acceleration": a, "max_jerk": 50.0},
    }
    for r in doc["robots"]:
        for k in ("max_velocity", "max_acceleration", "max_jerk"):
            r.pop(k, None)
    if worst is not None:
        parse_scenario(doc)
    else:
        with pytest.raises(ScenarioError, match=r"robot_defaults\.max_acceleration"):
            parse_scenario(doc)
