"""Seed 001's 41-number handover policy and the dmp-policy controller that runs it."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest

from handoverkit import jit
from handoverkit.controllers import ControllerContext, make_controller
from handoverkit.controllers.dmp_policy import DMPPolicyController
from handoverkit.errors import (
    ConfigError,
    FileFormatError,
    InputError,
    MissingFileError,
    OutputError,
)
from handoverkit.hands import get_hand
from handoverkit.learning.policy import (
    DELTA_T_H_S,
    N_PARAMS,
    PARAM_INDEX,
    PARAM_NAMES,
    HandoverPolicy,
    base_policy,
    decode,
    default_policy,
    demonstration_trial,
    encode,
    load_policy,
    policy_bounds,
    policy_from_demonstration,
    repair_s1,
    satisfies_s1,
    save_policy,
    strategy_constraint,
    with_speed,
)
from handoverkit.metrics import FAILURES, compute_metrics
from handoverkit.motion.dmp import rollout_cartesian_dmp
from handoverkit.motion.lwr import lwr_values
from handoverkit.objects import get_object
from handoverkit.party import Observation, Role
from handoverkit.scenario import DualArmConfig

T_R_DEMO, T_G_DEMO = 6.834, 7.639  # s after go, seed 001 Table 1
T_DMP = 7.939  # s: the fitted window, go to the start of the script's retract (t_g + 0.3 s)


@pytest.fixture(scope="module")
def demo() -> HandoverPolicy:
    return default_policy()


def random_xi(policy: HandoverPolicy, seed: int = 0) -> np.ndarray:
    """A sample inside the default box, goal quaternions unit (decode keeps them then)."""
    lo, hi = policy_bounds(policy)
    xi = np.random.default_rng(seed).uniform(lo, hi)
    for arm in ("giver", "receiver"):
        i = PARAM_INDEX[f"{arm}.goal.qw"]
        xi[i : i + 4] /= np.linalg.norm(xi[i : i + 4])
    return xi


# --------------------------------------------------------------------------- the vector


def test_the_vector_has_41_uniquely_named_entries_in_the_documented_order():
    assert N_PARAMS == len(PARAM_NAMES) == 41  # seed 001 sec. 3.2
    assert len(set(PARAM_NAMES)) == 41
    assert PARAM_NAMES[:7] == tuple(
        f"giver.goal.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")
    )
    assert PARAM_NAMES[7:10] == ("giver.k_p.centre1", "giver.k_p.centre2", "giver.k_p.centre3")
    assert PARAM_NAMES[13] == "giver.k_o.centre1" and PARAM_NAMES[18] == "giver.k_o.offset3"
    assert PARAM_NAMES[19] == "receiver.goal.x" and PARAM_NAMES[37] == "receiver.k_o.offset3"
    assert PARAM_NAMES[38:] == ("t_r_s", "t_g_s", "s_f")
    assert [PARAM_INDEX[n] for n in PARAM_NAMES] == list(range(41))


def test_each_named_entry_lands_in_the_policy_field_it_names(demo):
    p = decode(random_xi(demo, 1), demo)
    xi = encode(p)
    for k, arm in enumerate((p.giver, p.receiver)):
        name = ("giver", "receiver")[k]
        np.testing.assert_array_equal(
            xi[PARAM_INDEX[f"{name}.goal.x"] :][:3], arm.dmp.position.goal
        )
        np.testing.assert_array_equal(
            xi[PARAM_INDEX[f"{name}.goal.qw"] :][:4], arm.dmp.orientation.goal
        )
        for prof in ("k_p", "k_o"):
            model = getattr(arm.stiffness, prof)
            for i in range(3):
                assert xi[PARAM_INDEX[f"{name}.{prof}.centre{i + 1}"]] == model.centres[i]
                assert xi[PARAM_INDEX[f"{name}.{prof}.offset{i + 1}"]] == model.offsets[i]
    assert (xi[38], xi[39], xi[40]) == (p.t_r_s, p.t_g_s, p.s_f)


def test_encode_decode_round_trip_keeps_the_demonstrations_shape(demo):
    xi0 = encode(demo)
    assert xi0.shape == (41,)
    np.testing.assert_array_equal(encode(decode(xi0, demo)), xi0)
    for seed in range(5):
        xi = random_xi(demo, seed)
        p = decode(xi, demo)
        np.testing.assert_allclose(encode(p), xi, rtol=0, atol=1e-12)
        # Only the goals, stiffness and timing change: the shape weights, starts and
        # tau are the template's (seed 001: "to keep the shape of the trajectory").
        for new, old in ((p.giver, demo.giver), (p.receiver, demo.receiver)):
            np.testing.assert_array_equal(new.dmp.position.weights, old.dmp.position.weights)
            np.testing.assert_array_equal(new.dmp.orientation.weights, old.dmp.orientation.weights)
            np.testing.assert_array_equal(new.dmp.position.p_start, old.dmp.position.p_start)
            assert new.dmp.tau_s == old.dmp.tau_s
            assert new.stiffness.k_p.widths == old.stiffness.k_p.widths


def test_decode_normalises_goal_quaternions_and_keeps_their_hemisphere(demo):
    xi = encode(demo)
    i = PARAM_INDEX["receiver.goal.qw"]
    q = xi[i : i + 4] + np.array([0.05, -0.08, 0.03, 0.09])
    xi[i : i + 4] = 1.7 * q
    goal = decode(xi, demo).receiver.dmp.orientation.goal
    np.testing.assert_allclose(goal, q / np.linalg.norm(q), atol=1e-15)
    assert np.linalg.norm(goal) == pytest.approx(1.0, abs=1e-15)
    xi[i : i + 4] = -q  # the same orientation: decoded on the template goal's side
    np.testing.assert_allclose(decode(xi, demo).receiver.dmp.orientation.goal, goal, atol=1e-15)
    xi[i : i + 4] = 0.0
    with pytest.raises(InputError, match="norm"):
        decode(xi, demo)
    with pytest.raises(InputError, match=r"\(41,\)"):
        decode(np.zeros(40), demo)
    bad = encode(demo)
    bad[PARAM_INDEX["s_f"]] = np.nan
    with pytest.raises(InputError, match="s_f"):
        decode(bad, demo)
    bad[PARAM_INDEX["s_f"]] = 0.0
    with pytest.raises(ConfigError, match="s_f"):
        decode(bad, demo)


def test_default_bounds_contain_the_demonstration_and_say_what_they_allow(demo):
    lo, hi = policy_bounds(demo)
    xi = encode(demo)
    assert lo.shape == hi.shape == (41,)
    assert np.all(lo < hi) and np.all(lo <= xi) and np.all(xi <= hi)
    for arm in ("giver", "receiver"):
        i = PARAM_INDEX[f"{arm}.goal.x"]
        np.testing.assert_allclose(hi[i : i + 3] - xi[i : i + 3], 0.05)  # +-5 cm
        np.testing.assert_allclose(xi[i + 3 : i + 7] - lo[i + 3 : i + 7], 0.1)  # +-0.1
        for n in (1, 2, 3):
            c = PARAM_INDEX[f"{arm}.k_p.centre{n}"]
            assert (lo[c], hi[c]) == (0.0, 1.0)  # the profile's domain, t / tau
            assert (lo[c + 3], hi[c + 3]) == (100.0, 2000.0)  # K_p offsets, N/m
            assert (lo[c + 6], hi[c + 6]) == (0.0, 1.0)
            assert (lo[c + 9], hi[c + 9]) == (10.0, 200.0)  # K_o offsets, N m/rad
    for name in ("t_r_s", "t_g_s"):  # within the execution at s_f = 1
        assert (lo[PARAM_INDEX[name]], hi[PARAM_INDEX[name]]) == pytest.approx((0, T_DMP))
    assert (lo[PARAM_INDEX["s_f"]], hi[PARAM_INDEX["s_f"]]) == (1.0, 3.0)
    # Every point of the box decodes to a valid policy.
    decode(lo, demo)
    decode(hi, demo)


def test_s1_repair_releases_at_least_delta_t_h_after_the_grasp(demo):
    assert DELTA_T_H_S == 0.5  # Table 1
    assert satisfies_s1(demo)  # 7.639 >= 6.834 + 0.5
    bounds = policy_bounds(demo)
    rng = np.random.default_rng(3)
    i_r, i_g = PARAM_INDEX["t_r_s"], PARAM_INDEX["t_g_s"]
    broke = 0
    for _ in range(200):
        xi = rng.uniform(*bounds)
        fixed = repair_s1(xi, bounds=bounds)
        assert satisfies_s1(fixed)
        assert fixed[i_g] >= fixed[i_r] + 0.5 - 1e-12
        assert np.all(fixed >= bounds[0]) and np.all(fixed <= bounds[1])
        others = np.ones(41, bool)
        others[[i_r, i_g]] = False
        np.testing.assert_array_equal(fixed[others], xi[others])
        if not satisfies_s1(xi):
            broke += 1
            assert fixed[i_g] > xi[i_g] or fixed[i_r] < xi[i_r]
        else:
            np.testing.assert_array_equal(fixed, xi)
    assert broke > 50  # the check above was exercised
    xi = encode(demo)
    xi[i_r], xi[i_g] = 3.0, 2.0
    fixed = repair_s1(xi)  # the release is delayed, the grasp kept
    assert (fixed[i_r], fixed[i_g]) == (3.0, 3.5)
    xi[i_r], xi[i_g] = 9.5, 2.0  # no room below the bound: the grasp moves earlier
    fixed = repair_s1(xi, bounds=bounds)
    assert (fixed[i_r], fixed[i_g]) == pytest.approx((bounds[1][i_g] - 0.5, bounds[1][i_g]))
    assert not satisfies_s1(strategy_constraint("S2")(xi))  # S2: no timing constraint
    assert satisfies_s1(strategy_constraint("S1", bounds=bounds)(xi))
    with pytest.raises(ConfigError, match="S1"):
        strategy_constraint("S3")


def test_with_speed_is_the_accelerated_demonstration(demo):
    fast = with_speed(demo, 2.0)
    assert fast.s_f == 2.0
    assert (fast.t_r_s, fast.t_g_s) == pytest.approx((T_R_DEMO / 2, T_G_DEMO / 2))
    kept = with_speed(demo, 2.0, scale_times=False)
    assert (kept.t_r_s, kept.t_g_s) == (demo.t_r_s, demo.t_g_s)
    with pytest.raises(ConfigError, match="s_f"):
        with_speed(demo, 0.0)


def test_base_grasps_at_the_same_path_point_and_keeps_the_hands_closing_time(demo):
    base = base_policy(demo, 3.0)
    assert base.s_f == 3.0 and base.giver == demo.giver and base.receiver == demo.receiver
    assert base.t_r_s == pytest.approx(T_R_DEMO / 3.0)
    assert base.t_g_s - base.t_r_s == pytest.approx(T_G_DEMO - T_R_DEMO)  # 0.805 s, unscaled
    with pytest.raises(ConfigError, match="s_f"):
        base_policy(demo, -1.0)


# --------------------------------------------------------------------------- files


def test_json_round_trip_is_exact_and_plain(demo, tmp_path):
    p = decode(random_xi(demo, 7), demo)
    text = json.dumps(p.to_dict(), allow_nan=False)  # plain lists and floats
    assert HandoverPolicy.from_dict(json.loads(text)).to_dict() == p.to_dict()
    path = save_policy(p, tmp_path / "policy.json")
    back = load_policy(path)
    np.testing.assert_array_equal(encode(back), encode(p))
    np.testing.assert_array_equal(back.giver.dmp.position.weights, p.giver.dmp.position.weights)
    assert back.to_dict() == p.to_dict()
    data = p.to_dict()
    data["extra"] = 1
    with pytest.raises(ConfigError, match="unknown"):
        HandoverPolicy.from_dict(data)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(FileFormatError, match=r"bad\.json"):
        load_policy(tmp_path / "bad.json")
    (tmp_path / "wrong.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(FileFormatError, match="not a valid handover policy"):
        load_policy(tmp_path / "wrong.json")
    with pytest.raises(MissingFileError):
        load_policy(tmp_path / "absent.json")


def test_saving_is_atomic_no_partial_file_when_writing_fails(demo, tmp_path, monkeypatch):
    path = tmp_path / "policy.json"
    path.write_text("old content")

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(os, "fsync", fail)  # fails after part of the text is written
        with pytest.raises(OutputError, match="No space left"):
            save_policy(demo, path)
        with pytest.raises(OutputError):
            save_policy(demo, tmp_path / "new.json")
    assert path.read_text() == "old content"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["policy.json"]  # no temp, no new.json
    with pytest.raises(MissingFileError, match="does not exist"):
        save_policy(demo, tmp_path / "absent" / "policy.json")
    save_policy(demo, path)
    assert load_policy(path).to_dict() == demo.to_dict()
    assert sorted(f.name for f in tmp_path.iterdir()) == ["policy.json"]


# --------------------------------------------------------------------------- the controller


def context(role: Role) -> ControllerContext:
    arm = DualArmConfig().right if role is Role.GIVER else DualArmConfig().left
    return ControllerContext(
        role=role,
        object=get_object("hammer"),
        hand=get_hand(arm.hand),
        dt_s=0.001,
        start_pos=np.asarray(arm.start_pos, dtype=float),
        start_quat=np.asarray(arm.start_quat, dtype=float),
        retract_pos=np.asarray(arm.retract_pos, dtype=float),
        t_go_s=0.8,
    )


def obs_at(ctx: ControllerContext, t_s: float, cues: tuple[str, ...] = ()) -> Observation:
    return Observation(
        t_s=t_s,
        p_world_ee=ctx.start_pos.copy(),
        q_world_ee=ctx.start_quat.copy(),
        twist_world_ee=np.zeros(6),
        cues=cues,
    )


@pytest.mark.parametrize("role", [Role.GIVER, Role.RECEIVER])
def test_the_controller_follows_its_arms_dmp_stiffness_and_hand_schedule(demo, role):
    """The commands are the DMP's rollout at s_f, K from the LWR at t / tau, hands on time."""
    policy = dataclasses.replace(demo, s_f=1.5, t_r_s=2.0, t_g_s=3.0)
    ctx = context(role)
    ctrl = make_controller("dmp-policy", ctx, {})
    assert isinstance(ctrl, DMPPolicyController) and ctrl.role is role
    ctrl = DMPPolicyController(ctx, policy)
    ctrl.reset(obs_at(ctx, 0.0))
    giver = role is Role.GIVER
    before = ctrl.step(obs_at(ctx, 0.5))
    np.testing.assert_array_equal(before.p_world_target, ctx.start_pos)
    assert before.grip_force_N == (20.0 if giver else 0.0) and before.phase == "wait"
    arm = policy.arm(role)
    dt, n = 0.001, 7000
    start = np.concatenate([ctx.start_pos, ctx.start_quat])
    _, ref = rollout_cartesian_dmp(arm.dmp, dt, n * dt, pose_start=start, speed=1.5)
    tau = arm.dmp.tau_s / 1.5
    cmds = [ctrl.step(obs_at(ctx, 0.8 + k * dt, ("go",) if k == 0 else ())) for k in range(n)]
    poses = np.array([np.concatenate([c.p_world_target, c.q_world_target]) for c in cmds])
    np.testing.assert_allclose(poses, ref[:n], atol=1e-12)
    v = np.array([c.twist_target[:3] for c in cmds])
    np.testing.assert_allclose(v[1:-1], (ref[2:n] - ref[: n - 2])[:, :3] / (2 * dt), atol=2e-3)
    x = np.minimum(np.arange(n) * dt / tau, 1.0)
    k_p = np.array([c.stiffness[0] for c in cmds])
    np.testing.assert_allclose(k_p, lwr_values(arm.stiffness.k_p, x), rtol=1e-12)
    assert all(c.damping is None for c in cmds)  # critical damping from K(t) (eq. 2-4)
    np.testing.assert_array_equal(cmds[100].stiffness[3:], cmds[100].stiffness[5])
    grip = np.array([c.grip_force_N for c in cmds])
    t_hand = 3.0 if giver else 2.0
    acted = np.arange(n) * dt >= t_hand - 1e-9
    np.testing.assert_array_equal(grip, np.where(acted != giver, 20.0, 0.0))
    phases = [c.phase for c in cmds]
    changes = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert changes == ["move", "release" if giver else "grasp"]


@pytest.mark.skipif(not jit.ENABLED, reason=jit.REASON)
@pytest.mark.parametrize("role", [Role.GIVER, Role.RECEIVER])
def test_the_controller_commands_the_same_with_and_without_kernels(demo, role):
    """Kernels on and off: the same commands, tick by tick, over waiting, "go", moving and
    the hand's action, with jittered and skipped ticks; and a command kept from an earlier
    tick is never changed by a later one (each tick's arrays are new)."""
    policy = dataclasses.replace(demo, s_f=3.0, t_r_s=0.15, t_g_s=0.25)
    ctx = context(role)
    fast = DMPPolicyController(ctx, policy, compiled=True)
    ref = DMPPolicyController(ctx, policy, compiled=False)
    rng = np.random.default_rng(7)
    start = obs_at(ctx, 0.0)
    start = dataclasses.replace(start, p_world_ee=start.p_world_ee + rng.normal(0.0, 0.01, 3))
    fast.reset(start)
    ref.reset(start)
    t, kept = 0.0, []
    for k in range(700):
        t += 0.001 * float(rng.choice([1, 1, 1, 1, 2])) + float(rng.normal(0.0, 2e-5))
        obs = obs_at(ctx, t, ("go",) if k == 60 else ())
        a, b = fast.step(obs), ref.step(obs)
        for name in ("p_world_target", "q_world_target", "twist_target", "stiffness"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(a.wrench_ff, b.wrench_ff)
        assert a.damping is None and b.damping is None
        assert (a.grip_force_N, a.phase) == (b.grip_force_N, b.phase)
        assert a.signals.keys() == b.signals.keys()
        for key in a.signals:
            assert a.signals[key] == pytest.approx(b.signals[key], rel=1e-12)
        assert fast.phase == ref.phase
        kept.append((a, {n: getattr(a, n).copy() for n in ("p_world_target", "twist_target")}))
    hand_phase = "release" if role is Role.GIVER else "grasp"
    assert {c.phase for c, _ in kept} == {"wait", "move", hand_phase}
    for cmd, values in kept:
        for name, value in values.items():
            np.testing.assert_array_equal(getattr(cmd, name), value)
    assert len({id(c.stiffness) for c, _ in kept}) == len(kept)


def test_a_policy_file_in_controller_params_is_loaded_or_refused(demo, tmp_path):
    ctx = context(Role.RECEIVER)
    path = save_policy(dataclasses.replace(demo, t_r_s=1.25), tmp_path / "p.json")
    ctrl = make_controller("dmp-policy", ctx, {"policy": str(path)})
    assert isinstance(ctrl, DMPPolicyController) and ctrl.policy.t_r_s == 1.25
    with pytest.raises(ConfigError, match=r"controller_params\.policy.*absent"):
        make_controller("dmp-policy", ctx, {"policy": str(tmp_path / "absent.json")})
    (tmp_path / "bad.json").write_text("[]")
    with pytest.raises(ConfigError, match=r"controller_params\.policy"):
        make_controller("dmp-policy", ctx, {"policy": str(tmp_path / "bad.json")})
    with pytest.raises(ConfigError, match="valid keys"):
        make_controller("dmp-policy", ctx, {"polcy": str(path)})


# --------------------------------------------------------------------------- simulated trials


@pytest.mark.slow
def test_the_demonstration_policy_is_fitted_from_the_whole_recorded_script(demo):
    trial = demonstration_trial(seed=0, object="hammer")
    assert trial.meta["end_reason"] == "complete"
    p = policy_from_demonstration(trial)
    assert (p.t_r_s, p.t_g_s, p.s_f) == (T_R_DEMO, T_G_DEMO, 1.0)  # Table 1
    x = np.linspace(0.0, 1.0, 11)
    err: dict[str, np.ndarray] = {}
    for arm, role in ((p.giver, "giver"), (p.receiver, "receiver")):
        assert arm.dmp.position.n_basis == 10  # seed 001 sec. 3.2
        assert arm.dmp.tau_s == pytest.approx(T_DMP)
        np.testing.assert_allclose(lwr_values(arm.stiffness.k_p, x), 1000.0, atol=1e-9)
        np.testing.assert_allclose(lwr_values(arm.stiffness.k_o, x), 100.0, atol=1e-9)
        # The DMP reproduces the recorded TCP path: starts and ends on it, near it between.
        s = trial.series(f"/{role}/ee/pose")
        t_go = trial.meta["t_go_s"]
        w = (s.t >= t_go - 1e-9) & (s.t <= t_go + T_DMP + 1e-9)
        rec = np.asarray(s.values)[w]
        _, out = rollout_cartesian_dmp(arm.dmp, 0.001, T_DMP)
        m = min(len(out), len(rec))
        np.testing.assert_allclose(out[0], rec[0], atol=1e-12)
        np.testing.assert_allclose(arm.dmp.goal, rec[-1], atol=1e-12)
        err[role] = out[:m, :3] - rec[:m, :3]
        assert np.median(np.linalg.norm(err[role], axis=1)) < 0.002
        assert np.max(np.linalg.norm(err[role], axis=1)) < 0.02
    # While both hands hold the hammer (t_r to t_g) they keep the demonstration's
    # distance to within 3 mm: the replay squeezes it no harder than the demonstration.
    both = slice(int(T_R_DEMO * 1000), int(T_G_DEMO * 1000))
    rel = err["giver"][both] - err["receiver"][both]
    assert np.max(np.linalg.norm(rel, axis=1)) < 0.003
    # The packaged default is this fit (regenerate it if the simulation changes).
    np.testing.assert_allclose(encode(demo), encode(p), atol=1e-6)
    with pytest.raises(InputError, match="demonstration_trial"):
        policy_from_demonstration(trial, t_end_s=20.0)


def _run(policy: HandoverPolicy, tmp_path, name: str, **config):
    from handoverkit.runner import build_world
    from handoverkit.scenario import ScenarioConfig

    path = save_policy(policy, tmp_path / f"{name}.json")
    cfg = ScenarioConfig(
        scenario="r2r",
        controller="dmp-policy",
        object="hammer",
        controller_params={"policy": str(path)},
        **config,
    )
    trial = build_world(cfg).run().trial
    return trial, compute_metrics(trial)


@pytest.mark.slow
def test_the_packaged_policy_hands_the_hammer_over_and_faster_when_sped_up(demo, tmp_path):
    from handoverkit.runner import RunOptions, run

    res = run(
        RunOptions(
            scenario="r2r",
            overrides={"controller": "dmp-policy", "object": "hammer"},
            progress=False,
        )
    )
    m, t_go = res.metrics, res.trial.meta["t_go_s"]
    assert m["success"], m["failure"]
    # The receiver's fingers touch within the hand's closing time of t_r; the giver
    # lets go when it opens at t_g.
    assert t_go + T_R_DEMO <= m["receiver_grasp_time_s"] <= t_go + T_R_DEMO + 0.4
    assert m["giver_release_time_s"] == pytest.approx(t_go + T_G_DEMO, abs=0.15)
    assert m["internal_force_max_N"] < 5.0  # no tug of war (the demonstration: 3.2 N)
    phases = list(res.trial.series("/receiver/phase").values)
    assert phases == ["wait", "move", "grasp"]
    assert list(res.trial.series("/giver/phase").values) == ["wait", "move", "release"]
    # The DMP (its goal: the handover pose) ends after the release; the arm then holds it.
    assert demo.giver.dmp.tau_s > demo.t_g_s

    fast = with_speed(demo, 1.3)  # the accelerated demonstration, hands at the same path points
    _, mf = _run(fast, tmp_path, "fast")
    assert mf["success"], mf["failure"]
    assert mf["total_time_s"] < m["total_time_s"] - 1.0
    assert mf["giver_release_time_s"] == pytest.approx(t_go + fast.t_g_s, abs=0.15)


@pytest.mark.slow
def test_a_throw_like_policy_releasing_before_the_grasp_runs_to_an_end(demo, tmp_path):
    """S2 allows t_g < t_r: the trial must run and be scored, whatever its outcome."""
    fast = with_speed(demo, 1.3)
    throw = dataclasses.replace(fast, t_r_s=fast.t_g_s, t_g_s=fast.t_r_s)
    assert not satisfies_s1(throw)
    trial, m = _run(throw, tmp_path, "throw", timeout_s=8.0)
    assert trial.meta["end_reason"] in ("complete", "drop", "timeout")
    assert m["failure"] in FAILURES and m["success"] == (m["failure"] is None)
    t_release = trial.series("/giver/phase").t[-1]
    t_grasp = trial.series("/receiver/phase").t[-1]
    assert t_release < t_grasp  # the giver opened first
    assert np.all(np.isfinite(trial.values("/receiver/ee/pose")))
