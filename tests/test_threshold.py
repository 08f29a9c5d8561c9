"""The threshold baseline's phase machine, driven by hand-made observations."""

from __future__ import annotations

import numpy as np
import pytest

from handoverkit.controllers import ControllerContext
from handoverkit.controllers.threshold import ThresholdController, ThresholdParams
from handoverkit.errors import ConfigError
from handoverkit.mechanics import GRAVITY
from handoverkit.objects import get_object
from handoverkit.party import Observation, Role, TrackedPose
from handoverkit.scenario import Q_WORLD_ROBOT_HAND
from handoverkit.sim.panda import HandParams

HAND = HandParams.wsg50()
BOTTLE = get_object("bottle")
Q = np.array(Q_WORLD_ROBOT_HAND)
M_HAND = HAND.mass_kg + 2 * HAND.finger_mass_kg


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
