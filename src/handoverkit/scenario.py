"""Scenario configuration: one frozen dataclass tree for a whole trial.

``ScenarioConfig`` is what ``handoverkit run`` builds from its flags and an
optional TOML file (see :mod:`handoverkit.config`), and what the Python API
takes. Geometry convention of every scene: the robot base stands at the
origin on a 0.45 m pedestal facing +x; the human stands 1.0-1.3 m away facing
-x; the hands' approach axes are +x (robot) and -x (human) and both close
along world y; the object is upright, the giver holding its upper part and
the receiver its lower part (see :class:`handoverkit.objects.ObjectSpec`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.sim.sensors import SENSOR_PRESETS, SensorParams

SCENARIOS: dict[str, str] = {
    "r2h": "robot gives the object to the simulated human (MuJoCo world)",
    "h2r": "the simulated human gives the object to the robot (MuJoCo world)",
    "synthetic": "load-share estimator on a synthetic wrench stream (no physics)",
}

# Orientation of the robot's hand at the handover: approach axis (local +z)
# along world +x, closing axis (local y) along world y: a +90 deg turn about y.
Q_WORLD_ROBOT_HAND = (float(np.cos(np.pi / 4)), 0.0, float(np.sin(np.pi / 4)), 0.0)


@dataclass(frozen=True)
class RobotConfig:
    """Placement and hand of the robot.

    Attributes:
        base_pos: robot base position, m (on a 0.45 m pedestal: the Panda reaches a
            horizontal, forward-facing grasp at 0.9-1.15 m from there).
        hand: hand preset name (``"wsg50"``, the default: its 0.11 m stroke leaves
            the tracking error of a handover room around a bottle; or ``"franka"``,
            0.08 m).
        start_pos: TCP start position, m.
        start_quat: TCP start orientation ``(w, x, y, z)``.
        retract_pos: where the robot goes after the handover, m.
    """

    base_pos: tuple[float, float, float] = (0.0, 0.0, 0.45)
    hand: str = "wsg50"
    start_pos: tuple[float, float, float] = (0.35, 0.0, 0.95)
    start_quat: tuple[float, float, float, float] = Q_WORLD_ROBOT_HAND
    retract_pos: tuple[float, float, float] = (0.30, 0.0, 0.95)

    def __post_init__(self) -> None:
        for name in ("base_pos", "start_pos", "retract_pos"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"RobotConfig.{name}: expected 3 finite numbers, got {v!r}")
        q = np.asarray(self.start_quat, dtype=float)
        if q.shape != (4,) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise ConfigError(
                "RobotConfig.start_quat: expected a unit quaternion (w, x, y, z), "
                f"got {self.start_quat!r}"
            )
        if self.hand not in ("franka", "wsg50"):
            raise ConfigError(f"RobotConfig.hand: expected 'franka' or 'wsg50', got {self.hand!r}")


@dataclass(frozen=True)
class SensorsConfig:
    """Rates, latencies and noise of every simulated sensor (see sim.sensors)."""

    ft: SensorParams = SENSOR_PRESETS["ft"]
    finger: SensorParams = SENSOR_PRESETS["finger"]
    tracker: SensorParams = SENSOR_PRESETS["tracker"]
    vision: SensorParams = SENSOR_PRESETS["vision"]


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines one trial.

    Attributes:
        scenario: ``"r2h"``, ``"h2r"`` or ``"synthetic"``.
        controller: robot controller name (``handoverkit list controllers``).
        object: object name from the registry, or one defined in ``objects``.
        seed: the trial's seed; every random draw derives from it.
        human_profile: simulated human profile name.
        timeout_s: the trial ends unfinished after this long, s.
        settle_s: physics settling before calibration (grip closes), s.
        calibration_s: static period for F/T calibration (seed 000 VI-2), s.
        hold_after_s: how long the receiver must hold the object alone
            before the trial ends as complete, s.
        robot: robot placement and hand.
        sensors: sensor models.
        controller_params: overrides of the controller's parameter dataclass.
        human: overrides of the sampled human parameters.
        objects: user objects (``[objects.NAME]`` tables, see objects.py).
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
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    controller_params: dict[str, Any] = field(default_factory=dict)
    human: dict[str, Any] = field(default_factory=dict)
    objects: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ConfigError(
                f"scenario: unknown {self.scenario!r}; valid scenarios are {sorted(SCENARIOS)}"
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"seed: expected a non-negative integer, got {self.seed!r}")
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
    def t_go_s(self) -> float:
        """Time of the start signal: after settling and calibration."""
        return self.settle_s + self.calibration_s
