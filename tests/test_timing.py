import numpy as np
import pytest

from planner.intervals import complement, earliest_free, grouped_gaps, merge
from planner.problem import KinematicLimits
from planner.timing import TimedPath, segment_duration, segment_profile
from planner.traffic import Traffic


@pytest.mark.parametrize("length", [0.01, 0.3, 1.0, 5.0, 23.0])
@pytest.mark.parametrize("limits", [KinematicLimits(), KinematicLimits(0.5, 2.0, 1.0)])
def test_segment_respects_limits(length, limits):
    p = segment_profile(length, limits)
    t = np.linspace(0, p.duration, 4001)
    s = p.arc(t)
    assert s[0] == 0 and s[-1] == pytest.approx(length, abs=1e-9)
    assert np.all(np.diff(s) >= -1e-12)
    tp = TimedPath.build(np.array([[0.0, 0.0], [length * 0.6, length * 0.8]]), [0.0], limits)
    v = np.linalg.norm(tp.velocity(t), axis=1)
    a = np.linalg.norm(tp.acceleration(t), axis=1)
    assert v.max() <= limits.max_velocity * (1 + 1e-9)
    assert a.max() <= limits.max_acceleration * (1 + 1e-9)
    # velocity is the derivative of position
    dt = t[1] - t[0]
    fd = np.diff(tp.position(t), axis=0) / dt
    mid = tp.velocity(t[:-1] + dt / 2)
    assert np.abs(fd - mid).max() < 1e-3 * max(1.0, limits.max_velocity)


def test_longer_is_slower_and_one_segment_beats_two():
    lim = KinematicLimits()
    d = [segment_duration(x, lim) for x in (1, 2, 4, 8)]
    assert d == sorted(d)
    assert segment_duration(6, lim) <= segment_duration(2, lim) + segment_duration(4, lim)


def test_timed_path_waits_and_arc_inversion():
    lim = KinematicLimits()
    wp = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    tp = TimedPath.build(wp, [2.0, 10.0], lim)
    assert np.allclose(tp.position(np.array([0.0, 1.9])), [[0, 0], [0, 0]])
    assert np.allclose(tp.position(np.array([tp.arrivals[0] + 0.1, 9.9])), [[4, 0], [4, 0]])
    assert np.allclose(tp.position(np.array([1e6])), [[4, 3]])
    t = np.linspace(0, 20, 20001)
    s = tp.arc(t)
    traffic = Traffic.from_paths([tp])
    iv = traffic.times_in_arc_range(np.zeros(2, int), np.array([1.0, 4.0]), np.array([2.0, 7.0]))
    for (lo, hi), (a, b) in zip(iv, [(1.0, 2.0), (4.0, 7.0)], strict=True):
        inside = t[(s >= a) & (s <= b)]
        assert lo <= inside.min() + 1e-9 and inside.max() <= hi + 1e-9
        assert inside.min() - lo <= 0.0125 and (hi - inside.max() <= 0.0125 or np.isinf(hi))


def test_arc_is_the_distance_travelled_along_the_path():
    """arc(t) (computed without the positions) is the waypoints' cumulative length up
    to the current segment plus the distance from its start to position(t)."""
    lim = KinematicLimits()
    wp = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [1.0, -1.0]])
    tp = TimedPath.build(wp, [2.0, 10.0, 12.5], lim)
    t = np.linspace(-1.0, tp.arrival_time + 1.0, 5001)
    s = tp.arc(t)
    pos = tp.position(t)
    k = np.clip(np.searchsorted(tp.cumulative, s, side="right") - 1, 0, len(wp) - 2)
    along = tp.cumulative[k] + np.linalg.norm(pos - wp[k], axis=1)
    assert np.allclose(s, along, atol=1e-9)
    assert np.all(np.diff(s) >= -1e-12) and s[0] == 0.0
    assert s[-1] == pytest.approx(tp.cumulative[-1], abs=1e-9)


def test_positions_with_a_zero_length_segment_and_a_robot_that_never_moves():
    """The phase table is built for all segments at once: a repeated waypoint (a segment
    of length 0) keeps the robot there, phase by phase the positions are each segment's
    own profile along it, and the traffic index holds one point for a robot that never
    moves."""
    lim = KinematicLimits(0.8, 1.5, 4.0)
    wp = np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 1.0], [5.0, 4.0]])
    tp = TimedPath.build(wp, [0.5, 8.0, 9.0], lim)
    t = np.linspace(-1.0, tp.arrival_time + 1.0, 4001)
    pos = tp.position(t)
    for k, prof in enumerate(tp.profiles):
        inside = (t >= tp.departures[k]) & (t <= tp.arrivals[k])
        d = wp[k + 1] - wp[k]
        u = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.zeros(2)
        want = wp[k] + prof.arc(t[inside] - tp.departures[k])[:, None] * u
        assert np.allclose(pos[inside], want, atol=1e-9)
    assert np.allclose(tp.position(np.array([8.5])), [[5.0, 1.0]])
    assert np.allclose(tp.velocity(np.array([8.5])), 0.0)
    still = TimedPath.stationary(np.array([2.0, 3.0]))
    assert np.allclose(still.position(np.array([0.0, 50.0])), [[2, 3], [2, 3]])
    assert np.all(still.arc(np.array([0.0, 50.0])) == 0.0)
    tr = Traffic.from_paths([tp, still])
    assert np.allclose(tr.seg_a, [[1, 1], [5, 1], [5, 1], [2, 3]])
    assert np.allclose(tr.seg_b, [[5, 1], [5, 1], [5, 4], [2, 3]])
    assert np.allclose(tr.seg_len, [4.0, 0.0, 3.0, 0.0])
    assert np.allclose(tr.seg_s0, [0.0, 4.0, 4.0, 0.0])
    assert tr.seg_robot.tolist() == [0, 0, 0, 1]
    assert np.allclose(tr.peak_speeds, [tp.peak_speed, 0.0])
    assert np.allclose(tr.parked[0], [[5, 4], [2, 3]])
    assert np.allclose(tr.parked[1], [tp.arrival_time, 0.0])


def test_interval_algebra_against_brute_force():
    rng = np.random.default_rng(0)
    grid = np.linspace(0, 20, 4001)
    for _ in range(50):
        iv = np.sort(rng.uniform(0, 18, (6, 2)), axis=1)
        m = merge(iv)
        cover = np.any((grid[:, None] >= iv[:, 0]) & (grid[:, None] <= iv[:, 1]), axis=1)
        mcover = np.any((grid[:, None] >= m[:, 0]) & (grid[:, None] <= m[:, 1]), axis=1)
        assert np.array_equal(cover, mcover)
        c = complement(iv, 0, 20)
        ccover = np.any((grid[:, None] > c[:, 0]) & (grid[:, None] < c[:, 1]), axis=1)
        assert not np.any(ccover & cover)
        grp = rng.integers(0, 3, len(iv))
        gi, gaps = grouped_gaps(grp, iv, 4, 0, 20)
        for k in range(4):
            mine = gaps[gi == k]
            ref = complement(iv[grp == k], 0, 20)
            assert np.allclose(merge(mine), ref)
        t = earliest_free(m, 0.0, 20.0)
        assert t is not None
        inner = (m[:, 0] < t) & (t < m[:, 1])
        assert not inner.any()


def test_in_place_turns_before_segments():
    from planner.timing import turn_duration, wrap_angle

    limits = KinematicLimits(1.0, 1.0, 5.0)
    turns = KinematicLimits(1.5, 3.0, 15.0)
    wp = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    t1 = turn_duration(0.3, 0.0, turns)
    d1 = segment_duration(2.0, limits)
    t2 = turn_duration(0.0, np.pi / 2, turns)
    deps = [t1, t1 + d1 + t2 + 0.5, 0.0]
    deps[2] = deps[1] + d1 + t2
    path = TimedPath.build(wp, deps, limits, turns, start_yaw=0.3)
    t = np.linspace(0.0, path.arrival_time + 1.0, 4001)
    yaw = path.yaw(t)
    assert yaw[0] == pytest.approx(0.3)
    assert path.yaw(np.array([t1]))[0] == pytest.approx(0.0, abs=1e-9)
    assert yaw[-1] == pytest.approx(np.pi, abs=1e-9)  # 0 → π/2 → π, continuous
    assert np.abs(np.diff(yaw)).max() < 0.01
    # while moving, the heading is the direction of travel
    moving = np.linalg.norm(path.velocity(t), axis=1) > 1e-6
    vel = path.velocity(t)[moving]
    assert np.allclose(wrap_angle(np.arctan2(vel[:, 1], vel[:, 0]) - yaw[moving]), 0.0, atol=1e-9)
    # the yaw rate integrates to the yaw and respects the limit
    rate = path.yaw_rate(t)
    assert np.abs(rate).max() <= turns.max_velocity + 1e-9
    integral = np.concatenate([[0.0], np.cumsum((rate[1:] + rate[:-1]) / 2 * np.diff(t))])
    assert np.allclose(yaw - yaw[0], integral, atol=2e-3)
    # departing before the turn has ended is refused
    with pytest.raises(ValueError, match="before its in-place turn ends"):
        TimedPath.build(wp, [0.0, deps[1], deps[2]], limits, turns, start_yaw=0.3)


def test_sipp_plans_respect_turn_time():
    from mrpp_mj.scenario import parse_scenario
    from planner.prioritized import PrioritizedPlanner

    doc = {
        "name": "dd",
        "workspace": {"size": [18.0, 12.0]},
        "obstacles": [[[6, 3], [9, 3], [9, 8], [6, 8]]],
        "robots": [
            {"name": "a", "start": [2, 2], "goal": [15, 9]},
            {"name": "b", "start": [2, 5], "goal": [15, 2]},
        ],
    }
    hol = parse_scenario(doc)
    dd = hol.with_model("diff_drive")
    p_h = PrioritizedPlanner(hol.problem, "h").plan()
    p_d = PrioritizedPlanner(dd.problem, "d").plan()
    # turning in place costs time, and the diff-drive plan's motions carry the turns
    assert p_d.makespan > p_h.makespan
    for r in p_d.robots:
        assert len(r.motion.turns) == len(r.motion.profiles)
