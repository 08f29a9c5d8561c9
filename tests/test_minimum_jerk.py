"""Minimum-jerk profile: boundary conditions, derivatives, known peaks."""

from __future__ import annotations

import numpy as np
import pytest

from handoverkit.errors import ConfigError, InputError
from handoverkit.motion.minimum_jerk import minimum_jerk

P0 = np.array([0.2, -0.4, 1.0])
P1 = np.array([0.9, 0.3, 1.2])
T = 0.8


def test_boundary_conditions_rest_to_rest() -> None:
    p, v, a = minimum_jerk(P0, P1, T, np.array([0.0, T]))
    np.testing.assert_allclose(p[0], P0, atol=1e-15)
    np.testing.assert_allclose(p[1], P1, atol=1e-15)
    np.testing.assert_allclose(v, 0.0, atol=1e-15)
    np.testing.assert_allclose(a, 0.0, atol=1e-12)


def test_rests_outside_the_move() -> None:
    p, v, a = minimum_jerk(P0, P1, T, np.array([-1.0, -0.1, T + 0.1, 5.0]))
    np.testing.assert_allclose(p, [P0, P0, P1, P1])
    assert np.all(v == 0.0) and np.all(a == 0.0)


def test_derivatives_match_finite_differences() -> None:
    t = np.linspace(0.0, T, 2001)
    p, v, a = minimum_jerk(P0, P1, T, t)
    dt = t[1] - t[0]
    v_fd = np.gradient(p, dt, axis=0)
    a_fd = np.gradient(v, dt, axis=0)
    np.testing.assert_allclose(v[1:-1], v_fd[1:-1], atol=1e-5)
    np.testing.assert_allclose(a[1:-1], a_fd[1:-1], atol=1e-3)


def test_known_peaks_and_midpoint() -> None:
    dist = float(np.linalg.norm(P1 - P0))
    p_mid, v_mid, a_mid = minimum_jerk(P0, P1, T, T / 2)
    np.testing.assert_allclose(p_mid, 0.5 * (P0 + P1))  # symmetric profile
    np.testing.assert_allclose(np.linalg.norm(v_mid), 1.875 * dist / T)
    np.testing.assert_allclose(a_mid, 0.0, atol=1e-12)  # acceleration changes sign
    t_peak = T * (3.0 - np.sqrt(3.0)) / 6.0
    _, _, a_peak = minimum_jerk(P0, P1, T, t_peak)
    np.testing.assert_allclose(np.linalg.norm(a_peak), 10.0 / np.sqrt(3.0) * dist / T**2)


def test_shapes_scalar_and_batch() -> None:
    p, v, a = minimum_jerk(1.0, 0.0, 0.4, 0.2)
    assert p.shape == () and float(p) == pytest.approx(0.5)
    p, v, a = minimum_jerk(1.0, 0.0, 0.4, np.zeros(7))
    assert p.shape == v.shape == a.shape == (7,)
    p, v, a = minimum_jerk(P0, P1, T, np.zeros(5))
    assert p.shape == (5, 3)
    assert minimum_jerk(P0, P1, T, 0.1)[0].shape == (3,)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ConfigError, match="duration_s"):
        minimum_jerk(P0, P1, 0.0, 0.1)
    with pytest.raises(ConfigError, match="duration_s"):
        minimum_jerk(P0, P1, float("nan"), 0.1)
    with pytest.raises(InputError, match="same shape"):
        minimum_jerk(P0, P1[:2], T, 0.1)
    with pytest.raises(InputError, match="t_s"):
        minimum_jerk(P0, P1, T, np.array([0.1, np.nan]))
