"""The contact bookkeeping against MuJoCo's own contact forces and Newton's laws."""

import mujoco
import numpy as np
import pytest

from handoverkit.sim.contacts import ContactMonitor, PartyGeoms, subtree_geoms


def _scene(cone: int):
    """A 1 kg box squeezed between two 'pads' of a hovering 'hand', over a floor."""
    s = mujoco.MjSpec()
    s.option.cone = cone
    s.option.impratio = 10 if cone == mujoco.mjtCone.mjCONE_ELLIPTIC else 1
    s.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    hand = s.worldbody.add_body(name="hand", pos=[0, 0, 0.5])
    for side, y in (("left", 0.06), ("right", -0.06)):
        j = hand.add_body(name=side, pos=[0, y, 0])
        j.add_joint(
            name=f"{side}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, -np.sign(y), 0]
        )
        j.add_geom(
            name=f"pad_{side}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.02, 0.01, 0.02],
            friction=[1.0, 0.005, 0.0001],
            condim=4,
            mass=0.05,
        )
        s.add_actuator(name=f"m_{side}", target=f"{side}_slide", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    box = s.worldbody.add_body(name="box", pos=[0, 0, 0.5])
    box.add_freejoint()
    box.add_geom(
        name="box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.03, 0.05, 0.03],
        mass=1.0,
        friction=[1.0, 0.005, 0.0001],
        condim=4,
    )
    m = s.compile()
    d = mujoco.MjData(m)
    d.ctrl[:] = 20.0  # squeeze
    return m, d


@pytest.mark.parametrize("cone", [mujoco.mjtCone.mjCONE_ELLIPTIC, mujoco.mjtCone.mjCONE_PYRAMIDAL])
def test_held_box_wrench_balances_its_weight(cone):
    m, d = _scene(cone)
    for _ in range(500):
        mujoco.mj_step(m, d)
    hand = m.body("hand").id
    pads = (m.geom("pad_left").id, m.geom("pad_right").id)
    mon = ContactMonitor(m, m.body("box").id, [PartyGeoms("hand", subtree_geoms(m, hand), pads)])
    st = mon.update(d)
    w = st.wrench_on_object["hand"]
    assert st.touching["hand"] and not st.object_on_environment and not st.parties_collide
    # At rest the hand carries the weight and no torque about the CoM.
    assert np.allclose(w[:3], [0, 0, 9.81], atol=0.05)
    assert np.allclose(w[3:], 0.0, atol=2e-3)
    # Each pad presses with the squeeze force; friction carries half the weight each.
    assert np.allclose(st.pad_normal_N["hand"], 20.0, rtol=0.02)
    assert np.allclose(st.pad_tangential_N["hand"], 9.81 / 2, rtol=0.02)


def test_matches_mj_contact_force_and_flags_the_floor():
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    d.ctrl[:] = -5.0  # open: the box falls onto the floor
    for _ in range(800):
        mujoco.mj_step(m, d)
    hand = m.body("hand").id
    mon = ContactMonitor(m, m.body("box").id, [PartyGeoms("hand", subtree_geoms(m, hand), ())])
    st = mon.update(d)
    assert st.object_on_environment and not st.touching["hand"]
    # Reference: the floor's force on the box from mj_contactForce.
    f = np.zeros(6)
    total = np.zeros(3)
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, f)
        total += d.contact.frame[i].reshape(3, 3).T @ f[:3]
    assert np.allclose(total, [0, 0, 9.81], atol=0.05)
