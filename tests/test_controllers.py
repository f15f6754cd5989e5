"""Control laws without MuJoCo: closed-loop behaviour on ideal models."""

import numpy as np
import pytest

from controllers.diff_drive import Kanayama, body_speeds, wheel_speeds
from controllers.holonomic import HolonomicPD, pd_gains, saturate_norm


def test_pd_gains_place_poles():
    kp, kd = pd_gains(5.0, 0.7)
    poles = np.roots([1.0, kd, kp])
    assert np.allclose(np.abs(poles), 5.0)
    assert np.allclose(-poles.real / np.abs(poles), 0.7)
    with pytest.raises(ValueError):
        pd_gains(0.0)


def test_saturate_norm_keeps_direction():
    u = np.array([[30.0, 40.0], [1.0, 0.0]])
    out = saturate_norm(u, np.array([10.0, 10.0]))
    assert np.allclose(out[0], [6.0, 8.0])
    assert np.allclose(out[1], [1.0, 0.0])


def test_feedback_split_equals_full_law():
    rng = np.random.default_rng(0)
    law = HolonomicPD(np.array([10.0, 5.0, 8.0]), np.array([1e3, 1e3, 1e3]), 6.0, 0.9)
    q, v, p, vr, a = (rng.normal(size=(3, 2)) for _ in range(5))
    kp, kd = law.gains
    expected = law.mass[:, None] * (a + kp * (p - q) + kd * (vr - v))
    assert np.allclose(law.command(q, v, p, vr, a), expected)
    assert np.allclose(law.feedback(q, v, law.feedforward(p, vr, a)), expected)


def test_feedback_saturates_planar_norm_only():
    law = HolonomicPD(np.array([[1.0, 1.0, 1.0]]), np.array([2.0]), 1.0, 1.0)
    u = law.feedback(np.zeros((1, 3)), np.zeros((1, 3)), np.array([[30.0, 40.0, 7.0]]))
    assert np.allclose(u[0, :2], [1.2, 1.6])
    assert u[0, 2] == 7.0


def test_feedback_into_a_view_of_the_control_array():
    rng = np.random.default_rng(1)
    law = HolonomicPD(np.full((4, 3), 10.0), np.full(4, 40.0), 8.0, 1.0)
    q, v, ff = (rng.normal(scale=20.0, size=(4, 3)) for _ in range(3))
    ctrl = np.zeros(13)  # a simulator's control array, the law's block at offset 1
    out = ctrl[1:13].reshape(4, 3)
    expected = law.feedback(q, v, ff)
    assert np.abs(expected[:, :2]).max() > 40.0 / np.sqrt(2)  # some rows saturate
    got = law.feedback(q, v, ff, out=out)
    assert got is out
    assert np.array_equal(out, expected) and ctrl[0] == 0.0
    assert np.all(np.hypot(out[:, 0], out[:, 1]) <= 40.0 + 1e-9)


def _simulate_double_integrator(law, ref, t_end, dt=1e-3):
    """Exact tracking of a smooth reference by m q'' = F from a wrong initial state."""
    n = len(law.mass)
    q = np.full((n, 2), 0.3)
    v = np.zeros((n, 2))
    errs = []
    for k in range(int(t_end / dt)):
        p, pv, pa = ref(k * dt)
        f = law.command(q, v, p, pv, pa)
        v = v + dt * f / law.mass[:, None]
        q = q + dt * v
        errs.append(np.linalg.norm(q - p, axis=1).max())
    return np.array(errs)


def test_pd_converges_and_tracks_with_feedforward():
    law = HolonomicPD(np.array([10.0, 12.0]), np.array([1e4, 1e4]), 8.0, 1.0)

    def ref(t):
        w = 0.8
        p = np.array([[np.cos(w * t), np.sin(w * t)]] * 2)
        v = w * np.array([[-np.sin(w * t), np.cos(w * t)]] * 2)
        return p, v, -(w**2) * p

    errs = _simulate_double_integrator(law, ref, 3.0)
    assert errs[0] > 0.5
    assert errs[-1] < 1e-3  # the error decays like (1 + ω t) e^{-ω t} with feed-forward


def _simulate_unicycle(law, pose, ref_pose, v_r, w_r, dt=1e-3, steps=5000):
    for _ in range(steps):
        v, w = law.command(pose, ref_pose, v_r, w_r)
        pose = pose + dt * np.stack([v * np.cos(pose[:, 2]), v * np.sin(pose[:, 2]), w], axis=1)
        # the reference unicycle moves with the same law of motion
        ref_pose = ref_pose + dt * np.stack(
            [v_r * np.cos(ref_pose[:, 2]), v_r * np.sin(ref_pose[:, 2]), w_r], axis=1
        )
    return pose, ref_pose


def test_kanayama_converges_on_straight_and_circular_references():
    law = Kanayama()
    pose = np.array([[0.0, 0.3, 0.4], [0.0, -0.2, -0.3]])
    ref = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    v_r = np.array([1.0, 0.8])
    w_r = np.array([0.0, 0.4])
    pose, ref = _simulate_unicycle(law, pose, ref, v_r, w_r, steps=8000)
    ex, ey, eth = law.errors(pose, ref)
    assert np.abs(ex).max() < 1e-3 and np.abs(ey).max() < 1e-3 and np.abs(eth).max() < 1e-3


def test_kanayama_turns_in_place_at_rest():
    law = Kanayama()
    pose = np.array([[1.0, 1.0, 0.0]])
    ref = np.array([[1.0, 1.0, 1.2]])
    pose, _ = _simulate_unicycle(law, pose, ref, np.zeros(1), np.zeros(1), steps=3000)
    assert abs(pose[0, 2] - 1.2) < 1e-3
    assert np.linalg.norm(pose[0, :2] - [1.0, 1.0]) < 1e-6


def test_wheel_speeds_roundtrip_and_keep_curvature_when_saturated():
    v, w = np.array([0.5, 2.0]), np.array([0.3, 1.0])
    track, r, lim = np.array([0.4, 0.4]), np.array([0.05, 0.05]), np.array([100.0, 30.0])
    ws = wheel_speeds(v, w, track, r, lim)
    v2, w2 = body_speeds(ws, track, r)
    assert np.isclose(v2[0], 0.5) and np.isclose(w2[0], 0.3)
    assert np.abs(ws[1]).max() == pytest.approx(30.0)
    assert w2[1] / v2[1] == pytest.approx(w[1] / v[1])


def test_trigonometry_free_forms_equal_the_reference_laws():
    from controllers.diff_drive import wheel_speeds_fast

    rng = np.random.default_rng(3)
    law = Kanayama()
    pose = rng.uniform(-3, 3, (20, 3))
    ref = rng.uniform(-3, 3, (20, 3))
    v_r, w_r = rng.uniform(0, 1, 20), rng.uniform(-1, 1, 20)
    cs = np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], axis=1)
    cs_r = np.stack([np.cos(ref[:, 2]), np.sin(ref[:, 2])], axis=1)
    v1, w1 = law.command(pose, ref, v_r, w_r)
    v2, w2 = law.command_cs(pose[:, :2], cs, ref[:, :2], cs_r, v_r, w_r)
    assert np.allclose(v1, v2) and np.allclose(w1, w2)
    track, r = rng.uniform(0.3, 0.5, 20), rng.uniform(0.04, 0.06, 20)
    lim = np.full(20, 30.0)
    a = wheel_speeds(v1 * 20, w1 * 20, track, r, lim)  # scaled up: some saturate
    b = wheel_speeds_fast(v1 * 20, w1 * 20, track / 2 / r, 1 / r, lim, 30.0)
    assert np.allclose(a, b)
