"""Smooth, limited motion toward a goal that may move (a predicted handover pose).

:class:`TargetShaper` is a critically damped second-order filter on a
Cartesian position with a speed and an acceleration limit: the commanded
target glides toward the (possibly jumping, noisy) goal without steps, so the
impedance controller never sees a discontinuous reference. It is the
position-interface counterpart of the minimum-jerk profile: for a goal that
stands still it produces a smooth bell-shaped speed profile.

Speed (:mod:`handoverkit.jit`): the step runs as a numba kernel (about 1 us
instead of about 8 us); the numpy step is the reference (``compiled=False``).
"""

from __future__ import annotations

import math

import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError


@jit.njit
def _step_kernel(
    p: np.ndarray,
    v: np.ndarray,
    g0: float,
    g1: float,
    g2: float,
    omega_n: float,
    max_speed: float,
    max_accel: float,
    dt_s: float,
) -> None:
    """:meth:`TargetShaper.step` on ``p`` and ``v`` ``(3,)`` in place, toward ``(g0, g1, g2)``."""
    kp = omega_n * omega_n
    kd = 2.0 * omega_n
    a0 = kp * (g0 - p[0]) - kd * v[0]
    a1 = kp * (g1 - p[1]) - kd * v[1]
    a2 = kp * (g2 - p[2]) - kd * v[2]
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if na > max_accel:
        s = max_accel / na
        a0, a1, a2 = a0 * s, a1 * s, a2 * s
    v0 = v[0] + a0 * dt_s
    v1 = v[1] + a1 * dt_s
    v2 = v[2] + a2 * dt_s
    nv = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if nv > max_speed:
        s = max_speed / nv
        v0, v1, v2 = v0 * s, v1 * s, v2 * s
    v[0], v[1], v[2] = v0, v1, v2
    p[0] += v0 * dt_s
    p[1] += v1 * dt_s
    p[2] += v2 * dt_s


jit.on_warm_up(lambda: _step_kernel(np.zeros(3), np.zeros(3), 1.0, 0.0, 0.0, 4.0, 0.4, 2.0, 1e-3))


class TargetShaper:
    """Second-order goal follower with speed and acceleration limits.

    Args:
        p0: start position ``(3,)``, m.
        omega_n: natural frequency of the filter, rad/s (higher is faster).
        max_speed_mps: speed limit, m/s.
        max_accel_mps2: acceleration limit, m/s^2.
        compiled: step with the numba kernel (``None``:
            :data:`handoverkit.jit.ENABLED`); ``False`` runs the numpy reference.
    """

    def __init__(
        self,
        p0: np.ndarray,
        omega_n: float = 4.0,
        max_speed_mps: float = 0.4,
        max_accel_mps2: float = 2.0,
        *,
        compiled: bool | None = None,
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
        self.compiled = jit.use_compiled(compiled)
        self.p = np.array(p0, dtype=float).reshape(3)
        self.v = np.zeros(3)

    def reset(self, p0: np.ndarray) -> None:
        """Restart at ``p0`` at rest."""
        self.p[:] = p0
        self.v[:] = 0.0

    def step(self, goal: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance one period toward ``goal``; returns ``(p, v)`` (views, do not keep)."""
        if self.compiled and type(goal) is np.ndarray and goal.shape == (3,):
            g0, g1, g2 = goal.tolist()
            _step_kernel(
                self.p, self.v, float(g0), float(g1), float(g2),
                self.omega_n, self.max_speed, self.max_accel, float(dt_s),
            )  # fmt: skip
            return self.p, self.v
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
