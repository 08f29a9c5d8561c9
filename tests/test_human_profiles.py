"""The ``abort`` and ``toucher`` partners (issue 10, seed 004 Fig. 9), and the robustness
partners ``late``, ``hasty`` and ``firm`` (issue 8): draws and whole trials."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from handoverkit.human import HUMAN_PROFILES, sample_human
from handoverkit.party import Role
from handoverkit.runner import RunOptions, run

_ABORT = ("abort_count", "abort_share", "abort_after_s", "abort_withdraw_m", "abort_wait_s")
_TOUCH = ("touch_count", "touch_dwell_s", "touch_move_s", "touch_press_m")


# The robustness partners (issue 8): field -> documented range.
_LATE = {
    "reaction_delay_s": (0.6, 1.2),
    "reach_duration_s": (1.4, 2.0),
    "transfer_duration_s": (0.8, 1.2),
    "unload_s": (0.8, 1.2),
    "retract_duration_s": (1.2, 1.6),
    "insist_rate_N_s": (2.0, 4.0),
}
_HASTY = {
    "reaction_delay_s": (0.05, 0.1),
    "reach_duration_s": (0.35, 0.5),
    "transfer_duration_s": (0.1, 0.2),
    "full_load_hold_s": (0.02, 0.05),
    "retract_duration_s": (0.3, 0.4),
    "unload_s": (0.1, 0.2),
    "insist_rate_N_s": (30.0, 50.0),
    "insist_max_N": (15.0, 25.0),
}
_FIRM = {
    "grip_offset_N": (6.0, 10.0),
    "grip_gain": (4.0, 6.0),
    "grasp_force_N": (8.0, 12.0),
    "grip_margin": (2.5, 3.0),
}
_ROBUST = {"late": _LATE, "hasty": _HASTY, "firm": _FIRM}


@pytest.mark.parametrize(
    ("profile", "names"),
    [("abort", _ABORT), ("toucher", _TOUCH), *((k, tuple(v)) for k, v in _ROBUST.items())],
)
def test_profile_is_the_nominal_person_with_a_few_fields_replaced(profile, names) -> None:
    assert profile in HUMAN_PROFILES and HUMAN_PROFILES[profile].description
    for seed in range(5):
        for role in Role:
            nominal = sample_human("nominal", np.random.default_rng(seed), role)
            p = sample_human(profile, np.random.default_rng(seed), role)
            assert p == dataclasses.replace(nominal, **{n: getattr(p, n) for n in names})
            assert p != nominal


def test_profile_draws_lie_in_their_documented_ranges() -> None:
    rng = np.random.default_rng(0)
    a = [sample_human("abort", rng, Role.RECEIVER) for _ in range(200)]
    t = [sample_human("toucher", rng, Role.RECEIVER) for _ in range(200)]
    assert {p.abort_count for p in a} == {1} and {p.touch_count for p in a} == {0}
    assert {p.touch_count for p in t} == {3, 4, 5} and {p.abort_count for p in t} == {0}
    ranges = {
        "abort_share": (a, 0.55, 0.8),
        "abort_after_s": (a, 1.0, 2.0),
        "abort_withdraw_m": (a, 0.03, 0.06),
        "abort_wait_s": (a, 1.0, 2.0),
        "touch_dwell_s": (t, 0.3, 0.6),
        "touch_move_s": (t, 0.25, 0.4),
        "touch_press_m": (t, 0.005, 0.015),
    }
    for name, (draws, lo, hi) in ranges.items():
        x = np.array([getattr(p, name) for p in draws])
        assert lo <= x.min() and x.max() <= hi, name
        assert x.max() - x.min() > 0.5 * (hi - lo), f"{name} barely varies"


@pytest.mark.parametrize("profile", sorted(_ROBUST))
def test_robustness_profiles_lie_outside_the_nominal_ranges_as_documented(profile) -> None:
    rng = np.random.default_rng(1)
    draws = [sample_human(profile, rng, Role.RECEIVER) for _ in range(200)]
    for name, (lo, hi) in _ROBUST[profile].items():
        x = np.array([getattr(p, name) for p in draws])
        assert lo <= x.min() and x.max() <= hi, name
        assert x.max() - x.min() > 0.5 * (hi - lo), f"{name} barely varies"


def _r2h(profile: str, seed: int = 0):
    opts = RunOptions(
        scenario="r2h", overrides={"seed": seed, "human_profile": profile}, progress=False
    )
    return run(opts)


def _runs(tr, topic: str) -> list[tuple[str, float]]:
    """``(phase, start time)`` of each run of one phase on a phase topic."""
    s = tr.series(topic)
    vals = list(s.values)
    return [(v, float(s.t[i])) for i, v in enumerate(vals) if i == 0 or vals[i - 1] != v]


def _intervals(on: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """``(start, end)`` of each run of True."""
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
    return [(float(t[a]), float(t[b - 1])) for a, b in zip(edges[::2], edges[1::2], strict=True)]


@pytest.mark.slow
def test_threshold_giver_against_an_aborting_receiver() -> None:
    res = _r2h("abort")
    tr, m = res.trial, res.metrics
    runs = _runs(tr, "/receiver/phase")
    assert [p for p, _ in runs] == [
        "wait", "reach", "grasp", "transfer", "abort",
        "reach", "grasp", "transfer", "retract",
    ]  # fmt: skip
    t_share, t_abort, t_take = runs[3][1], runs[4][1], runs[7][1]
    # What physically happens: the person held the object, let go of it (its hand off
    # the object for the wait), then held it again until the end.
    t = tr.series("/truth/receiver/contact").t
    held = _intervals(tr.values("/truth/receiver/contact")[:, 0] > 0, t)
    assert len(held) == 2
    assert held[0][0] < t_share and t_abort <= held[0][1] < runs[5][1]
    assert runs[5][1] < held[1][0] <= t_take and held[1][1] == pytest.approx(t[-1])
    # While it shared, the robot felt part of the load go (its sensed share fell well
    # below 1) but not below its 0.2 threshold: it held on through the abort.
    alpha = tr.values("/giver/signal/alpha_hat")[:, 0]
    ta = tr.series("/giver/signal/alpha_hat").t
    sharing = (ta > t_share + 0.6) & (ta < t_abort)
    assert 0.2 < np.nanmax(alpha[sharing]) < 0.75
    assert np.all(tr.values("/truth/giver/contact")[(t >= t_share) & (t <= t_take), 0] > 0)
    # The robot let go only once the person took the whole load the second time.
    assert m["giver_release_time_s"] > t_take
    assert m["success"] is True and m["failure"] is None
    assert tr.values("/truth/object/pose")[-1, 2] > 0.5


@pytest.mark.slow
def test_threshold_giver_against_a_toucher() -> None:
    res = _r2h("toucher")
    tr, m = res.trial, res.metrics
    runs = _runs(tr, "/receiver/phase")
    assert [p for p, _ in runs] == ["wait", "reach", "touch", "grasp", "transfer", "retract"]
    t_touch, t_grasp = runs[2][1], runs[3][1]
    t = tr.series("/truth/receiver/contact").t
    on = tr.values("/truth/receiver/contact")[:, 0] > 0
    held = _intervals(on, t)
    # The hand touched the object, and left it, several times before its final hold.
    before = [iv for iv in held if iv[1] < t_grasp]
    assert len(before) >= 3 and before[0][0] >= t_touch
    assert held[-1][0] >= t_grasp - 0.05 and held[-1][1] == pytest.approx(t[-1])
    # From both sides: the object felt the receiver push along +y and along -y.
    f_y = tr.values("/truth/receiver/wrench")[:, 1]
    touching = (t >= t_touch) & (t < t_grasp)
    assert f_y[touching].max() > 1.0 and f_y[touching].min() < -1.0
    # The robot did not let go on a touch: it held until the person had grasped.
    assert np.all(tr.values("/truth/giver/contact")[(t >= t_touch) & (t <= t_grasp), 0] > 0)
    assert m["giver_release_time_s"] > t_grasp
    assert m["success"] is True and m["failure"] is None
