"""Seed 004's handover state machines driven by haptic cues (Section III, Fig. 5).

Both machines start on a cue from a :class:`~handoverkit.perception.cues.CueSource`
(a gesture in seed 004; :class:`~handoverkit.perception.cues.ScriptedCueSource`
where there is no camera), hold the object with the slip-avoiding grasp-force
law of seed 004 II-A (:class:`~handoverkit.control.grasp_force.GraspForceController`,
one per fingertip, the hand squeezing with the larger of the two), and read the
haptic cues from the tactile fingertips: the force the object exerts on them in
the world frame, ``f^w`` (:mod:`handoverkit.estimation.tactile`), low-pass
filtered (``cue_filter_s``).

**Sign conventions.** ``f^w`` is the force *the object exerts on the robot's
fingertips*, world frame, z up (gravity along -z). Holding the object alone
and still, the robot reads ``f_z^w = f_z,i^w = -m g < 0``. ``f_pull`` is
``f^w`` along ``y_pull``, the gripper's approach axis projected on the world
xy-plane (:func:`~handoverkit.estimation.tactile.pulling_direction`): positive
when the partner draws the object away from the robot. With these signs the
conditions of seed 004 read literally:

- eq. 17, *Sharing*: ``f_z^w > nu_s f_z,i^w`` (the robot carries less than
  ``nu_s`` of the weight it measured);
- eq. 18, *abort* (back to *Wait*): ``f_z^w < nu_w f_z,i^w`` (it carries
  ``nu_w`` of it again);
- eq. 19, *Release*: ``f_z^w > phi_z or f_pull > phi_p`` (the partner lifts
  the object off the fingers, or pulls it toward itself).

Table I: ``nu_w = 0.98``, ``nu_s = 0.5``, ``phi_z = 1.0`` N, ``phi_p = 0.6`` N.

**R2H** (robot gives, Fig. 5 bottom; phases as recorded): ``cue_wait`` (hold
the object, dynamic slip avoidance) -> [``pick``: with a shelf
(``ControllerContext.shelf_tcp``) the object starts there; the hand goes to a
pre-grasp behind it, advances, closes and lifts it] -> ``init`` (still and
untouched: average ``f_z^w`` over ``weight_window_s``, that is ``f_z,i^w``) ->
``approach`` (to the handover location: the partner's hand as predicted from
the tracker, seed 000 V-C, ``stop_distance_m`` short of it; the cue's location
until there is a prediction; it stops where it is once the partner's hand is
within ``stop_distance_m`` of the object) -> ``wait`` (dynamic mode) <-> ``sharing``
(static mode; eq. 17 in, eq. 18 out) -> ``release`` (eq. 19; open) ->
``retract``. A partner who takes hold before the robot has arrived (the
simulated people reach to meet it) sends ``approach`` straight to
``sharing`` by eq. 17, and the robot stops where it is: the paper's robot
waits at the location before the person grasps.

**H2R** (robot receives, Fig. 5 top): ``cue_wait`` (hand open) ->
``approach`` (to a pre-grasp behind the object in the person's hand, then
onto it; the person's hand from the tracker, the object assumed upright at
its giver grasp point as :mod:`~handoverkit.controllers.threshold` does) ->
``grasp`` (close on first fingertip contact or arrival; dynamic slip
avoidance once both fingertips touch) -> ``move_back`` (the haptic cue to the
giver: the hand moves ``move_back_m`` away along its approach axis) ->
``place`` (with a shelf: above the spot, down until the shelf carries the
object, open, back off) or ``hold`` (no shelf: carry it to the retract pose)
-> ``retract``. Two choices the seed leaves open: the robot leaves
*Move Back* only once it carries ``nu_w`` of the object's known weight (eq.
18's level: the giver has let go), and a grasp that closes on nothing (the
opening shrinks 1 cm past the object's width) opens and approaches again.

With an empty hand (H2R, or R2H from the shelf) the fingertips are tared
while the machine waits for its cue: their mean reading while no pad
touches anything is subtracted from then on (the seed group tares before
every grasp); a hand that starts holding the object keeps the raw readings.

A bad tactile sample (NaN, a wrong shape) never moves the machine or the
grip: the last good force and grip command are held and ``tactile_bad_samples``
counts them. A fingertip that reads no contact while the hand holds the
object keeps the last grasp force for ``contact_loss_hold_s`` before the
law's floor applies. The machines expect a person as partner (a receiver
that lifts its share, a giver that lets go when pulled): they run in r2h and
h2r, not against each other. Every tick records the state (``Command.phase``) and the cue
signals ``f_z_N``, ``f_pull_N``, ``sharing_level_N``, ``abort_level_N``,
``phi_z_N``, ``phi_p_N``, the grip law's ``f_n_ls_N``, ``f_n_dynamic_N`` and
``slip_omega_radps`` (the larger-command finger's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from handoverkit.control.grasp_force import GraspForceController, GraspForceParams, GraspMode
from handoverkit.controllers.context import ControllerContext
from handoverkit.controllers.vision import FaceServo, FaceServoParams, FaceServoStep
from handoverkit.errors import ConfigError
from handoverkit.estimation.handover_pose import HandoverPoseParams, HandoverPosePredictor
from handoverkit.estimation.tactile import FingertipForces, pulling_direction
from handoverkit.motion.target_shaper import TargetShaper
from handoverkit.party import CameraFrame, Command, Observation, Role
from handoverkit.perception.cues import Cue, CueKind, CueSource, ScriptedCueSource
from handoverkit.perception.gestures import VisibleScriptedGestureSource
from handoverkit.perception.textures import textured_face
from handoverkit.spatial import integrate_quat, quat_error, rotate

__all__ = ["HapticFsmController", "HapticFsmParams"]

_DYNAMIC_STATES = frozenset(
    ("cue_wait", "pick", "init", "approach", "wait", "grasp", "move_back", "place", "hold")
)
"""States whose slip avoidance runs in dynamic mode (seed 004 III; *Sharing* is static)."""

_VS_START_DISTANCE_M = 0.05
"""The servo starts once the hand is this close to the predicted pre-grasp and the
partner's hand this close to where the prediction says it stops (it presents), m."""
_UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])  # the object's orientation every scene starts with

_VS_SIGNALS = (
    "vs_error_m",
    "vs_v_cl_mps",
    "vs_w_cl_radps",
    "vs_v_d_mps",
    "vs_w_d_radps",
    "vs_tracked",
    "vs_zncc",
)
"""Recorded with a camera (seed 004 Fig. 6): the feature error norm; the norms of the
closed-loop (``v_cl``) and disturbance (``-v_d_hat``) parts of the camera twist,
translational and rotational; whether the last frame was measured; its ZNCC."""


@dataclass(frozen=True)
class HapticFsmParams:
    """Parameters of the haptic state machines (module docstring).

    Table I of seed 004: ``nu_w``, ``nu_s``, ``phi_z_N``, ``phi_p_N``; the
    grasp-force law's defaults are the seed group's
    (:class:`~handoverkit.control.grasp_force.GraspForceParams`). The rest
    are this implementation's choices.

    Attributes:
        nu_w: eq. 18, back to *Wait* when ``f_z < nu_w f_z,i`` (Table I: 0.98).
        nu_s: eq. 17, *Sharing* when ``f_z > nu_s f_z,i`` (Table I: 0.5).
        phi_z_N: eq. 19, release when ``f_z > phi_z``, N (Table I: 1.0).
        phi_p_N: eq. 19, release when ``f_pull > phi_p``, N (Table I: 0.6).
        grasp: the slip-avoiding grasp-force law of each fingertip.
        cue_filter_s: time constant of the first-order low pass on ``f^w``
            that the cue conditions read, s. Not in seed 004; measured here: a
            person's fingers closing on the object jolt it for a few
            milliseconds (``f_z`` rose 3 N for one 2 ms sample, ``f_pull``
            reached 1.9 N for about 10 ms), which the raw signal would take
            for eq. 17 and then eq. 19 within 4 ms.
        weight_window_s: *Init* averages ``f_z`` over this long once still, s.
        still_speed_mps: the TCP speed below which the robot counts as still, m/s.
        approach_speed_mps: speed limit of the commanded target, m/s.
        slow_speed_mps: speed limit of a final advance or a placing descent, m/s.
        stop_distance_m: the giver stops this far short of the predicted
            handover location (as the threshold baseline, seed 000 VI-3), m.
        arrive_tol_m: distance to a goal that counts as arrived, m.
        close_force_N: grip force commanded while the fingers close, before
            both fingertips touch, N.
        pregrasp_m: a pre-grasp stands this far back along the approach axis, m.
        lift_m: how far a picked object is lifted off the shelf, m.
        move_back_m: H2R *Move Back*: how far the hand moves back along its
            approach axis, m.
        place_clearance_m: the object is brought this far above the shelf
            spot before it is lowered, m.
        retract_delay_s: after opening, the hand waits this long before it
            retracts, s.
        contact_loss_hold_s: while the hand holds the object, a fingertip that
            reads no contact keeps the last grasp force this long before the
            law's floor applies, s. Measured: a jolt lifted both pads off a
            held bottle for one 2 ms sample; the law's floor (1 N) then went to
            the gripper, which holds a command 20 ms, and the bottle fell.
        stiffness: Cartesian stiffness ``[k_p x3, k_o x3]``, N/m and N m/rad.
        vision: the visual servoing of H2R's approach, used when the
            controller's context has an eye-in-hand camera
            (:class:`~handoverkit.controllers.vision.FaceServoParams`; the
            servo's gains are seed 004 Table I's).
        h2r_sign: the hand sign that starts H2R when the cue comes from the
            camera (seed 004 III: "turn left").
        r2h_sign: the hand sign that starts R2H (seed 004 III: "turn right").
        vision_pregrasp_m: with the camera, the pre-grasp from which the servo
            starts stands this far back along the approach axis, m: farther
            than ``pregrasp_m``, because a person moves the object by a few cm
            while it waits (a nearer pre-grasp, aimed at the tracked hand, put
            the open fingers into a moving box) and the camera must see the
            face, not the fingers reach it.
        level_rate_radps: after a visually servoed grasp (the hand turned with
            the object) the hand turns back to its start orientation at this
            rate while it carries the object away, rad/s.
    """

    nu_w: float = 0.98
    nu_s: float = 0.5
    phi_z_N: float = 1.0
    phi_p_N: float = 0.6
    grasp: GraspForceParams = field(default_factory=GraspForceParams)
    cue_filter_s: float = 0.02
    weight_window_s: float = 0.2
    still_speed_mps: float = 0.01
    approach_speed_mps: float = 0.35
    slow_speed_mps: float = 0.15
    stop_distance_m: float = 0.10
    arrive_tol_m: float = 0.01
    close_force_N: float = 3.0
    pregrasp_m: float = 0.06
    lift_m: float = 0.05
    move_back_m: float = 0.15
    place_clearance_m: float = 0.04
    retract_delay_s: float = 0.3
    contact_loss_hold_s: float = 0.1
    stiffness: tuple[float, ...] = (600.0, 600.0, 600.0, 30.0, 30.0, 30.0)
    vision: FaceServoParams = field(default_factory=FaceServoParams)
    vision_pregrasp_m: float = 0.12
    h2r_sign: str = "turn left"
    r2h_sign: str = "turn right"
    level_rate_radps: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.nu_s < self.nu_w < 1.0:
            raise ConfigError(
                "HapticFsmParams: expected 0 < nu_s < nu_w < 1 (seed 004 eq. 17-18), "
                f"got nu_s={self.nu_s!r}, nu_w={self.nu_w!r}"
            )
        for name in (
            "phi_z_N",
            "phi_p_N",
            "cue_filter_s",
            "weight_window_s",
            "still_speed_mps",
            "approach_speed_mps",
            "slow_speed_mps",
            "arrive_tol_m",
            "close_force_N",
            "level_rate_radps",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and v > 0
            ):
                raise ConfigError(
                    f"HapticFsmParams.{name}: expected a finite number > 0, got {v!r}"
                )
        for name in (
            "stop_distance_m",
            "pregrasp_m",
            "lift_m",
            "move_back_m",
            "place_clearance_m",
            "vision_pregrasp_m",
            "retract_delay_s",
            "contact_loss_hold_s",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and v >= 0
            ):
                raise ConfigError(
                    f"HapticFsmParams.{name}: expected a finite number >= 0, got {v!r}"
                )
        if not isinstance(self.grasp, GraspForceParams):
            raise ConfigError(
                f"HapticFsmParams.grasp: expected GraspForceParams, got {type(self.grasp).__name__}"
            )
        if not isinstance(self.vision, FaceServoParams):
            raise ConfigError(
                "HapticFsmParams.vision: expected FaceServoParams, got "
                f"{type(self.vision).__name__}"
            )
        k = np.asarray(self.stiffness, dtype=float)
        if k.shape != (6,) or np.any(~np.isfinite(k)) or np.any(k < 0):
            raise ConfigError(
                f"HapticFsmParams.stiffness: expected 6 finite values >= 0, got {self.stiffness!r}"
            )


def _dist(a: tuple[float, ...] | list[float], b: tuple[float, ...] | list[float]) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


class HapticFsmController:
    """Seed 004's R2H (giver) and H2R (receiver) machines as a :class:`~handoverkit.party.Party`.

    Args:
        context: what the controller knows before the trial (its role picks
            the machine: giver R2H, receiver H2R).
        params: the machines' parameters.
        cues: where the start cue comes from; default a
            :class:`~handoverkit.perception.cues.ScriptedCueSource` of the
            role's kind (R2H for a giver, H2R for a receiver) on ``"go"``.
        compiled: passed to the predictor and the target shaper (their numba
            kernels; ``None``: :data:`handoverkit.jit.ENABLED`).

    Attributes:
        phase: the current state.
        f_z_init_N: the weight measured in *Init*, ``f_z,i^w`` (NaN before).
        visited: the states in the order entered (consecutive repeats merged).
    """

    name = "haptic-fsm"

    def __init__(
        self,
        context: ControllerContext,
        params: HapticFsmParams | None = None,
        *,
        cues: CueSource | None = None,
        compiled: bool | None = None,
    ) -> None:
        self.context = context
        self.params = params or HapticFsmParams()
        self.role = context.role
        kind = CueKind.R2H if self.role is Role.GIVER else CueKind.H2R
        camera = context.camera
        if cues is None:
            if camera is None:
                cues = ScriptedCueSource(kind)
            else:  # the person shows the sign at "go"; seen only with the hand in view
                sign = self.params.r2h_sign if self.role is Role.GIVER else self.params.h2r_sign
                cues = VisibleScriptedGestureSource(sign, camera, show_at_s=context.t_go_s)
        self.cues: CueSource = cues
        obj, hand = context.object, context.hand
        self._obj = obj
        self._hand = hand
        self._weight_N = context.weight_N  # m_o g, N
        self._dt_s = float(context.dt_s)
        self._q_hand = np.asarray(context.start_quat, dtype=float)
        self._stiffness = np.asarray(self.params.stiffness, dtype=float)
        self._fingers = FingertipForces(hand.pad_frames)
        self._grasp = [GraspForceController(self.params.grasp) for _ in hand.pad_frames]
        self._pull = pulling_direction(self._q_hand)
        self._axis = context.approach_axis
        self._axis_xyz = tuple(self._axis.tolist())
        self._predictor = HandoverPosePredictor(HandoverPoseParams(), compiled=compiled)
        self._shaper = TargetShaper(
            np.asarray(context.start_pos, dtype=float),
            max_speed_mps=self.params.approach_speed_mps,
            compiled=compiled,
        )
        self._offset = tuple(context.offset_partner_to_own.tolist())
        self._standoff = obj.grasp_standoff_m(self._axis, hand.palm_clearance_m)
        self._shelf = (
            None if context.shelf_tcp is None else tuple(np.asarray(context.shelf_tcp).tolist())
        )
        # Grip that holds the known weight by friction alone (seed group's mu,
        # the static margin): the command until the first tactile sample arrives.
        gp = self.params.grasp
        self._hold_grip_N = max(
            gp.static_gain * self._weight_N / (len(self._grasp) * gp.limit_surface.mu),
            gp.min_force_N,
        )
        self._zero6 = np.zeros(6)
        self.vision: FaceServo | None = None
        if camera is not None and self.role is Role.RECEIVER:
            face = textured_face(obj)
            if face is None:
                raise ConfigError(
                    f"haptic-fsm with vision: the object {obj.name!r} ({obj.geometry}) has no "
                    f"textured planar face to servo on; use a box (box-small, box-large)"
                )
            # The grasp in the object frame: the hand at its start orientation on the
            # upright object (the frame every scene starts it in), at the receiver
            # grasp point moved out by the hand's standoff, as _grasp_point aims.
            a = self._axis
            p_obj_tcp = np.asarray(obj.grasp_offset_receiver, dtype=float) - a * self._standoff
            self.vision = FaceServo(camera, face, p_obj_tcp, self._q_hand, self.params.vision)
        self._reset_state()

    # -- state --------------------------------------------------------------

    def _reset_state(self) -> None:
        holding = self.role is Role.GIVER and self._shelf is None
        self.phase = "cue_wait"
        self.visited: list[str] = ["cue_wait"]
        self._step_in = ""  # a phase's sub-step (pick, approach, place)
        self._t_phase = 0.0
        self._goal = np.asarray(self.context.start_pos, dtype=float).copy()
        self._holding = holding  # the object is (meant to be) in the hand
        self._grip = self._hold_grip_N if holding else 0.0
        self._closing = False
        self._law_grip = self._grip
        self.f_z_init_N = math.nan
        self._f = (0.0, 0.0, 0.0)
        self._f_valid = False
        self._wrench_last: np.ndarray | None = None
        self._new_sample = False
        self._t_tactile: float | None = None
        self._fn = (0.0, 0.0)
        self._n_bad = 0
        self._t_lost: float | None = None
        self._bias_sum: list[list[float]] | None = None
        self._bias_n = 0
        self._bias: list[list[float]] | None = None
        self._weight_samples: list[float] = []
        self._t_still: float | None = None
        self._cue: Cue | None = None
        self._last_partner_stamp = -math.inf
        self._predicted: tuple[float, float, float] | None = None
        self._n_retries = 0
        self._frozen = False
        self._q_hand = np.asarray(self.context.start_quat, dtype=float).copy()
        self._axis = self.context.approach_axis
        self._axis_xyz = tuple(self._axis.tolist())
        self._pull = pulling_direction(self._q_hand)
        self._servoing = False  # the visual servo drives the TCP (H2R with a camera)
        self._vs_p = np.zeros(3)
        self._vs_twist = np.zeros(6)
        self._vs_last: FaceServoStep | None = None
        self._frame_last: object = None
        self._vs_signals: dict[str, float] = {}
        if self.vision is not None:
            self.vision.stop()
            self._vs_signals = dict.fromkeys(_VS_SIGNALS, math.nan)
        self._mode = GraspMode.DYNAMIC
        for g in self._grasp:
            g.mode = GraspMode.DYNAMIC
            g.reset()

    def reset(self, obs: Observation) -> None:
        """Start a trial holding the current pose."""
        self._reset_state()
        self.cues.reset()
        self._predictor.reset()
        self._shaper.reset(obs.p_world_ee)
        self._shaper.set_max_speed(self.params.approach_speed_mps)
        self._goal = obs.p_world_ee.copy()
        self._t_phase = obs.t_s

    def _enter(self, phase: str, t: float, step: str = "") -> None:
        self.phase = phase
        self._step_in = step
        self._t_phase = t
        if self.visited[-1] != phase:
            self.visited.append(phase)

    # -- sensing ------------------------------------------------------------

    def _sense(self, obs: Observation) -> None:
        partner = obs.partner
        if partner is not None and partner.stamp_s > self._last_partner_stamp:
            self._last_partner_stamp = partner.stamp_s
            self._predictor.update(partner.stamp_s, partner.p_world)
            pred = self._predictor.predict(obs.p_world_ee)
            self._predicted = tuple(np.asarray(pred.p_world, dtype=float).tolist())
        w = obs.finger_wrench
        self._new_sample = w is not None and w is not self._wrench_last
        if w is None or not self._new_sample:
            return  # no new tactile sample this tick (500 Hz)
        self._wrench_last = w
        t = obs.t_s
        dt = t - self._t_tactile if self._t_tactile is not None else 2.0 * self._dt_s
        self._t_tactile = t
        rows = w.tolist()
        if self.phase == "cue_wait" and not self._holding:
            self._tare_add(rows)
        bias = self._bias
        if bias is not None and len(rows) == len(bias):
            rows = [
                [a - b for a, b in zip(r, rb, strict=True)]
                for r, rb in zip(rows, bias, strict=True)
            ]
        f = self._fingers.update(rows, obs.q_world_ee)
        if f is None:
            self._n_bad += 1
            return
        if self._f_valid:
            k = dt / (self.params.cue_filter_s + dt)
            f0, f1, f2 = self._f
            self._f = (f0 + k * (f[0] - f0), f1 + k * (f[1] - f1), f2 + k * (f[2] - f2))
        else:
            self._f = f
        self._f_valid = True
        self._fn = (rows[0][0], rows[-1][0])
        law = 0.0
        lost = False
        for g, row in zip(self._grasp, rows, strict=True):
            cmd = g.step(dt, row[0], math.hypot(row[1], row[2]), row[3])
            if not g.last_sample_valid:
                self._n_bad += 1
            lost = lost or not g.in_contact
            law = cmd if cmd > law else law
        if lost and self._holding and not self._closing:
            # A pad reads no contact while the hand should hold the object: keep
            # squeezing as before for contact_loss_hold_s (a jolt that lifts a pad
            # for a millisecond must not open the hand for the gripper's 20 ms).
            if self._t_lost is None:
                self._t_lost = t
            if t - self._t_lost < self.params.contact_loss_hold_s:
                return
        else:
            self._t_lost = None
        self._law_grip = law

    def _tare_add(self, rows: list[list[float]]) -> None:
        """Average the fingertips' readings while the open hand touches nothing (their bias).

        The seed group tares its fingertips before every grasp (``compute_bias``);
        a hand that starts holding the object cannot, and keeps the raw readings.
        """
        if any(not math.isfinite(v) for r in rows for v in r):
            return
        if max(r[0] for r in rows) > self.params.grasp.contact_threshold_N:
            return  # something touches a pad: no tare from this sample
        acc = self._bias_sum
        if acc is None or len(acc) != len(rows):
            self._bias_sum = [list(r) for r in rows]
            self._bias_n = 1
        else:
            for a, r in zip(acc, rows, strict=True):
                for i, v in enumerate(r):
                    a[i] += v
            self._bias_n += 1

    def _finish_tare(self) -> None:
        if self._bias_sum is not None and self._bias_n >= 10:
            n = self._bias_n
            self._bias = [[v / n for v in r] for r in self._bias_sum]
            self._f_valid = False  # the cue filter restarts from the first tared sample

    def _set_mode(self, mode: GraspMode) -> None:
        if mode is not self._mode:
            self._mode = mode
            for g in self._grasp:
                g.mode = mode

    def _touching(self) -> bool:
        thr = self.params.grasp.contact_threshold_N
        return self._fn[0] >= thr and self._fn[1] >= thr

    @property
    def f_pull_N(self) -> float:
        """The object's force on the fingertips along the pulling direction, N."""
        f, y = self._f, self._pull
        return f[0] * y[0] + f[1] * y[1]

    # -- the tick -----------------------------------------------------------

    def step(self, obs: Observation) -> Command:
        """One control tick: sense, advance the state machine, command."""
        t = obs.t_s
        self._sense(obs)
        if self._cue is None:
            cue = self.cues.update(obs)
            if cue is not None:
                self._cue = cue
                self._on_cue(obs, t)
        if self.role is Role.GIVER:
            self._r2h(obs, t)
        else:
            self._h2r(obs, t)
        self._set_mode(GraspMode.DYNAMIC if self.phase in _DYNAMIC_STATES else GraspMode.STATIC)
        if self._holding:
            grip = self.params.close_force_N if self._closing else self._law_grip
            self._grip = min(grip, self._hand.max_grip_force_N)
        else:
            self._grip = 0.0
        if self._servoing:
            # The servo's twist, held between frames, integrated into the target.
            dt = self._dt_s
            tw = self._vs_twist
            self._vs_p = self._vs_p + tw[:3] * dt
            self._q_hand = integrate_quat(self._q_hand, tw[3:], dt)
            p_cmd, twist = self._vs_p, tw.copy()
        else:
            p_cmd, v_cmd = self._shaper.step(self._goal, self._dt_s)
            twist = np.zeros(6)
            twist[:3] = v_cmd
            if self.vision is not None and self.phase in ("place", "hold", "retract"):
                self._level_hand()
        g = max(self._grasp, key=lambda c: c.f_n_cmd)
        fz_i = self.f_z_init_N
        p = self.params
        signals = {
            "f_z_N": self._f[2],
            "f_pull_N": self.f_pull_N,
            "f_z_init_N": fz_i,
            "sharing_level_N": p.nu_s * fz_i,
            "abort_level_N": p.nu_w * fz_i,
            "phi_z_N": p.phi_z_N,
            "phi_p_N": p.phi_p_N,
            "f_n_ls_N": g.f_n_ls,
            "f_n_dynamic_N": g.f_n_dynamic,
            "slip_omega_radps": g.omega,
            "tactile_bad_samples": float(self._n_bad),
            "tactile_tared": 0.0 if self._bias is None else 1.0,
        }
        if self._vs_signals:
            signals.update(self._vs_signals)
        return Command(
            p_world_target=p_cmd.copy(),
            q_world_target=self._q_hand,
            twist_target=twist,
            stiffness=self._stiffness,
            wrench_ff=self._zero6,
            grip_force_N=self._grip,
            phase=self.phase,
            signals=signals,
        )

    def _level_hand(self) -> None:
        """Turn the hand back toward its start orientation at ``level_rate_radps``."""
        err = quat_error(self.context.start_quat, self._q_hand)
        angle = float(np.linalg.norm(err))
        if angle < 1e-6:
            return
        dt = self._dt_s
        step = min(angle, self.params.level_rate_radps * dt)
        self._q_hand = integrate_quat(self._q_hand, err * (step / (angle * dt)), dt)

    def _on_cue(self, obs: Observation, t: float) -> None:
        if not self._holding:
            self._finish_tare()
        if self.role is Role.GIVER:
            if self._shelf is not None:
                self._holding = False
                self._enter("pick", t, "pre")
            else:
                self._enter("init", t)
        else:
            self._enter("approach", t, "pre")

    # -- motion helpers -----------------------------------------------------

    def _arrived(self, tol: float | None = None) -> bool:
        """The shaped target has reached the goal and stopped."""
        s = self._shaper
        sp, sv = s.p.tolist(), s.v.tolist()
        tol = self.params.arrive_tol_m if tol is None else tol
        return _dist(sp, self._goal.tolist()) < tol and math.hypot(*sv) < 0.02

    def _along(self, base: tuple[float, ...] | list[float], d: float) -> np.ndarray:
        a = self._axis_xyz
        return np.array([base[0] + a[0] * d, base[1] + a[1] * d, base[2] + a[2] * d])

    def _speed(self, obs: Observation) -> float:
        v0, v1, v2 = obs.twist_world_ee[:3].tolist()
        return math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)

    def _slow(self, slow: bool) -> None:
        p = self.params
        speed = p.slow_speed_mps if slow else p.approach_speed_mps
        if self._shaper.max_speed != speed:
            self._shaper.set_max_speed(speed)

    # -- R2H ----------------------------------------------------------------

    def _r2h(self, obs: Observation, t: float) -> None:
        p = self.params
        phase = self.phase
        if phase == "pick":
            self._pick(obs, t)
        elif phase == "init":
            # Still and untouched: the weight is the mean f_z over the window.
            if self._speed(obs) > p.still_speed_mps or not self._f_valid:
                self._weight_samples.clear()
                self._t_still = None
            elif self._t_still is None:
                self._t_still = t
            elif self._new_sample:
                self._weight_samples.append(self._f[2])
                if t - self._t_still >= p.weight_window_s and self._weight_samples:
                    fz = sum(self._weight_samples) / len(self._weight_samples)
                    self.f_z_init_N = fz
                    self._enter("approach", t)
        elif phase == "approach":
            target = self._predicted
            if target is None and self._cue is not None and self._cue.p_world is not None:
                target = tuple(self._cue.p_world.tolist())
            if target is not None:
                o = self._offset
                h = (target[0] + o[0], target[1] + o[1], target[2] + o[2])
                e = obs.p_world_ee.tolist()
                d = _dist(h, e)
                if d > p.stop_distance_m:
                    k = p.stop_distance_m / d
                    self._goal = np.array([h[i] - (h[i] - e[i]) * k for i in range(3)])
                elif not self._frozen:
                    # The partner's hand has come to the object: this is the handover
                    # location, stop here rather than push into the partner's hold.
                    self._goal = self._shaper.p.copy()
                    self._frozen = True
            if self._f[2] > p.nu_s * self.f_z_init_N:
                # The partner has taken hold before the robot arrived (eq. 17): stop here.
                self._goal = self._shaper.p.copy()
                self._enter("sharing", t)
            elif self._arrived() and t - self._t_phase > 0.2:
                self._goal = self._shaper.p.copy()
                self._enter("wait", t)
        elif phase in ("wait", "sharing"):
            fz, fz_i = self._f[2], self.f_z_init_N
            if phase == "wait" and fz > p.nu_s * fz_i:  # eq. 17
                self._enter("sharing", t)
            elif phase == "sharing":
                if fz > p.phi_z_N or self.f_pull_N > p.phi_p_N:  # eq. 19
                    self._holding = False
                    self._enter("release", t)
                elif fz < p.nu_w * fz_i:  # eq. 18
                    self._enter("wait", t)
        elif phase == "release" and t - self._t_phase >= p.retract_delay_s:
            self._goal = np.asarray(self.context.retract_pos, dtype=float).copy()
            self._enter("retract", t)

    def _pick(self, obs: Observation, t: float) -> None:
        """R2H with a shelf: pre-grasp, advance, close, lift."""
        assert self._shelf is not None
        p = self.params
        step = self._step_in
        if step == "pre":
            self._goal = self._along(self._shelf, -p.pregrasp_m)
            if self._arrived():
                self._slow(True)
                self._goal = np.array(self._shelf)
                self._step_in = "advance"
        elif step == "advance":
            if max(self._fn) >= p.grasp.contact_threshold_N or self._arrived(0.005):
                self._holding = self._closing = True
                self._goal = obs.p_world_ee.copy()
                self._step_in = "close"
                self._t_phase = t
        elif step == "close":
            if self._touching() and obs.finger_wrench is not None:
                self._closing = False
                if min(self._fn) >= p.close_force_N * 0.8 or t - self._t_phase > 0.5:
                    s = self._shelf
                    self._goal = np.array([s[0], s[1], s[2] + p.lift_m])
                    self._step_in = "lift"
        elif step == "lift" and self._arrived():
            self._slow(False)
            self._enter("init", t)

    # -- H2R ----------------------------------------------------------------

    def _grasp_point(self) -> tuple[float, float, float] | None:
        """Where the robot's TCP grasps the object in the partner's hand (predicted), or None."""
        target = self._predicted
        if target is None and self._cue is not None and self._cue.p_world is not None:
            target = tuple(self._cue.p_world.tolist())
        if target is None:
            return None
        o, a, d = self._offset, self._axis_xyz, self._standoff
        return (
            target[0] + o[0] - a[0] * d,
            target[1] + o[1] - a[1] * d,
            target[2] + o[2] - a[2] * d,
        )

    def _h2r(self, obs: Observation, t: float) -> None:
        p = self.params
        if self.vision is not None and self.phase in ("approach", "grasp"):
            self._h2r_visual(obs, t)
        phase = self.phase
        if phase == "approach" and self.vision is not None:
            pass  # _h2r_visual drives the approach
        elif phase == "approach":
            g = self._grasp_point()
            if g is None:
                return
            if self._step_in == "pre":
                self._goal = self._along(g, -p.pregrasp_m)
                if _dist(obs.p_world_ee.tolist(), self._goal.tolist()) < 0.03:
                    self._slow(True)
                    self._step_in = "advance"
            if self._step_in == "advance":
                self._goal = np.array(g)
                touched = max(self._fn) >= p.grasp.contact_threshold_N
                if touched or self._arrived(0.005):
                    self._holding = self._closing = True
                    self._goal = obs.p_world_ee.copy()
                    self._enter("grasp", t)
        elif phase == "grasp":
            missed = obs.gripper_width_m < self._obj.grip_width_m - 0.01
            if missed or (t - self._t_phase > 1.0 and not self._touching()):
                self._end_servo()
                self._holding = self._closing = False
                self._slow(False)
                self._n_retries += 1
                self._goal = obs.p_world_ee - self._axis * p.pregrasp_m
                self._enter("approach", t, "pre")
            elif self._touching():
                self._closing = False  # the slip-avoiding law holds it from here
                if t - self._t_phase > 0.1:
                    self._goal = obs.p_world_ee - self._axis * p.move_back_m
                    self._enter("move_back", t)
        elif phase == "move_back":
            alone = self._f[2] < -p.nu_w * self._weight_N  # eq. 18's level, known weight
            if self._arrived() and alone:
                self._slow(False)
                if self._shelf is not None:
                    s = self._shelf
                    self._goal = np.array([s[0], s[1], s[2] + p.place_clearance_m])
                    self._enter("place", t, "above")
                else:
                    self._goal = np.asarray(self.context.retract_pos, dtype=float).copy()
                    self._enter("hold", t)
        elif phase == "place":
            self._place(obs, t)

    # -- H2R with the camera (seed 004 II-B) ---------------------------------

    def _h2r_visual(self, obs: Observation, t: float) -> None:
        """*Approach* and *Grasp* of H2R with visual servoing onto the object's face.

        Without a track the hand goes to the pre-grasp predicted from the
        tracked hand (as without a camera); once it is near it and the
        partner's hand has come near its predicted stop (the person presents
        the object), it looks on each new frame for the face where the tracked
        hand puts the object and, once found, the visual servo drives the TCP.
        The hand closes when the feature error is below ``eps_vs`` (seed 004
        III-A) or a fingertip touches, and the servo keeps the hand on the
        object until both fingertips touch. A track
        lost for ``vision.lost_after_s`` sends the hand back to the pre-grasp.
        """
        vis = self.vision
        assert vis is not None
        p = self.params
        frame = obs.camera
        new = frame is not None and frame is not self._frame_last
        if new:
            self._frame_last = frame
        if self._servoing and new:
            assert frame is not None
            self._servo_frame(frame)
        if self.phase == "grasp":
            if self._servoing and self._touching():
                self._end_servo()  # both fingertips on it: the grasp law holds it from here
            return
        if not self._servoing:
            g = self._grasp_point()
            if g is None:
                return
            self._goal = self._along(g, -p.vision_pregrasp_m)
            near = _dist(obs.p_world_ee.tolist(), self._goal.tolist()) < _VS_START_DISTANCE_M
            hand = obs.partner
            presented = (
                hand is not None
                and self._predicted is not None
                and bool(np.all(np.isfinite(hand.p_world)))
                and _dist(hand.p_world.tolist(), self._predicted) < _VS_START_DISTANCE_M
            )
            if new and near and presented:
                assert hand is not None
                assert frame is not None
                p_obj = np.asarray(hand.p_world, dtype=float) - np.asarray(
                    self._obj.grasp_offset_giver, dtype=float
                )
                if vis.start(frame, p_obj, _UPRIGHT):
                    self._begin_servo()
                    self._servo_frame(frame)
            return
        st = self._vs_last
        if st is not None and st.lost:
            self._end_servo()
            self._n_retries += 1
            self._enter("approach", t, "pre")
            return
        converged = st is not None and st.command is not None and st.command.converged
        touched = max(self._fn) >= p.grasp.contact_threshold_N
        if converged or touched:
            self._holding = self._closing = True
            self._enter("grasp", t)

    def _begin_servo(self) -> None:
        self._servoing = True
        self._vs_p = self._shaper.p.copy()  # from the current target: no jump
        self._vs_twist = np.zeros(6)
        self._vs_last = None

    def _end_servo(self) -> None:
        """Hold where the servo left the target; the approach axis turns with the hand."""
        if not self._servoing:
            return
        self._servoing = False
        assert self.vision is not None
        self.vision.stop()
        for name in self._vs_signals:  # no servo, no servo signals (not the last ones held)
            self._vs_signals[name] = math.nan
        self._vs_twist = np.zeros(6)
        self._shaper.reset(self._vs_p)
        self._goal = self._vs_p.copy()
        self._axis = rotate(self._q_hand, np.array([0.0, 0.0, 1.0]))
        self._axis_xyz = tuple(self._axis.tolist())
        self._pull = pulling_direction(self._q_hand)

    def _servo_frame(self, frame: CameraFrame) -> None:
        assert self.vision is not None
        st = self.vision.update(frame)
        self._vs_last = st
        self._vs_twist = st.twist_world
        sig = self._vs_signals
        sig["vs_tracked"] = 1.0 if st.measured else 0.0
        sig["vs_zncc"] = math.nan if st.track is None else st.track.correlation
        cmd = st.command
        if cmd is None:
            return
        cl, ff = cmd.twist_cl_cam, cmd.twist_ff_cam
        sig["vs_error_m"] = cmd.error_norm
        sig["vs_v_cl_mps"] = float(np.linalg.norm(cl[:3]))
        sig["vs_w_cl_radps"] = float(np.linalg.norm(cl[3:]))
        sig["vs_v_d_mps"] = float(np.linalg.norm(ff[:3]))
        sig["vs_w_d_radps"] = float(np.linalg.norm(ff[3:]))

    def _place(self, obs: Observation, t: float) -> None:
        """H2R with a shelf: above the spot, lower until the shelf carries it, open, back off."""
        assert self._shelf is not None
        p = self.params
        s = self._shelf
        step = self._step_in
        if step == "above" and self._arrived():
            self._slow(True)
            self._goal = np.array([s[0], s[1], s[2] - 0.01])
            self._step_in = "lower"
        elif step == "lower":
            # The shelf takes the weight: the fingers carry less than nu_s of it.
            if self._f[2] > -p.nu_s * self._weight_N:
                self._holding = False
                self._goal = obs.p_world_ee.copy()
                self._step_in = "open"
                self._t_phase = t
        elif step == "open":
            if obs.gripper_width_m >= self._obj.grip_width_m + 0.01 or t - self._t_phase > 1.0:
                self._goal = self._along(obs.p_world_ee.tolist(), -p.pregrasp_m)
                self._step_in = "back"
        elif step == "back" and self._arrived():
            self._slow(False)
            self._goal = np.asarray(self.context.retract_pos, dtype=float).copy()
            self._enter("retract", t)
