"""Fault injection during execution (the scenario's ``faults:`` entries).

* ``stall``: the robot's actuators are off for ``duration`` (it coasts on its
  drive losses and cannot act).
* ``push``: an impulse [N s] on the robot's base at ``at`` (a velocity jump
  J / m on its planar joints).
* ``link_drop``: the two robots cannot communicate for ``duration``.
* ``robot_failure``: the robot stops for good (actuators off, drive locked by
  a large joint damping) and becomes an obstacle for the others; it leaves
  the communication graph and the mission.

A diff-drive robot that tips over (a hard push) fails the same way
(:meth:`FaultInjector.tipped`, a ``tipped_over`` event). Every start and end
is logged as an event.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mrpp_mj.scenario import Fault

if TYPE_CHECKING:
    from mrpp_mj.executor import Executor

#: Joint damping that locks a failed robot's drive: per unit of the robot's mass for the
#: planar joints of a holonomic robot [N s/m per kg], and for wheel hinges [N m s/rad].
LOCK_DAMPING_PER_KG = 20.0
LOCK_DAMPING_WHEEL = 1.0
#: A diff-drive robot whose up axis tilts below this (its z component: cos 60°) has
#: tipped over, and fails.
TIP_UP = 0.5


class FaultInjector:
    """Applies the scenario's faults to a running executor.

    Attributes:
        stalled: (N,) robots whose actuators are currently off (stall or failure).
        alive: (N,) robots that have not failed.
        dropped: (N, N) links currently dropped.
    """

    def __init__(self, ex: Executor, faults: tuple[Fault, ...]) -> None:
        self.ex = ex
        self.pending = sorted(faults, key=lambda f: f.at)
        self.active: list[Fault] = []
        n = ex.team.size
        self.index = {name: i for i, name in enumerate(ex.team.names)}
        self.stalled = np.zeros(n, dtype=bool)
        #: whether some robot's actuators are off (kept in step with ``stalled``)
        self.any_stalled = False
        #: whether every robot is alive / some link is dropped (kept in step)
        self.all_alive = True
        self.any_dropped = False
        self.alive = np.ones(n, dtype=bool)
        self.dropped = np.zeros((n, n), dtype=bool)
        m = ex.model
        tm = ex.team
        self._ctrl: list[np.ndarray] = [np.zeros(0, dtype=int)] * n
        self._dofs: list[np.ndarray] = [np.zeros(0, dtype=int)] * n
        for k, i in enumerate(tm.holonomic.tolist()):
            self._ctrl[i] = tm.h_ctrl[k]
        for k, i in enumerate(tm.diff_drive.tolist()):
            self._ctrl[i] = tm.d_ctrl[k]
        for i, name in enumerate(tm.names):
            # slide and hinge joints (one dof each): the planar drive or the wheels
            dofs = [
                int(m.jnt_dofadr[j])
                for j in range(m.njnt)
                if m.joint(j).name.startswith(f"{name}/")
                and m.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE
            ]
            self._dofs[i] = np.array(dofs, dtype=int)
        self.next_time = self.pending[0].at if self.pending else np.inf

    def update(self, t: float) -> list[Fault]:
        """Start and end faults due at time ``t``; returns the faults that started."""
        started = []
        while self.pending and self.pending[0].at <= t + 1e-12:
            f = self.pending.pop(0)
            self._start(f, t)
            started.append(f)
        for f in [f for f in self.active if f.end <= t + 1e-12]:
            self.active.remove(f)
            self._end(f, t)
        self.any_stalled = bool(self.stalled.any())
        self.all_alive = bool(self.alive.all())
        self.any_dropped = bool(self.dropped.any())
        times = [f.end for f in self.active] + ([self.pending[0].at] if self.pending else [])
        self.next_time = min(times, default=np.inf)
        return started

    def _start(self, f: Fault, t: float) -> None:
        ex = self.ex
        idx = [self.index[r] for r in f.robots]
        details: dict[str, object] = {"fault": f.kind, "robots": list(f.robots)}
        if f.kind == "stall":
            self.stalled[idx[0]] = True
            details["duration"] = f.duration
            self.active.append(f)
        elif f.kind == "push":
            i = idx[0]
            mass = float(ex.model.body_subtreemass[ex.model.body(f"{f.robots[0]}/base").id])
            dv = np.asarray(f.impulse) / mass
            ex.data.qvel[ex.team.vxy[i]] += dv
            details["impulse"] = list(f.impulse)
            details["velocity_change"] = dv.tolist()
        elif f.kind == "link_drop":
            a, b = idx
            self.dropped[a, b] = self.dropped[b, a] = True
            details["duration"] = f.duration
            self.active.append(f)
        elif f.kind == "robot_failure":
            self._fail(idx[0])
        ex.events.log(t, "fault", **details)

    def _fail(self, i: int) -> None:
        """Robot ``i`` stops for good: actuators off, drive locked."""
        ex = self.ex
        self.alive[i] = False
        self.stalled[i] = True
        self.all_alive = False
        self.any_stalled = True
        name = ex.team.names[i]
        if ex.world.scenario.problem.robots[i].model == "holonomic":
            mass = float(ex.model.body_subtreemass[ex.model.body(f"{name}/base").id])
            ex.model.dof_damping[self._dofs[i]] = LOCK_DAMPING_PER_KG * mass
        else:
            ex.model.dof_damping[self._dofs[i]] = LOCK_DAMPING_WHEEL

    def tipped(self, t: float) -> list[str]:
        """Diff-drive robots tipped over since the last call: they fail (see :data:`TIP_UP`).

        A robot on its side or back has no grip: its wheels drive it anywhere (fuzz
        seed 227: pushed at 5.2 m/s, r2 lay on its back and drove away from every new
        reference until the mission gave up). Each is logged as a ``tipped_over`` event.
        """
        tm = self.ex.team
        if not len(tm.diff_drive):
            return []
        q = self.ex.data.qpos[tm.d_qquat[:, None] + np.arange(4)]
        up = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)  # z of the body's z axis
        out = []
        for k in np.flatnonzero((up < TIP_UP) & self.alive[tm.diff_drive]).tolist():
            i = int(tm.diff_drive[k])
            self._fail(i)
            self.ex.events.log(t, "tipped_over", robots=[tm.names[i]], up=round(float(up[k]), 3))
            out.append(tm.names[i])
        return out

    def _end(self, f: Fault, t: float) -> None:
        idx = [self.index[r] for r in f.robots]
        if f.kind == "stall":
            self.stalled[idx[0]] = (not self.alive[idx[0]]) or any(
                g.kind == "stall" and g.robots == f.robots for g in self.active
            )
        elif f.kind == "link_drop":
            a, b = idx
            still = any(
                g.kind == "link_drop" and set(g.robots) == set(f.robots) for g in self.active
            )
            self.dropped[a, b] = self.dropped[b, a] = still
        self.ex.events.log(t, "fault_end", fault=f.kind, robots=list(f.robots))

    def silence(self, ctrl: np.ndarray) -> None:
        """Zero the controls of robots whose actuators are off."""
        for i in np.flatnonzero(self.stalled).tolist():
            ctrl[self._ctrl[i]] = 0.0
