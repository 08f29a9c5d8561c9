"""Tests of handoverkit.mechanics (seed 000 eq. 1-7) with physical meaning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from handoverkit.errors import InputError, PhysicsError
from handoverkit.mechanics import (
    GRAVITY,
    RigidObject,
    WrenchSplit,
    grasp_matrix,
    grasp_matrix_inv,
    gravity_wrench,
    motion_wrench,
    motion_wrench_series,
    split_wrench,
    split_wrench_pair,
    split_wrench_pair_series,
    wrench_about,
    wrench_com_from_sensor,
    wrench_to_frame,
)
from handoverkit.spatial import matrix_from_quat, quat_exp, quat_normalize

# Seed 000 (IV): two 0.28 kg handles joined by an F/T sensor; here a 30 cm bar.
BAR = RigidObject.box(0.56, (0.30, 0.04, 0.04))
MG = 0.56 * 9.81
ZERO6 = np.zeros(6)


def _point_forces_static(obj: RigidObject, x_g: float, x_r: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertical point forces at x_g, x_r on the bar's x axis (CoM at 0) that hold it still.

    Statics (lever rule): f_g + f_r = m g, x_g f_g + x_r f_r = 0.
    """
    mg = obj.mass_kg * 9.81
    f_g = mg * x_r / (x_r - x_g)
    f_r = mg - f_g
    return np.array([0, 0, f_g, 0, 0, 0.0]), np.array([0, 0, f_r, 0, 0, 0.0])


# ----------------------------------------------------------------------- RigidObject


def test_rigid_object_stores_read_only_float_copies() -> None:
    J = np.diag([1e-3, 2e-3, 2.5e-3])
    p = [0.01, 0.0, 0.0]
    obj = RigidObject(mass_kg=1, inertia_com=J, p_obj_com=p)
    assert isinstance(obj.mass_kg, float)
    J[0, 0] = 99.0
    assert obj.inertia_com[0, 0] == 1e-3
    with pytest.raises(ValueError):
        obj.inertia_com[0, 0] = 5.0
    with pytest.raises(ValueError):
        obj.p_obj_com[0] = 5.0
    assert obj == RigidObject(1.0, np.diag([1e-3, 2e-3, 2.5e-3]), np.array(p))
    assert hash(obj) == hash(RigidObject(1.0, np.diag([1e-3, 2e-3, 2.5e-3]), np.array(p)))
    np.testing.assert_array_equal(RigidObject(1.0, np.eye(3) * 1e-3).p_obj_com, np.zeros(3))


def test_box_inertia_and_world_inertia() -> None:
    obj = RigidObject.box(1.2, (0.3, 0.1, 0.05))
    np.testing.assert_allclose(
        np.diag(obj.inertia_com), [0.1 * (0.01 + 0.0025), 0.1 * (0.09 + 0.0025), 0.1 * 0.1]
    )
    R_z90 = matrix_from_quat([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    J_w = obj.inertia_world(R_z90)  # the long axis now lies along world y
    np.testing.assert_allclose(np.diag(J_w), np.diag(obj.inertia_com)[[1, 0, 2]], atol=1e-15)
    np.testing.assert_allclose(
        obj.p_world_com([1.0, 0, 0], R_z90),
        [1.0, 0.0, 0.0],
    )
    off = RigidObject.box(1.0, (0.1, 0.1, 0.1), p_obj_com=(0.05, 0, 0))
    np.testing.assert_allclose(
        off.p_world_com([1.0, 2.0, 3.0], R_z90), [1.0, 2.05, 3.0], atol=1e-15
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass_kg": -0.5}, r"mass_kg: expected a finite value > 0 kg, got -0\.5"),
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"mass_kg": math.nan}, "mass_kg"),
        ({"mass_kg": "heavy"}, "mass_kg"),
        ({"inertia_com": [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]}, "symmetric"),
        ({"inertia_com": np.diag([1.0, 1.0, 3.0])}, "triangle"),
        ({"inertia_com": np.diag([1.0, -1.0, 1.0])}, "positive-definite"),
        ({"inertia_com": np.zeros((3, 3))}, "positive-definite"),
        ({"inertia_com": np.eye(2)}, r"shape \(3, 3\)"),
        ({"inertia_com": np.full((3, 3), math.inf)}, "finite"),
        ({"p_obj_com": [0.0, 0.0]}, "p_obj_com"),
        ({"p_obj_com": [0.0, math.nan, 0.0]}, "p_obj_com"),
    ],
)
def test_rigid_object_rejects_non_physical_parameters(kwargs: dict, match: str) -> None:
    args = {"mass_kg": 1.0, "inertia_com": np.eye(3) * 1e-3} | kwargs
    with pytest.raises(PhysicsError, match=r"RigidObject\.\w+"):
        RigidObject(**args)
    with pytest.raises(PhysicsError, match=match):
        RigidObject(**args)


def test_rigid_object_accepts_limit_cases() -> None:
    RigidObject(1.0, np.diag([1.0, 1.0, 2.0]))  # a thin plate: I_z = I_x + I_y exactly
    rotated = matrix_from_quat(quat_normalize([1.0, 0.2, -0.3, 0.4]))
    RigidObject(1.0, rotated @ np.diag([1.0, 2.0, 2.5]) @ rotated.T)  # non-diagonal, asym ~1e-16
    with pytest.raises(PhysicsError, match="triangle"):
        RigidObject(1.0, rotated @ np.diag([1.0, 1.0, 2.01]) @ rotated.T)


# ----------------------------------------------------------------------- eq. 1


def test_gravity_wrench_holds_the_object_up() -> None:
    g_o = gravity_wrench(BAR)
    np.testing.assert_allclose(g_o, [0, 0, MG, 0, 0, 0])
    np.testing.assert_allclose(g_o[:3], -BAR.mass_kg * GRAVITY)


def test_motion_wrench_linear_part_is_m_a() -> None:
    u = motion_wrench(BAR, [2.0, -1.0, 0.5, 0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(u, [1.12, -0.56, 0.28, 0, 0, 0])


def test_motion_wrench_includes_omega_cross_J_omega() -> None:
    obj = RigidObject(1.0, np.diag([1.0, 2.0, 3.0]) * 1e-2)
    # About a principal axis, steady spin needs no torque.
    np.testing.assert_allclose(motion_wrench(obj, ZERO6, [0, 0, 5.0]), ZERO6, atol=1e-15)
    # About a non-principal axis it does: omega x J omega.
    omega = np.array([3.0, 0.0, 4.0])
    tau = motion_wrench(obj, ZERO6, omega)[3:]
    np.testing.assert_allclose(tau, np.cross(omega, obj.inertia_com @ omega), atol=1e-15)
    assert np.linalg.norm(tau) > 0.1
    # The torque is the rate of change of world angular momentum L = R J R^T omega
    # for a body turning at constant world omega from a generic orientation.
    R0 = matrix_from_quat(quat_normalize([0.9, 0.1, -0.3, 0.2]))
    alpha = np.array([0.5, -1.0, 2.0])
    h = 1e-5

    def L(t: float) -> np.ndarray:
        R = matrix_from_quat(quat_exp(0.5 * t * omega)) @ R0  # omega held; alpha adds below
        return R @ obj.inertia_com @ R.T @ (omega + t * alpha)

    dL = (L(h) - L(-h)) / (2 * h)
    tau_full = motion_wrench(obj, np.r_[0, 0, 0, alpha], omega, R0)[3:]
    np.testing.assert_allclose(tau_full, dL, rtol=1e-6)


def test_motion_wrench_rejects_bad_shapes() -> None:
    with pytest.raises(InputError, match=r"accel: expected shape \(6,\)"):
        motion_wrench(BAR, [0, 0, 0], [0, 0, 0])
    with pytest.raises(InputError, match="omega"):
        motion_wrench(BAR, ZERO6, [0, 0])


# ----------------------------------------------------------------------- grasp and transport


def test_grasp_matrix_inverse_and_transport() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        p = rng.normal(size=3)
        G = grasp_matrix(p)
        np.testing.assert_allclose(G @ grasp_matrix_inv(p), np.eye(6), atol=1e-15)
        np.testing.assert_allclose(grasp_matrix_inv(p), np.linalg.inv(G), atol=1e-12)
        u = rng.normal(size=6)
        p_com = rng.normal(size=3)
        np.testing.assert_allclose(G @ u, wrench_about(u, p_com + p, p_com), atol=1e-12)


def test_wrench_transport_preserves_power_for_a_rigid_twist() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        u_a, (p_a, p_b, v_a, omega) = rng.normal(size=6), rng.normal(size=(4, 3))
        v_b = v_a + np.cross(omega, p_b - p_a)  # same rigid motion seen at b
        u_b = wrench_about(u_a, p_a, p_b)
        power_a = u_a[:3] @ v_a + u_a[3:] @ omega
        power_b = u_b[:3] @ v_b + u_b[3:] @ omega
        assert power_b == pytest.approx(power_a, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(wrench_about(u_b, p_b, p_a), u_a, atol=1e-12)


def test_wrench_to_frame_and_sensor_to_com() -> None:
    rng = np.random.default_rng(0)
    R = matrix_from_quat(quat_normalize(rng.normal(size=4)))
    u = rng.normal(size=6)
    np.testing.assert_allclose(wrench_to_frame(wrench_to_frame(u, R), R.T), u, atol=1e-12)
    batch = wrench_to_frame(np.stack([u, 2 * u]), R)
    np.testing.assert_allclose(batch[1], 2 * wrench_to_frame(u, R), atol=1e-12)
    # A sensor 0.1 m to the CoM's -x, rotated 90 degrees about z, pushing up along its own -y.
    R_world_sensor = matrix_from_quat([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    u_sensor = np.array([1.0, 0, 0, 0, 0, 0])  # sensor x = world y
    u_com = wrench_com_from_sensor(u_sensor, R_world_sensor, [-0.1, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(u_com, [0, 1.0, 0, 0, 0, -0.1], atol=1e-15)


def test_offset_grasp_torque_is_handled_by_the_grasp_matrix() -> None:
    """Holding a bar at one end: the wrist must also supply a torque, and G accounts for it."""
    g_o = gravity_wrench(BAR)
    p_com_grasp = np.array([-0.15, 0.0, 0.0])  # grasp at the bar's -x end
    f = g_o[:3]
    u_s = np.r_[f, -np.cross(p_com_grasp, f)]  # torque at the wrist that keeps the bar level
    u_i = grasp_matrix(p_com_grasp) @ u_s
    np.testing.assert_allclose(u_i, g_o, atol=1e-12)
    split = split_wrench(u_i, ZERO6, g_o)
    assert split.alpha == pytest.approx(1.0)
    np.testing.assert_allclose(split.u_int, ZERO6, atol=1e-12)
    # Without the wrist torque the bar would tip: the unbalanced torque about the
    # CoM, p x f, shows in u_int, and alpha is untouched.
    tipping = split_wrench(grasp_matrix(p_com_grasp) @ np.r_[f, 0, 0, 0], ZERO6, g_o)
    assert tipping.alpha == pytest.approx(1.0)
    np.testing.assert_allclose(tipping.u_int[3:], np.cross(p_com_grasp, f), atol=1e-12)
    assert tipping.u_int[4] == pytest.approx(0.15 * MG)


# ----------------------------------------------------------------------- eq. 2-7, one party


def test_single_holder_at_rest_has_alpha_one_and_no_internal_wrench() -> None:
    g_o = gravity_wrench(BAR)
    s = split_wrench(g_o, motion_wrench(BAR, ZERO6, [0, 0, 0]), g_o)
    assert (s.alpha, s.beta_f, s.beta_tau) == (1.0, 0.0, 0.0)
    np.testing.assert_array_equal(s.u_int, ZERO6)
    np.testing.assert_array_equal(s.u_load, g_o)
    np.testing.assert_array_equal(s.u_mot, ZERO6)
    with pytest.raises(ValueError):
        s.u_int[0] = 1.0


def test_single_holder_accelerating_sideways_keeps_the_load_share() -> None:
    g_o = gravity_wrench(BAR)
    u_mot = motion_wrench(BAR, [3.0, 1.0, 0, 0, 0, 0], [0, 0, 0])
    s = split_wrench(g_o + u_mot, u_mot, g_o)
    assert s.beta_f == pytest.approx(1.0)
    assert s.alpha == pytest.approx(1.0)
    np.testing.assert_allclose(s.u_int, ZERO6, atol=1e-12)
    np.testing.assert_allclose(s.u_mot + s.u_load + s.u_int, g_o + u_mot, atol=1e-15)


def test_single_holder_half_support_and_the_eq6_quirk_when_lowering() -> None:
    g_o = gravity_wrench(BAR)
    assert split_wrench(0.5 * g_o, ZERO6, g_o).alpha == pytest.approx(0.5)
    assert split_wrench(-g_o, ZERO6, g_o).alpha == 0.0  # pulling down: clamped
    assert split_wrench(2 * g_o, ZERO6, g_o).alpha == 1.0  # clamped above
    # Lowering at 2 m/s^2: eq. 6 projects the whole (upward) force on a downward
    # f_mot, which is negative, so beta_f = 0 and alpha = (g - 2) / g, as the paper has it.
    u_mot = motion_wrench(BAR, [0, 0, -2.0, 0, 0, 0], [0, 0, 0])
    s = split_wrench(g_o + u_mot, u_mot, g_o)
    assert s.beta_f == 0.0
    assert s.alpha == pytest.approx((9.81 - 2.0) / 9.81)


def test_split_wrench_checks() -> None:
    g_o = gravity_wrench(BAR)
    with pytest.raises(InputError, match=r"u_i: expected shape \(6,\)"):
        split_wrench(np.zeros(3), ZERO6, g_o)
    with pytest.raises(InputError, match="finite"):
        split_wrench(np.r_[math.nan, 0, 0, 0, 0, 0], ZERO6, g_o, check=True)
    with pytest.raises(InputError, match="zero torque"):
        split_wrench(g_o, ZERO6, g_o + np.r_[0, 0, 0, 1.0, 0, 0], check=True)
    with pytest.raises(InputError, match="zero torque"):
        split_wrench_pair(g_o, g_o, ZERO6, g_o + np.r_[0, 0, 0, 1.0, 0, 0], check=True)
    # Without check, a NaN sample propagates as NaN (never a fake number).
    s = split_wrench(np.r_[math.nan, 0, 0, 0, 0, 0], np.r_[1.0, 0, 0, 0, 0, 0], g_o)
    assert math.isnan(s.beta_f)


# ----------------------------------------------------------------------- eq. 2-7, two parties


def test_two_holders_static_no_squeeze_30_70() -> None:
    """An upright bar held above and below its CoM: any vertical split is static.

    The load split of a statically indeterminate hold is the parties' free
    choice, which is exactly what alpha measures; forces through the CoM leave
    no internal wrench.
    """
    g_o = gravity_wrench(BAR)
    p_g, p_r = np.array([0, 0, 0.10]), np.array([0, 0, -0.08])
    u_g = grasp_matrix(p_g) @ (0.3 * g_o)
    u_r = grasp_matrix(p_r) @ (0.7 * g_o)
    sg, sr = split_wrench_pair(u_g, u_r, ZERO6, g_o)
    assert sg.alpha == pytest.approx(0.3, abs=1e-12)
    assert sr.alpha == pytest.approx(0.7, abs=1e-12)
    assert sg.alpha + sr.alpha == 1.0
    np.testing.assert_allclose(sg.u_int, ZERO6, atol=1e-12)
    np.testing.assert_allclose(sr.u_int, ZERO6, atol=1e-12)
    # The single-party split agrees (nothing to normalise here).
    assert split_wrench(u_g, ZERO6, g_o).alpha == pytest.approx(sg.alpha, abs=1e-12)
    # Wrist torques that keep each hand's wrench about the CoM pure load give the
    # same answer from grasps off the bar's axis.
    p_g, p_r = np.array([-0.12, 0.02, 0]), np.array([0.10, -0.01, 0.03])
    u_s_g = grasp_matrix_inv(p_g) @ (0.3 * g_o)
    u_s_r = grasp_matrix_inv(p_r) @ (0.7 * g_o)
    sg, sr = split_wrench_pair(grasp_matrix(p_g) @ u_s_g, grasp_matrix(p_r) @ u_s_r, ZERO6, g_o)
    assert (sg.alpha, sr.alpha) == pytest.approx((0.3, 0.7), abs=1e-12)
    np.testing.assert_allclose(np.r_[sg.u_int, sr.u_int], np.zeros(12), atol=1e-12)


def test_two_point_supports_lever_rule_and_bending_couple() -> None:
    """A level bar on two point grips at x = -0.105 and +0.045 m: the lever rule gives 30/70.

    Each grip's force has a lever arm about the CoM; the two torques cancel, so
    they are an internal couple (the bar's bending moment): equal and opposite in
    u_int, zero in the sum, and no internal force.
    """
    g_o = gravity_wrench(BAR)
    x_g, x_r = -0.105, 0.045
    f_g, f_r = _point_forces_static(BAR, x_g, x_r)
    u_g = grasp_matrix([x_g, 0, 0]) @ f_g
    u_r = grasp_matrix([x_r, 0, 0]) @ f_r
    sg, sr = split_wrench_pair(u_g, u_r, ZERO6, g_o)
    assert sg.alpha == pytest.approx(0.3, abs=1e-12)
    assert sr.alpha == pytest.approx(0.7, abs=1e-12)
    np.testing.assert_allclose(sg.u_int[:3], np.zeros(3), atol=1e-12)
    np.testing.assert_allclose(sg.u_int[3:], np.cross([x_g, 0, 0], f_g[:3]), atol=1e-12)
    np.testing.assert_allclose(sg.u_int + sr.u_int, ZERO6, atol=1e-12)
    assert abs(sg.u_int[4]) > 0.1


def test_equal_and_opposite_squeeze_is_all_internal() -> None:
    g_o = gravity_wrench(BAR)
    s = np.array([4.0, 0, 0, 0, 0, 0])  # 4 N squeeze along the bar's axis (world x)
    # Level bar gripped at x = -0.1 and +0.1 m with wrist torques that carry each
    # hand's 30/70 load; the squeeze acts along the line through both grips and the CoM.
    p_g, p_r = np.array([-0.1, 0, 0]), np.array([0.1, 0, 0])
    u_s_g = grasp_matrix_inv(p_g) @ (0.3 * g_o) + s
    u_s_r = grasp_matrix_inv(p_r) @ (0.7 * g_o) - s
    sg, sr = split_wrench_pair(grasp_matrix(p_g) @ u_s_g, grasp_matrix(p_r) @ u_s_r, ZERO6, g_o)
    np.testing.assert_allclose(sg.u_int, s, atol=1e-12)
    np.testing.assert_allclose(sr.u_int, -s, atol=1e-12)
    assert (sg.alpha, sr.alpha) == pytest.approx((0.3, 0.7), abs=1e-12)
    # Point grips (lever rule): the squeeze adds exactly +s and -s to u_int and
    # changes not a bit of alpha.
    x_g, x_r = -0.105, 0.045
    f_g, f_r = _point_forces_static(BAR, x_g, x_r)
    G_g, G_r = grasp_matrix([x_g, 0, 0]), grasp_matrix([x_r, 0, 0])
    base_g, base_r = split_wrench_pair(G_g @ f_g, G_r @ f_r, ZERO6, g_o)
    sq_g, sq_r = split_wrench_pair(G_g @ (f_g + s), G_r @ (f_r - s), ZERO6, g_o)
    np.testing.assert_allclose(sq_g.u_int - base_g.u_int, s, atol=1e-12)
    np.testing.assert_allclose(sq_r.u_int - base_r.u_int, -s, atol=1e-12)
    assert (sq_g.alpha, sq_r.alpha) == (base_g.alpha, base_r.alpha)
    # Known limit of eq. 7: a squeeze *along gravity* (upright bar) cannot be told
    # from a load transfer, so it moves alpha by s / (m g) instead of entering u_int.
    s_z = np.array([0, 0, 0.5, 0, 0, 0])
    vg, _ = split_wrench_pair(0.3 * g_o + s_z, 0.7 * g_o - s_z, ZERO6, g_o)
    assert vg.alpha == pytest.approx(0.3 + 0.5 / MG, abs=1e-12)
    # A twisting couple (equal and opposite torques) is internal too.
    c = np.array([0, 0, 0, 0.2, 0, 0])
    tg, tr = split_wrench_pair(g_o * 0.5 + c, g_o * 0.5 - c, ZERO6, g_o)
    np.testing.assert_allclose(tg.u_int, c, atol=1e-12)
    np.testing.assert_allclose(tr.u_int, -c, atol=1e-12)
    assert tg.alpha == tr.alpha == 0.5


def test_accelerating_moves_force_into_the_motion_share_not_the_load_share() -> None:
    g_o = gravity_wrench(BAR)
    u_mot = motion_wrench(BAR, [2.0, 0, 0, 0, 0, 0], [0, 0, 0])
    # The giver pulls the object sideways; both keep their 30/70 load.
    sg, sr = split_wrench_pair(0.3 * g_o + u_mot, 0.7 * g_o, u_mot, g_o)
    assert (sg.beta_f, sr.beta_f) == (1.0, 0.0)
    assert sg.alpha == pytest.approx(0.3) and sr.alpha == pytest.approx(0.7)
    np.testing.assert_allclose(sg.u_mot, u_mot, atol=1e-15)
    np.testing.assert_allclose(sg.u_int + sr.u_int, ZERO6, atol=1e-12)
    np.testing.assert_allclose(sg.u_int, ZERO6, atol=1e-12)
    # Sharing the acceleration force 25/75.
    sg, sr = split_wrench_pair(0.3 * g_o + 0.25 * u_mot, 0.7 * g_o + 0.75 * u_mot, u_mot, g_o)
    assert sg.beta_f == pytest.approx(0.25) and sr.beta_f == pytest.approx(0.75)
    assert sg.alpha == pytest.approx(0.3) and sr.alpha == pytest.approx(0.7)
    # Accelerating up: both betas clamp to 1, normalise to 0.5; the loads stay 30/70 and
    # the extra force needed beyond g_o sits in the motion share, not in alpha.
    u_up = motion_wrench(BAR, [0, 0, 1.0, 0, 0, 0], [0, 0, 0])
    sg, sr = split_wrench_pair(0.3 * g_o + 0.5 * u_up, 0.7 * g_o + 0.5 * u_up, u_up, g_o)
    assert (sg.beta_f, sr.beta_f) == (0.5, 0.5)
    assert sg.alpha == pytest.approx(0.3) and sr.alpha == pytest.approx(0.7)
    np.testing.assert_allclose(sg.u_int, ZERO6, atol=1e-12)


def test_pair_degenerate_cases_and_symmetry() -> None:
    g_o = gravity_wrench(BAR)
    # Nobody holds it (free fall): nobody takes part, so nobody has a share, and the
    # identity still holds because free fall is u_mot = -g_o.
    u_fall = motion_wrench(BAR, np.r_[GRAVITY, 0, 0, 0], [0, 0, 0])
    sg, sr = split_wrench_pair(ZERO6, ZERO6, u_fall, g_o)
    assert (sg.alpha, sr.alpha, sg.beta_f, sr.beta_f, sg.beta_tau, sr.beta_tau) == (0,) * 6
    np.testing.assert_array_equal(np.r_[sg.u_int, sr.u_int], np.zeros(12))
    np.testing.assert_allclose(sg.u_int + sr.u_int, -(u_fall + g_o), atol=1e-12)
    # Both hold the object at rest but push only sideways (it rests on something
    # else): eq. 7 gives 0 to both, so 0.5 each keeps eq. 3 and the weight nobody
    # carries shows in the sum of the internal wrenches.
    side = np.array([2.0, 0, 0, 0, 0, 0])
    sg, sr = split_wrench_pair(side, -side, ZERO6, g_o)
    assert (sg.alpha, sr.alpha, sg.beta_f, sr.beta_f) == (0.5, 0.5, 0.5, 0.5)
    np.testing.assert_allclose(sg.u_int + sr.u_int, -g_o, atol=1e-12)
    # Swapping the parties (wrenches and contact flags) swaps the results bit for bit.
    rng = np.random.default_rng(0)
    for k in range(40):
        u_g, u_r, u_mot = rng.normal(size=(3, 6)) * 3 + np.array([[0, 0, 2.0, 0, 0, 0]])
        on_g, on_r = bool(k % 4 != 1), bool(k % 4 != 2)
        a, b = split_wrench_pair(u_g, u_r, u_mot, g_o, touching_g=on_g, touching_r=on_r)
        b2, a2 = split_wrench_pair(u_r, u_g, u_mot, g_o, touching_g=on_r, touching_r=on_g)
        assert (a.alpha, a.beta_f, a.beta_tau) == (a2.alpha, a2.beta_f, a2.beta_tau)
        assert (b.alpha, b.beta_f, b.beta_tau) == (b2.alpha, b2.beta_f, b2.beta_tau)
        np.testing.assert_array_equal(a.u_int, a2.u_int)


def test_a_party_without_contact_has_no_share() -> None:
    """Seed 000 eq. 3-4 over the hands on the object: the one that let go carries nothing."""
    g_o = gravity_wrench(BAR)
    u_mot = motion_wrench(BAR, [0.5, 0, -1.0, 0, 0, 0], [0, 0, 0])
    u_r = g_o + 0.8 * u_mot + np.r_[0.3, 0, 0, 0, 0, 0.01]
    u_g = 0.2 * u_mot - np.r_[0.3, 0, 0, 0, 0, 0.01]  # something the flag says is not a grasp
    sg, sr = split_wrench_pair(u_g, u_r, u_mot, g_o, touching_g=False)
    assert (sg.alpha, sg.beta_f, sg.beta_tau) == (0.0, 0.0, 0.0)
    assert (sr.alpha, sr.beta_f, sr.beta_tau) == (1.0, 1.0, 1.0)
    np.testing.assert_array_equal(np.r_[sg.u_mot, sg.u_load], np.zeros(12))
    np.testing.assert_array_equal(sg.u_int, u_g)  # all of it: it is not a share of anything
    np.testing.assert_allclose(sr.u_int, u_r - u_mot - g_o, atol=1e-12)
    np.testing.assert_allclose(sg.u_int + sr.u_int, (u_g + u_r) - (u_mot + g_o), atol=1e-12)
    # Neither touches: no shares at all.
    sg, sr = split_wrench_pair(u_g, u_r, u_mot, g_o, touching_g=False, touching_r=False)
    assert (sg.alpha, sr.alpha, sg.beta_f, sr.beta_f) == (0.0, 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(np.r_[sg.u_int, sr.u_int], np.r_[u_g, u_r])


def test_released_giver_gets_no_load_while_the_receiver_lowers_the_object() -> None:
    """After the release the object accelerates down in the receiver's hand.

    f_mot points down and the receiver pushes up, so both clamped eq. 6 betas
    are 0. Handing out 0.5 of f_mot to each party regardless of contact gave
    the empty-handed giver ``alpha_g = 0.5 a / g`` (0.15 here, inside a 5 %
    passing band); the giver has let go (and its wrench is zero), so it gets 0.
    """
    g_o = gravity_wrench(BAR)
    a_down = 3.0
    u_mot = motion_wrench(BAR, [0, 0, -a_down, 0, 0, 0], [0, 0, 0])
    u_r = g_o + u_mot  # the receiver alone: m (g - a) up
    assert 0.05 < 0.5 * a_down / 9.81 < 0.95  # the old convention's alpha_g: in the band
    for touching_g in (False, True):  # the flag, or just the zero wrench, rules it out
        sg, sr = split_wrench_pair(ZERO6, u_r, u_mot, g_o, touching_g=touching_g)
        assert (sg.alpha, sg.beta_f, sg.beta_tau) == (0.0, 0.0, 0.0)
        assert sr.alpha == 1.0 and sr.beta_f == 1.0
        np.testing.assert_array_equal(sg.u_int, ZERO6)
        np.testing.assert_allclose(sr.u_int, ZERO6, atol=1e-12)  # it does all, exactly


def test_series_split_equals_the_per_sample_split_bit_for_bit() -> None:
    rng = np.random.default_rng(1)
    n = 400
    g_o = gravity_wrench(BAR)
    u_g = rng.normal(size=(n, 6)) * 3 + np.r_[0, 0, 2.0, 0, 0, 0]
    u_r = rng.normal(size=(n, 6)) * 3 + np.r_[0, 0, 2.0, 0, 0, 0]
    u_mot = rng.normal(size=(n, 6)) * 2
    u_g[::7] = 0.0  # released hands
    u_r[3::11] = 0.0
    u_mot[::5] = 0.0  # an object at rest (the 0.5 convention for the betas)
    u_g[17] = np.r_[1.0, 0, 0, 0, 0, 0]  # sideways pushes only: the 0.5 convention for alpha
    u_r[17] = -u_g[17]
    u_mot[17] = 0.0
    u_g[23, 2] = math.nan  # NaN stays NaN
    on_g, on_r = rng.random(n) > 0.2, rng.random(n) > 0.2
    on_g[17] = on_r[17] = True
    sg, sr = split_wrench_pair_series(u_g, u_r, u_mot, g_o, touching_g=on_g, touching_r=on_r)
    for i in range(n):
        eg, er = split_wrench_pair(
            u_g[i], u_r[i], u_mot[i], g_o, touching_g=bool(on_g[i]), touching_r=bool(on_r[i])
        )
        for series, one in ((sg, eg), (sr, er)):
            got = (series.alpha[i], series.beta_f[i], series.beta_tau[i])
            np.testing.assert_array_equal(got, (one.alpha, one.beta_f, one.beta_tau))
            for name in ("u_mot", "u_load", "u_int"):
                np.testing.assert_array_equal(getattr(series, name)[i], getattr(one, name))
    assert sg.alpha[17] == sr.alpha[17] == 0.5
    assert math.isnan(sg.alpha[23])
    # Scalar flags broadcast.
    all_on = split_wrench_pair_series(u_g, u_r, u_mot, g_o)[0]
    assert all_on.alpha[5] == split_wrench_pair(u_g[5], u_r[5], u_mot[5], g_o)[0].alpha


def test_motion_wrench_series_equals_the_per_sample_wrench() -> None:
    rng = np.random.default_rng(2)
    n = 50
    accel = rng.normal(size=(n, 6)) * 3
    omega = rng.normal(size=(n, 3))
    R = matrix_from_quat(quat_normalize(rng.normal(size=(n, 4))))
    got = motion_wrench_series(BAR, accel, omega, R)
    want = np.array([motion_wrench(BAR, accel[i], omega[i], R[i]) for i in range(n)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        motion_wrench_series(BAR, accel, omega),
        [motion_wrench(BAR, accel[i], omega[i]) for i in range(n)],
        rtol=1e-12,
        atol=1e-12,
    )


def test_series_functions_reject_bad_input() -> None:
    g_o = gravity_wrench(BAR)
    u = np.zeros((4, 6))
    with pytest.raises(InputError, match=r"u_r: expected shape \(4, 6\)"):
        split_wrench_pair_series(u, np.zeros((3, 6)), u, g_o)
    with pytest.raises(InputError, match="g_o"):
        split_wrench_pair_series(u, u, u, np.zeros(3))
    with pytest.raises(InputError, match=r"touching_g.*bool"):
        split_wrench_pair_series(u, u, u, g_o, touching_g=np.ones(4))
    with pytest.raises(InputError, match=r"touching_r.*\(4,\)"):
        split_wrench_pair_series(u, u, u, g_o, touching_r=np.ones(3, dtype=bool))
    with pytest.raises(InputError, match="finite"):
        split_wrench_pair_series(np.full((4, 6), math.nan), u, u, g_o, check=True)
    with pytest.raises(InputError, match="zero torque"):
        split_wrench_pair_series(u, u, u, g_o + np.r_[0, 0, 0, 1.0, 0, 0], check=True)
    with pytest.raises(InputError, match="numeric"):
        split_wrench_pair_series([["a"] * 6], u[:1], u[:1], g_o)
    with pytest.raises(InputError, match=r"R_world_obj.*\(4, 3, 3\)"):
        motion_wrench_series(BAR, u, np.zeros((4, 3)), np.eye(3))
    with pytest.raises(InputError, match="omega"):
        motion_wrench_series(BAR, u, np.zeros((4, 6)))


# ----------------------------------------------------------------------- property test


@st.composite
def _scenes(draw: st.DrawFn) -> tuple[RigidObject, np.ndarray, np.ndarray, np.ndarray, bool, bool]:
    mass = draw(st.floats(0.01, 50.0))
    moments = np.array([draw(st.floats(1e-5, 1.0)) for _ in range(2)])
    third = draw(st.floats(abs(moments[0] - moments[1]) + 1e-6, moments.sum()))
    q = quat_normalize(
        np.array([draw(st.floats(-1, 1)) for _ in range(4)]) + np.array([1e-3, 0, 0, 0])
    )
    R = matrix_from_quat(q)
    obj = RigidObject(mass, R @ np.diag([*moments, third]) @ R.T)
    big = st.floats(-100.0, 100.0)
    zero_or = st.one_of(st.just(0.0), st.floats(-1e-6, 1e-6), big)
    accel = np.array([draw(zero_or) for _ in range(6)])
    omega = np.array([draw(zero_or) for _ in range(3)]) * 0.2
    u_g = np.array([draw(big) for _ in range(6)]) * draw(st.sampled_from([0.0, 1.0, 1.0]))
    u_r = np.array([draw(big) for _ in range(6)]) * draw(st.sampled_from([0.0, 1.0, 1.0]))
    on_g, on_r = draw(st.booleans()), draw(st.booleans())
    return obj, motion_wrench(obj, accel, omega, R), u_g, u_r, on_g, on_r


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(_scenes())
def test_split_property_bounds_sums_and_identity(scene) -> None:
    obj, u_mot, u_g, u_r, on_g, on_r = scene
    g_o = gravity_wrench(obj)
    single = split_wrench(u_g, u_mot, g_o, check=True)
    sg, sr = split_wrench_pair(u_g, u_r, u_mot, g_o, touching_g=on_g, touching_r=on_r, check=True)
    for s in (single, sg, sr):
        assert isinstance(s, WrenchSplit)
        for value in (s.alpha, s.beta_f, s.beta_tau):
            assert 0.0 <= value <= 1.0
        for arr in (s.u_mot, s.u_load, s.u_int):
            assert np.all(np.isfinite(arr))
    np.testing.assert_allclose(sg.u_mot + sg.u_load + sg.u_int, u_g, atol=1e-9)
    np.testing.assert_allclose(single.u_mot + single.u_load + single.u_int, u_g, atol=1e-9)
    part_g, part_r = on_g and bool(np.any(u_g)), on_r and bool(np.any(u_r))
    for part, s in ((part_g, sg), (part_r, sr)):
        if not part:  # no contact or no force: no share of anything (eq. 3 over the others)
            assert (s.alpha, s.beta_f, s.beta_tau) == (0.0, 0.0, 0.0)
    if not (part_g or part_r):
        return
    assert sg.alpha + sr.alpha == 1.0
    assert sg.beta_f + sr.beta_f == 1.0
    assert sg.beta_tau + sr.beta_tau == 1.0
    scale = 1.0 + np.abs(np.concatenate([u_g, u_r, u_mot, g_o])).max()
    np.testing.assert_allclose(sg.u_int + sr.u_int, (u_g + u_r) - (u_mot + g_o), atol=1e-12 * scale)
