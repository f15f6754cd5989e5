"""Visibility graphs over inflated convex obstacles.

The visibility test is vectorised: for every source point and every convex
inflated obstacle the obstacle's angular shadow (the cone between its two
tangents) and the chord joining the tangent points are computed; a target is
hidden by that obstacle iff its direction lies strictly inside the cone and it
lies beyond the chord. Targets are sorted by angle per source, so only the
targets inside each cone are ever looked at. Segments may touch inflated
boundaries (within :data:`planner.geometry.EPS`) but never cross an interior.
Where inflated obstacles overlap, an exact shapely check against the merged
polygon removes the rare segment that runs along a shared boundary inside the
union.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp
import shapely
from scipy.sparse import csgraph

from planner.geometry import EPS, ConfigurationSpace, ConvexPieces, cross2, segments_near

ANGLE_EPS = 1e-10
_ROW_STRIDE = 8.0  # > 2π: separates rows when sorting angles of many sources at once
#: A start or goal deeper than this inside an inflated obstacle gets no edges [m].
BURIED = 1e-7


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def visibility_matrix(
    sources: np.ndarray,
    targets: np.ndarray,
    pieces: ConvexPieces,
    chunk: int = 128,
    symmetric: bool = False,
) -> np.ndarray:
    """Mutual visibility of points among convex obstacles.

    Args:
        sources: (S, 2) points in the closed free space [m].
        targets: (T, 2) points in the closed free space [m].
        pieces: convex obstacles (already inflated).
        chunk: number of sources processed per vectorised batch.
        symmetric: sources and targets are the same points: each pair is
            tested once, from its lower-index end, and mirrored (half the work).

    Returns:
        (S, T) boolean; True where the open segment source→target crosses no
        obstacle interior. A source strictly inside an obstacle sees nothing.
    """
    sources = np.asarray(sources, dtype=float).reshape(-1, 2)
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    n_s, n_t = len(sources), len(targets)
    visible = np.ones((n_s, n_t), dtype=bool)
    if len(pieces) == 0 or n_t == 0:
        return visible
    verts = pieces.vertices  # (K, m, 2)
    centre = verts.mean(axis=1)  # inside each convex piece, (K, 2)
    for c0 in range(0, n_s, chunk):
        src = sources[c0 : c0 + chunk]
        t0 = c0 if symmetric else 0
        visible[c0 : c0 + chunk, t0:] = ~_blocked_chunk(src, targets[t0:], pieces, verts, centre)
    if symmetric:
        upper = np.triu(visible, 1)
        visible = upper | upper.T
        np.fill_diagonal(visible, True)
    return visible


def _blocked_chunk(
    src: np.ndarray,
    targets: np.ndarray,
    pieces: ConvexPieces,
    verts: np.ndarray,
    centre: np.ndarray,
) -> np.ndarray:
    b, n_t = len(src), len(targets)
    k = len(pieces)
    blocked = np.zeros((b, n_t), dtype=bool)

    # Cone of each piece seen from each source, relative to the direction of its centre.
    d = centre[None] - src[:, None]  # (B, K, 2)
    alpha = np.arctan2(d[..., 1], d[..., 0])  # (B, K)
    u = verts[None] - src[:, None, None]  # (B, K, m, 2)
    phi = np.arctan2(cross2(d[:, :, None], u), np.einsum("bkd,bkmd->bkm", d, u))
    lo_i = phi.argmin(axis=2)
    hi_i = phi.argmax(axis=2)
    lo = np.take_along_axis(phi, lo_i[..., None], axis=2)[..., 0]
    hi = np.take_along_axis(phi, hi_i[..., None], axis=2)[..., 0]
    kk = np.arange(k)[None, :]
    t_lo = verts[kk, lo_i]  # (B, K, 2) tangent points
    t_hi = verts[kk, hi_i]
    chord = t_hi - t_lo  # (B, K, 2)
    chord_len = np.linalg.norm(chord, axis=2)
    s_side = cross2(chord, src[:, None] - t_lo)  # (B, K)

    sd = np.einsum("kmd,bd->bkm", pieces.normals, src) - pieces.offsets[None]
    sd = sd.max(axis=2)  # (B, K): <= 0 inside or on the boundary
    inside = sd < -EPS
    on_boundary = (~inside) & (sd <= EPS)
    if inside.any():
        blocked[inside.any(axis=1)] = True

    # Absolute cone bounds, strictly inside by ANGLE_EPS; split where they wrap.
    a0 = alpha + lo + ANGLE_EPS
    width = (hi - lo) - 2.0 * ANGLE_EPS
    a0 = _wrap(a0)
    a1 = a0 + width
    valid = (width > 0) & ~inside
    rows = np.broadcast_to(np.arange(b)[:, None], (b, k))
    pid = np.broadcast_to(np.arange(k)[None], (b, k))
    q_row = np.concatenate([rows[valid], rows[valid & (a1 > np.pi)]])
    q_pid = np.concatenate([pid[valid], pid[valid & (a1 > np.pi)]])
    # a wrapped cone's second part starts just below -π: a target at -π + δ (straight to
    # the left, δ ~ 1e-16 from rounding) lands on -π itself once its row's offset is added
    # (ulps of 1e-15 and more), and a search from -π ("right") would skip it (replanning
    # fuzz seed 960: the chord across a failed robot's 16-gon between its two corners at
    # the same height was an edge whenever the source's row in the batch rounded so)
    n_wrap = int((valid & (a1 > np.pi)).sum())
    q_lo = np.concatenate([a0[valid], np.full(n_wrap, -np.pi - 0.5 * ANGLE_EPS)])
    # a cone that wraps past π keeps π itself in its first part (targets at exactly π, i.e.
    # straight to the left at the same height, would otherwise fall between the two parts)
    q_hi = np.concatenate(
        [
            np.where(a1[valid] > np.pi, np.pi + 0.5 * ANGLE_EPS, a1[valid]),
            (a1 - 2.0 * np.pi)[valid & (a1 > np.pi)],
        ]
    )

    # Angles of every target seen from every source, sorted per source.
    rel = targets[None] - src[:, None]  # (B, T, 2)
    theta = np.arctan2(rel[..., 1], rel[..., 0])
    theta[theta <= -np.pi] = np.pi  # arctan2(-0.0, x < 0) = -π: one representative of ±π
    same = np.einsum("btd,btd->bt", rel, rel) <= EPS * EPS
    theta[same] = 3.5  # beyond π: never inside a cone, still sorted within its row
    order = np.argsort(theta, axis=1)
    sorted_theta = np.take_along_axis(theta, order, axis=1)
    flat = (sorted_theta + _ROW_STRIDE * np.arange(b)[:, None]).ravel()
    start = np.searchsorted(flat, q_lo + _ROW_STRIDE * q_row, side="right")
    stop = np.searchsorted(flat, q_hi + _ROW_STRIDE * q_row, side="left")
    counts = np.maximum(stop - start, 0)
    total = int(counts.sum())
    if total == 0:
        return blocked
    offs = np.cumsum(counts) - counts
    pos = np.arange(total) - np.repeat(offs - start, counts)
    tri_pid = np.repeat(q_pid, counts)
    tri_row = pos // n_t
    tri_tgt = order.ravel()[pos]
    # Beyond the chord (on the side away from the source), or source on the boundary.
    side = cross2(chord[tri_row, tri_pid], targets[tri_tgt] - t_lo[tri_row, tri_pid])
    s_sign = np.sign(s_side[tri_row, tri_pid])
    hidden = on_boundary[tri_row, tri_pid] | (side * s_sign < -EPS * chord_len[tri_row, tri_pid])
    blocked[tri_row[hidden], tri_tgt[hidden]] = True
    return blocked


def segments_blocked_by_groups(
    a: np.ndarray, b: np.ndarray, groups: tuple[shapely.Polygon, ...]
) -> np.ndarray:
    """Exact test of segments a→b against merged (possibly non-convex) polygons.

    Returns:
        (P,) boolean, True where a segment's interior meets a polygon's interior.
    """
    out = np.zeros(len(a), dtype=bool)
    if not groups or len(a) == 0:
        return out
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    tree = shapely.STRtree(list(groups))
    li, gi = tree.query(lines, predicate="intersects")
    if len(li):
        garr = np.asarray(groups, dtype=object)[gi]
        hit = shapely.relate_pattern(lines[li], garr, "T********")
        out[li[hit]] = True
    return out


VertexKind = Literal["start", "goal", "corner", "extra"]


@dataclass(frozen=True)
class VisibilityGraph:
    """Undirected visibility graph weighted by Euclidean length.

    Attributes:
        cspace: the configuration space it was built in.
        points: (n, 2) vertex positions [m]; special points first, then corners.
        kinds: vertex kind per vertex (``start``, ``goal``, ``corner``, ``extra``).
        labels: per vertex, the robot name for starts/goals, else ``""``.
        adjacency: (n, n) CSR matrix of edge lengths [m] (symmetric).
    """

    cspace: ConfigurationSpace
    points: np.ndarray
    kinds: tuple[VertexKind, ...]
    labels: tuple[str, ...]
    adjacency: sp.csr_matrix = field(repr=False)

    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return len(self.points)

    @property
    def n_edges(self) -> int:
        """Number of undirected edges."""
        return int(self.adjacency.nnz // 2)

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) vertex-index pairs with i < j."""
        coo = sp.triu(self.adjacency, k=1).tocoo()
        return np.stack([coo.row, coo.col], axis=1)

    def edges_near(self, points: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """(P, E) whether each edge of :attr:`edges` passes closer than ``dist[p]`` to point p."""
        e = self.edges
        return segments_near(self.points[e[:, 0]], self.points[e[:, 1]], points, dist)

    def joined(self, a: int, b: int, removed: np.ndarray) -> bool:
        """Whether vertices ``a`` and ``b`` stay connected without the edges ``removed`` (E,)."""
        keep = self.edges[~np.asarray(removed, bool)]
        n = self.n_vertices
        m = sp.coo_matrix((np.ones(len(keep)), (keep[:, 0], keep[:, 1])), shape=(n, n))
        _, label = csgraph.connected_components(m, directed=False)
        return bool(label[a] == label[b])

    def neighbors(self, v: int) -> tuple[np.ndarray, np.ndarray]:
        """Neighbour indices of ``v`` and the edge lengths to them [m]."""
        a = self.adjacency
        lo, hi = a.indptr[v], a.indptr[v + 1]
        return a.indices[lo:hi], a.data[lo:hi]

    def vertex(self, kind: VertexKind, label: str) -> int:
        """Index of the start or goal vertex of robot ``label``."""
        for i, (k, lab) in enumerate(zip(self.kinds, self.labels, strict=True)):
            if k == kind and lab == label:
                return i
        raise KeyError(f"no {kind} vertex for {label!r}")

    def visible_from(self, points: np.ndarray) -> np.ndarray:
        """(P, n) visibility of arbitrary free points to every vertex."""
        vis = visibility_matrix(points, self.points, self.cspace.pieces)
        groups = self.cspace.merged_groups
        if groups:
            pi, vi = np.nonzero(vis)
            bad = segments_blocked_by_groups(np.asarray(points)[pi], self.points[vi], groups)
            vis[pi[bad], vi[bad]] = False
        return vis

    def to_networkx(self) -> Any:
        """The graph as a :class:`networkx.Graph` with ``weight`` and ``pos``."""
        import networkx as nx

        g = nx.Graph()
        for i, p in enumerate(self.points):
            g.add_node(i, pos=(float(p[0]), float(p[1])), kind=self.kinds[i])
        e = self.edges
        w = np.asarray(self.adjacency[e[:, 0], e[:, 1]]).ravel()
        g.add_weighted_edges_from(
            (int(i), int(j), float(x)) for (i, j), x in zip(e, w, strict=True)
        )
        return g


def visibility_graph(
    cspace: ConfigurationSpace,
    special_points: np.ndarray | None = None,
    kinds: tuple[VertexKind, ...] = (),
    labels: tuple[str, ...] = (),
    extra_points: np.ndarray | None = None,
    base: VisibilityGraph | None = None,
) -> VisibilityGraph:
    """Build the visibility graph of a configuration space.

    Vertices are ``special_points`` (starts and goals, in the given order), then
    the convex corners of the merged inflated obstacles, then ``extra_points``.

    Args:
        cspace: configuration space (obstacles inflated by radius + clearance).
        special_points: (k, 2) starts/goals [m]; one inside an inflated obstacle
            (replanning: a failed robot became an obstacle over it) gets no edges.
        kinds: kind of each special point.
        labels: robot name of each special point.
        extra_points: (e, 2) additional free vertices (e.g. detour points) [m].
        base: the graph of the same space and special points without extra
            points: its edges are taken as they are and only the pairs with an
            extra point are tested (each from its lower-index end, as a full
            build does: the same graph, for a fraction of the work).

    Returns:
        The graph; an edge joins every pair of mutually visible vertices.
    """
    special = np.zeros((0, 2)) if special_points is None else np.asarray(special_points, float)
    extra = np.zeros((0, 2)) if extra_points is None else np.asarray(extra_points, float)
    corners = cspace.corners
    pts = np.concatenate([special.reshape(-1, 2), corners, extra.reshape(-1, 2)])
    corner: VertexKind = "corner"
    extra_kind: VertexKind = "extra"
    all_kinds = tuple(kinds) + (corner,) * len(corners) + (extra_kind,) * len(extra)
    all_labels = tuple(labels) + ("",) * (len(corners) + len(extra))
    if len(all_kinds) != len(pts) or len(all_labels) != len(pts):
        raise ValueError("kinds and labels must describe every special point")
    nb = len(pts) - len(extra)
    if base is not None and not (
        base.cspace is cspace and len(base.points) == nb and np.array_equal(base.points, pts[:nb])
    ):
        base = None  # not the graph of these vertices: build in full
    if base is not None:
        # pairs with an extra point only: (base, extra), then extra among themselves
        be = visibility_matrix(pts[:nb], extra, cspace.pieces)
        ee = visibility_matrix(extra, extra, cspace.pieces, symmetric=True)
        bi, bj = np.nonzero(be)
        ei, ej = np.nonzero(np.triu(ee, k=1))
        iu, ju = np.concatenate([bi, nb + ei]), np.concatenate([nb + bj, nb + ej])
    else:
        vis = visibility_matrix(pts, pts, cspace.pieces, symmetric=True)
        iu, ju = np.nonzero(np.triu(vis, k=1))
    if cspace.merged_groups:
        bad = segments_blocked_by_groups(pts[iu], pts[ju], cspace.merged_groups)
        iu, ju = iu[~bad], ju[~bad]
    if len(special):
        # a point inside an obstacle sees "out" through the boundary it never crosses
        buried = np.zeros(len(pts), dtype=bool)
        buried[: len(special)] = cspace.point_clearance(special.reshape(-1, 2)) < -BURIED
        keep = ~(buried[iu] | buried[ju])
        iu, ju = iu[keep], ju[keep]
    w = np.linalg.norm(pts[iu] - pts[ju], axis=1)
    if base is not None:
        old = sp.triu(base.adjacency, k=1).tocoo()
        iu = np.concatenate([old.row, iu])
        ju = np.concatenate([old.col, ju])
        w = np.concatenate([old.data, w])
    n = len(pts)
    adj = sp.csr_matrix(
        (np.concatenate([w, w]), (np.concatenate([iu, ju]), np.concatenate([ju, iu]))),
        shape=(n, n),
    )
    adj.sort_indices()
    return VisibilityGraph(cspace, pts, all_kinds, all_labels, adj)
