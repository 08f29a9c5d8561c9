"""Worker processes for many simulated trials: the bench's and the learning's process pools.

Workers start with the ``spawn`` method (numba and MuJoCo are not fork-safe),
one BLAS thread each (:data:`WORKER_ENV`: threaded BLAS on small matrices is
slower, and the pool already uses every core), and leave Ctrl-C to the
parent, which stops the pool and keeps what has finished.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

__all__ = ["WORKER_ENV", "init_worker", "worker_env"]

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
