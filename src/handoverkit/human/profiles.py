"""Per-trial simulated humans drawn from a seeded generator, by named profile.

A **profile** is a sampler ``(rng, role) -> HumanParams``: every random draw
goes through the trial's :class:`numpy.random.Generator`, so one seed gives one
partner and different seeds give different partners. :data:`HUMAN_PROFILES`
maps names to :class:`HumanProfile` entries; :func:`sample_human` draws from
one. Later profiles (``hesitant``, ``abort``, ``fast-pull``...) register
themselves with :func:`register_profile`, typically by drawing the nominal
person and replacing a few fields::

    def _fast_pull(rng, role):
        p = sample_nominal(rng, role)
        return dataclasses.replace(p, transfer_duration_s=0.15, retract_duration_s=0.4)

    register_profile("fast-pull", _fast_pull, description="yanks the object away")

Scene geometry (:mod:`handoverkit.scenario`): the robot base at the world
origin (on a 0.6 m pedestal) facing ``+x``; the person stands 1.0-1.3 m away
along ``+x`` facing ``-x``; its hand approaches along ``-x`` and closes along
world ``y``; heights are above the floor (world ``z = 0``).

Nominal ranges (uniform draws; sources in brackets):

================================  ======================  ==============================
parameter                         range                   source
================================  ======================  ==============================
stand distance (x)                1.0-1.3 m               issue 3
hand start                        0.15-0.25 m in front    relaxed hand at the hip
                                  of the body, z 0.8-0.9
handover location x               0.45-0.55 x stand       half the interpersonal
                                                          distance (Hansen et al. 2017)
handover height                   0.9-1.1 m               issue 3
reach duration                    0.6-1.2 s               issue 3, seed 000 II-B
reaction delay                    0.1-0.3 s               issue 3 (visual reaction)
arm stiffness                     200-600 N/m             issue 3
rotational stiffness              K_t x 0.025-0.033 m^2,  issue 3 (5-20 N m/rad)
                                  clipped to 5-20
grip gain k / offset g0           1.5-3 / 1-3 N           seed 000 Fig. 6, Chan 2012
transfer (receiver)               0.3-0.5 s               seed 000 II-A (300-500 ms)
raise (receiver) / lower (giver)  1-4 cm / 1-3 cm         seed 000 Fig. 7
post-unloading safety grip        0.1-0.2 s               Chan et al. 2012
full-load hold (receiver)         0.1-0.2 s               issue 3
retract duration                  0.6-1.0 s               like the reach
insisting (receiver): rate, most  5-15 N/s, 5-15 N        assumed: seed 000 IV-B (the
                                                          pull along the handover
                                                          direction G-causes the
                                                          giver's grip); no study
                                                          gives its size
unloading (giver)                 0.3-0.5 s               seed 000 II-A (300-500 ms)
================================  ======================  ==============================

Other profiles draw the nominal person, then replace a few fields (drawn after
the nominal draws, so a seed's person differs from its nominal twin only
there). As giver they behave nominally: both change the receiver only.

================================  ======================  ==============================
profile: parameter                range                   source
================================  ======================  ==============================
``abort``: aborts                 1                       seed 004 Fig. 9, eq. 18
``abort``: its arm holds up       0.55-0.8 of the weight  seed 004 eq. 17 (nu_s = 0.5)
``abort``: shares for             1.0-2.0 s               seed 004 Fig. 9 (about 2.5 s)
``abort``: withdraws              3-6 cm                  "a few cm" (issue 10)
``abort``: waits                  1.0-2.0 s               seed 004 Fig. 9 (about 2 s)
``toucher``: touches              3-5                     seed 004 Fig. 9 (t = 3-14 s)
``toucher``: each touch dwells    0.3-0.6 s               issue 10 ("a few seconds")
``toucher``: move on / off        0.25-0.4 s              a quick poke
``toucher``: presses past surface 0.5-1.5 cm              2-9 N at 200-600 N/m
================================  ======================  ==============================

The ``mover`` changes the giver only (a receiver drawn from it is the nominal
person: its mover fields are drawn, and ignored). Seed 004 II-B and Fig. 6-7:
while the robot servoes onto the object, "the human operator randomly moves
the object to generate both translational and rotational disturbances"; the
paper gives no numbers (Fig. 6-7's velocity axes are not in its text), so
these are assumptions for a person presenting an object, not measurements:

================================  ======================  ==============================
profile: parameter                range                   source
================================  ======================  ==============================
``mover``: moves, per hand axis   at most 3-6 cm          assumed: a few cm, inside the
                                                          giver's 6 cm "partner near"
``mover``: speed (norm)           at most 0.05-0.10 m/s   assumed: unhurried, a tenth of
                                                          a reach's peak speed
``mover``: turns, per hand axis   at most 5-15 deg        assumed: an easy wrist turn
``mover``: angular speed (norm)   at most 0.2-0.4 rad/s   assumed, like the speed
``mover``: ramps in / out         0.5 s / 0.3 s           assumed: it eases into the
                                                          motion; it stops within a
                                                          reaction time of feeling the
                                                          partner take hold
``mover``: frequencies            0.1-0.5 Hz, 3 per axis  slow: seed 004 eq. 9 assumes
                                                          a piecewise-constant velocity
================================  ======================  ==============================

Robustness partners, outside the nominal ranges on purpose (issue 8 asks
that the robot as giver never drops the object and as receiver never ends in
a tug of war against them; each draws the nominal person, then):

================================  ==============================================
profile                           what changes
================================  ==============================================
``late``                          reaction 0.6-1.2 s, reach 1.4-2.0 s, ramp and
                                  unloading 0.8-1.2 s, insists at 2-4 N/s
``hasty``                         reaction 0.05-0.1 s, reach 0.35-0.5 s, ramp
                                  0.1-0.2 s, holds 0.02-0.05 s then retracts in
                                  0.3-0.4 s, unloads in 0.1-0.2 s, insists at
                                  30-50 N/s up to 15-25 N
``firm``                          grip offset 6-10 N, slope 4-6, closing grip
                                  8-12 N, safety factor 2.5-3
================================  ==============================================

The shorter sharing and waiting than in seed 004 keep a whole ``abort`` trial
(share, abort, wait, grasp again, take) inside the scenario's 10 s timeout.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.human.behaviour import HumanParams
from handoverkit.human.hand import HumanHandParams
from handoverkit.party import Role

__all__ = [
    "HUMAN_PROFILES",
    "HumanProfile",
    "HumanSampler",
    "register_profile",
    "sample_abort",
    "sample_firm",
    "sample_hasty",
    "sample_human",
    "sample_late",
    "sample_mover",
    "sample_nominal",
    "sample_toucher",
]

HumanSampler = Callable[[np.random.Generator, Role], HumanParams]
"""Draws one person's parameters for a role from the trial's generator."""


@dataclasses.dataclass(frozen=True)
class HumanProfile:
    """A named way of drawing simulated humans."""

    name: str
    sampler: HumanSampler
    description: str


HUMAN_PROFILES: dict[str, HumanProfile] = {}
"""Registered profiles by name (``handoverkit list`` shows them)."""


def register_profile(
    name: str, sampler: HumanSampler, *, description: str, replace: bool = False
) -> HumanProfile:
    """Add a profile to :data:`HUMAN_PROFILES`.

    Args:
        name: the name configs select it by (``--human-profile NAME``).
        sampler: ``(rng, role) -> HumanParams``; all randomness from ``rng``.
        description: one line for listings.
        replace: allow replacing an existing profile of that name.

    Raises:
        ConfigError: empty name, a name already taken (without ``replace``),
            or a sampler that is not callable.
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(f"register_profile: expected a non-empty name, got {name!r}")
    if not callable(sampler):
        raise ConfigError(f"register_profile({name!r}): sampler must be callable, got {sampler!r}")
    if name in HUMAN_PROFILES and not replace:
        raise ConfigError(
            f"register_profile: a profile named {name!r} exists; pass replace=True to replace it"
        )
    profile = HumanProfile(name=name, sampler=sampler, description=description)
    HUMAN_PROFILES[name] = profile
    return profile


def sample_human(profile: str, rng: np.random.Generator, role: Role | str) -> HumanParams:
    """Draw the parameters of one simulated human.

    Args:
        profile: a name in :data:`HUMAN_PROFILES` (e.g. ``"nominal"``).
        rng: the trial's generator (``np.random.default_rng(seed)``).
        role: the human's role, ``Role`` or ``"giver"`` / ``"receiver"``.

    Raises:
        ConfigError: unknown profile (the message lists the valid ones), bad
            role, or a generator that is not a ``numpy.random.Generator``.
    """
    try:
        entry = HUMAN_PROFILES[profile]
    except (KeyError, TypeError):
        raise ConfigError(
            f"human profile: unknown {profile!r}; valid profiles are {sorted(HUMAN_PROFILES)}"
        ) from None
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(
            f"sample_human.rng: expected a numpy.random.Generator "
            f"(np.random.default_rng(seed)), got {type(rng).__name__}"
        )
    params = entry.sampler(rng, Role.parse(role))
    if not isinstance(params, HumanParams):
        raise ConfigError(
            f"human profile {profile!r}: sampler returned {type(params).__name__}, "
            "expected HumanParams"
        )
    return params


def sample_nominal(rng: np.random.Generator, role: Role) -> HumanParams:
    """The ``nominal`` person: every parameter uniform in the module table's range.

    The draws happen in a fixed order independent of ``role``, so the same
    seed gives the same person as giver and as receiver; the role only
    selects which of the drawn parameters matter.
    """
    u = rng.uniform
    stand = u(1.0, 1.3)
    start = (stand - u(0.15, 0.25), u(-0.05, 0.05), u(0.80, 0.90))
    handover = (stand * u(0.45, 0.55), u(-0.05, 0.05), u(0.90, 1.10))
    k_t = u(200.0, 600.0)
    k_r = float(np.clip(k_t * u(0.025, 0.033), 5.0, 20.0))
    hand = HumanHandParams(
        stiffness_N_per_m=k_t,
        rot_stiffness_Nm_per_rad=k_r,
        damping_ratio=u(0.8, 1.0),
        closing_speed_mps=u(0.2, 0.4),
    )
    return HumanParams(
        hand=hand,
        p_world_start=start,
        p_world_handover=handover,
        stand_distance_m=stand,
        reaction_delay_s=u(0.1, 0.3),
        reach_duration_s=u(0.6, 1.2),
        grip_offset_N=u(1.0, 3.0),
        grip_gain=u(1.5, 3.0),
        transfer_duration_s=u(0.3, 0.5),
        raise_m=u(0.01, 0.04),
        lower_m=u(0.01, 0.03),
        safety_grip_s=u(0.1, 0.2),
        full_load_hold_s=u(0.1, 0.2),
        retract_duration_s=u(0.6, 1.0),
        # Drawn last, so the draws above (and every person drawn before these
        # existed) keep their values.
        insist_rate_N_s=u(5.0, 15.0),
        insist_max_N=u(5.0, 15.0),
        unload_s=u(0.3, 0.5),
    )


register_profile(
    "nominal",
    sample_nominal,
    description="a cooperative adult: every parameter uniform in its literature range",
)


def sample_abort(rng: np.random.Generator, role: Role) -> HumanParams:
    """The ``abort`` person (seed 004 Fig. 9): shares the load, lets go, then takes it.

    As receiver it grasps, takes 0.55-0.8 of the weight for 1-2 s, opens and
    moves its hand back 3-6 cm, waits 1-2 s, grasps again and this time takes
    the load and pulls the object away. The nominal person otherwise.
    """
    p = sample_nominal(rng, role)
    u = rng.uniform
    return dataclasses.replace(
        p,
        abort_count=1,
        abort_share=u(0.55, 0.8),
        abort_after_s=u(1.0, 2.0),
        abort_withdraw_m=u(0.03, 0.06),
        abort_wait_s=u(1.0, 2.0),
    )


def sample_toucher(rng: np.random.Generator, role: Role) -> HumanParams:
    """The ``toucher`` person (seed 004 Fig. 9, t = 3-14 s): touches before it grasps.

    As receiver, once its hand is at the object it pokes it from one side,
    the other, and brushes it (3-5 touches of 0.3-0.6 s on the object, 2.4-7 s in all), then
    grasps and takes it as the nominal person does.
    """
    p = sample_nominal(rng, role)
    u = rng.uniform
    return dataclasses.replace(
        p,
        touch_count=int(rng.integers(3, 6)),
        touch_dwell_s=u(0.3, 0.6),
        touch_move_s=u(0.25, 0.4),
        touch_press_m=u(0.005, 0.015),
    )


def sample_late(rng: np.random.Generator, role: Role) -> HumanParams:
    """The ``late`` person: reacts late and does everything slowly.

    Outside the nominal ranges on purpose (a robustness partner, issue 8):
    reaction 0.6-1.2 s, reach 1.4-2.0 s, a receiver's load-taking ramp
    0.8-1.2 s, a giver's unloading 0.8-1.2 s, retract 1.2-1.6 s, and it
    insists slowly (2-4 N/s).
    """
    p = sample_nominal(rng, role)
    u = rng.uniform
    return dataclasses.replace(
        p,
        reaction_delay_s=u(0.6, 1.2),
        reach_duration_s=u(1.4, 2.0),
        transfer_duration_s=u(0.8, 1.2),
        unload_s=u(0.8, 1.2),
        retract_duration_s=u(1.2, 1.6),
        insist_rate_N_s=u(2.0, 4.0),
    )


def sample_hasty(rng: np.random.Generator, role: Role) -> HumanParams:
    """The ``hasty`` person: grabs and yanks.

    Reaction 0.05-0.1 s, reach 0.35-0.5 s, a receiver's ramp 0.1-0.2 s, a
    hold of the full load for only 0.02-0.05 s before it retracts in
    0.3-0.4 s, a giver's unloading 0.1-0.2 s, insisting at 30-50 N/s up to
    15-25 N. Everything faster than the nominal ranges.
    """
    p = sample_nominal(rng, role)
    u = rng.uniform
    return dataclasses.replace(
        p,
        reaction_delay_s=u(0.05, 0.1),
        reach_duration_s=u(0.35, 0.5),
        transfer_duration_s=u(0.1, 0.2),
        full_load_hold_s=u(0.02, 0.05),
        retract_duration_s=u(0.3, 0.4),
        unload_s=u(0.1, 0.2),
        insist_rate_N_s=u(30.0, 50.0),
        insist_max_N=u(15.0, 25.0),
    )


def sample_firm(rng: np.random.Generator, role: Role) -> HumanParams:
    """The ``firm`` person: grips hard.

    Grip at zero load 6-10 N (nominal 1-3), slope 4-6 (nominal 1.5-3), a
    receiver's closing grip 8-12 N (nominal 3), a safety factor 2.5-3 over
    slipping (nominal 1.5): a giver that holds on to the end, a receiver
    that squeezes.
    """
    p = sample_nominal(rng, role)
    u = rng.uniform
    return dataclasses.replace(
        p,
        grip_offset_N=u(6.0, 10.0),
        grip_gain=u(4.0, 6.0),
        grasp_force_N=u(8.0, 12.0),
        grip_margin=u(2.5, 3.0),
    )


def sample_mover(rng: np.random.Generator, role: Role) -> HumanParams:
    """The ``mover`` person (seed 004 II-B, Fig. 6-7): moves the object while presenting it.

    As giver, from the end of its reach it moves the presented object
    randomly (:class:`~handoverkit.human.behaviour.MoverSignal`): at most
    3-6 cm along each of its hand's axes at a speed of at most 0.05-0.10 m/s,
    turning it about the grasp point by at most 5-15 deg about each axis at
    at most 0.2-0.4 rad/s, easing in over 0.5 s; once it feels the partner
    take hold (its share of the load below 0.9, or a pull) it slows to a halt
    over 0.3 s and holds still, and it does not hand the object over on sight
    alone while it moves it. The motion's own generator is seeded by a number
    drawn here, after every other draw. As receiver it is the nominal person
    (the fields are drawn the same way for both roles, as every profile's
    are, and a receiver ignores them).
    """
    p = sample_nominal(rng, role)
    u = rng.uniform
    return dataclasses.replace(
        p,
        mover_amplitude_m=u(0.03, 0.06),
        mover_speed_mps=u(0.05, 0.10),
        mover_rot_amplitude_rad=math.radians(u(5.0, 15.0)),
        mover_ang_speed_rad_s=u(0.2, 0.4),
        mover_ramp_in_s=0.5,
        mover_ramp_out_s=0.3,
        mover_seed=int(rng.integers(0, 2**63 - 1)),
    )


register_profile(
    "late",
    sample_late,
    description="reacts late and takes its time: slower than every nominal range (robustness)",
)

register_profile(
    "hasty",
    sample_hasty,
    description="grabs and yanks: faster than every nominal range (robustness)",
)

register_profile(
    "firm",
    sample_firm,
    description="grips three to five times harder than the nominal person (robustness)",
)

register_profile(
    "abort",
    sample_abort,
    description="a receiver that shares the load, lets go and backs off, then takes it "
    "(seed 004 Fig. 9)",
)

register_profile(
    "toucher",
    sample_toucher,
    description="a receiver that pokes and brushes the object before it grasps (seed 004 Fig. 9)",
)

register_profile(
    "mover",
    sample_mover,
    description="a giver that moves the object randomly while presenting it and holds "
    "still once the partner takes hold (seed 004 II-B, Fig. 6)",
)
