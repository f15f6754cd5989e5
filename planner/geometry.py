"""Planar geometry: obstacle validation, inflation and configuration space.

Conventions (DESIGN.md): obstacles are convex polygons, normalised to CCW; a
robot of radius r plans on obstacles inflated by ``r + clearance`` with a
mitred offset (shapely ``buffer(.., join_style="mitre", mitre_limit=2.0)``),
overlapping inflated obstacles are merged, and the free space is shrunk from
the workspace boundary by the same amount.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import MultiPolygon, Point, Polygon, box
from shapely.geometry.polygon import orient

from planner.errors import GeometryError

#: Geometric tolerance [m]: touching within this distance is not a crossing.
EPS = 1e-9
MITRE_LIMIT = 2.0


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the cross product of 2D vectors, broadcast over leading axes."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def normalize_polygon(points: Sequence[Sequence[float]] | np.ndarray, label: str) -> np.ndarray:
    """Validate a convex polygon and return it CCW without repeated or collinear vertices.

    Args:
        points: vertices (n, 2) [m], either orientation, optionally closed.
        label: name used in error messages, e.g. ``"obstacle 3"``.

    Returns:
        (m, 2) float array, counter-clockwise, m >= 3.

    Raises:
        GeometryError: degenerate, self-intersecting or non-convex input.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise GeometryError(f"{label}: expected a list of [x, y] points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise GeometryError(f"{label}: coordinates must be finite numbers")
    if _plainly_convex(pts.tolist()):
        return np.array(pts, order="C")  # what the full checks return for it (a copy)
    return _normalize_checked(pts, label)


def _normalize_checked(pts: np.ndarray, label: str) -> np.ndarray:
    """:func:`normalize_polygon`'s full checks of (n, 2) finite points."""
    if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    # drop consecutive duplicates
    keep = np.linalg.norm(pts - np.roll(pts, 1, axis=0), axis=1) > EPS
    pts = pts[keep] if keep.any() else pts[:1]
    if len(pts) < 3:
        raise GeometryError(f"{label}: degenerate polygon: needs at least 3 distinct vertices")
    scale = max(float(np.ptp(pts[:, 0])), float(np.ptp(pts[:, 1])), 1.0)
    shoelace = 0.5 * abs(float(np.sum(cross2(pts, np.roll(pts, -1, axis=0)))))
    hull_area = float(Polygon(pts).convex_hull.area)
    if max(shoelace, hull_area) <= 1e-9 * scale * scale:
        raise GeometryError(f"{label}: degenerate polygon: zero area")
    poly = Polygon(pts)
    if not poly.is_valid:
        raise GeometryError(f"{label}: self-intersecting polygon ({shapely.is_valid_reason(poly)})")
    if not bool(shapely.is_ccw(poly.exterior)):
        pts = pts[::-1]
    # remove collinear vertices, then test convexity: every turn must be a left turn
    while True:
        prev = np.roll(pts, 1, axis=0)
        nxt = np.roll(pts, -1, axis=0)
        turn = cross2(pts - prev, nxt - pts)
        lengths = np.linalg.norm(pts - prev, axis=1) * np.linalg.norm(nxt - pts, axis=1)
        collinear = np.abs(turn) <= 1e-12 * np.maximum(lengths, 1e-300)
        if not collinear.any() or len(pts) <= 3:
            break
        pts = pts[~collinear]
    if np.any(turn < 0) or np.any(collinear):
        bad = int(np.argmin(turn))
        raise GeometryError(
            f"{label}: non-convex polygon (reflex or straight corner at vertex {bad}, "
            f"{pts[bad].tolist()}); split it into convex pieces"
        )
    return np.ascontiguousarray(pts)


def _plainly_convex(pts: list[list[float]]) -> bool:
    """Whether :func:`normalize_polygon`'s checks would return these points as they are.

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


def polygon_outside_workspace(poly: np.ndarray, size: tuple[float, float]) -> list[int]:
    """Indices of vertices of ``poly`` outside the workspace [0, W] x [0, H]."""
    w, h = size
    out = (
        (poly[:, 0] < -EPS) | (poly[:, 1] < -EPS) | (poly[:, 0] > w + EPS) | (poly[:, 1] > h + EPS)
    )
    return [int(i) for i in np.flatnonzero(out)]


def inflate_convex(poly: np.ndarray, offset: float) -> np.ndarray:
    """Mitred outward offset of a convex CCW polygon (DESIGN.md convention).

    Args:
        poly: (n, 2) CCW convex polygon [m].
        offset: inflation distance [m] (robot radius + clearance).

    Returns:
        (m, 2) CCW convex polygon [m].
    """
    if offset <= 0.0:
        return poly.copy()
    buf = Polygon(poly).buffer(offset, join_style="mitre", mitre_limit=MITRE_LIMIT)
    ring = np.asarray(orient(buf, sign=1.0).exterior.coords)[:-1]
    return _drop_collinear(ring)


def _drop_collinear(ring: np.ndarray) -> np.ndarray:
    prev = np.roll(ring, 1, axis=0)
    nxt = np.roll(ring, -1, axis=0)
    turn = cross2(ring - prev, nxt - ring)
    keep = turn > 1e-12 * np.maximum(
        np.linalg.norm(ring - prev, axis=1) * np.linalg.norm(nxt - ring, axis=1), 1e-300
    )
    return np.ascontiguousarray(ring[keep])


@dataclass(frozen=True)
class ConvexPieces:
    """Padded arrays of convex polygons for vectorised tests.

    Attributes:
        vertices: (K, m, 2) CCW vertices, padded by repeating the last vertex [m].
        counts: (K,) number of real vertices.
        normals: (K, m, 2) outward unit edge normals (padding edges repeat a real one).
        offsets: (K, m) so that ``normals . x <= offsets`` inside the polygon.
    """

    vertices: np.ndarray
    counts: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray

    @staticmethod
    def from_polygons(polys: Sequence[np.ndarray]) -> ConvexPieces:
        """Pack CCW convex polygons."""
        k = len(polys)
        m = max((len(p) for p in polys), default=3)
        verts = np.zeros((k, m, 2))
        normals = np.zeros((k, m, 2))
        offsets = np.zeros((k, m))
        counts = np.zeros(k, dtype=int)
        for i, p in enumerate(polys):
            n = len(p)
            counts[i] = n
            verts[i, :n] = p
            verts[i, n:] = p[-1]
            edge = np.roll(p, -1, axis=0) - p
            nrm = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            normals[i, :n] = nrm
            normals[i, n:] = nrm[-1]
            offsets[i, :n] = np.einsum("ij,ij->i", nrm, p)
            offsets[i, n:] = offsets[i, n - 1]
        return ConvexPieces(verts, counts, normals, offsets)

    def __len__(self) -> int:
        return len(self.counts)

    def signed_distance_bound(self, points: np.ndarray) -> np.ndarray:
        """Max over edges of ``n . x - b`` for every point and piece.

        Positive outside (a lower bound of the distance), negative inside
        (exactly minus the distance to the boundary).

        Args:
            points: (P, 2) [m].

        Returns:
            (P, K) [m].
        """
        if len(self) == 0:
            return np.zeros((len(points), 0))
        vals = np.einsum("kmd,pd->pkm", self.normals, points) - self.offsets[None]
        return vals.max(axis=2)


@dataclass(frozen=True)
class ConfigurationSpace:
    """Free space of a disc robot whose inflation is ``radius + clearance``.

    Attributes:
        size: workspace (W, H) [m].
        inflation: offset applied to obstacles and walls [m].
        inflated: inflated convex obstacles, in obstacle order.
    """

    size: tuple[float, float]
    inflation: float
    inflated: tuple[np.ndarray, ...]

    @cached_property
    def pieces(self) -> ConvexPieces:
        """Inflated obstacles packed for vectorised tests."""
        return ConvexPieces.from_polygons(self.inflated)

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """Rectangle (xmin, ymin, xmax, ymax) reachable by the robot centre [m]."""
        w, h = self.size
        m = self.inflation
        return (m, m, w - m, h - m)

    @cached_property
    def union(self) -> MultiPolygon:
        """Union of the inflated obstacles (merged where they overlap)."""
        u = shapely.union_all([Polygon(p) for p in self.inflated]) if self.inflated else Polygon()
        if isinstance(u, Polygon):
            u = MultiPolygon([u]) if not u.is_empty else MultiPolygon()
        return u

    @cached_property
    def merged_groups(self) -> tuple[Polygon, ...]:
        """Parts of the union made of two or more inflated obstacles."""
        if not self.inflated:
            return ()
        parts = list(self.union.geoms)
        tree = shapely.STRtree(parts)
        members = np.zeros(len(parts), dtype=int)
        for p in self.inflated:
            hits = tree.query(Point(p[0]), predicate="intersects")
            members[hits[:1]] += 1
        return tuple(parts[i] for i in np.flatnonzero(members >= 2))

    @cached_property
    def free(self) -> Polygon | MultiPolygon:
        """Closed free space of the robot centre."""
        xmin, ymin, xmax, ymax = self.bounds
        if xmin >= xmax or ymin >= ymax:
            return Polygon()
        return box(xmin, ymin, xmax, ymax).difference(self.union)

    @cached_property
    def _shrunk(self) -> dict[float, Polygon | MultiPolygon]:
        """The free space shrunk by a margin, per margin (filled by :meth:`nearest_free`)."""
        return {}

    def nearest_free(self, point: np.ndarray, margin: float = 0.0) -> np.ndarray | None:
        """The point at least ``margin`` inside the free space nearest to ``point`` [m].

        None when the free space has no point that deep. The shrunk free space is
        built once per margin.
        """
        free = self._shrunk.get(margin)
        if free is None:
            free = self._shrunk[margin] = self.free.buffer(-margin) if margin > 0 else self.free
        if free.is_empty:
            return None
        q = shapely.ops.nearest_points(free, Point(float(point[0]), float(point[1])))[0]
        return np.array([q.x, q.y])

    @cached_property
    def _free_parts(self) -> list[Polygon]:
        parts = list(getattr(self.free, "geoms", [self.free]))
        for part in parts:
            shapely.prepare(part)
        return parts

    def free_part(self, point: np.ndarray) -> int:
        """Index of the connected part of the free space that covers ``point``, else -1.

        Two points are joined by a collision-free path exactly when they are in the
        same part.
        """
        at = Point(float(point[0]), float(point[1]))
        return next((k for k, g in enumerate(self._free_parts) if g.covers(at)), -1)

    @cached_property
    def corners(self) -> np.ndarray:
        """Convex corners of the merged inflated obstacles inside the free rectangle (k, 2) [m].

        These, with the robots' starts and goals, are the vertices of the
        visibility graph: shortest paths bend only there.
        """
        xmin, ymin, xmax, ymax = self.bounds
        out: list[np.ndarray] = []
        for part in self.union.geoms:
            part = orient(part, sign=1.0)
            for ring in (part.exterior, *part.interiors):
                pts = np.asarray(ring.coords)[:-1]
                if len(pts) < 3:
                    continue
                prev = np.roll(pts, 1, axis=0)
                nxt = np.roll(pts, -1, axis=0)
                turn = cross2(pts - prev, nxt - pts)
                scale = np.linalg.norm(pts - prev, axis=1) * np.linalg.norm(nxt - pts, axis=1)
                convex = turn > 1e-12 * np.maximum(scale, 1e-300)
                inside = (
                    (pts[:, 0] >= xmin - EPS)
                    & (pts[:, 0] <= xmax + EPS)
                    & (pts[:, 1] >= ymin - EPS)
                    & (pts[:, 1] <= ymax + EPS)
                )
                out.append(pts[convex & inside])
        if not out:
            return np.zeros((0, 2))
        return np.ascontiguousarray(np.concatenate(out))

    def point_clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of robot centres to the forbidden region (P,) [m].

        Positive in the free space, negative inside an inflated obstacle or
        beyond the shrunk workspace boundary.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        xmin, ymin, xmax, ymax = self.bounds
        wall = np.minimum.reduce(
            [pts[:, 0] - xmin, pts[:, 1] - ymin, xmax - pts[:, 0], ymax - pts[:, 1]]
        )
        if not self.inflated:
            return wall
        u = self.union
        geoms = shapely.points(pts)
        d = shapely.distance(geoms, u)
        inside = shapely.contains(u, geoms)
        obst = np.where(inside, -shapely.distance(geoms, u.boundary), d)
        return np.minimum(wall, obst)

    def obstacle_containing(self, point: np.ndarray) -> int | None:
        """Index of an inflated obstacle whose interior contains ``point``, if any."""
        if not self.inflated:
            return None
        sd = self.pieces.signed_distance_bound(np.asarray(point, dtype=float)[None])[0]
        i = int(np.argmin(sd))
        return i if sd[i] < -EPS else None


def configuration_space(
    size: tuple[float, float], obstacles: Sequence[np.ndarray], inflation: float
) -> ConfigurationSpace:
    """Build the configuration space for an inflation of ``radius + clearance`` [m]."""
    inflated = tuple(inflate_convex(o, inflation) for o in obstacles)
    return ConfigurationSpace(size=size, inflation=float(inflation), inflated=inflated)


def disc_chords(
    a: np.ndarray, u: np.ndarray, length: np.ndarray, centre: np.ndarray, dist: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where segments come within a distance of points, elementwise (broadcasting).

    The points ``a + σ u`` (σ in [0, length], ``u`` a unit vector, or zero for
    a point) within ``dist`` of ``centre``; empty as lo > hi.
    """
    w = centre - a
    along = w[..., 0] * u[..., 0] + w[..., 1] * u[..., 1]
    half2 = dist * dist - (w[..., 0] * w[..., 0] + w[..., 1] * w[..., 1] - along * along)
    half = np.sqrt(np.maximum(half2, 0.0))
    lo = np.maximum(along - half, 0.0)
    hi = np.minimum(along + half, length)
    bad = (half2 <= 0) | (dist <= 0)
    return np.where(bad, np.inf, lo), np.where(bad, -np.inf, hi)


def point_segment_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``c`` to segments ``a``→``b`` (..., 2), elementwise (broadcasting).

    A segment may be a point (a = b).
    """
    ab = b - a
    t = np.clip(
        np.einsum("...d,...d->...", c - a, ab)
        / np.maximum(np.einsum("...d,...d->...", ab, ab), 1e-300),
        0.0,
        1.0,
    )
    r = c - (a + t[..., None] * ab)
    return np.hypot(r[..., 0], r[..., 1])


def segments_near(
    a: np.ndarray, b: np.ndarray, points: np.ndarray, dist: np.ndarray | float
) -> np.ndarray:
    """(P, S) whether segments ``a[s] → b[s]`` (S, 2) pass closer than ``dist`` to points.

    ``dist`` is one distance or one per point (P,); a segment may be a point (a = b).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    d = np.broadcast_to(np.asarray(dist, dtype=float), (len(pts),))
    # bounding boxes first (cheap), the exact test on the pairs they leave
    lo_xy, hi_xy = np.minimum(a, b), np.maximum(a, b)
    cand = (
        (lo_xy[None, :, 0] <= (pts[:, 0] + d)[:, None])
        & (hi_xy[None, :, 0] >= (pts[:, 0] - d)[:, None])
        & (lo_xy[None, :, 1] <= (pts[:, 1] + d)[:, None])
        & (hi_xy[None, :, 1] >= (pts[:, 1] - d)[:, None])
    )
    pi, si = np.nonzero(cand)
    length = np.linalg.norm(b[si] - a[si], axis=1)
    u = (b[si] - a[si]) / np.maximum(length, 1e-300)[:, None]
    lo, hi = disc_chords(a[si], u, length, pts[pi], d[pi])
    out = np.zeros(cand.shape, dtype=bool)
    out[pi, si] = lo <= hi
    return out


def near_path(points: np.ndarray, path: np.ndarray, dist: float | np.ndarray) -> np.ndarray:
    """(n,) whether points (n, 2) are within ``dist`` of a polyline (k, 2).

    ``dist`` is one distance or one per point (n,); a polyline of one point is that point.
    """
    a, b = (path, path) if len(path) == 1 else (path[:-1], path[1:])
    return segments_near(a, b, points, dist).any(axis=1)
