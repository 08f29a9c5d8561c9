"""The fluid controller's coupled dynamical systems (seed 000 V-A, eq. 8-10): learning and use.

One model is fitted once for the module (10 synthetic demonstrations at
200 Hz, ``spread=0.3``, BIC over ``K <= 4``: some 5 s) and two more
demonstrations are held out. Held-out reproduction is required within
:data:`HOLDOUT_LIMITS` (what the learned systems achieve on these
demonstrations with a margin; the demonstrations themselves differ by
about 1 cm in the receiver's path and 0.6 N in the giver's grip, which no
model of ``z`` alone can know).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.errors import ConfigError, FileFormatError, InputError, MissingFileError
from handoverkit.learning import fluid
from handoverkit.learning.fluid import (
    fit_fluid_model,
    holdout_error,
    learn_fluid,
    plot_fluid_model,
    save_fluid_model,
    synthetic_demos,
)
from handoverkit.motion import cds
from handoverkit.motion.cds import (
    ALPHA_FULL,
    ALPHA_ZERO,
    TABLE_TOL,
    FluidModel,
    GMRStack,
    RoleModel,
    TabulatedConditional,
    load_fluid_model,
    lyapunov_corrected,
    speed_bounded,
    z_and_z_dot_of,
    z_dot_of,
    z_dot_of_batch,
    z_of,
    z_of_batch,
)
from handoverkit.motion.gmr import gmr_direct
from handoverkit.spatial import integrate_quat, quat_error, quat_from_axis_angle, quat_mul

HOLDOUT_LIMITS = {
    "giver_position_rms_m": 0.03,
    "receiver_position_rms_m": 0.03,
    "giver_position_final_m": 0.01,
    "receiver_position_final_m": 0.01,
    "giver_angle_rms_rad": 0.05,
    "receiver_angle_rms_rad": 0.05,
    "giver_grip_rms_N": 1.0,
    "receiver_grip_rms_N": 0.5,
}
"""Largest accepted error on each held-out demonstration (m, rad, N)."""

CDS_FILE = Path(cds.__file__)

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
COMPILED = [False, pytest.param(True, marks=needs_numba)]


@pytest.fixture(scope="module")
def demos():
    return synthetic_demos(12, seed=1, rate_hz=200.0, spread=0.3)


@pytest.fixture(scope="module")
def model(demos) -> FluidModel:
    return fit_fluid_model(demos[:10], seed=0, max_components=4, n_approach=40, n_passing=30)


@pytest.fixture(scope="module")
def giver(model):
    return model.giver_ds()


@pytest.fixture(scope="module")
def receiver(model):
    return model.receiver_ds()


def unit(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# --------------------------------------------------------------------------- the party side


def test_cds_imports_neither_sklearn_nor_the_simulator():
    tree = ast.parse(CDS_FILE.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.add(node.module or "")
    bad = [n for n in names if n.split(".")[0] in ("sklearn", "mujoco", "matplotlib")]
    bad += [n for n in names if n.startswith(("handoverkit.sim", "handoverkit.learning"))]
    assert not bad, bad
    code = (
        "import sys\n"
        "import handoverkit.motion.cds\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('sklearn', 'mujoco')\n"
        "             or m.startswith(('handoverkit.sim', 'handoverkit.learning')))\n"
        "assert not bad, bad\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


# --------------------------------------------------------------------------- z


def test_z_takes_the_papers_branches():
    p = np.array([0.3, -0.1, 0.2])
    assert z_of(p, 1.0) == pytest.approx(np.linalg.norm(p), abs=1e-15)
    assert z_of(p, ALPHA_FULL) == pytest.approx(np.linalg.norm(p), abs=1e-15)  # "alpha = 1"
    for a in (0.0, 0.3, ALPHA_ZERO):
        assert z_of(p, a) == pytest.approx((a - ALPHA_FULL) / ALPHA_FULL, abs=1e-15)
    assert z_of(p, 0.0) == -1.0
    assert z_of(np.zeros(3), 1.0) == 0.0
    assert z_of(p, 1.3) == z_of(p, 1.0) and z_of(p, -0.2) == z_of(p, 0.0)  # clipped


def test_z_is_continuous_everywhere():
    """Lipschitz in (p, alpha): no jump where the paper's definition switches."""
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.6, 0.6, size=(4000, 3))
    a = rng.uniform(-0.1, 1.1, size=4000)
    dp = 1e-5 * rng.normal(size=p.shape)
    da = 1e-5 * rng.normal(size=a.shape)
    z0 = z_of_batch(p, a)
    z1 = z_of_batch(p + dp, a + da)
    gain = 1.0 + 1.5 / (ALPHA_FULL - ALPHA_ZERO) * np.linalg.norm(p, axis=1) + 1.0 / ALPHA_FULL
    step = np.linalg.norm(dp, axis=1) + np.abs(da)
    assert np.all(np.abs(z1 - z0) <= gain * step * 1.01 + 1e-15)
    for i in range(0, 4000, 97):
        assert z_of(p[i], a[i]) == pytest.approx(z0[i], abs=1e-15)


def test_z_slides_continuously_when_the_load_goes_while_the_giver_is_far():
    """A third party takes the object 30 cm before the handover position: z never jumps."""
    t = np.arange(0.0, 1.0, 0.001)
    p = np.column_stack([-0.3 + 0.05 * t, 0 * t, 0 * t])  # still approaching slowly
    a = np.clip(1.0 - 1.5 * (t - 0.2), 0.0, 1.0)
    a = a + 0.004 * np.sin(200 * t) * (t < 0.2)  # load-share noise near 1
    z = z_of_batch(p, np.minimum(a, 1.0))
    assert np.max(np.abs(np.diff(z))) < 0.02  # 1 ms steps; the paper's switch would jump 0.3
    assert z[0] == pytest.approx(0.3) and z[-1] == -1.0
    assert np.all(np.abs(z[t < 0.2] - np.linalg.norm(p[t < 0.2], axis=1)) < 1e-12)  # noise ignored


def test_z_dot_is_the_derivative_of_z():
    rng = np.random.default_rng(1)
    h = 1e-6
    checked = 0
    for _ in range(400):
        p, v = rng.uniform(-0.4, 0.4, 3), rng.normal(size=3)
        a, ad = rng.uniform(0.0, 1.0), rng.normal()
        if min(abs(a - k) for k in (0.0, ALPHA_ZERO, ALPHA_FULL, 1.0)) < 1e-3:
            continue  # the kinks
        fd = (z_of(p + h * v, a + h * ad) - z_of(p - h * v, a - h * ad)) / (2 * h)
        assert z_dot_of(p, v, a, ad) == pytest.approx(fd, rel=1e-5, abs=1e-7)
        checked += 1
    assert checked > 300
    p, v = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    a, ad = rng.uniform(0, 1, 50), rng.normal(size=50)
    batch = z_dot_of_batch(p, v, a, ad)
    for i in range(50):
        assert batch[i] == pytest.approx(z_dot_of(p[i], v[i], a[i], ad[i]), abs=1e-14)


# --------------------------------------------------------------------------- exactness


def test_giver_attractor_is_the_handover_position_at_full_load(giver):
    assert giver.arm.attractor(1.0).tolist() == [0.0, 0.0, 0.0]
    assert giver.arm.attractor(1.2).tolist() == [0.0, 0.0, 0.0]
    tick = giver.step(np.zeros(3), giver.angular.attractor_quat(0.0), 1.0)
    assert tick.v.tolist() == [0.0, 0.0, 0.0]  # the handover position is a fixed point
    assert np.all(np.abs(tick.omega) < 1e-12)
    # ...and the constraint is a constant shift of the GMR: E[p | 1] is what was subtracted
    off = giver.arm.attractor_table.offset
    gmr_1 = gmr_direct(giver.model.giver.attractor, np.array([1.0]), [0], [1, 2, 3])
    np.testing.assert_allclose(off, gmr_1, rtol=0, atol=1e-10)


def test_every_fixed_point_is_exact(giver, receiver):
    for s in (0.0, 0.4, 0.97):
        np.testing.assert_array_equal(giver.arm.velocity(giver.arm.attractor(s), s), 0.0)
    for ds in (giver, receiver):
        for z in (-1.0, -0.4, 0.0, 0.1):
            q_att = ds.angular.attractor_quat(z)
            assert np.all(np.abs(ds.angular.angular_velocity(q_att, z)) < 1e-12)
            assert ds.grip.rate(ds.grip.target(z), z) == 0.0
        np.testing.assert_array_equal(receiver.arm.velocity(receiver.arm.attractor(z), z), 0.0)


@pytest.mark.parametrize("compiled", COMPILED)
def test_stacked_gmr_equals_the_direct_definition(model, compiled):
    rng = np.random.default_rng(2)
    for role in (model.giver, model.receiver):
        stack = GMRStack([(role.arm, [0, 1, 2], [3, 4, 5]), (role.angular, [0, 1, 2], [3, 4, 5]),
                          (role.grip, [0], [1])], compiled=compiled)  # fmt: skip
        assert stack.compiled is compiled
        for scale in (0.3, 3.0, 100.0):  # near the data, far, and very far (own-max path)
            for _ in range(15):
                x = np.concatenate([
                    rng.normal(scale=0.05 * scale, size=3),
                    rng.normal(scale=0.05, size=3),
                    rng.normal(scale=0.5 * scale, size=1),
                ])  # fmt: skip
                out = stack.predict(x)
                want = [
                    gmr_direct(role.arm, x[:3], [0, 1, 2], [3, 4, 5]),
                    gmr_direct(role.angular, x[3:6], [0, 1, 2], [3, 4, 5]),
                    gmr_direct(role.grip, x[6:], [0], [1]),
                ]
                for m, w in enumerate(want):
                    np.testing.assert_allclose(out[m, : len(w)], w, rtol=1e-10, atol=1e-10)
    with pytest.raises(InputError):
        stack.predict(np.full(7, np.nan))
    with pytest.raises(InputError):
        stack.predict(np.zeros(6))


def test_tables_match_their_gmr_within_the_stated_tolerance(giver, receiver):
    rng = np.random.default_rng(3)
    tables = [giver.arm.attractor_table, receiver.arm.attractor_table]
    tables += [ds.angular.attractor_table for ds in (giver, receiver)]
    tables += [ds.grip.attractor_table for ds in (giver, receiver)]
    assert sum(t.approach is not None for t in tables) == 5  # every z table is piecewise
    for table in tables:
        assert table.max_error <= TABLE_TOL
        s = rng.uniform(table.lo, table.hi, 300)
        exact = np.array([_branch(table, x)[1].predict_batch(np.array([[x]]))[0] for x in s])
        exact += np.array([_branch(table, x)[2] for x in s]) - table.offset
        got = np.array([table(x)[0] for x in s])
        assert np.max(np.abs(got - exact)) <= TABLE_TOL
        np.testing.assert_allclose(table.batch(s), got, rtol=0, atol=1e-14)
        for i in (0, len(table.grid) // 3, len(table.grid) - 1):  # the nodes are the GMR
            gmm, cond, shift = _branch(table, table.grid[i])
            node = gmr_direct(gmm, table.grid[i : i + 1], [0], list(cond.output_dims))
            np.testing.assert_allclose(table.values[i], node + shift - table.offset, atol=1e-10)
        # the slope of a cell is the GMR's derivative at its middle, to the cell's accuracy
        mid = 0.5 * (table.grid[:-1] + table.grid[1:])
        for i in rng.integers(0, len(mid), 20):
            jac = _branch(table, mid[i])[1].jacobian(mid[i : i + 1])[:, 0]
            h = table.grid[1] - table.grid[0]
            assert np.all(np.abs(table.slopes[i] - jac) <= 1e-3 * np.abs(jac) + 10 * TABLE_TOL / h)
        # held outside the domain, slope 0 there
        lo, d_lo = table(table.lo - 1.0)
        hi, d_hi = table(table.hi + 5.0)
        assert lo == tuple(table.values[0]) and hi == tuple(table.values[-1])
        assert set(d_lo) == {0.0} and set(d_hi) == {0.0}


def _branch(table: TabulatedConditional, s: float):
    """The mixture, conditional and added constant that answer at ``s``."""
    if table.approach is not None and s >= 0.0:
        return table.approach, table.approach_conditional, table.join_shift
    return table.model, table.conditional, np.zeros(table.d_out)


def test_a_piecewise_table_joins_its_branches_at_zero_on_a_node(receiver):
    for table in (receiver.arm.attractor_table, receiver.grip.attractor_table):
        assert table.approach is not None and 0.0 in table.grid
        below = table.conditional.predict_batch(np.zeros((1, 1)))[0]
        above = table.approach_conditional.predict_batch(np.zeros((1, 1)))[0]
        np.testing.assert_allclose(table.join_shift, below - above, rtol=0, atol=1e-15)
        np.testing.assert_allclose(table(0.0)[0], below, rtol=0, atol=1e-12)
        for eps in (1e-9, -1e-9):  # continuous across the join
            np.testing.assert_allclose(table(eps)[0], below, rtol=0, atol=1e-6)
        # the top moves up by less than one cell of the first grid (1024 cells)
        assert 0.0 <= table.hi - receiver.model.z_max_m < (table.hi - table.lo) / 1000
    with pytest.raises(ConfigError, match="lo < 0 < hi"):
        TabulatedConditional(
            receiver.model.receiver.attractor, [1, 2, 3], 0.1, 0.5,
            approach=receiver.model.receiver.attractor_approach,
        )  # fmt: skip


def test_fitted_apart_the_passing_branch_keeps_what_its_samples_say():
    # Steep at the end of the approach (a receiver's hand still closing in as z -> 0),
    # still while passing: the passing branch of the table must stay still.
    rng = np.random.default_rng(4)
    z_app = np.concatenate([rng.uniform(0.0, 0.05, 400), rng.uniform(0.05, 0.5, 200)])
    z_pass = rng.uniform(-1.0, 0.0, 300)
    y_app = -0.06 * (1.0 - np.exp(-z_app / 0.015)) + rng.normal(0, 1e-3, z_app.size)
    y_pass = rng.normal(0, 1e-3, z_pass.size)
    from handoverkit.motion.gmr import fit_gmm

    passing = fit_gmm(np.column_stack([z_pass, y_pass]), max_components=4, seed=0)
    approach = fit_gmm(np.column_stack([z_app, y_app]), max_components=4, seed=0)
    table = TabulatedConditional(passing, [1], -1.0, 0.5, approach=approach)
    assert np.max(np.abs(table.batch(np.linspace(-1.0, 0.0, 200)))) < 3e-3
    assert table(0.3)[0][0] < -0.05  # and the approach branch keeps its own shape


@pytest.mark.parametrize("compiled", COMPILED)
def test_the_fused_tick_equals_the_separate_systems(model, compiled):
    giver, receiver = model.giver_ds(compiled=compiled), model.receiver_ds(compiled=compiled)
    rng = np.random.default_rng(4)
    for _ in range(60):
        p = rng.normal(scale=0.15, size=3)
        q = unit(np.array([1.0, *rng.normal(scale=0.3, size=3)]))
        a, ad, u = rng.uniform(0, 1), rng.normal(), rng.uniform(0, 14)
        tick = giver.step(p, q, a, u, alpha_dot_g=ad)
        v = giver.arm.velocity(p, a, ad)
        z = z_of(p, a)
        zd = z_dot_of(p, v, a, ad)
        np.testing.assert_allclose(tick.v, v, rtol=0, atol=1e-12)
        assert tick.z == pytest.approx(z, abs=1e-15) and tick.z_dot == pytest.approx(zd, abs=1e-12)
        np.testing.assert_allclose(tick.omega, giver.angular.angular_velocity(q, z, zd), atol=1e-12)
        assert tick.grip_rate == pytest.approx(giver.grip.rate(u, z, zd), abs=1e-10)
        assert tick.grip_target == giver.grip.target(z)
        v_tw, w_tw = giver.twist(p, q, a, alpha_dot_g=ad)
        np.testing.assert_allclose(v_tw, tick.v, rtol=0, atol=1e-15)  # no grip input: one
        np.testing.assert_allclose(w_tw, tick.omega, rtol=0, atol=1e-15)  # zero more in a sum
        z, zd = rng.uniform(-1.2, 0.6), rng.normal()
        tick = receiver.step(p, q, z, u, z_dot=zd)
        np.testing.assert_allclose(tick.v, receiver.arm.velocity(p, z, zd), atol=1e-12)
        np.testing.assert_allclose(
            tick.omega, receiver.angular.angular_velocity(q, z, zd), atol=1e-12
        )
        assert tick.grip_rate == pytest.approx(receiver.grip.rate(u, z, zd), abs=1e-10)


@needs_numba
def test_compiled_and_numpy_ticks_agree(model):
    pairs = [(model.giver_ds(compiled=c), model.receiver_ds(compiled=c)) for c in (False, True)]
    rng = np.random.default_rng(9)
    for _ in range(100):
        p = rng.normal(scale=0.3, size=3)
        q = unit(np.array([1.0, *rng.normal(scale=0.4, size=3)]))
        s, sd, u = rng.uniform(-1.1, 1.1), rng.normal(), rng.uniform(0, 14)
        (g0, r0), (g1, r1) = pairs
        for a, b in (
            (g0.step(p, q, s, u, alpha_dot_g=sd), g1.step(p, q, s, u, alpha_dot_g=sd)),
            (r0.step(p, q, s, u, z_dot=sd), r1.step(p, q, s, u, z_dot=sd)),
        ):
            np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a.omega, b.omega, rtol=0, atol=1e-12)
            assert a.grip_rate == pytest.approx(b.grip_rate, abs=1e-10)


def _same_tick(a: cds.FluidTick, b: cds.FluidTick) -> bool:
    """Bit for bit: the arrays' bytes, and the floats (``repr`` tells -0.0 from 0.0)."""
    return (
        a.v.tobytes() == b.v.tobytes()
        and a.omega.tobytes() == b.omega.tobytes()
        and repr(tuple(a)[2:]) == repr(tuple(b)[2:])
    )


@needs_numba
@pytest.mark.parametrize("packaged", [False, True])
def test_the_compiled_tick_is_its_python_reference_bit_for_bit(model, packaged):
    """One kernel for the whole tick: the same floats as the Python tick (same GMR sums)."""
    if packaged:
        from handoverkit.controllers.fluid import default_model

        model = default_model()
    giver, receiver = model.giver_ds(compiled=True), model.receiver_ds(compiled=True)
    assert giver.compiled and receiver.compiled
    rng = np.random.default_rng(12)
    for k in range(3000):
        p = rng.normal(scale=0.25, size=3)
        q = unit(np.array([1.0, *rng.normal(scale=0.4, size=3)]))
        a = float(np.clip(rng.uniform(-0.2, 1.2), 0.0, 1.0)) if k % 5 else rng.uniform(-0.2, 1.2)
        s, sd, zd = rng.uniform(-1.3, 1.0), rng.normal(), rng.normal()
        u = None if k % 9 == 0 else float(rng.uniform(-2.0, 25.0))
        px, py, pz = p.tolist()
        tick = giver.step(p, q, a, u, alpha_dot_g=sd)
        z = z_of(p, a, alpha_full=model.alpha_full, alpha_zero=model.alpha_zero)
        ref = giver._tick_reference(px, py, pz, q, a, sd, z, None, u)
        assert _same_tick(tick, ref), (tick, ref)
        tick = receiver.step(p, q, s, u, z_dot=zd)
        ref = receiver._tick_reference(px, py, pz, q, s, zd, s, zd, u)
        assert _same_tick(tick, ref), (tick, ref)
    # the tables' ends: held values, slope 0
    for s in (-5.0, -1.0, model.z_max_m, 7.0):
        tick = receiver.step(p, q, s, 3.0, z_dot=0.5)
        assert _same_tick(tick, receiver._tick_reference(px, py, pz, q, s, 0.5, s, 0.5, 3.0))


def test_z_and_its_rate_in_one_call_are_z_of_and_z_dot_of():
    rng = np.random.default_rng(3)
    for _ in range(500):
        p, v = rng.normal(scale=0.3, size=3), rng.normal(size=3)
        a, ad = rng.uniform(-0.1, 1.1), rng.normal()
        got = z_and_z_dot_of(tuple(p), tuple(v), a, ad, alpha_full=0.9, alpha_zero=0.8)
        want = (
            z_of(p, a, alpha_full=0.9, alpha_zero=0.8),
            z_dot_of(p, v, a, ad, alpha_full=0.9, alpha_zero=0.8),
        )
        assert repr(got) == repr(want)
    nan = float("nan")
    for bad in (([nan, 0, 0], [0, 0, 0], 1.0, 0.0), ([0, 0, 0], [0, 1e300, 0], 1.0, 0.0),
                ([0, 0], [0, 0, 0], 1.0, 0.0), ([0, 0, 0], [0, 0, 0], nan, 0.0),
                ([0, 0, 0], [0, 0, 0], 1.0, float("inf"))):  # fmt: skip
        with pytest.raises(InputError):
            z_and_z_dot_of(*bad)


def test_scalar_and_batch_corrections_agree():
    rng = np.random.default_rng(5)
    x, f = rng.normal(size=(500, 3)), rng.normal(size=(500, 3))
    x[:5] = 0.0
    got = speed_bounded(lyapunov_corrected(x, f, 2.0, 0.3, 8.0), 1.2)
    for i in range(500):
        c = cds._corrected3(*x[i], *f[i], 2.0, 0.3, 8.0)
        np.testing.assert_allclose(cds._bounded3(*c, 1.2), got[i], atol=1e-14)
        c1 = cds._corrected1(x[i, 0], f[i, 0], 2.0, 0.3, 8.0)
        want = lyapunov_corrected(x[i : i + 1, :1], f[i : i + 1, :1], 2.0, 0.3, 8.0)[0, 0]
        assert c1 == pytest.approx(want, abs=1e-14)
    r = np.linalg.norm(x, axis=1)
    fx = np.sum(x * lyapunov_corrected(x, f, 2.0, 0.3, 8.0), axis=1)
    assert np.all(fx <= -r * (2.0 * r * 0.3 / (0.3 + 2.0 * r)) + 1e-12)


# --------------------------------------------------------------------------- stability


def _arm_field(ds, s: float):
    """The arm's velocity for a still master, vectorised (the batch twin of ArmDS.velocity)."""
    arm = ds.arm
    g = arm.attractor(s)

    def field(p: np.ndarray) -> np.ndarray:
        x = p - g
        f = arm.f.predict_batch(x) - arm.f_at_zero
        return speed_bounded(lyapunov_corrected(x, f, arm.rho, arm.floor, arm.gain), arm.v_max)

    return g, field


def _starts(rng, n: int, radius: float) -> np.ndarray:
    d = unit(rng.normal(size=(n, 3)))
    return d * rng.uniform(0.02, radius, size=(n, 1))


@pytest.mark.parametrize("role", ["giver", "receiver"])
def test_arm_reaches_its_attractor_from_anywhere(role, giver, receiver):
    """Starts up to 1 m away in every direction; V = |p - g|^2 decreases along the way."""
    ds = giver if role == "giver" else receiver
    rng = np.random.default_rng(6)
    masters = (1.0, 0.0) if role == "giver" else (0.3, 0.0, -1.0)
    dt = 0.004
    for s in masters:
        g, field = _arm_field(ds, s)
        p = g + _starts(rng, 40, 1.0)
        dist = np.linalg.norm(p - g, axis=1)
        for _ in range(int(10.0 / dt)):
            v = field(p)
            assert np.all(np.sum((p - g) * v, axis=1) <= 0.0)  # dV/dt <= 0 at every state
            p = p + dt * v
            new = np.linalg.norm(p - g, axis=1)
            assert np.all(new <= dist + 1e-9)
            dist = new
        assert dist.max() < 1e-3, (s, dist.max())
    # the fused tick (the controller's path) converges the same way from a far start
    p = np.array([0.5, -0.6, 0.4])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(int(12.0 / 0.005)):
        tick = ds.step(p, q, 0.3)  # alpha_g = 0.3 for the giver, z = 0.3 for the receiver
        p = p + 0.005 * tick.v
    assert np.linalg.norm(p - ds.arm.attractor(0.3)) < 1e-3


@pytest.mark.parametrize("role", ["giver", "receiver"])
def test_orientation_reaches_its_attractor_from_anywhere(role, giver, receiver):
    ds = giver if role == "giver" else receiver
    rng = np.random.default_rng(7)
    ang = ds.angular
    dt = 0.004
    for z in (0.3, -0.6):
        q_att = ang.attractor_quat(z)
        rv = unit(rng.normal(size=(30, 3))) * rng.uniform(0.05, 2.6, size=(30, 1))
        q = quat_from_axis_angle(rv)
        q = quat_mul(q, q_att)
        err = np.linalg.norm(quat_error(q, q_att), axis=1)
        for _ in range(int(10.0 / dt)):
            e = quat_error(q, q_att)  # rotvec(q conj(q_att))
            f = ang.f.predict_batch(e) - ang.f_at_zero
            w = speed_bounded(lyapunov_corrected(e, f, ang.rho, ang.floor, ang.gain), ang.w_max)
            assert np.all(np.sum(e * w, axis=1) <= 0.0)
            q = integrate_quat(q, w, dt)
            new = np.linalg.norm(quat_error(q, q_att), axis=1)
            assert np.all(new <= err + 1e-9)
            err = new
        assert err.max() < 1e-3, (z, err.max())


@pytest.mark.parametrize("role", ["giver", "receiver"])
def test_grip_reaches_its_target_from_anywhere(role, giver, receiver):
    grip = (giver if role == "giver" else receiver).grip
    for z in (0.2, 0.0, -0.5, -1.0):
        target = grip.target(z)
        for u in (0.0, 0.5 * grip.grip_max, 2.0 * grip.grip_max, target + 0.01):
            gap = abs(u - target)
            for _ in range(4000):  # 4 s at 1 ms
                du = grip.rate(u, z)
                assert (u - target) * du <= 0.0
                u += 0.001 * du
                assert abs(u - target) <= gap + 1e-12
                gap = abs(u - target)
            assert gap < 1e-3, (z, u, target)


# --------------------------------------------------------------------------- learning


def test_holdout_demonstrations_are_reproduced(model, demos):
    report = holdout_error(model, demos[10:])
    assert report.sources == tuple(d.source for d in demos[10:])
    for name, limit in HOLDOUT_LIMITS.items():
        got = getattr(report, name)
        assert got.shape == (2,)
        assert np.all(got <= limit), (name, got, limit)
    # far better than standing still at the start
    for k, d in enumerate(demos[10:]):
        win = fluid._window(d, model.alpha_full)
        for role in ("giver", "receiver"):
            p = getattr(d, f"p_{role}")[win.start : win.stop]
            still = np.sqrt(np.mean(np.sum((p - p[0]) ** 2, axis=1)))
            assert getattr(report, f"{role}_position_rms_m")[k] < 0.2 * still
    summary = report.summary()
    assert summary["giver_position_rms_m_max"] == report.giver_position_rms_m.max()


def test_the_learned_model_looks_like_the_demonstrations(model, giver, receiver):
    """Fig. 6-7: grip linear in the load share, the giver lowers, the receiver rises."""
    alphas = np.linspace(0.0, 0.94, 12)
    zs = [z_of(np.zeros(3), a) for a in alphas]
    grip_g = np.array([giver.grip.target(z) for z in zs])
    grip_r = np.array([receiver.grip.target(z) for z in zs])
    assert np.corrcoef(alphas, grip_g)[0, 1] > 0.98 and np.corrcoef(alphas, grip_r)[0, 1] < -0.98
    assert giver.grip.target(-1.0) < 1.0 and giver.grip.target(0.3) > 8.0
    drop = giver.arm.attractor(0.0)[2] - giver.arm.attractor(1.0)[2]
    rise = receiver.arm.attractor(-1.0)[2] - receiver.arm.attractor(0.0)[2]
    assert -0.025 < drop < -0.015 and 0.015 < rise < 0.025
    assert model.info["n_demos"] == 10 and set(model.info["components"]) >= {"giver.arm"}
    assert all(1 <= k <= 4 for k in model.info["components"].values())


def test_fit_rejects_what_it_cannot_learn_from(demos):
    with pytest.raises(InputError, match="at least 2"):
        fit_fluid_model(demos[:1])
    with pytest.raises(ConfigError, match="max_components"):
        fit_fluid_model(demos[:2], max_components=0)
    with pytest.raises(InputError, match="ProcessedDemo"):
        fit_fluid_model([demos[0], "demo.mcap"])
    no_pass = [dataclasses.replace(d, alpha_g=np.ones(d.n)) for d in demos[:2]]
    with pytest.raises(InputError, match="passing phase"):
        fit_fluid_model(no_pass)


def test_a_false_start_is_left_out_of_what_is_learned(demos):
    # A bump from below early in the reach: the share falls to 0.3 and comes back.
    d = demos[0]
    win = fluid._window(d, ALPHA_FULL)
    assert win.passing < win.stop  # the demonstration's transfer
    i0 = max(win.start + (win.passing - win.start) // 3, 1)
    i1 = i0 + (win.passing - i0) // 3
    alpha = d.alpha_g.copy()
    alpha[i0:i1] = 0.3
    bumped = fluid._window(dataclasses.replace(d, alpha_g=alpha), ALPHA_FULL)
    assert bumped.passing == win.passing and bumped.stop == win.stop  # the last transfer
    assert bumped.start == i1  # from the return to full load on
    assert np.all(alpha[bumped.start : bumped.passing] >= ALPHA_FULL)


# --------------------------------------------------------------------------- files


def test_model_file_round_trip_gives_identical_predictions(model, tmp_path):
    path = save_fluid_model(model, tmp_path / "fluid.json")
    loaded = load_fluid_model(path)
    assert loaded.to_dict() == model.to_dict()
    a, b = model.giver_ds(), loaded.giver_ds()
    c, d = model.receiver_ds(), loaded.receiver_ds()
    rng = np.random.default_rng(8)
    for _ in range(20):
        p = rng.normal(scale=0.2, size=3)
        q = unit(np.array([1.0, *rng.normal(scale=0.2, size=3)]))
        s, u = rng.uniform(-1, 1), rng.uniform(0, 10)
        assert _same(a.step(p, q, s, u, alpha_dot_g=-1.0), b.step(p, q, s, u, alpha_dot_g=-1.0))
        assert _same(c.step(p, q, s, u, z_dot=0.3), d.step(p, q, s, u, z_dot=0.3))
    data = json.loads(path.read_text())
    assert data["format"] == "handoverkit/fluid-model" and data["version"] == 1
    assert isinstance(data["giver"]["arm"]["means"], list)  # plain arrays, no pickle
    assert "attractor_approach" in data["receiver"] and "attractor_approach" not in data["giver"]
    # a file from before the branches were fitted apart (one GMM per z table) still loads
    for role in ("giver", "receiver"):
        for name in ("attractor_approach", "orientation_approach", "grip_attractor_approach"):
            data[role].pop(name, None)
    old = FluidModel.from_dict(data)
    assert old.receiver.attractor_approach is None
    assert old.receiver_ds().arm.attractor_table.approach is None


def _same(t1, t2) -> bool:
    return all(
        np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y
        for x, y in zip(t1, t2, strict=True)
    )


def test_bad_model_files_give_clear_errors(model, tmp_path):
    with pytest.raises(MissingFileError, match="no fluid-model file"):
        load_fluid_model(tmp_path / "absent.json")
    cases = {
        "not json": ("{not json", "not a JSON"),
        "binary": (b"\xff\xfe\x00garbage", "UTF-8"),
        "other format": (json.dumps({**model.to_dict(), "format": "x"}), "format"),
        "newer": (json.dumps({**model.to_dict(), "version": 99}), "version"),
        "missing key": (json.dumps({k: v for k, v in model.to_dict().items() if k != "giver"}),
                        "missing \\['giver'\\]"),
        "list": ("[1, 2, 3]", "mapping"),
    }  # fmt: skip
    bad_dims = model.to_dict()
    bad_dims["receiver"]["arm"] = bad_dims["receiver"]["attractor"]
    cases["wrong dims"] = (json.dumps(bad_dims), "arm: expected a 6-D mixture")
    nan = model.to_dict()
    nan["giver"]["grip"]["means"][0][0] = float("nan")
    cases["nan"] = (json.dumps(nan), "finite")
    neg = model.to_dict()
    neg["giver"]["v_max_mps"] = -1.0
    cases["negative bound"] = (json.dumps(neg), "v_max_mps")
    for name, (content, match) in cases.items():
        path = tmp_path / f"{name}.json"
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        with pytest.raises(FileFormatError, match=match):
            load_fluid_model(path)
    with pytest.raises(MissingFileError):
        save_fluid_model(model, tmp_path / "no" / "such" / "model.json")
    with pytest.raises(ConfigError):
        save_fluid_model("model", tmp_path / "m.json")


def test_model_validation(model):
    with pytest.raises(ConfigError, match="alpha_zero < alpha_full"):
        FluidModel(model.giver, model.receiver, 0.4, alpha_full=0.8, alpha_zero=0.9)
    with pytest.raises(ConfigError, match="z_max_m"):
        FluidModel(model.giver, model.receiver, 0.0)
    with pytest.raises(ConfigError, match="attractor"):
        RoleModel(
            model.giver.arm, model.giver.arm, model.giver.orientation, model.giver.angular,
            model.giver.grip_attractor, model.giver.grip, 1.0, 1.0, 1.0, 1.0,
        )  # fmt: skip
    with pytest.raises(ConfigError, match="info"):
        FluidModel(model.giver, model.receiver, 0.4, info={"x": object()})
    with pytest.raises(ConfigError, match="attractor_approach: expected a 4-D"):
        dataclasses.replace(model.receiver, attractor_approach=model.receiver.arm)
    with pytest.raises(ConfigError, match=r"giver\.attractor_approach"):
        FluidModel(
            dataclasses.replace(model.giver, attractor_approach=model.receiver.attractor),
            model.receiver, 0.4,
        )  # fmt: skip
    with pytest.raises(ConfigError):
        TabulatedConditional(model.giver.attractor, [1, 2, 3], 1.0, 0.0)


# --------------------------------------------------------------------------- inputs


def test_bad_inputs_raise_input_errors_before_numpy(giver, receiver):
    q = np.array([1.0, 0.0, 0.0, 0.0])
    p = np.array([0.1, 0.0, 0.0])
    nan = float("nan")
    bad_calls = [
        lambda: giver.step([nan, 0, 0], q, 1.0),
        lambda: giver.step([1e200, 0, 0], q, 1.0),
        lambda: giver.step(p, q, nan),
        lambda: giver.step(p, q, float("inf")),
        lambda: giver.step(p, q, 1.0, nan),
        lambda: giver.step(p, q, 1.0, 5.0, alpha_dot_g=nan),
        lambda: giver.step(p, [1.0, 0.1, 0.0, 0.0], 1.0),  # not unit
        lambda: giver.step(p, [nan, 0.0, 0.0, 0.0], 1.0),
        lambda: giver.step(p[:2], q, 1.0),
        lambda: giver.step(p, q[:3], 1.0),
        lambda: giver.step(p, q, "high"),
        lambda: receiver.step(p, q, nan),
        lambda: receiver.step(p, q, 0.1, z_dot=nan),
        lambda: receiver.step(p, q, 0.1, 1e300),
        lambda: giver.arm.velocity(p, nan),
        lambda: giver.angular.angular_velocity([2.0, 0, 0, 0], 0.1),
        lambda: giver.grip.rate(nan, 0.0),
        lambda: giver.grip.target(nan),
        lambda: z_of([nan, 0, 0], 1.0),
        lambda: z_of(p, nan),
        lambda: z_dot_of(p, [0, nan, 0], 1.0),
        lambda: z_of_batch(np.zeros((3, 2)), np.zeros(3)),
    ]
    with np.errstate(over="raise", invalid="raise", divide="raise"):  # no numpy float error
        for k, call in enumerate(bad_calls):
            with pytest.raises(InputError):
                call()
            assert k >= 0
        tick = giver.step(p, q, 1.0, 5.0)
    assert np.all(np.isfinite(tick.v)) and math.isfinite(tick.grip_rate)


def test_far_inputs_stay_finite_and_bounded(giver, receiver, model):
    q = unit(np.array([0.2, 0.9, -0.3, 0.1]))
    for p in ([5.0, -3.0, 2.0], [1e6, 0.0, 0.0]):
        tick = giver.step(p, q, 0.5, 500.0, alpha_dot_g=-50.0)
        assert np.linalg.norm(tick.v) <= model.giver.v_max_mps * (1 + 1e-12)
        assert np.linalg.norm(tick.omega) <= model.giver.w_max_radps * (1 + 1e-12)
        assert abs(tick.grip_rate) <= model.giver.grip_rate_max_Nps
        assert np.dot(tick.v, np.array(p) - giver.arm.attractor(0.5)) < 0.0
        tick = receiver.step(p, q, 50.0, -20.0, z_dot=100.0)
        assert np.linalg.norm(tick.v) <= model.receiver.v_max_mps * (1 + 1e-12)
        assert tick.grip_rate > 0.0


# --------------------------------------------------------------------------- outputs


def test_plot_and_learn_write_their_files(model, demos, tmp_path, monkeypatch):
    png = plot_fluid_model(model, demos[:4], tmp_path / "fluid.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    calls = []

    def fake_fit(ds, *, seed=0, progress=False):
        calls.append((len(ds), seed, progress))
        return model

    monkeypatch.setattr(fluid, "fit_fluid_model", fake_fit)
    out = learn_fluid(demos[:4], tmp_path / "learned.json", seed=3, progress=False)
    assert calls == [(4, 3, False)]
    assert load_fluid_model(out).to_dict() == model.to_dict()
    assert (tmp_path / "learned.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(MissingFileError):
        learn_fluid(demos[:4], tmp_path / "absent" / "m.json", progress=False)
