import copy

import pytest
import yaml

from mrpp_mj.cli import main
from mrpp_mj.scenario import load_scenario, parse_scenario
from planner.errors import ScenarioError

BASE = {
    "name": "t",
    "workspace": {"size": [10.0, 8.0]},
    "obstacles": [[[4.0, 3.0], [6.0, 3.0], [6.0, 5.0], [4.0, 5.0]]],
    "robots": [
        {"name": "a", "start": [1.0, 1.0], "goal": [9.0, 7.0]},
        {"name": "b", "start": [1.0, 3.0], "goal": [9.0, 5.0]},
    ],
    "communication": {"range": 5.0},
}


def _err(mutate):
    data = copy.deepcopy(BASE)
    mutate(data)
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(data, "test.yaml")
    return str(ei.value)


def test_valid_base():
    sc = parse_scenario(copy.deepcopy(BASE), "test.yaml")
    assert sc.problem.names == ("a", "b")
    assert sc.problem.robots[0].radius == 0.25


def _set(path, value):
    def f(d):
        cur = d
        for k in path[:-1]:
            cur = cur[k]
        cur[path[-1]] = value

    return f


@pytest.mark.parametrize(
    ("mutate", "key", "needle"),
    [
        (_set(["comunication"], {}), "comunication", "did you mean 'communication'"),
        (_set(["robots", 0, "strat"], [1, 1]), "robots[0].strat", "did you mean 'start'"),
        (lambda d: d.pop("workspace"), "workspace", "required key is missing"),
        (lambda d: d["robots"][1].pop("goal"), "robots[1].goal", "required key is missing"),
        (_set(["robots", 0, "goal"], [1.0]), "robots[0].goal", "expected a point"),
        (_set(["robots", 0, "goal"], "x"), "robots[0].goal", "expected a point"),
        (_set(["workspace", "size"], [10, -1]), "workspace.size[1]", "must be positive"),
        (
            _set(["obstacles", 0], [[4, 3], [6, 3], [5, 3.5], [6, 5], [4, 5]]),
            "obstacles[0]",
            "non-convex",
        ),
        (
            _set(["obstacles", 0], [[4, 3], [6, 5], [6, 3], [4, 5]]),
            "obstacles[0]",
            "self-intersecting",
        ),
        (_set(["obstacles", 0], [[4, 3], [5, 4], [6, 5]]), "obstacles[0]", "degenerate"),
        (_set(["obstacles", 0], [[4, 3], [11, 3], [11, 5]]), "obstacles[0]", "outside the"),
        (_set(["robots", 1, "name"], "a"), "robots[1].name", "duplicate robot name"),
        (_set(["robots", 0, "start"], [4.2, 3.1]), "robots[0].start", "inside obstacle 0"),
        (
            _set(["robots", 0, "start"], [0.2, 1.0]),
            "robots[0].start",
            "from the workspace boundary",
        ),
        (_set(["robots", 0, "start"], [-1.0, 1.0]), "robots[0].start", "outside the workspace"),
        (_set(["robots", 1, "start"], [1.3, 1.2]), "robots[1].start", "overlaps a"),
        (_set(["robots", 1, "goal"], [9.0, 6.6]), "robots[1].goal", "overlaps a"),
        (_set(["robots", 0, "radius"], 0), "robots[0].radius", "must be positive"),
        (_set(["robots", 0, "max_velocity"], -1), "robots[0].max_velocity", "must be positive"),
        (_set(["robot_defaults"], {"max_jerk": 0}), "robot_defaults.max_jerk", "must be positive"),
        (_set(["robots", 0, "model"], "holonomc"), "robots[0].model", "did you mean 'holonomic'"),
        (_set(["communication", "range"], 1.5), "communication.range", "components {a} and {b}"),
        (_set(["communication", "weight"], "soft"), "communication.weight", "must be one of"),
        (_set(["planner"], {"order": ["a"]}), "planner.order", "missing b"),
        (_set(["planner"], {"connectivity": "yes"}), "planner.connectivity", "true or false"),
        (_set(["faults"], [{"kind": "stall"}]), "faults[0].robot", "required key is missing"),
        (_set(["faults"], [{"kind": "stal"}]), "faults[0].kind", "did you mean 'stall'"),
        (_set(["faults"], {"kind": "stall"}), "faults", "expected a list"),
        (
            _set(["faults"], [{"kind": "stall", "robot": "c", "at": 1, "duration": 2}]),
            "faults[0].robot",
            "no robot named 'c'",
        ),
        (
            _set(["faults"], [{"kind": "stall", "robot": "a", "at": -1, "duration": 2}]),
            "faults[0].at",
            "must not be negative",
        ),
        (
            _set(["faults"], [{"kind": "stall", "robot": "a", "at": 1, "duration": 0}]),
            "faults[0].duration",
            "must be positive",
        ),
        (
            _set(["faults"], [{"kind": "push", "robot": "a", "at": 1, "impulse": [1]}]),
            "faults[0].impulse",
            "expected a point",
        ),
        (
            _set(["faults"], [{"kind": "link_drop", "robots": ["a", "a"], "at": 1, "duration": 1}]),
            "faults[0].robots",
            "two different robots",
        ),
        (
            _set(["faults"], [{"kind": "robot_failure", "robot": "a", "at": 1, "duraton": 1}]),
            "faults[0].duraton",
            "unknown key",
        ),
        (
            _set(["faults"], [{"kind": "robot_failure", "robot": "a", "at": 1e6}]),
            "faults[0].at",
            "not before simulation.max_time",
        ),
        (
            _set(
                ["faults"],
                [
                    {"kind": "robot_failure", "robot": "a", "at": 1},
                    {"kind": "robot_failure", "robot": "b", "at": 2},
                ],
            ),
            "faults",
            "every robot fails",
        ),
        (_set(["communication", "dropout"], 1.0), "communication.dropout", "probability below 1"),
        (_set(["communication", "range_noise"], -0.1), "communication.range_noise", "must not be"),
        (_set(["monitor"], {"tracking_tolerance": 0}), "monitor.tracking_tolerance", "positive"),
        (_set(["monitor"], {"replan": 1}), "monitor.replan", "true or false"),
        (_set(["monitor"], {"horizn": 1}), "monitor.horizn", "did you mean 'horizon'"),
        (
            _set(["robots", 0, "max_yaw_rate"], 1.0),
            "robots[0].max_yaw_rate",
            "not to model holonomic",
        ),
        (
            _set(["robot_defaults"], {"model": "diff_drive", "max_yaw_rate": -1}),
            "robot_defaults.max_yaw_rate",
            "must be positive",
        ),
        (
            _set(["robot_defaults"], {"model": "diff_drive", "max_velocity": 2.0}),
            "robot_defaults.max_velocity",
            "faster than model diff_drive can drive",
        ),
        (
            _set(
                ["robot_defaults"], {"max_velocity": 2.0, "max_acceleration": 3.0, "max_jerk": 50}
            ),
            "robot_defaults.max_acceleration",
            "3 m/s^2 asks model holonomic's drive for up to 4.91 m/s^2 (acceleration plus 1/s x "
            "speed against its losses, at max_velocity 2 m/s and max_jerk 50 m/s^3); it gives "
            "3.99 m/s^2, enough for at most 2.03 m/s^2 at that speed",
        ),
        (
            _set(["robots", 0, "max_velocity"], 5.0),
            "robots[0].max_velocity",
            "5 m/s is faster than model holonomic's drive can hold: its losses at that speed "
            "take 5 m/s^2 of the 3.99 m/s^2 it gives",
        ),
        (_set(["robots", 1, "start_yaw"], "north"), "robots[1].start_yaw", "expected a number"),
        (
            lambda d: d.update(
                robot_defaults={"model": "diff_drive"}, simulation={"timestep": 0.004}
            ),
            "simulation.timestep",
            "longer than model diff_drive (robot a) is driven with: at most 0.003 s",
        ),
        (
            _set(["random_obstacles"], {"count": 2, "seed": 1, "min_radius": 1e-5}),
            "random_obstacles.min_radius",
            "must be at least 0.001 m",
        ),
        (
            _set(["random_obstacles"], {"count": 2, "seed": 1, "max_vertices": 1000}),
            "random_obstacles.max_vertices",
            "must be at most 64",
        ),
        (
            _set(["simulation"], {"timestep": 1e-12}),
            "simulation.timestep",
            "1e-12 s is shorter than the 1e-05 s mrpp-mj simulates with",
        ),
        (
            _set(["simulation"], {"control_rate": 1e-9}),
            "simulation.control_rate",
            "1e-09 Hz is slower than the 1 Hz",
        ),
        (
            _set(["robots", 1, "radius"], 1e-12),
            "robots[1].radius",
            "1e-12 m is smaller than model holonomic is built at (at least 0.01 m",
        ),
        (
            _set(["robot_defaults"], {"model": "diff_drive", "radius": 0.1}),
            "robot_defaults.radius",
            "0.1 m is smaller than model diff_drive is built at (at least 0.12 m",
        ),
        (
            _set(["workspace", "size"], [1e308, 8.0]),
            "workspace.size[0]",
            "1e+308 m is larger than the 1e+06 m mrpp-mj plans in",
        ),
        (
            _set(["robot_defaults"], {"radius": 1e308}),
            "robot_defaults.radius",
            "1e+308 m is too large: the robot does not fit in the 10 x 8 m workspace",
        ),
        (
            _set(["robots", 0, "max_jerk"], 1e308),
            "robots[0].max_jerk",
            "1e+308 is larger than the 1e+06 mrpp-mj times motions with",
        ),
        (
            _set(["robot_defaults"], {"model": "diff_drive", "max_yaw_jerk": 1e9}),
            "robot_defaults.max_yaw_jerk",
            "1e+09 is larger than the 1e+06",
        ),
        (
            lambda d: d.update(
                robots=[],
                random_robots={"count": 3, "seed": 1, "connected": True},
                communication={"range": 0.5},
            ),
            "random_robots",
            "within 0.9 of the communication range (0.45 m) of another, but must be 0.65 m apart",
        ),
        # limits so small that a move would take more than MAX_DRIVE_TIME (the fine
        # time tables of 1e-12 m/s took all 24 GB of this machine before): the key
        # named is the limit that sets the time
        (
            _set(["robots", 0, "max_velocity"], 1e-12),
            "robots[0].max_velocity",
            "1e-12 is too small: robot a would need 1e+13 s to drive straight from its "
            "start to its goal (10 m), more than the 3600 s",
        ),
        (
            _set(["robot_defaults"], {"max_jerk": 1e-9}),
            "robot_defaults.max_jerk",
            "1e-09 is too small: robot a would need",
        ),
        (
            _set(["robot_defaults"], {"max_acceleration": 1e-9}),
            "robot_defaults.max_acceleration",
            "1e-09 is too small",
        ),
        (
            _set(["robot_defaults"], {"model": "diff_drive", "max_yaw_rate": 1e-5}),
            "robot_defaults.max_yaw_rate",
            "would need 3.14e+05 s to turn half a turn",
        ),
        (
            lambda d: d.update(
                robots=[],
                random_robots={"count": 2, "seed": 1},
                robot_defaults={"max_velocity": 0.003},
            ),
            "robot_defaults.max_velocity",
            "a random robot would need 4.27e+03 s to drive straight across the workspace (12.8 m)",
        ),
    ],
)
def test_bad_input_names_key(mutate, key, needle):
    msg = _err(mutate)
    assert msg.startswith(f"test.yaml: {key}:"), msg
    assert needle in msg


def test_malformed_yaml_and_cli_exit_code(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text("name: x\nworkspace: {size: [1, 2]\n")
    assert main(["plan", str(f)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "malformed YAML" in err and "Traceback" not in err
    g = tmp_path / "unknown.yaml"
    data = copy.deepcopy(BASE)
    data["robtos"] = []
    g.write_text(yaml.safe_dump(data))
    assert main(["plan", str(g)]) == 2
    assert "did you mean 'robots'" in capsys.readouterr().err


def test_unknown_bundled_name():
    with pytest.raises(ScenarioError, match="did you mean paper-s1"):
        load_scenario("paper-s11")


def test_random_parts_are_deterministic_and_resolve(tmp_path):
    data = {
        "name": "rnd",
        "workspace": {"size": [24.0, 16.0]},
        "random_obstacles": {"count": 8, "seed": 4},
        "random_robots": {"count": 5, "seed": 9, "connected": True},
        "communication": {"range": 4.0},
    }
    a = parse_scenario(copy.deepcopy(data), "r.yaml")
    b = parse_scenario(copy.deepcopy(data), "r.yaml")
    assert a.to_dict() == b.to_dict()
    assert len(a.problem.world.obstacles) == 8 and len(a.problem.robots) == 5
    out = tmp_path / "resolved.yaml"
    a.dump(out)
    c = load_scenario(out)
    assert c.to_dict()["robots"] == a.to_dict()["robots"]
    assert c.problem.names == a.problem.names


def test_diff_drive_gets_turn_limits_from_its_model_file():
    data = copy.deepcopy(BASE)
    data["robot_defaults"] = {"model": "diff_drive"}
    data["robots"][1]["max_yaw_rate"] = 0.5
    sc = parse_scenario(data, "test.yaml")
    a, b = sc.problem.robots
    assert a.turn_limits is not None and a.turn_limits.max_velocity == 1.5
    assert b.turn_limits is not None and b.turn_limits.max_velocity == 0.5
    # the resolved scenario carries the limits and reads back equal
    again = parse_scenario(sc.to_dict(), "again.yaml")
    assert again.problem == sc.problem
    # switching model re-applies that model's defaults
    hol = sc.with_model("holonomic")
    assert all(r.turn_limits is None and r.model == "holonomic" for r in hol.problem.robots)


def test_faults_parse_and_resolve():
    data = copy.deepcopy(BASE)
    data["faults"] = [
        {"kind": "robot_failure", "robot": "b", "at": 9.0},
        {"kind": "push", "robot": "a", "at": 2.0, "impulse": [3.0, -1.0]},
        {"kind": "link_drop", "robots": ["a", "b"], "at": 1.0, "duration": 4.0},
        {"kind": "stall", "robot": "a", "at": 5.0, "duration": 2.0},
    ]
    data["communication"]["range_noise"] = 0.05
    data["monitor"] = {"horizon": 0, "max_replans": 3}
    sc = parse_scenario(data, "test.yaml")
    assert [f.kind for f in sc.faults] == ["link_drop", "push", "stall", "robot_failure"]
    assert sc.faults[1].impulse == (3.0, -1.0) and sc.faults[2].end == 7.0
    assert sc.problem.communication.range_noise == 0.05
    assert sc.monitor.horizon == 0 and sc.monitor.max_replans == 3
    again = parse_scenario(sc.to_dict(), "again.yaml")
    assert again.faults == sc.faults and again.monitor == sc.monitor
    assert again.problem == sc.problem


def test_random_worlds_stay_the_same():
    """The random worlds of a seed do not change between versions (the bench's seeds,
    resolved scenarios): pinned digests of the obstacles, and a crowded map's failure."""
    import hashlib

    import numpy as np

    from planner.errors import GeometryError
    from planner.worldgen import random_obstacles

    pinned = {0: "5bdea4a935019eb0", 1: "37e75649ebb83348", 2: "871532f364148d29"}
    for seed, digest in pinned.items():
        obs = random_obstacles((24.0, 16.0), 30, seed, spacing=1.0, max_tries=3000)
        got = hashlib.sha256(np.round(np.concatenate(obs), 9).tobytes()).hexdigest()[:16]
        assert got == digest, seed
    with pytest.raises(GeometryError, match=r"could not place 12 obstacles .* \(placed 3\)"):
        random_obstacles((6.0, 6.0), 12, 0, spacing=1.0, max_tries=3000)


def test_plainly_convex_random_polygons_are_what_normalize_returns():
    """normalize_polygon's shortcut: whenever it takes the points as they are, the full
    checks return them unchanged; degenerate draws (tiny, closing, collinear,
    clockwise) are left to the full checks."""
    import numpy as np

    from planner.errors import GeometryError
    from planner.geometry import _normalize_checked as normalize_polygon
    from planner.geometry import _plainly_convex

    rng = np.random.default_rng(3)
    taken = 0
    for k in range(3000):
        n = int(rng.integers(3, 9))
        r = float(10.0 ** rng.uniform(-6, 1))
        gaps = rng.uniform(0.01 if k % 3 == 0 else 0.4, 1.0, n)
        ang = np.cumsum(gaps / gaps.sum() * 2 * np.pi) * (-1 if k % 7 == 0 else 1)
        pts = rng.uniform(0, 100, 2) + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        if k % 11 == 0:
            pts[-1] = pts[0] + 1e-7  # closes on itself
        if not _plainly_convex(pts.tolist()):
            continue
        taken += 1
        try:
            norm = normalize_polygon(pts, "p")
        except GeometryError as err:  # pragma: no cover - the failure this test is for
            raise AssertionError(f"draw {k}: taken as it is but {err}") from None
        assert np.array_equal(norm, pts), k
    assert 1000 < taken < 3000
    assert not _plainly_convex([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])  # collinear
    assert not _plainly_convex([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])  # clockwise


def test_exponent_numbers_without_a_dot_are_numbers(tmp_path):
    """PyYAML (YAML 1.1) reads 1e-3 as a string; the scenario loader reads it as YAML
    1.2 does, a number. A quoted "1e-3" stays a string (an error where a number is due)."""
    f = tmp_path / "e.yaml"
    data = copy.deepcopy(BASE)
    data["simulation"] = {"timestep": "TS"}
    text = yaml.safe_dump(data)
    f.write_text(text.replace("TS", "1e-3"))
    assert load_scenario(f).simulation.timestep == 1e-3
    f.write_text(text.replace("TS", "2E+0").replace("range: 5.0", "range: 5e0"))
    with pytest.raises(ScenarioError, match=r"faster than the physics rate 0\.5 Hz"):
        load_scenario(f)  # a timestep of 2 s, read as a number
    f.write_text(text.replace("TS", '"1e-3"'))
    with pytest.raises(ScenarioError, match="timestep: expected a number, got a string"):
        load_scenario(f)


def test_random_robots_get_goals_they_can_reach():
    """A wall splits the map: each random robot's goal is drawn in its start's part
    (found by fuzzing: random teams whose goal was walled off, 'its goal is not
    reachable from its start')."""
    for seed in range(6):
        sc = parse_scenario(
            {
                "name": "split",
                "workspace": {"size": [12.0, 8.0]},
                "obstacles": [[[5.8, 0.0], [6.2, 0.0], [6.2, 8.0], [5.8, 8.0]]],
                "random_robots": {"count": 4, "seed": seed, "connected": False},
                "planner": {"connectivity": False},
            },
            "split.yaml",
        )
        for r in sc.problem.robots:
            assert (r.start[0] < 6.0) == (r.goal[0] < 6.0), (seed, r)
