"""Seed 000's fluid, human-inspired handover controller (sec. V), as giver and as receiver.

Every tick, from sensed signals only:

1. **Sensing** (:class:`~handoverkit.controllers.sensing.RobotSensing`): the
   own load share ``alpha`` from the wrist F/T (tared in the static
   calibration, the hand's inertia removed) and the partner hand's predicted
   handover position (seed 000 V-C) from the tracker.
2. **Handover poses.** The robot's handover position is the predicted
   partner hand plus the grasp offset between the two parties' grasp points
   (``ControllerContext.offset_partner_to_own``); its handover orientation is
   its start orientation. The prediction is followed while the robot carries
   the load alone and frozen once the load is shared, blended continuously by
   the weight ``w(alpha_g)`` of :func:`~handoverkit.motion.cds.z_of` (1 at
   ``alpha_g >= 0.95``, 0 at ``<= 0.85``): the partner's hand moves during
   the passing phase (seed 000 Fig. 7) and the attractors are relative to
   where the handover began.
3. **The model's frame.** The demonstrations hand over along their world
   ``+x``; the controller turns positions and velocities into and out of that
   frame by the yaw of the giver-to-receiver direction at its first sight of
   the partner after "go", so a model learned facing one way runs facing any.
4. **The learned coupled dynamical systems** (:mod:`handoverkit.motion.cds`,
   eq. 8-10): a giver's arm on its own load share ``alpha_g`` (eq. 8), a
   receiver's arm on ``z`` of the partner (eq. 9: the tracked partner hand's
   distance to its predicted handover position while the partner carries the
   load, ``alpha_g - 1 = -alpha_r`` while it is shared), both hands' grip and
   orientation on ``z`` (eq. 10). They give the desired twist and the rate of
   a grip-force state ``u`` (the demonstrations' human grip, N).
5. **Low level** (seed 000 V-B): ``tau = J^T (K_d (xdot_d - xdot) + alpha g)``:
   the platform's impedance law with zero linear stiffness (its
   ``velocity_gain`` as ``K_d``) tracking the DS's linear velocity (scaled to
   at most ``max_speed_mps``), with the feed-forward of the share of the
   object's weight the robot carries. The hand keeps its handover orientation
   with a rotational stiffness: the learned angular system describes a human
   wrist in the human hand's frame, which does not carry over to a parallel
   gripper's.
6. **Grip.** The human grip ``u`` is mapped affinely onto the parallel
   gripper: the DS's grip at full load maps to ``grip_force_N`` (20 N, the
   threshold baseline's constant grip, as seed 000 VI-3 compares them) and
   its grip with no load to 0, an open hand (the demonstrations' givers still
   touch the handle at ``alpha_g = 0`` before their fingers open; a parallel
   gripper that kept a few newtons there would hold on). A friction floor
   keeps whatever share ``alpha`` the hand carries from slipping:
   ``alpha m g / (2 mu) * safety``, continuous in ``alpha``. A giver commands
   that grip less ``open_below_N`` (0.5 N), clipped at 0: a parallel gripper
   closes on any positive force, and the DS grip approaches its empty value
   only exponentially, so without it the released gripper stayed closed on
   the object with a vanishing force (0.17 N 0.3 s after its share reached
   0, 0.002 N after 0.5 s), touching it, and a partner retracting with the
   object dragged the robot's hand along (the two ``late`` stalemates of
   ``benchmarks/bench_robustness.py``, seeds 1216546553 and 23012616).
   A **receiver** waits short of its grasp point along its approach axis
   while the giver is away and advances onto it as the giver arrives
   (``pregrasp_m`` scaled by a smoothstep of ``z``), and closes on the object
   as its hand reaches the grasp point and keeps closed while its fingers
   feel it: its grip is at least
   ``grip_force_N`` times the larger of a linear ramp over its distance to
   the grasp point (0 at ``close_far_m``, 1 at ``close_near_m``) and the
   fingers' contact, ``min_i f_n,i / contact_force_N`` clipped to 1 and
   faded out over the last 1 cm before the fingers close 2 cm narrower than
   the object (pads pressing each other are not the object), and exactly 0
   away from the object (a
   parallel gripper must close to take any load; the demonstrated human
   receiver's grip rises only as ``alpha_g`` falls, which a robot cannot
   reach without closing first; a missing pad sample keeps the last value).
7. **A receiver's share and approach.** A receiver carries nothing its
   fingertips do not touch: its load share is the F/T's times that contact
   term (in [0, 1], the same as the closing's), because a hand moving at
   0.5 m/s read up to 0.36 of a bottle's weight in its wrist F/T from inertia
   the hand model does not remove, which flipped ``z`` onto its passing
   branch. And while the giver still carries the load (the weight ``w`` of
   the handover poses above), the learned arm velocity keeps only its part
   along the approach axis, and the hand is steered onto the axis through
   its (pre)grasp point (``align_gain_per_s`` times the distance off it),
   blended back to the learned motion as the load is shared: the learned
   approach is a person's hand rising from the hip onto the handle, which a
   parallel gripper starting above and behind followed under the object.

Phase-less: no threshold switches anything in the loop. The load share moves
the attractors and the grip continuously, so the robot may still be moving
when it starts to release, and a third party taking the object from the
robot's hand makes it let go in the same way. The ``phase`` it reports
(``approach`` while ``z > 0``, ``passing`` while the load is shared,
``released`` / ``holding`` after) is a label for the recording, read by
nothing.

Bad sensor samples: a non-finite or outlying F/T sample leaves the last good
load share (so the grip is held) and is counted in the ``ft_bad_samples``
signal; a lost tracker leaves the last prediction.

Speed: a tick is Python float arithmetic around the sensing and one call of
the role's DS (one compiled kernel where numba is enabled); numpy appears
only where an array is handed on (the command) or on a new tracker sample.
``benchmarks/bench_fluid.py`` times ``step`` on the observations of an
``r2h`` and an ``h2r`` trial.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from importlib import resources

import numpy as np

from handoverkit.controllers.context import ControllerContext
from handoverkit.controllers.sensing import RobotSensing
from handoverkit.errors import ConfigError, FileFormatError, MissingFileError
from handoverkit.motion.cds import (
    FluidModel,
    GiverDS,
    ReceiverDS,
    approach_weight,
    load_fluid_model,
    smoothstep,
    z_and_z_dot_of,
)
from handoverkit.party import Command, Observation, Role
from handoverkit.spatial import quat_conj

__all__ = ["DEFAULT_MODEL_FILE", "FluidController", "FluidParams", "default_model"]

DEFAULT_MODEL_FILE = "fluid_model.json"
"""The packaged model under ``handoverkit/data/``: ``handoverkit learn fluid`` on 25
simulated h2h demonstrations of the handle (``handoverkit demos --pairing h2h --object
handle --trials 25 --seed 0``; the 17 that succeeded)."""

GRAVITY_MPS2 = 9.81


@functools.cache
def default_model() -> FluidModel:
    """The packaged model (:data:`DEFAULT_MODEL_FILE`), read once."""
    res = resources.files("handoverkit").joinpath("data", DEFAULT_MODEL_FILE)
    try:
        text = res.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissingFileError(
            f"the packaged model handoverkit/data/{DEFAULT_MODEL_FILE} is missing from this "
            "installation"
        ) from None
    return FluidModel.from_json(text, where=f"handoverkit/data/{DEFAULT_MODEL_FILE}")


@dataclass(frozen=True)
class FluidParams:
    """Settings of :class:`FluidController` (``controller_params`` of ``fluid``).

    Attributes:
        model: path of a model file (``handoverkit learn fluid``); ``None``: the
            packaged default (:func:`default_model`).
        grip_force_N: the gripper's force at full load, N (the threshold
            baseline's constant grip, seed 000 VI-3).
        grip_safety: factor on the friction floor ``alpha m g / (2 mu)``.
        close_far_m, close_near_m: a receiver's closing ramp over its distance
            to its grasp point, m (``close_far_m > close_near_m >= 0``).
        contact_force_N: the finger normal force at which a receiver's contact
            term reaches its full grip, N.
        pregrasp_m, pregrasp_z_m: a receiver aims ``pregrasp_m`` short of its
            grasp point along its approach axis while the giver's ``z`` is at
            least ``pregrasp_z_m``, and at the grasp point at ``z <= 0``
            (smoothstep in between), so that its open hand comes onto the
            object along the axis its fingers straddle, m.
        alpha_filter_s: time constant of the filtered load-share rate that
            feeds the DS's coupling, s.
        max_speed_mps: the DS's linear velocity is scaled down to at most this,
            m/s (the simulated people's demonstrations reach 0.8 m/s; a hand
            accelerating that hard reads in the wrist F/T as a change of load
            the estimator does not fully remove).
        orientation_stiffness: the hand holds its handover orientation with
            this stiffness, N m/rad (module docstring: the demonstrations'
            hand frames are human hands).
        align_gain_per_s: an approaching receiver's speed toward its approach
            axis per metre off it, 1/s (module docstring, item 7).
        open_below_N: a giver's gripper command is its grip less this, clipped
            at 0, N (module docstring, item 6).
    """

    model: str | None = None
    grip_force_N: float = 20.0  # N
    grip_safety: float = 1.5
    close_far_m: float = 0.03  # m
    close_near_m: float = 0.015  # m
    contact_force_N: float = 1.5  # N, the threshold baseline's
    pregrasp_m: float = 0.06  # m, the threshold baseline's
    pregrasp_z_m: float = 0.10  # m
    alpha_filter_s: float = 0.05  # s
    max_speed_mps: float = 0.5  # m/s
    orientation_stiffness: float = 30.0  # N m/rad, the threshold baseline's
    align_gain_per_s: float = 4.0  # 1/s
    open_below_N: float = 0.5  # N

    def __post_init__(self) -> None:
        if self.model is not None:
            if not isinstance(self.model, str | os.PathLike) or not str(self.model):
                raise ConfigError(
                    f"FluidParams.model: expected a path to a model file, got {self.model!r}"
                )
            object.__setattr__(self, "model", os.fspath(self.model))
        for name in (
            "grip_force_N", "grip_safety", "alpha_filter_s", "max_speed_mps",
            "orientation_stiffness", "contact_force_N", "pregrasp_z_m", "align_gain_per_s",
            "open_below_N",
        ):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and v > 0
            ):
                raise ConfigError(f"FluidParams.{name}: expected a number > 0, got {v!r}")
        if not (0.0 <= self.close_near_m < self.close_far_m and math.isfinite(self.close_far_m)):
            raise ConfigError(
                "FluidParams: expected 0 <= close_near_m < close_far_m, got "
                f"{self.close_near_m!r} and {self.close_far_m!r}"
            )

    def load_model(self) -> FluidModel:
        """The model these settings name.

        Raises:
            ConfigError: the file is missing or is not a fluid model.
        """
        try:
            return default_model() if self.model is None else load_fluid_model(self.model)
        except (MissingFileError, FileFormatError) as exc:
            raise ConfigError(f"controller_params.model: {exc}") from None


class FluidController:
    """Seed 000's fluid controller as a :class:`~handoverkit.party.Party` (module docstring).

    Args:
        context: what the controller knows before the trial.
        model: the learned coupled dynamical systems.
        params: the settings.
        compiled: passed to the estimators and the DSs (their numba kernels).
    """

    name = "fluid"

    def __init__(
        self,
        context: ControllerContext,
        model: FluidModel,
        params: FluidParams | None = None,
        *,
        compiled: bool | None = None,
    ) -> None:
        self.context = context
        self.params = params or FluidParams()
        self.role = context.role
        self._giver = context.role is Role.GIVER
        self.model = model
        self._ds: GiverDS | ReceiverDS = (
            GiverDS(model, compiled=compiled)
            if self._giver
            else ReceiverDS(model, compiled=compiled)
        )
        self._sensing = RobotSensing(context, compiled=compiled)
        self._dt = float(context.dt_s)
        p = self.params
        self._alpha_gain = self._dt / (p.alpha_filter_s + self._dt)  # of the alpha_g filter
        self._max_speed = p.max_speed_mps
        self._pregrasp_m, self._pregrasp_z_m = p.pregrasp_m, p.pregrasp_z_m
        self._grip_max = p.grip_force_N * 1.5
        self._close_width_m = p.close_far_m - p.close_near_m
        self._align_gain = p.align_gain_per_s
        obj = context.object
        mu = max(float(obj.friction[0]), 0.05)
        self._floor_per_alpha = self.params.grip_safety * obj.mass_kg * GRAVITY_MPS2 / (2.0 * mu)
        self._weight_N = float(context.weight_N)
        self._offset = np.asarray(context.offset_partner_to_own, dtype=float)
        self._axis_t = tuple(float(v) for v in context.approach_axis)
        self._closed_on_nothing_m = float(obj.grip_width_m) - 0.02  # narrower: a missed grasp
        self._q_ho = np.asarray(context.start_quat, dtype=float)
        self._q_ho_conj_t = tuple(quat_conj(self._q_ho).tolist())
        # The grip map: the DS's grip with the whole load on this hand -> grip_force_N,
        # with none -> 0 (an open hand). Giver: full at z >= 0, none at z = -1; receiver
        # the other way round.
        grip = self._ds.grip
        full, empty = (grip.target(0.0), grip.target(-1.0))
        if not self._giver:
            full, empty = empty, full
        if not full > empty:
            raise ConfigError(
                f"FluidController: the model's {self.role.value} grip does not grow with the "
                f"load it carries (g_h at full load {full:.3g} N, at none {empty:.3g} N)"
            )
        self._u_empty, self._u_span = empty, full - empty
        self._zero6 = np.zeros(6)
        self._zero6.flags.writeable = False
        k_o = self.params.orientation_stiffness
        self._stiffness = np.array((0.0, 0.0, 0.0, k_o, k_o, k_o))
        self._stiffness.flags.writeable = False
        self.reset_state()

    def reset_state(self) -> None:
        self.phase = "wait"
        self._sensing.reset()
        self._p_ho: np.ndarray | None = None  # own handover position, world
        self._p_partner_ho: np.ndarray | None = None  # the partner's, world
        self._p_ho_t = (0.0, 0.0, 0.0)  # the same two as floats, for the tick
        self._p_partner_ho_t = (0.0, 0.0, 0.0)
        self._u = self._ds.grip.target(1.0 if self._giver else self.model.z_max_m)
        self._alpha_g_f = 1.0
        self._alpha_dot = 0.0
        self._started = False
        self._yaw: tuple[float, float] | None = None  # model frame -> world: (cos, sin)
        self._touch = 0.0  # a receiver's finger-contact term, last valid

    def reset(self, obs: Observation) -> None:
        """Start a trial holding the current pose."""
        self.reset_state()
        self._p_hold = obs.p_world_ee.copy()

    # -- the tick -----------------------------------------------------------

    def step(self, obs: Observation) -> Command:
        """One control tick (module docstring).

        Python floats throughout (numpy calls on 3-vectors cost more than their
        arithmetic here); the DS tick is one compiled call where numba is enabled.
        """
        sensing = self._sensing
        sensing.update(obs)
        if "go" in obs.cues:
            self._started = True
        giver = self._giver
        alpha = sensing.alpha if sensing.calibrated else (1.0 if giver else 0.0)
        alpha = 0.0 if alpha < 0.0 else (1.0 if alpha > 1.0 else alpha)
        if not giver:
            # A receiver carries nothing its fingertips do not touch (before they do,
            # its wrist F/T reads the moving hand's unmodelled inertia as load).
            self._sense_touch(obs.finger_normal_N, obs.gripper_width_m)
            alpha *= self._touch
        alpha_g = alpha if giver else 1.0 - alpha
        k, dt = self._alpha_gain, self._dt
        a_prev = self._alpha_g_f
        a_f = self._alpha_g_f = a_prev + k * (alpha_g - a_prev)
        alpha_dot = self._alpha_dot
        alpha_dot = self._alpha_dot = alpha_dot + k * ((a_f - a_prev) / dt - alpha_dot)
        model = self.model
        predicted = sensing.predicted
        if predicted is not None and sensing.partner_new:
            if self._p_partner_ho is None:
                self._p_partner_ho = predicted.copy()
            else:  # followed while this side carries it all, frozen once it is shared
                follow = approach_weight(alpha_g, model.alpha_full, model.alpha_zero)
                self._p_partner_ho += follow * (predicted - self._p_partner_ho)
            self._p_ho = self._p_partner_ho + self._offset
            self._p_partner_ho_t = tuple(self._p_partner_ho.tolist())
            self._p_ho_t = tuple(self._p_ho.tolist())
        partner_p = sensing.partner_p
        if not self._started or self._p_ho is None or partner_p is None:
            return self._hold(obs, alpha)
        p = obs.p_world_ee
        if self._yaw is None:
            self._yaw = self._handover_frame(p, partner_p)
        c, sn = self._yaw  # world = R model, R = [[c, -s], [s, c]] about z
        x, y, zz = p.tolist()
        h0, h1, h2 = self._p_ho_t
        dx, dy = x - h0, y - h1
        p_rel = (c * dx + sn * dy, -sn * dx + c * dy, zz - h2)
        q_rel = _quat_rel(self._q_ho_conj_t, obs.q_world_ee.tolist())
        ds = self._ds
        if giver:
            assert isinstance(ds, GiverDS)
            tick = ds.step(p_rel, q_rel, alpha_g, self._u, alpha_dot_g=alpha_dot)
            v0, v1, v2 = tick.v.tolist()
        else:
            assert isinstance(ds, ReceiverDS)
            o0, o1, o2 = self._p_partner_ho_t
            g0, g1, g2 = partner_p.tolist()
            g0, g1, g2 = g0 - o0, g1 - o1, g2 - o2
            g_rel = (c * g0 + sn * g1, -sn * g0 + c * g1, g2)
            u0, u1, u2 = sensing.partner_v.tolist()
            v_g = (c * u0 + sn * u1, -sn * u0 + c * u1, u2)
            z, z_dot = z_and_z_dot_of(
                g_rel, v_g, alpha_g, alpha_dot,
                alpha_full=model.alpha_full, alpha_zero=model.alpha_zero,
            )  # fmt: skip
            # Wait short of the grasp point along the approach axis while the giver
            # is away; advance onto it as the giver arrives (continuous in z).
            back = self._pregrasp_m * smoothstep(z / self._pregrasp_z_m)
            a0, a1, a2 = self._axis_t
            p_rel = (
                p_rel[0] + back * (c * a0 + sn * a1),
                p_rel[1] + back * (-sn * a0 + c * a1),
                p_rel[2] + back * a2,
            )
            tick = ds.step(p_rel, q_rel, z, self._u, z_dot=z_dot)
            v0, v1, v2 = tick.v.tolist()
            # A parallel gripper must arrive along its approach axis; the learned
            # approach is a person's hand rising from the hip. While the giver still
            # carries the load, the DS sets the progress along the axis and the hand
            # is steered onto the axis through its (pre)grasp point; as the load is
            # shared the learned motion takes over (continuous in alpha_g).
            w = approach_weight(alpha_g, model.alpha_full, model.alpha_zero)
            if w > 0.0:
                b0, b1, b2 = c * a0 + sn * a1, -sn * a0 + c * a1, a2  # the axis, model frame
                x0, x1, x2 = p_rel
                ea = x0 * b0 + x1 * b1 + x2 * b2
                va = v0 * b0 + v1 * b1 + v2 * b2
                k = self._align_gain
                q0 = va * b0 - k * (x0 - ea * b0)
                q1 = va * b1 - k * (x1 - ea * b1)
                q2 = va * b2 - k * (x2 - ea * b2)
                v0, v1, v2 = v0 + w * (q0 - v0), v1 + w * (q1 - v1), v2 + w * (q2 - v2)
        self._u = max(0.0, self._u + tick.grip_rate * dt)
        grip = self._grip_command(alpha, p_rel)
        speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        v_max = self._max_speed
        scale = 1.0 if speed <= v_max else v_max / speed
        v0, v1, v2 = v0 * scale, v1 * scale, v2 * scale
        twist = np.array((c * v0 - sn * v1, sn * v0 + c * v1, v2, 0.0, 0.0, 0.0))
        ff = np.zeros(6)
        ff[2] = alpha * self._weight_N
        z_now = tick.z
        if z_now > 0.0:
            self.phase = "approach"
        elif alpha_g > 0.02:
            self.phase = "passing"
        else:
            self.phase = "released" if giver else "holding"
        return Command(
            p_world_target=p.copy(),  # no linear stiffness: velocity tracking (V-B)
            q_world_target=self._q_ho,
            twist_target=twist,
            stiffness=self._stiffness,
            wrench_ff=ff,
            grip_force_N=grip,
            phase=self.phase,
            signals={
                "alpha_hat": alpha,
                "z": z_now,
                "grip_ds_N": self._u,
                "f_hand_N": sensing.f_contact_N,
                "ft_bad_samples": float(sensing.n_bad),
            },
        )

    def _handover_frame(self, p_own: np.ndarray, p_partner: np.ndarray) -> tuple[float, float]:
        """The yaw that turns the model's frame into the world's (module docstring).

        The demonstrations hand over along their world ``+x`` (the ``h2h``
        giver at the origin, the receiver on ``+x``); here the horizontal
        direction from the giver's hand to the receiver's at the first sight
        of the partner after "go" takes that place.
        """
        d = (p_partner - p_own) if self._giver else (p_own - p_partner)
        yaw = math.atan2(float(d[1]), float(d[0]))
        return math.cos(yaw), math.sin(yaw)

    def _sense_touch(self, finger_normal_N: np.ndarray | None, width_m: float) -> None:
        """A receiver's finger-contact term in [0, 1] (the last valid one on a bad sample).

        ``min_i f_n,i / contact_force_N`` clipped to [0, 1], faded out over the
        last 1 cm before the fingers close 2 cm narrower than the object (pads
        pressing each other are not the object).
        """
        if finger_normal_N is None:
            return
        f = finger_normal_N.tolist()
        if f and all(map(math.isfinite, f)):
            apart = (width_m - self._closed_on_nothing_m) / 0.01
            apart = 0.0 if apart < 0.0 else (1.0 if apart > 1.0 else apart)
            touch = min(min(f) / self.params.contact_force_N, 1.0) * apart
            self._touch = touch if touch > 0.0 else 0.0

    def _grip_command(self, alpha: float, p_rel: tuple[float, float, float]) -> float:
        """The gripper force: the mapped DS grip, the friction floor, a receiver's closing."""
        p = self.params
        mapped = p.grip_force_N * (self._u - self._u_empty) / self._u_span
        grip = max(mapped, alpha * self._floor_per_alpha)
        if self._giver:
            # Any force above zero keeps a parallel gripper closed: the DS grip's
            # exponential tail would hold the released object, so the command is
            # the grip less a little, clipped at 0.
            grip = grip - p.open_below_N if grip > p.open_below_N else 0.0
        else:
            # Any force above zero closes a parallel gripper until its fingers meet
            # something: the receiver's command is its grip scaled by how much it
            # should be closing, exactly 0 away from the object.
            x, y, zz = p_rel
            d = math.sqrt(x * x + y * y + zz * zz)
            ramp = (p.close_far_m - d) / self._close_width_m
            close = max(0.0 if ramp < 0.0 else min(ramp, 1.0), self._touch)
            grip = max(grip, p.grip_force_N) * close
        return min(grip, self._grip_max)

    _HOLD_STIFFNESS = (600.0, 600.0, 600.0, 30.0, 30.0, 30.0)  # the threshold baseline's hold

    def _hold(self, obs: Observation, alpha: float) -> Command:
        """Before "go" (or before any sight of the partner): hold the start pose and the grip."""
        self.phase = "wait"
        grip = self.params.grip_force_N if self._giver else 0.0
        ff = np.zeros(6)
        ff[2] = alpha * self._weight_N if self._sensing.calibrated else 0.0
        return Command(
            p_world_target=self._p_hold,
            q_world_target=self._q_ho,
            twist_target=self._zero6,
            stiffness=np.array(self._HOLD_STIFFNESS),
            wrench_ff=ff,
            grip_force_N=grip,
            phase="wait",
            signals={"alpha_hat": alpha, "ft_bad_samples": float(self._sensing.n_bad)},
        )


def _quat_rel(a: tuple[float, ...], b: list[float]) -> tuple[float, float, float, float]:
    """``a * b`` (Hamilton, ``(w, x, y, z)``) on floats, with ``w >= 0``."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    return (w, x, y, z) if w >= 0.0 else (-w, -x, -y, -z)
