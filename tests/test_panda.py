"""The Panda model and its runtime access: kinematics, dynamics, limits, F/T (issue 3 §1)."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from handoverkit import jit
from handoverkit.control.gripper import GripperController
from handoverkit.errors import ConfigError, InputError, NotAvailableError, PhysicsError
from handoverkit.sim.arm import Arm, ft_wrench_tool_on_arm
from handoverkit.sim.panda import (
    PANDA_Q_HOME,
    PANDA_Q_MAX,
    PANDA_Q_MIN,
    PANDA_TAU_MAX,
    HandParams,
    PandaJointParams,
    add_panda,
    apply_physics_options,
    build_panda,
    build_panda_model,
    panda_dh_fk,
)

G = 9.81
Q_MIN, Q_MAX = np.array(PANDA_Q_MIN), np.array(PANDA_Q_MAX)


def _random_q(rng: np.random.Generator, margin: float = 0.1) -> np.ndarray:
    return rng.uniform(Q_MIN + margin, Q_MAX - margin)


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _quat_log_diff(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Rotation vector r (world frame) with exp(r) * qb = qa (own implementation)."""
    w, x, y, z = qb
    qb_inv = np.array([w, -x, -y, -z])
    # Hamilton product qa * qb^-1
    a0, a1, a2, a3 = qa
    b0, b1, b2, b3 = qb_inv
    d = np.array(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ]
    )
    if d[0] < 0:
        d = -d
    v = d[1:]
    s = np.linalg.norm(v)
    if s < 1e-15:
        return 2.0 * v
    return 2.0 * np.arctan2(s, d[0]) * v / s


@pytest.fixture(scope="module")
def panda():
    model, handles = build_panda()
    return model, handles


def _hold_open(model, data, arm, ctrl_hand: GripperController) -> None:
    arm.set_finger_forces(ctrl_hand.step(arm.width(), arm.finger_q(), arm.finger_dq(), 0.0))


# ------------------------------------------------------------------ kinematics
def test_dh_fk_known_answer_at_zero():
    # q = 0: arm straight up, elbow offsets cancel, flange points down:
    # x = a7 = 0.088, z = 0.333 + 0.316 + 0.384 - 0.107
    p, R = panda_dh_fk(np.zeros(7))
    np.testing.assert_allclose(p, [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    p7, _ = panda_dh_fk(np.zeros(7), flange=False)
    np.testing.assert_allclose(p7, [0.088, 0.0, 1.033], atol=1e-12)


def test_flange_site_matches_dh_fk_at_random_configurations(panda):
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    rng = np.random.default_rng(0)
    sid = model.site(handles.flange_site).id
    for _ in range(20):
        q = _random_q(rng, margin=0.0)
        arm.set_q(q)
        p_dh, R_dh = panda_dh_fk(q)
        np.testing.assert_allclose(data.site_xpos[sid], p_dh, atol=1e-6)
        assert _rot_angle(data.site_xmat[sid].reshape(3, 3), R_dh) < 1e-6
        _, q_wxyz = arm.flange_pose()
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, q_wxyz)
        assert _rot_angle(R.reshape(3, 3), R_dh) < 1e-6


def test_base_pose_moves_the_whole_arm():
    yaw = 0.7
    quat = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    model, handles = build_panda(base_pos=(0.5, -0.2, 0.8), base_quat=quat)
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    q = np.array(PANDA_Q_HOME)
    arm.set_q(q)
    p_dh, _ = panda_dh_fk(q)
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    np.testing.assert_allclose(
        arm.flange_pose()[0], np.array([0.5, -0.2, 0.8]) + Rz @ p_dh, atol=1e-9
    )


def test_tcp_geometry_at_home(panda):
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    arm.set_q(np.array(PANDA_Q_HOME))
    p_fl, _ = arm.flange_pose()
    p_tcp, q_tcp = arm.tcp_pose()
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q_tcp)
    R = R.reshape(3, 3)
    # Franka Hand TCP 0.1034 m along the flange z (which points down at home)
    np.testing.assert_allclose(p_tcp, p_fl + np.array([0, 0, -0.1034]), atol=1e-9)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-9)  # approach down
    # closing axis horizontal; the TCP sits halfway between the pads
    assert abs(R[2, 1]) < 1e-9
    pads = [data.geom_xpos[model.geom(n).id] for n in handles.pad_geom_names]
    np.testing.assert_allclose(0.5 * (pads[0] + pads[1]), p_tcp, atol=1e-9)
    np.testing.assert_allclose(np.dot(pads[0] - pads[1], R[:, 1]) > 0, True)


def test_tcp_jacobian_matches_central_differences(panda):
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(5):
        q = _random_q(rng, margin=0.05)
        arm.set_q(q)
        J = arm.jacobian()
        J_fd = np.zeros((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = h
            arm.set_q(q + dq)
            p_plus, q_plus = arm.tcp_pose()
            arm.set_q(q - dq)
            p_minus, q_minus = arm.tcp_pose()
            J_fd[:3, i] = (p_plus - p_minus) / (2 * h)
            J_fd[3:, i] = _quat_log_diff(q_plus, q_minus) / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-6)


def test_tcp_twist_equals_jacobian_times_joint_speed(panda):
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    rng = np.random.default_rng(0)
    q = _random_q(rng)
    arm.set_q(q)
    dq = rng.normal(size=7)
    data.qvel[: arm.n_joints] = dq
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(arm.tcp_twist(), arm.jacobian() @ dq, atol=1e-12)
    np.testing.assert_allclose(arm.dq(), dq)


# -------------------------------------------------------------------- dynamics
def test_mass_matrix_and_bias_match_inverse_dynamics():
    model, handles = build_panda(joints=PandaJointParams.frictionless())
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = np.clip(np.array(PANDA_Q_HOME) + rng.normal(scale=0.3, size=7), Q_MIN, Q_MAX)
        arm.set_q(q, width_m=0.04)
        assert data.nefc == 0  # no contact or limit constraint adds to the balance
        data.qvel[:7] = rng.normal(size=7)
        qacc = np.zeros(model.nv)
        qacc[:7] = rng.normal(size=7)
        mujoco.mj_forward(model, data)
        M, b = arm.mass_matrix(), arm.bias()
        data.qacc[:] = qacc
        mujoco.mj_inverse(model, data)
        expected = M @ qacc[:7] + b - data.qfrc_passive[:7]
        np.testing.assert_allclose(data.qfrc_inverse[:7], expected, atol=1e-9)
        assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0)
        # armature is on the diagonal of M
        assert np.all(np.diag(M) >= np.array(PandaJointParams().armature_kgm2))


@pytest.mark.parametrize("joints", [PandaJointParams.frictionless(), PandaJointParams()])
def test_gravity_compensation_holds_the_arm_still(joints):
    """tau = bias() and the hand held open: the TCP drifts < 1 mm over 2 s at 1 ms."""
    model, handles = build_panda(joints=joints)
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    grip = GripperController(handles.hand)
    rng = np.random.default_rng(0)
    for q in (np.array(PANDA_Q_HOME), _random_q(rng, 0.3), _random_q(rng, 0.3)):
        arm.set_q(q, width_m=handles.hand.max_width_m)
        p0, _ = arm.tcp_pose()
        for _ in range(2000):
            mujoco.mj_step1(model, data)
            arm.set_torque(arm.bias())
            _hold_open(model, data, arm, grip)
            mujoco.mj_step2(model, data)
        mujoco.mj_forward(model, data)
        assert np.linalg.norm(arm.tcp_pose()[0] - p0) < 1e-3
        assert np.abs(arm.dq()).max() < 1e-3


def test_without_gravity_compensation_the_arm_falls():
    """Negative control for the test above: zero torque lets the arm sag by centimetres."""
    model, handles = build_panda()
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    arm.set_q(np.array(PANDA_Q_HOME))
    p0, _ = arm.tcp_pose()
    for _ in range(500):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    assert np.linalg.norm(arm.tcp_pose()[0] - p0) > 0.02


def test_torque_limits_are_enforced(panda):
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    arm.set_q(np.array(PANDA_Q_HOME))
    tau_max = np.array(PANDA_TAU_MAX)
    sent = arm.set_torque(np.array([1e3, -1e3, 1e3, -1e3, 1e3, -1e3, 1e3]))
    np.testing.assert_allclose(sent, tau_max * np.array([1, -1, 1, -1, 1, -1, 1]))
    # MuJoCo itself also clips a ctrl written past the arm runtime
    data.ctrl[:7] = 5e3
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.actuator_force[:7], tau_max)
    np.testing.assert_allclose(model.actuator_forcerange[:7, 1], tau_max)
    np.testing.assert_allclose(model.actuator_ctrlrange[:7, 1], tau_max)
    # within the limits nothing is changed
    tau = 0.5 * tau_max
    np.testing.assert_allclose(arm.set_torque(tau), tau)


def test_bad_commands_raise_clear_errors(panda):
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    with pytest.raises(InputError, match="finite"):
        arm.set_torque(np.full(7, np.nan))
    with pytest.raises(InputError, match="shape"):
        arm.set_torque(np.zeros(6))
    with pytest.raises(InputError, match="joint limits"):
        arm.set_q(np.zeros(7))  # q4 = 0 is outside [-3.0718, -0.0698]
    with pytest.raises(InputError, match="shape"):
        panda_dh_fk(np.zeros(6))
    with pytest.raises(InputError):
        arm.set_width(0.2)


# ------------------------------------------------------------------------- F/T
def _settle_static(model, data, arm, steps: int, grip: GripperController, grip_force: float):
    q0 = arm.q()
    readings = []
    for _ in range(steps):
        mujoco.mj_step1(model, data)
        arm.set_torque(arm.bias() + 400.0 * (q0 - arm.q()) - 40.0 * arm.dq())
        arm.set_finger_forces(grip.step(arm.width(), arm.finger_q(), arm.finger_dq(), grip_force))
        mujoco.mj_step2(model, data)
        readings.append(arm.ft_wrench_tool_on_arm())
    return np.array(readings)


def test_ft_reads_the_hand_weight_at_rest(panda):
    """Sign convention: the tool pushes the arm down by its weight; torque r x f at the sensor."""
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    grip = GripperController(handles.hand)
    rng = np.random.default_rng(0)
    m_hand = arm.hand_mass_kg
    assert m_hand == pytest.approx(0.73)
    for q in (np.array(PANDA_Q_HOME), _random_q(rng, 0.3)):
        arm.set_q(q, width_m=0.08)
        w = _settle_static(model, data, arm, 300, grip, 0.0)[-1]
        _, q_ft = arm.ft_pose()
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, q_ft)
        R = R.reshape(3, 3)
        f_world = np.array([0.0, 0.0, -m_hand * G])
        np.testing.assert_allclose(R @ w[:3], f_world, atol=1e-3 * m_hand * G)
        hand_id = model.body(handles.hand_body).id
        r = data.subtree_com[hand_id] - data.site_xpos[model.site(handles.ft_site).id]
        np.testing.assert_allclose(R @ w[3:], np.cross(r, f_world), atol=2e-4)
        # the module-level helper agrees with the cached one
        np.testing.assert_allclose(
            ft_wrench_tool_on_arm(model, data, handles), arm.ft_wrench_tool_on_arm()
        )


@pytest.mark.parametrize("box_mass_kg", [0.5, 0.2])
def test_tared_ft_reads_the_held_object_weight(box_mass_kg):
    """Issue 3 §1 acceptance: tared F/T = weight of the held object within 2 % at rest."""
    spec = mujoco.MjSpec()
    apply_physics_options(spec)
    handles = add_panda(spec)
    box = spec.worldbody.add_body(name="box", pos=[1.0, 1.0, 0.2])
    box.add_freejoint()
    box.gravcomp = 1.0  # weightless until it is held
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.025, 0.03], mass=box_mass_kg)
    model = spec.compile()
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    grip = GripperController(handles.hand)
    q = np.array([0.2, -0.5, 0.1, -2.2, 0.1, 1.9, 0.6])
    arm.set_q(q, width_m=0.08)
    # tare: empty hand, at rest in the measuring configuration
    tare = _settle_static(model, data, arm, 300, grip, 0.0)[-50:].mean(axis=0)
    # put the weightless box between the pads and close with 20 N
    p, q_tcp = arm.tcp_pose()
    qa = model.jnt_qposadr[model.body("box").jntadr[0]]
    data.qpos[qa : qa + 3] = p
    data.qpos[qa + 3 : qa + 7] = q_tcp
    mujoco.mj_forward(model, data)
    _settle_static(model, data, arm, 400, grip, 20.0)
    model.body_gravcomp[model.body("box").id] = 0.0  # gravity on
    held = _settle_static(model, data, arm, 500, grip, 20.0)[-50:].mean(axis=0)
    _, q_ft = arm.ft_pose()
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q_ft)
    f_world = R.reshape(3, 3) @ (held[:3] - tare[:3])
    weight = box_mass_kg * G
    assert f_world[2] == pytest.approx(-weight, rel=0.02)
    assert np.linalg.norm(f_world[:2]) < 0.02 * weight


def test_ft_sensor_can_be_left_out():
    model, handles = build_panda(ft_sensor=False)
    assert handles.ft_force_sensor is None and model.nsensor == 0
    arm = Arm(model, mujoco.MjData(model), handles)
    with pytest.raises(NotAvailableError):
        arm.ft_wrench_tool_on_arm()


# --------------------------------------------------------------------------- IK
def test_ik_reaches_a_reachable_pose_without_touching_data(panda):
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q_ref = np.clip(np.array(PANDA_Q_HOME) + rng.normal(scale=0.3, size=7), Q_MIN, Q_MAX)
        arm.set_q(q_ref)
        p_t, q_t = arm.tcp_pose()
        arm.set_q(np.array(PANDA_Q_HOME))
        qpos_before = data.qpos.copy()
        q = arm.ik(p_t, q_t, np.array(PANDA_Q_HOME))
        np.testing.assert_array_equal(data.qpos, qpos_before)
        assert np.all(q >= Q_MIN) and np.all(q <= Q_MAX)
        arm.set_q(q)
        p, qq = arm.tcp_pose()
        assert np.linalg.norm(p - p_t) < 1e-4
        assert np.linalg.norm(_quat_log_diff(qq, q_t)) < 1e-3


def test_ik_raises_for_an_unreachable_pose(panda):
    model, handles = panda
    arm = Arm(model, mujoco.MjData(model), handles)
    arm.set_q(np.array(PANDA_Q_HOME))
    with pytest.raises(ConfigError, match="not reached"):
        arm.ik(np.array([2.0, 0.0, 0.5]), np.array([0.0, 1.0, 0.0, 0.0]), max_iter=100)


# ------------------------------------------------------------------- structure
def test_model_structure_and_limits(panda):
    model, handles = panda
    assert model.nu == 9 and len(handles.joint_names) == 7
    np.testing.assert_allclose(model.jnt_range[:7], np.column_stack((Q_MIN, Q_MAX)))
    np.testing.assert_allclose(model.body_mass[model.body("robot/link1").id], 4.970684)
    assert model.opt.timestep == 0.001 and model.opt.impratio == 10.0
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert handles.tcp_site == "robot/tcp"
    assert handles.pad_geom_names == ("robot/pad_left", "robot/pad_right")
    assert isinstance(build_panda_model(), mujoco.MjModel)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0  # no self-contact at home


def test_arm_collides_with_the_world_and_another_robot():
    spec = mujoco.MjSpec()
    apply_physics_options(spec)
    a = add_panda(spec, prefix="a/")
    # a second robot facing the first, 0.6 m away, hands overlapping at home
    add_panda(spec, prefix="b/", base_pos=(0.6, 0.0, 0.0), base_quat=(0.0, 0.0, 0.0, 1.0))
    spec.worldbody.add_geom(
        name="obstacle", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0], pos=[0.0, 0.0, 0.65]
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    qpos = np.zeros(model.nq)
    for k, off in enumerate((0, 9)):
        qpos[off : off + 7] = PANDA_Q_HOME
        qpos[off + 7 : off + 9] = 0.04
        del k
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    bodies = {model.geom_bodyid[c.geom1] for c in data.contact[: data.ncon]} | {
        model.geom_bodyid[c.geom2] for c in data.contact[: data.ncon]
    }
    names = {model.body(b).name for b in bodies}
    assert "world" in names  # the obstacle touches robot a's upper arm
    assert any(n.startswith("a/") for n in names) and any(n.startswith("b/") for n in names)
    with pytest.raises(ConfigError, match="already used"):
        add_panda(spec, prefix="a/")
    del a


def test_degree_compiler_units_are_respected():
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    add_panda(spec, hand=None)
    model = spec.compile()
    np.testing.assert_allclose(model.jnt_range[:7], np.column_stack((Q_MIN, Q_MAX)))
    assert model.nu == 7


def test_hand_params_validation_and_presets():
    wsg = HandParams.wsg50()
    assert wsg.max_grip_force_N == 80.0 and wsg.max_width_m == 0.11
    model, handles = build_panda(hand=wsg)
    assert Arm(model, mujoco.MjData(model), handles).hand_mass_kg == pytest.approx(1.2)
    with pytest.raises(ConfigError, match="max_grip_force_N"):
        HandParams(max_grip_force_N=-1.0)
    with pytest.raises(ConfigError, match="pad_condim"):
        HandParams(pad_condim=5)
    with pytest.raises(PhysicsError, match="triangle"):
        HandParams(inertia_kgm2=(1.0, 0.1, 0.1))
    with pytest.raises(PhysicsError, match="fingers"):
        HandParams(mass_kg=0.02)
    with pytest.raises(ConfigError, match="finite"):
        HandParams(max_width_m=float("nan"))
    with pytest.raises(ConfigError, match="7 values"):
        PandaJointParams(damping_Nms_per_rad=(0.1,) * 6)
    assert dataclasses.replace(HandParams(), pad_condim=6).pad_condim == 6


# -------------------------------------------------------- read_state (1 kHz path)
def _random_motion(model, data, rng: np.random.Generator) -> None:
    """A random configuration and velocity of every dof, with kinematics and M up to date."""
    arm_q = _random_q(rng)
    data.qpos[:7] = arm_q
    data.qvel[:] = rng.normal(0.0, 0.5, model.nv)
    mujoco.mj_forward(model, data)


@pytest.mark.parametrize("step_first", [False, True])
def test_read_state_equals_the_per_quantity_methods(panda, step_first):
    """Bit for bit, after mj_forward and after mj_step1, with the fingers and a free box moving."""
    spec = mujoco.MjSpec()
    apply_physics_options(spec)
    handles = add_panda(spec, hand=HandParams.franka())
    box = spec.worldbody.add_body(name="box", pos=[0.5, 0.0, 0.5])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.03, 0.03], mass=0.5)
    model = spec.compile()
    data = mujoco.MjData(model)
    fast = Arm(model, data, handles, compiled=True, span=True)
    slow = Arm(model, data, handles, compiled=False)
    assert fast.uses_span and not slow.uses_span  # the gather kernel runs, not the fallback
    rng = np.random.default_rng(0)
    for _ in range(25):
        _random_motion(model, data, rng)
        if step_first:
            mujoco.mj_step1(model, data)
        s = fast.read_state()
        p, q = slow.tcp_pose()
        expected = {
            "p_world_tcp": p, "q_world_tcp": q, "twist_tcp": slow.tcp_twist(),
            "J": slow.jacobian(), "M": slow.mass_matrix(), "bias": slow.bias(), "q": slow.q(),
            "dq": slow.dq(), "finger_q": slow.finger_q(), "finger_dq": slow.finger_dq(),
        }  # fmt: skip
        for name, value in expected.items():
            np.testing.assert_array_equal(getattr(s, name), value, err_msg=name)
        assert s.width == slow.width()
        s_ref = slow.read_state()
        for name in expected:
            np.testing.assert_array_equal(getattr(s_ref, name), getattr(s, name), err_msg=name)
    assert fast.read_state() is fast.read_state()  # one state object, refilled


_STATE_FIELDS = (
    "p_world_tcp", "q_world_tcp", "twist_tcp", "J", "M", "bias", "q", "dq", "finger_q",
    "finger_dq",
)  # fmt: skip


@pytest.mark.parametrize("compiled", [True, False])
def test_read_state_through_the_span_equals_the_per_quantity_calls(panda, compiled):
    """span=True (one view of MjData's buffer) and span=False (mj_jacSite, mj_fullM...)."""
    model, handles = panda
    data = mujoco.MjData(model)
    through_span = Arm(model, data, handles, compiled=compiled, span=True)
    through_calls = Arm(model, data, handles, compiled=compiled, span=False)
    assert through_span.uses_span and not through_calls.uses_span
    rng = np.random.default_rng(4)
    for k in range(20):
        _random_motion(model, data, rng)
        if k % 2:
            mujoco.mj_step1(model, data)
        a, b = through_span.read_state(), through_calls.read_state()
        for name in _STATE_FIELDS:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12)
        assert np.any(a.dq) and np.any(a.finger_dq)  # a state that moves, not zeros


def test_read_state_uses_the_span_only_on_verified_mujoco_versions(panda, monkeypatch):
    import handoverkit.sim.arm as arm_mod

    assert arm_mod.span_verified("4.0.1") and arm_mod.span_verified("4.1.0")
    assert not arm_mod.span_verified("5.0.0") and not arm_mod.span_verified("3.3.7")
    model, handles = panda
    data = mujoco.MjData(model)
    default = Arm(model, data, handles)
    assert default.uses_span == (jit.ENABLED and arm_mod.span_verified())
    monkeypatch.setattr(arm_mod, "SPAN_VERIFIED_MUJOCO", ())  # as on an unverified version
    unverified = Arm(model, data, handles, compiled=True)
    assert not unverified.uses_span  # the per-quantity calls
    asked = Arm(model, data, handles, compiled=True, span=True)
    assert asked.uses_span  # a test of a new version can still ask for the span
    _random_motion(model, data, np.random.default_rng(5))
    a, b = asked.read_state(), unverified.read_state()
    for name in _STATE_FIELDS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12)


def test_read_state_quaternion_is_mju_mat2quat_on_every_branch(panda):
    """The in-kernel mat2Quat takes each of MuJoCo's four branches with the same result."""
    model, handles = panda
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles, compiled=True, span=True)
    arm.set_q(np.array(PANDA_Q_HOME))
    tcp = model.site(handles.tcp_site).id
    rng = np.random.default_rng(1)
    branches = set()
    for k in range(400):
        axis = rng.normal(size=3)
        angle = np.pi * (k % 4) / 3.0 + rng.uniform(-0.2, 0.2)  # angles near 0, pi/3, 2pi/3, pi
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, axis / np.linalg.norm(axis), angle)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        data.site_xmat[tcp] = mat
        expected = np.zeros(4)
        mujoco.mju_mat2Quat(expected, mat)
        np.testing.assert_array_equal(arm.read_state().q_world_tcp, expected)
        trace_pos = mat[0] + mat[4] + mat[8] > 0
        branches.add("w" if trace_pos else "xyz"[int(np.argmax(mat[[0, 4, 8]]))])
    assert branches == {"w", "x", "y", "z"}


def test_read_state_without_a_hand_and_with_gaps_in_the_dofs():
    """An arm after another free body (dof addresses do not start at 0) and no fingers."""
    spec = mujoco.MjSpec()
    apply_physics_options(spec)
    first = spec.worldbody.add_body(name="first", pos=[1.0, 1.0, 0.5])
    first.add_freejoint()
    first.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0], mass=1.0)
    handles = add_panda(spec, hand=None)
    model = spec.compile()
    data = mujoco.MjData(model)
    fast = Arm(model, data, handles, compiled=True, span=True)
    slow = Arm(model, data, handles, compiled=False)
    rng = np.random.default_rng(2)
    data.qpos[7:14] = _random_q(rng)
    data.qvel[:] = rng.normal(0.0, 0.5, model.nv)
    mujoco.mj_forward(model, data)
    s = fast.read_state()
    np.testing.assert_array_equal(s.J, slow.jacobian())
    np.testing.assert_array_equal(s.M, slow.mass_matrix())
    np.testing.assert_array_equal(s.twist_tcp, slow.tcp_twist())
    np.testing.assert_array_equal(s.dq, slow.dq())
    assert s.finger_q.shape == (0,) and s.width == 0.0


def test_set_torque_compiled_equals_reference(panda):
    model, handles = panda
    rng = np.random.default_rng(3)
    data_a, data_b = mujoco.MjData(model), mujoco.MjData(model)
    fast = Arm(model, data_a, handles, compiled=True)
    slow = Arm(model, data_b, handles, compiled=False)
    tau_max = np.array(PANDA_TAU_MAX)
    for _ in range(20):
        tau = rng.normal(0.0, 1.5, 7) * tau_max  # about a third of them saturate
        np.testing.assert_array_equal(fast.set_torque(tau), slow.set_torque(tau))
        np.testing.assert_array_equal(data_a.ctrl, data_b.ctrl)
    strided = np.repeat(rng.normal(0.0, 50.0, 7), 2)[::2]  # any float64 layout works
    strided.flags.writeable = False
    np.testing.assert_array_equal(fast.set_torque(strided), slow.set_torque(strided))
    np.testing.assert_array_equal(fast.set_torque([1, 2, 3, 4, 5, 6, 7]), np.arange(1.0, 8.0))
    ctrl_before = data_a.ctrl.copy()
    for arm in (fast, slow):
        with pytest.raises(InputError, match="expected finite torques"):
            arm.set_torque(np.array([0, 0, np.inf, 0, 0, 0, 0.0]))
        with pytest.raises(InputError, match="expected shape"):
            arm.set_torque(np.zeros(6))
    np.testing.assert_array_equal(data_a.ctrl, ctrl_before)  # nothing written
