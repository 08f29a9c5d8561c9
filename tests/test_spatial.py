"""Tests of handoverkit.spatial: round trips, identities, limits, scipy agreement, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from handoverkit.errors import InputError
from handoverkit.spatial import (
    QUAT_IDENTITY,
    SMALL_ANGLE,
    axis_and_angle_from_quat,
    axis_angle_from_quat,
    check_unit_quat,
    integrate_quat,
    matrix_from_quat,
    quat_conj,
    quat_error,
    quat_exp,
    quat_from_axis_and_angle,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_log,
    quat_mul,
    quat_normalize,
    quat_slerp,
    rotate,
    skew,
)

N = 200


def _random_quats(n: int = N, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return quat_normalize(rng.normal(size=(n, 4)))


def _scipy(q: np.ndarray) -> Rotation:
    """scipy's Rotation uses (x, y, z, w); ours is (w, x, y, z)."""
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def _same_rotation(q1: np.ndarray, q2: np.ndarray, atol: float = 1e-12) -> bool:
    """q and -q are the same rotation."""
    d = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return bool(np.all(np.abs(d - 1.0) <= atol))


def _quat_z(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


# ----------------------------------------------------------------------- algebra


def test_skew_is_the_cross_product_and_antisymmetric() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, N, 3))
    S = skew(a)
    assert S.shape == (N, 3, 3)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", S, b), np.cross(a, b), atol=1e-12)
    np.testing.assert_array_equal(S, -np.swapaxes(S, -1, -2))
    np.testing.assert_allclose(skew(a[0]) @ b[0], np.cross(a[0], b[0]), atol=1e-12)


def test_quat_mul_matches_scipy_composition_and_is_associative() -> None:
    q1, q2, q3 = _random_quats(N, 0), _random_quats(N, 1), _random_quats(N, 2)
    ours = quat_mul(q1, q2)
    ref = (_scipy(q1) * _scipy(q2)).as_matrix()
    np.testing.assert_allclose(matrix_from_quat(ours), ref, atol=1e-12)
    np.testing.assert_allclose(
        quat_mul(quat_mul(q1, q2), q3), quat_mul(q1, quat_mul(q2, q3)), atol=1e-12
    )
    np.testing.assert_allclose(
        quat_mul(q1, quat_conj(q1)), np.tile(QUAT_IDENTITY, (N, 1)), atol=1e-12
    )


def test_unit_norm_preserved_under_mul_and_integrate() -> None:
    rng = np.random.default_rng(0)
    q = _random_quats(1)[0]
    p = q.copy()
    for _ in range(10_000):
        q = integrate_quat(q, rng.normal(scale=5.0, size=3), 1e-3)
        p = quat_mul(p, QUAT_IDENTITY if rng.random() < 0.5 else quat_exp(rng.normal(size=3)))
    assert abs(np.linalg.norm(q) - 1.0) < 1e-14
    assert abs(np.linalg.norm(p) - 1.0) < 1e-10
    batch = quat_mul(_random_quats(N, 0), _random_quats(N, 1))
    np.testing.assert_allclose(np.linalg.norm(batch, axis=-1), 1.0, atol=1e-14)


def test_batch_and_single_paths_agree() -> None:
    q1, q2 = _random_quats(8, 0), _random_quats(8, 1)
    v = np.random.default_rng(3).normal(size=(8, 3))
    for i in range(8):
        np.testing.assert_allclose(quat_mul(q1[i], q2[i]), quat_mul(q1, q2)[i], atol=1e-15)
        np.testing.assert_allclose(quat_error(q1[i], q2[i]), quat_error(q1, q2)[i], atol=1e-14)
        np.testing.assert_allclose(matrix_from_quat(q1[i]), matrix_from_quat(q1)[i], atol=1e-15)
        np.testing.assert_allclose(quat_log(q1[i]), quat_log(q1)[i], atol=1e-15)
        np.testing.assert_allclose(quat_exp(v[i]), quat_exp(v)[i], atol=1e-15)
        np.testing.assert_allclose(rotate(q1[i], v[i]), rotate(q1, v)[i], atol=1e-14)
        np.testing.assert_allclose(
            integrate_quat(q1[i], v[i], 0.01), integrate_quat(q1, v, 0.01)[i], atol=1e-15
        )
        np.testing.assert_allclose(
            axis_angle_from_quat(q1[i]), axis_angle_from_quat(q1)[i], atol=1e-14
        )
        R = matrix_from_quat(q1)
        np.testing.assert_allclose(quat_from_matrix(R[i]), quat_from_matrix(R)[i], atol=1e-15)
        np.testing.assert_allclose(
            quat_slerp(q1[i], q2[i], 0.3), quat_slerp(q1, q2, 0.3)[i], atol=1e-14
        )
    assert quat_mul(q1.reshape(2, 4, 4), q2[0]).shape == (2, 4, 4)
    assert matrix_from_quat(q1.reshape(2, 4, 4)).shape == (2, 4, 3, 3)


def test_normalize_and_check_unit() -> None:
    q = quat_normalize([2.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(q, [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(
        np.linalg.norm(quat_normalize([[1, 2, 3, 4], [0, 0, 0, -3]]), axis=-1), 1.0
    )
    assert check_unit_quat(q) is q
    with pytest.raises(InputError, match="non-zero"):
        quat_normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(InputError):
        quat_normalize([[1.0, 0, 0, 0], [math.nan, 0, 0, 0]])
    with pytest.raises(InputError, match=r"Command\.q_world_ee.*\|q\| = 1\.1"):
        check_unit_quat([1.1, 0, 0, 0], name="Command.q_world_ee")
    with pytest.raises(InputError, match="non-finite"):
        check_unit_quat([math.nan, 0, 0, 0])
    with pytest.raises(InputError, match=r"shape \(\.\.\., 4\)"):
        check_unit_quat([1.0, 0.0, 0.0])
    check_unit_quat([1.0 + 5e-7, 0, 0, 0])  # inside the default tolerance


@pytest.mark.parametrize(
    ("fn", "args"),
    [
        (matrix_from_quat, ([1.0, 1.0, 0.0, 0.0],)),
        (quat_log, ([0.5, 0.0, 0.0, 0.0],)),
        (axis_angle_from_quat, ([1.0, 0.1, 0.0, 0.0],)),
        (quat_error, ([1.0, 0.0, 0.0, 0.0], [0.9, 0.0, 0.0, 0.0])),
        (quat_error, ([math.nan, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])),
        (integrate_quat, ([2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.001)),
        (rotate, ([math.nan, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0])),
        (quat_slerp, ([1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], 0.5)),
        (matrix_from_quat, ([[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0]],)),
        (quat_log, ([[1.0, 0.0, 0.0, 0.0], [math.inf, 0.0, 0.0, 0.0]],)),
        (matrix_from_quat, ([1.0, 0.0, 0.0],)),
        (quat_exp, ([1.0, 0.0],)),
        (quat_mul, ("not a quaternion", [1.0, 0.0, 0.0, 0.0])),
    ],
)
def test_non_unit_nan_and_bad_shapes_raise_input_error(fn, args) -> None:
    with pytest.raises(InputError, match=fn.__name__):
        fn(*args)


# ----------------------------------------------------------------------- log / exp


def test_log_exp_round_trips_paper_convention() -> None:
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(N, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    v = dirs * rng.uniform(0.0, math.pi / 2, size=(N, 1))
    np.testing.assert_allclose(quat_log(quat_exp(v)), v, atol=1e-12)
    # The identity extends to |v| < pi (half-angles of the long way round, w < 0).
    v_long = dirs * rng.uniform(math.pi / 2, math.pi - 1e-3, size=(N, 1))
    np.testing.assert_allclose(quat_log(quat_exp(v_long)), v_long, atol=1e-10)
    q = _random_quats()
    np.testing.assert_allclose(quat_exp(quat_log(q)), q, atol=1e-12)


def test_log_is_half_the_rotation_vector() -> None:
    q = _random_quats()
    q = np.where(q[:, :1] < 0, -q, q)  # scipy's rotvec takes the short way
    np.testing.assert_allclose(2.0 * quat_log(q), _scipy(q).as_rotvec(), atol=1e-12)
    # The log itself does not flip sign (seed 001 eq. 11 uses it as is).
    assert np.linalg.norm(quat_log(-q[0])) > math.pi / 2


def test_small_angle_limits_are_smooth_and_finite() -> None:
    for n in (0.0, 1e-300, 1e-12, 0.99 * SMALL_ANGLE, 1.01 * SMALL_ANGLE, 1e-6):
        v = np.array([n, -0.5 * n, 0.25 * n])
        q = quat_exp(v)
        assert np.all(np.isfinite(q))
        np.testing.assert_allclose(q[1:], v, rtol=1e-12, atol=0)
        np.testing.assert_allclose(quat_log(q), v, rtol=1e-12, atol=0)
        np.testing.assert_allclose(axis_angle_from_quat(q), 2 * v, rtol=1e-12, atol=0)
        np.testing.assert_allclose(quat_error(q, QUAT_IDENTITY), 2 * v, rtol=1e-12, atol=0)
        np.testing.assert_allclose(quat_log(q[None])[0], v, rtol=1e-12, atol=0)
        np.testing.assert_allclose(quat_exp(v[None])[0], q, rtol=1e-15)
    np.testing.assert_array_equal(quat_log(QUAT_IDENTITY), np.zeros(3))
    np.testing.assert_array_equal(quat_exp(np.zeros(3)), QUAT_IDENTITY)
    axis, angle = axis_and_angle_from_quat(QUAT_IDENTITY)
    np.testing.assert_array_equal(axis, [1.0, 0.0, 0.0])
    assert angle == 0.0


def test_log_at_half_turn() -> None:
    np.testing.assert_allclose(quat_log([-1.0, 0.0, 0.0, 0.0]), [math.pi, 0, 0])
    np.testing.assert_allclose(quat_log([[-1.0, 0.0, 0.0, 0.0]]), [[math.pi, 0, 0]])
    q = quat_normalize([-1.0, 0.0, 1e-12, 0.0])  # a full turn minus a hair, about y
    np.testing.assert_allclose(quat_log(q), [0.0, math.pi - 1e-12, 0.0], rtol=1e-12)
    np.testing.assert_allclose(axis_angle_from_quat([0.0, 0.0, 0.0, 1.0]), [0, 0, math.pi])


# ----------------------------------------------------------------------- error


def test_quat_error_known_answers() -> None:
    q = _random_quats(1)[0]
    np.testing.assert_allclose(quat_error(q, q), np.zeros(3), atol=1e-15)
    np.testing.assert_array_equal(quat_error(QUAT_IDENTITY, QUAT_IDENTITY), np.zeros(3))
    np.testing.assert_allclose(quat_error(_quat_z(0.3), QUAT_IDENTITY), [0, 0, 0.3], atol=1e-15)
    np.testing.assert_allclose(quat_error(QUAT_IDENTITY, _quat_z(0.3)), [0, 0, -0.3], atol=1e-15)
    # Short way: a target 350 degrees round z is 10 degrees the other way.
    np.testing.assert_allclose(
        quat_error(_quat_z(math.radians(350)), QUAT_IDENTITY), [0, 0, -math.radians(10)], atol=1e-14
    )
    # The sign of either quaternion does not matter.
    qt = _random_quats(1, 5)[0]
    np.testing.assert_allclose(quat_error(-qt, q), quat_error(qt, q), atol=1e-14)
    np.testing.assert_allclose(quat_error(qt, -q), quat_error(qt, q), atol=1e-14)


def test_quat_error_is_world_frame_and_agrees_with_scipy() -> None:
    qt, q = _random_quats(N, 0), _random_quats(N, 1)
    e = quat_error(qt, q)
    np.testing.assert_allclose(e, (_scipy(qt) * _scipy(q).inv()).as_rotvec(), atol=1e-11)
    assert np.all(np.linalg.norm(e, axis=-1) <= math.pi + 1e-12)
    # Turning at omega = e for 1 s about world axes reaches the target.
    for i in range(10):
        assert _same_rotation(integrate_quat(q[i], e[i], 1.0), qt[i])


# ----------------------------------------------------------------------- conversions


def test_matrix_round_trip_and_scipy() -> None:
    q = _random_quats()
    R = matrix_from_quat(q)
    np.testing.assert_allclose(R, _scipy(q).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    q_back = quat_from_matrix(R)
    assert np.all(q_back[:, 0] >= 0.0)
    assert _same_rotation(q_back, q)
    ref = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    assert _same_rotation(q_back, ref)
    v = np.random.default_rng(1).normal(size=(N, 3))
    np.testing.assert_allclose(rotate(q, v), np.einsum("nij,nj->ni", R, v), atol=1e-12)
    np.testing.assert_allclose(rotate(q, v), _scipy(q).apply(v), atol=1e-12)


def test_quat_from_matrix_is_robust_near_half_turns() -> None:
    # Each Shepperd pivot: trace, and R00 / R11 / R22 largest at 180 degrees.
    for q in ([1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]):
        q = np.asarray(q, float)
        np.testing.assert_allclose(quat_from_matrix(matrix_from_quat(q)), q, atol=1e-15)
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(N, 3))
    angles = math.pi - rng.uniform(0, 1e-6, size=N)
    q = quat_from_axis_and_angle(axes, angles)
    assert _same_rotation(quat_from_matrix(matrix_from_quat(q)), q, atol=1e-12)


def test_quat_from_matrix_rejects_non_rotations() -> None:
    with pytest.raises(InputError, match="rotation matrix"):
        quat_from_matrix(np.diag([1.0, 1.0, -1.0]))  # a reflection
    with pytest.raises(InputError, match="rotation matrix"):
        quat_from_matrix(2.0 * np.eye(3))
    with pytest.raises(InputError, match="rotation matrix"):
        quat_from_matrix(np.stack([np.eye(3), 2.0 * np.eye(3)]))
    with pytest.raises(InputError, match="non-finite"):
        quat_from_matrix(np.full((3, 3), math.nan))
    with pytest.raises(InputError, match=r"shape \(\.\.\., 3, 3\)"):
        quat_from_matrix(np.eye(4))


def test_axis_angle_round_trips_and_scipy() -> None:
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(N, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    rotvec = dirs * rng.uniform(0, math.pi - 1e-6, size=(N, 1))
    q = quat_from_axis_angle(rotvec)
    assert np.all(q[:, 0] >= 0.0)
    np.testing.assert_allclose(axis_angle_from_quat(q), rotvec, atol=1e-10)
    np.testing.assert_allclose(
        matrix_from_quat(q), Rotation.from_rotvec(rotvec).as_matrix(), atol=1e-12
    )
    axis, angle = axis_and_angle_from_quat(q)
    np.testing.assert_allclose(axis * angle[:, None], rotvec, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0)
    np.testing.assert_allclose(quat_from_axis_and_angle(axis, angle), q, atol=1e-12)
    q_any = _random_quats()
    np.testing.assert_allclose(axis_angle_from_quat(q_any), _scipy(q_any).as_rotvec(), atol=1e-11)
    with pytest.raises(InputError, match="axis"):
        quat_from_axis_and_angle([0.0, 0.0, 0.0], 1.0)


# ----------------------------------------------------------------------- motion


def test_integrate_quat_matches_exp_composition_for_constant_omega() -> None:
    rng = np.random.default_rng(0)
    q0 = _random_quats(1)[0]
    omega = rng.normal(scale=3.0, size=3)
    dt, steps = 1e-3, 1000
    q = q0
    for _ in range(steps):
        q = integrate_quat(q, omega, dt)
    exact = quat_mul(quat_exp(0.5 * steps * dt * omega), q0)
    np.testing.assert_allclose(q, exact, atol=1e-12)
    # Seed 001 eq. 10: q_dot = 0.5 * omega * q (world-frame angular velocity).
    h = 1e-6
    q_dot = (integrate_quat(q0, omega, h) - integrate_quat(q0, omega, -h)) / (2 * h)
    np.testing.assert_allclose(q_dot, 0.5 * quat_mul(np.r_[0.0, omega], q0), atol=1e-8)
    # World frame: a body rotated by q0 spun about world z keeps its z-coordinate of each point.
    qz = integrate_quat(q0, [0.0, 0.0, 2.0], 0.7)
    v_body = np.array([0.3, -0.2, 0.5])
    assert rotate(qz, v_body)[2] == pytest.approx(rotate(q0, v_body)[2], abs=1e-12)
    # Batch with a small step against the zero-rotation limit.
    qb = _random_quats(5)
    np.testing.assert_allclose(integrate_quat(qb, np.zeros((5, 3)), 1e-3), qb, atol=1e-15)


def test_slerp_endpoints_midpoint_short_way_and_scipy() -> None:
    q0, q1 = _random_quats(N, 0), _random_quats(N, 1)
    assert _same_rotation(quat_slerp(q0, q1, 0.0), q0)
    assert _same_rotation(quat_slerp(q0, q1, 1.0), q1)
    assert _same_rotation(quat_slerp(q0, -q1, 1.0), q1)
    s = np.random.default_rng(2).uniform(size=N)
    ours = quat_slerp(q0, q1, s)
    np.testing.assert_allclose(np.linalg.norm(ours, axis=-1), 1.0, atol=1e-14)
    for i in range(20):
        ref = Slerp([0.0, 1.0], Rotation.concatenate([_scipy(q0[i]), _scipy(q1[i])]))([s[i]])
        np.testing.assert_allclose(matrix_from_quat(ours[i]), ref.as_matrix()[0], atol=1e-12)
    # Angle grows linearly in s, at most pi for the whole path.
    full = np.linalg.norm(quat_error(q1, q0), axis=-1)
    part = np.linalg.norm(quat_error(ours, q0), axis=-1)
    np.testing.assert_allclose(part, s * full, atol=1e-10)
    # Nearly equal endpoints stay finite and exact.
    q_near = quat_mul(quat_exp([1e-12, 0.0, 0.0]), q0[0])
    np.testing.assert_allclose(
        quat_slerp(q0[0], q_near, 0.5), quat_mul(quat_exp([5e-13, 0, 0]), q0[0]), atol=1e-15
    )


def test_compiled_quat_error_equals_quat_error() -> None:
    """The kernels' scalar quaternion error is quat_error, including the short-way flip."""
    from handoverkit.spatial import quat_error, quat_error_scalars

    rng = np.random.default_rng(5)
    qs = rng.standard_normal((200, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    pairs = [(qs[i], qs[i + 100]) for i in range(100)]
    pairs += [(qs[0], qs[0]), (qs[1], -qs[1]), (qs[2], qs[2] * np.array([1, 1, 1, 1.0]))]
    for qt, q in pairs:
        ok, *e = quat_error_scalars(*qt.tolist(), *q.tolist())
        assert ok
        np.testing.assert_allclose(e, quat_error(qt, q), rtol=1e-12, atol=1e-15)
    bad = (np.array([1.0, 0.1, 0.0, 0.0]), np.array([np.nan, 0.0, 0.0, 0.0]), np.zeros(4))
    for b in bad:
        assert not quat_error_scalars(*b.tolist(), *qs[0].tolist())[0]
        assert not quat_error_scalars(*qs[0].tolist(), *b.tolist())[0]
