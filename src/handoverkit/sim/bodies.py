"""The bodies of a scene: a robot (arm, hand, wrist F/T, its low-level laws) or a person's hand.

A body is what a :class:`~handoverkit.party.Party` drives. Each body

* declares its sensors (:attr:`sensors`, made by :meth:`make_sensors` from the
  trial's generator) with their rates, latencies and noise;
* is offered the true values every tick (:meth:`push_sensors`: its own
  wrench and pads, its partner's hand, the object) and builds its party's
  :class:`~handoverkit.party.Observation` from *delivered* samples only
  (:meth:`observe`);
* turns its party's :class:`~handoverkit.party.Command` into actuation
  (:meth:`apply`): a robot through the Cartesian impedance law and the
  gripper law into joint torques and finger forces; a person through its
  compliant arm into forces on its hand;
* names the columns it records each tick (:meth:`columns`, relative to its
  role's prefix) and writes them (:meth:`values`).

What each kind senses:

============  =====================================  ==========================
body          sensor                                 preset (``SensorsConfig``)
============  =====================================  ==========================
robot         wrist F/T (sensor frame, raw)          ``ft``: 1 kHz, 1 ms
robot         finger pads: normal, tangential force  ``finger``: 500 Hz, 2 ms
robot         tactile fingertips: 6-D pad wrench     ``tactile``: 500 Hz, 2 ms
robot         tracker of the partner's hand          ``tracker``: 120 Hz, 10 ms
robot         eye-in-hand RGB-D camera (optional)    ``camera``: 60 Hz, 1/60 s
person        fingertips: normal, tangential force   ``touch``: 500 Hz, 60 ms
person        fingertips: net force, world frame     ``touch``: 500 Hz, 60 ms
person        sight of the partner's hand            ``vision``: 60 Hz, 100 ms
person        sight of the object                    ``vision``: 60 Hz, 100 ms
============  =====================================  ==========================

Proprioception (a robot's joint encoders and kinematics, a person's sense of
its own hand) is exact and immediate. Pads register every contact, not only
the object's (:class:`~handoverkit.sim.contacts.ContactMonitor`). A robot's
tactile fingertips (seed 004 II-A, SUNTouch) deliver
:attr:`~handoverkit.party.Observation.finger_wrench`, recorded on
``/<role>/finger/wrench`` (``6 n_fingers`` columns, finger after finger); their
noise is drawn from a child of the trial's generator (``Generator.spawn``),
so they leave the other sensors' streams as they were.

A robot with an eye-in-hand camera (seed 004 II-B; ``camera`` given) captures
a frame at ``t0 + k / rate_hz`` from its sensors' reset (the first tick at or
after each instant): it asks its renderer (attached by the world,
:class:`~handoverkit.sim.camera.CameraRenderer`) for a render of that tick's
joint positions and keeps the camera pose its own kinematics give then (the
TCP pose composed with the mounting). The frame arrives in
:attr:`~handoverkit.party.Observation.camera` from the first tick at or after
``stamp + delivery_delay_s`` (:class:`~handoverkit.sim.sensors.CameraStream`),
and its capture stamp is recorded on the sparse ``/<role>/camera/stamp`` at
the tick it arrives. Its noise seeds come from a child of the tactile
fingertips' stream, so every other stream, this body's and the next
bodies', stays as it was with or without a camera.

A robot's gripper accepts a new grip-force command at
``GripperParams.command_rate_hz`` (50 Hz, the WSG-50 of seed 004 IV): the
body samples ``Command.grip_force_N`` on the first tick and every ``1 /
rate`` after, and holds it in between, while the finger force law
(:class:`~handoverkit.control.gripper.GripperController`) runs every tick on
the held value. The held value is recorded on ``/<role>/grip/force_accepted``
beside the party's ``grip/force_cmd``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Protocol

import mujoco
import numpy as np

from handoverkit.control.gripper import GripperController
from handoverkit.control.impedance import ImpedanceController
from handoverkit.errors import ConfigError
from handoverkit.hands import HandParams
from handoverkit.human.hand import HumanHandParams
from handoverkit.party import CameraFrame, Command, Observation, TrackedPose
from handoverkit.perception.gestures import EyeInHandCamera
from handoverkit.sim.arm import Arm, ArmState
from handoverkit.sim.human_hand import HumanHand
from handoverkit.sim.sensors import CameraStream, SampledSensor, SensorParams, SensorsConfig
from handoverkit.spatial import quat_mul, rotate

__all__ = ["Body", "HumanBody", "RobotBody"]

_POSE_NOISE_MASK = np.array([1, 1, 1, 0, 0, 0, 0], dtype=bool)
"""Pose sensors add noise to the position only (the quaternion stays unit)."""

_COMMON_COLUMNS: tuple[tuple[str, int], ...] = (
    ("ee/pose", 7),
    ("ee/twist", 6),
    ("grip/force_cmd", 1),
    ("grip/force", 1),
    ("grip/width", 1),
    ("cmd/pose", 7),
    ("cmd/twist", 6),
    ("step_us", 1),
)


class Body(Protocol):
    """What the world needs of a body (see the module docstring)."""

    name: str
    kind: str  # "robot" or "human"
    root_body: int  # MuJoCo id of the body's root (its geoms are that subtree's)
    pad_geoms: tuple[int, ...]  # finger pad geom ids, in the order of the readings

    def make_sensors(self, config: SensorsConfig, rng: np.random.Generator) -> None: ...
    def sensors(self) -> tuple[SampledSensor, ...]: ...
    def hand_pose(self) -> np.ndarray: ...
    def push_sensors(self, t: float, contacts: Any, partner: Body, object_pose: Any) -> None: ...
    def observe(self, t: float, cues: tuple[str, ...]) -> Observation: ...
    def apply(self, cmd: Command) -> None: ...
    def columns(self) -> list[tuple[str, int]]: ...
    def sparse_columns(self) -> list[tuple[str, int]]: ...
    def values(self, obs: Observation, cmd: Command, step_us: float, out: list[float]) -> None: ...


class _PoseCache:
    """Delivered pose samples as :class:`TrackedPose`, built once per sample."""

    def __init__(self) -> None:
        self._poses: dict[str, TrackedPose] = {}

    def get(self, key: str, sample: np.ndarray | None, stamp: float) -> TrackedPose | None:
        if sample is None:
            return None
        cached = self._poses.get(key)
        if cached is not None and cached.stamp_s == stamp:
            return cached
        q = sample[3:7]
        n = float(np.sqrt(q @ q))
        q = q / n if math.isfinite(n) and n > 0 else q.copy()
        pose = TrackedPose(stamp_s=float(stamp), p_world=sample[:3].copy(), q_world=q)
        self._poses[key] = pose
        return pose


def _common_values(obs: Observation, cmd: Command, step_us: float, v: list[float]) -> None:
    """The columns of :data:`_COMMON_COLUMNS`, in order."""
    v += obs.p_world_ee.tolist()
    v += obs.q_world_ee.tolist()
    v += obs.twist_world_ee.tolist()
    v.append(cmd.grip_force_N)
    fn = obs.finger_normal_N
    v.append(math.nan if fn is None else 0.5 * float(fn[0] + fn[1]))
    v.append(obs.gripper_width_m)
    v += cmd.p_world_target.tolist()
    v += cmd.q_world_target.tolist()
    v += cmd.twist_target.tolist()
    v.append(step_us)


def _per_pad(params: SensorParams, n_pads: int) -> SensorParams:
    """``params`` with its 6-channel figures repeated for each of ``n_pads`` wrenches."""
    changes: dict[str, Any] = {}
    for name in ("noise_std", "bias", "bias_std", "drift_per_s"):
        v = np.asarray(getattr(params, name), dtype=float)
        if v.ndim == 1 and v.shape[0] == 6:
            changes[name] = tuple(np.tile(v, n_pads).tolist())
    return dataclasses.replace(params, **changes)


class RobotBody:
    """A torque-controlled arm with a parallel hand and a wrist F/T sensor.

    Args:
        name: the body's name in the scene (``"robot"``, ``"right"``...).
        arm: runtime access to the arm in the compiled model.
        hand: the hand's description.
        impedance: the Cartesian impedance law (seed 001 eq. 2-4) of this arm.
        gripper: the gripper force law of this hand.
        root_body: MuJoCo id of the arm's base body.
        pad_geoms: the hand's pad geom ids.
        grip_command_rate_hz: rate at which the gripper accepts a new grip
            force, Hz (``GripperParams.command_rate_hz``; the module docstring).
        camera: its eye-in-hand camera's mounting and intrinsics, or ``None``.
        camera_name: that camera's name in the model.
    """

    kind = "robot"

    def __init__(
        self,
        name: str,
        arm: Arm,
        hand: HandParams,
        impedance: ImpedanceController,
        gripper: GripperController,
        root_body: int,
        pad_geoms: tuple[int, ...],
        grip_command_rate_hz: float = 50.0,
        camera: EyeInHandCamera | None = None,
        camera_name: str | None = None,
    ) -> None:
        if (camera is None) != (camera_name is None):
            raise ConfigError(
                f"RobotBody({name!r}): expected both camera and camera_name or neither, "
                f"got camera={camera!r}, camera_name={camera_name!r}"
            )
        self.name = name
        self.arm = arm
        self.hand = hand
        self.impedance = impedance
        self.gripper = gripper
        self.root_body = root_body
        self.pad_geoms = pad_geoms
        self.tau = np.zeros(arm.n_joints)
        self._state: ArmState | None = None
        self._state_fresh = False
        self._poses = _PoseCache()
        self._ft_absent = [0.0] + [math.nan] * 6
        self._wrench_absent = [0.0] + [math.nan] * (6 * len(pad_geoms))
        # The gripper's command hold: a new grip force every grip_period ticks.
        self.grip_period = max(1, round(1.0 / (float(grip_command_rate_hz) * gripper.dt_s)))
        self.grip_force_held_N = 0.0
        self._grip_tick = 0
        self._wrench_sample: np.ndarray | None = None
        self._wrench: np.ndarray | None = None
        self._wrench_row: list[float] = self._wrench_absent
        self.camera = camera
        self.camera_name = camera_name
        self.camera_stream: CameraStream | None = None
        """The camera's timing (after :meth:`make_sensors`); the world attaches its renderer."""
        self._frame_recorded: CameraFrame | None = None

    def make_sensors(self, config: SensorsConfig, rng: np.random.Generator) -> None:
        """Draw this body's sensors (biases, noise streams) from ``rng``."""
        self.ft = SampledSensor(config.ft, 6, rng)
        self.fingers = SampledSensor(config.finger, 2 * len(self.pad_geoms), rng)
        self.tracker = SampledSensor(config.tracker, 7, rng, noise_mask=_POSE_NOISE_MASK)
        k = len(self.pad_geoms)
        (own,) = rng.spawn(1)  # a child stream: the draws above stay as they were
        self.tactile = SampledSensor(_per_pad(config.tactile, k), 6 * k, own)
        self.camera_stream = None
        if self.camera is not None:
            # A child of the tactile stream: spawning leaves its draws and the
            # children ``rng`` gives later (the next bodies') as they were.
            (eye,) = own.spawn(1)
            self.camera_stream = CameraStream(config.camera, eye)
        self._frame_recorded = None
        self._wrench_sample, self._wrench, self._wrench_row = None, None, self._wrench_absent
        self.grip_force_held_N, self._grip_tick = 0.0, 0

    def sensors(self) -> tuple[SampledSensor, ...]:
        """Every sensor of the body."""
        return (self.ft, self.fingers, self.tracker, self.tactile)

    def hand_pose(self) -> np.ndarray:
        """True TCP pose ``[p; q]`` ``(7,)`` (what a partner's sensors observe)."""
        p, q = self.arm.tcp_pose()
        return np.concatenate((p, q))

    def push_sensors(self, t: float, contacts: Any, partner: Body, object_pose: Any) -> None:
        """Offer this tick's true values to the sensors that are due."""
        self.ft.push(t, self.arm.ft_wrench_tool_on_arm())
        if self.fingers.due(t):
            n, s = contacts.pad_normal_N[self.name], contacts.pad_tangential_N[self.name]
            self.fingers.push(t, np.concatenate((n, s)))
        if self.tactile.due(t):
            self.tactile.push(t, contacts.pad_wrench[self.name].ravel())
        if self.tracker.due(t):
            self.tracker.push(t, partner.hand_pose())
        eye = self.camera_stream
        if eye is not None and eye.due(t):
            cam = self.camera
            assert cam is not None  # a stream exists only with a camera
            p, q = self.arm.tcp_pose()  # the robot's own kinematics at capture
            p_cam = p + rotate(q, cam.p_tcp_cam)
            eye.capture(t, self.arm.data.qpos, p_cam, quat_mul(q, cam.q_tcp_cam))

    def observe(self, t: float, cues: tuple[str, ...]) -> Observation:
        """The robot's observation: encoders, kinematics, F/T, pads, the tracked partner, camera."""
        s = self.arm.read_state()  # overwritten next tick: the observation gets copies
        self._state, self._state_fresh = s, True  # apply() this tick reuses it
        p_ft, q_ft = self.arm.ft_pose()
        w, _ = self.ft.read(t)
        fingers, _ = self.fingers.read(t)
        tracked, stamp = self.tracker.read(t)
        tactile, _ = self.tactile.read(t)
        if tactile is not self._wrench_sample:  # a new sample: one array, shared until the next
            self._wrench_sample = tactile
            self._wrench = None if tactile is None else tactile.reshape(-1, 6).copy()
            self._wrench_row = self._wrench_absent if tactile is None else [1.0, *tactile.tolist()]
        k = len(self.pad_geoms)
        return Observation(
            t_s=t,
            p_world_ee=s.p_world_tcp.copy(),
            q_world_ee=s.q_world_tcp.copy(),
            twist_world_ee=s.twist_tcp.copy(),
            wrench_ft=None if w is None else w.copy(),
            q_world_ft=q_ft,
            p_world_ft=p_ft,
            gripper_width_m=s.width,
            finger_normal_N=None if fingers is None else fingers[:k].copy(),
            finger_tangential_N=None if fingers is None else fingers[k:].copy(),
            finger_wrench=self._wrench,
            partner=self._poses.get("tracker", tracked, stamp),
            camera=None if self.camera_stream is None else self.camera_stream.read(t),
            cues=cues,
        )

    def apply(self, cmd: Command) -> None:
        """Impedance law and gripper law -> actuator controls (joint torques in :attr:`tau`).

        The grip force is taken from ``cmd`` only every :attr:`grip_period`
        ticks (the gripper's command rate) and held in between.
        """
        arm = self.arm
        # Pose, twist, J, M, bias, q, dq, fingers: one buffer, one call; read by
        # observe() earlier this tick when the party decided (the state of one
        # tick does not change between a party's step and the actuation).
        s = self._state if self._state_fresh and self._state is not None else arm.read_state()
        self._state_fresh = False
        if cmd.joint_torque is not None:  # a torque-level controller; the arm adds gravity
            tau = cmd.joint_torque + arm.gravity()
        else:
            tau = self.impedance.torque(
                s.J, s.twist_tcp, s.p_world_tcp, s.q_world_tcp, cmd, s.bias, s.M, s.q, s.dq
            )
        self.tau = arm.set_torque(tau)
        if self._grip_tick == 0:
            self.grip_force_held_N = cmd.grip_force_N
        self._grip_tick = self._grip_tick + 1 if self._grip_tick + 1 < self.grip_period else 0
        grip = self.gripper.step(s.width, s.finger_q, s.finger_dq, self.grip_force_held_N)
        arm.set_finger_forces(grip)

    def columns(self) -> list[tuple[str, int]]:
        """Columns recorded every tick, relative to the role's prefix."""
        n = self.arm.n_joints
        return [
            *_COMMON_COLUMNS,
            ("joint/position", n),
            ("joint/effort", n),
            ("grip/force_accepted", 1),
        ]

    def sparse_columns(self) -> list[tuple[str, int]]:
        """Columns recorded from their first delivered sample on.

        With a camera also ``camera/stamp``: a frame's capture time, s,
        recorded at the tick the frame arrives (only then).
        """
        cols = [("ft/wrench", 6), ("finger/wrench", 6 * len(self.pad_geoms))]
        if self.camera is not None:
            cols.append(("camera/stamp", 1))
        return cols

    def values(self, obs: Observation, cmd: Command, step_us: float, out: list[float]) -> None:
        """Append this tick's values in :meth:`columns` then :meth:`sparse_columns` order."""
        _common_values(obs, cmd, step_us, out)
        out += self.arm.q().tolist()
        out += self.tau.tolist()
        out.append(self.grip_force_held_N)
        w = obs.wrench_ft
        if w is None:
            out += self._ft_absent
        else:
            out.append(1.0)  # the sparse topic's presence column
            out += w.tolist()
        fw = obs.finger_wrench
        if fw is self._wrench:  # the last observe()'s sample: its row is built
            out += self._wrench_row  # presence column, then the tactile sample
        elif fw is None:
            out += self._wrench_absent
        else:
            out.append(1.0)
            out += fw.ravel().tolist()
        if self.camera is not None:
            frame = obs.camera
            if frame is not None and frame is not self._frame_recorded:  # arrived this tick
                self._frame_recorded = frame
                out += (1.0, frame.stamp_s)
            else:
                out += (0.0, math.nan)


class HumanBody:
    """A simulated person's compliant hand and arm, and its senses.

    Args:
        name: the body's name in the scene (``"human"``, ``"human_b"``...).
        hand: the hand's plant in the compiled model.
        params: its physical parameters.
        model: the compiled model (for the object's frame).
        root_body: MuJoCo id of the hand's body.
    """

    kind = "human"

    def __init__(self, name: str, hand: HumanHand, params: HumanHandParams, root_body: int) -> None:
        self.name = name
        self.hand = hand
        self.params = params
        self.root_body = root_body
        self.pad_geoms = tuple(hand.pad_geom_ids)
        self._poses = _PoseCache()
        self._row: list[float] | None = None
        self._row_obs: Observation | None = None
        self._row_cmd: Command | None = None

    def make_sensors(self, config: SensorsConfig, rng: np.random.Generator) -> None:
        """Draw this body's senses (biases, noise streams) from ``rng``."""
        self.touch = SampledSensor(config.touch, 2 * len(self.pad_geoms), rng)
        self.sight_partner = SampledSensor(config.vision, 7, rng, noise_mask=_POSE_NOISE_MASK)
        self.sight_object = SampledSensor(config.vision, 7, rng, noise_mask=_POSE_NOISE_MASK)
        (own,) = rng.spawn(1)  # a child stream: the draws above stay as they were
        self.touch_force = SampledSensor(config.touch, 3, own)

    def sensors(self) -> tuple[SampledSensor, ...]:
        """Every sense of the body."""
        return (self.touch, self.sight_partner, self.sight_object, self.touch_force)

    def hand_pose(self) -> np.ndarray:
        """True grasp-frame pose of the hand ``[p; q]`` ``(7,)``."""
        p, q = self.hand.pose()
        return np.concatenate((p, q))

    def push_sensors(self, t: float, contacts: Any, partner: Body, object_pose: Any) -> None:
        """Offer this tick's true values to the senses that are due."""
        if self.touch.due(t):
            n, s = contacts.pad_normal_N[self.name], contacts.pad_tangential_N[self.name]
            self.touch.push(t, np.concatenate((n, s)))
        if self.touch_force.due(t):
            self.touch_force.push(t, contacts.pad_force_world_N[self.name].sum(axis=0))
        if self.sight_partner.due(t):
            self.sight_partner.push(t, partner.hand_pose())
        if self.sight_object.due(t):
            # What a person sees is the object (its frame), not its centre of mass.
            self.sight_object.push(t, object_pose())

    def observe(self, t: float, cues: tuple[str, ...]) -> Observation:
        """The person's observation: its own hand, touch, and what it sees."""
        hand = self.hand
        p, q = hand.pose()
        touch, _ = self.touch.read(t)
        force, _ = self.touch_force.read(t)
        seen_partner, st_p = self.sight_partner.read(t)
        seen_obj, st_o = self.sight_object.read(t)
        k = len(self.pad_geoms)
        return Observation(
            t_s=t,
            p_world_ee=p,
            q_world_ee=q,
            twist_world_ee=hand.twist(),
            gripper_width_m=hand.width_m(),
            finger_normal_N=None if touch is None else touch[:k].copy(),
            finger_tangential_N=None if touch is None else touch[k:].copy(),
            touch_force_world_N=None if force is None else force.copy(),
            partner=self._poses.get("partner", seen_partner, st_p),
            object=self._poses.get("object", seen_obj, st_o),
            cues=cues,
        )

    def apply(self, cmd: Command) -> None:
        """The compliant arm and grip: forces on the hand, never a pose."""
        self.hand.apply(cmd)

    def columns(self) -> list[tuple[str, int]]:
        """Columns recorded every tick, relative to the role's prefix."""
        return list(_COMMON_COLUMNS)

    def sparse_columns(self) -> list[tuple[str, int]]:
        """None: a person has no sparse channel."""
        return []

    def values(self, obs: Observation, cmd: Command, step_us: float, out: list[float]) -> None:
        """Append this tick's values in :meth:`columns` order.

        They change only when the person decides (every few ticks): between
        decisions the last row is reused, with this tick's ``step_us``.
        """
        cached = self._row
        if cached is None or obs is not self._row_obs or cmd is not self._row_cmd:
            cached = []
            _common_values(obs, cmd, step_us, cached)
            self._row, self._row_obs, self._row_cmd = cached, obs, cmd
        cached[-1] = step_us  # step_us is the last common column
        out += cached


def body_root(model: mujoco.MjModel, name: str) -> int:
    """Id of the MuJoCo body named ``name`` (a body's root)."""
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name))
