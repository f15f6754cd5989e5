"""The separation pass: departure times at which an edge comes too close to traffic."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.kernels.columns import INF, Profiles, Segments, Tables
from planner.kernels.pairs import (
    _cut_pieces,
    _edge_pairs,
    _first_reaching,
    _longest,
    _profile_eval,
    _rows,
)
from planner.kernels.ranges import _arc_window, capsule_chord, disc_chord


@njit(cache=True)
def separation_forbidden(
    origins: np.ndarray,
    dirs: np.ndarray,
    lengths: np.ndarray,
    prof: Profiles,
    block_time: float,
    sep: np.ndarray,
    parked_at: np.ndarray,
    parked_from: np.ndarray,
    t_from: float,
    headway: float,
    segs: Segments,
    tables: Tables,
    fronts: np.ndarray,
    horizon: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Departures of a batch of edges that bring the robot too close to someone.

    Each edge is cut into pieces of ``block_time`` of motion; while on a piece
    the robot is somewhere on it, so a traffic robot closer than the separation
    to the robot is closer to the piece: its occupancy of the piece's capsule,
    shifted by the piece's time window, bounds the forbidden departures exactly
    (no sampling margin). An edge passing a robot's final position (where it
    stays from its arrival A on) is closed for good from A less the time to
    reach that piece: when that is at or before ``t_from``, it is not evaluated
    further. ``tests/reference.py`` (``separation_forbidden``) has the array
    steps this does in one pass, in the same order of operations: pieces of
    ``block_time`` of motion per edge, the edges closed
    for good by parked robots, the (edge, segment) pairs whose capsules meet,
    the pieces within each pair's chord (less those only earlier departures
    could meet), the segment's chord of each piece's capsule, its occupancy
    times from the arc tables, the departures they forbid, and the chains of
    one edge passing one segment merged.

    Returns:
        (edges closed for every departure from ``t_from`` on (E,), edge of
        each interval (n,), forbidden departure intervals (n, 2)).
    """
    seg_a, _, seg_units, seg_len, seg_s0, seg_robot, _, _ = segs
    t, s, off, first, end = tables
    tab_duration = prof[5]
    n_edges = len(lengths)
    n_of = np.empty(n_edges, dtype=np.int64)
    for e in range(n_edges):
        n_of[e] = max(math.ceil(tab_duration[e] / block_time), 1)
    span_t, start, pe, p_t0, p_t1, p_a0, p_a1 = _cut_pieces(prof, n_of)
    n_pieces = len(pe)
    span_l = _longest(lengths) + 1.0
    max_t1 = -INF
    max_t0 = -INF
    for k in range(n_pieces):
        max_t1 = max(max_t1, p_t1[k])
        max_t0 = max(max_t0, p_t0[k])
    t_span = max_t0 + 1.0  # the time offset per edge of the pieces' start-time keys
    # edges robots parked for good close for every departure from t_from on
    closed = np.zeros(n_edges, dtype=np.bool_)
    for r in range(len(sep)):
        if not (parked_from[r] <= t_from + max_t1 and sep[r] > 0):
            continue
        for e in range(n_edges):
            lo, hi = disc_chord(
                origins[e, 0],
                origins[e, 1],
                dirs[e, 0],
                dirs[e, 1],
                lengths[e],
                parked_at[r, 0],
                parked_at[r, 1],
                sep[r],
            )
            if not lo <= hi:
                continue
            at = max(lo, hi - 1e-6)
            key = float(e) * span_l + at
            # the first piece reaching the chord's end, else the edge's last
            k = _first_reaching(p_a1, start[e], start[e + 1], float(e) * span_l, key, False)
            k = min(k, start[e + 1] - 1)
            if parked_from[r] - p_t1[k] <= t_from:
                closed[e] = True
    out_e = np.empty(0, dtype=np.int64)
    out = np.empty((0, 2))
    n_segs = len(seg_len)
    if n_segs == 0:
        return closed, out_e, out
    # the headway's braking distance per piece, at its fastest instant (profiles peak
    # half-way): the piece's capsule reaches that much further along the edge, up to
    # its end (the robot stops there anyway)
    extra = np.zeros(n_pieces)
    most = np.zeros(n_edges)
    if headway > 0:
        for k in range(n_pieces):
            e = pe[k]
            mid = min(max(tab_duration[e] / 2, p_t0[k]), p_t1[k])
            v = _profile_eval(prof, span_t, e, mid, 1)
            extra[k] = headway * v
            most[e] = max(most[e], extra[k])
    grow = 0.0  # the bounding boxes' margin: the largest separation
    for r in range(len(sep)):
        if sep[r] > 0:
            grow = max(grow, sep[r])
    reach = np.empty(len(sep))
    for r in range(len(sep)):
        reach[r] = sep[r] if sep[r] > 0 else 0.0
    active = np.empty(n_edges, dtype=np.bool_)
    for e in range(n_edges):
        active[e] = not (closed[e] or horizon[e] <= t_from)
    pairs = _edge_pairs(
        active, reach, origins, dirs, lengths, segs, start, p_t0, p_t1, p_a0, p_a1, span_l,
        t_span, t_from, tables, most, fronts, horizon, grow,
    )  # fmt: skip
    # room for a row per piece of every pair (arrays grown in the loop would cost
    # reference counts on every piece)
    out_e = np.empty(_rows(pairs), dtype=np.int64)
    out = np.empty((len(out_e), 2))
    m = 0
    for q in range(len(pairs)):
        e, sg, k0, k1 = pairs[q, 0], pairs[q, 1], pairs[q, 2], pairs[q, 3]
        ox, oy, ux, uy = origins[e, 0], origins[e, 1], dirs[e, 0], dirs[e, 1]
        r = seg_robot[sg]
        # each piece's capsule against the segment; chains of overlapping rows merged
        d0 = sep[r]
        h_lo = h_hi = -1
        prev_a = 0.0
        prev_b = 0.0
        chain = False
        for k in range(k0, k1):
            reach_k = min(p_a1[k] + extra[k], lengths[e]) if headway > 0 else p_a1[k]
            cx = ox + p_a0[k] * ux
            cy = oy + p_a0[k] * uy
            s_lo, s_hi = capsule_chord(
                seg_a[sg, 0],
                seg_a[sg, 1],
                seg_units[sg, 0],
                seg_units[sg, 1],
                seg_len[sg],
                cx,
                cy,
                ux,
                uy,
                max(reach_k - p_a0[k], 0.0),
                d0,
            )
            if not s_lo <= s_hi:
                continue
            s0 = seg_s0[sg]
            w_lo, w_hi, h_lo, h_hi = _arc_window(
                t, fronts, s, off[r], first[r], end[r], s0 + s_lo, s0 + s_hi, h_lo, h_hi
            )
            a = w_lo - p_t1[k]
            b = w_hi - p_t0[k]
            if chain and a <= prev_b and prev_a <= b:
                out[m - 1, 0] = min(out[m - 1, 0], a)
                out[m - 1, 1] = max(out[m - 1, 1], b)
            else:
                out_e[m] = e
                out[m, 0] = a
                out[m, 1] = b
                m += 1
            chain = True
            prev_a, prev_b = a, b
    return closed, out_e[:m], out[:m]
