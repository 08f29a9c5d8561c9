"""LWR stiffness profiles (seed 001 eq. 12-16): exact fits, locality, parameters, speed."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.errors import ConfigError, InputError
from handoverkit.motion.lwr import (
    N_BASIS_SEED001,
    LwrModel,
    StiffnessEvaluator,
    StiffnessProfiles,
    fit_lwr,
    fit_stiffness_profiles,
    lwr_activations,
    lwr_centres_widths,
    lwr_value,
    lwr_values,
)

T_DEMO = 7.639  # s, the demonstrated giver's release time (seed 001 Table 1)
T = np.linspace(0.0, T_DEMO, 400)
T_DENSE = np.linspace(0.0, T_DEMO, 3001)  # between the fitted samples too

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
COMPILED = [False, pytest.param(True, marks=needs_numba)]


def dip(t: np.ndarray) -> np.ndarray:
    """A smooth stiffness profile, N/m: 1000 N/m with a 400 N/m dip around the handover."""
    return 1000.0 - 400.0 * np.exp(-0.5 * ((t - 4.0) / 1.5) ** 2)


@pytest.mark.parametrize("solver", ["joint", "local"])
def test_fits_a_constant_exactly(solver: str) -> None:
    model = fit_lwr(T, np.full_like(T, 1000.0), solver=solver)
    np.testing.assert_allclose(lwr_values(model, T_DENSE), 1000.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.slopes, 0.0, atol=1e-9)
    np.testing.assert_allclose(model.offsets, 1000.0, atol=1e-9)


@pytest.mark.parametrize("solver", ["joint", "local"])
def test_fits_a_linear_ramp_exactly(solver: str) -> None:
    ramp = lambda t: 200.0 + 50.0 * t  # N/m  # noqa: E731
    model = fit_lwr(T, ramp(T), solver=solver)
    np.testing.assert_allclose(lwr_values(model, T_DENSE), ramp(T_DENSE), rtol=0, atol=1e-9)
    # every line is the ramp itself, written about its centre: b_k = y(c_k)
    np.testing.assert_allclose(model.slopes, 50.0, atol=1e-9)
    np.testing.assert_allclose(model.offsets, ramp(np.asarray(model.centres)), atol=1e-9)


def test_fits_a_smooth_profile_within_20_N_per_m() -> None:
    """Three lines follow the 400 N/m dip within 20 N/m (5 % of the dip) everywhere."""
    model = fit_lwr(T, dip(T))
    err = np.abs(lwr_values(model, T_DENSE) - dip(T_DENSE))
    assert err.max() < 20.0, err.max()


def test_joint_fit_of_eq_16_has_the_least_squared_error() -> None:
    """Eq. 16 minimises the blended output's error, so no per-line fit can beat it."""
    joint = fit_lwr(T, dip(T), solver="joint")
    local = fit_lwr(T, dip(T), solver="local")
    sse = lambda m: float(np.sum((lwr_values(m, T) - dip(T)) ** 2))  # noqa: E731
    assert sse(joint) < sse(local)
    # and it is a minimum: perturbing any slope or offset increases the error
    base = sse(joint)
    for field in ("slopes", "offsets"):
        for k in range(3):
            for d in (-1e-3, 1e-3):
                values = list(getattr(joint, field))
                values[k] += d
                assert sse(dataclasses.replace(joint, **{field: tuple(values)})) > base


def test_seed001_uses_three_lines_with_centres_spread_over_the_demo() -> None:
    model = fit_lwr(T, dip(T))
    assert N_BASIS_SEED001 == 3 and model.n_basis == 3
    np.testing.assert_allclose(model.centres, [0.0, T_DEMO / 2, T_DEMO])
    assert model.domain == (0.0, T_DEMO)
    # neighbours intersect at half height, midway between centres
    phi_tilde = lambda x, c, s: math.exp(-0.5 * ((x - c) / s) ** 2)  # noqa: E731
    mid = 0.25 * T_DEMO
    assert phi_tilde(mid, model.centres[0], model.widths[0]) == pytest.approx(0.5)
    assert phi_tilde(mid, model.centres[1], model.widths[1]) == pytest.approx(0.5)


def test_parameter_vector_round_trip() -> None:
    model = fit_lwr(T, dip(T))
    v = model.to_vector()
    assert v.shape == (6,)
    np.testing.assert_array_equal(v, [*model.centres, *model.offsets])
    assert model.from_vector(v) == model

    profiles = fit_stiffness_profiles(T, dip(T), 0.1 * dip(T))
    w = profiles.to_vector()
    assert w.shape == (12,) and profiles.n_params == 12
    np.testing.assert_array_equal(w[:3], profiles.k_p.centres)
    np.testing.assert_array_equal(w[3:6], profiles.k_p.offsets)
    np.testing.assert_array_equal(w[6:9], profiles.k_o.centres)
    np.testing.assert_array_equal(w[9:], profiles.k_o.offsets)
    assert profiles.from_vector(w) == profiles

    rng = np.random.default_rng(0)
    changed = w + rng.normal(0.0, 1.0, 12)
    again = profiles.from_vector(changed)
    np.testing.assert_allclose(again.to_vector(), changed, rtol=0, atol=1e-12)
    # widths and slopes are not policy parameters: kept
    assert again.k_p.widths == profiles.k_p.widths and again.k_o.slopes == profiles.k_o.slopes


def test_an_offset_changes_the_profile_near_its_centre_only() -> None:
    model = fit_lwr(T, dip(T))
    delta = 100.0  # N/m
    v = model.to_vector()
    v[3] += delta  # b_1, the line centred at t = 0
    bumped = model.from_vector(v)
    change = lwr_values(bumped, T_DENSE) - lwr_values(model, T_DENSE)
    # the profile is linear in the offsets: the change is delta * phi_1(t) exactly
    np.testing.assert_allclose(change, delta * lwr_activations(model, T_DENSE)[:, 0], atol=1e-9)
    c1, c3 = model.centres[0], model.centres[2]
    assert bumped.value(c1) - model.value(c1) > 0.5 * delta
    assert abs(bumped.value(c3) - model.value(c3)) < 0.05 * delta
    assert np.all(np.diff(change) <= 1e-12)  # falls off monotonically away from c_1


def test_moving_a_centre_carries_its_line() -> None:
    """Lines pivot about their centres: shifting c_k moves line k with it (b_k: its value there)."""
    model = LwrModel(
        centres=(0.0, 5.0, 10.0), widths=(0.5, 0.5, 0.5), slopes=(10.0, -40.0, 10.0),
        offsets=(800.0, 600.0, 900.0), domain=(0.0, 10.0),
    )  # fmt: skip
    v = model.to_vector()
    v[1] += 1.0  # c_2: 5 s -> 6 s
    moved = model.from_vector(v)
    assert moved.centres[1] == 6.0 and moved.offsets == model.offsets
    # where line 2 dominates, the profile is the old one shifted by 1 s
    for x in (4.5, 5.0, 5.5):
        assert moved.value(x + 1.0) == pytest.approx(model.value(x), abs=1e-6)
    assert moved.value(6.0) == pytest.approx(600.0, abs=1e-9)


def test_scalar_and_vector_evaluation_agree() -> None:
    model = fit_lwr(T, dip(T))
    xs = np.linspace(-1.0, T_DEMO + 1.0, 257)
    scalar = np.array([lwr_value(model, float(x)) for x in xs])
    np.testing.assert_allclose(scalar, lwr_values(model, xs), rtol=1e-13, atol=1e-10)
    assert type(lwr_value(model, 1.0)) is float
    assert lwr_values(model, 2.0).shape == ()
    phi = lwr_activations(model, xs)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0)  # eq. 13


def test_inputs_are_clamped_into_the_demonstrated_range() -> None:
    model = fit_lwr(T, 200.0 + 50.0 * T)  # a ramp: extrapolating would keep rising
    assert model.value(-3.0) == model.value(0.0)
    assert model.value(T_DEMO + 10.0) == model.value(T_DEMO)
    assert model.value(T_DEMO + 10.0) == pytest.approx(200.0 + 50.0 * T_DEMO)


def test_far_centres_do_not_divide_zero_by_zero() -> None:
    """Every unnormalised weight underflows 38 widths away; the normalisation must still work."""
    model = LwrModel(
        centres=(1e3, 2e3, 3e3), widths=(1.0, 1.0, 1.0), slopes=(0, 0, 0),
        offsets=(10.0, 20.0, 30.0), domain=(0.0, 1.0),
    )  # fmt: skip
    assert model.value(0.5) == pytest.approx(10.0)
    np.testing.assert_allclose(lwr_values(model, [0.0, 1.0]), 10.0)


def test_stiffness_profiles_evaluate_both() -> None:
    profiles = fit_stiffness_profiles(T, np.full_like(T, 1000.0), np.full_like(T, 100.0))
    k_p, k_o = profiles.value(3.0)
    assert k_p == pytest.approx(1000.0) and k_o == pytest.approx(100.0)


@pytest.mark.parametrize("compiled", COMPILED)
def test_the_evaluator_writes_both_profiles_as_lwr_value_gives_them(compiled: bool) -> None:
    """The stiffness diagonal [K_p x3, K_o x3] is lwr_value of each profile (to round-off),
    inside and outside the domain, for profiles of different sizes, moved centres, and
    centres so far away that every unnormalised weight underflows."""
    k_p = fit_lwr(T, dip(T))
    k_o = fit_lwr(T, 0.1 * dip(T) + 5.0 * T, n_basis=5, solver="local")
    far = LwrModel(
        centres=(1e3, 2e3, 3e3), widths=(1.0, 1.0, 1.0), slopes=(0, 0, 0),
        offsets=(10.0, 20.0, 30.0), domain=(0.0, 1.0),
    )  # fmt: skip
    moved = k_p.from_vector([1.0, 2.5, 7.0, 900.0, 500.0, 1100.0])
    rng = np.random.default_rng(0)
    xs = np.concatenate([[0.0, T_DEMO, -1.0, T_DEMO + 1.0], rng.uniform(-2.0, T_DEMO + 2.0, 300)])
    out = np.full(6, np.nan)
    for a, b in ((k_p, k_o), (far, moved), (moved, far)):
        ev = StiffnessEvaluator(StiffnessProfiles(k_p=a, k_o=b), compiled=compiled)
        assert ev.compiled is compiled
        for x in xs.tolist():
            got = ev.diagonal_into(x, out)
            want = (lwr_value(a, x), lwr_value(b, x))
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
            assert type(got[0]) is float and type(got[1]) is float
            np.testing.assert_array_equal(out, [got[0]] * 3 + [got[1]] * 3)
        assert ev.value(2.0) == StiffnessProfiles(k_p=a, k_o=b).value(2.0)
    # an x of another type (an int, numpy's float) and an out of another dtype still work
    ev = StiffnessEvaluator(StiffnessProfiles(k_p=k_p, k_o=k_o), compiled=compiled)
    want = (lwr_value(k_p, 3.0), lwr_value(k_o, 3.0))
    assert ev.diagonal_into(3, out) == pytest.approx(want, rel=1e-12)
    assert ev.diagonal_into(np.float64(3.0), out) == pytest.approx(want, rel=1e-12)
    out32 = np.zeros(6, dtype=np.float32)
    ev.diagonal_into(3.0, out32)
    np.testing.assert_allclose(out32, [want[0]] * 3 + [want[1]] * 3, rtol=1e-6)
    with pytest.raises(InputError, match=r"shape \(6,\)"):
        ev.diagonal_into(3.0, np.zeros(5))
    with pytest.raises(ConfigError, match="StiffnessProfiles"):
        StiffnessEvaluator(k_p)  # type: ignore[arg-type]


def test_scalar_evaluation_is_cheap_enough_for_a_1kHz_loop() -> None:
    model = fit_lwr(T, dip(T))
    n = 2000
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for i in range(n):
            lwr_value(model, 0.003 * i)
        best = min(best, (time.perf_counter() - t0) / n)
    assert best < 20e-6, f"{best * 1e6:.1f} us per call"


def test_centres_and_widths_helper() -> None:
    c, w = lwr_centres_widths(0.0, 2.0, 3, intersection_height=0.5)
    np.testing.assert_allclose(c, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(w, 0.5 / math.sqrt(2.0 * math.log(2.0)))
    c1, w1 = lwr_centres_widths(0.0, 2.0, 1)
    assert c1.tolist() == [0.0] and w1.tolist() == [2.0]
    one = fit_lwr(T, 300.0 + 0.0 * T, n_basis=1)
    assert one.value(1.0) == pytest.approx(300.0)


@pytest.mark.parametrize(
    ("x", "y", "kwargs"),
    [
        (T, T[:-1], {}),  # shapes differ
        (T.reshape(20, 20), T.reshape(20, 20), {}),  # not 1-D
        (T, np.where(T > 1, np.nan, T), {}),  # not finite
        (np.full(10, 2.0), np.arange(10.0), {}),  # a single input value
        (T[:5], T[:5], {}),  # 5 samples for 6 unknowns
    ],
)
def test_bad_fit_inputs_raise_input_error(x: object, y: object, kwargs: dict) -> None:
    with pytest.raises(InputError):
        fit_lwr(x, y, **kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_basis": 0},
        {"intersection_height": 1.0},
        {"intersection_height": 0.0},
        {"solver": "global"},
        {"regularisation": -1.0},
    ],
)
def test_bad_fit_settings_raise_config_error(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        fit_lwr(T, dip(T), **kwargs)


def test_bad_models_and_vectors() -> None:
    good = {
        "centres": (0.0, 1.0), "widths": (0.5, 0.5), "slopes": (0.0, 0.0),
        "offsets": (1.0, 2.0), "domain": (0.0, 1.0),
    }  # fmt: skip
    LwrModel(**good)
    for change in (
        {"widths": (0.5, 0.0)},
        {"widths": (0.5,)},
        {"offsets": (1.0, math.inf)},
        {"domain": (1.0, 0.0)},
        {"centres": ()},
    ):
        with pytest.raises(ConfigError):
            LwrModel(**{**good, **change})
    model = LwrModel(**good)
    with pytest.raises(InputError):
        model.from_vector([0.0, 1.0, 2.0])
    with pytest.raises(InputError):
        model.from_vector([0.0, 1.0, 2.0, math.nan])
    with pytest.raises(InputError):
        lwr_values(model, [0.0, math.nan])
    profiles = StiffnessProfiles(model, model)
    with pytest.raises(InputError):
        profiles.from_vector(np.zeros(6))
    with pytest.raises(ConfigError):
        StiffnessProfiles(model, "stiff")
