"""The switch for compiled kernels in the 1 kHz loop.

Each piece of per-tick numerics that measurably limits the simulation's
real-time factor (the impedance law, the contact bookkeeping, the simulated
person's arm, the estimators, the DMP step and LWR profiles of seed 001, the
GMR sums and the whole tick of seed 000's coupled dynamical systems) keeps its
numpy (or Python float) implementation as the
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

How a kernel takes its inputs: a few packed vectors and one table of
offsets, never dozens of arrays and scalars. A module-level :class:`Layout`
names the fields of each vector (``J`` of shape ``(6, n)`` at the start of
the state vector, ``zeta`` in the parameter vector...); Python builds the
offsets from it (:meth:`Layout.offsets`) and the kernel reads
``vec[at[F] + k]`` with ``F = LAYOUT.index("name")`` a module constant.
:class:`Packer` fills one such vector from the caller's arrays, and is the
one place that reuses a buffer when the same arrays come back: arrays that
are views of one buffer (``Arm.read_state``'s) are handed over as that
buffer, with no copy.
"""

from __future__ import annotations

import math
import operator
import os
import time
from collections.abc import Callable, Collection, Sequence
from types import ModuleType
from typing import Any, TypeVar

import numpy as np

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


# --------------------------------------------------------------------------- packed inputs

Shape = tuple[int | str, ...]
"""A field's shape: ints and size symbols (``"n"``) resolved per instance; ``()`` a scalar."""


class Layout:
    """The packed vectors of one kernel: each an ordered list of named fields.

    One description serves both sides. Python builds the table of offsets
    ``at`` (one entry per field, in the order given, all vectors together)
    with :meth:`offsets`, and reads or fills fields with :meth:`views`; the
    kernel reads field ``F`` of its vector at ``vec[at[F] + k]``, the ``k``-th
    number of that field in C order, with ``F = LAYOUT.index("name")`` a
    module-level constant. An entry ``at[F] = -1`` means the field is absent
    (an optional input given as ``None``).

    Example::

        LAYOUT = Layout(
            state=(("J", (6, "n")), ("twist", (6,))),
            params=(("zeta", ()), ("kv", (6,))),
        )
        at = LAYOUT.offsets(n=7)  # [0, 42, 0, 1]
        LAYOUT.size("state", n=7)  # 48

    Args:
        vectors: for each vector, its ``(name, shape)`` fields in order; names
            are unique across all vectors.

    Raises:
        ValueError: a repeated field name.
    """

    def __init__(self, **vectors: Sequence[tuple[str, Shape]]) -> None:
        self.vectors: tuple[str, ...] = tuple(vectors)
        fields = [(vec, name, tuple(shape)) for vec, fs in vectors.items() for name, shape in fs]
        self.names: tuple[str, ...] = tuple(name for _, name, _ in fields)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"Layout: field names repeat: {self.names}")
        self._vector_of = tuple(vec for vec, _, _ in fields)
        self._shapes = tuple(shape for _, _, shape in fields)
        self._index = {name: i for i, name in enumerate(self.names)}

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of field ``name`` in the offsets table."""
        return self._index[name]

    def fields(self, vector: str) -> tuple[str, ...]:
        """The names of one vector's fields, in order."""
        return tuple(n for n, v in zip(self.names, self._vector_of, strict=True) if v == vector)

    def shape(self, name: str, **sizes: int) -> tuple[int, ...]:
        """Shape of field ``name`` with the size symbols resolved."""
        return tuple(
            d if isinstance(d, int) else int(sizes[d]) for d in self._shapes[self._index[name]]
        )

    def size(self, vector: str, **sizes: int) -> int:
        """Length of ``vector`` with its fields packed one after another."""
        return sum(math.prod(self.shape(n, **sizes)) for n in self.fields(vector))

    def offsets(self, **sizes: int) -> np.ndarray:
        """The table ``at`` (int64, one entry per field) of every vector packed in order."""
        at = np.zeros(len(self.names), dtype=np.int64)
        start = dict.fromkeys(self.vectors, 0)
        for i, (name, vec) in enumerate(zip(self.names, self._vector_of, strict=True)):
            at[i] = start[vec]
            start[vec] += math.prod(self.shape(name, **sizes))
        return at

    def views(
        self, vector: str, vec: np.ndarray, at: np.ndarray, **sizes: int
    ) -> dict[str, np.ndarray]:
        """Each present field of ``vector`` as a view of ``vec`` with its shape."""
        out = {}
        for name in self.fields(vector):
            o = int(at[self._index[name]])
            if o >= 0:
                shape = self.shape(name, **sizes)
                out[name] = vec[o : o + math.prod(shape)].reshape(shape)
        return out


class Packer:
    """Hands a kernel one vector of a :class:`Layout` holding the caller's arrays.

    :meth:`pack` takes the arrays of the vector's fields (float64, each of
    its field's shape, ``None`` for an absent one) and returns the vector to
    pass, having written where each array sits into the offsets table ``at``
    (the kernel's, shared). Two cases:

    * every array given is a C-contiguous view of one C-contiguous float64
      buffer (the arrays of :meth:`handoverkit.sim.arm.Arm.read_state` are
      views of its state buffer): that buffer is the vector, with the offsets
      of the views in it; nothing is copied;
    * otherwise the arrays are copied into the packer's own vector, at the
      layout's offsets, on every call.

    The same array objects as on the last call (the usual case in a 1 kHz
    loop) are recognised by identity and get the same vector without a look
    at them; in the second case their values are copied again. An array
    reshaped or resized in place is not noticed.

    Args:
        layout: the kernel's layout.
        vector: which of its vectors this packer fills.
        at: the kernel's offsets table (``layout.offsets(...)``), written in place.
        optional: the fields that may be ``None`` (offset -1).
        sizes: the size symbols of the layout's shapes (``n=7``).
    """

    def __init__(
        self,
        layout: Layout,
        vector: str,
        at: np.ndarray,
        optional: Collection[str] = (),
        **sizes: int,
    ) -> None:
        names = layout.fields(vector)
        self._required = tuple(n not in optional for n in names)
        self._slots = tuple(layout.index(n) for n in names)
        self._shapes = tuple(layout.shape(n, **sizes) for n in names)
        self._at = at
        canonical = layout.offsets(**sizes)
        self._own = np.zeros(layout.size(vector, **sizes))
        self._own_at = tuple(int(canonical[i]) for i in self._slots)
        self._own_views = tuple(
            self._own[o : o + math.prod(s)].reshape(s)
            for o, s in zip(self._own_at, self._shapes, strict=True)
        )
        self._last: tuple[np.ndarray | None, ...] = ()
        self._vector = self._own
        self._copy = True
        self._offsets: tuple[int, ...] = ()

    def pack(self, arrays: Sequence[np.ndarray | None]) -> np.ndarray | None:
        """The vector holding ``arrays`` (offsets written to ``at``), or ``None``.

        ``None`` (nothing written) when an array is not a float64 ``ndarray`` of
        its field's shape, or a required one is ``None``; the caller then runs
        its reference.
        """
        if len(arrays) == len(self._last) and all(map(operator.is_, arrays, self._last)):
            if self._copy:
                self._fill(arrays)
            return self._vector
        return self._take(tuple(arrays))

    def _fill(self, arrays: Sequence[np.ndarray | None]) -> None:
        for dst, a in zip(self._own_views, arrays, strict=True):
            if a is not None:
                dst[...] = a

    def _take(self, arrays: tuple[np.ndarray | None, ...]) -> np.ndarray | None:
        """New arrays: check them, find a buffer they share, or fall back to copies."""
        if len(arrays) != len(self._shapes):
            return None
        for a, shape, required in zip(arrays, self._shapes, self._required, strict=True):
            if a is None:
                if required:
                    return None
            elif not (type(a) is np.ndarray and a.dtype == np.float64 and a.shape == shape):
                return None
        shared = _shared_buffer(arrays)
        if shared is None:
            self._vector, self._copy = self._own, True
            offsets = tuple(
                -1 if a is None else o for a, o in zip(arrays, self._own_at, strict=True)
            )
            self._fill(arrays)
        else:
            self._vector, offsets = shared
            self._copy = False
        if offsets != self._offsets:
            for slot, o in zip(self._slots, offsets, strict=True):
                self._at[slot] = o
            self._offsets = offsets
        self._last = arrays
        return self._vector


def _shared_buffer(
    arrays: Sequence[np.ndarray | None],
) -> tuple[np.ndarray, tuple[int, ...]] | None:
    """The one C-contiguous float64 buffer all ``arrays`` view, as a vector, and their offsets.

    ``None`` unless every present array is C-contiguous, 8-byte aligned and
    lies inside the same owning array (found through ``.base``).
    """
    root: np.ndarray | None = None
    for a in arrays:
        if a is None:
            continue
        r = a
        while isinstance(r.base, np.ndarray):
            r = r.base
        if root is None:
            root = r
        elif r is not root:
            return None
    if root is None or root.dtype != np.float64 or not root.flags.c_contiguous:
        return None
    lo = int(root.__array_interface__["data"][0])
    hi = lo + root.nbytes
    offsets = []
    for a in arrays:
        if a is None:
            offsets.append(-1)
            continue
        addr = int(a.__array_interface__["data"][0])
        if not a.flags.c_contiguous or (addr - lo) % 8 or addr < lo or addr + a.nbytes > hi:
            return None
        offsets.append((addr - lo) // 8)
    return root.reshape(-1), tuple(offsets)
