"""Deterministic random worlds: convex obstacles and robot configurations."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import shapely

from planner.errors import GeometryError
from planner.geometry import normalize_polygon


def random_convex_polygon(
    rng: np.random.Generator, centre: np.ndarray, radius: float, n_vertices: int
) -> np.ndarray:
    """A random convex polygon inscribed in a circle (CCW, (n, 2)) [m]."""
    while True:
        gaps = rng.uniform(0.4, 1.0, n_vertices)
        ang = np.cumsum(gaps / gaps.sum() * 2.0 * np.pi) + rng.uniform(0, 2 * np.pi)
        pts = centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        try:
            return normalize_polygon(pts, "random obstacle")
        except GeometryError:  # pragma: no cover - collinear draw, try again
            continue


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
        g = shapely.Polygon(poly)
        if any(g.distance(o) < spacing for o in geoms):
            continue
        if keep_out is not None and keep_out(g):
            continue
        placed.append(poly)
        geoms.append(g)
    return placed


def random_robot_positions(
    free_clearance: Callable[[np.ndarray], np.ndarray],
    size: tuple[float, float],
    count: int,
    seed: int,
    separation: float,
    connected_range: float | None = None,
    max_tries: int = 200000,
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

    Returns:
        (starts (count, 2), goals (count, 2)) [m].

    Raises:
        GeometryError: the robots do not fit.
    """
    rng = np.random.default_rng(seed)
    w, h = size
    out = []
    for _ in range(2):
        pts: list[np.ndarray] = []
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
            if free_clearance(p[None])[0] <= 0.0:
                continue
            if pts and np.min(np.linalg.norm(np.array(pts) - p, axis=1)) < separation:
                continue
            pts.append(p)
        out.append(np.round(np.array(pts), 3))
    return out[0], out[1]
