"""Visual servoing on 3-D features with the disturbance EKF (seed 004 II-B, eq. 4-15)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from handoverkit.control import visual_servo as vs
from handoverkit.control.visual_servo import (
    VisualServoController,
    VisualServoEKF,
    VisualServoParams,
    feature_model_jacobians,
    feature_rotation_matrix,
    feature_step_matrix,
    interaction_matrix,
    predict_features,
    twist_world_from_camera,
)
from handoverkit.errors import ConfigError, InputError
from handoverkit.spatial import matrix_from_quat, quat_from_axis_angle, skew

T_CAM = 1.0 / 60.0  # s, the paper's camera rate
LAMBDA = 0.8  # 1/s, Table I
# four keypoints of a planar face ~0.3 m in front of the camera (camera frame, m)
TARGET = np.array(
    [[0.05, 0.05, 0.30], [-0.05, 0.05, 0.30], [-0.05, -0.05, 0.32], [0.05, -0.05, 0.31]]
)
V_D = np.array([0.02, -0.01, 0.015, 0.05, -0.03, 0.04])  # m/s, rad/s


def _twist_matrix(xi: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of the body twist ``[v; omega]``: ``T(t) = expm(t hat(xi))``."""
    out = np.zeros((4, 4))
    out[:3, :3] = skew(xi[3:])
    out[:3, 3] = xi[:3]
    return out


def _seen_after(points: np.ndarray, xi: np.ndarray, t: float) -> np.ndarray:
    """World-fixed points (the camera frame at t = 0) seen from the camera at ``t``."""
    pose = scipy.linalg.expm(t * _twist_matrix(xi))  # camera in the t = 0 frame
    homogeneous = np.c_[points, np.ones(len(points))]
    return (np.linalg.solve(pose, homogeneous.T).T)[:, :3]


def _quadrature(fun, t_end: float, n: int = 60) -> np.ndarray:
    x, w = np.polynomial.legendre.leggauss(n)
    return sum(
        0.5 * t_end * wi * fun(0.5 * t_end * (xi + 1.0)) for xi, wi in zip(x, w, strict=True)
    )


def _central_difference(fun, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Jacobian of ``fun`` at ``x`` by central differences, ``(len(fun(x)), len(x))``."""
    return np.stack([(fun(x + h * e) - fun(x - h * e)) / (2.0 * h) for e in np.eye(x.size)], axis=1)


def _rk4(s: np.ndarray, v: np.ndarray, t_end: float, n: int) -> np.ndarray:
    """Eq. 6, ``s_dot = S_bar^T(omega) s - v_bar``, integrated by RK4 in ``n`` steps."""
    lin, w = v[:3], v[3:]

    def rhs(x: np.ndarray) -> np.ndarray:
        return x @ skew(w) - lin  # row i: (S(w)^T s_i)^T = s_i^T S(w)

    h = t_end / n
    x = s.reshape(-1, 3).copy()
    for _ in range(n):
        k1 = rhs(x)
        k2 = rhs(x + 0.5 * h * k1)
        k3 = rhs(x + 0.5 * h * k2)
        k4 = rhs(x + h * k3)
        x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x.reshape(s.shape)


def _run_loop(
    v_d: np.ndarray,
    steps: int,
    *,
    use_ekf: bool,
    s0: np.ndarray | None = None,
    noise_m: float = 0.0,
    seed: int = 0,
    params: VisualServoParams | None = None,
):
    """Closed loop on the paper's plant: the features move with ``v_c + v_d`` (eq. 10)."""
    rng = np.random.default_rng(seed)
    ctl = VisualServoController(TARGET, params, use_ekf=use_ekf)
    s = (TARGET + np.array([0.02, -0.01, 0.03])).ravel() if s0 is None else s0.ravel().copy()
    commands = []
    for _ in range(steps):
        y = s + noise_m * rng.standard_normal(s.size) if noise_m else s
        cmd = ctl.step(y, T_CAM)
        commands.append(cmd)
        s = predict_features(s, cmd.twist_cam + v_d, T_CAM)
    return commands, s


# --------------------------------------------------------------------------- parameters


def test_defaults_are_seed_004_table_i():
    p = VisualServoParams()
    assert p.lambda_gain == 0.8
    assert p.eps_vs == 0.0075
    assert p.process_cov_vd == (5e-7, 5e-7, 5e-7, 20e-7, 20e-7, 20e-7)  # N = diag(5 I, 20 I) 1e-7
    assert p.process_cov_s == 1e-7  # H = 1e-7 I_3N
    assert p.measurement_cov_s == 1e-7  # X = 1e-7 I_3N
    assert p.initial_cov_vd == p.process_cov_vd  # not in the paper: one step's N


def test_the_filter_uses_the_table_i_covariances():
    ekf = VisualServoEKF(TARGET)
    m = TARGET.size
    np.testing.assert_array_equal(ekf._process_cov, np.diag([1e-7] * m + [5e-7] * 3 + [2e-6] * 3))
    np.testing.assert_array_equal(ekf._measurement_cov, 1e-7 * np.eye(m))
    np.testing.assert_array_equal(ekf.cov_, np.diag([1e-7] * m + [5e-7] * 3 + [2e-6] * 3))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("lambda_gain", 0.0),
        ("lambda_gain", -0.8),
        ("lambda_gain", math.nan),
        ("lambda_gain", math.inf),
        ("lambda_gain", True),
        ("lambda_gain", "0.8"),
        ("eps_vs", -0.001),
        ("eps_vs", math.nan),
        ("process_cov_s", 0.0),
        ("measurement_cov_s", -1e-7),
        ("process_cov_vd", (1e-7,) * 5),
        ("process_cov_vd", (1e-7,) * 5 + (0.0,)),
        ("process_cov_vd", (1e-7,) * 5 + (math.nan,)),
        ("process_cov_vd", "abcdef"),
        ("process_cov_vd", 1e-7),
        ("initial_cov_vd", (1e-7,) * 7),
    ],
)
def test_bad_params_are_rejected(field, value):
    with pytest.raises(ConfigError, match=f"VisualServoParams.{field}"):
        VisualServoParams(**{field: value})


def test_params_take_any_sequence_and_store_a_tuple():
    p = VisualServoParams(process_cov_vd=np.full(6, 1e-6), initial_cov_vd=[1e-4] * 6, eps_vs=0.0)
    assert p.process_cov_vd == (1e-6,) * 6 and p.initial_cov_vd == (1e-4,) * 6
    assert p.eps_vs == 0.0  # the paper's first experiment: never leave the servoing
    hash(p)  # frozen and hashable


def test_owners_reject_what_is_not_their_params():
    with pytest.raises(ConfigError, match=r"VisualServoEKF\.params"):
        VisualServoEKF(TARGET, {"lambda_gain": 1.0})  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="use_ekf"):
        VisualServoController(TARGET, use_ekf=1)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- the model


def test_interaction_matrix_matches_a_rigid_camera_motion():
    rng = np.random.default_rng(0)
    for _ in range(5):
        pts = rng.uniform(-0.2, 0.2, (6, 3)) + np.array([0.0, 0.0, 0.5])
        xi = rng.normal(size=6)
        h = 1e-6
        rate = (_seen_after(pts, xi, h) - _seen_after(pts, xi, -h)) / (2.0 * h)
        np.testing.assert_allclose(interaction_matrix(pts) @ xi, rate.ravel(), atol=1e-8)


def test_interaction_matrix_signs_and_layouts():
    pts = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.5]])
    big_l = interaction_matrix(pts)
    assert big_l.shape == (6, 6)
    np.testing.assert_array_equal(big_l, interaction_matrix(pts.ravel()))
    # a camera moving along +x sees every point move along -x
    np.testing.assert_array_equal(big_l @ [1, 0, 0, 0, 0, 0], [-1, 0, 0, -1, 0, 0])
    # turning about +z, the point on +x moves to -y: -omega x s
    np.testing.assert_array_equal((big_l @ [0, 0, 0, 0, 0, 1])[:3], [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(big_l[3:, :3], -np.eye(3))
    np.testing.assert_array_equal(big_l[3:, 3:], skew(pts[1]))


@pytest.mark.parametrize("phi", [0.0, 1e-9, 1e-3, 0.3, 1.0 - 1e-9, 1.0 + 1e-9, 3.0, 10.0])
@pytest.mark.parametrize("dt_s", [T_CAM, 0.5])
def test_feature_step_matrix_is_the_integral_of_the_exponential(phi, dt_s):
    direction = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    omega = direction * phi / dt_s
    s_w = skew(omega)
    integral = _quadrature(lambda t: scipy.linalg.expm(-s_w * t), dt_s)
    np.testing.assert_allclose(feature_step_matrix(omega, dt_s), integral, rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        feature_rotation_matrix(omega, dt_s), scipy.linalg.expm(-s_w * dt_s), rtol=0, atol=1e-13
    )


def test_feature_step_matrix_at_rest_is_t_identity():
    np.testing.assert_array_equal(feature_step_matrix(np.zeros(3), 0.02), 0.02 * np.eye(3))
    np.testing.assert_array_equal(feature_rotation_matrix(np.zeros(3), 0.02), np.eye(3))


def test_the_n_point_matrices_are_kronecker_products():
    omega = np.array([0.4, -1.0, 2.0])
    big = feature_step_matrix(omega, T_CAM, n_points=3)
    np.testing.assert_array_equal(big, np.kron(np.eye(3), feature_step_matrix(omega, T_CAM)))
    with pytest.raises(InputError, match="n_points"):
        feature_step_matrix(omega, T_CAM, n_points=0)


def test_the_series_and_the_closed_forms_meet_at_phi_one():
    for fun in (vs._coefficients, vs._coefficient_derivatives):
        below = np.array(fun(1.0 - 1e-13, 1.0))
        above = np.array(fun(1.0 + 1e-13, 1.0))
        np.testing.assert_allclose(below, above, rtol=1e-12)


@pytest.mark.parametrize("scale", [1e-6, 1.0, 20.0])
def test_exact_model_matches_a_fine_integration_and_the_rigid_motion(scale):
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.1, 0.1, (4, 3)) + np.array([0.0, 0.0, 0.4])
    v = np.r_[rng.normal(size=3) * 0.1, rng.normal(size=3) * scale]
    dt = 0.1
    nxt = predict_features(pts.ravel(), v, dt)
    np.testing.assert_allclose(nxt, _rk4(pts.ravel(), v, dt, 4000), rtol=0, atol=1e-9)
    np.testing.assert_allclose(nxt, _seen_after(pts, v, dt).ravel(), rtol=0, atol=1e-12)
    # eq. 8: s + P(omega) L(s) v, the same map as eq. 7
    eq8 = pts.ravel() + feature_step_matrix(v[3:], dt, 4) @ interaction_matrix(pts) @ v
    np.testing.assert_allclose(nxt, eq8, rtol=0, atol=1e-14)
    assert predict_features(pts, v, dt).shape == (4, 3)  # the layout of s is kept


def test_a_moving_object_is_the_negative_disturbance_twist():
    u, omega_o = np.array([0.1, -0.2, 0.05]), np.array([0.0, 0.3, -0.4])
    dt = 0.05
    # object translating at u, camera still: the points move by u dt
    np.testing.assert_allclose(
        predict_features(TARGET, np.r_[-u, 0, 0, 0], dt), TARGET + u * dt, atol=1e-15
    )
    # object turning at omega_o about the camera origin: rotated by exp(S(omega_o) dt)
    turned = TARGET @ scipy.linalg.expm(skew(omega_o) * dt).T
    np.testing.assert_allclose(predict_features(TARGET, np.r_[0, 0, 0, -omega_o], dt), turned)


@pytest.mark.parametrize("scale", [0.0, 1e-7, 1.0, 15.0])
def test_model_jacobians_match_central_differences(scale):
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.1, 0.1, (5, 3)) + np.array([0.0, 0.0, 0.4])
    v = np.r_[rng.normal(size=3) * 0.2, rng.normal(size=3) * scale]
    dt = 0.1
    d_s, d_v = feature_model_jacobians(pts, v, dt)
    num_v = _central_difference(lambda x: predict_features(pts, x, dt).ravel(), v)
    num_s = _central_difference(lambda x: predict_features(x, v, dt), pts.ravel())
    np.testing.assert_allclose(d_v, num_v, rtol=0, atol=1e-8)
    np.testing.assert_allclose(d_s, num_s, rtol=0, atol=1e-8)
    np.testing.assert_allclose(d_v[:, :3], -np.tile(feature_step_matrix(v[3:], dt), (5, 1)))


def test_model_functions_reject_bad_inputs():
    with pytest.raises(InputError, match=r"\(3N,\) or \(N, 3\)"):
        interaction_matrix(np.zeros(5))
    with pytest.raises(InputError, match=r"\(3N,\) or \(N, 3\)"):
        interaction_matrix(np.zeros((2, 4)))
    with pytest.raises(InputError, match="finite"):
        interaction_matrix([0.0, math.nan, 1.0])
    with pytest.raises(InputError, match="omega"):
        feature_step_matrix([0.0, 1.0], T_CAM)
    with pytest.raises(InputError, match="dt_s"):
        feature_step_matrix(np.zeros(3), 0.0)
    with pytest.raises(InputError, match="dt_s"):
        predict_features(TARGET, np.zeros(6), math.nan)
    with pytest.raises(InputError, match=r"v expected shape \(6,\)"):
        predict_features(TARGET, np.zeros(5), T_CAM)


# --------------------------------------------------------------------------- closed loop


def test_a_translated_target_decays_by_one_minus_lambda_t_per_step():
    """Static object, no EKF: ``e_{k+1} = (1 - lambda T) e_k`` exactly, as ``P(0) = T I``."""
    s0 = TARGET + np.array([0.03, -0.02, 0.05])
    commands, _ = _run_loop(np.zeros(6), 120, use_ekf=False, s0=s0)
    errors = np.array([c.error for c in commands])
    k = np.arange(120)[:, None]
    np.testing.assert_allclose(errors, (1.0 - LAMBDA * T_CAM) ** k * errors[0], rtol=1e-11)
    # ... which is measurably not the continuous exp(-lambda t)
    assert abs(errors[-1, 0] / errors[0, 0] - math.exp(-LAMBDA * 119 * T_CAM)) > 1e-3
    np.testing.assert_allclose([c.twist_cl_cam[3:] for c in commands], 0.0, atol=1e-15)


def test_a_rigidly_displaced_target_converges_at_rate_lambda():
    rot = matrix_from_quat(quat_from_axis_angle([0.1, -0.2, 0.15]))  # ~0.27 rad
    s0 = TARGET @ rot.T + [0.04, 0.02, -0.03]
    commands, _ = _run_loop(np.zeros(6), 900, use_ekf=False, s0=s0)
    norms = np.array([c.error_norm for c in commands])
    assert np.all(np.diff(norms) < 0.0)  # the error never grows
    assert norms[-1] < 1e-5 * norms[0]
    ratio = norms[-1] / norms[-2]
    assert ratio == pytest.approx(1.0 - LAMBDA * T_CAM, abs=1e-6)
    # the grasp location counts as reached once |e| < eps_vs = 7.5 mm
    first = int(np.argmax(norms < 0.0075))
    assert all(not c.converged for c in commands[:first])
    assert all(c.converged for c in commands[first:])


@pytest.mark.parametrize("lambda_gain", [0.8, 1.6])
def test_without_the_ekf_a_translating_object_leaves_a_lag_of_v_over_lambda(lambda_gain):
    params = VisualServoParams(lambda_gain=lambda_gain)
    v_d = np.array([0.02, -0.01, 0.015, 0.0, 0.0, 0.0])
    _, s_end = _run_loop(v_d, 1500, use_ekf=False, params=params)
    lag = s_end.reshape(-1, 3) - TARGET
    np.testing.assert_allclose(lag, np.tile(-v_d[:3] / lambda_gain, (4, 1)), rtol=1e-7)
    _, s_double = _run_loop(2.0 * v_d, 1500, use_ekf=False, params=params)
    np.testing.assert_allclose(s_double.reshape(-1, 3) - TARGET, 2.0 * lag, rtol=1e-7)


def test_with_the_ekf_the_disturbance_is_estimated_and_the_error_vanishes():
    commands, _ = _run_loop(V_D, 1500, use_ekf=True)
    v_d_hat = -commands[-1].twist_ff_cam
    assert np.linalg.norm(v_d_hat - V_D) < 1e-3 * np.linalg.norm(V_D)
    assert commands[-1].error_norm < 1e-5
    for c in commands:  # eq. 14: the command is the sum of its two parts
        np.testing.assert_array_equal(c.twist_cam, c.twist_ff_cam + c.twist_cl_cam)
    # in steady state the robot moves on the estimate alone (seed 004 Fig. 6, red)
    assert np.linalg.norm(commands[-1].twist_cl_cam) < 1e-3 * np.linalg.norm(V_D)
    without, _ = _run_loop(V_D, 1500, use_ekf=False)
    assert without[-1].error_norm > 0.0075  # without it the grasp is never reached
    assert not np.any(without[-1].twist_ff_cam)


def test_the_ekf_tracks_the_disturbance_through_table_i_noise():
    noise = math.sqrt(1e-7)  # X = 1e-7 I: 0.3 mm per coordinate
    commands, _ = _run_loop(V_D, 1500, use_ekf=True, noise_m=noise, seed=3)
    v_d_hat = np.array([-c.twist_ff_cam for c in commands[-300:]])
    np.testing.assert_allclose(v_d_hat.mean(axis=0), V_D, atol=2e-3)
    assert max(c.error_norm for c in commands[-300:]) < 0.0075


# --------------------------------------------------------------------------- the EKF alone


def test_the_ekf_separates_its_command_from_the_disturbance():
    """Open loop with a turning command: the estimate is ``v_d``, not ``v_c + v_d``."""
    ekf = VisualServoEKF(TARGET)
    s = TARGET.ravel().copy()
    for k in range(1500):
        t = k * T_CAM
        v_c = np.array([0.03 * math.sin(t), 0.0, 0.02, 0.0, 0.2 * math.cos(0.5 * t), 0.1])
        s = predict_features(s, v_c + V_D, T_CAM)
        estimate = ekf.update(s, v_c, T_CAM)
    np.testing.assert_allclose(estimate, V_D, atol=5e-4)
    np.testing.assert_allclose(ekf.s_hat_, s, atol=1e-6)
    assert ekf.corrected_ and ekf.n_skipped_ == 0


def test_a_nan_measurement_keeps_the_prediction():
    ekf = VisualServoEKF(TARGET)
    v_c = np.array([0.01, 0.0, 0.0, 0.0, 0.1, 0.0])
    for _ in range(20):
        ekf.update(predict_features(ekf.s_hat_, v_c, T_CAM), v_c, T_CAM)
    twin = VisualServoEKF(TARGET)
    twin.x_, twin.cov_ = ekf.x_.copy(), ekf.cov_.copy()
    y = np.full(TARGET.shape, math.nan)
    estimate = ekf.update(y, v_c, T_CAM)
    twin.predict(v_c, T_CAM)
    np.testing.assert_array_equal(ekf.x_, twin.x_)
    np.testing.assert_array_equal(ekf.cov_, twin.cov_)
    np.testing.assert_array_equal(estimate, ekf.v_d_hat_)
    assert not ekf.corrected_ and ekf.n_skipped_ == 1
    ekf.update(ekf.s_hat_, v_c, T_CAM)
    assert ekf.corrected_ and ekf.n_skipped_ == 1


@pytest.mark.parametrize(
    ("y", "v_c", "dt_s", "match"),
    [
        (np.zeros(9), np.zeros(6), T_CAM, r"\(12,\) or \(4, 3\)"),
        (np.zeros((4, 2)), np.zeros(6), T_CAM, r"\(12,\) or \(4, 3\)"),
        (TARGET, np.zeros(5), T_CAM, r"v_c expected shape \(6,\)"),
        (TARGET, np.r_[np.zeros(5), math.nan], T_CAM, "v_c expected finite"),
        (TARGET, np.zeros(6), 0.0, "dt_s"),
        (TARGET, np.zeros(6), -T_CAM, "dt_s"),
        (TARGET, np.zeros(6), math.inf, "dt_s"),
        (TARGET, np.zeros(6), True, "dt_s"),
    ],
)
def test_bad_ekf_inputs_raise_and_leave_the_state(y, v_c, dt_s, match):
    ekf = VisualServoEKF(TARGET)
    ekf.update(TARGET, np.full(6, 0.01), T_CAM)
    x, cov = ekf.x_.copy(), ekf.cov_.copy()
    with pytest.raises(InputError, match=match):
        ekf.update(y, v_c, dt_s)
    np.testing.assert_array_equal(ekf.x_, x)
    np.testing.assert_array_equal(ekf.cov_, cov)


def test_the_covariance_stays_symmetric_positive_definite():
    commands_rng = np.random.default_rng(4)
    ekf = VisualServoEKF(TARGET)
    s = TARGET.ravel().copy()
    for _ in range(400):
        v_c = commands_rng.normal(size=6) * 0.1
        s = predict_features(s, v_c + V_D, T_CAM)
        ekf.update(s + 3e-4 * commands_rng.standard_normal(12), v_c, T_CAM)
        np.testing.assert_array_equal(ekf.cov_, ekf.cov_.T)
    assert np.linalg.eigvalsh(ekf.cov_).min() > 0.0
    assert np.all(np.isfinite(ekf.x_))


def test_reset_starts_at_rest_and_may_change_the_number_of_points():
    ekf = VisualServoEKF(TARGET)
    ekf.update(TARGET + 0.01, np.zeros(6), T_CAM)
    ekf.reset(TARGET[:3])
    assert ekf.n_points == 3 and ekf.x_.shape == (15,) and ekf.cov_.shape == (15, 15)
    np.testing.assert_array_equal(ekf.s_hat_, TARGET[:3].ravel())
    np.testing.assert_array_equal(ekf.v_d_hat_, np.zeros(6))


# --------------------------------------------------------------------------- the controller


def test_the_closed_loop_part_is_eq_15():
    ctl = VisualServoController(TARGET, use_ekf=False)
    s = TARGET + np.array([0.01, 0.02, -0.01])
    cmd = ctl.step(s, T_CAM)
    expected = -LAMBDA * np.linalg.pinv(interaction_matrix(s)) @ (s - TARGET).ravel()
    np.testing.assert_allclose(cmd.twist_cl_cam, expected, atol=1e-15)
    np.testing.assert_array_equal(cmd.twist_cam, cmd.twist_cl_cam)
    np.testing.assert_array_equal(cmd.twist_ff_cam, np.zeros(6))
    assert ctl.ekf is None and cmd.error_norm == pytest.approx(np.linalg.norm(s - TARGET))


def test_a_lost_frame_uses_the_prediction_or_raises_without_one():
    lost = np.full(12, math.nan)
    ctl = VisualServoController(TARGET)
    with pytest.raises(InputError, match="first features"):
        ctl.step(lost, T_CAM)
    ctl.step(TARGET + 0.01, T_CAM)
    cmd = ctl.step(lost, T_CAM)
    assert not cmd.measured and np.all(np.isfinite(cmd.twist_cam))
    assert ctl.ekf is not None and ctl.ekf.n_skipped_ == 1
    no_ekf = VisualServoController(TARGET, use_ekf=False)
    no_ekf.step(TARGET + 0.01, T_CAM)
    with pytest.raises(InputError, match="no EKF"):
        no_ekf.step(lost, T_CAM)
    with pytest.raises(InputError, match="like s_target"):
        no_ekf.step(np.zeros(9), T_CAM)


def test_a_new_target_keeps_the_estimate():
    ctl = VisualServoController(TARGET)
    ctl.step(TARGET, T_CAM)
    ctl.step(TARGET, T_CAM)
    before = ctl.ekf
    ctl.set_target(TARGET + 0.01)
    assert ctl.ekf is before
    np.testing.assert_array_equal(ctl.s_target, (TARGET + 0.01).ravel())
    with pytest.raises(InputError, match="4 points"):
        ctl.set_target(TARGET[:3])
    ctl.reset()
    assert ctl.ekf is None


def test_twist_world_from_camera_is_the_velocity_of_a_point_on_the_hand():
    rng = np.random.default_rng(5)
    q_world_cam = quat_from_axis_angle([0.4, -0.3, 1.1])
    r0 = matrix_from_quat(q_world_cam)
    c0 = np.array([0.5, -0.2, 1.0])
    p_cam_tcp = np.array([0.0, 0.03, 0.12])  # the TCP ahead of the lens
    xi = rng.normal(size=6)

    def pose(t: float) -> np.ndarray:
        start = np.eye(4)
        start[:3, :3], start[:3, 3] = r0, c0
        return start @ scipy.linalg.expm(t * _twist_matrix(xi))

    h = 1e-6
    after, before = pose(h), pose(-h)
    v_world = (after @ np.r_[p_cam_tcp, 1] - before @ np.r_[p_cam_tcp, 1])[:3] / (2 * h)
    r_dot = (after[:3, :3] - before[:3, :3]) / (2 * h)
    w_hat = r_dot @ r0.T
    omega_world = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
    got = twist_world_from_camera(xi, q_world_cam, p_cam_tcp)
    np.testing.assert_allclose(got, np.r_[v_world, omega_world], atol=1e-8)
    np.testing.assert_allclose(twist_world_from_camera(xi, [1.0, 0.0, 0.0, 0.0]), xi, atol=1e-15)
    with pytest.raises(InputError, match="unit quaternion"):
        twist_world_from_camera(xi, [1.0, 1.0, 0.0, 0.0])
