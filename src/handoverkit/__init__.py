"""handoverkit: fluid object handovers between robots and people.

The package implements the controllers, estimators and learning methods of
three handover papers, runs them against a physically simulated partner in
MuJoCo, and scores every trial with the field's metrics. See DESIGN.md in the
project for the layers; the public entry points are re-exported here.

Conventions (said once, used everywhere): SI units; world frame z up with
gravity along -z; quaternions ``(w, x, y, z)``; wrenches ``[f; tau]`` as
6-vectors in the world frame unless a name says otherwise.
"""

from importlib.metadata import PackageNotFoundError, version

from handoverkit.errors import (
    ConfigError,
    FileFormatError,
    HandoverError,
    InputError,
    MissingFileError,
    NotAvailableError,
    PhysicsError,
    SensorError,
)

try:
    __version__ = version("handoverkit")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = [
    "ConfigError",
    "FileFormatError",
    "HandoverError",
    "InputError",
    "MissingFileError",
    "NotAvailableError",
    "PhysicsError",
    "SensorError",
    "__version__",
]
