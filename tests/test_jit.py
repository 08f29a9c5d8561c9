"""The compiled kernels: nothing compiles inside a trial, and both paths give the same trial."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types

import pytest

from handoverkit import jit
from handoverkit.runner import RunOptions, build_config, build_world, run

_METRICS_TO_COMPARE = (
    "total_time_s",
    "passing_time_s",
    "internal_force_mean_N",
    "internal_force_max_N",
    "peak_wrist_force_N",
    "object_slip_mm",
    "receiver_grasp_time_s",
    "giver_release_time_s",
    "sim_time_s",
)


def _dispatchers() -> dict[str, object]:
    """Every numba dispatcher defined in a loaded handoverkit module."""
    from numba.core.registry import CPUDispatcher

    found = {}
    for name, module in list(sys.modules.items()):
        if not (name.startswith("handoverkit") and isinstance(module, types.ModuleType)):
            continue
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher):
                found[f"{name}.{attr}"] = value
    return found


@pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
@pytest.mark.parametrize("scenario", ["r2h", "h2r"])
def test_a_trial_compiles_nothing_after_warm_up(scenario: str) -> None:
    """A compile inside the loop would cost ~1 s of one trial's wall time (and its RTF)."""
    world = build_world(build_config(RunOptions(scenario=scenario, overrides={"seed": 1})))
    jit.warm_up()
    before = {k: len(d.signatures) for k, d in _dispatchers().items()}
    assert len(before) >= 8  # the kernels of the loop are found at all
    result = world.run()
    assert result.end_reason == "complete"
    assert result.trial.meta["compiled_kernels"] is True
    after = {k: len(d.signatures) for k, d in _dispatchers().items()}
    grew = {k: (before.get(k, 0), n) for k, n in after.items() if n != before.get(k, 0)}
    assert not grew, f"compiled during the trial: {grew}"


@pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
def test_kernels_and_numpy_references_give_the_same_trial() -> None:
    """Whole r2h trial on both paths: the kernels differ from the references by rounding only."""
    fast = run(RunOptions(scenario="r2h", overrides={"seed": 0}, progress=False)).metrics
    env = dict(os.environ, HANDOVERKIT_JIT="0")
    out = subprocess.run(
        [sys.executable, "-m", "handoverkit.cli", "run", "r2h", "--seed", "0", "--json"],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    ref = json.loads(out)
    assert ref["compiled_kernels"] is False and fast["compiled_kernels"] is True
    assert ref["success"] is fast["success"] is True
    for key in _METRICS_TO_COMPARE:
        assert fast[key] == pytest.approx(ref[key], rel=1e-6, abs=1e-9), key
