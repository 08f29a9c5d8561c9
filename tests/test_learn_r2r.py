"""Learning seed 001's r2r policy end to end, on a tiny budget: outputs, S1, resume."""

from __future__ import annotations

import json

import pytest

from handoverkit.errors import ConfigError
from handoverkit.learning import handover
from handoverkit.learning.handover import LearnConfig, learn
from handoverkit.learning.policy import load_policy, satisfies_s1


def test_the_defaults_are_table_1s_and_bad_configs_are_refused():
    c = LearnConfig()
    assert (c.max_updates, c.n_rollouts, c.n_reused, c.strategy, c.object) == (
        20,
        12,
        2,
        "S1",
        "hammer",
    )
    for bad in ({"strategy": "S3"}, {"optimiser": "adam"}, {"workers": 0}, {"sigma_fraction": 0}):
        with pytest.raises(ConfigError):
            LearnConfig(**bad)


def test_a_tiny_s1_run_writes_its_policy_and_curve_and_resumes_without_rollouts(
    tmp_path, monkeypatch
):
    config = LearnConfig(strategy="S1", max_updates=2, n_rollouts=3, n_reused=1, workers=1)
    result = learn(config, tmp_path, progress=False)
    assert result.n_updates == 2 and len(result.history) == 2
    for name in ("policy", "policy_mean", "demo_policy", "references", "learning", "plot"):
        assert result.files[name].exists(), name
    assert (tmp_path / "checkpoint.json").exists()
    assert satisfies_s1(load_policy(result.policy_path))
    summary = json.loads((tmp_path / "learning.json").read_text())
    assert summary["n_updates"] == 2
    assert summary["history"][0]["best_new_rollout"]["success"] in (True, False)
    # The best cost is the lowest of every update's roll-outs (reused ones included).
    assert result.cost_best == pytest.approx(min(h["cost_min"] for h in result.history))

    def no_rollouts(job):
        raise AssertionError("a resumed, finished run must not roll out again")

    monkeypatch.setattr(handover, "rollout", no_rollouts)
    again = learn(config, tmp_path, progress=False)
    assert again.cost_best == result.cost_best and again.n_updates == 2


def test_the_search_runs_the_hand_times_in_demonstration_time():
    import numpy as np

    from handoverkit.learning.policy import N_PARAMS, PARAM_INDEX

    rng = np.random.default_rng(1)
    xi = rng.uniform(0.5, 2.0, N_PARAMS)
    np.testing.assert_allclose(handover._to_policy(handover._to_search(xi)), xi, rtol=1e-12)
    i_r, i_g, i_s = PARAM_INDEX["t_r_s"], PARAM_INDEX["t_g_s"], PARAM_INDEX["s_f"]
    z = np.zeros(N_PARAMS)
    z[[i_r, i_g, i_s]] = (4.0, 4.2, 2.0)  # demonstration time; at s_f 2 that is 2.0 and 2.1 s
    lo, hi = np.zeros(N_PARAMS), np.full(N_PARAMS, 8.0)
    fixed = handover._to_policy(handover._search_constraint("S1", lo, hi)(z))
    assert fixed[i_g] - fixed[i_r] == pytest.approx(0.5)  # S1 in seconds after "go"
    assert handover._search_constraint("S2", lo, hi)(z)[i_g] == 4.2


def test_rollouts_map_in_order_on_every_executor():
    jobs = [3, -1, 4, -1, -5, 9, -2]  # json.dumps: a Python function every worker imports
    with handover.rollout_map("process", 1) as map_:
        assert map_(json.dumps, jobs) == [str(x) for x in jobs]
    with handover.rollout_map("process", 2) as map_:
        assert map_(json.dumps, jobs) == [str(x) for x in jobs]
    with pytest.raises(ConfigError, match="valid executors"):
        with handover.rollout_map("dask", 2):
            pass
    with pytest.raises(ConfigError, match="executor"):
        LearnConfig(executor="dask")
    ray = pytest.importorskip("ray")
    ray.init(
        num_cpus=1, object_store_memory=100 * 2**20, include_dashboard=False, log_to_driver=False
    )
    try:
        with handover.rollout_map("ray", 2) as map_:
            assert map_(json.dumps, jobs) == [str(x) for x in jobs]
    finally:
        ray.shutdown()
