"""The ``mover`` giver (seed 004 II-B, Fig. 6-7): it moves the object randomly while it
presents it, within bounds, and holds still once it feels the partner take hold."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from handoverkit.errors import ConfigError
from handoverkit.human import HUMAN_PROFILES, HumanParams, SimulatedHuman, sample_human
from handoverkit.human.behaviour import (
    MOVER_BAND_HZ,
    MOVER_COMPONENTS,
    MoverSignal,
    mover_clock,
)
from handoverkit.objects import get_object
from handoverkit.party import Command, Observation, Role, TrackedPose
from handoverkit.runner import RunOptions, run
from handoverkit.spatial import matrix_from_quat, quat_conj, quat_error, quat_mul

_MOVER = (
    "mover_amplitude_m",
    "mover_speed_mps",
    "mover_rot_amplitude_rad",
    "mover_ang_speed_rad_s",
    "mover_ramp_in_s",
    "mover_ramp_out_s",
    "mover_seed",
)
_DT = SimulatedHuman.period_s  # the person decides at 200 Hz


def _mover(seed: int = 0, **kw: object) -> HumanParams:
    """A mover giver drawn from the profile, with ``load_filter_s = 0`` and overrides."""
    p = sample_human("mover", np.random.default_rng(seed), Role.GIVER)
    return dataclasses.replace(p, load_filter_s=0.0, **kw)


# --------------------------------------------------------------------------- parameters


def test_mover_defaults_and_profile_ranges_are_pinned() -> None:
    d = HumanParams()
    assert [getattr(d, n) for n in _MOVER] == [0.0, 0.0, 0.0, 0.0, 0.5, 0.3, 0]
    assert not d.mover_on
    assert MOVER_COMPONENTS == 3 and MOVER_BAND_HZ == (0.1, 0.5)
    rng = np.random.default_rng(7)
    draws = [sample_human("mover", rng, Role.GIVER) for _ in range(300)]
    assert all(p.mover_on for p in draws)
    assert {(p.mover_ramp_in_s, p.mover_ramp_out_s) for p in draws} == {(0.5, 0.3)}
    assert len({p.mover_seed for p in draws}) == len(draws)
    ranges = {
        "mover_amplitude_m": (0.03, 0.06),
        "mover_speed_mps": (0.05, 0.10),
        "mover_rot_amplitude_rad": (math.radians(5.0), math.radians(15.0)),
        "mover_ang_speed_rad_s": (0.2, 0.4),
    }
    for name, (lo, hi) in ranges.items():
        x = np.array([getattr(p, name) for p in draws])
        assert lo <= x.min() and x.max() <= hi, name
        assert x.max() - x.min() > 0.8 * (hi - lo), f"{name} barely varies"


def test_mover_is_the_nominal_person_with_only_the_mover_fields_replaced() -> None:
    for seed in range(5):
        for role in Role:
            nominal = sample_human("nominal", np.random.default_rng(seed), role)
            p = sample_human("mover", np.random.default_rng(seed), role)
            assert p == dataclasses.replace(nominal, **{n: getattr(p, n) for n in _MOVER})
            assert p.mover_on and not nominal.mover_on


@pytest.mark.parametrize("profile", sorted(set(HUMAN_PROFILES) - {"mover"}))
def test_every_other_profile_has_the_mover_off(profile) -> None:
    for seed in range(5):
        for role in Role:
            p = sample_human(profile, np.random.default_rng(seed), role)
            assert not p.mover_on, (profile, seed, role)
            assert (p.mover_amplitude_m, p.mover_speed_mps) == (0.0, 0.0)
            assert (p.mover_rot_amplitude_rad, p.mover_ang_speed_rad_s) == (0.0, 0.0)


def test_bad_mover_params_raise_config_error() -> None:
    with pytest.raises(ConfigError, match="mover_amplitude_m"):
        HumanParams(mover_amplitude_m=-0.01, mover_speed_mps=0.1)
    with pytest.raises(ConfigError, match="mover_speed_mps"):
        HumanParams(mover_amplitude_m=0.05, mover_speed_mps=2.0)
    with pytest.raises(ConfigError, match="mover_rot_amplitude_rad"):
        HumanParams(mover_rot_amplitude_rad=1.0, mover_ang_speed_rad_s=0.3)
    with pytest.raises(ConfigError, match="mover_ramp_out_s"):
        HumanParams(mover_ramp_out_s=0.0)
    with pytest.raises(ConfigError, match="mover_seed"):
        HumanParams(mover_seed=-1)
    # An amplitude without a speed bound (or the reverse) is not a motion: say so.
    with pytest.raises(ConfigError, match="both an amplitude and a speed"):
        HumanParams(mover_amplitude_m=0.05)
    with pytest.raises(ConfigError, match="both an amplitude and a speed"):
        HumanParams(mover_ang_speed_rad_s=0.3)
    assert HumanParams(mover_rot_amplitude_rad=0.2, mover_ang_speed_rad_s=0.3).mover_on


# --------------------------------------------------------------------------- the signal


def test_clock_eases_in_runs_and_stops_with_a_continuous_rate() -> None:
    kw = {"ramp_in_s": 0.5, "ramp_out_s": 0.3}
    assert mover_clock(-0.1, None, **kw) == (0.0, 0.0) == mover_clock(0.0, None, **kw)
    for t_stop in (None, 0.2, 2.0):  # never; during the ease-in; at full pace
        t = np.arange(0.0, 4.0, 1e-4)
        phi, rate = np.array([mover_clock(x, t_stop, **kw) for x in t]).T
        assert np.all((0.0 <= rate) & (rate <= 1.0))
        assert np.max(np.abs(np.diff(rate))) < 1e-3  # no jump in the rate
        # phi is the integral of the rate (trapezoids on a fine grid).
        integral = np.r_[0.0, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * 1e-4)]
        np.testing.assert_allclose(phi, integral, atol=1e-6)
        if t_stop is None:
            assert rate[t >= 0.5].min() == 1.0 and rate[t < 0.5].max() < 1.0
        else:
            still = t >= t_stop + 0.3
            assert np.all(rate[still] == 0.0) and np.all(rate[(t > t_stop) & ~still] > 0)
            assert np.ptp(phi[still]) == 0.0


def test_signal_bounds_hold_by_construction_and_are_nearly_reached() -> None:
    phi = np.arange(0.0, 600.0, 0.01)  # ten minutes of clock
    for seed in range(4):
        p = _mover(seed)
        sig = MoverSignal.from_params(p)
        assert sig.omega_rad_s.shape == sig.amplitude.shape == (6, MOVER_COMPONENTS)
        hz = sig.omega_rad_s / (2.0 * math.pi)
        assert np.all((0.1 <= hz) & (hz <= 0.5))
        x, dx = (np.array(v) for v in zip(*(sig.at(f) for f in phi), strict=True))
        for rows, amp, speed in (
            (slice(0, 3), p.mover_amplitude_m, p.mover_speed_mps),
            (slice(3, 6), p.mover_rot_amplitude_rad, p.mover_ang_speed_rad_s),
        ):
            peak = np.abs(x[:, rows]).max(axis=0)
            rate = np.abs(dx[:, rows]).max(axis=0)
            assert np.all(peak <= amp * (1 + 1e-12))
            assert np.linalg.norm(dx[:, rows], axis=1).max() <= speed * (1 + 1e-12)
            # Each axis's scale is set by one of the two bounds: that one is nearly met.
            tight = np.maximum(peak / amp, rate / (speed / math.sqrt(3.0)))
            assert np.all(tight > 0.85), (seed, tight)


# --------------------------------------------------------------------------- the person


def _obs(
    t: float, c: Command | None, p0: np.ndarray, q0: np.ndarray, v: np.ndarray, **kw
) -> Observation:
    """The person's view of a hand that is where its last command put it, moving at ``v``."""
    p = p0 if c is None else c.p_world_target
    q = q0 if c is None else c.q_world_target
    obj = get_object("bottle")
    load = kw.pop("load", obj.weight_N)
    partner = kw.pop("partner", None)
    qp = np.array([1.0, 0.0, 0.0, 0.0])
    return Observation(
        t_s=t,
        p_world_ee=np.array(p, float),
        q_world_ee=np.array(q, float),
        twist_world_ee=np.r_[v, 0.0, 0.0, 0.0],
        gripper_width_m=kw.pop("width", obj.grip_width_m),
        finger_normal_N=np.array([12.0, 12.0]),
        finger_tangential_N=np.array([0.5 * load, 0.5 * load]),
        touch_force_world_N=np.array([0.0, 0.0, load]),
        partner=None if partner is None else TrackedPose(t - 0.1, np.asarray(partner), qp),
        cues=kw.pop("cues", ()),
    )


def _drive(h: SimulatedHuman, t_end: float, script=None) -> list[tuple[float, Command]]:
    """Step ``h`` at its 200 Hz from the start, "go" at once; ``script(t, c)`` -> obs kwargs."""
    p0, q0 = np.array(h.params.p_world_start), np.array(h.params.q_world_hand)
    h.reset(_obs(0.0, None, p0, q0, np.zeros(3)))
    out: list[tuple[float, Command]] = []
    c: Command | None = None
    p_prev = p0
    for k in range(1, round(t_end / _DT) + 1):
        t = k * _DT
        kw = {"cues": ("go",)} if k == 1 else {}
        if script is not None:
            kw.update(script(t, c))
        # A hand that tracks its targets: at the last one, at their rate of change.
        p = p0 if c is None else c.p_world_target
        c = h.step(_obs(t, c, p0, q0, (p - p_prev) / _DT, **kw))
        p_prev = p
        out.append((t, c))
    return out


def _arrays(out: list[tuple[float, Command]]):
    t = np.array([x for x, _ in out])
    p = np.array([c.p_world_target for _, c in out])
    q = np.array([c.q_world_target for _, c in out])
    tw = np.array([c.twist_target for _, c in out])
    phase = np.array([c.phase for _, c in out])
    return t, p, q, tw, phase


def test_commanded_motion_keeps_its_bounds_over_two_minutes() -> None:
    p = _mover(3)
    obj = get_object("bottle")
    h = SimulatedHuman(p, Role.GIVER, obj=obj)
    out = _drive(h, 125.0)
    t, pos, q, tw, phase = _arrays(out)
    present = phase == "present"
    assert set(phase) == {"wait", "reach", "present"} and present.sum() * _DT > 120.0
    # Nobody comes, so it never stops: its own motion is not felt as a pull or a hold.
    rate = np.array([c.signals.get("mover_rate", 0.0) for _, c in out])
    assert np.all(rate[t > t[present][0] + p.mover_ramp_in_s] == 1.0)
    assert np.abs([c.signals["pull_N"] for _, c in out]).max() < 0.5
    R = matrix_from_quat(p.q_world_hand)
    home = np.array(p.p_world_handover) + obj.grasp_offset(True)
    d_hand = (pos[present] - home) @ R  # offset along the hand's axes
    assert np.all(np.abs(d_hand).max(axis=0) <= p.mover_amplitude_m + 1e-12)
    assert np.all(np.abs(d_hand).max(axis=0) > 0.01)  # it does move, along every axis
    v = np.linalg.norm(tw[present, :3], axis=1)
    w = np.linalg.norm(tw[present, 3:], axis=1)
    assert v.max() <= p.mover_speed_mps * (1 + 1e-9) and w.max() <= p.mover_ang_speed_rad_s
    # The target's own rate of change keeps the bound too (sampled at the person's rate).
    v_fd = np.linalg.norm(np.diff(pos[present], axis=0), axis=1) / _DT
    assert v_fd.max() <= p.mover_speed_mps * (1 + 1e-6)
    # The turn, as a rotation vector in the hand's frame, and its rate.
    q_h = np.array(p.q_world_hand)
    theta = np.array([quat_error(quat_mul(quat_conj(q_h), qi), [1.0, 0, 0, 0]) for qi in q])
    assert np.abs(theta[present]).max() <= p.mover_rot_amplitude_rad * (1 + 1e-9)
    assert np.abs(theta[present]).max(axis=0).min() > math.radians(2.0)  # about every axis
    # The angular velocity sent is the one the orientation target really turns at.
    w_fd = np.array([quat_error(b, a) for a, b in itertools.pairwise(q)]) / _DT
    mid = 0.5 * (tw[1:, 3:] + tw[:-1, 3:])
    sel = present[1:] & present[:-1]
    np.testing.assert_allclose(w_fd[sel], mid[sel], atol=2e-5)
    assert np.linalg.norm(w_fd[sel], axis=1).max() <= p.mover_ang_speed_rad_s * (1 + 1e-6)


def test_zero_before_presenting_and_the_same_person_as_its_nominal_twin_until_then() -> None:
    p = _mover(1)
    obj = get_object("bottle")
    moving = _arrays(_drive(SimulatedHuman(p, Role.GIVER, obj=obj), 3.0))
    still = _arrays(_drive(SimulatedHuman(dataclasses.replace(p, **{
        "mover_amplitude_m": 0.0, "mover_speed_mps": 0.0,
        "mover_rot_amplitude_rad": 0.0, "mover_ang_speed_rad_s": 0.0,
    }), Role.GIVER, obj=obj), 3.0))  # fmt: skip
    _, pos, q, tw, phase = moving
    first = int(np.argmax(phase == "present"))
    assert first > 0 and np.all(phase[:first] != "present")
    for a, b in zip(moving[1:4], still[1:4], strict=True):  # identical up to presenting
        np.testing.assert_array_equal(a[: first + 1], b[: first + 1])
    np.testing.assert_array_equal(q[: first + 1], np.tile(p.q_world_hand, (first + 1, 1)))
    assert np.all(tw[: first + 1, 3:] == 0.0)
    # It then eases in: no jump in position or velocity, and it does move off.
    assert np.abs(np.diff(tw[first : first + 20, :3], axis=0)).max() < 2e-3
    assert np.linalg.norm(pos[-1] - still[1][-1]) > 1e-3


def test_same_seed_same_motion_other_seeds_differ() -> None:
    obj = get_object("bottle")

    def motion(params: HumanParams) -> np.ndarray:
        _, pos, q, _, _ = _arrays(_drive(SimulatedHuman(params, Role.GIVER, obj=obj), 4.0))
        return np.c_[pos, q]

    a, b = motion(_mover(5)), motion(_mover(5))
    np.testing.assert_array_equal(a, b)
    other = _mover(5, mover_seed=_mover(6).mover_seed)  # the same person, another motion
    c = motion(other)
    assert np.abs(a - c).max() > 1e-3
    assert _mover(5).mover_seed != _mover(6).mover_seed


def test_it_stops_within_ramp_out_once_it_feels_the_partner_and_stays_still() -> None:
    p = _mover(2)
    obj = get_object("bottle")
    W = obj.weight_N
    to_other = obj.grasp_offset(False) - obj.grasp_offset(True)
    t_take = 5.0

    def script(t: float, c: Command | None) -> dict:
        if t < t_take or c is None:
            return {}
        # The partner's hand at the other grasp point takes half the load, then (an
        # abort) gives it back: the person holds still all the same.
        load = 0.5 * W if t < t_take + 1.5 else W
        return {"load": load, "partner": c.p_world_target + to_other}

    h = SimulatedHuman(p, Role.GIVER, obj=obj)
    out = _drive(h, t_take + 3.0, script)
    t, pos, q, tw, phase = _arrays(out)
    rate = np.array([c.signals["mover_rate"] for _, c in out])
    assert "transfer" in set(phase[t >= t_take]) and "present" in set(phase[t > t_take + 2])
    assert np.all(rate[(t > 2.5) & (t < t_take)] == 1.0)  # full pace while presenting
    ramping = (t > t_take) & (t < t_take + p.mover_ramp_out_s)
    assert np.all(np.diff(rate[ramping]) < 0.0) and rate[ramping].min() > 0.0
    done = t >= t_take + p.mover_ramp_out_s + _DT
    assert np.all(rate[done] == 0.0)
    # Still: the target's position and orientation no longer change, nor does it turn.
    np.testing.assert_allclose(pos[done], np.tile(pos[done][0], (done.sum(), 1)), atol=1e-12)
    np.testing.assert_array_equal(q[done], np.tile(q[done][0], (done.sum(), 1)))
    assert np.abs(tw[done]).max() < 1e-9
    # The slowing down is smooth: the velocity sent changes by small steps. (Not the
    # vertical: in the transfer the giver's arm yields upward, its target at the hand
    # and moving with it, as every giver's does; this hand-built hand has no momentum.)
    mover_axes = [0, 1, 3, 4, 5]
    around = (t > t_take - 0.1) & (t < t_take + 0.5)
    assert np.abs(np.diff(tw[around][:, mover_axes], axis=0)).max() < 2e-3


def test_continuous_targets_through_a_whole_handover() -> None:
    p = _mover(4)
    obj = get_object("bottle")
    W = obj.weight_N
    to_other = obj.grasp_offset(False) - obj.grasp_offset(True)
    t_take = 4.0

    def script(t: float, c: Command | None) -> dict:
        if t < t_take or c is None:
            return {}
        load = W * max(1.0 - (t - t_take) / 0.4, 0.0)  # the partner takes it all
        opened = c.phase in ("release", "retract", "done")
        return {
            "load": load,
            "partner": c.p_world_target + to_other,
            "width": obj.grip_width_m + (0.05 if opened else 0.0),
        }

    h = SimulatedHuman(p, Role.GIVER, obj=obj)
    _, pos, q, tw, phase = _arrays(_drive(h, t_take + 3.0, script))
    runs = [phase[0], *(b for a, b in itertools.pairwise(phase) if a != b)]
    assert runs == ["wait", "reach", "present", "transfer", "release", "retract", "done"]
    # No jump in position: no step is longer than the speeds sent at its ends allow ...
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    speed = np.linalg.norm(tw[:, :3], axis=1)
    assert np.all(step <= np.maximum(speed[1:], speed[:-1]) * _DT + 1e-5)
    # ... nor in velocity (10 m/s^2 is above any reach's acceleration here) ...
    assert np.abs(np.diff(tw[:, :3], axis=0)).max() < 0.05
    # ... nor in orientation, which turns back to the usual one over the retract.
    dq = np.array([np.linalg.norm(quat_error(b, a)) for a, b in itertools.pairwise(q)])
    assert dq.max() < 0.01  # rad per 5 ms
    np.testing.assert_allclose(q[-1], p.q_world_hand, atol=1e-12)
    np.testing.assert_allclose(pos[-1], p.p_world_start, atol=1e-9)


def test_a_mover_receiver_is_the_nominal_receiver() -> None:
    obj = get_object("bottle")
    p_mover = _mover(0)
    p_nominal = dataclasses.replace(p_mover, **{n: getattr(HumanParams(), n) for n in _MOVER})
    p_obj = np.array(p_mover.p_world_handover)
    qp = np.array([1.0, 0.0, 0.0, 0.0])

    def commands(params: HumanParams) -> list[Command]:
        h = SimulatedHuman(params, Role.RECEIVER, obj=obj)
        p0, q0, v0 = np.array(params.p_world_start), np.array(params.q_world_hand), np.zeros(3)
        h.reset(_obs(0.0, None, p0, q0, v0, load=0.0, width=0.11))
        out: list[Command] = []
        for k in range(1, 600):
            t = k * _DT
            cues = ("go",) if k == 1 else ()
            obs = _obs(t, out[-1] if out else None, p0, q0, v0, load=0.0, cues=cues)
            obs.object = TrackedPose(t - 0.1, p_obj, qp)  # it sees the object, held still
            out.append(h.step(obs))
        return out

    a, b = commands(p_mover), commands(p_nominal)
    assert [c.phase for c in a][:: len(a) - 1] == ["wait", "transfer"]  # it took hold
    for ca, cb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ca.p_world_target, cb.p_world_target)
        np.testing.assert_array_equal(ca.q_world_target, cb.q_world_target)
        np.testing.assert_array_equal(ca.twist_target, cb.twist_target)
        assert (ca.phase, ca.grip_force_N, ca.signals) == (cb.phase, cb.grip_force_N, cb.signals)


# --------------------------------------------------------------------------- a real trial


@pytest.mark.slow
def test_in_the_simulator_the_hand_and_object_follow_the_motion_until_the_robot_holds_it() -> None:
    """h2r against ``haptic-fsm``: the compliant hand follows the motion, turns included,
    with the object in it, until the robot has hold of it."""
    opts = RunOptions(
        scenario="h2r",
        overrides={"seed": 2, "controller": "haptic-fsm", "human_profile": "mover"},
        progress=False,
    )
    res = run(opts)
    tr, m = res.trial, res.metrics
    assert m["success"] is True and m["failure"] is None
    rate_s, phase_s = tr.series("/giver/signal/mover_rate"), tr.series("/giver/phase")
    t, rate = rate_s.t, rate_s.values[:, 0]
    run_of = np.searchsorted(phase_s.t, t, side="right") - 1
    phase, since = np.array(phase_s.values)[run_of], t - phase_s.t[run_of]
    full = np.flatnonzero(rate == 1.0)
    t_start, t_feel = float(t[full[0]]), float(t[full[-1]])  # full pace; felt the hold
    # While it presents at full pace, the hand is where it is sent (the arm's springs
    # carry the object: 200-600 N/m, 5-20 N m/rad about the grasp point); not just
    # after a transfer that nobody took, which it left with the object sagging.
    cmd, ee = tr.series("/giver/cmd/pose"), tr.series("/giver/ee/pose")
    at = t[(rate == 1.0) & (phase == "present") & (since > 0.2)]
    c = cmd.values[np.searchsorted(cmd.t, at)]
    e = ee.values[np.searchsorted(ee.t, at)]
    assert len(at) > 60  # 0.3 s of the person's 200 Hz decisions
    assert np.linalg.norm(c[:, :3] - e[:, :3], axis=1).max() < 0.004
    rot = [np.linalg.norm(quat_error(a, b)) for a, b in zip(c[:, 3:], e[:, 3:], strict=True)]
    assert max(rot) < math.radians(1.0)
    # The object itself moved and turned with it (the hand is not a weld).
    obj_s = tr.series("/truth/object/pose")
    obj = obj_s.values[(obj_s.t > t_start) & (obj_s.t < t_feel)]
    assert np.ptp(obj[:, :3], axis=0).max() > 0.01
    turn = [np.linalg.norm(quat_error(q, obj[0, 3:])) for q in obj[:, 3:]]
    assert max(turn) > math.radians(3.0)
    # It slowed down only once the robot had touched the object, and soon after (it
    # feels with a 60 ms latency, and the grasp must first load or pull the object).
    contact = tr.series("/truth/receiver/contact")
    t_touch = float(contact.t[np.flatnonzero(contact.values[:, 0] > 0)[0]])
    assert t_start + 0.5 < t_touch < t_feel < t_touch + 0.4
    r_phase = tr.series("/receiver/phase")
    assert t_feel > float(r_phase.t[list(r_phase.values).index("grasp")])
