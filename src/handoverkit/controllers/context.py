"""What a robot controller may know before a trial: its context (no simulator state)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handoverkit.hands import HandParams
from handoverkit.mechanics import GRAVITY
from handoverkit.objects import ObjectSpec
from handoverkit.party import Role
from handoverkit.perception.gestures import EyeInHandCamera
from handoverkit.spatial import rotate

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
        shelf_tcp: where a shelf is, as the robot needs it: the TCP position
            that puts the robot's grasp point at its place on the object when
            the object stands on the shelf's spot, ``(3,)``, m (seed 004 IV:
            H2R places the object "in a predefined position on the shelf",
            R2H picks it from there); ``None`` in a scene without a shelf.
        camera: the robot's eye-in-hand camera (its intrinsics and its mount on
            the hand, the hand-eye calibration), whose frames arrive as
            ``Observation.camera``; ``None`` without one.
    """

    role: Role
    object: ObjectSpec
    hand: HandParams
    dt_s: float
    start_pos: np.ndarray
    start_quat: np.ndarray
    retract_pos: np.ndarray
    t_go_s: float = 0.0
    shelf_tcp: np.ndarray | None = None
    camera: EyeInHandCamera | None = None

    @property
    def approach_axis(self) -> np.ndarray:
        """The hand's approach axis in the world at its start orientation (TCP +z), ``(3,)``."""
        return rotate(np.asarray(self.start_quat, dtype=float), np.array([0.0, 0.0, 1.0]))

    @property
    def offset_partner_to_own(self) -> np.ndarray:
        """Where this robot holds the object relative to where the partner does, ``(3,)``, m.

        The robot's grasp point minus the partner's (the object's giver and
        receiver grasp offsets), in the object frame, which is the world frame
        for the upright object every scene starts with.
        """
        obj = self.object
        giver = np.asarray(obj.grasp_offset_giver, dtype=float)
        receiver = np.asarray(obj.grasp_offset_receiver, dtype=float)
        return giver - receiver if self.role is Role.GIVER else receiver - giver

    @property
    def weight_N(self) -> float:
        """The object's weight ``m_o g``, N."""
        return -float(self.object.mass_kg) * float(GRAVITY[2])
