"""Cartesian DMPs of seed 001 (eq. 5-11): imitation, convergence, goal changes, time scaling.

The demonstration is a 1.5 s reach: a minimum-jerk path with an 8 cm arc up
(0.44 m in all) and a smooth 90 deg rotation about a tilted axis with a
sideways bump, sampled at 1 kHz. Every run here integrates at 1 kHz unless a
test says otherwise.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.errors import ConfigError, InputError
from handoverkit.motion.dmp import (
    MAX_STEP_FACTOR,
    N_BASIS,
    CartesianDMP,
    CartesianDMPParams,
    DMPGains,
    basis_centres,
    fit_cartesian_dmp,
    fit_position_dmp,
    fit_quaternion_dmp,
    forcing_term,
    phase,
    rollout_cartesian_dmp,
    rollout_position_dmp,
    rollout_quaternion_dmp,
    start_position_dmp,
    start_quaternion_dmp,
    step_position_dmp,
    step_quaternion_dmp,
)
from handoverkit.motion.minimum_jerk import minimum_jerk
from handoverkit.spatial import quat_error, quat_exp, quat_from_axis_angle, quat_mul, quat_normalize

T_DEMO = 1.5  # s
DT = 1e-3  # s
P0 = np.array([0.40, -0.20, 0.30])
P1 = np.array([0.65, 0.15, 0.55])
Q0 = quat_normalize(np.array([0.9, 0.1, -0.3, 0.2]))
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

# Imitation bounds (max over the run) for the demonstration above, N = 10:
# measured 0.70 mm and 0.52 deg for ours, 0.81 mm and 0.98 deg for movement_primitives.
POS_TOL = 1.5e-3  # m
ORI_TOL = math.radians(1.0)  # rad

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
COMPILED = [False, pytest.param(True, marks=needs_numba)]


def demonstration(n: int = 1501, t_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, T_DEMO, n) if t_s is None else t_s
    p, _, _ = minimum_jerk(P0, P1, T_DEMO, t)
    u = t / T_DEMO
    p = p + np.outer(np.sin(np.pi * u) ** 2, [0.0, 0.0, 0.08])
    smooth = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    rotvec = np.outer(smooth * math.radians(90.0), AXIS) + np.outer(
        np.sin(np.pi * u), [0.15, 0.1, 0.0]
    )
    q = quat_mul(quat_exp(0.5 * rotvec), Q0)
    return t, np.hstack([p, q])


@pytest.fixture(scope="module")
def demo() -> tuple[np.ndarray, np.ndarray]:
    return demonstration()


@pytest.fixture(scope="module")
def params(demo: tuple[np.ndarray, np.ndarray]) -> CartesianDMPParams:
    return fit_cartesian_dmp(*demo)


def pose_errors(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and rotation-angle (rad) distances between pose rows."""
    return (
        np.linalg.norm(a[:, :3] - b[:, :3], axis=1),
        np.linalg.norm(quat_error(a[:, 3:], b[:, 3:]), axis=1),
    )


def run(dmp: CartesianDMP, n: int, dt: float = DT) -> np.ndarray:
    return np.array([dmp.pose] + [dmp.step(dt) for _ in range(n)])


# --------------------------------------------------------------------------- basics


def test_phase_basis_and_forcing_term() -> None:
    g = DMPGains()
    assert (g.alpha_z, g.beta_z, g.alpha_s) == (48.0, 12.0, 2.0)
    assert g.beta_z == g.alpha_z / 4.0  # critical damping of eq. 5-6
    assert N_BASIS == 10
    # eq. 7: s(tau) = exp(-alpha_s); the centres are the phase at N evenly spaced times
    assert phase(T_DEMO, T_DEMO, 2.0) == pytest.approx(math.exp(-2.0))
    c = basis_centres(10, 2.0)
    np.testing.assert_allclose(c, phase(np.linspace(0.0, T_DEMO, 10), T_DEMO, 2.0))
    # eq. 8 is a normalised average: equal weights give that weight at every phase
    s = np.linspace(0.0, 1.0, 7)
    np.testing.assert_allclose(forcing_term(np.full((3, 10), 2.5), s, 2.0), 2.5)
    w = np.arange(30.0).reshape(3, 10)
    f = forcing_term(w, s, 2.0)
    assert f.shape == (7, 3)
    assert np.all(f >= w.min(axis=1)) and np.all(f <= w.max(axis=1))


# --------------------------------------------------------------------------- imitation


def test_reproduces_the_demonstration(demo: tuple, params: CartesianDMPParams) -> None:
    _, x = demo
    _, y = rollout_cartesian_dmp(params, DT, T_DEMO)
    assert y.shape == x.shape
    e_p, e_o = pose_errors(y, x)
    assert e_p.max() < POS_TOL, e_p.max()
    assert e_o.max() < ORI_TOL, math.degrees(e_o.max())
    # and the shape matters: the straight-line/slerp attractor alone (no forcing) misses by cm
    flat = CartesianDMPParams(
        replace(params.position, weights=np.zeros((3, 10))),
        replace(params.orientation, weights=np.zeros((3, 10))),
    )
    e_flat, _ = pose_errors(rollout_cartesian_dmp(flat, DT, T_DEMO)[1], x)
    assert e_flat.max() > 20 * e_p.max()


def test_fit_works_on_an_uneven_time_grid() -> None:
    rng = np.random.default_rng(0)
    t = np.sort(np.concatenate([[0.0, T_DEMO], rng.uniform(0.0, T_DEMO, 700)]))
    t_u, x_u = demonstration(t_s=t)
    fitted = fit_cartesian_dmp(t_u, x_u)
    t_run, y = rollout_cartesian_dmp(fitted, DT, T_DEMO)
    e_p, e_o = pose_errors(y, demonstration(t_s=t_run)[1])
    assert e_p.max() < POS_TOL and e_o.max() < ORI_TOL


def test_sign_flips_in_the_demonstration_do_not_matter(demo: tuple) -> None:
    t, x = demo
    flipped = x.copy()
    flipped[1::3, 3:] *= -1.0  # q and -q are the same orientation
    a = fit_quaternion_dmp(t, x[:, 3:])
    b = fit_quaternion_dmp(t, flipped[:, 3:])
    np.testing.assert_allclose(b.weights, a.weights, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.goal, a.goal)


def test_amplitude_scaling_scales_the_path_exactly(params: CartesianDMPParams) -> None:
    """With A = diag(g - p_0) eq. 5-6 are linear in p - p_0: a goal twice as far, per axis,
    gives the path of the demonstration stretched twice, sample by sample."""
    pos = params.position
    stretch = np.array([2.0, -1.0, 0.5])
    g_new = pos.p_start + stretch * (pos.goal - pos.p_start)
    _, p = rollout_position_dmp(pos, DT, T_DEMO)
    _, p_new = rollout_position_dmp(pos, DT, T_DEMO, goal=g_new)
    np.testing.assert_allclose(p_new - pos.p_start, stretch * (p - pos.p_start), atol=1e-12)


def test_movement_primitives_comparison(demo: tuple, params: CartesianDMPParams) -> None:
    """Same demonstration, 10 weights per dimension in both; each is scored against the
    demonstration (the formulations differ: gains 25/6.25, phase to 0.01, no amplitude
    scaling in movement_primitives). Measured: ours 0.70 mm / 0.52 deg, theirs 0.81 mm /
    0.98 deg (max over the run)."""
    mp_dmp = pytest.importorskip("movement_primitives.dmp")
    t, x = demo
    ref = mp_dmp.CartesianDMP(execution_time=T_DEMO, dt=DT, n_weights_per_dim=10)
    ref.imitate(t, x)
    _, y_ref = ref.open_loop()
    _, y_ours = rollout_cartesian_dmp(params, DT, T_DEMO)
    ep_ref, eo_ref = pose_errors(y_ref, x)
    ep_ours, eo_ours = pose_errors(y_ours, x)
    assert ep_ref.max() < 2 * POS_TOL and eo_ref.max() < 2 * ORI_TOL  # theirs imitates too
    assert ep_ours.max() <= 1.1 * ep_ref.max()
    assert eo_ours.max() <= 1.1 * eo_ref.max()
    # both settle on the goal
    _, y_ref_long = ref.open_loop(run_t=4 * T_DEMO)
    _, y_ours_long = rollout_cartesian_dmp(params, DT, 4 * T_DEMO)
    for y in (y_ref_long, y_ours_long):
        e_p, e_o = pose_errors(y[-1:], x[-1:])
        assert e_p[0] < 1e-3 and e_o[0] < 1e-3


# --------------------------------------------------------------------------- convergence


def test_converges_from_the_start_and_from_perturbed_starts(params: CartesianDMPParams) -> None:
    rng = np.random.default_rng(1)
    goal = params.goal
    starts = [(params.pose_start, None)]
    for _ in range(4):
        p = params.position.p_start + rng.uniform(-0.1, 0.1, 3)
        q = quat_mul(quat_from_axis_angle(rng.uniform(-0.5, 0.5, 3)), params.orientation.q_start)
        twist = rng.uniform(-0.5, 0.5, 6)
        starts.append((np.concatenate([p, q]), twist))
    dmp = CartesianDMP(params)
    for pose0, twist in starts:
        dmp.reset(pose0, twist)
        np.testing.assert_allclose(dmp.pose, pose0)
        y = run(dmp, int(6 * T_DEMO / DT))  # the phase is exp(-12) = 6e-6 at the end
        e_p, e_o = pose_errors(y, np.tile(goal, (len(y), 1)))
        assert e_p[-1] < 2e-5 and e_o[-1] < 2e-5, (e_p[-1], e_o[-1])
        np.testing.assert_allclose(dmp.twist, 0.0, atol=1e-3)
        # and it does not wander off on the way (bounded overshoot)
        assert e_p.max() < e_p[0] + 0.3


def test_quaternion_stays_unit_every_step(params: CartesianDMPParams) -> None:
    rng = np.random.default_rng(2)
    for speed, dt in ((1.0, DT), (4.0, DT), (3.0, 0.02)):
        dmp = CartesianDMP(params, speed=speed)
        q = quat_mul(quat_from_axis_angle(rng.uniform(-2.0, 2.0, 3)), params.orientation.q_start)
        dmp.reset(np.concatenate([params.position.p_start, q]), rng.uniform(-3, 3, 6))
        y = run(dmp, 1500, dt)
        assert np.all(np.isfinite(y))
        assert np.max(np.abs(np.linalg.norm(y[:, 3:], axis=1) - 1.0)) < 1e-9
    state = start_quaternion_dmp(params.orientation, speed=2.0)
    for _ in range(300):
        state = step_quaternion_dmp(params.orientation, state, DT)
        assert abs(np.linalg.norm(state.q) - 1.0) < 1e-9


def test_goal_changed_mid_run_is_reached_without_a_jump(params: CartesianDMPParams) -> None:
    dmp = CartesianDMP(params)
    n_half = int(0.5 * T_DEMO / DT)
    before = run(dmp, n_half)
    new_goal = params.goal.copy()
    new_goal[:3] += [0.10, -0.05, 0.08]
    new_goal[3:] = quat_mul(quat_from_axis_angle([0.0, 0.0, math.radians(30.0)]), new_goal[3:])
    dmp.set_goal(np.r_[new_goal[:3], -new_goal[3:]])  # given as -q: the same orientation
    np.testing.assert_allclose(dmp.goal, new_goal, atol=1e-15)
    after = run(dmp, int(6 * T_DEMO / DT))
    # continuity: the pose moves no more across the switch than a step before it
    d_p, d_o = pose_errors(before[1:], before[:-1])
    jump_p, jump_o = pose_errors(after[:2], np.vstack([before[-1], after[0]]))
    assert np.allclose(after[0], before[-1])
    assert jump_p.max() < 1.05 * d_p[-5:].max() and jump_o.max() < 1.05 * d_o[-5:].max()
    e_p, e_o = pose_errors(after[-1:], new_goal[None])
    assert e_p[0] < 1e-4 and e_o[0] < 1e-4
    # the new goal took the long-way-free path: never more than 90 + 30 deg + margin from it
    _, e_go = pose_errors(after, np.tile(new_goal, (len(after), 1)))
    assert e_go.max() < math.radians(130.0)


# --------------------------------------------------------------------------- time


def test_speed_factor_traces_the_same_path_in_less_time(
    demo: tuple, params: CartesianDMPParams
) -> None:
    _, x = demo
    _, slow = rollout_cartesian_dmp(params, DT, T_DEMO)
    # same dt / tau: the same numbers, sample k of the fast run is sample k of the slow one
    t_fast, fast = rollout_cartesian_dmp(params, DT / 2, T_DEMO / 2, speed=2.0)
    assert t_fast[-1] == pytest.approx(T_DEMO / 2)
    np.testing.assert_allclose(fast, slow, atol=1e-12)
    # same dt: sample k of the fast run is sample 2k of the slow one (to integration error)
    _, fast_1k = rollout_cartesian_dmp(params, DT, T_DEMO / 2, speed=2.0)
    e_p, e_o = pose_errors(fast_1k, slow[::2])
    assert e_p.max() < 1e-3 and e_o.max() < math.radians(0.2)
    e_p, e_o = pose_errors(fast_1k, x[::2])  # the demonstration, twice as fast
    assert e_p.max() < POS_TOL + 1e-3 and e_o.max() < ORI_TOL + math.radians(0.2)
    assert CartesianDMP(params, speed=2.0).tau_s == pytest.approx(T_DEMO / 2)


def test_any_dt_is_stable_and_close(params: CartesianDMPParams) -> None:
    _, fine = rollout_cartesian_dmp(params, DT, T_DEMO)
    for dt in (0.005, 0.05, 0.5):
        _, coarse = rollout_cartesian_dmp(params, dt, T_DEMO)
        k = round(dt / DT)
        e_p, e_o = pose_errors(coarse, fine[::k])
        assert e_p.max() < 5e-3 and e_o.max() < math.radians(1.0), (dt, e_p.max())


# --------------------------------------------------------------------------- reference


@pytest.mark.parametrize("compiled", COMPILED)
def test_stepper_matches_the_reference_functions(
    params: CartesianDMPParams, compiled: bool
) -> None:
    """CartesianDMP's float arithmetic (both paths) is step_position_dmp + step_quaternion_dmp."""
    rng = np.random.default_rng(3)
    dmp = CartesianDMP(params, speed=1.3, compiled=compiled)
    assert dmp.compiled is compiled
    q = quat_mul(quat_from_axis_angle(rng.uniform(-1, 1, 3)), params.orientation.q_start)
    dmp.reset(np.concatenate([params.position.p_start + 0.05, q]), rng.uniform(-1, 1, 6))
    ps, qs = dmp.position_state(), dmp.orientation_state()
    for i in range(400):
        dt = float(rng.choice([DT, 0.004, 0.03]))
        if i == 150:
            g = params.goal + np.r_[0.05, 0.0, -0.02, 0, 0, 0, 0]
            g[3:] = quat_normalize(g[3:] + np.array([0.0, 0.1, 0.0, 0.05]))
            dmp.set_goal(g)
            ps = replace(ps, goal=dmp.goal[:3])
            qs = replace(qs, goal=dmp.goal[3:])
        pose = dmp.step(dt)
        ps = step_position_dmp(params.position, ps, dt)
        qs = step_quaternion_dmp(params.orientation, qs, dt)
        np.testing.assert_allclose(pose[:3], ps.p, atol=1e-12)
        np.testing.assert_allclose(pose[3:], qs.q, atol=1e-12)
        np.testing.assert_allclose(dmp.twist, np.r_[ps.velocity, qs.angular_velocity], atol=1e-9)
        assert dmp.phase == pytest.approx(ps.s, rel=1e-12)
    _, p_ref = rollout_position_dmp(params.position, DT, 0.3)
    _, q_ref = rollout_quaternion_dmp(params.orientation, DT, 0.3)
    _, y = rollout_cartesian_dmp(params, DT, 0.3)
    np.testing.assert_allclose(y, np.hstack([p_ref, q_ref]), atol=1e-12)


def _pair(params: CartesianDMPParams, speed: float = 1.0) -> tuple[CartesianDMP, CartesianDMP]:
    """The same run on the kernel and on the float reference."""
    fast = CartesianDMP(params, speed=speed, compiled=True)
    ref = CartesianDMP(params, speed=speed, compiled=False)
    assert fast.compiled and not ref.compiled
    return fast, ref


def _assert_same_state(fast: CartesianDMP, ref: CartesianDMP) -> None:
    np.testing.assert_allclose(fast.pose, ref.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.twist, ref.twist, rtol=0, atol=1e-10)
    assert fast.phase == pytest.approx(ref.phase, rel=1e-12)
    assert fast.time_s == pytest.approx(ref.time_s, rel=1e-12)
    assert type(fast.phase) is float and type(fast.time_s) is float
    for a, b in ((fast.position_state(), ref.position_state()),
                 (fast.orientation_state(), ref.orientation_state())):  # fmt: skip
        for name in ("p", "z", "q", "eta", "goal"):
            if hasattr(a, name):
                np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-11)


@needs_numba
def test_the_kernel_steps_as_the_float_reference(params: CartesianDMPParams) -> None:
    """A whole run with random steps (many of them longer than h_max: inner steps), a
    start away from the demonstration's with a twist, a goal change mid-run and a reset:
    the kernel's pose, twist, phase, time and states are the reference's to round-off."""
    rng = np.random.default_rng(4)
    fast, ref = _pair(params, speed=1.3)
    h_max = MAX_STEP_FACTOR * fast.tau_s / params.position.gains.alpha_z
    steps = (DT, DT, DT, 0.004, 0.03, 0.5)
    assert sum(dt > h_max for dt in steps) >= 2  # inner steps are exercised
    q = quat_mul(quat_from_axis_angle(rng.uniform(-1, 1, 3)), params.orientation.q_start)
    start, twist = np.concatenate([params.position.p_start + 0.05, q]), rng.uniform(-1, 1, 6)
    for run_no in range(2):
        for dmp in (fast, ref):
            if run_no == 0:
                dmp.reset(start, twist)
            else:
                dmp.reset()
        _assert_same_state(fast, ref)
        for i in range(1500):
            if i == 600:
                g = params.goal + np.r_[0.05, 0.0, -0.02, 0, 0, 0, 0]
                g[3:] = -quat_normalize(g[3:] + np.array([0.0, 0.1, 0.0, 0.05]))  # as -q
                fast.set_goal(g)
                ref.set_goal(g)
                np.testing.assert_array_equal(fast.goal, ref.goal)
            dt = float(rng.choice(steps))
            np.testing.assert_allclose(fast.step(dt), ref.step(dt), rtol=0, atol=1e-12)
            if i % 50 == 0:
                _assert_same_state(fast, ref)
        _assert_same_state(fast, ref)
    # the run went somewhere: it settled at the new goal, 5 cm from the demonstration's
    e_p, e_o = pose_errors(fast.pose[None], fast.goal[None])
    assert e_p[0] < 1e-4 and e_o[0] < 1e-4
    assert np.linalg.norm(fast.pose[:3] - params.goal[:3]) > 0.05


@needs_numba
def test_the_kernel_takes_the_antipodal_log_as_the_reference(params: CartesianDMPParams) -> None:
    """Started at -g, with g a quaternion whose products are exact, g * conj(q) is exactly
    (-1, 0, 0, 0): without quat_log's (pi, 0, 0) there the step would be NaN; both paths
    take it, turn about x, and go on alike."""
    fast, ref = _pair(params)
    g_q = np.array([math.copysign(1.0, params.goal[3]), 0.0, 0.0, 0.0])  # the goal's side
    for dmp in (fast, ref):
        dmp.reset(np.r_[params.goal[:3], -g_q])
        dmp.set_goal(np.r_[params.goal[:3], g_q])
    np.testing.assert_array_equal(fast.goal[3:], g_q)  # not flipped: the start is its antipode
    fast.step(DT)
    ref.step(DT)
    _assert_same_state(fast, ref)
    eta = fast.orientation_state().eta
    assert np.all(np.isfinite(eta)) and eta[0] != 0.0 and eta[1] == eta[2] == 0.0
    for _ in range(int(6 * T_DEMO / DT)):
        np.testing.assert_allclose(fast.step(DT), ref.step(DT), rtol=0, atol=1e-12)
    _assert_same_state(fast, ref)
    _, e_o = pose_errors(fast.pose[None], fast.goal[None])
    assert e_o[0] < 1e-3  # it turned the half turn to the goal


@pytest.mark.parametrize("compiled", COMPILED)
def test_step_into_writes_what_step_returns_and_twist_gives(
    params: CartesianDMPParams, compiled: bool
) -> None:
    a = CartesianDMP(params, compiled=compiled)
    b = CartesianDMP(params, compiled=compiled)
    out = np.full(13, np.nan)
    b.pose_twist_into(out)
    np.testing.assert_array_equal(out, np.r_[a.pose, a.twist])
    for dt in (DT, 0.03, 1):  # an int too
        pose = a.step(dt)
        b.step_into(dt, out)
        np.testing.assert_array_equal(out, np.r_[pose, a.twist])
    wide = np.zeros(26)
    b.step_into(DT, wide[::2])  # a strided vector: not the kernel's type, the reference writes it
    a.step(DT)
    np.testing.assert_array_equal(wide[::2], np.r_[a.pose, a.twist])
    out32 = np.zeros(13, dtype=np.float32)  # another dtype: the reference writes it
    b.step_into(DT, out32)
    a.step(DT)
    np.testing.assert_allclose(out32, np.r_[a.pose, a.twist], rtol=1e-6, atol=1e-7)
    assert b.time_s == a.time_s
    # what step returns and pose/twist give are copies, never the stepper's buffers
    pose = a.step(DT)
    pose[:] = 0.0
    a.pose[:] = 0.0
    a.twist[:] = 0.0
    assert np.all(a.pose[3:] != 0.0) and np.any(a.twist != 0.0)
    with pytest.raises(InputError, match=r"shape \(13,\)"):
        b.step_into(DT, np.zeros(7))
    with pytest.raises(InputError, match="dt_s"):
        b.step_into(0.0, out)


def test_to_dict_from_dict_round_trip(params: CartesianDMPParams) -> None:
    data = json.loads(json.dumps(params.to_dict()))  # plain lists and floats only
    back = CartesianDMPParams.from_dict(data)
    np.testing.assert_array_equal(back.position.weights, params.position.weights)
    np.testing.assert_array_equal(back.orientation.weights, params.orientation.weights)
    np.testing.assert_array_equal(back.goal, params.goal)
    np.testing.assert_array_equal(back.pose_start, params.pose_start)
    assert back.tau_s == params.tau_s and back.position.gains == params.position.gains
    np.testing.assert_array_equal(
        rollout_cartesian_dmp(back, DT, 0.2)[1], rollout_cartesian_dmp(params, DT, 0.2)[1]
    )
    bad = dict(data)
    bad["extra"] = 1
    with pytest.raises(ConfigError, match="unknown"):
        CartesianDMPParams.from_dict(bad)
    bad = json.loads(json.dumps(data))
    del bad["position"]["goal"]
    with pytest.raises(ConfigError, match="missing"):
        CartesianDMPParams.from_dict(bad)


# --------------------------------------------------------------------------- bad input


def test_bad_inputs_raise_clear_errors(demo: tuple, params: CartesianDMPParams) -> None:
    t, x = demo
    q_bad = x[:, 3:].copy()
    q_bad[40] *= 1.01
    with pytest.raises(InputError, match=r"q\[40\].*unit"):
        fit_quaternion_dmp(t, q_bad)
    with pytest.raises(InputError, match="at least 10 samples"):
        fit_cartesian_dmp(t[:8], x[:8])
    t_bad = t.copy()
    t_bad[100] = t_bad[99]
    with pytest.raises(InputError, match="strictly increasing"):
        fit_position_dmp(t_bad, x[:, :3])
    p_nan = x[:, :3].copy()
    p_nan[7, 1] = np.nan
    with pytest.raises(InputError, match="row 7"):
        fit_position_dmp(t, p_nan)
    t_nan = t.copy()
    t_nan[3] = np.nan
    with pytest.raises(InputError, match="finite"):
        fit_cartesian_dmp(t_nan, x)
    with pytest.raises(InputError, match=r"shape \(1501, 7\)"):
        fit_cartesian_dmp(t, x[:, :6])
    with pytest.raises(ConfigError, match="n_basis"):
        fit_position_dmp(t, x[:, :3], n_basis=1)
    with pytest.raises(ConfigError, match="regularization"):
        fit_position_dmp(t, x[:, :3], regularization=-1.0)
    with pytest.raises(ConfigError, match="alpha_z"):
        DMPGains(alpha_z=0.0)
    with pytest.raises(ConfigError, match="speed"):
        CartesianDMP(params, speed=0.0)
    dmp = CartesianDMP(params)
    with pytest.raises(InputError, match="dt_s"):
        dmp.step(float("nan"))
    with pytest.raises(InputError, match="dt_s"):
        dmp.step(-0.001)
    dmp.step(np.float32(0.001))  # numpy scalars and ints are numbers too
    dmp.step(1)
    assert dmp.time_s == pytest.approx(1.001)
    with pytest.raises(InputError, match="unit quaternion"):
        dmp.set_goal(np.r_[params.goal[:3], 1.0, 0.1, 0.0, 0.0])
    with pytest.raises(InputError, match=r"shape \(7,\)"):
        dmp.reset(params.goal[:6])


def test_degenerate_amplitude_is_refused_unless_scaling_is_off(demo: tuple) -> None:
    """A path that leaves and comes back along y has g - p_0 = 0 there: eq. 6's A cannot
    represent it; the error says so, and amplitude_scaling=False fits it."""
    t, x = demo
    p = x[:, :3].copy()
    p[:, 1] = P0[1] + 0.1 * np.sin(np.pi * t / T_DEMO) ** 2
    with pytest.raises(InputError, match=r"axis y.*amplitude_scaling=False"):
        fit_position_dmp(t, p)
    dmp = fit_position_dmp(t, p, amplitude_scaling=False)
    _, y = rollout_position_dmp(dmp, DT, T_DEMO)
    assert np.linalg.norm(y - p, axis=1).max() < POS_TOL
    _, y_long = rollout_position_dmp(dmp, DT, 4 * T_DEMO)
    assert np.linalg.norm(y_long[-1] - p[-1]) < 1e-4
    state = start_position_dmp(dmp)
    assert np.all(state.z == 0.0) and state.s == 1.0
