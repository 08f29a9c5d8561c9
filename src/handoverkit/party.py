"""The one interface every handover participant implements.

A robot controller and the simulated human are both a :class:`Party`: each
tick it receives an :class:`Observation` (what *that* party can sense, never
simulator ground truth) and returns a :class:`Command` (a Cartesian target
with impedance, a feed-forward wrench and a grip force). Robot-to-human,
human-to-robot and robot-to-robot are the same loop with different pairings,
and the same ``step`` can be driven from a real robot's 1 kHz callback.

Frames: every pose, twist and wrench is in the world frame (z up) unless the
name says otherwise; quaternions are ``(w, x, y, z)``; twists are
``[v; omega]`` and wrenches ``[f; tau]``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from handoverkit.errors import ConfigError


class Role(enum.Enum):
    """Which side of the handover a party is on."""

    GIVER = "giver"
    RECEIVER = "receiver"

    @property
    def other(self) -> Role:
        """The partner's role."""
        return Role.RECEIVER if self is Role.GIVER else Role.GIVER

    @classmethod
    def parse(cls, name: str | Role) -> Role:
        """Return the role named ``name`` (``"giver"`` or ``"receiver"``)."""
        if isinstance(name, Role):
            return name
        try:
            return cls(str(name).lower())
        except ValueError:
            raise ConfigError(
                f"role: expected one of {[r.value for r in cls]}, got {name!r}"
            ) from None


@dataclass(slots=True)
class TrackedPose:
    """One sample of a motion tracker (e.g. OptiTrack on the partner's wrist).

    Attributes:
        stamp_s: time the pose was *measured*; it reaches the controller
            ``latency`` later.
        p_world: position, shape ``(3,)``, m.
        q_world: orientation ``(w, x, y, z)``, shape ``(4,)``.
    """

    stamp_s: float
    p_world: np.ndarray
    q_world: np.ndarray


@dataclass(frozen=True, slots=True, eq=False)
class CameraFrame:
    """One frame of a robot's eye-in-hand RGB-D camera (seed 004 II-B: a RealSense D435i).

    A frame reaches the observation one camera period after it was captured
    (a real camera's exposure, readout and transfer); ``stamp_s`` is the
    capture instant. The camera's pose at capture comes from the robot's own
    kinematics at that instant and its hand-eye calibration (what a ROS tf
    lookup at the image stamp gives), never from the simulator. The intrinsics
    are the controller's calibration
    (:class:`~handoverkit.perception.gestures.EyeInHandCamera`).

    Attributes:
        stamp_s: capture time, s.
        rgb: colour image ``(h, w, 3)`` uint8, RGB.
        depth_m: depth along the optical axis aligned to ``rgb``, ``(h, w)``
            float32, m; 0 where the sensor has no depth.
        p_world_cam: camera origin at capture, ``(3,)``, m.
        q_world_cam: camera orientation at capture ``(w, x, y, z)``, OpenCV
            axes (``z`` forward, ``x`` right, ``y`` down), ``(4,)``.

    The arrays are shared by every observation until the next frame: do not
    write them. A new frame is a new object (``frame is not last_frame``).
    """

    stamp_s: float
    rgb: np.ndarray
    depth_m: np.ndarray
    p_world_cam: np.ndarray
    q_world_cam: np.ndarray


@dataclass(slots=True)
class Observation:
    """What one party senses at one control tick.

    Sensor fields hold the most recent sample that has *arrived* (after the
    sensor's latency); a field is ``None`` until the first sample arrives.
    A sample the sensor marked bad arrives as NaN: consumers must check and
    are expected to hold their last good estimate.

    Attributes:
        t_s: time of this tick, s.
        p_world_ee: end-effector (grasp centre) position, ``(3,)``, m.
        q_world_ee: end-effector orientation ``(w, x, y, z)``, ``(4,)``.
        twist_world_ee: end-effector twist ``[v; omega]``, ``(6,)``, m/s, rad/s.
        wrench_ft: raw wrist force/torque reading in the *sensor* frame,
            ``(6,)``, N and N m (bias and noise included; taring is the
            estimator's job).
        q_world_ft: orientation of the F/T sensor frame, ``(4,)``.
        p_world_ft: position of the F/T sensor origin, ``(3,)``, m.
        gripper_width_m: opening of the hand, m.
        finger_normal_N: per-finger normal force, ``(n_fingers,)``, N.
        finger_tangential_N: per-finger tangential force magnitude,
            ``(n_fingers,)``, N.
        finger_wrench: per-finger 6-D contact wrench of a tactile fingertip
            (seed 004 II-A), ``(n_fingers, 6)``: ``[f_n, f_t1, f_t2, tau_n,
            tau_1, tau_2]``, N and N m, in that pad's frame ``(n, t1, t2)``
            (right-handed, ``n`` the pad's inward normal, toward the opposite
            finger; for a parallel hand ``t1`` is the hand's x axis and ``t2 =
            n x t1``, so ``t2`` is the approach axis on one finger and its
            opposite on the other), about the pad's centre. It is the wrench
            the fingertip exerts on what it touches: ``f_n > 0`` while pressing,
            ``tau_n > 0`` when the finger twists what it holds positively about
            ``n``. The limit-surface law takes ``f_n``, ``f_t = hypot(f_t1,
            f_t2)`` and ``tau_n`` (``control.limit_surface``). Robots only
            (``None`` for a person and before the first sample); the array is
            shared by the observations until the next sample: do not write it.
        touch_force_world_N: the net force the hand's fingertips exert on what
            they touch, world frame, ``(3,)``, N: a person's sense of the
            load's direction (fingertip shear felt with where the hand is;
            Birznieks et al. 2001). People only (``None`` for a robot and
            before the first sample).
        partner: latest tracked pose of the partner's hand, or ``None``.
        object: latest seen pose of the object (a marker or a vision
            system, with its own rate and latency), or ``None`` for parties
            without one. Never the simulator's ground truth of this tick.
        camera: latest frame of the robot's eye-in-hand camera
            (:class:`CameraFrame`), or ``None`` without a camera and before the
            first frame arrives.
        cues: cue events that arrived this tick (e.g. ``"gesture:give"``).
    """

    t_s: float
    p_world_ee: np.ndarray
    q_world_ee: np.ndarray
    twist_world_ee: np.ndarray
    wrench_ft: np.ndarray | None = None
    q_world_ft: np.ndarray | None = None
    p_world_ft: np.ndarray | None = None
    gripper_width_m: float = float("nan")
    finger_normal_N: np.ndarray | None = None
    finger_tangential_N: np.ndarray | None = None
    finger_wrench: np.ndarray | None = None
    touch_force_world_N: np.ndarray | None = None
    partner: TrackedPose | None = None
    object: TrackedPose | None = None
    camera: CameraFrame | None = None
    cues: tuple[str, ...] = ()


@dataclass(slots=True)
class Command:
    """What a party asks of its low-level controller for one tick.

    The low-level law (``control.impedance``) turns this into joint torques:
    a spring-damper toward ``(p_world_target, q_world_target)`` moving with
    ``twist_target``, plus ``wrench_ff`` applied at the end effector. A zero
    stiffness gives pure velocity tracking (seed 000 V-B).

    Attributes:
        p_world_target: desired end-effector position, ``(3,)``, m.
        q_world_target: desired orientation ``(w, x, y, z)``, ``(4,)``.
        twist_target: desired twist ``[v; omega]``, ``(6,)``.
        stiffness: diagonal Cartesian stiffness ``(6,)``, N/m and N m/rad.
        damping: diagonal Cartesian damping ``(6,)``, N s/m and N m s/rad;
            ``None`` means critically damped from ``stiffness``.
        wrench_ff: feed-forward wrench on the end effector, ``(6,)``, N, N m
            (e.g. ``alpha * m_o * g`` to carry a share of the object's weight).
        grip_force_N: desired grip (squeeze) force of the hand; 0 opens it.
        joint_torque: joint torques ``(n,)``, N m, that replace the Cartesian
            law: the arm gets them plus its own gravity compensation, as a
            Franka takes torques from libfranka (a torque-level controller,
            such as a remote one behind the libfranka protocol,
            :mod:`handoverkit.sim.serve`); ``None``: the impedance law above.
        phase: a short name of the controller's current phase or state, for
            recordings and plots.
        signals: named scalar estimator outputs for the recorder
            (``{"alpha_hat": 0.7}``).
    """

    p_world_target: np.ndarray
    q_world_target: np.ndarray
    twist_target: np.ndarray = field(default_factory=lambda: np.zeros(6))
    stiffness: np.ndarray = field(default_factory=lambda: np.zeros(6))
    damping: np.ndarray | None = None
    wrench_ff: np.ndarray = field(default_factory=lambda: np.zeros(6))
    grip_force_N: float = 0.0
    joint_torque: np.ndarray | None = None
    phase: str = ""
    signals: dict[str, float] = field(default_factory=dict)


@runtime_checkable
class Party(Protocol):
    """A handover participant: a robot controller or a simulated human.

    A party may decide at its own rate: one with a ``period_s`` attribute
    (seconds) is stepped once per period (the simulated human: 5 ms), one
    without it at every control tick (1 ms); between its decisions its body
    keeps acting on the last command.
    """

    role: Role

    def reset(self, obs: Observation) -> None:
        """Start a new trial from the first observation."""
        ...

    def step(self, obs: Observation) -> Command:
        """Return the command for this tick."""
        ...
