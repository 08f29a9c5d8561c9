"""Fast per-tick recording into preallocated arrays, handed over as a Trial.

The world records some 30 signals every millisecond; appending Python lists of
small arrays would cost more than the physics. A :class:`TickRecorder` keeps

* one wide ``(n_max, K)`` array for the topics written at *every* tick
  (declared up front with :meth:`declare`; each owns a column slice of the
  row that :meth:`begin_tick` returns), and
* per-topic buffers for topics that appear later or not every tick
  (:meth:`add`), lists for named scalars such as a command's signals
  (:meth:`add_scalars`) and for text topics (:meth:`add_text`),

and :meth:`to_trial` turns them into a :class:`handoverkit.trial.Trial`.
"""

from __future__ import annotations

import numpy as np

from handoverkit.errors import InputError
from handoverkit.trial import Trial


class TickRecorder:
    """Records topics sampled at (a subset of) the physics ticks.

    Args:
        n_max: capacity in ticks.
    """

    def __init__(self, n_max: int) -> None:
        self.n_max = int(n_max)
        self._layout: dict[str, slice] = {}
        self._sparse: set[str] = set()
        self._width = 0
        self._rows: np.ndarray | None = None
        self._tick_t = np.empty(self.n_max)
        self._i = -1
        self._buf: dict[str, np.ndarray] = {}
        self._t: dict[str, np.ndarray] = {}
        self._n: dict[str, int] = {}
        self._text: dict[str, tuple[list[float], list[str]]] = {}
        self._scalars: dict[str, dict[str, tuple[list[float], list[float]]]] = {}

    @property
    def width(self) -> int:
        """Columns of one tick's row (the sum of the declared widths)."""
        return self._width

    def declare(self, topic: str, k: int, *, sparse: bool = False) -> slice:
        """Reserve ``k`` columns of every tick's row for ``topic``; returns its slice.

        Topics are laid out in the order they are declared. A ``sparse``
        topic, for a signal that exists at most ticks but not all (a sensor
        before its first sample), takes one more column in front of its
        values: the writer puts 1.0 there on ticks where the topic has a
        sample and 0.0 elsewhere, and only the ticks with 1.0 are kept.
        """
        if self._rows is not None:
            raise InputError(
                f"TickRecorder.declare({topic!r}): declare topics before the first tick"
            )
        if topic in self._layout:
            raise InputError(f"TickRecorder.declare: topic {topic!r} declared twice")
        start = self._width + (1 if sparse else 0)
        sl = slice(start, start + int(k))
        self._layout[topic] = sl
        self._width = sl.stop
        if sparse:
            self._sparse.add(topic)
        return sl

    def begin_tick(self, t_s: float) -> np.ndarray:
        """Start the next tick at ``t_s``; returns its row (NaN until written)."""
        if self._rows is None:
            self._rows = np.full((self.n_max, self._width), np.nan)
        self._i += 1
        if self._i >= self.n_max:
            raise InputError(f"TickRecorder: more than n_max = {self.n_max} ticks")
        self._tick_t[self._i] = t_s
        return self._rows[self._i]

    def add(self, topic: str, t_s: float, value: np.ndarray | float) -> None:
        """Record one sample of a topic that is not written at every tick (copied)."""
        buf = self._buf.get(topic)
        if buf is None:
            k = int(np.size(value))
            buf = self._buf[topic] = np.empty((self.n_max, k))
            self._t[topic] = np.empty(self.n_max)
            self._n[topic] = 0
        i = self._n[topic]
        if i >= self.n_max:
            return
        buf[i] = value
        self._t[topic][i] = t_s
        self._n[topic] = i + 1

    def add_scalars(self, prefix: str, t_s: float, values: dict[str, float]) -> None:
        """Record each named scalar of ``values`` as topic ``prefix + name`` (one sample each)."""
        store = self._scalars.get(prefix)
        if store is None:
            store = self._scalars[prefix] = {}
        for name, value in values.items():
            series = store.get(name)
            if series is None:
                series = store[name] = ([], [])
            series[0].append(t_s)
            series[1].append(value)

    def add_text(self, topic: str, t_s: float, text: str, *, only_changes: bool = True) -> None:
        """Record a text sample; by default only when it differs from the last one."""
        ts, vs = self._text.setdefault(topic, ([], []))
        if only_changes and vs and vs[-1] == text:
            return
        ts.append(t_s)
        vs.append(text)

    def to_trial(self, meta: dict) -> Trial:
        """All recorded topics as a :class:`Trial` with ``meta``."""
        trial = Trial(meta=dict(meta))
        n = self._i + 1
        if self._rows is not None and n > 0:
            t = self._tick_t[:n].copy()
            for topic, sl in self._layout.items():
                values = self._rows[:n, sl]
                if topic in self._sparse:
                    keep = self._rows[:n, sl.start - 1] == 1.0
                    trial.set_series(topic, t[keep], values[keep])
                else:
                    trial.set_series(topic, t, values.copy())
        for topic, buf in self._buf.items():
            k = self._n[topic]
            trial.set_series(topic, self._t[topic][:k].copy(), buf[:k].copy())
        for prefix, store in self._scalars.items():
            for name, (ts, vs) in store.items():
                trial.set_series(prefix + name, np.asarray(ts), np.asarray(vs, dtype=float))
        for topic, (t_text, texts) in self._text.items():
            if texts:
                trial.set_series(topic, np.asarray(t_text), list(texts))
        return trial
