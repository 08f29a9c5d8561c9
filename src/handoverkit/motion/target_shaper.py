"""Smooth, limited motion toward a goal that may move (a predicted handover pose).

:class:`TargetShaper` is a critically damped second-order filter on a
Cartesian position with a speed and an acceleration limit: the commanded
target glides toward the (possibly jumping, noisy) goal without steps, so the
impedance controller never sees a discontinuous reference. It is the
position-interface counterpart of the minimum-jerk profile: for a goal that
stands still it produces a smooth bell-shaped speed profile.
"""

from __future__ import annotations

import numpy as np

from handoverkit.errors import ConfigError


class TargetShaper:
    """Second-order goal follower with speed and acceleration limits.

    Args:
        p0: start position ``(3,)``, m.
        omega_n: natural frequency of the filter, rad/s (higher is faster).
        max_speed_mps: speed limit, m/s.
        max_accel_mps2: acceleration limit, m/s^2.
    """

    def __init__(
        self,
        p0: np.ndarray,
        omega_n: float = 4.0,
        max_speed_mps: float = 0.4,
        max_accel_mps2: float = 2.0,
    ) -> None:
        for name, v in (
            ("omega_n", omega_n),
            ("max_speed_mps", max_speed_mps),
            ("max_accel_mps2", max_accel_mps2),
        ):
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"TargetShaper.{name}: expected > 0, got {v!r}")
        self.omega_n = float(omega_n)
        self.max_speed = float(max_speed_mps)
        self.max_accel = float(max_accel_mps2)
        self.p = np.array(p0, dtype=float).reshape(3)
        self.v = np.zeros(3)

    def reset(self, p0: np.ndarray) -> None:
        """Restart at ``p0`` at rest."""
        self.p[:] = p0
        self.v[:] = 0.0

    def step(self, goal: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance one period toward ``goal``; returns ``(p, v)`` (views, do not keep)."""
        w = self.omega_n
        a = w * w * (goal - self.p) - 2.0 * w * self.v
        na = float(np.sqrt(a @ a))
        if na > self.max_accel:
            a *= self.max_accel / na
        self.v += a * dt_s
        nv = float(np.sqrt(self.v @ self.v))
        if nv > self.max_speed:
            self.v *= self.max_speed / nv
        self.p += self.v * dt_s
        return self.p, self.v
