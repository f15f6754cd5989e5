"""The executor's supervision: faults, the online monitor, triggers and replanning.

:class:`Supervisor` is a mixin of :class:`mrpp_mj.executor.Executor`; it owns the
decisions taken at the monitor rate (measure λ₂, evaluate the triggers, replan)
and leaves stepping, control and recording to the executor.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from mrpp_mj.decentralised import DistributedLambda2
from mrpp_mj.monitor import CONNECTED_ABOVE, ReferenceBands
from mrpp_mj.replan import (
    CONTACT_MARGIN,
    Replan,
    WaitForStall,
    hold_rows,
    replan_from_state,
    splice_rows,
)
from planner.connectivity import communication_weights, connected_stack, lambda2_series
from planner.errors import MrppError, Unreachable

if TYPE_CHECKING:
    from mrpp_mj.executor import Executor, ExecutorSettings, Reference
    from mrpp_mj.faults import FaultInjector
    from mrpp_mj.monitor import ConnectivityMonitor
    from mrpp_mj.records import EventLog
    from mrpp_mj.team import Team
    from mrpp_mj.world import World
    from planner.plan import Plan

#: The no-progress and predicted-disconnection triggers are evaluated this often [s].
SLOW_TRIGGER_PERIOD = 1.0
#: A robot within this distance of its reference is on track [m].
ON_TRACK = 0.1
#: A live robot whose actuators are off (stalled) and that moves faster than this is
#: coasting [m/s]: where it stops is up to its drive losses, not to a brake, so a replan
#: waits until it is at rest, the others braked and holding, for at most COAST_WAIT [s].
COAST_SPEED = 0.02
COAST_WAIT = 10.0
#: Step of the predicted-separation trigger over the monitor's horizon [s].
CONFLICT_DT = 0.1
#: A robot faster than this times its speed limit (pushed) makes a replan brake urgently,
#: and the replan waits, as for a coasting robot, until that robot is at rest: where a
#: pushed robot stops is up to its drive too (fuzz seed 391: a diff-drive robot pushed at
#: 4.4 m/s stopped 1.1 m beyond its brake's stop point, where the replan began).
OVERSPEED = 1.2


class Supervisor:
    """Monitor, triggers, faults and replanning (mixed into the executor)."""

    # set by _setup_triggers
    _lambda2_trigger: float
    _off_goal_since: float | None  # since when a robot rests off its goal, its plan over
    _bands: ReferenceBands | None
    _quiet_adj: np.ndarray | None
    _quiet_key: bytes
    _quiet_track2: float
    _dev: np.ndarray
    _sep: np.ndarray
    _clear: np.ndarray  # (N, N) the clearances of the plan executed [m]
    _sticky: set[str]  # separation conditions of its relaxed pairs
    _sep2_approach: np.ndarray  # _sep2 without the pairs close at a replan's stop points
    _approach_end: float  # ... until then (the replan's start)

    if TYPE_CHECKING:  # provided by the executor
        world: World
        plan: Plan
        settings: ExecutorSettings
        events: EventLog
        model: mujoco.MjModel
        data: mujoco.MjData
        team: Team
        ref: Reference
        monitor: ConnectivityMonitor
        faults: FaultInjector
        goals: np.ndarray
        control_dt: float
        monitor_every: int
        tick: int
        replans: list[Replan]
        on_monitor: list[Callable[[Any, float], None]]
        on_replan: list[Callable[[Any, Replan], None]]
        _mon_t: list[float]
        _mon_l2: list[float]
        _nref: int
        _los: bool
        _bad_qacc: Any
        _dec_period: float
        _dec_last: float
        _dec: DistributedLambda2 | None
        _dec_rows: list[tuple[float, float, float, np.ndarray]]

        def _end(self, reason: str) -> None: ...
        def recheck_contacts(self) -> None: ...  # noqa: D102
        def _setup_control(self) -> None: ...

    def _as_executor(self) -> Executor:
        """This object as the executor it is mixed into (for the replanning helpers)."""
        from mrpp_mj.executor import Executor

        assert isinstance(self, Executor)
        return self

    def _faults(self, t: float) -> None:
        self.recheck_contacts()  # a push changes a velocity
        was = self.faults.stalled.copy() if self.faults.any_stalled else None
        for f in self.faults.update(t):
            if f.kind == "robot_failure":
                self._failed(f.robots[0], f"robot_failure of {f.robots[0]}")
            self._fault_times.append((t, self.faults.alive.copy()))
        if was is not None and self.settings.monitor:
            self._stall_over(t, was & ~self.faults.stalled & self.faults.alive)

    def _stall_over(self, t: float, ended: np.ndarray) -> None:
        """Robots whose stall just ended, kept short of their goals by the plan: replan.

        A replan during a stall keeps the stalled robot where it stopped; before, only
        the settle trigger sent it on, once the plan had ended (fuzz seed 495: r3 waited
        11 s after its stall ended). The replan comes when ``min_replan_interval`` allows.
        """
        if not ended.any():
            return
        end = self.ref.pos[-1]
        short = np.linalg.norm(end - self.goals, axis=1) > self.settings.goal_tolerance
        for i in np.flatnonzero(ended & short).tolist():
            name = self.team.names[i]
            gap = float(np.linalg.norm(end[i] - self.goals[i]))
            why = f"{name}'s stall is over, its plan {gap:.3f} m short of its goal"
            self._pending_triggers[f"stall_over:{name}"] = why
            self.events.log(t, "trigger", reason=why, lambda2=self.monitor.lambda2)

    def _failed(self, name: str, why: str) -> None:
        """A robot failed (a fault, or it tipped over): replan at once (see ``_replan_if_due``)."""
        self._pending_triggers[f"failure:{name}"] = why
        self._troubled.add(name)

    def _monitor(self, pos: np.ndarray, kk: int) -> None:
        t = float(self.data.time)
        for name in self.faults.tipped(t):
            self._failed(name, f"{name} tipped over")
            self._fault_times.append((t, self.faults.alive.copy()))
        alive = self.faults.alive
        if self._bad_qacc.number:
            self.events.log(t, "simulation_unstable", warning="mjWARN_BADQACC")
            self._end(f"simulation unstable at t = {t:.3f} s (MuJoCo reset the state: bad qacc)")
            return
        on = self.settings.monitor
        if on and self._monitor_quiet(t, pos, kk):
            pass
        elif on:
            blocked = self._blocked(pos) if self._may_block else None
            lam = self.monitor.sample(t, pos, None if self.faults.all_alive else alive, blocked)
            self._mon_t.append(t)
            self._mon_l2.append(lam)
            change = self.monitor.transition()
            if change:
                self.events.log(t, change, lambda2=lam, components=self.monitor.last_components)
            if self._dec_period and t - self._dec_last >= self._dec_period - 1e-9:
                self._decentralised(t, alive)
            self._triggers(t, pos, kk, lam)
            for f in self.on_monitor:
                f(self, lam)
        else:
            self._mon_t.append(t)
        if kk >= self._nref - 2:  # at or past the planned makespan
            vel = self.data.qvel[self.team.vxy]
            off = np.linalg.norm(pos - self.goals, axis=1)
            far = off > self.settings.goal_tolerance
            fast = np.linalg.norm(vel, axis=1) > self.settings.settle_speed
            if not ((far & alive).any() or (fast & alive).any()):
                self._end("")
            elif on and not (fast & alive).any():
                self._settle_trigger(t, off, far & alive)
            else:
                self._off_goal_since = None

    def _settle_trigger(self, t: float, off: np.ndarray, far: np.ndarray) -> None:
        """A robot at rest off its goal after the plan has ended: after ``stall_time``, replan.

        Within 0.1 m of its reference (the goal) it counts as on track, so no other trigger
        fires, and a diff-drive robot left beside its goal (by a push) cannot move sideways:
        the run would time out. The replan brings it the rest of the way.
        """
        mon = self.world.scenario.monitor
        if self._off_goal_since is None:
            self._off_goal_since = t
            return
        if t - self._off_goal_since < mon.stall_time - 1e-9:
            return
        self._off_goal_since = None
        names = [n for n, f in zip(self.team.names, far, strict=True) if f]
        for i in np.flatnonzero(far).tolist():
            why = f"{self.team.names[i]} stopped {off[i]:.3f} m from its goal after its plan"
            self._pending_triggers[f"settle:{self.team.names[i]}"] = why
            self.events.log(t, "trigger", reason=why, lambda2=self.monitor.lambda2)
        self._troubled |= set(names)
        self._replan_if_due(t, self.monitor.lambda2)

    def _monitor_quiet(self, t: float, pos: np.ndarray, kk: int) -> bool:
        """The common monitor sample in one pass; False when the full path is needed.

        Applies when nothing can change: binary weights from exact ranges, the whole team
        alive, no blocked link, no trigger active or pending, the same communication graph
        as at the last sample (so the same λ₂, no transition), every robot on track, no
        separation problem and λ₂ above its threshold (or no λ₂ trigger: a plan without
        connectivity). It computes no pairwise distance: the reference row's margin
        (:class:`ReferenceBands`) bounds them. The result is the one the full path would
        give (``monitor.last_d2`` keeps the last full sample's).
        """
        mon = self.monitor
        faults = self.faults
        if not (
            mon._fast
            and faults.all_alive
            and not self._los
            and not faults.any_dropped
            and not self._active
            and not self._pending_triggers
            and mon._last_adj is not None
            and (mon.lambda2 > self._lambda2_trigger or not self._kept_connected)
        ):
            return False
        # every robot within e (max-norm) of its reference row: distances are within
        # 2·√2·e of the reference ones, which stay inside their bands by the row's margin
        bands = self._bands
        if bands is None or bands.pos is not self.ref.pos:
            bands = self._bands = ReferenceBands(self.ref.pos, mon.comm.range, self._sep)
            self._quiet_adj = None
        margin2, key = bands.row(kk, self.monitor_every)
        dev = np.subtract(pos, self.ref.pos[kk], out=self._dev)
        e = float(np.abs(dev, out=dev).max())
        if not (2.0 * e * e < self._quiet_track2 and 8.0 * e * e < margin2):
            return False
        adj = mon._last_adj
        if adj is not self._quiet_adj:
            self._quiet_adj = adj
            self._quiet_key = bands.key_of(adj)
        if key != self._quiet_key:
            return False
        lam = mon.lambda2
        self._mon_t.append(t)
        self._mon_l2.append(lam)
        self._progress_floor = t  # everyone on track: everyone made progress (lazily applied)
        self._slow_conds.clear()
        if self._dec_period and t - self._dec_last >= self._dec_period - 1e-9:
            self._decentralised(t, faults.alive)
        for f in self.on_monitor:
            f(self, lam)
        return True

    def _decentralised(self, t: float, alive: np.ndarray) -> None:
        """One update of the decentralised λ₂ estimate on the measured graph."""
        self._dec_last = t
        n = self.team.size
        keep = np.flatnonzero(alive)
        if self._dec is None or self._dec.n != len(keep):
            self._dec = DistributedLambda2(len(keep), seed=self.world.scenario.monitor.seed)
        w = self.monitor.last_weights
        est = np.full(n, np.nan)
        if len(keep) >= 2:
            est[keep] = self._dec.update(w if len(keep) == n else w[np.ix_(keep, keep)])
        changed = self.monitor.graph_changed_at
        self._dec_rows.append((t, self.monitor.lambda2, t - changed, est))

    @property
    def _may_block(self) -> bool:
        return self._los or self.faults.any_dropped

    def _blocked(self, pos: np.ndarray) -> np.ndarray | None:
        """Links that carry nothing now: dropped by a fault or, optionally, out of sight."""
        blocked = self.faults.dropped if self.faults.any_dropped else None
        if self._los:
            los = self._line_of_sight_blocked(pos)
            blocked = los if blocked is None else (blocked | los)
        return blocked

    def _line_of_sight_blocked(self, pos: np.ndarray) -> np.ndarray:
        """(N, N) True where the segment between two robots hits an obstacle or wall (ray casts)."""
        n = self.team.size
        out = np.zeros((n, n), dtype=bool)
        rng = self.world.scenario.problem.communication.range
        z = 0.5 * self.world.obstacle_height
        geomid = np.zeros(max(n - 1, 1), dtype=np.int32)
        for i in range(n - 1):
            vec = np.zeros((n - 1 - i, 3))
            vec[:, :2] = pos[i + 1 :] - pos[i]
            length = np.linalg.norm(vec, axis=1)
            dist = np.zeros(n - 1 - i)
            gid = geomid[: n - 1 - i]
            mujoco.mj_multiRay(
                self.model,
                self.data,
                np.array([pos[i, 0], pos[i, 1], z]),
                (vec / np.maximum(length, 1e-12)[:, None]).ravel(),
                self._static_group,
                1,
                -1,
                gid,
                dist,
                None,
                n - 1 - i,
                rng,
            )
            hit = (dist >= 0) & (dist < length)
            out[i, i + 1 :] = hit
        return out | out.T

    # -- triggers and replanning ----------------------------------------------
    def _setup_triggers(self) -> None:
        self._active: set[str] = set()
        self._pending_triggers: dict[str, str] = {}
        self._troubled: set[str] = set()
        self._last_replan = -np.inf
        self._attempts = 0
        self._coast_since: float | None = None  # when a replan began to wait for coasting
        self._coasting = np.zeros(self.team.size, dtype=bool)  # the robots it waits for
        vmax = np.array([r.limits.max_velocity for r in self.world.scenario.problem.robots])
        self._overspeed2 = (OVERSPEED * vmax) ** 2  # a robot faster than this was pushed
        self._off_goal_since = None
        self._last_progress = np.zeros(self.team.size)
        #: every robot made progress at this time (applied to _last_progress when read)
        self._progress_floor = 0.0
        self._last_predict = -np.inf
        self._fault_times: list[tuple[float, np.ndarray]] = []
        self._static_group = np.array([0, 0, 0, 1, 0, 0], dtype=np.uint8)
        mon = self.world.scenario.monitor
        n = self.team.size
        self._set_separation(np.full((n, n), self.world.scenario.problem.settings.clearance))
        self._quiet_adj = None
        self._quiet_key = b""
        self._dev = np.zeros((n, 2))
        self._tol2 = mon.tracking_tolerance**2
        # on track for the quiet path: neither progress nor tracking can trigger
        self._quiet_track2 = min(ON_TRACK**2, self._tol2)
        self._last_slow = -np.inf
        comm = self.world.scenario.problem.communication
        self._lambda2_trigger = comm.min_lambda2 + mon.lambda2_margin + CONNECTED_ABOVE
        self._predict_steps = np.linspace(0, mon.horizon / self.control_dt, 5).astype(int)[1:]
        # the separation prediction looks every CONFLICT_DT over the horizon
        every = max(1, round(CONFLICT_DT / self.control_dt))
        self._conflict_steps = every * np.arange(1, int(mon.horizon / CONFLICT_DT + 1e-9) + 1)
        self._slow_conds: dict[str, str] = {}

    def _set_separation(self, clearance: np.ndarray) -> None:
        """The separation thresholds for the plan executed, from its (N, N) clearances.

        A replan from stop points closer than the clearance relaxes it for those
        pairs (:class:`planner.problem.Relaxed`), and plans them that close: against
        the nominal clearance their separation condition would stay active, and so,
        edge-triggered, never fire again for that pair during the replan (fuzz seeds
        433, 498, 639), and the quiet path would not apply. So a pair's gap threshold
        is its own clearance plus ``monitor.slack_threshold``, but for a relaxed pair
        not below contact (its clearance can be below the threshold's magnitude: seed
        495's pair was planned 2.1 cm apart) and never above the nominal pairs'
        threshold: min(c + s, max(c_ij + s, 0)), which is c + s when c_ij = c. Their
        trigger, a contact then, stays pending until the replan even if the contact
        ends (seed 495's pair bumped and parted 17 times: without this its replan came
        at 36.35 s instead of 26.35 s, when the nominal condition had stayed active).
        (The run's ``min_separation_slack`` is still measured against the nominal one.)
        """
        mon = self.world.scenario.monitor
        c = self.world.scenario.problem.settings.clearance
        s = mon.slack_threshold
        r = self.team.radius
        n = self.team.size
        self._clear = clearance
        self._need = r[:, None] + r[None, :] + clearance  # (N, N) required centre distance
        gap = np.minimum(c + s, np.maximum(clearance + s, 0.0))
        # squared distance below which a pair's slack is under the threshold (upper triangle)
        sep = np.maximum(r[:, None] + r[None, :] + gap, 0.0)
        self._sep2 = np.where(np.triu(np.ones((n, n), dtype=bool), 1), sep**2, -1.0)
        self._sep2_approach, self._approach_end = self._sep2, -np.inf  # (_mask_approaches)
        # quiet monitor samples: reference-row bands (built on first use, per reference)
        self._sep = sep
        self._bands = None
        names = self.team.names
        iu, ju = np.nonzero(np.triu(clearance < c, 1))
        self._sticky = {
            f"separation:{names[a]}:{names[b]}"
            for a, b in zip(iu.tolist(), ju.tolist(), strict=True)
        }

    def _mask_approaches(self, rp: Replan) -> None:
        """No separation trigger, until the replan starts, for pairs its approaches part.

        Called after :meth:`_set_separation`, which clears the mask of the plan before.

        A pair whose stop points are closer than its separation threshold, or within
        :data:`mrpp_mj.replan.CONTACT_MARGIN` of it (a robot pushed into another), at
        least one of them driving from its stop point to a start moved apart
        (:func:`mrpp_mj.replan.approach`), is that close until the approach has parted
        them: that is the replan's own doing, not a new problem (fuzz seed 833: r4 and
        r5 touching at rest, a diff-drive approach of 1.3 s, and a second replan for
        their contact, edge-triggered by the first one's relaxed threshold). See
        :meth:`_sep2_at`.
        """
        if not rp.approaches:
            return
        n = self.team.size
        stops = self.data.qpos[self.team.qxy].copy()
        moving = np.zeros(n, dtype=bool)
        for i, b in rp.brakes.items():
            stops[i] = b.stop
        for i, ap in rp.approaches.items():
            stops[i] = ap.waypoints[0]
            moving[i] = True
        diff = stops[:, None] - stops[None]
        d2 = np.einsum("ijk,ijk->ij", diff, diff)
        # within CONTACT_MARGIN of the threshold: the measured positions are not the stops
        lim = np.sqrt(np.maximum(self._sep2, 0.0)) + CONTACT_MARGIN
        close = (self._sep2 > 0) & (d2 < lim**2) & (moving[:, None] | moving[None])
        if close.any():
            self._sep2_approach = np.where(close, -1.0, self._sep2)
            self._approach_end = rp.start_time

    def _sep2_at(self, t: float) -> np.ndarray:
        """The squared separation thresholds at time ``t`` (:meth:`_mask_approaches`)."""
        return self._sep2_approach if t < self._approach_end else self._sep2

    def _triggers(self, t: float, pos: np.ndarray, kk: int, lam: float) -> None:
        mon = self.world.scenario.monitor
        sc = self.world.scenario
        alive = self.faults.alive
        names = self.team.names
        conds: dict[str, str] = {}
        troubled: set[str] = set()
        thr = sc.problem.communication.min_lambda2 + mon.lambda2_margin
        if lam <= thr + self.monitor.connected_above and alive.sum() >= 2 and self._kept_connected:
            conds["lambda2"] = f"λ₂ {lam:.3f} ≤ {thr:g}"
        # cheap vectorised tests first; names and messages only when something is wrong
        dev = pos - self.ref.pos[kk]
        err2 = np.einsum("ij,ij->i", dev, dev)
        if err2.max() > self._tol2:
            for i in np.flatnonzero((err2 > self._tol2) & alive).tolist():
                e = float(np.sqrt(err2[i]))
                conds[f"tracking:{names[i]}"] = f"{names[i]} is {e:.2f} m off its reference"
                troubled.add(names[i])
        d2 = self.monitor.last_d2
        sep2 = self._sep2_at(t)
        if (d2 < sep2).any():
            iu, ju = np.nonzero(d2 < sep2)
            for a_, b_ in zip(iu.tolist(), ju.tolist(), strict=True):
                if alive[a_] or alive[b_]:
                    a, b = names[a_], names[b_]
                    key = f"separation:{a}:{b}"
                    slack = float(np.sqrt(d2[a_, b_])) - self._need[a_, b_]
                    conds[key] = f"separation slack {a}–{b} {slack:.3f} m"
                    if key in self._sticky:
                        conds[key] += f" (of its relaxed clearance {self._clear[a_, b_]:.3f} m)"
        if err2.max() < ON_TRACK**2 and self.faults.all_alive:
            # every robot is on its reference, so it makes the planned progress, and the
            # plan's connectivity is predicted by the plan itself (the measured λ₂ above still
            # catches a real loss)
            self._last_progress[:] = t
            self._slow_conds = {}
        elif t - self._last_slow >= SLOW_TRIGGER_PERIOD - 1e-9:  # progress and prediction
            self._last_slow = t
            self._slow_triggers(t, pos, kk, err2, thr, conds, troubled)
        else:
            conds.update({k: v for k, v in self._slow_conds.items()})
        if not (conds or self._active or self._pending_triggers or troubled):
            return  # the common case: nothing is wrong and nothing is pending
        # edge-triggered: a condition fires when it appears, re-arms when it clears
        fired = {k: conds[k] for k in conds if k not in self._active}
        self._active = set(conds)
        for why in fired.values():
            self.events.log(t, "trigger", reason=why, lambda2=lam)
        self._troubled |= troubled
        self._pending_triggers.update(fired)
        # a deferred trigger whose condition has cleared meanwhile no longer asks for a replan
        # (but a relaxed pair's contact: _set_separation)
        self._pending_triggers = {
            k: v
            for k, v in self._pending_triggers.items()
            if k in self._active
            or k.startswith(("failure:", "settle:", "stall_over:"))
            or k == "hold"
            or k in self._sticky
        }
        self._replan_if_due(t, lam)

    @property
    def _kept_connected(self) -> bool:
        """Whether the plan executed now keeps the team connected (``planner.connectivity``).

        Without it (the scenario's ``connectivity: false``, or a replan that had to give
        it up) λ₂ is still measured and its transitions logged, but a low or predicted
        low λ₂ is no trigger: the plan does not keep the team connected, and a replan,
        made under the same constraints, would not either (fuzz seed 153: a team planned
        without connectivity replanned ten times for λ₂ and gave up the mission).
        """
        plan = self.replans[-1].plan if self.replans else self.plan
        return plan.connectivity

    def _replan_if_due(self, t: float, lam: float) -> None:
        """Replan for the pending triggers once ``min_replan_interval`` has passed.

        A robot failure replans at once (the others' plans may run into it); its
        trigger is consumed by that replan, so this adds one replan per failure.
        """
        mon = self.world.scenario.monitor
        if not (self._pending_triggers and mon.replan):
            return
        failure = any(k.startswith("failure:") for k in self._pending_triggers)
        if failure or t - self._last_replan >= mon.min_replan_interval:
            self._replan(t, lam)

    def _slow_triggers(
        self,
        t: float,
        pos: np.ndarray,
        kk: int,
        err2: np.ndarray,
        thr: float,
        conds: dict[str, str],
        troubled: set[str],
    ) -> None:
        """No-progress and predicted-disconnection conditions (every SLOW_TRIGGER_PERIOD)."""
        mon = self.world.scenario.monitor
        sc = self.world.scenario
        alive = self.faults.alive
        names = self.team.names
        slow: dict[str, str] = {}
        vel = self.data.qvel[self.team.vxy]
        speed2 = np.einsum("ij,ij->i", vel, vel)
        to_goal = pos - self.goals
        at_goal = np.einsum("ij,ij->i", to_goal, to_goal) <= self.settings.goal_tolerance**2
        waiting = err2 < ON_TRACK**2  # on its reference: standing still is the plan
        moving = (speed2 > 4e-4) | at_goal | waiting | ~alive
        np.maximum(self._last_progress, self._progress_floor, out=self._last_progress)
        self._last_progress[moving] = t
        for i in np.flatnonzero(t - self._last_progress > mon.stall_time).tolist():
            slow[f"no_progress:{names[i]}"] = (
                f"{names[i]} has not moved for {t - self._last_progress[i]:.1f} s"
            )
            troubled.add(names[i])
        off = alive & (err2 > ON_TRACK**2)
        if mon.horizon > 0 and off.any() and alive.sum() >= 2:
            conflict = self._predicted_conflict(pos, kk, off, t)
            if conflict is not None:
                slow["separation_prediction"] = conflict[0]
                troubled.add(conflict[1])
        if mon.horizon > 0 and alive.sum() >= 2 and self._kept_connected:
            # the current deviation carried along the plan, at 4 instants within the horizon
            steps = self._predict_steps
            rows = np.minimum(kk + steps, len(self.ref) - 1)
            future = self.ref.pos[rows] + (pos - self.ref.pos[kk])[None]
            keep = np.flatnonzero(alive)
            if thr == 0.0:
                # "λ₂ ≤ 0" is "disconnected": a boolean connectivity test, no eigenvalues
                bad = np.flatnonzero(~connected_stack(self.monitor.in_range(future[:, keep])))
                lam_f = np.zeros(len(steps))
            else:
                w = communication_weights(future[:, keep], sc.problem.communication)
                lam_f = lambda2_series(w)
                bad = np.flatnonzero(lam_f <= thr + self.monitor.connected_above)
            if len(bad):
                j = int(bad[0])
                slow["prediction"] = (
                    f"λ₂ predicted {lam_f[j]:.3f} in {steps[j] * self.control_dt:.1f} s"
                )
        self._slow_conds = slow
        conds.update(slow)

    def _predicted_conflict(
        self, pos: np.ndarray, kk: int, off: np.ndarray, t: float
    ) -> tuple[str, str] | None:
        """A pair predicted below the separation threshold within the horizon, if any.

        The robots on their reference follow it (with their current deviation); a robot
        off it (``off``: stalled, blocked, pushed) is taken to stay where it is: the
        others' plans assumed it would move on. Only pairs with such a robot count.

        Returns:
            (the trigger's reason, the name of the robot off its reference) or None.
        """
        alive = self.faults.alive
        rows = np.minimum(kk + self._conflict_steps, len(self.ref) - 1)
        future = self.ref.pos[rows] + (pos - self.ref.pos[kk])[None]
        future[:, off] = pos[off][None]
        diff = future[:, :, None, :] - future[:, None, :, :]
        d2 = np.einsum("sijk,sijk->sij", diff, diff)
        pair = (off[:, None] | off[None, :]) & alive[:, None] & alive[None, :]
        hit = (d2 < self._sep2_at(t)[None]) & pair[None]
        if not hit.any():
            return None
        s_, a, b = (int(x[0]) for x in np.nonzero(hit))
        names = self.team.names
        stuck = names[a] if off[a] else names[b]
        ahead = self._conflict_steps[s_] * self.control_dt
        return (
            f"{names[a]}–{names[b]} predicted within the separation in {ahead:.1f} s "
            f"({stuck} is off its reference)",
            stuck,
        )

    def _wait_for_coasting(
        self, t: float, reason: str, urgent: bool, speed2: np.ndarray, pushed: np.ndarray
    ) -> bool:
        """Whether the replan waits for stalled or pushed robots to come to rest.

        (See COAST_SPEED and OVERSPEED.) The first time, every robot brakes to rest and
        holds; the triggers stay pending and the replan runs at the first monitor tick
        with none of the robots it waits for moving (or after COAST_WAIT). A replan from
        a coasting robot's brake point plans the others past a place it overshoots (1 m
        of coasting from 1 m/s with the holonomic drive's losses), and a pushed robot
        may not stop where its brake does either.

        Args:
            t: the time [s].
            reason: the replan's reason.
            urgent: brake with the emergency limits.
            speed2: (N,) each robot's squared speed now [m²/s²].
            pushed: (N,) the robots faster than OVERSPEED times their speed limit.
        """
        # stalled robots, pushed ones, and those it waits for already, until at rest
        waited = self.faults.stalled | pushed
        if self._coast_since is not None:
            waited |= self._coasting
        coasting = self.faults.alive & waited & (speed2 > COAST_SPEED**2)
        if not coasting.any() or (
            self._coast_since is not None and t - self._coast_since >= COAST_WAIT
        ):
            self._coast_since = None
            return False
        if self._coast_since is None:
            self._coast_since = t
            self._coasting = coasting
            names = [n for n, c in zip(self.team.names, coasting, strict=True) if c]
            self.events.log(t, "replan_deferred", reason=reason, coasting=names, action="hold")
            self._splice(hold_rows(self._as_executor(), self.tick, urgent))
        else:
            # a robot that cannot follow its brake (a pushed diff-drive robot skids on) is
            # not pulled back to it: its hold is made again from where it is (the robots
            # on their holds keep them: hold_rows)
            pos = self.data.qpos[self.team.qxy]
            dev = np.linalg.norm(pos - self.ref.positions_at(np.array([self.tick]))[0], axis=1)
            off = dev > ON_TRACK
            if np.any(self.faults.alive & ~self.faults.stalled & off):
                self._splice(hold_rows(self._as_executor(), self.tick, urgent, keep=~off))
        return True

    def _splice(self, rows: tuple[np.ndarray, ...]) -> None:
        """Replace the reference from the current tick on and set up the control for it."""
        self.ref = self.ref.spliced(self.tick, *rows)
        self._nref = len(self.ref)
        self._setup_control()

    def _replan(self, t: float, lam: float) -> None:
        mon = self.world.scenario.monitor
        pending = dict(self._pending_triggers)
        pending_keys = list(pending)
        held = self._pending_triggers.pop("hold", None)
        reason = "; ".join(self._pending_triggers.values()) or held or "retry"
        self._pending_triggers = {}
        if self._attempts >= mon.max_replans:
            self.events.log(t, "give_up", reason=reason, attempts=self._attempts, lambda2=lam)
            self._end(
                f"gave up after {self._attempts} replanning attempts (monitor.max_replans, "
                f"{len(self.replans)} succeeded); last trigger: {reason}"
            )
            return
        # emergency braking: a robot failed, two robots are (or will soon be) too close, or
        # a robot moves much faster than it may (pushed): normal braking takes too long
        vel = self.data.qvel[self.team.vxy]
        speed2 = np.einsum("ij,ij->i", vel, vel)
        pushed = speed2 > self._overspeed2
        urgent = bool(pushed.any()) or any(
            k.startswith(("failure:", "separation:")) or k == "separation_prediction"
            for k in pending_keys
        )
        if self._wait_for_coasting(t, reason, urgent, speed2, pushed):
            # the triggers stay pending (and the hold, so that it replans once at rest)
            self._pending_triggers = {**pending, "hold": held or reason}
            return
        self._attempts += 1
        self._last_replan = t
        troubled = sorted(
            self._troubled
            | {n for n, s in zip(self.team.names, self.faults.stalled, strict=True) if s}
        )
        self._troubled = set()
        try:
            rp = replan_from_state(self._as_executor(), reason, troubled, urgent)
        except Unreachable as err:
            # a goal cut off for good (a failed robot blocks the only way): no later replan
            # can change that, so the mission ends now instead of after max_replans holds
            self.events.log(
                t, "replan_failed", reason=reason, error=str(err), lambda2=lam, action="end"
            )
            self._end(f"no plan: {err}")
            return
        except MrppError as err:
            # safe fallback: everyone brakes to rest and holds; the trigger stays pending
            self.events.log(
                t, "replan_failed", reason=reason, error=str(err), lambda2=lam, action="hold"
            )
            if isinstance(err, WaitForStall):
                self._attempts -= 1  # waiting for a stall to end is not a failed attempt
            self._splice(hold_rows(self._as_executor(), self.tick, urgent))
            self._pending_triggers["hold"] = reason
            return
        self._splice(splice_rows(self._as_executor(), rp, self.tick))
        self._set_separation(rp.plan.problem.clearances(self.team.names))
        self._mask_approaches(rp)
        self.replans.append(rp)
        self._last_progress[:] = t
        self.events.log(
            t,
            "replan",
            index=len(self.replans),
            reason=reason,
            lambda2=lam,
            start_time=rp.start_time,
            makespan=rp.plan.makespan,
            order=list(rp.plan.order),
            robots=list(rp.plan.problem.names),
            notes=rp.notes,
            planning_time=rp.plan.planning_time,
        )
        for f in self.on_replan:
            f(self, rp)
