"""The bench: seeded trials per controller, resume, interruption, aggregates, figure, CLI.

Most tests inject a fake trial runner (module-level, so worker processes can
unpickle it); one runs real r2h trials through the process pool end to end.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from handoverkit import bench
from handoverkit.bench import (
    NO_CONTROLLER,
    BenchConfig,
    BenchInterruptedError,
    TrialSpec,
    aggregate,
    load_bench,
    plan,
    run_bench,
    summary_stats,
    trial_seed,
    wilson_interval,
)
from handoverkit.cli import main
from handoverkit.errors import ConfigError, FileFormatError, InputError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TIMING_KEYS = {
    "wall_time_s",
    "real_time_factor",
    "controller_step_us_median",
    "controller_step_us_p99",
}


# --------------------------------------------------------------------------- fakes


def fake_metrics(spec: TrialSpec) -> dict:
    """Deterministic metrics from the trial's seed: every 4th seed fails by a drop."""
    u = (spec.seed % 1000) / 1000.0
    ok = spec.seed % 4 != 0
    return {
        "seed": spec.seed,
        "controller": spec.controller,
        "success": ok,
        "failure": None if ok else "drop",
        "passing_time_s": 0.3 + u if ok else None,
        "internal_force_mean_N": 2.0 + u,
        "internal_force_max_N": 5.0 + u,
        "total_time_s": 2.0 + u,
        "peak_wrist_force_N": 10.0 + u,
        "compiled_kernels": True,
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }


def fake_runner(spec: TrialSpec) -> dict:
    return fake_metrics(spec)


def failing_on_index_1(spec: TrialSpec) -> dict:
    if spec.index == 1:
        raise ValueError("the partner fell over")
    return fake_metrics(spec)


def dying_on_index_2(spec: TrialSpec) -> dict:
    if spec.index == 2:
        os._exit(3)  # a killed worker: no exception, no result
    return fake_metrics(spec)


def interrupted_on_index_3(spec: TrialSpec) -> dict:
    if spec.index == 3:
        raise KeyboardInterrupt  # as Ctrl-C inside a trial of a worker
    return fake_metrics(spec)


class Counting:
    """An in-process runner that counts calls and can raise KeyboardInterrupt after k."""

    def __init__(self, interrupt_after: int | None = None) -> None:
        self.calls: list[tuple[str, int]] = []
        self.interrupt_after = interrupt_after

    def __call__(self, spec: TrialSpec) -> dict:
        if self.interrupt_after is not None and len(self.calls) == self.interrupt_after:
            raise KeyboardInterrupt
        self.calls.append((spec.controller, spec.index))
        return fake_metrics(spec)


@pytest.fixture
def two_controllers(monkeypatch):
    """A second registered controller name ('other') for comparisons with fake runners."""
    from handoverkit.controllers import CONTROLLERS

    monkeypatch.setitem(CONTROLLERS, "other", CONTROLLERS["threshold"])
    return ("threshold", "other")


def _config(tmp_path: Path, **kw) -> BenchConfig:
    kw.setdefault("workers", 1)
    return BenchConfig(scenario="r2h", out_dir=tmp_path / "b", **kw)


# --------------------------------------------------------------------------- seeds and config


def test_trial_i_has_the_same_seed_for_every_controller(two_controllers):
    specs = plan(BenchConfig(controllers=two_controllers, trials=6, seed=11))
    assert len(specs) == 12
    by_index: dict[int, set[int]] = {}
    for s in specs:
        by_index.setdefault(s.index, set()).add(s.seed)
    assert all(len(seeds) == 1 for seeds in by_index.values())
    assert len({next(iter(v)) for v in by_index.values()}) == 6  # distinct trials
    # trial-major order: an interrupted bench has as many trials of each controller
    assert [(s.controller, s.index) for s in specs[:4]] == [
        ("threshold", 0),
        ("other", 0),
        ("threshold", 1),
        ("other", 1),
    ]


def test_trial_seed_is_seedsequence_spawn_and_independent_of_the_trial_count():
    children = np.random.SeedSequence(5).spawn(4)
    assert [trial_seed(5, i) for i in range(4)] == [
        int(c.generate_state(1, dtype=np.uint32)[0]) for c in children
    ]
    short = [s.seed for s in plan(BenchConfig(trials=3, seed=5))]
    long = [s.seed for s in plan(BenchConfig(trials=8, seed=5))]
    assert long[:3] == short
    assert not set(short) & {s.seed for s in plan(BenchConfig(trials=3, seed=6))}


def test_spec_maps_onto_run_options_with_the_trial_seed_and_overrides():
    (spec,) = plan(BenchConfig(trials=1, seed=2, overrides={"object": "hammer"}))
    options = spec.run_options()
    assert options.scenario == "r2h"
    assert options.overrides == {"object": "hammer", "seed": spec.seed, "controller": "threshold"}
    assert options.out_dir is None and options.progress is False


def test_config_file_applies_like_run_config(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text(
        'seed = 99\ncontroller = "threshold"\ntimeout_s = 4.0\n[robot]\nhand = "franka"\n'
    )
    specs = plan(
        BenchConfig(trials=2, config_path=toml, overrides={"robot": {"base_pos": [0, 0, 0.5]}})
    )
    assert specs[0].overrides == {
        "timeout_s": 4.0,
        "robot": {"hand": "franka", "base_pos": [0, 0, 0.5]},
    }
    assert specs[0].seed == trial_seed(0, 0)  # the bench sets seed and controller
    from handoverkit.runner import build_config

    cfg = build_config(specs[1].run_options())
    assert (cfg.timeout_s, cfg.robot.hand, cfg.seed) == (4.0, "franka", specs[1].seed)
    other = plan(BenchConfig(trials=2, overrides={"timeout_s": 4.0}))
    assert other[0].config_hash != specs[0].config_hash


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"scenario": "nowhere"}, "valid scenarios"),
        ({"scenario": "synthetic"}, "valid scenarios"),
        ({"controllers": ("octopus",)}, "valid controllers"),
        ({"controllers": ("threshold", "threshold")}, "repeat"),
        ({"controllers": "threshold"}, "sequence"),
        ({"controllers": (NO_CONTROLLER,)}, "valid controllers"),
        ({"trials": 0}, "trials"),
        ({"seed": -1}, "seed"),
        ({"workers": 0}, "workers"),
        ({"executor": "slurm"}, "valid executors"),
        ({"overrides": {"seed": 3}}, "per trial"),
    ],
)
def test_bad_config_raises_a_named_error(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        BenchConfig(**kwargs)


def test_bad_override_fails_before_any_trial(tmp_path):
    runner = Counting()
    with pytest.raises(ConfigError, match="valid keys"):
        run_bench(_config(tmp_path, overrides={"no_such_key": 1}), progress=False, runner=runner)
    assert runner.calls == []


def test_pairing_without_robot_runs_the_none_entry(tmp_path):
    cfg = BenchConfig(scenario="h2h", trials=2, workers=1, out_dir=tmp_path)
    assert cfg.controllers == (NO_CONTROLLER,)
    assert "controller" not in plan(cfg)[0].run_options().overrides
    with pytest.raises(ConfigError, match="has no robot"):
        BenchConfig(scenario="h2h", controllers=("threshold",))
    result = run_bench(cfg, progress=False, runner=fake_runner)
    assert list(result.aggregates) == [NO_CONTROLLER] and result.complete


# --------------------------------------------------------------------------- statistics


def test_summary_stats_known_answer_skips_none():
    s = summary_stats([1.0, None, 2.0, 6.0, None])
    assert s["n"] == 3
    assert s["mean"] == pytest.approx(3.0)
    assert s["std"] == pytest.approx(np.sqrt(7.0))  # sample std: (4 + 1 + 9) / 2
    assert (s["median"], s["min"], s["max"]) == (2.0, 1.0, 6.0)
    assert summary_stats([4.0])["std"] is None
    assert summary_stats([None]) == {
        "n": 0,
        "mean": None,
        "std": None,
        "median": None,
        "min": None,
        "max": None,
    }
    with pytest.raises(InputError):
        summary_stats([1.0, float("nan")])


def _rec(controller, index, *, success=True, failure=None, status="ok", **metrics):
    m = {"success": success, "failure": failure, "seed": index, **metrics}
    return {
        "controller": controller,
        "index": index,
        "status": status,
        "metrics": None if status != "ok" else m,
    }


def test_aggregate_known_answer():
    records = [
        _rec("a", 0, passing_time_s=0.2, peak_wrist_force_N=10.0),
        _rec("a", 1, passing_time_s=0.4, peak_wrist_force_N=None),
        _rec("a", 2, passing_time_s=0.9, peak_wrist_force_N=14.0),
        _rec("a", 3, success=False, failure="drop", passing_time_s=0.05),
        _rec("a", 4, success=False, failure="stalemate"),
        _rec("a", 5, status="error"),
        _rec("b", 0, success=False, failure="timeout"),
    ]
    agg = aggregate(records, ["a", "b", "c"])
    a = agg["a"]
    assert (a["trials"], a["successes"], a["errors"]) == (6, 3, 1)
    assert a["success_rate"] == pytest.approx(0.5)
    assert a["failures"] == {"drop": 1, "timeout": 0, "collision": 0, "stalemate": 1, "error": 1}
    pt = a["metrics"]["passing_time_s"]  # successful trials only: the drop's 0.05 is out
    assert pt["n"] == 3
    assert pt["mean"] == pytest.approx(0.5)
    assert pt["std"] == pytest.approx(np.std([0.2, 0.4, 0.9], ddof=1))
    assert pt["median"] == pytest.approx(0.4)
    assert a["metrics"]["peak_wrist_force_N"]["n"] == 2
    assert a["metrics"]["peak_wrist_force_N"]["mean"] == pytest.approx(12.0)
    assert "seed" not in a["metrics"] and "success" not in a["metrics"]
    assert agg["b"]["success_rate"] == 0.0 and agg["b"]["metrics"] == {}
    assert agg["c"]["trials"] == 0 and agg["c"]["success_rate"] is None
    assert list(aggregate(records)) == ["a", "b"]


def test_wilson_interval():
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    z2 = 1.959964**2
    assert wilson_interval(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))  # closed form at k = 0
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    assert wilson_interval(0, 0) is None


# --------------------------------------------------------------------------- bench.json


def test_bench_json_holds_records_aggregates_and_the_figure(tmp_path, two_controllers):
    cfg = _config(tmp_path, controllers=two_controllers, trials=8, seed=1)
    result = run_bench(cfg, progress=False, runner=fake_runner)
    assert result.complete and result.ran == 16 and result.resumed == 0
    doc = load_bench(tmp_path / "b" / "bench.json")
    assert doc["complete"] and doc["scenario"] == "r2h" and doc["seed"] == 1
    assert len(doc["trials"]) == 16
    seeds = {(t["controller"], t["index"]): t["seed"] for t in doc["trials"]}
    assert all(seeds[("threshold", i)] == seeds[("other", i)] == trial_seed(1, i) for i in range(8))
    assert doc["aggregates"] == aggregate(doc["trials"], two_controllers) == result.aggregates
    expected = [fake_metrics(s)["passing_time_s"] for s in plan(cfg) if s.controller == "other"]
    assert doc["aggregates"]["other"]["metrics"]["passing_time_s"] == summary_stats(expected)
    png = tmp_path / "b" / "comparison.png"
    assert result.files["comparison"] == png
    assert png.read_bytes()[:8] == PNG_MAGIC
    from matplotlib.image import imread

    h, w = imread(png).shape[:2]
    assert w > 600 and h > 400


def test_resume_skips_finished_trials(tmp_path):
    first = Counting()
    run_bench(_config(tmp_path, trials=3), progress=False, runner=first)
    assert len(first.calls) == 3
    more = Counting()
    result = run_bench(_config(tmp_path, trials=5), progress=False, runner=more)
    assert more.calls == [("threshold", 3), ("threshold", 4)]
    assert (result.resumed, result.ran, result.complete) == (3, 2, True)
    again = Counting()
    run_bench(_config(tmp_path, trials=5), progress=False, runner=again)
    assert again.calls == []


def test_interrupted_bench_leaves_a_valid_file_that_the_next_run_completes(tmp_path):
    cfg = _config(tmp_path, trials=6)
    runner = Counting(interrupt_after=4)
    with pytest.raises(KeyboardInterrupt):
        run_bench(cfg, progress=False, runner=runner)
    doc = load_bench(tmp_path / "b" / "bench.json")
    assert not doc["complete"]
    assert [t["index"] for t in doc["trials"]] == [0, 1, 2, 3]
    assert doc["aggregates"]["threshold"]["trials"] == 4
    assert not (tmp_path / "b" / "comparison.png").exists()
    rest = Counting()
    result = run_bench(cfg, progress=False, runner=rest)
    assert rest.calls == [("threshold", 4), ("threshold", 5)]
    assert result.complete
    full = run_bench(_config(tmp_path / "fresh", trials=6), progress=False, runner=fake_runner)
    assert result.aggregates == full.aggregates


def test_a_failing_trial_is_recorded_not_a_crash(tmp_path):
    result = run_bench(_config(tmp_path, trials=3), progress=False, runner=failing_on_index_1)
    assert result.complete
    bad = result.trials[1]
    assert bad["status"] == "error" and bad["metrics"] is None
    assert bad["error"] == "ValueError: the partner fell over"
    assert result.aggregates["threshold"]["failures"]["error"] == 1
    assert result.aggregates["threshold"]["trials"] == 3


def test_a_different_configuration_is_an_error_not_mixed(tmp_path, two_controllers):
    run_bench(_config(tmp_path, trials=4), progress=False, runner=fake_runner)
    path = tmp_path / "b" / "bench.json"
    before = path.read_text()
    for kw, words in [
        ({"trials": 4, "seed": 1}, "seed 0 \\(now 1\\)"),
        ({"trials": 4, "overrides": {"object": "hammer"}}, "config_hash"),
        ({"trials": 2}, "not in this bench"),
        ({"trials": 4, "controllers": ("other",)}, "not in this bench"),
    ]:
        runner = Counting()
        with pytest.raises(ConfigError, match=words):
            run_bench(_config(tmp_path, **kw), progress=False, runner=runner)
        assert runner.calls == []
    assert path.read_text() == before
    # adding a controller to the same configuration extends the file
    extend = Counting()
    run_bench(
        _config(tmp_path, trials=4, controllers=two_controllers), progress=False, runner=extend
    )
    assert extend.calls == [("other", i) for i in range(4)]


def test_a_file_that_is_not_a_bench_is_an_error(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "bench.json").write_text("{not json")
    with pytest.raises(FileFormatError, match="not valid JSON"):
        run_bench(_config(tmp_path), progress=False, runner=fake_runner)
    (tmp_path / "b" / "bench.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(FileFormatError, match="expected format"):
        run_bench(_config(tmp_path), progress=False, runner=fake_runner)


# --------------------------------------------------------------------------- process pool


def test_pool_records_errors_and_a_killed_worker_leaves_a_resumable_file(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    cfg = _config(tmp_path, trials=4, workers=2)
    result = run_bench(cfg, progress=False, runner=failing_on_index_1)
    assert [t["status"] for t in result.trials] == ["ok", "error", "ok", "ok"]
    assert {t["metrics"]["openblas_threads"] for t in result.trials if t["metrics"]} == {"1"}
    assert os.environ["OPENBLAS_NUM_THREADS"] == "4"  # the caller's environment is left alone
    killed = _config(tmp_path / "k", trials=6, workers=2)
    with pytest.raises(BenchInterruptedError, match="worker process died"):
        run_bench(killed, progress=False, runner=dying_on_index_2)
    doc = load_bench(tmp_path / "k" / "b" / "bench.json")
    assert not doc["complete"]
    assert 2 not in {t["index"] for t in doc["trials"]}
    resumed = run_bench(killed, progress=False, runner=fake_runner)
    assert resumed.complete and resumed.resumed == len(doc["trials"])


def test_pool_interrupt_keeps_the_finished_trials(tmp_path):
    cfg = _config(tmp_path, trials=8, workers=2)
    with pytest.raises(KeyboardInterrupt):
        run_bench(cfg, progress=False, runner=interrupted_on_index_3)
    doc = load_bench(tmp_path / "b" / "bench.json")
    assert not doc["complete"] and 3 not in {t["index"] for t in doc["trials"]}
    assert all(t["status"] == "ok" for t in doc["trials"])
    assert run_bench(cfg, progress=False, runner=fake_runner).complete


@pytest.mark.slow
def test_real_trials_through_the_pool_are_reproducible_by_run(tmp_path):
    """Two real r2h trials on 2 workers; `run --seed <recorded seed>` gives the same trial."""
    from handoverkit.runner import run

    cfg = _config(tmp_path, trials=2, workers=2, overrides={"timeout_s": 4.0})
    result = run_bench(cfg, progress=False)
    assert result.complete
    assert [t["status"] for t in result.trials] == ["ok", "ok"], result.trials
    rec = result.trials[1]
    assert rec["seed"] == trial_seed(0, 1) and rec["metrics"]["seed"] == rec["seed"]
    again = run(plan(cfg)[1].run_options()).metrics
    for key, value in rec["metrics"].items():
        if key in TIMING_KEYS:
            continue
        if isinstance(value, float):
            assert again[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert again[key] == value, key
    assert result.trials[0]["metrics"]["passing_time_s"] != rec["metrics"]["passing_time_s"]
    assert (tmp_path / "b" / "comparison.png").read_bytes()[:8] == PNG_MAGIC
    # The first trial of each controller is kept as MCAP and drawn (seed 000 Fig. 10).
    assert sorted(p.name for p in (tmp_path / "b" / "trials").iterdir()) == ["threshold-0.mcap"]
    assert result.files["timeline_threshold"].read_bytes()[:8] == PNG_MAGIC
    assert plan(cfg)[1].record_path is None


def test_ray_executor_runs_a_real_trial(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(
        num_cpus=1, object_store_memory=100 * 2**20, include_dashboard=False, log_to_driver=False
    )
    try:
        cfg = _config(tmp_path, trials=1, executor="ray", overrides={"timeout_s": 1.5})
        result = run_bench(cfg, progress=False)
    finally:
        ray.shutdown()
    assert result.complete and result.trials[0]["status"] == "ok", result.trials
    assert result.trials[0]["metrics"]["seed"] == trial_seed(0, 0)


# --------------------------------------------------------------------------- CLI


def test_cli_errors_exit_2_with_one_line(tmp_path, capsys):
    for argv, words in [
        (["bench", "nowhere"], "valid scenarios"),
        (["bench", "r2h", "--controllers", "threshold,octopus"], "valid controllers"),
        (["bench", "r2h", "--trials", "0"], "trials"),
        (["bench", "r2h", "--config", str(tmp_path / "missing.toml")], "does not exist"),
    ]:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err and "Traceback" not in err


def test_cli_refuses_a_bench_json_of_another_configuration(tmp_path, capsys):
    run_bench(_config(tmp_path, trials=2), progress=False, runner=fake_runner)
    argv = ["bench", "r2h", "--trials", "2", "--seed", "7", "--out", str(tmp_path / "b")]
    assert main([*argv, "--quiet"]) == 2
    assert "different bench configuration" in capsys.readouterr().err


def test_cli_resumes_a_finished_bench_and_prints_its_tables(tmp_path, capsys):
    run_bench(_config(tmp_path, trials=3), progress=False, runner=fake_runner)
    out = str(tmp_path / "b")
    assert main(["bench", "r2h", "--trials", "3", "--out", out, "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "threshold" in text and "passing time" in text and "resumed 3" in text
    assert main(["bench", "r2h", "--trials", "3", "--out", out, "--json"]) == 0
    agg = json.loads(capsys.readouterr().out)
    assert agg == load_bench(tmp_path / "b" / "bench.json")["aggregates"]


def test_module_exports_exist():
    assert all(hasattr(bench, name) for name in bench.__all__)


def test_jsonl_rows_survive_an_interrupted_write_and_resume_runs_only_what_is_missing(tmp_path):
    from handoverkit.errors import FileFormatError
    from handoverkit.workers import read_jsonl, run_jsonl

    path = tmp_path / "runs" / "rows.jsonl"
    assert read_jsonl(path) == []
    jobs = [[("i", i), ("sq", i * i)] for i in range(3)]
    new = run_jsonl(path, dict, jobs, workers=1)  # dict(pairs): any picklable function
    assert new == [{"i": i, "sq": i * i} for i in range(3)]
    assert read_jsonl(path) == new
    # A run killed while writing leaves a torn last line: it is dropped, the rest kept.
    with path.open("a") as fh:
        fh.write('{"i": 3, "sq"')
    assert read_jsonl(path) == new
    assert path.read_text().count("\n") == 3 and path.read_text().endswith("}\n")
    done = {r["i"] for r in read_jsonl(path)}
    more = run_jsonl(path, dict, [[("i", i)] for i in range(5) if i not in done], workers=1)
    assert more == [{"i": 3}, {"i": 4}] and len(read_jsonl(path)) == 5
    # A damaged line before the last is not silently dropped.
    lines = path.read_text().splitlines()
    lines[1] = "not json"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError, match="line 2"):
        read_jsonl(path)
