"""Array (numpy) and Python forms of the planner's compiled loops: the tests' reference.

The search runs the compiled passes of :mod:`planner.kernels`; these are the array
expressions they replaced (the planner's own code before them): ``test_sipp_batch``
checks them against dense sampling, ``test_kernels`` compares the compiled passes
with them number for number.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner import kernels
from planner.errors import OutOfTime, PlanningFailed, SearchGaveUp
from planner.geometry import disc_chords, point_segment_distance
from planner.intervals import earliest_free_in, grouped_gaps, grouped_merge
from planner.sight import Sight
from planner.sipp import BLOCK_TIME, TETHER_MARGIN
from planner.timing import ProfileTable
from planner.traffic import Traffic


def pieces(
    table: ProfileTable, steps: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Edges cut into ``steps`` pieces of equal motion time each (at least one).

    Returns:
        (edge of each piece (K,), its start and end time since departure (K,),
        its start and end arc length (K,)).
    """
    n = np.maximum(steps.astype(int), 1)
    # the n + 1 instants of each edge, once: a piece ends where the next one starts
    at = np.repeat(np.arange(len(n)), n + 1)
    first = np.cumsum(n + 1) - (n + 1)
    tau = (np.arange(len(at)) - first[at]) * (table.duration / n)[at]
    arc = table.arc(at, tau)
    start = np.flatnonzero(at[1:] == at[:-1])
    return at[start], tau[start], tau[start + 1], arc[start], arc[start + 1]


def near_pairs(
    traffic: Traffic, origins: np.ndarray, dirs: np.ndarray, lengths: np.ndarray, dist: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where straight edges pass closer than a distance to traffic segments.

    The points of edge j, ``origins[j] + σ dirs[j]`` with σ in [0, lengths[j]],
    within ``dist[j, robot]`` of segment s form one interval of σ (the
    segment's capsule is convex). Pairs whose bounding boxes (grown by the
    distance) are apart are skipped before the exact test.

    Args:
        origins: (E, 2) edge starts [m].
        dirs: (E, 2) unit directions.
        lengths: (E,) edge lengths [m].
        dist: (E, R) distance per edge and traffic robot [m] (≤ 0 disables).

    Returns:
        (edge index (n,), segment index (n,), lo (n,), hi (n,) [m]): the
        non-empty intervals.
    """
    ends = origins + lengths[:, None] * dirs
    grow = np.max(dist, axis=1, initial=0.0)[:, None]
    e_lo = np.minimum(origins, ends) - grow
    e_hi = np.maximum(origins, ends) + grow
    box = traffic._seg_box
    ej, si = np.nonzero(
        (box[None, :, 0] <= e_hi[:, None, 0])
        & (box[None, :, 2] >= e_lo[:, None, 0])
        & (box[None, :, 1] <= e_hi[:, None, 1])
        & (box[None, :, 3] >= e_lo[:, None, 1])
    )
    lo, hi = capsule_chords(
        origins[ej],
        dirs[ej],
        lengths[ej],
        traffic.seg_a[si],
        traffic._seg_dirs[si],
        traffic.seg_len[si],
        dist[ej, traffic.seg_robot[si]],
    )
    near = lo <= hi
    return ej[near], si[near], lo[near], hi[near]


def edge_piece_ranges(
    traffic: Traffic,
    origins: np.ndarray,
    dirs: np.ndarray,
    lengths: np.ndarray,
    piece_edge: np.ndarray,
    piece_lo: np.ndarray,
    piece_hi: np.ndarray,
    dist: np.ndarray,
    extra: np.ndarray | None = None,
    piece_t0: np.ndarray | None = None,
    t_from: float = -np.inf,
    lens: bool = False,
    skip: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where traffic robots come within a distance of pieces of straight edges.

    A piece is the part [piece_lo, piece_hi] (arc length) of an edge (a
    point when they are equal: a sample of a motion). For
    each (piece, traffic segment) pair that can be closer than the
    distance — found from :meth:`near_pairs`, so the cost grows with
    the encounters, not with pieces × segments — the arc range of the
    segment within the distance of the piece (the segment's chord of the
    piece's capsule, exact) is returned.

    Args:
        origins: (E, 2) edge starts [m].
        dirs: (E, 2) unit directions.
        lengths: (E,) edge lengths [m].
        piece_edge: (K,) edge of each piece, non-decreasing.
        piece_lo: (K,) start of each piece on its edge (arc length),
            non-decreasing within an edge [m].
        piece_hi: (K,) end of each piece, likewise [m].
        dist: (E, R) distance per edge and traffic robot [m] (≤ 0 disables).
        extra: optional (K,) distance added per piece [m].
        piece_t0: optional (K,) time since departure at which the piece
            starts, non-decreasing within an edge [s]; with ``t_from``:
        t_from: departures of interest start here [s]. A (piece, segment)
            pair is skipped when the segment's robot is never within the
            distance of the piece's whole edge after ``t_from`` plus the
            piece's start time (it only matters for earlier departures):
            most pairs, since the robots planned before are mostly ahead.
        lens: return instead the arc range of the segment within the
            distance of *every* point of the piece (of both its ends: the
            lens of two discs), where a robot is in range of the whole piece.
        skip: optional (E,) edges not to evaluate (no pieces of them are returned).

    Returns:
        (piece index (n,), segment index (n,), arc range lo (n,), hi (n,) on
        the segment [m]).
    """
    z = np.zeros(0, int)
    empty = z, z, np.zeros(0), np.zeros(0)
    if len(traffic.seg_len) == 0 or len(piece_edge) == 0:
        return empty
    most = np.zeros(len(origins))
    if extra is not None:
        np.maximum.at(most, piece_edge, extra)
    reach = dist
    if skip is not None and skip.any():
        todo = np.flatnonzero(~skip)
        ej, si, lo, hi = near_pairs(traffic, origins[todo], dirs[todo], lengths[todo], reach[todo])
        ej = todo[ej]
    else:
        ej, si, lo, hi = near_pairs(traffic, origins, dirs, lengths, reach)
    if len(ej) == 0:
        return empty
    # the pieces of edge ej overlapping its chord [lo, hi] of segment si's capsule
    span = float(np.max(lengths)) + 1.0
    base = piece_edge * span
    k0 = np.searchsorted(base + piece_hi, ej * span + lo - most[ej], side="left")
    k1 = np.searchsorted(base + piece_lo, ej * span + hi, side="right")
    if piece_t0 is not None and t_from > -np.inf:
        # the last time segment si's robot is near edge ej: pieces starting (since
        # departure) later than that less t_from only matter for earlier departures
        near_lo, near_hi = capsule_chords(
            traffic.seg_a[si],
            traffic._seg_units[si],
            traffic.seg_len[si],
            origins[ej],
            dirs[ej],
            lengths[ej],
            reach[ej, traffic.seg_robot[si]],
        )
        last = traffic.arc_times(si, near_lo, near_hi)[:, 1]
        last = np.where(near_lo <= near_hi, last, np.inf)  # round-off: keep the pair
        t_span = float(np.max(piece_t0)) + 1.0
        cut = np.clip(last - t_from, -0.5, t_span - 0.5)
        k_t = np.searchsorted(piece_edge * t_span + piece_t0, ej * t_span + cut, side="right")
        k1 = np.minimum(k1, k_t)
    cnt = np.maximum(k1 - k0, 0)
    total = int(cnt.sum())
    if total == 0:
        return empty
    starts = np.cumsum(cnt) - cnt
    pk = np.repeat(k0 - starts, cnt) + np.arange(total)
    sg = np.repeat(si, cnt)
    e = piece_edge[pk]
    d = np.repeat(dist[ej, traffic.seg_robot[si]], cnt)
    reach_hi = piece_hi[pk]
    if extra is not None:  # braking room ahead along the edge, up to its end
        reach_hi = np.minimum(piece_hi[pk] + extra[pk], lengths[e])
    u = dirs[e]
    centre = origins[e] + piece_lo[pk, None] * u
    if lens:
        a, sd, ln = traffic.seg_a[sg], traffic._seg_dirs[sg], traffic.seg_len[sg]
        lo0, hi0 = disc_chords(a, sd, ln, centre, d)
        lo1, hi1 = disc_chords(a, sd, ln, origins[e] + piece_hi[pk, None] * u, d)
        s_lo, s_hi = np.maximum(lo0, lo1), np.minimum(hi0, hi1)
    else:
        s_lo, s_hi = capsule_chords(
            traffic.seg_a[sg],
            traffic._seg_units[sg],
            traffic.seg_len[sg],
            centre,
            u,
            np.maximum(reach_hi - piece_lo[pk], 0.0),
            d,
        )
    hit = s_lo <= s_hi
    return pk[hit], sg[hit], s_lo[hit], s_hi[hit]


def capsule_chords(
    origin: np.ndarray,
    direction: np.ndarray,
    length: np.ndarray,
    core_a: np.ndarray,
    core_u: np.ndarray,
    core_len: np.ndarray,
    dist: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Where lines come within a distance of segments, elementwise (broadcasting).

    The points ``origin + σ direction`` (σ in [0, length], ``direction`` a unit
    vector) within ``dist`` of the segment ``core_a + x core_u`` (x in
    [0, core_len], ``core_u`` a unit vector, or anything when ``core_len`` is 0)
    form one interval of σ, the line's chord of the segment's capsule (convex):
    the hull of its chords of the two end discs and of the swept rectangle.
    Widened by 1e-9 against round-off.

    Returns:
        (lo, hi) [m]; empty as lo > hi (also where ``dist`` ≤ 0).
    """
    w = origin - core_a
    ux, uy = core_u[..., 0], core_u[..., 1]
    ex, ey = direction[..., 0], direction[..., 1]
    wx, wy = w[..., 0], w[..., 1]
    al0 = wx * ux + wy * uy  # along the core, at σ = 0, and its rate
    al1 = ex * ux + ey * uy
    ac0 = wx * uy - wy * ux  # across the core
    ac1 = ex * uy - ey * ux
    c0 = wx * wx + wy * wy  # |w(σ)|² = c0 + 2 c1 σ + σ²
    c1 = wx * ex + wy * ey
    d2 = dist * dist
    inf = np.inf

    def disc(sc: np.ndarray, w2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h2 = d2 - (w2 - sc * sc)
        h = np.sqrt(np.maximum(h2, 0.0))
        ok = h2 >= 0
        return np.where(ok, sc - h, inf), np.where(ok, sc + h, -inf)

    ln = core_len
    lo_a, hi_a = disc(-c1, c0)  # the disc around the core's start
    lo_b, hi_b = disc(ln * al1 - c1, c0 - 2 * ln * al0 + ln * ln)  # ... and its end
    # the rectangle swept by the core: 0 ≤ along ≤ core_len and |across| ≤ dist
    lo_r, hi_r = _linear_range(al0, al1, 0.0, ln)
    lo_c, hi_c = _linear_range(ac0, ac1, -dist, dist)
    lo_r, hi_r = np.maximum(lo_r, lo_c), np.minimum(hi_r, hi_c)
    rect = (hi_r >= lo_r) & (ln > 0)
    lo = np.minimum(np.minimum(lo_a, lo_b), np.where(rect, lo_r, inf))
    hi = np.maximum(np.maximum(hi_a, hi_b), np.where(rect, hi_r, -inf))
    on = dist > 0
    lo = np.where(on, np.maximum(lo - 1e-9, 0.0), inf)
    hi = np.where(on, np.minimum(hi + 1e-9, length), -inf)
    return lo, hi


def _linear_range(
    f0: np.ndarray, f1: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Interval of x where lo ≤ f0 + f1 x ≤ hi (elementwise; empty as (inf, -inf))."""
    flat = np.abs(f1) < 1e-12
    any_flat = bool(flat.any())
    inv = 1.0 / (np.where(flat, 1.0, f1) if any_flat else f1)
    x1 = (lo - f0) * inv
    x2 = (hi - f0) * inv
    xlo = np.minimum(x1, x2)
    xhi = np.maximum(x1, x2)
    if any_flat:  # parallel: everything or nothing
        inside = (f0 >= lo) & (f0 <= hi)
        xlo = np.where(flat, np.where(inside, -np.inf, np.inf), xlo)
        xhi = np.where(flat, np.where(inside, np.inf, -np.inf), xhi)
    return xlo, xhi


# -- line of sight (planner.kernels.sight_pieces) ---------------------------------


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


def near_triangles(
    sight: Sight, p: np.ndarray, x0: np.ndarray, x1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(query, obstacle) pairs where an obstacle may meet the triangle (p, x0, x1):
    boxes first, then each obstacle's enclosing disc against the triangle."""
    lo = np.minimum(np.minimum(x0, x1), p)
    hi = np.maximum(np.maximum(x0, x1), p)
    ov = (
        (lo[:, None, 0] <= sight.box[None, :, 2])
        & (hi[:, None, 0] >= sight.box[None, :, 0])
        & (lo[:, None, 1] <= sight.box[None, :, 3])
        & (hi[:, None, 1] >= sight.box[None, :, 1])
    )
    qi, oi = np.nonzero(ov)
    if len(qi) == 0:
        return qi, oi
    c, rho = sight.centroid[oi], sight.radius[oi]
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
    sight: Sight,
    p: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    length: np.ndarray,
    obstacle: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Arc interval of each segment hidden from p by one obstacle, one query per row
    (empty where lo > hi; everything if p is inside it). The shadow is the intersection
    of the half-planes behind the edges facing p and of the two half-planes bounded by
    the tangent lines from p."""
    v = sight.vertices[obstacle]  # (T, M, 2)
    nrm = sight.normals[obstacle]
    m = v.shape[1]
    valid = np.arange(m)[None] < sight.count[obstacle][:, None]
    front = valid & (np.einsum("tmd,tmd->tm", p[:, None] - v, nrm) > 1e-12)
    w = origin[:, None] - v
    g0 = np.einsum("tmd,tmd->tm", w, nrm)  # behind each front edge: (x - v)·n <= 0
    g1 = np.einsum("td,tmd->tm", direction, nrm)
    lo = np.full(len(p), -np.inf)
    hi = np.full(len(p), np.inf)
    lo, hi = _clip(lo, hi, g0, g1, front)
    # tangent vertices: where the front chain starts or ends
    prev = np.where(np.arange(m)[None] > 0, np.arange(m)[None] - 1, 0)
    prev = np.where(np.arange(m)[None] == 0, sight.count[obstacle][:, None] - 1, prev)
    front_prev = np.take_along_axis(front, prev, axis=1)
    tangent = valid & (front != front_prev)
    r = v - p[:, None]
    side_c = _cross(r, (sight.centroid[obstacle] - p)[:, None])  # the obstacle's side
    sgn = np.where(side_c >= 0, 1.0, -1.0)
    h0 = -sgn * _cross(r, (origin - p)[:, None])
    h1 = -sgn * _cross(r, direction[:, None])
    lo, hi = _clip(lo, hi, h0, h1, tangent)
    inside = ~front.any(axis=1)
    lo = np.where(inside, -np.inf, lo)
    hi = np.where(inside, np.inf, hi)
    return np.maximum(lo, 0.0), np.minimum(hi, length)


def visible(
    sight: Sight,
    p: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    seg_len: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The parts of arc ranges [lo, hi] on segments a + σ u seen from points p:
    (input row of each piece, piece lo, piece hi), in no particular order."""
    qi, oi = near_triangles(sight, p, a + lo[:, None] * u, a + hi[:, None] * u)
    n = len(p)
    if len(qi) == 0:
        return np.arange(n), lo, hi
    b_lo, b_hi = shadow(sight, p[qi], a[qi], u[qi], seg_len[qi], oi)
    hidden = b_hi >= b_lo
    qi, b_lo, b_hi = qi[hidden], b_lo[hidden], b_hi[hidden]
    rows = np.arange(n)
    # a range that is one point (a robot standing) is seen unless a shadow covers it
    point = hi - lo <= 1e-12
    covered = np.zeros(n, dtype=bool)
    covered[qi[(b_lo <= lo[qi]) & (lo[qi] <= b_hi)]] = True
    seen_points = np.flatnonzero(point & ~covered)
    # longer ranges: what the shadows leave of them (a part of zero length is dropped)
    ranges = ~point
    groups = np.concatenate([qi[ranges[qi]], rows[ranges], rows[ranges]])
    iv = np.concatenate(
        [
            np.stack([b_lo, b_hi], axis=1)[ranges[qi]],
            np.stack([np.full(n, -np.inf), lo], axis=1)[ranges],
            np.stack([hi, np.full(n, np.inf)], axis=1)[ranges],
        ]
    )
    gi, gaps = grouped_gaps(groups, iv, n, lo=-np.inf, hi=np.inf)
    keep = ranges[gi]  # rows without a range give one whole gap: not pieces
    gi, gaps = gi[keep], gaps[keep]
    return (
        np.concatenate([gi, seen_points]),
        np.concatenate([gaps[:, 0], lo[seen_points]]),
        np.concatenate([gaps[:, 1], hi[seen_points]]),
    )


def sipp_search(self: Any, start: int, goal: int, **limits: Any) -> tuple[list[int], list[float]]:
    """The search loop of :meth:`planner.sipp.SafeIntervalPlanner.plan` as Python (stop 22).

    ``self`` is the planner, ``limits`` its ``plan``'s keyword arguments; its
    checks before the loop are run first
    (:meth:`planner.sipp.SafeIntervalPlanner._search_setup`). The compiled loop
    (:mod:`planner.search_loop`) must give the same plans, number for number.
    Since stop 24 an arrival that cannot lead to a plan before ``before`` is not
    a state here either, and a bounded search that runs out of states fails as
    too late; its evaluations have no horizon (``self._before`` stays inf), so
    comparing the loops also checks that the compiled search's horizon changes
    nothing.
    """
    max_states = limits.get("max_states", 200_000)
    before = limits.get("before", np.inf)
    deadline = limits.get("deadline", np.inf)
    max_evaluations = limits.get("max_evaluations", np.inf)
    release = limits.get("release", 0.0)
    g = self.graph
    goal_iv, hv = self._search_setup(start, goal, before, release)
    # The robot cannot settle at its goal before the goal's last safe interval opens,
    # so every key is floored there (admissible and still consistent), and ties are
    # broken towards the goal: when the goal is occupied until late, the search
    # dives to it instead of exploring everything that could arrive earlier. A
    # tethered robot can only wait where it stays in range, so its ties go first to
    # states that need no waiting or can wait there until it is time to go on (the
    # time to go from the settling time): the dive to the goal alone then meets
    # vertices it cannot wait at, and on 50 robots (seed 502) one robot that must
    # leave its start by 8 s and cannot settle before 47.7 s explored 21 300 edges
    # that way, 1 140 this way. (Without a tether it cost 9 % more evaluations over
    # seeds 500-504: the waiting spots drew plans off their way.)
    wait_aware = self._tethered if self.wait_ties is None else self.wait_ties
    no_wait = np.zeros(g.n_vertices, dtype=bool)  # the waits without the tie-break
    settle = float(goal_iv[-1, 0])
    h0 = release + float(hv[start])  # delays are counted from the release
    tol = self.delay_tolerance
    # states: (vertex, interval index, arrival, parent state, departure from parent)
    states: list[tuple[int, int, float, int, float]] = [(start, 0, 0.0, -1, 0.0)]
    best: dict[tuple[int, int], float] = {(start, 0): 0.0}
    # heap item: (key, 1 if it must wait longer than it can (tethered only), time to
    # go, kind, state id or parent id, neighbour position for lazy edges)
    heap: list[tuple[float, int, float, int, int, int]] = [
        (max(h0, settle), 0, float(hv[start]), 0, 0, -1)
    ]
    closed: set[tuple[int, int]] = set()
    # per expanded state: its lazy edges in heap order (key, wait, time to go,
    # neighbour position), and the next one to push
    lazy: dict[int, tuple[list[float], list[int], list[float], list[int]]] = {}
    nxt: dict[int, int] = {}
    last_goal = len(goal_iv) - 1
    found = -1  # the earliest goal state generated so far (settling for good)
    # per vertex, as Python lists (the loop reads them one number at a time):
    # safe intervals, motion times and neighbours of its edges
    iv_of: dict[int, list[list[float]]] = {}
    dur_of: dict[int, list[float]] = {}
    nbr_of: dict[int, list[int]] = {}
    h_of = hv.tolist()
    timed = deadline < np.inf
    turns = self.turn_limits is not None
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        if len(states) > max_states:
            break
        key, _, _, kind, sid, tgt = pop(heap)
        # every plan still to find arrives at ``key`` or later: an arrival found
        # within the tolerance of the least possible delay is good enough
        if found >= 0 and states[found][2] <= key + tol * max(key - h0, 0.0):
            return _reconstruct(states, found)
        if key >= before:
            raise PlanningFailed(self.robot, f"it cannot arrive before {before:.3f} s")
        if timed and time.perf_counter() > deadline:
            raise OutOfTime(self.robot, "its search ran out of the time budget")
        if self.edge_evaluations > max_evaluations:
            raise SearchGaveUp(
                self.robot, f"its search gave up after {max_evaluations:.0f} edge evaluations"
            )
        if kind == 0:
            v, ivi, t_arr, _, _ = states[sid]
            if (v, ivi) in closed:
                continue
            closed.add((v, ivi))
            if v == goal and ivi == last_goal:
                return _reconstruct(states, sid)
            nbr, _ = g.neighbors(v)
            ready = np.full(len(nbr), t_arr)
            if turns:
                par = states[sid][3]
                ready += self._turns(v, states[par][0] if par >= 0 else -1, nbr)
            if not sid:
                ready = np.maximum(ready, release)  # the start state: held until then
            arr_all = ready + self.durations_from(v)
            h_all = hv[nbr]
            f_all = np.maximum(arr_all + h_all, settle)
            # before evaluating the edge: it must wait and the vertex is not free for good
            if wait_aware:
                waits = (arr_all + h_all < settle) & (self._free_from[nbr] > arr_all)
            else:
                waits = no_wait[: len(nbr)]
            # the lazy edges in the heap's order; only the next one is in the heap at a
            # time (pushed when the one before it pops: the same pops as pushing all)
            pos = np.lexsort((h_all, waits, f_all))
            pos = pos[f_all[pos] < np.inf]  # a vertex that cannot reach the goal: never
            if len(pos):
                row = (
                    f_all[pos].tolist(),
                    waits[pos].astype(int).tolist(),
                    h_all[pos].tolist(),
                    pos.tolist(),
                )
                lazy[sid] = row
                push(heap, (row[0][0], row[1][0], row[2][0], 1, sid, row[3][0]))
                nxt[sid] = 1
            continue
        # lazy edge: push the state's next one, evaluate this one's real arrivals now
        row, i = lazy[sid], nxt[sid]
        if i < len(row[0]):
            push(heap, (row[0][i], row[1][i], row[2][i], 1, sid, row[3][i]))
            nxt[sid] = i + 1
        u, ivi, t_arr, _, _ = states[sid]
        if u not in dur_of:
            dur_of[u] = self.durations_from(u).tolist()
            nbr_of[u] = g.neighbors(u)[0].tolist()
        if u not in iv_of:
            iv_of[u] = self.vertex_intervals(u).tolist()
        e_u = iv_of[u][ivi][1]
        dur = dur_of[u][tgt]
        f_lo, f_hi, f_a, f_b = self._forbidden_at(u, tgt, t_arr)
        tgt = nbr_of[u][tgt]
        par = states[sid][3]
        came = states[par][0] if par >= 0 else -1
        t_ready = t_arr + float(self._turns(u, came, np.array([tgt]))[0]) if turns else t_arr
        if not sid:
            t_ready = max(t_ready, release)  # the start state: held until its release
        h = h_of[tgt]
        if tgt not in iv_of:
            iv_of[tgt] = self.vertex_intervals(tgt).tolist()
        for j, (s_v, e_v) in enumerate(iv_of[tgt]):
            if (tgt, j) in closed:
                continue
            t_dep = earliest_free_in(
                f_lo, f_hi, f_a, f_b, max(t_ready, s_v - dur), min(e_u, e_v - dur)
            )
            if t_dep is None:
                continue
            arr = t_dep + dur
            if arr + h >= before:
                continue  # it cannot lead to a plan before the bound: not a state
            if arr < best.get((tgt, j), np.inf) - 1e-12:
                best[(tgt, j)] = arr
                states.append((tgt, j, arr, sid, t_dep))
                wait = wait_aware and arr + h < settle and e_v < settle - h
                push(heap, (max(arr + h, settle), int(wait), h, 0, len(states) - 1, -1))
                if tgt == goal and j == last_goal and arr < before:
                    if found < 0 or arr < states[found][2]:
                        found = len(states) - 1
    if found >= 0:
        return _reconstruct(states, found)
    if before < np.inf and not heap:
        # as the compiled loop says it (its horizon may end a bounded search this way)
        raise PlanningFailed(self.robot, f"it cannot arrive before {before:.3f} s")
    raise self._no_path()


def _reconstruct(
    states: list[tuple[int, int, float, int, float]], sid: int
) -> tuple[list[int], list[float]]:
    verts: list[int] = []
    deps: list[float] = []
    while sid >= 0:
        v, _, _, parent, dep = states[sid]
        verts.append(v)
        if parent >= 0:
            deps.append(dep)
        sid = parent
    return verts[::-1], deps[::-1]


@dataclass(frozen=True)
class Edges:
    """A batch of straight edges out of one vertex."""

    origins: np.ndarray  # (E, 2) [m]
    dirs: np.ndarray  # (E, 2) unit directions
    lengths: np.ndarray  # (E,) [m]
    table: ProfileTable  # their rest-to-rest profiles


def batch_forbidden(
    self: Any, u: int, idx: np.ndarray, traffic: Traffic, t_from: float
) -> tuple[np.ndarray, np.ndarray]:
    """Forbidden departures of the edges ``idx`` out of ``u``, separation and tether.

    ``self`` is the planner. Step by step (the edges, :func:`separation_forbidden`,
    :func:`tether_forbidden` and the merge: the search's code until stop 22); the
    search runs the compiled pass (:func:`compiled_batch`), which the tests
    compare with this, number for number.

    Returns:
        (E + 1,) where each edge's rows start, merged intervals (n, 2).
    """
    nbr, lens = self.graph.neighbors(u)
    ws, lengths = nbr[idx], lens[idx]
    pts = self.graph.points
    origins = np.repeat(pts[u][None], len(ws), axis=0)
    edges = Edges(
        origins,
        (pts[ws] - origins) / np.maximum(lengths, 1e-300)[:, None],
        lengths,
        self.profiles_from(u).subset(idx),
    )
    groups, parts = [], []
    blocked = np.zeros(len(ws), dtype=bool)  # closed for good by parked robots
    if len(self.traffic.seg_len):
        blocked, g, forb = separation_forbidden(self, edges, traffic, t_from)
        groups.append(g)
        parts.append(forb)
    if self._tethered:
        tethers = self._tether_traffic.after(t_from)
        g, forb = tether_forbidden(self, edges, blocked, tethers, t_from)
        groups.append(g)
        parts.append(forb)
    if blocked.any():
        groups.append(np.flatnonzero(blocked))
        parts.append(np.tile([-np.inf, np.inf], (int(blocked.sum()), 1)))
    if parts:
        g, forb = grouped_merge(np.concatenate(groups), np.concatenate(parts))
    else:
        g, forb = np.zeros(0, np.int64), np.zeros((0, 2))
    return kernels.group_cuts(g, len(ws)), forb


def compiled_batch(
    self: Any, u: int, idx: np.ndarray, t_from: float, views: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`planner.kernels.batch_forbidden` as the search's evaluation calls it.

    ``self`` is the planner; its evaluation's arguments
    (:meth:`planner.sipp.SafeIntervalPlanner._evaluation`) on the traffic still
    there from ``t_from`` on, here :meth:`planner.traffic.Traffic.after`'s views
    (``views=False``: all of it, as the search passes it; the pass skips the
    same segments itself, a test checks). The tests compare it with
    :func:`batch_forbidden`, number for number.
    """
    self._profiles.ensure(u)
    points, lens, prof, _, bound, _, sep, teth = self._evaluation()
    block_time, sep_cert, parked_at, parked_from, headway, _, tables, fronts = sep
    separate, tethered, speed, piece, reach, _, _, sight, sight_obs, stand, swept = teth
    tr = self.traffic.after(t_from) if views else self.traffic
    tethers = self._tether_traffic.after(t_from) if views else self._tether_traffic
    idx = np.asarray(idx, dtype=np.int64) + self._indptr[u]
    return kernels.batch_forbidden(
        (points, u, self._neighbours, lens, idx, prof),
        (block_time, sep_cert, parked_at, parked_from, float(t_from), headway, tr.columns,
         tables, fronts),
        separate, tethered, speed, piece, reach, tethers.columns, tethers.seg_cover, sight,
        sight_obs, stand, swept, bound,
        self._h,
    )  # fmt: skip


def separation_forbidden(
    self: Any, e: Edges, traffic: Traffic, t_from: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Departures that bring the robot too close to someone, per edge.

    Each edge is cut into pieces of :data:`planner.sipp.BLOCK_TIME` of motion; while on a
    piece the robot is somewhere on it, so a traffic robot closer than the
    separation to the robot is closer to the piece: its occupancy of the
    piece's capsule, shifted by the piece's time window, bounds the
    forbidden departures exactly (no sampling margin).

    An edge passing a robot's final position (where it stays from its arrival
    on; a robot that never moves from time 0) is closed for good from then
    less the time to pass it: when that is at or before ``t_from``, the edge
    is not evaluated further. Robot r stays at its final position g from its
    arrival A on; a piece k of an edge within the separation of g is then
    occupied from A on, so departures from A - t1[k] on are forbidden (the
    full evaluation forbids them too, from no later): the edge is closed from
    the latest such piece at that.

    Traffic segments are paired with the edges whose capsules they meet
    (bounding boxes first), and with the pieces of each edge overlapping
    that chord, less the pieces only departures before ``t_from`` could meet
    there (the segment's robot has left the edge's neighbourhood by then):
    the cost grows with the encounters, not with pieces × segments. The
    pieces of one edge passing one segment come in a row: their chains of
    overlapping intervals are merged. All in one compiled pass
    (:func:`planner.kernels.separation_forbidden`).

    Returns:
        (edges closed for every departure from ``t_from`` on (E,), edge of
        each interval, forbidden departure intervals).
    """
    return kernels.separation_forbidden(
        e.origins,
        e.dirs,
        e.lengths,
        e.table.columns,
        BLOCK_TIME,
        self._sep_cert,
        *self._parked,
        t_from,
        self.headway,
        traffic.columns,
        traffic._tables,
        traffic.fronts(self.headway),
        np.full(len(e.lengths), np.inf),  # no horizon
    )


def tether_forbidden(
    self: Any, e: Edges, blocked: np.ndarray, traffic: Traffic, t_from: float
) -> tuple[np.ndarray, np.ndarray]:
    """Departures after which the robot is out of reach of every tether robot, per edge.

    ``blocked`` (E,) marks edges forbidden anyway for every departure ≥ ``t_from``:
    they are not evaluated (and get no intervals here).

    Returns:
        (edge of each interval, forbidden departure intervals).
    """
    # range is metres, not centimetres: pieces of 2 TETHER_MARGIN of motion
    vmax = self.limits.max_velocity
    steps = np.where(blocked, 1, np.ceil(e.table.duration * vmax / (2 * TETHER_MARGIN)))
    pe, t0, t1, a0, a1, k, seg, a_lo, a_hi = kernels.tether_pieces(
        e.origins,
        e.dirs,
        e.lengths,
        e.table.columns,
        steps,
        self._reach,
        blocked,
        t_from,
        traffic.columns,
        traffic._tables,
        np.full(len(e.lengths), np.inf),
        traffic.seg_cover,
        False,  # every range, as the step by step reference computes them
    )
    if self.sight is not None and len(k):
        # the robot is within half a piece (≤ TETHER_MARGIN) of its middle
        mid = (a0[k] + a1[k]) / 2
        at = e.origins[pe[k]] + mid[:, None] * e.dirs[pe[k]]
        vis, a_lo, a_hi = self._visible(at, seg, a_lo, a_hi, self.sight, traffic)
        k, seg = k[vis], seg[vis]
    inr = traffic.arc_times(seg, a_lo, a_hi)
    # tether robots standing still (at the start until they leave, at a wait, at the end
    # from their arrival) in range of both ends of a piece, on edges the reach may miss,
    # exactly
    st = self._standing
    st = st[st[:, 3] >= t_from]
    if len(st):
        ends = np.stack([e.origins, e.origins + e.lengths[:, None] * e.dirs], axis=1)  # (E, 2, 2)
        d_end = np.linalg.norm(ends[:, :, None, :] - st[None, None, :, :2], axis=-1)  # (E, 2, S)
        # with line of sight on every edge in reach (the tether pass's sight has a margin)
        reach = (self._reach[st[:, 4].astype(int)] if self.sight is None else 0.0) - 1e-9
        use = (d_end.max(axis=1) > reach) & (
            d_end.min(axis=1) <= st[None, :, 5] + e.lengths[:, None]
        )
        use &= ~blocked[:, None]
        q0 = e.origins[pe] + a0[:, None] * e.dirs[pe]
        q1 = e.origins[pe] + a1[:, None] * e.dirs[pe]
        d0 = np.linalg.norm(q0[:, None, :] - st[None, :, :2], axis=-1)
        d1 = np.linalg.norm(q1[:, None, :] - st[None, :, :2], axis=-1)
        pk, sj = np.nonzero(use[pe] & (d0 <= st[None, :, 5]) & (d1 <= st[None, :, 5]))
        if self.sight is not None and len(pk):
            # with line of sight, the whole piece seen from the robot past the swept model
            span = a1[pk] - a0[pk]
            p0 = e.origins[pe[pk]] + a0[pk][:, None] * e.dirs[pe[pk]]
            sw = self.sight_swept
            row, lo, hi = kernels.sight_pieces(
                np.ascontiguousarray(st[sj, :2]), p0, np.ascontiguousarray(e.dirs[pe[pk]]), span,
                np.zeros(len(pk)), span, *sw.arrays,
            )  # fmt: skip
            whole = np.zeros(len(pk), dtype=bool)
            whole[row[(lo <= 1e-12) & (hi >= span[row] - 1e-12)]] = True
            pk, sj = pk[whole], sj[whole]
        k = np.concatenate([k, pk])
        inr = np.concatenate([inr, st[sj, 2:4]])
    # a piece's window [t + t0, t + t1] must lie within the in-range times
    # (a piece left without in-range times is out of range for good: all forbidden)
    gi, gaps = grouped_gaps(k, inr, len(pe), lo=0.0)
    keep = ~blocked[pe[gi]]
    gi, gaps = gi[keep], gaps[keep]
    return pe[gi], gaps - np.stack([t1[gi], t0[gi]], axis=1)
