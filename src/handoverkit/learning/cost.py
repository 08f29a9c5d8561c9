"""The roll-out cost of seed 001 (eq. 18): task failure, speed, completion time, wrench, torque.

Seed 001 scores every roll-out ``k`` of a robot-to-robot handover by::

    w = [w_c, w_s, w_t, w_F, w_tau]
    c = [Phi_k, exp(1 - s_f), t_k,g / t_ref, sum_t ||F_k,t / F_r||^2, sum_t ||tau_k,t / tau_r||^2]
    J_k = w . c                                                        (18)

with the weights of Table 1, ``w = (0.35, 0.1, 0.3, 0.2, 0.05)``; ``Phi_k`` is
0 for a completed handover and 1 otherwise, ``s_f`` the roll-out's speed
factor, ``t_k,g`` the giver's release time and ``t_ref`` the demonstration's
(7.639 s, Table 1), ``F_k,t`` the estimated external wrench and ``tau_k,t``
the joint torque at sample ``t``, ``/`` element-wise.

What the seed leaves open, and the choices here:

- **The references** ``F_r`` and ``tau_r`` are not given. Table 2 scores the
  demonstration at ``cost_total = 0.65`` and ``cost_wrench = 0.2``:
  ``0.35 * 0 + 0.1 * e^0 + 0.3 * 1 + 0.2 * 1 + 0.05 * 1``, so both sums are 1
  for the demonstration. :func:`references_from_demonstration` picks them so:
  each component's reference is ``sqrt(n_components * sum over the
  demonstration of that component squared)`` over the ``n_components`` it
  used (each then adds ``1 / n_components``); a component the demonstration
  left at rest gets the largest of the others' references.
- **Which wrench.** The seed's ``F`` is the robot's *estimated external*
  wrench (a Franka's ``O_F_ext_hat_K``: the joint torques minus the model of
  the arm and its configured hand, so the hand's own weight and inertia are
  not in it). Here it is each wrist's F/T reading with the hand removed by the
  robot's own model of it (:func:`external_wrench`: the hand's mass and CoM
  from ``meta["parties"]``, its orientation and acceleration from the
  recorded TCP pose and twist, sensed by the arm's encoders), in the world
  frame at the sensor, minus its mean over the calibration window before
  "go": what the handover adds to the static hold (the held object's weight
  and the sensor's bias drop out). Without removing the hand, a 1.2 kg hand
  accelerating at the speeds PI^BB explores reads as external force growing
  like ``s_f^3`` over a roll-out (measured: that term alone kept S1 at the
  base's speed).
- **Which torque.** ``tau`` is each arm's joint effort minus its mean over the
  same window: the torque the motion and the interaction cost, not the
  gravity of a still arm.
- **Over which samples.** Both arms are summed, over every recorded sample
  (1 kHz, as the seed sums over its 1 kHz samples) from "go" to the end of
  the roll-out: :func:`rollout_end_s`, :data:`ROLLOUT_HOLD_S` after the
  giver's last touch of a completed handover (where a trial with the default
  ``hold_after_s`` ends), else the end of the trial. A shorter roll-out
  therefore sums fewer samples, as in the seed, and a demonstration recorded
  for longer (to fit its whole script) is scored over the same span as a
  roll-out.
- **Times** are measured from "go". A giver that never releases is scored at
  the end of the trial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from handoverkit.errors import ConfigError, InputError
from handoverkit.estimation.load_share import LoadShareParams, hand_wrench_from_ft
from handoverkit.estimation.smoothing import savgol
from handoverkit.spatial import matrix_from_quat
from handoverkit.trial import Trial

__all__ = [
    "CostReferences",
    "CostWeights",
    "cost_terms",
    "external_wrench",
    "references_from_demonstration",
    "rollout_cost",
    "rollout_end_s",
]

_ROLES = ("giver", "receiver")
_FLOOR = 1e-9  # below this a demonstration's component counts as unused (N, N m)
ROLLOUT_HOLD_S = 0.8
"""The cost's sums end this long after the giver's last touch of a completed handover, s
(:class:`~handoverkit.scenario.ScenarioConfig`'s default ``hold_after_s``)."""
ACCEL_WINDOW_S = 0.025
"""Savitzky-Golay window (order 2) differentiating the TCP twist into the hand's acceleration, s."""


@dataclass(frozen=True)
class CostWeights:
    """Weights of eq. 18 (seed 001 Table 1)."""

    w_c: float = 0.35  # task failure
    w_s: float = 0.1  # speed factor
    w_t: float = 0.3  # completion time
    w_F: float = 0.2  # external wrench
    w_tau: float = 0.05  # joint torque

    def __post_init__(self) -> None:
        for name, v in self.as_dict().items():
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and v >= 0
            ):
                raise ConfigError(f"CostWeights.{name}: expected a finite number >= 0, got {v!r}")

    def as_dict(self) -> dict[str, float]:
        return {
            "w_c": self.w_c,
            "w_s": self.w_s,
            "w_t": self.w_t,
            "w_F": self.w_F,
            "w_tau": self.w_tau,
        }

    def vector(self) -> np.ndarray:
        return np.array(list(self.as_dict().values()))


@dataclass(frozen=True)
class CostReferences:
    """The references of eq. 18.

    Attributes:
        t_ref_s: the demonstration's release time after "go", s (Table 1: 7.639).
        wrench_ref: ``F_r``, per F/T component ``[f; tau]``, N and N m.
        torque_ref: ``tau_r``, per joint, N m.
    """

    t_ref_s: float = 7.639
    wrench_ref: tuple[float, ...] = (1.0,) * 6
    torque_ref: tuple[float, ...] = (1.0,) * 7

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_ref_s) and self.t_ref_s > 0):
            raise ConfigError(f"CostReferences.t_ref_s: expected > 0, got {self.t_ref_s!r}")
        for name in ("wrench_ref", "torque_ref"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.ndim != 1 or len(v) == 0 or not np.all(np.isfinite(v)) or np.any(v <= 0):
                got = getattr(self, name)
                raise ConfigError(
                    f"CostReferences.{name}: expected finite numbers > 0, got {got!r}"
                )

    def to_dict(self) -> dict[str, Any]:
        return {
            "t_ref_s": self.t_ref_s,
            "wrench_ref": list(self.wrench_ref),
            "torque_ref": list(self.torque_ref),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CostReferences:
        try:
            return cls(
                t_ref_s=float(d["t_ref_s"]),
                wrench_ref=tuple(float(x) for x in d["wrench_ref"]),
                torque_ref=tuple(float(x) for x in d["torque_ref"]),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"CostReferences.from_dict: {e!r} in {d!r}") from None


def external_wrench(trial: Trial, role: str) -> tuple[np.ndarray, np.ndarray]:
    """The wrench the world exerts on ``role``'s hand, from its wrist F/T, with the hand removed.

    Inverts the F/T model of :mod:`handoverkit.estimation.load_share`
    (:func:`~handoverkit.estimation.load_share.hand_wrench_from_ft` with the
    grasp point at the sensor): ``f = R f_s - m_h (g - a)`` and ``tau = R
    tau_s - m_h (R p_hc) x (g - a)``, with ``R`` the sensor's orientation
    (the recorded TCP orientation turned back by the hand's yaw on the flange),
    ``a`` the hand's acceleration (the recorded TCP twist differentiated,
    Savitzky-Golay over :data:`ACCEL_WINDOW_S`; the hand's rotational inertia
    and the offset of its CoM from the TCP are neglected) and ``m_h``, ``p_hc``
    the hand's mass and CoM from ``meta["parties"][role]["hand"]``. The
    sensor's bias is still in it.

    Returns:
        The F/T stamps ``(n,)``, s, and ``[f; tau]`` ``(n, 6)``, world frame,
        about the sensor origin, N and N m.

    Raises:
        InputError: the trial lacks the F/T, TCP pose or twist of ``role``, or
            the hand's model (a trial recorded before it was in the meta).
    """
    meta = trial.meta
    hand = (meta.get("parties") or {}).get(role, {}).get("hand")
    if not isinstance(hand, dict):
        raise InputError(
            f"external_wrench: meta['parties'][{role!r}] has no 'hand' model "
            "(re-record the trial with this version)"
        )
    topics = [f"/{role}/{x}" for x in ("ft/wrench", "ee/pose", "ee/twist")]
    for topic in topics:
        if topic not in trial or len(trial.series(topic)) == 0:
            raise InputError(f"external_wrench: the trial has no {topic!r}")
    ft, pose, twist = (trial.series(topic) for topic in topics)
    t_f = np.asarray(ft.t, dtype=float)
    t_p = np.asarray(pose.t, dtype=float)
    # The F/T stamps lie on the TCP's 1 ms grid: take the TCP sample of each.
    k = np.clip(np.searchsorted(t_p, t_f - 1e-9), 0, len(t_p) - 1)
    v_lin = np.asarray(twist.values, dtype=float)[:, :3]
    good = np.all(np.isfinite(v_lin), axis=1)
    accel = np.zeros_like(v_lin)
    accel[good] = savgol(np.asarray(twist.t, dtype=float)[good], v_lin[good], ACCEL_WINDOW_S, 2, 1)
    yaw = float(hand["yaw_rad"])
    c, s = math.cos(yaw), math.sin(yaw)
    R_yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # flange -> hand frame
    R = matrix_from_quat(np.asarray(pose.values, dtype=float)[k, 3:7]) @ R_yaw.T
    params = LoadShareParams(
        object_mass_kg=float(meta.get("object_mass_kg") or 1.0),  # unused by the inverse model
        hand_mass_kg=float(hand["mass_kg"]),
        p_ft_hand_com=tuple(R_yaw @ np.asarray(hand["com_m"], dtype=float)),
        p_ft_grasp=(0.0, 0.0, 0.0),
    )
    return t_f, -hand_wrench_from_ft(ft.values, R, params, accel_world=accel[k])


def _series(trial: Trial, role: str, kind: str) -> tuple[np.ndarray, np.ndarray]:
    if kind == "wrench":
        return external_wrench(trial, role)
    topic = f"/{role}/joint/effort"
    if topic not in trial or len(trial.series(topic)) == 0:
        raise InputError(f"rollout cost: the trial has no {topic!r} (an r2r trial records it)")
    s = trial.series(topic)
    return np.asarray(s.t, dtype=float), np.asarray(s.values, dtype=float)


def rollout_end_s(trial: Trial) -> float:
    """Where the cost's sums end (module docstring), s of trial time."""
    meta = trial.meta
    end = float(meta.get("sim_time_s", math.inf))
    last = meta.get("giver_last_contact_s")
    if meta.get("end_reason") == "complete" and last is not None:
        return min(end, float(last) + ROLLOUT_HOLD_S)
    return end


def _deviations(trial: Trial, role: str, kind: str) -> np.ndarray:
    """``role``'s wrench or torque after "go" minus its mean over the calibration window."""
    t, v = _series(trial, role, kind)
    meta = trial.meta
    t_go = float(meta["t_go_s"])
    t_cal = float(meta.get("t_calibrate_s", 0.0))
    still = (t >= t_cal) & (t < t_go) & np.all(np.isfinite(v), axis=1)
    if not np.any(still):
        raise InputError(f"rollout cost: no {role} {kind} samples before 'go' to take the rest of")
    after = (t >= t_go) & (t <= rollout_end_s(trial)) & np.all(np.isfinite(v), axis=1)
    return v[after] - v[still].mean(axis=0)


def _energies(trial: Trial, kind: str) -> np.ndarray:
    """Per component, the sum over both arms and all samples of the squared deviation."""
    total: np.ndarray | None = None
    for role in _ROLES:
        d = _deviations(trial, role, kind)
        e = (d * d).sum(axis=0)
        total = e if total is None else total + e
    assert total is not None
    return total


def references_from_demonstration(trial: Trial, t_ref_s: float) -> CostReferences:
    """References that score the demonstration's wrench and torque sums at 1 (module docstring)."""
    refs: dict[str, tuple[float, ...]] = {}
    for kind in ("wrench", "torque"):
        e = _energies(trial, kind)
        used = e > _FLOOR * _FLOOR
        if not np.any(used):
            raise InputError(f"references_from_demonstration: the demonstration has no {kind}")
        r = np.sqrt(int(used.sum()) * e)
        r[~used] = r[used].max()  # a component the demonstration left alone: the largest
        refs[kind] = tuple(float(x) for x in r)
    return CostReferences(t_ref_s=t_ref_s, wrench_ref=refs["wrench"], torque_ref=refs["torque"])


def cost_terms(
    trial: Trial, metrics: dict[str, Any], speed_factor: float, refs: CostReferences
) -> dict[str, float]:
    """The five terms ``c`` of eq. 18 for one roll-out.

    Args:
        trial: the roll-out (an r2r trial).
        metrics: its :func:`~handoverkit.metrics.compute_metrics`.
        speed_factor: the roll-out's ``s_f``.
        refs: the references.
    """
    if not (math.isfinite(speed_factor) and speed_factor > 0):
        raise ConfigError(f"rollout cost: speed_factor expected > 0, got {speed_factor!r}")
    t_go = float(trial.meta["t_go_s"])
    t_release = metrics.get("giver_release_time_s")
    t_end = float(trial.meta.get("sim_time_s", t_go))
    t_g = (float(t_release) if t_release is not None else t_end) - t_go
    e_f = _energies(trial, "wrench")
    e_t = _energies(trial, "torque")
    f_r = np.asarray(refs.wrench_ref, dtype=float)
    t_r = np.asarray(refs.torque_ref, dtype=float)
    if len(f_r) != len(e_f) or len(t_r) != len(e_t):
        raise InputError(
            f"rollout cost: references for {len(f_r)} wrench and {len(t_r)} torque components, "
            f"the trial has {len(e_f)} and {len(e_t)}"
        )
    return {
        "failure": 0.0 if metrics.get("success") else 1.0,
        "speed": math.exp(1.0 - speed_factor),
        "time": t_g / refs.t_ref_s,
        "wrench": float(np.sum(e_f / (f_r * f_r))),
        "torque": float(np.sum(e_t / (t_r * t_r))),
    }


def rollout_cost(
    trial: Trial,
    metrics: dict[str, Any],
    speed_factor: float,
    refs: CostReferences,
    weights: CostWeights | None = None,
) -> tuple[float, dict[str, float]]:
    """``J_k`` of eq. 18 and its weighted terms (``cost_wrench`` is ``w_F`` x the wrench sum)."""
    w = weights or CostWeights()
    c = cost_terms(trial, metrics, speed_factor, refs)
    weighted = {
        "failure": w.w_c * c["failure"],
        "speed": w.w_s * c["speed"],
        "time": w.w_t * c["time"],
        "wrench": w.w_F * c["wrench"],
        "torque": w.w_tau * c["torque"],
    }
    return float(sum(weighted.values())), weighted
