"""Scene assembly: the MuJoCo model of one handover from a scene description.

A :class:`SceneSpec` lists any number of bodies (:class:`RobotBodySpec`: a
torque-controlled Panda with its hand and wrist F/T sensor;
:class:`HumanBodySpec`: a simulated person's compliant hand) plus the object,
and names the body that holds the object at the start. :func:`build_scene`
puts together, with ``MjSpec``:

* a floor and a (visual) pedestal under each robot base;
* every body (:mod:`handoverkit.sim.panda`, :mod:`handoverkit.sim.human_hand`);
* the object, a free body (:mod:`handoverkit.sim.objects`), upright, placed
  in the giver's hand: its giver grasp point at the giver's grasp frame
  (moved out along the approach axis when the object is deeper than the
  hand), the giver's pads on its surface.

Nothing holds the object but contact friction. Initial conditions are set
once, before the first step (arm joints by inverse kinematics, finger and pad
openings); after that only forces and torques move anything.

Nothing here reads a scenario config: :mod:`handoverkit.scenario` maps its
configs onto a :class:`SceneSpec`, so the simulator depends on no layer
above it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import mujoco
import numpy as np

from handoverkit.control.gripper import GripperController, GripperParams
from handoverkit.control.impedance import ImpedanceController, ImpedanceParams
from handoverkit.errors import ConfigError
from handoverkit.hands import HandParams
from handoverkit.human.hand import Q_WORLD_HUMAN_HAND, HumanHandParams
from handoverkit.objects import ObjectSpec
from handoverkit.sim.arm import Arm
from handoverkit.sim.bodies import HumanBody, RobotBody, body_root
from handoverkit.sim.contacts import (
    ContactMonitor,
    PartyGeoms,
    facing_pad_axes,
    subtree_geoms,
)
from handoverkit.sim.human_hand import HumanHand, add_human_hand
from handoverkit.sim.objects import ObjectHandles, add_object
from handoverkit.sim.panda import add_panda, apply_physics_options
from handoverkit.sim.sensors import SensorsConfig
from handoverkit.spatial import rotate

__all__ = ["HumanBodySpec", "RobotBodySpec", "Scene", "SceneSpec", "build_scene"]

_Vec3 = tuple[float, float, float]
_Quat = tuple[float, float, float, float]


def _check_pose(where: str, p: object, q: object) -> None:
    pa = np.asarray(p, dtype=float)
    qa = np.asarray(q, dtype=float)
    if pa.shape != (3,) or not np.all(np.isfinite(pa)):
        raise ConfigError(f"{where}: expected a position of 3 finite numbers (m), got {p!r}")
    if qa.shape != (4,) or not np.all(np.isfinite(qa)) or abs(np.linalg.norm(qa) - 1.0) > 1e-6:
        raise ConfigError(f"{where}: expected a unit quaternion (w, x, y, z), got {q!r}")


def _check_name(where: str, name: object) -> None:
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(f"{where}: expected a non-empty name without '/', got {name!r}")


@dataclass(frozen=True)
class RobotBodySpec:
    """A torque-controlled Panda with a parallel hand and a wrist F/T sensor.

    Attributes:
        name: the body's name (a prefix of its MuJoCo names; no ``/``).
        base_pos: base position, m; ``base_quat`` its orientation ``(w, x, y, z)``.
        hand: the hand's description.
        start_pos: TCP start position, m; ``start_quat`` its orientation.
        impedance: the impedance law's gains; ``q_nullspace=None`` holds the
            start configuration as the null-space posture.
        gripper: the gripper law's parameters.
    """

    name: str
    base_pos: _Vec3
    base_quat: _Quat
    hand: HandParams
    start_pos: _Vec3
    start_quat: _Quat
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    gripper: GripperParams = field(default_factory=GripperParams)

    def __post_init__(self) -> None:
        _check_name("RobotBodySpec.name", self.name)
        _check_pose(f"RobotBodySpec({self.name}).base", self.base_pos, self.base_quat)
        _check_pose(f"RobotBodySpec({self.name}).start", self.start_pos, self.start_quat)
        if not isinstance(self.hand, HandParams):
            raise ConfigError(f"RobotBodySpec.hand: expected HandParams, got {self.hand!r}")


@dataclass(frozen=True)
class HumanBodySpec:
    """A simulated person's hand on its compliant arm.

    Attributes:
        name: the body's name (no ``/``).
        hand: the hand's and arm's physical parameters.
        start_pos: grasp-frame start position, m; ``start_quat`` its orientation.
    """

    name: str
    hand: HumanHandParams
    start_pos: _Vec3
    start_quat: _Quat = Q_WORLD_HUMAN_HAND

    def __post_init__(self) -> None:
        _check_name("HumanBodySpec.name", self.name)
        _check_pose(f"HumanBodySpec({self.name}).start", self.start_pos, self.start_quat)
        if not isinstance(self.hand, HumanHandParams):
            raise ConfigError(f"HumanBodySpec.hand: expected HumanHandParams, got {self.hand!r}")


BodySpec = RobotBodySpec | HumanBodySpec


@dataclass(frozen=True)
class SceneSpec:
    """Everything :func:`build_scene` builds.

    Attributes:
        name: the model's name.
        bodies: the bodies, each with a unique name.
        object: the object handed over.
        giver: the body that holds the object at the start.
        sensors: the sensor models every body's sensors are drawn from.
        camera_pos: position of the ``side`` camera (videos), m;
            ``camera_xyaxes`` its x and y axes (MuJoCo convention).
        torso: a visual box joining the robot bases ``(centre, half sizes)``,
            m, or ``None`` (the dual-arm scene has one).
    """

    name: str
    bodies: tuple[BodySpec, ...]
    object: ObjectSpec
    giver: str
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    camera_pos: _Vec3 = (0.55, -1.6, 1.35)
    camera_xyaxes: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 0.45, 0.9)
    torso: tuple[_Vec3, _Vec3] | None = None

    def __post_init__(self) -> None:
        names = [b.name for b in self.bodies]
        if len(names) < 2:
            raise ConfigError(f"SceneSpec.bodies: expected at least two bodies, got {names}")
        if len(set(names)) != len(names):
            raise ConfigError(f"SceneSpec.bodies: expected unique names, got {names}")
        if self.giver not in names:
            raise ConfigError(f"SceneSpec.giver: expected one of {names}, got {self.giver!r}")
        for b in self.bodies:
            if isinstance(b, RobotBodySpec) and self.object.grip_width_m >= (
                b.hand.max_width_m - 0.005
            ):
                raise ConfigError(
                    f"object {self.object.name!r}: its grip width {self.object.grip_width_m:.3f} m "
                    f"does not fit the {b.hand.name!r} hand of {b.name!r} (opens to "
                    f"{b.hand.max_width_m:.3f} m); choose hand = 'wsg50' or a smaller object"
                )

    def body(self, name: str) -> BodySpec:
        """The body named ``name``."""
        for b in self.bodies:
            if b.name == name:
                return b
        raise ConfigError(
            f"SceneSpec: no body {name!r}; bodies are {[b.name for b in self.bodies]}"
        )


@dataclass
class Scene:
    """A compiled handover scene: the model, its bodies and the object.

    The ground-truth accessors (``object_pos``, ``object_pose``) are for the
    recorder, the termination check, the partners' sensors and scoring; the
    world never hands their values to a party directly.
    """

    spec: SceneSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    bodies: dict[str, RobotBody | HumanBody]
    object_spec: ObjectSpec
    object_handles: ObjectHandles
    contacts: ContactMonitor
    object_body: int
    object_vadr: int

    def object_pos(self) -> np.ndarray:
        """Object CoM position, world, m."""
        return self.data.xipos[self.object_body].copy()

    def object_pose(self) -> np.ndarray:
        """Object frame pose ``[p; q]`` ``(7,)`` (not its CoM)."""
        b = self.object_body
        return np.concatenate((self.data.xpos[b], self.data.xquat[b]))


def _add_environment(spec: mujoco.MjSpec, scene: SceneSpec) -> None:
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
    for b in scene.bodies:
        if not isinstance(b, RobotBodySpec):
            continue
        x, y, z = (float(v) for v in b.base_pos)
        h = max(z, 0.01)
        world.add_geom(
            name=f"{b.name}/pedestal",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[x, y, h / 2],
            size=[0.12, 0.12, h / 2 - 0.001],
            rgba=[0.3, 0.3, 0.33, 1.0],
            contype=0,
            conaffinity=0,
        )
    if scene.torso is not None:
        centre, half = scene.torso
        world.add_geom(
            name="torso",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(centre),
            size=list(half),
            rgba=[0.3, 0.3, 0.33, 1.0],
            contype=0,
            conaffinity=0,
        )
    world.add_camera(name="side", pos=list(scene.camera_pos), xyaxes=list(scene.camera_xyaxes))


def _palm_clearance(b: BodySpec) -> float:
    return b.hand.palm_clearance_m


def build_scene(scene: SceneSpec) -> Scene:
    """Build and initialise the scene ``scene`` (see the module docstring).

    Raises:
        ConfigError: a start pose an arm cannot reach.
    """
    obj = scene.object
    spec = mujoco.MjSpec()
    spec.modelname = scene.name
    apply_physics_options(spec)
    _add_environment(spec, scene)

    robot_handles = {}
    human_handles = {}
    for b in scene.bodies:
        if isinstance(b, RobotBodySpec):
            robot_handles[b.name] = add_panda(
                spec, prefix=f"{b.name}/", base_pos=b.base_pos, base_quat=b.base_quat, hand=b.hand
            )
    # The object is upright and its giver grasp point sits in the giver's grasp
    # frame, moved out along the approach axis if the object is deeper than the
    # hand (so the palm does not start inside it).
    giver = scene.body(scene.giver)
    p_giver = np.asarray(giver.start_pos, dtype=float)
    axis = rotate(np.asarray(giver.start_quat, dtype=float), np.array([0.0, 0.0, 1.0]))
    p_grasp = p_giver + axis * obj.grasp_standoff_m(axis, _palm_clearance(giver))
    p_obj = p_grasp - np.asarray(obj.grasp_offset_giver, dtype=float)
    obj_h = add_object(spec, obj, name="object", pos=tuple(p_obj))
    for b in scene.bodies:
        if isinstance(b, HumanBodySpec):
            human_handles[b.name] = add_human_hand(
                spec, prefix=f"{b.name}/", pos=b.start_pos, quat=b.start_quat, params=b.hand
            )

    model = spec.compile()
    data = mujoco.MjData(model)
    dt = float(model.opt.timestep)
    bodies: dict[str, RobotBody | HumanBody] = {}
    for b in scene.bodies:
        holds = b.name == scene.giver
        if isinstance(b, RobotBodySpec):
            rh = robot_handles[b.name]
            arm = Arm(model, data, rh)
            try:
                q0 = arm.ik(np.asarray(b.start_pos, dtype=float), np.asarray(b.start_quat))
            except ConfigError as exc:
                raise ConfigError(f"robot {b.name!r}: {exc}") from None
            arm.set_q(q0, width_m=obj.grip_width_m if holds else b.hand.max_width_m)
            imp = b.impedance
            if imp.q_nullspace is None:
                imp = dataclasses.replace(imp, q_nullspace=tuple(float(v) for v in q0))
            pads = tuple(
                int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g))
                for g in rh.pad_geom_names
            )
            bodies[b.name] = RobotBody(
                b.name,
                arm,
                b.hand,
                ImpedanceController(imp, dt_s=dt),
                GripperController(b.hand, dt_s=dt, touch_force_N=b.gripper.touch_force_N),
                body_root(model, rh.body_names[0]),
                pads,
                grip_command_rate_hz=b.gripper.command_rate_hz,
            )
        else:
            hh = human_handles[b.name]
            hand = HumanHand(model, data, hh, b.hand)
            width = obj.grip_width_m if holds else b.hand.max_aperture_m
            hand.set_initial_state(b.start_pos, b.start_quat, width_m=width, closed=holds)
            bodies[b.name] = HumanBody(b.name, hand, b.hand, body_root(model, hh.body))
    mujoco.mj_forward(model, data)

    object_body = obj_h.body_id(model)
    monitor = ContactMonitor(
        model,
        object_body,
        tuple(
            PartyGeoms(
                name,
                subtree_geoms(model, body.root_body),
                body.pad_geoms,
                facing_pad_axes(model, data, body.pad_geoms),
            )
            for name, body in bodies.items()
        ),
    )
    jnt = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, obj_h.joint))
    return Scene(
        spec=scene,
        model=model,
        data=data,
        bodies=bodies,
        object_spec=obj,
        object_handles=obj_h,
        contacts=monitor,
        object_body=object_body,
        object_vadr=int(model.jnt_dofadr[jnt]),
    )
