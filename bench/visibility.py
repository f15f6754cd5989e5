"""Visibility-graph build + 50 shortest-path queries: mrpp-mj vs peers, same maps, same run.

Peers: pyvisgraph, extremitypathfinder, VisiLibity (package ``visilibity``, if
installed). Every tool gets the same inflated convex polygons and the same
query pairs; path lengths are compared. Prints times and ratios (peer / ours).

    python bench/visibility.py [--sizes 6 25 100 400] [--queries 50]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
import warnings
from pathlib import Path

# bench/planner.py would shadow the `planner` package: keep bench/ off the path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

import numpy as np  # noqa: E402

from planner.geometry import configuration_space  # noqa: E402
from planner.search import point_to_point  # noqa: E402
from planner.visibility import visibility_graph  # noqa: E402
from planner.worldgen import random_obstacles  # noqa: E402

INFLATION = 0.35


@contextlib.contextmanager
def quiet_stdout():
    """Silence C-level stdout (VisiLibity prints a trace on every query)."""
    fd = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


def make_map(n, seed=1):
    # constant density: about 6 obstacles per 18 x 12 m
    area = n / 6 * 18 * 12
    h = float(np.sqrt(area / 1.5))
    size = (1.5 * h, h)
    obs = random_obstacles(size, n, seed, spacing=0.8, max_tries=200000)
    cs = configuration_space(size, obs, INFLATION)
    return size, cs


def queries(cs, k, seed=7):
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = cs.bounds
    out = []
    while len(out) < 2 * k:
        p = rng.uniform([xmin, ymin], [xmax, ymax], (4 * k, 2))
        out.extend(p[cs.point_clearance(p) > 0.05])
    pts = np.array(out[: 2 * k])
    return list(zip(pts[:k], pts[k:], strict=True))


def run_ours(cs, qs):
    t0 = time.perf_counter()
    g = visibility_graph(cs)
    t1 = time.perf_counter()
    lengths = []
    for s, t in qs:
        r = point_to_point(g, s, t)
        lengths.append(r[1] if r else np.inf)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, np.array(lengths), g.n_vertices


def run_pyvisgraph(cs, qs):
    import pyvisgraph as vg

    polys = [[vg.Point(float(x), float(y)) for x, y in p] for p in cs.inflated]
    t0 = time.perf_counter()
    graph = vg.VisGraph()
    graph.build(polys, workers=1, status=False)
    t1 = time.perf_counter()
    lengths = []
    for s, t in qs:
        path = graph.shortest_path(vg.Point(*map(float, s)), vg.Point(*map(float, t)))
        pts = np.array([[p.x, p.y] for p in path])
        lengths.append(float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()))
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, np.array(lengths)


def run_epf(cs, qs):
    from extremitypathfinder import PolygonEnvironment

    xmin, ymin, xmax, ymax = cs.bounds
    t0 = time.perf_counter()
    env = PolygonEnvironment()
    env.store(
        [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)],
        [[tuple(p) for p in o[::-1]] for o in cs.inflated],
        validate=False,
    )
    env.prepare()
    t1 = time.perf_counter()
    lengths = []
    for s, t in qs:
        _, length = env.find_shortest_path(tuple(s), tuple(t))
        lengths.append(np.inf if length is None else float(length))
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, np.array(lengths)


def run_visilibity(cs, qs):
    import visilibity as vis

    eps = 1e-7
    xmin, ymin, xmax, ymax = cs.bounds
    walls = vis.Polygon(
        [vis.Point(xmin, ymin), vis.Point(xmax, ymin), vis.Point(xmax, ymax), vis.Point(xmin, ymax)]
    )
    holes = [vis.Polygon([vis.Point(float(x), float(y)) for x, y in o[::-1]]) for o in cs.inflated]
    with quiet_stdout():
        t0 = time.perf_counter()
        env = vis.Environment([walls, *holes])
        graph = vis.Visibility_Graph(env, eps)
        t1 = time.perf_counter()
        lengths = []
        for s, t in qs:
            a, b = vis.Point(*map(float, s)), vis.Point(*map(float, t))
            try:
                path = env.shortest_path(a, b, graph, eps)
            except TypeError:
                path = env.shortest_path(a, b, eps)
            lengths.append(float(path.length()))
        t2 = time.perf_counter()
    return t1 - t0, t2 - t1, np.array(lengths)


def main():
    warnings.filterwarnings("ignore", message="called .prepare")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 25, 100, 400])
    ap.add_argument("--queries", type=int, default=50)
    args = ap.parse_args()
    peers = {"pyvisgraph": run_pyvisgraph, "extremitypathfinder": run_epf}
    try:
        import visilibity  # noqa: F401

        peers["visilibity"] = run_visilibity
    except ImportError:
        print(
            "(visilibity not installed: pip install swig; "
            "pip install --no-build-isolation visilibity)"
        )
    from extremitypathfinder import utils_numba

    using_numba = getattr(utils_numba, "using_numba", True)  # set (False) only without it
    # extremitypathfinder compiles its loops with numba when it is installed (numba is a
    # dependency of mrpp-mj): about twice as fast as without it on this machine
    print(f"(extremitypathfinder with numba: {using_numba})")
    print(
        f"{'obstacles':>9} {'vertices':>8} {'tool':<20} {'build [s]':>10} {'50 queries [s]':>14} "
        f"{'total [s]':>10} {'peer/ours':>9} {'max len diff':>12} {'equal':>7}"
    )
    for n in args.sizes:
        _, cs = make_map(n)
        qs = queries(cs, args.queries)
        b, q, ours, nv = run_ours(cs, qs)
        tot = b + q
        print(
            f"{n:>9} {nv:>8} {'mrpp-mj':<20} {b:>10.3f} {q:>14.3f} {tot:>10.3f} "
            f"{'1.00':>9} {'-':>12}"
        )
        for name, fn in peers.items():
            pb, pq, lens = fn(cs, qs)
            ok = np.isfinite(ours) & np.isfinite(lens)
            rel = np.abs(lens[ok] - ours[ok]) / ours[ok]
            diff = float(rel.max()) if ok.any() else 0.0
            same = int(np.sum(rel <= 1e-6)) + int(np.sum(~np.isfinite(ours) & ~np.isfinite(lens)))
            print(
                f"{n:>9} {nv:>8} {name:<20} {pb:>10.3f} {pq:>14.3f} {pb + pq:>10.3f} "
                f"{(pb + pq) / tot:>9.2f} {diff:>12.2e} {same:>4}/{len(qs)}"
            )


if __name__ == "__main__":
    main()
