"""Fault scenarios with the online monitor on and off, side by side.

For every bundled ``faults-*`` scenario and robot model: success, collisions,
time the team spent disconnected, executed makespan and replans, first with
the monitor (triggers + replanning) and then without it (the plan is executed
blindly; λ₂ is still computed from the recorded positions).

With ``--failure-sweep``: ``faults-failure`` with r4 failing at every second
from 5 to 15 s, planned without and with a time headway (``planner.headway``),
to show the rear-end contacts a follower makes when the robot ahead stops dead.

    python bench/faults.py [--models holonomic diff_drive] [--failure-sweep]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

from mrpp_mj.resources import bundled_scenarios  # noqa: E402
from mrpp_mj.run import run_mission  # noqa: E402
from mrpp_mj.scenario import load_scenario  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["holonomic", "diff_drive"])
    ap.add_argument("--failure-sweep", action="store_true")
    ap.add_argument("--headway", type=float, default=0.4, help="headway of the sweep [s]")
    args = ap.parse_args()
    if args.failure_sweep:
        sweep(args.models, args.headway)
        return
    names = sorted(n for n in bundled_scenarios() if n.startswith("faults-"))
    print(
        f"{'scenario':<18} {'model':<10} {'monitor':<7} {'success':<7} {'collisions':>10} "
        f"{'disconnected [s]':>16} {'makespan [s]':>12} {'replans':>7}"
    )
    totals = {True: [0, 0, 0], False: [0, 0, 0]}
    for name in names:
        for model in args.models:
            sc = load_scenario(name).with_model(model)
            for monitor in (True, False):
                s = run_mission(sc, None, monitor=monitor).summary
                mk = f"{s['makespan']:.2f}" if s["makespan"] is not None else "n/a"
                print(
                    f"{name:<18} {model:<10} {'on' if monitor else 'off':<7} "
                    f"{'yes' if s['success'] else 'NO':<7} {s['collisions']:>10} "
                    f"{s['time_disconnected']:>16.2f} {mk:>12} {s['replans']:>7}",
                    flush=True,
                )
                tot = totals[monitor]
                tot[0] += bool(s["success"])
                tot[1] += 1
                tot[2] += s["collisions"]
    for monitor in (True, False):
        ok, n, col = totals[monitor]
        print(f"monitor {'on ' if monitor else 'off'}: success {ok}/{n}, collisions {col}")


def sweep(models, headway):
    base = load_scenario("faults-failure")
    print(
        f"{'model':<10} {'headway [s]':>11} {'runs':>4} {'success':>7} {'with contacts':>13} "
        f"{'contact events':>14} {'makespan [s]':>12}"
    )
    for model in models:
        for hw in (0.0, headway):
            sc = base.with_model(model)
            settings = replace(sc.problem.settings, headway=hw)
            sc = replace(sc, problem=replace(sc.problem, settings=settings))
            ok = hit = events = 0
            spans = []
            times = range(5, 16)
            for at in times:
                run = replace(sc, faults=tuple(replace(f, at=float(at)) for f in sc.faults))
                s = run_mission(run, None).summary
                ok += bool(s["success"])
                hit += s["collisions"] > 0
                events += s["collisions"]
                if s["makespan"] is not None:
                    spans.append(s["makespan"])
            mk = f"{sum(spans) / len(spans):.2f}" if spans else "n/a"
            print(
                f"{model:<10} {hw:>11.2f} {len(times):>4} {ok:>7} {hit:>13} {events:>14} {mk:>12}",
                flush=True,
            )


if __name__ == "__main__":
    main()
