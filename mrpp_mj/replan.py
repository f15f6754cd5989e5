"""Replanning from the current state of a run.

Every surviving robot first stops along its current direction of travel with
a jerk-limited Ruckig brake from its *measured* position, velocity and
acceleration (so the reference starts where the robot is, without a jump).
The team then re-plans, with the same planner and constraints, from the stop
points to the remaining goals, starting once the last robot is at rest.
Failed robots are obstacles (a 16-gon around the disc) and leave the
communication graph. Robots that are in trouble (stalled, off track) are
planned last, so every other robot avoids their current position for good
and they may depart late without risk.

A stop point touching an obstacle (a robot resting against it) is moved out
onto free space by at most 5 cm (25 cm from inside a mitred corner), and two
touching stop points apart; the robot drives there once its brake has ended
(:func:`approach`: straight, rest to rest, a diff-drive robot turning to face
it first), and the new plan starts when every robot is there. If
the separation at the stop points is below the nominal clearance (after a
push, say), the clearance of this plan is reduced to what is available for
those pairs of robots, and those robots near obstacles, only (every other
pair and robot keeps the nominal clearance); if
the survivors cannot stay connected (a failed robot was their only link),
the plan is made without the connectivity constraint and that is reported.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.errors import PlanningFailed, Unreachable
from planner.geometry import ConfigurationSpace, configuration_space
from planner.plan import Plan
from planner.prioritized import PrioritizedPlanner
from planner.problem import KinematicLimits, Problem, Relaxed, World
from planner.sipp import certification_margin
from planner.timing import Brake, TimedPath, brake, heading, segment_profile, wrap_angle

if TYPE_CHECKING:
    from mrpp_mj.executor import Executor


@dataclass
class Replan:
    """A new plan spliced into a run.

    Attributes:
        plan: the plan of the surviving robots (its time 0 is ``start_time``).
        alive: (N,) robots in the plan (the others have failed).
        trigger_time: when the replan was triggered [s].
        start_time: when the new plan starts (all robots at rest) [s].
        brakes: robot index → its stop.
        reason: what triggered it.
        notes: what had to be relaxed (clearance, connectivity).
        approaches: robot index → its move from its stop to its start in ``plan``
            (a stop point moved off an obstacle or another robot), begun when its
            brake ends (see :func:`approach`).
    """

    plan: Plan
    alive: np.ndarray
    trigger_time: float
    start_time: float
    brakes: dict[int, Brake]
    reason: str
    notes: list[str] = field(default_factory=list)
    approaches: dict[int, TimedPath] = field(default_factory=dict)


#: Sides of the polygon that stands for a failed robot.
FAILED_SIDES = 16


def _disc_polygon(centre: np.ndarray, radius: float) -> np.ndarray:
    """Regular 16-gon with circumradius ``radius`` standing for a failed robot's disc.

    Its edges cut up to radius (1 − cos π/16) ≈ 1.9 % inside the disc (5 mm for
    a 0.25 m robot); the planning clearance absorbs that.
    """
    ang = (np.arange(FAILED_SIDES) + 0.5) * 2 * np.pi / FAILED_SIDES
    return centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


#: A stop point this close to (or this deep inside) an inflated obstacle at zero
#: clearance, e.g. a robot resting against an obstacle, is moved out onto free space [m].
NUDGE = 0.05
#: A held robot's reference stops this far short of touching another robot, and stop
#: points closer than this are moved apart to it [m].
CONTACT_MARGIN = 0.02


class _Spaces:
    """The configuration spaces of one world, each inflation built once.

    A replan needs them per robot radius in several steps (about 6 ms a build with
    30 obstacles: up to a second per replan of 50 robots when built per robot).
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._got: dict[float, ConfigurationSpace] = {}

    def __call__(self, inflation: float) -> ConfigurationSpace:
        key = round(inflation, 12)
        cs = self._got.get(key)
        if cs is None:
            w = self.world
            cs = self._got[key] = configuration_space(w.size, w.obstacles, key)
        return cs


#: A stop point deeper than NUDGE inside the obstacles inflated by the radius whose
#: disc still clears every obstacle (a robot resting against a sharp corner, inside the
#: mitred inflation's excess over the round one) is moved out by at most this [m].
CORNER_NUDGE = 0.25


def _at_least(cs: ConfigurationSpace, margin: float) -> Callable[[np.ndarray], np.ndarray]:
    """Whether (K, 2) points are at least ``margin`` inside the free space of ``cs``."""

    def ok(pts: np.ndarray) -> np.ndarray:
        return cs.point_clearance(pts) >= margin

    return ok


def _disc_clearance(bare: ConfigurationSpace, radius: float) -> Callable[[np.ndarray], np.ndarray]:
    """A disc's clearance to the obstacles and walls at (K, 2) points (``bare``: inflation 0)."""

    def clear(pts: np.ndarray) -> np.ndarray:
        return bare.point_clearance(pts) - radius

    return clear


def _nudge_free(spaces: _Spaces, robots: list, fixed: frozenset[str] = frozenset()) -> list:
    """Robots whose stop point touches an obstacle, moved outside it (≤ NUDGE).

    To :data:`CONTACT_MARGIN` from touching it (or a wall), since stop 33 (2 mm
    before), as for two robots (:func:`_nudge_apart`): fuzz seed 928, a robot pushed
    into a wall rested against it 3 mm from touching and touched it 5 times more
    while it waited and turned away.

    Up to :data:`CORNER_NUDGE` when the robot only rests against a corner: fuzz seed
    528, a robot pushed against an obstacle's corner rested 9.9 cm inside its mitred
    inflation while its disc touched the obstacle, and every replan failed.

    A robot that must face its direction of travel (``start_yaw`` its heading) moves
    to the nearest such point on its heading's line, forwards or backwards, when
    there is one within twice that: it drives there without turning
    (:func:`approach`); else to the nearest point. A robot in ``fixed`` (stalled: it
    cannot move) is left where it is.
    """
    out = []
    for r in robots:
        if r.name in fixed:
            out.append(r)
            continue
        cs = spaces(r.radius)
        disc = _disc_clearance(spaces(0.0), r.radius)
        at = np.array([r.start])
        clear = float(cs.point_clearance(at)[0])
        limit = NUDGE
        if -CORNER_NUDGE <= clear < -NUDGE:
            # the disc itself clears every obstacle and wall (by 2 mm): only the mitre holds it
            if float(disc(at)[0]) >= -2e-3:
                limit = CORNER_NUDGE
        if -limit <= clear < CONTACT_MARGIN - 1e-9:
            # CONTACT_MARGIN out where it can (2 mm before stop 33), else 2 mm
            for margin in (CONTACT_MARGIN, 2e-3):
                q = None
                if r.turn_limits is not None:
                    # a diff-drive robot: along its heading if it can (no turn to get there)
                    q = _line_exit(
                        _at_least(cs, margin),
                        disc,
                        at[0],
                        r.start_yaw,
                        2 * (limit + margin),
                    )
                if q is None:
                    q = cs.nearest_free(at[0], margin)
                if q is not None and np.hypot(*(q - at[0])) <= limit + margin:
                    r = replace(r, start=(float(q[0]), float(q[1])))
                    break
        out.append(r)
    return out


#: A start this far or less from the robot's stop point needs no approach move [m].
APPROACH_MIN = 1e-4


#: A diff-drive robot whose stop point is closer than this to an obstacle, a wall or
#: another robot's stop point first backs or drives straight out to it, without
#: turning, before an :func:`approach` turns it [m]; ...
TURN_CLEAR = 0.01
#: ... along at most this much of its heading's line [m] (else it turns where it is).
TURN_LEG = 0.1


def _line_exit(
    ok: Callable[[np.ndarray], np.ndarray],
    clear: Callable[[np.ndarray], np.ndarray],
    stop: np.ndarray,
    yaw: float,
    reach: float,
) -> np.ndarray | None:
    """The nearest point on the heading's line through ``stop`` where ``ok`` holds.

    Forwards or backwards, within ``reach``, sampled every millimetre; the way
    there must never come closer to anything than the stop point is (``clear``:
    the disc's clearance at (K, 2) points). None when there is no such point.
    """
    at0 = float(clear(stop[None])[0])
    h = np.array([np.cos(yaw), np.sin(yaw)])
    s = np.arange(1, round(reach / 1e-3) + 1) * 1e-3
    best: tuple[float, np.ndarray] | None = None
    for sign in (1.0, -1.0):
        pts = stop[None] + sign * s[:, None] * h[None]
        good = np.flatnonzero(ok(pts))
        worse = np.flatnonzero(clear(pts) < at0 - 1e-9)
        if len(good) and (not len(worse) or worse[0] > good[0]):
            if best is None or s[good[0]] < best[0]:
                best = (float(s[good[0]]), pts[good[0]])
    return None if best is None else best[1]


def _out_of_contact(
    clear: Callable[[np.ndarray], np.ndarray], stop: np.ndarray, yaw: float
) -> np.ndarray | None:
    """The nearest point on the heading's line through ``stop`` at least TURN_CLEAR clear.

    ``clear`` gives the disc's clearance at (K, 2) points (see :func:`_line_exit`).
    None when the stop point is clear already or no such point lies within
    :data:`TURN_LEG`.
    """
    if float(clear(stop[None])[0]) >= TURN_CLEAR:
        return None
    return _line_exit(lambda p: clear(p) >= TURN_CLEAR, clear, stop, yaw, TURN_LEG)


def _facing(u: np.ndarray, v: np.ndarray, yaw: float) -> float:
    """The shorter turn from ``yaw`` to drive from u to v, forwards or backwards [rad]."""
    forwards = float(wrap_angle(heading(u, v) - yaw))
    backwards = float(wrap_angle(heading(u, v) + np.pi - yaw))
    return forwards if abs(forwards) <= abs(backwards) else backwards


def approach(
    spec: Any,
    stop: np.ndarray,
    start: np.ndarray,
    yaw: float,
    clear: Callable[[np.ndarray], np.ndarray] | None = None,
) -> TimedPath | None:
    """The move from a stop point to the start moved off it, or None when they coincide.

    A straight rest-to-rest move with the robot's limits. A robot that must face
    its direction of travel first turns in place, from its heading ``yaw``, to
    face the start or to face away from it, whichever turn is shorter, and then
    drives forwards or backwards (at most a quarter turn). Before, the reference
    stepped onto the moved start when the plan began: fuzz seed 841, a
    diff-drive robot pushed under an obstacle's sharp corner rested against it,
    inside the mitred inflation, and its start was moved 8.9 cm down and away;
    with the reference there at once, the controller crept it forward along its
    heading, into the corner, and it touched the obstacle 6 times while its
    plan's first turn went on.

    A diff-drive robot turning in place while it touches something rubs along
    it (fuzz seed 928: a robot at rest against a wall, 19 contacts while it
    turned): with ``clear`` (the disc's clearance at (K, 2) points), one closer
    than :data:`TURN_CLEAR` first drives straight out along its heading
    (:func:`_out_of_contact`), and turns there.
    """
    a, b = np.asarray(stop, dtype=float), np.asarray(start, dtype=float)
    if float(np.hypot(*(b - a))) <= APPROACH_MIN:
        return None
    if spec.turn_limits is None:
        return TimedPath.build(np.stack([a, b]), [0.0], spec.limits, None, yaw)
    straight = abs(_facing(a, b, yaw)) < 1e-9  # along the heading: no turn to make
    out = _out_of_contact(clear, a, yaw) if clear is not None and not straight else None
    if out is None:
        wp, turn_to = np.stack([a, b]), [_facing(a, b, yaw)]
    else:  # the leg out runs along the heading (forwards or backwards): no turn
        wp, turn_to = np.stack([a, out, b]), [0.0, _facing(out, b, yaw)]
    turns = tuple(segment_profile(abs(d), spec.turn_limits) for d in turn_to)
    moves = tuple(
        segment_profile(float(np.hypot(*(v - u))), spec.limits) for u, v in itertools.pairwise(wp)
    )
    departures = []
    t_at = 0.0
    for q, m in zip(turns, moves, strict=True):
        departures.append(t_at + q.duration)
        t_at = departures[-1] + m.duration
    return TimedPath(wp, np.array(departures), moves, float(yaw), turns, np.sign(np.array(turn_to)))


def _clearance_among(
    bare: ConfigurationSpace, radius: float, others: np.ndarray, other_radii: np.ndarray
) -> Callable[[np.ndarray], np.ndarray]:
    """A disc's clearance at (K, 2) points to the obstacles, the walls and other discs.

    Args:
        bare: the configuration space at inflation 0.
        radius: the disc's radius [m].
        others: (M, 2) the other discs' centres [m].
        other_radii: (M,) their radii [m].
    """
    walls = _disc_clearance(bare, radius)

    def clear(pts: np.ndarray) -> np.ndarray:
        c = walls(pts)
        if len(others):
            d = np.linalg.norm(pts[:, None] - others[None], axis=-1) - radius - other_radii
            c = np.minimum(c, d.min(axis=1))
        return c

    return clear


def _approaches(
    spaces: _Spaces, robots: list, stops: list[np.ndarray], yaws: np.ndarray
) -> tuple[list, dict[int, TimedPath], list[str]]:
    """Each robot's :func:`approach` from its stop point to its (moved) start.

    Args:
        spaces: the configuration spaces of the replan's world.
        robots: the robots, their starts moved (:func:`_nudge_free`, :func:`_nudge_apart`).
        stops: their stop points.
        yaws: their headings now [rad].

    Returns:
        (the robots, a diff-drive one's ``start_yaw`` where its approach ends; the
        approaches by position in ``robots``; a note per approach).
    """
    radii = np.array([r.radius for r in robots])
    at_stops = np.array(stops).reshape(-1, 2)
    out = list(robots)
    approaches: dict[int, TimedPath] = {}
    notes = []
    for k, r in enumerate(robots):
        rest = np.arange(len(robots)) != k
        clear = _clearance_among(spaces(0.0), r.radius, at_stops[rest], radii[rest])
        ap = approach(r, stops[k], np.array(r.start), float(yaws[k]), clear)
        if ap is None:
            continue
        approaches[k] = ap
        if r.turn_limits is not None:
            out[k] = replace(r, start_yaw=float(wrap_angle(ap.end_yaw)))
        notes.append(
            f"{r.name} drives {ap.length:.3f} m from its stop point to its start "
            f"(moved off an obstacle or a robot) before the plan begins"
        )
    return out, approaches, notes


def _cert_gap(robots: list, headway: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (i < j) and the gap between their discs the planner needs at the starts [m].

    Beyond the clearance the planner keeps its certification margin at the starts too
    (:func:`planner.sipp.certification_margin`), and this adds 1 mm.
    """
    iu, ju = np.triu_indices(len(robots), 1)
    vmax = np.array([r.limits.max_velocity for r in robots])
    amax = np.array([r.limits.max_acceleration for r in robots])
    cert = certification_margin(vmax[iu], vmax[ju], amax[iu], amax[ju], headway)
    return iu, ju, cert + 1e-3


#: A diff-drive robot of a pair moved apart goes along its heading's line when that line
#: is at most this far from the pair's centre line [rad] (it then moves at most twice
#: its share, and needs no turn to get there).
APART_ANGLE = np.pi / 3


def _apart(robot: Any, away: np.ndarray, step: float) -> np.ndarray:
    """The move of one robot of a pair moved apart: ``step`` along the unit ``away``.

    A robot that must face its direction of travel (``start_yaw`` its heading) goes
    along its heading's line instead, forwards or backwards, as far as it takes to
    move ``step`` along ``away`` (the pair's distance grows at least as much), when
    that line is within :data:`APART_ANGLE` of ``away``.
    """
    if step <= 0.0:
        return np.zeros(2)
    if robot.turn_limits is not None:
        h = np.array([np.cos(robot.start_yaw), np.sin(robot.start_yaw)])
        along = float(h @ away)
        if abs(along) >= np.cos(APART_ANGLE):
            return h * (step / along)
    return away * step


def _nudge_apart(
    spaces: _Spaces, robots: list, headway: float, fixed: frozenset[str] = frozenset()
) -> tuple[list, list[str]]:
    """Stop points too close for any plan to start, or touching, moved apart (≤ NUDGE each).

    Each such pair moves along the line between them, half the shortfall each, when
    both new points are free of obstacles (the robots drive there, :func:`approach`, as for
    :func:`_nudge_free`), to :data:`CONTACT_MARGIN` between the discs at least: a
    replan from two robots touching at rest (a pushed robot waited for until at
    rest) kept them 2 mm apart, and their controllers bumped them together again
    and again while they waited there (fuzz seed 498: 15 contacts after the replan).
    A robot in ``fixed`` (stalled) stays; the other one moves the whole shortfall
    (fuzz seed 495: r3, stalled, was moved 4 cm it could not go, and r4, moved the
    other 4 cm, bumped into it 17 times). A diff-drive robot moves along its
    heading where it can (:func:`_apart`).

    Returns:
        (the robots, a note per pair moved).
    """
    if len(robots) < 2:
        return robots, []
    out = list(robots)
    notes = []
    iu, ju, need = _cert_gap(out, headway)
    for i, j, gap_need in zip(iu.tolist(), ju.tolist(), need.tolist(), strict=True):
        a, b = np.asarray(out[i].start), np.asarray(out[j].start)
        d = float(np.linalg.norm(b - a))
        short = out[i].radius + out[j].radius + max(gap_need, CONTACT_MARGIN) - d
        # a stalled robot cannot move: the other one moves the whole way
        share_i = 0.0 if out[i].name in fixed else 1.0 if out[j].name in fixed else 0.5
        if short <= 0 or d < 1e-9 or (out[i].name in fixed and out[j].name in fixed):
            continue
        u = (b - a) / d
        step_i = short * share_i + 1e-3 if share_i else 0.0
        step_j = short * (1.0 - share_i) + 1e-3 if share_i < 1 else 0.0
        if max(step_i, step_j) > NUDGE:
            continue
        moved = [
            replace(out[i], start=tuple((a + _apart(out[i], -u, step_i)).tolist())),
            replace(out[j], start=tuple((b + _apart(out[j], u, step_j)).tolist())),
        ]
        free = all(
            float(spaces(r.radius).point_clearance(np.array([r.start]))[0]) > 1e-4 for r in moved
        )
        if free:
            out[i], out[j] = moved
            if step_i and step_j:
                notes.append(
                    f"{out[i].name} and {out[j].name} moved apart by {step_i:.3f} m each at "
                    f"the stop points (closer than {CONTACT_MARGIN:g} m between them)"
                )
            else:
                who, other = (out[i], out[j]) if step_i else (out[j], out[i])
                notes.append(
                    f"{who.name} moved {max(step_i, step_j):.3f} m away from {other.name} "
                    f"(stalled) at the stop points (closer than {CONTACT_MARGIN:g} m between them)"
                )
    return out, notes


def _relaxed_clearance(spaces: _Spaces, robots: list, nominal: float, headway: float) -> Relaxed:
    """The clearances below ``nominal`` that the stop points need, per robot and pair.

    A pair whose stop points are closer than the nominal clearance (and the
    planner's certification margin, :func:`_cert_gap`) keeps what it has; a
    robot whose stop point is closer than that to an obstacle keeps half the
    clearance, or none (two steps, so that the robots share few configuration
    spaces). Every other pair and robot keeps the nominal clearance.

    Raises:
        PlanningFailed: a stop point is in collision even with zero clearance.
    """
    stops = np.array([r.start for r in robots])
    radii = np.array([r.radius for r in robots])
    pairs: list[tuple[str, str, float]] = []
    if len(robots) >= 2:
        iu, ju, cert = _cert_gap(robots, headway)
        gap = np.linalg.norm(stops[iu] - stops[ju], axis=1) - radii[iu] - radii[ju] - cert
        for k in np.flatnonzero(gap < nominal).tolist():
            pairs.append((robots[iu[k]].name, robots[ju[k]].name, max(0.0, float(gap[k]))))
    obstacles: list[tuple[str, float]] = []
    for r in robots:
        for trial in (nominal, nominal / 2, 0.0):
            cs = spaces(r.radius + trial)
            if float(cs.point_clearance(np.array([r.start]))[0]) > 1e-6:
                if trial < nominal:
                    obstacles.append((r.name, trial))
                break
        else:
            cs = spaces(r.radius)
            depth = -float(cs.point_clearance(np.array([r.start]))[0])
            raise PlanningFailed(
                r.name,
                f"its stop point {np.round(r.start, 3).tolist()} overlaps an obstacle or a "
                f"failed robot ({depth:.3f} m deep)",
            )
    return Relaxed(tuple(obstacles), tuple(pairs))


def _relaxed_note(relaxed: Relaxed, nominal: float) -> str:
    """What :func:`_relaxed_clearance` relaxed, in words (for the replan's notes)."""
    parts = [f"{n} to obstacles {c:.3f} m" for n, c in relaxed.obstacles]
    parts += [f"{a}–{b} {c:.3f} m" for a, b, c in relaxed.pairs]
    which = ", ".join(parts)
    return f"clearance reduced from {nominal:g} m at the stop points, for these only: {which}"


#: Emergency braking (a robot failed, or two robots are too close): this many times the
#: planning acceleration and jerk limits. Both models have the authority: the holonomic
#: actuators give 4 m/s², the diff-drive wheels about 7 m/s² before they slip.
EMERGENCY_ACCELERATION = 3.0
EMERGENCY_JERK = 6.0


def _brake_limits(spec: Any, urgent: bool) -> KinematicLimits:
    lim = spec.limits
    if not urgent:
        return lim
    return KinematicLimits(
        lim.max_velocity,
        lim.max_acceleration * EMERGENCY_ACCELERATION,
        lim.max_jerk * EMERGENCY_JERK,
    )


#: A diff-drive robot this close to its reference's position [m] and velocity [m/s]
#: follows it: its brake starts from the reference's acceleration (:func:`_brake_alive`).
TRACKED_POSITION = 0.05
TRACKED_VELOCITY = 0.1
#: A diff-drive robot slower than this is held where it is, not braked along its
#: velocity [m/s]: at rest its measured velocity is the chassis's rattle (fuzz seed 841:
#: a brake from 0.02 m/s moved r6's reference 4 mm along the obstacle it rested on).
REST_SPEED = 0.05


def _brake_alive(ex: Executor, urgent: bool) -> dict[int, Brake]:
    """A stop from the measured position, velocity and acceleration for every live robot.

    Without ``urgent``, the emergency limits are used all the same when the normal
    stops bring two robots within :func:`_brakes_meet` of each other: braking along
    their directions of travel, two robots can run into each other (fuzz seed 219:
    r1 and r5, both diff-drive, braking for a stalled robot's replan, 5 contacts).
    """
    d, tm = ex.data, ex.team
    robots = ex.world.scenario.problem.robots
    pos, vel, acc = d.qpos[tm.qxy], d.qvel[tm.vxy], d.qacc[tm.vxy].copy()
    # a diff-drive chassis rattles on its wheel contacts: its measured acceleration is no
    # estimate of how it is driven (along the velocity, cruising at 1 m/s: -58 to +6 m/s²,
    # mean -12, at the control ticks), and a brake begun with +3 m/s² (the emergency
    # clip) sped up to 1.17 m/s (fuzz seed 833's r1). It brakes from its reference's
    # acceleration when it follows its reference, else from none.
    turning = np.array([r.turn_limits is not None for r in robots])
    if turning.any():
        k = ex.tick
        acc[turning] = 0.0
        if k < len(ex.ref):
            ref = ex.ref
            on = (
                turning
                & (np.linalg.norm(pos - ref.pos[k], axis=1) < TRACKED_POSITION)
                & (np.linalg.norm(vel - ref.vel[k], axis=1) < TRACKED_VELOCITY)
            )
            acc[on] = ref.acc[k][on]
        # ... and its velocity rattles too: nearly at rest, its direction is noise
        vel = vel.copy()
        vel[turning & (np.linalg.norm(vel, axis=1) < REST_SPEED)] = 0.0
    alive = np.flatnonzero(ex.faults.alive).tolist()
    for hard in dict.fromkeys((urgent, True)):
        out = {i: brake(pos[i], vel[i], acc[i], _brake_limits(robots[i], hard)) for i in alive}
        if hard or not _brakes_meet(out, pos, ex):
            break
    return out


#: Stops closer than the sum of the radii plus this share of the clearance meet [-].
BRAKE_MARGIN = 0.5


def _brakes_meet(brakes: dict[int, Brake], pos: np.ndarray, ex: Executor) -> bool:
    """Whether two robots' stops come too close (failed robots standing).

    Too close: within their radii plus :data:`BRAKE_MARGIN` of the clearance,
    sampled every control step; pairs that close already are left out.
    """
    prob = ex.world.scenario.problem
    n = len(prob.robots)
    if n < 2:
        return False
    rad = np.array([r.radius for r in prob.robots])
    need = rad[:, None] + rad[None] + BRAKE_MARGIN * prob.settings.clearance
    np.fill_diagonal(need, -np.inf)
    horizon = max((b.duration for b in brakes.values()), default=0.0)
    t = np.arange(0.0, horizon + ex.control_dt, ex.control_dt)
    at = np.repeat(pos[None], len(t), axis=0)
    for i, b in brakes.items():
        at[:, i] = b.state(t)[0]
    gap = np.linalg.norm(at[:, :, None] - at[:, None], axis=-1)
    start_ok = gap[0] >= need
    return bool(np.any((gap < need) & start_ok[None]))


class WaitForStall(PlanningFailed):
    """No plan while some robots are stalled: the team holds until the stall is over."""


def replan_from_state(
    ex: Executor, reason: str, troubled: list[str], urgent: bool = False
) -> Replan:
    """Plan the surviving team from its current state (see the module docstring).

    With ``urgent`` (a robot failed, or a separation trigger) the robots brake
    with the emergency limits (:data:`EMERGENCY_ACCELERATION`, :data:`EMERGENCY_JERK`).

    Raises:
        PlanningFailed: no plan, even with relaxed constraints.
    """
    sc = ex.world.scenario
    prob = sc.problem
    d, tm = ex.data, ex.team
    t = float(d.time)
    alive = ex.faults.alive.copy()
    pos = d.qpos[tm.qxy]
    yaw = tm.yaws(d)
    brakes = _brake_alive(ex, urgent)
    dt = ex.control_dt
    notes: list[str] = []

    dead = [
        _disc_polygon(pos[i], prob.robots[i].radius + 0.005)
        for i in np.flatnonzero(~alive).tolist()
    ]
    world = World(prob.world.size, tuple(prob.world.obstacles) + tuple(dead))
    robots = []
    for i in np.flatnonzero(alive).tolist():
        spec = prob.robots[i]
        stop = brakes[i].stop
        if np.linalg.norm(stop - np.asarray(spec.goal)) <= ex.settings.goal_tolerance:
            stop = np.asarray(spec.goal, dtype=float)
        start_yaw = float(yaw[i]) if spec.turn_limits is not None else spec.start_yaw
        robots.append(replace(spec, start=(float(stop[0]), float(stop[1])), start_yaw=start_yaw))
    spaces = _Spaces(world)
    stops = [np.array(r.start) for r in robots]
    stalled = {tm.names[i] for i in np.flatnonzero(ex.faults.stalled & alive).tolist()}
    robots = _nudge_free(spaces, robots, frozenset(stalled))
    robots, moved = _nudge_apart(spaces, robots, prob.settings.headway, frozenset(stalled))
    notes += moved
    # the robots whose start moved off their stop drive there after their brakes
    robots, moves, driven = _approaches(spaces, robots, stops, yaw[alive])
    notes += driven
    live = np.flatnonzero(alive).tolist()
    approaches = {live[k]: ap for k, ap in moves.items()}
    t_rest = t + max(
        [b.duration for b in brakes.values()]
        + [brakes[i].duration + ap.arrival_time for i, ap in approaches.items()],
        default=0.0,
    )
    start_time = math.ceil((t_rest + dt) / dt - 1e-9) * dt
    # a stalled robot cannot move, so no plan may rely on it moving (not even one that
    # plans it first): it stays at its stop point, and once the stall is over the
    # supervisor's stall-over trigger replans it to its goal
    if stalled:
        robots = [replace(r, goal=r.start) if r.name in stalled else r for r in robots]
        notes.append(f"stalled, kept where they stopped: {', '.join(sorted(stalled))}")
    relaxed = _relaxed_clearance(spaces, robots, prob.settings.clearance, prob.settings.headway)
    if relaxed:
        notes.append(_relaxed_note(relaxed, prob.settings.clearance))
    settings = replace(prob.settings, time_budget=min(prob.settings.time_budget, 10.0))
    problem = Problem(world, tuple(robots), prob.communication, settings, relaxed)
    names = [r.name for r in robots]
    late = [n for n in troubled if n in names]
    # the robots in trouble cannot be relied on to leave their stop points in time
    planner = PrioritizedPlanner(problem, sc.name, held=frozenset(late))
    order = tuple([n for n in ex.plan.order if n in names and n not in late] + late)
    plan: Plan | None = None
    err: PlanningFailed | None = None
    for attempt in (order, "auto"):
        try:
            plan = planner.plan(attempt)
            break
        except Unreachable as e:
            failed = [prob.robots[i].name for i in np.flatnonzero(~alive).tolist()]
            why = f" (failed robots, now obstacles: {', '.join(failed)})" if failed else ""
            raise Unreachable(e.robot, e.reason + why, e.conflicts) from None
        except PlanningFailed as e:
            err = e
    if plan is None and stalled:
        # a stall ends: waiting for it (the team holds, the trigger stays pending) beats
        # a plan that gives up the connectivity or leaves the stalled robots behind
        assert err is not None
        raise WaitForStall(
            None,
            f"no plan with the stalled robots ({', '.join(sorted(stalled))}) kept where they "
            f"stopped: {err}",
        )
    if plan is None and settings.connectivity:
        try:
            plan = planner.plan("auto", connectivity=False)
            notes.append(f"connectivity could not be kept ({err}); planned without it")
        except PlanningFailed as e:
            err = e
    if plan is None:
        assert err is not None
        raise err
    return Replan(plan, alive, t, start_time, brakes, reason, notes, approaches)


def splice_rows(ex: Executor, rp: Replan, first_tick: int) -> tuple[np.ndarray, ...]:
    """Reference rows from ``first_tick`` on for the whole team.

    (pos, vel, acc, yaw, yaw_rate, speed along the heading): the speed is negative
    while an approach drives a diff-drive robot backwards (:func:`approach`).
    """
    dt = ex.control_dt
    end = rp.start_time + rp.plan.makespan
    k_end = math.ceil(end / dt) + 2
    ticks = np.arange(first_tick, max(k_end, first_tick + 2))
    t = ticks * dt
    n = ex.team.size
    k = len(t)
    pos = np.zeros((k, n, 2))
    vel = np.zeros((k, n, 2))
    acc = np.zeros((k, n, 2))
    yaw = np.zeros((k, n))
    rate = np.zeros((k, n))
    backwards = np.zeros((k, n), dtype=bool)
    d, tm = ex.data, ex.team
    now_pos = d.qpos[tm.qxy]
    now_yaw = tm.yaws(d)
    old_yaw = ex.ref.yaw[min(first_tick, len(ex.ref) - 1)]
    motions = {r.name: r.motion for r in rp.plan.robots}
    before = t < rp.start_time - 1e-9
    for i, name in enumerate(tm.names):
        if not rp.alive[i]:
            pos[:, i] = now_pos[i]
            yaw[:, i] = now_yaw[i]
            continue
        spec = ex.world.scenario.problem.robots[i]
        hold_yaw = now_yaw[i] if spec.turn_limits is not None else old_yaw[i]
        b = rp.brakes[i]
        since = t[before] - rp.trigger_time
        p, v, a = b.state(since)
        y_hold = np.full(len(since), hold_yaw)
        r_hold = np.zeros(len(since))
        turned = 0.0  # the approach's turn
        ap = rp.approaches.get(i)
        if ap is not None:
            on = since >= b.duration
            tau_a = since[on] - b.duration
            p[on], v[on], a[on] = ap.position(tau_a), ap.velocity(tau_a), ap.acceleration(tau_a)
            if spec.turn_limits is not None:
                turned = ap.end_yaw - ap.start_yaw
                y_ap = ap.yaw(tau_a)
                y_hold[on] = hold_yaw + y_ap - ap.start_yaw
                r_hold[on] = ap.yaw_rate(tau_a)
                # driving backwards: the velocity against the heading
                rows = np.flatnonzero(before)[on]
                backwards[rows, i] = v[on, 0] * np.cos(y_ap) + v[on, 1] * np.sin(y_ap) < 0
        pos[before, i], vel[before, i], acc[before, i] = p, v, a
        yaw[before, i] = y_hold
        rate[before, i] = r_hold
        hold_yaw += turned
        m = motions[name]
        tau = t[~before] - rp.start_time
        pos[~before, i] = m.position(tau)
        vel[~before, i] = m.velocity(tau)
        acc[~before, i] = m.acceleration(tau)
        y = m.yaw(tau)
        if spec.turn_limits is not None:
            # continue the heading continuously from the current one (no 2π jump)
            y = y - m.start_yaw + hold_yaw
        else:
            y = np.full(len(tau), hold_yaw)
        yaw[~before, i] = y
        rate[~before, i] = m.yaw_rate(tau) if spec.turn_limits is not None else 0.0
    speed = np.linalg.norm(vel, axis=-1)
    speed[backwards] *= -1.0
    return pos, vel, acc, yaw, rate, speed


def hold_rows(
    ex: Executor, first_tick: int, urgent: bool = False, keep: np.ndarray | None = None
) -> tuple[np.ndarray, ...]:
    """Reference rows that brake every robot to rest from its current state and hold there.

    Robots in ``keep`` ((N,) bool) keep their reference from ``first_tick`` on (a hold
    they follow already) instead of a brake begun again from their state now. A
    brake begun again every few ticks never gets past its jerk-limited ramp: fuzz
    seed 833, while the team waited for a pushed robot, the hold was made again for
    everyone at each monitor tick, and a robot driving at 1 m/s towards a wall
    (its plan stopped 0.35 m from it) sped up to 1.3 m/s and hit it.
    """
    d, tm = ex.data, ex.team
    prob = ex.world.scenario.problem
    pos = d.qpos[tm.qxy]
    brakes = _brake_alive(ex, urgent)
    t_now = float(d.time)
    dt = ex.control_dt
    t_rest = t_now + max((b.duration for b in brakes.values()), default=0.0)
    k_end = math.ceil((t_rest + 1.0) / dt) + 2
    if keep is not None and keep.any():
        k_end = max(k_end, len(ex.ref))  # the kept holds to their end
    ticks = np.arange(first_tick, max(k_end, first_tick + 2))
    t = ticks * dt
    n = tm.size
    out_pos = np.repeat(pos[None], len(t), axis=0)
    out_vel = np.zeros((len(t), n, 2))
    out_acc = np.zeros((len(t), n, 2))
    out_rate = np.zeros((len(t), n))
    yaw_now = tm.yaws(d)
    old_yaw = ex.ref.yaw[min(first_tick, len(ex.ref) - 1)]
    turns = np.array([r.turn_limits is not None for r in prob.robots])
    yaw = np.repeat(np.where(turns, yaw_now, old_yaw)[None], len(t), axis=0)
    for i, b in brakes.items():
        if keep is None or not keep[i]:
            p, v, a = b.state(t - t_now)
            out_pos[:, i], out_vel[:, i], out_acc[:, i] = p, v, a
    if keep is not None and keep.any():
        rows = np.minimum(ticks, len(ex.ref) - 1)
        past = ticks >= len(ex.ref)  # held at its last row, at rest
        ref = ex.ref
        out_pos[:, keep] = ref.pos[rows][:, keep]
        out_vel[:, keep] = np.where(past[:, None, None], 0.0, ref.vel[rows][:, keep])
        out_acc[:, keep] = np.where(past[:, None, None], 0.0, ref.acc[rows][:, keep])
        yaw[:, keep] = ref.yaw[rows][:, keep]
        out_rate[:, keep] = np.where(past[:, None], 0.0, ref.yaw_rate[rows][:, keep])
    _stop_short(out_pos, out_vel, out_acc, np.array([r.radius for r in prob.robots]))
    return out_pos, out_vel, out_acc, yaw, out_rate


def _stop_short(pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, radii: np.ndarray) -> None:
    """Cut each robot's hold reference where it would come to touch another robot (in place).

    From the first row where a robot is within :data:`CONTACT_MARGIN` of touching
    another one while it closes in on it, its reference stays there at rest. A
    robot pushed towards another stops no sooner (its brake already asks for the
    emergency limits), but once the contact has stopped it, its reference no
    longer drives it on into the other robot until it has come to rest (fuzz seed
    321: a 3.9 m/s push, and a brake of 1.5 m through the other robot).

    Args:
        pos: (T, N, 2) the hold reference's positions, row 0 now.
        vel: (T, N, 2) its velocities.
        acc: (T, N, 2) its accelerations.
        radii: (N,) the robots' radii.
    """
    n = pos.shape[1]
    # only the robots whose reference moves can close in, and only while one does
    moves = np.any(pos[1:] != pos[:-1], axis=2)  # (T - 1, N)
    subject = np.flatnonzero(moves.any(axis=0) | np.any(vel[0] != 0.0, axis=1))
    if n < 2 or not len(subject):
        return
    rows = int(np.flatnonzero(moves.any(axis=1))[-1]) + 2 if moves.any() else 1
    need = radii[subject, None] + radii[None] + CONTACT_MARGIN  # (M, N)
    need[np.arange(len(subject)), subject] = -np.inf
    stopped = np.zeros(len(subject), dtype=bool)
    prev = None
    for k in range(rows):
        rel = pos[k, subject][:, None] - pos[k][None]  # (M, N, 2): each subject minus j
        d = np.linalg.norm(rel, axis=-1)
        if prev is None:
            closing = np.einsum("ijk,ijk->ij", rel, vel[k, subject][:, None] - vel[k][None]) < 0
        else:
            closing = d < prev
        hit = ((d < need) & closing).any(axis=1) & ~stopped
        if hit.any():
            who = subject[hit]
            pos[k:, who] = pos[k, who]
            vel[k:, who] = 0.0
            acc[k:, who] = 0.0
            stopped |= hit
            d = np.linalg.norm(pos[k, subject][:, None] - pos[k][None], axis=-1)
        prev = d
