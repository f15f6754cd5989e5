"""Executor throughput against bare ``mujoco.mj_step`` on the same compiled world.

For each team size, one random world (30 obstacles, 30 x 20 m) is planned
(connectivity off, one order: the plan only has to be collision-free), then in
the same run:

* bare: ``mj_step(model, data, nstep=S)`` for the whole simulated duration in
  one call (pure C), from the start state with zero controls;
* bare+loop: the same steps as a Python loop of ``mj_step(..., nstep=substeps)``
  per control tick (the floor of any Python control loop);
* bare, no contacts: the same with MuJoCo's collision stage off
  (``mjDSBL_CONTACT``): the floor for the executor's contact gate;
* executor: the full loop (reference lookup, vectorised controllers, monitor
  at its rate with its triggers, recording, contact checks) with the monitor
  on and off; replanning is switched off (``monitor.replan: false``). With
  holonomic robots it switches the collision stage off for the ticks in which
  no contact can occur (``mrpp_mj.gate``; the share of such ticks is the
  ``gated`` column); ``ungated`` is the executor with the monitor and without
  the gate.

Throughput is simulated seconds per wall second (the real-time factor), the
best of ``--repeat`` runs of each kind, interleaved (this machine's speed
varies by tens of percent from minute to minute); the ratio column is
executor / bare. The monitor column is the share of the
executor's wall time spent in the monitor hook (monitor on, timed inside the
loop: ``Executor.monitor_wall_time``).

    python bench/simulation.py [--robots 3 10 25 50] [--model holonomic] [--repeat 3]
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mrpp_mj.executor import Executor, ExecutorSettings  # noqa: E402
from mrpp_mj.scenario import parse_scenario  # noqa: E402
from mrpp_mj.world import build_world  # noqa: E402
from planner.errors import PlanningFailed  # noqa: E402
from planner.prioritized import PrioritizedPlanner  # noqa: E402


def scenario(n, model, seed=7):
    return parse_scenario(
        {
            "name": f"sim-{n}",
            "workspace": {"size": [30.0, 20.0]},
            "random_obstacles": {
                "count": 30,
                "seed": seed,
                "min_radius": 0.4,
                "max_radius": 0.9,
                "spacing": 0.9,
            },
            "random_robots": {"count": n, "seed": seed + n, "connected": True},
            "robot_defaults": {"model": model},
            "communication": {"range": 8.0},
            "planner": {"order": "given", "connectivity": False, "time_budget": 120.0},
            # the monitor samples and evaluates its triggers, but does not replan: this
            # measures the loop, not the planner (the random team need not be connected)
            "monitor": {"replan": False},
        },
        "bench",
    )


def run(n, model, repeat):
    sc = scenario(n, model)
    t0 = time.perf_counter()
    try:
        plan = PrioritizedPlanner(sc.problem, sc.name).plan()
    except PlanningFailed as err:
        print(f"{n:>6}  planning failed: {err}")
        return None
    t_plan = time.perf_counter() - t0
    world = build_world(sc)
    m = world.model

    def executor(monitor, gate=True):
        ex = Executor(world, plan, ExecutorSettings(monitor=monitor, contact_gate=gate))
        res = ex.run()
        assert res.summary["collisions"] == 0, res.reason
        return ex.wall_time / ex.time, ex

    w_on, ex = executor(True)  # the step count of the run, for the bare ones
    steps = ex.tick * ex.substeps
    sim = steps * m.opt.timestep

    free = copy.copy(m)  # the same world with the collision stage off
    free.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT

    def bare(model=m):
        d = mujoco.MjData(model)
        t = time.perf_counter()
        mujoco.mj_step(model, d, nstep=steps)
        return (time.perf_counter() - t) / sim

    def bare_loop():
        d = mujoco.MjData(m)
        k = ex.substeps
        t = time.perf_counter()
        for _ in range(ex.tick):
            mujoco.mj_step(m, d, nstep=k)
        return (time.perf_counter() - t) / sim

    # interleaved, so that each kind sees the same spells of a noisy machine
    w_off = w_bare = w_loop = w_free = w_ungated = np.inf
    for k in range(repeat):
        if k:
            w, got = executor(True)
            if w < w_on:
                w_on, ex = w, got
        w_off = min(w_off, executor(False)[0])
        w_ungated = min(w_ungated, executor(True, gate=False)[0])
        w_bare = min(w_bare, bare())
        w_loop = min(w_loop, bare_loop())
        w_free = min(w_free, bare(free))
    return {
        "n": n,
        "plan": t_plan,
        "sim": sim,
        "bare": 1 / w_bare,
        "loop": 1 / w_loop,
        "free": 1 / w_free,
        "ungated": 1 / w_ungated,
        "gated": ex.gated_ticks / ex.tick,
        "on": 1 / w_on,
        "off": 1 / w_off,
        "tick_us": (w_on - w_bare) * sim / ex.tick * 1e6,
        "monitor": ex.monitor_wall_time / ex.wall_time,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[3, 10, 25, 50])
    ap.add_argument("--model", default="holonomic", choices=["holonomic", "diff_drive"])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(
        f"model {args.model}; real-time factors (simulated s per wall s), best of "
        f"{args.repeat}, interleaved"
    )
    print(
        f"{'robots':>6} {'sim [s]':>8} {'bare':>8} {'bare+loop':>10} {'no contacts':>12} "
        f"{'executor':>9} {'ratio':>6} {'no monitor':>11} {'ratio':>6} {'ungated':>8} "
        f"{'ratio':>6} {'overhead/tick':>14} {'monitor':>8} {'gated':>6}"
    )
    for n in args.robots:
        r = run(n, args.model, args.repeat)
        if r is None:
            continue
        print(
            f"{r['n']:>6} {r['sim']:>8.1f} {r['bare']:>7.0f}× {r['loop']:>9.0f}× "
            f"{r['free']:>11.0f}× {r['on']:>8.0f}× {r['on'] / r['bare']:>6.2f} "
            f"{r['off']:>10.0f}× {r['off'] / r['bare']:>6.2f} {r['ungated']:>7.0f}× "
            f"{r['ungated'] / r['bare']:>6.2f} {r['tick_us']:>11.1f} µs "
            f"{100 * r['monitor']:>7.1f}% {100 * r['gated']:>5.0f}%"
            f"   (planning {r['plan']:.1f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
