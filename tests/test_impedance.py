"""Physics tests of ``control.impedance`` on a torque-controlled arm simulated in MuJoCo.

The arm is built here with ``MjSpec``: a 7-DoF chain of capsules with the joint
axes of a KUKA LWR / Franka Panda (z, y, z, y, z, y, z), link lengths and
masses of that size, motor actuators, no contacts, 1 ms steps. The
controller reads its Jacobian, mass matrix and ``qfrc_bias`` each tick (after
``mj_step1``) and writes joint torques (before ``mj_step2``), as a 1 kHz torque
loop on hardware would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from handoverkit.config import replace_from_dict
from handoverkit.control import _impedance_kernel as _kernel
from handoverkit.control.impedance import (
    GRAVITY_MPS2,
    ImpedanceController,
    ImpedanceParams,
    cartesian_impedance_torque,
    critical_damping,
    nullspace_projector,
    task_inertia,
    velocity_tracking_torque,
    weight_support_wrench,
)
from handoverkit.errors import ConfigError, InputError
from handoverkit.party import Command
from handoverkit.spatial import quat_error, quat_from_axis_angle, quat_mul

DT_S = 0.001
# (joint offset along the parent's z, m; joint axis; link mass, kg; capsule length, m)
LINKS = (
    (0.10, (0, 0, 1), 3.0, 0.21),
    (0.21, (0, 1, 0), 3.0, 0.20),
    (0.20, (0, 0, 1), 2.5, 0.20),
    (0.20, (0, 1, 0), 2.5, 0.20),
    (0.20, (0, 0, 1), 1.5, 0.19),
    (0.19, (0, 1, 0), 1.5, 0.078),
    (0.078, (0, 0, 1), 1.0, 0.10),
)
EE_OFFSET_M = 0.10  # site on the last link, m
Q0 = np.array([0.2, 0.7, -0.3, -1.4, 0.4, 0.9, 0.3])  # a generic, well-conditioned posture


def build_arm(payload_kg: float = 0.0) -> mujoco.MjModel:
    """The 7-DoF test arm; ``payload_kg`` adds a point-like mass at the end-effector site."""
    spec = mujoco.MjSpec()
    spec.option.timestep = DT_S
    parent = spec.worldbody
    for i, (dz, axis, mass, length) in enumerate(LINKS):
        body = parent.add_body(name=f"link{i + 1}", pos=[0, 0, dz])
        body.add_joint(
            name=f"j{i + 1}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(axis), armature=0.01
        )
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0, 0, 0, 0, 0, length],
            size=[0.04, 0, 0],
            mass=mass,
            contype=0,
            conaffinity=0,
        )
        parent = body
    parent.add_site(name="ee", pos=[0, 0, EE_OFFSET_M])
    if payload_kg:
        parent.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            pos=[0, 0, EE_OFFSET_M],
            size=[0.03, 0, 0],
            mass=payload_kg,
            contype=0,
            conaffinity=0,
        )
    for i in range(len(LINKS)):
        spec.add_actuator(name=f"m{i + 1}", target=f"j{i + 1}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    return spec.compile()


@dataclass
class ArmState:
    """What the controller reads on one tick (all copies)."""

    J: np.ndarray  # (6, n)
    twist: np.ndarray  # (6,)
    p: np.ndarray  # (3,)
    q: np.ndarray  # (4,)
    M: np.ndarray  # (n, n)
    bias: np.ndarray  # (n,)
    qpos: np.ndarray  # (n,)
    qvel: np.ndarray  # (n,)


class ArmSim:
    """Steps ``model`` with a torque law; the law may see a different ``ctrl_model``.

    With ``ctrl_model`` (e.g. the arm without its payload) the controller's
    Jacobian, mass matrix and bias come from that model at the simulated state,
    like a real controller whose dynamics model does not know the held object.
    """

    def __init__(
        self, model: mujoco.MjModel, q0: np.ndarray, ctrl_model: mujoco.MjModel | None = None
    ) -> None:
        self.m = model
        self.d = mujoco.MjData(model)
        self.d.qpos[:] = q0
        mujoco.mj_forward(self.m, self.d)
        self.cm = ctrl_model
        self.cd = None if ctrl_model is None else mujoco.MjData(ctrl_model)
        self.site = model.site("ee").id
        self.ee_body = model.site_bodyid[self.site]
        n = model.nv
        self._jp = np.zeros((3, n))
        self._jr = np.zeros((3, n))
        self._M = np.zeros((n, n))

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position and quaternion of the current kinematics."""
        return self.d.site_xpos[self.site].copy(), self.d.site_xquat[self.site].copy()

    def _read(self) -> ArmState:
        m, d = self.m, self.d
        if self.cm is not None:
            self.cd.qpos[:] = d.qpos
            self.cd.qvel[:] = d.qvel
            mujoco.mj_forward(self.cm, self.cd)
            m, d = self.cm, self.cd
        mujoco.mj_jacSite(m, d, self._jp, self._jr, self.site)
        J = np.vstack([self._jp, self._jr])
        mujoco.mj_fullM(m, d, self._M)
        return ArmState(
            J=J,
            twist=J @ d.qvel,
            p=d.site_xpos[self.site].copy(),
            q=d.site_xquat[self.site].copy(),
            M=self._M.copy(),
            bias=d.qfrc_bias.copy(),
            qpos=d.qpos.copy(),
            qvel=d.qvel.copy(),
        )

    def run(self, law, duration_s: float, wrench_ext: np.ndarray | None = None) -> list[ArmState]:
        """Run ``law(state) -> tau`` for ``duration_s``; ``wrench_ext`` acts at the site."""
        states = []
        for _ in range(round(duration_s / DT_S)):
            mujoco.mj_step1(self.m, self.d)
            s = self._read()
            if wrench_ext is not None:
                # xfrc_applied acts at the body's centre of mass: move the wrench there.
                r = self.d.site_xpos[self.site] - self.d.xipos[self.ee_body]
                self.d.xfrc_applied[self.ee_body, :3] = wrench_ext[:3]
                self.d.xfrc_applied[self.ee_body, 3:] = wrench_ext[3:] + np.cross(r, wrench_ext[:3])
            self.d.ctrl[:] = law(s)
            mujoco.mj_step2(self.m, self.d)
            states.append(s)
        return states


@pytest.fixture(scope="module")
def arm() -> mujoco.MjModel:
    return build_arm()


def controller_law(ctrl: ImpedanceController, command: Command, use_mass: bool = True):
    def law(s: ArmState) -> np.ndarray:
        M = s.M if use_mass else None
        return ctrl.torque(s.J, s.twist, s.p, s.q, command, s.bias, M, s.qpos, s.qvel)

    return law


def start_pose(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    return ArmSim(model, Q0).pose()


def rotated(q: np.ndarray, rotvec_world) -> np.ndarray:
    return quat_mul(quat_from_axis_angle(np.asarray(rotvec_world, float)), q)


def state_at(model: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray | None = None) -> ArmState:
    sim = ArmSim(model, qpos)
    if qvel is not None:
        sim.d.qvel[:] = qvel
        mujoco.mj_forward(sim.m, sim.d)
    return sim._read()


# --------------------------------------------------------------------------- convergence


def test_converges_to_cartesian_attractor_from_offset_start(arm):
    p0, q0 = start_pose(arm)
    p_d = p0 + np.array([0.06, -0.05, 0.04])
    q_d = rotated(q0, [0.15, -0.2, 0.17])  # 0.3 rad
    ctrl = ImpedanceController(ImpedanceParams())
    states = ArmSim(arm, Q0).run(controller_law(ctrl, ImpedanceParams().command(p_d, q_d)), 3.0)
    assert np.linalg.norm(states[0].p - p_d) > 0.08
    assert np.linalg.norm(quat_error(q_d, states[0].q)) > 0.29
    last = states[-1]
    assert np.linalg.norm(last.p - p_d) < 0.002
    assert np.linalg.norm(quat_error(q_d, last.q)) < 0.01
    assert np.linalg.norm(last.twist) < 1e-3


def test_static_deflection_is_force_over_stiffness_per_axis(arm):
    """K x~ + f_ext = 0 at rest, axis by axis, with the posture task running."""
    p_d, q_d = start_pose(arm)
    K = np.array([400.0, 600.0, 800.0, 60.0, 60.0, 60.0])
    wrench = np.array([4.0, -6.0, 8.0, 0.6, -0.45, 0.3])  # N, N m, at the end effector
    command = Command(p_world_target=p_d, q_world_target=q_d, stiffness=K)
    ctrl = ImpedanceController(ImpedanceParams(nullspace_stiffness=10.0))
    last = ArmSim(arm, Q0).run(controller_law(ctrl, command), 3.0, wrench_ext=wrench)[-1]
    deflection = np.concatenate([last.p - p_d, -quat_error(q_d, last.q)])
    np.testing.assert_allclose(deflection, wrench / K, rtol=0.05)
    assert np.linalg.norm(last.twist) < 1e-4


# --------------------------------------------------------------------------- damping


def step_overshoot(model, axis: int, params: ImpedanceParams, size: float, use_mass: bool = True):
    """Fractional overshoot and rise time (to 90 %) of a step of the attractor along ``axis``."""
    p0, q0 = start_pose(model)
    p_d, q_d = p0.copy(), q0.copy()
    if axis < 3:
        p_d[axis] += size
    else:
        q_d = rotated(q0, size * np.eye(3)[axis - 3])
    command = params.command(p_d, q_d)
    states = ArmSim(model, Q0).run(
        controller_law(ImpedanceController(params), command, use_mass), 1.5
    )
    if axis < 3:
        progress = np.array([(s.p[axis] - p0[axis]) / size for s in states])
    else:
        progress = np.array([-quat_error(q0, s.q)[axis - 3] / size for s in states])
    assert np.all(np.isfinite(progress))
    rise = np.argmax(progress >= 0.9) * DT_S if np.any(progress >= 0.9) else math.inf
    return progress.max() - 1.0, rise, progress[-1]


@pytest.mark.parametrize("axis", range(6))
def test_default_damping_is_critical_no_overshoot(arm, axis):
    size = 0.05 if axis < 3 else 0.2
    overshoot, rise_s, final = step_overshoot(arm, axis, ImpedanceParams(), size)
    assert overshoot < 0.05
    assert rise_s < 0.6  # critically damped, not sluggish: omega = sqrt(K / Lambda_ii)
    assert final == pytest.approx(1.0, abs=0.01)


def test_light_damping_overshoots(arm):
    """The overshoot measure can fail: zeta = 0.2 overshoots (ideally by 53 %)."""
    overshoot, _, _ = step_overshoot(arm, 0, ImpedanceParams(damping_ratio=0.2), 0.05)
    assert 0.3 < overshoot < 0.7  # 0.53 for an ideal second-order system


def test_unit_mass_damping_rule_underdamps_translation(arm):
    """Franka example rule D = 2 sqrt(K) (no mass matrix): zeta = 1 / sqrt(Lambda_ii) < 1."""
    params = ImpedanceParams(stiffness=(150.0, 150.0, 150.0, 10.0, 10.0, 10.0))
    overshoot_unit, _, _ = step_overshoot(arm, 0, params, 0.05, use_mass=False)
    overshoot_lambda, _, _ = step_overshoot(arm, 0, params, 0.05, use_mass=True)
    assert overshoot_unit > 0.1
    assert overshoot_lambda < 0.05


def test_energy_decreases_along_trajectory(arm):
    """V = 1/2 x~^T K x~ + 1/2 v^T Lambda v is a Lyapunov function of the closed loop."""
    p0, q0 = start_pose(arm)
    p_d = p0 + np.array([-0.04, 0.05, -0.03])
    q_d = rotated(q0, [0.1, 0.2, -0.1])
    params = ImpedanceParams(nullspace_stiffness=0.0, nullspace_damping=1.0)
    K = np.array(params.stiffness)
    states = ArmSim(arm, Q0).run(
        controller_law(ImpedanceController(params), params.command(p_d, q_d)), 1.5
    )
    V = np.empty(len(states))
    for i, s in enumerate(states):
        x = np.concatenate([p_d - s.p, quat_error(q_d, s.q)])
        lam = task_inertia(s.J, s.M)
        V[i] = 0.5 * x @ (K * x) + 0.5 * s.twist @ lam @ s.twist
    dV = np.diff(V)
    assert V[-1] < 1e-4 * V[0]
    assert dV.max() < 1e-6 * V[0]  # no more than round-off and the neglected J_dot q_dot terms
    assert np.mean(dV <= 0) > 0.99


# --------------------------------------------------------------------------- null space


def random_states(model, n: int):
    rng = np.random.default_rng(0)
    lo = Q0 - 0.6
    hi = Q0 + 0.6
    return [state_at(model, rng.uniform(lo, hi), rng.normal(0, 0.3, 7)) for _ in range(n)]


def test_dynamically_consistent_projector_causes_no_ee_acceleration(arm):
    rng = np.random.default_rng(0)
    for s in random_states(arm, 10):
        tau0 = rng.normal(0.0, 5.0, 7)
        free = np.linalg.norm(s.J @ np.linalg.solve(s.M, tau0))
        exact = nullspace_projector(s.J, s.M, regularization=0.0)
        assert np.linalg.norm(s.J @ np.linalg.solve(s.M, exact @ tau0)) < 1e-9 * free
        regularized = nullspace_projector(s.J, s.M)
        assert np.linalg.norm(s.J @ np.linalg.solve(s.M, regularized @ tau0)) < 1e-2 * free


def test_projected_posture_torque_leaves_ee_acceleration_in_mujoco(arm):
    """MuJoCo's own forward dynamics: adding N^T tau_0 changes qacc but not J qacc."""
    rng = np.random.default_rng(1)
    d = mujoco.MjData(arm)
    for s in random_states(arm, 5):
        tau0 = rng.normal(0.0, 5.0, 7)
        d.qpos[:] = s.qpos
        d.qvel[:] = s.qvel
        accel = []
        for tau in (s.bias, s.bias + nullspace_projector(s.J, s.M, regularization=0.0) @ tau0):
            d.ctrl[:] = tau
            mujoco.mj_forward(arm, d)
            accel.append((d.qacc.copy(), s.J @ d.qacc))
        (qacc0, xacc0), (qacc1, xacc1) = accel
        assert np.linalg.norm(qacc1 - qacc0) > 1.0  # the posture torque does act
        assert np.linalg.norm(xacc1 - xacc0) < 1e-8 * np.linalg.norm(qacc1 - qacc0)


def test_static_projector_is_orthogonal_to_task_wrenches(arm):
    rng = np.random.default_rng(2)
    for s in random_states(arm, 5):
        N_T = nullspace_projector(s.J, None, regularization=0.0)
        tau0 = rng.normal(0.0, 5.0, 7)
        assert np.linalg.norm(s.J @ (N_T @ tau0)) < 1e-10 * np.linalg.norm(tau0)


@pytest.mark.parametrize("use_mass", [True, False])
def test_law_equals_textbook_formula(arm, use_mass):
    """The one-solve KKT projection and the dgesv path equal tau = J^T F + b + N^T tau_0."""
    rng = np.random.default_rng(3)
    s = random_states(arm, 1)[0]
    p_d = s.p + rng.normal(0, 0.05, 3)
    q_d = rotated(s.q, rng.normal(0, 0.2, 3))
    K = rng.uniform(100, 1000, 6)
    D = rng.uniform(5, 50, 6)
    twist_d = rng.normal(0, 0.1, 6)
    ff = rng.normal(0, 2, 6)
    q_null = s.qpos + rng.normal(0, 0.3, 7)
    M = s.M if use_mass else None
    tau = cartesian_impedance_torque(
        s.J, s.twist, s.p, s.q, p_d, q_d, twist_d, K, D, ff, s.bias,
        M=M, dq=s.qvel, q_joints=s.qpos, q_null=q_null, k_null=7.0, d_null=1.5,
    ).tau  # fmt: skip
    x = np.concatenate([p_d - s.p, quat_error(q_d, s.q)])
    F = K * x + D * (twist_d - s.twist) + ff
    tau0 = 7.0 * (q_null - s.qpos) - 1.5 * s.qvel
    expected = s.J.T @ F + s.bias + nullspace_projector(s.J, M) @ tau0
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)


def test_posture_task_moves_elbow_but_not_hand(arm):
    """A posture target along the self-motion direction is reached; the hand stays put."""
    s0 = state_at(arm, Q0)
    null_dir = np.linalg.svd(s0.J)[2][-1]  # unit joint motion with J dq = 0
    q_null = Q0 + 0.4 * null_dir
    params = ImpedanceParams(nullspace_stiffness=10.0, q_nullspace=tuple(q_null))
    command = params.command(s0.p, s0.q)
    states = ArmSim(arm, Q0).run(controller_law(ImpedanceController(params), command), 3.0)
    posture_err = [np.linalg.norm(s.qpos - q_null) for s in states]
    hand_err = [np.linalg.norm(s.p - s0.p) for s in states]
    assert posture_err[-1] < 0.2 * posture_err[0]
    assert max(hand_err) < 1e-3


# --------------------------------------------------------------------------- velocity tracking


def velocity_law(twist_d, alpha: float, weight_wrench, q_null=Q0):
    K_d = np.array(ImpedanceParams().velocity_gain)

    def law(s: ArmState) -> np.ndarray:
        return velocity_tracking_torque(
            s.J, s.twist, twist_d, K_d, alpha, weight_wrench, s.bias,
            M=s.M, dq=s.qvel, q_joints=s.qpos, q_null=q_null, k_null=10.0,  # d_null: critical
        ).tau  # fmt: skip

    return law


def test_velocity_tracking_follows_constant_twist(arm):
    twist_d = np.array([0.0, 0.1, 0.05, 0.0, 0.0, 0.0])
    states = ArmSim(arm, Q0).run(velocity_law(twist_d, 0.0, np.zeros(6)), 1.0)
    steady = np.array([s.twist for s in states[400:]])
    speed_err = np.linalg.norm(steady[:, :3] - twist_d[:3], axis=1) / np.linalg.norm(twist_d[:3])
    assert speed_err.max() < 0.05
    assert np.abs(steady[:, 3:]).max() < 0.02
    travelled = states[-1].p - states[0].p
    np.testing.assert_allclose(travelled, twist_d[:3] * 1.0, atol=0.01)


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_weight_feedforward_carries_the_payload(alpha):
    """Seed 000 V-B: with alpha g the arm holds an unmodelled payload; without it, it sinks
    at the known speed (1 - alpha) m g / K_d."""
    payload_kg = 0.5
    sim = ArmSim(build_arm(payload_kg), Q0, ctrl_model=build_arm())
    weight = weight_support_wrench(payload_kg)
    states = sim.run(velocity_law(np.zeros(6), alpha, weight), 0.6)
    K_dz = ImpedanceParams().velocity_gain[2]
    expected_vz = -(1.0 - alpha) * payload_kg * GRAVITY_MPS2 / K_dz
    vz = np.mean([s.twist[2] for s in states[300:]])
    sag = states[0].p[2] - states[-1].p[2]
    if alpha == 1.0:
        assert abs(sag) < 5e-4
        assert abs(vz) < 1e-3
    else:
        assert vz == pytest.approx(expected_vz, rel=0.05)
        assert sag > 0.8 * abs(expected_vz) * 0.6  # sinking nearly all of the 0.6 s


# --------------------------------------------------------------------------- task inertia


def test_task_inertia_maps_acceleration_to_wrench_in_mujoco(arm):
    """Lambda (J qacc) equals the wrench applied at rest (J_dot q_dot = 0), gravity compensated."""
    rng = np.random.default_rng(4)
    d = mujoco.MjData(arm)
    for s in random_states(arm, 3):
        d.qpos[:] = s.qpos
        d.qvel[:] = 0.0
        mujoco.mj_forward(arm, d)
        wrench = rng.normal(0.0, 3.0, 6)
        d.ctrl[:] = d.qfrc_bias + s.J.T @ wrench
        mujoco.mj_forward(arm, d)
        lam = task_inertia(s.J, s.M, regularization=0.0)
        np.testing.assert_allclose(lam @ (s.J @ d.qacc), wrench, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(lam, lam.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(lam) > 0)


def test_regularization_caps_apparent_mass_at_singularity(arm):
    s = state_at(arm, np.zeros(7))  # stretched straight up: singular
    assert np.linalg.svd(s.J, compute_uv=False)[-1] < 1e-9
    lam = task_inertia(s.J, s.M, regularization=1e-3)
    assert np.all(np.isfinite(lam))
    assert np.linalg.eigvalsh(lam).max() <= 1e3 * (1 + 1e-9)


# --------------------------------------------------------------------------- controller


def test_controller_matches_pure_law(arm):
    s = random_states(arm, 1)[0]
    rng = np.random.default_rng(5)
    params = ImpedanceParams(
        nullspace_stiffness=8.0, nullspace_damping=1.2, q_nullspace=tuple(Q0 + 0.1)
    )
    command = Command(
        p_world_target=s.p + rng.normal(0, 0.03, 3),
        q_world_target=rotated(s.q, rng.normal(0, 0.1, 3)),
        twist_target=rng.normal(0, 0.1, 6),
        stiffness=rng.uniform(100, 900, 6),
        damping=rng.uniform(10, 60, 6),
        wrench_ff=rng.normal(0, 2, 6),
    )
    tau = ImpedanceController(params).torque(
        s.J, s.twist, s.p, s.q, command, s.bias, s.M, s.qpos, s.qvel
    )
    expected = cartesian_impedance_torque(
        s.J, s.twist, s.p, s.q, command.p_world_target, command.q_world_target,
        command.twist_target, command.stiffness, command.damping, command.wrench_ff, s.bias,
        M=s.M, dq=s.qvel, q_joints=s.qpos, q_null=Q0 + 0.1, k_null=8.0, d_null=1.2,
        regularization=params.regularization,
    ).tau  # fmt: skip
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)


def test_default_damping_is_critical_from_task_inertia(arm):
    s = random_states(arm, 1)[0]
    params = ImpedanceParams(stiffness=(900.0, 0.0, 700.0, 80.0, 0.0, 50.0))
    ctrl = ImpedanceController(params)
    ctrl.torque(s.J, s.twist, s.p, s.q, params.command(s.p, s.q), s.bias, s.M)
    lam_ii = np.diag(task_inertia(s.J, s.M, regularization=params.regularization))
    expected = critical_damping(params.stiffness, lam_ii)
    expected[[1, 4]] = np.array(params.velocity_gain)[[1, 4]]  # K = 0 axes track velocity
    np.testing.assert_allclose(ctrl.damping_, expected, rtol=1e-9)
    np.testing.assert_allclose(ctrl.lambda_diag_, lam_ii, rtol=1e-9)
    ctrl.torque(s.J, s.twist, s.p, s.q, params.command(s.p, s.q), s.bias)  # no M: unit mass
    np.testing.assert_allclose(ctrl.damping_[[0, 2]], 2.0 * np.sqrt([900.0, 700.0]))


def test_zero_stiffness_command_is_velocity_tracking(arm):
    s = random_states(arm, 1)[0]
    weight = 0.7 * weight_support_wrench(0.556)  # alpha g of seed 000 V-B
    twist_d = np.array([0.05, 0.0, -0.02, 0.0, 0.1, 0.0])
    ctrl = ImpedanceController(ImpedanceParams())
    for damping, K_d in (
        (np.full(6, 40.0), np.full(6, 40.0)),
        (None, ImpedanceParams().velocity_gain),
    ):
        command = Command(
            p_world_target=np.full(3, np.nan),  # ignored in velocity mode
            q_world_target=np.array([1.0, 0, 0, 0]),
            twist_target=twist_d,
            damping=damping,
            wrench_ff=weight,
        )
        tau = ctrl.torque(s.J, s.twist, s.p, s.q, command, s.bias)
        assert ctrl.mode_ == "velocity"
        expected = velocity_tracking_torque(s.J, s.twist, twist_d, K_d, 1.0, weight, s.bias)
        np.testing.assert_allclose(tau, expected.tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ctrl.damping_, K_d)
        # ... which is the impedance law with zero stiffness and D = K_d
        law = cartesian_impedance_torque(
            s.J, s.twist, s.p, s.q, np.full(3, np.nan), np.full(4, np.nan), twist_d,
            np.zeros(6), K_d, weight, s.bias,
        )  # fmt: skip
        np.testing.assert_array_equal(law.tau, expected.tau)


def test_torque_and_rate_limits():
    rng = np.random.default_rng(6)
    J = rng.normal(size=(6, 3))
    params = ImpedanceParams(torque_limits=(5.0, 5.0, 5.0), max_torque_rate=1000.0)
    ctrl = ImpedanceController(params, dt_s=0.001)
    command = Command(
        p_world_target=np.zeros(3),
        q_world_target=np.array([1.0, 0, 0, 0]),
        stiffness=np.full(6, 1000.0),
        damping=np.zeros(6),
    )
    tau_prev = None
    for k in range(20):
        p = np.array([0.05, -0.02, 0.01]) * (-1) ** k  # a target that jumps every tick
        tau = ctrl.torque(J, np.zeros(6), p, np.array([1.0, 0, 0, 0]), command, np.zeros(3))
        assert np.all(np.abs(tau) <= 5.0 + 1e-12)
        if tau_prev is not None:
            assert np.all(np.abs(tau - tau_prev) <= 1.0 + 1e-12)  # 1000 N m/s * 1 ms
        tau_prev = tau
    unlimited = cartesian_impedance_torque(
        J, np.zeros(6), p, np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([1.0, 0, 0, 0]),
        np.zeros(6), command.stiffness, np.zeros(6), np.zeros(6), np.zeros(3),
    ).tau  # fmt: skip
    assert np.abs(unlimited).max() > 5.0  # the limits did bind
    ctrl.reset(tau_prev=np.zeros(3))  # the rate limit now starts from zero torque
    tau = ctrl.torque(J, np.zeros(6), p, np.array([1.0, 0, 0, 0]), command, np.zeros(3))
    assert np.abs(tau).max() == pytest.approx(1.0)


# --------------------------------------------------------------------------- small math


def test_weight_support_wrench_known_answers():
    np.testing.assert_allclose(weight_support_wrench(0.556), [0, 0, 0.556 * 9.81, 0, 0, 0])
    w = weight_support_wrench(1.0, r_world_ee_com=[0.1, 0.0, 0.0])
    np.testing.assert_allclose(w, [0, 0, 9.81, 0, -0.981, 0], atol=1e-12)


def test_critical_damping_known_answers():
    np.testing.assert_allclose(critical_damping([100.0, 0.0], [4.0, 1.0]), [40.0, 0.0])
    np.testing.assert_allclose(critical_damping([100.0], None, 0.5), [10.0])


def test_params_load_from_toml_style_dict():
    params = replace_from_dict(
        ImpedanceParams(), {"stiffness": [500, 500, 500, 30, 30, 30], "damping_ratio": 0.8}
    )
    assert params.stiffness == (500.0, 500.0, 500.0, 30.0, 30.0, 30.0)
    assert params.damping_ratio == 0.8
    with pytest.raises(ConfigError, match="stiffness"):
        replace_from_dict(ImpedanceParams(), {"stiffness": [500, 500]})


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"stiffness": (1.0, 1.0, 1.0, 1.0, 1.0, -1.0)}, "stiffness"),
        ({"stiffness": (1.0, 1.0, 1.0, 1.0, 1.0, math.nan)}, "stiffness"),
        ({"stiffness": (1.0, 1.0, 1.0)}, "stiffness"),
        ({"damping": (1.0,) * 5}, "damping"),
        ({"damping": (1.0, 1.0, 1.0, 1.0, 1.0, math.inf)}, "damping"),
        ({"damping_ratio": 0.0}, "damping_ratio"),
        ({"damping_ratio": math.nan}, "damping_ratio"),
        ({"velocity_gain": (-1.0,) * 6}, "velocity_gain"),
        ({"nullspace_stiffness": -1.0}, "nullspace_stiffness"),
        ({"nullspace_damping": math.nan}, "nullspace_damping"),
        ({"q_nullspace": (0.0, math.nan)}, "q_nullspace"),
        ({"torque_limits": (1.0, 0.0)}, "torque_limits"),
        ({"max_torque_rate": -5.0}, "max_torque_rate"),
        ({"regularization": -1e-3}, "regularization"),
        ({"q_nullspace": (0.0,) * 7, "torque_limits": (1.0,) * 6}, "same number of joints"),
    ],
)
def test_bad_params_raise_config_error(overrides, field):
    with pytest.raises(ConfigError, match=field):
        ImpedanceParams(**overrides)


def _args(**changes):
    rng = np.random.default_rng(7)
    args = {
        "J": rng.normal(size=(6, 7)),
        "twist": np.zeros(6),
        "p": np.zeros(3),
        "q": np.array([1.0, 0, 0, 0]),
        "p_d": np.zeros(3),
        "q_d": np.array([1.0, 0, 0, 0]),
        "twist_d": np.zeros(6),
        "K": np.full(6, 100.0),
        "D": np.full(6, 10.0),
        "wrench_ff": np.zeros(6),
        "bias": np.zeros(7),
    }
    args.update(changes)
    return args


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"J": np.zeros(6)}, "J expected shape"),
        ({"J": np.zeros((5, 7))}, "J expected shape"),
        ({"twist": np.zeros(5)}, "twist expected shape"),
        ({"twist": np.array([0, 0, math.nan, 0, 0, 0])}, "twist expected finite"),
        ({"K": np.array([1, 1, 1, 1, 1, math.inf])}, "K expected finite"),
        ({"bias": np.zeros(6)}, "bias expected shape"),
        ({"q": np.array([1.0, 0.1, 0, 0])}, "unit quaternion"),
        ({"q_d": np.array([math.nan, 0, 0, 0])}, "q_target"),
        ({"J": np.full((6, 7), math.nan)}, "J expected finite"),
    ],
)
def test_bad_inputs_raise_input_error(changes, match):
    with pytest.raises(InputError, match=match):
        cartesian_impedance_torque(**_args(**changes))


def test_posture_task_without_joint_state_raises():
    with pytest.raises(InputError, match="q_joints"):
        cartesian_impedance_torque(**_args(), k_null=10.0, q_null=np.zeros(7))
    with pytest.raises(InputError, match="dq"):
        cartesian_impedance_torque(**_args(), d_null=1.0)
    with pytest.raises(InputError, match="M expected shape"):
        cartesian_impedance_torque(**_args(), d_null=1.0, dq=np.zeros(7), M=np.eye(6))
    with pytest.raises(InputError, match="both q_joints and dq"):
        cartesian_impedance_torque(**_args(), d_null=1.0, dq=np.ones(7), M=np.eye(7))
    with pytest.raises(InputError, match="M expected finite"):
        cartesian_impedance_torque(
            **_args(), d_null=1.0, dq=np.ones(7), q_joints=np.zeros(7), M=np.full((7, 7), math.nan)
        )
    joints = {"q_joints": np.zeros(7), "dq": np.zeros(7)}
    for gains, match in (
        ({"k_null": -1.0}, "k_null"),
        ({"d_null": math.nan}, "d_null"),
        ({"damping_ratio": 0.0}, "damping_ratio"),
    ):
        with pytest.raises(InputError, match=match):
            cartesian_impedance_torque(**_args(), **joints, **gains)
    with pytest.raises(InputError, match="singular"):
        nullspace_projector(np.zeros((6, 7)), regularization=0.0)
    with pytest.raises(InputError, match="regularization"):
        task_inertia(np.ones((6, 7)), np.eye(7), regularization=-1.0)


@pytest.mark.parametrize("alpha", [-0.1, 1.5, math.nan])
def test_velocity_tracking_rejects_bad_load_share(alpha):
    with pytest.raises(InputError, match="alpha"):
        velocity_tracking_torque(
            np.ones((6, 7)), np.zeros(6), np.zeros(6), np.ones(6), alpha, np.zeros(6), np.zeros(7)
        )


def test_controller_rejects_bad_commands():
    ctrl = ImpedanceController(ImpedanceParams())
    J = np.random.default_rng(8).normal(size=(6, 7))
    good = dict(p_world_target=np.zeros(3), q_world_target=np.array([1.0, 0, 0, 0]))
    cases = [
        (Command(**{**good, "p_world_target": np.array([0, math.nan, 0])}, stiffness=np.ones(6)),
         "command.p_world_target"),
        (Command(**good, stiffness=-np.ones(6)), "command.stiffness expected >= 0"),
        (Command(**good, stiffness=np.ones(5)), "command.stiffness expected shape"),
        (Command(**good, stiffness=np.ones(6), damping=-np.ones(6)), "command.damping"),
        (Command(**good, wrench_ff=np.full(6, math.nan)), "command.wrench_ff"),
    ]  # fmt: skip
    for command, match in cases:
        with pytest.raises(InputError, match=match):
            ctrl.torque(J, np.zeros(6), np.zeros(3), np.array([1.0, 0, 0, 0]), command, np.zeros(7))
    with pytest.raises(InputError, match="q_nullspace"):
        ImpedanceController(ImpedanceParams(q_nullspace=(0.0,) * 6)).torque(
            J, np.zeros(6), np.zeros(3), np.array([1.0, 0, 0, 0]), Command(**good), np.zeros(7)
        )
    with pytest.raises(ConfigError, match="dt_s"):
        ImpedanceController(dt_s=0.0)


# --------------------------------------------------------------------------- the Panda


@pytest.mark.parametrize(
    ("frictionless", "pos_tol_m"),
    [(True, 0.002), (False, 0.005)],  # joint Coulomb friction leaves a small dead band
)
def test_panda_with_hand_converges_to_attractor(frictionless, pos_tol_m):
    panda = pytest.importorskip("handoverkit.sim.panda")
    arm_mod = pytest.importorskip("handoverkit.sim.arm")
    joints = panda.PandaJointParams.frictionless() if frictionless else panda.PandaJointParams()
    model, handles = panda.build_panda(joints=joints)
    data = mujoco.MjData(model)
    arm = arm_mod.Arm(model, data, handles)
    arm.set_q(np.array(handles.q_home))
    p0, q0 = arm.tcp_pose()
    p_d = p0 + np.array([0.06, -0.05, 0.04])
    q_d = rotated(q0, [0.15, -0.2, 0.17])
    params = ImpedanceParams(torque_limits=handles.torque_limits_Nm)
    ctrl = ImpedanceController(params)
    command = params.command(p_d, q_d)
    for _ in range(3000):
        mujoco.mj_step1(model, data)
        p, q = arm.tcp_pose()
        tau = ctrl.torque(
            arm.jacobian(), arm.tcp_twist(), p, q, command, arm.bias(), arm.mass_matrix(),
            arm.q(), arm.dq(),
        )  # fmt: skip
        arm.set_torque(tau)
        mujoco.mj_step2(model, data)
    p, q = arm.tcp_pose()
    assert np.linalg.norm(p - p_d) < pos_tol_m
    assert np.linalg.norm(quat_error(q_d, q)) < 0.01


# --------------------------------------------------------------------------- compiled path


def _random_command(rng: np.random.Generator, s: ArmState, stiffness, damping) -> Command:
    return Command(
        p_world_target=s.p + rng.normal(0, 0.03, 3),
        q_world_target=rotated(s.q, rng.normal(0, 0.2, 3)),
        twist_target=rng.normal(0, 0.1, 6),
        stiffness=np.array(stiffness, dtype=float),
        damping=None if damping is None else np.array(damping, dtype=float),
        wrench_ff=rng.normal(0, 2, 6),
    )


def _run_both(params, states, commands, *, use_mass=True, posture=True, reset=None):
    """Each tick through the kernel and through the numpy reference: torques and attributes."""
    fast = ImpedanceController(params, compiled=True)
    slow = ImpedanceController(params, compiled=False)
    if reset is not None:
        fast.reset(**reset)
        slow.reset(**reset)
    out = []
    for s, command in zip(states, commands, strict=True):
        args = (s.J, s.twist, s.p, s.q, command, s.bias, s.M if use_mass else None)
        joints = (s.qpos, s.qvel) if posture else (None, None)
        tau_f = fast.torque(*args, *joints)
        tau_s = slow.torque(*args, *joints)
        out.append((tau_f, tau_s))
        np.testing.assert_allclose(tau_f, tau_s, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(fast.damping_, slow.damping_, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(
            fast.lambda_diag_, slow.lambda_diag_, rtol=1e-10, atol=1e-14, equal_nan=True
        )
        assert fast.mode_ == slow.mode_
    return fast, slow, out


STIFF = (900.0, 700.0, 800.0, 60.0, 40.0, 50.0)


@pytest.mark.parametrize("use_mass", [True, False])
@pytest.mark.parametrize("posture", [True, False])
@pytest.mark.parametrize(
    ("stiffness", "damping"),
    [
        (STIFF, None),  # critical damping from Lambda (or unit mass)
        (STIFF, (40.0, 50.0, 60.0, 2.0, 3.0, 4.0)),  # the command's damping
        ((900.0, 0.0, 700.0, 80.0, 0.0, 50.0), None),  # K = 0 axes track velocity
        ((0.0,) * 6, None),  # velocity mode, params.velocity_gain
        ((0.0,) * 6, (30.0,) * 6),  # velocity mode, explicit K_d
    ],
)
def test_compiled_controller_equals_reference(arm, use_mass, posture, stiffness, damping):
    states = random_states(arm, 6)
    rng = np.random.default_rng(9)
    commands = [_random_command(rng, s, stiffness, damping) for s in states]
    params = ImpedanceParams(nullspace_stiffness=8.0)  # posture target: the first tick's q
    fast, _, _ = _run_both(params, states, commands, use_mass=use_mass, posture=posture)
    assert fast.mode_ == ("impedance" if any(stiffness) else "velocity")
    if posture:
        np.testing.assert_array_equal(fast.q_null_, states[0].qpos)
    else:
        assert fast.q_null_ is None


def test_compiled_controller_limits_equal_reference(arm):
    """Torque clip and rate limit over ticks, from a reset torque, with a set posture target."""
    states = random_states(arm, 8)
    rng = np.random.default_rng(10)
    commands = [_random_command(rng, s, STIFF, None) for s in states]
    params = ImpedanceParams(
        torque_limits=(30.0, 30.0, 20.0, 20.0, 10.0, 10.0, 5.0),
        max_torque_rate=20000.0,
        nullspace_damping=1.5,
        q_nullspace=tuple(Q0 + 0.1),
    )
    _, _, out = _run_both(params, states, commands, reset={"tau_prev": np.zeros(7)})
    taus = np.array([t for t, _ in out])
    assert np.abs(taus).max() == pytest.approx(30.0)  # the clip binds
    steps = np.abs(np.diff(np.vstack([np.zeros(7), taus]), axis=0))
    assert steps.max() == pytest.approx(20.0)  # the rate limit binds: 20000 N m/s * 1 ms
    # the same after a reset() in the middle of a run, and with no limits at all
    fast, slow, _ = _run_both(ImpedanceParams(), states[:3], commands[:3])
    for ctrl in (fast, slow):
        ctrl.reset(q_joints=Q0 - 0.1, tau_prev=np.ones(7))
    for s, command in zip(states[3:], commands[3:], strict=True):
        args = (s.J, s.twist, s.p, s.q, command, s.bias, s.M, s.qpos, s.qvel)
        np.testing.assert_allclose(fast.torque(*args), slow.torque(*args), rtol=1e-10, atol=1e-12)


def test_compiled_controller_takes_any_float_input_like_the_reference(arm):
    """Packed state buffers, read-only and strided arrays, lists: same torques on both paths."""
    s = random_states(arm, 1)[0]
    rng = np.random.default_rng(11)
    command = _random_command(rng, s, STIFF, None)
    slow = ImpedanceController(compiled=False)
    expected = slow.torque(s.J, s.twist, s.p, s.q, command, s.bias, s.M, s.qpos, s.qvel)
    # one buffer holding the whole state (as Arm.read_state hands it over)
    parts = (s.J, s.twist, s.p, s.q, s.bias, s.M, s.qpos, s.qvel)
    buf = np.concatenate([a.ravel() for a in parts])
    views, o = [], 0
    for a in parts:
        views.append(buf[o : o + a.size].reshape(a.shape))
        o += a.size
    J, tw, p, q, bias, M, qj, dq = views
    fast = ImpedanceController(compiled=True)
    tau = fast.torque(J, tw, p, q, command, bias, M, qj, dq)
    np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-12)
    for transform in (
        lambda a: _read_only(a),
        lambda a: np.repeat(a, 2, axis=-1)[..., ::2],  # strided views
        lambda a: a.tolist(),  # lists: the reference takes this tick
    ):
        fast = ImpedanceController(compiled=True)
        other = Command(
            p_world_target=transform(command.p_world_target),
            q_world_target=transform(command.q_world_target),
            twist_target=transform(command.twist_target),
            stiffness=transform(command.stiffness),
            wrench_ff=transform(command.wrench_ff),
        )
        tau = fast.torque(
            *(transform(a) for a in (s.J, s.twist, s.p, s.q)), other,
            *(transform(a) for a in (s.bias, s.M, s.qpos, s.qvel)),
        )  # fmt: skip
        np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-12)


def _read_only(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.flags.writeable = False
    return a


def test_compiled_controller_raises_the_reference_errors():
    """Bad inputs give the same InputError, word for word, on both paths, and the same state."""
    J = np.random.default_rng(8).normal(size=(6, 7))
    unit = np.array([1.0, 0, 0, 0])
    good = dict(p_world_target=np.zeros(3), q_world_target=unit, stiffness=np.ones(6))
    state = {"J": J, "twist": np.zeros(6), "p": np.zeros(3), "q": unit, "bias": np.zeros(7)}
    posture = {"q_joints": np.zeros(7), "dq": np.ones(7)}
    cases = [  # (changes to the state, changes to the command)
        ({}, {"p_world_target": np.array([0, math.nan, 0])}),
        ({}, {"stiffness": -np.ones(6)}),
        ({}, {"stiffness": np.ones(5)}),
        ({}, {"damping": -np.ones(6)}),
        ({}, {"wrench_ff": np.full(6, math.nan)}),
        ({}, {"q_world_target": np.array([0.5, 0, 0, 0])}),
        ({"q": np.array([1.0, 0.1, 0, 0])}, {}),
        ({"twist": np.zeros(5)}, {}),
        ({"J": np.full((6, 7), math.nan)}, {}),
        ({"M": np.full((7, 7), math.nan), **posture}, {}),
        ({"M": np.eye(6)}, {}),
        ({**posture, "dq": np.array([0, 0, math.inf, 0, 0, 0, 0])}, {}),
    ]
    for state_changes, command_changes in cases:
        args = {**state, **state_changes}
        command = Command(**{**good, **command_changes})
        messages, q_nulls = [], []
        for compiled in (True, False):
            ctrl = ImpedanceController(ImpedanceParams(), compiled=compiled)
            with pytest.raises(InputError) as info:
                ctrl.torque(command=command, **args)
            messages.append(str(info.value))
            q_nulls.append(ctrl.q_null_)
        assert messages[0] == messages[1]
        assert (q_nulls[0] is None) == (q_nulls[1] is None)
        if q_nulls[0] is not None:
            np.testing.assert_array_equal(q_nulls[0], q_nulls[1])


def test_compiled_controller_switches_paths_without_losing_state(arm):
    """A tick the reference takes (a list input) between kernel ticks: same state as all-numpy."""
    states = random_states(arm, 6)
    rng = np.random.default_rng(12)
    commands = [_random_command(rng, s, STIFF, None) for s in states]
    params = ImpedanceParams(max_torque_rate=3000.0)
    fast = ImpedanceController(params, compiled=True)
    slow = ImpedanceController(params, compiled=False)
    for k, (s, command) in enumerate(zip(states, commands, strict=True)):
        twist = s.twist.tolist() if k in (0, 3) else s.twist  # ticks 0 and 3: the reference
        args = (s.J, twist, s.p, s.q, command, s.bias, s.M, s.qpos, s.qvel)
        np.testing.assert_allclose(fast.torque(*args), slow.torque(*args), rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(fast.q_null_, states[0].qpos)


# --------------------------------------------------------------------------- kernel vs reference


def _random_tick(rng: np.random.Generator, n: int) -> dict:
    """Inputs of one tick of the law: every optional part drawn present or absent."""
    J = rng.normal(0.0, 0.5, (6, n))
    A = rng.normal(0.0, 0.3, (n, n))
    q = rng.normal(size=4)
    q_d = rng.normal(size=4)
    K = rng.uniform(0.0, 1000.0, 6) * (rng.random(6) < 0.8)
    if rng.random() < 0.2:
        K[:] = 0.0  # velocity tracking
    posture = rng.random() < 0.7
    return {
        "J": J, "twist": rng.normal(0.0, 0.2, 6), "p": rng.normal(0.0, 0.5, 3),
        "q": q / np.linalg.norm(q), "p_d": rng.normal(0.0, 0.5, 3),
        "q_d": q_d / np.linalg.norm(q_d), "twist_d": rng.normal(0.0, 0.2, 6), "K": K,
        "D": rng.uniform(0.0, 60.0, 6) if rng.random() < 0.4 else None,
        "wrench_ff": rng.normal(0.0, 3.0, 6), "bias": rng.normal(0.0, 5.0, n),
        "M": A @ A.T + np.diag(rng.uniform(0.1, 2.0, n)) if rng.random() < 0.7 else None,
        "q_joints": rng.normal(0.0, 1.0, n) if posture else None,
        "dq": rng.normal(0.0, 0.5, n) if posture else None,
        "q_null": rng.normal(0.0, 1.0, n) if posture and rng.random() < 0.6 else None,
        "k_null": float(rng.uniform(0.0, 20.0)) if posture else 0.0,
        "d_null": float(rng.uniform(0.0, 3.0)) if posture and rng.random() < 0.4 else None,
        "damping_ratio": float(rng.uniform(0.3, 1.5)),
        "velocity_gain": rng.uniform(1.0, 100.0, 6),
        "regularization": float(rng.choice([1e-4, 1e-3, 1e-2])),
        "torque_limits": rng.uniform(1.0, 30.0, n) if rng.random() < 0.5 else None,
        "tau_prev": rng.normal(0.0, 10.0, n) if rng.random() < 0.5 else None,
        "max_torque_step": float(rng.uniform(0.1, 5.0)) if rng.random() < 0.5 else None,
    }  # fmt: skip


def _kernel_tick(x: dict) -> tuple[int, np.ndarray, dict]:
    """``x`` packed as ``_impedance_kernel.LAYOUT`` says, through the kernel."""
    n = x["J"].shape[1]
    lay = _kernel.LAYOUT
    at = lay.offsets(n=n)
    state = np.zeros(lay.size("state", n=n))
    params = np.zeros(lay.size("params", n=n))
    for name, value in lay.views("state", state, at, n=n).items():
        if x[name] is None:
            at[lay.index(name)] = -1  # absent
        else:
            value[...] = x[name]
    v = lay.views("params", params, at, n=n)
    v["zeta"][...] = x["damping_ratio"]
    v["eps"][...] = x["regularization"]
    v["k_null"][...] = x["k_null"]
    v["d_null"][...] = -1.0 if x["d_null"] is None else x["d_null"]
    v["dtau"][...] = -1.0 if x["max_torque_step"] is None else x["max_torque_step"]
    v["kv"][:] = x["velocity_gain"]
    for flag, name, source in (
        ("has_q_null", "q_null", "q_null"), ("has_prev", "tau_prev", "tau_prev")
    ):  # fmt: skip
        if x[source] is not None:
            v[name][:] = x[source]
            v[flag][...] = 1.0
    if x["torque_limits"] is None:
        at[lay.index("tau_lim")] = -1
    else:
        v["tau_lim"][:] = x["torque_limits"]
    D = np.zeros(0) if x["D"] is None else x["D"]
    command = (x["K"], D, x["wrench_ff"], x["twist_d"], x["p_d"], x["q_d"])
    tau = np.empty(n)
    status = _kernel.impedance_tick(state, params, at, command, tau)
    return status, tau, v


def test_kernel_equals_the_reference_law_on_random_inputs():
    """The compiled twin against cartesian_impedance_torque: 400 seeded ticks, every option."""
    rng = np.random.default_rng(20)
    seen = set()
    for k in range(400):
        x = _random_tick(rng, n=(7, 6, 9, 7)[k % 4])
        ref = cartesian_impedance_torque(**x)
        status, tau, v = _kernel_tick(x)
        assert status == (_kernel.IMPEDANCE if x["K"].any() else _kernel.VELOCITY)
        np.testing.assert_allclose(tau, ref.tau, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(v["D"], ref.damping, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(v["lam"], ref.lambda_diag, rtol=1e-10, equal_nan=True)
        # what the controller keeps: the posture target (its first tick) and the torque
        if x["q_joints"] is not None:
            want = x["q_joints"] if x["q_null"] is None else x["q_null"]
            np.testing.assert_array_equal(v["q_null"], want)
        if x["max_torque_step"] is not None:
            np.testing.assert_array_equal(v["tau_prev"], tau)
        seen.add((x["M"] is None, x["q_joints"] is None, x["D"] is None, bool(x["K"].any())))
        seen.add(("limits", x["torque_limits"] is None, x["tau_prev"] is None))
    assert len(seen) == 16 + 4  # every combination of the options came up


@pytest.mark.parametrize(
    ("change", "value"),
    [
        ("K", -np.ones(6)),
        ("D", -np.ones(6)),
        ("q", np.array([1.0, 0.1, 0.0, 0.0])),  # not unit
        ("q_d", np.full(4, np.nan)),
        ("twist", np.full(6, np.inf)),
        ("M", -np.eye(7)),  # not positive definite
    ],
)
def test_kernel_falls_back_where_the_reference_raises(change, value):
    x = _random_tick(np.random.default_rng(21), n=7)
    x["K"] = np.full(6, 100.0)
    x["q_joints"], x["dq"], x["max_torque_step"] = np.zeros(7), np.zeros(7), 1.0
    x[change] = value
    status, _, v = _kernel_tick(x)
    assert status == _kernel.FALLBACK
    assert v["has_q_null"] == 0.0 or x["q_null"] is not None  # nothing stored
    with pytest.raises(InputError):
        cartesian_impedance_torque(**x)


def test_controller_takes_the_arm_state_buffer_without_a_copy():
    """ArmState's arrays are views of one buffer: the kernel reads that buffer itself."""
    arm_mod = pytest.importorskip("handoverkit.sim.arm")
    panda = pytest.importorskip("handoverkit.sim.panda")
    model, handles = panda.build_panda()
    data = mujoco.MjData(model)
    arm = arm_mod.Arm(model, data, handles)
    arm.set_q(np.array(handles.q_home))
    params = ImpedanceParams(torque_limits=handles.torque_limits_Nm, max_torque_rate=5000.0)
    fast = ImpedanceController(params, compiled=True)
    slow = ImpedanceController(params, compiled=False)
    p0, q0 = arm.tcp_pose()
    command = params.command(p0 + np.array([0.05, 0.0, -0.03]), rotated(q0, [0.0, 0.2, 0.0]))
    for _ in range(200):
        mujoco.mj_step1(model, data)
        s = arm.read_state()
        args = (s.J, s.twist_tcp, s.p_world_tcp, s.q_world_tcp, command, s.bias, s.M, s.q, s.dq)
        tau = fast.torque(*args)
        np.testing.assert_allclose(tau, slow.torque(*args), rtol=1e-10, atol=1e-10)
        arm.set_torque(tau)
        mujoco.mj_step2(model, data)
    packer = fast._packer
    assert not packer._copy and packer._vector.base is arm._state_buf  # no copy
    assert fast.mode_ == slow.mode_ == "impedance"
