"""The compiled loops (planner.kernels) against plain numpy references and brute force."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from planner import kernels
from planner.geometry import disc_chords
from planner.intervals import grouped_gaps, grouped_merge, merge
from planner.kernels import grouping
from planner.traffic import Traffic
from tests import reference as ref


def _units(rng, n):
    a = rng.uniform(0, 2 * np.pi, n)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def test_capsule_chords_equal_the_array_expression_and_brute_force():
    rng = np.random.default_rng(3)
    n = 4000
    o, e, c, u = (
        rng.uniform(-4, 4, (n, 2)),
        _units(rng, n),
        rng.uniform(-4, 4, (n, 2)),
        _units(rng, n),
    )
    length, core_len, dist = rng.uniform(0, 6, n), rng.uniform(0, 3, n), rng.uniform(-0.5, 3, n)
    core_len[::7] = 0.0  # points
    e[::11] = u[::11]  # parallel
    e[::13] = -u[::13]
    got = [
        kernels.capsule_chord(*o[i], *e[i], length[i], *c[i], *u[i], core_len[i], dist[i])
        for i in range(n)
    ]
    lo, hi = np.array(got).T
    ref_lo, ref_hi = ref.capsule_chords(o, e, length, c, u, core_len, dist)
    hit = ref_lo <= ref_hi
    assert np.array_equal(lo <= hi, hit)
    assert np.array_equal(lo[hit], ref_lo[hit]) and np.array_equal(hi[hit], ref_hi[hit])
    # brute force: sampled points of the line against their distance to the segment
    sig = np.linspace(0, 1, 200)[None] * length[:, None]
    p = o[:, None] + sig[..., None] * e[:, None]
    x = np.clip(np.einsum("nkd,nd->nk", p - c[:, None], u), 0, core_len[:, None])
    d = np.linalg.norm(p - (c[:, None] + x[..., None] * u[:, None]), axis=2)
    inside = (sig >= lo[:, None]) & (sig <= hi[:, None])
    assert not np.any((d < dist[:, None] - 1e-7) & ~inside)
    assert not np.any((d > dist[:, None] + 1e-7) & inside)


def test_point_ranges_equal_the_dense_array_expression():
    """The compiled (point, segment) chords: the dense table's, pair for pair, bit for bit."""
    rng = np.random.default_rng(5)
    for n_pts, n_segs in ((0, 5), (7, 0), (40, 30), (300, 120)):
        a = rng.uniform(0, 20, (n_segs, 2))
        b = a + rng.uniform(-4, 4, (n_segs, 2))
        b[::6] = a[::6]  # a robot standing: a point
        ln = np.linalg.norm(b - a, axis=1)
        u = np.where(ln[:, None] > 0, (b - a) / np.maximum(ln, 1e-300)[:, None], 0.0)
        box = np.concatenate([np.minimum(a, b), np.maximum(a, b)], axis=1)
        dist = rng.uniform(-0.2, 2.0, n_segs)
        pts = rng.uniform(0, 20, (n_pts, 2))
        k = min(n_pts, n_segs)  # points at the distance from a segment's end exactly
        pts[:k] = a[:k] + np.stack([np.zeros(k), dist[:k]], axis=1)
        got = kernels.point_ranges(pts, a, u, ln, box, dist)
        lo, hi = disc_chords(a[None], u[None], ln[None], pts[:, None], dist[None])
        pi, si = np.nonzero(lo <= hi)
        assert np.array_equal(got[0], pi) and np.array_equal(got[1], si)
        assert np.array_equal(got[2], lo[pi, si]) and np.array_equal(got[3], hi[pi, si])


@settings(max_examples=150, deadline=None)
@given(
    rows=st.lists(
        st.tuples(st.integers(0, 3), st.sampled_from([0.0, 0.0, 0.01, 0.5, 2.0])), min_size=1
    ),
    queries=st.lists(
        st.tuples(st.integers(0, 3), st.floats(-0.5, 1.0), st.floats(0.0, 1.0)), min_size=1
    ),
    sort=st.booleans(),
)
def test_arc_windows_equal_a_search_of_the_whole_table(rows, queries, sort):
    # four robots' monotone arc tables (with waits: repeated values), shifted apart
    t_parts, s_parts, off, first, end, top = [], [], [], [], [], []
    shift, row = 0.0, 0
    for r in range(4):
        steps = [step for rr, step in rows if rr == r] or [0.0]
        s = np.concatenate([[0.0], np.cumsum(steps)])
        t_parts.append(np.arange(len(s)) * 0.01)
        s_parts.append(s + shift)
        off.append(shift)
        first.append(row)
        row += len(s)
        end.append(row)
        top.append(s[-1])
        shift += s[-1] + 1.0
    t, s = np.concatenate(t_parts), np.concatenate(s_parts)
    off, first, end, top = np.array(off), np.array(first), np.array(end), np.array(top)
    if sort:
        queries = sorted(queries)
    robot = np.array([q[0] for q in queries])
    # queries stay within a robot's own arc range (give or take half a metre), as the
    # planner's do: robots are shifted 1 m apart
    s_lo = np.maximum(np.array([q[1] for q in queries]) * (top[robot] + 0.5), -0.5)
    s_hi = np.minimum(s_lo + np.array([q[2] for q in queries]) * top[robot], top[robot] + 0.5)
    got = kernels.arc_windows(t, s, off, first, end, robot, s_lo, s_hi, s)
    lo_i = np.searchsorted(s, s_lo + off[robot] - 1e-12, side="left") - 1
    hi_i = np.searchsorted(s, s_hi + off[robot] + 1e-12, side="right")
    t_lo = np.where(lo_i < first[robot], 0.0, t[np.clip(lo_i, 0, len(t) - 1)])
    t_hi = np.where(hi_i >= end[robot], np.inf, t[np.clip(hi_i, 0, len(t) - 1)])
    assert np.array_equal(got, np.stack([t_lo, t_hi], axis=1))


def _sorted_reference(group, iv):
    """Rows by group, then by the planner's start key, stably (what the kernels follow)."""
    fin = iv[np.isfinite(iv)]
    lo = float(fin.min()) - 1.0 if len(fin) else -1.0
    hi = float(fin.max()) + 1.0 if len(fin) else 1.0
    key = group * (hi - lo + 1.0) + (np.clip(iv[:, 0], lo, hi) - lo)
    return np.argsort(key, kind="stable")


def test_group_order_is_a_stable_sort_of_the_key():
    rng = np.random.default_rng(6)
    for n_groups, n in ((3, 40), (2, 500), (4000, 3000)):  # small groups, large ones, big keys
        group = rng.integers(0, n_groups, n)
        iv = np.sort(rng.uniform(0, 50, (n, 2)), axis=1)
        iv[::3, 0] = np.round(iv[::3, 0])  # ties
        iv[::5] += 1e-10 * rng.random((len(iv[::5]), 2))  # starts the key rounds together
        iv[::17, 0] = -np.inf
        got = grouping._group_order(group, iv, n_groups)
        assert np.array_equal(got, _sorted_reference(group, iv))


def test_grouped_gaps_and_merge_against_merge_and_sampled_cover_per_group():
    rng = np.random.default_rng(7)
    x = rng.uniform(-3, 26, 3000)  # sample instants (never on an interval's end)
    for trial in range(300):
        n_groups, n = int(rng.integers(1, 8)), int(rng.integers(0, 60))
        group = rng.integers(0, n_groups, n)
        a = np.where(rng.random(n) < 0.3, np.round(rng.uniform(-2, 20, n)), rng.uniform(-2, 20, n))
        iv = np.stack([a, a + rng.choice([0.0, 0.5, 3.0, -1.0, np.inf], n)], axis=1)
        lo, hi = (0.0, 25.0) if trial % 2 else (-np.inf, np.inf)
        gi, gaps = grouped_gaps(group, iv, n_groups, lo, hi)
        g, m = grouped_merge(group, iv)
        assert np.all(np.diff(g) >= 0)
        for k in range(n_groups):
            mine = iv[group == k]
            assert np.array_equal(m[g == k], merge(mine))
            covered = np.any((x[:, None] >= mine[:, 0]) & (x[:, None] <= mine[:, 1]), axis=1)
            gk = gaps[gi == k]
            in_gap = np.any((x[:, None] > gk[:, 0]) & (x[:, None] < gk[:, 1]), axis=1)
            horizon = (x > lo) & (x < hi)
            assert np.array_equal(in_gap, ~covered & horizon)


@pytest.mark.parametrize("headway", [0.0, 0.8])
def test_separation_kernel_equals_the_array_composition(headway):
    """The compiled separation pass forbids exactly what the array steps forbid
    (pieces, edge_piece_ranges, arc tables, windows), and closes an edge only where
    a parked robot forbids every departure from t_from on."""
    from planner.sipp import BLOCK_TIME, SafeIntervalPlanner
    from tests.test_sipp_batch import _random_graph, _random_traffic

    rng = np.random.default_rng(11)
    checked = closed_seen = 0
    for _ in range(8):
        traffic, lim = _random_traffic(rng, 6)
        g = _random_graph(rng)
        sep = np.full(len(traffic), 0.6)
        sep[0] = 0.0  # one robot ignored
        sipp = SafeIntervalPlanner(
            g, lim, traffic, sep, np.zeros(len(traffic), bool), 5.0, headway=headway
        )
        for u in range(4):
            nbr, lengths = g.neighbors(u)
            o = np.repeat(g.points[u][None], len(nbr), axis=0)
            e = ref.Edges(o, (g.points[nbr] - o) / lengths[:, None], lengths, sipp.profiles_from(u))
            for t_from in (0.0, 6.0, 20.0):
                view = traffic.after(t_from)
                closed, edge, forb = ref.separation_forbidden(sipp, e, view, t_from)
                pe, t0, t1, a0, a1 = ref.pieces(e.table, np.ceil(e.table.duration / BLOCK_TIME))
                dist = np.broadcast_to(sipp._sep_cert[None], (len(lengths), len(sep)))
                extra = None
                if headway:
                    mid = np.clip(e.table.duration[pe] / 2, t0, t1)
                    extra = headway * e.table.speed(pe, mid)
                k, seg, lo, hi = ref.edge_piece_ranges(
                    view,
                    e.origins,
                    e.dirs,
                    e.lengths,
                    pe,
                    a0,
                    a1,
                    dist,
                    extra,
                    t0,
                    t_from,
                    skip=closed,
                )
                want = view.arc_times(seg, lo, hi, headway) - np.stack([t1[k], t0[k]], axis=1)
                g_ref, m_ref = grouped_merge(pe[k], want)
                g_got, m_got = grouped_merge(edge, forb)
                assert np.array_equal(g_ref, g_got) and np.array_equal(m_ref, m_got)
                checked += len(g_ref)
                # a closed edge: the full evaluation forbids every departure from t_from on
                k, seg, lo, hi = ref.edge_piece_ranges(
                    traffic, e.origins, e.dirs, e.lengths, pe, a0, a1, dist, extra
                )
                full = traffic.arc_times(seg, lo, hi, headway) - np.stack([t1[k], t0[k]], axis=1)
                g_all, m_all = grouped_merge(pe[k], full)
                for c in np.flatnonzero(closed):
                    mine = m_all[g_all == c]
                    assert np.any((mine[:, 0] <= t_from) & np.isinf(mine[:, 1]))
                    closed_seen += 1
    assert checked > 100 and closed_seen > 0


def _tether_cases(rng, teams, robots, share, comm, vertices):
    """Random tether cases: (traffic, reach, the edges out of a vertex) for ``teams``
    random traffics of ``robots`` robots, each a tether robot with probability
    ``share``, range ``comm``, the edges out of the first ``vertices`` vertices of a
    random graph per traffic."""
    from planner.sipp import SafeIntervalPlanner
    from tests.test_sipp_batch import _random_graph, _random_traffic

    for _ in range(teams):
        traffic, lim = _random_traffic(rng, robots)
        g = _random_graph(rng)
        tether = rng.random(len(traffic)) < share
        sipp = SafeIntervalPlanner(g, lim, traffic, np.full(len(traffic), 0.6), tether, comm)
        reach = np.where(tether, comm - sipp._table_margin, 0.0)
        for u in range(vertices):
            nbr, lengths = g.neighbors(u)
            o = np.repeat(g.points[u][None], len(nbr), axis=0)
            e = ref.Edges(o, (g.points[nbr] - o) / lengths[:, None], lengths, sipp.profiles_from(u))
            yield traffic, reach, e


def test_tether_kernel_equals_the_array_composition():
    """The compiled tether pass cuts the same pieces and returns the same lens ranges
    as ``_pieces`` and ``edge_piece_ranges(lens=True)``, skipped edges left out."""
    rng = np.random.default_rng(13)
    rows = 0
    for traffic, reach, e in _tether_cases(rng, 6, 6, 0.7, 4.0, 3):
        n = len(e.lengths)
        skip = rng.random(n) < 0.2
        steps = np.where(skip, 1, np.ceil(e.table.duration * 1.0 / 0.3))
        tab = e.table
        for t_from in (0.0, 7.0):
            view = traffic.after(t_from)
            got = kernels.tether_pieces(
                e.origins, e.dirs, e.lengths, tab.columns, steps.astype(float), reach,
                skip, t_from, view.columns, view._tables, np.full(n, np.inf),
                view.seg_cover, False,
            )  # fmt: skip
            pieces = ref.pieces(tab, steps)
            for a, b in zip(got[:5], pieces, strict=True):
                assert np.array_equal(a, b)
            pe, t0, _, a0, a1 = pieces
            dist = np.broadcast_to(reach[None], (n, len(reach)))
            want = ref.edge_piece_ranges(
                view,
                e.origins, e.dirs, e.lengths, pe, a0, a1, dist, None, t0, t_from,
                lens=True, skip=skip,
            )  # fmt: skip
            for a, b in zip(got[5:], want, strict=True):
                assert np.array_equal(a, b)
            assert not skip[pe[got[5]]].any()
            rows += len(want[0])
    assert rows > 100


def test_tether_pass_leaves_out_only_what_parked_robots_cover():
    """With ``prune``, the tether pass leaves out ranges of segments entered after a
    robot parked in the piece's lens covers it, and nothing else: the rows kept are
    rows of the full pass, some are left out, and every piece's in-range times (their
    union, and so its gaps) are the same number for number."""
    rng = np.random.default_rng(31)
    rows = {False: 0, True: 0}
    pieces = 0
    for traffic, reach, e in _tether_cases(rng, 8, 8, 0.8, 6.0, 4):
        n = len(e.lengths)
        steps = np.ceil(e.table.duration * 1.0 / 0.3).astype(float)
        skip = np.zeros(n, dtype=bool)
        for t_from in (0.0, 5.0, 15.0):
            args = (
                e.origins, e.dirs, e.lengths, e.table.columns, steps, reach, skip, t_from,
                traffic.columns, traffic._tables, np.full(n, np.inf), traffic.seg_cover,
            )  # fmt: skip
            full = kernels.tether_pieces(*args, False)
            kept = kernels.tether_pieces(*args, True)
            # a view computes the cover of its segments as the whole traffic has it
            fresh = Traffic.from_paths(traffic.paths).after(t_from)
            keep = traffic.seg_leave >= t_from
            assert np.array_equal(fresh.seg_cover, traffic.seg_cover[:, keep])
            for a, b in zip(full[:5], kept[:5], strict=True):
                assert np.array_equal(a, b)  # the same pieces
            key = {(k, sg, lo, hi) for k, sg, lo, hi in zip(*full[5:], strict=True)}
            assert all(r in key for r in zip(*kept[5:], strict=True))
            gaps = []
            for _, _, _, _, _, k, sg, lo, hi in (full, kept):
                inr = traffic.arc_times(sg, lo, hi)
                gaps.append(grouped_gaps(k, inr, len(full[0]), lo=0.0))
            for a, b in zip(*gaps, strict=True):
                assert np.array_equal(a, b)
            rows[False] += len(full[5])
            rows[True] += len(kept[5])
            pieces += len(full[0])
    assert pieces > 1000 and rows[True] < 0.9 * rows[False]


def test_sight_kernel_equals_the_array_composition():
    """The compiled line-of-sight pass leaves the same pieces as the array expressions
    (box and disc culling, shadows by clipping, gaps), number for number: viewpoints
    inside and outside obstacles, ranges of one point and of positive length."""
    from planner.sight import Sight

    rng = np.random.default_rng(21)
    rows = seen_points = 0
    for trial in range(30):
        polys = []
        for c in rng.uniform(1, 9, (int(rng.integers(1, 7)), 2)):
            ang = np.sort(rng.uniform(0, 2 * np.pi, int(rng.integers(3, 9))))
            r = rng.uniform(0.3, 1.5)
            poly = Polygon(c + r * np.stack([np.cos(ang), np.sin(ang)], 1)).convex_hull
            if poly.area > 0.05:
                polys.append(np.asarray(poly.exterior.coords)[:-1])
        if not polys:
            continue
        sight = Sight.build(polys, margin=0.02 * (trial % 3))
        n = 60
        p = rng.uniform(0, 10, (n, 2))
        a = rng.uniform(0, 10, (n, 2))
        ang = rng.uniform(0, 2 * np.pi, n)
        u = np.stack([np.cos(ang), np.sin(ang)], 1)
        seg_len = rng.uniform(0.5, 8, n)
        lo = rng.uniform(0, 1, n) * seg_len
        hi = np.where(rng.random(n) < 0.3, lo, np.minimum(lo + rng.uniform(0, 6, n), seg_len))
        got = kernels.sight_pieces(
            p, a, u, seg_len, lo, hi,
            sight.vertices, sight.count, sight.normals, sight.centroid, sight.box, sight.radius,
        )  # fmt: skip
        want = ref.visible(sight, p, a, u, seg_len, lo, hi)
        assert np.all(np.diff(got[0]) >= 0)
        order = np.lexsort((want[1], want[0]))
        for x, y in zip(got, want, strict=True):
            assert np.array_equal(x, y[order])
        rows += len(got[0])
        seen_points += int(((got[2] - got[1]) <= 1e-12).sum())
    assert rows > 500 and seen_points > 50


def test_an_edge_batch_takes_the_first_edges_of_a_stable_sort():
    """More edges to evaluate than a batch: edge ``pos`` and those with the least time
    via them to the goal, ties in neighbour order (inf included), in the sort's order;
    every edge taken is marked as evaluated from ``t_from`` on, the others untouched."""
    rng = np.random.default_rng(41)
    cut = 0
    for _ in range(400):
        n = int(rng.integers(1, 60))
        valid = np.where(rng.random(n) < 0.7, np.inf, rng.uniform(0, 10, n))
        dur = rng.choice([0.5, 1.0, 1.5, 2.0], n)  # many ties
        nbr = rng.integers(0, 20, n)
        h = rng.choice([0.0, 1.0, 2.5, np.inf], 20)
        t_from = float(rng.uniform(0, 10))
        pos, batch = int(rng.integers(n)), int(rng.integers(1, 12))
        todo = np.flatnonzero(valid > t_from)
        if len(todo) > batch:
            key = np.where(todo == pos, -np.inf, dur[todo] + h[nbr[todo]])
            want = todo[np.argsort(key, kind="stable")[:batch]]
            cut += 1
        else:
            want = todo
        got_valid = valid.copy()
        got = kernels.edge_batch(got_valid, t_from, pos, dur, h, nbr, batch)
        assert np.array_equal(got, want)
        assert np.all(got_valid[want] == t_from)
        rest = np.setdiff1d(np.arange(n), want)
        assert np.array_equal(got_valid[rest], valid[rest])
    assert cut > 100


def test_warm_up_compiles_what_the_search_uses():
    """After warm_up a plan (with connectivity, line of sight and headway) needs no
    other compiled specialisation: warm_up passes the search's types."""
    import dataclasses

    from mrpp_mj.scenario import load_scenario
    from planner import search_loop
    from planner.prioritized import PrioritizedPlanner

    assert kernels.warm_up() >= 0.0
    names = ("separation_forbidden", "tether_pieces", "arc_windows", "grouped_gaps")
    names += ("grouped_merge", "sight_pieces", "point_ranges", "batch_forbidden", "edge_batch")
    # the compiled search's (the loops it calls from compiled code only, such as
    # search_loop.store, keep no signatures of their own)
    loops = ("run", "evaluate", "earliest_free")

    def signatures() -> dict[str, int]:
        got = {n: len(getattr(kernels, n).signatures) for n in names}
        return got | {n: len(getattr(search_loop, n).signatures) for n in loops}

    before = signatures()
    assert all(v == 1 for v in before.values())
    for scenario, headway in (("line-of-sight", 0.0), ("paper-s1", 0.4)):
        sc = load_scenario(scenario)
        p = sc.problem
        p = dataclasses.replace(p, settings=dataclasses.replace(p.settings, headway=headway))
        PrioritizedPlanner(p, sc.name).plan()
    assert signatures() == before
