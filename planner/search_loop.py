"""The safe-interval search's loop, compiled (numba).

:meth:`planner.sipp.SafeIntervalPlanner.plan` keeps its search here: the heap,
the states, the lazy edges, the relaxation of an edge's arrivals and, since
stop 24, the batch evaluation of an edge's forbidden departures
(:func:`evaluate`: :func:`planner.kernels.batch_forbidden` into the edge
cache's arrays), over arrays. The loop returns to Python whenever it needs
something only Python computes, and is then resumed where it stopped:

- the in-place turns of a robot that must face its direction of travel
  (:data:`TURNS`: Ruckig profiles, cached);
- the closed-form profiles of a block of vertices' edges (:data:`PROFILES`,
  built once per graph and limits);
- more room in its arrays (:data:`GROW`) or in the edge cache's pool
  (:data:`POOL`), and every so many pops when the search has a deadline
  (:data:`TICK`: the clock).

It does what the Python loop before it did, in the same order with the same
floating-point operations, so the plans are the same numbers; the Python loop
is kept in ``tests/reference.py`` and the tests compare the two. With a bound
``before``, an arrival that cannot lead to a plan before it (arrival plus time
to go at or after it) does not become a state (in both loops): the batch
evaluation then need not look past each edge's horizon (see
:func:`planner.kernels.batch_forbidden`), and a bounded search whose heap runs
empty fails as arriving too late.

Heap items are (key, waits, time to go, kind, state, neighbour position), in
that lexicographic order; no two are equal (a state is pushed once, a lazy edge
once), so the pops follow the same sequence as Python's ``heapq``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from planner.kernels import batch_forbidden, edge_batch

#: What a batch evaluation needs (:meth:`planner.sipp.SafeIntervalPlanner._evaluation`):
#: (points, edge lengths (CSR order), edge profiles (CSR order, the 7 columns of
#: :attr:`planner.timing.ProfileTable.columns`), profiles built per vertex, the
#: search's bound, the batch size, the separation's arguments (block time,
#: separation, parked-at, parked-from, headway, traffic segments (with the time
#: each is left for good), arc tables, braking fronts) and the tether's (with a
#: separation, tethered, speed, piece, reach, tether segments, their
#: :attr:`planner.traffic.Traffic.seg_cover`, line of sight,
#: the sight obstacles)).
Evaluation = tuple[Any, ...]

# -- what a run of the loop ended with ------------------------------------------------
#: a plan: its last state in ``out[0]``
FOUND = 0
#: compute the turns of state ``out[0]`` towards each neighbour of its vertex
TURNS = 2
#: grow the arrays (see :func:`run`)
GROW = 3
#: a number of pops (``iparams[6]``) since the last return: look at the clock
TICK = 4
#: the least key reached ``before``: no plan arrives before it
TOO_LATE = 5
#: more edge evaluations than allowed
GAVE_UP = 6
#: more states than allowed, or the heap ran empty: the best plan found (``out[0]``,
#: -1 if none)
EXHAUSTED = 7
#: build the edge profiles of vertex ``out[0]`` (:meth:`planner.sipp.EdgeProfiles.ensure`)
PROFILES = 8
#: the edge cache's pool needs room for ``out[0]`` rows
POOL = 9

# -- the integer registers (one int64 array, kept between runs) -----------------------
R_STATES = 0  # states used
R_HEAP = 1  # heap items
R_LAZY = 2  # lazy-edge rows used
R_TURNS = 3  # turn rows used (kept by the caller, which writes them)
R_FOUND = 4  # the earliest goal state generated so far (-1: none)
R_SKIP = 5  # 1: resume the popped item at the top without the checks (already done)
R_EVALS = 6  # edge evaluations so far
R_POOL = 7  # rows of the edge cache's pool used
N_REGS = 8


@njit(cache=True, inline="always")
def _less(hk: np.ndarray, hw: np.ndarray, hh: np.ndarray, hi: np.ndarray, a: int, b: int) -> bool:
    """Heap item a before item b: (key, waits, time to go, kind, state, position)."""
    if hk[a] != hk[b]:
        return hk[a] < hk[b]
    if hw[a] != hw[b]:
        return hw[a] < hw[b]
    if hh[a] != hh[b]:
        return hh[a] < hh[b]
    for q in range(3):
        if hi[a, q] != hi[b, q]:
            return hi[a, q] < hi[b, q]
    return False


@njit(cache=True, inline="always")
def _swap(hk: np.ndarray, hw: np.ndarray, hh: np.ndarray, hi: np.ndarray, a: int, b: int) -> None:
    hk[a], hk[b] = hk[b], hk[a]
    hw[a], hw[b] = hw[b], hw[a]
    hh[a], hh[b] = hh[b], hh[a]
    for q in range(3):
        hi[a, q], hi[b, q] = hi[b, q], hi[a, q]


@njit(cache=True, inline="always")
def _push(
    heap: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    n: int,
    key: float,
    wait: int,
    h: float,
    kind: int,
    sid: int,
    pos: int,
) -> int:
    """Push one item onto the heap of ``n`` items; returns the new size."""
    hk, hw, hh, hi = heap
    hk[n], hw[n], hh[n] = key, wait, h
    hi[n, 0], hi[n, 1], hi[n, 2] = kind, sid, pos
    c = n
    while c > 0:
        p = (c - 1) >> 1
        if _less(hk, hw, hh, hi, c, p):
            _swap(hk, hw, hh, hi, c, p)
            c = p
        else:
            break
    return n + 1


@njit(cache=True, inline="always")
def _pop(heap: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], n: int) -> int:
    """Remove the top of the heap of ``n`` items; returns the new size."""
    hk, hw, hh, hi = heap
    n -= 1
    if n > 0:
        _swap(hk, hw, hh, hi, 0, n)
        c = 0
        while True:
            a = 2 * c + 1
            if a >= n:
                break
            b = a + 1
            m = b if b < n and _less(hk, hw, hh, hi, b, a) else a
            if _less(hk, hw, hh, hi, m, c):
                _swap(hk, hw, hh, hi, m, c)
                c = m
            else:
                break
    return n


@njit(cache=True, inline="always")
def earliest_free(
    starts: np.ndarray, ends: np.ndarray, a: int, b: int, lo: float, hi: float
) -> float:
    """Earliest t in [lo, hi] outside the open interiors of ``starts[a:b]``, ``ends[a:b]``.

    The intervals are merged and sorted; NaN when [lo, hi] is covered
    (:func:`planner.intervals.earliest_free_in` is this, with ``None``).
    """
    if lo > hi:
        return np.nan
    t = lo
    # bisect_right(starts, t, a, b) - 1
    x, y = a, b
    while x < y:
        mid = (x + y) >> 1
        if t < starts[mid]:
            y = mid
        else:
            x = mid + 1
    i = x - 1
    if i >= a and starts[i] < t and t < ends[i]:
        t = ends[i]
    return t if t <= hi else np.nan


@njit(cache=True)
def run(
    graph: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    edges: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    iparams: np.ndarray,
    fparams: np.ndarray,
    free_from: np.ndarray,
    states: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    heap: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    lazy: tuple[np.ndarray, np.ndarray],
    turns: np.ndarray,
    seen: tuple[np.ndarray, np.ndarray],
    regs: np.ndarray,
    out: np.ndarray,
    ev: Evaluation,
) -> int:
    """Run the search until it ends or needs the caller; resumable.

    Args:
        graph: (CSR row pointers (n + 1,), neighbours, motion time of each edge,
            time to go from each vertex, first safe-interval row of each vertex
            (n + 1,), the safe intervals (m, 2)).
        edges: the edge cache, per edge (CSR order): the time from which its
            forbidden departures are exact (inf: not evaluated), its first and
            end row in the pool; and the pool (2, capacity): merged interval
            starts and ends (``regs[R_POOL]`` rows used).
        iparams: (start, goal, max states, turns (0/1), wait-aware ties (0/1),
            timed (0/1), pops between two returns for the clock when timed, the
            most neighbours and the most safe intervals of any vertex).
        fparams: (settle: the goal's last safe interval opens, h0: release plus
            the time to go from the start, delay tolerance, before, max edge
            evaluations, release).
        free_from: (n,) from when standing at each vertex is safe for good.
        states: (vertex and interval index (k, 2), arrival and departure from
            the parent (k, 2), parent (k,), lazy rows: first, next, end (k, 3),
            first turn row (k,), -1 until computed).
        heap: (key, waits, time to go, (kind, state, position)).
        lazy: rows (key, time to go) (r, 2) and (waits, position) (r, 2).
        turns: turn times, per state a row per neighbour of its vertex.
        seen: per safe interval (global row) the best arrival, and closed.
        regs: the integer registers (``R_*``), kept between runs.
        out: (3,) results: the state (:data:`FOUND`, :data:`EXHAUSTED`, -1 for
            none; :data:`TURNS`), the vertex (:data:`PROFILES`) or the pool rows
            needed (:data:`POOL`).
        ev: what the batch evaluation (:func:`evaluate`) needs.

    Returns:
        the status.
    """
    indptr, nbrs, dur, hv, iv_ptr, iv = graph
    valid, f_a, f_b, pool = edges
    pool_s, pool_e = pool[0], pool[1]
    built = ev[3]
    goal, max_states = iparams[1], iparams[2]
    with_turns, wait_aware, timed = iparams[3] != 0, iparams[4] != 0, iparams[5] != 0
    tick, max_deg, max_iv = iparams[6], iparams[7], iparams[8]
    settle, h0, tol, before, max_evals, release = (
        fparams[0], fparams[1], fparams[2], fparams[3], fparams[4], fparams[5]
    )  # fmt: skip
    s_int, s_flt, s_par, s_lazy, s_turn = states
    hk, hi = heap[0], heap[3]
    lz_flt, lz_int = lazy
    best, closed = seen
    goal_row = iv_ptr[goal + 1] - 1  # the goal's last safe interval
    n_states, n_heap, n_lazy = regs[R_STATES], regs[R_HEAP], regs[R_LAZY]
    found = regs[R_FOUND]
    pops = 0
    status = EXHAUSTED
    # an expanded state's keys, times to go and waits per neighbour (room for any vertex)
    f_all = np.empty(max_deg)
    h_all = np.empty(max_deg)
    w_all = np.zeros(max_deg, dtype=np.int64)
    while n_heap > 0:
        if n_states > max_states:
            break
        # room for what this pop may add, or the caller grows the arrays first
        if (
            n_heap + max_iv + 2 > len(hk)
            or n_states + max_iv + 1 > len(s_par)
            or n_lazy + max_deg > len(lz_flt)
        ):
            status = GROW
            break
        key = hk[0]
        kind, sid, tgt = hi[0, 0], hi[0, 1], hi[0, 2]
        if regs[R_SKIP] == 0:
            # every plan still to find arrives at ``key`` or later: an arrival found
            # within the tolerance of the least possible delay is good enough
            if found >= 0 and s_flt[found, 0] <= key + tol * max(key - h0, 0.0):
                status = FOUND
                out[0] = found
                break
            if key >= before:
                status = TOO_LATE
                break
            if timed and pops >= tick:
                status = TICK
                break
            if regs[R_EVALS] > max_evals:
                status = GAVE_UP
                break
        u, ivi, t_arr = s_int[sid, 0], s_int[sid, 1], s_flt[sid, 0]
        lo_e, hi_e = indptr[u], indptr[u + 1]
        if kind == 0:
            if with_turns and s_turn[sid] < 0 and not closed[iv_ptr[u] + ivi]:
                status = TURNS
                out[0] = sid
                regs[R_SKIP] = 1
                break
        elif valid[lo_e + tgt] > t_arr:
            # the edge's forbidden departures from the arrival on: a batch evaluation
            if not built[u]:
                status = PROFILES
                out[0] = u
                regs[R_SKIP] = 1
                break
            n_ev, rows = evaluate(u, tgt, t_arr, indptr, nbrs, hv, edges, regs[R_POOL], ev)
            if n_ev < 0:
                status = POOL
                out[0] = rows
                regs[R_SKIP] = 1
                break
            regs[R_POOL] = rows
            regs[R_EVALS] += n_ev
        regs[R_SKIP] = 0
        pops += 1
        n_heap = _pop(heap, n_heap)
        if kind == 0:
            row = iv_ptr[u] + ivi
            if closed[row]:
                continue
            closed[row] = True
            if u == goal and row == goal_row:
                status = FOUND
                out[0] = sid
                break
            deg = hi_e - lo_e
            for k in range(deg):
                w_all[k] = 0
                ready = t_arr + s_turn_time(turns, s_turn, sid, k) if with_turns else t_arr
                if sid == 0:
                    ready = max(ready, release)  # the start state: held until then
                arr = ready + dur[lo_e + k]
                h = hv[nbrs[lo_e + k]]
                h_all[k] = h
                f_all[k] = max(arr + h, settle)
                # before evaluating the edge: it must wait and the vertex is not free
                # for good
                if wait_aware and arr + h < settle and free_from[nbrs[lo_e + k]] > arr:
                    w_all[k] = 1
            # the lazy edges in the heap's order (stable: key, waits, time to go, then
            # neighbour order), those that cannot reach the goal never; only the next
            # one is in the heap at a time (pushed when the one before it pops: the
            # same pops as pushing all)
            m = 0
            for k in range(deg):
                if f_all[k] < np.inf:
                    x = n_lazy + m
                    while x > n_lazy and _after(
                        lz_flt, lz_int, x - 1, f_all[k], w_all[k], h_all[k]
                    ):
                        lz_flt[x, 0], lz_flt[x, 1] = lz_flt[x - 1, 0], lz_flt[x - 1, 1]
                        lz_int[x, 0], lz_int[x, 1] = lz_int[x - 1, 0], lz_int[x - 1, 1]
                        x -= 1
                    lz_flt[x, 0], lz_flt[x, 1] = f_all[k], h_all[k]
                    lz_int[x, 0], lz_int[x, 1] = w_all[k], k
                    m += 1
            if m:
                r = n_lazy
                s_lazy[sid, 0], s_lazy[sid, 1], s_lazy[sid, 2] = r, r + 1, r + m
                n_heap = _push(
                    heap, n_heap, lz_flt[r, 0], lz_int[r, 0], lz_flt[r, 1], 1, sid, lz_int[r, 1]
                )
                n_lazy += m
            continue
        # lazy edge: push the state's next one, relax this one's real arrivals now
        r = s_lazy[sid, 1]
        if r < s_lazy[sid, 2]:
            n_heap = _push(
                heap, n_heap, lz_flt[r, 0], lz_int[r, 0], lz_flt[r, 1], 1, sid, lz_int[r, 1]
            )
            s_lazy[sid, 1] = r + 1
        e = lo_e + tgt
        e_u = iv[iv_ptr[u] + ivi, 1]
        d = dur[e]
        w = nbrs[e]
        t_ready = t_arr + s_turn_time(turns, s_turn, sid, tgt) if with_turns else t_arr
        if sid == 0:
            t_ready = max(t_ready, release)  # the start state: held until its release
        h = hv[w]
        for row in range(iv_ptr[w], iv_ptr[w + 1]):
            if closed[row]:
                continue
            s_v, e_v = iv[row, 0], iv[row, 1]
            t_dep = earliest_free(
                pool_s, pool_e, f_a[e], f_b[e], max(t_ready, s_v - d), min(e_u, e_v - d)
            )
            if np.isnan(t_dep):
                continue
            arr = t_dep + d
            if arr + h >= before:
                continue  # it cannot lead to a plan before the bound: not a state
            if arr < best[row] - 1e-12:
                best[row] = arr
                q = n_states
                s_int[q, 0], s_int[q, 1] = w, row - iv_ptr[w]
                s_flt[q, 0], s_flt[q, 1] = arr, t_dep
                s_par[q] = sid
                s_lazy[q, 0] = s_lazy[q, 1] = s_lazy[q, 2] = 0
                s_turn[q] = -1
                n_states += 1
                wait = 1 if (wait_aware and arr + h < settle and e_v < settle - h) else 0
                n_heap = _push(heap, n_heap, max(arr + h, settle), wait, h, 0, q, -1)
                if w == goal and row == goal_row and arr < before:
                    if found < 0 or arr < s_flt[found, 0]:
                        found = q
    if status == EXHAUSTED:
        out[0] = found
    regs[R_STATES], regs[R_HEAP], regs[R_LAZY], regs[R_FOUND] = n_states, n_heap, n_lazy, found
    return status


@njit(cache=True)
def evaluate(
    u: int,
    pos: int,
    t_from: float,
    indptr: np.ndarray,
    nbrs: np.ndarray,
    hv: np.ndarray,
    edges: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    pool_n: int,
    ev: Evaluation,
) -> tuple[int, int]:
    """Evaluate a batch of edges out of ``u`` (``pos`` among them) from ``t_from`` on.

    The edges still to evaluate from ``t_from``
    (:func:`planner.kernels.edge_batch`, at most ``ev[5]`` of them) are
    marked evaluated from then, and their merged forbidden departures
    (:func:`planner.kernels.batch_forbidden`, which skips the traffic
    segments left for good before ``t_from``, with the search's bound and time
    to go ``hv``) go into the edge cache's pool from row ``pool_n``. Called by
    :func:`run` itself (and by the Python side for ``edge_forbidden``).

    Returns:
        (edges evaluated, rows of the pool used after it); (-1, rows needed)
        when the pool has no room (nothing is changed: grow it and call again).
    """
    valid, first, end, pool = edges
    lo, hi = indptr[u], indptr[u + 1]
    points, lens, prof, _, bound, size, sep, teth = ev
    block_time, sep_cert, parked_at, parked_from, headway, segs, tables, fronts = sep
    separate, tethered, speed, piece, reach, t_segs, t_cover, sight, sight_obs, stand, swept = teth
    marks = valid[lo:hi]  # a view: edge_batch marks the batch in place
    saved = marks.copy()
    batch = edge_batch(marks, t_from, pos, prof[5][lo:hi], hv, nbrs[lo:hi], size)
    # (the traffic segments left for good before t_from are skipped there)
    cut, forb = batch_forbidden(
        (points, u, nbrs, lens, batch + lo, prof),
        (block_time, sep_cert, parked_at, parked_from, t_from, headway, segs, tables, fronts),
        separate, tethered, speed, piece, reach, t_segs, t_cover, sight, sight_obs, stand, swept,
        bound, hv,
    )  # fmt: skip
    if pool_n + len(forb) > pool.shape[1]:
        marks[:] = saved
        return -1, pool_n + len(forb)
    store(pool, first, end, pool_n, lo, batch, cut, forb)
    return len(batch), pool_n + len(forb)


@njit(cache=True, inline="always")
def s_turn_time(turns: np.ndarray, s_turn: np.ndarray, sid: int, k: int) -> float:
    """The turn of state ``sid`` towards its vertex's neighbour number ``k`` [s]."""
    return turns[s_turn[sid] + k]


@njit(cache=True, inline="always")
def _after(lz_flt: np.ndarray, lz_int: np.ndarray, x: int, f: float, w: int, h: float) -> bool:
    """Lazy row x goes after a row (f, w, h) added later (a stable sort)."""
    if lz_flt[x, 0] != f:
        return lz_flt[x, 0] > f
    if lz_int[x, 0] != w:
        return lz_int[x, 0] > w
    return lz_flt[x, 1] > h


@njit(cache=True)
def store(
    pool: np.ndarray,
    first: np.ndarray,
    end: np.ndarray,
    m: int,
    lo: int,
    idx: np.ndarray,
    cut: np.ndarray,
    forb: np.ndarray,
) -> None:
    """Put a batch's merged intervals ``forb`` into the edge cache's pool from row ``m``.

    Edge ``lo + idx[k]`` (CSR order) gets rows ``first = m + cut[k]`` to
    ``end = m + cut[k + 1]``.
    """
    for i in range(len(forb)):
        pool[0, m + i] = forb[i, 0]
        pool[1, m + i] = forb[i, 1]
    for k in range(len(idx)):
        first[lo + idx[k]] = m + cut[k]
        end[lo + idx[k]] = m + cut[k + 1]


def warm_up() -> None:
    """Compile :func:`run` (or load it from the cache) on a one-vertex search.

    With the batch evaluation it calls (:func:`evaluate`), on arguments of the
    types the search passes.
    """
    i1, f1, f2 = np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros((1, 2))
    ptr = np.array([0, 1], dtype=np.int64)
    graph = (np.array([0, 0], dtype=np.int64), i1, f1, f1, ptr, f2)
    edges = (np.full(1, np.inf), i1, i1, np.zeros((2, 1)))
    ip = np.zeros(9, dtype=np.int64)
    fp = np.zeros(6)
    states = (
        np.zeros((4, 2), dtype=np.int64),
        np.zeros((4, 2)),
        i1,
        np.zeros((4, 3), dtype=np.int64),
        i1,
    )
    heap = (f1, i1, f1, np.zeros((1, 3), dtype=np.int64))
    lazy = (np.zeros((1, 2)), np.zeros((1, 2), dtype=np.int64))
    seen = (f1, np.zeros(1, dtype=np.bool_))
    regs, out = np.zeros(N_REGS, dtype=np.int64), np.zeros(3, dtype=np.int64)
    f7 = np.zeros((1, 7))
    prof = (f7, f7, f7, f7, f7, f1, f1)
    segs = (f2, f2, f2, f1, f1, i1, np.zeros((1, 4)), f1)
    tables = (f1, f1, f1, i1, np.ones(1, dtype=np.int64))
    o3 = np.zeros((1, 3, 2))
    sight = (o3, i1, o3, f2, np.zeros((1, 4)), f1)
    sep = (0.1, f1, f2, f1, 0.0, segs, tables, f1)
    teth = (
        True, False, 1.0, 0.3, f1, segs, np.zeros((2, 1)), False, sight, np.zeros((1, 6)), sight,
    )  # fmt: skip
    ev = (f2, f1, prof, np.ones(1, dtype=np.bool_), np.inf, 12, sep, teth)
    run(graph, edges, ip, fp, f1, states, heap, lazy, f1, seen, regs, out, ev)
    evaluate(0, 0, 0.0, ptr, i1, f1, edges, 0, ev)
    earliest_free(f1, f1, 0, 1, 0.0, 1.0)
