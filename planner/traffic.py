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
from planner.geometry import disc_chords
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
        a, b, ln, s0, rob = [], [], [], [], []
        for r, p in enumerate(paths):
            wp = p.waypoints
            if len(wp) == 1:
                a.append(wp[:1])
                b.append(wp[:1])
                ln.append(np.zeros(1))
                s0.append(np.zeros(1))
                rob.append(np.array([r]))
                continue
            a.append(wp[:-1])
            b.append(wp[1:])
            ln.append(p.lengths)
            s0.append(p.cumulative[:-1])
            rob.append(np.full(len(wp) - 1, r))
        if not a:
            z2, z1 = np.zeros((0, 2)), np.zeros(0)
            return Traffic((), z2, z2, z1, z1, np.zeros(0, dtype=int))
        return Traffic(
            tuple(paths),
            np.concatenate(a),
            np.concatenate(b),
            np.concatenate(ln),
            np.concatenate(s0),
            np.concatenate(rob),
        )

    def __len__(self) -> int:
        return len(self.paths)

    @cached_property
    def seg_leave(self) -> np.ndarray:
        """(S,) time after which a segment's robot is never on it again [s].

        Conservative: the end of :meth:`arc_times` over the whole segment (``inf`` for
        a robot's last segment).
        """
        seg = np.arange(len(self.seg_len))
        return self.arc_times(seg, np.zeros(len(seg)), self.seg_len)[:, 1]

    @cached_property
    def _leave_sorted(self) -> np.ndarray:
        return np.sort(self.seg_leave)

    @cached_property
    def _views(self) -> dict[int, Traffic]:
        return {}

    @property
    def columns(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The segments as the compiled loops take them (with :attr:`_tables`).

        (starts, directions, unit directions, lengths, arc starts, robots, boxes).
        """
        return (
            self.seg_a,
            self._seg_dirs,
            self._seg_units,
            self.seg_len,
            self.seg_s0,
            self.seg_robot,
            self._seg_box,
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
        got.__dict__["_seg_box"] = self._seg_box[keep]
        return got

    def after(self, t: float) -> Traffic:
        """The segments still occupied at some time ≥ ``t`` (a view sharing the arc tables).

        Every conflict query answered by the view equals the full one at times ≥ ``t``.
        Views are cached by how many segments they drop.
        """
        drop = int(np.searchsorted(self._leave_sorted, t, side="left"))
        if drop == 0:
            return self
        got = self._views.get(drop)
        if got is None:
            got = self._views[drop] = self._view(self.seg_leave >= t)
        return got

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
        lo, hi = disc_chords(
            self.seg_a[None],
            self._seg_dirs[None],
            self.seg_len[None],
            pts[:, None],
            dist[self.seg_robot][None],
        )
        pi, si = np.nonzero(lo <= hi)
        return pi, si, lo[pi, si], hi[pi, si]

    def arc_times(self, seg: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(n, 2) conservative times at which a robot is in arc range [lo, hi] of a segment."""
        s0 = self.seg_s0[seg]
        return self.times_in_arc_range(self.seg_robot[seg], s0 + lo, s0 + hi)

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

    def near_pairs(
        self, origins: np.ndarray, dirs: np.ndarray, lengths: np.ndarray, dist: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Where straight edges pass closer than a distance to traffic segments.

        The points of edge j, ``origins[j] + σ dirs[j]`` with σ in [0, lengths[j]],
        within ``dist[j, robot]`` of segment s form one interval of σ (the
        segment's capsule is convex). Pairs whose bounding boxes (grown by the
        distance) are apart are skipped before the exact test.

        Args:
            origins: (E, 2) edge starts [m].
            dirs: (E, 2) unit directions.
            lengths: (E,) edge lengths [m].
            dist: (E, R) distance per edge and traffic robot [m] (≤ 0 disables).

        Returns:
            (edge index (n,), segment index (n,), lo (n,), hi (n,) [m]): the
            non-empty intervals.
        """
        ends = origins + lengths[:, None] * dirs
        grow = np.max(dist, axis=1, initial=0.0)[:, None]
        e_lo = np.minimum(origins, ends) - grow
        e_hi = np.maximum(origins, ends) + grow
        box = self._seg_box
        ej, si = np.nonzero(
            (box[None, :, 0] <= e_hi[:, None, 0])
            & (box[None, :, 2] >= e_lo[:, None, 0])
            & (box[None, :, 1] <= e_hi[:, None, 1])
            & (box[None, :, 3] >= e_lo[:, None, 1])
        )
        lo, hi = kernels.capsule_chords_flat(
            origins[ej],
            dirs[ej],
            lengths[ej],
            self.seg_a[si],
            self._seg_dirs[si],
            self.seg_len[si],
            dist[ej, self.seg_robot[si]],
        )
        near = lo <= hi
        return ej[near], si[near], lo[near], hi[near]

    def edge_piece_ranges(
        self,
        origins: np.ndarray,
        dirs: np.ndarray,
        lengths: np.ndarray,
        piece_edge: np.ndarray,
        piece_lo: np.ndarray,
        piece_hi: np.ndarray,
        dist: np.ndarray,
        extra: np.ndarray | None = None,
        piece_t0: np.ndarray | None = None,
        t_from: float = -np.inf,
        lens: bool = False,
        skip: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Where traffic robots come within a distance of pieces of straight edges.

        The array form of what the search's compiled passes do per batch of
        edges (:func:`planner.kernels.separation_forbidden`,
        :func:`planner.kernels.tether_pieces`), and their reference in the tests.

        A piece is the part [piece_lo, piece_hi] (arc length) of an edge (a
        point when they are equal: a sample of a motion). For
        each (piece, traffic segment) pair that can be closer than the
        distance — found from :meth:`near_pairs`, so the cost grows with
        the encounters, not with pieces × segments — the arc range of the
        segment within the distance of the piece (the segment's chord of the
        piece's capsule, exact) is returned.

        Args:
            origins: (E, 2) edge starts [m].
            dirs: (E, 2) unit directions.
            lengths: (E,) edge lengths [m].
            piece_edge: (K,) edge of each piece, non-decreasing.
            piece_lo: (K,) start of each piece on its edge (arc length),
                non-decreasing within an edge [m].
            piece_hi: (K,) end of each piece, likewise [m].
            dist: (E, R) distance per edge and traffic robot [m] (≤ 0 disables).
            extra: optional (K,) distance added per piece [m].
            piece_t0: optional (K,) time since departure at which the piece
                starts, non-decreasing within an edge [s]; with ``t_from``:
            t_from: departures of interest start here [s]. A (piece, segment)
                pair is skipped when the segment's robot is never within the
                distance of the piece's whole edge after ``t_from`` plus the
                piece's start time (it only matters for earlier departures):
                most pairs, since the robots planned before are mostly ahead.
            lens: return instead the arc range of the segment within the
                distance of *every* point of the piece (of both its ends: the
                lens of two discs), where a robot is in range of the whole piece.
            skip: optional (E,) edges not to evaluate (no pieces of them are returned).

        Returns:
            (piece index (n,), segment index (n,), arc range lo (n,), hi (n,) on
            the segment [m]).
        """
        z = np.zeros(0, int)
        empty = z, z, np.zeros(0), np.zeros(0)
        if len(self.seg_len) == 0 or len(piece_edge) == 0:
            return empty
        if extra is not None:
            most = np.zeros(len(origins))
            np.maximum.at(most, piece_edge, extra)
            reach = np.where(dist > 0, dist + most[:, None], 0.0)
        else:
            reach = dist
        if skip is not None and skip.any():
            todo = np.flatnonzero(~skip)
            ej, si, lo, hi = self.near_pairs(origins[todo], dirs[todo], lengths[todo], reach[todo])
            ej = todo[ej]
        else:
            ej, si, lo, hi = self.near_pairs(origins, dirs, lengths, reach)
        if len(ej) == 0:
            return empty
        # the pieces of edge ej overlapping its chord [lo, hi] of segment si's capsule
        span = float(np.max(lengths)) + 1.0
        base = piece_edge * span
        k0 = np.searchsorted(base + piece_hi, ej * span + lo, side="left")
        k1 = np.searchsorted(base + piece_lo, ej * span + hi, side="right")
        if piece_t0 is not None and t_from > -np.inf:
            # the last time segment si's robot is near edge ej: pieces starting (since
            # departure) later than that less t_from only matter for earlier departures
            near_lo, near_hi = kernels.capsule_chords_flat(
                self.seg_a[si],
                self._seg_units[si],
                self.seg_len[si],
                origins[ej],
                dirs[ej],
                lengths[ej],
                reach[ej, self.seg_robot[si]],
            )
            last = self.arc_times(si, near_lo, near_hi)[:, 1]
            last = np.where(near_lo <= near_hi, last, np.inf)  # round-off: keep the pair
            t_span = float(np.max(piece_t0)) + 1.0
            cut = np.clip(last - t_from, -0.5, t_span - 0.5)
            k_t = np.searchsorted(piece_edge * t_span + piece_t0, ej * t_span + cut, side="right")
            k1 = np.minimum(k1, k_t)
        return kernels.piece_chords(
            ej,
            si,
            k0,
            k1,
            dist[ej, self.seg_robot[si]],
            piece_edge,
            piece_lo,
            piece_hi,
            np.zeros(0) if extra is None else extra,
            origins,
            dirs,
            self.seg_a,
            self._seg_dirs,
            self._seg_units,
            self.seg_len,
            lens,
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

    def times_in_arc_range(
        self, robot: np.ndarray, s_lo: np.ndarray, s_hi: np.ndarray
    ) -> np.ndarray:
        """Conservative time intervals during which robots' arc lengths lie in [s_lo, s_hi].

        Args:
            robot: (Q,) robot index.
            s_lo: (Q,) lower cumulative arc lengths [m].
            s_hi: (Q,) upper cumulative arc lengths [m].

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
            t, s, off, first, end, robot, np.asarray(s_lo, float), np.asarray(s_hi, float)
        )


def capsule_chords(
    origin: np.ndarray,
    direction: np.ndarray,
    length: np.ndarray,
    core_a: np.ndarray,
    core_u: np.ndarray,
    core_len: np.ndarray,
    dist: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Where lines come within a distance of segments, elementwise (broadcasting).

    The points ``origin + σ direction`` (σ in [0, length], ``direction`` a unit
    vector) within ``dist`` of the segment ``core_a + x core_u`` (x in
    [0, core_len], ``core_u`` a unit vector, or anything when ``core_len`` is 0)
    form one interval of σ, the line's chord of the segment's capsule (convex):
    the hull of its chords of the two end discs and of the swept rectangle.
    Widened by 1e-9 against round-off.

    Returns:
        (lo, hi) [m]; empty as lo > hi (also where ``dist`` ≤ 0).
    """
    o, e, c, u = (np.asarray(x, dtype=float) for x in (origin, direction, core_a, core_u))
    length, core_len, dist = (np.asarray(x, dtype=float) for x in (length, core_len, dist))
    shape = np.broadcast_shapes(
        o.shape[:-1], e.shape[:-1], c.shape[:-1], u.shape[:-1], length.shape, core_len.shape
    )
    shape = np.broadcast_shapes(shape, dist.shape)

    def rows(x: np.ndarray, pts: bool) -> np.ndarray:
        full = np.broadcast_to(x, (*shape, 2) if pts else shape)
        return np.ascontiguousarray(full).reshape((-1, 2) if pts else -1)

    lo, hi = kernels.capsule_chords_flat(
        rows(o, True),
        rows(e, True),
        rows(length, False),
        rows(c, True),
        rows(u, True),
        rows(core_len, False),
        rows(dist, False),
    )
    return lo.reshape(shape), hi.reshape(shape)
