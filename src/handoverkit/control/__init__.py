"""Low-level control: Command -> joint torques and finger forces.

``gripper`` turns a commanded grip force into the two finger actuator forces
of a parallel-jaw hand (force control with a finite finger speed).
"""
