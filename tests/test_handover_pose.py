"""Handover-pose prediction from the partner's tracked hand (seed 000 V-C)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from handoverkit import jit
from handoverkit.errors import ConfigError, InputError
from handoverkit.estimation import handover_pose as hp
from handoverkit.estimation.handover_pose import (
    HandoverPoseParams,
    HandoverPosePredictor,
    LinearDSFit,
    closest_point_on_path,
    fit_linear_ds,
    rollout_linear_ds,
)
from handoverkit.motion.minimum_jerk import minimum_jerk

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)

RATE_HZ = 120.0
LATENCY_S = 0.010
NOISE_M = 0.001
TARGET = np.array([0.6, 0.0, 1.0])  # where the partner's hand stops
AWAY = np.array([1.0, 0.0, 0.0])  # the partner starts 1.2 m away along +x
# The robot's hand, beyond the handover point and off the reach line.
ROBOT = TARGET - 0.3 * AWAY + np.array([0.0, 0.1, 0.1])


def _track(hand, duration_s: float, seed: int, params: HandoverPoseParams | None = None):
    """Run a 120 Hz tracker (1 mm noise, 10 ms latency) into a predictor, predicting at 1 kHz.

    Returns times ``(n,)``, predictions ``(n, 3)``, true hand positions ``(n, 3)``,
    and the valid / converged flags ``(n,)``.
    """
    rng = np.random.default_rng(seed)
    t_track = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    meas = hand(t_track) + rng.normal(0.0, NOISE_M, (t_track.size, 3))
    pred = HandoverPosePredictor(params)
    t_ctrl = np.arange(0.0, duration_s, 0.001)
    out_p, valid, converged = [], [], []
    k = 0
    for t in t_ctrl:
        while k < t_track.size and t_track[k] <= t - LATENCY_S:  # delivered samples only
            assert pred.update(t_track[k], meas[k])
            k += 1
        h = pred.predict(ROBOT)
        out_p.append(h.p_world)
        valid.append(h.valid)
        converged.append(h.converged)
    return t_ctrl, np.array(out_p), hand(t_ctrl), np.array(valid), np.array(converged)


def _min_jerk_hand(t: np.ndarray) -> np.ndarray:
    return minimum_jerk(TARGET + 1.2 * AWAY, TARGET, 1.0, t)[0]


def _exponential_hand(t: np.ndarray) -> np.ndarray:
    """A hand that moves as a linear DS: x_dot = -(x - target) / 0.25 s."""
    return TARGET + 1.2 * AWAY * np.exp(-t / 0.25)[:, None]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_minimum_jerk_reach_converges_before_it_ends_and_stays_on_the_hand(seed: int) -> None:
    """1.2 m minimum-jerk reach in 1.0 s, 120 Hz tracker, 1 mm noise, 10 ms latency.

    Stated bounds: the prediction is within 3 cm of the reach's end point from
    t = 0.995 s on (before the reach ends), within 1 cm of the stopped hand from
    t = 1.35 s (one window after the stop), and flagged converged from 1.05 s.
    Why so late: a linear DS fitted to a minimum-jerk reach overshoots the goal
    until the last few percent of the reach (see the module docstring); the
    bound states what the paper's model achieves, it is not a tuning target.
    """
    t, p, hand, valid, converged = _track(_min_jerk_hand, 1.6, seed)
    err = np.linalg.norm(p - TARGET, axis=1)
    assert np.all(err[t >= 0.995] < 0.03)
    late = t >= 1.35
    assert np.all(np.linalg.norm(p[late] - hand[late], axis=1) < 0.01)
    assert valid[t >= 0.22].all() and not valid[t < 0.19].any()  # 24 samples + latency
    mid_reach = (t > 0.3) & (t < 0.9)
    assert converged[t >= 1.05].all() and not converged[mid_reach].any()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_motion_that_is_a_linear_ds_is_predicted_long_before_the_hand_arrives(seed: int) -> None:
    """An exponential approach (the model's own class): the goal is found within 3 cm
    from t = 0.3 s on, while the hand is still 36 cm away (11 cm at t = 0.6 s)."""
    t, p, hand, _, _ = _track(_exponential_hand, 1.0, seed)
    window = t >= 0.3
    err = np.linalg.norm(p[window] - TARGET, axis=1)
    assert err.max() < 0.03 and np.median(err) < 0.01
    assert np.linalg.norm(hand[np.searchsorted(t, 0.6)] - TARGET) > 0.1


def test_full_matrix_option_works_but_is_noisier() -> None:
    """``isotropic=False`` (full symmetric A): same goal, larger errors with 1 mm noise."""
    errs = {}
    for iso in (True, False):
        t, p, _, _, _ = _track(_exponential_hand, 1.0, 0, HandoverPoseParams(isotropic=iso))
        errs[iso] = np.median(np.linalg.norm(p[t >= 0.3] - TARGET, axis=1))
    assert errs[False] < 0.03
    assert errs[False] > errs[True]


def test_constant_velocity_line_predicts_the_closest_point_to_the_reference() -> None:
    """A hand passing the robot at 0.5 m/s: the handover point is the foot of the
    perpendicular from the robot to the line (while it lies ahead of the hand)."""
    rng = np.random.default_rng(0)
    p0 = np.array([1.0, -0.5, 1.1])
    v = np.array([0.0, 0.5, 0.0])
    ref = np.array([0.7, 0.0, 1.0])  # foot of the perpendicular: (1.0, 0.0, 1.1), at t = 1 s
    foot = np.array([1.0, 0.0, 1.1])
    pred = HandoverPosePredictor()
    for k in range(240):
        t = k / RATE_HZ
        pred.update(t, p0 + v * t + rng.normal(0.0, NOISE_M, 3))
        h = pred.predict(ref)
        if 0.4 <= t <= 1.0:  # the foot is 0-0.3 m ahead of the hand
            # 1.5 cm: the fitted direction's noise (about 0.02 rad) over 0.3 m.
            assert h.valid and np.linalg.norm(h.p_world - foot) < 0.015, t
            assert h.t_ahead_s >= 0.0
        if t >= 1.3:  # the hand has passed the foot: the closest point is the hand itself
            assert np.linalg.norm(h.p_world - (p0 + v * t)) < 0.01
            assert h.t_ahead_s < 0.05


def test_stopped_hand_prediction_stays_at_the_hand() -> None:
    rng = np.random.default_rng(3)
    here = np.array([0.5, 0.2, 1.05])
    pred = HandoverPosePredictor()
    for k in range(120):
        pred.update(k / RATE_HZ, here + rng.normal(0.0, NOISE_M, 3))
        h = pred.predict(ROBOT)
        if k >= 24:
            assert h.valid and h.converged
            assert np.linalg.norm(h.p_world - here) < 0.006


def test_bad_duplicate_and_out_of_order_samples_are_ignored() -> None:
    pred = HandoverPosePredictor()
    for k in range(30):
        assert pred.update(k / RATE_HZ, TARGET + 0.01 * k * AWAY)
    before = pred.predict(ROBOT)
    assert before.valid
    t_last = 29 / RATE_HZ
    cases = [
        (t_last + 0.008, np.array([np.nan, 0.0, 1.0]), "nonfinite"),
        (float("nan"), TARGET, "nonfinite"),
        (t_last + 0.008, TARGET[:2], "shape"),
        (t_last + 0.008, None, "shape"),
        (t_last, TARGET, "duplicate"),
        (t_last - 0.02, TARGET, "out_of_order"),
    ]
    for t, p, flag in cases:
        assert not pred.update(t, p)
        assert pred.last_flag == flag
    assert pred.n_rejected == len(cases) and pred.n_samples == 30
    after = pred.predict(ROBOT)
    assert after is before  # nothing new: the cached prediction is returned
    assert pred.update(t_last + 1 / RATE_HZ, TARGET + 0.2 * AWAY) and pred.last_flag == ""
    assert pred.predict(ROBOT) is not before


def test_before_enough_samples_the_latest_position_is_returned_invalid() -> None:
    pred = HandoverPosePredictor()
    h = pred.predict(ROBOT)
    assert not h.valid and h.n_samples == 0
    np.testing.assert_array_equal(h.p_world, ROBOT)
    for k in range(5):
        pred.update(k / RATE_HZ, TARGET + np.array([0.0, 0.01 * k, 0.0]))
    h = pred.predict(ROBOT)
    assert not h.valid and not h.converged and h.n_samples == 5
    np.testing.assert_array_equal(h.p_world, TARGET + np.array([0.0, 0.04, 0.0]))
    with pytest.raises(ValueError):  # read-only result
        h.p_world[0] = 0.0
    with pytest.raises(InputError, match="p_reference"):
        pred.predict([0.0, np.nan, 0.0])


def test_window_slides_and_a_tracking_gap_restarts_it() -> None:
    pred = HandoverPosePredictor()
    for k in range(200):
        pred.update(k / RATE_HZ, TARGET)
    assert pred.n_samples == 36  # 0.3 s at 120 Hz
    pred.update(200 / RATE_HZ + 0.5, TARGET)  # half a second without samples
    assert pred.n_samples == 1 and not pred.predict(ROBOT).valid


def test_cached_rollout_is_reused_for_a_moving_reference() -> None:
    pred = HandoverPosePredictor()
    for k in range(30):
        pred.update(k / RATE_HZ, TARGET + 0.02 * k * AWAY)
    a = pred.predict(ROBOT)
    assert pred.predict(ROBOT + 5e-5) is a  # below reference_tol_m
    b = pred.predict(ROBOT + np.array([0.0, 0.2, 0.0]))
    assert b is not a and b.t_ahead_s == pytest.approx(a.t_ahead_s, abs=0.5)


def test_fit_recovers_a_noise_free_linear_system_and_rollout_is_exact() -> None:
    rate = 2.0  # 1/s
    t = np.arange(36) / RATE_HZ
    start = TARGET + np.array([0.4, -0.2, 0.1])
    x = TARGET + (start - TARGET) * np.exp(-rate * t)[:, None]
    fit = fit_linear_ds(t, x, HandoverPoseParams(ridge_m=1e-6, speed_deadband_mps=0.0))
    np.testing.assert_allclose(fit.A, -rate * np.eye(3), atol=2e-3)
    goal = fit.p_world_start - np.linalg.solve(fit.A, fit.b_mps)
    np.testing.assert_allclose(goal, TARGET, atol=1e-3)
    # Closed-form rollout vs the matrix exponential of the augmented 4x4 system.
    A = np.array([[-1.5, 0.3, 0.0], [0.3, -2.0, 0.1], [0.0, 0.1, -1.0]])
    sys = LinearDSFit(A=A, b_mps=np.array([0.2, -0.1, 0.05]), p_world_start=TARGET)
    times, path = rollout_linear_ds(sys, 2.0, 0.01)
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = A, sys.b_mps
    for j in (0, 57, 200):
        z = expm(M * times[j]) @ np.r_[0.0, 0.0, 0.0, 1.0]
        np.testing.assert_allclose(path[j], TARGET + z[:3], atol=1e-12)


def test_closest_point_is_refined_between_samples() -> None:
    times = np.array([0.0, 1.0, 2.0])
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    p, t = closest_point_on_path(times, path, np.array([1.3, 0.5, 0.0]))
    np.testing.assert_allclose(p, [1.3, 0.0, 0.0])
    assert t == pytest.approx(1.3)
    p, t = closest_point_on_path(times, path, np.array([-1.0, 0.0, 0.0]))
    np.testing.assert_allclose(p, [0.0, 0.0, 0.0])
    assert t == 0.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("window_s", 0.0),
        ("rate_hz", -120.0),
        ("horizon_s", float("nan")),
        ("rollout_dt_s", 5.0),  # longer than the horizon
        ("sg_window_s", 0.5),  # longer than the window
        ("sg_order", 0),
        ("min_samples", 3),  # fewer than the Savitzky-Golay window (9 samples)
        ("isotropic", "yes"),
        ("ridge_m", 0.0),
        ("min_rate_hz", 0.0),
        ("speed_deadband_mps", -0.1),
        ("max_gap_s", 0.001),
    ],
)
def test_bad_params_raise_config_error(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        HandoverPoseParams(**{field: value})  # type: ignore[arg-type]


def test_default_params() -> None:
    p = HandoverPoseParams()
    assert p.sg_samples == 9 and p.window_s == 0.3 and p.horizon_s == 3.0


# --------------------------------------------------------------------------- compiled kernels


REFERENCE = np.array([0.3, 0.1, 0.9])  # the robot's hand in the kernel tests


def _views(p: HandoverPoseParams, vectors):
    """The fields of the kernels' ``(state, params, at)`` by name."""
    state, params, at = vectors
    k = int(params[at[hp.LAYOUT.index("n_ahead")]])
    return {
        **hp.LAYOUT.views("state", state, at, k=k),
        **hp.LAYOUT.views("params", params, at, k=k),
    }


def _kernel_path(t: np.ndarray, x: np.ndarray, p: HandoverPoseParams, vectors=None):
    """Run the fit kernel on a window; check its closest point against the reference's.

    Returns the rollout times, the path (a copy), the fitted rate and the vectors.
    """
    vectors = hp._kernel_vectors(p) if vectors is None else vectors
    f = _views(p, vectors)
    f["p_reference"][...] = REFERENCE
    point = np.empty(3)
    t_closest = hp._fit_rollout_kernel(t, x, *vectors, point)
    times, path = f["t_ahead"], f["path"].copy()
    p_ref, _ = closest_point_on_path(times, path, REFERENCE)
    np.testing.assert_allclose(point, p_ref, rtol=1e-12, atol=1e-15)
    # On a flattened-out path (a stopped hand) the time is ill-conditioned: the path
    # passes the same point then (see test_compiled_predictor_equals_the_numpy_reference).
    at = [np.interp(t_closest, times, path[:, i]) for i in range(3)]
    np.testing.assert_allclose(at, p_ref, rtol=0.0, atol=1e-9)
    return times.copy(), path, float(f["gain_rate"]), vectors


def _random_window(rng: np.random.Generator, p: HandoverPoseParams, kind: int):
    """Jittered stamps (``sg_samples`` to 36 of them) and positions of one of four motions."""
    n = int(rng.integers(p.sg_samples, max(p.sg_samples, 36) + 1))
    t = rng.uniform(0.0, 5.0) + np.cumsum(rng.uniform(0.6, 1.4, n)) / RATE_HZ
    if kind == 0:  # an exponential approach: an unclipped rate
        tau = rng.uniform(0.1, 0.5)
        x = TARGET + rng.normal(0.0, 0.4, 3) * np.exp(-(t - t[0]) / tau)[:, None]
    elif kind == 1:  # a stopped hand: the speed is inside the dead-band
        x = np.broadcast_to(TARGET, (n, 3)).copy()
    elif kind == 2:  # constant velocity: the rate sits on its bound
        x = TARGET + np.outer(t - t[0], rng.normal(0.0, 0.5, 3))
    else:  # noise only
        x = TARGET + rng.normal(0.0, 0.01, (n, 3))
    return t, x + rng.normal(0.0, NOISE_M, (n, 3))


def test_kernel_vectors_hold_the_parameters_and_the_reference_rollout_times() -> None:
    p = HandoverPoseParams(sg_window_s=0.1, horizon_s=1.5, rollout_dt_s=0.02, ridge_m=0.01)
    vectors = hp._kernel_vectors(p)
    f = _views(p, vectors)
    assert [float(f[k]) for k in ("sg_samples", "sg_order", "n_ahead")] == [13, 2, 76]
    assert [float(f[k]) for k in ("ridge_m", "min_rate_hz", "deadband_mps")] == [
        p.ridge_m, p.min_rate_hz, p.speed_deadband_mps,
    ]  # fmt: skip
    times, _ = rollout_linear_ds(LinearDSFit(-np.eye(3), np.zeros(3), np.zeros(3)), 1.5, 0.02)
    np.testing.assert_array_equal(f["t_ahead"], times)
    assert np.isnan(f["gain_rate"])
    state, params, _ = vectors
    assert state.size == hp.LAYOUT.size("state", k=76) == 3 + 1 + 76 + 3 * 76
    assert params.size == hp.LAYOUT.size("params", k=76) == 6 + 76


@needs_numba
@pytest.mark.parametrize("order", [1, 2, 3])
def test_fit_and_rollout_kernel_equals_the_numpy_reference(order: int) -> None:
    """Random windows (jittered stamps, 9 to 36 samples): moving, stopped (the dead-band),
    contracting fast (the rate unclipped) and slow (clipped at min_rate_hz)."""
    rng = np.random.default_rng(order)
    p = HandoverPoseParams(sg_order=order)
    n_rate = {True: 0, False: 0}
    for trial in range(40):
        t, x = _random_window(rng, p, trial % 4)
        times, ref = rollout_linear_ds(fit_linear_ds(t, x, p), p.horizon_s, p.rollout_dt_s)
        k_times, path, rate, vectors = _kernel_path(t, x, p)
        np.testing.assert_array_equal(k_times, times)
        np.testing.assert_allclose(path, ref, rtol=1e-10, atol=1e-12)
        n_rate[rate == -p.min_rate_hz] += 1
        # The cached gains of the same rate give the same path.
        _, again, _, _ = _kernel_path(t, x, p, vectors)
        np.testing.assert_array_equal(again, path)
    assert n_rate[True] > 5 and n_rate[False] > 5


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_fit_and_rollout_kernel_equals_the_reference_for_random_parameters(seed: int) -> None:
    """Every packed parameter matters: random ridge, rate bound, dead-band, window,
    degree and rollout grid give the reference's path; one state vector fed window
    after window (gains reused or recomputed) gives what fresh vectors give, bit for bit."""
    rng = np.random.default_rng(100 + seed)
    for _ in range(6):
        p = HandoverPoseParams(
            sg_window_s=float(rng.uniform(0.04, 0.18)),
            sg_order=int(rng.integers(1, 4)),
            horizon_s=float(rng.uniform(0.5, 4.0)),
            rollout_dt_s=float(rng.uniform(0.005, 0.05)),
            ridge_m=float(rng.uniform(1e-3, 0.05)),
            min_rate_hz=float(rng.uniform(0.2, 5.0)),
            speed_deadband_mps=float(rng.uniform(0.0, 0.1)),
        )
        shared = hp._kernel_vectors(p)
        for _ in range(12):
            t, x = _random_window(rng, p, int(rng.integers(0, 4)))
            fit = fit_linear_ds(t, x, p)
            times, ref = rollout_linear_ds(fit, p.horizon_s, p.rollout_dt_s)
            k_times, path, rate, _ = _kernel_path(t, x, p)
            np.testing.assert_array_equal(k_times, times)
            np.testing.assert_allclose(path, ref, rtol=1e-10, atol=1e-12)
            assert rate == pytest.approx(fit.A[0, 0], rel=1e-10)
            _, again, rate_again, _ = _kernel_path(t, x, p, shared)
            np.testing.assert_array_equal(again, path)
            assert rate_again == rate


@needs_numba
def test_closest_point_kernel_equals_the_numpy_reference() -> None:
    rng = np.random.default_rng(5)
    p = HandoverPoseParams()
    vectors = hp._kernel_vectors(p)
    f = _views(p, vectors)
    times, point = f["t_ahead"], np.empty(3)
    for trial in range(60):
        if trial % 3 == 0:  # a stopped hand: every point the same (zero-length segments)
            path = np.broadcast_to(rng.normal(0.0, 1.0, 3), (times.size, 3)).copy()
        else:
            path = np.cumsum(rng.normal(0.0, 0.01, (times.size, 3)), axis=0)
        f["path"][...] = path
        for ref in (rng.normal(0.0, 0.5, 3), path[0] - 0.1, path[-1] + 0.1, path[150]):
            f["p_reference"][...] = ref
            p_ref, t_ref = closest_point_on_path(times, path, ref)
            t_k = hp._closest_kernel(*vectors, point)
            np.testing.assert_allclose(point, p_ref, rtol=1e-12, atol=1e-15)
            assert t_k == pytest.approx(t_ref, rel=1e-12, abs=1e-15)
            np.testing.assert_array_equal(f["path"], path)  # the search only reads the path


@needs_numba
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_predictor_equals_the_numpy_reference(seed: int) -> None:
    """A minimum-jerk reach with noise, bad samples, a tracking gap and a long
    stream (the window buffer wraps), predicted at 1 kHz from a moving reference."""
    rng = np.random.default_rng(seed)
    preds = [HandoverPosePredictor(compiled=c) for c in (True, False)]
    assert [p.compiled for p in preds] == [True, False]
    t_track = np.arange(0.0, 4.0, 1.0 / RATE_HZ)
    t_track[300:] += 0.3  # a gap: the window restarts
    meas = _min_jerk_hand(t_track % 1.6) + rng.normal(0.0, NOISE_M, (t_track.size, 3))
    meas[rng.choice(t_track.size, 10, replace=False)] = np.nan
    k, n_valid, n_same_t = 0, 0, 0
    for t in np.arange(0.0, 4.3, 0.001):
        while k < t_track.size and t_track[k] <= t - LATENCY_S:
            used = [p.update(t_track[k], meas[k]) for p in preds]
            assert used[0] == used[1] and preds[0].last_flag == preds[1].last_flag
            k += 1
        ref = ROBOT + 0.05 * np.sin(t) * AWAY
        a, b = (p.predict(ref) for p in preds)
        np.testing.assert_allclose(a.p_world, b.p_world, rtol=1e-10, atol=1e-12)
        assert not a.p_world.flags.writeable
        if a.valid:
            # Where the rollout has flattened out (the hand all but stopped), points
            # 1e-8 m apart are equally close and the time of the closest one is
            # ill-conditioned: check that the reference passes the point then.
            path_t, path = preds[1]._path_t, preds[1]._path
            assert path_t is not None and path is not None
            at = [np.interp(a.t_ahead_s, path_t, path[:, i]) for i in range(3)]
            np.testing.assert_allclose(at, b.p_world, rtol=0.0, atol=1e-9)
            n_same_t += a.t_ahead_s == pytest.approx(b.t_ahead_s, rel=1e-10, abs=1e-12)
        else:
            assert a.t_ahead_s == b.t_ahead_s == 0.0
        assert (a.valid, a.converged, a.n_samples) == (b.valid, b.converged, b.n_samples)
        n_valid += a.valid
    assert preds[0].n_rejected == preds[1].n_rejected == 10
    # The times differ only on the flat tails of stopped-hand rollouts (about 5 %).
    assert n_valid > 3000 and n_same_t > 0.9 * n_valid


def test_full_matrix_runs_the_reference() -> None:
    assert not HandoverPosePredictor(HandoverPoseParams(isotropic=False), compiled=None).compiled
    assert HandoverPosePredictor(compiled=False).compiled is False
