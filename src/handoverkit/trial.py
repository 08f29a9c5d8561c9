"""A finished (or running) trial: every signal of every tick, by topic.

A :class:`Trial` is what the world loop fills and what metrics, plots and the
recorder read. Each topic is a time series: stamps ``(n,)`` in seconds and
values ``(n, k)`` (scalars are stored as ``(n, 1)``; text topics such as a
controller phase hold Python strings).

Topic names (the recorder maps them 1:1 onto MCAP channels):

========================================  ====  ===================================
topic                                     k     meaning
========================================  ====  ===================================
``/truth/object/pose``                    7     object CoM position, quaternion
``/truth/object/twist``                   6     object CoM twist ``[v; omega]``
``/truth/object/accel``                   6     object CoM acceleration
``/truth/<role>/wrench``                  6     wrench the party's hand applies
                                                on the object, about its CoM
``/truth/<role>/contact``                 1     1 while the hand touches it
``/truth/<role>/object_in_hand``          3     object CoM in the hand frame, m
``/truth/ground/contact``                 1     object touches anything else
``/truth/collision``                      1     the parties' bodies touch
``/<role>/ee/pose``                       7     end-effector pose
``/<role>/ee/twist``                      6     end-effector twist
``/<role>/ft/wrench``                     6     raw F/T reading (sensor frame)
``/<role>/joint/position``                n_j   joint angles (robots)
``/<role>/joint/effort``                  n_j   commanded joint torques
``/<role>/grip/force_cmd``                1     commanded grip force, N
``/<role>/grip/force_accepted``           1     the command the gripper holds
                                                (50 Hz, robots), N
``/<role>/finger/wrench``                 6 n   tactile pad wrenches, pad
                                                frames (robots), N and N m
``/<role>/grip/force``                    1     sensed grip (mean pad normal), N
``/<role>/grip/width``                    1     hand opening, m
``/<role>/cmd/pose``                      7     commanded target pose
``/<role>/cmd/twist``                     6     commanded twist
``/<role>/phase``                         str   controller phase name
``/<role>/signal/<name>``                 1     estimator output (``alpha_hat``)
``/<role>/step_us``                       1     wall time of ``Party.step``, us
========================================  ====  ===================================

``<role>`` is ``giver`` or ``receiver``; :attr:`Trial.meta` says which party
is the robot (``meta["robot_role"]``) and holds the seed, scenario,
controller and object names, the object mass and the run's wall time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from handoverkit.errors import InputError


@dataclass
class Series:
    """One topic's samples: ``t`` ``(n,)`` in s, ``values`` ``(n, k)`` or a list of str."""

    t: np.ndarray
    values: Any

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class Trial:
    """Every recorded signal of one trial, plus its metadata.

    Append with :meth:`add` during a run (amortised O(1) lists); read with
    :meth:`series` (arrays are built once and cached until the next add).
    """

    meta: dict[str, Any] = field(default_factory=dict)
    _t: dict[str, list[float]] = field(default_factory=dict, repr=False)
    _v: dict[str, list[Any]] = field(default_factory=dict, repr=False)
    _cache: dict[str, Series] = field(default_factory=dict, repr=False)

    def add(self, topic: str, t_s: float, value: Any) -> None:
        """Append one sample of ``topic`` at time ``t_s``.

        ``value`` is a float, an array-like (copied) or, for text topics, a str.
        """
        ts = self._t.get(topic)
        if ts is None:
            ts = self._t[topic] = []
            self._v[topic] = []
        elif topic in self._cache:
            # A topic set as whole arrays: back to lists before appending.
            s = self._cache.pop(topic)
            ts[:] = list(s.t)
            self._v[topic] = list(s.values)
        ts.append(float(t_s))
        if isinstance(value, str):
            self._v[topic].append(value)
        else:
            self._v[topic].append(np.array(value, dtype=float, copy=True).reshape(-1))
        self._cache.pop(topic, None)

    def set_series(self, topic: str, t: np.ndarray, values: Any) -> None:
        """Replace ``topic`` with whole arrays (used by the world, readers and tests).

        Raises:
            InputError: stamps and values differ in length.
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        vals: Any
        if isinstance(values, list | tuple) and values and isinstance(values[0], str):
            vals = list(values)
            n = len(vals)
        else:
            vals = np.asarray(values, dtype=float)
            if vals.ndim == 1:
                vals = vals[:, None]
            n = vals.shape[0]
        if n != t.shape[0]:
            raise InputError(f"Trial.set_series({topic!r}): {t.shape[0]} stamps but {n} values")
        # Stored as arrays; :meth:`add` converts back to lists if it ever appends.
        self._t[topic] = []
        self._v[topic] = []
        self._cache[topic] = Series(t=t, values=vals)

    def remove(self, topic: str) -> None:
        """Drop ``topic`` (no error if it is absent)."""
        self._t.pop(topic, None)
        self._v.pop(topic, None)
        self._cache.pop(topic, None)

    @property
    def topics(self) -> list[str]:
        """All topic names, sorted."""
        return sorted(self._t)

    def __contains__(self, topic: str) -> bool:
        return topic in self._t

    def series(self, topic: str) -> Series:
        """Return ``topic`` as arrays; raises :class:`InputError` if it was never recorded."""
        cached = self._cache.get(topic)
        if cached is not None:
            return cached
        if topic not in self._t:
            raise InputError(f"Trial has no topic {topic!r}; it has {self.topics}")
        t = np.asarray(self._t[topic], dtype=float)
        raw = self._v[topic]
        values: Any
        if raw and isinstance(raw[0], str):
            values = list(raw)
        else:
            values = np.vstack(raw) if raw else np.zeros((0, 1))
        s = Series(t=t, values=values)
        self._cache[topic] = s
        return s

    def values(self, topic: str) -> np.ndarray:
        """Shortcut for ``series(topic).values`` as an array ``(n, k)``."""
        return np.asarray(self.series(topic).values)

    def scalar(self, topic: str) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(t, v)`` of a scalar topic with ``v`` of shape ``(n,)``."""
        s = self.series(topic)
        return s.t, np.asarray(s.values, dtype=float)[:, 0]
