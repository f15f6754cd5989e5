"""Deterministic random worlds: convex obstacles and robot configurations."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import shapely

from planner.errors import GeometryError
from planner.geometry import normalize_polygon

#: Redraws of a degenerate random polygon before giving up.
MAX_REDRAWS = 100


def random_convex_polygon(
    rng: np.random.Generator, centre: np.ndarray, radius: float, n_vertices: int
) -> np.ndarray:
    """A random convex polygon inscribed in a circle (CCW, (n, 2)) [m].

    Raises:
        GeometryError: :data:`MAX_REDRAWS` draws in a row were degenerate (the
            radius is too small for the coordinates).
    """
    for _ in range(MAX_REDRAWS):
        gaps = rng.uniform(0.4, 1.0, n_vertices)
        ang = np.cumsum(gaps / gaps.sum() * 2.0 * np.pi) + rng.uniform(0, 2 * np.pi)
        pts = centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        if _plainly_convex(pts.tolist()):
            return pts  # what normalize_polygon returns for it, unchanged
        try:
            return normalize_polygon(pts, "random obstacle")
        except GeometryError:
            continue  # collinear or too small a draw: try again
    raise GeometryError(
        f"random obstacles of radius {radius:g} m are degenerate at ({centre[0]:g}, "
        f"{centre[1]:g}) ({MAX_REDRAWS} draws)"
    )


def _plainly_convex(pts: list[list[float]]) -> bool:
    """Whether :func:`normalize_polygon` would return these points (n >= 3) as they are.

    True when they are counter-clockwise, do not close on themselves, are far
    apart, span an area and turn left at every vertex by a wide margin, once
    round (points on a circle in angular order): then there is nothing to drop
    or reverse. Anything closer to a degenerate case is left to
    :func:`normalize_polygon`. Plain Python: the random worlds draw thousands of
    small candidates, where array calls cost more than the arithmetic.
    """
    n = len(pts)
    if n < 3:
        return False
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    if not all(math.isfinite(v) for v in xs + ys):
        return False
    scale = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    # normalize_polygon drops a last point np.allclose to the first
    (x0, y0), (xl, yl) = pts[0], pts[-1]
    tol_x = 1e-6 + 1e-5 * max(abs(x0), abs(xl))
    tol_y = 1e-6 + 1e-5 * max(abs(y0), abs(yl))
    if abs(x0 - xl) <= tol_x and abs(y0 - yl) <= tol_y:
        return False
    total, area2 = 0.0, 0.0
    for k in range(n):
        ax, ay = pts[k - 1]
        bx, by = pts[k]
        cx, cy = pts[(k + 1) % n]
        ux, uy, vx, vy = bx - ax, by - ay, cx - bx, cy - by
        lu, lv = math.hypot(ux, uy), math.hypot(vx, vy)
        turn = ux * vy - uy * vx
        if lu <= 1e-6 * scale or turn <= 1e-6 * lu * lv:
            return False
        total += math.atan2(turn, ux * vx + uy * vy)
        area2 += bx * cy - cx * by
    return abs(total - 2.0 * math.pi) < 1e-6 and area2 > 4e-9 * scale * scale


def random_obstacles(
    size: tuple[float, float],
    count: int,
    seed: int,
    min_radius: float = 0.5,
    max_radius: float = 1.5,
    min_vertices: int = 3,
    max_vertices: int = 7,
    spacing: float = 0.8,
    keep_out: Callable[[shapely.Polygon], bool] | None = None,
    max_tries: int = 20000,
) -> list[np.ndarray]:
    """Random convex obstacles, pairwise at least ``spacing`` apart, inside the workspace.

    Args:
        size: workspace (W, H) [m].
        count: number of obstacles.
        seed: random seed (same seed, same obstacles).
        min_radius: smallest circumradius [m].
        max_radius: largest circumradius [m].
        min_vertices: fewest vertices.
        max_vertices: most vertices.
        spacing: minimum distance between obstacles and to the walls [m].
        keep_out: optional predicate rejecting a candidate polygon.
        max_tries: give up after this many rejected draws.

    Raises:
        GeometryError: the obstacles do not fit.
    """
    rng = np.random.default_rng(seed)
    w, h = size
    placed: list[np.ndarray] = []
    geoms: list[shapely.Polygon] = []
    discs: list[tuple[float, float, float]] = []  # circumscribed disc of each placed one
    tries = 0
    while len(placed) < count:
        tries += 1
        if tries > max_tries:
            raise GeometryError(
                f"could not place {count} obstacles with spacing {spacing} m in a "
                f"{w} x {h} m workspace (placed {len(placed)})"
            )
        r = rng.uniform(min_radius, max_radius)
        lo = r + spacing
        if 2 * lo >= w or 2 * lo >= h:
            continue
        c = rng.uniform([lo, lo], [w - lo, h - lo])
        n = int(rng.integers(min_vertices, max_vertices + 1))
        poly = random_convex_polygon(rng, c, r, n)
        if placed and not _spaced(poly, c, r, placed, discs, spacing, geoms):
            continue
        g = shapely.Polygon(poly)
        if keep_out is not None and keep_out(g):
            continue
        placed.append(poly)
        geoms.append(g)
        discs.append((c[0], c[1], r))
    return placed


def _spaced(
    poly: np.ndarray,
    c: np.ndarray,
    r: float,
    placed: list[np.ndarray],
    discs: list[tuple[float, float, float]],
    spacing: float,
    geoms: list[shapely.Polygon],
) -> bool:
    """Whether ``poly`` (inside the disc ``c``, ``r``) is ``spacing`` from every placed one.

    The same answer as shapely's distance to each of them, found cheaply where it
    can be: a pair whose circumscribed discs are that far apart is far enough,
    a pair with two vertices closer than that is not, and shapely decides the rest.
    """
    d = np.asarray(discs)
    gap = np.hypot(d[:, 0] - c[0], d[:, 1] - c[1]) - d[:, 2] - r
    for k in np.flatnonzero(gap < spacing + 1e-9):
        q = placed[int(k)]
        vv = np.min(np.hypot(*(poly[:, None, :] - q[None, :, :]).transpose(2, 0, 1)))
        if vv < spacing - 1e-9:
            return False
        if shapely.Polygon(poly).distance(geoms[int(k)]) < spacing:
            return False
    return True


def random_robot_positions(
    free_clearance: Callable[[np.ndarray], np.ndarray],
    size: tuple[float, float],
    count: int,
    seed: int,
    separation: float,
    connected_range: float | None = None,
    max_tries: int = 200000,
    reachable: Callable[[np.ndarray, np.ndarray], bool] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Random starts and goals in the free space, pairwise separated.

    Args:
        free_clearance: signed clearance of points (P, 2) → (P,), > 0 in free space.
        size: workspace (W, H) [m].
        count: number of robots.
        seed: random seed.
        separation: minimum distance between any two starts (and two goals) [m].
        connected_range: if given, starts (and goals) each form a connected
            communication graph under this range [m].
        max_tries: give up after this many rejected draws.
        reachable: if given, robot k's goal is drawn again until
            ``reachable(start_k, goal)`` (e.g. in the same free-space component).

    Returns:
        (starts (count, 2), goals (count, 2)) [m].

    Raises:
        GeometryError: the robots do not fit.
    """
    rng = np.random.default_rng(seed)
    w, h = size
    out = []
    starts = np.zeros((0, 2))  # the starts as drawn (before rounding), for ``reachable``
    for phase in range(2):
        pts: list[np.ndarray] = []
        placed = np.zeros((count, 2))  # pts as one array, for the separation test
        tries = 0
        while len(pts) < count:
            tries += 1
            if tries > max_tries:
                raise GeometryError(
                    f"could not place {count} robots (placed {len(pts)}) in the free space"
                )
            if connected_range is not None and pts:
                anchor = pts[int(rng.integers(len(pts)))]
                ang = rng.uniform(0, 2 * np.pi)
                rad = rng.uniform(separation, 0.9 * connected_range)
                p = anchor + rad * np.array([np.cos(ang), np.sin(ang)])
            else:
                p = rng.uniform([0, 0], [w, h])
            # the separation first: it is the cheaper test (either rejection draws again)
            if pts and np.min(np.linalg.norm(placed[: len(pts)] - p, axis=1)) < separation:
                continue
            if free_clearance(p[None])[0] <= 0.0:
                continue
            if phase == 1 and reachable is not None and not reachable(starts[len(pts)], p):
                continue
            placed[len(pts)] = p
            pts.append(p)
        starts = placed.copy()
        out.append(np.round(np.array(pts), 3))
    return out[0], out[1]
