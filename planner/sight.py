"""Line of sight between robots among convex obstacles (``communication.line_of_sight``).

A link i–j exists only if the segment between the two centres crosses no
obstacle's interior (DESIGN.md). Two tools:

* :func:`links_blocked`: which links of stacked configurations are blocked
  (separating-axis test of every centre–centre segment against every
  obstacle, vectorised), for λ₂ of plans and for the checker;
* :class:`Sight`: for the planner's tether, the part of another robot's
  segment hidden from a point by an obstacle. The *shadow* of a convex
  obstacle C seen from p, {x : segment p→x meets C}, is convex (it is the
  union of t (C − p) + p over t ≥ 1), and it is the intersection of the
  half-planes behind C's edges that face p and of the two half-planes bounded
  by the tangent lines from p; so its trace on a line is one interval, found
  by clipping. Obstacles are inflated by a margin so that a link clear from
  the sampled positions is clear from every position within the margin of
  them (the segment between two perturbed end points stays within the larger
  perturbation of the original one).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from planner.geometry import point_segment_distance


def links_blocked(positions: np.ndarray, obstacles: Sequence[np.ndarray]) -> np.ndarray:
    """(..., N, N) True where the segment between two robots crosses an obstacle interior.

    Touching an obstacle's boundary does not block. The diagonal is False.
    """
    p = np.asarray(positions, dtype=float)
    n = p.shape[-2]
    out = np.zeros(p.shape[:-1] + (n,), dtype=bool)
    if not len(obstacles) or n < 2:
        return out
    iu = np.triu_indices(n, 1)
    a, b = p[..., iu[0], :], p[..., iu[1], :]  # (..., P, 2)
    hit = np.zeros(a.shape[:-1], dtype=bool)
    for poly in obstacles:
        v = np.asarray(poly, dtype=float)
        lo, hi = v.min(axis=0), v.max(axis=0)
        near = ~((np.maximum(a, b) <= lo).any(axis=-1) | (np.minimum(a, b) >= hi).any(axis=-1))
        if not near.any():
            continue
        e = np.roll(v, -1, axis=0) - v
        e = e[np.hypot(e[:, 0], e[:, 1]) > 0]  # repeated vertices give no axis
        axes = np.stack([e[:, 1], -e[:, 0]], axis=1)  # edge normals
        # separating axes: the polygon's edge normals and the segment's normal
        pa, pb = a @ axes.T, b @ axes.T  # (..., P, E)
        pv = v @ axes.T  # (V, E)
        sep = (np.maximum(pa, pb) <= pv.min(axis=0) + 1e-12) | (
            np.minimum(pa, pb) >= pv.max(axis=0) - 1e-12
        )
        d = b - a
        nrm = np.stack([d[..., 1], -d[..., 0]], axis=-1)  # (..., P, 2)
        on_seg = np.einsum("...d,...d->...", a, nrm)
        pv_s = np.einsum("vd,...pd->...pv", v, nrm)
        sep_s = (pv_s.min(axis=-1) >= on_seg - 1e-12) | (pv_s.max(axis=-1) <= on_seg + 1e-12)
        hit |= near & ~(sep.any(axis=-1) | sep_s)
    out[..., iu[0], iu[1]] = hit
    out[..., iu[1], iu[0]] = hit
    return out


@dataclass(frozen=True)
class Sight:
    """Convex obstacles, inflated and padded to one vertex count, for shadow queries.

    Attributes:
        vertices: (O, M, 2) CCW vertices, the last one repeated as padding.
        count: (O,) vertex count.
        normals: (O, M, 2) outward edge normals (edge k from vertex k to k+1).
        centroid: (O, 2) vertex means (inside each obstacle).
        box: (O, 4) bounding boxes (xmin, ymin, xmax, ymax).
        radius: (O,) radius of the disc about ``centroid`` that holds each obstacle.
        margin: how far the obstacles were grown [m].
    """

    vertices: np.ndarray
    count: np.ndarray
    normals: np.ndarray
    centroid: np.ndarray
    box: np.ndarray
    radius: np.ndarray
    margin: float = 0.0

    @staticmethod
    def build(obstacles: Sequence[np.ndarray], margin: float = 0.0) -> Sight:
        """Obstacles inflated by ``margin`` (mitred, so still convex)."""
        polys = []
        for o in obstacles:
            poly = Polygon(o)
            if margin > 0:
                poly = poly.buffer(margin, join_style="mitre", mitre_limit=2.0)
            poly = shapely.normalize(shapely.simplify(poly, 1e-9))
            xy = np.asarray(poly.exterior.coords)[:-1]
            if not bool(shapely.is_ccw(poly.exterior)):
                xy = xy[::-1]
            polys.append(xy)
        o_n = len(polys)
        m = max((len(p) for p in polys), default=3)
        verts = np.zeros((o_n, m, 2))
        count = np.array([len(p) for p in polys], dtype=int)
        for i, p in enumerate(polys):
            verts[i, : len(p)] = p
            verts[i, len(p) :] = p[-1]
        nxt = np.where(
            np.arange(m)[None] + 1 < count[:, None], np.arange(m)[None] + 1, 0
        )  # (O, M) next vertex, cyclic within each polygon
        e = np.take_along_axis(verts, nxt[..., None].repeat(2, axis=-1), axis=1) - verts
        valid = np.arange(m)[None] < count[:, None]
        normals = np.where(valid[..., None], np.stack([e[..., 1], -e[..., 0]], axis=-1), 0.0)
        cen = np.array([p.mean(axis=0) for p in polys]) if polys else np.zeros((0, 2))
        rad = (
            np.array([np.linalg.norm(p - c, axis=1).max() for p, c in zip(polys, cen, strict=True)])
            if polys
            else np.zeros(0)
        )
        box = (
            np.array([[*p.min(axis=0), *p.max(axis=0)] for p in polys])
            if polys
            else np.zeros((0, 4))
        )
        return Sight(verts, count, normals, cen, box, rad, float(margin))

    def __len__(self) -> int:
        return len(self.count)

    def polygons(self) -> list[np.ndarray]:
        """The (inflated) obstacles as (n_i, 2) CCW arrays."""
        return [v[:c] for v, c in zip(self.vertices, self.count.tolist(), strict=True)]

    def near(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(query, obstacle) index pairs whose boxes overlap the query boxes [lo, hi] (Q, 2)."""
        if not len(self):
            z = np.zeros(0, dtype=int)
            return z, z
        ov = (
            (lo[:, None, 0] <= self.box[None, :, 2])
            & (hi[:, None, 0] >= self.box[None, :, 0])
            & (lo[:, None, 1] <= self.box[None, :, 3])
            & (hi[:, None, 1] >= self.box[None, :, 1])
        )
        qi, oi = np.nonzero(ov)
        return qi, oi

    def near_triangles(
        self, p: np.ndarray, x0: np.ndarray, x1: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(query, obstacle) pairs where an obstacle may meet the triangle (p, x0, x1).

        The sightlines from p to the segment x0→x1 fill that triangle, so only
        obstacles meeting it can hide part of the segment. Boxes first, then
        each obstacle's enclosing disc against the triangle (conservative).
        """
        lo = np.minimum(np.minimum(x0, x1), p)
        hi = np.maximum(np.maximum(x0, x1), p)
        qi, oi = self.near(lo, hi)
        if len(qi) == 0:
            return qi, oi
        c, rho = self.centroid[oi], self.radius[oi]
        a, b, d = p[qi], x0[qi], x1[qi]
        dist = np.minimum(
            np.minimum(point_segment_distance(c, a, b), point_segment_distance(c, b, d)),
            point_segment_distance(c, d, a),
        )
        s1, s2, s3 = _cross(b - a, c - a), _cross(d - b, c - b), _cross(a - d, c - d)
        inside = ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))
        keep = inside | (dist <= rho + 1e-9)
        return qi[keep], oi[keep]

    def shadow(
        self,
        p: np.ndarray,
        origin: np.ndarray,
        direction: np.ndarray,
        length: np.ndarray,
        obstacle: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Part of segments hidden from points by obstacles, one query per row.

        Args:
            p: (T, 2) viewpoints [m].
            origin: (T, 2) segment starts [m].
            direction: (T, 2) unit directions (zero for a point).
            length: (T,) segment lengths [m].
            obstacle: (T,) obstacle index.

        Returns:
            (lo, hi) arc-length interval on each segment hidden from p by that
            obstacle (empty where lo > hi; everything if p is inside it).
        """
        v = self.vertices[obstacle]  # (T, M, 2)
        nrm = self.normals[obstacle]
        m = v.shape[1]
        valid = np.arange(m)[None] < self.count[obstacle][:, None]
        # front edges: p strictly outside their line
        front = valid & (np.einsum("tmd,tmd->tm", p[:, None] - v, nrm) > 1e-12)
        # the shadow, as constraints g0 + g1 σ <= 0 on x(σ) = origin + σ direction
        w = origin[:, None] - v
        g0 = np.einsum("tmd,tmd->tm", w, nrm)  # behind each front edge: (x - v)·n <= 0
        g1 = np.einsum("td,tmd->tm", direction, nrm)
        lo = np.full(len(p), -np.inf)
        hi = np.full(len(p), np.inf)
        lo, hi = _clip(lo, hi, g0, g1, front)
        # tangent vertices: where the front chain starts or ends
        prev = np.where(np.arange(m)[None] > 0, np.arange(m)[None] - 1, 0)
        prev = np.where(np.arange(m)[None] == 0, self.count[obstacle][:, None] - 1, prev)
        front_prev = np.take_along_axis(front, prev, axis=1)
        tangent = valid & (front != front_prev)
        r = v - p[:, None]  # from p to each vertex
        side_c = _cross(r, (self.centroid[obstacle] - p)[:, None])  # the obstacle's side
        sgn = np.where(side_c >= 0, 1.0, -1.0)
        # x on the obstacle's side of the line p→v: sgn * cross(r, x - p) >= 0
        h0 = -sgn * _cross(r, (origin - p)[:, None])
        h1 = -sgn * _cross(r, direction[:, None])
        lo, hi = _clip(lo, hi, h0, h1, tangent)
        inside = ~front.any(axis=1)
        lo = np.where(inside, -np.inf, lo)
        hi = np.where(inside, np.inf, hi)
        return np.maximum(lo, 0.0), np.minimum(hi, length)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _clip(
    lo: np.ndarray, hi: np.ndarray, g0: np.ndarray, g1: np.ndarray, active: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Intersect [lo, hi] with {σ : g0 + g1 σ <= 0} for every active constraint (T, M)."""
    flat = np.abs(g1) < 1e-12
    root = -g0 / np.where(flat, 1.0, g1)
    up = active & ~flat & (g1 > 0)  # σ <= root
    down = active & ~flat & (g1 < 0)  # σ >= root
    never = active & flat & (g0 > 0)
    hi = np.minimum(hi, np.where(up, root, np.inf).min(axis=1))
    lo = np.maximum(lo, np.where(down, root, -np.inf).max(axis=1))
    empty = never.any(axis=1)
    return np.where(empty, np.inf, lo), np.where(empty, -np.inf, hi)
