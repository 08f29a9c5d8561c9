"""The target shaper: its limits hold, a still goal is reached, the kernel equals the reference."""

from __future__ import annotations

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.errors import ConfigError
from handoverkit.motion import target_shaper as ts
from handoverkit.motion.target_shaper import TargetShaper

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
COMPILED = [False, pytest.param(True, marks=needs_numba)]
P0 = np.array([0.35, 0.0, 0.95])


def _random_params(rng: np.random.Generator) -> tuple[float, float, float]:
    """``(omega_n, max_speed_mps, max_accel_mps2)``: rad/s, m/s, m/s^2."""
    return (
        float(rng.uniform(0.5, 30.0)),
        float(rng.uniform(0.05, 2.0)),
        float(rng.uniform(0.1, 20.0)),
    )


@pytest.mark.parametrize("compiled", COMPILED)
def test_limits_hold_and_a_still_goal_is_reached(compiled: bool) -> None:
    """Speed and acceleration never exceed their limits; the target settles on the goal."""
    sh = TargetShaper(P0, omega_n=6.0, max_speed_mps=0.3, max_accel_mps2=1.5, compiled=compiled)
    goal = P0 + np.array([0.4, -0.3, 0.2])
    dt = 0.001
    speed_limited = accel_limited = 0
    v_last = sh.v.copy()
    for _ in range(6000):
        _, v = sh.step(goal, dt)
        speed = float(np.linalg.norm(v))
        accel = float(np.linalg.norm(v - v_last)) / dt
        assert speed <= 0.3 * (1 + 1e-12) and accel <= 1.5 * (1 + 1e-9)
        speed_limited += speed > 0.3 * (1 - 1e-9)
        accel_limited += accel > 1.5 * (1 - 1e-6)
        v_last = v.copy()
    assert speed_limited > 100 and accel_limited > 100
    np.testing.assert_allclose(sh.p, goal, atol=1e-6)
    assert np.linalg.norm(sh.v) < 1e-5


@pytest.mark.parametrize("compiled", COMPILED)
def test_state_is_one_vector_that_p_and_v_view(compiled: bool) -> None:
    sh = TargetShaper(P0, compiled=compiled)
    assert sh.compiled is compiled
    p, v = sh.step(P0 + 0.1, 0.001)
    assert p is sh.p and v is sh.v
    assert np.shares_memory(p, sh._state) and np.shares_memory(v, sh._state)
    assert np.linalg.norm(v) > 0.0
    sh.reset(np.array([0.1, 0.2, 0.3]))
    np.testing.assert_array_equal(sh.p, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(sh.v, 0.0)
    with pytest.raises(AttributeError):
        sh.p = np.zeros(3)  # type: ignore[misc]


def test_layout_packs_state_and_parameters() -> None:
    assert ts.LAYOUT.size("state") == 9 and ts.LAYOUT.size("params") == 3
    sh = TargetShaper(P0, omega_n=5.0, max_speed_mps=0.25, max_accel_mps2=3.0)
    pv = ts.LAYOUT.views("params", sh._params, ts._AT)
    assert [float(pv[k]) for k in ("omega_n", "max_speed", "max_accel")] == [5.0, 0.25, 3.0]
    sv = ts.LAYOUT.views("state", sh._state, ts._AT)
    np.testing.assert_array_equal(sv["p"], P0)
    np.testing.assert_array_equal(sv["v"], 0.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [("omega_n", 0.0), ("max_speed_mps", -1.0), ("max_accel_mps2", float("nan"))],
)
def test_bad_params_raise_config_error(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        TargetShaper(P0, **{field: value})  # type: ignore[arg-type]


# --------------------------------------------------------------------------- compiled kernel


@needs_numba
def test_step_kernel_equals_the_numpy_reference_on_random_states() -> None:
    """Random parameters, states, goals and periods: unlimited steps, steps limited by the
    acceleration, by the speed, and by both, each bit-close to the reference's."""
    rng = np.random.default_rng(0)
    counts = {"free": 0, "accel": 0, "speed": 0}
    for _ in range(2000):
        params = _random_params(rng)
        omega_n, max_speed, max_accel = params
        ref = TargetShaper(rng.normal(0.0, 0.5, 3), *params, compiled=False)
        ref.v[...] = rng.normal(0.0, 1.0, 3) * max_speed * rng.uniform(0.0, 1.5)
        goal = ref.p + rng.normal(0.0, 1.0, 3) * 10.0 ** rng.uniform(-4.0, 0.0)
        dt = float(10.0 ** rng.uniform(-4.0, -1.5))
        state, vec = ts._kernel_vectors(omega_n, max_speed, max_accel)
        sv = ts.LAYOUT.views("state", state, ts._AT)
        sv["p"][...], sv["v"][...], sv["goal"][...] = ref.p, ref.v, goal
        v_before = ref.v.copy()
        ts._step_kernel(state, vec, ts._AT, dt)
        p_ref, v_ref = ref.step(goal, dt)
        np.testing.assert_allclose(sv["p"], p_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sv["v"], v_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(sv["goal"], goal)  # an input: only read
        if np.linalg.norm(v_ref) >= max_speed * (1 - 1e-12):
            counts["speed"] += 1
        elif np.linalg.norm(v_ref - v_before) / dt >= max_accel * (1 - 1e-9):
            counts["accel"] += 1
        else:
            counts["free"] += 1
    assert min(counts.values()) > 200, counts


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_shaper_equals_the_reference_for_random_parameters(seed: int) -> None:
    """Whole runs with random parameters and jumping, noisy goals, public calls only."""
    rng = np.random.default_rng(10 + seed)
    params = _random_params(rng)
    fast, ref = (TargetShaper(P0, *params, compiled=c) for c in (True, False))
    goal = P0.copy()
    for k in range(3000):
        if k % 400 == 0:
            goal = P0 + rng.normal(0.0, 0.3, 3)
        noisy = goal + rng.normal(0.0, 1e-3, 3)
        a, b = fast.step(noisy, 0.001), ref.step(noisy, 0.001)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-12, atol=1e-15)


@needs_numba
def test_read_only_and_strided_goals_take_the_kernel_with_its_one_type() -> None:
    jit.warm_up()
    fast, ref = (TargetShaper(P0, compiled=c) for c in (True, False))
    block = np.zeros((3, 2))
    block[:, 0] = P0 + 0.2
    read_only = P0 - 0.1
    read_only.flags.writeable = False
    for goal in (block[:, 0], read_only):
        for _ in range(50):
            np.testing.assert_allclose(fast.step(goal, 0.001)[0], ref.step(goal, 0.001)[0],
                                       rtol=1e-12, atol=1e-15)  # fmt: skip
    assert len(ts._step_kernel.signatures) == 1  # type: ignore[attr-defined]
