"""The Cartesian impedance law of a torque-controlled arm, and the controller that runs it.

One law turns a Cartesian command into joint torques ``tau`` (shape ``(n,)``,
N m): :func:`cartesian_impedance_torque`, a pure function of arrays and the
numpy reference. :class:`ImpedanceController` is the small stateful object
that runs it once per 1 kHz tick from a :class:`~handoverkit.party.Command`
(holding the posture target and the last torque between ticks); its compiled
path is the law's twin in :mod:`handoverkit.control._impedance_kernel`.

**Cartesian impedance** (seed 001 section 2.1, eq. 2-4, after Albu-Schaeffer
et al. 2003)::

    tau = J^T (K x~ + D (xdot_d - xdot) + w_ff) + b(q, qdot) + N^T tau_0

* ``x~ = [p_d - p; quat_error(q_d, q)]``: eq. 3, with the orientation part the
  rotation vector of ``q_d * conj(q)`` (the quaternion log, short way), in the
  world frame, so ``K_rot`` is a torsional spring about the world-frame axis
  of the error.
* ``xdot_d - xdot``: the rate of eq. 3, ``xdot = J qdot`` (eq. 4 as printed,
  ``J qdot``, is the rate of ``x``; it equals ``-d x~/dt`` only for a set point).
* ``b(q, qdot) = C(q, qdot) qdot + g(q)``: gravity and Coriolis compensation in
  joint space, MuJoCo's ``qfrc_bias`` (on a Franka, ``model.coriolis()`` plus
  the robot's own gravity compensation). Eq. 2 writes ``g(q)`` inside the
  bracket; it is a joint torque, so it is added outside ``J^T``.
* ``N^T tau_0``: a null-space posture task for redundant arms,
  ``tau_0 = k_null (q_null - q) - d_null qdot`` projected by the dynamically
  consistent projector of Khatib (1987),
  ``N^T = I - J^T Jbar^T``, ``Jbar = M^-1 J^T Lambda``,
  ``Lambda = (J M^-1 J^T)^-1`` (:func:`task_inertia`). Without a mass matrix
  the static projector ``I - J^T (J J^T)^-1 J`` of the Franka example
  controller (``I - J^T pinv(J^T)``) is used instead. Either way the posture
  torque exerts no wrench at the end effector; the dynamically consistent one
  also causes no end-effector *acceleration* (``J M^-1 N^T = 0``).

How eq. 2 reduces to this law: "without inertial shaping" means the desired
Cartesian inertia is the robot's own ``Lambda(q)``, so the closed loop needs no
force measurement and the inertial terms ``M_C xddot~ + C_C xdot~`` of eq. 2
are the robot's own dynamics, which ``b(q, qdot)`` already compensates in
joint space. What remains of them is the feed-forward ``Lambda xddot_d + mu
xdot_d`` of the desired trajectory; it is small for the slow handover motions
of the seeds and is left to ``w_ff`` (a caller may pass
``task_inertia(J, M) @ xddot_d`` there). Variable impedance (eq. 2 with
``K_C(t)``, ``D_C(t)``) is this law with new ``K``, ``D`` every tick.

**Velocity-tracking impedance** (seed 000 section V-B)::

    tau = J^T (K_d (xdot_d - xdot) + alpha g) + b(q, qdot) + N^T tau_0

is the same law with its own gains: zero stiffness, ``D = K_d`` damping on
the velocity error and ``w_ff = alpha g``, the share ``alpha`` of the
object's *support* wrench ``[0, 0, m g, 0, 0, 0]`` (pointing up: the force
the hand must exert to carry the object; :func:`weight_support_wrench`) that
the robot carries. The seed's ``tau_ext`` is read as the compensation torques
of the robot's low level, ``b(q, qdot)`` here. :func:`velocity_tracking_torque`
calls :func:`cartesian_impedance_torque` with those gains; a command with zero
stiffness does the same in the controller.

**Default damping, and why.** ``D = None`` means critically damped per axis::

    D_i = 2 zeta sqrt(K_i Lambda_ii)

with ``Lambda_ii`` the diagonal of the operational-space inertia, the mass
(inertia) felt along task axis ``i`` while the other task axes are held by
their own springs, and, on an axis with ``K_i = 0``, the velocity gain
``K_d,i`` of seed 000 V-B. The libfranka example
``cartesian_impedance_control.cpp`` uses ``D = 2 sqrt(K)`` (with ``K`` = 150
N/m, 10 N m/rad), i.e. unit apparent mass. On a Panda-sized arm the
translational ``Lambda_ii`` is several kg (4-7 kg on the 7-DoF arm of
``tests/test_impedance.py``) and the rotational one 0.01-0.2 kg m^2, so unit
mass gives a translational damping ratio of about ``1 / sqrt(Lambda_ii)`` =
0.4-0.5 (17 % overshoot in that test) and a rotational one of 2-10, which
with a torque updated explicitly every 1 ms breaks the stability bound ``D dt
/ Lambda < 2`` at the seed 001 stiffness (``D = 20`` N m s/rad on 0.01 kg m^2:
the test arm diverges). With ``Lambda_ii`` the same arm steps without
overshoot in translation and under 2 % in rotation. ``Lambda_ii`` ignores the
off-diagonal coupling of ``Lambda``; the exact modal design of Albu-Schaeffer
et al. (2003, "double diagonalisation") needs a 6x6 generalised eigenproblem
per tick. Without a mass matrix the unit-mass rule of the Franka example is
the fallback (:func:`critical_damping`). Near a singularity ``Lambda`` grows
without bound; :func:`task_inertia` regularises ``J M^-1 J^T + eps I``, which
caps it at ``1 / eps``.

**Limits.** The torque is clipped to ``+-torque_limits`` and then its change
from the last torque to ``+-max_torque_step`` (the ``saturateTorqueRate`` of
the Franka examples), in that order.

**Speed.** :class:`ImpedanceController` runs every 1 ms. Its numpy path calls
the reference; with ``compiled`` (the default where numba imports) one numba
kernel computes the same tick, equal to rounding (it factors ``M`` and the
Schur complement by Cholesky where the reference solves the KKT system by
LU). The kernel takes the arm's state as one packed vector (the
:class:`~handoverkit.sim.arm.ArmState` buffer itself when the arrays are its
views: no copy; :class:`handoverkit.jit.Packer`), and any input it does not
take goes to the reference, so errors and their messages are the reference's.

Frames and units: positions m, quaternions ``(w, x, y, z)`` world-from-body,
twists ``[v; omega]`` (m/s, rad/s) and wrenches ``[f; tau]`` (N, N m) in the
world frame, at the end-effector point; ``J`` (shape ``(6, n)``) maps joint
velocities to that twist (MuJoCo's ``mj_jacSite`` rows ``[jacp; jacr]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.linalg.lapack import dgesv as _dgesv

from handoverkit import jit
from handoverkit.control import _impedance_kernel as _kernel
from handoverkit.errors import ConfigError, InputError
from handoverkit.party import Command
from handoverkit.spatial import cross3, quat_error

__all__ = [
    "DEFAULT_REGULARIZATION",
    "DEFAULT_VELOCITY_GAIN",
    "GRAVITY_MPS2",
    "ImpedanceController",
    "ImpedanceParams",
    "ImpedanceTorque",
    "cartesian_impedance_torque",
    "critical_damping",
    "nullspace_projector",
    "task_inertia",
    "velocity_tracking_torque",
    "weight_support_wrench",
]

GRAVITY_MPS2 = 9.81
"""Magnitude of gravity, m/s^2 (world z up, gravity along -z)."""

DEFAULT_REGULARIZATION = 1e-4
"""Default ``eps`` added to ``J M^-1 J^T`` (1/kg, 1/(kg m^2)) or ``J J^T``."""

DEFAULT_VELOCITY_GAIN = (100.0, 100.0, 100.0, 3.0, 3.0, 3.0)
"""Default ``K_d`` of seed 000 V-B, N s/m and N m s/rad (see :class:`ImpedanceParams`)."""


# --------------------------------------------------------------------------- checks


def _vec(where: str, name: str, value: npt.ArrayLike, n: int) -> np.ndarray:
    """``value`` as a float array of shape ``(n,)`` (no copy when it already is)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {name} expected a numeric array of shape ({n},)") from None
    if arr.shape != (n,):
        raise InputError(f"{where}: {name} expected shape ({n},), got shape {arr.shape}")
    return arr


def _jac(where: str, J: npt.ArrayLike) -> np.ndarray:
    try:
        arr = np.asarray(J, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: J expected a numeric array of shape (6, n)") from None
    if arr.ndim != 2 or arr.shape[0] != 6 or arr.shape[1] < 1:
        raise InputError(f"{where}: J expected shape (6, n), got shape {arr.shape}")
    return arr


def _mass(where: str, M: npt.ArrayLike, n: int) -> np.ndarray:
    try:
        arr = np.asarray(M, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: M expected a numeric array of shape ({n}, {n})") from None
    if arr.shape != (n, n):
        raise InputError(f"{where}: M expected shape ({n}, {n}), got shape {arr.shape}")
    return arr


_ABSENT = np.zeros(0)  # the kernel's "no damping in the command"


def _raise_nonfinite(where: str, named: tuple[tuple[str, object], ...]) -> None:
    """Called only when the torque came out non-finite: name the first bad input."""
    for name, value in named:
        if value is None:
            continue
        arr = np.asarray(value, dtype=float)
        bad = ~np.isfinite(arr)
        if bad.any():
            got = repr(arr) if arr.size <= 7 else f"{int(bad.sum())} non-finite of {arr.size}"
            raise InputError(f"{where}: {name} expected finite values, got {got}")
    raise InputError(
        f"{where}: the torque came out non-finite from finite inputs "
        "(singular M or J J^T?); check the mass matrix and the configuration"
    )


def _regularization(where: str, eps: float) -> float:
    e = float(eps)
    if not (math.isfinite(e) and e >= 0.0):
        raise InputError(f"{where}: regularization expected a finite value >= 0, got {eps!r}")
    return e


def _cfg_vec(
    name: str, value: object, n: int | None, *, positive: bool = False
) -> tuple[float, ...]:
    """Validate a parameter vector: finite, >= 0 (or > 0), length ``n`` when given."""
    where = f"ImpedanceParams.{name}"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a sequence of numbers, got {value!r}") from None
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n) or arr.size == 0:
        want = f"length {n}" if n is not None else "a non-empty 1-D sequence"
        raise ConfigError(f"{where}: expected {want}, got shape {arr.shape} ({value!r})")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}: expected finite values, got {value!r}")
    if positive and np.any(arr <= 0):
        raise ConfigError(f"{where}: expected > 0 on every axis, got {value!r}")
    if not positive and np.any(arr < 0):
        raise ConfigError(f"{where}: expected >= 0 on every axis, got {value!r}")
    return tuple(float(v) for v in arr)


def _cfg_scalar(name: str, value: object, *, positive: bool = False) -> float:
    where = f"ImpedanceParams.{name}"
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise ConfigError(
            f"{where}: expected a finite number {'>' if positive else '>='} 0, got {value!r}"
        )
    return v


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class ImpedanceParams:
    """Gains and limits of the low-level Cartesian impedance controller.

    Defaults: the stiffness is the demonstration value of seed 001 Table 1
    (``K_p = 1000`` N/m, ``K_o = 100`` N m/rad, diagonal as in seed 001 section
    3), critically damped (``damping_ratio = 1``) from the operational-space
    inertia (see the module docstring for the formula and why). The null-space
    posture task has the form of the franka_ros Cartesian impedance example
    controller's (``tau_0 = k (q_d - q) - 2 sqrt(k) qdot``, projected), with
    ``k = 10`` N m/rad our choice (soft enough not to fight the hand) and the
    damping scaled by each joint's inertia when ``M`` is known. The
    torque-rate limit, when set, is the ``saturateTorqueRate`` of the Franka
    examples (1 N m per 1 ms tick = 1000 N m/s). Seed 000 gives no value for
    the velocity-tracking gain ``K_d``; ``velocity_gain`` = 100 N s/m and
    3 N m s/rad gives a velocity time constant ``Lambda / K_d`` of a few tens
    of ms on a Panda-sized arm.

    Attributes:
        stiffness: diagonal Cartesian stiffness ``(6,)``, N/m (x, y, z) and
            N m/rad (about x, y, z), >= 0.
        damping: diagonal Cartesian damping ``(6,)``, N s/m and N m s/rad, or
            ``None`` for critical damping from ``stiffness`` at run time.
        damping_ratio: ``zeta`` of the critical-damping rule, > 0 (1 = critical).
        velocity_gain: ``K_d`` of seed 000 V-B ``(6,)``, N s/m and N m s/rad:
            the damping used on an axis whose stiffness is zero when the
            command leaves the damping to the controller.
        nullspace_stiffness: posture stiffness ``k_null``, N m/rad, >= 0.
        nullspace_damping: posture damping ``d_null``, N m s/rad, or ``None``
            for ``2 zeta sqrt(k_null M_jj)`` per joint (``2 zeta sqrt(k_null)``
            without a mass matrix, as in the Franka example).
        q_nullspace: posture target ``(n,)``, rad, or ``None`` to hold the
            joint configuration of the first tick (Franka example behaviour).
        torque_limits: symmetric joint torque limits ``(n,)``, N m, > 0, or
            ``None`` for none (the robot model may enforce its own).
        max_torque_rate: bound on ``|d tau / dt|`` per joint, N m/s, > 0, or
            ``None`` for none.
        regularization: ``eps`` added to the diagonal of ``J M^-1 J^T``
            (1/kg, 1/(kg m^2)) or ``J J^T`` before inversion, >= 0; caps the
            apparent mass at ``1/eps`` near singularities.
    """

    stiffness: tuple[float, ...] = (1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0)  # N/m, N m/rad
    damping: tuple[float, ...] | None = None  # N s/m, N m s/rad; None = critical
    damping_ratio: float = 1.0  # 1
    velocity_gain: tuple[float, ...] = DEFAULT_VELOCITY_GAIN  # N s/m, N m s/rad
    nullspace_stiffness: float = 10.0  # N m/rad
    nullspace_damping: float | None = None  # N m s/rad; None = critical
    q_nullspace: tuple[float, ...] | None = None  # rad
    torque_limits: tuple[float, ...] | None = None  # N m
    max_torque_rate: float | None = None  # N m/s
    regularization: float = DEFAULT_REGULARIZATION  # 1/kg

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "stiffness", _cfg_vec("stiffness", self.stiffness, 6))
        if self.damping is not None:
            s(self, "damping", _cfg_vec("damping", self.damping, 6))
        s(self, "damping_ratio", _cfg_scalar("damping_ratio", self.damping_ratio, positive=True))
        s(self, "velocity_gain", _cfg_vec("velocity_gain", self.velocity_gain, 6))
        s(self, "nullspace_stiffness", _cfg_scalar("nullspace_stiffness", self.nullspace_stiffness))
        if self.nullspace_damping is not None:
            s(self, "nullspace_damping", _cfg_scalar("nullspace_damping", self.nullspace_damping))
        if self.q_nullspace is not None:
            arr = np.asarray(self.q_nullspace, dtype=float)
            if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
                raise ConfigError(
                    "ImpedanceParams.q_nullspace: expected a finite 1-D sequence of joint "
                    f"angles (rad), got {self.q_nullspace!r}"
                )
            s(self, "q_nullspace", tuple(float(v) for v in arr))
        if self.torque_limits is not None:
            s(
                self,
                "torque_limits",
                _cfg_vec("torque_limits", self.torque_limits, None, positive=True),
            )
        if self.max_torque_rate is not None:
            s(
                self,
                "max_torque_rate",
                _cfg_scalar("max_torque_rate", self.max_torque_rate, positive=True),
            )
        s(self, "regularization", _cfg_scalar("regularization", self.regularization))
        n = {len(v) for v in (self.q_nullspace, self.torque_limits) if v is not None}
        if len(n) > 1:
            raise ConfigError(
                "ImpedanceParams: q_nullspace and torque_limits expected the same number of "
                f"joints, got {len(self.q_nullspace or ())} and {len(self.torque_limits or ())}"
            )

    def command(
        self,
        p_world_target: npt.ArrayLike,
        q_world_target: npt.ArrayLike,
        twist_target: npt.ArrayLike | None = None,
        wrench_ff: npt.ArrayLike | None = None,
    ) -> Command:
        """A :class:`~handoverkit.party.Command` carrying these stiffness and damping values.

        Args:
            p_world_target: desired position ``(3,)``, m.
            q_world_target: desired orientation ``(w, x, y, z)``, ``(4,)``.
            twist_target: desired twist ``(6,)``; zero when ``None``.
            wrench_ff: feed-forward wrench ``(6,)``; zero when ``None``.
        """
        return Command(
            p_world_target=np.array(p_world_target, dtype=float),
            q_world_target=np.array(q_world_target, dtype=float),
            twist_target=np.zeros(6) if twist_target is None else np.array(twist_target, float),
            stiffness=np.array(self.stiffness),
            damping=None if self.damping is None else np.array(self.damping),
            wrench_ff=np.zeros(6) if wrench_ff is None else np.array(wrench_ff, float),
        )


# --------------------------------------------------------------------------- pure math


def weight_support_wrench(
    mass_kg: float, r_world_ee_com: npt.ArrayLike | None = None
) -> np.ndarray:
    """Wrench the hand must exert at the end effector to hold an object's weight.

    ``[0, 0, m g]`` (up) and, for a centre of mass offset ``r`` from the
    end-effector point, the torque ``r x f``. Multiplied by the load share
    ``alpha`` it is the ``alpha g`` term of seed 000 V-B.

    Args:
        mass_kg: object mass, kg, >= 0.
        r_world_ee_com: centre of mass relative to the end-effector point, in
            the world frame, ``(3,)``, m; ``None`` for zero.

    Returns:
        Wrench ``[f; tau]``, ``(6,)``, N and N m, world frame.

    Raises:
        InputError: negative or non-finite mass, bad offset.
    """
    m = float(mass_kg)
    if not (math.isfinite(m) and m >= 0.0):
        raise InputError(
            f"weight_support_wrench: mass_kg expected a finite value >= 0, got {mass_kg!r}"
        )
    w = np.zeros(6)
    w[2] = m * GRAVITY_MPS2
    if r_world_ee_com is not None:
        r = _vec("weight_support_wrench", "r_world_ee_com", r_world_ee_com, 3)
        if not np.all(np.isfinite(r)):
            raise InputError(
                f"weight_support_wrench: r_world_ee_com expected finite values, got {r!r}"
            )
        w[3:] = cross3(r, w[:3])
    return w


def task_inertia(
    J: npt.ArrayLike, M: npt.ArrayLike, *, regularization: float = DEFAULT_REGULARIZATION
) -> np.ndarray:
    """Operational-space inertia ``Lambda = (J M^-1 J^T + eps I)^-1`` (Khatib 1987).

    ``Lambda`` maps an end-effector acceleration to the wrench that causes it
    (with ``qdot = 0``); ``eps`` keeps it finite at singularities, at most
    ``1 / eps`` along a lost direction.

    Args:
        J: task Jacobian ``(6, n)``, rows ``[linear; angular]``.
        M: joint-space mass matrix ``(n, n)`` (kg m^2 for revolute joints),
            symmetric positive definite.
        regularization: ``eps`` >= 0 (1/kg, 1/(kg m^2)).

    Returns:
        ``(6, 6)`` symmetric, kg (translation block), kg m^2 (rotation block).

    Raises:
        InputError: bad shapes, non-finite entries, singular ``M``.
    """
    where = "task_inertia"
    J = _jac(where, J)
    M = _mass(where, M, J.shape[1])
    eps = _regularization(where, regularization)
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(M))):
        _raise_nonfinite(where, (("J", J), ("M", M)))
    try:
        minv_jt = np.linalg.solve(M, J.T)
        A = J @ minv_jt
        A.flat[::7] += eps
        lam = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        raise InputError(
            f"{where}: J M^-1 J^T + eps I is singular; give M positive definite or eps > 0"
        ) from None
    return 0.5 * (lam + lam.T)


def nullspace_projector(
    J: npt.ArrayLike,
    M: npt.ArrayLike | None = None,
    *,
    regularization: float = DEFAULT_REGULARIZATION,
) -> np.ndarray:
    """Torque null-space projector ``N^T`` (Khatib's ``N = I - Jbar J``).

    With ``M``: ``N^T = I - J^T Lambda J M^-1`` (dynamically consistent:
    ``J M^-1 N^T = 0``, so a projected torque causes no end-effector
    acceleration). Without ``M``: ``N^T = I - J^T (J J^T + eps I)^-1 J``
    (static: ``J N^T = 0`` when ``eps = 0``, the torque is orthogonal to every
    ``J^T w``). The controllers apply it without forming the matrix.

    Args:
        J: task Jacobian ``(6, n)``.
        M: mass matrix ``(n, n)`` or ``None``.
        regularization: ``eps`` >= 0.

    Returns:
        ``(n, n)``: multiply a posture torque ``tau_0`` by it.
    """
    where = "nullspace_projector"
    J = _jac(where, J)
    n = J.shape[1]
    eps = _regularization(where, regularization)
    if M is not None:
        M = _mass(where, M, n)
    if not (np.isfinite(J).all() and (M is None or np.isfinite(M).all())):
        _raise_nonfinite(where, (("J", J), ("M", M)))
    try:
        if M is None:
            A = J @ J.T
            A.flat[::7] += eps
            return np.eye(n) - J.T @ np.linalg.solve(A, J)
        minv_jt = np.linalg.solve(M, J.T)
        A = J @ minv_jt
        A.flat[::7] += eps
        return np.eye(n) - J.T @ np.linalg.solve(A, minv_jt.T)
    except np.linalg.LinAlgError:
        raise InputError(
            f"{where}: singular system (J rank-deficient with regularization = 0, or M "
            "singular); give regularization > 0 and M positive definite"
        ) from None


def critical_damping(
    stiffness: npt.ArrayLike,
    apparent_mass: npt.ArrayLike | None = None,
    damping_ratio: float = 1.0,
) -> np.ndarray:
    """Per-axis damping ``D_i = 2 zeta sqrt(K_i m_i)`` for a damping ratio ``zeta``.

    Args:
        stiffness: ``K`` (k,), N/m or N m/rad, >= 0.
        apparent_mass: ``m`` (k,), kg or kg m^2, e.g. ``diag(task_inertia(J, M))``;
            ``None`` for unit mass, the Franka example rule ``D = 2 sqrt(K)``.
        damping_ratio: ``zeta`` > 0.

    Returns:
        ``D`` (k,), N s/m or N m s/rad.

    Raises:
        InputError: negative or non-finite stiffness or mass.
    """
    K = np.asarray(stiffness, dtype=float)
    if not (np.all(np.isfinite(K)) and np.all(K >= 0)):
        raise InputError(f"critical_damping: stiffness expected finite values >= 0, got {K!r}")
    if apparent_mass is None:
        return (2.0 * damping_ratio) * np.sqrt(K)
    m = np.asarray(apparent_mass, dtype=float)
    if m.shape != K.shape or not (np.all(np.isfinite(m)) and np.all(m >= 0)):
        raise InputError(
            f"critical_damping: apparent_mass expected finite values >= 0 of shape {K.shape}, "
            f"got {m!r}"
        )
    return (2.0 * damping_ratio) * np.sqrt(K * m)


# --------------------------------------------------------------------------- the law


class ImpedanceTorque(NamedTuple):
    """What :func:`cartesian_impedance_torque` returns.

    Attributes:
        tau: joint torques ``(n,)``, N m, after the limits.
        damping: the damping ``D`` used ``(6,)``, N s/m and N m s/rad (the
            given one, or the default rule's).
        lambda_diag: diagonal of ``Lambda`` ``(6,)``, kg and kg m^2; NaN
            without a mass matrix.
    """

    tau: np.ndarray
    damping: np.ndarray
    lambda_diag: np.ndarray


# Each input as the caller knows it, for the error messages: the law's own
# parameter names, and the controller's (its command's fields).
_LAW_NAMES: Mapping[str, str] = {
    k: k
    for k in (
        "twist", "p", "q", "p_d", "q_d", "twist_d", "K", "D", "wrench_ff", "bias",
        "q_joints", "dq", "q_null", "velocity_gain", "torque_limits", "tau_prev",
    )
}  # fmt: skip
_CONTROLLER_NAMES: Mapping[str, str] = {
    **_LAW_NAMES,
    "K": "command.stiffness",
    "D": "command.damping",
    "wrench_ff": "command.wrench_ff",
    "twist_d": "command.twist_target",
    "p_d": "command.p_world_target",
    "q_d": "command.q_world_target",
    "velocity_gain": "params.velocity_gain",
    "torque_limits": "params.torque_limits",
}
_VELOCITY_NAMES: Mapping[str, str] = {
    **_LAW_NAMES,
    "D": "K_d",
    "wrench_ff": "alpha * object_weight_wrench",
}
_NO_POSITION = np.zeros(3)  # p, p_d of the velocity-tracking law: unused with K = 0
_NO_ROTATION = np.array([1.0, 0.0, 0.0, 0.0])
_NO_STIFFNESS = np.zeros(6)
_EYE6 = np.eye(6)


def cartesian_impedance_torque(
    J: npt.ArrayLike,
    twist: npt.ArrayLike,
    p: npt.ArrayLike,
    q: npt.ArrayLike,
    p_d: npt.ArrayLike,
    q_d: npt.ArrayLike,
    twist_d: npt.ArrayLike,
    K: npt.ArrayLike,
    D: npt.ArrayLike | None,
    wrench_ff: npt.ArrayLike,
    bias: npt.ArrayLike,
    *,
    M: npt.ArrayLike | None = None,
    q_joints: npt.ArrayLike | None = None,
    dq: npt.ArrayLike | None = None,
    q_null: npt.ArrayLike | None = None,
    k_null: float = 0.0,
    d_null: float | None = None,
    damping_ratio: float = 1.0,
    velocity_gain: npt.ArrayLike = DEFAULT_VELOCITY_GAIN,
    regularization: float = DEFAULT_REGULARIZATION,
    torque_limits: npt.ArrayLike | None = None,
    tau_prev: npt.ArrayLike | None = None,
    max_torque_step: float | None = None,
) -> ImpedanceTorque:
    """Cartesian impedance torque, seed 001 eq. 2-4 without inertial shaping (the reference).

    ``tau = J^T (K x~ + D (twist_d - twist) + wrench_ff) + bias + N^T tau_0``,
    ``x~ = [p_d - p; quat_error(q_d, q)]``,
    ``tau_0 = k_null (q_null - q_joints) - d_null dq``, then the limits (see
    the module docstring). With ``K = 0`` it is the velocity-tracking law of
    seed 000 V-B (:func:`velocity_tracking_torque`); ``p``, ``q``, ``p_d``
    and ``q_d`` are then not read.

    Args:
        J: end-effector Jacobian ``(6, n)``, rows ``[linear; angular]``, world frame.
        twist: measured twist ``[v; omega]`` ``(6,)``, m/s, rad/s (``J dq``).
        p: end-effector position ``(3,)``, m.
        q: end-effector orientation ``(w, x, y, z)`` ``(4,)``, unit.
        p_d: attractor position ``(3,)``, m.
        q_d: attractor orientation ``(4,)``, unit.
        twist_d: desired twist ``(6,)``.
        K: diagonal stiffness ``(6,)``, N/m, N m/rad, >= 0.
        D: diagonal damping ``(6,)``, N s/m, N m s/rad, >= 0; ``None`` for
            ``2 zeta sqrt(K_i Lambda_ii)`` (unit mass without ``M``) and
            ``velocity_gain`` on the axes with ``K_i = 0``.
        wrench_ff: feed-forward wrench ``(6,)``, N, N m.
        bias: gravity and Coriolis torques ``C qdot + g`` ``(n,)``, N m
            (MuJoCo ``qfrc_bias``).
        M: mass matrix ``(n, n)``, kg m^2: ``Lambda`` for the default damping
            and the dynamically consistent projector; ``None`` uses unit mass
            and the static (pseudo-inverse) projector.
        q_joints: joint positions ``(n,)``, rad; with ``dq``, the posture
            task runs (both or neither).
        dq: joint velocities ``(n,)``, rad/s.
        q_null: posture target ``(n,)``, rad; ``None`` holds ``q_joints``.
        k_null: posture stiffness, N m/rad, >= 0.
        d_null: posture damping, N m s/rad; ``None`` for
            ``2 zeta sqrt(k_null M_jj)`` per joint (``M_jj = 1`` without ``M``).
        damping_ratio: ``zeta`` of the default damping rules, > 0.
        velocity_gain: ``K_d`` ``(6,)`` of the default rule on axes with ``K_i = 0``.
        regularization: ``eps`` of ``J M^-1 J^T + eps I`` (see :func:`task_inertia`).
        torque_limits: symmetric limits ``(n,)``, N m, or ``None``.
        tau_prev: the last torque ``(n,)``, N m, or ``None``: the start of the rate limit.
        max_torque_step: largest change from ``tau_prev``, N m, or ``None``.

    Returns:
        The torque, the damping used and ``Lambda``'s diagonal.

    Raises:
        InputError: a wrong shape, a negative gain, a non-unit quaternion, a
            non-finite input, or only one of ``q_joints`` and ``dq``.
    """
    return _impedance_law(
        "cartesian_impedance_torque", _LAW_NAMES, J, twist, p, q, p_d, q_d, twist_d, K, D,
        wrench_ff, bias, M, q_joints, dq, q_null, k_null, d_null, damping_ratio,
        velocity_gain, regularization, torque_limits, tau_prev, max_torque_step,
    )  # fmt: skip


def velocity_tracking_torque(
    J: npt.ArrayLike,
    twist: npt.ArrayLike,
    twist_d: npt.ArrayLike,
    K_d: npt.ArrayLike,
    alpha: float,
    object_weight_wrench: npt.ArrayLike,
    bias: npt.ArrayLike,
    *,
    M: npt.ArrayLike | None = None,
    q_joints: npt.ArrayLike | None = None,
    dq: npt.ArrayLike | None = None,
    q_null: npt.ArrayLike | None = None,
    k_null: float = 0.0,
    d_null: float | None = None,
    damping_ratio: float = 1.0,
    regularization: float = DEFAULT_REGULARIZATION,
) -> ImpedanceTorque:
    """Velocity-tracking impedance torque of seed 000 section V-B: the impedance law with its gains.

    ``tau = J^T (K_d (twist_d - twist) + alpha * object_weight_wrench) + bias + N^T tau_0``:
    :func:`cartesian_impedance_torque` with ``K = 0``, ``D = K_d`` and
    ``wrench_ff = alpha * object_weight_wrench``.

    Args:
        J: end-effector Jacobian ``(6, n)``.
        twist: measured twist ``(6,)``, m/s, rad/s.
        twist_d: desired twist ``(6,)`` (e.g. from the coupled DS, seed 000 eq. 8-9).
        K_d: diagonal velocity-tracking gain ``(6,)``, N s/m, N m s/rad.
        alpha: load share the robot carries, in ``[0, 1]`` (seed 000 eq. 7).
        object_weight_wrench: wrench that holds the whole object,
            ``[0, 0, m g, 0, 0, 0]`` (up; :func:`weight_support_wrench`), ``(6,)``.
        bias: gravity and Coriolis torques ``(n,)``, N m.
        M, q_joints, dq, q_null, k_null, d_null, damping_ratio, regularization:
            the null-space posture task, as in :func:`cartesian_impedance_torque`.

    Returns:
        The torque, ``K_d`` and ``Lambda``'s diagonal.

    Raises:
        InputError: wrong shapes, non-finite input, ``alpha`` outside ``[0, 1]``.
    """
    where = "velocity_tracking_torque"
    a = float(alpha)
    if not 0.0 <= a <= 1.0:  # NaN fails too
        raise InputError(f"{where}: alpha expected a load share in [0, 1], got {alpha!r}")
    w_obj = _vec(where, "object_weight_wrench", object_weight_wrench, 6)
    return _impedance_law(
        where, _VELOCITY_NAMES, J, twist, _NO_POSITION, _NO_ROTATION, _NO_POSITION,
        _NO_ROTATION, twist_d, _NO_STIFFNESS, K_d, a * w_obj, bias, M, q_joints, dq, q_null,
        k_null, d_null, damping_ratio, DEFAULT_VELOCITY_GAIN, regularization, None, None, None,
    )  # fmt: skip


def _impedance_law(
    where: str,
    names: Mapping[str, str],
    J: npt.ArrayLike,
    twist: npt.ArrayLike,
    p: npt.ArrayLike,
    q: npt.ArrayLike,
    p_d: npt.ArrayLike,
    q_d: npt.ArrayLike,
    twist_d: npt.ArrayLike,
    K: npt.ArrayLike,
    D: npt.ArrayLike | None,
    wrench_ff: npt.ArrayLike,
    bias: npt.ArrayLike,
    M: npt.ArrayLike | None,
    q_joints: npt.ArrayLike | None,
    dq: npt.ArrayLike | None,
    q_null: npt.ArrayLike | None,
    k_null: float,
    d_null: float | None,
    damping_ratio: float,
    velocity_gain: npt.ArrayLike,
    regularization: float,
    torque_limits: npt.ArrayLike | None,
    tau_prev: npt.ArrayLike | None,
    max_torque_step: float | None,
) -> ImpedanceTorque:
    """The body of :func:`cartesian_impedance_torque`; errors name inputs as ``names`` says."""
    J = _jac(where, J)
    n = J.shape[1]
    twist = _vec(where, names["twist"], twist, 6)
    bias = _vec(where, names["bias"], bias, n)
    K = _vec(where, names["K"], K, 6)
    wrench_ff = _vec(where, names["wrench_ff"], wrench_ff, 6)
    twist_d = _vec(where, names["twist_d"], twist_d, 6)
    K_list = K.tolist()
    if min(K_list) < 0.0:
        raise InputError(f"{where}: {names['K']} expected >= 0 on every axis, got {K!r}")
    if D is not None:
        D = _vec(where, names["D"], D, 6)
        if (D < 0.0).any():
            raise InputError(f"{where}: {names['D']} expected >= 0 on every axis, got {D!r}")
    if M is not None:
        M = _mass(where, M, n)
    eps = _regularization(where, regularization)
    zeta = float(damping_ratio)
    if not (math.isfinite(zeta) and zeta > 0.0):
        raise InputError(f"{where}: damping_ratio expected a finite value > 0, got {zeta!r}")
    if not (math.isfinite(k_null) and k_null >= 0.0):
        raise InputError(f"{where}: k_null expected a finite value >= 0, got {k_null!r}")
    if d_null is not None and not (math.isfinite(d_null) and d_null >= 0.0):
        raise InputError(f"{where}: d_null expected a finite value >= 0 or None, got {d_null!r}")
    if (q_joints is None) != (dq is None):
        raise InputError(
            f"{where}: the posture task needs both {names['q_joints']} and {names['dq']} "
            f"(shape ({n},)), or neither"
        )
    if q_joints is None and (k_null != 0.0 or (d_null is not None and d_null != 0.0)):
        raise InputError(
            f"{where}: k_null or d_null > 0 needs {names['q_joints']} and {names['dq']}, "
            f"shape ({n},)"
        )
    stiff = any(K_list)  # else velocity tracking: the pose is not read

    with np.errstate(invalid="ignore", over="ignore"):  # inf input: caught below
        # Posture torque tau_0 = k_null (q_null - q) - d_null dq.
        tau0 = None
        if q_joints is not None and dq is not None:
            qj = _vec(where, names["q_joints"], q_joints, n)
            dqv = _vec(where, names["dq"], dq, n)
            qn = qj if q_null is None else _vec(where, names["q_null"], q_null, n)
            d: float | np.ndarray
            if d_null is not None:
                d = float(d_null)
            else:
                d = 2.0 * zeta * np.sqrt(k_null * (M.diagonal() if M is not None else 1.0))
            tau0 = k_null * (qn - qj) - d * dqv

        # One KKT solve gives Lambda (for the damping) and Jbar^T tau_0 (projector).
        mu = None
        if M is None:
            lam = np.full(6, np.nan)
        else:
            rhs = np.zeros((n + 6, 7))
            rhs[n:, 1:] = _EYE6
            if tau0 is not None:
                rhs[:n, 0] = tau0
            x = _solve(where, _kkt_matrix(J, M, eps), rhs)
            lam = -x[n:, 1:].diagonal()
            mu = x[n:, 0]

        if D is None:  # critical damping, the velocity gain where K = 0
            kv = _vec(where, names["velocity_gain"], velocity_gain, 6)
            D = np.where(K == 0.0, kv, np.sqrt(K * (lam if M is not None else 1.0)) * (2.0 * zeta))

        wrench = D * (twist_d - twist)
        wrench += wrench_ff
        if stiff:
            p = _vec(where, names["p"], p, 3)
            q = _vec(where, names["q"], q, 4)
            p_d = _vec(where, names["p_d"], p_d, 3)
            q_d = _vec(where, names["q_d"], q_d, 4)
            wrench += K * _pose_error(where, p, q, p_d, q_d)
        if mu is not None:
            wrench -= mu  # N^T tau_0 = tau_0 - J^T mu
        tau = J.T @ wrench
        tau += bias
        if tau0 is not None:
            tau += tau0 if M is not None else _static_projection(where, J, tau0, eps)

    if not math.isfinite(tau @ tau):  # NaN and inf propagate into the sum of squares
        named = [
            ("J", J), (names["twist"], twist), (names["bias"], bias), ("M", M),
            (names["q_joints"], q_joints), (names["dq"], dq), (names["q_null"], q_null),
            (names["K"], K), (names["D"], D), (names["wrench_ff"], wrench_ff),
            (names["twist_d"], twist_d),
        ]  # fmt: skip
        if stiff:
            named += [(names[k], v) for k, v in (("p", p), ("q", q), ("p_d", p_d), ("q_d", q_d))]
        _raise_nonfinite(where, tuple(named))
    if torque_limits is not None:
        lim = _vec(where, names["torque_limits"], torque_limits, n)
        np.clip(tau, -lim, lim, out=tau)
    if tau_prev is not None and max_torque_step is not None:
        prev = _vec(where, names["tau_prev"], tau_prev, n)
        step = tau - prev
        np.clip(step, -max_torque_step, max_torque_step, out=step)
        tau = prev + step
    return ImpedanceTorque(tau, D, lam)


def _kkt_matrix(J: np.ndarray, M: np.ndarray, eps: float) -> np.ndarray:
    """``[[M, J^T], [J, -eps I]]``, shape ``(n + 6, n + 6)``.

    Solving it with right-hand side ``[tau_0; 0]`` gives ``[a; mu]`` with
    ``mu = (J M^-1 J^T + eps I)^-1 J M^-1 tau_0 = Jbar^T tau_0``, so
    ``N^T tau_0 = tau_0 - J^T mu``; the lower-right block of its inverse is
    ``-Lambda``. One linear solve replaces the two of the textbook formula.
    """
    n = J.shape[1]
    out = np.zeros((n + 6, n + 6))
    out.flat[n * (n + 7) :: n + 7] = -eps
    out[:n, :n] = M
    out[:n, n:] = J.T
    out[n:, :n] = J
    return out


def _solve(where: str, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A^-1 b`` by LAPACK ``dgesv`` (about 3x less call overhead than ``np.linalg.solve``)."""
    x, info = _dgesv(A, b)[2:]
    if info != 0:
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            return np.full(b.shape, np.nan)  # the caller's finiteness check names the input
        raise InputError(
            f"{where}: the null-space projector is singular (J rank-deficient with "
            "regularization = 0, or M singular); give regularization > 0 and M positive definite"
        )
    return x


def _static_projection(where: str, J: np.ndarray, tau0: np.ndarray, eps: float) -> np.ndarray:
    """``N^T tau_0 = tau_0 - J^T (J J^T + eps I)^-1 J tau_0`` without forming ``N``."""
    A = J @ J.T
    A.flat[::7] += eps
    return tau0 - J.T @ _solve(where, A, J @ tau0)


def _pose_error(
    where: str, p: np.ndarray, q: np.ndarray, p_d: np.ndarray, q_d: np.ndarray
) -> np.ndarray:
    e = np.empty(6)
    e[:3] = p_d - p
    try:
        e[3:] = quat_error(q_d, q)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    return e


# --------------------------------------------------------------------------- controller


class ImpedanceController:
    """Runs the impedance law from a :class:`~handoverkit.party.Command`, one tick at a time.

    Per tick: stiffness, target and feed-forward come from the command; the
    damping too, unless it is ``None``, in which case axis ``i`` gets
    ``2 zeta sqrt(K_i Lambda_ii)`` (``Lambda`` from ``M`` when given, unit
    mass otherwise) or, where ``K_i = 0``, the velocity gain
    ``params.velocity_gain[i]``. A command with zero stiffness on every axis
    is pure velocity tracking (seed 000 V-B) with ``K_d`` the command's
    damping (or ``params.velocity_gain``) and ``alpha g = wrench_ff``.
    The null-space posture task runs when ``q_joints`` and ``dq`` are given.
    Torque limits and the torque-rate limit of ``params`` are applied last;
    the rate limit starts from the first tick's torque (or the one given to
    :meth:`reset`). The law is :func:`cartesian_impedance_torque`; the
    controller keeps the posture target and the last torque between ticks.

    Args:
        params: gains and limits.
        dt_s: control period, s (for the torque-rate limit).
        compiled: run the numba kernel
            (:mod:`handoverkit.control._impedance_kernel`; ``None``:
            :data:`handoverkit.jit.ENABLED`) or the numpy reference. Both give
            the same torques, attributes and errors; inputs the kernel does not
            take (lists, other dtypes, bad values) always go to the reference.

    Attributes:
        damping_: damping used on the last tick ``(6,)``.
        lambda_diag_: diagonal of the operational-space inertia on the last tick
            ``(6,)`` (NaN when no mass matrix was given).
        q_null_: the posture target in use ``(n,)``, or ``None`` before the first tick.
        mode_: ``"impedance"`` or ``"velocity"`` on the last tick.
    """

    def __init__(
        self,
        params: ImpedanceParams | None = None,
        dt_s: float = 0.001,
        *,
        compiled: bool | None = None,
    ) -> None:
        self.params = ImpedanceParams() if params is None else params
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ConfigError(f"ImpedanceController.dt_s: expected > 0, got {dt_s!r}")
        self.dt_s = float(dt_s)
        self._compiled = jit.use_compiled(compiled)
        if self._compiled:
            _kernel.ready()
        p = self.params
        self._tau_lim = None if p.torque_limits is None else np.array(p.torque_limits)
        self._kv = np.array(p.velocity_gain)
        self._dtau = None if p.max_torque_rate is None else p.max_torque_rate * self.dt_s
        # what reset() was given, taken at the next tick (when the number of joints is known)
        self._reset_q_null: np.ndarray | None = None
        self._reset_tau_prev: np.ndarray | None = None
        self.mode_ = ""
        self._n: int | None = None
        self._allocate(0)

    def _allocate(self, n: int) -> None:
        """The kernel's parameter vector for ``n`` joints (both paths keep their state in it).

        It holds the gains, the posture target and last torque kept between
        ticks, and the last tick's damping and ``Lambda_ii``
        (``_impedance_kernel.LAYOUT``); ``_at`` says where each field starts
        (the state vector's part is written by the packer).
        """
        lay = _kernel.LAYOUT
        p = self.params
        self._at = lay.offsets(n=n)
        self._vec = np.zeros(lay.size("params", n=n))
        v = self._v = lay.views("params", self._vec, self._at, n=n)
        v["zeta"][...] = p.damping_ratio
        v["eps"][...] = p.regularization
        v["k_null"][...] = p.nullspace_stiffness
        v["d_null"][...] = -1.0 if p.nullspace_damping is None else p.nullspace_damping
        v["dtau"][...] = -1.0 if self._dtau is None else self._dtau
        v["kv"][:] = p.velocity_gain
        v["lam"][:] = np.nan
        if self._tau_lim is None or n == 0:
            self._at[lay.index("tau_lim")] = -1
        else:
            v["tau_lim"][:] = self._tau_lim
        self._packer = jit.Packer(lay, "state", self._at, ("M", "q_joints", "dq"), n=n)
        # where the flags "posture target known" and "last torque known" are in _vec
        self._has_q_null = int(self._at[lay.index("has_q_null")])
        self._has_prev = int(self._at[lay.index("has_prev")])

    @property
    def damping_(self) -> np.ndarray:
        """Damping used on the last tick ``(6,)`` (a copy)."""
        return self._v["D"].copy()

    @property
    def lambda_diag_(self) -> np.ndarray:
        """Diagonal of ``Lambda`` on the last tick ``(6,)``, NaN without ``M`` (a copy)."""
        return self._v["lam"].copy()

    @property
    def q_null_(self) -> np.ndarray | None:
        """The posture target ``(n,)``, rad (a copy), or ``None`` while it is not known yet."""
        return self._v["q_null"].copy() if self._vec[self._has_q_null] > 0.0 else None

    def reset(
        self, q_joints: npt.ArrayLike | None = None, tau_prev: npt.ArrayLike | None = None
    ) -> None:
        """Forget the state: posture target (unless ``params.q_nullspace``) and last torque.

        Args:
            q_joints: posture to hold in the null space ``(n,)``, rad; ``None``
                takes it from the next tick.
            tau_prev: last commanded torque ``(n,)``, N m, the start of the rate
                limit; ``None`` leaves the next tick unlimited in rate.
        """
        self._reset_q_null = None if q_joints is None else np.array(q_joints, dtype=float)
        self._reset_tau_prev = None if tau_prev is None else np.array(tau_prev, dtype=float)
        self._n = None

    def _setup(self, n: int) -> None:
        """Size the controller for ``n`` joints; take the posture target and last torque."""
        where = "ImpedanceController"
        p = self.params
        for name, value in (("q_nullspace", p.q_nullspace), ("torque_limits", p.torque_limits)):
            if value is not None and len(value) != n:
                raise InputError(
                    f"{where}: params.{name} has {len(value)} joints but J has {n} columns"
                )
        q_null = self._reset_q_null if p.q_nullspace is None else np.array(p.q_nullspace)
        tau_prev = self._reset_tau_prev
        for name, a in (("q_joints (reset)", q_null), ("tau_prev (reset)", tau_prev)):
            if a is not None and a.shape != (n,):
                raise InputError(f"{where}: {name} expected shape ({n},), got {a.shape}")
        self._allocate(n)
        v = self._v
        if q_null is not None:
            v["q_null"][:] = q_null
            self._vec[self._has_q_null] = 1.0
        if tau_prev is not None:
            v["tau_prev"][:] = tau_prev
            self._vec[self._has_prev] = 1.0
        self._reset_q_null = self._reset_tau_prev = None
        self._n = n

    def torque(
        self,
        J: npt.ArrayLike,
        twist: npt.ArrayLike,
        p: npt.ArrayLike,
        q: npt.ArrayLike,
        command: Command,
        bias: npt.ArrayLike,
        M: npt.ArrayLike | None = None,
        q_joints: npt.ArrayLike | None = None,
        dq: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Joint torques for this tick.

        Args:
            J: end-effector Jacobian ``(6, n)``.
            twist: measured end-effector twist ``(6,)``.
            p: end-effector position ``(3,)``, m.
            q: end-effector orientation ``(w, x, y, z)``.
            command: target pose, twist, stiffness, damping and feed-forward.
            bias: gravity and Coriolis torques ``(n,)``, N m.
            M: mass matrix ``(n, n)``: Lambda-based critical damping and the
                dynamically consistent projector; ``None`` falls back to unit
                mass and the static projector.
            q_joints: joint positions ``(n,)``, rad (posture task, with ``dq``).
            dq: joint velocities ``(n,)``, rad/s (posture task, with ``q_joints``).

        Returns:
            Joint torques ``(n,)``, N m, after the limits of ``params``.

        Raises:
            InputError: bad shapes or non-finite values in the inputs or the command.
        """
        if q_joints is None or dq is None:
            q_joints = dq = None  # no posture task
        if self._compiled:
            state = None  # the arm's state packed for the kernel (no copy of ArmState's views)
            if self._n is not None:
                state = self._packer.pack((J, twist, p, q, bias, M, q_joints, dq))  # type: ignore[arg-type]
            if state is None:
                state = self._pack_new(J, twist, p, q, bias, M, q_joints, dq)
            if state is not None:
                tau = self._tick(state, command)
                if tau is not None:
                    return tau
        return self._torque_reference(J, twist, p, q, command, bias, M, q_joints, dq)

    def _pack_new(self, *arrays: npt.ArrayLike | None) -> np.ndarray | None:
        """The packed state of arrays the packer did not take, after sizing for a new ``n``.

        ``None`` (the reference runs) for inputs the kernel does not take, of the
        right size or not.
        """
        J = arrays[0]
        if not (type(J) is np.ndarray and J.ndim == 2 and J.shape[0] == 6 and J.shape[1]):
            return None
        if J.shape[1] == self._n:
            return None  # the right size, but some array the reference must look at
        self._setup(J.shape[1])
        return self._packer.pack(arrays)  # type: ignore[arg-type]

    def _tick(self, state: np.ndarray, command: Command) -> np.ndarray | None:
        """The kernel's tick, or ``None`` to run the reference (nothing changed then).

        The arm's state is one vector (:class:`~handoverkit.jit.Packer`); the
        command's arrays go as a tuple. Numba checks every argument's type on
        each call; one the kernel was not compiled for raises ``TypeError``
        (see ``_impedance_kernel.ready``), and the kernel checks values itself.
        """
        D = command.damping
        cmd = (  # in the order of _kernel.COMMAND
            command.stiffness, _ABSENT if D is None else D, command.wrench_ff,
            command.twist_target, command.p_world_target, command.q_world_target,
        )  # fmt: skip
        tau = np.empty(self._n)  # type: ignore[arg-type]
        try:
            status = _kernel.impedance_tick(state, self._vec, self._at, cmd, tau)
        except TypeError:  # an argument of a type the kernel was not compiled for
            return None
        if status == _kernel.FALLBACK:
            return None
        self.mode_ = "impedance" if status == _kernel.IMPEDANCE else "velocity"
        return tau

    def _torque_reference(
        self,
        J: npt.ArrayLike,
        twist: npt.ArrayLike,
        p: npt.ArrayLike,
        q: npt.ArrayLike,
        command: Command,
        bias: npt.ArrayLike,
        M: npt.ArrayLike | None,
        q_joints: npt.ArrayLike | None,
        dq: npt.ArrayLike | None,
    ) -> np.ndarray:
        """The numpy path of :meth:`torque`: :func:`cartesian_impedance_torque` and the state."""
        where = "ImpedanceController.torque"
        n = _jac(where, J).shape[1]
        if self._n != n:
            self._setup(n)
        p_ = self.params
        v = self._v
        posture = q_joints is not None
        has_q_null = self._vec[self._has_q_null] > 0.0
        rate = self._dtau is not None and self._vec[self._has_prev] > 0.0
        out = _impedance_law(
            where, _CONTROLLER_NAMES, J, twist, p, q,
            command.p_world_target, command.q_world_target, command.twist_target,
            command.stiffness, command.damping, command.wrench_ff, bias, M, q_joints, dq,
            v["q_null"] if has_q_null else None,
            p_.nullspace_stiffness if posture else 0.0,
            p_.nullspace_damping if posture else None,
            p_.damping_ratio, self._kv, p_.regularization, self._tau_lim,
            v["tau_prev"] if rate else None, self._dtau,
        )  # fmt: skip
        v["D"][:] = out.damping
        v["lam"][:] = out.lambda_diag
        if posture and not has_q_null:
            v["q_null"][:] = q_joints
            self._vec[self._has_q_null] = 1.0
        if self._dtau is not None:
            v["tau_prev"][:] = out.tau
            self._vec[self._has_prev] = 1.0
        self.mode_ = "impedance" if any(np.asarray(command.stiffness).tolist()) else "velocity"
        return out.tau
