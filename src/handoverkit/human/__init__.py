"""The simulated human partner: a compliant hand, its behaviour, and per-trial profiles.

- :mod:`.hand`: the physical hand (palm, thumb and finger pads on a free,
  force-driven body) and :class:`HumanBody`, which turns a Command into forces.
- :mod:`.behaviour`: :class:`SimulatedHuman`, a Party that reaches, grasps,
  shares the load and releases like a person (seed 000 IV-B, Chan et al. 2012).
- :mod:`.profiles`: :func:`sample_human` draws a person from a named profile
  with the trial's generator.
"""

from handoverkit.human.behaviour import HumanParams, SimulatedHuman, grip_force_law
from handoverkit.human.hand import (
    Q_WORLD_HUMAN_HAND,
    HumanBody,
    HumanHandles,
    HumanHandParams,
    add_human_hand,
)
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
    "HumanBody",
    "HumanHandParams",
    "HumanHandles",
    "HumanParams",
    "HumanProfile",
    "SimulatedHuman",
    "add_human_hand",
    "grip_force_law",
    "register_profile",
    "sample_human",
    "sample_nominal",
]
