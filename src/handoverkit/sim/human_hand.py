"""The simulated human hand in MuJoCo: a force-driven grip on a compliant arm.

Its parameters are :class:`handoverkit.human.hand.HumanHandParams` (no
simulator there); this module builds the model and runs it.

Model (built by :func:`add_human_hand`, run by :class:`HumanHand`):

* **Hand body** ``{prefix}hand`` on a **free joint**. Its frame *is* the grasp
  frame (site ``{prefix}grasp`` at its origin): local ``+z`` is the approach
  direction (out of the palm, between the pads), local ``y`` the closing axis,
  ``x = y cross z``. In the scene the human faces ``-x``, so its hand is
  :data:`Q_WORLD_HUMAN_HAND`: approach along world ``-x``, pads closing along
  world ``y``, local ``x`` up.
* **Palm** ``{prefix}palm``: a box behind the grasp centre, its front face
  ``palm_clearance_m`` (6 cm) behind it, so an object up to 12 cm across that is
  centred between the pads meets the pads first and never the palm.
* **Thumb and finger pads** ``{prefix}pad_thumb`` and ``{prefix}pad_finger``:
  boxes on two slide joints (``{prefix}thumb_slide`` along local ``-y``,
  ``{prefix}finger_slide`` along ``+y``). Joint value ``q`` is the distance of a
  pad's inner face from the grasp centre, so the opening is
  ``q_thumb + q_finger``. Each pad is driven by a motor actuator (a force, N)
  through a speed-limited force law like a parallel gripper's: a reference
  moves at ``closing_speed_mps / 2`` per pad toward closed (or open), a PD
  tracks it, and the force is clipped to ``[-open_force_N, grip]``; a blocked
  pad (on the object) therefore presses with exactly the commanded grip. The
  two pads are independent (a thumb and fingers, not a linked gripper) and do
  not collide with each other. The fingers joining pads and palm are not
  modelled as geometry.
* **Arm**: not a body. :meth:`HumanHand.apply` pushes the hand toward the
  commanded pose with the arm's spring-damper, by forces only
  (``data.xfrc_applied``; ``qpos`` is never written during a trial)::

      f   = K_t (p_d - p) + D_t (v_d - v) + f_ff
      tau = K_r quat_error(q_d, q) + D_r (w_d - w) + tau_ff

  about the grasp point, with ``K``, ``D`` from the :class:`Command`
  (``damping=None``: critically damped from the hand's mass and its inertia
  about the CoM, see :meth:`HumanHand.critical_damping`). The hand's own
  weight is cancelled exactly by MuJoCo gravity compensation (``gravcomp = 1``
  on the hand and pad bodies); the weight of a held object is not, it is
  carried by the spring and by the ``wrench_ff`` the behaviour sends.

:meth:`HumanHand.apply` runs every physics tick, so it evaluates this law in a
compiled kernel (:mod:`handoverkit.jit`); the numpy implementation stays as the
reference (``compiled=False``) and the two agree to rounding.

All geoms collide with everything (object, robot, environment) except each
other; contacts between the hand and the robot are how the world detects a
collision.

Default numbers and their sources: :mod:`handoverkit.human.hand`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError, InputError
from handoverkit.human.hand import Q_WORLD_HUMAN_HAND, HumanHandParams
from handoverkit.party import Command
from handoverkit.spatial import cross3, quat_error, quat_error_scalars

__all__ = ["HumanHand", "HumanHandles", "add_human_hand"]


@dataclass(frozen=True)
class HumanHandles:
    """Names of what :func:`add_human_hand` created."""

    prefix: str
    body: str
    joint: str
    site_grasp: str
    palm: str
    pads: tuple[str, str]  # (thumb, finger) geoms
    pad_bodies: tuple[str, str]
    pad_joints: tuple[str, str]
    actuators: tuple[str, str]

    @property
    def geoms(self) -> tuple[str, ...]:
        """Every collision geom of the hand: palm, thumb pad, finger pad."""
        return (self.palm, *self.pads)


def _box_inertia(m: float, size: tuple[float, float, float]) -> list[float]:
    lx, ly, lz = size
    return [m * (ly**2 + lz**2) / 12.0, m * (lx**2 + lz**2) / 12.0, m * (lx**2 + ly**2) / 12.0]


def add_human_hand(
    spec: mujoco.MjSpec,
    *,
    prefix: str = "human/",
    pos: object = (1.0, 0.0, 0.9),
    quat: object = Q_WORLD_HUMAN_HAND,
    params: HumanHandParams | None = None,
    rgba: tuple[float, float, float, float] = (0.93, 0.76, 0.65, 1.0),
) -> HumanHandles:
    """Add the simulated human hand (module docstring) to ``spec``.

    Args:
        spec: the model being built.
        prefix: prefix of every element name.
        pos: initial position of the grasp frame, ``(3,)``, m.
        quat: initial orientation ``(w, x, y, z)`` of the grasp frame.
        params: the hand; defaults to :class:`HumanHandParams` ().
        rgba: skin colour.

    Returns:
        The names of the created elements (pads open at ``max_aperture_m``).
    """
    hp = params or HumanHandParams()
    p = np.asarray(pos, dtype=float)
    q = np.asarray(quat, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ConfigError(f"add_human_hand.pos: expected 3 finite numbers (m), got {pos!r}")
    if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise ConfigError(f"add_human_hand.quat: expected a unit quaternion, got {quat!r}")
    n = {
        "body": f"{prefix}hand",
        "joint": f"{prefix}free",
        "site": f"{prefix}grasp",
        "palm": f"{prefix}palm",
    }
    hand = spec.worldbody.add_body(name=n["body"], pos=p.tolist(), quat=q.tolist(), gravcomp=1.0)
    hand.add_freejoint(name=n["joint"])
    m_palm = hp.mass_kg - 2.0 * hp.pad_mass_kg
    z_palm = -(hp.palm_clearance_m + 0.5 * hp.palm_size_m[2])
    hand.explicitinertial = True
    hand.mass = m_palm
    hand.ipos = [0.0, 0.0, z_palm]
    # The hand's mass spread over a fist-sized box (palm plus curled fingers).
    hand.inertia = _box_inertia(m_palm, (hp.palm_size_m[0], hp.palm_size_m[1], 0.05))
    hand.add_geom(
        name=n["palm"],
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.5 * v for v in hp.palm_size_m],
        pos=[0.0, 0.0, z_palm],
        friction=list(hp.pad_friction),
        condim=4,
        mass=0.0,
        rgba=list(rgba),
    )
    hand.add_site(name=n["site"], size=[0.005, 0, 0])
    half_open = 0.5 * hp.max_aperture_m
    pads, bodies, joints, acts = [], [], [], []
    for side, sign in (("thumb", -1.0), ("finger", 1.0)):
        bname = f"{prefix}{side}"
        # Built open: the body sits at the open position, where q = ref = half_open.
        body = hand.add_body(name=bname, pos=[0.0, sign * half_open, 0.0], gravcomp=1.0)
        jname = f"{prefix}{side}_slide"
        body.add_joint(
            name=jname,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, sign, 0.0],
            range=[0.0, half_open],
            ref=half_open,
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=[0.2, 0.0, 0.0],
            solref_limit=[0.004, 1.0],  # a hard stop: the pads never pass each other
            solimp_limit=[0.99, 0.999, 0.001, 0.5, 2.0],
        )
        body.explicitinertial = True
        body.mass = hp.pad_mass_kg
        body.ipos = [0.0, sign * 0.5 * hp.pad_size_m[1], 0.0]
        body.inertia = _box_inertia(hp.pad_mass_kg, hp.pad_size_m)
        gname = f"{prefix}pad_{side}"
        body.add_geom(
            name=gname,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * v for v in hp.pad_size_m],
            pos=[0.0, sign * 0.5 * hp.pad_size_m[1], 0.0],
            friction=list(hp.pad_friction),
            condim=4,
            mass=0.0,
            rgba=list(rgba),
        )
        aname = f"{prefix}{side}_motor"
        act = spec.add_actuator(name=aname, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        f_max = max(hp.max_grip_force_N, hp.open_force_N)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-f_max, f_max]
        pads.append(gname)
        bodies.append(bname)
        joints.append(jname)
        acts.append(aname)
    spec.add_exclude(bodyname1=bodies[0], bodyname2=bodies[1])
    return HumanHandles(
        prefix=prefix,
        body=n["body"],
        joint=n["joint"],
        site_grasp=n["site"],
        palm=n["palm"],
        pads=(pads[0], pads[1]),
        pad_bodies=(bodies[0], bodies[1]),
        pad_joints=(joints[0], joints[1]),
        actuators=(acts[0], acts[1]),
    )


class HumanHand:
    """Runtime of the human hand in a compiled model: arm forces and grip.

    Call :meth:`apply` once per physics step with the human's
    :class:`~handoverkit.party.Command`; read the hand's state with
    :meth:`pose`, :meth:`twist` and :meth:`width_m`. :meth:`set_initial_state`
    places the hand (and optionally closes it around an object) *before* a
    trial starts; nothing here writes ``qpos`` afterwards.

    :meth:`apply` and :meth:`twist` run a compiled kernel (:mod:`handoverkit.jit`)
    or the numpy reference; both compute the same forces (to rounding).

    Args:
        model: compiled model containing the hand.
        data: its data.
        handles: what :func:`add_human_hand` returned.
        params: the same parameters the hand was built with.
        compiled: use the compiled kernels; ``None``: :data:`handoverkit.jit.ENABLED`.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        handles: HumanHandles,
        params: HumanHandParams | None = None,
        *,
        compiled: bool | None = None,
    ) -> None:
        self.model = model
        self.data = data
        self.handles = handles
        self.params = params or HumanHandParams()
        self.compiled = jit.use_compiled(compiled)
        obj = mujoco.mjtObj

        def idx(kind: mujoco.mjtObj, name: str) -> int:
            i = int(mujoco.mj_name2id(model, kind, name))
            if i < 0:
                raise ConfigError(f"HumanHand: no {kind.name[6:].lower()} named {name!r} in model")
            return i

        self.body_id = idx(obj.mjOBJ_BODY, handles.body)
        j = idx(obj.mjOBJ_JOINT, handles.joint)
        self._qadr = int(model.jnt_qposadr[j])
        self._vadr = int(model.jnt_dofadr[j])
        pj = [idx(obj.mjOBJ_JOINT, n) for n in handles.pad_joints]
        self._pad_q = np.array([int(model.jnt_qposadr[i]) for i in pj])
        self._pad_v = np.array([int(model.jnt_dofadr[i]) for i in pj])
        self._act = np.array([idx(obj.mjOBJ_ACTUATOR, n) for n in handles.actuators])
        self.pad_geom_ids = tuple(idx(obj.mjOBJ_GEOM, n) for n in handles.pads)
        self.geom_ids = tuple(idx(obj.mjOBJ_GEOM, n) for n in handles.geoms)
        self.mass_kg = float(model.body_subtreemass[self.body_id])
        # Smallest principal inertia about the hand's CoM: the fastest rotational mode.
        self._inertia_min = float(np.min(model.body_inertia[self.body_id]))
        self._half_open = 0.5 * self.params.max_aperture_m
        self._v_pad = 0.5 * self.params.closing_speed_mps  # per pad, m/s
        self._dt = float(model.opt.timestep)
        self._k_cached: np.ndarray | None = None
        self._d_cached = np.zeros(6)
        # The kernel's numbers in one array (see _apply_kernel): the grip state
        # (closing flag, pad reference; _closing and _q_ref read and write it),
        # the grip parameters, and the stiffness whose critical damping is in
        # _d_crit (NaN: none yet).
        hp = self.params
        self._kb = np.full(_KB_SIZE, np.nan)
        self._kb[_KB_PRM : _KB_PRM + 9] = (
            hp.max_grip_force_N,
            self._v_pad * self._dt,
            self._v_pad,
            self._closed_ref,
            self._half_open,
            hp.pad_kp_N_per_m,
            hp.pad_kd_Ns_per_m,
            -hp.open_force_N,
            0.5 * hp.centering_N_per_m,
        )
        self._state = self._kb[:2]
        self._k_crit = self._kb[_KB_K : _KB_K + 6]
        self._d_crit = np.zeros(6)
        b = self.body_id
        self._kernel_idx = np.array(
            [b, self._vadr, *self._pad_q, *self._pad_v, *self._act], dtype=np.int64
        )
        # MjData's arrays are fixed buffers: keep them (and the hand's rows) once.
        self._mj_arrays = (
            data.xpos, data.xquat, data.xmat, data.xipos,
            data.qvel, data.qpos, data.xfrc_applied, data.ctrl,
        )  # fmt: skip
        self._qpos, self._qvel, self._xmat = data.qpos, data.qvel, data.xmat
        self._xpos_b, self._xquat_b = data.xpos[b], data.xquat[b]
        self._i_pad_q = (int(self._pad_q[0]), int(self._pad_q[1]))
        # The command's arrays last checked fit for the kernel (float64, (n,), contiguous).
        self._fast: tuple[object, ...] = (None,) * 6
        self.reset()

    # -- state -------------------------------------------------------------

    @property
    def _closing(self) -> bool:
        return bool(self._state[0] != 0.0)

    @_closing.setter
    def _closing(self, value: bool) -> None:
        self._state[0] = 1.0 if value else 0.0

    @property
    def _q_ref(self) -> float:
        return float(self._state[1])

    @_q_ref.setter
    def _q_ref(self, value: float) -> None:
        self._state[1] = value

    def reset(self) -> None:
        """Forget the grip state (pads' reference at their current opening)."""
        self._closing = False
        q = self.data.qpos[self._pad_q]
        self._q_ref = float(np.mean(q))
        self.last_wrench = np.zeros(6)

    def set_initial_state(
        self,
        p_world: object,
        q_world: object = Q_WORLD_HUMAN_HAND,
        width_m: float | None = None,
        closed: bool = False,
    ) -> None:
        """Place the hand and set its opening: an initial condition, before the trial.

        For a trial where the human starts holding the object (h2r), place the
        object with its giver grasp point at ``p_world``, then call this with
        ``width_m = obj.grip_width_m`` and ``closed=True``: the pads start on
        the object's surface and press with the first command's grip force.

        Args:
            p_world: grasp-frame position, ``(3,)``, m.
            q_world: grasp-frame orientation ``(w, x, y, z)``.
            width_m: pad opening; ``None`` keeps the current one.
            closed: start in the closing state (pads pressing from the first tick).
        """
        p = np.asarray(p_world, dtype=float)
        q = np.asarray(q_world, dtype=float)
        if p.shape != (3,) or q.shape != (4,) or not np.all(np.isfinite(np.r_[p, q])):
            raise InputError(
                f"HumanHand.set_initial_state: expected p (3,) and q (4,) finite, got {p!r}, {q!r}"
            )
        d = self.data
        d.qpos[self._qadr : self._qadr + 3] = p
        d.qpos[self._qadr + 3 : self._qadr + 7] = q / np.linalg.norm(q)
        d.qvel[self._vadr : self._vadr + 6] = 0.0
        if width_m is not None:
            w = float(width_m)
            if not (math.isfinite(w) and 0.0 <= w <= self.params.max_aperture_m):
                raise InputError(
                    f"HumanHand.set_initial_state.width_m: expected 0..{self.params.max_aperture_m}"
                    f" m, got {width_m!r}"
                )
            d.qpos[self._pad_q] = 0.5 * w
            d.qvel[self._pad_v] = 0.0
        mujoco.mj_kinematics(self.model, d)
        self.reset()
        self._closing = bool(closed)
        if closed:
            self._q_ref = self._closed_ref

    @property
    def _closed_ref(self) -> float:
        # A pad reference far enough beyond "closed" that the PD saturates at the grip.
        return -self.params.max_grip_force_N / self.params.pad_kp_N_per_m - 0.005

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-frame position ``(3,)`` (m) and orientation ``(w, x, y, z)``, world."""
        return self._xpos_b.copy(), self._xquat_b.copy()

    def twist(self) -> np.ndarray:
        """Grasp-frame twist ``[v; omega]`` in the world frame, ``(6,)``."""
        if self.compiled:
            return _twist_kernel(self._qvel, self._xmat, self._vadr, self.body_id)
        d = self.data
        v = d.qvel[self._vadr : self._vadr + 3]
        w_local = d.qvel[self._vadr + 3 : self._vadr + 6]
        R = d.xmat[self.body_id].reshape(3, 3)
        return np.concatenate((v, R @ w_local))

    def width_m(self) -> float:
        """Opening between the pads' inner faces, m."""
        i0, i1 = self._i_pad_q
        q = self._qpos
        return q.item(i0) + q.item(i1)

    def critical_damping(self, stiffness: np.ndarray) -> np.ndarray:
        """Damping ``(6,)`` for ``stiffness`` ``(6,)`` at the arm's damping ratio.

        Translation: ``2 zeta sqrt(K m)`` with the hand's mass. Rotation: the
        same with the smallest principal inertia about the hand's CoM, the
        fastest rotational mode (an explicit 1 ms update must not overdamp it).
        """
        z = self.params.damping_ratio
        k = np.asarray(stiffness, dtype=float)
        inertia = np.array([self.mass_kg] * 3 + [self._inertia_min] * 3)
        return 2.0 * z * np.sqrt(np.maximum(k, 0.0) * inertia)

    # -- the tick ----------------------------------------------------------

    def apply(self, command: Command) -> None:
        """Turn one command into the arm's wrench on the hand and the pads' forces.

        Writes ``data.xfrc_applied`` of the hand body and ``data.ctrl`` of the two
        pad motors (no ``qpos``). ``command.grip_force_N > 0`` closes the hand
        with that force (clipped to ``max_grip_force_N``), ``0`` opens it.
        """
        if not self.compiled:
            self._apply_reference(command)
            return
        c = command
        p_d, q_d, tw_d = c.p_world_target, c.q_world_target, c.twist_target
        k, damping, ff = c.stiffness, c.damping, c.wrench_ff
        fast = self._fast
        if (
            p_d is not fast[0]
            or q_d is not fast[1]
            or tw_d is not fast[2]
            or k is not fast[3]
            or damping is not fast[4]
            or ff is not fast[5]
        ) and not self._adopt(p_d, q_d, tw_d, k, damping, ff):
            self._apply_reference(command)  # not plain float arrays: the general path
            return
        grip = c.grip_force_N
        if type(grip) is not float:
            try:
                grip = float(grip)
            except (TypeError, ValueError):
                self._apply_reference(command)  # raises as the reference does
                return
        crit = damping is None
        status = _apply_kernel(
            *self._mj_arrays, p_d, q_d, tw_d, k, self._d_crit if damping is None else damping,
            ff, grip, crit, self._kb, self._kernel_idx, self.last_wrench,
        )  # fmt: skip
        if status == _NEW_STIFFNESS:  # a new stiffness: its critical damping, once
            self._k_crit[:] = k
            self._d_crit[:] = self.critical_damping(k)
            status = _apply_kernel(
                *self._mj_arrays, p_d, q_d, tw_d, k, self._d_crit, ff, grip, False,
                self._kb, self._kernel_idx, self.last_wrench,
            )  # fmt: skip
        if status != _OK:
            self._apply_reference(command)  # a bad quaternion: raises the reference's error

    def _adopt(self, *arrays: object) -> bool:
        """Whether the command's arrays can go to the kernel as they are (then remember them)."""
        for i, (a, seen) in enumerate(zip(arrays, self._fast, strict=True)):
            if a is seen or (i == 4 and a is None):  # damping None: critically damped
                continue
            if not (type(a) is np.ndarray and a.dtype == _F64 and a.shape == _SHAPES[i]):
                return False
            flags = a.flags
            if not (flags.c_contiguous and flags.aligned and flags.writeable):
                return False
        self._fast = arrays
        return True

    def _apply_reference(self, command: Command) -> None:
        """The numpy reference of :meth:`apply` (the kernel computes the same)."""
        d, hp = self.data, self.params
        b = self.body_id
        p = d.xpos[b]
        va = self._vadr
        v = d.qvel[va : va + 3]
        w = d.xmat[b].reshape(3, 3) @ d.qvel[va + 3 : va + 6]  # local -> world
        K = command.stiffness
        D = command.damping
        if D is None:
            if self._k_cached is None or not np.array_equal(K, self._k_cached):
                self._k_cached = np.array(K, dtype=float)
                self._d_cached = self.critical_damping(K)
            D = self._d_cached
        tw_d, ff = command.twist_target, command.wrench_ff
        e_rot = quat_error(command.q_world_target, d.xquat[b])
        f = K[:3] * (command.p_world_target - p) + D[:3] * (tw_d[:3] - v) + ff[:3]
        tau = K[3:] * e_rot + D[3:] * (tw_d[3:] - w) + ff[3:]
        # The spring acts at the grasp point; xfrc_applied acts at the CoM.
        d.xfrc_applied[b, :3] = f
        d.xfrc_applied[b, 3:] = tau + cross3(p - d.xipos[b], f)
        self.last_wrench[:3] = f
        self.last_wrench[3:] = tau
        # Grip: speed-limited reference, PD per pad, clipped to [-open, grip].
        grip = min(max(float(command.grip_force_N), 0.0), hp.max_grip_force_N)
        q0, q1 = float(d.qpos[self._pad_q[0]]), float(d.qpos[self._pad_q[1]])
        step = self._v_pad * self._dt
        if grip > 0.0:
            if not self._closing:
                self._closing = True
                self._q_ref = min(self._q_ref, q0, q1)
            self._q_ref = max(self._q_ref - step, self._closed_ref)
            v_ref = -self._v_pad if self._q_ref > self._closed_ref else 0.0
        else:
            if self._closing:
                self._closing = False
                self._q_ref = max(self._q_ref, q0, q1)
            self._q_ref = min(self._q_ref + step, self._half_open)
            v_ref = self._v_pad if self._q_ref < self._half_open else 0.0
        # Closing force (positive closes) = -(force along the joint's opening axis).
        kp, kd, f_open = hp.pad_kp_N_per_m, hp.pad_kd_Ns_per_m, -hp.open_force_N
        # Opposition: the more open pad closes harder and the other yields, so
        # the pinch stays centred on the grasp frame.
        asym = 0.5 * hp.centering_N_per_m * (q0 - q1)
        for i, qi, c in ((0, q0, asym), (1, q1, -asym)):
            fc = kp * (qi - self._q_ref) + kd * (float(d.qvel[self._pad_v[i]]) - v_ref)
            d.ctrl[self._act[i]] = -(min(max(fc, f_open), grip) + c)

    @property
    def closing(self) -> bool:
        """Whether the pads are currently commanded closed."""
        return self._closing


# -- compiled kernels (the numpy reference: HumanHand._apply_reference, .twist) --

_OK, _BAD_QUAT, _NEW_STIFFNESS = 0, 1, 2
_KB_PRM, _KB_K, _KB_SIZE = 2, 11, 17  # layout of HumanHand._kb (see _apply_kernel)
_F64 = np.dtype(np.float64)
_SHAPES = ((3,), (4,), (6,), (6,), (6,), (6,))  # p, q, twist, K, D, wrench_ff


@jit.njit
def _pymax(a: float, b: float) -> float:
    # Python's max(a, b): a unless b is larger (so a NaN in a is kept, in b ignored).
    return b if b > a else a


@jit.njit
def _pymin(a: float, b: float) -> float:
    return b if b < a else a


@jit.njit
def _apply_kernel(
    xpos: np.ndarray,
    xquat: np.ndarray,
    xmat: np.ndarray,
    xipos: np.ndarray,
    qvel: np.ndarray,
    qpos: np.ndarray,
    xfrc: np.ndarray,
    ctrl: np.ndarray,
    p_d: np.ndarray,
    q_d: np.ndarray,
    tw_d: np.ndarray,
    k: np.ndarray,
    dmp: np.ndarray,
    ff: np.ndarray,
    grip_cmd: float,
    crit: bool,
    kb: np.ndarray,
    idx: np.ndarray,
    wrench: np.ndarray,
) -> int:
    """:meth:`HumanHand._apply_reference`, operation for operation, on scalars.

    MjData's arrays, then the command's (``dmp``: its damping, or with
    ``crit`` the critical damping of the stiffness in ``kb``), then ``kb``:
    closing flag and pad reference (updated), max grip, reference step per
    tick, pad speed, closed and open references, kp, kd, -open force,
    centring / 2, the stiffness ``dmp`` is critical for; ``idx``: body,
    free-joint dof address, pad qpos (2), pad dofs (2), pad actuators (2);
    ``wrench``: gets ``[f; tau]`` at the grasp point.

    Returns:
        ``_OK``; ``_BAD_QUAT`` (a quaternion not finite or not unit; nothing
        written); ``_NEW_STIFFNESS`` (``crit`` and ``k`` is not the stiffness
        in ``kb``: recompute the damping; nothing written).
    """
    if crit:
        for i in range(6):
            if not k[i] == kb[_KB_K + i]:  # NaN never matches, as in np.array_equal
                return _NEW_STIFFNESS
    b = idx[0]
    va = idx[1]
    ok, e0, e1, e2 = quat_error_scalars(
        q_d[0], q_d[1], q_d[2], q_d[3], xquat[b, 0], xquat[b, 1], xquat[b, 2], xquat[b, 3]
    )
    if not ok:
        return _BAD_QUAT
    e = (e0, e1, e2)
    # The spring-damper at the grasp point; omega = R omega_local.
    r = xmat[b]
    wl0, wl1, wl2 = qvel[va + 3], qvel[va + 4], qvel[va + 5]
    w = (
        r[0] * wl0 + r[1] * wl1 + r[2] * wl2,
        r[3] * wl0 + r[4] * wl1 + r[5] * wl2,
        r[6] * wl0 + r[7] * wl1 + r[8] * wl2,
    )
    f0 = k[0] * (p_d[0] - xpos[b, 0]) + dmp[0] * (tw_d[0] - qvel[va]) + ff[0]
    f1 = k[1] * (p_d[1] - xpos[b, 1]) + dmp[1] * (tw_d[1] - qvel[va + 1]) + ff[1]
    f2 = k[2] * (p_d[2] - xpos[b, 2]) + dmp[2] * (tw_d[2] - qvel[va + 2]) + ff[2]
    t0 = k[3] * e[0] + dmp[3] * (tw_d[3] - w[0]) + ff[3]
    t1 = k[4] * e[1] + dmp[4] * (tw_d[4] - w[1]) + ff[4]
    t2 = k[5] * e[2] + dmp[5] * (tw_d[5] - w[2]) + ff[5]
    # xfrc_applied acts at the CoM: add (p - p_com) x f.
    a0, a1, a2 = xpos[b, 0] - xipos[b, 0], xpos[b, 1] - xipos[b, 1], xpos[b, 2] - xipos[b, 2]
    xfrc[b, 0] = f0
    xfrc[b, 1] = f1
    xfrc[b, 2] = f2
    xfrc[b, 3] = t0 + (a1 * f2 - a2 * f1)
    xfrc[b, 4] = t1 + (a2 * f0 - a0 * f2)
    xfrc[b, 5] = t2 + (a0 * f1 - a1 * f0)
    wrench[0], wrench[1], wrench[2] = f0, f1, f2
    wrench[3], wrench[4], wrench[5] = t0, t1, t2
    # The grip.
    grip_max, step, v_pad, closed_ref = kb[2], kb[3], kb[4], kb[5]
    half_open, kp, kd, f_open, half_centering = kb[6], kb[7], kb[8], kb[9], kb[10]
    grip = _pymin(_pymax(grip_cmd, 0.0), grip_max)
    q0, q1 = qpos[idx[2]], qpos[idx[3]]
    q_ref = kb[1]
    if grip > 0.0:
        if kb[0] == 0.0:
            kb[0] = 1.0
            q_ref = _pymin(_pymin(q_ref, q0), q1)
        q_ref = _pymax(q_ref - step, closed_ref)
        v_ref = -v_pad if q_ref > closed_ref else 0.0
    else:
        if kb[0] != 0.0:
            kb[0] = 0.0
            q_ref = _pymax(_pymax(q_ref, q0), q1)
        q_ref = _pymin(q_ref + step, half_open)
        v_ref = v_pad if q_ref < half_open else 0.0
    kb[1] = q_ref
    asym = half_centering * (q0 - q1)
    fc = kp * (q0 - q_ref) + kd * (qvel[idx[4]] - v_ref)
    ctrl[idx[6]] = -(_pymin(_pymax(fc, f_open), grip) + asym)
    fc = kp * (q1 - q_ref) + kd * (qvel[idx[5]] - v_ref)
    ctrl[idx[7]] = -(_pymin(_pymax(fc, f_open), grip) - asym)
    return _OK


@jit.njit
def _twist_kernel(qvel: np.ndarray, xmat: np.ndarray, va: int, b: int) -> np.ndarray:
    """:meth:`HumanHand.twist`'s reference on scalars: ``[v; R omega_local]``."""
    out = np.empty(6)
    r = xmat[b]
    wl0, wl1, wl2 = qvel[va + 3], qvel[va + 4], qvel[va + 5]
    out[0], out[1], out[2] = qvel[va], qvel[va + 1], qvel[va + 2]
    out[3] = r[0] * wl0 + r[1] * wl1 + r[2] * wl2
    out[4] = r[3] * wl0 + r[4] * wl1 + r[5] * wl2
    out[5] = r[6] * wl0 + r[7] * wl1 + r[8] * wl2
    return out


def _warm_up() -> None:
    """Compile (or load) the kernels with the argument types a trial uses."""
    x2 = np.zeros((2, 3))
    q2 = np.array([[1.0, 0.0, 0.0, 0.0]] * 2)
    m2 = np.tile(np.eye(3).ravel(), (2, 1))
    v = np.zeros(8)
    idx = np.array([1, 0, 6, 7, 6, 7, 0, 1], dtype=np.int64)
    kb = np.zeros(_KB_SIZE)
    for crit in (True, False):
        _apply_kernel(
            x2, q2, m2, x2, v, v, np.zeros((2, 6)), np.zeros(2), np.zeros(3), q2[0].copy(),
            np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), 1.0, crit, kb, idx, np.zeros(6),
        )  # fmt: skip
    _twist_kernel(v, m2, 0, 1)


jit.on_warm_up(_warm_up)
