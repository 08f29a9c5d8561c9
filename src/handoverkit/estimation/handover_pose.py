"""Handover-pose prediction from the partner's tracked hand (seed 000 V-C).

Seed 000 predicts where the handover will happen by fitting "a linear
dynamical system x_dot = A x using least squares" to the partner's hand
positions over a pre-defined time window, rolling it forward, and taking "the
position closest to the robot" on the predicted motion as the handover
location; the estimate "converges to the human pose" as the hand stops.

This module implements that with four choices the paper leaves open, each
measured on synthetic reaches (1 mm tracker noise, 120 Hz):

1. **Affine form.** ``x_dot = A (x - x_n) + b`` about the newest (smoothed)
   hand position ``x_n``; ``b`` is the hand's current velocity and the fixed
   point is ``x_n - A^-1 b``. Velocities come from Savitzky-Golay
   differentiation of the window (seed 000 IV-A) on the actual stamps
   (:func:`~handoverkit.estimation.smoothing.local_polyfit`).
2. **Ridge on A** with a length scale ``ridge_m``: a window whose positions
   spread much less than ``ridge_m`` cannot identify ``A``, which then
   shrinks toward 0 (and the rate bound below takes over).
3. **A stable, isotropic A by default** (``A = a I``, one contraction rate,
   ``a <= -min_rate_hz``). A full 3x3 ``A`` (``isotropic=False``, projected
   onto symmetric matrices with eigenvalues ``<= -min_rate_hz``) is offered;
   with 1 mm noise it is 2-3 times less accurate on the model's own motion
   (an exponential approach) and no better on minimum-jerk reaches. The
   rate bound keeps every prediction within about ``|b| / min_rate_hz`` of the
   hand: without it a nearly stopped hand with a few cm/s of drift would be
   extrapolated for the whole horizon.
4. **A speed dead-band.** ``b`` is shrunk by ``speed_deadband_mps`` (soft
   threshold), so tracker noise on a stopped hand (about 5 mm/s in the
   window's mean velocity at 1 mm noise) does not move the prediction.

What to expect (measured; ``tests/test_handover_pose.py`` states the bounds):
on a motion that *is* a linear DS (an exponential approach) the prediction
locks onto the goal within 3 cm from about 0.3 s after tracking starts, while
the hand is still 36 cm away. A minimum-jerk reach is not one: it decelerates
much later and harder than an exponential (``v / distance`` grows as
``3 / (T - t)``), so a linear fit over the window contracts too slowly and
the predicted path overshoots the goal. With 1 mm noise and 10 ms latency on
a 1.2 m, 1 s reach the prediction is farther from the goal than the hand
itself from about 70 % of the reach on, and settles within 3 cm of the goal
only at 0.99 T, about 60 ms after the hand came within 4 mm of it. That is
mostly the paper's model, not this fit: a 0.15 s window settles at 0.9 T but
lets a stopped hand's prediction wander by 2 cm. A controller that needs an
earlier estimate of a minimum-jerk partner's goal should not rely on it.

The fit runs once per tracker sample (about 120 Hz), lazily on the first
:meth:`HandoverPosePredictor.predict` after it; ``predict`` at 1 kHz reuses
the cached rollout (and the cached answer when the reference has not moved).

Speed (:mod:`handoverkit.jit`): with the default isotropic ``A`` the
predictor runs the fit, the rollout and the closest-point search as numba
kernels (about 15 us per tracker sample instead of about 180 us);
:func:`fit_linear_ds`, :func:`rollout_linear_ds` and
:func:`closest_point_on_path` are the numpy reference they are tested
against, and what ``compiled=False`` (or ``isotropic=False``) runs. The
kernels take the window's two arrays as they are, everything else they read
packed in a state and a parameter vector described by :data:`LAYOUT`, and an
output array for the closest point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError, InputError
from handoverkit.estimation.smoothing import local_polyfit

__all__ = [
    "HandoverPoseParams",
    "HandoverPosePredictor",
    "HandoverPrediction",
    "LinearDSFit",
    "closest_point_on_path",
    "fit_linear_ds",
    "rollout_linear_ds",
]


def _positive(cls: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{cls}.{name}: expected a finite number > 0, got {value!r}")


def _non_negative(cls: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{cls}.{name}: expected a finite number >= 0, got {value!r}")


def _integer_at_least(cls: str, name: str, value: int, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ConfigError(f"{cls}.{name}: expected an integer >= {lo}, got {value!r}")


@dataclass(frozen=True)
class HandoverPoseParams:
    """Parameters of the handover-pose predictor (seed 000 V-C).

    The paper gives the model (a least-squares linear DS over "a pre-defined
    time window", the predicted point closest to the robot) but not the
    numbers; the defaults below were chosen on synthetic reaches with 1 mm
    tracker noise at 120 Hz (see the module docstring). ``min_samples`` is
    two thirds of a window: with fewer samples 1 mm of tracker noise moves the
    prediction for a stopped hand by 1-3 cm; from 24 on, by under 6 mm.
    """

    window_s: float = 0.3  # s, sliding window of tracked samples used for the fit
    rate_hz: float = 120.0  # Hz, expected tracker rate (OptiTrack-like); sizes buffers
    sg_window_s: float = 0.075  # s, Savitzky-Golay sub-window for velocities (9 samples)
    sg_order: int = 2  # Savitzky-Golay polynomial degree
    horizon_s: float = 3.0  # s, how far ahead the fitted system is rolled out
    rollout_dt_s: float = 0.01  # s, spacing of the rolled-out points
    ridge_m: float = 0.005  # m, ridge length: lambda = n_samples * ridge_m**2 on A
    min_rate_hz: float = 1.0  # 1/s, slowest contraction rate allowed in A (stability)
    speed_deadband_mps: float = 0.02  # m/s, speeds below this count as a stopped hand
    isotropic: bool = True  # A = a I (robust); False fits a full symmetric 3x3 A
    min_samples: int = 24  # samples before a prediction is valid (0.2 s at 120 Hz)
    max_gap_s: float = 0.1  # s, a tracking gap longer than this restarts the window
    converged_tol_m: float = 0.02  # m, prediction this close to the hand = converged
    reference_tol_m: float = 1e-4  # m, reference moves below this reuse the cached answer

    def __post_init__(self) -> None:
        cls = "HandoverPoseParams"
        for name in (
            "window_s",
            "rate_hz",
            "sg_window_s",
            "horizon_s",
            "rollout_dt_s",
            "ridge_m",
            "min_rate_hz",
            "max_gap_s",
            "converged_tol_m",
            "reference_tol_m",
        ):
            _positive(cls, name, getattr(self, name))
        _non_negative(cls, "speed_deadband_mps", self.speed_deadband_mps)
        _integer_at_least(cls, "sg_order", self.sg_order, 1)
        if not isinstance(self.isotropic, bool):
            raise ConfigError(f"{cls}.isotropic: expected True or False, got {self.isotropic!r}")
        if self.rollout_dt_s > self.horizon_s:
            raise ConfigError(
                f"{cls}.rollout_dt_s: expected <= horizon_s = {self.horizon_s}, "
                f"got {self.rollout_dt_s}"
            )
        if self.sg_window_s > self.window_s:
            raise ConfigError(
                f"{cls}.sg_window_s: expected <= window_s = {self.window_s}, got {self.sg_window_s}"
            )
        _integer_at_least(cls, "min_samples", self.min_samples, self.sg_samples)
        if self.max_gap_s < 1.0 / self.rate_hz:
            raise ConfigError(
                f"{cls}.max_gap_s: expected >= one tracker period ({1.0 / self.rate_hz:g} s), "
                f"got {self.max_gap_s}"
            )

    @property
    def sg_samples(self) -> int:
        """Samples in the Savitzky-Golay sub-window: odd, at least ``sg_order + 2``."""
        m = max(round(self.sg_window_s * self.rate_hz), self.sg_order + 1)
        return m + 1 if m % 2 == 0 else m


@dataclass(frozen=True)
class LinearDSFit:
    """A fitted affine system ``x_dot = A (x - p_world_start) + b_mps``.

    Attributes:
        A: system matrix, ``(3, 3)``, 1/s (negative definite after the fit).
        b_mps: velocity at ``p_world_start``, ``(3,)``, m/s.
        p_world_start: where the rollout starts (the smoothed newest hand
            position), ``(3,)``, m.
    """

    A: np.ndarray
    b_mps: np.ndarray
    p_world_start: np.ndarray


def fit_linear_ds(t_s: np.ndarray, p_world: np.ndarray, params: HandoverPoseParams) -> LinearDSFit:
    """Least-squares linear DS of a window of tracked hand positions (seed 000 V-C).

    Velocities and smoothed positions come from Savitzky-Golay fits on the
    stamps; then ``v_k = A (x_k - x_mean) + c`` is solved by ridge least
    squares (ridge ``n * ridge_m**2`` on ``A`` only), ``A`` is made stable
    (and isotropic unless ``params.isotropic`` is False) and re-expressed about
    the newest smoothed position, and the speed dead-band is applied to ``b``.

    Args:
        t_s: stamps, ``(n,)``, s, strictly increasing, ``n >= params.sg_samples``.
        p_world: positions, ``(n, 3)``, m, finite.
        params: predictor parameters.

    Returns:
        The fitted system, starting at the newest smoothed position.
    """
    n = t_s.shape[0]
    x_s, v = local_polyfit(t_s, p_world, params.sg_samples, params.sg_order)
    x_mean = x_s.mean(axis=0)
    z = x_s - x_mean
    c = v.mean(axis=0)
    lam = n * params.ridge_m**2
    if params.isotropic:
        a = float(np.sum(z * (v - c)) / (np.sum(z * z) + lam))
        A = min(a, -params.min_rate_hz) * np.eye(3)
    else:
        A_ls = np.linalg.solve(z.T @ z + lam * np.eye(3), z.T @ (v - c)).T
        w, U = np.linalg.eigh(0.5 * (A_ls + A_ls.T))
        A = (U * np.minimum(w, -params.min_rate_hz)) @ U.T
    p_start = x_s[-1]
    b = c + A @ (p_start - x_mean)
    speed = float(np.sqrt(b @ b))
    if speed > 0.0:
        b = b * (max(0.0, speed - params.speed_deadband_mps) / speed)
    return LinearDSFit(A=A, b_mps=b, p_world_start=p_start)


def rollout_linear_ds(
    fit: LinearDSFit, horizon_s: float, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form rollout of a fitted stable system.

    With ``A = U diag(w) U^T`` (symmetric, ``w < 0``), the solution from
    ``p_world_start`` is ``x(t) = x_0 + U diag((exp(w t) - 1) / w) U^T b``:
    exact at every point, no integration error and no matrix exponential.

    Args:
        fit: a fitted system with a symmetric, negative definite ``A``.
        horizon_s: rollout length, s.
        dt_s: spacing of the returned points, s.

    Returns:
        ``(t_ahead_s, p_world)``: times ``(K + 1,)`` from 0 and points ``(K + 1, 3)``.
    """
    k = max(1, round(horizon_s / dt_s))
    t = np.linspace(0.0, k * dt_s, k + 1)
    w, U = np.linalg.eigh(fit.A)
    gain = np.expm1(t[:, None] * w) / w  # (K + 1, 3), finite because w < 0
    return t, fit.p_world_start + (gain * (U.T @ fit.b_mps)) @ U.T


def closest_point_on_path(
    t_s: np.ndarray, path: np.ndarray, p_reference: np.ndarray
) -> tuple[np.ndarray, float]:
    """Point of a sampled path closest to a reference, refined on the adjacent segments.

    Args:
        t_s: times of the path points, ``(K,)``, s.
        path: points, ``(K, 3)``, m.
        p_reference: the reference (the robot's hand), ``(3,)``, m.

    Returns:
        ``(p, t)``: the closest point ``(3,)`` and its (interpolated) time.
    """
    d = path - p_reference
    j = int(np.argmin(np.einsum("ij,ij->i", d, d)))
    best_p, best_t = path[j], float(t_s[j])
    best_d2 = float(d[j] @ d[j])
    for i in (j - 1, j):  # the segments [j-1, j] and [j, j+1]
        if i < 0 or i + 1 >= path.shape[0]:
            continue
        seg = path[i + 1] - path[i]
        l2 = float(seg @ seg)
        if l2 <= 0.0:
            continue
        s = min(1.0, max(0.0, float((p_reference - path[i]) @ seg) / l2))
        p = path[i] + s * seg
        e = p - p_reference
        if float(e @ e) < best_d2:
            best_d2 = float(e @ e)
            best_p, best_t = p, float(t_s[i] + s * (t_s[i + 1] - t_s[i]))
    return best_p.copy(), best_t


# --------------------------------------------------------------------------- the compiled kernels

LAYOUT = jit.Layout(
    # Set at construction from HandoverPoseParams (integers stored as floats).
    params=(
        ("sg_samples", ()),  # Savitzky-Golay window, samples
        ("sg_order", ()),  # Savitzky-Golay degree, >= 1
        ("ridge_m", ()),  # m, ridge length: lambda = n ridge_m**2 on a
        ("min_rate_hz", ()),  # 1/s, slowest contraction rate: a <= -min_rate_hz
        ("deadband_mps", ()),  # m/s, soft threshold on |b|
        ("n_ahead", ()),  # K + 1, the number of rolled-out points
        ("t_ahead", ("k",)),  # s, their times from the newest sample: 0, dt, ..., K dt
    ),
    # The input of each call, then what is kept between calls.
    state=(
        ("p_reference", (3,)),  # m, the point the handover should be close to (the robot's hand)
        ("gain_rate", ()),  # 1/s, the rate ``gain`` holds (NaN: none yet)
        ("gain", ("k",)),  # s, (exp(a t) - 1) / a at t_ahead for a = gain_rate
        ("path", ("k", 3)),  # m, the rolled-out points of the last fit
    ),
)  # fmt: skip
"""The one layout of the kernels' packed ``state`` and ``params`` (size symbol ``k = K + 1``)."""

# Positions in ``at`` of every field (compile-time constants in the kernels).
_SG_SAMPLES, _SG_ORDER, _RIDGE, _MIN_RATE, _DEADBAND, _N_AHEAD, _T_AHEAD = map(
    LAYOUT.index,
    ("sg_samples", "sg_order", "ridge_m", "min_rate_hz", "deadband_mps", "n_ahead", "t_ahead"),
)
_P_REFERENCE, _GAIN_RATE, _GAIN, _PATH = map(
    LAYOUT.index, ("p_reference", "gain_rate", "gain", "path")
)


def _kernel_vectors(params: HandoverPoseParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernels' ``(state, params, at)`` (:data:`LAYOUT`) for ``params``, before any fit.

    The rollout times are those :func:`rollout_linear_ds` makes; the gains
    hold no rate yet (``gain_rate`` NaN).
    """
    k = max(1, round(params.horizon_s / params.rollout_dt_s))
    at = LAYOUT.offsets(k=k + 1)
    vec = np.zeros(LAYOUT.size("params", k=k + 1))
    pv = LAYOUT.views("params", vec, at, k=k + 1)
    pv["sg_samples"][...] = params.sg_samples
    pv["sg_order"][...] = params.sg_order
    pv["ridge_m"][...] = params.ridge_m
    pv["min_rate_hz"][...] = params.min_rate_hz
    pv["deadband_mps"][...] = params.speed_deadband_mps
    pv["n_ahead"][...] = k + 1
    pv["t_ahead"][...] = np.linspace(0.0, k * params.rollout_dt_s, k + 1)
    state = np.zeros(LAYOUT.size("state", k=k + 1))
    state[at[_GAIN_RATE]] = math.nan
    return state, vec, at


@jit.njit
def _fit_rollout_kernel(
    t_s: np.ndarray,
    p_world: np.ndarray,
    state: np.ndarray,
    params: np.ndarray,
    at: np.ndarray,
    p_out: np.ndarray,
) -> float:
    """Isotropic :func:`fit_linear_ds`, :func:`rollout_linear_ds` and :func:`closest_point_on_path`.

    The same algebra as the references: per-sample Savitzky-Golay normal
    equations on the stamps (as :func:`~handoverkit.estimation.smoothing.local_polyfit`,
    built from power sums and solved by Gaussian elimination with partial
    pivoting, or by Cramer's rule for the default degree 2), the ridge fit of
    ``a``, the dead-band on ``b``, the closed-form rollout, which for
    ``A = a I`` is ``x(t) = x_0 + b (exp(a t) - 1) / a``, and the search for
    the point closest to the reference (:func:`_closest_kernel`).

    Args:
        t_s: stamps of the window ``(n,)``, s, strictly increasing,
            ``n >= sg_samples``.
        p_world: positions of the window ``(n, 3)``, m.
        state: :data:`LAYOUT`'s ``state``: reads ``p_reference``; writes
            ``path`` ``(K + 1, 3)`` and ``gain_rate``, then the fitted
            contraction rate ``a`` (1/s, ``<= -min_rate_hz``); ``gain`` is
            recomputed only when ``a`` is not the rate it held.
        params: :data:`LAYOUT`'s ``params`` (the predictor's parameters and
            the rollout times ``t_ahead`` ``(K + 1,)``, s).
        at: where each field of ``state`` and ``params`` starts.
        p_out: written with the point of ``path`` closest to ``p_reference``
            ``(3,)``, m.

    Returns:
        The time of the closest point, s from the newest sample.
    """
    n_window = int(params[at[_SG_SAMPLES]])
    order = int(params[at[_SG_ORDER]])
    ridge_m = params[at[_RIDGE]]
    min_rate_hz = params[at[_MIN_RATE]]
    deadband_mps = params[at[_DEADBAND]]
    k_ahead = int(params[at[_N_AHEAD]])
    t_ahead = params[at[_T_AHEAD] : at[_T_AHEAD] + k_ahead]
    gain = state[at[_GAIN] : at[_GAIN] + k_ahead]
    path = state[at[_PATH] : at[_PATH] + 3 * k_ahead].reshape((k_ahead, 3))
    n = t_s.shape[0]
    q = order + 1
    h = (t_s[n - 1] - t_s[0]) / max(n - 1, 1)
    inv_h = 1.0 / h
    half = n_window // 2
    S = np.empty(2 * q - 1)  # power sums of u: G[a, b] = S[a + b]
    G = np.empty((q, q))
    r = np.empty((q, 3))
    xs = np.empty((n, 3))
    v = np.empty((n, 3))
    for i in range(n):
        start = min(max(i - half, 0), n - n_window)
        ti = t_s[i]
        if order == 2:  # the default: the same fit in scalars, by Cramer's rule (3x faster)
            s1 = s2 = s3 = s4 = 0.0
            a0 = a1 = a2 = b0 = b1 = b2 = c0 = c1 = c2 = 0.0  # sum u^k x for k = 0, 1, 2
            for j in range(start, start + n_window):
                u = (t_s[j] - ti) * inv_h
                u2 = u * u
                s1 += u
                s2 += u2
                s3 += u2 * u
                s4 += u2 * u2
                x0, x1, x2 = p_world[j, 0], p_world[j, 1], p_world[j, 2]
                a0 += x0
                a1 += x1
                a2 += x2
                b0 += u * x0
                b1 += u * x1
                b2 += u * x2
                c0 += u2 * x0
                c1 += u2 * x1
                c2 += u2 * x2
            s0 = float(n_window)
            m00 = s2 * s4 - s3 * s3  # cofactors of the symmetric normal matrix
            m01 = s2 * s3 - s1 * s4
            m02 = s1 * s3 - s2 * s2
            m11 = s0 * s4 - s2 * s2
            m12 = s1 * s2 - s0 * s3
            inv_det = 1.0 / (s0 * m00 + s1 * m01 + s2 * m02)
            xs[i, 0] = (m00 * a0 + m01 * b0 + m02 * c0) * inv_det
            xs[i, 1] = (m00 * a1 + m01 * b1 + m02 * c1) * inv_det
            xs[i, 2] = (m00 * a2 + m01 * b2 + m02 * c2) * inv_det
            v[i, 0] = (m01 * a0 + m11 * b0 + m12 * c0) * inv_det * inv_h
            v[i, 1] = (m01 * a1 + m11 * b1 + m12 * c1) * inv_det * inv_h
            v[i, 2] = (m01 * a2 + m11 * b2 + m12 * c2) * inv_det * inv_h
            continue
        S[:] = 0.0
        r[:, :] = 0.0
        for j in range(start, start + n_window):
            u = (t_s[j] - ti) * inv_h
            x0, x1, x2 = p_world[j, 0], p_world[j, 1], p_world[j, 2]
            pw = 1.0
            for a in range(2 * q - 1):
                S[a] += pw
                if a < q:
                    r[a, 0] += pw * x0
                    r[a, 1] += pw * x1
                    r[a, 2] += pw * x2
                pw *= u
        for a in range(q):
            for b in range(q):
                G[a, b] = S[a + b]
        # Gaussian elimination with partial pivoting, then back substitution.
        for c in range(q):
            piv = c
            for a in range(c + 1, q):
                if abs(G[a, c]) > abs(G[piv, c]):
                    piv = a
            if piv != c:
                for b in range(q):
                    G[c, b], G[piv, b] = G[piv, b], G[c, b]
                for k in range(3):
                    r[c, k], r[piv, k] = r[piv, k], r[c, k]
            for a in range(c + 1, q):
                f = G[a, c] / G[c, c]
                for b in range(c, q):
                    G[a, b] -= f * G[c, b]
                for k in range(3):
                    r[a, k] -= f * r[c, k]
        for c in range(q - 1, -1, -1):
            for k in range(3):
                acc = r[c, k]
                for b in range(c + 1, q):
                    acc -= G[c, b] * r[b, k]
                r[c, k] = acc / G[c, c]
        for k in range(3):
            xs[i, k] = r[0, k]
            v[i, k] = r[1, k] * inv_h
    sx0 = sx1 = sx2 = sv0 = sv1 = sv2 = 0.0
    for i in range(n):
        sx0 += xs[i, 0]
        sx1 += xs[i, 1]
        sx2 += xs[i, 2]
        sv0 += v[i, 0]
        sv1 += v[i, 1]
        sv2 += v[i, 2]
    m0, m1, m2 = sx0 / n, sx1 / n, sx2 / n
    c0, c1, c2 = sv0 / n, sv1 / n, sv2 / n
    num = 0.0
    den = 0.0
    for i in range(n):
        z0, z1, z2 = xs[i, 0] - m0, xs[i, 1] - m1, xs[i, 2] - m2
        num += z0 * (v[i, 0] - c0) + z1 * (v[i, 1] - c1) + z2 * (v[i, 2] - c2)
        den += z0 * z0 + z1 * z1 + z2 * z2
    rate = min(num / (den + n * ridge_m**2), -min_rate_hz)
    e0, e1, e2 = xs[n - 1, 0], xs[n - 1, 1], xs[n - 1, 2]
    b0 = c0 + rate * (e0 - m0)
    b1 = c1 + rate * (e1 - m1)
    b2 = c2 + rate * (e2 - m2)
    speed = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if speed > 0.0:
        shrink = max(0.0, speed - deadband_mps) / speed
        b0, b1, b2 = b0 * shrink, b1 * shrink, b2 * shrink
    if rate != state[at[_GAIN_RATE]]:  # most fits sit on the rate bound: the gains are reused
        for j in range(k_ahead):
            gain[j] = math.expm1(t_ahead[j] * rate) / rate
        state[at[_GAIN_RATE]] = rate
    for j in range(k_ahead):
        g = gain[j]
        path[j, 0] = e0 + g * b0
        path[j, 1] = e1 + g * b1
        path[j, 2] = e2 + g * b2
    return _closest_kernel(state, params, at, p_out)


@jit.njit
def _closest_kernel(
    state: np.ndarray, params: np.ndarray, at: np.ndarray, p_out: np.ndarray
) -> float:
    """:func:`closest_point_on_path` of ``path`` (times ``t_ahead``) to ``p_reference``.

    Args:
        state: :data:`LAYOUT`'s ``state``: reads ``p_reference`` and ``path``
            ``(K + 1, 3)``.
        params: :data:`LAYOUT`'s ``params``: reads ``t_ahead`` ``(K + 1,)``.
        at: where each field of ``state`` and ``params`` starts.
        p_out: written with the closest point ``(3,)``, m.

    Returns:
        The point's (interpolated) time, s.
    """
    n = int(params[at[_N_AHEAD]])
    t_s = params[at[_T_AHEAD] : at[_T_AHEAD] + n]
    path = state[at[_PATH] : at[_PATH] + 3 * n].reshape((n, 3))
    o_ref = at[_P_REFERENCE]
    rx, ry, rz = state[o_ref], state[o_ref + 1], state[o_ref + 2]
    j = 0
    best_d2 = np.inf
    for i in range(n):
        dx = path[i, 0] - rx
        dy = path[i, 1] - ry
        dz = path[i, 2] - rz
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < best_d2:
            best_d2 = d2
            j = i
    best_x, best_y, best_z = path[j, 0], path[j, 1], path[j, 2]
    best_t = t_s[j]
    for i in (j - 1, j):  # the segments [j-1, j] and [j, j+1]
        if i < 0 or i + 1 >= n:
            continue
        sx = path[i + 1, 0] - path[i, 0]
        sy = path[i + 1, 1] - path[i, 1]
        sz = path[i + 1, 2] - path[i, 2]
        l2 = sx * sx + sy * sy + sz * sz
        if l2 <= 0.0:
            continue
        s = ((rx - path[i, 0]) * sx + (ry - path[i, 1]) * sy + (rz - path[i, 2]) * sz) / l2
        s = min(1.0, max(0.0, s))
        px = path[i, 0] + s * sx
        py = path[i, 1] + s * sy
        pz = path[i, 2] + s * sz
        ex, ey, ez = px - rx, py - ry, pz - rz
        e2 = ex * ex + ey * ey + ez * ez
        if e2 < best_d2:
            best_d2 = e2
            best_x, best_y, best_z = px, py, pz
            best_t = t_s[i] + s * (t_s[i + 1] - t_s[i])
    p_out[0] = best_x
    p_out[1] = best_y
    p_out[2] = best_z
    return best_t


def _warm_up() -> None:
    """Compile or load both kernels (their one type each) on a short window."""
    t = np.arange(12) / 120.0
    p = np.column_stack([t, 0.5 * t, np.ones(12)])
    state, params, at = _kernel_vectors(HandoverPoseParams(horizon_s=0.1))
    out = np.empty(3)
    _fit_rollout_kernel(t, p, state, params, at, out)
    _closest_kernel(state, params, at, out)


jit.on_warm_up(_warm_up)


@dataclass(frozen=True, slots=True)
class HandoverPrediction:
    """The predicted handover location.

    Attributes:
        p_world: predicted handover point, ``(3,)``, m (read-only array).
        t_ahead_s: when the partner's hand is predicted to get there, s from
            its newest sample.
        valid: enough samples were in the window for a fit.
        converged: valid and within ``converged_tol_m`` of the hand's latest
            position (the hand has arrived or stopped).
        n_samples: samples in the fitting window.
    """

    p_world: np.ndarray
    t_ahead_s: float
    valid: bool
    converged: bool
    n_samples: int


class HandoverPosePredictor:
    """Online handover-pose prediction from a partner-hand tracker (seed 000 V-C).

    Feed tracker samples with :meth:`update` (about 120 Hz) and ask
    :meth:`predict` at any rate. Bad samples never raise: a non-finite or
    wrongly shaped position, or a stamp that is not newer than the last one
    (duplicate or out of order), is ignored, counted in :attr:`n_rejected` and
    named in :attr:`last_flag`. A gap longer than ``max_gap_s`` restarts the
    window.

    Args:
        params: predictor parameters.
        compiled: run the fit, rollout and closest-point search as numba
            kernels (``None``: :data:`handoverkit.jit.ENABLED`); ``False`` runs
            the numpy reference functions. A full ``A`` (``isotropic=False``)
            always runs the reference.
    """

    def __init__(
        self, params: HandoverPoseParams | None = None, *, compiled: bool | None = None
    ) -> None:
        self.params = params if params is not None else HandoverPoseParams()
        p = self.params
        self.compiled = jit.use_compiled(compiled) and p.isotropic
        self._cap = max(4 * math.ceil(p.window_s * p.rate_hz), 4 * p.min_samples)
        # The window is the rows [_i0, _i0 + _n) of buffers twice the cap, so a
        # slide moves an offset and the rows move only when the end is reached.
        self._t = np.empty(2 * self._cap)
        self._p = np.empty((2 * self._cap, 3))
        # The kernels' vectors (LAYOUT): the parameters and the rollout times, the
        # same for every fit; the reference, the cached gains and the path.
        self._kernel_state, self._kernel_params, self._at = _kernel_vectors(p)
        k = int(self._kernel_params[self._at[_N_AHEAD]])
        sv = LAYOUT.views("state", self._kernel_state, self._at, k=k)
        self._p_reference = sv["p_reference"]
        self._t_ahead = LAYOUT.views("params", self._kernel_params, self._at, k=k)["t_ahead"]
        self._kernel_path = sv["path"]
        self.n_rejected = 0
        self.last_flag = ""
        self.reset()

    def reset(self) -> None:
        """Forget every sample (the counters are kept)."""
        self._n = 0
        self._i0 = 0
        self._t_newest = -math.inf
        self._dirty = False
        self._path_t: np.ndarray | None = None
        self._path: np.ndarray | None = None
        self._cached: HandoverPrediction | None = None
        self._cached_ref: tuple[float, float, float] | None = None

    @property
    def n_samples(self) -> int:
        """Samples currently in the window."""
        return self._n

    def update(self, t_s: float, p_world: object) -> bool:
        """Add one tracked hand position.

        Args:
            t_s: the time the position was measured, s.
            p_world: hand position, ``(3,)``, m.

        Returns:
            True when the sample was used; False when it was ignored
            (:attr:`last_flag` says why: ``"nonfinite"``, ``"shape"``,
            ``"duplicate"`` or ``"out_of_order"``).
        """
        flag = ""
        try:
            t = float(t_s)
            x = np.asarray(p_world, dtype=float)
        except (TypeError, ValueError):
            t, x, flag = 0.0, np.zeros(3), "shape"
        n = self._n
        if not flag:
            if x.shape != (3,):
                flag = "shape"
            else:
                x0, x1, x2 = x.tolist()
                if not (math.isfinite(t) and math.isfinite(x0 * x0 + x1 * x1 + x2 * x2)):
                    flag = "nonfinite"
                elif n and t <= self._t_newest:
                    flag = "duplicate" if t == self._t_newest else "out_of_order"
        if flag:
            self.n_rejected += 1
            self.last_flag = flag
            return False
        self.last_flag = ""
        i0 = self._i0
        if n and t - self._t_newest > self.params.max_gap_s:
            n, i0 = 0, 0  # tracking was lost: old samples say nothing about the new motion
        # Drop samples that left the window (and the oldest one if the buffer is full).
        cutoff = t - self.params.window_s
        first = 0
        t_buf = self._t
        while first < n and t_buf[i0 + first] <= cutoff:
            first += 1
        first = max(first, n + 1 - self._cap)
        i0 += first
        n -= first
        if i0 + n == t_buf.shape[0]:  # the end of the buffer: move the window to its start
            t_buf[:n] = t_buf[i0 : i0 + n]
            self._p[:n] = self._p[i0 : i0 + n]
            i0 = 0
        t_buf[i0 + n] = t
        self._p[i0 + n] = x
        self._i0 = i0
        self._n = n + 1
        self._t_newest = t
        self._dirty = True
        return True

    def _refit(self, ref: np.ndarray) -> tuple[np.ndarray, float]:
        """Fit and roll out the window; returns the point closest to ``ref`` and its time."""
        p = self.params
        i0, n = self._i0, self._n
        t, x = self._t[i0 : i0 + n], self._p[i0 : i0 + n]
        self._dirty = False
        self._cached = None
        if self.compiled:
            self._p_reference[...] = ref
            point = np.empty(3)
            t_ahead = _fit_rollout_kernel(
                t, x, self._kernel_state, self._kernel_params, self._at, point
            )
            self._path_t, self._path = self._t_ahead, self._kernel_path
            return point, t_ahead
        fit = fit_linear_ds(t, x, p)
        self._path_t, self._path = rollout_linear_ds(fit, p.horizon_s, p.rollout_dt_s)
        return closest_point_on_path(self._path_t, self._path, ref)

    def predict(self, p_reference: object) -> HandoverPrediction:
        """The predicted handover point: the rolled-out hand position closest to the reference.

        Args:
            p_reference: the point the handover should be close to (the
                robot's hand), ``(3,)``, m.

        Returns:
            The prediction. With fewer than ``min_samples`` samples in the
            window it is the latest tracked position (or ``p_reference`` when
            nothing was tracked yet) with ``valid=False``.

        Raises:
            InputError: ``p_reference`` is not a finite ``(3,)`` array.
        """
        ref = np.asarray(p_reference, dtype=float)
        if ref.shape != (3,):
            r0 = r1 = r2 = math.nan
        else:
            r0, r1, r2 = ref.tolist()
        if not math.isfinite(r0 * r0 + r1 * r1 + r2 * r2):
            raise InputError(
                f"HandoverPosePredictor.predict: p_reference must be a finite (3,) array, "
                f"got {p_reference!r}"
            )
        n = self._n
        newest = self._i0 + n - 1
        if n < self.params.min_samples:
            point = ref.copy() if n == 0 else self._p[newest].copy()
            point.flags.writeable = False
            return HandoverPrediction(point, 0.0, False, False, n)
        if self._dirty:  # a new sample: fit, roll out and search at once
            point, t_ahead = self._refit(ref)
        else:
            cached = self._cached
            if cached is not None and self._cached_ref is not None:
                c0, c1, c2 = self._cached_ref
                tol = self.params.reference_tol_m
                if max(abs(r0 - c0), abs(r1 - c1), abs(r2 - c2)) <= tol:
                    return cached
            assert self._path is not None and self._path_t is not None
            if self.compiled:
                self._p_reference[...] = ref
                point = np.empty(3)
                t_ahead = _closest_kernel(self._kernel_state, self._kernel_params, self._at, point)
            else:
                point, t_ahead = closest_point_on_path(self._path_t, self._path, ref)
        point.flags.writeable = False
        h0, h1, h2 = self._p[newest].tolist()
        p0, p1, p2 = point.tolist()
        e0, e1, e2 = p0 - h0, p1 - h1, p2 - h2
        converged = e0 * e0 + e1 * e1 + e2 * e2 <= self.params.converged_tol_m**2
        pred = HandoverPrediction(point, t_ahead, True, converged, n)
        self._cached = pred
        self._cached_ref = (r0, r1, r2)
        return pred
