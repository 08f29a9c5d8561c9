"""Scene assembly: the MuJoCo model of one handover and its runtime accessors.

:func:`build_scene` puts together, with ``MjSpec``:

* a floor and a (visual) pedestal under the robot base;
* the torque-controlled Panda with its hand and wrist F/T sensor
  (:mod:`handoverkit.sim.panda`);
* the simulated human's compliant hand (:mod:`handoverkit.human.hand`);
* the object, a free body (:mod:`handoverkit.objects`), placed in the giver's
  hand: its giver grasp point at the giver's grasp frame, pads on its surface.

Nothing holds the object but contact friction. Initial conditions are set
once, before the first step (arm joints by inverse kinematics, finger and pad
openings); after that only forces and torques move anything.

:class:`Scene` also carries the low-level control of both parties: the
robot's Cartesian impedance law and gripper law (:mod:`handoverkit.control`)
and the human's compliant-arm model, so the world loop stays a loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from handoverkit.control.gripper import GripperController
from handoverkit.control.impedance import ImpedanceController, ImpedanceParams
from handoverkit.hands import HandParams
from handoverkit.human.behaviour import HumanParams
from handoverkit.objects import ObjectSpec
from handoverkit.party import Command
from handoverkit.scenario import ScenarioConfig
from handoverkit.sim.arm import Arm, ArmHandles
from handoverkit.sim.contacts import ContactMonitor, PartyGeoms, subtree_geoms
from handoverkit.sim.human_hand import HumanBody, HumanHandles, add_human_hand
from handoverkit.sim.objects import ObjectHandles, add_object
from handoverkit.sim.panda import add_panda, apply_physics_options
from handoverkit.spatial import rotate


@dataclass
class Scene:
    """A compiled handover scene with accessors for the world loop.

    The ground-truth accessor (``object_pos``) is for the recorder, the
    termination check and scoring; the world never hands it to a controller.
    """

    config: ScenarioConfig
    model: mujoco.MjModel
    data: mujoco.MjData
    arm: Arm
    robot_handles: ArmHandles
    hand_params: HandParams
    gripper: GripperController
    impedance: ImpedanceController
    human_body: HumanBody
    human_handles: HumanHandles
    human_params: HumanParams
    object_spec: ObjectSpec
    object_handles: ObjectHandles
    contacts: ContactMonitor
    object_body: int
    object_vadr: int

    # -- robot --------------------------------------------------------------

    def ft_true(self) -> np.ndarray:
        """Noise-free F/T wrench (tool on arm, sensor frame), what the sensor model corrupts."""
        return self.arm.ft_wrench_tool_on_arm()

    def ft_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """F/T sensor frame position and orientation (from joint encoders)."""
        return self.arm.ft_pose()

    def robot_width(self) -> float:
        """Robot hand opening, m (from the finger encoders)."""
        return float(self.arm.width())

    def apply_robot_command(self, cmd: Command) -> np.ndarray:
        """Impedance law + gripper law -> actuator controls; returns the joint torques."""
        arm = self.arm
        s = arm.read_state()  # pose, twist, J, M, bias, q, dq, fingers: one buffer, one call
        tau = self.impedance.torque(
            s.J, s.twist_tcp, s.p_world_tcp, s.q_world_tcp, cmd, s.bias, s.M, s.q, s.dq
        )
        tau = arm.set_torque(tau)
        grip = self.gripper.step(s.width, s.finger_q, s.finger_dq, cmd.grip_force_N)
        arm.set_finger_forces(grip)
        return tau

    # -- human --------------------------------------------------------------

    def human_pose_twist(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The human hand's grasp-frame position, orientation and twist (proprioception)."""
        p, q = self.human_body.pose()
        return p, q, self.human_body.twist()

    def human_width(self) -> float:
        """Opening of the human's pads, m."""
        return self.human_body.width_m()

    def apply_human_command(self, cmd: Command) -> None:
        """The human's compliant arm and grip: forces on the hand, never a pose."""
        self.human_body.apply(cmd)

    # -- ground truth (recording and scoring only) -----------------------------

    def object_pos(self) -> np.ndarray:
        """Object CoM position, world, m."""
        return self.data.xipos[self.object_body].copy()


def _hand_params(name: str) -> HandParams:
    return HandParams.franka() if name == "franka" else HandParams.wsg50()


def _add_environment(spec: mujoco.MjSpec, base_pos: np.ndarray) -> None:
    spec.visual.headlight.ambient = [0.4, 0.4, 0.4]
    spec.visual.global_.offwidth = 1280  # offscreen buffer for --video
    spec.visual.global_.offheight = 720
    world = spec.worldbody
    world.add_light(name="key", pos=[0.5, -1.0, 2.5], dir=[0.0, 0.4, -1.0], diffuse=[0.7] * 3)
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[3.0, 3.0, 0.05],
        rgba=[0.82, 0.82, 0.8, 1.0],
    )
    h = max(float(base_pos[2]), 0.01)
    world.add_geom(
        name="pedestal",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[float(base_pos[0]), float(base_pos[1]), h / 2],
        size=[0.12, 0.12, h / 2 - 0.001],
        rgba=[0.3, 0.3, 0.33, 1.0],
        contype=0,
        conaffinity=0,
    )
    world.add_camera(name="side", pos=[0.55, -1.6, 1.35], xyaxes=[1, 0, 0, 0, 0.45, 0.9])


def build_scene(config: ScenarioConfig, obj: ObjectSpec, human: HumanParams) -> Scene:
    """Build and initialise the scene of ``config`` (see the module docstring).

    Raises:
        ConfigError: a start pose the arm cannot reach, or an object the hands
            cannot hold (wider than the robot hand opens).
    """
    from handoverkit.errors import ConfigError

    rc = config.robot
    base = np.asarray(rc.base_pos, dtype=float)
    hand = _hand_params(rc.hand)
    robot_gives = config.scenario == "r2h"
    if obj.grip_width_m >= hand.max_width_m - 0.005:
        raise ConfigError(
            f"object {obj.name!r}: its grip width {obj.grip_width_m:.3f} m does not fit the "
            f"{rc.hand!r} hand (opens to {hand.max_width_m:.3f} m); choose hand = 'wsg50' "
            "or a smaller object"
        )

    spec = mujoco.MjSpec()
    spec.modelname = f"handover_{config.scenario}"
    apply_physics_options(spec)
    _add_environment(spec, base)
    robot_h = add_panda(spec, prefix="robot/", base_pos=tuple(base), hand=hand)

    p_robot = np.asarray(rc.start_pos, dtype=float)
    q_robot = np.asarray(rc.start_quat, dtype=float)
    p_human = np.asarray(human.p_world_start, dtype=float)
    q_human = np.asarray(human.q_world_hand, dtype=float)
    # The object is upright and its giver grasp point sits in the giver's grasp
    # frame, moved out along the approach axis if the object is deeper than the
    # hand (so the palm does not start inside it).
    if robot_gives:
        axis = rotate(q_robot, np.array([0.0, 0.0, 1.0]))
        p_giver = p_robot + axis * obj.grasp_standoff_m(axis, hand.palm_clearance_m)
    else:
        axis = rotate(q_human, np.array([0.0, 0.0, 1.0]))
        p_giver = p_human + axis * obj.grasp_standoff_m(axis, human.hand.palm_clearance_m)
    p_obj = p_giver - np.asarray(obj.grasp_offset_giver, dtype=float)
    obj_h = add_object(spec, obj, name="object", pos=tuple(p_obj))
    human_h = add_human_hand(
        spec, prefix="human/", pos=tuple(p_human), quat=tuple(q_human), params=human.hand
    )

    model = spec.compile()
    data = mujoco.MjData(model)
    arm = Arm(model, data, robot_h)
    q0 = arm.ik(p_robot, q_robot)
    open_w = hand.max_width_m
    arm.set_q(q0, width_m=obj.grip_width_m if robot_gives else open_w)

    body = HumanBody(model, data, human_h, human.hand)
    if robot_gives:
        body.set_initial_state(p_human, q_human, width_m=human.hand.max_aperture_m, closed=False)
    else:
        body.set_initial_state(p_human, q_human, width_m=obj.grip_width_m, closed=True)
    mujoco.mj_forward(model, data)

    object_body = obj_h.body_id(model)
    robot_root = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot_h.body_names[0]))
    human_root = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, human_h.body))
    pads_r = tuple(
        int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)) for g in robot_h.pad_geom_names
    )
    monitor = ContactMonitor(
        model,
        object_body,
        (
            PartyGeoms("robot", subtree_geoms(model, robot_root), pads_r),
            PartyGeoms("human", subtree_geoms(model, human_root), tuple(body.pad_geom_ids)),
        ),
    )
    impedance = ImpedanceController(
        ImpedanceParams(q_nullspace=tuple(float(v) for v in q0)), dt_s=float(model.opt.timestep)
    )
    jnt = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, obj_h.joint))
    return Scene(
        config=config,
        model=model,
        data=data,
        arm=arm,
        robot_handles=robot_h,
        hand_params=hand,
        gripper=GripperController(hand, dt_s=float(model.opt.timestep)),
        impedance=impedance,
        human_body=body,
        human_handles=human_h,
        human_params=human,
        object_spec=obj,
        object_handles=obj_h,
        contacts=monitor,
        object_body=object_body,
        object_vadr=int(model.jnt_dofadr[jnt]),
    )


__all__ = ["Scene", "build_scene"]
