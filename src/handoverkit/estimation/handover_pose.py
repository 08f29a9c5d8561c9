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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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
    """

    def __init__(self, params: HandoverPoseParams | None = None) -> None:
        self.params = params if params is not None else HandoverPoseParams()
        p = self.params
        self._cap = max(4 * math.ceil(p.window_s * p.rate_hz), 4 * p.min_samples)
        self._t = np.empty(self._cap)
        self._p = np.empty((self._cap, 3))
        self.n_rejected = 0
        self.last_flag = ""
        self.reset()

    def reset(self) -> None:
        """Forget every sample (the counters are kept)."""
        self._n = 0
        self._dirty = False
        self._path_t: np.ndarray | None = None
        self._path: np.ndarray | None = None
        self._cached: HandoverPrediction | None = None
        self._cached_ref: np.ndarray | None = None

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
        if not flag:
            if x.shape != (3,):
                flag = "shape"
            elif not (math.isfinite(t) and math.isfinite(float(x @ x))):
                flag = "nonfinite"
            elif self._n and t <= self._t[self._n - 1]:
                flag = "duplicate" if t == self._t[self._n - 1] else "out_of_order"
        if flag:
            self.n_rejected += 1
            self.last_flag = flag
            return False
        self.last_flag = ""
        n = self._n
        if n and t - self._t[n - 1] > self.params.max_gap_s:
            n = 0  # tracking was lost: old samples say nothing about the new motion
        # Drop samples that left the window (and the oldest one if the buffer is full).
        first = int(np.searchsorted(self._t[:n], t - self.params.window_s, side="right"))
        first = max(first, n + 1 - self._cap)
        if first > 0:
            self._t[: n - first] = self._t[first:n]
            self._p[: n - first] = self._p[first:n]
            n -= first
        self._t[n] = t
        self._p[n] = x
        self._n = n + 1
        self._dirty = True
        return True

    def _refit(self) -> None:
        p = self.params
        n = self._n
        fit = fit_linear_ds(self._t[:n], self._p[:n], p)
        self._path_t, self._path = rollout_linear_ds(fit, p.horizon_s, p.rollout_dt_s)
        self._dirty = False
        self._cached = None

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
        if ref.shape != (3,) or not math.isfinite(float(ref @ ref)):
            raise InputError(
                f"HandoverPosePredictor.predict: p_reference must be a finite (3,) array, "
                f"got {p_reference!r}"
            )
        n = self._n
        if n < self.params.min_samples:
            point = ref.copy() if n == 0 else self._p[n - 1].copy()
            point.flags.writeable = False
            return HandoverPrediction(point, 0.0, False, False, n)
        if self._dirty:
            self._refit()
        cached = self._cached
        if (
            cached is not None
            and self._cached_ref is not None
            and float(np.max(np.abs(ref - self._cached_ref))) <= self.params.reference_tol_m
        ):
            return cached
        assert self._path is not None and self._path_t is not None
        point, t_ahead = closest_point_on_path(self._path_t, self._path, ref)
        point.flags.writeable = False
        e = point - self._p[n - 1]
        converged = float(e @ e) <= self.params.converged_tol_m**2
        pred = HandoverPrediction(point, t_ahead, True, converged, n)
        self._cached = pred
        self._cached_ref = ref.copy()
        return pred
