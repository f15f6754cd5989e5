"""Where robots' segments meet discs and capsules, and the times robots are in arc ranges."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.kernels.columns import INF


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
