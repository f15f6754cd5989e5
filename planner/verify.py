"""Independent plan checker.

It shares no code with the search: it rebuilds the inflated obstacles with
shapely, samples the motion and checks every constraint directly. Between two
samples a robot moves at most ``v_max * dt``, so a sampled distance is turned
into a continuous-time bound by subtracting the motion allowance
``(v_i + v_j) * dt / 2``; the checker reports the certified minimum slack.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from planner.connectivity import communication_weights, lambda2_series
from planner.problem import Problem

TOL = 1e-6


@dataclass(frozen=True)
class Verification:
    """Result of checking a plan.

    Attributes:
        ok: no violation found.
        violations: one line per violation (first few of each kind).
        min_separation_slack: certified min over pairs and time of
            distance - (r_i + r_j + c) [m].
        min_lambda2: minimum sampled λ₂ (range only).
        max_speed_ratio: max sampled speed / limit.
    """

    ok: bool
    violations: tuple[str, ...] = field(default_factory=tuple)
    min_separation_slack: float = np.inf
    min_lambda2: float = 0.0
    max_speed_ratio: float = 0.0


def verify_samples(
    problem: Problem,
    names: Sequence[str],
    t: np.ndarray,
    pos: np.ndarray,
    waypoints: Sequence[np.ndarray],
    connectivity: bool,
    continuous: bool = True,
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
    """
    out: list[str] = []
    robots = [problem.robot(n) for n in names]
    c = problem.settings.clearance
    w, h = problem.world.size
    dt = float(np.max(np.diff(t))) if len(t) > 1 else 0.0
    vmax = np.array([r.limits.max_velocity for r in robots])
    for i, r in enumerate(robots):
        infl = r.radius + c
        forbidden = shapely.union_all(
            [
                Polygon(o).buffer(infl, join_style="mitre", mitre_limit=2.0).buffer(-TOL * 10)
                for o in problem.world.obstacles
            ]
        )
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
        inside = box(infl - TOL, infl - TOL, w - infl + TOL, h - infl + TOL)
        pts = shapely.points(pos[:, i])
        if not np.all(shapely.covers(inside, pts)):
            k = int(np.flatnonzero(~shapely.covers(inside, pts))[0])
            out.append(f"{r.name}: leaves the workspace margin at t={t[k]:.3f}s")
        if not forbidden.is_empty and np.any(shapely.intersects(pts, forbidden)):
            k = int(np.flatnonzero(shapely.intersects(pts, forbidden))[0])
            out.append(f"{r.name}: inside an inflated obstacle at t={t[k]:.3f}s")
    speed_ratio = 0.0
    if len(t) > 1:
        v = np.linalg.norm(np.diff(pos, axis=0), axis=-1) / np.diff(t)[:, None]
        speed_ratio = float((v / vmax).max())
        if speed_ratio > 1.0 + 1e-3:
            out.append(f"speed limit exceeded: {speed_ratio:.4f} x max_velocity")
    slack = np.inf
    n = len(robots)
    if n >= 2:
        rad = np.array([r.radius for r in robots])
        need = rad[:, None] + rad[None] + c
        if continuous:
            need = need + (vmax[:, None] + vmax[None]) * dt / 2
        iu = np.triu_indices(n, 1)
        d = np.linalg.norm(pos[:, iu[0]] - pos[:, iu[1]], axis=-1)
        s = d - need[iu]
        slack = float(s.min())
        if slack < -TOL:
            k, p = np.unravel_index(int(np.argmin(s)), s.shape)
            out.append(
                f"{names[iu[0][p]]} and {names[iu[1][p]]} closer than r_i + r_j + clearance "
                f"at t={t[k]:.3f}s (slack {slack:.4f} m)"
            )
    lam_min = 0.0
    if n >= 2:
        lam = lambda2_series(communication_weights(pos, problem.communication))
        lam_min = float(lam.min())
        if connectivity and lam_min <= problem.communication.min_lambda2:
            k = int(np.argmin(lam))
            out.append(
                f"communication graph λ₂ = {lam_min:.4g} at t={t[k]:.3f}s, not above "
                f"{problem.communication.min_lambda2}"
            )
    return Verification(not out, tuple(out), slack, lam_min, speed_ratio)


def verify_plan(plan: Any, dt: float = 0.005) -> Verification:
    """Check a :class:`planner.plan.Plan` on a fine time grid."""
    t = plan.time_grid(dt)
    pos = plan.positions(t)
    names = [r.name for r in plan.robots]
    return verify_samples(
        plan.problem, names, t, pos, [r.waypoints for r in plan.robots], plan.connectivity
    )


def verify_plan_json(doc: dict[str, Any], problem: Problem) -> Verification:
    """Check a plan JSON document (contract 2) against a problem, at its samples.

    The samples of a plan file are coarse, so separation is checked at the
    samples only (no continuous-time allowance).
    """
    robots = doc["robots"]
    names = [r["name"] for r in robots]
    t = np.asarray(robots[0]["samples"]["t"], dtype=float)
    pos = np.stack(
        [np.stack([r["samples"]["x"], r["samples"]["y"]], axis=1) for r in robots], axis=1
    )
    wps = [np.asarray(r["waypoints"], dtype=float) for r in robots]
    return verify_samples(
        problem, names, t, pos, wps, bool(doc.get("connectivity", True)), continuous=False
    )
