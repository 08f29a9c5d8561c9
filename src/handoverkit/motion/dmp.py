"""Cartesian dynamic movement primitives: a position DMP and a unit-quaternion DMP (seed 001).

Seed 001 (section 2.2, eq. 5-11) encodes each arm's end-effector pose as a
position DMP and an orientation DMP after Ude et al. (2014), "Orientation in
Cartesian space dynamic movement primitives", ICRA. The equations, with the
paper's symbols (``s`` is the phase, Ude's and Ijspeert's ``x``)::

    tau p_dot   = z                                                   (5)
    tau z_dot   = alpha_z (beta_z (g_p - p) - z) + s A_p f^p(s)        (6)
    tau s_dot   = -alpha_s s                                          (7)
    f_m(s)      = sum_i psi_i(s) w_mi / sum_i psi_i(s)                (8)
    psi_i(s)    = exp(-(s - c_i)^2 / (2 sigma_i^2))                   (9)
    tau q_dot   = 1/2 eta * q                                         (10)
    tau eta_dot = alpha_z (beta_z 2 log(g_o * conj(q)) - eta) + s A_o f^o(s)   (11)

How the paper's text is read where it is ambiguous (each choice is the one of
the works the paper cites for the details):

- Eq. 8 is printed as ``sum psi / sum psi * w``; it is the normalised weighted
  sum above (as in Ijspeert et al. 2013 and Ude et al. 2014).
- ``A`` (eq. 6) is diagonal with ``a_m = g_{p,m} - p_m``; the text says it
  scales the forcing term "according to the movement distance", so ``p_m`` is
  the *start* ``p_0`` of the movement, as in Ude et al. (2014, ``D_p =
  diag(g_p - p_0)``) and Ijspeert et al. (2013, ``g - y_0``). With
  ``amplitude_scaling=False`` it is the identity instead (the forcing term in
  absolute units, as ``movement_primitives`` does), for demonstrations whose net
  displacement in some axis is much smaller than their motion in it.
- Eq. 11 uses the same symbol ``A``; for orientation it is Ude et al.'s
  ``D_o = diag(2 log(g_o * conj(q_0)))``.
- ``log`` in eq. 11 is the quaternion logarithm, :func:`~handoverkit.spatial.quat_log`
  (half-angle convention, no short-way flip), so the attractor is the goal
  quaternion itself. The demonstration is made sign-continuous before the fit,
  and :meth:`CartesianDMP.set_goal` flips a new goal to the old one's
  hemisphere, so a goal given as ``-g`` does not add a full turn.
- ``eta`` is the angular velocity in the world frame times ``tau`` (``eta * q``
  multiplies from the left, :mod:`handoverkit.spatial`'s convention).

Gains (the seed gives none): ``alpha_z = 48``, ``beta_z = alpha_z / 4 = 12``
(critical damping) and ``alpha_s = 2``, the values used with Ude et al.'s
formulation by the Ude group's DMP code; ``N = 10`` basis functions per dimension (seed 001
section 3: "10 radial basis function networks"). Centres ``c_i`` are spaced
evenly in time over the demonstration, ``c_i = exp(-alpha_s (i - 1) / (N - 1))``;
widths ``sigma_i = (c_i - c_{i+1}) / 2`` (the last repeats the one before), so
neighbours overlap at ``exp(-2)``.

Fitting (as Ude et al. 2014 do): the demonstration fixes ``tau`` (its
duration), ``p_0``, ``q_0`` and the goals (its last sample); eq. 6 and 11
solved for the forcing term give a target per sample, and the weights of each
dimension are a ridge-regularised least-squares fit of ``s a_m f_m(s)`` to it.
Execution integrates the equations with any ``dt``: semi-implicit Euler on
``(z, p)`` and ``(eta, q)``, the exact exponential-map update of eq. 10 (the
quaternion stays unit), the exact solution of eq. 7 for the phase, and inner
steps of at most ``0.5 tau / alpha_z`` so a large ``dt`` stays stable. A speed
factor ``s_f`` runs the primitive ``s_f`` times faster than the demonstration:
``tau = T_demo / s_f`` (seed 001 eq. 18's speed factor).

The numerics are module functions of arrays (:func:`fit_position_dmp`,
:func:`step_position_dmp`, :func:`rollout_position_dmp` and the quaternion and
Cartesian ones); :class:`CartesianDMP` holds the state of one run for the
1 kHz loop in packed vectors and steps it with a numba kernel
(:mod:`handoverkit.motion._dmp_kernel`, about 1 us a step) or, with
``compiled=False``, its reference: the same arithmetic on plain Python floats
(about 10-20 us a step in CPython, against about 140 us for the two numpy
reference steps). Both compute what :func:`step_position_dmp` and
:func:`step_quaternion_dmp` compute, to round-off (tested).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

import handoverkit.motion._dmp_kernel as _kernel
from handoverkit import jit
from handoverkit.errors import ConfigError, InputError, require_time_step
from handoverkit.spatial import (
    SMALL_ANGLE,
    UNIT_TOL,
    integrate_quat,
    quat_conj,
    quat_error,
    quat_log,
    quat_mul,
)

__all__ = [
    "N_BASIS",
    "CartesianDMP",
    "CartesianDMPParams",
    "DMPGains",
    "PositionDMP",
    "PositionDMPState",
    "QuaternionDMP",
    "QuaternionDMPState",
    "basis_activations",
    "basis_centres",
    "basis_widths",
    "fit_cartesian_dmp",
    "fit_position_dmp",
    "fit_quaternion_dmp",
    "forcing_term",
    "phase",
    "rollout_cartesian_dmp",
    "rollout_position_dmp",
    "rollout_quaternion_dmp",
    "start_position_dmp",
    "start_quaternion_dmp",
    "step_position_dmp",
    "step_quaternion_dmp",
]

N_BASIS = 10
"""Basis functions per dimension, seed 001 section 3 ("10 radial basis function networks")."""

MAX_STEP_FACTOR = 0.5
"""Inner integration steps are at most ``MAX_STEP_FACTOR * tau / alpha_z`` s.

Semi-implicit Euler on the critically damped eq. 5-6 is stable for
``h alpha_z / tau < 1.66``; 0.5 keeps a margin and costs one inner step per
1 kHz tick for any ``tau`` above 24 ms with the default gains.
"""

AMPLITUDE_RATIO = 100.0
"""Fitting with amplitude scaling refuses a dimension that moves over more than this
many times its start-to-goal amplitude ``|a_m|`` (eq. 6): its weights would be that
much larger and any change of goal would amplify the shape as much."""

_AMPLITUDE_FLOOR = 1e-6  # m or rad: motion below this in a dimension is not motion


# --------------------------------------------------------------------------- checks


def _positive(owner: str, name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{owner}.{name}: expected a finite number > 0, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{owner}.{name}: expected a finite number > 0, got {value!r}")
    return v


def _vector(owner: str, name: str, value: object, n: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{owner}.{name}: expected a numeric array of shape ({n},)") from None
    if arr.shape != (n,):
        raise InputError(f"{owner}.{name}: expected shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{owner}.{name}: expected finite values, got {arr.tolist()}")
    arr.flags.writeable = False
    return arr


def _unit_quat(owner: str, name: str, value: object) -> np.ndarray:
    q = _vector(owner, name, value, 4)
    norm = float(np.sqrt(q @ q))
    if not abs(norm - 1.0) <= UNIT_TOL:
        raise InputError(
            f"{owner}.{name}: expected a unit quaternion (w, x, y, z) with |q| = 1 +- "
            f"{UNIT_TOL:g}, got |q| = {norm!r}; normalise it first (spatial.quat_normalize)"
        )
    return q


def _weights(owner: str, value: object) -> np.ndarray:
    try:
        w = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{owner}.weights: expected a numeric array of shape (3, N)") from None
    if w.ndim != 2 or w.shape[0] != 3 or w.shape[1] < 2:
        raise InputError(f"{owner}.weights: expected shape (3, N) with N >= 2, got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise InputError(f"{owner}.weights: expected finite values")
    w.flags.writeable = False
    return w


def _check_keys(owner: str, data: Mapping[str, Any], required: tuple[str, ...]) -> None:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{owner}.from_dict: expected a mapping, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    unknown = sorted(set(data) - set(required))
    if missing or unknown:
        raise ConfigError(
            f"{owner}.from_dict: expected keys {list(required)}; "
            f"missing {missing}, unknown {unknown}"
        )


def _check_speed(owner: str, speed: float) -> float:
    return _positive(owner, "speed", speed)


def _n_substeps(dt_s: float, tau_s: float, alpha_z: float) -> int:
    h_max = MAX_STEP_FACTOR * tau_s / alpha_z
    return 1 if dt_s <= h_max else math.ceil(dt_s / h_max)


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class DMPGains:
    """Gains of the transformation (eq. 6, 11) and canonical (eq. 7) systems.

    Defaults are those used with Ude et al. (2014)'s formulation, which seed 001
    builds on (it states no values): ``beta_z = alpha_z / 4`` makes eq. 5-6
    critically damped.
    """

    alpha_z: float = 48.0  # 1, eq. 6 and 11
    beta_z: float = 12.0  # 1, eq. 6 and 11; alpha_z / 4 for critical damping
    alpha_s: float = 2.0  # 1, eq. 7: the phase is exp(-alpha_s) at the demonstration's end

    def __post_init__(self) -> None:
        for name in ("alpha_z", "beta_z", "alpha_s"):
            object.__setattr__(self, name, _positive("DMPGains", name, getattr(self, name)))

    def to_dict(self) -> dict[str, float]:
        """The gains as plain floats."""
        return {"alpha_z": self.alpha_z, "beta_z": self.beta_z, "alpha_s": self.alpha_s}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMPGains:
        """Inverse of :meth:`to_dict`; raises ConfigError on missing or unknown keys."""
        _check_keys("DMPGains", data, ("alpha_z", "beta_z", "alpha_s"))
        return cls(**{k: data[k] for k in ("alpha_z", "beta_z", "alpha_s")})


@dataclass(frozen=True, eq=False)
class PositionDMP:
    """A fitted position DMP (seed 001 eq. 5-9): weights, demonstration start and goal, ``tau``.

    Attributes:
        weights: ``w_mi`` of eq. 8, shape ``(3, N)``.
        p_start: the demonstration's start ``p_0``, shape ``(3,)``, m.
        goal: the demonstration's goal ``g_p``, shape ``(3,)``, m.
        tau_s: the demonstration's duration, the ``tau`` of eq. 5-7 at speed 1, s.
        gains: :class:`DMPGains`.
        amplitude_scaling: ``A = diag(g_p - p_0)`` in eq. 6 (the paper) when true,
            the identity when false.
    """

    weights: np.ndarray  # (3, N)
    p_start: np.ndarray  # (3,) m
    goal: np.ndarray  # (3,) m
    tau_s: float  # s
    gains: DMPGains = field(default_factory=DMPGains)
    amplitude_scaling: bool = True

    def __post_init__(self) -> None:
        o = "PositionDMP"
        object.__setattr__(self, "weights", _weights(o, self.weights))
        object.__setattr__(self, "p_start", _vector(o, "p_start", self.p_start, 3))
        object.__setattr__(self, "goal", _vector(o, "goal", self.goal, 3))
        object.__setattr__(self, "tau_s", _positive(o, "tau_s", self.tau_s))
        if not isinstance(self.gains, DMPGains):
            raise ConfigError(f"{o}.gains: expected DMPGains, got {type(self.gains).__name__}")
        if not isinstance(self.amplitude_scaling, bool):
            raise ConfigError(f"{o}.amplitude_scaling: expected a bool")

    @property
    def n_basis(self) -> int:
        """Basis functions per dimension, ``N``."""
        return int(self.weights.shape[1])

    def amplitude(self, p_start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Diagonal of ``A`` (eq. 6) for a run from ``p_start`` to ``goal``, shape ``(3,)``."""
        return goal - p_start if self.amplitude_scaling else np.ones(3)

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and floats (JSON- and TOML-friendly; no pickle)."""
        return {
            "weights": self.weights.tolist(),
            "p_start": self.p_start.tolist(),
            "goal": self.goal.tolist(),
            "tau_s": self.tau_s,
            "gains": self.gains.to_dict(),
            "amplitude_scaling": self.amplitude_scaling,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PositionDMP:
        """Inverse of :meth:`to_dict`; raises ConfigError on missing or unknown keys."""
        keys = ("weights", "p_start", "goal", "tau_s", "gains", "amplitude_scaling")
        _check_keys("PositionDMP", data, keys)
        return cls(
            weights=data["weights"],
            p_start=data["p_start"],
            goal=data["goal"],
            tau_s=data["tau_s"],
            gains=DMPGains.from_dict(data["gains"]),
            amplitude_scaling=data["amplitude_scaling"],
        )


@dataclass(frozen=True, eq=False)
class QuaternionDMP:
    """A fitted unit-quaternion DMP (seed 001 eq. 10-11, after Ude et al. 2014).

    Attributes:
        weights: ``w_mi`` of eq. 8 for the three components of ``f^o``, shape ``(3, N)``.
        q_start: the demonstration's start ``q_0`` ``(w, x, y, z)``, unit, shape ``(4,)``.
        goal: the demonstration's goal ``g_o``, unit, shape ``(4,)``, on the
            start's side of the double cover (the demonstration made continuous).
        tau_s: the demonstration's duration, s.
        gains: :class:`DMPGains`.
        amplitude_scaling: ``A_o = diag(2 log(g_o * conj(q_0)))`` in eq. 11 (Ude
            et al.'s ``D_o``) when true, the identity when false.
    """

    weights: np.ndarray  # (3, N)
    q_start: np.ndarray  # (4,) unit (w, x, y, z)
    goal: np.ndarray  # (4,) unit (w, x, y, z)
    tau_s: float  # s
    gains: DMPGains = field(default_factory=DMPGains)
    amplitude_scaling: bool = True

    def __post_init__(self) -> None:
        o = "QuaternionDMP"
        object.__setattr__(self, "weights", _weights(o, self.weights))
        object.__setattr__(self, "q_start", _unit_quat(o, "q_start", self.q_start))
        object.__setattr__(self, "goal", _unit_quat(o, "goal", self.goal))
        object.__setattr__(self, "tau_s", _positive(o, "tau_s", self.tau_s))
        if not isinstance(self.gains, DMPGains):
            raise ConfigError(f"{o}.gains: expected DMPGains, got {type(self.gains).__name__}")
        if not isinstance(self.amplitude_scaling, bool):
            raise ConfigError(f"{o}.amplitude_scaling: expected a bool")

    @property
    def n_basis(self) -> int:
        """Basis functions per dimension, ``N``."""
        return int(self.weights.shape[1])

    def amplitude(self, q_start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Diagonal of ``A_o`` (eq. 11) for a run from ``q_start`` to ``goal``, ``(3,)``, rad."""
        if not self.amplitude_scaling:
            return np.ones(3)
        return 2.0 * quat_log(quat_mul(goal, quat_conj(q_start)))

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and floats (JSON- and TOML-friendly; no pickle)."""
        return {
            "weights": self.weights.tolist(),
            "q_start": self.q_start.tolist(),
            "goal": self.goal.tolist(),
            "tau_s": self.tau_s,
            "gains": self.gains.to_dict(),
            "amplitude_scaling": self.amplitude_scaling,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> QuaternionDMP:
        """Inverse of :meth:`to_dict`; raises ConfigError on missing or unknown keys."""
        keys = ("weights", "q_start", "goal", "tau_s", "gains", "amplitude_scaling")
        _check_keys("QuaternionDMP", data, keys)
        return cls(
            weights=data["weights"],
            q_start=data["q_start"],
            goal=data["goal"],
            tau_s=data["tau_s"],
            gains=DMPGains.from_dict(data["gains"]),
            amplitude_scaling=data["amplitude_scaling"],
        )


@dataclass(frozen=True, eq=False)
class CartesianDMPParams:
    """A position DMP and a quaternion DMP of the same demonstration: one end-effector pose.

    Poses are 7-vectors ``[x, y, z, qw, qx, qy, qz]`` (m; unit quaternion
    ``(w, x, y, z)``), the layout seed 001's policy uses for each arm's goal.
    """

    position: PositionDMP
    orientation: QuaternionDMP

    def __post_init__(self) -> None:
        if not isinstance(self.position, PositionDMP):
            raise ConfigError("CartesianDMPParams.position: expected a PositionDMP")
        if not isinstance(self.orientation, QuaternionDMP):
            raise ConfigError("CartesianDMPParams.orientation: expected a QuaternionDMP")
        if self.position.tau_s != self.orientation.tau_s:
            raise ConfigError(
                "CartesianDMPParams: position and orientation must share tau_s, got "
                f"{self.position.tau_s!r} and {self.orientation.tau_s!r}"
            )
        if self.position.gains != self.orientation.gains:
            raise ConfigError("CartesianDMPParams: position and orientation must share gains")
        if self.position.n_basis != self.orientation.n_basis:
            raise ConfigError("CartesianDMPParams: position and orientation must share N")

    @property
    def tau_s(self) -> float:
        """The demonstration's duration, s."""
        return self.position.tau_s

    @property
    def pose_start(self) -> np.ndarray:
        """The demonstration's start pose, shape ``(7,)``."""
        return np.concatenate([self.position.p_start, self.orientation.q_start])

    @property
    def goal(self) -> np.ndarray:
        """The demonstration's goal pose, shape ``(7,)``."""
        return np.concatenate([self.position.goal, self.orientation.goal])

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and floats (JSON- and TOML-friendly; no pickle)."""
        return {"position": self.position.to_dict(), "orientation": self.orientation.to_dict()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CartesianDMPParams:
        """Inverse of :meth:`to_dict`; raises ConfigError on missing or unknown keys."""
        _check_keys("CartesianDMPParams", data, ("position", "orientation"))
        return cls(
            position=PositionDMP.from_dict(data["position"]),
            orientation=QuaternionDMP.from_dict(data["orientation"]),
        )


# --------------------------------------------------------------------------- basis functions


def phase(t_s: object, tau_s: float, alpha_s: float) -> np.ndarray:
    """Phase ``s(t) = exp(-alpha_s t / tau)``, the solution of eq. 7 with ``s(0) = 1``.

    Args:
        t_s: time(s) since the start, s, any shape.
        tau_s: ``tau``, s.
        alpha_s: ``alpha_s`` of eq. 7.

    Returns:
        The phase, same shape as ``t_s``, in ``(0, 1]`` for ``t_s >= 0``.
    """
    return np.exp(-alpha_s * np.asarray(t_s, dtype=float) / tau_s)


def basis_centres(n_basis: int, alpha_s: float) -> np.ndarray:
    """Centres ``c_i`` of eq. 9, evenly spaced in time: ``exp(-alpha_s (i - 1) / (N - 1))``.

    Returns:
        Shape ``(N,)``, decreasing from 1 to ``exp(-alpha_s)``.
    """
    return np.exp(-alpha_s * np.linspace(0.0, 1.0, n_basis))


def basis_widths(centres: np.ndarray) -> np.ndarray:
    """Widths ``sigma_i`` of eq. 9: half the gap to the next centre (the last repeats).

    Neighbouring basis functions then cross at ``exp(-2)`` of their peak.

    Returns:
        Shape ``(N,)``.
    """
    gaps = np.abs(np.diff(centres))
    return 0.5 * np.append(gaps, gaps[-1])


def basis_activations(s: object, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """``psi_i(s)`` of eq. 9.

    Args:
        s: phase value(s), shape ``(...)``.
        centres: ``c_i``, shape ``(N,)``.
        widths: ``sigma_i``, shape ``(N,)``.

    Returns:
        Shape ``(..., N)``.
    """
    d = np.asarray(s, dtype=float)[..., None] - centres
    return np.exp(-(d * d) / (2.0 * widths * widths))


def forcing_term(weights: np.ndarray, s: object, alpha_s: float) -> np.ndarray:
    """``f(s)`` of eq. 8: the normalised weighted sum of the basis functions.

    The transformation systems multiply it by ``s`` and ``A`` (eq. 6, 11).

    Args:
        weights: ``w_mi``, shape ``(3, N)``.
        s: phase value(s), shape ``(...)``.
        alpha_s: ``alpha_s`` (it places the centres).

    Returns:
        Shape ``(..., 3)``.
    """
    c = basis_centres(weights.shape[1], alpha_s)
    psi = basis_activations(s, c, basis_widths(c))
    return (psi @ weights.T) / np.sum(psi, axis=-1, keepdims=True)


# --------------------------------------------------------------------------- fitting


def _check_times(owner: str, t_s: object, n_basis: int) -> np.ndarray:
    try:
        t = np.array(t_s, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{owner}: t_s expected a numeric array of shape (n,)") from None
    if t.ndim != 1:
        raise InputError(f"{owner}: t_s expected shape (n,), got shape {t.shape}")
    need = max(3, n_basis)
    if t.shape[0] < need:
        raise InputError(
            f"{owner}: expected at least {need} samples (3, and one per basis function), "
            f"got {t.shape[0]}"
        )
    if not np.all(np.isfinite(t)):
        raise InputError(f"{owner}: t_s expected finite values (found NaN or inf)")
    dt = np.diff(t)
    if not np.all(dt > 0.0):
        k = int(np.argmax(dt <= 0.0))
        raise InputError(
            f"{owner}: t_s must be strictly increasing, but t_s[{k + 1}] = {t[k + 1]!r} "
            f"<= t_s[{k}] = {t[k]!r}"
        )
    return t


def _check_samples(owner: str, name: str, value: object, n: int, dim: int) -> np.ndarray:
    try:
        y = np.array(value, dtype=float)
    except (TypeError, ValueError):
        msg = f"{owner}: {name} expected a numeric array of shape ({n}, {dim})"
        raise InputError(msg) from None
    if y.shape != (n, dim):
        raise InputError(
            f"{owner}: {name} expected shape ({n}, {dim}) (one row per time stamp), "
            f"got shape {y.shape}"
        )
    bad = ~np.all(np.isfinite(y), axis=1)
    if np.any(bad):
        raise InputError(
            f"{owner}: {name} expected finite values, row {int(np.argmax(bad))} has NaN or inf"
        )
    return y


def _check_fit_options(owner: str, n_basis: int, regularization: float, gains: DMPGains) -> None:
    if isinstance(n_basis, bool) or not isinstance(n_basis, int) or n_basis < 2:
        raise ConfigError(f"{owner}: n_basis expected an int >= 2, got {n_basis!r}")
    if (
        isinstance(regularization, bool)
        or not isinstance(regularization, int | float)
        or not (math.isfinite(regularization) and regularization >= 0.0)
    ):
        raise ConfigError(
            f"{owner}: regularization expected a finite number >= 0, got {regularization!r}"
        )
    if not isinstance(gains, DMPGains):
        raise ConfigError(f"{owner}: gains expected DMPGains, got {type(gains).__name__}")


def _check_amplitude(owner: str, target_path: np.ndarray, amplitude: np.ndarray, unit: str) -> None:
    """Refuse amplitude scaling where ``|a_m|`` is tiny next to the motion in that axis."""
    extent = np.ptp(target_path, axis=0)
    bad = (extent > _AMPLITUDE_FLOOR) & (extent > AMPLITUDE_RATIO * np.abs(amplitude))
    if np.any(bad):
        m = int(np.argmax(bad))
        raise InputError(
            f"{owner}: axis {'xyz'[m]} moves over {extent[m]:.3g} {unit} in the demonstration "
            f"but its start-to-goal amplitude is {amplitude[m]:.3g} {unit}; the amplitude "
            f"scaling A = diag(goal - start) of seed 001 eq. 6/11 would need weights "
            f"{extent[m] / max(abs(amplitude[m]), 1e-300):.3g} times larger and would amplify "
            "any change of goal as much. Pass amplitude_scaling=False for this demonstration."
        )


def _ridge(X: np.ndarray, y: np.ndarray, regularization: float) -> np.ndarray:
    """``argmin |X w - y|^2 + lam |w|^2`` with ``lam = regularization * mean(diag(X^T X))``."""
    xtx = X.T @ X
    lam = regularization * float(np.trace(xtx)) / xtx.shape[0]
    if lam == 0.0:
        return np.asarray(np.linalg.lstsq(X, y, rcond=None)[0])
    return np.asarray(np.linalg.solve(xtx + lam * np.eye(xtx.shape[0]), X.T @ y))


def _fit_weights(
    s: np.ndarray,
    target: np.ndarray,
    amplitude: np.ndarray,
    n_basis: int,
    alpha_s: float,
    regularization: float,
) -> np.ndarray:
    """Weights ``(3, N)`` with ``s a_m f_m(s) ~ target[:, m]`` (eq. 6/11, 8) by ridge regression."""
    c = basis_centres(n_basis, alpha_s)
    psi = basis_activations(s, c, basis_widths(c))
    base = (s / np.sum(psi, axis=1))[:, None] * psi  # (n, N): s psi_i / sum psi
    w = np.zeros((3, n_basis))
    for m in range(3):
        if amplitude[m] == 0.0:
            continue  # A_mm = 0: this axis has no forcing term, whatever its weights
        w[m] = _ridge(amplitude[m] * base, target[:, m], regularization)
    return w


def fit_position_dmp(
    t_s: object,
    p: object,
    *,
    n_basis: int = N_BASIS,
    gains: DMPGains | None = None,
    regularization: float = 1e-8,
    amplitude_scaling: bool = True,
) -> PositionDMP:
    """Fit a position DMP (seed 001 eq. 5-9) to one demonstration.

    ``tau`` is the demonstration's duration, ``p_0`` and ``g_p`` its first and
    last samples. Velocity and acceleration come from finite differences
    (:func:`numpy.gradient`, second order inside, any time grid); eq. 5-6 give
    the forcing target ``tau^2 p_ddot - alpha_z (beta_z (g - p) - tau p_dot)``
    per sample, fitted by ridge-regularised least squares.

    Args:
        t_s: time stamps, shape ``(n,)``, s, strictly increasing.
        p: positions, shape ``(n, 3)``, m.
        n_basis: ``N`` basis functions per dimension (seed 001: 10).
        gains: :class:`DMPGains` (default: 48, 12, 2).
        regularization: ridge factor, relative to the mean diagonal of
            ``X^T X`` (dimensionless, >= 0).
        amplitude_scaling: eq. 6's ``A = diag(g - p_0)`` (true) or the identity.

    Returns:
        The fitted :class:`PositionDMP`.

    Raises:
        InputError: too few samples (fewer than ``max(3, n_basis)``), times not
            strictly increasing, NaN or inf, wrong shapes, or an axis whose
            start-to-goal amplitude is tiny next to its motion (see
            :data:`AMPLITUDE_RATIO`) under amplitude scaling.
        ConfigError: bad ``n_basis``, ``regularization`` or ``gains``.
    """
    owner = "fit_position_dmp"
    gains = DMPGains() if gains is None else gains
    _check_fit_options(owner, n_basis, regularization, gains)
    t = _check_times(owner, t_s, n_basis)
    y = _check_samples(owner, "p", p, t.shape[0], 3)
    tau = float(t[-1] - t[0])
    v = np.gradient(y, t, axis=0)
    a = np.gradient(v, t, axis=0)
    p0, g = y[0], y[-1]
    amp = (g - p0) if amplitude_scaling else np.ones(3)
    if amplitude_scaling:
        _check_amplitude(owner, g - y, amp, "m")
    target = tau * tau * a - gains.alpha_z * (gains.beta_z * (g - y) - tau * v)
    s = phase(t - t[0], tau, gains.alpha_s)
    w = _fit_weights(s, target, amp, n_basis, gains.alpha_s, regularization)
    return PositionDMP(w, p0, g, tau, gains, amplitude_scaling)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions lie in the same hemisphere (``q_k . q_{k-1} >= 0``)."""
    dots = np.sum(q[1:] * q[:-1], axis=1)
    signs = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return q * signs[:, None]


def _angular_velocity(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """World-frame angular velocity of a sampled orientation path, ``(n, 3)`` rad/s.

    Inside: the second-order non-uniform central difference of
    :func:`numpy.gradient` on the rotation vectors of the neighbours relative to
    each sample; at the ends one-sided differences.
    """
    r_next = quat_error(q[2:], q[1:-1])  # q[k+1] = exp(r/2) * q[k]
    r_prev = quat_error(q[:-2], q[1:-1])
    hp = (t[2:] - t[1:-1])[:, None]
    hm = (t[1:-1] - t[:-2])[:, None]
    omega = np.empty((t.shape[0], 3))
    omega[1:-1] = (hm * hm * r_next - hp * hp * r_prev) / (hp * hm * (hp + hm))
    omega[0] = quat_error(q[1], q[0]) / (t[1] - t[0])
    omega[-1] = quat_error(q[-1], q[-2]) / (t[-1] - t[-2])
    return omega


def fit_quaternion_dmp(
    t_s: object,
    q: object,
    *,
    n_basis: int = N_BASIS,
    gains: DMPGains | None = None,
    regularization: float = 1e-8,
    amplitude_scaling: bool = True,
) -> QuaternionDMP:
    """Fit a unit-quaternion DMP (seed 001 eq. 10-11, Ude et al. 2014) to one demonstration.

    The samples are made sign-continuous; ``q_0`` and ``g_o`` are the first and
    last; the angular velocity ``omega`` (world frame) and its derivative come
    from finite differences, and eq. 10-11 with ``eta = tau omega`` give the
    target ``tau^2 omega_dot - alpha_z (beta_z 2 log(g_o * conj(q)) - tau omega)``.

    Args:
        t_s: time stamps, shape ``(n,)``, s, strictly increasing.
        q: unit quaternions ``(w, x, y, z)``, shape ``(n, 4)``.
        n_basis: ``N`` basis functions per dimension (seed 001: 10).
        gains: :class:`DMPGains` (default: 48, 12, 2).
        regularization: ridge factor, relative (see :func:`fit_position_dmp`).
        amplitude_scaling: ``A_o = diag(2 log(g_o * conj(q_0)))`` (true) or the identity.

    Returns:
        The fitted :class:`QuaternionDMP`.

    Raises:
        InputError: a quaternion that is not unit within ``spatial.UNIT_TOL``,
            too few samples, times not strictly increasing, NaN, wrong shapes,
            or a tiny amplitude next to the motion under amplitude scaling.
        ConfigError: bad ``n_basis``, ``regularization`` or ``gains``.
    """
    owner = "fit_quaternion_dmp"
    gains = DMPGains() if gains is None else gains
    _check_fit_options(owner, n_basis, regularization, gains)
    t = _check_times(owner, t_s, n_basis)
    y = _check_samples(owner, "q", q, t.shape[0], 4)
    norm = np.sqrt(np.sum(y * y, axis=1))
    off = np.abs(norm - 1.0) > UNIT_TOL
    if np.any(off):
        k = int(np.argmax(off))
        raise InputError(
            f"{owner}: q[{k}] = {y[k].tolist()} has |q| = {norm[k]!r}; expected unit "
            f"quaternions (w, x, y, z) with |q| = 1 +- {UNIT_TOL:g} (spatial.quat_normalize)"
        )
    y = _continuous(y)
    tau = float(t[-1] - t[0])
    omega = _angular_velocity(t, y)
    omega_dot = np.gradient(omega, t, axis=0)
    q0, g = y[0], y[-1]
    e = 2.0 * quat_log(quat_mul(g, quat_conj(y)))  # eq. 11's goal term, (n, 3)
    amp = e[0] if amplitude_scaling else np.ones(3)
    if amplitude_scaling:
        _check_amplitude(owner, e, amp, "rad")
    target = tau * tau * omega_dot - gains.alpha_z * (gains.beta_z * e - tau * omega)
    s = phase(t - t[0], tau, gains.alpha_s)
    w = _fit_weights(s, target, amp, n_basis, gains.alpha_s, regularization)
    return QuaternionDMP(w, q0, g, tau, gains, amplitude_scaling)


def fit_cartesian_dmp(
    t_s: object,
    poses: object,
    *,
    n_basis: int = N_BASIS,
    gains: DMPGains | None = None,
    regularization: float = 1e-8,
    amplitude_scaling: bool = True,
) -> CartesianDMPParams:
    """Fit both primitives of seed 001 (eq. 5-11) to one pose demonstration.

    Args:
        t_s: time stamps, shape ``(n,)``, s, strictly increasing.
        poses: ``[x, y, z, qw, qx, qy, qz]`` per sample, shape ``(n, 7)`` (m; unit quaternion).
        n_basis, gains, regularization, amplitude_scaling: as in :func:`fit_position_dmp`.

    Returns:
        :class:`CartesianDMPParams`.

    Raises:
        InputError, ConfigError: as :func:`fit_position_dmp` and :func:`fit_quaternion_dmp`.
    """
    _check_fit_options("fit_cartesian_dmp", n_basis, regularization, gains or DMPGains())
    t = _check_times("fit_cartesian_dmp", t_s, n_basis)
    x = _check_samples("fit_cartesian_dmp", "poses", poses, t.shape[0], 7)
    opts: dict[str, Any] = {
        "n_basis": n_basis,
        "gains": gains,
        "regularization": regularization,
        "amplitude_scaling": amplitude_scaling,
    }
    return CartesianDMPParams(
        fit_position_dmp(t, x[:, :3], **opts), fit_quaternion_dmp(t, x[:, 3:], **opts)
    )


# --------------------------------------------------------------------------- stepping


@dataclass(frozen=True, eq=False)
class PositionDMPState:
    """State of one run of a position DMP, with the run's start, goal and ``tau``.

    Attributes:
        p: position, shape ``(3,)``, m.
        z: ``tau p_dot`` (eq. 5), shape ``(3,)``, m.
        s: phase (eq. 7).
        t_s: time since the start of the run, s.
        goal: ``g_p``, shape ``(3,)``, m; may change between steps.
        p_start: the run's start ``p_0`` (it sets ``A``), shape ``(3,)``, m.
        tau_s: ``tau = T_demo / s_f``, s.
    """

    p: np.ndarray
    z: np.ndarray
    s: float
    t_s: float
    goal: np.ndarray
    p_start: np.ndarray
    tau_s: float

    @property
    def velocity(self) -> np.ndarray:
        """``p_dot = z / tau``, shape ``(3,)``, m/s."""
        return self.z / self.tau_s


@dataclass(frozen=True, eq=False)
class QuaternionDMPState:
    """State of one run of a quaternion DMP, with the run's start, goal and ``tau``.

    Attributes:
        q: orientation ``(w, x, y, z)``, unit, shape ``(4,)``.
        eta: ``tau omega`` (eq. 10), world frame, shape ``(3,)``, rad.
        s: phase (eq. 7).
        t_s: time since the start of the run, s.
        goal: ``g_o``, unit, shape ``(4,)``; may change between steps.
        q_start: the run's start ``q_0`` (it sets ``A_o``), shape ``(4,)``.
        tau_s: ``tau = T_demo / s_f``, s.
    """

    q: np.ndarray
    eta: np.ndarray
    s: float
    t_s: float
    goal: np.ndarray
    q_start: np.ndarray
    tau_s: float

    @property
    def angular_velocity(self) -> np.ndarray:
        """``omega = eta / tau`` in the world frame, shape ``(3,)``, rad/s."""
        return self.eta / self.tau_s


def start_position_dmp(
    dmp: PositionDMP,
    p: object | None = None,
    *,
    goal: object | None = None,
    speed: float = 1.0,
) -> PositionDMPState:
    """The state at the start of a run: at rest at ``p``, phase 1.

    Args:
        dmp: the fitted primitive.
        p: start position, shape ``(3,)``, m (default the demonstration's start).
        goal: goal, shape ``(3,)``, m (default the demonstration's).
        speed: ``s_f``: the run is ``s_f`` times faster than the demonstration.
    """
    o = "start_position_dmp"
    p0 = dmp.p_start if p is None else _vector(o, "p", p, 3)
    g = dmp.goal if goal is None else _vector(o, "goal", goal, 3)
    tau = dmp.tau_s / _check_speed(o, speed)
    return PositionDMPState(p0.copy(), np.zeros(3), 1.0, 0.0, g, p0, tau)


def start_quaternion_dmp(
    dmp: QuaternionDMP,
    q: object | None = None,
    *,
    goal: object | None = None,
    speed: float = 1.0,
) -> QuaternionDMPState:
    """The state at the start of a run: at rest at ``q``, phase 1.

    Args:
        dmp: the fitted primitive.
        q: start orientation, unit ``(w, x, y, z)`` (default the demonstration's start).
        goal: goal orientation, unit (default the demonstration's); flipped to
            ``dmp.goal``'s hemisphere so it is reached the way the demonstration went.
        speed: ``s_f``.
    """
    o = "start_quaternion_dmp"
    q0 = dmp.q_start if q is None else _unit_quat(o, "q", q)
    g = dmp.goal if goal is None else _unit_quat(o, "goal", goal)
    if float(g @ dmp.goal) < 0.0:
        g = -g
    tau = dmp.tau_s / _check_speed(o, speed)
    return QuaternionDMPState(q0.copy(), np.zeros(3), 1.0, 0.0, g, q0, tau)


def step_position_dmp(dmp: PositionDMP, state: PositionDMPState, dt_s: float) -> PositionDMPState:
    """Advance a position DMP by ``dt_s`` (eq. 5-9): the numpy reference of the step.

    Semi-implicit Euler in inner steps of at most ``MAX_STEP_FACTOR tau / alpha_z``:
    ``z += h/tau (alpha_z (beta_z (g - p) - z) + s A f(s))``, then
    ``p += h/tau z``, then ``s *= exp(-alpha_s h / tau)``.

    Args:
        dmp: the fitted primitive.
        state: the current state (:func:`start_position_dmp`).
        dt_s: step, s, > 0 (any size; large steps are split).

    Returns:
        The new state (the goal, start and ``tau`` carried over).
    """
    dt = require_time_step("step_position_dmp", dt_s)
    gn = dmp.gains
    tau = state.tau_s
    n = _n_substeps(dt, tau, gn.alpha_z)
    h = dt / n
    k = h / tau
    decay = math.exp(-gn.alpha_s * h / tau)
    amp = dmp.amplitude(state.p_start, state.goal)
    p, z, s = state.p.copy(), state.z.copy(), state.s
    for _ in range(n):
        f = s * amp * forcing_term(dmp.weights, s, gn.alpha_s)
        z = z + k * (gn.alpha_z * (gn.beta_z * (state.goal - p) - z) + f)
        p = p + k * z
        s = s * decay
    return replace(state, p=p, z=z, s=s, t_s=state.t_s + dt)


def step_quaternion_dmp(
    dmp: QuaternionDMP, state: QuaternionDMPState, dt_s: float
) -> QuaternionDMPState:
    """Advance a quaternion DMP by ``dt_s`` (eq. 10-11): the numpy reference of the step.

    Inner steps as :func:`step_position_dmp`:
    ``eta += h/tau (alpha_z (beta_z 2 log(g * conj(q)) - eta) + s A_o f(s))``, then
    ``q = exp(h/(2 tau) eta) * q`` (:func:`~handoverkit.spatial.integrate_quat`,
    exact for the step's ``eta``, unit norm), then the phase.

    Args:
        dmp: the fitted primitive.
        state: the current state (:func:`start_quaternion_dmp`).
        dt_s: step, s, > 0.

    Returns:
        The new state.
    """
    dt = require_time_step("step_quaternion_dmp", dt_s)
    gn = dmp.gains
    tau = state.tau_s
    n = _n_substeps(dt, tau, gn.alpha_z)
    h = dt / n
    k = h / tau
    decay = math.exp(-gn.alpha_s * h / tau)
    amp = dmp.amplitude(state.q_start, state.goal)
    g = state.goal
    q, eta, s = state.q.copy(), state.eta.copy(), state.s
    for _ in range(n):
        e = 2.0 * quat_log(quat_mul(g, quat_conj(q)))
        f = s * amp * forcing_term(dmp.weights, s, gn.alpha_s)
        eta = eta + k * (gn.alpha_z * (gn.beta_z * e - eta) + f)
        q = integrate_quat(q, eta / tau, h)
        s = s * decay
    return replace(state, q=q, eta=eta, s=s, t_s=state.t_s + dt)


def _n_steps(owner: str, dt_s: float, duration_s: float) -> int:
    dt = require_time_step(owner, dt_s)
    duration = _positive(owner, "duration_s", duration_s)
    return max(1, round(duration / dt))


def _rollout(
    owner: str,
    state: Any,
    step: Any,
    sample: Any,
    dt_s: float,
    duration_s: float | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Step ``state`` for ``duration_s`` (default its ``tau``); the samples, start included."""
    n = _n_steps(owner, dt_s, state.tau_s if duration_s is None else duration_s)
    first = np.asarray(sample(state), dtype=float)
    out = np.empty((n + 1, first.size))
    out[0] = first
    for i in range(n):
        state = step(state)
        out[i + 1] = sample(state)
    return np.arange(n + 1) * float(dt_s), out


def rollout_position_dmp(
    dmp: PositionDMP,
    dt_s: float,
    duration_s: float | None = None,
    *,
    p_start: object | None = None,
    goal: object | None = None,
    speed: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Run a position DMP open loop from rest.

    Args:
        dmp: the fitted primitive.
        dt_s: step, s.
        duration_s: how long, s (default ``tau = T_demo / speed``).
        p_start, goal, speed: as :func:`start_position_dmp`.

    Returns:
        ``(t_s, p)``: shapes ``(m + 1,)`` and ``(m + 1, 3)``, the start included.
    """
    state = start_position_dmp(dmp, p_start, goal=goal, speed=speed)
    return _rollout("rollout_position_dmp", state, lambda x: step_position_dmp(dmp, x, dt_s),
                    lambda x: x.p, dt_s, duration_s)  # fmt: skip


def rollout_quaternion_dmp(
    dmp: QuaternionDMP,
    dt_s: float,
    duration_s: float | None = None,
    *,
    q_start: object | None = None,
    goal: object | None = None,
    speed: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Run a quaternion DMP open loop from rest.

    Args:
        dmp: the fitted primitive.
        dt_s: step, s.
        duration_s: how long, s (default ``tau = T_demo / speed``).
        q_start, goal, speed: as :func:`start_quaternion_dmp`.

    Returns:
        ``(t_s, q)``: shapes ``(m + 1,)`` and ``(m + 1, 4)``, the start included.
    """
    state = start_quaternion_dmp(dmp, q_start, goal=goal, speed=speed)
    return _rollout("rollout_quaternion_dmp", state, lambda x: step_quaternion_dmp(dmp, x, dt_s),
                    lambda x: x.q, dt_s, duration_s)  # fmt: skip


def rollout_cartesian_dmp(
    params: CartesianDMPParams,
    dt_s: float,
    duration_s: float | None = None,
    *,
    pose_start: object | None = None,
    goal: object | None = None,
    speed: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Run a Cartesian DMP open loop from rest with :class:`CartesianDMP`.

    Args:
        params: the fitted primitives.
        dt_s: step, s.
        duration_s: how long, s (default ``tau = T_demo / speed``).
        pose_start: start pose, shape ``(7,)`` (default the demonstration's).
        goal: goal pose, shape ``(7,)`` (default the demonstration's).
        speed: ``s_f``.

    Returns:
        ``(t_s, poses)``: shapes ``(m + 1,)`` and ``(m + 1, 7)``, the start included.
    """
    dmp = CartesianDMP(params, speed=speed)
    dmp.reset(pose_start)
    if goal is not None:
        dmp.set_goal(goal)
    n = _n_steps("rollout_cartesian_dmp", dt_s, dmp.tau_s if duration_s is None else duration_s)
    out = np.empty((n + 1, 7))
    out[0] = dmp.pose
    for i in range(n):
        out[i + 1] = dmp.step(dt_s)
    return np.arange(n + 1) * float(dt_s), out


# --------------------------------------------------------------------------- the stepper


def _pose(owner: str, name: str, value: object) -> tuple[np.ndarray, np.ndarray]:
    x = _vector(owner, name, value, 7)
    return x[:3], _unit_quat(owner, f"{name}[3:]", x[3:])


class CartesianDMP:
    """One run of a Cartesian DMP (seed 001 eq. 5-11) for a 1 kHz loop.

    Holds the pose, velocity, phase and goal; :meth:`step` advances them with
    the arithmetic of :func:`step_position_dmp` and :func:`step_quaternion_dmp`.
    The state (``p``, ``z``, ``q``, ``eta``, ``s``, ``t``), the parameters and
    the last pose and twist are packed vectors (:data:`_dmp_kernel.LAYOUT
    <handoverkit.motion._dmp_kernel.LAYOUT>`) that both paths read and write:
    the numba kernel :func:`~handoverkit.motion._dmp_kernel.dmp_step` (about
    1 us a step) or the reference, the same arithmetic on Python floats
    (about 10-20 us); they agree to round-off (tested).

    Args:
        params: the fitted primitives (:func:`fit_cartesian_dmp`).
        speed: ``s_f``: the run is ``s_f`` times faster than the demonstration,
            ``tau = T_demo / s_f`` (seed 001's speed factor).
        compiled: step with the numba kernel (``None``:
            :data:`handoverkit.jit.ENABLED`); ``False`` runs the float reference.

    Example::

        dmp = CartesianDMP(fit_cartesian_dmp(t, poses), speed=2.0)
        dmp.reset()                      # at the demonstration's start, at rest
        for _ in range(1000):
            pose = dmp.step(0.001)       # [x y z qw qx qy qz]
    """

    def __init__(
        self, params: CartesianDMPParams, speed: float = 1.0, *, compiled: bool | None = None
    ) -> None:
        if not isinstance(params, CartesianDMPParams):
            raise ConfigError(
                f"CartesianDMP.params: expected CartesianDMPParams, got {type(params).__name__}"
            )
        self.params = params
        self.speed = _check_speed("CartesianDMP", speed)
        self.tau_s = params.tau_s / self.speed
        self.compiled = jit.use_compiled(compiled)
        if self.compiled:
            _kernel.ready()
        gn = params.position.gains
        self._az, self._bz, self._as = gn.alpha_z, gn.beta_z, gn.alpha_s
        n = params.position.n_basis
        c = basis_centres(n, gn.alpha_s)
        sig = basis_widths(c)
        inv_two_var = 1.0 / (2.0 * sig * sig)
        # the reference's copies of the parameters, as Python floats
        self._basis = tuple(zip(c.tolist(), inv_two_var.tolist(), strict=True))
        self._wp = tuple(tuple(row) for row in params.position.weights.tolist())
        self._wo = tuple(tuple(row) for row in params.orientation.weights.tolist())
        # the packed vectors of both paths (_dmp_kernel.LAYOUT), and views of their fields
        lay = _kernel.LAYOUT
        self._at = lay.offsets(n=n)
        self._state = np.zeros(lay.size("state", n=n))
        self._vec = np.zeros(lay.size("params", n=n))
        self._out = np.zeros(lay.size("out", n=n))
        self._sv = lay.views("state", self._state, self._at, n=n)
        self._pv = lay.views("params", self._vec, self._at, n=n)
        ov = lay.views("out", self._out, self._at, n=n)
        self._pose_out, self._twist_out = ov["pose"], ov["twist"]
        self._s_at = int(self._at[lay.index("s")])
        self._t_at = int(self._at[lay.index("t")])
        pv = self._pv
        pv["w_p"][...] = params.position.weights
        pv["w_o"][...] = params.orientation.weights
        pv["centres"][:] = c
        pv["inv_two_var"][:] = inv_two_var
        for name, value in (
            ("alpha_z", self._az), ("beta_z", self._bz), ("alpha_s", self._as),
            ("tau", self.tau_s), ("h_max", MAX_STEP_FACTOR * self.tau_s / self._az),
        ):  # fmt: skip
            pv[name][...] = value
        self.reset()

    # ----------------------------------------------------------------- state

    def reset(self, pose: object | None = None, twist: object | None = None) -> None:
        """Start a run at ``pose`` (default the demonstration's start), phase 1.

        The goal goes back to the demonstration's. ``twist`` ``[v; omega]``
        (m/s, rad/s, world frame, shape ``(6,)``) sets the initial velocity
        (default rest).
        """
        if pose is None:
            p, q = self.params.position.p_start, self.params.orientation.q_start
        else:
            p, q = _pose("CartesianDMP.reset", "pose", pose)
        sv = self._sv
        if twist is None:
            sv["z"][:] = 0.0
            sv["eta"][:] = 0.0
        else:
            tw = _vector("CartesianDMP.reset", "twist", twist, 6) * self.tau_s
            sv["z"][:] = tw[:3]
            sv["eta"][:] = tw[3:]
        sv["p"][:] = p
        sv["q"][:] = q
        sv["s"][...] = 1.0
        sv["t"][...] = 0.0
        self._write_out()
        self._p0 = p.copy()
        self._q0 = q.copy()
        self._goal_q = self.params.orientation.goal
        self._apply_goal(self.params.position.goal, self.params.orientation.goal)

    def set_goal(self, pose: object) -> None:
        """Change the goal; it acts from the next :meth:`step` (the pose does not jump).

        Args:
            pose: ``[x, y, z, qw, qx, qy, qz]``, shape ``(7,)``; the quaternion is
                flipped to the current goal's hemisphere (``g`` and ``-g`` are the
                same orientation; eq. 11's log would otherwise add a full turn).
        """
        g_p, g_q = _pose("CartesianDMP.set_goal", "pose", pose)
        if float(g_q @ self._goal_q) < 0.0:
            g_q = -g_q
        self._apply_goal(g_p, g_q)

    def _apply_goal(self, g_p: np.ndarray, g_q: np.ndarray) -> None:
        """The goal and the amplitudes of eq. 6 and 11, in the packed parameters and as floats."""
        self._goal_q = g_q
        a_p = self.params.position.amplitude(self._p0, g_p)
        a_o = self.params.orientation.amplitude(self._q0, g_q)
        pv = self._pv
        pv["goal_p"][:] = g_p
        pv["goal_q"][:] = g_q
        pv["amp_p"][:] = a_p
        pv["amp_o"][:] = a_o
        self._gp: list[float] = g_p.tolist()
        self._gq: list[float] = g_q.tolist()
        self._ap: list[float] = a_p.tolist()
        self._ao: list[float] = a_o.tolist()

    def _write_out(self) -> None:
        """The output vector's pose ``[p; q]`` and twist ``[z; eta] / tau`` from the state."""
        sv = self._sv
        self._pose_out[:3] = sv["p"]
        self._pose_out[3:] = sv["q"]
        self._twist_out[:3] = sv["z"] / self.tau_s
        self._twist_out[3:] = sv["eta"] / self.tau_s

    @property
    def pose(self) -> np.ndarray:
        """``[x, y, z, qw, qx, qy, qz]``, shape ``(7,)`` (a new array)."""
        return self._pose_out.copy()

    @property
    def twist(self) -> np.ndarray:
        """``[v; omega]``: linear (m/s) and angular (rad/s) velocity, world frame, ``(6,)``."""
        return self._twist_out.copy()

    @property
    def goal(self) -> np.ndarray:
        """The current goal pose, shape ``(7,)``."""
        return np.array(self._gp + self._gq)

    @property
    def phase(self) -> float:
        """``s`` of eq. 7: 1 at the start, ``exp(-alpha_s)`` at ``t = tau``."""
        return float(self._state[self._s_at])

    @property
    def time_s(self) -> float:
        """Time since :meth:`reset`, s."""
        return float(self._state[self._t_at])

    def position_state(self) -> PositionDMPState:
        """The position part as a :class:`PositionDMPState` (for the reference functions)."""
        sv = self._sv
        return PositionDMPState(
            sv["p"].copy(),
            sv["z"].copy(),
            self.phase,
            self.time_s,
            np.array(self._gp),
            self._p0,
            self.tau_s,
        )

    def orientation_state(self) -> QuaternionDMPState:
        """The orientation part as a :class:`QuaternionDMPState`."""
        sv = self._sv
        return QuaternionDMPState(
            sv["q"].copy(),
            sv["eta"].copy(),
            self.phase,
            self.time_s,
            np.array(self._gq),
            self._q0,
            self.tau_s,
        )

    # ----------------------------------------------------------------- stepping

    def step(self, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` (s, > 0, any size) and return the new pose, shape ``(7,)``."""
        if not (type(dt_s) is float and 0.0 < dt_s < math.inf):
            dt_s = require_time_step("CartesianDMP.step", dt_s)  # an int, numpy scalar, or an error
        if self.compiled:
            _kernel.dmp_step(self._state, self._vec, self._at, dt_s, self._out)
        else:
            self._step_reference(dt_s)
        return self._pose_out.copy()

    def step_into(self, dt_s: float, out: np.ndarray) -> None:
        """:meth:`step`, writing the new pose and twist ``[pose (7); twist (6)]`` into ``out``.

        For a loop that hands the numbers on without building arrays of its own.

        Args:
            dt_s: step, s, > 0.
            out: an array of shape ``(13,)``, written (the kernel writes a
                C-contiguous float64 one itself; the reference writes any other).

        Raises:
            InputError: a bad ``dt_s`` or ``out``.
        """
        if not (type(dt_s) is float and 0.0 < dt_s < math.inf):
            dt_s = require_time_step("CartesianDMP.step_into", dt_s)
        if not (type(out) is np.ndarray and out.shape == (13,)):
            raise InputError("CartesianDMP.step_into: out expected an array of shape (13,)")
        if self.compiled:
            try:  # out's own vector: the pose and twist at offsets 0 and 7, as in self._out
                _kernel.dmp_step(self._state, self._vec, self._at, dt_s, out)
                return
            except TypeError:  # not a vector the kernel was compiled for (strided, float32...)
                pass
        self.step(dt_s)
        out[:7] = self._pose_out
        out[7:] = self._twist_out

    def pose_twist_into(self, out: np.ndarray) -> None:
        """Write the current ``[pose (7); twist (6)]`` into ``out`` ``(13,)``, without a step."""
        out[:7] = self._pose_out
        out[7:] = self._twist_out

    def _step_reference(self, dt_s: float) -> None:
        """The step on Python floats: the kernel's reference (reads and writes the packed state)."""
        tau = self.tau_s
        az, bz = self._az, self._bz
        h_max = MAX_STEP_FACTOR * tau / az
        n = 1 if dt_s <= h_max else math.ceil(dt_s / h_max)
        h = dt_s / n
        k = h / tau
        decay = math.exp(-self._as * h / tau)
        # the packed state, in _dmp_kernel.LAYOUT's order
        px, py, pz, zx, zy, zz_, qw, qx, qy, qz, ex_, ey_, ez_, s, t = self._state.tolist()
        p, z, q, eta = [px, py, pz], [zx, zy, zz_], [qw, qx, qy, qz], [ex_, ey_, ez_]
        gx, gy, gz = self._gp
        apx, apy, apz = self._ap
        aox, aoy, aoz = self._ao
        gqw, gqx, gqy, gqz = self._gq
        wp0, wp1, wp2 = self._wp
        wo0, wo1, wo2 = self._wo
        basis = self._basis
        exp = math.exp
        dot = _dot
        for _ in range(n):
            # eq. 9 and 8: psi_i(s), then s / sum(psi) * sum(psi_i w_mi)
            psi = [exp(-hh * (s - c) * (s - c)) for c, hh in basis]
            sn = s / sum(psi)
            # eq. 6 and 5, semi-implicit Euler
            z0 = z[0] + k * (az * (bz * (gx - p[0]) - z[0]) + apx * sn * dot(psi, wp0))
            z1 = z[1] + k * (az * (bz * (gy - p[1]) - z[1]) + apy * sn * dot(psi, wp1))
            z2 = z[2] + k * (az * (bz * (gz - p[2]) - z[2]) + apz * sn * dot(psi, wp2))
            z = [z0, z1, z2]
            p = [p[0] + k * z0, p[1] + k * z1, p[2] + k * z2]
            # eq. 11: e = 2 log(g * conj(q)) (quat_log: half-angle, no short-way flip)
            qw, qx, qy, qz = q
            ew = gqw * qw + gqx * qx + gqy * qy + gqz * qz
            ex = -gqw * qx + gqx * qw - gqy * qz + gqz * qy
            ey = -gqw * qy + gqx * qz + gqy * qw - gqz * qx
            ez = -gqw * qz - gqx * qy + gqy * qx + gqz * qw
            f = _two_log_factor(ex, ey, ez, ew)
            if f != f:  # g * conj(q) = (-1, 0, 0, 0): quat_log's (pi, 0, 0)
                ex, ey, ez, f = 1.0, 0.0, 0.0, 2.0 * math.pi
            e0 = eta[0] + k * (az * (bz * f * ex - eta[0]) + aox * sn * dot(psi, wo0))
            e1 = eta[1] + k * (az * (bz * f * ey - eta[1]) + aoy * sn * dot(psi, wo1))
            e2 = eta[2] + k * (az * (bz * f * ez - eta[2]) + aoz * sn * dot(psi, wo2))
            eta = [e0, e1, e2]
            # eq. 10: q = exp(h / (2 tau) eta) * q, as spatial.integrate_quat
            hh2 = 0.5 * h
            vx, vy, vz = hh2 * (e0 / tau), hh2 * (e1 / tau), hh2 * (e2 / tau)
            nv = math.sqrt(vx * vx + vy * vy + vz * vz)
            sv = math.sin(nv) / nv if nv >= SMALL_ANGLE else 1.0 - nv * nv / 6.0
            w1, x1, y1, z1 = math.cos(nv), sv * vx, sv * vy, sv * vz
            w = w1 * qw - x1 * qx - y1 * qy - z1 * qz
            x = w1 * qx + x1 * qw + y1 * qz - z1 * qy
            y = w1 * qy - x1 * qz + y1 * qw + z1 * qx
            zz = w1 * qz + x1 * qy - y1 * qx + z1 * qw
            inv = 1.0 / math.sqrt(w * w + x * x + y * y + zz * zz)
            q = [w * inv, x * inv, y * inv, zz * inv]
            s = s * decay
        self._state[:] = p + z + q + eta + [s, t + dt_s]  # in _dmp_kernel.LAYOUT's order
        self._pose_out[:] = p + q
        self._twist_out[:] = [v / tau for v in z + eta]


def _dot(a: list[float], b: tuple[float, ...]) -> float:
    return sum(map(operator.mul, a, b))


def _two_log_factor(x: float, y: float, z: float, w: float) -> float:
    """``2 atan2(|u|, w) / |u|``: ``2 quat_log(q) = factor * u`` (NaN for ``(-1, 0, 0, 0)``)."""
    n = math.sqrt(x * x + y * y + z * z)
    if n >= SMALL_ANGLE:
        return 2.0 * math.atan2(n, w) / n
    if w > 0.0:
        return 2.0 / w
    if n > 0.0:
        return 2.0 * math.atan2(n, w) / n
    return math.nan
