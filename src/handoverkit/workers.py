"""Many simulated trials: the seeds, the identity and the worker processes of a batch.

Shared by the bench (:mod:`handoverkit.bench`), the demonstration recorder
(:mod:`handoverkit.learning.demos`) and the learning's roll-outs
(:mod:`handoverkit.learning.handover`).

Seeds: trial ``i`` of a batch with seed ``S`` has seed :func:`trial_seed`
``(S, i)`` (:data:`SEED_RULE`), so a batch's trials are independent of how
many there are; :func:`config_hash` names the configuration a batch's
trials ran with, so a resumed batch never mixes in another's.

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
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

__all__ = [
    "SEED_RULE",
    "WORKER_ENV",
    "config_hash",
    "deep_merge",
    "init_worker",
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
