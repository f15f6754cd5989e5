"""Skip MuJoCo's collision stage while no contact can occur (a conservative broad phase).

In a world of holonomic robots the only geoms that can touch are a robot's
chassis and a static geom (obstacle or wall), or two chassis: the slide joints
carry the robots, so nothing touches the floor. While every chassis is farther
from every static geom and every other chassis than it can move before the
next check, MuJoCo's collision stage finds nothing, and it is about 45 % of a
step (3.7 of 8.2 µs for 10 robots among 30 obstacles). :class:`ContactGate`
proves that from the positions and speeds at a control tick and the robots'
acceleration bound, and says for how many control ticks the contact stage can
be switched off (``mjDSBL_CONTACT``). The physics is then the same, step for
step: with no contact there is no constraint either way.

The bound: a robot of speed ``v`` whose actuators give at most ``a`` (the
force bound of its planar drive over its mass; joint damping only brakes) moves
at most ``v τ + a τ (τ + h) / 2`` in ``τ`` seconds of semi-implicit Euler steps
of length ``h``. Distances to the static world come from a table on a grid
(5 cm; coarser in workspaces over 2 500 m², see :data:`MAX_NODES`): the exact
distance to the obstacle polygons and the workspace boundary at each node,
minus half a cell diagonal, so the table is a lower bound everywhere.

Anything else that moves a robot (a ``push`` fault, a user callback that
writes ``qvel``) must end the current window: :meth:`mrpp_mj.executor.Executor`
does so for faults; callbacks call ``Executor.recheck_contacts()``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mrpp_mj.team import Team
from mrpp_mj.world import World
from planner.geometry import point_segment_distance

#: Grid step of the static clearance table [m] ...
RESOLUTION = 0.05
#: ... coarser in worlds so large that the table would have more nodes than this
#: (the bound holds at any step; a coarser one is only looser).
MAX_NODES = 1_000_000
#: Distances beyond this are stored as this [m] (a window needs no more).
CAP = 3.0
#: Extra distance every check keeps [m] (rounding of positions and of the bound).
EPS = 1e-4


def table_resolution(size: tuple[float, float]) -> float:
    """Grid step of the clearance table of a workspace of ``size`` [m].

    At most 2 · :data:`MAX_NODES` + 1 nodes whatever the aspect: the step keeps
    the area's cells within :data:`MAX_NODES` and each side's within half of
    them (a 1e21 x 12 m workspace asked for 1e13 nodes along its long side
    before, when only the area bounded the step).
    """
    w, h = size
    return max(RESOLUTION, math.sqrt(w * h / MAX_NODES), 2.0 * max(w, h) / MAX_NODES)


def clearance_table(world: World, resolution: float = RESOLUTION) -> np.ndarray:
    """(I, J) lower bounds of the distance to the static world at ``(i, j) * resolution``.

    The exact distance to the nearest obstacle polygon or workspace wall at each
    node (capped at :data:`CAP`), minus ``resolution / sqrt(2)``: the distance
    from any point to its nearest node, so the value at a point's nearest node
    bounds the point's own distance from below (distances are 1-Lipschitz).
    """
    prob = world.scenario.problem
    w, h = prob.world.size
    xs = np.arange(math.ceil(w / resolution) + 1) * resolution
    ys = np.arange(math.ceil(h / resolution) + 1) * resolution
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    dist = np.minimum(np.minimum(gx, w - gx), np.minimum(gy, h - gy))
    np.clip(dist, 0.0, CAP, out=dist)
    for poly in prob.world.obstacles:
        pts = np.asarray(poly, dtype=float)
        lo, hi = pts.min(axis=0) - CAP, pts.max(axis=0) + CAP
        i0, i1 = np.searchsorted(xs, [lo[0], hi[0]])
        j0, j1 = np.searchsorted(ys, [lo[1], hi[1]])
        if i0 >= i1 or j0 >= j1:
            continue
        win = np.stack([gx[i0:i1, j0:j1].ravel(), gy[i0:i1, j0:j1].ravel()], axis=1)
        d = np.full(len(win), np.inf)
        area2 = float(
            np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
        )
        inside = np.ones(len(win), dtype=bool)
        for a, b in zip(pts, np.roll(pts, -1, axis=0), strict=True):
            e = b - a
            if not e.any():
                continue  # a repeated vertex
            d = np.minimum(d, point_segment_distance(win, a, b))
            cross = e[0] * (win[:, 1] - a[1]) - e[1] * (win[:, 0] - a[0])
            inside &= cross * math.copysign(1.0, area2) >= 0.0
        d[inside] = 0.0
        block = dist[i0:i1, j0:j1]
        np.minimum(block, d.reshape(block.shape), out=block)
    return dist - resolution / math.sqrt(2.0)


class ContactGate:
    """How many control ticks from now no contact can occur (holonomic teams only).

    Build it with :meth:`for_world`, which returns None when the world has
    other contacts to compute (a differential-drive robot's wheels on the floor,
    a geom pair not between a chassis and the static world or another chassis,
    an explicit contact pair, an unbounded actuator).
    """

    def __init__(
        self,
        table: np.ndarray,
        resolution: float,
        radius: np.ndarray,
        accel: np.ndarray,
        margin: float,
        timestep: float,
        tick: float,
    ) -> None:
        self.table = table
        self.resolution = resolution
        self.radius = radius
        self.accel = accel
        self.margin = margin
        self.timestep = timestep
        self.tick = tick
        n = len(radius)
        self._i, self._j = np.triu_indices(n, 1)
        self._rstatic = radius + margin + EPS
        self._rsum = radius[self._i] + radius[self._j] + margin + EPS
        self._asum = accel[self._i] + accel[self._j]
        self._amax2 = 2.0 * float(accel.max(initial=0.0))
        self._half_h = 0.5 * timestep
        self._inv_res = 1.0 / resolution
        self._last = np.array(table.shape) - 1

    @staticmethod
    def for_world(
        world: World, model: mujoco.MjModel, team: Team, substeps: int
    ) -> ContactGate | None:
        """The gate of ``world`` at ``substeps`` physics steps per tick, or None."""
        if len(team.diff_drive) or model.npair:  # (excluded pairs only remove contacts)
            return None
        m = model
        static = np.zeros(m.ngeom, dtype=bool)
        static[world.static_geoms] = True
        chassis = np.zeros(m.ngeom, dtype=bool)
        chassis[team.chassis] = True
        bits_t, bits_a = m.geom_contype, m.geom_conaffinity
        pair = (bits_t[:, None] & bits_a[None, :]) | (bits_a[:, None] & bits_t[None, :])
        body = m.geom_bodyid
        fixed = m.body_weldid[body] == 0  # welded to the world: never paired with each other
        can = (pair != 0) & (body[:, None] != body[None, :]) & ~(fixed[:, None] & fixed[None, :])
        allowed = (chassis[:, None] & (static | chassis)[None, :]) | (
            chassis[None, :] & static[:, None]
        )
        if (can & ~allowed).any():
            return None
        types = m.geom_type[team.chassis]
        if (types != mujoco.mjtGeom.mjGEOM_CYLINDER).any():
            return None
        # the slide joints keep a cylinder upright: its footprint is its radius
        radius = m.geom_size[team.chassis, 0].astype(float)
        # the planar drive is the only force on a robot's x and y: bounded, not coupled
        # to the yaw (centre of mass on the yaw axis), no spring
        planar = team.vxy.ravel()
        joint = m.dof_jntid[planar]
        if (m.jnt_stiffness[joint] != 0).any():
            return None
        base = m.dof_bodyid[team.vxy[:, 1]]
        if (np.abs(m.body_ipos[base, :2]) > 1e-9).any() or (m.body_weldid[base] != base).any():
            return None
        drives = team.h_ctrl[:, :2].ravel()
        on_joint = m.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT
        on_planar = np.isin(m.actuator_trnid[:, 0], joint) & on_joint
        if set(np.flatnonzero(on_planar).tolist()) != set(drives.tolist()):
            return None
        if not m.actuator_ctrllimited[drives].all():
            return None
        bound = np.abs(m.actuator_ctrlrange[drives]).max(axis=1) * np.abs(
            m.actuator_gear[drives, 0]
        )
        # an all-holonomic team: its holonomic rows are the team in order
        force = np.hypot(*bound.reshape(-1, 2).T)
        if not (force > 0).all():
            return None
        accel = force / (team.h_mass + m.dof_armature[team.vxy[:, 0]])
        dt = float(m.opt.timestep)
        margin = 2.0 * float(m.geom_margin.max(initial=0.0))
        res = table_resolution(world.scenario.problem.world.size)
        table = world.cache.get("clearance")
        if table is None:
            table = world.cache["clearance"] = clearance_table(world, res)
        return ContactGate(table, res, radius, accel, margin, dt, substeps * dt)

    def safe_ticks(self, pos: np.ndarray, vel: np.ndarray) -> int:
        """Control ticks from now in which no contact can occur, from (N, 2) pos and vel."""
        idx = (pos * self._inv_res + 0.5).astype(int)  # nearest node (truncation: pos >= 0)
        np.minimum(np.maximum(idx, 0, out=idx), self._last, out=idx)
        gap = self.table[idx[:, 0], idx[:, 1]] - self._rstatic
        speed = np.hypot(vel[:, 0], vel[:, 1])
        tau = self._reach(gap, speed, self.accel)
        if len(self._i) and tau > 0.0:
            # only pairs closer than the farthest any two robots can move in tau can
            # shorten it: the exact bound for those
            x, y = pos[:, 0], pos[:, 1]
            gap = np.hypot(x[self._i] - x[self._j], y[self._i] - y[self._j]) - self._rsum
            vmax, amax = 2.0 * float(speed.max()), self._amax2
            near = np.flatnonzero(gap < vmax * tau + 0.5 * amax * tau * (tau + self.timestep))
            if len(near):
                i, j = self._i[near], self._j[near]
                tau = min(tau, self._reach(gap[near], speed[i] + speed[j], self._asum[near]))
        return int(tau / self.tick)

    def _reach(self, gap: np.ndarray, speed: np.ndarray, accel: np.ndarray) -> float:
        """Least time [s] in which some distance ``gap`` may be covered (0 if already <= 0)."""
        if gap.min() <= 0.0:
            return 0.0
        # the root τ >= 0 of a/2 τ² + (v + a h/2) τ = gap (a > 0)
        b = speed + self._half_h * accel
        return float((2.0 * gap / (b + np.sqrt(b * b + 2.0 * accel * gap))).min())
