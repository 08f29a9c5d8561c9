"""Savitzky-Golay smoothing and differentiation (seed 000 IV-A)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_coeffs

from handoverkit.errors import ConfigError, InputError
from handoverkit.estimation.smoothing import (
    SavitzkyGolayDifferentiator,
    local_polyfit,
    savgol,
    savgol_coefficients,
)

DT = 1.0 / 120.0


def _poly(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A cubic in 2-D and its first two derivatives."""
    c = np.array([[0.3, -1.0], [1.2, 0.5], [-2.0, 0.7], [0.9, -0.4]])  # rows: t^0..t^3
    x = c[0] + np.outer(t, c[1]) + np.outer(t**2, c[2]) + np.outer(t**3, c[3])
    v = c[1] + np.outer(2 * t, c[2]) + np.outer(3 * t**2, c[3])
    a = np.outer(2 * np.ones_like(t), c[2]) + np.outer(6 * t, c[3])
    return x, v, a


def test_coefficients_match_scipy_at_every_position() -> None:
    for pos in (0, 4, 8):
        for deriv in (0, 1, 2):
            ours = savgol_coefficients(9, 3, DT, deriv=deriv, at=pos)
            # scipy's "dot" weights apply to x in window order.
            ref = savgol_coeffs(9, 3, deriv=deriv, delta=DT, pos=pos, use="dot")
            np.testing.assert_allclose(ours, ref, atol=1e-9 * max(1.0, np.abs(ref).max()))


def test_offline_is_exact_for_polynomials_up_to_order_including_edges() -> None:
    t = 0.5 + DT * np.arange(60)
    x, v, a = _poly(t)
    np.testing.assert_allclose(savgol(t, x, 0.1, 3), x, atol=1e-9)
    np.testing.assert_allclose(savgol(t, x, 0.1, 3, deriv=1), v, atol=1e-7)
    np.testing.assert_allclose(savgol(t, x, 0.1, 3, deriv=2), a, atol=1e-5)
    # One order too low is not exact: the test can tell.
    assert np.max(np.abs(savgol(t, x, 0.1, 2, deriv=1) - v)) > 1e-3


def test_offline_derivative_of_a_sine() -> None:
    t = DT * np.arange(240)
    f = 0.8  # Hz, a hand-motion frequency
    x = np.sin(2 * np.pi * f * t)
    v = 2 * np.pi * f * np.cos(2 * np.pi * f * t)
    v_hat = savgol(t, x, 0.15, 3, deriv=1)
    assert v_hat.shape == x.shape
    np.testing.assert_allclose(v_hat, v, atol=2e-3 * 2 * np.pi * f)


def test_offline_smoothing_reduces_noise() -> None:
    rng = np.random.default_rng(0)
    t = DT * np.arange(600)
    x = np.sin(2 * np.pi * 0.5 * t)
    noisy = x + rng.normal(0.0, 0.001, t.size)
    err_raw = np.std(noisy - x)
    err_sg = np.std(savgol(t, noisy, 0.2, 2) - x)
    assert err_sg < 0.5 * err_raw


def test_offline_rejects_bad_inputs() -> None:
    t = DT * np.arange(50)
    x = np.zeros((50, 3))
    t_bad = t.copy()
    t_bad[20:] += 0.004  # one late sample
    with pytest.raises(InputError, match="uniform"):
        savgol(t_bad, x, 0.1, 2)
    with pytest.raises(InputError, match="uniform"):
        savgol(t[::-1], x, 0.1, 2)
    with pytest.raises(InputError, match="shape"):
        savgol(t, np.zeros((49, 3)), 0.1, 2)
    with pytest.raises(InputError, match="finite"):
        savgol(t, np.where(t > 0.1, np.nan, 0.0), 0.1, 2)
    with pytest.raises(InputError, match="longer"):
        savgol(t[:5], x[:5], 0.1, 2)
    with pytest.raises(ConfigError, match="window_s"):
        savgol(t, x, -0.1, 2)
    with pytest.raises(ConfigError, match="order"):
        savgol(t, x, 0.1, -1)


def test_online_is_exact_for_polynomials_once_full_and_during_fill() -> None:
    t = 1.0 + DT * np.arange(30)
    x, v, _ = _poly(t)
    sg = SavitzkyGolayDifferentiator(n_window=11, order=3, dt_s=DT, dim=2)
    for k in range(t.size):
        value, deriv = sg.update(x[k])
        if k >= 3:  # >= order + 1 samples: the cubic is fitted exactly
            np.testing.assert_allclose(value, x[k], atol=1e-9)
            np.testing.assert_allclose(deriv, v[k], atol=1e-6)
        assert sg.ready == (k >= 10)
    # Fill-up with a line: exact from the second sample on.
    sg = SavitzkyGolayDifferentiator(n_window=11, order=3, dt_s=DT)
    value, deriv = sg.update(2.0)
    assert value[0] == 2.0 and deriv[0] == 0.0
    value, deriv = sg.update(2.0 + 0.5 * DT)
    assert deriv[0] == pytest.approx(0.5)


def test_online_derivative_of_a_sine_and_reset() -> None:
    f = 0.8
    t = DT * np.arange(200)
    x = np.sin(2 * np.pi * f * t)
    sg = SavitzkyGolayDifferentiator(n_window=15, order=3, dt_s=DT)
    derivs = np.array([sg.update(xi)[1][0] for xi in x])
    v = 2 * np.pi * f * np.cos(2 * np.pi * f * t)
    np.testing.assert_allclose(derivs[15:], v[15:], atol=1e-2 * 2 * np.pi * f)
    sg.reset()
    assert not sg.ready
    assert sg.update(5.0)[0][0] == 5.0


def test_online_rejects_bad_samples_without_changing_state() -> None:
    sg = SavitzkyGolayDifferentiator(n_window=5, order=1, dt_s=0.01, dim=3)
    for k in range(5):
        sg.update([k * 0.01, 0.0, 0.0])
    with pytest.raises(InputError, match="finite"):
        sg.update([np.nan, 0.0, 0.0])
    with pytest.raises(InputError, match="shape"):
        sg.update([0.0, 0.0])
    _, deriv = sg.update([0.05, 0.0, 0.0])
    np.testing.assert_allclose(deriv, [1.0, 0.0, 0.0], atol=1e-9)
    with pytest.raises(ConfigError, match="n_window"):
        SavitzkyGolayDifferentiator(n_window=2, order=2, dt_s=0.01)
    with pytest.raises(ConfigError, match="dt_s"):
        SavitzkyGolayDifferentiator(n_window=5, order=2, dt_s=0.0)


def test_local_polyfit_equals_savgol_on_uniform_stamps() -> None:
    rng = np.random.default_rng(0)
    t = 0.2 + DT * np.arange(36)
    x = rng.normal(size=(36, 3))
    value, deriv = local_polyfit(t, x, 9, 2)
    np.testing.assert_allclose(value, savgol(t, x, 9 * DT, 2), atol=1e-10)
    np.testing.assert_allclose(deriv, savgol(t, x, 9 * DT, 2, deriv=1), atol=1e-8)


def test_local_polyfit_is_exact_on_jittered_stamps() -> None:
    rng = np.random.default_rng(1)
    t = np.cumsum(DT * rng.uniform(0.5, 1.5, 40))  # jitter of +-50 %, one gap below
    t[25:] += 0.03
    quad = 0.3 + 1.2 * t - 2.0 * t**2
    value, deriv = local_polyfit(t, np.stack([quad, -quad], axis=1), 9, 2)
    np.testing.assert_allclose(value[:, 0], quad, atol=1e-9)
    np.testing.assert_allclose(deriv[:, 0], 1.2 - 4.0 * t, atol=1e-7)
    np.testing.assert_allclose(deriv[:, 1], -(1.2 - 4.0 * t), atol=1e-7)
