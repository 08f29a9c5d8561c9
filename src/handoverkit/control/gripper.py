"""Force-controlled parallel-jaw gripper with a finite finger speed.

The control law (per finger ``i``, written in closing coordinates: ``s_i =
-dq_i`` is the closing speed, ``v = HandParams.finger_speed_mps`` the speed
limit, ``F_max = HandParams.max_grip_force_N``):

Closing, commanded squeeze ``F = min(F_cmd, F_max) > 0``:

    g_i = clip(K (v - s_i), -F_max, F),      K = F / v
    f_i = min(g_i, g_j + F_touch)            (j the other finger)

``g_i`` is the force-speed line of a current-limited drive: ``F`` at stall
(``s = 0``), zero at the speed limit, so a free finger accelerates toward ``v``
and settles there from below (never faster), and a blocked finger pushes with
exactly ``F``; when the object pushes the finger open (``s < 0``) the force
stays at ``F`` (force control, no extra stiffness). The coupling ``f_i <= g_j +
F_touch`` keeps the hand from shoving the object sideways: while one finger
already touches the object and the other still travels, the touching finger
only presses with what the travelling finger needs plus a light
``F_touch`` (default 1 N); once both are blocked both push with ``F``, so the
net sideways force on the object is zero. The law is continuous
(piecewise linear) in the finger speeds.

Opening, ``F_cmd == 0``: both fingers track the opening speed
``v_open = v min(1, (w_max - width) / (2 d_slow))`` with
``g = clip(K_o (v_open - dq_i), -F_max, F_max)``, ``K_o = F_max / v``, so they
open at ``v`` and slow down over the last ``d_slow`` (2 mm) before the full
stroke instead of slamming into the stop.

Discrete-time stability. The velocity gain ``K`` reaches ``F_max / v`` (1400 N
s/m for the Franka Hand). With the control held constant over a tick ``dt``,
the speed error shrinks by ``1 - dt K / m`` per tick, ``m`` the finger's mass
plus its reflected drive inertia (``finger_armature_kg``), so ``m >= dt F_max
/ v`` keeps it monotone (no overshoot beyond the speed limit). Real
spindle- or gear-driven grippers have reflected inertias of that order or
larger; :class:`GripperController` refuses a hand that breaks the bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handoverkit.errors import ConfigError, InputError, require_finite
from handoverkit.hands import HandParams

_D_SLOW_M = 0.002  # m, opening slow-down distance per finger


@dataclass(frozen=True)
class GripperParams:
    """Parameters of the gripper force law (see the module docstring).

    Attributes:
        touch_force_N: light contact force a finger may press with while the
            other finger is still travelling, N (``F_touch``).
        command_rate_hz: rate at which the gripper accepts a new grip-force
            command, Hz: the robot body samples the commanded force every
            ``1 / command_rate_hz`` and holds it in between, while the finger
            force law itself runs every control tick. Default 50 Hz, the
            WSG-50 of seed 004 IV ("the gripper accepts velocity commands at
            50 Hz"); at least the control rate (1 kHz) means no hold.
    """

    touch_force_N: float = 1.0  # N
    command_rate_hz: float = 50.0  # Hz

    def __post_init__(self) -> None:
        v = self.touch_force_N
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (math.isfinite(v) and v >= 0)
        ):
            raise ConfigError(f"GripperParams.touch_force_N: expected a number >= 0 N, got {v!r}")
        r = self.command_rate_hz
        if (
            isinstance(r, bool)
            or not isinstance(r, int | float)
            or not (math.isfinite(r) and r > 0)
        ):
            raise ConfigError(f"GripperParams.command_rate_hz: expected a number > 0 Hz, got {r!r}")


class GripperController:
    """Commanded grip force -> the two finger actuator forces, one call per tick.

    Args:
        hand: the hand's parameters.
        dt_s: control period, s (the physics step it is held over).
        touch_force_N: light contact force a finger may press with while the
            other finger is still travelling, N.

    Raises:
        ConfigError: bad arguments, or a finger drive too light for ``dt_s``
            (see the module docstring).
    """

    def __init__(
        self, hand: HandParams, *, dt_s: float = 0.001, touch_force_N: float = 1.0
    ) -> None:
        require_finite("GripperController.dt_s", dt_s)
        require_finite("GripperController.touch_force_N", touch_force_N)
        if not dt_s > 0:
            raise ConfigError(f"GripperController.dt_s: expected > 0, got {dt_s}")
        if touch_force_N < 0:
            raise ConfigError(
                f"GripperController.touch_force_N: expected >= 0, got {touch_force_N}"
            )
        m_eff = hand.finger_mass_kg + hand.finger_armature_kg
        m_min = dt_s * hand.max_grip_force_N / hand.finger_speed_mps
        if m_eff < m_min:
            raise ConfigError(
                f"GripperController: finger mass + armature {m_eff:.3g} kg too small for "
                f"dt_s={dt_s} (speed loop gain {hand.max_grip_force_N / hand.finger_speed_mps:.4g} "
                "N s/m): expected HandParams.finger_armature_kg >= "
                f"{m_min - hand.finger_mass_kg:.3g}"
            )
        self.hand = hand
        self.dt_s = float(dt_s)
        self.touch_force_N = float(touch_force_N)
        self._f_max = float(hand.max_grip_force_N)
        self._v = float(hand.finger_speed_mps)
        self._w_max = float(hand.max_width_m)
        self._k_open = self._f_max / self._v

    def step(
        self,
        width: float,
        finger_q: np.ndarray,
        finger_qd: np.ndarray,
        grip_force_cmd_N: float,
    ) -> np.ndarray:
        """Finger actuator forces for this tick.

        Args:
            width: current hand width (distance between the pads), m.
            finger_q: finger openings ``(left, right)``, ``(2,)``, m (0 = closed).
                Only checked; the law uses ``width`` and the speeds.
            finger_qd: finger opening speeds, ``(2,)``, m/s (positive opens).
            grip_force_cmd_N: desired squeeze force, N, ``>= 0``; 0 opens the
                hand; values above ``max_grip_force_N`` saturate.

        Returns:
            ``ctrl``, ``(2,)``, N: force of each finger actuator along its
            opening axis (negative closes), for ``Arm.set_finger_forces``.

        Raises:
            InputError: non-finite inputs or a negative grip force.
        """
        F = float(grip_force_cmd_N)
        if not F >= 0.0:  # also rejects NaN
            raise InputError(f"GripperController.step.grip_force_cmd_N: expected >= 0, got {F}")
        w = float(width)
        qd_l, qd_r = float(finger_qd[0]), float(finger_qd[1])
        isfinite = math.isfinite
        if not (
            isfinite(w)
            and isfinite(qd_l)
            and isfinite(qd_r)
            and isfinite(float(finger_q[0]))
            and isfinite(float(finger_q[1]))
            and isfinite(F)
        ):
            raise InputError(
                f"GripperController.step: expected finite inputs, got width={w}, "
                f"finger_q={finger_q!r}, finger_qd={finger_qd!r}, grip_force_cmd_N={F}"
            )
        # The clips are written out: builtin min/max cost ~0.15 us a call here.
        f_max, v = self._f_max, self._v
        if F > 0.0:
            if F > f_max:
                F = f_max
            k = F / v
            # closing speed s = -qd, so v - s = v + qd; g = clip(k (v + qd), -f_max, F)
            g_l = k * (v + qd_l)
            g_l = -f_max if g_l < -f_max else (F if g_l > F else g_l)
            g_r = k * (v + qd_r)
            g_r = -f_max if g_r < -f_max else (F if g_r > F else g_r)
            f_l = g_r + self.touch_force_N  # f = min(g, g_other + F_touch)
            f_l = f_l if f_l < g_l else g_l
            f_r = g_l + self.touch_force_N
            f_r = f_r if f_r < g_r else g_r
            return np.array([-f_l, -f_r])
        gap = self._w_max - w
        scale = (gap if gap > 0.0 else 0.0) / (2.0 * _D_SLOW_M)
        v_open = v * (scale if scale < 1.0 else 1.0)
        k = self._k_open
        c_l = k * (v_open - qd_l)
        c_r = k * (v_open - qd_r)
        return np.array(
            [
                -f_max if c_l < -f_max else (f_max if c_l > f_max else c_l),
                -f_max if c_r < -f_max else (f_max if c_r > f_max else c_r),
            ]
        )
