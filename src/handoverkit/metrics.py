"""Score a finished :class:`~handoverkit.trial.Trial` with the field's named metrics.

The two measures of seed 000 (VI-4) come first: the **internal wrench** norm
over the passing phase (eq. 2) and the **duration of the passing phase**,
the time with ``eps_alpha < alpha_g < 1 - eps_alpha``. Both are computed from
ground truth (the contact wrenches the simulator reports, split by
:func:`handoverkit.mechanics.split_wrench_pair`), and, where the robot's own
estimator recorded them, from its sensors (``..._sensed`` keys).

Building blocks (pure functions of a trial or of arrays):

- :func:`truth_split_series`: ground-truth ``alpha_g``, ``alpha_r`` and the
  giver's internal wrench at every tick.
- :func:`load_share_series`, :func:`internal_wrench_series`: its parts.
- :func:`sensed_load_share_series`: the robot's estimate as a giver share.
- :func:`passing_interval`: the passing phase of a load-share series.
- :func:`compute_metrics`: the whole dictionary.

Everything :func:`compute_metrics` returns is JSON-serialisable as it is:
Python ``bool``/``int``/``float``/``str`` or ``None``. A metric whose inputs
are missing from the trial, or that is undefined for it (no passing phase, the
giver never let go), is ``None``; NaN never appears, so
``json.dumps(metrics, allow_nan=False)`` works.

Meta keys read (:attr:`Trial.meta`): ``robot_role`` (``"giver"`` or
``"receiver"``), ``object_mass_kg`` and ``object_inertia_com`` (``(3, 3)`` or
its diagonal, kg m^2, about the CoM in the object frame; without it the
object's rotational inertia is neglected, which affects only the internal
torque), ``wall_time_s``, ``end_reason`` (used only when contact topics are
missing), and ``seed``, ``scenario``, ``controller``, ``object`` (copied).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from handoverkit.errors import ConfigError, InputError
from handoverkit.mechanics import (
    RigidObject,
    gravity_wrench,
    motion_wrench,
    split_wrench_pair,
)
from handoverkit.spatial import matrix_from_quat, quat_normalize
from handoverkit.trial import Trial

EPS_ALPHA = 0.05
"""Default load-share threshold of the passing phase (seed 000 VI-4 leaves it open; 5 %)."""

METRIC_KEYS = (
    "seed",
    "scenario",
    "controller",
    "object",
    "success",
    "failure",
    "total_time_s",
    "passing_time_s",
    "passing_time_sensed_s",
    "internal_force_mean_N",
    "internal_force_max_N",
    "internal_torque_mean_Nm",
    "internal_force_mean_sensed_N",
    "internal_force_max_sensed_N",
    "peak_wrist_force_N",
    "object_slip_mm",
    "receiver_grasp_time_s",
    "giver_release_time_s",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
    "controller_step_us_median",
    "controller_step_us_p99",
    "compiled_kernels",
)
"""Every key :func:`compute_metrics` returns, in order."""

FAILURES = (None, "drop", "timeout", "collision")
"""The values ``metrics["failure"]`` takes."""

SIGNAL_ALPHA_HAT = "alpha_hat"
"""Robot signal with its estimated *own* load share (``/<robot_role>/signal/alpha_hat``)."""

SIGNAL_F_INT_HAT = "f_int_hat"
"""Robot signal with the norm of its estimated internal force, N (optional)."""


# --------------------------------------------------------------------------- ground truth


@dataclass(frozen=True)
class TruthSplit:
    """Ground-truth wrench split of every tick (seed 000 eq. 2-7).

    Attributes:
        t: stamps ``(n,)``, s (those of ``/truth/giver/wrench``).
        alpha_g: giver's load share ``(n,)``; NaN where nobody supports the
            object: neither party's force has an upward component (free fall,
            resting elsewhere) or, where contact topics exist, neither hand
            touches it (:func:`~handoverkit.mechanics.split_wrench_pair` gives
            0.5 each there by convention).
        alpha_r: receiver's load share ``(n,)``; NaN where ``alpha_g`` is.
        u_int: the giver's internal wrench ``u_int,g`` ``(n, 6)``, N and N m
            (equal and opposite to the receiver's when eq. 1 balances); NaN
            where ``alpha_g`` is.
    """

    t: np.ndarray
    alpha_g: np.ndarray
    alpha_r: np.ndarray
    u_int: np.ndarray


def object_from_meta(meta: dict[str, Any]) -> RigidObject | None:
    """The scored object from ``meta`` (``object_mass_kg``, ``object_inertia_com``).

    Returns ``None`` when the mass is absent. Without an inertia a tiny
    isotropic one stands in (the rotational motion wrench is then ~0).

    Raises:
        PhysicsError: the mass or inertia in ``meta`` is not physical.
    """
    mass = meta.get("object_mass_kg")
    if mass is None:
        return None
    inertia = meta.get("object_inertia_com")
    if inertia is None:
        J = np.eye(3) * 1e-12
    else:
        J = np.asarray(inertia, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
    return RigidObject(mass_kg=float(mass), inertia_com=J)


def _on_grid(trial: Trial, topic: str, t: np.ndarray, *, hold: bool = False) -> np.ndarray | None:
    """``topic``'s values ``(n, k)`` at stamps ``t``; ``None`` if it is absent or empty.

    Same stamps pass through; otherwise linear interpolation, or the last
    sample at or before each stamp with ``hold`` (flags).
    """
    if topic not in trial:
        return None
    s = trial.series(topic)
    if len(s) == 0 or isinstance(s.values, list):
        return None
    v = np.asarray(s.values, dtype=float)
    if s.t.shape == t.shape and np.array_equal(s.t, t):
        return v
    if hold:
        idx = np.clip(np.searchsorted(s.t, t, side="right") - 1, 0, len(s.t) - 1)
        return v[idx]
    return np.column_stack([np.interp(t, s.t, v[:, j]) for j in range(v.shape[1])])


def truth_split_series(trial: Trial, obj: RigidObject | None = None) -> TruthSplit | None:
    """Ground-truth load shares and internal wrench at every tick.

    Uses ``/truth/giver/wrench``, ``/truth/receiver/wrench`` (wrenches on the
    object about its CoM, world frame), ``/truth/object/accel``,
    ``/truth/object/twist`` and ``/truth/object/pose`` (missing motion topics
    count as an object at rest), and the object from ``obj`` or the meta.

    Returns:
        The :class:`TruthSplit`, or ``None`` when the giver's wrench or the
        object's mass is missing.
    """
    obj = obj if obj is not None else object_from_meta(trial.meta)
    if obj is None or "/truth/giver/wrench" not in trial:
        return None
    s_g = trial.series("/truth/giver/wrench")
    t = s_g.t
    n = len(t)
    u_g = np.asarray(s_g.values, dtype=float)
    u_r = _on_grid(trial, "/truth/receiver/wrench", t)
    u_r = np.zeros((n, 6)) if u_r is None else u_r
    accel = _on_grid(trial, "/truth/object/accel", t)
    accel = np.zeros((n, 6)) if accel is None else accel
    twist = _on_grid(trial, "/truth/object/twist", t)
    omega = np.zeros((n, 3)) if twist is None else twist[:, 3:6]
    pose = _on_grid(trial, "/truth/object/pose", t)
    R = None if pose is None else matrix_from_quat(quat_normalize(pose[:, 3:7]))
    g_o = gravity_wrench(obj)
    alpha_g = np.empty(n)
    alpha_r = np.empty(n)
    u_int = np.empty((n, 6))
    for i in range(n):
        u_mot = motion_wrench(obj, accel[i], omega[i], None if R is None else R[i])
        sg, sr = split_wrench_pair(u_g[i], u_r[i], u_mot, g_o)
        alpha_g[i] = sg.alpha
        alpha_r[i] = sr.alpha
        u_int[i] = sg.u_int
    # Nobody supports the object: neither party pushes it up (free fall, or it
    # rests on something else), or neither hand touches it. The split then
    # hands out 0.5 each by convention; a load share is undefined.
    up = g_o[:3] / np.linalg.norm(g_o[:3])
    tiny = 1e-6 * float(np.linalg.norm(g_o[:3]))
    unsupported = (u_g[:, :3] @ up <= tiny) & (u_r[:, :3] @ up <= tiny)
    c_g, c_r = [_on_grid(trial, f"/truth/{r}/contact", t, hold=True) for r in ("giver", "receiver")]
    if c_g is not None and c_r is not None:
        unsupported |= (c_g[:, 0] <= 0.5) & (c_r[:, 0] <= 0.5)
    alpha_g[unsupported] = np.nan
    alpha_r[unsupported] = np.nan
    u_int[unsupported] = np.nan
    return TruthSplit(t=t, alpha_g=alpha_g, alpha_r=alpha_r, u_int=u_int)


def load_share_series(
    trial: Trial, obj: RigidObject | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Ground-truth giver load share: ``(t (n,), alpha_g (n,))``, NaN where undefined.

    ``None`` when :func:`truth_split_series` cannot be computed.
    """
    split = truth_split_series(trial, obj)
    return None if split is None else (split.t, split.alpha_g)


def internal_wrench_series(
    trial: Trial, obj: RigidObject | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Ground-truth internal wrench of the giver (eq. 2): ``(t (n,), u_int (n, 6))``.

    ``None`` when :func:`truth_split_series` cannot be computed.
    """
    split = truth_split_series(trial, obj)
    return None if split is None else (split.t, split.u_int)


def robot_role_of(meta: dict[str, Any]) -> str | None:
    """``meta["robot_role"]`` as ``"giver"``/``"receiver"`` (a :class:`Role` too), else ``None``."""
    role = meta.get("robot_role")
    role = getattr(role, "value", role)
    return role if role in ("giver", "receiver") else None


def sensed_load_share_series(trial: Trial) -> tuple[np.ndarray, np.ndarray] | None:
    """The robot's estimated *giver* load share: ``(t, alpha_g_hat)``, or ``None``.

    Reads ``/<robot_role>/signal/alpha_hat``, the robot's estimate of its own
    share; a receiver robot's ``alpha_r_hat`` becomes ``1 - alpha_r_hat``.
    """
    role = robot_role_of(trial.meta)
    topic = f"/{role}/signal/{SIGNAL_ALPHA_HAT}"
    if role is None or topic not in trial or len(trial.series(topic)) == 0:
        return None
    t, a = trial.scalar(topic)
    return (t, a) if role == "giver" else (t, 1.0 - a)


# --------------------------------------------------------------------------- passing phase


def passing_interval(
    t: np.ndarray, alpha_g: np.ndarray, eps: float = EPS_ALPHA
) -> tuple[float, float] | None:
    """The passing phase: the final transfer of the load through the band.

    The band is ``eps < alpha_g < 1 - eps`` (seed 000 VI-4). The phase ends at
    the last exit from the band and starts at the last exit from the top
    (``alpha_g >= 1 - eps``) before that, so a load share that chatters
    across a threshold (sensor noise, a brief regrasp) still counts as one
    passing phase, while an early transient (the grasp settling at the start
    of a trial, a partner who touched and let go again) does not stretch it.
    If ``alpha_g`` never was at the top before, the phase starts at the first
    entry. Each end is placed where the straight line between the last sample
    outside and the first sample inside crosses the threshold, so a linear
    ramp gives its exact duration; an end at the first/last sample, or next to
    a NaN, is that sample's time. NaN samples count as outside the band.

    Args:
        t: stamps ``(n,)``, s, increasing.
        alpha_g: giver's load share ``(n,)``.
        eps: threshold ``eps_alpha``, in ``(0, 0.5)``.

    Returns:
        ``(t_start, t_end)`` in s, or ``None`` when no sample is in the band.

    Raises:
        ConfigError: ``eps`` outside ``(0, 0.5)``.
        InputError: ``t`` and ``alpha_g`` differ in length.
    """
    if not 0.0 < eps < 0.5:
        raise ConfigError(f"passing_interval: eps: expected 0 < eps < 0.5, got {eps!r}")
    t = np.asarray(t, dtype=float).reshape(-1)
    a = np.asarray(alpha_g, dtype=float).reshape(-1)
    if t.shape != a.shape:
        raise InputError(f"passing_interval: t has {t.size} samples, alpha_g {a.size}")
    with np.errstate(invalid="ignore"):
        inside = (a > eps) & (a < 1.0 - eps)
    idx = np.flatnonzero(inside)
    if idx.size == 0:
        return None
    last = idx[-1]
    with np.errstate(invalid="ignore"):
        top = np.flatnonzero(a[:last] >= 1.0 - eps)
    first = idx[0] if top.size == 0 else idx[idx > top[-1]][0]
    return _crossing(t, a, first, first - 1, eps), _crossing(t, a, last, last + 1, eps)


def _crossing(t: np.ndarray, a: np.ndarray, i_in: int, i_out: int, eps: float) -> float:
    """Time where the line from sample ``i_in`` (inside) to ``i_out`` (outside) leaves the band."""
    if i_out < 0 or i_out >= t.size or not np.isfinite(a[i_out]):
        return float(t[i_in])
    thr = 1.0 - eps if a[i_out] >= 1.0 - eps else eps
    frac = (thr - a[i_in]) / (a[i_out] - a[i_in])
    return float(t[i_in] + frac * (t[i_out] - t[i_in]))


def _in_window(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.zeros(t.shape, dtype=bool)
    return (t >= window[0]) & (t <= window[1])


# --------------------------------------------------------------------------- events


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _flag(trial: Trial, topic: str) -> tuple[np.ndarray, np.ndarray] | None:
    if topic not in trial or len(trial.series(topic)) == 0:
        return None
    t, v = trial.scalar(topic)
    return t, v > 0.5


def _release_time(trial: Trial) -> float | None:
    """When the giver stops touching the object for good (see :func:`compute_metrics`)."""
    flag = _flag(trial, "/truth/giver/contact")
    if flag is None:
        return None
    t, on = flag
    idx = np.flatnonzero(on)
    if idx.size == 0 or on[-1]:
        return None
    return float(t[idx[-1] + 1])


def _drop_time(trial: Trial, drop_fall_m: float) -> float | None:
    times = []
    ground = _flag(trial, "/truth/ground/contact")
    if ground is not None:
        times.append(_first_time(*ground))
    if "/truth/object/pose" in trial and len(trial.series("/truth/object/pose")) > 0:
        s = trial.series("/truth/object/pose")
        t, z = s.t, np.asarray(s.values, dtype=float)[:, 2]
        held = np.zeros(t.shape, dtype=bool)
        known = False
        for role in ("giver", "receiver"):
            c = _on_grid(trial, f"/truth/{role}/contact", t, hold=True)
            if c is not None:
                held |= c[:, 0] > 0.5
                known = True
        if known:
            # Height at the last held sample (the first sample before any hold).
            last_held = np.where(held, np.arange(t.size), 0)
            np.maximum.accumulate(last_held, out=last_held)
            z_ref = z[last_held]
            times.append(_first_time(t, ~held & (z_ref - z > drop_fall_m)))
    found = [x for x in times if x is not None]
    return min(found) if found else None


def _holds_alone_at_end(trial: Trial) -> bool | None:
    rec = _flag(trial, "/truth/receiver/contact")
    giv = _flag(trial, "/truth/giver/contact")
    if rec is None or giv is None:
        return None
    return bool(rec[1][-1]) and not bool(giv[1][-1])


def _failure(trial: Trial, drop_fall_m: float) -> str | None:
    t_drop = _drop_time(trial, drop_fall_m)
    coll = _flag(trial, "/truth/collision")
    t_coll = None if coll is None else _first_time(*coll)
    events = [
        (tt, name) for tt, name in ((t_drop, "drop"), (t_coll, "collision")) if tt is not None
    ]
    if events:
        return min(events, key=lambda e: e[0])[1]  # earliest; a tie goes to "drop"
    alone = _holds_alone_at_end(trial)
    if alone is None:  # no contact topics: trust the world loop's reason, if it gave one
        return None if trial.meta.get("end_reason") not in (None, "timeout") else "timeout"
    return None if alone else "timeout"


# --------------------------------------------------------------------------- metrics


def _clean(value: Any) -> Any:
    """A JSON-safe scalar: numpy -> Python, NaN/inf -> ``None``."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        return v if np.isfinite(v) else None
    return str(value)


def _finite(values: np.ndarray) -> np.ndarray:
    v = np.asarray(values, dtype=float).reshape(-1)
    return v[np.isfinite(v)]


def _sim_time(trial: Trial) -> float | None:
    starts, ends = [], []
    for topic in trial.topics:
        t = trial.series(topic).t
        if len(t):
            starts.append(t[0])
            ends.append(t[-1])
    return float(max(ends) - min(starts)) if starts else None


def _motion_start(trial: Trial, role: str | None, speed_eps: float) -> float | None:
    topic = f"/{role}/ee/twist"
    if role is None or topic not in trial or len(trial.series(topic)) == 0:
        return None
    s = trial.series(topic)
    speed = np.linalg.norm(np.asarray(s.values, dtype=float)[:, :3], axis=1)
    return _first_time(s.t, speed > speed_eps)


def _peak_wrist_force(trial: Trial, role: str | None, tare_window_s: float) -> float | None:
    topic = f"/{role}/ft/wrench"
    if role is None or topic not in trial or len(trial.series(topic)) == 0:
        return None
    s = trial.series(topic)
    f = np.asarray(s.values, dtype=float)[:, :3]
    good = np.flatnonzero(np.all(np.isfinite(f), axis=1))  # samples marked bad are NaN
    if good.size == 0:
        return None
    tare_rows = good[s.t[good] <= s.t[good[0]] + tare_window_s]
    tare = f[tare_rows].mean(axis=0)
    return float(np.linalg.norm(f[good] - tare, axis=1).max())


def _slip_mm(trial: Trial, t_release: float | None) -> float | None:
    topic = "/truth/giver/object_in_hand"
    if topic not in trial or len(trial.series(topic)) == 0:
        return None
    s = trial.series(topic)
    p = np.asarray(s.values, dtype=float)
    keep = s.t < t_release if t_release is not None else np.ones(len(s.t), dtype=bool)
    d = _finite(np.linalg.norm(p[keep] - p[0], axis=1))
    return float(d.max() * 1000.0) if d.size else None


def _step_stats(trial: Trial, role: str | None) -> tuple[float | None, float | None]:
    topic = f"/{role}/step_us"
    if role is None or topic not in trial:
        return None, None
    v = _finite(trial.values(topic))
    if v.size == 0:
        return None, None
    return float(np.median(v)), float(np.percentile(v, 99.0))


def _sensed_internal(
    trial: Trial, role: str | None, window: tuple[float, float] | None
) -> tuple[float | None, float | None]:
    topic = f"/{role}/signal/{SIGNAL_F_INT_HAT}"
    if role is None or window is None or topic not in trial or len(trial.series(topic)) == 0:
        return None, None
    t, f = trial.scalar(topic)
    v = _finite(f[_in_window(t, window)])
    return (float(v.mean()), float(v.max())) if v.size else (None, None)


def compute_metrics(
    trial: Trial,
    *,
    eps_alpha: float = EPS_ALPHA,
    obj: RigidObject | None = None,
    motion_speed_eps: float = 0.01,
    drop_fall_m: float = 0.25,
    tare_window_s: float = 0.05,
) -> dict[str, Any]:
    """All named metrics of one trial (issue 3 section 7), JSON-ready.

    Definitions (``t`` in s of simulation time; "contact" is
    ``/truth/<role>/contact > 0.5``):

    - ``failure``: the earliest of these events, or ``None``:
      ``"drop"`` when the object touches anything but the two hands
      (``/truth/ground/contact``), or when nobody touches it and its CoM is
      more than ``drop_fall_m`` below its height at the last sample somebody
      did; ``"collision"`` when ``/truth/collision`` is set. A tie goes to
      ``"drop"``. Without either event, ``"timeout"`` when at the last sample
      the receiver does not hold the object alone (receiver in contact, giver
      not); if the contact topics are missing, unless ``meta["end_reason"]``
      is present and not ``"timeout"`` (no evidence of success is a
      ``"timeout"``). ``success`` is ``failure is None``.
    - ``passing_time_s``: duration of :func:`passing_interval` of the
      ground-truth ``alpha_g`` (:func:`load_share_series`); ``None`` when
      ``alpha_g`` never enters the band. ``passing_time_sensed_s``: the same
      on :func:`sensed_load_share_series`.
    - ``internal_force_mean_N`` / ``_max_N``, ``internal_torque_mean_Nm``:
      mean and max over the ground-truth passing phase of ``|f_int|`` and mean
      of ``|tau_int|``, the giver's internal wrench of eq. 2 (which equals the
      receiver's in norm when the two are the only support); ``None``
      without a passing phase. ``..._sensed_N``: mean and max of
      ``/<robot_role>/signal/f_int_hat`` over the sensed passing phase.
    - ``receiver_grasp_time_s``: first sample with the receiver in contact
      and carrying ``alpha_r > eps_alpha`` (ground truth).
    - ``giver_release_time_s``: first sample after the giver's last contact
      sample; ``None`` if the giver never touched the object or still touches
      it at the end.
    - ``total_time_s``: from the start of the robot's motion (first sample
      with ``|v|`` of ``/<robot_role>/ee/twist`` above ``motion_speed_eps``)
      to ``giver_release_time_s``.
    - ``peak_wrist_force_N``: max of ``|f - f_0|`` over the trial, ``f`` the
      robot's raw F/T force ``/<robot_role>/ft/wrench`` and ``f_0`` its mean
      over the first ``tare_window_s`` (the tare, taken in the sensor frame:
      once the wrist turns, the held weight's change of direction counts).
    - ``object_slip_mm``: max over samples before ``giver_release_time_s``
      (all samples if the giver never lets go) of the displacement of
      ``/truth/giver/object_in_hand`` from its first sample, mm.
    - ``sim_time_s``: span of all recorded stamps; ``wall_time_s`` from meta;
      ``real_time_factor = sim_time_s / wall_time_s``.
    - ``controller_step_us_median`` / ``_p99``: of ``/<robot_role>/step_us``.
    - ``compiled_kernels``: whether the world ran numba kernels by default
      (:mod:`handoverkit.jit`), from meta; timings depend on it.
    - ``seed``, ``scenario``, ``controller``, ``object``: copied from meta.

    Args:
        trial: the finished trial.
        eps_alpha: passing-phase threshold ``eps_alpha`` (seed 000 VI-4).
        obj: the object; default from meta (:func:`object_from_meta`).
        motion_speed_eps: end-effector speed that counts as moving, m/s.
        drop_fall_m: fall below the last held height that counts as a drop, m.
        tare_window_s: length of the F/T tare window at the start, s.

    Returns:
        ``{key: value}`` for every key of :data:`METRIC_KEYS`, in that order;
        values are ``bool``, ``int``, ``float``, ``str`` or ``None``.

    Raises:
        ConfigError: a parameter out of range.
    """
    if not 0.0 < eps_alpha < 0.5:
        raise ConfigError(f"compute_metrics: eps_alpha: expected 0 < eps < 0.5, got {eps_alpha!r}")
    for name, value in (
        ("motion_speed_eps", motion_speed_eps),
        ("drop_fall_m", drop_fall_m),
        ("tare_window_s", tare_window_s),
    ):
        if not (np.isfinite(value) and value >= 0.0):
            raise ConfigError(
                f"compute_metrics: {name}: expected a finite value >= 0, got {value!r}"
            )
    meta = trial.meta
    role = robot_role_of(meta)

    split = truth_split_series(trial, obj)
    window = None if split is None else passing_interval(split.t, split.alpha_g, eps_alpha)
    sensed = sensed_load_share_series(trial)
    window_sensed = None if sensed is None else passing_interval(*sensed, eps_alpha)

    f_mean = f_max = tau_mean = None
    grasp_time = None
    if split is not None:
        mask = _in_window(split.t, window)
        if np.any(mask):
            f_int = _finite(np.linalg.norm(split.u_int[mask, :3], axis=1))
            tau_int = _finite(np.linalg.norm(split.u_int[mask, 3:], axis=1))
            f_mean = f_int.mean() if f_int.size else None
            f_max = f_int.max() if f_int.size else None
            tau_mean = tau_int.mean() if tau_int.size else None
        holding = np.nan_to_num(split.alpha_r, nan=0.0) > eps_alpha
        contact = _on_grid(trial, "/truth/receiver/contact", split.t, hold=True)
        if contact is not None:
            holding &= contact[:, 0] > 0.5
        grasp_time = _first_time(split.t, holding)
    f_mean_s, f_max_s = _sensed_internal(trial, role, window_sensed)

    t_release = _release_time(trial)
    t_motion = _motion_start(trial, role, motion_speed_eps)
    failure = _failure(trial, drop_fall_m)
    sim_time = _sim_time(trial)
    wall = meta.get("wall_time_s")
    wall = float(wall) if isinstance(wall, int | float) else None
    rtf = sim_time / wall if sim_time is not None and wall else None
    step_med, step_p99 = _step_stats(trial, role)

    def duration(w: tuple[float, float] | None) -> float | None:
        return None if w is None else w[1] - w[0]

    out = {
        "seed": meta.get("seed"),
        "scenario": meta.get("scenario"),
        "controller": meta.get("controller"),
        "object": meta.get("object"),
        "success": failure is None,
        "failure": failure,
        "total_time_s": (
            t_release - t_motion if t_release is not None and t_motion is not None else None
        ),
        "passing_time_s": duration(window),
        "passing_time_sensed_s": duration(window_sensed),
        "internal_force_mean_N": f_mean,
        "internal_force_max_N": f_max,
        "internal_torque_mean_Nm": tau_mean,
        "internal_force_mean_sensed_N": f_mean_s,
        "internal_force_max_sensed_N": f_max_s,
        "peak_wrist_force_N": _peak_wrist_force(trial, role, tare_window_s),
        "object_slip_mm": _slip_mm(trial, t_release),
        "receiver_grasp_time_s": grasp_time,
        "giver_release_time_s": t_release,
        "sim_time_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": rtf,
        "controller_step_us_median": step_med,
        "controller_step_us_p99": step_p99,
        "compiled_kernels": meta.get("compiled_kernels"),
    }
    return {key: _clean(out[key]) for key in METRIC_KEYS}


__all__ = [
    "EPS_ALPHA",
    "FAILURES",
    "METRIC_KEYS",
    "TruthSplit",
    "compute_metrics",
    "internal_wrench_series",
    "load_share_series",
    "object_from_meta",
    "passing_interval",
    "robot_role_of",
    "sensed_load_share_series",
    "truth_split_series",
]
