"""Priority-order search: heuristic orders, repair rounds, the paper's priority.

Mixed into :class:`planner.prioritized.PrioritizedPlanner`, which plans one
given order (:meth:`plan_order`); this module chooses orders. ``auto`` plans
:data:`AUTO_CANDIDATES` heuristic orders (:meth:`OrderSearch.candidate_orders`:
with connectivity, tether-compatible orders, the first of them sending robots
that park on others' shortest paths late (:meth:`OrderSearch.blocking_scores`);
without, slowest first re-sorted that way, two ways, then the paper's
λ₂-importance priority, slowest first, shortest first), then repair rounds
that move the most delayed robots up the order while the score improves
(:meth:`OrderSearch._improve`), then the improvement rounds of
:mod:`planner.rounds` on the best plan: re-insertion, then neighbourhood
rounds (with connectivity too, since stop 29; restarted while that pays,
since stop 30). Every order is only
started if it fits in ``planner.time_budget`` (the longest order so far is
the estimate; without a plan in hand the first :data:`MIN_ORDERS` are always
tried), given up when the budget runs out while a plan is already in
hand (checked after each robot: the first plan always completes), and given
up as soon as it provably cannot beat the best so far. While no order has
worked, one that fails at some robot is followed by the order starting with
that robot and, with connectivity, first by the order that plans another
robot right before it (:meth:`OrderSearch._after_failure`); when none works,
failed orders are planned again with the robots before the failed one held
at their starts for a while (:meth:`OrderSearch._held_orders`), and the team
moving one robot at a time, the others standing connected, is the last
resort (:meth:`OrderSearch._one_at_a_time`: planned before the held orders,
kept only if no order plans), and when it finds nothing either, the team
crawling one robot and one edge at a time (:mod:`planner.relay`; also when no
order is tether-compatible at all, :meth:`OrderSearch._relay_only`). ``best``
tries every order (up to :data:`MAX_BEST_ROBOTS` robots). The independent checker runs on the
first plan ``auto`` finds (:data:`CHECK_RESERVE` times its duration is then
kept free at the end of the budget, so that the final check fits in it) and
on the plan returned (the improvement rounds start from the best plan
unchecked).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from planner.connectivity import (
    algebraic_connectivity,
    communication_links,
    communication_weights,
    components,
    lambda2_series,
)
from planner.errors import EndpointFailed, LeftTooSoon, PlanningFailed
from planner.geometry import near_path
from planner.plan import Plan
from planner.relay import relay_plan
from planner.rounds import PlanImprovement

if TYPE_CHECKING:
    from planner.plan import RobotPlan

#: Heuristic orders tried by ``auto`` before the repair rounds.
AUTO_CANDIDATES = 4
#: Heuristic orders tried even past the time budget while no plan is found.
MIN_ORDERS = 2
#: Repair rounds of ``auto`` and robots moved up per round.
REPAIR_ROUNDS = 6
REPAIR_VICTIMS = 2
#: At most this many orders are planned by the repair rounds.
REPAIR_EVALS = 12
#: Failed orders planned again with the robots before the failed one held back.
HELD_ORDERS = 4
#: ``auto`` keeps this many times the check of its first plan free at the end of the
#: budget for the final check (1.5 let one 50-robot run of stop 22's bench end at
#: 10.16 s of a 10 s budget on a VM whose speed varied by 1.5x between runs).
CHECK_RESERVE = 2.0
#: The paper's order solves the graphs with one robot left out as stacks of at most
#: this many weights (32 MB; one stack up to about 2 000 robots).
PAPER_STACK = 4_000_000
#: ``best`` tries every order up to this many robots.
MAX_BEST_ROBOTS = 7
#: With connectivity, when no priority order plans, teams of up to this many robots
#: are planned moving one robot at a time (:meth:`OrderSearch._one_at_a_time`).
ONE_AT_A_TIME_ROBOTS = 7
#: ... within this share of the budget left (the held orders, which give better plans
#: when they work, come after it).
ALONE_SHARE = 0.25
#: When that finds nothing either, teams of up to this many robots are searched for
#: relay moves (:func:`planner.relay.relay_plan`) within this share of the budget left.
RELAY_ROBOTS = 12
RELAY_SHARE = 0.4
#: ... but at least this long [s], past the budget if need be, while no plan is in
#: hand (it plans in 0.1-0.5 s when it does; line-of-sight-crawl with diff-drive
#: robots and its 3 s budget had 0.02 s left for it after the orders had failed)
RELAY_LEAST = 1.0


class OrderSearch(PlanImprovement):
    """Which priority order to plan (mixed into the prioritised planner)."""

    def _improve(
        self,
        found: list[Plan],
        tried: list[tuple[tuple[str, ...], str]],
        attempt: Callable[[tuple[str, ...]], PlanningFailed | None],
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
                    if o in seen or (best.connectivity and not self._tether_compatible(o)):
                        continue  # planned already, or fails at once (no tether)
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

    def _one_at_a_time(self, until: float) -> tuple[Plan | None, str]:
        """With connectivity, the team moving one robot at a time (no priority order planned).

        The sequential tether keeps each robot in range of one planned before
        it, which no order may allow: in a 5-robot line-of-sight team (bench
        seed 27, where r5's start is in range and sight of r1's alone) all 120
        orders fail, held back or not. Moving one robot at a time, the
        others standing (the earlier ones at their goals, the later ones at
        their starts), the team stays connected when the robots standing keep
        λ₂ above ``communication.min_lambda2`` among themselves and the one
        moving stays in range (and sight) of one of them: it is planned
        tethered to all of them, leaving its start once the robot before it
        has arrived. The orders whose standing robots stay connected at every
        move are tried in turn (the plans of a common prefix shared); the
        first plan found is returned, checked later like any other. Slow by
        design (the makespan is about the sum of the trips): a last resort,
        which gives up at ``until`` (``time.perf_counter()``).

        Returns:
            (the plan or None, what was tried, for the failure's reason).
        """
        prob = self.problem
        names = list(prob.names)
        n = len(names)
        if n < 2 or n > ONE_AT_A_TIME_ROBOTS:
            return None, ""
        starts = np.array([r.start for r in prob.robots], dtype=float)
        goals = np.array([r.goal for r in prob.robots], dtype=float)
        comm, obstacles = prob.communication, prob.world.obstacles
        ok_cache: dict[tuple[frozenset[int], int], bool] = {}

        def standing_ok(moved: frozenset[int], mover: int) -> bool:
            """Whether the robots standing while ``mover`` moves keep λ₂ above the threshold."""
            key = (moved, mover)
            got = ok_cache.get(key)
            if got is None:
                rest = [i for i in range(n) if i != mover]
                pts = np.array([goals[i] if i in moved else starts[i] for i in rest])
                w = communication_weights(pts, comm, obstacles=obstacles)
                got = ok_cache[key] = len(rest) < 2 or (
                    algebraic_connectivity(w) > comm.min_lambda2
                )
            return got

        orders = []
        for perm in itertools.permutations(range(n)):
            moved: frozenset[int] = frozenset()
            for i in perm:
                if not standing_ok(moved, i):
                    break
                moved = moved | {i}
            else:
                orders.append(tuple(names[i] for i in perm))
        if not orders:
            return None, "no order keeps the robots standing connected at every move"
        prefixes: dict[tuple[str, ...], dict[str, RobotPlan] | PlanningFailed] = {(): {}}
        tried = 0
        for order in orders:
            if time.perf_counter() >= until:
                break
            tried += 1
            planned: dict[str, RobotPlan] | PlanningFailed = {}
            for k in range(1, n + 1):
                got = prefixes.get(order[:k])
                if got is None:
                    before = prefixes[order[: k - 1]]
                    assert isinstance(before, dict)
                    release = max((p.arrival_time for p in before.values()), default=0.0)
                    try:
                        plan_k, _ = self._plan_robot(
                            order[k - 1],
                            before,
                            True,
                            deadline=until,
                            protected=None,
                            release=release,
                            tether_waiting=True,
                        )
                        got = {**before, order[k - 1]: plan_k}
                    except PlanningFailed as err:
                        got = err
                    prefixes[order[:k]] = got
                planned = got
                if isinstance(got, PlanningFailed):
                    break
            if isinstance(planned, dict):
                plan = Plan(
                    prob,
                    order,
                    tuple(planned[m] for m in names),
                    connectivity=True,
                    info={"scenario": self.scenario, "one_at_a_time": True},
                )
                return plan, ""
        return None, (
            f"{len(orders)} orders keep the robots standing connected at every move; "
            f"{tried} tried, none planned"
        )

    def _relay_allowed(self) -> bool:
        """Whether the relay search may plan this team.

        Up to :data:`RELAY_ROBOTS` robots, and none held (a replan's robots in
        trouble, which cannot be relied on to leave their stop points in time:
        a relay plan moves every robot on a schedule of its own).
        """
        return len(self.problem.names) <= RELAY_ROBOTS and not self.held

    def _relay_only(self, failure: PlanningFailed, t0: float) -> Plan:
        """With no tether-compatible order: the relay search (:mod:`planner.relay`) alone.

        A relay move needs a link only within :data:`planner.relay.MARGINS` of the
        range or of an obstacle, not the tether's margin, and no order: bench
        seeds 59 and 82 (line of sight, 5 robots), whose goal links pass within
        the tether's 0.15 m of an obstacle, plan in 0.04-0.1 s.

        Raises:
            PlanningFailed: ``failure``, with why the relay search found nothing.
        """
        budget = self.problem.settings.time_budget
        until = max(t0 + budget / (1 + CHECK_RESERVE), time.perf_counter() + RELAY_LEAST)
        got, why = relay_plan(self, until)
        if got is None:
            raise PlanningFailed(None, f"{failure.reason}; {why}") from failure
        try:
            plan = self._checked(got)
        except PlanningFailed as err:
            why = f"the relay plan failed the check: {err}"
            raise PlanningFailed(None, f"{failure.reason}; {why}") from err
        out = _with_time(plan, t0, [(plan.order, "ok (relay moves: no tether-compatible order)")])
        out.info["first_plan_time"] = out.planning_time
        return out

    def check_tether(self) -> None:
        """Fail at once when no order can keep the tether invariant (connectivity on).

        Every robot after the first must start in tether range of an earlier
        robot's start and end in tether range of an earlier robot's goal
        (:meth:`tether_links`). So the start and the goal configurations must
        be connected under those links, and some order must join every robot
        to earlier ones in both at once: the greedy order from some robot
        (:meth:`_connected_order`) finds one if any exists, since a robot that
        can join a set of robots can join any larger one.

        Raises:
            PlanningFailed: no tether-compatible order exists; the message names
                the components and the scenario's links that are no tether.
        """
        prob = self.problem
        names = list(prob.names)
        if len(names) < 2:
            return
        for which, linked in zip(("start", "goal"), self.end_links(), strict=True):
            pts = np.array([getattr(r, which) for r in prob.robots])
            comps = components(linked, names)
            if len(comps) == 1:
                continue
            text = " and ".join("{" + ", ".join(c) + "}" for c in comps)
            label = {n: k for k, c in enumerate(comps) for n in c}
            exact = communication_links(pts, prob.communication, prob.world.obstacles)
            lost = [
                f"{names[i]}-{names[j]}"
                for i, j in np.argwhere(np.triu(exact & ~linked, 1)).tolist()
                if label[names[i]] != label[names[j]]
            ]
            why = ""
            if lost:
                margin = self._still_sight()[0].margin  # type: ignore[union-attr]
                why = (
                    f"; the line of sight of {', '.join(lost[:4])} passes within the "
                    f"checker's {margin * 1e6:.1f} µm allowance of an obstacle"
                )
            raise PlanningFailed(
                None,
                f"no order keeps the team connected: at the {which} the robots that may stay "
                f"tethered form components {text}{why}",
            )
        solo = self.solo_arrivals()
        if not any(self._connected_order(n, solo) for n in names):
            sight = " and sight" if prob.communication.line_of_sight else ""
            raise PlanningFailed(
                None,
                "no order keeps the team connected: in none does every robot start in "
                f"range{sight} of an earlier robot's start and end in range{sight} of an "
                "earlier robot's goal",
            )

    def _after_failure(
        self, order: tuple[str, ...], err: PlanningFailed, connectivity: bool | None
    ) -> list[tuple[str, ...]]:
        """The orders to try after ``order`` failed at robot ``err.robot`` (X), best first.

        With connectivity, X later first: the robots before it as they were,
        then the greedy tether-compatible order of the others with X not next
        (a robot planned between them may be the one X can stay tethered to; a
        5-robot line-of-sight team, seed 7: r2 > r1 > r3 ... fails at r3, r2 >
        r1 > r4 > r3 ... works; its prefix is cached, so it is the cheaper try);
        then X first, the greedy tether-compatible order from it
        (:meth:`_connected_order`, robots blocking others' paths late).
        Without connectivity, ``order`` with X moved to the front. Empty when
        the failure names no robot or X is first already.
        """
        name = err.robot
        if name is None or name not in order or order[0] == name:
            return []
        conn = self.problem.settings.connectivity if connectivity is None else connectivity
        if not conn:
            return [(name, *(n for n in order if n != name))]
        score = self.blocking_scores()
        solo = self.solo_arrivals()
        k = order.index(name)
        got = [
            self._connected_order(order[0], solo, score=score, prefix=order[:k], not_next=name),
            self._connected_order(name, solo, score=score),
        ]
        return [o for o in got if o is not None]

    def _held_orders(
        self,
        failures: list[tuple[tuple[str, ...], PlanningFailed]],
        attempt: Callable[..., PlanningFailed | None],
        room: Callable[[], bool],
        found: list[Plan],
    ) -> None:
        """Failed orders again, the robots before the failed robot held at their starts.

        With a tether the robots planned first run ahead and the later ones
        can only follow; when robot X cannot keep up, the robots before it wait
        at their starts (in range of each other, as at t=0) until a release
        time while X sets off, then go. Release times, latest first: twice X's
        arrival alone, its arrival, its arrivals at the vertices of its
        shortest path. Of the first :data:`HELD_ORDERS` failed orders, until one
        plans or ``room`` has no time for another. Random 5-robot line-of-sight
        teams with no working order among all 120 (seeds 27, 55, 56, 60, 61, 96,
        99): with the first 6 heuristic orders held this way, 60, 96 and 99
        plan; ``auto`` with a 30 s budget plans 96 and 99 (in 9.8 s and 26 s).
        When a held order fails at a later robot Y whose start the robots
        before it leave too soon (:class:`planner.errors.LeftTooSoon`: starts
        in range of a hub robot's start only, counted exactly), the robots
        before Y are held too, and so on (since stop 38).
        """
        # a robot that cannot stand at its start or goal fails whatever the timing
        failures = [(o, e) for o, e in failures if not isinstance(e, EndpointFailed)]
        for order, err in failures[:HELD_ORDERS]:
            name = err.robot
            if name is None or name not in order or order[0] == name:
                continue
            k = order.index(name)
            arrivals = self.solo_plan(self.problem.robot(name)).motion.arrivals
            times = sorted({2.0 * float(arrivals[-1]), *arrivals.tolist()}, reverse=True)
            for t_hold in times:
                held = k
                while True:
                    if not room():
                        return
                    err2 = attempt(order, {n: t_hold for n in order[:held]})
                    if found:
                        return
                    # a later robot whose start the robots before it leave too soon:
                    # hold those too (a start in range of a hub's start only)
                    if not isinstance(err2, LeftTooSoon) or err2.robot not in order:
                        break
                    nxt = order.index(err2.robot)
                    if nxt <= held:
                        break
                    held = nxt

    def candidate_orders(self, connectivity: bool | None = None) -> list[tuple[str, ...]]:
        """Heuristic orders, best first, without duplicates.

        With connectivity (``planner.connectivity`` unless overridden)
        tether-compatible orders come first.
        """
        prob = self.problem
        conn = prob.settings.connectivity if connectivity is None else connectivity
        names = list(prob.names)
        solo = self.solo_arrivals()
        cands: list[tuple[str, ...]] = []
        slow_first = tuple(sorted(names, key=lambda n: -solo[n]))
        fast_first = slow_first[::-1]
        if conn:
            # greedy tether-compatible orders: first one that sends robots blocking
            # others' paths late (and robots starting on them early) as far as the tether
            # allows, then slowest first (a follower can wait for a leader), then
            # shortest trips first (they clear the way early)
            score = self.blocking_scores()
            for root in sorted(names, key=lambda n: (score[n], -solo[n])):
                o = self._connected_order(root, solo, score=score)
                if o is not None:
                    cands.append(o)
                    break
            roots = [(r, True) for r in slow_first]
            roots.insert(1, (fast_first[0], False))
            for root, slow in roots:
                o = self._connected_order(root, solo, slow)
                if o is not None:
                    cands.append(o)
        # slowest first re-sorted so that robots parking on others' paths go late and
        # robots starting on others' paths early, both ways of counting (slowest first
        # breaks the ties better than the paper's order: 5.4 s against 15.6 s median for
        # one order of 50 robots, 5 seeds, the same quality at 10); counted at both ends
        # first: with starts protected lazily its one order is the better one (sum of
        # arrivals 1.108x / 1.111x / 1.160x against 1.121x / 1.116x / 1.192x of the
        # bound at 10 / 25 / 50 robots, median; makespan at 50 robots 1.04x / 1.08x
        # against 1.06x / 1.20x, median / max)
        cands += [self.blocking_order(slow_first, both_ends=b) for b in (True, False)]
        cands.append(self.paper_order(solo))
        cands.append(slow_first)
        cands.append(fast_first)
        cands.append(tuple(names))
        seen: set[tuple[str, ...]] = set()
        return [o for o in cands if not (o in seen or seen.add(o))]  # type: ignore[func-returns-value]

    def blocking_scores(self, both_ends: bool = False) -> dict[str, int]:
        """How much each robot should go late because it blocks others' shortest paths.

        Robot i *blocks* robot j's path when its goal or its start lies within
        their separation of j's shortest path (alone, on the visibility
        graph). Planned before j, a robot parking on j's path makes j detour
        or wait for it; planned after j, a robot starting on j's path does the
        same when its start is protected (earlier robots then avoid it for
        good), and otherwise must leave before j passes. So robots
        whose goals lie on others' paths should go late and robots whose
        starts do, early: the score is (paths its goal lies on) − (paths its
        start lies on). With ``both_ends`` each precedence counts at both of
        its robots (out-degree minus in-degree of the precedence graph, the
        ordering rule of the greedy feedback-arc-set heuristic): also + the
        starts on its own path − the goals on its own path. Cached.
        """
        got = self._blocking.get(both_ends)
        if got is not None:
            return got
        robots = self.problem.robots
        clear = self.problem.clearances()
        starts = np.array([r.start for r in robots])
        goals = np.array([r.goal for r in robots])
        radius = np.array([r.radius for r in robots])
        n = len(robots)
        on_goal = np.zeros((n, n), dtype=bool)  # [i, j]: goal of i on the path of j
        on_start = np.zeros((n, n), dtype=bool)
        for j, r in enumerate(robots):
            path = self.graph(r).points[list(self.shortest_path(r).vertices)]
            sep = radius + radius[j] + clear[:, j]
            on_goal[:, j] = near_path(goals, path, sep)
            on_start[:, j] = near_path(starts, path, sep)
        np.fill_diagonal(on_goal, False)
        np.fill_diagonal(on_start, False)
        score = on_goal.sum(axis=1) - on_start.sum(axis=1)
        if both_ends:
            score = score + on_start.sum(axis=0) - on_goal.sum(axis=0)
        got = self._blocking[both_ends] = {
            r.name: int(v) for r, v in zip(robots, score, strict=True)
        }
        return got

    def blocking_order(self, base: tuple[str, ...], both_ends: bool = False) -> tuple[str, ...]:
        """``base`` sorted by :meth:`blocking_scores` (lowest first), ties in ``base`` order."""
        score = self.blocking_scores(both_ends)
        pos = {name: k for k, name in enumerate(base)}
        return tuple(sorted(base, key=lambda name: (score[name], pos[name])))

    def paper_order(self, solo: dict[str, float] | None = None) -> tuple[str, ...]:
        """The paper's priority: structural importance for λ₂, then path weight.

        A robot's importance is how much λ₂ of the start and of the goal
        communication graphs drops without it; ties go to the longer path.
        """
        prob = self.problem
        solo = solo or self.solo_arrivals()
        starts = np.array([r.start for r in prob.robots])
        goals = np.array([r.goal for r in prob.robots])
        obstacles = prob.world.obstacles
        weights = [
            communication_weights(p, prob.communication, obstacles=obstacles)
            for p in (starts, goals)
        ]
        n = len(prob.robots)
        # every robot left out in turn: the n graphs of n - 1 robots, solved as stacks
        keep = np.array([[j for j in range(n) if j != i] for i in range(n)]).reshape(n, n - 1)
        chunk = max(1, PAPER_STACK // max((n - 1) ** 2, 1))
        drop = np.zeros(n)
        for w in weights:
            drop += algebraic_connectivity(w)
            if n <= 2:
                continue  # one robot left: λ₂ = 0
            for a in range(0, n, chunk):
                k = keep[a : a + chunk]
                drop[a : a + chunk] -= lambda2_series(w[k[:, :, None], k[:, None, :]])
        score = {
            r.name: (round(float(drop[i]), 9), solo[r.name]) for i, r in enumerate(prob.robots)
        }
        return tuple(sorted(prob.names, key=lambda m: (-score[m][0], -score[m][1])))

    def end_links(self) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`tether_links` at the starts, at the goals), in scenario order (cached)."""
        if self._links_at_ends is None:
            prob = self.problem
            self._links_at_ends = (
                self.tether_links(np.array([r.start for r in prob.robots])),
                self.tether_links(np.array([r.goal for r in prob.robots])),
            )
        return self._links_at_ends

    def _tether_compatible(self, order: tuple[str, ...]) -> bool:
        """Whether every robot after the first starts and ends in tether range of earlier ones."""
        at_start, at_goal = self.end_links()
        idx = [self.problem.names.index(n) for n in order]
        return all(
            at_start[i, idx[:k]].any() and at_goal[i, idx[:k]].any() for k, i in enumerate(idx) if k
        )

    def _connected_order(
        self,
        root: str,
        solo: dict[str, float],
        slow: bool = True,
        score: dict[str, int] | None = None,
        prefix: tuple[str, ...] = (),
        not_next: str | None = None,
    ) -> tuple[str, ...] | None:
        """Greedy tether-compatible order from ``root``, slowest (or fastest) next.

        Each next robot is linked to an earlier one at start and at goal
        (:meth:`tether_links`); ``None`` if no robot qualifies at some step.
        With ``score`` (:meth:`blocking_scores`) the lowest score goes next,
        then the slowest. With ``prefix`` (starting with ``root``) the order
        begins with it, and ``not_next`` is not the robot right after it.
        """
        prob = self.problem
        idx = {n: i for i, n in enumerate(prob.names)}
        at_start, at_goal = self.end_links()
        order = list(prefix) or [root]
        left = set(prob.names) - set(order)
        while left:
            ok = [
                n
                for n in left
                if any(at_start[idx[n], idx[m]] for m in order)
                and any(at_goal[idx[n], idx[m]] for m in order)
                and not (n == not_next and len(order) == len(prefix))
            ]
            if not ok:
                return None
            if score is not None:
                nxt = min(ok, key=lambda n: (score[n], -solo[n]))
            else:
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
        w0 = self._work
        prob = self.problem
        conn = prob.settings.connectivity if connectivity is None else connectivity
        mode = prob.settings.order if order is None else order
        if conn:
            try:
                self.check_tether()
            except PlanningFailed as err:
                if mode not in ("auto", "best") or not self._relay_allowed():
                    raise
                return self._relay_only(err, t0)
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
            cands = self.candidate_orders(connectivity)
            exhaustive = False
        tried: list[tuple[tuple[str, ...], str]] = []
        found: list[Plan] = []
        last_error: PlanningFailed | None = None
        # the final check is part of the budget: its time on the first plan (times
        # CHECK_RESERVE) is kept free at the end (50 robots: 0.3 s without, 0.8 s with
        # connectivity, which used to run past the budget)
        checked: Plan | None = None
        reserve = 0.0
        first_time: float | None = None  # when the first plan passed the check

        spent: list[float] = []
        plain: dict[tuple[str, ...], float] = {}  # orders planned as they are: their times
        held_runs: list[tuple[str, ...]] = []  # orders planned with robots held back

        failures: list[tuple[tuple[str, ...], PlanningFailed]] = []

        def certify(p: Plan) -> None:
            """Check the first plan found: its time sets the reserve."""
            nonlocal checked, last_error, reserve, first_time
            t_c = time.perf_counter()
            try:
                checked = self._checked(p)
                first_time = time.perf_counter() - t0
            except PlanningFailed as err:  # a planner bug, or λ₂ dipping between samples
                found.remove(p)
                tried.append((p.order, f"failed the check: {err}"))
                last_error = err
            reserve = CHECK_RESERVE * (time.perf_counter() - t_c)

        def attempt(
            o: tuple[str, ...], release: dict[str, float] | None = None
        ) -> PlanningFailed | None:
            nonlocal last_error
            t_a = time.perf_counter()
            bound = min((self.score(p) for p in found), default=None)
            # once there is a plan, the budget ends every further order
            deadline = end() if found else None
            held = ""
            failure: PlanningFailed | None = None
            if release:
                held = f" (robots {', '.join(release)} held at their starts until "
                held += f"{max(release.values()):.2f} s)"
            try:
                found.append(
                    self.plan_order(
                        o,
                        connectivity,
                        check=False,
                        bound=bound,
                        deadline=deadline,
                        release=release,
                    )
                )
                tried.append((o, "ok" + held))
            except PlanningFailed as err:
                tried.append((o, f"failed{held}: {err}"))
                last_error = failure = err
                if not release:
                    failures.append((o, err))
            spent.append(time.perf_counter() - t_a)
            if release:
                held_runs.append(o)
            else:
                plain[o] = spent[-1]
            if found and checked is None and mode == "auto" and not exhaustive:
                certify(found[-1])
            return failure

        def end() -> float:
            """When the search ends (``time.perf_counter()``), the final check's time kept."""
            return t0 + budget - reserve

        def room(expect: float | None = None) -> bool:
            """Whether one more step (by default an order as long as the longest so far) fits."""
            if expect is None:
                expect = max(spent, default=0.0)
            return time.perf_counter() + expect <= end()

        i = 0
        while i < len(cands):
            o = cands[i]
            # out of budget the search ends, except that without a plan in hand the
            # first two heuristic orders are always tried (the first can fail late)
            if i > 0 and not room() and (found or i >= MIN_ORDERS or exhaustive):
                break
            attempt(o)
            if not exhaustive and mode == "auto":
                if found and i >= AUTO_CANDIDATES - 1:
                    break
                if not found and last_error is not None:
                    nxt = [
                        n
                        for n in self._after_failure(o, last_error, connectivity)
                        if n not in cands
                    ]
                    cands[i + 1 : i + 1] = list(dict.fromkeys(nxt))  # tried next
            i += 1
        if found and mode == "auto" and not exhaustive:
            self._improve(found, tried, attempt, room)
        # the last resort with connectivity, planned as soon as the heuristic orders have
        # failed (it takes well under a second for 5 robots) and used only if no priority
        # order plans in the rest of the budget
        alone, alone_plan, alone_time, relay = "", None, None, ""
        if not found and conn:  # then the held orders
            now = time.perf_counter()
            got, alone = self._one_at_a_time(now + ALONE_SHARE * max(end() - now, 0.0))
            if got is None and self._relay_allowed():
                # the team crawling one robot and one edge at a time (planner.relay)
                now = time.perf_counter()
                share = max(RELAY_SHARE * max(end() - now, 0.0), RELAY_LEAST)
                got, relay = relay_plan(self, now + share)
            if got is not None:
                t_c = time.perf_counter()
                try:
                    alone_plan = self._checked(got)
                    alone_time = time.perf_counter() - t0
                    reserve = CHECK_RESERVE * (time.perf_counter() - t_c)
                except PlanningFailed as err:
                    if got.info.get("relay"):
                        relay = f"the relay plan failed the check: {err}"
                    else:
                        alone = f"its plan failed the check: {err}"
            self._held_orders(failures, attempt, room, found)
        n_orders = math.factorial(len(prob.names)) if len(prob.names) <= 12 else None
        if not found and not exhaustive:
            rng = np.random.default_rng(0)
            # room for one more order as long as the longest planned as it is: the
            # held orders' searches (robots waiting, then catching up) take longer
            while room(max(plain.values(), default=0.0)) and not found:
                if n_orders is not None and len(plain) >= n_orders:
                    break  # every order has been tried
                o = tuple(rng.permutation(list(prob.names)).tolist())
                if o not in plain:
                    attempt(o)
        if alone_plan is not None and not found:
            found.append(alone_plan)
            checked = alone_plan
            first_time = alone_time
            how = "relay moves" if alone_plan.info.get("relay") else "moving one robot at a time"
            tried.append((alone_plan.order, f"ok ({how})"))
        ranked = sorted(found, key=self.score)
        rounds_stop = ""
        if ranked and mode == "auto" and not exhaustive:
            # a re-plan running past the end is given up
            better = self._reinsert(ranked[0], room, end())
            better, rounds_stop = self._restarted_neighbourhoods(better, room, end(), w0)
            if better is not ranked[0]:
                ranked.insert(0, better)  # it scores better
        # only the plan returned is checked (if it fails, the next best: λ₂ can dip
        # between the screening samples; the improved plan falls back to its base)
        best: Plan | None = None
        for p in ranked:
            if p is checked:
                best = p
                break
            try:
                best = self._checked(p)
                break
            except PlanningFailed as err:
                tried.append((p.order, f"failed the final check: {err}"))
                last_error = err
        if best is None:
            if n_orders is not None and len(plain) >= n_orders:
                # a definite answer (for the planner's tethered prioritised plans)
                reason = f"no priority order gave a valid plan: all {n_orders} orders tried"
                if held_runs:
                    reason += f" (and {len(held_runs)} with robots held at their starts)"
            else:  # the budget ended the search
                reason = (
                    f"no priority order gave a valid plan ({len(tried)} tried within the "
                    f"{budget:g} s time budget)"
                )
            if alone:
                reason += f"; moving one robot at a time: {alone}"
            if relay:
                reason += f"; {relay}"
            reason += f"; last failure: {last_error}"
            raise PlanningFailed(None, reason) from last_error
        out = _with_time(best, t0, tried)
        if first_time is not None:
            out.info["first_plan_time"] = first_time
        if rounds_stop:
            out.info["rounds_stopped"] = rounds_stop
        return out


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
