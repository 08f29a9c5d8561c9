"""Scene assembly: the MuJoCo model of one handover from a scene description.

A :class:`SceneSpec` lists any number of bodies (:class:`RobotBodySpec`: a
torque-controlled Panda with its hand and wrist F/T sensor;
:class:`HumanBodySpec`: a simulated person's compliant hand) plus the object,
names the giver, and may hold a shelf (:class:`ShelfSpec`, seed 004 IV: "H2R
[...] place it in a predefined position on the shelf", R2H "grasps the
object from the shelf"). :func:`build_scene` puts together, with ``MjSpec``:

* a floor and a (visual) pedestal under each robot base;
* the shelf, if any: a static board on a post, both with contact friction;
* every body (:mod:`handoverkit.sim.panda`, :mod:`handoverkit.sim.human_hand`),
  a robot with an eye-in-hand camera (:attr:`RobotBodySpec.camera`) with a
  MuJoCo camera ``{name}/eye_in_hand`` on its hand (:mod:`handoverkit.sim.camera`);
* the object, a free body (:mod:`handoverkit.sim.objects`; a box with its
  visual-only textured faces, whether or not a camera looks), upright, placed
  (``object_start="hand"``, the default) in the giver's hand: its giver
  grasp point at the giver's grasp frame (moved out along the approach axis
  when the object is deeper than the hand), the giver's pads on its
  surface; or (``object_start="shelf"``) standing on the shelf's spot with
  every hand open, the giver being the robot that will pick it up.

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
from handoverkit.perception.gestures import EyeInHandCamera
from handoverkit.sim.arm import Arm
from handoverkit.sim.bodies import HumanBody, RobotBody, body_root
from handoverkit.sim.camera import add_eye_in_hand_camera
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

__all__ = [
    "OBJECT_STARTS",
    "SHELF_GEOMS",
    "HumanBodySpec",
    "RobotBodySpec",
    "Scene",
    "SceneSpec",
    "ShelfSpec",
    "build_scene",
    "object_depth_below_m",
]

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
        camera: an eye-in-hand RGB-D camera (seed 004 II-B) on the hand, or
            ``None``; its frames arrive in ``Observation.camera`` with the
            timing and noise of ``SceneSpec.sensors.camera``.
    """

    name: str
    base_pos: _Vec3
    base_quat: _Quat
    hand: HandParams
    start_pos: _Vec3
    start_quat: _Quat
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    gripper: GripperParams = field(default_factory=GripperParams)
    camera: EyeInHandCamera | None = None

    def __post_init__(self) -> None:
        _check_name("RobotBodySpec.name", self.name)
        _check_pose(f"RobotBodySpec({self.name}).base", self.base_pos, self.base_quat)
        _check_pose(f"RobotBodySpec({self.name}).start", self.start_pos, self.start_quat)
        if not isinstance(self.hand, HandParams):
            raise ConfigError(f"RobotBodySpec.hand: expected HandParams, got {self.hand!r}")
        if self.camera is not None and not isinstance(self.camera, EyeInHandCamera):
            raise ConfigError(
                f"RobotBodySpec.camera: expected an EyeInHandCamera or None, got {self.camera!r}"
            )

    @property
    def camera_name(self) -> str | None:
        """The MuJoCo name of its eye-in-hand camera, or ``None`` without one."""
        return None if self.camera is None else f"{self.name}/eye_in_hand"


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

OBJECT_STARTS = ("hand", "shelf")
"""Where the object is at the start: in the giver's closed hand, or standing on the shelf."""


@dataclass(frozen=True)
class ShelfSpec:
    """A static shelf: a horizontal board on a post, and the spot where the object stands.

    The board is a box aligned with the world axes; the post (a box of
    ``post_size_m`` across) runs from the floor to the board's underside
    below its centre. Both are static geoms with ``friction``. Defaults, for
    the r2h / h2r robot (base at ``(0, 0, 0.45)`` facing ``+x``, hand
    approaching along ``+x`` at ``z = 0.95``, see :mod:`handoverkit.scenario`):
    beside the robot on its right (``y < 0``), not between the two parties,
    clear of the arms' start poses; the board's near edge is 8 cm behind the
    spot so that the wrist passes beside it when the TCP is at the object;
    the top at 0.78 m puts the bottle's giver grasp point 1 cm below the
    robot's start height and its receiver grasp point 11 cm below.

    Attributes:
        top_centre: centre of the board's top face, world, m.
        size_m: the board's full size ``(x, y, thickness)``, m.
        spot_xy: where the object stands, world ``(x, y)``, m: the object's
            axis passes through it, its lowest point on the board.
        friction: MuJoCo ``(sliding, torsional m, rolling m)`` of the board
            and the post (the object's own coefficients win on its contacts:
            its geoms have contact priority, :func:`~handoverkit.sim.objects.add_object`).
        post_size_m: the post's full size across ``(x, y)``, m.
    """

    top_centre: _Vec3 = (0.47, -0.40, 0.78)  # m, world
    size_m: _Vec3 = (0.20, 0.30, 0.03)  # m
    spot_xy: tuple[float, float] = (0.45, -0.40)  # m, world
    friction: _Vec3 = (0.8, 0.005, 0.0001)  # (-, m, m)
    post_size_m: tuple[float, float] = (0.04, 0.04)  # m

    def __post_init__(self) -> None:
        where = "ShelfSpec"
        for name, n in (
            ("top_centre", 3),
            ("size_m", 3),
            ("spot_xy", 2),
            ("friction", 3),
            ("post_size_m", 2),
        ):
            v = getattr(self, name)
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                a = np.zeros(0)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ConfigError(f"{where}.{name}: expected {n} finite numbers, got {v!r}")
            object.__setattr__(self, name, tuple(float(x) for x in a))
        if min(self.size_m) <= 0.0 or min(self.post_size_m) <= 0.0:
            raise ConfigError(
                f"{where}: expected sizes > 0, got size_m={self.size_m}, "
                f"post_size_m={self.post_size_m}"
            )
        if self.friction[0] <= 0.0 or min(self.friction) < 0.0:
            raise ConfigError(
                f"{where}.friction: expected sliding > 0 and others >= 0, got {self.friction}"
            )
        if self.top_centre[2] - self.size_m[2] <= 0.0:
            raise ConfigError(
                f"{where}: the board ({self.size_m[2]} m thick) must be above the floor, "
                f"got its top at z = {self.top_centre[2]} m"
            )
        for k, axis in enumerate("xy"):
            if abs(self.spot_xy[k] - self.top_centre[k]) > 0.5 * self.size_m[k]:
                raise ConfigError(
                    f"{where}.spot_xy: expected a spot on the board ({axis} within "
                    f"{self.top_centre[k]} +- {0.5 * self.size_m[k]} m), got {self.spot_xy}"
                )

    @property
    def top_z_m(self) -> float:
        """Height of the board's top face, m."""
        return self.top_centre[2]

    @property
    def spot(self) -> np.ndarray:
        """The spot on the board's top face, world ``(3,)``, m."""
        return np.array([self.spot_xy[0], self.spot_xy[1], self.top_z_m])

    def translated(self, offset: object) -> ShelfSpec:
        """The same shelf moved by ``offset`` ``(3,)``, m (with the robot it serves)."""
        d = np.asarray(offset, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)):
            raise ConfigError(f"ShelfSpec.translated: expected 3 finite numbers, got {offset!r}")
        top = tuple(float(v) for v in np.asarray(self.top_centre) + d)
        spot = (self.spot_xy[0] + float(d[0]), self.spot_xy[1] + float(d[1]))
        return dataclasses.replace(self, top_centre=top, spot_xy=spot)  # type: ignore[arg-type]

    def object_pos(self, obj: ObjectSpec) -> np.ndarray:
        """The object frame's origin when ``obj`` stands upright on the spot, world ``(3,)``, m."""
        return self.spot + np.array([0.0, 0.0, object_depth_below_m(obj)])


def _part_depth_below(geometry: str, size: tuple[float, ...], axis: str) -> float:
    """How far a primitive reaches below its centre (object frame ``-z``), m."""
    if geometry == "box":
        return 0.5 * size[2]
    radius, length = size[0], size[1]
    return 0.5 * length if axis == "z" else radius


def object_depth_below_m(obj: ObjectSpec) -> float:
    """How far ``obj`` reaches below its frame's origin along ``-z`` (all its parts), m.

    An upright object standing on a surface has its origin this high above it.
    """
    return max(
        _part_depth_below(p.geometry, p.size_m, p.axis) - p.p_obj_part[2] for p in obj.all_parts
    )


def _flat_bottom(obj: ObjectSpec) -> bool:
    """Whether ``obj``'s lowest part is a flat face (a box, or a cylinder along ``z``)."""
    depth = object_depth_below_m(obj)
    for p in obj.all_parts:
        if abs(_part_depth_below(p.geometry, p.size_m, p.axis) - p.p_obj_part[2] - depth) < 1e-9:
            if not (p.geometry == "box" or (p.geometry == "cylinder" and p.axis == "z")):
                return False
    return True


@dataclass(frozen=True)
class SceneSpec:
    """Everything :func:`build_scene` builds.

    Attributes:
        name: the model's name.
        bodies: the bodies, each with a unique name.
        object: the object handed over.
        giver: the body that gives the object: it holds it at the start
            (``object_start="hand"``), or it is the robot that picks it up
            from the shelf (``object_start="shelf"``).
        sensors: the sensor models every body's sensors are drawn from.
        camera_pos: position of the ``side`` camera (videos), m;
            ``camera_xyaxes`` its x and y axes (MuJoCo convention).
        torso: a visual box joining the robot bases ``(centre, half sizes)``,
            m, or ``None`` (the dual-arm scene has one).
        shelf: a shelf beside the robot, or ``None`` (no shelf: the scene is
            exactly what it was before shelves existed).
        object_start: ``"hand"`` (the giver's hand starts closed on the
            object) or ``"shelf"`` (the object starts standing upright on the
            shelf's spot and every hand starts open); see :data:`OBJECT_STARTS`.
    """

    name: str
    bodies: tuple[BodySpec, ...]
    object: ObjectSpec
    giver: str
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    camera_pos: _Vec3 = (0.55, -1.6, 1.35)
    camera_xyaxes: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 0.45, 0.9)
    torso: tuple[_Vec3, _Vec3] | None = None
    shelf: ShelfSpec | None = None
    object_start: str = "hand"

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
        if self.shelf is not None and not isinstance(self.shelf, ShelfSpec):
            raise ConfigError(f"SceneSpec.shelf: expected a ShelfSpec or None, got {self.shelf!r}")
        if self.object_start not in OBJECT_STARTS:
            raise ConfigError(
                f"SceneSpec.object_start: expected one of {list(OBJECT_STARTS)}, "
                f"got {self.object_start!r}"
            )
        if self.object_start == "shelf":
            self._check_stands_on_shelf()

    def _check_stands_on_shelf(self) -> None:
        obj, shelf = self.object, self.shelf
        if shelf is None:
            raise ConfigError(
                "SceneSpec.object_start: 'shelf' needs a shelf (SceneSpec.shelf is None)"
            )
        if not _flat_bottom(obj):
            raise ConfigError(
                f"object {obj.name!r} cannot stand upright on the shelf: its lowest part is "
                "not a flat face (a box or a cylinder along z); choose another object"
            )
        for k, (axis, d) in enumerate((("x", (1.0, 0.0, 0.0)), ("y", (0.0, 1.0, 0.0)))):
            reach = obj.half_extent_m(d)
            if abs(shelf.spot_xy[k] - shelf.top_centre[k]) + reach > 0.5 * shelf.size_m[k]:
                raise ConfigError(
                    f"object {obj.name!r} ({2 * reach:.3f} m across {axis}) does not fit on "
                    f"the shelf board at spot {shelf.spot_xy}: the board spans "
                    f"{shelf.top_centre[k]} +- {0.5 * shelf.size_m[k]} m along {axis}"
                )

    def grasp_offset_of(self, body: str) -> np.ndarray:
        """Where ``body`` holds the object (giver's or receiver's grasp point), object frame."""
        self.body(body)
        return np.asarray(self.object.grasp_offset(body == self.giver), dtype=float)

    def shelf_tcp(self, body: str) -> np.ndarray | None:
        """The TCP position of robot ``body`` at the object standing on the shelf's spot.

        With the body's start orientation, the TCP there puts its grasp point
        (:meth:`grasp_offset_of`: the giver's grasp point for the giver, the
        receiver's for the receiver) between the open pads, set back along
        the approach axis by the same standoff :func:`build_scene` gives the
        giver's hand (:meth:`ObjectSpec.grasp_standoff_m`); the object stands
        upright, so its frame is the world's, shifted. ``None`` without a shelf.

        Raises:
            ConfigError: no such body, or not a robot.
        """
        b = self.body(body)
        if not isinstance(b, RobotBodySpec):
            raise ConfigError(f"SceneSpec.shelf_tcp: {body!r} is not a robot")
        if self.shelf is None:
            return None
        p_grasp = self.shelf.object_pos(self.object) + self.grasp_offset_of(body)
        axis = rotate(np.asarray(b.start_quat, dtype=float), np.array([0.0, 0.0, 1.0]))
        return p_grasp - axis * self.object.grasp_standoff_m(axis, _palm_clearance(b))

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
    shelf_geoms: tuple[int, ...] = ()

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
    if scene.shelf is not None:
        _add_shelf(world, scene.shelf)
    world.add_camera(name="side", pos=list(scene.camera_pos), xyaxes=list(scene.camera_xyaxes))


SHELF_GEOMS = ("shelf/board", "shelf/post")
"""Names of the shelf's geoms (:func:`build_scene`)."""


def _add_shelf(world: mujoco.MjsBody, shelf: ShelfSpec) -> None:
    """The board and its post: static boxes with contact friction."""
    cx, cy, top = shelf.top_centre
    sx, sy, th = shelf.size_m
    common = {
        "type": mujoco.mjtGeom.mjGEOM_BOX,
        "friction": list(shelf.friction),
        "condim": 4,
        "rgba": [0.62, 0.47, 0.3, 1.0],
    }
    world.add_geom(
        name=SHELF_GEOMS[0], pos=[cx, cy, top - 0.5 * th], size=[0.5 * sx, 0.5 * sy, 0.5 * th],
        **common,
    )  # fmt: skip
    h = top - th  # the post: floor to the board's underside
    px, py = shelf.post_size_m
    world.add_geom(
        name=SHELF_GEOMS[1], pos=[cx, cy, 0.5 * h], size=[0.5 * px, 0.5 * py, 0.5 * h], **common
    )


def _palm_clearance(b: BodySpec) -> float:
    return b.hand.palm_clearance_m


def build_scene(scene: SceneSpec, *, textured_faces: bool = True) -> Scene:
    """Build and initialise the scene ``scene`` (see the module docstring).

    Args:
        scene: what to build.
        textured_faces: give a box object its textured plates (visual only;
            ``False`` builds the model without them, for checks that they
            change nothing).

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
            if b.camera is not None and b.camera_name is not None:
                add_eye_in_hand_camera(spec, robot_handles[b.name], b.camera, b.camera_name)
    # The object is upright and its giver grasp point sits in the giver's grasp
    # frame, moved out along the approach axis if the object is deeper than the
    # hand (so the palm does not start inside it); or it stands on the shelf.
    in_hand = scene.object_start == "hand"
    if in_hand:
        giver = scene.body(scene.giver)
        p_giver = np.asarray(giver.start_pos, dtype=float)
        axis = rotate(np.asarray(giver.start_quat, dtype=float), np.array([0.0, 0.0, 1.0]))
        p_grasp = p_giver + axis * obj.grasp_standoff_m(axis, _palm_clearance(giver))
        p_obj = p_grasp - np.asarray(obj.grasp_offset_giver, dtype=float)
    else:
        assert scene.shelf is not None  # SceneSpec checks it
        p_obj = scene.shelf.object_pos(obj)
    obj_h = add_object(spec, obj, name="object", pos=tuple(p_obj), textured_faces=textured_faces)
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
        holds = in_hand and b.name == scene.giver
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
                camera=b.camera,
                camera_name=b.camera_name,
            )
        else:
            hh = human_handles[b.name]
            hand = HumanHand(model, data, hh, b.hand)
            width = obj.grip_width_m if holds else b.hand.max_aperture_m
            hand.set_initial_state(b.start_pos, b.start_quat, width_m=width, closed=holds)
            bodies[b.name] = HumanBody(b.name, hand, b.hand, body_root(model, hh.body))
    mujoco.mj_forward(model, data)

    object_body = obj_h.body_id(model)
    shelf_geoms = (
        tuple(int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)) for g in SHELF_GEOMS)
        if scene.shelf is not None
        else ()
    )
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
        shelf_geoms=shelf_geoms,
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
        shelf_geoms=shelf_geoms,
    )
