"""Deterministic random worlds: convex obstacles and robot configurations."""

from __future__ import annotations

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
        try:
            return normalize_polygon(pts, "random obstacle")
        except GeometryError:
            continue  # collinear or too small a draw: try again
    raise GeometryError(
        f"random obstacles of radius {radius:g} m are degenerate at ({centre[0]:g}, "
        f"{centre[1]:g}) ({MAX_REDRAWS} draws)"
    )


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
    if connected_range is not None and count > 1 and 0.9 * connected_range <= separation:
        # each robot is drawn within 0.9 of the range of one already placed
        raise GeometryError(
            f"connected robots are placed within 0.9 of the communication range "
            f"({0.9 * connected_range:.3g} m) of another, but must be {separation:.3g} m "
            "apart: the range is too short"
        )
    rng = np.random.default_rng(seed)
    w, h = size
    out: list[tuple[np.ndarray, np.ndarray]] = []  # (rounded, as drawn) per phase
    for phase in range(2):
        placed = np.zeros((count, 2))  # the first k are placed (before rounding)
        k = tries = 0
        while k < count:
            tries += 1
            if tries > max_tries:
                raise GeometryError(
                    f"could not place {count} robots (placed {k}) in the free space"
                )
            if connected_range is not None and k:
                anchor = placed[int(rng.integers(k))]
                ang = rng.uniform(0, 2 * np.pi)
                rad = rng.uniform(separation, 0.9 * connected_range)
                p = anchor + rad * np.array([np.cos(ang), np.sin(ang)])
            else:
                p = rng.uniform([0, 0], [w, h])
            # the separation first: it is the cheaper test (either rejection draws again)
            if k and np.min(np.linalg.norm(placed[:k] - p, axis=1)) < separation:
                continue
            if free_clearance(p[None])[0] <= 0.0:
                continue
            if phase == 1 and reachable is not None and not reachable(out[0][1][k], p):
                continue
            placed[k] = p
            k += 1
        out.append((np.round(placed, 3), placed))
    return out[0][0], out[1][0]
