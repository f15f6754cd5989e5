"""Prioritised multi-robot planning with collision avoidance and connectivity.

Collisions are avoided in continuous time.

Robots are planned one by one in a priority order with :mod:`planner.sipp`.
Each robot avoids (a) the timed motions of the robots planned before it,
including the time they wait at their starts and stay at their goals, and
(b) the *protected* starts of the robots planned after it, which are treated
as standing there for good (as in revised prioritised planning: those later
robots can then always wait at their starts). Starts are protected lazily
(:meth:`PrioritizedPlanner.plan_order`): at first none is (robots that never
move always are), so an earlier robot may pass through a later robot's
start, and the later robot must then leave it in time. When a later robot
finds no plan, its start is protected and the order is planned again from
the first earlier robot whose path came within their separation of that
start; when none came near it, or it fails with its start protected, the
order is planned again with every start protected. When a robot
finds no plan on the visibility graph, detour vertices around the starts and
goals near its shortest path are added and the search is repeated, then
around every start and goal; last, the later robots' starts are all ignored
(:data:`PASSES`). A plan without rings that is much later than the robot
alone on a much longer route is searched again with the near rings, for a
plan that cuts the delay enough (:data:`LATE_RETRY`). Three searches have
effort limits: the one without rings when robots parked for good close the
robot's way (:data:`CLOSED_WAY_EVALUATIONS`), the one with rings round
every start and goal (:data:`FULL_RING_EVALUATIONS`), and that search again
(:data:`RETRY_EVALUATIONS`).

Connectivity (``planner.connectivity: true``) is maintained by a *tether*
invariant: the k-th robot in the order must be within communication range of
at least one of the robots planned before it at every instant, while it waits
and while it moves. By induction the communication graph of the whole team is
then connected at every instant (a vertex joined to a connected graph keeps it
connected). The invariant needs an order in which every robot's start is in
range of an earlier robot's start and its goal of an earlier robot's goal, and
robots later in the order can only keep up with those before them, so the
order matters (:mod:`planner.orders` searches it; when no such order exists,
counting only links clear of the searches' line-of-sight margin, it says so
at once, :meth:`planner.orders.OrderSearch.check_tether`). The invariant holds for
any subset of the earlier robots: a robot is first tethered to the
:data:`TETHER_ROBOTS` most often in range of it, one of them in range of its
goal at the end and one of its start (a much cheaper search), and to all of
them only if that fails. A positive
``communication.min_lambda2`` is checked on the finished plan. When no order
works the planner says so.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp

from planner.errors import (
    EndpointFailed,
    LeftTooSoon,
    OutOfTime,
    PlanningFailed,
    SearchGaveUp,
    Unreachable,
)
from planner.geometry import ConfigurationSpace, configuration_space, near_path
from planner.orders import OrderSearch
from planner.plan import Plan, RobotPlan
from planner.problem import KinematicLimits, Problem, RobotSpec
from planner.rounds import COARSE_DT
from planner.search import GraphPath, dijkstra
from planner.sight import Sight, links_blocked
from planner.sipp import (
    EdgeProfiles,
    SafeIntervalPlanner,
    exact_sight_margin,
    sight_model,
    swept_sight_margin,
)
from planner.timing import TimedPath, segment_duration
from planner.traffic import Traffic
from planner.verify import verify_plan
from planner.visibility import (
    BURIED,
    VisibilityGraph,
    segments_blocked_by_groups,
    visibility_graph,
    visibility_matrix,
)

DETOUR_POINTS = 8
#: Detour rings of the ``"near"`` graph: around starts and goals this close to the
#: robot's shortest path [m].
NEAR_DETOURS = 2.5
#: A robot whose clearance to obstacles is relaxed (a replan from a stop point near
#: one) keeps it relaxed only on the first this much of the edges from its start
#: (and to its goal, if that is near one too) [m]; beyond, the nominal clearance.
ESCAPE = 0.3
#: The searches tried for one robot until one succeeds: (detour vertices, ignore the
#: starts of robots planned after it).
PASSES: tuple[tuple[bool | Literal["near"], bool], ...] = (
    (False, False),
    ("near", False),
    (True, False),
    (False, True),
    ("near", True),
    (True, True),
)
#: A robot whose plan without detour rings arrives later than alone by more than this
#: fraction of its solo arrival, on a route longer than its shortest path by more than
#: this fraction of it, is searched again with the rings near its path.
LATE_RETRY = 0.2
#: ... and only a plan cutting its delay by at least this fraction of it is wanted.
RETRY_GAIN = 0.5
#: A robot is first searched tethered to at most this many robots planned before it
#: (those most often in range of it, with one in range of its goal at the end and one of
#: its start when some are: :meth:`PrioritizedPlanner._tether_subset`), then, if that
#: fails, to all of them.
TETHER_ROBOTS = 8
#: A search on the graph with rings round every start and goal (the last resort of a
#: robot) gives up after this many edge evaluations: when it fails it is most often
#: long (the whole graph of 600-1000 vertices explored), and it seldom succeeds where
#: the rings near the robot's path failed.
FULL_RING_EVALUATIONS = 20_000
#: A search without rings for a robot whose way robots parked for good close (it must
#: pass before they park) gives up after this many edge evaluations: such searches
#: succeed within a few thousand or fail after exploring the whole graph (about 15 000
#: on the 265-vertex graphs of 50 robots), and the near rings are tried next.
CLOSED_WAY_EVALUATIONS = 5_000
#: A search again with the near rings for a late robot (:data:`LATE_RETRY`) gives up
#: after this many edge evaluations: the plan in hand is kept (on 50 robots, seed 504,
#: one such search took 46 900 evaluations and 5 s, and found nothing better).
RETRY_EVALUATIONS = 10_000
#: In an order's lazy try (:meth:`PrioritizedPlanner.plan_order`, some later starts not
#: protected), every search of a robot gives up after this many edge evaluations: its
#: failure only sends the order to the fallback (its start protected, or every start),
#: which then searches it again without the limit. Searches that succeed in a lazy try
#: took up to 51 000 evaluations on 50 robots (seeds 500-519); those that fail explore
#: the whole graph, up to 127 000 (seed 507's r41: 4.8 s with the few tethers, 11.7 s
#: with all 41). A search that stops at the limit ends the robot's lazy try: the passes
#: after it (more rings, all tethers) are left to the fallback too (seed 507's r41 tried
#: three more, 5.8 s; the fallback then planned it with the same rings and tethers in
#: 41 000).
LAZY_EVALUATIONS = 60_000


@dataclass
class PrioritizedPlanner(OrderSearch):
    """Plans a team; graphs are built once per distinct robot inflation.

    Attributes:
        problem: the planning problem.
        scenario: scenario name recorded in plans.
        held: robots whose starts every robot planned before them avoids for good,
            as if they never moved (replanning: a stalled robot cannot leave its
            start in time for a robot that would drive over it).
    """

    problem: Problem
    scenario: str = ""
    held: frozenset[str] = frozenset()
    _cspaces: dict[float, ConfigurationSpace] = field(default_factory=dict, repr=False)
    _graphs: dict[tuple[float, bool | str], VisibilityGraph] = field(
        default_factory=dict, repr=False
    )
    _profiles: dict[tuple[int, KinematicLimits], EdgeProfiles] = field(
        default_factory=dict, repr=False
    )
    # per inflation: the centre (index into _detour_centres) of each ring vertex
    _ring_centres: dict[float, np.ndarray] = field(default_factory=dict, repr=False)
    _solo: dict[str, float] = field(default_factory=dict, repr=False)
    _solo_plans: dict[str, RobotPlan] = field(default_factory=dict, repr=False)
    _shortest: dict[str, GraphPath] = field(default_factory=dict, repr=False)
    _blocking: dict[bool, dict[str, int]] = field(default_factory=dict, repr=False)
    _least: dict[str, float] = field(default_factory=dict, repr=False)
    # each robot waiting at its start, one motion per robot: its arc table is built once
    _waiting: dict[str, TimedPath] = field(default_factory=dict, repr=False)
    _links_at_ends: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    # one robot's plan by what it depends on: connectivity, the robot and its release
    # time, the later robots whose starts it protects, and the motions planned before it
    _robot_plans: dict[
        tuple[bool, tuple[str, float], frozenset[str] | None, frozenset[tuple[str, bytes, bytes]]],
        RobotPlan,
    ] = field(default_factory=dict, repr=False)
    # its failures by the same but the protected starts: (those starts, the failure)
    _failed_with: dict[
        tuple[bool, tuple[str, float], frozenset[tuple[str, bytes, bytes]]],
        list[tuple[frozenset[str] | None, PlanningFailed]],
    ] = field(default_factory=dict, repr=False)
    _sight_model: tuple[Sight, Sight] | None = field(default=None, repr=False)
    _sight_still: tuple[Sight, Sight] | None = field(default=None, repr=False)
    # per graph: (point, distance) → the edges passing closer than that to the point
    _blockers: dict[int, dict[tuple[float, float, float], np.ndarray]] = field(
        default_factory=dict, repr=False
    )
    # per graph, robot and set of those (point, distance): whether its start and goal stay
    # joined (the robots parked for good repeat from search to search)
    _open: dict[tuple[int, str, frozenset[tuple[float, float, float]]], bool] = field(
        default_factory=dict, repr=False
    )
    # the work clock: edge evaluations of every search so far, plus one per robot
    # re-planned (machine-independent, unlike wall time; see PlanImprovement._neighbourhoods)
    _work: int = field(default=0, repr=False)
    _clearances: dict[str, dict[str, float]] | None = field(default=None, repr=False)

    @property
    def _clearance(self) -> dict[str, dict[str, float]]:
        """Robot → robot → the clearance the two keep [m] (:meth:`Problem.clearances`)."""
        if self._clearances is None:
            names = self.problem.names
            m = self.problem.clearances()
            self._clearances = {
                a: {b: float(m[i, j]) for j, b in enumerate(names)} for i, a in enumerate(names)
            }
        return self._clearances

    # -- graphs ---------------------------------------------------------------
    def inflation(self, robot: RobotSpec) -> float:
        """Obstacle inflation for a robot: radius + its clearance to obstacles [m]."""
        return robot.radius + self.problem.obstacle_clearance(robot.name)

    def cspace(self, robot: RobotSpec) -> ConfigurationSpace:
        """Configuration space of a robot (shared by robots of equal radius)."""
        return self._cspace_of(round(self.inflation(robot), 12))

    def _cspace_of(self, inflation: float) -> ConfigurationSpace:
        cs = self._cspaces.get(inflation)
        if cs is None:
            w = self.problem.world
            cs = configuration_space(w.size, w.obstacles, inflation)
            self._cspaces[inflation] = cs
        return cs

    def _graph_space(self, robot: RobotSpec) -> ConfigurationSpace:
        """The space a robot's graph is built in: with the nominal clearance always.

        A robot whose clearance to obstacles is relaxed (a replan from a stop point
        near an obstacle, :class:`planner.problem.Relaxed`) keeps it relaxed only on
        the edges from its start and to its goal (:meth:`_relaxed_ends`); until stop
        33 its whole graph was built with it, and its replan hugged the obstacles
        that close all the way (fuzz seed 841: a robot pushed against an obstacle,
        replanned with no clearance, touched it 43 times more over 8 s).
        """
        return self._cspace_of(round(robot.radius + self.problem.settings.clearance, 12))

    def graph(self, robot: RobotSpec, detours: bool | Literal["near"] = False) -> VisibilityGraph:
        """Visibility graph of a robot's radius class.

        Built with the nominal clearance; a robot whose clearance to obstacles is
        relaxed gets its way out added (:meth:`_graph_space`, :meth:`_relaxed_ends`).

        Vertex order: start and goal of each robot of that radius class (in
        scenario order), then obstacle corners, then detour vertices: with
        ``detours=True`` a ring of :data:`DETOUR_POINTS` around every start and
        goal, with ``"near"`` only around those within :data:`NEAR_DETOURS` of
        the robot's own shortest path (a graph of this robot only: the subgraph
        of the one with every ring on those vertices, which is the graph built
        on them, edge for edge, since visibility depends on the two ends only).
        """
        inflation = round(self.inflation(robot), 12)
        key = (inflation, robot.name if detours == "near" else detours)
        g = self._graphs.get(key)
        if g is not None:
            return g
        cs = self._graph_space(robot)
        if detours == "near":
            full = self.graph(robot, True)
            nb = self.graph(robot).n_vertices
            centre = self._ring_centres[inflation]  # of each detour vertex of ``full``
            path = full.points[list(self.shortest_path(robot).vertices)]
            near = near_path(self._detour_centres(), path, NEAR_DETOURS)
            keep = np.concatenate([np.arange(nb), nb + np.flatnonzero(near[centre])])
            adj = full.adjacency[keep][:, keep].tocsr()
            adj.sort_indices()
            g = VisibilityGraph(
                cs,
                full.points[keep],
                tuple(full.kinds[i] for i in keep.tolist()),
                tuple(full.labels[i] for i in keep.tolist()),
                adj,
            )
            self._graphs[key] = g
            return g
        same = [r for r in self.problem.robots if round(self.inflation(r), 12) == inflation]
        pts, kinds, labels = [], [], []
        for r in same:
            pts += [r.start, r.goal]
            kinds += ["start", "goal"]
            labels += [r.name, r.name]
        relaxed = self.problem.obstacle_clearance(robot.name) < self.problem.settings.clearance
        # a relaxed robot's way out: a vertex just outside the nominal clearance (first)
        extra = _escape_points(cs, np.array(pts)) if relaxed else np.zeros((0, 2))
        base = None
        if detours:
            rings, self._ring_centres[inflation] = self._detour_points(robot, cs)
            extra = np.concatenate([extra, rings])
            if not relaxed:
                base = self.graph(robot)  # its edges are this graph's among the same vertices
        g = visibility_graph(cs, np.array(pts), tuple(kinds), tuple(labels), extra, base)  # type: ignore[arg-type]
        if relaxed:
            g = self._relaxed_ends(g, self.cspace(robot))
        self._graphs[key] = g
        return g

    @staticmethod
    def _relaxed_ends(g: VisibilityGraph, relaxed: ConfigurationSpace) -> VisibilityGraph:
        """``g`` with the edges of its starts and goals as seen in the ``relaxed`` space.

        Only those within the nominal clearance of an obstacle: the stop point of
        a robot whose clearance to obstacles is relaxed is, so it has no edges in ``g``
        (built with the nominal clearance): it leaves along an edge of the relaxed
        space, to any vertex of ``g``, and every other edge keeps the nominal
        clearance (the checker holds the plan to the relaxed one throughout).
        """
        ends = np.array([i for i, k in enumerate(g.kinds) if k in ("start", "goal")], dtype=int)
        # those within the nominal clearance (as the replan relaxes it: mrpp_mj.replan)
        ends = ends[g.cspace.point_clearance(g.points[ends]) <= 1e-6]
        if not len(ends):
            return g
        vis = visibility_matrix(g.points[ends], g.points, relaxed.pieces)
        if relaxed.merged_groups:
            ei, vi = np.nonzero(vis)
            bad = segments_blocked_by_groups(
                g.points[ends[ei]], g.points[vi], relaxed.merged_groups
            )
            vis[ei[bad], vi[bad]] = False
        vis[np.arange(len(ends)), ends] = False
        ei, vi = np.nonzero(vis)
        # the edge keeps the nominal clearance from ESCAPE along it on: only its first
        # part may pass closer (a robot may not drive along an obstacle that close)
        a, b = g.points[ends[ei]], g.points[vi]
        length = np.linalg.norm(b - a, axis=1)
        cut = a + (b - a) * (np.minimum(ESCAPE, length) / np.maximum(length, 1e-12))[:, None]
        ok = g.cspace.point_clearance(cut) > 0.0  # (positive: inside the walls too)
        ok &= ~segments_blocked_by_groups(cut, b, tuple(g.cspace.union.geoms))
        # an edge no longer than ESCAPE is all way out: to any vertex of the nominal space
        ok |= (length <= ESCAPE) & (g.cspace.point_clearance(b) >= -1e-9)
        # an end without such an edge keeps all of its
        has = np.zeros(len(ends), dtype=bool)
        has[ei[ok]] = True
        ok |= ~has[ei]
        ei, vi = ei[ok], vi[ok]
        iu, ju = ends[ei], vi
        w = np.linalg.norm(g.points[iu] - g.points[ju], axis=1)
        add = sp.csr_matrix(
            (np.concatenate([w, w]), (np.concatenate([iu, ju]), np.concatenate([ju, iu]))),
            shape=g.adjacency.shape,
        )
        adj = g.adjacency.maximum(add).tocsr()
        adj.sort_indices()
        return VisibilityGraph(g.cspace, g.points, g.kinds, g.labels, adj)

    def _detour_centres(self) -> np.ndarray:
        """(2N, 2) the starts and goals detour rings go round, robot by robot."""
        return np.array([p for r in self.problem.robots for p in (r.start, r.goal)])

    def _detour_points(
        self, robot: RobotSpec, cs: ConfigurationSpace
    ) -> tuple[np.ndarray, np.ndarray]:
        """The free points of the rings round every start and goal, and each one's centre."""
        r_max = max(r.radius for r in self.problem.robots)
        rho = (robot.radius + r_max + self.problem.settings.clearance + 0.02) / np.cos(
            np.pi / DETOUR_POINTS
        )
        ang = np.arange(DETOUR_POINTS) * 2 * np.pi / DETOUR_POINTS + np.pi / DETOUR_POINTS
        ring = rho * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        centres = self._detour_centres()
        pts = (centres[:, None] + ring[None]).reshape(-1, 2)
        free = cs.point_clearance(pts) > 1e-6
        return pts[free], np.repeat(np.arange(len(centres)), DETOUR_POINTS)[free]

    def _edge_profiles(self, graph: VisibilityGraph, limits: KinematicLimits) -> EdgeProfiles:
        key = (id(graph), limits)
        got = self._profiles.get(key)
        if got is None:
            got = self._profiles[key] = EdgeProfiles(graph, limits)
        return got

    def _sight(self) -> tuple[Sight, Sight] | tuple[None, None]:
        """Obstacles blocking communication (moving, standing), when ``line_of_sight`` is on."""
        prob = self.problem
        if not prob.communication.line_of_sight:
            return None, None
        if self._sight_model is None:
            vmax = max(r.limits.max_velocity for r in prob.robots)
            self._sight_model = sight_model(list(prob.world.obstacles), vmax)
        return self._sight_model

    def _still_sight(self) -> tuple[Sight, Sight] | tuple[None, None]:
        """Obstacles blocking the links of a tether robot standing still, with line of sight.

        (To a robot standing at a vertex, grown by
        :func:`planner.sipp.exact_sight_margin`, a few micrometres; to a
        robot on a piece of an edge, every link to the piece, grown by
        :func:`planner.sipp.swept_sight_margin`, 2.5 mm at 1 m/s): the
        searches count a tether robot standing still exactly
        (:attr:`planner.sipp.SafeIntervalPlanner._standing`).
        """
        prob = self.problem
        if not prob.communication.line_of_sight:
            return None, None
        if self._sight_still is None:
            obstacles = list(prob.world.obstacles)
            amax = max(r.limits.max_acceleration for r in prob.robots)
            vmax = max(r.limits.max_velocity for r in prob.robots)
            self._sight_still = (
                Sight.build(obstacles, exact_sight_margin(amax)),
                Sight.build(obstacles, swept_sight_margin(vmax)),
            )
        return self._sight_still

    def tether_links(self, points: np.ndarray) -> np.ndarray:
        """(N, N) links a tether may count on between robots standing at ``points``.

        Within the range and, with line of sight, clear of the obstacles grown
        by the few micrometres the checker allows for between its samples
        (:meth:`_still_sight`; since stop 39, the searches' 0.02 m margin
        before): a link that grazes an obstacle is in the scenario's
        communication graph (:func:`planner.connectivity.communication_links`)
        but no tether. The searches also take the checker's bow, a few
        micrometres, off the range of robots standing still
        (:meth:`planner.sipp.SafeIntervalPlanner._exact_reach`), which depends
        on the accelerations, so it is not counted here.
        """
        prob = self.problem
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        linked = np.linalg.norm(p[:, None] - p[None], axis=-1) <= prob.communication.range
        exact, _ = self._still_sight()
        if exact is not None:
            linked &= ~links_blocked(p, exact.polygons())
        return linked

    def shortest_path(self, robot: RobotSpec) -> GraphPath:
        """The robot's shortest path alone (Dijkstra on its visibility graph; cached)."""
        got = self._shortest.get(robot.name)
        if got is None:
            g = self.graph(robot)
            got = dijkstra(g, g.vertex("start", robot.name), g.vertex("goal", robot.name))
            if got is None:
                cs = self.cspace(robot)
                for what in ("start", "goal"):
                    depth = -float(cs.point_clearance(np.array([getattr(robot, what)]))[0])
                    if depth > BURIED:
                        raise Unreachable(
                            robot.name,
                            f"its {what} lies {depth:.3f} m deep inside an obstacle (or a "
                            "failed robot) inflated by its radius and the clearance",
                        )
                raise Unreachable(robot.name, "its goal is not reachable from its start")
            self._shortest[robot.name] = got
        return got

    def solo_plan(self, robot: RobotSpec) -> RobotPlan:
        """The robot alone on its Ruckig-timed shortest path (the lower bound; cached)."""
        got = self._solo_plans.get(robot.name)
        if got is None:
            p = self.shortest_path(robot)
            wp = self.graph(robot).points[list(p.vertices)]
            deps = _back_to_back(wp, robot)
            motion = TimedPath.build(wp, deps, robot.limits, robot.turn_limits, robot.start_yaw)
            got = self._solo_plans[robot.name] = RobotPlan(
                robot.name, robot.radius, p.vertices, motion
            )
        return got

    # -- planning ---------------------------------------------------------
    def plan_order(
        self,
        order: tuple[str, ...],
        connectivity: bool | None = None,
        check: bool = True,
        bound: float | None = None,
        deadline: float | None = None,
        protect: Literal["lazy", "all"] = "lazy",
        release: dict[str, float] | None = None,
    ) -> Plan:
        """Plan robots in the given priority order.

        Later robots' starts are protected lazily (``protect="lazy"``): a robot
        ignores the starts of the robots after it, except those of robots that
        never move and those protected so far. When a robot finds no plan,
        its start is protected and planning resumes at the first robot before
        it whose path comes within their separation of its start (the robots
        before that one are unchanged: they kept clear of it anyway); when
        none does, or its start was protected already, the order is planned
        again with every later robot's start protected, the behaviour of
        ``protect="all"`` (revised prioritised planning). On the 10-robot
        bench the lazy rule cut the sum of arrivals of one order from 1.18×
        to 1.13× of the bound (median of 10 seeds): early robots no longer
        detour round the starts of robots that leave long before they pass.

        A robot's plan depends only on the motions planned before it and on
        the later starts it protects, so it is cached by those and shared
        between orders (the repair rounds move one robot and keep most of the
        prefix) and between the re-plans of the lazy rule: when the robots
        re-planned before a failed robot move as they did, its failure is not
        searched again (a 5-robot line-of-sight team, seed 37: an order that
        fails searched its last robot three times, 8 s).

        Args:
            order: robot names, highest priority first.
            connectivity: override ``planner.connectivity``.
            check: run the independent checker (:func:`planner.verify.verify_plan`)
                on the plan; without it only the λ₂ threshold is checked, on a
                coarser grid (the order search checks the plan it returns).
            bound: give up as soon as the order provably cannot reach a
                :meth:`score` below this (the robots still to plan counted at
                their least motion times on the graph, a true lower bound).
            deadline: give up at this ``time.perf_counter()`` time (the order
                search's time budget), also in the middle of a robot's search.
            protect: ``"lazy"`` or ``"all"`` (see above).
            release: robots held at their starts until these times [s]
                (:meth:`planner.orders.OrderSearch._held_orders`).

        Raises:
            PlanningFailed: some robot has no plan, the finished plan breaks
                the λ₂ threshold, the order cannot beat ``bound``, or the
                deadline passed.
        """
        t0 = time.perf_counter()
        prob = self.problem
        conn = prob.settings.connectivity if connectivity is None else connectivity
        if sorted(order) != sorted(prob.names):
            raise ValueError(f"order {order} must name every robot exactly once")
        # protected starts (None: all of them); robots that never move, and the held ones,
        # are always protected
        protected: frozenset[str] | None = None
        if protect == "lazy":
            protected = self.immovable
        release = {n: t for n, t in (release or {}).items() if t > 0.0}
        planned: dict[str, RobotPlan] = {}
        evaluations = 0
        k = 0
        while k < len(order):
            name = order[k]
            # the later starts it protects (None: all)
            mine = None if protected is None else protected & frozenset(order[k + 1 :])
            before = frozenset(p.fingerprint for p in planned.values())
            who = (name, release.get(name, 0.0))  # and when it may leave its start
            key = (conn, who, mine, before)
            got: RobotPlan | PlanningFailed | None = self._robot_plans.get(key)
            if got is None:
                # a failure stands for protecting more starts too (that only adds obstacles)
                got = _failure_for(self._failed_with.get((conn, who, before), []), mine)
            if got is None:
                try:
                    got, n_eval = self._plan_robot(
                        name,
                        planned,
                        conn,
                        deadline=np.inf if deadline is None else deadline,
                        protected=mine,
                        release=release.get(name, 0.0),
                        # a lazy try has a fallback: its searches are bounded
                        effort_cap=np.inf if protected is None else LAZY_EVALUATIONS,
                    )
                    evaluations += n_eval
                except OutOfTime as err:
                    raise PlanningFailed(
                        None,
                        f"order {' > '.join(order)} given up at robot {k + 1}: out of the "
                        "time budget",
                    ) from err
                except PlanningFailed as err:
                    got = err
                    self._failed_with.setdefault((conn, who, before), []).append((mine, err))
                else:
                    self._robot_plans[key] = got
            if isinstance(got, PlanningFailed):
                if protected is None:
                    raise got
                protected, k = self._protect(name, order[:k], planned, protected)
                for n in order[k:]:
                    planned.pop(n, None)
                continue
            planned[name] = got
            if deadline is not None and k + 1 < len(order) and time.perf_counter() > deadline:
                raise PlanningFailed(
                    None,
                    f"order {' > '.join(order)} given up after {k + 1} robots: out of the "
                    "time budget",
                )
            if bound is not None and k + 1 < len(order):
                lb = self._score_bound(planned)
                if lb >= bound:
                    raise PlanningFailed(
                        None,
                        f"order {' > '.join(order)} pruned after {k + 1} robots: it cannot "
                        f"score below {bound:.4f} (bound {lb:.4f})",
                    )
            k += 1
        plan = Plan(
            prob,
            tuple(order),
            tuple(planned[n] for n in prob.names),
            planning_time=time.perf_counter() - t0,
            connectivity=conn,
            info={
                "scenario": self.scenario,
                "edge_evaluations": evaluations,
                "protected_starts": "all" if protected is None else sorted(protected),
                **({"released": release} if release else {}),
            },
        )
        if check:
            return self._checked(plan)
        if conn and len(prob.robots) > 1 and prob.communication.min_lambda2 > 0:
            lam = float(np.min(plan.lambda2(plan.time_grid(COARSE_DT))))
            self._lambda2_ok(plan, lam)
        return plan

    def _protect(
        self,
        name: str,
        before: tuple[str, ...],
        planned: dict[str, RobotPlan],
        protected: frozenset[str],
    ) -> tuple[frozenset[str] | None, int]:
        """After ``name`` found no plan: the starts to protect and where to resume.

        Returns:
            (protected starts, or None for all of them; the index in the order
            of the first robot to plan again).
        """
        spec = self.problem.robot(name)
        clear = self._clearance[name]
        start = np.array([spec.start])
        sep = {o: spec.radius + planned[o].radius + clear[o] for o in before}
        near = [
            i for i, o in enumerate(before) if near_path(start, planned[o].waypoints, sep[o])[0]
        ]
        if not near or name in protected:
            return None, 0
        return protected | {name}, near[0]

    def _waiting_at_start(self, robot: RobotSpec) -> TimedPath:
        """The motion of a robot not planned yet: waiting at its start (one per robot)."""
        got = self._waiting.get(robot.name)
        if got is None:
            got = TimedPath.stationary(np.array(robot.start), robot.start_yaw)
            self._waiting[robot.name] = got
        return got

    def _plan_robot(
        self,
        name: str,
        planned: dict[str, RobotPlan],
        conn: bool,
        passes: tuple[tuple[bool | Literal["near"], bool], ...] = PASSES,
        before: float = np.inf,
        deadline: float = np.inf,
        protected: frozenset[str] | None = None,
        release: float = 0.0,
        all_tethers: bool = True,
        tether_waiting: bool = False,
        effort_cap: float = np.inf,
    ) -> tuple[RobotPlan, int]:
        """Plan one robot after ``planned`` (the others wait at their starts).

        ``passes`` are the searches tried in turn (:data:`PASSES`); with
        ``before``, only a plan arriving before that time is wanted; the
        searches give up at ``deadline`` (``time.perf_counter()``); the robot
        leaves its start at ``release`` or later; with ``all_tethers`` False and
        a tether, only the few robots most often in range are tried as its
        tether, not all of them after; with ``tether_waiting`` the robots
        waiting at their starts may keep it in range too (they must then stay
        there until it has arrived: :meth:`planner.orders.OrderSearch._one_at_a_time`),
        and no pass ignores them. Of the
        robots not planned yet, only those in ``protected`` (all of them when
        None) are avoided, and those only by the passes that do not ignore
        them. Every search gives up after ``effort_cap`` edge evaluations.

        Returns:
            (its plan, edge evaluations).

        Raises:
            OutOfTime: ``deadline`` passed before a plan was found.
            SearchGaveUp: no plan was found, and some search stopped at ``effort_cap``.
            PlanningFailed: it has no plan.
        """
        prob = self.problem
        clear = self._clearance[name]
        spec = prob.robot(name)
        others = [r for r in prob.robots if r.name != name]
        paths = [
            planned[o.name].motion if o.name in planned else self._waiting_at_start(o)
            for o in others
        ]
        traffic = Traffic.from_paths(paths)
        sep = np.array([spec.radius + o.radius + clear[o.name] for o in others])
        later = np.array([o.name not in planned for o in others], dtype=bool)
        ignored = later & np.array(
            [protected is not None and o.name not in protected for o in others], dtype=bool
        )
        # robots that cannot get out of the way (held, or never moving): no pass ignores them
        fixed = later & np.array(
            [o.name in self.held or o.start == o.goal for o in others], dtype=bool
        )
        tether = np.array(
            [conn and (tether_waiting or o.name in planned) for o in others], dtype=bool
        )
        if tether_waiting:  # they stay at their starts: they cannot get out of the way
            passes = tuple(p for p in passes if not p[1])
        # the invariant holds with any subset of the earlier robots: the few most often
        # in range make a much cheaper search, and all of them are tried if it fails
        few = self._tether_subset(spec, paths, tether)
        tethers = [tether] if few is None else [few, tether] if all_tethers else [few]

        def timed(graph: VisibilityGraph, verts: list[int], deps: list[float]) -> RobotPlan:
            motion = TimedPath.build(
                graph.points[verts], deps, spec.limits, spec.turn_limits, spec.start_yaw
            )
            return RobotPlan(name, spec.radius, tuple(verts), motion)

        self._work += 1
        if spec.start == spec.goal:
            return timed(self.graph(spec), [self.graph(spec).vertex("start", name)], []), 0
        evaluations = 0
        failure: PlanningFailed | None = None
        found: RobotPlan | None = None
        found_ignore = False
        capped = False  # some search stopped at effort_cap
        bound = before
        # 1) avoid the protected starts of later robots for good (they can then wait);
        # 2) with detour vertices, first near its path; 3) ignore later robots, which
        #    must then get out of the way themselves (needed when a goal lies on a
        #    later robot's start; never the held ones, nor robots that never move:
        #    they cannot), the same three graphs; a late, long plan without
        #    rings is searched again with the near ones (LATE_RETRY)
        sight, sight_standing = self._sight() if conn else (None, None)
        still = self._still_sight() if conn else (None, None)
        tried: set[tuple[int, bool, int]] = set()
        for (detours, ignore_later), ti in itertools.product(passes, range(len(tethers))):
            if found is not None and (detours != "near" or ignore_later != found_ignore):
                break  # only the near rings of the same pass are tried for a late plan
            if ignore_later and not (later & ~ignored & ~fixed).any():
                break  # the same searches as without ignoring them
            if ti > 0 and (found is not None or detours is False):
                # all tether robots only on graphs with rings, which contain the plain
                # one (a failure without rings is most often the way being blocked)
                continue
            graph = self.graph(spec, detours)
            if (graph.n_vertices, ignore_later, ti) in tried:
                continue  # graphs are nested: one as large as before is the same search
            tried.add((graph.n_vertices, ignore_later, ti))
            dist = np.where(ignored | (later & ignore_later & ~fixed), 0.0, sep)
            effort = np.inf
            if detours is True:
                effort = FULL_RING_EVALUATIONS
            elif detours is False and not self._open_for_good(spec, paths, dist):
                # robots parked for good close every way to the goal: it must pass before
                # they park, and a search without rings most often fails after exploring
                # everything; the graph with the near rings contains this one
                effort = CLOSED_WAY_EVALUATIONS
            if found is not None:
                effort = min(effort, RETRY_EVALUATIONS)  # optional: the plan in hand stays
            cap_binds = effort_cap < effort
            effort = min(effort, effort_cap)
            sipp = SafeIntervalPlanner(
                graph,
                spec.limits,
                traffic,
                dist,
                tethers[ti],
                prob.communication.range,
                name,
                spec.turn_limits,
                spec.start_yaw,
                self._edge_profiles(graph, spec.limits),
                prob.settings.headway,
                sight=sight,
                sight_standing=sight_standing,
                sight_exact=still[0],
                sight_swept=still[1],
                others_vmax=np.array([o.limits.max_velocity for o in others]),
                others_amax=np.array([o.limits.max_acceleration for o in others]),
                exact_standing=True,
            )
            try:
                verts, deps = sipp.plan(
                    graph.vertex("start", name),
                    graph.vertex("goal", name),
                    before=bound,
                    deadline=deadline,
                    max_evaluations=effort,
                    release=release,
                )
            except PlanningFailed as err:
                if found is not None:
                    break  # the rings gave nothing earlier: keep the late plan
                if isinstance(err, OutOfTime):
                    raise  # not a failure of this robot: the budget ended
                if failure is None or not isinstance(err, SearchGaveUp):
                    failure = err  # the reason told is a proof over a graph when there is one
                if cap_binds and isinstance(err, SearchGaveUp):
                    # stopped at the lazy try's limit: the fallback searches the robot again
                    # without it, so the passes after this one are not tried here
                    capped = True
                    break
                continue
            finally:
                evaluations += sipp.edge_evaluations
                self._work += sipp.edge_evaluations
            first = found is None and detours is False
            found, found_ignore = timed(graph, verts, deps), ignore_later
            solo = self.solo_arrivals()[name] + release  # the earliest it could arrive
            if not (
                first
                and found.arrival_time - solo > LATE_RETRY * solo
                and found.length > (1 + LATE_RETRY) * self.shortest_path(spec).length
            ):
                break
            # a long way round, much later than alone (often round robots parked on its
            # path): try the rings near its path, for a much earlier arrival only (a
            # tighter bound is a smaller search)
            bound = min(before, solo + RETRY_GAIN * (found.arrival_time - solo))
        if found is None:
            assert failure is not None
            # the failure at its start or goal is kept as such (no hold changes it)
            cls: type[PlanningFailed] = PlanningFailed
            if isinstance(failure, (EndpointFailed, LeftTooSoon)):
                cls = type(failure)
            elif capped:
                cls = SearchGaveUp
            raise cls(name, failure.reason, [n for n in planned])
        return found, evaluations

    def _open_for_good(self, spec: RobotSpec, paths: list[TimedPath], dist: np.ndarray) -> bool:
        """Whether the robot's start and goal stay joined once everyone has parked.

        On the robot's graph without rings, by the edges passing no other robot's
        final position (goal, or start for a robot that does not move) closer than
        ``dist`` (per other robot; 0 ignores it). When they are, and the start
        is safe for good (robots planned before avoided it), waiting there until
        the last robot has parked and then driving is a plan (without a
        tether); when not, the robot must pass before the way closes.
        """
        graph = self.graph(spec)
        cache = self._blockers.setdefault(id(graph), {})
        keys = [
            (float(p.waypoints[-1][0]), float(p.waypoints[-1][1]), round(float(d), 9))
            for p, d in zip(paths, dist, strict=True)
            if d > 0
        ]
        if not keys:
            return True
        key = (id(graph), spec.name, frozenset(keys))
        got = self._open.get(key)
        if got is not None:
            return got
        missing = [k for k in dict.fromkeys(keys) if k not in cache]
        if missing:
            m = np.array(missing)
            cache.update(zip(missing, graph.edges_near(m[:, :2], m[:, 2]), strict=True))
        removed = np.logical_or.reduce([cache[k] for k in keys])
        got = self._open[key] = graph.joined(
            graph.vertex("start", spec.name), graph.vertex("goal", spec.name), removed
        )
        return got

    def _tether_subset(
        self,
        spec: RobotSpec,
        paths: list[TimedPath],
        tether: np.ndarray,
    ) -> np.ndarray | None:
        """The :data:`TETHER_ROBOTS` tether robots most often in range of ``spec``.

        Counted on a time grid over the plan so far, for three guesses of where
        the robot is: on its solo schedule, still at its start, already at its
        goal. ``None`` when there are not more tether robots than that. When
        none of them ends in range of its goal, or starts in range of its
        start, but some other tether robot does, the one of those most often
        in range takes the place of the last one chosen (not one kept for the
        goal; the goal first when there is one place): the search with the
        few could only fail at once (at the goal) or after exploring every
        way (50 robots, bench seed 505: r4's goal is in range of none of its
        8, and the search with all 41 tethers took 4.2 s).
        """
        idx = np.flatnonzero(tether)
        if len(idx) <= TETHER_ROBOTS:
            return None
        solo = self.solo_plan(spec).motion
        end = max([solo.arrival_time] + [paths[i].arrival_time for i in idx])
        t = np.linspace(0.0, end, 64)
        guesses = np.stack(
            [
                solo.position(np.minimum(t, solo.arrival_time)),
                np.broadcast_to(np.asarray(spec.start, float), (len(t), 2)),
                np.broadcast_to(np.asarray(spec.goal, float), (len(t), 2)),
            ]
        )  # (3, T, 2)
        where = np.stack([paths[i].position(np.minimum(t, paths[i].arrival_time)) for i in idx])
        dist = np.linalg.norm(guesses[:, None] - where[None], axis=-1)  # (3, K, T)
        reach = self.problem.communication.range
        score = (dist <= reach).sum(axis=(0, 2))
        rank = np.argsort(-score, kind="stable")
        ranked = idx[rank]
        chosen = [int(i) for i in ranked[:TETHER_ROBOTS]]
        pinned: set[int] = set()  # the best chosen in range of each end: kept
        for guess, k in ((2, -1), (1, 0)):  # in range of its goal at the end, of its start at 0
            # the tether robots in range of that end then, best ranked first
            ok = [int(i) for i in ranked[dist[guess, rank, k] <= reach]]
            inside = [i for i in ok if i in chosen]
            if inside:
                pinned.add(inside[0])
                continue
            free = [i for i in chosen if i not in pinned]
            if ok and free:
                chosen[chosen.index(free[-1])] = ok[0]
                pinned.add(ok[0])
        few = np.zeros_like(tether)
        few[chosen] = True
        return few

    def _checked(self, plan: Plan) -> Plan:
        """The plan, after the independent checker passed it (with the λ₂ threshold).

        Without connectivity λ₂ is not certified: the plan's metrics report it.
        """
        check = verify_plan(plan, lambda2=False)
        if not check.ok:
            bad = [v for v in check.violations if "λ₂" not in v]
            if bad:  # a planner bug: never hand out a plan that fails the checker
                raise PlanningFailed(None, "plan failed the independent check: " + "; ".join(bad))
        if plan.connectivity and len(plan.robots) > 1:
            self._lambda2_ok(plan, check.min_lambda2)
        return plan

    def _lambda2_ok(self, plan: Plan, lam: float) -> None:
        threshold = self.problem.communication.min_lambda2
        if lam <= threshold:
            raise PlanningFailed(
                None,
                f"order {' > '.join(plan.order)}: λ₂ falls to {lam:.4g}, not above "
                f"communication.min_lambda2 = {threshold}",
            )

    @property
    def immovable(self) -> frozenset[str]:
        """Robots that cannot get out of anyone's way: the held ones, and those that never move."""
        return self.held | frozenset(r.name for r in self.problem.robots if r.start == r.goal)

    def solo_arrivals(self) -> dict[str, float]:
        """Each robot's arrival time alone on its timed shortest path [s] (cached)."""
        if not self._solo:
            self._solo.update({r.name: self.solo_plan(r).arrival_time for r in self.problem.robots})
        return self._solo


def _failure_for(
    failed: list[tuple[frozenset[str] | None, PlanningFailed]], protected: frozenset[str] | None
) -> PlanningFailed | None:
    """A failure that protected a subset of ``protected`` (None: every start), if any.

    A search that gave up at its effort limit in a lazy try (:data:`LAZY_EVALUATIONS`)
    stands only for other lazy tries: with every start protected it is searched
    without the limit.
    """
    for fewer, err in failed:
        if protected is None and isinstance(err, SearchGaveUp):
            continue
        if protected is None or (fewer is not None and fewer <= protected):
            return err
    return None


def _back_to_back(wp: np.ndarray, robot: RobotSpec) -> list[float]:
    from planner.timing import segment_headings, turn_duration

    deps, t = [], 0.0
    yaw = robot.start_yaw
    for (a, b), hd in zip(itertools.pairwise(wp), segment_headings(wp, yaw), strict=True):
        t += turn_duration(yaw, float(hd), robot.turn_limits)
        yaw = float(hd)
        deps.append(t)
        t += segment_duration(float(np.linalg.norm(b - a)), robot.limits)
    return deps


def _escape_points(cs: ConfigurationSpace, points: np.ndarray) -> np.ndarray:
    """The ways out of the points within ``cs``'s clearance of an obstacle or a wall.

    For each, the nearest point 5 cm inside the free space (a relaxed robot's first
    vertex, :data:`ESCAPE`); none where the free space is not that wide.
    """
    near = points[cs.point_clearance(points) <= 1e-6]
    out = [cs.nearest_free(p, 0.05) for p in near]
    return np.array([e for e in out if e is not None]).reshape(-1, 2)
