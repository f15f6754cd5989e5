"""Improvement rounds of ``auto`` on the plan in hand, and the score they lower.

Re-insertion rounds (:meth:`PlanImprovement._reinsert`: each delayed robot
re-planned against everyone else's final motion, kept if it arrives
earlier, and with connectivity if the team's λ₂ stays above the threshold)
and neighbourhood rounds (:meth:`PlanImprovement._neighbourhoods`: a delayed
robot and robots passing near it re-planned together, kept if the score
improves, and with connectivity if λ₂ stays above the threshold; restarted
with other random draws while that pays,
:meth:`PlanImprovement._restarted_neighbourhoods`). With connectivity both
re-plan untethered first, and tethered only when the team is lost. Their
searches try detour rings near the robot's path first (:data:`IMPROVE_PASSES`,
and :data:`TETHERED_PASSES` with a tether). The score (:meth:`PlanImprovement.score`) is
the makespan and the sum of arrivals, each over its lower bound. Mixed into
:class:`planner.prioritized.PrioritizedPlanner` with the order search
(:mod:`planner.orders`), which runs these rounds on its best plan.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from planner.errors import OutOfTime, PlanningFailed
from planner.parts import PlannerParts
from planner.plan import Plan, RobotPlan

#: A neighbourhood round's re-plan: the robot, the motions it is planned after, its
#: bound, and whether it is tethered.
_ReplanKey = tuple[str, frozenset[tuple[str, bytes, bytes]], float, bool]
#: Re-insertion rounds of ``auto`` on the plan it returns.
REINSERT_ROUNDS = 3
#: Neighbourhood rounds of ``auto``: robots re-planned together, and
#: tries in a row without improvement before they stop. Groups of up to 8 (3 before
#: stop 22): mean score (makespan plus sum of arrivals over their bounds) 2.0717 ->
#: 2.0621 on 12 seeds of 25 robots (250-261), 2.0320 -> 2.0299 on 10 of 10 robots
#: (100-109), which also stop sooner (median 1.10 -> 0.96 s); 5 and 12 did less.
LNS_SIZE = 8
#: ... and they stop after this many rounds in a row without improvement, or as many
#: as there are robots when that is more (a round per robot: the delayed robot of a
#: round is drawn, so the more robots, the more rounds until each had its chance).
#: Since stop 24: 25 robots, seeds 250-261, mean score 2.0562 -> 2.0528 and 2.0548
#: (two runs; 50 rounds: 2.0536, taking the whole budget), the teams of 12 robots or
#: fewer unchanged (20 rounds on 10 robots: 2.0299 -> 2.0298, max 0.98 -> 1.32 s).
LNS_PATIENCE = 12
#: ... and only once the work since the last improvement (the planner's work clock:
#: edge evaluations) is this many times the work of the whole plan until then, from
#: its first order: the longer the search has been productive, the longer it keeps
#: trying. Since stop 26 (before, the rounds stopped after the patience alone: 0): 25
#: robots, seeds 250-261, mean score 2.0528 / 2.0548 -> 2.0472 / 2.0510 / 2.0514 /
#: 2.0496 (2: 2.0451 / 2.0463 / 2.0493 / 2.0513, interleaved with those, the same within
#: the noise of these budget-bound runs; 0.5: 2.0511; rounds until the budget ends:
#: 2.0505); 10 robots, seeds 100-109 (deterministic), 2.0299 -> 2.0223 (2: 2.0218 for
#: about a fifth more work: bench seeds 100-102, 54 / 59 / 33 against 60 / 71 / 46
#: thousand edge evaluations; 0.5: 2.0295; until the budget ends: 2.0106 in 10 s).
LNS_STALL = 1.0
#: Why the neighbourhood rounds stopped (``info["rounds_stopped"]`` of a plan of ``auto``).
ROUNDS_STOPPED = {
    "stalled": (
        f"no improvement for {LNS_STALL:g}× the work (edge evaluations) done before "
        "the last improvement, nor from restarting with other random draws"
    ),
    "repeats": "every group drawn had been re-planned already",
    "no delay": "no robot arrives later than alone",
    "budget": "the time budget ended",
}
#: The searches of a robot re-planned by those rounds: detour rings near its path
#: first (every other robot is planned, so none is ignored).
IMPROVE_PASSES: tuple[tuple[bool | Literal["near"], bool], ...] = (("near", False), (True, False))
#: The same with a tether (re-insertion with connectivity): the near rings only, and
#: tethered to the few robots most often in range only (``all_tethers=False``); the
#: searches with every ring rarely succeed with a tether and cost the most, and a
#: failure with the few was most often repeated, evaluation for evaluation, with all
#: of them (10 robots, seeds 100-105: the same plans, up to 0.7 s sooner; 25 robots,
#: seeds 250-252: mean sum of arrivals 1.1183x -> 1.1177x -> 1.1163x in the same budget).
TETHERED_PASSES: tuple[tuple[bool | Literal["near"], bool], ...] = (("near", False),)
#: Time step of the λ₂ screening of candidate plans (the chosen plan is checked finely) [s].
COARSE_DT = 0.05


class PlanImprovement(PlannerParts):
    """Re-insertion and neighbourhood rounds, and the score (mixed into the planner)."""

    def _score_bound(self, planned: dict[str, RobotPlan]) -> float:
        """Least :meth:`score` of any plan extending ``planned`` (a true lower bound)."""
        least = self.least_arrivals()
        arr = [p.motion.arrival_time for p in planned.values()]
        return self._score_arrivals(
            arr + [least[n] for n in self.problem.names if n not in planned]
        )

    def least_arrivals(self) -> dict[str, float]:
        """Each robot's least motion time to its goal on any graph it may plan on [s].

        The least sum of rest-to-rest segment times from start to goal on the
        robot's visibility graph with detour vertices (a superset of the plain
        one), ignoring turns and everyone else: no plan of that robot arrives
        earlier. It can be below :meth:`solo_arrivals` (the shortest path,
        timed): every vertex is a stop, and a longer route through a detour
        vertex with fewer of them can be faster.
        """
        if not self._least:
            for r in self.problem.robots:
                g = self.graph(r, detours=True)
                t = self._edge_profiles(g, r.limits).time_to_go(g.vertex("goal", r.name))
                self._least[r.name] = float(t[g.vertex("start", r.name)])
        return self._least

    def score(self, plan: Plan) -> float:
        """Order-search objective: makespan and sum of arrivals, each over its lower bound."""
        return self._score_arrivals([r.arrival_time for r in plan.robots])

    def _score_arrivals(self, arrivals: list[float]) -> float:
        """:meth:`score` of a team's arrival times."""
        lb_make, lb_sum = self._lower_bounds()
        return max(arrivals) / lb_make + sum(arrivals) / lb_sum

    def _arrival_bound(self, others: list[float], target: float) -> float:
        """The arrival below which one more robot keeps :meth:`score` under ``target``.

        ``others`` are the arrivals of the rest of the team (or lower bounds
        of them); the score grows with the arrival, so any later one cannot
        reach the target.
        """
        lb_make, lb_sum = self._lower_bounds()
        m0, s0 = max(others, default=0.0), sum(others)
        a = (target - m0 / lb_make - s0 / lb_sum) * lb_sum  # while it is not the last
        if a <= m0:
            return a
        return (target - s0 / lb_sum) / (1 / lb_make + 1 / lb_sum)

    def _lower_bounds(self) -> tuple[float, float]:
        solo = list(self.solo_arrivals().values())
        return max(max(solo), 1e-9), max(sum(solo), 1e-9)

    def _reinsert(
        self, plan: Plan, room: Callable[[float], bool], deadline: float = np.inf
    ) -> Plan:
        """Re-insertion rounds: re-plan delayed robots against everyone else's final motion.

        A large-neighbourhood search with neighbourhoods of one robot (Li et
        al., "Anytime multi-agent path finding via large neighborhood search",
        IJCAI 2021). In a prioritised plan a robot only
        avoided the robots before it; here it is re-planned, most delayed
        first, against the final motions of all the others (every pair then
        stays separated: the others already avoid each other), and keeps the
        new motion only if it arrives earlier. Makespan and sum of arrivals
        never grow. With connectivity, since the robots tethered to its old
        motion may lose the team, the new motion is kept only if λ₂ of the
        whole team, screened every :data:`COARSE_DT`, stays above the
        threshold (the plan returned is certified by the checker, and the
        plan before falls back if it fails). The robot is re-planned
        untethered first (since stop 30, as in :meth:`_neighbourhoods`), and
        when that motion arrives earlier but loses the team, again, tethered
        to the few robots most often in range, with the near detour rings
        only (:data:`TETHERED_PASSES`). On the 10-robot bench, seeds
        100–105, connectivity on, it took the sum of arrivals from 1.0635× to
        1.0519× of the solo bound (median; mean 1.0849× to 1.0645×) in about
        the same time (−0.5 to +0.3 s per seed); at 25 robots (3 seeds) the
        mean from 1.1202× to 1.1177×, using the rest of the budget (at 50, with
        every ring, 1.1656× to 1.1635×). Rounds repeat while some robot improves, up to
        :data:`REINSERT_ROUNDS`, while ``room`` allows one more re-plan (as
        long as the longest so far); a re-plan still running at ``deadline``
        (``time.perf_counter()``) is given up. The searches try detour rings
        near the robot's path first (:data:`IMPROVE_PASSES`) and stop as soon
        as they cannot beat the robot's arrival.

        Returns:
            the improved plan (``plan`` itself when nothing improved), with
            ``info["reinserted"]`` listing the robots re-planned, in turn.
        """
        solo = self.solo_arrivals()
        robots = {r.name: r for r in plan.robots}
        moved: list[str] = []
        longest = 0.0
        tried_at: dict[str, int] = {}  # len(moved) when a robot was last re-planned
        for _ in range(REINSERT_ROUNDS):
            improved = False
            delay = {n: r.arrival_time - solo[n] for n, r in robots.items()}
            for name in sorted(plan.order, key=lambda n: -delay[n]):
                if delay[name] <= 1e-6:
                    break
                if tried_at.get(name) == len(moved):
                    continue  # nobody moved since: the same re-plan again
                if not room(longest):
                    break
                tried_at[name] = len(moved)
                t0 = time.perf_counter()
                new = self._untethered_first(
                    plan,
                    functools.partial(self._reinserted, name, robots, deadline),
                    functools.partial(_arrival_of, name),
                    robots[name].arrival_time - 1e-6,
                )
                longest = max(longest, time.perf_counter() - t0)
                if new is not None:
                    robots = new
                    moved.append(name)
                    improved = True
            if not improved:
                break
        return _with_robots(plan, robots, "reinserted", moved)

    def _restarted_neighbourhoods(
        self,
        plan: Plan,
        room: Callable[[float], bool],
        deadline: float = np.inf,
        started: int | None = None,
    ) -> tuple[Plan, str]:
        """:meth:`_neighbourhoods`, restarted from the best plan while the restarts pay.

        When the rounds stall with time left, they start again from the plan
        they reached with other random draws (seed 1, 2, ...), each restart
        counting its stall from its own start: one that improves nothing
        stops after the patience, and ends the restarts; one that improves
        goes on like the first rounds. Since stop 30 (the rounds stopped at
        the first stall before): 25 robots, seeds 250-261, the two that
        stalled before the 10 s budget, 250 2.0536 -> 2.0450 (sum of
        arrivals 1.0536x -> 1.0450x, the bench's median seed), 254 the same
        (its first restart found nothing); 10 robots, seeds 100-129: mean
        score 1.9944 -> 1.9942 without connectivity (median time 0.42 ->
        0.50 s), 1.9990 -> 1.9950 with it (0.59 -> 0.64 s; the longest 1.31
        -> 1.23 s). A restart counting its stall like the first rounds (for
        as long again as all the work before): 250 2.0419, 254 2.0011, but
        10 robots with connectivity 1.9901 at a median 0.80 s (the longest
        1.50 s).

        Returns:
            as :meth:`_neighbourhoods`, ``info["replanned_groups"]`` listing
            the groups of every restart in turn.
        """
        plan, why = self._neighbourhoods(plan, room, deadline, started)
        seed = 0
        while why == "stalled":
            seed += 1
            again, why = self._neighbourhoods(plan, room, deadline, seed=seed)
            if again is plan:
                break  # nothing more from other draws
            plan = again
        return plan, why

    def _neighbourhoods(
        self,
        plan: Plan,
        room: Callable[[float], bool],
        deadline: float = np.inf,
        started: int | None = None,
        seed: int = 0,
    ) -> tuple[Plan, str]:
        """Neighbourhood rounds: re-plan a delayed robot with robots that pass near it.

        Each round draws a delayed robot (the more delayed, the likelier) and
        up to :data:`LNS_SIZE` - 1 robots that come within twice the
        separation of it while it moves, removes them, and plans them again
        one by one in a random order against everyone else (MAPF-LNS, Li et
        al. 2021, with agent-based neighbourhoods). A robot re-planned ignores
        the starts of the group's robots still to re-plan (but those of
        robots that cannot get out of the way,
        :attr:`planner.prioritized.PrioritizedPlanner.immovable`): like the
        lazy starts of :meth:`planner.prioritized.PrioritizedPlanner.plan_order`,
        they must leave in time, and the round fails when one cannot. Until
        stop 29 it avoided those starts for good (revised prioritised
        planning): 25 robots, seeds 250-261, mean score 2.0467 / 2.0468 (two
        runs) -> 2.0398 / 2.0406, median sum of arrivals 1.0661× / 1.0665× ->
        1.0594× / 1.0614× of the bound; 10 robots, seeds 100-109, 2.0223 ->
        2.0169; 50 robots, seeds 500-505, 2.1446 -> 2.1456 (the rounds have
        about 0.3 s of the 10 s budget there). The new motions are kept
        if the :meth:`score` improves. With connectivity (since stop 29;
        before, only the re-insertion rounds ran), since robots tethered to
        the old motions may lose the team, the new motions are kept only if
        λ₂ of the whole team, screened every :data:`COARSE_DT`, stays above
        the threshold (the plan returned is certified by the checker). 10
        robots, seeds 100-109, connectivity on: mean score 2.0720 -> 2.0141,
        mean sum 1.0772× -> 1.0560× (median time 0.54 -> 0.83 s); 25 robots,
        seeds 250-261: 2.0994 -> 2.0866, median sum 1.1409× -> 1.1088×; 50
        robots (500-505): the same. The group is planned untethered first
        (since stop 30), and again with each robot tethered to the few robots
        most often in range among all the others (:data:`TETHERED_PASSES`)
        only when untethered it improves the score but loses the team: a
        tether only narrows the searches, and a tethered search costs about
        four untethered ones. Stop 29 tethered every group; with this and the
        same in :meth:`_reinsert`: 10 robots, seeds 100-129, mean score
        1.9993 -> 1.9990, median time 0.86 -> 0.59 s, the longest 2.21 ->
        1.31 s; 25 robots, seeds 250-261 (10 s): 2.0868 -> 2.0635, median
        sum 1.1125× -> 1.0862×; 50 robots: 2.2352 -> 2.2347. Each robot's
        search is bounded by the latest arrival that can still improve it
        (:meth:`_arrival_bound`, the robots not re-planned yet at their solo
        arrivals), and a group drawn
        again before anything changed is not re-planned (it counts as a round
        without improvement). Stops after :data:`LNS_PATIENCE` rounds (or one
        per robot, when there are more) in a row without improvement once
        the work since the last improvement (the planner's work clock: edge
        evaluations, plus one per robot re-planned) is :data:`LNS_STALL`
        times the work from ``started`` (the work clock when the plan began;
        by default the rounds' own start) until then, or once that many of
        the groups drawn in a row were re-planned already, or
        when ``room`` has no time for another round (as long as the longest
        so far); a round still running
        at ``deadline`` is given up. Deterministic (seeded by ``seed``, and
        counted in work, not time) while the budget does not end them.

        Returns:
            the improved plan (``plan`` itself when nothing improved), with
            ``info["replanned_groups"]`` listing the groups kept, in turn (after
            those of ``plan``); and
            why the rounds stopped (a key of :data:`ROUNDS_STOPPED`).
        """
        solo = self.solo_arrivals()
        names = list(plan.order)
        robots = {r.name: r for r in plan.robots}
        radius = {r.name: r.radius for r in self.problem.robots}
        clear = self.problem.settings.clearance
        rng = np.random.default_rng(seed)
        groups: list[list[str]] = []
        tried: set[tuple[str, ...]] = set()  # groups re-planned since the last change
        near_of: dict[str, list[str]] = {}  # the robots near each robot, since then
        fails, longest = 0, 0.0
        replans: dict[_ReplanKey, tuple[RobotPlan | PlanningFailed, int]] = {}

        def score(rs: dict[str, RobotPlan]) -> float:
            return self._score_arrivals([r.arrival_time for r in rs.values()])

        patience = max(LNS_PATIENCE, len(names))
        since = self._work if started is None else started
        w_best = self._work  # the work clock when the plan in hand was last improved
        repeats = 0  # groups in a row drawn again before anything changed
        why = "budget"
        while room(longest):
            if fails >= patience:
                if repeats >= patience:
                    why = "repeats"  # the same few groups again and again
                    break
                if self._work - w_best >= LNS_STALL * (w_best - since):
                    why = "stalled"
                    break
            delay = np.array([robots[n].arrival_time - solo[n] for n in names])
            if not np.any(delay > 1e-6):
                why = "no delay"
                break
            w = np.maximum(delay, 0.0)
            d = names[int(rng.choice(len(names), p=w / w.sum()))]
            near = near_of.get(d)
            if near is None:  # the motions changed since d was last drawn
                t = np.linspace(0.0, robots[d].arrival_time, 200)
                at = robots[d].motion.position(t)
                near = near_of[d] = [
                    n
                    for n in names
                    if n != d
                    and np.min(np.linalg.norm(robots[n].motion.position(t) - at, axis=1))
                    < 2 * (radius[n] + radius[d] + clear)
                ]
            pick = rng.permutation(near)[: LNS_SIZE - 1].tolist() if near else []
            group = [str(n) for n in rng.permutation([d, *pick])]
            if tuple(group) in tried:
                fails += 1  # the same re-plans against the same motions: the same result
                repeats += 1
                continue
            repeats = 0
            tried.add(tuple(group))
            t0 = time.perf_counter()
            target = score(robots) - 1e-9
            trial = self._untethered_first(
                plan,
                functools.partial(self._replanned_group, group, robots, target, deadline, replans),
                score,
                target,
            )
            longest = max(longest, time.perf_counter() - t0)
            if trial is not None:
                robots = trial
                groups.append(group)
                fails = 0
                tried.clear()
                near_of.clear()
                w_best = self._work
            else:
                fails += 1
        return _with_robots(plan, robots, "replanned_groups", groups), why

    def _untethered_first(
        self,
        plan: Plan,
        motions: Callable[[bool], dict[str, RobotPlan]],
        key: Callable[[dict[str, RobotPlan]], float],
        target: float,
    ) -> dict[str, RobotPlan] | None:
        """The team's motions after a change of a round, planned untethered first.

        ``motions(tether)`` re-plans the change (a robot, or a group) and gives
        the whole team's motions; it improves when their ``key`` is below
        ``target``. A change that fails (:class:`PlanningFailed`) or does not
        improve untethered is given up: a tether only narrows the searches.
        With connectivity, one that improves but loses the team
        (:meth:`_stays_connected`: robots tethered to the old motions may
        lose it) is planned again tethered, and kept only if that improves
        and keeps the team.

        Returns:
            the team's new motions, or None.
        """
        for tether in (False, True) if plan.connectivity else (False,):
            try:
                trial = motions(tether)
            except PlanningFailed:
                return None
            if key(trial) >= target:
                return None
            if not plan.connectivity or self._stays_connected(plan, trial):
                return trial
        return None

    def _reinserted(
        self, name: str, robots: dict[str, RobotPlan], deadline: float, tether: bool
    ) -> dict[str, RobotPlan]:
        """The team with ``name`` re-planned against everyone else's motion, arriving earlier.

        Raises:
            PlanningFailed: it has no plan arriving earlier.
        """
        others = {n: r for n, r in robots.items() if n != name}
        got, _ = self._plan_robot(
            name,
            others,
            tether,
            TETHERED_PASSES if tether else IMPROVE_PASSES,
            robots[name].arrival_time - 1e-6,
            deadline,
            all_tethers=False,
        )
        return {**robots, name: got}

    def _replanned_group(
        self,
        group: list[str],
        robots: dict[str, RobotPlan],
        target: float,
        deadline: float,
        memo: dict[_ReplanKey, tuple[RobotPlan | PlanningFailed, int]],
        tether: bool,
    ) -> dict[str, RobotPlan]:
        """The team with ``group`` removed and re-planned one by one, in turn.

        Each robot's search is bounded by the latest arrival that can still
        bring the score below ``target``, the robots not re-planned yet
        counted at their solo arrivals (:meth:`_arrival_bound`): a search that
        cannot reach it stops early (most rounds fail).

        Raises:
            PlanningFailed: a robot of the group has no plan within its bound.
        """
        solo = self.solo_arrivals()
        trial = {n: r for n, r in robots.items() if n not in group}
        for k, n in enumerate(group):
            rest = [r.arrival_time for r in trial.values()]
            rest += [solo[m] for m in group[k + 1 :]]
            trial[n] = self._replan(
                n, trial, self._arrival_bound(rest, target), deadline, memo, tether
            )
        return trial

    def _stays_connected(self, plan: Plan, robots: dict[str, RobotPlan]) -> bool:
        """Whether ``plan`` with the motions of ``robots`` keeps λ₂ above the threshold.

        Screened every :data:`COARSE_DT` (the plan returned is certified by the checker).
        """
        trial = Plan(plan.problem, plan.order, tuple(robots[r.name] for r in plan.robots))
        lam = float(np.min(trial.lambda2(trial.time_grid(COARSE_DT))))
        return lam > self.problem.communication.min_lambda2

    def _replan(
        self,
        name: str,
        planned: dict[str, RobotPlan],
        before: float,
        deadline: float,
        memo: dict[_ReplanKey, tuple[RobotPlan | PlanningFailed, int]],
        conn: bool = False,
    ) -> RobotPlan:
        """A neighbourhood round's re-plan of ``name`` after ``planned``, remembered.

        The same robot against the same motions (the rest of the group waiting
        at their starts, which it may cross: :meth:`_neighbourhoods`) with the
        same bound is the same search: rounds drawing the same
        robots in other orders repeat many (10 robots, bench seeds 100 and 101:
        a third of the re-plans, 28 % of their edge evaluations). Its result,
        plan or failure, is given again, and the work clock is charged the
        work it took, so the rounds stop where they would have. With ``conn``
        the robot is tethered to the few robots most often in range
        (:data:`TETHERED_PASSES`; the same robot against the same motions
        untethered is another search).

        Raises:
            OutOfTime: ``deadline`` passed (never remembered).
            PlanningFailed: it has no plan arriving before ``before``.
        """
        key = (name, frozenset(r.fingerprint for r in planned.values()), before, conn)
        got = memo.get(key)
        if got is None:
            w0 = self._work
            result: RobotPlan | PlanningFailed
            try:
                result = self._plan_robot(
                    name,
                    planned,
                    conn,
                    TETHERED_PASSES if conn else IMPROVE_PASSES,
                    before,
                    deadline,
                    protected=self.immovable,
                    all_tethers=False,
                )[0]
            except OutOfTime:
                raise  # the budget ended it: not its result
            except PlanningFailed as err:
                result = err
            got = memo[key] = (result, self._work - w0)
        else:
            self._work += got[1]
        if isinstance(got[0], PlanningFailed):
            raise got[0].with_traceback(None)
        return got[0]


def _arrival_of(name: str, robots: dict[str, RobotPlan]) -> float:
    """The arrival time of ``name`` among ``robots`` [s]."""
    return robots[name].arrival_time


def _with_robots(plan: Plan, robots: dict[str, RobotPlan], key: str, changes: list[Any]) -> Plan:
    """``plan`` with the robots' motions of ``robots`` and ``changes`` after ``info[key]``.

    ``plan`` itself when there are no changes.
    """
    if not changes:
        return plan
    return Plan(
        plan.problem,
        plan.order,
        tuple(robots[r.name] for r in plan.robots),
        planning_time=plan.planning_time,
        connectivity=plan.connectivity,
        info={**plan.info, key: [*plan.info.get(key, []), *changes]},
    )
