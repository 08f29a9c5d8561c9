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
* a robot's eye-in-hand RGB-D camera (seed 004 II-B and IV: a RealSense D435i
  at 60 Hz): :class:`CameraSensorParams`, frames delivered one period after
  capture, depth noise ``a + b z^2`` (see the class for what is assumed).
  Its timing is a :class:`CameraStream`; the images come from MuJoCo's
  renderer (:mod:`handoverkit.sim.camera`) and :func:`corrupt_camera_frame`
  turns a perfect render into what the sensor delivers.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.party import CameraFrame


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


def _camera_number(name: str, value: object, *, low: float, strict: bool, unit: str) -> float:
    """``value`` as a float; :class:`ConfigError` unless it is a finite number above ``low``."""
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(v) and (v > low if strict else v >= low)):
        op = ">" if strict else ">="
        raise ConfigError(
            f"CameraSensorParams.{name}: expected a finite number {op} {low} ({unit}), "
            f"got {value!r}"
        )
    return v


@dataclass(frozen=True)
class CameraSensorParams:
    """Timing and corruption of a robot's eye-in-hand RGB-D camera (seed 004 II-B, IV).

    Seed 004's robot carries an Intel RealSense D435i in an eye-in-hand
    configuration and runs it at 60 Hz (IV). A frame reaches the controller
    one frame period after its capture (exposure, readout and transfer; the
    timing :class:`~handoverkit.party.CameraFrame` states).

    Depth noise: a stereo camera's depth error grows with the square of the
    distance (``sigma_z = z^2 sigma_d / (f B)`` for a disparity noise
    ``sigma_d``, focal length ``f`` and baseline ``B``), so the model is
    ``sigma_z = a + b z^2``, white, per pixel. ``a = 1 mm`` and
    ``b = 0.0025 /m`` are an assumption, an approximation that stays inside
    the D435 datasheet's bound of an RMS error below 2 % at 2 m: they give
    1.1 mm at 0.2 m, 3.5 mm at 1 m and 11 mm (0.55 %) at 2 m; a unit in a lab
    scene is usually better than the datasheet's bound. Depth is 0 (no
    depth, as the RealSense SDK reports it) where the true depth is outside
    ``[min_depth_m, max_depth_m]``: 0.07 m is an assumption of the order of a
    D435i's minimum range at a low depth resolution (its minimum range falls
    with the resolution), 10 m its stated far range. The colour image gets
    white noise of 2 levels (1-sigma, of 255) per channel, an assumption for
    a well-lit indoor scene.

    Attributes:
        rate_hz: frame rate, Hz (seed 004 IV: 60 Hz).
        latency_s: capture to delivery, s; ``None`` (the default) is one frame
            period, ``1 / rate_hz`` (:attr:`delivery_delay_s`).
        depth_noise_a_m: ``a`` of ``sigma_z = a + b z^2``, m.
        depth_noise_b_per_m: ``b`` of ``sigma_z = a + b z^2``, 1/m.
        min_depth_m: the nearest depth reported, m.
        max_depth_m: the farthest depth reported, m.
        rgb_noise_std: white noise per colour channel, levels (of 0-255; at most 255).

    Raises:
        ConfigError: a rate that is not > 0, a negative latency or noise
            figure, colour noise above 255 levels, or a depth range that is
            not ``0 <= min < max``.
    """

    rate_hz: float = 60.0  # Hz
    latency_s: float | None = None  # s; None: one period
    depth_noise_a_m: float = 0.001  # m
    depth_noise_b_per_m: float = 0.0025  # 1/m
    min_depth_m: float = 0.07  # m
    max_depth_m: float = 10.0  # m
    rgb_noise_std: float = 2.0  # levels of 255

    def __post_init__(self) -> None:
        _camera_number("rate_hz", self.rate_hz, low=0.0, strict=True, unit="Hz")
        if self.latency_s is not None:
            _camera_number("latency_s", self.latency_s, low=0.0, strict=False, unit="s")
        _camera_number("depth_noise_a_m", self.depth_noise_a_m, low=0.0, strict=False, unit="m")
        _camera_number(
            "depth_noise_b_per_m", self.depth_noise_b_per_m, low=0.0, strict=False, unit="1/m"
        )
        rgb = _camera_number(
            "rgb_noise_std", self.rgb_noise_std, low=0.0, strict=False, unit="levels"
        )
        if rgb > 255.0:
            raise ConfigError(
                f"CameraSensorParams.rgb_noise_std: expected at most 255 levels, got {rgb!r}"
            )
        lo = _camera_number("min_depth_m", self.min_depth_m, low=0.0, strict=False, unit="m")
        hi = _camera_number("max_depth_m", self.max_depth_m, low=0.0, strict=True, unit="m")
        if not lo < hi:
            raise ConfigError(
                f"CameraSensorParams: expected min_depth_m < max_depth_m, got "
                f"min_depth_m={self.min_depth_m!r}, max_depth_m={self.max_depth_m!r}"
            )

    @property
    def period_s(self) -> float:
        """Time between two captures, s."""
        return 1.0 / float(self.rate_hz)

    @property
    def delivery_delay_s(self) -> float:
        """Capture to delivery, s: :attr:`latency_s`, or one period when it is ``None``."""
        return self.period_s if self.latency_s is None else float(self.latency_s)

    def depth_noise_std_m(self, depth_m: np.ndarray | float) -> np.ndarray:
        """The depth noise's standard deviation ``a + b z^2`` at depth ``z``, m (same shape)."""
        z = np.asarray(depth_m, dtype=float)
        return self.depth_noise_a_m + self.depth_noise_b_per_m * z * z


def corrupt_camera_frame(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    params: CameraSensorParams,
    rng: np.random.Generator | None,
) -> tuple[np.ndarray, np.ndarray]:
    """What the camera delivers of a perfect render: depth range, depth noise, colour noise.

    Depth is 0 wherever the true depth is outside ``[min_depth_m,
    max_depth_m]``; elsewhere it gets white noise of ``a + b z^2``
    (:class:`CameraSensorParams`). The colour image gets white noise of
    ``rgb_noise_std`` levels, rounded and clipped to 0-255: since the levels
    are integers, ``round(x + sigma n) = x + round(sigma n)``, so the rounded
    noise is drawn directly, by inverse transform from 16-bit uniform draws
    (:func:`_rounded_gaussian_table`; probabilities resolved to ``2^-16``,
    tails beyond about 4 sigma cut), at a quarter of the cost of Gaussian
    draws. Noise is drawn from ``rng`` (colour first, then depth);
    ``rng=None`` applies the range alone.

    Args:
        rgb: the render's colour image ``(h, w, 3)`` uint8.
        depth_m: its depth along the optical axis ``(h, w)``, m.
        params: the camera's figures.
        rng: the frame's noise stream, or ``None``.

    Returns:
        ``(rgb, depth_m)``: new arrays, ``(h, w, 3)`` uint8 and ``(h, w)`` float32.
    """
    img = np.asarray(rgb, dtype=np.uint8)
    z = np.asarray(depth_m, dtype=np.float32)
    valid = (z >= params.min_depth_m) & (z <= params.max_depth_m)
    if rng is not None and params.rgb_noise_std > 0.0:
        table = _rounded_gaussian_table(float(params.rgb_noise_std))
        u = np.frombuffer(rng.bytes(2 * img.size), dtype="<u2").reshape(img.shape)
        levels = table[u]  # int16, a fresh array
        levels += img
        np.clip(levels, 0, 255, out=levels)
        rgb_out = levels.astype(np.uint8)
    else:
        rgb_out = img.copy()
    if rng is not None and (params.depth_noise_a_m > 0.0 or params.depth_noise_b_per_m > 0.0):
        noisy = rng.standard_normal(z.shape, dtype=np.float32)
        noisy *= np.float32(params.depth_noise_a_m) + np.float32(params.depth_noise_b_per_m) * z * z
        noisy += z
        z = noisy
    depth_out = np.where(valid, z, np.float32(0.0)).astype(np.float32, copy=False)
    return rgb_out, depth_out


@functools.lru_cache(maxsize=8)
def _rounded_gaussian_table(sigma: float) -> np.ndarray:
    """``round(sigma n)`` for ``n ~ N(0, 1)`` by inverse transform: 65536 int16 entries.

    Entry ``i`` is the smallest integer ``k`` with ``P(round(sigma n) <= k) >=
    (i + 1/2) / 65536``, so a uniform 16-bit index gives each ``k`` with its
    probability to within ``2^-16``.
    """
    half = math.ceil(6.0 * sigma) + 1
    ks = np.arange(-half, half + 1)
    cdf = np.array([0.5 * (1.0 + math.erf((k + 0.5) / (sigma * math.sqrt(2.0)))) for k in ks])
    u = (np.arange(65536) + 0.5) / 65536.0
    table = ks[np.minimum(np.searchsorted(cdf, u), len(ks) - 1)].astype(np.int16)
    table.flags.writeable = False
    return table


class FrameSource(Protocol):
    """What renders a camera's frames (:class:`~handoverkit.sim.camera.CameraRenderer`).

    ``request`` starts a render of the model at ``qpos`` and returns at once;
    ``result`` waits for it and returns ``(rgb, depth_m)`` as the camera
    delivers it (``(h, w, 3)`` uint8, ``(h, w)`` float32 m). ``index`` names
    the request; ``noise_seed`` seeds that frame's noise.
    """

    def request(self, index: int, qpos: np.ndarray, noise_seed: int | None = None) -> None: ...

    def result(self, index: int) -> tuple[np.ndarray, np.ndarray]: ...


class CameraStream:
    """When an eye-in-hand camera captures and when its frames arrive.

    After :meth:`reset` at ``t0`` the camera captures at ``t0 + k / rate_hz``
    (on the first tick at or after each instant; the grid does not drift):
    :meth:`capture` asks its :class:`FrameSource` for a render of that
    tick's state and keeps the camera pose the robot's kinematics give then.
    :meth:`read` returns the newest frame whose ``stamp + delivery_delay_s``
    has passed, as a :class:`~handoverkit.party.CameraFrame` (one object per
    frame, the same object until the next one arrives). Rendering runs
    while the world steps the ticks in between, so a frame costs the loop
    little more than waiting for what is not rendered yet.

    Each frame's noise is seeded by one draw from ``rng`` at capture, so the
    frames depend on the simulated clock and the seed alone.

    Args:
        params: the camera's timing and noise.
        rng: this camera's own random stream.
    """

    def __init__(self, params: CameraSensorParams, rng: np.random.Generator) -> None:
        if not isinstance(params, CameraSensorParams):
            raise ConfigError(f"CameraStream.params: expected CameraSensorParams, got {params!r}")
        self.params = params
        self.rng = rng
        self._period_s = params.period_s
        self._delay_s = params.delivery_delay_s
        self._source: FrameSource | None = None
        self._next_s = 0.0
        self._index = 0
        self._pending: deque[tuple[float, int, float, np.ndarray, np.ndarray]] = deque()
        self._latest: CameraFrame | None = None

    @property
    def source(self) -> FrameSource | None:
        """The renderer frames are asked of, or ``None`` (no frames) before :meth:`reset`."""
        return self._source

    def reset(self, t_s: float, source: FrameSource | None) -> None:
        """Forget pending frames; capture from ``t_s`` on through ``source`` (``None``: stop)."""
        self._source = source
        self._next_s = float(t_s)
        self._index = 0
        self._pending.clear()
        self._latest = None

    def due(self, t_s: float) -> bool:
        """Whether a frame is captured at ``t_s`` (so the caller can skip building the pose)."""
        return self._source is not None and t_s + 1e-9 >= self._next_s

    def capture(
        self, t_s: float, qpos: np.ndarray, p_world_cam: np.ndarray, q_world_cam: np.ndarray
    ) -> None:
        """Capture at ``t_s`` if due: request a render of ``qpos`` and keep the camera pose.

        Args:
            t_s: this tick's time, s (the frame's stamp).
            qpos: the model's joint positions at this tick, ``(nq,)`` (copied).
            p_world_cam: camera origin from the robot's kinematics, ``(3,)``, m.
            q_world_cam: camera orientation (OpenCV axes), ``(w, x, y, z)``.
        """
        source = self._source
        if source is None or t_s + 1e-9 < self._next_s:
            return
        k = math.floor((t_s - self._next_s) / self._period_s + 1e-9) + 1.0
        self._next_s += self._period_s * (k if k > 1.0 else 1.0)
        seed = int(self.rng.integers(0, 2**63 - 1))
        index = self._index
        self._index += 1
        source.request(index, np.array(qpos, dtype=float), seed)
        p = np.array(p_world_cam, dtype=float)
        q = np.array(q_world_cam, dtype=float)
        p.flags.writeable = False
        q.flags.writeable = False
        self._pending.append((float(t_s) + self._delay_s, index, float(t_s), p, q))

    def read(self, t_s: float) -> CameraFrame | None:
        """The newest frame delivered by ``t_s`` (waits for its render), ``None`` before any."""
        pending = self._pending
        while pending and pending[0][0] <= t_s + 1e-9:
            _, index, stamp, p, q = pending.popleft()
            assert self._source is not None  # frames are pending only with a source
            rgb, depth = self._source.result(index)
            self._latest = CameraFrame(
                stamp_s=stamp, rgb=rgb, depth_m=depth, p_world_cam=p, q_world_cam=q
            )
        return self._latest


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
        camera: a robot's eye-in-hand RGB-D camera (used by robots that have one,
            :attr:`~handoverkit.sim.scene.RobotBodySpec.camera`).
    """

    ft: SensorParams = SENSOR_PRESETS["ft"]
    finger: SensorParams = SENSOR_PRESETS["finger"]
    tactile: SensorParams = SENSOR_PRESETS["tactile"]
    touch: SensorParams = SENSOR_PRESETS["touch"]
    tracker: SensorParams = SENSOR_PRESETS["tracker"]
    vision: SensorParams = SENSOR_PRESETS["vision"]
    camera: CameraSensorParams = CameraSensorParams()
