"""The switch for compiled kernels in the 1 kHz loop.

Each piece of per-tick numerics that measurably limits the simulation's
real-time factor (the impedance law, the contact bookkeeping, the simulated
person's arm, the estimators) keeps its numpy implementation as the
reference and adds a kernel compiled with numba that computes the same thing.
Equivalence tests compare the two on random and recorded inputs;
``benchmarks/bench_components.py`` prints both costs.

Which one runs:

* a class that has a kernel takes ``compiled: bool | None = None``;
  ``None`` means :data:`ENABLED`;
* :data:`ENABLED` is true when numba imports and the environment variable
  ``HANDOVERKIT_JIT`` is not ``0``.

Kernels compile on first use and are cached on disk by numba, so the first
process after an install spends a few seconds compiling and later ones load
them in milliseconds. :func:`warm_up` compiles or loads every registered
kernel at once; the world calls it before it starts its clock, so a trial's
``wall_time_s`` is the loop's steady state.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

try:  # numba is a core dependency; a platform it does not support yet still runs
    import numba as _numba_module
except ImportError as _exc:  # pragma: no cover - exercised only without numba
    _numba: ModuleType | None = None
    REASON = f"numba is not importable ({_exc}); the numpy reference runs"
else:
    _numba = _numba_module
    REASON = f"numba {_numba_module.__version__}"

ENABLED: bool = _numba is not None and os.environ.get("HANDOVERKIT_JIT", "1") != "0"
"""Whether classes with a kernel use it by default."""

if _numba is not None and not ENABLED:
    REASON = "HANDOVERKIT_JIT=0: the numpy reference runs"

_warm_ups: list[Callable[[], object]] = []


def njit(fn: F) -> F:
    """Compile ``fn`` with numba (no Python objects, cached on disk), or return it as is.

    Without numba the returned function is ``fn`` itself: correct, but slow,
    so callers pick the reference path when :func:`use_compiled` says so.
    """
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)  # a Dispatcher, called like fn


def use_compiled(compiled: bool | None) -> bool:
    """Resolve a class's ``compiled`` argument: ``None`` means :data:`ENABLED`.

    Raises:
        NotAvailableError: ``compiled=True`` without numba.
    """
    if compiled is None:
        return ENABLED
    if compiled and _numba is None:
        from handoverkit.errors import NotAvailableError

        raise NotAvailableError(f"compiled kernels requested, but {REASON}")
    return bool(compiled)


def on_warm_up(fn: Callable[[], object]) -> None:
    """Register a call that compiles (or loads) a kernel with representative arguments."""
    _warm_ups.append(fn)


def warm_up(progress: bool = False) -> float:
    """Compile or load every registered kernel now; returns the seconds it took.

    A no-op when :data:`ENABLED` is false. The first process after an install
    compiles for some 10 s; with ``progress`` a bar on stderr says so.
    """
    if not ENABLED:
        return 0.0
    t0 = time.perf_counter()
    bar = None
    if progress:
        from handoverkit.progress import SimProgress

        bar = SimProgress(
            len(_warm_ups), description="compiling kernels (cached after the first run)",
            unit="kernels",
        )  # fmt: skip
    try:
        for fn in _warm_ups:
            fn()
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return time.perf_counter() - t0
