"""Random fault runs: random teams and maps, 1-3 random faults, headless MuJoCo.

Each run is a random scenario (3-6 robots on 24 x 16 m with 4-12 obstacles,
holonomic or diff-drive, connectivity on or off, some with range noise, packet
dropout, line of sight or a time headway) with random stalls, pushes, link drops
and a robot failure, run through ``mrpp-mj run`` (one run in five with the
monitor off). It reports each outcome and checks what must hold whatever
happens: exit code 0 or 1 (never a traceback), and a ``summary.json`` for every
run (or, exit 2, a one-line input error: a random team the scenario checks
refuse). Deterministic by seed, except where the scenarios' 3 s planning budget
runs out (the initial plan of a few crowded teams).

    python bench/fuzz.py [--runs 70] [--seed 0] [--keep DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import sys
import tempfile
import time
import traceback
from pathlib import Path

# this folder holds planner.py: keep it off the path so `planner` is the package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import yaml  # noqa: E402

from mrpp_mj.cli import main as cli  # noqa: E402


def scenario(k: int) -> tuple[dict, bool]:
    """The k-th random scenario and whether its monitor is off."""
    rng = random.Random(k)
    n = rng.choice([3, 4, 5, 6])
    names = [f"r{i + 1}" for i in range(n)]
    faults: list[dict] = []
    for _ in range(rng.choice([1, 2, 3])):
        kind = rng.choice(["stall", "push", "link_drop", "robot_failure"])
        at = round(rng.uniform(0.0, 25.0), 2)
        if kind == "stall":
            dur = round(rng.uniform(0.1, 8), 2)
            faults.append({"kind": kind, "robot": rng.choice(names), "at": at, "duration": dur})
        elif kind == "push":
            imp = [round(rng.uniform(-40, 40), 1), round(rng.uniform(-40, 40), 1)]
            faults.append({"kind": kind, "robot": rng.choice(names), "at": at, "impulse": imp})
        elif kind == "link_drop":
            pair = rng.sample(names, 2)
            dur = round(rng.uniform(0.1, 8), 2)
            faults.append({"kind": kind, "robots": pair, "at": at, "duration": dur})
        elif not any(f["kind"] == "robot_failure" for f in faults):
            faults.append({"kind": kind, "robot": rng.choice(names), "at": at})
    model = rng.choice(["holonomic", "diff_drive"])
    doc = {
        "name": f"fuzz-{k}",
        "workspace": {"size": [24.0, 16.0]},
        "random_obstacles": {"count": rng.choice([4, 8, 12]), "seed": k, "spacing": 1.0},
        "random_robots": {"count": n, "seed": k + 3, "connected": True},
        "robot_defaults": {"model": model, "max_velocity": 1.0},
        "communication": {
            "range": rng.choice([4.0, 6.0, 10.0]),
            "range_noise": rng.choice([0.0, 0.05]),
            "dropout": rng.choice([0.0, 0.1]),
            "line_of_sight": rng.random() < 0.15,
        },
        "planner": {
            "connectivity": rng.random() < 0.7,
            "time_budget": 3.0,
            "headway": rng.choice([0.0, 0.0, 0.4]),
        },
        "simulation": {"max_time": 90},
        "faults": faults,
    }
    return doc, rng.random() < 0.2


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=70)
    ap.add_argument("--seed", type=int, default=0, help="first scenario number")
    ap.add_argument("--keep", help="write the scenarios and run directories here")
    args = ap.parse_args()
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="mrpp-fuzz-"))
    root.mkdir(parents=True, exist_ok=True)
    outcomes: dict[str, int] = {}
    broken = []
    for k in range(args.seed, args.seed + args.runs):
        doc, no_monitor = scenario(k)
        f = root / f"fuzz-{k}.yaml"
        f.write_text(yaml.safe_dump(doc))
        run = root / f"run-{k}"
        err = io.StringIO()
        t0 = time.perf_counter()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = cli(["run", str(f), "--out", str(run)] + ["--no-monitor"] * no_monitor)
        except SystemExit as e:
            code = e.code
        except BaseException:  # the defect this looks for
            code = "traceback"
            err.write(traceback.format_exc())
        wall = time.perf_counter() - t0
        summary = run / "summary.json"
        clean = "Traceback" not in err.getvalue()
        ok = code in (0, 1) and clean and summary.exists()
        if code == 2 and clean:  # a random team the scenario checks refuse (disconnected)
            what, line = "input error", err.getvalue().strip().splitlines()[-1][-110:]
        elif ok:
            s = json.loads(summary.read_text())
            what = "success" if s["success"] else str(s["reason"]).split(":")[0]
            line = f"collisions {s['collisions']}, replans {s['replans']}" + (
                "" if s["success"] else f": {str(s['reason'])[:110]}"
            )
        else:
            what, line = "BROKEN", err.getvalue().strip().splitlines()[-1:]
            broken.append(k)
        outcomes[what.split(" after ")[0]] = outcomes.get(what.split(" after ")[0], 0) + 1
        models = doc["robot_defaults"]["model"]
        mon = "monitor off" if no_monitor else "monitor on"
        print(f"{k:4d} {models:10s} {len(doc['faults'])} faults {mon:11s} {wall:5.1f} s  {line}")
    print("outcomes:", ", ".join(f"{v} {k}" for k, v in sorted(outcomes.items())))
    print(f"scenarios and runs in {root}")
    return 1 if broken else 0


if __name__ == "__main__":
    raise SystemExit(main())
