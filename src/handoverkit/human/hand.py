"""The simulated human's hand and arm, as parameters (no simulator here).

:class:`HumanHandParams` describes the physical hand and arm of the simulated
person; :data:`Q_WORLD_HUMAN_HAND` its orientation facing the robot. The
MuJoCo model built from them and its runtime (arm forces, grip) live in
:mod:`handoverkit.sim.human_hand`, so the person's behaviour (a Party) never
imports the simulator.

Default numbers: hand mass 0.45 kg (0.6 % of a 75 kg adult, Winter,
*Biomechanics and Motor Control of Human Movement*, 4th ed., table 4.1);
grip up to 40 N (a comfortable pinch/power grip well under the ~100 N
maximal pinch of adults); aperture up to 0.11 m; arm endpoint stiffness
200-600 N/m and 5-20 N m/rad (issue 3; the relaxed-to-moderately-co-contracted
range of Mussa-Ivaldi et al. 1985 and Burdet et al. 2001 measurements of
human arm endpoint stiffness); skin friction about 1.0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handoverkit.errors import ConfigError

__all__ = ["Q_WORLD_HUMAN_HAND", "HumanHandParams"]

Q_WORLD_HUMAN_HAND = (math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0)
"""The human hand facing the robot: approach (local z) along world -x, closing
axis (local y) along world y, local x up (a -90 deg turn about world y)."""


def _positive(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise ConfigError(
                f"{type(obj).__name__}.{name}: expected a finite number > 0, got {v!r}"
            )


def _sizes(obj: object, name: str) -> tuple[float, float, float]:
    v = getattr(obj, name)
    try:
        arr = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{type(obj).__name__}.{name}: expected 3 lengths (m), got {v!r}"
        ) from None
    if len(arr) != 3 or not all(math.isfinite(x) and x > 0 for x in arr):
        raise ConfigError(f"{type(obj).__name__}.{name}: expected 3 lengths > 0 m, got {v!r}")
    return arr


@dataclass(frozen=True)
class HumanHandParams:
    """Physical parameters of the simulated human hand and arm (module docstring).

    Attributes:
        mass_kg: hand mass including both pads, kg.
        palm_size_m: palm box, full sizes along the hand's (x, y, z), m.
        palm_clearance_m: grasp centre to the palm's front face, m.
        pad_size_m: pad box, full sizes along (x, y, z), m (y: thickness).
        pad_mass_kg: mass of each pad, kg.
        pad_friction: MuJoCo friction ``(sliding, torsional m, rolling m)`` of skin.
        max_grip_force_N: largest grip (per pad normal force) it applies, N.
        max_aperture_m: widest opening between the pads, m.
        closing_speed_mps: rate of change of the opening when closing or opening, m/s.
        open_force_N: largest force a pad uses to open, N.
        pad_kp_N_per_m: stiffness of a pad's position loop, N/m.
        pad_kd_Ns_per_m: damping of a pad's position loop, N s/m.
        centering_N_per_m: opposition stiffness that keeps the two pads
            symmetric about the grasp frame, N/m: thumb and finger pinch about
            the hand, so a held object does not float sideways between two
            force-limited pads (without it the hand "loses" the object's
            position by centimetres).
        stiffness_N_per_m: arm translational stiffness at the hand, N/m (200-600).
        rot_stiffness_Nm_per_rad: arm rotational stiffness, N m/rad (5-20).
        damping_ratio: damping ratio of the arm's spring-damper (1: critical).
    """

    mass_kg: float = 0.45  # kg
    palm_size_m: tuple[float, float, float] = (0.09, 0.08, 0.025)  # m
    palm_clearance_m: float = 0.06  # m
    pad_size_m: tuple[float, float, float] = (0.04, 0.012, 0.03)  # m
    pad_mass_kg: float = 0.02  # kg
    pad_friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)  # (-, m, m)
    max_grip_force_N: float = 40.0  # N
    max_aperture_m: float = 0.11  # m
    closing_speed_mps: float = 0.3  # m/s (opening rate)
    open_force_N: float = 10.0  # N
    pad_kp_N_per_m: float = 2000.0  # N/m
    pad_kd_Ns_per_m: float = 12.0  # N s/m
    centering_N_per_m: float = 1500.0  # N/m
    stiffness_N_per_m: float = 400.0  # N/m
    rot_stiffness_Nm_per_rad: float = 12.0  # N m/rad
    damping_ratio: float = 1.0  # -

    def __post_init__(self) -> None:
        _positive(
            self,
            (
                "mass_kg",
                "palm_clearance_m",
                "pad_mass_kg",
                "max_grip_force_N",
                "max_aperture_m",
                "closing_speed_mps",
                "open_force_N",
                "pad_kp_N_per_m",
                "pad_kd_Ns_per_m",
                "centering_N_per_m",
                "stiffness_N_per_m",
                "rot_stiffness_Nm_per_rad",
                "damping_ratio",
            ),
        )
        object.__setattr__(self, "palm_size_m", _sizes(self, "palm_size_m"))
        object.__setattr__(self, "pad_size_m", _sizes(self, "pad_size_m"))
        if self.mass_kg <= 2.0 * self.pad_mass_kg:
            raise ConfigError(
                f"HumanHandParams.mass_kg: expected more than the two pads "
                f"({2.0 * self.pad_mass_kg:g} kg), got {self.mass_kg!r}"
            )
        fr = tuple(self.pad_friction)
        if len(fr) != 3 or not all(math.isfinite(v) and v >= 0 for v in fr) or fr[0] <= 0:
            raise ConfigError(
                f"HumanHandParams.pad_friction: expected (sliding > 0, torsional >= 0, "
                f"rolling >= 0), got {self.pad_friction!r}"
            )
        if not 200.0 <= self.stiffness_N_per_m <= 2000.0:
            raise ConfigError(
                "HumanHandParams.stiffness_N_per_m: expected a human arm stiffness in "
                f"[200, 2000] N/m, got {self.stiffness_N_per_m!r}"
            )
        if self.palm_clearance_m < 0.5 * self.pad_size_m[2]:
            raise ConfigError(
                "HumanHandParams.palm_clearance_m: expected >= half the pad depth "
                f"({0.5 * self.pad_size_m[2]:g} m) so pads and palm do not overlap, "
                f"got {self.palm_clearance_m!r}"
            )
        # The pad loop is explicit at 1 ms: kd dt / m must stay well below 2.
        if self.pad_kd_Ns_per_m * 1e-3 / self.pad_mass_kg > 1.0:
            raise ConfigError(
                "HumanHandParams.pad_kd_Ns_per_m: expected kd * 1 ms / pad_mass_kg <= 1 for a "
                f"stable pad loop, got {self.pad_kd_Ns_per_m * 1e-3 / self.pad_mass_kg:.3g}"
            )

    @property
    def stiffness(self) -> np.ndarray:
        """Diagonal arm stiffness ``(6,)``: N/m then N m/rad."""
        return np.array([self.stiffness_N_per_m] * 3 + [self.rot_stiffness_Nm_per_rad] * 3)
