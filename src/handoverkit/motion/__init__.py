"""What generates desired motion: minimum-jerk profiles, dynamical systems, DMPs, GMR.

Each concept is its own module (``motion.minimum_jerk`` first); the numerics are
pure functions of arrays, and stateful generators hold only their state.
"""
