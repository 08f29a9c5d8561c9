"""A synthetic wrist F/T stream of a handover, with its ground truth.

No physics engine: the giver's hand holds an object still while its load
share ``alpha`` falls from 1 to 0, and the stream is what the giver's wrist
sensor would read. It drives the load-share estimator's tests and the
demonstration ``examples/synthetic_ft.py``.

The story, on a uniform 1 kHz grid:

1. ``[0, t_transfer_start_s)``: the giver holds the object alone and still
   (``alpha = 1``), the static period a calibration uses (seed 000 VI-2).
2. ``[t_transfer_start_s, + transfer_duration_s]``: the receiver takes the
   load. The giver's share follows a minimum-jerk ramp
   ``alpha(t) = 1 - s(tau)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, so the
   transfer starts and ends smoothly and lasts 0.4 s by default, inside the
   300-500 ms that human handovers take (seed 000 II-A). Meanwhile the
   receiver squeezes: it presses the object toward the giver (world -x) with
   ``squeeze_N * sin^2(pi tau)``, which the giver's hand resists, so the
   giver's internal wrench (eq. 2) is ``u_int = [squeeze(t), 0, 0, 0, 0, 0]``
   and its load share is unchanged by it.
3. Afterwards the receiver holds the object (``alpha = 0``) and the giver's
   hand, still closed, carries only itself.

Readings follow the F/T convention of :mod:`handoverkit.estimation.load_share`
(sensor frame, the tool side's wrench on the arm side at the sensor origin),
from :func:`ft_reading_from_hand_wrench`, plus a constant bias and white
noise; NaN faults can be injected. All random draws come from
``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from handoverkit.errors import ConfigError, InputError, PhysicsError
from handoverkit.estimation.load_share import LoadShareParams
from handoverkit.mechanics import GRAVITY
from handoverkit.motion.minimum_jerk import minimum_jerk
from handoverkit.spatial import check_unit_quat, matrix_from_quat

__all__ = [
    "SyntheticStream",
    "SyntheticStreamParams",
    "ft_reading_from_hand_wrench",
    "synthetic_handover_stream",
]

# The sensor's z axis along world +x, like the robot hand's approach axis at the
# handover in the handoverkit scenes (scenario.Q_WORLD_ROBOT_HAND).
_Q_APPROACH_X = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)


def ft_reading_from_hand_wrench(
    u_hand_on_object: object,
    R_world_ft: object,
    hand_mass_kg: float,
    p_ft_hand_com: object,
    p_ft_grasp: object,
    accel_world: object | None = None,
) -> np.ndarray:
    """Noise-free F/T reading for a hand applying a given wrench on the object (forward model).

    Newton-Euler on the hand (mass ``m_h``, CoM ``r_hc = R p_ft_hand_com`` from
    the sensor origin, grasp at ``r_gr = R p_ft_grasp``; its rotational inertia
    neglected), in the world frame: the arm holds the hand with ``F_arm =
    m_h (a - g) + f_ho`` and the sensor reads the opposite, the tool side on
    the arm side::

        f_tool   = m_h (g - a) - f_ho
        tau_tool = r_hc x m_h (g - a) - r_gr x f_ho - tau_ho      (about the sensor origin)

    returned in the sensor frame (``R^T``). At rest with the object held alone
    (``f_ho = -m g``, ``tau_ho = 0``) this is the weight of hand and object,
    ``(m_h + m) g``.

    Args:
        u_hand_on_object: ``[f_ho; tau_ho]`` the hand applies on the object,
            torque about the grasp point, world frame, ``(..., 6)``, N and N m.
        R_world_ft: sensor orientation, ``(3, 3)`` or ``(..., 3, 3)``.
        hand_mass_kg: mass below the sensor, object excluded, kg.
        p_ft_hand_com: hand CoM in the sensor frame, ``(3,)``, m.
        p_ft_grasp: grasp point in the sensor frame, ``(3,)``, m.
        accel_world: hand linear acceleration, ``(..., 3)``, m/s^2; ``None`` is rest.

    Returns:
        The reading ``[f; tau]`` in the sensor frame, ``(..., 6)``.

    Raises:
        InputError: wrong shapes.
    """
    u = np.asarray(u_hand_on_object, dtype=float)
    R = np.asarray(R_world_ft, dtype=float)
    if u.shape[-1:] != (6,) or R.shape[-2:] != (3, 3):
        raise InputError(
            "ft_reading_from_hand_wrench: expected u_hand_on_object (..., 6) and "
            f"R_world_ft (..., 3, 3), got {u.shape} and {R.shape}"
        )
    g = np.asarray(GRAVITY) if accel_world is None else GRAVITY - np.asarray(accel_world, float)
    r_hc = np.einsum("...ij,j->...i", R, np.asarray(p_ft_hand_com, dtype=float))
    r_gr = np.einsum("...ij,j->...i", R, np.asarray(p_ft_grasp, dtype=float))
    f_ho, tau_ho = u[..., :3], u[..., 3:]
    f_tool = hand_mass_kg * g - f_ho
    tau_tool = np.cross(r_hc, hand_mass_kg * g) - np.cross(r_gr, f_ho) - tau_ho
    Rt = np.swapaxes(R, -1, -2)
    return np.concatenate(
        [np.einsum("...ij,...j->...i", Rt, f_tool), np.einsum("...ij,...j->...i", Rt, tau_tool)],
        axis=-1,
    )


def _number(name: str, value: object, lo: float, strict: bool) -> float:
    if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
        if value > lo if strict else value >= lo:
            return float(value)
    err = PhysicsError if name.endswith("_kg") else ConfigError
    op = ">" if strict else ">="
    raise err(f"SyntheticStreamParams.{name}: expected a finite number {op} {lo:g}, got {value!r}")


@dataclass(frozen=True)
class SyntheticStreamParams:
    """What the synthetic handover stream contains (see the module docstring).

    Defaults: the 0.556 kg bottle of seed 000 VI-2, a 0.4 s transfer (seed 000
    II-A: 300-500 ms), an ATI Gamma-class sensor (0.05 N, 0.002 N m noise at
    1 kHz) with a bias of a few tenths of a newton, and a 1 N squeeze.
    """

    seed: int = 0  # every random draw: numpy.random.default_rng(seed)
    duration_s: float = 2.0  # s, stream length
    t_transfer_start_s: float = 1.0  # s, end of the static period (calibrate before this)
    transfer_duration_s: float = 0.4  # s, minimum-jerk ramp of alpha from 1 to 0
    object_mass_kg: float = 0.556  # kg
    hand_mass_kg: float = 1.0  # kg, below the sensor, object excluded
    p_ft_hand_com: tuple[float, float, float] = (0.0, 0.0, 0.05)  # m, sensor frame
    p_ft_grasp: tuple[float, float, float] = (0.0, 0.0, 0.12)  # m, sensor frame (= object CoM)
    q_world_ft: tuple[float, float, float, float] = _Q_APPROACH_X  # sensor z along world +x
    noise_force_N: float = 0.05  # N, white noise 1-sigma per axis
    noise_torque_Nm: float = 0.002  # N m, white noise 1-sigma per axis
    bias_ft: tuple[float, float, float, float, float, float] = (0.8, -0.5, 1.2, 0.03, -0.02, 0.01)
    rate_hz: float = 1000.0  # Hz
    squeeze_N: float = 1.0  # N, peak of the receiver's squeeze (sin^2 bump over the transfer)
    nan_every: int = 0  # every k-th sample after the static period is NaN; 0 = none
    nan_prob: float = 0.0  # probability that any sample after the static period is NaN

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(
                f"SyntheticStreamParams.seed: expected an integer >= 0, got {self.seed!r}"
            )
        _number("duration_s", self.duration_s, 0.0, strict=True)
        _number("t_transfer_start_s", self.t_transfer_start_s, 0.0, strict=False)
        _number("transfer_duration_s", self.transfer_duration_s, 0.0, strict=True)
        if self.t_transfer_start_s + self.transfer_duration_s > self.duration_s:
            raise ConfigError(
                "SyntheticStreamParams.duration_s: expected >= t_transfer_start_s + "
                f"transfer_duration_s = {self.t_transfer_start_s + self.transfer_duration_s} s, "
                f"got {self.duration_s}"
            )
        _number("object_mass_kg", self.object_mass_kg, 0.0, strict=True)
        _number("hand_mass_kg", self.hand_mass_kg, 0.0, strict=False)
        _number("noise_force_N", self.noise_force_N, 0.0, strict=False)
        _number("noise_torque_Nm", self.noise_torque_Nm, 0.0, strict=False)
        _number("rate_hz", self.rate_hz, 0.0, strict=True)
        _number("squeeze_N", self.squeeze_N, 0.0, strict=False)
        _number("nan_prob", self.nan_prob, 0.0, strict=False)
        if self.nan_prob > 1.0:
            raise ConfigError(f"SyntheticStreamParams.nan_prob: expected <= 1, got {self.nan_prob}")
        k = self.nan_every
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise ConfigError(
                f"SyntheticStreamParams.nan_every: expected an integer >= 0, got {k!r}"
            )
        for name, n in (("p_ft_hand_com", 3), ("p_ft_grasp", 3), ("bias_ft", 6)):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ConfigError(
                    f"SyntheticStreamParams.{name}: expected {n} finite numbers, "
                    f"got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, tuple(float(x) for x in v))
        try:
            q = check_unit_quat(self.q_world_ft, "SyntheticStreamParams.q_world_ft", tol=1e-6)
        except InputError as exc:
            raise ConfigError(str(exc)) from None
        object.__setattr__(self, "q_world_ft", tuple(float(x) for x in q))

    def load_share_params(self, **overrides: Any) -> LoadShareParams:
        """Estimator parameters that match this stream's hand and object (plus ``overrides``)."""
        fields: dict[str, Any] = {
            "object_mass_kg": self.object_mass_kg,
            "hand_mass_kg": self.hand_mass_kg,
            "p_ft_hand_com": self.p_ft_hand_com,
            "p_ft_grasp": self.p_ft_grasp,
        }
        fields.update(overrides)
        return LoadShareParams(**fields)


@dataclass(frozen=True)
class SyntheticStream:
    """A synthetic F/T stream and its ground truth.

    Attributes:
        params: what generated it.
        t_s: stamps ``(n,)``, s, uniform at ``rate_hz`` from 0.
        wrench_ft: raw readings ``[f; tau]``, sensor frame, ``(n, 6)``, N and N m
            (NaN rows where faults were injected).
        q_world_ft: sensor orientation per sample, ``(n, 4)``.
        alpha_true: the giver's true load share, ``(n,)``.
        u_int_true: the giver's true internal wrench about the object CoM,
            world frame, ``(n, 6)``.
        u_hand_true: the wrench the giver's hand applies on the object, about
            the CoM, world frame, ``(n, 6)``.
    """

    params: SyntheticStreamParams
    t_s: np.ndarray
    wrench_ft: np.ndarray
    q_world_ft: np.ndarray
    alpha_true: np.ndarray
    u_int_true: np.ndarray
    u_hand_true: np.ndarray

    @property
    def static_mask(self) -> np.ndarray:
        """``(n,)`` bool: samples of the static period before the transfer."""
        return self.t_s < self.params.t_transfer_start_s

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def synthetic_handover_stream(params: SyntheticStreamParams | None = None) -> SyntheticStream:
    """Generate the synthetic handover stream described in the module docstring.

    Args:
        params: stream parameters; ``None`` uses the defaults.

    Returns:
        The stream with its ground truth.
    """
    p = params if params is not None else SyntheticStreamParams()
    rng = np.random.default_rng(p.seed)
    n = math.floor(p.duration_s * p.rate_hz + 1e-9) + 1
    t = np.arange(n) / p.rate_hz
    tau = np.clip((t - p.t_transfer_start_s) / p.transfer_duration_s, 0.0, 1.0)
    s, _, _ = minimum_jerk(0.0, 1.0, 1.0, tau)  # normalised minimum-jerk profile
    alpha = 1.0 - s
    squeeze = p.squeeze_N * np.sin(np.pi * tau) ** 2
    weight = -p.object_mass_kg * np.asarray(GRAVITY)  # holds the object up, (3,)
    u_int = np.zeros((n, 6))
    u_int[:, 0] = squeeze  # the giver pushes back (+x) against the receiver's press (-x)
    u_hand = u_int.copy()
    u_hand[:, :3] += alpha[:, None] * weight
    R = matrix_from_quat(np.asarray(p.q_world_ft))
    clean = ft_reading_from_hand_wrench(u_hand, R, p.hand_mass_kg, p.p_ft_hand_com, p.p_ft_grasp)
    noise_std = np.array([p.noise_force_N] * 3 + [p.noise_torque_Nm] * 3)
    wrench = clean + np.asarray(p.bias_ft) + rng.normal(size=(n, 6)) * noise_std
    after = t >= p.t_transfer_start_s
    bad = np.zeros(n, dtype=bool)
    if p.nan_every:
        idx = np.flatnonzero(after)
        bad[idx[p.nan_every - 1 :: p.nan_every]] = True
    if p.nan_prob > 0.0:
        bad |= after & (rng.random(n) < p.nan_prob)
    wrench[bad] = np.nan
    q = np.broadcast_to(np.asarray(p.q_world_ft), (n, 4)).copy()
    return SyntheticStream(p, t, wrench, q, alpha, u_int, u_hand)
