"""Pieces of a candidate edge's motion, and which traffic segments each may meet."""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.kernels.columns import INF, Profiles, Segments, Tables
from planner.kernels.ranges import _arc_window, capsule_chord


@njit(cache=True, inline="always")
def _profile_eval(
    prof: Profiles,
    span: float,
    w: int,
    t: float,
    order: int,
) -> float:
    """:meth:`planner.timing.ProfileTable.arc` (``order`` 0) or ``speed`` (1) of one row.

    The phase is chosen as the table's search does: the last phase whose start,
    offset by ``span`` per row, is at or before the offset time.
    """
    t0, p0, v0, a0, jerk, duration, length = prof
    tt = min(max(t, 0.0), duration[w])
    base = span * float(w)
    key = tt + base
    k = 0
    for q in range(7):
        if t0[w, q] + base <= key:
            k = q
    d = tt - t0[w, k]
    jk = jerk[w, k]
    if order == 1:
        return max(v0[w, k] + d * (a0[w, k] + d * jk / 2), 0.0)
    s = p0[w, k] + d * (v0[w, k] + d * (a0[w, k] / 2 + d * jk / 6))
    return min(max(s, 0.0), length[w])


@njit(cache=True, inline="always")
def _first_reaching(
    vals: np.ndarray, lo: int, hi: int, base: float, key: float, strict: bool
) -> int:
    """First q in [lo, hi) with base + vals[q] ≥ key (``strict``: >), else hi.

    ``vals`` is non-decreasing there. The offset ``base`` is added as the array
    searches over offset keys did (rounding included).
    """
    while lo < hi:
        mid = (lo + hi) >> 1
        x = base + vals[mid]
        if x > key or (not strict and x == key):
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def _rows(pairs: np.ndarray) -> int:
    """The pieces of all (edge, segment, k0, k1) ``pairs``: at most one output row each."""
    n = 0
    for q in range(len(pairs)):
        n += pairs[q, 3] - pairs[q, 2]
    return n


@njit(cache=True)
def _longest(lengths: np.ndarray) -> float:
    longest = 0.0
    for x in lengths:
        longest = max(longest, x)
    return longest


@njit(cache=True)
def _cut_pieces(
    prof: Profiles,
    n_of: np.ndarray,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Edge e cut into ``n_of[e]`` pieces of equal motion time (instants shared).

    Returns:
        (the profile table's row offset, first piece of each edge (E + 1,), edge
        of each piece, its start and end time, its start and end arc length).
    """
    duration = prof[5]
    n_edges = len(n_of)
    span_t = 1.0
    for e in range(n_edges):
        span_t = max(span_t, duration[e] + 1.0)
    start = np.zeros(n_edges + 1, dtype=np.int64)
    for e in range(n_edges):
        start[e + 1] = start[e] + n_of[e]
    n_pieces = start[n_edges]
    pe = np.empty(n_pieces, dtype=np.int64)
    p_t0 = np.empty(n_pieces)
    p_t1 = np.empty(n_pieces)
    p_a0 = np.empty(n_pieces)
    p_a1 = np.empty(n_pieces)
    for e in range(n_edges):
        h = duration[e] / n_of[e]
        tau = 0.0
        arc = _profile_eval(prof, span_t, e, tau, 0)
        for i in range(n_of[e]):
            k = start[e] + i
            nxt = float(i + 1) * h
            arc_n = _profile_eval(prof, span_t, e, nxt, 0)
            pe[k] = e
            p_t0[k] = tau
            p_t1[k] = nxt
            p_a0[k] = arc
            p_a1[k] = arc_n
            tau, arc = nxt, arc_n
    return span_t, start, pe, p_t0, p_t1, p_a0, p_a1


@njit(cache=True, inline="always")
def _edge_box(
    origins: np.ndarray, dirs: np.ndarray, lengths: np.ndarray, e: int, grow: float
) -> tuple[float, float, float, float]:
    """Bounding box (x lo, x hi, y lo, y hi) of edge e grown by ``grow``."""
    ox, oy, ln = origins[e, 0], origins[e, 1], lengths[e]
    ex, ey = ox + ln * dirs[e, 0], oy + ln * dirs[e, 1]
    return min(ox, ex) - grow, max(ox, ex) + grow, min(oy, ey) - grow, max(oy, ey) + grow


@njit(cache=True)
def _boxes_meet(
    x_min: float, y_min: float, x_max: float, y_max: float, box: tuple[float, float, float, float]
) -> bool:
    """Whether a segment's bounding box (x min, y min, x max, y max) meets ``box``."""
    return x_min <= box[1] and x_max >= box[0] and y_min <= box[3] and y_max >= box[2]


@njit(cache=True)
def _edge_pairs(
    active: np.ndarray,
    reach: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    lengths: np.ndarray,
    segs: Segments,
    start: np.ndarray,
    p_t0: np.ndarray,
    p_t1: np.ndarray,
    p_a0: np.ndarray,
    p_a1: np.ndarray,
    span_l: float,
    t_span: float,
    t_from: float,
    tables: Tables,
    ahead: np.ndarray,
    fronts: np.ndarray,
    horizon: np.ndarray,
    grow: float,
) -> np.ndarray:
    """The (edge, traffic segment) pairs that can come within ``reach`` of each other.

    For each ``active`` edge e and segment sg (``reach`` per robot), the
    pieces k0 .. k1 - 1 of e that sg can come within reach of: those
    overlapping the edge's chord of the segment's capsule (pieces reaching up
    to ``ahead[e]`` further along the edge than they end), less those starting
    (since departure) after the last time the segment's robot is near the
    edge less ``t_from`` (they only matter for earlier departures); none when
    the capsule misses the edge or the segment's bounding box misses the
    edge's grown by ``grow`` (the array form's searches over offset keys
    repeated, rounding included). With a finite ``horizon[e]``, less the
    pieces ending so early that every departure they forbid is at or after
    it: the robot reaches (its braking room with a headway: ``fronts``) the
    edge's neighbourhood at W at the earliest, so a piece ending at t1
    forbids departures from W - t1 on at the earliest.

    One call per batch, its loops written out here: the arrays a compiled
    helper takes are reference-counted at every call, which cost a tenth of a
    search when this was a function called per (edge, segment) pair.

    Returns:
        (edge, segment, k0, k1) of the pairs with pieces (k0 < k1), by edge
        then segment, as (m, 4).
    """
    seg_a, seg_dirs, seg_units, seg_len, seg_s0, seg_robot, seg_box, seg_leave = segs
    t, s, off, first, end = tables
    cap = 64
    out = np.empty((cap, 4), dtype=np.int64)
    m = 0
    for e in range(len(lengths)):
        if not active[e]:
            continue
        ox, oy, ux, uy, ln = origins[e, 0], origins[e, 1], dirs[e, 0], dirs[e, 1], lengths[e]
        box = _edge_box(origins, dirs, lengths, e, grow)
        base_l = float(e) * span_l
        base_t = float(e) * t_span
        e0, e1 = start[e], start[e + 1]
        for sg in range(len(seg_len)):
            if seg_leave[sg] < t_from:
                continue  # left for good before the earliest departure
            if not _boxes_meet(seg_box[sg, 0], seg_box[sg, 1], seg_box[sg, 2], seg_box[sg, 3], box):
                continue
            r = seg_robot[sg]
            d = reach[r]
            lo, hi = capsule_chord(
                ox, oy, ux, uy, ln, seg_a[sg, 0], seg_a[sg, 1], seg_dirs[sg, 0],
                seg_dirs[sg, 1], seg_len[sg], d,
            )  # fmt: skip
            if not lo <= hi:
                continue
            k0 = _first_reaching(p_a1, e0, e1, base_l, base_l + lo - ahead[e], False)
            k1 = _first_reaching(p_a0, k0, e1, base_l, base_l + hi, True)
            if t_from > -INF or horizon[e] < INF:
                n_lo, n_hi = capsule_chord(
                    seg_a[sg, 0], seg_a[sg, 1], seg_units[sg, 0], seg_units[sg, 1],
                    seg_len[sg], ox, oy, ux, uy, ln, d,
                )  # fmt: skip
                last = INF
                near = -INF
                if n_lo <= n_hi:
                    s0 = seg_s0[sg]
                    # the lower end a micrometre early: the pieces' chords lie within
                    # this one up to round-off
                    near, last, _, _ = _arc_window(
                        t, fronts, s, off[r], first[r], end[r], s0 + n_lo - 1e-6,
                        s0 + n_hi, -1, -1,
                    )  # fmt: skip
                if t_from > -INF:
                    cut = min(max(last - t_from, -0.5), t_span - 0.5)
                    k1 = min(k1, _first_reaching(p_t0, e0, e1, base_t, base_t + cut, True))
                if horizon[e] < INF and near > -INF:
                    k0 = _first_reaching(p_t1, k0, max(k0, k1), 0.0, near - horizon[e] - 1e-9, True)
            if k0 >= k1:
                continue
            if m == cap:
                cap *= 2
                grown = np.empty((cap, 4), dtype=np.int64)
                grown[:m] = out[:m]
                out = grown
            out[m, 0], out[m, 1], out[m, 2], out[m, 3] = e, sg, k0, k1
            m += 1
    return out[:m]
