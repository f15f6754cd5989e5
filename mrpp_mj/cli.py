"""Command line: ``mrpp-mj plan | orders | run | export | roadmap | verify``.

Exit codes: 0 success, 1 mission failed (e.g. no plan), 2 bad input.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from planner.errors import InputError, MissionFailed, MrppError, PlanningFailed

EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2
MODEL_CHOICES = ("holonomic", "diff_drive")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def _order_arg(text: str | None) -> Any:
    if text is None:
        return None
    if text in ("given", "auto", "best"):
        return text
    return tuple(n.strip() for n in text.split(",") if n.strip())


def _load(spec: str):
    from mrpp_mj.scenario import load_scenario

    return load_scenario(spec)


def _validate_order(scenario, order: Any) -> None:
    if isinstance(order, tuple) and sorted(order) != sorted(scenario.problem.names):
        raise InputError(
            f"--order: must list every robot exactly once (robots: "
            f"{', '.join(scenario.problem.names)})"
        )


#: After this long, a warm-up that has not finished is compiling: say so while it runs [s].
WARM_UP_NOTICE = 1.0


def _warm_planner() -> None:
    """Compile the planner's loops before planning (numba caches them on disk: once).

    Loading the cache takes well under a second; compiling takes about a minute,
    so when the warm-up is still running after :data:`WARM_UP_NOTICE` the user is
    told what is happening before it ends, and how long it took after.
    """
    from planner.kernels import warm_up

    notice = threading.Timer(
        WARM_UP_NOTICE,
        lambda: print(
            "mrpp-mj: compiling the planner's loops (once per installation, about a minute) ...",
            file=sys.stderr,
            flush=True,
        ),
    )
    notice.daemon = True
    notice.start()
    try:
        took = warm_up()
    finally:
        notice.cancel()
    if took > WARM_UP_NOTICE:
        print(
            f"mrpp-mj: compiled the planner's loops in {took:.1f} s (once per installation)",
            file=sys.stderr,
        )


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan a scenario, write the plan JSON and print the paper-style report."""
    from mrpp_mj.report import format_report, plan_report
    from planner.prioritized import PrioritizedPlanner

    sc = _load(args.scenario)
    order = _order_arg(args.order)
    _validate_order(sc, order)
    if not (args.sample_dt > 0 and math.isfinite(args.sample_dt)):
        raise InputError(f"--sample-dt: must be a positive number, got {args.sample_dt}")
    if args.no_connectivity:
        sc = sc.with_settings(connectivity=False)
    _warm_planner()
    planner = PrioritizedPlanner(sc.problem, sc.name)
    try:
        plan = planner.plan(order)
    except PlanningFailed as err:
        if args.out:
            _write_json(
                Path(args.out),
                {
                    "schema": "mrpp-mj/plan/1",
                    "scenario": sc.name,
                    "success": False,
                    "reason": str(err),
                    "order": [],
                    "robots": [],
                },
            )
            print(f"plan (failed) written to {args.out}")
        if args.figure:
            from mrpp_mj.figures import failure_figure

            failure_figure(planner, args.figure, err)
            print(f"figure (why it fails) written to {args.figure}")
        raise
    baseline = None
    if sc.problem.settings.connectivity:
        try:
            baseline = planner.plan(order, connectivity=False)
        except PlanningFailed:
            baseline = None
    rep = plan_report(planner, plan, baseline)
    if args.out:
        plan.check_sample_dt(args.sample_dt, "--sample-dt")
        doc = plan.to_json(args.sample_dt)
        doc["success"] = True
        _write_json(Path(args.out), doc)
        rep["out"] = str(args.out)
    if args.figure:
        from mrpp_mj.figures import plan_figure

        plan_figure(planner, plan, args.figure)
        rep["figure"] = str(args.figure)
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        print(format_report(rep))
        for key, what in (("out", "plan"), ("figure", "figure")):
            if key in rep:
                print(f"{what} written to {rep[key]}")
    return EXIT_OK


def cmd_orders(args: argparse.Namespace) -> int:
    """Evaluate every planning order (up to 6 robots), like the paper's comparison."""
    from planner.prioritized import PrioritizedPlanner

    sc = _load(args.scenario)
    if args.no_connectivity:
        sc = sc.with_settings(connectivity=False)
    names = sc.problem.names
    if len(names) > args.max_robots:
        raise InputError(
            f"{sc.source}: {len(names)} robots; orders evaluates every order for at most "
            f"{args.max_robots} robots (--max-robots)"
        )
    _warm_planner()
    planner = PrioritizedPlanner(sc.problem, sc.name)
    # without a tether-compatible order every order fails for the same reason: say it
    # for each without searching
    untethered: PlanningFailed | None = None
    if sc.problem.settings.connectivity:
        try:
            planner.check_tether()
        except PlanningFailed as err:
            untethered = err
    rows = []
    for order in itertools.permutations(names):
        t0 = time.perf_counter()
        try:
            if untethered is not None:
                raise untethered
            p = planner.plan_order(order)
            m = p.metrics()
            rows.append({"order": list(order), "success": True, **m})
        except PlanningFailed as err:
            rows.append(
                {
                    "order": list(order),
                    "success": False,
                    "reason": str(err),
                    "planning_time": time.perf_counter() - t0,
                }
            )
    ok = [r for r in rows if r["success"]]
    best = min(ok, key=lambda r: (r["makespan"], r["sum_of_arrival_times"])) if ok else None
    if args.json:
        print(json.dumps({"scenario": sc.name, "orders": rows, "best": best}, indent=1))
    else:
        print(f"scenario {sc.name}: {len(rows)} orders, {len(ok)} succeed")
        print(
            f"{'order':<28} {'makespan [s]':>12} {'sum arr [s]':>11} {'distance [m]':>12} "
            f"{'min λ2':>7}  result"
        )
        for r in rows:
            o = " > ".join(str(x) for x in r["order"])  # type: ignore[attr-defined]
            if r["success"]:
                mark = "  <- best" if r is best else ""
                print(
                    f"{o:<28} {r['makespan']:>12.2f} {r['sum_of_arrival_times']:>11.2f} "
                    f"{r['total_length']:>12.2f} {r['min_lambda2']:>7.3f}  ok{mark}"
                )
            else:
                print(f"{o:<28} {'-':>12} {'-':>11} {'-':>12} {'-':>7}  failed: {r['reason']}")
        if not ok and sc.problem.settings.connectivity:
            print(
                "no priority order keeps the team connected: `mrpp-mj plan` (order auto or "
                "best) then moves the robots one at a time, or crawls by relay moves for up "
                "to 12 robots (planner/relay.py)"
            )
    return EXIT_OK if ok else EXIT_FAILED


def cmd_verify(args: argparse.Namespace) -> int:
    """Check a plan JSON file against its scenario with the independent checker."""
    from planner.verify import verify_plan_json

    sc = _load(args.scenario)
    try:
        doc = json.loads(Path(args.plan).read_text())
    except OSError as err:
        raise InputError(f"{args.plan}: cannot read file: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise InputError(f"{args.plan}: not valid JSON: {err}") from None
    res = verify_plan_json(doc, sc.problem, args.plan)
    t = doc["robots"][0]["samples"]["t"]
    step = max((b - a for a, b in itertools.pairwise(t)), default=0.0)
    # what a plan file allows: its samples only (the planner certified the motion
    # between 5 ms samples, and the braking room, before writing it)
    scope = (
        f"checked at the file's {len(t)} samples (every {step:g} s at most): obstacles, "
        "separation, speed"
        + (", λ2" if not math.isnan(res.min_lambda2) else "")
        + "; not between them"
        + (", nor the braking room (planner.headway)" if sc.problem.settings.headway > 0 else "")
        + ": `mrpp-mj plan` certifies those on 5 ms samples before it writes a plan"
    )
    out = {
        "ok": res.ok,
        "violations": list(res.violations),
        "min_separation_slack": res.min_separation_slack,
        "min_lambda2": res.min_lambda2,
        "max_speed_ratio": res.max_speed_ratio,
        "samples": len(t),
        "max_sample_step": step,
        "checked": scope,
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print("plan is valid" if res.ok else "plan is INVALID")
        for v in res.violations:
            print(f"  - {v}")
        print(
            f"min separation slack {res.min_separation_slack:.4f} m, min λ2 "
            f"{res.min_lambda2:.3f}, max speed / limit {res.max_speed_ratio:.4f}"
        )
        print(scope)
    return EXIT_OK if res.ok else EXIT_FAILED


def cmd_roadmap(args: argparse.Namespace) -> int:
    """Grow a sparse roadmap by the Fiedler rule and report λ₂ and path lengths per edge."""
    from planner.prioritized import PrioritizedPlanner
    from planner.roadmap import grow_roadmap

    sc = _load(args.scenario)
    planner = PrioritizedPlanner(sc.problem, sc.name)
    robot = sc.problem.robots[0]
    g = planner.graph(robot)
    pairs = [
        (g.vertex("start", r.name), g.vertex("goal", r.name))
        for r in sc.problem.robots
        if r.radius == robot.radius
    ]
    steps = grow_roadmap(g, pairs, max_edges=args.max_edges)
    names = [r.name for r in sc.problem.robots if r.radius == robot.radius]
    if args.json:
        print(
            json.dumps(
                {"scenario": sc.name, "robots": names, "steps": [s.to_dict() for s in steps]},
                indent=1,
            )
        )
        return EXIT_OK
    print(
        f"scenario {sc.name}: roadmap growth from the minimum spanning tree "
        f"({g.n_vertices} vertices, {g.n_edges} visibility edges)"
    )
    print(f"{'added':>5} {'edge':>10} {'λ2':>8}  " + " ".join(f"{n:>8}" for n in names))
    for s in steps:
        e = "MST" if s.edge is None else f"{s.edge[0]}-{s.edge[1]}"
        lens = " ".join(f"{x:>8.2f}" if x != float("inf") else f"{'-':>8}" for x in s.lengths)
        print(f"{s.n_added:>5} {e:>10} {s.lambda2:>8.4f}  {lens}")
    return EXIT_OK


def _with_model(sc, model: str | None):
    return sc if model is None else sc.with_model(model)


def format_run(sc, summary: dict[str, Any], out: Path | None) -> str:
    """Human-readable run summary."""

    def f(x: Any, fmt: str = ".3f", unit: str = "") -> str:
        return "n/a" if x is None else f"{x:{fmt}}{unit}"

    models = ", ".join(summary.get("models", [])) or "?"
    head = "SUCCESS" if summary["success"] else f"FAILED ({summary['reason']})"
    lines = [f"run {sc.name} ({len(sc.problem.robots)} robots, {models}): {head}"]
    mk, pm = summary.get("makespan"), summary.get("planned_makespan")
    rel = f" ({100 * (mk - pm) / pm:+.1f} %)" if mk is not None and pm else ""
    lines.append(
        f"  collisions {summary['collisions']}, planned makespan {f(pm, '.2f', ' s')}, "
        f"executed {f(mk, '.2f', ' s')}{rel}"
    )
    lines.append(
        f"  max tracking error {f(summary.get('max_tracking_error'), '.4f', ' m')}, "
        f"min separation slack {f(summary.get('min_separation_slack'), '.3f', ' m')}, "
        f"min λ2 over the run {f(summary.get('min_lambda2'))}, "
        f"time disconnected {f(summary.get('time_disconnected'), '.2f', ' s')}"
    )
    rtf = summary.get("real_time_factor")
    lines.append(
        f"  real-time factor {f(rtf, '.0f', '×')} "
        f"(simulated {f(summary.get('simulated_time'), '.1f', ' s')} "
        f"in {f(summary.get('simulation_wall_time'), '.2f', ' s')}), "
        f"planning {f(summary.get('planning_time'), '.2f', ' s')}"
    )
    if out is not None:
        files = [
            f
            for f in (
                "scenario.yaml",
                "plan.json",
                "trajectory.npz",
                "events.jsonl",
                "summary.json",
            )
            if (out / f).exists()
        ]
        lines.append(f"outputs in {out}/ ({', '.join(files)})")
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    """Plan, simulate headless in MuJoCo and record the run directory."""
    from mrpp_mj.run import run_mission

    sc = _with_model(_load(args.scenario), args.model)
    order = _order_arg(args.order)
    _validate_order(sc, order)
    if args.max_time is not None:
        if args.max_time <= 0:
            raise InputError(f"--max-time: must be positive, got {args.max_time}")
        from dataclasses import replace

        sc = replace(sc, simulation=replace(sc.simulation, max_time=args.max_time))
    out = Path(args.out)
    _warm_planner()
    mission = run_mission(sc, out, monitor=not args.no_monitor, order=order)
    if args.figure and (out / "trajectory.npz").is_file():
        from mrpp_mj.figures import run_figure

        mission.summary["figure"] = str(run_figure(out, args.figure))
    if args.json:
        print(json.dumps({**mission.summary, "out": str(out)}, indent=1))
    else:
        print(format_run(sc, mission.summary, out))
        if "figure" in mission.summary:
            print(f"figure written to {mission.summary['figure']}")
    if mission.summary.get("reason") == "interrupted":
        return 130
    return EXIT_OK if mission.success else EXIT_FAILED


def cmd_export(args: argparse.Namespace) -> int:
    """Write the scenario's MuJoCo world as a standalone MJCF file."""
    from mrpp_mj.world import export_mjcf

    sc = _with_model(_load(args.scenario), args.model)
    if args.obstacle_height <= 0:
        raise InputError(f"--obstacle-height: must be positive, got {args.obstacle_height}")
    path = export_mjcf(sc, args.out, obstacle_height=args.obstacle_height)
    if args.json:
        print(json.dumps({"scenario": sc.name, "out": str(path)}))
    else:
        print(
            f"MJCF world of {sc.name} written to {path} "
            f"(view it with: python -m mujoco.viewer --mjcf {path})"
        )
    return EXIT_OK


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    from mrpp_mj.records import write_json_atomic

    write_json_atomic(path, doc)


def build_parser() -> argparse.ArgumentParser:
    """The ``mrpp-mj`` argument parser."""
    p = _Parser(prog="mrpp-mj", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sp = sub.add_parser("plan", help="plan a scenario and write the plan JSON")
    sp.add_argument("scenario", help="scenario file or bundled name (e.g. paper-s1)")
    sp.add_argument("--out", help="write the plan JSON (mrpp-mj/plan/1) here")
    sp.add_argument("--order", help="given | auto | best | comma-separated robot names")
    sp.add_argument(
        "--no-connectivity", action="store_true", help="do not maintain communication connectivity"
    )
    sp.add_argument("--sample-dt", type=float, default=0.05, help="sample step of the plan [s]")
    sp.add_argument("--figure", help="draw the map, visibility graph and paths (PNG)")
    sp.add_argument("--json", action="store_true", help="machine-readable output")
    sp.set_defaults(func=cmd_plan)

    so = sub.add_parser("orders", help="evaluate every planning order (paper's comparison)")
    so.add_argument("scenario")
    so.add_argument("--no-connectivity", action="store_true")
    so.add_argument("--max-robots", type=int, default=6)
    so.add_argument("--json", action="store_true")
    so.set_defaults(func=cmd_orders)

    sr = sub.add_parser("roadmap", help="grow a roadmap edge by edge by the Fiedler rule")
    sr.add_argument("scenario")
    sr.add_argument(
        "--max-edges",
        type=int,
        default=None,
        help="stop after adding this many edges (default: until the full graph)",
    )
    sr.add_argument("--json", action="store_true")
    sr.set_defaults(func=cmd_roadmap)

    sx = sub.add_parser("run", help="plan, simulate headless in MuJoCo and record the run")
    sx.add_argument("scenario", help="scenario file or bundled name (e.g. paper-s1)")
    sx.add_argument("--out", required=True, help="run directory (created)")
    sx.add_argument("--model", choices=MODEL_CHOICES, help="use this robot model for every robot")
    sx.add_argument("--order", help="given | auto | best | comma-separated robot names")
    sx.add_argument("--no-monitor", action="store_true", help="switch the online monitor off")
    sx.add_argument("--max-time", type=float, help="override simulation.max_time [s]")
    sx.add_argument("--figure", help="draw executed paths and λ2 over time (PNG)")
    sx.add_argument("--json", action="store_true", help="print summary.json")
    sx.set_defaults(func=cmd_run)

    for name in ("export", "export-mjcf"):
        se = sub.add_parser(name, help="write the scenario's MuJoCo world as an MJCF file")
        se.add_argument("scenario")
        se.add_argument("out", help="output .xml file")
        se.add_argument("--model", choices=MODEL_CHOICES)
        se.add_argument("--obstacle-height", type=float, default=0.5, help="[m]")
        se.add_argument("--json", action="store_true")
        se.set_defaults(func=cmd_export)

    sv = sub.add_parser("verify", help="check a plan JSON against its scenario")
    sv.add_argument("scenario")
    sv.add_argument("plan")
    sv.add_argument("--json", action="store_true")
    sv.set_defaults(func=cmd_verify)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mrpp-mj`` command."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as err:
        print(f"mrpp-mj: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except MissionFailed as err:
        print(f"mrpp-mj: mission failed: {err}", file=sys.stderr)
        return EXIT_FAILED
    except MrppError as err:
        print(f"mrpp-mj: failed: {err}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("mrpp-mj: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stderr.close()
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
