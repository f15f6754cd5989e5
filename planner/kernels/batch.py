"""A batch of edges through the separation, tether and sight passes in one call."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.kernels.columns import INF, Profiles, Segments, Tables
from planner.kernels.grouping import _merge_sort, group_cuts, grouped_gaps, grouped_merge
from planner.kernels.ranges import arc_windows
from planner.kernels.separation import separation_forbidden
from planner.kernels.tether import sight_pieces, tether_pieces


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
def standing_windows(
    pe: np.ndarray,
    a0: np.ndarray,
    a1: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    lengths: np.ndarray,
    skip: np.ndarray,
    standing: np.ndarray,
    reach: np.ndarray,
    t_from: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pieces in range of a tether robot standing still, and when.

    ``standing`` rows are (x, y, from, until, robot, its reach)
    (:attr:`planner.sipp.SafeIntervalPlanner._standing`): the robot is at
    (x, y) exactly over [from, until]. A piece (``pe``: its edge, ``a0``,
    ``a1``: its arc on the edge) with both ends within that reach of it is
    in range over that window, every point of the piece (a disc is
    convex). Only where the tether pass's ranges may miss it: on edges not
    both of whose ends lie within ``reach`` of it (the robot's reach less the
    arc tables' margin; 0 makes it every edge, as with line of sight); and
    not for the edges ``skip`` marks, nor windows over before ``t_from``.
    Distances as the checker computes them.

    Returns:
        (piece of each window (k,), the windows (k, 2) [s], the row of
        ``standing`` of each (k,)).
    """
    n_e, n_s = len(lengths), len(standing)
    use = np.zeros((n_e, n_s), dtype=np.bool_)
    for e in range(n_e):
        if skip[e]:
            continue
        ox, oy = origins[e, 0], origins[e, 1]
        bx, by = ox + lengths[e] * dirs[e, 0], oy + lengths[e] * dirs[e, 1]
        for j in range(n_s):
            if standing[j, 3] < t_from:
                continue
            px, py = standing[j, 0], standing[j, 1]
            r_in = reach[int(standing[j, 4])] - 1e-9
            d_a = math.sqrt((ox - px) * (ox - px) + (oy - py) * (oy - py))
            d_b = math.sqrt((bx - px) * (bx - px) + (by - py) * (by - py))
            use[e, j] = max(d_a, d_b) > r_in and min(d_a, d_b) <= standing[j, 5] + lengths[e]
    count = 0
    for k in range(len(pe)):
        for j in range(n_s):
            if use[pe[k], j]:
                count += 1
    out_k = np.empty(count, dtype=np.int64)
    out_j = np.empty(count, dtype=np.int64)
    out = np.empty((count, 2))
    m = 0
    for k in range(len(pe)):
        e = pe[k]
        ox, oy, ux, uy = origins[e, 0], origins[e, 1], dirs[e, 0], dirs[e, 1]
        x0, y0 = ox + a0[k] * ux, oy + a0[k] * uy
        x1, y1 = ox + a1[k] * ux, oy + a1[k] * uy
        for j in range(n_s):
            if not use[e, j]:
                continue
            px, py = standing[j, 0], standing[j, 1]
            d0 = math.sqrt((x0 - px) * (x0 - px) + (y0 - py) * (y0 - py))
            d1 = math.sqrt((x1 - px) * (x1 - px) + (y1 - py) * (y1 - py))
            if d0 <= standing[j, 5] and d1 <= standing[j, 5]:
                out_k[m] = k
                out_j[m] = j
                out[m, 0] = standing[j, 2]
                out[m, 1] = standing[j, 3]
                m += 1
    return out_k[:m], out[:m], out_j[:m]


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
    tether_cover: np.ndarray,
    sight: bool,
    sight_obstacles: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    standing: np.ndarray,
    swept: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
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
    ``tether_segs`` (:func:`tether_pieces`; ``tether_cover``, their
    :attr:`planner.traffic.Traffic.seg_cover`, leaves out what robots parked
    in range cover, unless ``sight``), with ``sight`` what the
    obstacles (``sight_obstacles``: a :class:`planner.sight.Sight`'s arrays)
    leave of them seen from each piece's middle (:func:`sight_pieces`), their
    times (the arc tables), and the departures whose piece windows leave
    them, and the windows of tether robots standing still in range of a
    piece exactly (``standing``: :func:`standing_windows`; with ``sight``,
    those that see the whole piece past the obstacles ``swept``, as
    :func:`sight_pieces` tells: every link from the robot to the piece, the
    triangle they sweep, clear of them); everything merged
    per edge. The same numbers as those steps one by one when ``before`` is
    inf.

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
        origins, dirs, lengths, prof, steps, reach, skip, t_from, tether_segs, tables, horizon,
        tether_cover, not sight,
    )  # fmt: skip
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
    if len(standing):
        # with line of sight on every edge in reach: the tether pass sees past obstacles
        # grown by its margin, and may miss what a robot standing still sees
        band = np.zeros_like(reach) if sight else reach
        sk, s_iv, sj = standing_windows(
            pe, a0, a1, origins, dirs, lengths, skip, standing, band, t_from
        )
        if sight and len(sk):
            # every link from the robot standing to the piece clear (the whole piece seen)
            at = np.empty((len(sk), 2))
            p0 = np.empty((len(sk), 2))
            u = np.empty((len(sk), 2))
            span = np.empty(len(sk))
            zero = np.zeros(len(sk))
            for i in range(len(sk)):
                e, k = pe[sk[i]], sk[i]
                at[i, 0], at[i, 1] = standing[sj[i], 0], standing[sj[i], 1]
                p0[i, 0] = origins[e, 0] + a0[k] * dirs[e, 0]
                p0[i, 1] = origins[e, 1] + a0[k] * dirs[e, 1]
                u[i, 0], u[i, 1] = dirs[e, 0], dirs[e, 1]
                span[i] = a1[k] - a0[k]
            row, lo, hi = sight_pieces(at, p0, u, span, zero, span, *swept)
            whole = np.zeros(len(sk), dtype=np.bool_)
            for i in range(len(row)):
                if lo[i] <= 1e-12 and hi[i] >= span[row[i]] - 1e-12:
                    whole[row[i]] = True
            sk, s_iv = sk[whole], s_iv[whole]
        if len(sk):
            kk = np.concatenate((kk, sk))
            inr = np.concatenate((inr, s_iv))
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
