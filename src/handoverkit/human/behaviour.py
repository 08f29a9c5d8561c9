"""What the simulated human does: reach, grasp, share the load, release (issue 3, section 3).

:class:`SimulatedHuman` is a :class:`~handoverkit.party.Party`. It sees only
its :class:`~handoverkit.party.Observation` (its own hand's pose, twist and
opening; the normal and tangential force on each finger pad; the robot's hand
and the object as seen, about 60 Hz with 0.1 s latency; the ``"go"`` cue) and
knows the :class:`~handoverkit.objects.ObjectSpec` (where to grasp it, what it
weighs). Its :class:`~handoverkit.party.Command` goes to
:class:`~handoverkit.sim.human_hand.HumanHand` in the simulation (the compliant arm
and grip), or whatever drives a real hand.

What it feels as **load** is the upward part of the net force its fingertips
exert on the object (``touch_force_world_N``, the vertical component;
negative when it pushes down), low-pass filtered (``load_filter_s``): humans
sense load as shear in the fingertips, and its direction with it
(Birznieks et al. 2001), so a partner's pull, drag or squeeze is not felt as
weight. Its **share** is that load over the object's weight. (It used to
feel the sum of the pads' shear magnitudes: a robot dragging the object
sideways, or a hammer's head twisting the pads, then read as load, and a
receiver that felt "all of it" while carrying half retracted with a giver
still holding on.) Its **grip** follows the shear itself, the sum of the
pads' tangential force magnitudes (filtered alike): grip-load coupling
scales grip with the load force on the fingertips in any direction,
inertial forces included (Flanagan and Wing 1993), which is what keeps an
object from slipping out of a hand that yanks it away. The
pull of a partner it feels through its arm: how far its hand has been drawn
from where it meant it to be (for a presenting giver, where it presented the
object), along the direction it faces (toward the partner), times the arm
stiffness.

Grip-load coupling (seed 000 IV-B Fig. 6; Chan et al. 2012, both parties use
the same strategy; Chan et al. 2013's linear controller)::

    grip = min(max(g0 + k * load, margin * load / (2 mu)), grip_max)

``g0`` the grip at zero load (positive: the giver's post-unloading *safety*
grip, Chan et al. 2012), ``k`` the slope (1.5-3), ``load / (2 mu)`` the
slip limit of a two-pad grasp with friction ``mu``, ``margin`` the safety
factor over it (:func:`grip_force_law`).

**Receiver** (phases ``wait -> reach -> grasp -> transfer -> retract -> done``):
waits for ``"go"`` plus its reaction delay; reaches with a minimum-jerk
profile (seed 000 II-B) toward the object's receiver grasp point *as seen*,
re-aimed every tick as the object moves; opens while reaching; closes with
``grasp_force_N`` once within ``close_distance_m``; on contact (both pads
above ``contact_force_N``, or the opening has stopped shrinking) takes the
load over ``transfer_duration_s`` (seed 000 II-A: 300-500 ms; the receiver
sets the timing, Chan et al. 2012) by an upward feed-forward force ramping to
the object's weight while raising its hand by ``raise_m`` (seed 000 Fig. 7:
the receiver ends higher); its grip follows the larger of the felt and the
anticipated load. If the ramp ends and the object has not come (it feels
less than the full load), it **insists**: it lifts and pulls toward itself
harder, by an effort growing at ``insist_rate_N_s`` up to ``insist_max_N``
(added to its upward feed-forward and, as ``effort / k``, to its target's
distance back toward itself), for as long as it takes (seed 000 IV-B: the
internal wrench along the handover direction, the participants' pushing and
pulling, G-causes the giver's grip; a receiver on a fixed ramp against a
giver that releases on load would wait forever in a shared state). Once it
has felt at least ``full_load_fraction`` of the weight for
``full_load_hold_s`` it retracts with the object toward its start.
A grasp that closes on nothing (opening below 5 mm) reopens and reaches again.

**Aborting receiver** (``abort_count > 0``, seed 004 III-B and Fig. 9; the
``abort`` profile): its first ``abort_count`` grasps only *share* the load:
its arm holds up ``abort_share`` of the weight (seed 004 III-B: "the receiver
grasps the object by partially holding the load"; eq. 17's Sharing cue,
``nu_s = 0.5``): the upward force its arm exerts, feed-forward plus its own
vertical spring (which it knows: its hand's height against the held target),
ramps to ``abort_share W`` over the transfer duration, so the share it takes
does not depend on how stiff the giver is (a feed-forward alone against its
own 200-600 N/m spring and a 600 N/m robot would take only about half of
it); no raise, and sideways its arm follows the object (it shares, it does
not pull). It holds that ``abort_after_s``; then it changes its mind (phase
``abort``): it opens its hand (until the pads have opened 1 cm past the
object, at most 0.4 s), moves it back ``abort_withdraw_m`` away from the
partner over ``_WITHDRAW_S``, and waits there ``abort_wait_s`` (the giver
feels its load come back, eq. 18). Then it reaches again (0.5 s), grasps, and
this time takes the whole load and retracts with it: the pull away from the
giver is the haptic cue that lets a giver release (eq. 19). A nominal person
has ``abort_count = 0`` and never aborts.

**Toucher** (``touch_count > 0``; the ``toucher`` profile; seed 004 Fig. 9,
t = 3-14 s, "the human operator touches the object from different
directions"): once its reach has brought the open hand to the grasp point it
touches the object ``touch_count`` times without grasping (phase ``touch``),
cycling through a poke from one side, a poke from the other side and a brush
(pressed on one side, sweeping from 2 cm below to 2 cm above the grasp point
along the hand's up axis). A poke moves the open hand along its closing
axis until its pad would be ``touch_press_m`` inside the object's surface
(the opening at the start of the touches, minus the object's grip width, over
two, plus ``touch_press_m``: the arm's spring presses the pad on with about
``k touch_press_m``), over ``touch_move_s``, holds ``touch_dwell_s``, and
comes back over ``touch_move_s``; a brush sweeps during its dwell. Offsets are
taken from the grasp point as seen, so the touches follow an object that
moves. Then it grasps and takes the object as a nominal receiver does. A
giver that lets go on any touch drops it; seed 004's haptic giver does not.

**Giver** (``wait -> reach -> present -> transfer -> release -> retract ->
done``): starts holding the object (the world starts the hand closed on it)
with the grip for the object's known weight; on ``"go"`` plus delay presents
it at ``p_world_handover`` (following the robot's hand sideways by
``partner_follow``, seed 000 insight 1: the giver leads). It enters the
transfer once it sees the partner's hand at the object's other grasp point
(``partner_near_m``) and feels it take load (share below 0.9) or pull, or has
seen it there for ``near_hold_s``. Its arm **gives way** to a lift,
presenting or passing: the vertical spring only catches the hand if it
sinks below a catch height (the highest reached, which drops by up to
``lower_m`` as the share is given away: the giver lowers, seed 000 Fig. 7;
passing, it also follows the hand down, slowly and at most 5 cm below where
the object was presented).
In the transfer it **hands the load over**: its upward feed-forward follows
the felt load down and never back up, and falls to nothing over ``unload_s``
whatever the partner does (seed 000 II-A: 300-500 ms), so a partner that
only holds still gets the object; sideways the hold relaxes toward the hand
(it yields to a pull), and the grip follows the felt load down. When its
load stays at most ``release_share`` of the weight (plus ``load_noise_N``),
or the partner pulls with ``pull_release_N`` (seed 004 III-A: the receiver's
move back is the cue to let go), for ``safety_grip_s`` with a positive grip
(the post-unloading phase), it opens and retracts. If its load comes back for
``abort_hold_s`` (to 95 % of the weight once the partner had taken some of
it; or, its own unloading over, it still carries 90 %: nobody took it), or
the partner's hand leaves, it holds on again (the receiver aborted, seed 004
eq. 18).

**Mover** (``HumanParams.mover_on``; the ``mover`` profile; seed 004 II-B and
Fig. 6-7, where "the human operator randomly moves the object to generate both
translational and rotational disturbances" while the robot servoes onto it):
a giver that, from the end of its reach, moves its presented pose by a smooth
random offset, :class:`MoverSignal`: three sines per axis at 0.1-0.5 Hz, along
and about its hand's axes, within ``mover_amplitude_m`` per axis and
``mover_speed_mps`` in norm, ``mover_rot_amplitude_rad`` per component of the
rotation vector and ``mover_ang_speed_rad_s`` in norm, all by construction. The
rotation turns the object about the grasp point (where the arm's rotational
spring acts: the orientation target is followed with 5-20 N m/rad). A clock
(:func:`mover_clock`) eases the motion in over ``mover_ramp_in_s`` and, once the
person feels the partner take hold with the partner's hand at the object (its
share below 0.9, or a pull: the transfer's entry without its sight-only half;
the sight alone of a hand at the object, which also starts a transfer after
``near_hold_s``, does not stop it: that hand may not have closed; nor does the
feel alone: its own arm's lag as the reach ends reads as a pull), slows it to a
halt over ``mover_ramp_out_s``; from then on the object is held still where the
motion left it (latched, even if the transfer aborts). Target, orientation and
their velocities are continuous: the offset starts at zero with zero velocity,
ends with zero velocity. Everything the giver does presenting and passing runs
about the moving pose (the pull is measured from where it means its hand to
be), and until it feels the partner its vertical spring is two-sided about it
(it lowers the object as well as raising it; a one-sided catch would ratchet
it up on every downward stroke). After the release the offset fades out along
the retract's minimum-jerk progress, so the hand ends at its start facing the
partner (the bounds hold until the release; the retract is a reach). A receiver
ignores these fields: a ``mover`` receiver is the nominal one.

Why the giver yields instead of lowering its position target: both hands
hold one rigid object, so a lower target would pull the object down against
the partner (an internal force that the fingertips feel as load, which keeps
the giver from ever feeling unloaded). The relative motion of Fig. 7 comes
from the receiver's raise and the giver's catch height.

The arm's spring never pushes harder than ``max_spring_force_N``: the target
sent is clipped to that distance from the hand, so a partner that holds on is
pulled, not yanked.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from typing import Any, cast

import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.human.hand import Q_WORLD_HUMAN_HAND, HumanHandParams
from handoverkit.motion.minimum_jerk import minimum_jerk
from handoverkit.objects import ObjectSpec
from handoverkit.party import Command, Observation, Role
from handoverkit.spatial import (
    UNIT_TOL,
    matrix_from_quat,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    rotate,
)

__all__ = [
    "MOVER_BAND_HZ",
    "MOVER_COMPONENTS",
    "HumanParams",
    "MoverSignal",
    "SimulatedHuman",
    "grip_force_law",
    "mover_clock",
]

_G = 9.81


def grip_force_law(
    load_N: float,
    *,
    offset_N: float,
    gain: float,
    friction: float,
    margin: float,
    max_N: float,
) -> float:
    """Grip force for a felt load: ``min(max(g0 + k load, margin load / (2 mu)), max)``.

    Args:
        load_N: load carried by the fingertips, N (negative counts as 0).
        offset_N: grip at zero load ``g0``, N.
        gain: slope ``k`` of grip over load, N/N.
        friction: friction coefficient ``mu`` the grip assumes (two pads).
        margin: safety factor over the slip limit ``load / (2 mu)``.
        max_N: largest grip, N.

    Returns:
        Grip (per-pad normal) force, N.
    """
    load = load_N if load_N > 0.0 else 0.0
    grip = offset_N + gain * load
    slip = margin * load / (2.0 * friction)
    if slip > grip:
        grip = slip
    return grip if grip < max_N else max_N


def _vec(value: object, n: int, where: str) -> tuple[float, ...]:
    try:
        # not iterable, or an entry not a number: TypeError / ValueError, caught below
        out = tuple(float(v) for v in cast(Iterable[Any], value))
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected {n} numbers, got {value!r}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ConfigError(f"{where}: expected {n} finite numbers, got {value!r}")
    return out


# Validation table: field -> (low, high, low_inclusive).
_RANGES: dict[str, tuple[float, float, bool]] = {
    "reaction_delay_s": (0.0, 5.0, True),
    "offer_wait_m": (0.0, 1.0, True),
    "reach_duration_s": (0.05, 10.0, True),
    "grip_offset_N": (0.0, 100.0, False),
    "grip_gain": (0.0, 20.0, True),
    "grip_margin": (1.0, 10.0, True),
    "friction_estimate": (0.0, 5.0, False),
    "grasp_force_N": (0.0, 100.0, False),
    "close_distance_m": (0.0, 0.5, False),
    "contact_force_N": (0.0, 50.0, False),
    "transfer_duration_s": (0.0, 10.0, False),
    "raise_m": (0.0, 0.2, True),
    "full_load_fraction": (0.0, 1.0, False),
    "full_load_hold_s": (0.0, 5.0, True),
    "lower_m": (0.0, 0.2, True),
    "release_share": (0.0, 1.0, True),
    "safety_grip_s": (0.0, 5.0, True),
    "pull_release_N": (0.0, 200.0, False),
    "partner_near_m": (0.0, 1.0, False),
    "near_hold_s": (0.0, 5.0, True),
    "abort_hold_s": (0.0, 5.0, True),
    "load_noise_N": (0.0, 10.0, True),
    "partner_follow": (0.0, 1.0, True),
    "yield_s": (0.0, 10.0, False),
    "retract_duration_s": (0.05, 10.0, True),
    "load_filter_s": (0.0, 1.0, True),
    "load_compensation": (0.0, 1.5, True),
    "max_spring_force_N": (0.0, 500.0, False),
    "abort_share": (0.0, 1.0, False),
    "abort_after_s": (0.0, 10.0, True),
    "abort_withdraw_m": (0.0, 0.2, True),
    "abort_wait_s": (0.0, 10.0, True),
    "touch_dwell_s": (0.0, 5.0, True),
    "touch_move_s": (0.05, 5.0, True),
    "touch_press_m": (0.0, 0.05, True),
    "insist_rate_N_s": (0.0, 200.0, True),
    "insist_max_N": (0.0, 50.0, True),
    "unload_s": (0.0, 10.0, False),
    "mover_amplitude_m": (0.0, 0.15, True),
    "mover_speed_mps": (0.0, 0.5, True),
    "mover_rot_amplitude_rad": (0.0, math.pi / 4.0, True),
    "mover_ang_speed_rad_s": (0.0, 2.0, True),
    "mover_ramp_in_s": (0.0, 5.0, False),
    "mover_ramp_out_s": (0.0, 5.0, False),
}

# Integer fields: field -> (low, high), both inclusive.
_COUNTS: dict[str, tuple[int, int]] = {
    "abort_count": (0, 5),
    "touch_count": (0, 20),
    "mover_seed": (0, 2**63 - 1),
}

_WITHDRAW_S = 0.5
"""An aborting receiver's move back takes this long, s (a short, unhurried move)."""

_REACH_AGAIN_S = 0.5
"""A receiver reaching again after an abort or an empty grasp takes this long, s."""

_FOLLOW_DOWN_M = 0.05
"""A passing giver's catch height follows its hand down at most this far below where it
presented the object, m (a partner holding the object lower is followed that far)."""

_BRUSH_M = 0.02
"""A toucher's brush sweeps this far below to this far above the grasp point, m."""


@dataclass(frozen=True)
class HumanParams:
    """Every parameter of the simulated human (see the module docstring).

    Defaults are a mid-range person (the ranges that :mod:`.profiles` draws
    from are in brackets).

    Attributes:
        hand: the physical hand and arm (stiffness 200-600 N/m lives there).
        p_world_start: the hand's start position (grasp frame), m.
        q_world_hand: the hand's orientation throughout ``(w, x, y, z)``.
        p_world_handover: where a giver presents the object's origin, and a
            receiver's guess of it before the object is seen, m
            (height 0.9-1.1 m).
        stand_distance_m: where the person stands, x from the robot base, m
            (1.0-1.3 m; recorded, the hand start derives from it).
        reaction_delay_s: from ``"go"`` to moving, s (0.1-0.3).
        offer_wait_m: a receiver that asked for an object the giver does not
            hold yet (seed 004 IV, R2H: the robot first picks it from a
            shelf) waits after ``"go"`` until it has seen the object move this
            far from where it first saw it, then starts its reaction delay, m;
            0 (the default, every profile): it starts at ``"go"``.
        reach_duration_s: minimum-jerk reach time, s (0.6-1.2).
        grip_offset_N: grip at zero load ``g0``, N (1-3).
        grip_gain: grip over load slope ``k``, N/N (1.5-3, seed 000 Fig. 6).
        grip_margin: safety factor over the slip limit ``load / (2 mu)``.
        friction_estimate: friction coefficient ``mu`` the person's grip
            assumes (the registry objects have 0.6-0.8).
        grasp_force_N: receiver's grip when closing, before load, N.
        close_distance_m: receiver closes when this close to the grasp point, m.
        contact_force_N: per-pad normal force that counts as touching, N.
        transfer_duration_s: receiver's load-taking ramp, s (0.3-0.5).
        raise_m: receiver raises its hand this much over the transfer, m.
        full_load_fraction: share of the weight that counts as holding it all.
        full_load_hold_s: receiver holds the full load this long before retracting, s.
        lower_m: giver lowers its hand this much as its share goes to zero, m.
        release_share: giver's share at or below which it may let go.
        safety_grip_s: giver's post-unloading grip before opening, s (0.1-0.2).
        pull_release_N: a pull toward the partner this strong also lets the giver go, N.
        partner_near_m: the giver shares the load only while it sees the
            partner's hand this close to the object's other grasp point, m.
        near_hold_s: a giver that has seen the partner's hand there this long
            starts the transfer even without feeling it take load (a light
            object's load is lost in the sensing noise), s.
        abort_hold_s: a giver in transfer whose load has come back (the
            partner let go) for this long holds on again, s.
        load_noise_N: felt-load uncertainty added to the thresholds (so a
            light object's share is not judged from sensor noise), N.
        partner_follow: giver's sideways following of the robot's hand, 0-1.
        yield_s: a giver's arm gives way to the partner: at once upward and,
            in the transfer, with time constant ``2 yield_s`` sideways and
            ``8 yield_s`` downward, s.
        retract_duration_s: minimum-jerk retract time, s.
        load_filter_s: time constant of the felt-load low pass, s.
        load_compensation: share of the carried load the arm lifts by feed-forward.
        max_spring_force_N: largest force the arm's spring exerts, N.
        abort_count: how many grasps a receiver aborts before it takes the
            object (0: never, the nominal person; the ``abort`` profile: 1).
        abort_share: share of the weight an aborting receiver's arm holds up
            while sharing, 0-1 (``abort`` draws 0.55-0.8).
        abort_after_s: an aborting receiver shares the load this long after
            its ramp before letting go, s (seed 004 Fig. 9: about 2.5 s;
            ``abort`` draws 1.0-2.0 to fit a 10 s trial).
        abort_withdraw_m: how far it moves its open hand back, away from the
            partner, m ("a few cm"; ``abort`` draws 3-6 cm).
        abort_wait_s: how long it waits, hand back, before reaching again, s
            (seed 004 Fig. 9: about 2 s; ``abort`` draws 1.0-2.0).
        touch_count: how many times a receiver touches the object without
            grasping before it grasps (0: never, the nominal person; the
            ``toucher`` profile draws 3-5).
        touch_dwell_s: how long each touch stays on the object, s.
        touch_move_s: the move onto and off the object of each touch, s.
        touch_press_m: how far past the object's surface a touch aims, m
            (the arm's spring presses with about ``k touch_press_m``).
        insist_rate_N_s: a receiver whose load-taking ramp has ended without
            the object coming (its felt load short of the full load) lifts
            and pulls harder at this rate, N/s (5-15; 0: it never insists).
        insist_max_N: the most it adds, as upward force and as pull toward
            itself each, N (5-15).
        unload_s: a giver in the transfer gives its upward support away
            over this long, s (0.3-0.5, seed 000 II-A's 300-500 ms).
        mover_amplitude_m: a presenting giver moves the object at most this
            far from the presented position along each of its hand's axes, m
            (0: it holds still, every profile but ``mover``, which draws
            3-6 cm; see the module docstring, **Mover**).
        mover_speed_mps: bound on the speed (the norm of the velocity) of
            that motion, m/s (``mover``: 0.05-0.10); zero exactly when
            ``mover_amplitude_m`` is.
        mover_rot_amplitude_rad: bound on each component of the rotation
            vector, in its hand's frame, that turns the presented object about
            the grasp point, rad (``mover``: 5-15 deg); 0: no rotation.
        mover_ang_speed_rad_s: bound on the norm of that rotation's angular
            velocity, rad/s (``mover``: 0.2-0.4); zero exactly when
            ``mover_rot_amplitude_rad`` is.
        mover_ramp_in_s: the motion's clock speeds up from still to full pace
            over this long after the reach ends, s (0.5).
        mover_ramp_out_s: and slows to a halt over this long once the person
            feels the partner take hold (its share below 0.9, or a pull), s (0.3).
        mover_seed: seed of the motion's own generator (its frequencies and
            amplitudes), drawn from the person's stream by the ``mover``
            profile; 0 elsewhere (unused while the motion is off).
    """

    hand: HumanHandParams = field(default_factory=HumanHandParams)
    p_world_start: tuple[float, float, float] = (0.95, 0.0, 0.85)  # m
    q_world_hand: tuple[float, float, float, float] = Q_WORLD_HUMAN_HAND
    p_world_handover: tuple[float, float, float] = (0.6, 0.0, 1.0)  # m
    stand_distance_m: float = 1.15  # m
    reaction_delay_s: float = 0.2  # s
    offer_wait_m: float = 0.0  # m
    reach_duration_s: float = 0.9  # s
    grip_offset_N: float = 2.0  # N
    grip_gain: float = 2.0  # N/N
    grip_margin: float = 1.5  # -
    friction_estimate: float = 0.7  # -
    grasp_force_N: float = 3.0  # N
    close_distance_m: float = 0.02  # m
    contact_force_N: float = 0.5  # N
    transfer_duration_s: float = 0.4  # s
    raise_m: float = 0.03  # m
    full_load_fraction: float = 0.9  # -
    full_load_hold_s: float = 0.15  # s
    lower_m: float = 0.02  # m
    release_share: float = 0.1  # -
    safety_grip_s: float = 0.15  # s
    pull_release_N: float = 5.0  # N
    partner_near_m: float = 0.06  # m
    near_hold_s: float = 0.3  # s
    abort_hold_s: float = 0.2  # s
    load_noise_N: float = 0.2  # N
    partner_follow: float = 0.3  # -
    yield_s: float = 0.05  # s
    retract_duration_s: float = 0.8  # s
    load_filter_s: float = 0.02  # s
    load_compensation: float = 0.9  # -
    max_spring_force_N: float = 25.0  # N
    abort_count: int = 0  # -
    abort_share: float = 0.6  # -
    abort_after_s: float = 1.5  # s
    abort_withdraw_m: float = 0.04  # m
    abort_wait_s: float = 1.5  # s
    touch_count: int = 0  # -
    touch_dwell_s: float = 0.4  # s
    touch_move_s: float = 0.3  # s
    touch_press_m: float = 0.01  # m
    insist_rate_N_s: float = 10.0  # N/s
    insist_max_N: float = 10.0  # N
    unload_s: float = 0.4  # s
    mover_amplitude_m: float = 0.0  # m, per axis of the hand
    mover_speed_mps: float = 0.0  # m/s, norm
    mover_rot_amplitude_rad: float = 0.0  # rad, per component of the rotation vector
    mover_ang_speed_rad_s: float = 0.0  # rad/s, norm
    mover_ramp_in_s: float = 0.5  # s
    mover_ramp_out_s: float = 0.3  # s
    mover_seed: int = 0  # -

    def __post_init__(self) -> None:
        if not isinstance(self.hand, HumanHandParams):
            raise ConfigError(f"HumanParams.hand: expected HumanHandParams, got {self.hand!r}")
        for name in ("p_world_start", "p_world_handover"):
            object.__setattr__(self, name, _vec(getattr(self, name), 3, f"HumanParams.{name}"))
        q = _vec(self.q_world_hand, 4, "HumanParams.q_world_hand")
        if abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-6:
            raise ConfigError(f"HumanParams.q_world_hand: expected a unit quaternion, got {q!r}")
        object.__setattr__(self, "q_world_hand", q)
        d = self.stand_distance_m
        if isinstance(d, bool) or not isinstance(d, int | float) or not 0.3 <= d <= 5.0:
            raise ConfigError(f"HumanParams.stand_distance_m: expected 0.3..5 m, got {d!r}")
        for f in fields(self):
            if f.name not in _RANGES:
                continue
            v = getattr(self, f.name)
            lo, hi, lo_incl = _RANGES[f.name]
            ok = (
                not isinstance(v, bool)
                and isinstance(v, int | float)
                and math.isfinite(v)
                and (v >= lo if lo_incl else v > lo)
                and v <= hi
            )
            if not ok:
                lo_s = "[" if lo_incl else "("
                raise ConfigError(
                    f"HumanParams.{f.name}: expected a number in {lo_s}{lo:g}, {hi:g}], got {v!r}"
                )
        for name, (lo_n, hi_n) in _COUNTS.items():
            n = getattr(self, name)
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or not lo_n <= n <= hi_n:
                raise ConfigError(
                    f"HumanParams.{name}: expected a whole number in {lo_n}..{hi_n}, got {n!r}"
                )
            object.__setattr__(self, name, int(n))
        if self.grasp_force_N > self.hand.max_grip_force_N:
            raise ConfigError(
                f"HumanParams.grasp_force_N: expected <= hand.max_grip_force_N "
                f"({self.hand.max_grip_force_N:g} N), got {self.grasp_force_N!r}"
            )
        for amp, speed, unit in (
            ("mover_amplitude_m", "mover_speed_mps", "m"),
            ("mover_rot_amplitude_rad", "mover_ang_speed_rad_s", "rad"),
        ):
            a, v = getattr(self, amp), getattr(self, speed)
            if (a > 0.0) != (v > 0.0):
                raise ConfigError(
                    f"HumanParams.{speed}: the mover's motion needs both an amplitude and a "
                    f"speed bound, or neither (0 and 0: off); got {amp} = {a!r} {unit} and "
                    f"{speed} = {v!r} {unit}/s"
                )

    @property
    def mover_on(self) -> bool:
        """Whether a giver with these parameters moves the object while it presents it."""
        return self.mover_amplitude_m > 0.0 or self.mover_rot_amplitude_rad > 0.0


_Vec3 = tuple[float, float, float]
_ZERO3: _Vec3 = (0.0, 0.0, 0.0)


# -- the mover's motion ---------------------------------------------------------------

MOVER_COMPONENTS = 3
"""Sinusoids per axis of the mover's motion: with incommensurate frequencies the sum
looks random to a tracker and still has bounds known in closed form."""

MOVER_BAND_HZ = (0.1, 0.5)
"""The band the mover's frequencies are drawn from, Hz: an unhurried repositioning,
not a tremor (assumed: seed 004 gives no numbers; its EKF models the object's
velocity as piecewise constant, eq. 9, which a slow motion keeps true)."""


def _ramp_integral(x: float) -> float:
    """``int_0^x`` of the minimum-jerk ramp :func:`_smooth`, for ``x`` in [0, 1]."""
    x2 = x * x
    return x2 * x2 * (2.5 + x * (-3.0 + x))


def mover_clock(
    t_s: float, t_stop_s: float | None, *, ramp_in_s: float, ramp_out_s: float
) -> tuple[float, float]:
    """The mover's motion clock ``phi`` and its rate ``dphi/dt`` (closed form).

    The motion is a fixed signal of ``phi`` (:class:`MoverSignal`); the clock
    starts it and stops it. Its rate rises from 0 to 1 over ``ramp_in_s`` (a
    minimum-jerk ramp), stays 1, and once the person feels the partner take
    hold at ``t_stop_s`` falls from its value then to 0 over ``ramp_out_s``:
    the motion's speed is the rate times the signal's, so it never exceeds the
    signal's bound, it starts and ends with zero velocity, and it ends where
    the clock stops (the object held still, not put back).

    Args:
        t_s: time since the person began presenting, s (the clock is 0 before).
        t_stop_s: time since then at which it felt the partner take hold, s;
            ``None``: not yet.
        ramp_in_s: the rate's rise time, s (> 0).
        ramp_out_s: the rate's fall time, s (> 0).

    Returns:
        ``(phi, rate)``: the clock, s, and its rate, 0-1.
    """

    def running(u: float) -> tuple[float, float]:
        if u <= 0.0:
            return 0.0, 0.0
        if u >= ramp_in_s:
            return 0.5 * ramp_in_s + (u - ramp_in_s), 1.0
        x = u / ramp_in_s
        return ramp_in_s * _ramp_integral(x), _smooth(x)

    if t_stop_s is None or t_s <= t_stop_s:
        return running(t_s)
    phi_stop, rate_stop = running(t_stop_s)
    x = (t_s - t_stop_s) / ramp_out_s
    if x >= 1.0:
        return phi_stop + 0.5 * rate_stop * ramp_out_s, 0.0
    phi = phi_stop + rate_stop * ramp_out_s * (x - _ramp_integral(x))
    return phi, rate_stop * (1.0 - _smooth(x))


@dataclass(frozen=True, eq=False)
class MoverSignal:
    """The mover's random motion of the presented pose as a function of its clock.

    Six axes: translation along the hand's ``x, y, z`` (up, closing axis,
    toward the partner for the default hand), then the rotation vector's
    components about them; each a sum of :data:`MOVER_COMPONENTS` sines
    ``a_k sin(omega_k phi)``, zero at ``phi = 0``. Bounds by construction:
    ``|x_i| <= sum |a_k|`` and ``|dx_i/dphi| <= sum |a_k| omega_k``, each scaled
    to at most the amplitude bound and to the speed bound over ``sqrt 3`` (so
    the norm of the three rates stays within it); the rotation's angular
    velocity is ``J_l(theta) dtheta/dt``, whose norm is at most that of
    ``dtheta/dt`` (the left Jacobian of SO(3) has singular values 1 and
    ``|2 sin(|theta|/2)| / |theta| <= 1``).

    Attributes:
        omega_rad_s: angular frequencies ``(6, K)``, rad/s (clock seconds).
        amplitude: signed amplitudes ``(6, K)``, m (rows 0-2) and rad (rows 3-5).
    """

    omega_rad_s: np.ndarray
    amplitude: np.ndarray

    @classmethod
    def from_params(cls, params: HumanParams) -> MoverSignal:
        """Draw the signal from ``params.mover_seed`` and scale it to the params' bounds.

        Frequencies uniform in :data:`MOVER_BAND_HZ`, amplitudes' magnitudes
        uniform in 0.5-1 (no component negligible) with random signs, then
        each axis scaled by ``min(A / sum|w|, (V / sqrt 3) / sum |w| omega)``.
        """
        rng = np.random.default_rng(params.mover_seed)
        shape = (6, MOVER_COMPONENTS)
        lo, hi = MOVER_BAND_HZ
        omega = 2.0 * math.pi * rng.uniform(lo, hi, shape)
        w = rng.uniform(0.5, 1.0, shape) * (2.0 * rng.integers(0, 2, shape) - 1.0)
        bounds = np.repeat(
            [
                (params.mover_amplitude_m, params.mover_speed_mps),
                (params.mover_rot_amplitude_rad, params.mover_ang_speed_rad_s),
            ],
            3,
            axis=0,
        )
        a_sum = np.abs(w).sum(axis=1)
        v_sum = (np.abs(w) * omega).sum(axis=1)
        scale = np.minimum(bounds[:, 0] / a_sum, bounds[:, 1] / math.sqrt(3.0) / v_sum)
        return cls(omega_rad_s=omega, amplitude=w * scale[:, None])

    def at(self, phi: float) -> tuple[np.ndarray, np.ndarray]:
        """The six axes and their derivatives with respect to the clock at ``phi``.

        Returns:
            ``(x, dx_dphi)``, each ``(6,)``: m and rad, m/s and rad/s per unit rate.
        """
        arg = self.omega_rad_s * phi
        x = (self.amplitude * np.sin(arg)).sum(axis=1)
        dx = (self.amplitude * self.omega_rad_s * np.cos(arg)).sum(axis=1)
        return x, dx


def _left_jacobian_times(theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``J_l(theta) v``: the world angular velocity of ``exp(theta)`` moving at ``v``."""
    a = float(np.linalg.norm(theta))
    if a < 1e-6:
        c1, c2 = 0.5, 1.0 / 6.0
    else:
        c1 = (1.0 - math.cos(a)) / (a * a)
        c2 = (a - math.sin(a)) / (a * a * a)
    tv = np.cross(theta, v)
    return v + c1 * tv + c2 * np.cross(theta, tv)


_F64 = np.dtype(np.float64)


def _floats(a: object) -> list[float]:
    """``a`` (an array of any shape) as a flat list of Python floats."""
    if type(a) is np.ndarray and a.dtype == _F64:
        return a.tolist() if a.ndim == 1 else a.ravel().tolist()
    return np.asarray(a, dtype=float).ravel().tolist()


def _vec3(a: object) -> _Vec3:
    """A 3-vector as a tuple of Python floats."""
    x, y, z = _floats(a)
    return (x, y, z)


def _finite(values: list[float]) -> bool:
    """All entries finite: a NaN or inf anywhere makes the sum non-finite (fast)."""
    s = 0.0
    for v in values:
        s += v
    return math.isfinite(s)


def _dist(a: _Vec3 | list[float], b: _Vec3 | list[float]) -> float:
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


class SimulatedHuman:
    """The simulated human partner, a :class:`~handoverkit.party.Party`.

    Positions are kept as tuples of Python floats: the 200 Hz step is a few
    dozen scalar operations, which numpy's per-call overhead would dominate.

    Args:
        params: behaviour and hand parameters (drawn by :func:`.profiles.sample_human`).
        role: ``Role.GIVER`` or ``Role.RECEIVER`` (or its name).
        obj: the object being handed over (the person knows where to hold it
            and roughly what it weighs).
        name: for summaries.

    Attributes:
        period_s: the person decides every 5 ms (200 Hz, well above human
            sensorimotor bandwidth); its compliant arm acts on the hand at
            every physics tick with the latest command.
    """

    period_s = 0.005

    def __init__(
        self,
        params: HumanParams,
        role: Role | str,
        *,
        obj: ObjectSpec,
        name: str = "simulated-human",
    ) -> None:
        if not isinstance(params, HumanParams):
            raise ConfigError(f"SimulatedHuman.params: expected HumanParams, got {params!r}")
        if not isinstance(obj, ObjectSpec):
            raise ConfigError(f"SimulatedHuman.obj: expected an ObjectSpec, got {obj!r}")
        self.params = params
        self.role = Role.parse(role)
        self.obj = obj
        self.name = name
        self._is_receiver = self.role is Role.RECEIVER
        self._weight = _G * obj.mass_kg
        self._offset = obj.grasp_offset(self.role is Role.GIVER)
        offset = np.asarray(self._offset, dtype=float)
        self._offset_t = _vec3(offset)
        other = np.asarray(obj.grasp_offset(self.role is not Role.GIVER), dtype=float)
        # The partner's grasp point from this hand's: p + (other offset - own offset).
        self._to_other = _vec3(other - offset)
        # Where a giver presents, and a receiver's guess before it sees the object.
        self._guess = _vec3(np.array(params.p_world_handover) + offset)
        self._follow_base_y = float(params.p_world_handover[1] + offset[1])
        self._q_hand = np.array(params.q_world_hand)
        self._stiffness = params.hand.stiffness
        self._k_t = params.hand.stiffness_N_per_m
        self._e_max = params.max_spring_force_N / self._k_t
        front = rotate(self._q_hand, np.array([0.0, 0.0, 1.0]))
        front[2] = 0.0
        n = float(np.linalg.norm(front))
        if n < 1e-6:
            raise ConfigError(
                "HumanParams.q_world_hand: the hand's approach axis (local z) must not be "
                f"vertical, got q = {params.q_world_hand!r}"
            )
        self._u_front = _vec3(front / n)  # horizontal direction toward the partner
        self._u_close = _vec3(rotate(self._q_hand, np.array([0.0, 1.0, 0.0])))  # closing axis
        self._u_up = _vec3(rotate(self._q_hand, np.array([1.0, 0.0, 0.0])))  # the hand's up
        # The mover's motion: a giver's only (a receiver with these params is nominal).
        self._mover = (
            MoverSignal.from_params(params) if self.role is Role.GIVER and params.mover_on else None
        )
        self._R_hand = matrix_from_quat(self._q_hand)  # the hand's axes, world from hand
        self._reset_state(params.p_world_start, 0.0)

    # -- state ---------------------------------------------------------------

    def _reset_state(self, p_hold: _Vec3, t: float) -> None:
        self.phase = "wait"
        self._t_last = t
        self._t_go: float | None = None  # when it acts on "go" (after an offer, if it waits)
        self._go_heard = False
        self._offer_ref: _Vec3 | None = None
        self._t_phase = t
        self._p_hold = p_hold  # where the hand is held when not moving
        self._p_from = p_hold  # start of the current minimum-jerk move
        self._p_cmd = p_hold  # last commanded target
        self._p_pull_ref = p_hold  # where a pull is measured from
        self._p_present = p_hold  # where a giver presented the object
        self._move_T = self.params.reach_duration_s
        self._goal = p_hold
        self._load = 0.0  # felt support, N (the upward fingertip force)
        self._shear = 0.0  # felt shear, N (the pads' tangential magnitudes): the grip's input
        self._normal = (0.0, 0.0)
        self._width_hist = [float("nan")] * 3  # opening at t-40 ms, t-20 ms, now
        self._t_width = t
        self._t_full: float | None = None
        self._t_safe: float | None = None
        self._t_back: float | None = None
        self._t_near: float | None = None
        self._ff_transfer = 0.0
        self._ff_entry = 0.0  # a giver's support when its transfer began, N
        self._effort = 0.0  # a receiver's insisting lift and pull, N
        self._pull = 0.0
        self._share_min = 1.0
        self._aborts_left = self.params.abort_count
        self._t_opened: float | None = None
        self._touches_left = self.params.touch_count
        self._touch_plan: list[tuple[_Vec3, _Vec3, float]] = []
        self._mover_t0: float | None = None  # when a mover began presenting (its clock's 0)
        self._mover_t_stop: float | None = None  # when it felt the partner take hold
        self._mover_p: _Vec3 = _ZERO3  # this tick's offset of the presented position, m
        self._mover_rate = 0.0  # its clock's rate, 0-1 (1: full pace; 0: still)
        self._q_target = self._q_hand  # the orientation sent (the mover turns it)
        self._w_target: _Vec3 = _ZERO3  # and its angular velocity, rad/s

    def reset(self, obs: Observation) -> None:
        """Start a trial: hold the hand where it is (giver: holding the object)."""
        p = np.asarray(obs.p_world_ee, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            p = np.array(self.params.p_world_start)
        self._reset_state(_vec3(p), float(obs.t_s))
        self._sense(obs, 0.0, _floats(obs.p_world_ee))

    # -- sensing ---------------------------------------------------------------

    def _sense(self, obs: Observation, dt: float, p: list[float]) -> None:
        force, ft, fn = obs.touch_force_world_N, obs.finger_tangential_N, obs.finger_normal_N
        tau = self.params.load_filter_s
        a = 1.0 if tau <= 0.0 or dt <= 0.0 else dt / (tau + dt)
        if force is not None and len(force) == 3:
            values = _floats(force)
            if _finite(values):
                self._load += a * (values[2] - self._load)  # the upward part: world z is up
        if ft is not None:
            values = _floats(ft)
            if _finite(values):
                raw = 0.0
                for v in values:
                    if v > 0.0:
                        raw += v
                self._shear += a * (raw - self._shear)
        if fn is not None and len(fn) >= 2:
            values = _floats(fn)
            if _finite(values):
                self._normal = (values[0], values[1])
        w = obs.gripper_width_m
        if math.isfinite(w) and obs.t_s - self._t_width >= 0.02:
            self._width_hist = [self._width_hist[1], self._width_hist[2], float(w)]
            self._t_width = obs.t_s
        # Pull felt through the arm: deflection from the intended position toward the
        # partner, who stands in front (along the hand's approach axis, horizontally).
        r, u = self._p_pull_ref, self._u_front
        self._pull = self._k_t * (
            (p[0] - r[0]) * u[0] + (p[1] - r[1]) * u[1] + (p[2] - r[2]) * u[2]
        )

    def _seen_grasp_point(self, obs: Observation) -> _Vec3 | None:
        """The object's grasp point for this hand as seen: ``p + rotate(q, offset)``."""
        tp = obs.object
        if tp is None:
            return None
        p, q = _floats(tp.p_world), _floats(tp.q_world)
        if not (_finite(p) and _finite(q)):
            return None
        if len(p) != 3 or len(q) != 4:
            return _vec3(tp.p_world + rotate(tp.q_world, self._offset))
        w, x, y, z = q
        if not abs(math.sqrt(w * w + x * x + y * y + z * z) - 1.0) <= UNIT_TOL:
            rotate(tp.q_world, self._offset)  # raises the InputError that names the quaternion
        a, b, c = self._offset_t
        # spatial.rotate on scalars: t = 2 u x v ; v' = v + w t + u x t
        tx, ty, tz = 2.0 * (y * c - z * b), 2.0 * (z * a - x * c), 2.0 * (x * b - y * a)
        return (
            p[0] + (a + w * tx + (y * tz - z * ty)),
            p[1] + (b + w * ty + (z * tx - x * tz)),
            p[2] + (c + w * tz + (x * ty - y * tx)),
        )

    @property
    def felt_load_N(self) -> float:
        """The filtered load felt in the fingertips (the upward part of their force), N."""
        return self._load

    @property
    def felt_shear_N(self) -> float:
        """The filtered shear felt in the fingertips (the grip's input), N."""
        return self._shear

    @property
    def felt_share(self) -> float:
        """Felt load over the object's weight."""
        return self._load / self._weight

    def _grip(self, load: float) -> float:
        p = self.params
        return grip_force_law(
            load,
            offset_N=p.grip_offset_N,
            gain=p.grip_gain,
            friction=p.friction_estimate,
            margin=p.grip_margin,
            max_N=p.hand.max_grip_force_N,
        )

    def _enter(self, phase: str, t: float) -> None:
        self.phase = phase
        self._t_phase = t

    def _start_move(self, goal: _Vec3, duration_s: float, t: float) -> None:
        self._p_from = self._p_cmd
        self._goal = goal
        self._move_T = duration_s
        self._t_phase = t

    def _mover_offset(
        self, t: float, *, fade: float = 1.0, dfade: float = 0.0
    ) -> tuple[_Vec3, _Vec3]:
        """The mover's offset of its presented pose at ``t``, faded by ``fade``.

        Sets the orientation target (the hand's usual one turned by the rotation
        vector, in the hand's frame, about the grasp point) and its angular
        velocity ``R_hand J_l(theta) dtheta/dt``.

        Args:
            t: now, s.
            fade: factor on the offset (1 while presenting; it falls to 0 over the
                retract); ``dfade`` its rate, 1/s.

        Returns:
            The position offset and its velocity, world frame, m and m/s.
        """
        assert self._mover is not None and self._mover_t0 is not None
        pr = self.params
        t0, t_stop = self._mover_t0, self._mover_t_stop
        phi, rate = mover_clock(
            t - t0,
            None if t_stop is None else t_stop - t0,
            ramp_in_s=pr.mover_ramp_in_s,
            ramp_out_s=pr.mover_ramp_out_s,
        )
        self._mover_rate = rate
        x, dx = self._mover.at(phi)
        x_f = fade * x
        v_f = (fade * rate) * dx + dfade * x
        R = self._R_hand
        theta = x_f[3:]
        self._q_target = quat_mul(self._q_hand, quat_from_axis_angle(theta))
        self._w_target = _vec3(R @ _left_jacobian_times(theta, v_f[3:]))
        self._mover_p = _vec3(R @ x_f[:3])
        return self._mover_p, _vec3(R @ v_f[:3])

    # -- the tick ----------------------------------------------------------------

    def step(self, obs: Observation) -> Command:
        """One tick of behaviour: returns the arm target, feed-forward and grip."""
        t = float(obs.t_s)
        dt = t - self._t_last
        self._t_last = t
        p_now = _floats(obs.p_world_ee)
        self._sense(obs, dt, p_now)
        if "go" in obs.cues:
            self._go_heard = True
        if self._t_go is None and self._go_heard and self._offered(obs):
            self._t_go = t
        if self._is_receiver:
            p_t, v_t, ff_z, grip = self._receiver(obs, t, dt, p_now)
        else:
            p_t, v_t, ff_z, grip = self._giver(obs, t, dt, p_now)
        # The arm's spring never pulls or pushes harder than max_spring_force_N.
        e0, e1, e2 = p_t[0] - p_now[0], p_t[1] - p_now[1], p_t[2] - p_now[2]
        n = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        e_max = self._e_max
        if n > e_max:
            s = e_max / n
            p_t = (p_now[0] + e0 * s, p_now[1] + e1 * s, p_now[2] + e2 * s)
        self._p_cmd = p_t
        # A presenting giver judges a pull by how far its hand was drawn from where
        # it presented the object (its arm yields sideways, its intention does not).
        # A mover intends its hand where its motion has taken the presented position.
        presenting = not self._is_receiver and self.phase in ("present", "transfer")
        if presenting and self._mover_t0 is not None:
            r, m = self._p_present, self._mover_p
            self._p_pull_ref = (r[0] + m[0], r[1] + m[1], r[2] + m[2])
        else:
            self._p_pull_ref = self._p_present if presenting else p_t
        w_t = self._w_target
        command = Command(
            p_world_target=np.array(p_t),
            q_world_target=self._q_target,
            twist_target=np.array((v_t[0], v_t[1], v_t[2], w_t[0], w_t[1], w_t[2])),
            stiffness=self._stiffness,
            wrench_ff=np.array((0.0, 0.0, ff_z, 0.0, 0.0, 0.0)),
            grip_force_N=grip,
            phase=self.phase,
            signals={
                "felt_load_N": self._load,
                "felt_share": self._load / self._weight,
                "felt_shear_N": self._shear,
                "grip_cmd_N": grip,
                "pull_N": self._pull,
                "effort_N": self._effort,
            },
        )
        if self._mover is not None:
            command.signals["mover_rate"] = self._mover_rate
        return command

    def _moving(self, t: float) -> tuple[_Vec3, _Vec3, float]:
        """The current minimum-jerk move at ``t``: position, velocity, progress (unclipped).

        :func:`~handoverkit.motion.minimum_jerk.minimum_jerk` on scalars, the
        same operations in the same order.
        """
        t_rel = t - self._t_phase
        T = self._move_T
        a, b = self._p_from, self._goal
        tau = t_rel / T
        tau = 0.0 if tau < 0.0 else (1.0 if tau > 1.0 else tau)
        tau2 = tau * tau
        tau3 = tau2 * tau
        s = tau3 * (10.0 + tau * (-15.0 + 6.0 * tau))
        ds = 30.0 * tau2 * (1.0 - tau) ** 2 / T
        d0, d1, d2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        p = (a[0] + d0 * s, a[1] + d1 * s, a[2] + d2 * s)
        v = (d0 * ds, d1 * ds, d2 * ds)
        if not math.isfinite(t_rel + p[0] + p[1] + p[2] + v[0] + v[1] + v[2]):
            # Not finite somewhere: minimum_jerk names the bad input (or copes).
            pa, va, _ = minimum_jerk(np.array(a), np.array(b), T, t_rel)
            p, v = _vec3(pa), _vec3(va)
        return p, v, t_rel / T

    def _offered(self, obs: Observation) -> bool:
        """Whether a receiver that waits for an offer has seen the object move ``offer_wait_m``."""
        d = self.params.offer_wait_m
        if d <= 0.0 or not self._is_receiver:
            return True
        tp = obs.object
        if tp is None:
            return False
        p = _floats(tp.p_world)
        if not _finite(p):
            return False
        if self._offer_ref is None:
            self._offer_ref = (p[0], p[1], p[2])
        return _dist(p, self._offer_ref) >= d

    def _started(self, t: float) -> bool:
        return self._t_go is not None and t >= self._t_go + self.params.reaction_delay_s

    # -- receiver ---------------------------------------------------------------

    def _receiver(
        self, obs: Observation, t: float, dt: float, p_now: list[float]
    ) -> tuple[_Vec3, _Vec3, float, float]:
        pr = self.params
        W = self._weight
        seen = self._seen_grasp_point(obs)
        if self.phase == "wait":
            if not self._started(t):
                return self._p_hold, _ZERO3, 0.0, 0.0
            self._enter("reach", t)
            self._start_move(seen if seen is not None else self._guess, pr.reach_duration_s, t)
        if self.phase == "abort":
            # Changed its mind (seed 004 Fig. 9): open, move back, wait, reach again.
            if self._t_opened is None:
                w = obs.gripper_width_m
                opened = math.isfinite(w) and w >= self.obj.grip_width_m + 0.01
                if not opened and t - self._t_phase < 0.4:
                    return self._p_hold, _ZERO3, 0.0, 0.0
                self._t_opened = t
                h, u, d = self._p_hold, self._u_front, pr.abort_withdraw_m
                self._start_move(
                    (h[0] - d * u[0], h[1] - d * u[1], h[2] - d * u[2]), _WITHDRAW_S, t
                )
            p_t, v_t, tau = self._moving(t)
            if tau < 1.0 or t - self._t_opened < _WITHDRAW_S + pr.abort_wait_s:
                return p_t, v_t, 0.0, 0.0
            self._t_opened = None
            self._enter("reach", t)
            self._start_move(seen if seen is not None else self._p_hold, _REACH_AGAIN_S, t)
        if self.phase == "reach":
            if seen is not None:
                self._goal = seen  # online correction: re-aim at the object as seen
            p_t, v_t, _ = self._moving(t)
            if _dist(p_now, self._goal) < pr.close_distance_m:
                self._p_hold = self._goal
                if self._touches_left > 0:
                    self._touch_plan = self._plan_touches(obs)
                    self._touches_left = 0
                    self._enter("touch", t)
                else:
                    self._enter("grasp", t)
            else:
                return p_t, v_t, 0.0, 0.0
        if self.phase == "touch":
            if seen is not None:
                self._p_hold = seen  # touches are placed on the object as seen
            off, v_t, done = self._touch_offset(t - self._t_phase)
            h = self._p_hold
            if not done:
                return (h[0] + off[0], h[1] + off[1], h[2] + off[2]), v_t, 0.0, 0.0
            self._enter("grasp", t)
        if self.phase == "grasp":
            if seen is not None:
                self._p_hold = seen  # keep tracking the object until the pads touch
            w_old, _, w_now = self._width_hist
            c = pr.contact_force_N
            touching = self._normal[0] >= c and self._normal[1] >= c
            stalled = (
                t - self._t_phase > 0.06
                and math.isfinite(w_old)
                and abs(w_old - w_now) < 5e-4
                and w_now > 0.005
            )
            if math.isfinite(w_now) and w_now < 0.005 and t - self._t_phase > 0.05:
                # Closed on nothing: open and reach again.
                self._enter("reach", t)
                self._start_move(seen if seen is not None else self._goal, _REACH_AGAIN_S, t)
                return self._p_cmd, _ZERO3, 0.0, 0.0
            if not (touching or stalled):
                return self._p_hold, _ZERO3, 0.0, pr.grasp_force_N
            self._enter("transfer", t)
        if self.phase == "transfer" and self._aborts_left > 0:
            # Sharing only (seed 004 eq. 17): part of the weight, no raise, then abort.
            s = _smooth((t - self._t_phase) / pr.transfer_duration_s)
            load_ant = pr.abort_share * W * s
            grip = max(self._grip(max(self._shear, load_ant)), pr.grasp_force_N)
            if t - self._t_phase < pr.transfer_duration_s + pr.abort_after_s:
                # The arm's upward force is that share: feed-forward plus its own spring.
                # Sideways it follows the object: it shares, it does not pull.
                h = self._p_hold
                spring = self._k_t * (h[2] - p_now[2])
                ff = min(max(pr.load_compensation * load_ant - spring, 0.0), 1.5 * W)
                return (p_now[0], p_now[1], h[2]), _ZERO3, ff, grip
            self._aborts_left -= 1
            self._enter("abort", t)
            return self._p_hold, _ZERO3, 0.0, 0.0
        if self.phase == "transfer":
            s = _smooth((t - self._t_phase) / pr.transfer_duration_s)
            load_ant = W * s
            full = max(pr.full_load_fraction * W - pr.load_noise_N, 0.5 * W)
            if s >= 1.0 and self._load < full:
                # The ramp is over and the object has not come: lift and pull harder
                # (seed 000 IV-B: the pull along the handover direction drives the
                # giver's release), for as long as it takes.
                e = self._effort + pr.insist_rate_N_s * dt
                self._effort = e if e < pr.insist_max_N else pr.insist_max_N
            e = self._effort / self._k_t
            h, u = self._p_hold, self._u_front
            p_t = (h[0] - e * u[0], h[1] - e * u[1], h[2] + pr.raise_m * s - e * u[2])
            grip = max(self._grip(max(self._shear, load_ant)), pr.grasp_force_N)
            if self._load >= full and s >= 1.0:
                self._t_full = t if self._t_full is None else self._t_full
            else:
                self._t_full = None
            if self._t_full is None or t - self._t_full < pr.full_load_hold_s:
                return p_t, _ZERO3, pr.load_compensation * load_ant + self._effort, grip
            self._p_cmd = p_t
            start = pr.p_world_start
            self._enter("retract", t)
            self._start_move((start[0], start[1], p_t[2]), pr.retract_duration_s, t)
        if self.phase in ("retract", "done"):
            p_t, v_t, tau = self._moving(t)
            grip = self._grip(max(self._shear, W))
            if tau >= 1.0 and self.phase == "retract":
                self.phase = "done"
            return p_t, v_t, pr.load_compensation * W, grip
        raise AssertionError(f"unknown receiver phase {self.phase!r}")  # pragma: no cover

    def _plan_touches(self, obs: Observation) -> list[tuple[_Vec3, _Vec3, float]]:
        """The toucher's moves: ``(offset from, offset to, duration)`` from the grasp point.

        Touch ``i`` is a poke from the ``+`` side, a poke from the ``-`` side or
        a brush, by ``i mod 3``. A poke puts the open hand's pad
        ``touch_press_m`` past the object's surface along the closing axis.
        """
        pr = self.params
        w = obs.gripper_width_m
        g = self.obj.grip_width_m
        if not (math.isfinite(w) and w > g):
            w = pr.hand.max_aperture_m
        d = 0.5 * (w - g) + pr.touch_press_m
        c, u = self._u_close, self._u_up

        def at(side: float, up: float) -> _Vec3:
            return (
                side * c[0] + up * u[0],
                side * c[1] + up * u[1],
                side * c[2] + up * u[2],
            )

        plan: list[tuple[_Vec3, _Vec3, float]] = []
        for i in range(pr.touch_count):
            kind = i % 3
            if kind < 2:  # a poke from one side, then from the other
                on = at(d if kind == 0 else -d, 0.0)
                plan += [(_ZERO3, on, pr.touch_move_s), (on, on, pr.touch_dwell_s)]
            else:  # a brush: pressed on one side, sweeping up along the surface
                lo, hi = at(d, -_BRUSH_M), at(d, _BRUSH_M)
                plan += [(_ZERO3, lo, pr.touch_move_s), (lo, hi, pr.touch_dwell_s)]
                on = hi
            plan.append((on, _ZERO3, pr.touch_move_s))
        return plan

    def _touch_offset(self, t_rel: float) -> tuple[_Vec3, _Vec3, bool]:
        """Where the touch plan puts the hand ``t_rel`` into it: offset, velocity, done."""
        for a, b, T in self._touch_plan:
            if t_rel < T:
                x = t_rel / T
                s = _smooth(x)
                ds = 30.0 * x * x * (1.0 - x) ** 2 / T
                d = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
                p = (a[0] + d[0] * s, a[1] + d[1] * s, a[2] + d[2] * s)
                return p, (d[0] * ds, d[1] * ds, d[2] * ds), False
            t_rel -= T
        return _ZERO3, _ZERO3, True

    # -- giver ------------------------------------------------------------------

    def _giver(
        self, obs: Observation, t: float, dt: float, p_now: list[float]
    ) -> tuple[_Vec3, _Vec3, float, float]:
        pr = self.params
        W = self._weight
        load = self._load
        share = load / W
        ff_hold = pr.load_compensation * min(load, W)
        if self.phase == "wait":
            # Anticipatory grip: never below the grip for the known weight while holding.
            grip = self._grip(max(self._shear, W))
            if not self._started(t):
                return self._p_hold, _ZERO3, pr.load_compensation * W, grip
            self._enter("reach", t)
            self._start_move(self._guess, pr.reach_duration_s, t)
        if self.phase == "reach":
            self._follow_partner(obs)
            p_t, v_t, tau = self._moving(t)
            grip = self._grip(max(self._shear, W))
            if tau < 1.0:
                return p_t, v_t, pr.load_compensation * W, grip
            self._p_hold = self._goal
            self._p_present = self._goal
            self._enter("present", t)
            if self._mover is not None:
                self._mover_t0 = t  # the motion's clock starts (from still: no jump)
        if self.phase in ("present", "transfer"):
            near = self._partner_near(obs, p_now)
            pulled = self._pull >= pr.pull_release_N
            low = load <= pr.release_share * W + pr.load_noise_N
            back = load >= 0.95 * W + pr.load_noise_N and not pulled
            if self.phase == "transfer":
                self._share_min = min(self._share_min, share)
                # The load came back once the partner had taken some of it; or this
                # side has given its support away and still carries (about) all of it:
                # nobody took it.
                if self._share_min >= 0.9:
                    unloaded = t - self._t_phase >= pr.unload_s
                    back = unloaded and load >= 0.9 * W and not pulled
            if back and self.phase == "transfer":
                self._t_back = t if self._t_back is None else self._t_back
            else:
                self._t_back = None
            if near:
                self._t_near = t if self._t_near is None else self._t_near
            else:
                self._t_near = None
            seen_holding = self._t_near is not None and t - self._t_near >= pr.near_hold_s
            if self._mover_t0 is not None and self._mover_t_stop is None:
                # A mover stops once it *feels* the partner take hold while the
                # partner's hand is at the object: the transfer's entry without its
                # sight-only half, a share below 0.9 or a pull. Seeing the hand there
                # is not enough (it may not have closed yet); feeling alone is not
                # either: its own arm lags when its reach ends (a "pull" of 5 N for
                # 0.1 s), which stopped some movers before anybody came. Latched.
                if near and (share < 0.9 or pulled):
                    self._mover_t_stop = t
                else:
                    # Nor does it hand the object over on sight while it moves it: that
                    # entry is for a partner at a still object whose load is lost in
                    # the noise; a mover that gave its support away mid-motion would
                    # sag, re-lift, and feel its own bounce as a hold.
                    seen_holding = False
            if self.phase == "present" and near and (share < 0.9 or pulled or seen_holding):
                self._enter("transfer", t)
                self._ff_transfer = ff_hold
                self._ff_entry = ff_hold
                self._share_min = share
            elif self.phase == "transfer" and (
                not near or (self._t_back is not None and t - self._t_back >= pr.abort_hold_s)
            ):
                self._enter("present", t)  # the partner let go or left (abort): keep holding
                self._t_near = math.inf  # a partner still there must take load again
            # The arm gives way to a lift, presenting or passing: its vertical spring
            # is one-sided, engaging only if the hand sinks below a catch height (the
            # highest height reached so far, lowered by up to lower_m as the share is
            # given away), and an upward motion is not damped; a fall is still caught.
            # In the transfer the upward feed-forward follows the felt load down and
            # never back up, and sideways the hold relaxes toward the hand (time
            # constant 2 yield_s) so the two arms do not squeeze the object...
            # A mover runs all of this about its moving presented pose: positions
            # relative to the offset m, the offset added back to the target. While it
            # moves, before it feels the partner, its vertical spring is two-sided
            # (it lowers the object as well as raising it; a catch height that rose
            # with every downward step of its own would ratchet the object up).
            mover = self._mover_t0 is not None
            if mover:
                m, dm = self._mover_offset(t)
                p_rel = [p_now[0] - m[0], p_now[1] - m[1], p_now[2] - m[2]]
            else:
                m, dm = _ZERO3, _ZERO3
                p_rel = p_now
            two_sided = mover and self._mover_t_stop is None
            z = p_rel[2]
            h0, h1, h2 = self._p_hold
            if z > h2 and not two_sided:
                h2 = z
            ff = ff_hold
            s_lost = 0.0
            if self.phase == "transfer":
                a = min(max(0.5 * dt / pr.yield_s, 0.0), 1.0)
                h0 += a * (p_rel[0] - h0)
                h1 += a * (p_rel[1] - h1)
                # ... and the catch height follows the hand down, slowly (4 yield_s),
                # so the giver never props the object above where the partner holds it.
                h2 += 0.25 * a * (z - h2)
                # ... but not further than _FOLLOW_DOWN_M below where it presented: a
                # giver whose load nobody takes does not follow its own hand down.
                floor = self._p_present[2] - _FOLLOW_DOWN_M
                if h2 < floor:
                    h2 = floor
                # It hands the load over: its support falls to nothing over unload_s
                # whatever the partner does, so a partner that only holds still gets it.
                left = 1.0 - (t - self._t_phase) / pr.unload_s
                unload = self._ff_entry * (left if left > 0.0 else 0.0)
                self._ff_transfer = min(self._ff_transfer, ff_hold, unload)
                ff = self._ff_transfer
                s_lost = min(max(1.0 - share, 0.0), 1.0)
            self._p_hold = (h0, h1, h2)
            z_catch = h2 - pr.lower_m * s_lost
            if z >= z_catch and not two_sided:
                p_t = (h0, h1, z)
                v_t = (0.0, 0.0, float(obs.twist_world_ee[2]) - dm[2])
            else:
                p_t = (h0, h1, z_catch)
                v_t = _ZERO3
            if mover:  # back to the world: the moving presented pose
                p_t = (p_t[0] + m[0], p_t[1] + m[1], p_t[2] + m[2])
                v_t = (v_t[0] + dm[0], v_t[1] + dm[1], v_t[2] + dm[2])
            if self.phase == "present":
                grip = self._grip(max(self._shear, W))
            else:
                grip = self._grip(self._shear)
            if self.phase == "transfer" and (low or pulled):
                self._t_safe = t if self._t_safe is None else self._t_safe
            else:
                self._t_safe = None
            if self._t_safe is None or t - self._t_safe < pr.safety_grip_s:
                return p_t, v_t, ff, grip
            # Held where it is (a mover: relative to its offset, which may still be
            # slowing down).
            self._p_hold = (p_t[0] - m[0], p_t[1] - m[1], p_t[2] - m[2]) if mover else p_t
            self._enter("release", t)
        if self.phase == "release":
            w = obs.gripper_width_m
            opened = math.isfinite(w) and w >= self.obj.grip_width_m + 0.02
            if not opened and t - self._t_phase < 0.4:
                if self._mover_t0 is None:
                    return self._p_hold, _ZERO3, 0.0, 0.0
                m, dm = self._mover_offset(t)
                h = self._p_hold
                return (h[0] + m[0], h[1] + m[1], h[2] + m[2]), dm, 0.0, 0.0
            self._p_cmd = self._p_hold
            self._enter("retract", t)
            self._start_move(pr.p_world_start, pr.retract_duration_s, t)
        if self.phase in ("retract", "done"):
            p_t, v_t, tau = self._moving(t)
            if tau >= 1.0 and self.phase == "retract":
                self.phase = "done"
            if self._mover_t0 is not None:
                # A mover's offset (and turn) fades out along the retract's own
                # minimum-jerk progress: it ends at its start, facing the partner.
                x = 0.0 if tau <= 0.0 else (1.0 if tau >= 1.0 else tau)
                T = self._move_T
                m, dm = self._mover_offset(
                    t, fade=1.0 - _smooth(x), dfade=-30.0 * x * x * (1.0 - x) ** 2 / T
                )
                p_t = (p_t[0] + m[0], p_t[1] + m[1], p_t[2] + m[2])
                v_t = (v_t[0] + dm[0], v_t[1] + dm[1], v_t[2] + dm[2])
            return p_t, v_t, 0.0, 0.0
        raise AssertionError(f"unknown giver phase {self.phase!r}")  # pragma: no cover

    def _partner_near(self, obs: Observation, p_now: list[float]) -> bool:
        """Whether the partner's hand is seen at the object's other grasp point."""
        tp = obs.partner
        if tp is None:
            return False
        p = _floats(tp.p_world)
        if not (_finite(p) and _finite(_floats(tp.q_world))):
            return False
        # The giver holds the object: its other grasp point follows from its own hand
        # (a mover's turned with the hand from its usual orientation, as it feels it).
        d = self._to_other
        if self._mover_t0 is not None:
            q = _floats(obs.q_world_ee)
            n = math.sqrt(sum(v * v for v in q)) if len(q) == 4 and _finite(q) else 0.0
            if abs(n - 1.0) < 1e-3:  # else (a bad sample) as if it held it usually
                turn = quat_mul(np.array(q) / n, quat_conj(self._q_hand))
                d = _vec3(rotate(turn, np.array(d)))
        other = (p_now[0] + d[0], p_now[1] + d[1], p_now[2] + d[2])
        return _dist(p, other) <= self.params.partner_near_m

    def _follow_partner(self, obs: Observation) -> None:
        """Shift the presenting goal sideways toward the robot's hand as seen (<= 5 cm)."""
        pr = self.params
        tp = obs.partner
        if pr.partner_follow <= 0.0 or tp is None:
            return
        if not (_finite(_floats(tp.p_world)) and _finite(_floats(tp.q_world))):
            return
        base = self._follow_base_y
        dy = pr.partner_follow * (float(tp.p_world[1]) - base)
        g = self._goal
        self._goal = (g[0], base + min(max(dy, -0.05), 0.05), g[2])


def _smooth(x: float) -> float:
    """Minimum-jerk ramp 0 -> 1 over ``x`` in [0, 1]."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
