"""Low-level control: Command -> joint torques and finger forces.

``gripper`` turns a commanded grip force into the two finger actuator forces
of a parallel-jaw hand (force control with a finite finger speed).

``limit_surface`` and ``grasp_force`` are the slip-avoiding grasp-force law
of seed 004 II-A: the minimum normal force keeping a fingertip load inside
the limit surface, plus a dynamic term regulating the LuGre-estimated slip
speed to zero (eq. 1-3).

``visual_servo`` is seed 004 II-B's visual servoing on 3-D feature points
with an EKF on the object's velocity (eq. 4-15).
"""

from handoverkit.control.grasp_force import (
    GraspForceController,
    GraspForceParams,
    GraspMode,
    static_grasp_force,
)
from handoverkit.control.limit_surface import LimitSurfaceParams, min_normal_force
from handoverkit.control.visual_servo import (
    VisualServoController,
    VisualServoEKF,
    VisualServoParams,
)

__all__ = [
    "GraspForceController",
    "GraspForceParams",
    "GraspMode",
    "LimitSurfaceParams",
    "VisualServoController",
    "VisualServoEKF",
    "VisualServoParams",
    "min_normal_force",
    "static_grasp_force",
]
