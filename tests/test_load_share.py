"""Load share and internal wrench from a wrist F/T stream (seed 000 IV-A, VI-2), and the
synthetic handover stream that drives it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.errors import ConfigError, HandoverError, InputError, PhysicsError, SensorError
from handoverkit.estimation.ft_stream import (
    SyntheticStreamParams,
    ft_reading_from_hand_wrench,
    synthetic_handover_stream,
)
from handoverkit.estimation.load_share import (
    FLAGS,
    LoadShareEstimator,
    LoadShareParams,
    hand_wrench_from_ft,
)
from handoverkit.mechanics import GRAVITY, motion_wrench, motion_wrench_series, split_wrench
from handoverkit.metrics import passing_phase
from handoverkit.motion.minimum_jerk import minimum_jerk
from handoverkit.spatial import matrix_from_quat, quat_from_axis_angle, quat_mul, quat_slerp

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)

G = 9.81
CAL_S = 0.5  # calibration window at the start of every synthetic stream


def _calibrated(sp: SyntheticStreamParams, *, compiled: bool | None = None, **overrides: object):
    """A stream and an estimator calibrated on its first 0.5 s."""
    stream = synthetic_handover_stream(sp)
    est = LoadShareEstimator(sp.load_share_params(**overrides), compiled=compiled)
    cal = stream.t_s < CAL_S
    n_cal = int(np.count_nonzero(cal))
    est.calibrate(stream.wrench_ft[cal], stream.q_world_ft[0], t_end_s=stream.t_s[n_cal - 1])
    return stream, est, n_cal


def _run(stream, est, start: int, accel: np.ndarray | None = None):
    """Feed samples ``start:`` one by one; return arrays of the estimate's fields."""
    out = {k: [] for k in ("t", "alpha", "alpha_raw", "u_int", "f", "valid", "flags", "beta_f")}
    for k in range(start, len(stream)):
        e = est.update(
            stream.t_s[k],
            stream.wrench_ft[k],
            stream.q_world_ft[k],
            None if accel is None else accel[k],
        )
        out["t"].append(e.t_s)
        out["alpha"].append(e.alpha)
        out["alpha_raw"].append(e.alpha_raw)
        out["u_int"].append(e.u_int)
        out["f"].append(e.f_world_on_object)
        out["valid"].append(e.valid)
        out["flags"].append(e.flags)
        out["beta_f"].append(e.beta_f)
    return {k: (v if k == "flags" else np.asarray(v)) for k, v in out.items()}


def _lagged_alpha(sp: SyntheticStreamParams, t: np.ndarray, lag_s: float) -> np.ndarray:
    """The true alpha delayed by ``lag_s`` (a first-order filter's lag on a ramp)."""
    s, _, _ = minimum_jerk(0.0, 1.0, sp.transfer_duration_s, t - lag_s - sp.t_transfer_start_s)
    return 1.0 - s


# --------------------------------------------------------------------------- the F/T model


def test_forward_model_known_static_reading() -> None:
    """Hand of 1 kg (CoM on the sensor axis) holding 0.5 kg 0.1 m off the axis, sensor = world."""
    m_h, m_o = 1.0, 0.5
    u_hold = np.array([0.0, 0.0, m_o * G, 0.0, 0.0, 0.0])  # holds the object up, no torque
    r = ft_reading_from_hand_wrench(u_hold, np.eye(3), m_h, (0, 0, 0.05), (0.1, 0, 0))
    # The sensor carries the weight of both, and the object's weight 0.1 m off the axis.
    np.testing.assert_allclose(r[:3], [0.0, 0.0, -(m_h + m_o) * G], atol=1e-12)
    np.testing.assert_allclose(r[3:], [0.0, 0.1 * m_o * G, 0.0], atol=1e-12)


def test_inverse_model_round_trips_batched() -> None:
    rng = np.random.default_rng(0)
    params = LoadShareParams(hand_mass_kg=0.8, p_ft_hand_com=(0.01, -0.02, 0.06))
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = matrix_from_quat(q)
    u = rng.normal(size=(50, 6))
    a = rng.normal(size=(50, 3))
    bias = rng.normal(size=6)
    w = ft_reading_from_hand_wrench(
        u, R, params.hand_mass_kg, params.p_ft_hand_com, params.p_ft_grasp, a
    )
    back = hand_wrench_from_ft(w + bias, R, params, bias, a)
    np.testing.assert_allclose(back, u, atol=1e-12)


# --------------------------------------------------------------------------- calibration, rest


def test_at_rest_after_calibration_alpha_is_one_and_u_int_vanishes() -> None:
    sp = SyntheticStreamParams(seed=1, duration_s=2.0, t_transfer_start_s=1.4)
    stream, est, n_cal = _calibrated(sp)
    # The bias is identified within a few standard errors (0.05 N / sqrt(500)).
    np.testing.assert_allclose(est.bias_ft[:3], sp.bias_ft[:3], atol=4 * 0.05 / math.sqrt(n_cal))
    np.testing.assert_allclose(est.noise_std_ft, [0.05] * 3 + [0.002] * 3, rtol=0.15)
    r = _run(stream, est, n_cal)
    rest = r["t"] < sp.t_transfer_start_s
    assert r["valid"][rest].all()
    assert abs(r["alpha"][rest].mean() - 1.0) < 2e-3
    assert r["alpha"][rest].min() > 0.99  # filtered noise: 0.0017 (1 sigma)
    # Single-sample alpha scatters with the sensor noise: 0.05 N / (m g) = 0.009.
    assert 0.006 < r["alpha_raw"][rest].std() < 0.012
    assert np.abs(r["u_int"][rest][:, :3]).max() < 0.1  # N, filtered noise only


def test_unknown_large_bias_is_removed_by_calibration() -> None:
    rng = np.random.default_rng(0)
    bias = tuple(np.r_[rng.uniform(-5, 5, 3), rng.uniform(-0.2, 0.2, 3)])
    sp = SyntheticStreamParams(seed=2, bias_ft=bias)
    stream, est, n_cal = _calibrated(sp)
    np.testing.assert_allclose(est.bias_ft, bias, atol=0.01)
    r = _run(stream, est, n_cal)
    rest = r["t"] < sp.t_transfer_start_s
    assert abs(r["alpha"][rest].mean() - 1.0) < 2e-3


def test_bias_drift_after_calibration_shows_as_predicted() -> None:
    """A drift the calibration did not see is not hidden: +0.3 N along world z lowers alpha."""
    sp = SyntheticStreamParams(seed=3, duration_s=1.5, t_transfer_start_s=1.1)
    stream, est, n_cal = _calibrated(sp)
    R = matrix_from_quat(np.asarray(sp.q_world_ft))
    drift = np.r_[R.T @ np.array([0.0, 0.0, 0.3]), 0.0, 0.0, 0.0]  # sensor frame
    alphas = [
        est.update(stream.t_s[k], stream.wrench_ft[k] + drift, stream.q_world_ft[k]).alpha
        for k in range(n_cal, 1000)
    ]
    expected = 1.0 - 0.3 / (sp.object_mass_kg * G)  # 0.945
    assert abs(np.mean(alphas[100:]) - expected) < 3e-3


def _wrist_turn_readings(sp: SyntheticStreamParams, q0, q1, n: int, seed: int) -> np.ndarray:
    """Readings of a hand holding the object alone while the wrist turns q0 -> q1.

    The turn takes the first 70 % of the samples (slowly: quasi-static), then it holds still.
    """
    rng = np.random.default_rng(seed)
    s = np.minimum(np.linspace(0.0, 1.0, n) / 0.7, 1.0)
    q = quat_slerp(np.asarray(q0), np.asarray(q1), s)
    u_hold = np.array([0.0, 0.0, sp.object_mass_kg * G, 0.0, 0.0, 0.0])
    w = ft_reading_from_hand_wrench(
        u_hold, matrix_from_quat(q), sp.hand_mass_kg, sp.p_ft_hand_com, sp.p_ft_grasp
    )
    noise = rng.normal(size=(n, 6)) * np.r_[[0.05] * 3, [0.002] * 3]
    return q, w + np.asarray(sp.bias_ft) + noise


@pytest.mark.parametrize("hand_mass_kg", [1.0, 1.5])
def test_wrist_rotation_does_not_change_alpha_with_the_right_hand_mass(hand_mass_kg: float) -> None:
    """Bias in the sensor frame, weights in the world frame: a 90 deg turn leaves alpha at 1.

    With a wrong hand mass (1.5 kg instead of 1 kg) the calibration absorbs the
    error as bias at the calibration pose, and the same turn (which brings the
    absorbed weight from the sensor's x axis to its z axis) lowers alpha by
    0.5 kg / 0.556 kg = 0.9: the test can tell.
    """
    sp = SyntheticStreamParams()
    q0 = np.asarray(sp.q_world_ft)
    q1 = np.array([0.0, 1.0, 0.0, 0.0])  # from sensor z along world +x to sensor z down
    q_cal, w_cal = _wrist_turn_readings(sp, q0, q0, 500, seed=0)
    q_turn, w_turn = _wrist_turn_readings(sp, q0, q1, 800, seed=1)
    est = LoadShareEstimator(sp.load_share_params(hand_mass_kg=hand_mass_kg))
    est.calibrate(w_cal, q_cal, t_end_s=0.4995)
    alphas = np.array([est.update(0.5 + 1e-3 * k, w_turn[k], q_turn[k]).alpha for k in range(800)])
    if hand_mass_kg == sp.hand_mass_kg:
        assert np.abs(alphas - 1.0).max() < 0.01
    else:
        np.testing.assert_allclose(alphas[-100:], 1.0 - 0.5 / sp.object_mass_kg, atol=0.02)


def test_calibration_over_several_orientations() -> None:
    sp = SyntheticStreamParams()
    q0 = np.asarray(sp.q_world_ft)
    q1 = quat_from_axis_angle(np.array([0.4, -0.3, 1.2]))
    q, w = _wrist_turn_readings(sp, q0, q1, 600, seed=4)
    est = LoadShareEstimator(sp.load_share_params())
    bias = est.calibrate(w, q)
    np.testing.assert_allclose(bias, sp.bias_ft, atol=0.01)
    # The wrong hand mass leaves a spread across orientations that the check catches.
    bad = LoadShareEstimator(sp.load_share_params(hand_mass_kg=0.2))
    with pytest.raises(SensorError, match="not static"):
        bad.calibrate(w, q)


def test_streaming_calibration_matches_batch_and_restarts_when_moving() -> None:
    sp = SyntheticStreamParams(seed=5)
    stream = synthetic_handover_stream(sp)
    est = LoadShareEstimator(sp.load_share_params())
    est.begin_calibration()
    flags = []
    for k in range(len(stream)):
        e = est.update(stream.t_s[k], stream.wrench_ft[k], stream.q_world_ft[k])
        flags.append(e.flags)
        if est.calibrated:
            break
    assert all(f == "calibrating" for f in flags[:-1]) and flags[-1] == ""
    n_used = len(flags)
    assert stream.t_s[n_used - 1] == pytest.approx(sp.load_share_params().calibration_duration_s)
    batch = LoadShareEstimator(sp.load_share_params())
    np.testing.assert_allclose(
        est.bias_ft, batch.calibrate(stream.wrench_ft[:n_used], stream.q_world_ft[0]), atol=1e-9
    )
    # A hand that moves (2 N of shaking) during the window restarts it, without raising.
    long_static = synthetic_handover_stream(
        SyntheticStreamParams(seed=5, duration_s=3.0, t_transfer_start_s=2.5)
    )
    moving = LoadShareEstimator(sp.load_share_params())
    moving.begin_calibration()
    shake = np.zeros(6)
    for k in range(1600):
        shake[2] = 2.0 * math.sin(2 * math.pi * 5 * stream.t_s[k]) if k < 600 else 0.0
        e = moving.update(
            long_static.t_s[k], long_static.wrench_ft[k] + shake, long_static.q_world_ft[k]
        )
        if k == 500:
            assert "recalibrating" in e.flags
    # Windows [0, 0.5] and [0.501, 1.001] s hold shaking; [1.002, 1.502] s is static.
    assert moving.n_calibration_restarts == 2 and moving.calibrated
    np.testing.assert_allclose(moving.bias_ft, sp.bias_ft, atol=0.02)


def test_end_calibration_and_errors() -> None:
    sp = SyntheticStreamParams()
    stream = synthetic_handover_stream(sp)
    est = LoadShareEstimator(sp.load_share_params())
    with pytest.raises(HandoverError, match="not calibrated"):
        est.update(0.0, stream.wrench_ft[0], stream.q_world_ft[0])
    with pytest.raises(HandoverError, match="no calibration running"):
        est.end_calibration()
    est.begin_calibration()
    for k in range(10):
        est.update(stream.t_s[k], stream.wrench_ft[k], stream.q_world_ft[k])
    with pytest.raises(SensorError, match="at least 50"):
        est.end_calibration()
    for k in range(10, 200):
        est.update(stream.t_s[k], stream.wrench_ft[k], stream.q_world_ft[k])
    np.testing.assert_allclose(est.end_calibration(), sp.bias_ft, atol=0.03)
    assert est.update(0.2005, stream.wrench_ft[200], stream.q_world_ft[200]).valid
    fresh = LoadShareEstimator(sp.load_share_params())
    with pytest.raises(InputError, match=r"\(n, 6\)"):
        fresh.calibrate(stream.wrench_ft[:100, :3], stream.q_world_ft[0])
    with pytest.raises(InputError, match="finite"):
        fresh.calibrate(np.full((100, 6), np.nan), stream.q_world_ft[0])
    with pytest.raises(InputError, match="unit"):
        fresh.calibrate(stream.wrench_ft[:100], 2.0 * stream.q_world_ft[0])
    with pytest.raises(SensorError, match="at least"):
        fresh.calibrate(stream.wrench_ft[:10], stream.q_world_ft[0])
    assert not fresh.calibrated


# --------------------------------------------------------------------------- the transfer


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tracks_the_synthetic_alpha_ramp_under_0p05N_noise(seed: int) -> None:
    """Stated bounds, 0.4 s minimum-jerk ramp 1 -> 0, 0.05 N noise, a bias of ~1 N:

    * against the truth delayed by the filter's 15 ms time constant:
      max |alpha_hat - alpha_true| < 0.02 and RMS < 0.005;
    * against the undelayed truth (lag included): max < 0.08, RMS < 0.03.
    """
    sp = SyntheticStreamParams(seed=seed)
    stream, est, n_cal = _calibrated(sp)
    r = _run(stream, est, n_cal)
    assert r["valid"].all() and est.n_rejected == 0 and est.n_outliers == 0
    truth = stream.alpha_true[n_cal:]
    lagged = _lagged_alpha(sp, r["t"], sp.load_share_params().time_constant_s)
    err_lag = r["alpha"] - lagged
    err = r["alpha"] - truth
    assert np.abs(err_lag).max() < 0.02
    assert np.sqrt(np.mean(err_lag**2)) < 0.005
    assert np.abs(err).max() < 0.08
    assert np.sqrt(np.mean(err**2)) < 0.03
    assert r["alpha"][-1] < 0.01  # the receiver holds it at the end
    # Passing phase (seed 000 VI-4, eps 0.05) of the estimate vs the truth: within 15 ms.
    d_hat = passing_phase(r["t"], r["alpha"]).duration_s
    d_true = passing_phase(r["t"], truth).duration_s
    assert d_hat is not None and d_true is not None
    assert abs(d_hat - d_true) < 0.015


def test_squeeze_shows_in_u_int_and_not_in_alpha() -> None:
    """Same noise draws, with and without a 3 N horizontal squeeze during the transfer."""
    plain = SyntheticStreamParams(seed=7, squeeze_N=0.0)
    squeezed = SyntheticStreamParams(seed=7, squeeze_N=3.0)
    s0, e0, n0 = _calibrated(plain)
    s1, e1, n1 = _calibrated(squeezed)
    r0, r1 = _run(s0, e0, n0), _run(s1, e1, n1)
    np.testing.assert_allclose(r1["alpha"], r0["alpha"], atol=1e-9)
    # The internal force follows the squeeze (delayed by the filter), along world x only.
    lag = squeezed.load_share_params().time_constant_s
    tau = np.clip(
        (r1["t"] - lag - squeezed.t_transfer_start_s) / squeezed.transfer_duration_s, 0, 1
    )
    expected_x = 3.0 * np.sin(np.pi * tau) ** 2
    assert np.abs(r1["u_int"][:, 0] - expected_x).max() < 0.06
    assert r1["u_int"][:, 0].max() > 2.9
    np.testing.assert_allclose(r1["u_int"][:, 1:3], r0["u_int"][:, 1:3], atol=1e-9)
    # Pushed at the grasp point = CoM: no internal torque beyond filtered noise.
    assert np.abs(r1["u_int"][:, 3:]).max() < 0.01
    assert np.abs(r0["u_int"][:, 0]).max() < 0.05


def test_acceleration_input_moves_force_into_the_motion_share() -> None:
    """Holding the object alone while accelerating at 2 m/s^2 along world x, no noise."""
    sp = SyntheticStreamParams(noise_force_N=0.0, noise_torque_Nm=0.0, squeeze_N=0.0)
    params = sp.load_share_params()
    R = matrix_from_quat(np.asarray(sp.q_world_ft))
    a = np.array([2.0, 0.0, 0.0])
    m, m_h = sp.object_mass_kg, sp.hand_mass_kg
    u_true = np.r_[m * a - m * GRAVITY, 0.0, 0.0, 0.0]  # the hand alone moves the object
    rest = ft_reading_from_hand_wrench(
        np.r_[-m * GRAVITY, 0, 0, 0], R, m_h, sp.p_ft_hand_com, sp.p_ft_grasp
    )
    moving = ft_reading_from_hand_wrench(u_true, R, m_h, sp.p_ft_hand_com, sp.p_ft_grasp, a)
    q = np.asarray(sp.q_world_ft)
    with_acc = LoadShareEstimator(params)
    without = LoadShareEstimator(params)
    for est in (with_acc, without):
        est.calibrate(np.tile(rest + np.asarray(sp.bias_ft), (100, 1)), q)
    acc6 = np.r_[a, 0.0, 0.0, 0.0]
    for k in range(200):
        e1 = with_acc.update(1e-3 * k, moving + np.asarray(sp.bias_ft), q, acc6)
        e0 = without.update(1e-3 * k, moving + np.asarray(sp.bias_ft), q)
    assert e1.alpha == pytest.approx(1.0, abs=1e-6) and e1.beta_f == pytest.approx(1.0)
    np.testing.assert_allclose(e1.u_int, 0.0, atol=1e-6)
    np.testing.assert_allclose(e1.f_world_on_object, u_true[:3], atol=1e-6)
    # Without the acceleration the inertial force of hand and object looks internal.
    assert e0.alpha == pytest.approx(1.0, abs=1e-6) and e0.beta_f == 0.0
    np.testing.assert_allclose(e0.u_int[:3], [(m + m_h) * 2.0, 0.0, 0.0], atol=1e-6)


def test_fast_static_path_equals_split_wrench() -> None:
    """The no-acceleration path inlines eq. 7; with a zero acceleration split_wrench runs."""
    sp = SyntheticStreamParams(seed=8, squeeze_N=2.0)
    s, e_fast, n_cal = _calibrated(sp)
    _, e_split, _ = _calibrated(sp)
    fast = _run(s, e_fast, n_cal)
    slow = _run(s, e_split, n_cal, accel=np.zeros((len(s), 6)))
    np.testing.assert_allclose(fast["alpha"], slow["alpha"], atol=1e-12)
    np.testing.assert_allclose(fast["u_int"], slow["u_int"], atol=1e-12)
    np.testing.assert_allclose(fast["alpha_raw"], slow["alpha_raw"], atol=1e-12)
    # And split_wrench itself agrees on the last filtered wrench.
    last = e_fast._last
    u = np.r_[last.f_world_on_object, last.u_int[3:]]
    ref = split_wrench(u, np.zeros(6), np.r_[0, 0, sp.object_mass_kg * G, 0, 0, 0])
    assert ref.alpha == pytest.approx(last.alpha, abs=1e-12)


# --------------------------------------------------------------------------- bad samples


def test_nan_samples_hold_the_last_estimate_and_are_flagged() -> None:
    sp = SyntheticStreamParams(seed=9, nan_every=37)
    stream, est, n_cal = _calibrated(sp)
    r = _run(stream, est, n_cal)
    bad = np.isnan(stream.wrench_ft[n_cal:, 0])
    assert bad.sum() > 20 and est.n_rejected == bad.sum()
    assert not r["valid"][bad].any() and r["valid"][~bad].all()
    assert all(f == "nonfinite" for f, b in zip(r["flags"], bad, strict=True) if b)
    idx = np.flatnonzero(bad)
    np.testing.assert_array_equal(r["alpha"][idx], r["alpha"][idx - 1])
    np.testing.assert_array_equal(r["u_int"][idx], r["u_int"][idx - 1])
    # Tracking survives the gaps (same bound as without NaN, lag-compensated).
    good = ~bad
    lagged = _lagged_alpha(sp, r["t"], sp.load_share_params().time_constant_s)
    assert np.abs(r["alpha"][good] - lagged[good]).max() < 0.02


@pytest.mark.parametrize("compiled", [pytest.param(True, marks=needs_numba), False])
def test_every_kind_of_bad_sample_is_rejected_without_raising(compiled: bool) -> None:
    sp = SyntheticStreamParams(seed=10)
    stream, est, n_cal = _calibrated(sp, compiled=compiled)
    w, q = stream.wrench_ft[n_cal], stream.q_world_ft[0]
    good = est.update(0.600, w, q)
    assert good.valid and good.flags == ""
    cases = [
        (0.601, None, q, None, "missing"),
        (0.602, w[:5], q, None, "shape"),
        (0.603, "abc", q, None, "shape"),
        (0.604, w, q[:3], None, "shape"),
        (0.605, w, q, np.zeros(3), "shape"),
        (0.606, np.r_[w[:5], np.inf], q, None, "nonfinite"),
        (0.607, w, np.r_[np.nan, q[1:]], None, "nonfinite"),
        (0.608, w, q, np.full(6, np.nan), "nonfinite"),
        (0.6081, w, q, np.r_[0.0, 0.0, 0.0, 0.0, -np.inf, 0.0], "nonfinite"),
        (0.6082, w, q, np.full(6, 1e200), "nonfinite"),  # finite, but its square is not
        (0.6083, w, q, "abc", "shape"),
        (0.609, w, 1.1 * q, None, "quat"),
        (0.600, w, q, None, "time"),
        (float("nan"), w, q, None, "time"),
    ]
    for t, wi, qi, ai, flag in cases:
        e = est.update(t, wi, qi, ai)
        assert not e.valid and e.flags.split("|")[0] == flag, (flag, e.flags)
        assert e.alpha == good.alpha and e.f_world_on_object is good.f_world_on_object
        assert flag in FLAGS
    assert est.n_rejected == len(cases)
    # Stale after max_stale_s (10 ms) without a good sample; inf when the stamp is unusable.
    e = est.update(0.6105, None, q)
    assert e.stale_s == pytest.approx(0.0105) and "stale" in e.flags.split("|")
    assert est.update(float("nan"), None, q).stale_s == math.inf
    # A slightly denormalised quaternion (float32 round-off) is accepted and renormalised.
    assert est.update(0.611, w, q * (1 + 1e-5)).valid
    # After the bad accelerations, a good one is used (the motion share appears).
    e = est.update(0.612, w, q, np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert e.valid and e.flags == "" and e.beta_f > 0.0


def test_outlier_gate_rejects_a_spike_and_accepts_a_real_step() -> None:
    sp = SyntheticStreamParams(seed=11)
    stream, est, n_cal = _calibrated(sp)
    R = matrix_from_quat(np.asarray(sp.q_world_ft))
    q = stream.q_world_ft[0]
    spike = np.r_[R.T @ np.array([0.0, 0.0, 5.0]), 0.0, 0.0, 0.0]
    for k in range(n_cal, n_cal + 100):
        before = est.update(stream.t_s[k], stream.wrench_ft[k], q)
    k = n_cal + 100
    e = est.update(stream.t_s[k], stream.wrench_ft[k] + spike, q)
    assert not e.valid and e.flags == "outlier" and e.alpha == before.alpha
    assert est.update(stream.t_s[k + 1], stream.wrench_ft[k + 1], q).valid
    # The object is dropped: the load vanishes at once. Accepted after 5 samples.
    u_empty = np.zeros(6)
    empty = ft_reading_from_hand_wrench(
        u_empty, R, sp.hand_mass_kg, sp.p_ft_hand_com, sp.p_ft_grasp
    )
    flags = [
        est.update(stream.t_s[j], empty + np.asarray(sp.bias_ft), q).flags
        for j in range(k + 2, k + 102)
    ]
    assert flags[:4] == ["outlier"] * 4 and flags[4] == "step" and set(flags[5:]) == {""}
    assert est.update(stream.t_s[k + 102], empty + np.asarray(sp.bias_ft), q).alpha < 1e-3
    # With the gate off, the same spike goes through the filter.
    _, off, _ = _calibrated(sp, outlier_sigma=0.0)
    for j in range(n_cal, n_cal + 100):
        off.update(stream.t_s[j], stream.wrench_ft[j], q)
    e_off = off.update(stream.t_s[k], stream.wrench_ft[k] + spike, q)
    assert e_off.valid and e_off.alpha < before.alpha - 0.03


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    ("field", "value", "error"),
    [
        ("object_mass_kg", 0.0, PhysicsError),
        ("object_mass_kg", -0.5, PhysicsError),
        ("object_mass_kg", float("nan"), PhysicsError),
        ("hand_mass_kg", -0.1, PhysicsError),
        ("p_ft_grasp", (0.0, 0.1), ConfigError),
        ("p_ft_hand_com", (0.0, float("inf"), 0.0), ConfigError),
        ("object_inertia_kgm2", (1e-3, 1e-3, 5e-3), PhysicsError),  # triangle inequality
        ("object_inertia_kgm2", (1e-3, 1e-3), PhysicsError),
        ("time_constant_s", -0.01, ConfigError),
        ("calibration_duration_s", 0.0, ConfigError),
        ("calibration_min_samples", 1, ConfigError),
        ("max_stale_s", 0.0, ConfigError),
        ("outlier_sigma", -1.0, ConfigError),
        ("outlier_max_consecutive", 0, ConfigError),
    ],
)
def test_bad_params_raise_config_errors(field: str, value: object, error: type) -> None:
    with pytest.raises(error, match=field):
        LoadShareParams(**{field: value})
    assert issubclass(error, ConfigError)


def test_default_params_are_the_papers() -> None:
    p = LoadShareParams()
    assert p.object_mass_kg == 0.556  # seed 000 VI-2
    assert 0.01 <= p.time_constant_s <= 0.02
    assert p.rigid_object().mass_kg == 0.556


# --------------------------------------------------------------------------- synthetic stream


def test_synthetic_stream_truth_and_determinism() -> None:
    sp = SyntheticStreamParams(seed=3)
    a, b = synthetic_handover_stream(sp), synthetic_handover_stream(sp)
    np.testing.assert_array_equal(a.wrench_ft, b.wrench_ft)
    c = synthetic_handover_stream(SyntheticStreamParams(seed=4))
    assert not np.array_equal(a.wrench_ft, c.wrench_ft)
    assert len(a) == 2001 and a.wrench_ft.shape == (2001, 6) and a.q_world_ft.shape == (2001, 4)
    np.testing.assert_allclose(np.diff(a.t_s), 1e-3)
    assert np.all(a.alpha_true[a.static_mask] == 1.0) and np.allclose(
        a.alpha_true[a.t_s >= 1.4], 0.0, atol=1e-12
    )
    assert np.all(np.diff(a.alpha_true) <= 0.0)
    # Minimum-jerk ramp: half the load at the middle of the transfer.
    assert a.alpha_true[np.searchsorted(a.t_s, 1.2)] == pytest.approx(0.5, abs=1e-9)
    # The truth is consistent: hand wrench = load share of the weight + internal wrench.
    weight = np.array([0, 0, sp.object_mass_kg * G, 0, 0, 0])
    np.testing.assert_allclose(a.u_hand_true, a.alpha_true[:, None] * weight + a.u_int_true)
    assert a.u_int_true[:, 0].max() == pytest.approx(sp.squeeze_N, rel=1e-3)
    # Static readings = weight of hand and object (+ bias) in the sensor frame, on average.
    R = matrix_from_quat(np.asarray(sp.q_world_ft))
    f_world = R @ (a.wrench_ft[a.static_mask, :3].mean(axis=0) - np.asarray(sp.bias_ft[:3]))
    np.testing.assert_allclose(f_world, (sp.hand_mass_kg + sp.object_mass_kg) * GRAVITY, atol=0.01)


def test_synthetic_stream_fault_injection_and_params() -> None:
    s = synthetic_handover_stream(SyntheticStreamParams(seed=1, nan_prob=0.05))
    bad = np.isnan(s.wrench_ft).any(axis=1)
    assert not bad[s.static_mask].any()  # the calibration window stays clean
    assert 0.03 < bad[~s.static_mask].mean() < 0.07
    for kwargs in (
        {"duration_s": 1.0, "t_transfer_start_s": 0.8},
        {"transfer_duration_s": 0.0},
        {"object_mass_kg": -1.0},
        {"nan_prob": 1.5},
        {"nan_every": -1},
        {"q_world_ft": (1.0, 1.0, 0.0, 0.0)},
        {"bias_ft": (0.0, 0.0)},
        {"seed": -1},
    ):
        with pytest.raises(ConfigError):
            SyntheticStreamParams(**kwargs)


# --------------------------------------------------------------------------- compiled kernel


def _faulty_stream(seed: int):
    """A synthetic handover with NaN samples (and a 15 ms run of them), spikes, a
    dropped-object step, a stamp that does not advance, a slightly denormalised
    quaternion and a gap."""
    sp = SyntheticStreamParams(seed=seed, nan_prob=0.02, squeeze_N=2.0)
    stream = synthetic_handover_stream(sp)
    rng = np.random.default_rng(seed)
    t = stream.t_s.copy()
    w = stream.wrench_ft.copy()
    q = stream.q_world_ft.copy()
    n = len(t)
    spikes = rng.choice(np.arange(600, n - 300), 15, replace=False)
    w[spikes, :3] += rng.normal(0.0, 5.0, (15, 3))
    w[n - 250 :, :3] -= w[n - 251, :3] - w[0, :3] * 0.5  # a sudden, lasting change: a step
    t[700] = t[699]  # a stamp that does not advance
    w[1000:1015] = np.nan  # 15 ms without a good sample: stale
    q[800:900] *= 1.0 + 2e-4  # within the quaternion tolerance: renormalised
    t[1200:] += 0.05  # a gap longer than max_stale_s
    return sp, stream, t, w, q


def _fields(e) -> tuple:
    return (
        e.t_s,
        e.alpha,
        e.alpha_raw,
        e.f_world_on_object,
        e.u_int,
        e.beta_f,
        e.valid,
        e.stale_s,
        e.flags,
    )


def _assert_same_estimates(a, b) -> None:
    fa, fb = _fields(a), _fields(b)
    for x, y in zip(fa, fb, strict=True):
        if isinstance(x, np.ndarray):
            assert not x.flags.writeable and not y.flags.writeable
            np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-12)
        elif isinstance(x, float):
            np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-12)
        else:
            assert x == y


@needs_numba
@pytest.mark.parametrize(
    ("seed", "overrides"),
    [
        (0, {}),
        (1, {}),
        (2, {"time_constant_s": 0.0}),
        (3, {"outlier_sigma": 0.0}),
        (4, {"outlier_max_consecutive": 1}),
    ],
)
def test_compiled_update_equals_the_numpy_reference(seed: int, overrides: dict) -> None:
    """Kernel vs reference on a faulty stream: every field of every estimate, the counters."""
    sp, stream, t, w, q = _faulty_stream(seed)
    params = sp.load_share_params(**overrides)
    cal = stream.t_s < CAL_S
    n_cal = int(np.count_nonzero(cal))
    ests = [LoadShareEstimator(params, compiled=c) for c in (True, False)]
    assert [e.compiled for e in ests] == [True, False]
    for est in ests:
        est.calibrate(stream.wrench_ft[cal], stream.q_world_ft[0], t_end_s=t[n_cal - 1])
    flags = set()
    for k in range(n_cal, len(t)):
        a, b = (est.update(t[k], w[k], q[k]) for est in ests)
        _assert_same_estimates(a, b)
        flags.update(a.flags.split("|"))
    assert {"", "nonfinite", "time", "stale"} <= flags
    if overrides.get("outlier_sigma", 10.0) > 0:  # with a run of 1, every jump is a step
        assert "step" in flags and ("outlier" in flags) == (
            "outlier_max_consecutive" not in overrides
        )
    for name in ("n_updates", "n_rejected", "n_outliers"):
        assert getattr(ests[0], name) == getattr(ests[1], name), name
    np.testing.assert_allclose(ests[0]._xu, ests[1]._xu, rtol=1e-10, atol=1e-12)


@needs_numba
def test_compiled_update_equals_the_reference_with_an_acceleration() -> None:
    """The motion-share path (and the decay of the motion wrench after the last
    acceleration sample) agrees too, and so do the empty-hand calibration and
    a streaming calibration."""
    sp, stream, t, w, q = _faulty_stream(3)
    rng = np.random.default_rng(3)
    accel = np.zeros((len(t), 6))
    accel[:, :3] = rng.normal(0.0, 0.5, (len(t), 3))
    accel[:, 3:] = rng.normal(0.0, 2.0, (len(t), 3))
    cal = stream.t_s < CAL_S
    n_cal = int(np.count_nonzero(cal))
    for in_hand in (True, False):
        ests = [LoadShareEstimator(sp.load_share_params(), compiled=c) for c in (True, False)]
        for est in ests:
            est.calibrate(stream.wrench_ft[cal], stream.q_world_ft[0], in_hand, t[n_cal - 1])
        for k in range(n_cal, 1900):
            acc = accel[k] if k < 1400 else None  # then without: the motion wrench decays
            a, b = (est.update(t[k], w[k], q[k], acc) for est in ests)
            _assert_same_estimates(a, b)
        assert not ests[0]._moving and not ests[1]._moving
    ests = [LoadShareEstimator(sp.load_share_params(), compiled=c) for c in (True, False)]
    for est in ests:
        est.begin_calibration()
    for k in range(1000):
        a, b = (est.update(t[k], w[k], q[k]) for est in ests)
        _assert_same_estimates(a, b)
    assert ests[0].calibrated and ests[1].calibrated


@needs_numba
def test_compiled_update_raises_the_same_error_before_calibration() -> None:
    for compiled in (True, False):
        est = LoadShareEstimator(compiled=compiled)
        with pytest.raises(HandoverError, match="not calibrated"):
            est.update(0.0, np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0]))


def _moving_stream(seed: int, inertia: tuple[float, float, float] | None = None):
    """A hand that carries the object while the load passes to a partner, and its acceleration.

    0.5 s static (the calibration), then 1.5 s in which the wrist turns by a
    random rotation, the hand accelerates (random sinusoids, up to ~2 m/s^2
    and ~8 rad/s^2), alpha ramps from 1 to 0 and the hand carries the same
    share of the object's motion wrench, plus a squeeze and sensor noise.
    Faults: NaN, inf and overflowing accelerations, NaN readings, spikes, a
    stamp that does not advance, stretches without an acceleration (the
    motion wrench decays), a gap longer than ``max_stale_s``.

    Returns:
        ``(params, t, w, q, acc, n_cal)`` with ``acc`` a list of ``(6,)`` or ``None``.
    """
    sp = SyntheticStreamParams(seed=seed)
    params = sp.load_share_params(object_inertia_kgm2=inertia)
    obj = params.rigid_object()
    rng = np.random.default_rng(seed)
    n, n_cal = 2000, 500
    t = 1e-3 * np.arange(n)
    q0 = np.asarray(sp.q_world_ft)
    q1 = quat_mul(quat_from_axis_angle(rng.normal(0.0, 0.6, 3)), q0)
    s = np.clip((t - 0.5) / 1.5, 0.0, 1.0)
    q = quat_slerp(q0, q1, s)
    R = matrix_from_quat(q)
    freq = rng.uniform(1.0, 3.0, 6)
    phase = rng.uniform(0.0, 2 * np.pi, 6)
    amp = np.r_[[1.5] * 3, [6.0] * 3]
    acc = amp * np.sin(2 * np.pi * freq * t[:, None] + phase) * (t[:, None] >= 0.5)
    alpha = 1.0 - minimum_jerk(0.0, 1.0, 0.4, t - 1.0)[0]
    g_o = np.r_[-obj.mass_kg * GRAVITY, 0.0, 0.0, 0.0]
    u_mot = motion_wrench_series(obj, acc, np.zeros((n, 3)), R)
    squeeze = np.zeros((n, 6))
    squeeze[:, 0] = 1.5 * np.sin(np.pi * np.clip(t - 1.0, 0.0, 0.4) / 0.4) ** 2
    u_hand = alpha[:, None] * (g_o + u_mot) + squeeze
    w = ft_reading_from_hand_wrench(
        u_hand, R, sp.hand_mass_kg, sp.p_ft_hand_com, sp.p_ft_grasp, acc[:, :3]
    )
    w += np.asarray(sp.bias_ft) + rng.normal(size=(n, 6)) * np.r_[[0.05] * 3, [0.002] * 3]
    # Faults after the calibration.
    late = np.arange(n_cal + 10, n - 10)
    spikes = rng.choice(late, 12, replace=False)
    w[spikes, :3] += rng.normal(0.0, 5.0, (12, 3))
    w[rng.choice(late, 20, replace=False)] = np.nan
    w[1500:1515] = np.nan  # 15 ms without a good sample: stale
    t[900] = t[899]  # a stamp that does not advance
    t[1700:] += 0.05  # a gap longer than max_stale_s
    accs: list[np.ndarray | None] = list(acc)
    for k in rng.choice(late, 20, replace=False):
        accs[k] = np.full(6, np.nan)
    for k in rng.choice(late, 5, replace=False):
        accs[k] = np.r_[0.0, np.inf, 0.0, 0.0, 0.0, 0.0]
    accs[1111] = np.full(6, 1e200)  # finite, but its square overflows
    for k in (*range(1300, 1450), *rng.choice(late, 30, replace=False)):
        accs[k] = None  # the motion wrench decays, and comes back
    return params, t, w, q, accs, n_cal


@needs_numba
@pytest.mark.parametrize(
    ("seed", "inertia", "overrides"),
    [
        (0, None, {}),
        (1, (2e-3, 3e-3, 4e-3), {}),
        (2, (1e-3, 2.5e-3, 3e-3), {"time_constant_s": 0.0}),
        (3, None, {"outlier_sigma": 0.0}),
        (4, (2e-3, 2e-3, 3.5e-3), {"outlier_max_consecutive": 1}),
    ],
)
def test_compiled_update_equals_the_reference_on_random_moving_streams(
    seed: int, inertia: tuple[float, float, float] | None, overrides: dict
) -> None:
    """Kernel vs reference with accelerations every tick (and bad ones): every field, the state."""
    params, t, w, q, accs, n_cal = _moving_stream(seed, inertia)
    params = LoadShareParams(**{**params.__dict__, **overrides})
    ests = [LoadShareEstimator(params, compiled=c) for c in (True, False)]
    for est in ests:
        est.calibrate(w[:n_cal], q[0], t_end_s=t[n_cal - 1])
    flags: set[str] = set()
    betas = []
    for k in range(n_cal, len(t)):
        a, b = (est.update(t[k], w[k], q[k], accs[k]) for est in ests)
        _assert_same_estimates(a, b)
        flags.update(a.flags.split("|"))
        betas.append(a.beta_f)
        acc = accs[k]
        if acc is not None and not math.isfinite(sum(x * x for x in acc.tolist())):
            assert not a.valid and a.flags.startswith("nonfinite"), (k, a.flags)
    assert {"", "nonfinite", "time", "stale"} <= flags
    if overrides.get("outlier_sigma", 10.0) > 0:
        assert "step" in flags or "outlier" in flags
    # The motion share is exercised inside (0, 1), not only at its clamps.
    beta_f = np.asarray(betas)
    assert ((beta_f > 0.05) & (beta_f < 0.95)).sum() > 50 and (beta_f == 0.0).any()
    for name in ("n_updates", "n_rejected", "n_outliers"):
        assert getattr(ests[0], name) == getattr(ests[1], name), name
    for name in ("_xu", "_xm"):
        np.testing.assert_allclose(
            getattr(ests[0], name), getattr(ests[1], name), rtol=1e-10, atol=1e-12
        )
    assert ests[0]._moving == ests[1]._moving


@pytest.mark.parametrize("compiled", [pytest.param(True, marks=needs_numba), False])
def test_turning_with_the_object_is_not_a_change_of_load(compiled: bool) -> None:
    """A lone holder at a tilted wrist accelerating and turning: alpha 1, no internal wrench.

    The hand supplies the whole motion wrench ``[m a; R J R^T omega_dot]`` of an
    object with distinct principal moments, so the split gives it beta = 1 and
    nothing internal; without the acceleration the same readings show the
    inertial force and torque as internal wrench.
    """
    sp = SyntheticStreamParams(noise_force_N=0.0, noise_torque_Nm=0.0)
    params = sp.load_share_params(object_inertia_kgm2=(2e-3, 3e-3, 4e-3))
    obj = params.rigid_object()
    q = quat_mul(quat_from_axis_angle(np.array([0.3, -0.5, 0.2])), np.asarray(sp.q_world_ft))
    R = matrix_from_quat(q)
    acc = np.array([0.5, -0.4, 0.3, 4.0, -6.0, 5.0])
    u_mot = motion_wrench(obj, acc, np.zeros(3), R)
    assert np.abs(u_mot[3:]).min() > 1e-3  # R J R^T is not isotropic: the rotation matters
    g_o = np.r_[-obj.mass_kg * GRAVITY, 0.0, 0.0, 0.0]
    args = (R, sp.hand_mass_kg, sp.p_ft_hand_com, sp.p_ft_grasp)
    rest = ft_reading_from_hand_wrench(g_o, *args) + np.asarray(sp.bias_ft)
    moving = ft_reading_from_hand_wrench(g_o + u_mot, *args, acc[:3]) + np.asarray(sp.bias_ft)
    ests = [LoadShareEstimator(params, compiled=compiled) for _ in range(2)]
    for est in ests:
        est.calibrate(np.tile(rest, (100, 1)), q)
    for k in range(300):
        e1 = ests[0].update(1e-3 * k, moving, q, acc)
        e0 = ests[1].update(1e-3 * k, moving, q)
    assert e1.valid and e1.alpha == pytest.approx(1.0, abs=1e-9)
    assert e1.beta_f == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(e1.u_int, 0.0, atol=1e-9)
    # Without it: the object's motion wrench, plus the hand's inertial force m_h a
    # misread as the hand's push, and its moment about the grasp point.
    assert e0.beta_f == 0.0
    m_h, a = sp.hand_mass_kg, acc[:3]
    r_grasp_hand_com = R @ (np.asarray(sp.p_ft_hand_com) - np.asarray(sp.p_ft_grasp))
    np.testing.assert_allclose(e0.u_int[:3], (obj.mass_kg + m_h) * a, atol=1e-9)
    np.testing.assert_allclose(
        e0.u_int[3:], u_mot[3:] + m_h * np.cross(r_grasp_hand_com, a), atol=1e-9
    )


@needs_numba
def test_compiled_update_takes_any_float_arrays_with_one_compiled_type() -> None:
    """Read-only, strided and list inputs give the reference's estimates, and the kernel
    keeps the one type its warm-up compiled (no compile inside the loop)."""
    from handoverkit.estimation import load_share

    params, t, w, q, accs, n_cal = _moving_stream(5)
    ests = [LoadShareEstimator(params, compiled=c) for c in (True, False)]
    for est in ests:
        est.calibrate(w[:n_cal], q[0], t_end_s=t[n_cal - 1])
    for k in range(n_cal, n_cal + 200):
        wk = np.repeat(w[k], 2)[::2]  # strided
        qk = q[k].copy()
        qk.flags.writeable = False
        acc = accs[k]
        ak = None if acc is None else (acc.tolist() if k % 2 else np.asfortranarray(acc[None])[0])
        a, b = (est.update(t[k], wk, qk, ak) for est in ests)
        _assert_same_estimates(a, b)
    assert len(load_share._update_kernel.signatures) == 1  # type: ignore[attr-defined]
