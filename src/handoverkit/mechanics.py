"""Mechanics of an object held by one or two parties (seed 000, section III, eq. 1-7).

Sign convention (used by every function here and by everything built on it):

- A **wrench** ``[f; tau]`` (N, N m) is what a party applies **on the object**,
  in the world frame, with the torque taken about the point the name says
  (by default the object's centre of mass, CoM).
- ``GRAVITY = (0, 0, -9.81)`` m/s^2 is the gravity *vector* (world z up).
- The **gravity wrench** ``g_o`` of eq. 1 is the wrench needed to *hold the
  object still*: ``g_o = [-m * GRAVITY; 0]``, pointing up. Eq. 1 then reads
  ``u_o = M x_dd + C x_d + g_o = u_mot + g_o`` with ``u_o`` the sum of the
  parties' wrenches about the CoM, so a single holder at rest applies
  ``u_o = g_o`` and has load share ``alpha = 1``.
- Quaternions are ``(w, x, y, z)`` (see :mod:`handoverkit.spatial`).

Decomposition of one party's wrench (eq. 2, with ``u_i = G_i u_s,i`` already
about the CoM)::

    u_i = A_mot,i u_mot + A_load,i g_o + u_int,i
    A_mot,i = diag(beta_f,i I3, beta_tau,i I3),  A_load,i = diag(alpha_i I3, 0)

``beta`` (eq. 6) is the clamped projection of the party's force (torque) on the
object's motion force (torque); ``alpha`` (eq. 7) the clamped projection of what
is left of its force on the gravity force; ``u_int`` is the rest. With both
parties given, :func:`split_wrench_pair` normalises the clamped values over the
parties that *touch* the object so that eq. 3 holds exactly (``alpha_g +
alpha_r = 1`` and the same for both betas); a party that does not touch it has
``alpha = beta_f = beta_tau = 0`` and never receives a share.

The split functions run at 1 kHz: they take ``(6,)`` arrays, check only shapes,
and leave full validation (finite values, a gravity wrench with zero torque) to
``check=True`` or to the estimator that calls them. For whole recordings,
:func:`motion_wrench_series` and :func:`split_wrench_pair_series` do the same
on ``(n, 6)`` arrays in numpy (the per-sample functions are their reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from handoverkit.errors import InputError, PhysicsError
from handoverkit.spatial import skew

__all__ = [
    "GRAVITY",
    "MOTION_EPS",
    "RigidObject",
    "WrenchSplit",
    "WrenchSplitSeries",
    "grasp_matrix",
    "grasp_matrix_inv",
    "gravity_wrench",
    "motion_wrench",
    "motion_wrench_series",
    "split_wrench",
    "split_wrench_pair",
    "split_wrench_pair_series",
    "wrench_about",
    "wrench_com_from_sensor",
    "wrench_to_frame",
]

GRAVITY = np.array([0.0, 0.0, -9.81])
"""Gravity vector in the world frame, m/s^2 (read-only)."""
GRAVITY.flags.writeable = False

MOTION_EPS = 1e-9
"""Below this norm (N, or N m) the motion force (torque) counts as zero and eq. 6's
``beta`` is defined as 0 instead of the 0/0 ratio; the same bound on the gravity
force makes eq. 7's ``alpha`` 0 for a weightless ``g_o``."""

_EPS2 = MOTION_EPS * MOTION_EPS
_SYM_RTOL = 1e-9  # relative tolerance of the inertia symmetry / triangle checks


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


# --------------------------------------------------------------------------- the object


@dataclass(frozen=True, eq=False)
class RigidObject:
    """A rigid object: mass, inertia about its CoM, and where the CoM is.

    The object in seed 000 (IV) is two 0.28 kg handles joined by a force/torque
    sensor, ``m_o = 0.56 kg``; :meth:`box` builds such simple shapes.

    Attributes:
        mass_kg: mass, kg; finite and > 0.
        inertia_com: inertia tensor about the CoM in the object frame, ``(3, 3)``,
            kg m^2; symmetric positive definite, principal moments obeying the
            triangle inequalities ``I_a <= I_b + I_c``. Stored read-only (and
            exactly symmetrised).
        p_obj_com: CoM offset from the object frame's origin, in the object frame,
            ``(3,)``, m. Stored read-only.

    Raises:
        PhysicsError: any of the above violated (the message names the field).
    """

    mass_kg: float  # kg
    inertia_com: np.ndarray  # kg m^2, (3, 3), about the CoM, object frame
    p_obj_com: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m, (3,), object frame

    def __post_init__(self) -> None:
        try:
            mass = float(self.mass_kg)
        except (TypeError, ValueError):
            raise PhysicsError(
                f"RigidObject.mass_kg: expected a number > 0 (kg), got {self.mass_kg!r}"
            ) from None
        if not (math.isfinite(mass) and mass > 0.0):
            raise PhysicsError(f"RigidObject.mass_kg: expected a finite value > 0 kg, got {mass!r}")
        object.__setattr__(self, "mass_kg", mass)
        object.__setattr__(self, "inertia_com", _readonly(_valid_inertia(self.inertia_com)))
        try:
            p = np.array(self.p_obj_com, dtype=float)
        except (TypeError, ValueError):
            raise PhysicsError(
                f"RigidObject.p_obj_com: expected a (3,) array in m, got {self.p_obj_com!r}"
            ) from None
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise PhysicsError(
                f"RigidObject.p_obj_com: expected 3 finite values (m), got {self.p_obj_com!r}"
            )
        object.__setattr__(self, "p_obj_com", _readonly(p))

    @classmethod
    def box(
        cls, mass_kg: float, size_m: tuple[float, float, float], p_obj_com: object = (0, 0, 0)
    ) -> RigidObject:
        """A solid box of uniform density.

        Args:
            mass_kg: mass, kg.
            size_m: full edge lengths ``(lx, ly, lz)`` along the object axes, m.
            p_obj_com: CoM offset in the object frame, ``(3,)``, m.
        """
        lx, ly, lz = (float(v) for v in size_m)
        if not all(math.isfinite(v) and v > 0.0 for v in (lx, ly, lz)):
            raise PhysicsError(f"RigidObject.box: size_m expected 3 lengths > 0 m, got {size_m!r}")
        k = float(mass_kg) / 12.0
        inertia = np.diag([k * (ly**2 + lz**2), k * (lx**2 + lz**2), k * (lx**2 + ly**2)])
        return cls(mass_kg=mass_kg, inertia_com=inertia, p_obj_com=np.asarray(p_obj_com, float))

    def inertia_world(self, R_world_obj: object | None = None) -> np.ndarray:
        """Inertia about the CoM in the world frame, ``R J R^T``, ``(3, 3)``, kg m^2.

        Args:
            R_world_obj: object orientation, ``(3, 3)``; ``None`` is the identity.
        """
        if R_world_obj is None:
            return self.inertia_com.copy()
        R = _mat3(R_world_obj, "RigidObject.inertia_world: R_world_obj")
        return R @ self.inertia_com @ R.T

    def p_world_com(self, p_world_obj: object, R_world_obj: object) -> np.ndarray:
        """CoM position in the world, ``p_world_obj + R_world_obj @ p_obj_com``, ``(3,)``, m."""
        R = _mat3(R_world_obj, "RigidObject.p_world_com: R_world_obj")
        return np.asarray(p_world_obj, dtype=float) + R @ self.p_obj_com

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RigidObject):
            return NotImplemented
        return (
            self.mass_kg == other.mass_kg
            and np.array_equal(self.inertia_com, other.inertia_com)
            and np.array_equal(self.p_obj_com, other.p_obj_com)
        )

    def __hash__(self) -> int:
        return hash((self.mass_kg, self.inertia_com.tobytes(), self.p_obj_com.tobytes()))


def _valid_inertia(value: object) -> np.ndarray:
    name = "RigidObject.inertia_com"
    try:
        J = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise PhysicsError(f"{name}: expected a (3, 3) array in kg m^2, got {value!r}") from None
    if J.shape != (3, 3):
        raise PhysicsError(f"{name}: expected shape (3, 3) (kg m^2), got shape {J.shape}")
    if not np.all(np.isfinite(J)):
        raise PhysicsError(f"{name}: expected finite values, got {J.tolist()}")
    scale = float(np.abs(J).max())
    asym = float(np.abs(J - J.T).max())
    if asym > _SYM_RTOL * scale:
        raise PhysicsError(
            f"{name}: expected a symmetric tensor, got max |J - J^T| = {asym:.3g} "
            f"(|J| max {scale:.3g}) in {J.tolist()}"
        )
    J = 0.5 * (J + J.T)
    moments = np.linalg.eigvalsh(J)
    if not moments[0] > 0.0:
        raise PhysicsError(
            f"{name}: expected positive-definite inertia, got principal moments "
            f"{moments.tolist()} kg m^2"
        )
    a, b, c = moments  # ascending: only c <= a + b can fail
    if c > (a + b) * (1.0 + _SYM_RTOL):
        raise PhysicsError(
            f"{name}: principal moments {moments.tolist()} kg m^2 violate the triangle "
            f"inequality (largest {c:.6g} > sum of the others {a + b:.6g}); no rigid body "
            "has this inertia"
        )
    return J


def _mat3(value: object, where: str) -> np.ndarray:
    R = np.asarray(value, dtype=float)
    if R.shape != (3, 3):
        raise InputError(f"{where}: expected shape (3, 3), got shape {R.shape}")
    return R


def _vec(value: object, n: int, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected a ({n},) numeric array, got {value!r}") from None
    if arr.shape != (n,):
        raise InputError(f"{where}: expected shape ({n},), got shape {arr.shape}")
    return arr


# --------------------------------------------------------------------------- eq. 1


def gravity_wrench(obj: RigidObject) -> np.ndarray:
    """Gravity wrench ``g_o`` of eq. 1: the wrench that holds ``obj`` still.

    ``[-m * GRAVITY; 0]`` about the CoM in the world frame, pointing up.

    Returns:
        ``(6,)``, ``[N; N m]``.
    """
    return np.array([0.0, 0.0, -obj.mass_kg * float(GRAVITY[2]), 0.0, 0.0, 0.0])


def motion_wrench(
    obj: RigidObject,
    accel: object,
    omega: object,
    R_world_obj: object | None = None,
) -> np.ndarray:
    """Motion wrench ``u_mot = M x_dd + C x_d`` of eq. 1 (seed 000, section III).

    ``[m a; J omega_dot + omega x (J omega)]`` with ``J = R J_com R^T`` the
    inertia about the CoM in the world frame; the ``omega x J omega`` term is
    ``C_o x_d``.

    Args:
        obj: the object.
        accel: ``[a; omega_dot]`` of the CoM in the world frame, ``(6,)``,
            m/s^2 and rad/s^2.
        omega: angular velocity in the world frame, ``(3,)``, rad/s.
        R_world_obj: object orientation ``(3, 3)``; ``None`` is the identity.

    Returns:
        ``(6,)``, ``[N; N m]`` about the CoM, world frame.
    """
    acc = _vec(accel, 6, "motion_wrench: accel")
    om = _vec(omega, 3, "motion_wrench: omega")
    J = obj.inertia_com if R_world_obj is None else obj.inertia_world(R_world_obj)
    Jw = (J @ om).tolist()
    tau = (J @ acc[3:]).tolist()
    x, y, z = om.tolist()
    m = obj.mass_kg
    ax, ay, az = acc[:3].tolist()
    return np.array(
        [
            m * ax,
            m * ay,
            m * az,
            tau[0] + y * Jw[2] - z * Jw[1],
            tau[1] + z * Jw[0] - x * Jw[2],
            tau[2] + x * Jw[1] - y * Jw[0],
        ]
    )


def motion_wrench_series(
    obj: RigidObject,
    accel: object,
    omega: object,
    R_world_obj: object | None = None,
) -> np.ndarray:
    """:func:`motion_wrench` of every sample of a recording (eq. 1), in numpy.

    Args:
        obj: the object.
        accel: ``[a; omega_dot]`` of the CoM per sample, world frame, ``(n, 6)``,
            m/s^2 and rad/s^2.
        omega: angular velocity per sample, world frame, ``(n, 3)``, rad/s.
        R_world_obj: object orientation per sample, ``(n, 3, 3)``; ``None`` is
            the identity at every sample.

    Returns:
        ``(n, 6)``, ``[N; N m]`` about the CoM, world frame; row ``i`` equals
        ``motion_wrench(obj, accel[i], omega[i], R_world_obj[i])`` to rounding.

    Raises:
        InputError: wrong or mismatched shapes.
    """
    acc = _rows(accel, 6, "motion_wrench_series: accel")
    n = acc.shape[0]
    om = _rows(omega, 3, "motion_wrench_series: omega", n)
    if R_world_obj is None:
        J = np.broadcast_to(obj.inertia_com, (n, 3, 3))
    else:
        R = np.asarray(R_world_obj, dtype=float)
        if R.shape != (n, 3, 3):
            raise InputError(
                f"motion_wrench_series: R_world_obj: expected shape ({n}, 3, 3), got {R.shape}"
            )
        J = R @ obj.inertia_com @ np.swapaxes(R, -1, -2)
    Jw = np.einsum("nij,nj->ni", J, om)
    tau = np.einsum("nij,nj->ni", J, acc[:, 3:]) + np.cross(om, Jw)
    return np.hstack((obj.mass_kg * acc[:, :3], tau))


def _rows(value: object, k: int, where: str, n: int | None = None) -> np.ndarray:
    """``value`` as a float ``(n, k)`` array, or a clear :class:`InputError`."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected an (n, {k}) numeric array, got {value!r}") from None
    if arr.ndim != 2 or arr.shape[1] != k or (n is not None and arr.shape[0] != n):
        want = f"({'n' if n is None else n}, {k})"
        raise InputError(f"{where}: expected shape {want}, got shape {arr.shape}")
    return arr


# --------------------------------------------------------------------------- grasp and transport


def grasp_matrix(p_com_grasp: object) -> np.ndarray:
    """Grasp matrix ``G = [[I, 0], [P, I]]`` of seed 000 (eq. after 1), ``P = skew(p)``.

    ``G @ u_s`` turns a wrench applied at the grasp point into the same wrench
    about the CoM (``tau_com = tau + p x f``).

    Args:
        p_com_grasp: vector from the object's CoM to the grasp point, world frame,
            ``(3,)``, m.

    Returns:
        ``(6, 6)``.
    """
    G = np.eye(6)
    G[3:, :3] = skew(_vec(p_com_grasp, 3, "grasp_matrix: p_com_grasp"))
    return G


def grasp_matrix_inv(p_com_grasp: object) -> np.ndarray:
    """Closed-form inverse of :func:`grasp_matrix`: ``[[I, 0], [-P, I]]``, ``(6, 6)``."""
    G = np.eye(6)
    G[3:, :3] = -skew(_vec(p_com_grasp, 3, "grasp_matrix_inv: p_com_grasp"))
    return G


def wrench_about(wrench: object, p_from: object, p_to: object) -> np.ndarray:
    """Move a wrench's reference point: ``tau_to = tau_from + (p_from - p_to) x f``.

    The force is unchanged; the power ``f . v + tau . omega`` against any rigid
    twist is preserved. ``wrench_about(u, p_grasp, p_com) == grasp_matrix(p_grasp -
    p_com) @ u``.

    Args:
        wrench: ``[f; tau]`` with ``tau`` about ``p_from``, ``(6,)``, N and N m.
        p_from: current reference point, ``(3,)``, m (same frame as the wrench).
        p_to: new reference point, ``(3,)``, m.

    Returns:
        ``(6,)``, torque about ``p_to``.
    """
    u = _vec(wrench, 6, "wrench_about: wrench").tolist()
    a = _vec(p_from, 3, "wrench_about: p_from").tolist()
    b = _vec(p_to, 3, "wrench_about: p_to").tolist()
    rx, ry, rz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    fx, fy, fz = u[0], u[1], u[2]
    return np.array(
        [fx, fy, fz, u[3] + ry * fz - rz * fy, u[4] + rz * fx - rx * fz, u[5] + rx * fy - ry * fx]
    )


def wrench_to_frame(wrench: object, R: object) -> np.ndarray:
    """Re-express a wrench in another frame: ``[R f; R tau]`` (same reference point).

    Args:
        wrench: ``[f; tau]`` in frame ``a``, ``(..., 6)``.
        R: ``R_b_a``, rotation from frame ``a`` to frame ``b``, ``(..., 3, 3)``.

    Returns:
        The wrench in frame ``b``, ``(..., 6)``.
    """
    u = np.asarray(wrench, dtype=float)
    Rm = np.asarray(R, dtype=float)
    if u.ndim == 0 or u.shape[-1] != 6:
        raise InputError(f"wrench_to_frame: wrench expected shape (..., 6), got {u.shape}")
    if Rm.ndim < 2 or Rm.shape[-2:] != (3, 3):
        raise InputError(f"wrench_to_frame: R expected shape (..., 3, 3), got {Rm.shape}")
    if u.ndim == 1 and Rm.ndim == 2:
        return np.concatenate([Rm @ u[:3], Rm @ u[3:]])
    f = np.einsum("...ij,...j->...i", Rm, u[..., :3])
    tau = np.einsum("...ij,...j->...i", Rm, u[..., 3:])
    return np.concatenate([f, tau], axis=-1)


def wrench_com_from_sensor(
    wrench_sensor: object,
    R_world_sensor: object,
    p_world_sensor: object,
    p_world_com: object,
) -> np.ndarray:
    """A party's wrench on the object, from sensor coordinates to world-about-CoM.

    Rotates with :func:`wrench_to_frame`, then moves the reference point from the
    sensor origin to the CoM with :func:`wrench_about` (``G u_s`` of seed 000).
    The input must already be the wrench the party applies *on the object*
    (tared and sign-corrected; see the estimator).

    Args:
        wrench_sensor: ``[f; tau]`` in the sensor frame about its origin, ``(6,)``.
        R_world_sensor: sensor orientation, ``(3, 3)``.
        p_world_sensor: sensor origin in the world, ``(3,)``, m.
        p_world_com: object CoM in the world, ``(3,)``, m.

    Returns:
        ``(6,)``, world frame, torque about the CoM.
    """
    u_world = wrench_to_frame(_vec(wrench_sensor, 6, "wrench_com_from_sensor"), R_world_sensor)
    return wrench_about(u_world, p_world_sensor, p_world_com)


# --------------------------------------------------------------------------- eq. 2-7


@dataclass(frozen=True, eq=False)
class WrenchSplit:
    """One party's wrench split into motion, load and internal parts (eq. 2).

    ``u_mot + u_load + u_int`` equals the party's wrench about the CoM.

    Attributes:
        alpha: load share (eq. 7), in ``[0, 1]``.
        beta_f: share of the object's motion force (eq. 6), in ``[0, 1]``.
        beta_tau: share of the object's motion torque (eq. 6), in ``[0, 1]``.
        u_mot: this party's motion share ``A_mot,i u_mot``, ``(6,)``, N and N m.
        u_load: this party's load share ``A_load,i g_o = [alpha g_f; 0]``, ``(6,)``.
        u_int: internal wrench about the CoM (eq. 2), ``(6,)``.
    """

    alpha: float
    beta_f: float
    beta_tau: float
    u_mot: np.ndarray  # N, N m; (6,)
    u_load: np.ndarray  # N, N m; (6,)
    u_int: np.ndarray  # N, N m; (6,)


@dataclass(frozen=True, eq=False)
class WrenchSplitSeries:
    """:class:`WrenchSplit` of one party at every sample of a recording (eq. 2).

    Row ``i`` of each array is the field of the same name of the per-sample split.

    Attributes:
        alpha: load share (eq. 7), ``(n,)``, in ``[0, 1]`` (NaN where an input is).
        beta_f: share of the object's motion force (eq. 6), ``(n,)``.
        beta_tau: share of the object's motion torque (eq. 6), ``(n,)``.
        u_mot: motion share ``A_mot,i u_mot``, ``(n, 6)``, N and N m.
        u_load: load share ``[alpha g_f; 0]``, ``(n, 6)``.
        u_int: internal wrench about the CoM (eq. 2), ``(n, 6)``.
    """

    alpha: np.ndarray  # -, (n,)
    beta_f: np.ndarray  # -, (n,)
    beta_tau: np.ndarray  # -, (n,)
    u_mot: np.ndarray  # N, N m; (n, 6)
    u_load: np.ndarray  # N, N m; (n, 6)
    u_int: np.ndarray  # N, N m; (n, 6)


def _clamped_ratio(num: float, den: float) -> float:
    """``max(min(num / den, 1), 0)`` (eq. 6-7), defined as 0 when ``den`` ~ 0; NaN stays NaN."""
    if den <= _EPS2:
        return 0.0
    r = num / den
    if r < 0.0:
        return 0.0
    if r > 1.0:
        return 1.0
    return r


def _normalised_pair(a: float, b: float) -> tuple[float, float]:
    """``(a, b) / (a + b)`` with the sum exactly 1, symmetric in ``a, b``; ``(0.5, 0.5)`` if both 0.

    The smaller share is computed by division and the larger as ``1 - smaller``,
    so swapping the inputs swaps the outputs bit for bit and ``x + (1 - x) == 1``
    in floating point.
    """
    s = a + b
    if not s > 0.0:
        return (0.5, 0.5) if s == 0.0 else (s, s)  # s is NaN here: propagate it
    if a <= b:
        a_n = a / s
        return a_n, 1.0 - a_n
    b_n = b / s
    return 1.0 - b_n, b_n


def _shared(a: float, b: float, on_a: bool, on_b: bool) -> tuple[float, float]:
    """Eq. 3 over the parties in contact: the clamped values ``a, b`` made to sum to 1.

    Both in contact: :func:`_normalised_pair`. One in contact: it takes the whole
    share (1, or NaN if its value is NaN) and the other 0. Neither: ``(0, 0)``
    (nobody to share with; eq. 3 cannot hold).
    """
    if on_a and on_b:
        return _normalised_pair(a, b)
    if on_a:
        return (1.0 if a == a else a), 0.0  # a != a: NaN, propagate it
    if on_b:
        return 0.0, (1.0 if b == b else b)
    return 0.0, 0.0


def _assemble(
    u: list[float], bf: float, bt: float, al: float, m: list[float], g: list[float]
) -> WrenchSplit:
    mot = [bf * m[0], bf * m[1], bf * m[2], bt * m[3], bt * m[4], bt * m[5]]
    load = [al * g[0], al * g[1], al * g[2]]
    internal = [
        u[0] - mot[0] - load[0],
        u[1] - mot[1] - load[1],
        u[2] - mot[2] - load[2],
        u[3] - mot[3],
        u[4] - mot[4],
        u[5] - mot[5],
    ]
    flat = np.array(mot + load + [0.0, 0.0, 0.0] + internal)
    flat.flags.writeable = False  # one flag for all three views below (it costs ~0.4 us)
    return WrenchSplit(al, bf, bt, flat[0:6], flat[6:12], flat[12:18])


def _dot3(a: list[float], b: list[float], i: int = 0) -> float:
    return a[i] * b[i] + a[i + 1] * b[i + 1] + a[i + 2] * b[i + 2]


def _check_split_inputs(fn: str, named: dict[str, np.ndarray]) -> None:
    for name, arr in named.items():
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{fn}: {name} expected finite values, got {arr.tolist()}")
    g_o = named["g_o"]
    if float(np.abs(g_o[3:]).max()) > 1e-9 * max(1.0, float(np.abs(g_o[:3]).max())):
        raise InputError(
            f"{fn}: g_o expected zero torque (gravity wrench about the CoM), got {g_o.tolist()}"
        )


def split_wrench(u_i: object, u_mot: object, g_o: object, *, check: bool = False) -> WrenchSplit:
    """Split one party's wrench into motion, load and internal parts (seed 000 eq. 2, 6, 7).

    ``beta_f = clamp(f_i . f_mot / |f_mot|^2)``, ``beta_tau`` likewise with torques
    (eq. 6), each defined as 0 when the object does not move (``|f_mot|`` or
    ``|tau_mot|`` below :data:`MOTION_EPS`). ``alpha = clamp((f_i - beta_f f_mot)
    . g / |g|^2)`` with ``g`` the force part of ``g_o`` (eq. 7), so a lone holder at
    rest gets 1; 0 for a weightless ``g_o``. ``clamp`` is to ``[0, 1]``.
    ``u_int = u_i - A_mot u_mot - A_load g_o`` (eq. 2).

    A quirk of eq. 6, kept as the paper has it: the projection uses the party's
    *whole* force, gravity support included, so a lone holder lowering the object
    (``f_mot`` pointing down) gets ``beta_f = 0`` and ``alpha < 1``.

    Args:
        u_i: the party's wrench on the object about the CoM, world frame
            (``G_i u_s,i``), ``(6,)``, N and N m.
        u_mot: the object's motion wrench (:func:`motion_wrench`), ``(6,)``.
        g_o: the object's gravity wrench (:func:`gravity_wrench`), ``(6,)``.
        check: also verify finite inputs and a zero torque part of ``g_o``.

    Returns:
        The :class:`WrenchSplit`.

    Raises:
        InputError: wrong shapes; with ``check``, non-finite inputs or a ``g_o``
            with torque.
    """
    ua = _vec(u_i, 6, "split_wrench: u_i")
    ma = _vec(u_mot, 6, "split_wrench: u_mot")
    ga = _vec(g_o, 6, "split_wrench: g_o")
    if check:
        _check_split_inputs("split_wrench", {"u_i": ua, "u_mot": ma, "g_o": ga})
    u, m, g = ua.tolist(), ma.tolist(), ga.tolist()
    bf = _clamped_ratio(_dot3(u, m), _dot3(m, m))
    bt = _clamped_ratio(_dot3(u, m, 3), _dot3(m, m, 3))
    r = [u[0] - bf * m[0], u[1] - bf * m[1], u[2] - bf * m[2]]
    al = _clamped_ratio(_dot3(r, g), _dot3(g, g))
    return _assemble(u, bf, bt, al, m, g)


def split_wrench_pair(
    u_g: object,
    u_r: object,
    u_mot: object,
    g_o: object,
    *,
    touching_g: bool = True,
    touching_r: bool = True,
    check: bool = False,
) -> tuple[WrenchSplit, WrenchSplit]:
    """Split the giver's and the receiver's wrenches together so eq. 3-4 hold exactly.

    Rule (seed 000 eq. 3, 6, 7): a party **takes part** when it touches the
    object (``touching_*``) and its wrench is not exactly zero (a contact that
    transmits no force supports nothing). Each party's ``beta_f`` and
    ``beta_tau`` is computed from its own wrench and clamped as in eq. 6
    (:func:`split_wrench`); the clamped values of the parties that take part
    are then divided by their sum, so ``beta_g + beta_r = 1``. Each ``alpha``
    is computed by eq. 7 with the normalised ``beta_f`` and normalised the
    same way.

    A party that does not take part carries no share: its ``alpha``,
    ``beta_f`` and ``beta_tau`` are 0, its motion and load parts are zero and
    its whole wrench (zero, if the contact flag is true to the physics) is
    ``u_int``. The other party, if it takes part, has the whole share (1) by
    eq. 3; if neither does, all shares are 0 and eq. 3 cannot hold (nobody
    holds the object). Normalisation is symmetric: swapping the parties
    (wrenches and flags) swaps the results exactly, and with a party taking
    part the sums are exactly 1 in floating point.

    Degenerate case: when both parties take part and both clamped values are
    0, the split is undefined and each gets 0.5. For the betas this happens
    when the object does not move (the motion wrench is zero, so its split
    carries nothing) or when neither party's force points along the motion
    force. For alpha it happens when neither party holds the object up (it
    rests on something else); 0.5 each keeps eq. 3, and the unsupported
    weight shows in ``u_int_g + u_int_r``. A party without contact or force
    never enters this convention (it used to, and so received a share of the
    motion force and, through eq. 7, a spurious ``alpha`` of a few per cent
    after it had let go).

    Identity: ``u_int_g + u_int_r = (u_g + u_r) - (u_mot + g_o)`` whenever a
    party takes part, and in free fall (nobody does, ``u_mot = -g_o``); zero
    when the parties' total wrench balances the object's dynamics (eq. 1) and
    they are the only support. Internal squeeze appears as ``u_int_g = -u_int_r``.

    Args:
        u_g: giver's wrench on the object about the CoM, world frame, ``(6,)``.
        u_r: receiver's wrench, likewise, ``(6,)``.
        u_mot: the object's motion wrench, ``(6,)``.
        g_o: the object's gravity wrench, ``(6,)``, zero torque part.
        touching_g: the giver's hand touches the object (default: it does).
        touching_r: the receiver's hand touches the object (default: it does).
        check: also verify finite inputs and a zero torque part of ``g_o``.

    Returns:
        ``(split_g, split_r)``.

    Raises:
        InputError: wrong shapes; with ``check``, non-finite inputs or a ``g_o``
            with torque.
    """
    ga_ = _vec(u_g, 6, "split_wrench_pair: u_g")
    ra_ = _vec(u_r, 6, "split_wrench_pair: u_r")
    ma = _vec(u_mot, 6, "split_wrench_pair: u_mot")
    oa = _vec(g_o, 6, "split_wrench_pair: g_o")
    if check:
        _check_split_inputs("split_wrench_pair", {"u_g": ga_, "u_r": ra_, "u_mot": ma, "g_o": oa})
    ug, ur, m, g = ga_.tolist(), ra_.tolist(), ma.tolist(), oa.tolist()
    on_g = bool(touching_g) and any(ug)  # any(): a component != 0 (NaN counts: it shows)
    on_r = bool(touching_r) and any(ur)
    mf2, mt2, g2 = _dot3(m, m), _dot3(m, m, 3), _dot3(g, g)
    bf_g, bf_r = _shared(
        _clamped_ratio(_dot3(ug, m), mf2), _clamped_ratio(_dot3(ur, m), mf2), on_g, on_r
    )
    bt_g, bt_r = _shared(
        _clamped_ratio(_dot3(ug, m, 3), mt2), _clamped_ratio(_dot3(ur, m, 3), mt2), on_g, on_r
    )
    rg = [ug[0] - bf_g * m[0], ug[1] - bf_g * m[1], ug[2] - bf_g * m[2]]
    rr = [ur[0] - bf_r * m[0], ur[1] - bf_r * m[1], ur[2] - bf_r * m[2]]
    al_g, al_r = _shared(
        _clamped_ratio(_dot3(rg, g), g2), _clamped_ratio(_dot3(rr, g), g2), on_g, on_r
    )
    return _assemble(ug, bf_g, bt_g, al_g, m, g), _assemble(ur, bf_r, bt_r, al_r, m, g)


# ------------------------------------------------------------- eq. 2-7, whole recordings


def _dot3_rows(a: np.ndarray, b: np.ndarray, i: int = 0) -> np.ndarray:
    """Row-wise :func:`_dot3`, summed in the same order (bit-identical results)."""
    return a[:, i] * b[:, i] + a[:, i + 1] * b[:, i + 1] + a[:, i + 2] * b[:, i + 2]


def _clamped_ratio_rows(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Element-wise :func:`_clamped_ratio`."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = num / den
    r = np.where(r < 0.0, 0.0, np.where(r > 1.0, 1.0, r))  # NaN fails both: stays NaN
    return np.where(den <= _EPS2, 0.0, r)


def _shared_rows(
    a: np.ndarray, b: np.ndarray, on_a: np.ndarray, on_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Element-wise :func:`_shared`."""
    s = a + b
    a_small = a <= b
    with np.errstate(divide="ignore", invalid="ignore"):
        a_n, b_n = a / s, b / s
    out_a = np.where(s == 0.0, 0.5, np.where(a_small, a_n, 1.0 - b_n))
    out_b = np.where(s == 0.0, 0.5, np.where(a_small, 1.0 - a_n, b_n))
    only_a, only_b = on_a & ~on_b, on_b & ~on_a
    out_a = np.where(only_a, np.where(np.isnan(a), a, 1.0), np.where(on_a, out_a, 0.0))
    out_b = np.where(only_b, np.where(np.isnan(b), b, 1.0), np.where(on_b, out_b, 0.0))
    return out_a, out_b


def _assemble_rows(
    u: np.ndarray, bf: np.ndarray, bt: np.ndarray, al: np.ndarray, m: np.ndarray, g: np.ndarray
) -> WrenchSplitSeries:
    mot = np.hstack((bf[:, None] * m[:, :3], bt[:, None] * m[:, 3:]))
    load = np.zeros_like(mot)
    load[:, :3] = al[:, None] * g[:, :3]
    internal = u - mot
    internal[:, :3] -= load[:, :3]
    return WrenchSplitSeries(al, bf, bt, mot, load, internal)


def _flags(value: object, n: int, where: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype != np.bool_:
        raise InputError(f"{where}: expected a bool or a bool array, got dtype {arr.dtype}")
    if arr.shape not in ((), (n,)):
        raise InputError(f"{where}: expected a bool or shape ({n},), got shape {arr.shape}")
    return np.broadcast_to(arr, (n,))


def split_wrench_pair_series(
    u_g: object,
    u_r: object,
    u_mot: object,
    g_o: object,
    *,
    touching_g: object = True,
    touching_r: object = True,
    check: bool = False,
) -> tuple[WrenchSplitSeries, WrenchSplitSeries]:
    """:func:`split_wrench_pair` of every sample of a recording, in numpy (eq. 2-7).

    Same rule, same degenerate cases and bit-identical numbers as calling
    :func:`split_wrench_pair` row by row (tested), about 20 times faster
    (7 ms against 150 ms for 10 000 samples).

    Args:
        u_g: giver's wrench on the object about the CoM per sample, world frame,
            ``(n, 6)``, N and N m.
        u_r: receiver's wrench, likewise, ``(n, 6)``.
        u_mot: the object's motion wrench per sample, ``(n, 6)``
            (:func:`motion_wrench_series`).
        g_o: the object's gravity wrench, ``(6,)`` (or ``(n, 6)``), zero torque.
        touching_g: the giver's hand touches the object: a bool, or ``(n,)`` bools.
        touching_r: likewise for the receiver.
        check: also verify finite inputs and a zero torque part of ``g_o``.

    Returns:
        ``(split_g, split_r)``, each a :class:`WrenchSplitSeries` of ``n`` rows.

    Raises:
        InputError: wrong or mismatched shapes, contact flags that are not
            bools; with ``check``, non-finite inputs or a ``g_o`` with torque.
    """
    ug = _rows(u_g, 6, "split_wrench_pair_series: u_g")
    n = ug.shape[0]
    ur = _rows(u_r, 6, "split_wrench_pair_series: u_r", n)
    m = _rows(u_mot, 6, "split_wrench_pair_series: u_mot", n)
    g_arr = np.asarray(g_o, dtype=float)
    if g_arr.shape not in ((6,), (n, 6)):
        raise InputError(
            f"split_wrench_pair_series: g_o: expected shape (6,) or ({n}, 6), got {g_arr.shape}"
        )
    g = np.broadcast_to(g_arr, (n, 6))
    on_g = _flags(touching_g, n, "split_wrench_pair_series: touching_g") & np.any(ug != 0.0, axis=1)
    on_r = _flags(touching_r, n, "split_wrench_pair_series: touching_r") & np.any(ur != 0.0, axis=1)
    if check:
        for name, arr in (("u_g", ug), ("u_r", ur), ("u_mot", m), ("g_o", g)):
            bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
            if bad.size:
                raise InputError(
                    f"split_wrench_pair_series: {name} expected finite values, got "
                    f"{bad.size} rows with NaN/inf (first: row {bad[0]}, {arr[bad[0]].tolist()})"
                )
        torque = np.abs(g[:, 3:]).max(axis=1)
        if np.any(torque > 1e-9 * np.maximum(1.0, np.abs(g[:, :3]).max(axis=1))):
            raise InputError(
                "split_wrench_pair_series: g_o expected zero torque (gravity wrench about "
                f"the CoM), got torque up to {float(torque.max()):.3g} N m"
            )
    mf2, mt2, g2 = _dot3_rows(m, m), _dot3_rows(m, m, 3), _dot3_rows(g, g)
    bf_g, bf_r = _shared_rows(
        _clamped_ratio_rows(_dot3_rows(ug, m), mf2),
        _clamped_ratio_rows(_dot3_rows(ur, m), mf2),
        on_g,
        on_r,
    )
    bt_g, bt_r = _shared_rows(
        _clamped_ratio_rows(_dot3_rows(ug, m, 3), mt2),
        _clamped_ratio_rows(_dot3_rows(ur, m, 3), mt2),
        on_g,
        on_r,
    )
    rg = ug[:, :3] - bf_g[:, None] * m[:, :3]
    rr = ur[:, :3] - bf_r[:, None] * m[:, :3]
    al_g, al_r = _shared_rows(
        _clamped_ratio_rows(_dot3_rows(rg, g), g2),
        _clamped_ratio_rows(_dot3_rows(rr, g), g2),
        on_g,
        on_r,
    )
    return _assemble_rows(ug, bf_g, bt_g, al_g, m, g), _assemble_rows(ur, bf_r, bt_r, al_r, m, g)
