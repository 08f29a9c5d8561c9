"""Cue sources: the partner's signal that a handover starts (seed 004 III).

In seed 004 the person shows a hand gesture ("turn left" for H2R, "turn
right" for R2H, recognised by MediaPipe in the robot's camera images); the
robot starts the matching state machine and takes the hand's location as the
handover location. A :class:`CueSource` is what a controller asks each tick
whether such a cue has come; it returns a :class:`Cue` once, when it is
recognised.

:class:`ScriptedCueSource` stands in for the recogniser where there is no
camera: it gives its cue when the trial's ``"go"`` event arrives in the
observation (plus an optional recognition delay) and locates it at the
partner's hand as the tracker last delivered it. The camera-based source of
the visual-cue side implements the same protocol from
:attr:`Observation.camera <handoverkit.party.Observation.camera>`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.party import Observation

__all__ = ["Cue", "CueKind", "CueSource", "ScriptedCueSource"]


class CueKind(enum.Enum):
    """Which handover a cue asks for (seed 004 Fig. 4)."""

    H2R = "h2r"  # the person gives: "turn left"
    R2H = "r2h"  # the person asks for the object: "turn right"


@dataclass(frozen=True, slots=True)
class Cue:
    """One recognised cue.

    Attributes:
        kind: the handover asked for.
        t_s: when it was recognised (the tick it was returned on), s.
        p_world: where the partner's hand was when it gave the cue, ``(3,)``,
            m; ``None`` when the source could not locate it.
    """

    kind: CueKind
    t_s: float
    p_world: np.ndarray | None


@runtime_checkable
class CueSource(Protocol):
    """What a handover state machine waits on."""

    def reset(self) -> None:
        """Forget any cue of a previous trial."""
        ...

    def update(self, obs: Observation) -> Cue | None:
        """Look at this tick's observation; return a cue the tick it is recognised, else None."""
        ...


class ScriptedCueSource:
    """A cue of a fixed kind, given when the trial's ``"go"`` event arrives.

    Args:
        kind: the cue it gives (a :class:`CueKind` or its value).
        delay_s: recognition delay after ``"go"``, s (0: the same tick).

    The cue's location is the partner's tracked hand (``obs.partner``) on the
    tick the cue is given, ``None`` if the tracker has delivered nothing yet.
    It gives one cue per trial.
    """

    def __init__(self, kind: CueKind | str, delay_s: float = 0.0) -> None:
        try:
            self.kind = CueKind(kind)
        except ValueError:
            valid = [k.value for k in CueKind]
            raise ConfigError(
                f"ScriptedCueSource.kind: expected one of {valid}, got {kind!r}"
            ) from None
        if isinstance(delay_s, bool) or not (
            isinstance(delay_s, int | float) and math.isfinite(delay_s) and delay_s >= 0
        ):
            raise ConfigError(
                f"ScriptedCueSource.delay_s: expected a finite number >= 0, got {delay_s!r}"
            )
        self.delay_s = float(delay_s)
        self.reset()

    def reset(self) -> None:
        """Forget the go event and the cue given."""
        self._t_go: float | None = None
        self._given = False

    def update(self, obs: Observation) -> Cue | None:
        """Return the cue on the first tick at least ``delay_s`` after ``"go"``."""
        if self._given:
            return None
        if self._t_go is None:
            if "go" not in obs.cues:
                return None
            self._t_go = obs.t_s
        if obs.t_s < self._t_go + self.delay_s - 1e-9:
            return None
        self._given = True
        partner = obs.partner
        p = None if partner is None else np.array(partner.p_world, dtype=float)
        return Cue(self.kind, obs.t_s, p)
