"""The vectorised pieces of the search against references: Ruckig, brute force, dense sampling."""

import time

import numpy as np
import pytest

from planner.intervals import complement, grouped_merge, merge, split_groups
from planner.problem import KinematicLimits
from planner.sipp import EdgeProfiles, SafeIntervalPlanner
from planner.timing import ProfileTable, TimedPath, rest_to_rest_durations, segment_profile
from planner.traffic import Traffic
from tests import reference as ref


def test_closed_form_profiles_equal_ruckig():
    rng = np.random.default_rng(1)
    for _ in range(60):
        lim = KinematicLimits(rng.uniform(0.1, 3), rng.uniform(0.1, 5), rng.uniform(0.2, 30))
        lengths = np.concatenate([rng.uniform(0, 0.05, 3), rng.uniform(0, 20, 8), [0.0]])
        tab = ProfileTable.build(lengths, lim)
        for k, length in enumerate(lengths):
            ref = segment_profile(float(length), lim)
            assert tab.duration[k] == pytest.approx(ref.duration, rel=1e-12, abs=1e-12)
            t = np.linspace(-0.1, ref.duration + 0.1, 40)
            assert np.allclose(tab.arc(np.full(len(t), k), t), ref.arc(t), atol=1e-10)


def test_durations_alone_equal_the_profile_tables():
    rng = np.random.default_rng(5)
    for _ in range(30):
        lim = KinematicLimits(rng.uniform(0.1, 3), rng.uniform(0.1, 5), rng.uniform(0.2, 30))
        lengths = np.concatenate([rng.uniform(0, 30, 200), [0.0]])
        assert np.array_equal(
            rest_to_rest_durations(lengths, lim), ProfileTable.build(lengths, lim).duration
        )


def test_grouped_merge_equals_merge_per_group():
    rng = np.random.default_rng(2)
    for _ in range(50):
        iv = np.sort(rng.uniform(-5, 18, (30, 2)), axis=1)
        iv[rng.random(30) < 0.1, 1] = np.inf
        grp = rng.integers(0, 5, len(iv))
        g, m = grouped_merge(grp, iv)
        parts = split_groups(g, m, 5)
        for k in range(5):
            assert np.array_equal(parts[k], merge(iv[grp == k]))


def _random_traffic(rng, n=4):
    lim = KinematicLimits(1.0, 1.0, 5.0)
    paths = []
    for _ in range(n):
        wp = rng.uniform(0, 8, (int(rng.integers(1, 4)), 2))
        deps = np.cumsum(rng.uniform(0, 3, len(wp) - 1)) + np.arange(len(wp) - 1) * 12.0
        paths.append(TimedPath.build(wp, deps, lim) if len(wp) > 1 else TimedPath.stationary(wp[0]))
    return Traffic.from_paths(paths), lim


def _random_edges(rng, n):
    """(origins, unit directions, lengths) of n random straight edges in [0, 8]²."""
    origins = rng.uniform(0, 8, (n, 2))
    ends = rng.uniform(0, 8, (n, 2))
    lengths = np.linalg.norm(ends - origins, axis=1)
    return origins, (ends - origins) / lengths[:, None], lengths


def _random_graph(rng):
    """Visibility graph of 6 random start/goal pairs in an open 10 x 10 m world."""
    from planner.geometry import configuration_space
    from planner.visibility import visibility_graph

    cs = configuration_space((10.0, 10.0), [], 0.3)
    pts = rng.uniform(1, 9, (12, 2))
    return visibility_graph(cs, pts, ("start", "goal") * 6, tuple(str(i // 2) for i in range(12)))


def test_near_pairs_against_dense_points():
    rng = np.random.default_rng(3)
    for _ in range(20):
        traffic, _ = _random_traffic(rng)
        origins, dirs, lengths = _random_edges(rng, 5)
        dist = rng.uniform(0.2, 1.5, (5, len(traffic)))
        ej, si, lo_n, hi_n = ref.near_pairs(traffic, origins, dirs, lengths, dist)
        lo = np.full((5, len(traffic.seg_len)), np.inf)
        hi = np.full((5, len(traffic.seg_len)), -np.inf)
        lo[ej, si], hi[ej, si] = lo_n, hi_n
        sig = np.linspace(0, 1, 801)
        for j in range(5):
            pts = origins[j] + np.outer(sig * lengths[j], dirs[j])
            for s in range(len(traffic.seg_len)):
                a, b = traffic.seg_a[s], traffic.seg_b[s]
                ab = b - a
                u = np.clip(((pts - a) @ ab) / max(ab @ ab, 1e-300), 0, 1)
                d = np.linalg.norm(pts - (a + u[:, None] * ab), axis=1)
                near = sig[d < dist[j, traffic.seg_robot[s]] - 1e-9] * lengths[j]
                if len(near):
                    assert lo[j, s] <= near.min() + 1e-6 and near.max() <= hi[j, s] + 1e-6
                    # and tight: the interval is the capsule's chord, no more
                    step = lengths[j] / 800
                    assert lo[j, s] >= near.min() - step - 1e-6
                    assert hi[j, s] <= near.max() + step + 1e-6
                else:
                    assert not lo[j, s] < hi[j, s] - lengths[j] / 400


def _dense_departures(g, lim, traffic, u, v, samples):
    """For departures from u to v every 0.25 s in [0, 40]: (departure time, (samples, R)
    distances to each traffic robot during the motion)."""
    seg = TimedPath.build(g.points[[u, v]], [0.0], lim)
    tau = np.linspace(0, seg.arrival_time, samples)
    mine = seg.position(tau)
    for t_dep in np.linspace(0, 40, 161):
        others = np.stack([p.position(t_dep + tau) for p in traffic.paths], axis=1)
        yield t_dep, np.linalg.norm(others - mine[:, None], axis=-1)


def test_edge_forbidden_is_sound_and_tight():
    """Departing outside the forbidden set keeps separation at every instant
    (dense check); departing well inside it does not."""
    rng = np.random.default_rng(4)
    for _ in range(6):
        traffic, lim = _random_traffic(rng, 5)
        g = _random_graph(rng)
        sep = np.full(len(traffic), 0.6)
        sipp = SafeIntervalPlanner(g, lim, traffic, sep, np.zeros(len(traffic), bool), 5.0)
        for u in range(3):
            for v in g.neighbors(u)[0][:6].tolist():
                forb = sipp.edge_forbidden(u, v)
                for t_dep, dist in _dense_departures(g, lim, traffic, u, v, 600):
                    d = dist.min()
                    inside = np.any((forb[:, 0] < t_dep) & (t_dep < forb[:, 1]))
                    if not inside:
                        assert d >= 0.6 - 1e-6, (u, v, t_dep, d)
                    # deep inside a forbidden interval the motion really conflicts,
                    # up to the margins (sample spacing, table step, blocks)
                    deep = np.any((forb[:, 0] + 0.25 < t_dep) & (t_dep < forb[:, 1] - 0.25))
                    if deep:
                        assert d < 0.6 + 0.05, (u, v, t_dep, d)


def test_edge_forbidden_from_a_time_equals_the_full_set_after_it():
    """Skipping traffic segments left before ``t_from``, encounters that only matter
    before it, and edges closed for good by then by robots parked on them (separation
    and tether) changes nothing at or after it."""
    from planner.intervals import complement

    # edges closed for good (forbidden at every time: only robots parked on them close
    # an edge from -inf), with a tether and without
    closed: list[int] = []
    parked: list[int] = []
    rng = np.random.default_rng(8)
    dropped = 0
    for _ in range(4):
        traffic, lim = _random_traffic(rng, 6)
        g = _random_graph(rng)
        sep = np.full(len(traffic), 0.6)
        for tether in (False, True):
            teth = np.full(len(traffic), tether)

            args = (g, lim, traffic, sep, teth, 5.0)
            full = SafeIntervalPlanner(*args)
            for t_from in (3.0, 8.0, 15.0):
                dropped += len(traffic.seg_len) - len(traffic.after(t_from).seg_len)
                late = SafeIntervalPlanner(*args)
                for u in range(3):
                    for v in g.neighbors(u)[0][:5].tolist():
                        a = full.edge_forbidden(u, v)
                        b = late.edge_forbidden(u, v, t_from)
                        shut = int(len(b) == 1 and np.isinf(b[0, 0]) and np.isinf(b[0, 1]))
                        (closed if tether else parked).append(shut)
                        # the allowed departures at or after t_from are the same
                        fa = complement(a, lo=t_from, hi=np.inf)
                        fb = complement(b, lo=t_from, hi=np.inf)
                        assert np.allclose(fa, fb), (u, v, t_from)
                # an earlier query re-evaluates: exact from time 0 again
                assert np.array_equal(
                    late.edge_forbidden(0, int(g.neighbors(0)[0][0]), 0.0),
                    full.edge_forbidden(0, int(g.neighbors(0)[0][0])),
                )
    # the test exercised the pruning and both skips
    assert dropped > 0 and sum(closed) > 0 and sum(parked) > 0


def test_the_compiled_evaluation_keeps_the_segments_of_traffic_after():
    """The compiled evaluation skips the traffic segments left for good before its start
    time itself: on all the traffic (as the search passes it) a batch gives the same
    rows, in the same order, as on Traffic.after's view, tether and headway included."""
    rng = np.random.default_rng(9)
    dropped = rows = 0
    for _ in range(4):
        traffic, lim, g, sep, tether = _random_tethered(rng)
        for headway in (0.0, 0.6):
            sipp = SafeIntervalPlanner(g, lim, traffic, sep, tether, 3.5, headway=headway)
            for u in range(3):
                nbr = g.neighbors(u)[0]
                for t_from in (0.0, 3.0, 8.0, 15.0, 40.0):
                    idx = rng.permutation(len(nbr))[: int(rng.integers(1, len(nbr) + 1))]
                    cut_a, forb_a = ref.compiled_batch(sipp, u, idx, t_from, views=False)
                    cut_b, forb_b = ref.compiled_batch(sipp, u, idx, t_from)
                    assert np.array_equal(cut_a, cut_b) and np.array_equal(forb_a, forb_b)
                    dropped += len(traffic.seg_len) - len(traffic.after(t_from).seg_len)
                    rows += len(forb_a)
    assert dropped > 0 and rows > 100


def _compare_batches(rng, g, sipp, trial):
    """Random batches out of the first vertices from several times: the compiled pass
    against the step-by-step composition; (rows, edges closed for good)."""
    rows = closed = 0
    for u in range(4):
        nbr = g.neighbors(u)[0]
        for t_from in (0.0, 4.0, 11.0, 30.0):
            tr = sipp.traffic.after(t_from)
            idx = rng.permutation(len(nbr))[: int(rng.integers(1, len(nbr) + 1))]
            if trial % 2:
                idx = np.sort(idx)
            cut_a, forb_a = ref.compiled_batch(sipp, u, idx, t_from)
            cut_b, forb_b = ref.batch_forbidden(sipp, u, idx, tr, t_from)
            assert np.array_equal(cut_a, cut_b) and np.array_equal(forb_a, forb_b)
            rows += len(forb_a)
            closed += int(np.sum(np.isinf(forb_a[:, 0]) & np.isinf(forb_a[:, 1])))
    return rows, closed


def test_the_compiled_separation_batch_equals_its_composition():
    """Without a tether the search evaluates a batch in one compiled pass: the same
    numbers as building the edges, forbidding (parked robots included) and merging
    step by step, with and without a headway, from any time, for any batch."""
    rng = np.random.default_rng(21)
    closed = 0
    for trial in range(8):
        traffic, lim = _random_traffic(rng, 6)
        g = _random_graph(rng)
        sep = rng.uniform(0.3, 0.9, len(traffic))
        for headway in (0.0, 0.6):
            sipp = SafeIntervalPlanner(
                g, lim, traffic, sep, np.zeros(len(traffic), bool), 5.0, headway=headway
            )
            closed += _compare_batches(rng, g, sipp, trial)[1]
    assert closed > 0  # edges closed for good by parked robots were among them


def _random_tethered(rng, tethered=True):
    """Random traffic of 6, a graph, separations, and tether robots (the first always)."""
    traffic, lim = _random_traffic(rng, 6)
    g = _random_graph(rng)
    sep = rng.uniform(0.3, 0.9, len(traffic))
    tether = (rng.random(len(traffic)) < 0.6) & tethered
    tether[0] = tethered
    return traffic, lim, g, sep, tether


@pytest.mark.parametrize("sight", [False, True])
def test_the_compiled_tethered_batch_equals_its_composition(sight):
    """With a tether (and line of sight), the same: one compiled pass against the
    separation, tether pieces, shadows, arc tables and gaps step by step."""
    from planner.sipp import sight_model

    rng = np.random.default_rng(23 + sight)
    n_rows = closed = 0
    for trial in range(8):
        traffic, lim, g, sep, tether = _random_tethered(rng)
        moving = standing = None
        if sight:
            boxes = [rng.uniform(1, 8, 2) for _ in range(3)]
            obstacles = [c + np.array([[0, 0], [0.8, 0], [0.8, 0.5], [0, 0.5]]) for c in boxes]
            moving, standing = sight_model(obstacles, 1.0)
        for headway in (0.0, 0.6):
            sipp = SafeIntervalPlanner(
                g, lim, traffic, sep, tether, 3.5, headway=headway, sight=moving,
                sight_standing=standing,
            )  # fmt: skip
            rows, shut = _compare_batches(rng, g, sipp, trial)
            n_rows += rows
            closed += shut
    assert n_rows > 100 and closed > 0


@pytest.mark.parametrize("sight", [False, True])
def test_the_compiled_batch_counts_tether_robots_standing_still_like_its_composition(sight):
    """Tether robots standing still (at the start until they leave, at a wait, at the
    end from their arrival) are in range exactly, up to the checker's bow short of the range:
    with the range set so that a vertex lies in the band the arc tables' margin leaves
    out (between the range less that margin and the range), the compiled pass gives
    the numbers of the step-by-step composition, and allows departures there that
    the margin alone forbids. With line of sight (since stop 39) too, among obstacles
    beside the links: some of those windows are then hidden (the whole piece must be
    seen from the robot past obstacles grown by the swept margin, the vertex past
    those grown by the exact one)."""
    from planner.sight import Sight
    from planner.sipp import exact_sight_margin, sight_model, swept_sight_margin

    rng = np.random.default_rng(41)
    used = freed = hidden = 0
    for _ in range(10):
        traffic, lim, g, sep, tether = _random_tethered(rng)
        path = traffic.paths[0]  # a tether robot; it stands at its last waypoint for good
        u = int(rng.integers(4))
        comm = float(np.linalg.norm(g.points[u] - path.waypoints[-1])) + 1e-5
        amax = np.full(len(traffic), 1.0)
        args = (g, lim, traffic, sep, tether, comm)
        kw = {}
        if sight:
            # a box beside the link from u to the parked robot, and two at random
            a, b = g.points[u], path.waypoints[-1]
            n = np.array([-(b - a)[1], (b - a)[0]]) / max(np.linalg.norm(b - a), 1e-9)
            mid = (a + b) / 2 + n * rng.uniform(-0.3, 0.3)
            boxes = [mid - 0.25, *(rng.uniform(1, 8, 2) for _ in range(2))]
            obstacles = [c + np.array([[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]]) for c in boxes]
            moving, standing = sight_model(obstacles, 1.0)
            kw = dict(
                sight=moving,
                sight_standing=standing,
                sight_exact=Sight.build(obstacles, exact_sight_margin(1.0)),
                sight_swept=Sight.build(obstacles, swept_sight_margin(1.0)),
            )
        exact = SafeIntervalPlanner(*args, others_amax=amax, exact_standing=True, **kw)
        plain = SafeIntervalPlanner(*args, others_amax=amax, **kw)
        blind = SafeIntervalPlanner(*args, others_amax=amax, exact_standing=True)
        assert len(exact._standing) and not len(plain._standing)
        nbr = g.neighbors(u)[0]
        for t_from in (0.0, 4.0, 11.0, 30.0):
            idx = np.arange(len(nbr))
            cut_a, forb_a = ref.compiled_batch(exact, u, idx, t_from)
            cut_b, forb_b = ref.batch_forbidden(exact, u, idx, exact.traffic.after(t_from), t_from)
            assert np.array_equal(cut_a, cut_b) and np.array_equal(forb_a, forb_b)
            cut_c, forb_c = ref.compiled_batch(plain, u, idx, t_from)
            cut_d, forb_d = ref.compiled_batch(blind, u, idx, t_from)
            for k in range(len(idx)):
                a = complement(forb_a[cut_a[k] : cut_a[k + 1]], lo=t_from)
                c = complement(forb_c[cut_c[k] : cut_c[k + 1]], lo=t_from)
                d = complement(forb_d[cut_d[k] : cut_d[k + 1]], lo=t_from)
                # counting them exactly only adds allowed departures; line of sight
                # only takes some away
                assert _covers(a, c) and _covers(d, a)
                freed += not np.array_equal(a, c)
                hidden += not np.array_equal(a, d)
        # the vertex itself: safe (connected) from the robot's arrival on, exactly
        v_exact, v_plain = exact.vertex_intervals(u), plain.vertex_intervals(u)
        last = v_exact[-1] if len(v_exact) else (np.inf, 0.0)
        used += bool(np.isinf(last[1]) and last[0] <= path.arrival_time)
        assert _covers(v_exact, v_plain)
    assert used >= (3 if sight else 5) and freed > 0
    assert (hidden > 0) == sight


def _covers(a, b):
    """Whether the union of intervals ``a`` contains every interval of ``b``."""
    return all(np.any((a[:, 0] <= lo + 1e-12) & (a[:, 1] >= hi - 1e-12)) for lo, hi in b.tolist())


@pytest.mark.parametrize("tethered", [False, True])
def test_a_bounded_search_forbids_departures_past_its_horizon(tethered):
    """While a search bounded by B runs, a batch forbids every departure of an edge from
    its horizon B - d - h(w) (+1 ns) on (d its motion time, h the time to go from its
    end) instead of evaluating it: from t_from on, it allows exactly the departures the
    full evaluation (the step-by-step composition) allows before the horizon."""
    from planner.intervals import complement

    rng = np.random.default_rng(31 + tethered)
    before_t_from = within = 0
    for _ in range(6):
        traffic, lim, g, sep, tether = _random_tethered(rng, tethered)
        for headway in (0.0, 0.6):
            sipp = SafeIntervalPlanner(g, lim, traffic, sep, tether, 3.5, headway=headway)
            sipp._h = sipp.time_to_go(int(rng.integers(g.n_vertices)))
            for u in range(4):
                nbr = g.neighbors(u)[0]
                for t_from in (0.0, 4.0, 11.0):
                    tr = sipp.traffic.after(t_from)
                    for before in (8.0, 15.0, 30.0):
                        idx = rng.permutation(len(nbr))[: int(rng.integers(1, len(nbr) + 1))]
                        sipp._before = before
                        cut_a, forb_a = ref.compiled_batch(sipp, u, idx, t_from)
                        sipp._before = np.inf
                        cut_b, forb_b = ref.batch_forbidden(sipp, u, idx, tr, t_from)
                        d = sipp.profiles_from(u).duration[idx]
                        horizon = before - (d + sipp._h[nbr[idx]]) + 1e-9
                        for k, hz in enumerate(horizon.tolist()):
                            a = forb_a[cut_a[k] : cut_a[k + 1]]
                            b = np.vstack([forb_b[cut_b[k] : cut_b[k + 1]], [[hz, np.inf]]])
                            assert np.array_equal(
                                complement(a, lo=t_from), complement(b, lo=t_from)
                            ), (u, t_from, before, k)
                            before_t_from += hz <= t_from
                            within += t_from < hz < np.inf
    assert before_t_from > 20 and within > 100


def test_edge_profiles_built_in_blocks_equal_row_by_row():
    rng = np.random.default_rng(22)
    g = _random_graph(rng)
    lim = KinematicLimits(1.3, 0.8, 4.0)
    prof = EdgeProfiles(g, lim)
    for u in rng.permutation(g.n_vertices).tolist():
        row, ref_row = prof.row(u), ProfileTable.build(g.neighbors(u)[1], lim)
        for name in ("length", "duration", "t0", "p0", "v0", "a0", "jerk"):
            assert np.array_equal(getattr(row, name), getattr(ref_row, name))
    assert prof.time_to_go(3) is prof.time_to_go(3)  # computed once per goal


def test_encounters_that_only_matter_before_t_from_are_skipped():
    """With piece times and ``t_from``, edge_piece_ranges returns a subset of the
    (piece, segment) pairs, without those whose robot has left the edge's
    neighbourhood by ``t_from`` plus the piece's start time (the test above checks
    that the forbidden departures after ``t_from`` do not change)."""
    rng = np.random.default_rng(12)
    kept = full_n = 0
    for _ in range(10):
        traffic, lim = _random_traffic(rng, 6)
        origins, dirs, lengths = _random_edges(rng, 4)
        tab = ProfileTable.build(lengths, lim)
        n = np.ceil(tab.duration / 0.1).astype(int)
        pe = np.repeat(np.arange(4), n)
        t0 = np.concatenate([np.arange(k) * d / k for k, d in zip(n, tab.duration, strict=True)])
        a0 = tab.arc(pe, t0)
        a1 = tab.arc(pe, t0 + np.repeat(tab.duration / n, n))
        dist = np.full((4, len(traffic)), 0.6)
        k, seg, lo, hi = ref.edge_piece_ranges(traffic, origins, dirs, lengths, pe, a0, a1, dist)
        full = {(int(a), int(b)): (x, y) for a, b, x, y in zip(k, seg, lo, hi, strict=True)}
        t_from = 10.0
        k2, seg2, lo2, hi2 = ref.edge_piece_ranges(
            traffic, origins, dirs, lengths, pe, a0, a1, dist, None, t0, t_from
        )
        for a, b, x, y in zip(k2, seg2, lo2, hi2, strict=True):
            assert full[(int(a), int(b))] == (x, y)
        # every pair dropped really is over: its robot left the piece before t_from + t0
        dropped = set(full) - {(int(a), int(b)) for a, b in zip(k2, seg2, strict=True)}
        for a, b in dropped:
            x, y = full[(a, b)]
            left = traffic.arc_times(np.array([b]), np.array([x]), np.array([y]))[0, 1]
            assert left < t_from + t0[a]
        kept += len(k2)
        full_n += len(k)
    assert 0 < kept < full_n


@pytest.mark.parametrize("lens", [False, True])
def test_edge_piece_ranges_against_dense_points(lens):
    """The arc range of a traffic segment within a distance of an edge piece contains
    every dense point of the segment that is that close to a dense point of the piece,
    and is no larger (pieces of zero length are points: discs). With ``lens``, it is
    where the segment is within the distance of *every* point of the piece (of both
    ends: the lens of two discs)."""
    rng = np.random.default_rng(13 if lens else 11)
    checked = 0
    for trial in range(12):
        traffic, _ = _random_traffic(rng)
        origins, dirs, lengths = _random_edges(rng, 3)
        cuts = [np.sort(rng.uniform(0, 1, 4)) * lengths[j] for j in range(3)]
        pe = np.repeat(np.arange(3), 3)
        lo = np.concatenate([c[:-1] for c in cuts])
        point = trial % 3 == 0 and not lens
        hi = lo if point else np.concatenate([c[1:] for c in cuts])
        dist = (
            rng.uniform(1.0, 4.0, (3, len(traffic)))
            if lens
            else rng.uniform(0.3, 1.5, (3, len(traffic)))
        )
        k, seg, s_lo, s_hi = ref.edge_piece_ranges(
            traffic, origins, dirs, lengths, pe, lo, hi, dist, lens=lens
        )
        found = {(int(a), int(b)): (x, y) for a, b, x, y in zip(k, seg, s_lo, s_hi, strict=True)}
        piece = np.linspace(0, 1, 60)
        along = np.linspace(0, 1, 600)
        for p in range(len(pe)):
            j = pe[p]
            pts = origins[j] + np.outer(lo[p] + piece * (hi[p] - lo[p]), dirs[j])
            for s in range(len(traffic.seg_len)):
                a, b = traffic.seg_a[s], traffic.seg_b[s]
                q = a + np.outer(along, b - a)
                d = np.linalg.norm(q[:, None] - pts[None], axis=-1)
                d = d.max(axis=1) if lens else d.min(axis=1)
                near = along[d < dist[j, traffic.seg_robot[s]] - 1e-9] * traffic.seg_len[s]
                got = found.get((p, s))
                # dense grids: the segment's, and (for the capsule) the piece's
                step = traffic.seg_len[s] / 300 + (0 if lens else 0.02 * (hi[p] - lo[p])) + 1e-6
                if len(near):
                    checked += 1
                    assert got is not None, (trial, p, s)
                    assert got[0] <= near.min() + 1e-6 and near.max() <= got[1] + 1e-6
                    assert got[0] >= near.min() - step and got[1] <= near.max() + step
                elif got is not None:
                    assert got[1] - got[0] < (step if lens else traffic.seg_len[s] / 100 + 0.05)
    assert checked > 30


def test_tether_forbidden_is_sound_and_tight():
    """Departing outside the tether's forbidden set keeps the robot in range of some
    tether robot at every instant (dense check); departing well inside it does not."""
    rng = np.random.default_rng(14)
    reach = 3.0
    checked = deep = 0
    for _ in range(5):
        traffic, lim = _random_traffic(rng, 4)
        g = _random_graph(rng)
        none = np.zeros(len(traffic))
        sipp = SafeIntervalPlanner(g, lim, traffic, none, np.ones(len(traffic), bool), reach)
        for u in range(3):
            for v in g.neighbors(u)[0][:5].tolist():
                forb = sipp.edge_forbidden(u, v)
                for t_dep, dist in _dense_departures(g, lim, traffic, u, v, 400):
                    d = dist.min(axis=1)  # to the nearest tether robot, at each instant
                    if not np.any((forb[:, 0] < t_dep) & (t_dep < forb[:, 1])):
                        assert d.max() <= reach + 1e-6, (u, v, t_dep)
                        checked += 1
                    # deep inside: out of reach at some instant, up to the margins
                    # (pieces of 2 TETHER_MARGIN, the arc-table step)
                    if np.any((forb[:, 0] + 0.4 < t_dep) & (t_dep < forb[:, 1] - 0.4)):
                        assert d.max() > reach - 0.2, (u, v, t_dep)
                        deep += 1
    assert checked > 100 and deep > 20


def test_plan_before_a_time_stops_at_the_bound():
    """``before`` only cuts the search: above the earliest arrival the plan is the same,
    at or below it the search gives up (without exploring past the bound)."""
    from planner.errors import PlanningFailed

    rng = np.random.default_rng(11)
    planned = 0
    for _ in range(6):
        traffic, lim = _random_traffic(rng, 5)
        g = _random_graph(rng)
        args = (g, lim, traffic, np.full(len(traffic), 0.6), np.zeros(len(traffic), bool), 5.0)
        exact = {"delay_tolerance": 0.0}
        try:
            verts, deps = SafeIntervalPlanner(*args, **exact).plan(0, 1)
        except PlanningFailed:
            continue
        planned += 1
        arrival = TimedPath.build(g.points[verts], deps, lim).arrival_time
        same = SafeIntervalPlanner(*args, **exact).plan(0, 1, before=arrival + 1e-6)
        assert same == (verts, deps)
        with pytest.raises(PlanningFailed, match="cannot arrive before"):
            SafeIntervalPlanner(*args, **exact).plan(0, 1, before=arrival - 1e-6)
    assert planned >= 3


def test_delay_tolerance_bounds_the_delay_and_saves_work():
    """With a delay tolerance the plan's delay over the time alone is within that
    fraction of the least delay (the earliest-arrival plan's), for less search."""
    from planner.errors import PlanningFailed

    rng = np.random.default_rng(5)
    compared, saved = 0, 0
    for _ in range(12):
        traffic, lim = _random_traffic(rng, 6)
        g = _random_graph(rng)
        args = (g, lim, traffic, np.full(len(traffic), 0.6), np.zeros(len(traffic), bool), 5.0)
        exact = SafeIntervalPlanner(*args, delay_tolerance=0.0)
        loose = SafeIntervalPlanner(*args, delay_tolerance=0.25)
        try:
            v0, d0 = exact.plan(0, 1)
        except PlanningFailed:
            continue
        v1, d1 = loose.plan(0, 1)
        alone = float(exact.time_to_go(1)[0])
        best = TimedPath.build(g.points[v0], d0, lim).arrival_time
        got = TimedPath.build(g.points[v1], d1, lim).arrival_time
        assert best - 1e-9 <= got <= best + 0.25 * (best - alone) + 1e-6
        compared += 1
        saved += loose.edge_evaluations < exact.edge_evaluations
    assert compared >= 4 and saved >= 1


def test_max_evaluations_ends_a_long_search():
    from planner.errors import SearchGaveUp

    rng = np.random.default_rng(5)
    traffic, lim = _random_traffic(rng, 6)
    g = _random_graph(rng)
    args = (g, lim, traffic, np.full(len(traffic), 0.6), np.zeros(len(traffic), bool), 5.0)
    full = SafeIntervalPlanner(*args, delay_tolerance=0.0)
    full.plan(0, 1)  # this search evaluates more than one batch of edges
    assert full.edge_evaluations > 20
    capped = SafeIntervalPlanner(*args, delay_tolerance=0.0)
    with pytest.raises(SearchGaveUp, match="gave up after 20 edge evaluations"):
        capped.plan(0, 1, max_evaluations=20)
    assert capped.edge_evaluations <= 20 + 12  # stops within one batch of the cap


def test_waiting_ties_keep_the_earliest_arrival():
    """The tethered search's tie-break (states that can wait first) only reorders ties:
    with no delay tolerance both orders of ties find equally early plans."""
    from planner.errors import PlanningFailed

    rng = np.random.default_rng(21)
    compared = waited = 0
    for _ in range(10):
        traffic, lim = _random_traffic(rng, 5)
        g = _random_graph(rng)
        args = (g, lim, traffic, np.full(len(traffic), 0.6), np.ones(len(traffic), bool), 4.0)
        arrivals = []
        for ties in (True, False):
            sipp = SafeIntervalPlanner(*args, delay_tolerance=0.0, wait_ties=ties)
            try:
                verts, deps = sipp.plan(0, 1)
            except PlanningFailed:
                arrivals.append(None)
                continue
            arrivals.append(TimedPath.build(g.points[verts], deps, lim).arrival_time)
            settle = sipp.vertex_intervals(1)[-1, 0]
            waited += int(ties and settle > sipp.time_to_go(1)[0] + 1e-9)
        if arrivals[0] is None:
            assert arrivals[1] is None
            continue
        assert arrivals[0] == pytest.approx(arrivals[1], abs=1e-9)
        compared += 1
    assert compared >= 4 and waited >= 1


def test_braking_fronts_bound_the_braking_room_between_table_rows():
    """Traffic.fronts: at least the arc, non-decreasing, and at each row at least where
    the robot's braking room (headway * speed ahead, up to its segment's end) reached
    at any time since the row before; the times it gives contain the exact ones."""
    rng = np.random.default_rng(5)
    h = 0.6
    for _ in range(10):
        traffic, _ = _random_traffic(rng, 4)
        fronts = traffic.fronts(h)
        t_all, s_all, off, first, end = traffic._tables
        assert np.all(fronts >= s_all) and traffic.fronts(0.0) is s_all
        for r, p in enumerate(traffic.paths):
            f = fronts[first[r] : end[r]] - off[r]
            t = t_all[first[r] : end[r]]
            assert np.all(np.diff(f) >= 0)
            fine = np.linspace(0.0, t[-1], 20 * len(t))
            s = p.arc(fine)
            v = np.linalg.norm(p.velocity(fine), axis=1)
            cum = p.cumulative
            seg_end = cum[np.minimum(np.searchsorted(cum, s, side="right"), len(cum) - 1)]
            reach = s + np.minimum(h * v, np.maximum(seg_end - s, 0.0))
            row = np.minimum(np.searchsorted(t, fine, side="left"), len(t) - 1)
            assert np.all(reach <= f[row] + 1e-6)
            # the first time the braking room reaches an arc is not missed
            for target in rng.uniform(0, cum[-1], 5):
                hit = np.flatnonzero(reach >= target)
                if len(hit) == 0:
                    continue
                seg = int(min(np.searchsorted(cum, target, side="right") - 1, len(cum) - 2))
                if seg < 0 or len(cum) < 2:
                    continue
                k = int(np.flatnonzero(traffic.seg_robot == r)[seg])
                lo = target - traffic.seg_s0[k]
                got = traffic.arc_times(np.array([k]), np.array([lo]), np.array([lo]), h)
                assert got[0, 0] <= fine[hit[0]] + 1e-9


def _outcome(search, *args, **kwargs):
    """``search(*args, **kwargs)``: its plan, or its failure's type and message."""
    from planner.errors import PlanningFailed

    try:
        return search(*args, **kwargs)
    except PlanningFailed as err:
        return type(err).__name__, str(err)


@pytest.mark.parametrize("case", ["free", "tether", "turns", "headway"])
def test_the_compiled_search_equals_the_python_loop(case, monkeypatch):
    """planner.search_loop against the Python loop it replaced (tests/reference.py):
    the same plans, departures to the last bit, the same failures, the same edge
    evaluations, over random traffic, ties, tolerances, releases, bounds and caps."""
    from planner import sipp

    rng = np.random.default_rng({"free": 1, "tether": 2, "turns": 3, "headway": 4}[case])
    # the loop's returns for more room and for the clock, as often as possible
    monkeypatch.setattr(sipp, "SEARCH_ROOM", 2)
    monkeypatch.setattr(sipp, "TICK_POPS", 1)
    planned = failed = 0
    for trial in range(14):
        traffic, lim = _random_traffic(rng, int(rng.integers(3, 7)))
        g = _random_graph(rng)
        n = len(traffic)
        kw = {
            "delay_tolerance": float(rng.choice([0.0, 0.1, 0.3])),
            "wait_ties": [None, True, False][trial % 3],
        }
        tether = np.ones(n, bool) if case == "tether" else np.zeros(n, bool)
        if case == "turns":
            kw["turn_limits"] = KinematicLimits(2.0, 4.0, 20.0)
            kw["start_yaw"] = float(rng.uniform(-np.pi, np.pi))
        if case == "headway":
            kw["headway"] = 0.4
        args = (g, lim, traffic, np.full(n, 0.6), tether, 4.5)
        search = {
            "release": float(rng.choice([0.0, 0.0, 1.5])),
            "before": float(rng.choice([np.inf, np.inf, 14.0])),
            "max_evaluations": float(rng.choice([np.inf, np.inf, 30])),
            "max_states": int(rng.choice([200_000, 200_000, 4])),
            # a deadline that never comes: the compiled loop returns for the clock
            "deadline": float(rng.choice([np.inf, time.perf_counter() + 3600.0])),
        }
        for start, goal in ((0, 1), (2, 3), (4, 5)):
            compiled = SafeIntervalPlanner(*args, **kw)
            python = SafeIntervalPlanner(*args, **kw)
            got = _outcome(compiled.plan, start, goal, **search)
            want = _outcome(ref.sipp_search, python, start, goal, **search)
            assert got == want, (case, trial, start, search)
            assert compiled.edge_evaluations == python.edge_evaluations
            if isinstance(got[0], list):
                planned += 1
                # and just below its arrival: no plan, found out in the loop
                verts, deps = got
                end = TimedPath.build(g.points[verts], deps, lim).arrival_time if deps else 0.0
                tight = {**search, "before": end - 1e-6}
                got = _outcome(SafeIntervalPlanner(*args, **kw).plan, start, goal, **tight)
                python = SafeIntervalPlanner(*args, **kw)
                assert got == _outcome(ref.sipp_search, python, start, goal, **tight)
            else:
                failed += 1
    assert planned >= 10 and failed >= 1


def test_a_search_without_a_way_fails_in_both_loops():
    """The heap runs empty (a robot parked for good half-way on the only edge)."""
    from planner.geometry import configuration_space
    from planner.visibility import visibility_graph

    cs = configuration_space((10.0, 10.0), [], 0.3)
    g = visibility_graph(cs, np.array([[2.0, 5.0], [8.0, 5.0]]), ("start", "goal"), ("0", "0"))
    traffic = Traffic.from_paths([TimedPath.stationary(np.array([5.0, 5.0]))])
    lim = KinematicLimits(1.0, 1.0, 5.0)
    args = (g, lim, traffic, np.full(1, 0.6), np.zeros(1, bool), 5.0)
    got = _outcome(SafeIntervalPlanner(*args).plan, 0, 1)
    assert got == _outcome(ref.sipp_search, SafeIntervalPlanner(*args), 0, 1)
    assert got[0] == "PlanningFailed" and "no collision-free path" in got[1]


def test_compiled_caches_are_dropped_when_any_compiled_source_changes(tmp_path):
    """numba checks a cached function against its own file only: the search loop's
    cache kept an old batch pass after an edit of the batch module alone. The caches
    of every compiled module go when any of their sources changes, and stay otherwise."""
    from planner.kernels import _drop_stale_caches

    pkg = tmp_path / "kernels"
    (pkg / "__pycache__").mkdir(parents=True)
    (tmp_path / "__pycache__").mkdir()
    (pkg / "batch.py").write_text("x = 1\n")
    (tmp_path / "search_loop.py").write_text("y = 1\n")

    def caches():
        for d in (pkg / "__pycache__", tmp_path / "__pycache__"):
            (d / "f-1.py311.nbi").write_text("")
            (d / "f-1.py311.1.nbc").write_text("")

    def left():
        return sorted(p.name for d in (pkg, tmp_path) for p in (d / "__pycache__").glob("*.nb?"))

    _drop_stale_caches(pkg)  # no stamp yet: dropped, stamped
    caches()
    _drop_stale_caches(pkg)
    assert len(left()) == 4  # nothing changed: kept
    (pkg / "batch.py").write_text("x = 2\n")
    _drop_stale_caches(pkg)
    assert left() == []  # the batch module changed: both directories' caches dropped
    caches()
    (tmp_path / "search_loop.py").write_text("y = 2\n")
    _drop_stale_caches(pkg)
    assert left() == []
