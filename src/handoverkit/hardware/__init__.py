"""Real-hardware backends: what a real robot's 1 kHz loop reads and drives.

- :mod:`handoverkit.hardware.franka`: any controller on a Franka FR3 through
  pylibfranka's 1 kHz torque loop (safety limits, dry run, the gripper in its
  own process, franky-sim on loopback).
- :mod:`handoverkit.hardware.ft`: external wrist force/torque sensors behind
  one small :class:`~handoverkit.hardware.ft.WrenchSource` protocol; first the
  ATI Net F/T box over its RDT UDP stream, with a loopback double
  (:class:`~handoverkit.hardware.ft.FakeNetFT`) for tests and for developing
  without a box.
- :mod:`handoverkit.hardware.tracker`: the partner's tracked hand as UDP pose
  datagrams.

Nothing here imports MuJoCo, ``handoverkit.sim`` or a robot vendor's bindings
at package import; each backend module imports only what it needs.
"""

from __future__ import annotations

import abc
from typing import Self

__all__ = ["ClosesOnExit"]


class ClosesOnExit(abc.ABC):
    """A resource (a socket, a thread, a process) that a ``with`` block closes at its end."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the resource (idempotent)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
