"""Safe-interval path planning (SIPP) on a visibility graph in continuous time.

One robot is planned against the timed motions of robots planned before it
(:class:`planner.traffic.Traffic`). A search state is a vertex with one of its
*safe intervals* (maximal time windows during which standing there keeps the
required separation, and, with a tether, communication range to some earlier
robot). Moving along an edge is a Ruckig-timed rest-to-rest segment; the set
of departure times at which that motion would come too close to anyone is
computed in continuous time and the earliest feasible departure is taken.
Successors are evaluated lazily (when popped); the first pop from a vertex
evaluates a batch of its edges at once, in one compiled pass (those with the least time
to the goal first), since the next pops are most likely among them. Keys are
floored at the opening of the goal's last safe interval, ties go towards the
goal, and a plan whose delay is within :data:`DELAY_TOLERANCE` of the least
delay still possible is accepted (bounded-suboptimal: an earliest-arrival
search would explore every state that might arrive a little earlier).
The loop itself runs compiled (:mod:`planner.search_loop`), batch evaluations
included, returning here for what only Python computes (turns, edge profiles,
more room, the clock).

Continuous-time guarantee: for the separation, each edge is cut into pieces
of :data:`BLOCK_TIME` of motion, and a departure is forbidden when, during a
piece's time window, another robot is within the separation of *any* point
of the piece (the piece's capsule, intersected exactly with the other robot's
segments): no sampling of the moving robot. The other robots' arc tables
give occupancy times that contain the exact ones, so the separation needs no
margin for them; it is only kept larger by the motion allowance the
independent checker subtracts between its samples, so that every plan can be
certified. For the tether, edges are cut into pieces of at most
``2 TETHER_MARGIN`` of motion, and a departure is allowed only when, during
each piece's whole time window, some tether robot is in range of *every*
point of the piece (within range of both its ends: the lens of two discs,
intersected exactly with the other robot's segments); the in-range times,
which must not be optimistic, lose one arc-table step as a distance margin,
except for a tether robot standing still at a waypoint (its start, a wait, its
goal), whose position and times there are exact
(:attr:`SafeIntervalPlanner._standing`, since stop 38; with line of sight
since stop 39, its links then clear of obstacles grown by what the checker
allows for between its samples: micrometres to a vertex, half a step of the
motion to a piece of an edge, every link to the piece).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from planner import kernels, search_loop
from planner.errors import EndpointFailed, LeftTooSoon, OutOfTime, PlanningFailed, SearchGaveUp
from planner.intervals import (
    complement,
    grouped_gaps,
)
from planner.problem import KinematicLimits
from planner.sight import Sight
from planner.timing import (
    TABLE_DT,
    ProfileTable,
    heading,
    rest_to_rest_durations,
    turn_duration,
)
from planner.traffic import Traffic
from planner.verify import VERIFY_DT
from planner.visibility import VisibilityGraph

#: Half the longest piece an edge is cut into for the communication tether [m].
TETHER_MARGIN = 0.15
#: Separation kept beyond the certification allowance of the checker [m].
CERT_MARGIN = 1e-4
#: Obstacles blocking communication are inflated by this much for a moving robot's
#: tether, plus twice the arc-table step times the fastest speed (:func:`sight_model`) [m].
SIGHT_MARGIN = TETHER_MARGIN + 1e-6
#: Edges evaluated together in one batch (one compiled pass of each kind).
BATCH = 12
#: Vertices whose edge profiles are built together (:meth:`EdgeProfiles.row`).
PROFILE_BLOCK = 32
#: Edges are cut into pieces of this much motion time [s] for the separation: a
#: piece's whole time window is forbidden when someone comes close to any point of
#: it, which may delay a departure by up to this, never brings robots closer.
BLOCK_TIME = 0.1
#: A plan is accepted once its delay (arrival less the time alone) is within this
#: fraction of the least delay any plan still to be found could have; 0 is an
#: earliest-arrival search, which proves optimality by exploring every state that
#: might arrive earlier.
DELAY_TOLERANCE = 0.1


#: States the compiled search's arrays first have room for (doubled when full).
SEARCH_ROOM = 256
#: Pops between two looks at the clock when a search has a deadline.
TICK_POPS = 256

#: No obstacles block communication: :attr:`planner.sight.Sight.arrays` of none.
_NO_SIGHT = Sight.build([]).arrays
#: No tether segments to cover (an untethered search never reads them).
_NO_COVER = np.zeros((2, 0))
#: No tether robot standing still counted exactly (:attr:`SafeIntervalPlanner._standing`).
_NO_STANDING = np.zeros((0, 6))
#: Kept below the certified reach of a robot standing still, against round-off [m].
STANDING_SLACK = 1e-9
#: An edge's merged forbidden departures as the search reads them: the edge cache's
#: pool of interval starts and ends, and the edge's first and end rows in it.
_Forbidden = tuple[np.ndarray, np.ndarray, int, int]


@dataclass
class EdgeProfiles:
    """Closed-form motion profiles of a graph's edges under one set of limits, lazily."""

    graph: VisibilityGraph
    limits: KinematicLimits
    _durations: sp.csr_matrix | None = field(default=None, repr=False)
    _to_go: dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    _all: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        nnz = self.graph.adjacency.nnz
        z7 = (np.zeros((nnz, 7)) for _ in range(5))
        #: every edge's profile in CSR order, the rows of a vertex filled when
        #: :meth:`ensure` builds its block (``built``)
        self.table = ProfileTable(np.zeros(nnz), np.zeros(nnz), *z7)
        self.built = np.zeros(self.graph.n_vertices, dtype=np.bool_)

    def ensure(self, u: int) -> None:
        """Build the profiles of the :data:`PROFILE_BLOCK` vertices around ``u`` if not yet.

        One vectorised pass for the block, the same numbers as row by row (the
        arithmetic is elementwise), into :attr:`table`.
        """
        if self.built[u]:
            return
        ptr = self.graph.adjacency.indptr
        lo = u - u % PROFILE_BLOCK
        hi = min(lo + PROFILE_BLOCK, self.graph.n_vertices)
        a, b = int(ptr[lo]), int(ptr[hi])
        block = ProfileTable.build(self.graph.adjacency.data[a:b], self.limits)
        for mine, got in zip(self.table.columns, block.columns, strict=True):
            mine[a:b] = got
        self.built[lo:hi] = True

    def row(self, u: int) -> ProfileTable:
        """Profiles of the edges out of ``u``, in neighbour order (views of :attr:`table`)."""
        self.ensure(u)
        ptr = self.graph.adjacency.indptr
        return self.table.rows(int(ptr[u]), int(ptr[u + 1]))

    def durations(self) -> np.ndarray:
        """The motion time of every edge, in CSR order [s] (cached: read only).

        The closed form without the phase tables: the same numbers as the rows'
        durations (a test checks), without building the rows.
        """
        if self._all is None:
            self._all = rest_to_rest_durations(self.graph.adjacency.data, self.limits)
        return self._all

    def time_to_go(self, goal: int) -> np.ndarray:
        """(n,) least motion time from each vertex to ``goal``, alone [s] (cached: read only).

        Dijkstra over the rest-to-rest edge times (stops at vertices).
        """
        got = self._to_go.get(goal)
        if got is None:
            adj = self.durations_graph()
            got = np.asarray(csgraph.dijkstra(adj, directed=False, indices=goal))
            self._to_go[goal] = got
        return got

    def durations_graph(self) -> sp.csr_matrix:
        """The graph weighted by motion time, shrunk by 1e-9 (a safe heuristic) [s]."""
        if self._durations is None:
            adj = self.graph.adjacency.copy()
            adj.data = self.durations() * (1.0 - 1e-9)
            self._durations = adj
        return self._durations


def certification_margin(
    v_i: float | np.ndarray,
    v_j: np.ndarray | None,
    a_i: float | np.ndarray,
    a_j: np.ndarray | None,
    headway: float,
) -> np.ndarray:
    """Separation kept beyond r_i + r_j + clearance so that the checker can certify it [m].

    The independent checker (:mod:`planner.verify`) subtracts the bow
    (a_i + a_j) * VERIFY_DT^2 / 8 between its samples; with a headway, or
    without the accelerations ``a_j``, its braking room allows for
    (v_i + v_j) * VERIFY_DT / 2 of motion instead. Plus :data:`CERT_MARGIN`.
    """
    if a_j is not None and headway <= 0:
        return (a_i + np.asarray(a_j)) * VERIFY_DT**2 / 8 + CERT_MARGIN
    assert v_j is not None
    return (v_i + np.asarray(v_j)) * VERIFY_DT / 2 + CERT_MARGIN


class _SearchArrays:
    """The compiled search's arrays (:func:`planner.search_loop.run`), grown on demand."""

    def __init__(self, n_intervals: int, room: int) -> None:
        self.s_int = np.zeros((room, 2), dtype=np.int64)  # vertex, interval index
        self.s_flt = np.zeros((room, 2))  # arrival, departure from the parent
        self.s_par = np.zeros(room, dtype=np.int64)
        self.s_lazy = np.zeros((room, 3), dtype=np.int64)  # lazy rows: first, next, end
        self.s_turn = np.full(room, -1, dtype=np.int64)  # first turn row (-1: not yet)
        self.hk = np.zeros(2 * room)
        self.hw = np.zeros(2 * room, dtype=np.int64)
        self.hh = np.zeros(2 * room)
        self.hi = np.zeros((2 * room, 3), dtype=np.int64)
        self.lz_flt = np.zeros((8 * room, 2))
        self.lz_int = np.zeros((8 * room, 2), dtype=np.int64)
        self.turns = np.zeros(8 * room)
        self.best = np.full(n_intervals, np.inf)
        self.closed = np.zeros(n_intervals, dtype=np.bool_)

    @property
    def states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.s_int, self.s_flt, self.s_par, self.s_lazy, self.s_turn

    @property
    def heap(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.hk, self.hw, self.hh, self.hi

    @property
    def lazy(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lz_flt, self.lz_int

    def grow(self) -> None:
        """Double every array the loop fills (states, heap, lazy rows)."""
        for name in (
            "s_int",
            "s_flt",
            "s_par",
            "s_lazy",
            "hk",
            "hw",
            "hh",
            "hi",
            "lz_flt",
            "lz_int",
        ):
            setattr(self, name, _doubled(getattr(self, name)))
        self.s_turn = _doubled(self.s_turn, fill=-1)

    def add_turns(self, sid: int, times: np.ndarray, regs: np.ndarray) -> None:
        """Record state ``sid``'s turn times (one per neighbour of its vertex)."""
        at = int(regs[search_loop.R_TURNS])
        while at + len(times) > len(self.turns):
            self.turns = _doubled(self.turns)
        self.turns[at : at + len(times)] = times
        self.s_turn[sid] = at
        regs[search_loop.R_TURNS] = at + len(times)

    def reconstruct(self, sid: int) -> tuple[list[int], list[float]]:
        """(vertex sequence, departure time of each segment) of the plan ending at ``sid``."""
        verts: list[int] = []
        deps: list[float] = []
        while sid >= 0:
            verts.append(int(self.s_int[sid, 0]))
            parent = int(self.s_par[sid])
            if parent >= 0:
                deps.append(float(self.s_flt[sid, 1]))
            sid = parent
        return verts[::-1], deps[::-1]


def _doubled(a: np.ndarray, fill: float = 0) -> np.ndarray:
    """``a`` with twice its rows, the new ones ``fill``."""
    out = np.full((2 * len(a), *a.shape[1:]), fill, dtype=a.dtype)
    out[: len(a)] = a
    return out


@dataclass
class SafeIntervalPlanner:
    """Plans one robot against fixed traffic.

    Attributes:
        graph: the robot's visibility graph.
        limits: its kinematic limits.
        traffic: timed motions of robots it must avoid.
        separation: (R,) required centre distance to each traffic robot [m].
        tether: (R,) True for robots it must stay in communication range of
            (at least one of them at every instant); all False disables.
        comm_range: communication range [m].
        robot: robot name for error messages.
        turn_limits: in-place turn limits of a robot that must face its
            direction of travel (``None``: turns are free).
        start_yaw: heading at the start [rad].
        profiles: the graph's edge profiles under ``limits`` (robots sharing the
            graph and the limits can share them); made if not given.
        headway: time headway [s]: braking room, ``headway * v`` ahead of a
            robot moving at speed v (up to the end of its segment, where it
            stops anyway), stays the separation away from the others: the
            robot keeps it clear of everyone, and keeps clear of the traffic
            robots' own (:meth:`planner.traffic.Traffic.fronts`), so that
            either can brake for the other stopping dead; 0 disables.
        sight: obstacles that block communication (``line_of_sight``), inflated
            for the motion between samples (:func:`sight_model`); the tether
            then needs range and line of sight.
        sight_standing: the same for a robot standing at a vertex (inflated
            for the other robots' motion only); ``sight`` if not given.
        sight_exact: the same for a robot standing at a vertex and a tether
            robot standing still (:attr:`_standing`; inflated by
            :func:`exact_sight_margin`, a few micrometres); with line of sight,
            robots standing still are counted exactly only when it and
            ``sight_swept`` are given.
        sight_swept: the same for a robot on a piece of an edge and a tether
            robot standing still, every link between them (the triangle they
            sweep) clear of it (inflated by :func:`swept_sight_margin`, 2.5 mm
            at 1 m/s).
        others_vmax: (R,) speed limits of the traffic robots [m/s], for the
            certification margin with a headway (the checker's braking room
            allows for (v_i + v_j) * VERIFY_DT / 2 of motion between samples);
            their fastest planned speeds if not given.
        others_amax: (R,) acceleration limits of the traffic robots [m/s^2], for
            the certification margin (the independent checker subtracts the bow
            (a_i + a_j) * VERIFY_DT^2 / 8 between samples); without them, or with
            a headway, the margin is the speed allowance above.
        exact_standing: with a tether, count a tether robot standing at a
            waypoint (its start until it leaves, a wait, its final position from
            its arrival) in range exactly, with no arc-table margin: those
            positions and times are exact (:attr:`_standing`). Needs
            ``others_amax``, and with line of sight ``sight_exact`` and
            ``sight_swept``.
        delay_tolerance: a plan is accepted once its delay is within this fraction
            of the least delay still possible (:data:`DELAY_TOLERANCE`; 0: earliest
            arrival).

    With turns, a search state keeps the SIPP key (vertex, safe interval) and
    the minimum wait before leaving a vertex depends on the heading it was
    reached with; the search stays sound (every plan is feasible) but is no
    longer guaranteed earliest-arrival.
    """

    graph: VisibilityGraph
    limits: KinematicLimits
    traffic: Traffic
    separation: np.ndarray
    tether: np.ndarray
    comm_range: float
    robot: str = ""
    turn_limits: KinematicLimits | None = None
    start_yaw: float = 0.0
    profiles: EdgeProfiles | None = field(default=None, repr=False)
    headway: float = 0.0
    sight: Sight | None = field(default=None, repr=False)
    sight_standing: Sight | None = field(default=None, repr=False)
    sight_exact: Sight | None = field(default=None, repr=False)
    sight_swept: Sight | None = field(default=None, repr=False)
    others_vmax: np.ndarray | None = None
    others_amax: np.ndarray | None = None
    delay_tolerance: float = DELAY_TOLERANCE
    #: ties of the search go first to states that can wait until it is time to go on;
    #: None: with a tether only (see :meth:`plan`)
    wait_ties: bool | None = None
    #: count a tether robot standing still in range exactly (see :attr:`_standing`)
    exact_standing: bool = False
    edge_evaluations: int = 0

    def __post_init__(self) -> None:
        self._profiles = self.profiles or EdgeProfiles(self.graph, self.limits)
        self._tethered = bool(np.any(self.tether)) and len(self.traffic) > 0
        # the tether robots' segments only: the others never count for the tether
        self._tether_traffic = self.traffic.only(self.tether) if self._tethered else self.traffic
        peaks = self.traffic.peak_speeds
        vmax_others = float(peaks.max()) if len(peaks) else 0.0
        # arc-table widening of other robots' in-range intervals (tether), as distance
        self._table_margin = 2.0 * vmax_others * TABLE_DT
        # the range a tether robot must be within, less that margin (0: not a tether)
        self._reach = np.where(self.tether, self.comm_range - self._table_margin, 0.0)
        # separation kept beyond the required one so that the independent checker, which
        # samples every VERIFY_DT and allows for the motion in between, can certify it
        others_v = self.others_vmax
        if others_v is None and (self.others_amax is None or self.headway > 0):
            others_v = peaks
        cert = certification_margin(
            self.limits.max_velocity,
            others_v,
            self.limits.max_acceleration,
            self.others_amax,
            self.headway,
        )
        self._sep_cert = np.where(self.separation > 0, self.separation + cert, 0.0)
        # where each traffic robot stays for good, and from when
        self._parked = self.traffic.parked
        self._h = np.zeros(self.graph.n_vertices)  # time to go, set by plan()
        self._before = np.inf  # the bound of the search running (plan()), else inf
        # the edge cache, per edge in CSR order: the departure time from which its
        # forbidden departures are exact (inf: not evaluated), and the rows of those
        # merged departures in the pool (starts, ends; the first _pool_n rows used)
        adj = self.graph.adjacency
        self._indptr = adj.indptr.astype(np.int64)
        self._valid = np.full(adj.nnz, np.inf)
        self._first = np.zeros(adj.nnz, dtype=np.int64)
        self._end = np.zeros(adj.nnz, dtype=np.int64)
        self._pool = np.empty((2, 256))
        self._pool_n = 0

    # -- safe intervals -------------------------------------------------
    def vertex_intervals(self, v: int) -> np.ndarray:
        """Safe (and, with a tether, connected) intervals of standing at vertex ``v``."""
        ptr, rows = self._interval_table
        return rows[ptr[v] : ptr[v + 1]]

    @cached_property
    def _interval_table(self) -> tuple[np.ndarray, np.ndarray]:
        """Every vertex's safe intervals in one vectorised pass, as one table.

        Returns:
            (each vertex's first row, and the end (n + 1,); the intervals (m, 2),
            by vertex, then start).
        """
        pts = self.graph.points
        n = len(pts)
        pi, _, occ = self.traffic.occupancy(pts, self._sep_cert)
        groups, bad = [pi], [occ]
        if self._tethered:
            tt = self._tether_traffic
            ni, seg, a_lo, a_hi = tt.point_arc_ranges(pts, self._reach)
            standing = self.sight_standing or self.sight
            if standing is not None:
                vis, a_lo, a_hi = self._visible(pts[ni], seg, a_lo, a_hi, standing, tt)
                ni, seg = ni[vis], seg[vis]
            near = tt.arc_times(seg, a_lo, a_hi)
            si, windows = self._standing_near(pts)
            if len(si):
                ni, near = np.concatenate([ni, si]), np.concatenate([near, windows])
            gi, gaps = grouped_gaps(ni, near, n, lo=0.0)
            groups.append(gi)
            bad.append(gaps)
        gi, safe = grouped_gaps(np.concatenate(groups), np.concatenate(bad), n, lo=0.0)
        order = np.lexsort((safe[:, 0], gi))
        gi = gi[order]
        ptr = np.searchsorted(gi, np.arange(n + 1)).astype(np.int64)
        return ptr, np.ascontiguousarray(safe[order], dtype=float).reshape(-1, 2)

    @cached_property
    def _standing(self) -> np.ndarray:
        """(S, 6) tether robots standing still: x, y, from, until [s], robot, reach [m].

        At its start from 0 until it leaves (for good when it never moves), at
        each waypoint it waits at, from its arrival until it leaves, and at its
        final position from its arrival on: there a robot's position is its
        waypoint exactly (:meth:`planner.timing.TimedPath.position`), at
        exactly those times, so whatever lies within the range of it less the
        checker's bow, (a + a_j) VERIFY_DT^2 / 8 (a few micrometres:
        :func:`planner.verify.verify_samples` certifies links step by step),
        is in range, with no arc-table margin (the in-range times elsewhere
        come from arc tables, one step wide, hence the margin on the range:
        :attr:`_reach`). Goals placed just inside the range of each other
        then connect. With line of sight (since stop 39), a vertex also needs
        its link to the robot clear of :attr:`sight_exact` (the obstacles
        grown by a few micrometres), and a piece of an edge every link from
        the robot to it clear of :attr:`sight_swept` (grown by the most a
        link's end moves within half of the checker's step). None without
        :attr:`exact_standing`, a tether or ``others_amax``, or with line of
        sight but without those two.
        """
        if (
            not self.exact_standing
            or not self._tethered
            or (self.sight is not None and (self.sight_exact is None or self.sight_swept is None))
            or self.others_amax is None
        ):
            return _NO_STANDING
        rows: list[tuple[float, ...]] = []
        for r in np.flatnonzero(self.tether).tolist():
            path = self.traffic.paths[r]
            reach = self._exact_reach(r)
            wp = path.waypoints
            if len(path.profiles) == 0:
                rows.append((wp[0, 0], wp[0, 1], 0.0, np.inf, r, reach))
                continue
            # at each waypoint from its arrival (0 at the start) until it leaves
            # (for good at the last): the waits of zero length add nothing
            since = np.concatenate([[0.0], path.arrivals])
            until = np.concatenate([path.departures, [np.inf]])
            for k in np.flatnonzero(until > since).tolist():
                rows.append((wp[k, 0], wp[k, 1], float(since[k]), float(until[k]), r, reach))
        return np.array(rows, dtype=float).reshape(-1, 6)

    def _exact_reach(self, r: int) -> float:
        """The range of tether robot ``r`` standing still, less the checker's bow [m].

        (a + a_r) VERIFY_DT^2 / 8, and :data:`STANDING_SLACK` against round-off.
        """
        assert self.others_amax is not None
        bow = (self.limits.max_acceleration + float(self.others_amax[r])) * VERIFY_DT**2 / 8
        return self.comm_range - bow - STANDING_SLACK

    def _start_kept_by_standing(self, start: int) -> float | None:
        """When the last tether robot keeping the start in range leaves its own start.

        The tether robots whose starts lie within their exact reach
        (:meth:`_exact_reach`) of the robot's start keep it in range while they
        stand there; None when there are none, or robots standing still are
        not counted exactly (:attr:`_standing`): the start is then out of
        range whatever their timing. (Not read from :attr:`_standing`'s rows:
        those leave out a robot that leaves its start at once, a wait of zero
        length, which is the case to tell.)
        """
        if not len(self._standing):
            return None
        here = self.graph.points[start]
        leaves = [
            float(path.departures[0])
            for r, path in enumerate(self.traffic.paths)
            if self.tether[r]
            and len(path.profiles)
            and np.linalg.norm(path.waypoints[0] - here) <= self._exact_reach(r)
            and self._seen_exactly(here[None], path.waypoints[:1]).all()
        ]
        return max(leaves) if leaves else None

    def _seen_exactly(self, pts: np.ndarray, at: np.ndarray) -> np.ndarray:
        """(k,) whether the links from ``pts`` to ``at`` (k, 2 each) clear :attr:`sight_exact`.

        All True without line of sight.
        """
        if self.sight is None or not len(pts):
            return np.ones(len(pts), dtype=bool)
        sight = self.sight_exact
        assert sight is not None
        z = np.zeros(len(pts))
        unit = np.tile([1.0, 0.0], (len(pts), 1))
        vis, _, _ = kernels.sight_pieces(
            np.ascontiguousarray(pts, dtype=float), np.ascontiguousarray(at, dtype=float), unit,
            z, z, z, *sight.arrays,
        )  # fmt: skip
        out = np.zeros(len(pts), dtype=bool)
        out[vis] = True
        return out

    def _standing_near(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The points in range of a robot standing still (:attr:`_standing`), and when.

        Only those the arc tables' ranges may miss (from the margin-reduced
        reach on, less a nanometre): the others are in range at those times
        already; with line of sight all of them, since the arc tables' ranges
        see past obstacles grown by their margin (:attr:`sight_standing`).

        Returns:
            (point index (k,), in-range window (k, 2) [s]).
        """
        rows = self._standing
        if not len(rows):
            return np.zeros(0, dtype=np.int64), np.zeros((0, 2))
        d = np.linalg.norm(pts[:, None, :] - rows[None, :, :2], axis=-1)
        reach = self._reach[rows[:, 4].astype(np.int64)] if self.sight is None else 0.0
        i, k = np.nonzero((d <= rows[:, 5]) & (d >= reach - 1e-9))
        seen = self._seen_exactly(pts[i], rows[k, :2])
        return i[seen].astype(np.int64), rows[k[seen], 2:4]

    @cached_property
    def _free_from(self) -> np.ndarray:
        """(n,) per vertex: the time from which standing there is safe (and connected) for good."""
        ptr, rows = self._interval_table
        out = np.full(len(ptr) - 1, np.inf)
        some = np.flatnonzero(ptr[1:] > ptr[:-1])
        last = ptr[some + 1] - 1
        good = np.isinf(rows[last, 1])
        out[some[good]] = rows[last[good], 0]
        return out

    def edge_forbidden(self, u: int, v: int, t_from: float = 0.0) -> np.ndarray:
        """Merged departure times ≥ ``t_from`` from ``u`` at which moving to ``v`` is not allowed.

        A query evaluates, in one batch, up to :data:`BATCH` edges
        out of ``u`` not yet evaluated: ``u → v`` and those most likely to be
        needed next (least time via them to the goal). Traffic segments left
        for good before ``t_from``, and encounters
        that could only matter for earlier departures, are skipped, so the
        result is exact for departures at or after ``t_from`` only (before it,
        it may miss intervals, or hold spurious ones); a later query from an
        earlier time evaluates again.
        """
        starts, ends, a, b = self._forbidden_at(
            u, int(np.flatnonzero(self.graph.neighbors(u)[0] == v)[0]), t_from
        )
        return np.array([starts[a:b], ends[a:b]], dtype=float).reshape(2, -1).T

    def _forbidden_at(self, u: int, pos: int, t_from: float) -> _Forbidden:
        """:meth:`edge_forbidden` of the edge to ``u``'s neighbour number ``pos``.

        As the search reads it: (starts, ends, first row, end row) of the merged
        intervals in the cache's pool.
        """
        e = int(self._indptr[u]) + pos
        if self._valid[e] > t_from:
            self._evaluate_from(u, pos, t_from)
        return self._pool[0], self._pool[1], int(self._first[e]), int(self._end[e])

    def durations_from(self, u: int) -> np.ndarray:
        """Motion time of every edge out of ``u`` (in neighbour order) [s]."""
        return self.profiles_from(u).duration

    def profiles_from(self, u: int) -> ProfileTable:
        """Closed-form motion profiles of every edge out of ``u`` (neighbour order)."""
        return self._profiles.row(u)

    def time_to_go(self, goal: int) -> np.ndarray:
        """(n,) least motion time from each vertex to ``goal`` alone, stops at vertices [s]."""
        return self._profiles.time_to_go(goal)

    def _evaluate_from(self, u: int, pos: int, t_from: float) -> None:
        """Evaluate edges out of ``u`` (``pos`` among them) from ``t_from`` on, into the cache.

        :func:`planner.search_loop.evaluate`, which the compiled search calls
        itself; here for :meth:`edge_forbidden` (and the tests' Python loop).
        """
        self._profiles.ensure(u)
        ev = self._evaluation()
        while True:
            edges = (self._valid, self._first, self._end, self._pool)
            n_ev, rows = search_loop.evaluate(
                u, pos, float(t_from), self._indptr, self._neighbours, self._h, edges,
                self._pool_n, ev,
            )  # fmt: skip
            if n_ev >= 0:
                break
            self._grow_pool(rows)
        self.edge_evaluations += n_ev
        self._pool_n = rows

    def _grow_pool(self, rows: int) -> None:
        """Room for ``rows`` rows in the edge cache's pool (at least doubled)."""
        m = self._pool_n
        grown = np.empty((2, max(2 * self._pool.shape[1], rows)))
        grown[:, :m] = self._pool[:, :m]
        self._pool = grown

    def _evaluation(self) -> search_loop.Evaluation:
        """What a batch evaluation needs (:data:`planner.search_loop.Evaluation`)."""
        tr, teth, sight = self.traffic, self._tether_traffic, self.sight
        separation = (
            BLOCK_TIME,
            self._sep_cert,
            *self._parked,
            float(self.headway),
            tr.columns,
            tr._tables,
            tr.fronts(self.headway),
        )
        tether = (
            bool(len(tr.seg_len)),
            self._tethered,
            float(self.limits.max_velocity),
            2 * TETHER_MARGIN,
            self._reach,
            teth.columns,
            teth.seg_cover if self._tethered else _NO_COVER,
            sight is not None,
            _NO_SIGHT if sight is None else sight.arrays,
            self._standing,
            _NO_SIGHT if self.sight_swept is None else self.sight_swept.arrays,
        )
        prof = self._profiles
        return (
            self.graph.points,
            self.graph.adjacency.data,
            prof.table.columns,
            prof.built,
            self._before,
            BATCH,
            separation,
            tether,
        )

    def _visible(
        self,
        p: np.ndarray,
        seg: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        sight: Sight,
        traffic: Traffic | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The parts of arc ranges [lo, hi] on segments of ``traffic`` seen from points ``p``.

        See :func:`planner.kernels.sight_pieces`.

        Returns:
            (index of the input row of each piece, piece lo, piece hi).
        """
        tr = self.traffic if traffic is None else traffic
        return kernels.sight_pieces(
            p, tr.seg_a[seg], tr._seg_dirs[seg], tr.seg_len[seg], lo, hi,
            sight.vertices, sight.count, sight.normals, sight.centroid, sight.box, sight.radius,
        )  # fmt: skip

    def _turns(self, u: int, came_from: int, to: np.ndarray) -> np.ndarray:
        """Turn times at ``u`` reached from ``came_from`` (-1: the start) towards ``to`` [s]."""
        if self.turn_limits is None:
            return np.zeros(len(to))
        pts = self.graph.points
        yaw_in = self.start_yaw if came_from < 0 else heading(pts[came_from], pts[u])
        return np.array(
            [turn_duration(yaw_in, heading(pts[u], pts[w]), self.turn_limits) for w in to.tolist()]
        )

    # -- search ------------------------------------------------------------
    def plan(
        self,
        start: int,
        goal: int,
        max_states: int = 200_000,
        before: float = np.inf,
        deadline: float = np.inf,
        max_evaluations: float = np.inf,
        release: float = 0.0,
    ) -> tuple[list[int], list[float]]:
        """A plan from ``start`` (at t=0) to ``goal`` (staying forever).

        Earliest-arrival with ``delay_tolerance`` 0; otherwise its delay over the
        time alone on the graph is at most ``1 + delay_tolerance`` times the least
        delay of any plan.

        Args:
            start: start vertex.
            goal: goal vertex.
            max_states: give up after this many search states.
            before: only a plan arriving before this time is wanted [s]: the
                search stops as soon as its lower bound reaches it.
            deadline: give up at this ``time.perf_counter()`` time.
            max_evaluations: give up after this many edge evaluations.
            release: the robot stays at its start until this time [s] (an
                order held back for a later robot, :meth:`planner.orders.OrderSearch._held_orders`).

        Returns:
            (vertex sequence, departure time of each segment [s]).

        Raises:
            PlanningFailed: no collision-free (and connected) plan exists on this
                graph (arriving before ``before``).
        """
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
        settle = float(goal_iv[-1, 0])
        h0 = release + float(hv[start])  # delays are counted from the release
        iv_ptr, iv = self._interval_table
        timed = deadline < np.inf
        turns = self.turn_limits is not None
        graph = (self._indptr, self._neighbours, self._durations, hv, iv_ptr, iv)
        room_needed = (
            int(np.diff(self._indptr).max(initial=0)),
            int(np.diff(iv_ptr).max(initial=0)),
        )
        iparams = np.array(
            [start, goal, max_states, turns, wait_aware, timed, TICK_POPS, *room_needed],
            dtype=np.int64,
        )
        fparams = np.array(
            [settle, h0, self.delay_tolerance, before, max_evaluations, release], dtype=float
        )
        free_from = self._free_from if wait_aware else np.zeros(g.n_vertices)
        room = _SearchArrays(len(iv), SEARCH_ROOM)
        # the start state: (vertex, interval, arrival 0, no parent); the heap item (key,
        # 1 if it must wait longer than it can (tethered only), time to go, kind 0 (a
        # state; 1: a lazy edge), state, neighbour position of a lazy edge)
        room.s_int[0] = start, 0
        room.s_par[0] = -1
        room.best[iv_ptr[start]] = 0.0
        room.hk[0], room.hh[0] = max(h0, settle), float(hv[start])
        room.hi[0] = 0, 0, -1
        regs = np.zeros(search_loop.N_REGS, dtype=np.int64)
        regs[search_loop.R_STATES] = regs[search_loop.R_HEAP] = 1
        regs[search_loop.R_FOUND] = -1
        out = np.zeros(3, dtype=np.int64)
        # while it runs, departures that cannot lead to a plan before the bound are
        # forbidden instead of evaluated (kernels.batch_forbidden): the cache then holds
        # them, and is emptied after it
        self._before = before
        ev = self._evaluation()
        try:
            while True:
                regs[search_loop.R_EVALS] = self.edge_evaluations
                regs[search_loop.R_POOL] = self._pool_n
                status = search_loop.run(
                    graph,
                    (self._valid, self._first, self._end, self._pool),
                    iparams,
                    fparams,
                    free_from,
                    room.states,
                    room.heap,
                    room.lazy,
                    room.turns,
                    (room.best, room.closed),
                    regs,
                    out,
                    ev,
                )
                # what its evaluations did
                self.edge_evaluations = int(regs[search_loop.R_EVALS])
                self._pool_n = int(regs[search_loop.R_POOL])
                if status in (search_loop.FOUND, search_loop.EXHAUSTED):
                    break
                if status == search_loop.TOO_LATE:
                    raise PlanningFailed(self.robot, f"it cannot arrive before {before:.3f} s")
                if status == search_loop.GAVE_UP:
                    raise SearchGaveUp(
                        self.robot,
                        f"its search gave up after {max_evaluations:.0f} edge evaluations",
                    )
                if timed and time.perf_counter() > deadline:
                    raise OutOfTime(self.robot, "its search ran out of the time budget")
                if status == search_loop.PROFILES:
                    self._profiles.ensure(int(out[0]))
                elif status == search_loop.POOL:
                    self._grow_pool(int(out[0]))
                elif status == search_loop.TURNS:
                    sid = int(out[0])
                    u, parent = int(room.s_int[sid, 0]), int(room.s_par[sid])
                    to = g.neighbors(u)[0]
                    came = int(room.s_int[parent, 0]) if parent >= 0 else -1
                    room.add_turns(sid, self._turns(u, came, to), regs)
                elif status == search_loop.GROW:
                    room.grow()
            sid = int(out[0])
            if sid >= 0:
                return room.reconstruct(sid)
            if before < np.inf and regs[search_loop.R_HEAP] == 0:
                # departures past the horizon never became states: running out of them
                # shows that no plan arrives before the bound (maybe none at all)
                raise PlanningFailed(self.robot, f"it cannot arrive before {before:.3f} s")
            raise self._no_path()
        finally:
            if before < np.inf:
                self._before = np.inf
                self._valid[:] = np.inf
                self._pool_n = 0  # every row is stale

    def _no_path(self) -> PlanningFailed:
        """The failure of a search that ran out of states to explore."""
        return PlanningFailed(
            self.robot,
            "no collision-free"
            + (" and connected" if self._tethered else "")
            + " path to the goal exists on the visibility graph given the robots planned before it",
        )

    def _search_setup(
        self, start: int, goal: int, before: float, release: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The checks before a search; sets the time to go.

        Returns:
            (the goal's safe intervals, the time to go from each vertex).
        """
        start_iv = self.vertex_intervals(start)
        if len(start_iv) == 0 or start_iv[0, 0] > 0.0:
            leaves = self._start_kept_by_standing(start)
            if leaves is not None:
                # not its position but the timing: held at their starts, the robots
                # before it would keep it in range (planner.orders' held orders)
                raise LeftTooSoon(
                    self.robot,
                    "at t=0 its start is in communication range of robots planned before "
                    "it only while they stand at their starts, and the last of them "
                    f"leaves at {leaves:.3f} s: it could set off if they waited there",
                )
            raise EndpointFailed(self.robot, self._why_start_unsafe(start))
        if start_iv[0, 1] < release:
            raise PlanningFailed(
                self.robot,
                f"it cannot wait at its start until its release at {release:.3f} s "
                f"(only until {start_iv[0, 1]:.3f} s)",
            )
        goal_iv = self.vertex_intervals(goal)
        if not (len(goal_iv) and np.isinf(goal_iv[-1, 1])):
            raise EndpointFailed(self.robot, self._why_goal_unsafe(goal))
        # time-to-go alone on the graph (rest-to-rest segments, no waits): admissible
        # and consistent, and much tighter than the straight-line time
        hv = self._h = self.time_to_go(goal)
        if not np.isfinite(hv[start]):
            raise PlanningFailed(self.robot, "the goal is not reachable in the free space")
        if max(release + float(hv[start]), float(goal_iv[-1, 0])) >= before:
            # no plan arrives before the goal is free for good, nor faster than alone
            raise PlanningFailed(self.robot, f"it cannot arrive before {before:.3f} s")

        return goal_iv, hv

    @cached_property
    def _neighbours(self) -> np.ndarray:
        """The graph's CSR neighbour indices as int64."""
        return self.graph.adjacency.indices.astype(np.int64)

    @cached_property
    def _durations(self) -> np.ndarray:
        """The motion time of every edge, in CSR order [s]."""
        return self._profiles.durations()

    def _margin_only(self, point: np.ndarray, t: float) -> str:
        """Why a robot near ``point`` at time ``t`` blocks it, when it is not truly too close.

        For the error message: when every robot closer than the certified
        separation is still the required one away, the gap is only the planner's
        certification margin, and the note says how far to move (empty otherwise).
        """
        far, margin = np.inf, 0.0
        for j, path in enumerate(self.traffic.paths):
            if self.separation[j] <= 0:
                continue
            d = float(np.linalg.norm(path.position(np.array([t]))[0] - point))
            if d < self._sep_cert[j] - 1e-12:
                if d < self.separation[j] - 1e-9:
                    return ""  # truly within the separation
                far = min(far, d - self.separation[j])
                margin = max(margin, self._sep_cert[j] - self.separation[j])
        if not np.isfinite(far):
            return ""
        return (
            f": it is {max(far, 0.0):.4f} m beyond r_i + r_j + clearance there, within the "
            f"planner's certification margin of {margin:.4f} m (the separation is certified "
            f"on samples {VERIFY_DT * 1000:g} ms apart, allowing for the motion in between); "
            "place "
            f"them at least {margin - far + 1e-4:.4f} m further apart"
        )

    def _why_start_unsafe(self, start: int) -> str:
        """Why the robot cannot stand at its start at t=0 (for the error message)."""
        pt = self.graph.points[start][None]
        _, _, occ = self.traffic.occupancy(pt, self._sep_cert)
        if len(occ) and np.any((occ[:, 0] <= 0.0) & (occ[:, 1] > 0.0)):
            return "its start is within the separation of another robot at t=0" + (
                self._margin_only(pt[0], 0.0)
            )
        sight = " (with line of sight)" if self.sight is not None else ""
        return (
            f"at t=0 its start is out of communication range{sight} of every robot planned "
            f"before it that it may stay tethered to (range {self.comm_range:g} m less "
            f"{self._standing_margin()}): with connectivity, each robot "
            "must start in range of an earlier one in the order"
        )

    def _why_goal_unsafe(self, goal: int) -> str:
        """Why the robot can never stay at its goal for good (for the error message)."""
        pt = self.graph.points[goal][None]
        _, _, occ = self.traffic.occupancy(pt, self._sep_cert)
        safe = complement(occ)
        if not (len(safe) and np.isinf(safe[-1, 1])):
            last = max((p.arrival_time for p in self.traffic.paths), default=0.0)
            return (
                "its goal is occupied for good by a robot planned before it (or waiting at "
                "its start)"
            ) + self._margin_only(pt[0], last)
        sight = " or line of sight" if self.sight is not None else ""
        return (
            f"its goal is out of communication range{sight} of every robot planned before it "
            f"once they are at their goals, counting {self._standing_margin()} on the range "
            f"{self.comm_range:g} m; place the goals closer together"
        )

    def _standing_margin(self) -> str:
        """The margin on the range for tether robots standing still, for error messages."""
        rows = self._standing
        if not len(rows):
            return f"the planner's {self._table_margin:.3f} m safety margin"
        gap = float(self.comm_range - rows[:, 5].min())
        return (
            f"the checker's {gap * 1e6:.1f} µm allowance for the motion between its samples "
            f"({VERIFY_DT * 1000:g} ms apart)"
        )


def exact_sight_margin(amax: float) -> float:
    """How far obstacles are grown for links between robots standing still [m].

    The independent checker asks a link to pass every obstacle by as much as
    its ends can move within half a 5 ms step (:data:`VERIFY_DT`): the bow
    a h^2 / 8 for a robot at rest, and a h^2 / 4 more in a step in which it
    arrives or leaves (it moves at most a h^2 / 2 over the step, braking to
    rest or starting from it); so 3 a h^2 / 8 (9.4 µm at 1 m/s^2), with
    ``amax`` the largest acceleration limit of the team, and
    :data:`STANDING_SLACK`.
    """
    return 3.0 * amax * VERIFY_DT**2 / 8 + STANDING_SLACK


def swept_sight_margin(vmax: float) -> float:
    """How far obstacles are grown for the links of a tether robot standing still to a piece [m].

    Within half a 5 ms step (:data:`VERIFY_DT`) a robot moves at most v h / 2
    (2.5 mm at 1 m/s), so a link clear of obstacles grown by that at a sample
    is clear over the half step (the checker's line-of-sight test):
    ``vmax`` the team's top speed, and :data:`STANDING_SLACK`.
    """
    return vmax * VERIFY_DT / 2 + STANDING_SLACK


def sight_model(obstacles: list[np.ndarray], vmax: float) -> tuple[Sight, Sight]:
    """Obstacles for line-of-sight tethers: (moving, standing).

    A link clear of these from the middle of a tether piece is clear from
    wherever on the piece the robot is (moving only), and across an arc-table
    step of the other robot (at most ``vmax``).
    """
    table = 2.0 * vmax * TABLE_DT + 1e-6
    return Sight.build(obstacles, SIGHT_MARGIN + table), Sight.build(obstacles, table)
