"""Many seeded trials per controller: the library behind ``handoverkit bench``.

A bench runs ``trials`` trials of one scenario for each controller. Trial
``i`` of every controller faces the same simulated partner: its seed is
derived from the bench seed and ``i`` alone (:func:`trial_seed`), so the
controllers are compared on identical draws, and

    handoverkit run SCENARIO --controller C --seed SEED [--config FILE]

reproduces any one trial exactly (the seed is recorded with each trial).

Pieces:

- :class:`BenchConfig`: what to run (frozen, validated when built).
- :func:`plan`: the list of :class:`TrialSpec` of a config, trial-major
  (trial 0 of every controller, then trial 1...), so an interrupted bench has
  about as many trials of each controller.
- :func:`run_bench`: runs the plan on a local process pool (``"process"``,
  the default; one worker runs in this process) or a Ray cluster
  (``"ray"``), writes ``bench.json`` after each finished trial and
  ``comparison.png`` at the end, and resumes from an earlier ``bench.json``.
- :func:`aggregate`, :func:`summary_stats`: the statistics, pure functions
  of trial records.
- :func:`plot_comparison`: bars with error bars per metric and controller
  (like seed 000 Fig. 11); :func:`summary_tables`: the rich tables.

``bench.json`` (written atomically, so an interrupted bench leaves the last
complete version) holds the configuration (scenario, bench seed, the
effective overrides and their hash), one record per finished trial (its
controller, index, seed, status ``"ok"`` or ``"error"``, the error message,
its wall time and its metrics) and the aggregates. A trial is identified by
scenario, controller, index, seed and the overrides' hash; running the same
bench again skips the trials already in the file, and a file written by a
different configuration is an error, never mixed in.

An exception inside a trial is recorded as that trial's error; it counts as
a failure of kind ``"error"``. A worker process that dies (killed, out of
memory) stops the process-pool bench with :class:`BenchInterruptedError`
(``bench.json`` keeps the finished trials); on Ray a trial whose worker died
after Ray's own retries is recorded as an error.

Workers start with the ``spawn`` method (numba and MuJoCo are not fork-safe)
and ``OPENBLAS_NUM_THREADS=1``; each process-pool worker runs many trials, so
imports and compiled kernels load once per worker, not once per trial.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from handoverkit.errors import (
    BenchInterruptedError,
    ConfigError,
    FileFormatError,
    MissingFileError,
    NotAvailableError,
)
from handoverkit.workers import (
    SEED_RULE,
    WORKER_ENV,
    config_hash,
    deep_merge,
    init_worker,
    trial_seed,
    worker_env,
)

if TYPE_CHECKING:
    from handoverkit.runner import RunOptions

BENCH_FORMAT = "handoverkit.bench/1"
"""The ``format`` field of ``bench.json``."""

BENCH_FILE = "bench.json"
COMPARISON_FILE = "comparison.png"

EXECUTORS = ("process", "ray")
"""Where trials run: a local process pool, or a Ray cluster."""

NO_CONTROLLER = "none"
"""The controller entry of a pairing without a robot (``h2h``): the trial names no controller."""

POLICY_CONTROLLERS = ("r2r-demo", "dmp-policy")
"""What a policy bench's rows run (:attr:`BenchConfig.policies`): the demonstration, or a policy."""

PER_TRIAL_KEYS = frozenset({"seed", "controller"})
"""Config keys the bench sets per trial; overrides may not set them."""

TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("passing_time_s", "passing time, s"),
    ("internal_force_mean_N", "internal force, mean, N"),
    ("internal_force_max_N", "internal force, max, N"),
    ("total_time_s", "total time, s"),
    ("peak_wrist_force_N", "peak wrist force, N"),
)
"""The metrics of the summary table and the comparison figure, with their labels."""


# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class BenchConfig:
    """What a bench runs.

    Attributes:
        scenario: a pairing of :data:`handoverkit.scenario.PAIRINGS` (``r2h``,
            ``h2r``, ``r2r``, ``h2h``).
        controllers: controller names (``handoverkit list controllers``; in
            ``r2r`` each drives both arms); empty means ``("threshold",)``, or
            ``("none",)`` for a pairing without a robot (``h2h``), which takes
            only :data:`NO_CONTROLLER`.
        trials: trials per controller, >= 1.
        seed: bench seed, >= 0; trial ``i`` has seed ``trial_seed(seed, i)``.
        workers: parallel trials; ``None`` is ``os.cpu_count()`` for the
            process pool and no limit beyond the cluster's CPUs on Ray. One
            process-pool worker runs the trials in this process.
        executor: ``"process"`` (local pool) or ``"ray"`` (``ray.init()``
            unless Ray is already initialised: ``RAY_ADDRESS`` names a cluster,
            otherwise a local instance starts).
        config_path: TOML file applied to every trial as by ``handoverkit run
            --config`` (its ``scenario``, ``seed`` and ``controller`` are
            ignored: the bench sets them).
        overrides: more config values applied after the file (``{"object":
            "hammer", "timeout_s": 5.0}``); not ``seed`` or ``controller``.
        out_dir: folder for ``bench.json`` and ``comparison.png``; ``None``
            writes nothing (and cannot resume).
        policies: ``r2r`` only, instead of ``controllers``: seed 001's
            comparison rows, label -> policy file or ``None`` for the row's
            default (:func:`handoverkit.learning.compare.resolve_policies`:
            ``demo``, ``base``, ``s1``, ``s2``). Each trial is then also scored
            by :func:`~handoverkit.learning.compare.table2_metrics` and the
            figures ``hand_x.png`` (Fig. 5) and ``external_force.png`` (Fig. 7)
            are drawn from the recorded first trials.

    With ``out_dir``, the first trial of every row is recorded to
    ``trials/<row>-0.mcap`` and drawn as ``timeline_<row>.png`` (like seed 000
    Fig. 10).
    """

    scenario: str = "r2h"
    controllers: tuple[str, ...] = ()
    trials: int = 20
    seed: int = 0
    workers: int | None = None
    executor: str = "process"
    config_path: Path | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    out_dir: Path | None = None
    policies: Mapping[str, str | os.PathLike[str] | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from handoverkit.controllers import CONTROLLERS
        from handoverkit.scenario import PAIRINGS

        if self.scenario not in PAIRINGS:
            raise ConfigError(
                f"BenchConfig.scenario: unknown {self.scenario!r}; "
                f"valid scenarios are {sorted(PAIRINGS)}"
            )
        if not isinstance(self.policies, Mapping):
            raise ConfigError(
                f"BenchConfig.policies: expected a mapping label -> file, got {self.policies!r}"
            )
        if self.policies:
            if self.scenario != "r2r":
                raise ConfigError(
                    f"BenchConfig.policies: seed 001's policies run in 'r2r', not {self.scenario!r}"
                )
            if self.controllers and tuple(self.controllers) != POLICY_CONTROLLERS:
                raise ConfigError(
                    "BenchConfig: give controllers or policies, not both "
                    f"(got {list(self.controllers)} and {list(self.policies)})"
                )
            for label in self.policies:
                if not isinstance(label, str) or not label or "/" in label:
                    raise ConfigError(
                        f"BenchConfig.policies: a label must be a non-empty name, got {label!r}"
                    )
            object.__setattr__(self, "policies", dict(self.policies))
            object.__setattr__(self, "controllers", POLICY_CONTROLLERS)
        without_robot = not PAIRINGS[self.scenario].robots
        if isinstance(self.controllers, str):
            raise ConfigError(
                f"BenchConfig.controllers: expected a sequence of names, got {self.controllers!r}"
            )
        controllers = tuple(self.controllers) or (
            (NO_CONTROLLER,) if without_robot else ("threshold",)
        )
        object.__setattr__(self, "controllers", controllers)
        if len(set(controllers)) != len(controllers):
            raise ConfigError(f"BenchConfig.controllers: names repeat in {list(controllers)}")
        for name in controllers:
            if without_robot and name != NO_CONTROLLER:
                raise ConfigError(
                    f"BenchConfig.controllers: {self.scenario!r} has no robot; "
                    f"expected only {NO_CONTROLLER!r}, got {name!r}"
                )
            if not without_robot and name == NO_CONTROLLER:
                raise ConfigError(
                    f"BenchConfig.controllers: {NO_CONTROLLER!r} is for pairings without a robot; "
                    f"{self.scenario!r} takes one of the valid controllers {sorted(CONTROLLERS)}"
                )
            if not without_robot and name not in CONTROLLERS:
                raise ConfigError(
                    f"BenchConfig.controllers: unknown {name!r}; "
                    f"valid controllers are {sorted(CONTROLLERS)}"
                )
        if not _is_int(self.trials) or self.trials < 1:
            raise ConfigError(f"BenchConfig.trials: expected an integer >= 1, got {self.trials!r}")
        if not _is_int(self.seed) or self.seed < 0:
            raise ConfigError(f"BenchConfig.seed: expected an integer >= 0, got {self.seed!r}")
        if self.workers is not None and (not _is_int(self.workers) or self.workers < 1):
            raise ConfigError(
                f"BenchConfig.workers: expected an integer >= 1 or None, got {self.workers!r}"
            )
        if self.executor not in EXECUTORS:
            raise ConfigError(
                f"BenchConfig.executor: unknown {self.executor!r}; valid executors are "
                f"{list(EXECUTORS)}"
            )
        clash = sorted(PER_TRIAL_KEYS & set(self.overrides))
        if clash:
            raise ConfigError(
                f"BenchConfig.overrides: {clash} are set per trial by the bench; "
                "use BenchConfig.seed and BenchConfig.controllers"
            )

    @property
    def labels(self) -> tuple[str, ...]:
        """The bench's rows: the policies' labels, or the controllers."""
        return tuple(self.policies) if self.policies else tuple(self.controllers)


def _is_int(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


@dataclass(frozen=True)
class TrialSpec:
    """One trial of a bench: everything a worker needs to run it.

    Attributes:
        scenario: the scenario name.
        controller: the controller name, or :data:`NO_CONTROLLER`.
        index: the trial's index in the bench, from 0.
        seed: the trial's seed (:func:`trial_seed`).
        overrides: the effective config overrides (TOML file, then
            :attr:`BenchConfig.overrides`), without seed and controller.
        config_hash: :func:`config_hash` of ``overrides`` (and of the
            policies' files, for a policy bench).
        policy: the row's label in a policy bench, else ``None``.
        controller_params: the row's controller parameters (its policy file).
        s_f: the row's speed factor (scores eq. 18).
        record_path: write the trial's MCAP here (``None``: not recorded).
    """

    scenario: str
    controller: str
    index: int
    seed: int
    overrides: Mapping[str, Any]
    config_hash: str
    policy: str | None = None
    controller_params: Mapping[str, Any] = field(default_factory=dict)
    s_f: float = 1.0
    record_path: str | None = None

    @property
    def label(self) -> str:
        """The trial's row: its policy, or its controller."""
        return self.policy or self.controller

    def run_options(self) -> RunOptions:
        """The :class:`~handoverkit.runner.RunOptions` of this trial (no files, no bar)."""
        from handoverkit.runner import RunOptions

        per_trial: dict[str, Any] = {"seed": self.seed}
        if self.controller != NO_CONTROLLER:
            per_trial["controller"] = self.controller
        if self.controller_params:
            base = self.overrides.get("controller_params") or {}
            per_trial["controller_params"] = {**base, **self.controller_params}
        return RunOptions(
            scenario=self.scenario,
            overrides={**self.overrides, **per_trial},
            out_dir=None,
            progress=False,
        )


TrialRunner = Callable[[TrialSpec], dict[str, Any]]
"""Runs one trial and returns its metrics dict (:func:`run_trial`; tests inject fakes)."""


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """Run one trial in the MuJoCo world; returns its metrics (:mod:`handoverkit.metrics`).

    A policy bench's trial also gets seed 001's Table 2 columns
    (:func:`handoverkit.learning.compare.table2_metrics`), and a trial with a
    ``record_path`` is written there as MCAP.
    """
    from handoverkit.runner import run

    res = run(spec.run_options())
    metrics = res.metrics
    if res.trial is None:  # pragma: no cover - a run always keeps its trial
        raise RuntimeError("run_trial: the run returned no trial")
    if spec.policy is not None:
        from handoverkit.learning.compare import table2_metrics

        metrics = {**metrics, **table2_metrics(res.trial, metrics, spec.s_f)}
    if spec.record_path is not None:
        from handoverkit.recording import write_trial

        write_trial(res.trial, spec.record_path)
    return metrics


def effective_overrides(config: BenchConfig) -> dict[str, Any]:
    """The TOML file's table (less scenario, seed, controller), then ``config.overrides``.

    Also checks the result by building each controller's trial config, so a
    bad key or value fails here, before any worker starts.

    Raises:
        MissingFileError, FileFormatError: the TOML file is missing or invalid.
        ConfigError: an unknown key or a bad value.
    """
    from handoverkit.config import load_toml
    from handoverkit.runner import build_config

    table: dict[str, Any] = {}
    if config.config_path is not None:
        table = load_toml(config.config_path)
        for key in ("scenario", *PER_TRIAL_KEYS):
            table.pop(key, None)
    if config.policies:  # under the file: a policy bench runs the learning's roll-outs
        from handoverkit.learning.compare import BENCH_OVERRIDES

        table = deep_merge(BENCH_OVERRIDES, table)
    merged = deep_merge(table, dict(config.overrides))
    for name in config.controllers:
        spec = TrialSpec(config.scenario, name, 0, 0, merged, "")
        build_config(spec.run_options())
    return merged


RECORDED_TRIALS = "trials"
"""The folder of a bench's recorded trials under ``out_dir``: each row's first, ``<row>-0.mcap``."""


def _policy_rows(config: BenchConfig, folder: Path) -> dict[str, Any]:
    from handoverkit.learning.compare import resolve_policies

    return resolve_policies(config.policies, folder)


def plan(
    config: BenchConfig,
    overrides: Mapping[str, Any] | None = None,
    rows: Mapping[str, Any] | None = None,
) -> list[TrialSpec]:
    """Every trial of ``config``, trial-major: trial 0 of each row, then trial 1...

    Args:
        config: the bench.
        overrides: the effective overrides; default :func:`effective_overrides`.
        rows: a policy bench's resolved rows
            (:func:`handoverkit.learning.compare.resolve_policies`); required
            when ``config.policies`` is set.

    Raises:
        ConfigError: a policy bench without its rows.
    """
    merged = effective_overrides(config) if overrides is None else dict(overrides)
    folder = None if config.out_dir is None else Path(config.out_dir) / RECORDED_TRIALS
    if not config.policies:
        digest = config_hash(merged)
        return [
            TrialSpec(
                config.scenario,
                name,
                i,
                trial_seed(config.seed, i),
                merged,
                digest,
                record_path=None if folder is None or i else str(folder / f"{name}-{i}.mcap"),
            )
            for i in range(config.trials)
            for name in config.controllers
        ]
    if rows is None or list(rows) != list(config.policies):
        raise ConfigError("plan: a policy bench needs its resolved rows, one per policy")
    digest = config_hash(
        {**merged, "policies": {k: [r.controller, r.digest, r.s_f] for k, r in rows.items()}}
    )
    return [
        TrialSpec(
            config.scenario,
            row.controller,
            i,
            trial_seed(config.seed, i),
            merged,
            digest,
            policy=label,
            controller_params=row.controller_params(),
            s_f=row.s_f,
            record_path=None if folder is None or i else str(folder / f"{label}-{i}.mcap"),
        )
        for i in range(config.trials)
        for label, row in rows.items()
    ]


# --------------------------------------------------------------------------- statistics


def summary_stats(values: Iterable[float | None]) -> dict[str, Any]:
    """``n``, ``mean``, ``std`` (sample, ``ddof=1``), ``median``, ``min``, ``max`` of the values.

    ``None`` values are skipped and not counted in ``n``; with ``n = 0`` every
    statistic is ``None``, with ``n = 1`` the standard deviation is.

    Raises:
        InputError: a value is not a finite number.
    """
    from handoverkit.errors import require_finite

    kept = [float(v) for v in values if v is not None]
    require_finite("summary_stats values", kept)
    n = len(kept)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "median": None, "min": None, "max": None}
    v = np.asarray(kept)
    return {
        "n": n,
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if n > 1 else None,
        "median": float(np.median(v)),
        "min": float(v.min()),
        "max": float(v.max()),
    }


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float] | None:
    """Wilson score interval of a proportion ``k / n`` (95 % by default); ``None`` if ``n = 0``."""
    if n == 0:
        return None
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    # the interval holds p; the clamps only absorb rounding at k = 0 and k = n
    return float(min(p, max(0.0, centre - half))), float(max(p, min(1.0, centre + half)))


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def aggregate(
    records: Sequence[Mapping[str, Any]], controllers: Sequence[str] | None = None
) -> dict[str, dict[str, Any]]:
    """Per-row statistics of finished trial records (a row: a controller, or a policy).

    For each row: ``trials`` (finished records), ``errors`` (status
    ``"error"``), ``successes``, ``success_rate`` (successes over finished
    trials, errors included; ``None`` without trials) with its 95 % Wilson
    interval ``success_rate_ci95``, ``failures`` (count per failure kind: the
    kinds of :data:`handoverkit.metrics.FAILURES`, any other kind seen, and
    ``"error"``), and ``metrics``: :func:`summary_stats` of every numeric
    metric (not ``seed``) over the *successful* trials, ``None`` values
    skipped.

    Args:
        records: trial records (``controller``, ``status``, ``metrics``, and
            ``policy`` in a policy bench), as in ``bench.json``.
        controllers: the rows to report, in order (each gets an entry, empty
            ones too); default those of the records in order of appearance.
    """
    from handoverkit.metrics import FAILURES

    if controllers is None:
        controllers = list(dict.fromkeys(_label(r) for r in records))
    names = list(controllers)
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        mine = [r for r in records if _label(r) == name]
        errors = sum(1 for r in mine if r["status"] != "ok")
        ran = [r["metrics"] for r in mine if r["status"] == "ok"]
        passed = [m for m in ran if m.get("success") is True]
        failures = {str(kind): 0 for kind in FAILURES if kind is not None}
        for m in ran:
            if m.get("success") is not True:
                kind = str(m.get("failure") or "unknown")
                failures[kind] = failures.get(kind, 0) + 1
        failures["error"] = errors
        ci = wilson_interval(len(passed), len(mine))
        keys = [k for k in _ordered_keys(passed) if k != "seed"]
        numeric = [k for k in keys if any(_is_number(m.get(k)) for m in passed)]
        out[name] = {
            "trials": len(mine),
            "errors": errors,
            "successes": len(passed),
            "success_rate": len(passed) / len(mine) if mine else None,
            "success_rate_ci95": None if ci is None else list(ci),
            "failures": failures,
            "metrics": {k: summary_stats(_numbers(m.get(k) for m in passed)) for k in numeric},
        }
    return out


def _label(rec: Mapping[str, Any]) -> str:
    """A record's row: its policy in a policy bench, else its controller."""
    return str(rec.get("policy") or rec["controller"])


def _ordered_keys(dicts: Iterable[Mapping[str, Any]]) -> list[str]:
    keys: dict[str, None] = {}
    for d in dicts:
        keys.update(dict.fromkeys(d))
    return list(keys)


def _numbers(values: Iterable[Any]) -> list[float | None]:
    return [float(v) if _is_number(v) else None for v in values]


# --------------------------------------------------------------------------- bench.json


def load_bench(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``bench.json`` and check its format.

    Raises:
        MissingFileError: no such file.
        FileFormatError: not JSON, or not a bench file of this format.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"bench file {str(path)!r} does not exist")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"bench file {str(path)!r} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != BENCH_FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise FileFormatError(
            f"bench file {str(path)!r}: expected format {BENCH_FORMAT!r}, got {found!r}"
        )
    if not isinstance(doc.get("trials"), list):
        raise FileFormatError(f"bench file {str(path)!r}: 'trials' is not a list")
    return doc


def _record(
    spec: TrialSpec, metrics: dict[str, Any] | None, error: str | None, t0: float | None
) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "scenario": spec.scenario,
        "controller": spec.controller,
        "index": spec.index,
        "seed": spec.seed,
        "config_hash": spec.config_hash,
        "status": "ok" if error is None else "error",
        "error": error,
        "elapsed_s": None if t0 is None else time.perf_counter() - t0,
        "metrics": metrics,
    }
    if spec.policy is not None:
        rec["policy"] = spec.policy
    return rec


def _key(rec: Mapping[str, Any]) -> tuple[str, int]:
    return _label(rec), int(rec["index"])


def _resume(
    path: Path, config: BenchConfig, specs: Sequence[TrialSpec]
) -> dict[tuple[str, int], dict[str, Any]]:
    """The finished records of an earlier ``bench.json`` of the same configuration."""
    doc = load_bench(path)
    digest = specs[0].config_hash
    ours = {"scenario": config.scenario, "seed": config.seed, "config_hash": digest}
    theirs = {k: doc.get(k) for k in ours}
    if theirs != ours:
        changed = [k for k in ours if theirs[k] != ours[k]]
        diff = ", ".join(f"{k} {theirs[k]!r} (now {ours[k]!r})" for k in changed)
        raise ConfigError(
            f"{str(path)!r} was written by a different bench configuration: {diff}; "
            "use another output folder or remove the file"
        )
    planned = {(s.label, s.index): s for s in specs}
    done: dict[tuple[str, int], dict[str, Any]] = {}
    for rec in doc["trials"]:
        try:
            key = _key(rec)
            identity = (rec["scenario"], rec["seed"], rec["config_hash"])
        except (KeyError, TypeError, ValueError):
            raise FileFormatError(f"{str(path)!r}: a trial record is malformed: {rec!r}") from None
        spec = planned.get(key)
        if spec is None or identity != (spec.scenario, spec.seed, spec.config_hash):
            raise ConfigError(
                f"{str(path)!r} holds trial {key[1]} of {key[0]!r} (seed "
                f"{rec.get('seed')!r}), which is not in this bench of {config.trials} trials "
                f"of {list(config.labels)}; rerun with a plan that includes it, or "
                "use another output folder"
            )
        done[key] = rec
    return done


def _document(
    config: BenchConfig, specs: Sequence[TrialSpec], done: Mapping[tuple[str, int], Any]
) -> dict[str, Any]:
    from handoverkit import __version__

    records = [done[(s.label, s.index)] for s in specs if (s.label, s.index) in done]
    doc = {
        "format": BENCH_FORMAT,
        "handoverkit_version": __version__,
        "scenario": config.scenario,
        "seed": config.seed,
        "seed_rule": SEED_RULE,
        "config_hash": specs[0].config_hash,
        "config_file": None if config.config_path is None else str(config.config_path),
        "overrides": dict(specs[0].overrides),
        "controllers": list(config.controllers),
        "trials_per_controller": config.trials,
        "complete": len(records) == len(specs),
        "trials": records,
        "aggregates": aggregate(records, config.labels),
    }
    if config.policies:
        doc["policies"] = {
            s.label: {
                "controller": s.controller,
                "policy_file": s.controller_params.get("policy"),
                "s_f": s.s_f,
            }
            for s in specs
            if s.index == 0
        }
    return doc


# --------------------------------------------------------------------------- executors


def _attempt(runner: TrialRunner, spec: TrialSpec) -> dict[str, Any]:
    """Run one trial and return its record; an exception becomes the record's error."""
    t0 = time.perf_counter()
    try:
        metrics = runner(spec)
    except Exception as exc:
        return _record(spec, None, f"{type(exc).__name__}: {exc}", t0)
    return _record(spec, metrics, None, t0)


def _execute(
    config: BenchConfig, specs: Sequence[TrialSpec], runner: TrialRunner
) -> Generator[dict[str, Any], None, None]:
    """The records of ``specs`` as they finish, from the configured executor."""
    workers = config.workers
    if not specs:
        return
    if config.executor == "ray":
        yield from _run_ray(specs, runner, workers)
    elif (workers or os.cpu_count() or 1) > 1:
        yield from _run_pool(specs, runner, workers or os.cpu_count() or 1)
    else:
        for spec in specs:
            yield _attempt(runner, spec)


def _run_pool(
    specs: Sequence[TrialSpec], runner: TrialRunner, workers: int
) -> Iterator[dict[str, Any]]:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(specs)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=init_worker,
    )
    pending: dict[Any, TrialSpec] = {}
    try:
        with worker_env():
            pending = {pool.submit(_attempt, runner, spec): spec for spec in specs}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                spec = pending.pop(fut)
                try:
                    record = fut.result()
                except BrokenProcessPool as exc:
                    raise BenchInterruptedError(
                        f"a worker process died ({exc}) while trial {spec.index} of "
                        f"{spec.controller!r} (seed {spec.seed}) or another was running"
                    ) from None
                yield record
    finally:
        if pending:  # interrupted: stop the running trials too, rather than wait for them
            _terminate_workers(pool)
        pool.shutdown(wait=True)


def _terminate_workers(pool: Any) -> None:
    """Cancel the queued trials and kill the running ones (public API only from Python 3.14)."""
    terminate = getattr(pool, "terminate_workers", None)
    if terminate is not None:
        terminate()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown clears it
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


def _run_ray(
    specs: Sequence[TrialSpec], runner: TrialRunner, workers: int | None
) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise NotAvailableError(
            "executor 'ray' needs Ray: pip install 'handoverkit[distributed]'"
        ) from None
    if not ray.is_initialized():
        ray.init()
    remote = ray.remote(num_cpus=1, runtime_env={"env_vars": dict(WORKER_ENV)})(_attempt)
    limit = len(specs) if workers is None else workers
    queue = list(reversed(specs))
    pending: dict[Any, TrialSpec] = {}
    try:
        while queue or pending:
            while queue and len(pending) < limit:
                spec = queue.pop()
                pending[remote.remote(runner, spec)] = spec
            ready, _ = ray.wait(list(pending), num_returns=1)
            spec = pending.pop(ready[0])
            try:
                record = ray.get(ready[0])
            except ray.exceptions.RayError as exc:  # the worker died, after Ray's retries
                record = _record(spec, None, f"{type(exc).__name__}: {exc}", None)
            yield record
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


# --------------------------------------------------------------------------- the bench


@dataclass
class BenchResult:
    """A bench run: its config, every finished trial, the aggregates, the files written.

    Attributes:
        config: the bench.
        trials: finished trial records in plan order (see :func:`run_bench`).
        aggregates: :func:`aggregate` of ``trials``.
        resumed: trials read back from an earlier ``bench.json``.
        ran: trials run by this call.
        files: ``{"bench": path, "comparison": path}`` of what was written.
    """

    config: BenchConfig
    trials: list[dict[str, Any]]
    aggregates: dict[str, dict[str, Any]]
    resumed: int = 0
    ran: int = 0
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Whether every planned trial finished."""
        return len(self.trials) == self.config.trials * len(self.config.labels)


def run_bench(
    config: BenchConfig, progress: bool = True, runner: TrialRunner = run_trial
) -> BenchResult:
    """Run every trial of ``config`` not already in ``out_dir/bench.json``.

    Writes ``bench.json`` before the first trial and after each finished one
    (atomically), and ``comparison.png`` when the plan is complete.
    Interrupting it (``KeyboardInterrupt``) leaves the last ``bench.json``
    and re-raises; calling it again resumes.

    Args:
        config: the bench.
        progress: show a progress bar on stderr.
        runner: runs one trial (default :func:`run_trial`); it must be
            picklable (a module-level function) for the worker processes.

    Raises:
        ConfigError: bad overrides, or ``bench.json`` holds another bench.
        BenchInterruptedError: a worker process died.
        NotAvailableError: ``executor="ray"`` without Ray installed.
    """
    import tempfile

    with contextlib.ExitStack() as stack:
        rows = None
        if config.policies:  # their files: in the output, or for this call only
            folder = (
                Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="handoverkit-")))
                if config.out_dir is None
                else Path(config.out_dir) / "policies"
            )
            rows = _policy_rows(config, folder)
        if config.out_dir is not None:
            (Path(config.out_dir) / RECORDED_TRIALS).mkdir(parents=True, exist_ok=True)
        return _run_plan(config, plan(config, rows=rows), progress, runner)


def _run_plan(
    config: BenchConfig, specs: list[TrialSpec], progress: bool, runner: TrialRunner
) -> BenchResult:
    from handoverkit.runner import write_json_atomic

    path = None
    done: dict[tuple[str, int], dict[str, Any]] = {}
    if config.out_dir is not None:
        out_dir = Path(config.out_dir)
        if out_dir.exists() and not out_dir.is_dir():
            raise MissingFileError(f"output {str(out_dir)!r} exists and is not a folder")
        out_dir.mkdir(parents=True, exist_ok=True)
        path = out_dir / BENCH_FILE
        if path.exists():
            done = _resume(path, config, specs)
        write_json_atomic(_document(config, specs, done), path)
    resumed = len(done)
    todo = [s for s in specs if (s.label, s.index) not in done]
    bar = None
    if progress and todo:
        from handoverkit.progress import SimProgress

        bar = SimProgress(len(specs), description=f"bench {config.scenario}", unit="trials")
        bar.update(resumed)
    records = _execute(config, todo, runner)
    try:
        for record in records:
            done[_key(record)] = record
            if path is not None:
                write_json_atomic(_document(config, specs, done), path)
            if bar is not None:
                bar.update(1)
    finally:
        records.close()  # on an interrupt: stops the workers
        if bar is not None:
            bar.close()
    doc = _document(config, specs, done)
    result = BenchResult(
        config=config,
        trials=doc["trials"],
        aggregates=doc["aggregates"],
        resumed=resumed,
        ran=len(done) - resumed,
    )
    if path is not None:
        result.files["bench"] = path
        result.files["comparison"] = plot_comparison(
            doc["aggregates"], path.parent / COMPARISON_FILE, records=doc["trials"],
            title=_figure_title(config),
        )  # fmt: skip
        result.files.update(_recorded_figures(config, specs, path.parent))
    return result


def _recorded_figures(
    config: BenchConfig, specs: Sequence[TrialSpec], out_dir: Path
) -> dict[str, Path]:
    """From the recorded first trial of each row: its timeline (like seed 000 Fig. 10,
    ``timeline_<row>.png``) and, for a policy bench, seed 001 Fig. 5 and Fig. 7."""
    from handoverkit.plots import plot_timeline
    from handoverkit.recording import read_trial

    trials = {
        s.label: read_trial(s.record_path)
        for s in specs
        if s.record_path is not None and Path(s.record_path).is_file()
    }
    files = {
        f"timeline_{label}": plot_timeline(trial, out_dir / f"timeline_{label}.png")
        for label, trial in trials.items()
    }
    if config.policies and trials:
        from handoverkit.learning.compare import plot_external_force, plot_hand_x

        files["hand_x"] = plot_hand_x(trials, out_dir / "hand_x.png")
        files["external_force"] = plot_external_force(trials, out_dir / "external_force.png")
    return files


def _figure_title(config: BenchConfig) -> str:
    return (
        f"{config.scenario}: {config.trials} trials per controller (bench seed {config.seed}); "
        "successful trials, mean \u00b1 1 s.d."
    )


# --------------------------------------------------------------------------- outputs


def plot_comparison(
    aggregates: Mapping[str, Mapping[str, Any]],
    path: str | os.PathLike[str],
    *,
    records: Sequence[Mapping[str, Any]] = (),
    metrics: Sequence[tuple[str, str]] = TABLE_METRICS,
    title: str = "",
    dpi: int = 150,
) -> Path:
    """Bars with error bars per metric and controller, like seed 000 Fig. 11.

    One panel per metric: a bar per controller at the mean over successful
    trials, an error bar of one sample standard deviation, every trial's
    value as a dot, and ``n`` under the bar. A last panel shows the success
    rate with its 95 % Wilson interval.

    Args:
        aggregates: :func:`aggregate` output.
        path: output ``.png`` (its folder must exist); written atomically.
        records: the trial records, for the dots (optional).
        metrics: ``(key, label)`` of the panels.
        title: the figure's title.
        dpi: resolution; 150 for reports, 300 for print.

    Returns:
        The path written.

    Raises:
        ConfigError: ``dpi`` not in ``[50, 600]``.
        MissingFileError: the output folder does not exist.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from handoverkit.recording import atomic_write

    if not (_is_int(dpi) and 50 <= dpi <= 600):
        raise ConfigError(f"plot_comparison: dpi: expected an integer in [50, 600], got {dpi!r}")
    names = list(aggregates)
    colors = [f"C{i % 10}" for i in range(len(names))]
    n_panels = len(metrics) + 1
    n_cols = min(3, n_panels)
    n_rows = -(-n_panels // n_cols)
    width = max(2.2, 0.9 + 0.75 * len(names))
    fig = Figure(figsize=(width * n_cols, 2.9 * n_rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, squeeze=False).ravel()
    x = np.arange(len(names))
    jitter = np.random.default_rng(0)
    for ax, (key, label) in zip(axes, metrics, strict=False):
        for i, name in enumerate(names):
            stats = aggregates[name]["metrics"].get(key) or summary_stats([])
            if stats["n"]:
                ax.bar(i, stats["mean"], 0.6, color=colors[i], alpha=0.55)
                ax.errorbar(i, stats["mean"], yerr=stats["std"] or 0.0, color="k", capsize=4)
            values = [
                r["metrics"][key]
                for r in records
                if _label(r) == name and r["status"] == "ok"
                and r["metrics"].get("success") is True and _is_number(r["metrics"].get(key))
            ]  # fmt: skip
            if values:
                dx = jitter.uniform(-0.18, 0.18, len(values))
                ax.scatter(i + dx, values, s=6, color="k", alpha=0.35, lw=0, zorder=3)
            ax.annotate(
                f"n={stats['n']}", (i, 0), xytext=(0, 2), textcoords="offset points",
                ha="center", va="bottom", fontsize=7,
            )  # fmt: skip
        ax.set_title(label, fontsize=9)
        _controller_axis(ax, x, names)
    ax = axes[len(metrics)]
    for i, name in enumerate(names):
        agg = aggregates[name]
        rate, ci = agg["success_rate"], agg["success_rate_ci95"]
        if rate is None:
            continue
        ax.bar(i, 100 * rate, 0.6, color=colors[i], alpha=0.55)
        ax.errorbar(
            i, 100 * rate, yerr=[[100 * (rate - ci[0])], [100 * (ci[1] - rate)]],
            color="k", capsize=4,
        )  # fmt: skip
        ax.annotate(
            f"{agg['successes']}/{agg['trials']}", (i, 0), xytext=(0, 2),
            textcoords="offset points", ha="center", va="bottom", fontsize=7,
        )  # fmt: skip
    ax.set_ylim(0, 105)
    ax.set_title("success rate, % (95 % CI)", fontsize=9)
    _controller_axis(ax, x, names)
    for extra in axes[n_panels:]:
        extra.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=9)
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)


def _controller_axis(ax: Any, x: np.ndarray, names: Sequence[str]) -> None:
    ax.set_xticks(x, names, fontsize=8)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.tick_params(axis="y", labelsize=7)
    ax.grid(axis="y", lw=0.4, alpha=0.5)


def summary_tables(result: BenchResult) -> list[Any]:
    """One rich table per controller: success, failures by kind, the :data:`TABLE_METRICS`."""
    from rich.table import Table

    tables = []
    for name, agg in result.aggregates.items():
        rate = agg["success_rate"]
        rate_text = "-" if rate is None else f"{100 * rate:.1f} %"
        failures = ", ".join(f"{k} {v}" for k, v in agg["failures"].items())
        table = Table(
            title=(
                f"bench {result.config.scenario} | {name}: {agg['successes']}/{agg['trials']} "
                f"succeeded ({rate_text})"
            ),
            caption=f"failures: {failures}; statistics over successful trials",
            header_style="bold",
        )
        table.add_column("metric")
        for col in ("n", "mean", "std", "median"):
            table.add_column(col, justify="right")
        for key, label in TABLE_METRICS:
            stats = agg["metrics"].get(key) or summary_stats([])
            cells = [_cell(stats[c]) for c in ("mean", "std", "median")]
            table.add_row(label, str(stats["n"]), *cells)
        tables.append(table)
    return tables


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


__all__ = [
    "BENCH_FORMAT",
    "EXECUTORS",
    "NO_CONTROLLER",
    "TABLE_METRICS",
    "BenchConfig",
    "BenchInterruptedError",
    "BenchResult",
    "TrialRunner",
    "TrialSpec",
    "aggregate",
    "config_hash",
    "effective_overrides",
    "load_bench",
    "plan",
    "plot_comparison",
    "run_bench",
    "run_trial",
    "summary_stats",
    "summary_tables",
    "trial_seed",
    "wilson_interval",
]
