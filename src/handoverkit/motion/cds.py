"""The coupled dynamical systems of the fluid handover controller (seed 000 sec. V-A, eq. 8-10).

Seed 000 drives a handover with a *master* signal, the giver's load share
``alpha_g``, and *slave* dynamical systems (Shukla and Billard's CDS) that
follow attractors moved by it. Every pose is relative to its party's handover
pose (seed 000 IV-A, Fig. 3): positions ``p = p_world - p_ho`` in world axes,
orientations ``q_rel = q_ho^-1 q`` (``(w, x, y, z)``). This module is the
party side: the learned model (:class:`FluidModel`, plain arrays, JSON) and
its fast evaluation inside the 1 kHz loop (:class:`GiverDS`,
:class:`ReceiverDS`). Fitting lives in :mod:`handoverkit.learning.fluid`;
nothing here needs scikit-learn, MuJoCo or the simulator.

The systems, per role (giver ``g``, receiver ``r``), each of the form
``x_dot = g'(s) s_dot + f(x - g(s))``: a coupling ``g`` of the master value
``s`` (``alpha_g`` or ``z``), its feed-forward, and a learned, stabilised
``f`` that pulls ``x`` to ``g(s)``:

- **Giver arm** (eq. 8): ``p_dot_g = g_g'(alpha_g) alpha_dot_g + f_g(p_g - g_g(alpha_g))``
  with the coupling ``g_g(alpha) = E[p_g | alpha_g] - E[p_g | alpha_g = 1]``
  (a GMR conditional of a GMM over ``(alpha_g, p_g)``). Subtracting the
  constant ``E[p_g | alpha_g = 1]`` enforces the a-priori constraint
  ``g_g(1) = p_g,ho = 0`` exactly: ``alpha_g = 1`` is the last node of the
  table of ``g_g`` (below), stored as ``x - x = 0.0``, and every
  ``alpha_g >= 1`` returns it.
- **Receiver arm** (eq. 9): ``p_dot_r = g_r'(z) z_dot + f_r(p_r - g_r(z))``,
  ``g_r(z) = E[p_r | z]``.
- **Angular motion**, both roles, "coupled to z in a similar manner": the
  attractor ``g_o(z) = E[r | z]`` of the rotation vector ``r`` of ``q_rel``,
  ``q_att = exp(g_o(z) / 2)``, and ``omega = omega_att + f_o(e)`` with ``e``
  the rotation vector of ``q_rel * conj(q_att)`` (from the attractor to
  ``q_rel``, handover frame) and ``omega_att = J_l(g_o) g_o'(z) z_dot`` the
  attractor's own angular velocity (``J_l`` the left Jacobian of SO(3)).
  ``omega`` is the angular velocity of ``q_rel``, i.e. the world angular
  velocity expressed in the handover frame: ``omega_world = R(q_ho) omega``.
- **Grip force** (eq. 10), both roles: ``u_dot = g_h'(z) z_dot + f_h(u - g_h(z))``,
  ``g_h(z) = E[u | z]``.

The coupling feed-forward ``g'(s) s_dot`` is this module's addition to
eq. 8-10; with ``s_dot = 0`` each system is exactly the paper's
``x_dot = f(x - g(s))``. It is there because the demonstrations cannot teach
``f`` otherwise: a slave that follows its moving attractor closely (the
receiver's whole approach, the grip through the passing phase) shows
velocities set by how fast the *master* moves, at nearly zero distance
``x - g(s)``, so ``E[x_dot | x - g(s)]`` would be an average drift, not a
dynamics (held-out reproductions of synthetic demonstrations: receiver
position RMS errors of 2-8 cm without it, 1-2 cm with it). Each ``f`` is
learned instead on the demonstrations' *error dynamics*
``x_dot - g'(s) s_dot`` and the master's rate is supplied at run time:
``alpha_dot_g`` by the controller, ``z_dot`` by :func:`z_dot_of` (the giver
computes it itself from its own commanded velocity; a receiver from the
tracked giver hand's velocity). Passing ``0`` leaves a slave lagging its
attractor, never unstable.

The auxiliary variable (:func:`z_of`). Seed 000 defines ``z = ||p_g||`` while
``alpha_g = 1`` (approach) and ``z = alpha_g - 1`` while passing. Taken
literally that switches on ``alpha_g == 1`` and jumps whenever the estimated
load share dips below 1 while the giver is still away (sensor noise, an
acceleration, a third party taking the object). Here "``alpha_g = 1``" means
``alpha_g >= alpha_full`` (:data:`ALPHA_FULL` = 0.95, the ``1 - eps_alpha`` of
the passing-phase metric) and the two branches are blended continuously::

    z = w(alpha) ||p_g|| + min(alpha - alpha_full, 0) / alpha_full
    w(alpha) = smoothstep((alpha - alpha_zero) / (alpha_full - alpha_zero))

with ``alpha`` clipped to ``[0, 1]`` and ``alpha_zero`` =
:data:`ALPHA_ZERO` = 0.85. For ``alpha >= alpha_full`` this is the approach
branch ``||p_g||`` exactly (load-share noise inside the band does not move
``z``); for ``alpha <= alpha_zero`` it is the passing branch, ``alpha - 1``
rescaled so that ``alpha_full`` maps to 0 and ``alpha = 0`` to ``-1``; in
between the distance term fades out. ``z`` is Lipschitz-continuous in both
arguments everywhere: nothing switches. If the load share drops while the
giver is still far (someone takes the object early), ``z`` slides from the
distance to the passing branch over ``alpha`` in ``[0.85, 0.95]``, so the
release proceeds from the load share alone. The learner computes ``z`` of the
demonstrations with the same function, so model and controller agree.

Stability by construction. A raw GMR ``f`` need not vanish at ``x~ = 0`` nor
point inwards. Each learned ``f`` is therefore used as::

    f0(x~) = GMR(x~) - GMR(0)                                    the attractor is a fixed point
    f1(x~) = f0 - max(0, x~.f0 + |x~| sigma(|x~|)) / |x~|^2 * x~   (f1 = f0 where it contracts)
    sigma(r) = rho r v_f / (v_f + rho r)                         a saturating class-K rate
    f2(x~) = f1 with |f2| <= kappa |x~|, kappa = gain_factor rho  (its part across x~ cut first)
    x_dot  = bound(g'(s) s_dot + f2(x~), v_max)                   speed bound (scaling)

``f1`` is the smallest change of ``f0`` (its Euclidean projection onto the
half-space ``x~.f <= -|x~| sigma(|x~|)``) that makes ``V = |x~|^2`` decrease:
the closed-form solution of the one-constraint control-Lyapunov QP of
Khansari-Zadeh and Billard (2014) for this ``V``. Near the attractor the
guaranteed rate is ``rho`` (exponential, ``sigma(r) ~ rho r``); far from it
the guaranteed inward speed saturates at ``v_f`` (``floor_fraction`` of the
speed bound), so a far start is not flung at the bound where the
demonstrations start slowly. ``f2`` caps the speed at ``kappa |x~|``: off the
demonstrations a GMR field can swirl fast around the attractor (0.4 m/s
tangentially at 7 mm was seen), which the Lyapunov condition allows; the cap
shortens the tangential part first and keeps the inward part (cut to
``kappa |x~|`` only when that alone is faster), so the inward rate stays at
least ``sigma``. Since ``sigma`` is positive for ``r > 0``,
``dV/dt = 2 x~.f2 < 0`` for every ``x~ != 0`` while the master is still; the
bound scales the velocity by a positive factor, which keeps the sign, and
``V`` is radially unbounded: for a fixed master value every system reaches
its attractor from anywhere. With a moving master, the error dynamics are
``f2`` exactly (the feed-forward cancels the attractor's motion) wherever the
speed bound is not active. For the angular system ``V = |e|^2`` works
unchanged: ``e^T J_l^-1(e) = e^T`` and ``R(e) e = e`` make
``dV/dt = 2 e.(omega - omega_att)``. The correction is continuous (zero on the
half-space's boundary, ``O(|x~|)`` at the origin), Lipschitz but not ``C^1`` on
the boundaries. Bounds (``v_max``, ``w_max``, ``u_dot_max``) are the largest
speeds in the demonstrations used for fitting, stored per role in the
model; the grip target is clipped to ``[0, grip_max_N]``, the demonstrated
range. Defaults: :data:`RHO_ARM` 3/s, :data:`RHO_ANGULAR` 3/s, :data:`RHO_GRIP`
25/s (a 40 ms time constant), :data:`FLOOR_FRACTION` 0.25, :data:`GAIN_FACTOR` 4
(the arm at most 12 cm/s at 1 cm from its attractor).

Speed. One role's tick (arm twist, angular velocity, grip rate) costs three
GMR queries: the three ``f`` are stacked into one packed product
(:class:`GMRStack`, the layout of :class:`~handoverkit.motion.gmr.GMRConditional`
padded to common widths, one set of numpy calls for all three; or, by
default where numba is available, one compiled kernel with that numpy path as
its reference). The 1-D-input conditionals ``g(alpha)``, ``g(z)`` are
tabulated (:class:`TabulatedConditional`) on a uniform grid refined until
linear interpolation is within :data:`TABLE_TOL` of the GMR at every cell's
midpoint; ``g'`` is the slope of the cell. Outside the fitted domain
(``alpha`` in ``[0, 1]``, ``z`` in ``[-1, z_max]``) the end values are held
(slope 0) instead of extrapolating a component's line. Everything else is
float arithmetic. Where numba is enabled the whole tick (the three table
lookups, the packed GMR sums, the corrections, bounds and feed-forwards) is
one compiled call, :func:`_role_tick_kernel`, taking the query as one tuple
of floats and the role's tables and constants packed in one vector
(:data:`TICK_LAYOUT`): the float helpers it calls are compiled from the same
source as the Python tick's, so its results equal the Python tick with the
compiled GMR sums (:meth:`_RoleDS._tick_reference`) bit for bit (tested).
``benchmarks/bench_cds.py`` times both paths; ``benchmarks/bench_fluid.py``
the controller around them.

Bad input. Positions, load share, ``z``, rates and grip must be finite,
quaternions unit (within 1e-6): the tick checks them with a few float
comparisons before any numpy call and raises
:class:`~handoverkit.errors.InputError`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from scipy.linalg import solve_triangular

from handoverkit import jit
from handoverkit.errors import ConfigError, FileFormatError, InputError, MissingFileError
from handoverkit.motion.gmr import GaussianMixtureModel, GMRConditional
from handoverkit.spatial import quat_error_scalars

__all__ = [
    "ALPHA_FULL",
    "ALPHA_ZERO",
    "FLOOR_FRACTION",
    "FLUID_MODEL_FORMAT",
    "FLUID_MODEL_VERSION",
    "GAIN_FACTOR",
    "RHO_ANGULAR",
    "RHO_ARM",
    "RHO_GRIP",
    "TABLE_TOL",
    "AngularDS",
    "ArmDS",
    "FluidModel",
    "FluidTick",
    "GMRStack",
    "GiverDS",
    "GripDS",
    "ReceiverDS",
    "RoleModel",
    "TabulatedConditional",
    "approach_weight",
    "left_jacobian_times",
    "load_fluid_model",
    "lyapunov_corrected",
    "smoothstep",
    "speed_bounded",
    "z_and_z_dot_of",
    "z_dot_of",
    "z_dot_of_batch",
    "z_of",
    "z_of_batch",
]

ALPHA_FULL = 0.95
"""Load share at and above which the giver counts as carrying everything (``alpha_g = 1``)."""

ALPHA_ZERO = 0.85
"""Load share at and below which ``z`` is the passing branch alone (see :func:`z_of`)."""

RHO_ARM = 3.0
"""Convergence rate of the arm DSs near their attractor, 1/s (the correction's ``rho``)."""

RHO_ANGULAR = 3.0
"""Convergence rate of the angular DSs near their attractor, 1/s."""

RHO_GRIP = 25.0
"""Convergence rate of the grip-force DSs near their attractor, 1/s (a 40 ms time constant)."""

FLOOR_FRACTION = 0.25
"""The guaranteed inward speed saturates at this fraction of the role's speed bound."""

GAIN_FACTOR = 4.0
"""No system moves faster than ``GAIN_FACTOR * rho`` times its distance to the attractor."""

TABLE_TOL = 1e-5
"""Largest error of a tabulated 1-D conditional against its GMR (in its output's unit:
m, rad or N), checked at every cell's midpoint when the table is built."""

FLUID_MODEL_FORMAT = "handoverkit/fluid-model"
"""The ``format`` tag of a fluid-model JSON file (with ``version`` :data:`FLUID_MODEL_VERSION`)."""

FLUID_MODEL_VERSION = 1

_R_LIMIT = 1e140  # largest whitened residual a stacked query may produce (as in gmr.py)
_MAX_TABLE_NODES = (1 << 16) + 1
_ROLE_DIMS = {  # GMM name: (dims, what the dims are)
    "attractor": (4, "(s, p): s = alpha_g (giver) or z (receiver), p the position, m"),
    "arm": (6, "(x~, p_dot - g'(s) s_dot): x~ = p - g(s), m; m/s"),
    "orientation": (4, "(z, r): r the rotation vector of q_rel, rad"),
    "angular": (6, "(e, omega - omega_att): e = rotvec(q_rel conj(q_att)), rad; rad/s"),
    "grip_attractor": (2, "(z, u): u the grip force, N"),
    "grip": (2, "(u~, u_dot - g_h'(z) z_dot): u~ = u - g_h(z), N; N/s"),
}
_ROLE_LIMITS = ("v_max_mps", "w_max_radps", "grip_rate_max_Nps", "grip_max_N")
_ROLE_APPROACH = {  # optional approach-branch GMM: the z GMM it pairs with
    "attractor_approach": "attractor",
    "orientation_approach": "orientation",
    "grip_attractor_approach": "grip_attractor",
}


# --------------------------------------------------------------------------- the auxiliary variable


def smoothstep(s: float) -> float:
    """``3 s^2 - 2 s^3`` on ``[0, 1]``, 0 below and 1 above (``C^1``)."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


def z_of(
    p_g_rel: Sequence[float] | np.ndarray,
    alpha_g: float,
    *,
    alpha_full: float = ALPHA_FULL,
    alpha_zero: float = ALPHA_ZERO,
) -> float:
    """The auxiliary variable ``z`` of seed 000 eq. 9, continuous (module docstring).

    Args:
        p_g_rel: the giver's position relative to its handover position, m, ``(3,)``.
        alpha_g: the giver's load share (clipped to ``[0, 1]``).
        alpha_full: ``alpha_g`` at and above which ``z = ||p_g_rel||`` (approach).
        alpha_zero: ``alpha_g`` at and below which ``z`` is the passing branch
            ``min(alpha_g - alpha_full, 0) / alpha_full``, in ``[-1, 0]``.

    Returns:
        ``z``: m while approaching (>= 0), a rescaled load share while passing (``[-1, 0)``).

    Raises:
        InputError: a position of the wrong length, or anything not finite.
    """
    x, y, zz = _three("z_of", "p_g_rel", p_g_rel)
    a = _finite("z_of", "alpha_g", alpha_g)
    d2 = x * x + y * y + zz * zz
    if not d2 < math.inf:  # NaN fails too
        raise InputError(f"z_of: p_g_rel expected finite values, got {p_g_rel!r}")
    return _z(math.sqrt(d2), a, alpha_full, alpha_zero)


def approach_weight(
    alpha_g: float, alpha_full: float = ALPHA_FULL, alpha_zero: float = ALPHA_ZERO
) -> float:
    """``w(alpha_g)`` of :func:`z_of`: 1 while the giver carries the load alone, 0 once shared."""
    return smoothstep((alpha_g - alpha_zero) / (alpha_full - alpha_zero))


def _z(dist: float, a: float, alpha_full: float, alpha_zero: float) -> float:
    a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
    w = approach_weight(a, alpha_full, alpha_zero)
    passing = (a - alpha_full) / alpha_full if a < alpha_full else 0.0
    return w * dist + passing


def _z_dot(
    px: float,
    py: float,
    pz: float,
    vx: float,
    vy: float,
    vz: float,
    a: float,
    a_dot: float,
    alpha_full: float,
    alpha_zero: float,
) -> float:
    """``dz/dt`` by the chain rule (the floats of :func:`z_dot_of`)."""
    dist = math.sqrt(px * px + py * py + pz * pz)
    radial = (px * vx + py * vy + pz * vz) / dist if dist > 1e-12 else 0.0
    if a <= 0.0 or a >= 1.0:  # the clip holds alpha: it does not move z
        a_dot = 0.0
        a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
    width = alpha_full - alpha_zero
    s = (a - alpha_zero) / width
    if s <= 0.0:
        w, dw = 0.0, 0.0
    elif s >= 1.0:
        w, dw = 1.0, 0.0
    else:
        w, dw = s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s) / width
    dpass = 1.0 / alpha_full if a < alpha_full else 0.0
    return w * radial + (dw * dist + dpass) * a_dot


def z_dot_of(
    p_g_rel: Sequence[float] | np.ndarray,
    v_g: Sequence[float] | np.ndarray,
    alpha_g: float,
    alpha_dot_g: float = 0.0,
    *,
    alpha_full: float = ALPHA_FULL,
    alpha_zero: float = ALPHA_ZERO,
) -> float:
    """``dz/dt`` of :func:`z_of`, by the chain rule: the master rate a receiver passes on.

    ``z_dot = w(alpha) (p . v) / |p| + (w'(alpha) |p| + [alpha < alpha_full] / alpha_full)
    alpha_dot``, with the rate of the clipped load share (0 outside ``(0, 1)``)
    and a radial rate of 0 at ``p = 0``.

    Args:
        p_g_rel: the giver's position relative to its handover position, m, ``(3,)``.
        v_g: the giver's velocity, m/s, ``(3,)`` (a robot receiver: the tracked hand's).
        alpha_g: the giver's load share.
        alpha_dot_g: its rate, 1/s (a filtered derivative of the estimate).
        alpha_full, alpha_zero: as for :func:`z_of`.

    Returns:
        ``dz/dt``, m/s while approaching, 1/s while passing.

    Raises:
        InputError: wrong lengths or anything not finite.
    """
    px, py, pz = _three("z_dot_of", "p_g_rel", p_g_rel)
    vx, vy, vz = _three("z_dot_of", "v_g", v_g)
    a = _finite("z_dot_of", "alpha_g", alpha_g)
    ad = _finite("z_dot_of", "alpha_dot_g", alpha_dot_g)
    if not (px * px + py * py + pz * pz + vx * vx + vy * vy + vz * vz) < math.inf:
        raise InputError(f"z_dot_of: expected finite vectors, got {p_g_rel!r}, {v_g!r}")
    return _z_dot(px, py, pz, vx, vy, vz, a, ad, alpha_full, alpha_zero)


def z_and_z_dot_of(
    p_g_rel: Sequence[float] | np.ndarray,
    v_g: Sequence[float] | np.ndarray,
    alpha_g: float,
    alpha_dot_g: float = 0.0,
    *,
    alpha_full: float = ALPHA_FULL,
    alpha_zero: float = ALPHA_ZERO,
) -> tuple[float, float]:
    """``(z_of(p_g_rel, alpha_g), z_dot_of(p_g_rel, v_g, alpha_g, alpha_dot_g))`` in one call.

    The same two floats, with the checks of both done once (a robot
    receiver's tick needs both).

    Raises:
        InputError: wrong lengths or anything not finite.
    """
    px, py, pz = _three("z_and_z_dot_of", "p_g_rel", p_g_rel)
    vx, vy, vz = _three("z_and_z_dot_of", "v_g", v_g)
    a = _finite("z_and_z_dot_of", "alpha_g", alpha_g)
    ad = _finite("z_and_z_dot_of", "alpha_dot_g", alpha_dot_g)
    d2 = px * px + py * py + pz * pz
    if not (d2 + vx * vx + vy * vy + vz * vz) < math.inf:
        raise InputError(f"z_and_z_dot_of: expected finite vectors, got {p_g_rel!r}, {v_g!r}")
    z = _z(math.sqrt(d2), a, alpha_full, alpha_zero)
    return z, _z_dot(px, py, pz, vx, vy, vz, a, ad, alpha_full, alpha_zero)


def _batch_inputs(
    where: str, p: object, a: object, extra: Sequence[tuple[str, object, int]] = ()
) -> list[np.ndarray]:
    pa = np.asarray(p, dtype=float)
    aa = np.asarray(a, dtype=float)
    if pa.ndim != 2 or pa.shape[1] != 3 or aa.shape != (pa.shape[0],):
        raise InputError(
            f"{where}: expected positions (n, 3) and load shares (n,), got {pa.shape} and "
            f"{aa.shape}"
        )
    out = [pa, aa]
    for name, value, width in extra:
        arr = np.asarray(value, dtype=float)
        want = (pa.shape[0], width) if width else (pa.shape[0],)
        if arr.shape != want:
            raise InputError(f"{where}: {name} expected shape {want}, got {arr.shape}")
        out.append(arr)
    if not all(np.all(np.isfinite(arr)) for arr in out):
        raise InputError(f"{where}: expected finite inputs, got NaN or inf")
    return out


def z_of_batch(
    p_g_rel: np.ndarray,
    alpha_g: np.ndarray,
    *,
    alpha_full: float = ALPHA_FULL,
    alpha_zero: float = ALPHA_ZERO,
) -> np.ndarray:
    """:func:`z_of` of ``n`` samples, vectorised: positions ``(n, 3)``, load shares ``(n,)``.

    Returns:
        Shape ``(n,)``.

    Raises:
        InputError: wrong shapes or non-finite values.
    """
    p, a = _batch_inputs("z_of_batch", p_g_rel, alpha_g)
    a = np.clip(a, 0.0, 1.0)
    s = np.clip((a - alpha_zero) / (alpha_full - alpha_zero), 0.0, 1.0)
    w = s * s * (3.0 - 2.0 * s)
    passing = np.minimum(a - alpha_full, 0.0) / alpha_full
    return w * np.sqrt(np.sum(p * p, axis=1)) + passing


def z_dot_of_batch(
    p_g_rel: np.ndarray,
    v_g: np.ndarray,
    alpha_g: np.ndarray,
    alpha_dot_g: np.ndarray,
    *,
    alpha_full: float = ALPHA_FULL,
    alpha_zero: float = ALPHA_ZERO,
) -> np.ndarray:
    """:func:`z_dot_of` of ``n`` samples, vectorised (positions and velocities ``(n, 3)``).

    Returns:
        Shape ``(n,)``.

    Raises:
        InputError: wrong shapes or non-finite values.
    """
    p, a, v, ad = _batch_inputs(
        "z_dot_of_batch", p_g_rel, alpha_g, (("v_g", v_g, 3), ("alpha_dot_g", alpha_dot_g, 0))
    )
    dist = np.sqrt(np.sum(p * p, axis=1))
    far = dist > 1e-12
    radial = np.zeros_like(dist)
    radial[far] = np.sum(p[far] * v[far], axis=1) / dist[far]
    inside = (a > 0.0) & (a < 1.0)
    ad = np.where(inside, ad, 0.0)
    a = np.clip(a, 0.0, 1.0)
    width = alpha_full - alpha_zero
    s = np.clip((a - alpha_zero) / width, 0.0, 1.0)
    w = s * s * (3.0 - 2.0 * s)
    dw = np.where((s > 0.0) & (s < 1.0), 6.0 * s * (1.0 - s) / width, 0.0)
    dpass = np.where(a < alpha_full, 1.0 / alpha_full, 0.0)
    return w * radial + (dw * dist + dpass) * ad


def left_jacobian_times(phi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``J_l(phi) v``: the spatial angular velocity of ``exp(phi)`` when ``phi`` moves at ``v``.

    ``J_l(phi) = I + (1 - cos t) / t^2 [phi]x + (t - sin t) / t^3 [phi]x^2``,
    ``t = |phi|`` (Taylor terms below 1e-4 rad). Rows of ``(n, 3)`` or one ``(3,)``.
    """
    phi = np.asarray(phi, dtype=float)
    v = np.asarray(v, dtype=float)
    t = np.sqrt(np.sum(phi * phi, axis=-1, keepdims=True))
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 0.5 - t * t / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    b = np.where(small, 1.0 / 6.0 - t * t / 120.0, (ts - np.sin(ts)) / (ts * ts * ts))
    c1 = np.cross(phi, v)
    return v + a * c1 + b * np.cross(phi, c1)


def _jl3(
    p0: float, p1: float, p2: float, v0: float, v1: float, v2: float
) -> tuple[float, float, float]:
    """:func:`left_jacobian_times` of one vector, with floats."""
    t2 = p0 * p0 + p1 * p1 + p2 * p2
    if t2 < 1e-8:
        a, b = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        t = math.sqrt(t2)
        a, b = (1.0 - math.cos(t)) / t2, (t - math.sin(t)) / (t2 * t)
    c0, c1, c2 = p1 * v2 - p2 * v1, p2 * v0 - p0 * v2, p0 * v1 - p1 * v0
    d0, d1, d2 = p1 * c2 - p2 * c1, p2 * c0 - p0 * c2, p0 * c1 - p1 * c0
    return v0 + a * c0 + b * d0, v1 + a * c1 + b * d1, v2 + a * c2 + b * d2


# --------------------------------------------------------------------------- stability


def lyapunov_corrected(
    x: np.ndarray, f: np.ndarray, rho: float, floor: float, gain: float
) -> np.ndarray:
    """The corrected ``f1`` of rows ``x`` ``(n, d)`` given ``f0`` ``(n, d)`` (vectorised).

    ``f0`` should vanish at ``x = 0`` already (``GMR(x) - GMR(0)``). Where
    ``x.f0 > -|x| sigma(|x|)``, ``sigma(r) = rho r floor / (floor + rho r)``,
    the radial term ``-(x.f0 + |x| sigma(|x|)) / |x|^2 x`` is added, so that
    ``x.f1 = -|x| sigma(|x|)`` there; a row faster than ``gain |x|`` then has
    its part across ``x`` shortened until it is not (its inward part kept, or
    cut to ``gain |x|`` when that alone is faster), so the inward rate stays
    ``>= sigma`` (module docstring). The tick computes the same with floats.

    Args:
        x: distances to the attractor, ``(n, d)``.
        f: raw velocities ``(n, d)``.
        rho: convergence rate near the attractor, 1/s, > 0.
        floor: the speed ``sigma`` saturates at, > 0.
        gain: the largest speed per unit distance, 1/s, >= ``rho``.

    Returns:
        Shape ``(n, d)``.
    """
    x = np.asarray(x, dtype=float)
    f = np.array(f, dtype=float)
    dot = np.sum(x * f, axis=1)
    n2 = np.sum(x * x, axis=1)
    r = np.sqrt(n2)
    need = r * (rho * r * floor / (floor + rho * r))
    bad = (dot > -need) & (n2 > 0.0)
    coef = np.zeros_like(dot)
    coef[bad] = (dot[bad] + need[bad]) / n2[bad]
    f = f - coef[:, None] * x
    lim = gain * r
    fast = (np.sum(f * f, axis=1) > lim * lim) & (n2 > 0.0)
    if np.any(fast):  # shorten the tangential part first, then the radial part
        xf, ff, n2f, limf = x[fast], f[fast], n2[fast], lim[fast]
        a = np.sum(xf * ff, axis=1) / n2f
        radial = a[:, None] * xf
        t = ff - radial
        room = np.maximum(limf * limf - a * a * n2f, 0.0)
        t2 = np.sum(t * t, axis=1)
        k = np.sqrt(np.divide(room, t2, out=np.zeros_like(t2), where=t2 > 0.0))
        out = radial + k[:, None] * t
        too = a * a * n2f >= limf * limf
        out[too] = -gain * xf[too]
        f[fast] = out
    return f


def speed_bounded(v: np.ndarray, limit: float) -> np.ndarray:
    """Rows of ``v`` ``(n, d)`` scaled down to norm ``limit`` where they are faster."""
    v = np.array(v, dtype=float)
    speed = np.sqrt(np.sum(v * v, axis=1))
    fast = speed > limit
    v[fast] *= (limit / speed[fast])[:, None]
    return v


def _corrected3(
    x0: float,
    x1: float,
    x2: float,
    f0: float,
    f1: float,
    f2: float,
    rho: float,
    floor: float,
    gain: float,
) -> tuple[float, float, float]:
    """:func:`lyapunov_corrected` of one 3-vector, with floats."""
    n2 = x0 * x0 + x1 * x1 + x2 * x2
    if n2 > 0.0:
        r = math.sqrt(n2)
        need = r * (rho * r * floor / (floor + rho * r))
        dot = x0 * f0 + x1 * f1 + x2 * f2
        if dot > -need:
            c = (dot + need) / n2
            f0, f1, f2 = f0 - c * x0, f1 - c * x1, f2 - c * x2
        s2 = f0 * f0 + f1 * f1 + f2 * f2
        lim = gain * r
        if s2 > lim * lim:  # too fast this near: shorten the tangential part first
            a = (x0 * f0 + x1 * f1 + x2 * f2) / n2  # f = a x + t, a < 0
            if a * a * n2 >= lim * lim:
                return -gain * x0, -gain * x1, -gain * x2  # the inward part alone is too fast
            t0, t1, t2 = f0 - a * x0, f1 - a * x1, f2 - a * x2
            k = math.sqrt((lim * lim - a * a * n2) / (t0 * t0 + t1 * t1 + t2 * t2))
            return a * x0 + k * t0, a * x1 + k * t1, a * x2 + k * t2
    return f0, f1, f2


def _bounded3(v0: float, v1: float, v2: float, limit: float) -> tuple[float, float, float]:
    """:func:`speed_bounded` of one 3-vector, with floats."""
    s2 = v0 * v0 + v1 * v1 + v2 * v2
    if s2 > limit * limit:
        k = limit / math.sqrt(s2)
        return k * v0, k * v1, k * v2
    return v0, v1, v2


def _corrected1(x: float, f: float, rho: float, floor: float, gain: float) -> float:
    """:func:`lyapunov_corrected` in one dim: ``f`` held to ``[sigma(|x|), gain |x|]`` inwards."""
    r = abs(x)
    need = rho * r * floor / (floor + rho * r)  # the inward rate sigma(|x|)
    lim = gain * r
    if x > 0.0:
        return -need if f > -need else (-lim if f < -lim else f)
    if x < 0.0:
        return need if f < need else (lim if f > lim else f)
    return f


def _bounded1(v: float, limit: float) -> float:
    return limit if v > limit else (-limit if v < -limit else v)


# --------------------------------------------------------------------------- packed GMR


class GMRStack:
    """Several GMR conditionals ``E[y_m | x_m]`` evaluated in one packed numpy product.

    Each component ``c`` of each conditional ``m`` is laid out as
    :class:`~handoverkit.motion.gmr.GMRConditional` lays out one (whitening rows
    ``L_c^-1 / sqrt 2``, regression rows ``A_c``, a constant row 1, padded to
    the largest input and output width ``W``), in slot ``m`` of a row block
    of ``M W`` rows whose other slots are zero, and the query carries a
    trailing 1 that adds the offsets. So one product gives every whitened
    residual and every component line, one product with a 0/1 matrix the
    squared Mahalanobis distances, and one product of the responsibilities
    with the ``(K_total, M W)`` view the weighted sums of every conditional
    in its own slot, numerators and denominator together: about ten numpy
    calls for all ``M``. The log-sum-exp subtracts the largest log-likelihood
    of all components; where that leaves a conditional's denominator below
    1e-250 (a query far from all of its components but near another's), the
    sums are redone with each conditional's own maximum. The answers equal
    :func:`~handoverkit.motion.gmr.gmr_direct` of each model to round-off
    (tested to 1e-10).

    With ``compiled`` (default :data:`handoverkit.jit.ENABLED`) the sums come
    from one numba kernel (:func:`_stack_sums_kernel`: the same products as
    loops over each component's own slot, each conditional's own maximum);
    the numpy path above is its reference (``HANDOVERKIT_JIT=0``).

    Args:
        conditionals: ``(model, input_dims, output_dims)`` per conditional;
            the query is the concatenation of every conditional's input, in order.
        compiled: use the numba kernel (``None``: :data:`handoverkit.jit.ENABLED`).

    Raises:
        ConfigError: bad dims (as for ``GMRConditional``), or no conditional.
        NotAvailableError: ``compiled=True`` without numba.
    """

    def __init__(
        self,
        conditionals: Sequence[tuple[GaussianMixtureModel, Sequence[int], Sequence[int]]],
        *,
        compiled: bool | None = None,
    ) -> None:
        if not conditionals:
            raise ConfigError("GMRStack: expected at least one conditional, got none")
        conds = [GMRConditional(m, i, o) for m, i, o in conditionals]  # validates the dims
        n_models = len(conds)
        di = max(c.d_in for c in conds)
        do = max(c.d_out for c in conds)
        width = di + do + 1
        mw = n_models * width
        n_in = sum(c.d_in for c in conds)
        k_total = sum(c.n_components for c in conds)
        stack = np.zeros((k_total, mw, n_in + 1))  # the last column multiplies the trailing 1
        log_norm = np.empty(k_total)
        square_sum = np.zeros((k_total, mw, k_total))
        row_gain, shift_max = 0.0, 0.0
        col, comp = 0, 0
        slices = []
        for m, ((model, _, _), cond) in enumerate(zip(conditionals, conds, strict=True)):
            i_dims, o_dims = list(cond.input_dims), list(cond.output_dims)
            d_in, d_out = cond.d_in, cond.d_out
            at = m * width
            with np.errstate(divide="ignore"):
                log_w = np.log(model.weights)  # a zero weight is -inf: never responsible
            slices.append(slice(comp, comp + model.n_components))
            for k in range(model.n_components):
                s = model.covariances[k]
                mu_x, mu_y = model.means[k, i_dims], model.means[k, o_dims]
                s_xx = s[np.ix_(i_dims, i_dims)]
                s_yx = s[np.ix_(o_dims, i_dims)]
                chol = np.linalg.cholesky(s_xx)
                white = solve_triangular(chol, np.eye(d_in), lower=True) * math.sqrt(0.5)
                a = np.linalg.solve(s_xx, s_yx.T).T
                block = stack[comp]
                block[at : at + d_in, col : col + d_in] = white
                block[at : at + d_in, -1] = -white @ mu_x
                block[at + di : at + di + d_out, col : col + d_in] = a
                block[at + di : at + di + d_out, -1] = mu_y - a @ mu_x
                block[at + width - 1, -1] = 1.0
                square_sum[comp, at : at + d_in, comp] = 1.0
                log_norm[comp] = (
                    log_w[k] - 0.5 * d_in * math.log(2.0 * math.pi) - np.log(np.diag(chol)).sum()
                )
                row_gain = max(row_gain, float(np.abs(white).sum(axis=1).max()))
                shift_max = max(shift_max, float(np.abs(block[at : at + d_in, -1]).max()))
                comp += 1
            col += d_in
        self._stack = stack.reshape(k_total * mw, n_in + 1)
        comp_model = np.repeat(np.arange(n_models), [c.n_components for c in conds])
        self._compact = np.ascontiguousarray(
            [stack[c, m * width : (m + 1) * width] for c, m in enumerate(comp_model)]
        )  # (K_total, W, n_in + 1): each component's own slot, for the kernel
        self._comp_model = comp_model.astype(np.int64)
        self.compiled = jit.use_compiled(compiled)
        """Whether :meth:`predict` and the tick use the numba kernel."""
        self._square_sum = square_sum.reshape(k_total * mw, k_total)
        self._log_norm = log_norm
        self._shape_sums = (k_total, mw)
        self._slices = tuple(slices)
        self._width, self._di = width, di
        self._dens = tuple(m * width + width - 1 for m in range(n_models))
        self.n_inputs = n_in
        """Length of a query (the conditionals' input dims, concatenated)."""
        self.d_out = tuple(c.d_out for c in conds)
        """Output width of each conditional."""
        self.x_limit = float(max(_R_LIMIT - shift_max, 0.0) / row_gain)
        """Largest ``|x_i|`` of a query whose log-likelihoods stay finite."""
        self.conditionals = tuple(conds)
        """The same conditionals, one :class:`GMRConditional` each (the slower single path)."""
        for arr in (self._stack, self._square_sum, self._log_norm, self._compact, self._comp_model):
            arr.flags.writeable = False

    def predict(self, x: Sequence[float] | np.ndarray) -> np.ndarray:
        """Every ``E[y_m | x_m]`` at once, shape ``(M, max d_out)`` (each row zero-padded).

        Raises:
            InputError: ``x`` not of length :attr:`n_inputs`, not finite or
                beyond :attr:`x_limit`.
        """
        v = np.asarray(x, dtype=float)
        a = np.abs(v)
        if v.shape != (self.n_inputs,) or not a[a.argmax()] <= self.x_limit:
            raise InputError(
                f"GMRStack.predict: expected {self.n_inputs} finite inputs with "
                f"|x_i| <= {self.x_limit:.3g}, got {v!r}"
            )
        s = self._sums(np.append(v, 1.0))
        out = np.zeros((len(self.d_out), max(self.d_out)))
        for m, (den, d) in enumerate(zip(self._dens, self.d_out, strict=True)):
            at = m * self._width + self._di
            out[m, :d] = np.array(s[at : at + d]) / s[den]
        return out

    def _sums(self, v: np.ndarray | tuple[float, ...]) -> list[float]:
        """The weighted sums of every slot, ``M W`` floats; ``v`` is the query and a trailing 1.

        Unchecked: the tick's fast path. Each denominator is >= 1e-250 (the
        compiled path leaves the whitening rows of each slot 0).
        """
        if self.compiled:
            out = _stack_sums_kernel(
                self._compact, self._comp_model, self._log_norm, self._di, np.array(v)
            )
            return out.tolist()
        z = self._stack @ np.asarray(v)
        log_h = self._log_norm - (z * z) @ self._square_sum
        e = np.exp(log_h - log_h[log_h.argmax()])
        zz = z.reshape(self._shape_sums)
        s: list[float] = (e @ zz).tolist()
        for den in self._dens:
            if not s[den] > 1e-250:  # far from this conditional's components: its own max
                w = self._width
                for m, sl in enumerate(self._slices):
                    lm = log_h[sl]
                    em = np.exp(lm - lm[lm.argmax()])
                    s[m * w : (m + 1) * w] = (em @ zz[sl, m * w : (m + 1) * w]).tolist()
                break
        return s


@jit.njit
def _stack_sums_kernel(
    compact: np.ndarray, comp_model: np.ndarray, log_norm: np.ndarray, di: int, v: np.ndarray
) -> np.ndarray:
    """:meth:`GMRStack._sums`, compiled: ``compact`` ``(K, W, n + 1)`` rows, ``v`` ``(n + 1,)``.

    Per component ``c`` (of conditional ``comp_model[c]``): the squared
    whitened residual from its first ``di`` rows, its log-likelihood
    ``log_norm[c] - sum``, then, with each conditional's own largest
    log-likelihood subtracted, ``exp(l_c - max) * (row . v)`` added into
    rows ``di..W`` of its conditional's slot. Returns ``(M W,)``.
    """
    k_total, width, n = compact.shape
    n_models = 0
    for c in range(k_total):
        n_models = max(n_models, comp_model[c] + 1)
    lh = np.empty(k_total)
    for c in range(k_total):
        acc = 0.0
        for i in range(di):
            t = 0.0
            for j in range(n):
                t += compact[c, i, j] * v[j]
            acc += t * t
        lh[c] = log_norm[c] - acc
    top = np.full(n_models, -np.inf)
    for c in range(k_total):
        top[comp_model[c]] = max(top[comp_model[c]], lh[c])
    out = np.zeros(n_models * width)
    for c in range(k_total):
        m = comp_model[c]
        e = math.exp(lh[c] - top[m])
        for i in range(di, width):
            t = 0.0
            for j in range(n):
                t += compact[c, i, j] * v[j]
            out[m * width + i] += e * t
    return out


def _warm_up_stack_sums() -> None:
    """Compile the kernel for the argument types a :class:`GMRStack` passes (read-only tables)."""
    compact, comp_model, log_norm = np.zeros((1, 3, 2)), np.zeros(1, dtype=np.int64), np.zeros(1)
    for arr in (compact, comp_model, log_norm):
        arr.flags.writeable = False
    _stack_sums_kernel(compact, comp_model, log_norm, 1, np.array((0.0, 1.0)))


jit.on_warm_up(_warm_up_stack_sums)


# --------------------------------------------------------------------------- tables


class TabulatedConditional:
    """A 1-D-input GMR conditional ``E[y | s]`` on a uniform grid, linearly interpolated.

    The grid spans ``[lo, hi]``; it starts with ``initial_nodes`` nodes and is
    refined (cells halved) until the interpolation at every cell's midpoint
    is within ``tol`` of the GMR (:attr:`max_error`). Outside ``[lo, hi]``
    the end values are held (slope 0). With ``anchor_hi``, the value at
    ``hi`` is subtracted from every node, so the table is exactly ``0.0`` at
    and above ``hi`` (the giver's ``g_g(1) = 0``); the GMR it approximates is
    then ``E[y | s] - E[y | hi]``. :meth:`__call__` also returns the slope of
    the cell, the table's ``dE[y | s]/ds``.

    With ``approach``, the table is piecewise (a ``z`` table of a model whose
    branches are fitted apart, :class:`RoleModel`): ``model``'s ``E[y | s]``
    below ``s = 0`` and ``approach``'s at and above it, shifted by the
    constant that makes the two meet at 0 (:attr:`join_shift`); the grid then
    has a node at ``s = 0`` and its top may lie up to one cell above ``hi``.

    Args:
        model: the mixture; dim 0 is the input ``s``.
        output_dims: the output dims (1 or 3 of them).
        lo, hi: the tabulated domain, ``lo < hi`` (``lo < 0 < hi`` with ``approach``).
        tol: the accepted midpoint error, in the output's unit.
        anchor_hi: subtract the value at ``hi``.
        initial_nodes: nodes of the first grid, >= 2.
        approach: the mixture that answers at ``s >= 0``, or ``None``.

    Raises:
        ConfigError: bad domain, dims or tolerance, or an error above 100
            ``tol`` with ``2**16 + 1`` nodes (below that, the table is kept and
            :attr:`max_error` says what it achieved).
    """

    def __init__(
        self,
        model: GaussianMixtureModel,
        output_dims: Sequence[int],
        lo: float,
        hi: float,
        *,
        tol: float = TABLE_TOL,
        anchor_hi: bool = False,
        initial_nodes: int = 1025,
        approach: GaussianMixtureModel | None = None,
    ) -> None:
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(f"TabulatedConditional: expected finite lo < hi, got {lo!r}, {hi!r}")
        if approach is not None and not lo < 0.0 < hi:
            raise ConfigError(
                f"TabulatedConditional: a piecewise table needs lo < 0 < hi, got {lo!r}, {hi!r}"
            )
        if not (math.isfinite(tol) and tol > 0.0):
            raise ConfigError(f"TabulatedConditional.tol: expected > 0, got {tol!r}")
        if len(output_dims) not in (1, 3):
            raise ConfigError(
                f"TabulatedConditional: expected 1 or 3 output dims, got {list(output_dims)}"
            )
        self.model = model
        """The mixture (dim 0 the input; below ``s = 0`` only when piecewise)."""
        self.conditional = model.conditional([0], output_dims)
        """The GMR ``E[y | s]`` the table approximates (below ``s = 0`` when piecewise)."""
        self.approach = approach
        """The mixture at ``s >= 0`` of a piecewise table, or ``None``."""
        self.approach_conditional = (
            None if approach is None else approach.conditional([0], output_dims)
        )
        """Its GMR, or ``None``."""
        self.join_shift = np.zeros(len(output_dims))
        """What was added to ``approach``'s GMR so that the branches meet at ``s = 0``."""
        n = max(int(initial_nodes), 2)
        if approach is not None:  # a node on s = 0: below it m cells, above it enough for hi
            m = max(math.floor(-lo * (n - 1) / (hi - lo)), 1)  # so no more than n nodes
            hi = lo + math.ceil((hi - lo) * m / -lo) * (-lo / m)
            n = round((hi - lo) * m / -lo) + 1
        while True:
            grid = np.linspace(lo, hi, n)
            if approach is not None:
                grid[np.argmin(np.abs(grid))] = 0.0
            values = self._exact(grid)
            offset = values[-1].copy() if anchor_hi else np.zeros(values.shape[1])
            values = values - offset  # the last node is x - x = 0.0 exactly when anchored
            mid = 0.5 * (grid[:-1] + grid[1:])
            exact = self._exact(mid) - offset
            err = float(np.max(np.abs(exact - 0.5 * (values[:-1] + values[1:]))))
            if err <= tol:
                break
            if 2 * n - 1 > _MAX_TABLE_NODES:
                # A steep GMR (narrow components) can need more: accept up to a
                # hundredfold (1 mm, 1 mN at the default), refuse beyond.
                if err <= 100.0 * tol:
                    break
                raise ConfigError(
                    f"TabulatedConditional: {n} nodes over [{lo}, {hi}] leave an error of "
                    f"{err:.3g} > 100 x tol {tol:g}"
                )
            n = 2 * n - 1
        self.lo, self.hi = float(lo), float(hi)
        self.offset = offset
        """The subtracted ``E[y | hi]`` (zeros unless ``anchor_hi``)."""
        self.max_error = err
        """Largest midpoint error against the GMR, in the output's unit (<= ``tol``, or <= 100
        ``tol`` where ``2**16 + 1`` nodes cannot meet ``tol``)."""
        self.tol = float(tol)
        self.grid = grid
        self.values = values
        inv_h = (n - 1) / (self.hi - self.lo)
        self.slopes = np.diff(values, axis=0) * inv_h
        """Slope of each cell, ``(n - 1, d)``."""
        for arr in (self.grid, self.values, self.slopes):
            arr.flags.writeable = False
        self.d_out = int(values.shape[1])
        self._inv_h = inv_h
        self._step = (self.hi - self.lo) / (n - 1)
        self._last = n - 1
        self._rows: list[tuple[float, ...]] = [tuple(r) for r in values.tolist()]
        self._cells: list[tuple[float, ...]] = [tuple(r) for r in self.slopes.tolist()]
        self._zero = (0.0,) * self.d_out

    def _exact(self, s: np.ndarray) -> np.ndarray:
        """The (piecewise, joined) GMR at inputs ``(n,)``, ``(n, d)``."""
        values = self.conditional.predict_batch(s[:, None])
        if self.approach_conditional is None:
            return values
        zero = np.zeros((1, 1))
        self.join_shift = (
            self.conditional.predict_batch(zero) - self.approach_conditional.predict_batch(zero)
        )[0]
        above = s >= 0.0
        values[above] = self.approach_conditional.predict_batch(s[above, None]) + self.join_shift
        return values

    def __call__(self, s: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(E[y | s], dE[y | s]/ds)`` interpolated (held at the ends, slope 0 there), as floats.

        Raises:
            InputError: ``s`` not finite.
        """
        return self._at(_finite("TabulatedConditional", "s", s))

    def _at(self, s: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The unchecked lookup (``s`` not NaN)."""
        if s >= self.hi:
            return self._rows[-1], self._zero
        u = (s - self.lo) * self._inv_h
        if u <= 0.0:
            return self._rows[0], self._zero
        i = int(u)
        if i >= self._last:
            return self._rows[-1], self._zero
        h = (u - i) * self._step
        a, d = self._rows[i], self._cells[i]
        if len(a) == 1:
            return (a[0] + h * d[0],), d
        return (a[0] + h * d[0], a[1] + h * d[1], a[2] + h * d[2]), d

    def batch(self, s: np.ndarray) -> np.ndarray:
        """The table at inputs ``(n,)``, vectorised, shape ``(n, d)``."""
        return self._batch(s)[0]

    def slope_batch(self, s: np.ndarray) -> np.ndarray:
        """The table's slope at inputs ``(n,)`` (0 outside ``(lo, hi)``), shape ``(n, d)``."""
        return self._batch(s)[1]

    def _batch(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = np.asarray(s, dtype=float)
        if v.ndim != 1 or not np.all(np.isfinite(v)):
            raise InputError(f"TabulatedConditional.batch: expected finite (n,), got {v.shape}")
        u = (v - self.lo) * self._inv_h
        i = np.clip(np.floor(u), 0, self._last - 1).astype(int)
        h = np.clip(u - i, 0.0, 1.0) * self._step
        values = self.values[i] + h[:, None] * self.slopes[i]
        values[v >= self.hi] = self.values[-1]
        values[u <= 0.0] = self.values[0]
        inside = (u > 0.0) & (v < self.hi)
        return values, np.where(inside[:, None], self.slopes[i], 0.0)


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True, eq=False)
class RoleModel:
    """One role's learned systems (seed 000 eq. 8-10) and its demonstrated bounds.

    Attributes:
        attractor: GMM over ``(s, p)``, 4 dims: ``s = alpha_g`` for the giver
            (eq. 8's ``g_g``), ``z`` for the receiver (eq. 9's ``g_r``); ``p``, m.
        arm: GMM over ``(x~, p_dot - g'(s) s_dot)``, 6 dims, ``x~ = p - g(s)``
            (m), the error dynamics (m/s).
        orientation: GMM over ``(z, r)``, 4 dims, ``r`` the rotation vector of
            ``q_rel`` (rad).
        angular: GMM over ``(e, omega - omega_att)``, 6 dims,
            ``e = rotvec(q_rel conj(q_att))`` (rad), angular velocities in the
            handover frame (rad/s).
        grip_attractor: GMM over ``(z, u)``, 2 dims, the grip force ``u`` (N).
        grip: GMM over ``(u~, u_dot - g_h'(z) z_dot)``, 2 dims, ``u~ = u - g_h(z)``
            (N), N/s.
        v_max_mps: speed bound of the arm DS, m/s (largest demonstrated speed).
        w_max_radps: bound of ``|omega|``, rad/s.
        grip_rate_max_Nps: bound of ``|u_dot|``, N/s.
        grip_max_N: the grip target is clipped to ``[0, grip_max_N]``, N.
        attractor_approach, orientation_approach, grip_attractor_approach:
            ``None``, or the approach branch of the ``z`` GMM of the same name
            (same dims): that GMM then holds the passing branch (``z < 0``)
            alone and this one the approach (``z >= 0``), and the table over
            ``z`` joins them at ``z = 0``
            (:class:`TabulatedConditional`'s ``approach``). Fitted apart,
            a component of the steep end of the approach (the receiver's hand
            still closing in while ``z`` is already near 0) cannot stretch
            its line into the passing branch (``handoverkit learn fluid``
            fits them so). The giver's ``attractor`` is over ``alpha_g`` and
            has none.

    Raises:
        ConfigError: a GMM of the wrong type or dims, a bound not finite and > 0.
    """

    attractor: GaussianMixtureModel
    arm: GaussianMixtureModel
    orientation: GaussianMixtureModel
    angular: GaussianMixtureModel
    grip_attractor: GaussianMixtureModel
    grip: GaussianMixtureModel
    v_max_mps: float  # m/s
    w_max_radps: float  # rad/s
    grip_rate_max_Nps: float  # N/s
    grip_max_N: float  # N
    attractor_approach: GaussianMixtureModel | None = None
    orientation_approach: GaussianMixtureModel | None = None
    grip_attractor_approach: GaussianMixtureModel | None = None

    def __post_init__(self) -> None:
        dims_of = {**_ROLE_DIMS, **{k: _ROLE_DIMS[v] for k, v in _ROLE_APPROACH.items()}}
        for name, (dims, what) in dims_of.items():
            gmm = getattr(self, name)
            if gmm is None and name in _ROLE_APPROACH:
                continue
            if not isinstance(gmm, GaussianMixtureModel):
                raise ConfigError(
                    f"RoleModel.{name}: expected a GaussianMixtureModel, got {type(gmm).__name__}"
                )
            if gmm.n_dims != dims:
                raise ConfigError(
                    f"RoleModel.{name}: expected a {dims}-D mixture over {what}, "
                    f"got {gmm.n_dims} dims"
                )
        for name in _ROLE_LIMITS:
            _positive("RoleModel", name, getattr(self, name))
            object.__setattr__(self, name, float(getattr(self, name)))

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and floats (JSON-friendly; no pickle)."""
        out: dict[str, Any] = {name: getattr(self, name).to_dict() for name in _ROLE_DIMS}
        out.update({name: getattr(self, name) for name in _ROLE_LIMITS})
        for name in _ROLE_APPROACH:  # only where fitted: older files stay readable as written
            gmm = getattr(self, name)
            if gmm is not None:
                out[name] = gmm.to_dict()
        return out

    def z_table(self, name: str, output_dims: Sequence[int], z_max: float) -> TabulatedConditional:
        """The table over ``z`` in ``[-1, z_max]`` of the GMM ``name`` (piecewise if fitted so)."""
        return TabulatedConditional(
            getattr(self, name), output_dims, -1.0, z_max,
            approach=getattr(self, f"{name}_approach"),
        )  # fmt: skip

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "RoleModel") -> RoleModel:
        """Inverse of :meth:`to_dict`; ConfigError naming the key on bad content."""
        _check_keys(where, data, (*_ROLE_DIMS, *_ROLE_LIMITS), tuple(_ROLE_APPROACH))
        kwargs: dict[str, Any] = {}
        for name in (*_ROLE_DIMS, *(k for k in _ROLE_APPROACH if k in data)):
            try:
                kwargs[name] = GaussianMixtureModel.from_dict(data[name])
            except ConfigError as exc:
                raise ConfigError(f"{where}.{name}: {exc}") from None
        kwargs.update({name: data[name] for name in _ROLE_LIMITS})
        return cls(**kwargs)


@dataclass(frozen=True, eq=False)
class FluidModel:
    """The learned coupled dynamical systems of both roles (seed 000 V-A), as plain arrays.

    The file (:meth:`to_json`, :func:`load_fluid_model`) is one JSON object:
    ``"format": "handoverkit/fluid-model"``, ``"version": 1``, ``"giver"`` and
    ``"receiver"`` (each six GMMs as ``{"weights": [K], "means": [K][D],
    "covariances": [K][D][D]}`` under the names of :class:`RoleModel`, plus its
    four bounds and, where fitted, its approach-branch GMMs), the constants
    below by name and ``"info"``. Nothing is pickled; floats are written with
    ``repr`` precision, so a round trip predicts identically. Build the
    evaluation objects with :meth:`giver_ds` and :meth:`receiver_ds`.

    Attributes:
        giver: the giver's systems (its attractor over ``alpha_g``).
        receiver: the receiver's systems (its attractor over ``z``).
        z_max_m: top of the tabulated ``z`` domain ``[-1, z_max_m]`` (the largest
            ``z`` in the demonstrations), m.
        alpha_full, alpha_zero: the load shares of :func:`z_of`,
            ``0 < alpha_zero < alpha_full <= 1``.
        rho_arm_per_s, rho_angular_per_s, rho_grip_per_s: convergence rates
            of the Lyapunov correction near the attractor, 1/s, > 0.
        floor_fraction: the correction's guaranteed inward speed saturates at
            this fraction of the role's bound (``v_max_mps``...), in ``(0, 1]``.
        gain_factor: no system moves faster than ``gain_factor * rho`` times
            its distance to the attractor, >= 1.
        info: provenance (number of demos, seed, samples per GMM...), plain JSON values.

    Raises:
        ConfigError: a field out of range.
    """

    giver: RoleModel
    receiver: RoleModel
    z_max_m: float  # m
    alpha_full: float = ALPHA_FULL
    alpha_zero: float = ALPHA_ZERO
    rho_arm_per_s: float = RHO_ARM  # 1/s
    rho_angular_per_s: float = RHO_ANGULAR  # 1/s
    rho_grip_per_s: float = RHO_GRIP  # 1/s
    floor_fraction: float = FLOOR_FRACTION  # of each speed bound
    gain_factor: float = GAIN_FACTOR  # of each rho
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("giver", "receiver"):
            if not isinstance(getattr(self, name), RoleModel):
                raise ConfigError(
                    f"FluidModel.{name}: expected a RoleModel, got {type(getattr(self, name))}"
                )
        if self.giver.attractor_approach is not None:
            raise ConfigError(
                "FluidModel.giver.attractor_approach: expected None (the giver's attractor is "
                "over alpha_g, not z)"
            )
        for name in (
            "z_max_m",
            "rho_arm_per_s",
            "rho_angular_per_s",
            "rho_grip_per_s",
            "floor_fraction",
            "gain_factor",
        ):
            _positive("FluidModel", name, getattr(self, name))
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("alpha_full", "alpha_zero"):
            _positive("FluidModel", name, getattr(self, name))
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.floor_fraction > 1.0:
            raise ConfigError(
                "FluidModel.floor_fraction: expected a value in (0, 1], got "
                f"{self.floor_fraction!r}"
            )
        if self.gain_factor < 1.0:
            raise ConfigError(
                f"FluidModel.gain_factor: expected a value >= 1, got {self.gain_factor!r}"
            )
        if not self.alpha_zero < self.alpha_full <= 1.0:
            raise ConfigError(
                "FluidModel: expected 0 < alpha_zero < alpha_full <= 1, got "
                f"alpha_zero={self.alpha_zero!r}, alpha_full={self.alpha_full!r}"
            )
        if not isinstance(self.info, Mapping):
            raise ConfigError(f"FluidModel.info: expected a mapping, got {type(self.info)}")
        try:
            info = json.loads(json.dumps(dict(self.info), allow_nan=False))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"FluidModel.info: expected plain JSON values ({exc})") from None
        object.__setattr__(self, "info", info)

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and floats tagged with :data:`FLUID_MODEL_FORMAT` and its version."""
        return {
            "format": FLUID_MODEL_FORMAT,
            "version": FLUID_MODEL_VERSION,
            "giver": self.giver.to_dict(),
            "receiver": self.receiver.to_dict(),
            "z_max_m": self.z_max_m,
            "alpha_full": self.alpha_full,
            "alpha_zero": self.alpha_zero,
            "rho_arm_per_s": self.rho_arm_per_s,
            "rho_angular_per_s": self.rho_angular_per_s,
            "rho_grip_per_s": self.rho_grip_per_s,
            "floor_fraction": self.floor_fraction,
            "gain_factor": self.gain_factor,
            "info": dict(self.info),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FluidModel:
        """Inverse of :meth:`to_dict`.

        Raises:
            ConfigError: missing or unknown keys, another format or version, bad values.
        """
        keys = (
            "format",
            "version",
            "giver",
            "receiver",
            "z_max_m",
            "alpha_full",
            "alpha_zero",
            "rho_arm_per_s",
            "rho_angular_per_s",
            "rho_grip_per_s",
            "floor_fraction",
            "gain_factor",
            "info",
        )
        _check_keys("FluidModel", data, keys)
        if data["format"] != FLUID_MODEL_FORMAT or data["version"] != FLUID_MODEL_VERSION:
            raise ConfigError(
                f"FluidModel: expected format {FLUID_MODEL_FORMAT!r} version "
                f"{FLUID_MODEL_VERSION}, got {data['format']!r} version {data['version']!r}"
            )
        kwargs = {k: data[k] for k in keys[4:]}
        return cls(
            giver=RoleModel.from_dict(data["giver"], "FluidModel.giver"),
            receiver=RoleModel.from_dict(data["receiver"], "FluidModel.receiver"),
            **kwargs,
        )

    def to_json(self) -> str:
        """The model as JSON text (floats written exactly; a round trip is lossless)."""
        return json.dumps(self.to_dict(), allow_nan=False) + "\n"

    @classmethod
    def from_json(cls, text: str, where: str = "fluid model") -> FluidModel:
        """Inverse of :meth:`to_json`.

        Raises:
            FileFormatError: not JSON, or not a valid fluid model (says what and ``where``).
        """
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, TypeError) as exc:
            raise FileFormatError(f"{where}: not a JSON fluid-model file ({exc})") from None
        try:
            return cls.from_dict(data)
        except (ConfigError, InputError, TypeError, ValueError) as exc:
            raise FileFormatError(f"{where}: not a valid fluid model: {exc}") from None

    def giver_ds(self, *, compiled: bool | None = None) -> GiverDS:
        """The giver's evaluation object (tables and packed GMRs built once)."""
        return GiverDS(self, compiled=compiled)

    def receiver_ds(self, *, compiled: bool | None = None) -> ReceiverDS:
        """The receiver's evaluation object."""
        return ReceiverDS(self, compiled=compiled)


def load_fluid_model(path: str | os.PathLike[str]) -> FluidModel:
    """Read a model written by :func:`handoverkit.learning.fluid.save_fluid_model`.

    Raises:
        MissingFileError: no file at ``path``.
        FileFormatError: not UTF-8 JSON, or not a valid fluid model.
    """
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"load_fluid_model: no fluid-model file {str(p)!r}")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"{str(p)!r}: not a UTF-8 text file ({exc})") from None
    return FluidModel.from_json(text, repr(str(p)))


def _positive(owner: str, name: str, value: object) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0.0):  # type: ignore[arg-type, operator]
        raise ConfigError(f"{owner}.{name}: expected a finite number > 0, got {value!r}")


def _check_keys(
    owner: str, data: object, required: Sequence[str], optional: Sequence[str] = ()
) -> None:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{owner}: expected a mapping, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    unknown = sorted(set(data) - set(required) - set(optional))
    if missing or unknown:
        also = f" (optional {list(optional)})" if optional else ""
        raise ConfigError(
            f"{owner}: expected keys {list(required)}{also}; missing {missing}, unknown {unknown}"
        )


# --------------------------------------------------------------------------- evaluation


def _finite(where: str, name: str, v: object) -> float:
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{where}: {name} expected a number, got {v!r}") from None
    if not -math.inf < x < math.inf:  # NaN fails too
        raise InputError(f"{where}: {name} expected a finite number, got {x!r}")
    return x


def _three(where: str, name: str, v: object) -> tuple[float, float, float]:
    try:
        a, b, c = v.tolist() if isinstance(v, np.ndarray) else v  # type: ignore[misc]
        return float(a), float(b), float(c)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {name} expected 3 numbers, got {v!r}") from None


def _four(where: str, name: str, v: object) -> tuple[float, float, float, float]:
    try:
        a, b, c, d = v.tolist() if isinstance(v, np.ndarray) else v  # type: ignore[misc]
        return float(a), float(b), float(c), float(d)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {name} expected 4 numbers (w, x, y, z), got {v!r}") from None


def _quat_of_rotvec(gx: float, gy: float, gz: float) -> tuple[float, float, float, float]:
    n = math.sqrt(gx * gx + gy * gy + gz * gz)
    h = 0.5 * n
    s = math.sin(h) / n if n > 1e-8 else 0.5 - n * n / 48.0
    return math.cos(h), s * gx, s * gy, s * gz


def _rotation_error(q_rel: object, g: tuple[float, ...], where: str) -> tuple[float, float, float]:
    """``rotvec(q_rel conj(exp(g / 2)))``, the short way; InputError for a bad ``q_rel``."""
    w, x, y, z = _four(where, "q_rel", q_rel)
    aw, ax, ay, az = _quat_of_rotvec(g[0], g[1], g[2])
    ok, e0, e1, e2 = quat_error_scalars(w, x, y, z, aw, ax, ay, az)
    if not ok:
        raise InputError(f"{where}: q_rel expected a finite unit quaternion, got {q_rel!r}")
    return e0, e1, e2


class ArmDS:
    """``p_dot = g'(s) s_dot + f(p - g(s))`` (seed 000 eq. 8 for the giver, eq. 9 for the receiver).

    The slow, readable path of one system (its own :class:`GMRConditional`);
    :meth:`GiverDS.step` and :meth:`ReceiverDS.step` compute the same, fused.

    Args:
        role: the role's model (its ``attractor`` and ``arm`` GMMs, ``v_max_mps``).
        lo, hi: the domain of ``s`` (``[0, 1]`` for ``alpha_g``, ``[-1, z_max]`` for ``z``).
        rho: convergence rate near the attractor, 1/s.
        floor_fraction: the guaranteed inward speed saturates at this fraction of ``v_max``.
        gain_factor: ``|f1| <= gain_factor * rho * |x~|``.
        anchor_hi: enforce ``g(hi) = 0`` (the giver's ``g_g(1) = p_g,ho``).
    """

    def __init__(
        self,
        role: RoleModel,
        lo: float,
        hi: float,
        rho: float,
        floor_fraction: float,
        gain_factor: float,
        *,
        anchor_hi: bool,
    ) -> None:
        self.attractor_table = (
            TabulatedConditional(role.attractor, [1, 2, 3], lo, hi, anchor_hi=anchor_hi)
            if role.attractor_approach is None
            else role.z_table("attractor", [1, 2, 3], hi)
        )
        """``g(s)`` tabulated (:class:`TabulatedConditional`)."""
        self.f = role.arm.conditional([0, 1, 2], [3, 4, 5])
        """The raw GMR of the error dynamics ``E[p_dot - g'(s) s_dot | x~]``."""
        self.f_at_zero = self.f.predict(np.zeros(3))
        """``GMR(0)``, subtracted so that the attractor is a fixed point."""
        self.rho = float(rho)
        self.v_max = role.v_max_mps
        self.floor = float(floor_fraction) * role.v_max_mps
        """Speed (m/s) at which the guaranteed inward speed saturates."""
        self.gain = float(gain_factor) * self.rho
        """Largest speed per unit distance to the attractor, 1/s."""
        self._limit2 = self.f.x_limit**2

    def attractor(self, s: float) -> np.ndarray:
        """``g(s)``, m, ``(3,)``."""
        return np.array(self.attractor_table(s)[0])

    def velocity(
        self, p_rel: Sequence[float] | np.ndarray, s: float, s_dot: float = 0.0
    ) -> np.ndarray:
        """The stabilised ``p_dot``, m/s, world axes, ``(3,)``.

        Args:
            p_rel: position relative to the handover position, m, ``(3,)``.
            s: the master value (``alpha_g`` or ``z``).
            s_dot: its rate (0: the attractor is still; eq. 8-9 as written).

        Raises:
            InputError: a bad position or a non-finite ``s``, ``s_dot``.
        """
        px, py, pz = _three("ArmDS.velocity", "p_rel", p_rel)
        sd = _finite("ArmDS.velocity", "s_dot", s_dot)
        (gx, gy, gz), (dx, dy, dz) = self.attractor_table(s)
        x0, x1, x2 = px - gx, py - gy, pz - gz
        if not x0 * x0 + x1 * x1 + x2 * x2 <= self._limit2:
            raise InputError(f"ArmDS.velocity: expected a finite position, got {p_rel!r}")
        f0, f1, f2 = (self.f.predict(np.array([x0, x1, x2])) - self.f_at_zero).tolist()
        c0, c1, c2 = _corrected3(x0, x1, x2, f0, f1, f2, self.rho, self.floor, self.gain)
        return np.array(_bounded3(dx * sd + c0, dy * sd + c1, dz * sd + c2, self.v_max))


class AngularDS:
    """``omega = omega_att + f_o(e)``, ``e = rotvec(q_rel conj(q_att(z)))``, ``q_att = exp(g_o/2)``.

    ``omega`` is the angular velocity of ``q_rel = q_ho^-1 q`` (the world
    angular velocity in the handover frame); ``omega_world = R(q_ho) omega``.
    ``omega_att = J_l(g_o(z)) g_o'(z) z_dot``.

    Args:
        role: the role's model (``orientation``, ``angular``, ``w_max_radps``).
        z_max: top of the ``z`` domain.
        rho: convergence rate near the attractor, 1/s.
        floor_fraction, gain_factor: as for :class:`ArmDS`, of ``w_max``.
    """

    def __init__(
        self, role: RoleModel, z_max: float, rho: float, floor_fraction: float, gain_factor: float
    ) -> None:
        self.attractor_table = role.z_table("orientation", [1, 2, 3], z_max)
        """``g_o(z)``, the attractor's rotation vector, tabulated."""
        self.f = role.angular.conditional([0, 1, 2], [3, 4, 5])
        """The raw GMR ``E[omega - omega_att | e]``."""
        self.f_at_zero = self.f.predict(np.zeros(3))
        self.rho = float(rho)
        self.w_max = role.w_max_radps
        self.floor = float(floor_fraction) * role.w_max_radps
        self.gain = float(gain_factor) * self.rho

    def attractor(self, z: float) -> np.ndarray:
        """``g_o(z)``, rotation vector, rad, ``(3,)``."""
        return np.array(self.attractor_table(z)[0])

    def attractor_quat(self, z: float) -> np.ndarray:
        """``q_att = exp(g_o(z) / 2)``, ``(w, x, y, z)``."""
        return np.array(_quat_of_rotvec(*self.attractor_table(z)[0]))

    def error(self, q_rel: Sequence[float] | np.ndarray, z: float) -> np.ndarray:
        """``e``, the rotation vector from the attractor to ``q_rel``, rad, ``(3,)``."""
        return np.array(_rotation_error(q_rel, self.attractor_table(z)[0], "AngularDS.error"))

    def angular_velocity(
        self, q_rel: Sequence[float] | np.ndarray, z: float, z_dot: float = 0.0
    ) -> np.ndarray:
        """The stabilised ``omega``, rad/s, handover frame, ``(3,)``.

        Raises:
            InputError: a non-unit or non-finite ``q_rel``, a non-finite ``z``, ``z_dot``.
        """
        zd = _finite("AngularDS.angular_velocity", "z_dot", z_dot)
        g, dg = self.attractor_table(z)
        e0, e1, e2 = _rotation_error(q_rel, g, "AngularDS.angular_velocity")
        f0, f1, f2 = (self.f.predict(np.array([e0, e1, e2])) - self.f_at_zero).tolist()
        c0, c1, c2 = _corrected3(e0, e1, e2, f0, f1, f2, self.rho, self.floor, self.gain)
        a0, a1, a2 = _jl3(g[0], g[1], g[2], dg[0] * zd, dg[1] * zd, dg[2] * zd)
        return np.array(_bounded3(a0 + c0, a1 + c1, a2 + c2, self.w_max))


class GripDS:
    """``u_dot = g_h'(z) z_dot + f_h(u - g_h(z))`` (seed 000 eq. 10).

    Args:
        role: the role's model (``grip_attractor``, ``grip``, the grip bounds).
        z_max: top of the ``z`` domain.
        rho: convergence rate near the attractor, 1/s.
        floor_fraction, gain_factor: as for :class:`ArmDS`, of ``grip_rate_max_Nps``.
    """

    def __init__(
        self, role: RoleModel, z_max: float, rho: float, floor_fraction: float, gain_factor: float
    ) -> None:
        self.attractor_table = role.z_table("grip_attractor", [1], z_max)
        """``E[u | z]`` tabulated (before the clip to ``[0, grip_max_N]``)."""
        self.f = role.grip.conditional([0], [1])
        """The raw GMR ``E[u_dot - g_h'(z) z_dot | u~]``."""
        self.f_at_zero = float(self.f.predict(np.zeros(1))[0])
        self.rho = float(rho)
        self.rate_max = role.grip_rate_max_Nps
        self.floor = float(floor_fraction) * role.grip_rate_max_Nps
        self.gain = float(gain_factor) * self.rho
        self.grip_max = role.grip_max_N

    def _target(self, z: float) -> tuple[float, float]:
        """``(g_h(z), g_h'(z))`` with the clip to ``[0, grip_max]`` (slope 0 where clipped)."""
        (u,), (du,) = self.attractor_table._at(z)
        if u <= 0.0:
            return 0.0, 0.0
        if u >= self.grip_max:
            return self.grip_max, 0.0
        return u, du

    def target(self, z: float) -> float:
        """``g_h(z)``, the grip force the role converges to at ``z``, N, in ``[0, grip_max_N]``.

        Raises:
            InputError: a non-finite ``z``.
        """
        return self._target(_finite("GripDS.target", "z", z))[0]

    def rate(self, grip_N: float, z: float, z_dot: float = 0.0) -> float:
        """The stabilised ``u_dot``, N/s, at grip force ``grip_N`` (N), ``z`` and ``z_dot``.

        Raises:
            InputError: a non-finite grip, ``z`` or ``z_dot``.
        """
        u = _finite("GripDS.rate", "grip_N", grip_N)
        zd = _finite("GripDS.rate", "z_dot", z_dot)
        target, slope = self._target(_finite("GripDS.rate", "z", z))
        x = u - target
        if not abs(x) <= self.f.x_limit:
            raise InputError(f"GripDS.rate: grip_N expected a plausible force, got {grip_N!r}")
        f = float(self.f.predict(np.array([x]))[0]) - self.f_at_zero
        return _bounded1(
            slope * zd + _corrected1(x, f, self.rho, self.floor, self.gain), self.rate_max
        )


def _unpack(
    sums: list[float], slots: tuple[int, ...]
) -> tuple[float, float, float, float, float, float, float]:
    """``f_arm`` (3), ``f_angular`` (3), ``f_grip`` (1) from a :class:`GMRStack`'s sums."""
    i0, i1, i2, d0, d1, d2 = slots
    inv = 1.0 / sums[d0]
    f0, f1, f2 = sums[i0] * inv, sums[i0 + 1] * inv, sums[i0 + 2] * inv
    inv = 1.0 / sums[d1]
    return f0, f1, f2, sums[i1] * inv, sums[i1 + 1] * inv, sums[i1 + 2] * inv, sums[i2] / sums[d2]


class FluidTick(NamedTuple):
    """One role's desired motion and grip at one tick."""

    v: np.ndarray
    """Desired linear velocity, m/s, world axes, ``(3,)``."""
    omega: np.ndarray
    """Desired angular velocity of ``q_rel``, rad/s, handover frame, ``(3,)``
    (``omega_world = R(q_ho) omega``)."""
    grip_rate: float
    """``u_dot``, N/s (0 when no grip force was given)."""
    grip_target: float
    """``g_h(z)``, N: the grip force the DS converges to at this ``z``."""
    z: float
    """The auxiliary variable used."""
    z_dot: float
    """Its rate used for the feed-forward (the giver's: from its own ``v`` and ``alpha_dot``)."""


class _RoleDS:
    """The arm, angular and grip systems of one role, with a fused tick (:meth:`_tick`).

    The tick is :meth:`_tick_reference` in Python floats, or, when the
    :class:`GMRStack` is compiled, the same in one call of
    :func:`_role_tick_kernel`.
    """

    _where = "RoleDS"

    def __init__(
        self, model: FluidModel, role: RoleModel, arm: ArmDS, compiled: bool | None
    ) -> None:
        self.model = model
        self.arm = arm
        """The arm system alone (:class:`ArmDS`)."""
        self.angular = AngularDS(
            role, model.z_max_m, model.rho_angular_per_s, model.floor_fraction, model.gain_factor
        )
        """The angular system alone (:class:`AngularDS`)."""
        self.grip = GripDS(
            role, model.z_max_m, model.rho_grip_per_s, model.floor_fraction, model.gain_factor
        )
        """The grip system alone (:class:`GripDS`)."""
        self.stack = GMRStack(
            [
                (role.arm, [0, 1, 2], [3, 4, 5]),
                (role.angular, [0, 1, 2], [3, 4, 5]),
                (role.grip, [0], [1]),
            ],
            compiled=compiled,
        )
        """``f_arm``, ``f_angular``, ``f_grip`` in one packed product."""
        w, di = self.stack._width, self.stack._di
        self._slots = (di, w + di, 2 * w + di, *self.stack._dens)  # where each f's sums are
        # GMR(0) of each, by the tick's own arithmetic, so that f(0) - GMR(0) is exactly 0
        f_zero = _unpack(self.stack._sums((0.0,) * 7 + (1.0,)), self._slots)
        self._a0, self._a1, self._a2, self._w0, self._w1, self._w2, self._u0 = f_zero
        self._limit2 = self.stack.x_limit**2
        self._x_limit = self.stack.x_limit
        self._g_arm = arm.attractor_table
        self._g_rot = self.angular.attractor_table
        self._rho_v, self._floor_v, self._gain_v, self._v_max = (
            arm.rho,
            arm.floor,
            arm.gain,
            arm.v_max,
        )
        ang = self.angular
        self._rho_w, self._floor_w, self._gain_w, self._w_max = (
            ang.rho,
            ang.floor,
            ang.gain,
            ang.w_max,
        )
        self._rho_u, self._floor_u, self._gain_u = self.grip.rho, self.grip.floor, self.grip.gain
        self._u_dot_max = self.grip.rate_max
        self._alpha_full, self._alpha_zero = model.alpha_full, model.alpha_zero
        self.compiled = self.stack.compiled
        """Whether the tick runs as one numba kernel (:func:`_role_tick_kernel`)."""
        if self.compiled:
            self._kernel_params, self._kernel_at = _pack_role_tick(self)

    def _tick(
        self,
        px: float,
        py: float,
        pz: float,
        q_rel: object,
        s: float,
        s_dot: float,
        z: float,
        z_dot: float | None,
        grip_N: float | None,
    ) -> FluidTick:
        """The fused evaluation: ``s`` the arm's master value, ``z`` for angular and grip.

        ``z_dot=None`` (the giver) computes ``z_dot`` from the arm's own velocity.
        Compiled: one call of :func:`_role_tick_kernel`; a ``q_rel`` or ``grip_N``
        that is not numbers, or any input the kernel refuses, runs
        :meth:`_tick_reference` instead, which raises its error.
        """
        if self.compiled:
            try:
                qw, qx, qy, qz = _four(self._where, "q_rel", q_rel)
                g = 0.0 if grip_N is None else float(grip_N)
            except (InputError, TypeError, ValueError):
                return self._tick_reference(px, py, pz, q_rel, s, s_dot, z, z_dot, grip_N)
            query = (
                px, py, pz, qw, qx, qy, qz, s, s_dot, z,
                0.0 if z_dot is None else z_dot, g, 0.0 if grip_N is None else 1.0,
            )  # fmt: skip
            code, v0, v1, v2, w0, w1, w2, u_dot, target, zd = _role_tick_kernel(
                query,
                self._kernel_params,
                self._kernel_at,
                self.stack._compact,
                self.stack._comp_model,
                self.stack._log_norm,
            )
            if code == 0:
                return FluidTick(
                    np.array((v0, v1, v2)), np.array((w0, w1, w2)), u_dot, target, z, zd
                )
        return self._tick_reference(px, py, pz, q_rel, s, s_dot, z, z_dot, grip_N)

    def _tick_reference(
        self,
        px: float,
        py: float,
        pz: float,
        q_rel: object,
        s: float,
        s_dot: float,
        z: float,
        z_dot: float | None,
        grip_N: float | None,
    ) -> FluidTick:
        """:meth:`_tick` in Python floats (the GMR sums through :class:`GMRStack`)."""
        (gx, gy, gz), (dgx, dgy, dgz) = self._g_arm._at(s)
        x0, x1, x2 = px - gx, py - gy, pz - gz
        if not x0 * x0 + x1 * x1 + x2 * x2 <= self._limit2:  # NaN and overflow fail
            raise InputError(f"{self._where}: expected a finite position, got {(px, py, pz)}")
        g_o, dg_o = self._g_rot._at(z)
        e0, e1, e2 = _rotation_error(q_rel, g_o, self._where)
        target, slope_u = self.grip._target(z)
        if grip_N is None:
            xu = 0.0
        else:
            xu = _finite(self._where, "grip_N", grip_N) - target
            if not abs(xu) <= self._x_limit:
                raise InputError(f"{self._where}: grip_N expected a plausible force, got {grip_N}")
        f0, f1, f2, w0, w1, w2, fu = _unpack(
            self.stack._sums((x0, x1, x2, e0, e1, e2, xu, 1.0)), self._slots
        )
        c0, c1, c2 = _corrected3(
            x0,
            x1,
            x2,
            f0 - self._a0,
            f1 - self._a1,
            f2 - self._a2,
            self._rho_v,
            self._floor_v,
            self._gain_v,
        )
        v0, v1, v2 = _bounded3(dgx * s_dot + c0, dgy * s_dot + c1, dgz * s_dot + c2, self._v_max)
        if z_dot is None:
            z_dot = _z_dot(px, py, pz, v0, v1, v2, s, s_dot, self._alpha_full, self._alpha_zero)
        c0, c1, c2 = _corrected3(
            e0,
            e1,
            e2,
            w0 - self._w0,
            w1 - self._w1,
            w2 - self._w2,
            self._rho_w,
            self._floor_w,
            self._gain_w,
        )
        a0, a1, a2 = _jl3(g_o[0], g_o[1], g_o[2], dg_o[0] * z_dot, dg_o[1] * z_dot, dg_o[2] * z_dot)
        omega = _bounded3(a0 + c0, a1 + c1, a2 + c2, self._w_max)
        if grip_N is None:
            u_dot = 0.0
        else:
            c = _corrected1(xu, fu - self._u0, self._rho_u, self._floor_u, self._gain_u)
            u_dot = _bounded1(slope_u * z_dot + c, self._u_dot_max)
        return FluidTick(np.array((v0, v1, v2)), np.array(omega), u_dot, target, z, z_dot)


# --------------------------------------------------------------------------- the compiled tick

# The tick's float helpers, compiled from the same source (their Python versions are the
# reference path's; without numba these are the Python functions themselves).
_corrected3_kernel = jit.njit(_corrected3)
_bounded3_kernel = jit.njit(_bounded3)
_corrected1_kernel = jit.njit(_corrected1)
_bounded1_kernel = jit.njit(_bounded1)
_jl3_kernel = jit.njit(_jl3)
_z_dot_kernel = jit.njit(_z_dot)
_quat_of_rotvec_kernel = jit.njit(_quat_of_rotvec)

TICK_LAYOUT = jit.Layout(
    params=(
        ("arm_table", ("n_arm",)),  # g(s), packed by _pack_table (m, m per unit of s)
        ("rot_table", ("n_rot",)),  # g_o(z), rad
        ("grip_table", ("n_grip",)),  # g_h(z) before its clip, N
        ("f_zero", (7,)),  # GMR(0) of f_arm (m/s), f_angular (rad/s), f_grip (N/s)
        ("arm_law", (4,)),  # rho (1/s), floor (m/s), gain (1/s), v_max (m/s)
        ("angular_law", (4,)),  # rho, floor (rad/s), gain, w_max (rad/s)
        ("grip_law", (5,)),  # rho, floor (N/s), gain, u_dot_max (N/s), grip_max (N)
        ("limits", (2,)),  # largest |x~|^2 (m^2) and |u~| (N) of a query
        ("z_law", (3,)),  # alpha_full, alpha_zero, 1 when z_dot comes from the arm (giver)
        ("stack", (1,)),  # the GMRStack's input width di
    ),
)  # fmt: skip
"""The packed ``params`` of :func:`_role_tick_kernel` (table sizes per model)."""

_ARM_TABLE, _ROT_TABLE, _GRIP_TABLE, _F_ZERO = map(
    TICK_LAYOUT.index, ("arm_table", "rot_table", "grip_table", "f_zero")
)
_ARM_LAW, _ANGULAR_LAW, _GRIP_LAW, _LIMITS, _Z_LAW, _STACK = map(
    TICK_LAYOUT.index, ("arm_law", "angular_law", "grip_law", "limits", "z_law", "stack")
)
_TABLE_HEAD = 5  # lo, hi, 1 / h, h, cells: then the values (cells + 1, d), the slopes (cells, d)


def _pack_table(table: TabulatedConditional) -> np.ndarray:
    """A table as :func:`_lookup_kernel` reads it (its grid, values and slopes)."""
    cells = table._last
    head = np.array((table.lo, table.hi, table._inv_h, table._step, float(cells)))
    return np.concatenate((head, table.values.ravel(), table.slopes.ravel()))


def _pack_role_tick(ds: _RoleDS) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's ``params`` and offsets ``at`` of one role's systems (both read-only)."""
    tables = [_pack_table(t) for t in (ds._g_arm, ds._g_rot, ds.grip.attractor_table)]
    sizes = {"n_arm": tables[0].size, "n_rot": tables[1].size, "n_grip": tables[2].size}
    at = TICK_LAYOUT.offsets(**sizes)
    params = np.zeros(TICK_LAYOUT.size("params", **sizes))
    pv = TICK_LAYOUT.views("params", params, at, **sizes)
    pv["arm_table"][...], pv["rot_table"][...], pv["grip_table"][...] = tables
    pv["f_zero"][...] = (ds._a0, ds._a1, ds._a2, ds._w0, ds._w1, ds._w2, ds._u0)
    pv["arm_law"][...] = (ds._rho_v, ds._floor_v, ds._gain_v, ds._v_max)
    pv["angular_law"][...] = (ds._rho_w, ds._floor_w, ds._gain_w, ds._w_max)
    pv["grip_law"][...] = (ds._rho_u, ds._floor_u, ds._gain_u, ds._u_dot_max, ds.grip.grip_max)
    pv["limits"][...] = (ds._limit2, ds._x_limit)
    pv["z_law"][...] = (ds._alpha_full, ds._alpha_zero, 1.0 if isinstance(ds, GiverDS) else 0.0)
    pv["stack"][...] = ds.stack._di
    for arr in (params, at):
        arr.flags.writeable = False
    return params, at


@jit.njit
def _lookup_kernel(
    params: np.ndarray, o: int, d: int, s: float
) -> tuple[float, float, float, float, float, float]:
    """:meth:`TabulatedConditional._at` of the table packed at ``params[o:]`` (``d`` 1 or 3).

    Returns the value and the slope, 3 floats each (padded with 0 when ``d`` is 1).
    """
    lo, hi, inv_h, step = params[o], params[o + 1], params[o + 2], params[o + 3]
    cells = int(params[o + 4])
    values = o + _TABLE_HEAD
    row, h, cell = cells, 0.0, -1  # held at an end: slope 0
    if not s >= hi:
        u = (s - lo) * inv_h
        if u <= 0.0:
            row = 0
        else:
            i = int(u)
            if i < cells:
                row, h, cell = i, (u - i) * step, i
    a = values + row * d
    if cell < 0:
        if d == 1:
            return params[a], 0.0, 0.0, 0.0, 0.0, 0.0
        return params[a], params[a + 1], params[a + 2], 0.0, 0.0, 0.0
    c = values + (cells + 1) * d + cell * d
    if d == 1:
        return params[a] + h * params[c], 0.0, 0.0, params[c], 0.0, 0.0
    return (
        params[a] + h * params[c],
        params[a + 1] + h * params[c + 1],
        params[a + 2] + h * params[c + 2],
        params[c],
        params[c + 1],
        params[c + 2],
    )


@jit.njit
def _role_tick_kernel(
    query: tuple[float, ...],
    params: np.ndarray,
    at: np.ndarray,
    compact: np.ndarray,
    comp_model: np.ndarray,
    log_norm: np.ndarray,
) -> tuple[int, float, float, float, float, float, float, float, float, float]:
    """:meth:`_RoleDS._tick_reference`, compiled: one role's whole tick in one call.

    Args:
        query: ``(px, py, pz, qw, qx, qy, qz, s, s_dot, z, z_dot, grip_N, has_grip)``
            (``z_dot`` unused when ``z_law`` says the arm gives it; ``grip_N``
            unused when ``has_grip`` is 0).
        params, at: the role's packed parameters (:data:`TICK_LAYOUT`, :func:`_pack_role_tick`).
        compact, comp_model, log_norm: the role's :class:`GMRStack` tables
            (:func:`_stack_sums_kernel`).

    Returns:
        ``(code, v (3), omega (3), u_dot, g_h(z), z_dot)``: ``code`` 0, or for a
        query the reference refuses (the rest then meaningless) 1 a position
        beyond the GMR's range, 2 a non-unit ``q_rel``, 3 a bad grip force.
    """
    px, py, pz, qw, qx, qy, qz, s, s_dot, z, z_dot, grip_N, has_grip = query
    p = params
    gx, gy, gz, dgx, dgy, dgz = _lookup_kernel(p, at[_ARM_TABLE], 3, s)
    x0, x1, x2 = px - gx, py - gy, pz - gz
    o_lim = at[_LIMITS]
    if not x0 * x0 + x1 * x1 + x2 * x2 <= p[o_lim]:  # NaN and overflow fail
        return 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    r0, r1, r2, dr0, dr1, dr2 = _lookup_kernel(p, at[_ROT_TABLE], 3, z)
    aw, ax, ay, az = _quat_of_rotvec_kernel(r0, r1, r2)
    ok, e0, e1, e2 = quat_error_scalars(qw, qx, qy, qz, aw, ax, ay, az)
    if not ok:
        return 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    o_gl = at[_GRIP_LAW]
    grip_max = p[o_gl + 4]
    u, _, _, du, _, _ = _lookup_kernel(p, at[_GRIP_TABLE], 1, z)
    if u <= 0.0:  # GripDS._target: the clip to [0, grip_max]
        target, slope_u = 0.0, 0.0
    elif u >= grip_max:
        target, slope_u = grip_max, 0.0
    else:
        target, slope_u = u, du
    xu = 0.0
    if has_grip != 0.0:
        if not -math.inf < grip_N < math.inf:
            return 3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        xu = grip_N - target
        if not abs(xu) <= p[o_lim + 1]:
            return 3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    v = np.empty(compact.shape[2])
    v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7] = x0, x1, x2, e0, e1, e2, xu, 1.0
    di = int(p[at[_STACK]])
    sums = _stack_sums_kernel(compact, comp_model, log_norm, di, v)
    w = compact.shape[1]  # _unpack
    inv = 1.0 / sums[w - 1]
    f0, f1, f2 = sums[di] * inv, sums[di + 1] * inv, sums[di + 2] * inv
    inv = 1.0 / sums[2 * w - 1]
    h0, h1, h2 = sums[w + di] * inv, sums[w + di + 1] * inv, sums[w + di + 2] * inv
    fu = sums[2 * w + di] / sums[3 * w - 1]
    o_f0, o_al, o_wl, o_z = at[_F_ZERO], at[_ARM_LAW], at[_ANGULAR_LAW], at[_Z_LAW]
    c0, c1, c2 = _corrected3_kernel(
        x0, x1, x2, f0 - p[o_f0], f1 - p[o_f0 + 1], f2 - p[o_f0 + 2],
        p[o_al], p[o_al + 1], p[o_al + 2],
    )  # fmt: skip
    v0, v1, v2 = _bounded3_kernel(dgx * s_dot + c0, dgy * s_dot + c1, dgz * s_dot + c2, p[o_al + 3])
    if p[o_z + 2] != 0.0:
        z_dot = _z_dot_kernel(px, py, pz, v0, v1, v2, s, s_dot, p[o_z], p[o_z + 1])
    c0, c1, c2 = _corrected3_kernel(
        e0, e1, e2, h0 - p[o_f0 + 3], h1 - p[o_f0 + 4], h2 - p[o_f0 + 5],
        p[o_wl], p[o_wl + 1], p[o_wl + 2],
    )  # fmt: skip
    a0, a1, a2 = _jl3_kernel(r0, r1, r2, dr0 * z_dot, dr1 * z_dot, dr2 * z_dot)
    w0, w1, w2 = _bounded3_kernel(a0 + c0, a1 + c1, a2 + c2, p[o_wl + 3])
    u_dot = 0.0
    if has_grip != 0.0:
        c = _corrected1_kernel(xu, fu - p[o_f0 + 6], p[o_gl], p[o_gl + 1], p[o_gl + 2])
        u_dot = _bounded1_kernel(slope_u * z_dot + c, p[o_gl + 3])
    return 0, v0, v1, v2, w0, w1, w2, u_dot, target, z_dot


def _warm_up_role_tick() -> None:
    """Compile the kernel for the argument types a :class:`_RoleDS` passes (read-only tables)."""
    table = np.zeros(_TABLE_HEAD + 1 * 3)  # one node, no cell: held everywhere
    sizes = {"n_arm": table.size, "n_rot": table.size, "n_grip": _TABLE_HEAD + 1}
    at = TICK_LAYOUT.offsets(**sizes)
    params = np.zeros(TICK_LAYOUT.size("params", **sizes))
    params[at[_LIMITS] : at[_LIMITS] + 2] = 1.0
    params[at[_STACK]] = 3.0
    compact = np.zeros((3, 7, 8))
    compact[:, 6, 7] = 1.0  # each denominator 1
    comp_model, log_norm = np.arange(3, dtype=np.int64), np.zeros(3)
    for arr in (params, at, compact, comp_model, log_norm):
        arr.flags.writeable = False
    query = (0.0,) * 3 + (1.0,) + (0.0,) * 9
    _role_tick_kernel(query, params, at, compact, comp_model, log_norm)


jit.on_warm_up(_warm_up_role_tick)


class GiverDS(_RoleDS):
    """The giver's systems: arm over ``alpha_g`` (eq. 8), angular and grip over ``z``.

    Build once (tables and packed GMRs: some milliseconds), then call
    :meth:`step` every tick. ``z`` is computed from the giver's own position
    and load share (:func:`z_of` with the model's ``alpha_full``,
    ``alpha_zero``), ``z_dot`` from its position, the arm's velocity of this
    tick and ``alpha_dot_g`` (:func:`z_dot_of`).

    Args:
        model: the learned model.
        compiled: run the tick as one numba kernel (``None``:
            :data:`handoverkit.jit.ENABLED`; the Python tick with the numpy
            GMR sums is its reference).

    Raises:
        ConfigError: ``model`` is not a FluidModel.
    """

    _where = "GiverDS.step"

    def __init__(self, model: FluidModel, *, compiled: bool | None = None) -> None:
        if not isinstance(model, FluidModel):
            raise ConfigError(f"GiverDS: expected a FluidModel, got {type(model).__name__}")
        arm = ArmDS(
            model.giver,
            0.0,
            1.0,
            model.rho_arm_per_s,
            model.floor_fraction,
            model.gain_factor,
            anchor_hi=True,
        )
        super().__init__(model, model.giver, arm, compiled)

    def step(
        self,
        p_rel: Sequence[float] | np.ndarray,
        q_rel: Sequence[float] | np.ndarray,
        alpha_g: float,
        grip_N: float | None = None,
        *,
        alpha_dot_g: float = 0.0,
    ) -> FluidTick:
        """Desired twist and grip rate of the giver at one tick.

        Args:
            p_rel: hand position relative to the handover position, m, world axes, ``(3,)``.
            q_rel: hand orientation relative to the handover orientation,
                ``q_ho^-1 q``, unit ``(w, x, y, z)``.
            alpha_g: the giver's load share (the master signal); clipped to
                ``[0, 1]`` for ``z`` and held at the table's ends for ``g_g``.
            grip_N: the current (commanded) grip force, N; ``None`` skips the
                grip DS (``grip_rate`` 0; ``grip_target`` is still given).
            alpha_dot_g: the load share's rate, 1/s, for the feed-forward
                (0: eq. 8 as written; the arm then lags its moving attractor).

        Raises:
            InputError: a position or quaternion of the wrong length, anything
                not finite, a non-unit quaternion.
        """
        px, py, pz = _three(self._where, "p_rel", p_rel)
        a = _finite(self._where, "alpha_g", alpha_g)
        ad = _finite(self._where, "alpha_dot_g", alpha_dot_g)
        d2 = px * px + py * py + pz * pz
        if not d2 <= self._limit2:
            raise InputError(f"{self._where}: p_rel expected finite values, got {p_rel!r}")
        z = _z(math.sqrt(d2), a, self._alpha_full, self._alpha_zero)
        return self._tick(px, py, pz, q_rel, a, ad, z, None, grip_N)

    def twist(
        self,
        p_rel: Sequence[float] | np.ndarray,
        q_rel: Sequence[float] | np.ndarray,
        alpha_g: float,
        *,
        alpha_dot_g: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(v, omega)`` of :meth:`step` (m/s world axes, rad/s handover frame)."""
        tick = self.step(p_rel, q_rel, alpha_g, alpha_dot_g=alpha_dot_g)
        return tick.v, tick.omega


class ReceiverDS(_RoleDS):
    """The receiver's systems, all slaves of ``z`` (eq. 9, 10 and the angular motion).

    The controller computes ``z`` and ``z_dot`` from the tracked giver hand
    relative to the giver's (predicted) handover position, its velocity and
    the giver's load share (:func:`z_of`, :func:`z_dot_of`; for a robot
    receiver ``alpha_g = 1 - alpha_r`` while both hold).

    Args:
        model: the learned model.
        compiled: as for :class:`GiverDS`.

    Raises:
        ConfigError: ``model`` is not a FluidModel.
    """

    _where = "ReceiverDS.step"

    def __init__(self, model: FluidModel, *, compiled: bool | None = None) -> None:
        if not isinstance(model, FluidModel):
            raise ConfigError(f"ReceiverDS: expected a FluidModel, got {type(model).__name__}")
        arm = ArmDS(
            model.receiver,
            -1.0,
            model.z_max_m,
            model.rho_arm_per_s,
            model.floor_fraction,
            model.gain_factor,
            anchor_hi=False,
        )
        super().__init__(model, model.receiver, arm, compiled)

    def step(
        self,
        p_rel: Sequence[float] | np.ndarray,
        q_rel: Sequence[float] | np.ndarray,
        z: float,
        grip_N: float | None = None,
        *,
        z_dot: float = 0.0,
    ) -> FluidTick:
        """Desired twist and grip rate of the receiver at one tick.

        Args:
            p_rel: hand position relative to the receiver's handover position, m, ``(3,)``.
            q_rel: hand orientation relative to its handover orientation, unit ``(w, x, y, z)``.
            z: the auxiliary variable (:func:`z_of` of the giver); held at the
                tables' ends outside ``[-1, z_max_m]``.
            grip_N: the current grip force, N, or ``None`` (as for :meth:`GiverDS.step`).
            z_dot: the rate of ``z`` (:func:`z_dot_of`) for the feed-forward
                (0: eq. 9-10 as written; the receiver then lags the giver).

        Raises:
            InputError: bad lengths, anything not finite, a non-unit quaternion.
        """
        px, py, pz = _three(self._where, "p_rel", p_rel)
        zf = _finite(self._where, "z", z)
        zd = _finite(self._where, "z_dot", z_dot)
        return self._tick(px, py, pz, q_rel, zf, zd, zf, zd, grip_N)

    def twist(
        self,
        p_rel: Sequence[float] | np.ndarray,
        q_rel: Sequence[float] | np.ndarray,
        z: float,
        *,
        z_dot: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(v, omega)`` of :meth:`step`."""
        tick = self.step(p_rel, q_rel, z, z_dot=z_dot)
        return tick.v, tick.omega
