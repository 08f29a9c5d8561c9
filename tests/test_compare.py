"""Seed 001's comparison (``bench r2r`` over policies): rows, plan, resume, Table 2, Fig. 5, 7."""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest

from handoverkit.bench import BenchConfig, TrialSpec, load_bench, plan, run_bench
from handoverkit.cli import main
from handoverkit.controllers.dmp_policy import default_policy, load_policy, save_policy
from handoverkit.errors import ConfigError
from handoverkit.learning.compare import (
    BENCH_OVERRIDES,
    PACKAGED_POLICIES,
    POLICY_ROWS,
    SEED_TABLE2,
    external_force,
    packaged_policy,
    parse_policy_choices,
    resolve_policies,
    table2,
)
from handoverkit.learning.policy import base_policy, with_speed

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _same(a, b) -> bool:
    return json.dumps(a.to_dict()) == json.dumps(b.to_dict())


@pytest.fixture
def fast_policy(tmp_path):
    """A policy file: the demonstration policy at s_f 1.5."""
    return save_policy(with_speed(default_policy(), 1.5), tmp_path / "fast.json")


def test_the_rows_and_the_seeds_table_are_seed_001s():
    assert POLICY_ROWS == ("demo", "base", "s1", "s2")
    assert SEED_TABLE2["demo"] == {
        "t_total_s": 9.604, "t_r_s": 6.834, "t_g_s": 7.639, "cost_total": 0.65,
        "cost_wrench": 0.2,
    }  # fmt: skip
    assert SEED_TABLE2["s2"]["t_total_s"] == 2.957 and SEED_TABLE2["base"]["cost_total"] == 0.3946
    assert BENCH_OVERRIDES == {"object": "hammer", "timeout_s": 12.0}  # the learning's roll-out


def test_policy_choices_parse_labels_and_files():
    assert parse_policy_choices(["s1=runs/a.json", "s2", "mine = b.json"]) == {
        "s1": "runs/a.json",
        "s2": None,
        "mine": "b.json",
    }
    for bad in ("=a.json", "s1=", " "):
        with pytest.raises(ConfigError, match="LABEL"):
            parse_policy_choices([bad])


def test_rows_resolve_to_their_controllers_and_files(tmp_path, fast_policy):
    rows = resolve_policies(
        {"demo": None, "base": None, "s1": fast_policy, "mine": fast_policy}, tmp_path / "p"
    )
    assert list(rows) == ["demo", "base", "s1", "mine"]
    demo = rows["demo"]
    assert (demo.controller, demo.policy_file, demo.s_f, demo.controller_params()) == (
        "r2r-demo", None, 1.0, {},
    )  # fmt: skip
    for label in ("base", "s1", "mine"):
        row = rows[label]
        assert row.controller == "dmp-policy" and row.policy_file == str(
            tmp_path / "p" / f"{label}.json"
        )
        assert row.controller_params() == {"policy": row.policy_file} and len(row.digest) == 64
    # Base: the demonstration at S1's speed factor, the hands as in seed 001 (base_policy).
    assert _same(load_policy(rows["base"].policy_file), base_policy(default_policy(), 1.5))
    assert rows["base"].s_f == 1.5
    assert _same(load_policy(rows["s1"].policy_file), load_policy(fast_policy))
    with pytest.raises(ConfigError, match="takes no policy file"):
        resolve_policies({"demo": fast_policy}, tmp_path / "q")
    with pytest.raises(ConfigError, match="no default policy"):
        resolve_policies({"mine": None}, tmp_path / "q")
    with pytest.raises(ConfigError, match=r"missing\.json"):
        resolve_policies({"s1": tmp_path / "missing.json"}, tmp_path / "q")


def test_the_packaged_policies_are_learned_and_valid():
    assert set(PACKAGED_POLICIES) == {"s1", "s2"}
    s1, s2 = packaged_policy("s1"), packaged_policy("s2")
    assert s1.t_g_s - s1.t_r_s >= 0.5 - 1e-9  # S1's timing rule
    assert s1.s_f > 1.0 and s2.s_f > 1.0  # learned to be faster than the demonstration
    assert not _same(s1, default_policy()) and not _same(s2, s1)
    with pytest.raises(ConfigError, match="no packaged policy"):
        packaged_policy("s3")


def test_a_policy_bench_is_r2r_only_and_not_mixed_with_controllers():
    with pytest.raises(ConfigError, match="'r2r'"):
        BenchConfig(scenario="r2h", policies={"demo": None})
    with pytest.raises(ConfigError, match="not both"):
        BenchConfig(scenario="r2r", controllers=("threshold",), policies={"demo": None})
    with pytest.raises(ConfigError, match="label"):
        BenchConfig(scenario="r2r", policies={"a/b": None})
    config = BenchConfig(scenario="r2r", policies={"demo": None, "s1": None}, trials=2)
    assert config.labels == ("demo", "s1")


def test_the_plan_records_each_rows_first_trial_and_hashes_the_policy_files(tmp_path, fast_policy):
    config = BenchConfig(
        scenario="r2r", policies={"demo": None, "s1": fast_policy}, trials=2, out_dir=tmp_path
    )
    rows = resolve_policies(config.policies, tmp_path / "p")
    specs = plan(config, rows=rows)
    assert [(s.label, s.index) for s in specs] == [("demo", 0), ("s1", 0), ("demo", 1), ("s1", 1)]
    trials = tmp_path / "trials"
    assert [s.record_path for s in specs] == [
        str(trials / "demo-0.mcap"), str(trials / "s1-0.mcap"), None, None,
    ]  # fmt: skip
    s1 = specs[1]
    opts = s1.run_options()
    assert opts.overrides["controller"] == "dmp-policy" and opts.overrides["object"] == "hammer"
    assert opts.overrides["controller_params"] == {"policy": rows["s1"].policy_file}
    assert s1.s_f == 1.5 and specs[0].s_f == 1.0
    # Another s1 file is another bench: resuming must not mix them.
    other = save_policy(with_speed(default_policy(), 1.7), tmp_path / "other.json")
    rows2 = resolve_policies({"demo": None, "s1": other}, tmp_path / "p2")
    config2 = dataclasses.replace(config, policies={"demo": None, "s1": other})
    assert plan(config2, rows=rows2)[0].config_hash != specs[0].config_hash
    with pytest.raises(ConfigError, match="resolved rows"):
        plan(config)


def fake_table2(spec: TrialSpec) -> dict:
    t_total = 9.6 / spec.s_f
    return {
        "seed": spec.seed,
        "success": True,
        "failure": None,
        "total_time_s": t_total,
        "t_total_s": t_total,
        "t_r_s": 6.8 / spec.s_f,
        "t_g_s": 7.6 / spec.s_f,
        "cost_total": 0.65 / spec.s_f,
        "cost_wrench": 0.2,
        "s_f": spec.s_f,
    }


def test_a_policy_bench_groups_by_row_and_resumes(tmp_path, fast_policy):
    config = BenchConfig(
        scenario="r2r",
        policies={"demo": None, "s1": fast_policy},
        trials=2,
        workers=1,
        out_dir=tmp_path / "b",
    )
    result = run_bench(config, progress=False, runner=fake_table2)
    doc = load_bench(tmp_path / "b" / "bench.json")
    assert doc["complete"] and [r["policy"] for r in doc["trials"]] == ["demo", "s1"] * 2
    assert list(doc["aggregates"]) == ["demo", "s1"]
    assert doc["aggregates"]["s1"]["metrics"]["t_total_s"]["mean"] == pytest.approx(9.6 / 1.5)
    assert doc["policies"]["s1"] == {
        "controller": "dmp-policy",
        "policy_file": str(tmp_path / "b" / "policies" / "s1.json"),
        "s_f": 1.5,
    }
    assert doc["policies"]["demo"]["controller"] == "r2r-demo"
    assert "hand_x" not in result.files  # the fake runner records no trial
    again = run_bench(config, progress=False, runner=fake_table2)
    assert (again.resumed, again.ran) == (4, 0)
    # Table 2 lists every row, with the seed's values in the caption.
    from rich.console import Console

    console = Console(file=io.StringIO(), width=200)
    console.print(table2(result.aggregates))
    text = console.file.getvalue()
    assert "demo" in text and "s1" in text and "6.4" in text and "9.604" in text


def test_cli_policies_belong_to_bench_r2r(capsys):
    for argv, words in [
        (["bench", "r2h", "--policy", "s1"], "bench r2r"),
        (["bench", "r2r", "--policy", "mine"], "no default policy"),
        (["bench", "r2r", "--policy", "s1="], "LABEL"),
    ]:
        assert main([*argv, "--quiet"]) == 2, argv
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err


@pytest.mark.slow
def test_bench_r2r_scores_table_2_and_draws_fig_5_and_7(tmp_path):
    from handoverkit.recording import read_trial

    config = BenchConfig(
        scenario="r2r",
        policies={"demo": None, "base": None},
        trials=1,
        workers=2,
        out_dir=tmp_path / "b",
    )
    result = run_bench(config, progress=False)
    assert result.complete, result.trials
    m = {r["policy"]: r["metrics"] for r in result.trials}
    assert m["demo"]["success"] and m["base"]["success"]
    # The demonstration scores what seed 001 Table 2 says (references from it).
    assert m["demo"]["cost_total"] == pytest.approx(0.65, abs=0.01)
    # Table 2's t_r, t_g: when the hands are told to act (seed 001 Table 1 for the demo).
    assert (m["demo"]["t_r_s"], m["demo"]["t_g_s"]) == pytest.approx((6.834, 7.639), abs=0.002)
    assert m["demo"]["t_release_s"] == pytest.approx(7.639, abs=0.05)  # the contact follows
    assert m["base"]["t_total_s"] < m["demo"]["t_total_s"] and m["base"]["s_f"] > 1.0
    assert m["base"]["t_r_s"] == pytest.approx(6.834 / m["base"]["s_f"], abs=0.002)
    assert m["base"]["t_g_s"] - m["base"]["t_r_s"] == pytest.approx(0.805, abs=0.002)
    for name in ("hand_x", "external_force"):
        assert result.files[name].read_bytes()[:8] == PNG_MAGIC
    demo = read_trial(tmp_path / "b" / "trials" / "demo-0.mcap")
    # Fig. 7's force, physically: the giver carries the hammer's weight (0.3 kg) until it
    # is grasped, the receiver after the release; the empty hands read about zero.
    t_r, t_g = m["demo"]["t_r_s"], m["demo"]["t_release_s"]
    t, f_giver = external_force(demo, "giver")
    _, f_receiver = external_force(demo, "receiver")
    weight = 0.3 * 9.81
    before, after = (t > 1.0) & (t < t_r - 0.5), t > t_g + 0.3
    assert np.median(f_giver[before]) == pytest.approx(weight, abs=0.3)
    assert np.median(f_receiver[before]) < 0.3
    assert np.median(f_receiver[after]) == pytest.approx(weight, abs=0.3)
    assert np.median(f_giver[after]) < 0.3
    doc = json.loads((tmp_path / "b" / "bench.json").read_text())
    assert [r["policy"] for r in doc["trials"]] == ["demo", "base"]
    assert Path(doc["policies"]["base"]["policy_file"]).is_file()
