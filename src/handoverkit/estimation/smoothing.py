"""Savitzky-Golay smoothing and differentiation (seed 000 IV-A).

Seed 000 smooths the tracked poses of both participants and computes their
derivatives "using a Savitzky-Golay filter" (IV-A): each output sample is the
value (or a derivative) at that sample of the least-squares polynomial of
degree ``order`` fitted to the samples in a window around it. Two forms:

- :func:`savgol`: offline, centred windows, for recorded, uniformly sampled
  series (a thin, correctly scaled wrapper of ``scipy.signal.savgol_filter``;
  at the ends it fits the first / last window, scipy's ``mode="interp"``).
- :class:`SavitzkyGolayDifferentiator`: online and causal, for streams. Each
  update returns the value and the first derivative *at the newest sample* of
  the fit to the last ``n_window`` samples, from precomputed coefficients
  (two dot products per tick). It is exact for polynomials of degree
  ``<= order`` and has no lag for them; the price of causality is more noise
  than a centred window of the same length.

:func:`savgol_coefficients` gives the weights of either form for any
evaluation point in the window, and :func:`local_polyfit` is the same fit on
the actual, possibly jittered stamps of a tracker window (used by the
handover-pose predictor).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, cast

import numpy as np
from scipy.signal import savgol_filter

from handoverkit.errors import ConfigError, InputError

if TYPE_CHECKING:
    import numpy.typing as npt

__all__ = ["SavitzkyGolayDifferentiator", "local_polyfit", "savgol", "savgol_coefficients"]

UNIFORM_RTOL = 1e-3
"""Default tolerance on ``|dt_k - dt| / dt`` for stamps to count as uniform."""


def _check_window(n_window: int, order: int, where: str) -> None:
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
        raise ConfigError(f"{where}.order: expected an integer >= 0, got {order!r}")
    if isinstance(n_window, bool) or not isinstance(n_window, int | np.integer):
        raise ConfigError(f"{where}.n_window: expected an integer, got {n_window!r}")
    if n_window < order + 1:
        raise ConfigError(
            f"{where}.n_window: expected >= order + 1 = {order + 1} samples, got {n_window}"
        )


def savgol_coefficients(
    n_window: int, order: int, dt_s: float, deriv: int = 0, at: int | None = None
) -> np.ndarray:
    """Weights of a Savitzky-Golay fit, evaluated at one sample of the window.

    ``coeffs @ x[-n_window:]`` (oldest sample first) is the ``deriv``-th time
    derivative, at window sample ``at``, of the degree-``order`` least-squares
    polynomial through the last ``n_window`` uniformly spaced samples.

    Args:
        n_window: samples in the window, ``>= order + 1``.
        order: polynomial degree, ``>= 0``.
        dt_s: sample spacing, s, > 0.
        deriv: derivative order, ``0 <= deriv``; above ``order`` the weights are 0.
        at: index in the window where the fit is evaluated (0 = oldest);
            ``None`` means the newest sample, ``n_window - 1``.

    Returns:
        Shape ``(n_window,)``, units 1/s^deriv.

    Raises:
        ConfigError: invalid window, order, spacing, derivative or index.
    """
    _check_window(n_window, order, "savgol_coefficients")
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ConfigError(f"savgol_coefficients.dt_s: expected a finite number > 0, got {dt_s!r}")
    if isinstance(deriv, bool) or not isinstance(deriv, int | np.integer) or deriv < 0:
        raise ConfigError(f"savgol_coefficients.deriv: expected an integer >= 0, got {deriv!r}")
    at = n_window - 1 if at is None else at
    if not 0 <= at < n_window:
        raise ConfigError(f"savgol_coefficients.at: expected 0 <= at < {n_window}, got {at!r}")
    if deriv > order:
        return np.zeros(n_window)
    # Fit in units of samples around the evaluation point (well conditioned), then scale.
    u = np.arange(n_window, dtype=float) - at
    vander = u[:, None] ** np.arange(order + 1)  # (n, order + 1)
    pinv = np.linalg.pinv(vander)  # (order + 1, n): polynomial coefficients from samples
    return pinv[deriv] * (math.factorial(deriv) / dt_s**deriv)


def savgol(
    t_s: object,
    x: object,
    window_s: float,
    order: int,
    deriv: int = 0,
    rtol: float = UNIFORM_RTOL,
) -> np.ndarray:
    """Offline Savitzky-Golay smoothing or differentiation of a uniformly sampled series.

    The window holds ``round(window_s / dt)`` samples, made odd (rounded up)
    and at least ``order + 1`` (then ``order + 2`` when that is even).

    Args:
        t_s: sample stamps, shape ``(n,)``, s, strictly increasing and uniform
            within ``rtol`` (relative to the mean spacing).
        x: samples, shape ``(n,)`` or ``(n, k)``.
        window_s: window length, s, > 0.
        order: polynomial degree, >= 0.
        deriv: derivative order (0 smooths, 1 gives the velocity, ...).
        rtol: tolerance on the spacing.

    Returns:
        The smoothed series or its ``deriv``-th derivative, same shape as ``x``,
        units of ``x`` per s^deriv.

    Raises:
        InputError: wrong shapes, non-finite values, non-uniform stamps, or
            fewer samples than the window.
        ConfigError: bad ``window_s``, ``order``, ``deriv`` or ``rtol``.
    """
    t = np.asarray(t_s, dtype=float)
    xa = np.asarray(x, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"savgol.t_s: expected shape (n,) with n >= 2, got shape {t.shape}")
    if xa.ndim not in (1, 2) or xa.shape[0] != t.size:
        raise InputError(
            f"savgol.x: expected shape ({t.size},) or ({t.size}, k) to match t_s, got {xa.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xa))):
        raise InputError("savgol: t_s and x must be finite (fill or drop NaN samples first)")
    if not (isinstance(window_s, int | float) and math.isfinite(window_s) and window_s > 0):
        raise ConfigError(f"savgol.window_s: expected a finite number > 0, got {window_s!r}")
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
        raise ConfigError(f"savgol.order: expected an integer >= 0, got {order!r}")
    if isinstance(deriv, bool) or not isinstance(deriv, int | np.integer) or deriv < 0:
        raise ConfigError(f"savgol.deriv: expected an integer >= 0, got {deriv!r}")
    if not (rtol > 0):
        raise ConfigError(f"savgol.rtol: expected > 0, got {rtol!r}")
    steps = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    if not dt > 0 or np.max(np.abs(steps - dt)) > rtol * dt:
        worst = int(np.argmax(np.abs(steps - dt)))
        raise InputError(
            f"savgol.t_s: expected uniform, increasing stamps (spacing {dt:g} s +- {rtol:g} "
            f"relative), got a step of {steps[worst]:g} s at index {worst}; resample first"
        )
    n_window = max(round(window_s / dt), order + 1)
    if n_window % 2 == 0:
        n_window += 1
    if n_window > t.size:
        raise InputError(
            f"savgol: window of {n_window} samples ({window_s:g} s at {dt:g} s) is longer "
            f"than the series ({t.size} samples)"
        )
    return savgol_filter(xa, n_window, order, deriv=deriv, delta=dt, axis=0, mode="interp")


class SavitzkyGolayDifferentiator:
    """Causal Savitzky-Golay value and first derivative at the newest sample of a stream.

    Until ``n_window`` samples have arrived, the fit uses the samples there are
    with degree ``min(order, m - 1)`` (the first sample gives its own value and
    a zero derivative); :attr:`ready` says when the window is full. Samples are
    assumed uniformly spaced by ``dt_s``; the caller resets the filter after a gap.

    Args:
        n_window: samples in the window, ``>= order + 1``.
        order: polynomial degree, ``>= 0``.
        dt_s: sample spacing, s, > 0.
        dim: components per sample (e.g. 3 for a position).

    Example:
        >>> sg = SavitzkyGolayDifferentiator(n_window=9, order=2, dt_s=1 / 120, dim=3)
        >>> value, velocity = sg.update(p_world)   # doctest: +SKIP
    """

    def __init__(self, n_window: int, order: int, dt_s: float, dim: int = 1) -> None:
        _check_window(n_window, order, "SavitzkyGolayDifferentiator")
        if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0):
            raise ConfigError(
                f"SavitzkyGolayDifferentiator.dt_s: expected a finite number > 0, got {dt_s!r}"
            )
        if isinstance(dim, bool) or not isinstance(dim, int | np.integer) or dim < 1:
            raise ConfigError(
                f"SavitzkyGolayDifferentiator.dim: expected an integer >= 1, got {dim!r}"
            )
        self.n_window = int(n_window)
        self.order = int(order)
        self.dt_s = float(dt_s)
        self.dim = int(dim)
        # coeffs[m - 1] holds the (value, derivative) weights for a window of m samples.
        self._coeffs: list[np.ndarray] = []
        for m in range(1, self.n_window + 1):
            p = min(self.order, m - 1)
            c = np.stack(
                [
                    savgol_coefficients(m, p, self.dt_s, deriv=0),
                    savgol_coefficients(m, p, self.dt_s, deriv=1),
                ]
            )
            self._coeffs.append(c)
        # Each sample is written twice so the window is always one contiguous slice.
        self._buf = np.zeros((2 * self.n_window, self.dim))
        self._head = 0  # index of the next write in [0, n_window)
        self._count = 0

    @property
    def ready(self) -> bool:
        """True once the window is full."""
        return self._count >= self.n_window

    def reset(self) -> None:
        """Forget every sample."""
        self._head = 0
        self._count = 0

    def update(self, x: object) -> tuple[np.ndarray, np.ndarray]:
        """Add the newest sample; return the fitted value and first derivative there.

        Args:
            x: the sample, shape ``(dim,)`` (a scalar when ``dim == 1``).

        Returns:
            ``(value, derivative)``, each shape ``(dim,)``, units of ``x`` and ``x``/s.

        Raises:
            InputError: wrong shape or non-finite sample (the filter is unchanged).
        """
        xa = np.asarray(x, dtype=float).reshape(-1)
        if xa.shape != (self.dim,):
            raise InputError(
                f"SavitzkyGolayDifferentiator.update: expected a sample of shape ({self.dim},), "
                f"got {np.shape(cast('npt.ArrayLike', x))}"
            )
        if not math.isfinite(float(xa @ xa)):
            raise InputError(
                f"SavitzkyGolayDifferentiator.update: expected a finite sample, got {xa!r}"
            )
        n = self.n_window
        h = self._head
        self._buf[h] = xa
        self._buf[h + n] = xa
        self._head = (h + 1) % n
        self._count = min(self._count + 1, n)
        m = self._count
        # The newest m samples, oldest first, end at index h + n (inclusive).
        window = self._buf[h + n - m + 1 : h + n + 1]
        out = self._coeffs[m - 1] @ window  # (2, dim)
        return out[0], out[1]


def local_polyfit(
    t_s: np.ndarray, x: np.ndarray, n_window: int, order: int
) -> tuple[np.ndarray, np.ndarray]:
    """Savitzky-Golay value and first derivative at every sample of a non-uniform series.

    For each sample the degree-``order`` polynomial is fitted by least squares
    to the ``n_window`` samples centred on it (near the ends, to the first or
    last ``n_window`` samples), in the actual stamps, and evaluated there. On
    uniform stamps this equals :func:`savgol` with ``mode="interp"``; on
    jittered or gappy stamps it stays exact for polynomials of degree
    ``<= order``. All windows are solved in one batched call (a few tens of
    microseconds for a 0.3 s window of a 120 Hz tracker).

    Args:
        t_s: stamps, shape ``(n,)``, s, strictly increasing (not checked: this
            runs per tracker sample on data the caller has validated).
        x: samples, shape ``(n, k)``.
        n_window: samples per local fit, ``order + 1 <= n_window <= n``.
        order: polynomial degree, ``>= 0``.

    Returns:
        ``(value, derivative)``, each shape ``(n, k)``, units of ``x`` and ``x``/s.
    """
    n = t_s.shape[0]
    idx = _window_index(n, n_window)  # (n, m)
    h = (t_s[-1] - t_s[0]) / max(n - 1, 1)  # mean spacing: keeps the powers near 1
    u = (t_s[idx] - t_s[:, None]) / h  # (n, m), in samples
    vander = np.empty((*u.shape, order + 1))  # (n, m, p + 1); products beat ** here
    vander[..., 0] = 1.0
    for i in range(1, order + 1):
        vander[..., i] = vander[..., i - 1] * u
    vt = vander.transpose(0, 2, 1)
    coef = np.linalg.solve(vt @ vander, vt @ x[idx])  # (n, p + 1, k): polynomial in u
    if order == 0:
        return coef[:, 0], np.zeros_like(coef[:, 0])
    return coef[:, 0], coef[:, 1] / h


@functools.lru_cache(maxsize=64)
def _window_index(n: int, n_window: int) -> np.ndarray:
    """Indices ``(n, n_window)`` of the window used for each sample (read-only, cached)."""
    start = np.clip(np.arange(n) - n_window // 2, 0, n - n_window)
    idx = start[:, None] + np.arange(n_window)
    idx.flags.writeable = False
    return idx
