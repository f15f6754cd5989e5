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

    def near_segments(
        self, p: np.ndarray, q: np.ndarray, dist: np.ndarray, seg_dist: np.ndarray | None = None
    ) -> np.ndarray:
        """Indices of segments closer than ``dist[robot]`` to the segment p→q.

        ``seg_dist`` (from :meth:`segment_distances`) avoids recomputing the distances.
        """
        if len(self.seg_len) == 0:
            return np.zeros(0, dtype=int)
        d = self.segment_distances(p, q) if seg_dist is None else seg_dist
        return np.flatnonzero(d < dist[self.seg_robot])

    def segment_distances(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(S,) distance from the segment p→q to every traffic segment [m]."""
        return segment_segment_distance(p, q, self.seg_a, self.seg_b)

    def occupancy(
        self, points: np.ndarray, dist: np.ndarray, segments: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time intervals during which robots are closer than ``dist`` to points.

        Args:
            points: (P, 2) query points [m].
            dist: (R,) distance per robot [m]; non-positive disables a robot.
            segments: optional subset of segment indices to consider.

        Returns:
            (point index (n,), robot index (n,), intervals (n, 2) [s]).
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        seg = np.arange(len(self.seg_len)) if segments is None else np.asarray(segments)
        if len(seg) == 0 or len(pts) == 0:
            return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2))
        a = self.seg_a[seg]
        ln = self.seg_len[seg]
        e = np.where(ln[:, None] > 0, (self.seg_b[seg] - a) / np.maximum(ln, 1e-300)[:, None], 0.0)
        rob = self.seg_robot[seg]
        dd = dist[rob]
        w = pts[:, None, :] - a[None]  # (P, S, 2)
        along = np.einsum("psd,sd->ps", w, e)
        perp2 = np.einsum("psd,psd->ps", w, w) - along * along
        half2 = dd[None] ** 2 - perp2
        hit = half2 > 0
        half = np.sqrt(np.where(hit, half2, 0.0))
        lo = np.clip(along - half, 0.0, None)
        hi = np.minimum(along + half, ln[None])
        hit &= (lo <= hi) & (dd[None] > 0)
        pi, si = np.nonzero(hit)
        if len(pi) == 0:
            return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2))
        s0 = self.seg_s0[seg][si]
        s_lo = s0 + lo[pi, si]
        s_hi = s0 + hi[pi, si]
        ri = rob[si]
        return pi, ri, self.times_in_arc_range(ri, s_lo, s_hi)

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
        """:meth:`TimedPath.times_in_arc_range` for many robots at once (one searchsorted)."""
        t, s, off, first, end = self._tables
        lo_i = np.searchsorted(s, s_lo + off[robot] - 1e-12, side="left") - 1
        hi_i = np.searchsorted(s, s_hi + off[robot] + 1e-12, side="right")
        t_lo = np.where(lo_i < first[robot], 0.0, t[np.clip(lo_i, 0, len(t) - 1)])
        t_hi = np.where(hi_i >= end[robot], np.inf, t[np.clip(hi_i, 0, len(t) - 1)])
        return np.stack([t_lo, t_hi], axis=-1)


def segment_segment_distance(
    p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray:
    """Distance between segment p→q and each segment a_i→b_i (S,) [m]."""
    p = np.asarray(p, float)
    q = np.asarray(q, float)

    def point_seg(x: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
        d = s1 - s0
        dd = np.einsum("...d,...d->...", d, d)
        t = np.clip(np.einsum("...d,...d->...", x - s0, d) / np.where(dd > 0, dd, 1.0), 0, 1)
        r = x - (s0 + t[..., None] * d)
        return np.sqrt(np.einsum("...d,...d->...", r, r))

    dist = np.minimum.reduce(
        [
            point_seg(p[None], a, b),
            point_seg(q[None], a, b),
            point_seg(a, p[None], q[None]),
            point_seg(b, p[None], q[None]),
        ]
    )
    # proper crossings have distance 0
    d1 = q - p
    c1 = d1[0] * (a[:, 1] - p[1]) - d1[1] * (a[:, 0] - p[0])
    c2 = d1[0] * (b[:, 1] - p[1]) - d1[1] * (b[:, 0] - p[0])
    d2 = b - a
    c3 = d2[:, 0] * (p[1] - a[:, 1]) - d2[:, 1] * (p[0] - a[:, 0])
    c4 = d2[:, 0] * (q[1] - a[:, 1]) - d2[:, 1] * (q[0] - a[:, 0])
    crossing = (c1 * c2 < 0) & (c3 * c4 < 0)
    return np.where(crossing, 0.0, dist)
