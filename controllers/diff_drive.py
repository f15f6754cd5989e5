"""Unicycle trajectory tracking for differential-drive robots (numpy only).

Kanayama et al. (1990), "A stable tracking control method for an autonomous
mobile robot". With the pose error expressed in the robot frame,

    e_x =  cos θ (x_r - x) + sin θ (y_r - y)
    e_y = -sin θ (x_r - x) + cos θ (y_r - y)
    e_θ = wrap(θ_r - θ)

the commands are

    v = v_r cos e_θ + k_x e_x
    ω = ω_r + v_r (k_y e_y + k_θ sin e_θ) + k_s sin e_θ.

The last term (not in Kanayama's law) keeps a heading loop when the reference
stands still, which is when the planned in-place turns happen. Linearised
about the reference, the lateral error obeys ë_y + (v_r k_θ + k_s) ė_y +
v_r² k_y e_y = 0. (v, ω) map to wheel speeds ω_{l,r} = (v ∓ ω b / 2) / r_w,
scaled down together when one exceeds the limit (curvature kept).
Vectorised over robots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def wheel_speeds(
    v: np.ndarray, omega: np.ndarray, track: np.ndarray, wheel_radius: np.ndarray, limit: np.ndarray
) -> np.ndarray:
    """(N, 2) left and right wheel speeds [rad/s] for body speeds (v [m/s], ω [rad/s]).

    Both wheels of a robot are scaled by the same factor when one would exceed
    ``limit``, so the commanded curvature is kept.
    """
    r = np.asarray(wheel_radius, dtype=float)
    lim = np.broadcast_to(np.asarray(limit, dtype=float), np.shape(v))
    return wheel_speeds_fast(
        np.asarray(v, dtype=float),
        np.asarray(omega, dtype=float),
        np.asarray(track) / 2 / r,
        1 / r,
        lim,
        float(lim.min(initial=np.inf)),
    )


def wheel_speeds_fast(
    v: np.ndarray,
    omega: np.ndarray,
    half_track_over_r: np.ndarray,
    inv_r: np.ndarray,
    limit: np.ndarray,
    limit_min: float,
) -> np.ndarray:
    """:func:`wheel_speeds` with precomputed geometry (b / 2 r_w, 1 / r_w); same result."""
    base = v * inv_r
    delta = omega * half_track_over_r
    out = np.empty((len(v), 2))
    out[:, 0] = base - delta
    out[:, 1] = base + delta
    peak = np.abs(base) + np.abs(delta)  # the larger of the two wheel speeds' magnitudes
    if peak.max(initial=0.0) > limit_min:
        out *= np.minimum(1.0, limit / np.maximum(peak, 1e-12))[:, None]
    return out


def body_speeds(
    wheels: np.ndarray, track: np.ndarray, wheel_radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`wheel_speeds` without saturation: (v, ω) from (N, 2) wheel speeds."""
    left, right = wheels[..., 0] * wheel_radius, wheels[..., 1] * wheel_radius
    return (left + right) / 2, (right - left) / np.asarray(track)


@dataclass(frozen=True)
class Kanayama:
    """Vectorised Kanayama tracking law for N unicycles.

    Attributes:
        k_x: longitudinal gain [1/s].
        k_y: lateral gain [1/m^2].
        k_theta: heading gain scaled by speed [1/m].
        k_s: heading gain at rest [1/s].
    """

    k_x: float = 3.0
    k_y: float = 9.0
    k_theta: float = 4.0
    k_s: float = 4.0

    def errors(
        self, pose: np.ndarray, ref_pose: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(e_x, e_y, e_θ) in the robot frame; poses are (N, 3) rows (x, y, θ)."""
        dx = ref_pose[:, 0] - pose[:, 0]
        dy = ref_pose[:, 1] - pose[:, 1]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        eth = (ref_pose[:, 2] - pose[:, 2] + np.pi) % (2 * np.pi) - np.pi
        return c * dx + s * dy, -s * dx + c * dy, eth

    def command_cs(
        self,
        xy: np.ndarray,
        cos_sin: np.ndarray,
        ref_xy: np.ndarray,
        ref_cos_sin: np.ndarray,
        ref_v: np.ndarray,
        ref_omega: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`command` with headings given as (cos θ, sin θ) rows: no trigonometry.

        sin e_θ and cos e_θ follow from the angle-difference identities, which
        is what the law needs (it uses e_θ only through them).
        """
        d = ref_xy - xy
        c, s = cos_sin[:, 0], cos_sin[:, 1]
        cr, sr = ref_cos_sin[:, 0], ref_cos_sin[:, 1]
        ex = c * d[:, 0] + s * d[:, 1]
        ey = c * d[:, 1] - s * d[:, 0]
        se = sr * c - cr * s
        ce = cr * c + sr * s
        v = ref_v * ce + self.k_x * ex
        omega = ref_omega + ref_v * (self.k_y * ey + self.k_theta * se) + self.k_s * se
        return v, omega

    def command(
        self, pose: np.ndarray, ref_pose: np.ndarray, ref_v: np.ndarray, ref_omega: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Body speeds (v, ω), each (N,), from the pose, reference pose and reference speeds."""

        def cos_sin(a: np.ndarray) -> np.ndarray:
            return np.stack([np.cos(a), np.sin(a)], axis=1)

        return self.command_cs(
            pose[:, :2],
            cos_sin(pose[:, 2]),
            ref_pose[:, :2],
            cos_sin(ref_pose[:, 2]),
            ref_v,
            ref_omega,
        )
