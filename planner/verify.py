"""Independent plan checker.

It shares no code with the search: it rebuilds the inflated obstacles with
shapely, samples the motion and checks every constraint directly. Between two
samples the relative position of two robots leaves the segment joining its
sampled values by at most ``(a_i + a_j) * dt**2 / 8`` (the interpolation error
of a motion whose acceleration norm is at most a; the sampled accelerations
are checked against the limits), so the distance from the origin to that
segment, less this bow, bounds the distance over the whole step: the checker
reports the certified minimum slack (at dt = 5 ms and 1 m/s^2, the bow is 6 µm,
where the speed bound ``(v_i + v_j) * dt / 2`` used until stop 21 cost 5 mm,
and robots in contact at rest, moving apart, are certified).
Connectivity is certified on a coarser grid with the speed bound, the motion
allowance ``(v_i + v_j) * dt / 2``: distances are
raised by the allowance, which can only lower the weights and so λ₂; windows
where that bound fails are certified again on the fine steps, each from the
larger of its two sampled distances plus the bow (since stop 38), and with
line of sight from the link's clearance of the obstacles at both samples
against how far its ends can move within half a step (since stop 39; before,
the obstacles grown by the speed bound, 5 mm at 1 m/s): a link between
robots at rest a few micrometres inside the range, or passing a few
micrometres clear of an obstacle, is certified. With a
time headway h (``planner.headway``) on a fine grid, every robot's braking
room (the ``h * v`` ahead of it, up to the end of its segment, v its mean
speed over the next step) must stay the separation and the same allowance
away from every other robot at every sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from planner.connectivity import lambda2_series, link_weights
from planner.errors import InputError
from planner.problem import Problem
from planner.sight import Sight, link_clearance, links_blocked

TOL = 1e-6
#: Pairs certainly farther apart than this slack are not sampled [m] (the
#: reported minimum slack is exact below it, a lower bound above).
SLACK_EXACT = 1.0
#: Time step of :func:`verify_plan` [s]; the certified separation subtracts the
#: bow (a_i + a_j) * dt^2 / 8 from the distance of each step's segment.
VERIFY_DT = 0.005
#: Samples per time window of the pair pruning.
PAIR_WINDOW = 200
#: Time step of the certified λ₂ check [s].
LAMBDA2_DT = 0.05


@dataclass(frozen=True)
class Verification:
    """Result of checking a plan.

    Attributes:
        ok: no violation found.
        violations: one line per violation (first few of each kind).
        min_separation_slack: certified min over pairs and time of
            distance - (r_i + r_j + c) [m].
        min_lambda2: certified minimum of λ₂ over the plan (range and, with
            ``communication.line_of_sight``, sight); NaN when it was not asked for.
        max_speed_ratio: max sampled speed / limit.
        min_braking_slack: with a time headway, min over ordered pairs and
            time of the distance from a robot to another's braking room less
            r_i + r_j + c [m] (``inf`` without headway, or on a coarse grid).
    """

    ok: bool
    violations: tuple[str, ...] = field(default_factory=tuple)
    min_separation_slack: float = np.inf
    min_lambda2: float = 0.0
    max_speed_ratio: float = 0.0
    min_braking_slack: float = np.inf


def verify_samples(
    problem: Problem,
    names: Sequence[str],
    t: np.ndarray,
    pos: np.ndarray,
    waypoints: Sequence[np.ndarray],
    connectivity: bool,
    continuous: bool = True,
    lambda2: bool = True,
) -> Verification:
    """Check sampled motions against the problem.

    Args:
        problem: the planning problem.
        names: robot names, matching axis 1 of ``pos``.
        t: (T,) sample times [s], increasing.
        pos: (T, N, 2) positions [m].
        waypoints: per robot, its (k, 2) path vertices [m].
        connectivity: also require λ₂ > min_lambda2 at every sample.
        continuous: subtract the motion allowance between samples from the
            separation (certifies continuous time; needs a fine grid).
        lambda2: certify min λ₂ even when ``connectivity`` does not require it
            (for the report; the eigenvalues are most of the check's time: 0.5 of
            0.78 s for a 50-robot plan).
    """
    out: list[str] = []
    robots = [problem.robot(n) for n in names]
    w, h = problem.world.size
    dt = float(np.max(np.diff(t))) if len(t) > 1 else 0.0
    vmax = np.array([r.limits.max_velocity for r in robots])
    regions: dict[float, Any] = {}
    for i, r in enumerate(robots):
        infl = r.radius + problem.obstacle_clearance(r.name)
        forbidden = regions.get(infl)
        if forbidden is None:
            forbidden = shapely.union_all(
                [
                    Polygon(o).buffer(infl, join_style="mitre", mitre_limit=2.0).buffer(-TOL * 10)
                    for o in problem.world.obstacles
                ]
            )
            shapely.prepare(forbidden)
            regions[infl] = forbidden
        wp = np.asarray(waypoints[i])
        if np.linalg.norm(wp[0] - r.start) > TOL or np.linalg.norm(wp[-1] - r.goal) > TOL:
            out.append(f"{r.name}: path does not run from its start to its goal")
        if np.linalg.norm(pos[0, i] - r.start) > TOL or np.linalg.norm(pos[-1, i] - r.goal) > 1e-4:
            out.append(f"{r.name}: motion does not start at its start and end at its goal")
        if len(wp) >= 2 and not forbidden.is_empty:
            segs = shapely.linestrings(np.stack([wp[:-1], wp[1:]], axis=1))
            bad = np.flatnonzero(shapely.intersects(segs, forbidden))
            for k in bad[:3]:
                out.append(f"{r.name}: segment {k} crosses an inflated obstacle")
        p = pos[:, i]
        lo, hi = infl - TOL, np.array([w, h]) - infl + TOL
        outside = np.flatnonzero(np.any((p < lo) | (p > hi), axis=1))
        if len(outside):
            out.append(f"{r.name}: leaves the workspace margin at t={t[outside[0]]:.3f}s")
        if not forbidden.is_empty:
            hit = shapely.intersects_xy(forbidden, p[:, 0], p[:, 1])
            if np.any(hit):
                k = int(np.flatnonzero(hit)[0])
                out.append(f"{r.name}: inside an inflated obstacle at t={t[k]:.3f}s")
    speed_ratio = 0.0
    steps = np.diff(t)[:, None]
    moves = np.diff(pos, axis=0)  # (T-1, N, 2) per step
    vel = moves / steps[..., None]  # mean velocity per step
    if len(t) > 1:
        speed_ratio = float((np.linalg.norm(vel, axis=-1) / vmax).max())
        if speed_ratio > 1.0 + 1e-3:
            out.append(f"speed limit exceeded: {speed_ratio:.4f} x max_velocity")
    amax = np.array([r.limits.max_acceleration for r in robots])
    jmax = np.array([r.limits.max_jerk for r in robots])
    # per step, a bound on each robot's acceleration norm during it (T-1, N)
    acc_bound = np.broadcast_to(amax, (max(len(t) - 1, 0), len(robots)))
    if continuous and len(t) > 2:
        # divided differences are weighted means of the derivative over their samples:
        # the acceleration over two steps and the jerk over three (the limits bound them)
        acc_vec = np.diff(vel, axis=0) * (2 / (steps[:-1] + steps[1:]))[..., None]
        acc = np.linalg.norm(acc_vec, axis=-1)
        acc_ratio = float((acc / amax).max())
        if acc_ratio > 1.0 + 1e-3:
            out.append(f"acceleration limit exceeded: {acc_ratio:.4f} x max_acceleration")
        if len(t) > 3:
            span = steps[:-2] + steps[1:-1] + steps[2:]
            jerk = np.linalg.norm(np.diff(acc_vec, axis=0), axis=-1) * 3 / span
            jerk_ratio = float((jerk / jmax).max())
            if jerk_ratio > 1.0 + 1e-3:
                out.append(f"jerk limit exceeded: {jerk_ratio:.4f} x max_jerk")
        # the mean over the two steps around a sample is within jerk x 2 dt of the
        # acceleration at any instant of either step: near rest the bound is small
        at_sample = np.full((len(t), len(robots)), np.inf)
        at_sample[1:-1] = acc
        est = np.minimum(at_sample[:-1], at_sample[1:]) + 2 * jmax * float(steps.max())
        acc_bound = np.minimum(amax, est)
    slack = np.inf
    n = len(robots)
    allow = (vmax[:, None] + vmax[None]) / 2 if continuous else np.zeros((n, n))
    if n >= 2:
        rad = np.array([r.radius for r in robots])
        sep = rad[:, None] + rad[None] + problem.clearances(names)
        # between two samples the relative position leaves the segment joining its
        # sampled values by at most (a_i + a_j) dt^2 / 8 (the interpolation error of a
        # motion whose acceleration norm is bounded)
        bow = (amax[:, None] + amax[None]) * dt**2 / 8 if continuous else np.zeros((n, n))
        need = sep + bow
        iu = np.triu_indices(n, 1)
        worst: tuple[float, int, int, int] | None = None  # (slack, sample, robot a, robot b)
        # per time window, pairs whose bounding boxes stay SLACK_EXACT apart need no samples;
        # windows share their last sample, so that every step lies in one
        for w0 in range(0, max(len(t) - 1, 1), PAIR_WINDOW):
            win = pos[w0 : w0 + PAIR_WINDOW + 1]
            lo, hi = win.min(axis=0), win.max(axis=0)
            gap = np.maximum(np.maximum(lo[:, None] - hi[None], lo[None] - hi[:, None]), 0.0)
            bound = np.hypot(gap[..., 0], gap[..., 1])[iu] - need[iu]
            near = bound < SLACK_EXACT
            if (~near).any():
                slack = min(slack, float(bound[~near].min()))
            if near.any():
                a, b = iu[0][near], iu[1][near]
                rel = win[:, a] - win[:, b]  # (W, P, 2)
                if continuous and len(win) > 1:
                    k_ = slice(w0, w0 + len(win) - 1)
                    h2 = np.diff(t[w0 : w0 + len(win)])[:, None] ** 2
                    bows = (acc_bound[k_, a] + acc_bound[k_, b]) * h2 / 8
                    sw = _segment_norm(rel[:-1], rel[1:]) - sep[a, b] - bows
                else:
                    sw = np.hypot(rel[..., 0], rel[..., 1]) - need[a, b]
                k, q = np.unravel_index(int(np.argmin(sw)), sw.shape)
                if worst is None or sw[k, q] < worst[0]:
                    worst = (float(sw[k, q]), w0 + int(k), int(a[q]), int(b[q]))
        if worst is not None:
            slack = min(slack, worst[0])
            if worst[0] < -TOL:
                _, k, a_, b_ = worst
                out.append(
                    f"{names[a_]} and {names[b_]} closer than r_i + r_j + clearance "
                    f"at t={t[k]:.3f}s (slack {worst[0]:.4f} m)"
                )
    braking = np.inf
    headway = problem.settings.headway
    if n >= 2 and headway > 0 and continuous and len(t) > 1:
        need = sep + allow * dt  # the room moves between samples
        braking, k, a_, b_ = _braking_slack(t, pos, moves, waypoints, headway, need)
        if braking < -TOL:
            out.append(
                f"{names[b_]} within r_i + r_j + clearance of the braking room of "
                f"{names[a_]} (headway {headway:g} s) at t={t[k]:.3f}s "
                f"(slack {braking:.4f} m)"
            )
    lam_min = 0.0 if (lambda2 or connectivity) else math.nan
    if n >= 2 and (lambda2 or connectivity):
        # λ₂ on a coarser grid, certified for the instants between; where it is not
        # above the threshold, again step by step on the fine samples of the window
        # (the planner keeps a margin of one arc-table step of the motion, 0.02 m at
        # 1 m/s, for tether robots on the move, and none but a few micrometres for
        # those standing still: the coarse allowance, 0.05 m, exceeds both)
        comm = problem.communication
        m = max(round(LAMBDA2_DT / dt), 1) if continuous and dt > 0 else 1
        idx = np.unique(np.append(np.arange(0, len(t), m), len(t) - 1))
        step = float(np.max(np.diff(t[idx]))) if len(idx) > 1 else 0.0
        lam = _certified_lambda2(pos[idx], step, allow, problem)
        bad = np.flatnonzero((lam <= comm.min_lambda2) & (connectivity and m > 1))
        if len(bad):
            # every fine sample within half a coarse step of a failing coarse one
            half = (m + 1) // 2
            lo = np.maximum(idx[bad] - half, 0)
            hi = np.minimum(idx[bad] + half, len(t) - 1)
            # per fine step, the better of two bounds: over the whole step, from the
            # distances at both ends and the bow (links up to a few micrometres short of
            # the range, where the speed bound costs (v_i + v_j) dt / 2, 5 mm at 1 m/s,
            # even between robots at rest); and from either end for its half of the step
            # (a robot handed from one tether to another within the step)
            fine = np.unique(np.concatenate([np.arange(a, b) for a, b in zip(lo, hi, strict=True)]))
            lam_fine = _stepwise_lambda2(pos, t, fine, acc_bound, vmax, problem)
            first = np.searchsorted(fine, lo)
            last = np.searchsorted(fine, hi)
            for j, a, b in zip(bad.tolist(), first.tolist(), last.tolist(), strict=True):
                lam[j] = float(lam_fine[a:b].min())
        lam_min = float(lam.min())
        if connectivity and lam_min <= comm.min_lambda2:
            k = int(idx[int(np.argmin(lam))])
            out.append(
                f"communication graph λ₂ = {lam_min:.4g} at t={t[k]:.3f}s, not above "
                f"{comm.min_lambda2}"
            )
    return Verification(not out, tuple(out), slack, lam_min, speed_ratio, braking)


def _segment_norm(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance from the origin to each segment from ``p`` to ``q`` (..., 2)."""
    d = q - p
    dd = np.einsum("...i,...i->...", d, d)
    u = np.clip(-np.einsum("...i,...i->...", p, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    x = p + u[..., None] * d
    return np.hypot(x[..., 0], x[..., 1])


def _braking_slack(
    t: np.ndarray,
    pos: np.ndarray,
    moves: np.ndarray,
    waypoints: Sequence[np.ndarray],
    headway: float,
    need: np.ndarray,
) -> tuple[float, int, int, int]:
    """Least distance from a robot to another's braking room, less ``need`` [a, b].

    A robot's speed and direction over each sample step come from its
    ``moves`` (the position differences, (T-1, N, 2)), its arc from their sum,
    and its segment from the arc and its path's vertices; its braking room at
    a sample is the segment from its position ``min(h * v, left of its
    segment)`` along its direction.

    Returns:
        (slack, sample, robot braking, robot in its way), or ``inf`` and zeros.
    """
    length = np.linalg.norm(moves, axis=-1)
    speed = length / np.diff(t)[:, None]
    unit = np.where(length[..., None] > 1e-12, moves / np.maximum(length, 1e-300)[..., None], 0.0)
    arc = np.concatenate([np.zeros((1, pos.shape[1])), np.cumsum(length, axis=0)])[:-1]
    best = (np.inf, 0, 0, 0)
    for a in range(pos.shape[1]):
        wp = np.asarray(waypoints[a])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
        end = cum[np.minimum(np.searchsorted(cum, arc[:, a] + 1e-9, side="right"), len(cum) - 1)]
        room = np.minimum(headway * speed[:, a], np.maximum(end - arc[:, a], 0.0))
        ks = np.flatnonzero(room > 1e-9)
        if len(ks) == 0:
            continue
        p, u = pos[ks, a], unit[ks, a]
        q = pos[ks] - p[:, None]  # (K, N, 2) the others relative to it
        along = np.clip(np.einsum("knd,kd->kn", q, u), 0.0, room[ks, None])
        d = np.linalg.norm(q - along[..., None] * u[:, None], axis=-1) - need[a][None]
        d[:, a] = np.inf
        i, b = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[i, b] < best[0]:
            best = (float(d[i, b]), int(ks[i]), a, int(b))
    return best


def _stepwise_lambda2(
    pos: np.ndarray,
    t: np.ndarray,
    steps: np.ndarray,
    acc_bound: np.ndarray,
    vmax: np.ndarray,
    problem: Problem,
) -> np.ndarray:
    """λ₂ lower bounds over whole sample steps ``steps`` (k: from t[k] to t[k + 1]).

    Within a step of length h, robot i at fraction u of it is within u m_i +
    b_i of its first sample and (1 - u) m_i + b_i of its second (m_i: how far
    it moved between them, b_i = a_i h^2 / 8 its bow, ``acc_bound`` its
    acceleration bound during the step), and within u v_i h or (1 - u) v_i h
    (``vmax``, its speed limit): so over the first half it is within e_i = min(m_i / 2 +
    b_i, v_i h / 2) of the first sample, over the second within e_i of the
    second. Per step, the larger of two bounds:

    * over the whole step: the relative position of two robots leaves the
      segment joining its sampled values by at most b_i + b_j, so its norm
      stays within the larger of the two sampled distances plus that (a norm
      is convex); with line of sight, the link is clear if it passes at least
      max(e_i, e_j) from every obstacle at both samples (the segment between
      two end points each moved by at most e stays within e of the first one);
    * from each end for its half of the step: the sampled distance plus e_i +
      e_j, the link clear as above at that end, and the smaller λ₂ of the
      two halves (a robot handed from one tether robot to another within the
      step).

    Weights never grow with distance, and a link certified clear only adds
    to them, so λ₂ of those weights bounds λ₂ over the step.
    """
    n = pos.shape[1]
    p0, p1 = pos[steps], pos[steps + 1]
    d0 = np.linalg.norm(p0[:, :, None] - p0[:, None], axis=-1)
    d1 = np.linalg.norm(p1[:, :, None] - p1[:, None], axis=-1)
    h = t[steps + 1] - t[steps]
    bow = acc_bound[steps] * (h**2)[:, None] / 8  # (S, N)
    moved = np.linalg.norm(p1 - p0, axis=-1)
    e = np.minimum(moved / 2 + bow, vmax[None] * h[:, None] / 2)  # (S, N)
    whole = np.maximum(d0, d1) + bow[:, :, None] + bow[:, None, :]
    reach = e[:, :, None] + e[:, None, :]
    comm = problem.communication

    def weights(d: np.ndarray) -> np.ndarray:
        w = link_weights(d, comm.range, comm.weight, comm.smooth_from)
        w[:, np.arange(n), np.arange(n)] = 0.0
        return w

    w_whole, w0, w1 = weights(whole), weights(d0 + reach), weights(d1 + reach)
    if comm.line_of_sight:
        grow = np.maximum(e[:, :, None], e[:, None, :])
        obstacles = [np.asarray(o) for o in problem.world.obstacles]
        upto = float(grow.max()) * (1 + 1e-9) + 1e-12 if grow.size else 0.0
        clear0 = link_clearance(p0, obstacles, upto) >= grow
        clear1 = link_clearance(p1, obstacles, upto) >= grow
        w_whole = np.where(clear0 & clear1, w_whole, 0.0)
        w0 = np.where(clear0, w0, 0.0)
        w1 = np.where(clear1, w1, 0.0)
    halves = np.minimum(lambda2_series(w0), lambda2_series(w1))
    return np.maximum(lambda2_series(w_whole), halves)


def _certified_lambda2(
    p: np.ndarray, step: float, allow: np.ndarray, problem: Problem
) -> np.ndarray:
    """λ₂ at sampled positions ``p`` (T, N, 2), each a lower bound within half a ``step``.

    Every distance is raised by the most it can shrink within half a step of
    the sample (``allow`` times the step) and, with line of sight, obstacles
    are grown by the most a link moves meanwhile; weights never grow with
    distance, so λ₂ (monotone in the weights) is a lower bound for every
    instant up to half a step from the sample.
    """
    n = p.shape[1]
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) + allow * step
    comm = problem.communication
    weights = link_weights(d, comm.range, comm.weight, comm.smooth_from)
    if comm.line_of_sight:
        # a link clear of obstacles grown by the motion allowance is clear in between
        grow = float(allow.max()) * step
        obstacles = [np.asarray(o) for o in problem.world.obstacles]
        if grow > 0:
            obstacles = Sight.build(obstacles, grow).polygons()
        weights[links_blocked(p, obstacles)] = 0.0
    weights[:, np.arange(n), np.arange(n)] = 0.0
    return lambda2_series(weights)


def verify_plan(plan: Any, dt: float = VERIFY_DT, lambda2: bool = True) -> Verification:
    """Check a :class:`planner.plan.Plan` on a fine time grid.

    ``lambda2``: as in :func:`verify_samples`.
    """
    t = plan.time_grid(dt)
    pos = plan.positions(t)
    names = [r.name for r in plan.robots]
    waypoints = [r.waypoints for r in plan.robots]
    return verify_samples(
        plan.problem, names, t, pos, waypoints, plan.connectivity, lambda2=lambda2
    )


def _numbers(value: Any, shape: tuple[int | None, ...], where: str) -> np.ndarray:
    """``value`` as a float array of ``shape`` (None: any length), or InputError at ``where``."""
    want = " x ".join("n" if d is None else str(d) for d in shape)
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != len(shape) or a.dtype == object:
        raise InputError(f"{where}: expected an array of numbers of shape {want}")
    if any(d is not None and n != d for n, d in zip(a.shape, shape, strict=True)):
        raise InputError(f"{where}: expected shape {want}, got {' x '.join(map(str, a.shape))}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{where}: must be finite numbers")
    return a


def plan_json_arrays(
    doc: Any, label: str = "plan"
) -> tuple[list[str], np.ndarray, np.ndarray, list[np.ndarray]]:
    """The checked arrays of a plan JSON document (contract 2).

    Returns:
        (robot names, the shared sample times (T,), positions (T, N, 2),
        each robot's waypoints (k, 2)).

    Raises:
        InputError: naming ``label`` and the key path, when the document is not
            a plan: missing keys, values that are not numbers or have the wrong
            shape, samples of unequal length, robots on different time grids,
            or times that do not increase.
    """
    if not isinstance(doc, dict) or doc.get("schema") != "mrpp-mj/plan/1":
        raise InputError(f"{label}: schema: expected 'mrpp-mj/plan/1'")
    robots = doc.get("robots")
    if doc.get("success") is False or not robots:
        raise InputError(f"{label}: robots: the file holds no plan")
    if not isinstance(robots, list):
        raise InputError(f"{label}: robots: expected a list of robots")
    names, wps, xy = [], [], []
    t0: np.ndarray | None = None
    for i, r in enumerate(robots):
        at = f"{label}: robots[{i}]"
        if not isinstance(r, dict):
            raise InputError(f"{at}: expected a mapping")
        for key in ("name", "waypoints", "samples"):
            if key not in r:
                raise InputError(f"{at}: missing key {key!r}")
        if not isinstance(r["name"], str):
            raise InputError(f"{at}.name: expected a string")
        names.append(r["name"])
        wp = _numbers(r["waypoints"], (None, 2), f"{at}.waypoints")
        if len(wp) == 0:
            raise InputError(f"{at}.waypoints: expected at least one point")
        wps.append(wp)
        smp = r["samples"]
        if not isinstance(smp, dict):
            raise InputError(f"{at}.samples: expected a mapping with t, x and y")
        cols = {}
        for key in ("t", "x", "y"):
            if key not in smp:
                raise InputError(f"{at}.samples: missing key {key!r}")
            cols[key] = _numbers(smp[key], (None,), f"{at}.samples.{key}")
        t = cols["t"]
        for key in ("x", "y"):
            if len(cols[key]) != len(t):
                raise InputError(f"{at}.samples.{key}: {len(cols[key])} values for {len(t)} times")
        if len(t) == 0:
            raise InputError(f"{at}.samples.t: no samples")
        if np.any(np.diff(t) <= 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise InputError(f"{at}.samples.t[{k}]: times must increase")
        if t0 is None:
            t0 = t
        elif len(t) != len(t0) or not np.allclose(t, t0, rtol=0.0, atol=1e-9):
            raise InputError(
                f"{at}.samples.t: not the time grid of robots[0] (all robots share one grid)"
            )
        xy.append(np.stack([cols["x"], cols["y"]], axis=1))
    assert t0 is not None
    return names, t0, np.stack(xy, axis=1), wps


def verify_plan_json(doc: dict[str, Any], problem: Problem, label: str = "plan") -> Verification:
    """Check a plan JSON document (contract 2) against a problem, at its samples.

    The samples of a plan file are coarse, so separation is checked at the
    samples only (no continuous-time allowance).

    Raises:
        InputError: the document is not a plan (:func:`plan_json_arrays`), or its
            robots are not the problem's.
    """
    names, t, pos, wps = plan_json_arrays(doc, label)
    if sorted(names) != sorted(problem.names):
        raise InputError(
            f"{label}: robots: names {names} do not match the scenario's {list(problem.names)}"
        )
    return verify_samples(
        problem, names, t, pos, wps, bool(doc.get("connectivity", True)), continuous=False
    )
