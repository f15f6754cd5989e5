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
With holonomic robots, MuJoCo's collision stage is switched off for the ticks
in which no contact can occur (:mod:`mrpp_mj.gate`); the physics is the same.

Scripting::

    ex = Executor(world, plan)
    ex.on_tick.append(lambda ex: ...)      # after each control tick
    while ex.step():
        ...
    result = ex.finish()
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from controllers.diff_drive import Kanayama, wheel_speeds_fast
from controllers.holonomic import HolonomicPD
from mrpp_mj.decentralised import DistributedLambda2
from mrpp_mj.faults import FaultInjector
from mrpp_mj.gate import ContactGate
from mrpp_mj.metrics import (
    arrival_times,
    decentralised_error,
    min_separation_slack,
    nanmin,
    reconnect_times,
)
from mrpp_mj.monitor import ConnectivityMonitor
from mrpp_mj.records import EventLog
from mrpp_mj.replan import Replan
from mrpp_mj.supervisor import Supervisor
from mrpp_mj.team import Team, yaw_from_quat
from mrpp_mj.world import World
from planner.connectivity import communication_weights, lambda2_series
from planner.plan import Plan

_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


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
        contact_gate: switch MuJoCo's collision stage off for the control ticks in
            which no contact can occur (holonomic teams; :mod:`mrpp_mj.gate`). The
            physics is the same; it only saves time.
    """

    natural_frequency: float = 8.0
    damping_ratio: float = 1.0
    kanayama: Kanayama = field(default_factory=Kanayama)
    goal_tolerance: float = 0.05
    settle_speed: float = 0.05
    monitor: bool = True
    contact_gate: bool = True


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

    def spliced(
        self,
        first: int,
        pos: np.ndarray,
        vel: np.ndarray,
        acc: np.ndarray,
        yaw: np.ndarray,
        yaw_rate: np.ndarray,
        speed: np.ndarray | None = None,
    ) -> Reference:
        """Rows before ``first`` from this table, then the given rows (row ``first`` on).

        A table that ends before ``first`` is held at its last row up to there, as the
        executor holds it: the new rows must start at tick ``first``. The speed along
        the heading is that of ``vel`` unless given (negative: driving backwards).
        """

        def cat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            if first > len(a):  # held at the end until ``first``
                a = np.concatenate([a, np.repeat(a[-1:], first - len(a), axis=0)])
            return np.concatenate([a[:first], b])

        return Reference(
            self.dt,
            cat(self.pos, pos),
            cat(self.vel, vel),
            cat(self.acc, acc),
            cat(self.yaw, yaw),
            cat(self.yaw_rate, yaw_rate),
            cat(self.speed, np.linalg.norm(vel, axis=-1) if speed is None else speed),
        )

    def positions_at(self, ticks: np.ndarray) -> np.ndarray:
        """Reference positions at control ticks (held at the end)."""
        return self.pos[np.minimum(ticks, len(self.pos) - 1)]


def _block_view(arr: np.ndarray, idx: np.ndarray) -> np.ndarray | None:
    """``arr[idx]`` as a view when the (R, C) indices are one contiguous row-major block."""
    flat = idx.ravel()
    if flat.size == 0 or not np.array_equal(flat, np.arange(flat[0], flat[0] + flat.size)):
        return None
    return arr[flat[0] : flat[0] + flat.size].reshape(idx.shape)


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


class Executor(Supervisor):
    """Runs one plan on one compiled world, headless.

    The monitor, its triggers, fault handling and replanning live in
    :class:`mrpp_mj.supervisor.Supervisor`.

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
        # a run's own copy: faults change the joint damping, the gate the option flags
        self.model = copy.copy(world.model)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)  # geom poses for ray casts at t = 0
        self.team = Team.from_world(world)
        sim = sc.simulation
        dt = float(self.model.opt.timestep)
        self.substeps = max(1, round(1.0 / (sim.control_rate * dt)))
        self.control_dt = self.substeps * dt
        self.monitor_every = max(1, round(sim.control_rate / sim.monitor_rate))
        self.max_ticks = math.ceil(sim.max_time / self.control_dt)
        self.ref = Reference.from_plan(plan, self.control_dt)
        self.goals = np.array([r.goal for r in sc.problem.robots])
        self.monitor = ConnectivityMonitor(
            sc.problem.communication, sc.problem.names, sc.monitor.seed
        )
        self.on_replan: list[Callable[[Executor, Replan], None]] = []
        self.replans: list[Replan] = []
        self._setup_control()
        self._setup_contacts()
        self._setup_record()
        self.faults = FaultInjector(self, sc.faults)
        self._setup_triggers()
        self._los = sc.problem.communication.line_of_sight
        rate = sc.monitor.decentralised_rate
        self._dec_period = 1.0 / rate if rate > 0 else 0.0
        self._dec_last = -np.inf
        self._dec: DistributedLambda2 | None = None
        self._dec_rows: list[tuple[float, float, float, np.ndarray]] = []
        self._bad_qacc = self.data.warning[_BADQACC]  # a live view of the warning counter
        self.tick = 0
        self.done = False
        self.reason = ""
        self.wall_time = 0.0
        #: wall time spent in the monitor hook (measurement, triggers, replanning) [s]
        self.monitor_wall_time = 0.0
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
                tm.h_damping,
            )
            self._h_q = np.concatenate([tm.qxy[h], tm.h_qyaw[:, None]], axis=1)
            self._h_v = np.concatenate([tm.vxy[h], tm.h_vyaw[:, None]], axis=1)
            p = np.concatenate([ref.pos[:, h], ref.yaw[:, h, None]], axis=2)
            v = np.concatenate([ref.vel[:, h], ref.yaw_rate[:, h, None]], axis=2)
            a = np.concatenate([ref.acc[:, h], np.zeros(ref.yaw[:, h, None].shape)], axis=2)
            # the law is affine in the state: tabulate its time-varying part once
            self._h_ff = self._h_law.feedforward(p, v, a)  # (K, H, 3)
            # an all-holonomic team has its states and controls in contiguous blocks: the
            # law then reads and writes views of MuJoCo's arrays (no gather, no scatter)
            d = self.data
            qpos = _block_view(d.qpos, self._h_q)
            qvel = _block_view(d.qvel, self._h_v)
            ctrl = _block_view(d.ctrl, tm.h_ctrl)
            self._h_views: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
            if qpos is not None and qvel is not None and ctrl is not None:
                self._h_views = (qpos, qvel, ctrl)
        d = tm.diff_drive
        if len(d):
            self._d_qxy = tm.qxy[d]
            self._d_quat = tm.d_qquat[:, None] + np.arange(4)
            self._d_ref_xy = np.ascontiguousarray(ref.pos[:, d])
            self._d_ref_cs = np.stack([np.cos(ref.yaw[:, d]), np.sin(ref.yaw[:, d])], axis=2)
            self._d_v = ref.speed[:, d]
            self._d_w = ref.yaw_rate[:, d]
            self._d_inv_r = 1.0 / tm.d_wheel_radius
            self._d_half = tm.d_track / 2.0 / tm.d_wheel_radius
            self._d_lim_min = float(tm.d_wheel_limit.min())

    def _setup_contacts(self) -> None:
        m = self.model
        self._owner = np.full(m.ngeom, -1, dtype=int)
        self._owner[self.team.chassis] = np.arange(self.team.size)
        self._static = np.zeros(m.ngeom, dtype=bool)
        self._static[self.world.static_geoms] = True
        self._always_check = len(self.team.diff_drive) > 0
        self._is_chassis = self._owner >= 0
        self._gate = (
            ContactGate.for_world(self.world, self.model, self.team, self.substeps)
            if self.settings.contact_gate
            else None
        )
        #: control ticks left in which contacts cannot occur (the collision stage is off)
        self._gate_ticks = 0
        self._gate_flags = int(self.model.opt.disableflags)
        #: control ticks run with the collision stage off
        self.gated_ticks = 0

    def _setup_record(self) -> None:
        tm = self.team
        # one gather per tick: x, y of every robot, yaw of holonomic ones, quaternions of others
        parts = [tm.qxy.ravel(), tm.h_qyaw, (tm.d_qquat[:, None] + np.arange(4)).ravel()]
        self._rec_idx = np.concatenate(parts).astype(int)
        cap = min(self.max_ticks + 1, len(self.ref) + int(10.0 / self.control_dt))
        self._rec_t = np.zeros(cap)
        self._rec_q = np.zeros((cap, len(self._rec_idx)))
        self._mon_t: list[float] = []
        self._mon_l2: list[float] = []
        self._nref = len(self.ref)
        self._has_h = len(tm.holonomic) > 0
        self._has_d = len(tm.diff_drive) > 0
        self._h_ctrl = tm.h_ctrl

    def _grow(self) -> None:
        self._rec_t = np.concatenate([self._rec_t, np.zeros_like(self._rec_t)])
        self._rec_q = np.concatenate([self._rec_q, np.zeros_like(self._rec_q)])

    def _decode(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Recorded gathers (T, R) → positions (T, N, 2) and headings (T, N)."""
        tm = self.team
        n, h = tm.size, len(tm.holonomic)
        pos = q[:, : 2 * n].reshape(-1, n, 2)
        yaw = np.zeros((len(q), n))
        yaw[:, tm.holonomic] = q[:, 2 * n : 2 * n + h]
        quats = q[:, 2 * n + h :].reshape(len(q), len(tm.diff_drive), 4)  # also with no tick
        yaw[:, tm.diff_drive] = yaw_from_quat(quats)
        return pos, yaw

    # -- running -----------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    def step(self) -> bool:
        """One control tick (record, monitor, control, physics); False once the run is over."""
        t0 = time.perf_counter()
        more = self._tick()
        self.wall_time += time.perf_counter() - t0
        return more

    def _tick(self) -> bool:
        if self.done:
            return False
        d, k = self.data, self.tick
        if k >= len(self._rec_t):
            self._grow()
        if d.time >= self.faults.next_time - 1e-9:
            self._faults(float(d.time))
        self._rec_t[k] = d.time
        self._rec_q[k] = d.qpos[self._rec_idx]  # positions and headings, decoded in finish()
        kk = k if k < self._nref else self._nref - 1
        if k % self.monitor_every == 0:
            t_m = time.perf_counter()
            self._monitor(d.qpos[self.team.qxy], kk)
            self.monitor_wall_time += time.perf_counter() - t_m
            kk = k if k < self._nref else self._nref - 1  # a replan may have extended it
        if self._has_h:
            views = self._h_views
            if views is not None:
                self._h_law.feedback(views[0], views[1], self._h_ff[kk], out=views[2])
            else:
                d.ctrl[self._h_ctrl] = self._h_law.feedback(
                    d.qpos[self._h_q], d.qvel[self._h_v], self._h_ff[kk]
                )
        if self._has_d:
            self._diff_drive_control(kk)
        if self.faults.any_stalled:
            self.faults.silence(d.ctrl)
        if self._gate is not None:
            self._gate_control()
        mujoco.mj_step(self.model, d, nstep=self.substeps)
        if self._always_check or d.ncon:
            self._check_contacts()
        self.tick = k + 1
        if self.tick >= self.max_ticks and not self.done:
            self._end("timeout")
        for f in self.on_tick:
            f(self)
        return not self.done

    def _gate_control(self) -> None:
        if self._gate_ticks <= 0:
            assert self._gate is not None
            d, tm = self.data, self.team
            self._gate_ticks = self._gate.safe_ticks(d.qpos[tm.qxy], d.qvel[tm.vxy])
            off = self._gate_flags | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
            self.model.opt.disableflags = off if self._gate_ticks > 0 else self._gate_flags
        if self._gate_ticks > 0:
            self._gate_ticks -= 1
            self.gated_ticks += 1

    def recheck_contacts(self) -> None:
        """Let the contact gate check again before the next physics step.

        Call it after moving a robot from outside the executor (writing ``qpos`` or
        ``qvel``, e.g. from an ``on_tick`` callback): the gate's window assumed the
        robots move only under their drives.
        """
        self._gate_ticks = 0

    def _diff_drive_control(self, kk: int) -> None:
        d, tm = self.data, self.team
        q = d.qpos[self._d_quat]
        # heading vector of the chassis x axis from its quaternion (no arctan2 / cos / sin)
        w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        cs = np.empty((len(q), 2))
        cs[:, 0] = 1.0 - 2.0 * (y * y + z * z)
        cs[:, 1] = 2.0 * (x * y + w * z)
        cs /= np.sqrt(cs[:, 0] ** 2 + cs[:, 1] ** 2)[:, None]
        v, om = self.settings.kanayama.command_cs(
            d.qpos[self._d_qxy],
            cs,
            self._d_ref_xy[kk],
            self._d_ref_cs[kk],
            self._d_v[kk],
            self._d_w[kk],
        )
        d.ctrl[tm.d_ctrl] = wheel_speeds_fast(
            v, om, self._d_half, self._d_inv_r, tm.d_wheel_limit, self._d_lim_min
        )

    def _check_contacts(self) -> None:
        d = self.data
        n = d.ncon
        current: set[tuple[int, int]] = set()
        if n:
            g = d.contact.geom[:n]
            if not self._is_chassis[g].any() and not self._contacts:
                return  # wheels and casters on the floor only: the common case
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
        t0 = time.perf_counter()
        tick = self._tick
        try:
            while tick():
                pass
        except KeyboardInterrupt:
            self._end("interrupted")
        finally:
            self.wall_time += time.perf_counter() - t0
        return self.finish()

    def interrupt(self) -> None:
        """End the run early (e.g. from a callback); it is reported as interrupted."""
        self._end("interrupted")

    # -- results -------------------------------------------------------------
    def finish(self) -> RunResult:
        """Summary and arrays of the run so far (valid also for a failed or cut-short run)."""
        n = self.tick
        t = self._rec_t[:n]
        pos, yaw = self._decode(self._rec_q[:n])
        ref = self.ref.positions_at(np.arange(n))
        names = self.team.names
        alive = self.faults.alive
        err = np.linalg.norm(pos - ref, axis=-1) if n else np.zeros((0, len(names)))
        tol = self.settings.goal_tolerance
        arrivals = arrival_times(t, pos, self.goals, tol)
        arrived = np.isfinite(arrivals) | ~alive
        slack = min_separation_slack(
            pos, self.team.radius, self.world.scenario.problem.settings.clearance
        )
        mon_t = np.array(self._mon_t)
        lam_true = self._true_lambda2(t, pos, mon_t)
        lam = np.array(self._mon_l2) if self.settings.monitor else lam_true
        period = self.monitor_every * self.control_dt
        with np.errstate(invalid="ignore"):
            disconnected = lam_true <= self.monitor.connected_above  # NaN (one robot): False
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
                "arrival_time": float(arrivals[i]) if np.isfinite(arrivals[i]) else None,
                "planned_arrival_time": self.plan.robots[i].arrival_time,
                "max_tracking_error": float(err[:, i].max()) if n else 0.0,
                "final_error": float(np.linalg.norm(pos[-1, i] - self.goals[i])) if n else None,
                "failed": not bool(alive[i]),
            }
            for i, nm in enumerate(names)
        }
        done_at = arrivals[alive]
        # tracking error of the healthy motion: while a fault acts on a robot, or a replan
        # brings it back, its error says nothing about the controller
        summary = {
            "success": success,
            "reason": reason,
            "collisions": self.collisions,
            "makespan": float(done_at.max()) if arrived.all() and n and len(done_at) else None,
            "planned_makespan": self.plan.makespan,
            "final_planned_makespan": (
                self.replans[-1].start_time + self.replans[-1].plan.makespan
                if self.replans
                else self.plan.makespan
            ),
            "min_lambda2": nanmin(lam),
            "min_lambda2_true": nanmin(lam_true),
            "time_disconnected": float(disconnected.sum() * period),
            "reconnect_times": reconnect_times(mon_t, disconnected, self._fault_starts()),
            "min_separation_slack": slack,
            "max_tracking_error": float(err.max()) if err.size else 0.0,
            "replans": len(self.replans),
            "failed_robots": [names[i] for i in np.flatnonzero(~alive)],
            "faults": len(self.world.scenario.faults),
            "monitor": self.settings.monitor,
            "real_time_factor": sim_time / self.wall_time if self.wall_time > 0 else None,
            "wall_time": self.wall_time,
            "simulated_time": sim_time,
            "robots": per_robot,
            "models": sorted({r.model for r in self.world.scenario.problem.robots}),
            "control_rate": 1.0 / self.control_dt,
            "goal_tolerance": tol,
        }
        dec = self._dec_rows
        dec_t = np.array([r[0] for r in dec])
        dec_exact = np.array([r[1] for r in dec])
        dec_age = np.array([r[2] for r in dec])
        dec_est = np.array([r[3] for r in dec]).reshape(len(dec), len(names))
        summary["decentralised"] = decentralised_error(dec_exact, dec_age, dec_est)
        arrays = {
            "t": t,
            "pos": pos,
            "yaw": yaw,
            "ref": ref,
            "names": np.array(names),
            "monitor_t": mon_t,
            "lambda2": lam,
            "lambda2_true": lam_true,
            "decentralised_t": dec_t,
            "lambda2_decentralised": dec_est,
            "lambda2_at_decentralised": dec_exact,
        }
        return RunResult(success, reason, summary, arrays)

    def _fault_starts(self) -> list[float]:
        return [f.at for f in self.world.scenario.faults if f.at <= self.time]

    def _true_lambda2(self, t: np.ndarray, pos: np.ndarray, mon_t: np.ndarray) -> np.ndarray:
        """λ₂ of the surviving team from the recorded positions at the monitor samples.

        True ranges (no noise, no random dropout), minus the links a ``link_drop``
        fault had cut at that time. Line-of-sight blocking is not included.
        """
        if len(mon_t) == 0 or len(t) == 0:
            return np.zeros(0)
        idx = np.clip(np.searchsorted(t, mon_t - 1e-9), 0, len(t) - 1)
        comm = self.world.scenario.problem.communication
        w = communication_weights(pos[idx], comm)
        index = {nm: i for i, nm in enumerate(self.team.names)}
        for f in self.world.scenario.faults:
            if f.kind == "link_drop":
                a, b = index[f.robots[0]], index[f.robots[1]]
                sel = (mon_t >= f.at - 1e-9) & (mon_t < f.end - 1e-9)
                w[sel, a, b] = w[sel, b, a] = 0.0
        out = np.full(len(mon_t), np.nan)  # undefined for a team of fewer than two
        # alive mask per sample (robots fail at known times)
        marks = [(-np.inf, np.ones(self.team.size, dtype=bool)), *self._fault_times]
        for j, (start, alive) in enumerate(marks):
            end = marks[j + 1][0] if j + 1 < len(marks) else np.inf
            sel = (mon_t >= start - 1e-9) & (mon_t < end - 1e-9)
            keep = np.flatnonzero(alive)
            if sel.any() and len(keep) >= 2:
                out[sel] = lambda2_series(w[sel][:, keep][:, :, keep])
        return out
