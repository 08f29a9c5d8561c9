"""Runtime access to one torque-controlled arm (and its hand) in a compiled MuJoCo model.

:class:`ArmHandles` names everything a builder (:func:`handoverkit.sim.panda.add_panda`,
:func:`handoverkit.sim.mjcf_arm.add_mjcf_arm`) put into a spec; :class:`Arm`
binds those names to a ``(model, data)`` pair once, resolving qpos/qvel/dof
addresses, actuator, site and sensor ids, and preallocating the Jacobian and
mass-matrix buffers, so its per-tick methods run at 1 kHz without name lookups.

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

from handoverkit.errors import ConfigError, InputError, NotAvailableError, require_finite

if TYPE_CHECKING:
    from handoverkit.sim.panda import HandParams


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


class Arm:
    """One arm (and hand) of a compiled model, bound to its ``(model, data)``.

    Args:
        model: compiled model.
        data: its data (the live simulation state; :meth:`ik` never touches it).
        handles: names from the builder.

    Raises:
        ConfigError: a named element is missing, or an arm joint is not a
            hinge or slide joint.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, handles: ArmHandles) -> None:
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

    # ----------------------------------------------------------------- state
    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return self.handles.n_joints

    def q(self) -> np.ndarray:
        """Arm joint positions, ``(n,)``, rad (a copy)."""
        return self.data.qpos[self._qadr].copy()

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
        mujoco.mju_mat2Quat(self._quat, self.data.site_xmat[site])
        return self.data.site_xpos[site].copy(), self._quat.copy()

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
        if tau.shape != (self.n_joints,):
            raise InputError(f"Arm.set_torque: expected shape ({self.n_joints},), got {tau.shape}")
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
        if ctrl.shape != (2,) or not math.isfinite(float(ctrl[0] + ctrl[1])):
            raise InputError(f"Arm.set_finger_forces: expected 2 finite forces, got {ctrl!r}")
        f = self._f_max
        self.data.ctrl[self._fa] = (
            min(max(float(ctrl[0]), -f), f),
            min(max(float(ctrl[1]), -f), f),
        )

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
