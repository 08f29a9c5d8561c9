"""Limit surface of a soft fingertip on a planar slider (seed 004 II-A).

The object is a *planar slider* pressed by a fingertip with normal force
``f_n``; it exchanges a tangential force ``f_t`` and a torsional moment
``tau_n`` with the finger. Under an axisymmetric pressure distribution the
contact is a disc of radius (seed 004 II-A)::

    rho = delta * f_n ** gamma

and the pressure over it is the profile of the seed group's soft-finger model,

    p(r) ∝ (1 - (r / rho) ** k) ** (1 / k),     0 <= r <= rho,

(``k = 2`` is Hertzian, ``k -> inf`` uniform). Dry friction with coefficient
``mu`` under a rotation about a centre of rotation (CoR) at distance ``c``
from the disc's centre gives, in the normalised coordinates ``c~ = c / rho``,

    f_t   = mu f_n F(c~)                       F = |∫ p^ (x^ + c~) / d dA^|
    tau_n = mu f_n rho T(c~)                   T = |∫ p^ (x^ (x^ + c~) + y^^2) / d dA^|
    g     = mu f_n rho G(c~),   G = T + c~ F = ∫ p^ d dA^

with ``p^`` the unit-load profile on the unit disc and ``d`` the distance of
a point from the CoR. ``(f_t, tau_n)`` over ``c~ in [0, inf)`` is the limit
surface (LS, seed 004 Fig. 2): ``c~ = 0`` is pure torsion (``tau_max = xi mu
f_n rho``, ``xi = T(0)``), ``c~ -> inf`` pure translation (``f_t,max = mu
f_n``); ``g`` is the largest dry-friction torque about the CoR, the ``g(f_n,
c)`` of the LuGre observer (seed 004 eq. 1).

Normalising ``f~ = f_t / (mu f_n)`` and ``tau~ = tau_n / (xi mu delta f_n
** (1 + gamma))`` makes the surface one curve ``tau~ = LS(f~)`` for every
``f_n`` (it only depends on ``k``); a load is inside the LS, so no slip
occurs, iff ``tau~ <= LS(f~)``. Both normalised coordinates fall as ``f_n``
grows, so the LS (and the non-slipping region) grows with the grasp force and
the minimum normal force ``f_nLS`` that keeps a measured ``(f_t, tau_n)``
inside it is the unique root of ``LS(f~(f_n)) - tau~(f_n)`` (seed 004 II-A,
"following the same arguments of [9]").

The CoR of the slip the load would cause is found from the ratio ``s = f~ **
(1 + gamma) / tau~ = xi delta mu ** -gamma |f_t| ** (1 + gamma) / |tau_n|``,
which does not depend on ``f_n`` and grows monotonically along the LS from 0
(torsion) to infinity (translation).

Defaults are the seed group's published values (``slipping_control``
repository, ``slipping_control.launch``, "PARAMS COMPUTE_LS"): ``delta =
0.004353``, ``gamma = 0.2569``, ``mu = 0.8``, ``k = 4``; its CoR is capped at
``max_cor_tilde = 100`` radii (pure translation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from handoverkit.errors import ConfigError

__all__ = [
    "LimitSurfaceParams",
    "LimitSurfaceTable",
    "contact_radius",
    "cor_friction_torque",
    "estimate_cor",
    "limit_surface_table",
    "max_torsion",
    "min_normal_force",
    "normalized_torsion_bound",
]

_N_RADIAL = 96
_N_ANGULAR = 192
_N_COR = 240


def _positive(owner: str, name: str, value: object) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ConfigError(f"{owner}.{name}: expected a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class LimitSurfaceParams:
    """Soft-contact and friction parameters of one fingertip (seed 004 II-A).

    Defaults: seed group's ``slipping_control.launch`` ("PARAMS COMPUTE_LS").

    Attributes:
        delta: contact-radius gain, m / N**gamma (``rho = delta f_n**gamma``).
        gamma: contact-radius exponent, dimensionless, in (0, 1).
        mu: dry-friction coefficient, dimensionless.
        k: pressure-profile exponent, dimensionless, >= 1.
        max_cor_tilde: cap of the normalised CoR distance ``c / rho`` (pure
            translation), dimensionless.
    """

    delta: float = 0.004353  # m / N**gamma
    gamma: float = 0.2569  # 1
    mu: float = 0.8  # 1
    k: float = 4.0  # 1
    max_cor_tilde: float = 100.0  # 1

    def __post_init__(self) -> None:
        _positive("LimitSurfaceParams", "delta", self.delta)
        if _positive("LimitSurfaceParams", "gamma", self.gamma) >= 1.0:
            raise ConfigError(f"LimitSurfaceParams.gamma: expected in (0, 1), got {self.gamma!r}")
        _positive("LimitSurfaceParams", "mu", self.mu)
        if _positive("LimitSurfaceParams", "k", self.k) < 1.0:
            raise ConfigError(f"LimitSurfaceParams.k: expected >= 1, got {self.k!r}")
        if _positive("LimitSurfaceParams", "max_cor_tilde", self.max_cor_tilde) < 1.0:
            raise ConfigError(
                f"LimitSurfaceParams.max_cor_tilde: expected >= 1, got {self.max_cor_tilde!r}"
            )


@dataclass(frozen=True)
class LimitSurfaceTable:
    """The normalised LS of one pressure profile, sampled along the CoR distance.

    All arrays have shape ``(n,)``, ordered by increasing ``cor_tilde`` and
    ending with the pure-translation point ``(f~, tau~) = (1, 0)``.

    Attributes:
        cor_tilde: normalised CoR distance ``c / rho``.
        ft_tilde: ``f_t / (mu f_n)`` on the LS (increasing).
        taun_tilde: ``tau_n / tau_max`` on the LS (decreasing).
        g_tilde: dry-friction torque about the CoR over ``mu f_n rho``.
        xi: ``tau_max / (mu f_n rho)``, the torsion factor of the profile.
    """

    cor_tilde: np.ndarray
    ft_tilde: np.ndarray
    taun_tilde: np.ndarray
    g_tilde: np.ndarray
    xi: float


@lru_cache(maxsize=8)
def limit_surface_table(k: float, max_cor_tilde: float = 100.0) -> LimitSurfaceTable:
    """Sample the normalised LS of the profile ``(1 - r**k)**(1/k)`` (module docstring).

    Integrates over the unit disc with Gauss-Legendre radii and midpoint
    angles. Cached per ``(k, max_cor_tilde)``: call once, off the control loop.

    Args:
        k: pressure-profile exponent (>= 1).
        max_cor_tilde: largest normalised CoR distance sampled.

    Returns:
        The sampled surface, see :class:`LimitSurfaceTable`.
    """
    LimitSurfaceParams(k=k, max_cor_tilde=max_cor_tilde)  # validates both
    nodes, weights = np.polynomial.legendre.leggauss(_N_RADIAL)
    r = 0.5 * (nodes + 1.0)
    w_r = 0.5 * weights
    theta = (np.arange(_N_ANGULAR) + 0.5) * (2.0 * np.pi / _N_ANGULAR)
    p = np.clip(1.0 - r**k, 0.0, None) ** (1.0 / k)
    w = (p * r * w_r)[:, None] * np.full(_N_ANGULAR, 2.0 * np.pi / _N_ANGULAR)[None, :]
    w = w / w.sum()  # unit normal load
    x = (r[:, None] * np.cos(theta)[None, :]).ravel()
    y = (r[:, None] * np.sin(theta)[None, :]).ravel()
    w = w.ravel()
    cor = np.concatenate(([0.0], np.geomspace(1e-3, max_cor_tilde, _N_COR - 1)))
    xc = x[None, :] + cor[:, None]
    d = np.hypot(xc, y[None, :])
    ft = np.abs((w * xc / d).sum(axis=1))
    tau = np.abs((w * (x * xc + y * y) / d).sum(axis=1))
    g = (w * d).sum(axis=1)
    xi = float(tau[0])
    return LimitSurfaceTable(
        cor_tilde=np.append(cor, np.inf),
        ft_tilde=np.append(ft, 1.0),
        taun_tilde=np.append(tau / xi, 0.0),
        g_tilde=np.append(g, np.inf),
        xi=xi,
    )


def contact_radius(f_n: float, params: LimitSurfaceParams) -> float:
    """Radius of the contact disc, m: ``rho = delta f_n**gamma`` (seed 004 II-A)."""
    return params.delta * max(f_n, 0.0) ** params.gamma


def max_torsion(f_n: float, params: LimitSurfaceParams) -> float:
    """Largest torsional moment the contact withstands alone, N m: ``xi mu f_n rho``."""
    table = limit_surface_table(params.k, params.max_cor_tilde)
    return table.xi * params.mu * max(f_n, 0.0) * contact_radius(f_n, params)


def normalized_torsion_bound(ft_tilde: float, table: LimitSurfaceTable) -> float:
    """``LS(f~)``: the largest ``tau~`` inside the LS at tangential load ``f~`` (0 beyond 1)."""
    if ft_tilde >= 1.0:
        return 0.0
    return float(np.interp(max(ft_tilde, 0.0), table.ft_tilde, table.taun_tilde))


def _inside_margin(
    f_n: float, f_t: float, tau_n: float, params: LimitSurfaceParams, table: LimitSurfaceTable
) -> float:
    """``LS(f~) - tau~`` at normal force ``f_n``: >= 0 inside the LS, increasing in ``f_n``."""
    ft_tilde = f_t / (params.mu * f_n)
    tau_tilde = tau_n / (table.xi * params.mu * params.delta * f_n ** (1.0 + params.gamma))
    return normalized_torsion_bound(ft_tilde, table) - tau_tilde


def min_normal_force(f_t: float, tau_n: float, params: LimitSurfaceParams) -> float:
    """Minimum normal force ``f_nLS`` keeping the load ``(f_t, tau_n)`` inside the LS.

    Seed 004 II-A: the static contribution of eq. 3. Only magnitudes matter
    (the LS is symmetric). The root lies between ``lo = max(f_t / mu,
    (tau_n / (xi mu delta)) ** (1 / (1 + gamma)))`` (each load alone) and
    ``2 lo`` (the LS is convex, so it contains the line ``f~ + tau~ = 1``).

    Args:
        f_t: tangential force magnitude, N.
        tau_n: torsional moment magnitude, N m.
        params: contact parameters.

    Returns:
        ``f_nLS``, N (0 for no load).
    """
    f_t = abs(f_t)
    tau_n = abs(tau_n)
    table = limit_surface_table(params.k, params.max_cor_tilde)
    lo = max(
        f_t / params.mu,
        (tau_n / (table.xi * params.mu * params.delta)) ** (1.0 / (1.0 + params.gamma)),
    )
    if lo == 0.0:
        return 0.0
    if f_t == 0.0 or tau_n == 0.0:
        return lo
    if _inside_margin(lo, f_t, tau_n, params, table) >= 0.0:
        return lo
    return float(brentq(_inside_margin, lo, 2.0 * lo, args=(f_t, tau_n, params, table), xtol=1e-9))


def estimate_cor(f_t: float, tau_n: float, f_n: float, params: LimitSurfaceParams) -> float:
    """Signed CoR position ``c``, m, of the slip the load ``(f_t, tau_n)`` would start.

    From the ``f_n``-free ratio ``s = xi delta mu**-gamma |f_t|**(1+gamma) /
    |tau_n|`` (module docstring), mapped to ``c~`` along the LS, then scaled
    by ``rho(f_n)``. The sign makes the generalised friction torque of seed
    004 eq. 1-2, ``y = tau_n - c f_t``, add the two loads: ``y = sign(tau_n)
    (|tau_n| + |c| |f_t|)``.

    Args:
        f_t: tangential force, N (signed).
        tau_n: torsional moment, N m (signed).
        f_n: normal force, N.
        params: contact parameters.

    Returns:
        ``c``, m: 0 for pure torsion, ``±max_cor_tilde rho`` for pure translation.
    """
    table = limit_surface_table(params.k, params.max_cor_tilde)
    if f_t == 0.0:
        return 0.0
    if tau_n == 0.0:
        cor_tilde = params.max_cor_tilde
    else:
        s = (
            table.xi
            * params.delta
            * params.mu**-params.gamma
            * abs(f_t) ** (1.0 + params.gamma)
            / abs(tau_n)
        )
        ratio = table.ft_tilde[:-1] ** (1.0 + params.gamma) / table.taun_tilde[:-1]
        cor_tilde = float(np.interp(s, ratio, table.cor_tilde[:-1]))
    sign_tau = 1.0 if tau_n >= 0.0 else -1.0
    return -math.copysign(1.0, f_t) * sign_tau * cor_tilde * contact_radius(f_n, params)


def cor_friction_torque(f_n: float, c: float, params: LimitSurfaceParams) -> float:
    """``g(f_n, c)``, N m: largest dry-friction torque about a CoR at distance ``|c|``.

    ``g = mu f_n rho G(|c| / rho)`` (module docstring), the maximum dry
    friction of the LuGre observer (seed 004 eq. 1).
    """
    f_n = max(f_n, 0.0)
    rho = contact_radius(f_n, params)
    if rho == 0.0:
        return 0.0
    table = limit_surface_table(params.k, params.max_cor_tilde)
    cor_tilde = min(abs(c) / rho, params.max_cor_tilde)
    g = float(np.interp(cor_tilde, table.cor_tilde[:-1], table.g_tilde[:-1]))
    return params.mu * f_n * rho * g
