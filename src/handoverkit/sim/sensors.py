"""Sensor models: sampling rate, latency, noise, bias, drift and faults.

Every simulated sensor is a :class:`SampledSensor`: the world pushes the true
value at every physics step (1 ms); the sensor takes a sample at its own rate,
corrupts it (white noise, constant bias, linear drift, optional NaN faults and
dropouts) and delivers it after its latency. A party only ever sees delivered
samples, so its controller experiences the same timing as on hardware.

Default figures (cited per sensor in :data:`SENSOR_PRESETS`):

* wrist F/T, ATI Gamma / Nano class: 1 kHz, noise 0.05 N and 0.002 N m
  (1-sigma, issue 3 and the ATI Gamma SI-65-5 resolution of 1/80 N, 1/2000 N m),
  about 1 ms of transport latency over EtherCAT/Net F/T.
* finger forces (tactile pads): 500 Hz, 0.1 N noise, 2 ms latency.
* tactile fingertips, the 6-D contact wrench per pad (seed 004 II-A and IV:
  SUNTouch sensors at 500 Hz): 500 Hz and 2 ms as the pads; the noise and
  bias figures are stated, not from a datasheet (the seed gives none):
  0.05 N and 0.2 mN m white noise, a per-trial bias of 0.1 N and 1 mN m
  (1-sigma), the order of an optical fingertip after taring.
* a person's touch (the simulated human's fingertips): 500 Hz, 0.1 N, 60 ms:
  grip-force responses to a load change start 60-80 ms after it (Johansson
  and Westling 1984, *Exp. Brain Res.* 56; Cole and Abbs 1988, *J.
  Neurophysiol.* 60), far behind a robot's tactile pads.
* partner hand tracker (OptiTrack-like): 120 Hz, 0.5 mm noise, 10 ms latency.
* a human's vision of the robot's hand and the object: 60 Hz, 2 mm, 100 ms
  (visual reaction latency of roughly 0.1 s).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from handoverkit.errors import ConfigError


def _vec(name: str, value: object, dim: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: expected a finite scalar or shape ({dim},), got {value!r}")
    return arr


@dataclass(frozen=True)
class SensorParams:
    """Timing and corruption of one sensor.

    Attributes:
        rate_hz: sampling rate, Hz (> 0).
        latency_s: delay from sampling to delivery, s (>= 0).
        noise_std: white-noise standard deviation per channel (scalar or (k,)).
        bias: constant offset per channel (scalar or (k,)).
        bias_std: standard deviation of a random bias drawn once per trial.
        drift_per_s: linear drift per channel, units per second.
        nan_prob: probability that a sample arrives as NaN (fault injection).
        dropout_prob: probability that a sample never arrives.
    """

    rate_hz: float = 1000.0  # Hz
    latency_s: float = 0.0  # s
    noise_std: float | tuple[float, ...] = 0.0
    bias: float | tuple[float, ...] = 0.0
    bias_std: float | tuple[float, ...] = 0.0
    drift_per_s: float | tuple[float, ...] = 0.0
    nan_prob: float = 0.0
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(f"SensorParams.rate_hz: expected > 0, got {self.rate_hz!r}")
        if not (np.isfinite(self.latency_s) and self.latency_s >= 0):
            raise ConfigError(f"SensorParams.latency_s: expected >= 0, got {self.latency_s!r}")
        for name in ("nan_prob", "dropout_prob"):
            p = getattr(self, name)
            if not (0.0 <= p <= 1.0):
                raise ConfigError(
                    f"SensorParams.{name}: expected a probability in [0, 1], got {p!r}"
                )
        for name in ("noise_std", "bias_std"):
            if np.any(np.asarray(getattr(self, name), dtype=float) < 0):
                raise ConfigError(
                    f"SensorParams.{name}: expected >= 0, got {getattr(self, name)!r}"
                )


SENSOR_PRESETS: dict[str, SensorParams] = {
    # ATI Gamma-class wrist sensor at 1 kHz (issue 3 §1, seed 000 VI-1).
    "ft": SensorParams(
        rate_hz=1000.0,
        latency_s=0.001,
        noise_std=(0.05, 0.05, 0.05, 0.002, 0.002, 0.002),
        bias_std=(0.5, 0.5, 0.5, 0.02, 0.02, 0.02),
        drift_per_s=0.0,
    ),
    # Tactile finger pads (issue 3 §5: finger forces at 500 Hz).
    "finger": SensorParams(rate_hz=500.0, latency_s=0.002, noise_std=0.1),
    # Tactile fingertips, [f_n, f_t1, f_t2, tau_n, tau_1, tau_2] per pad (seed 004
    # II-A, IV: SUNTouch at 500 Hz); noise and bias stated (module docstring).
    "tactile": SensorParams(
        rate_hz=500.0,
        latency_s=0.002,
        noise_std=(0.05, 0.05, 0.05, 2e-4, 2e-4, 2e-4),
        bias_std=(0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3),
    ),
    # A person's fingertips: the grip responds 60-80 ms after a load change
    # (Johansson and Westling 1984; Cole and Abbs 1988): 60 ms, the fast end.
    "touch": SensorParams(rate_hz=500.0, latency_s=0.060, noise_std=0.1),
    # OptiTrack-like marker on the partner's wrist: ~120 Hz with latency.
    "tracker": SensorParams(rate_hz=120.0, latency_s=0.010, noise_std=0.0005),
    # A person's vision of the robot hand / object: ~100 ms visual latency.
    "vision": SensorParams(rate_hz=60.0, latency_s=0.100, noise_std=0.002),
}


@dataclass
class SampledSensor:
    """A sensor channel with rate, latency and corruption.

    Args:
        params: timing and noise.
        dim: number of channels.
        rng: the trial's generator (bias, noise and faults are drawn from it).
        noise_mask: optional (k,) bool mask of channels that get noise (for
            instance position but not quaternion components of a pose).
    """

    params: SensorParams
    dim: int
    rng: np.random.Generator
    noise_mask: np.ndarray | None = None
    _next_sample_s: float = field(default=0.0, init=False)
    _queue: deque[tuple[float, float, np.ndarray]] = field(default_factory=deque, init=False)
    _latest: np.ndarray | None = field(default=None, init=False)
    _latest_stamp_s: float = field(default=float("nan"), init=False)
    _bias: np.ndarray = field(init=False)
    _noise: np.ndarray = field(init=False)
    _drift: np.ndarray = field(init=False)
    _period_s: float = field(init=False)
    _offsets: np.ndarray = field(init=False)
    _k: int = field(default=0, init=False)

    NOISE_BLOCK = 512
    """Noise is drawn this many samples at a time (one generator call instead of one per sample)."""

    def __post_init__(self) -> None:
        p = self.params
        self._noise = _vec("noise_std", p.noise_std, self.dim)
        if self.noise_mask is not None:
            self._noise = self._noise * np.asarray(self.noise_mask, dtype=float)
        bias_std = _vec("bias_std", p.bias_std, self.dim)
        self._bias = _vec("bias", p.bias, self.dim) + bias_std * self.rng.standard_normal(self.dim)
        self._drift = _vec("drift_per_s", p.drift_per_s, self.dim)
        self._period_s = 1.0 / p.rate_hz
        self._latency_s = float(p.latency_s)
        self._dropout_prob = float(p.dropout_prob)
        self._nan_prob = float(p.nan_prob)
        self._has_noise = bool(self._noise.any())
        self._has_drift = bool(self._drift.any())
        self._offsets = self._bias[None, :]
        self._k = 1  # the first sample draws the first block

    @property
    def bias(self) -> np.ndarray:
        """The bias drawn for this trial (for scoring and tests only)."""
        return self._bias.copy()

    def reset(self, t_s: float) -> None:
        """Forget queued samples; the next sample is taken at ``t_s``."""
        self._queue.clear()
        self._latest = None
        self._latest_stamp_s = float("nan")
        self._next_sample_s = t_s
        self._k = len(self._offsets)  # the next sample draws a fresh block

    def due(self, t_s: float) -> bool:
        """Whether a sample is taken at ``t_s`` (so the caller can skip building the value)."""
        return t_s + 1e-9 >= self._next_sample_s

    def push(self, t_s: float, value: np.ndarray) -> None:
        """Offer the true value at time ``t_s``; a sample is taken when due."""
        nxt = self._next_sample_s
        if t_s + 1e-9 < nxt:
            return
        # Keep the sampling grid: the next sample is one period after this one.
        period = self._period_s
        k = math.floor((t_s - nxt) / period + 1e-9) + 1.0
        self._next_sample_s = nxt + period * (k if k > 1.0 else 1.0)
        if self._dropout_prob and self.rng.random() < self._dropout_prob:
            return
        i = self._k
        if i == len(self._offsets):
            self._refill()
            i = 0
        sample = value + self._offsets[i]
        self._k = i + 1
        if self._has_drift:
            sample += self._drift * t_s
        if self._nan_prob and self.rng.random() < self._nan_prob:
            sample = np.full(self.dim, np.nan)
        self._queue.append((t_s + self._latency_s, t_s, sample))

    def _refill(self) -> None:
        """Draw the next block of bias-plus-noise offsets (the bias alone without noise)."""
        if self._has_noise:
            draws = self.rng.standard_normal((self.NOISE_BLOCK, self.dim))
            self._offsets = self._bias + self._noise * draws
        self._k = 0

    def read(self, t_s: float) -> tuple[np.ndarray | None, float]:
        """Return the newest sample delivered by ``t_s`` and its sampling stamp.

        Returns ``(None, nan)`` until the first sample arrives.
        """
        q = self._queue
        while q and q[0][0] <= t_s + 1e-9:
            _, stamp, sample = q.popleft()
            self._latest = sample
            self._latest_stamp_s = stamp
        return self._latest, self._latest_stamp_s


@dataclass(frozen=True)
class SensorsConfig:
    """Rates, latencies and noise of every simulated sensor of a scene.

    Attributes:
        ft: a robot's wrist force/torque sensor.
        finger: a robot's finger pads (force per pad).
        tactile: a robot's tactile fingertips (6-D wrench per pad); a scalar
            or 6-channel ``noise_std``/``bias``/``bias_std``/``drift_per_s``
            applies to every pad alike.
        touch: a simulated person's fingertips (their sense of touch).
        tracker: a robot's tracker of its partner's hand.
        vision: a simulated person's sight of its partner's hand and the object.
    """

    ft: SensorParams = SENSOR_PRESETS["ft"]
    finger: SensorParams = SENSOR_PRESETS["finger"]
    tactile: SensorParams = SENSOR_PRESETS["tactile"]
    touch: SensorParams = SENSOR_PRESETS["touch"]
    tracker: SensorParams = SENSOR_PRESETS["tracker"]
    vision: SensorParams = SENSOR_PRESETS["vision"]
