"""The relay search: a connected team moved one robot and one edge at a time.

The last resort of :meth:`planner.orders.OrderSearch.plan` with connectivity,
after the priority orders and the team moving one robot at a time straight
to its goal (:meth:`~planner.orders.OrderSearch._one_at_a_time`) have failed,
or at once when no order is tether-compatible
(:meth:`~planner.orders.OrderSearch._relay_only`).
A priority order keeps each robot in range of one planned before it, and the
one-at-a-time plan sends each robot to its goal in one go while the others
stand at their starts or goals: neither lets a robot stop half-way as a relay
for the others. In a line-of-sight team whose goals spread out from a tight
cluster of starts (bench seed 61: five robots; none of the 120 orders plans,
and in every one-at-a-time order some move leaves the robots standing
disconnected) the team has to crawl: a robot moves ahead, stops where it
keeps the others in sight, the next catches up.

The search is over the team's configurations: each robot at a vertex of its
own visibility graph (its start, goal and the convex corners of the
obstacles as inflated for it). A move takes one robot along one edge of its
graph, rest to rest, while every other robot stands. It is allowed when

* the robots standing keep λ₂ above ``communication.min_lambda2`` among
  themselves, their links counted the checker's allowance longer (and past
  obstacles grown by it: :func:`_least_margin`), since the checker certifies
  λ₂ between its samples as if every robot moved at its top speed;
* the moving robot keeps the separation (radii plus the pair's clearance)
  from each robot standing, along the whole edge (exact: the distance from
  a point to a segment); and
* along the edge the whole team keeps λ₂ above the threshold, checked at
  samples ``STEP · m`` apart with every link of the moving robot counted as
  if it were ``m`` longer and in sight only past obstacles grown by ``m``
  (the margin ``m``: :data:`MARGINS`). With ``STEP / 2 < 1`` every instant
  lies within ``m`` of a sample, where each such link holds (the link's
  segment moves by less than ``m``, and its weight falls with distance), and
  a link can only raise λ₂: so the check bounds λ₂ from below between the
  samples too.

Weighted A* (each of :data:`WEIGHTS` while there is time, the plan that
scores best kept) orders the configurations by
the time spent, the moves being sequential, plus the sum of each robot's
least time from its vertex to its goal on its graph (a lower bound of the
time left). The expensive third check is made when a configuration is taken
from the queue (lazily), the two cheap ones when it is put in. The moves are
then timed (:func:`_timed`): in the search's order, each departs at the
first time tried at which the team's motion from then on, with the moves
still under way, passes the same checks, and at the latest once they have
all ended (and, for a robot that turns in place, once its turn has). The
independent checker passes the plan like any other
(:meth:`planner.prioritized.PrioritizedPlanner._checked`). The makespan is
1.2-2.5 times the slowest robot's trip alone on the bench's five-robot teams
(up to 3 and 5 times on ten- and twelve-robot ones): it is used only when
nothing else plans.

When the search finds no moves and time remains, it searches again with
stops along the edges too (:data:`SPLIT`, :func:`_subdivided`): a robot may
then stop part of the way along an edge, where the vertices of the graphs
are too far apart for the range.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from planner.connectivity import (
    algebraic_connectivity,
    lambda2_series,
    link_weights,
)
from planner.geometry import point_segment_distance
from planner.plan import Plan, RobotPlan
from planner.sight import Sight, links_blocked
from planner.sipp import CERT_MARGIN, certification_margin
from planner.timing import (
    SegmentProfile,
    TimedPath,
    heading,
    rest_to_rest_durations,
    segment_profile,
    turn_duration,
)
from planner.verify import VERIFY_DT
from planner.visibility import VertexKind, VisibilityGraph

if TYPE_CHECKING:
    from planner.parts import PlannerParts
    from planner.problem import CommunicationSpec, KinematicLimits, Problem

#: How much longer (and how much further from obstacles) the robots' links are
#: counted [m]: the first of these under which the start and the goal
#: configurations stay connected (bench seed 82's goal links pass 1-2 cm from an
#: obstacle: 0.01 m plans it, in 0.06 s), then the checker's own allowance.
MARGINS = (0.05, 0.02, 0.01, 0.005)
#: Spacing of the samples along a move at which λ₂ is checked, per margin (< 2).
STEP = 1.6
#: Every this many-th of them is checked first (a move that fails most often does so
#: on a stretch of its edge).
COARSE = 8
#: Weights of the time-to-go estimate tried in turn (weighted A*: the larger, the
#: greedier), all of them while there is time; the plan that scores best is kept
#: (bench seeds 55, 56, 59: 57.8, 71.2 and 32.5 s of makespan with the best of these,
#: 65.2, 84.3 and 41.8 s with weight 10 alone).
WEIGHTS = (10.0, 5.0, 3.0, 2.0, 1.5)
#: Configurations taken from the queue at most, per weight (a few ms each).
MAX_EXPANSIONS = 2_000
#: A move's departure is tried at its earliest time, then every this much later and
#: at the end of each move under way, until every move before it has ended [s]
#: (bench seeds 55, 56, 59, 61: makespans 36.4, 51.4, 25.3 and 33.6 s; 46.3, 55.3,
#: 29.3 and 38.2 s at the ends of moves only; 36.2, 51.4, 25.3 and 33.3 s with 0.25 s,
#: which takes twice as long).
DEPART_STEP = 0.5
#: When the search on the visibility graphs finds no moves, it searches again with
#: stops along the edges, at most this fraction of the communication range apart.
SPLIT = 0.25


def relay_plan(
    planner: PlannerParts, until: float, weights: tuple[float, ...] | None = None
) -> tuple[Plan | None, str]:
    """Search the relay moves of a connected team (see the module's docstring).

    Gives up at ``until`` (``time.perf_counter()``) or after
    :data:`MAX_EXPANSIONS` configurations.

    Returns:
        (the plan or None, what the search did, for the failure's reason).
    """
    prob = planner.problem
    if len(prob.robots) < 2:
        return None, "the relay search needs two robots or more"
    margins = _margins(prob)
    if margins is None:
        return None, (
            f"the start or the goal configuration is connected only within "
            f"{_least_margin(prob):.3g} m of the range or of an obstacle"
        )
    plain = [planner.graph(r) for r in prob.robots]
    plan, why = _relay(planner, plain, margins, until, weights, None)
    if plan is not None:
        return plan, ""
    why = f"the relay search found no moves ({why})"
    if time.perf_counter() >= until:
        return None, why
    # the robots may stop part of the way along an edge too
    step = SPLIT * prob.communication.range
    finer = [_subdivided(g, step) for g in plain]
    plan, why_finer = _relay(planner, finer, margins, until, weights, step)
    if plan is not None:
        return plan, ""
    return None, f"{why}, nor with stops every {step:.3g} m along the edges ({why_finer})"


def _relay(
    planner: PlannerParts,
    graphs: list[VisibilityGraph],
    margins: _Margins,
    until: float,
    weights: tuple[float, ...] | None,
    stops: float | None = None,
) -> tuple[Plan | None, str]:
    """The relay search on the robots' ``graphs``.

    ``stops``: how far apart the stops along their edges are (None: no stops).

    Returns:
        (the plan that scores best of the weights' or None, what each weight's
        search did).
    """
    prob = planner.problem
    robots = prob.robots
    n = len(robots)
    comm = prob.communication
    threshold = comm.min_lambda2
    pos = [g.points for g in graphs]
    start = tuple(g.vertex("start", r.name) for g, r in zip(graphs, robots, strict=True))
    # a robot that stays where it is ends at its start vertex (its goal vertex, at the
    # same point, has no edge to it)
    goal = tuple(
        s if r.start == r.goal else g.vertex("goal", r.name)
        for g, r, s in zip(graphs, robots, start, strict=True)
    )
    rad = np.array([r.radius for r in robots])
    sep = rad[:, None] + rad[None] + prob.clearances()
    # what the checker needs beyond the separation between its samples: the bow of two
    # robots' motions, or with a headway the motion of the moving robot's braking room
    vmax = np.array([r.limits.max_velocity for r in robots])
    amax = np.array([r.limits.max_acceleration for r in robots])
    cert = np.array(
        [
            certification_margin(vmax[i], vmax, amax[i], amax, prob.settings.headway)
            for i in range(n)
        ]
    )
    # each robot's least time from every vertex to its goal, by rest-to-rest edges
    dur = [_durations(g, r.limits) for g, r in zip(graphs, robots, strict=True)]
    to_go = [csgraph.dijkstra(d, directed=False, indices=t) for d, t in zip(dur, goal, strict=True)]
    margin, grown = margins.moving, margins.grown

    rows: dict[tuple[int, int, int], np.ndarray] = {}

    def row(j: int, m: int, vm: int) -> np.ndarray:
        """The weights of the links from robot j at each vertex to robot m standing at ``vm``.

        Counted the checker's allowance longer and past obstacles grown by it:
        the checker certifies λ₂ between its samples as if every robot moved at
        its top speed (:data:`planner.verify.VERIFY_DT`), so a link of two
        robots at rest just at the range is no link to it.
        """
        got = rows.get((j, m, vm))
        if got is None:
            got = rows[(j, m, vm)] = _pair_weights(
                pos[j], pos[m][vm], comm, margins.standing, margins.grown_standing
            )
        return got

    def link(j: int, vj: int, m: int, vm: int) -> float:
        """The weight of the link between robots j and m standing at those vertices."""
        return float(row(j, m, vm)[vj]) if j < m else float(row(m, j, vj)[vm])

    def standing(state: tuple[int, ...], skip: int) -> np.ndarray:
        """(n, n) the weights among the robots but ``skip`` where they stand (its row 0)."""
        w = np.zeros((n, n))
        for j, m in itertools.combinations([x for x in range(n) if x != skip], 2):
            w[j, m] = w[m, j] = link(j, state[j], m, state[m])
        return w

    standing_ok: dict[tuple[int, tuple[int, ...]], bool] = {}

    def others_ok(i: int, state: tuple[int, ...], base: np.ndarray) -> bool:
        """Whether the robots but ``i`` keep λ₂ above the threshold where they stand.

        ``base``: :func:`standing` of ``state`` without ``i``.
        """
        key = (i, state[:i] + state[i + 1 :])
        got = standing_ok.get(key)
        if got is None:
            if n <= 2:
                got = True
            else:
                keep = [j for j in range(n) if j != i]
                got = bool(lambda2_series(base[np.ix_(keep, keep)][None])[0] > threshold)
            standing_ok[key] = got
        return got

    def move_ok(i: int, state: tuple[int, ...], b: int) -> bool:
        """Whether the team keeps λ₂ above the threshold while ``i`` drives to vertex ``b``."""
        a_pt, b_pt = pos[i][state[i]], pos[i][b]
        length = float(np.linalg.norm(b_pt - a_pt))
        k = max(2, int(np.ceil(length / (STEP * margin))) + 1)
        others = [j for j in range(n) if j != i]
        pts = np.array([pos[j][state[j]] for j in others])
        base = standing(state, i)
        # every COARSE-th sample first: most moves that fail do so on a stretch of it
        coarse = np.zeros(k, dtype=bool)
        coarse[::COARSE] = coarse[-1] = True
        for part in (np.flatnonzero(coarse), np.flatnonzero(~coarse)):
            if not len(part):
                continue
            path = a_pt + (part / (k - 1))[:, None] * (b_pt - a_pt)
            # the moving robot's links as if ``margin`` longer, past obstacles grown by it
            wi = _pair_weights(path[:, None, :], pts[None, :, :], comm, margin, grown)
            w = np.repeat(base[None], len(part), axis=0)
            w[:, i, others] = wi
            w[:, others, i] = wi
            if not np.all(lambda2_series(w) > threshold):
                return False
        return True

    def successors(state: tuple[int, ...]) -> list[tuple[int, int, float]]:
        """(robot, vertex, duration) of each move that passes the cheap checks."""
        out: list[tuple[int, int, float]] = []
        pts = np.array([pos[j][state[j]] for j in range(n)])
        for i in range(n):
            base = standing(state, i)
            if not others_ok(i, state, base):
                continue
            lo, hi = dur[i].indptr[state[i]], dur[i].indptr[state[i] + 1]
            nbrs, times = dur[i].indices[lo:hi], dur[i].data[lo:hi]
            if not len(nbrs):
                continue
            a = np.repeat(pos[i][state[i]][None], len(nbrs), axis=0)
            b = pos[i][nbrs]
            ok = np.ones(len(nbrs), dtype=bool)
            for j in range(n):
                if j != i:
                    gap = point_segment_distance(pts[j][None], a, b)
                    ok &= gap >= sep[i, j] + cert[i, j]
            if ok.any():
                # where the move ends the team must be connected (the last sample of
                # move_ok, there with the moving robot's larger margin)
                ends = nbrs[ok]
                w = np.repeat(base[None], len(ends), axis=0)
                for j in range(n):
                    if j != i:
                        w[:, i, j] = w[:, j, i] = row(i, j, state[j])[ends]
                ok[ok] = lambda2_series(w) > threshold
            out += [(i, int(v), float(t)) for v, t in zip(nbrs[ok], times[ok], strict=True)]
        return out

    def estimate(state: tuple[int, ...]) -> float:
        return float(sum(to_go[i][v] for i, v in enumerate(state)))

    if not np.all(np.isfinite([to_go[i][start[i]] for i in range(n)])):
        return None, "some goal cannot be reached on its robot's graph"
    tries = []
    best: Plan | None = None
    for weight in weights or WEIGHTS:
        got, why, exhausted = _search(weight, start, goal, estimate, successors, move_ok, until)
        tries.append(f"weight {weight:g}: {why}")
        if got is not None:
            # every weight while there is time: their plans differ by up to a fifth
            plan = _timed(planner, graphs, _merged(got, pos), sep, margins, stops=stops)
            if best is None or planner.score(plan) < planner.score(best) - 1e-9:
                best = plan
        if time.perf_counter() >= until:
            break
        if exhausted:
            # every configuration the moves reach was taken: whatever the weight, the
            # same ones are (planfuzz draw 202: five searches of 1 304 used up its 5 s
            # before the stops along the edges, which plan it, were tried)
            break
    return best, "; ".join(tries)


def _merged(moves: list[tuple[int, int, int]], pos: list[np.ndarray]) -> list[tuple[int, int, int]]:
    """``moves`` with a robot's consecutive moves along one straight line made as one.

    Two moves in a row of the same robot, the second going on straight ahead from
    where the first ended (a stop along an edge, or a vertex in line), sweep the
    same points as one move from the first's start to the second's end while the
    other robots stand where they were: that move keeps every condition the two
    were searched with, and saves a stop.
    """
    out: list[tuple[int, int, int]] = []
    for i, a, b in moves:
        if out and out[-1][0] == i and out[-1][2] == a:
            start = out[-1][1]
            p, q, r = pos[i][start], pos[i][a], pos[i][b]
            ahead = np.linalg.norm(q - p) + np.linalg.norm(r - q) - np.linalg.norm(r - p)
            if ahead <= 1e-9 * max(float(np.linalg.norm(r - p)), 1.0):
                out[-1] = (i, start, b)
                continue
        out.append((i, a, b))
    return out


def _subdivided(graph: VisibilityGraph, step: float) -> VisibilityGraph:
    """``graph`` with stops along its edges longer than ``step``, at most ``step`` apart.

    The stops of an edge are new vertices (kind ``extra``) joined only to the
    stops beside them along it, the first and the last to its ends; the edge
    itself stays (a robot need not stop). Its pieces are free: they lie on it.
    """
    edges = graph.edges
    a, b = graph.points[edges[:, 0]], graph.points[edges[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    pieces = np.maximum(np.ceil(length / step - 1e-9).astype(int), 1)
    long = np.flatnonzero(pieces > 1)
    n = graph.n_vertices
    points = [graph.points]
    rows, cols = [], []
    for e in long.tolist():
        k = int(pieces[e])
        f = np.arange(1, k)[:, None] / k
        points.append(a[e] + f * (b[e] - a[e]))
        chain = np.concatenate([[edges[e, 0]], n + np.arange(k - 1), [edges[e, 1]]])
        rows.append(chain[:-1])
        cols.append(chain[1:])
        n += k - 1
    if not rows:
        return graph
    pts = np.concatenate(points)
    r, c = np.concatenate(rows), np.concatenate(cols)
    w = np.linalg.norm(pts[r] - pts[c], axis=1)
    add = sp.csr_matrix(
        (np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)
    )
    base = graph.adjacency.tocoo()
    old = sp.csr_matrix((base.data, (base.row, base.col)), shape=(n, n))
    adj = (old + add).tocsr()
    adj.sort_indices()
    extra = n - graph.n_vertices
    stop: VertexKind = "extra"
    return VisibilityGraph(
        graph.cspace,
        pts,
        (*graph.kinds, *((stop,) * extra)),
        (*graph.labels, *([""] * extra)),
        adj,
    )


def _search(
    weight: float,
    start: tuple[int, ...],
    goal: tuple[int, ...],
    estimate: Callable[[tuple[int, ...]], float],
    successors: Callable[[tuple[int, ...]], list[tuple[int, int, float]]],
    move_ok: Callable[[int, tuple[int, ...], int], bool],
    until: float,
) -> tuple[list[tuple[int, int, int]] | None, str, bool]:
    """Weighted A* from ``start`` to ``goal``: the moves, or None and why not.

    The flag says the search took every configuration the moves reach (none of
    them the goal): that set does not depend on the weight.

    Lazy: a move is checked (``move_ok``) when its configuration is taken from
    the queue, so every way into a configuration stays queued until one of
    them passes (pruning the dearer ones when they were queued lost a
    configuration whose cheapest way in then failed).
    """
    tie = itertools.count()
    # (f, tie, g, state, parent key, move): the move checked when the entry is taken
    queue: list[tuple[float, int, float, tuple[int, ...], tuple[int, int] | None]] = [
        (weight * estimate(start), next(tie), 0.0, start, None)
    ]
    parent: dict[tuple[int, ...], tuple[tuple[int, ...], int, int] | None] = {}
    from_state: dict[int, tuple[int, ...]] = {}
    expanded = 0
    while queue:
        if expanded >= MAX_EXPANSIONS or time.perf_counter() >= until:
            return None, f"gave up after {expanded} configurations", False
        _, key, g, state, move = heapq.heappop(queue)
        if state in parent:
            continue
        if move is not None:
            prev = from_state.pop(key)
            if not move_ok(move[0], prev, move[1]):
                continue
            parent[state] = (prev, move[0], move[1])
        else:
            parent[state] = None
        expanded += 1
        if state == goal:
            return _moves(parent, state), "", False
        for i, v, t in successors(state):
            nxt = state[:i] + (v,) + state[i + 1 :]
            if nxt in parent:
                continue
            g2 = g + t
            k = next(tie)
            from_state[k] = state
            heapq.heappush(queue, (g2 + weight * estimate(nxt), k, g2, nxt, (i, v)))
    return None, f"no moves reach the goals ({expanded} configurations)", True


def _least_margin(prob: Problem) -> float:
    """The checker's allowance between its samples [m], which it gives robots at rest too."""
    return max(r.limits.max_velocity for r in prob.robots) * VERIFY_DT


def _margins(prob: Problem) -> _Margins | None:
    """The margins of the team's links, and the obstacles grown by each for sight.

    The moving robot's: the first of :data:`MARGINS` (or the checker's allowance,
    if larger) under which the start and the goal configurations stay connected
    with every link counted that much longer and past obstacles grown by it;
    None when none does. Robots at rest: the checker's allowance (the moving
    robot's margin there made planfuzz seed 4312's search take 5.2 s instead of
    0.16 s).
    """
    comm = prob.communication
    obstacles = list(prob.world.obstacles)
    ends = [np.array([getattr(r, e) for r in prob.robots]) for e in ("start", "goal")]

    def grow(m: float) -> list[np.ndarray] | None:
        return Sight.build(obstacles, m).polygons() if comm.line_of_sight else None

    least = _least_margin(prob)
    for m in [*(m for m in MARGINS if m > least), least]:
        grown = grow(m)
        if all(
            algebraic_connectivity(_weights(pts, comm, m, grown)) > comm.min_lambda2 for pts in ends
        ):
            return _Margins(m, grown, least, grown if m == least else grow(least))
    return None


def _weights(
    pos: np.ndarray, comm: CommunicationSpec, extra: float, grown: list[np.ndarray] | None
) -> np.ndarray:
    """(..., N, N) link weights of robots at ``pos`` (..., N, 2).

    Each link is counted ``extra`` longer and, with line of sight, carries
    nothing unless it passes the ``grown`` obstacles.
    """
    d = np.linalg.norm(pos[..., :, None, :] - pos[..., None, :, :], axis=-1) + extra
    w = link_weights(d, comm.range, comm.weight, comm.smooth_from)
    if grown is not None:
        w = np.where(links_blocked(pos, grown), 0.0, w)
    n = pos.shape[-2]
    w[..., np.arange(n), np.arange(n)] = 0.0
    return w


def _pair_weights(
    a: np.ndarray,
    b: np.ndarray,
    comm: CommunicationSpec,
    extra: float,
    grown: list[np.ndarray] | None,
) -> np.ndarray:
    """(...) weights of the links between points ``a`` and ``b`` (broadcast, (..., 2)).

    Each counted ``extra`` longer and, with line of sight, carrying nothing unless
    it passes the ``grown`` obstacles (tested only where it carries weight).
    """
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    d = np.linalg.norm(a - b, axis=-1) + extra
    w = link_weights(d, comm.range, comm.weight, comm.smooth_from)
    if grown is not None:
        live = np.nonzero(w > 0)
        if len(live[0]):
            pairs = np.stack([a[live], b[live]], axis=1)  # (P, 2, 2)
            hid = links_blocked(pairs, grown)[:, 0, 1]
            w[tuple(ix[hid] for ix in live)] = 0.0
    return w


def _durations(graph: VisibilityGraph, limits: KinematicLimits) -> sp.csr_matrix:
    """The graph's adjacency with each edge's rest-to-rest duration instead of its length."""
    adj = graph.adjacency.copy()
    adj.data = rest_to_rest_durations(adj.data, limits)
    return adj


def _moves(
    parent: dict[tuple[int, ...], tuple[tuple[int, ...], int, int] | None],
    state: tuple[int, ...],
) -> list[tuple[int, int, int]]:
    """The moves (robot, from vertex, to vertex) from the start to ``state``, in turn."""
    out = []
    link = parent[state]
    while link is not None:
        prev, i, v = link
        out.append((i, prev[i], v))
        link = parent[prev]
    return out[::-1]


def _timed(
    planner: PlannerParts,
    graphs: list[VisibilityGraph],
    moves: list[tuple[int, int, int]],
    sep: np.ndarray,
    margins: _Margins,
    stops: float | None = None,
) -> Plan:
    """The plan of ``moves``, each made as soon as it may be.

    ``stops``: how far apart the stops along the edges of ``graphs`` are (None:
    no stops), recorded in the plan's info.

    The search's moves are sequential; they depart in the search's order (a
    move never before the move before it), each at the first of these times
    at which the team's motion from then on, the moves under way and this one
    together and the other robots standing, keeps the separations and λ₂
    above the threshold (:func:`_together_ok`): its earliest time (the move
    before it has departed, and its robot's own move before it and then its
    turn in place have ended), every :data:`DEPART_STEP` after it and the end
    of each move still under way, and at the latest when every move before it
    has ended. At that last time the
    team stands where the search left it, so the move keeps the conditions it
    was searched with, and it needs no check. A move checked from its
    departure on covers the moves under way as well: every earlier move has
    departed by then, and the window ends when all of them have ended.
    (Until stop 37 the moves were made in phases, each beginning when every
    move of the one before had ended: 24-43 % shorter than the moves one
    after the other on bench seeds 55, 56, 59, 61 and 82.)
    """
    prob = planner.problem
    robots = prob.robots
    verts = [[g.vertex("start", r.name)] for g, r in zip(graphs, robots, strict=True)]
    deps: list[list[float]] = [[] for _ in robots]
    yaw = [r.start_yaw for r in robots]
    ready = [0.0 for _ in robots]  # when each robot may depart (its last move ended)
    # where each robot stands once its moves so far have ended
    here = np.array([g.points[v[0]] for g, v in zip(graphs, verts, strict=True)])
    last: list[_Move | None] = [None for _ in robots]  # each robot's latest move
    depart = 0.0  # of the move before
    for i, a, b in moves:
        r, g = robots[i], graphs[i]
        a_pt, b_pt = g.points[a], g.points[b]
        hd = heading(a_pt, b_pt)
        prof = segment_profile(float(np.linalg.norm(b_pt - a_pt)), r.limits)
        earliest = max(depart, ready[i] + turn_duration(yaw[i], hd, r.turn_limits))
        ends = [m.depart + m.profile.duration for m in last if m is not None]
        settled = max([earliest, *ends])  # every move before this one has ended
        when = settled
        steps = np.arange(earliest, settled, DEPART_STEP).tolist()
        for t in sorted({*steps, *(e for e in ends if earliest < e < settled)}):
            under_way = [m for m in last if m is not None and m.depart + m.profile.duration > t]
            if _together_ok(
                prob, here, [*under_way, _Move(i, a_pt, b_pt, t, prof)], sep, margins, t
            ):
                when = t
                break
        last[i] = _Move(i, a_pt, b_pt, when, prof)
        here[i] = b_pt
        depart = when
        verts[i].append(b)
        deps[i].append(when)
        yaw[i], ready[i] = hd, when + prof.duration
    plans = []
    for i, r in enumerate(robots):
        g = graphs[i]
        if deps[i]:
            motion = TimedPath.build(
                g.points[verts[i]], deps[i], r.limits, r.turn_limits, r.start_yaw
            )
        else:
            motion = TimedPath.stationary(g.points[verts[i][0]], r.start_yaw)
        plans.append(RobotPlan(r.name, r.radius, tuple(verts[i]), motion))
    first = list(dict.fromkeys(robots[i].name for i, _, _ in moves))
    order = tuple(first + [r.name for r in robots if r.name not in first])
    phases, together = _overlaps(plans)
    info = {"scenario": planner.scenario, "relay": True, "relay_moves": len(moves)}
    info["relay_phases"] = phases
    info["relay_together"] = together
    if stops is not None:
        info["relay_stops"] = stops
    return Plan(prob, order, tuple(plans), connectivity=True, info=info)


def _overlaps(plans: list[RobotPlan]) -> tuple[int, int]:
    """How the plans' moves overlap.

    Returns:
        (phases: runs of moves with the whole team at rest between them; the moves
        made while another robot's move is under way).
    """
    spans = sorted(
        (float(d), float(d + p.duration), k)
        for k, rp in enumerate(plans)
        for d, p in zip(rp.motion.departures, rp.motion.profiles, strict=True)
    )
    phases = together = 0
    end = -np.inf
    busy: list[tuple[float, int]] = []  # (end, robot) of the moves under way
    for start, stop, k in spans:
        busy = [(e, j) for e, j in busy if e > start + 1e-9]
        if start >= end - 1e-9:
            phases += 1
        if any(j != k for _, j in busy):
            together += 1
        busy.append((stop, k))
        end = max(end, stop)
    return phases, together


@dataclass(frozen=True)
class _Margins:
    """How much longer links are counted, and the obstacles grown by as much for sight.

    ``moving``: links with a moving robot (see :func:`_margins`);
    ``standing``: links of two robots at rest (the checker's allowance).
    """

    moving: float
    grown: list[np.ndarray] | None
    standing: float
    grown_standing: list[np.ndarray] | None


@dataclass(frozen=True)
class _Move:
    """A move in a phase: robot, from and to [m], departure [s], its rest-to-rest profile."""

    robot: int
    a: np.ndarray
    b: np.ndarray
    depart: float
    profile: SegmentProfile


def _together_ok(
    prob: Problem,
    here: np.ndarray,
    moving: list[_Move],
    sep: np.ndarray,
    margins: _Margins,
    begin: float,
) -> bool:
    """Whether the robots making ``moving`` together keep the separations and λ₂.

    The others stand at ``here``; λ₂ must stay above the threshold.

    Sampled so that no robot moves more than 0.4 ``margins.moving`` between a
    sample and any instant. At each sample, a robot counts as moving when it
    moves within a step of it; each pair with a robot moving keeps its
    separation plus both robots' motion over half a step (as the checker's
    continuous-time rule), and its link is counted ``margins.moving`` longer
    and in sight only past obstacles grown by as much, as :func:`relay_plan`'s
    moves are (the links of two robots standing: ``margins.standing``).
    """
    comm = prob.communication
    if prob.settings.headway > 0:
        # a moving robot's braking room lies on its own edge, clear of the robots that
        # stand; of another moving robot it is not checked here: one at a time
        return False
    vmax = max(prob.robots[m.robot].limits.max_velocity for m in moving)
    margin = margins.moving
    dt = 0.8 * margin / vmax
    stop = max(m.depart + m.profile.duration for m in moving) - begin
    t = np.append(np.arange(0.0, stop, dt), stop)
    n = len(here)
    pos = np.repeat(here[None], len(t), axis=0)
    speed = np.zeros((len(t), n))
    for m in moving:
        u = (m.b - m.a) / max(float(np.linalg.norm(m.b - m.a)), 1e-12)
        after = t + begin - m.depart
        pos[:, m.robot] = m.a + u * m.profile.arc(after)[:, None]
        near = (after > -dt) & (after < m.profile.duration + dt)
        speed[near, m.robot] = prob.robots[m.robot].limits.max_velocity
    live = speed > 0
    pair = (live[:, :, None] | live[:, None, :]) & ~np.eye(n, dtype=bool)
    d = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
    need = sep + CERT_MARGIN + (speed[:, :, None] + speed[:, None, :]) * dt / 2
    if np.any((d < need) & pair):
        return False
    # the links counted longer and past grown obstacles, as the moves' are
    w = link_weights(
        d + np.where(pair, margin, margins.standing), comm.range, comm.weight, comm.smooth_from
    )
    w[:, np.arange(n), np.arange(n)] = 0.0
    if margins.grown is not None and margins.grown_standing is not None:
        # sight: the links of two robots standing throughout once, the others where
        # they carry weight, each position once
        mover = np.zeros(n, dtype=bool)
        mover[[m.robot for m in moving]] = True
        still = ~(mover[:, None] | mover[None, :])
        w[:, still & links_blocked(here, margins.grown_standing)] = 0.0
        ti, i, j = np.nonzero(np.triu(w > 0, 1) & ~still)
        # each robot's positions numbered: a new number whenever it has moved
        moved = np.any(np.diff(pos, axis=0) != 0.0, axis=-1)
        num = np.concatenate([np.zeros((1, n), dtype=np.int64), np.cumsum(moved, axis=0)])
        span = len(t) + 1
        moving_pair = pair[ti, i, j]
        for grown, on in ((margins.grown, moving_pair), (margins.grown_standing, ~moving_pair)):
            if not on.any():
                continue
            tk, ik, jk = ti[on], i[on], j[on]
            key = ((ik * n + jk) * span + num[tk, ik]) * span + num[tk, jk]
            _, first, back = np.unique(key, return_index=True, return_inverse=True)
            segs = np.stack([pos[tk[first], ik[first]], pos[tk[first], jk[first]]], axis=1)
            hid = links_blocked(segs, grown)[:, 0, 1][back.ravel()]
            w[tk[hid], ik[hid], jk[hid]] = 0.0
            w[tk[hid], jk[hid], ik[hid]] = 0.0
    return bool(np.all(lambda2_series(w) > comm.min_lambda2))
