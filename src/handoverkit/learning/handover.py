"""Learning seed 001's robot-to-robot handover: the 41-number policy improved by PI^BB.

:func:`learn` runs seed 001's procedure (sections 2.3, 3.2, 4) end to end:

1. the demonstration: :func:`~handoverkit.learning.policy.demonstration_trial`
   (``r2r-demo`` with the hammer), fitted into the initial policy
   (:func:`~handoverkit.learning.policy.policy_from_demonstration`), and the
   references of the cost that score it at 1
   (:func:`~handoverkit.learning.cost.references_from_demonstration`);
2. exploration around the policy vector inside the box of
   :func:`~handoverkit.learning.policy.policy_bounds` (eq. 17), with the
   strategy's timing rule applied to every sample as it is drawn (S1: ``t_g
   >= t_r + 0.5`` s; S2: none);
3. every roll-out is a simulated ``r2r`` trial run by ``dmp-policy``, scored
   by eq. 18; the K roll-outs of an update run in parallel on a local process
   pool (one worker per core by default) or on Ray (:func:`rollout_map`);
4. PI^BB (:func:`~handoverkit.learning.pibb.minimize`, K = 12, mu = 2,
   N_max = 20, gamma = 0.8) until the costs of an update span less than
   0.03 (seed 001 footnote 3) or N_max; CMA-ES at the same budget is the
   alternative (``optimiser="cmaes"``; there the timing rule is applied when
   a sample is evaluated, since CMA-ES must be told the samples it drew).

Outputs in ``out_dir``: ``checkpoint.json`` after every update (an
interrupted run resumes from it: the same command again), ``policy.json``
(the best roll-out's policy) and ``policy_mean.json`` (the final mean),
``demo_policy.json``, ``references.json``, ``learning.json`` (per update:
the costs, the best roll-out's terms, success, t_r, t_g, s_f) and
``learning.png`` (the learning curve).

The initial exploration is ``sigma_fraction`` (0.1) of each parameter's box
width: this implementation's choice, the seed does not state its ``Sigma_eps``.

**Where the hands' times are searched.** A policy's ``t_r`` and ``t_g`` are
seconds after "go" (:mod:`handoverkit.controllers.dmp_policy`). The search
runs them in *demonstration time*, ``t s_f`` (the point of the path at which
a hand acts), and decodes ``t = t_demo / s_f``: in wall-clock seconds a
faster motion needs ``s_f``, ``t_r`` and ``t_g`` to change together, a
direction a diagonal exploration finds slowly (measured, wall-clock search:
S1 in 20 updates reached ``s_f`` 1.11 and ``t_g`` 7.35 s). The box of the
search is :func:`~handoverkit.learning.policy.policy_bounds`' (its time range
is the demonstration's), and S1 reads ``t_g - t_r >= 0.5`` s in wall-clock
seconds there: ``t_g' >= t_r' + 0.5 s_f``.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from handoverkit.errors import ConfigError

__all__ = ["EXECUTORS", "LearnConfig", "LearnResult", "learn", "rollout", "rollout_map"]

_TERMS = ("failure", "speed", "time", "wrench", "torque")  # eq. 18's, in order
_FAILED_COST = 2.0  # a roll-out that raised: worse than any failed handover (<= ~1.4)


@dataclass(frozen=True)
class LearnConfig:
    """What one learning run does (module docstring).

    Attributes:
        strategy: ``"S1"`` or ``"S2"`` (seed 001 sec. 3.2).
        optimiser: ``"pibb"`` (seed 001) or ``"cmaes"``.
        seed: seeds the demonstration's world, every roll-out's world and the
            optimiser's draws.
        object: the object handed over (seed 001: the 0.3 kg hammer).
        workers: roll-outs run in parallel; ``None``: one per CPU.
        executor: ``"process"`` (a local pool) or ``"ray"`` (:func:`rollout_map`).
        max_updates: ``N_max`` (Table 1: 20).
        n_rollouts: ``K`` (Table 1: 12).
        n_reused: ``mu`` (Table 1: 2).
        sigma_fraction: initial exploration std per parameter over its box width.
        timeout_s: a roll-out's trial ends unfinished after this long, s.
    """

    strategy: str = "S1"
    optimiser: str = "pibb"
    seed: int = 0
    object: str = "hammer"
    workers: int | None = None
    executor: str = "process"
    max_updates: int = 20
    n_rollouts: int = 12
    n_reused: int = 2
    sigma_fraction: float = 0.1
    timeout_s: float = 12.0

    def __post_init__(self) -> None:
        if self.strategy not in ("S1", "S2"):
            raise ConfigError(f"strategy: expected 'S1' or 'S2', got {self.strategy!r}")
        if self.executor not in EXECUTORS:
            raise ConfigError(
                f"executor: unknown {self.executor!r}; valid executors are {list(EXECUTORS)}"
            )
        if self.optimiser not in ("pibb", "cmaes"):
            raise ConfigError(f"optimiser: expected 'pibb' or 'cmaes', got {self.optimiser!r}")
        for name in ("seed", "max_updates", "n_rollouts", "n_reused"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"{name}: expected a non-negative integer, got {v!r}")
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise ConfigError(f"workers: expected an integer >= 1 or None, got {self.workers!r}")
        for name in ("sigma_fraction", "timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name}: expected a finite number > 0, got {v!r}")


@dataclass
class LearnResult:
    """What :func:`learn` found."""

    policy_path: Path
    cost_best: float
    n_updates: int
    converged: bool
    history: list[dict[str, Any]]
    files: dict[str, Path]


def rollout(job: dict[str, Any]) -> dict[str, Any]:
    """One roll-out (runs in a worker): decode ``xi``, run r2r with ``dmp-policy``, score eq. 18.

    ``job``: ``xi`` (41 numbers), ``template`` (a policy's dict), ``refs`` (the
    cost references' dict), ``seed``, ``object``, ``timeout_s``. Returns the
    cost, its weighted terms and what Table 2 reports (success, t_total,
    t_r, t_g after "go"); an exception becomes a roll-out scored
    :data:`_FAILED_COST` with its message.
    """
    from handoverkit.learning.compare import table2_metrics
    from handoverkit.learning.cost import CostReferences
    from handoverkit.learning.policy import HandoverPolicy, decode, save_policy
    from handoverkit.runner import RunOptions, run

    try:
        policy = decode(
            np.asarray(job["xi"], dtype=float), HandoverPolicy.from_dict(job["template"])
        )
        with tempfile.TemporaryDirectory(prefix="handoverkit-rollout-") as tmp:
            path = save_policy(policy, Path(tmp) / "policy.json")
            overrides = {
                "seed": int(job["seed"]),
                "controller": "dmp-policy",
                "object": job["object"],
                "timeout_s": float(job["timeout_s"]),
                "controller_params": {"policy": str(path)},
            }
            res = run(RunOptions(scenario="r2r", overrides=overrides, progress=False))
        assert res.trial is not None
        row = table2_metrics(
            res.trial, res.metrics, policy.s_f, CostReferences.from_dict(job["refs"])
        )
        return {
            "cost": row["cost_total"],
            "terms": {
                k: row[f"cost_{k}"] for k in ("failure", "speed", "time", "wrench", "torque")
            },
            "success": bool(res.metrics.get("success")),
            "failure": res.metrics.get("failure"),
            **{k: row[k] for k in ("t_total_s", "t_r_s", "t_g_s", "s_f")},
            "error": None,
        }
    except Exception as exc:  # a broken roll-out must not stop the learning
        return {"cost": _FAILED_COST, "error": f"{type(exc).__name__}: {exc}", "success": False}


EXECUTORS = ("process", "ray")
"""Where a learning update's roll-outs run: a local process pool, or a Ray cluster."""


@contextlib.contextmanager
def rollout_map(
    executor: str, workers: int
) -> Iterator[Callable[[Callable[[Any], Any], list[Any]], list[Any]]]:
    """``map(fn, jobs) -> results`` (in order) over a process pool, Ray, or this process.

    ``"process"``: a pool of ``workers`` spawned processes (one BLAS thread
    each, :mod:`handoverkit.workers`), or this process for one worker;
    ``"ray"``: one Ray task per job (``ray.init()`` unless Ray is already
    initialised: ``RAY_ADDRESS`` names a cluster), at most ``workers`` at a time.

    Raises:
        ConfigError: an unknown executor.
        NotAvailableError: ``"ray"`` without Ray installed.
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"executor: unknown {executor!r}; valid executors are {list(EXECUTORS)}")
    if executor == "ray":
        yield _ray_map(workers)
        return
    if workers <= 1:
        yield lambda fn, jobs: [fn(j) for j in jobs]
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from handoverkit.workers import init_worker, worker_env

    with worker_env():
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=init_worker,
        )
    try:
        yield lambda fn, jobs: list(pool.map(fn, jobs))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _ray_map(workers: int) -> Callable[[Callable[[Any], Any], list[Any]], list[Any]]:
    try:
        import ray
    except ImportError:
        from handoverkit.errors import NotAvailableError

        raise NotAvailableError(
            "executor 'ray' needs Ray: pip install 'handoverkit[distributed]'"
        ) from None
    from handoverkit.workers import WORKER_ENV

    if not ray.is_initialized():
        ray.init()
    remotes: dict[Any, Any] = {}

    def map_(fn: Callable[[Any], Any], jobs: list[Any]) -> list[Any]:
        if fn not in remotes:
            remotes[fn] = ray.remote(num_cpus=1, runtime_env={"env_vars": dict(WORKER_ENV)})(fn)
        remote, out = remotes[fn], [None] * len(jobs)
        pending: dict[Any, int] = {}
        queue = list(enumerate(jobs))[::-1]
        while queue or pending:
            while queue and len(pending) < max(1, workers):
                i, job = queue.pop()
                pending[remote.remote(job)] = i
            ready, _ = ray.wait(list(pending), num_returns=1)
            out[pending.pop(ready[0])] = ray.get(ready[0])
        return out

    return map_


def _time_indices() -> tuple[int, int, int]:
    from handoverkit.learning.policy import PARAM_INDEX

    return PARAM_INDEX["t_r_s"], PARAM_INDEX["t_g_s"], PARAM_INDEX["s_f"]


def _to_search(xi: np.ndarray) -> np.ndarray:
    """A policy vector with its hand times in demonstration time, ``t s_f`` (module docstring)."""
    i_r, i_g, i_s = _time_indices()
    z = np.array(xi, dtype=float)
    z[i_r] *= z[i_s]
    z[i_g] *= z[i_s]
    return z


def _to_policy(z: np.ndarray) -> np.ndarray:
    """The inverse of :func:`_to_search`: hand times back in seconds after "go"."""
    i_r, i_g, i_s = _time_indices()
    xi = np.array(z, dtype=float)
    xi[i_r] /= xi[i_s]
    xi[i_g] /= xi[i_s]
    return xi


def _search_constraint(
    strategy: str, lo: np.ndarray, hi: np.ndarray
) -> Callable[[np.ndarray], np.ndarray]:
    """The strategy's timing rule on a search vector (S1: ``t_g' >= t_r' + 0.5 s_f``)."""
    from handoverkit.learning.policy import DELTA_T_H_S, strategy_constraint

    strategy_constraint(strategy)  # validates the name
    if strategy != "S1":
        return lambda z: np.array(z, dtype=float)
    i_r, i_g, i_s = _time_indices()

    def s1(z: np.ndarray) -> np.ndarray:
        v = np.array(z, dtype=float)
        gap = DELTA_T_H_S * v[i_s]
        if v[i_g] < v[i_r] + gap:
            v[i_g] = v[i_r] + gap
            if v[i_g] > hi[i_g]:
                v[i_g] = hi[i_g]
                v[i_r] = max(v[i_g] - gap, lo[i_r])
        return v

    return s1


def _write_json(path: Path, data: Any) -> Path:
    from handoverkit.runner import write_json_atomic

    return write_json_atomic(data, path)


def learn(
    config: LearnConfig, out_dir: str | os.PathLike[str], progress: bool = True
) -> LearnResult:
    """Learn a handover policy (module docstring); resumes from ``out_dir/checkpoint.json``."""
    from handoverkit.learning.cost import references_from_demonstration
    from handoverkit.learning.pibb import PiBBConfig, minimize
    from handoverkit.learning.policy import (
        decode,
        demonstration_trial,
        encode,
        policy_bounds,
        policy_from_demonstration,
        save_policy,
    )

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demo = demonstration_trial(seed=config.seed, object=config.object)
    template = policy_from_demonstration(demo)
    refs = references_from_demonstration(demo, t_ref_s=template.t_g_s)
    files = {
        "demo_policy": save_policy(template, out / "demo_policy.json"),
        "references": _write_json(out / "references.json", refs.to_dict()),
    }
    lo, hi = policy_bounds(template)
    constraint = _search_constraint(config.strategy, lo, hi)
    x0 = constraint(_to_search(encode(template)))
    sigma0 = config.sigma_fraction * (hi - lo)
    template_dict = template.to_dict()
    job = {
        "template": template_dict,
        "refs": refs.to_dict(),
        "seed": config.seed,
        "object": config.object,
        "timeout_s": config.timeout_s,
    }
    records: list[list[dict[str, Any]]] = []
    workers = config.workers or os.cpu_count() or 1
    bar = None
    if progress:
        from handoverkit.progress import SimProgress

        bar = SimProgress(
            config.max_updates, description=f"learn r2r {config.strategy}", unit="updates"
        )

    with rollout_map(config.executor, workers) as map_:

        def evaluate(samples: list[np.ndarray]) -> list[float]:
            xs = [constraint(x) if config.optimiser == "cmaes" else x for x in samples]
            jobs = [{**job, "xi": _to_policy(x).tolist()} for x in xs]
            results = map_(rollout, jobs)
            records.append(results)
            if bar is not None:
                bar.update(1)
            return [float(r["cost"]) for r in results]

        rng = np.random.default_rng(np.random.SeedSequence(config.seed).spawn(1)[0])
        checkpoint = out / "checkpoint.json"
        if config.optimiser == "pibb":
            pcfg = PiBBConfig(
                n_rollouts=config.n_rollouts,
                n_reused=config.n_reused,
                max_updates=config.max_updates,
            )
            result = minimize(
                None, x0, sigma0, (lo, hi), rng=rng, config=pcfg, evaluate=evaluate,
                checkpoint=checkpoint, resume=True, constraint=constraint,
            )  # fmt: skip
        else:
            from handoverkit.learning.cmaes import CmaEsConfig
            from handoverkit.learning.cmaes import minimize as minimize_cmaes

            ccfg = CmaEsConfig(popsize=config.n_rollouts, max_updates=config.max_updates)
            result = minimize_cmaes(
                None, x0, sigma0, (lo, hi), rng=rng, config=ccfg, evaluate=evaluate,
                checkpoint=checkpoint, resume=True,
            )  # fmt: skip
    if bar is not None:
        bar.close()
    best = _to_policy(constraint(np.asarray(result.x_best, dtype=float)))
    mean = _to_policy(constraint(np.asarray(result.x, dtype=float)))
    files["policy"] = save_policy(decode(best, template), out / "policy.json")
    files["policy_mean"] = save_policy(decode(mean, template), out / "policy_mean.json")
    history = []
    offset = len(result.history) - len(records)  # updates replayed from the checkpoint
    for k, rec in enumerate(result.history):
        costs = [float(c) for c in rec.costs]
        entry: dict[str, Any] = {
            "update": rec.update,
            "cost_min": min(costs),
            "cost_median": float(np.median(costs)),
            "cost_max": max(costs),
            "converged": rec.converged,
        }
        new = records[k - offset] if k >= offset else None
        if new:
            i = int(np.argmin([r["cost"] for r in new]))
            entry["best_new_rollout"] = new[i]
            entry["success_rate"] = float(np.mean([bool(r.get("success")) for r in new]))
        history.append(entry)
    summary = {
        "config": asdict(config),
        "cost_best": float(result.cost_best),
        "n_updates": result.n_updates,
        "converged": bool(result.converged),
        "history": history,
    }
    files["learning"] = _write_json(out / "learning.json", summary)
    files["plot"] = _plot(history, out / "learning.png", config)
    return LearnResult(
        policy_path=files["policy"],
        cost_best=float(result.cost_best),
        n_updates=int(result.n_updates),
        converged=bool(result.converged),
        history=history,
        files=files,
    )


def _plot(history: list[dict[str, Any]], path: Path, config: LearnConfig) -> Path:
    """The learning curve: each update's lowest, median and highest roll-out cost."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from handoverkit.recording import atomic_write

    fig = Figure(figsize=(5.0, 3.2), dpi=150, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    u = [h["update"] for h in history]
    ax.fill_between(u, [h["cost_min"] for h in history], [h["cost_max"] for h in history],
                    color="C0", alpha=0.2, label="roll-outs (min-max)")  # fmt: skip
    ax.plot(u, [h["cost_median"] for h in history], color="C0", lw=1.5, label="median")
    ax.plot(u, [h["cost_min"] for h in history], color="C0", lw=0.8, ls="--", label="best")
    ax.set_xlabel("update")
    ax.set_ylabel("cost J (eq. 18)")
    ax.set_title(f"r2r {config.strategy}, {config.optimiser}, seed {config.seed}", fontsize=9)
    ax.grid(True, lw=0.4, color="0.9")
    ax.legend(fontsize=7)
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png")
    return path
