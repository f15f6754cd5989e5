"""PD trajectory tracking with acceleration feed-forward for holonomic robots (numpy only).

For robot i with mass m_i, reference position p, velocity v and acceleration a
(the Ruckig plan), and measured position q and velocity q̇, the planar force is

    F = m (a + k_p (p - q) + k_d (v - q̇)) + b v,   k_p = ω_n²,  k_d = 2 ζ ω_n,

where b is the known viscous damping of the drive (fed forward). On a damped
double integrator m q̈ = F − b q̇ the tracking error then obeys
ë + (k_d + b/m) ė + k_p e = 0 (critically damped for ζ = 1 and b = 0). The force
is saturated by its norm (direction kept). The same law holds the yaw.

Everything is vectorised over the robots: arrays have a leading robot axis.
Because the law is affine in the state, it splits into a time-varying part
(:meth:`HolonomicPD.feedforward`, computable for a whole reference table at
once) and a state feedback (:meth:`HolonomicPD.feedback`), which is what an
executor calls once per control tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def pd_gains(natural_frequency: float, damping_ratio: float = 1.0) -> tuple[float, float]:
    """(k_p, k_d) placing both closed-loop poles at natural frequency ω_n, damping ζ."""
    if natural_frequency <= 0 or damping_ratio <= 0:
        raise ValueError("natural frequency and damping ratio must be positive")
    return natural_frequency**2, 2.0 * damping_ratio * natural_frequency


def saturate_norm(u: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Scale each row of ``u`` (N, d) down to norm ``limit`` (N,), keeping its direction."""
    n = np.linalg.norm(u, axis=-1)
    scale = np.minimum(1.0, np.asarray(limit) / np.maximum(n, 1e-12))
    return u * scale[..., None]


@dataclass(frozen=True)
class HolonomicPD:
    """Vectorised PD + acceleration feed-forward law for N holonomic robots.

    The controlled coordinates are x, y and optionally more (the executor adds
    yaw as a third, with the yaw inertia as its "mass"); the first two form the
    planar force, which is saturated by its norm.

    Attributes:
        mass: (N,) masses [kg], or (N, D) mass (inertia) per coordinate.
        max_force: (N,) bound on the planar force norm [N].
        natural_frequency: ω_n of the loop [rad/s].
        damping_ratio: ζ of the loop.
        damping: (N,) or (N, D) viscous damping b fed forward as b v_ref [N s/m].
    """

    mass: np.ndarray
    max_force: np.ndarray
    natural_frequency: float = 8.0
    damping_ratio: float = 1.0
    damping: np.ndarray | float = 0.0

    def __post_init__(self) -> None:
        m = np.asarray(self.mass, dtype=float)
        m = np.stack([m, m], axis=1) if m.ndim == 1 else m
        kp, kd = pd_gains(self.natural_frequency, self.damping_ratio)
        fmax2 = np.asarray(self.max_force, dtype=float) ** 2
        b = np.asarray(self.damping, dtype=float)
        b = np.stack([b, b], axis=1) if b.ndim == 1 else b
        object.__setattr__(self, "_m", m)
        object.__setattr__(self, "_b", np.broadcast_to(b, m.shape))
        object.__setattr__(self, "_mkp", m * kp)
        object.__setattr__(self, "_mkd", m * kd)
        object.__setattr__(self, "_fmax2", fmax2)
        fmin = float(np.sqrt(fmax2.min())) if fmax2.size else np.inf
        object.__setattr__(self, "_fmin_axis", fmin / np.sqrt(2.0))

    @property
    def gains(self) -> tuple[float, float]:
        """(k_p [1/s^2], k_d [1/s])."""
        return pd_gains(self.natural_frequency, self.damping_ratio)

    def command(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        ref_pos: np.ndarray,
        ref_vel: np.ndarray,
        ref_acc: np.ndarray,
    ) -> np.ndarray:
        """Forces (N, D) from the state and reference (all (N, D))."""
        return self.feedback(pos, vel, self.feedforward(ref_pos, ref_vel, ref_acc))

    def feedforward(
        self, ref_pos: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray
    ) -> np.ndarray:
        """Time-varying part M (a + k_p p + k_d v) + B v, for arrays (..., N, D)."""
        kp, kd = self.gains
        m, b = self._m, self._b  # type: ignore[attr-defined]
        return m * (ref_acc + kp * ref_pos + kd * ref_vel) + b * ref_vel

    def feedback(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        feedforward: np.ndarray,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """Forces (N, D) from the state and one :meth:`feedforward` row.

        ``feedback(q, v, feedforward(p, v_r, a))`` is the full law; it is split
        so that the feed-forward of a whole reference table is computed once.
        ``out`` (N, D), if given, receives the forces (it may be a view of the
        simulator's control array).
        """
        u = np.multiply(self._mkp, pos, out=out)  # type: ignore[attr-defined]
        np.subtract(feedforward, u, out=u)
        u -= np.multiply(self._mkd, vel, out=self._scratch(u.shape))  # type: ignore[attr-defined]
        # cheap test first: no row can exceed the bound if no component exceeds bound/√2
        fx = u[:, :2]
        lim = self._fmin_axis  # type: ignore[attr-defined]
        if fx.size and (fx.max() > lim or fx.min() < -lim):
            f2 = u[:, 0] ** 2 + u[:, 1] ** 2
            scale = np.sqrt(np.minimum(1.0, self._fmax2 / np.maximum(f2, 1e-300)))  # type: ignore[attr-defined]
            u[:, :2] *= scale[:, None]
        return u

    def _scratch(self, shape: tuple[int, ...]) -> np.ndarray:
        buf: np.ndarray | None = self.__dict__.get("_buf")
        if buf is None or buf.shape != shape:
            buf = np.empty(shape)
            object.__setattr__(self, "_buf", buf)
        return buf
