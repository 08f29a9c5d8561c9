"""MuJoCo simulation: robot and hand models, scene assembly, sensors and the world loop.

``panda`` builds the Franka Emika Panda and its parallel-jaw hand in code with
``MjSpec``; ``mjcf_arm`` loads any other arm from an MJCF file and mounts the
same hand and wrist force/torque sensor on it; ``arm`` gives allocation-light
runtime access (joint state, TCP pose and twist, Jacobian, mass matrix, torque
commands, F/T wrench) to a compiled model.
"""
