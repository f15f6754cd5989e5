"""The tether pass (in range of a tether robot) and the line-of-sight pass."""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.kernels.columns import INF, Profiles, Segments, Tables
from planner.kernels.grouping import _merge_sort
from planner.kernels.pairs import _cut_pieces, _edge_pairs, _longest, _rows
from planner.kernels.ranges import disc_chord


@njit(cache=True)
def tether_pieces(
    origins: np.ndarray,
    dirs: np.ndarray,
    lengths: np.ndarray,
    prof: Profiles,
    steps: np.ndarray,
    reach: np.ndarray,
    skip: np.ndarray,
    t_from: float,
    segs: Segments,
    tables: Tables,
    horizon: np.ndarray,
    cover: np.ndarray,
    prune: bool,
) -> tuple[
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
]:
    """The pieces of a batch of edges and where tether robots are in range of them.

    Edge e is cut into ``steps[e]`` pieces of equal motion time;
    for every (piece, traffic segment) pair that can be in range (``reach``
    per robot; the pairs :func:`_edge_pairs` leaves, edges with ``skip``
    left out), the segment's arc range within range of *every* point of the
    piece (the lens of its two end discs).

    With a finite ``horizon[e]`` (:func:`batch_forbidden`), the pairs whose
    robot comes within reach of the edge only so late that a departure
    using them is at or after the horizon are left out too: a departure τ
    before it has its piece window [τ + t0, τ + t1] over before that robot
    is near, so whether the window is covered (in range throughout) does not
    depend on them.

    With ``prune``, a piece within range of a robot parked for good (its last
    segment's last point, where it stays from ``cover[1, sg]`` on, in the
    piece's lens) is covered from then on: the ranges of segments that no
    robot enters before then (``cover[0, sg]``, the earliest time on a
    segment) lie within that covered time, and are left out. The union of the
    in-range times of each piece, and so its gaps, stays the same. (Not with
    line of sight, which may hide the parked robot afterwards.) With 41
    tether robots (50 robots, seed 507's r41) this left out about a quarter
    of the ranges (1 225 instead of 1 586 per edge).

    Returns:
        (edge, start and end time, start and end arc of each piece; piece,
        segment, arc lo and hi of each non-empty range, by edge, segment, piece).
    """
    seg_a, seg_dirs, _, seg_len, _, seg_robot, _, _ = segs
    n_edges = len(lengths)
    n_of = np.empty(n_edges, dtype=np.int64)
    for e in range(n_edges):
        n_of[e] = max(int(steps[e]), 1)
    _, start, pe, p_t0, p_t1, p_a0, p_a1 = _cut_pieces(prof, n_of)
    span_l = _longest(lengths) + 1.0
    max_t0 = -INF
    for k in range(len(pe)):
        max_t0 = max(max_t0, p_t0[k])
    t_span = max_t0 + 1.0
    grow = 0.0
    for r in range(len(reach)):
        grow = max(grow, reach[r])
    pairs = _edge_pairs(
        ~skip, reach, origins, dirs, lengths, segs, start, p_t0, p_t1, p_a0, p_a1, span_l,
        t_span, t_from, tables, np.zeros(n_edges), tables[1], horizon, grow,
    )  # fmt: skip
    # per piece, from when a robot parked in its lens covers it (inf: none does)
    covered = np.full(len(pe), INF)
    if prune:
        for q in range(len(pairs)):
            e, sg, k0, k1 = pairs[q, 0], pairs[q, 1], pairs[q, 2], pairs[q, 3]
            park = cover[1, sg]
            if park == INF:
                continue  # not a robot's last segment
            ox, oy, ux, uy = origins[e, 0], origins[e, 1], dirs[e, 0], dirs[e, 1]
            d = reach[seg_robot[sg]]
            ax, ay, sx, sy, sl = (
                seg_a[sg, 0], seg_a[sg, 1], seg_dirs[sg, 0], seg_dirs[sg, 1], seg_len[sg]
            )  # fmt: skip
            for k in range(k0, k1):
                if park >= covered[k]:
                    continue
                lo0, hi0 = disc_chord(ax, ay, sx, sy, sl, ox + p_a0[k] * ux, oy + p_a0[k] * uy, d)
                lo1, hi1 = disc_chord(ax, ay, sx, sy, sl, ox + p_a1[k] * ux, oy + p_a1[k] * uy, d)
                if max(lo0, lo1) <= min(hi0, hi1) and min(hi0, hi1) >= sl:
                    covered[k] = park  # its range reaches the last point: in range for good
    # room for a range per piece of every pair: arrays that grew in the loop below cost
    # reference counts on every piece (the pass took 3.4x as long at 41 tether robots)
    out_k = np.empty(_rows(pairs), dtype=np.int64)
    out_s = np.empty(len(out_k), dtype=np.int64)
    out = np.empty((len(out_k), 2))
    m = 0
    for q in range(len(pairs)):
        e, sg, k0, k1 = pairs[q, 0], pairs[q, 1], pairs[q, 2], pairs[q, 3]
        ox, oy, ux, uy = origins[e, 0], origins[e, 1], dirs[e, 0], dirs[e, 1]
        r = seg_robot[sg]
        d = reach[r]
        ax, ay, sx, sy, sl = (
            seg_a[sg, 0],
            seg_a[sg, 1],
            seg_dirs[sg, 0],
            seg_dirs[sg, 1],
            seg_len[sg],
        )
        enter = cover[0, sg]
        lo1, hi1, known = INF, -INF, False  # the chord at the end of piece k - 1
        for k in range(k0, k1):
            if enter > covered[k]:
                known = False
                continue  # within the time a parked robot covers the piece
            if known:  # pieces share their ends (:func:`_cut_pieces`): the same chord
                lo0, hi0 = lo1, hi1
            else:
                lo0, hi0 = disc_chord(ax, ay, sx, sy, sl, ox + p_a0[k] * ux, oy + p_a0[k] * uy, d)
            lo1, hi1 = disc_chord(ax, ay, sx, sy, sl, ox + p_a1[k] * ux, oy + p_a1[k] * uy, d)
            known = True
            lo = max(lo0, lo1)
            hi = min(hi0, hi1)
            if not lo <= hi:
                continue
            out_k[m] = k
            out_s[m] = sg
            out[m, 0] = lo
            out[m, 1] = hi
            m += 1
    return pe, p_t0, p_t1, p_a0, p_a1, out_k[:m], out_s[:m], out[:m, 0].copy(), out[:m, 1].copy()


@njit(cache=True)
def _point_segment_distance2(
    cx: float, cy: float, ax: float, ay: float, bx: float, by: float
) -> float:
    """The square of :func:`planner.geometry.point_segment_distance`, one point and segment.

    Squared, without ``math.hypot`` (a libm call that took a fifth of a
    line-of-sight search): it only decides whether an obstacle's enclosing
    disc can meet a triangle, and one whose disc passes within rounding of
    the triangle's 1e-9 margin casts no shadow on it either way.
    """
    abx, aby = bx - ax, by - ay
    t = ((cx - ax) * abx + (cy - ay) * aby) / max(abx * abx + aby * aby, 1e-300)
    t = min(max(t, 0.0), 1.0)
    rx, ry = cx - (ax + t * abx), cy - (ay + t * aby)
    return rx * rx + ry * ry


@njit(cache=True)
def _cross2(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


@njit(cache=True)
def _clip_one(lo: float, hi: float, g0: float, g1: float) -> tuple[float, float]:
    """[lo, hi] ∩ {σ : g0 + g1 σ <= 0} (empty as (inf, -inf), which stays empty)."""
    if abs(g1) < 1e-12:
        if g0 > 0:
            return INF, -INF
        return lo, hi
    root = -g0 / g1
    if g1 > 0:
        return lo, min(hi, root)
    return max(lo, root), hi


@njit(cache=True, inline="always")
def _shadow(
    px: float,
    py: float,
    ox: float,
    oy: float,
    ux: float,
    uy: float,
    length: float,
    vertices: np.ndarray,
    count: int,
    normals: np.ndarray,
    o: int,
    cx: float,
    cy: float,
    front: np.ndarray,
) -> tuple[float, float]:
    """Arc interval of the segment origin + σ u, σ ∈ [0, length], hidden from p by obstacle o.

    ``Sight``'s arrays (all obstacles: no view per call); empty where lo > hi;
    all of the segment when p is inside. The shadow is the intersection of the
    half-planes behind the edges facing p and of the two half-planes bounded by
    the tangent lines from p (``front`` is scratch).
    """
    lo, hi = -INF, INF
    any_front = False
    for m in range(count):
        nx, ny = normals[o, m, 0], normals[o, m, 1]
        vx, vy = vertices[o, m, 0], vertices[o, m, 1]
        front[m] = (px - vx) * nx + (py - vy) * ny > 1e-12
        if front[m]:  # behind the edge: (x - v)·n <= 0
            any_front = True
            lo, hi = _clip_one(lo, hi, (ox - vx) * nx + (oy - vy) * ny, ux * nx + uy * ny)
    if not any_front:
        return 0.0, length
    for m in range(count):
        prev = m - 1 if m > 0 else count - 1
        if front[m] == front[prev]:
            continue
        rx, ry = vertices[o, m, 0] - px, vertices[o, m, 1] - py
        sgn = 1.0 if _cross2(rx, ry, cx - px, cy - py) >= 0 else -1.0
        # on the obstacle's side of the tangent line p→v
        lo, hi = _clip_one(
            lo, hi, -sgn * _cross2(rx, ry, ox - px, oy - py), -sgn * _cross2(rx, ry, ux, uy)
        )
    return max(lo, 0.0), min(hi, length)


@njit(cache=True)
def sight_pieces(
    p: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    seg_len: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    vertices: np.ndarray,
    count: np.ndarray,
    normals: np.ndarray,
    centroid: np.ndarray,
    box: np.ndarray,
    radius: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The parts of arc ranges [lo, hi] on segments a + σ u seen from points p.

    One row per query: the obstacles that may meet the triangle of sightlines
    (p, x(lo), x(hi)) (boxes, then each obstacle's enclosing disc), the arc
    interval each hides (:func:`_shadow`), and what they leave of [lo, hi]: the
    uncovered parts of positive length, or for a one-point range (hi - lo ≤ 1e-12,
    a robot standing) the point unless a shadow covers it.

    Returns:
        (input row of each piece, piece lo, piece hi), rows ascending and each row's
        pieces in arc order.
    """
    n = len(p)
    n_obs = len(count)
    cap = n * (n_obs + 1)
    out_i = np.empty(cap, dtype=np.int64)
    out_lo = np.empty(cap)
    out_hi = np.empty(cap)
    front = np.empty(vertices.shape[1], dtype=np.bool_)
    s_lo = np.empty(n_obs)
    s_hi = np.empty(n_obs)
    m = 0
    for r in range(n):
        px, py = p[r, 0], p[r, 1]
        ax, ay, ux, uy = a[r, 0], a[r, 1], u[r, 0], u[r, 1]
        l0, l1 = lo[r], hi[r]
        bx, by = ax + l0 * ux, ay + l0 * uy
        dx, dy = ax + l1 * ux, ay + l1 * uy
        xlo, ylo = min(min(bx, dx), px), min(min(by, dy), py)
        xhi, yhi = max(max(bx, dx), px), max(max(by, dy), py)
        k = 0
        for o in range(n_obs):
            if not (
                xlo <= box[o, 2] and xhi >= box[o, 0] and ylo <= box[o, 3] and yhi >= box[o, 1]
            ):
                continue
            cx, cy = centroid[o, 0], centroid[o, 1]
            dist2 = min(
                min(
                    _point_segment_distance2(cx, cy, px, py, bx, by),
                    _point_segment_distance2(cx, cy, bx, by, dx, dy),
                ),
                _point_segment_distance2(cx, cy, dx, dy, px, py),
            )
            s1 = _cross2(bx - px, by - py, cx - px, cy - py)
            s2 = _cross2(dx - bx, dy - by, cx - bx, cy - by)
            s3 = _cross2(px - dx, py - dy, cx - dx, cy - dy)
            inside = (s1 >= 0 and s2 >= 0 and s3 >= 0) or (s1 <= 0 and s2 <= 0 and s3 <= 0)
            if not (inside or dist2 <= (radius[o] + 1e-9) ** 2):
                continue
            h0, h1 = _shadow(
                px, py, ax, ay, ux, uy, seg_len[r], vertices, count[o], normals, o, cx, cy,
                front,
            )  # fmt: skip
            if h1 >= h0:
                s_lo[k] = h0
                s_hi[k] = h1
                k += 1
        if l1 - l0 <= 1e-12:  # a point: seen unless a shadow covers it
            seen = True
            for j in range(k):
                if s_lo[j] <= l0 and l0 <= s_hi[j]:
                    seen = False
            if seen:
                out_i[m] = r
                out_lo[m] = l0
                out_hi[m] = l1
                m += 1
            continue
        order = np.arange(k)
        _merge_sort(order, 0, k, s_lo)  # stable: ties in row order
        run = l0
        for j in order:
            end = min(s_lo[j], l1)
            if end > run:
                out_i[m] = r
                out_lo[m] = run
                out_hi[m] = end
                m += 1
            run = max(run, s_hi[j])
        if l1 > run:
            out_i[m] = r
            out_lo[m] = run
            out_hi[m] = l1
            m += 1
    return out_i[:m], out_lo[:m], out_hi[:m]
