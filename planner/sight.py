"""Line of sight between robots among convex obstacles (``communication.line_of_sight``).

A link i–j exists only if the segment between the two centres crosses no
obstacle's interior (DESIGN.md). Two tools:

* :func:`links_blocked`: which links of stacked configurations are blocked
  (separating-axis test of every centre–centre segment against every
  obstacle, vectorised), for λ₂ of plans and for the checker;
* :func:`link_clearance`: how far each link passes from the obstacles (the
  checker's step-by-step certification of links at rest or slow, whose end
  points move by micrometres between samples);
* :class:`Sight`: the obstacles as padded arrays for the planner's tether,
  which asks for the part of another robot's segment hidden from a point by
  an obstacle (:func:`planner.kernels.sight_pieces`). The *shadow* of a convex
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


def link_clearance(
    positions: np.ndarray, obstacles: Sequence[np.ndarray], upto: float
) -> np.ndarray:
    """(..., N, N) distance from the segment between two robots to the nearest obstacle [m].

    0 where the segment crosses an obstacle's interior or touches one; inf
    where no obstacle comes within ``upto`` of it (the distance is exact below
    ``upto``, and at least ``upto`` where it says more). The distance between a
    segment and a convex polygon that it does not cross is reached at an end
    point of one of them: an end of the segment against the polygon's edges,
    or a vertex against the segment. The diagonal is inf.
    """
    p = np.asarray(positions, dtype=float)
    n = p.shape[-2]
    out = np.full(p.shape[:-1] + (n,), np.inf)
    if not len(obstacles) or n < 2:
        return out
    iu = np.triu_indices(n, 1)
    a, b = p[..., iu[0], :], p[..., iu[1], :]  # (..., P, 2)
    seg_lo, seg_hi = np.minimum(a, b), np.maximum(a, b)
    best = np.full(a.shape[:-1], np.inf)
    blocked = links_blocked(p, obstacles)[..., iu[0], iu[1]]
    for poly in obstacles:
        v = np.asarray(poly, dtype=float)
        lo, hi = v.min(axis=0) - upto, v.max(axis=0) + upto
        near = ~((seg_hi < lo).any(axis=-1) | (seg_lo > hi).any(axis=-1))
        if not near.any():
            continue
        an, bn = a[near], b[near]  # (K, 2)
        w = np.roll(v, -1, axis=0)
        d = np.minimum(
            np.minimum(_point_segment(an[:, None], v[None], w[None]),
                       _point_segment(bn[:, None], v[None], w[None])),
            _point_segment(v[None], an[:, None], bn[:, None]),
        ).min(axis=-1)  # fmt: skip
        best[near] = np.minimum(best[near], d)
    best = np.where(blocked, 0.0, best)
    best = np.where(best < upto, best, np.inf)
    out[..., iu[0], iu[1]] = best
    out[..., iu[1], iu[0]] = best
    return out


def _point_segment(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``x`` to segments ``a``-``b`` (broadcast, (..., 2))."""
    d = b - a
    dd = np.einsum("...i,...i->...", d, d)
    u = np.einsum("...i,...i->...", x - a, d) / np.where(dd > 0, dd, 1.0)
    q = a + np.clip(u, 0.0, 1.0)[..., None] * d
    return np.hypot(x[..., 0] - q[..., 0], x[..., 1] - q[..., 1])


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

    @property
    def arrays(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(vertices, count, normals, centroid, box, radius): as the compiled loops take them."""
        return self.vertices, self.count, self.normals, self.centroid, self.box, self.radius

    def polygons(self) -> list[np.ndarray]:
        """The (inflated) obstacles as (n_i, 2) CCW arrays."""
        return [v[:c] for v, c in zip(self.vertices, self.count.tolist(), strict=True)]
