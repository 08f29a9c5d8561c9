"""The compiled impedance law of :class:`~handoverkit.control.impedance.ImpedanceController`.

One kernel (:func:`_law`) computes what ``ImpedanceController.torque``'s numpy
reference computes for one tick: the posture torque, ``Lambda``'s diagonal and
the null-space projection, the damping, the wrench, ``J^T`` of it, the bias,
the torque clip and the rate limit. It allocates nothing and raises nothing:
on any input the reference would reject, or that the kernel does not handle
(a wrong shape, a negative stiffness or damping, a non-unit quaternion, a mass
matrix that is not positive definite, a non-finite result), it returns
:data:`FALLBACK` and the caller runs the reference, which computes the same
torque or raises the error that names the input. A fallback stores no
posture target and no last torque; the damping and ``Lambda_ii`` it may have
written are written again by the reference, which computes them first too.

Where the reference solves the KKT system ``[[M, J^T], [J, -eps I]]`` with
LAPACK (LU with pivoting), the kernel takes the Schur complement through two
Cholesky factorisations, ``M = L L^T`` and ``A = J M^-1 J^T + eps I = Y^T Y + eps
I`` with ``Y = L^-1 J^T``:

* ``Lambda = A^-1``, whose diagonal is the column sums of squares of ``L_A^-1``;
* ``mu = Jbar^T tau_0 = A^-1 J M^-1 tau_0 = A^-1 Y^T (L^-1 tau_0)``.

Both are the same quantities as the KKT solve's (its lower-right block of the
inverse is ``-Lambda``, its multiplier is ``mu``), equal to rounding.

In the 1 kHz loop the cost of a call is mostly numba's dispatch, a few hundred
ns per array argument when the caches are cold, so the controller keeps its
gains, outputs, posture target, last torque and scratch in one buffer
(``ctrl``, layout below).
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


@jit.njit
def _law(
    J: np.ndarray,
    twist: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    bias: np.ndarray,
    M: np.ndarray,
    q_joints: np.ndarray,
    dq: np.ndarray,
    K: np.ndarray,
    D_cmd: np.ndarray,
    wrench_ff: np.ndarray,
    twist_d: np.ndarray,
    p_d: np.ndarray,
    q_d: np.ndarray,
    q_null: np.ndarray,
    kv: np.ndarray,
    tau_lim: np.ndarray,
    tau_prev: np.ndarray,
    zeta: float,
    eps: float,
    k_null: float,
    d_null: float,
    dtau: float,
    work: np.ndarray,
    tau: np.ndarray,
    D: np.ndarray,
    lam: np.ndarray,
) -> int:
    """One tick of the impedance law; see ``ImpedanceController.torque``.

    An optional input is "absent" when it has size 0 (the reference's ``None``).
    Writes only ``work``, ``tau``, ``D`` and ``lam``.

    Args:
        J: Jacobian ``(6, n)``.
        twist: measured twist ``(6,)``.
        p, q: end-effector position ``(3,)`` and quaternion ``(4,)`` (read only
            when some stiffness is non-zero).
        bias: ``(n,)``.
        M: mass matrix ``(n, n)`` or absent.
        q_joints, dq: joint state ``(n,)`` each, or both absent (no posture task).
        K: stiffness ``(6,)``.
        D_cmd: the command's damping ``(6,)``, or absent for the default rule.
        wrench_ff, twist_d: ``(6,)``.
        p_d, q_d: target position ``(3,)`` and quaternion ``(4,)``.
        q_null: posture target ``(n,)`` (``q_joints`` itself on the first tick).
        kv: the velocity gain ``(6,)`` of axes with zero stiffness.
        tau_lim: torque limits ``(n,)`` or absent.
        tau_prev: last torque ``(n,)`` or absent (no rate limit this tick).
        zeta: damping ratio.
        eps: regularisation of ``J M^-1 J^T`` (or ``J J^T``).
        k_null: posture stiffness.
        d_null: posture damping, or < 0 for ``2 zeta sqrt(k_null M_jj)``.
        dtau: largest torque change per tick, or <= 0 for no rate limit.
        work: scratch, at least ``n n + 9 n + 102`` floats.
        tau: output ``(n,)``, the torque after the limits.
        D: output ``(6,)``, the damping used.
        lam: output ``(6,)``, ``Lambda``'s diagonal (NaN without ``M``).

    Returns:
        :data:`IMPEDANCE` or :data:`VELOCITY` when done, :data:`FALLBACK` otherwise
        (the outputs are then meaningless).
    """
    # ---- shapes: anything unexpected goes to the reference, which names it
    if J.ndim != 2 or J.shape[0] != 6 or J.shape[1] < 1:
        return FALLBACK
    n = J.shape[1]
    if twist.shape[0] != 6 or bias.shape[0] != n or tau.shape[0] != n:
        return FALLBACK
    if K.shape[0] != 6 or wrench_ff.shape[0] != 6 or twist_d.shape[0] != 6:
        return FALLBACK
    if D.shape[0] != 6 or lam.shape[0] != 6 or kv.shape[0] != 6:
        return FALLBACK
    has_m = M.size > 0
    if has_m and (M.shape[0] != n or M.shape[1] != n):
        return FALLBACK
    posture = q_joints.size > 0
    if posture and (q_joints.shape[0] != n or dq.shape[0] != n or q_null.shape[0] != n):
        return FALLBACK
    has_d = D_cmd.size > 0
    if has_d and D_cmd.shape[0] != 6:
        return FALLBACK
    if tau_lim.size > 0 and tau_lim.shape[0] != n:
        return FALLBACK
    rate = dtau > 0.0 and tau_prev.size > 0
    if rate and tau_prev.shape[0] != n:
        return FALLBACK
    if work.shape[0] < n * n + 9 * n + 102:
        return FALLBACK
    stiff = False
    for i in range(6):
        if not K[i] >= 0.0:  # negative or NaN
            return FALLBACK
        if K[i] != 0.0:
            stiff = True
        if has_d and not D_cmd[i] >= 0.0:
            return FALLBACK
    if stiff and (p.shape[0] != 3 or q.shape[0] != 4 or p_d.shape[0] != 3 or q_d.shape[0] != 4):
        return FALLBACK

    # scratch layout (row-major matrices)
    L = work[: n * n]  # Cholesky factor of M, lower
    o = n * n
    tau0 = work[o : o + n]
    z = work[o + n : o + 2 * n]
    dinv = work[o + 2 * n : o + 3 * n]  # 1 / L_jj
    Y = work[o + 3 * n : o + 9 * n]  # L^-1 J^T, (n, 6)
    o += 9 * n
    A = work[o : o + 36]  # J M^-1 J^T + eps I (or J J^T + eps I), then its factor
    W = work[o + 36 : o + 72]  # L_A^-1
    r = work[o + 72 : o + 78]
    mu = work[o + 78 : o + 84]
    w = work[o + 84 : o + 90]
    e = work[o + 90 : o + 96]
    ainv = work[o + 96 : o + 102]  # 1 / (L_A)_aa

    # ---- posture torque tau_0 = k (q_null - q) - d dq
    if posture:
        for j in range(n):
            if d_null >= 0.0:
                d = d_null
            elif has_m:
                d = 2.0 * zeta * math.sqrt(k_null * M[j, j])
            else:
                d = 2.0 * zeta * math.sqrt(k_null * 1.0)
            tau0[j] = k_null * (q_null[j] - q_joints[j]) - d * dq[j]

    # ---- Lambda's diagonal and mu = Jbar^T tau_0 (with M), or the static projector.
    # Innermost loops run over independent entries (rows of 6), not along sums.
    for i in range(36):
        A[i] = 0.0
    for i in range(6):
        mu[i] = 0.0
        r[i] = 0.0
    if has_m:
        if not _cholesky(M, n, L, dinv):
            return FALLBACK
        for j in range(n):  # Y = L^-1 J^T, row by row
            for c in range(6):
                Y[j * 6 + c] = J[c, j]
            for m in range(j):
                lm = L[j * n + m]
                for c in range(6):
                    Y[j * 6 + c] -= lm * Y[m * 6 + c]
            for c in range(6):
                Y[j * 6 + c] *= dinv[j]
        for j in range(n):  # A = Y^T Y (lower triangle)
            for a in range(6):
                ya = Y[j * 6 + a]
                for b in range(a + 1):
                    A[a * 6 + b] += ya * Y[j * 6 + b]
        if posture:
            for j in range(n):  # z = L^-1 tau_0
                s = tau0[j]
                for m in range(j):
                    s -= L[j * n + m] * z[m]
                z[j] = s * dinv[j]
            for j in range(n):  # r = Y^T z = J M^-1 tau_0
                for a in range(6):
                    r[a] += Y[j * 6 + a] * z[j]
    elif posture:
        for j in range(n):  # A = J J^T (lower triangle), r = J tau_0
            for a in range(6):
                ja = J[a, j]
                r[a] += ja * tau0[j]
                for b in range(a + 1):
                    A[a * 6 + b] += ja * J[b, j]
    if has_m or posture:
        for a in range(6):
            A[a * 6 + a] += eps
        if not _cholesky(A.reshape(6, 6), 6, A, ainv):  # in place: reads only what is left
            return FALLBACK
    if posture:  # mu = A^-1 r
        for a in range(6):
            s = r[a]
            for b in range(a):
                s -= A[a * 6 + b] * mu[b]
            mu[a] = s * ainv[a]
        for a in range(5, -1, -1):
            s = mu[a]
            for b in range(a + 1, 6):
                s -= A[b * 6 + a] * mu[b]
            mu[a] = s * ainv[a]
    if has_m:  # diag(A^-1): column sums of squares of W = L_A^-1 (lower), row by row
        for i in range(36):
            W[i] = 0.0
        for a in range(6):
            W[a * 6 + a] = 1.0
            for b in range(a):
                lb = A[a * 6 + b]
                for c in range(b + 1):
                    W[a * 6 + c] -= lb * W[b * 6 + c]
            for c in range(a + 1):
                W[a * 6 + c] *= ainv[a]
        for c in range(6):
            lam[c] = 0.0
        for a in range(6):
            for c in range(a + 1):
                lam[c] += W[a * 6 + c] * W[a * 6 + c]
    else:
        for c in range(6):
            lam[c] = math.nan

    # ---- damping: the command's, or 2 zeta sqrt(K Lambda_ii), or kv where K = 0
    for i in range(6):
        if has_d:
            D[i] = D_cmd[i]
        elif K[i] == 0.0:
            D[i] = kv[i]
        else:
            D[i] = math.sqrt(K[i] * (lam[i] if has_m else 1.0)) * (2.0 * zeta)

    # ---- wrench and torque
    for i in range(6):
        w[i] = D[i] * (twist_d[i] - twist[i]) + wrench_ff[i]
    if stiff:
        if not _pose_error(p, q, p_d, q_d, e):
            return FALLBACK
        for i in range(6):
            w[i] += K[i] * e[i]
    if has_m and posture:
        for i in range(6):
            w[i] -= mu[i]  # N^T tau_0 = tau_0 - J^T mu
    for j in range(n):
        tau[j] = 0.0
        z[j] = 0.0
    for i in range(6):  # J^T w (and J^T mu for the static projector)
        wi, mi = w[i], mu[i]
        for j in range(n):
            tau[j] += J[i, j] * wi
            z[j] += J[i, j] * mi
    total = 0.0
    for j in range(n):
        s = tau[j] + bias[j]
        if posture:
            if has_m:
                s += tau0[j]
            else:  # static projector: tau_0 - J^T (J J^T + eps I)^-1 J tau_0
                s += tau0[j] - z[j]
        tau[j] = s
        total += s * s
    if not math.isfinite(total):
        return FALLBACK

    # ---- limits
    if tau_lim.size > 0:
        for j in range(n):
            tau[j] = min(max(tau[j], -tau_lim[j]), tau_lim[j])
    if rate:
        for j in range(n):
            step = min(max(tau[j] - tau_prev[j], -dtau), dtau)
            tau[j] = tau_prev[j] + step
    return IMPEDANCE if stiff else VELOCITY


# The controller's buffer ``ctrl`` (one array, so one argument): a head of
# scalars, flags, kv and the outputs; then tau_lim, q_null, tau_prev (n each)
# and the scratch of _law.
ZETA, EPS, K_NULL, D_NULL, DTAU, HAS_LIM, HAS_PREV, HAS_Q_NULL = range(8)
KV, OUT_D, OUT_LAM, TAIL = 8, 14, 20, 26


def ctrl_size(n: int) -> int:
    """Length of the controller buffer for ``n`` joints (see :func:`impedance_torque`)."""
    return TAIL + n * n + 12 * n + 102


@jit.njit
def impedance_torque(
    J: np.ndarray,
    twist: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    bias: np.ndarray,
    M: np.ndarray,
    q_joints: np.ndarray,
    dq: np.ndarray,
    K: np.ndarray,
    D_cmd: np.ndarray,
    wrench_ff: np.ndarray,
    twist_d: np.ndarray,
    p_d: np.ndarray,
    q_d: np.ndarray,
    ctrl: np.ndarray,
    tau: np.ndarray,
) -> int:
    """One tick of ``ImpedanceController.torque`` with the controller's state in ``ctrl``.

    Args:
        J, twist, p, q, bias, M, q_joints, dq: the arm's state (``M`` absent:
            size 0; ``q_joints`` and ``dq`` both absent: no posture task).
        K, D_cmd, wrench_ff, twist_d, p_d, q_d: the command's arrays
            (``D_cmd`` absent: the default damping).
        ctrl: the controller's buffer, :func:`ctrl_size` long: ``zeta, eps,
            k_null, d_null (< 0: critical), dtau (<= 0: no rate limit)`` and
            the flags "torque limits", "last torque known", "posture target
            known"; then ``kv (6)``, the outputs ``D (6)`` and ``Lambda_ii (6)``;
            then ``tau_lim, q_null, tau_prev (n each)`` and the scratch.
        tau: output ``(n,)``.

    Returns:
        :data:`IMPEDANCE`, :data:`VELOCITY` or :data:`FALLBACK` (see :func:`_law`).
        When done, the last torque (rate limit on) and the posture target (on
        its first tick) are stored in ``ctrl``.
    """
    n = tau.shape[0]
    if ctrl.shape[0] != TAIL + n * n + 12 * n + 102:  # ctrl_size(n)
        return FALLBACK
    lim = ctrl[TAIL : TAIL + n]
    q_null = ctrl[TAIL + n : TAIL + 2 * n]
    tau_prev = ctrl[TAIL + 2 * n : TAIL + 3 * n]
    has_q_null = ctrl[HAS_Q_NULL] > 0.0
    status = _law(
        J, twist, p, q, bias, M, q_joints, dq, K, D_cmd, wrench_ff, twist_d, p_d, q_d,
        q_null if has_q_null else q_joints, ctrl[KV : KV + 6],
        lim if ctrl[HAS_LIM] > 0.0 else lim[:0],
        tau_prev if ctrl[HAS_PREV] > 0.0 else tau_prev[:0],
        ctrl[ZETA], ctrl[EPS], ctrl[K_NULL], ctrl[D_NULL], ctrl[DTAU],
        ctrl[TAIL + 3 * n :], tau, ctrl[OUT_D : OUT_D + 6], ctrl[OUT_LAM : OUT_LAM + 6],
    )  # fmt: skip
    if status != FALLBACK:
        if ctrl[DTAU] > 0.0:
            for j in range(n):
                tau_prev[j] = tau[j]
            ctrl[HAS_PREV] = 1.0
        if q_joints.size > 0 and not has_q_null:
            for j in range(n):
                q_null[j] = q_joints[j]
            ctrl[HAS_Q_NULL] = 1.0
    return status


@jit.njit
def _cholesky(S: np.ndarray, n: int, L: np.ndarray, dinv: np.ndarray) -> bool:
    """``S = L L^T`` (``S`` ``(n, n)``, ``L`` row-major lower, ``dinv`` ``1 / L_jj``).

    ``L`` may share memory with ``S``: entry ``(j, k)`` is read before it is
    written and never again. Returns ``False`` when ``S`` is not positive
    definite (or not finite).
    """
    for j in range(n):
        for k in range(j + 1):
            s = S[j, k]
            for m in range(k):
                s -= L[j * n + m] * L[k * n + m]
            if k < j:
                L[j * n + k] = s * dinv[k]
            elif s > 0.0:
                d = math.sqrt(s)
                L[j * n + j] = d
                dinv[j] = 1.0 / d
            else:  # not positive definite, or NaN
                return False
    return True


@jit.njit
def _pose_error(
    p: np.ndarray, q: np.ndarray, p_d: np.ndarray, q_d: np.ndarray, e: np.ndarray
) -> bool:
    """``e = [p_d - p; quat_error(q_d, q)]``; ``False`` when a quaternion is not unit."""
    ok, ex, ey, ez = quat_error_scalars(q_d[0], q_d[1], q_d[2], q_d[3], q[0], q[1], q[2], q[3])
    if not ok:
        return False
    for i in range(3):
        e[i] = p_d[i] - p[i]
    e[3] = ex
    e[4] = ey
    e[5] = ez
    return True


_ready = False


def ready() -> None:
    """Compile (or load) the entry point once per process, then freeze its types.

    The entry point gets one specialisation, its inputs typed "float64 of
    this rank, any layout, read-only": every float64 array of the right rank,
    C-contiguous and writeable or not, converts to that at the call (at no
    measurable cost). After that the dispatcher compiles nothing new: an
    argument of another type (a list, integers, a wrong rank) raises
    ``TypeError`` at the call, and the controller runs its numpy reference
    instead. So nothing compiles inside the 1 kHz loop, and the Python side
    checks no argument per tick (numba's dispatcher checks every type anyway).
    The first process after an install compiles for about 6 s; later ones
    load from numba's cache in well under a second.
    """
    global _ready
    if _ready:
        return
    n = 7
    J = np.zeros((6, n))
    J[:, :6] = np.eye(6)
    v6, v3, qu = np.zeros(6), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    vn = np.zeros(n)
    ctrl = np.zeros(ctrl_size(n))
    ctrl[ZETA] = 1.0
    tau = np.empty(n)
    a = _any_layout  # (written out, not unpacked from a list: mypy checks the arity)
    impedance_torque(
        a(J), a(v6), a(v3), a(qu), a(vn), a(np.eye(n)), a(vn), a(vn),  # the arm's state
        a(v6), a(v6), a(v6), a(v6), a(v3), a(qu),  # the command's arrays
        ctrl, tau,
    )  # fmt: skip
    if hasattr(impedance_torque, "disable_compile"):  # a numba dispatcher, not the function
        impedance_torque.disable_compile()
    _ready = True


def _any_layout(a: np.ndarray) -> np.ndarray:
    """A read-only, strided copy of ``a`` (numba types it "any layout, read-only")."""
    wide = np.zeros((*a.shape[:-1], 2 * a.shape[-1]))
    out = wide[..., ::2]
    out[...] = a
    out.flags.writeable = False
    return out


jit.on_warm_up(ready)
