"""The threshold baseline's phase machine, driven by hand-made observations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.controllers import ControllerContext
from handoverkit.controllers.threshold import ThresholdController, ThresholdParams
from handoverkit.errors import ConfigError
from handoverkit.hands import HandParams
from handoverkit.mechanics import GRAVITY
from handoverkit.motion.target_shaper import TargetShaper
from handoverkit.objects import get_object
from handoverkit.party import Observation, Role, TrackedPose
from handoverkit.scenario import Q_WORLD_ROBOT_HAND

HAND = HandParams.wsg50()
BOTTLE = get_object("bottle")
Q = np.array(Q_WORLD_ROBOT_HAND)
M_HAND = HAND.mass_kg  # the whole hand, fingers included (HandParams.mass_kg)


def _ctx(role: Role) -> ControllerContext:
    return ControllerContext(
        role=role,
        object=BOTTLE,
        hand=HAND,
        dt_s=0.001,
        start_pos=np.array([0.35, 0.0, 0.95]),
        start_quat=Q,
        retract_pos=np.array([0.3, 0.0, 0.95]),
    )


def _ft(load_share: float, in_hand: bool = True) -> np.ndarray:
    """F/T reading (tool on arm, sensor frame = world here) for a share of the bottle's weight."""
    f = M_HAND * GRAVITY + (load_share * BOTTLE.mass_kg * GRAVITY if in_hand else 0.0)
    w = np.zeros(6)
    w[:3] = f
    return w


def _obs(t, p, wrench, partner=None, fn=(20.0, 20.0), width=0.07, cues=()):
    return Observation(
        t_s=t,
        p_world_ee=np.asarray(p, dtype=float),
        q_world_ee=Q,
        twist_world_ee=np.zeros(6),
        wrench_ft=wrench,
        q_world_ft=np.array([1.0, 0, 0, 0]),
        p_world_ft=np.asarray(p, dtype=float),
        gripper_width_m=width,
        finger_normal_N=np.asarray(fn, dtype=float),
        finger_tangential_N=np.zeros(2),
        partner=partner,
        cues=cues,
    )


def _calibrated_giver():
    c = ThresholdController(_ctx(Role.GIVER))
    p = np.array([0.35, 0.0, 0.95])
    c.reset(_obs(0.0, p, _ft(1.0)))
    t = 0.0
    for k in range(400):
        t = k * 0.001
        c.step(_obs(t, p, _ft(1.0), cues=("calibrate",) if k == 0 else ()))
    c.step(_obs(t + 0.001, p, _ft(1.0), cues=("go",)))
    return c, p, t + 0.001


def _hand_at(t: float, p) -> TrackedPose:
    return TrackedPose(
        stamp_s=t, p_world=np.asarray(p, dtype=float), q_world=np.array([1.0, 0, 0, 0])
    )


def test_giver_waits_holding_then_opens_below_the_threshold():
    c, p, t = _calibrated_giver()
    assert c.phase == "approach"
    human = np.array([0.70, 0.0, 0.88])  # a still hand: the prediction is the hand
    cmd = None
    for k in range(1, 3000):
        tk = t + k * 0.001
        partner = _hand_at(tk - 0.01, human) if k % 8 == 0 or k == 1 else None
        cmd = c.step(_obs(tk, cmd.p_world_target if cmd else p, _ft(1.0), partner))
        if c.phase == "wait":
            break
    assert c.phase == "wait" and cmd.grip_force_N == pytest.approx(20.0)
    # It stopped 0.1 m short of the predicted handover point (seed 000 VI-3).
    p_ho = human + (np.array(BOTTLE.grasp_offset_giver) - np.array(BOTTLE.grasp_offset_receiver))
    assert np.linalg.norm(cmd.p_world_target - p_ho) == pytest.approx(0.10, abs=0.015)
    here = cmd.p_world_target
    # Load share 0.5: still holding. Below 0.2: open, open-loop.
    for k in range(200):
        cmd = c.step(_obs(tk + 0.001 * (k + 1), here, _ft(0.5)))
    assert c.phase == "wait" and cmd.grip_force_N > 0
    for k in range(200):
        cmd = c.step(_obs(tk + 0.2 + 0.001 * (k + 1), here, _ft(0.1)))
    assert c.phase == "release" and cmd.grip_force_N == 0.0


def test_bad_samples_never_open_the_hand():
    c, p, t = _calibrated_giver()
    c.phase = "wait"  # stopped at the handover pose
    nan = np.full(6, np.nan)
    for k in range(500):
        cmd = c.step(_obs(t + 0.001 * (k + 1), p, nan if k % 2 else None))
    assert c.phase == "wait" and cmd.grip_force_N == pytest.approx(20.0)
    assert cmd.signals["ft_bad_samples"] == 500


def test_an_empty_or_bad_finger_sample_reads_as_missing():
    # A hand reporting no pads, or a NaN pad, must not raise inside the loop: the
    # receiver's contact tests (NaN compares False) then wait for a good sample.
    from handoverkit.controllers.threshold import _finger_range

    for fn in (np.array([]), np.array([math.nan, 1.0]), None):
        lo, hi = _finger_range(fn)
        assert math.isnan(lo) and math.isnan(hi)
    assert _finger_range(np.array([2.0, 5.0])) == (2.0, 5.0)


def test_receiver_reopens_after_closing_on_nothing():
    c = ThresholdController(_ctx(Role.RECEIVER))
    p = np.array([0.35, 0.0, 0.95])
    c.reset(_obs(0.0, p, _ft(0.0, False), fn=(0, 0), width=0.11))
    for k in range(300):
        c.step(
            _obs(
                k * 0.001,
                p,
                _ft(0.0, False),
                fn=(0, 0),
                width=0.11,
                cues=("calibrate",) if k == 0 else (),
            )
        )
    c.step(_obs(0.3, p, _ft(0.0, False), fn=(0, 0), width=0.11, cues=("go",)))
    c.phase = "close"
    c._t_phase = 0.3
    c._grip = 20.0
    # The fingers close fully without touching anything: a miss.
    cmd = c.step(_obs(0.35, p, _ft(0.0, False), fn=(0, 0), width=0.01))
    assert c.phase == "reopen" and cmd.grip_force_N == 0.0
    cmd = c.step(_obs(0.60, p, _ft(0.0, False), fn=(0, 0), width=0.11))
    assert c.phase == "approach" and c._n_retries == 1


@pytest.mark.parametrize(
    "field,value",
    [("release_alpha", 1.2), ("grip_force_N", -1.0), ("stiffness", (1.0, 2.0)), ("stall_s", -1)],
)
def test_bad_params_are_config_errors(field, value):
    with pytest.raises(ConfigError, match=field):
        ThresholdParams(**{field: value})


# --------------------------------------------------------------------------- compiled kernels

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)


@needs_numba
def test_target_shaper_kernel_equals_the_numpy_reference():
    """Goal jumps (the acceleration limit), far goals (the speed limit), noisy goals and a
    goal held still until it is reached."""
    rng = np.random.default_rng(0)
    p0 = np.array([0.35, 0.0, 0.95])
    fast, ref = (TargetShaper(p0, max_speed_mps=0.35, compiled=c) for c in (True, False))
    assert fast.compiled and not ref.compiled
    goal = p0.copy()
    n_accel = n_speed = 0
    for k in range(7000):
        if k < 3000 and k % 500 == 0:
            goal = p0 + rng.normal(0.0, 0.3, 3)  # a jump
        noisy = goal + rng.normal(0.0, 1e-3, 3) if k < 3000 else goal
        v_before = ref.v.copy()
        a = fast.step(noisy, 0.001)
        b = ref.step(noisy, 0.001)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-12, atol=1e-15)
        n_speed += np.linalg.norm(b[1]) > 0.35 - 1e-9
        n_accel += np.linalg.norm(b[1] - v_before) / 0.001 > 2.0 - 1e-6
    assert n_speed > 100 and n_accel > 100
    assert np.linalg.norm(fast.v) < 1e-3 and np.linalg.norm(fast.p - goal) < 1e-3
    # A goal that is not a (3,) float array takes the reference code.
    p = fast.p.copy()
    out = fast.step([0.3, 0.0, 0.9], 0.001)[0]
    np.testing.assert_allclose(out, ref.step(np.array([0.3, 0.0, 0.9]), 0.001)[0], rtol=1e-12)
    assert not np.array_equal(p, out)


def _commands_agree(a, b) -> None:
    np.testing.assert_allclose(a.p_world_target, b.p_world_target, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.twist_target, b.twist_target, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(a.q_world_target, b.q_world_target)
    np.testing.assert_array_equal(a.stiffness, b.stiffness)
    assert (a.grip_force_N, a.phase) == (b.grip_force_N, b.phase)
    assert a.signals.keys() == b.signals.keys()
    for key, v in a.signals.items():
        assert v == pytest.approx(b.signals[key], rel=1e-10, abs=1e-12), key


@needs_numba
def test_compiled_giver_commands_equal_the_reference():
    """A whole giver trial on hand-made observations (noisy F/T with NaN samples, a
    moving partner hand at 120 Hz): every command of the compiled controller equals
    the reference's, through calibrate, approach, wait, release and retract."""
    rng = np.random.default_rng(1)
    fast, ref = (ThresholdController(_ctx(Role.GIVER), compiled=c) for c in (True, False))
    p = np.array([0.35, 0.0, 0.95])
    for c in (fast, ref):
        c.reset(_obs(0.0, p, _ft(1.0)))
    human0, human1 = np.array([1.1, 0.1, 0.80]), np.array([0.70, 0.0, 0.88])
    phases = set()
    here = p
    for k in range(4000):
        t = k * 0.001
        cues = ("calibrate",) if k == 0 else ("go",) if k == 400 else ()
        share = 1.0 if k < 2500 else max(0.0, 1.0 - (k - 2500) / 400)
        wrench = _ft(share) + rng.normal(0.0, 0.05, 6)
        if k % 97 == 0:
            wrench[2] = np.nan
        partner = None
        if k >= 400 and k % 8 == 0:
            s = min(1.0, (k - 400) / 1000)
            hand = human0 + (human1 - human0) * s + rng.normal(0.0, 1e-3, 3)
            partner = _hand_at(t - 0.01, hand)
        obs = _obs(t, here, wrench, partner, cues=cues)
        a, b = fast.step(obs), ref.step(obs)
        _commands_agree(a, b)
        here = b.p_world_target
        phases.add(b.phase)
    assert phases == {"calibrate", "approach", "wait", "release", "retract"}


@needs_numba
def test_compiled_receiver_commands_equal_the_reference():
    """A receiver trial: approach a partner hand, close on a wrist-force bump, a miss,
    reopen, approach again, close on finger contact and pull."""
    rng = np.random.default_rng(2)
    fast, ref = (ThresholdController(_ctx(Role.RECEIVER), compiled=c) for c in (True, False))
    p = np.array([0.35, 0.0, 0.95])
    for c in (fast, ref):
        c.reset(_obs(0.0, p, _ft(0.0, False), fn=(0, 0), width=0.11))
    human = np.array([0.62, 0.02, 0.90])
    phases = []
    here, width, fn = p, 0.11, (0.0, 0.0)
    for k in range(4000):
        t = k * 0.001
        cues = ("calibrate",) if k == 0 else ("go",) if k == 300 else ()
        partner = _hand_at(t - 0.01, human + rng.normal(0.0, 1e-3, 3)) if k % 8 == 0 else None
        phase = ref.phase
        wrench = _ft(0.0, False) + rng.normal(0.0, 0.05, 6)
        if phase == "close":
            width = max(0.0, width - 0.0002)  # closing on nothing: a miss
            if ref._n_retries:
                fn, width = (20.0, 20.0), 0.07  # the second try grasps
        elif phase == "reopen":
            width = min(0.11, width + 0.0005)
        elif phase == "approach" and ref._n_retries and ref._final:
            fn = (2.0, 1.0)  # fingers touch the object
        obs = _obs(t, here, wrench, partner, fn=fn, width=width, cues=cues)
        obs.twist_world_ee = np.r_[rng.normal(0.0, 0.02, 3), 0.0, 0.0, 0.0]
        a, b = fast.step(obs), ref.step(obs)
        _commands_agree(a, b)
        here = b.p_world_target
        if not phases or phases[-1] != b.phase:
            phases.append(b.phase)
    assert phases[:2] == ["calibrate", "approach"] and "pull" in phases
    assert "reopen" in phases


@needs_numba
def test_the_warm_up_compiles_every_kernel_the_loop_calls():
    """After jit.warm_up() a trial adds no specialisation (a new one would compile or
    load inside the loop, milliseconds on one tick): every argument type is fixed."""
    from handoverkit.estimation import handover_pose, load_share
    from handoverkit.motion import target_shaper

    kernels = [
        handover_pose._fit_rollout_kernel,
        handover_pose._closest_kernel,
        load_share._update_kernel,
        target_shaper._step_kernel,
    ]
    jit.warm_up()
    assert all(len(k.signatures) == 1 for k in kernels)
    c, p, t = _calibrated_giver()
    ro = np.array([0.70, 0.0, 0.88])
    ro.flags.writeable = False  # read-only and strided inputs must not matter
    strided = np.zeros((6, 2))
    strided[:, 0] = _ft(1.0)
    for k in range(1, 400):
        partner = _hand_at(t + k * 0.001 - 0.01, ro) if k % 8 == 0 else None
        obs = _obs(t + k * 0.001, p, strided[:, 0], partner)
        obs.p_world_ee.flags.writeable = False
        c.step(obs)
    assert c._predictor.n_samples >= 24
    assert [len(k.signatures) for k in kernels] == [1, 1, 1, 1]


def test_moving_with_the_object_does_not_read_as_a_lost_load():
    """Accelerating downward at 3 m/s^2 unloads the wrist like a partner taking the object.

    The sensor reads the hand and the object accelerating, ``(m_h + m_o)(g - a)``.
    Uncompensated, the estimate would fall to (6.81 m_o - 3 m_h) / (9.81 m_o) =
    0.03 and the giver would drop the bottle. The controller differentiates its
    own twist and the estimator removes the hand's inertial force; the
    object's motion wrench opposes its support here, so eq. 6 clamps its
    share to 0 and eq. 7 gives 1 - 3 / 9.81 = 0.69 (seed 000's split as written),
    well above the 0.2 release threshold.
    """
    c, p, t = _calibrated_giver()
    a_z = -3.0
    v_z = 0.0
    alphas = []
    for _ in range(1, 200):
        t += 0.001
        v_z += a_z * 0.001
        obs = _obs(t, p, _ft(1.0) * (1.0 + a_z / 9.81))
        obs.twist_world_ee = np.array([0.0, 0.0, v_z, 0.0, 0.0, 0.0])
        alphas.append(c.step(obs).signals["alpha_hat"])
    assert alphas[-1] == pytest.approx(1.0 - 3.0 / 9.81, abs=0.03)
    assert c.phase != "release"


def test_a_receiver_takes_the_load_before_it_pulls():
    c = ThresholdController(_ctx(Role.RECEIVER))
    p = np.array([0.6, 0.0, 0.95])
    c.reset(_obs(0.0, p, _ft(0.0, in_hand=False), fn=(0.0, 0.0), width=0.11))
    c.phase, c._t_phase, c._grip = "close", 1.0, 20.0
    cmd = c.step(_obs(1.0, p, _ft(0.0, in_hand=False), fn=(20.0, 20.0)))
    assert c.phase == "take" and cmd.wrench_ff[2] == pytest.approx(0.0, abs=1e-12)
    half = c.step(_obs(1.15, p, _ft(0.0, in_hand=False), fn=(20.0, 20.0)))
    weight = BOTTLE.mass_kg * 9.81
    assert half.wrench_ff[2] == pytest.approx(0.5 * weight, rel=1e-9)
    assert c._goal[2] == pytest.approx(p[2] + ThresholdParams().raise_m)
    c.step(_obs(1.3, p, _ft(0.0, in_hand=False), fn=(20.0, 20.0)))
    assert c.phase == "pull"
    full = c.step(_obs(1.31, p, _ft(0.0, in_hand=False), fn=(20.0, 20.0)))
    assert full.wrench_ff[2] == pytest.approx(weight, rel=1e-9)
