"""Spatial math: quaternions, rotation matrices, rotation vectors, skew matrices.

Conventions (said once here, used everywhere in handoverkit):

- **Quaternions are** ``(w, x, y, z)``, scalar first, Hamilton product. Note that
  ``scipy.spatial.transform.Rotation`` uses ``(x, y, z, w)``; MuJoCo uses
  ``(w, x, y, z)`` like us.
- Names say the frames, pytransform3d style: ``q_world_obj`` (or ``R_world_obj``)
  maps coordinates in the object frame to the world frame, and conversions are
  ``<target>_from_<source>`` (``matrix_from_quat``).
- "Axis-angle" in a function name means the *rotation vector* ``axis * angle``,
  shape ``(..., 3)``, rad (pytransform3d's "compact axis-angle"). Explicit
  ``(axis, angle)`` pairs have their own helpers.
- Angular velocities are in the world frame (spatial), so
  ``q_dot = 0.5 * [0, omega_world] * q`` (seed 001 eq. 10 with ``eta / tau``
  the angular velocity).
- ``quat_log`` / ``quat_exp`` are the maps of the orientation DMP (seed 001
  eq. 10-11, after Ude et al.), in the **half-angle** convention::

      log(q) = arccos(w) * u / |u|                   q = (w, u), unit
      exp(r) = (cos|r|, sin|r| * r / |r|)

  so ``2 * quat_log(q)`` is the rotation vector of ``q`` and
  ``quat_exp(0.5 * rotvec)`` its quaternion; eq. 11's ``2 log(g_o * conj(q))``
  is the rotation vector from ``q`` to the goal. ``quat_log`` does *not* pick
  the short way (``q`` and ``-q`` give different logs, as in the paper);
  ``quat_error`` and ``axis_angle_from_quat`` do.

Every function accepts leading batch dimensions (``(..., 4)``, ``(..., 3)``,
``(..., 3, 3)``) and broadcasts where two arrays meet. A single input
(``(4,)``, ``(3,)``, ``(3, 3)``) takes a scalar fast path of a few microseconds,
because these run inside the 1 kHz control loop. Small angles use Taylor
expansions below :data:`SMALL_ANGLE` rad, so nothing divides by zero.

Functions that need a *rotation* quaternion (everything except product,
conjugate and normalise) check that it has unit norm within
:data:`UNIT_TOL` and raise :class:`~handoverkit.errors.InputError` otherwise;
the check is a handful of float operations. NaN fails it too.
"""

from __future__ import annotations

import math

import numpy as np

from handoverkit import jit
from handoverkit.errors import InputError

__all__ = [
    "QUAT_IDENTITY",
    "SMALL_ANGLE",
    "UNIT_TOL",
    "axis_and_angle_from_quat",
    "axis_angle_from_quat",
    "check_unit_quat",
    "cross3",
    "integrate_quat",
    "matrix_from_quat",
    "quat_conj",
    "quat_error",
    "quat_exp",
    "quat_from_axis_and_angle",
    "quat_from_axis_angle",
    "quat_from_matrix",
    "quat_log",
    "quat_mul",
    "quat_normalize",
    "quat_slerp",
    "rotate",
    "skew",
]

SMALL_ANGLE = 1e-8
"""Below this norm (rad, or |u| of a quaternion) Taylor expansions replace divisions."""

UNIT_TOL = 1e-6
"""Default tolerance on ``| |q| - 1 |`` for a quaternion to count as a rotation."""

QUAT_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
"""The identity rotation ``(w, x, y, z)``, read-only."""
QUAT_IDENTITY.flags.writeable = False

_CONJ_SIGN = np.array([1.0, -1.0, -1.0, -1.0])


# --------------------------------------------------------------------------- checks


def _as_array(value: object, last: int, name: str, fn: str) -> np.ndarray:
    """``value`` as a float array whose last axis has length ``last``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            f"{fn}: {name} must be a numeric array of shape (..., {last}), got {value!r}"
        ) from None
    if arr.ndim == 0 or arr.shape[-1] != last:
        raise InputError(f"{fn}: {name} expected shape (..., {last}), got shape {arr.shape}")
    return arr


def _unit_error(fn: str, name: str, norm: object, tol: float) -> InputError:
    norm_arr = np.asarray(norm, dtype=float)
    if not np.all(np.isfinite(norm_arr)):
        return InputError(
            f"{fn}: {name} expected a finite unit quaternion (w, x, y, z), got non-finite values"
        )
    worst = float(norm_arr.flat[np.argmax(np.abs(norm_arr - 1.0))])
    return InputError(
        f"{fn}: {name} expected a unit quaternion (w, x, y, z) with |q| = 1 +- {tol:g}, "
        f"got |q| = {worst!r}; normalise it first (spatial.quat_normalize)"
    )


def _check_unit_n2(n2: float, fn: str, name: str, tol: float = UNIT_TOL) -> None:
    """Fast unit check from the squared norm of a single quaternion (NaN fails)."""
    n = math.sqrt(n2)  # n2 is a sum of squares: NaN or >= 0
    if not abs(n - 1.0) <= tol:  # NaN and inf fail here too
        raise _unit_error(fn, name, n, tol)


def _check_unit_batch(q: np.ndarray, fn: str, name: str, tol: float = UNIT_TOL) -> None:
    norm = np.sqrt(np.sum(q * q, axis=-1))
    if not np.all(np.abs(norm - 1.0) <= tol):
        raise _unit_error(fn, name, norm, tol)


def check_unit_quat(q: object, name: str = "q", tol: float = UNIT_TOL) -> np.ndarray:
    """Return ``q`` as a float array after checking it is a unit quaternion.

    Args:
        q: quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.
        name: what to call ``q`` in the error message (e.g. ``"Command.q_world_ee"``).
        tol: allowed ``| |q| - 1 |``.

    Returns:
        ``q`` as a float array, shape ``(..., 4)`` (not copied when already float).

    Raises:
        InputError: wrong shape, non-finite values, or a norm off by more than ``tol``.
    """
    arr = _as_array(q, 4, name, "check_unit_quat")
    _check_unit_batch(arr, "check_unit_quat", name, tol)
    return arr


# --------------------------------------------------------------------------- algebra


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors, ``(3,)``: a fast path for the 1 kHz loop.

    ``numpy.cross`` handles arbitrary axes and costs tens of microseconds per
    call on single vectors; this costs about one. Batches: use ``numpy.cross``.
    """
    a0, a1, a2 = a[0], a[1], a[2]
    b0, b1, b2 = b[0], b[1], b[2]
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def skew(v: object) -> np.ndarray:
    """Cross-product (skew-symmetric) matrix: ``skew(v) @ w == cross(v, w)``.

    Args:
        v: vector(s), shape ``(..., 3)``.

    Returns:
        Shape ``(..., 3, 3)``.
    """
    v = _as_array(v, 3, "v", "skew")
    if v.ndim == 1:
        x, y, z = v.tolist()
        return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out = np.zeros((*v.shape, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1] = -z
    out[..., 0, 2] = y
    out[..., 1, 0] = z
    out[..., 1, 2] = -x
    out[..., 2, 0] = -y
    out[..., 2, 1] = x
    return out


def quat_mul(q1: object, q2: object) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (apply ``q2`` first, then ``q1``).

    Pure algebra: works for non-unit quaternions and does not check norms.

    Args:
        q1: shape ``(..., 4)``.
        q2: shape ``(..., 4)``, broadcast against ``q1``.

    Returns:
        Shape ``(..., 4)``.
    """
    q1 = _as_array(q1, 4, "q1", "quat_mul")
    q2 = _as_array(q2, 4, "q2", "quat_mul")
    if q1.ndim == 1 and q2.ndim == 1:
        w1, x1, y1, z1 = q1.tolist()
        w2, x2, y2, z2 = q2.tolist()
        return np.array(
            [
                w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            ]
        )
    w1, x1, y1, z1 = np.moveaxis(q1, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q2, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conj(q: object) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)``; the inverse rotation for a unit quaternion.

    Args:
        q: shape ``(..., 4)``.

    Returns:
        Shape ``(..., 4)``.
    """
    return _as_array(q, 4, "q", "quat_conj") * _CONJ_SIGN


def quat_normalize(q: object) -> np.ndarray:
    """Scale ``q`` to unit norm.

    Args:
        q: shape ``(..., 4)``.

    Returns:
        Shape ``(..., 4)``, each row of unit norm (sign kept).

    Raises:
        InputError: a zero or non-finite quaternion (it has no direction).
    """
    q = _as_array(q, 4, "q", "quat_normalize")
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (0.0 < n < math.inf):
            raise InputError(
                f"quat_normalize: expected a finite non-zero quaternion (w, x, y, z), got {q!r}"
            )
        return q / n
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    if not np.all((n > 0.0) & np.isfinite(n)):
        raise InputError(
            "quat_normalize: expected finite non-zero quaternions (w, x, y, z), "
            f"got {int(np.sum(~((n > 0.0) & np.isfinite(n))))} zero or non-finite of "
            f"{n.size}"
        )
    return q / n


# --------------------------------------------------------------------------- log / exp


def _log_factor(n: float, w: float) -> float:
    """``atan2(n, w) / n`` with its small-``n`` limit (scalar)."""
    if n >= SMALL_ANGLE:
        return math.atan2(n, w) / n
    if w > 0.0:
        return 1.0 / w  # atan(n/w)/n = 1/w - n^2/(3 w^3) + ...; the n^2 term is < 1e-16
    if n > 0.0:
        return math.atan2(n, w) / n  # angle near pi: the axis still comes from u
    return math.nan  # w = -1, u = 0: handled by the caller


@jit.njit
def quat_error_scalars(
    w1: float, x1: float, y1: float, z1: float, w2: float, x2: float, y2: float, z2: float
) -> tuple[bool, float, float, float]:
    """:func:`quat_error` of ``q_target = (w1, x1, y1, z1)`` and ``q = (w2, ...)``, for kernels.

    The scalar path of :func:`quat_error` (``e = q_target * conj(q)``, the
    short-way flip, ``2 log``), compiled: :func:`quat_error` and the compiled
    kernels (the impedance law, the simulated person's arm) share it. Returns ``(ok, ex, ey,
    ez)``; ``ok`` is false (and the vector meaningless) when a quaternion is
    not finite or not unit within ``UNIT_TOL`` of norm 1: the caller then
    runs its reference, which raises the error.
    """
    if not abs(math.sqrt(w1 * w1 + x1 * x1 + y1 * y1 + z1 * z1) - 1.0) <= UNIT_TOL:
        return False, 0.0, 0.0, 0.0
    if not abs(math.sqrt(w2 * w2 + x2 * x2 + y2 * y2 + z2 * z2) - 1.0) <= UNIT_TOL:
        return False, 0.0, 0.0, 0.0
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    x = -w1 * x2 + x1 * w2 - y1 * z2 + z1 * y2
    y = -w1 * y2 + x1 * z2 + y1 * w2 - z1 * x2
    z = -w1 * z2 - x1 * y2 + y1 * x2 + z1 * w2
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n >= SMALL_ANGLE:
        f = math.atan2(n, w) / n
    elif w > 0.0:
        f = 1.0 / w
    elif n > 0.0:
        f = math.atan2(n, w) / n
    else:  # a zero quaternion (the unit checks exclude it)
        return False, 0.0, 0.0, 0.0
    f = 2.0 * f
    return True, f * x, f * y, f * z


jit.on_warm_up(lambda: quat_error_scalars(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))


def quat_log(q: object) -> np.ndarray:
    """Logarithmic map of a unit quaternion, seed 001 (eq. 11), half-angle convention.

    ``log(q) = arccos(w) * u / |u|`` for ``q = (w, u)``, computed as
    ``atan2(|u|, w) * u / |u|`` (equal for unit ``q``, accurate near identity).
    The norm of the result is half the rotation angle, in ``[0, pi]``;
    ``2 * quat_log(q)`` is the rotation vector. No short-way sign flip: ``q`` with
    ``w < 0`` gives a half-angle above ``pi/2``. ``q = (-1, 0, 0, 0)`` (half-angle
    ``pi``, axis undefined) returns ``(pi, 0, 0)``.

    Args:
        q: unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.

    Returns:
        Shape ``(..., 3)``, rad.

    Raises:
        InputError: wrong shape, non-finite or non-unit ``q``.
    """
    q = _as_array(q, 4, "q", "quat_log")
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        n2 = x * x + y * y + z * z
        _check_unit_n2(w * w + n2, "quat_log", "q")
        n = math.sqrt(n2)
        if n == 0.0 and w < 0.0:
            return np.array([math.pi, 0.0, 0.0])
        f = _log_factor(n, w)
        return np.array([f * x, f * y, f * z])
    _check_unit_batch(q, "quat_log", "q")
    w = q[..., 0]
    u = q[..., 1:]
    n_u = np.sqrt(np.sum(u * u, axis=-1))
    small = (n_u < SMALL_ANGLE) & (w > 0.0)
    # The inner wheres keep every division safe, so no errstate is needed.
    f_u = np.where(
        small, 1.0 / np.where(small, w, 1.0), np.arctan2(n_u, w) / np.where(n_u > 0, n_u, 1)
    )
    out = f_u[..., None] * u
    flip = (n_u == 0.0) & (w < 0.0)
    if np.any(flip):
        out[flip] = (math.pi, 0.0, 0.0)
    return out


def quat_exp(v: object) -> np.ndarray:
    """Exponential map, seed 001 (eq. 10-11), half-angle convention.

    ``exp(v) = (cos|v|, sin|v| * v / |v|)``: a unit quaternion rotating by
    ``2 |v|`` about ``v / |v|``; ``quat_log(quat_exp(v)) == v`` for ``|v| < pi``.
    ``sin|v| / |v|`` uses its Taylor series below :data:`SMALL_ANGLE`.

    Args:
        v: half-angle vector(s), shape ``(..., 3)``, rad.

    Returns:
        Unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.
    """
    v = _as_array(v, 3, "v", "quat_exp")
    if v.ndim == 1:
        x, y, z = v.tolist()
        n = math.sqrt(x * x + y * y + z * z)
        s = math.sin(n) / n if n >= SMALL_ANGLE else 1.0 - n * n / 6.0
        return np.array([math.cos(n), s * x, s * y, s * z])
    n = np.sqrt(np.sum(v * v, axis=-1))
    small = n < SMALL_ANGLE
    n_safe = np.where(small, 1.0, n)
    s = np.where(small, 1.0 - n * n / 6.0, np.sin(n) / n_safe)
    return np.concatenate([np.cos(n)[..., None], s[..., None] * v], axis=-1)


def quat_error(q_target: object, q: object) -> np.ndarray:
    """Rotation vector that takes ``q`` to ``q_target``, the short way.

    ``2 * log(e)`` with ``e = q_target * conj(q)`` flipped to ``w >= 0``, so the
    angle is in ``[0, pi]``; the orientation error of an impedance controller
    (seed 001 eq. 2-4) and the goal term of the orientation DMP (eq. 11).
    Both quaternions are world-from-body, so the vector is in the world frame.

    Args:
        q_target: unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.
        q: unit quaternion(s), shape ``(..., 4)``, broadcast against ``q_target``.

    Returns:
        Rotation vector(s) ``axis * angle``, shape ``(..., 3)``, rad.

    Raises:
        InputError: wrong shape, non-finite or non-unit input.
    """
    qt = _as_array(q_target, 4, "q_target", "quat_error")
    qc = _as_array(q, 4, "q", "quat_error")
    if qt.ndim == 1 and qc.ndim == 1:
        w1, x1, y1, z1 = qt.tolist()
        w2, x2, y2, z2 = qc.tolist()
        ok, ex, ey, ez = quat_error_scalars(w1, x1, y1, z1, w2, x2, y2, z2)
        if not ok:  # name the quaternion that is not unit
            _check_unit_n2(w1 * w1 + x1 * x1 + y1 * y1 + z1 * z1, "quat_error", "q_target")
            _check_unit_n2(w2 * w2 + x2 * x2 + y2 * y2 + z2 * z2, "quat_error", "q")
        return np.array([ex, ey, ez])
    _check_unit_batch(qt, "quat_error", "q_target")
    _check_unit_batch(qc, "quat_error", "q")
    return _rotvec_short(quat_mul(qt, quat_conj(qc)))


def _rotvec_short(q: np.ndarray) -> np.ndarray:
    """Rotation vector of unit ``q`` (batch), the short way; no unit check."""
    q = np.where(q[..., :1] < 0.0, -q, q)
    w = q[..., 0]
    u = q[..., 1:]
    n = np.sqrt(np.sum(u * u, axis=-1))
    small = n < SMALL_ANGLE  # w > 0 here, w ~ 1
    f = np.where(
        small, 2.0 / np.where(small, w, 1.0), 2.0 * np.arctan2(n, w) / np.where(small, 1.0, n)
    )
    return f[..., None] * u


# --------------------------------------------------------------------------- conversions


def matrix_from_quat(q: object) -> np.ndarray:
    """Rotation matrix of a unit quaternion.

    Args:
        q: unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.

    Returns:
        Shape ``(..., 3, 3)``; ``matrix_from_quat(q) @ v == rotate(q, v)``.

    Raises:
        InputError: wrong shape, non-finite or non-unit ``q``.
    """
    q = _as_array(q, 4, "q", "matrix_from_quat")
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        _check_unit_n2(w * w + x * x + y * y + z * z, "matrix_from_quat", "q")
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz = x * y, x * z, y * z
        wx, wy, wz = w * x, w * y, w * z
        return np.array(
            [
                [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
                [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
                [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
            ]
        )
    _check_unit_batch(q, "matrix_from_quat", "q")
    w, x, y, z = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_from_matrix(R: object, check: bool = True, tol: float = 1e-6) -> np.ndarray:
    """Unit quaternion of a rotation matrix (Shepperd's method).

    Picks the largest of ``trace, R00, R11, R22`` as the pivot, so no division
    by a small number happens for any rotation (including 180 degree turns).

    Args:
        R: rotation matrix / matrices, shape ``(..., 3, 3)``.
        check: verify ``R @ R.T == I`` within ``tol`` and ``det R > 0``.
        tol: tolerance of that check.

    Returns:
        Unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``, with ``w >= 0``.

    Raises:
        InputError: wrong shape, non-finite, or (with ``check``) not a rotation.
    """
    try:
        R = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            f"quat_from_matrix: R must be a numeric (..., 3, 3) array, got {R!r}"
        ) from None
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise InputError(f"quat_from_matrix: R expected shape (..., 3, 3), got shape {R.shape}")
    if R.ndim == 2:
        rows = R.tolist()
        if check:
            _check_rotation_single(rows, tol)
        return _quat_from_rows(rows)
    if R.size == 0:
        return np.zeros((*R.shape[:-2], 4))
    if check:
        if not np.all(np.isfinite(R)):
            raise InputError("quat_from_matrix: R expected finite values, got non-finite")
        err = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max()
        det = np.sum(R[..., 0, :] * np.cross(R[..., 1, :], R[..., 2, :]), axis=-1)
        if not (err <= tol and np.all(det > 0.0)):
            raise _not_rotation(float(err), float(np.min(det)), tol)
    r00, r11, r22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    r01, r02, r10 = R[..., 0, 1], R[..., 0, 2], R[..., 1, 0]
    r12, r20, r21 = R[..., 1, 2], R[..., 2, 0], R[..., 2, 1]
    t = r00 + r11 + r22
    pivot = np.argmax(np.stack([t, r00, r11, r22], axis=-1), axis=-1)
    s0 = 2.0 * np.sqrt(np.maximum(1.0 + t, 0.0))
    s1 = 2.0 * np.sqrt(np.maximum(1.0 + r00 - r11 - r22, 0.0))
    s2 = 2.0 * np.sqrt(np.maximum(1.0 - r00 + r11 - r22, 0.0))
    s3 = 2.0 * np.sqrt(np.maximum(1.0 - r00 - r11 + r22, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        cands = np.stack(
            [
                np.stack([0.25 * s0, (r21 - r12) / s0, (r02 - r20) / s0, (r10 - r01) / s0], -1),
                np.stack([(r21 - r12) / s1, 0.25 * s1, (r01 + r10) / s1, (r02 + r20) / s1], -1),
                np.stack([(r02 - r20) / s2, (r01 + r10) / s2, 0.25 * s2, (r12 + r21) / s2], -1),
                np.stack([(r10 - r01) / s3, (r02 + r20) / s3, (r12 + r21) / s3, 0.25 * s3], -1),
            ],
            axis=-2,
        )
    q = np.take_along_axis(cands, pivot[..., None, None], axis=-2)[..., 0, :]
    q = np.where(q[..., :1] < 0.0, -q, q)
    return q / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))


def _not_rotation(err: float, det: float, tol: float) -> InputError:
    return InputError(
        "quat_from_matrix: R expected a rotation matrix (R R^T = I within "
        f"{tol:g}, det > 0), got max |R R^T - I| = {err:.3g}, det = {det:.3g}"
    )


def _check_rotation_single(rows: list[list[float]], tol: float) -> None:
    """Finite, orthonormal within ``tol`` and ``det > 0``, for one matrix as nested lists."""
    if not all(math.isfinite(v) for row in rows for v in row):
        raise InputError("quat_from_matrix: R expected finite values, got non-finite")
    (a, b, c), (d, e, f), (g, h, k) = rows
    err = max(
        abs(a * a + b * b + c * c - 1.0),
        abs(d * d + e * e + f * f - 1.0),
        abs(g * g + h * h + k * k - 1.0),
        abs(a * d + b * e + c * f),
        abs(a * g + b * h + c * k),
        abs(d * g + e * h + f * k),
    )
    det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)
    if not (err <= tol and det > 0.0):
        raise _not_rotation(err, det, tol)


def _quat_from_rows(rows: list[list[float]]) -> np.ndarray:
    """Shepperd's method on one matrix given as nested lists; ``w >= 0``."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    t = r00 + r11 + r22
    if t >= r00 and t >= r11 and t >= r22:
        s = 2.0 * math.sqrt(max(1.0 + t, 0.0))
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 - r00 + r11 - r22, 0.0))
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 - r00 - r11 + r22, 0.0))
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return np.array([w / n, x / n, y / n, z / n])


def axis_angle_from_quat(q: object) -> np.ndarray:
    """Rotation vector ``axis * angle`` of a unit quaternion, the short way.

    ``2 * quat_log(q)`` after flipping ``q`` to ``w >= 0``; the angle (the norm)
    is in ``[0, pi]`` and ``q``, ``-q`` give the same vector.

    Args:
        q: unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.

    Returns:
        Shape ``(..., 3)``, rad.

    Raises:
        InputError: wrong shape, non-finite or non-unit ``q``.
    """
    q = _as_array(q, 4, "q", "axis_angle_from_quat")
    if q.ndim == 1:
        w, x, y, z = q.tolist()
        n2 = x * x + y * y + z * z
        _check_unit_n2(w * w + n2, "axis_angle_from_quat", "q")
        if w < 0.0:
            w, x, y, z = -w, -x, -y, -z
        f = 2.0 * _log_factor(math.sqrt(n2), w)
        return np.array([f * x, f * y, f * z])
    _check_unit_batch(q, "axis_angle_from_quat", "q")
    return _rotvec_short(q)


def quat_from_axis_angle(rotvec: object) -> np.ndarray:
    """Unit quaternion of a rotation vector ``axis * angle``: ``quat_exp(rotvec / 2)``.

    Args:
        rotvec: shape ``(..., 3)``, rad.

    Returns:
        Shape ``(..., 4)``; ``w >= 0`` when ``|rotvec| <= pi``.
    """
    return quat_exp(0.5 * _as_array(rotvec, 3, "rotvec", "quat_from_axis_angle"))


def axis_and_angle_from_quat(q: object) -> tuple[np.ndarray, np.ndarray]:
    """Unit axis and angle of a unit quaternion, the short way.

    Args:
        q: unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.

    Returns:
        ``(axis, angle)``: axis shape ``(..., 3)`` of unit norm, angle shape ``(...)``
        in ``[0, pi]`` rad. For a rotation smaller than :data:`SMALL_ANGLE` the
        axis is undefined and returned as ``(1, 0, 0)``.
    """
    rotvec = axis_angle_from_quat(q)
    angle = np.sqrt(np.sum(rotvec * rotvec, axis=-1))
    small = angle < SMALL_ANGLE
    axis = rotvec / np.where(small, 1.0, angle)[..., None]
    axis = np.where(small[..., None], np.array([1.0, 0.0, 0.0]), axis)
    return axis, angle


def quat_from_axis_and_angle(axis: object, angle: object) -> np.ndarray:
    """Unit quaternion rotating by ``angle`` about ``axis``.

    Args:
        axis: rotation axis, shape ``(..., 3)``; normalised here, must be non-zero.
        angle: rad, shape ``(...)``, broadcast against ``axis``.

    Returns:
        Shape ``(..., 4)``.

    Raises:
        InputError: zero or non-finite axis.
    """
    axis = _as_array(axis, 3, "axis", "quat_from_axis_and_angle")
    n = np.sqrt(np.sum(axis * axis, axis=-1, keepdims=True))
    if not np.all((n > 0.0) & np.isfinite(n)):
        raise InputError("quat_from_axis_and_angle: axis expected a finite non-zero vector")
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis / n], axis=-1)


# --------------------------------------------------------------------------- motion


def integrate_quat(q: object, omega_world: object, dt_s: float) -> np.ndarray:
    """One exact step of ``q_dot = 0.5 * [0, omega_world] * q`` (seed 001 eq. 10).

    ``q_next = exp(0.5 * dt_s * omega_world) * q`` is exact for an angular velocity
    constant over the step; the result is renormalised to stop round-off drift.

    Args:
        q: unit quaternion(s) world-from-body ``(w, x, y, z)``, shape ``(..., 4)``.
        omega_world: angular velocity in the world frame, shape ``(..., 3)``, rad/s.
        dt_s: step, s.

    Returns:
        Shape ``(..., 4)``, unit norm.

    Raises:
        InputError: wrong shape, non-finite or non-unit ``q``.
    """
    qa = _as_array(q, 4, "q", "integrate_quat")
    om = _as_array(omega_world, 3, "omega_world", "integrate_quat")
    if qa.ndim == 1 and om.ndim == 1:
        w2, x2, y2, z2 = qa.tolist()
        _check_unit_n2(w2 * w2 + x2 * x2 + y2 * y2 + z2 * z2, "integrate_quat", "q")
        h = 0.5 * dt_s
        x, y, z = om.tolist()
        x, y, z = h * x, h * y, h * z
        n = math.sqrt(x * x + y * y + z * z)
        s = math.sin(n) / n if n >= SMALL_ANGLE else 1.0 - n * n / 6.0
        w1, x1, y1, z1 = math.cos(n), s * x, s * y, s * z
        w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
        x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
        y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
        z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
        inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        return np.array([w * inv, x * inv, y * inv, z * inv])
    _check_unit_batch(qa, "integrate_quat", "q")
    out = quat_mul(quat_exp(0.5 * float(dt_s) * om), qa)
    return out / np.sqrt(np.sum(out * out, axis=-1, keepdims=True))


def quat_slerp(q0: object, q1: object, s: object) -> np.ndarray:
    """Spherical linear interpolation from ``q0`` (``s = 0``) to ``q1`` (``s = 1``).

    Takes the short way (``q1`` is flipped when ``q0 . q1 < 0``), computed as
    ``q0 * exp(s * log(conj(q0) * q1))``, which stays accurate for nearly
    equal quaternions.

    Args:
        q0: unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.
        q1: unit quaternion(s), shape ``(..., 4)``.
        s: interpolation parameter(s), shape ``(...)``; values outside ``[0, 1]``
            extrapolate along the same geodesic.

    Returns:
        Shape ``(..., 4)``, unit norm.

    Raises:
        InputError: wrong shape, non-finite or non-unit input.
    """
    a = _as_array(q0, 4, "q0", "quat_slerp")
    b = _as_array(q1, 4, "q1", "quat_slerp")
    s_arr = np.asarray(s, dtype=float)
    if a.ndim == 1 and b.ndim == 1 and s_arr.ndim == 0:
        _check_unit_n2(float(a @ a), "quat_slerp", "q0")
        _check_unit_n2(float(b @ b), "quat_slerp", "q1")
        rel = quat_mul(quat_conj(a), b)
        if rel[0] < 0.0:
            rel = -rel
        return quat_mul(a, quat_exp(float(s_arr) * quat_log(rel / math.sqrt(float(rel @ rel)))))
    _check_unit_batch(a, "quat_slerp", "q0")
    _check_unit_batch(b, "quat_slerp", "q1")
    rel = quat_mul(quat_conj(a), b)
    rel = np.where(rel[..., :1] < 0.0, -rel, rel)
    half = quat_log(rel / np.sqrt(np.sum(rel * rel, axis=-1, keepdims=True)))
    return quat_mul(a, quat_exp(s_arr[..., None] * half))


def rotate(q: object, v: object) -> np.ndarray:
    """Rotate vector(s) ``v`` by unit quaternion(s) ``q``: ``q * (0, v) * conj(q)``.

    Args:
        q: unit quaternion(s) ``(w, x, y, z)``, shape ``(..., 4)``.
        v: vector(s), shape ``(..., 3)``, broadcast against ``q``.

    Returns:
        Shape ``(..., 3)``.

    Raises:
        InputError: wrong shape, non-finite or non-unit ``q``.
    """
    qa = _as_array(q, 4, "q", "rotate")
    va = _as_array(v, 3, "v", "rotate")
    if qa.ndim == 1 and va.ndim == 1:
        w, x, y, z = qa.tolist()
        _check_unit_n2(w * w + x * x + y * y + z * z, "rotate", "q")
        a, b, c = va.tolist()
        # t = 2 u x v ; v' = v + w t + u x t
        tx, ty, tz = 2.0 * (y * c - z * b), 2.0 * (z * a - x * c), 2.0 * (x * b - y * a)
        return np.array(
            [
                a + w * tx + (y * tz - z * ty),
                b + w * ty + (z * tx - x * tz),
                c + w * tz + (x * ty - y * tx),
            ]
        )
    _check_unit_batch(qa, "rotate", "q")
    u = qa[..., 1:]
    t = 2.0 * np.cross(u, va)
    return va + qa[..., :1] * t + np.cross(u, t)
