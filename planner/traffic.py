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
            keep = self.seg_leave >= t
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
            got.__dict__["seg_leave"] = self.seg_leave[keep]
            self._views[drop] = got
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
        seg = np.arange(len(self.seg_len))
        if len(seg) == 0 or len(pts) == 0:
            return z, z, np.zeros(0), np.zeros(0)
        a = self.seg_a[seg]
        ln = self.seg_len[seg]
        e = self._seg_dirs[seg]
        dd = dist[self.seg_robot[seg]]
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
        return pi, seg[si], lo[pi, si], hi[pi, si]

    def arc_times(self, seg: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(n, 2) conservative times at which a robot is in arc range [lo, hi] of a segment."""
        s0 = self.seg_s0[seg]
        return self.times_in_arc_range(self.seg_robot[seg], s0 + lo, s0 + hi)

    def _line_geometry(
        self, origins: np.ndarray, dirs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per (edge, segment): the point ``origins + σ dirs`` relative to the segment.

        With w(σ) = origins + σ dirs - seg_a and u the segment's unit direction:
        along(σ) = al0 + σ al1, across(σ) = ac0 + σ ac1, |w(σ)|² = c0 + 2σ c1 + σ².
        Each (E, S).
        """
        u = self._seg_dirs
        w0 = origins[:, None] - self.seg_a[None]  # (E, S, 2)
        al0 = w0[..., 0] * u[None, :, 0] + w0[..., 1] * u[None, :, 1]
        al1 = dirs @ u.T
        ac0 = w0[..., 0] * u[None, :, 1] - w0[..., 1] * u[None, :, 0]
        ac1 = dirs[:, None, 0] * u[None, :, 1] - dirs[:, None, 1] * u[None, :, 0]
        c0 = w0[..., 0] ** 2 + w0[..., 1] ** 2
        c1 = w0[..., 0] * dirs[:, None, 0] + w0[..., 1] * dirs[:, None, 1]
        return al0, al1, ac0, ac1, c0, c1

    @cached_property
    def _seg_dirs(self) -> np.ndarray:
        """(S, 2) unit direction of each segment (zero for a point)."""
        ln = self.seg_len
        return np.where(
            ln[:, None] > 0, (self.seg_b - self.seg_a) / np.maximum(ln, 1e-300)[:, None], 0.0
        )

    def line_intervals(
        self,
        origins: np.ndarray,
        dirs: np.ndarray,
        lengths: np.ndarray,
        dist: np.ndarray,
        geometry: tuple[np.ndarray, ...] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Where straight edges pass closer than a distance to each traffic segment.

        The points of edge j, ``origins[j] + σ dirs[j]`` with σ in [0, lengths[j]],
        within ``dist[j, robot]`` of segment s form one interval of σ (the
        segment's capsule is convex).

        Args:
            origins: (E, 2) edge starts [m].
            dirs: (E, 2) unit directions.
            lengths: (E,) edge lengths [m].
            dist: (E, R) distance per edge and traffic robot [m] (≤ 0 disables).
            geometry: :meth:`_line_geometry` of the edges, if already computed.

        Returns:
            (lo, hi), each (E, S) [m]; empty where lo > hi.
        """
        al0, al1, ac0, ac1, c0, c1 = geometry or self._line_geometry(origins, dirs)
        ln = self.seg_len[None]
        d = dist[:, self.seg_robot]
        d2 = d * d
        inf = np.inf

        def disc(sc: np.ndarray, w2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            h2 = d2 - (w2 - sc * sc)
            h = np.sqrt(np.maximum(h2, 0.0))
            ok = h2 >= 0
            return np.where(ok, sc - h, inf), np.where(ok, sc + h, -inf)

        # the discs around both ends (σ of the closest approach, squared distance at σ=0)
        lo_a, hi_a = disc(-c1, c0)
        lo_b, hi_b = disc(ln * al1 - c1, c0 - 2 * ln * al0 + ln * ln)
        # the rectangle swept by the segment: 0 ≤ along ≤ length and |across| ≤ d
        lo_r, hi_r = _linear_range(al0, al1, 0.0, ln)
        lo_c, hi_c = _linear_range(ac0, ac1, -d, d)
        lo_r, hi_r = np.maximum(lo_r, lo_c), np.minimum(hi_r, hi_c)
        rect = (hi_r >= lo_r) & (ln > 0)
        lo_r, hi_r = np.where(rect, lo_r, inf), np.where(rect, hi_r, -inf)
        lo = np.minimum(np.minimum(lo_a, lo_b), lo_r)
        hi = np.maximum(np.maximum(hi_a, hi_b), hi_r)
        on = d > 0
        lo = np.where(on, np.maximum(lo - 1e-9, 0.0), inf)
        hi = np.where(on, np.minimum(hi + 1e-9, lengths[:, None]), -inf)
        return lo, hi

    def edge_arc_ranges(
        self,
        origins: np.ndarray,
        dirs: np.ndarray,
        lengths: np.ndarray,
        sample_edge: np.ndarray,
        sample_arc: np.ndarray,
        dist: np.ndarray,
        block: int = 1,
        extra: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`point_arc_ranges` for sample points along many straight edges at once.

        Only (sample, segment) pairs that can be closer than the distance are
        evaluated (from :meth:`line_intervals`), so the cost grows with the
        number of encounters, not with samples × segments. With ``block`` > 1,
        runs of up to ``block`` consecutive samples meeting the same traffic
        segment share one interval: the union of their arc ranges on that
        segment, mapped to time (a superset of each sample's interval).

        Args:
            origins: (E, 2) edge starts [m].
            dirs: (E, 2) unit directions.
            lengths: (E,) edge lengths [m].
            sample_edge: (K,) edge of each sample, non-decreasing.
            sample_arc: (K,) arc length of each sample on its edge, non-decreasing
                within an edge [m].
            dist: (E, R) distance per edge and traffic robot [m].
            block: samples per run.
            extra: optional (K,) distance added per sample [m] (pruning uses
                ``dist`` plus the largest ``extra`` of each edge).

        Returns:
            (first sample index (n,), last sample index (n,), segment index (n,),
            arc range lo (n,), hi (n,) on the segment [m]).
        """
        z = np.zeros(0, int)
        empty = z, z, z, np.zeros(0), np.zeros(0)
        if len(self.seg_len) == 0 or len(sample_edge) == 0:
            return empty
        geo = self._line_geometry(origins, dirs)
        if extra is not None:
            most = np.zeros(len(origins))
            np.maximum.at(most, sample_edge, extra)
            reach = np.where(dist > 0, dist + most[:, None], 0.0)
        else:
            reach = dist
        lo, hi = self.line_intervals(origins, dirs, lengths, reach, geo)
        ej, si = np.nonzero(lo <= hi)
        if len(ej) == 0:
            return empty
        span = float(np.max(lengths)) + 1.0
        key = sample_edge * span + sample_arc
        k0 = np.searchsorted(key, ej * span + lo[ej, si], side="left")
        k1 = np.searchsorted(key, ej * span + hi[ej, si], side="right")
        cnt = np.maximum(k1 - k0, 0)
        total = int(cnt.sum())
        if total == 0:
            return empty
        starts = np.cumsum(cnt) - cnt
        pk = np.repeat(k0 - starts, cnt) + np.arange(total)
        al0, al1, _, _, c0, c1 = (np.repeat(g[ej, si], cnt) for g in geo)
        ln = np.repeat(self.seg_len[si], cnt)
        rob_p = self.seg_robot[si]
        dd = np.repeat(dist[ej, rob_p], cnt)
        sig = sample_arc[pk]
        if extra is not None:
            dd = dd + extra[pk]
        along = al0 + sig * al1
        half2 = dd * dd - (c0 + sig * (2 * c1 + sig) - along * along)
        half = np.sqrt(np.maximum(half2, 0.0))
        s_lo = np.maximum(along - half, 0.0)
        s_hi = np.minimum(along + half, ln)
        hit = (half2 > 0) & (s_lo <= s_hi)
        if not hit.any():
            return empty
        pair = np.repeat(np.arange(len(cnt)), cnt)[hit]
        pk, s_lo, s_hi = pk[hit], s_lo[hit], s_hi[hit]
        k_last = pk
        if block > 1:
            local = (np.arange(total) - np.repeat(starts, cnt))[hit]
            run = pair * (int(cnt.max()) // block + 1) + local // block
            first = np.concatenate([[0], np.flatnonzero(np.diff(run)) + 1])
            s_lo = np.minimum.reduceat(s_lo, first)
            s_hi = np.maximum.reduceat(s_hi, first)
            k_last = pk[np.concatenate([first[1:], [len(pk)]]) - 1]
            pk, pair = pk[first], pair[first]
        return pk, k_last, si[pair], s_lo, s_hi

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
            range after arriving. One searchsorted over all robots' tables.
        """
        t, s, off, first, end = self._tables
        lo_i = np.searchsorted(s, s_lo + off[robot] - 1e-12, side="left") - 1
        hi_i = np.searchsorted(s, s_hi + off[robot] + 1e-12, side="right")
        t_lo = np.where(lo_i < first[robot], 0.0, t[np.clip(lo_i, 0, len(t) - 1)])
        t_hi = np.where(hi_i >= end[robot], np.inf, t[np.clip(hi_i, 0, len(t) - 1)])
        return np.stack([t_lo, t_hi], axis=-1)


def _linear_range(
    f0: np.ndarray, f1: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Interval of x where lo ≤ f0 + f1 x ≤ hi (elementwise; empty as (inf, -inf))."""
    flat = np.abs(f1) < 1e-12
    safe = np.where(flat, 1.0, f1)
    x1 = (lo - f0) / safe
    x2 = (hi - f0) / safe
    inside = (f0 >= lo) & (f0 <= hi)
    xlo = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(x1, x2))
    xhi = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(x1, x2))
    return xlo, xhi
