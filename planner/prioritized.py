"""Prioritised multi-robot planning with collision avoidance and connectivity.

Collisions are avoided in continuous time.

Robots are planned one by one in a priority order with :mod:`planner.sipp`.
Each robot avoids (a) the timed motions of the robots planned before it,
including the time they wait at their starts and stay at their goals, and
(b) the starts of the robots planned after it, which are treated as standing
there for good (revised prioritised planning: the later robots can then
always wait at their starts, and leave when the way is clear). When a robot
finds no plan on the visibility graph, detour vertices around every start and
goal are added and the search is repeated.

Connectivity (``planner.connectivity: true``) is maintained by a *tether*
invariant: the k-th robot in the order must be within communication range of
at least one of the robots planned before it at every instant, while it waits
and while it moves. By induction the communication graph of the whole team is
then connected at every instant (a vertex joined to a connected graph keeps it
connected). The invariant needs an order in which every robot's start is in
range of an earlier robot's start and its goal of an earlier robot's goal, and
robots later in the order can only keep up with those before them, so the
order matters: ``auto`` tries connectivity-compatible orders that put the
slowest robots first (a follower can wait for a leader, not outrun it) and
the paper's λ₂-based priority, and keeps the best plan. A positive
``communication.min_lambda2`` is checked on the finished plan. When no order
works the planner says so.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.connectivity import algebraic_connectivity, communication_weights
from planner.errors import PlanningFailed
from planner.geometry import ConfigurationSpace, configuration_space
from planner.plan import Plan, RobotPlan
from planner.problem import KinematicLimits, Problem, RobotSpec
from planner.search import GraphPath, dijkstra
from planner.sight import Sight, links_blocked
from planner.sipp import EdgeProfiles, SafeIntervalPlanner, sight_model
from planner.timing import TimedPath, segment_duration
from planner.traffic import Traffic
from planner.verify import verify_plan
from planner.visibility import VisibilityGraph, visibility_graph

DETOUR_POINTS = 8
#: Heuristic orders tried by ``auto`` before the repair rounds.
AUTO_CANDIDATES = 4
#: Repair rounds of ``auto`` and robots moved up per round.
REPAIR_ROUNDS = 6
REPAIR_VICTIMS = 2
#: At most this many orders are planned by the repair rounds.
REPAIR_EVALS = 12
#: Time step of the λ₂ screening of candidate orders (the chosen plan is checked finely) [s].
COARSE_DT = 0.05
MAX_BEST_ROBOTS = 7


@dataclass
class PrioritizedPlanner:
    """Plans a team; graphs are built once per distinct robot inflation.

    Attributes:
        problem: the planning problem.
        scenario: scenario name recorded in plans.
    """

    problem: Problem
    scenario: str = ""
    _cspaces: dict[float, ConfigurationSpace] = field(default_factory=dict, repr=False)
    _graphs: dict[tuple[float, bool], VisibilityGraph] = field(default_factory=dict, repr=False)
    _profiles: dict[tuple[int, KinematicLimits], EdgeProfiles] = field(
        default_factory=dict, repr=False
    )
    _solo: dict[str, float] = field(default_factory=dict, repr=False)
    _straight: dict[str, float] = field(default_factory=dict, repr=False)
    _prefix: dict[tuple[bool, tuple[str, ...]], RobotPlan | PlanningFailed] = field(
        default_factory=dict, repr=False
    )
    _sight_model: tuple[Sight, Sight] | None = field(default=None, repr=False)

    # -- graphs ---------------------------------------------------------------
    def inflation(self, robot: RobotSpec) -> float:
        """Obstacle inflation for a robot: radius + clearance [m]."""
        return robot.radius + self.problem.settings.clearance

    def cspace(self, robot: RobotSpec) -> ConfigurationSpace:
        """Configuration space of a robot (shared by robots of equal radius)."""
        key = round(self.inflation(robot), 12)
        cs = self._cspaces.get(key)
        if cs is None:
            w = self.problem.world
            cs = configuration_space(w.size, w.obstacles, key)
            self._cspaces[key] = cs
        return cs

    def graph(self, robot: RobotSpec, detours: bool = False) -> VisibilityGraph:
        """Visibility graph of a robot's radius class.

        Vertex order: start and goal of each robot of that radius class (in
        scenario order), then obstacle corners, then detour vertices.
        """
        key = (round(self.inflation(robot), 12), detours)
        g = self._graphs.get(key)
        if g is not None:
            return g
        cs = self.cspace(robot)
        same = [r for r in self.problem.robots if round(self.inflation(r), 12) == key[0]]
        pts, kinds, labels = [], [], []
        for r in same:
            pts += [r.start, r.goal]
            kinds += ["start", "goal"]
            labels += [r.name, r.name]
        extra = self._detour_points(robot, cs) if detours else None
        g = visibility_graph(cs, np.array(pts), tuple(kinds), tuple(labels), extra)  # type: ignore[arg-type]
        self._graphs[key] = g
        return g

    def _detour_points(self, robot: RobotSpec, cs: ConfigurationSpace) -> np.ndarray:
        r_max = max(r.radius for r in self.problem.robots)
        rho = (robot.radius + r_max + self.problem.settings.clearance + 0.02) / np.cos(
            np.pi / DETOUR_POINTS
        )
        ang = np.arange(DETOUR_POINTS) * 2 * np.pi / DETOUR_POINTS + np.pi / DETOUR_POINTS
        ring = rho * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        centres = np.array([p for r in self.problem.robots for p in (r.start, r.goal)])
        pts = (centres[:, None] + ring[None]).reshape(-1, 2)
        return pts[cs.point_clearance(pts) > 1e-6]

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

    def _weights(self, points: np.ndarray) -> np.ndarray:
        comm = self.problem.communication
        blocked = (
            links_blocked(points, self.problem.world.obstacles) if comm.line_of_sight else None
        )
        return communication_weights(points, comm, blocked)

    def links(self, points: np.ndarray) -> np.ndarray:
        """(N, N) communication links at positions (range, and line of sight if on)."""
        prob = self.problem
        d = np.linalg.norm(points[:, None] - points[None], axis=-1)
        ok = d <= prob.communication.range
        if prob.communication.line_of_sight:
            ok &= ~links_blocked(points, prob.world.obstacles)
        return ok

    def shortest_path(self, robot: RobotSpec) -> GraphPath:
        """The robot's shortest path alone (Dijkstra on its visibility graph)."""
        g = self.graph(robot)
        p = dijkstra(g, g.vertex("start", robot.name), g.vertex("goal", robot.name))
        if p is None:
            raise PlanningFailed(robot.name, "its goal is not reachable from its start")
        return p

    def solo_plan(self, robot: RobotSpec) -> RobotPlan:
        """The robot alone on its Ruckig-timed shortest path (the lower bound)."""
        p = self.shortest_path(robot)
        g = self.graph(robot)
        wp = g.points[list(p.vertices)]
        deps = _back_to_back(wp, robot)
        motion = TimedPath.build(wp, deps, robot.limits, robot.turn_limits, robot.start_yaw)
        return RobotPlan(robot.name, robot.radius, p.vertices, motion)

    # -- planning ---------------------------------------------------------
    def plan_order(
        self,
        order: tuple[str, ...],
        connectivity: bool | None = None,
        check: bool = True,
        bound: float | None = None,
    ) -> Plan:
        """Plan robots in the given priority order.

        A robot's plan depends only on the robots before it, so plans of order
        prefixes are cached and shared between orders (the repair rounds move
        one robot and keep most of the prefix).

        Args:
            order: robot names, highest priority first.
            connectivity: override ``planner.connectivity``.
            check: run the independent checker (:func:`planner.verify.verify_plan`)
                on the plan; without it only the λ₂ threshold is checked, on a
                coarser grid (the order search checks the plan it returns).
            bound: give up as soon as the order provably cannot reach a
                :meth:`score` below this (the robots still to plan counted at
                their straight-line rest-to-rest times, a true lower bound).

        Raises:
            PlanningFailed: some robot has no plan, the finished plan breaks
                the λ₂ threshold, or the order cannot beat ``bound``.
        """
        t0 = time.perf_counter()
        prob = self.problem
        conn = prob.settings.connectivity if connectivity is None else connectivity
        if sorted(order) != sorted(prob.names):
            raise ValueError(f"order {order} must name every robot exactly once")
        planned: dict[str, RobotPlan] = {}
        evaluations = 0
        for k, name in enumerate(order):
            key = (conn, tuple(order[: k + 1]))
            got = self._prefix.get(key)
            if got is None:
                try:
                    got, n_eval = self._plan_robot(name, planned, conn)
                    evaluations += n_eval
                except PlanningFailed as err:
                    got = err
                self._prefix[key] = got
            if isinstance(got, PlanningFailed):
                raise got
            planned[name] = got
            if bound is not None and k + 1 < len(order):
                lb = self._score_bound(planned)
                if lb >= bound:
                    raise PlanningFailed(
                        None,
                        f"order {' > '.join(order)} pruned after {k + 1} robots: it cannot "
                        f"score below {bound:.4f} (bound {lb:.4f})",
                    )
        plan = Plan(
            prob,
            tuple(order),
            tuple(planned[n] for n in prob.names),
            planning_time=time.perf_counter() - t0,
            connectivity=conn,
            info={"scenario": self.scenario, "edge_evaluations": evaluations},
        )
        if check:
            return self._checked(plan)
        if conn and len(prob.robots) > 1 and prob.communication.min_lambda2 > 0:
            lam = float(np.min(plan.lambda2(plan.time_grid(COARSE_DT))))
            self._lambda2_ok(plan, lam)
        return plan

    def _plan_robot(
        self, name: str, planned: dict[str, RobotPlan], conn: bool
    ) -> tuple[RobotPlan, int]:
        """Plan one robot after ``planned`` (the others wait at their starts).

        Returns:
            (its plan, edge evaluations).

        Raises:
            PlanningFailed: it has no plan.
        """
        prob = self.problem
        c = prob.settings.clearance
        spec = prob.robot(name)
        others = [r for r in prob.robots if r.name != name]
        paths = [
            planned[o.name].motion
            if o.name in planned
            else TimedPath.stationary(np.array(o.start), o.start_yaw)
            for o in others
        ]
        traffic = Traffic.from_paths(paths)
        sep = np.array([spec.radius + o.radius + c for o in others])
        later = np.array([o.name not in planned for o in others], dtype=bool)
        tether = np.array([conn and o.name in planned for o in others], dtype=bool)
        verts: list[int] = []
        deps: list[float] = []
        evaluations = 0
        graph = self.graph(spec)
        if spec.start == spec.goal:
            verts = [graph.vertex("start", name)]
        else:
            failure: PlanningFailed | None = None
            # 1) avoid the starts of later robots for good (they can then always wait);
            # 2) with detour vertices; 3) ignore later robots, which must then get out
            #    of the way themselves (needed when a goal lies on a later robot's start)
            for detours, ignore_later in ((False, False), (True, False), (True, True)):
                if ignore_later and not later.any():
                    break
                graph = self.graph(spec, detours)
                sipp = SafeIntervalPlanner(
                    graph,
                    spec.limits,
                    traffic,
                    np.where(later & ignore_later, 0.0, sep),
                    tether,
                    prob.communication.range,
                    name,
                    spec.turn_limits,
                    spec.start_yaw,
                    self._edge_profiles(graph, spec.limits),
                    prob.settings.headway,
                    *(self._sight() if conn else (None, None)),
                )
                try:
                    verts, deps = sipp.plan(graph.vertex("start", name), graph.vertex("goal", name))
                    failure = None
                    break
                except PlanningFailed as err:
                    failure = err
                finally:
                    evaluations += sipp.edge_evaluations
            if failure is not None:
                raise PlanningFailed(name, failure.reason, [n for n in planned])
        motion = TimedPath.build(
            graph.points[verts], deps, spec.limits, spec.turn_limits, spec.start_yaw
        )
        return RobotPlan(name, spec.radius, tuple(verts), motion), evaluations

    def _score_bound(self, planned: dict[str, RobotPlan]) -> float:
        """Least :meth:`score` of any plan extending ``planned`` (a true lower bound)."""
        lb_make, lb_sum = self._lower_bounds()
        straight = self._straight_times()
        arr = [p.motion.arrival_time for p in planned.values()]
        rest = [straight[n] for n in self.problem.names if n not in planned]
        return max(arr + rest) / lb_make + (sum(arr) + sum(rest)) / lb_sum

    def _straight_times(self) -> dict[str, float]:
        """Each robot's rest-to-rest time straight to its goal, ignoring everything [s]."""
        if not self._straight:
            for r in self.problem.robots:
                d = float(np.hypot(r.goal[0] - r.start[0], r.goal[1] - r.start[1]))
                self._straight[r.name] = segment_duration(d, r.limits)
        return self._straight

    def _checked(self, plan: Plan) -> Plan:
        """The plan, after the independent checker passed it (with the λ₂ threshold)."""
        check = verify_plan(plan)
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

    def score(self, plan: Plan) -> float:
        """Order-search objective: makespan and sum of arrivals, each over its lower bound."""
        lb_make, lb_sum = self._lower_bounds()
        return plan.makespan / lb_make + plan.sum_of_arrival_times / lb_sum

    def _lower_bounds(self) -> tuple[float, float]:
        solo = list(self.solo_arrivals().values())
        return max(max(solo), 1e-9), max(sum(solo), 1e-9)

    def solo_arrivals(self) -> dict[str, float]:
        """Each robot's arrival time alone on its timed shortest path [s] (cached)."""
        if not self._solo:
            self._solo.update({r.name: self.solo_plan(r).arrival_time for r in self.problem.robots})
        return self._solo

    def _improve(
        self,
        found: list[Plan],
        tried: list[tuple[tuple[str, ...], str]],
        attempt: Callable[[tuple[str, ...]], None],
        room: Callable[[], bool],
    ) -> None:
        """Delay-directed order repair: move the most delayed robots up the order.

        Each round takes the best plan so far and, for its :data:`REPAIR_VICTIMS`
        robots delayed most against their solo arrival, tries them at the
        front, half-way up and one place up; the first order that scores better
        starts the next round. Stops after a round without improvement, after
        :data:`REPAIR_ROUNDS` rounds or :data:`REPAIR_EVALS` orders, or when the
        time budget has no room for another order.
        """
        solo = self.solo_arrivals()
        seen = {o for o, _ in tried}
        evals = 0
        for _ in range(REPAIR_ROUNDS):
            best = min(found, key=self.score)
            order = list(best.order)
            delay = {r.name: r.motion.arrival_time - solo[r.name] for r in best.robots}
            victims = sorted(order[1:], key=lambda n: -delay[n])[:REPAIR_VICTIMS]
            improved = False
            for victim in victims:
                k = order.index(victim)
                rest = order[:k] + order[k + 1 :]
                for pos in dict.fromkeys((0, k // 2, k - 1)):
                    o = tuple(rest[:pos] + [victim] + rest[pos:])
                    if o in seen:
                        continue
                    if not room() or evals >= REPAIR_EVALS:
                        return
                    evals += 1
                    seen.add(o)
                    n_found = len(found)
                    attempt(o)
                    if len(found) > n_found and self.score(found[-1]) < self.score(best) - 1e-9:
                        improved = True
                        break
                if improved:
                    break
            if not improved:
                return

    def candidate_orders(self) -> list[tuple[str, ...]]:
        """Heuristic orders, best first, without duplicates."""
        prob = self.problem
        names = list(prob.names)
        solo = self.solo_arrivals()
        cands: list[tuple[str, ...]] = []
        slow_first = tuple(sorted(names, key=lambda n: -solo[n]))
        fast_first = slow_first[::-1]
        if prob.settings.connectivity:
            # greedy tether-compatible orders: slowest first (a follower can wait
            # for a leader), then shortest trips first (they clear the way early)
            roots = [(r, True) for r in slow_first]
            roots.insert(1, (fast_first[0], False))
            for root, slow in roots:
                o = self._connected_order(root, solo, slow)
                if o is not None:
                    cands.append(o)
        cands.append(self.paper_order(solo))
        cands.append(slow_first)
        cands.append(fast_first)
        cands.append(tuple(names))
        seen: set[tuple[str, ...]] = set()
        return [o for o in cands if not (o in seen or seen.add(o))]  # type: ignore[func-returns-value]

    def paper_order(self, solo: dict[str, float] | None = None) -> tuple[str, ...]:
        """The paper's priority: structural importance for λ₂, then path weight.

        A robot's importance is how much λ₂ of the start and of the goal
        communication graphs drops without it; ties go to the longer path.
        """
        prob = self.problem
        solo = solo or self.solo_arrivals()
        starts = np.array([r.start for r in prob.robots])
        goals = np.array([r.goal for r in prob.robots])
        weights = [self._weights(p) for p in (starts, goals)]
        full = [algebraic_connectivity(w) for w in weights]
        score = {}
        for i, r in enumerate(prob.robots):
            keep = [j for j in range(len(prob.robots)) if j != i]
            drop = 0.0
            for w, lam in zip(weights, full, strict=True):
                sub = w[np.ix_(keep, keep)]
                drop += lam - (algebraic_connectivity(sub) if len(keep) > 1 else 0.0)
            score[r.name] = (round(drop, 9), solo[r.name])
        return tuple(sorted(prob.names, key=lambda n: (-score[n][0], -score[n][1])))

    def _connected_order(
        self, root: str, solo: dict[str, float], slow: bool = True
    ) -> tuple[str, ...] | None:
        """Greedy tether-compatible order from ``root``, slowest (or fastest) next.

        Each next robot is linked to an earlier one at start and at goal;
        ``None`` if no robot qualifies at some step.
        """
        prob = self.problem
        idx = {n: i for i, n in enumerate(prob.names)}
        at_start = self.links(np.array([r.start for r in prob.robots]))
        at_goal = self.links(np.array([r.goal for r in prob.robots]))
        order = [root]
        left = set(prob.names) - {root}
        while left:
            ok = [
                n
                for n in left
                if any(at_start[idx[n], idx[m]] for m in order)
                and any(at_goal[idx[n], idx[m]] for m in order)
            ]
            if not ok:
                return None
            nxt = max(ok, key=lambda n: solo[n] if slow else -solo[n])
            order.append(nxt)
            left.remove(nxt)
        return tuple(order)

    def plan(
        self, order: str | tuple[str, ...] | None = None, connectivity: bool | None = None
    ) -> Plan:
        """Plan with the scenario's order mode (``given``, ``auto``, ``best`` or names).

        Raises:
            PlanningFailed: no order gives a valid plan within the time budget.
        """
        t0 = time.perf_counter()
        prob = self.problem
        mode = prob.settings.order if order is None else order
        if isinstance(mode, (tuple, list)):
            plan = self.plan_order(tuple(mode), connectivity)
            return _with_time(plan, t0, [(tuple(mode), "ok")])
        if mode == "given":
            plan = self.plan_order(prob.names, connectivity)
            return _with_time(plan, t0, [(prob.names, "ok")])
        budget = prob.settings.time_budget
        if mode == "best" and len(prob.robots) <= MAX_BEST_ROBOTS:
            cands = [tuple(p) for p in itertools.permutations(prob.names)]
            exhaustive = True
        else:
            cands = self.candidate_orders()
            exhaustive = False
        tried: list[tuple[tuple[str, ...], str]] = []
        found: list[Plan] = []
        last_error: PlanningFailed | None = None

        spent: list[float] = []

        def attempt(o: tuple[str, ...]) -> None:
            nonlocal last_error
            t_a = time.perf_counter()
            bound = min((self.score(p) for p in found), default=None)
            try:
                found.append(self.plan_order(o, connectivity, check=False, bound=bound))
                tried.append((o, "ok"))
            except PlanningFailed as err:
                tried.append((o, f"failed: {err}"))
                last_error = err
            spent.append(time.perf_counter() - t_a)

        def room() -> bool:
            """Whether one more order (of the mean time so far) fits in the budget."""
            expect = sum(spent) / len(spent) if spent else 0.0
            return time.perf_counter() - t0 + expect <= budget

        for i, o in enumerate(cands):
            if i > 0 and not room():
                break
            attempt(o)
            if not exhaustive and mode == "auto" and found and i >= AUTO_CANDIDATES - 1:
                break
        if found and mode == "auto" and not exhaustive:
            self._improve(found, tried, attempt, room)
        if not found and not exhaustive:
            rng = np.random.default_rng(0)
            seen = {o for o, _ in tried}
            n_orders = math.factorial(len(prob.names)) if len(prob.names) <= 12 else None
            while room() and not found:
                if n_orders is not None and len(seen) >= n_orders:
                    break  # every order has been tried
                o = tuple(rng.permutation(list(prob.names)).tolist())
                if o not in seen:
                    seen.add(o)
                    attempt(o)
        best: Plan | None = None
        for p in sorted(found, key=self.score):
            try:
                best = self._checked(p)
                break
            except PlanningFailed as err:  # λ₂ dips between the screening samples
                tried.append((p.order, f"failed the final check: {err}"))
                last_error = err
        if best is None:
            reason = (
                f"no priority order gave a valid plan ({len(tried)} tried"
                + (f" within the {budget:g} s time budget" if not exhaustive else "")
                + f"); last failure: {last_error}"
            )
            raise PlanningFailed(None, reason)
        return _with_time(best, t0, tried)


def _back_to_back(wp: np.ndarray, robot: RobotSpec) -> list[float]:
    from planner.timing import segment_duration, segment_headings, turn_duration

    deps, t = [], 0.0
    yaw = robot.start_yaw
    for (a, b), hd in zip(itertools.pairwise(wp), segment_headings(wp, yaw), strict=True):
        t += turn_duration(yaw, float(hd), robot.turn_limits)
        yaw = float(hd)
        deps.append(t)
        t += segment_duration(float(np.linalg.norm(b - a)), robot.limits)
    return deps


def _with_time(plan: Plan, t0: float, tried: list[tuple[tuple[str, ...], str]]) -> Plan:
    info = dict(plan.info)
    info["orders_tried"] = [{"order": list(o), "result": r} for o, r in tried]
    return Plan(
        plan.problem,
        plan.order,
        plan.robots,
        planning_time=time.perf_counter() - t0,
        connectivity=plan.connectivity,
        info=info,
    )
