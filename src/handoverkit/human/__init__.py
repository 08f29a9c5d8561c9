"""The simulated human partner: its hand's parameters, its behaviour, per-trial profiles.

- :mod:`.hand`: :class:`HumanHandParams`, the physical hand and arm as
  numbers (the MuJoCo model built from them is
  :mod:`handoverkit.sim.human_hand`).
- :mod:`.behaviour`: :class:`SimulatedHuman`, a Party that reaches, grasps,
  shares the load and releases like a person (seed 000 IV-B, Chan et al. 2012);
  :class:`MoverSignal`, the ``mover`` giver's random motion of the object it
  presents (seed 004 II-B).
- :mod:`.profiles`: :func:`sample_human` draws a person from a named profile
  with the trial's generator.

Nothing here imports the simulator: the person's behaviour is a Party like
any robot controller.
"""

from handoverkit.human.behaviour import HumanParams, MoverSignal, SimulatedHuman, grip_force_law
from handoverkit.human.hand import Q_WORLD_HUMAN_HAND, HumanHandParams
from handoverkit.human.profiles import (
    HUMAN_PROFILES,
    HumanProfile,
    register_profile,
    sample_human,
    sample_nominal,
)

__all__ = [
    "HUMAN_PROFILES",
    "Q_WORLD_HUMAN_HAND",
    "HumanHandParams",
    "HumanParams",
    "HumanProfile",
    "MoverSignal",
    "SimulatedHuman",
    "grip_force_law",
    "register_profile",
    "sample_human",
    "sample_nominal",
]
