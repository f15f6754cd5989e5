"""Prioritised planner: time and quality on random scenarios, connectivity off and on.

Quality is measured against the lower bound where every robot runs alone on
its Ruckig-timed shortest path (makespan and sum of arrival times), and the
sum's excess over it split three ways: waiting at the start, waiting on the
way, and the rest of the motion (longer routes and their extra stops). Also the
success rate on random connected 5-robot scenarios (24 x 16 m, 8 obstacles,
range 4 m) with connectivity on, and the makespan and sum ratios of those
planned (``--teams`` with no value runs only that).

Also, with ``--sight N``, the share of N random 5-robot teams with line of
sight (24 x 16 m, 12 obstacles, range 10 m, connectivity on, 10 s budget)
that plan; seeds the scenario checks refuse (a team disconnected under line of
sight) are left out.

    python bench/planner.py [--teams 3 10 25 50] [--trials 3] [--success 20] [--sight 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# this file is called planner.py: keep bench/ off the path so `planner` is the package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import numpy as np  # noqa: E402

from mrpp_mj.scenario import parse_scenario  # noqa: E402
from planner.errors import InputError, PlanningFailed  # noqa: E402
from planner.kernels import warm_up  # noqa: E402
from planner.prioritized import PrioritizedPlanner  # noqa: E402


def scenario(n_robots, n_obstacles, size, comm, seed, budget=10.0):
    return parse_scenario(
        {
            "name": f"bench-{n_robots}-{seed}",
            "workspace": {"size": list(size)},
            "random_obstacles": {"count": n_obstacles, "seed": seed, "spacing": 1.0},
            "random_robots": {"count": n_robots, "seed": seed + 100, "connected": True},
            "communication": {"range": comm},
            "planner": {"order": "auto", "time_budget": budget},
        },
        "bench",
    )


def excess(plan, solo):
    """Where the sum of arrivals exceeds its bound, as shares of the bound.

    (waiting at the start, waiting on the way, the rest of the motion against
    the solo time: longer routes and the stops of their extra vertices); the
    three add up to sum/LB - 1.
    """
    start = way = route = 0.0
    for r in plan.robots:
        m = r.motion
        if len(m.departures) == 0:
            continue
        start += float(m.departures[0])
        way += float(np.sum(m.departures[1:] - m.arrivals[:-1]))
        route += float(np.sum(m.arrivals - m.departures)) - solo[r.name]
    lb = sum(solo.values())
    parts = (start / lb, way / lb, route / lb)
    assert abs(sum(parts) - (plan.sum_of_arrival_times / lb - 1.0)) < 1e-9
    return parts


def measure(sc, connectivity):
    """(makespan/LB, sum/LB, min λ2, sum/least, time of its first checked plan, and
    the three parts of the sum's excess, :func:`excess`) of ``auto`` or None, its
    time, and the time and the edge evaluations (None when it fails) of one order."""
    pl = PrioritizedPlanner(sc.problem, sc.name)
    solo = list(pl.solo_arrivals().values())
    lb_make, lb_sum = max(solo), sum(solo)
    least = sum(pl.least_arrivals().values())
    first = pl.candidate_orders(connectivity)[0]
    t0 = time.perf_counter()
    evals = None
    try:
        evals = pl.plan(order=first, connectivity=connectivity).info["edge_evaluations"]
    except PlanningFailed:
        pass
    one = time.perf_counter() - t0
    pl = PrioritizedPlanner(sc.problem, sc.name)  # cold caches, like a user's first call
    t0 = time.perf_counter()
    try:
        plan = pl.plan(connectivity=connectivity)
    except PlanningFailed:
        return None, time.perf_counter() - t0, one, evals
    dt = time.perf_counter() - t0
    return (
        (
            plan.makespan / lb_make,
            plan.sum_of_arrival_times / lb_sum,
            plan.metrics()["min_lambda2"],
            plan.sum_of_arrival_times / least,
            plan.info.get("first_plan_time", dt),
            *excess(plan, pl.solo_arrivals()),
        ),
        dt,
        one,
        evals,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--teams", type=int, nargs="*", default=[3, 10, 25, 50])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--success", type=int, default=20, help="5-robot trials for the success rate")
    ap.add_argument(
        "--budget", type=float, default=10.0, help="planner.time_budget of auto [s] (default 10)"
    )
    ap.add_argument(
        "--sight", type=int, default=0, help="seeds of 5-robot line-of-sight teams (default 0)"
    )
    args = ap.parse_args()
    # the planner's loops compile on first use (numba, cached on disk afterwards): not
    # part of any trial's time
    print(f"(warm-up: the planner's compiled loops ready in {warm_up():.1f} s)")
    print(
        "auto: heuristic orders, repair, re-insertion and neighbourhood rounds (the last two\n"
        "screened by λ2 with connectivity) within time_budget "
        f"{args.budget:g} s; one order: the first\n"
        "heuristic order alone, and its edge evaluations in thousands when it plans (search\n"
        "effort, which does not vary with the machine's speed as times do); auto 1st: when\n"
        "auto's first plan passed the check (auto is an anytime search: the rounds go on\n"
        "while they improve, see planner.rounds.LNS_STALL).\n"
        "LB: each robot alone on its Ruckig-timed shortest path; least: each robot's least\n"
        "motion time on the graph with every detour vertex (a true lower bound on what the\n"
        "planner can reach, below LB where a route with fewer stops is faster).\n"
        "excess s/w/r: sum/LB - 1 in three parts, medians: waiting at the start, on the\n"
        "way, and the rest of the motion (longer routes and their extra stops).\n"
        "Times, evaluations and ratios: median / max over trials.\n"
    )
    print(
        f"{'robots':>6} {'obst':>4} {'conn':>5} {'ok':>5} {'auto [s]':>13} {'1 order [s]':>13} "
        f"{'1 order evals':>18} {'makespan/LB':>13} {'sum arr/LB':>13} {'min λ2':>7} "
        f"{'sum/least':>11} {'auto 1st [s]':>13} {'excess s/w/r':>19}"
    )
    for n in args.teams:
        n_obs = 30 if n >= 10 else 6
        scale = max(1.0, np.sqrt(n / 10))
        size = (24.0 * scale, 16.0 * scale) if n >= 10 else (18.0, 12.0)
        for conn in (False, True):
            res, times, ones, evals = [], [], [], []
            for k in range(args.trials):
                sc = scenario(n, n_obs, size, 6.0 if n >= 10 else 8.0, 10 * n + k, args.budget)
                r, dt, one, ev = measure(sc, conn)
                times.append(dt)
                ones.append(one)
                if ev is not None:
                    evals.append(ev / 1000)
                if r is not None:
                    res.append(r)
            ok = f"{len(res)}/{args.trials}"
            t_auto = f"{np.median(times):.2f}/{max(times):.2f}"
            t_one = f"{np.median(ones):.2f}/{max(ones):.2f}"
            e_one = f"{np.median(evals):.1f}/{max(evals):.1f}" if evals else "-"
            if len(evals) < args.trials:
                e_one += f" ({args.trials - len(evals)} fail)"
            head = f"{n:>6} {n_obs:>4} {conn!s:>5} {ok:>5} {t_auto:>13} {t_one:>13} {e_one:>18}"
            if res:
                a = np.array(res)
                mk = f"{np.median(a[:, 0]):.3f}/{a[:, 0].max():.3f}"
                sm = f"{np.median(a[:, 1]):.3f}/{a[:, 1].max():.3f}"
                sl = f"{np.median(a[:, 3]):.3f}/{a[:, 3].max():.3f}"
                fp = f"{np.median(a[:, 4]):.2f}/{a[:, 4].max():.2f}"
                ex = "/".join(f"{np.median(a[:, c]):.3f}" for c in (5, 6, 7))
                print(
                    f"{head} {mk:>13} {sm:>13} {a[:, 2].min():>7.3f} {sl:>11} {fp:>13} {ex:>19}",
                    flush=True,
                )
            else:
                print(head, flush=True)
    if args.sight:
        sight_success(args.sight)
    if not args.success:
        return
    won = []
    for k in range(args.success):
        sc = scenario(5, 8, (24.0, 16.0), 4.0, 1000 + k)
        r, _, _, _ = measure(sc, True)
        if r is not None:
            won.append(r)
    line = (
        f"success rate, 5 robots, 24 x 16 m, 8 obstacles, range 4 m, connectivity on: "
        f"{len(won)}/{args.success}"
    )
    if won:
        a = np.array(won)
        line += (
            f"; makespan/LB {np.median(a[:, 0]):.3f}/{a[:, 0].max():.3f}, "
            f"sum arr/LB {np.median(a[:, 1]):.3f}/{a[:, 1].max():.3f} (median/max)"
        )
    print(line)


def sight_success(seeds: int) -> None:
    """How many random 5-robot line-of-sight teams plan, and why the others do not."""
    planned, at_once, every, searched, refused, times = 0, [], [], [], 0, []
    crawl, alone = [], []  # planned by relay moves, by moving one robot at a time
    for k in range(seeds):
        doc = {
            "name": f"sight-{k}",
            "workspace": {"size": [24.0, 16.0]},
            "random_obstacles": {"count": 12, "seed": k, "spacing": 1.0},
            "random_robots": {"count": 5, "seed": k + 3, "connected": True},
            "communication": {"range": 10.0, "line_of_sight": True},
            "planner": {"connectivity": True, "time_budget": 10.0},
        }
        try:
            sc = parse_scenario(doc, "bench")
        except InputError:
            refused += 1
            continue
        t0 = time.perf_counter()
        try:
            plan = PrioritizedPlanner(sc.problem, sc.name).plan()
            planned += 1
            if plan.info.get("relay"):
                crawl.append(k)
            elif plan.info.get("one_at_a_time"):
                alone.append(k)
        except PlanningFailed as err:
            if "no order keeps the team connected" in str(err):
                at_once.append(k)
            elif "orders tried" in str(err):
                every.append(k)
            else:
                searched.append(k)
        times.append(time.perf_counter() - t0)
    valid = seeds - refused
    print(
        f"line of sight, 5 robots, 24 x 16 m, 12 obstacles, range 10 m, connectivity on: "
        f"{planned}/{valid} plan ({refused} of {seeds} seeds refused as disconnected; "
        f"{len(crawl)} by relay moves: seeds {_seeds(crawl)}; {len(alone)} one robot at a "
        f"time: seeds {_seeds(alone)}; the others by priority orders); of the "
        f"others {len(at_once)} have no tether-compatible order (found at once: seeds "
        f"{_seeds(at_once)}), {len(every)} none among all orders (seeds {_seeds(every)}), "
        f"{len(searched)} no plan within the budget (seeds "
        f"{_seeds(searched)}); time {np.median(times):.2f}/{max(times):.2f} s (median/max)",
        flush=True,
    )


def _seeds(ks: list[int]) -> str:
    return ", ".join(map(str, ks)) or "none"


if __name__ == "__main__":
    main()
