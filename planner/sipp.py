"""Safe-interval path planning (SIPP) on a visibility graph in continuous time.

One robot is planned against the timed motions of robots planned before it
(:class:`planner.traffic.Traffic`). A search state is a vertex with one of its
*safe intervals* (maximal time windows during which standing there keeps the
required separation, and, with a tether, communication range to some earlier
robot). Moving along an edge is a Ruckig-timed rest-to-rest segment; the set
of departure times at which that motion would come too close to anyone is
computed in continuous time and the earliest feasible departure is taken.
Successors are evaluated lazily (when popped), which keeps the number of edge
evaluations close to the number of states on the final path.

Continuous-time guarantee: the moving robot is sampled every ``dtau`` along
its segment; between samples it is within ``vmax * dtau / 2`` of a sample,
which is added to the separation (the tether is sampled more coarsely, with
its own bound ``TETHER_MARGIN`` subtracted from the range); the other
robots are handled exactly up to one arc-table step, absorbed in the same way.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from planner.errors import PlanningFailed
from planner.intervals import complement, earliest_free, grouped_gaps, merge
from planner.problem import KinematicLimits
from planner.search import distances_to
from planner.timing import TABLE_DT, heading, segment_duration, segment_profile, turn_duration
from planner.traffic import Traffic
from planner.visibility import VisibilityGraph

#: Extra distance covering motion between samples of the planned robot [m].
SAMPLE_MARGIN = 0.01
#: The same for the communication tether (range is subtracted by it) [m].
TETHER_MARGIN = 0.1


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
    _vcache: dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    _ecache: dict[tuple[int, int], np.ndarray] = field(default_factory=dict, repr=False)
    edge_evaluations: int = 0

    def __post_init__(self) -> None:
        self._tethered = bool(np.any(self.tether)) and len(self.traffic) > 0
        vmax_others = max(
            (float(np.max(q.v0)) for p in self.traffic.paths for q in p.profiles), default=0.0
        )
        # arc-table widening of other robots' intervals, expressed as distance
        self._table_margin = 2.0 * vmax_others * TABLE_DT

    # -- safe intervals -------------------------------------------------
    def vertex_intervals(self, v: int) -> np.ndarray:
        """Safe (and, with a tether, connected) intervals of standing at vertex ``v``."""
        got = self._vcache.get(v)
        if got is not None:
            return got
        pt = self.graph.points[v][None]
        _, _, occ = self.traffic.occupancy(pt, self.separation)
        safe = complement(occ)
        if self._tethered:
            reach = np.where(self.tether, self.comm_range - self._table_margin, 0.0)
            _, _, near = self.traffic.occupancy(pt, reach)
            safe = _intersect(safe, merge(near))
        self._vcache[v] = safe
        return safe

    def edge_forbidden(self, u: int, v: int) -> np.ndarray:
        """Merged departure times from ``u`` at which moving to ``v`` is not allowed."""
        key = (u, v)
        got = self._ecache.get(key)
        if got is not None:
            return got
        self.edge_evaluations += 1
        pu, pv = self.graph.points[u], self.graph.points[v]
        length = float(np.linalg.norm(pv - pu))
        prof = segment_profile(length, self.limits)
        vmax = self.limits.max_velocity
        n = max(int(np.ceil(prof.duration * vmax / (2 * SAMPLE_MARGIN))), 1)
        tau = np.linspace(0.0, prof.duration, n + 1)
        dtau = prof.duration / n
        margin = vmax * dtau / 2 + self._table_margin
        e = (pv - pu) / length if length > 0 else np.zeros(2)
        pts = pu + prof.arc(tau)[:, None] * e
        parts = []
        dist = np.where(self.separation > 0, self.separation + margin, 0.0)
        seg_d = self.traffic.segment_distances(pu, pv) if len(self.traffic.seg_len) else None
        near = self.traffic.near_segments(pu, pv, dist, seg_d)
        if len(near):
            pi, _, occ = self.traffic.occupancy(pts, dist, near)
            parts.append(occ - tau[pi, None] + np.array([-dtau / 2, dtau / 2]))
        if self._tethered:
            # range is metres, not centimetres: a coarser sampling with its own margin
            n_t = max(int(np.ceil(prof.duration * vmax / (2 * TETHER_MARGIN))), 1)
            tau_t = np.linspace(0.0, prof.duration, n_t + 1)
            dtau_t = prof.duration / n_t
            margin_t = vmax * dtau_t / 2 + self._table_margin
            pts_t = pu + prof.arc(tau_t)[:, None] * e
            reach = np.where(self.tether, self.comm_range - margin_t, 0.0)
            near_t = self.traffic.near_segments(pu, pv, reach, seg_d)
            pi, _, inr = self.traffic.occupancy(pts_t, reach, near_t)
            gi, gaps = grouped_gaps(pi, inr, len(pts_t), lo=0.0)
            parts.append(gaps - tau_t[gi, None] + np.array([-dtau_t / 2, dtau_t / 2]))
        forb = merge(np.concatenate(parts)) if parts else np.zeros((0, 2))
        self._ecache[key] = forb
        return forb

    def _turn(self, states: list[tuple[int, int, float, int, float]], sid: int, w: int) -> float:
        """Time to turn at state ``sid``'s vertex towards vertex ``w``."""
        if self.turn_limits is None:
            return 0.0
        u, _, _, parent, _ = states[sid]
        pts = self.graph.points
        yaw_in = self.start_yaw if parent < 0 else heading(pts[states[parent][0]], pts[u])
        return turn_duration(yaw_in, heading(pts[u], pts[w]), self.turn_limits)

    # -- search ------------------------------------------------------------
    def plan(
        self, start: int, goal: int, max_states: int = 200_000
    ) -> tuple[list[int], list[float]]:
        """Earliest-arrival plan from ``start`` (at t=0) to ``goal`` (staying forever).

        Returns:
            (vertex sequence, departure time of each segment [s]).

        Raises:
            PlanningFailed: no collision-free (and connected) plan exists on this graph.
        """
        g = self.graph
        start_iv = self.vertex_intervals(start)
        if len(start_iv) == 0 or start_iv[0, 0] > 0.0:
            raise PlanningFailed(self.robot, "its start is not safe (or not connected) at t=0")
        goal_iv = self.vertex_intervals(goal)
        if not (len(goal_iv) and np.isinf(goal_iv[-1, 1])):
            raise PlanningFailed(self.robot, self._why_goal_unsafe(goal))
        dist_goal = distances_to(g, goal)
        if not np.isfinite(dist_goal[start]):
            raise PlanningFailed(self.robot, "the goal is not reachable in the free space")
        h_cache: dict[int, float] = {}

        def h(v: int) -> float:
            got = h_cache.get(v)
            if got is None:
                got = segment_duration(float(dist_goal[v]), self.limits)
                h_cache[v] = got
            return got

        # states: (vertex, interval index, arrival, parent state, departure from parent)
        states: list[tuple[int, int, float, int, float]] = [(start, 0, 0.0, -1, 0.0)]
        best: dict[tuple[int, int], float] = {(start, 0): 0.0}
        heap: list[tuple[float, float, int, int, int]] = [(h(start), 0.0, 0, 0, -1)]
        # heap item: (f, g, kind, state id or parent id, target vertex for lazy edges)
        closed: set[tuple[int, int]] = set()
        durations: dict[tuple[int, int], float] = {}
        while heap:
            if len(states) > max_states:
                break
            _, _, kind, sid, tgt = heapq.heappop(heap)
            if kind == 0:
                v, ivi, t_arr, _, _ = states[sid]
                if (v, ivi) in closed:
                    continue
                closed.add((v, ivi))
                if v == goal and np.isinf(self.vertex_intervals(v)[ivi, 1]):
                    return self._reconstruct(states, sid)
                nbr, lens = g.neighbors(v)
                for w, ln in zip(nbr.tolist(), lens.tolist(), strict=True):
                    dur = durations.get((v, w))
                    if dur is None:
                        dur = segment_duration(ln, self.limits)
                        durations[(v, w)] = dur
                    arr = t_arr + self._turn(states, sid, w) + dur
                    heapq.heappush(heap, (arr + h(w), arr, 1, sid, w))
                continue
            # lazy edge: evaluate the real earliest arrivals now
            u, ivi, t_arr, _, _ = states[sid]
            e_u = self.vertex_intervals(u)[ivi, 1]
            dur = durations[(u, tgt)]
            forb = self.edge_forbidden(u, tgt)
            t_ready = t_arr + self._turn(states, sid, tgt)
            for j, (s_v, e_v) in enumerate(self.vertex_intervals(tgt)):
                if (tgt, j) in closed:
                    continue
                t_dep = earliest_free(forb, max(t_ready, s_v - dur), min(e_u, e_v - dur))
                if t_dep is None:
                    continue
                arr = t_dep + dur
                if arr < best.get((tgt, j), np.inf) - 1e-12:
                    best[(tgt, j)] = arr
                    states.append((tgt, j, arr, sid, t_dep))
                    heapq.heappush(heap, (arr + h(tgt), arr, 0, len(states) - 1, -1))
        raise PlanningFailed(
            self.robot,
            "no collision-free"
            + (" and connected" if self._tethered else "")
            + " path to the goal exists on the visibility graph given the robots planned before it",
        )

    def _why_goal_unsafe(self, goal: int) -> str:
        """Why the robot can never stay at its goal for good (for the error message)."""
        pt = self.graph.points[goal][None]
        _, _, occ = self.traffic.occupancy(pt, self.separation)
        safe = complement(occ)
        if not (len(safe) and np.isinf(safe[-1, 1])):
            return (
                "its goal is occupied for good by a robot planned before it (or waiting at "
                "its start)"
            )
        return (
            f"its goal is out of communication range of every robot planned before it once "
            f"they are at their goals, counting the planner's {self._table_margin:.3f} m "
            f"safety margin on the range {self.comm_range:g} m; place the goals closer together"
        )

    @staticmethod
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


def _intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection of two merged interval sets."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((0, 2))
    lo = np.maximum(a[:, None, 0], b[None, :, 0])
    hi = np.minimum(a[:, None, 1], b[None, :, 1])
    keep = hi > lo
    out = np.stack([lo[keep], hi[keep]], axis=1)
    return out[np.argsort(out[:, 0])]
