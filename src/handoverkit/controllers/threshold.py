"""The threshold-based baseline handover controller (seed 000 VI-3).

As **giver** the robot "first applies a constant grip force (the same as in
our controller) to grasp the object. Then the robot approaches the handover
pose and stops at a distance of 0.1 m from it. The robot waits until the
sensed load share is lower than a hand-tuned threshold of alpha_g = 0.2 and
then completely opens the hand in an open-loop fashion." As **receiver** it
does the mirror: approach the object in the partner's hand with the hand
open, close when the fingers touch it, and pull back once it is grasped,
taking the object's known weight (a feed-forward ramp to ``m_o g``) so that a
giver waiting for its load to drop, such as a robot, feels it go.

Everything it uses is sensed: the partner's hand from the tracker (the
handover pose is predicted from it, seed 000 V-C), its own load share from
the wrist F/T sensor tared during the static calibration period (seed 000
VI-2), contact from its finger-force pads. The phases are discrete by
design: this is the switching strategy the fluid controller is compared with.

Known-grasp prior (a receiver does not see the object): it assumes the object
stands upright (object frame = world frame, as every scene starts it) and is
held by the partner at the object's giver grasp point, i.e. that the object's
receiver grasp point sits at ``grasp_offset_receiver - grasp_offset_giver``
from the tracked partner hand. A tilted object is found by the final advance
(close on finger contact, a wrist-force bump or a stall) and by the retries
along the approach axis, not by sight; seeing the object is the visual-cue
controller's job (seed 004).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handoverkit.controllers.context import ControllerContext
from handoverkit.controllers.sensing import RobotSensing
from handoverkit.errors import ConfigError
from handoverkit.motion.target_shaper import TargetShaper
from handoverkit.party import Command, Observation, Role


@dataclass(frozen=True)
class ThresholdParams:
    """Parameters of the threshold baseline (defaults from seed 000 VI-3).

    Attributes:
        grip_force_N: constant grip force while holding, N.
        stop_distance_m: the giver stops this far short of the predicted
            handover pose (0.1 m in seed 000 VI-3).
        release_alpha: open the hand when the sensed own load share drops
            below this (0.2 in seed 000 VI-3).
        contact_force_N: finger normal force that counts as touching, N.
        grasped_fraction: the receiver counts the object as grasped when the
            sensed grip reaches this fraction of ``grip_force_N``.
        arrive_tol_m: distance to the approach goal that counts as arrived.
        approach_speed_mps: speed limit of the commanded target, m/s.
        pregrasp_m: a receiver stops this far back along its approach axis
            before the final advance onto the object, m.
        pull_distance_m: how far a receiver pulls back once grasped, m.
        retract_delay_s: a giver waits this long after opening before retracting.
        stall_s: a receiver that makes no progress this long within 5 cm of the
            grasp point closes there (its palm has met a deep object), s.
        grasp_timeout_s: a receiver whose closing hand has not grasped after
            this long (or closed past the object) opens and approaches again, s.
        ft_contact_N: wrist force (tared, empty hand) that a receiver's final
            advance takes as touching the object, N.
        carry_ramp_s: once grasped, a receiver takes the load before it pulls:
            over this long it ramps an upward feed-forward force to the
            object's known weight ``m_o g`` and raises its hand by
            ``raise_m`` (the mirror of the giver's wait for its load to drop:
            a giver that releases on its sensed load share, such as a robot,
            feels it go; without it two stiff hands pull on one object, a
            stalemate), s. 0 pulls at once, without feed-forward.
        raise_m: how far a receiver raises its hand while taking the load, m
            (the human receiver ends higher too, seed 000 Fig. 7).
        accel_filter_s: time constant of the low pass on the differentiated
            twist that gives the hand acceleration the load-share estimator
            compensates (the hand's and the object's inertial force), s.
        stiffness: Cartesian stiffness ``[k_p x3, k_o x3]``, N/m and N m/rad.
    """

    grip_force_N: float = 20.0
    stop_distance_m: float = 0.10
    release_alpha: float = 0.2
    contact_force_N: float = 1.5
    grasped_fraction: float = 0.8
    arrive_tol_m: float = 0.01
    approach_speed_mps: float = 0.35
    pregrasp_m: float = 0.06
    pull_distance_m: float = 0.20
    retract_delay_s: float = 0.3
    stall_s: float = 0.25
    grasp_timeout_s: float = 1.0
    ft_contact_N: float = 3.0
    carry_ramp_s: float = 0.3
    raise_m: float = 0.02
    accel_filter_s: float = 0.01
    stiffness: tuple[float, ...] = (600.0, 600.0, 600.0, 30.0, 30.0, 30.0)

    def __post_init__(self) -> None:
        positive = (
            "grip_force_N",
            "contact_force_N",
            "arrive_tol_m",
            "approach_speed_mps",
        )
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"ThresholdParams.{name}: expected > 0, got {v!r}")
        for name in (
            "stop_distance_m",
            "pregrasp_m",
            "pull_distance_m",
            "retract_delay_s",
            "stall_s",
            "grasp_timeout_s",
            "ft_contact_N",
            "carry_ramp_s",
            "raise_m",
            "accel_filter_s",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"ThresholdParams.{name}: expected >= 0, got {v!r}")
        if not 0.0 < self.release_alpha < 1.0:
            raise ConfigError(
                f"ThresholdParams.release_alpha: expected in (0, 1), got {self.release_alpha!r}"
            )
        if not 0.0 < self.grasped_fraction <= 1.0:
            raise ConfigError(
                "ThresholdParams.grasped_fraction: expected in (0, 1], "
                f"got {self.grasped_fraction!r}"
            )
        k = np.asarray(self.stiffness, dtype=float)
        if k.shape != (6,) or np.any(~np.isfinite(k)) or np.any(k < 0):
            raise ConfigError(
                f"ThresholdParams.stiffness: expected 6 finite values >= 0, got {self.stiffness!r}"
            )


_SEARCH_M = (0.0, 0.03, -0.02, 0.015)
"""Receiver's retries: shifts of the grasp point along the approach axis, m."""


class ThresholdController:
    """Seed 000 VI-3 baseline as a :class:`~handoverkit.party.Party`.

    Giver phases: ``calibrate`` -> ``approach`` -> ``wait`` -> ``release`` ->
    ``retract``. A bad F/T sample (NaN, missing, an outlier) never moves the
    phase machine: the estimator holds its last good load share, so the grip
    is held, and the count of rejected samples is reported in the
    ``ft_bad_samples`` signal.

    Receiver phases: ``calibrate`` -> ``approach`` (to a pre-grasp pose, then
    advancing as deep as the hand allows) -> ``close`` (on finger contact, a
    wrist-force bump, a stall or arrival) -> ``take`` (the load) -> ``pull``;
    a grasp that misses goes ``close`` -> ``reopen`` -> ``approach`` and tries
    again.

    Before the "go" cue the arm holds its start pose; between
    the "calibrate" and "go" cues it feeds the F/T samples to the tare.

    Args:
        context: what the controller knows before the trial.
        params: the baseline's parameters.
        compiled: passed to the predictor, the load-share estimator and the
            target shaper (their numba kernels; ``None``:
            :data:`handoverkit.jit.ENABLED`, ``False``: the numpy references).
    """

    name = "threshold"

    def __init__(
        self,
        context: ControllerContext,
        params: ThresholdParams | None = None,
        *,
        compiled: bool | None = None,
    ) -> None:
        self.context = context
        self.params = params or ThresholdParams()
        self.role = context.role
        obj = context.object
        self._obj = obj
        hand = context.hand
        # The load share from the wrist F/T (the hand's and the object's inertial
        # force removed with the hand's own acceleration) and the partner's
        # predicted handover point.
        self._sensing = RobotSensing(
            context, accel_filter_s=self.params.accel_filter_s, compiled=compiled
        )
        self._predictor = self._sensing.predictor
        self._stiffness = np.asarray(self.params.stiffness, dtype=float)
        self._weight_N = context.weight_N  # m_o g, N
        self._zero6 = np.zeros(6)
        self._dt_s = float(context.dt_s)
        self._q_hand = np.asarray(context.start_quat, dtype=float)
        self._shaper = TargetShaper(
            np.asarray(context.start_pos, dtype=float),
            max_speed_mps=self.params.approach_speed_mps,
            compiled=compiled,
        )
        # Where the robot holds the object relative to where the partner holds it.
        self._offset_partner_to_own = context.offset_partner_to_own
        self._offset_xyz = tuple(self._offset_partner_to_own.tolist())
        # A deep object would meet the palm before the pads reach its grasp point:
        # stop that much short along the approach axis (object frame = world).
        self._approach_axis = context.approach_axis
        self._axis_xyz = tuple(self._approach_axis.tolist())
        self._standoff = obj.grasp_standoff_m(self._approach_axis, hand.palm_clearance_m)
        depth = obj.half_extent_m(self._approach_axis)
        self._insert = max(0.0, hand.palm_clearance_m - depth - 0.005)  # room behind the pads
        self._reset_state()

    def _reset_state(self) -> None:
        self.phase = "calibrate"
        self._sensing.reset()
        self._t_phase = 0.0
        self._goal = np.asarray(self.context.start_pos, dtype=float).copy()
        self._grip = self.params.grip_force_N if self.role is Role.GIVER else 0.0
        self._t_moving = 0.0
        self._n_retries = 0
        self._final = False
        self._goals_key: tuple[np.ndarray, int] | None = None
        self._goals: tuple[np.ndarray, np.ndarray] | None = None
        self._pre_xyz = self._deep_xyz = (0.0, 0.0, 0.0)
        self._p_ho_of: np.ndarray | None = None
        self._p_ho = (0.0, 0.0, 0.0)

    def reset(self, obs: Observation) -> None:
        """Start a trial holding the current pose."""
        self._reset_state()
        self._shaper.reset(obs.p_world_ee)
        self._goal = obs.p_world_ee.copy()
        self._t_phase = obs.t_s

    # -- sensing ------------------------------------------------------------

    @property
    def _alpha(self) -> float:
        return self._sensing.alpha

    @property
    def _f_contact(self) -> float:
        return self._sensing.f_contact_N

    @property
    def _calibrated(self) -> bool:
        return self._sensing.calibrated

    def _enter(self, phase: str, t: float) -> None:
        self.phase = phase
        self._t_phase = t

    # -- the tick -----------------------------------------------------------

    def step(self, obs: Observation) -> Command:
        """One control tick: sense, advance the phase machine, command."""
        t = obs.t_s
        self._sensing.update(obs)  # the calibration ends on "go", before this tick's sample
        if "go" in obs.cues:
            self._enter("approach", t)
        p = self.params
        if self.role is Role.GIVER:
            self._giver(obs, t, p)
        else:
            self._receiver(obs, t, p)
        p_cmd, v_cmd = self._shaper.step(self._goal, self._dt_s)
        twist = np.zeros(6)
        twist[:3] = v_cmd
        ff = self._zero6
        ramp_s = self.params.carry_ramp_s
        if self.phase in ("take", "pull") and ramp_s > 0.0:
            ramp = (t - self._t_phase) / ramp_s if self.phase == "take" else 1.0
            ff = np.zeros(6)
            ff[2] = self._weight_N * (ramp if ramp < 1.0 else 1.0)
        return Command(
            p_world_target=p_cmd.copy(),
            q_world_target=self._q_hand,
            twist_target=twist,
            stiffness=self._stiffness,
            wrench_ff=ff,
            grip_force_N=self._grip,
            phase=self.phase,
            signals={
                "alpha_hat": self._alpha,
                "f_hand_N": self._f_contact,
                "ft_bad_samples": float(self._sensing.n_bad),
            },
        )

    def _predicted_partner(self, obs: Observation) -> np.ndarray | None:
        """The predicted handover position of the partner's hand (seed 000 V-C), or None."""
        return self._sensing.predicted

    def _giver(self, obs: Observation, t: float, p: ThresholdParams) -> None:
        if self.phase == "approach":
            target = self._predicted_partner(obs)
            goal: list[float] | None = None  # the new goal's coordinates, when one is set
            if target is not None:
                # The partner's hand will hold the object's receiver part; the
                # robot's own grasp point then sits at the offset above it.
                h0, h1, h2 = self._handover_point(target)
                e0, e1, e2 = obs.p_world_ee.tolist()
                d0, d1, d2 = h0 - e0, h1 - e1, h2 - e2
                dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                if dist > p.stop_distance_m:
                    stop = p.stop_distance_m
                    goal = [h0 - d0 / dist * stop, h1 - d1 / dist * stop, h2 - d2 / dist * stop]
                    self._goal = np.array(goal)
            shaper = self._shaper
            g0, g1, g2 = goal if goal is not None else self._goal.tolist()
            s0, s1, s2 = shaper.p.tolist()
            arrived = math.sqrt((s0 - g0) ** 2 + (s1 - g1) ** 2 + (s2 - g2) ** 2) < p.arrive_tol_m
            if arrived and _norm(shaper.v) < 0.02 and t - self._t_phase > 0.2:
                self._goal = shaper.p.copy()
                self._enter("wait", t)
        if self.phase == "wait" and self._calibrated:
            # Only once stopped (seed 000 VI-3): while the arm moves, the hand's
            # own inertial force would read as a lost load on a light object.
            if self._alpha < p.release_alpha:
                self._grip = 0.0
                self._goal = self._shaper.p.copy()
                self._enter("release", t)
        elif self.phase == "release" and t - self._t_phase >= p.retract_delay_s:
            self._goal = np.asarray(self.context.retract_pos, dtype=float).copy()
            self._enter("retract", t)

    def _receiver(self, obs: Observation, t: float, p: ThresholdParams) -> None:
        approach_axis = self._approach_axis
        fn = obs.finger_normal_N
        if self.phase == "approach":
            target = self._predicted_partner(obs)
            if target is not None:
                # The final advance closes on contact (seed 000 VI-3). The object
                # may not be where an upright model of it in the partner's hand
                # says (a hammer tilts about the giver's pinch): after a miss the
                # next try searches further in, then further out.
                pre, deep = self._approach_goals(target, p)
                e0, e1, e2 = obs.p_world_ee.tolist()
                x0, x1, x2 = self._pre_xyz
                if math.sqrt((e0 - x0) ** 2 + (e1 - x1) ** 2 + (e2 - x2) ** 2) < 0.03:
                    self._final = True
                self._goal = deep if self._final else pre
                v0, v1, v2 = obs.twist_world_ee[:3].tolist()
                speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
                x0, x1, x2 = self._deep_xyz
                to_deep = math.sqrt((e0 - x0) ** 2 + (e1 - x1) ** 2 + (e2 - x2) ** 2)
                near = to_deep < 0.06
                if not (self._final and near and speed < 0.01):
                    self._t_moving = t
                stalled = t - self._t_moving > p.stall_s  # blocked: the palm met it
                bumped = self._final and self._f_contact > p.ft_contact_N
                arrived = self._final and to_deep < 0.5 * p.arrive_tol_m
                if _finger_range(fn)[1] > p.contact_force_N or bumped or stalled or arrived:
                    self._goal = obs.p_world_ee.copy()
                    self._grip = p.grip_force_N
                    self._enter("close", t)
        elif self.phase == "close":
            grasped = _finger_range(fn)[0] >= p.grasped_fraction * p.grip_force_N
            # Closed past the object (missed it), or no grasp in time: open and
            # approach again instead of waiting forever with an empty hand.
            missed = obs.gripper_width_m < self._obj.grip_width_m - 0.01
            if grasped:
                self._goal = obs.p_world_ee + np.array([0.0, 0.0, p.raise_m])
                self._enter("take", t)
            elif missed or t - self._t_phase > p.grasp_timeout_s:
                self._grip = 0.0
                self._final = False
                self._goal = obs.p_world_ee - approach_axis * p.pregrasp_m
                self._enter("reopen", t)
        elif self.phase == "take" and t - self._t_phase >= p.carry_ramp_s:
            self._goal = self._goal - approach_axis * p.pull_distance_m
            self._enter("pull", t)
        elif self.phase == "reopen":
            if obs.gripper_width_m >= self.context.hand.max_width_m - 0.005:
                self._n_retries += 1
                self._enter("approach", t)

    def _handover_point(self, target: np.ndarray) -> tuple[float, float, float]:
        """The giver's own grasp point at the predicted partner hand, as floats (cached)."""
        if target is not self._p_ho_of:
            self._p_ho = tuple((target + self._offset_partner_to_own).tolist())
            self._p_ho_of = target
        return self._p_ho

    def _approach_goals(
        self, target: np.ndarray, p: ThresholdParams
    ) -> tuple[np.ndarray, np.ndarray]:
        """The receiver's pre-grasp and deep goals for a predicted partner hand (cached).

        They change only with a new prediction or a retry, so they are built
        once per prediction (as arrays for the shaper, as floats for the checks).
        """
        key = (target, self._n_retries)
        if (
            self._goals_key is None
            or key[0] is not self._goals_key[0]
            or key[1] != self._goals_key[1]
        ):
            # grasp = target + offset - axis * standoff, pre = grasp - axis * pregrasp,
            # deep = grasp + axis * shift: the same operations, in floats.
            t0, t1, t2 = target.tolist()
            o0, o1, o2 = self._offset_xyz
            a0, a1, a2 = self._axis_xyz
            d = self._standoff
            g0, g1, g2 = (t0 + o0) - a0 * d, (t1 + o1) - a1 * d, (t2 + o2) - a2 * d
            d = p.pregrasp_m
            pre = (g0 - a0 * d, g1 - a1 * d, g2 - a2 * d)
            d = min(_SEARCH_M[self._n_retries % len(_SEARCH_M)], self._insert)
            deep = (g0 + a0 * d, g1 + a1 * d, g2 + a2 * d)
            self._goals = (np.array(pre), np.array(deep))
            self._pre_xyz, self._deep_xyz = pre, deep
            self._goals_key = key
        assert self._goals is not None
        return self._goals


def _norm(v: np.ndarray) -> float:
    """Euclidean norm of a ``(3,)`` array (Python floats: no numpy call overhead)."""
    x, y, z = v.tolist()
    return math.sqrt(x * x + y * y + z * z)


def _finger_range(fn: np.ndarray | None) -> tuple[float, float]:
    """Smallest and largest finger normal force; NaNs (compare False) when missing, empty or
    not finite."""
    if fn is None:
        return math.nan, math.nan
    f = fn.tolist()
    if not f:
        return math.nan, math.nan
    for x in f:
        if not math.isfinite(x):
            return math.nan, math.nan
    return min(f), max(f)
