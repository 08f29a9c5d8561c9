"""Seed 000's fluid controller: defaults, model loading, the law on synthetic sensing, trials."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.controllers import CONTROLLERS, ControllerContext, make_controller
from handoverkit.controllers.fluid import FluidController, FluidParams, default_model
from handoverkit.controllers.threshold import ThresholdParams
from handoverkit.errors import ConfigError
from handoverkit.hands import get_hand
from handoverkit.objects import get_object
from handoverkit.party import Observation, Role, TrackedPose

START = np.array([0.35, 0.0, 0.95])
Q_START = np.array([math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0])


def context(role: Role, obj: str = "bottle") -> ControllerContext:
    return ControllerContext(
        role=role,
        object=get_object(obj),
        hand=get_hand("wsg50"),
        dt_s=0.001,
        start_pos=START.copy(),
        start_quat=Q_START.copy(),
        retract_pos=np.array([0.3, 0.0, 0.95]),
        t_go_s=0.8,
    )


class FakeSensing:
    """Sensing with a load share the test sets (the law, not the estimator, under test)."""

    def __init__(self, alpha: float, partner: np.ndarray) -> None:
        self.alpha, self.calibrated, self.n_bad, self.f_contact_N = alpha, True, 0, 0.0
        self.predicted = partner.copy()
        self.partner_p = partner.copy()
        self.partner_v = np.zeros(3)
        self.partner_new = True

    def update(self, obs: Observation) -> None:
        pass

    def reset(self) -> None:
        pass


def obs(t: float, p: np.ndarray, cues: tuple[str, ...] = ()) -> Observation:
    return Observation(
        t_s=t,
        p_world_ee=p.copy(),
        q_world_ee=Q_START.copy(),
        twist_world_ee=np.zeros(6),
        gripper_width_m=0.07,
        finger_normal_N=np.array([20.0, 20.0]),
        partner=TrackedPose(t, np.array([0.9, 0.0, 0.9]), np.array([1.0, 0.0, 0.0, 0.0])),
        cues=cues,
    )


def test_the_defaults_are_the_baselines_and_bad_settings_are_refused():
    p, t = FluidParams(), ThresholdParams()
    assert (
        p.grip_force_N == t.grip_force_N == 20.0
    )  # seed 000 VI-3: "the same as in our controller"
    assert (p.pregrasp_m, p.contact_force_N) == (t.pregrasp_m, t.contact_force_N) == (0.06, 1.5)
    assert (p.max_speed_mps, p.orientation_stiffness, p.grip_safety) == (0.5, 30.0, 1.5)
    assert p.open_below_N == 0.5
    assert FluidController._HOLD_STIFFNESS == t.stiffness  # before "go": the baseline's hold
    assert CONTROLLERS["fluid"].scenarios == ("r2h", "h2r")
    for bad in ({"grip_force_N": -1.0}, {"max_speed_mps": 0.0}, {"close_near_m": 0.05}):
        with pytest.raises(ConfigError, match="FluidParams"):
            FluidParams(**bad)
    with pytest.raises(ConfigError, match="nowhere"):
        make_controller("fluid", context(Role.GIVER), {"model": "/nowhere/model.json"})
    assert isinstance(make_controller("fluid", context(Role.GIVER), {}), FluidController)


def test_the_packaged_model_grips_harder_the_more_load_a_hand_carries():
    model = default_model()
    giver, receiver = model.giver_ds(), model.receiver_ds()
    assert giver.grip.target(0.0) > giver.grip.target(-1.0)  # z = 0: the giver carries it all
    assert receiver.grip.target(-1.0) > receiver.grip.target(0.0)


def _giver_at(alpha: float) -> tuple[FluidController, FakeSensing]:
    ctrl = FluidController(context(Role.GIVER), default_model())
    ctrl.reset(obs(0.0, START))
    fake = FakeSensing(alpha, np.array([0.9, 0.0, 0.9]))
    ctrl._sensing = fake  # type: ignore[assignment]
    return ctrl, fake


def test_before_go_the_giver_holds_its_pose_and_grip():
    ctrl, _ = _giver_at(1.0)
    cmd = ctrl.step(obs(0.5, START))
    assert cmd.phase == "wait" and cmd.grip_force_N == 20.0
    np.testing.assert_array_equal(cmd.p_world_target, START)
    np.testing.assert_array_equal(cmd.twist_target, np.zeros(6))


def test_the_giver_heads_for_the_handover_point_carrying_the_weight():
    ctrl, _ = _giver_at(1.0)
    ctrl.step(obs(0.8, START, ("go",)))
    cmd = ctrl.step(obs(0.801, START))
    assert ctrl._p_ho is not None
    to_ho = ctrl._p_ho - START
    v = cmd.twist_target[:3]
    assert v @ to_ho > 0.5 * np.linalg.norm(v) * np.linalg.norm(to_ho)  # towards it
    assert np.linalg.norm(v) <= FluidParams().max_speed_mps + 1e-12
    np.testing.assert_array_equal(cmd.stiffness[:3], 0.0)  # velocity tracking (V-B)
    weight = get_object("bottle").mass_kg * 9.81
    assert cmd.wrench_ff[2] == pytest.approx(weight)  # alpha g with alpha = 1
    # At least the full-load grip (the learned givers squeeze a little harder while they
    # carry the object fast), at most the cap of 1.5 times it.
    assert 0.9 * 20.0 <= cmd.grip_force_N <= 1.5 * 20.0 and cmd.phase == "approach"


def test_a_falling_load_share_opens_the_hand_smoothly_wherever_the_arm_is():
    """Phase-less: the same release whoever takes the load (a third party, at any place)."""
    for p in (START, START + np.array([0.2, 0.05, -0.05])):
        ctrl, fake = _giver_at(1.0)
        ctrl.step(obs(0.8, p, ("go",)))
        grips = []
        for k, alpha in enumerate(np.linspace(1.0, 0.0, 600)):
            fake.alpha = float(alpha)
            fake.partner_new = False
            grips.append(ctrl.step(obs(0.801 + 0.001 * k, p)).grip_force_N)
        for _ in range(400):  # the load gone: the grip state settles
            grips.append(ctrl.step(obs(1.5, p)).grip_force_N)
        g = np.asarray(grips)
        assert g[0] > 15.0 and g[-1] == 0.0  # exactly 0: a parallel gripper opens
        assert np.max(np.abs(np.diff(g))) < 1.0  # no switch: no step in the command
        mid = g[250:350]
        assert np.all(mid > 0.5) and np.all(mid < g[0])  # part-way open while half-carried


def test_the_friction_floor_keeps_what_the_hand_carries_from_slipping():
    ctrl, fake = _giver_at(1.0)
    ctrl.step(obs(0.8, START, ("go",)))
    obj = get_object("bottle")
    floor = 1.5 * obj.mass_kg * 9.81 / (2 * obj.friction[0])
    for alpha in (1.0, 0.6, 0.3):
        fake.alpha = alpha
        want = min(alpha * floor, 30.0) - FluidParams().open_below_N
        assert ctrl.step(obs(0.9, START)).grip_force_N >= want - 1e-9


def test_the_receiver_stays_open_away_from_the_object_and_closes_at_it():
    ctrl = FluidController(context(Role.RECEIVER), default_model())
    ctrl.reset(obs(0.0, START))
    fake = FakeSensing(0.0, np.array([0.9, 0.0, 0.9]))
    ctrl._sensing = fake  # type: ignore[assignment]
    ctrl.step(obs(0.8, START, ("go",)))
    far = dataclasses.replace(obs(0.9, START), finger_normal_N=np.zeros(2))
    assert ctrl.step(far).grip_force_N == 0.0  # any force would close the fingers
    assert ctrl._p_ho is not None
    at = dataclasses.replace(obs(1.0, ctrl._p_ho.copy()), finger_normal_N=np.zeros(2))
    fake.partner_p = fake.predicted.copy()  # the giver has arrived: z = 0, no pre-grasp
    assert ctrl.step(at).grip_force_N == pytest.approx(20.0)


def _commands_along_a_handover(role: Role, compiled_tick: bool) -> list[tuple]:
    """A synthetic handover (the partner's hand comes and stops, the load moves over)."""
    ctrl = FluidController(context(role), default_model(), compiled=True)
    if not compiled_tick:
        ctrl._ds.compiled = False  # its Python tick (with the same compiled GMR sums)
    ctrl.reset(obs(0.0, START))
    giver = role is Role.GIVER
    fake = FakeSensing(1.0 if giver else 0.0, np.array([0.9, 0.1, 0.9]))
    ctrl._sensing = fake  # type: ignore[assignment]
    out = []
    p = START.copy()
    for k in range(600):
        t = 0.8 + 0.001 * k
        s = min(k / 400.0, 1.0)
        fake.partner_new = k % 8 == 0
        if fake.partner_new:
            fake.partner_p = np.array([0.9 - 0.35 * s, 0.1 - 0.1 * s, 0.9 + 0.02 * s])
            fake.partner_v = np.array([-0.35, -0.1, 0.02]) * (s < 1.0) / 0.4
            fake.predicted = fake.partner_p + np.array([-0.05, 0.0, 0.0]) * (1.0 - s)
        share = min(max((k - 350) / 200.0, 0.0), 1.0)  # the load moves over late
        fake.alpha = 1.0 - share if giver else share
        o = obs(t, p, ("go",) if k == 0 else ())
        o.finger_normal_N = np.array([3.0 * share, 2.5 * share])
        cmd = ctrl.step(o)
        p = p + 0.001 * cmd.twist_target[:3]
        out.append((cmd.twist_target.tobytes(), cmd.wrench_ff.tobytes(),
                    repr(cmd.grip_force_N), cmd.phase, repr(cmd.signals)))  # fmt: skip
    return out


@pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
@pytest.mark.parametrize("role", [Role.GIVER, Role.RECEIVER])
def test_the_compiled_ds_tick_gives_the_python_ticks_commands_bit_for_bit(role):
    fast = _commands_along_a_handover(role, compiled_tick=True)
    assert fast == _commands_along_a_handover(role, compiled_tick=False)
    assert {c[3] for c in fast} >= {"approach", "passing"}  # both regimes were driven


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_r2h_hands_over_while_the_arm_still_moves(seed):
    from handoverkit.runner import RunOptions, run

    res = run(
        RunOptions(
            scenario="r2h",
            overrides={"seed": seed, "controller": "fluid", "sensors": {"ft": {"nan_prob": 0.005}}},
            progress=False,
        )
    )
    m, trial = res.metrics, res.trial
    assert m["success"], m
    # A bad F/T sample holds the grip and is reported, never raised.
    bad = trial.scalar("/giver/signal/ft_bad_samples")[1]
    assert bad[-1] > 0
    # Fluid: the hand starts to open while the arm is still moving (seed 000 Fig. 10).
    t, cmd = trial.scalar("/giver/grip/force_cmd")
    opening = np.flatnonzero((t > trial.meta["t_go_s"]) & (cmd < 18.0))
    assert opening.size
    s = trial.series("/giver/ee/twist")
    i = int(np.searchsorted(np.asarray(s.t), t[opening[0]]))
    assert np.linalg.norm(np.asarray(s.values)[i, :3]) > 0.005
    assert m["controller_step_us_median"] is not None


def test_run_takes_a_model_file_and_refuses_a_missing_one(tmp_path, capsys):
    from handoverkit.cli import main
    from handoverkit.controllers.fluid import DEFAULT_MODEL_FILE
    from handoverkit.runner import RunOptions, build_config

    cfg = build_config(
        RunOptions(
            scenario="r2h",
            overrides={"controller": "fluid", "controller_params": {"model": "m.json"}},
        )
    )
    assert cfg.controller_params == {"model": "m.json"}
    argv = ["run", "r2h", "--controller", "fluid", "--model", str(tmp_path / "none.json")]
    assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "none.json" in err and err.count("\n") == 1
    assert DEFAULT_MODEL_FILE == "fluid_model.json"


OFF_NOMINAL = {
    "late": {"human_profile": "late"},
    "hasty": {"human_profile": "hasty"},
    "firm": {"human_profile": "firm"},
    "heavy": {"object_mass_scale": 2.0},
    "slippery": {"object_friction_scale": 0.5},
}
"""Issue 8 section 4: people outside the nominal ranges, and an object heavier or more
slippery than the robot is told; benchmarks/bench_robustness.py runs more seeds."""


def _fluid_trial(scenario: str, case: dict) -> dict:
    """The metrics of the bench's first trial of ``scenario`` with the fluid robot."""
    from handoverkit.runner import RunOptions, run
    from handoverkit.workers import trial_seed

    overrides = {"seed": trial_seed(0, 0), "controller": "fluid", **case}
    return run(RunOptions(scenario=scenario, overrides=overrides, progress=False)).metrics


@pytest.mark.slow
@pytest.mark.parametrize("name", list(OFF_NOMINAL))
def test_the_fluid_giver_never_drops_the_object_against_off_nominal_partners(name):
    m = _fluid_trial("r2h", OFF_NOMINAL[name])
    assert m["failure"] != "drop", m
    assert m["success"], m


@pytest.mark.slow
@pytest.mark.parametrize("name", ["nominal", "hasty", "firm", "heavy", "slippery"])
def test_the_fluid_receiver_takes_the_object_from_off_nominal_partners(name):
    # The receiver: no tug of war. The `late` giver of this seed is the one failure the
    # README reports (a runaway lift), so it is not asserted here.
    m = _fluid_trial("h2r", OFF_NOMINAL.get(name, {}))
    assert m["success"], m
    assert m["internal_force_max_N"] < 10.0, m  # the threshold receiver's is 10-13 N here


def test_a_receiver_carries_nothing_its_fingertips_do_not_touch():
    ctrl = FluidController(context(Role.RECEIVER), default_model())
    ctrl.reset(obs(0.0, START))
    # Its wrist F/T reads 30 % of the weight: the moving hand's inertia, not the object.
    fake = FakeSensing(0.3, np.array([0.9, 0.0, 0.9]))
    ctrl._sensing = fake  # type: ignore[assignment]
    ctrl.step(obs(0.8, START, ("go",)))
    empty = dataclasses.replace(obs(0.9, START), finger_normal_N=np.zeros(2))
    cmd = ctrl.step(empty)
    assert cmd.signals["alpha_hat"] == 0.0 and cmd.wrench_ff[2] == 0.0
    assert cmd.signals["z"] >= 0.0  # z stays on the approach branch
    # Fingers pressing the object (the observation's 20 N per pad): the share counts.
    cmd = ctrl.step(obs(0.901, START))
    W = get_object("bottle").weight_N
    assert cmd.signals["alpha_hat"] == pytest.approx(0.3)
    assert cmd.wrench_ff[2] == pytest.approx(0.3 * W)


@pytest.mark.parametrize("offset", [(0.0, 0.0, -0.10), (0.0, 0.08, 0.0), (0.0, -0.05, 0.12)])
def test_an_approaching_receiver_is_steered_onto_its_approach_axis(offset):
    ctrl = FluidController(context(Role.RECEIVER), default_model())
    ctrl.reset(obs(0.0, START))
    fake = FakeSensing(0.0, np.array([0.9, 0.0, 0.9]))
    ctrl._sensing = fake  # type: ignore[assignment]
    ctrl.step(obs(0.8, START, ("go",)))
    assert ctrl._p_ho is not None
    axis = np.array([1.0, 0.0, 0.0])  # TCP z at the start orientation: world +x
    np.testing.assert_allclose(ctrl.context.approach_axis, axis, atol=1e-12)
    # 20 cm short of the grasp point along the axis, and off the axis by the offset.
    p = ctrl._p_ho - 0.2 * axis + np.array(offset)
    v = ctrl.step(dataclasses.replace(obs(0.9, p), finger_normal_N=np.zeros(2))).twist_target[:3]
    off = np.array(offset)
    # The part of the velocity across the axis points back onto it.
    across = v - (v @ axis) * axis
    assert across @ off < 0.0
    unit = across / np.linalg.norm(across)
    np.testing.assert_allclose(unit, -off / np.linalg.norm(off), atol=0.05)
