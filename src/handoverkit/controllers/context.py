"""What a robot controller may know before a trial: its context (no simulator state)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handoverkit.hands import HandParams
from handoverkit.objects import ObjectSpec
from handoverkit.party import Role

__all__ = ["ControllerContext"]


@dataclass(frozen=True)
class ControllerContext:
    """What a robot controller knows before the trial starts.

    Attributes:
        role: giver or receiver.
        object: the object's :class:`~handoverkit.objects.ObjectSpec` (the
            fluid controller of seed 000 assumes a known mass; grasp offsets
            say where each party holds it).
        hand: the robot hand's description (:class:`~handoverkit.hands.HandParams`:
            mass, centre of mass, stroke, force, speed, TCP offset); the
            simulation builds the same hand from it.
        dt_s: control period, s.
        start_pos: TCP start position, m; ``start_quat`` its orientation.
        retract_pos: where to go after the handover, m.
        t_go_s: nominal time of the start signal (the "go" cue is authoritative).
    """

    role: Role
    object: ObjectSpec
    hand: HandParams
    dt_s: float
    start_pos: np.ndarray
    start_quat: np.ndarray
    retract_pos: np.ndarray
    t_go_s: float = 0.0
