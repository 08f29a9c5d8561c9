"""Whole simulated trials: physical outcomes, determinism, honest failures."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from handoverkit.controllers import CONTROLLERS
from handoverkit.errors import ConfigError
from handoverkit.human.profiles import HUMAN_PROFILES, sample_human
from handoverkit.metrics import compute_metrics
from handoverkit.objects import OBJECTS
from handoverkit.party import Command, Observation, Role
from handoverkit.runner import RunOptions, build_world, run
from handoverkit.scenario import PAIRINGS, SCENARIOS, ScenarioConfig
from handoverkit.sim.world import World

_CLOCK_KEYS = (
    "wall_time_s",
    "real_time_factor",
    "controller_step_us_median",
    "controller_step_us_p99",
)


def _run(scenario: str, seed: int = 0, **overrides):
    return run(RunOptions(scenario=scenario, overrides={"seed": seed, **overrides}, progress=False))


@pytest.fixture(scope="module")
def r2h():
    return _run("r2h")


@pytest.fixture(scope="module")
def h2r():
    return _run("h2r")


@pytest.mark.slow
def test_r2h_threshold_hands_over_the_bottle(r2h):
    m = r2h.metrics
    assert m["success"] is True and m["failure"] is None
    # The transfer takes a human-like fraction of a second (seed 000 II-A: 0.3-0.5 s).
    assert 0.05 < m["passing_time_s"] < 1.5
    assert m["receiver_grasp_time_s"] < m["giver_release_time_s"]
    assert m["object_slip_mm"] < 5.0
    trial = r2h.trial
    # At the end the human holds it alone, lifted above the floor.
    assert trial.values("/truth/receiver/contact")[-1, 0] == 1.0
    assert trial.values("/truth/giver/contact")[-1, 0] == 0.0
    assert trial.values("/truth/object/pose")[-1, 2] > 0.5
    # The robot's own estimate saw the load go: alpha_hat ended near zero.
    assert trial.values("/giver/signal/alpha_hat")[-1, 0] < 0.2
    # The passing phase lies between the receiver's grasp and the giver's release.
    assert m["receiver_grasp_time_s"] <= m["passing_start_s"] < m["passing_end_s"]
    assert m["passing_end_s"] <= m["giver_release_time_s"]


@pytest.mark.slow
def test_h2r_threshold_receives_the_bottle(h2r):
    m = h2r.metrics
    assert m["success"] is True and m["failure"] is None
    trial = h2r.trial
    assert trial.values("/truth/receiver/contact")[-1, 0] == 1.0
    assert trial.values("/truth/giver/contact")[-1, 0] == 0.0
    # The robot carries the weight: its sensed load share rose to ~1.
    assert trial.values("/receiver/signal/alpha_hat")[-1, 0] > 0.8
    assert m["receiver_grasp_time_s"] <= m["passing_start_s"] < m["passing_end_s"]
    assert m["passing_end_s"] <= m["giver_release_time_s"]


@pytest.mark.slow
def test_ground_truth_balances_the_object(r2h):
    """Newton: the two hands' wrenches plus gravity equal m a whenever nothing else touches it."""
    tr = r2h.trial
    env = tr.values("/truth/ground/contact")[:, 0] > 0
    f = tr.values("/truth/giver/wrench")[:, :3] + tr.values("/truth/receiver/wrench")[:, :3]
    m = tr.meta["object_mass_kg"]
    a = tr.values("/truth/object/accel")[:, :3]
    assert np.allclose((f + m * np.array([0, 0, -9.81]))[~env], m * a[~env], atol=1e-9)
    # ...and the acceleration agrees with the velocity's finite difference on average.
    v = tr.values("/truth/object/twist")[:, :3]
    dt = tr.meta["dt_s"]
    dv = (v[-1] - v[0]) / (len(v) * dt)
    assert np.allclose(a.mean(axis=0), dv, atol=0.05)


@pytest.mark.slow
def test_same_seed_same_metrics_and_different_seeds_differ(r2h):
    again = _run("r2h")
    a = {k: v for k, v in r2h.metrics.items() if k not in _CLOCK_KEYS}
    b = {k: v for k, v in again.metrics.items() if k not in _CLOCK_KEYS}
    assert a == b
    rng = np.random.default_rng
    h0 = sample_human("nominal", rng(np.random.SeedSequence(0).spawn(3)[0]), Role.RECEIVER)
    h1 = sample_human("nominal", rng(np.random.SeedSequence(1).spawn(3)[0]), Role.RECEIVER)
    assert h0 != h1


class _OpensEarly:
    """A giver that opens its hand 0.3 s after "go", before anyone holds the object."""

    def __init__(self, inner):
        self.inner = inner
        self.role = inner.role
        self.t_open: float | None = None

    def reset(self, obs: Observation) -> None:
        self.inner.reset(obs)

    def step(self, obs: Observation) -> Command:
        cmd = self.inner.step(obs)
        if "go" in obs.cues:
            self.t_open = obs.t_s + 0.3
        if self.t_open is not None and obs.t_s >= self.t_open:
            cmd = dataclasses.replace(cmd, grip_force_N=0.0, phase="open-early")
        return cmd


def _world(config: ScenarioConfig, wrap=None) -> World:
    return build_world(config, robot_wrapper=wrap)


@pytest.mark.slow
def test_a_giver_that_opens_early_drops_the_object():
    cfg = ScenarioConfig(scenario="r2h", timeout_s=4.0)
    res = _world(cfg, wrap=_OpensEarly).run()
    metrics = compute_metrics(res.trial)
    assert res.end_reason == "drop"
    assert metrics["failure"] == "drop" and metrics["success"] is False
    # Nothing holds it but friction: it fell.
    assert res.trial.values("/truth/object/pose")[-1, 2] < 0.5


def _short(scenario: str, **kw) -> ScenarioConfig:
    """A config whose trial lasts 120 ticks (cues early): for registry sweeps."""
    return ScenarioConfig(
        scenario=scenario, settle_s=0.01, calibration_s=0.06, timeout_s=0.12, **kw
    )


@pytest.mark.parametrize("name", sorted(OBJECTS))
@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_pairing_object_controller_and_profile_builds_and_steps_without_nan(name, scenario):
    """The registries tested whole: every valid scenario x object x controller x profile."""
    pairing = PAIRINGS[scenario]
    controllers = sorted(
        c for c, e in CONTROLLERS.items() if e.scenarios is None or scenario in e.scenarios
    )
    controllers = controllers if pairing.robots else ["threshold"]
    profiles = sorted(HUMAN_PROFILES) if pairing.humans else ["nominal"]
    for controller in controllers:
        for profile in profiles:
            cfg = _short(scenario, object=name, controller=controller, human_profile=profile)
            res = _world(cfg).run()
            tr = res.trial
            assert res.sim_time_s > 0.11
            for topic in tr.topics:
                values = tr.series(topic).values
                if isinstance(values, np.ndarray) and topic.endswith(("pose", "twist", "wrench")):
                    assert np.all(np.isfinite(values)), (scenario, name, topic)
            # The giver's grasp holds the object during settling: it has not fallen.
            assert tr.values("/truth/object/pose")[-1, 2] > 0.5
            assert tr.values("/truth/giver/contact")[-1, 0] == 1.0
            assert set(tr.meta["parties"]) == {"giver", "receiver"}


def test_world_takes_one_party_per_body_and_one_giver():
    world = _world(_short("r2h"))
    parties = {s.name: s.party for s in world.seats.values()}
    with pytest.raises(ConfigError, match="one party for each body"):
        World(world.scene, {"robot": parties["robot"]}, np.random.default_rng(0))
    both_givers = {"robot": parties["robot"], "human": parties["robot"]}
    with pytest.raises(ConfigError, match="one giver and one receiver"):
        World(world.scene, both_givers, np.random.default_rng(0))
    swapped = _world(_short("h2r"))  # the same bodies, the human gives
    h2r_parties = {s.name: s.party for s in swapped.seats.values()}
    with pytest.raises(ConfigError, match="starts with the object"):
        World(world.scene, h2r_parties, np.random.default_rng(0))


def test_parties_decide_at_their_own_rates():
    """The simulated person decides at 200 Hz, the robot at 1 kHz; both act every tick."""
    res = _world(_short("r2h")).run()
    tr = res.trial
    robot_us = tr.values("/giver/step_us")[:, 0]
    human_us = tr.values("/receiver/step_us")[:, 0]
    assert np.all(np.isfinite(robot_us))
    decided = np.flatnonzero(np.isfinite(human_us))
    assert np.all(np.diff(decided) == 5)  # SimulatedHuman.period_s = 5 ms
    giver = tr.meta["parties"]["giver"]
    assert (giver["body"], giver["kind"], giver["name"]) == ("robot", "robot", "threshold")
    assert giver["base"] == [0.0, 0.0, 0.45, 1.0, 0.0, 0.0, 0.0]  # the recording's /tf_static
    assert tr.meta["parties"]["receiver"]["kind"] == "human"


def test_controller_sees_no_ground_truth():
    """A robot Observation carries sensor data only: no object pose, no contact wrench."""
    world = _world(ScenarioConfig(scenario="r2h"))
    obs = world.scene.bodies["robot"].observe(0.0, ())
    assert obs.object is None and obs.camera is None
    names = {f.name for f in dataclasses.fields(Observation)}
    assert not any("truth" in n for n in names)


def test_the_threshold_estimator_knows_the_simulated_hand_mass():
    """What the controller assumes of its hand is what the simulation built (fingers once)."""
    world = _world(ScenarioConfig(scenario="r2h"))
    body = world.scene.bodies["robot"]
    controller = world.seats["robot"].party
    assumed = controller._sensing.estimator.params.hand_mass_kg
    assert assumed == pytest.approx(body.arm.hand_mass_kg, rel=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["r2r", "h2h"])
def test_r2r_and_h2h_hand_over(scenario):
    res = _run(scenario)
    m = res.metrics
    assert m["success"] is True and m["failure"] is None, m
    tr = res.trial
    assert tr.values("/truth/receiver/contact")[-1, 0] == 1.0
    assert tr.values("/truth/giver/contact")[-1, 0] == 0.0
    # Both parties' signals are recorded and scored.
    kinds = {p["kind"] for p in tr.meta["parties"].values()}
    assert kinds == ({"robot"} if scenario == "r2r" else {"human"})
    for role in ("giver", "receiver"):
        assert f"/{role}/ee/pose" in tr and f"/{role}/phase" in tr
        if scenario == "r2r":
            assert f"/{role}/ft/wrench" in tr and f"/{role}/signal/alpha_hat" in tr
    assert m["passing_start_s"] >= m["receiver_grasp_time_s"] - 1e-9
    assert m["passing_end_s"] <= m["giver_release_time_s"] + 1e-9


@pytest.mark.slow
def test_bad_ft_samples_are_reported_and_the_grip_holds():
    """10 % of the F/T samples arrive as NaN: the giver still hands over and says so."""
    res = _run("r2h", sensors={"ft": {"nan_prob": 0.1}})
    m = res.metrics
    assert m["success"] is True
    assert m["giver_release_time_s"] > m["receiver_grasp_time_s"]
    bad = res.trial.values("/giver/signal/ft_bad_samples")[:, 0]
    assert bad[-1] > 100  # about 10 % of the post-calibration samples
    assert np.all(np.diff(bad) >= 0)
