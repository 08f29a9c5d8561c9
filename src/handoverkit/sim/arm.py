"""Runtime access to one torque-controlled arm (and its hand) in a compiled MuJoCo model.

:class:`ArmHandles` names everything a builder (:func:`handoverkit.sim.panda.add_panda`,
:func:`handoverkit.sim.mjcf_arm.add_mjcf_arm`) put into a spec; :class:`Arm`
binds those names to a ``(model, data)`` pair once, resolving qpos/qvel/dof
addresses, actuator, site and sensor ids, and preallocating the Jacobian and
mass-matrix buffers, so its per-tick methods run at 1 kHz without name lookups.
:meth:`Arm.read_state` reads everything a control law needs in one call into
one reused buffer, :class:`ArmState`: on the MuJoCo versions where MjData's
layout was verified (:data:`SPAN_VERIFIED_MUJOCO`), a numba kernel reads the
fields through one contiguous span of MjData's buffer and repeats MuJoCo's
own arithmetic, bit for bit; elsewhere, or when asked (``span=False``), the
per-quantity calls (``data.qpos[...]``, ``mj_jacSite``, ``mj_fullM``...) fill it.

Timing convention. Everything except :meth:`Arm.q` / :meth:`Arm.dq` reads
quantities MuJoCo computed in the last ``mj_forward`` / ``mj_step1``
(kinematics, Jacobians, ``qM``, ``qfrc_bias``, velocities). After a plain
``mj_step`` those lag ``qpos`` by one step; the world loop should call
``mj_step1`` -> controller -> ``mj_step2``. The F/T sensor (``force`` and
``torque`` sensors are evaluated in MuJoCo's acceleration stage) then holds the
value of the previous step: a 1 ms sensor latency.

F/T sign convention (observed, MuJoCo 4.0.1). A ``force``/``torque`` sensor on
a site of body B reports the wrench that B's *parent* exerts on B's subtree,
expressed in the site frame (torque about the site origin): a hand hanging at
rest reads ``+m_hand * g`` upward. :func:`ft_wrench_tool_on_arm` negates it and
returns the wrench the tool side (hand, fingers and whatever they hold) exerts
on the arm side, in the sensor frame, which is what a wrist F/T sensor on a real
arm reports after its own sign convention: at rest holding nothing,
``R_world_ft @ f = m_hand * (0, 0, -9.81)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError, InputError, NotAvailableError, require_finite

if TYPE_CHECKING:
    from handoverkit.hands import HandParams


@dataclass(frozen=True)
class ArmHandles:
    """Names of one arm's elements in a spec (every name carries the prefix).

    Attributes:
        prefix: the name prefix of this arm, e.g. ``"robot/"``.
        joint_names: arm joints, base to flange, ``(n,)``.
        actuator_names: one torque (``motor``) actuator per arm joint, same order.
        body_names: arm bodies, base first, then one per joint.
        flange_site: site at the flange (for the Panda: the DH flange frame).
        ft_site: F/T sensor frame at the flange/hand interface.
        tcp_site: tool centre point: centre between the pads, local +z the
            approach axis, local y the closing axis.
        hand_body: the tool-side body of the F/T sensor (hand mount).
        ft_force_sensor: name of the ``force`` sensor, or ``None`` without F/T.
        ft_torque_sensor: name of the ``torque`` sensor, or ``None``.
        finger_joint_names: ``(left, right)`` slide joints; empty without a hand.
        finger_actuator_names: ``(left, right)`` force actuators; empty without a hand.
        pad_geom_names: ``(left, right)`` pad geoms; empty without a hand.
        q_home: home configuration, rad (m for slide joints), ``(n,)``.
        q_min: lower joint limits, ``(n,)``.
        q_max: upper joint limits, ``(n,)``.
        torque_limits_Nm: symmetric actuator torque limits, N m, ``(n,)``.
        dq_max_radps: joint speed limits, rad/s, ``(n,)``, or ``None`` when the
            source does not state them. MuJoCo does not enforce them; they are
            for controllers and checks.
        hand: parameters of the mounted hand, or ``None``.
    """

    prefix: str
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    body_names: tuple[str, ...]
    flange_site: str
    ft_site: str
    tcp_site: str
    hand_body: str
    ft_force_sensor: str | None
    ft_torque_sensor: str | None
    finger_joint_names: tuple[str, ...]
    finger_actuator_names: tuple[str, ...]
    pad_geom_names: tuple[str, ...]
    q_home: tuple[float, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    torque_limits_Nm: tuple[float, ...]
    dq_max_radps: tuple[float, ...] | None
    hand: HandParams | None

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return len(self.joint_names)


def _element_id(model: mujoco.MjModel, objtype: mujoco.mjtObj, name: str, what: str) -> int:
    """Id of a named element, or a :class:`ConfigError` saying which name was missing."""
    idx = mujoco.mj_name2id(model, objtype, name)
    if idx < 0:
        raise ConfigError(f"Arm: {what} {name!r} not found in the model")
    return int(idx)


def _index(addresses: Sequence[int]) -> slice | np.ndarray:
    """A slice when ``addresses`` are consecutive (views, no copy), else an index array."""
    a = np.asarray(addresses, dtype=np.intp)
    if a.size and np.all(np.diff(a) == 1):
        return slice(int(a[0]), int(a[-1]) + 1)
    return a


def ft_wrench_tool_on_arm(
    model: mujoco.MjModel, data: mujoco.MjData, handles: ArmHandles
) -> np.ndarray:
    """Wrench the tool side exerts on the arm side, in the F/T sensor frame.

    Looks the sensors up by name on every call; inside a 1 kHz loop use
    :meth:`Arm.ft_wrench_tool_on_arm`, which resolves them once.

    Args:
        model: compiled model containing the arm.
        data: its data, after the acceleration stage (``mj_step``/``mj_forward``).
        handles: the arm's handles.

    Returns:
        ``[f; tau]``, shape ``(6,)``, N and N m, in the sensor (``ft_site``)
        frame, torque about the sensor origin. At rest holding nothing,
        ``R_world_ft @ f == m_hand * (0, 0, -9.81)``.

    Raises:
        NotAvailableError: the arm was built with ``ft_sensor=False``.
    """
    if handles.ft_force_sensor is None or handles.ft_torque_sensor is None:
        raise NotAvailableError(
            f"ft_wrench_tool_on_arm: arm {handles.prefix!r} has no F/T sensor "
            "(built with ft_sensor=False)"
        )
    fa = model.sensor_adr[
        _element_id(model, mujoco.mjtObj.mjOBJ_SENSOR, handles.ft_force_sensor, "sensor")
    ]
    ta = model.sensor_adr[
        _element_id(model, mujoco.mjtObj.mjOBJ_SENSOR, handles.ft_torque_sensor, "sensor")
    ]
    out = np.empty(6)
    out[:3] = data.sensordata[fa : fa + 3]
    out[3:] = data.sensordata[ta : ta + 3]
    return -out


@dataclass(frozen=True, eq=False)
class ArmState:
    """What the 1 kHz control law reads of the arm, in buffers :meth:`Arm.read_state` fills.

    The same object, with the same arrays, comes back from every
    :meth:`Arm.read_state` call of one arm, overwritten in place: copy what you
    keep. The values are those of the per-quantity methods of :class:`Arm`
    (named below), from the last ``mj_step1`` / ``mj_forward``.

    Attributes:
        p_world_tcp: TCP position ``(3,)``, m (:meth:`Arm.tcp_pose`).
        q_world_tcp: TCP orientation ``(w, x, y, z)`` ``(4,)`` (:meth:`Arm.tcp_pose`).
        twist_tcp: TCP twist ``[v; omega]`` ``(6,)``, m/s, rad/s (:meth:`Arm.tcp_twist`).
        J: TCP Jacobian ``(6, n)`` (:meth:`Arm.jacobian`).
        M: joint-space inertia ``(n, n)``, kg m^2 (:meth:`Arm.mass_matrix`).
        bias: gravity and Coriolis torques ``(n,)``, N m (:meth:`Arm.bias`).
        q: joint positions ``(n,)``, rad (:meth:`Arm.q`).
        dq: joint velocities ``(n,)``, rad/s (:meth:`Arm.dq`).
        finger_q: finger openings ``(2,)``, m (:meth:`Arm.finger_q`; ``(0,)`` without a hand).
        finger_dq: finger opening speeds ``(2,)``, m/s (:meth:`Arm.finger_dq`).
    """

    p_world_tcp: np.ndarray
    q_world_tcp: np.ndarray
    twist_tcp: np.ndarray
    J: np.ndarray
    M: np.ndarray
    bias: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    finger_q: np.ndarray
    finger_dq: np.ndarray

    @property
    def width(self) -> float:
        """Distance between the pads' inner faces, m (:meth:`Arm.width`)."""
        fq = self.finger_q
        return float(fq[0] + fq[1]) if fq.shape[0] == 2 else float(fq.sum())


LAYOUT = jit.Layout(
    # int: where :func:`_gather_state` reads each number in the span (see its docstring)
    index=(
        ("site_xpos_at", ()), ("site_xmat_at", ()), ("cvel_at", ()), ("subtree_com_at", ()),
        ("qpos_at", ("n",)), ("qvel_at", ("n",)), ("qfrc_bias_at", ("n",)), ("cdof_at", ("n",)),
        ("M_at", ("n", "n")), ("finger_qpos_at", ("f",)), ("finger_qvel_at", ("f",)),
    ),
    # float64: the ArmState's buffer, one field per attribute
    state=(
        ("p_world_tcp", (3,)), ("q_world_tcp", (4,)), ("twist_tcp", (6,)), ("J", (6, "n")),
        ("M", ("n", "n")), ("bias", ("n",)), ("q", ("n",)), ("dq", ("n",)),
        ("finger_q", ("f",)), ("finger_dq", ("f",)),
    ),
)  # fmt: skip
"""The one layout of :func:`_gather_state`'s index table and of the :class:`ArmState` buffer.

Sizes: ``n`` arm joints, ``f`` fingers.
"""

_XPOS, _XMAT, _CVEL, _SCOM, _QPOS, _QVEL, _QFRC, _CDOF, _MAT, _FQPOS, _FQVEL = map(
    LAYOUT.index,
    (
        "site_xpos_at", "site_xmat_at", "cvel_at", "subtree_com_at", "qpos_at", "qvel_at",
        "qfrc_bias_at", "cdof_at", "M_at", "finger_qpos_at", "finger_qvel_at",
    ),
)  # fmt: skip
_P, _QUAT, _TWIST, _J, _M, _BIAS, _Q, _DQ, _FQ, _FDQ = map(LAYOUT.index, LAYOUT.fields("state"))


def _new_state(n: int, n_fingers: int) -> tuple[ArmState, np.ndarray, np.ndarray]:
    """An :class:`ArmState` whose arrays are views of one buffer, that buffer, and ``at``.

    ``at`` is :data:`LAYOUT`'s offsets table for ``n`` joints and
    ``n_fingers`` fingers: where :func:`_gather_state` reads its index table
    and writes the buffer.
    """
    at = LAYOUT.offsets(n=n, f=n_fingers)
    buf = np.zeros(LAYOUT.size("state", n=n, f=n_fingers))
    return ArmState(**LAYOUT.views("state", buf, at, n=n, f=n_fingers)), buf, at


@jit.njit
def _gather_state(span: np.ndarray, idx: np.ndarray, out: np.ndarray, at: np.ndarray) -> None:
    """Fill an :class:`ArmState`'s buffer from ``data``, one read per number.

    Args:
        span: one float64 view over the ``data`` fields it reads (see
            :func:`_data_span`); every position in ``idx`` is an offset into it.
        idx: the index table (:data:`LAYOUT`): the TCP site's ``site_xpos`` and
            ``site_xmat`` rows, its body's ``cvel`` row and its tree root's
            ``subtree_com`` row; per arm joint its ``qpos``, ``qvel``,
            ``qfrc_bias`` and ``cdof`` row (-1: the joint does not move the TCP);
            the ``(n, n)`` arm block of ``M`` (-1: a structural zero); the
            fingers' ``qpos`` and ``qvel``.
        out: the :class:`ArmState` buffer (:data:`LAYOUT`).
        at: where each field of ``idx`` and ``out`` starts.

    The arithmetic is MuJoCo's own, so the result is bit-identical to the
    per-quantity methods: the quaternion is ``mju_mat2Quat`` (largest component
    first, then ``mju_normalize4``); the Jacobian is ``mj_jac``'s (rotation
    rows ``cdof[:3]``, translation rows ``cdof[3:] + cdof[:3] x (p - c)`` with
    ``c`` the root's ``subtree_com``); ``M`` is ``mj_fullM``'s copy of the sparse
    ``data.M``; the twist is ``mj_objectVelocity``'s (the body's ``cvel``
    ``[omega; v]`` at ``c``, moved to the site: ``v - (p - c) x omega``),
    written as ``[v; omega]``.
    """
    n = at[_QVEL] - at[_QPOS]  # the index table is packed: a field's size is the gap
    nf = at[_FQVEL] - at[_FQPOS]
    sx, sm, cv, sc = idx[at[_XPOS]], idx[at[_XMAT]], idx[at[_CVEL]], idx[at[_SCOM]]
    iq, iv, ib, ic, im = at[_QPOS], at[_QVEL], at[_QFRC], at[_CDOF], at[_MAT]
    op, oquat, otw, oj, om = at[_P], at[_QUAT], at[_TWIST], at[_J], at[_M]
    # position; orientation as mju_mat2Quat
    px, py, pz = span[sx], span[sx + 1], span[sx + 2]
    out[op], out[op + 1], out[op + 2] = px, py, pz
    m0, m1, m2 = span[sm], span[sm + 1], span[sm + 2]
    m3, m4, m5 = span[sm + 3], span[sm + 4], span[sm + 5]
    m6, m7, m8 = span[sm + 6], span[sm + 7], span[sm + 8]
    if m0 + m4 + m8 > 0:
        w = 0.5 * math.sqrt(1 + m0 + m4 + m8)
        x = 0.25 * (m7 - m5) / w
        y = 0.25 * (m2 - m6) / w
        z = 0.25 * (m3 - m1) / w
    elif m0 > m4 and m0 > m8:
        x = 0.5 * math.sqrt(1 + m0 - m4 - m8)
        w = 0.25 * (m7 - m5) / x
        y = 0.25 * (m1 + m3) / x
        z = 0.25 * (m2 + m6) / x
    elif m4 > m8:
        y = 0.5 * math.sqrt(1 - m0 + m4 - m8)
        w = 0.25 * (m2 - m6) / y
        x = 0.25 * (m1 + m3) / y
        z = 0.25 * (m5 + m7) / y
    else:
        z = 0.5 * math.sqrt(1 - m0 - m4 + m8)
        w = 0.25 * (m3 - m1) / z
        x = 0.25 * (m2 + m6) / z
        y = 0.25 * (m5 + m7) / z
    nrm = math.sqrt(w * w + x * x + y * y + z * z)  # mju_normalize4
    if nrm < 1e-15:
        w, x, y, z = 1.0, 0.0, 0.0, 0.0
    elif abs(nrm - 1.0) > 1e-15:
        s = 1.0 / nrm
        w, x, y, z = w * s, x * s, y * s, z * s
    out[oquat], out[oquat + 1], out[oquat + 2], out[oquat + 3] = w, x, y, z
    # twist: cvel moved from subtree_com[root] to the site
    dx, dy, dz = px - span[sc], py - span[sc + 1], pz - span[sc + 2]
    ox, oy, oz = span[cv], span[cv + 1], span[cv + 2]
    out[otw] = span[cv + 3] - (dy * oz - dz * oy)
    out[otw + 1] = span[cv + 4] - (dz * ox - dx * oz)
    out[otw + 2] = span[cv + 5] - (dx * oy - dy * ox)
    out[otw + 3], out[otw + 4], out[otw + 5] = ox, oy, oz
    # joints: Jacobian columns, mass-matrix block, bias, q, dq
    for i in range(n):
        c = idx[ic + i]
        if c >= 0:
            ax, ay, az = span[c], span[c + 1], span[c + 2]
            out[oj + i] = span[c + 3] + (ay * dz - az * dy)
            out[oj + n + i] = span[c + 4] + (az * dx - ax * dz)
            out[oj + 2 * n + i] = span[c + 5] + (ax * dy - ay * dx)
            out[oj + 3 * n + i] = ax
            out[oj + 4 * n + i] = ay
            out[oj + 5 * n + i] = az
        else:
            for k in range(6):
                out[oj + k * n + i] = 0.0
        for j in range(n):
            k = idx[im + i * n + j]
            out[om + i * n + j] = span[k] if k >= 0 else 0.0
        out[at[_BIAS] + i] = span[idx[ib + i]]
        out[at[_Q] + i] = span[idx[iq + i]]
        out[at[_DQ] + i] = span[idx[iv + i]]
    for i in range(nf):
        out[at[_FQ] + i] = span[idx[at[_FQPOS] + i]]
        out[at[_FDQ] + i] = span[idx[at[_FQVEL] + i]]


SPAN_VERIFIED_MUJOCO: tuple[str, ...] = ("4.0", "4.1")
"""MuJoCo versions (``major.minor``) whose MjData layout :func:`_data_span` relies on was verified.

Verified with ``tests/test_panda.py`` (the span's :class:`ArmState` equal to
the per-quantity calls, bit for bit, after ``mj_forward`` and ``mj_step1``,
with and without a hand, with gaps in the dof addresses) on MuJoCo 4.0.1 and
4.1.0. On any other version :class:`Arm` reads through the per-quantity calls
unless ``span=True`` asks for the span (to verify a new version: run those
tests, then add it here).
"""


def span_verified(version: str | None = None) -> bool:
    """Whether MuJoCo ``version`` (default: the one imported) is in :data:`SPAN_VERIFIED_MUJOCO`."""
    v = mujoco.__version__ if version is None else version
    return ".".join(v.split(".")[:2]) in SPAN_VERIFIED_MUJOCO


_SPAN_FIELDS: tuple[str, ...]
_SPAN_FIELDS = ("qpos", "qvel", "qfrc_bias", "site_xpos", "site_xmat", "cvel", "subtree_com")
_SPAN_FIELDS += ("cdof", "M")


def _data_span(data: mujoco.MjData) -> tuple[np.ndarray, dict[str, int]] | None:
    """One float64 view over the ``data`` fields :func:`_gather_state` reads.

    MuJoCo allocates them in one buffer (``nbuffer`` bytes); the view starts
    at the lowest of them and each field's offset in it is returned. ``None``
    when a field is not a C-contiguous float64 array 8-byte aligned to the
    others, or when they span more than that buffer (the per-quantity path
    then runs).
    """
    fields = {name: getattr(data, name) for name in _SPAN_FIELDS}
    addr: dict[str, int] = {}
    for name, arr in fields.items():
        if arr.dtype != np.float64 or not arr.flags.c_contiguous:
            return None
        addr[name] = int(arr.__array_interface__["data"][0])
    first = min(addr, key=lambda k: addr[k])
    lo = addr[first]
    hi = max(addr[k] + fields[k].nbytes for k in fields)
    if any((a - lo) % 8 for a in addr.values()):
        return None
    if hi - lo > int(data.nbuffer):  # not all in MjData's one buffer: never read across
        return None
    span = np.lib.stride_tricks.as_strided(fields[first], shape=((hi - lo) // 8,), strides=(8,))
    return span, {k: (a - lo) // 8 for k, a in addr.items()}


def _state_index(
    model: mujoco.MjModel,
    offsets: dict[str, int],
    tcp: int,
    qadr: Sequence[int],
    dadr: Sequence[int],
    fq: Sequence[int],
    fd: Sequence[int],
) -> np.ndarray:
    """The index table of :func:`_gather_state` (static: topology and sparsity)."""
    n = len(dadr)
    body = int(model.site_bodyid[tcp])
    root = int(model.body_rootid[body])
    # the dofs that move the site: mj_jac's walk up the dof tree
    chain: set[int] = set()
    b = body
    while b and not model.body_dofnum[b]:
        b = int(model.body_parentid[b])
    if b:
        i = int(model.body_dofadr[b] + model.body_dofnum[b] - 1)
        while i >= 0:
            chain.add(i)
            i = int(model.dof_parentid[i])
    # data.M is the lower triangle in CSR form: row r holds columns colind[rowadr[r]:...]
    csr: dict[tuple[int, int], int] = {}
    for r in range(model.nv):
        a = int(model.M_rowadr[r])
        for k in range(a, a + int(model.M_rownnz[r])):
            c = int(model.M_colind[k])
            csr[(r, c)] = csr[(c, r)] = k
    o = offsets
    sizes = {"n": n, "f": len(fq)}
    idx = np.zeros(LAYOUT.size("index", **sizes), dtype=np.intp)
    v = LAYOUT.views("index", idx, LAYOUT.offsets(**sizes), **sizes)
    v["site_xpos_at"][...] = o["site_xpos"] + 3 * tcp
    v["site_xmat_at"][...] = o["site_xmat"] + 9 * tcp
    v["cvel_at"][...] = o["cvel"] + 6 * body
    v["subtree_com_at"][...] = o["subtree_com"] + 3 * root
    v["qpos_at"][:] = [o["qpos"] + a for a in qadr]
    v["qvel_at"][:] = [o["qvel"] + a for a in dadr]
    v["qfrc_bias_at"][:] = [o["qfrc_bias"] + a for a in dadr]
    v["cdof_at"][:] = [o["cdof"] + 6 * a if a in chain else -1 for a in dadr]
    v["M_at"].flat[:] = [o["M"] + csr[(r, c)] if (r, c) in csr else -1 for r in dadr for c in dadr]
    v["finger_qpos_at"][:] = [o["qpos"] + a for a in fq]
    v["finger_qvel_at"][:] = [o["qvel"] + a for a in fd]
    return idx


@jit.njit
def _clip_torque(
    tau: np.ndarray, tau_max: np.ndarray, ctrl: np.ndarray, act: np.ndarray, out: np.ndarray
) -> bool:
    """``out = clip(tau, -tau_max, tau_max)``, written to ``ctrl[act]``, for finite ``tau``.

    Returns ``False``, having written nothing, when the sum of ``tau`` is not
    finite (the reference's test for NaN and inf).
    """
    s = 0.0
    for i in range(tau.shape[0]):
        s += tau[i]
    if not math.isfinite(s):
        return False
    for i in range(tau.shape[0]):
        v = min(max(tau[i], -tau_max[i]), tau_max[i])
        out[i] = v
        ctrl[act[i]] = v
    return True


_arm_kernels_ready = False


def _warm_up_arm() -> None:
    """Compile (or load) the arm's kernels once per process, then freeze their types.

    :func:`_clip_torque` gets the torque as the controller hands it over (C
    order) and as any other float64 vector (any layout, read-only), which
    every 1-D float64 array converts to; so ``set_torque`` needs no layout
    checks and nothing compiles inside the loop.
    """
    global _arm_kernels_ready
    if _arm_kernels_ready:
        return
    n = 7
    _, buf, at = _new_state(n, 2)
    _gather_state(np.zeros(64), np.zeros(LAYOUT.size("index", n=n, f=2), dtype=np.intp), buf, at)
    act = np.arange(n, dtype=np.intp)
    strided = np.zeros(2 * n)[::2]
    strided.flags.writeable = False
    for tau in (np.zeros(n), strided):
        _clip_torque(tau, np.ones(n), np.zeros(n), act, np.empty(n))
    for kernel in (_gather_state, _clip_torque):
        if hasattr(kernel, "disable_compile"):  # a numba dispatcher
            kernel.disable_compile()
    _arm_kernels_ready = True


jit.on_warm_up(_warm_up_arm)


class Arm:
    """One arm (and hand) of a compiled model, bound to its ``(model, data)``.

    Args:
        model: compiled model.
        data: its data (the live simulation state; :meth:`ik` never touches it).
        handles: names from the builder.
        compiled: :meth:`read_state` and :meth:`set_torque` run numba kernels
            (``None``: :data:`handoverkit.jit.ENABLED`), or the per-quantity
            methods and numpy; both give the same numbers, bit for bit.
        span: how :meth:`read_state` reads MjData: through one span of its
            buffer (``True``; the gather kernel), through the per-quantity
            calls (``False``), or (``None``) the span where ``compiled`` and
            :func:`span_verified`.

    Attributes:
        uses_span: whether :meth:`read_state` reads through the span.

    Raises:
        ConfigError: a named element is missing, or an arm joint is not a
            hinge or slide joint.
        NotAvailableError: ``span=True`` but the fields :meth:`read_state`
            reads are not laid out in one buffer of float64 (see :func:`_data_span`).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        handles: ArmHandles,
        *,
        compiled: bool | None = None,
        span: bool | None = None,
    ) -> None:
        self.model = model
        self.data = data
        self.handles = handles
        n = handles.n_joints
        if len(handles.actuator_names) != n:
            raise ConfigError(
                f"Arm: expected one actuator per joint ({n}), got {len(handles.actuator_names)}"
            )
        jids = [
            _element_id(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint") for j in handles.joint_names
        ]
        for j, jid in zip(handles.joint_names, jids, strict=True):
            if int(model.jnt_type[jid]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                raise ConfigError(f"Arm: joint {j!r}: expected a hinge or slide joint")
        self._qadr = _index([int(model.jnt_qposadr[j]) for j in jids])
        self._dadr = _index([int(model.jnt_dofadr[j]) for j in jids])
        self._dof_cols = self._dadr
        cols = np.asarray([int(model.jnt_dofadr[j]) for j in jids], dtype=np.intp)
        self._M_block = (
            (self._dadr, self._dadr) if isinstance(self._dadr, slice) else np.ix_(cols, cols)
        )
        self._act = _index(
            [
                _element_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a, "actuator")
                for a in handles.actuator_names
            ]
        )
        self.tau_max = np.asarray(handles.torque_limits_Nm, dtype=float)
        self._tau_shape = (n,)
        self._neg_tau_max = -self.tau_max
        self.q_min = np.asarray(handles.q_min, dtype=float)
        self.q_max = np.asarray(handles.q_max, dtype=float)
        self.q_home = np.asarray(handles.q_home, dtype=float)
        self._tcp = _element_id(model, mujoco.mjtObj.mjOBJ_SITE, handles.tcp_site, "site")
        self._flange = _element_id(model, mujoco.mjtObj.mjOBJ_SITE, handles.flange_site, "site")
        self._ft = _element_id(model, mujoco.mjtObj.mjOBJ_SITE, handles.ft_site, "site")
        self._hand_body = _element_id(model, mujoco.mjtObj.mjOBJ_BODY, handles.hand_body, "body")
        self._ft_f = self._ft_t = -1
        if handles.ft_force_sensor is not None and handles.ft_torque_sensor is not None:
            self._ft_f = int(
                model.sensor_adr[
                    _element_id(
                        model, mujoco.mjtObj.mjOBJ_SENSOR, handles.ft_force_sensor, "sensor"
                    )
                ]
            )
            self._ft_t = int(
                model.sensor_adr[
                    _element_id(
                        model, mujoco.mjtObj.mjOBJ_SENSOR, handles.ft_torque_sensor, "sensor"
                    )
                ]
            )
        fj = [
            _element_id(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint")
            for j in handles.finger_joint_names
        ]
        self._fq = np.asarray([int(model.jnt_qposadr[j]) for j in fj], dtype=np.intp)
        self._fd = np.asarray([int(model.jnt_dofadr[j]) for j in fj], dtype=np.intp)
        self._fa = np.asarray(
            [
                _element_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a, "actuator")
                for a in handles.finger_actuator_names
            ],
            dtype=np.intp,
        )
        self._f_max = float(handles.hand.max_grip_force_N) if handles.hand is not None else 0.0
        nv = model.nv
        self._jacp = np.zeros((3, nv))
        self._jacr = np.zeros((3, nv))
        self._M = np.zeros((nv, nv))
        self._quat = np.zeros(4)
        self._vel = np.zeros(6)
        self._ik_data: mujoco.MjData | None = None
        # read_state: one ArmState, refilled every tick
        self._compiled = jit.use_compiled(compiled)
        if self._compiled:
            _warm_up_arm()
        self._state, self._state_buf, self._state_at = _new_state(n, self._fq.size)
        want_span = self._compiled and span_verified() if span is None else span
        found = _data_span(data) if want_span else None
        if span and found is None:
            raise NotAvailableError(
                "Arm: span=True, but the MjData fields read_state reads are not in one "
                f"float64 buffer (MuJoCo {mujoco.__version__}); use span=False"
            )
        if found is not None:
            _warm_up_arm()
        self._span = None if found is None else found[0]
        self.uses_span = self._span is not None
        if found is not None:
            self._state_idx = _state_index(
                model, found[1], self._tcp, [int(model.jnt_qposadr[j]) for j in jids],
                cols.tolist(), self._fq.tolist(), self._fd.tolist(),
            )  # fmt: skip
        # Views of data's arrays for the per-tick reads: MjData allocates its
        # buffer once, so they stay valid (and current) for the data's lifetime.
        self._ctrl = data.ctrl
        self._qpos = data.qpos
        self._site_rows = {
            site: (data.site_xpos[site], data.site_xmat[site])
            for site in (self._tcp, self._flange, self._ft)
        }
        self._q_view: np.ndarray | None = None
        if isinstance(self._qadr, slice):
            self._q_view = data.qpos[self._qadr]
        self._ft_view: np.ndarray | None = None  # force and torque readings, when adjacent
        if self._ft_f >= 0 and self._ft_t == self._ft_f + 3:
            self._ft_view = data.sensordata[self._ft_f : self._ft_f + 6]
        self._fa_pair = (int(self._fa[0]), int(self._fa[1])) if self._fa.size == 2 else None
        self._act_idx = np.arange(model.nu, dtype=np.intp)[self._act]

    # ----------------------------------------------------------------- state
    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return self.handles.n_joints

    def q(self) -> np.ndarray:
        """Arm joint positions, ``(n,)``, rad (a copy)."""
        if self._q_view is not None:
            return self._q_view.copy()
        return self._qpos[self._qadr]  # an index array: a copy

    def dq(self) -> np.ndarray:
        """Arm joint velocities, ``(n,)``, rad/s (a copy)."""
        return self.data.qvel[self._dadr].copy()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position ``(3,)`` m and orientation ``(w, x, y, z)`` ``(4,)`` in the world frame."""
        return self._site_pose(self._tcp)

    def flange_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Flange position ``(3,)`` m and orientation ``(w, x, y, z)`` in the world frame."""
        return self._site_pose(self._flange)

    def ft_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """F/T sensor frame position ``(3,)`` m and orientation ``(w, x, y, z)``, world frame."""
        return self._site_pose(self._ft)

    def _site_pose(self, site: int) -> tuple[np.ndarray, np.ndarray]:
        xpos, xmat = self._site_rows[site]
        mujoco.mju_mat2Quat(self._quat, xmat)
        return xpos.copy(), self._quat.copy()

    def tcp_twist(self) -> np.ndarray:
        """TCP twist ``[v; omega]``, ``(6,)``, m/s and rad/s, world frame, at the TCP origin."""
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._tcp, self._vel, 0
        )
        out = np.empty(6)
        out[:3] = self._vel[3:]
        out[3:] = self._vel[:3]
        return out

    def jacobian(self) -> np.ndarray:
        """TCP Jacobian ``[J_v; J_omega]``, ``(6, n)``, world frame, arm dofs only.

        ``tcp_twist() == jacobian() @ dq()`` when only the arm moves.
        """
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self._tcp)
        out = np.empty((6, self.n_joints))
        out[:3] = self._jacp[:, self._dof_cols]
        out[3:] = self._jacr[:, self._dof_cols]
        return out

    def mass_matrix(self) -> np.ndarray:
        """Joint-space inertia of the arm dofs (armature included), ``(n, n)``, kg m^2."""
        mujoco.mj_fullM(self.model, self.data, self._M)
        return self._M[self._M_block].copy()

    def bias(self) -> np.ndarray:
        """Gravity plus Coriolis/centrifugal torques on the arm dofs, ``(n,)``, N m.

        This is MuJoCo's ``qfrc_bias``: ``tau = bias()`` holds the arm (with its
        hand, which is part of the arm's kinematic tree) against gravity. Passive
        joint damping and friction loss are *not* in it, and neither is the
        weight of a free object held in the hand.
        """
        return self.data.qfrc_bias[self._dadr].copy()

    def gravity(self) -> np.ndarray:
        """Gravity torques on the arm dofs at the current configuration, ``(n,)``, N m.

        ``-sum_b J_b^T m_b g`` over the bodies of the arm's tree (links, hand,
        fingers), ``J_b`` the Jacobian of body ``b``'s centre of mass: what a
        robot that compensates gravity itself (a Franka under libfranka)
        adds to the torques it is sent. :meth:`bias` less the Coriolis terms;
        equal to it at rest (tested). Needs the kinematics of this tick
        (``mj_step1`` or ``mj_forward`` has run).
        """
        m, d = self.model, self.data
        if not hasattr(self, "_grav_bodies"):
            root = int(m.body_rootid[self._hand_body])
            self._grav_bodies = [b for b in range(m.nbody) if int(m.body_rootid[b]) == root]
            self._grav_jac = np.zeros((3, m.nv))
        g = np.asarray(m.opt.gravity, dtype=float)
        tau = np.zeros(m.nv)
        jac = self._grav_jac
        for b in self._grav_bodies:
            mass = float(m.body_mass[b])
            if mass > 0.0:
                mujoco.mj_jacBodyCom(m, d, jac, None, b)
                tau -= mass * (g @ jac)
        return tau[self._dadr].copy()

    def read_state(self) -> ArmState:
        """Everything the control law reads this tick, in one call (no allocation).

        Equal to calling :meth:`tcp_pose`, :meth:`tcp_twist`, :meth:`jacobian`,
        :meth:`mass_matrix`, :meth:`bias`, :meth:`q`, :meth:`dq`,
        :meth:`finger_q` and :meth:`finger_dq`, with the same timing convention.

        Returns:
            This arm's :class:`ArmState`, overwritten in place on every call.
        """
        st = self._state
        if self._span is not None:
            _gather_state(self._span, self._state_idx, self._state_buf, self._state_at)
            return st
        st.p_world_tcp[:], st.q_world_tcp[:] = self.tcp_pose()
        st.twist_tcp[:] = self.tcp_twist()
        st.J[:] = self.jacobian()
        st.M[:] = self.mass_matrix()
        st.bias[:] = self.bias()
        st.q[:] = self.q()
        st.dq[:] = self.dq()
        st.finger_q[:] = self.finger_q()
        st.finger_dq[:] = self.finger_dq()
        return st

    # -------------------------------------------------------------- commands
    def set_torque(self, tau: np.ndarray) -> np.ndarray:
        """Command joint torques, clipped to the torque limits.

        Args:
            tau: desired torques, ``(n,)``, N m.

        Returns:
            The torques actually commanded (after clipping), ``(n,)``.

        Raises:
            InputError: wrong shape or non-finite values (nothing is written).
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != self._tau_shape:
            raise InputError(f"Arm.set_torque: expected shape ({self.n_joints},), got {tau.shape}")
        if self._compiled:  # any float64 layout converts (see _warm_up_arm)
            out = np.empty(self._tau_shape)
            if _clip_torque(tau, self.tau_max, self._ctrl, self._act_idx, out):
                return out
            raise InputError(f"Arm.set_torque: expected finite torques, got {tau!r}")
        if not math.isfinite(float(tau.sum())):  # NaN and inf propagate into the sum
            raise InputError(f"Arm.set_torque: expected finite torques, got {tau!r}")
        # np.minimum/maximum: np.clip's Python wrapper costs several us per call.
        out = np.minimum(np.maximum(tau, self._neg_tau_max), self.tau_max)
        self.data.ctrl[self._act] = out
        return out

    def set_q(self, q: np.ndarray, *, width_m: float | None = None) -> None:
        """Place the arm at ``q`` at rest (zero joint velocity) and run ``mj_forward``.

        For initial placement only (it teleports the arm).

        Args:
            q: joint positions, ``(n,)``, within the joint limits.
            width_m: if given, also open the hand to this width, m.

        Raises:
            InputError: wrong shape, non-finite, or outside the joint limits.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,):
            raise InputError(f"Arm.set_q: expected shape ({self.n_joints},), got {q.shape}")
        require_finite("Arm.set_q.q", q)
        tol = 1e-9
        if np.any(q < self.q_min - tol) or np.any(q > self.q_max + tol):
            raise InputError(
                f"Arm.set_q: q outside the joint limits [{self.q_min}, {self.q_max}]: {q}"
            )
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._dadr] = 0.0
        if width_m is not None:
            self.set_width(width_m, forward=False)
        mujoco.mj_forward(self.model, self.data)

    # ---------------------------------------------------------------- gripper
    def finger_q(self) -> np.ndarray:
        """Finger opening per finger ``(left, right)``, ``(2,)``, m (0 = closed)."""
        return self.data.qpos[self._fq].copy()

    def finger_dq(self) -> np.ndarray:
        """Finger opening speed per finger, ``(2,)``, m/s (positive opens)."""
        return self.data.qvel[self._fd].copy()

    def width(self) -> float:
        """Distance between the pads' inner faces, m."""
        return float(self.data.qpos[self._fq].sum())

    def set_finger_forces(self, ctrl: np.ndarray) -> None:
        """Command the finger actuators, ``(2,)``, N along each finger's opening axis.

        Values are clipped to the hand's maximum grip force. Use
        :class:`handoverkit.control.gripper.GripperController` to compute them.

        Raises:
            NotAvailableError: the arm has no hand.
            InputError: wrong shape or non-finite values.
        """
        if self._fa.size == 0:
            raise NotAvailableError(
                f"Arm.set_finger_forces: arm {self.handles.prefix!r} has no hand"
            )
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (2,):
            raise InputError(f"Arm.set_finger_forces: expected 2 finite forces, got {ctrl!r}")
        c0, c1 = ctrl.tolist()
        if not math.isfinite(c0 + c1):
            raise InputError(f"Arm.set_finger_forces: expected 2 finite forces, got {ctrl!r}")
        f = self._f_max  # clip to [-f, f] (builtin min/max cost ~0.15 us a call)
        c0 = -f if c0 < -f else (f if c0 > f else c0)
        c1 = -f if c1 < -f else (f if c1 > f else c1)
        if self._fa_pair is None:
            self.data.ctrl[self._fa] = (c0, c1)
        else:
            self._ctrl[self._fa_pair[0]] = c0
            self._ctrl[self._fa_pair[1]] = c1

    def set_width(self, width_m: float, *, forward: bool = True) -> None:
        """Place both fingers symmetrically at ``width_m`` at rest (initial placement).

        Raises:
            NotAvailableError: the arm has no hand.
            InputError: width outside ``[0, max_width_m]``.
        """
        hand = self.handles.hand
        if hand is None or self._fq.size == 0:
            raise NotAvailableError(f"Arm.set_width: arm {self.handles.prefix!r} has no hand")
        require_finite("Arm.set_width.width_m", width_m)
        if not 0.0 <= width_m <= hand.max_width_m:
            raise InputError(
                f"Arm.set_width: expected 0 <= width_m <= {hand.max_width_m}, got {width_m}"
            )
        self.data.qpos[self._fq] = 0.5 * width_m
        self.data.qvel[self._fd] = 0.0
        if forward:
            mujoco.mj_forward(self.model, self.data)

    # --------------------------------------------------------------- sensors
    def ft_wrench_tool_on_arm(self) -> np.ndarray:
        """Wrench the tool side exerts on the arm, ``[f; tau]`` ``(6,)``, sensor frame.

        Same as the module-level :func:`ft_wrench_tool_on_arm` with cached addresses.

        Raises:
            NotAvailableError: the arm has no F/T sensor.
        """
        if self._ft_f < 0:
            raise NotAvailableError(f"Arm: arm {self.handles.prefix!r} has no F/T sensor")
        if self._ft_view is not None:
            return np.negative(self._ft_view)
        out = np.empty(6)
        out[:3] = self.data.sensordata[self._ft_f : self._ft_f + 3]
        out[3:] = self.data.sensordata[self._ft_t : self._ft_t + 3]
        np.negative(out, out=out)
        return out

    @property
    def hand_mass_kg(self) -> float:
        """Mass of everything on the tool side of the F/T sensor (hand and fingers), kg."""
        return float(self.model.body_subtreemass[self._hand_body])

    # -------------------------------------------------------------------- IK
    def ik(
        self,
        p_target: np.ndarray,
        q_target: np.ndarray,
        q0: np.ndarray | None = None,
        *,
        tol_pos_m: float = 1e-4,
        tol_rot_rad: float = 1e-3,
        max_iter: int = 300,
        damping: float = 1e-2,
        max_step_rad: float = 0.2,
        n_restarts: int = 16,
    ) -> np.ndarray:
        """Joint configuration putting the TCP at a pose (damped least squares).

        Iterates ``dq = J^T (J J^T + damping^2 I)^-1 e`` with the pose error
        ``e = [p_target - p; log(q_target * q^-1)]`` (world frame), each step
        limited to ``max_step_rad`` and ``q`` clipped into the joint limits.
        Runs on a private ``MjData``: the live ``data`` is not touched. If the
        first attempt from ``q0`` fails it retries from ``q_home`` and then from
        ``n_restarts`` seeded configurations inside the limits.

        Args:
            p_target: TCP position, ``(3,)``, m, world frame.
            q_target: TCP orientation ``(w, x, y, z)``, ``(4,)`` (normalised here).
            q0: start configuration, ``(n,)``; default the current ``q()``.
            tol_pos_m: position tolerance, m.
            tol_rot_rad: orientation tolerance, rad.
            max_iter: iterations per attempt.
            damping: DLS damping, m (and rad).
            max_step_rad: largest joint change per iteration, rad.
            n_restarts: seeded restarts after ``q0`` and ``q_home`` fail.

        Returns:
            ``q``, ``(n,)``, within the joint limits.

        Raises:
            InputError: bad shapes or non-finite targets.
            ConfigError: the target is not reached (unreachable or too close
                to a limit); the message gives the remaining error.
        """
        p_t = np.asarray(p_target, dtype=float)
        q_t = np.asarray(q_target, dtype=float)
        if p_t.shape != (3,) or q_t.shape != (4,):
            raise InputError(
                f"Arm.ik: expected p_target (3,) and q_target (4,), got {p_t.shape} and {q_t.shape}"
            )
        require_finite("Arm.ik.p_target", p_t)
        require_finite("Arm.ik.q_target", q_t)
        nq = float(np.linalg.norm(q_t))
        if nq < 1e-9:
            raise InputError("Arm.ik.q_target: expected a non-zero quaternion")
        q_t = q_t / nq
        start = self.q() if q0 is None else np.asarray(q0, dtype=float)
        if start.shape != (self.n_joints,):
            raise InputError(f"Arm.ik.q0: expected shape ({self.n_joints},), got {start.shape}")
        require_finite("Arm.ik.q0", start)
        if self._ik_data is None:
            self._ik_data = mujoco.MjData(self.model)
        d = self._ik_data
        d.qpos[:] = self.data.qpos
        best = (np.inf, np.inf)
        # Damped least squares clipped at the joint limits can stall against a
        # limit; restart from the home pose, then from a fixed, seeded set of
        # configurations inside the limits (deterministic: same pose, same q).
        rng = np.random.default_rng(0)
        mid, half = 0.5 * (self.q_min + self.q_max), 0.5 * (self.q_max - self.q_min)
        restarts = [
            mid + 0.8 * half * rng.uniform(-1.0, 1.0, self.n_joints) for _ in range(n_restarts)
        ]
        for attempt in (start, self.q_home, *restarts):
            q, err_p, err_r = self._ik_attempt(
                d, p_t, q_t, attempt, tol_pos_m, tol_rot_rad, max_iter, damping, max_step_rad
            )
            if err_p <= tol_pos_m and err_r <= tol_rot_rad:
                return q
            best = min(best, (err_p, err_r))
        raise ConfigError(
            f"Arm.ik: TCP target p={p_t}, q={q_t} not reached: best remaining error "
            f"{best[0]:.3g} m / {best[1]:.3g} rad (tolerance {tol_pos_m} m / {tol_rot_rad} rad); "
            "the pose may be out of reach or blocked by a joint limit"
        )

    def _ik_attempt(
        self,
        d: mujoco.MjData,
        p_t: np.ndarray,
        q_t: np.ndarray,
        q_start: np.ndarray,
        tol_pos: float,
        tol_rot: float,
        max_iter: int,
        damping: float,
        max_step: float,
    ) -> tuple[np.ndarray, float, float]:
        m = self.model
        lo, hi = self.q_min, self.q_max
        q = np.clip(q_start, lo, hi)
        e = np.zeros(6)
        quat = np.zeros(4)
        dr = np.zeros(3)
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        lam2 = damping**2 * np.eye(6)
        err_p = err_r = np.inf
        for _ in range(max_iter):
            d.qpos[self._qadr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            e[:3] = p_t - d.site_xpos[self._tcp]
            mujoco.mju_mat2Quat(quat, d.site_xmat[self._tcp])
            mujoco.mju_subQuat(dr, q_t, quat)  # quat * exp(dr) = q_t, dr in the TCP frame
            e[3:] = d.site_xmat[self._tcp].reshape(3, 3) @ dr
            err_p, err_r = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if err_p <= tol_pos and err_r <= tol_rot:
                break
            mujoco.mj_jacSite(m, d, jacp, jacr, self._tcp)
            J = np.vstack((jacp[:, self._dof_cols], jacr[:, self._dof_cols]))
            step = J.T @ np.linalg.solve(J @ J.T + lam2, e)
            biggest = float(np.max(np.abs(step)))
            if biggest > max_step:
                step *= max_step / biggest
            q = np.clip(q + step, lo, hi)
        return q, err_p, err_r
