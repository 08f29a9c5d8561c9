"""The passing phase of seed 000 VI-4, sample by sample, on hand-built trials (issue 7).

"The time during which both parties are supporting the object", computed as
the samples with eps < alpha_g < 1 - eps while both hands touch it. Each trial
here is built from contact wrenches whose split is known, so every count is
known exactly; each one is also a case that the earlier definition (the span
from the last exit from the top of the band to the last exit from the band,
with a 0.5-each split for a hand that had let go) got wrong.
"""

from __future__ import annotations

import numpy as np
import pytest

from handoverkit.errors import ConfigError, InputError
from handoverkit.metrics import (
    FAILURES,
    compute_metrics,
    passing_phase,
    sample_durations,
    truth_split_series,
)
from handoverkit.trial import Trial

G = 9.81
MASS = 0.5
DT = 1e-3
EPS = 0.05


def ramp_down(n: int) -> np.ndarray:
    """``n`` samples of a load share going 1 -> 0, each between two thresholds.

    Sample ``j`` is ``1 - (j + 0.5) / n``: no sample sits on a band edge, so
    for ``eps = 0.05`` and ``n = 200`` exactly ``j = 10 .. 189`` (180 samples)
    are inside.
    """
    return 1.0 - (np.arange(n) + 0.5) / n


def build_trial(
    alpha: np.ndarray,
    giver_on: np.ndarray,
    receiver_on: np.ndarray,
    *,
    accel_z: np.ndarray | None = None,
    squeeze_N: np.ndarray | float = 0.0,
    meta: dict | None = None,
) -> Trial:
    """A trial at 1 kHz whose ground-truth split is known.

    The two hands hold the object with vertical forces that give the giver the
    share ``alpha`` of the weight (while both touch) and squeeze it with
    ``+-squeeze_N`` along x; a hand that does not touch applies nothing, and
    the other then carries ``m (g + accel_z)`` alone.
    """
    n = alpha.size
    t = np.arange(n) * DT
    a_z = np.zeros(n) if accel_z is None else accel_z
    total = MASS * (G + a_z)
    both = giver_on & receiver_on
    share_g = np.where(both, alpha, np.where(giver_on, 1.0, 0.0))
    squeeze = np.where(both, squeeze_N, 0.0)
    u_g = np.zeros((n, 6))
    u_r = np.zeros((n, 6))
    u_g[:, 2] = share_g * total
    u_r[:, 2] = np.where(receiver_on, (1.0 - share_g) * total, 0.0)
    u_g[:, 0], u_r[:, 0] = squeeze, -squeeze
    tr = Trial(
        meta={"object_mass_kg": MASS, "object_inertia_com": [1e-3, 1e-3, 5e-4], **(meta or {})}
    )
    accel = np.zeros((n, 6))
    accel[:, 2] = a_z
    pose = np.zeros((n, 7))
    pose[:, 2], pose[:, 3] = 1.0, 1.0
    tr.set_series("/truth/object/pose", t, pose)
    tr.set_series("/truth/object/twist", t, np.zeros((n, 6)))
    tr.set_series("/truth/object/accel", t, accel)
    tr.set_series("/truth/giver/wrench", t, u_g)
    tr.set_series("/truth/receiver/wrench", t, u_r)
    tr.set_series("/truth/giver/contact", t, giver_on.astype(float))
    tr.set_series("/truth/receiver/contact", t, receiver_on.astype(float))
    tr.set_series("/truth/ground/contact", t, np.zeros(n))
    tr.set_series("/truth/collision", t, np.zeros(n))
    return tr


def r2h_with_bump() -> tuple[Trial, dict[str, float]]:
    """Robot gives; after the release the object dips and is caught in the person's hand.

    0-1.0 s the robot holds alone; the person touches from 0.95 s; the load
    ramps over 200 samples from 1.0 s; the robot lets go at 1.22 s (its wrench
    and contact flag drop to 0). From 2.0 s the object accelerates down at
    3 m/s^2 for 0.1 s, then up (the person catches it). The robot's own
    estimate follows the truth and, in addition, dips to 0.9 for 30 samples at
    0.5 s while it carries the object alone (an arm acceleration).
    """
    n = 3000
    alpha = np.ones(n)
    alpha[1000:1200] = ramp_down(200)
    alpha[1200:] = 0.0
    t = np.arange(n) * DT
    giver_on = np.arange(n) < 1220
    receiver_on = np.arange(n) >= 950
    a_z = np.where((t >= 2.0) & (t < 2.1), -3.0, np.where((t >= 2.1) & (t < 2.2), 3.0, 0.0))
    tr = build_trial(
        alpha,
        giver_on,
        receiver_on,
        accel_z=a_z,
        squeeze_N=np.where(np.arange(n) == 1100, 7.0, np.where(np.arange(n) == 1002, 20.0, 2.0)),
        meta={
            "scenario": "r2h",
            "parties": {
                "giver": {"body": "panda", "kind": "robot", "name": "threshold"},
                "receiver": {"body": "human", "kind": "human", "name": "simulated-human"},
            },
        },
    )
    alpha_hat = alpha.copy()
    alpha_hat[500:530] = 0.9
    tr.set_series("/giver/signal/alpha_hat", t, alpha_hat)
    known = {
        "start": t[1010],
        "end": t[1189] + DT,
        "release": t[1220],
        "grasp": t[1010],  # the first sample where the person carries more than eps
    }
    return tr, known


def test_no_passing_after_the_release_even_when_the_object_dips() -> None:
    tr, known = r2h_with_bump()
    split = truth_split_series(tr)
    t = split.t
    dip = (t >= 2.0) & (t < 2.1)
    # Without contact-aware shares the empty-handed giver got 0.5 of the falling
    # object's motion force, alpha_g = 0.5 * 3 / 9.81 = 0.15: inside the band.
    assert EPS < 0.5 * 3.0 / G < 1.0 - EPS
    np.testing.assert_array_equal(split.alpha_g[t >= known["release"]], 0.0)
    np.testing.assert_array_equal(split.alpha_r[dip], 1.0)
    np.testing.assert_array_equal(split.u_int[t >= known["release"]], 0.0)
    m = compute_metrics(tr)
    assert m["passing_time_s"] == pytest.approx(180 * DT, abs=1e-12)
    assert m["passing_start_s"] == pytest.approx(known["start"], abs=1e-12)
    assert m["passing_end_s"] == pytest.approx(known["end"], abs=1e-12)
    assert m["giver_release_time_s"] == pytest.approx(known["release"], abs=1e-12)
    assert m["receiver_grasp_time_s"] == pytest.approx(known["grasp"], abs=1e-12)
    assert m["passing_start_s"] >= m["receiver_grasp_time_s"]
    assert m["passing_end_s"] <= m["giver_release_time_s"]
    assert m["failure"] is None
    # The internal force is that of exactly the counted samples: 2 N squeeze, one
    # 7 N sample inside, and a 20 N sample at alpha_g = 0.9975 (outside) left out.
    assert m["internal_force_max_N"] == pytest.approx(7.0, abs=1e-9)
    assert m["internal_force_mean_N"] == pytest.approx((179 * 2.0 + 7.0) / 180, abs=1e-9)
    assert m["internal_torque_mean_Nm"] == pytest.approx(0.0, abs=1e-12)
    # The robot's estimate is counted alone (it does not sense the partner's hand),
    # so its own transient at 0.5 s counts too: 180 + 30 samples.
    assert m["passing_time_sensed_s"] == pytest.approx(210 * DT, abs=1e-12)


def test_a_load_that_chatters_across_the_band_is_counted_sample_by_sample() -> None:
    n = 1000
    alpha = np.ones(n)
    alpha[400:460] = np.tile([0.97, 0.5], 30)  # 30 of 60 inside, across the top edge
    alpha[460:500] = 0.6  # 40 inside
    alpha[500:540] = np.tile([0.3, 0.02], 20)  # 20 of 40 inside, across the bottom edge
    alpha[540:] = 0.0
    idx = np.arange(n)
    tr = build_trial(alpha, idx < 600, idx >= 300, meta={"robot_role": "giver"})
    m = compute_metrics(tr)
    assert m["passing_time_s"] == pytest.approx(90 * DT, abs=1e-12)
    assert m["passing_start_s"] == pytest.approx(401 * DT, abs=1e-12)
    assert m["passing_end_s"] == pytest.approx(539 * DT, abs=1e-12)  # sample 538 + DT
    # The span between the first and the last counted sample is longer than the
    # count: the out-of-band samples in between are not passing time.
    assert m["passing_end_s"] - m["passing_start_s"] == pytest.approx(138 * DT, abs=1e-12)
    phase = truth_split_series(tr).passing_phase(EPS)
    assert phase.n_samples == 90
    assert np.sum(np.diff(phase.spans(), axis=1)) == pytest.approx(90 * DT, abs=1e-12)
    # Singles at 401, ..., 457; one run 459-500 (the last top one, the 40, the first
    # bottom one); singles at 502, ..., 538.
    assert len(phase.spans()) == 29 + 1 + 19


def test_r2h_known_answer_robot_giver() -> None:
    """Old and new meta say the same thing; both give the same, known, figures."""
    n = 2000
    idx = np.arange(n)
    alpha = np.ones(n)
    alpha[1000:1200] = ramp_down(200)
    alpha[1200:] = 0.0
    for meta in (
        {"robot_role": "giver"},
        {"parties": {"giver": {"kind": "robot"}, "receiver": {"kind": "human"}}},
    ):
        tr = build_trial(alpha, idx < 1250, idx >= 900, squeeze_N=3.0, meta=meta)
        tr.set_series("/giver/signal/alpha_hat", idx * DT, alpha)
        m = compute_metrics(tr)
        assert m["passing_time_s"] == pytest.approx(0.180, abs=1e-12)
        assert m["passing_time_sensed_s"] == pytest.approx(0.180, abs=1e-12)
        assert (m["passing_start_s"], m["passing_end_s"]) == pytest.approx((1.010, 1.190))
        assert m["receiver_grasp_time_s"] <= m["passing_start_s"]
        assert m["passing_end_s"] <= m["giver_release_time_s"] == pytest.approx(1.250)
        assert m["internal_force_mean_N"] == pytest.approx(3.0, abs=1e-9)
        assert m["success"] is True


def test_h2r_known_answer_human_giver_who_takes_the_load_back_once() -> None:
    """The person gives, takes most of the load back, then lets it go fast.

    100 samples in the band (alpha_g 0.94 -> 0.6), 50 back at the top (1.0),
    then 5 samples on the way down to 0: 105 samples of passing. The earlier
    definition started at the last exit from the top and so reported only the
    final 5 (the 1.7 ms-for-74-ms error of the h2r trials).
    """
    n = 1500
    idx = np.arange(n)
    alpha = np.ones(n)
    alpha[500:600] = np.linspace(0.94, 0.6, 100)
    alpha[600:650] = 1.0
    alpha[650:655] = [0.8, 0.6, 0.4, 0.2, 0.1]
    alpha[655:] = 0.0
    meta = {
        "scenario": "h2r",
        "parties": {
            "giver": {"body": "human", "kind": "human", "name": "simulated-human"},
            "receiver": {"body": "panda", "kind": "robot", "name": "threshold"},
        },
    }
    tr = build_trial(alpha, idx < 700, idx >= 450, squeeze_N=1.5, meta=meta)
    tr.set_series("/receiver/signal/alpha_hat", idx * DT, 1.0 - alpha)  # the robot's own share
    m = compute_metrics(tr)
    assert m["passing_time_s"] == pytest.approx(105 * DT, abs=1e-12)
    assert m["passing_time_sensed_s"] == pytest.approx(105 * DT, abs=1e-12)
    assert m["passing_start_s"] == pytest.approx(0.500, abs=1e-12)
    assert m["passing_end_s"] == pytest.approx(0.655, abs=1e-12)
    assert m["receiver_grasp_time_s"] <= m["passing_start_s"]
    assert m["passing_end_s"] <= m["giver_release_time_s"] == pytest.approx(0.700)
    assert m["internal_force_max_N"] == pytest.approx(1.5, abs=1e-9)


# --------------------------------------------------------------------------- outcomes


def _outcome_trial(giver_end: bool, receiver_end: bool, receiver_ever: bool = True) -> Trial:
    n = 1000
    idx = np.arange(n)
    alpha = np.ones(n)
    alpha[400:600] = ramp_down(200) * 0.5 + 0.5  # to 0.5: a tug of war
    giver_on = idx < 900 if not giver_end else np.ones(n, dtype=bool)
    if receiver_ever:
        receiver_on = idx >= 300 if receiver_end else (idx >= 300) & (idx < 800)
    else:
        receiver_on = np.zeros(n, dtype=bool)
    tr = build_trial(alpha, giver_on, receiver_on, meta={"end_reason": "timeout"})
    return tr


@pytest.mark.parametrize(
    ("giver_end", "receiver_end", "receiver_ever", "failure"),
    [
        (True, True, True, "stalemate"),  # both hold when time runs out
        (True, False, False, "timeout"),  # the receiver never took hold
        (True, False, True, "timeout"),  # it took hold and let go again
        (False, True, True, None),  # the receiver holds alone: success
    ],
)
def test_stalemate_and_timeout_from_the_contacts_at_the_end(
    giver_end: bool, receiver_end: bool, receiver_ever: bool, failure: str | None
) -> None:
    m = compute_metrics(_outcome_trial(giver_end, receiver_end, receiver_ever))
    assert m["failure"] == failure
    assert m["success"] is (failure is None)
    assert m["failure"] in FAILURES


# --------------------------------------------------------------------------- pairings


def _two_party_trial(giver_kind: str, receiver_kind: str) -> Trial:
    n = 1000
    idx = np.arange(n)
    t = idx * DT
    alpha = np.ones(n)
    alpha[400:600] = ramp_down(200)
    alpha[600:] = 0.0
    meta = {
        "parties": {
            "giver": {"body": "g", "kind": giver_kind, "name": "x"},
            "receiver": {"body": "r", "kind": receiver_kind, "name": "y"},
        }
    }
    tr = build_trial(alpha, idx < 650, idx >= 300, meta=meta)
    # Both roles record everything a robot records; only robot roles may be read.
    for role, step, peak in (("giver", 10.0, 4.0), ("receiver", 30.0, 9.0)):
        tr.set_series(f"/{role}/step_us", t, np.full(n, step) + (idx % 2))
        f = np.zeros((n, 6))
        f[500, 2] = peak
        tr.set_series(f"/{role}/ft/wrench", t, f)
        twist = np.zeros((n, 6))
        twist[(100 if role == "giver" else 200) :, 0] = 0.1
        tr.set_series(f"/{role}/ee/twist", t, twist)
    hat_g = alpha.copy()
    hat_g[100:110] = 0.5  # a transient only the giver's estimate has: tells the two apart
    tr.set_series("/giver/signal/alpha_hat", t, hat_g)
    tr.set_series("/receiver/signal/alpha_hat", t, 1.0 - alpha)
    return tr


def test_two_robots_read_the_giver_estimate_and_pool_the_robot_figures() -> None:
    m = compute_metrics(_two_party_trial("robot", "robot"))
    assert m["passing_time_s"] == pytest.approx(180 * DT, abs=1e-12)
    assert m["passing_time_sensed_s"] == pytest.approx(190 * DT, abs=1e-12)  # giver's
    assert m["controller_step_us_median"] == pytest.approx(20.5)  # 10/11 and 30/31 pooled
    assert m["controller_step_us_p99"] == pytest.approx(31.0)
    assert m["peak_wrist_force_N"] == pytest.approx(9.0)  # the larger of the two
    assert m["total_time_s"] == pytest.approx(0.650 - 0.100)  # from the first robot's motion


def test_human_giver_robot_receiver_reads_one_minus_the_receiver_estimate() -> None:
    m = compute_metrics(_two_party_trial("human", "robot"))
    assert m["passing_time_sensed_s"] == pytest.approx(180 * DT, abs=1e-12)
    assert m["controller_step_us_median"] == pytest.approx(30.5)  # the robot's only
    assert m["peak_wrist_force_N"] == pytest.approx(9.0)
    assert m["total_time_s"] == pytest.approx(0.650 - 0.200)


def test_two_humans_have_no_robot_figures() -> None:
    m = compute_metrics(_two_party_trial("human", "human"))
    assert m["passing_time_s"] == pytest.approx(180 * DT, abs=1e-12)
    for key in (
        "passing_time_sensed_s",
        "internal_force_mean_sensed_N",
        "controller_step_us_median",
        "controller_step_us_p99",
        "peak_wrist_force_N",
    ):
        assert m[key] is None, key
    assert m["total_time_s"] == pytest.approx(0.650 - 0.100)  # the first person to move


def test_parties_helpers_and_malformed_meta() -> None:
    from handoverkit.metrics import party_kinds, robot_role_of, robot_roles

    both = {"parties": {"giver": {"kind": "robot"}, "receiver": {"kind": "robot"}}}
    assert robot_roles(both) == ("giver", "receiver") and robot_role_of(both) is None
    assert robot_roles({"robot_role": "receiver"}) == ("receiver",)
    assert robot_role_of({"robot_role": "receiver"}) == "receiver"
    assert party_kinds({"robot_role": "giver"}) == {"giver": "robot", "receiver": "human"}
    assert robot_roles({}) == () and party_kinds({}) == {}
    for bad in (
        {"parties": ["giver", "receiver"]},
        {"parties": {"giver": {"kind": "robot"}}},
        {"parties": {"giver": {"kind": "cyborg"}, "receiver": {"kind": "human"}}},
    ):
        with pytest.raises(InputError, match="parties"):
            robot_roles(bad)
    tr = build_trial(np.ones(10), np.ones(10, dtype=bool), np.zeros(10, dtype=bool))
    tr.meta["parties"] = "r2h"
    with pytest.raises(InputError, match="parties"):
        compute_metrics(tr)


# --------------------------------------------------------------------------- building blocks


def test_passing_phase_counts_samples_and_needs_both_hands() -> None:
    t = np.arange(8) * 0.1
    a = np.array([1.0, 0.5, 0.5, np.nan, 0.5, 0.5, 0.0, 0.5])
    on_g = np.array([1, 1, 1, 1, 1, 0, 0, 0], dtype=float)  # 1.0/0.0 like the topics
    on_r = np.ones(8, dtype=bool)
    phase = passing_phase(t, a, EPS, touching_g=on_g, touching_r=on_r)
    np.testing.assert_array_equal(phase.mask, [0, 1, 1, 0, 1, 0, 0, 0])
    assert phase.duration_s == pytest.approx(0.3)
    assert (phase.start_s, phase.end_s) == pytest.approx((0.1, 0.5))
    np.testing.assert_allclose(phase.spans(), [[0.1, 0.3], [0.4, 0.5]])
    band_only = passing_phase(t, a, EPS)
    assert band_only.n_samples == 5
    none = passing_phase(t, np.ones(8), EPS)
    assert (none.duration_s, none.start_s, none.end_s) == (None, None, None)
    assert none.spans().shape == (0, 2)


def test_sample_durations() -> None:
    np.testing.assert_allclose(sample_durations([0.0, 0.1, 0.3, 0.4]), [0.1, 0.2, 0.1, 0.1])
    np.testing.assert_array_equal(sample_durations([2.0]), [0.0])
    assert sample_durations([]).shape == (0,)


def test_passing_phase_rejects_bad_input() -> None:
    t = np.arange(4) * 0.1
    with pytest.raises(ConfigError, match="eps"):
        passing_phase(t, np.ones(4), 0.5)
    with pytest.raises(InputError, match="samples"):
        passing_phase(t, np.ones(3))
    with pytest.raises(InputError, match="increasing"):
        passing_phase(np.array([0.0, 0.2, 0.1, 0.3]), np.ones(4))
    with pytest.raises(InputError, match="finite"):
        passing_phase(np.array([0.0, np.nan, 0.2, 0.3]), np.ones(4))
    with pytest.raises(InputError, match=r"touching_r.*\(4,\)"):
        passing_phase(t, np.ones(4), touching_r=np.ones(5, dtype=bool))


def test_truth_split_rejects_a_wrench_topic_of_the_wrong_width() -> None:
    tr = build_trial(np.ones(10), np.ones(10, dtype=bool), np.zeros(10, dtype=bool))
    tr.set_series("/truth/receiver/wrench", np.arange(10) * DT, np.zeros((10, 3)))
    with pytest.raises(InputError, match=r"receiver/wrench.*6"):
        compute_metrics(tr)
