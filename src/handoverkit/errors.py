"""The one error hierarchy of handoverkit.

Every error the package raises on purpose derives from :class:`HandoverError`,
so a caller (and the CLI) can catch one type. Each subclass also derives from
the builtin it refines (``ValueError``, ``FileNotFoundError``...) so code
that already catches those keeps working.

Messages say what was wrong, what was expected and where, e.g.
``"RigidObject.mass_kg: expected > 0, got -0.5"``.
"""

from __future__ import annotations


class HandoverError(Exception):
    """Base of every error raised on purpose by handoverkit."""


class ConfigError(HandoverError, ValueError):
    """A parameter or configuration value is invalid (wrong range, unknown name)."""


class PhysicsError(ConfigError):
    """Physical parameters are inconsistent (negative mass, non-physical inertia)."""


class InputError(HandoverError, ValueError):
    """An input array has the wrong shape, is not finite, or breaks an invariant."""


class SensorError(InputError):
    """A sensor sample is unusable (NaN, missing, out of range)."""


class FileFormatError(HandoverError, ValueError):
    """A file exists but cannot be read as the expected format."""


class MissingFileError(HandoverError, FileNotFoundError):
    """A file the caller named does not exist."""


class OutputError(HandoverError, OSError):
    """An output (a folder, a file) cannot be written where the caller asked."""


class BenchInterruptedError(HandoverError, RuntimeError):
    """The bench stopped before its plan was done (a worker process died).

    ``bench.json`` keeps every trial finished before; running the same bench
    again resumes.
    """


class RobotConnectionError(HandoverError, ConnectionError):
    """A robot, its gripper or a sensor did not answer at the address given."""


class NotAvailableError(HandoverError):
    """A feature is not part of this installation or not implemented yet.

    Raised instead of returning a fake result; the message says what is
    missing and, where there is one, how to get it.
    """


def require_finite(name: str, value: object) -> None:
    """Raise :class:`InputError` unless ``value`` is a finite number or array."""
    import numpy as np

    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values, got {arr!r}")


def require_time_step(owner: str, dt_s: object) -> float:
    """``dt_s`` as a float; :class:`InputError` naming ``owner`` unless it is finite and > 0 s."""
    try:
        dt = float(dt_s)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        dt = float("nan")
    if isinstance(dt_s, bool) or not 0.0 < dt < float("inf"):
        raise InputError(f"{owner}: dt_s expected a finite number > 0 (s), got {dt_s!r}")
    return dt
