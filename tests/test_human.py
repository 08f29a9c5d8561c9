"""The simulated human: a force-driven compliant hand, its grip, behaviour and profiles."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from handoverkit.errors import ConfigError, InputError
from handoverkit.human import (
    HUMAN_PROFILES,
    Q_WORLD_HUMAN_HAND,
    HumanHandParams,
    HumanParams,
    SimulatedHuman,
    grip_force_law,
    register_profile,
    sample_human,
    sample_nominal,
)
from handoverkit.motion.minimum_jerk import minimum_jerk
from handoverkit.objects import get_object
from handoverkit.party import Command, Observation, Party, Role, TrackedPose
from handoverkit.sim.contacts import ContactMonitor, PartyGeoms
from handoverkit.sim.human_hand import HumanHand, add_human_hand
from handoverkit.sim.objects import add_object
from handoverkit.spatial import quat_from_axis_angle, quat_mul

Q_H = np.array(Q_WORLD_HUMAN_HAND)
Q_ROBOT_LIKE = np.array([math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0])  # approach +x


def _spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1])
    return spec


def _hand_world(params: HumanHandParams, pos=(1.0, 0.0, 1.0)) -> tuple:
    spec = _spec()
    h = add_human_hand(spec, pos=pos, params=params)
    model = spec.compile()
    data = mujoco.MjData(model)
    body = HumanHand(model, data, h, params)
    mujoco.mj_forward(model, data)
    return model, data, body


def _hold(p: np.ndarray, hp: HumanHandParams, **kw: object) -> Command:
    return Command(
        p_world_target=np.asarray(p, float), q_world_target=Q_H, stiffness=hp.stiffness, **kw
    )


# --------------------------------------------------------------------------- the hand


def test_hand_geometry_names_and_frame() -> None:
    hp = HumanHandParams()
    model, data, body = _hand_world(hp)
    for name in ("human/pad_thumb", "human/pad_finger", "human/palm"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) >= 0
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "human/grasp")
    np.testing.assert_allclose(data.site_xpos[sid], [1.0, 0.0, 1.0])
    R = data.site_xmat[sid].reshape(3, 3)
    np.testing.assert_allclose(R[:, 2], [-1.0, 0.0, 0.0], atol=1e-12)  # approach -x
    np.testing.assert_allclose(np.abs(R[:, 1]), [0.0, 1.0, 0.0], atol=1e-12)  # closes along y
    # Built open; the pads sit symmetric about the grasp centre along world y.
    assert body.width_m() == pytest.approx(hp.max_aperture_m)
    y = [data.geom_xpos[g][1] for g in body.pad_geom_ids]
    assert y[0] == pytest.approx(-y[1]) and abs(y[0]) > 0.5 * hp.max_aperture_m
    # The palm's front face is palm_clearance_m behind the grasp centre.
    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "human/palm")
    front_x = data.geom_xpos[palm][0] - model.geom_size[palm][2]
    assert front_x == pytest.approx(1.0 + hp.palm_clearance_m)
    assert body.mass_kg == pytest.approx(hp.mass_kg)


def test_hand_reaches_target_by_force_with_physical_timing() -> None:
    hp = HumanHandParams(stiffness_N_per_m=400.0)
    model, data, body = _hand_world(hp)
    p0, _ = body.pose()
    target = p0 + np.array([-0.3, 0.0, 0.0])
    cmd = _hold(target, hp)
    traj = []
    for _ in range(1200):
        qpos = data.qpos.copy()
        body.apply(cmd)
        np.testing.assert_array_equal(data.qpos, qpos)  # apply() never writes qpos
        mujoco.mj_step(model, data)
        traj.append(body.pose()[0].copy())
    traj = np.array(traj)
    err = np.linalg.norm(traj - target, axis=1)
    # A 0.45 kg hand on a critically damped 400 N/m spring: time constant ~ 34 ms,
    # within 1 cm after ~0.25 s, not in one step; and it arrives.
    t_1cm = np.argmax(err < 0.01) * 1e-3
    assert 0.15 < t_1cm < 0.4
    assert err[-1] < 1e-4
    # Moved by a force: the acceleration never exceeds the spring's K d / m at the
    # start (a teleport would be an unbounded one), and no overshoot (critical damping).
    v = np.diff(traj[:, 0]) / 1e-3
    a_max = hp.stiffness_N_per_m * 0.3 / hp.mass_kg
    assert np.max(np.abs(np.diff(v))) / 1e-3 < 1.05 * a_max
    assert np.all(traj[:, 0] >= target[0] - 1e-4)
    # Critically damped step: peak speed d * omega_n / e.
    omega = math.sqrt(hp.stiffness_N_per_m / hp.mass_kg)
    assert np.max(np.abs(v)) == pytest.approx(0.3 * omega / math.e, rel=0.03)


def test_hand_gravity_compensation_no_sag() -> None:
    hp = HumanHandParams(stiffness_N_per_m=200.0)
    model, data, body = _hand_world(hp)
    p0, q0 = body.pose()
    for _ in range(1000):
        body.apply(_hold(p0, hp))
        mujoco.mj_step(model, data)
    p, q = body.pose()
    # Without compensation it would sag m g / K = 0.45 * 9.81 / 200 = 22 mm.
    assert np.linalg.norm(p - p0) < 1e-5
    np.testing.assert_allclose(q, q0, atol=1e-8)


@pytest.mark.parametrize("stiffness", [200.0, 600.0])
def test_compliant_hand_deflects_by_force_over_stiffness(stiffness: float) -> None:
    hp = HumanHandParams(stiffness_N_per_m=stiffness)
    model, data, body = _hand_world(hp)
    p0, _ = body.pose()
    f_ext = np.array([3.0, -5.0, 4.0])
    qfrc = np.zeros(model.nv)
    for _ in range(1500):
        body.apply(_hold(p0, hp))
        qfrc[:] = 0.0
        mujoco.mj_applyFT(model, data, f_ext, np.zeros(3), body.pose()[0], body.body_id, qfrc)
        data.qfrc_applied[:] = qfrc
        mujoco.mj_step(model, data)
    deflection = body.pose()[0] - p0
    np.testing.assert_allclose(deflection, f_ext / stiffness, rtol=0.1)


def test_compliant_hand_rotates_by_torque_over_rotational_stiffness() -> None:
    hp = HumanHandParams(rot_stiffness_Nm_per_rad=10.0)
    model, data, body = _hand_world(hp)
    p0, q0 = body.pose()
    tau = np.array([0.0, 0.0, 0.5])  # about world z, at the grasp point
    qfrc = np.zeros(model.nv)
    for _ in range(1500):
        body.apply(_hold(p0, hp))
        qfrc[:] = 0.0
        mujoco.mj_applyFT(model, data, np.zeros(3), tau, body.pose()[0], body.body_id, qfrc)
        data.qfrc_applied[:] = qfrc
        mujoco.mj_step(model, data)
    from handoverkit.spatial import quat_error

    rot = quat_error(body.pose()[1], q0)
    np.testing.assert_allclose(rot, tau / 10.0, rtol=0.1, atol=1e-4)


def test_pads_close_at_finite_speed_and_press_with_commanded_force() -> None:
    hp = HumanHandParams(closing_speed_mps=0.3)
    model, data, body = _hand_world(hp)
    p0, _ = body.pose()
    widths = []
    for _ in range(600):
        body.apply(_hold(p0, hp, grip_force_N=10.0))
        mujoco.mj_step(model, data)
        widths.append(body.width_m())
    widths = np.array(widths)
    t_closed = np.argmax(widths < 0.002) * 1e-3
    assert t_closed == pytest.approx(hp.max_aperture_m / 0.3, rel=0.2)  # ~0.37 s
    # Opening again takes time too.
    for _ in range(100):
        body.apply(_hold(p0, hp, grip_force_N=0.0))
        mujoco.mj_step(model, data)
    assert 0.02 < body.width_m() < 0.04  # 0.1 s at 0.3 m/s


def _lift_world(obj_name: str = "bottle") -> tuple:
    obj = get_object(obj_name)
    p_obj = np.array([0.9, 0.0, 0.5 * obj.size_m[1] + 0.0005])
    p_hand = p_obj + np.array(obj.grasp_offset_receiver)
    spec = _spec()
    hp = HumanHandParams()
    h = add_human_hand(spec, pos=p_hand, params=hp)
    oh = add_object(spec, obj, pos=p_obj)
    model = spec.compile()
    data = mujoco.MjData(model)
    body = HumanHand(model, data, h, hp)
    monitor = ContactMonitor(
        model, oh.body_id(model), [PartyGeoms("human", frozenset(body.geom_ids), body.pad_geom_ids)]
    )
    mujoco.mj_forward(model, data)
    return obj, model, data, body, oh.body_id(model), monitor, p_hand, hp


def test_hand_closes_on_free_bottle_lifts_and_holds_without_slip() -> None:
    obj, model, data, body, ob, monitor, p_hand, hp = _lift_world("bottle")
    law = dict(offset_N=2.0, gain=2.0, friction=0.7, margin=1.5, max_N=hp.max_grip_force_N)
    load_f = 0.0
    rel, normals, grips = [], [], []
    lift = np.array([0.0, 0.0, 0.15])
    for i in range(2300):
        t = i * 1e-3
        cs = monitor.update(data)
        load_f += 0.05 * (float(np.sum(cs.pad_tangential_N["human"])) - load_f)
        grip = grip_force_law(load_f, **law)
        p_t, v_t, _ = minimum_jerk(p_hand, p_hand + lift, 0.6, t - 0.5)
        ff = np.zeros(6)
        ff[2] = min(load_f, obj.weight_N)
        cmd = Command(
            p_world_target=p_t,
            q_world_target=Q_H,
            twist_target=np.r_[v_t, 0.0, 0.0, 0.0],
            stiffness=hp.stiffness,
            wrench_ff=ff,
            grip_force_N=grip,
        )
        body.apply(cmd)
        mujoco.mj_step(model, data)
        p, _ = body.pose()
        R = data.xmat[body.body_id].reshape(3, 3)
        rel.append(R.T @ (data.xpos[ob] - p))
        normals.append(cs.pad_normal_N["human"].copy())
        grips.append(grip)
    rel = np.array(rel)
    # Lifted off the floor by the hand: 15 cm up, resting on nothing else.
    assert data.xpos[ob][2] > 0.11 + 0.14
    assert not monitor.update(data).object_on_environment
    # Held for the last 1 s (after the lift) with slip < 2 mm in the hand frame.
    hold = rel[1300:]
    assert np.max(np.linalg.norm(hold - hold[0], axis=1)) < 2e-3
    # Force control: each pad presses with the commanded grip, which obeys the law.
    np.testing.assert_allclose(normals[-1], grips[-1], rtol=0.05)
    assert grips[-1] == pytest.approx(2.0 + 2.0 * obj.weight_N, rel=0.05)


def test_hand_params_validation() -> None:
    with pytest.raises(ConfigError, match="stiffness_N_per_m"):
        HumanHandParams(stiffness_N_per_m=50.0)
    with pytest.raises(ConfigError, match="mass_kg"):
        HumanHandParams(mass_kg=0.03)
    with pytest.raises(ConfigError, match="palm_size_m"):
        HumanHandParams(palm_size_m=(0.1, 0.1))
    with pytest.raises(ConfigError, match="pad_kd_Ns_per_m"):
        HumanHandParams(pad_kd_Ns_per_m=100.0)
    with pytest.raises(ConfigError, match="max_grip_force_N"):
        HumanHandParams(max_grip_force_N=-1.0)


# --------------------------------------------------------------------------- compiled kernel


def _twin_bodies(hp: HumanHandParams) -> tuple:
    """One hand, two runtimes on the same data: the numpy reference and the kernel."""
    pytest.importorskip("numba")
    spec = _spec()
    h = add_human_hand(spec, pos=(1.0, 0.0, 1.0), params=hp)
    model = spec.compile()
    data = mujoco.MjData(model)
    ref = HumanHand(model, data, h, hp, compiled=False)
    ker = HumanHand(model, data, h, hp, compiled=True)
    mujoco.mj_forward(model, data)
    return model, data, ref, ker


def _outputs(body: HumanHand) -> np.ndarray:
    d = body.data
    return np.r_[
        d.xfrc_applied[body.body_id], d.ctrl[body._act], body.last_wrench, body.closing, body._q_ref
    ]


def _scripted_commands(hp: HumanHandParams, p0: np.ndarray):
    """Yield (tick, command) for a sequence that visits every branch of the arm and grip law."""
    rng = np.random.default_rng(0)
    k1 = hp.stiffness
    k2 = np.array([250.0, 300.0, 350.0, 6.0, 0.0, 15.0])  # changes mid-way; no torque about y
    d_explicit = np.array([20.0, 15.0, 10.0, 0.3, 0.2, 0.1])
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    reused = Command(p_world_target=p0.copy(), q_world_target=Q_H.copy(), stiffness=k1.copy())
    # Grip until tick: open, close (to the closed reference), above the maximum, open
    # (to the open reference), negative, an int, NaN, close.
    grips = [(100, 0.0), (400, 5.0), (500, 60.0), (650, 0.0), (700, -3.0), (740, 8)]
    grips += [(760, math.nan), (800, 12.0)]
    for i in range(800):
        grip = next(g for end, g in grips if i < end)
        p_t, v_t, _ = minimum_jerk(p0, p0 + np.array([-0.2, 0.05, 0.1]), 0.4, i * 1e-3)
        angle = 3.0 * min(i / 400.0, 1.0)  # up to 3 rad: errors past pi/2 and near pi
        q_t = quat_mul(quat_from_axis_angle(angle * axis), Q_H)
        if 200 <= i < 300:  # one command object, its arrays changed in place
            reused.p_world_target[:] = p_t
            reused.q_world_target[:] = q_t
            reused.grip_force_N = grip
            yield i, reused
            continue
        if i % 97 == 0:
            q_t = None  # filled in by the caller: the hand's own orientation (zero error)
        elif i % 89 == 0:
            q_t = -q_t  # the same rotation, other sign: the short-way flip
        yield (
            i,
            Command(
                p_world_target=p_t,
                q_world_target=q_t,
                twist_target=np.r_[v_t, 0.2 * rng.standard_normal(3)],
                stiffness=k1 if i < 300 else k2,
                damping=d_explicit if 740 <= i < 770 else None,
                wrench_ff=rng.standard_normal(6),
                grip_force_N=grip,
            ),
        )


def test_apply_kernel_matches_numpy_reference_at_every_tick() -> None:
    hp = HumanHandParams(closing_speed_mps=1.0)  # pads reach both references in the script
    model, data, ref, ker = _twin_bodies(hp)

    def no_fallback(command: Command) -> None:
        raise AssertionError("the kernel path fell back to the reference for a plain command")

    ker._apply_reference = no_fallback  # every command here is float arrays: kernel only
    p0, _ = ref.pose()
    closed = opened = flips = 0
    q_refs = []
    for i, cmd in _scripted_commands(hp, p0):
        if cmd.q_world_target is None:
            cmd.q_world_target = data.xquat[ref.body_id].copy()
        ref.apply(cmd)
        out_ref = _outputs(ref)
        data.xfrc_applied[:] = 0.0
        data.ctrl[:] = 0.0
        ker.apply(cmd)
        np.testing.assert_allclose(_outputs(ker), out_ref, rtol=1e-10, atol=1e-12, err_msg=str(i))
        closed += ref.closing
        opened += not ref.closing
        flips += float(cmd.q_world_target @ data.xquat[ref.body_id]) < 0.0
        q_refs.append(ref._q_ref)
        mujoco.mj_step(model, data)
    # The sequence did exercise both grip states, both saturated references, the
    # short-way flip and a rotating, moving hand.
    assert closed > 300 and opened > 200 and flips > 0
    assert min(q_refs) == ref._closed_ref and q_refs[699] == 0.5 * hp.max_aperture_m
    assert np.linalg.norm(ref.twist()[3:]) > 0.1 and np.all(np.isfinite(data.qpos))


def test_apply_kernel_handles_other_inputs_and_errors_like_the_reference() -> None:
    hp = HumanHandParams()
    _, data, ref, ker = _twin_bodies(hp)
    p0, _ = ref.pose()
    k = hp.stiffness
    read_only = Q_H.copy()
    read_only.flags.writeable = False
    strided = np.repeat(p0 + 0.01, 2)[::2]
    cases = [
        dict(p_world_target=list(p0 + 0.01), q_world_target=tuple(Q_H), stiffness=list(k)),
        dict(p_world_target=strided, q_world_target=read_only, stiffness=k),
        dict(p_world_target=(p0 + 0.01).astype(np.float32), q_world_target=Q_H, stiffness=k),
        dict(p_world_target=p0, q_world_target=Q_H, stiffness=np.full(6, np.nan)),
        dict(p_world_target=p0, q_world_target=Q_H, stiffness=k, grip_force_N=np.float32(3.0)),
    ]
    for kw in cases:
        cmd = Command(**kw)
        ref.apply(cmd)
        out_ref = _outputs(ref)
        ker.apply(cmd)
        np.testing.assert_allclose(_outputs(ker), out_ref, rtol=1e-10, atol=1e-12, err_msg=str(kw))
    # A bad orientation target: the same error, nothing written, on both paths.
    for q_bad in ([2.0, 0.0, 0.0, 0.0], [math.nan, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0]):
        cmd = Command(p_world_target=p0, q_world_target=np.array(q_bad), stiffness=k)
        data.xfrc_applied[:] = 7.0
        messages = []
        for body in (ref, ker):
            with pytest.raises(InputError) as err:
                body.apply(cmd)
            messages.append(str(err.value))
            assert np.all(data.xfrc_applied == 7.0)
        assert messages[0] == messages[1] and "q_target" in messages[0]


def test_twist_kernel_matches_reference_and_state_readers_return_copies() -> None:
    hp = HumanHandParams()
    model, data, ref, ker = _twin_bodies(hp)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.standard_normal(4)
        data.qpos[ref._qadr + 3 : ref._qadr + 7] = q / np.linalg.norm(q)
        data.qvel[:] = rng.standard_normal(model.nv)
        mujoco.mj_kinematics(model, data)
        tw = ker.twist()
        np.testing.assert_allclose(tw, ref.twist(), rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(tw[:3], data.qvel[ref._vadr : ref._vadr + 3])
        R = data.xmat[ref.body_id].reshape(3, 3)
        np.testing.assert_allclose(R.T @ tw[3:], data.qvel[ref._vadr + 3 : ref._vadr + 6])
    for body in (ref, ker):
        p, q = body.pose()
        tw = body.twist()
        p[:] = q[:] = tw[:] = 99.0  # callers own what they get
        assert not np.any(data.xpos[body.body_id] == 99.0) and not np.any(body.twist() == 99.0)
        assert body.width_m() == float(np.sum(data.qpos[body._pad_q]))
    from handoverkit import jit

    assert HumanHand(model, data, ref.handles, hp).compiled is jit.ENABLED


# --------------------------------------------------------------------------- grip law


def test_grip_force_law_linear_with_friction_floor_and_cap() -> None:
    kw = dict(offset_N=2.0, gain=2.0, friction=0.7, margin=1.5, max_N=40.0)
    loads = np.linspace(0.0, 10.0, 11)
    grips = np.array([grip_force_law(x, **kw) for x in loads])
    np.testing.assert_allclose(np.diff(grips), 2.0 * np.diff(loads))  # slope k
    assert grip_force_law(0.0, **kw) == 2.0 == grip_force_law(-3.0, **kw)
    # A shallow slope is lifted to the slip limit times the margin.
    low = dict(kw, gain=0.1)
    assert grip_force_law(10.0, **low) == pytest.approx(1.5 * 10.0 / (2 * 0.7))
    assert grip_force_law(100.0, **kw) == 40.0


# --------------------------------------------------------------------------- behaviour


def _obs(
    t: float,
    p: np.ndarray,
    *,
    load: float = 0.0,
    normal: float = 0.0,
    width: float = 0.11,
    partner: np.ndarray | None = None,
    obj: np.ndarray | None = None,
    cues: tuple[str, ...] = (),
    v: np.ndarray | None = None,
) -> Observation:
    q = np.array([1.0, 0.0, 0.0, 0.0])
    return Observation(
        t_s=t,
        p_world_ee=np.asarray(p, float),
        q_world_ee=Q_H.copy(),
        twist_world_ee=np.zeros(6) if v is None else np.r_[v, 0.0, 0.0, 0.0],
        gripper_width_m=width,
        finger_normal_N=np.array([normal, normal]),
        finger_tangential_N=np.array([0.5 * abs(load), 0.5 * abs(load)]),
        touch_force_world_N=np.array([0.0, 0.0, load]),
        partner=None if partner is None else TrackedPose(t - 0.1, np.asarray(partner, float), q),
        object=None if obj is None else TrackedPose(t - 0.1, np.asarray(obj, float), q),
        cues=cues,
    )


def test_simulated_human_is_a_party() -> None:
    h = SimulatedHuman(HumanParams(), "receiver", obj=get_object("bottle"))
    assert isinstance(h, Party) and h.role is Role.RECEIVER


def test_receiver_goes_wait_reach_grasp_transfer_retract() -> None:
    obj = get_object("bottle")
    pr = HumanParams(reaction_delay_s=0.2, reach_duration_s=0.8, load_filter_s=0.0)
    h = SimulatedHuman(pr, Role.RECEIVER, obj=obj)
    start = np.array(pr.p_world_start)
    p_obj = np.array([0.6, 0.0, 1.0])
    goal = p_obj + obj.grasp_offset(False)
    h.reset(_obs(0.0, start))
    dt = 1e-3
    t = 0.0
    # Before the "go" it waits, hand open, at its start.
    for _ in range(100):
        t += dt
        c = h.step(_obs(t, start, obj=p_obj))
        assert c.phase == "wait" and c.grip_force_N == 0.0
        np.testing.assert_allclose(c.p_world_target, start)
    c = h.step(_obs(t + dt, start, obj=p_obj, cues=("go",)))
    t += dt
    t_go = t
    # Still waiting through its reaction delay, then reaching along a minimum-jerk path.
    targets = []
    p_hand = start.copy()
    while t < t_go + 0.2 + 0.8:
        t += dt
        c = h.step(_obs(t, p_hand, obj=p_obj))
        if t < t_go + 0.2 - 1e-9:
            assert c.phase == "wait"
        else:
            assert c.phase == "reach" and c.grip_force_N == 0.0  # open while reaching
            targets.append(c.p_world_target.copy())
            p_hand = c.p_world_target.copy()  # a perfectly tracking arm
            if np.linalg.norm(p_hand - goal) < pr.close_distance_m:
                break
    targets = np.array(targets)
    speed = np.linalg.norm(np.diff(targets, axis=0), axis=1) / dt
    # Bell-shaped: slow start, peak in the middle, ~1.875 * distance / T at the peak.
    k = np.argmax(speed)
    assert 0.3 < k / len(speed) < 0.7
    assert speed.max() == pytest.approx(1.875 * np.linalg.norm(goal - start) / 0.8, rel=0.05)
    # Online correction: a fresh receiver whose object moves 3 cm sideways mid-reach
    # re-aims and ends its reach at the moved grasp point.
    h2 = SimulatedHuman(pr, Role.RECEIVER, obj=obj)
    h2.reset(_obs(0.0, start))
    h2.step(_obs(0.001, start, obj=p_obj, cues=("go",)))
    moved = p_obj + np.array([0.0, 0.03, 0.0])
    p2, t2 = start.copy(), 0.001
    while t2 < 1.5:
        t2 += dt
        c2 = h2.step(_obs(t2, p2, obj=p_obj if t2 < 0.5 else moved))
        p2 = c2.p_world_target
        if c2.phase == "grasp":
            break
    assert c2.phase == "grasp"
    np.testing.assert_allclose(p2, moved + obj.grasp_offset(False), atol=pr.close_distance_m)
    assert p2[1] > 0.015
    # Within reach of the grasp point: it closes with its grasp force.
    t += dt
    c = h.step(_obs(t, goal, obj=p_obj, width=0.11))
    assert c.phase == "grasp" and c.grip_force_N == pytest.approx(pr.grasp_force_N)
    t += dt
    c = h.step(_obs(t, goal, obj=p_obj, width=0.09))
    assert c.phase == "grasp"
    # Pads touch: transfer. The grip follows the load it carries (slope k).
    t += dt
    c = h.step(_obs(t, goal, obj=p_obj, normal=2.0, width=0.07))
    assert c.phase == "transfer"
    W = obj.weight_N
    grips, loads = [], []
    for i in range(600):
        t += dt
        load = min(W, W * i / 300)
        c = h.step(_obs(t, goal, obj=p_obj, normal=5.0, width=0.07, load=load))
        grips.append(c.grip_force_N)
        loads.append(load)
        if c.phase != "transfer":
            break
    assert c.phase == "retract"
    # It raised its hand while taking the load (seed 000 Fig. 7) and lifts by feed-forward.
    assert c.p_world_target[2] == pytest.approx(goal[2] + pr.raise_m, abs=1e-6)
    assert c.wrench_ff[2] == pytest.approx(pr.load_compensation * W)
    # Grip never below the law for the felt load.
    law = [
        grip_force_law(x, offset_N=2.0, gain=2.0, friction=0.7, margin=1.5, max_N=40.0)
        for x in loads
    ]
    assert np.all(np.array(grips) >= np.array(law) - 1e-9)
    assert grips[-1] == pytest.approx(law[-1])
    # It retracts toward its start, holding the object.
    for _ in range(2000):
        t += dt
        c = h.step(_obs(t, c.p_world_target, obj=p_obj, normal=12.0, width=0.07, load=W))
    assert c.phase == "done" and c.grip_force_N > 0.0
    np.testing.assert_allclose(c.p_world_target[:2], start[:2], atol=1e-9)


def test_receiver_that_closes_on_nothing_reaches_again() -> None:
    obj = get_object("bottle")
    pr = HumanParams(reaction_delay_s=0.1)
    h = SimulatedHuman(pr, Role.RECEIVER, obj=obj)
    goal = np.array([0.6, 0.0, 1.0]) + obj.grasp_offset(False)
    h.reset(_obs(0.0, goal))
    h.step(_obs(0.001, goal, cues=("go",)))
    c = h.step(_obs(0.2, goal, obj=np.array([0.6, 0.0, 1.0])))
    assert c.phase == "grasp"
    c = h.step(_obs(0.3, goal, width=0.002))
    assert c.phase == "reach" and c.grip_force_N == 0.0


def _giver_at_handover(pr: HumanParams, obj) -> tuple[SimulatedHuman, float, np.ndarray]:
    """A giver that has reached and presents; returns it, the time and its hand position."""
    h = SimulatedHuman(pr, Role.GIVER, obj=obj)
    W = obj.weight_N
    start = np.array(pr.p_world_start)
    h.reset(_obs(0.0, start, load=W, normal=12.0, width=obj.grip_width_m))
    c = h.step(_obs(0.001, start, load=W, normal=12.0, cues=("go",)))
    assert c.phase == "wait" and c.grip_force_N > 0.0  # holds it from the start
    t, p = 0.001, start
    while True:
        t += 0.001
        c = h.step(_obs(t, p, load=W, normal=12.0))
        p = c.p_world_target
        if c.phase == "present":
            return h, t, p
        assert c.phase in ("wait", "reach") and t < 3.0


def test_giver_grip_decreases_with_felt_load_and_releases_after_safety_grip() -> None:
    obj = get_object("bottle")
    pr = HumanParams(load_filter_s=0.0, safety_grip_s=0.15)
    h, t, p = _giver_at_handover(pr, obj)
    np.testing.assert_allclose(p, np.array(pr.p_world_handover) + obj.grasp_offset(True))
    W = obj.weight_N
    partner = p + obj.grasp_offset(False) - obj.grasp_offset(True)  # robot at the other point
    # Without a partner near, a drop in load does not start a transfer.
    c = h.step(_obs(t + 0.001, p, load=0.5 * W, partner=partner + np.array([0.0, 0.3, 0.0])))
    assert c.phase == "present"
    t += 0.001
    grips, loads = [], []
    t_low = None
    for i in range(800):
        t += 0.001
        load = max(W * (1.0 - i / 300), 0.0)
        c = h.step(_obs(t, p, load=load, normal=5.0, partner=partner, width=obj.grip_width_m))
        if c.phase == "transfer":
            grips.append(c.grip_force_N)
            loads.append(load)
        if t_low is None and load <= pr.release_share * W + pr.load_noise_N:
            t_low = t
        if c.phase == "release":
            break
    assert c.phase == "release" and c.grip_force_N == 0.0
    # Monotone: the grip falls as the felt load falls, down to the positive g0.
    assert np.all(np.diff(grips) <= 1e-12)
    assert grips[0] > grips[-1] == pytest.approx(pr.grip_offset_N)
    # Released only after the post-unloading safety grip (Chan et al. 2012).
    assert t - t_low == pytest.approx(pr.safety_grip_s, abs=2e-3)
    # It opens, then retracts to its start.
    for _ in range(1500):
        t += 0.001
        c = h.step(_obs(t, c.p_world_target, width=0.11, partner=partner))
    assert c.phase == "done" and c.grip_force_N == 0.0
    np.testing.assert_allclose(c.p_world_target, pr.p_world_start, atol=1e-9)


def test_giver_holds_on_when_the_receiver_aborts() -> None:
    obj = get_object("bottle")
    pr = HumanParams(load_filter_s=0.0, safety_grip_s=0.15, abort_hold_s=0.2)
    h, t, p = _giver_at_handover(pr, obj)
    W = obj.weight_N
    partner = p + obj.grasp_offset(False) - obj.grasp_offset(True)
    for _ in range(50):  # the partner takes half the load...
        t += 0.001
        c = h.step(_obs(t, p, load=0.5 * W, normal=5.0, partner=partner))
    assert c.phase == "transfer"
    for _ in range(1000):  # ...then lets go again (seed 004's abort), hand still there
        t += 0.001
        c = h.step(_obs(t, p, load=W, normal=5.0, partner=partner))
        assert c.grip_force_N > 0.0
    assert c.phase == "present"
    # Taking load again restarts the transfer.
    c = h.step(_obs(t + 0.001, p, load=0.5 * W, normal=5.0, partner=partner))
    assert c.phase == "transfer"


def test_giver_lets_go_when_pulled() -> None:
    obj = get_object("bottle")
    pr = HumanParams(load_filter_s=0.0, safety_grip_s=0.15, pull_release_N=5.0)
    h, t, p = _giver_at_handover(pr, obj)
    W = obj.weight_N
    partner = p + obj.grasp_offset(False) - obj.grasp_offset(True)
    # The partner holds but pulls toward itself (-x): the hand is dragged 2 cm.
    dragged = p + np.array([-0.02, 0.0, 0.0])
    phases = []
    for _ in range(400):
        t += 0.001
        c = h.step(_obs(t, dragged, load=W, normal=15.0, partner=partner, width=obj.grip_width_m))
        phases.append(c.phase)
    assert "release" in phases
    assert phases.index("release") - phases.index("transfer") == pytest.approx(150, abs=3)


def test_the_load_felt_is_the_upward_part_of_the_fingertip_force() -> None:
    # A drag or a squeeze shears the pads as hard as a weight does; only support is load.
    h = SimulatedHuman(HumanParams(load_filter_s=0.0), Role.RECEIVER, obj=get_object("bottle"))
    p = np.array([0.6, 0.0, 1.0])
    h.reset(_obs(0.0, p))
    for force, want in (((6.0, -4.0, 0.0), 0.0), ((6.0, 0.0, 2.5), 2.5), ((0.0, 0.0, -1.0), -1.0)):
        obs = _obs(0.01, p, normal=10.0)
        obs.finger_tangential_N = np.array([8.0, 8.0])  # what the pads shear, any direction
        obs.touch_force_world_N = np.array(force)
        h.step(obs)
        assert h.felt_load_N == pytest.approx(want)
        assert h.felt_shear_N == pytest.approx(16.0)  # the grip's input: shear, any direction
    obs = _obs(0.02, p)
    obs.touch_force_world_N = None  # no sample yet: the last one holds
    h.step(obs)
    assert h.felt_load_N == pytest.approx(-1.0)


def test_the_grip_follows_the_shear_a_yank_puts_on_the_fingertips() -> None:
    # Holding the weight, then yanking it away: the same support, three times the shear.
    obj = get_object("bottle")
    pr = HumanParams(load_filter_s=0.0)
    grips = []
    for shear in (obj.weight_N, 3.0 * obj.weight_N):
        h, t, goal = _receiver_in_transfer(pr, obj)
        p_obj = np.array([0.6, 0.0, 1.0])
        for _ in range(50):
            t += 0.001
            obs = _obs(t, goal, obj=p_obj, normal=12.0, width=0.07, load=obj.weight_N)
            obs.finger_tangential_N = np.array([0.5 * shear, 0.5 * shear])
            c = h.step(obs)
        grips.append(c.grip_force_N)
    assert grips[1] > grips[0]


def _receiver_in_transfer(pr: HumanParams, obj) -> tuple[SimulatedHuman, float, np.ndarray]:
    """A receiver that has grasped (pads touching); returns it, the time and its grasp point."""
    h = SimulatedHuman(pr, Role.RECEIVER, obj=obj)
    p_obj = np.array([0.6, 0.0, 1.0])
    goal = p_obj + obj.grasp_offset(False)
    h.reset(_obs(0.0, goal))
    h.step(_obs(0.001, goal, obj=p_obj, cues=("go",)))
    t = 0.001
    while h.phase != "transfer":
        t += 0.001
        h.step(_obs(t, goal, obj=p_obj, normal=2.0, width=0.07))
        assert t < 1.0
    return h, t, goal


def test_receiver_insists_when_the_object_does_not_come() -> None:
    obj = get_object("bottle")
    W = obj.weight_N
    pr = HumanParams(load_filter_s=0.0, insist_rate_N_s=10.0, insist_max_N=8.0)
    h, t, goal = _receiver_in_transfer(pr, obj)
    t0 = t
    k = pr.hand.stiffness_N_per_m
    # The giver does not let go: the receiver feels half the weight.
    efforts, ffs, backs = [], [], []
    while t < t0 + pr.transfer_duration_s + 1.5:
        t += 0.001
        c = h.step(_obs(t, goal, normal=5.0, width=0.07, load=0.5 * W))
        efforts.append(c.signals["effort_N"])
        ffs.append(c.wrench_ff[2])
        backs.append(c.p_world_target[0] - goal[0])  # toward itself: +x
        assert c.phase == "transfer"
    e = np.array(efforts)
    n_ramp = round(pr.transfer_duration_s / 0.001)
    assert np.all(e[: n_ramp - 1] == 0.0)  # not during the ramp
    assert np.all(np.diff(e) >= 0.0) and e[-1] == pytest.approx(pr.insist_max_N)
    # It grows at the insisting rate: 10 N/s, so 5 N half a second after the ramp.
    assert e[n_ramp + 500] == pytest.approx(5.0, abs=0.02)
    # As lift (feed-forward over the weight it anticipates) and as pull toward itself.
    assert ffs[-1] == pytest.approx(pr.load_compensation * W + pr.insist_max_N)
    assert backs[-1] == pytest.approx(pr.insist_max_N / k, rel=1e-6)
    # The object comes: it stops insisting, holds the load its hold time, then retracts.
    for _ in range(400):
        t += 0.001
        c = h.step(_obs(t, goal, normal=5.0, width=0.07, load=W))
        if c.phase == "retract":
            break
        assert c.signals["effort_N"] == pytest.approx(pr.insist_max_N)
    assert c.phase == "retract"
    # A receiver that never insists keeps its ramp's force.
    h0, t, goal = _receiver_in_transfer(dataclasses.replace(pr, insist_rate_N_s=0.0), obj)
    for _ in range(1500):
        t += 0.001
        c = h0.step(_obs(t, goal, normal=5.0, width=0.07, load=0.5 * W))
    assert c.signals["effort_N"] == 0.0
    assert c.wrench_ff[2] == pytest.approx(pr.load_compensation * W)


def test_giver_gives_its_support_away_over_unload_s_then_holds_on_if_nobody_takes_it() -> None:
    obj = get_object("bottle")
    W = obj.weight_N
    pr = HumanParams(load_filter_s=0.0, unload_s=0.4, abort_hold_s=0.2, near_hold_s=0.3)
    h, t, p = _giver_at_handover(pr, obj)
    partner = p + obj.grasp_offset(False) - obj.grasp_offset(True)
    # The partner's hand is there but takes nothing: after near_hold_s it starts anyway.
    phases, ffs, times = [], [], []
    for _ in range(1200):
        t += 0.001
        c = h.step(_obs(t, p, load=W, normal=5.0, partner=partner))
        phases.append(c.phase)
        ffs.append(c.wrench_ff[2])
        times.append(t)
    i0 = phases.index("transfer")
    assert times[i0] - times[0] == pytest.approx(pr.near_hold_s, abs=2e-3)
    ff0 = pr.load_compensation * W
    # Its support falls linearly to nothing over unload_s...
    assert ffs[i0 - 1] == pytest.approx(ff0)
    assert ffs[i0 + 200] == pytest.approx(0.5 * ff0, abs=0.01 * ff0)
    assert ffs[i0 + 399] == pytest.approx(0.0, abs=0.01 * ff0)
    # ...and with the load still all its own, it holds on again abort_hold_s later.
    i1 = phases.index("present", i0)
    assert times[i1] - times[i0] == pytest.approx(pr.unload_s + pr.abort_hold_s, abs=3e-3)
    assert all(c > 0.0 for c in ffs[i1:]) and c.grip_force_N > 0.0


def test_a_giver_whose_load_nobody_takes_does_not_follow_its_hand_down() -> None:
    # A felt share of 0.87 with the partner's hand near starts the transfer even when
    # nobody holds (a hammer's head twists the fingertips): the giver unloads, but its
    # catch height stops 5 cm below where it presented, so its arm still holds it.
    obj = get_object("hammer")
    W = obj.weight_N
    pr = HumanParams(load_filter_s=0.0)
    h, t, p = _giver_at_handover(pr, obj)
    low = p - np.array([0.0, 0.0, 0.08])  # the hand has sunk 8 cm (within the spring's reach)
    partner = low + obj.grasp_offset(False) - obj.grasp_offset(True)  # its hand went along
    for _ in range(3000):
        t += 0.001
        c = h.step(_obs(t, low, load=0.87 * W, normal=5.0, partner=partner))
        assert c.p_world_target[2] >= p[2] - 0.05 - pr.lower_m - 1e-9
    assert c.phase == "transfer" and c.wrench_ff[2] == 0.0  # unloaded, still holding
    assert c.p_world_target[2] > low[2] + 0.02 and c.grip_force_N > 0.0  # pushes it back up


def test_reach_is_exactly_the_minimum_jerk_profile() -> None:
    # The behaviour evaluates the profile on scalars; it must be minimum_jerk's, bit for bit.
    obj = get_object("bottle")
    pr = HumanParams(reaction_delay_s=0.1, reach_duration_s=0.7)
    h = SimulatedHuman(pr, Role.GIVER, obj=obj)
    W = obj.weight_N
    start = np.array(pr.p_world_start)
    goal = np.array(pr.p_world_handover) + obj.grasp_offset(True)
    h.reset(_obs(0.0, start, load=W, normal=12.0))
    t, p, t0, n = 0.0, start, None, 0
    while t < 1.0:
        t += 0.001
        c = h.step(_obs(t, p, load=W, normal=12.0, cues=("go",) if n == 0 else ()))
        n += 1
        if c.phase == "reach":
            t0 = t if t0 is None else t0
            p_mj, v_mj, _ = minimum_jerk(start, goal, pr.reach_duration_s, t - t0)
            np.testing.assert_array_equal(c.p_world_target, p_mj)
            np.testing.assert_array_equal(c.twist_target, np.r_[v_mj, 0.0, 0.0, 0.0])
        p = c.p_world_target  # a perfectly tracking arm: the spring never clips
    assert t0 == pytest.approx(0.101) and c.phase == "present"


def test_behaviour_holds_through_bad_samples_and_names_a_bad_quaternion() -> None:
    obj = get_object("bottle")
    pr = HumanParams(load_filter_s=0.0)
    h = SimulatedHuman(pr, Role.RECEIVER, obj=obj)
    p = np.array(pr.p_world_start)
    h.reset(_obs(0.0, p, load=2.0))
    assert h.felt_load_N == pytest.approx(2.0)
    nan_obs = _obs(0.01, p, load=math.nan, normal=math.nan, width=math.nan)
    nan_obs.object = TrackedPose(0.0, np.array([0.6, math.nan, 1.0]), Q_H.copy())
    c = h.step(nan_obs)  # a NaN sample is ignored: the last good estimate holds
    assert h.felt_load_N == pytest.approx(2.0) and c.signals["felt_load_N"] == pytest.approx(2.0)
    assert np.all(np.isfinite(c.p_world_target)) and c.phase == "wait"
    bad = _obs(0.02, p, obj=np.array([0.6, 0.0, 1.0]))
    bad.object.q_world = np.array([2.0, 0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="unit quaternion"):
        h.step(bad)


def test_bad_behaviour_params_raise_config_error() -> None:
    with pytest.raises(ConfigError, match="reach_duration_s"):
        HumanParams(reach_duration_s=-1.0)
    with pytest.raises(ConfigError, match="full_load_fraction"):
        HumanParams(full_load_fraction=1.5)
    with pytest.raises(ConfigError, match="q_world_hand"):
        HumanParams(q_world_hand=(1.0, 1.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="p_world_start"):
        HumanParams(p_world_start=(1.0, float("nan"), 0.9))
    with pytest.raises(ConfigError, match="grasp_force_N"):
        HumanParams(grasp_force_N=100.0)
    with pytest.raises(ConfigError, match="hand"):
        HumanParams(hand="soft")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="role"):
        SimulatedHuman(HumanParams(), "juggler", obj=get_object("bottle"))
    with pytest.raises(ConfigError, match="approach axis"):
        SimulatedHuman(
            HumanParams(q_world_hand=(1.0, 0.0, 0.0, 0.0)),
            "giver",
            obj=get_object("bottle"),
        )


# --------------------------------------------------------------------------- profiles


def test_sample_human_reproducible_per_seed_and_varied_across_seeds() -> None:
    a = sample_human("nominal", np.random.default_rng(0), Role.RECEIVER)
    b = sample_human("nominal", np.random.default_rng(0), "receiver")
    c = sample_human("nominal", np.random.default_rng(1), Role.RECEIVER)
    assert a == b
    assert a != c
    assert a.reach_duration_s != c.reach_duration_s


def test_sampled_parameters_lie_in_their_ranges() -> None:
    rng = np.random.default_rng(0)
    draws = [sample_human("nominal", rng, Role.GIVER) for _ in range(200)]

    def col(f):
        return np.array([f(p) for p in draws])

    ranges = {
        "stand": (col(lambda p: p.stand_distance_m), 1.0, 1.3),
        "start x": (col(lambda p: p.stand_distance_m - p.p_world_start[0]), 0.15, 0.25),
        "height": (col(lambda p: p.p_world_handover[2]), 0.9, 1.1),
        "reach": (col(lambda p: p.reach_duration_s), 0.6, 1.2),
        "delay": (col(lambda p: p.reaction_delay_s), 0.1, 0.3),
        "K": (col(lambda p: p.hand.stiffness_N_per_m), 200.0, 600.0),
        "K_rot": (col(lambda p: p.hand.rot_stiffness_Nm_per_rad), 5.0, 20.0),
        "k grip": (col(lambda p: p.grip_gain), 1.5, 3.0),
        "safety": (col(lambda p: p.safety_grip_s), 0.1, 0.2),
        "transfer": (col(lambda p: p.transfer_duration_s), 0.3, 0.5),
        "insist rate": (col(lambda p: p.insist_rate_N_s), 5.0, 15.0),
        "insist max": (col(lambda p: p.insist_max_N), 5.0, 15.0),
        "unload": (col(lambda p: p.unload_s), 0.3, 0.5),
    }
    for name, (x, lo, hi) in ranges.items():
        assert lo <= x.min() and x.max() <= hi, name
        assert x.max() - x.min() > 0.5 * (hi - lo), f"{name} barely varies"
    # The handover point sits between robot and person, near half the distance.
    ratio = col(lambda p: p.p_world_handover[0] / p.stand_distance_m)
    assert 0.45 <= ratio.min() and ratio.max() <= 0.55


def test_unknown_profile_lists_valid_ones() -> None:
    with pytest.raises(ConfigError) as err:
        sample_human("sleepy", np.random.default_rng(0), Role.GIVER)
    assert "nominal" in str(err.value)
    with pytest.raises(ConfigError, match="Generator"):
        sample_human("nominal", 0, Role.GIVER)  # type: ignore[arg-type]


def test_register_profile_adds_a_selectable_profile() -> None:
    def slow(rng: np.random.Generator, role: Role) -> HumanParams:
        return dataclasses.replace(sample_nominal(rng, role), reach_duration_s=2.0)

    try:
        register_profile("test-slow", slow, description="slow reacher")
        p = sample_human("test-slow", np.random.default_rng(3), Role.RECEIVER)
        assert p.reach_duration_s == 2.0
        with pytest.raises(ConfigError, match="exists"):
            register_profile("test-slow", slow, description="again")
        register_profile("test-slow", slow, description="again", replace=True)
        with pytest.raises(ConfigError, match="callable"):
            register_profile("test-bad", 3, description="x")  # type: ignore[arg-type]
    finally:
        HUMAN_PROFILES.pop("test-slow", None)


# --------------------------------------------------------------------------- two humans


@pytest.mark.slow
def test_two_simulated_humans_hand_over_a_bottle() -> None:
    """Human-to-human (the h2h world): the giver releases only once the receiver holds it."""
    from handoverkit.runner import RunOptions, run

    res = run(RunOptions(scenario="h2h", overrides={"seed": 0}, progress=False))
    tr, m = res.trial, res.metrics
    assert m["success"] is True and not tr.values("/truth/collision")[:, 0].any()

    def first(role: str, phase: str) -> float:
        s = tr.series(f"/{role}/phase")
        return float(s.t[list(s.values).index(phase)])

    # Phases in the expected order.
    g, r = "giver", "receiver"
    assert first(g, "reach") < first(g, "present") < first(g, "transfer")
    assert first(g, "transfer") < first(g, "release") < first(g, "retract")
    assert first(r, "reach") < first(r, "grasp") < first(r, "transfer")
    assert first(r, "transfer") < first(r, "retract")
    # The giver let go only after the receiver held it; both held it for a
    # human-like 0.2-1.5 s (seed 000 II-A: 300-500 ms of load transfer).
    t = tr.series("/truth/giver/contact").t
    both = (tr.values("/truth/giver/contact")[:, 0] > 0) & (
        tr.values("/truth/receiver/contact")[:, 0] > 0
    )
    t_both = t[np.flatnonzero(both)[0]]
    t_giver_off = m["giver_release_time_s"]
    assert 0.2 < t_giver_off - t_both < 1.5
    # The receiver holds it alone, lifted, carrying its weight.
    assert tr.values("/truth/receiver/contact")[-1, 0] == 1.0
    assert tr.values("/truth/giver/contact")[-1, 0] == 0.0
    assert tr.values("/truth/object/pose")[-1, 2] > 0.8
    f_r = tr.values("/truth/receiver/wrench")[-1, 2]
    assert f_r == pytest.approx(get_object("bottle").weight_N, rel=0.1)


# --------------------------------------------------------------------------- abort and toucher


def _drive_receiver(h: SimulatedHuman, p_obj: np.ndarray, t_end: float) -> list[tuple]:
    """Run a receiver against a scripted world without a simulator.

    The arm tracks its target perfectly; the object stays at ``p_obj``; the
    hand closes on it (opening 7 cm, pads pressing 5 N) when its grip comes
    on within 1 cm of the receiver grasp point, and holds it while the grip
    stays on, else it is open (11 cm); a holding hand's pads carry the
    feed-forward it lifts with.
    Returns ``(t, Command)`` for every tick.
    """
    goal = p_obj + h.obj.grasp_offset(False)
    dt = 1e-3
    t = 0.0
    p = np.array(h.params.p_world_start)
    h.reset(_obs(t, p))
    out: list[tuple] = []
    closed = False
    cues: tuple[str, ...] = ("go",)
    while t < t_end:
        t += dt
        width, normal, load = 0.11, 0.0, 0.0
        if closed:
            width, normal, load = 0.07, 5.0, out[-1][1].wrench_ff[2]
        c = h.step(_obs(t, p, obj=p_obj, cues=cues, width=width, normal=normal, load=load))
        cues = ()
        out.append((t, c))
        p = c.p_world_target.copy()
        closed = c.grip_force_N > 0.0 and (closed or np.linalg.norm(p - goal) < 0.01)
    return out


def _phase_runs(out: list[tuple]) -> list[tuple[str, float, float]]:
    """``(phase, first t, last t)`` for each run of one phase, in order."""
    runs: list[tuple[str, float, float]] = []
    for t, c in out:
        if runs and runs[-1][0] == c.phase:
            runs[-1] = (c.phase, runs[-1][1], t)
        else:
            runs.append((c.phase, t, t))
    return runs


def test_aborting_receiver_shares_lets_go_backs_off_then_takes_the_object() -> None:
    """Seed 004 Fig. 9: share the load, abort (open, move back, wait), grasp again, pull away."""
    obj = get_object("bottle")
    pr = HumanParams(
        reaction_delay_s=0.1,
        reach_duration_s=0.6,
        load_filter_s=0.0,
        abort_count=1,
        abort_share=0.6,
        abort_after_s=0.5,
        abort_withdraw_m=0.04,
        abort_wait_s=0.3,
    )
    h = SimulatedHuman(pr, Role.RECEIVER, obj=obj)
    p_obj = np.array([0.6, 0.0, 1.0])
    goal = p_obj + obj.grasp_offset(False)
    out = _drive_receiver(h, p_obj, 6.0)
    runs = _phase_runs(out)
    seq = [r[0] for r in runs]
    assert seq == [
        "wait", "reach", "grasp", "transfer", "abort",
        "reach", "grasp", "transfer", "retract", "done",
    ]  # fmt: skip
    W = obj.weight_N
    by = {i: [c for t, c in out if runs[i][1] <= t <= runs[i][2]] for i in range(len(runs))}
    # 1st transfer: shares abort_share of the weight by feed-forward, without raising the hand,
    # for its ramp plus abort_after_s.
    share = by[3]
    ff = np.array([c.wrench_ff[2] for c in share])
    assert ff.max() == pytest.approx(pr.load_compensation * pr.abort_share * W, rel=1e-6)
    assert all(c.grip_force_N > 0.0 for c in share)
    z = np.array([c.p_world_target[2] for c in share])
    np.testing.assert_allclose(z, goal[2], atol=1e-9)
    assert runs[3][2] - runs[3][1] == pytest.approx(
        pr.transfer_duration_s + pr.abort_after_s, abs=2e-3
    )
    # Abort: the hand is open throughout, carries nothing, moves back abort_withdraw_m away
    # from the partner (the receiver faces -x: back is +x) and waits there.
    ab = by[4]
    assert all(c.grip_force_N == 0.0 and c.wrench_ff[2] == 0.0 for c in ab)
    x = np.array([c.p_world_target[0] for c in ab])
    assert x.max() == pytest.approx(goal[0] + pr.abort_withdraw_m, abs=1e-6)
    at_back = [
        t for t, c in out if runs[4][1] <= t <= runs[4][2] and c.p_world_target[0] > x.max() - 1e-6
    ]
    assert at_back[-1] - at_back[0] >= pr.abort_wait_s - 2e-3
    # 2nd transfer: the whole weight, raising the hand; then it retracts with it (the pull).
    full = by[7]
    assert max(c.wrench_ff[2] for c in full) == pytest.approx(pr.load_compensation * W)
    assert full[-1].p_world_target[2] == pytest.approx(goal[2] + pr.raise_m, abs=1e-6)
    last = out[-1][1]
    assert last.phase == "done" and last.grip_force_N > 0.0
    np.testing.assert_allclose(last.p_world_target[:2], np.array(pr.p_world_start)[:2], atol=1e-9)
    # A nominal person in the same scripted world never aborts.
    nominal = _phase_runs(
        _drive_receiver(SimulatedHuman(HumanParams(), "receiver", obj=obj), p_obj, 4.0)
    )
    assert [r[0] for r in nominal] == ["wait", "reach", "grasp", "transfer", "retract", "done"]


def test_toucher_pokes_from_both_sides_and_brushes_before_it_grasps() -> None:
    obj = get_object("bottle")
    pr = HumanParams(
        reaction_delay_s=0.1,
        reach_duration_s=0.6,
        load_filter_s=0.0,
        touch_count=3,
        touch_dwell_s=0.2,
        touch_move_s=0.1,
        touch_press_m=0.01,
    )
    h = SimulatedHuman(pr, Role.RECEIVER, obj=obj)
    p_obj = np.array([0.6, 0.0, 1.0])
    goal = p_obj + obj.grasp_offset(False)
    out = _drive_receiver(h, p_obj, 5.0)
    runs = _phase_runs(out)
    assert [r[0] for r in runs] == [
        "wait",
        "reach",
        "touch",
        "grasp",
        "transfer",
        "retract",
        "done",
    ]
    touch = [c for t, c in out if c.phase == "touch"]
    # Three touches of move + dwell + move each, with the hand open.
    assert runs[2][2] - runs[2][1] == pytest.approx(3 * (2 * 0.1 + 0.2), abs=2e-3)
    assert all(c.grip_force_N == 0.0 and c.wrench_ff[2] == 0.0 for c in touch)
    off = np.array([c.p_world_target for c in touch]) - goal
    d = 0.5 * (0.11 - obj.grip_width_m) + pr.touch_press_m  # pad 1 cm inside the surface
    # A poke from each side along the closing axis (world y), and nothing along the approach.
    assert off[:, 1].max() == pytest.approx(d, abs=1e-6)
    assert off[:, 1].min() == pytest.approx(-d, abs=1e-6)
    np.testing.assert_allclose(off[:, 0], 0.0, atol=1e-9)
    # The brush: pressed on the + side, it sweeps 2 cm below to 2 cm above the grasp point.
    pressed = off[np.abs(off[:, 1] - d) < 1e-6]
    assert pressed[:, 2].min() == pytest.approx(-0.02, abs=1e-6)
    assert pressed[:, 2].max() == pytest.approx(0.02, abs=1e-6)
    # The pokes (before the brush) stay at the grasp height.
    first_two = off[: int(2 * 0.4 / 1e-3) - 5]
    np.testing.assert_allclose(first_two[:, 2], 0.0, atol=1e-9)
    # Then it grasps at the grasp point and takes the object as a nominal receiver does.
    grasp = [c for t, c in out if c.phase == "grasp"]
    np.testing.assert_allclose(grasp[0].p_world_target, goal, atol=1e-9)
    assert out[-1][1].phase == "done" and out[-1][1].grip_force_N > 0.0


def test_abort_and_touch_parameters_are_validated() -> None:
    assert HumanParams().abort_count == 0 and HumanParams().touch_count == 0  # nominal: off
    assert HumanParams(abort_count=np.int64(2)).abort_count == 2
    assert type(HumanParams(touch_count=np.int64(4)).touch_count) is int
    bad = [
        {"abort_count": -1},
        {"abort_count": 1.0},
        {"abort_count": True},
        {"abort_count": 6},
        {"touch_count": 21},
        {"abort_share": 0.0},
        {"abort_share": 1.2},
        {"abort_after_s": -0.1},
        {"abort_withdraw_m": 0.3},
        {"abort_wait_s": math.nan},
        {"touch_dwell_s": 6.0},
        {"touch_move_s": 0.0},
        {"touch_press_m": 0.06},
    ]
    for kw in bad:
        with pytest.raises(ConfigError, match=next(iter(kw))):
            HumanParams(**kw)  # type: ignore[arg-type]
