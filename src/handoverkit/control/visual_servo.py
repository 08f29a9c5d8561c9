"""Position-based visual servoing on 3-D feature points, with an EKF on the object's velocity.

Seed 004 II-B (eq. 4-15). The eye-in-hand camera sees ``N`` keypoints of the
object as 3-D points ``s_i`` in the camera frame (m), stacked as ``s = [s_1;
...; s_N]``, shape ``(3N,)``; ``s*`` holds the same points where the camera
should see them at the grasp. The camera moves with the *body* twist ``v =
[v; omega]`` (the camera origin's velocity and the angular velocity, both in
the camera frame, m/s and rad/s). A point fixed in the world then moves in
the camera frame as ``s_i_dot = -v - omega x s_i = -v + S(s_i) omega``,
which is eq. 4-5::

    s_dot = L(s) v,    L(s) = [-I_3  S(s_1); ...; -I_3  S(s_N)]    (3N, 6)   (4)-(5)
    s_dot = S_bar^T(omega) s - v_bar,    S_bar = I_N (x) S,  v_bar = 1_N (x) v  (6)

With ``v`` held over a sampling interval ``T`` eq. 6 is linear, and its exact
sampled form is::

    s_{k+1} = exp(-S_bar(omega) T) s_k - P(omega) v_bar                       (7)
            = s_k + P(omega) L(s_k) v_k                                       (8)
    P(omega) = int_0^T exp(-S_bar(omega) sigma) d sigma                      (9)

Eq. 8 is not a truncation of eq. 7: ``P S = I - exp(-S T)``, so the two are
the same map (tested). Per point, with ``theta = |omega|``, ``phi = theta T``
and ``S = S(omega)`` (Rodrigues; the integral term by term)::

    exp(-S T) = I - c S + d S^2,   c = sin(phi) / theta,  d = (1 - cos(phi)) / theta^2
    P(omega)  = T I - d S + b S^2, b = (phi - sin(phi)) / theta^3

The coefficients are power series in ``phi^2`` below ``phi = 1`` (no
cancellation, exact at ``omega = 0`` where ``P = T I``) and the closed forms
above it. :func:`feature_rotation_matrix` and :func:`feature_step_matrix` are
the two matrices; :func:`predict_features` is eq. 7; it equals the rigid
motion of the points seen from a camera moving with a constant twist
(tested against ``scipy.linalg.expm`` of the twist and against a fine
integration of eq. 6).

**The disturbance.** A moving object adds the disturbance twist ``v_d`` (eq.
10): the plant moves with ``v = v_c + v_d``, ``v_c`` the camera command. An
object translating at ``u`` and turning at ``omega_o`` about the camera origin
(both in the camera frame) looks like the camera moving the other way: ``v_d =
-[u; omega_o]``. :class:`VisualServoEKF` estimates ``v_d`` with the model of
eq. 11-13, state ``x = [s; v_d]``, ``(3N + 6,)``::

    v_d,k+1 = v_d,k + nu_k                                   nu ~ N(0, N)    (11)
    s_k+1   = f(s_k, v_c,k + v_d,k) + eta_k  (eq. 7)         eta ~ N(0, H)   (12)
    y_k     = s_k + chi_k                                    chi ~ N(0, X)   (13)

``f`` is the exact model (eq. 7). Its Jacobians are analytic: ``df/ds = I_N
(x) exp(-S T)``, ``-1_N (x) P`` for the linear part of ``v`` and ``df/domega``
from the derivatives of ``c, d, b`` with respect to ``theta^2`` (series below
``phi = 1`` too); :func:`feature_model_jacobians` returns them and the tests
compare them with central differences. ``v_d`` lives in the camera frame: an
object moving at a constant velocity in the world is constant there only
while the camera does not turn, one more reason the model is a random walk.
With the Table I covariances the estimate is deliberately smooth: from the
filter's steady covariance, a step of ``v_d`` is half estimated after about
0.2 s and 90 % after about 2.6 s, at 60 Hz and at 1 kHz alike.

**The control law** (:class:`VisualServoController`)::

    v_c  = -v_d_hat + v_cl                                                   (14)
    v_cl = -lambda L^+(s_k) e_k,   e_k = s_k - s*                            (15)

``L^+`` is the Moore-Penrose pseudo-inverse; ``L`` has full column rank for
three or more non-collinear points. With a static object and ``v_c = v_cl``
held over ``T``, a target that is a pure translation of the features gives
exactly ``e_{k+1} = (1 - lambda T) e_k`` (``P = T I`` when ``omega = 0``): the
loop decays geometrically with ratio ``1 - lambda T``, not ``exp(-lambda T)``;
for a general displacement that is the asymptotic ratio. Without the
estimate, an object translating at a constant ``v_d = [v_dl; 0]`` leaves the
steady error ``e_i = -v_dl / lambda`` on every point (``v_cl = -v_d``, and ``1_N
(x) v_dl`` lies in the range of ``L``), proportional to ``|v_d| / lambda``;
with it the error goes to zero (``tests/test_visual_servo.py``).

**Order of a tick**, as we read the block scheme of Fig. 3 (the figure itself
is not in the text we have): the measurement ``y_k`` arrives; the filter
predicts from ``k-1`` with the command ``v_c,k-1`` that was held over the last
interval, then corrects with ``y_k`` (:meth:`VisualServoEKF.update`); the
command ``v_c,k`` of eq. 14 uses that corrected ``v_d_hat,k|k`` and the measured
``s_k`` in eq. 15.

Defaults are seed 004 Table I: ``lambda = 0.8``, ``eps_vs = 0.0075`` (the VS
accuracy: the grasp location is reached when ``|e| < eps_vs``, Section III-A),
``N = diag(5 I_3, 20 I_3) 1e-7``, ``H = 1e-7 I_3N``, ``X = 1e-7 I_3N``. The
paper does not say at which rate ``T`` the covariances were tuned (its camera
runs at 60 Hz, its robot at 1 kHz); they are used here as per-step
covariances at whatever ``T`` the filter is stepped. The initial covariance
of ``v_d`` is not in the paper (:attr:`VisualServoParams.initial_cov_vd`).

:func:`twist_world_from_camera` expresses the camera-frame command as the
world-frame twist of a point on the hand (the TCP), which is what
``Command.twist_target`` of the impedance law takes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from handoverkit.errors import ConfigError, InputError, require_time_step
from handoverkit.spatial import cross3, matrix_from_quat, skew

__all__ = [
    "VisualServoCommand",
    "VisualServoController",
    "VisualServoEKF",
    "VisualServoParams",
    "feature_model_jacobians",
    "feature_rotation_matrix",
    "feature_step_matrix",
    "interaction_matrix",
    "predict_features",
    "twist_world_from_camera",
]

_I3 = np.eye(3)
_I3.flags.writeable = False
_SKEW_BASIS = skew(np.eye(3)).reshape(3, 9)
"""``skew`` is linear: ``skew(r).reshape(n, 9) == r @ _SKEW_BASIS`` for points ``r`` ``(n, 3)``."""
_SKEW_BASIS.flags.writeable = False

# --------------------------------------------------------------------------- coefficients

_SERIES_TERMS = 10
"""Terms of the series in ``x = phi^2`` used below ``phi = 1``; the first left out is
below ``1 / 21! ~ 2e-20`` of the leading one."""


def _series(m: int) -> tuple[float, ...]:
    """Coefficients of ``F_m(x) = sum_k (-x)^k / (2k + m)!``."""
    return tuple((-1.0) ** k / math.factorial(2 * k + m) for k in range(_SERIES_TERMS))


def _series_derivative(m: int) -> tuple[float, ...]:
    """Coefficients of ``F_m'(x) = sum_{k>=1} k (-1)^k x^(k-1) / (2k + m)!``."""
    return tuple(k * (-1.0) ** k / math.factorial(2 * k + m) for k in range(1, _SERIES_TERMS + 1))


_C0, _D0, _B0 = _series(1), _series(2), _series(3)  # sin(p)/p, (1-cos p)/p^2, (p-sin p)/p^3
_C1, _D1, _B1 = _series_derivative(1), _series_derivative(2), _series_derivative(3)


def _horner(coeffs: tuple[float, ...], x: float) -> float:
    acc = 0.0
    for a in reversed(coeffs):
        acc = acc * x + a
    return acc


def _coefficients(theta_sq: float, dt_s: float) -> tuple[float, float, float]:
    """``(c, d, b)`` of ``exp(-S T) = I - c S + d S^2`` and ``P = T I - d S + b S^2``."""
    x = theta_sq * dt_s * dt_s  # phi^2
    if x < 1.0:
        c0, d0, b0 = _horner(_C0, x), _horner(_D0, x), _horner(_B0, x)
    else:
        phi = math.sqrt(x)
        sin_phi = math.sin(phi)
        one_minus_cos = 2.0 * math.sin(0.5 * phi) ** 2
        c0, d0, b0 = sin_phi / phi, one_minus_cos / x, (phi - sin_phi) / (phi * x)
    return dt_s * c0, dt_s * dt_s * d0, dt_s**3 * b0


def _coefficient_derivatives(theta_sq: float, dt_s: float) -> tuple[float, float, float]:
    """Derivatives of ``(c, d, b)`` with respect to ``theta^2``."""
    x = theta_sq * dt_s * dt_s
    if x < 1.0:
        c1, d1, b1 = _horner(_C1, x), _horner(_D1, x), _horner(_B1, x)
    else:
        phi = math.sqrt(x)
        sin_phi, cos_phi = math.sin(phi), math.cos(phi)
        one_minus_cos = 2.0 * math.sin(0.5 * phi) ** 2
        c1 = (phi * cos_phi - sin_phi) / (2.0 * phi * x)
        d1 = (phi * sin_phi - 2.0 * one_minus_cos) / (2.0 * x * x)
        b1 = (phi * one_minus_cos - 3.0 * (phi - sin_phi)) / (2.0 * phi * x * x)
    t2 = dt_s * dt_s
    return dt_s * t2 * c1, t2 * t2 * d1, dt_s * t2 * t2 * b1


# --------------------------------------------------------------------------- checks


def _features(s: object, fn: str, name: str = "s") -> np.ndarray:
    """``s`` as ``(N, 3)`` float points, from ``(3N,)`` or ``(N, 3)``; finite, ``N >= 1``."""
    try:
        arr = np.asarray(s, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{fn}: {name} must be a numeric array, got {s!r}") from None
    if arr.ndim == 1 and arr.size % 3 == 0 and arr.size > 0:
        arr = arr.reshape(-1, 3)
    elif not (arr.ndim == 2 and arr.shape[1] == 3 and arr.shape[0] > 0):
        raise InputError(
            f"{fn}: {name} expected 3-D feature points of shape (3N,) or (N, 3), camera "
            f"frame, m; got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise InputError(f"{fn}: {name} expected finite feature points, got {arr.tolist()!r}")
    return arr


def _vector(value: object, size: int, fn: str, name: str, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{fn}: {name} must be a numeric array ({what}), got {value!r}") from None
    if arr.shape != (size,):
        raise InputError(f"{fn}: {name} expected shape ({size},) ({what}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{fn}: {name} expected finite values, got {arr.tolist()!r}")
    return arr


def _twist(v: object, fn: str, name: str = "v") -> np.ndarray:
    return _vector(v, 6, fn, name, "a twist [v; omega], m/s and rad/s")


# --------------------------------------------------------------------------- the model


def interaction_matrix(s: object) -> np.ndarray:
    """Interaction matrix of 3-D feature points, seed 004 eq. 5.

    ``s_dot = L(s) v`` (eq. 4) for points fixed in the world seen from a camera
    moving with the body twist ``v = [v; omega]``: the block of point ``i`` is
    ``[-I_3, S(s_i)]``, i.e. ``s_i_dot = -v - omega x s_i``.

    Args:
        s: feature points in the camera frame, ``(3N,)`` or ``(N, 3)``, m.

    Returns:
        ``L(s)``, shape ``(3N, 6)``.

    Raises:
        InputError: wrong shape or non-finite points.
    """
    pts = _features(s, "interaction_matrix")
    n = pts.shape[0]
    out = np.empty((n, 3, 6))
    out[:, :, :3] = -_I3
    out[:, :, 3:] = skew(pts)
    return out.reshape(3 * n, 6)


def _rodrigues_form(a0: float, a1: float, a2: float, w: np.ndarray) -> np.ndarray:
    """``a0 I + a1 S(w) + a2 S(w)^2``, ``(3, 3)``, written out (``S(w)^2 = w w^T - |w|^2 I``).

    Every matrix of the model has this form: ``exp(-S T)``, ``P`` and the
    pieces of their derivatives. Formed from floats, it costs one array
    construction instead of the handful of 3x3 operations of the same sum.
    """
    x, y, z = w.tolist()
    diag = a0 - a2 * (x * x + y * y + z * z)
    xy, xz, yz = a2 * x * y, a2 * x * z, a2 * y * z
    return np.array(
        [
            [diag + a2 * x * x, xy - a1 * z, xz + a1 * y],
            [xy + a1 * z, diag + a2 * y * y, yz - a1 * x],
            [xz - a1 * y, yz + a1 * x, diag + a2 * z * z],
        ]
    )


def _rotation_and_step(omega: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(exp(-S(omega) T), P(omega))``, each ``(3, 3)``."""
    c, d, b = _coefficients(float(omega @ omega), dt_s)
    return _rodrigues_form(1.0, -c, d, omega), _rodrigues_form(dt_s, -d, b, omega)


def _block_diagonal(block: np.ndarray, n_points: int) -> np.ndarray:
    if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 1:
        raise InputError(f"n_points: expected an integer >= 1, got {n_points!r}")
    return block if n_points == 1 else np.kron(np.eye(int(n_points)), block)


def feature_rotation_matrix(omega: object, dt_s: float, n_points: int = 1) -> np.ndarray:
    """``exp(-S(omega) T)``, the first term of seed 004 eq. 7 (Rodrigues).

    Args:
        omega: camera angular velocity, camera frame, ``(3,)``, rad/s.
        dt_s: sampling time ``T``, s.
        n_points: ``N``; the result is ``I_N (x) exp(-S(omega) T)``.

    Returns:
        Shape ``(3N, 3N)`` (``(3, 3)`` for one point).

    Raises:
        InputError: wrong shape, non-finite ``omega``, ``dt_s <= 0``.
    """
    w = _vector(omega, 3, "feature_rotation_matrix", "omega", "rad/s")
    rot, _ = _rotation_and_step(w, require_time_step("feature_rotation_matrix", dt_s))
    return _block_diagonal(rot, n_points)


def feature_step_matrix(omega: object, dt_s: float, n_points: int = 1) -> np.ndarray:
    """``P(omega) = int_0^T exp(-S(omega) sigma) d sigma``, seed 004 eq. 9.

    Closed form ``T I - d S + b S^2`` with ``d = (1 - cos phi) / theta^2`` and
    ``b = (phi - sin phi) / theta^3`` (``theta = |omega|``, ``phi = theta T``),
    series in ``phi^2`` below ``phi = 1``; ``P(0) = T I`` exactly.

    Args:
        omega: camera angular velocity, camera frame, ``(3,)``, rad/s.
        dt_s: sampling time ``T``, s.
        n_points: ``N``; the result is ``I_N (x) P(omega)``, eq. 9's ``3N x 3N`` matrix.

    Returns:
        Shape ``(3N, 3N)`` (``(3, 3)`` for one point), s.

    Raises:
        InputError: wrong shape, non-finite ``omega``, ``dt_s <= 0``.
    """
    w = _vector(omega, 3, "feature_step_matrix", "omega", "rad/s")
    _, step = _rotation_and_step(w, require_time_step("feature_step_matrix", dt_s))
    return _block_diagonal(step, n_points)


def _predict(pts: np.ndarray, v: np.ndarray, dt_s: float) -> np.ndarray:
    rot, step = _rotation_and_step(v[3:], dt_s)
    return pts @ rot.T - step @ v[:3]


def predict_features(s: object, v: object, dt_s: float) -> np.ndarray:
    """The exact sampled feature model, seed 004 eq. 7 (equal to eq. 8).

    ``s_{k+1} = exp(-S_bar(omega) T) s_k - P(omega) v_bar``: where points fixed
    in the world are seen after the camera moved for ``T`` with the constant
    body twist ``v``.

    Args:
        s: feature points in the camera frame, ``(3N,)`` or ``(N, 3)``, m.
        v: camera body twist ``[v; omega]`` held over the step, ``(6,)``, m/s, rad/s
            (the relative twist ``v_c + v_d`` of eq. 10 when the object moves).
        dt_s: sampling time ``T``, s.

    Returns:
        The points after the step, the shape of ``s``, m.

    Raises:
        InputError: wrong shapes, non-finite values, ``dt_s <= 0``.
    """
    fn = "predict_features"
    pts = _features(s, fn)
    out = _predict(pts, _twist(v, fn), require_time_step(fn, dt_s))
    return out if np.ndim(s) == 2 else out.reshape(-1)  # type: ignore[arg-type]


def _predict_with_jacobians(
    pts: np.ndarray, v: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 7 and its Jacobians: ``(s_next (N, 3), exp(-S T) (3, 3), df/dv (3N, 6))``.

    With ``w = omega`` and ``c, d, b`` functions of ``u = |w|^2`` (derivatives
    ``c_u, d_u, b_u``), point ``i`` moves to::

        f_i = s_i - T v - w x (c s_i - d v) + w x (w x (d s_i - b v))

    and, from ``d(w x x)/dw = -S(x)`` and ``d(w x (w x x))/dw = (w . x) I + w x^T
    - 2 x w^T``, ``df_i/dv = -P`` and::

        df_i/dw = q_i w^T + S(r_i) + w p_i^T + (w . p_i) I,
        r_i = c s_i - d v,   p_i = d s_i - b v,
        q_i = 2 (-c_u w x s_i + d_u w x (w x s_i) + d_u w x v - b_u w x (w x v)) - 2 p_i.
    """
    lin, w = v[:3], v[3:]
    theta_sq = float(w @ w)
    c, d, b = _coefficients(theta_sq, dt_s)
    c_u, d_u, b_u = _coefficient_derivatives(theta_sq, dt_s)
    rot = _rodrigues_form(1.0, -c, d, w)
    step = _rodrigues_form(dt_s, -d, b, w)
    s_next = pts @ rot.T - step @ lin

    n = pts.shape[0]
    r = c * pts - d * lin
    p = d * pts - b * lin
    # q_i = A s_i - B v with A = -2 c_u S + 2 d_u S^2 - 2 d I, B = -2 d_u S + 2 b_u S^2 - 2 b I
    q = pts @ _rodrigues_form(-2.0 * d, -2.0 * c_u, 2.0 * d_u, w).T
    q -= _rodrigues_form(-2.0 * b, -2.0 * d_u, 2.0 * b_u, w) @ lin
    jac = np.empty((n, 3, 6))
    jac[:, :, :3] = -step
    jac_w = jac[:, :, 3:]
    np.multiply(q[:, :, None], w, out=jac_w)
    jac_w += (r @ _SKEW_BASIS).reshape(n, 3, 3)
    jac_w += w[:, None] * p[:, None, :]
    jac_w += (p @ w)[:, None, None] * _I3
    return s_next, rot, jac.reshape(3 * n, 6)


def feature_model_jacobians(s: object, v: object, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of the exact feature model (eq. 7) at ``(s, v)``, analytic.

    Args:
        s: feature points in the camera frame, ``(3N,)`` or ``(N, 3)``, m.
        v: camera body twist ``[v; omega]``, ``(6,)``, m/s, rad/s.
        dt_s: sampling time ``T``, s.

    Returns:
        ``(df/ds, df/dv)``: ``I_N (x) exp(-S(omega) T)``, shape ``(3N, 3N)``, and
        shape ``(3N, 6)`` (columns: ``v`` then ``omega``), for the flattened ``s``.

    Raises:
        InputError: wrong shapes, non-finite values, ``dt_s <= 0``.
    """
    fn = "feature_model_jacobians"
    pts = _features(s, fn)
    _, rot, jac_v = _predict_with_jacobians(pts, _twist(v, fn), require_time_step(fn, dt_s))
    return np.kron(np.eye(pts.shape[0]), rot), jac_v


def twist_world_from_camera(
    twist_cam: object, q_world_cam: object, p_cam_point: object | None = None
) -> np.ndarray:
    """World-frame twist of a point rigidly attached to the camera, from the camera's body twist.

    ``twist_cam = [v; omega]`` is what eq. 14 commands: the camera origin's
    velocity and the angular velocity, both in camera coordinates. The
    impedance law's ``Command.twist_target`` is instead the world-frame ``[v;
    omega]`` of the end effector (the TCP): ``omega_world = R omega`` and
    ``v_world = R (v + omega x p_cam_point)``, ``R = R_world_cam``.

    Args:
        twist_cam: camera body twist ``[v; omega]``, ``(6,)``, m/s, rad/s.
        q_world_cam: camera orientation ``(w, x, y, z)``, ``(4,)``.
        p_cam_point: the point (the TCP) in camera coordinates, ``(3,)``, m: the
            lever arm from the camera origin. ``None``: the camera origin.

    Returns:
        ``[v_world_point; omega_world]``, ``(6,)``, m/s, rad/s.

    Raises:
        InputError: wrong shapes, non-finite values, a non-unit quaternion.
    """
    fn = "twist_world_from_camera"
    tw = _twist(twist_cam, fn, "twist_cam")
    rot = matrix_from_quat(q_world_cam)
    lin, w = tw[:3], tw[3:]
    if p_cam_point is not None:
        lin = lin + cross3(w, _vector(p_cam_point, 3, fn, "p_cam_point", "m"))
    return np.concatenate([rot @ lin, rot @ w])


# --------------------------------------------------------------------------- parameters


def _positive_number(owner: str, name: str, value: object, *, allow_zero: bool = False) -> float:
    ok = (
        not isinstance(value, bool)
        and isinstance(value, int | float | np.floating | np.integer)
        and math.isfinite(float(value))
        and (float(value) >= 0.0 if allow_zero else float(value) > 0.0)
    )
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{owner}.{name}: expected a finite number {bound}, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def _positive_diagonal(owner: str, name: str, value: object, size: int) -> tuple[float, ...]:
    bad = ConfigError(
        f"{owner}.{name}: expected {size} finite numbers > 0 (a diagonal), got {value!r}"
    )
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise bad
    if len(value) != size:
        raise bad
    try:
        return tuple(_positive_number(owner, name, v) for v in value)
    except ConfigError:
        raise bad from None


_COV_VD = (5e-7, 5e-7, 5e-7, 2e-6, 2e-6, 2e-6)


@dataclass(frozen=True)
class VisualServoParams:
    """Gains and EKF covariances of the visual servo, seed 004 eq. 11-15.

    Defaults: seed 004 Table I (except ``initial_cov_vd``, which the paper
    does not give). Covariances are diagonals per sampling step.

    Attributes:
        lambda_gain: control gain ``lambda`` of eq. 15, 1/s.
        eps_vs: VS accuracy ``eps_vs``: the grasp location is reached when
            ``|e| < eps_vs`` (Section III-A; 0 never ends the servoing), m.
        process_cov_vd: ``N``, covariance of ``nu`` on ``v_d`` (eq. 11),
            ``diag(5 I_3, 20 I_3) 1e-7``, (m/s)^2 then (rad/s)^2.
        process_cov_s: ``H = h I_3N``, covariance of ``eta`` on ``s`` (eq. 12), m^2.
        measurement_cov_s: ``X = x I_3N``, covariance of ``chi`` on ``y`` (eq. 13), m^2.
        initial_cov_vd: covariance of ``v_d`` at :meth:`VisualServoEKF.reset`
            (the object starts at rest, ``v_d = 0``, as sure as one step's
            ``N``); not from the paper, (m/s)^2 then (rad/s)^2.
    """

    lambda_gain: float = 0.8  # 1/s
    eps_vs: float = 0.0075  # m
    process_cov_vd: tuple[float, ...] = _COV_VD  # (m/s)^2, (rad/s)^2
    process_cov_s: float = 1e-7  # m^2
    measurement_cov_s: float = 1e-7  # m^2
    initial_cov_vd: tuple[float, ...] = _COV_VD  # (m/s)^2, (rad/s)^2

    def __post_init__(self) -> None:
        owner = "VisualServoParams"
        _positive_number(owner, "lambda_gain", self.lambda_gain)
        _positive_number(owner, "eps_vs", self.eps_vs, allow_zero=True)
        _positive_number(owner, "process_cov_s", self.process_cov_s)
        _positive_number(owner, "measurement_cov_s", self.measurement_cov_s)
        for name in ("process_cov_vd", "initial_cov_vd"):
            object.__setattr__(self, name, _positive_diagonal(owner, name, getattr(self, name), 6))


def _check_params(owner: str, params: object) -> VisualServoParams:
    params = VisualServoParams() if params is None else params
    if not isinstance(params, VisualServoParams):
        raise ConfigError(
            f"{owner}.params: expected VisualServoParams, got {type(params).__name__}"
        )
    return params


# --------------------------------------------------------------------------- the EKF


class VisualServoEKF:
    """EKF on the features and the disturbance twist ``v_d``, seed 004 eq. 11-13.

    State ``x = [s; v_d]``, ``(3N + 6,)``: the feature points in the camera
    frame (m) and the disturbance twist (camera frame, m/s and rad/s, constant-
    velocity model). The process model is the exact eq. 7 with ``v = v_c +
    v_d``, linearised by its analytic Jacobians (:func:`feature_model_jacobians`).

    Each :meth:`update` is one tick: predict with the command held over the
    last interval, then correct with the new measurement (module docstring).
    A measurement with any non-finite value (the tracker lost the object for
    a frame) is not used: the filter keeps the prediction, sets
    :attr:`corrected_` to ``False`` and counts it in :attr:`n_skipped_`.
    Malformed inputs (a wrong shape, a non-finite command, ``dt_s <= 0``)
    raise :class:`~handoverkit.errors.InputError` and leave the state as it
    was. The covariance update is Joseph's form.

    Args:
        s0: the first measured features, ``(3N,)`` or ``(N, 3)``, m (:meth:`reset`).
        params: gains and covariances (defaults: seed 004 Table I).

    Attributes:
        x_: state estimate ``[s; v_d]``, ``(3N + 6,)``.
        cov_: its covariance, ``(3N + 6, 3N + 6)``.
        corrected_: whether the last update used its measurement.
        n_skipped_: measurements skipped as non-finite since :meth:`reset`.
    """

    def __init__(self, s0: object, params: VisualServoParams | None = None) -> None:
        self._params = _check_params("VisualServoEKF", params)
        self.reset(s0)

    @property
    def params(self) -> VisualServoParams:
        """Gains and covariances (read-only)."""
        return self._params

    @property
    def n_points(self) -> int:
        """``N``, the number of feature points."""
        return self._n

    @property
    def s_hat_(self) -> np.ndarray:
        """Estimated feature points, ``(3N,)``, m (a view of :attr:`x_`)."""
        return self.x_[: 3 * self._n]

    @property
    def v_d_hat_(self) -> np.ndarray:
        """Estimated disturbance twist ``[v_d; omega_d]``, ``(6,)``, m/s, rad/s (a view)."""
        return self.x_[3 * self._n :]

    def reset(self, s0: object) -> None:
        """Start again at the measured features ``s0``, with ``v_d = 0``.

        The initial covariance is ``X`` on the features (one measurement's
        noise) and ``diag(initial_cov_vd)`` on ``v_d``. ``N`` may change.

        Raises:
            InputError: ``s0`` of the wrong shape or not finite.
        """
        pts = _features(s0, "VisualServoEKF.reset", "s0")
        n = pts.shape[0]
        m = 3 * n
        p = self._params
        self._n = n
        self.x_ = np.concatenate([pts.reshape(m), np.zeros(6)])
        self.cov_ = np.diag(np.concatenate([np.full(m, p.measurement_cov_s), p.initial_cov_vd]))
        self._process_cov = np.diag(np.concatenate([np.full(m, p.process_cov_s), p.process_cov_vd]))
        self._measurement_cov = p.measurement_cov_s * np.eye(m)
        self._eye = np.eye(m + 6)
        # Buffers whose constant parts stay as set here: the process Jacobian (its
        # diagonal blocks and df/dv are rewritten each tick) and I - K C.
        self._jac = np.eye(m + 6)
        self._joseph = np.eye(m + 6)
        self.corrected_ = True
        self.n_skipped_ = 0

    def predict(self, v_c: object, dt_s: float) -> None:
        """Time update only (eq. 11-12): ``v_c`` held for ``dt_s``.

        Raises:
            InputError: ``v_c`` of the wrong shape or not finite, ``dt_s <= 0``.
        """
        fn = "VisualServoEKF.predict"
        self._predict(_twist(v_c, fn, "v_c"), require_time_step(fn, dt_s))

    def _predict(self, v_c: np.ndarray, dt_s: float) -> None:
        n, m = self._n, 3 * self._n
        x = self.x_
        s_next, rot, jac_v = _predict_with_jacobians(x[:m].reshape(n, 3), v_c + x[m:], dt_s)
        jac = self._jac
        for i in range(0, m, 3):
            jac[i : i + 3, i : i + 3] = rot
        jac[:m, m:] = jac_v
        self.cov_ = jac @ self.cov_ @ jac.T + self._process_cov
        x[:m] = s_next.reshape(m)

    def update(self, y: object, v_c: object, dt_s: float) -> np.ndarray:
        """One tick: predict over ``dt_s`` with ``v_c``, then correct with ``y``.

        Args:
            y: measured features at this tick, ``(3N,)`` or ``(N, 3)``, m; any
                non-finite value skips the correction (class docstring).
            v_c: camera body twist command held over the interval that ends
                with ``y`` (the previous tick's ``v_c``), ``(6,)``, m/s, rad/s.
            dt_s: length of that interval, s.

        Returns:
            The estimate ``v_d_hat``, ``(6,)`` (a copy).

        Raises:
            InputError: ``y`` with a number of points other than ``N``, ``v_c``
                of the wrong shape or not finite, ``dt_s <= 0``.
        """
        fn = "VisualServoEKF.update"
        m = 3 * self._n
        try:
            y_arr = np.asarray(y, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{fn}: y must be a numeric array, got {y!r}") from None
        if y_arr.shape not in ((m,), (self._n, 3)):
            raise InputError(
                f"{fn}: y expected shape ({m},) or ({self._n}, 3) for the {self._n} feature "
                f"points of reset, got {y_arr.shape}"
            )
        v = _twist(v_c, fn, "v_c")
        dt = require_time_step(fn, dt_s)
        self._predict(v, dt)
        y_flat = y_arr.reshape(m)
        self.corrected_ = bool(np.isfinite(y_flat).all())
        if not self.corrected_:
            self.n_skipped_ += 1
            return self.x_[m:].copy()
        cov = self.cov_
        innovation_cov = cov[:m, :m] + self._measurement_cov
        gain = np.linalg.solve(innovation_cov, cov[:m, :]).T  # P C^T S^-1, S symmetric
        self.x_ += gain @ (y_flat - self.x_[:m])
        joseph = self._joseph
        np.subtract(self._eye[:, :m], gain, out=joseph[:, :m])  # I - K C with C = [I 0]
        cov = joseph @ cov @ joseph.T + self._params.measurement_cov_s * (gain @ gain.T)
        self.cov_ = 0.5 * (cov + cov.T)
        return self.x_[m:].copy()


# --------------------------------------------------------------------------- the controller


@dataclass(frozen=True)
class VisualServoCommand:
    """One tick of the visual servo (eq. 14), with its parts for plots (seed 004 Fig. 6).

    Every twist is the camera's body twist ``[v; omega]``, camera frame, m/s and
    rad/s; :func:`twist_world_from_camera` turns one into an impedance target.

    Attributes:
        twist_cam: the command ``v_c = twist_ff_cam + twist_cl_cam``, ``(6,)``.
        twist_cl_cam: the closed-loop part ``v_cl = -lambda L^+ e`` (eq. 15), ``(6,)``.
        twist_ff_cam: the disturbance compensation ``-v_d_hat``, ``(6,)`` (zero
            without the EKF).
        error: feature error ``e = s - s*``, ``(3N,)``, m.
        error_norm: ``|e|``, m.
        converged: ``|e| < eps_vs``: the grasp location is reached.
        measured: whether this tick's features were finite (otherwise eq. 15
            used the EKF's prediction).
    """

    twist_cam: np.ndarray
    twist_cl_cam: np.ndarray
    twist_ff_cam: np.ndarray
    error: np.ndarray
    error_norm: float
    converged: bool
    measured: bool = True


class VisualServoController:
    """Visual servo with disturbance compensation, seed 004 eq. 14-15 (Fig. 3).

    One :meth:`step` per camera frame. The first step after construction or
    :meth:`reset` starts the EKF at the measured features (``v_d_hat = 0``);
    each later one updates it with the command returned by the step before.
    The closed-loop part uses the measured features (eq. 15's ``s_k``); a
    frame with non-finite features uses the EKF's prediction instead (and
    raises :class:`~handoverkit.errors.InputError` without the EKF or on the
    first frame, where there is nothing to predict from).

    Args:
        s_target: target features ``s*``, ``(3N,)`` or ``(N, 3)``, camera frame, m.
        params: gains and covariances (defaults: seed 004 Table I).
        use_ekf: compensate the estimated disturbance (eq. 14); ``False`` gives
            ``v_c = v_cl`` and runs no filter.

    Attributes:
        ekf: the filter, ``None`` before the first step or without the EKF.
    """

    def __init__(
        self, s_target: object, params: VisualServoParams | None = None, *, use_ekf: bool = True
    ) -> None:
        self._params = _check_params("VisualServoController", params)
        if not isinstance(use_ekf, bool):
            raise ConfigError(
                f"VisualServoController.use_ekf: expected True or False, got {use_ekf!r}"
            )
        self._use_ekf = use_ekf
        self.set_target(s_target)
        self.reset()

    @property
    def params(self) -> VisualServoParams:
        """Gains and covariances (read-only)."""
        return self._params

    @property
    def use_ekf(self) -> bool:
        """Whether the disturbance estimate is compensated."""
        return self._use_ekf

    @property
    def s_target(self) -> np.ndarray:
        """Target features ``s*``, ``(3N,)``, m (a copy)."""
        return self._target.copy()

    def set_target(self, s_target: object) -> None:
        """Servo to new target features (same ``N``); the EKF keeps its estimate.

        Raises:
            InputError: wrong shape or non-finite points, or another ``N``
                than the running filter's.
        """
        pts = _features(s_target, "VisualServoController.set_target", "s_target")
        ekf = getattr(self, "ekf", None)
        if ekf is not None and pts.shape[0] != ekf.n_points:
            raise InputError(
                f"VisualServoController.set_target: expected {ekf.n_points} points like the "
                f"running filter, got {pts.shape[0]}"
            )
        self._target = pts.reshape(-1).copy()

    def reset(self) -> None:
        """Forget the filter and the last command; the next step starts afresh."""
        self.ekf: VisualServoEKF | None = None
        self._last_command = np.zeros(6)

    def step(self, s: object, dt_s: float) -> VisualServoCommand:
        """Camera twist command for the features ``s`` measured now.

        Args:
            s: measured features, ``(3N,)`` or ``(N, 3)``, camera frame, m; the
                ``N`` of ``s_target``, in the same order.
            dt_s: time since the last step (the interval the last command was
                held), s; unused on the first step.

        Returns:
            The command and its parts (:class:`VisualServoCommand`).

        Raises:
            InputError: wrong shape, ``dt_s <= 0``, or non-finite features
                where there is no prediction to fall back on.
        """
        fn = "VisualServoController.step"
        m = self._target.size
        try:
            s_arr = np.asarray(s, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{fn}: s must be a numeric array, got {s!r}") from None
        if s_arr.shape not in ((m,), (m // 3, 3)):
            raise InputError(
                f"{fn}: s expected shape ({m},) or ({m // 3}, 3) like s_target, got {s_arr.shape}"
            )
        s_flat = s_arr.reshape(m)
        measured = bool(np.isfinite(s_flat).all())
        ff = np.zeros(6)
        if self._use_ekf:
            if self.ekf is None:
                if not measured:
                    raise InputError(f"{fn}: the first features must be finite, got {s_flat!r}")
                self.ekf = VisualServoEKF(s_flat, self._params)
            else:
                ff = -self.ekf.update(s_flat, self._last_command, dt_s)
            if not measured:
                s_flat = self.ekf.s_hat_.copy()
        elif not measured:
            raise InputError(
                f"{fn}: s expected finite features (no EKF to predict), got {s_flat!r}"
            )
        error = s_flat - self._target
        cl = -self._params.lambda_gain * (np.linalg.pinv(interaction_matrix(s_flat)) @ error)
        command = ff + cl
        self._last_command = command.copy()  # what the next update predicts with
        norm = float(np.linalg.norm(error))
        return VisualServoCommand(
            twist_cam=command,
            twist_cl_cam=cl,
            twist_ff_cam=ff,
            error=error,
            error_norm=norm,
            converged=norm < self._params.eps_vs,
            measured=measured,
        )
