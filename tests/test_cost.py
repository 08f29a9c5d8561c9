"""Seed 001's roll-out cost (eq. 18): hand-built trials with known answers, the demonstration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handoverkit.errors import ConfigError, InputError
from handoverkit.learning.cost import (
    ROLLOUT_HOLD_S,
    CostReferences,
    CostWeights,
    cost_terms,
    external_wrench,
    references_from_demonstration,
    rollout_cost,
    rollout_end_s,
)
from handoverkit.mechanics import GRAVITY
from handoverkit.spatial import matrix_from_quat, quat_from_axis_angle
from handoverkit.trial import Trial

_HAND = {"mass_kg": 1.0, "com_m": [0.0, 0.0, 0.0], "yaw_rad": 0.0, "tcp_z_m": 0.1}


def _still_hand(tr: Trial, role: str, t: np.ndarray) -> None:
    """The hand of ``role`` held still with the TCP axes on the world's."""
    tr.meta.setdefault("parties", {})[role] = {"kind": "robot", "hand": dict(_HAND)}
    pose = np.tile([0.4, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0], (len(t), 1))
    tr.set_series(f"/{role}/ee/pose", t, pose)
    tr.set_series(f"/{role}/ee/twist", t, np.zeros((len(t), 6)))


def test_the_weights_and_the_reference_time_are_table_1s():
    w = CostWeights()
    assert (w.w_c, w.w_s, w.w_t, w.w_F, w.w_tau) == (0.35, 0.1, 0.3, 0.2, 0.05)
    assert CostReferences().t_ref_s == 7.639
    with pytest.raises(ConfigError, match=r"CostWeights\.w_F"):
        CostWeights(w_F=-1.0)
    with pytest.raises(ConfigError, match="wrench_ref"):
        CostReferences(wrench_ref=(1.0, 0.0, 1.0, 1.0, 1.0, 1.0))


def _trial(wrench_after: float, torque_after: float, n_after: int = 100) -> Trial:
    """Both arms hold still (bias 5 N, 2 N m) until go at 1 s, then deviate by a constant."""
    tr = Trial(meta={"t_go_s": 1.0, "t_calibrate_s": 0.5, "sim_time_s": 2.0})
    t = 0.5 + 0.001 * np.arange(500 + n_after)  # 1 kHz, as recorded
    for role in ("giver", "receiver"):
        w = np.full((len(t), 6), 5.0)
        w[500:, 2] += wrench_after  # only f_z changes
        tau = np.full((len(t), 7), 2.0)
        tau[500:, 0] += torque_after  # only joint 1
        tr.set_series(f"/{role}/ft/wrench", t, w)
        tr.set_series(f"/{role}/joint/effort", t, tau)
        _still_hand(tr, role, t)
    return tr


def test_the_external_wrench_removes_the_hands_weight_and_inertia():
    """A hand of 1.2 kg, CoM off the sensor, yawed on the flange, turned and accelerating.

    The F/T reads the hand's gravity and inertia and an external force on it;
    :func:`external_wrench` must return the external force (world frame) and
    its moment about the sensor, nothing of the hand.
    """
    m_h, com, yaw = 1.2, np.array([0.01, -0.02, 0.04]), 0.5
    hand = {"mass_kg": m_h, "com_m": com.tolist(), "yaw_rad": yaw, "tcp_z_m": 0.12}
    tr = Trial(meta={"t_go_s": 0.1, "parties": {"giver": {"kind": "robot", "hand": hand}}})
    t = 0.001 * np.arange(400)
    a = np.array([3.0, -1.0, 2.0])  # m/s^2, constant
    twist = np.zeros((len(t), 6))
    twist[:, :3] = np.outer(t, a)
    q_tcp = quat_from_axis_angle([0.3, -0.6, 0.2])
    tr.set_series("/giver/ee/twist", t, twist)
    tr.set_series("/giver/ee/pose", t, np.tile([0.0, 0.0, 1.0, *q_tcp], (len(t), 1)))
    c, s = np.cos(yaw), np.sin(yaw)
    R_ft = matrix_from_quat(q_tcp) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])
    f_ext = np.array([0.5, 1.0, -2.94])
    r_com = R_ft @ (np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ com)  # world, from the sensor
    # Newton-Euler on the hand: the reading is what the hand side exerts on the arm side.
    f_read = m_h * (GRAVITY - a) + f_ext
    tau_read = np.cross(r_com, m_h * (GRAVITY - a)) + np.array([0.0, 0.1, 0.0])
    reading = np.concatenate([R_ft.T @ f_read, R_ft.T @ tau_read])
    tr.set_series("/giver/ft/wrench", t[1:], np.tile(reading, (len(t) - 1, 1)))
    t_f, w = external_wrench(tr, "giver")
    assert np.array_equal(t_f, t[1:])
    np.testing.assert_allclose(w[20:-20, :3], np.tile(f_ext, (len(t) - 41, 1)), atol=1e-9)
    np.testing.assert_allclose(w[20:-20, 3:], np.tile([0.0, 0.1, 0.0], (len(t) - 41, 1)), atol=1e-9)
    del tr.meta["parties"]["giver"]["hand"]
    with pytest.raises(InputError, match="'hand' model"):
        external_wrench(tr, "giver")


def test_the_sums_are_the_squared_deviations_from_the_still_hold_over_the_references():
    tr = _trial(wrench_after=2.0, torque_after=3.0)
    refs = CostReferences(t_ref_s=2.0, wrench_ref=(1, 1, 4, 1, 1, 1), torque_ref=(6,) + (1,) * 6)
    metrics = {"success": True, "giver_release_time_s": 2.0}
    c = cost_terms(tr, metrics, 2.0, refs)
    # 2 arms x 100 samples x (2 / 4)^2 and 2 x 100 x (3 / 6)^2
    assert c == pytest.approx(
        {"failure": 0.0, "speed": math.exp(-1.0), "time": 0.5, "wrench": 50.0, "torque": 50.0}
    )
    failed = cost_terms(tr, {"success": False, "giver_release_time_s": None}, 1.0, refs)
    assert failed["failure"] == 1.0 and failed["speed"] == 1.0
    assert failed["time"] == pytest.approx((2.0 - 1.0) / 2.0)  # scored at the trial's end
    j, parts = rollout_cost(tr, metrics, 2.0, refs)
    assert j == pytest.approx(0.1 * math.exp(-1.0) + 0.3 * 0.5 + 0.2 * 50.0 + 0.05 * 50.0)
    assert sum(parts.values()) == pytest.approx(j)


def test_references_from_a_demonstration_score_it_at_one():
    demo = _trial(wrench_after=2.0, torque_after=3.0)
    refs = references_from_demonstration(demo, t_ref_s=1.0)
    c = cost_terms(demo, {"success": True, "giver_release_time_s": 2.0}, 1.0, refs)
    assert c["wrench"] == pytest.approx(1.0) and c["torque"] == pytest.approx(1.0)
    # Seed 001 Table 2: the demonstration costs 0.65 (0.1 + 0.3 + 0.2 + 0.05).
    assert rollout_cost(demo, {"success": True, "giver_release_time_s": 2.0}, 1.0, refs)[
        0
    ] == pytest.approx(0.65)
    twice = _trial(wrench_after=4.0, torque_after=3.0)
    assert cost_terms(twice, {"success": True}, 1.0, refs)["wrench"] == pytest.approx(4.0)


def test_a_trial_without_the_arms_signals_is_a_clear_error():
    tr = Trial(meta={"t_go_s": 1.0, "parties": {"giver": {"kind": "robot", "hand": _HAND}}})
    with pytest.raises(InputError, match="ft/wrench"):
        cost_terms(tr, {"success": True}, 1.0, CostReferences())


def test_the_sums_end_where_a_default_trial_ends():
    from handoverkit.scenario import ScenarioConfig

    assert ROLLOUT_HOLD_S == ScenarioConfig().hold_after_s == 0.8
    meta = {"t_go_s": 1.0, "sim_time_s": 12.0, "giver_last_contact_s": 8.0}
    assert rollout_end_s(Trial(meta={**meta, "end_reason": "complete"})) == pytest.approx(8.8)
    assert rollout_end_s(Trial(meta={**meta, "end_reason": "timeout"})) == 12.0
    tr = _trial(wrench_after=2.0, torque_after=3.0, n_after=300)
    tr.meta.update(end_reason="complete", giver_last_contact_s=1.0, sim_time_s=1.3)
    refs = CostReferences(t_ref_s=2.0)
    c = cost_terms(tr, {"success": True, "giver_release_time_s": 1.0}, 1.0, refs)
    assert c["wrench"] == pytest.approx(2 * 300 * 4.0)  # to 1.0 + 0.8 s: all 300 samples
    tr.meta["giver_last_contact_s"] = 0.2  # the sums stop at 1.0 s: "go" itself
    assert cost_terms(tr, {"success": True}, 1.0, refs)["wrench"] == pytest.approx(2 * 4.0)


def test_the_simulated_demonstration_costs_what_table_2_says():
    """The packaged references are the seed-0 demonstration's; with them it costs 0.65."""
    from handoverkit.learning.compare import packaged_references
    from handoverkit.learning.policy import demonstration_trial
    from handoverkit.metrics import compute_metrics
    from handoverkit.runner import RunOptions, run

    recorded = demonstration_trial(seed=0)  # recorded for 3 s after the release
    refs = references_from_demonstration(recorded, t_ref_s=7.639)
    packaged = packaged_references()
    assert packaged.t_ref_s == refs.t_ref_s
    # The compiled kernels and the numpy references agree to rounding; over this 11 s
    # contact-rich trial that grows to a few 1e-5 (HANDOVERKIT_JIT=0): 1e-3 is the bound.
    np.testing.assert_allclose(packaged.wrench_ref, refs.wrench_ref, rtol=1e-3)
    np.testing.assert_allclose(packaged.torque_ref, refs.torque_ref, rtol=1e-3)
    res = run(  # the same demonstration as a default trial: ends 0.8 s after the release
        RunOptions(
            scenario="r2r",
            overrides={"seed": 0, "controller": "r2r-demo", "object": "hammer"},
            progress=False,
        )
    )
    assert res.trial.meta["sim_time_s"] < recorded.meta["sim_time_s"] - 1.0
    j, parts = rollout_cost(res.trial, compute_metrics(res.trial), 1.0, packaged)
    assert parts["wrench"] == pytest.approx(0.2, rel=1e-4)
    assert parts["torque"] == pytest.approx(0.05, rel=1e-4)
    assert j == pytest.approx(0.65, abs=0.005)  # the release lags its command by a few ms
