"""Robot handover controllers, one module each; every one is a Party.

The registry :data:`CONTROLLERS` maps a name to a factory taking a
:class:`ControllerContext` (what a controller may know before the trial: its
role, the object's physical properties, its hand, the control period and its
start pose; never simulator state) and a dict of parameter overrides.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from handoverkit.controllers.context import ControllerContext
from handoverkit.errors import ConfigError
from handoverkit.party import Party


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller: its factory and one line of description."""

    factory: Callable[[ControllerContext, dict[str, Any]], Party]
    description: str
    scenarios: tuple[str, ...] | None = None  # the pairings it is made for; None: every one


def _threshold(context: ControllerContext, overrides: dict[str, Any]) -> Party:
    from handoverkit.config import replace_from_dict
    from handoverkit.controllers.threshold import ThresholdController, ThresholdParams

    params = replace_from_dict(ThresholdParams(), overrides, where="controller_params")
    return ThresholdController(context, params)


def _haptic_fsm(context: ControllerContext, overrides: dict[str, Any]) -> Party:
    from handoverkit.config import replace_from_dict
    from handoverkit.controllers.haptic_fsm import HapticFsmController, HapticFsmParams

    params = replace_from_dict(HapticFsmParams(), overrides, where="controller_params")
    return HapticFsmController(context, params)


def _r2r_demo(context: ControllerContext, overrides: dict[str, Any]) -> Party:
    from handoverkit.config import replace_from_dict
    from handoverkit.controllers.r2r_demo import R2RDemo, R2RDemoParams

    params = replace_from_dict(R2RDemoParams(), overrides, where="controller_params")
    return R2RDemo(context, params)


def _dmp_policy(context: ControllerContext, overrides: dict[str, Any]) -> Party:
    from handoverkit.config import replace_from_dict
    from handoverkit.controllers.dmp_policy import DMPPolicyController, DMPPolicyParams

    params = replace_from_dict(DMPPolicyParams(), overrides, where="controller_params")
    return DMPPolicyController(context, params.load_policy(), params)


def _fluid(context: ControllerContext, overrides: dict[str, Any]) -> Party:
    from handoverkit.config import replace_from_dict
    from handoverkit.controllers.fluid import FluidController, FluidParams

    params = replace_from_dict(FluidParams(), overrides, where="controller_params")
    return FluidController(context, params.load_model(), params)


CONTROLLERS: dict[str, ControllerEntry] = {
    "threshold": ControllerEntry(
        _threshold,
        "seed 000 VI-3 baseline: approach, stop 0.1 m short, open when load share < 0.2",
    ),
    "fluid": ControllerEntry(
        _fluid,
        "seed 000 V: learned coupled dynamical systems on the load share, phase-less release",
        scenarios=("r2h", "h2r"),
    ),
    "haptic-fsm": ControllerEntry(
        _haptic_fsm,
        "seed 004 III: R2H/H2R state machines on tactile haptic cues, slip-avoiding grip",
        # Its cues expect a person as partner: a receiver that lifts part of the
        # weight (eq. 17), a giver that lets go when pulled. Two of them (r2r) wait.
        scenarios=("r2h", "h2r"),
    ),
    "r2r-demo": ControllerEntry(
        _r2r_demo,
        "seed 001's demonstration: a slow scripted r2r handover (t_r 6.834 s, t_g 7.639 s)",
        scenarios=("r2r",),
    ),
    "dmp-policy": ControllerEntry(
        _dmp_policy,
        # controller_params.policy names a policy JSON; default: the packaged fit of r2r-demo.
        "seed 001's policy: per-arm DMPs, LWR stiffness, timed grasp and release",
        scenarios=("r2r",),
    ),
}


def check_scenario(name: str, scenario: str) -> None:
    """Raise :class:`ConfigError` if controller ``name`` is not made for ``scenario``."""
    entry = CONTROLLERS.get(name)
    if entry is not None and entry.scenarios is not None and scenario not in entry.scenarios:
        raise ConfigError(
            f"controller {name!r} runs in the scenarios {list(entry.scenarios)}, "
            f"not in {scenario!r}"
        )


def make_controller(name: str, context: ControllerContext, overrides: dict[str, Any]) -> Party:
    """Build the controller registered as ``name``.

    Raises:
        ConfigError: unknown name (the message lists the registered ones).
    """
    entry = CONTROLLERS.get(name)
    if entry is None:
        raise ConfigError(
            f"controller: unknown {name!r}; valid controllers are {sorted(CONTROLLERS)}"
        )
    return entry.factory(context, dict(overrides))


__all__ = [
    "CONTROLLERS",
    "ControllerContext",
    "ControllerEntry",
    "check_scenario",
    "make_controller",
]
