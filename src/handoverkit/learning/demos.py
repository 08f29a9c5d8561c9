"""Handover demonstrations for seed 000's fluid controller: record, load, process (IV-A).

Seed 000 (IV) learns its coupled dynamical systems from 25 human-human
handovers of a sensorised two-handle object (0.56 kg), in both directions,
held horizontally and vertically. This module makes such a corpus in the
simulator, reads a lab's own recordings, and processes either as IV-A does.

**Recording** (:func:`record_demos`, ``handoverkit demos``): ``trials`` trials
of the ``h2h`` pairing (two simulated people, :mod:`handoverkit.scenario`),
each with its own seed (:func:`handoverkit.workers.trial_seed`, the bench's rule, so
``handoverkit run h2h --object handle --seed SEED`` reproduces any one), so
each trial faces two freshly drawn people
(:mod:`handoverkit.human.profiles`). Trials run in parallel on a process pool
(:mod:`handoverkit.workers`), each written by its worker to
``DIR/demo-<index>.mcap`` (:func:`handoverkit.recording.write_trial`,
atomic) with every topic of the trial (:mod:`handoverkit.trial`): both hands'
poses and twists (``/giver/ee/pose``, ``/receiver/ee/pose``...), the sensed
grip forces (``/<role>/grip/force``, the pads' mean normal force, like seed
000's Tekscan sum) and commands, the hand state (``/<role>/grip/width``,
``/<role>/phase``), the ground-truth contact wrenches and contacts, plus
three series computed before writing (:func:`add_demo_topics`, from
:func:`handoverkit.metrics.truth_split_series`, seed 000 eq. 2-7):

========================================  ====  ===================================
topic                                     k     meaning
========================================  ====  ===================================
``/truth/giver/load_share``               1     ``alpha_g``; NaN where nobody
                                                supports the object
``/truth/receiver/load_share``            1     ``alpha_r``
``/truth/giver/internal/wrench``          6     the giver's internal wrench
                                                ``u_int,g`` (eq. 2), world, about
                                                the CoM (``WrenchStamped``)
========================================  ====  ===================================

and ``meta["demo"]`` (index, seed, direction, hold, bodies). The index
``DIR/demos.json`` (:data:`DEMOS_FORMAT`, written atomically after every
finished trial) lists each trial's ``file``, ``seed``, ``direction``,
``hold``, ``giver`` and ``receiver`` bodies, ``success`` and ``failure``
(:data:`handoverkit.metrics.FAILURES`: a drop, a timeout, a stalemate), its
``status`` (``"error"`` when the trial raised; then ``error`` says why) and
its metrics. A failed handover keeps its file (to look at) but is marked
``success: false`` and :func:`load_demos` leaves it out. Nothing is lost on
an interruption: every file is complete or absent (an interrupted write
leaves only a temporary file, removed by the next run), Ctrl-C lets the
trials running on the pool finish and keeps them (with one worker, in this
process, the running trial is abandoned and writes nothing), and running the
same command again
skips every trial in the index whose file is there and records the rest
(trials that raised are tried again). An index written by another
configuration (pairing, seed, object, profile, overrides) is an error, never
mixed in.

What the simulation can and cannot record (seed 000 had both directions and
both holds):

- **Direction.** The ``h2h`` pairing has one giver: the person ``human_b``
  standing at the origin hands the object along ``+x`` to the person
  ``human`` standing 1.0-1.3 m away; a pairing where ``human`` gives is not
  registered (:data:`handoverkit.scenario.PAIRINGS`), so every trial here has
  direction :data:`DIRECTION_PLUS_X`. What seed 000 gets from both directions,
  each participant acting as giver and as receiver, every trial here has
  anyway: both people are drawn anew from the same profile for every trial,
  and the role only selects which of a person's drawn parameters matter. The
  world direction itself carries no information: the empty scene is
  symmetric under a half turn about the vertical, so the other direction is,
  trial for trial in distribution, this one turned (rotate positions,
  velocities, angular velocities and
  wrenches by it; the relative orientations ``q_ho^-1 q`` do not change).
- **Hold.** Every scene presents the object upright, the giver holding its
  upper part and the receiver its lower part (:mod:`handoverkit.objects`):
  seed 000's *vertical* hold, :data:`HOLD_VERTICAL`. A horizontal hold needs
  a bar across the hands' closing axis (world ``y``) or hands closing along
  another axis, which neither the objects nor the scene support (a bar along
  ``x`` runs into the palms, one along ``y`` cannot be pinched), so none is
  recorded.

**Loading.** :func:`load_demo` reads one of this project's MCAP trials (from
``handoverkit demos`` or ``handoverkit run h2h --out``; the load share and
internal wrench are computed from the ground truth when the file lacks the
topics above; a few ticks where the ground-truth load share is undefined,
while a hand's contacts chatter, are interpolated, :func:`demo_from_trial`),
:func:`load_csv` a plain CSV (schema below), :func:`load_demos` every
successful trial of a ``demos.json``. Each gives a :class:`RawDemo`:
times (0 at the "go" signal; an MCAP trial's samples before it, where the
giver waits at rest, are left out), both hands' poses, ``alpha_g``, both
grips and, where known, the internal wrench. Errors are named: a missing file
(:class:`~handoverkit.errors.MissingFileError`); a file of the wrong format,
an MCAP without the topics needed, a CSV with wrong columns
(:class:`~handoverkit.errors.FileFormatError`); NaN samples, non-unit
quaternions or times that do not increase (from a CSV a
:class:`~handoverkit.errors.FileFormatError` naming the line; from arrays or
an MCAP trial's samples, e.g. the load share after a drop, an
:class:`~handoverkit.errors.InputError` naming the sample).

**CSV schema** (:func:`load_csv`, :func:`write_csv`): UTF-8 text, comma
separated, one header line naming the columns (any order; spaces around names
and values are ignored), then one line per sample; lines starting with ``#``
are comments. SI units, world frame with z up, quaternions ``(w, x, y, z)``
mapping the hand frame to the world, wrenches ``[f; tau]``. Every listed
column of the first group, and exactly one of the two load forms:

======================================================  =====  ===============================
column(s)                                               unit   meaning
======================================================  =====  ===============================
``t_s``                                                 s      sample time, increasing; 0 at
                                                               the "go" signal (not required
                                                               to be uniform)
``giver_x, giver_y, giver_z``                           m      giver hand position, world
``giver_qw, giver_qx, giver_qy, giver_qz``              -      giver hand orientation, unit
``receiver_x ... receiver_qz``                          m, -   the same for the receiver
``grip_giver_N, grip_receiver_N``                       N      grip forces (e.g. the sum of a
                                                               glove's pressure patches)
*load form A:* ``alpha_g``                              -      giver's load share, in [0, 1]
  optional with it: ``uint_fx, uint_fy, uint_fz,``      N,     internal wrench (eq. 2) on the
  ``uint_tx, uint_ty, uint_tz``                         N m    object, world
*load form B:* ``giver_fx, giver_fy, giver_fz,``        N,     the wrench each hand applies
  ``giver_tx, giver_ty, giver_tz, receiver_fx ...``     N m    on the object about its CoM,
  ``receiver_tz``                                              world (seed 000's
                                                               ``G_i u_s,i``); needs
                                                               ``mass_kg``
======================================================  =====  ===============================

With form B, :func:`load_csv` computes ``alpha_g`` and ``u_int`` by seed 000
eq. 6-7 (:func:`handoverkit.mechanics.split_wrench_pair_series`), the motion
wrench following from the two hands' wrenches by eq. 1
(``u_mot = u_g + u_r - g_o``), so no object pose is needed; a hand whose
wrench is exactly zero is taken not to touch the object. Unknown columns are
an error (a misspelt ``alpha_g`` must not be silently ignored).

**Processing** (:func:`process`, seed 000 IV-A): stamps that are not uniform
are resampled onto a uniform grid at their median spacing (linear
interpolation; quaternions made sign-continuous first, then normalised);
every signal is smoothed, and positions and quaternions differentiated, by a
Savitzky-Golay filter (:func:`handoverkit.estimation.smoothing.savgol`); the
angular velocity comes from the smoothed quaternion,
``omega = 2 vec(q_dot q^-1)`` (world frame); the handover pose of each party
is its pose at the closest approach of the two hands (the sample where
``|p_g - p_r|`` is smallest), with two refinements of ours: the search is
over the samples where they share the load (``EPS_ALPHA < alpha_g < 1 -
EPS_ALPHA``, the passing band of :mod:`handoverkit.metrics`; over all
samples if they never do), and the handover is the *first* sample within
:data:`DEFAULT_CLOSEST_TOL_M` (1 mm) of that smallest distance. While both
hold the object its grasp points keep the hands a fixed distance apart
(0.18 m on the vertical handle), so the distance has a plateau over the whole
passing phase whose smallest sample is set by sub-millimetre slip, and in
the simulation the giver's opening hand drops past that distance just after
its release: without them the handover pose falls at the end of the passing
phase or after the release in most of the recorded trials, not where the
hands meet, which seed 000 V-A uses as the giver's attractor at
``alpha_g = 1``. Every position becomes ``p - p_ho`` (world
axes) and every orientation ``q_ho^-1 q``. The load share is clipped to
[0, 1] and the grips to >= 0 after smoothing (sensor noise around zero, the
filter's ringing at the release); a demonstration without an internal wrench
gets zeros, flagged by :attr:`ProcessedDemo.u_int_known`.

Filter choice (seed 000 does not state it): a cubic (``order = 3``) over a
0.15 s window (:data:`DEFAULT_WINDOW_S`, :data:`DEFAULT_ORDER`). Voluntary arm
motion has its content below about 10 Hz; this filter's -3 dB cutoff is near
17 Hz at 1 kHz (Schafer 2011: ``f_c ~ (order + 1) / (3.2 M - 4.6)`` cycles per
sample for a ``2 M + 1`` window), so it removes tracker noise without bending
a reach. Measured on minimum-jerk reaches of 0.3 m in 0.4-0.6 s (the fast end
of the profiles' 0.6-1.2 s) with 0.2 mm of position noise, at 120 Hz and
1 kHz: velocity errors of 1.4-4 mm/s RMS (at most 1-1.5 % of the peak speed)
and position errors under 0.5 mm. A quadratic of the same window misses
peak speeds by 3 %; a 0.1 s window lets through 2-3 times the noise at 120 Hz;
0.2 s and longer start to flatten the fastest reaches. It is exact for
polynomials up to degree 3.

:class:`ProcessedDemo` is what the learning of the coupled dynamical systems
(seed 000 V-A, eq. 8-10) consumes: one handover, smoothed and differentiated,
every pose relative to its party's *handover pose* (the pose at the closest
approach of the two hands, seed 000 Fig. 3).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from handoverkit.errors import (
    BenchInterruptedError,
    ConfigError,
    FileFormatError,
    HandoverError,
    InputError,
    MissingFileError,
)
from handoverkit.workers import SEED_RULE, config_hash, deep_merge, trial_seed

__all__ = [
    "CSV_LOAD_FORM_A",
    "CSV_LOAD_FORM_B",
    "CSV_REQUIRED",
    "CSV_U_INT",
    "DEFAULT_CLOSEST_TOL_M",
    "DEFAULT_ORDER",
    "DEFAULT_WINDOW_S",
    "DEMOS_FORMAT",
    "DEMO_PAIRINGS",
    "DIRECTION_PLUS_X",
    "HOLD_VERTICAL",
    "INDEX_FILE",
    "MAX_GAP_S",
    "RAW_QUAT_TOL",
    "TOPIC_ALPHA_G",
    "TOPIC_ALPHA_R",
    "TOPIC_U_INT",
    "DemoConfig",
    "DemoRecording",
    "DemoRunner",
    "DemoTrialSpec",
    "ProcessedDemo",
    "RawDemo",
    "add_demo_topics",
    "demo_from_trial",
    "load_csv",
    "load_demo",
    "load_demos",
    "load_index",
    "plan_demos",
    "process",
    "record_demos",
    "record_trial",
    "summarise",
    "write_csv",
]

DEMOS_FORMAT = "handoverkit.demos/1"
"""The ``format`` field of ``demos.json``."""


INDEX_FILE = "demos.json"
"""The index of a recording folder."""

DEMO_PAIRINGS = ("h2h",)
"""Pairings demonstrations are recorded in: two simulated people, no robot."""

DIRECTION_PLUS_X = "+x"
"""The object travels along world ``+x``: ``human_b`` (at the origin) gives to ``human``."""

HOLD_VERTICAL = "vertical"
"""The object upright, the giver holding its upper part: the only hold a scene presents."""

TOPIC_ALPHA_G = "/truth/giver/load_share"
"""Giver's ground-truth load share ``alpha_g``, written by :func:`add_demo_topics`."""

TOPIC_ALPHA_R = "/truth/receiver/load_share"
"""Receiver's ground-truth load share ``alpha_r``, written by :func:`add_demo_topics`."""

TOPIC_U_INT = "/truth/giver/internal/wrench"
"""Giver's ground-truth internal wrench ``u_int,g`` (eq. 2), written by :func:`add_demo_topics`."""

DEFAULT_WINDOW_S = 0.15
"""Savitzky-Golay window, s (see the module docstring for the choice)."""

DEFAULT_ORDER = 3
"""Savitzky-Golay polynomial degree (see the module docstring for the choice)."""

DEFAULT_CLOSEST_TOL_M = 1e-3
"""The handover is the first sample within this of the hands' closest approach, m."""

RAW_QUAT_TOL = 1e-3
"""Tolerance on ``| |q| - 1 |`` for a raw quaternion (CSV files print a few digits)."""

MAX_GAP_S = 0.01
"""Longest run of undefined ground-truth load-share samples :func:`demo_from_trial` fills, s."""

_ALPHA_TOL = 1e-6
_XYZ = ("x", "y", "z")
_WXYZ = ("qw", "qx", "qy", "qz")
_WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")


def _pose_columns(role: str) -> tuple[str, ...]:
    return tuple(f"{role}_{c}" for c in _XYZ + _WXYZ)


CSV_REQUIRED: tuple[str, ...] = (
    "t_s",
    *_pose_columns("giver"),
    *_pose_columns("receiver"),
    "grip_giver_N",
    "grip_receiver_N",
)
"""The columns every demonstration CSV has (module docstring, *CSV schema*)."""

CSV_LOAD_FORM_A: tuple[str, ...] = ("alpha_g",)
"""Load form A: the giver's load share."""

CSV_U_INT: tuple[str, ...] = tuple(f"uint_{c}" for c in _WRENCH)
"""Optional with form A: the internal wrench, N and N m."""

CSV_LOAD_FORM_B: tuple[str, ...] = tuple(
    f"{role}_{c}" for role in ("giver", "receiver") for c in _WRENCH
)
"""Load form B: each hand's wrench on the object about its CoM (needs ``mass_kg``)."""


# --------------------------------------------------------------------------- demonstrations


def _check_samples(
    where: str,
    t: np.ndarray,
    arrays: Mapping[str, np.ndarray],
    quats: Sequence[str],
    err: type[HandoverError],
    row: Callable[[int], str],
) -> None:
    """Finite samples, increasing times, unit quaternions, ``alpha_g`` in [0, 1].

    ``arrays`` maps a label to its ``(n, k)`` values; ``quats`` names the
    labels holding quaternions; ``row(i)`` says where sample ``i`` is (a
    sample number, a file line).
    """
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise err(f"{where}: t_s is NaN or inf at {row(int(bad[0]))}")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise err(
            f"{where}: times must increase, but {row(i + 1)} has t_s = {t[i + 1]!r} s after "
            f"t_s = {t[i]!r} s"
        )
    for label, values in arrays.items():
        bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1))
        if bad.size:
            i = int(bad[0])
            raise err(
                f"{where}: {label} is NaN or inf at {row(i)} (t_s = {t[i]:g} s; "
                f"{bad.size} such samples)"
            )
    for label in quats:
        norms = np.linalg.norm(arrays[label], axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) > RAW_QUAT_TOL)
        if bad.size:
            i = int(bad[0])
            raise err(
                f"{where}: {label} is not a unit quaternion at {row(i)} (norm {norms[i]:.6g}, "
                f"expected 1 within {RAW_QUAT_TOL:g})"
            )
    alpha = arrays.get("alpha_g")
    if alpha is not None:
        bad = np.flatnonzero((alpha[:, 0] < -_ALPHA_TOL) | (alpha[:, 0] > 1.0 + _ALPHA_TOL))
        if bad.size:
            i = int(bad[0])
            raise err(
                f"{where}: alpha_g is {alpha[i, 0]:g} at {row(i)}, expected a load share in [0, 1]"
            )


@dataclass(frozen=True, eq=False)
class RawDemo:
    """One handover as recorded, before processing (:func:`process`).

    Attributes:
        t_s: sample times, s, ``(n,)``, strictly increasing (uniform or not);
            0 at the "go" signal.
        p_giver: giver hand position, world, m, ``(n, 3)``.
        q_giver: giver hand orientation ``(w, x, y, z)``, ``(n, 4)``, unit
            within :data:`RAW_QUAT_TOL`.
        p_receiver, q_receiver: the same for the receiver.
        alpha_g: the giver's load share, ``(n,)``, in [0, 1].
        grip_giver_N, grip_receiver_N: grip forces, N, ``(n,)`` (a sensor's
            small negative readings are allowed; :func:`process` clips them).
        u_int: internal wrench on the object (eq. 2), world, N and N m,
            ``(n, 6)``; ``None`` when the source has none.
        source: where it came from (a file name), for messages.
        meta: what the source says about it (seed, direction, hold...).

    Raises:
        InputError: wrong shapes, NaN or inf samples, times that do not
            increase, non-unit quaternions, a load share outside [0, 1].
    """

    t_s: np.ndarray
    p_giver: np.ndarray
    q_giver: np.ndarray
    p_receiver: np.ndarray
    q_receiver: np.ndarray
    alpha_g: np.ndarray
    grip_giver_N: np.ndarray
    grip_receiver_N: np.ndarray
    u_int: np.ndarray | None = None
    source: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)

    _SHAPES: ClassVar[dict[str, int]] = {  # per-sample width; 0: a scalar per sample
        "p_giver": 3, "q_giver": 4, "p_receiver": 3, "q_receiver": 4,
        "alpha_g": 0, "grip_giver_N": 0, "grip_receiver_N": 0, "u_int": 6,
    }  # fmt: skip

    def __post_init__(self) -> None:
        where = f"RawDemo({self.source or '?'})"
        t = np.asarray(self.t_s, dtype=float)
        if t.ndim != 1 or len(t) < 2:
            raise InputError(f"{where}.t_s: expected shape (n,) with n >= 2, got {t.shape}")
        object.__setattr__(self, "t_s", t)
        n = len(t)
        arrays: dict[str, np.ndarray] = {}
        for name, k in self._SHAPES.items():
            value = getattr(self, name)
            if value is None and name == "u_int":
                continue
            v = np.asarray(value, dtype=float)
            want = (n,) if k == 0 else (n, k)
            if v.shape != want:
                raise InputError(f"{where}.{name}: expected shape {want}, got {v.shape}")
            object.__setattr__(self, name, v)
            arrays[name] = v.reshape(n, -1)
        _check_samples(
            where, t, arrays, ("q_giver", "q_receiver"), InputError, lambda i: f"sample {i}"
        )
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t_s)


@dataclass(frozen=True, eq=False)
class ProcessedDemo:
    """One processed handover demonstration (seed 000 IV-A), uniformly sampled.

    Positions are relative to that party's handover position, in world axes
    (``p - p_ho``); orientations are relative to that party's handover
    orientation (``q_ho^-1 q``, unit, ``(w, x, y, z)``). Velocities and angular
    velocities are world-frame derivatives (Savitzky-Golay).

    Attributes:
        t_s: sample times, s, ``(n,)``, uniform, increasing; 0 at "go".
        p_giver, v_giver: giver hand position (m) and velocity (m/s), ``(n, 3)``.
        q_giver: giver hand orientation, ``(n, 4)``; ``w_giver`` its angular
            velocity, rad/s, ``(n, 3)``.
        p_receiver, v_receiver, q_receiver, w_receiver: the same for the receiver.
        alpha_g: the giver's load share, ``(n,)``, in [0, 1] (1: the giver
            carries the whole weight).
        grip_giver_N, grip_receiver_N: grip forces, N, ``(n,)``, >= 0.
        u_int: internal wrench on the object, ``(n, 6)``, world frame, N and N m
            (seed 000 eq. 2).
        p_giver_ho, p_receiver_ho: the handover positions, world, m, ``(3,)``.
        q_giver_ho, q_receiver_ho: the handover orientations, world, ``(4,)``.
        t_ho_s: the handover time (closest approach), s.
        source: where it came from (a file name), for messages.
        u_int_known: ``False`` when the raw demonstration had no internal
            wrench (a CSV with ``alpha_g`` alone) and ``u_int`` is zeros.
    """

    t_s: np.ndarray
    p_giver: np.ndarray
    v_giver: np.ndarray
    q_giver: np.ndarray
    w_giver: np.ndarray
    p_receiver: np.ndarray
    v_receiver: np.ndarray
    q_receiver: np.ndarray
    w_receiver: np.ndarray
    alpha_g: np.ndarray
    grip_giver_N: np.ndarray
    grip_receiver_N: np.ndarray
    u_int: np.ndarray
    p_giver_ho: np.ndarray
    p_receiver_ho: np.ndarray
    q_giver_ho: np.ndarray
    q_receiver_ho: np.ndarray
    t_ho_s: float
    source: str = ""
    u_int_known: bool = True

    _SHAPES: ClassVar[dict[str, int]] = {  # per-sample width; 0: a scalar per sample
        "p_giver": 3, "v_giver": 3, "q_giver": 4, "w_giver": 3,
        "p_receiver": 3, "v_receiver": 3, "q_receiver": 4, "w_receiver": 3,
        "alpha_g": 0, "grip_giver_N": 0, "grip_receiver_N": 0, "u_int": 6,
    }  # fmt: skip

    def __post_init__(self) -> None:
        where = f"ProcessedDemo({self.source or '?'})"
        t = np.asarray(self.t_s, dtype=float)
        if t.ndim != 1 or len(t) < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise InputError(f"{where}.t_s: expected >= 2 finite increasing times")
        object.__setattr__(self, "t_s", t)
        n = len(t)
        for name, k in self._SHAPES.items():
            v = np.asarray(getattr(self, name), dtype=float)
            want = (n,) if k == 0 else (n, k)
            if v.shape != want:
                raise InputError(f"{where}.{name}: expected shape {want}, got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise InputError(f"{where}.{name}: NaN or inf in the samples")
            object.__setattr__(self, name, v)
        for name in ("q_giver", "q_receiver"):
            norms = np.linalg.norm(getattr(self, name), axis=1)
            if np.any(np.abs(norms - 1.0) > 1e-6):
                raise InputError(f"{where}.{name}: expected unit quaternions")
        a = self.alpha_g
        if np.any(a < -1e-9) or np.any(a > 1 + 1e-9):
            raise InputError(f"{where}.alpha_g: expected values in [0, 1]")
        for name in ("grip_giver_N", "grip_receiver_N"):
            if np.any(getattr(self, name) < -1e-9):
                raise InputError(f"{where}.{name}: expected forces >= 0")
        for name, k in (("p_giver_ho", 3), ("p_receiver_ho", 3), ("q_giver_ho", 4),
                        ("q_receiver_ho", 4)):  # fmt: skip
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (k,) or not np.all(np.isfinite(v)):
                raise InputError(f"{where}.{name}: expected {k} finite numbers")
            object.__setattr__(self, name, v)
        if not (np.isfinite(self.t_ho_s) and t[0] <= self.t_ho_s <= t[-1]):
            raise InputError(f"{where}.t_ho_s: expected a time within the samples")

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t_s)


# --------------------------------------------------------------------------- recording


def _is_int(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


@dataclass(frozen=True)
class DemoConfig:
    """What ``handoverkit demos`` records.

    Attributes:
        out_dir: the folder of the files and ``demos.json``.
        pairing: a pairing of :data:`DEMO_PAIRINGS` (``"h2h"``).
        object: object name (``handoverkit list objects``); seed 000's
            two-handle object is ``"handle"``.
        trials: trials to record, >= 1.
        seed: recording seed, >= 0; trial ``i`` has seed
            :func:`~handoverkit.workers.trial_seed` ``(seed, i)``, as in a bench.
        workers: parallel trials; ``None`` is ``os.cpu_count()``; 1 records
            in this process.
        human_profile: the profile both people are drawn from.
        config_path: TOML file applied to every trial as by ``handoverkit run
            --config`` (its ``scenario`` and ``seed`` are ignored).
        overrides: more config values applied after the file (not ``seed``).
    """

    out_dir: Path
    pairing: str = "h2h"
    object: str = "handle"
    trials: int = 25
    seed: int = 0
    workers: int | None = None
    human_profile: str = "nominal"
    config_path: Path | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.pairing not in DEMO_PAIRINGS:
            raise ConfigError(
                f"DemoConfig.pairing: demonstrations are handovers between two simulated "
                f"people; expected one of {list(DEMO_PAIRINGS)}, got {self.pairing!r}"
            )
        if not _is_int(self.trials) or self.trials < 1:
            raise ConfigError(f"DemoConfig.trials: expected an integer >= 1, got {self.trials!r}")
        if not _is_int(self.seed) or self.seed < 0:
            raise ConfigError(f"DemoConfig.seed: expected an integer >= 0, got {self.seed!r}")
        if self.workers is not None and (not _is_int(self.workers) or self.workers < 1):
            raise ConfigError(
                f"DemoConfig.workers: expected an integer >= 1 or None, got {self.workers!r}"
            )
        for name in ("object", "human_profile"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ConfigError(f"DemoConfig.{name}: expected a name, got {value!r}")
        clash = sorted({"seed", "scenario"} & set(self.overrides))
        if clash:
            raise ConfigError(
                f"DemoConfig.overrides: {clash} are set per trial; use DemoConfig.seed and "
                "DemoConfig.pairing"
            )
        object.__setattr__(self, "out_dir", Path(self.out_dir))
        object.__setattr__(self, "overrides", dict(self.overrides))


@dataclass(frozen=True)
class DemoTrialSpec:
    """One trial of a recording: everything a worker needs (picklable).

    Attributes:
        pairing: the scenario name.
        index: the trial's index, from 0.
        seed: the trial's seed.
        overrides: the effective config overrides, without the seed.
        config_hash: a hash of ``overrides`` (as the bench's ``config_hash``).
        path: the MCAP file to write.
        direction: :data:`DIRECTION_PLUS_X`.
        hold: :data:`HOLD_VERTICAL`.
        giver, receiver: the bodies that give and receive.
    """

    pairing: str
    index: int
    seed: int
    overrides: Mapping[str, Any]
    config_hash: str
    path: str
    direction: str = DIRECTION_PLUS_X
    hold: str = HOLD_VERTICAL
    giver: str = "human_b"
    receiver: str = "human"

    @property
    def file(self) -> str:
        """The file's name in the recording folder."""
        return Path(self.path).name

    def meta(self) -> dict[str, Any]:
        """What goes into the trial's ``meta["demo"]``."""
        return {
            "index": self.index,
            "seed": self.seed,
            "direction": self.direction,
            "hold": self.hold,
            "giver": self.giver,
            "receiver": self.receiver,
            "config_hash": self.config_hash,
        }


DemoRunner = Callable[[DemoTrialSpec], dict[str, Any]]
"""Records one trial to ``spec.path`` and returns its metrics (:func:`record_trial`)."""


def _demo_file(index: int) -> str:
    return f"demo-{index:03d}.mcap"


def _effective_overrides(config: DemoConfig) -> dict[str, Any]:
    """The TOML file, then the overrides, then object and profile; checked before any trial."""
    from handoverkit.config import load_toml
    from handoverkit.human.profiles import HUMAN_PROFILES
    from handoverkit.objects import get_object, objects_from_tables
    from handoverkit.runner import RunOptions, build_config

    table: dict[str, Any] = {}
    if config.config_path is not None:
        table = load_toml(config.config_path)
        for key in ("scenario", "seed", "controller"):  # set per trial, or unused in h2h
            table.pop(key, None)
    merged = deep_merge(
        table,
        {**config.overrides, "object": config.object, "human_profile": config.human_profile},
    )
    scenario = build_config(RunOptions(scenario=config.pairing, overrides=merged))
    extra = objects_from_tables(scenario.objects) if scenario.objects else None
    get_object(scenario.object, extra)  # an unknown object fails now, not in every worker
    if scenario.human_profile not in HUMAN_PROFILES:
        raise ConfigError(
            f"human profile: unknown {scenario.human_profile!r}; valid profiles are "
            f"{sorted(HUMAN_PROFILES)}"
        )
    return merged


def plan_demos(
    config: DemoConfig, overrides: Mapping[str, Any] | None = None
) -> list[DemoTrialSpec]:
    """Every trial of ``config``, in index order.

    Args:
        config: the recording.
        overrides: the effective overrides; default: from ``config`` (checked).
    """
    from handoverkit.scenario import PAIRINGS

    merged = _effective_overrides(config) if overrides is None else dict(overrides)
    digest = config_hash(merged)
    pairing = PAIRINGS[config.pairing]
    receiver = next(n for n, _ in pairing.bodies if n != pairing.giver)
    return [
        DemoTrialSpec(
            pairing=config.pairing,
            index=i,
            seed=trial_seed(config.seed, i),
            overrides=merged,
            config_hash=digest,
            path=str(config.out_dir / _demo_file(i)),
            giver=pairing.giver,
            receiver=receiver,
        )
        for i in range(config.trials)
    ]


def add_demo_topics(trial: Any) -> Any:
    """Add the ground-truth load shares and internal wrench to ``trial`` (module table).

    Args:
        trial: a :class:`~handoverkit.trial.Trial` with the ``/truth/...``
            wrench topics and ``meta["object_mass_kg"]``.

    Returns:
        The same trial, with :data:`TOPIC_ALPHA_G`, :data:`TOPIC_ALPHA_R` and
        :data:`TOPIC_U_INT` set.

    Raises:
        InputError: the trial has no ground-truth wrenches or object mass.
    """
    from handoverkit.metrics import truth_split_series

    split = truth_split_series(trial)
    if split is None:
        raise InputError(
            "add_demo_topics: the trial has no /truth/giver/wrench or no object_mass_kg in "
            "its meta; the load share cannot be computed"
        )
    trial.set_series(TOPIC_ALPHA_G, split.t, split.alpha_g)
    trial.set_series(TOPIC_ALPHA_R, split.t, split.alpha_r)
    trial.set_series(TOPIC_U_INT, split.t, split.u_int)
    return trial


def record_trial(spec: DemoTrialSpec) -> dict[str, Any]:
    """Run one trial in the MuJoCo world and write it to ``spec.path``; returns its metrics.

    The trial gets :func:`add_demo_topics` and ``meta["demo"]``
    (:meth:`DemoTrialSpec.meta`) before it is written (atomically).
    """
    from handoverkit.recording import write_trial
    from handoverkit.runner import RunOptions, run

    options = RunOptions(
        scenario=spec.pairing, overrides={**spec.overrides, "seed": spec.seed}, progress=False
    )
    res = run(options)
    if res.trial is None:  # pragma: no cover - a run always keeps its trial
        raise RuntimeError("record_trial: the run returned no trial")
    add_demo_topics(res.trial)
    res.trial.meta["demo"] = spec.meta()
    write_trial(res.trial, spec.path)
    return res.metrics


def _record(
    spec: DemoTrialSpec, metrics: dict[str, Any] | None, error: str | None, t0: float
) -> dict[str, Any]:
    ok = error is None and metrics is not None and metrics.get("success") is True
    failure = None
    if not ok:
        failure = "error" if error is not None else str((metrics or {}).get("failure") or "unknown")
    return {
        "index": spec.index,
        "file": spec.file,
        "seed": spec.seed,
        "direction": spec.direction,
        "hold": spec.hold,
        "giver": spec.giver,
        "receiver": spec.receiver,
        "config_hash": spec.config_hash,
        "status": "ok" if error is None else "error",
        "error": error,
        "success": ok,
        "failure": failure,
        "elapsed_s": time.perf_counter() - t0,
        "metrics": metrics,
    }


def _attempt(runner: DemoRunner, spec: DemoTrialSpec) -> dict[str, Any]:
    """Record one trial; an exception becomes the record's error (Ctrl-C passes through)."""
    t0 = time.perf_counter()
    try:
        metrics = runner(spec)
    except Exception as exc:
        return _record(spec, None, f"{type(exc).__name__}: {exc}", t0)
    return _record(spec, metrics, None, t0)


def _execute(
    specs: Sequence[DemoTrialSpec],
    runner: DemoRunner,
    workers: int,
    on_record: Callable[[dict[str, Any]], None],
) -> None:
    """Record ``specs`` (in this process, or on a pool of spawned workers), each as it finishes.

    On an interruption no new trial starts; the running ones finish (so their
    files are complete), are handed to ``on_record``, and the interruption
    propagates.
    """
    if workers <= 1 or len(specs) <= 1:
        for spec in specs:
            on_record(_attempt(runner, spec))
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from handoverkit.workers import init_worker, worker_env

    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(specs)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=init_worker,
    )
    pending: dict[Future[dict[str, Any]], DemoTrialSpec] = {}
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
                        f"a worker process died ({exc}) while demonstration {spec.index} "
                        f"(seed {spec.seed}) or another was being recorded; {INDEX_FILE} keeps "
                        "the finished trials: run the same command again to resume"
                    ) from None
                on_record(record)
    except BaseException:
        for fut in pending:
            fut.cancel()
        pool.shutdown(wait=True)  # the running trials finish: no half-written file
        for fut in pending:
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                on_record(fut.result())
        raise
    finally:
        pool.shutdown(wait=True)


def load_index(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``demos.json`` (or the folder holding one) and check its format.

    Raises:
        MissingFileError: no such file or folder.
        FileFormatError: not JSON, not a demonstrations index, or a malformed
            trial record.
    """
    p = Path(path)
    if p.is_dir():
        p = p / INDEX_FILE
    if not p.is_file():
        raise MissingFileError(
            f"demonstrations index {str(p)!r} does not exist (record with 'handoverkit demos')"
        )
    try:
        doc = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"demonstrations index {str(p)!r} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != DEMOS_FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise FileFormatError(
            f"demonstrations index {str(p)!r}: expected format {DEMOS_FORMAT!r}, got {found!r}"
        )
    trials = doc.get("trials")
    if not isinstance(trials, list):
        raise FileFormatError(f"demonstrations index {str(p)!r}: 'trials' is not a list")
    for rec in trials:
        if not (
            isinstance(rec, dict)
            and _is_int(rec.get("index"))
            and isinstance(rec.get("file"), str)
            and isinstance(rec.get("success"), bool)
        ):
            raise FileFormatError(
                f"demonstrations index {str(p)!r}: a trial record is malformed "
                f"(expected index, file, success): {rec!r}"
            )
    return doc


def summarise(records: Sequence[Mapping[str, Any]], planned: int) -> dict[str, Any]:
    """Counts of a recording: ``planned``, ``recorded``, ``successes``, ``failures`` by kind.

    ``failures`` has every kind of :data:`handoverkit.metrics.FAILURES`, any
    other kind seen, and ``"error"`` (trials that raised).
    """
    from handoverkit.metrics import FAILURES

    failures = {str(kind): 0 for kind in FAILURES if kind is not None}
    failures["error"] = 0
    for rec in records:
        if not rec.get("success"):
            kind = str(rec.get("failure") or "unknown")
            failures[kind] = failures.get(kind, 0) + 1
    recorded = len(records)
    return {
        "planned": planned,
        "recorded": recorded,
        "successes": sum(1 for r in records if r.get("success")),
        "failures": failures,
        "complete": all(any(r["index"] == i for r in records) for i in range(planned)),
    }


def _index_doc(
    config: DemoConfig, specs: Sequence[DemoTrialSpec], done: Mapping[int, dict[str, Any]]
) -> dict[str, Any]:
    from handoverkit import __version__

    records = [done[i] for i in sorted(done)]
    summary = summarise(records, config.trials)
    return {
        "format": DEMOS_FORMAT,
        "handoverkit_version": __version__,
        "pairing": config.pairing,
        "object": config.object,
        "human_profile": config.human_profile,
        "seed": config.seed,
        "seed_rule": SEED_RULE,
        "config_hash": specs[0].config_hash,
        "config_file": None if config.config_path is None else str(config.config_path),
        "overrides": dict(specs[0].overrides),
        "directions": [DIRECTION_PLUS_X],
        "holds": [HOLD_VERTICAL],
        "not_recorded": [
            "direction -x: the h2h pairing has one giver (human_b); see handoverkit.learning.demos",
            "hold horizontal: every scene presents the object upright; see "
            "handoverkit.learning.demos",
        ],
        "trials_planned": config.trials,
        "complete": summary["complete"],
        "summary": summary,
        "trials": records,
    }


def _resume(path: Path, config: DemoConfig, digest: str) -> dict[int, dict[str, Any]]:
    """The finished trials of an earlier index of the same recording whose files exist."""
    doc = load_index(path)
    ours = {"pairing": config.pairing, "seed": config.seed, "config_hash": digest}
    theirs = {k: doc.get(k) for k in ours}
    if theirs != ours:
        changed = [k for k in ours if theirs[k] != ours[k]]
        diff = ", ".join(f"{k} {theirs[k]!r} (now {ours[k]!r})" for k in changed)
        raise ConfigError(
            f"{str(path)!r} was written by a different recording: {diff}; use another output "
            "folder or remove the file"
        )
    done: dict[int, dict[str, Any]] = {}
    for rec in doc["trials"]:
        if rec.get("status") != "ok" or not (path.parent / rec["file"]).is_file():
            continue  # it raised, or its file is gone: record it again
        done[int(rec["index"])] = rec
    return done


def _remove_temporaries(folder: Path) -> None:
    """Remove what an interrupted atomic write of this recording left (``.<name>.*.tmp``)."""
    pattern = re.compile(r"^\.(demo-\d+\.mcap|" + re.escape(INDEX_FILE) + r")\..+\.tmp$")
    for p in folder.iterdir():
        if pattern.match(p.name) and p.is_file():
            with contextlib.suppress(OSError):
                p.unlink()


@dataclass
class DemoRecording:
    """A recording run: its config, the index written, what was resumed and run.

    Attributes:
        config: the recording.
        index: the ``demos.json`` document.
        path: where it is.
        resumed: trials found finished in an earlier index.
        ran: trials recorded by this call.
    """

    config: DemoConfig
    index: dict[str, Any]
    path: Path
    resumed: int = 0
    ran: int = 0

    @property
    def summary(self) -> dict[str, Any]:
        """:func:`summarise` of the index's trials."""
        return dict(self.index["summary"])


def record_demos(
    config: DemoConfig, progress: bool = True, runner: DemoRunner = record_trial
) -> DemoRecording:
    """Record every trial of ``config`` not already in ``out_dir/demos.json``.

    Writes ``demos.json`` before the first trial and after each finished one
    (atomically). Interrupting it (``KeyboardInterrupt``) lets the running
    trials finish, keeps them in the index, and re-raises; calling it again
    resumes (module docstring).

    Args:
        config: the recording.
        progress: show a progress bar on stderr.
        runner: records one trial (default :func:`record_trial`); a
            module-level function, so that worker processes can unpickle it.

    Raises:
        ConfigError: bad overrides, an unknown object or profile, or an index
            written by another recording.
        MissingFileError: ``out_dir`` exists and is not a folder.
        BenchInterruptedError: a worker process died.
    """
    from handoverkit.runner import write_json_atomic

    out = config.out_dir
    if out.exists() and not out.is_dir():
        raise MissingFileError(f"output {str(out)!r} exists and is not a folder")
    specs = plan_demos(config)
    out.mkdir(parents=True, exist_ok=True)
    _remove_temporaries(out)
    path = out / INDEX_FILE
    done = _resume(path, config, specs[0].config_hash) if path.exists() else {}
    resumed = len(done)
    write_json_atomic(_index_doc(config, specs, done), path)
    todo = [s for s in specs if s.index not in done]
    bar = None
    if progress and todo:
        from handoverkit.progress import SimProgress

        bar = SimProgress(len(specs), description=f"demos {config.pairing}", unit="trials")
        bar.update(len(specs) - len(todo))

    def on_record(record: dict[str, Any]) -> None:
        done[int(record["index"])] = record
        write_json_atomic(_index_doc(config, specs, done), path)
        if bar is not None:
            bar.update(1)

    workers = config.workers or os.cpu_count() or 1
    try:
        _execute(todo, runner, workers, on_record)
    finally:
        if bar is not None:
            bar.close()
    doc = _index_doc(config, specs, done)
    return DemoRecording(config, doc, path, resumed=resumed, ran=len(done) - resumed)


# --------------------------------------------------------------------------- loading


def _on_grid(t: np.ndarray, s_t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (stamps ``s_t``) at the stamps ``t``, by linear interpolation per column."""
    if s_t.shape == t.shape and np.array_equal(s_t, t):
        return values
    return np.column_stack([np.interp(t, s_t, values[:, j]) for j in range(values.shape[1])])


def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs so that consecutive samples are in one hemisphere (same rotations)."""
    if len(q) < 2:
        return q.copy()
    flips = np.sum(q[1:] * q[:-1], axis=1) < 0.0
    sign = np.concatenate(([1.0], np.cumprod(np.where(flips, -1.0, 1.0))))
    return q * sign[:, None]


def _unit_rows(q: np.ndarray) -> np.ndarray:
    """Rows scaled to unit norm where they can be (NaN and zero rows kept, to be reported)."""
    norms = np.linalg.norm(q, axis=1, keepdims=True)
    with np.errstate(invalid="ignore"):
        return np.where(norms > 0, q / np.where(norms > 0, norms, 1.0), q)


def _normalised(q: np.ndarray) -> np.ndarray:
    from handoverkit.spatial import quat_normalize

    return np.asarray(quat_normalize(q))


def _fill_short_gaps(t: np.ndarray, x: np.ndarray, max_gap_s: float) -> tuple[np.ndarray, int]:
    """Interpolate runs of NaN samples spanning at most ``max_gap_s`` between finite ones.

    Returns the filled copy (``(n,)`` or ``(n, k)``; longer runs and runs at
    the ends stay NaN) and the number of samples filled.
    """
    out = np.array(x, dtype=float, copy=True)
    flat = out.reshape(len(t), -1)
    bad = ~np.all(np.isfinite(flat), axis=1)
    if not bad.any():
        return out, 0
    edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    filled = 0
    for first, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        before, after = first - 1, stop
        if before < 0 or after >= len(t) or t[stop - 1] - t[first] > max_gap_s + 1e-9:
            continue
        w = (t[first:stop] - t[before]) / (t[after] - t[before])
        flat[first:stop] = flat[before] + w[:, None] * (flat[after] - flat[before])
        filled += int(stop - first)
    return out, filled


def demo_from_trial(trial: Any, source: str = "") -> RawDemo:
    """The demonstration in a :class:`~handoverkit.trial.Trial` of this project (any pairing).

    Reads both hands' poses (``/giver/ee/pose``, ``/receiver/ee/pose``) and
    sensed grips (``/<role>/grip/force``), the load share and internal wrench
    (:data:`TOPIC_ALPHA_G`, :data:`TOPIC_U_INT`, or computed from the ground
    truth when absent), on the stamps of the giver's pose, from the "go"
    signal (``meta["t_go_s"]``) on, with times shifted to 0 there.

    The ground-truth load share is undefined at a tick where nobody pushes
    the object up (:func:`handoverkit.metrics.truth_split_series`): in a
    successful trial that happens for a tick or two while a hand's contacts
    chatter as it closes on the object. Runs of such samples spanning at most
    :data:`MAX_GAP_S` are filled by linear interpolation (their count is
    ``meta["filled_load_share_samples"]``); a longer run (a drop) is an error.

    Raises:
        FileFormatError: a topic the demonstration needs is missing.
        InputError: NaN samples in what is kept (e.g. the load share after a
            drop, where nobody supports the object), or another bad sample.
    """
    where = source or "trial"
    need = ("/giver/ee/pose", "/receiver/ee/pose", "/giver/grip/force", "/receiver/grip/force")
    missing = [tp for tp in need if tp not in trial or len(trial.series(tp)) == 0]
    if missing:
        raise FileFormatError(
            f"{where}: no samples of {missing}; a demonstration needs {list(need)} "
            "(a trial of this project's recorder)"
        )
    t_all = np.asarray(trial.series("/giver/ee/pose").t, dtype=float)

    def grid(topic: str) -> np.ndarray:
        s = trial.series(topic)
        values = np.asarray(s.values, dtype=float).reshape(len(s.t), -1)
        if topic.endswith("/pose"):  # sign-continuous quaternions interpolate well
            values = np.column_stack((values[:, :3], _continuous(values[:, 3:7])))
        return _on_grid(t_all, np.asarray(s.t, dtype=float), values)

    pose_g, pose_r = grid("/giver/ee/pose"), grid("/receiver/ee/pose")
    if TOPIC_ALPHA_G in trial:
        alpha = grid(TOPIC_ALPHA_G)[:, 0]
        u_int = grid(TOPIC_U_INT) if TOPIC_U_INT in trial else None
    else:
        from handoverkit.metrics import truth_split_series

        split = truth_split_series(trial)
        if split is None:
            raise FileFormatError(
                f"{where}: neither {TOPIC_ALPHA_G} nor the ground-truth wrenches and object "
                "mass to compute it"
            )
        alpha = _on_grid(t_all, split.t, split.alpha_g[:, None])[:, 0]
        u_int = _on_grid(t_all, split.t, split.u_int)
    t_go = float(trial.meta.get("t_go_s", 0.0) or 0.0)
    keep = t_all >= t_go - 1e-9
    if np.count_nonzero(keep) < 2:
        raise FileFormatError(f"{where}: fewer than 2 samples after the go signal at {t_go:g} s")
    alpha, filled = _fill_short_gaps(t_all[keep], alpha[keep], MAX_GAP_S)
    if u_int is not None:
        u_int, _ = _fill_short_gaps(t_all[keep], u_int[keep], MAX_GAP_S)
    meta = {k: trial.meta.get(k) for k in ("seed", "scenario", "object", "end_reason")}
    meta.update(trial.meta.get("demo") or {})
    meta["filled_load_share_samples"] = filled
    return RawDemo(
        t_s=t_all[keep] - t_go,
        p_giver=pose_g[keep, :3],
        q_giver=_unit_rows(pose_g[keep, 3:7]),
        p_receiver=pose_r[keep, :3],
        q_receiver=_unit_rows(pose_r[keep, 3:7]),
        alpha_g=np.clip(alpha, 0.0, 1.0),  # NaN stays NaN and is reported
        grip_giver_N=grid("/giver/grip/force")[keep, 0],
        grip_receiver_N=grid("/receiver/grip/force")[keep, 0],
        u_int=u_int,
        source=source,
        meta=meta,
    )


def load_demo(path: str | os.PathLike[str]) -> RawDemo:
    """One demonstration from this project's MCAP file (:func:`demo_from_trial`).

    Raises:
        MissingFileError: no such file.
        FileFormatError: not an MCAP file, or one without the topics needed.
        InputError: NaN samples (e.g. the trial ended in a drop).
    """
    from handoverkit.recording import read_trial

    p = Path(path)
    if not p.exists():
        raise MissingFileError(f"load_demo: no such file {str(p)!r}")
    return demo_from_trial(read_trial(p), source=p.name)


def _csv_lines(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """The header and the data rows (with their 1-based line numbers); comments skipped."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"load_csv: {str(path)!r} is not UTF-8 text: {exc}") from None
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    for lineno, cells in enumerate(csv.reader(io.StringIO(text)), start=1):
        if not cells or not "".join(cells).strip() or cells[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in cells]
        if header is None:
            header = cells
        else:
            rows.append((lineno, cells))
    if header is None:
        raise FileFormatError(f"load_csv: {str(path)!r} is empty; expected a header line")
    return header, rows


def _schema_hint() -> str:
    return (
        f"expected the columns {list(CSV_REQUIRED)} and either 'alpha_g' (optionally with "
        f"{list(CSV_U_INT)}) or the hand wrenches {list(CSV_LOAD_FORM_B)}; see "
        "handoverkit.learning.demos"
    )


def load_csv(path: str | os.PathLike[str], *, mass_kg: float | None = None) -> RawDemo:
    """One demonstration from a CSV file of the module docstring's schema.

    Args:
        path: the file.
        mass_kg: the object's mass, kg; needed (only) when the file gives the
            hands' wrenches instead of ``alpha_g``.

    Raises:
        MissingFileError: no such file.
        FileFormatError: missing, unknown, repeated or conflicting columns; a
            cell that is not a number; NaN samples, non-unit quaternions or
            times that do not increase (the message names the line).
        ConfigError: wrenches without ``mass_kg``, or a bad ``mass_kg``.
    """
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"load_csv: no such file {str(p)!r}")
    header, rows = _csv_lines(p)
    where = f"load_csv({p.name})"
    repeated = sorted({c for c in header if header.count(c) > 1})
    if repeated:
        raise FileFormatError(f"{where}: repeated columns {repeated}")
    cols = set(header)
    missing = [c for c in CSV_REQUIRED if c not in cols]
    form_a = "alpha_g" in cols
    form_b = any(c in cols for c in CSV_LOAD_FORM_B)
    if form_a and form_b:
        raise FileFormatError(
            f"{where}: give the load as 'alpha_g' or as the hand wrenches, not both"
        )
    if form_b:
        missing += [c for c in CSV_LOAD_FORM_B if c not in cols]
    elif not form_a:
        missing.append("alpha_g")
    known = set(CSV_REQUIRED) | set(CSV_LOAD_FORM_A) | set(CSV_U_INT) | set(CSV_LOAD_FORM_B)
    unknown = [c for c in header if c not in known]
    partial_uint = any(c in cols for c in CSV_U_INT) and not all(c in cols for c in CSV_U_INT)
    if form_b and any(c in cols for c in CSV_U_INT):
        unknown += [c for c in CSV_U_INT if c in cols]  # computed from the wrenches
    if missing or unknown or partial_uint:
        parts = []
        if missing:
            parts.append(f"missing columns {missing}")
        if unknown:
            parts.append(f"unexpected columns {unknown}")
        if partial_uint:
            parts.append(f"only some of {list(CSV_U_INT)}")
        raise FileFormatError(f"{where}: {'; '.join(parts)}; {_schema_hint()}")
    if not rows:
        raise FileFormatError(f"{where}: a header but no samples")
    n_cols = len(header)
    data = np.empty((len(rows), n_cols))
    for r, (lineno, cells) in enumerate(rows):
        if len(cells) != n_cols:
            raise FileFormatError(
                f"{where}: line {lineno} has {len(cells)} cells, the header {n_cols}"
            )
        for c, cell in enumerate(cells):
            try:
                data[r, c] = float(cell) if cell else math.nan
            except ValueError:
                raise FileFormatError(
                    f"{where}: line {lineno}, column {header[c]!r}: {cell!r} is not a number"
                ) from None
    lines = [lineno for lineno, _ in rows]

    def col(*names: str) -> np.ndarray:
        return data[:, [header.index(nm) for nm in names]]

    t = col("t_s")[:, 0]
    arrays = {
        "giver_x..giver_z": col(*_pose_columns("giver")[:3]),
        "giver_qw..giver_qz": col(*_pose_columns("giver")[3:]),
        "receiver_x..receiver_z": col(*_pose_columns("receiver")[:3]),
        "receiver_qw..receiver_qz": col(*_pose_columns("receiver")[3:]),
        "grip_giver_N": col("grip_giver_N"),
        "grip_receiver_N": col("grip_receiver_N"),
    }
    if form_a:
        arrays["alpha_g"] = col("alpha_g")
        if CSV_U_INT[0] in cols:
            arrays["uint_fx..uint_tz"] = col(*CSV_U_INT)
    else:
        arrays["giver_fx..giver_tz"] = col(*CSV_LOAD_FORM_B[:6])
        arrays["receiver_fx..receiver_tz"] = col(*CSV_LOAD_FORM_B[6:])
    _check_samples(
        where,
        t,
        arrays,
        ("giver_qw..giver_qz", "receiver_qw..receiver_qz"),
        FileFormatError,
        lambda i: f"line {lines[i]}",
    )
    if form_a:
        alpha = arrays["alpha_g"][:, 0]
        u_int = arrays.get("uint_fx..uint_tz")
    else:
        alpha, u_int = _split_from_wrenches(
            arrays["giver_fx..giver_tz"], arrays["receiver_fx..receiver_tz"], mass_kg, where
        )
    return RawDemo(
        t_s=t,
        p_giver=arrays["giver_x..giver_z"],
        q_giver=arrays["giver_qw..giver_qz"],
        p_receiver=arrays["receiver_x..receiver_z"],
        q_receiver=arrays["receiver_qw..receiver_qz"],
        alpha_g=np.clip(alpha, 0.0, 1.0),
        grip_giver_N=arrays["grip_giver_N"][:, 0],
        grip_receiver_N=arrays["grip_receiver_N"][:, 0],
        u_int=u_int,
        source=p.name,
        meta={"csv_load_form": "alpha_g" if form_a else "wrenches"},
    )


def _split_from_wrenches(
    u_g: np.ndarray, u_r: np.ndarray, mass_kg: float | None, where: str
) -> tuple[np.ndarray, np.ndarray]:
    """``alpha_g`` and ``u_int,g`` from both hands' wrenches on the object (eq. 1, 6-7)."""
    from handoverkit.mechanics import RigidObject, gravity_wrench, split_wrench_pair_series

    if mass_kg is None:
        raise ConfigError(
            f"{where}: the file gives the hands' wrenches; pass mass_kg= (the object's mass, "
            "kg) to compute the load share"
        )
    if isinstance(mass_kg, bool) or not (isinstance(mass_kg, int | float) and mass_kg > 0):
        raise ConfigError(f"{where}: mass_kg: expected a mass > 0 kg, got {mass_kg!r}")
    g_o = gravity_wrench(RigidObject(mass_kg=float(mass_kg), inertia_com=np.eye(3) * 1e-6))
    u_mot = u_g + u_r - g_o  # eq. 1: u_g + u_r = u_mot + g_o
    split_g, _ = split_wrench_pair_series(u_g, u_r, u_mot, g_o)
    return np.asarray(split_g.alpha, dtype=float), np.asarray(split_g.u_int, dtype=float)


def write_csv(demo: RawDemo, path: str | os.PathLike[str]) -> Path:
    """Write ``demo`` as a CSV of the module's schema (load form A), atomically.

    The internal wrench columns are written when ``demo.u_int`` is known.
    Values keep 12 significant digits.

    Returns:
        The path written.

    Raises:
        MissingFileError: the output folder does not exist.
    """
    from handoverkit.recording import atomic_write

    header = [*CSV_REQUIRED, *CSV_LOAD_FORM_A]
    blocks = [
        demo.t_s[:, None], demo.p_giver, demo.q_giver, demo.p_receiver, demo.q_receiver,
        demo.grip_giver_N[:, None], demo.grip_receiver_N[:, None], demo.alpha_g[:, None],
    ]  # fmt: skip
    if demo.u_int is not None:
        header += list(CSV_U_INT)
        blocks.append(demo.u_int)
    data = np.hstack(blocks)
    buf = io.StringIO()
    buf.write(f"# handoverkit demonstration ({demo.source or 'unnamed'}); schema: "
              "handoverkit.learning.demos\n")  # fmt: skip
    buf.write(",".join(header) + "\n")
    np.savetxt(buf, data, fmt="%.12g", delimiter=",")
    with atomic_write(path) as fh:
        fh.write(buf.getvalue().encode("utf-8"))
    return Path(path)


def load_demos(folder: str | os.PathLike[str]) -> list[RawDemo]:
    """Every successful demonstration listed in ``folder/demos.json``, in index order.

    Failed trials (drop, timeout, stalemate, error) are left out.

    Raises:
        MissingFileError: no index, or a listed file is missing.
        FileFormatError: a bad index or file.
    """
    root = Path(folder)
    doc = load_index(root)
    if root.is_file():
        root = root.parent
    demos = []
    for rec in sorted(doc["trials"], key=lambda r: int(r["index"])):
        if rec.get("success") is not True:
            continue
        p = root / rec["file"]
        if not p.is_file():
            raise MissingFileError(
                f"load_demos: {str(p)!r}, listed in {INDEX_FILE} as trial {rec['index']}, is "
                "missing; run the recording again to record it"
            )
        demos.append(load_demo(p))
    return demos


# --------------------------------------------------------------------------- processing


def _is_uniform(t: np.ndarray) -> bool:
    from handoverkit.estimation.smoothing import UNIFORM_RTOL

    dt = float((t[-1] - t[0]) / (len(t) - 1))
    return bool(np.max(np.abs(np.diff(t) - dt)) <= UNIFORM_RTOL * dt)


def _uniform_grid(t0: float, t1: float, dt: float) -> np.ndarray:
    n = math.floor((t1 - t0) / dt + 1e-9) + 1
    return t0 + dt * np.arange(n)


def _angular_velocity(q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """World-frame angular velocity ``2 vec(q_dot q^-1)`` (``q_dot = 0.5 [0, w] q``), ``(n, 3)``."""
    from handoverkit.spatial import quat_conj, quat_mul

    prod = np.asarray(quat_mul(q_dot, quat_conj(q)))
    return 2.0 * prod[:, 1:] / np.sum(q * q, axis=1, keepdims=True)


def _closest_approach(p_g: np.ndarray, p_r: np.ndarray, alpha_g: np.ndarray, tol_m: float) -> int:
    """The first sample within ``tol_m`` of the hands' smallest distance while they share the load.

    Over every sample when they never share it (module docstring, *Processing*).
    """
    from handoverkit.metrics import EPS_ALPHA

    distance = np.linalg.norm(p_g - p_r, axis=1)
    candidates = (alpha_g > EPS_ALPHA) & (alpha_g < 1.0 - EPS_ALPHA)
    if not candidates.any():
        candidates = np.ones(len(distance), dtype=bool)
    d_min = float(distance[candidates].min())
    return int(np.flatnonzero(candidates & (distance <= d_min + tol_m))[0])


def process(
    raw: RawDemo,
    *,
    window_s: float = DEFAULT_WINDOW_S,
    order: int = DEFAULT_ORDER,
    rate_hz: float | None = None,
    closest_tol_m: float = DEFAULT_CLOSEST_TOL_M,
) -> ProcessedDemo:
    """Smooth, differentiate and express relative to the handover poses (seed 000 IV-A).

    See the module docstring (*Processing*, and *Filter choice* for the
    defaults).

    Args:
        raw: the demonstration.
        window_s: Savitzky-Golay window, s.
        order: Savitzky-Golay polynomial degree, >= 1 (velocities need it).
        rate_hz: sample the result at this rate (after filtering at the raw
            rate, so the filter is the anti-aliasing); ``None`` keeps the raw
            rate (the median one for non-uniform stamps).
        closest_tol_m: the handover is the first sample within this distance
            of the closest approach, m (0: the closest sample itself).

    Returns:
        The :class:`ProcessedDemo`.

    Raises:
        ConfigError: a bad ``window_s``, ``order`` or ``rate_hz``.
        InputError: ``raw`` is not a :class:`RawDemo`, or is shorter than the
            window.
    """
    from handoverkit.estimation.smoothing import savgol
    from handoverkit.spatial import quat_conj, quat_mul

    if not isinstance(raw, RawDemo):
        raise InputError(f"process: expected a RawDemo, got {type(raw).__name__}")
    if not _is_int(order) or order < 1:
        raise ConfigError(f"process.order: expected an integer >= 1 (velocities), got {order!r}")
    if rate_hz is not None and not (
        isinstance(rate_hz, int | float) and not isinstance(rate_hz, bool)
        and math.isfinite(rate_hz) and rate_hz > 0
    ):  # fmt: skip
        raise ConfigError(f"process.rate_hz: expected a rate > 0 Hz or None, got {rate_hz!r}")
    if not (
        isinstance(closest_tol_m, int | float) and not isinstance(closest_tol_m, bool)
        and math.isfinite(closest_tol_m) and closest_tol_m >= 0
    ):  # fmt: skip
        raise ConfigError(
            f"process.closest_tol_m: expected a distance >= 0 m, got {closest_tol_m!r}"
        )
    u_int_known = raw.u_int is not None
    series: dict[str, np.ndarray] = {
        "p_g": raw.p_giver,
        "q_g": _continuous(raw.q_giver),
        "p_r": raw.p_receiver,
        "q_r": _continuous(raw.q_receiver),
        "scalars": np.column_stack((raw.alpha_g, raw.grip_giver_N, raw.grip_receiver_N)),
        "u_int": raw.u_int if raw.u_int is not None else np.zeros((raw.n, 6)),
    }
    t = raw.t_s
    if not _is_uniform(t):
        t_u = _uniform_grid(float(t[0]), float(t[-1]), float(np.median(np.diff(t))))
        series = {k: _on_grid(t_u, t, v) for k, v in series.items()}
        t = t_u
    where = f"process({raw.source or '?'})"
    try:

        def sg(x: np.ndarray, deriv: int = 0) -> np.ndarray:
            return np.asarray(savgol(t, x, window_s, order, deriv=deriv))

        out = {
            "p_g": sg(series["p_g"]),
            "v_g": sg(series["p_g"], 1),
            "q_g": sg(series["q_g"]),
            "qd_g": sg(series["q_g"], 1),
            "p_r": sg(series["p_r"]),
            "v_r": sg(series["p_r"], 1),
            "q_r": sg(series["q_r"]),
            "qd_r": sg(series["q_r"], 1),
            "scalars": sg(series["scalars"]),
            "u_int": sg(series["u_int"]),
        }
    except (ConfigError, InputError) as exc:
        raise type(exc)(f"{where}: {exc}") from None
    out["w_g"] = _angular_velocity(out["q_g"], out.pop("qd_g"))
    out["w_r"] = _angular_velocity(out["q_r"], out.pop("qd_r"))
    if rate_hz is not None:
        t_out = _uniform_grid(float(t[0]), float(t[-1]), 1.0 / float(rate_hz))
        if len(t_out) < 2:
            raise InputError(f"{where}: fewer than 2 samples at {rate_hz:g} Hz")
        out = {k: _on_grid(t_out, t, v) for k, v in out.items()}
        t = t_out
    q_g, q_r = _normalised(out["q_g"]), _normalised(out["q_r"])
    alpha = np.clip(out["scalars"][:, 0], 0.0, 1.0)
    i_ho = _closest_approach(out["p_g"], out["p_r"], alpha, closest_tol_m)
    p_g_ho, p_r_ho = out["p_g"][i_ho].copy(), out["p_r"][i_ho].copy()
    q_g_ho, q_r_ho = q_g[i_ho].copy(), q_r[i_ho].copy()
    scalars = out["scalars"]
    return ProcessedDemo(
        t_s=t,
        p_giver=out["p_g"] - p_g_ho,
        v_giver=out["v_g"],
        q_giver=_normalised(np.asarray(quat_mul(quat_conj(q_g_ho), q_g))),
        w_giver=out["w_g"],
        p_receiver=out["p_r"] - p_r_ho,
        v_receiver=out["v_r"],
        q_receiver=_normalised(np.asarray(quat_mul(quat_conj(q_r_ho), q_r))),
        w_receiver=out["w_r"],
        alpha_g=np.clip(scalars[:, 0], 0.0, 1.0),
        grip_giver_N=np.maximum(scalars[:, 1], 0.0),
        grip_receiver_N=np.maximum(scalars[:, 2], 0.0),
        u_int=out["u_int"],
        p_giver_ho=p_g_ho,
        p_receiver_ho=p_r_ho,
        q_giver_ho=q_g_ho,
        q_receiver_ho=q_r_ho,
        t_ho_s=float(t[i_ho]),
        source=raw.source,
        u_int_known=u_int_known,
    )
