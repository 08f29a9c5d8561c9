"""TOML configs override the same dataclasses the API uses, with clear errors."""

import pytest

from handoverkit.config import load_toml, replace_from_dict, to_dict
from handoverkit.errors import ConfigError, FileFormatError, MissingFileError
from handoverkit.runner import RunOptions, build_config
from handoverkit.scenario import ScenarioConfig


def test_toml_overrides_nested_fields(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        'seed = 7\nobject = "hammer"\n[sensors.ft]\nrate_hz = 500.0\nnoise_std = 0.1\n'
        "[robot]\nstart_pos = [0.3, 0.0, 1.0]\n"
    )
    cfg = build_config(RunOptions(scenario="h2r", config_path=path, overrides={"seed": 9}))
    assert cfg.scenario == "h2r"
    assert cfg.seed == 9  # the flag wins over the file
    assert cfg.object == "hammer"
    assert cfg.sensors.ft.rate_hz == 500.0
    assert cfg.sensors.ft.noise_std == 0.1
    assert cfg.sensors.finger.rate_hz == 500.0  # untouched default
    assert cfg.robot.start_pos == (0.3, 0.0, 1.0)


def test_unknown_key_lists_valid_keys():
    with pytest.raises(ConfigError, match=r"unknown key 'sede'.*'seed'"):
        replace_from_dict(ScenarioConfig(), {"sede": 1})
    with pytest.raises(ConfigError, match=r"sensors\.ft"):
        replace_from_dict(ScenarioConfig(), {"sensors": {"ft": {"rate": 1}}})


def test_invalid_values_are_config_errors():
    with pytest.raises(ConfigError):
        replace_from_dict(ScenarioConfig(), {"sensors": {"ft": {"rate_hz": -1.0}}})
    with pytest.raises(ConfigError):
        replace_from_dict(ScenarioConfig(), {"seed": "zero"})
    with pytest.raises(ConfigError):
        ScenarioConfig(scenario="nope")
    with pytest.raises(ConfigError):
        replace_from_dict(ScenarioConfig(), {"robot": {"start_quat": [1.0, 0.1, 0.0, 0.0]}})


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(MissingFileError):
        load_toml(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = = 3\n")
    with pytest.raises(FileFormatError, match="not valid TOML"):
        load_toml(bad)


def test_to_dict_round_trips_through_replace():
    cfg = ScenarioConfig(seed=4, object="box-small")
    again = replace_from_dict(ScenarioConfig(), {k: v for k, v in to_dict(cfg).items()})
    assert again == cfg


def test_every_scene_parameter_reaches_the_built_scene(tmp_path):
    """Impedance gains, the gripper law, the hand and the dual arm come from TOML too."""
    from handoverkit.runner import build_world

    path = tmp_path / "scene.toml"
    path.write_text(
        "timeout_s = 1.0\n"
        "[robot]\nhand = 'franka'\n"
        "[robot.impedance]\nstiffness = [800.0, 800.0, 800.0, 50.0, 50.0, 50.0]\n"
        "nullspace_stiffness = 4.0\n"
        "[robot.gripper]\ntouch_force_N = 0.5\n"
        "[sensors.touch]\nlatency_s = 0.08\n"
    )
    cfg = build_config(RunOptions(scenario="r2h", config_path=path))
    body = build_world(cfg).scene.bodies["robot"]
    params = body.impedance.params
    assert params.stiffness == (800.0, 800.0, 800.0, 50.0, 50.0, 50.0)
    assert params.nullspace_stiffness == 4.0
    assert params.q_nullspace is not None  # unset: the start configuration
    assert body.gripper.touch_force_N == 0.5
    assert body.hand.name == "franka_hand"
    assert cfg.sensors.touch.latency_s == 0.08
    r2r = tmp_path / "r2r.toml"
    r2r.write_text("[dual_arm.left]\nstart_pos = [-0.2, 0.45, 0.95]\n")
    cfg = build_config(RunOptions(scenario="r2r", config_path=r2r))
    left = build_world(cfg).scene.bodies["left"]
    p, _ = left.arm.tcp_pose()
    assert p == pytest.approx((-0.2, 0.45, 0.95), abs=1e-3)
    with pytest.raises(ConfigError, match=r"GripperParams\.touch_force_N"):
        replace_from_dict(ScenarioConfig(), {"robot": {"gripper": {"touch_force_N": -1.0}}})


def test_literature_defaults_are_pinned():
    """Defaults the docs attribute to a source: changing one must fail here."""
    from handoverkit.control.gripper import GripperParams
    from handoverkit.controllers.threshold import ThresholdParams
    from handoverkit.human.behaviour import SimulatedHuman
    from handoverkit.metrics import EPS_ALPHA
    from handoverkit.recording import DEFAULT_TF_RATE_HZ
    from handoverkit.scenario import DualArmConfig
    from handoverkit.sim.sensors import SENSOR_PRESETS

    presets = {k: (v.rate_hz, v.latency_s) for k, v in SENSOR_PRESETS.items()}
    assert presets["touch"] == (500.0, 0.060)  # Johansson & Westling 1984
    assert presets["ft"] == (1000.0, 0.001)
    assert presets["finger"] == (500.0, 0.002)
    assert presets["tracker"] == (120.0, 0.010)
    assert presets["vision"] == (60.0, 0.100)
    assert EPS_ALPHA == 0.05 and DEFAULT_TF_RATE_HZ == 100.0
    arms = DualArmConfig()
    assert arms.right.base_pos[0] - arms.left.base_pos[0] == pytest.approx(0.5)  # seed 001
    assert SimulatedHuman.period_s == 0.005
    assert GripperParams().touch_force_N == 1.0
    t = ThresholdParams()
    assert (t.stop_distance_m, t.release_alpha) == (0.10, 0.2)  # seed 000 VI-3
    assert (t.carry_ramp_s, t.raise_m) == (0.3, 0.02)
