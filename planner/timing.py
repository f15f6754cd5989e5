"""Jerk-limited time parametrisation with Ruckig (the only module importing ruckig).

Every path segment is timed rest-to-rest as a 1-DoF motion along its arc
length, so the limits bound the norms of the planar velocity, acceleration and
jerk (the direction is constant on a segment). Robots may wait at vertices
between segments. Ruckig's intermediate waypoints need its cloud service, so
segments are computed one by one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
import ruckig

from planner.errors import TimingError
from planner.problem import KinematicLimits

#: Step of the dense arc-length table used for conservative time inversion [s].
TABLE_DT = 0.01


@dataclass(frozen=True)
class SegmentProfile:
    """Rest-to-rest arc-length profile of one straight segment.

    Attributes:
        length: segment length [m].
        duration: motion time [s].
        t0: (7,) phase start times [s].
        p0: (7,) arc length at phase starts [m].
        v0: (7,) speed at phase starts [m/s].
        a0: (7,) acceleration at phase starts [m/s^2].
        jerk: (7,) constant jerk per phase [m/s^3].
    """

    length: float
    duration: float
    t0: np.ndarray
    p0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    jerk: np.ndarray

    def arc(self, t: np.ndarray) -> np.ndarray:
        """Arc length at times ``t`` in [0, duration] (clipped) [m]."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, 6)
        dt = t - self.t0[i]
        s = self.p0[i] + dt * (self.v0[i] + dt * (self.a0[i] / 2 + dt * self.jerk[i] / 6))
        return np.clip(s, 0.0, self.length)

    def speed(self, t: np.ndarray) -> np.ndarray:
        """Rate of change of the arc length at times ``t`` (0 outside [0, duration])."""
        t = np.asarray(t, dtype=float)
        inside = (t >= 0.0) & (t <= self.duration)
        tc = np.clip(t, 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t0, tc, side="right") - 1, 0, 6)
        dt = tc - self.t0[i]
        v = self.v0[i] + dt * (self.a0[i] + dt * self.jerk[i] / 2)
        return np.where(inside, v, 0.0)


@lru_cache(maxsize=65536)
def _profile_cached(length: float, vmax: float, amax: float, jmax: float) -> SegmentProfile:
    if length <= 0.0:
        z = np.zeros(7)
        return SegmentProfile(0.0, 0.0, z, z, z, z, z)
    otg = ruckig.Ruckig(1)
    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [0.0]
    inp.current_acceleration = [0.0]
    inp.target_position = [length]
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [vmax]
    inp.max_acceleration = [amax]
    inp.max_jerk = [jmax]
    traj = ruckig.Trajectory(1)
    result = otg.calculate(inp, traj)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TimingError(
            f"ruckig could not time a {length:.6g} m segment with limits v={vmax}, "
            f"a={amax}, j={jmax}: {result}"
        )
    prof = traj.profiles[0][0]
    durations = np.asarray(prof.t, dtype=float)
    t0 = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    return SegmentProfile(
        length=float(length),
        duration=float(traj.duration),
        t0=t0,
        p0=np.asarray(prof.p[:7], dtype=float),
        v0=np.asarray(prof.v[:7], dtype=float),
        a0=np.asarray(prof.a[:7], dtype=float),
        jerk=np.asarray(prof.j, dtype=float),
    )


def segment_profile(length: float, limits: KinematicLimits) -> SegmentProfile:
    """Time-optimal rest-to-rest profile of a straight segment (cached).

    Raises:
        TimingError: ruckig returned an error.
    """
    return _profile_cached(
        float(length), limits.max_velocity, limits.max_acceleration, limits.max_jerk
    )


def segment_duration(length: float, limits: KinematicLimits) -> float:
    """Rest-to-rest motion time of a straight segment [s]."""
    return segment_profile(length, limits).duration


@dataclass(frozen=True)
class ProfileTable:
    """Time-optimal rest-to-rest profiles of many straight segments, in closed form.

    The optimal jerk-limited profile is symmetric, with phases of jerk
    (+j, 0, -j, 0, -j, 0, +j); which phases are empty depends on whether it
    reaches the speed and the acceleration limits. Equal to Ruckig's profiles
    to rounding (a test checks); used where thousands are needed at once (the
    search), never for the timing a plan is built with.

    Attributes:
        length: (E,) segment lengths [m].
        duration: (E,) motion times [s].
        t0, p0, v0, a0, jerk: (E, 7) phase start time, arc, speed, acceleration
            and the phase's constant jerk.
    """

    length: np.ndarray
    duration: np.ndarray
    t0: np.ndarray
    p0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    jerk: np.ndarray

    @staticmethod
    def build(lengths: np.ndarray, limits: KinematicLimits) -> ProfileTable:
        """Profiles of segments of ``lengths`` under ``limits``."""
        L = np.maximum(np.asarray(lengths, dtype=float), 0.0)
        tj, ta, tv = _phase_times(L, limits)
        dt = np.stack([tj, ta, tj, tv, tj, ta, tj], axis=1)
        dt = np.where(L[:, None] > 0, dt, 0.0)
        j = limits.max_jerk
        jerk = np.array([j, 0.0, -j, 0.0, -j, 0.0, j])[None] * np.ones_like(dt)
        e = len(L)
        t0, p0, v0, a0 = (np.zeros((e, 7)) for _ in range(4))
        t, p, vel, acc = np.zeros(e), np.zeros(e), np.zeros(e), np.zeros(e)
        for k in range(7):
            t0[:, k], p0[:, k], v0[:, k], a0[:, k] = t, p, vel, acc
            h, jk = dt[:, k], jerk[:, k]
            p = p + h * (vel + h * (acc / 2 + h * jk / 6))
            vel = vel + h * (acc + h * jk / 2)
            acc = acc + h * jk
            t = t + h
        return ProfileTable(L, t, t0, p0, v0, a0, jerk)

    def arc(self, which: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Arc length of segment ``which[k]`` at time ``t[k]`` after departure [m]."""
        return self._eval(which, t, 0)

    def speed(self, which: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Speed along segment ``which[k]`` at time ``t[k]`` after departure [m/s]."""
        return self._eval(which, t, 1)

    def _eval(self, which: np.ndarray, t: np.ndarray, order: int) -> np.ndarray:
        which = np.asarray(which)
        tt = np.clip(np.asarray(t, dtype=float), 0.0, self.duration[which])
        # phase of each query: one searchsorted on all segments' phase starts,
        # offset per segment so that segments never mix
        span = float(self.duration.max(initial=0.0)) + 1.0
        starts = (self.t0 + span * np.arange(len(self.t0))[:, None]).ravel()
        row = np.searchsorted(starts, tt + span * which, side="right") - 1
        row = np.clip(row, 7 * which, 7 * which + 6)
        d = tt - self.t0.ravel()[row]
        p0, v0, a0, jk = (x.ravel()[row] for x in (self.p0, self.v0, self.a0, self.jerk))
        if order == 1:
            return np.maximum(v0 + d * (a0 + d * jk / 2), 0.0)
        s = p0 + d * (v0 + d * (a0 / 2 + d * jk / 6))
        return np.clip(s, 0.0, self.length[which])

    @property
    def columns(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t0, p0, v0, a0, jerk, duration, length): the table as the compiled loops take it."""
        return self.t0, self.p0, self.v0, self.a0, self.jerk, self.duration, self.length

    def rows(self, lo: int, hi: int) -> ProfileTable:
        """The profiles of segments ``lo`` to ``hi`` (views, not copies)."""
        return ProfileTable(
            self.length[lo:hi],
            self.duration[lo:hi],
            self.t0[lo:hi],
            self.p0[lo:hi],
            self.v0[lo:hi],
            self.a0[lo:hi],
            self.jerk[lo:hi],
        )

    def subset(self, idx: np.ndarray) -> ProfileTable:
        """The profiles of segments ``idx``."""
        return ProfileTable(
            self.length[idx],
            self.duration[idx],
            self.t0[idx],
            self.p0[idx],
            self.v0[idx],
            self.a0[idx],
            self.jerk[idx],
        )


def _phase_times(
    L: np.ndarray, limits: KinematicLimits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jerk, constant-acceleration and cruise phase times of rest-to-rest profiles [s]."""
    v, a, j = limits.max_velocity, limits.max_acceleration, limits.max_jerk
    c = a / j
    # reaching speed v: jerk time, constant-acceleration time, distance
    tj_v = c if v >= a * c else np.sqrt(v / j)
    ta_v = v / a - c if v >= a * c else 0.0
    d_v = v * (2 * tj_v + ta_v)  # accelerating to v and back to rest
    cruise = L >= d_v
    x = (-3.0 * c + np.sqrt(c * c + 4.0 * L / a)) / 2.0
    reach_a = x >= 0.0
    tj = np.where(cruise, tj_v, np.where(reach_a, c, np.cbrt(L / (2.0 * j))))
    ta = np.where(cruise, ta_v, np.where(reach_a, np.maximum(x, 0.0), 0.0))
    tv = np.where(cruise, (L - d_v) / v, 0.0)
    return tj, ta, tv


def rest_to_rest_durations(lengths: np.ndarray, limits: KinematicLimits) -> np.ndarray:
    """Closed-form time-optimal rest-to-rest durations of straight segments [s].

    The same as :attr:`ProfileTable.duration`, without the phase tables (whole graphs).
    """
    L = np.maximum(np.asarray(lengths, dtype=float).reshape(-1), 0.0)
    tj, ta, tv = _phase_times(L, limits)
    total = np.zeros(len(L))
    for h in (tj, ta, tj, tv, tj, ta, tj):  # the order ProfileTable sums them in
        total = total + h
    return np.where(L > 0, total, 0.0)


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-π, π)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def heading(a: np.ndarray, b: np.ndarray) -> float:
    """Direction of travel from ``a`` to ``b`` [rad]."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    return float(np.arctan2(d[1], d[0]))


def turn_duration(from_yaw: float, to_yaw: float, turn_limits: KinematicLimits | None) -> float:
    """Time of a rest-to-rest in-place turn along the shorter way [s] (0 without limits)."""
    if turn_limits is None:
        return 0.0
    return segment_profile(abs(float(wrap_angle(to_yaw - from_yaw))), turn_limits).duration


def segment_headings(waypoints: np.ndarray, start_yaw: float) -> np.ndarray:
    """(k,) heading of each segment; a zero-length segment keeps the previous heading."""
    wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    out = np.empty(max(len(wp) - 1, 0))
    prev = float(start_yaw)
    for i in range(len(out)):
        d = wp[i + 1] - wp[i]
        prev = float(np.arctan2(d[1], d[0])) if np.hypot(d[0], d[1]) > 0 else prev
        out[i] = prev
    return out


@dataclass(frozen=True)
class TimedPath:
    """A robot's timed motion: wait, move rest-to-rest along a segment, repeat.

    Before its first departure the robot waits at ``waypoints[0]``; after the
    last arrival it stays at ``waypoints[-1]`` forever. A robot that must face
    its direction of travel (``turns`` given) turns in place, rest to rest,
    right after arriving at a vertex (at t=0 for the start) to the heading of
    the next segment; it departs only after the turn has ended.

    Attributes:
        waypoints: (k+1, 2) path vertices [m].
        departures: (k,) departure time of each segment [s].
        profiles: k segment profiles.
        start_yaw: heading at t=0 [rad].
        turns: k in-place turn profiles (angle as "arc length"), one before
            each segment, or empty for a robot that never turns.
        turn_signs: (k,) direction of each turn (+1 counter-clockwise).
    """

    waypoints: np.ndarray
    departures: np.ndarray
    profiles: tuple[SegmentProfile, ...]
    start_yaw: float = 0.0
    turns: tuple[SegmentProfile, ...] = ()
    turn_signs: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @staticmethod
    def build(
        waypoints: np.ndarray,
        departures: Sequence[float],
        limits: KinematicLimits,
        turn_limits: KinematicLimits | None = None,
        start_yaw: float = 0.0,
    ) -> TimedPath:
        """Time the segments of ``waypoints`` departing at ``departures``.

        Raises:
            ValueError: wrong number of departures, or a departure before the
                in-place turn preceding it has ended.
        """
        wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        lengths = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        profiles = tuple(segment_profile(float(L), limits) for L in lengths)
        dep = np.asarray(departures, dtype=float)
        if len(dep) != len(profiles):
            raise ValueError("one departure time per segment is required")
        if turn_limits is None or not profiles:
            return TimedPath(wp, dep, profiles, float(start_yaw))
        hd = segment_headings(wp, start_yaw)
        delta = wrap_angle(np.diff(np.concatenate([[start_yaw], hd])))
        turns = tuple(segment_profile(abs(float(d)), turn_limits) for d in delta)
        path = TimedPath(wp, dep, profiles, float(start_yaw), turns, np.sign(delta))
        ready = path.turn_starts + np.array([q.duration for q in turns])
        late = np.flatnonzero(dep < ready - 1e-9)
        if len(late):
            i = int(late[0])
            raise ValueError(
                f"segment {i} departs at {dep[i]:.6g} s, before its in-place turn ends "
                f"at {ready[i]:.6g} s"
            )
        return path

    @staticmethod
    def stationary(point: np.ndarray, start_yaw: float = 0.0) -> TimedPath:
        """A robot that never moves."""
        return TimedPath(np.asarray(point, float).reshape(1, 2), np.zeros(0), (), start_yaw)

    @cached_property
    def turn_starts(self) -> np.ndarray:
        """(k,) start time of the turn before each segment (previous arrival, 0 first) [s]."""
        return np.concatenate([[0.0], self.arrivals[:-1]]) if len(self.profiles) else np.zeros(0)

    @cached_property
    def _yaw_after(self) -> np.ndarray:
        """(k+1,) continuous (unwrapped) heading before the first and after each turn."""
        if not self.turns:
            return np.full(len(self.profiles) + 1, self.start_yaw)
        steps = self.turn_signs * np.array([q.length for q in self.turns])
        return self.start_yaw + np.concatenate([[0.0], np.cumsum(steps)])

    @property
    def end_yaw(self) -> float:
        """Heading after the last turn [rad], continuous from ``start_yaw`` (not wrapped)."""
        return float(self._yaw_after[-1])

    def yaw(self, t: np.ndarray) -> np.ndarray:
        """Reference heading at times ``t`` [rad], continuous (not wrapped)."""
        t = np.asarray(t, dtype=float)
        after = self._yaw_after
        if not self.turns:
            return np.full(t.shape, after[0])
        k = np.searchsorted(self.turn_starts, t, side="right") - 1
        out = np.where(k < 0, after[0], after[np.clip(k + 1, 0, len(after) - 1)])
        for j in np.unique(k[k >= 0]).tolist():
            m = k == j
            local = t[m] - self.turn_starts[j]
            out[m] = after[j] + self.turn_signs[j] * self.turns[j].arc(local)
        return out

    def yaw_rate(self, t: np.ndarray) -> np.ndarray:
        """Reference yaw rate at times ``t`` [rad/s]."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape)
        for j, q in enumerate(self.turns):
            local = t - self.turn_starts[j]
            out += self.turn_signs[j] * q.speed(local)
        return out

    @cached_property
    def arrivals(self) -> np.ndarray:
        """(k,) arrival time at the end of each segment [s]."""
        return self.departures + np.array([p.duration for p in self.profiles])

    @property
    def arrival_time(self) -> float:
        """Time of arrival at the final waypoint [s] (0 for a robot that never moves)."""
        return float(self.arrivals[-1]) if len(self.profiles) else 0.0

    @cached_property
    def lengths(self) -> np.ndarray:
        """(k,) segment lengths [m]."""
        return np.array([p.length for p in self.profiles])

    @property
    def length(self) -> float:
        """Total path length [m]."""
        return float(self.lengths.sum())

    @cached_property
    def cumulative(self) -> np.ndarray:
        """(k+1,) arc length at each waypoint [m]."""
        return np.concatenate([[0.0], np.cumsum(self.lengths)])

    @cached_property
    def segment_columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(starts (k, 2), ends (k, 2), lengths (k,), arc at the starts (k,)) of its segments.

        A robot that never moves has one segment of length 0 at its point.
        """
        wp = self.waypoints
        if len(wp) == 1:
            return wp[:1], wp[:1], np.zeros(1), np.zeros(1)
        return wp[:-1], wp[1:], self.lengths, self.cumulative[:-1]

    @cached_property
    def _phases(self) -> tuple[np.ndarray, ...]:
        """Phase table: start time, origin, direction, p0, v0, a0, jerk, arc offset.

        A row before the first segment (from -inf, at the start), then per
        segment its 7 phases and a row from its arrival (at rest at its end).
        """
        k = len(self.profiles)
        wp = self.waypoints
        if k == 0:
            return (np.array([-np.inf]), wp[:1], np.zeros((1, 2)), np.zeros((1, 4)), np.zeros(1))
        a, b = wp[:-1], wp[1:]
        ln = self.lengths
        d = np.zeros((k, 2))
        moving = ln > 0
        d[moving] = (b[moving] - a[moving]) / ln[moving, None]
        t0 = np.empty((k, 8))
        t0[:, :7] = self.departures[:, None] + np.array([q.t0 for q in self.profiles])
        t0[:, 7] = self.arrivals
        org = np.empty((k, 8, 2))
        org[:, :7] = a[:, None]
        org[:, 7] = b
        dirs = np.zeros((k, 8, 2))
        dirs[:, :7] = d[:, None]
        coef = np.zeros((k, 8, 4))
        coef[:, :7] = np.array([[q.p0, q.v0, q.a0, q.jerk] for q in self.profiles]).transpose(
            0, 2, 1
        )
        cum = self.cumulative
        offs = np.empty((k, 8))
        offs[:, :7] = cum[:-1, None]
        offs[:, 7] = cum[1:]
        return (
            np.concatenate([[-np.inf], t0.ravel()]),
            np.concatenate([wp[:1], org.reshape(-1, 2)]),
            np.concatenate([np.zeros((1, 2)), dirs.reshape(-1, 2)]),
            np.concatenate([np.zeros((1, 4)), coef.reshape(-1, 4)]),
            np.concatenate([[0.0], offs.ravel()]),
        )

    def _eval(self, t: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
        t0, org, dirs, coef, offs = self._phases
        t = np.asarray(t, dtype=float)
        i = np.searchsorted(t0, t, side="right") - 1
        dt = np.where(np.isfinite(t0[i]), t - t0[i], 0.0)
        p, v, a, j = coef[i, 0], coef[i, 1], coef[i, 2], coef[i, 3]
        if order <= 0:
            s = p + dt * (v + dt * (a / 2 + dt * j / 6))
            if order < 0:  # the arc only (no positions)
                return org[:0], offs[i] + s
            return org[i] + s[..., None] * dirs[i], offs[i] + s
        if order == 1:
            s = v + dt * (a + dt * j / 2)
        else:
            s = a + dt * j
        return s[..., None] * dirs[i], s

    def position(self, t: np.ndarray) -> np.ndarray:
        """Positions at times ``t`` (T,) → (T, 2) [m]."""
        return self._eval(t, 0)[0]

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Velocities at times ``t`` (T,) → (T, 2) [m/s]."""
        return self._eval(t, 1)[0]

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        """Accelerations at times ``t`` (T,) → (T, 2) [m/s^2]."""
        return self._eval(t, 2)[0]

    def arc(self, t: np.ndarray) -> np.ndarray:
        """Cumulative arc length travelled at times ``t`` [m] (non-decreasing)."""
        return self._eval(t, -1)[1]

    @cached_property
    def peak_speed(self) -> float:
        """The fastest speed at any phase start of its segments (0 standing) [m/s]."""
        return max((float(np.max(q.v0)) for q in self.profiles), default=0.0)

    @cached_property
    def arc_table(self) -> tuple[np.ndarray, np.ndarray]:
        """Dense (times, cumulative arc) table on [0, arrival] at step :data:`TABLE_DT`."""
        end = self.arrival_time
        n = max(int(np.ceil(end / TABLE_DT)), 1)
        t = np.linspace(0.0, end, n + 1)
        return t, self.arc(t)

    @cached_property
    def _braking(self) -> dict[float, np.ndarray]:
        return {}

    def braking_reach(self, headway: float) -> np.ndarray:
        """How far the braking room reaches, row by row of :attr:`arc_table` [m of arc].

        With time headway h, the robot at arc s moving at speed v may need up to
        s + h·v to stop (it stops at the end of its segment in any case: the plan
        does). Row i holds the running maximum of that reach up to its time, over
        the interval since the row before (its speed then is at most the larger of
        the two rows' speeds, and its arc at most row i's), capped at the end of
        the segment; it is non-decreasing and at least the arc. Cached per ``h``.
        """
        got = self._braking.get(headway)
        if got is None:
            t, s = self.arc_table
            v = np.linalg.norm(self.velocity(t), axis=1)
            v = np.maximum(v, np.concatenate([v[:1], v[:-1]]))  # the larger of two rows
            cum = self.cumulative
            seg_end = cum[np.minimum(np.searchsorted(cum, s, side="right"), len(cum) - 1)]
            seg_end = np.maximum(seg_end, np.concatenate([seg_end[:1], seg_end[:-1]]))
            reach = np.minimum(s + headway * v + 1e-9, np.maximum(seg_end, s))
            got = self._braking[headway] = np.maximum.accumulate(np.maximum(reach, s))
        return got


@dataclass(frozen=True)
class Brake:
    """A jerk-limited stop from a moving state along the current direction of travel.

    Attributes:
        origin: (2,) position where braking starts [m].
        direction: (2,) unit direction of travel (zero when at rest).
        duration: time to come to rest [s].
        samples: (S, 4) table of (t, arc, speed, acceleration) along ``direction``.
    """

    origin: np.ndarray
    direction: np.ndarray
    duration: float
    samples: np.ndarray

    @property
    def stop(self) -> np.ndarray:
        """(2,) position at rest [m]."""
        return self.origin + self.samples[-1, 1] * self.direction

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration (T, 2) at times ``t`` since braking started."""
        t = np.asarray(t, dtype=float)
        tab = self.samples
        s = np.interp(t, tab[:, 0], tab[:, 1])
        v = np.interp(t, tab[:, 0], tab[:, 2], right=0.0)
        a = np.interp(t, tab[:, 0], tab[:, 3], right=0.0)
        d = self.direction
        return self.origin + s[:, None] * d, v[:, None] * d, a[:, None] * d


def brake(
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    limits: KinematicLimits,
    dt: float = 0.01,
) -> Brake:
    """Time-optimal jerk-limited stop (Ruckig, velocity interface) along the velocity.

    The acceleration component along the velocity is kept (clipped to the
    limit); the perpendicular one is dropped, so the stop is straight.

    Raises:
        TimingError: ruckig returned an error.
    """
    p = np.asarray(position, dtype=float)
    v = np.asarray(velocity, dtype=float)
    speed = float(np.hypot(v[0], v[1]))
    if speed < 1e-6:
        return Brake(p, np.zeros(2), 0.0, np.zeros((1, 4)))
    d = v / speed
    a0 = float(np.clip(np.dot(acceleration, d), -limits.max_acceleration, limits.max_acceleration))
    otg = ruckig.Ruckig(1)
    inp = ruckig.InputParameter(1)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.current_position = [0.0]
    inp.current_velocity = [min(speed, 1.5 * limits.max_velocity)]
    inp.current_acceleration = [a0]
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [max(limits.max_velocity, speed)]
    inp.max_acceleration = [limits.max_acceleration]
    inp.max_jerk = [limits.max_jerk]
    traj = ruckig.Trajectory(1)
    result = otg.calculate(inp, traj)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TimingError(f"ruckig could not brake from {speed:.3g} m/s: {result}")
    dur = float(traj.duration)
    ts = np.append(np.arange(0.0, dur, dt), dur)
    rows = []
    for t in ts.tolist():
        pos, vel, acc = traj.at_time(t)
        rows.append((t, pos[0], vel[0], acc[0]))
    return Brake(p, d, dur, np.array(rows))
