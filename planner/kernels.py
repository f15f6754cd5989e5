"""Compiled loops for the conflict queries' hot paths (numba).

The planner's conflict queries pair pieces of candidate edges with the
segments of robots planned before, a few million pairs for a 50-robot team:
:func:`separation_forbidden` and :func:`tether_pieces` do that for a batch of
edges in one pass each; :func:`arc_windows`, :func:`grouped_gaps` and
:func:`grouped_merge` serve the rest of the search. As numpy array
expressions every pair cost dozens of passes over temporary arrays; these
loops do the same arithmetic once per pair, in the same order (no fast-math),
so the results are the same floating-point numbers as those expressions. The
expressions themselves (the planner's code before these loops) are kept in
``tests/reference.py``, checked against dense sampling and compared with
these loops number for number.

Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

INF = math.inf

#: A profile table's columns (t0, p0, v0, a0, jerk, duration, length):
#: :attr:`planner.timing.ProfileTable.columns`.
Profiles = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
#: Traffic segments' columns: :attr:`planner.traffic.Traffic.columns`.
Segments = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]
#: Traffic arc tables (times, shifted arcs, shift, first row, end row per robot).
Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@njit(cache=True)
def _linear_range(f0: float, f1: float, lo: float, hi: float) -> tuple[float, float]:
    """Interval of x where lo ≤ f0 + f1 x ≤ hi (empty as (inf, -inf))."""
    if abs(f1) < 1e-12:
        if f0 >= lo and f0 <= hi:
            return -INF, INF
        return INF, -INF
    inv = 1.0 / f1
    x1 = (lo - f0) * inv
    x2 = (hi - f0) * inv
    return min(x1, x2), max(x1, x2)


@njit(cache=True)
def _disc(d2: float, sc: float, w2: float) -> tuple[float, float]:
    h2 = d2 - (w2 - sc * sc)
    if h2 >= 0:
        h = math.sqrt(h2)
        return sc - h, sc + h
    return INF, -INF


@njit(cache=True)
def capsule_chord(
    ox: float,
    oy: float,
    ex: float,
    ey: float,
    length: float,
    ax: float,
    ay: float,
    ux: float,
    uy: float,
    ln: float,
    dist: float,
) -> tuple[float, float]:
    """Where a line comes within a distance of a segment: its chord of the capsule.

    The points ``(ox, oy) + σ (ex, ey)`` (σ in [0, length], a unit direction)
    within ``dist`` of the segment ``(ax, ay) + x (ux, uy)`` (x in [0, ln], a
    unit direction, or anything when ``ln`` is 0) form one interval of σ (the
    capsule is convex): the hull of the line's chords of the two end discs and
    of the swept rectangle, widened by 1e-9 against round-off; empty as
    lo > hi (also when ``dist`` ≤ 0).
    """
    if not dist > 0:
        return INF, -INF
    wx = ox - ax
    wy = oy - ay
    al0 = wx * ux + wy * uy
    al1 = ex * ux + ey * uy
    ac0 = wx * uy - wy * ux
    ac1 = ex * uy - ey * ux
    c0 = wx * wx + wy * wy
    c1 = wx * ex + wy * ey
    d2 = dist * dist
    lo_a, hi_a = _disc(d2, -c1, c0)
    lo_b, hi_b = _disc(d2, ln * al1 - c1, c0 - 2 * ln * al0 + ln * ln)
    lo = min(lo_a, lo_b)
    hi = max(hi_a, hi_b)
    if ln > 0:
        lo_r, hi_r = _linear_range(al0, al1, 0.0, ln)
        lo_c, hi_c = _linear_range(ac0, ac1, -dist, dist)
        lo_r = max(lo_r, lo_c)
        hi_r = min(hi_r, hi_c)
        if hi_r >= lo_r:
            lo = min(lo, lo_r)
            hi = max(hi, hi_r)
    return max(lo - 1e-9, 0.0), min(hi + 1e-9, length)


@njit(cache=True)
def disc_chord(
    ax: float, ay: float, ux: float, uy: float, length: float, cx: float, cy: float, dist: float
) -> tuple[float, float]:
    """:func:`planner.geometry.disc_chords` of one segment and one disc."""
    wx = cx - ax
    wy = cy - ay
    along = wx * ux + wy * uy
    half2 = dist * dist - (wx * wx + wy * wy - along * along)
    if half2 <= 0 or dist <= 0:
        return INF, -INF
    half = math.sqrt(half2)
    return max(along - half, 0.0), min(along + half, length)


@njit(cache=True)
def point_ranges(
    points: np.ndarray,
    seg_a: np.ndarray,
    seg_dirs: np.ndarray,
    seg_len: np.ndarray,
    seg_box: np.ndarray,
    dist: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where segments come within a distance of points: every (point, segment) pair.

    :func:`planner.geometry.disc_chords` of every point with every segment
    (``dist`` per segment), the non-empty ones in row-major order (by point,
    then segment), as ``np.nonzero`` of the dense table gives them. A pair whose
    point lies outside the segment's bounding box grown by ``dist`` + 1e-9 is
    farther than ``dist`` and is skipped without computing its chord.

    Returns:
        (point index (n,), segment index (n,), arc range lo (n,), hi (n,) [m]).
    """
    cap = 64
    out_p = np.empty(cap, dtype=np.int64)
    out_s = np.empty(cap, dtype=np.int64)
    out_lo = np.empty(cap)
    out_hi = np.empty(cap)
    m = 0
    for p in range(len(points)):
        x, y = points[p, 0], points[p, 1]
        for sg in range(len(seg_len)):
            d = dist[sg]
            grow = d + 1e-9
            if (
                x < seg_box[sg, 0] - grow
                or x > seg_box[sg, 2] + grow
                or y < seg_box[sg, 1] - grow
                or y > seg_box[sg, 3] + grow
            ):
                continue
            lo, hi = disc_chord(
                seg_a[sg, 0], seg_a[sg, 1], seg_dirs[sg, 0], seg_dirs[sg, 1], seg_len[sg], x, y, d
            )
            if not lo <= hi:
                continue
            if m == cap:
                cap *= 2
                out_p = _grown(out_p, cap)
                out_s = _grown(out_s, cap)
                out_lo = _grown(out_lo, cap)
                out_hi = _grown(out_hi, cap)
            out_p[m] = p
            out_s[m] = sg
            out_lo[m] = lo
            out_hi[m] = hi
            m += 1
    return out_p[:m], out_s[:m], out_lo[:m], out_hi[:m]


@njit(cache=True)
def _grown(a: np.ndarray, cap: int) -> np.ndarray:
    """``a`` copied into a longer array of ``cap`` rows."""
    out = np.empty(cap, dtype=a.dtype)
    out[: len(a)] = a
    return out


@njit(cache=True, inline="always")
def _passes(s: np.ndarray, i: int, v: float, right: bool) -> bool:
    return s[i] > v if right else s[i] >= v


@njit(cache=True, inline="always")
def _search(s: np.ndarray, lo: int, hi: int, v: float, right: bool) -> int:
    """First index in [lo, hi) with s[i] ≥ v (``right``: s[i] > v), else hi."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if _passes(s, mid, v, right):
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, inline="always")
def _gallop(s: np.ndarray, lo: int, hi: int, v: float, right: bool, h: int) -> int:
    """:func:`_search` starting from a guess ``h`` in [lo, hi] (steps doubling from it)."""
    if h < lo or h > hi:
        return _search(s, lo, hi, v, right)
    step = 1
    if h < hi and not _passes(s, h, v, right):  # the answer is past h
        a = h + 1
        b = a
        while b < hi and not _passes(s, b, v, right):
            a = b + 1
            b = a + step
            step <<= 1
        return _search(s, a, min(b, hi), v, right)
    b = h  # the answer is at or before h
    probe = h - 1
    while probe >= lo and _passes(s, probe, v, right):
        b = probe
        probe = b - step
        step <<= 1
    return _search(s, max(probe + 1, lo), b, v, right)


@njit(cache=True, inline="always")
def _arc_window(
    t: np.ndarray,
    fronts: np.ndarray,
    s: np.ndarray,
    off: float,
    first: int,
    end: int,
    s_lo: float,
    s_hi: float,
    h_lo: int,
    h_hi: int,
) -> tuple[float, float, int, int]:
    """One robot's times in arc range [s_lo, s_hi] (its rows ``first:end``).

    Searched from the guesses ``h_lo``, ``h_hi`` (-1: none); returns the two
    times and the two search answers (the next query's guesses). The lower
    end is searched in ``fronts`` (``s`` itself for the plain range):
    non-decreasing, ≥ ``s`` row by row, where a robot's braking
    region reaches (:meth:`planner.traffic.Traffic.fronts`): the times from the
    first one at which it reaches ``s_lo`` to the last one at which the robot
    is at or before ``s_hi``.
    """
    h_lo = _gallop(fronts, first, end, s_lo + off - 1e-12, False, h_lo)
    h_hi = _gallop(s, first, end, s_hi + off + 1e-12, True, h_hi)
    t_lo = 0.0 if h_lo - 1 < first else t[h_lo - 1]
    t_hi = INF if h_hi >= end else t[h_hi]
    return t_lo, t_hi, h_lo, h_hi


@njit(cache=True)
def arc_windows(
    t: np.ndarray,
    s: np.ndarray,
    off: np.ndarray,
    first: np.ndarray,
    end: np.ndarray,
    robot: np.ndarray,
    s_lo: np.ndarray,
    s_hi: np.ndarray,
    fronts: np.ndarray,
) -> np.ndarray:
    """:meth:`planner.traffic.Traffic.times_in_arc_range` over concatenated arc tables.

    The lower ends are searched in ``fronts`` (``s`` itself: the plain arc range).

    Each query searches its own robot's rows only (the same answer as a search
    of the whole concatenation: robots' arc ranges are shifted apart), from the
    previous query's answer when it was for the same robot (queries come in
    runs along a segment).
    """
    n = len(robot)
    out = np.empty((n, 2))
    last = -1
    h_lo = h_hi = -1
    for i in range(n):
        r = robot[i]
        if r != last:
            h_lo = h_hi = -1
            last = r
        out[i, 0], out[i, 1], h_lo, h_hi = _arc_window(
            t, fronts, s, off[r], first[r], end[r], s_lo[i], s_hi[i], h_lo, h_hi
        )
    return out


@njit(cache=True)
def _merge_sort(order: np.ndarray, lo: int, hi: int, key: np.ndarray) -> None:
    """Sort ``order[lo:hi]`` by ``key[order]``, stably (bottom-up merge sort)."""
    n = hi - lo
    src = np.empty(n, dtype=np.int64)
    for i in range(n):
        src[i] = order[lo + i]
    dst = np.empty(n, dtype=np.int64)
    width = 1
    while width < n:
        left = 0
        while left < n:
            mid = min(left + width, n)
            right = min(left + 2 * width, n)
            i = left
            j = mid
            for k in range(left, right):
                if i < mid and (j >= right or key[src[i]] <= key[src[j]]):
                    dst[k] = src[i]
                    i += 1
                else:
                    dst[k] = src[j]
                    j += 1
            left += 2 * width
        for k in range(n):
            src[k] = dst[k]
        width *= 2
    for i in range(n):
        order[lo + i] = src[i]


@njit(cache=True)
def _group_order(group: np.ndarray, iv: np.ndarray, n_groups: int) -> np.ndarray:
    """Rows sorted by group, then by start, stably.

    The start is compared as the key ``group * span + (start - lo)`` (clipped to
    the finite values' range, as in :mod:`planner.intervals`' sort key): starts
    that key rounds together keep their input order.
    """
    n = len(group)
    lo = INF
    hi = -INF
    for i in range(n):
        for j in range(2):
            x = iv[i, j]
            if math.isfinite(x):
                lo = min(lo, x)
                hi = max(hi, x)
    if lo > hi:
        lo, hi = -1.0, 1.0
    else:
        lo, hi = lo - 1.0, hi + 1.0
    span = hi - lo + 1.0
    key = np.empty(n)
    for i in range(n):
        key[i] = float(group[i]) * span + (min(max(iv[i, 0], lo), hi) - lo)
    # counting sort by group, then insertion sort by key within each group (small)
    start = np.zeros(n_groups + 1, dtype=np.int64)
    for i in range(n):
        start[group[i] + 1] += 1
    for g in range(n_groups):
        start[g + 1] += start[g]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        g = group[i]
        order[fill[g]] = i
        fill[g] += 1
    for g in range(n_groups):
        if start[g + 1] - start[g] > 32:  # a large group: merge sort (stable)
            _merge_sort(order, start[g], start[g + 1], key)
            continue
        for i in range(start[g] + 1, start[g + 1]):
            row = order[i]
            k = key[row]
            j = i - 1
            while j >= start[g] and key[order[j]] > k:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = row
    return order


@njit(cache=True)
def grouped_gaps(
    group: np.ndarray, iv: np.ndarray, n_groups: int, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`planner.intervals.grouped_gaps` (the same gaps in the same order)."""
    n = len(group)
    order = _group_order(group, iv, n_groups)
    # at most: an inner gap per row, a first and a last per group present, one per empty group
    out_g = np.empty(n + 2 * n_groups, dtype=np.int64)
    out = np.empty((n + 2 * n_groups, 2))
    m = 0
    run = -INF
    prev_g = -1
    for i in range(n):  # inner gaps, in sorted order
        row = order[i]
        g = group[row]
        a = iv[row, 0]
        if g == prev_g:
            if a > run:
                out_g[m] = g
                out[m, 0] = run
                out[m, 1] = a
                m += 1
            run = max(run, iv[row, 1])
        else:
            run = iv[row, 1]
            prev_g = g
    first_min = np.full(n_groups, INF)
    last_run = np.full(n_groups, -INF)
    present = np.zeros(n_groups, dtype=np.bool_)
    for i in range(n):
        row = order[i]
        g = group[row]
        present[g] = True
        first_min[g] = min(first_min[g], iv[row, 0])
        last_run[g] = max(last_run[g], iv[row, 1])
    for g in range(n_groups):  # first gaps
        if present[g]:
            out_g[m] = g
            out[m, 0] = lo
            out[m, 1] = first_min[g]
            m += 1
    for g in range(n_groups):  # last gaps
        if present[g]:
            out_g[m] = g
            out[m, 0] = last_run[g]
            out[m, 1] = hi
            m += 1
    for g in range(n_groups):  # groups without intervals: one whole gap
        if not present[g]:
            out_g[m] = g
            out[m, 0] = lo
            out[m, 1] = hi
            m += 1
    keep = 0
    for i in range(m):
        a = max(out[i, 0], lo)
        b = min(out[i, 1], hi)
        if b > a:
            out_g[keep] = out_g[i]
            out[keep, 0] = a
            out[keep, 1] = b
            keep += 1
    return out_g[:keep], out[:keep]


@njit(cache=True)
def grouped_merge(group: np.ndarray, iv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`planner.intervals.grouped_merge` (the same blocks in the same order)."""
    n_groups = 0
    rows = 0
    for i in range(len(group)):
        if iv[i, 1] >= iv[i, 0]:
            rows += 1
            n_groups = max(n_groups, group[i] + 1)
    g_in = np.empty(rows, dtype=np.int64)
    iv_in = np.empty((rows, 2))
    rows = 0
    for i in range(len(group)):
        if iv[i, 1] >= iv[i, 0]:
            g_in[rows] = group[i]
            iv_in[rows, 0] = iv[i, 0]
            iv_in[rows, 1] = iv[i, 1]
            rows += 1
    order = _group_order(g_in, iv_in, n_groups)
    out_g = np.empty(rows, dtype=np.int64)
    out = np.empty((rows, 2))
    m = -1
    run = -INF
    prev_g = -1
    for i in range(rows):
        row = order[i]
        g = g_in[row]
        a, b = iv_in[row, 0], iv_in[row, 1]
        if g != prev_g or a > run:  # a new block
            m += 1
            out_g[m] = g
            out[m, 0] = a
            out[m, 1] = b
            run = b if g != prev_g else max(run, b)
            prev_g = g
        else:
            out[m, 0] = min(out[m, 0], a)
            out[m, 1] = max(out[m, 1], b)
            run = max(run, b)
    return out_g[: m + 1], out[: m + 1]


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
    cap = 64
    out_e = np.empty(cap, dtype=np.int64)
    out = np.empty((cap, 2))
    m = 0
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
                if m == cap:
                    cap *= 2
                    grown_e = np.empty(cap, dtype=np.int64)
                    grown = np.empty((cap, 2))
                    grown_e[:m] = out_e[:m]
                    grown[:m] = out[:m]
                    out_e, out = grown_e, grown
                out_e[m] = e
                out[m, 0] = a
                out[m, 1] = b
                m += 1
            chain = True
            prev_a, prev_b = a, b
    return closed, out_e[:m], out[:m]


@njit(cache=True)
def edge_batch(
    valid_from: np.ndarray,
    t_from: float,
    pos: int,
    durations: np.ndarray,
    time_to_go: np.ndarray,
    nbr: np.ndarray,
    batch: int,
) -> np.ndarray:
    """The edges out of a vertex that one evaluation from ``t_from`` takes, marked as done.

    The edges whose forbidden departures are not exact from ``t_from`` on
    (``valid_from`` > ``t_from``); more than ``batch`` of them: edge ``pos`` and
    those with the least time via them to the goal (a stable sort, ties in
    neighbour order). Their ``valid_from`` becomes ``t_from``, in place.

    Returns:
        (E,) positions of the edges in the vertex's neighbour order, ascending
        unless cut to the batch (then in the order of the sort).
    """
    idx = np.flatnonzero(valid_from > t_from)
    if len(idx) > batch:
        key = np.empty(len(idx))
        for i in range(len(idx)):
            key[i] = -INF if idx[i] == pos else durations[idx[i]] + time_to_go[nbr[idx[i]]]
        # the first ``batch`` of a stable sort by key (ties in neighbour order)
        order = np.arange(len(idx))
        _merge_sort(order, 0, len(idx), key)
        idx = idx[order[:batch]]
    for i in idx:
        valid_from[i] = t_from
    return idx


@njit(cache=True)
def _batch_edges(
    points: np.ndarray,
    u: int,
    nbr: np.ndarray,
    lens: np.ndarray,
    idx: np.ndarray,
    row: Profiles,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, Profiles]:
    """The edges from vertex ``u`` to ``nbr[idx]``, as the search's array expressions built them.

    Returns:
        (origins, unit directions, lengths, profiles: rows ``idx`` of ``row``).
    """
    n_e = len(idx)
    origins = np.empty((n_e, 2))
    dirs = np.empty((n_e, 2))
    lengths = np.empty(n_e)
    for k in range(n_e):
        w = nbr[idx[k]]
        ln = lens[idx[k]]
        origins[k, 0] = points[u, 0]
        origins[k, 1] = points[u, 1]
        lengths[k] = ln
        dirs[k, 0] = (points[w, 0] - points[u, 0]) / max(ln, 1e-300)
        dirs[k, 1] = (points[w, 1] - points[u, 1]) / max(ln, 1e-300)
    prof = (
        row[0][idx], row[1][idx], row[2][idx], row[3][idx], row[4][idx], row[5][idx], row[6][idx]
    )  # fmt: skip
    return origins, dirs, lengths, prof


@njit(cache=True)
def _merged_per_edge(
    g: np.ndarray, forb: np.ndarray, closed: np.ndarray, horizon: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Intervals ``forb`` of edges ``g`` with the edges' own rows, merged per edge.

    Every time for the ``closed`` edges, and [``horizon``, inf] for the others
    (nothing for an infinite horizon).

    Returns:
        (E + 1,) where each edge's rows start, merged intervals (n, 2).
    """
    n_e = len(closed)
    n_own = 0
    for k in range(n_e):
        if closed[k] or horizon[k] < INF:
            n_own += 1
    g_all = np.empty(len(g) + n_own, dtype=np.int64)
    iv_all = np.empty((len(g) + n_own, 2))
    g_all[: len(g)] = g
    iv_all[: len(g)] = forb
    m = len(g)
    for k in range(n_e):
        if closed[k] or horizon[k] < INF:
            g_all[m] = k
            iv_all[m, 0] = -INF if closed[k] else horizon[k]
            iv_all[m, 1] = INF
            m += 1
    out_g, out = grouped_merge(g_all, iv_all)
    return group_cuts(out_g, n_e), out


@njit(cache=True)
def batch_forbidden(
    edges: tuple[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray, Profiles],
    separation: tuple[
        float, np.ndarray, np.ndarray, np.ndarray, float, float, Segments, Tables, np.ndarray
    ],
    separate: bool,
    tethered: bool,
    speed: float,
    piece: float,
    reach: np.ndarray,
    tether_segs: Segments,
    sight: bool,
    sight_obstacles: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    before: float,
    time_to_go: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Forbidden departures of the edges ``idx`` out of ``u``: separation and tether.

    ``tests/reference.py`` (``batch_forbidden``) has the same step by step.

    The ``edges`` (points, u, nbr, lens, idx, row): from vertex ``u`` of
    ``points`` to ``nbr[idx]`` (lengths ``lens[idx]``, profiles the rows
    ``idx`` of ``row``), built as the search built them (:func:`_batch_edges`);
    the separation (when ``separate``) as :func:`separation_forbidden` computes
    it with the arguments ``separation`` (its arguments after the edges'
    profiles), an edge closed for good
    forbidden at every departure; with ``tethered``, the tether as
    ``tests/reference.py`` (``tether_forbidden``) computes it:
    edges not closed for good cut into pieces of at most ``piece`` of motion
    at ``speed`` (the robot's fastest), the in-range arc ranges of
    ``tether_segs`` (:func:`tether_pieces`), with ``sight`` what the
    obstacles (``sight_obstacles``: a :class:`planner.sight.Sight`'s arrays)
    leave of them seen from each piece's middle (:func:`sight_pieces`), their
    times (the arc tables), and the departures whose piece windows leave
    them; everything merged per edge. The same numbers as those steps one by one
    when ``before`` is inf.

    With a finite ``before`` (the search's bound), a departure at τ along edge
    k (motion time d, to a vertex with ``time_to_go`` h) cannot lead to a plan:
    every state it reaches has a key of τ + d + h or more, and the search stops
    at the first key at or after ``before``. Those departures, from the
    horizon ``before`` - d - h on (a nanosecond later against round-off), are
    forbidden instead of evaluated: the search expands the same states, and
    traffic passing the edge only later is never looked at
    (:func:`_edge_pairs`); the tether of an edge whose horizon is at or before
    ``t_from`` is not evaluated either. From ``t_from`` on the result is the
    steps' with [horizon, inf] added to each edge.

    Returns:
        (E + 1,) where each edge's intervals start (edge k: rows ``cut[k]`` to
        ``cut[k + 1]``), and the merged forbidden departure intervals (n, 2).
    """
    n_e = len(edges[4])
    origins, dirs, lengths, prof = _batch_edges(*edges)
    closed = np.zeros(n_e, dtype=np.bool_)
    g_sep = np.empty(0, dtype=np.int64)
    f_sep = np.empty((0, 2))
    t_from, tables = separation[4], separation[7]
    horizon = np.full(n_e, INF)
    if before < INF:
        nbr, idx = edges[2], edges[4]
        for k in range(n_e):
            horizon[k] = before - (prof[5][k] + time_to_go[nbr[idx[k]]]) + 1e-9
    if separate:
        closed, g_sep, f_sep = separation_forbidden(
            origins, dirs, lengths, prof, *separation, horizon
        )
    if not tethered:
        return _merged_per_edge(g_sep, f_sep, closed, horizon)
    steps = np.empty(n_e)
    skip = np.empty(n_e, dtype=np.bool_)  # forbidden anyway from t_from on
    for k in range(n_e):
        skip[k] = closed[k] or horizon[k] <= t_from
        steps[k] = 1.0 if skip[k] else math.ceil(prof[5][k] * speed / piece)
    pe, p_t0, p_t1, a0, a1, kk, sg, a_lo, a_hi = tether_pieces(
        origins, dirs, lengths, prof, steps, reach, skip, t_from, tether_segs, tables, horizon
    )
    seg_a, seg_dirs, _, seg_len, seg_s0, seg_robot, _, _ = tether_segs
    if sight and len(kk):
        at = np.empty((len(kk), 2))
        for i in range(len(kk)):
            e = pe[kk[i]]
            mid = (a0[kk[i]] + a1[kk[i]]) / 2
            at[i, 0] = origins[e, 0] + mid * dirs[e, 0]
            at[i, 1] = origins[e, 1] + mid * dirs[e, 1]
        vis, a_lo, a_hi = sight_pieces(
            at, seg_a[sg], seg_dirs[sg], seg_len[sg], a_lo, a_hi, *sight_obstacles
        )
        kk, sg = kk[vis], sg[vis]
    t, s, off, first, end = tables
    if len(sg):
        s0 = seg_s0[sg]
        inr = arc_windows(t, s, off, first, end, seg_robot[sg], s0 + a_lo, s0 + a_hi, s)
    else:
        inr = np.zeros((0, 2))
    gi, gaps = grouped_gaps(kk, inr, len(pe), 0.0, INF)
    # the separation's intervals, then the tether's of the edges not closed for good
    n_out = len(g_sep)
    for i in range(len(gi)):
        if not closed[pe[gi[i]]]:
            n_out += 1
    g_all = np.empty(n_out, dtype=np.int64)
    iv_all = np.empty((n_out, 2))
    m = len(g_sep)
    g_all[:m] = g_sep
    iv_all[:m] = f_sep
    for i in range(len(gi)):
        q = gi[i]
        if not closed[pe[q]]:
            g_all[m] = pe[q]
            iv_all[m, 0] = gaps[i, 0] - p_t1[q]
            iv_all[m, 1] = gaps[i, 1] - p_t0[q]
            m += 1
    return _merged_per_edge(g_all, iv_all, closed, horizon)


@njit(cache=True)
def group_cuts(group: np.ndarray, n_groups: int) -> np.ndarray:
    """(n_groups + 1,) where each group starts in rows sorted by ``group`` (and the end)."""
    return np.searchsorted(group, np.arange(n_groups + 1))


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
    cap = 64
    out_k = np.empty(cap, dtype=np.int64)
    out_s = np.empty(cap, dtype=np.int64)
    out = np.empty((cap, 2))
    m = 0
    pairs = _edge_pairs(
        ~skip, reach, origins, dirs, lengths, segs, start, p_t0, p_t1, p_a0, p_a1, span_l,
        t_span, t_from, tables, np.zeros(n_edges), tables[1], horizon, grow,
    )  # fmt: skip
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
        for k in range(k0, k1):
            lo0, hi0 = disc_chord(ax, ay, sx, sy, sl, ox + p_a0[k] * ux, oy + p_a0[k] * uy, d)
            lo1, hi1 = disc_chord(ax, ay, sx, sy, sl, ox + p_a1[k] * ux, oy + p_a1[k] * uy, d)
            lo = max(lo0, lo1)
            hi = min(hi0, hi1)
            if not lo <= hi:
                continue
            if m == cap:
                cap *= 2
                grown_k = np.empty(cap, dtype=np.int64)
                grown_s = np.empty(cap, dtype=np.int64)
                grown = np.empty((cap, 2))
                grown_k[:m] = out_k[:m]
                grown_s[:m] = out_s[:m]
                grown[:m] = out[:m]
                out_k, out_s, out = grown_k, grown_s, grown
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


def warm_up() -> float:
    """Compile every loop the search uses, or load it from numba's on-disk cache.

    Runs each on a one-row input of the types the search passes. The first call
    after an installation compiles (60-75 s on the development VM, the search
    loop of :mod:`planner.search_loop` included); then it loads the cache
    (well under a second). Of that, numba's own inlining (``inline="always"``)
    of helpers on scalars only cost about a tenth: LLVM inlines those anyway;
    helpers taking arrays stay inlined by numba, since a compiled call
    reference-counts its arrays.

    Returns:
        the time it took [s].
    """
    t0 = time.perf_counter()
    f1, f2, i1 = np.zeros(1), np.zeros((1, 2)), np.zeros(1, dtype=np.int64)
    f7 = np.zeros((1, 7))
    prof = (f7, f7, f7, f7, f7, f1, f1)
    segs = (f2, f2, f2, f1, f1, i1, np.zeros((1, 4)), f1)
    tables = (f1, f1, f1, i1, np.ones(1, dtype=np.int64))
    separation_forbidden(f2, f2, f1, prof, 0.1, f1, f2, f1, 0.0, 0.0, segs, tables, f1, f1)
    # the search's neighbours are int64 (the graph's CSR indices converted)
    nbr = i1
    idx = edge_batch(np.ones(1), 0.0, 0, f1, f1, nbr, 12)
    group_cuts(i1, 1)
    o3 = np.zeros((1, 3, 2))
    sight_obs = (o3, i1, o3, f2, np.zeros((1, 4)), f1)
    separation = (0.1, f1, f2, f1, 0.0, 0.0, segs, tables, f1)
    edges = (f2, 0, nbr, f1, idx, prof)
    for tethered, sight in ((False, False), (True, False), (True, True)):
        batch_forbidden(
            edges, separation, True, tethered, 1.0, 0.3, f1, segs, sight, sight_obs, INF, f1
        )
    tether_pieces(f2, f2, f1, prof, np.ones(1), f1, np.zeros(1, dtype=bool), 0.0, segs, tables, f1)
    arc_windows(f1, f1, f1, i1, np.ones(1, dtype=np.int64), i1, f1, f1, f1)
    grouped_gaps(i1, f2, 1, 0.0, INF)
    grouped_merge(i1, f2)
    point_ranges(f2, f2, f2, f1, np.zeros((1, 4)), f1)
    sight_pieces(f2, f2, f2, f1, f1, f1, o3, i1, o3, f2, np.zeros((1, 4)), f1)
    from planner import search_loop  # it imports this module

    search_loop.warm_up()
    return time.perf_counter() - t0
