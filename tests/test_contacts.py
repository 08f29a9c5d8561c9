"""The contact bookkeeping against MuJoCo's own contact forces and Newton's laws.

The compiled kernel is checked against the reference loop (``compiled=False``)
for exact equality: a trial is chaotic, so a last-bit difference in a pad
force would change its outcome.
"""

import math

import mujoco
import numpy as np
import pytest

from handoverkit import jit
from handoverkit.errors import ConfigError
from handoverkit.party import Command
from handoverkit.runner import build_world
from handoverkit.scenario import ScenarioConfig
from handoverkit.sim import contacts
from handoverkit.sim.contacts import ContactMonitor, ContactState, PartyGeoms, subtree_geoms

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)


def _scene(cone: int, condim: int = 4):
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
            condim=condim,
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
        condim=condim,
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
    # In the world the pads' squeezes cancel and together they hold the box up: only the
    # pads touch it, so their forces sum to the hand's force on it.
    f = st.pad_force_world_N["hand"]
    assert f.shape == (2, 3)
    np.testing.assert_allclose(f.sum(axis=0), w[:3], atol=1e-9)
    assert np.allclose(f[:, 2], 9.81 / 2, rtol=0.02)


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


# -- the compiled kernel against the reference ------------------------------


def _assert_same(got: ContactState, ref: ContactState) -> None:
    """Bitwise equal fields, same keys, same types."""
    assert got.touching == ref.touching
    assert all(type(v) is bool for v in got.touching.values())
    assert type(got.object_on_environment) is bool and type(got.parties_collide) is bool
    assert got.object_on_environment == ref.object_on_environment
    assert got.parties_collide == ref.parties_collide
    names = ("wrench_on_object", "pad_normal_N", "pad_tangential_N", "pad_wrench")
    for name in (*names, "pad_force_world_N"):
        a, b = getattr(got, name), getattr(ref, name)
        assert list(a) == list(b), name
        for party in a:
            assert a[party].dtype == b[party].dtype and a[party].shape == b[party].shape
            np.testing.assert_array_equal(a[party], b[party], err_msg=f"{name}[{party}]")


def _pair(m, body, parties):
    return (
        ContactMonitor(m, body, parties, compiled=True),
        ContactMonitor(m, body, parties, compiled=False),
    )


def _box_parties(m, swapped_pads: bool = False):
    left, right = m.geom("pad_left").id, m.geom("pad_right").id
    return [
        PartyGeoms("a", frozenset({left}), (right,) if swapped_pads else (left,)),
        PartyGeoms("b", frozenset({right}), (left,) if swapped_pads else (right,)),
    ]


@needs_numba
def test_kernel_matches_reference_at_every_step_of_a_handover_scene():
    """The robot holds the bottle, the human grasps it, the robot then the human let go: a drop."""
    world = build_world(ScenarioConfig())
    sc = world.scene
    obj = sc.object_spec
    hp = world.seats["human"].party.params
    robot, human = sc.bodies["robot"], sc.bodies["human"]
    m, d, b = sc.model, sc.data, sc.object_body
    fast, ref = _pair(m, b, sc.contacts.parties)
    assert fast._compiled and not ref._compiled
    p_r, q_r = robot.arm.tcp_pose()
    p_h, q_h = human.hand.pose()
    ff = np.array([0.0, 0.0, obj.mass_kg * 9.81, 0.0, 0.0, 0.0])
    k_r = np.array([600.0] * 3 + [30.0] * 3)
    seen = {"robot": 0, "both": 0, "human": 0, "floor": 0, "ncon1": 0}
    for k in range(1250):
        mujoco.mj_step1(m, d)
        target = d.xpos[b] + d.xmat[b].reshape(3, 3) @ obj.grasp_offset(False)
        s = min(1.0, k / 300)
        robot_grip = 25.0 if k < 550 else 0.0
        human_grip = 10.0 if 350 < k < 700 else 0.0
        robot.apply(Command(p_r, q_r, stiffness=k_r, wrench_ff=ff, grip_force_N=robot_grip))
        human.apply(
            Command(
                (1 - s) * p_h + s * target,
                q_h,
                stiffness=hp.hand.stiffness,
                grip_force_N=human_grip,
            )
        )
        mujoco.mj_step2(m, d)
        got, want = fast.update(d), ref.update(d)
        _assert_same(got, want)
        r, h = want.touching["robot"], want.touching["human"]
        seen["robot"] += r and not h
        seen["both"] += r and h
        seen["human"] += h and not r
        seen["floor"] += want.object_on_environment
        seen["ncon1"] += d.ncon == 1
    # Every phase happened (robot alone, both, human alone, on the floor).
    assert min(seen["robot"], seen["both"], seen["human"], seen["floor"]) > 20, seen
    assert seen["ncon1"] > 0  # one contact: contiguous views, the kernel's second layout
    assert not fast._views_move  # the views of data.contact stayed put all along


@needs_numba
@pytest.mark.parametrize("condim", [1, 3, 4, 6])
def test_kernel_matches_reference_for_every_condim(condim):
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC, condim)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m))
    touched = 0
    for _ in range(300):
        mujoco.mj_step(m, d)
        got, want = fast.update(d), ref.update(d)
        _assert_same(got, want)
        touched += want.touching["a"] and want.touching["b"]
    assert touched > (20 if condim == 1 else 250)  # without friction it slips out
    if condim > 1:  # friction carries the weight
        total = want.wrench_on_object["a"] + want.wrench_on_object["b"]
        assert abs(total[2] - 9.81) < 0.2


@needs_numba
def test_kernel_matches_reference_with_no_contacts_then_the_floor_then_a_collision():
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m))
    for _ in range(100):
        mujoco.mj_step(m, d)
    _assert_same(fast.update(d), ref.update(d))
    assert fast.update(d).touching == {"a": True, "b": True}
    # No contacts at all: the box lifted away, the pads opened; the kernel's
    # buffers must be cleared, not left at the last grasp.
    d.qpos[m.jnt_qposadr[m.body("box").jntadr[0]] + 2] = 3.0
    d.qpos[:2] = -0.05
    mujoco.mj_forward(m, d)
    assert d.ncon == 0
    got = fast.update(d)
    _assert_same(got, ref.update(d))
    assert not any(got.touching.values()) and not np.any(got.wrench_on_object["a"])
    # The box falls onto the floor, the pads held open above it.
    d.qpos[m.jnt_qposadr[m.body("box").jntadr[0]] + 2] = 0.2
    d.ctrl[:] = 0.0
    for _ in range(300):
        mujoco.mj_step(m, d)
        _assert_same(fast.update(d), ref.update(d))
    assert fast.update(d).object_on_environment
    # The two parties' pads squeezed onto each other, nothing between them.
    d.qpos[:2] = 0.05  # faces touching
    d.qvel[:2] = 0.0
    d.ctrl[:] = 1.0
    collided = 0
    for _ in range(300):
        mujoco.mj_step(m, d)
        got, want = fast.update(d), ref.update(d)
        _assert_same(got, want)
        collided += want.parties_collide
    assert collided > 100 and not got.touching["a"]


@needs_numba
def test_kernel_matches_reference_on_random_contacts():
    """Random geom pairs (flexes too), dims, frames, positions, forces, efc addresses."""
    rng = np.random.default_rng(0)
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    box = m.body("box").id
    for _ in range(200):
        mujoco.mj_step(m, d)
    assert d.ncon >= 4 and d.nefc >= 8
    ncon0, nefc = d.ncon, d.nefc
    fast, ref = _pair(m, box, _box_parties(m))
    truncated = 0
    for _ in range(300):
        d.ncon = int(rng.integers(1, ncon0 + 1))  # one contact gives contiguous views
        c = d.contact
        c.geom[:] = rng.integers(-1, m.ngeom, size=c.geom.shape)  # -1: a flex
        c.dim[:] = rng.choice([1, 3, 4, 6], size=d.ncon)
        c.efc_address[:] = rng.integers(-1, nefc, size=d.ncon)
        c.frame[:] = rng.normal(size=c.frame.shape)
        c.pos[:] = rng.normal(size=c.pos.shape)
        d.efc_force[:] = rng.normal(scale=10.0, size=nefc)
        want = ref.update(d)
        _assert_same(fast.update(d), want)
        # The kernel itself, its efc_force followed by other memory: a contact
        # whose rows run past the end reads zeros, as the reference's slice does.
        beyond = np.full(nefc + 6, 1e6)
        beyond[:nefc] = d.efc_force
        out = np.zeros_like(fast._out)
        fields = (c.geom, c.frame, c.pos, c.dim, c.efc_address)
        pose = (d.geom_xpos, d.geom_xmat)
        contacts._classify(
            beyond[:nefc], fields, d.xipos, pose, fast._table, fast._axes_vec, out, fast._at
        )
        np.testing.assert_array_equal(
            out[:12], np.r_[want.wrench_on_object["a"], want.wrench_on_object["b"]]
        )
        truncated += bool(np.any((c.efc_address >= 0) & (c.efc_address + c.dim > nefc)))
    assert truncated > 50


@needs_numba
def test_pad_tangential_norm_is_sqrt_to_the_last_bit_on_both_paths():
    """Both paths take ``math.sqrt``, exactly rounded (``x ** 0.5`` may differ in the last bit)."""
    rng = np.random.default_rng(0)
    ab = rng.uniform(0.1, 10.0, size=(20000, 2))
    pick = [(a, b) for a, b in ab.tolist() if (a * a + b * b) ** 0.5 != math.sqrt(a * a + b * b)]
    assert len(pick) >= 3
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    for _ in range(200):
        mujoco.mj_step(m, d)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m))
    d.ncon = 1
    c = d.contact
    c.geom[0] = m.geom("pad_left").id, m.geom("box").id
    c.dim[0], c.efc_address[0] = 3, 0
    c.frame[0] = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]  # tangents along x and y
    for a, b in pick[:3]:
        d.efc_force[:3] = 0.0, a, b
        got = fast.update(d)
        _assert_same(got, ref.update(d))
        assert got.pad_tangential_N["a"][0] == math.sqrt(a * a + b * b)


@needs_numba
def test_a_pad_belongs_to_the_party_that_lists_it():
    """Pads listed by the party that does not own them: the readings follow the listing."""
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    for _ in range(200):
        mujoco.mj_step(m, d)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m, swapped_pads=True))
    assert fast._compiled
    got = fast.update(d)
    _assert_same(got, ref.update(d))
    plain = ContactMonitor(m, m.body("box").id, _box_parties(m), compiled=False).update(d)
    np.testing.assert_array_equal(got.pad_normal_N["a"], plain.pad_normal_N["b"])
    np.testing.assert_array_equal(got.pad_tangential_N["b"], plain.pad_tangential_N["a"])
    assert got.touching == plain.touching  # ownership, not the pads, says who holds the box


@needs_numba
def test_compiled_state_is_one_object_updated_in_place():
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m))
    mujoco.mj_step(m, d)
    first = fast.update(d)
    f0 = first.pad_normal_N["a"].copy()
    for _ in range(50):
        mujoco.mj_step(m, d)
    again = fast.update(d)
    assert again is first and again.wrench_on_object["a"] is first.wrench_on_object["a"]
    assert not np.array_equal(f0, again.pad_normal_N["a"])  # updated, not stale
    assert ref.update(d) is not ref.update(d)  # the reference builds a new one each time


@needs_numba
def test_warm_up_compiles_every_layout_the_scenes_use():
    jit.warm_up()
    n = len(contacts._classify.signatures)
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    fast = ContactMonitor(m, m.body("box").id, _box_parties(m), compiled=True)
    ncons = set()
    for _ in range(200):
        mujoco.mj_step(m, d)
        fast.update(d)
        ncons.add(d.ncon)
    d.ncon = 1
    fast.update(d)
    assert {1} < ncons | {1} and len(contacts._classify.signatures) == n


@needs_numba
def test_data_of_another_model_runs_the_reference_and_its_error():
    m, _ = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m))
    other = build_world(ScenarioConfig()).scene.data  # more geoms, in contact
    assert other.ncon > 0
    for mon in (ref, fast):
        with pytest.raises(IndexError):
            mon.update(other)


@needs_numba
def test_one_monitor_follows_each_data_it_is_given():
    """Two data of the same model, in different states, updated alternately."""
    m, d1 = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    _, d2 = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m))
    d2.ctrl[:] = 10.0
    d2.qpos[2] += 0.01  # box 1 cm higher: another lever arm about its CoM
    for _ in range(100):
        mujoco.mj_step(m, d1)
        mujoco.mj_step(m, d2)
        for d in (d1, d2):
            _assert_same(fast.update(d), ref.update(d))
    assert not np.allclose(ref.update(d1).pad_normal_N["a"], ref.update(d2).pad_normal_N["a"])
    assert not fast._views_move


@needs_numba
def test_views_that_moved_are_fetched_every_time():
    """Should MuJoCo ever move its contacts, the monitor notices and stops reusing views."""
    m, d1 = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    _, d2 = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    fast, ref = _pair(m, m.body("box").id, _box_parties(m))
    for _ in range(50):
        mujoco.mj_step(m, d1)
        mujoco.mj_step(m, d2)
    fast.update(d1)
    assert not fast._views_move
    fast._views(d2, d2.ncon)  # as if d1's contacts now started where d2's do
    fast._views(d1, d1.ncon)
    assert fast._views_move
    for _ in range(100):
        mujoco.mj_step(m, d1)
        _assert_same(fast.update(d1), ref.update(d1))
        assert fast._ncon == -1


# -- the pads feel every contact ----------------------------------------------


def _press_scene(lateral_N: float, press_N: float):
    """A 0.1 kg pad pushed down onto the floor and sideways; a 1 kg box rests elsewhere."""
    s = mujoco.MjSpec()
    s.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    s.option.impratio = 10
    s.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    finger = s.worldbody.add_body(name="finger", pos=[0, 0, 0.011])
    for axis, name in (([1, 0, 0], "x"), ([0, 0, 1], "z")):
        finger.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
        s.add_actuator(name=f"f{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    finger.add_geom(
        name="pad", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, 0.01], mass=0.1,
        friction=[1.0, 0.005, 0.0001], condim=4,
    )  # fmt: skip
    box = s.worldbody.add_body(name="box", pos=[0.5, 0, 0.03])
    box.add_freejoint()
    box.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03] * 3, mass=1.0)
    m = s.compile()
    d = mujoco.MjData(m)
    d.ctrl[:] = lateral_N, -press_N  # sideways (below the friction limit), down
    return m, d


def _checked(m, body, parties, d) -> ContactState:
    """The reference's state of ``d``, after checking the kernel's equals it (numba on)."""
    want = ContactMonitor(m, body, parties, compiled=False).update(d)
    if jit.ENABLED:
        _assert_same(ContactMonitor(m, body, parties, compiled=True).update(d), want)
    return want


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)])
def test_a_pad_pressing_the_environment_reads_its_force(compiled):
    """Newton: at rest the floor pushes the pad up by press + m g, friction balances the push."""
    m, d = _press_scene(lateral_N=3.0, press_N=10.0)
    for _ in range(1000):
        mujoco.mj_step(m, d)
    pad = m.geom("pad").id
    mon = ContactMonitor(
        m, m.body("box").id, [PartyGeoms("hand", frozenset({pad}), (pad,))], compiled=compiled
    )
    assert mon._compiled is compiled
    st = mon.update(d)
    assert abs(d.qvel[0]) < 1e-3  # friction holds the push (a soft contact creeps)
    np.testing.assert_allclose(st.pad_normal_N["hand"], [10.0 + 0.1 * 9.81], rtol=1e-3)
    np.testing.assert_allclose(st.pad_tangential_N["hand"], [3.0], rtol=1e-3)
    # ground truth about the object is unchanged: the hand does not hold it
    assert not st.touching["hand"] and not np.any(st.wrench_on_object["hand"])
    assert st.object_on_environment  # the box on the floor
    _assert_same(st, ContactMonitor(m, m.body("box").id, mon.parties, compiled=False).update(d))


def test_pads_pressing_the_other_party_read_the_squeeze():
    """Two parties' pads squeezed onto each other, nothing between them; one lists no pads."""
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    box = m.body("box").id
    left, right = m.geom("pad_left").id, m.geom("pad_right").id
    box_q = m.jnt_qposadr[m.body("box").jntadr[0]]
    d.qpos[box_q : box_q + 3] = 0.5, 0.0, 0.03  # the box on the floor, away from the pads
    d.qpos[:2] = 0.05  # faces touching
    d.ctrl[:] = 4.0  # each finger pushes with 4 N
    for _ in range(500):
        mujoco.mj_step(m, d)
    for parties in (
        _box_parties(m),
        [PartyGeoms("a", frozenset({left}), (left,)), PartyGeoms("b", frozenset({right}), ())],
    ):
        got = _checked(m, box, parties, d)
        assert got.parties_collide and not any(got.touching.values())
        np.testing.assert_allclose(got.pad_normal_N["a"], [4.0], rtol=1e-3)
        np.testing.assert_allclose(got.pad_tangential_N["a"], [0.0], atol=1e-6)
    assert got.pad_normal_N["b"].shape == (0,)


def test_any_number_of_parties_with_any_names():
    """Three parties; the floor is one of them, so the box resting on it is held, not dropped."""
    m, d = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    d.ctrl[:] = -5.0  # open: the box falls onto the floor
    for _ in range(800):
        mujoco.mj_step(m, d)
    left, right, floor = m.geom("pad_left").id, m.geom("pad_right").id, m.geom("floor").id
    parties = [
        PartyGeoms("right", frozenset({right}), (right,)),
        PartyGeoms("left", frozenset({left}), (left,)),
        PartyGeoms("human_a", frozenset({floor}), ()),
    ]
    got = _checked(m, m.body("box").id, parties, d)
    assert list(got.touching) == ["right", "left", "human_a"]
    assert got.touching == {"right": False, "left": False, "human_a": True}
    assert not got.object_on_environment
    np.testing.assert_allclose(got.wrench_on_object["human_a"][:3], [0, 0, 9.81], atol=0.05)


@pytest.mark.parametrize(
    ("parties", "match"),
    [
        ([PartyGeoms("a", frozenset({1}), ()), PartyGeoms("a", frozenset({2}), ())], "unique"),
        ([PartyGeoms("a", frozenset({1}), ()), PartyGeoms("b", frozenset({1}), ())], "parties"),
        ([PartyGeoms("a", frozenset({1}), (1,)), PartyGeoms("b", frozenset({2}), (1,))], "twice"),
        ([PartyGeoms("a", frozenset({99}), ())], "geom 99"),
    ],
)
def test_malformed_parties_raise_config_error(parties, match):
    m, _ = _scene(mujoco.mjtCone.mjCONE_ELLIPTIC)
    with pytest.raises(ConfigError, match=match):
        ContactMonitor(m, m.body("box").id, parties)


# -- the pad wrench in the pad's frame ----------------------------------------

# Pad frame of the test pad: inward normal -z (it presses down), t1 = x, t2 = n x t1 = -y.
_DOWN_AXES = ((0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0),)


def _pressed_pad(support: str):
    """A free 2 x 2 cm pad (condim 4) resting on a floor plane or on a fixed sphere, no gravity."""
    s = mujoco.MjSpec()
    s.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    s.option.impratio = 10
    s.option.gravity = [0.0, 0.0, 0.0]
    s.option.noslip_iterations = 20  # static friction without the soft contacts' creep
    fr = [1.0, 0.02, 0.0001]  # torsional friction 0.02 m: up to 0.2 N m at 10 N
    if support == "plane":
        s.worldbody.add_geom(
            name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1], friction=fr, condim=4
        )
        z = 0.004
    else:  # one contact at the pad's centre: only torsional friction resists a twist
        s.worldbody.add_geom(
            name="bump", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0], friction=fr, condim=4
        )
        z = 0.054
    pad = s.worldbody.add_body(name="pad", pos=[0, 0, z])
    pad.add_freejoint()
    pad.add_geom(
        name="pad",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.01, 0.01, 0.004],
        mass=0.01,
        friction=fr,
        condim=4,
    )
    m = s.compile()
    return m, mujoco.MjData(m)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)])
@pytest.mark.parametrize(
    ("support", "f_world", "tau_world"),
    [
        ("plane", (0.0, 0.0, -10.0), (0.0, 0.0, -0.05)),  # pressed by 10 N, twisted +0.05 N m
        ("plane", (2.0, -1.0, -10.0), (0.0, 0.0, 0.08)),  # and pushed sideways; twist -0.08
        ("sphere", (0.0, 0.0, -10.0), (0.0, 0.0, -0.05)),  # condim-4 torsional friction alone
    ],
)
def test_a_pressed_twisted_pad_reads_the_wrench_it_transmits(support, f_world, tau_world, compiled):
    """At rest the pad passes the applied wrench to its support: ``[f; tau]`` in the pad frame.

    Signs: the pad frame's ``n`` is the inward normal (here world -z), so a
    push of 10 N down reads ``f_n = +10`` and a twist of 0.05 N m about -z
    reads ``tau_n = +0.05``. Tolerance 1 % of the load (soft contacts settle).
    """
    m, d = _pressed_pad(support)
    pad = m.geom("pad").id
    mon = ContactMonitor(
        m,
        m.body("pad").id,  # any body: only the pad reading matters
        [PartyGeoms("hand", frozenset({pad}), (pad,), _DOWN_AXES)],
        compiled=compiled,
    )
    d.xfrc_applied[m.body("pad").id] = [*f_world, *tau_world]
    for _ in range(3000):
        mujoco.mj_step(m, d)
    assert np.linalg.norm(d.qacc) < 1e-3 and np.linalg.norm(d.qvel) < 1e-3  # at rest
    if support == "sphere":
        assert d.ncon == 1
    got = mon.update(d).pad_wrench["hand"]
    assert got.shape == (1, 6)
    # rows n, t1, t2 of the pad's frame in the world now
    axes = (d.geom_xmat[pad].reshape(3, 3) @ np.array(_DOWN_AXES[0]).reshape(3, 3).T).T
    want = np.r_[axes @ f_world, axes @ tau_world]
    np.testing.assert_allclose(got[0, :3], want[:3], atol=0.1)  # 1 % of 10 N
    np.testing.assert_allclose(got[0, 3:], want[3:], atol=5e-4)  # 1 % of 0.05 N m
    assert got[0, 0] == pytest.approx(10.0, rel=0.01)
    assert got[0, 3] == pytest.approx(-tau_world[2], rel=0.01)
    # f_n agrees with the existing per-pad normal force reading
    assert got[0, 0] == pytest.approx(mon.update(d).pad_normal_N["hand"][0], rel=0.01)


def test_pad_axes_must_be_one_right_handed_frame_per_pad():
    left_handed = ((0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0),)
    for axes in (left_handed, ((1.0, 0.0, 0.0),), (_DOWN_AXES[0], _DOWN_AXES[0])):
        with pytest.raises(ConfigError, match="pad_axes"):
            PartyGeoms("a", frozenset({0}), (0,), axes).axes()


def test_scene_pads_face_each_other_and_read_the_grasp():
    """A held bottle: each robot pad's n faces the other pad; f_n, |f_t| match the old reading."""
    world = build_world(ScenarioConfig())
    sc = world.scene
    m, d = sc.model, sc.data
    pads = sc.bodies["robot"].pad_geoms
    axes = next(p for p in sc.contacts.parties if p.name == "robot").axes()
    for i, g in enumerate(pads):
        n_world = d.geom_xmat[g].reshape(3, 3) @ axes[i, :3]
        to_other = d.geom_xpos[pads[1 - i]] - d.geom_xpos[g]
        assert n_world @ to_other == pytest.approx(np.linalg.norm(to_other), rel=1e-9)
    robot = sc.bodies["robot"]
    p_r, q_r = robot.arm.tcp_pose()
    ff = np.array([0.0, 0.0, sc.object_spec.mass_kg * 9.81, 0.0, 0.0, 0.0])
    hold = Command(p_r, q_r, stiffness=np.array([600.0] * 3 + [30.0] * 3), wrench_ff=ff)
    hold.grip_force_N = 25.0
    for _ in range(300):
        mujoco.mj_step1(m, d)
        robot.apply(hold)
        mujoco.mj_step2(m, d)
    st = sc.contacts.update(d)
    assert st.touching["robot"]
    w = st.pad_wrench["robot"]
    assert np.all(w[:, 0] > 1.0)  # both pads press (the object is held)
    np.testing.assert_allclose(w[:, 0], st.pad_normal_N["robot"], rtol=1e-3)
    np.testing.assert_allclose(
        np.hypot(w[:, 1], w[:, 2]), st.pad_tangential_N["robot"], rtol=1e-3, atol=1e-3
    )
