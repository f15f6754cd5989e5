import itertools
import json

import pytest

from mrpp_mj.cli import main


def test_plan_writes_contract_and_figure(tmp_path, capsys):
    out = tmp_path / "plan.json"
    fig = tmp_path / "plan.png"
    assert main(["plan", "paper-s1", "--out", str(out), "--figure", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "planning order" in text and "Equation (9)" in text and "λ2" in text
    doc = json.loads(out.read_text())
    assert doc["schema"] == "mrpp-mj/plan/1" and doc["scenario"] == "paper-s1"
    assert set(doc["metrics"]) >= {
        "makespan",
        "sum_of_arrival_times",
        "total_length",
        "min_lambda2",
        "min_separation_slack",
        "planning_time",
    }
    assert sorted(doc["order"]) == ["r1", "r2", "r3"]
    assert fig.stat().st_size > 10_000
    assert main(["verify", "paper-s1", str(out)]) == 0


def test_verify_says_what_a_plan_file_lets_it_check(tmp_path, capsys):
    """A plan file holds coarse samples: verify says it checked those and not the motion
    between them (the planner certified that before writing the file)."""
    out = tmp_path / "plan.json"
    assert main(["plan", "paper-s1", "--out", str(out), "--sample-dt", "0.1"]) == 0
    capsys.readouterr()
    n = len(json.loads(out.read_text())["robots"][0]["samples"]["t"])
    assert main(["verify", "paper-s1", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"checked at the file's {n} samples (every 0.1 s at most)" in text
    assert "not between them" in text and "braking room" not in text  # no headway here
    assert main(["verify", "paper-s1", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["ok"] and got["samples"] == n and got["max_sample_step"] == pytest.approx(0.1)


def _edit(doc, edit):
    doc = json.loads(json.dumps(doc))
    edit(doc)
    return doc


def _del(d, k):
    del d[k]


BAD_PLANS = [
    (lambda d: d.update(schema="x"), "schema: expected 'mrpp-mj/plan/1'"),
    (lambda d: d.update(robots=[]), "robots: the file holds no plan"),
    (lambda d: d.update(robots={"a": 1}), "robots: expected a list of robots"),
    (lambda d: d["robots"].__setitem__(0, "x"), "robots[0]: expected a mapping"),
    (lambda d: _del(d["robots"][1], "samples"), "robots[1]: missing key 'samples'"),
    (lambda d: _del(d["robots"][1]["samples"], "y"), "robots[1].samples: missing key 'y'"),
    (
        lambda d: d["robots"][0]["waypoints"][1].__setitem__(1, "x"),
        "robots[0].waypoints: expected an array of numbers of shape n x 2",
    ),
    (
        lambda d: d["robots"][0].update(waypoints=[[1, 2, 3]]),
        "robots[0].waypoints: expected shape n x 2, got 1 x 3",
    ),
    (
        lambda d: d["robots"][2]["samples"]["y"].__setitem__(0, None),
        "robots[2].samples.y: must be finite numbers",
    ),
    (lambda d: d["robots"][0]["samples"]["x"].pop(), "robots[0].samples.x: "),  # one x short
    (
        lambda d: d["robots"][0]["samples"]["t"].__setitem__(3, 0.0),
        "robots[0].samples.t[3]: times must increase",
    ),
    (
        lambda d: d["robots"][1]["samples"]["t"].__setitem__(5, 0.26),
        "robots[1].samples.t: not the time grid of robots[0]",
    ),
    (lambda d: d["robots"][0].update(name="zz"), "do not match the scenario's"),
]


def test_verify_rejects_malformed_plan_files_with_the_key(tmp_path, capsys):
    """A plan file that is not a plan: exit 2 and one line naming the file and key path."""
    good = tmp_path / "plan.json"
    assert main(["plan", "paper-s1", "--out", str(good)]) == 0
    doc = json.loads(good.read_text())
    capsys.readouterr()
    for k, (edit, message) in enumerate(BAD_PLANS):
        bad = tmp_path / f"bad{k}.json"
        bad.write_text(json.dumps(_edit(doc, edit)))
        assert main(["verify", "paper-s1", str(bad)]) == 2, message
        err = capsys.readouterr().err
        assert f"{bad}: " in err and message in err, (message, err)
        assert "Traceback" not in err


def test_a_sample_step_too_fine_for_the_plan_is_an_input_error(tmp_path, capsys):
    """--sample-dt 1e-7 would write millions of samples (it ran out of memory with a
    traceback): exit 2 naming the option and the least step for this plan."""
    out = tmp_path / "p.json"
    for dt in ("1e-7", "nan", "inf"):
        assert main(["plan", "paper-s1", "--out", str(out), "--sample-dt", dt]) == 2
        err = capsys.readouterr().err
        assert "--sample-dt: " in err and "Traceback" not in err, err
    assert main(["plan", "paper-s1", "--out", str(out), "--sample-dt", "1e-7"]) == 2
    assert "more than 2000000; use at least" in capsys.readouterr().err
    assert not out.exists()


def test_plan_json_output_and_order(capsys):
    assert main(["plan", "paper-s2", "--order", "r3,r1,r2", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["order"] == ["r3", "r1", "r2"]
    assert main(["plan", "paper-s2", "--order", "r3,r1"]) == 2


def test_failed_mission_exit_1_and_record(tmp_path, capsys):
    sc = tmp_path / "walled.yaml"
    sc.write_text(
        "name: walled\nworkspace: {size: [12, 8]}\n"
        "obstacles: [[[8, 0], [9, 0], [9, 8], [8, 8]]]\n"
        "robots: [{name: a, start: [1, 4], goal: [11, 4]}]\n"
    )
    out = tmp_path / "p.json"
    assert main(["plan", str(sc), "--out", str(out)]) == 1
    assert "not reachable" in capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["success"] is False and "not reachable" in doc["reason"]
    # with --figure the map is drawn too, though the robot has no path even alone
    fig = tmp_path / "why.png"
    assert main(["plan", str(sc), "--figure", str(fig)]) == 1
    assert fig.stat().st_size > 10_000 and "why it fails" in capsys.readouterr().out


def test_orders_and_roadmap(capsys):
    assert main(["orders", "paper-s1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert len(rep["orders"]) == 6 and rep["best"] is not None
    assert main(["roadmap", "paper-s1", "--json"]) == 0
    steps = json.loads(capsys.readouterr().out)["steps"]
    lam = [s["lambda2"] for s in steps]
    assert lam[-1] >= lam[0] and all(b >= a - 1e-9 for a, b in itertools.pairwise(lam))
    # with every edge added, the lengths are the visibility-graph shortest paths
    assert all(x is not None for x in steps[-1]["lengths"])


def test_goals_exactly_at_range_fail_fast_with_a_reason(tmp_path, capsys):
    import time

    import yaml

    f = tmp_path / "at_range.yaml"
    f.write_text(
        yaml.safe_dump(
            {
                "name": "at-range",
                "workspace": {"size": [18.0, 12.0]},
                "robots": [
                    {"name": "a", "start": [2, 2], "goal": [15, 10]},
                    {"name": "b", "start": [2, 5], "goal": [15, 2]},
                ],
            }
        )
    )
    t0 = time.perf_counter()
    assert main(["plan", str(f)]) == 1
    assert time.perf_counter() - t0 < 5.0  # both orders tried once, not the whole budget
    err = capsys.readouterr().err
    assert "all 2 orders tried" in err and "out of communication range" in err
    # robots at rest count in range exactly but for the checker's bow (since stop 38;
    # the searches' 0.02 m margin before)
    assert "µm allowance for the motion between its samples" in err
    # the order search's error carries its last failure, which names the robot
    # that --figure rings (the map, the links at starts and goals, the paths alone)
    from mrpp_mj.scenario import load_scenario
    from planner.errors import PlanningFailed
    from planner.prioritized import PrioritizedPlanner

    with pytest.raises(PlanningFailed) as caught:
        PrioritizedPlanner(load_scenario(f).problem, "at-range").plan()
    assert caught.value.robot is None and caught.value.__cause__.robot in ("a", "b")
    fig = tmp_path / "why.png"
    assert main(["plan", str(f), "--figure", str(fig)]) == 1
    assert fig.stat().st_size > 10_000


def test_orders_without_a_tether_compatible_order_say_why_at_once(tmp_path, capsys):
    """fuzz-289's team has no tether-compatible order (a line of sight within the
    planner's margin): `orders` lists every order as failed with that reason,
    without searching (47 s before), and exits 1, its table ending with what `plan`
    tries then; `plan` says the same."""
    import time

    import yaml

    from .conftest import untethered_team

    doc = untethered_team()
    path = tmp_path / "fuzz-289.yaml"
    path.write_text(yaml.safe_dump(doc))
    t0 = time.perf_counter()
    assert main(["orders", str(path), "--json"]) == 1
    assert time.perf_counter() - t0 < 10.0
    rep = json.loads(capsys.readouterr().out)
    assert len(rep["orders"]) == 120 and rep["best"] is None
    reasons = {r["reason"] for r in rep["orders"]}
    assert len(reasons) == 1
    assert "no order keeps the team connected" in reasons.pop()
    assert main(["orders", str(path)]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("no priority order keeps the team connected: `mrpp-mj plan`")
    assert "relay moves" in last
    assert main(["plan", str(path), "--out", str(tmp_path / "p.json")]) == 1
    assert "line of sight of r1-r5 passes within" in capsys.readouterr().err


def test_a_cold_warm_up_says_it_is_compiling_while_it_runs(monkeypatch, capsys):
    """A compile takes about a minute: the user hears of it before it ends, then how
    long it took; a warm cache (well under a second) says nothing."""
    import time

    from mrpp_mj import cli
    from planner import kernels

    said_before_end = []

    def slow_warm_up() -> float:
        time.sleep(0.4)
        said_before_end.append("compiling the planner's loops" in capsys.readouterr().err)
        return 0.4

    monkeypatch.setattr(cli, "WARM_UP_NOTICE", 0.05)
    monkeypatch.setattr(kernels, "warm_up", slow_warm_up)
    cli._warm_planner()
    assert said_before_end == [True]
    assert "compiled the planner's loops in 0.4 s" in capsys.readouterr().err
    monkeypatch.setattr(kernels, "warm_up", lambda: 0.01)
    cli._warm_planner()
    time.sleep(0.1)  # a notice would have fired by now
    assert capsys.readouterr().err == ""
