"""Tactile fingertips (the 6-D pad wrench, seed 004 II-A) and the gripper's 50 Hz command hold."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from handoverkit.control.gripper import GripperParams
from handoverkit.errors import ConfigError
from handoverkit.party import Command
from handoverkit.runner import RunOptions, build_world, run
from handoverkit.scenario import ScenarioConfig
from handoverkit.sim.sensors import SENSOR_PRESETS, SensorsConfig

# Pad wrenches [f_n, f_t1, f_t2, tau_n, tau_1, tau_2] of the two fingers, N and N m.
_W = np.array([[20.0, 1.0, -4.9, 0.03, 0.0, 0.001], [19.0, -1.0, 4.9, -0.02, 0.0, 0.0]])


@pytest.fixture(scope="module")
def r2h():
    return run(RunOptions(scenario="r2h", overrides={"seed": 0}, progress=False))


def _robot():
    world = build_world(ScenarioConfig())
    return world, world.scene.bodies["robot"]


def test_the_gripper_accepts_commands_at_50_hz_by_default():
    """The WSG-50 of seed 004 IV: a new grip force every 20 ms (20 ticks of 1 ms)."""
    assert GripperParams().command_rate_hz == 50.0
    _, robot = _robot()
    assert robot.grip_period == 20
    for bad in (0.0, -5.0, float("nan"), True):
        with pytest.raises(ConfigError, match="command_rate_hz"):
            GripperParams(command_rate_hz=bad)


def test_the_grip_force_is_sampled_every_20_ms_and_held_in_between():
    _, robot = _robot()
    p, q = robot.arm.tcp_pose()
    held = []
    for k in range(100):
        robot.apply(Command(p, q, grip_force_N=float(k)))  # a new request every tick
        held.append(robot.grip_force_held_N)
    np.testing.assert_array_equal(held, np.repeat(np.arange(0.0, 100.0, 20.0), 20))


def test_the_recorded_grip_command_shows_the_hold(r2h):
    """The gripper takes the release 0-20 ms after the controller asks, on the 20 ms grid."""
    tr = r2h.trial
    s = tr.series("/giver/grip/force_accepted")
    t, accepted = np.asarray(s.t), np.asarray(s.values)[:, 0]
    requested = tr.values("/giver/grip/force_cmd")[:, 0]
    k = np.flatnonzero(np.diff(accepted)) + 1  # ticks where the accepted force changes
    assert len(k) >= 1 and np.all(k % 20 == 0)  # only on the sampling ticks
    np.testing.assert_array_equal(accepted[::20], requested[::20])  # the request of that tick
    asked = np.flatnonzero(np.diff(requested)) + 1
    lag = t[k[0]] - t[asked[0]]
    assert 0.0 <= lag < 0.020 + 1e-9  # the release arrived within one command period
    assert accepted[k[0]] == requested[asked[0]] == 0.0


def test_the_fingertips_deliver_the_pad_wrench_at_500_hz_with_noise_and_bias():
    _, robot = _robot()
    robot.make_sensors(SensorsConfig(), np.random.default_rng(3))
    for sensor in robot.sensors():
        sensor.reset(0.0)
    contacts = SimpleNamespace(
        pad_normal_N={"robot": _W[:, 0]},
        pad_tangential_N={"robot": np.hypot(_W[:, 1], _W[:, 2])},
        pad_wrench={"robot": _W},
    )
    samples, stamps, seen = [], [], None
    for i in range(4001):  # 4 s at 1 kHz
        t = i * 1e-3
        robot.push_sensors(t, contacts, robot, None)
        obs = robot.observe(t, ())
        w = obs.finger_wrench
        if i < 2:
            assert w is None  # nothing has arrived yet (2 ms latency)
            continue
        assert w.shape == (2, 6)
        if w is not seen:
            seen = w
            samples.append(w.copy())
            stamps.append(robot.tactile.read(t)[1])
            assert t - stamps[-1] == pytest.approx(0.002)  # delivered 2 ms after sampling
    assert np.allclose(np.diff(stamps), 0.002)  # 500 Hz
    x = np.array(samples) - _W  # (n, 2, 6): bias plus noise
    p = SENSOR_PRESETS["tactile"]
    noise = np.array(p.noise_std)
    bias = robot.tactile.bias.reshape(2, 6)
    assert np.all(np.abs(bias) > 0) and np.abs(bias[:, :3]).max() < 5 * p.bias_std[0]
    np.testing.assert_allclose(x.std(axis=0), np.tile(noise, (2, 1)), rtol=0.1)
    np.testing.assert_allclose(x.mean(axis=0), bias, atol=float(4 * noise.max() / np.sqrt(len(x))))


def test_r2h_records_the_robot_fingertips_and_the_person_has_none(r2h):
    tr = r2h.trial
    assert "/receiver/finger/wrench" not in tr
    s = tr.series("/giver/finger/wrench")
    t, w = np.asarray(s.t), np.asarray(s.values).reshape(-1, 2, 6)
    assert np.mean(np.any(np.diff(s.values, axis=0) != 0, axis=1)) == pytest.approx(0.5, abs=0.01)
    # While the robot holds the bottle (before the go cue) each pad presses with the
    # grip force it was given (20 N, the threshold controller's hold), and the two
    # pads' forces, taken back from their frames into the fingers' common frame,
    # sum to the bottle's weight (how friction splits it between them is
    # indeterminate); the twist about each pad normal is small.
    hold = (t > 1.0) & (t < 1.5)
    accepted = tr.series("/giver/grip/force_accepted")
    grip = np.asarray(accepted.values)[np.isin(np.asarray(accepted.t), t[hold]), 0]
    f_n = w[hold, :, 0].mean(axis=0)
    np.testing.assert_allclose(f_n, grip.mean(), rtol=0.05)
    world, robot = _robot()
    d = world.scene.data
    pads = robot.pad_geoms
    np.testing.assert_allclose(d.geom_xmat[pads[0]], d.geom_xmat[pads[1]], atol=1e-12)
    axes = next(p for p in world.scene.contacts.parties if p.name == "robot").axes()
    rows = axes.reshape(2, 3, 3)  # per pad: rows n, t1, t2 in the (shared) finger frame
    total = np.einsum("kij,nki->nj", rows, w[hold, :, :3])  # (n, 3): sum of the pads' forces
    weight = tr.meta["object_mass_kg"] * 9.81
    np.testing.assert_allclose(np.linalg.norm(total.mean(axis=0)), weight, rtol=0.05)
    assert np.all(np.abs(w[hold, :, 3].mean(axis=0)) < 0.05)
