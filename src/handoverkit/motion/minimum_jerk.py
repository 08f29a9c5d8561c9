"""Minimum-jerk point-to-point profiles (Flash & Hogan, 1985).

The hand path that minimises the integrated squared jerk between two rest
points is the quintic

    p(t) = p0 + (p1 - p0) * s(tau),   s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,
    tau = t / T,

with zero velocity and acceleration at both ends. Human reaching motions,
including the approach phase of a handover (seed 000 II-B), follow it closely,
so the simulated human and the synthetic test streams use it. Peak speed is
``1.875 |p1 - p0| / T`` at ``tau = 0.5``; peak acceleration
``5.774 |p1 - p0| / T^2`` at ``tau = (3 - sqrt(3)) / 6``.
"""

from __future__ import annotations

import math

import numpy as np

from handoverkit.errors import ConfigError, InputError

__all__ = ["minimum_jerk"]


def minimum_jerk(
    p0: object, p1: object, duration_s: float, t_s: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of a minimum-jerk move from ``p0`` to ``p1``.

    The move starts at ``t_s = 0`` and ends at ``t_s = duration_s``; before the
    start the profile rests at ``p0``, after the end at ``p1`` (velocity and
    acceleration zero), so it can be sampled on any time grid.

    Args:
        p0: start point, scalar or shape ``(k,)`` (any unit, e.g. m).
        p1: end point, same shape as ``p0``.
        duration_s: duration ``T`` of the move, s, > 0.
        t_s: time(s) since the start, scalar or shape ``(n,)``, s.

    Returns:
        ``(p, v, a)``: position, velocity (unit/s) and acceleration (unit/s^2).
        Shapes are ``t_s.shape + p0.shape``: ``(k,)`` for a scalar time and
        ``(n, k)`` for ``n`` times (scalars for scalar ``p0`` and ``t_s``).

    Raises:
        ConfigError: ``duration_s`` is not a finite number > 0.
        InputError: ``p0`` and ``p1`` differ in shape, or any input is not finite.
    """
    if not (isinstance(duration_s, int | float) and math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(
            f"minimum_jerk.duration_s: expected a finite number > 0, got {duration_s!r}"
        )
    a0 = np.asarray(p0, dtype=float)
    a1 = np.asarray(p1, dtype=float)
    t = np.asarray(t_s, dtype=float)
    if a0.shape != a1.shape:
        raise InputError(
            f"minimum_jerk: p0 and p1 must have the same shape, got {a0.shape} and {a1.shape}"
        )
    if t.ndim > 1:
        raise InputError(f"minimum_jerk.t_s: expected a scalar or shape (n,), got shape {t.shape}")
    for name, arr in (("p0", a0), ("p1", a1), ("t_s", t)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"minimum_jerk.{name}: expected finite values, got {arr!r}")
    T = float(duration_s)
    tau = np.clip(t / T, 0.0, 1.0)
    tau2 = tau * tau
    tau3 = tau2 * tau
    s = tau3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * tau2 * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (T * T)
    # Outside [0, T] the clipped tau already gives s in {0, 1} and ds = dds = 0.
    d = a1 - a0
    shape = t.shape + (1,) * a0.ndim
    s, ds, dds = s.reshape(shape), ds.reshape(shape), dds.reshape(shape)
    return a0 + d * s, d * ds, d * dds
