"""The compiled twin of :meth:`handoverkit.motion.dmp.CartesianDMP.step`.

:func:`dmp_step` advances one Cartesian DMP (seed 001 eq. 5-11) by ``dt`` with
the arithmetic of the stepper's float loop, operation for operation: the same
inner steps (``n = ceil(dt / h_max)`` of length ``h = dt / n`` when ``dt >
h_max``), semi-implicit Euler on ``(z, p)`` and ``(eta, q)``, the exponential
map of eq. 10 followed by a renormalisation, the phase multiplied by
``exp(-alpha_s h / tau)`` per inner step, and ``quat_log``'s ``(pi, 0, 0)``
where ``g * conj(q) = (-1, 0, 0, 0)``. It then writes the new pose and the
twist ``[v; omega] = [z; eta] / tau`` into an output vector, so that reading
them costs no list or array building. It allocates nothing and raises nothing.

**Inputs.** Packed, as :data:`LAYOUT` says (see :class:`handoverkit.jit.Layout`;
``n`` is the number of basis functions per dimension):

* ``state``: ``p (3)`` m, ``z (3)`` m/s times ``tau``, ``q (4)`` ``(w, x, y, z)``,
  ``eta (3)`` rad/s times ``tau``, the phase ``s`` and the time ``t`` s since the
  reset; advanced in place. :class:`~handoverkit.motion.dmp.CartesianDMP` keeps
  its state here on both paths;
* ``params``: the goal ``goal_p (3)``, ``goal_q (4)``, the diagonals of eq. 6
  and 11's ``A`` (``amp_p``, ``amp_o``), the weights ``w_p``, ``w_o`` ``(3, n)``,
  the basis centres ``c_i`` and ``1 / (2 sigma_i^2)`` ``(n)``, the gains
  ``alpha_z``, ``beta_z``, ``alpha_s``, ``tau`` s, and the longest inner step
  ``h_max = MAX_STEP_FACTOR tau / alpha_z`` s;
* ``at``: where each field of the three vectors starts;
* ``out``: ``pose (7)`` ``[x, y, z, qw, qx, qy, qz]`` and ``twist (6)``, written.
"""

from __future__ import annotations

import math

import numpy as np

from handoverkit import jit
from handoverkit.spatial import SMALL_ANGLE

LAYOUT = jit.Layout(
    state=(
        ("p", (3,)), ("z", (3,)), ("q", (4,)), ("eta", (3,)), ("s", ()), ("t", ()),
    ),
    params=(
        ("goal_p", (3,)), ("goal_q", (4,)), ("amp_p", (3,)), ("amp_o", (3,)),
        ("w_p", (3, "n")), ("w_o", (3, "n")), ("centres", ("n",)), ("inv_two_var", ("n",)),
        ("alpha_z", ()), ("beta_z", ()), ("alpha_s", ()), ("tau", ()), ("h_max", ()),
    ),
    out=(("pose", (7,)), ("twist", (6,))),
)  # fmt: skip
"""The one layout of :func:`dmp_step`'s packed ``state``, ``params`` and ``out``."""

# Positions in ``at`` of every field (compile-time constants in the kernel).
_P, _Z, _Q, _ETA, _S, _T = map(LAYOUT.index, ("p", "z", "q", "eta", "s", "t"))
_GP, _GQ, _AP, _AO, _WP, _WO, _C, _INV = map(
    LAYOUT.index, ("goal_p", "goal_q", "amp_p", "amp_o", "w_p", "w_o", "centres", "inv_two_var")
)
_AZ, _BZ, _AS, _TAU, _HMAX = map(LAYOUT.index, ("alpha_z", "beta_z", "alpha_s", "tau", "h_max"))
_POSE, _TWIST = map(LAYOUT.index, ("pose", "twist"))


@jit.njit
def dmp_step(
    state: np.ndarray, params: np.ndarray, at: np.ndarray, dt_s: float, out: np.ndarray
) -> None:
    """``CartesianDMP.step(dt_s)`` on the packed vectors; see the module docstring.

    Args:
        state: :data:`LAYOUT`'s ``state``, advanced in place.
        params: :data:`LAYOUT`'s ``params``.
        at: where each field starts (``LAYOUT.offsets(n=N)``).
        dt_s: step, s, finite and > 0 (the caller checks).
        out: :data:`LAYOUT`'s ``out``: the new pose and twist.
    """
    n_basis = at[_INV] - at[_C]  # the fields are (n,) each, one after the other
    oc, oinv, owp, owo = at[_C], at[_INV], at[_WP], at[_WO]
    az, bz = params[at[_AZ]], params[at[_BZ]]
    tau = params[at[_TAU]]
    h_max = params[at[_HMAX]]
    n = 1 if dt_s <= h_max else math.ceil(dt_s / h_max)
    h = dt_s / n
    k = h / tau
    decay = math.exp(-params[at[_AS]] * h / tau)
    op, oz, oq, oe = at[_P], at[_Z], at[_Q], at[_ETA]
    p0, p1, p2 = state[op], state[op + 1], state[op + 2]
    z0, z1, z2 = state[oz], state[oz + 1], state[oz + 2]
    qw, qx, qy, qz = state[oq], state[oq + 1], state[oq + 2], state[oq + 3]
    e0, e1, e2 = state[oe], state[oe + 1], state[oe + 2]
    s = state[at[_S]]
    ogp, ogq, oap, oao = at[_GP], at[_GQ], at[_AP], at[_AO]
    gx, gy, gz = params[ogp], params[ogp + 1], params[ogp + 2]
    gqw, gqx, gqy, gqz = params[ogq], params[ogq + 1], params[ogq + 2], params[ogq + 3]
    apx, apy, apz = params[oap], params[oap + 1], params[oap + 2]
    aox, aoy, aoz = params[oao], params[oao + 1], params[oao + 2]
    for _ in range(n):
        # eq. 9 and 8: psi_i(s), then s / sum(psi) * sum(psi_i w_mi), summed in order
        psi_sum = 0.0
        fp0 = fp1 = fp2 = fo0 = fo1 = fo2 = 0.0
        for i in range(n_basis):
            d = s - params[oc + i]
            psi = math.exp(-params[oinv + i] * d * d)
            psi_sum += psi
            fp0 += psi * params[owp + i]
            fp1 += psi * params[owp + n_basis + i]
            fp2 += psi * params[owp + 2 * n_basis + i]
            fo0 += psi * params[owo + i]
            fo1 += psi * params[owo + n_basis + i]
            fo2 += psi * params[owo + 2 * n_basis + i]
        sn = s / psi_sum
        # eq. 6 and 5, semi-implicit Euler
        z0 = z0 + k * (az * (bz * (gx - p0) - z0) + apx * sn * fp0)
        z1 = z1 + k * (az * (bz * (gy - p1) - z1) + apy * sn * fp1)
        z2 = z2 + k * (az * (bz * (gz - p2) - z2) + apz * sn * fp2)
        p0, p1, p2 = p0 + k * z0, p1 + k * z1, p2 + k * z2
        # eq. 11: e = 2 log(g * conj(q)) (quat_log: half-angle, no short-way flip)
        ew = gqw * qw + gqx * qx + gqy * qy + gqz * qz
        ex = -gqw * qx + gqx * qw - gqy * qz + gqz * qy
        ey = -gqw * qy + gqx * qz + gqy * qw - gqz * qx
        ez = -gqw * qz - gqx * qy + gqy * qx + gqz * qw
        f = _two_log_factor(ex, ey, ez, ew)
        if f != f:  # g * conj(q) = (-1, 0, 0, 0): quat_log's (pi, 0, 0)
            ex, ey, ez, f = 1.0, 0.0, 0.0, 2.0 * math.pi
        e0 = e0 + k * (az * (bz * f * ex - e0) + aox * sn * fo0)
        e1 = e1 + k * (az * (bz * f * ey - e1) + aoy * sn * fo1)
        e2 = e2 + k * (az * (bz * f * ez - e2) + aoz * sn * fo2)
        # eq. 10: q = exp(h / (2 tau) eta) * q, as spatial.integrate_quat
        hh2 = 0.5 * h
        vx, vy, vz = hh2 * (e0 / tau), hh2 * (e1 / tau), hh2 * (e2 / tau)
        nv = math.sqrt(vx * vx + vy * vy + vz * vz)
        sv = math.sin(nv) / nv if nv >= SMALL_ANGLE else 1.0 - nv * nv / 6.0
        w1, x1, y1, z1_ = math.cos(nv), sv * vx, sv * vy, sv * vz
        w = w1 * qw - x1 * qx - y1 * qy - z1_ * qz
        x = w1 * qx + x1 * qw + y1 * qz - z1_ * qy
        y = w1 * qy - x1 * qz + y1 * qw + z1_ * qx
        zz = w1 * qz + x1 * qy - y1 * qx + z1_ * qw
        inv = 1.0 / math.sqrt(w * w + x * x + y * y + zz * zz)
        qw, qx, qy, qz = w * inv, x * inv, y * inv, zz * inv
        s = s * decay
    state[op], state[op + 1], state[op + 2] = p0, p1, p2
    state[oz], state[oz + 1], state[oz + 2] = z0, z1, z2
    state[oq], state[oq + 1], state[oq + 2], state[oq + 3] = qw, qx, qy, qz
    state[oe], state[oe + 1], state[oe + 2] = e0, e1, e2
    state[at[_S]] = s
    state[at[_T]] += dt_s
    write_pose_twist(state, at, tau, out)


@jit.njit
def write_pose_twist(state: np.ndarray, at: np.ndarray, tau: float, out: np.ndarray) -> None:
    """``out``'s ``pose = [p; q]`` and ``twist = [z; eta] / tau`` from ``state``."""
    op, oq, oz, oe = at[_P], at[_Q], at[_Z], at[_ETA]
    opose, otw = at[_POSE], at[_TWIST]
    for i in range(3):
        out[opose + i] = state[op + i]
        out[otw + i] = state[oz + i] / tau
        out[otw + 3 + i] = state[oe + i] / tau
    for i in range(4):
        out[opose + 3 + i] = state[oq + i]


@jit.njit
def _two_log_factor(x: float, y: float, z: float, w: float) -> float:
    """``2 atan2(|u|, w) / |u|``: ``2 quat_log(q) = factor * u`` (NaN for ``(-1, 0, 0, 0)``).

    The twin of ``handoverkit.motion.dmp._two_log_factor``.
    """
    n = math.sqrt(x * x + y * y + z * z)
    if n >= SMALL_ANGLE:
        return 2.0 * math.atan2(n, w) / n
    if w > 0.0:
        return 2.0 / w
    if n > 0.0:
        return 2.0 * math.atan2(n, w) / n
    return math.nan


_ready = False


def ready() -> None:
    """Compile (or load) the kernel once per process, then freeze its types.

    One specialisation: C-contiguous, writeable float64 vectors, an int64
    ``at`` and a float ``dt_s``, what :class:`~handoverkit.motion.dmp.CartesianDMP`
    passes. After that an argument of another type (a strided or read-only
    ``out``) raises ``TypeError`` at the call instead of compiling inside the
    1 kHz loop; the stepper then runs its reference.
    """
    global _ready
    if _ready:
        return
    n = 10
    at = LAYOUT.offsets(n=n)
    state = np.zeros(LAYOUT.size("state", n=n))
    params = np.zeros(LAYOUT.size("params", n=n))
    sv = LAYOUT.views("state", state, at, n=n)
    pv = LAYOUT.views("params", params, at, n=n)
    sv["q"][0] = sv["s"][...] = 1.0
    pv["goal_q"][0] = 1.0
    pv["centres"][:] = np.linspace(1.0, 0.1, n)
    pv["inv_two_var"][:] = 1.0
    for name, value in (("alpha_z", 48.0), ("beta_z", 12.0), ("alpha_s", 2.0), ("tau", 1.0)):
        pv[name][...] = value
    pv["h_max"][...] = 0.5 / 48.0
    out = np.zeros(LAYOUT.size("out", n=n))
    dmp_step(state, params, at, 0.001, out)
    write_pose_twist(state, at, 1.0, out)
    for fn in (dmp_step, write_pose_twist):
        if hasattr(fn, "disable_compile"):  # a numba dispatcher, not the function
            fn.disable_compile()
    _ready = True


jit.on_warm_up(ready)
