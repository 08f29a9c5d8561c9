"""LuGre slip observer on the rotation about the centre of rotation (seed 004 II-A, eq. 1-2).

The object held at a fingertip slides, if at all, as a rotation with speed
``omega`` about a centre of rotation (CoR) at signed distance ``c`` from the
contact centre. The LuGre model of that rotation (seed 004 eq. 1-2)::

    dzeta/dt  = omega - sigma_0 / g(f_n, c) * zeta * |omega|          (1)
    domega/dt = l (-sigma_0 zeta - sigma_1 omega + y)                  (2)

``zeta`` is the bristle state (rad), ``sigma_0 zeta`` the dry friction
torque about the CoR, ``g`` its maximum (from the limit surface,
:func:`handoverkit.control.limit_surface.cor_friction_torque`), ``sigma_1
omega`` the viscous part and ``y = tau_n - c f_t`` the generalised friction
torque measured at the fingertip. The gain is the inverse rotational inertia
of the object about the CoR (parallel axes), ``l = 1 / (I_o + M_o c**2)``,
so eq. 2 is the object's own rotation. Driven by the *measured* contact
torque, the error of ``omega`` obeys the same dynamics with the friction
mismatch as its only input, so the estimate follows the true slip speed
(an observer with gain ``l``). While ``|y| < g`` the bristles hold the load
(``zeta -> y / sigma_0``, ``omega -> 0``); once ``|y| > g`` the dry friction
saturates and ``omega`` builds up.

Defaults are the seed group's observer parameters (``slipping_control``
repository, ``slipping_control.launch``, "PARAMS Observer"): ``sigma_0 = 50``
(``sigma_02``), ``sigma_1 = 0.02`` (``beta_o2``), ``I_o = 7.4013e-4``,
``M_o = 0.350`` and a floor of 0.001 on ``g`` (``obs_min_gen_max_force``).
Seed 004 lets ``sigma_1`` depend on ``f_n`` and ``c`` as in its reference
[12]; that dependence is not reproduced here (a constant, as in the group's
launch file).

Integration (:func:`lugre_step`): sub-steps of at most ``max_substep_s``;
in each, ``omega`` is advanced with the old ``zeta`` and an implicit viscous
term, then ``zeta`` exactly for that ``omega`` (eq. 1 is linear in ``zeta``
at fixed ``omega``), which stays stable however stiff ``sigma_0 |omega| / g``
becomes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from handoverkit.errors import ConfigError, InputError

__all__ = ["LuGreObserver", "LuGreParams", "lugre_derivatives", "lugre_step"]


@dataclass(frozen=True)
class LuGreParams:
    """Parameters of the LuGre rotation observer (seed 004 eq. 1-2).

    Defaults: seed group's ``slipping_control.launch`` ("PARAMS Observer").

    Attributes:
        sigma_0: bristle stiffness, N m / rad.
        sigma_1: viscous friction coefficient, N m s / rad.
        inertia_kgm2: object's rotational inertia about the contact normal
            through the contact centre, kg m^2.
        mass_kg: object's mass (parallel-axis term of the inertia about the
            CoR), kg.
        min_dry_torque_Nm: floor on ``g`` so eq. 1 stays defined, N m.
        max_substep_s: longest integration sub-step, s.
    """

    sigma_0: float = 50.0  # N m / rad
    sigma_1: float = 0.02  # N m s / rad
    inertia_kgm2: float = 7.4013e-4  # kg m^2
    mass_kg: float = 0.350  # kg
    min_dry_torque_Nm: float = 0.001  # N m
    max_substep_s: float = 2.5e-4  # s

    def __post_init__(self) -> None:
        for name in (
            "sigma_0",
            "sigma_1",
            "inertia_kgm2",
            "mass_kg",
            "min_dry_torque_Nm",
            "max_substep_s",
        ):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v <= 0
            ):
                raise ConfigError(f"LuGreParams.{name}: expected a finite number > 0, got {v!r}")


def _gain(c_m: float, params: LuGreParams) -> float:
    """``l = 1 / (I_o + M_o c**2)``, 1 / (kg m^2)."""
    return 1.0 / (params.inertia_kgm2 + params.mass_kg * c_m * c_m)


def lugre_derivatives(
    zeta: float, omega: float, y_Nm: float, g_Nm: float, c_m: float, params: LuGreParams
) -> tuple[float, float]:
    """Right-hand side of seed 004 eq. 1-2.

    Args:
        zeta: bristle state, rad.
        omega: slip speed about the CoR, rad/s.
        y_Nm: generalised friction torque ``tau_n - c f_t``, N m.
        g_Nm: maximum dry friction torque about the CoR, N m (floored).
        c_m: CoR position, m.
        params: observer parameters.

    Returns:
        ``(dzeta/dt, domega/dt)`` in rad/s and rad/s^2.
    """
    g = max(g_Nm, params.min_dry_torque_Nm)
    dzeta = omega - params.sigma_0 / g * zeta * abs(omega)
    domega = _gain(c_m, params) * (-params.sigma_0 * zeta - params.sigma_1 * omega + y_Nm)
    return dzeta, domega


def lugre_step(
    zeta: float,
    omega: float,
    dt_s: float,
    y_Nm: float,
    g_Nm: float,
    c_m: float,
    params: LuGreParams,
) -> tuple[float, float]:
    """Advance eq. 1-2 by ``dt_s`` with ``y``, ``g`` and ``c`` held (module docstring).

    Returns:
        The new ``(zeta, omega)``, rad and rad/s.
    """
    g = max(g_Nm, params.min_dry_torque_Nm)
    l_gain = _gain(c_m, params)
    n = max(1, math.ceil(dt_s / params.max_substep_s - 1e-9))
    h = dt_s / n
    for _ in range(n):
        omega = (omega + h * l_gain * (y_Nm - params.sigma_0 * zeta)) / (
            1.0 + h * l_gain * params.sigma_1
        )
        rate = params.sigma_0 * abs(omega) / g
        if rate * h < 1e-12:
            zeta += h * omega
        else:
            zeta_ss = omega / rate
            zeta = zeta_ss + (zeta - zeta_ss) * math.exp(-rate * h)
    return zeta, omega


class LuGreObserver:
    """Slip-speed observer of seed 004 eq. 1-2, one :meth:`step` per control tick.

    Args:
        params: observer parameters (defaults: the seed group's).

    Attributes:
        zeta: bristle state, rad.
        omega: estimated slip speed about the CoR, rad/s.
    """

    def __init__(self, params: LuGreParams | None = None) -> None:
        self.params = LuGreParams() if params is None else params
        if not isinstance(self.params, LuGreParams):
            raise ConfigError(
                f"LuGreObserver.params: expected LuGreParams, got {type(self.params).__name__}"
            )
        self.zeta = 0.0
        self.omega = 0.0

    def reset(self) -> None:
        """Forget the state (no contact): ``zeta = omega = 0``."""
        self.zeta = 0.0
        self.omega = 0.0

    def step(self, dt_s: float, y_Nm: float, g_Nm: float, c_m: float = 0.0) -> float:
        """Advance the observer by one tick and return the estimated slip speed, rad/s.

        Args:
            dt_s: tick length, s (> 0).
            y_Nm: generalised friction torque ``tau_n - c f_t`` measured, N m.
            g_Nm: maximum dry friction torque about the CoR, N m (>= 0).
            c_m: CoR position, m.

        Raises:
            InputError: a non-finite value, ``dt_s <= 0`` or ``g_Nm < 0``
                (the state is left unchanged). Loops that must not raise
                check their samples first, as
                :class:`~handoverkit.control.grasp_force.GraspForceController` does.
        """
        values = (dt_s, y_Nm, g_Nm, c_m)
        if not all(math.isfinite(v) for v in values):
            raise InputError(
                f"LuGreObserver.step: expected finite (dt_s, y_Nm, g_Nm, c_m), got {values!r}"
            )
        if dt_s <= 0.0 or g_Nm < 0.0:
            raise InputError(
                f"LuGreObserver.step: expected dt_s > 0 and g_Nm >= 0, got {dt_s!r}, {g_Nm!r}"
            )
        self.zeta, self.omega = lugre_step(
            self.zeta, self.omega, dt_s, y_Nm, g_Nm, c_m, self.params
        )
        return self.omega
