"""The compiled twin of :func:`handoverkit.control.impedance.cartesian_impedance_torque`.

:func:`impedance_tick` computes, for one tick, what the numpy reference
computes: the posture torque, ``Lambda``'s diagonal and the null-space
projection, the damping, the wrench, ``J^T`` of it, the bias, the torque
clip and the rate limit; and, as :class:`~handoverkit.control.impedance.ImpedanceController`
does after the reference, it stores the posture target (first tick) and the
last torque. It allocates nothing and raises nothing: on any input the
reference would reject, or that the kernel does not handle (a negative
stiffness or damping, a non-unit quaternion, a mass matrix that is not
positive definite, a non-finite result), it returns :data:`FALLBACK`, having
stored nothing, and the caller runs the reference, which computes the same
torque or raises the error that names the input.

**Inputs.** Packed, as :data:`LAYOUT` says (see :class:`handoverkit.jit.Layout`):

* ``state``: the arm's state ``J (6, n), twist (6), p (3), q (4), bias (n),
  M (n, n), q_joints (n), dq (n)``, float64. When the controller is handed
  views of one buffer (``Arm.read_state``'s :class:`~handoverkit.sim.arm.ArmState`)
  that buffer is the vector, so nothing is copied; ``M`` absent: no mass
  matrix; ``q_joints`` and ``dq`` absent: no posture task;
* ``params``: the controller's vector: gains and limits, the posture target
  and last torque it keeps between ticks, the last tick's damping and
  ``Lambda_ii``, and the kernel's scratch;
* ``at``: where each field of both starts (``-1``: absent, e.g. no torque limits);
* ``command``: the command's six arrays as the :class:`~handoverkit.party.Command`
  holds them, in the order of :data:`COMMAND` (a damping of size 0: the
  default rule). A tuple, not a packed vector: copying 28 numbers into a
  buffer costs more (1-3 us in numpy) than the tuple's dispatch (under 0.5 us);
* ``tau``: the output ``(n,)``.

**Arithmetic.** Where the reference solves the KKT system ``[[M, J^T], [J,
-eps I]]`` with LAPACK (LU with pivoting), the kernel takes the Schur
complement through two Cholesky factorisations, ``M = L L^T`` and ``A = J
M^-1 J^T + eps I = Y^T Y + eps I`` with ``Y = L^-1 J^T``:

* ``Lambda = A^-1``, whose diagonal is the column sums of squares of ``L_A^-1``;
* ``mu = Jbar^T tau_0 = A^-1 J M^-1 tau_0 = A^-1 Y^T (L^-1 tau_0)``.

Both are the reference's quantities (its lower-right block of the inverse
is ``-Lambda``, its multiplier is ``mu``), equal to rounding.
"""

from __future__ import annotations

import math

import numpy as np

from handoverkit import jit
from handoverkit.spatial import quat_error_scalars

FALLBACK = 0
"""Kernel status: run the numpy reference (bad or unusual input)."""
IMPEDANCE = 1
"""Kernel status: done, some stiffness was non-zero (``mode_ == "impedance"``)."""
VELOCITY = 2
"""Kernel status: done, zero stiffness on every axis (``mode_ == "velocity"``)."""

LAYOUT = jit.Layout(
    state=(
        ("J", (6, "n")), ("twist", (6,)), ("p", (3,)), ("q", (4,)), ("bias", ("n",)),
        ("M", ("n", "n")), ("q_joints", ("n",)), ("dq", ("n",)),
    ),
    params=(
        # gains and limits (d_null < 0: 2 zeta sqrt(k_null M_jj); dtau <= 0: no rate limit)
        ("zeta", ()), ("eps", ()), ("k_null", ()), ("d_null", ()), ("dtau", ()),
        ("kv", (6,)), ("tau_lim", ("n",)),
        # kept between ticks (flags 0 or 1)
        ("has_q_null", ()), ("q_null", ("n",)), ("has_prev", ()), ("tau_prev", ("n",)),
        # the last tick's damping and Lambda_ii (NaN without M)
        ("D", (6,)), ("lam", (6,)),
        # scratch: L (M's Cholesky factor, lower), Y = L^-1 J^T, A = J M^-1 J^T + eps I
        # and then its factor, W = L_A^-1, dinv and ainv the factors' inverse diagonals
        ("L", ("n", "n")), ("tau0", ("n",)), ("z", ("n",)), ("dinv", ("n",)), ("Y", ("n", 6)),
        ("A", (6, 6)), ("W", (6, 6)), ("r", (6,)), ("mu", (6,)), ("w", (6,)), ("e", (6,)),
        ("ainv", (6,)),
    ),
)  # fmt: skip
"""The one layout of the kernel's packed inputs (``state`` and ``params``)."""

COMMAND = (
    "stiffness", "damping", "wrench_ff", "twist_target", "p_world_target", "q_world_target",
)  # fmt: skip
"""The :class:`~handoverkit.party.Command` fields of the ``command`` tuple, in order."""

# Positions in ``at`` of the fields the kernel reads (compile-time constants).
_J, _TWIST, _P, _Q, _BIAS, _M, _QJ, _DQ = map(
    LAYOUT.index, ("J", "twist", "p", "q", "bias", "M", "q_joints", "dq")
)
_ZETA, _EPS, _KN, _DN, _DTAU, _KV, _LIM = map(
    LAYOUT.index, ("zeta", "eps", "k_null", "d_null", "dtau", "kv", "tau_lim")
)
_HAS_QN, _QN, _HAS_PREV, _PREV, _D, _LAM = map(
    LAYOUT.index, ("has_q_null", "q_null", "has_prev", "tau_prev", "D", "lam")
)
_L, _TAU0, _Z, _DINV, _Y, _A, _W, _R, _MU, _WR, _E, _AINV = map(
    LAYOUT.index, ("L", "tau0", "z", "dinv", "Y", "A", "W", "r", "mu", "w", "e", "ainv")
)


@jit.njit
def impedance_tick(
    state: np.ndarray,
    params: np.ndarray,
    at: np.ndarray,
    command: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    tau: np.ndarray,
) -> int:
    """One tick of ``ImpedanceController.torque``; see the module docstring.

    Writes ``tau`` and ``params``'s outputs and scratch; when done, also the
    posture target (on its first tick: ``q_joints``) and the last torque (rate
    limit on).

    Returns:
        :data:`IMPEDANCE` or :data:`VELOCITY` when done, :data:`FALLBACK`
        otherwise (``tau`` and the outputs are then meaningless).
    """
    n = tau.shape[0]
    K, D_cmd, wrench_ff, twist_d, p_d, q_d = command
    if K.shape[0] != 6 or wrench_ff.shape[0] != 6 or twist_d.shape[0] != 6:
        return FALLBACK
    has_d = D_cmd.shape[0] > 0
    if has_d and D_cmd.shape[0] != 6:
        return FALLBACK
    stiff = False
    for i in range(6):
        if not K[i] >= 0.0:  # negative or NaN
            return FALLBACK
        if K[i] != 0.0:
            stiff = True
        if has_d and not D_cmd[i] >= 0.0:
            return FALLBACK
    if stiff and (p_d.shape[0] != 3 or q_d.shape[0] != 4):
        return FALLBACK

    oJ, ob, oM = at[_J], at[_BIAS], at[_M]  # J[c, j] = state[oJ + c n + j]
    has_m = oM >= 0
    posture = at[_QJ] >= 0 and at[_DQ] >= 0
    zeta, eps = params[at[_ZETA]], params[at[_EPS]]
    k_null, d_null = params[at[_KN]], params[at[_DN]]
    has_q_null = params[at[_HAS_QN]] > 0.0  # else the target is q_joints (its first tick)
    oL, otau0, oz, odinv, oY = at[_L], at[_TAU0], at[_Z], at[_DINV], at[_Y]
    oA, oW, o_r, omu = at[_A], at[_W], at[_R], at[_MU]
    ow, oe, oainv = at[_WR], at[_E], at[_AINV]
    oD, olam = at[_D], at[_LAM]
    P = params

    # ---- posture torque tau_0 = k (q_null - q) - d dq
    if posture:
        oq, odq = at[_QJ], at[_DQ]
        for j in range(n):
            if d_null >= 0.0:
                d = d_null
            elif has_m:
                d = 2.0 * zeta * math.sqrt(k_null * state[oM + j * n + j])
            else:
                d = 2.0 * zeta * math.sqrt(k_null * 1.0)
            q_null = P[at[_QN] + j] if has_q_null else state[oq + j]
            P[otau0 + j] = k_null * (q_null - state[oq + j]) - d * state[odq + j]

    # ---- Lambda's diagonal and mu = Jbar^T tau_0 (with M), or the static projector.
    # Innermost loops run over independent entries (rows of 6), not along sums.
    for i in range(36):
        P[oA + i] = 0.0
    for i in range(6):
        P[omu + i] = 0.0
        P[o_r + i] = 0.0
    if has_m:
        if not _cholesky(state, oM, n, P, oL, odinv):
            return FALLBACK
        for j in range(n):  # Y = L^-1 J^T, row by row
            y = oY + j * 6
            for c in range(6):
                P[y + c] = state[oJ + c * n + j]
            for m in range(j):
                lm = P[oL + j * n + m]
                for c in range(6):
                    P[y + c] -= lm * P[oY + m * 6 + c]
            for c in range(6):
                P[y + c] *= P[odinv + j]
        for j in range(n):  # A = Y^T Y (lower triangle)
            for a in range(6):
                ya = P[oY + j * 6 + a]
                for b in range(a + 1):
                    P[oA + a * 6 + b] += ya * P[oY + j * 6 + b]
        if posture:
            for j in range(n):  # z = L^-1 tau_0
                s = P[otau0 + j]
                for m in range(j):
                    s -= P[oL + j * n + m] * P[oz + m]
                P[oz + j] = s * P[odinv + j]
            for j in range(n):  # r = Y^T z = J M^-1 tau_0
                for a in range(6):
                    P[o_r + a] += P[oY + j * 6 + a] * P[oz + j]
    elif posture:
        for j in range(n):  # A = J J^T (lower triangle), r = J tau_0
            for a in range(6):
                ja = state[oJ + a * n + j]
                P[o_r + a] += ja * P[otau0 + j]
                for b in range(a + 1):
                    P[oA + a * 6 + b] += ja * state[oJ + b * n + j]
    if has_m or posture:
        for a in range(6):
            P[oA + a * 6 + a] += eps
        if not _cholesky(P, oA, 6, P, oA, oainv):  # in place: reads only what is left
            return FALLBACK
    if posture:  # mu = A^-1 r
        for a in range(6):
            s = P[o_r + a]
            for b in range(a):
                s -= P[oA + a * 6 + b] * P[omu + b]
            P[omu + a] = s * P[oainv + a]
        for a in range(5, -1, -1):
            s = P[omu + a]
            for b in range(a + 1, 6):
                s -= P[oA + b * 6 + a] * P[omu + b]
            P[omu + a] = s * P[oainv + a]
    if has_m:  # diag(A^-1): column sums of squares of W = L_A^-1 (lower), row by row
        for i in range(36):
            P[oW + i] = 0.0
        for a in range(6):
            P[oW + a * 6 + a] = 1.0
            for b in range(a):
                lb = P[oA + a * 6 + b]
                for c in range(b + 1):
                    P[oW + a * 6 + c] -= lb * P[oW + b * 6 + c]
            for c in range(a + 1):
                P[oW + a * 6 + c] *= P[oainv + a]
        for c in range(6):
            P[olam + c] = 0.0
        for a in range(6):
            for c in range(a + 1):
                P[olam + c] += P[oW + a * 6 + c] * P[oW + a * 6 + c]
    else:
        for c in range(6):
            P[olam + c] = math.nan

    # ---- damping: the command's, or 2 zeta sqrt(K Lambda_ii), or kv where K = 0
    okv = at[_KV]
    for i in range(6):
        if has_d:
            P[oD + i] = D_cmd[i]
        elif K[i] == 0.0:
            P[oD + i] = P[okv + i]
        else:
            P[oD + i] = math.sqrt(K[i] * (P[olam + i] if has_m else 1.0)) * (2.0 * zeta)

    # ---- wrench and torque
    otw = at[_TWIST]
    for i in range(6):
        P[ow + i] = P[oD + i] * (twist_d[i] - state[otw + i]) + wrench_ff[i]
    if stiff:
        if at[_P] < 0 or at[_Q] < 0 or not _pose_error(state, at[_P], at[_Q], p_d, q_d, P, oe):
            return FALLBACK
        for i in range(6):
            P[ow + i] += K[i] * P[oe + i]
    if has_m and posture:
        for i in range(6):
            P[ow + i] -= P[omu + i]  # N^T tau_0 = tau_0 - J^T mu
    for j in range(n):
        tau[j] = 0.0
        P[oz + j] = 0.0
    for i in range(6):  # J^T w (and J^T mu for the static projector)
        wi, mi = P[ow + i], P[omu + i]
        for j in range(n):
            jij = state[oJ + i * n + j]
            tau[j] += jij * wi
            P[oz + j] += jij * mi
    total = 0.0
    for j in range(n):
        s = tau[j] + state[ob + j]
        if posture:
            if has_m:
                s += P[otau0 + j]
            else:  # static projector: tau_0 - J^T (J J^T + eps I)^-1 J tau_0
                s += P[otau0 + j] - P[oz + j]
        tau[j] = s
        total += s * s
    if not math.isfinite(total):
        return FALLBACK

    # ---- limits
    olim = at[_LIM]
    if olim >= 0:
        for j in range(n):
            tau[j] = min(max(tau[j], -P[olim + j]), P[olim + j])
    dtau = P[at[_DTAU]]
    oprev = at[_PREV]
    if dtau > 0.0 and P[at[_HAS_PREV]] > 0.0:
        for j in range(n):
            step = min(max(tau[j] - P[oprev + j], -dtau), dtau)
            tau[j] = P[oprev + j] + step

    # ---- what the controller keeps
    if dtau > 0.0:
        for j in range(n):
            P[oprev + j] = tau[j]
        P[at[_HAS_PREV]] = 1.0
    if posture and not has_q_null:
        for j in range(n):
            P[at[_QN] + j] = state[at[_QJ] + j]
        P[at[_HAS_QN]] = 1.0
    return IMPEDANCE if stiff else VELOCITY


@jit.njit
def _cholesky(S: np.ndarray, so: int, n: int, L: np.ndarray, lo: int, dinv_at: int) -> bool:
    """``S = L L^T`` for the ``(n, n)`` block at ``S[so:]`` (row-major), into ``L[lo:]``.

    ``1 / L_jj`` goes to ``L[dinv_at + j]``. ``L`` may be ``S`` at the same
    offset: entry ``(j, k)`` is read before it is written and never again.
    Returns ``False`` when ``S`` is not positive definite (or not finite).
    """
    for j in range(n):
        for k in range(j + 1):
            s = S[so + j * n + k]
            for m in range(k):
                s -= L[lo + j * n + m] * L[lo + k * n + m]
            if k < j:
                L[lo + j * n + k] = s * L[dinv_at + k]
            elif s > 0.0:
                d = math.sqrt(s)
                L[lo + j * n + j] = d
                L[dinv_at + j] = 1.0 / d
            else:  # not positive definite, or NaN
                return False
    return True


@jit.njit
def _pose_error(
    state: np.ndarray, op: int, oq: int, p_d: np.ndarray, q_d: np.ndarray, e: np.ndarray, oe: int
) -> bool:
    """``e[oe:oe+6] = [p_d - p; quat_error(q_d, q)]``; ``False`` when a quaternion is not unit."""
    ok, ex, ey, ez = quat_error_scalars(
        q_d[0], q_d[1], q_d[2], q_d[3], state[oq], state[oq + 1], state[oq + 2], state[oq + 3]
    )
    if not ok:
        return False
    for i in range(3):
        e[oe + i] = p_d[i] - state[op + i]
    e[oe + 3] = ex
    e[oe + 4] = ey
    e[oe + 5] = ez
    return True


_ready = False


def ready() -> None:
    """Compile (or load) the kernel once per process, then freeze its types.

    It gets one specialisation, ``state`` and the command's arrays typed
    "float64, 1-D, any layout, read-only": every float64 vector, C-contiguous
    and writeable or not, converts to that at the call (at no measurable
    cost). After that the dispatcher compiles nothing new: an argument of
    another type (a list, integers, a wrong rank) raises ``TypeError`` at the
    call, and the controller runs its numpy reference instead. So nothing
    compiles inside the 1 kHz loop. The first process after an install
    compiles for about 6 s; later ones load from numba's cache in well under
    a second.
    """
    global _ready
    if _ready:
        return
    n = 7
    at = LAYOUT.offsets(n=n)
    state = np.zeros(LAYOUT.size("state", n=n))
    views = LAYOUT.views("state", state, at, n=n)
    views["J"][:, :6] = np.eye(6)
    views["q"][0] = 1.0
    views["M"][...] = np.eye(n)
    params = np.zeros(LAYOUT.size("params", n=n))
    params[at[_ZETA]] = 1.0
    v6, v3, qu = np.zeros(6), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    a = _any_layout
    command = (a(v6), a(v6), a(v6), a(v6), a(v3), a(qu))
    impedance_tick(a(state), params, at, command, np.empty(n))
    if hasattr(impedance_tick, "disable_compile"):  # a numba dispatcher, not the function
        impedance_tick.disable_compile()
    _ready = True


def _any_layout(a: np.ndarray) -> np.ndarray:
    """A read-only, strided copy of the vector ``a`` (numba types it "any layout, read-only")."""
    wide = np.zeros(2 * a.shape[0])
    out = wide[::2]
    out[...] = a
    out.flags.writeable = False
    return out


jit.on_warm_up(ready)
