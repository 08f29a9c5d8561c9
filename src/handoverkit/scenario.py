"""Scenario configuration: one frozen dataclass tree for a whole trial, and the pairings.

``ScenarioConfig`` is what ``handoverkit run`` builds from its flags and an
optional TOML file (see :mod:`handoverkit.config`), and what the Python API
takes. Its :attr:`~ScenarioConfig.scenario` names a **pairing**
(:data:`PAIRINGS`): which bodies the scene has, which of them gives and
which receives.

Geometry of the scenes (world z up):

* ``r2h`` / ``h2r``: the robot base stands at the origin on a 0.45 m pedestal
  facing ``+x``; the person stands 1.0-1.3 m away facing ``-x``; the hands'
  approach axes are ``+x`` (robot) and ``-x`` (person) and both close along
  world ``y``.
* ``r2r``: two Pandas on a shared torso, their bases 0.5 m apart along ``x``,
  both facing ``+y`` like seed 001's dual-arm robot; the right arm
  (``x > 0``) hands the object to the left one; their hands approach along
  ``-x`` (right) and ``+x`` (left) and close along world ``y``.
* ``h2h``: two simulated people facing each other along ``x``: ``human``
  stands where it does in r2h and receives; ``human_b`` stands at the robot's
  place, mirrored, and gives (seed 000's demonstrations are recorded from it).

In every scene the object is upright, the giver holding its upper part and
the receiver its lower part (see :class:`handoverkit.objects.ObjectSpec`), and
the object frame is the world frame at the start.

``shelf = true`` (r2h and h2r only; seed 004 IV) adds the shelf of
:class:`handoverkit.sim.scene.ShelfSpec` beside the robot (moved with
``robot.base_pos``): in r2h the object starts standing on it and the robot
picks it up from there (every hand starts open); in h2r the person still
starts with it in hand and the robot places it on the shelf after the
handover. The robot's :class:`~handoverkit.controllers.ControllerContext`
then carries ``shelf_tcp``.

``vision = true`` (r2h and h2r only; seed 004 II-B) gives the robot the
eye-in-hand RGB-D camera :data:`DEFAULT_EYE_IN_HAND`: its frames arrive in
``Observation.camera`` at the rate, latency and noise of ``sensors.camera``
(60 Hz, one period). Rendering them needs an OpenGL context
(``MUJOCO_GL=egl`` on a headless machine).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handoverkit.control.gripper import GripperParams
from handoverkit.control.impedance import ImpedanceParams
from handoverkit.errors import ConfigError
from handoverkit.hands import HANDS, get_hand
from handoverkit.human.behaviour import HumanParams
from handoverkit.objects import ObjectSpec
from handoverkit.party import Role
from handoverkit.perception.gestures import EyeInHandCamera
from handoverkit.perception.homography import CameraIntrinsics
from handoverkit.sim.scene import HumanBodySpec, RobotBodySpec, SceneSpec, ShelfSpec
from handoverkit.sim.sensors import SensorsConfig
from handoverkit.sim.world import TrialTiming

__all__ = [
    "DEFAULT_EYE_IN_HAND",
    "PAIRINGS",
    "Q_WORLD_ROBOT_HAND",
    "SCENARIOS",
    "SHELF_SCENARIOS",
    "VISION_SCENARIOS",
    "DualArmConfig",
    "Pairing",
    "RobotConfig",
    "ScenarioConfig",
    "SensorsConfig",
    "facing_human",
]


@dataclass(frozen=True)
class Pairing:
    """Who is in a scene and who gives.

    Attributes:
        name: the scenario's name.
        description: one line for ``handoverkit list``.
        bodies: ``(body name, kind)`` in scene order, kind ``"robot"`` or ``"human"``.
        giver: the body that starts with the object.
    """

    name: str
    description: str
    bodies: tuple[tuple[str, str], ...]
    giver: str

    def role_of(self, body: str) -> Role:
        """The role of ``body`` in this pairing."""
        return Role.GIVER if body == self.giver else Role.RECEIVER

    @property
    def robots(self) -> tuple[str, ...]:
        """Names of the robot bodies."""
        return tuple(n for n, k in self.bodies if k == "robot")

    @property
    def humans(self) -> tuple[str, ...]:
        """Names of the simulated people."""
        return tuple(n for n, k in self.bodies if k == "human")


PAIRINGS: dict[str, Pairing] = {
    p.name: p
    for p in (
        Pairing(
            "r2h",
            "the robot gives the object to the simulated human",
            (("robot", "robot"), ("human", "human")),
            "robot",
        ),
        Pairing(
            "h2r",
            "the simulated human gives the object to the robot",
            (("robot", "robot"), ("human", "human")),
            "human",
        ),
        Pairing(
            "r2r",
            "dual-arm robot: the right Panda hands the object to the left one (seed 001)",
            (("right", "robot"), ("left", "robot")),
            "right",
        ),
        Pairing(
            "h2h",
            "two simulated humans (seed 000's demonstrations); no controller",
            (("human_b", "human"), ("human", "human")),
            "human_b",
        ),
    )
}
"""The registered pairings by scenario name."""

SCENARIOS: dict[str, str] = {name: p.description for name, p in PAIRINGS.items()}
"""Scenario name -> one line (``handoverkit list``)."""

SHELF_SCENARIOS = ("r2h", "h2r")
"""The pairings that may have a shelf: the robot picks from it (r2h) or places on it (h2r)."""

VISION_SCENARIOS = ("r2h", "h2r")
"""The pairings whose robot may have the eye-in-hand camera (``vision``)."""

DEFAULT_EYE_IN_HAND = EyeInHandCamera(
    p_tcp_cam=np.array([-0.08, 0.0, -0.16]),
    q_tcp_cam=np.array([0.70710678, 0.0, 0.0, -0.70710678]),
    intrinsics=CameraIntrinsics.d435i_320x240(),
)
"""The robot's eye-in-hand camera with ``vision`` (seed 004 II-B, Fig. 1: a RealSense
D435i on the gripper; the seed gives no mounting, so this one is chosen): 8 cm
above (TCP ``-x``) and 16 cm behind (TCP ``-z``) the TCP, its optical axis along
the approach axis, image right along TCP ``-y`` and image down along TCP ``+x``
(world down with the r2h / h2r hand orientation :data:`Q_WORLD_ROBOT_HAND`);
D435i-like 320x240 intrinsics (an assumption, not a calibration)."""

# The robot base that ShelfSpec's default geometry is placed for.
_DEFAULT_BASE_POS = (0.0, 0.0, 0.45)

# Orientation of the robot's hand at the handover: approach axis (local +z)
# along world +x, closing axis (local y) along world y: a +90 deg turn about y.
Q_WORLD_ROBOT_HAND = (float(np.cos(np.pi / 4)), 0.0, float(np.sin(np.pi / 4)), 0.0)
# Approach along world -x, closing along y, local x up: a -90 deg turn about y.
_Q_WORLD_HAND_MINUS_X = (float(np.cos(np.pi / 4)), 0.0, -float(np.sin(np.pi / 4)), 0.0)
# A base turned to face +y: +90 deg about z.
_Q_FACE_PLUS_Y = (float(np.cos(np.pi / 4)), 0.0, 0.0, float(np.sin(np.pi / 4)))


def _vec3(where: str, v: object) -> None:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{where}: expected 3 finite numbers, got {v!r}")


def _unit_quat(where: str, v: object) -> None:
    q = np.asarray(v, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise ConfigError(f"{where}: expected a unit quaternion (w, x, y, z), got {v!r}")


@dataclass(frozen=True)
class RobotConfig:
    """Placement, hand and low-level laws of one robot.

    Attributes:
        base_pos: robot base position, m (on a 0.45 m pedestal: the Panda reaches a
            horizontal, forward-facing grasp at 0.9-1.15 m from there).
        base_quat: base orientation ``(w, x, y, z)`` (identity: facing ``+x``).
        hand: hand preset name (:data:`handoverkit.hands.HANDS`: ``"wsg50"``, the
            default: its 0.11 m stroke leaves the tracking error of a handover room
            around a bottle; or ``"franka"``, 0.08 m). The one place a hand is chosen.
        start_pos: TCP start position, m.
        start_quat: TCP start orientation ``(w, x, y, z)``.
        retract_pos: where the robot goes after the handover, m.
        impedance: gains of the Cartesian impedance law (``[robot.impedance]``
            in TOML); ``q_nullspace`` unset holds the start configuration.
        gripper: the gripper force law's parameters.
    """

    base_pos: tuple[float, float, float] = (0.0, 0.0, 0.45)
    base_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    hand: str = "wsg50"
    start_pos: tuple[float, float, float] = (0.35, 0.0, 0.95)
    start_quat: tuple[float, float, float, float] = Q_WORLD_ROBOT_HAND
    retract_pos: tuple[float, float, float] = (0.30, 0.0, 0.95)
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    gripper: GripperParams = field(default_factory=GripperParams)

    def __post_init__(self) -> None:
        for name in ("base_pos", "start_pos", "retract_pos"):
            _vec3(f"RobotConfig.{name}", getattr(self, name))
        _unit_quat("RobotConfig.start_quat", self.start_quat)
        _unit_quat("RobotConfig.base_quat", self.base_quat)
        if self.hand not in HANDS:
            raise ConfigError(
                f"RobotConfig.hand: expected one of {sorted(HANDS)}, got {self.hand!r}"
            )

    def body(self, name: str) -> RobotBodySpec:
        """This robot as a scene body named ``name``."""
        return RobotBodySpec(
            name=name,
            base_pos=self.base_pos,
            base_quat=self.base_quat,
            hand=get_hand(self.hand),
            start_pos=self.start_pos,
            start_quat=self.start_quat,
            impedance=self.impedance,
            gripper=self.gripper,
        )


def _right_arm() -> RobotConfig:
    return RobotConfig(
        base_pos=(0.25, 0.0, 0.45),
        base_quat=_Q_FACE_PLUS_Y,
        start_pos=(0.17, 0.45, 0.95),
        start_quat=_Q_WORLD_HAND_MINUS_X,
        retract_pos=(0.25, 0.40, 0.95),
    )


def _left_arm() -> RobotConfig:
    return RobotConfig(
        base_pos=(-0.25, 0.0, 0.45),
        base_quat=_Q_FACE_PLUS_Y,
        start_pos=(-0.25, 0.45, 0.95),
        start_quat=Q_WORLD_ROBOT_HAND,
        retract_pos=(-0.30, 0.40, 0.95),
    )


@dataclass(frozen=True)
class DualArmConfig:
    """The ``r2r`` robot: two Pandas on a shared torso (seed 001's dual-arm set-up).

    The bases stand 0.5 m apart along ``x`` at the torso's shoulders, both
    facing ``+y``; the right arm (``x = +0.25``) starts holding the object with
    its hand pointing at the left arm, which waits open with its hand pointing
    back. Seed 001's robot carries a soft hand that needs about 0.8 s to open;
    here both hands are the preset named in each arm's config.

    Attributes:
        right: the giving arm.
        left: the receiving arm.
    """

    right: RobotConfig = field(default_factory=_right_arm)
    left: RobotConfig = field(default_factory=_left_arm)


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines one trial.

    Attributes:
        scenario: a pairing of :data:`PAIRINGS` (``r2h``, ``h2r``, ``r2r``, ``h2h``).
        controller: robot controller name (``handoverkit list controllers``); in
            ``r2r`` it drives both arms, in ``h2h`` it is unused.
        object: object name from the registry, or one defined in ``objects``.
        seed: the trial's seed; every random draw derives from it.
        human_profile: simulated human profile name (both people in ``h2h``).
        timeout_s: the trial ends unfinished after this long, s.
        settle_s: physics settling before calibration (grip closes), s.
        calibration_s: static period for F/T calibration (seed 000 VI-2), s.
        hold_after_s: how long the receiver must hold the object alone
            before the trial ends as complete, s.
        robot: the robot of ``r2h`` and ``h2r``.
        dual_arm: the two robots of ``r2r``.
        sensors: sensor models.
        controller_params: overrides of the controller's parameter dataclass.
        human: overrides of the sampled human parameters (both people in ``h2h``).
        objects: user objects (``[objects.NAME]`` tables, see objects.py).
        shelf: a shelf beside the robot (r2h: the object starts on it and the
            robot picks it up; h2r: the robot places it there after the
            handover); only for r2h and h2r. See the module docstring.
        vision: give the robot the eye-in-hand RGB-D camera
            :data:`DEFAULT_EYE_IN_HAND` (r2h and h2r only; needs an OpenGL
            context); its timing and noise are ``sensors.camera``.
        object_mass_scale: the simulated object weighs this many times what
            every party is told (the controllers' ``ControllerContext.object``
            and the simulated person keep the named object's numbers): a
            heavier object than configured, a robustness check.
        object_friction_scale: the simulated object's sliding friction is
            this many times the named object's (below 1: more slippery than
            the parties assume).
    """

    scenario: str = "r2h"
    controller: str = "threshold"
    object: str = "bottle"
    seed: int = 0
    human_profile: str = "nominal"
    timeout_s: float = 10.0
    settle_s: float = 0.3
    calibration_s: float = 0.5
    hold_after_s: float = 0.8
    robot: RobotConfig = field(default_factory=RobotConfig)
    dual_arm: DualArmConfig = field(default_factory=DualArmConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    controller_params: dict[str, Any] = field(default_factory=dict)
    human: dict[str, Any] = field(default_factory=dict)
    objects: dict[str, Any] = field(default_factory=dict)
    shelf: bool = False
    vision: bool = False
    object_mass_scale: float = 1.0
    object_friction_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.scenario not in PAIRINGS:
            raise ConfigError(
                f"scenario: unknown {self.scenario!r}; valid scenarios are {sorted(PAIRINGS)}"
            )
        if not isinstance(self.shelf, bool):
            raise ConfigError(f"shelf: expected true or false, got {self.shelf!r}")
        if self.shelf and self.scenario not in SHELF_SCENARIOS:
            raise ConfigError(
                f"shelf: only the scenarios {list(SHELF_SCENARIOS)} have a shelf (the robot "
                f"picks the object from it or places it there), got scenario {self.scenario!r}"
            )
        if not isinstance(self.vision, bool):
            raise ConfigError(f"vision: expected true or false, got {self.vision!r}")
        if self.vision and self.scenario not in VISION_SCENARIOS:
            raise ConfigError(
                f"vision: only the scenarios {list(VISION_SCENARIOS)} have a robot with an "
                f"eye-in-hand camera, got scenario {self.scenario!r}"
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"seed: expected a non-negative integer, got {self.seed!r}")
        for name in ("object_mass_scale", "object_friction_scale"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and np.isfinite(v) and 0.05 <= v <= 20.0
            ):
                raise ConfigError(f"{name}: expected a number in 0.05..20, got {v!r}")
        for name in ("timeout_s", "settle_s", "calibration_s", "hold_after_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
                raise ConfigError(f"{name}: expected a finite number >= 0, got {v!r}")
        if self.timeout_s <= self.settle_s + self.calibration_s:
            raise ConfigError(
                f"timeout_s: expected more than settle_s + calibration_s "
                f"({self.settle_s + self.calibration_s} s), got {self.timeout_s}"
            )

    @property
    def pairing(self) -> Pairing:
        """The pairing this scenario names."""
        return PAIRINGS[self.scenario]

    @property
    def t_go_s(self) -> float:
        """Time of the start signal: after settling and calibration."""
        return self.settle_s + self.calibration_s

    @property
    def timing(self) -> TrialTiming:
        """The trial's cues and limits."""
        return TrialTiming(
            settle_s=self.settle_s,
            calibration_s=self.calibration_s,
            timeout_s=self.timeout_s,
            hold_after_s=self.hold_after_s,
        )

    def robot_config(self, body: str) -> RobotConfig:
        """The config of the robot body named ``body``."""
        if self.scenario == "r2r":
            if body not in ("right", "left"):
                raise ConfigError(f"r2r: no robot {body!r}; robots are ['left', 'right']")
            return self.dual_arm.right if body == "right" else self.dual_arm.left
        if body != "robot":
            raise ConfigError(f"{self.scenario}: no robot {body!r}; robots are ['robot']")
        return self.robot

    def shelf_spec(self) -> ShelfSpec | None:
        """The shelf of this scenario (moved with ``robot.base_pos``), or ``None``."""
        if not self.shelf:
            return None
        offset = np.asarray(self.robot.base_pos, dtype=float) - np.asarray(_DEFAULT_BASE_POS)
        return ShelfSpec().translated(offset)

    def scene_spec(self, obj: ObjectSpec, humans: dict[str, HumanParams]) -> SceneSpec:
        """The scene of this scenario, with ``humans`` (body name -> the sampled person)."""
        bodies: list[RobotBodySpec | HumanBodySpec] = []
        for name, kind in self.pairing.bodies:
            if kind == "robot":
                robot = self.robot_config(name).body(name)
                if self.vision:
                    robot = dataclasses.replace(robot, camera=DEFAULT_EYE_IN_HAND)
                bodies.append(robot)
            else:
                h = humans[name]
                bodies.append(HumanBodySpec(name, h.hand, h.p_world_start, h.q_world_hand))
        torso = None
        camera: dict[str, Any] = {}
        if self.scenario == "r2r":
            r, left = self.dual_arm.right.base_pos, self.dual_arm.left.base_pos
            cx, cy = 0.5 * (r[0] + left[0]), 0.5 * (r[1] + left[1]) - 0.15
            top = max(r[2], left[2])
            torso = ((cx, cy, 0.5 * top), (0.5 * abs(r[0] - left[0]) + 0.12, 0.1, 0.5 * top))
            camera = {
                "camera_pos": (1.3, 1.6, 1.5),
                "camera_xyaxes": (-0.78, 0.62, 0, -0.3, -0.38, 0.87),
            }
        return SceneSpec(
            name=f"handover_{self.scenario}",
            bodies=tuple(bodies),
            object=obj,
            giver=self.pairing.giver,
            sensors=self.sensors,
            torso=torso,
            shelf=self.shelf_spec(),
            # r2h: the robot giver picks the object from the shelf; h2r: it starts
            # in the person's hand and the robot places it on the shelf.
            object_start="shelf" if self.shelf and self.scenario == "r2h" else "hand",
            **camera,
        )


def facing_human(params: HumanParams) -> HumanParams:
    """A person drawn for the ``+x`` side, moved to face it from the robot's side.

    The person's sampled geometry (its stand distance ``s`` from the origin,
    hand start, handover location) is mirrored by ``x -> s - x, y -> -y``
    (a half turn about the vertical through ``x = s / 2``): the person then
    stands at the origin, where the robot stands in r2h, facing ``+x``, and
    its handover location stays at the same fraction of the distance.
    """
    s = params.stand_distance_m

    def mirror(p: tuple[float, float, float]) -> tuple[float, float, float]:
        return (s - p[0], -p[1], p[2])

    w, x, y, z = params.q_world_hand
    q = (-z, -y, x, w)  # a half turn about world z, (0, 0, 0, 1) (x) (w, x, y, z)
    return dataclasses.replace(
        params,
        p_world_start=mirror(params.p_world_start),
        p_world_handover=mirror(params.p_world_handover),
        q_world_hand=q,
    )
