"""Sensor models deliver at their rate, after their latency, with their noise."""

import numpy as np
import pytest

from handoverkit.errors import ConfigError
from handoverkit.sim.sensors import SENSOR_PRESETS, SampledSensor, SensorParams


def _run(sensor: SampledSensor, duration_s: float, dt_s: float = 0.001, value=None):
    """Push a ramp signal v(t) = t at 1 kHz; return delivery times, stamps and samples."""
    out = []
    last_stamp = np.nan
    sensor.reset(0.0)
    for i in range(round(duration_s / dt_s) + 1):
        t = i * dt_s
        sensor.push(t, np.full(sensor.dim, t) if value is None else value)
        sample, stamp = sensor.read(t)
        if sample is not None and stamp != last_stamp:
            out.append((t, stamp, sample.copy()))
            last_stamp = stamp
    return out


def test_rate_and_latency():
    s = SampledSensor(SensorParams(rate_hz=120.0, latency_s=0.010), 1, np.random.default_rng(0))
    out = _run(s, 1.0)
    stamps = np.array([o[1] for o in out])
    arrivals = np.array([o[0] for o in out])
    # 120 Hz on a 1 kHz grid: 120 +- 1 samples per second, never faster than the grid allows.
    assert 119 <= len(out) <= 121
    assert np.all(np.diff(stamps) >= 0.008 - 1e-9)
    assert abs(np.mean(np.diff(stamps)) - 1 / 120) < 2e-4
    # Delivered one latency after sampling (to the 1 ms grid).
    assert np.allclose(arrivals - stamps, 0.010, atol=1.01e-3)
    # The value is the one at the sampling time, not the delivery time.
    assert np.allclose([o[2][0] for o in out], stamps)


def test_noise_and_bias_statistics():
    params = SensorParams(rate_hz=1000.0, noise_std=0.05, bias=(1.0, -2.0, 0.0))
    s = SampledSensor(params, 3, np.random.default_rng(1))
    out = _run(s, 4.0, value=np.zeros(3))
    x = np.array([o[2] for o in out])
    assert np.allclose(x.mean(axis=0), [1.0, -2.0, 0.0], atol=0.01)
    assert np.allclose(x.std(axis=0), 0.05, rtol=0.1)


def test_random_bias_is_seeded():
    p = SENSOR_PRESETS["ft"]
    b1 = SampledSensor(p, 6, np.random.default_rng(3)).bias
    b2 = SampledSensor(p, 6, np.random.default_rng(3)).bias
    b3 = SampledSensor(p, 6, np.random.default_rng(4)).bias
    assert np.array_equal(b1, b2)
    assert not np.array_equal(b1, b3)


def test_nan_faults_and_dropouts():
    s = SampledSensor(SensorParams(nan_prob=0.1), 2, np.random.default_rng(2))
    x = np.array([o[2] for o in _run(s, 1.0)])
    frac_nan = np.mean(np.isnan(x[:, 0]))
    assert 0.05 < frac_nan < 0.15
    d = SampledSensor(SensorParams(dropout_prob=0.5), 1, np.random.default_rng(2))
    assert 400 < len(_run(d, 1.0)) < 600


def test_noise_mask_keeps_quaternion_clean():
    mask = np.array([1, 1, 1, 0, 0, 0, 0], dtype=bool)
    s = SampledSensor(SensorParams(noise_std=0.01), 7, np.random.default_rng(0), noise_mask=mask)
    out = _run(s, 0.1, value=np.array([0, 0, 0, 1.0, 0, 0, 0]))
    x = np.array([o[2] for o in out])
    assert np.all(x[:, 3:] == [1.0, 0, 0, 0])
    assert np.std(x[:, :3]) > 0.005


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rate_hz": 0.0},
        {"rate_hz": -5.0},
        {"latency_s": -0.1},
        {"nan_prob": 1.5},
        {"noise_std": -1.0},
    ],
)
def test_bad_params_raise(kwargs):
    with pytest.raises(ConfigError):
        SensorParams(**kwargs)
