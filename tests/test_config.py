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
