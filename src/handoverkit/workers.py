"""Many simulated trials: the seeds, the identity and the worker processes of a batch.

Shared by the bench (:mod:`handoverkit.bench`), the demonstration recorder
(:mod:`handoverkit.learning.demos`) and the learning's roll-outs
(:mod:`handoverkit.learning.handover`).

Seeds: trial ``i`` of a batch with seed ``S`` has seed :func:`trial_seed`
``(S, i)`` (:data:`SEED_RULE`), so a batch's trials are independent of how
many there are; :func:`config_hash` names the configuration a batch's
trials ran with, so a resumed batch never mixes in another's.

Scripts that run a list of trials and keep one JSON line per finished trial
(``benchmarks/``) use :func:`read_jsonl` and :func:`run_jsonl`: a run that
is killed leaves every finished line, at most one torn last line that the
next run drops, and the next run does only what is missing.

Workers start with the ``spawn`` method (numba and MuJoCo are not fork-safe),
one BLAS thread each (:data:`WORKER_ENV`: threaded BLAS on small matrices is
slower, and the pool already uses every core), and leave Ctrl-C to the
parent, which stops the pool and keeps what has finished.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "SEED_RULE",
    "WORKER_ENV",
    "config_hash",
    "deep_merge",
    "init_worker",
    "read_jsonl",
    "run_jsonl",
    "trial_seed",
    "worker_env",
]

SEED_RULE = "numpy.random.SeedSequence(bench_seed, spawn_key=(index,)).generate_state(1)[0]"
"""How a trial's seed derives from the batch's seed and the trial's index (recorded with it)."""

WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
"""The environment of every worker process."""


def init_worker() -> None:
    """A pool's initializer: ignore Ctrl-C (the parent stops the pool and keeps the results)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def worker_env() -> Iterator[None]:
    """:data:`WORKER_ENV` for the worker processes started inside (restored after)."""
    old = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def trial_seed(seed: int, index: int) -> int:
    """The seed of trial ``index`` of a batch with seed ``seed`` (see :data:`SEED_RULE`).

    The same for every controller, independent of the number of trials, and
    equal to ``SeedSequence(seed).spawn(n)[index]``'s first 32-bit word, so
    batches with different seeds do not share trials.
    """
    seq = np.random.SeedSequence(int(seed), spawn_key=(int(index),))
    return int(seq.generate_state(1, dtype=np.uint32)[0])


def config_hash(overrides: Mapping[str, Any]) -> str:
    """A short hash (16 hex digits) of the overrides as canonical JSON."""
    text = json.dumps(overrides, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def deep_merge(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` on top, nested tables merged key by key."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def read_jsonl(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a JSON-lines file (none if it does not exist).

    A last line that does not parse is a write the previous run did not
    finish and is dropped (the file is rewritten without it); a bad line
    before the last is a damaged file.

    Raises:
        FileFormatError: a line other than the last is not a JSON object.
    """
    from handoverkit.errors import FileFormatError

    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()
    rows: list[dict[str, Any]] = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            row = None
        if not isinstance(row, dict):
            if i == len(lines) - 1:  # torn by an interrupted write: drop it
                path.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
                break
            raise FileFormatError(f"{path}: line {i + 1} is not a JSON object")
        rows.append(row)
    return rows


def run_jsonl(
    path: str | os.PathLike[str],
    fn: Callable[[Any], dict[str, Any]],
    jobs: Iterable[Any],
    *,
    workers: int,
    description: str = "trials",
) -> list[dict[str, Any]]:
    """Run ``fn`` on every job on a process pool, appending each result as a line.

    Each row is written and flushed as it finishes, with a progress bar;
    ``fn`` must be importable by the workers (a module-level function).

    Returns:
        The new rows, in the order of ``jobs``.
    """
    from concurrent.futures import ProcessPoolExecutor

    from handoverkit.progress import SimProgress

    jobs = list(jobs)
    rows: list[dict[str, Any]] = []
    if not jobs:
        return rows
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    bar = SimProgress(len(jobs), description=description, unit="trials")
    try:
        with ProcessPoolExecutor(workers) as pool, path.open("a", encoding="utf-8") as fh:
            for row in pool.map(fn, jobs):
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                rows.append(row)
                bar.update(1)
    finally:
        bar.close()
    return rows
