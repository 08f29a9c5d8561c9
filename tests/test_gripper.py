"""Force-controlled gripper: finite speed, squeeze force, friction hold (issue 3 §1)."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from handoverkit.control.gripper import GripperController
from handoverkit.errors import ConfigError, InputError
from handoverkit.hands import HandParams
from handoverkit.sim.arm import Arm
from handoverkit.sim.panda import PANDA_Q_HOME, add_panda, apply_physics_options

DT = 0.001


def _world(hand: HandParams, box_mass_kg: float | None = None, box_half=(0.03, 0.025, 0.03)):
    """Panda + hand; optionally a free box, weightless (gravcomp) until a test turns gravity on."""
    spec = mujoco.MjSpec()
    apply_physics_options(spec)
    handles = add_panda(spec, hand=hand)
    if box_mass_kg is not None:
        box = spec.worldbody.add_body(name="box")
        box.add_freejoint()
        box.gravcomp = 1.0
        box.add_geom(
            name="box",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(box_half),
            mass=box_mass_kg,
            friction=[1.0, 0.005, 0.0001],
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    return model, data, arm


class _Rig:
    """Arm held still by joint PD + gravity compensation; the gripper law drives the fingers."""

    def __init__(
        self, hand: HandParams, box_mass_kg: float | None = None, width0: float | None = None
    ):
        self.model, self.data, self.arm = _world(hand, box_mass_kg)
        self.hand = hand
        self.grip = GripperController(hand)
        self.arm.set_q(
            np.array(PANDA_Q_HOME), width_m=hand.max_width_m if width0 is None else width0
        )
        self.q0 = self.arm.q()
        self.box_q = None
        if box_mass_kg is not None:
            p, q = self.arm.tcp_pose()
            self.box_q = int(self.model.jnt_qposadr[self.model.body("box").jntadr[0]])
            self.data.qpos[self.box_q : self.box_q + 3] = p
            self.data.qpos[self.box_q + 3 : self.box_q + 7] = q
            mujoco.mj_forward(self.model, self.data)
        self.pad_ids = [self.model.geom(n).id for n in self.arm.handles.pad_geom_names]
        self._f6 = np.zeros(6)

    def step(self, grip_force_N: float) -> None:
        m, d, arm = self.model, self.data, self.arm
        mujoco.mj_step1(m, d)
        arm.set_torque(arm.bias() + 400.0 * (self.q0 - arm.q()) - 40.0 * arm.dq())
        arm.set_finger_forces(
            self.grip.step(arm.width(), arm.finger_q(), arm.finger_dq(), grip_force_N)
        )
        mujoco.mj_step2(m, d)

    def gravity_on(self) -> None:
        self.model.body_gravcomp[self.model.body("box").id] = 0.0

    def box_in_tcp(self) -> np.ndarray:
        p, _ = self.arm.tcp_pose()
        R = self.data.site_xmat[self.model.site(self.arm.handles.tcp_site).id].reshape(3, 3)
        return R.T @ (self.data.qpos[self.box_q : self.box_q + 3] - p)

    def pad_normal_forces(self) -> np.ndarray:
        """Sum of contact normal forces on each pad, N."""
        out = np.zeros(2)
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            for k, pid in enumerate(self.pad_ids):
                if pid in (c.geom1, c.geom2):
                    mujoco.mj_contactForce(self.model, self.data, i, self._f6)
                    out[k] += self._f6[0]
        return out


@pytest.mark.parametrize("hand", [HandParams(), HandParams.wsg50()], ids=["franka", "wsg50"])
def test_closes_and_opens_at_no_more_than_the_speed_limit(hand):
    rig = _Rig(hand)
    widths = [rig.arm.width()]
    for _ in range(int(1.5 * hand.max_width_m / hand.max_speed_mps / DT)):
        rig.step(20.0)
        widths.append(rig.arm.width())
    rate = np.diff(widths) / DT
    assert rate.min() >= -hand.max_speed_mps * (1 + 1e-6)  # never faster than the limit
    assert rate.min() <= -0.98 * hand.max_speed_mps  # but it does reach it
    assert widths[-1] < 1e-3  # closed on nothing
    # a full stroke takes at least stroke / speed: finite closing time
    t_close = np.argmax(np.asarray(widths) < 0.01 * hand.max_width_m) * DT
    assert t_close >= 0.99 * hand.max_width_m / hand.max_speed_mps
    assert t_close <= 1.2 * hand.max_width_m / hand.max_speed_mps

    widths = [rig.arm.width()]
    for _ in range(int(1.5 * hand.max_width_m / hand.max_speed_mps / DT)):
        rig.step(0.0)
        widths.append(rig.arm.width())
    rate = np.diff(widths) / DT
    assert rate.max() <= hand.max_speed_mps * (1 + 1e-6)
    assert rate.max() >= 0.98 * hand.max_speed_mps
    assert widths[-1] == pytest.approx(hand.max_width_m, abs=2e-4)
    t_open = np.argmax(np.asarray(widths) > 0.99 * hand.max_width_m) * DT
    assert t_open >= 0.97 * hand.max_width_m / hand.max_speed_mps


@pytest.mark.parametrize("force_N", [20.0, 50.0])
def test_reaches_the_commanded_squeeze_force_on_a_held_box(force_N):
    rig = _Rig(HandParams(), box_mass_kg=0.5, width0=0.06)
    for _ in range(400):
        rig.step(force_N)
    rig.gravity_on()
    for _ in range(300):
        rig.step(force_N)
    fn = rig.pad_normal_forces()
    np.testing.assert_allclose(fn, force_N, rtol=0.05)
    # the box is centred: equal and opposite pad forces, no sideways push
    assert abs(fn[0] - fn[1]) < 0.01 * force_N
    assert rig.arm.width() == pytest.approx(0.05, abs=1e-3)  # pads on the 50 mm box


@pytest.mark.parametrize("condim", [4, 6])
def test_box_held_with_20N_does_not_slip(condim):
    """0.5 kg, 20 N, pad friction 1.0: < 1 mm slip in the hand over 1 s, hand held still."""
    hand = dataclasses.replace(HandParams(), pad_condim=condim)
    rig = _Rig(hand, box_mass_kg=0.5, width0=0.06)
    for _ in range(400):
        rig.step(20.0)
    rig.gravity_on()
    for _ in range(100):
        rig.step(20.0)
    p0 = rig.box_in_tcp()
    for _ in range(1000):
        rig.step(20.0)
    assert np.linalg.norm(rig.box_in_tcp() - p0) < 1e-3


def test_box_held_too_lightly_slips():
    """Negative control: 2 N per pad (friction limit 4 N) cannot carry 4.9 N."""
    rig = _Rig(HandParams(), box_mass_kg=0.5, width0=0.06)
    for _ in range(400):
        rig.step(2.0)
    rig.gravity_on()
    p0 = rig.box_in_tcp()
    for _ in range(300):
        rig.step(2.0)
    assert np.linalg.norm(rig.box_in_tcp() - p0) > 0.01


def test_law_known_answers():
    hand = HandParams()
    g = GripperController(hand)
    v = hand.finger_speed_mps
    q = np.array([0.02, 0.02])
    # both fingers blocked: both push with the commanded force (ctrl < 0 closes)
    np.testing.assert_allclose(g.step(0.04, q, np.zeros(2), 30.0), [-30.0, -30.0])
    # both at the speed limit: no force needed
    np.testing.assert_allclose(g.step(0.04, q, np.array([-v, -v]), 30.0), [0.0, 0.0], atol=1e-12)
    # halfway to the limit: half the force (current-limited drive line)
    np.testing.assert_allclose(g.step(0.04, q, np.array([-v / 2, -v / 2]), 30.0), [-15.0, -15.0])
    # one finger blocked, the other travelling: the blocked one only touches lightly
    ctrl = g.step(0.04, q, np.array([0.0, -v]), 30.0)
    assert ctrl[0] == pytest.approx(-g.touch_force_N)
    assert ctrl[1] == pytest.approx(0.0, abs=1e-12)
    # pushed open by the object: force stays at the command (force control)
    np.testing.assert_allclose(g.step(0.04, q, np.array([0.01, 0.01]), 30.0), [-30.0, -30.0])
    # commands above the hand's maximum saturate
    np.testing.assert_allclose(g.step(0.04, q, np.zeros(2), 500.0), [-70.0, -70.0])
    # opening from rest: full opening force; fully open at rest: none
    np.testing.assert_allclose(g.step(0.04, q, np.zeros(2), 0.0), [70.0, 70.0])
    np.testing.assert_allclose(g.step(0.08, np.array([0.04, 0.04]), np.zeros(2), 0.0), [0.0, 0.0])


def test_law_is_continuous_in_the_finger_speeds():
    g = GripperController(HandParams())
    q = np.array([0.02, 0.02])
    speeds = np.linspace(-0.1, 0.1, 2001)
    out = np.array([g.step(0.04, q, np.array([s, -0.03]), 25.0) for s in speeds])
    step = np.abs(np.diff(out, axis=0)).max()
    assert step < 25.0 / HandParams().finger_speed_mps * (speeds[1] - speeds[0]) * 1.001


def test_bad_inputs_and_parameters():
    g = GripperController(HandParams())
    q = np.array([0.02, 0.02])
    with pytest.raises(InputError, match=">= 0"):
        g.step(0.04, q, np.zeros(2), -1.0)
    with pytest.raises(InputError, match=">= 0"):
        g.step(0.04, q, np.zeros(2), float("nan"))
    with pytest.raises(InputError, match="finite"):
        g.step(0.04, q, np.array([np.nan, 0.0]), 10.0)
    # a finger drive too light for a stable 1 kHz speed loop is refused
    with pytest.raises(ConfigError, match="finger_armature_kg"):
        GripperController(dataclasses.replace(HandParams(), finger_armature_kg=0.1))
    with pytest.raises(ConfigError, match="dt_s"):
        GripperController(HandParams(), dt_s=0.0)


def _law_as_written(g: GripperController, w: float, qd: np.ndarray, F: float) -> list[float]:
    """The module docstring's law with min/max, as a reference for the written-out clips."""
    f_max, v = g.hand.max_grip_force_N, g.hand.finger_speed_mps
    if F > 0.0:
        F = min(F, f_max)
        gl, gr = (min(max(F / v * (v + s), -f_max), F) for s in qd)
        return [-min(gl, gr + g.touch_force_N), -min(gr, gl + g.touch_force_N)]
    v_open = v * min(1.0, max(0.0, g.hand.max_width_m - w) / (2.0 * 0.002))
    return [min(max(f_max / v * (v_open - s), -f_max), f_max) for s in qd]


@pytest.mark.parametrize("hand", [HandParams.franka(), HandParams.wsg50()])
def test_law_equals_its_written_form_bit_for_bit(hand):
    """Random states across every branch and clip: the per-tick code is the documented law."""
    g = GripperController(hand)
    rng = np.random.default_rng(0)
    v = hand.finger_speed_mps
    for _ in range(3000):
        w = rng.uniform(-0.01, hand.max_width_m + 0.01)
        qd = rng.uniform(-3 * v, 3 * v, 2)
        F = float(rng.choice([0.0, rng.uniform(0, 1.5 * hand.max_grip_force_N)]))
        got = g.step(w, np.array([w / 2, w / 2]), qd, F)
        assert got.tolist() == _law_as_written(g, w, qd, F)
