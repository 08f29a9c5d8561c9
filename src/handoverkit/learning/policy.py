"""Seed 001's handover policy as the 41-number vector ``xi`` that policy search tunes.

Seed 001 (sec. 2.4 and 3.2) represents a dual-arm handover by, per arm, the
goal of its Cartesian DMP (7 numbers: goal position and goal quaternion; the
shape weights stay those of the demonstration "to keep the shape of the
trajectory") and its stiffness profiles (12 numbers: the 3 centres and 3
offsets of the LWR profiles of ``K_p(t)`` and ``K_o(t)``), plus the
receiver's grasp time ``t_r``, the giver's release time ``t_g`` and the
speed factor ``s_f``: 2 x 19 + 3 = 41 numbers. The executable form,
:class:`HandoverPolicy`, and its controller live in
:mod:`handoverkit.controllers.dmp_policy` (re-exported here); this module is
the learning side: the vector layout, its bounds, the strategies, and the fit
to the demonstration.

**Layout of xi** (:data:`PARAM_NAMES`, fixed): the giver (seed 001's right arm)
then the receiver (its left arm), each::

    <arm>.goal.x  .y  .z                      goal position, m (world)
    <arm>.goal.qw .qx .qy .qz                 goal quaternion (w, x, y, z); normalised by decode
    <arm>.k_p.centre1..3, <arm>.k_p.offset1..3   K_p(t) LWR centres (t / tau) and offsets, N/m
    <arm>.k_o.centre1..3, <arm>.k_o.offset1..3   K_o(t) LWR centres (t / tau) and offsets, N m/rad

then ``t_r_s``, ``t_g_s`` (s of execution after "go"; they do not scale with
``s_f``) and ``s_f``. Indices: giver 0-18, receiver 19-37, ``t_r_s`` 38,
``t_g_s`` 39, ``s_f`` 40 (:data:`PARAM_INDEX`). The stiffness block is
:meth:`~handoverkit.motion.lwr.StiffnessProfiles.to_vector`'s layout. The LWR
input is the DMP's normalised time ``t / tau`` with ``tau = T_demo / s_f``,
so a faster policy compresses its stiffness profile with its motion.

**Bounds** (:func:`policy_bounds`, the ``xi_min``, ``xi_max`` of eq. 17; the
seed gives none), around a policy (the demonstration's):

- goal position: +-5 cm per axis. The goals are where the DMPs end, the
  hands' handover poses (seed 001 Fig. 1b); with ``A = I`` a shifted goal
  moves the path by up to the shift, most near its end, where the hands act
  (the transformation system's time constant is ``tau / sqrt(alpha_z
  beta_z) = 0.33`` s for ``tau = 7.939`` s). A 5 cm shift of either hand
  stays within half the open stroke of the hands (WSG 50: 0.11 m) and the
  object's grasp region, so the fingers can still close on the object;
  larger shifts mostly explore collisions.
- goal quaternion: +-0.1 per component (renormalised by :func:`decode`):
  up to about 11 degrees of turn of the hand at the handover.
- ``K_p`` offsets in [100, 2000] N/m, ``K_o`` in [10, 200] N m/rad: a tenth
  to twice Table 1's 1000 and 100 (log-centred on them). At 100 N/m the
  0.3 kg hammer sags 3 cm; above 2000 N/m (200 N m/rad) the explicit 1 kHz
  impedance loop with critical damping loses its margin on the simulated
  Panda, and the arm gets stiff enough to push the partner hand hard.
- LWR centres within each profile's domain (``[0, 1]`` of ``t / tau``).
- ``t_r``, ``t_g`` in ``[0, T_demo]``, ``T_demo`` the DMPs' duration at
  ``s_f = 1`` (7.939 s for the demonstration): within the execution.
- ``s_f`` in [1, 3]: never slower than the demonstration (eq. 18 rewards
  ``exp(1 - s_f)``); the seed's fastest learnt policy (S2) ends 3.2 times
  sooner than the demonstration, much of it from earlier hand timing.

**Strategies** (seed 001 sec. 3.2): S1 allows the release only
``Delta t_h = 0.5`` s (Table 1) after the grasp, ``t_g >= t_r + Delta t_h``,
applied to every sample (:func:`repair_s1`: it delays the release, the safe
direction, and moves the grasp earlier only where the release hits its
bound); S2 has no timing constraint (throw-like handovers).

**The initial policy** (:func:`policy_from_demonstration`, sec. 3.2 and
Table 1): each arm's DMP fitted with 10 basis functions to its recorded TCP
pose from "go" to the start of the script's retract (``t_g + retract_delay``
= 7.939 s: the reach, the hold and both hand actions; the DMP's goal is then
the handover pose, the grey circle of seed 001 Fig. 1b); the stiffness
profiles fitted to Table 1's constant ``K_p = 1000`` N/m and ``K_o = 100``
N m/rad; ``t_r``, ``t_g`` read from the recorded grip commands (6.834 s and
7.639 s); ``s_f = 1``.

Why the window stops before the retract (``t_end_s``; the whole script,
9.6 s, is recorded by :func:`demonstration_trial` and can be fitted with
``t_end_s=9.6``): ten basis functions spread over 9.6 s (one per ~1.07 s)
cannot follow the hold, the release and the 1.66 s retract that follows it;
fitted to the whole script the two hands' relative position is off by up to
41 mm in ``x`` and 13 mm in ``z`` while both hold the object (at ``t_g``),
and the replay pulls the hammer between the arms (internal force up to 8 N
against the demonstration's 3 N; eq. 18 cost 1.87, wrench term 7x the
demonstration's). Fitted to 7.939 s, the relative error during the exchange
is under 1.2 mm, and the replay costs 0.58 (the demonstration: 0.65, its
retract included), internal force at most 3.2 N. After its DMP ends each arm
holds its goal; the giver's open hand leaves the hammer.

The DMPs are fitted without amplitude scaling (eq. 6's ``A = I``,
:mod:`handoverkit.motion.dmp`): the hands keep their orientation and their
``y`` (giver; ``z``) over the demonstration, so ``A = diag(g - p_0)`` is
nearly zero there and a goal change of +-0.1 per quaternion component would
scale the orientation's forcing term into turns of more than 90 degrees; with
``A = I`` a changed goal shifts the path and keeps its shape, which is what
seed 001 tunes the goals for ("to keep the shape of the trajectory").
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from handoverkit.controllers.dmp_policy import (
    ArmPolicy,
    HandoverPolicy,
    default_policy,
    load_policy,
    save_policy,
)
from handoverkit.errors import ConfigError, InputError
from handoverkit.motion.dmp import N_BASIS, CartesianDMPParams, fit_cartesian_dmp
from handoverkit.motion.lwr import N_BASIS_SEED001, StiffnessProfiles, fit_stiffness_profiles
from handoverkit.spatial import UNIT_TOL

if TYPE_CHECKING:
    from handoverkit.trial import Trial

__all__ = [
    "ARMS",
    "DELTA_T_H_S",
    "N_PARAMS",
    "PARAM_INDEX",
    "PARAM_NAMES",
    "STRATEGIES",
    "ArmPolicy",
    "HandoverPolicy",
    "base_policy",
    "decode",
    "default_policy",
    "demonstration_trial",
    "encode",
    "grip_switch_time",
    "load_policy",
    "policy_bounds",
    "policy_from_demonstration",
    "repair_s1",
    "satisfies_s1",
    "save_policy",
    "strategy_constraint",
    "with_speed",
]

ARMS = ("giver", "receiver")
"""The arms in the order of ``xi``: the giver (right arm) first."""

DELTA_T_H_S = 0.5
"""S1's minimum gap between grasp and release, ``Delta t_h``, s (seed 001 Table 1)."""


def _arm_names(arm: str) -> list[str]:
    goal = [f"{arm}.goal.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
    stiff = [
        f"{arm}.{k}.{kind}{i}"
        for k in ("k_p", "k_o")
        for kind in ("centre", "offset")
        for i in range(1, N_BASIS_SEED001 + 1)
    ]
    return goal + stiff


PARAM_NAMES: tuple[str, ...] = (
    *_arm_names("giver"),
    *_arm_names("receiver"),
    "t_r_s",
    "t_g_s",
    "s_f",
)
"""The 41 entries of ``xi`` in order (see the module docstring)."""

N_PARAMS = len(PARAM_NAMES)
"""41: the length of ``xi`` (seed 001 sec. 3.2)."""

PARAM_INDEX: dict[str, int] = {name: i for i, name in enumerate(PARAM_NAMES)}
"""Name -> index into ``xi``."""

_ARM_LEN = 7 + 4 * N_BASIS_SEED001  # 19
_I_TR, _I_TG, _I_SF = PARAM_INDEX["t_r_s"], PARAM_INDEX["t_g_s"], PARAM_INDEX["s_f"]


# --------------------------------------------------------------------------- encode / decode


def _check_layout(policy: HandoverPolicy, owner: str) -> None:
    if not isinstance(policy, HandoverPolicy):
        raise ConfigError(f"{owner}: expected a HandoverPolicy, got {type(policy).__name__}")
    for arm in ARMS:
        s = getattr(policy, arm).stiffness
        if s.k_p.n_basis != N_BASIS_SEED001 or s.k_o.n_basis != N_BASIS_SEED001:
            raise ConfigError(
                f"{owner}: the 41-number layout of seed 001 needs {N_BASIS_SEED001} LWR lines "
                f"per profile; the {arm}'s profiles have {s.k_p.n_basis} and {s.k_o.n_basis}"
            )


def encode(policy: HandoverPolicy) -> np.ndarray:
    """The policy vector ``xi`` of ``policy``, shape ``(41,)`` in :data:`PARAM_NAMES` order.

    Raises:
        ConfigError: ``policy`` is not a :class:`HandoverPolicy` with 3 LWR lines per profile.
    """
    _check_layout(policy, "encode")
    parts: list[np.ndarray] = []
    for arm in ARMS:
        a: ArmPolicy = getattr(policy, arm)
        parts += [a.dmp.position.goal, a.dmp.orientation.goal, a.stiffness.to_vector()]
    parts.append(np.array([policy.t_r_s, policy.t_g_s, policy.s_f]))
    return np.concatenate(parts)


def _check_xi(xi: object, owner: str) -> np.ndarray:
    try:
        v = np.array(xi, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{owner}: expected {N_PARAMS} numbers, got {xi!r}") from None
    if v.shape != (N_PARAMS,):
        raise InputError(f"{owner}: expected shape ({N_PARAMS},) (PARAM_NAMES), got {v.shape}")
    if not np.all(np.isfinite(v)):
        bad = [PARAM_NAMES[i] for i in np.flatnonzero(~np.isfinite(v))]
        raise InputError(f"{owner}: expected finite values; not finite: {bad}")
    return v


def _with_goal(
    dmp: CartesianDMPParams, p_goal: np.ndarray, q_goal: np.ndarray
) -> CartesianDMPParams:
    return CartesianDMPParams(
        position=dataclasses.replace(dmp.position, goal=p_goal),
        orientation=dataclasses.replace(dmp.orientation, goal=q_goal),
    )


def decode(xi: object, template: HandoverPolicy) -> HandoverPolicy:
    """The policy that ``xi`` describes, with the DMP shapes and starts of ``template``.

    Each goal quaternion is normalised and put on the side of the double
    cover of the template's goal (``q`` and ``-q`` are one orientation; the
    DMP's log term would otherwise add a full turn). Everything ``xi`` does not
    hold (DMP weights, starts, ``tau``, gains; LWR widths, slopes, domains)
    comes from ``template``.

    Args:
        xi: shape ``(41,)``, :data:`PARAM_NAMES` order.
        template: the policy the vector perturbs (e.g. the demonstration's).

    Raises:
        InputError: wrong shape, non-finite values, or a goal quaternion of norm ~0.
        ConfigError: values a policy cannot have (a negative time, ``s_f <= 0``).
    """
    _check_layout(template, "decode")
    v = _check_xi(xi, "decode")
    arms: dict[str, ArmPolicy] = {}
    for k, arm in enumerate(ARMS):
        block = v[k * _ARM_LEN : (k + 1) * _ARM_LEN]
        base: ArmPolicy = getattr(template, arm)
        q = block[3:7]
        norm = float(np.sqrt(q @ q))
        if not norm > 1e-6:
            raise InputError(f"decode: the {arm}'s goal quaternion {q.tolist()} has norm ~0")
        q = q / norm
        if float(q @ base.dmp.orientation.goal) < 0.0:
            q = -q
        arms[arm] = ArmPolicy(
            dmp=_with_goal(base.dmp, block[:3].copy(), q),
            stiffness=base.stiffness.from_vector(block[7:]),
        )
    return HandoverPolicy(
        giver=arms["giver"],
        receiver=arms["receiver"],
        t_r_s=float(v[_I_TR]),
        t_g_s=float(v[_I_TG]),
        s_f=float(v[_I_SF]),
    )


def with_speed(policy: HandoverPolicy, s_f: float, *, scale_times: bool = True) -> HandoverPolicy:
    """``policy`` run at speed factor ``s_f``: seed 001's accelerated demonstration ("Base").

    Args:
        policy: the policy to speed up (its own ``s_f`` is replaced).
        s_f: the new speed factor, > 0.
        scale_times: also scale the hand times with the motion, ``t -> t * s_f_old
            / s_f`` (the hands act at the same point of the path); false keeps them.

    Raises:
        ConfigError: ``s_f`` not a finite number > 0.
    """
    if isinstance(s_f, bool) or not (
        isinstance(s_f, int | float) and math.isfinite(s_f) and s_f > 0
    ):
        raise ConfigError(f"with_speed: s_f expected a finite number > 0, got {s_f!r}")
    ratio = policy.s_f / float(s_f) if scale_times else 1.0
    return dataclasses.replace(
        policy, s_f=float(s_f), t_r_s=policy.t_r_s * ratio, t_g_s=policy.t_g_s * ratio
    )


def base_policy(demonstration: HandoverPolicy, s_f: float) -> HandoverPolicy:
    """Seed 001's "Base": the demonstration accelerated to ``s_f``, its hands triggered as there.

    Seed 001 sec. 4: "the original demonstrated trajectory is accelerated to
    the same speed as that of the policy obtained with strategy S1. As soon as
    the robot arm reaches the handover position, it triggers the grasping
    action of the receiver. Then, the giver releases the object after the
    receiver fully grasps it." The arms run ``s_f`` times faster, so the
    receiver's grasp comes at the same point of the path, ``t_r / s_f``; the
    hand takes as long to close as in the demonstration, so the giver releases
    the demonstration's gap ``t_g - t_r`` (0.805 s) after it, in seconds, not
    scaled (the seed's Table 2 has 0.805 s in the demonstration and 0.788 s in
    Base). :func:`with_speed` scales both times instead.

    Raises:
        ConfigError: ``s_f`` not a finite number > 0.
    """
    fast = with_speed(demonstration, s_f)
    gap = demonstration.t_g_s - demonstration.t_r_s
    return dataclasses.replace(fast, t_g_s=fast.t_r_s + gap)


# --------------------------------------------------------------------------- bounds, strategies


def policy_bounds(
    policy: HandoverPolicy,
    *,
    goal_position_m: float = 0.05,
    goal_quaternion: float = 0.1,
    k_p_N_per_m: tuple[float, float] = (100.0, 2000.0),
    k_o_Nm_per_rad: tuple[float, float] = (10.0, 200.0),
    s_f: tuple[float, float] = (1.0, 3.0),
) -> tuple[np.ndarray, np.ndarray]:
    """The default box ``(xi_min, xi_max)`` of eq. 17 around ``policy`` (module docstring).

    Args:
        policy: the centre of the goal boxes (the demonstration's policy); the
            profile domains and the execution length ``T_demo`` come from it.
        goal_position_m: half-width of each goal position's box, m.
        goal_quaternion: half-width of each goal quaternion component's box
            (clipped to [-1, 1]).
        k_p_N_per_m: range of the ``K_p`` offsets, N/m.
        k_o_Nm_per_rad: range of the ``K_o`` offsets, N m/rad.
        s_f: range of the speed factor.

    Returns:
        ``(lo, hi)``, each shape ``(41,)``, ``lo < hi`` everywhere.

    Raises:
        ConfigError: a half-width <= 0 or a range that is empty.
    """
    _check_layout(policy, "policy_bounds")
    for name, w in (("goal_position_m", goal_position_m), ("goal_quaternion", goal_quaternion)):
        if not (math.isfinite(w) and w > 0):
            raise ConfigError(f"policy_bounds.{name}: expected a finite number > 0, got {w!r}")
    for name, r in (("k_p_N_per_m", k_p_N_per_m), ("k_o_Nm_per_rad", k_o_Nm_per_rad), ("s_f", s_f)):
        if not (len(r) == 2 and math.isfinite(r[0]) and math.isfinite(r[1]) and 0 < r[0] < r[1]):
            raise ConfigError(f"policy_bounds.{name}: expected 0 < lo < hi, got {r!r}")
    xi = encode(policy)
    lo = np.empty(N_PARAMS)
    hi = np.empty(N_PARAMS)
    k = N_BASIS_SEED001
    t_max = 0.0
    for j, arm in enumerate(ARMS):
        a: ArmPolicy = getattr(policy, arm)
        o = j * _ARM_LEN
        lo[o : o + 3] = xi[o : o + 3] - goal_position_m
        hi[o : o + 3] = xi[o : o + 3] + goal_position_m
        lo[o + 3 : o + 7] = np.maximum(xi[o + 3 : o + 7] - goal_quaternion, -1.0)
        hi[o + 3 : o + 7] = np.minimum(xi[o + 3 : o + 7] + goal_quaternion, 1.0)
        for m, (model, (b_lo, b_hi)) in enumerate(
            ((a.stiffness.k_p, k_p_N_per_m), (a.stiffness.k_o, k_o_Nm_per_rad))
        ):
            c = o + 7 + 2 * k * m
            lo[c : c + k], hi[c : c + k] = model.domain
            lo[c + k : c + 2 * k], hi[c + k : c + 2 * k] = b_lo, b_hi
        t_max = max(t_max, a.dmp.tau_s)
    lo[[_I_TR, _I_TG]], hi[[_I_TR, _I_TG]] = 0.0, t_max
    lo[_I_SF], hi[_I_SF] = s_f
    return lo, hi


def _times(x: HandoverPolicy | object) -> tuple[float, float]:
    if isinstance(x, HandoverPolicy):
        return x.t_r_s, x.t_g_s
    v = _check_xi(x, "satisfies_s1")
    return float(v[_I_TR]), float(v[_I_TG])


def satisfies_s1(x: HandoverPolicy | object, delta_t_h_s: float = DELTA_T_H_S) -> bool:
    """Whether a policy or a vector ``xi`` (41,) meets S1: ``t_g >= t_r + Delta t_h``."""
    t_r, t_g = _times(x)
    return t_g >= t_r + delta_t_h_s - 1e-12


def repair_s1(
    xi: object,
    *,
    delta_t_h_s: float = DELTA_T_H_S,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """A copy of ``xi`` that meets S1, ``t_g >= t_r + Delta t_h`` (seed 001 sec. 3.2).

    The release is delayed to ``t_r + Delta t_h`` (the safe direction: the
    receiver holds longer before the giver lets go). Where that passes the
    upper bound of ``t_g``, ``t_g`` stays at the bound and the grasp moves
    earlier, to ``t_g - Delta t_h`` (not below its own lower bound). A vector
    that already meets S1 is returned unchanged (copied).

    Args:
        xi: shape ``(41,)``.
        delta_t_h_s: ``Delta t_h``, s, >= 0 (Table 1: 0.5).
        bounds: ``(lo, hi)`` of :func:`policy_bounds`, or ``None`` for no box.

    Raises:
        InputError: ``xi`` malformed.
        ConfigError: ``delta_t_h_s < 0``, or a box whose time ranges cannot hold the gap.
    """
    if not (math.isfinite(delta_t_h_s) and delta_t_h_s >= 0):
        raise ConfigError(f"repair_s1: delta_t_h_s expected >= 0, got {delta_t_h_s!r}")
    v = _check_xi(xi, "repair_s1").copy()
    t_r, t_g = float(v[_I_TR]), float(v[_I_TG])
    if t_g >= t_r + delta_t_h_s:
        return v
    t_g = t_r + delta_t_h_s
    if bounds is not None:
        lo, hi = (np.asarray(b, dtype=float) for b in bounds)
        if hi[_I_TG] - lo[_I_TR] < delta_t_h_s:
            raise ConfigError(
                f"repair_s1: the box allows t_g - t_r <= {hi[_I_TG] - lo[_I_TR]!r} s, "
                f"less than delta_t_h_s = {delta_t_h_s!r}"
            )
        if t_g > hi[_I_TG]:
            t_g = float(hi[_I_TG])
            t_r = max(t_g - delta_t_h_s, float(lo[_I_TR]))
    v[_I_TR], v[_I_TG] = t_r, t_g
    return v


STRATEGIES: dict[str, str] = {
    "S1": "release only after the grasp: t_g >= t_r + 0.5 s (seed 001 sec. 3.2)",
    "S2": "no constraint on t_r, t_g: throw-like handovers allowed (seed 001 sec. 3.2)",
}
"""The timing strategies of seed 001, by name."""


def strategy_constraint(
    strategy: str,
    *,
    delta_t_h_s: float = DELTA_T_H_S,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> Callable[[np.ndarray], np.ndarray]:
    """The map a sampler applies to each clipped sample ``xi`` (41,) under ``strategy``.

    ``"S1"``: :func:`repair_s1`; ``"S2"``: a copy, unchanged.

    Raises:
        ConfigError: an unknown strategy (the message lists :data:`STRATEGIES`).
    """
    if strategy == "S1":
        return lambda xi: repair_s1(xi, delta_t_h_s=delta_t_h_s, bounds=bounds)
    if strategy == "S2":
        return lambda xi: _check_xi(xi, "S2").copy()
    raise ConfigError(f"strategy: unknown {strategy!r}; valid strategies are {sorted(STRATEGIES)}")


# --------------------------------------------------------------------------- the demonstration


DEMO_TIMEOUT_S = 12.0
"""Trial length of :func:`demonstration_trial`, s: past the script's end (go + 9.6 s)."""

DEMO_HOLD_AFTER_S = 3.0
"""``hold_after_s`` of :func:`demonstration_trial`, s: the trial would otherwise end
(complete) 0.8 s after the release, before the arms have retracted."""


def demonstration_trial(seed: int = 0, object: str = "hammer") -> Trial:
    """Run seed 001's demonstration (``r2r-demo``) long enough to record its whole script.

    A default r2r trial ends as complete ``hold_after_s = 0.8`` s after the
    receiver holds the object alone, about 1.2 s before the script's end (go
    + 9.6 s). Here ``ScenarioConfig(scenario="r2r", controller="r2r-demo",
    timeout_s=12, hold_after_s=3)``: it ends at about go + 10.6 s, complete.

    Args:
        seed: the trial's seed.
        object: the object's name (seed 001 hands over a hammer).

    Returns:
        The recorded :class:`~handoverkit.trial.Trial`.
    """
    from handoverkit.runner import build_world
    from handoverkit.scenario import ScenarioConfig

    config = ScenarioConfig(
        scenario="r2r",
        controller="r2r-demo",
        object=object,
        seed=seed,
        timeout_s=DEMO_TIMEOUT_S,
        hold_after_s=DEMO_HOLD_AFTER_S,
    )
    return build_world(config).run().trial


def _script_from_meta(meta: Mapping[str, Any]) -> Any:
    """The trial's ``r2r-demo`` script (its ``controller_params`` applied), or the default."""
    from handoverkit.config import replace_from_dict
    from handoverkit.controllers.r2r_demo import R2RDemoParams

    params: dict[str, Any] = {}
    raw = meta.get("config")
    if isinstance(raw, str) and meta.get("controller") == "r2r-demo":
        try:
            params = dict(json.loads(raw).get("controller_params") or {})
        except (ValueError, AttributeError, TypeError):
            params = {}
    return replace_from_dict(R2RDemoParams(), params, where="controller_params")


def grip_switch_time(trial: Trial, role: str, t_go: float, closes: bool) -> float:
    """First time after "go" that ``role``'s grip command closes (> 0) or opens (== 0), s.

    Seed 001's ``t_r`` (``closes``, the receiver) and ``t_g`` (the giver): when
    a hand is told to act, as its policy says, not when the contact follows.

    Raises:
        InputError: the trial has no grip command of ``role``, or it never switches.
    """
    topic = f"/{role}/grip/force_cmd"
    if topic not in trial:
        raise InputError(f"grip_switch_time: the trial has no {topic!r}")
    t, f = trial.scalar(topic)
    after = t >= t_go - 1e-9
    hit = after & ((f > 0.0) if closes else (f <= 0.0))
    if not np.any(hit):
        what = "closes" if closes else "opens"
        raise InputError(f"grip_switch_time: the {role}'s hand never {what} after 'go'")
    return float(t[np.argmax(hit)] - t_go)


def policy_from_demonstration(
    trial: Trial,
    *,
    t_end_s: float | None = None,
    n_basis: int = N_BASIS,
    k_p: float | None = None,
    k_o: float | None = None,
) -> HandoverPolicy:
    """Seed 001's initial policy from a recorded demonstration (sec. 3.2, Table 1).

    Per arm, a Cartesian DMP (eq. 5-11, ``n_basis`` = 10, ``A = I``: see the
    module docstring) is fitted to ``/<role>/ee/pose`` from "go"
    (``meta["t_go_s"]``) to ``t_end_s`` after it (its ``tau``), and the stiffness profiles
    (3 LWR lines each over ``t / tau`` in ``[0, 1]``) to the demonstration's
    constant stiffness. ``t_r``, ``t_g``: when the receiver's grip command
    first closes and the giver's first opens after "go", rounded to 1 us.

    Args:
        trial: a demonstration that records the whole script
            (:func:`demonstration_trial`).
        t_end_s: end of the fitted window, s after "go" (default the start
            of the ``r2r-demo`` script's retract, ``t_g_s + retract_delay_s``,
            7.939 s; the script's end ``t_total_s`` is 9.6 s).
        n_basis: DMP basis functions per dimension (seed 001: 10).
        k_p, k_o: the demonstration's stiffness, N/m and N m/rad (default the
            script's, Table 1: 1000 and 100).

    Raises:
        InputError: topics missing, the trial ending before ``t_end_s``, or
            hands that never act.
    """
    meta = trial.meta
    if "t_go_s" not in meta:
        raise InputError("policy_from_demonstration: the trial's meta has no 't_go_s'")
    t_go = float(meta["t_go_s"])
    script = _script_from_meta(meta)
    t_retract = script.t_g_s + script.retract_delay_s
    t_end = float(t_retract if t_end_s is None else t_end_s)
    k_p = float(script.k_p if k_p is None else k_p)
    k_o = float(script.k_o if k_o is None else k_o)
    dmps: dict[str, CartesianDMPParams] = {}
    for role in ARMS:
        topic = f"/{role}/ee/pose"
        if topic not in trial:
            raise InputError(f"policy_from_demonstration: the trial has no {topic!r}")
        s = trial.series(topic)
        t = np.asarray(s.t, dtype=float)
        poses = np.asarray(s.values, dtype=float)
        if t.size == 0 or t[-1] < t_go + t_end - 1e-6:
            last = t[-1] if t.size else float("nan")
            raise InputError(
                f"policy_from_demonstration: {topic} ends at {last:.3f} s, before the end of "
                f"the demonstration (go {t_go:.3f} s + {t_end:.3f} s); record it with "
                f"demonstration_trial() (timeout_s={DEMO_TIMEOUT_S}, "
                f"hold_after_s={DEMO_HOLD_AFTER_S})"
            )
        window = (t >= t_go - 1e-9) & (t <= t_go + t_end + 1e-9)
        q = poses[window, 3:]
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        if np.any(np.abs(norm - 1.0) > 100 * UNIT_TOL):
            raise InputError(f"policy_from_demonstration: {topic} holds non-unit quaternions")
        x = np.hstack([poses[window, :3], q / norm])
        dmps[role] = fit_cartesian_dmp(
            t[window] - t[window][0], x, n_basis=n_basis, amplitude_scaling=False
        )
    x_lwr = np.linspace(0.0, 1.0, 101)
    stiffness: StiffnessProfiles = fit_stiffness_profiles(
        x_lwr, np.full_like(x_lwr, k_p), np.full_like(x_lwr, k_o), N_BASIS_SEED001
    )
    t_r = round(grip_switch_time(trial, "receiver", t_go, closes=True), 6)
    t_g = round(grip_switch_time(trial, "giver", t_go, closes=False), 6)
    return HandoverPolicy(
        giver=ArmPolicy(dmps["giver"], stiffness),
        receiver=ArmPolicy(dmps["receiver"], stiffness),
        t_r_s=t_r,
        t_g_s=t_g,
        s_f=1.0,
    )
