"""Headless execution of a timed plan in MuJoCo.

Physics runs at ``simulation.timestep``, the controllers at
``simulation.control_rate`` (zero-order hold in between) and the monitor hook
at ``simulation.monitor_rate``. The run ends when every robot is settled at
its goal after the planned makespan, or at ``simulation.max_time``.

A control tick is vectorised over the team: the reference (Ruckig plan) is
tabulated once on the control grid, and each tick is a few numpy gathers, the
control law and one scatter into ``data.ctrl``. Contacts are checked after
every control tick (every ``substeps`` physics steps): any contact between a
robot chassis and an obstacle, a wall or another robot is a collision event.

Scripting::

    ex = Executor(world, plan)
    ex.on_tick.append(lambda ex: ...)      # after each control tick
    while ex.step():
        ...
    result = ex.finish()
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from controllers.diff_drive import Kanayama, wheel_speeds
from controllers.holonomic import HolonomicPD
from mrpp_mj.monitor import ConnectivityMonitor
from mrpp_mj.records import EventLog
from mrpp_mj.team import Team
from mrpp_mj.world import World
from planner.plan import Plan


@dataclass(frozen=True)
class ExecutorSettings:
    """Tracking and termination settings.

    Attributes:
        natural_frequency: ω_n of the holonomic PD loop [rad/s].
        damping_ratio: ζ of the holonomic PD loop.
        kanayama: gains of the differential-drive tracking law.
        goal_tolerance: a robot has arrived once it stays within this distance
            of its goal [m].
        settle_speed: ... and below this speed [m/s] (for ending the run).
        monitor: run the connectivity monitor hook.
    """

    natural_frequency: float = 8.0
    damping_ratio: float = 1.0
    kanayama: Kanayama = field(default_factory=Kanayama)
    goal_tolerance: float = 0.05
    settle_speed: float = 0.05
    monitor: bool = True


@dataclass
class Reference:
    """The plan tabulated on the control grid (row k at time k * dt).

    Attributes:
        dt: control period [s].
        pos, vel, acc: (K, N, 2) reference position, velocity, acceleration.
        yaw, yaw_rate: (K, N) reference heading and its rate.
        speed: (K, N) reference speed along the heading.
    """

    dt: float
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    speed: np.ndarray

    @staticmethod
    def from_plan(plan: Plan, dt: float) -> Reference:
        """Tabulate ``plan`` from 0 to one step past its makespan."""
        k = math.ceil(plan.makespan / dt) + 2
        t = np.arange(k) * dt
        motions = [r.motion for r in plan.robots]
        pos = np.stack([m.position(t) for m in motions], axis=1)
        vel = np.stack([m.velocity(t) for m in motions], axis=1)
        acc = np.stack([m.acceleration(t) for m in motions], axis=1)
        yaw = np.stack([m.yaw(t) for m in motions], axis=1)
        rate = np.stack([m.yaw_rate(t) for m in motions], axis=1)
        speed = np.linalg.norm(vel, axis=-1)
        return Reference(dt, pos, vel, acc, yaw, rate, speed)

    def __len__(self) -> int:
        return len(self.pos)

    def positions_at(self, ticks: np.ndarray) -> np.ndarray:
        """Reference positions at control ticks (held at the end)."""
        return self.pos[np.minimum(ticks, len(self.pos) - 1)]


@dataclass
class RunResult:
    """What a run produced (the run directory is written from this).

    Attributes:
        success: every robot at its goal, no collision, not timed out/interrupted.
        reason: why it failed ("" on success).
        summary: the ``summary.json`` document.
        arrays: the ``trajectory.npz`` arrays.
    """

    success: bool
    reason: str
    summary: dict[str, Any]
    arrays: dict[str, np.ndarray]


class Executor:
    """Runs one plan on one compiled world, headless.

    Attributes:
        on_tick: callables ``f(executor)`` run after every control tick.
        on_monitor: callables ``f(executor, lambda2)`` run after every monitor sample.
    """

    def __init__(
        self,
        world: World,
        plan: Plan,
        settings: ExecutorSettings | None = None,
        events: EventLog | None = None,
    ) -> None:
        self.world = world
        self.plan = plan
        self.settings = settings or ExecutorSettings()
        self.events = events or EventLog(None)
        self.on_tick: list[Callable[[Executor], None]] = []
        self.on_monitor: list[Callable[[Executor, float], None]] = []
        sc = world.scenario
        if tuple(r.name for r in plan.robots) != sc.problem.names:
            raise ValueError("the plan's robots do not match the world's")
        self.model = world.model
        self.data = mujoco.MjData(self.model)
        self.team = Team.from_world(world)
        sim = sc.simulation
        dt = float(self.model.opt.timestep)
        self.substeps = max(1, round(1.0 / (sim.control_rate * dt)))
        self.control_dt = self.substeps * dt
        self.monitor_every = max(1, round(sim.control_rate / sim.monitor_rate))
        self.max_ticks = math.ceil(sim.max_time / self.control_dt)
        self.ref = Reference.from_plan(plan, self.control_dt)
        self.goals = np.array([r.goal for r in sc.problem.robots])
        self.monitor = ConnectivityMonitor(sc.problem.communication, sc.problem.names)
        self._setup_control()
        self._setup_contacts()
        self._setup_record()
        self.tick = 0
        self.done = False
        self.reason = ""
        self.wall_time = 0.0
        self._contacts: set[tuple[int, int]] = set()
        self.collisions = 0

    # -- setup -------------------------------------------------------------
    def _setup_control(self) -> None:
        tm, s, ref = self.team, self.settings, self.ref
        h = tm.holonomic
        if len(h):
            # x, y and yaw, the yaw with the yaw inertia as its "mass"
            self._h_law = HolonomicPD(
                np.stack([tm.h_mass, tm.h_mass, tm.h_inertia], axis=1),
                tm.h_max_force,
                s.natural_frequency,
                s.damping_ratio,
            )
            self._h_q = np.concatenate([tm.qxy[h], tm.h_qyaw[:, None]], axis=1)
            self._h_v = np.concatenate([tm.vxy[h], tm.h_vyaw[:, None]], axis=1)
            p = np.concatenate([ref.pos[:, h], ref.yaw[:, h, None]], axis=2)
            v = np.concatenate([ref.vel[:, h], ref.yaw_rate[:, h, None]], axis=2)
            a = np.concatenate([ref.acc[:, h], np.zeros(ref.yaw[:, h, None].shape)], axis=2)
            # the law is affine in the state: tabulate its time-varying part once
            self._h_ff = self._h_law.feedforward(p, v, a)  # (K, H, 3)
        d = tm.diff_drive
        if len(d):
            self._d_qxy = tm.qxy[d]
            self._d_quat = tm.d_qquat[:, None] + np.arange(4)
            self._d_ref = np.concatenate([ref.pos[:, d], ref.yaw[:, d, None]], axis=2)
            self._d_v = ref.speed[:, d]
            self._d_w = ref.yaw_rate[:, d]

    def _setup_contacts(self) -> None:
        m = self.model
        self._owner = np.full(m.ngeom, -1, dtype=int)
        self._owner[self.team.chassis] = np.arange(self.team.size)
        self._static = np.zeros(m.ngeom, dtype=bool)
        self._static[self.world.static_geoms] = True
        self._always_check = len(self.team.diff_drive) > 0

    def _setup_record(self) -> None:
        n = self.team.size
        cap = min(self.max_ticks + 1, len(self.ref) + int(10.0 / self.control_dt))
        self._rec_t = np.zeros(cap)
        self._rec_pos = np.zeros((cap, n, 2))
        self._rec_yaw = np.zeros((cap, n))
        self._mon_t: list[float] = []
        self._mon_l2: list[float] = []

    def _grow(self) -> None:
        def g(a: np.ndarray) -> np.ndarray:
            return np.concatenate([a, np.zeros_like(a)])

        self._rec_t, self._rec_pos, self._rec_yaw = (
            g(self._rec_t),
            g(self._rec_pos),
            g(self._rec_yaw),
        )

    # -- running -----------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    def step(self) -> bool:
        """One control tick (record, monitor, control, physics); False once the run is over."""
        if self.done:
            return False
        t0 = time.perf_counter()
        d, tm, k = self.data, self.team, self.tick
        if k >= len(self._rec_t):
            self._grow()
        pos = d.qpos[tm.qxy]
        self._rec_t[k] = d.time
        self._rec_pos[k] = pos
        self._rec_yaw[k] = tm.yaws(d)
        kk = min(k, len(self.ref) - 1)
        if k % self.monitor_every == 0:
            self._monitor(pos, kk)
        if len(tm.holonomic):
            u = self._h_law.feedback(d.qpos[self._h_q], d.qvel[self._h_v], self._h_ff[kk])
            d.ctrl[tm.h_ctrl] = u
        if len(tm.diff_drive):
            self._diff_drive_control(kk)
        mujoco.mj_step(self.model, d, nstep=self.substeps)
        if self._always_check or d.ncon:
            self._check_contacts()
        self.tick = k + 1
        if self.tick >= self.max_ticks and not self.done:
            self._end("timeout")
        for f in self.on_tick:
            f(self)
        self.wall_time += time.perf_counter() - t0
        return not self.done

    def _diff_drive_control(self, kk: int) -> None:
        d, tm = self.data, self.team
        q = d.qpos[self._d_quat]
        pose = np.empty((len(tm.diff_drive), 3))
        pose[:, :2] = d.qpos[self._d_qxy]
        pose[:, 2] = np.arctan2(
            2 * (q[:, 0] * q[:, 3] + q[:, 1] * q[:, 2]), 1 - 2 * (q[:, 2] ** 2 + q[:, 3] ** 2)
        )
        v, w = self.settings.kanayama.command(pose, self._d_ref[kk], self._d_v[kk], self._d_w[kk])
        d.ctrl[tm.d_ctrl] = wheel_speeds(v, w, tm.d_track, tm.d_wheel_radius, tm.d_wheel_limit)

    def _monitor(self, pos: np.ndarray, kk: int) -> None:
        t = float(self.data.time)
        if self.settings.monitor:
            lam = self.monitor.sample(t, pos)
            self._mon_t.append(t)
            self._mon_l2.append(lam)
            change = self.monitor.transition()
            if change:
                self.events.log(t, change, lambda2=lam, components=self.monitor.last_components)
            for f in self.on_monitor:
                f(self, lam)
        if kk >= len(self.ref) - 2:  # at or past the planned makespan
            vel = self.data.qvel[self.team.vxy]
            far = np.linalg.norm(pos - self.goals, axis=1) > self.settings.goal_tolerance
            fast = np.linalg.norm(vel, axis=1) > self.settings.settle_speed
            if not (far.any() or fast.any()):
                self._end("")

    def _check_contacts(self) -> None:
        d = self.data
        n = d.ncon
        current: set[tuple[int, int]] = set()
        if n:
            g = d.contact.geom[:n]
            o1, o2 = self._owner[g[:, 0]], self._owner[g[:, 1]]
            s1, s2 = self._static[g[:, 0]], self._static[g[:, 1]]
            hit = ((o1 >= 0) & (s2 | (o2 >= 0))) | ((o2 >= 0) & s1)
            for i in np.flatnonzero(hit).tolist():
                a, b = int(g[i, 0]), int(g[i, 1])
                current.add((min(a, b), max(a, b)))
        for a, b in current - self._contacts:
            self.collisions += 1
            m = self.model
            na, nb = m.geom(a).name, m.geom(b).name
            self.events.log(
                float(d.time), "collision", geoms=[na, nb], robots=self._robots_of(a, b)
            )
        self._contacts = current

    def _robots_of(self, a: int, b: int) -> list[str]:
        return [self.team.names[o] for o in (self._owner[a], self._owner[b]) if o >= 0]

    def _end(self, reason: str) -> None:
        self.done = True
        self.reason = reason

    def run(self) -> RunResult:
        """Step to the end; a Ctrl-C ends the run as ``interrupted`` (records stay valid)."""
        try:
            while self.step():
                pass
        except KeyboardInterrupt:
            self._end("interrupted")
        return self.finish()

    def interrupt(self) -> None:
        """End the run early (e.g. from a callback); it is reported as interrupted."""
        self._end("interrupted")

    # -- results -------------------------------------------------------------
    def finish(self) -> RunResult:
        """Summary and arrays of the run so far (valid also for a failed or cut-short run)."""
        n = self.tick
        t = self._rec_t[:n]
        pos = self._rec_pos[:n]
        yaw = self._rec_yaw[:n]
        ref = self.ref.positions_at(np.arange(n))
        names = self.team.names
        err = np.linalg.norm(pos - ref, axis=-1) if n else np.zeros((0, len(names)))
        tol = self.settings.goal_tolerance
        arrivals = _arrival_times(t, pos, self.goals, tol)
        arrived = np.isfinite(arrivals)
        slack = _min_separation_slack(
            pos, self.team.radius, self.world.scenario.problem.settings.clearance
        )
        lam = np.array(self._mon_l2)
        mon_t = np.array(self._mon_t)
        period = self.monitor_every * self.control_dt
        if self.reason == "" and self.done and self.collisions:
            self.reason = "collision"
        reason = self.reason if self.done else "interrupted"
        if reason == "timeout":
            missing = [names[i] for i in np.flatnonzero(~arrived)]
            reason = (
                f"timeout: {', '.join(missing) or 'the team'} not settled at the goal after "
                f"max_time {self.world.scenario.simulation.max_time:g} s"
            )
        if self.collisions and reason in ("", "collision"):
            reason = f"collision: {self.collisions} contact(s) with robots, obstacles or walls"
        success = reason == "" and bool(arrived.all())
        if not success and reason == "":
            reason = "not every robot reached its goal"
        sim_time = float(self.data.time)
        per_robot = {
            nm: {
                "arrival_time": float(arrivals[i]) if arrived[i] else None,
                "planned_arrival_time": self.plan.robots[i].arrival_time,
                "max_tracking_error": float(err[:, i].max()) if n else 0.0,
                "final_error": float(np.linalg.norm(pos[-1, i] - self.goals[i])) if n else None,
            }
            for i, nm in enumerate(names)
        }
        summary = {
            "success": success,
            "reason": reason,
            "collisions": self.collisions,
            "makespan": float(arrivals.max()) if arrived.all() and n else None,
            "planned_makespan": self.plan.makespan,
            "min_lambda2": float(lam.min()) if len(lam) else None,
            "time_disconnected": float(np.sum(lam <= self.monitor.connected_above) * period),
            "min_separation_slack": slack,
            "max_tracking_error": float(err.max()) if err.size else 0.0,
            "replans": 0,
            "real_time_factor": sim_time / self.wall_time if self.wall_time > 0 else None,
            "wall_time": self.wall_time,
            "simulated_time": sim_time,
            "robots": per_robot,
            "models": sorted({r.model for r in self.world.scenario.problem.robots}),
            "control_rate": 1.0 / self.control_dt,
            "goal_tolerance": tol,
        }
        arrays = {
            "t": t,
            "pos": pos,
            "yaw": yaw,
            "ref": ref,
            "names": np.array(names),
            "monitor_t": mon_t,
            "lambda2": lam,
        }
        return RunResult(success, reason, summary, arrays)


def _arrival_times(t: np.ndarray, pos: np.ndarray, goals: np.ndarray, tol: float) -> np.ndarray:
    """(N,) first time after which each robot stays within ``tol`` of its goal (inf: never)."""
    if len(t) == 0:
        return np.full(len(goals), np.inf)
    out = np.linalg.norm(pos - goals[None], axis=-1) > tol  # (T, N)
    last_out = np.where(out.any(axis=0), len(t) - 1 - np.argmax(out[::-1], axis=0), -1)
    res = np.full(len(goals), np.inf)
    ok = last_out < len(t) - 1
    res[ok] = t[last_out[ok] + 1]
    return res


def _min_separation_slack(pos: np.ndarray, radius: np.ndarray, clearance: float) -> float | None:
    """Minimum over time and pairs of centre distance − (r_i + r_j + clearance) [m]."""
    n = pos.shape[1] if pos.ndim == 3 else 0
    if n < 2 or len(pos) == 0:
        return None
    iu, ju = np.triu_indices(n, 1)
    need = radius[iu] + radius[ju] + clearance
    best = np.inf
    for c in range(0, len(pos), 2000):
        p = pos[c : c + 2000]
        dist = np.linalg.norm(p[:, iu] - p[:, ju], axis=-1)
        best = min(best, float((dist - need).min()))
    return best
