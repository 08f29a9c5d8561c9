"""What a handover controller senses each tick: its load share and where the partner will meet it.

:class:`RobotSensing` bundles the two estimators every load-share controller
runs (seed 000 V-C, VI-2):

- the wrist F/T, tared in the static calibration window between the
  "calibrate" and "go" cues, through the
  :class:`~handoverkit.estimation.load_share.LoadShareEstimator` with the
  hand's acceleration (its own twist, differenced and low-passed) so that
  moving with the object does not read as a change of load. A bad sample
  (NaN, missing, an outlier) leaves the last good load share in place and is
  counted (:attr:`RobotSensing.n_bad`);
- the partner's tracked hand, fed to the
  :class:`~handoverkit.estimation.handover_pose.HandoverPosePredictor` at the
  tracker's rate (120 Hz), with the prediction and the hand's velocity
  (differenced tracker samples, low-passed) refreshed on each new sample.

Everything is sensed; nothing reads the simulator.
"""

from __future__ import annotations

import math

import numpy as np

from handoverkit.controllers.context import ControllerContext
from handoverkit.estimation.handover_pose import HandoverPoseParams, HandoverPosePredictor
from handoverkit.estimation.load_share import LoadShareEstimator, LoadShareParams
from handoverkit.party import Observation, Role

__all__ = ["RobotSensing"]


class RobotSensing:
    """The load share from the wrist F/T and the partner's predicted handover point.

    Args:
        context: the controller's context (role, object, hand, control period).
        accel_filter_s: time constant of the low pass on the differentiated
            twist (the hand acceleration the estimator compensates), s.
        partner_velocity_filter_s: time constant of the low pass on the
            partner hand's differenced tracker samples, s.
        compiled: passed to the estimators (their numba kernels).
    """

    def __init__(
        self,
        context: ControllerContext,
        *,
        accel_filter_s: float = 0.01,
        partner_velocity_filter_s: float = 0.03,
        compiled: bool | None = None,
    ) -> None:
        self.context = context
        hand = context.hand
        self.estimator = LoadShareEstimator(
            LoadShareParams(
                object_mass_kg=float(context.object.mass_kg),
                hand_mass_kg=float(hand.mass_kg),  # HandParams.mass_kg includes the fingers
                p_ft_hand_com=hand.com_m,
                p_ft_grasp=(0.0, 0.0, float(hand.tcp_z_m)),
            ),
            compiled=compiled,
        )
        self.predictor = HandoverPosePredictor(HandoverPoseParams(), compiled=compiled)
        dt = float(context.dt_s)
        self._dt = dt
        self._inv_dt = 1.0 / dt
        self._accel_gain = dt / (accel_filter_s + dt)
        self._tau_partner = float(partner_velocity_filter_s)
        self.reset()

    def reset(self) -> None:
        """Forget everything sensed (a new trial)."""
        giver = self.context.role is Role.GIVER
        self.alpha = 1.0 if giver else 0.0
        """The own load share, last good estimate (1 for a giver, 0 for a receiver before)."""
        self.f_contact_N = 0.0
        """The force the hand applies on the object, last good estimate, N."""
        self.n_bad = 0
        """Rejected F/T samples so far."""
        self.calibrated = False
        self.predicted: np.ndarray | None = None
        """The partner hand's predicted handover position, world, m (None before a sample)."""
        self.partner_p: np.ndarray | None = None
        """The partner hand's last tracked position, world, m."""
        self.partner_v = np.zeros(3)
        """The partner hand's velocity, low-passed differences of its tracker samples, m/s."""
        self.partner_new = False
        """Whether this tick brought a new tracker sample."""
        self._calibrating = False
        self._cal: list[np.ndarray] = []
        self._cal_q: np.ndarray | None = None
        self._t_last: float | None = None
        self._stamp = -math.inf
        self._twist_last: list[float] | None = None
        self._accel = [0.0] * 6

    def update(self, obs: Observation) -> None:
        """Take this tick's samples (call once per tick, before deciding)."""
        if "calibrate" in obs.cues:
            self._calibrating = True
        if "go" in obs.cues:
            self._finish_calibration()
        partner = obs.partner
        self.partner_new = False
        if partner is not None and partner.stamp_s > self._stamp:
            p = np.asarray(partner.p_world, dtype=float)
            if self.partner_p is not None and math.isfinite(self._stamp):
                dt = partner.stamp_s - self._stamp
                k = dt / (self._tau_partner + dt)
                p0, p1, p2 = p.tolist()
                q0, q1, q2 = self.partner_p.tolist()
                v0, v1, v2 = self.partner_v.tolist()
                self.partner_v = np.array(
                    (
                        v0 + k * ((p0 - q0) / dt - v0),
                        v1 + k * ((p1 - q1) / dt - v1),
                        v2 + k * ((p2 - q2) / dt - v2),
                    )
                )
            self._stamp = partner.stamp_s
            self.partner_p = p
            self.partner_new = True
            self.predictor.update(partner.stamp_s, partner.p_world)
            self.predicted = np.asarray(self.predictor.predict(obs.p_world_ee).p_world, dtype=float)
        w = obs.wrench_ft
        if self._calibrating and w is not None and bool(np.all(np.isfinite(w))):
            self._cal.append(w.copy())
            self._cal_q = obs.q_world_ft
            self._t_last = obs.t_s
        accel = self._hand_acceleration(obs.twist_world_ee)
        if self.calibrated:
            est = self.estimator.update(obs.t_s, w, obs.q_world_ft, accel)
            if est.valid:
                self.alpha = float(est.alpha)
                f0, f1, f2 = est.f_world_on_object.tolist()
                self.f_contact_N = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
            else:
                self.n_bad += 1

    def _finish_calibration(self) -> None:
        self._calibrating = False
        if self._cal and self._cal_q is not None and not self.calibrated:
            self.estimator.calibrate(
                np.asarray(self._cal),
                self._cal_q,
                object_in_hand=self.context.role is Role.GIVER,
                t_end_s=self._t_last,
            )
            self.calibrated = True

    def _hand_acceleration(self, twist: np.ndarray) -> np.ndarray:
        """``[a; omega_dot]`` ``(6,)``: the twist, differenced and low-passed (Python floats).

        Unrolled: a loop over the six axes costs more than their arithmetic.
        """
        v = twist.tolist()
        last = self._twist_last
        self._twist_last = v
        a = self._accel
        if last is not None and all(map(math.isfinite, v)):
            k, inv_dt = self._accel_gain, self._inv_dt
            v0, v1, v2, v3, v4, v5 = v
            l0, l1, l2, l3, l4, l5 = last
            a0, a1, a2, a3, a4, a5 = a
            a = self._accel = [
                a0 + k * ((v0 - l0) * inv_dt - a0),
                a1 + k * ((v1 - l1) * inv_dt - a1),
                a2 + k * ((v2 - l2) * inv_dt - a2),
                a3 + k * ((v3 - l3) * inv_dt - a3),
                a4 + k * ((v4 - l4) * inv_dt - a4),
                a5 + k * ((v5 - l5) * inv_dt - a5),
            ]
        return np.array(a)
