"""Metrics on hand-built trials whose answers are known (seed 000 VI-4, issue 3 section 7)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from handoverkit.errors import ConfigError
from handoverkit.metrics import (
    FAILURES,
    METRIC_KEYS,
    compute_metrics,
    internal_wrench_series,
    load_share_series,
    passing_phase,
    sensed_load_share_series,
)
from handoverkit.trial import Trial

G = 9.81
MASS = 0.5
DT = 1e-3


def alpha_ramp(t: np.ndarray, t0: float = 1.0, t1: float = 1.5) -> np.ndarray:
    """Giver load share: 1 before t0, linear to 0 at t1, 0 after."""
    return np.clip(1.0 - (t - t0) / (t1 - t0), 0.0, 1.0)


def handover_trial(
    *,
    squeeze_N: float = 5.0,
    accel_z: float = 0.0,
    t_end: float = 2.0,
    release_s: float = 1.6,
    robot_role: str = "giver",
) -> Trial:
    """A successful handover at 1 kHz with known answers.

    alpha_g ramps 1 -> 0 over [1.0, 1.5] s; both hands squeeze the object with
    +-``squeeze_N`` along x from 0.9 s until the giver lets go at ``release_s``;
    the object accelerates upward at ``accel_z`` (both support it). The robot
    (giver) starts moving at 0.2 s.
    """
    t = np.arange(round(t_end / DT) + 1) * DT
    n = t.size
    a = alpha_ramp(t)
    load = MASS * (G + accel_z)  # vertical force the two parties provide together
    squeeze = np.where((t >= 0.9) & (t < release_s), squeeze_N, 0.0)
    u_g = np.zeros((n, 6))
    u_r = np.zeros((n, 6))
    u_g[:, 0], u_r[:, 0] = squeeze, -squeeze
    u_g[:, 2], u_r[:, 2] = a * load, (1.0 - a) * load
    giver_on = t < release_s
    receiver_on = t >= 0.9
    tr = Trial(
        meta={
            "seed": 7,
            "scenario": "r2h",
            "controller": "threshold",
            "object": "bottle",
            "robot_role": robot_role,
            "object_mass_kg": MASS,
            "object_inertia_com": [1e-3, 1e-3, 5e-4],
            "wall_time_s": 0.5,
        }
    )
    pose = np.zeros((n, 7))
    pose[:, 2] = 1.0
    pose[:, 3] = 1.0
    tr.set_series("/truth/object/pose", t, pose)
    tr.set_series("/truth/object/twist", t, np.zeros((n, 6)))
    accel = np.zeros((n, 6))
    accel[:, 2] = accel_z
    tr.set_series("/truth/object/accel", t, accel)
    tr.set_series("/truth/giver/wrench", t, u_g)
    tr.set_series("/truth/receiver/wrench", t, u_r)
    tr.set_series("/truth/giver/contact", t, giver_on.astype(float))
    tr.set_series("/truth/receiver/contact", t, receiver_on.astype(float))
    tr.set_series("/truth/ground/contact", t, np.zeros(n))
    tr.set_series("/truth/collision", t, np.zeros(n))
    tr.set_series("/truth/giver/object_in_hand", t, np.tile([0.0, 0.0, 0.02], (n, 1)))
    for role in ("giver", "receiver"):
        twist = np.zeros((n, 6))
        if role == "giver":
            twist[(t >= 0.2) & (t < 1.0), 0] = 0.1
        else:
            twist[(t >= 0.4) & (t < 0.9), 1] = -0.2
        tr.set_series(f"/{role}/ee/twist", t, twist)
        tr.set_series(f"/{role}/grip/force_cmd", t, np.full(n, 10.0))
        tr.set_series(f"/{role}/grip/force", t, np.full(n, 9.5))
    robot_alpha = a if robot_role == "giver" else 1.0 - a
    tr.set_series(f"/{robot_role}/signal/alpha_hat", t, robot_alpha)
    return tr


# --------------------------------------------------------------------------- passing phase


def test_linear_ramp_passing_time_is_the_band_duration() -> None:
    t = np.arange(0, 3.0, DT)
    phase = passing_phase(t, alpha_ramp(t), 0.05)
    # A ramp 1 -> 0 over 1.0-1.5 s is inside the band from 1.025 to 1.475 s.
    assert phase.duration_s == pytest.approx(0.45, abs=DT)
    assert phase.start_s == pytest.approx(1.025, abs=1.5 * DT)  # the first sample inside
    assert phase.end_s == pytest.approx(1.475, abs=1.5 * DT)  # the end of the last one


@pytest.mark.parametrize("eps", [0.02, 0.1, 0.25])
def test_random_ramps_give_their_band_duration(eps: float) -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        dt = rng.uniform(2e-4, 5e-3)
        t = np.arange(0.0, 4.0, dt)
        t0, dur = rng.uniform(0.5, 1.5), rng.uniform(0.2, 1.5)
        phase = passing_phase(t, alpha_ramp(t, t0, t0 + dur), eps)
        assert phase.duration_s == pytest.approx((1 - 2 * eps) * dur, abs=dt)


# --------------------------------------------------------------------------- ground truth


def test_load_share_series_recovers_the_ramp() -> None:
    tr = handover_trial()
    t, a = load_share_series(tr)
    np.testing.assert_allclose(a, alpha_ramp(t), atol=1e-12)


@pytest.mark.parametrize("accel_z", [0.0, 2.0])
def test_squeeze_is_the_internal_force(accel_z: float) -> None:
    m = compute_metrics(handover_trial(squeeze_N=5.0, accel_z=accel_z))
    if accel_z == 0.0:  # with motion, eq. 6-7 move part of the load into beta
        assert m["passing_time_s"] == pytest.approx(0.45, abs=DT)
    assert m["passing_time_s"] is not None
    assert m["internal_force_mean_N"] == pytest.approx(5.0, abs=1e-9)
    assert m["internal_force_max_N"] == pytest.approx(5.0, abs=1e-9)
    assert m["internal_torque_mean_Nm"] == pytest.approx(0.0, abs=1e-12)


def test_no_squeeze_no_internal_force() -> None:
    tr = handover_trial(squeeze_N=0.0, accel_z=1.5)
    _, u_int = internal_wrench_series(tr)
    assert np.abs(u_int).max() < 1e-9
    assert compute_metrics(tr)["internal_force_max_N"] == pytest.approx(0.0, abs=1e-9)


def test_successful_handover_times() -> None:
    m = compute_metrics(handover_trial())
    assert m["success"] is True
    assert m["failure"] is None
    assert m["giver_release_time_s"] == pytest.approx(1.6)
    # The receiver carries more than eps of the load once alpha_g < 0.95, i.e. t > 1.025 s.
    assert m["receiver_grasp_time_s"] == pytest.approx(1.025, abs=1.5 * DT)
    assert m["total_time_s"] == pytest.approx(1.6 - 0.2)
    assert m["sim_time_s"] == pytest.approx(2.0)
    assert m["wall_time_s"] == 0.5
    assert m["real_time_factor"] == pytest.approx(4.0)
    assert (m["seed"], m["scenario"], m["controller"], m["object"]) == (
        7,
        "r2h",
        "threshold",
        "bottle",
    )
    assert list(m) == list(METRIC_KEYS)


@pytest.mark.parametrize("robot_role", ["giver", "receiver"])
def test_sensed_passing_time_from_robot_alpha_hat(robot_role: str) -> None:
    tr = handover_trial(robot_role=robot_role)
    t, a_g = sensed_load_share_series(tr)
    np.testing.assert_allclose(a_g, alpha_ramp(t), atol=1e-12)
    m = compute_metrics(tr)
    # The estimate is counted sample by sample: the 0.45 s band of the ramp, to a sample.
    assert m["passing_time_sensed_s"] == pytest.approx(0.45, abs=1.5 * DT)
    assert m["internal_force_mean_sensed_N"] is None  # no f_int_hat signal recorded


def test_sensed_internal_force_signal() -> None:
    tr = handover_trial()
    t = tr.series("/truth/giver/wrench").t
    tr.set_series("/giver/signal/f_int_hat", t, np.where((t > 1.1) & (t < 1.2), 8.0, 2.0))
    # A spike while the estimate is out of the band (before the ramp) does not count.
    tr.set_series(
        "/giver/signal/f_int_hat",
        t,
        np.where((t > 1.1) & (t < 1.2), 8.0, np.where((t > 0.5) & (t < 0.6), 30.0, 2.0)),
    )
    m = compute_metrics(tr)
    assert m["internal_force_max_sensed_N"] == pytest.approx(8.0)
    a = alpha_ramp(t)
    in_band = (a > 0.05) & (a < 0.95)
    n_spike = np.sum((t > 1.1) & (t < 1.2))
    expected = (8.0 * n_spike + 2.0 * (in_band.sum() - n_spike)) / in_band.sum()
    assert m["internal_force_mean_sensed_N"] == pytest.approx(expected, rel=1e-12)


# --------------------------------------------------------------------------- failures


def drop_trial(
    *, with_ground: bool = True, with_contacts: bool = True, floor_z: float = 0.05
) -> Trial:
    """The giver opens at 1.0 s with nobody there; the object falls from 1 m to the floor."""
    t = np.arange(0, 2.0 + DT / 2, DT)
    n = t.size
    tr = Trial(meta={"robot_role": "giver", "object_mass_kg": MASS, "end_reason": "done"})
    fall = np.maximum(t - 1.0, 0.0)
    z = np.maximum(1.0 - 0.5 * G * fall**2, floor_z)
    pose = np.zeros((n, 7))
    pose[:, 2], pose[:, 3] = z, 1.0
    accel = np.zeros((n, 6))
    accel[(t >= 1.0) & (z > floor_z), 2] = -G
    u_g = np.zeros((n, 6))
    u_g[t < 1.0, 2] = MASS * G
    tr.set_series("/truth/object/pose", t, pose)
    tr.set_series("/truth/object/accel", t, accel)
    tr.set_series("/truth/giver/wrench", t, u_g)
    tr.set_series("/truth/receiver/wrench", t, np.zeros((n, 6)))
    if with_contacts:
        tr.set_series("/truth/giver/contact", t, (t < 1.0).astype(float))
        tr.set_series("/truth/receiver/contact", t, np.zeros(n))
    if with_ground:
        tr.set_series("/truth/ground/contact", t, (z <= floor_z).astype(float))
    return tr


def test_drop_on_the_floor() -> None:
    tr = drop_trial()
    m = compute_metrics(tr)
    assert m["failure"] == "drop"
    assert m["success"] is False
    # Nobody shared the load: the free fall is not a passing phase.
    assert m["passing_time_s"] is None
    assert m["internal_force_mean_N"] is None
    t, a = load_share_series(tr)
    assert np.all(a[t < 1.0] == 1.0)
    assert np.all(np.isnan(a[t >= 1.0]))
    _, u_int = internal_wrench_series(tr)
    assert np.all(np.isnan(u_int[t >= 1.0])) and np.all(u_int[t < 1.0] == 0.0)
    assert m["receiver_grasp_time_s"] is None
    assert m["giver_release_time_s"] == pytest.approx(1.0)


def test_free_fall_has_no_load_share_without_contact_topics() -> None:
    tr = drop_trial(with_contacts=False)
    t, a = load_share_series(tr)
    assert np.all(a[t < 1.0] == 1.0)
    assert np.all(np.isnan(a[t >= 1.0]))  # nobody pushes it up
    m = compute_metrics(tr)
    assert m["failure"] == "drop" and m["passing_time_s"] is None


def test_drop_detected_from_the_fall_alone() -> None:
    assert compute_metrics(drop_trial(with_ground=False))["failure"] == "drop"
    # A short free flight (0.1 m, below drop_fall_m) is not a drop; nobody holds it: timeout.
    m = compute_metrics(drop_trial(with_ground=False, floor_z=0.9))
    assert m["failure"] == "timeout"
    assert (
        compute_metrics(drop_trial(with_ground=False, floor_z=0.9), drop_fall_m=0.05)["failure"]
        == "drop"
    )


def test_collision_and_earliest_failure_wins() -> None:
    tr = handover_trial()
    t = tr.series("/truth/collision").t
    tr.set_series("/truth/collision", t, (t >= 0.5).astype(float))
    assert compute_metrics(tr)["failure"] == "collision"
    tr.set_series("/truth/ground/contact", t, (t >= 1.2).astype(float))
    assert compute_metrics(tr)["failure"] == "collision"  # collision at 0.5 s came first
    tr.set_series("/truth/ground/contact", t, (t >= 0.3).astype(float))
    assert compute_metrics(tr)["failure"] == "drop"


def test_stalemate_when_both_still_hold_at_the_end() -> None:
    tr = handover_trial(release_s=10.0)  # the receiver holds, but the giver never lets go
    tr.meta["end_reason"] = "timeout"  # what the world loop says in both cases
    m = compute_metrics(tr)
    assert m["failure"] == "stalemate"
    assert m["giver_release_time_s"] is None
    assert m["total_time_s"] is None


def test_timeout_when_the_receiver_never_takes_it() -> None:
    tr = handover_trial(release_s=10.0)
    t = tr.series("/truth/receiver/contact").t
    tr.set_series("/truth/receiver/contact", t, np.zeros(t.size))
    tr.set_series("/truth/receiver/wrench", t, np.zeros((t.size, 6)))
    m = compute_metrics(tr)
    assert m["failure"] == "timeout"
    assert m["passing_time_s"] is None  # alone, the giver carries everything: alpha_g = 1


def test_timeout_from_meta_without_contact_topics() -> None:
    tr = Trial(meta={"end_reason": "timeout"})
    tr.set_series("/truth/collision", np.arange(3.0), np.zeros(3))
    assert compute_metrics(tr)["failure"] == "timeout"
    tr.meta["end_reason"] = "done"
    assert compute_metrics(tr)["failure"] is None


# --------------------------------------------------------------------------- other metrics


def test_step_us_statistics() -> None:
    tr = handover_trial()
    tr.set_series("/giver/step_us", np.arange(100) * DT, np.arange(1.0, 101.0))
    tr.set_series("/receiver/step_us", np.arange(100) * DT, np.full(100, 1e6))  # not the robot
    m = compute_metrics(tr)
    assert m["controller_step_us_median"] == pytest.approx(50.5)
    assert m["controller_step_us_p99"] == pytest.approx(99.01)


def test_slip_in_the_giver_grasp() -> None:
    tr = handover_trial()
    s = tr.series("/truth/giver/object_in_hand")
    t, p = s.t, np.array(s.values)
    p[:, 1] += np.clip((t - 1.0) / 0.4, 0.0, 1.0) * 0.003  # 3 mm slip over [1.0, 1.4] s
    p[t >= 1.6, 1] += 0.1  # after the release the object is simply elsewhere
    tr.set_series("/truth/giver/object_in_hand", t, p)
    assert compute_metrics(tr)["object_slip_mm"] == pytest.approx(3.0, abs=1e-9)


def test_peak_wrist_force_is_tared_at_the_start() -> None:
    tr = handover_trial()
    t = tr.series("/truth/giver/wrench").t
    f = np.tile([0.3, -0.2, 5.0, 0.01, 0.02, 0.0], (t.size, 1))
    # Zero-mean noise in the tare window: the first sample alone would bias the tare by 0.1 N.
    f[:50, 2] += np.where(np.arange(50) % 2 == 0, 0.1, -0.1)
    f[(t >= 1.0) & (t < 1.5), 2] -= 4.0
    f[(t >= 1.2) & (t < 1.3), 0] += 3.0
    f[1500, :] = np.nan  # a sample the sensor marked bad
    tr.set_series("/giver/ft/wrench", t, f)
    assert compute_metrics(tr)["peak_wrist_force_N"] == pytest.approx(5.0, abs=1e-9)


def test_robot_role_may_be_a_role_enum() -> None:
    from handoverkit.party import Role

    tr = handover_trial()
    tr.meta["robot_role"] = Role.GIVER
    assert compute_metrics(tr)["passing_time_sensed_s"] == pytest.approx(0.45, abs=1.5 * DT)


def test_metrics_are_json_without_nan() -> None:
    for tr in (handover_trial(), drop_trial(), Trial()):
        m = compute_metrics(tr)
        text = json.dumps(m, allow_nan=False)
        assert json.loads(text) == m
        assert set(m) == set(METRIC_KEYS)
        assert m["failure"] in FAILURES


def test_empty_trial_is_all_none_but_outcome() -> None:
    m = compute_metrics(Trial())
    assert m["success"] is False and m["failure"] == "timeout"  # no evidence of success
    assert all(m[k] is None for k in METRIC_KEYS if k not in ("success", "failure"))


def test_bad_parameters() -> None:
    with pytest.raises(ConfigError, match="eps_alpha"):
        compute_metrics(handover_trial(), eps_alpha=0.0)
    with pytest.raises(ConfigError, match="drop_fall_m"):
        compute_metrics(handover_trial(), drop_fall_m=-1.0)
