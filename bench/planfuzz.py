"""Random heterogeneous teams through the planner alone: every outcome, and what must hold.

Each seed draws a map (24 x 16 m, 3-11 obstacles) and a team of 2-6 robots
placed by ``random_robots``, then gives every robot its own radius (0.15-0.45
m), speed (0.4-1.15 m/s), acceleration, jerk and model, and the team a
clearance (0.05-0.2 m), a headway (0 or 0.4 s), connectivity and line of
sight at random (3 s planning budget). Such a draw is often invalid (robots
that now overlap, a team disconnected under line of sight): the scenario
checks refuse it with a one-line input error, which is counted. A valid team
is planned; a plan is written as plan JSON, read back and checked by
``verify_plan_json``. What must hold: no traceback, and every plan file passes
the checker. Exit code 1 otherwise.

With ``--at-range``, the teams are chains at the end of the range instead:
3-6 robots on 40 x 30 m with 0-5 obstacles, a range of 3-7 m (binary
weights, smooth for 3 in 10), connectivity on and a 5 s budget; the goals
(and half the time the starts, else a row 1 m apart) each placed within the
range of one placed before, 10 µm to 5 cm short of it (log-uniform). They
test the exact count of tether robots standing still
(:attr:`planner.sipp.SafeIntervalPlanner._standing`) and the checker's
step-by-step certification of links near the range. With ``--sight`` too,
line of sight is on, and a square pillar (0.6 m) stands beside the middle of
each of up to two goal links, its corner 10 µm to 5 cm off the link
(log-uniform): links between robots standing still that pass just clear of
an obstacle.

    python bench/planfuzz.py [--runs 300] [--seed 0] [--at-range [--sight]]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from collections import Counter
from pathlib import Path

# this folder holds planner.py: keep it off the path so `planner` is the package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import numpy as np  # noqa: E402

from mrpp_mj.scenario import parse_scenario  # noqa: E402
from planner.errors import InputError, PlanningFailed  # noqa: E402
from planner.kernels import warm_up  # noqa: E402
from planner.prioritized import PrioritizedPlanner  # noqa: E402
from planner.verify import verify_plan_json  # noqa: E402


def team(seed: int) -> dict:
    """The scenario document of one seed (may be invalid)."""
    rng = np.random.default_rng(seed)
    placed = parse_scenario(
        {
            "name": f"placed-{seed}",
            "workspace": {"size": [24.0, 16.0]},
            "random_obstacles": {"count": int(rng.integers(3, 12)), "seed": seed, "spacing": 1.0},
            "random_robots": {
                "count": int(rng.integers(2, 7)),
                "seed": seed + 7,
                "connected": bool(rng.random() < 0.7),
            },
        },
        "planfuzz",
    )
    robots = [
        {
            "name": r.name,
            "start": list(r.start),
            "goal": list(r.goal),
            "radius": float(rng.uniform(0.15, 0.45)),
            "max_velocity": float(rng.uniform(0.4, 1.15)),
            "max_acceleration": float(rng.uniform(0.4, 2.5)),
            "max_jerk": float(rng.uniform(1.5, 12.0)),
            "model": str(rng.choice(["holonomic", "diff_drive"])),
        }
        for r in placed.problem.robots
    ]
    return {
        "name": f"planfuzz-{seed}",
        "workspace": {"size": [24.0, 16.0]},
        "obstacles": [o.tolist() for o in placed.problem.world.obstacles],
        "robots": robots,
        "communication": {
            "range": float(rng.uniform(5.0, 12.0)),
            "line_of_sight": bool(rng.random() < 0.3),
        },
        "planner": {
            "connectivity": bool(rng.random() < 0.5),
            "time_budget": 3.0,
            "headway": float(rng.choice([0.0, 0.0, 0.4])),
            "clearance": float(rng.choice([0.05, 0.1, 0.2])),
        },
    }


def chain_team(seed: int, sight: bool = False) -> dict | None:
    """An ``--at-range`` scenario document (may be invalid; None when the chain does not fit).

    ``sight``: line of sight on, and pillars beside goal links (``--sight``).
    """
    rng = np.random.default_rng(seed)
    n, reach = int(rng.integers(3, 7)), float(rng.uniform(3.0, 7.0))
    size = np.array([40.0, 30.0])
    links: list[tuple[int, int]] = []  # of the last chain drawn: (earlier point, new point)

    def chain(first: np.ndarray) -> list[np.ndarray] | None:
        pts = [first]
        links.clear()
        for _ in range(n - 1):
            for _try in range(100):
                k = int(rng.integers(len(pts)))
                ang = rng.uniform(0, 2 * np.pi)
                p = pts[k] + (reach - 10 ** rng.uniform(-5.0, -1.3)) * np.array(
                    [np.cos(ang), np.sin(ang)]
                )
                if (
                    np.all((p > 1) & (p < size - 1))
                    and np.min(np.linalg.norm(np.array(pts) - p, axis=1)) > 0.8
                ):
                    links.append((k, len(pts)))
                    pts.append(p)
                    break
            else:
                return None
        return pts

    starts = chain(np.array([rng.uniform(5, 15), rng.uniform(5, 25)]))
    goals = chain(np.array([rng.uniform(25, 35), rng.uniform(5, 25)]))
    if starts is None or goals is None:
        return None
    if rng.random() < 0.5:  # the starts in a row 1 m apart instead
        starts = [np.array([3.0 + k, 3.0]) for k in range(n)]
    pillars = []
    if sight:
        for i, j in links[:2]:
            a, b = goals[i], goals[j]
            u = (b - a) / np.linalg.norm(b - a)
            side = np.array([-u[1], u[0]]) * (1.0 if rng.random() < 0.5 else -1.0)
            corner = (a + b) / 2 + side * 10 ** rng.uniform(-5.0, -1.3)
            square = [corner, corner + 0.6 * u, corner + 0.6 * (u + side), corner + 0.6 * side]
            pillars.append(np.round(square, 9).tolist())
    return {
        "name": f"at-range-{seed}",
        "workspace": {"size": size.tolist()},
        "obstacles": pillars,
        "random_obstacles": {"count": int(rng.integers(0, 6)), "seed": seed, "spacing": 1.0},
        "robots": [
            {"name": f"r{k}", "start": np.round(s, 6).tolist(), "goal": np.round(g, 6).tolist()}
            for k, (s, g) in enumerate(zip(starts, goals, strict=True))
        ],
        "communication": {
            "range": reach,
            "weight": "smooth" if rng.random() < 0.3 else "binary",
            "line_of_sight": sight,
        },
        "planner": {"connectivity": True, "time_budget": 5.0},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    ap.add_argument(
        "--at-range", action="store_true", help="chains of robots at the end of the range"
    )
    ap.add_argument(
        "--sight",
        action="store_true",
        help="with --at-range: line of sight, and pillars just clear of goal links",
    )
    args = ap.parse_args()
    warm_up()
    outcomes: Counter[str] = Counter()
    broken = 0
    t_all = time.perf_counter()
    for seed in range(args.seed, args.seed + args.runs):
        try:
            doc = chain_team(seed, args.sight) if args.at_range else team(seed)
            if doc is None:
                outcomes["no chain drawn"] += 1
                continue
            sc = parse_scenario(doc, "planfuzz")
        except InputError:
            outcomes["input error"] += 1
            continue
        t0 = time.perf_counter()
        try:
            plan = PrioritizedPlanner(sc.problem, sc.name).plan()
            doc = json.loads(json.dumps(plan.to_json(0.05)))
            check = verify_plan_json(doc, sc.problem)
            if check.ok:
                outcomes["plan, file checks"] += 1
                if args.at_range and not (plan.info.get("relay") or plan.info.get("one_at_a_time")):
                    outcomes["(of those, by a priority order)"] += 1
                continue
            outcomes["PLAN FILE FAILS THE CHECK"] += 1
            broken += 1
            print(f"{seed:5d} plan file fails the check: {'; '.join(check.violations[:3])}")
        except PlanningFailed as err:
            outcomes["no plan"] += 1
            why = str(err.__cause__ or err)
            print(f"{seed:5d} no plan ({time.perf_counter() - t0:.1f} s): {why[:160]}")
        except Exception:  # the point is to catch anything
            outcomes["TRACEBACK"] += 1
            broken += 1
            print(f"{seed:5d} traceback:")
            traceback.print_exc()
    print(
        f"outcomes of {args.runs} seeds in {time.perf_counter() - t_all:.0f} s: "
        + ", ".join(f"{n} {k}" for k, n in sorted(outcomes.items()))
    )
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
