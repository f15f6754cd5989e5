"""Other robots' timed motions, indexed for fast continuous-time conflict queries.

For a query point q and a distance D, :meth:`Traffic.occupancy` returns the
time intervals during which another robot's centre is closer than D to q. It
intersects the disc (q, D) with each of the robot's segments exactly, then maps
the arc-length range to times through the robot's monotone arc-length table;
the result contains the exact intervals (widened by at most one table step).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from planner import kernels
from planner.timing import TimedPath


@dataclass(frozen=True)
class Traffic:
    """Concatenated segments of a set of timed paths.

    Attributes:
        paths: the robots' timed paths (a robot that never moves has none).
        seg_a: (S, 2) segment starts [m].
        seg_b: (S, 2) segment ends [m].
        seg_len: (S,) lengths [m] (0 for a stationary robot's point).
        seg_s0: (S,) cumulative arc length at the segment start [m].
        seg_robot: (S,) index into ``paths``.
    """

    paths: tuple[TimedPath, ...]
    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_len: np.ndarray
    seg_s0: np.ndarray
    seg_robot: np.ndarray

    @staticmethod
    def from_paths(paths: Sequence[TimedPath]) -> Traffic:
        """Index a list of timed paths."""
        if not paths:
            z2, z1 = np.zeros((0, 2)), np.zeros(0)
            return Traffic((), z2, z2, z1, z1, np.zeros(0, dtype=int))
        cols = [p.segment_columns for p in paths]
        return Traffic(
            tuple(paths),
            np.concatenate([c[0] for c in cols]),
            np.concatenate([c[1] for c in cols]),
            np.concatenate([c[2] for c in cols]),
            np.concatenate([c[3] for c in cols]),
            np.repeat(np.arange(len(cols)), [len(c[2]) for c in cols]),
        )

    def __len__(self) -> int:
        return len(self.paths)

    @cached_property
    def peak_speeds(self) -> np.ndarray:
        """(R,) each robot's :attr:`planner.timing.TimedPath.peak_speed` [m/s]."""
        return np.array([p.peak_speed for p in self.paths])

    @cached_property
    def parked(self) -> tuple[np.ndarray, np.ndarray]:
        """Where each robot stays for good ((R, 2) [m]: its last waypoint), from when ((R,) [s])."""
        return (
            np.array([p.waypoints[-1] for p in self.paths]).reshape(-1, 2),
            np.array([p.arrival_time for p in self.paths]),
        )

    @cached_property
    def seg_leave(self) -> np.ndarray:
        """(S,) time after which a segment's robot is never on it again [s].

        Conservative: the end of :meth:`arc_times` over the whole segment (``inf`` for
        a robot's last segment).
        """
        seg = np.arange(len(self.seg_len))
        return np.ascontiguousarray(self.arc_times(seg, np.zeros(len(seg)), self.seg_len)[:, 1])

    @cached_property
    def seg_cover(self) -> np.ndarray:
        """(2, S) per segment: the earliest time its robot is on it, and when it parks there [s].

        Row 0 is the start of :meth:`arc_times` at the segment's first point (a lower
        bound on every time interval on the segment); row 1, for a robot's last
        segment, the start of :meth:`arc_times` at its last point (it stays there
        from then on), ``inf`` for the others. The tether pass uses them to leave
        out what a robot parked in range already covers
        (:func:`planner.kernels.tether_pieces`).
        """
        seg = np.arange(len(self.seg_len))
        zero = np.zeros(len(seg))
        enter = self.arc_times(seg, zero, zero)[:, 0]
        last = np.append(self.seg_robot[1:] != self.seg_robot[:-1], True)[: len(seg)]
        park = np.full(len(seg), np.inf)
        park[last] = self.arc_times(seg[last], self.seg_len[last], self.seg_len[last])[:, 0]
        return np.ascontiguousarray(np.stack([enter, park]))

    @property
    def columns(self) -> kernels.Segments:
        """The segments as the compiled loops take them (with :attr:`_tables`).

        (starts, directions, unit directions, lengths, arc starts, robots, boxes,
        the time each is left for good: :attr:`seg_leave`).
        """
        return (
            self.seg_a,
            self._seg_dirs,
            self._seg_units,
            self.seg_len,
            self.seg_s0,
            self.seg_robot,
            self._seg_box,
            self.seg_leave,
        )

    def only(self, robots: np.ndarray) -> Traffic:
        """The segments of some robots (``robots``: (R,) mask), a view sharing the arc tables.

        Robot indices are kept: every query answered by the view equals the full
        one with the other robots disabled.
        """
        keep = np.asarray(robots, dtype=bool)[self.seg_robot]
        return self._view(keep)

    def _view(self, keep: np.ndarray) -> Traffic:
        got = Traffic(
            self.paths,
            self.seg_a[keep],
            self.seg_b[keep],
            self.seg_len[keep],
            self.seg_s0[keep],
            self.seg_robot[keep],
        )
        got.__dict__["_tables"] = self._tables  # shared: indexed by robot, not segment
        got.__dict__["_seg_dirs"] = self._seg_dirs[keep]
        got.__dict__["_seg_units"] = self._seg_units[keep]
        got.__dict__["seg_leave"] = self.seg_leave[keep]
        if "seg_cover" in self.__dict__:  # else the view computes its own, the same
            got.__dict__["seg_cover"] = np.ascontiguousarray(self.seg_cover[:, keep])
        got.__dict__["_seg_box"] = self._seg_box[keep]
        got.__dict__["_fronts"] = self._fronts  # shared: indexed like the arc tables
        return got

    def after(self, t: float) -> Traffic:
        """The segments still occupied at some time ≥ ``t`` (a view sharing the arc tables).

        Every conflict query answered by the view equals the full one at times ≥ ``t``.
        (The compiled passes skip the same segments themselves:
        :func:`planner.kernels.pairs._edge_pairs`.)
        """
        keep = self.seg_leave >= t
        return self if keep.all() else self._view(keep)

    def occupancy(
        self, points: np.ndarray, dist: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time intervals during which robots are closer than ``dist`` to points.

        Args:
            points: (P, 2) query points [m].
            dist: (R,) distance per robot [m]; non-positive disables a robot.

        Returns:
            (point index (n,), robot index (n,), intervals (n, 2) [s]).
        """
        pi, si, lo, hi = self.point_arc_ranges(points, dist)
        return pi, self.seg_robot[si], self.arc_times(si, lo, hi)

    def point_arc_ranges(
        self, points: np.ndarray, dist: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Where on each segment robots are closer than ``dist`` to points.

        Returns:
            (point index (n,), segment index (n,), arc range on the segment
            lo (n,), hi (n,) [m]).
        """
        z = np.zeros(0, int)
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(self.seg_len) == 0 or len(pts) == 0:
            return z, z, np.zeros(0), np.zeros(0)
        return kernels.point_ranges(
            pts,
            self.seg_a,
            self._seg_dirs,
            self.seg_len,
            self._seg_box,
            np.asarray(dist, dtype=float)[self.seg_robot],
        )

    def arc_times(
        self, seg: np.ndarray, lo: np.ndarray, hi: np.ndarray, headway: float = 0.0
    ) -> np.ndarray:
        """(n, 2) conservative times at which a robot is in arc range [lo, hi] of a segment.

        With ``headway`` > 0, from the first time its braking region reaches ``lo``
        (:meth:`fronts`).
        """
        s0 = self.seg_s0[seg]
        return self.times_in_arc_range(self.seg_robot[seg], s0 + lo, s0 + hi, headway)

    @cached_property
    def _seg_dirs(self) -> np.ndarray:
        """(S, 2) unit direction of each segment (zero for a point)."""
        ln = self.seg_len
        return np.where(
            ln[:, None] > 0, (self.seg_b - self.seg_a) / np.maximum(ln, 1e-300)[:, None], 0.0
        )

    @cached_property
    def _seg_units(self) -> np.ndarray:
        """(S, 2) unit direction of each segment, (1, 0) for a point (a line of length 0)."""
        return np.where(self.seg_len[:, None] > 0, self._seg_dirs, np.array([1.0, 0.0]))

    @cached_property
    def _seg_box(self) -> np.ndarray:
        """(S, 4) bounding box of each segment: x min, y min, x max, y max [m]."""
        return np.concatenate(
            [np.minimum(self.seg_a, self.seg_b), np.maximum(self.seg_a, self.seg_b)], axis=1
        )

    @cached_property
    def _tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """All robots' arc tables in one array, arc lengths shifted apart per robot.

        Returns (times, shifted arcs, shift per robot, first row, end row per robot).
        """
        ts, ss, off, first, end = [], [], [], [], []
        shift, row = 0.0, 0
        for p in self.paths:
            t, s = p.arc_table
            ts.append(t)
            ss.append(s + shift)
            off.append(shift)
            first.append(row)
            row += len(t)
            end.append(row)
            shift += float(s[-1]) + 1.0  # queries never reach the next robot's range
        if not ts:
            z = np.zeros(0)
            return z, z, z, np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        return (
            np.concatenate(ts),
            np.concatenate(ss),
            np.array(off),
            np.array(first),
            np.array(end),
        )

    @cached_property
    def _fronts(self) -> dict[float, np.ndarray]:
        return {}

    def fronts(self, headway: float) -> np.ndarray:
        """How far each robot's braking room reaches, row by row of :attr:`_tables` [m].

        Each path's :meth:`planner.timing.TimedPath.braking_reach` (computed once
        per path), shifted as its arcs are; non-decreasing and at least the arc, so
        the first time a robot's braking room reaches an arc is searched in it as
        the arc itself is. ``h`` ≤ 0: the arcs themselves. Cached per ``h``.
        """
        s_all, off = self._tables[1], self._tables[2]
        if headway <= 0:
            return s_all
        got = self._fronts.get(headway)
        if got is None:
            parts = [p.braking_reach(headway) + off[r] for r, p in enumerate(self.paths)]
            got = self._fronts[headway] = np.concatenate(parts) if parts else s_all
        return got

    def times_in_arc_range(
        self, robot: np.ndarray, s_lo: np.ndarray, s_hi: np.ndarray, headway: float = 0.0
    ) -> np.ndarray:
        """Conservative time intervals during which robots' arc lengths lie in [s_lo, s_hi].

        Args:
            robot: (Q,) robot index.
            s_lo: (Q,) lower cumulative arc lengths [m].
            s_hi: (Q,) upper cumulative arc lengths [m].
            headway: with > 0, from the first time the robot's braking region
                reaches ``s_lo`` (:meth:`fronts`) instead.

        Returns:
            (Q, 2) intervals [t_first, t_last] [s] that contain the exact ones
            (widened by at most one table step); ``inf`` when the robot stays in
            range after arriving. One binary search per query, in its robot's rows.
        """
        t, s, off, first, end = self._tables
        robot = np.asarray(robot, dtype=np.int64)
        if len(robot) == 0:
            return np.zeros((0, 2))
        return kernels.arc_windows(
            t,
            s,
            off,
            first,
            end,
            robot,
            np.asarray(s_lo, float),
            np.asarray(s_hi, float),
            self.fronts(headway),
        )
